/** What both clients share: the method set, argument types and helpers. */

import { TerritoryError, type Transport } from "./errors.js";
import type {
  Action,
  Batch,
  BatchObservations,
  CancelOptions,
  CompeteSummary,
  CompeteMatchResult,
  CreatedBatch,
  CreatedMatch,
  CreatedTournament,
  GameSpec,
  JsonObject,
  Match,
  NextMatch,
  Observation,
  Policy,
  PolicyDocument,
  Preset,
  RecordMode,
  Replay,
  Role,
  Solution,
  StartedTraining,
  StepResult,
  Tournament,
  TournamentEvent,
  TournamentMatch,
  Training,
} from "./types.js";
import { isFinal, isTournamentOver } from "./types.js";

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
   * Seed of every episode's start; drawn by the server when absent. It reproduces the
   * policy seat's moves only with `reproducible`: otherwise they draw from ChaCha20 keyed
   * by a secret of the match, revealed as the match's `draw_secret` once it is over.
   */
  seed?: number;
  /** Per-move deadline in milliseconds (the server's default when absent). */
  moveDeadlineMs?: number;
  /**
   * The policy seat's moves draw from the seed too, so that the same seed and the same
   * actions give the same match (an opponent a learner can reproduce; never rated).
   * Default false.
   */
  reproducible?: boolean;
}

/** Options of {@link TerritoryClient.step}. */
export interface StepOptions {
  /**
   * The step of the observation this action answers: refused as `stale_step` when the
   * match has moved on without it.
   */
  expectedStep?: number;
  /**
   * This call's time limit in milliseconds, instead of the client's `timeoutMs` (a step
   * with a remote opponent waits for it up to the match's move deadline).
   */
  timeoutMs?: number;
}

/**
 * Options of {@link TerritoryClient.createBatch} and of `GrpcClient.playBatch`: a batch of
 * `numMatches` matches in which the agent plays `role` against server policies, given as
 * exactly one of `opponent` (every match) or `opponents` (one per match).
 */
export interface CreateBatchOptions {
  /** A preset name (default `paper-6x6` unless `game` is given). */
  preset?: string;
  /** A full game spec instead of a preset. */
  game?: GameSpec;
  /** The agent's seat in every match. */
  role: Role;
  /**
   * The server policy in the other seat of every match: an id, a name or a reference
   * label such as `"minimax-q"` (expanded to `{preset}/{other role}/minimax-q`).
   */
  opponent?: string;
  /** One server policy per match instead (as many as `numMatches`). */
  opponents?: string[];
  /** 1 to 1024. */
  numMatches: number;
  /**
   * Match i's starts draw from seed `seed + i` (wrapping); drawn by the server when absent.
   * With `reproducible`, its opponent's moves too: it then plays exactly as a single match
   * created with that seed, `reproducible`, and the same opponent.
   */
  seed?: number;
  /** What the batch keeps of each finished episode (the server's default: `summary`). */
  record?: RecordMode;
  /**
   * The opponents' moves draw from the seeds too (and a reset with a seed replays them);
   * otherwise from a secret key a match. Default false.
   */
  reproducible?: boolean;
}

/** The other seat. */
export function otherRole(role: Role): Role {
  return role === "invader" ? "defender" : "invader";
}

/**
 * The opponents of a batch request, labels expanded, or the reason there are none (the
 * REST API's wording): exactly one of `opponent` and `opponents`.
 */
export function batchOpponents(options: CreateBatchOptions, preset: string | undefined): string[] | string {
  const has = (options.opponent !== undefined ? 1 : 0) + (options.opponents !== undefined ? 1 : 0);
  if (has !== 1) return 'give either "opponent" (one policy for every match) or "opponents" (one per match)';
  const other = otherRole(options.role);
  const list = options.opponents ?? [options.opponent as string];
  return list.map((o) => policyName(o, preset, other));
}

/** A learner argument: `"ALGO"`, `"ALGO:key=value,..."` or `{algorithm, params}`. */
export type LearnerArg = string | { algorithm: string; params?: JsonObject };

