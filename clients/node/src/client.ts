/** What both clients share: the method set, argument types and helpers. */

import { TerritoryError, type Transport } from "./errors.js";
import type {
  Action,
  CreatedMatch,
  GameSpec,
  JsonObject,
  Match,
  Observation,
  Policy,
  PolicyDocument,
  Preset,
  Replay,
  Role,
  Solution,
  StepResult,
  Training,
} from "./types.js";
import { isFinal } from "./types.js";

/** The algorithms of the server's reference policies (`{preset}/{role}/{algorithm}`). */
export const REFERENCE_ALGORITHMS: ReadonlySet<string> = new Set([
  "nash",
  "random",
  "minimax-q",
  "wolf-phc",
  "q-learning",
]);

/** The seat value that means "a remote agent plays this seat" (it gets a token). */
export const REMOTE = "remote";

/**
 * A seat of {@link CreateMatchOptions}: `"remote"` (a remote agent: the reply holds its
 * token) or a server policy by id or name. A short reference name such as `"minimax-q"`
 * is expanded to `"{preset}/{role}/minimax-q"`.
 */
export type SeatArg = string;

/** The full name of a policy seat: a short reference name with a preset is expanded. */
export function policyName(policy: string, preset: string | undefined, role: Role): string {
  if (preset !== undefined && REFERENCE_ALGORITHMS.has(policy)) {
    return `${preset}/${role}/${policy}`;
  }
  return policy;
}

/** A game a request names: a preset by name, or a full spec. */
export type GameArg = string | { game: GameSpec };

/** Options of {@link TerritoryClient.createMatch}. */
export interface CreateMatchOptions {
  /** A preset name (default `paper-6x6` unless `game` is given). */
  preset?: string;
  /** A full game spec instead of a preset. */
  game?: GameSpec;
  /** The invader's seat (default `"remote"`). */
  invader?: SeatArg;
  /** The defender's seat (default `"remote"`). */
  defender?: SeatArg;
  /**
   * Seed of the server's draws (random starts, policy seats): the same seed and the same
   * actions give the same match. Drawn by the server when absent.
   */
  seed?: number;
  /** Per-move deadline in milliseconds (the server's default when absent). */
  moveDeadlineMs?: number;
}

/** Options of {@link TerritoryClient.step}. */
export interface StepOptions {
  /**
   * The step of the observation this action answers: refused as `stale_step` when the
   * match has moved on without it.
   */
  expectedStep?: number;
}

/** A learner argument: `"ALGO"`, `"ALGO:key=value,..."` or `{algorithm, params}`. */
export type LearnerArg = string | { algorithm: string; params?: JsonObject };

/** Options of {@link TerritoryClient.startTraining}. */
export interface StartTrainingOptions {
  /** A preset name (default `paper-2x2` unless `game` is given). */
  preset?: string;
  /** A full game spec instead of a preset. */
  game?: GameSpec;
  defender: LearnerArg;
  invader: LearnerArg;
  /** Iterations (joint moves), at least 1. */
  iterations: number;
  /** Seed of the run (default 0). */
  seed?: number;
  /** Test every this many iterations (default: a tenth of the run). */
  evalEvery?: number;
  /** Episodes per test (default 200). */
  evalEpisodes?: number;
  /** The admin token, when the server asks for one. */
  adminToken?: string;
}

/** Options of the watch and wait calls. */
export interface WatchOptions {
  /** Stops following (the iteration ends with an `aborted` error). */
  signal?: AbortSignal;
}

/** Options of {@link TerritoryClient.waitTraining}. */
export interface WaitOptions extends WatchOptions {
  /** Gives up after this many milliseconds (`training_timeout`; the job goes on). */
  timeoutMs?: number;
}

/**
 * The methods of {@link RestClient} and {@link GrpcClient}: the same names, arguments,
 * results and errors ({@link TerritoryError}) over either transport.
 */
export interface TerritoryClient {
  /** `rest` or `grpc`. */
  readonly transport: Transport;

