/** The gRPC `Play` stream: join, in-order answers, per-request errors, the end of a match. */

import assert from "node:assert/strict";
import { describe, it } from "node:test";

import { type Action, type PlaySession, type StepResult, TerritoryError } from "../src/index.js";
import { useServer } from "./helpers/fixture.js";

const f = useServer();

/** No test may hang the run. */
const T = { timeout: 30_000 };

/**
 * Opens a paper-6x6 match against a server defender and joins its invader seat
 * (`reproducible`: the defender's moves draw from the seed, so the match plays the same
 * every run).
 */
async function joined(defender = "minimax-q", seed = 7, reproducible = false): Promise<PlaySession> {
  const m = await f.grpc.createMatch({ invader: "remote", defender, seed, reproducible });
  return f.grpc.play(m.id, m.token);
}

/** Expects `p` to reject with a stream error of this code (and gRPC status code). */
async function refused(p: Promise<unknown>, code: string, grpcCode?: number): Promise<void> {
  await assert.rejects(p, (e: unknown) => {
    assert.ok(e instanceof TerritoryError, String(e));
    assert.equal(e.code, code, e.message);
    assert.equal(e.transport, "stream");
    if (grpcCode !== undefined) assert.equal(e.grpcCode, grpcCode);
    return true;
  });
}

describe("Play: join", () => {
  it("answers join with the seat, its observation and the match", T, async () => {
    const m = await f.grpc.createMatch({ invader: "remote", defender: "minimax-q", seed: 7 });
    const s = await f.grpc.play(m.id, m.token);
    assert.equal(s.matchId, m.id);
    assert.equal(s.role, "invader");
    assert.deepEqual(s.observation, m.observation);
    assert.equal(s.match.id, m.id);
    assert.equal(s.match.status, "open");
    assert.equal(s.match.game.width, 6);
    assert.equal(s.match.seats.defender.policy, "paper-6x6/defender/minimax-q");
    assert.equal(s.open, true);
    await s.close();
  });

  it("takes the token from the call's metadata as well", T, async () => {
    const m = await f.grpc.createMatch({ invader: "remote", defender: "random", seed: 1 });
    const s = await f.grpc.play(m.id, m.token, { tokenInMetadata: true });
    assert.equal(s.role, "invader");
    await s.close();
  });

  it("a token the server never issued fails the join with invalid_token", T, async () => {
    const m = await f.grpc.createMatch({ invader: "remote", defender: "random", seed: 1 });
    await refused(f.grpc.play(m.id, "not-a-token"), "invalid_token", 16);
    await refused(f.grpc.play(m.id, "not-a-token", { tokenInMetadata: true }), "invalid_token", 16);
    await f.grpc.closeMatch(m.id, m.token);
  });

  it("the token of another match's seat fails the join with wrong_token", T, async () => {
    const m = await f.grpc.createMatch({ invader: "remote", defender: "random", seed: 1 });
    const other = await f.grpc.createMatch({ invader: "remote", defender: "random", seed: 2 });
    await refused(f.grpc.play(m.id, other.token), "wrong_token", 7);
    await refused(f.grpc.play(m.id, other.token, { tokenInMetadata: true }), "wrong_token", 7);
    // The token is good for its own match.
    const s = await f.grpc.play(other.id, other.token);
    assert.equal(s.matchId, other.id);
    await s.close();
    await f.grpc.closeMatch(m.id, m.token);
  });

  it("an unknown match fails the join with match_not_found", T, async () => {
    await refused(f.grpc.play("m_0000000000000000", "x"), "match_not_found", 5);
  });
});

