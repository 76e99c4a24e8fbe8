/**
 * Tournaments over both transports against a real server: a whole tournament with policy
 * entrants, a learner and two remote entrants that `compete` plays at the same time, one
 * over the gRPC Compete stream and one over REST; its events; the errors; cancelling;
 * an entrant that leaves; the REST entrant's presence during long matches.
 */

import assert from "node:assert/strict";
import { describe, it } from "node:test";

import {
  type CompeteAgent,
  type CompeteMatchResult,
  type CompeteSummary,
  type EntrantArg,
  RestClient,
  type TerritoryClient,
  TerritoryError,
  type Tournament,
  type TournamentEvent,
  type TournamentMatch,
  isTournamentOver,
  observationOf,
} from "../src/index.js";
import { agent as greedy } from "../examples/agent.js";
import { TRANSPORTS, clientOf, useServer } from "./helpers/fixture.js";

const f = useServer();

/** No test may hang the run. */
const T = { timeout: 120_000 };

/** The greedy example agent, told the grid's size. */
const agent: CompeteAgent = (observation, context) => greedy(observation, context.game);

const sleep = (ms: number) => new Promise((resolve) => setTimeout(resolve, ms));

/** Collects a tournament's events until the stream ends. */
async function collect(c: TerritoryClient, id: string): Promise<TournamentEvent[]> {
  const out: TournamentEvent[] = [];
  for await (const e of c.watchTournament(id)) out.push(e);
  return out;
}

/** Polls until `check` holds of the tournament. */
async function until(c: TerritoryClient, id: string, check: (t: Tournament) => boolean, ms = 60_000): Promise<Tournament> {
  const end = Date.now() + ms;
  for (;;) {
    const t = await c.getTournament(id);
    if (check(t)) return t;
    if (Date.now() > end) assert.fail(`tournament ${id} is ${t.status} after ${ms} ms`);
    await sleep(50);
  }
}

/** Expects `p` to reject with a TerritoryError of this code, over this transport. */
async function refused(
  p: Promise<unknown>,
  code: string,
  want: { http?: number; grpc?: number; transport?: string } = {},
): Promise<TerritoryError> {
  let caught: TerritoryError | undefined;
  await assert.rejects(p, (e: unknown) => {
    assert.ok(e instanceof TerritoryError, String(e));
    assert.equal(e.code, code, `${e.code}: ${e.message}`);
    if (want.transport !== undefined) assert.equal(e.transport, want.transport);
    if (want.http !== undefined && e.transport === "rest") assert.equal(e.httpStatus, want.http);
    if (want.grpc !== undefined && e.transport !== "rest") assert.equal(e.grpcCode, want.grpc);
    caught = e;
    return true;
  });
  return caught as TerritoryError;
}

const E = 3;
const ENTRANTS: EntrantArg[] = [
  { name: "mq", policy: "minimax-q" },
  { name: "x", defender: "paper-6x6/defender/nash", invader: "paper-6x6/invader/random" },
  { name: "w", learner: { algorithm: "wolf-phc", iterations: 20000 } },
  { name: "g", remote: true },
  { name: "r", remote: true },
];
const N = ENTRANTS.length;