/** Options of {@link TerritoryClient.startTraining}. */
export interface StartTrainingOptions {
  /** A preset name (default `paper-6x6` unless `game` is given, as for a match). */
  preset?: string;
  /** A full game spec instead of a preset. */
  game?: GameSpec;
  defender: LearnerArg;
  invader: LearnerArg;
  /** Iterations (joint moves), at least 1. */
  iterations: number;
  /** Seed of the run (drawn by the server when absent; the reply's `seed` says which). */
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

// ----- tournaments -----

/**
 * A learner entrant: trained in both roles before play. `algorithm` is `"ALGO"` or
 * `"ALGO:key=value,..."` (`minimax-q`, `wolf-phc`, `phc`, `q-learning`), `params` are
 * merged over it.
 */
export interface LearnerEntrantArg {
  algorithm: string;
  params?: JsonObject;
  /** Training iterations (the server's default, 200000, when absent; at least 1). */
  iterations?: number;
  /**
   * Whom it trains against: `"self"` (the default: self-play), a policy for both roles (a
   * reference label such as `"nash"`, a name or an id), or one per role.
   */
  opponent?: string | { defender: string; invader: string };
}

/**
 * A tournament entrant: exactly one of `policy` (a reference label such as `"minimax-q"`,
 * or a policy usable in both roles), `defender` with `invader` (a policy per role: ids,
 * names or labels), `learner`, or `remote: true` (an agent plays it over the network
 * with the token in the reply).
 */
export interface EntrantArg {
  /** 1 to 64 letters, digits, `-`, `_`, `.`. */
  name: string;
  policy?: string;
  defender?: string;
  invader?: string;
  learner?: LearnerEntrantArg;
  remote?: boolean;
}

/** Options of {@link TerritoryClient.createTournament}. */
export interface CreateTournamentOptions {
  /** A preset name (default `paper-6x6` unless `game` is given). */
  preset?: string;
  /** A full game spec instead of a preset. */
  game?: GameSpec;
  /** Two entrants or more. */
  entrants: EntrantArg[];
  /** Episodes per pairing (default 100); each entrant meets each other one in both roles. */
  episodes?: number;
  /** Seed of every pairing's draws (drawn by the server when absent). */
  seed?: number;
  /** Per-move deadline of matches with remote entrants (the server's default when absent). */
  moveDeadlineMs?: number;
  /** How long a remote entrant may be away before it forfeits its pairings (default 30 s). */
  graceMs?: number;
  /** The admin token, when the server asks for one. */
  adminToken?: string;
}

/** Options of {@link TerritoryClient.nextMatch}. */
export interface NextMatchOptions extends WatchOptions {
  /** How long the server waits for a match (default 30000, at most 60000). */
  waitMs?: number;
  /** The match just played: skipped if it is still offered. */
  after?: string;
}

/** Options of {@link TerritoryClient.waitTournament}. */
export type WaitTournamentOptions = WaitOptions;

/** What a {@link CompeteAgent} is told besides the observation. */
export interface CompeteContext {
  /** The match being played: role, opponent, pairing, episodes, deadline. */
  match: TournamentMatch;
  /** The tournament's game. */
  game: GameSpec;
  /** The result of the previous move of this match (null on its first move). */
  last: StepResult | null;
}

/**
 * An agent for {@link TerritoryClient.compete}: the action for an observation (the
 * observation's `role` says which seat it plays). It may be async; it must answer within
 * the match's move deadline, or the server plays the seat's default action.
 */
export type CompeteAgent = (observation: Observation, context: CompeteContext) => Action | Promise<Action>;

/** Options of {@link TerritoryClient.compete}. */
export interface CompeteOptions extends WatchOptions {
  /** Called when a match starts. */
  onMatchStarted?: (match: TournamentMatch) => void;
  /** Called when a match is over, with how it went. */
  onMatchEnded?: (result: CompeteMatchResult) => void;
  /** REST: how long each long-poll for the next match waits (default 30000, at most 60000). */
  pollWaitMs?: number;
  /**
   * Replicas: how long, in milliseconds of failures in a row, the session (the long-poll,
   * the Compete stream) is asked for again at the client's address while the replica that
   * coordinates the tournament is replaced (a connection lost to it, `tournament_resuming`,
   * `shutting_down`). Default 60000; 0 throws the first such error, as before.
   */
  takeoverTimeoutMs?: number;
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

