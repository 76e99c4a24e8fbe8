/**
 * Arguments of the wrong shape, as plain JavaScript passes them, refused at the call with
 * `invalid_argument` naming the parameter and the shape it takes, before anything is sent
 * (no match is created, no step is played), the same over both transports. A match step's
 * action that is not a string is the server's `unknown_action` instead (errors.test.ts).
 */

import assert from "node:assert/strict";
import { describe, it } from "node:test";

import { GrpcClient, type TerritoryClient, TerritoryError } from "../src/index.js";
import { TRANSPORTS, clientOf, useServer } from "./helpers/fixture.js";

const f = useServer();
const T = { timeout: 30_000 };

/** What `call` rejects with: a TerritoryError of `code` (`invalid_argument` unless told). */
async function refused(call: () => Promise<unknown>, code = "invalid_argument"): Promise<TerritoryError> {
  try {
    await call();
  } catch (e) {
    assert.ok(e instanceof TerritoryError, `not a TerritoryError: ${String(e)}`);
    assert.equal(e.code, code, e.message);
    return e;
  }
  assert.fail("the call was not refused");
}

// Plain JavaScript, without TypeScript's checks: any argument of any shape.
// eslint-disable-next-line @typescript-eslint/no-explicit-any
type Loose = any;

for (const transport of TRANSPORTS) {
  describe(`arguments checked at the call (${transport})`, () => {
    const client = (): TerritoryClient => clientOf(f, transport);

    it("createMatch with a seat object where a string is wanted says which seat and what it takes", T, async () => {
      const c = client();
      const before = (await c.listMatches({ limit: 1000 })).length;
      const e = await refused(() => c.createMatch({ invader: "remote", defender: { policy: "minimax-q" } } as Loose));
      assert.match(e.message, /createMatch: defender is a string: "remote" .* e\.g\. "minimax-q", got an object \(\{"policy":"minimax-q"\}\)/);
      assert.doesNotMatch(e.message, /\[object Object\]/);
      assert.equal(e.transport, transport);
      const e2 = await refused(() => c.createMatch({ invader: 7, defender: "minimax-q" } as Loose));
      assert.match(e2.message, /createMatch: invader is a string: .*got a number \(7\)/);
      // Nothing was sent: no match was created.
      assert.equal((await c.listMatches({ limit: 1000 })).length, before);
    });

    it("step without the token says which argument is missing and what it is", T, async () => {
      const c = client();
      const m = await c.createMatch({ invader: "remote", defender: "minimax-q", seed: 1 });
      const e = await refused(() => (c.step as Loose)(m.id, "right"), "unknown_action");
      assert.match(e.message, /^unknown action undefined: an action is one of up, down, left, right or stay/);
      const e2 = await refused(() => (c.step as Loose)(m.id, undefined, "right"));
      assert.match(e2.message, /^step\(matchId, token, action\): the argument token is missing: it is a string: the seat's token/);
      const e3 = await refused(() => c.step(m.id, m.token, { action: "right" } as Loose), "unknown_action");
      assert.match(e3.message, /^unknown action \{"action":"right"\}: /);
      // Nothing moved: the match is where it started.
      const view = await c.getMatch(m.id);
      assert.equal(view.score.episodes, 0);
      const r = await c.step(m.id, m.token, "right");
      assert.equal(r.observation.step, 1);
      await c.closeMatch(m.id, m.token);
    });

    it("createBatch with an opponent object says what it takes", T, async () => {
      const c = client();
      const e = await refused(() => c.createBatch({ role: "invader", numMatches: 2, opponent: { policy: "random" } } as Loose));
      assert.match(e.message, /createBatch: opponent is a string: a server policy's id, name or label, e\.g\. "minimax-q", got an object/);
      const e2 = await refused(() => c.createBatch({ role: "invader", numMatches: 2, opponents: ["random", 3] } as Loose));
      assert.match(e2.message, /opponents\[1\] is a string/);
    });
  });
}

describe("arguments checked at the call (the Play stream)", () => {
  it("act without an action, or with an object, is refused and the stream goes on", T, async () => {
    const c = new GrpcClient(f.server.grpc);
    try {
      const m = await c.createMatch({ invader: "remote", defender: "minimax-q", seed: 1 });
      const e = await refused(() => c.play(m.id, undefined as Loose));
      assert.match(e.message, /play\(matchId, token\): the argument token is missing/);
      const s = await c.play(m.id, m.token);
      const e2 = await refused(() => (s.act as Loose)(), "unknown_action");
      assert.match(e2.message, /^unknown action undefined: /);
      const e3 = await refused(() => s.act({ action: "right" } as Loose), "unknown_action");
      assert.match(e3.message, /^unknown action \{"action":"right"\}: /);
      const r = await s.act("right");
      assert.equal(r.observation.step, 1);
      await s.close();
    } finally {
      c.close();
    }
  });
});