describe("a tournament played by two remote entrants at once, over gRPC and over REST", () => {
  let id = "";

  it("finishes, with every remote match played and the standings counting them", T, async () => {
    const created = await f.rest.createTournament({
      preset: "paper-6x6",
      episodes: E,
      seed: 1,
      moveDeadlineMs: 2000,
      graceMs: 30_000,
      entrants: ENTRANTS,
    });
    id = created.id;
    assert.match(id, /^tr_/);
    assert.equal(created.status, "pending");
    assert.deepEqual(
      created.entrants.map((e) => [e.name, e.kind, e.token === null]),
      [
        ["mq", "policy", true],
        ["x", "policy", true],
        ["w", "learner", true],
        ["g", "remote", false],
        ["r", "remote", false],
      ],
    );
    assert.deepEqual(Object.keys(created.tokens), ["g", "r"]);

    const watched = Promise.all([collect(f.rest, id), collect(f.grpc, id)]);
    const started: Record<string, TournamentMatch[]> = { g: [], r: [] };
    const ended: Record<string, CompeteMatchResult[]> = { g: [], r: [] };
    const hooks = (who: "g" | "r") => ({
      onMatchStarted: (m: TournamentMatch) => started[who]!.push(m),
      onMatchEnded: (m: CompeteMatchResult) => ended[who]!.push(m),
    });
    const [g, r] = await Promise.all([
      f.grpc.compete(id, created.tokens["g"]!, agent, hooks("g")),
      f.rest.compete(id, created.tokens["r"]!, agent, hooks("r")),
    ]);
    const [restEvents, grpcEvents] = await watched;

    const check = (s: CompeteSummary, who: "g" | "r") => {
      assert.equal(s.tournament_id, id);
      assert.equal(s.entrant, who);
      assert.equal(s.status, "finished");
      assert.equal(s.tournament.status, "finished");
      // Every other entrant, once in each role.
      assert.equal(s.matches.length, 2 * (N - 1), JSON.stringify(s.matches));
      const others = ENTRANTS.map((e) => e.name).filter((n) => n !== who);
      for (const role of ["invader", "defender"] as const) {
        assert.deepEqual(s.matches.filter((m) => m.match.role === role).map((m) => m.match.opponent).sort(), others.sort());
      }
      for (const m of s.matches) {
        assert.equal(m.match.tournament_id, id);
        assert.match(m.match.match_id, /^m_/);
        assert.equal(m.match.episodes, E);
        assert.equal(m.match.move_deadline_ms, 2000);
        assert.equal(m.status, "finished", JSON.stringify(m));
        assert.equal(m.episodes, E);
        assert.equal(m.forfeited_by, null);
        assert.ok(m.moves >= E, JSON.stringify(m));
        assert.equal(typeof m.mean_distance, "number");
      }
      assert.equal(s.moves, s.matches.reduce((sum, m) => sum + m.moves, 0));
      assert.deepEqual(started[who], s.matches.map((m) => m.match));
      assert.deepEqual(ended[who], s.matches);
    };
    check(g, "g");
    check(r, "r");
    // The two remote entrants met twice, once in each role, in the same matches.
    const gr = g.matches.filter((m) => m.match.opponent === "r").map((m) => m.match.match_id).sort();
    const rg = r.matches.filter((m) => m.match.opponent === "g").map((m) => m.match.match_id).sort();
    assert.equal(gr.length, 2);
    assert.deepEqual(gr, rg);

    // The standings: (n-1)*E episodes per role for everyone, none forfeited.
    const t = await f.grpc.getTournament(id);
    assert.equal(t.status, "finished");
    // Every pairing stored, none failed (a failure would be a fault of the server).
    assert.deepEqual(t.progress, { done: N * (N - 1), total: N * (N - 1), failed: 0 });
    assert.equal(t.episodes, E);
    assert.equal(t.seed, 1);
    assert.equal(t.grace_ms, 30_000);
    assert.equal(t.game_name, "paper-6x6");
    assert.equal(t.game.width, 6);
    assert.equal(typeof t.nash_distance, "number");
    for (const role of ["defender", "invader"] as const) {
      const rows = t.standings[role];
      assert.deepEqual(rows.map((s) => s.name).sort(), ENTRANTS.map((e) => e.name).sort());
      for (const s of rows) {
        assert.equal(s.episodes, (N - 1) * E, `${role} ${s.name}`);
        assert.equal(s.forfeits, 0, `${role} ${s.name}`);
        assert.equal(typeof s.mean_distance, "number");
        assert.ok(s.ci95 === null || s.ci95[0] <= s.ci95[1]);
      }
      // The remote rows agree with what compete saw.
      for (const s of [g, r]) {
        const row = rows.find((x) => x.name === s.entrant)!;
        const mine = s.matches.filter((m) => m.match.role === role);
        const total = mine.reduce((sum, m) => sum + (m.mean_distance as number) * m.episodes, 0);
        assert.ok(Math.abs((row.mean_distance as number) - total / ((N - 1) * E)) < 1e-9, `${role} ${s.entrant}`);
        assert.equal(row.timeouts, mine.reduce((sum, m) => sum + m.timeouts, 0));
        assert.equal(row.exploitability, null);
      }
    }
    const remote = t.entrants.filter((e) => e.kind === "remote");
    assert.deepEqual(remote.map((e) => [e.name, e.defender, e.invader]), [["g", null, null], ["r", null, null]]);
    const learner = t.entrants.find((e) => e.name === "w")!;
    assert.equal(learner.kind, "learner");
    assert.match(learner.defender ?? "", /^pol_/);
    assert.equal(typeof learner.exploitability.invader, "number");
    assert.deepEqual(t.pairwise.entrants, ENTRANTS.map((e) => e.name));
    t.pairwise.mean_distance.forEach((row, d) =>
      row.forEach((cell, i) => assert.equal(cell === null, d === i, `pairwise[${d}][${i}]`)),
    );

    // The events: the same over both transports (from when both followed); the tournament
    // first and last (final), a match_finished per pairing, a match_started per pairing
    // with a remote entrant.
    const [long, short] = restEvents.length >= grpcEvents.length ? [restEvents, grpcEvents] : [grpcEvents, restEvents];
    assert.deepEqual(long.slice(long.length - short.length + 1), short.slice(1));
    const first = restEvents[0];
    const last = restEvents.at(-1);
    assert.equal(first?.type, "tournament");
    assert.ok(last?.type === "tournament" && last.tournament.status === "finished", JSON.stringify(last).slice(0, 200));
    assert.deepEqual(last.tournament.standings, t.standings);
    assert.deepEqual(last.tournament.progress, t.progress);
    // Followed from before play began (pending: the learner trains), nothing is missed;
    // else the first event may be a view up to 200 ms old (the server republishes it at
    // most that often), and the pairings stored before the stream began are not in it.
    const fromStart = first.type === "tournament" && first.tournament.status === "pending";
    const finished = restEvents.flatMap((e) => (e.type === "match_finished" ? [e.pairing] : []));
    if (fromStart) assert.equal(finished.length, N * (N - 1));
    else assert.ok(finished.length <= N * (N - 1));
    assert.equal(new Set(finished.map((p) => p.pairing)).size, finished.length);
    for (const p of finished) {
      assert.equal(p.tournament_id, id);
      assert.match(p.match_id ?? "", /^m_/);
      assert.equal(p.result?.episodes, E);
      assert.equal(p.result?.forfeited_by, null);
      assert.equal(p.result?.error, null);
    }
    const startedEvents = restEvents.flatMap((e) => (e.type === "match_started" ? [e.pairing] : []));
    for (const p of startedEvents) {
      assert.ok([p.defender, p.invader].some((n) => n === "g" || n === "r"), JSON.stringify(p));
      assert.equal(p.result, null);
    }
    const remoteMatches = new Map([...g.matches, ...r.matches].map((m) => [m.match.match_id, m]));
    assert.equal(remoteMatches.size, 2 * 2 * (N - 1) - 2);
    if (fromStart) assert.deepEqual(new Set(startedEvents.map((p) => p.match_id)), new Set(remoteMatches.keys()));
    for (const p of startedEvents) assert.ok(remoteMatches.has(p.match_id ?? ""), JSON.stringify(p));
    for (const p of finished.filter((p) => remoteMatches.has(p.match_id ?? ""))) {
      const m = remoteMatches.get(p.match_id!)!;
      assert.equal(p.pairing, m.match.pairing);
      assert.ok(Math.abs((p.result?.mean_distance as number) - (m.mean_distance as number)) < 1e-9);
    }
  });

  it("looks the same over both transports, in the list too", T, async () => {
    const [a, b] = await Promise.all([f.rest.getTournament(id), f.grpc.getTournament(id)]);
    assert.deepEqual(a, b);
    for (const c of f.clients) {
      const list = await c.listTournaments({ limit: 500 });
      assert.deepEqual(
        list.find((x) => x.id === id),
        a,
        c.transport,
      );
      assert.ok((await c.listTournaments({ limit: 1 })).length === 1);
    }
  });

  for (const transport of TRANSPORTS) {
    it(`${transport}: a finished tournament's events are its final state; waitTournament returns it`, T, async () => {
      const c = clientOf(f, transport);
      const events = await collect(c, id);
      assert.equal(events.length, 1);
      assert.equal(events[0]?.type, "tournament");
      const t = await c.waitTournament(id, { timeoutMs: 10_000 });
      assert.equal(t.status, "finished");
    });

    it(`${transport}: compete after the end is refused with tournament_over`, T, async () => {
      const c = clientOf(f, transport);
      const t = await c.listTournaments();
      assert.ok(t.some((x) => x.id === id));
      await refused(c.compete(id, "whatever", agent), "tournament_over", { http: 409, grpc: 9 });
    });
  }
});

