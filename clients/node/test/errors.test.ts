/** Errors: the server's code, message and status, the same over both transports. */

import assert from "node:assert/strict";
import { createServer } from "node:net";
import { describe, it } from "node:test";

import {
  type CreateTournamentOptions,
  type CreatedMatch,
  FINAL_TRAINING_STATUSES,
  GrpcClient,
  HTTP_STATUS_OF_GRPC,
  type JsonObject,
  RestClient,
  type StartTrainingOptions,
  type TerritoryClient,
  TerritoryError,
  isTerritoryError,
} from "../src/index.js";
import { TRANSPORTS, clientOf, useServer } from "./helpers/fixture.js";

const f = useServer();

/** No test may hang the run. */
const T = { timeout: 30_000 };

/** A small grid with no territory yet. */
const GRID = { width: 3, height: 3, invader_start: [0, 0] as [number, number], defender_start: [2, 2] as [number, number] };

let solved = 0;

/** A custom game the server has not solved: the territory's column differs each call. */
function aNewGame() {
  const n = ++solved;
  return { width: 2 + n, height: 3, territory: [n, 1] as [number, number], invader_start: [0, 0] as [number, number], defender_start: [1 + n, 2] as [number, number] };
}

/** The admin token of the strict server. */
const ADMIN = "table-admin-token";

/** What a provoking function may use: its server's admin token (none on the plain one). */
interface Ctx {
  admin: string | undefined;
  http: string;
}

/** Makes the fault happen through the client (it must reject). */
type Provoke = (c: TerritoryClient, ctx: Ctx) => Promise<unknown>;

/** One more way to the same code, with its REST status where it is not the row's. */
interface Variant {
  name: string;
  call: Provoke;
  http?: number;
}

type GrpcName = "INVALID_ARGUMENT" | "UNAUTHENTICATED" | "PERMISSION_DENIED" | "NOT_FOUND" | "ALREADY_EXISTS" | "FAILED_PRECONDITION" | "RESOURCE_EXHAUSTED" | "UNAVAILABLE" | "INTERNAL";

/**
 * A row of the error table: the REST status of the provoked fault (a code may have others:
 * `invalid_spec` is 400 for a malformed spec, 422 for a well-formed one against a rule;
 * undefined: not sent over REST), the gRPC status (its REST equivalent is `status` over
 * gRPC; undefined: not sent over gRPC), and how a client provokes it over each transport or
 * a one-line reason a client test cannot.
 */
interface Row {
  http: number | undefined;
  grpc: GrpcName | undefined;
  rest: Provoke | string;
  grpcCall: Provoke | string;
  /** `strict`: a server with an admin token and low limits. */
  on?: "strict";
  more?: Variant[];
}

const both = (p: Provoke) => ({ rest: p, grpcCall: p });
const neither = (reason: string) => ({ rest: reason, grpcCall: reason });

/** Opens a match against a server policy. */
async function open(c: TerritoryClient, seed = 1) {
  return c.createMatch({ invader: "remote", defender: "minimax-q", seed });
}

/** Runs `f` in a fresh match (against the Nash defender), closed afterwards. */
function inMatch(f: (c: TerritoryClient, m: CreatedMatch) => Promise<unknown>): Provoke {
  return async (c) => {
    const m = await c.createMatch({ invader: "remote", defender: "nash", seed: 1 });
    try {
      return await f(c, m);
    } finally {
      await c.closeMatch(m.id, m.token).catch(() => undefined);
    }
  };
}

/** Runs `f` while the invader's step waits for the defender (two remote seats). */
function whileAStepWaits(f: (c: TerritoryClient, m: CreatedMatch) => Promise<unknown>): Provoke {
  return async (c) => {
    const m = await c.createMatch({ invader: "remote", defender: "remote", seed: 1 });
    const waiting = c.step(m.id, m.tokens.invader!, "right").catch(() => undefined);
    await new Promise((r) => setTimeout(r, 300));
    try {
      return await f(c, m);
    } finally {
      await c.closeMatch(m.id, m.tokens.defender!).catch(() => undefined);
      await waiting;
    }
  };
}

