/** Pieces that need no server: the event-stream parser, names, learners, the agent, the proto. */

import assert from "node:assert/strict";
import { existsSync, readFileSync } from "node:fs";
import { join } from "node:path";
import { describe, it } from "node:test";

import * as grpc from "@grpc/grpc-js";

import { agent, moved } from "../examples/agent.js";
import { parseFlags } from "../examples/play.js";
import {
  type Observation,
  TerritoryError,
  findProto,
  parseRetryAfter,
  policyName,
  protoCandidates,
  serverSentEvents,
} from "../src/index.js";
import { grpcError, ownerOf, tournamentStatus } from "../src/grpc-wire.js";
import { Owners, resourceKey, resourceOfPath } from "../src/redirect.js";
import { PACKAGE_ROOT, REPO_ROOT } from "./helpers/server.js";

/** The body as chunks of `size` bytes. */
async function* chunks(text: string, size: number): AsyncGenerator<Uint8Array> {
  const bytes = new TextEncoder().encode(text);
  for (let i = 0; i < bytes.length; i += size) yield bytes.slice(i, i + size);
}

async function events(text: string, size: number) {
  const out = [];
  for await (const e of serverSentEvents(chunks(text, size))) out.push(e);
  return out;
}

describe("serverSentEvents", () => {
  const body =
    ": keep-alive\n" +
    "event: progress\ndata: {\"a\":1}\n\n" +
    "event: progress\r\ndata: {\"b\":\r\ndata: \"é\"}\r\n\r\n" +
    "data:plain\rid: 7\r\r" +
    "retry: 10\n\n" +
    "event: progress\ndata: last";
  const expected = [
    { event: "progress", data: '{"a":1}', id: undefined },
    { event: "progress", data: '{"b":\n"é"}', id: undefined },
    { event: "message", data: "plain", id: "7" },
    { event: "progress", data: "last", id: "7" },
  ];

  for (const size of [1, 2, 3, 7, 1000]) {
    it(`parses events split into ${size}-byte chunks`, async () => {
      assert.deepEqual(await events(body, size), expected);
    });
  }
});

describe("policyName", () => {
  it("expands short reference names with a preset", () => {
    assert.equal(policyName("minimax-q", "paper-6x6", "defender"), "paper-6x6/defender/minimax-q");
    assert.equal(policyName("nash", "paper-2x2", "invader"), "paper-2x2/invader/nash");
  });
  it("keeps names, ids and unknown words as they are", () => {
    assert.equal(policyName("paper-6x6/defender/nash", "paper-2x2", "defender"), "paper-6x6/defender/nash");
    assert.equal(policyName("pol_0123", "paper-6x6", "defender"), "pol_0123");
    assert.equal(policyName("minimax-q", undefined, "defender"), "minimax-q");
  });
});

describe("TerritoryError", () => {
  it("maps a gRPC code to the REST status", () => {
    const e = new TerritoryError("wrong_token", "no", { grpcCode: 7, transport: "grpc" });
    assert.equal(e.status, 403);
    assert.equal(e.grpcStatus, "PERMISSION_DENIED");
    assert.equal(new TerritoryError("x", "y", { httpStatus: 418, transport: "rest" }).status, 418);
    const limit = new TerritoryError("too_many_streams", "later", { grpcCode: 8, transport: "grpc" });
    assert.equal(limit.status, 429);
    assert.equal(limit.grpcStatus, "RESOURCE_EXHAUSTED");
    assert.equal(new TerritoryError("invalid_token", "who?", { grpcCode: 16, transport: "grpc" }).status, 401);
  });

  it("reads Retry-After as seconds or as an HTTP date", () => {
    assert.equal(parseRetryAfter("1"), 1000);
    assert.equal(parseRetryAfter(" 120 "), 120_000);
    const now = Date.parse("2026-12-16T18:00:00Z");
    assert.equal(parseRetryAfter("Wed, 16 Dec 2026 18:00:30 GMT", now), 30_000);
    assert.equal(parseRetryAfter("Wed, 16 Dec 2026 17:59:00 GMT", now), 0, "a date passed is now");
    for (const bad of [undefined, null, "", "soon", "-1", "1.5"]) {
      assert.equal(parseRetryAfter(bad), undefined, String(bad));
    }
  });

  it("takes a gRPC limit's retry-after metadata and code", () => {
    const metadata = new grpc.Metadata();
    metadata.set("x-error-code", "too_many_matches");
    metadata.set("retry-after", "3");
    const status = { code: 8, details: "too_many_matches: 2 matches are open", metadata };
    const e = grpcError(Object.assign(new Error(status.details), status) as grpc.ServiceError, "grpc");
    assert.equal(e.code, "too_many_matches");
    assert.equal(e.message, "2 matches are open");
    assert.equal(e.retryAfterMs, 3000);
    assert.equal(e.status, 429);
    const bare = Object.assign(new Error("x"), { ...status, metadata: new grpc.Metadata() });
    const none = grpcError(bare as grpc.ServiceError, "grpc");
    assert.equal(none.retryAfterMs, undefined);
  });
});

