/** The tournament-agent example, run as a program against a real server. */

import assert from "node:assert/strict";
import { execFile } from "node:child_process";
import { join } from "node:path";
import { describe, it } from "node:test";
import { promisify } from "node:util";

import type { CompeteSummary } from "../src/index.js";
import { useServer } from "./helpers/fixture.js";
import { PACKAGE_ROOT } from "./helpers/server.js";

const f = useServer();

/** No test may hang the run. */
const T = { timeout: 90_000 };

const PROGRAM = join(PACKAGE_ROOT, "dist", "examples", "tournament-agent.js");

/** Runs the example; resolves with its exit status and output. */
async function run(args: string[]): Promise<{ code: number; stdout: string; stderr: string }> {
  try {
    const { stdout, stderr } = await promisify(execFile)(process.execPath, [PROGRAM, ...args], { timeout: 80_000 });
    return { code: 0, stdout, stderr };
  } catch (e) {
    const x = e as { code?: number; stdout?: string; stderr?: string };
    return { code: typeof x.code === "number" ? x.code : -1, stdout: x.stdout ?? "", stderr: x.stderr ?? "" };
  }
}

/** A small tournament with one remote entrant, `me`. */
async function small(episodes = 3) {
  return f.rest.createTournament({
    episodes,
    seed: 5,
    moveDeadlineMs: 5000,
    entrants: [
      { name: "mq", policy: "minimax-q" },
      { name: "rnd", policy: "random" },
      { name: "me", remote: true },
    ],
  });
}

describe("examples/tournament-agent", () => {
  it("--help lists the flags", T, async () => {
    const r = await run(["--help"]);
    assert.equal(r.code, 0);
    for (const flag of ["--url", "--transport", "--tournament", "--token", "--create", "--episodes", "--json"]) {
      assert.ok(r.stdout.includes(flag), flag);
    }
  });

  it("refuses bad flags with status 2", T, async () => {
    for (const args of [["--tournament", "tr_x"], ["--create", "--transport", "pigeon"], ["--create", "--episodes", "0"]]) {
      const r = await run(args);
      assert.equal(r.code, 2, args.join(" "));
      assert.match(r.stderr, /^error: /);
    }
  });

  it("refuses --create's flags without --create, which would do nothing (status 2, one line)", T, async () => {
    const r = await run(["--tournament", "tr_x", "--token", "t", "--opponents", "nash", "--episodes", "5"]);
    assert.equal(r.code, 2);
    assert.match(r.stderr, /^error: --opponents, --episodes shape the tournament --create makes: pass --create, or leave them out/);
  });

  it("gRPC: plays a whole tournament, printing each match and the final standings", T, async () => {
    const t = await small();
    const r = await run(["--url", f.server.grpc, "--tournament", t.id, "--token", t.tokens["me"]!]);
    assert.equal(r.code, 0, r.stderr);
    const lines = r.stdout.trim().split("\n");
    assert.equal(lines[0], `playing tournament ${t.id} over grpc at ${f.server.grpc}`);
    const matches = lines.filter((l) => l.startsWith("match "));
    assert.equal(matches.length, 4, r.stdout);
    matches.forEach((line, i) =>
      assert.match(
        line,
        new RegExp(
          `^match ${i + 1} \\(pairing \\d+, m_[0-9a-f]+\\): (invader|defender) against (mq|rnd): finished, 3 episodes, mean distance \\d+\\.\\d\\d; \\d+ moves, 0 refused, 0 timeouts$`,
        ),
      ),
    );
    assert.match(r.stdout, new RegExp(`^tournament ${t.id} finished: me played 4 matches, \\d+ moves in `, "m"));
    assert.match(r.stdout, /^defenders \(farther is better\):$/m);
    assert.match(r.stdout, /^invaders \(nearer is better\):$/m);
    // A row per entrant in each table: 2 roles x 3 entrants, with (n-1)*E = 6 episodes.
    const rows = lines.filter((l) => /^ {2}\d+ {2}/.test(l));
    assert.equal(rows.length, 6, r.stdout);
    for (const row of rows) assert.match(row, /^ {2}\d+ {2}(mq|rnd|me) +6 /);
    const done = await f.grpc.getTournament(t.id);
    assert.equal(done.status, "finished");
  });

  it("REST, --json: the summary agrees with the server's standings", T, async () => {
    const t = await small(2);
    const r = await run(["--url", f.server.http, "--tournament", t.id, "--token", t.tokens["me"]!, "--json"]);
    assert.equal(r.code, 0, r.stderr);
    const s = JSON.parse(r.stdout) as CompeteSummary;
    assert.equal(s.tournament_id, t.id);
    assert.equal(s.entrant, "me");
    assert.equal(s.status, "finished");
    assert.equal(s.matches.length, 4);
    for (const m of s.matches) {
      assert.equal(m.status, "finished");
      assert.equal(m.episodes, 2);
    }
    const server = await f.rest.getTournament(t.id);
    assert.deepEqual(s.tournament.standings, server.standings);
    for (const role of ["defender", "invader"] as const) {
      assert.equal(server.standings[role].find((x) => x.name === "me")?.episodes, 4);
    }
  });

  it("--create makes a tournament against reference policies and plays it", T, async () => {
    const r = await run(["--create", "--url", f.server.http, "--opponents", "nash,random", "--episodes", "2"]);
    assert.equal(r.code, 0, r.stderr);
    const id = /^created tournament (tr_[0-9a-f]+): greedy against nash, random, 2 episodes a pairing$/m.exec(r.stdout)?.[1];
    assert.ok(id, r.stdout);
    assert.match(r.stdout, /over rest at /);
    assert.equal(r.stdout.split("\n").filter((l) => l.startsWith("match ")).length, 4);
    const t = await f.rest.getTournament(id);
    assert.equal(t.status, "finished");
    assert.deepEqual(t.entrants.map((e) => e.name), ["greedy", "nash", "random"]);
  });

  it("reports a refusal with status 1", T, async () => {
    const t = await small();
    const other = await small();
    try {
      const r = await run(["--url", f.server.grpc, "--tournament", t.id, "--token", "not-the-token"]);
      assert.equal(r.code, 1);
      assert.match(r.stderr, /^error: invalid_token: /);
      // A token the server issued, for another tournament's entrant.
      const token = other.tokens["me"] as string;
      const elsewhere = await run(["--url", f.server.http, "--tournament", t.id, "--token", token]);
      assert.equal(elsewhere.code, 1);
      assert.match(elsewhere.stderr, /^error: wrong_token: /);
      const missing = await run(["--url", f.server.http, "--tournament", "tr_0000000000000000", "--token", "x"]);
      assert.equal(missing.code, 1);
      assert.match(missing.stderr, /^error: tournament_not_found: /);
    } finally {
      await f.rest.cancelTournament(t.id);
      await f.rest.cancelTournament(other.id);
    }
  });
});
