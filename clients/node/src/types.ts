/**
 * The typed results of both clients.
 *
 * Every call of {@link RestClient} and {@link GrpcClient} returns these shapes, built the
 * same way from either transport: enums are the lowercase words the REST API uses
 * (`"invader"`, `"right"`, `"capture"`, `"open"`), cells are `{x, y}` objects, game specs
 * and policy documents are the server's plain JSON documents, and a value the server
 * leaves out is `null`.
 *
 * 64-bit integers (seeds, iteration counts, totals, timestamps) are JavaScript numbers
 * over both transports: exact up to 2^53, rounded above (a seed the server draws itself
 * may be larger; pass your own seed to keep it exact).
 */

/** A move. Moving off the grid leaves the player where it is. */
export type Action = "up" | "down" | "left" | "right" | "stay";

/** Every action the server knows, in the order of the protobuf enum. */
export const ACTIONS: readonly Action[] = ["up", "down", "left", "right", "stay"];

/** A player. */
export type Role = "invader" | "defender";

/** The two seats, invader first. */
export const ROLES: readonly Role[] = ["invader", "defender"];

/** How a move ended an episode. */
export type OutcomeKind = "capture" | "invasion" | "truncated";

/** How a replayed episode ended (`abandoned`: left by a reset, a close or an expiry). */
export type EpisodeOutcome = OutcomeKind | "abandoned";

/** The state of a match. */
export type MatchStatus =
  | "open"
  | "finished"
  | "closed"
  | "abandoned"
  | "interrupted"
  | "forfeited";

/**
 * The state of a training job: `cancelling` is a running job its owner or the operator
 * cancelled, until its worker stops (then `cancelled`: it stored no policy).
 */
export type TrainingStatus =
  | "queued"
  | "running"
  | "finished"
  | "failed"
  | "interrupted"
  | "cancelling"
  | "cancelled";

/** Training statuses after which a job does not change (not `queued`, `running`, `cancelling`). */
export const FINAL_TRAINING_STATUSES: ReadonlySet<TrainingStatus> = new Set([
  "finished",
  "failed",
  "interrupted",
  "cancelled",
]);

/** A cell: `x` is the column (0 = left), `y` the row (0 = top). */
export interface Cell {
  x: number;
  y: number;
}

/** A JSON value. */
export type Json = null | boolean | number | string | Json[] | { [key: string]: Json };

/** A JSON object. */
export type JsonObject = { [key: string]: Json };

/**
 * A game spec (GAME.md), as the server writes it. Requests may leave out everything but
 * the grid, the territory and the two starts.
 */
export interface GameSpec {
  width: number;
  height: number;
  /** `[x, y]`. */
  territory: [number, number];
  /** `[x, y]` or `"random"`. */
  invader_start: [number, number] | "random";
  /** `[x, y]` or `"random"`. */
  defender_start: [number, number] | "random";
  capture?: "neighbourhood" | "same_cell";
  invader_actions?: Action[];
  defender_actions?: Action[];
  invasion_reward?: number;
  discount?: number;
  max_steps?: number;
  [key: string]: Json | undefined;
}

/** What one seat sees. */
export interface Observation {
  role: Role;
  /** Episode number, from 1. */
  episode: number;
  /** Moves played in this episode. */
  step: number;
  invader: Cell;
  defender: Cell;
  territory: Cell;
  /** Dense id of the position: invader_cell * cells + defender_cell, a cell being y * width + x. */
  state_id: number;
  /** The actions this seat may send. */
  legal_actions: Action[];
  /** Whether the episode is over (reset for the next one). */
  done: boolean;
}

/** How an episode ended, and the Manhattan distance from the invader to the territory then. */
export interface Outcome {
  kind: OutcomeKind;
  distance: number;
}

/** Both actions of a joint move. */
export interface JointActions {
  invader: Action;
  defender: Action;
}

