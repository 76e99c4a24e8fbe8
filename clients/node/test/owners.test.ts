/**
 * Owner tokens against a real server, over both transports: a client cancels the
 * tournaments and training jobs it created with the owner token their creation returned,
 * which it remembers and sends itself; another client instance is refused (no token,
 * another's token, a token never issued); the operator's admin token cancels anything.
 * A cancel answers at once (`cancelling`), the tournament or job is `cancelled` shortly
 * after, and a job cancelled while it ran stores no policy.
 */

import assert from "node:assert/strict";
import { after, before, describe, it } from "node:test";

import {
  type CreatedTournament,
  GrpcClient,
  RestClient,
  type TerritoryClient,
  TerritoryError,
  type Training,
  isFinal,
  isTournamentOver,
} from "../src/index.js";
import { training as trainingOfWire, tournamentStatus } from "../src/grpc-wire.js";
import { TRANSPORTS, useServer } from "./helpers/fixture.js";
import { type Server, startServer } from "./helpers/server.js";

const f = useServer();

/** No test may hang the run. */
const T = { timeout: 120_000 };

/** A job far longer than any test waits: every test cancels it. */
const LONG = { defender: "q-learning", invader: "q-learning", iterations: 1_000_000_000 } as const;

/** Each refusal as the server answers it: the HTTP status and the gRPC code. */
const REFUSALS: Record<string, { http: number; grpc: number; grpcStatus: string }> = {
  missing_token: { http: 401, grpc: 16, grpcStatus: "UNAUTHENTICATED" },
  invalid_token: { http: 401, grpc: 16, grpcStatus: "UNAUTHENTICATED" },
  bad_admin_token: { http: 403, grpc: 7, grpcStatus: "PERMISSION_DENIED" },
  wrong_token: { http: 403, grpc: 7, grpcStatus: "PERMISSION_DENIED" },
  tournament_over: { http: 409, grpc: 9, grpcStatus: "FAILED_PRECONDITION" },
};

/**
 * What a cancel of a running tournament or training answers: `cancelling`, or `cancelled`
 * where its work stopped before the reply was made.
 */
const STOPPING = ["cancelling", "cancelled"];

const sleep = (ms: number) => new Promise((resolve) => setTimeout(resolve, ms));

/** A client instance of its own: it knows only the owner tokens of what it created. */
function fresh(server: Server, transport: (typeof TRANSPORTS)[number]): TerritoryClient {
  return transport === "rest"
    ? new RestClient(server.http, { timeoutMs: 30_000 })
    : new GrpcClient(server.grpc, { timeoutMs: 30_000 });
}

/** A tournament that waits (a minute) for a remote entrant that never comes. */
function waiting(c: TerritoryClient, adminToken?: string): Promise<CreatedTournament> {
  return c.createTournament({
    episodes: 1,
    graceMs: 60_000,
    entrants: [
      { name: "nash", policy: "nash" },
      { name: "away", remote: true },
    ],
    ...(adminToken === undefined ? {} : { adminToken }),
  });
}

/** Expects `p` to reject with this code, the matching status, over this transport. */
async function refused(p: Promise<unknown>, code: string, transport: string): Promise<TerritoryError> {
  const want = REFUSALS[code]!;
  let caught: TerritoryError | undefined;
  await assert.rejects(p, (e: unknown) => {
    assert.ok(e instanceof TerritoryError, String(e));
    assert.equal(e.code, code, `${e.code}: ${e.message}`);
    assert.equal(e.transport, transport);
    assert.equal(e.status, want.http);
    if (transport === "rest") assert.equal(e.httpStatus, want.http);
    else {
      assert.equal(e.grpcCode, want.grpc);
      assert.equal(e.grpcStatus, want.grpcStatus);
    }
    caught = e;
    return true;
  });
  return caught!;
}

/**
 * A cancel of a tournament that is over: `tournament_over`. In the instant between its
 * final event and the end of its run on the server the cancel still answers it as it is
 * (200, `cancelled`): asked again then.
 */
