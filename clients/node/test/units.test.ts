/** Pieces that need no server: the event-stream parser, names, learners, the agent, the proto. */

import assert from "node:assert/strict";
import { existsSync, readFileSync } from "node:fs";
import { join } from "node:path";
import { describe, it } from "node:test";

import { agent, moved } from "../examples/agent.js";
import { parseFlags } from "../examples/play.js";
import {
  type Observation,
  TerritoryError,
  findProto,
  policyName,
  protoCandidates,
  serverSentEvents,
} from "../src/index.js";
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
      "clients/node/proto/territory/v1/territory.proto differs from proto/: run `npm run sync-proto` and commit it",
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
      config: { url: "h:1", episodes: 3, policy: "nash", role: "invader", preset: "paper-6x6", seed: 1 },
    });
    assert.throws(() => parseFlags(["--episodes", "0"]), /--episodes/);
    assert.throws(() => parseFlags(["--role", "king"]), /--role/);
    assert.throws(() => parseFlags(["--nope"]));
  });
});
