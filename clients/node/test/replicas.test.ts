/**
 * Following a resource to its owner between REAL replicas (`helpers/replicas.ts`): two
 * `territory serve` processes, A and B, on one fresh PostgreSQL database per test. What
 * lives in A's memory (a match with a remote seat, a batch, a tournament's coordination)
 * is made with a client of A and played with a client of B only: B answers 307 (REST) or
 * UNAVAILABLE (gRPC) naming A, the client follows it with the seat or entrant token and
 * sends the resource's later requests to A directly. Each replica's `/metrics` counts
 * what it answered by route and status: the tests read what reached B and what A served.
 * The last ones kill A (SIGKILL) while an entrant competes through B: `compete` rides
 * through B's takeover of the tournament, over each transport.
 *
 * Skipped (one reason) where PostgreSQL does not answer, unless TERRITORY_REQUIRE_POSTGRES
 * is set: then they fail.
 */

import assert from "node:assert/strict";
import { once } from "node:events";
import { describe, it } from "node:test";

import {
  type Action,
  type CompeteAgent,
  type CompeteSummary,
  GrpcClient,
  type Observation,
  RestClient,
  type StepResult,
  type TerritoryClient,
  TerritoryError,
  type TournamentMatch,
} from "../src/index.js";
import { agent as greedy } from "../examples/agent.js";
import { POSTGRES_SKIP, type Replica, about, eventually, withReplicas } from "./helpers/replicas.js";

/** No test may hang the run. */
const T = { timeout: 60_000 };

/** Plays the invader with the greedy agent until the episode ends; every result. */
async function playOut(step: (a: Action) => Promise<StepResult>, first: Observation): Promise<StepResult[]> {
  const results: StepResult[] = [];
  let obs = first;
  for (let i = 0; i < 200; i++) {
    const result = await step(greedy(obs));
    results.push(result);
    if (result.done) return results;
    obs = result.observation;
  }
  assert.fail("the episode did not end within 200 steps");
}

/** A client closed when `f` ends. */
async function using<C extends TerritoryClient, R>(client: C, f: (c: C) => Promise<R>): Promise<R> {
  try {
    return await f(client);
  } finally {
    client.close();
  }
}

const rest = (r: Replica) => new RestClient(r.http, { timeoutMs: 30_000 });
const grpc = (r: Replica) => new GrpcClient(r.grpc, { timeoutMs: 30_000 });