describe("tournament errors, by code", () => {
  const one: EntrantArg[] = [{ name: "mq", policy: "minimax-q" }];
  for (const transport of TRANSPORTS) {
    it(`${transport}: the server's refusals`, T, async () => {
      const c = clientOf(f, transport);
      await refused(c.getTournament("tr_0000000000000000"), "tournament_not_found", { http: 404, grpc: 5 });
      await refused(c.cancelTournament("tr_0000000000000000"), "tournament_not_found", { http: 404, grpc: 5 });
      await refused(c.compete("tr_0000000000000000", "t", agent), "tournament_not_found", { http: 404, grpc: 5 });
      await refused(c.createTournament({ entrants: one }), "too_few_entrants", { http: 400, grpc: 3 });
      await refused(
        c.createTournament({ entrants: [...one, { name: "has space", policy: "nash" }] }),
        "invalid_entrant",
        { http: 400, grpc: 3 },
      );
      await refused(
        c.createTournament({ entrants: [...one, { name: "both", policy: "nash", remote: true }] }),
        "invalid_entrant",
        { http: 400, grpc: 3 },
      );
      await refused(c.createTournament({ entrants: [...one, { name: "none" }] }), "invalid_entrant", {
        http: 400,
        grpc: 3,
      });
      await refused(c.createTournament({ entrants: [...one, { name: "mq", policy: "nash" }] }), "duplicate_entrant", {
        http: 422,
        grpc: 3,
      });
      await refused(
        c.createTournament({ entrants: [...one, { name: "p", policy: "no-such-policy" }] }),
        "policy_not_found",
        { http: 404, grpc: 5 },
      );
      await refused(c.createTournament({ entrants: [...one, { name: "r", remote: true }], episodes: 0 }), "invalid_episodes", {
        http: 400,
        grpc: 3,
      });
      await refused(
        c.createTournament({ entrants: [...one, { name: "w", learner: { algorithm: "wolf-phc", iterations: 0 } }] }),
        "invalid_iterations",
        { http: 400, grpc: 3 },
      );
      await refused(
        c.createTournament({ entrants: [...one, { name: "n", learner: { algorithm: "nash" } }] }),
        "invalid_learner",
        { http: 422, grpc: 3 },
      );
      await refused(
        c.createTournament({
          entrants: [...one, { name: "w", learner: { algorithm: "wolf-phc:no_such_parameter=1" } }],
        }),
        "invalid_learner",
        { http: 422, grpc: 3 },
      );
      await refused(
        c.createTournament({ entrants: [...one, { name: "z", learner: { algorithm: "no-such-algorithm" } }] }),
        "invalid_learner",
        { http: 400, grpc: 3 },
      );
      await refused(
        c.createTournament({
          entrants: [...one, { name: "p", invader: "paper-6x6/invader/nash", defender: "paper-2x2/defender/nash" }],
        }),
        "policy_mismatch",
        { http: 422, grpc: 3 },
      );
      await refused(c.createTournament({ entrants: [...one, { name: "r", remote: true }], preset: "nope" }), "unknown_preset", {
        http: 400,
        grpc: 3,
      });
      // 16 entrants are 240 pairings: at 100000 episodes each, past the server's 20 million.
      const sixteen = Array.from({ length: 16 }, (_, i) => ({ name: `r${i}`, policy: "random" }));
      await refused(c.createTournament({ entrants: sixteen, episodes: 100_000 }), "tournament_too_large", {
        http: 422,
        grpc: 3,
      });
      await refused(c.listTournaments({ limit: 0 }), "invalid_request", { http: 400, grpc: 3 });
    });
  }

  it("a remote entrant's token: invalid_token, wrong_token, missing_token, over both transports", T, async () => {
    const remote = () =>
      f.rest.createTournament({
        episodes: 2,
        graceMs: 60_000,
        entrants: [...one, { name: "me", remote: true }],
      });
    const t = await remote();
    const other = await remote();
    const elsewhere = other.tokens["me"]!; // issued, for the other tournament's entrant
    try {
      await refused(f.rest.nextMatch(t.id, "not-the-token", { waitMs: 10 }), "invalid_token", { http: 401 });
      await refused(f.rest.nextMatch(t.id, elsewhere, { waitMs: 10 }), "wrong_token", { http: 403 });
      await refused(f.rest.nextMatch(t.id, "", { waitMs: 10 }), "missing_token", { http: 401 });
      await refused(f.rest.nextMatch("tr_0000000000000000", "x", { waitMs: 10 }), "tournament_not_found", { http: 404 });
      await refused(f.rest.compete(t.id, "not-the-token", agent), "invalid_token", { http: 401, transport: "rest" });
      await refused(f.rest.compete(t.id, elsewhere, agent), "wrong_token", { http: 403, transport: "rest" });
      await refused(f.grpc.compete(t.id, "not-the-token", agent), "invalid_token", { grpc: 16, transport: "stream" });
      await refused(f.grpc.compete(t.id, elsewhere, agent), "wrong_token", { grpc: 7, transport: "stream" });
      await refused(f.grpc.competeStream(t.id, ""), "missing_token", { grpc: 16, transport: "stream" });
      // gRPC has no long-poll: its entrants play over the Compete stream.
      await refused(f.grpc.nextMatch(t.id, t.tokens["me"]!), "unsupported", { grpc: 12, transport: "grpc" });
      // The right token: the entrant's first match.
      const next = await f.rest.nextMatch(t.id, t.tokens["me"]!, { waitMs: 20_000 });
      assert.equal(next.entrant, "me");
      assert.ok(next.match !== null, JSON.stringify(next));
      assert.equal(next.status, "running");
      assert.equal(next.match.tournament_id, t.id);
      assert.equal(next.match.opponent, "mq");
      assert.equal(next.match.episodes, 2);
      assert.match(next.match.token, /^[0-9a-f]+$/);
      // Asked again, the same match is offered until it is over; `after` skips it.
      assert.deepEqual((await f.rest.nextMatch(t.id, t.tokens["me"]!, { waitMs: 10 })).match, next.match);
      const skipped = await f.rest.nextMatch(t.id, t.tokens["me"]!, { waitMs: 50, after: next.match.match_id });
      assert.equal(skipped.match, null);
      assert.equal(skipped.status, "running");
    } finally {
      await f.rest.cancelTournament(t.id);
      await f.rest.cancelTournament(other.id);
    }
  });

  it("an agent's illegal action rejects compete with illegal_action, over both transports", T, async () => {
    const t = await f.rest.createTournament({
      episodes: 2,
      graceMs: 60_000,
      entrants: [...one, { name: "g", remote: true }, { name: "r", remote: true }],
    });
    try {
      const bad: CompeteAgent = () => "stay"; // paper-6x6 has no `stay`
      await refused(f.grpc.compete(t.id, t.tokens["g"]!, bad), "illegal_action", { transport: "stream" });
      await refused(f.rest.compete(t.id, t.tokens["r"]!, bad), "illegal_action", { transport: "rest" });
    } finally {
      await f.rest.cancelTournament(t.id);
    }
  });
});

