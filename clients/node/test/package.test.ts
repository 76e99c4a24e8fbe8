/**
 * The package on its own, as a user gets it: a copy of `clients/node` alone, made after a
 * build (no repository around it; the proto it ships is the copy that build wrote), is
 * built and packed, the tarball installed into a fresh project
 * by the tutorial's own commands (`clients/TUTORIAL.md`, step 1), and there the
 * tutorial's TypeScript, a copy of `examples/agent.ts` and the packed `territory-play`
 * program are compiled and run against a real server.
 */

import assert from "node:assert/strict";
import { execFile } from "node:child_process";
import { copyFileSync, cpSync, existsSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { basename, join } from "node:path";
import { after, describe, it } from "node:test";
import { promisify } from "node:util";

import { withServer } from "./helpers/docs.js";
import { useServer } from "./helpers/fixture.js";
import { PACKAGE_ROOT, REPO_ROOT } from "./helpers/server.js";

const f = useServer();
const run = promisify(execFile);

const TUTORIAL = readFileSync(join(REPO_ROOT, "clients", "TUTORIAL.md"), "utf8");

/** The ```sh block after `<!-- marker -->`. */
function shBlock(marker: string): string {
  const m = new RegExp(`<!-- ${marker} -->\\s*\\n\`\`\`sh\\n([\\s\\S]*?)\\n\`\`\``).exec(TUTORIAL);
  assert.ok(m, `TUTORIAL.md has no sh block marked ${marker}`);
  return m[1] as string;
}

/** The tutorial's TypeScript: its ```ts blocks, in order, as the file the tutorial says to write. */
function tutorialTs(): string {
  return [...TUTORIAL.matchAll(/```ts\n([\s\S]*?)\n```/g)].map((m) => m[1]).join("\n\n");
}

// npm from its cache where it can (the packages are those `npm ci` fetched already).
const NPM_ENV = {
  ...process.env,
  npm_config_prefer_offline: "true",
  npm_config_audit: "false",
  npm_config_fund: "false",
  npm_config_update_notifier: "false",
};

async function bash(script: string, cwd: string, timeout: number) {
  try {
    return await run("bash", ["-euo", "pipefail", "-c", script], { cwd, env: NPM_ENV, timeout, maxBuffer: 1 << 24 });
  } catch (e) {
    const x = e as { stdout?: string; stderr?: string };
    throw new Error(`in ${cwd}:\n${script}\nfailed:\n${x.stderr ?? ""}\n${x.stdout ?? ""}`);
  }
}

const work = mkdtempSync(join(tmpdir(), "territory-package-"));
after(() => rmSync(work, { recursive: true, force: true }));

describe("the package from a copy of clients/node alone", () => {
  it("builds, packs, installs, and runs the tutorial, an agent and an example", { timeout: 420_000 }, async () => {
    // A copy of the package folder, without what a checkout builds or installs.
    const copy = join(work, "clients", "node");
    cpSync(PACKAGE_ROOT, copy, {
      recursive: true,
      filter: (src) => !["node_modules", "dist", ".git"].includes(basename(src)) && !src.endsWith(".tgz"),
    });
    assert.ok(!existsSync(join(work, "proto")), "no repository around the copy");
    assert.ok(existsSync(join(copy, "proto", "territory", "v1", "territory.proto")), "the build wrote the proto");

    // Step 1 of the tutorial, as it is written.
    await bash(shBlock("ts:install"), work, 300_000);
    const installed = join(work, "my-agent", "node_modules", "territory-client");
    const shipped = readFileSync(join(installed, "proto", "territory", "v1", "territory.proto"));
    assert.ok(shipped.equals(readFileSync(join(REPO_ROOT, "proto", "territory", "v1", "territory.proto"))));
    assert.ok(existsSync(join(installed, "dist", "src", "index.d.ts")));
    assert.ok(!existsSync(join(installed, "dist", "test")), "the tests are not packed");

    // The tutorial's TypeScript, run as step 1 says.
    const project = join(work, "my-agent");
    writeFileSync(join(project, "tutorial.ts"), withServer(tutorialTs(), f.server));
    const { stdout } = await bash(shBlock("ts:run"), project, 120_000);
    const lines = stdout.trim().split("\n");
    assert.match(lines[0] as string, /^a match: (capture|invasion|truncated) at distance \d+$/, stdout);
    assert.ok(lines.some((l) => /^trained: the invader saw \d+ positions, the defender \d+$/.test(l)), stdout);
    assert.ok(lines.some((l) => /^territory-policy\/v1: \d+ positions, sha256:[0-9a-f]{12}\.\.\.$/.test(l)), stdout);
    const uploaded = /^uploaded (tutorial\/\w+\/invader) \((pol_\w+)\), (tutorial\/\w+\/defender) \((pol_\w+)\)$/m.exec(stdout);
    assert.ok(uploaded, stdout);
    // The exploitability printed is the server's listing's.
    const listed = new Map((await f.rest.listPolicies()).map((p) => [p.name, p]));
    for (const name of [uploaded[1] as string, uploaded[3] as string, "paper-6x6/invader/nash"]) {
      const value = listed.get(name)?.exploitability as number;
      assert.ok(value >= -1e-9, name);
      assert.ok(lines.includes(`exploitability of ${name}: ${value.toFixed(3)}`), `${name}\n${stdout}`);
    }
    assert.ok(lines.includes("greedy played 4 matches; the tournament is finished"), stdout);
    const page = /^the tournament's page: (http:\/\/\S+)\/#\/tournaments\/(tr_\w+)$/.exec(lines.at(-1) as string);
    assert.ok(page && page[1] === f.server.http, stdout);
    const t = await f.rest.getTournament(page[2] as string);
    assert.equal(t.status, "finished");
    assert.deepEqual(t.standings.invader.map((s) => s.name).sort(), ["greedy", "minimax-q", "q-table"]);

    // A copy of examples/agent.ts compiles in the user's project as it is.
    copyFileSync(join(PACKAGE_ROOT, "examples", "agent.ts"), join(project, "agent.ts"));
    await bash("npx tsc --module nodenext --target es2022 --strict --skipLibCheck agent.ts", project, 120_000);

    // The packed example program, against the server.
    const play = await bash(`npx territory-play --url ${f.server.grpc} --episodes 2 --json`, project, 60_000);
    const report = JSON.parse(play.stdout) as { episodes: unknown[]; server_score: { episodes: number } };
    assert.equal(report.episodes.length, 2);
    assert.equal(report.server_score.episodes, 2);
  });

  it("a copy with no proto and no repository around it does not pack, and says what to run", async () => {
    const bare = join(work, "bare", "clients", "node");
    cpSync(PACKAGE_ROOT, bare, {
      recursive: true,
      filter: (src) => !["node_modules", "dist", "proto", ".git"].includes(basename(src)) && !src.endsWith(".tgz"),
    });
    const failed = await run("npm", ["pack"], { cwd: bare, env: NPM_ENV, timeout: 60_000 }).then(
      () => null,
      (e: { code?: number; stderr?: string }) => e,
    );
    assert.ok(failed, "npm pack succeeded without a proto");
    assert.notEqual(failed.code, 0);
    const line = (failed.stderr ?? "").split("\n").find((l) => l.startsWith("copy-proto: "));
    assert.ok(line, failed.stderr);
    assert.match(line, /^copy-proto: no proto to ship: .*run `npm run build` in clients\/node inside a checkout/);
    assert.ok(!existsSync(join(bare, "territory-client-0.1.0.tgz")));
  });
});