  // ----- games -----
  /** Every preset game. */
  listPresets(): Promise<Preset[]>;
  /** One preset (`unknown_preset` when there is none). */
  getPreset(name: string): Promise<Preset>;
  /** The exact Nash solution of a preset (by name) or of a full game spec (`{game}`). */
  solution(game: GameArg): Promise<Solution>;

  // ----- matches -----
  /** Opens a match; the reply holds one token per remote seat. */
  createMatch(options?: CreateMatchOptions): Promise<CreatedMatch>;
  /**
   * Plays the seat's action. With a remote opponent it returns when both actions are in
   * (or at the deadline).
   */
  step(matchId: string, token: string, action: Action, options?: StepOptions): Promise<StepResult>;
  /** Starts the next episode; returns the seat's first observation of it. */
  reset(matchId: string, token: string): Promise<Observation>;
  /** A match, open or over. */
  getMatch(matchId: string): Promise<Match>;
  /** Recent matches, open ones first (`limit`: 1 to 1000, default 100). */
  listMatches(options?: { limit?: number }): Promise<Match[]>;
  /** Every episode of a match with its joint moves. */
  replay(matchId: string): Promise<Replay>;
  /** Closes a match (any of its seat tokens). */
  closeMatch(matchId: string, token: string): Promise<Match>;

  // ----- policies -----
  /** Every policy the server can seat. */
  listPolicies(): Promise<Policy[]>;
  /** A policy by id or name, with its full document. */
  getPolicy(policy: string): Promise<PolicyDocument>;
  /** Stores a policy document under a new name. */
  uploadPolicy(name: string, document: JsonObject, options?: { adminToken?: string }): Promise<Policy>;

  // ----- trainings -----
  /** Queues a training job: a defender and an invader learner learning against each other. */
  startTraining(options: StartTrainingOptions): Promise<Training>;
  /** A training job. */
  getTraining(trainingId: string): Promise<Training>;
  /** Every training job, oldest first. */
  listTrainings(): Promise<Training[]>;
  /**
   * Follows a job: yields it now, then after every progress update; the last one yielded
   * is finished, failed or interrupted (REST: Server-Sent Events; gRPC: WatchTraining).
   */
  watchTraining(trainingId: string, options?: WatchOptions): AsyncIterable<Training>;
  /** Follows a job to its end and returns its final state. */
  waitTraining(trainingId: string, options?: WaitOptions): Promise<Training>;

  // ----- lifetime -----
  /** Closes the client's connections (not any match). */
  close(): void;
}

/** The learner of a request as `{algorithm, params}`, or the string form as it is. */
export function learnerArg(l: LearnerArg): string | { algorithm: string; params: JsonObject } {
  return typeof l === "string" ? l : { algorithm: l.algorithm, params: l.params ?? {} };
}

/** The shared body of `waitTraining`: follows the job and returns its final state. */
export async function waitTraining(
  client: TerritoryClient,
  trainingId: string,
  options: WaitOptions = {},
): Promise<Training> {
  const signals: AbortSignal[] = [];
  if (options.signal) signals.push(options.signal);
  if (options.timeoutMs !== undefined) signals.push(AbortSignal.timeout(options.timeoutMs));
  const signal = signals.length === 0 ? undefined : AbortSignal.any(signals);
  let last: Training | undefined;
  try {
    for await (const t of client.watchTraining(trainingId, signal ? { signal } : {})) {
      last = t;
      if (isFinal(t)) return t;
    }
  } catch (e) {
    const timedOut = options.timeoutMs !== undefined && !options.signal?.aborted && signal?.aborted;
    if (!timedOut) throw e;
  }
  if (last === undefined || !isFinal(last)) {
    // The stream ended early (e.g. the server stopped) or the time ran out: look once more.
    last = await client.getTraining(trainingId);
    if (isFinal(last)) return last;
  }
  const when =
    options.timeoutMs !== undefined && signal?.aborted
      ? `after ${options.timeoutMs} ms`
      : "when its event stream ended";
  throw new TerritoryError("training_timeout", `training ${trainingId} is ${last.status} ${when}`, {
    transport: client.transport,
  });
}