describe("real replicas: a match made on A, played through B", { skip: POSTGRES_SKIP }, () => {
  it("REST: B answers 307 naming A; the client follows with the seat token and sticks to A", T, async () => {
    await withReplicas(async ({ a, b }) => {
      const onA = rest(a);
      const viaB = rest(b);
      try {
        const m = await onA.createMatch({ preset: "paper-6x6", invader: "remote", defender: "minimax-q", seed: 7 });
        // What B answers itself: the same path on A, A's id.
        const raw = await fetch(`${b.http}/v1/matches/${m.id}/reset`, {
          method: "POST",
          headers: { "content-type": "application/json" },
          body: "{}",
          redirect: "manual",
        });
        assert.equal(raw.status, 307);
        assert.equal(raw.headers.get("location"), `${a.http}/v1/matches/${m.id}/reset`);
        assert.equal(raw.headers.get("x-territory-owner"), a.id);
        assert.equal(((await raw.json()) as { error: { code: string } }).error.code, "elsewhere");

        const first = await playOut((x) => viaB.step(m.id, m.token, x), m.observation);
        assert.ok(first.at(-1)!.outcome !== null);
        const next = await viaB.reset(m.id, m.token);
        assert.equal(next.episode, 2);
        const second = await playOut((x) => viaB.step(m.id, m.token, x), next);
        assert.equal((await viaB.getMatch(m.id)).score.episodes, 2, "B's client reads the match on A");
        // A client that does not know the owner: redirected, and A refuses the wrong token.
        await using(rest(b), async (fresh) => {
          await assert.rejects(fresh.step(m.id, "0123456789abcdef0123456789abcdef", "up"), (e: unknown) => {
            assert.ok(e instanceof TerritoryError && e.code === "invalid_token" && e.httpStatus === 401, String(e));
            return true;
          });
        });
        const closed = await viaB.closeMatch(m.id, m.token);
        assert.equal(closed.status, "closed");
        // A's view.
        const seen = await onA.getMatch(m.id);
        assert.equal(seen.status, "closed");
        assert.equal(seen.score.episodes, 2);
        assert.equal(seen.seats.defender.policy, "paper-6x6/defender/minimax-q");
        assert.equal((await onA.replay(m.id)).episodes.length, 2);
        await eventually(async () => {
          assert.deepEqual(about(await b.requests("http"), "/v1/matches/{id}"), {
            "/v1/matches/{id}/reset 307": 1,
            "/v1/matches/{id}/step 307": 2, // the first step, and the fresh client's
          });
          const onASeen = await a.requests("http");
          assert.equal(onASeen.get("/v1/matches/{id}/step 200"), first.length + second.length);
          assert.equal(onASeen.get("/v1/matches/{id}/step 401"), 1);
          assert.equal(onASeen.get("/v1/matches/{id}/reset 200"), 1);
        });
      } finally {
        onA.close();
        viaB.close();
      }
    });
  });

  it("gRPC: a unary match and a Play stream, refused by B and made again on A", T, async () => {
    await withReplicas(async ({ a, b }) => {
      const onA = grpc(a);
      const viaB = grpc(b);
      try {
        const m = await onA.createMatch({ preset: "paper-6x6", invader: "remote", defender: "minimax-q", seed: 4 });
        const steps = await playOut((x) => viaB.step(m.id, m.token, x), m.observation);
        assert.ok(steps.at(-1)!.outcome !== null);
        assert.equal((await viaB.closeMatch(m.id, m.token)).status, "closed");
        const seen = await onA.getMatch(m.id);
        assert.equal(seen.status, "closed");
        assert.equal(seen.score.episodes, 1);

        for (const tokenInMetadata of [false, true]) {
          const other = await onA.createMatch({ preset: "paper-6x6", invader: "remote", defender: "minimax-q", seed: 5 });
          const session = await viaB.play(other.id, other.token, { tokenInMetadata });
          assert.equal(session.matchId, other.id);
          assert.deepEqual(session.observation, other.observation);
          const streamed = await playOut((x) => session.act(x), session.observation);
          assert.ok(streamed.at(-1)!.outcome !== null);
          const next = await session.reset();
          assert.equal(next.episode, 2);
          await playOut((x) => session.act(x), next);
          assert.equal((await session.close()).status, "closed");
          assert.equal((await viaB.getMatch(other.id)).score.episodes, 2);
          const onAView = await onA.getMatch(other.id);
          assert.equal(onAView.status, "closed");
          assert.equal(onAView.score.episodes, 2);
        }
        await eventually(async () => {
          // B: the first Step, and each Play stream (two matches); every later call went to A.
          assert.deepEqual(about(await b.requests("grpc"), "Matches/"), {
            "/territory.v1.Matches/Play UNAVAILABLE": 2,
            "/territory.v1.Matches/Step UNAVAILABLE": 1,
          });
          const onASeen = await a.requests("grpc");
          assert.equal(onASeen.get("/territory.v1.Matches/Step OK"), steps.length);
          assert.equal(onASeen.get("/territory.v1.Matches/Play OK"), 2);
          assert.equal(onASeen.get("/territory.v1.Matches/CloseMatch OK"), 1);
        });
      } finally {
        onA.close();
        viaB.close();
      }
    });
  });
});