describe("redirects to the owning replica", () => {
  it("names the resource of a REST path, as the gRPC calls name it", () => {
    assert.equal(resourceOfPath("/v1/matches/m_ab12/step"), "matches/m_ab12");
    assert.equal(resourceOfPath("/v1/matches/m_ab12"), "matches/m_ab12");
    assert.equal(resourceOfPath("/v1/batches/b_1/reset"), resourceKey("batches", "b_1"));
    assert.equal(resourceOfPath("/v1/tournaments/tr_1/next"), resourceKey("tournaments", "tr_1"));
    assert.equal(resourceOfPath("/v1/trainings/t_1/events"), resourceKey("trainings", "t_1"));
    assert.equal(resourceOfPath("/v1/matches"), undefined);
    assert.equal(resourceOfPath("/v1/presets/paper-6x6"), undefined);
  });

  it("keeps the most recent owners, up to its limit", () => {
    const owners = new Owners(2);
    owners.set("matches/a", "http://one");
    owners.set("matches/b", "http://two");
    owners.set("matches/a", "http://three"); // a is now the most recent
    owners.set("matches/c", "http://four");
    assert.equal(owners.size, 2);
    assert.equal(owners.get("matches/a"), "http://three");
    assert.equal(owners.get("matches/b"), undefined);
    owners.forget("matches/a");
    assert.equal(owners.get("matches/a"), undefined);
    owners.set(undefined, "x");
    assert.equal(owners.get(undefined), undefined);
  });

  it("reads the owner's gRPC address of UNAVAILABLE with x-territory-owner-grpc, and of nothing else", () => {
    const status = (code: number, owner?: string) => {
      const metadata = new grpc.Metadata();
      metadata.set("x-error-code", "elsewhere");
      if (owner !== undefined) metadata.set("x-territory-owner-grpc", owner);
      return Object.assign(new Error("x"), { code, details: "elsewhere: owned by r_1", metadata }) as grpc.ServiceError;
    };
    assert.equal(ownerOf(status(14, "127.0.0.1:5001")), "127.0.0.1:5001");
    const e = grpcError(status(14, "127.0.0.1:5001"), "stream");
    assert.equal(e.code, "elsewhere");
    assert.equal(e.message, "owned by r_1");
    assert.equal(ownerOf(e), "127.0.0.1:5001", "through the TerritoryError made of it");
    assert.equal(ownerOf(status(14)), undefined);
    assert.equal(ownerOf(status(14, "")), undefined);
    assert.equal(ownerOf(status(14, "not an address")), undefined);
    assert.equal(ownerOf(status(9, "127.0.0.1:5001")), undefined, "only UNAVAILABLE redirects");
    assert.equal(ownerOf(new Error("x")), undefined);
  });
});

describe("tournamentStatus", () => {
  it("reads status_enum, and the deprecated word where the enum is unset", () => {
    assert.equal(tournamentStatus({ status_enum: "TOURNAMENT_STATUS_CANCELLED", status: "" }), "cancelled");
    assert.equal(tournamentStatus({ status_enum: "TOURNAMENT_STATUS_FAILED", status: "running" }), "failed");
    assert.equal(tournamentStatus({ status_enum: "TOURNAMENT_STATUS_UNSPECIFIED", status: "pending" }), "pending");
    assert.equal(tournamentStatus({ status: "finished" }), "finished");
  });
});

describe("the proto file", () => {
  it("is the package's own copy, and that copy is the repository's proto", () => {
    const p = findProto();
    assert.ok(existsSync(p), p);
    if (!process.env["TERRITORY_PROTO"]) {
      assert.equal(p, join(PACKAGE_ROOT, "proto", "territory", "v1", "territory.proto"));
    }
    const shipped = readFileSync(join(PACKAGE_ROOT, "proto", "territory", "v1", "territory.proto"));
    const repository = readFileSync(join(REPO_ROOT, "proto", "territory", "v1", "territory.proto"));
    assert.ok(
      shipped.equals(repository),
      "clients/node/proto/territory/v1/territory.proto differs from proto/: run `npm run build` (it copies the proto)",
    );
  });
  it("an explicit path comes first", () => {
    assert.equal(protoCandidates("/x/y.proto")[0], "/x/y.proto");
    assert.equal(findProto("/x/y.proto"), "/x/y.proto");
  });
});

describe("the example agent", () => {
  const obs = (over: Partial<Observation>): Observation => ({
    role: "invader",
    episode: 1,
    step: 0,
    invader: { x: 0, y: 0 },
    defender: { x: 0, y: 5 },
    territory: { x: 4, y: 4 },
    state_id: 30,
    legal_actions: ["up", "down", "left", "right"],
    done: false,
    ...over,
  });

  it("moves the invader towards the territory, away from the defender", () => {
    assert.equal(agent(obs({})), "right");
    assert.equal(agent(obs({ invader: { x: 4, y: 1 } })), "down");
  });

  it("moves the defender towards the invader", () => {
    const a = agent(obs({ role: "defender", invader: { x: 3, y: 0 }, defender: { x: 0, y: 0 } }));
    assert.equal(a, "right");
  });

  it("knows a move off the grid stays put, given the game", () => {
    assert.deepEqual(moved({ x: 0, y: 0 }, "up", { width: 6, height: 6 }), { x: 0, y: 0 });
    assert.deepEqual(moved({ x: 0, y: 0 }, "up"), { x: 0, y: -1 });
  });

  it("reads its flags", () => {
    assert.deepEqual(parseFlags(["--help"]), { help: true });
    const f = parseFlags(["--url", "h:1", "--episodes", "3", "--policy", "nash", "--json"]);
    assert.ok(!("help" in f));
    assert.deepEqual(f, {
      json: true,
      config: { url: "h:1", episodes: 3, policy: "nash", role: "invader", preset: "paper-6x6", seed: 1, reproducible: false },
    });
    const r = parseFlags(["--url", "h:1", "--seed", "4", "--reproducible"]);
    assert.ok(!("help" in r) && r.config.seed === 4 && r.config.reproducible === true);
    assert.throws(() => parseFlags(["--episodes", "0"]), /--episodes/);
    assert.throws(() => parseFlags(["--role", "king"]), /--role/);
    assert.throws(() => parseFlags(["--nope"]));
  });
});
