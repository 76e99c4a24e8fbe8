/**
 * The `Play` stream of `territory.v1.Matches`: one ordered bidirectional stream per seat.
 *
 * The protocol (see the proto's comments): the first request joins with the match id and
 * the seat token; then every request gets exactly one response, in order, echoing its
 * `seq`. A refused request (an illegal action, a step after the episode ended) is
 * answered with an error and the stream goes on. When the match is no longer open the
 * server sends `end` and finishes the stream.
 *
 * {@link PlaySession} numbers the requests, keeps the unanswered ones in a queue and
 * settles each one's promise with its own answer: a request's promise resolves with its
 * result or rejects with a {@link TerritoryError} (transport `stream`), and the session
 * stays usable after a refusal. Requests may be sent without waiting for the previous
 * answer (pipelining); the answers still come in order.
 */

import * as grpc from "@grpc/grpc-js";

import { TerritoryError } from "./errors.js";
import {
  type Wire,
  actionValue,
  grpcError,
  isServiceError,
  match,
  metadata,
  observation,
  stepResult,
  word,
} from "./grpc-wire.js";
import type { Action, Match, MatchStatus, Observation, Role, StepResult } from "./types.js";

/** Options of {@link PlaySession.open}. */
export interface PlayOptions {
  /**
   * Send the seat token in the call's `authorization` metadata instead of the join
   * message (the server takes either).
   */
  tokenInMetadata?: boolean;
}

/** The last message of a stream: the match is no longer open. */
export interface PlayEnd {
  /** The match's status (closed, forfeited, abandoned, ...). */
  status: MatchStatus;
  match: Match;
}

/** What a request's promise resolves with, by request kind. */
type Kind = "act" | "reset" | "close";

interface Pending {
  seq: number;
  kind: Kind;
  resolve: (value: never) => void;
  reject: (e: TerritoryError) => void;
}

/** One seat's `Play` stream. Open it with {@link GrpcClient.play}. */
export class PlaySession {
  /** The match id. */
  readonly matchId: string;
  /** The seat's role. */
  readonly role: Role;
  /** The seat's observation when it joined. */
  readonly observation: Observation;
  /** The match when the seat joined (its game spec, its deadline). */
  readonly match: Match;
  /** Resolves with the `end` message once the match is no longer open; rejects if the stream fails first. */
  readonly ended: Promise<PlayEnd>;

  private readonly call: grpc.ClientDuplexStream<Wire, Wire>;
  private readonly queue: Pending[] = [];
  private nextSeq = 1;
  private endMessage: PlayEnd | undefined;
  private failure: TerritoryError | undefined;
  private finished = false;
  private settleEnded!: { resolve: (end: PlayEnd) => void; reject: (e: TerritoryError) => void };
  private readonly closedPromise: Promise<void>;

  private constructor(matchId: string, call: grpc.ClientDuplexStream<Wire, Wire>, joined: Wire) {
    this.matchId = matchId;
    this.call = call;
    this.role = word(joined.role, "ROLE") as Role;
    this.observation = observation(joined.observation);
    this.match = match(joined.match);
    this.ended = new Promise<PlayEnd>((resolve, reject) => {
      this.settleEnded = { resolve, reject };
    });
    // Nobody has to wait for the end: a failure is also reported to every open request.
    this.ended.catch(() => undefined);
    this.closedPromise = new Promise<void>((resolve) => {
      call.on("close", () => resolve());
      call.on("end", () => resolve());
    });
    call.on("data", (message: Wire) => this.onMessage(message));
    call.on("error", (e: unknown) => this.onError(e));
    call.on("end", () => this.onFinish());
  }

