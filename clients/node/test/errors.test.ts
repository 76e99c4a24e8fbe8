/** Errors: the server's code, message and status, the same over both transports. */

import assert from "node:assert/strict";
import { createServer } from "node:net";
import { describe, it } from "node:test";

import {
  GrpcClient,
  RestClient,
  type TerritoryClient,
  TerritoryError,
  isTerritoryError,
} from "../src/index.js";
import { TRANSPORTS, clientOf, useServer } from "./helpers/fixture.js";

const f = useServer();

/** No test may hang the run. */
const T = { timeout: 30_000 };

/** A fault case: what to call and what must come back. */
interface Case {
  name: string;
  call: (c: TerritoryClient) => Promise<unknown>;
  code: string;
  /** The HTTP status (REST) and its gRPC code (gRPC). */
  http: number;
  grpc: number;
  /**
   * `status` over gRPC, where it is not `http`: the REST equivalent of the gRPC code (a
   * REST 422 is INVALID_ARGUMENT over gRPC, which reads as 400).
   */
  grpcStatus?: number;
}

/** Opens a match against a server policy. */
async function open(c: TerritoryClient) {
  return c.createMatch({ invader: "remote", defender: "minimax-q", seed: 1 });
}

const CASES: Case[] = [
  {
    name: "a token the server never issued",
    call: async (c) => c.step((await open(c)).id, "not-a-token", "right"),
    code: "invalid_token",
    http: 401,
    grpc: 16,
  },
  {
    name: "a token the server never issued, of a token's shape",
    call: async (c) => c.reset((await open(c)).id, "0123456789abcdef0123456789abcdef"),
    code: "invalid_token",
    http: 401,
    grpc: 16,
  },
  {
    name: "the token of another match's seat",
    call: async (c) => {
      const [m, other] = [await open(c), await open(c)];
      try {
        return await c.step(m.id, other.token, "right");
      } finally {
        await c.closeMatch(other.id, other.token);
      }
    },
    code: "wrong_token",
    http: 403,
    grpc: 7,
  },
  {
    name: "closing with the token of another match's seat",
    call: async (c) => {
      const [m, other] = [await open(c), await open(c)];
      try {
        return await c.closeMatch(m.id, other.token);
      } finally {
        await c.closeMatch(other.id, other.token);
      }
    },
    code: "wrong_token",
    http: 403,
    grpc: 7,
  },
  {
    name: "an action the seat does not have",
    call: async (c) => {
      const m = await open(c);
      return c.step(m.id, m.token, "stay");
    },
    code: "illegal_action",
    http: 422,
    grpc: 3,
    grpcStatus: 400,
  },
  {
    name: "a word that is no action",
    call: async (c) => {
      const m = await open(c);
      return c.step(m.id, m.token, "jump" as never);
    },
    code: "unknown_action",
    http: 400,
    grpc: 3,
  },
  {
    name: "an unknown policy",
    call: (c) => c.getPolicy("paper-6x6/defender/no-such-policy"),
    code: "policy_not_found",
    http: 404,
    grpc: 5,
  },
  {
    name: "a seat of an unknown policy",
    call: (c) => c.createMatch({ invader: "remote", defender: "no-such-policy" }),
    code: "policy_not_found",
    http: 404,
    grpc: 5,
  },
  {
    name: "an unknown match",
    call: (c) => c.getMatch("m_0000000000000000"),
    code: "match_not_found",
    http: 404,
    grpc: 5,
  },
  {
    name: "a step after the episode ended",
    call: async (c) => {
      // paper-2x2: an episode ends after one or two moves.
      const m = await c.createMatch({ preset: "paper-2x2", invader: "remote", defender: "nash", seed: 1 });
      let r = await c.step(m.id, m.token, "right");
      if (!r.done) r = await c.step(m.id, m.token, "down");
      assert.equal(r.done, true);
      return c.step(m.id, m.token, "right");
    },
    code: "episode_over",
    http: 409,
    grpc: 9,
  },
  {
    name: "a step in a closed match",
    call: async (c) => {
      const m = await open(c);
      await c.closeMatch(m.id, m.token);
      return c.step(m.id, m.token, "right");
    },
    code: "match_over",
    http: 409,
    grpc: 9,
  },
  {
    name: "an invalid game spec",
    call: (c) =>
      c.createMatch({
        game: { width: 0, height: 3, territory: [1, 1], invader_start: [0, 0], defender_start: [2, 2] },
      }),
    code: "invalid_spec",
    http: 400,
    grpc: 3,
  },
  {
    name: "a game whose territory is off the grid",
    call: (c) =>
      c.createMatch({
        game: { width: 3, height: 3, territory: [5, 5], invader_start: [0, 0], defender_start: [2, 2] },
      }),
    code: "invalid_spec",
    http: 422,
    grpc: 3,
    grpcStatus: 400,
  },
  {
    name: "a game that starts on the territory",
    call: (c) =>
      c.createMatch({
        game: { width: 3, height: 3, territory: [1, 1], invader_start: [1, 1], defender_start: [2, 2] },
      }),
    code: "invalid_spec",
    http: 422,
    grpc: 3,
    grpcStatus: 400,
  },
  {
    name: "a match without a remote seat",
    call: (c) => c.createMatch({ invader: "nash", defender: "nash" }),
    code: "no_remote_seat",
    http: 422,
    grpc: 3,
    grpcStatus: 400,
  },
  {
    name: "a seat of another game's policy",
    call: (c) => c.createMatch({ invader: "paper-2x2/invader/nash", defender: "remote" }),
    code: "policy_mismatch",
    http: 422,
    grpc: 3,
    grpcStatus: 400,
  },
  {
    name: "a match that names its game twice",
    call: (c) =>
      c.createMatch({
        preset: "paper-6x6",
        game: { width: 3, height: 3, territory: [1, 1], invader_start: [0, 0], defender_start: [2, 2] },
      }),
    code: "invalid_request",
    http: 400,
    grpc: 3,
  },
  {
    name: "a list limit of 0",
    call: (c) => c.listMatches({ limit: 0 }),
    code: "invalid_request",
    http: 400,
    grpc: 3,
  },
  {
    name: "an unknown preset",
    call: (c) => c.getPreset("paper-9x9"),
    code: "unknown_preset",
    http: 404,
    grpc: 5,
  },
  {
    name: "an unknown learner",
    call: (c) => c.startTraining({ defender: "no-such-algorithm", invader: "random", iterations: 10 }),
    code: "invalid_learner",
    http: 400,
    grpc: 3,
  },
  {
    name: "a parameter the learner does not take",
    call: (c) => c.startTraining({ defender: "wolf-phc:no_such_parameter=1", invader: "random", iterations: 10 }),
    code: "invalid_learner",
    http: 422,
    grpc: 3,
    grpcStatus: 400,
  },
  {
    name: "more than 10000 tests in a run",
    call: (c) => c.startTraining({ defender: "minimax-q", invader: "random", iterations: 100_000, evalEvery: 1 }),
    code: "invalid_eval_every",
    http: 422,
    grpc: 3,
    grpcStatus: 400,
  },
  {
    name: "an unknown training",
    call: (c) => c.getTraining("t_0000000000000000"),
    code: "training_not_found",
    http: 404,
    grpc: 5,
  },
  {
    name: "following an unknown training",
    call: async (c) => {
      for await (const _ of c.watchTraining("t_0000000000000000")) {
        // nothing
      }
    },
    code: "training_not_found",
    http: 404,
    grpc: 5,
  },
];

