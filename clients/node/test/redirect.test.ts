/**
 * Redirects to the owning replica, against a real server behind redirecting fronts
 * (`helpers/front.ts`): a REST front answering every request with `307` and the same
 * path on the server, a gRPC front failing every call with UNAVAILABLE and the server's
 * address in the trailing metadata. The clients are pointed at the fronts only: what
 * works, works because the client followed the redirect, with the seat and admin tokens,
 * and sticks to the owner afterwards. A front pointing at itself is a redirect loop.
 */

import assert from "node:assert/strict";
import { randomUUID } from "node:crypto";
import { after, before, describe, it } from "node:test";

import {
  type Action,
  type CompeteAgent,
  GrpcClient,
  type Observation,
  RestClient,
  type StepResult,
  type TerritoryClient,
  TerritoryError,
  type TournamentEvent,
  policyDocument,
} from "../src/index.js";
import { agent as greedy } from "../examples/agent.js";
import { competeOverStream } from "../src/compete.js";
import { type GrpcFront, OWNER_ID, type RestFront, grpcFront, restFront } from "./helpers/front.js";
import { useServer } from "./helpers/fixture.js";
import { startServer } from "./helpers/server.js";

const ADMIN = "redirect-admin";
const f = useServer({ env: { TERRITORY_ADMIN_TOKEN: ADMIN } });

/** No test may hang the run. */
const T = { timeout: 60_000 };

/** A redirecting front to the server, one pointing at itself, of each transport. */
let rest: RestFront;
let restLoop: RestFront;
let grpcF: GrpcFront;
let grpcLoop: GrpcFront;

before(async () => {
  rest = await restFront(() => f.server.http);
  restLoop = await restFront((self) => self.url);
  grpcF = await grpcFront(() => ({ grpc: f.server.grpc, http: f.server.http }));
  grpcLoop = await grpcFront((self) => ({ grpc: self.address, http: `http://${self.address}` }));
});

/** The clients of the fronts the tests made, closed at the end. */
const opened: TerritoryClient[] = [];

after(async () => {
  for (const c of opened) c.close();
  await rest?.close();
  await restLoop?.close();
  grpcF?.close();
  grpcLoop?.close();
});

/** A client of a front, closed at the end of the file. */
function through<C extends TerritoryClient>(client: C): C {
  opened.push(client);
  return client;
}

/** The front's requests whose path contains `part`. */
const requestsAbout = (front: RestFront, part: string) => front.requests.filter((r) => r.url.includes(part));

/** Expects `p` to reject with a TerritoryError of this code. */
async function refused(p: Promise<unknown>, code: string): Promise<TerritoryError> {
  let caught: TerritoryError | undefined;
  await assert.rejects(p, (e: unknown) => {
    assert.ok(e instanceof TerritoryError, String(e));
    assert.equal(e.code, code, `${e.code}: ${e.message}`);
    caught = e;
    return true;
  });
  return caught as TerritoryError;
}

/** Plays the invader with the greedy agent until the episode ends; the last result. */
async function playOut(step: (a: Action) => Promise<StepResult>, first: Observation): Promise<StepResult> {
  let obs = first;
  for (let i = 0; i < 200; i++) {
    const result = await step(greedy(obs));
    if (result.done) return result;
    obs = result.observation;
  }
  assert.fail("the episode did not end within 200 steps");
}

const unique = (prefix: string) => `tests/node/redirect/${prefix}/${randomUUID().slice(0, 8)}`;