async function refusedWhenOver(cancel: () => Promise<{ status: string }>, transport: string): Promise<void> {
  for (let i = 0; i < 100; i++) {
    let t: { status: string };
    try {
      t = await cancel();
    } catch {
      break;
    }
    assert.equal(t.status, "cancelled");
    await sleep(20);
  }
  await refused(cancel(), "tournament_over", transport);
}

/** Polls `what` until `ready` holds of its value. */
async function until<V>(what: () => Promise<V>, ready: (v: V) => boolean, ms = 60_000): Promise<V> {
  const end = Date.now() + ms;
  for (;;) {
    const v = await what();
    if (ready(v)) return v;
    if (Date.now() > end) assert.fail(`still ${JSON.stringify(v).slice(0, 300)} after ${ms} ms`);
    await sleep(20);
  }
}

/** The job once a worker runs it (one worker: another job may hold it first). */
function running(c: TerritoryClient, id: string): Promise<Training> {
  return until(() => c.getTraining(id), (t) => t.status !== "queued", 120_000);
}

for (const transport of TRANSPORTS) {
  describe(`${transport}: the creator cancels`, () => {
    it("its tournament: cancelling at once, then cancelled; then tournament_over", T, async () => {
      const c = fresh(f.server, transport);
      try {
        const t = await waiting(c);
        assert.match(t.owner_token, /^[0-9a-f]{32}$/);
        const statuses: string[] = [];
        let first!: () => void;
        const started = new Promise<void>((resolve) => (first = resolve));
        const watched = (async () => {
          for await (const e of c.watchTournament(t.id)) {
            if (e.type === "tournament") statuses.push(e.tournament.status);
            first();
          }
        })();
        await started;
        // No token given: the client sends the one the creation returned.
        const cancelled = await c.cancelTournament(t.id);
        assert.equal(cancelled.id, t.id);
        assert.ok(STOPPING.includes(cancelled.status), cancelled.status);
        await Promise.race([watched, sleep(10_000).then(() => assert.fail("the watch did not end in 10 s"))]);
        assert.equal(statuses.at(-1), "cancelled");
        assert.ok(!statuses.slice(0, -1).includes("cancelled"), statuses.join());
        assert.equal((await c.getTournament(t.id)).status, "cancelled");
        assert.equal((await c.waitTournament(t.id, { timeoutMs: 5000 })).status, "cancelled");
        await refusedWhenOver(() => c.cancelTournament(t.id), transport);
      } finally {
        c.close();
      }
    });

    it("its running training: cancelling at once, then cancelled, no policy stored", T, async () => {
      const c = fresh(f.server, transport);
      try {
        const job = await c.startTraining({ ...LONG, seed: 5 });
        try {
          assert.match(job.owner_token, /^[0-9a-f]{32}$/);
          assert.ok(["queued", "running"].includes(job.status), job.status);
          assert.equal("owner_token" in (await c.getTraining(job.id)), false);
          assert.equal((await running(c, job.id)).status, "running");
          const t = await c.cancelTraining(job.id);
          assert.equal(t.id, job.id);
          // Cancelling until the worker stops (cancelled already where it stopped before
          // the reply was made).
          assert.ok(STOPPING.includes(t.status), t.status);
          assert.equal(isFinal(t), t.status === "cancelled");
        } catch (e) {
          await c.cancelTraining(job.id);
          throw e;
        }
        const since = Date.now();
        const final = await c.waitTraining(job.id, { timeoutMs: 10_000 });
        assert.equal(final.status, "cancelled");
        assert.ok(isFinal(final));
        assert.ok(Date.now() - since < 5000, `cancelled after ${Date.now() - since} ms`);
        assert.equal(final.defender_policy, null);
        assert.equal(final.invader_policy, null);
        assert.ok(final.done < final.iterations);
        for (const role of ["defender", "invader"]) {
          await assert.rejects(c.getPolicy(`trainings/${job.id}/${role}/q-learning`), (e: unknown) => {
            assert.ok(e instanceof TerritoryError && e.code === "policy_not_found", String(e));
            return true;
          });
        }
        assert.ok(!(await c.listPolicies()).some((p) => p.name.startsWith(`trainings/${job.id}/`)));
        // Over already: the job as it is.
        const again = await c.cancelTraining(job.id);
        assert.equal(again.status, "cancelled");
        assert.equal(again.done, final.done);
      } finally {
        c.close();
      }
    });

    it("its queued training: cancelled at once, never run", T, async () => {
      const c = fresh(f.server, transport);
      try {
        const first = await c.startTraining({ ...LONG, seed: 6 });
        let queued: Training | undefined;
        try {
          assert.equal((await running(c, first.id)).status, "running");
          queued = await c.startTraining({ defender: "q-learning", invader: "q-learning", iterations: 10 });
          assert.equal(queued.status, "queued");
          const t = await c.cancelTraining(queued.id);
          assert.equal(t.status, "cancelled");
          assert.ok(isFinal(t));
        } finally {
          await c.cancelTraining(first.id);
        }
        assert.equal((await c.waitTraining(first.id, { timeoutMs: 10_000 })).status, "cancelled");
        await sleep(300);
        const after = await c.getTraining(queued!.id);
        assert.equal(after.status, "cancelled");
        assert.equal(after.done, 0);
        assert.equal(after.defender_policy, null);
      } finally {
        c.close();
      }
    });
  });

  describe(`${transport}: a stranger`, () => {
    it("is refused: missing_token, wrong_token, invalid_token; the owner token works for anyone", T, async () => {
      const owner = fresh(f.server, transport);
      const stranger = fresh(f.server, transport);
      const mine = await waiting(owner);
      const other = await waiting(owner);
      const job = await owner.startTraining({ ...LONG, seed: 7 });
      try {
        const cancels: [string, (o?: { ownerToken?: string }) => Promise<unknown>][] = [
          [mine.id, (o) => stranger.cancelTournament(mine.id, o)],
          [job.id, (o) => stranger.cancelTraining(job.id, o)],
        ];
        for (const [, cancel] of cancels) {
          const e = await refused(cancel(), "missing_token", transport);
          assert.match(e.message, /owner token/);
          await refused(cancel({ ownerToken: other.owner_token }), "wrong_token", transport);
          await refused(cancel({ ownerToken: "0".repeat(32) }), "invalid_token", transport);
        }
        // The other kind's owner token, and an entrant's token.
        await refused(stranger.cancelTraining(job.id, { ownerToken: mine.owner_token }), "wrong_token", transport);
        await refused(stranger.cancelTournament(mine.id, { ownerToken: job.owner_token }), "wrong_token", transport);
        await refused(stranger.cancelTournament(mine.id, { ownerToken: mine.tokens["away"]! }), "wrong_token", transport);
        // A token given wins over the one the client remembers.
        await refused(owner.cancelTournament(mine.id, { ownerToken: other.owner_token }), "wrong_token", transport);
        // The refusals cancelled nothing.
        assert.ok(["pending", "running"].includes((await owner.getTournament(mine.id)).status));
        assert.ok(["queued", "running"].includes((await owner.getTraining(job.id)).status));
        // Whoever holds the owner token may cancel.
        const t = await stranger.cancelTournament(mine.id, { ownerToken: mine.owner_token });
        assert.ok(STOPPING.includes(t.status), t.status);
        const j = await stranger.cancelTraining(job.id, { ownerToken: job.owner_token });
        assert.ok(["cancelling", "cancelled"].includes(j.status), j.status);
      } finally {
        for (const t of [mine, other]) {
          await owner.cancelTournament(t.id).catch((e: unknown) => {
            if (!(e instanceof TerritoryError && e.code === "tournament_over")) throw e;
          });
        }
        await owner.cancelTraining(job.id);
        owner.close();
        stranger.close();
      }
      const c = fresh(f.server, transport);
      try {
        assert.equal((await c.waitTraining(job.id, { timeoutMs: 10_000 })).status, "cancelled");
        for (const t of [mine, other]) {
          assert.equal((await c.waitTournament(t.id, { timeoutMs: 10_000 })).status, "cancelled");
        }
      } finally {
        c.close();
      }
    });

    it("unknown ids: tournament_not_found, training_not_found", T, async () => {
      const c = fresh(f.server, transport);
      try {
        for (const [p, code] of [
          [() => c.cancelTournament("tr_0000000000000000", { ownerToken: "0".repeat(32) }), "tournament_not_found"],
          [() => c.cancelTraining("t_0000000000000000", { ownerToken: "0".repeat(32) }), "training_not_found"],
        ] as const) {
          await assert.rejects(p(), (e: unknown) => {
            assert.ok(e instanceof TerritoryError && e.code === code && e.status === 404, String(e));
            return true;
          });
        }
      } finally {
        c.close();
      }
    });
  });
}

