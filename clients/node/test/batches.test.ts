/**
 * Batches: N matches stepped by one message, over REST, over gRPC and on the gRPC
 * `PlayBatch` stream, against a real server: columns, NEXT_STEP autoreset, refusals that
 * move nothing, a match closed elsewhere, the same seed over both transports.
 */

import assert from "node:assert/strict";
import { describe, it } from "node:test";

import {
  type Batch,
  type BatchObservations,
  type BatchSession,
  type CreatedBatch,
  GrpcClient,
  type TerritoryClient,
  TerritoryError,
} from "../src/index.js";
import { TRANSPORTS, clientOf, useServer } from "./helpers/fixture.js";

const f = useServer();

/** No test may hang the run. */
const T = { timeout: 60_000 };

/** The columns every observation reply has, one entry per match. */
const COLUMNS = [
  "entry",
  "state_id",
  "episode",
  "step",
  "reward",
  "terminated",
  "truncated",
  "outcome",
  "distance",
  "opponent_action",
  "invader",
  "defender",
] as const;

/** Every column has one entry per match. */
function assertColumns(o: BatchObservations, n: number): void {
  for (const c of COLUMNS) assert.equal(o[c].length, n, `${c}: ${JSON.stringify(o[c])}`);
}

/** The greedy invader's action index for every match: down to the territory's row, then right. */
function greedy(batch: Batch, o: BatchObservations): number[] {
  const [tx, ty] = batch.game.territory;
  return o.invader.map((cell) => {
    const word = cell.y < ty ? "down" : cell.x < tx ? "right" : cell.x > tx ? "left" : "up";
    const i = batch.actions.indexOf(word);
    assert.ok(i >= 0, `${word} is in ${batch.actions.join(",")}`);
    return i;
  });
}

/** Expects `p` to reject with a TerritoryError of this code; returns it. */
async function refused(p: Promise<unknown>, code: string): Promise<TerritoryError> {
  let error: TerritoryError | undefined;
  await assert.rejects(p, (e: unknown) => {
    assert.ok(e instanceof TerritoryError, String(e));
    assert.equal(e.code, code, e.message);
    error = e;
    return true;
  });
  return error as TerritoryError;
}

/** The invader's Manhattan distance to the territory. */
function distance(batch: Batch, cell: { x: number; y: number }): number {
  return Math.abs(cell.x - batch.game.territory[0]) + Math.abs(cell.y - batch.game.territory[1]);
}

