/**
 * The `PlayBatch` stream of `territory.v1.Batches`: one ordered bidirectional stream for
 * one batch (N matches stepped by one message).
 *
 * The protocol (see the proto's comments): the first request is `create` (a new batch,
 * closed when the stream ends) or `join` (a batch made elsewhere, e.g. with `POST
 * /v1/batches`, left open when the stream ends); the server answers `opened`. Then every
 * request gets exactly one response echoing its `seq`: `step` and `reset` are answered
 * with `observations`, `close` with `closed` (then the call finishes with OK). A refused
 * request (the wrong number of actions, an action out of range) is answered with `error`,
 * nothing moved, and the stream goes on. A failed `create` or `join` ends the call with
 * the error's status; so does a batch closed elsewhere (`batch_not_found`).
 *
 * {@link BatchSession} numbers the requests, matches each answer to its request by
 * `seq` and settles that request's promise with it: a refused request rejects with a
 * {@link TerritoryError} (transport `stream`) and the session stays usable. Requests may
 * be sent without waiting for the previous answer (pipelining).
 */

import * as grpc from "@grpc/grpc-js";

import type { CreateBatchOptions } from "./client.js";
import { TerritoryError } from "./errors.js";
import { type Wire, batch, batchObservations, createBatchRequest, grpcError, isServiceError, metadata } from "./grpc-wire.js";
import type { Batch, BatchObservations } from "./types.js";

/** Joins a batch made elsewhere (by `POST /v1/batches`, or by another stream's `create`). */
export interface JoinBatchOptions {
  batchId: string;
  /** The batch's token. */
  token: string;
  /**
   * Send the token in the call's `authorization` metadata instead of the join message
   * (the server takes either).
   */
  tokenInMetadata?: boolean;
}

/**
 * What {@link GrpcClient.playBatch} opens: a new batch ({@link CreateBatchOptions}: the
 * batch is closed when the stream ends) or an existing one ({@link JoinBatchOptions}: it
 * stays open when the stream ends).
 */
export type PlayBatchOptions = CreateBatchOptions | JoinBatchOptions;

/** Whether the options join an existing batch. */
export function isJoin(options: PlayBatchOptions): options is JoinBatchOptions {
  return typeof (options as Partial<JoinBatchOptions>).batchId === "string";
}

/** What a request's promise resolves with, by request kind. */
type Kind = "step" | "reset" | "close";

interface Pending {
  kind: Kind;
  resolve: (value: never) => void;
  reject: (e: TerritoryError) => void;
}

/** One batch's `PlayBatch` stream. Open it with {@link GrpcClient.playBatch}. */
export class BatchSession {
  /** The batch when the stream opened it (its game, its matches, its action lists). */
  readonly batch: Batch;
  /** The batch's id. */
  readonly batchId: string;
  /** The batch's token: the server's after a create, the one given to join. */
  readonly token: string;
  /** Every match's observation when the stream opened (entries `reset` after a create). */
  readonly observations: BatchObservations;
  /** Whether this stream created the batch (it is then closed when the stream ends). */
  readonly created: boolean;

  private readonly call: grpc.ClientDuplexStream<Wire, Wire>;
  private readonly pending = new Map<number, Pending>();
  private nextSeq = 1;
  private closedBatch: Batch | undefined;
  private failure: TerritoryError | undefined;
  private finished = false;
  private readonly finishedPromise: Promise<void>;

  private constructor(call: grpc.ClientDuplexStream<Wire, Wire>, opened: Wire, token: string, created: boolean) {
    this.call = call;
    this.batch = batch(opened.batch);
    this.batchId = this.batch.id;
    this.token = created ? opened.token : token;
    this.created = created;
    this.observations = batchObservations(opened.observations, this.batch.game);
    this.finishedPromise = new Promise<void>((resolve) => {
      call.on("close", () => resolve());
      call.on("end", () => resolve());
      call.on("error", () => resolve());
    });
    call.on("data", (message: Wire) => this.onMessage(message));
    call.on("error", (e: unknown) => this.onError(e));
    call.on("end", () => this.onFinish());
  }