describe("cancelling a tournament", () => {
  for (const transport of TRANSPORTS) {
    it(`${transport}: cancels a running tournament; then cancel, next and compete say tournament_over`, T, async () => {
      const c = clientOf(f, transport);
      const t = await c.createTournament({
        episodes: 5,
        graceMs: 60_000,
        entrants: [
          { name: "mq", policy: "minimax-q" },
          { name: "away", remote: true },
        ],
      });
      await until(c, t.id, (x) => x.status === "running");
      // The client created it: it sends the owner token itself. The answer comes at once,
      // cancelling until its work has stopped (or cancelled already), then cancelled.
      const cancelled = await c.cancelTournament(t.id);
      assert.equal(cancelled.id, t.id);
      assert.ok(["cancelling", "cancelled"].includes(cancelled.status), cancelled.status);
      await until(c, t.id, (x) => x.status === "cancelled", 10_000);
      const [a, b] = await Promise.all([f.rest.getTournament(t.id), f.grpc.getTournament(t.id)]);
      assert.equal(a.status, "cancelled");
      assert.deepEqual(a, b);
      // Over: refused (in the instant between its final event and the end of its run on
      // the server, the cancel still answers it, cancelled: asked again).
      for (let i = 0; i < 100; i++) {
        const again = await c.cancelTournament(t.id).catch(() => null);
        if (again === null) break;
        assert.equal(again.status, "cancelled");
        await sleep(20);
      }
      await refused(c.cancelTournament(t.id), "tournament_over", { http: 409, grpc: 9 });
      await refused(f.rest.nextMatch(t.id, t.tokens["away"]!, { waitMs: 10 }), "tournament_over", { http: 409 });
      await refused(c.compete(t.id, t.tokens["away"]!, agent), "tournament_over", { http: 409, grpc: 9 });
    });
  }

  it("entrants competing when it is cancelled: compete ends with the status cancelled", T, async () => {
    const t = await f.grpc.createTournament({
      episodes: 200,
      moveDeadlineMs: 2000,
      graceMs: 60_000,
      entrants: [
        { name: "mq", policy: "minimax-q" },
        { name: "g", remote: true },
        { name: "r", remote: true },
      ],
    });
    const slow: CompeteAgent = async (o, ctx) => {
      await sleep(5);
      return agent(o, ctx);
    };
    const results: CompeteSummary[] = [];
    let playing = 0;
    const both = new Promise<void>((resolve) => {
      const onMatchStarted = () => {
        if (++playing === 2) resolve();
      };
      void Promise.all([
        f.grpc.compete(t.id, t.tokens["g"]!, slow, { onMatchStarted }),
        f.rest.compete(t.id, t.tokens["r"]!, slow, { onMatchStarted }),
      ]).then((s) => results.push(...s));
    });
    await both;
    await sleep(200);
    // Another client than the creator, with the creation's owner token.
    const cancelled = await f.rest.cancelTournament(t.id, { ownerToken: t.owner_token });
    assert.ok(["cancelling", "cancelled"].includes(cancelled.status), cancelled.status);
    const end = Date.now() + 20_000;
    while (results.length < 2 && Date.now() < end) await sleep(20);
    assert.equal(results.length, 2);
    for (const s of results) {
      assert.equal(s.status, "cancelled");
      assert.equal(s.tournament.status, "cancelled");
      assert.ok(s.matches.length >= 1);
      const lastMatch = s.matches.at(-1)!;
      assert.equal(lastMatch.status, "closed", JSON.stringify(lastMatch));
      assert.ok(lastMatch.episodes < 200);
    }
  });
});