/** The result of one seat's step. */
export interface StepResult {
  /** The seat's observation after the move. */
  observation: Observation;
  /** The seat's reward for the move. */
  reward: number;
  /** Whether the move ended the episode. */
  done: boolean;
  /** How the episode ended (null while it goes on). */
  outcome: Outcome | null;
  actions: JointActions;
  /** Seats whose action was missing at the deadline (their default action was played). */
  timeouts: Role[];
  /** `open`, or `forfeited` when a seat lost the match by timeouts. */
  match_status: MatchStatus;
}

/** A new match: its id, one token per remote seat and their first observations. */
export interface CreatedMatch {
  id: string;
  /** Role -> seat token (sent as `authorization: Bearer <token>`). */
  tokens: Partial<Record<Role, string>>;
  /** The token of the first remote seat (the invader's when both are remote). */
  token: string;
  /** The first observation of the first remote seat. */
  observation: Observation;
  /** Role -> first observation, for every remote seat. */
  observations: Partial<Record<Role, Observation>>;
}

/** A seat as anyone may see it. */
export interface SeatInfo {
  role: Role;
  /** `remote` or `policy`. */
  kind: "remote" | "policy";
  /** The policy's name, for a policy seat. */
  policy: string | null;
  /** The policy's id, for a policy seat. */
  policy_id: string | null;
  /** Moves this seat missed (default action played). */
  timeouts: number;
  /** Moves missed in a row now. */
  consecutive_timeouts: number;
  /** Whether this seat lost the match by timeouts. */
  forfeited: boolean;
}

/** The running score of a match. */
export interface Score {
  /** Finished episodes (capture, invasion, truncated). */
  episodes: number;
  captures: number;
  invasions: number;
  truncations: number;
  /** Episodes left unfinished (reset, close, expiry). */
  abandoned: number;
  /** Sum of the terminal distances of the finished episodes. */
  total_distance: number;
  /** Mean terminal distance of the finished episodes (null before the first). */
  mean_distance: number | null;
}

/** A match as anyone may see it. */
export interface Match {
  id: string;
  status: MatchStatus;
  /** The preset name, or `custom`. */
  game_name: string;
  game: GameSpec;
  /** Role -> seat. */
  seats: Record<Role, SeatInfo>;
  /**
   * The public seed: it fixes every episode's start. It reproduces the server seats' moves
   * only when `reproducible`.
   */
  seed: number;
  /**
   * Whether the server seats' moves draw from the seed too (asked for at creation with
   * `reproducible: true`; such a match is never rated). Otherwise they draw from ChaCha20
   * keyed by a 256-bit secret of the match.
   */
  reproducible: boolean;
  /**
   * The hex key of the server seats' ChaCha20 draws: null while a match that is not
   * reproducible is open, revealed once it is over (so that it can be replayed exactly);
   * always set for a reproducible match (its key derives from the seed).
   */
  draw_secret: string | null;
  move_deadline_ms: number;
  /** Current episode number. */
  episode: number;
  /** Moves in the current episode. */
  step: number;
  invader: Cell;
  defender: Cell;
  /** Whether the current episode is over. */
  done: boolean;
  score: Score;
  /** The seat that forfeited, if any. */
  forfeited_by: Role | null;
  created_at_ms: number;
  updated_at_ms: number;
}

/** One joint move of a replay. */
export interface Move {
  invader: Action;
  defender: Action;
  /** Seats whose default action was played because they missed the deadline. */
  timeouts: Role[];
}

/** One episode of a replay. */
export interface Episode {
  /** Episode number, from 1. */
  number: number;
  invader_start: Cell;
  defender_start: Cell;
  /** The joint moves in order. */
  moves: Move[];
  /** How it ended; null while it is being played. */
  outcome: EpisodeOutcome | null;
  /** Terminal distance, for a finished episode. */
  distance: number | null;
}

/** Every episode of a match with its joint moves: enough to replay it exactly. */
export interface Replay {
  id: string;
  game: GameSpec;
  /** Finished episodes first, the current one last when it has moves. */
  episodes: Episode[];
}