  /** Opens the stream and joins the seat; rejects with the join's error (e.g. `invalid_token`, `wrong_token`). */
  static open(matches: grpc.Client, matchId: string, token: string, options: PlayOptions = {}): Promise<PlaySession> {
    const play = (matches as unknown as Record<string, Function>)["Play"] as Function;
    const call: grpc.ClientDuplexStream<Wire, Wire> = play.call(
      matches,
      metadata(options.tokenInMetadata ? { token } : {}),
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
        if (message.response !== "joined") {
          fail(protocolError(`the answer to join is \`${message.response}\`, not \`joined\``));
          return;
        }
        settled = true;
        resolve(new PlaySession(matchId, call, message.joined));
      };
      const onError = (e: unknown) => fail(streamError(e));
      const onEnd = () => fail(new TerritoryError("stream_ended", "the stream ended before `joined`", { transport: "stream" }));
      call.on("data", onData);
      call.on("error", onError);
      call.on("end", onEnd);
      call.write({ seq: 0, join: { match_id: matchId, token: options.tokenInMetadata ? "" : token } });
    });
  }

  /** Whether the stream still takes requests (not ended, not failed). */
  get open(): boolean {
    return this.endMessage === undefined && this.failure === undefined && !this.finished;
  }

  /** The `end` message, once the server sent it. */
  get end(): PlayEnd | undefined {
    return this.endMessage;
  }

  /** Plays the seat's action for the current move; resolves with the move's result. */
  act(action: Action, options: { expectedStep?: number } = {}): Promise<StepResult> {
    let value: string;
    try {
      value = actionValue(action, "stream");
    } catch (e) {
      return Promise.reject(e);
    }
    const act: Record<string, unknown> = { action: value };
    if (options.expectedStep !== undefined) act["expected_step"] = options.expectedStep;
    return this.request("act", { act });
  }

  /** Starts the next episode; resolves with the seat's first observation of it. */
  reset(): Promise<Observation> {
    return this.request("reset", { reset: {} });
  }

  /** Closes the match; resolves with the `end` message (the stream then finishes). */
  close(): Promise<PlayEnd> {
    return this.request("close", { close: {} });
  }

  /** Stops sending: the server finishes the stream, the match stays open. */
  async leave(): Promise<void> {
    if (!this.finished) this.call.end();
    await this.closedPromise;
  }

  /** Drops the stream at once (the match stays open). */
  cancel(): void {
    this.call.cancel();
  }

  /** Sends one request; its promise settles with its own answer. */
  private request<T>(kind: Kind, body: Record<string, unknown>): Promise<T> {
    if (!this.open) return Promise.reject(this.closedError());
    const seq = this.nextSeq++;
    return new Promise<T>((resolve, reject) => {
      this.queue.push({ seq, kind, resolve: resolve as (v: never) => void, reject });
      this.call.write({ seq, ...body });
    });
  }

  private onMessage(message: Wire): void {
    const seq = message.seq === undefined || message.seq === null ? undefined : Number(message.seq);
    if (message.response === "end" && seq === undefined) {
      // The match is no longer open: nothing sent after this is answered.
      this.endMessage = endOf(message.end);
      this.settleEnded.resolve(this.endMessage);
      this.rejectAll(this.closedError());
      return;
    }
    const head = this.queue[0];
    if (head === undefined || seq !== head.seq) {
      this.fail(protocolError(`an answer with seq ${seq} came while seq ${head?.seq ?? "(none)"} was awaited`));
      return;
    }
    this.queue.shift();
    switch (message.response) {
      case "error": {
        const e = message.error;
        head.reject(new TerritoryError(e.code, e.message, { grpcCode: e.status_code, transport: "stream" }));
        return;
      }
      case "step":
        if (head.kind === "act") return head.resolve(stepResult(message.step) as never);
        break;
      case "observation":
        if (head.kind === "reset") return head.resolve(observation(message.observation) as never);
        break;
      case "end":
        if (head.kind === "close") {
          this.endMessage = endOf(message.end);
          this.settleEnded.resolve(this.endMessage);
          head.resolve(this.endMessage as never);
          this.rejectAll(this.closedError());
          return;
        }
        break;
    }
    const e = protocolError(`a \`${head.kind}\` was answered with \`${message.response}\``);
    head.reject(e);
    this.fail(e);
  }

  private onError(e: unknown): void {
    // A cancel of ours after the end is not a failure.
    if (this.endMessage !== undefined && isServiceError(e) && e.code === grpc.status.CANCELLED) return;
    this.fail(streamError(e));
  }

  private onFinish(): void {
    this.finished = true;
    if (this.queue.length > 0) this.rejectAll(this.closedError());
    if (this.endMessage === undefined && this.failure === undefined) {
      this.settleEnded.reject(
        new TerritoryError("stream_ended", "the server finished the stream without `end`", { transport: "stream" }),
      );
    }
  }

  private fail(e: TerritoryError): void {
    if (this.failure !== undefined) return;
    this.failure = e;
    this.rejectAll(e);
    if (this.endMessage === undefined) this.settleEnded.reject(e);
    this.call.cancel();
  }

  private rejectAll(e: TerritoryError): void {
    for (const p of this.queue.splice(0)) p.reject(e);
  }

  private closedError(): TerritoryError {
    if (this.failure !== undefined) return this.failure;
    if (this.endMessage !== undefined) {
      return new TerritoryError("stream_ended", `the match is ${this.endMessage.status}; the stream has ended`, {
        transport: "stream",
      });
    }
    return new TerritoryError("stream_ended", "the stream has ended", { transport: "stream" });
  }
}

function endOf(end: Wire): PlayEnd {
  return { status: word(end.status, "MATCH_STATUS") as MatchStatus, match: match(end.match) };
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
