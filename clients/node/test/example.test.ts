/** The example agent, run as a program against a real server. */

import assert from "node:assert/strict";
import { execFile } from "node:child_process";
import { join } from "node:path";
import { describe, it } from "node:test";
import { promisify } from "node:util";

import type { MatchReport } from "../examples/play.js";
import { useServer } from "./helpers/fixture.js";
import { PACKAGE_ROOT } from "./helpers/server.js";

const f = useServer();

/** No test may hang the run. */
const T = { timeout: 60_000 };

const PLAY = join(PACKAGE_ROOT, "dist", "examples", "play.js");

/** Runs the example; resolves with its exit status and output. */
async function run(args: string[]): Promise<{ code: number; stdout: string; stderr: string }> {
  try {
    const { stdout, stderr } = await promisify(execFile)(process.execPath, [PLAY, ...args], { timeout: 50_000 });
    return { code: 0, stdout, stderr };
  } catch (e) {
    const x = e as { code?: number; stdout?: string; stderr?: string };
    return { code: typeof x.code === "number" ? x.code : -1, stdout: x.stdout ?? "", stderr: x.stderr ?? "" };
  }
}

describe("examples/play", () => {
  it("--help lists the flags", T, async () => {
    const r = await run(["--help"]);
    assert.equal(r.code, 0);
    for (const flag of ["--url", "--episodes", "--policy", "--role", "--seed", "--reproducible", "--json"]) {
      assert.ok(r.stdout.includes(flag), flag);
    }
  });

  it("refuses a bad flag with status 2", T, async () => {
    const r = await run(["--episodes", "none"]);
    assert.equal(r.code, 2);
    assert.match(r.stderr, /--episodes/);
  });

  it("plays a whole match against minimax-q and prints each episode and a summary", T, async () => {
    const r = await run(["--url", f.server.grpc, "--episodes", "5", "--policy", "paper-6x6/defender/minimax-q"]);
    assert.equal(r.code, 0, r.stderr);
    const lines = r.stdout.trim().split("\n");
    assert.equal(lines.length, 6, r.stdout);
    lines.slice(0, 5).forEach((line, i) => {
      assert.match(line, new RegExp(`^episode ${i + 1}: (capture|invasion|truncated) at distance \\d+ after \\d+ steps`));
    });
    assert.match(lines[5] as string, /^summary: 5 episodes as the invader against paper-6x6\/defender\/minimax-q: /);
  });

  it("--json: the summary agrees with the server's score", T, async () => {
    const r = await run(["--url", f.server.grpc, "--episodes", "4", "--policy", "minimax-q", "--seed", "3", "--json"]);
    assert.equal(r.code, 0, r.stderr);
    const report = JSON.parse(r.stdout) as MatchReport;
    assert.equal(report.episodes.length, 4);
    assert.equal(report.policy, "paper-6x6/defender/minimax-q");
    assert.equal(report.captures + report.invasions + report.truncations, 4);
    assert.equal(report.server_score.episodes, 4);
    assert.equal(report.server_score.captures, report.captures);
    assert.equal(report.server_score.total_distance, report.episodes.reduce((s, e) => s + e.distance, 0));
    const m = await f.grpc.getMatch(report.match_id);
    assert.equal(m.status, "closed");
    assert.equal(m.score.episodes, 4);
    // Not reproducible: the opponent's key, revealed once the match closed.
    assert.equal(report.reproducible, false);
    assert.match(report.draw_secret ?? "", /^[0-9a-f]{64}$/);
    assert.equal(m.draw_secret, report.draw_secret);
  });

  it("--reproducible: the same seed and agent replay the same match", T, async () => {
    const flags = ["--url", f.server.grpc, "--episodes", "3", "--policy", "random", "--seed", "5", "--json"];
    const runs = [];
    for (let k = 0; k < 2; k++) {
      const r = await run([...flags, "--reproducible"]);
      assert.equal(r.code, 0, r.stderr);
      runs.push(JSON.parse(r.stdout) as MatchReport);
    }
    const [a, b] = runs as [MatchReport, MatchReport];
    assert.equal(a.reproducible, true);
    assert.deepEqual(a.episodes, b.episodes);
    assert.equal(a.draw_secret, b.draw_secret, "a reproducible match's key is its seed's");
  });

  it("plays the defender seat too", T, async () => {
    const r = await run(["--url", f.server.grpc, "--episodes", "3", "--role", "defender", "--policy", "random", "--json"]);
    assert.equal(r.code, 0, r.stderr);
    const report = JSON.parse(r.stdout) as MatchReport;
    assert.equal(report.role, "defender");
    assert.equal(report.policy, "paper-6x6/invader/random");
    assert.equal(report.episodes.length, 3);
  });

  it("reports a server refusal with status 1", T, async () => {
    const r = await run(["--url", f.server.grpc, "--policy", "paper-6x6/defender/no-such-policy"]);
    assert.equal(r.code, 1);
    assert.match(r.stderr, /^error: policy_not_found: /);
  });
});
