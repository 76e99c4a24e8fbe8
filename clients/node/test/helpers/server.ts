/**
 * Starts a real territory server for a test file: ephemeral ports, a database in a fresh
 * temporary folder, stopped with SIGTERM at the end.
 *
 * The binary is `TERRITORY_BIN`, else the repository's `target/release/territory`, else
 * `target/debug/territory`. A first start on an empty database trains the reference
 * policies (seconds in a debug build); when `TERRITORY_TEST_SEED_DB` names a database a
 * server has already filled (`ci.sh` makes one with `warm.js`), each test server starts
 * on a copy of it instead and is ready at once.
 */

import { type ChildProcess, spawn } from "node:child_process";
import { copyFileSync, existsSync, mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath } from "node:url";

/** The repository root (this file is `clients/node/dist/test/helpers/server.js`). */
export const REPO_ROOT = resolve(dirname(fileURLToPath(import.meta.url)), "..", "..", "..", "..", "..");

/** The package root (`clients/node`). */
export const PACKAGE_ROOT = join(REPO_ROOT, "clients", "node");

/** How long a server may take to say it listens (a first start in a debug build trains). */
const START_TIMEOUT_MS = 180_000;

/** A running server. */
export interface Server {
  /** The REST base URL, e.g. `http://127.0.0.1:34567`. */
  http: string;
  /** The gRPC address, e.g. `127.0.0.1:34568`. */
  grpc: string;
  /** The server's database file (or its `dbUrl`). */
  db: string;
  /** The process. */
  process: ChildProcess;
  /** The last lines the server logged (for failure messages). */
  log(): string;
  /** Stops the server (SIGTERM, waits for the exit) and removes its folder. */
  stop(): Promise<void>;
}

/** The server binary to test against. */
export function serverBinary(): string {
  const env = process.env["TERRITORY_BIN"];
  if (env) {
    if (!existsSync(env)) throw new Error(`TERRITORY_BIN=${env} does not exist`);
    return env;
  }
  for (const profile of ["release", "debug"]) {
    const p = join(REPO_ROOT, "target", profile, "territory");
    if (existsSync(p)) return p;
  }
  throw new Error(
    `no territory binary: set TERRITORY_BIN or build ${join(REPO_ROOT, "target", "release", "territory")} (cargo build --release)`,
  );
}

/** Copies a SQLite database with its WAL files, when they exist. */
function copyDb(from: string, to: string): void {
  copyFileSync(from, to);
  for (const suffix of ["-wal", "-shm"]) {
    if (existsSync(from + suffix)) copyFileSync(from + suffix, to + suffix);
  }
}

/**
 * Starts a server; `args` and `env` are added to its command line and environment. `dbUrl`
 * (e.g. `postgres://USER@HOST:PORT/DB`) is used as `--db` as it is, instead of a SQLite file.
 */
export async function startServer(
  options: { args?: string[]; env?: Record<string, string>; db?: string; keepDb?: boolean; dbUrl?: string } = {},
): Promise<Server> {
  const bin = serverBinary();
  const dir = options.db || options.dbUrl ? undefined : mkdtempSync(join(tmpdir(), "territory-node-"));
  const db = options.dbUrl ?? options.db ?? join(dir as string, "territory.db");
  const seed = process.env["TERRITORY_TEST_SEED_DB"];
  if (!options.db && !options.dbUrl && seed && existsSync(seed)) copyDb(seed, db);
  const child = spawn(
    bin,
    ["serve", "--http", "127.0.0.1:0", "--grpc", "127.0.0.1:0", "--db", options.dbUrl ?? `sqlite://${db}`, ...(options.args ?? [])],
    {
      stdio: ["ignore", "ignore", "pipe"],
      env: { ...process.env, TERRITORY_LOG_FORMAT: "text", ...(options.env ?? {}) },
    },
  );
  const lines: string[] = [];
  const log = () => lines.slice(-40).join("\n");
  const exited = new Promise<number | null>((res) => child.once("exit", (code) => res(code)));
  const cleanup = () => {
    if (dir && !options.keepDb) rmSync(dir, { recursive: true, force: true });
  };
  const stop = async () => {
    if (child.exitCode === null && child.signalCode === null) {
      child.kill("SIGTERM");
      const timer = setTimeout(() => child.kill("SIGKILL"), 15_000);
      await exited;
      clearTimeout(timer);
    }
    cleanup();
  };
  try {
    const { http, grpc } = await new Promise<{ http: string; grpc: string }>((res, rej) => {
      let buffered = "";
      const timer = setTimeout(
        () => rej(new Error(`the server did not listen within ${START_TIMEOUT_MS} ms:\n${log()}`)),
        START_TIMEOUT_MS,
      );
      child.stderr!.setEncoding("utf8");
      child.stderr!.on("data", (chunk: string) => {
        buffered += chunk;
        let nl: number;
        while ((nl = buffered.indexOf("\n")) >= 0) {
          const line = buffered.slice(0, nl);
          buffered = buffered.slice(nl + 1);
          lines.push(line);
          if (lines.length > 400) lines.splice(0, lines.length - 400);
          const m = /listening http=(\S+) grpc=(\S+)/.exec(line);
          if (m) {
            clearTimeout(timer);
            res({ http: `http://${m[1]}`, grpc: m[2] as string });
          }
        }
      });
      child.once("error", (e) => {
        clearTimeout(timer);
        rej(e);
      });
      child.once("exit", (code, signal) => {
        clearTimeout(timer);
        rej(new Error(`the server exited (${code ?? signal}) before listening:\n${log()}`));
      });
    });
    return { http, grpc, db, process: child, log, stop };
  } catch (e) {
    await stop();
    throw e;
  }
}