/** A stored policy's description. */
export interface Policy {
  /** Stable id, e.g. `pol_0123456789abcdef`. */
  id: string;
  /** Unique name, e.g. `paper-6x6/defender/minimax-q`. */
  name: string;
  /** The preset it plays, or `custom`. */
  game: string;
  role: Role;
  /** The algorithm that made it, e.g. `minimax-q`. */
  algorithm: string;
  /** Whether the server built it at first start. */
  reference: boolean;
  /** How much a best responder gains against it over the game value (null when unknown). */
  exploitability: number | null;
  /** Content hash. */
  hash: string;
  iterations: number;
  seed: number;
  /** Learner parameters. */
  parameters: JsonObject;
  created_at_ms: number;
}

/** A policy and its full document (format `territory-policy/v1`). */
export interface PolicyDocument {
  policy: Policy;
  document: JsonObject;
}

/** A preset game and its full spec. */
export interface Preset {
  name: string;
  game: GameSpec;
}

/** The exact (Shapley) solution of a game. */
export interface Solution {
  /** The preset name, or `custom`. */
  game_name: string;
  game: GameSpec;
  /** The defender's discounted value at the start. */
  value: number;
  /** The invader's value (the negation). */
  invader_value: number;
  /** Action -> probability at the start (null when the start is random). */
  defender_policy: Partial<Record<Action, number>> | null;
  invader_policy: Partial<Record<Action, number>> | null;
  /** Live states. */
  states: number;
  /** Shapley sweeps. */
  sweeps: number;
  /** The guaranteed error bound on every value. */
  tolerance: number;
}

/** A learner of a training job: an algorithm and the parameters that differ from its defaults. */
export interface Learner {
  /** minimax-q, wolf-phc, phc, q-learning, random, nash or fixed-0.8-right. */
  algorithm: string;
  params: JsonObject;
}

/** One test during learning. */
export interface CurvePoint {
  /** Iterations done when the test ran. */
  iteration: number;
  /** Mean terminal distance over the test episodes. */
  mean_distance: number;
  capture_rate: number;
  invasion_rate: number;
  truncation_rate: number;
  /** The defender's policy at the start state, in the game's action order (empty for a random start). */
  defender_start: number[];
  /** The invader's policy at the start state. */
  invader_start: number[];
}

/** A training job. */
export interface Training {
  id: string;
  status: TrainingStatus;
  /** The preset or `custom`. */
  game: string;
  defender: Learner;
  invader: Learner;
  /** Iterations asked for. */
  iterations: number;
  seed: number;
  /** Iterations done. */
  done: number;
  /** The learning curve so far (complete when finished). */
  curve: CurvePoint[];
  /** The trained defender policy's id (when finished). */
  defender_policy: string | null;
  /** The trained invader policy's id (when finished). */
  invader_policy: string | null;
  /** Why it failed. */
  error: string | null;
  created_at_ms: number;
  updated_at_ms: number;
}

/** A training job as `startTraining` returns it: the job and its owner token. */
export interface StartedTraining extends Training {
  /**
   * The job's owner token, given only here: it cancels the job (`cancelTraining`). The
   * client that started the job remembers it and sends it itself.
   */
  owner_token: string;
}

/** Options of `cancelTournament` and `cancelTraining`. */
export interface CancelOptions {
  /**
   * The owner token to send (as `authorization: Bearer`); without it, the one this client
   * got when it created the tournament or started the job (if it did).
   */
  ownerToken?: string;
  /** The operator's admin token (`x-admin-token`): it cancels anything. */
  adminToken?: string;
}

/**
 * Whether a training job will not change any more (finished, failed, interrupted or
 * cancelled; not while `cancelling`).
 */
export function isFinal(training: Pick<Training, "status">): boolean {
  return FINAL_TRAINING_STATUSES.has(training.status);
}

// ----- batches -----

/**
 * What a batch keeps of each finished episode of its matches: `full` (every move),
 * `summary` (the default: outcome, distance, moves, starts) or `none` (no episode rows;
 * every match's score still counts them).
 */