/** Runs `f` on a fresh batch of two matches, closed afterwards. */
function inBatch(f: (c: TerritoryClient, id: string, token: string) => Promise<unknown>): Provoke {
  return async (c) => {
    const b = await c.createBatch({ role: "invader", opponent: "random", numMatches: 2, seed: 1 });
    try {
      return await f(c, b.batch.id, b.token);
    } finally {
      await c.closeBatch(b.batch.id, b.token).catch(() => undefined);
    }
  };
}

async function aPolicyDocument(c: TerritoryClient): Promise<JsonObject> {
  return (await c.getPolicy("paper-2x2/invader/nash")).document as JsonObject;
}

function upload(name: string, document?: JsonObject, admin = true): Provoke {
  return async (c, ctx) =>
    c.uploadPolicy(name, document ?? (await aPolicyDocument(c)), admin && ctx.admin ? { adminToken: ctx.admin } : {});
}

function tournament(options: Partial<CreateTournamentOptions>): Provoke {
  return (c, ctx) =>
    c.createTournament({
      preset: "paper-6x6",
      entrants: [
        { name: "a", policy: "nash" },
        { name: "b", policy: "random" },
      ],
      ...options,
      ...(ctx.admin ? { adminToken: ctx.admin } : {}),
    });
}

function training(options: Partial<StartTrainingOptions>): Provoke {
  return (c, ctx) =>
    c.startTraining({
      preset: "paper-2x2",
      defender: "minimax-q",
      invader: "random",
      iterations: 10,
      ...options,
      ...(ctx.admin ? { adminToken: ctx.admin } : {}),
    });
}

async function until(what: string, done: () => Promise<boolean>, timeoutMs = 15_000): Promise<void> {
  const deadline = Date.now() + timeoutMs;
  while (!(await done())) {
    assert.ok(Date.now() < deadline, `${what} within ${timeoutMs} ms`);
    await new Promise((r) => setTimeout(r, 50));
  }
}

const remotePair = [
  { name: "a", remote: true as const },
  { name: "b", remote: true as const },
];

const DM_ENV = "dm_env_rpc only (the Environment service): the clients do not speak dm_env_rpc";
const STREAM_PROTOCOL = "a Play/PlayBatch/Compete stream message out of protocol order: the clients' stream sessions never send one";