describe("the operator's admin token", () => {
  const ADMIN = "s3cret-admin";
  let server: Server;
  before(async () => {
    server = await startServer({ env: { TERRITORY_ADMIN_TOKEN: ADMIN } });
  });
  after(async () => {
    await server?.stop();
  });

  for (const transport of TRANSPORTS) {
    it(`${transport}: cancels what another client created; a wrong one is refused`, T, async () => {
      const creator = fresh(server, transport);
      const operator = fresh(server, transport);
      try {
        const t = await waiting(creator, ADMIN);
        const mine = await waiting(creator, ADMIN);
        const job = await creator.startTraining({ ...LONG, adminToken: ADMIN });
        try {
          await refused(operator.cancelTournament(t.id, { adminToken: "wrong" }), "bad_admin_token", transport);
          await refused(operator.cancelTraining(job.id, { adminToken: "wrong" }), "bad_admin_token", transport);
          await refused(operator.cancelTournament(t.id), "missing_token", transport);
          assert.ok(STOPPING.includes((await operator.cancelTournament(t.id, { adminToken: ADMIN })).status));
          const j = await operator.cancelTraining(job.id, { adminToken: ADMIN });
          assert.ok(["cancelling", "cancelled"].includes(j.status), j.status);
          // The creator's client needs no admin token for its own: its owner token does.
          assert.ok(STOPPING.includes((await creator.cancelTournament(mine.id)).status));
        } finally {
          await creator.cancelTraining(job.id);
        }
        const final = await creator.waitTraining(job.id, { timeoutMs: 10_000 });
        assert.equal(final.status, "cancelled");
        assert.equal(final.defender_policy, null);
        for (const x of [t, mine]) {
          assert.equal((await creator.waitTournament(x.id, { timeoutMs: 10_000 })).status, "cancelled");
        }
      } finally {
        creator.close();
        operator.close();
      }
    });
  }
});

describe("the new statuses over gRPC", () => {
  it("reads TRAINING_STATUS_CANCELLING/CANCELLED and TOURNAMENT_STATUS_CANCELLING", () => {
    const wire = (status: string) =>
      trainingOfWire({
        id: "t_1",
        status,
        game: "paper-6x6",
        defender: {},
        invader: {},
        iterations: 1,
        seed: 0,
        done: 0,
        curve: [],
        created_at_ms: 0,
        updated_at_ms: 0,
      });
    assert.equal(wire("TRAINING_STATUS_CANCELLING").status, "cancelling");
    assert.equal(isFinal(wire("TRAINING_STATUS_CANCELLING")), false);
    assert.equal(wire("TRAINING_STATUS_CANCELLED").status, "cancelled");
    assert.equal(isFinal(wire("TRAINING_STATUS_CANCELLED")), true);
    assert.equal(tournamentStatus({ status_enum: "TOURNAMENT_STATUS_CANCELLING", status: "running" }), "cancelling");
    assert.equal(isTournamentOver({ status: "cancelling" }), false);
  });
});
