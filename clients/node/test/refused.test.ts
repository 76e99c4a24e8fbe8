/**
 * A client whose address has no server says what to do (start `territory serve`, or pass
 * a running server's address; which port is which), in one message with no empty
 * "Resolution note:"; the Play example pointed at the REST port says which flag to pass,
 * not to use a RestClient it cannot take.
 */

import assert from "node:assert/strict";
import { execFile } from "node:child_process";
import { createServer } from "node:net";
import { join } from "node:path";
import { describe, it } from "node:test";
import { promisify } from "node:util";

import { GrpcClient, RestClient, TerritoryError } from "../src/index.js";
import { useServer } from "./helpers/fixture.js";
import { PACKAGE_ROOT } from "./helpers/server.js";

const f = useServer();
const T = { timeout: 30_000 };
const ADVICE =
  /; nothing is listening there: start the server \(`territory serve`, or `cargo run --release -- serve` from the repository\), which listens on http:\/\/127\.0\.0\.1:8080 for REST and 127\.0\.0\.1:50051 for gRPC, or pass the address of a running server \((http:\/\/host:port of its REST port|host:port of its gRPC port)\)$/;

/** A port nothing listens on (bound, then closed). */
async function freePort(): Promise<number> {
  const s = createServer();
  await new Promise<void>((r) => s.listen(0, "127.0.0.1", r));
  const port = (s.address() as { port: number }).port;
  await new Promise<void>((r) => s.close(() => r()));
  return port;
}

async function failure(call: () => Promise<unknown>): Promise<TerritoryError> {
  try {
    await call();
  } catch (e) {
    assert.ok(e instanceof TerritoryError, String(e));
    return e;
  }
  assert.fail("the call succeeded");
}

describe("connection refused", () => {
  it("over REST says to start the server or pass the address", T, async () => {
    const c = new RestClient(`http://127.0.0.1:${await freePort()}`);
    const e = await failure(() => c.listPresets());
    assert.equal(e.code, "connection_failed");
    assert.match(e.message, ADVICE);
    assert.match(e.message, /REST port\)$/);
    c.close();
  });

  it("over gRPC says the same, with no empty Resolution note", T, async () => {
    const c = new GrpcClient(`127.0.0.1:${await freePort()}`, { timeoutMs: 5000 });
    const e = await failure(() => c.listPresets());
    assert.equal(e.code, "unavailable");
    assert.doesNotMatch(e.message, /Resolution note/);
    assert.match(e.message, ADVICE);
    assert.match(e.message, /gRPC port\)$/);
    c.close();
  });
});

describe("the Play example's advice fits the example", () => {
  const PLAY = join(PACKAGE_ROOT, "dist", "examples", "play.js");
  const run = async (args: string[]) => {
    try {
      await promisify(execFile)(process.execPath, [PLAY, ...args], { timeout: 50_000 });
      return { code: 0, stderr: "" };
    } catch (e) {
      const x = e as { code: number; stderr: string };
      return { code: x.code, stderr: x.stderr };
    }
  };

  it("pointed at the REST port, it says to pass the gRPC address with --url", T, async () => {
    const rest = new URL(f.server.http).host;
    const { code, stderr } = await run(["--url", rest, "--episodes", "1"]);
    assert.equal(code, 1);
    assert.match(stderr, /^error: wrong_port: .*this looks like the REST port/);
    assert.match(stderr, /This example plays over gRPC: pass the gRPC address, --url 127\.0\.0\.1:50051/);
    assert.doesNotMatch(stderr, /RestClient/);
    assert.equal(stderr.trim().split("\n").length, 1);
  });

  it("with no server, it says to start one or pass --url", T, async () => {
    const { code, stderr } = await run(["--url", `127.0.0.1:${await freePort()}`, "--episodes", "1"]);
    assert.equal(code, 1);
    assert.doesNotMatch(stderr, /Resolution note/);
    assert.match(stderr, /start the server \(`territory serve`.*or pass its gRPC address with --url host:port$/m);
  });
});
