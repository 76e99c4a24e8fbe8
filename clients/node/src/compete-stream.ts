/**
 * The `Compete` stream of `territory.v1.Tournaments`: a remote entrant plays a whole
 * tournament over one bidirectional stream.
 *
 * The protocol (see the proto's comments): the first request is `join` (the tournament
 * id and the entrant's token) and the server answers `joined`; then, for each of the
 * entrant's matches, `match_started`, a `turn` for every move (answer each with a `move`
 * that echoes the turn's `match_id` and `turn`) and `match_ended`; the server starts every
 * episode itself. When the tournament is over it sends `tournament_ended` and finishes the
 * call with OK. A refused move is answered by the same turn again with `error` set; a
 * move the deadline played shows as a new turn (with `error`) for the next position.
 *
 * {@link CompeteStream} turns the server's messages into typed {@link CompeteMessage}s,
 * buffered until read with {@link CompeteStream.next} (or `for await`), and sends moves
 * with {@link CompeteStream.move}. {@link GrpcClient.compete} plays a whole tournament
 * over it with an agent function.
 */

import * as grpc from "@grpc/grpc-js";

import { TerritoryError } from "./errors.js";
import {
  type Wire,
  actionValue,
  grpcError,
  isServiceError,
  metadata,
  observation,
  stepResult,
  tournamentStatus,
  word,
} from "./grpc-wire.js";
import type {
  Action,
  MatchStatus,
  Observation,
  Role,
  StepResult,
  TournamentMatch,
  TournamentStatus,
} from "./types.js";

/** A move to play: answer it with {@link CompeteStream.move}. */
export interface CompeteTurn {
  match_id: string;
  /** The number to answer with. */
  turn: number;
  /** What the seat sees now. */
  observation: Observation;
  /** The result of the previous move (null on a match's first turn, or after a deadline). */
  last: StepResult | null;
  /** Why the previous answer was refused, or that the deadline played the move (null when neither). */
  error: string | null;
}

/** The end of one match of the entrant. */
export interface CompeteMatchEnd {
  match_id: string;
  status: MatchStatus;
  /** Finished episodes. */
  episodes: number;
  /** Their mean terminal distance. */
  mean_distance: number | null;
}

/** A message of the server on a Compete stream (after `joined`). */
export type CompeteMessage =
  | { type: "match_started"; match: TournamentMatch }
  | { type: "turn"; turn: CompeteTurn }
  | { type: "match_ended"; ended: CompeteMatchEnd }
  | { type: "tournament_ended"; tournament_id: string; status: TournamentStatus };

/** One remote entrant's Compete stream. Open it with {@link GrpcClient.competeStream}. */
export class CompeteStream implements AsyncIterable<CompeteMessage> {
  /** The tournament. */
  readonly tournamentId: string;
  /** The entrant this stream plays for (the token's). */
  readonly entrant: string;

  private readonly call: grpc.ClientDuplexStream<Wire, Wire>;
  private readonly buffer: CompeteMessage[] = [];
  private waiting: { resolve: (m: CompeteMessage | null) => void; reject: (e: TerritoryError) => void } | undefined;
  private finished = false;
  private failure: TerritoryError | undefined;
  private cancelled = false;

  private constructor(call: grpc.ClientDuplexStream<Wire, Wire>, joined: Wire) {
    this.call = call;
    this.tournamentId = joined.tournament_id;
    this.entrant = joined.entrant;
    call.on("data", (message: Wire) => this.onMessage(message));
    call.on("error", (e: unknown) => this.onError(e));
    call.on("end", () => this.onEnd());
  }