for (const transport of TRANSPORTS) {
  describe(`${transport}: batches`, () => {
    it("creates, steps, resets, looks at and closes a batch", T, async () => {
      const c = clientOf(f, transport);
      const created = await c.createBatch({ preset: "paper-6x6", role: "invader", opponent: "random", numMatches: 4, seed: 11 });
      const { batch, token, observations: first } = created;
      assert.match(batch.id, /\S/);
      assert.ok(token.length > 0);
      assert.equal(batch.role, "invader");
      assert.equal(batch.game_name, "paper-6x6");
      assert.equal(batch.game.width, 6);
      assert.deepEqual(batch.game.territory, [4, 4]);
      assert.equal(batch.match_ids.length, 4);
      assert.equal(new Set(batch.match_ids).size, 4);
      assert.equal(batch.opponents.length, 4);
      assert.equal(new Set(batch.opponents).size, 1, "one opponent for every match");
      assert.match(batch.opponents[0] as string, /^pol_/);
      assert.equal(batch.record, "summary");
      assert.equal(batch.seed, 11);
      assert.equal(batch.reproducible, false);
      assert.deepEqual(batch.actions, batch.game.invader_actions);
      assert.deepEqual(batch.opponent_actions, batch.game.defender_actions);
      assert.equal(batch.open_matches, 4);
      assert.equal(batch.steps, 0);
      assert.equal(typeof batch.created_at_ms, "number");

      // Every match's first observation: the fixed start of paper-6x6.
      assertColumns(first, 4);
      assert.deepEqual(first.entry, ["reset", "reset", "reset", "reset"]);
      assert.deepEqual(first.episode, [1, 1, 1, 1]);
      assert.deepEqual(first.step, [0, 0, 0, 0]);
      assert.deepEqual(first.reward, [0, 0, 0, 0]);
      assert.deepEqual(first.terminated, [false, false, false, false]);
      assert.deepEqual(first.truncated, [false, false, false, false]);
      assert.deepEqual(first.outcome, [null, null, null, null]);
      assert.deepEqual(first.state_id, [30, 30, 30, 30]);
      assert.deepEqual(first.invader, Array(4).fill({ x: 0, y: 0 }));
      assert.deepEqual(first.defender, Array(4).fill({ x: 0, y: 5 }));
      assert.deepEqual(first.errors, []);

      // One step moves every match.
      const right = batch.actions.indexOf("right");
      const o = await c.stepBatch(batch.id, token, [right, right, right, right]);
      assertColumns(o, 4);
      assert.deepEqual(o.entry, ["moved", "moved", "moved", "moved"]);
      assert.deepEqual(o.step, [1, 1, 1, 1]);
      assert.deepEqual(o.episode, [1, 1, 1, 1]);
      assert.deepEqual(o.invader.map((cell) => cell.x), [1, 1, 1, 1]);
      for (const a of o.opponent_action) assert.ok(a >= 0 && a < batch.opponent_actions.length, String(a));
      assert.deepEqual(o.errors, []);

      const looked = await c.getBatch(batch.id);
      assert.equal(looked.steps, 1);
      assert.equal(looked.open_matches, 4);
      assert.deepEqual(looked.match_ids, batch.match_ids);

      // Each match is an ordinary match, its token the batch's.
      const m = await c.getMatch(batch.match_ids[2] as string);
      assert.equal(m.status, "open");
      assert.equal(m.step, 1);
      assert.equal(m.seed, 13, "match i draws from seed + i");
      // Not reproducible: the opponent's key is hidden while the match is open.
      assert.equal(m.reproducible, false);
      assert.equal(m.draw_secret, null);
      assert.deepEqual(m.invader, o.invader[2]);
      assert.deepEqual(m.defender, o.defender[2]);
      assert.equal(m.seats.invader.kind, "remote");
      assert.equal(m.seats.defender.policy_id, batch.opponents[2]);

      // A reset starts episode 2 everywhere.
      const r = await c.resetBatch(batch.id, token);
      assertColumns(r, 4);
      assert.deepEqual(r.entry, ["reset", "reset", "reset", "reset"]);
      assert.deepEqual(r.episode, [2, 2, 2, 2]);
      assert.deepEqual(r.step, [0, 0, 0, 0]);
      assert.deepEqual(r.state_id, [30, 30, 30, 30]);

      const closed = await c.closeBatch(batch.id, token);
      assert.equal(closed.id, batch.id);
      assert.equal(closed.open_matches, 0);
      assert.equal(closed.steps, 1);
      // A closed batch is forgotten; its matches stay.
      const secrets = new Set<string | null>();
      for (const id of batch.match_ids) {
        const over = await c.getMatch(id);
        assert.equal(over.status, "closed");
        assert.match(over.draw_secret ?? "", /^[0-9a-f]{64}$/, "revealed once the match is over");
        secrets.add(over.draw_secret);
      }
      assert.equal(secrets.size, 4, "a key of its own for every match");
      await refused(c.getBatch(batch.id), "batch_not_found");
      await refused(c.stepBatch(batch.id, token, [right, right, right, right]), "batch_not_found");
      await refused(c.closeBatch(batch.id, token), "batch_not_found");
    });

    it("starts the next episode on the step after one ends (NEXT_STEP autoreset)", T, async () => {
      const c = clientOf(f, transport);
      const n = 8;
      const { batch, token, observations } = await c.createBatch({ role: "invader", opponent: "random", numMatches: n, seed: 3 });
      let prev = observations;
      let autoresets = 0;
      let ended = 0;
      for (let k = 0; k < 40 && autoresets < n; k++) {
        const next = await c.stepBatch(batch.id, token, greedy(batch, prev));
        assertColumns(next, n);
        for (let i = 0; i < n; i++) {
          const over = prev.terminated[i] || prev.truncated[i];
          if (over) {
            autoresets++;
            assert.equal(next.entry[i], "reset", `match ${i} after its episode ended`);
            assert.equal(next.reward[i], 0);
            assert.equal(next.terminated[i], false);
            assert.equal(next.truncated[i], false);
            assert.equal(next.outcome[i], null);
            assert.equal(next.episode[i], (prev.episode[i] as number) + 1);
            assert.equal(next.step[i], 0);
            assert.equal(next.state_id[i], 30, "the start, whatever the action sent");
          } else {
            assert.equal(next.entry[i], "moved", `match ${i} at step ${k}`);
            assert.equal(next.episode[i], prev.episode[i]);
            assert.equal(next.step[i], (prev.step[i] as number) + 1);
          }
          if (next.terminated[i]) {
            ended++;
            assert.ok(next.outcome[i] === "capture" || next.outcome[i] === "invasion", String(next.outcome[i]));
            assert.equal(next.distance[i], distance(batch, next.invader[i] as { x: number; y: number }));
          } else if (next.truncated[i]) {
            ended++;
            assert.equal(next.outcome[i], "truncated");
          } else {
            assert.equal(next.outcome[i], null);
            assert.equal(next.distance[i], 0);
          }
        }
        prev = next;
      }
      assert.ok(ended > 0 && autoresets > 0, `${ended} episodes ended, ${autoresets} autoresets`);
      await c.closeBatch(batch.id, token);
    });

    it("refuses a step with the wrong number of actions or an action out of range; nothing moves", T, async () => {
      const c = clientOf(f, transport);
      const { batch, token } = await c.createBatch({ role: "invader", opponent: "minimax-q", numMatches: 3, seed: 5 });
      const right = batch.actions.indexOf("right");
      await c.stepBatch(batch.id, token, [right, right, right]);

      const few = await refused(c.stepBatch(batch.id, token, [right, right]), "batch_size_mismatch");
      const many = await refused(c.stepBatch(batch.id, token, [right, right, right, right]), "batch_size_mismatch");
      const range = await refused(c.stepBatch(batch.id, token, [right, batch.actions.length, right]), "illegal_action");
      for (const e of [few, many, range]) {
        assert.equal(e.transport, transport);
        if (transport === "rest") assert.equal(e.httpStatus, 422);
        else assert.equal(e.grpcCode, 3);
      }

      const looked = await c.getBatch(batch.id);
      assert.equal(looked.steps, 1, "the refused steps moved nothing");
      assert.equal(looked.open_matches, 3);
      for (const id of looked.match_ids) assert.equal((await c.getMatch(id)).step, 1);
      const o = await c.stepBatch(batch.id, token, [right, right, right]);
      assert.deepEqual(o.step, [2, 2, 2]);
      await c.closeBatch(batch.id, token);
    });

    it("answers over for a match closed elsewhere, while the others move", T, async () => {
      const c = clientOf(f, transport);
      const { batch, token } = await c.createBatch({ role: "invader", opponent: "random", numMatches: 3, seed: 21 });
      const closed = await c.closeMatch(batch.match_ids[1] as string, token);
      assert.equal(closed.status, "closed");
      const right = batch.actions.indexOf("right");
      for (let k = 1; k <= 2; k++) {
        const o = await c.stepBatch(batch.id, token, [right, right, right]);
        assertColumns(o, 3);
        assert.deepEqual(o.entry, ["moved", "over", "moved"]);
        assert.equal(o.step[0], k);
        assert.equal(o.step[2], k);
        assert.equal(o.reward[1], 0);
        assert.equal(o.errors.length, 1, JSON.stringify(o.errors));
        assert.equal(o.errors[0]?.index, 1);
        assert.equal(o.errors[0]?.code, "match_over");
        assert.ok((o.errors[0]?.message ?? "").length > 0);
      }
      const looked = await c.getBatch(batch.id);
      assert.equal(looked.open_matches, 2);
      assert.equal(looked.steps, 2);
      await c.closeBatch(batch.id, token);
    });

    it("seats one opponent per match, and keeps the record mode", T, async () => {
      const c = clientOf(f, transport);
      const { batch, token } = await c.createBatch({
        role: "defender",
        opponents: ["random", "nash"],
        numMatches: 2,
        seed: 1,
        record: "none",
      });
      assert.equal(batch.role, "defender");
      assert.equal(batch.record, "none");
      assert.deepEqual(batch.actions, batch.game.defender_actions);
      const policies = await c.listPolicies();
      const names = batch.opponents.map((id) => policies.find((p) => p.id === id)?.name);
      assert.deepEqual(names, ["paper-6x6/invader/random", "paper-6x6/invader/nash"]);
      await c.closeBatch(batch.id, token);
    });

    it("an unknown batch is batch_not_found; a token never issued is invalid_token; another's is wrong_token", T, async () => {
      const c = clientOf(f, transport);
      const missing = await refused(c.getBatch("b_0000000000000000"), "batch_not_found");
      assert.equal(missing.status, 404);
      const { batch, token } = await c.createBatch({ role: "invader", opponent: "random", numMatches: 1, seed: 2 });
      const other = await c.createBatch({ role: "invader", opponent: "random", numMatches: 1, seed: 2 });
      assert.equal((await refused(c.stepBatch(batch.id, "not-a-token", [0]), "invalid_token")).status, 401);
      assert.equal((await refused(c.resetBatch(batch.id, "not-a-token"), "invalid_token")).status, 401);
      assert.equal((await refused(c.closeBatch(batch.id, "not-a-token"), "invalid_token")).status, 401);
      assert.equal((await refused(c.stepBatch(batch.id, other.token, [0]), "wrong_token")).status, 403);
      assert.equal((await refused(c.closeBatch(batch.id, other.token), "wrong_token")).status, 403);
      const looked = await c.getBatch(batch.id);
      assert.equal(looked.open_matches, 1);
      assert.equal(looked.steps, 0);
      await c.closeBatch(batch.id, token);
      await c.closeBatch(other.batch.id, other.token);
    });

    it("refuses a bad create with the REST API's codes", T, async () => {
      const c = clientOf(f, transport);
      const cases: [Parameters<TerritoryClient["createBatch"]>[0], string, number, RegExp][] = [
        [{ role: "invader", opponent: "random", opponents: ["random"], numMatches: 1 }, "invalid_request", 400, /"opponent".*"opponents"/],
        [{ role: "invader", numMatches: 1 }, "invalid_request", 400, /"opponent".*"opponents"/],
        [{ role: "invader", preset: "paper-6x6", game: { width: 3, height: 3, territory: [2, 2], invader_start: [0, 0], defender_start: [2, 0] }, opponent: "random", numMatches: 1 }, "invalid_request", 400, /"preset" or "game"/],
        [{ role: "invader", opponent: "random", numMatches: 0 }, "invalid_batch_size", 400, /num_matches/],
        [{ role: "invader", opponent: "random", numMatches: 1025 }, "invalid_batch_size", 400, /num_matches.*1024/],
        [{ role: "invader", opponents: ["random", "nash"], numMatches: 3 }, "invalid_opponents", 422, /3.*2/],
        [{ role: "invader", opponent: "nobody", numMatches: 1 }, "policy_not_found", 404, /nobody/],
        [{ role: "invader", opponent: "paper-6x6/invader/random", numMatches: 1 }, "policy_mismatch", 422, /defender/],
      ];
      for (const [options, code, status, message] of cases) {
        const e = await refused(c.createBatch(options), code);
        // Over gRPC a 422 is INVALID_ARGUMENT, which reads 400.
        assert.equal(e.status, transport === "grpc" && status === 422 ? 400 : status, `${code}: ${e.message}`);
        assert.match(e.message, message);
      }
    });

    it("refuses an action that is no index (a fraction, a negative number) as invalid_request", T, async () => {
      const c = clientOf(f, transport);
      const { batch, token } = await c.createBatch({ role: "invader", opponent: "random", numMatches: 2, seed: 2 });
      for (const bad of [[1.5, 0], [-1, 0], [2 ** 32, 0]]) {
        const e = await refused(c.stepBatch(batch.id, token, bad), "invalid_request");
        assert.equal(e.status, 400);
        assert.match(e.message, /actions\[0\].*u32/);
      }
      assert.equal((await c.getBatch(batch.id)).steps, 0);
      await c.closeBatch(batch.id, token);
    });
  });
}