/** Every code the server can send (the ErrorCode schema of /openapi.json). */
const TABLE: Record<string, Row> = {
  action_pending: { http: 409, grpc: "FAILED_PRECONDITION", ...both(whileAStepWaits((c, m) => c.step(m.id, m.tokens.invader!, "right"))) },
  admin_token_required: { http: 401, grpc: "UNAUTHENTICATED", ...both(upload("table/no-admin", undefined, false)), on: "strict" },
  already_exists: { http: 409, grpc: "ALREADY_EXISTS", ...neither("a storage conflict that one replica's requests do not reach (a policy name taken is policy_exists)") },
  already_joined: { http: undefined, grpc: "INVALID_ARGUMENT", rest: "gRPC only: a stream's second join", grpcCall: STREAM_PROTOCOL },
  bad_admin_token: {
    http: 403,
    grpc: "PERMISSION_DENIED",
    ...both(async (c) => c.uploadPolicy("table/bad-admin", await aPolicyDocument(c), { adminToken: "wrong" })),
    on: "strict",
  },
  bad_authorization: { http: 401, grpc: "UNAUTHENTICATED", ...neither("an authorization that is not `Bearer <token>`: the clients always send that form") },
  batch_not_found: { http: 404, grpc: "NOT_FOUND", ...both((c) => c.getBatch("b_0000000000000000")) },
  batch_size_mismatch: { http: 422, grpc: "INVALID_ARGUMENT", ...both(inBatch((c, id, token) => c.stepBatch(id, token, [0]))) },
  body_too_large: {
    http: 413,
    grpc: "INVALID_ARGUMENT",
    rest: (c) => c.createMatch({ game: { ...GRID, territory: [1, 1], pad: "x".repeat(100_000) } as never, defender: "nash" }),
    grpcCall: "a stream message past the size limit; a unary request past gRPC's 4 MiB is OUT_OF_RANGE from the transport, with no code",
  },
  cancelled: { http: undefined, grpc: undefined, ...neither("listed, but no request is answered with it: the server constructs no error of this code") },
  duplicate_entrant: {
    http: 422,
    grpc: "INVALID_ARGUMENT",
    ...both(tournament({ entrants: [{ name: "a", policy: "nash" }, { name: "a", policy: "random" }] })),
  },
  elsewhere: { http: 307, grpc: "UNAVAILABLE", ...neither("needs a second replica (replicas.test.ts), and the clients follow the redirect themselves") },
  empty_request: { http: undefined, grpc: "INVALID_ARGUMENT", rest: "gRPC only: a stream request that sets no field", grpcCall: STREAM_PROTOCOL },
  episode_over: {
    http: 409,
    grpc: "FAILED_PRECONDITION",
    ...both(async (c) => {
      // paper-2x2: an episode ends after one or two moves.
      const m = await c.createMatch({ preset: "paper-2x2", invader: "remote", defender: "nash", seed: 1 });
      try {
        let r = await c.step(m.id, m.token, "right");
        if (!r.done) r = await c.step(m.id, m.token, "down");
        assert.equal(r.done, true);
        return await c.step(m.id, m.token, "right");
      } finally {
        await c.closeMatch(m.id, m.token);
      }
    }),
  },
  game_too_large: {
    http: 413,
    grpc: "INVALID_ARGUMENT",
    ...both((c) => c.solution({ game: { width: 60, height: 60, territory: [1, 1], invader_start: [0, 0], defender_start: [59, 59] } })),
  },
  illegal_action: { http: 422, grpc: "INVALID_ARGUMENT", ...both(inMatch((c, m) => c.step(m.id, m.token, "stay"))) },
  internal: { http: 500, grpc: "INTERNAL", ...neither("a fault of the server") },
  interrupted: { http: 503, grpc: "UNAVAILABLE", ...neither("the server stopping while the request runs") },
  invalid_batch_size: { http: 400, grpc: "INVALID_ARGUMENT", ...both((c) => c.createBatch({ role: "invader", opponent: "random", numMatches: 0 })) },
  invalid_deadline: { http: 400, grpc: "INVALID_ARGUMENT", ...both((c) => c.createMatch({ defender: "nash", moveDeadlineMs: 1e9 })) },
  invalid_entrant: {
    http: 400,
    grpc: "INVALID_ARGUMENT",
    ...both(tournament({ entrants: [{ name: "a", policy: "nash" }, { name: "", policy: "random" }] })),
  },
  invalid_episodes: { http: 400, grpc: "INVALID_ARGUMENT", ...both(tournament({ episodes: 0 })) },
  invalid_eval_episodes: { http: 400, grpc: "INVALID_ARGUMENT", ...both(training({ evalEvery: 10, evalEpisodes: 0 })) },
  invalid_eval_every: { http: 422, grpc: "INVALID_ARGUMENT", ...both(training({ iterations: 100_000, evalEvery: 1 })) },
  invalid_grace: { http: 400, grpc: "INVALID_ARGUMENT", ...both(tournament({ graceMs: 1e9 })) },
  invalid_iterations: { http: 400, grpc: "INVALID_ARGUMENT", ...both(training({ iterations: 0 })) },
  invalid_learner: {
    http: 422,
    grpc: "INVALID_ARGUMENT",
    ...both(training({ defender: "wolf-phc:no_such_parameter=1" })),
    more: [{ name: "an unknown learner", call: training({ defender: "no-such-algorithm" }), http: 400 }],
  },
  invalid_name: { http: 400, grpc: "INVALID_ARGUMENT", ...both(upload("bad\nname")) },
  invalid_opponents: {
    http: 422,
    grpc: "INVALID_ARGUMENT",
    ...both((c) => c.createBatch({ role: "invader", opponents: ["random", "random", "random"], numMatches: 2 })),
  },
  invalid_policy: { http: 400, grpc: "INVALID_ARGUMENT", ...both(upload("table/invalid-policy", { hello: 1 })) },
  invalid_request: {
    http: 400,
    grpc: "INVALID_ARGUMENT",
    ...both((c) => c.listMatches({ limit: 0 })),
    more: [
      {
        name: "a match that names its game twice",
        call: (c) =>
          c.createMatch({
            preset: "paper-6x6",
            game: { width: 3, height: 3, territory: [1, 1], invader_start: [0, 0], defender_start: [2, 2] },
          }),
      },
    ],
  },
  invalid_setting: { http: undefined, grpc: "INVALID_ARGUMENT", ...neither(DM_ENV) },
  invalid_tensor: { http: undefined, grpc: "INVALID_ARGUMENT", ...neither(DM_ENV) },
  invalid_spec: {
    http: 422,
    grpc: "INVALID_ARGUMENT",
    ...both((c) => c.createMatch({ game: { ...GRID, territory: [5, 5] } })),
    more: [
      {
        name: "a zero-sized grid",
        call: (c) => c.createMatch({ game: { width: 0, height: 3, territory: [1, 1], invader_start: [0, 0], defender_start: [2, 2] } }),
        http: 400,
      },
      { name: "a game that starts on the territory", call: (c) => c.createMatch({ game: { ...GRID, territory: [0, 0] } }) },
    ],
  },
  invalid_token: {
    http: 401,
    grpc: "UNAUTHENTICATED",
    ...both(inMatch((c, m) => c.step(m.id, "not-a-token", "right"))),
    more: [{ name: "a token of a token's shape", call: inMatch((c, m) => c.reset(m.id, "0123456789abcdef0123456789abcdef")) }],
  },
  join_first: { http: undefined, grpc: "INVALID_ARGUMENT", rest: "gRPC only: a stream whose first request is not a join", grpcCall: STREAM_PROTOCOL },
  malformed_json: { http: 400, grpc: undefined, rest: "a body that is not JSON: the client always sends JSON", grpcCall: "REST only: gRPC bodies are protobuf" },
  match_closed: {
    http: 503,
    grpc: "UNAVAILABLE",
    ...neither("a waiting step whose match is dropped from memory under it: closing the match answers the waiting step match_over"),
  },
  match_not_found: { http: 404, grpc: "NOT_FOUND", ...both((c) => c.getMatch("m_0000000000000000")) },
  match_over: {
    http: 409,
    grpc: "FAILED_PRECONDITION",
    ...both(async (c) => {
      const m = await open(c);
      await c.closeMatch(m.id, m.token);
      return c.step(m.id, m.token, "right");
    }),
  },
  method_not_allowed: { http: 405, grpc: undefined, rest: "a method a route does not take: the client sends each route's own", grpcCall: "REST only: a gRPC method is its path" },
  missing_token: { http: 401, grpc: "UNAUTHENTICATED", ...both(inMatch((c, m) => c.step(m.id, "", "right"))) },
  move_pending: { http: 409, grpc: "FAILED_PRECONDITION", ...both(whileAStepWaits((c, m) => c.reset(m.id, m.tokens.defender!))) },
  no_remote_seat: { http: 422, grpc: "INVALID_ARGUMENT", ...both((c) => c.createMatch({ invader: "nash", defender: "nash" })) },
  not_found: {
    http: 404,
    grpc: "NOT_FOUND",
    rest: (c) => c.getPolicy(""),
    grpcCall: "REST only, a path no route serves (an empty name); gRPC answers the resource's own code (policy_not_found)",
  },
  not_joined: { http: undefined, grpc: "FAILED_PRECONDITION", ...neither(DM_ENV) },
  not_ready: { http: 503, grpc: "UNAVAILABLE", ...neither("the server starting or stopping") },
  not_world_member: { http: undefined, grpc: "PERMISSION_DENIED", ...neither(DM_ENV) },
  policy_exists: {
    http: 409,
    grpc: "ALREADY_EXISTS",
    ...both(async (c, ctx) => {
      const name = `table/policy-exists/${c.transport}/${process.hrtime.bigint()}`;
      await upload(name)(c, ctx);
      return upload(name)(c, ctx);
    }),
  },
  policy_mismatch: { http: 422, grpc: "INVALID_ARGUMENT", ...both((c) => c.createMatch({ invader: "paper-2x2/invader/nash", defender: "remote" })) },
  policy_not_found: {
    http: 404,
    grpc: "NOT_FOUND",
    ...both((c) => c.getPolicy("paper-6x6/defender/no-such-policy")),
    more: [{ name: "a seat of an unknown policy", call: (c) => c.createMatch({ invader: "remote", defender: "no-such-policy" }) }],
  },
  request_timeout: { http: 503, grpc: "UNAVAILABLE", ...neither("no reply within the server's request time limit (minutes)") },
  seat_taken: { http: undefined, grpc: "FAILED_PRECONDITION", ...neither(DM_ENV) },
  shutting_down: { http: 503, grpc: "UNAVAILABLE", ...neither("the server stopping") },
  stale_step: { http: 409, grpc: "FAILED_PRECONDITION", ...both(inMatch((c, m) => c.step(m.id, m.token, "down", { expectedStep: 5 }))) },
  too_few_entrants: { http: 400, grpc: "INVALID_ARGUMENT", ...both(tournament({ entrants: [{ name: "a", policy: "nash" }] })) },
  too_many_connections: {
    http: 503,
    grpc: "UNAVAILABLE",
    ...neither("a connection limit low enough to trip also refuses the test's own connections to that server"),
  },
  too_many_entrants: {
    http: 400,
    grpc: "INVALID_ARGUMENT",
    ...both(tournament({ entrants: Array.from({ length: 200 }, (_, i) => ({ name: `e${i}`, policy: "random" })) })),
  },
  too_many_matches: {
    http: 429,
    grpc: "RESOURCE_EXHAUSTED",
    // The strict server takes two open matches.
    ...both(async (c) => {
      const opened = [await open(c), await open(c)];
      try {
        return await open(c);
      } finally {
        for (const m of opened) await c.closeMatch(m.id, m.token);
      }
    }),
    on: "strict",
  },
  too_many_solves: {
    http: 429,
    grpc: "RESOURCE_EXHAUSTED",
    // The strict server: one new solution a minute per client address. Over gRPC, after
    // REST's two, the first is already over the limit.
    ...both(async (c) => {
      await c.solution({ game: aNewGame() });
      return await c.solution({ game: aNewGame() });
    }),
    on: "strict",
  },
  too_many_streams: {
    http: 429,
    grpc: "RESOURCE_EXHAUSTED",
    // An entrant's token holds at most four long-polls: of five at once, one is refused.
    rest: async (c, ctx) => {
      const t = await c.createTournament({ preset: "paper-2x2", entrants: remotePair, episodes: 1, graceMs: 60_000 });
      try {
        const polls = Array.from({ length: 5 }, () => new RestClient(ctx.http, { timeoutMs: 30_000 }));
        const answers = await Promise.allSettled(polls.map((p) => p.nextMatch(t.id, t.tokens["a"]!, { waitMs: 2000 })));
        polls.forEach((p) => p.close());
        const refused = answers.filter((a) => a.status === "rejected");
        assert.equal(refused.length, 1, JSON.stringify(answers));
        throw (refused[0] as PromiseRejectedResult).reason;
      } finally {
        await c.cancelTournament(t.id);
      }
    },
    grpcCall: "a token's streams over gRPC are Compete streams, each held by compete() until the tournament ends",
  },
  too_many_tournaments: {
    http: 429,
    grpc: "RESOURCE_EXHAUSTED",
    // The strict server: one tournament per client address.
    ...both(async (c, ctx) => {
      const t = await c.createTournament({ preset: "paper-2x2", entrants: remotePair, graceMs: 60_000, adminToken: ctx.admin });
      try {
        return await c.createTournament({ preset: "paper-2x2", entrants: remotePair, adminToken: ctx.admin });
      } finally {
        await c.cancelTournament(t.id, { adminToken: ctx.admin });
        await until("cancelled", async () => (await c.getTournament(t.id)).status === "cancelled");
      }
    }),
    on: "strict",
  },
  too_many_trainings: {
    http: 429,
    grpc: "RESOURCE_EXHAUSTED",
    // The strict server: one training per client address.
    ...both(async (c, ctx) => {
      const long = { preset: "paper-2x2", defender: "minimax-q", invader: "random", iterations: 1e8, adminToken: ctx.admin };
      const t = await c.startTraining(long);
      try {
        return await c.startTraining(long);
      } finally {
        await c.cancelTraining(t.id, { adminToken: ctx.admin });
        await until("cancelled", async () => FINAL_TRAINING_STATUSES.has((await c.getTraining(t.id)).status));
      }
    }),
    on: "strict",
  },
  tournament_not_found: { http: 404, grpc: "NOT_FOUND", ...both((c) => c.getTournament("tr_0000000000000000")) },
  tournament_over: {
    http: 409,
    grpc: "FAILED_PRECONDITION",
    ...both(async (c) => {
      const t = await c.createTournament({ preset: "paper-2x2", entrants: [{ name: "a", remote: true }, { name: "b", policy: "nash" }], episodes: 1 });
      await c.cancelTournament(t.id);
      await until("cancelled", async () => (await c.getTournament(t.id)).status === "cancelled");
      return c.cancelTournament(t.id);
    }),
  },
  tournament_resuming: {
    http: 503,
    grpc: "UNAVAILABLE",
    ...neither("a second replica taking over a tournament whose coordinator is gone (replicas.test.ts)"),
  },
  tournament_too_large: {
    http: 422,
    grpc: "INVALID_ARGUMENT",
    ...both(tournament({ entrants: Array.from({ length: 30 }, (_, i) => ({ name: `e${i}`, policy: "random" })), episodes: 100_000 })),
  },
  training_not_found: {
    http: 404,
    grpc: "NOT_FOUND",
    ...both((c) => c.getTraining("t_0000000000000000")),
    more: [
      {
        name: "following an unknown training",
        call: async (c) => {
          for await (const _ of c.watchTraining("t_0000000000000000")) {
            // nothing
          }
        },
      },
    ],
  },
  training_queue_full: {
    http: 429,
    grpc: "RESOURCE_EXHAUSTED",
    ...neither("the training queue (workers + 8) full: that many long trainings would take the test machine's cores"),
  },
  unknown_action: {
    http: 400,
    grpc: "INVALID_ARGUMENT",
    // Over gRPC refused before it is sent (the proto has no value for it), with REST's status.
    ...both(inMatch((c, m) => c.step(m.id, m.token, "jump" as never))),
    more: [{ name: "an integer", call: inMatch((c, m) => c.step(m.id, m.token, 3 as never)) }],
  },
  unknown_preset: { http: 404, grpc: "NOT_FOUND", ...both((c) => c.getPreset("paper-9x9")) },
  world_in_use: { http: undefined, grpc: "FAILED_PRECONDITION", ...neither(DM_ENV) },
  world_not_found: { http: undefined, grpc: "NOT_FOUND", ...neither(DM_ENV) },
  wrong_token: {
    http: 403,
    grpc: "PERMISSION_DENIED",
    ...both(async (c) => {
      const [m, other] = [await open(c), await open(c, 2)];
      try {
        return await c.step(m.id, other.token, "right");
      } finally {
        await c.closeMatch(other.id, other.token);
        await c.closeMatch(m.id, m.token);
      }
    }),
    more: [
      {
        name: "closing with the token of another match's seat",
        call: async (c) => {
          const [m, other] = [await open(c), await open(c, 2)];
          try {
            return await c.closeMatch(m.id, other.token);
          } finally {
            await c.closeMatch(other.id, other.token);
            await c.closeMatch(m.id, m.token);
          }
        },
      },
    ],
  },
};