describe("REST: a 307 to the owner", () => {
  it("creates a match and plays it to its end through the front", T, async () => {
    const c = through(new RestClient(rest.url, { timeoutMs: 30_000 }));
    const m = await c.createMatch({ invader: "remote", defender: "minimax-q", seed: 7 });
    assert.match(m.id, /^m_/);
    const create = requestsAbout(rest, "/v1/matches").find((r) => r.method === "POST" && r.url === "/v1/matches");
    assert.ok(create, "the front saw the create");
    assert.deepEqual(JSON.parse(create.body).defender, { policy: "paper-6x6/defender/minimax-q" }, "the body went to the front");
    const last = await playOut((a) => c.step(m.id, m.token, a), m.observation);
    assert.ok(last.outcome !== null);
    assert.equal(last.observation.done, true);
    const seen = await c.getMatch(m.id);
    assert.equal(seen.score.episodes, 1);
    // The same match, straight from the server.
    assert.deepEqual((await f.rest.getMatch(m.id)).score, seen.score);
    assert.equal((await c.closeMatch(m.id, m.token)).status, "closed");
  });

  it("re-sends the seat token and the admin token to the owner", T, async () => {
    const m = await f.rest.createMatch({ invader: "remote", defender: "random", seed: 3 });
    // A fresh client each time, so that each request is redirected.
    const fresh = () => through(new RestClient(rest.url, { timeoutMs: 30_000 }));
    const before = rest.requests.length;
    const result = await fresh().step(m.id, m.token, greedy(m.observation));
    assert.equal(result.observation.step, 1, "the owner took the step, which needs the token");
    const step = rest.requests[before];
    assert.equal(step?.headers["authorization"], `Bearer ${m.token}`);
    // The owner saw a token, the wrong one: not `missing_token`.
    const e = await refused(fresh().step(m.id, "not-a-token", "up"), "invalid_token");
    assert.equal(e.httpStatus, 401);
    // The admin token as well.
    const doc = policyDocument({ game: (await f.rest.getPreset("paper-6x6")).game, role: "invader", probabilities: {} });
    await refused(fresh().uploadPolicy(unique("none"), doc), "admin_token_required");
    const name = unique("admin");
    assert.equal((await fresh().uploadPolicy(name, doc, { adminToken: ADMIN })).name, name);
    const upload = rest.requests.filter((r) => r.method === "POST" && r.url === "/v1/policies").at(-1);
    assert.equal(upload?.headers["x-admin-token"], ADMIN);
    await f.rest.closeMatch(m.id, m.token);
  });

  it("a match sticks to its owner: the front sees only its first request", T, async () => {
    const c = through(new RestClient(rest.url, { timeoutMs: 30_000 }));
    const m = await c.createMatch({ invader: "remote", defender: "minimax-q", seed: 11 });
    const path = `/v1/matches/${m.id}`;
    let result = await c.step(m.id, m.token, greedy(m.observation));
    assert.equal(requestsAbout(rest, path).length, 1, "the first step was redirected");
    for (let i = 0; i < 3 && !result.done; i++) result = await c.step(m.id, m.token, greedy(result.observation));
    await c.getMatch(m.id);
    await c.replay(m.id);
    await c.closeMatch(m.id, m.token);
    assert.deepEqual(
      requestsAbout(rest, path).map((r) => `${r.method} ${r.url}`),
      [`POST ${path}/step`],
      "every later request on the match went to the owner",
    );
    // Another match is redirected on its own first request.
    const other = await c.createMatch({ invader: "remote", defender: "random", seed: 12 });
    await c.getMatch(other.id);
    await c.getMatch(other.id);
    assert.equal(requestsAbout(rest, `/v1/matches/${other.id}`).length, 1);
    await c.closeMatch(other.id, other.token);
  });

  it("a batch sticks to its owner too", T, async () => {
    const c = through(new RestClient(rest.url, { timeoutMs: 30_000 }));
    const created = await c.createBatch({ role: "invader", opponent: "minimax-q", numMatches: 4, seed: 1 });
    const id = created.batch.id;
    let columns = created.observations;
    for (let k = 0; k < 5; k++) columns = await c.stepBatch(id, created.token, columns.invader.map(() => 3));
    assert.equal((await c.getBatch(id)).steps, 5);
    await c.closeBatch(id, created.token);
    assert.deepEqual(
      requestsAbout(rest, `/v1/batches/${id}`).map((r) => `${r.method} ${r.url}`),
      [`POST /v1/batches/${id}/step`],
    );
  });

  it("a redirect loop ends with elsewhere after 3 redirects", T, async () => {
    const c = through(new RestClient(restLoop.url, { timeoutMs: 30_000 }));
    const e = await refused(c.step("m_0123456789abcdef", "some-token", "up"), "elsewhere");
    assert.equal(e.transport, "rest");
    assert.equal(e.httpStatus, 307);
    assert.match(e.message, /after following 3 redirects/);
    assert.ok(e.message.includes(OWNER_ID), e.message);
    // The first request and three redirects, every one with the token.
    assert.equal(restLoop.requests.length, 4);
    for (const r of restLoop.requests) {
      assert.equal(r.url, "/v1/matches/m_0123456789abcdef/step");
      assert.equal(r.headers["authorization"], "Bearer some-token");
      assert.deepEqual(JSON.parse(r.body), { action: "up" });
    }
  });
});