export type RecordMode = "full" | "summary" | "none";

/**
 * What happened to one match of a batch in one reply: `moved` (its action was played),
 * `reset` (a new episode began: after an episode that ended, on a reset, or when the batch
 * was opened; its action, if any, was ignored), `over` (the match is no longer open, e.g.
 * closed elsewhere: nothing moved, the reason is in `errors`).
 */
export type BatchEntry = "moved" | "reset" | "over";

/**
 * A batch as anyone may see it: N ordinary matches (1 to 1024) in which the agent plays
 * the same seat against server policies, stepped together. Every list is in column order:
 * entry i is match i.
 */
export interface Batch {
  id: string;
  /** The agent's seat in every match. */
  role: Role;
  /** The preset name, or `custom`. */
  game_name: string;
  game: GameSpec;
  /** Its matches, in column order (each an ordinary match: `getMatch` shows it). */
  match_ids: string[];
  /** The opponent's policy id in each match. */
  opponents: string[];
  record: RecordMode;
  /**
   * The seed of match 0: match i's starts draw from `seed + i` (wrapping at 2^64), and its
   * opponent's moves too when `reproducible`.
   */
  seed: number;
  /**
   * Whether the opponents' moves draw from the seeds too (`reproducible: true` at
   * creation; then a reset with a seed replays them as well).
   */
  reproducible: boolean;
  /** The agent's actions: an action index k of a step means `actions[k]`. */
  actions: Action[];
  /** The opponent's actions: `opponent_action` of the observations indexes these. */
  opponent_actions: Action[];
  /** Matches still open. */
  open_matches: number;
  /** Step requests played. */
  steps: number;
  created_at_ms: number;
}

/** Why one match of a batch did not move (an `over` entry). */
export interface BatchMatchError {
  /** Its column. */
  index: number;
  /** The stable error code, e.g. `match_over`. */
  code: string;
  message: string;
}

/**
 * One reply of a batch, as columns: entry i of every list is match i. After an episode
 * ended (`terminated` or `truncated`), the next step starts the match's next episode
 * (Gymnasium NEXT_STEP autoreset): that entry is `reset`, with reward 0, and its action is
 * ignored.
 */
export interface BatchObservations {
  entry: BatchEntry[];
  /** Dense id of the position: invader_cell * cells + defender_cell, a cell being y * width + x. */
  state_id: number[];
  /** Episode number, from 1. */
  episode: number[];
  /** Moves played in the episode. */
  step: number[];
  /** The agent's reward for the move (0 unless `moved`). */
  reward: number[];
  /** The move ended the episode by capture or invasion. */
  terminated: boolean[];
  /** The move ended the episode at the game's `max_steps`. */
  truncated: boolean[];
  /** How the episode ended (null unless terminated or truncated). */
  outcome: (OutcomeKind | null)[];
  /** The invader's distance to the territory at the end (0 unless terminated or truncated). */
  distance: number[];
  /** The opponent's action index for the move, into `Batch.opponent_actions` (0 unless `moved`). */
  opponent_action: number[];
  /** The invader's cell (over gRPC computed from `state_id` and the game's grid). */
  invader: Cell[];
  /** The defender's cell (over gRPC computed from `state_id` and the game's grid). */
  defender: Cell[];
  /** Why the `over` entries did not move. */
  errors: BatchMatchError[];
}

/** A new batch: the batch, its token and every match's first observation. */
export interface CreatedBatch {
  batch: Batch;
  /**
   * The batch's token: the seat token of each of its matches (sent as `authorization:
   * Bearer <token>` to step, reset or close the batch, or to close one of its matches).
   */
  token: string;
  /** Every match's first observation (entries `reset`). */
  observations: BatchObservations;
}

// ----- tournaments -----

/**
 * The state of a tournament (`pending`: training learners and computing exploitability;
 * `cancelling`: cancelled, its work stopping, within about a second, then `cancelled`).
 */
export type TournamentStatus = "pending" | "running" | "cancelling" | "finished" | "cancelled" | "failed";