const strict = useServer({
  args: ["--admin-token", ADMIN, "--max-open-matches", "2", "--max-trainings-per-address", "1", "--max-tournaments-per-address", "1", "--max-solves-per-address", "1"],
});

describe("the error table", () => {
  it("has a row for every code of the server's /openapi.json, and none for a code it no longer has", T, async () => {
    const document = (await (await fetch(`${f.server.http}/openapi.json`)).json()) as {
      components: { schemas: { ErrorCode: { enum: string[] } } };
    };
    const codes = document.components.schemas.ErrorCode.enum;
    assert.equal(new Set(codes).size, codes.length);
    const missing = codes.filter((c) => !(c in TABLE)).sort();
    const stale = Object.keys(TABLE).filter((c) => !codes.includes(c)).sort();
    assert.deepEqual(missing, [], "codes of the server without a row");
    assert.deepEqual(stale, [], "rows of codes the server no longer has");
    for (const [code, row] of Object.entries(TABLE)) {
      for (const how of [row.rest, row.grpcCall]) assert.ok(typeof how === "function" || how.length > 0, code);
      if (typeof row.rest === "function") assert.notEqual(row.http, undefined, code);
      if (typeof row.grpcCall === "function") assert.notEqual(row.grpc, undefined, code);
    }
  });

  for (const [code, row] of Object.entries(TABLE)) {
    if (typeof row.rest !== "function" && typeof row.grpcCall !== "function") continue;
    it(`${code}: provoked over REST and gRPC, with its code and statuses`, { timeout: 60_000 }, async () => {
      const fixture = row.on === "strict" ? strict : f;
      const ctx: Ctx = { admin: row.on === "strict" ? ADMIN : undefined, http: fixture.server.http };
      const codes = new Set<string>();
      for (const transport of TRANSPORTS) {
        const primary = transport === "rest" ? row.rest : row.grpcCall;
        if (typeof primary !== "function") continue;
        const cases: Variant[] = [{ name: "the row's", call: primary }, ...(typeof primary === "function" ? (row.more ?? []) : [])];
        for (const c of cases) {
          const http = c.http ?? row.http;
          await assert.rejects(c.call(clientOf(fixture, transport), ctx), (e: unknown) => {
            assert.ok(e instanceof TerritoryError, String(e));
            assert.ok(e instanceof Error);
            assert.equal(e.name, "TerritoryError");
            assert.equal(e.code, code, `${transport}, ${c.name}: ${e.message}`);
            assert.ok(e.message.length > 0);
            assert.ok(!e.message.startsWith(`${code}:`), "the code is not left in the message");
            if (transport === "rest") {
              assert.equal(e.transport, "rest");
              assert.equal(e.httpStatus, http, c.name);
              assert.equal(e.grpcCode, undefined);
              assert.equal(e.status, http, "status is the HTTP status");
            } else {
              assert.ok(e.transport === "grpc" || e.transport === "stream", e.transport);
              assert.equal(e.grpcStatus, row.grpc, c.name);
              assert.equal(e.httpStatus, undefined);
              assert.equal(e.status, HTTP_STATUS_OF_GRPC[e.grpcCode!], "status is the gRPC code's REST equivalent");
            }
            if (e.status === 429) assert.ok((e.retryAfterMs ?? 0) >= 1000, "a limit says when to retry");
            else assert.equal(e.retryAfterMs, undefined, "only a limit says when to retry");
            assert.ok(isTerritoryError(e, code));
            codes.add(e.code);
            return true;
          });
        }
      }
      assert.deepEqual([...codes], [code], "both transports give the same code");
    });
  }
});