describe("Play: requests", () => {
  it("answers pipelined requests in order, one answer each", T, async () => {
    // Reproducible: the same defender's moves every run (no capture before the last move).
    const s = await joined("random", 3, true);
    // Send everything at once; an illegal action in the middle is refused on its own.
    const actions: Action[] = ["right", "down", "stay", "right", "down", "stay", "right"];
    const answers = await Promise.allSettled(actions.map((a) => s.act(a)));
    const steps: number[] = [];
    answers.forEach((answer, i) => {
      if (actions[i] === "stay") {
        assert.equal(answer.status, "rejected");
        assert.equal((answer as PromiseRejectedResult).reason.code, "illegal_action");
        assert.equal((answer as PromiseRejectedResult).reason.grpcCode, 3);
      } else if (answer.status === "fulfilled") {
        assert.equal(answer.value.actions.invader, actions[i]);
        steps.push(answer.value.observation.step);
      } else {
        // The episode may end before every move is in: the rest are episode_over.
        assert.equal(answer.reason.code, "episode_over");
      }
    });
    assert.ok(steps.length >= 2, `${steps.length} moves played`);
    assert.deepEqual(
      steps,
      steps.map((_, i) => i + 1),
      "the moves were played in the order they were sent",
    );
    assert.equal(s.open, true);
    await s.close();
  });

  it("goes on after a refused request", T, async () => {
    const s = await joined();
    await refused(s.act("stay"), "illegal_action", 3);
    await refused(s.act("jump" as Action), "unknown_action", 3);
    const r = await s.act("right");
    assert.equal(r.observation.step, 1);
    await refused(s.act("down", { expectedStep: 0 }), "stale_step", 9);
    const r2 = await s.act("down", { expectedStep: 1 });
    assert.equal(r2.observation.step, 2);
    assert.equal(s.open, true);
    await s.close();
  });

  it("refuses a move after the episode ended, then resets", T, async () => {
    const s = await joined();
    let r: StepResult;
    let obs = s.observation;
    do {
      r = await s.act(obs.invader.y < 4 ? "down" : "right");
      obs = r.observation;
    } while (!r.done);
    assert.ok(r.outcome);
    await refused(s.act("right"), "episode_over", 9);
    const fresh = await s.reset();
    assert.equal(fresh.episode, 2);
    assert.equal(fresh.step, 0);
    assert.equal((await s.act("right")).observation.episode, 2);
    const end = await s.close();
    assert.equal(end.match.score.episodes, 1);
  });

  it("plays exactly what unary Step plays", T, async () => {
    const actions: Action[] = ["right", "down", "down", "right", "down", "right", "down", "right"];
    const play = async (stream: boolean) => {
      const m = await f.grpc.createMatch({ invader: "remote", defender: "wolf-phc", seed: 99, reproducible: true });
      const out: StepResult[] = [];
      const s = stream ? await f.grpc.play(m.id, m.token) : undefined;
      for (const a of actions) {
        const r = s ? await s.act(a) : await f.grpc.step(m.id, m.token, a);
        out.push(r);
        if (r.done) break;
      }
      if (s) await s.close();
      else await f.grpc.closeMatch(m.id, m.token);
      return out;
    };
    assert.deepEqual(await play(true), await play(false));
  });
});

describe("Play: the end of a match", () => {
  it("close is answered with end; later requests are refused locally", T, async () => {
    const s = await joined();
    await s.act("right");
    const end = await s.close();
    assert.equal(end.status, "closed");
    assert.equal(end.match.status, "closed");
    assert.deepEqual(await s.ended, end);
    assert.equal(s.open, false);
    await refused(s.act("right"), "stream_ended");
    assert.equal((await f.grpc.getMatch(s.matchId)).status, "closed");
  });

  it("a forfeit ends the stream with end after the move's answer", T, async () => {
    // Two remote seats; the defender never moves and loses after three missed deadlines.
    const m = await f.grpc.createMatch({ seed: 1, moveDeadlineMs: 100 });
    const s = await f.grpc.play(m.id, m.tokens.invader as string);
    const answers = await Promise.allSettled([s.act("right"), s.act("right"), s.act("right"), s.act("right")]);
    const [a, b, c, d] = answers.map((x) => x) as PromiseSettledResult<StepResult>[];
    for (const x of [a, b]) {
      assert.equal(x?.status, "fulfilled");
      assert.deepEqual((x as PromiseFulfilledResult<StepResult>).value.timeouts, ["defender"]);
      assert.equal((x as PromiseFulfilledResult<StepResult>).value.match_status, "open");
    }
    assert.equal(c?.status, "fulfilled");
    assert.equal((c as PromiseFulfilledResult<StepResult>).value.match_status, "forfeited");
    assert.equal(d?.status, "rejected");
    assert.equal((d as PromiseRejectedResult).reason.code, "stream_ended");
    const end = await s.ended;
    assert.equal(end.status, "forfeited");
    assert.equal(end.match.forfeited_by, "defender");
    assert.equal(s.open, false);
  });

  it("two streams, one per seat, play the same moves", T, async () => {
    const m = await f.grpc.createMatch({ seed: 5, moveDeadlineMs: 10_000 });
    const inv = await f.grpc.play(m.id, m.tokens.invader as string);
    const def = await f.grpc.play(m.id, m.tokens.defender as string);
    assert.equal(def.role, "defender");
    const [ri, rd] = await Promise.all([inv.act("right"), def.act("left")]);
    assert.deepEqual(ri.actions, { invader: "right", defender: "left" });
    assert.deepEqual(rd.actions, ri.actions);
    assert.equal(ri.observation.role, "invader");
    assert.equal(rd.observation.role, "defender");
    // A close from one seat: the other seat's stream is told at once (`end`), and a
    // request after that is refused.
    const end = await inv.close();
    assert.equal(end.status, "closed");
    assert.equal((await def.ended).status, "closed");
    assert.equal(def.open, false);
    await assert.rejects(def.act("left"), (e: { code?: string }) => e.code === "stream_ended");
  });

  it("leave stops the stream and keeps the match open for a later join", T, async () => {
    const m = await f.grpc.createMatch({ invader: "remote", defender: "random", seed: 8 });
    const s = await f.grpc.play(m.id, m.token);
    await s.act("right");
    await s.leave();
    assert.equal(s.open, false);
    assert.equal((await f.grpc.getMatch(m.id)).status, "open");
    const again = await f.grpc.play(m.id, m.token);
    assert.equal(again.observation.step, 1);
    await again.close();
  });
});
