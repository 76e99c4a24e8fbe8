/**
 * One address rule for every client and example: `host:port` for gRPC, `http(s)://` for
 * REST, either form read by a client of one transport, the transport picked by the form
 * where none is given; a clear error otherwise, and a client on the other transport's
 * port told so.
 */

import assert from "node:assert/strict";
import { execFile } from "node:child_process";
import { join } from "node:path";
import { describe, it } from "node:test";
import { promisify } from "node:util";

import { GrpcClient, RestClient, TerritoryError, grpcAddress, restUrl, transportOf } from "../src/index.js";
import { useServer } from "./helpers/fixture.js";
import { PACKAGE_ROOT } from "./helpers/server.js";

const f = useServer();
const T = { timeout: 30_000 };

function code(fn: () => unknown): string {
  try {
    fn();
    return "ok";
  } catch (e) {
    return e instanceof TerritoryError ? `${e.code}: ${e.message}` : String(e);
  }
}

async function rejection(p: Promise<unknown>): Promise<TerritoryError> {
  try {
    await p;
  } catch (e) {
    assert.ok(e instanceof TerritoryError, String(e));
    return e;
  }
  assert.fail("it did not reject");
}

describe("address forms", () => {
  it("gRPC: host:port, grpc://, http://; no TLS, no path, no bare host", () => {
    for (const [given, target] of [
      ["127.0.0.1:50051", "127.0.0.1:50051"],
      ["[::1]:50051", "[::1]:50051"],
      ["grpc://127.0.0.1:50051", "127.0.0.1:50051"],
      ["http://127.0.0.1:50051/", "127.0.0.1:50051"],
      ["dns:///example.org:50051", "dns:///example.org:50051"],
      ["unix:/tmp/territory.sock", "unix:/tmp/territory.sock"],
    ]) {
      assert.equal(grpcAddress(given as string), target, given);
    }
    for (const [bad, hint] of [
      ["https://127.0.0.1:50051", /no TLS/],
      ["127.0.0.1", /host:port/],
      ["http://127.0.0.1:50051/v1", /host:port/],
      ["ftp://127.0.0.1:21", /host:port/],
      ["", /host:port/],
    ] as const) {
      assert.match(code(() => grpcAddress(bad)), new RegExp(`^invalid_address: .*${hint.source}`), bad);
    }
    assert.match(code(() => new GrpcClient("https://127.0.0.1:1")), /^invalid_address/);
  });

  it("REST: http(s)://, host:port; not grpc://, not a bare host", () => {
    for (const [given, base] of [
      ["http://127.0.0.1:8080/", "http://127.0.0.1:8080"],
      ["https://example.org/territory/", "https://example.org/territory"],
      ["127.0.0.1:8080", "http://127.0.0.1:8080"],
      ["[::1]:8080", "http://[::1]:8080"],
    ]) {
      assert.equal(restUrl(given as string), base, given);
    }
    for (const [bad, hint] of [
      ["grpc://127.0.0.1:50051", /gRPC address/],
      ["ftp://127.0.0.1", /http:\/\/host:port/],
      ["127.0.0.1", /http:\/\/host:port/],
      ["http://127.0.0.1:port", /http:\/\/host:port/],
    ] as const) {
      assert.match(code(() => restUrl(bad)), new RegExp(`^invalid_address: .*${hint.source}`), bad);
    }
    // Not a raw `TypeError: Invalid URL`.
    assert.match(code(() => new RestClient("not a url")), /^invalid_address: .*give http:\/\/host:port/);
  });

  it("the form picks the transport", () => {
    assert.equal(transportOf("http://127.0.0.1:8080"), "rest");
    assert.equal(transportOf("https://example.org"), "rest");
    assert.equal(transportOf("127.0.0.1:50051"), "grpc");
    assert.equal(transportOf(undefined), "grpc");
  });
});

describe("each client", () => {
  it("takes the other form of its own address", T, async () => {
    const g = new GrpcClient(`http://${f.server.grpc}`);
    const r = new RestClient(f.server.http.replace("http://", ""));
    try {
      assert.equal(g.address, f.server.grpc);
      assert.equal(r.baseUrl, f.server.http);
      assert.deepEqual(
        (await g.listPresets()).map((p) => p.name),
        (await r.listPresets()).map((p) => p.name),
      );
    } finally {
      g.close();
      r.close();
    }
  });

  it("gRPC on the REST port: says it looks like the REST port", T, async () => {
    const host = f.server.http.replace("http://", "");
    const g = new GrpcClient(host, { timeoutMs: 10_000 });
    try {
      for (const call of [
        () => g.listPresets(),
        () => g.play("m_0000000000000000", "token"),
        () => g.competeStream("tr_0000000000000000", "token"),
        () => g.compete("tr_0000000000000000", "token", () => "up"),
        async () => {
          for await (const _ of g.watchTournament("tr_0000000000000000")) break;
        },
      ]) {
        const e = await rejection(call());
        assert.equal(e.code, "wrong_port", e.message);
        assert.match(e.message, /looks like the REST port; gRPC is on/);
        assert.ok(e.message.includes(`new RestClient("http://${host}")`), e.message);
      }
    } finally {
      g.close();
    }
  });

  it("REST on the gRPC port: says it looks like the gRPC port", T, async () => {
    const r = new RestClient(`http://${f.server.grpc}`, { timeoutMs: 10_000 });
    const e = await rejection(r.listPresets());
    assert.equal(e.code, "wrong_port", e.message);
    assert.match(e.message, /looks like the gRPC port/);
    assert.ok(e.message.includes(`new GrpcClient("${f.server.grpc}")`), e.message);
  });
});

const run = async (script: string, args: string[]) => {
  try {
    const { stdout, stderr } = await promisify(execFile)(process.execPath, [join(PACKAGE_ROOT, "dist", "examples", script), ...args], {
      timeout: 25_000,
    });
    return { code: 0, stdout, stderr };
  } catch (e) {
    const x = e as { code?: number; stdout?: string; stderr?: string };
    return { code: typeof x.code === "number" ? x.code : -1, stdout: x.stdout ?? "", stderr: x.stderr ?? "" };
  }
};

describe("the examples", () => {
  it("play.js takes http://host:port of the gRPC port", T, async () => {
    const r = await run("play.js", ["--url", `http://${f.server.grpc}`, "--episodes", "1"]);
    assert.equal(r.code, 0, r.stderr);
    assert.match(r.stdout, /^summary: 1 episodes/m);
  });

  it("refuse a wrong address with status 2, and name the REST port with status 1", T, async () => {
    for (const [script, extra, transport] of [
      ["play.js", [], []],
      ["tournament-agent.js", ["--tournament", "tr_0", "--token", "x"], ["--transport", "grpc"]],
    ] as const) {
      const bad = await run(script, ["--url", "https://127.0.0.1:1", ...transport, ...extra]);
      assert.equal(bad.code, 2, bad.stderr);
      assert.match(bad.stderr, /^error: .*no TLS/);
      const rest = await run(script, ["--url", f.server.http.replace("http://", ""), ...extra]);
      assert.equal(rest.code, 1, rest.stderr);
      assert.match(rest.stderr, /wrong_port: .*looks like the REST port/);
    }
  });

  it("tournament-agent.js picks REST for an http:// --url", T, async () => {
    const r = await run("tournament-agent.js", ["--url", f.server.http, "--tournament", "tr_0", "--token", "x"]);
    assert.equal(r.code, 1);
    assert.match(r.stderr, /tournament_not_found/);
    assert.match(r.stdout, /over rest at http:\/\//);
  });
});