describe("gRPC: UNAVAILABLE with the owner's address", () => {
  it("retries a unary call once on the owner", T, async () => {
    const c = through(new GrpcClient(grpcF.address, { timeoutMs: 30_000 }));
    const before = grpcF.calls.length;
    const presets = await c.listPresets();
    assert.ok(presets.some((p) => p.name === "paper-6x6"));
    assert.deepEqual(grpcF.calls.slice(before), ["Games/ListPresets"]);
    // A match over unary calls: the seat token goes with the retried call.
    const m = await c.createMatch({ invader: "remote", defender: "minimax-q", seed: 7 });
    const last = await playOut((a) => c.step(m.id, m.token, a), m.observation);
    assert.ok(last.outcome !== null);
    await refused(through(new GrpcClient(grpcF.address)).step(m.id, "not-a-token", "up"), "invalid_token");
    await c.closeMatch(m.id, m.token);
    // Sticky: the first step was redirected, the rest of the match went to the owner.
    assert.deepEqual(grpcF.calls.slice(before), [
      "Games/ListPresets",
      "Matches/CreateMatch",
      "Matches/Step",
      "Matches/Step", // the other client's
    ]);
  });

  it("reopens a Play stream on the owner with the same join, and plays the match to its end", T, async () => {
    const c = through(new GrpcClient(grpcF.address, { timeoutMs: 30_000 }));
    for (const tokenInMetadata of [false, true]) {
      const m = await f.grpc.createMatch({ invader: "remote", defender: "minimax-q", seed: 5 });
      const before = grpcF.calls.length;
      const session = await c.play(m.id, m.token, { tokenInMetadata });
      assert.equal(session.matchId, m.id);
      assert.deepEqual(session.observation, m.observation);
      const last = await playOut((a) => session.act(a), session.observation);
      assert.ok(last.outcome !== null);
      assert.equal((await session.close()).status, "closed");
      assert.deepEqual(grpcF.calls.slice(before), ["Matches/Play"]);
    }
  });

  it("reopens a PlayBatch stream on the owner, and later calls on the batch go there", T, async () => {
    const c = through(new GrpcClient(grpcF.address, { timeoutMs: 30_000 }));
    const before = grpcF.calls.length;
    const session = await c.playBatch({ role: "invader", opponent: "minimax-q", numMatches: 4, seed: 1 });
    const columns = await session.step([3, 3, 3, 3]);
    assert.deepEqual(columns.entry, ["moved", "moved", "moved", "moved"]);
    assert.equal((await c.getBatch(session.batchId)).steps, 1);
    // Another client steps the batch over a stream that joins it: reopened on the owner too.
    const other = through(new GrpcClient(grpcF.address, { timeoutMs: 30_000 }));
    assert.deepEqual((await other.stepBatch(session.batchId, session.token, [3, 3, 3, 3])).step, [2, 2, 2, 2]);
    assert.equal((await session.close()).open_matches, 0);
    assert.deepEqual(grpcF.calls.slice(before), ["Batches/PlayBatch", "Batches/PlayBatch"]);
  });

  it("a redirect to the front itself ends with elsewhere after one retry", T, async () => {
    const c = through(new GrpcClient(grpcLoop.address, { timeoutMs: 30_000 }));
    const unary = await refused(c.getMatch("m_0123456789abcdef"), "elsewhere");
    assert.equal(unary.transport, "grpc");
    assert.equal(unary.grpcCode, 14);
    assert.deepEqual(grpcLoop.calls, ["Matches/GetMatch"], "the front named itself: not called again");
    const stream = await refused(c.play("m_0123456789abcdef", "t"), "elsewhere");
    assert.equal(stream.transport, "stream");
    assert.equal(stream.grpcCode, 14);
    // A front that sends to another one, which redirects again: one retry, no second hop.
    const hop = await grpcFront(() => ({ grpc: grpcLoop.address, http: `http://${grpcLoop.address}` }));
    try {
      const c2 = through(new GrpcClient(hop.address, { timeoutMs: 30_000 }));
      await refused(c2.listPresets(), "elsewhere");
      assert.deepEqual(hop.calls, ["Games/ListPresets"]);
      assert.deepEqual(grpcLoop.calls, ["Matches/GetMatch", "Matches/Play", "Games/ListPresets"]);
    } finally {
      hop.close();
    }
  });
});

