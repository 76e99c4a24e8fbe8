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

/** The state of a training job. */
export type TrainingStatus = "queued" | "running" | "finished" | "failed" | "interrupted";

/** Training statuses after which a job does not change. */
export const FINAL_TRAINING_STATUSES: ReadonlySet<TrainingStatus> = new Set([
  "finished",
  "failed",
  "interrupted",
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
  /** The seed of the server's draws (starts, server policies). */
  seed: number;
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

/** Whether a training job will not change any more (finished, failed or interrupted). */
export function isFinal(training: Pick<Training, "status">): boolean {
  return FINAL_TRAINING_STATUSES.has(training.status);
}