for (const transport of TRANSPORTS) {
  describe(`${transport}: errors carry the server's code and status`, () => {
    for (const c of CASES) {
      it(c.name, T, async () => {
        await assert.rejects(c.call(clientOf(f, transport)), (e: unknown) => {
          assert.ok(e instanceof TerritoryError, String(e));
          assert.ok(e instanceof Error);
          assert.equal(e.name, "TerritoryError");
          assert.equal(e.code, c.code, e.message);
          assert.equal(e.transport, transport);
          assert.ok(e.message.length > 0);
          assert.ok(!e.message.startsWith(`${c.code}:`), "the code is not left in the message");
          if (transport === "rest") {
            assert.equal(e.httpStatus, c.http);
            assert.equal(e.grpcCode, undefined);
          } else {
            assert.equal(e.grpcCode, c.grpc);
            assert.equal(e.httpStatus, undefined);
          }
          const status = transport === "rest" ? c.http : (c.grpcStatus ?? c.http);
          assert.equal(e.status, status, "status is the HTTP status or its REST equivalent");
          assert.equal(e.retryAfterMs, undefined, "only a limit says when to retry");
          assert.ok(isTerritoryError(e, c.code));
          return true;
        });
      });
    }
  });
}

describe("the same fault has the same message over both transports", () => {
  it("invalid_token, wrong_token and illegal_action", T, async () => {
    const messages: string[][] = [];
    for (const c of f.clients) {
      const m = await open(c);
      const other = await open(c);
      const got: string[] = [];
      for (const [token, action] of [
        ["not-a-token", "right"],
        [other.token, "right"],
        [m.token, "stay"],
      ] as const) {
        try {
          await c.step(m.id, token, action);
          assert.fail("the step was accepted");
        } catch (e) {
          assert.ok(e instanceof TerritoryError);
          got.push(`${e.code}: ${e.message}`);
        }
      }
      messages.push(got);
      await c.closeMatch(other.id, other.token);
    }
    assert.deepEqual(
      messages[0]?.map((m) => m.split(":")[0]),
      ["invalid_token", "wrong_token", "illegal_action"],
    );
    assert.deepEqual(messages[0], messages[1]);
  });

  it("the gRPC status name and toString", T, async () => {
    await assert.rejects(f.grpc.getPolicy("nope"), (e: TerritoryError) => {
      assert.equal(e.grpcStatus, "NOT_FOUND");
      assert.match(String(e), /^TerritoryError: policy_not_found: .* \(NOT_FOUND\)$/);
      return true;
    });
    await assert.rejects(f.rest.getPolicy("nope"), (e: TerritoryError) => {
      assert.equal(e.grpcStatus, undefined);
      assert.match(String(e), /^TerritoryError: policy_not_found: .* \(404\)$/);
      return true;
    });
  });
});

