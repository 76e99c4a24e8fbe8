/**
 * Tabular agents as policy documents (`policyDocument`), checked against the server: its
 * content hashes, what it accepts, exact exploitabilities derived by hand; the names of
 * trained policies; the admin token.
 */

import assert from "node:assert/strict";
import { randomUUID } from "node:crypto";
import { after, before, describe, it } from "node:test";

import {
  type GameSpec,
  GrpcClient,
  type JsonObject,
  type PolicyFile,
  RestClient,
  TerritoryError,
  contentHash,
  greedy,
  isLive,
  liveStates,
  policyDocument,
  position,
  rustFloat,
  stateId,
} from "../src/index.js";
import { TRANSPORTS, clientOf, useServer } from "./helpers/fixture.js";
import { type Server, startServer } from "./helpers/server.js";

const f = useServer();
const T = { timeout: 60_000 };

const unique = (prefix: string) => `tests/node/${prefix}/${randomUUID().slice(0, 8)}`;

/** A document's table by state id. */
function tableOf(doc: JsonObject): Map<number, number[]> {
  const d = doc as unknown as PolicyFile;
  return new Map(d.states.map((e) => [stateId(d.game as unknown as GameSpec, e.invader, e.defender), e.probs]));
}

describe("policy documents", () => {
  it("hash every stored policy as the server hashes it, and rebuild each from its table", T, async () => {
    const policies = await f.rest.listPolicies();
    assert.ok(policies.length >= 20);
    for (const p of policies) {
      const doc = (await f.rest.getPolicy(p.id)).document;
      assert.equal(contentHash(doc as unknown as PolicyFile), p.hash, p.name);
      const game = (await f.rest.getPreset(p.game)).game;
      const rebuilt = policyDocument({ game, role: p.role, probabilities: tableOf(doc), algorithm: "copy" });
      assert.equal(rebuilt.hash, p.hash, p.name);
      assert.deepEqual(rebuilt.states, doc["states"], p.name);
    }
  });

  it("number positions as the observations do", T, async () => {
    const m = await f.grpc.createMatch({ defender: "random", seed: 3 });
    const game = (await f.grpc.getMatch(m.id)).game;
    let obs = m.observation;
    for (const action of ["right", "down", "right", "down"] as const) {
      assert.equal(stateId(game, obs.invader, obs.defender), obs.state_id);
      assert.deepEqual(position(game, obs.state_id), [obs.invader, obs.defender]);
      const r = await f.grpc.step(m.id, m.token, action);
      if (r.done) break;
      obs = r.observation;
    }
    await f.grpc.closeMatch(m.id, m.token);
  });

  it("know the live positions by the rules", T, async () => {
    const two = (await f.rest.getPreset("paper-2x2")).game;
    // Three invader cells off the territory, three defender cells each off the invader's.
    assert.equal(liveStates(two).length, 9);
    assert.equal(isLive(two, [1, 1], [0, 0]), false);
    assert.equal(isLive(two, [0, 0], [0, 0]), false);
    const six = (await f.rest.getPreset("paper-6x6")).game;
    assert.equal(isLive(six, { x: 0, y: 0 }, { x: 1, y: 1 }), false);
    assert.equal(isLive(six, { x: 0, y: 0 }, { x: 2, y: 0 }), true);
    const stored = (await f.rest.getPolicy("paper-6x6/invader/nash")).document["states"] as unknown[];
    assert.equal(liveStates(six).length, stored.length);
  });

  it("make Q-values greedy, normalise rows and refuse bad ones", T, async () => {
    assert.deepEqual(greedy([0, 2, 1, 2]), [0, 0.5, 0, 0.5]);
    assert.deepEqual(greedy([0, 0, 0, 0]), [0.25, 0.25, 0.25, 0.25]);
    const game = (await f.rest.getPreset("paper-6x6")).game;
    const s = stateId(game, [0, 0], [0, 5]);
    const q = policyDocument({ game, role: "invader", qValues: { [s]: { right: 1, down: 0.5 } } });
    assert.deepEqual(tableOf(q).get(s), [0, 0, 0, 1]);
    const p = policyDocument({ game, role: "invader", probabilities: new Map([[s, [1, 1, 0, 2]]]) });
    assert.deepEqual(tableOf(p).get(s), [0.25, 0.25, 0, 0.5]);
    for (const bad of [[1, 2], [-1, 1, 1, 1], [0, 0, 0, 0]]) {
      assert.throws(() => policyDocument({ game, role: "invader", probabilities: { [s]: bad } }));
    }
    assert.throws(() => policyDocument({ game, role: "invader", probabilities: { [s]: { stay: 1 } } }));
    assert.throws(() => policyDocument({ game, role: "invader" }), /exactly one/);
    assert.throws(() => policyDocument({ game: { width: 6, height: 6 } as GameSpec, role: "invader", qValues: [] }));
  });

  it("write floats as the server does", () => {
    const cases: [number, string][] = [
      [10, "10.0"],
      [0.9, "0.9"],
      [0.1 + 0.2, "0.30000000000000004"],
      [1e-5, "0.00001"],
      [1e-6, "1e-6"],
      [1.5e-7, "1.5e-7"],
      [1e15, "1000000000000000.0"],
      [1e16, "1e+16"],
      [-0.25, "-0.25"],
      [0, "0.0"],
    ];
    for (const [x, text] of cases) assert.equal(rustFloat(x), text, String(x));
  });
});