  /**
   * Opens the stream with `create` or `join`; rejects with the server's error (e.g.
   * `batch_not_found`, `invalid_token`, `wrong_token`, or a refused create).
   */
  static open(batches: grpc.Client, options: PlayBatchOptions): Promise<BatchSession> {
    let first: Record<string, unknown>;
    let token = "";
    const join = isJoin(options);
    try {
      if (join) {
        token = options.token;
        first = { join: { batch_id: options.batchId, token: options.tokenInMetadata ? "" : options.token } };
      } else {
        first = { create: createBatchRequest(options) };
      }
    } catch (e) {
      return Promise.reject(e);
    }
    const play = (batches as unknown as Record<string, Function>)["PlayBatch"] as Function;
    const call: grpc.ClientDuplexStream<Wire, Wire> = play.call(
      batches,
      metadata(join && options.tokenInMetadata ? { token } : {}),
    );
    return new Promise((resolve, reject) => {
      let settled = false;
      const fail = (e: TerritoryError) => {
        if (settled) return;
        settled = true;
        call.cancel();
        reject(e);
      };
      const onData = (message: Wire) => {
        if (settled) return;
        call.off("data", onData);
        call.off("error", onError);
        call.off("end", onEnd);
        if (message.response !== "opened") {
          fail(protocolError(`the answer to ${join ? "join" : "create"} is \`${message.response}\`, not \`opened\``));
          return;
        }
        try {
          const session = new BatchSession(call, message.opened, token, !join);
          settled = true;
          resolve(session);
        } catch (e) {
          fail(e instanceof TerritoryError ? e : protocolError(`a bad \`opened\`: ${String(e)}`));
        }
      };
      const onError = (e: unknown) => fail(streamError(e));
      const onEnd = () =>
        fail(new TerritoryError("stream_ended", "the stream ended before `opened`", { transport: "stream" }));
      call.on("data", onData);
      call.on("error", onError);
      call.on("end", onEnd);
      call.write({ seq: 0, ...first });
    });
  }

  /** Whether the stream still takes requests (not closed, not failed, not finished). */
  get open(): boolean {
    return this.closedBatch === undefined && this.failure === undefined && !this.finished;
  }

  /**
   * Plays one action index (into `batch.actions`) per match, in column order; resolves
   * with every match's observation after it. A match whose episode ended starts its next
   * one instead (entry `reset`, reward 0, its action ignored). Rejects, nothing moved,
   * with `batch_size_mismatch` (not one action per match) or `illegal_action` (an index
   * out of range); the stream goes on. A value that is no index (a fraction, a negative
   * number) is refused here, unsent, with `invalid_request` (as REST refuses it).
   */
  step(actions: readonly number[]): Promise<BatchObservations> {
    const bad = badAction(actions);
    if (bad !== undefined) return Promise.reject(bad);
    return this.request("step", { step: { actions: [...actions] } });
  }

  /**
   * Starts a new episode in every open match (one being played is abandoned); with
   * `seed`, match i's starts first draw anew from `seed + i` (and its opponent's moves, in
   * a reproducible batch).
   */
  reset(seed?: number): Promise<BatchObservations> {
    return this.request("reset", { reset: seed === undefined ? {} : { seed } });
  }

  /** Closes every match of the batch; resolves with the batch (the stream then finishes). */
  close(): Promise<Batch> {
    return this.request("close", { close: {} });
  }

  /**
   * Stops sending and waits for the server to finish the stream: a batch this stream
   * created is closed then, a joined one stays open.
   */
  async leave(): Promise<void> {
    if (!this.finished && this.failure === undefined) this.call.end();
    await this.finishedPromise;
  }

  /** Drops the stream at once (a batch this stream created is closed by the server). */
  cancel(): void {
    this.call.cancel();
  }

  /** Sends one request; its promise settles with its own answer. */
  private request<T>(kind: Kind, body: Record<string, unknown>): Promise<T> {
    if (!this.open) return Promise.reject(this.closedError());
    const seq = this.nextSeq++;
    return new Promise<T>((resolve, reject) => {
      this.pending.set(seq, { kind, resolve: resolve as (v: never) => void, reject });
      this.call.write({ seq, ...body });
    });
  }

