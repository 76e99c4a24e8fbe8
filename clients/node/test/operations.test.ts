/** Every operation of the client, over REST and over gRPC, against a real server. */

import assert from "node:assert/strict";
import { describe, it } from "node:test";

import {
  type Action,
  type GameSpec,
  type Observation,
  type Training,
  TerritoryError,
  isFinal,
  policyDocument,
} from "../src/index.js";
import { TRANSPORTS, clientOf, useServer } from "./helpers/fixture.js";

const f = useServer();

/** No test may hang the run. */
const T = { timeout: 30_000 };

/** A 3x3 game with a fixed start, small enough to solve at once. */
const SMALL: GameSpec = { width: 3, height: 3, territory: [2, 2], invader_start: [0, 0], defender_start: [2, 0] };

for (const transport of TRANSPORTS) {
  describe(`${transport}: games`, () => {
    it("lists the presets", T, async () => {
      const presets = await clientOf(f, transport).listPresets();
      const names = presets.map((p) => p.name);
      assert.ok(names.includes("paper-2x2") && names.includes("paper-6x6"), names.join(","));
      const six = presets.find((p) => p.name === "paper-6x6");
      assert.equal(six?.game.width, 6);
      assert.deepEqual(six?.game.territory, [4, 4]);
    });

    it("gets one preset", T, async () => {
      const p = await clientOf(f, transport).getPreset("paper-2x2");
      assert.equal(p.name, "paper-2x2");
      assert.equal(p.game.capture, "same_cell");
      assert.deepEqual(p.game.invader_actions, ["down", "right"]);
    });

    it("solves a preset: the paper's 2x2 values", T, async () => {
      const s = await clientOf(f, transport).solution("paper-2x2");
      assert.equal(s.game_name, "paper-2x2");
      assert.ok(Math.abs(s.value - -4) < 1e-9, String(s.value));
      assert.ok(Math.abs(s.invader_value - 4) < 1e-9);
      assert.deepEqual(s.defender_policy, { up: 0.5, left: 0.5 });
      assert.deepEqual(s.invader_policy, { down: 0.5, right: 0.5 });
      assert.ok(s.states > 0 && s.sweeps > 0 && s.tolerance > 0);
    });

    it("solves a full game spec", T, async () => {
      const s = await clientOf(f, transport).solution({ game: SMALL });
      assert.equal(s.game_name, "custom");
      assert.equal(s.game.width, 3);
      assert.equal(typeof s.value, "number");
      assert.notEqual(s.defender_policy, null);
    });

    it("solves paper-6x6 to 2 * 0.9^5", T, async () => {
      const s = await clientOf(f, transport).solution("paper-6x6");
      assert.ok(Math.abs(s.value - 2 * 0.9 ** 5) < 1e-6, String(s.value));
    });
  });

  describe(`${transport}: matches`, () => {
    it("plays, resets, looks, lists, replays and closes a match", T, async () => {
      const c = clientOf(f, transport);
      const created = await c.createMatch({ preset: "paper-6x6", invader: "remote", defender: "minimax-q", seed: 7 });
      assert.match(created.id, /^m_/);
      assert.deepEqual(Object.keys(created.tokens), ["invader"]);
      assert.equal(created.token, created.tokens.invader);
      assert.deepEqual(created.observation, {
        role: "invader",
        episode: 1,
        step: 0,
        invader: { x: 0, y: 0 },
        defender: { x: 0, y: 5 },
        territory: { x: 4, y: 4 },
        state_id: 30,
        legal_actions: ["up", "down", "left", "right"],
        done: false,
      });
      assert.deepEqual(created.observations.invader, created.observation);

      // The first episode, played to its end (a greedy walk towards the territory).
      const played: string[] = [];
      let result = await c.step(created.id, created.token, "right", { expectedStep: 0 });
      played.push("right");
      assert.equal(result.observation.step, 1);
      assert.deepEqual(result.observation.invader, { x: 1, y: 0 });
      assert.equal(result.actions.invader, "right");
      assert.equal(result.match_status, "open");
      assert.deepEqual(result.timeouts, []);
      while (!result.done) {
        const a = result.observation.invader.y < 4 ? "down" : "right";
        result = await c.step(created.id, created.token, a);
        played.push(a);
      }
      assert.ok(result.outcome, "a finished step has an outcome");
      assert.ok(["capture", "invasion", "truncated"].includes(result.outcome.kind));
      assert.equal(result.observation.done, true);

      const m = await c.getMatch(created.id);
      assert.equal(m.status, "open");
      assert.equal(m.game_name, "paper-6x6");
      assert.equal(m.seed, 7);
      assert.equal(m.done, true);
      assert.equal(m.score.episodes, 1);
      assert.equal(m.score.total_distance, result.outcome.distance);
      assert.equal(m.score.mean_distance, result.outcome.distance);
      assert.equal(m.seats.invader.kind, "remote");
      assert.equal(m.seats.invader.policy, null);
      assert.equal(m.seats.defender.kind, "policy");
      assert.equal(m.seats.defender.policy, "paper-6x6/defender/minimax-q");
      assert.match(m.seats.defender.policy_id ?? "", /^pol_/);
      assert.equal(m.forfeited_by, null);

      const obs = await c.reset(created.id, created.token);
      assert.equal(obs.episode, 2);
      assert.equal(obs.step, 0);
      assert.equal(obs.done, false);
      await c.step(created.id, created.token, "down");

      const listed = await c.listMatches({ limit: 1000 });
      assert.ok(listed.some((x) => x.id === created.id));
      assert.equal((await c.listMatches({ limit: 1 })).length, 1);

      const replay = await c.replay(created.id);
      assert.equal(replay.id, created.id);
      assert.equal(replay.game.width, 6);
      assert.equal(replay.episodes.length, 2);
      const [first, second] = replay.episodes;
      assert.deepEqual(
        first?.moves.map((mv) => mv.invader),
        played,
      );
      assert.equal(first?.outcome, result.outcome.kind);
      assert.equal(first?.distance, result.outcome.distance);
      assert.deepEqual(first?.invader_start, { x: 0, y: 0 });
      assert.equal(second?.outcome, null);
      assert.equal(second?.distance, null);
      assert.deepEqual(second?.moves, [{ invader: "down", defender: second?.moves[0]?.defender, timeouts: [] }]);

      const closed = await c.closeMatch(created.id, created.token);
      assert.equal(closed.status, "closed");
      assert.equal(closed.score.abandoned, 1);
      const after = await c.replay(created.id);
      assert.equal(after.episodes.at(-1)?.outcome, "abandoned");
    });

    it("opens a match of a full game spec with two remote seats", T, async () => {
      const c = clientOf(f, transport);
      const created = await c.createMatch({ game: SMALL, seed: 1, moveDeadlineMs: 10_000 });
      assert.deepEqual(Object.keys(created.tokens).sort(), ["defender", "invader"]);
      assert.equal(created.observation.role, "invader");
      assert.equal(created.observations.defender?.role, "defender");
      const m = await c.getMatch(created.id);
      assert.equal(m.game_name, "custom");
      assert.equal(m.move_deadline_ms, 10_000);
      assert.equal(m.seats.defender.kind, "remote");
      // Both seats move at once: each step waits for the other's.
      const [inv, def] = await Promise.all([
        c.step(created.id, created.tokens.invader as string, "right"),
        c.step(created.id, created.tokens.defender as string, "down"),
      ]);
      assert.deepEqual(inv.actions, { invader: "right", defender: "down" });
      assert.deepEqual(def.actions, inv.actions);
      assert.equal(inv.observation.role, "invader");
      assert.equal(def.observation.role, "defender");
      await c.closeMatch(created.id, created.tokens.defender as string);
    });

    it("reveals a match's draw_secret only once it is over; a reproducible one's at once", T, async () => {
      const c = clientOf(f, transport);
      const m = await c.createMatch({ invader: "remote", defender: "random", seed: 31 });
      const open = await c.getMatch(m.id);
      assert.equal(open.reproducible, false);
      assert.equal(open.draw_secret, null, "hidden while the match is open");
      let r = await c.step(m.id, m.token, "right");
      while (!r.done) r = await c.step(m.id, m.token, r.observation.invader.y < 4 ? "down" : "right");
      await c.reset(m.id, m.token);
      const between = await c.getMatch(m.id);
      assert.equal(between.score.episodes, 1);
      assert.equal(between.draw_secret, null, "an episode over is not the match over");
      const listed = (await c.listMatches({ limit: 1000 })).find((x) => x.id === m.id);
      assert.equal(listed?.draw_secret, null);
      const closed = await c.closeMatch(m.id, m.token);
      assert.equal(closed.status, "closed");
      assert.match(closed.draw_secret ?? "", /^[0-9a-f]{64}$/);
      assert.equal((await c.getMatch(m.id)).draw_secret, closed.draw_secret);
      // Another match with the same seed has a key of its own.
      const other = await c.createMatch({ invader: "remote", defender: "random", seed: 31 });
      const revealed = (await c.closeMatch(other.id, other.token)).draw_secret;
      assert.match(revealed ?? "", /^[0-9a-f]{64}$/);
      assert.notEqual(revealed, closed.draw_secret);
      // Reproducible: the key derives from the seed, shown from the start.
      const keys: (string | null)[] = [];
      for (let k = 0; k < 2; k++) {
        const rep = await c.createMatch({ invader: "remote", defender: "random", seed: 31, reproducible: true });
        const seen = await c.getMatch(rep.id);
        assert.equal(seen.reproducible, true);
        assert.match(seen.draw_secret ?? "", /^[0-9a-f]{64}$/);
        keys.push(seen.draw_secret);
        await c.closeMatch(rep.id, rep.token);
      }
      assert.equal(keys[0], keys[1], "the seed's key");
      assert.notEqual(keys[0], closed.draw_secret);
    });

    it("a seed fixes the starts; only reproducible matches share the opponent's moves", T, async () => {
      const c = clientOf(f, transport);
      // Random starts, against a uniformly random defender uploaded for that game.
      const six = (await c.getPreset("paper-6x6")).game;
      const game: GameSpec = { ...six, invader_start: "random", defender_start: "random" };
      const name = `tests/operations/uniform-${transport}-${Date.now()}`;
      const uniform = await c.uploadPolicy(name, policyDocument({ game, role: "defender", probabilities: {} }));
      const toward = (o: Observation): Action => {
        const { x: tx, y: ty } = o.territory;
        if (o.invader.x !== tx) return o.invader.x < tx ? "right" : "left";
        return o.invader.y < ty ? "down" : "up";
      };
      const run = async (seed: number, reproducible: boolean) => {
        const m = await c.createMatch({ game, invader: "remote", defender: uniform.id, seed, reproducible });
        const starts: string[] = [];
        const moves: string[] = [];
        let o = m.observation;
        for (let e = 0; e < 6; e++) {
          starts.push(JSON.stringify([o.invader, o.defender]));
          const played: string[] = [];
          while (!o.done) {
            const r = await c.step(m.id, m.token, toward(o));
            played.push(r.actions.defender);
            o = r.observation;
          }
          moves.push(played.join(","));
          o = await c.reset(m.id, m.token);
        }
        const closed = await c.closeMatch(m.id, m.token);
        assert.equal(closed.reproducible, reproducible);
        assert.equal(closed.seed, seed);
        return { starts, moves, secret: closed.draw_secret };
      };
      const [a, b] = [await run(5, false), await run(5, false)];
      assert.deepEqual(a.starts, b.starts, "the seed fixes every episode's start");
      assert.notDeepEqual(a.moves, b.moves, "the defender's moves draw from each match's own key");
      assert.notEqual(a.secret, b.secret);
      assert.notDeepEqual((await run(6, false)).starts, a.starts);
      const [r1, r2] = [await run(5, true), await run(5, true)];
      assert.deepEqual(r1.starts, a.starts, "the same starts, reproducible or not");
      assert.deepEqual(r1.moves, r2.moves, "reproducible: the defender's moves draw from the seed");
    });

    it("refuses a stale step", T, async () => {
      const c = clientOf(f, transport);
      const m = await c.createMatch({ invader: "remote", defender: "random", seed: 3 });
      await c.step(m.id, m.token, "right", { expectedStep: 0 });
      await assert.rejects(c.step(m.id, m.token, "right", { expectedStep: 0 }), (e: TerritoryError) => {
        assert.equal(e.code, "stale_step");
        assert.equal(e.status, 409);
        return true;
      });
      await c.closeMatch(m.id, m.token);
    });
  });

  describe(`${transport}: nash on every game, learned labels on the presets only`, () => {
    /** A custom game, solved by the server on first use. */
    const CUSTOM: GameSpec = { width: 3, height: 4, territory: [2, 3], invader_start: [0, 0], defender_start: [2, 2] };

    for (const [seat, remote] of [
      ["defender", "invader"],
      ["invader", "defender"],
    ] as const) {
      it(`seats nash as the ${seat} of a custom game and plays an episode to its end`, T, async () => {
        const c = clientOf(f, transport);
        const created = await c.createMatch({ game: CUSTOM, seed: 1, [seat]: "nash", [remote]: "remote" });
        const token = created.tokens[remote]!;
        let name: string | null;
        try {
          name = (await c.getMatch(created.id)).seats[seat].policy;
          assert.match(name ?? "", new RegExp(`^custom-[0-9a-f]{12}/${seat}/nash$`));
          let o = created.observation;
          assert.equal(o.role, remote);
          let steps = 0;
          let outcome = null;
          while (!o.done) {
            assert.ok(++steps < 400, "the episode did not end");
            const { x: tx, y: ty } = o.territory;
            const toward: Action = o.invader.x !== tx ? (o.invader.x < tx ? "right" : "left") : o.invader.y < ty ? "down" : "up";
            const r = await c.step(created.id, token, remote === "invader" ? toward : o.legal_actions[0]!);
            o = r.observation;
            outcome = r.outcome;
          }
          assert.ok(outcome, "a finished step has an outcome");
          assert.ok(["capture", "invasion", "truncated"].includes(outcome.kind));
        } finally {
          await c.closeMatch(created.id, token);
        }
        const listed = (await c.listPolicies()).find((p) => p.name === name);
        assert.ok(listed, `${name} is listed`);
        assert.equal(listed.algorithm, "nash");
        assert.equal(listed.role, seat);
        assert.ok(Math.abs(listed.exploitability ?? NaN) < 1e-9, `exploitability ${listed.exploitability}`);
      });
    }

    it("refuses a learned label on a custom game, saying to enter a learner entrant", T, async () => {
      const c = clientOf(f, transport);
      await assert.rejects(c.createMatch({ game: CUSTOM, invader: "remote", defender: "minimax-q", seed: 1 }), (e: unknown) => {
        assert.ok(e instanceof TerritoryError, String(e));
        assert.equal(e.code, "policy_not_found", e.message);
        assert.equal(e.status, 404);
        assert.match(e.message, /learner entrant/);
        assert.match(e.message, /minimax-q/);
        return true;
      });
    });
  });

  describe(`${transport}: policies`, () => {
    it("lists the reference policies", T, async () => {
      const policies = await clientOf(f, transport).listPolicies();
      const names = new Set(policies.map((p) => p.name));
      for (const preset of ["paper-2x2", "paper-6x6"]) {
        for (const role of ["invader", "defender"]) {
          for (const algo of ["nash", "random", "minimax-q", "wolf-phc", "q-learning"]) {
            assert.ok(names.has(`${preset}/${role}/${algo}`), `${preset}/${role}/${algo}`);
          }
        }
      }
      const p = policies.find((x) => x.name === "paper-6x6/defender/minimax-q");
      assert.equal(p?.role, "defender");
      assert.equal(p?.reference, true);
      assert.equal(p?.algorithm, "minimax-q");
      assert.equal(typeof p?.exploitability, "number");
      assert.equal(typeof p?.parameters, "object");
    });

    it("gets a policy by name and by id, with its document", T, async () => {
      const c = clientOf(f, transport);
      const byName = await c.getPolicy("paper-6x6/defender/minimax-q");
      assert.equal(byName.policy.name, "paper-6x6/defender/minimax-q");
      assert.equal(byName.document["format"], "territory-policy/v1");
      const byId = await c.getPolicy(byName.policy.id);
      assert.deepEqual(byId.policy, byName.policy);
    });

    it("uploads a policy document under a new name", T, async () => {
      const c = clientOf(f, transport);
      const { policy, document } = await c.getPolicy("paper-2x2/defender/nash");
      const name = `node-test/${transport}/defender/nash-copy`;
      const stored = await c.uploadPolicy(name, document);
      assert.equal(stored.name, name);
      assert.equal(stored.role, "defender");
      assert.equal(stored.reference, false);
      assert.equal(stored.hash, policy.hash);
      assert.equal((await c.getPolicy(name)).policy.id, stored.id);
      await assert.rejects(c.uploadPolicy(name, document), (e: TerritoryError) => e.code === "policy_exists");
    });
  });

  describe(`${transport}: trainings`, () => {
    it("starts a job, follows it to its end and gets it", T, async () => {
      const c = clientOf(f, transport);
      const job = await c.startTraining({
        preset: "paper-2x2",
        defender: "minimax-q",
        invader: { algorithm: "wolf-phc", params: { exploration: 0.1 } },
        iterations: 3000,
        seed: 5,
        evalEvery: 1000,
        evalEpisodes: 20,
      });
      assert.match(job.id, /^t_/);
      assert.equal(job.game, "paper-2x2");
      assert.equal(job.iterations, 3000);
      assert.deepEqual(job.invader, { algorithm: "wolf-phc", params: { exploration: 0.1 } });
      assert.deepEqual(job.defender, { algorithm: "minimax-q", params: {} });

      const seen: Training[] = [];
      for await (const t of c.watchTraining(job.id)) seen.push(t);
      assert.ok(seen.length >= 1);
      const last = seen.at(-1) as Training;
      assert.equal(last.status, "finished");
      assert.ok(isFinal(last));
      assert.ok(seen.slice(0, -1).every((t) => !isFinal(t)), "only the last event is final");
      assert.equal(last.done, 3000);
      assert.equal(last.curve.length, 4);
      assert.deepEqual(
        last.curve.map((p) => p.iteration),
        [0, 1000, 2000, 3000],
      );
      assert.equal(last.curve[0]?.defender_start.length, 2);
      assert.match(last.defender_policy ?? "", /^pol_/);
      assert.match(last.invader_policy ?? "", /^pol_/);
      assert.equal(last.error, null);

      const got = await c.getTraining(job.id);
      assert.deepEqual(got, last);
      assert.ok((await c.listTrainings()).some((t) => t.id === job.id));
      assert.deepEqual(await c.waitTraining(job.id, { timeoutMs: 30_000 }), last);
      // The trained policies can be seated.
      assert.equal((await c.getPolicy(last.defender_policy as string)).policy.role, "defender");
    });

    it("a job without a seed runs with one the server draws; a seed given is kept, 0 too", T, async () => {
      const c = clientOf(f, transport);
      const start = (seed?: number) =>
        c.startTraining({
          preset: "paper-2x2",
          defender: "random",
          invader: "random",
          iterations: 10,
          evalEpisodes: 1,
          seed,
        });
      const drawn = [await start(), await start()];
      // Two draws of a 64-bit seed agree with a chance far below 2^-50.
      assert.notEqual(drawn[0]?.seed, drawn[1]?.seed);
      const given = [await start(0), await start(7)];
      assert.deepEqual(given.map((j) => j.seed), [0, 7]);
      for (const j of [...drawn, ...given]) {
        const done = await c.waitTraining(j.id, { timeoutMs: 30_000 });
        assert.equal(done.seed, j.seed);
      }
    });

    it("takes the ALGO:key=value learner form", T, async () => {
      const c = clientOf(f, transport);
      const job = await c.startTraining({
        defender: "q-learning:exploration=0.3",
        invader: "random",
        iterations: 500,
        seed: 1,
        evalEpisodes: 5,
      });
      assert.deepEqual(job.defender, { algorithm: "q-learning", params: { exploration: 0.3 } });
      const done = await c.waitTraining(job.id, { timeoutMs: 30_000 });
      assert.equal(done.status, "finished");
    });

    it("stops following when the signal aborts", T, async () => {
      const c = clientOf(f, transport);
      const job = await c.startTraining({ defender: "minimax-q", invader: "minimax-q", iterations: 200, seed: 2 });
      const controller = new AbortController();
      controller.abort();
      await assert.rejects(
        (async () => {
          for await (const _ of c.watchTraining(job.id, { signal: controller.signal })) {
            // nothing
          }
        })(),
        (e: TerritoryError) => e.code === "aborted",
      );
      await c.waitTraining(job.id, { timeoutMs: 30_000 });
    });
  });
}