describe("an owner that cannot be reached", () => {
  it("is forgotten: the call fails, and the next one starts at the client's address again", T, async () => {
    const owner = await startServer();
    const front = await restFront(() => owner.http);
    const gfront = await grpcFront(() => ({ grpc: owner.grpc, http: owner.http }));
    try {
      const r = through(new RestClient(front.url, { timeoutMs: 30_000 }));
      const g = through(new GrpcClient(gfront.address, { timeoutMs: 30_000 }));
      const m = await r.createMatch({ invader: "remote", defender: "random", seed: 1 });
      await r.getMatch(m.id);
      await g.getMatch(m.id);
      await r.getMatch(m.id);
      await g.getMatch(m.id);
      assert.equal(requestsAbout(front, m.id).length, 1, "remembered");
      assert.deepEqual(gfront.calls, ["Matches/GetMatch"], "remembered");
      await owner.stop();
      await refused(r.getMatch(m.id), "connection_failed");
      await refused(g.getMatch(m.id), "unavailable");
      assert.equal(requestsAbout(front, m.id).length, 1, "the failed call went to the owner");
      assert.deepEqual(gfront.calls, ["Matches/GetMatch"]);
      // Forgotten: the front is asked again (and sends to the owner, still down).
      await refused(r.getMatch(m.id), "connection_failed");
      await refused(g.getMatch(m.id), "unavailable");
      assert.equal(requestsAbout(front, m.id).length, 2);
      assert.deepEqual(gfront.calls, ["Matches/GetMatch", "Matches/GetMatch"]);
    } finally {
      await owner.stop();
      await front.close();
      gfront.close();
    }
  });
});

describe("a tournament through the fronts", () => {
  it("a remote entrant competes over each transport, and the events follow the redirect", { timeout: 120_000 }, async () => {
    const created = await f.rest.createTournament({
      episodes: 2,
      seed: 1,
      moveDeadlineMs: 2000,
      graceMs: 30_000,
      entrants: [{ name: "mq", policy: "minimax-q" }, { name: "g", remote: true }, { name: "r", remote: true }],
      adminToken: ADMIN,
    });
    const restClient = through(new RestClient(rest.url, { timeoutMs: 30_000 }));
    const grpcClient = through(new GrpcClient(grpcF.address, { timeoutMs: 30_000 }));
    const agent: CompeteAgent = (observation, context) => greedy(observation, context.game);
    const collect = async (c: TerritoryClient) => {
      const out: TournamentEvent[] = [];
      for await (const e of c.watchTournament(created.id)) out.push(e);
      return out;
    };
    const before = grpcF.calls.length;
    const watched = Promise.all([
      collect(through(new RestClient(rest.url, { timeoutMs: 30_000 }))),
      collect(through(new GrpcClient(grpcF.address, { timeoutMs: 30_000 }))),
    ]);
    // The gRPC entrant opens its Compete stream first thing: the stream itself is redirected.
    const stream = await grpcClient.competeStream(created.id, created.tokens["g"]!);
    assert.equal(stream.entrant, "g");
    const { game } = await f.rest.getTournament(created.id);
    const [g, r] = await Promise.all([
      competeOverStream(grpcClient, stream, game, agent),
      restClient.compete(created.id, created.tokens["r"]!, agent),
    ]);
    const calls = grpcF.calls.slice(before);
    assert.ok(calls.includes("Tournaments/Compete"), calls.join(", "));
    assert.ok(calls.includes("Tournaments/WatchTournament"), calls.join(", "));
    for (const s of [g, r]) {
      assert.equal(s.status, "finished");
      assert.equal(s.matches.length, 4);
      for (const m of s.matches) assert.equal(m.episodes, 2);
    }
    for (const events of await watched) {
      const last = events.at(-1);
      assert.ok(last?.type === "tournament" && last.tournament.status === "finished", JSON.stringify(last));
    }
    // Every match the REST entrant played was redirected once, on its first request.
    for (const m of r.matches) assert.equal(requestsAbout(rest, `/v1/matches/${m.match.match_id}`).length, 1);
  });
});
