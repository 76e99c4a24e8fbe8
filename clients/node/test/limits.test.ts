/**
 * Limits: a server at a limit answers 429 with `Retry-After` (gRPC RESOURCE_EXHAUSTED),
 * and the error says how long to wait (`retryAfterMs`). The server here allows two open
 * matches; a seat or entrant token holds at most four streams and long-polls (the
 * server's default).
 */

import assert from "node:assert/strict";
import { describe, it } from "node:test";

import { type CompeteStream, type CreatedMatch, TerritoryError } from "../src/index.js";
import { TRANSPORTS, clientOf, useServer } from "./helpers/fixture.js";

const f = useServer({ args: ["--max-open-matches", "2"] });

/** No test may hang the run. */
const T = { timeout: 60_000 };

/** The streams and long-polls one token may hold open on a server of default limits. */
const STREAMS_PER_TOKEN = 4;

/** Expects a limit's refusal: 429 over REST, RESOURCE_EXHAUSTED over gRPC. */
function limited(code: string, transport: string) {
  return (e: unknown) => {
    assert.ok(e instanceof TerritoryError, String(e));
    assert.equal(e.code, code, e.message);
    assert.equal(e.status, 429);
    if (transport === "rest") {
      assert.equal(e.httpStatus, 429);
      // `Retry-After` is whole seconds, at least 1.
      const after = e.retryAfterMs;
      assert.ok(after !== undefined && after >= 1000 && after % 1000 === 0, String(after));
    } else {
      // Whether the status carries `retry-after` metadata is the server's; reading it
      // is checked in units.test.ts.
      assert.equal(e.grpcCode, 8);
      assert.equal(e.grpcStatus, "RESOURCE_EXHAUSTED");
    }
    return true;
  };
}

/** A tournament of two remote entrants: a poll of one waits, as no pairing can start alone. */
async function twoRemote() {
  return f.rest.createTournament({
    preset: "paper-2x2",
    episodes: 1,
    graceMs: 60_000,
    entrants: [
      { name: "a", remote: true },
      { name: "b", remote: true },
    ],
  });
}

describe("a server at its limit of open matches", () => {
  for (const transport of TRANSPORTS) {
    it(`${transport}: too_many_matches, until a match closes`, T, async () => {
      const c = clientOf(f, transport);
      const open: CreatedMatch[] = [];
      try {
        open.push(await c.createMatch({ defender: "nash" }), await c.createMatch({ defender: "nash" }));
        await assert.rejects(c.createMatch({ defender: "nash" }), limited("too_many_matches", transport));
        await c.closeMatch(open[0]!.id, open[0]!.token);
        open.shift();
        open.push(await c.createMatch({ defender: "nash" }));
      } finally {
        for (const m of open) await c.closeMatch(m.id, m.token);
      }
    });
  }
});

describe("a token holding its limit of streams", () => {
  it("rest: too_many_streams: of five long-polls at once, one is refused", T, async () => {
    const t = await twoRemote();
    const token = t.tokens["a"]!;
    try {
      // Each poll waits (no pairing starts while only one of two remote entrants polls).
      const answers = await Promise.all(
        Array.from({ length: STREAMS_PER_TOKEN + 1 }, () =>
          f.rest.nextMatch(t.id, token, { waitMs: 3000 }).catch((e: unknown) => e),
        ),
      );
      const refused = answers.filter((a) => a instanceof TerritoryError);
      assert.equal(refused.length, 1, JSON.stringify(answers));
      limited("too_many_streams", "rest")(refused[0]);
      for (const a of answers) if (!(a instanceof TerritoryError)) assert.equal((a as { match: unknown }).match, null);
    } finally {
      await f.rest.cancelTournament(t.id);
    }
  });

  it("grpc: too_many_streams for a Compete stream past the limit", T, async () => {
    const t = await twoRemote();
    const token = t.tokens["a"]!;
    const streams: CompeteStream[] = [];
    try {
      for (let i = 0; i < STREAMS_PER_TOKEN; i++) streams.push(await f.grpc.competeStream(t.id, token));
      await assert.rejects(f.grpc.competeStream(t.id, token), limited("too_many_streams", "grpc"));
      // The other entrant's token has streams of its own.
      streams.push(await f.grpc.competeStream(t.id, t.tokens["b"]!));
    } finally {
      for (const s of streams) s.cancel();
      await f.rest.cancelTournament(t.id);
    }
  });
});