/** Tournament statuses after which a tournament does not change (not `pending`, `running`, `cancelling`). */
export const FINAL_TOURNAMENT_STATUSES: ReadonlySet<TournamentStatus> = new Set(["finished", "cancelled", "failed"]);

/** Whether a tournament will not change any more (finished, cancelled or failed; not while `cancelling`). */
export function isTournamentOver(tournament: { status: string }): boolean {
  return FINAL_TOURNAMENT_STATUSES.has(tournament.status as TournamentStatus);
}

/** What an entrant is: stored policies, a learner trained before play, or a remote agent. */
export type EntrantKind = "policy" | "learner" | "remote";

/** A tournament entrant as anyone may see it. */
export interface TournamentEntrant {
  name: string;
  kind: EntrantKind;
  /** The policy it defends with (id), once known; null for a remote entrant. */
  defender: string | null;
  /** The policy it invades with (id), once known; null for a remote entrant. */
  invader: string | null;
  /** For a remote entrant: whether an agent is connected now (null for the others). */
  connected: boolean | null;
  /** Its exploitability in each role (the server's exact computation), for server-side entrants. */
  exploitability: { defender: number | null; invader: number | null };
}

/** One row of a role's standings. */
export interface Standing {
  /** The entrant. */
  name: string;
  /** Episodes played in this role. */
  episodes: number;
  /** Mean terminal distance over them (null before the first). */
  mean_distance: number | null;
  /** Its 95% confidence interval, `[low, high]` (two episodes at least). */
  ci95: [number, number] | null;
  capture_rate: number | null;
  invasion_rate: number | null;
  truncation_rate: number | null;
  /** Moves this entrant missed in this role. */
  timeouts: number;
  /** Pairings this entrant forfeited in this role. */
  forfeits: number;
  /** Its Bradley-Terry rating in this role (logits; the ratings sum to zero). */
  rating: number | null;
  /** The rating's standard error. */
  rating_se: number | null;
  /** Its exploitability in this role, when known. */
  exploitability: number | null;
}

/** Mean terminal distances by pairing: row = the defending entrant, column = the invader. */
export interface Pairwise {
  /** Entrant names in entry order (rows and columns). */
  entrants: string[];
  /** `mean_distance[d][i]`: the mean distance when entrant `d` defends against `i` (null: not played). */
  mean_distance: (number | null)[][];
}

/** A tournament with its standings. */
export interface Tournament {
  id: string;
  status: TournamentStatus;
  /** The preset name, or `custom`. */
  game_name: string;
  game: GameSpec;
  /** Episodes per pairing. */
  episodes: number;
  /** The seed every pairing's draws derive from. */
  seed: number;
  /** Per-move deadline of matches with remote entrants. */
  move_deadline_ms: number;
  /** How long a remote entrant may be away before its pairings are forfeited. */
  grace_ms: number;
  /**
   * Pairings stored and in all (every entrant meets every other one in both roles), and
   * of the stored ones those that failed (a fault of the server stopped them; they count
   * for no one).
   */
  progress: { done: number; total: number; failed: number };
  /**
   * The mean terminal distance of exact Nash play from the start: a defender's episode
   * farther than this counts as a win in the ratings (null while pending).
   */
  nash_distance: number | null;
  /** The entrants, in entry order. */
  entrants: TournamentEntrant[];
  /** Standings per role, best first (defenders: highest mean distance; invaders: lowest). */
  standings: { defender: Standing[]; invader: Standing[] };
  pairwise: Pairwise;
  /** Why it failed. */
  error: string | null;
  created_at_ms: number;
  updated_at_ms: number;
}

/** An entrant of a tournament just created. */
export interface CreatedEntrant {
  name: string;
  kind: EntrantKind;
  /** A remote entrant's token (given only here); null for the others. */
  token: string | null;
}