describe("real replicas: a batch made on A, stepped through B", { skip: POSTGRES_SKIP }, () => {
  it("REST: stepBatch, resetBatch and closeBatch by id and token", T, async () => {
    await withReplicas(async ({ a, b }) => {
      const onA = rest(a);
      const viaB = rest(b);
      try {
        const created = await onA.createBatch({ preset: "paper-6x6", role: "invader", opponent: "minimax-q", numMatches: 4, seed: 1 });
        const id = created.batch.id;
        for (let k = 0; k < 12; k++) {
          const o = await viaB.stepBatch(id, created.token, [k % 4, 3, 1, 0]);
          assert.equal(o.entry.length, 4);
        }
        const reset = await viaB.resetBatch(id, created.token, 9);
        assert.deepEqual(reset.step, [0, 0, 0, 0]);
        for (let k = 0; k < 5; k++) await viaB.stepBatch(id, created.token, [3, 3, 3, 3]);
        const fromA = await onA.getBatch(id);
        assert.deepEqual(await viaB.getBatch(id), fromA);
        assert.equal(fromA.open_matches, 4);
        const closed = await viaB.closeBatch(id, created.token);
        assert.equal(closed.open_matches, 0);
        // A forgot the closed batch; its matches stay, closed.
        await assert.rejects(onA.getBatch(id), (e: unknown) => e instanceof TerritoryError && e.code === "batch_not_found");
        for (const mid of closed.match_ids) assert.equal((await onA.getMatch(mid)).status, "closed");
        await eventually(async () => {
          assert.deepEqual(about(await b.requests("http"), "/v1/batches/"), { "/v1/batches/{id}/step 307": 1 });
          const onASeen = await a.requests("http");
          assert.equal(onASeen.get("/v1/batches/{id}/step 200"), 17);
          assert.equal(onASeen.get("/v1/batches/{id}/reset 200"), 1);
        });
      } finally {
        onA.close();
        viaB.close();
      }
    });
  });

  it("gRPC: PlayBatch streams that join it by id and token, opened on B, reopened on A", T, async () => {
    await withReplicas(async ({ a, b }) => {
      const restA = rest(a);
      const onA = grpc(a);
      const viaB = grpc(b);
      try {
        // A batch made over REST on A.
        const created = await restA.createBatch({ preset: "paper-6x6", role: "invader", opponent: "random", numMatches: 3, seed: 2 });
        const id = created.batch.id;
        const joined = await viaB.playBatch({ batchId: id, token: created.token });
        assert.equal(joined.batchId, id);
        for (let k = 0; k < 10; k++) await joined.step([0, 1, 2]);
        await joined.reset(4);
        await joined.step([3, 3, 3]);
        await joined.leave();
        // A joined batch stays open; the next request (a one-shot join) goes to A directly.
        assert.deepEqual((await viaB.stepBatch(id, created.token, [0, 0, 0])).entry.length, 3);
        assert.equal((await onA.getBatch(id)).steps, 12);
        assert.equal((await viaB.closeBatch(id, created.token)).open_matches, 0);

        // A batch held on a PlayBatch stream on A, joined through B too.
        const held = await onA.playBatch({ preset: "paper-6x6", role: "invader", opponent: "minimax-q", numMatches: 2, seed: 3 });
        await held.step([3, 3]);
        const other = await viaB.playBatch({ batchId: held.batchId, token: held.token, tokenInMetadata: true });
        for (let k = 0; k < 4; k++) await other.step([1, 1]);
        await other.leave();
        await held.step([3, 3]);
        assert.equal((await onA.getBatch(held.batchId)).steps, 6);
        assert.equal((await held.close()).open_matches, 0);
        await eventually(async () => {
          // B: the first join of each batch only.
          assert.deepEqual(about(await b.requests("grpc"), "Batches/"), { "/territory.v1.Batches/PlayBatch UNAVAILABLE": 2 });
          assert.equal((await a.requests("grpc")).get("/territory.v1.Batches/PlayBatch OK"), 4);
        });
      } finally {
        restA.close();
        onA.close();
        viaB.close();
      }
    });
  });
});

describe("real replicas: a tournament made on A, competed through B", { skip: POSTGRES_SKIP }, () => {
  const agent: CompeteAgent = (observation, context) => greedy(observation, context.game);

  /** One remote entrant against "nash" on paper-2x2; the entrant's client is `viaB`. */
  async function compete(a: Replica, viaB: TerritoryClient): Promise<{ summary: CompeteSummary; onA: RestClient }> {
    const onA = rest(a);
    const created = await onA.createTournament({
      preset: "paper-2x2",
      entrants: [{ name: "n", policy: "nash" }, { name: "me", remote: true }],
      episodes: 3,
      seed: 3,
      moveDeadlineMs: 5000,
      graceMs: 30_000,
    });
    const started: string[] = [];
    const summary = await viaB.compete(created.id, created.tokens["me"]!, agent, { onMatchStarted: (m) => started.push(m.match_id) });
    assert.equal(summary.status, "finished");
    assert.equal(summary.entrant, "me");
    // "me" meets "n" in both roles: two matches of three episodes.
    assert.equal(summary.matches.length, 2);
    assert.deepEqual(new Set(summary.matches.map((m) => m.match.role)), new Set(["invader", "defender"]));
    assert.deepEqual(started, summary.matches.map((m) => m.match.match_id));
    for (const m of summary.matches) {
      assert.equal(m.status, "finished");
      assert.equal(m.episodes, 3);
      assert.equal(m.timeouts, 0);
    }
    // A's view.
    const t = await onA.getTournament(created.id);
    assert.equal(t.status, "finished");
    for (const m of summary.matches) {
      const played = await onA.getMatch(m.match.match_id);
      assert.equal(played.status, "finished");
      assert.equal(played.score.episodes, 3);
    }
    return { summary, onA };
  }

  it("REST: the long-poll and each match's first step are redirected, the rest goes to A", T, async () => {
    await withReplicas(async ({ a, b }) => {
      await using(rest(b), async (viaB) => {
        const { summary, onA } = await compete(a, viaB);
        onA.close();
        await eventually(async () => {
          const seen = await b.requests("http");
          const polls = seen.get("/v1/tournaments/{id}/next 307") ?? 0;
          assert.ok(polls >= 1 && polls <= 2, `B redirected ${polls} long-polls`);
          assert.equal(seen.get("/v1/tournaments/{id}/next 200"), undefined);
          // Each match's first request (its view or its first step) is redirected once.
          const aboutMatches = about(seen, "/v1/matches/{id}");
          assert.ok(Object.keys(aboutMatches).every((k) => k.endsWith(" 307")), JSON.stringify(aboutMatches));
          assert.equal(Object.values(aboutMatches).reduce((s: number, n) => s + (n as number), 0), 2, JSON.stringify(aboutMatches));
          const onASeen = await a.requests("http");
          assert.ok((onASeen.get("/v1/tournaments/{id}/next 200") ?? 0) >= 2);
          assert.equal(onASeen.get("/v1/matches/{id}/step 200"), summary.moves);
        });
      });
    });
  });

  it("gRPC: the Compete stream is refused by B and reopened on A", T, async () => {
    await withReplicas(async ({ a, b }) => {
      await using(grpc(b), async (viaB) => {
        const { onA } = await compete(a, viaB);
        onA.close();
        await eventually(async () => {
          // (The summary's GetTournament may be answered by B: a stored tournament is not owned.)
          assert.deepEqual(about(await b.requests("grpc"), "Tournaments/Compete"), {
            "/territory.v1.Tournaments/Compete UNAVAILABLE": 1,
          });
          assert.equal((await a.requests("grpc")).get("/territory.v1.Tournaments/Compete OK"), 1);
        });
      });
    });
  });
});