  // ----- batches -----
  /**
   * Opens a batch: `numMatches` matches in which the agent plays `role` against server
   * policies, stepped together. The reply holds the batch, its token and every match's
   * first observation. Over gRPC (which has no unary create) the client holds the batch's
   * `PlayBatch` stream until `closeBatch` or `close()`: the batch lives while the client
   * does.
   */
  createBatch(options: CreateBatchOptions): Promise<CreatedBatch>;
  /**
   * Plays one action index (into `batch.actions`) per match, in column order. A match
   * whose episode ended starts its next one instead (entry `reset`, reward 0). Refused
   * as a whole, nothing moved: `batch_size_mismatch` (not one action per match),
   * `illegal_action` (an index out of range), `invalid_request` (a value that is no index).
   */
  stepBatch(batchId: string, token: string, actions: number[]): Promise<BatchObservations>;
  /**
   * Starts a new episode in every open match (one being played is abandoned); with
   * `seed`, match i's starts first draw anew from `seed + i` (and its opponent's moves, in
   * a reproducible batch).
   */
  resetBatch(batchId: string, token: string, seed?: number): Promise<BatchObservations>;
  /** A batch (`batch_not_found` when there is none, or it was closed: a closed batch is forgotten). */
  getBatch(batchId: string): Promise<Batch>;
  /** Closes every open match of a batch (its token); the server then forgets the batch (its matches stay). */
  closeBatch(batchId: string, token: string): Promise<Batch>;

  // ----- policies -----
  /** Every policy the server can seat. */
  listPolicies(): Promise<Policy[]>;
  /** A policy by id or name, with its full document. */
  getPolicy(policy: string): Promise<PolicyDocument>;
  /** Stores a policy document under a new name. */
  uploadPolicy(name: string, document: JsonObject, options?: { adminToken?: string }): Promise<Policy>;

  // ----- trainings -----
  /**
   * Queues a training job: a defender and an invader learner learning against each other.
   * The reply's `owner_token` (given only here) cancels the job; this client remembers it.
   */
  startTraining(options: StartTrainingOptions): Promise<StartedTraining>;
  /** A training job. */
  getTraining(trainingId: string): Promise<Training>;
  /** Every training job, oldest first. */
  listTrainings(): Promise<Training[]>;
  /**
   * Follows a job: yields it now, then after every progress update; the last one yielded
   * is final: finished, failed, interrupted or cancelled (REST: Server-Sent Events; gRPC:
   * WatchTraining).
   */
  watchTraining(trainingId: string, options?: WatchOptions): AsyncIterable<Training>;
  /** Follows a job to its end and returns its final state. */
  waitTraining(trainingId: string, options?: WaitOptions): Promise<Training>;
  /**
   * Cancels a queued or running job, for its owner or the operator: the owner token sent
   * is `ownerToken`, else the one this client got when it started the job (none for
   * another client's job: `missing_token`, 401); `adminToken` is the operator's. Answers
   * at once: a running job is `cancelling` (then `cancelled` within about a second, with
   * no policy stored), a queued one `cancelled`, one already over as it is. A token issued
   * for something else: `wrong_token` (403); one never issued: `invalid_token` (401).
   */
  cancelTraining(trainingId: string, options?: CancelOptions): Promise<Training>;