describe("both transports give the same results", () => {
  it("the same seed and actions play the same match", T, async () => {
    const strip = <T extends object>(x: T, ...keys: string[]) =>
      Object.fromEntries(Object.entries(x).filter(([k]) => !keys.includes(k)));
    const runs = [];
    for (const c of f.clients) {
      const m = await c.createMatch({ preset: "paper-6x6", invader: "remote", defender: "random", seed: 42, reproducible: true });
      const steps = [];
      for (const a of ["right", "down", "right", "down", "down", "right", "down", "right"] as const) {
        const r = await c.step(m.id, m.token, a);
        steps.push(r);
        if (r.done) {
          await c.reset(m.id, m.token);
        }
      }
      const match = await c.getMatch(m.id);
      const replay = await c.replay(m.id);
      await c.closeMatch(m.id, m.token);
      runs.push({
        observation: m.observation,
        steps,
        match: strip(match, "id", "created_at_ms", "updated_at_ms"),
        replay: strip(replay, "id"),
      });
    }
    assert.deepEqual(runs[0], runs[1]);
  });

  it("the same presets, solutions and policies", T, async () => {
    const [rest, grpc] = f.clients as [typeof f.rest, typeof f.grpc];
    assert.deepEqual(await rest.listPresets(), await grpc.listPresets());
    assert.deepEqual(await rest.solution("paper-6x6"), await grpc.solution("paper-6x6"));
    assert.deepEqual(await rest.solution({ game: SMALL }), await grpc.solution({ game: SMALL }));
    const name = "paper-6x6/invader/wolf-phc";
    assert.deepEqual(await rest.getPolicy(name), await grpc.getPolicy(name));
  });

  it("the same training run from the same seed", T, async () => {
    const curves = [];
    for (const c of f.clients) {
      const job = await c.startTraining({
        defender: "wolf-phc",
        invader: "minimax-q",
        iterations: 2000,
        seed: 11,
        evalEvery: 500,
        evalEpisodes: 10,
      });
      const done = await c.waitTraining(job.id, { timeoutMs: 30_000 });
      curves.push(done.curve);
    }
    assert.deepEqual(curves[0], curves[1]);
  });
});