/** Plays a batch a fixed way and returns every reply: the greedy invader, then a reset with a seed. */
async function script(
  open: () => Promise<CreatedBatch>,
  step: (b: Batch, token: string, a: number[]) => Promise<BatchObservations>,
  reset: (b: Batch, token: string, seed: number) => Promise<BatchObservations>,
  close: (b: Batch, token: string) => Promise<unknown>,
): Promise<BatchObservations[]> {
  const { batch, token, observations } = await open();
  const out = [observations];
  let o = observations;
  for (let k = 0; k < 12; k++) out.push((o = await step(batch, token, greedy(batch, o))));
  out.push((o = await reset(batch, token, 1234)));
  for (let k = 0; k < 6; k++) out.push((o = await step(batch, token, greedy(batch, o))));
  await close(batch, token);
  return out;
}

describe("batches over both transports", () => {
  // Reproducible: the opponents' moves draw from the seeds too.
  const options = { role: "invader" as const, opponent: "random", numMatches: 6, seed: 77, reproducible: true };

  it("the same seed gives the same columns over REST, gRPC and the PlayBatch stream", T, async () => {
    const viaClient = (c: TerritoryClient) =>
      script(
        () => c.createBatch(options),
        (b, t, a) => c.stepBatch(b.id, t, a),
        (b, t, s) => c.resetBatch(b.id, t, s),
        (b, t) => c.closeBatch(b.id, t),
      );
    const rest = await viaClient(f.rest);
    const grpc = await viaClient(f.grpc);
    let session: BatchSession | undefined;
    const stream = await script(
      async () => {
        session = await f.grpc.playBatch(options);
        return { batch: session.batch, token: session.token, observations: session.observations };
      },
      (_b, _t, a) => (session as BatchSession).step(a),
      (_b, _t, s) => (session as BatchSession).reset(s),
      () => (session as BatchSession).close(),
    );
    assert.equal(rest.length, 20);
    // The seed mattered: a random opponent, and episodes that ended.
    assert.ok(rest.some((o) => o.entry.includes("reset") && o.episode.some((e) => e > 1)));
    assert.deepEqual(grpc, rest);
    assert.deepEqual(stream, rest);
  });

  it("the cells REST sends are those of the state ids", T, async () => {
    const { batch, token } = await f.rest.createBatch({ ...options, seed: 9 });
    let o = await f.rest.stepBatch(batch.id, token, greedy(batch, (await f.rest.resetBatch(batch.id, token))));
    for (let k = 0; k < 5; k++) o = await f.rest.stepBatch(batch.id, token, greedy(batch, o));
    const cells = batch.game.width * batch.game.height;
    o.state_id.forEach((s, i) => {
      const inv = o.invader[i] as { x: number; y: number };
      const def = o.defender[i] as { x: number; y: number };
      assert.equal(s, (inv.y * batch.game.width + inv.x) * cells + def.y * batch.game.width + def.x);
    });
    await f.rest.closeBatch(batch.id, token);
  });

  it("match i plays exactly as a single match created with seed + i", T, async () => {
    const n = 3;
    const seed = 40;
    const { batch, token, observations } = await f.rest.createBatch({
      role: "invader",
      opponent: "random",
      numMatches: n,
      seed,
      reproducible: true,
    });
    assert.equal(batch.reproducible, true);
    const replies: BatchObservations[] = [];
    let o = observations;
    for (let k = 0; k < 10; k++) replies.push((o = await f.rest.stepBatch(batch.id, token, greedy(batch, o))));
    await f.rest.closeBatch(batch.id, token);
    for (let i = 0; i < n; i++) {
      const m = await f.rest.createMatch({ invader: "remote", defender: "random", seed: seed + i, reproducible: true });
      let prev = observations;
      for (const r of replies) {
        if (r.entry[i] !== "moved") break;
        const word = batch.actions[greedy(batch, prev)[i] as number] as (typeof batch.actions)[number];
        const s = await f.rest.step(m.id, m.token, word);
        assert.equal(s.observation.state_id, r.state_id[i], `match ${i} at step ${r.step[i]}`);
        assert.equal(s.reward, r.reward[i]);
        assert.equal(s.done, (r.terminated[i] || r.truncated[i]) as boolean);
        assert.equal(s.outcome?.kind ?? null, r.outcome[i]);
        assert.equal(s.actions.defender, batch.opponent_actions[r.opponent_action[i] as number]);
        prev = r;
        if (s.done) break;
      }
      await f.rest.closeMatch(m.id, m.token);
    }
  });

  it("two batches reset with the same seed play on alike", T, async () => {
    const a = await f.rest.createBatch({ ...options, seed: 1 });
    const b = await f.rest.createBatch({ ...options, seed: 2 });
    const play = async (c: CreatedBatch) => {
      const out = [await f.rest.resetBatch(c.batch.id, c.token, 99)];
      for (let k = 0; k < 8; k++) out.push(await f.rest.stepBatch(c.batch.id, c.token, greedy(c.batch, out.at(-1) as BatchObservations)));
      await f.rest.closeBatch(c.batch.id, c.token);
      return out;
    };
    assert.deepEqual(await play(a), await play(b));
  });
});