describe("a body far past the server's limit", () => {
  const game = (size: number) => ({ ...GRID, territory: [1, 1], pad: "x".repeat(size) }) as never;

  // The server answers 413 and closes the connection without reading the rest of such a
  // body: the client reads that answer although sending the rest failed, not wrong_port
  // (the REST port answers the HTTP/2 preface too) nor a write error.
  for (const size of [1_000_000, 5_300_000, 20_000_000]) {
    it(`is body_too_large (413) at ${size} bytes, ten times over, and the client goes on`, T, async () => {
      const c = new RestClient(f.server.http, { timeoutMs: 30_000 });
      try {
        // The server resets the connection after its 413 with the body unread, so a try
        // may lose that answer: it must then say the body is most likely too large.
        let answered = 0;
        for (let i = 0; i < 10; i++) {
          await assert.rejects(c.createMatch({ game: game(size), defender: "nash" }), (e: unknown) => {
            assert.ok(e instanceof TerritoryError, String(e));
            if (e.code === "connection_failed") {
              assert.match(e.message, /too large/, `try ${i}: ${e.message}`);
              return true;
            }
            assert.equal(e.code, "body_too_large", `try ${i}: ${e.message}`);
            assert.equal(e.httpStatus, 413);
            assert.match(e.message, /65536 bytes/);
            answered += 1;
            return true;
          });
        }
        assert.ok(answered >= 5, `only ${answered} of 10 tries read the 413`);
        assert.ok((await c.listPresets()).length > 0);
      } finally {
        c.close();
      }
    });
  }

  it("sent to the gRPC port is still wrong_port", T, async () => {
    const c = new RestClient(`http://${f.server.grpc}`, { timeoutMs: 30_000 });
    try {
      await assert.rejects(c.createMatch({ game: game(5_300_000), defender: "nash" }), (e: unknown) => {
        assert.ok(e instanceof TerritoryError, String(e));
        assert.equal(e.code, "wrong_port", e.message);
        assert.match(e.message, /gRPC port/);
        return true;
      });
    } finally {
      c.close();
    }
  });
});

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