for (const transport of TRANSPORTS) {
  describe(`${transport}: uploaded tables`, () => {
    it("a rebuilt Nash defender: our hash accepted, no exploitability", T, async () => {
      const c = clientOf(f, transport);
      const nash = await c.getPolicy("paper-6x6/defender/nash");
      const game = (await c.getPreset("paper-6x6")).game;
      const doc = policyDocument({ game, role: "defender", probabilities: tableOf(nash.document), algorithm: "copy" });
      const name = unique(`${transport}/nash-copy`);
      const up = await c.uploadPolicy(name, doc);
      assert.equal(up.hash, nash.policy.hash);
      assert.equal(up.hash, doc.hash);
      assert.ok(Math.abs(up.exploitability as number) < 1e-6, String(up.exploitability));
      const listed = (await c.listPolicies()).find((p) => p.name === name);
      assert.equal(listed?.exploitability, up.exploitability);
    });

    for (const [role, favourite] of [
      ["invader", "right"],
      ["defender", "up"],
    ] as const) {
      // paper-2x2 (GAME.md): V_D(s1) = -4. Always right: captured at distance 1 by a
      // defender moving up (+1), so 1 - (-4) = 5. Always up: the invader goes down, then
      // onto the territory (-10 a step later, -9), so -4 - (-9) = 5.
      it(`a 2x2 ${role} that always plays ${favourite}: exploitability 5`, T, async () => {
        const c = clientOf(f, transport);
        const game = (await c.getPreset("paper-2x2")).game;
        const actions = game[`${role}_actions`] as string[];
        const rows = Array.from({ length: (game.width * game.height) ** 2 }, () =>
          actions.map((a) => (a === favourite ? 1 : 0)),
        );
        const doc = policyDocument({ game, role, qValues: rows, algorithm: `always-${favourite}` });
        const up = await c.uploadPolicy(unique(`${transport}/2x2-${role}`), doc);
        assert.ok(Math.abs((up.exploitability as number) - 5) < 1e-6, String(up.exploitability));
      });
    }

    it("a hash that does not match is refused", T, async () => {
      const c = clientOf(f, transport);
      const game = (await c.getPreset("paper-6x6")).game;
      const doc = policyDocument({ game, role: "invader", probabilities: {} });
      (doc.states[0] as { probs: number[] }).probs = [0, 0, 0, 1];
      // A document of the format whose hash does not fit: 422 (INVALID_ARGUMENT, 400, over gRPC).
      await assert.rejects(c.uploadPolicy(unique(`${transport}/tampered`), doc), (e: unknown) => {
        assert.ok(e instanceof TerritoryError && e.code === "invalid_policy" && /does not match/.test(e.message));
        assert.equal(e.status, transport === "rest" ? 422 : 400);
        return true;
      });
      // A malformed document: 400 over both.
      const malformed = { format: "territory-policy/v1" } as unknown as typeof doc;
      await assert.rejects(c.uploadPolicy(unique(`${transport}/malformed`), malformed), (e: unknown) => {
        assert.ok(e instanceof TerritoryError && e.code === "invalid_policy", String(e));
        assert.equal(e.status, 400);
        return true;
      });
      doc.hash = contentHash(doc);
      assert.equal((await c.uploadPolicy(unique(`${transport}/fixed`), doc)).hash, doc.hash);
    });

    it("a training's policies are trainings/{id}/{role}/{algorithm}; it plays paper-6x6 by default", T, async () => {
      const c = clientOf(f, transport);
      const job = await c.startTraining({ defender: "minimax-q", invader: "q-learning", iterations: 600, seed: 2, evalEvery: 300 });
      assert.equal(job.game, "paper-6x6");
      const done = await c.waitTraining(job.id, { timeoutMs: 50_000 });
      assert.equal(done.status, "finished");
      for (const [role, algorithm, id] of [
        ["defender", "minimax-q", done.defender_policy],
        ["invader", "q-learning", done.invader_policy],
      ] as const) {
        const named = (await c.getPolicy(`trainings/${job.id}/${role}/${algorithm}`)).policy;
        assert.equal(named.id, id);
        assert.equal(named.role, role);
        assert.equal(named.game, "paper-6x6");
      }
    });
  });
}