/** A tournament just created: its id, its owner token and the tokens of its remote entrants. */
export interface CreatedTournament {
  id: string;
  /** `pending`. */
  status: TournamentStatus;
  entrants: CreatedEntrant[];
  /** Remote entrant name -> its token. */
  tokens: Record<string, string>;
  /**
   * The tournament's owner token, given only here: it cancels the tournament
   * (`cancelTournament`). The client that created it remembers it and sends it itself.
   */
  owner_token: string;
}

/** A match a remote entrant plays in a tournament. */
export interface TournamentMatch {
  tournament_id: string;
  match_id: string;
  /** The entrant's role in the match. */
  role: Role;
  /** The other entrant. */
  opponent: string;
  /** Episodes the match lasts (the server starts each one itself). */
  episodes: number;
  move_deadline_ms: number;
  /** The pairing's number in the schedule. */
  pairing: number;
}

/** A match assigned to a remote entrant, with the seat token to play it (REST long-poll). */
export interface AssignedMatch extends TournamentMatch {
  /** The seat's token in that match. */
  token: string;
}

/** The answer to a remote entrant asking for its next match. */
export interface NextMatch {
  /** The tournament's status; when final, no match comes. */
  status: TournamentStatus;
  /** The entrant asking (the token's). */
  entrant: string;
  /** The match to play now; null when none came within the wait, or the tournament is over. */
  match: AssignedMatch | null;
}

/** What a finished pairing produced. */
export interface PairingResult {
  /** Episodes played to their end. */
  episodes: number;
  /** Their mean terminal distance (null when none was played). */
  mean_distance: number | null;
  /** The role that forfeited the pairing (timeouts, a disconnect, never connecting). */
  forfeited_by: Role | null;
  /** Why the pairing failed, when a fault of the server (not of an entrant) stopped it: it counts for no one. */
  error: string | null;
}

/** A pairing that started or finished. */
export interface PairingEvent {
  tournament_id: string;
  /** The pairing's number in the schedule. */
  pairing: number;
  /** The defending entrant. */
  defender: string;
  /** The invading entrant. */
  invader: string;
  /** The match that plays it (null for pairings played in process or forfeited unplayed). */
  match_id: string | null;
  /** For a finished pairing: what it produced; null when it has just started. */
  result: PairingResult | null;
}

/**
 * An event of a followed tournament: `tournament` (its state: first, after finished
 * pairings, and last with a final status), `match_started` (a pairing's match opened),
 * `match_finished` (a pairing was stored).
 */
export type TournamentEvent =
  | { type: "tournament"; tournament: Tournament }
  | { type: "match_started"; pairing: PairingEvent }
  | { type: "match_finished"; pairing: PairingEvent };

/** How one tournament match went for a remote entrant that {@link TerritoryClient.compete} played. */
export interface CompeteMatchResult {
  match: TournamentMatch;
  /** The match's final status: `finished` (every episode played), `forfeited`, `closed` (cancelled). */
  status: MatchStatus;
  /** Episodes played to their end. */
  episodes: number;
  /** Their mean terminal distance (null when none). */
  mean_distance: number | null;
  /** Actions the agent sent. */
  moves: number;
  /** Answers the server refused or that a deadline overtook (the agent was asked again). */
  refused: number;
  /** Moves the server played for the seat at its deadline (the seat's timeouts). */
  timeouts: number;
  /** The seat that forfeited the match, if any. */
  forfeited_by: Role | null;
  /**
   * Set when the play of the match stopped early because its replica went away (the
   * tournament's coordinator died; `status` is then `interrupted`): the error that cut
   * it. The server plays the pairing again as a new match, another result.
   */
  cut?: string;
}

/** What {@link TerritoryClient.compete} returns once the tournament is over. */
export interface CompeteSummary {
  tournament_id: string;
  /** The entrant the token belongs to. */
  entrant: string;
  /** The tournament's final status. */
  status: TournamentStatus;
  /** Every match played, in order. */
  matches: CompeteMatchResult[];
  /** Actions sent in all. */
  moves: number;
  /** Seconds from the start to the end. */
  seconds: number;
  /** The tournament at the end, with its final standings. */
  tournament: Tournament;
}