describe("PlayBatch: the stream", () => {
  /** Expects a stream refusal of this code and gRPC status. */
  async function streamRefused(p: Promise<unknown>, code: string, grpcCode: number): Promise<void> {
    const e = await refused(p, code);
    assert.equal(e.transport, "stream");
    assert.equal(e.grpcCode, grpcCode);
  }

  it("creates a batch, answers pipelined requests by seq, goes on after a refusal, closes", T, async () => {
    const s = await f.grpc.playBatch({ role: "invader", opponent: "minimax-q", numMatches: 2, seed: 4 });
    assert.equal(s.created, true);
    assert.equal(s.open, true);
    assert.ok(s.token.length > 0);
    assert.equal(s.batch.match_ids.length, 2);
    assert.deepEqual(s.observations.entry, ["reset", "reset"]);
    const right = s.batch.actions.indexOf("right");
    const down = s.batch.actions.indexOf("down");
    // Everything at once; the refused ones in the middle are refused on their own.
    const answers = await Promise.allSettled([
      s.step([right, right]),
      s.step([right]),
      s.step([down, 99]),
      s.step([down, down]),
      s.step([1.5, 0]),
    ]);
    const [a, b, c, d, e] = answers;
    assert.equal(a?.status, "fulfilled");
    assert.deepEqual((a as PromiseFulfilledResult<BatchObservations>).value.step, [1, 1]);
    assert.equal(b?.status, "rejected");
    assert.equal((b as PromiseRejectedResult).reason.code, "batch_size_mismatch");
    assert.equal((b as PromiseRejectedResult).reason.grpcCode, 3);
    assert.equal(c?.status, "rejected");
    assert.equal((c as PromiseRejectedResult).reason.code, "illegal_action");
    assert.equal(d?.status, "fulfilled");
    const after = (d as PromiseFulfilledResult<BatchObservations>).value;
    assert.deepEqual(after.step, [2, 2]);
    assert.deepEqual(after.invader, [{ x: 1, y: 1 }, { x: 1, y: 1 }]);
    // Not an action index at all: refused before it is sent, as REST refuses it.
    assert.equal(e?.status, "rejected");
    assert.equal((e as PromiseRejectedResult).reason.code, "invalid_request");
    assert.equal(s.open, true);

    const looked = await f.grpc.getBatch(s.batchId);
    assert.equal(looked.steps, 2);

    const r = await s.reset();
    assert.deepEqual(r.entry, ["reset", "reset"]);
    assert.deepEqual(r.episode, [2, 2]);
    const closed = await s.close();
    assert.equal(closed.id, s.batchId);
    assert.equal(closed.open_matches, 0);
    assert.equal(s.open, false);
    await assert.rejects(s.step([right, right]), (x: { code?: string }) => x.code === "stream_ended");
    assert.equal((await f.grpc.getMatch(s.batch.match_ids[0] as string)).status, "closed");
  });

  it("a batch the stream created is closed when the stream ends", T, async () => {
    const s = await f.grpc.playBatch({ role: "invader", opponent: "random", numMatches: 2, seed: 6 });
    await s.step([0, 0]);
    await s.leave();
    assert.equal(s.open, false);
    await refused(f.rest.getBatch(s.batchId), "batch_not_found");
    for (const id of s.batch.match_ids) assert.equal((await f.rest.getMatch(id)).status, "closed");
  });

  it("a batch closed elsewhere ends its stream with batch_not_found", T, async () => {
    const s = await f.grpc.playBatch({ role: "invader", opponent: "random", numMatches: 2, seed: 6 });
    const closed = await f.rest.closeBatch(s.batchId, s.token);
    assert.equal(closed.open_matches, 0);
    await streamRefused(s.step([0, 0]), "batch_not_found", 5);
    assert.equal(s.open, false);
    await refused(s.close(), "batch_not_found");
  });

  it("joins a batch made over REST, which stays open when the stream ends", T, async () => {
    const created = await f.rest.createBatch({ role: "invader", opponent: "random", numMatches: 3, seed: 8 });
    const right = created.batch.actions.indexOf("right");
    const o = await f.rest.stepBatch(created.batch.id, created.token, [right, right, right]);
    for (const tokenInMetadata of [false, true]) {
      const s = await f.grpc.playBatch({ batchId: created.batch.id, token: created.token, tokenInMetadata });
      assert.equal(s.created, false);
      assert.equal(s.token, created.token);
      assert.equal(s.batchId, created.batch.id);
      assert.deepEqual(s.batch.match_ids, created.batch.match_ids);
      assert.deepEqual(s.observations.state_id, o.state_id, "the state the matches are in");
      assert.deepEqual(s.observations.invader, o.invader);
      await s.leave();
    }
    const s = await f.grpc.playBatch({ batchId: created.batch.id, token: created.token });
    const next = await s.step([right, right, right]);
    assert.deepEqual(next.step, [2, 2, 2]);
    await s.leave();
    const looked = await f.rest.getBatch(created.batch.id);
    assert.equal(looked.open_matches, 3);
    assert.equal(looked.steps, 2);
    assert.deepEqual((await f.rest.stepBatch(created.batch.id, created.token, [right, right, right])).step, [3, 3, 3]);
    await f.rest.closeBatch(created.batch.id, created.token);
  });

  it("a failed join or create fails the open with the server's code", T, async () => {
    await streamRefused(f.grpc.playBatch({ batchId: "b_0000000000000000", token: "x" }), "batch_not_found", 5);
    const created = await f.rest.createBatch({ role: "invader", opponent: "random", numMatches: 1, seed: 8 });
    await streamRefused(f.grpc.playBatch({ batchId: created.batch.id, token: "not-a-token" }), "invalid_token", 16);
    await streamRefused(
      f.grpc.playBatch({ batchId: created.batch.id, token: "not-a-token", tokenInMetadata: true }),
      "invalid_token",
      16,
    );
    await f.rest.closeBatch(created.batch.id, created.token);
    const e = await refused(f.grpc.playBatch({ role: "invader", opponent: "random", numMatches: 0 }), "invalid_batch_size");
    assert.equal(e.transport, "stream");
    assert.equal(e.grpcCode, 3);
  });

  it("GrpcClient.createBatch holds its batch until closeBatch or close()", T, async () => {
    const client = new GrpcClient(f.server.grpc, { timeoutMs: 30_000 });
    const a = await client.createBatch({ role: "invader", opponent: "random", numMatches: 2, seed: 1 });
    const b = await client.createBatch({ role: "invader", opponent: "random", numMatches: 2, seed: 2 });
    // Another client steps it too (over a stream that joins it).
    assert.deepEqual((await f.grpc.stepBatch(a.batch.id, a.token, [0, 0])).entry, ["moved", "moved"]);
    assert.deepEqual((await client.stepBatch(a.batch.id, a.token, [0, 0])).step, [2, 2]);
    assert.equal((await client.closeBatch(a.batch.id, a.token)).open_matches, 0);
    assert.equal((await f.rest.getBatch(b.batch.id)).open_matches, 2);
    await refused(f.rest.getBatch(a.batch.id), "batch_not_found");
    client.close();
    // close() ends the stream of b: the server closes (and forgets) the batch.
    const gone = async () => f.rest.getBatch(b.batch.id).then(() => false, (e: TerritoryError) => e.code === "batch_not_found");
    for (let k = 0; k < 50 && !(await gone()); k++) await new Promise((r) => setTimeout(r, 100));
    assert.ok(await gone(), "close() ended the batch's stream");
    for (const id of b.batch.match_ids) assert.equal((await f.rest.getMatch(id)).status, "closed");
  });
});