  private onMessage(message: Wire): void {
    const seq = message.seq === undefined || message.seq === null ? undefined : Number(message.seq);
    const p = seq === undefined ? undefined : this.pending.get(seq);
    if (p === undefined) {
      this.fail(protocolError(`an answer with seq ${seq ?? "(none)"} came, which no request awaits`));
      return;
    }
    this.pending.delete(seq as number);
    switch (message.response) {
      case "error": {
        const e = message.error;
        p.reject(new TerritoryError(e.code, e.message, { grpcCode: e.status_code, transport: "stream" }));
        return;
      }
      case "observations":
        if (p.kind === "step" || p.kind === "reset") {
          let o: BatchObservations;
          try {
            o = batchObservations(message.observations, this.batch.game);
          } catch (e) {
            const error = e instanceof TerritoryError ? e : protocolError(`bad observations: ${String(e)}`);
            p.reject(error);
            this.fail(error);
            return;
          }
          return p.resolve(o as never);
        }
        break;
      case "closed":
        if (p.kind === "close") {
          this.closedBatch = batch(message.closed.batch);
          p.resolve(this.closedBatch as never);
          this.rejectAll(this.closedError());
          return;
        }
        break;
    }
    const e = protocolError(`a \`${p.kind}\` was answered with \`${message.response}\``);
    p.reject(e);
    this.fail(e);
  }

  private onError(e: unknown): void {
    // A cancel of ours after `closed` is not a failure.
    if (this.closedBatch !== undefined && isServiceError(e) && e.code === grpc.status.CANCELLED) return;
    this.fail(streamError(e));
  }

  private onFinish(): void {
    this.finished = true;
    if (this.pending.size > 0) this.rejectAll(this.closedError());
  }

  private fail(e: TerritoryError): void {
    if (this.failure !== undefined) return;
    this.failure = e;
    this.rejectAll(e);
    this.call.cancel();
  }

  private rejectAll(e: TerritoryError): void {
    const waiting = [...this.pending.values()];
    this.pending.clear();
    for (const p of waiting) p.reject(e);
  }

  private closedError(): TerritoryError {
    if (this.failure !== undefined) return this.failure;
    if (this.closedBatch !== undefined) {
      return new TerritoryError("stream_ended", `batch ${this.batchId} is closed; the stream has ended`, {
        transport: "stream",
      });
    }
    return new TerritoryError("stream_ended", "the stream has ended", { transport: "stream" });
  }
}

/**
 * The refusal of actions the proto cannot carry (an action index is a uint32: a value that
 * is not a whole number from 0 to 2^32 - 1 would be silently wrapped or truncated), with
 * the code and the words the REST API refuses them with (`invalid_request`).
 */
export function badAction(actions: readonly number[]): TerritoryError | undefined {
  const refuse = (message: string) =>
    new TerritoryError("invalid_request", message, { grpcCode: grpc.status.INVALID_ARGUMENT, transport: "stream" });
  if (!Array.isArray(actions)) return refuse("`actions`: expected a list of action indices");
  for (let i = 0; i < actions.length; i++) {
    const a: unknown = actions[i];
    if (typeof a !== "number") return refuse(`\`actions[${i}]\`: invalid type: ${JSON.stringify(a) ?? String(a)}, expected u32`);
    if (!Number.isInteger(a)) return refuse(`\`actions[${i}]\`: invalid type: floating point \`${a}\`, expected u32`);
    if (a < 0 || a > 0xffffffff) return refuse(`\`actions[${i}]\`: invalid value: integer \`${a}\`, expected u32`);
  }
  return undefined;
}

function protocolError(message: string): TerritoryError {
  return new TerritoryError("protocol_error", message, { transport: "stream" });
}

function streamError(e: unknown): TerritoryError {
  if (e instanceof TerritoryError) return e;
  if (isServiceError(e)) return grpcError(e, "stream");
  return new TerritoryError("connection_failed", e instanceof Error ? e.message : String(e), {
    transport: "stream",
    cause: e,
  });
}