describe("a match step's action that is not a name", () => {
  // A step's action is a name; an integer is an action index in a batch step only.
  const values: unknown[] = [3, undefined, null, { action: "right" }, true];
  const message = (v: unknown) =>
    `unknown action ${v === undefined ? "undefined" : JSON.stringify(v)}: an action is one of up, down, left, right or stay (integers are action indices in a batch only)`;
  const check = (e: unknown, transport: string, v: unknown) => {
    assert.ok(e instanceof TerritoryError, String(e));
    assert.deepEqual([e.code, e.message, e.transport], ["unknown_action", message(v), transport]);
    assert.equal(e.status, 400);
    if (transport === "rest") assert.deepEqual([e.httpStatus, e.grpcCode], [400, undefined]);
    else assert.deepEqual([e.httpStatus, e.grpcCode, e.grpcStatus], [undefined, 3, "INVALID_ARGUMENT"]);
    return true;
  };

  it("is unknown_action before sending, over REST, gRPC and the Play stream alike", T, async () => {
    for (const c of [f.rest, f.grpc]) {
      const m = await c.createMatch({ defender: "nash", seed: 1 });
      for (const v of values) {
        await assert.rejects(c.step(m.id, m.token, v as never), (e) => check(e, c.transport, v));
      }
      assert.equal((await c.step(m.id, m.token, "right")).observation.step, 1, "nothing had moved");
      await c.closeMatch(m.id, m.token);
    }
    const m = await f.grpc.createMatch({ defender: "nash", seed: 1 });
    const s = await f.grpc.play(m.id, m.token);
    for (const v of values) await assert.rejects(s.act(v as never), (e) => check(e, "stream", v));
    assert.equal((await s.act("right")).observation.step, 1); // the stream goes on
    await s.close();
  });

  it("is the REST server's own answer to {\"action\": 3}", T, async () => {
    const m = await f.rest.createMatch({ defender: "nash", seed: 1 });
    try {
      const refused = await f.rest.step(m.id, m.token, 3 as never).catch((e: TerritoryError) => e);
      assert.ok(refused instanceof TerritoryError);
      const reply = await fetch(`${f.server.http}/v1/matches/${m.id}/step`, {
        method: "POST",
        headers: { "content-type": "application/json", authorization: `Bearer ${m.token}` },
        body: '{"action": 3}',
      });
      assert.equal(reply.status, 400);
      const { error } = (await reply.json()) as { error: { code: string; message: string } };
      assert.equal(error.code, refused.code);
      assert.equal(error.message, `\`action\`: ${refused.message}`);
    } finally {
      await f.rest.closeMatch(m.id, m.token);
    }
  });
});
