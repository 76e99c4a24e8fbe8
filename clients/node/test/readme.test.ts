/**
 * The README's TypeScript, run: every ```ts block in order, each in a scope of its own (each
 * runs alone, as a reader copies it), as one program, type-checked and run against a real
 * server (batches included). The tournament block plays its remote entrant alongside
 * watching, so the run ends (watching first would wait for an entrant that never joins).
 */

import assert from "node:assert/strict";
import { join } from "node:path";
import { describe, it } from "node:test";

import { compileAndRun, program, readDoc, tsBlocks, withServer } from "./helpers/docs.js";
import { useServer } from "./helpers/fixture.js";
import { PACKAGE_ROOT } from "./helpers/server.js";

const f = useServer();

describe("README.md", () => {
  it("runs its TypeScript blocks in order", { timeout: 180_000 }, async () => {
    const blocks = tsBlocks(readDoc(join(PACKAGE_ROOT, "README.md")));
    assert.equal(blocks.length, 7);
    const { stdout } = await compileAndRun("readme", withServer(program(blocks, { scoped: true }), f.server));
    const lines = stdout.trim().split("\n");
    // The quick start: an episode's outcome, the score, the refused token.
    assert.ok(lines.some((l) => /kind: '(capture|invasion)'/.test(l)), stdout);
    assert.ok(lines.includes("invalid_token 401"), stdout);
    // The batch: episodes ended and were reset, a refused step moved nothing, the stream.
    assert.ok(lines.some((l) => /^batch of 8 ended [1-9]\d* episodes$/.test(l)), stdout);
    assert.ok(lines.includes("batch_size_mismatch"), stdout);
    assert.ok(lines.includes("20"), stdout);
    assert.ok(lines.includes("moved 1 reset"), stdout);
    // The training's progress ends finished.
    assert.ok(lines.some((l) => l.startsWith("finished 20000 ")), stdout);
    // A job cancelled by the client that started it: cancelling (or cancelled, if it was
    // queued), then cancelled with no policy.
    assert.ok(lines.includes("cancelling") || lines.includes("cancelled"), stdout);
    assert.ok(lines.includes("cancelled null"), stdout);
    // The uploaded table and its exact exploitability (a number, not null).
    assert.ok(lines.some((l) => /^pol_[0-9a-f]+ \d/.test(l)), stdout);
    // The remote entrant played its six matches (three opponents, two roles).
    assert.ok(lines.includes("finished 6"), stdout);
    assert.equal(lines.filter((l) => / against (mq|x|w) finished /.test(l)).length, 6, stdout);
  });
});