  /**
   * Opens the stream and joins; rejects with the join's error (`invalid_token`,
   * `wrong_token`, `tournament_over`, ...).
   */
  static open(tournaments: grpc.Client, tournamentId: string, token: string): Promise<CompeteStream> {
    const compete = (tournaments as unknown as Record<string, Function>)["Compete"];
    if (typeof compete !== "function") {
      return Promise.reject(
        new TerritoryError("protocol_error", "the loaded proto has no Tournaments.Compete", { transport: "stream" }),
      );
    }
    const call: grpc.ClientDuplexStream<Wire, Wire> = compete.call(tournaments, metadata({}));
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
        if (message.kind !== "joined") {
          fail(protocolError(`the answer to join is \`${message.kind}\`, not \`joined\``));
          return;
        }
        settled = true;
        resolve(new CompeteStream(call, message.joined));
      };
      const onError = (e: unknown) => fail(streamError(e));
      const onEnd = () => fail(new TerritoryError("stream_ended", "the stream ended before `joined`", { transport: "stream" }));
      call.on("data", onData);
      call.on("error", onError);
      call.on("end", onEnd);
      call.write({ join: { tournament_id: tournamentId, token } });
    });
  }

  /** Whether moves can still be sent (not ended, failed or cancelled). */
  get open(): boolean {
    return !this.finished && this.failure === undefined && !this.cancelled;
  }

  /**
   * The next message: from the buffer, else the next one the server sends; null once the
   * server has finished the stream (after `tournament_ended`). Rejects when the stream
   * fails (e.g. `unavailable` when the server stops, `cancelled` after {@link cancel}).
   */
  next(): Promise<CompeteMessage | null> {
    const head = this.buffer.shift();
    if (head !== undefined) return Promise.resolve(head);
    if (this.failure !== undefined) return Promise.reject(this.failure);
    if (this.finished) return Promise.resolve(null);
    if (this.waiting !== undefined) return Promise.reject(protocolError("next() is already waiting"));
    return new Promise((resolve, reject) => {
      this.waiting = { resolve, reject };
    });
  }

  async *[Symbol.asyncIterator](): AsyncGenerator<CompeteMessage> {
    for (;;) {
      const m = await this.next();
      if (m === null) return;
      yield m;
    }
  }

  /**
   * Whether a message already received makes `turn` moot: a later turn of its match (the
   * deadline played the move, or the answer was refused) or the end of its match.
   */
  superseded(turn: CompeteTurn): boolean {
    return this.buffer.some(
      (m) =>
        (m.type === "turn" && m.turn.match_id === turn.match_id && m.turn.turn > turn.turn) ||
        (m.type === "match_ended" && m.ended.match_id === turn.match_id) ||
        m.type === "tournament_ended",
    );
  }

  /** Answers a turn. */
  move(matchId: string, turn: number, action: Action): void {
    if (!this.open) throw this.failure ?? new TerritoryError("stream_ended", "the Compete stream has ended", { transport: "stream" });
    this.call.write({ move: { match_id: matchId, turn, action: actionValue(action, "stream") } });
  }

  /** Stops sending; the server then stops the entrant's stream (its grace period starts). */
  leave(): void {
    if (this.open) this.call.end();
  }

  /** Drops the stream at once (the entrant's grace period starts). */
  cancel(): void {
    if (this.finished || this.cancelled) return;
    this.cancelled = true;
    this.call.cancel();
  }

  private push(m: CompeteMessage): void {
    const w = this.waiting;
    if (w !== undefined) {
      this.waiting = undefined;
      w.resolve(m);
    } else {
      this.buffer.push(m);
    }
  }

  private onMessage(message: Wire): void {
    switch (message.kind) {
      case "match_started": {
        const s = message.match_started;
        this.push({
          type: "match_started",
          match: {
            tournament_id: this.tournamentId,
            match_id: s.match_id,
            role: word(s.role, "ROLE") as Role,
            opponent: s.opponent,
            episodes: s.episodes,
            move_deadline_ms: s.move_deadline_ms,
            pairing: s.pairing,
          },
        });
        return;
      }
      case "turn": {
        const t = message.turn;
        this.push({
          type: "turn",
          turn: {
            match_id: t.match_id,
            turn: Number(t.turn),
            observation: observation(t.observation),
            last: t.last ? stepResult(t.last) : null,
            error: t.error === undefined || t.error === null ? null : t.error,
          },
        });
        return;
      }
      case "match_ended": {
        const e = message.match_ended;
        this.push({
          type: "match_ended",
          ended: {
            match_id: e.match_id,
            status: word(e.status, "MATCH_STATUS") as MatchStatus,
            episodes: e.episodes,
            mean_distance: e.mean_distance === undefined || e.mean_distance === null ? null : e.mean_distance,
          },
        });
        return;
      }
      case "tournament_ended": {
        const e = message.tournament_ended;
        this.push({ type: "tournament_ended", tournament_id: e.tournament_id, status: tournamentStatus(e) });
        return;
      }
      default:
        this.fail(protocolError(`an unexpected message \`${message.kind}\``));
    }
  }

  private onError(e: unknown): void {
    this.fail(streamError(e));
  }

  private onEnd(): void {
    this.finished = true;
    const w = this.waiting;
    if (w !== undefined && this.buffer.length === 0) {
      this.waiting = undefined;
      if (this.failure !== undefined) w.reject(this.failure);
      else w.resolve(null);
    }
  }

  private fail(e: TerritoryError): void {
    if (this.failure !== undefined) return;
    this.failure = e;
    const w = this.waiting;
    if (w !== undefined) {
      this.waiting = undefined;
      w.reject(e);
    }
    if (!this.finished) this.call.cancel();
  }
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