describe("a server that is not there", () => {
  /** A local port nothing listens on. */
  async function freePort(): Promise<number> {
    const srv = createServer();
    await new Promise<void>((res) => srv.listen(0, "127.0.0.1", res));
    const port = (srv.address() as { port: number }).port;
    await new Promise<void>((res) => srv.close(() => res()));
    return port;
  }

  it("rest: connection_failed", T, async () => {
    const c = new RestClient(`http://127.0.0.1:${await freePort()}`);
    await assert.rejects(c.listPresets(), (e: TerritoryError) => {
      assert.equal(e.code, "connection_failed");
      assert.equal(e.httpStatus, undefined);
      return true;
    });
  });

  it("grpc: unavailable", T, async () => {
    const c = new GrpcClient(`127.0.0.1:${await freePort()}`, { timeoutMs: 10_000 });
    try {
      await assert.rejects(c.listPresets(), (e: TerritoryError) => {
        assert.equal(e.code, "unavailable");
        assert.equal(e.grpcCode, 14);
        assert.equal(e.status, 503);
        return true;
      });
    } finally {
      c.close();
    }
  });

  it("rest: a time limit gives timeout", T, async () => {
    // A step against a remote seat that never moves waits for the deadline.
    const m = await f.rest.createMatch({ seed: 1, moveDeadlineMs: 5_000 });
    const c = new RestClient(f.server.http, { timeoutMs: 100 });
    await assert.rejects(c.step(m.id, m.token, "right"), (e: TerritoryError) => e.code === "timeout");
    await f.rest.closeMatch(m.id, m.token);
  });

  it("grpc: a time limit gives deadline_exceeded", T, async () => {
    // Whichever side sees the deadline first (the client, or the server's timeout layer,
    // which cancels the call): twenty tries see both.
    const c = new GrpcClient(f.server.grpc, { timeoutMs: 100 });
    try {
      for (let i = 0; i < 20; i++) {
        const m = await f.grpc.createMatch({ seed: 1, moveDeadlineMs: 5_000 });
        await assert.rejects(c.step(m.id, m.token, "right"), (e: TerritoryError) => {
          assert.equal(e.code, "deadline_exceeded", e.message);
          assert.equal(e.grpcCode, 4);
          return true;
        });
        await f.grpc.closeMatch(m.id, m.token);
      }
    } finally {
      c.close();
    }
  });
});

describe("an action that is no action", () => {
  it("is named in the error, over REST, gRPC and the Play stream alike", T, async () => {
    for (const c of [f.rest, f.grpc]) {
      const m = await c.createMatch({ defender: "nash" });
      await assert.rejects(c.step(m.id, m.token, "jump" as never), (e: TerritoryError) => {
        assert.equal(e.code, "unknown_action");
        assert.match(e.message, /"jump".*up, down, left, right or stay/);
        assert.equal(e.status, 400);
        return true;
      });
      await c.closeMatch(m.id, m.token);
    }
    const m = await f.grpc.createMatch({ defender: "nash" });
    const s = await f.grpc.play(m.id, m.token);
    await assert.rejects(s.act("jump" as never), (e: TerritoryError) => /"jump"/.test(e.message) && e.transport === "stream");
    assert.equal((await s.act("right")).observation.step, 1); // the stream goes on
    await s.close();
  });
});