  // ----- tournaments -----
  /**
   * Creates a tournament and starts it: learner entrants train first, then every entrant
   * meets every other one in both roles. The reply holds the remote entrants' tokens and
   * the tournament's `owner_token` (given only here), which this client remembers for
   * `cancelTournament`.
   */
  createTournament(options: CreateTournamentOptions): Promise<CreatedTournament>;
  /** A tournament with its standings (`tournament_not_found` when there is none). */
  getTournament(tournamentId: string): Promise<Tournament>;
  /** Recent tournaments, newest first (`limit`: 1 to 500, default 50). */
  listTournaments(options?: { limit?: number }): Promise<Tournament[]>;
  /**
   * Cancels a running tournament, for its owner or the operator (stored pairings stay):
   * the owner token sent is `ownerToken`, else the one this client got when it created the
   * tournament (none for another client's: `missing_token`, 401); `adminToken` is the
   * operator's. Answers at once with the tournament `cancelling`; it is `cancelled` once
   * its work has stopped, within about a second (`waitTournament` returns then). A token
   * issued for something else (another tournament's owner token, an entrant's token):
   * `wrong_token` (403); one never issued: `invalid_token` (401); over already:
   * `tournament_over` (409).
   */
  cancelTournament(tournamentId: string, options?: CancelOptions): Promise<Tournament>;
  /**
   * Follows a tournament: a `tournament` event now, `match_started` and `match_finished`
   * events as pairings start and finish, a `tournament` event after finished pairings, and
   * last a `tournament` event with a final status (REST: Server-Sent Events; gRPC:
   * WatchTournament).
   */
  watchTournament(tournamentId: string, options?: WatchOptions): AsyncIterable<TournamentEvent>;
  /** Follows a tournament to its end and returns its final state. */
  waitTournament(tournamentId: string, options?: WaitTournamentOptions): Promise<Tournament>;
  /**
   * A remote entrant's next match (REST long-poll with the entrant's token): the match
   * waiting now, or the first assigned within `waitMs`; `match` is null when none came or
   * the tournament is over. gRPC has no such call (a gRPC entrant plays over the Compete
   * stream): {@link GrpcClient.nextMatch} rejects with `unsupported`.
   */
  nextMatch(tournamentId: string, token: string, options?: NextMatchOptions): Promise<NextMatch>;
  /**
   * Plays a whole tournament as the remote entrant of `token`, `agent` choosing every
   * action, and returns a summary once the tournament is over. gRPC: over the `Compete`
   * stream; REST: the long-poll for each match, then the match endpoints.
   */
  compete(tournamentId: string, token: string, agent: CompeteAgent, options?: CompeteOptions): Promise<CompeteSummary>;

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

/** The shared body of `waitTournament`: follows the tournament and returns its final state. */
export async function waitTournament(
  client: TerritoryClient,
  tournamentId: string,
  options: WaitTournamentOptions = {},
): Promise<Tournament> {
  const signals: AbortSignal[] = [];
  if (options.signal) signals.push(options.signal);
  if (options.timeoutMs !== undefined) signals.push(AbortSignal.timeout(options.timeoutMs));
  const signal = signals.length === 0 ? undefined : AbortSignal.any(signals);
  let last: Tournament | undefined;
  try {
    for await (const event of client.watchTournament(tournamentId, signal ? { signal } : {})) {
      if (event.type !== "tournament") continue;
      last = event.tournament;
      if (isTournamentOver(last)) return last;
    }
  } catch (e) {
    const timedOut = options.timeoutMs !== undefined && !options.signal?.aborted && signal?.aborted;
    if (!timedOut) throw e;
  }
  if (last === undefined || !isTournamentOver(last)) {
    last = await client.getTournament(tournamentId);
    if (isTournamentOver(last)) return last;
  }
  const when =
    options.timeoutMs !== undefined && signal?.aborted
      ? `after ${options.timeoutMs} ms`
      : "when its event stream ended";
  throw new TerritoryError("tournament_timeout", `tournament ${tournamentId} is ${last.status} ${when}`, {
    transport: client.transport,
  });
}

/** The kind of an entrant argument, or the reason it has none (the server's wording). */
export function entrantKindOf(
  e: EntrantArg,
): { policy: string } | { policies: { defender: string; invader: string } } | { learner: LearnerEntrantArg } | { remote: true } | string {
  const kinds: string[] = [];
  if (e.policy !== undefined) kinds.push("policy");
  if (e.defender !== undefined || e.invader !== undefined) kinds.push("policies");
  if (e.learner !== undefined) kinds.push("learner");
  if (e.remote === true) kinds.push("remote");
  const oneOf =
    'an entrant has exactly one of "policy", "defender" with "invader", "learner", "remote": true';
  if (kinds.length !== 1) return oneOf;
  switch (kinds[0]) {
    case "policy":
      return { policy: e.policy as string };
    case "policies":
      if (e.defender === undefined || e.invader === undefined) return oneOf;
      return { policies: { defender: e.defender, invader: e.invader } };
    case "learner":
      return { learner: e.learner as LearnerEntrantArg };
    default:
      return { remote: true };
  }
}