describe("remote entrants that leave, or play long matches", () => {
  it("gRPC: an aborted compete rejects with aborted; the entrant then forfeits", T, async () => {
    const t = await f.grpc.createTournament({
      episodes: 50,
      moveDeadlineMs: 200,
      graceMs: 300,
      entrants: [
        { name: "mq", policy: "minimax-q" },
        { name: "x", policy: "random" },
        { name: "g", remote: true },
      ],
    });
    const stop = new AbortController();
    const p = f.grpc.compete(t.id, t.tokens["g"]!, agent, { signal: stop.signal, onMatchStarted: () => stop.abort() });
    await refused(p, "aborted", { transport: "stream" });
    const done = await f.grpc.waitTournament(t.id, { timeoutMs: 60_000 });
    assert.equal(done.status, "finished");
    // Its first match forfeited by timeouts, the others unplayed: forfeited too.
    for (const role of ["defender", "invader"] as const) {
      const row = done.standings[role].find((s) => s.name === "g")!;
      assert.equal(row.forfeits, 2, JSON.stringify(row));
      assert.ok(row.episodes < 2 * 50, JSON.stringify(row));
      for (const other of done.standings[role].filter((s) => s.name !== "g")) assert.equal(other.forfeits, 0);
    }
  });

  it("REST: an entrant whose matches last longer than the grace period is still present", T, async () => {
    // Each match lasts longer than the grace period: the entrant is present all along
    // (compete keeps its next long-poll open while it plays), so nothing is forfeited.
    const t = await f.rest.createTournament({
      episodes: 4,
      moveDeadlineMs: 2000,
      graceMs: 500,
      entrants: [
        { name: "mq", policy: "minimax-q" },
        { name: "r", remote: true },
      ],
    });
    const slow: CompeteAgent = async (o, ctx) => {
      await sleep(40);
      return agent(o, ctx);
    };
    const s = await f.rest.compete(t.id, t.tokens["r"]!, slow);
    assert.equal(s.status, "finished");
    assert.equal(s.matches.length, 2);
    assert.ok(s.seconds > 1, `the matches took ${s.seconds} s`);
    for (const m of s.matches) assert.equal(m.status, "finished", JSON.stringify(m));
    for (const role of ["defender", "invader"] as const) {
      const row = s.tournament.standings[role].find((x) => x.name === "r")!;
      assert.equal(row.forfeits, 0);
      assert.equal(row.episodes, 4);
    }
  });
});