describe("tournament learners", () => {
  it("are stored as tournaments/{id}/{entrant}/{role}", T, async () => {
    const t = await f.rest.createTournament({
      episodes: 1,
      seed: 4,
      entrants: [
        { name: "nash", policy: "nash" },
        { name: "learner", learner: { algorithm: "q-learning", iterations: 600 } },
      ],
    });
    const done = await f.rest.waitTournament(t.id, { timeoutMs: 50_000 });
    assert.equal(done.status, "finished");
    const learner = done.entrants.find((e) => e.name === "learner");
    for (const role of ["defender", "invader"] as const) {
      const named = (await f.rest.getPolicy(`tournaments/${t.id}/learner/${role}`)).policy;
      assert.equal(named.id, learner?.[role]);
    }
  });
});

describe("the admin token", () => {
  const ADMIN = "s3cret-admin";
  let server: Server;
  before(async () => {
    server = await startServer({ env: { TERRITORY_ADMIN_TOKEN: ADMIN } });
  });
  after(async () => {
    await server?.stop();
  });

  for (const transport of TRANSPORTS) {
    it(`${transport}: guards uploads and trainings, not matches`, T, async () => {
      const c = transport === "rest" ? new RestClient(server.http) : new GrpcClient(server.grpc);
      try {
        const doc = policyDocument({ game: (await c.getPreset("paper-6x6")).game, role: "invader", probabilities: {} });
        const name = unique(`${transport}/admin`);
        const code = async (p: Promise<unknown>) => {
          try {
            await p;
            return "ok";
          } catch (e) {
            return e instanceof TerritoryError ? e.code : String(e);
          }
        };
        assert.equal(await code(c.uploadPolicy(name, doc)), "admin_token_required");
        assert.equal(await code(c.uploadPolicy(name, doc, { adminToken: "wrong" })), "bad_admin_token");
        assert.equal((await c.uploadPolicy(name, doc, { adminToken: ADMIN })).name, name);
        assert.equal(
          await code(c.startTraining({ defender: "nash", invader: "random", iterations: 10 })),
          "admin_token_required",
        );
        const job = await c.startTraining({ defender: "nash", invader: "random", iterations: 10, adminToken: ADMIN });
        assert.equal((await c.waitTraining(job.id, { timeoutMs: 30_000 })).status, "finished");
        const m = await c.createMatch({ defender: "nash" });
        await c.closeMatch(m.id, m.token);
      } finally {
        c.close();
      }
    });
  }
});
