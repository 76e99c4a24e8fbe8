/**
 * Real replicas: two `territory serve` processes (A and B) on one fresh PostgreSQL
 * database, for the tests of following a resource to its owner without fronts.
 *
 * PostgreSQL is `TERRITORY_TEST_POSTGRES` (default `postgres://postgres@127.0.0.1:5432`,
 * trust auth), reached with `psql` and `pg_isready`. {@link POSTGRES_SKIP} is the reason
 * to skip the tests where it does not answer, or `false`; with `TERRITORY_REQUIRE_POSTGRES`
 * set it is always `false`, and {@link withReplicas} fails with that reason instead.
 */

import { execFile, execFileSync } from "node:child_process";
import { randomUUID } from "node:crypto";
import { promisify } from "node:util";

import { type Server, startServer } from "./server.js";

const run = promisify(execFile);

const POSTGRES = new URL(process.env["TERRITORY_TEST_POSTGRES"] || "postgres://postgres@127.0.0.1:5432");
const PG = {
  host: POSTGRES.hostname || "127.0.0.1",
  port: POSTGRES.port || "5432",
  user: decodeURIComponent(POSTGRES.username) || "postgres",
};
const REQUIRED = Boolean(process.env["TERRITORY_REQUIRE_POSTGRES"]);

/** Why PostgreSQL cannot be used, or undefined when it answers. */
function postgresProblem(): string | undefined {
  const where = `${PG.host}:${PG.port}`;
  const found = (tool: string) => {
    try {
      execFileSync("sh", ["-c", `command -v ${tool}`], { stdio: "ignore" });
      return true;
    } catch {
      return false;
    }
  };
  if (!found("psql")) return `PostgreSQL at ${where} cannot be used: no psql on the PATH`;
  const [tool, args] = found("pg_isready")
    ? ["pg_isready", ["-h", PG.host, "-p", PG.port, "-t", "5"]]
    : ["psql", ["-h", PG.host, "-p", PG.port, "-U", PG.user, "-d", "postgres", "-qAtc", "SELECT 1"]];
  try {
    execFileSync(tool, args, { stdio: "pipe", timeout: 15_000, env: { ...process.env, PGCONNECT_TIMEOUT: "5" } });
    return undefined;
  } catch (e) {
    const x = e as { stdout?: Buffer; stderr?: Buffer };
    return `PostgreSQL does not answer at ${where}: ${`${x.stdout ?? ""}${x.stderr ?? ""}`.trim() || String(e)}`;
  }
}

const PROBLEM = postgresProblem();

/** The reason to skip (PostgreSQL does not answer, and it is not required), or false. */
export const POSTGRES_SKIP: string | false =
  PROBLEM !== undefined && !REQUIRED
    ? `${PROBLEM} (these tests need it; set TERRITORY_REQUIRE_POSTGRES to fail instead)`
    : false;

async function psql(sql: string): Promise<void> {
  await run("psql", ["-h", PG.host, "-p", PG.port, "-U", PG.user, "-d", "postgres", "-v", "ON_ERROR_STOP=1", "-qc", sql], {
    timeout: 30_000,
    env: { ...process.env, PGCONNECT_TIMEOUT: "5" },
  });
}

/** One replica: a server with its replica id, and what it answered. */
export interface Replica extends Server {
  /** `r_<hex>`, from its `listening` line. */
  id: string;
  /**
   * What it answered over `transport` (`http` or `grpc`), from its `/metrics`:
   * `"<route> <status>"` -> count, e.g. `"/v1/matches/{id}/step 307"`,
   * `"/territory.v1.Matches/Play UNAVAILABLE"`.
   */
  requests(transport: "http" | "grpc"): Promise<Map<string, number>>;
}

const METRIC = /^territory_requests_total\{transport="([^"]*)",route="([^"]*)",status="([^"]*)"\} (\d+)$/gm;

async function replicaOf(server: Server): Promise<Replica> {
  const id = /listening http=\S+ grpc=\S+ replica=(r_[0-9a-f]+)/.exec(server.log())?.[1];
  if (id === undefined) throw new Error(`no replica id in the server's log:\n${server.log()}`);
  // Listening, then ready: /readyz answers 200.
  const deadline = Date.now() + 60_000;
  for (;;) {
    const ok = await fetch(`${server.http}/readyz`).then(
      (r) => r.status === 200,
      () => false,
    );
    if (ok) break;
    if (Date.now() > deadline) throw new Error(`replica ${id} not ready within 60 s:\n${server.log()}`);
    await new Promise((r) => setTimeout(r, 50));
  }
  const requests = async (transport: "http" | "grpc") => {
    const text = await (await fetch(`${server.http}/metrics`)).text();
    const out = new Map<string, number>();
    for (const m of text.matchAll(METRIC)) {
      if (m[1] === transport) out.set(`${m[2]} ${m[3]}`, Number(m[4]));
    }
    return out;
  };
  return Object.assign(server, { id, requests });
}

/** Two replicas on one database. */
export interface Replicas {
  a: Replica;
  b: Replica;
  /** The database's name. */
  db: string;
}

/**
 * Makes a fresh database, starts replicas A and B on it at once (`--lease-ms 1500`),
 * runs `f`, then stops both and drops the database, whatever `f` did.
 */
export async function withReplicas<T>(f: (r: Replicas) => Promise<T>): Promise<T> {
  if (PROBLEM !== undefined) throw new Error(`TERRITORY_REQUIRE_POSTGRES is set, but ${PROBLEM}`);
  const db = `territory_test_node_${process.pid}_${randomUUID().replaceAll("-", "").slice(0, 10)}`;
  await psql(`CREATE DATABASE "${db}"`);
  const url = `postgres://${PG.user}@${PG.host}:${PG.port}/${db}`;
  const options = { dbUrl: url, args: ["--lease-ms", "1500"], env: { RUST_LOG: "info", NO_COLOR: "1" } };
  const started = await Promise.allSettled([startServer(options), startServer(options)]);
  try {
    const [a, b] = started.map((s) => {
      if (s.status === "rejected") throw s.reason;
      return s.value;
    }) as [Server, Server];
    const r = { a: await replicaOf(a), b: await replicaOf(b), db };
    if (r.a.id === r.b.id) throw new Error(`both replicas are ${r.a.id}`);
    return await f(r);
  } finally {
    await Promise.all(started.map((s) => (s.status === "fulfilled" ? s.value.stop() : undefined)));
    await psql(`DROP DATABASE IF EXISTS "${db}" WITH (FORCE)`);
  }
}

/**
 * Runs `check` until it passes (5 s at most): a replica counts a request in its metrics
 * once it has answered it, which may be just after the client saw the answer.
 */
export async function eventually(check: () => Promise<void>, timeoutMs = 5_000): Promise<void> {
  const deadline = Date.now() + timeoutMs;
  for (;;) {
    try {
      await check();
      return;
    } catch (e) {
      if (Date.now() > deadline) throw e;
      await new Promise((r) => setTimeout(r, 50));
    }
  }
}

/** The entries of `seen` whose route contains `part`, as an object (for deepEqual). */
export function about(seen: Map<string, number>, part: string): Record<string, number> {
  return Object.fromEntries([...seen].filter(([k]) => k.includes(part)).sort());
}