describe("real replicas: compete rides through the death of the tournament's coordinator", { skip: POSTGRES_SKIP }, () => {
  for (const transport of ["rest", "grpc"] as const) {
    it(`${transport}: A is killed two moves into the first match; B takes over; compete finishes the tournament`, { timeout: 150_000 }, async () => {
      await withReplicas(async ({ a, b }) => {
        const onA = rest(a);
        const created = await onA
          .createTournament({
            preset: "paper-6x6",
            entrants: [
              { name: "nash", policy: "nash" },
              { name: "me", remote: true },
            ],
            episodes: 3,
            seed: 11,
            moveDeadlineMs: 10_000,
            graceMs: 120_000,
          })
          .finally(() => onA.close());
        const started: TournamentMatch[] = [];
        let firstMatchMoves = 0;
        let killed = false;
        // A coordinates the tournament (it was made there); B sends the entrant to A.
        const agent: CompeteAgent = async (observation, context) => {
          if (started.length === 1 && ++firstMatchMoves === 2 && !killed) {
            killed = true;
            const exited = once(a.process, "exit");
            a.process.kill("SIGKILL"); // no goodbye to anyone
            await exited;
          }
          return greedy(observation, context.game);
        };
        const summary = await using(transport === "rest" ? rest(b) : grpc(b), (viaB) =>
          viaB.compete(created.id, created.tokens["me"]!, agent, { onMatchStarted: (m) => started.push(m) }),
        );
        assert.ok(killed, "the coordinator was never killed");
        assert.equal(summary.status, "finished");
        assert.equal(summary.entrant, "me");
        // The cut match, the same pairing again as a new match, then the other role's.
        assert.equal(started.length, 3, JSON.stringify(started));
        const [cut, replayed] = started as [TournamentMatch, TournamentMatch];
        assert.notEqual(replayed.match_id, cut.match_id);
        assert.deepEqual([replayed.role, replayed.opponent], [cut.role, cut.opponent]);
        assert.deepEqual(new Set(started.slice(1).map((m) => m.role)), new Set(["invader", "defender"]));
        assert.deepEqual(
          summary.matches.map((m) => m.match.match_id),
          started.map((m) => m.match_id),
        );
        const [lost, ...rest_] = summary.matches;
        assert.equal(lost!.status, "interrupted", JSON.stringify(lost));
        assert.ok(lost!.cut !== undefined, JSON.stringify(lost));
        for (const m of rest_) {
          assert.equal(m.status, "finished", JSON.stringify(m));
          assert.equal(m.episodes, 3);
          assert.equal(m.cut, undefined);
        }
        // B's view: finished, "me" played its three episodes in each role, forfeited none.
        await using(rest(b), async (onB) => {
          const t = await onB.getTournament(created.id);
          assert.equal(t.status, "finished");
          for (const role of ["defender", "invader"] as const) {
            const row = t.standings[role].find((s) => s.name === "me");
            assert.ok(row !== undefined, `no row of "me" as ${role}`);
            assert.equal(row.episodes, 3, `${role}: ${JSON.stringify(row)}`);
            assert.equal(row.forfeits, 0, `${role}: ${JSON.stringify(row)}`);
          }
          assert.equal((await onB.getMatch(cut.match_id)).status, "interrupted");
        });
      });
    });
  }
});