describe("REST compete and the client's time limit", () => {
  it("a step waits for the other remote entrant up to the move deadline, past the client's timeoutMs", T, async () => {
    const quick = new RestClient(f.server.http, { timeoutMs: 250 });
    const t = await f.grpc.createTournament({
      preset: "paper-2x2",
      episodes: 1,
      moveDeadlineMs: 3000,
      entrants: [
        { name: "g", remote: true },
        { name: "r", remote: true },
      ],
    });
    // The gRPC entrant thinks for 600 ms before its first move of each match.
    const thoughtful: CompeteAgent = async (o, ctx) => {
      if (o.step === 0) await sleep(600);
      return agent(o, ctx);
    };
    const [g, r] = await Promise.all([
      f.grpc.compete(t.id, t.tokens["g"]!, thoughtful),
      quick.compete(t.id, t.tokens["r"]!, agent),
    ]);
    for (const s of [g, r]) {
      assert.equal(s.status, "finished");
      assert.equal(s.matches.length, 2);
      for (const m of s.matches) {
        assert.equal(m.status, "finished", JSON.stringify(m));
        assert.equal(m.timeouts, 0);
        assert.equal(m.refused, 0);
      }
    }
    // The client's own calls keep its limit.
    await refused(quick.step("m_0000000000000000", "x", "up", { timeoutMs: 5000 }), "match_not_found", { http: 404 });
  });
});

describe("observationOf", () => {
  it("builds the server's observation from a match", T, async () => {
    for (const c of f.clients) {
      const m = await c.createMatch({ invader: "remote", defender: "minimax-q", seed: 3 });
      assert.deepEqual(observationOf(await c.getMatch(m.id), "invader"), m.observation);
      let obs = m.observation;
      while (!obs.done) {
        const r = await c.step(m.id, m.token, greedy(obs));
        obs = r.observation;
        assert.deepEqual(observationOf(await c.getMatch(m.id), "invader"), obs);
      }
      await c.closeMatch(m.id, m.token);
    }
  });

  it("isTournamentOver", () => {
    assert.equal(isTournamentOver({ status: "running" }), false);
    assert.equal(isTournamentOver({ status: "cancelled" }), true);
  });
});
