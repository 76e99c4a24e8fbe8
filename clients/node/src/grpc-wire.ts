/**
 * The gRPC wire of both {@link GrpcClient} and {@link PlaySession}: call metadata, the
 * action enum, errors from a status, and proto messages (as proto-loader turns them into
 * objects) converted to the shared types of `types.ts`.
 */

import * as grpc from "@grpc/grpc-js";

import { grpcAddress, isRefused, notGrpcError, refusedAdvice } from "./address.js";
import { unknownAction } from "./args.js";
import { OWNER_GRPC_KEY } from "./redirect.js";
import {
  type CreateBatchOptions,
  type EntrantArg,
  type GameArg,
  type LearnerArg,
  batchOpponents,
  entrantKindOf,
} from "./client.js";
import { TerritoryError, type Transport, parseRetryAfter } from "./errors.js";
import { position } from "./policy.js";
import type {
  Action,
  Batch,
  BatchEntry,
  BatchObservations,
  Cell,
  CreatedMatch,
  Episode,
  GameSpec,
  JsonObject,
  Match,
  MatchStatus,
  Observation,
  Outcome,
  OutcomeKind,
  Policy,
  Preset,
  Replay,
  Role,
  SeatInfo,
  Solution,
  Standing,
  StepResult,
  Tournament,
  TournamentEvent,
  TournamentStatus,
  PairingEvent,
  RecordMode,
  Training,
} from "./types.js";

// A message as proto-loader turns it into an object; checked by the conversions below.
export type Wire = any; // eslint-disable-line @typescript-eslint/no-explicit-any

/** Credentials of one call. */
export interface Auth {
  token?: string | undefined;
  adminToken?: string | undefined;
}

// ----- requests -----

/** The call metadata of a seat token or an admin token. */
export function metadata(auth: Auth): grpc.Metadata {
  const m = new grpc.Metadata();
  if (auth.token !== undefined) m.set("authorization", `Bearer ${auth.token}`);
  if (auth.adminToken !== undefined) m.set("x-admin-token", auth.adminToken);
  return m;
}

export function selector(game: GameArg): Record<string, string> {
  return typeof game === "string" ? { preset: game } : { game_json: JSON.stringify(game.game) };
}

/**
 * The `Action` enum name of an action word. Anything else is refused here as
 * `unknown_action` (INVALID_ARGUMENT), with the words REST uses: the proto has no value
 * for a word that is no action, and a number is no action name (see `unknownAction`).
 */
export function actionValue(action: unknown, transport: Transport = "grpc"): string {
  if (typeof action !== "string" || !["up", "down", "left", "right", "stay"].includes(action)) {
    throw unknownAction(action, transport);
  }
  return `ACTION_${action.toUpperCase()}`;
}

/**
 * A learner as the proto carries it. The string form `ALGO:key=value,...` is split here
 * the way the server splits it for REST (each value JSON if it parses, else a string).
 */
export function learner(l: LearnerArg, role: string): { algorithm: string; params_json: string } {
  if (typeof l !== "string") return { algorithm: l.algorithm, params_json: JSON.stringify(l.params ?? {}) };
  const colon = l.indexOf(":");
  const algorithm = colon < 0 ? l : l.slice(0, colon);
  const params: JsonObject = {};
  for (const pair of (colon < 0 ? "" : l.slice(colon + 1)).split(",").filter((p) => p !== "")) {
    const eq = pair.indexOf("=");
    if (eq < 0) {
      throw new TerritoryError("invalid_learner", `${role}: expected key=value, got ${JSON.stringify(pair)}`, {
        transport: "grpc",
      });
    }
    const value = pair.slice(eq + 1);
    let parsed: JsonObject[string];
    try {
      parsed = JSON.parse(value);
    } catch {
      parsed = value;
    }
    params[pair.slice(0, eq).trim()] = parsed;
  }
  return { algorithm, params_json: JSON.stringify(params) };
}

// ----- errors -----

/** Whether `e` looks like a grpc-js status error. */
export function isServiceError(e: unknown): e is grpc.ServiceError {
  return typeof e === "object" && e !== null && typeof (e as { code?: unknown }).code === "number" && "details" in e;
}

/**
 * The error of a failed call. The server's status message is `code: message` and the
 * code is also in the `x-error-code` metadata; a status without either (the transport's
 * own, e.g. UNAVAILABLE when nothing listens) gets the lowercase status name as its code.
 * A limit's `retry-after` metadata (whole seconds) becomes `retryAfterMs`.
 */
export function grpcError(err: grpc.ServiceError, transport: Transport): TerritoryError {
  const details = err.details ?? "";
  const text = (v: grpc.MetadataValue | undefined) => (v === undefined ? undefined : v.toString());
  const fromMetadata = err.metadata?.get("x-error-code")?.[0];
  const retryAfterMs = parseRetryAfter(text(err.metadata?.get("retry-after")?.[0]));
  let code = typeof fromMetadata === "string" ? fromMetadata : fromMetadata?.toString();
  if (code === undefined && err.code === grpc.status.CANCELLED && details === "Timeout expired") {
    // The call's deadline, seen first by the server (its timeout layer cancels the call):
    // the same fault as the client seeing it first.
    return new TerritoryError("deadline_exceeded", "the call's deadline passed (the server cancelled it: Timeout expired)", {
      grpcCode: grpc.status.DEADLINE_EXCEEDED,
      transport,
      cause: err,
    });
  }
  let message = details;
  if (code !== undefined && details.startsWith(`${code}: `)) {
    message = details.slice(code.length + 2);
  } else if (code === undefined) {
    const m = /^([a-z][a-z0-9_]*): ([\s\S]*)$/.exec(details);
    if (m) {
      code = m[1] as string;
      message = m[2] as string;
    } else {
      code = (grpc.status[err.code] ?? "unknown").toLowerCase();
      // grpc-js ends its connection errors with an empty "Resolution note: ".
      message = message.replace(/\.?\s*Resolution note:\s*$/, "");
      if (err.code === grpc.status.UNAVAILABLE && isRefused(message)) message += refusedAdvice("grpc");
    }
  }
  return new TerritoryError(code, message, { grpcCode: err.code, transport, retryAfterMs, cause: err });
}

/**
 * The owner's gRPC address (`host:port`) that a redirecting status names: UNAVAILABLE
 * with `x-territory-owner-grpc` trailing metadata (the status a replica answers for a
 * match, batch or tournament another replica owns). Undefined for any other error, or
 * an address that is not `host:port`. Takes the grpc-js error or the {@link TerritoryError}
 * made of it.
 */
export function ownerOf(e: unknown): string | undefined {
  const err = e instanceof TerritoryError ? e.cause : e;
  if (!isServiceError(err) || err.code !== grpc.status.UNAVAILABLE) return undefined;
  const value = err.metadata?.get(OWNER_GRPC_KEY)?.[0];
  if (value === undefined || value.toString().trim() === "") return undefined;
  try {
    return grpcAddress(value.toString());
  } catch {
    return undefined;
  }
}

/**
 * `wrong_port` for a call that the server at `target` answered as plain HTTP (grpc-js
 * reports a non-200 HTTP status as UNIMPLEMENTED, "Received HTTP status code 404"): the
 * REST port, most likely. Any other error is returned as it is.
 */
export function portHint(e: unknown, target: string): unknown {
  if (!(e instanceof TerritoryError) || e.grpcCode !== grpc.status.UNIMPLEMENTED) return e;
  const m = /Received HTTP status code (\d{3})/.exec(e.message);
  return m ? notGrpcError(target, m[1], e.transport) : e;
}

// ----- conversions from the proto messages -----

/** The lowercase word of an enum value name, e.g. `ACTION_UP` -> `up` (null for UNSPECIFIED). */
export function word(value: unknown, prefix: string): string | null {
  const name = String(value);
  if (name === `${prefix}_UNSPECIFIED` || name === "0") return null;
  return name.startsWith(`${prefix}_`) ? name.slice(prefix.length + 1).toLowerCase() : name.toLowerCase();
}

const role = (v: unknown) => word(v, "ROLE") as Role;
const action = (v: unknown) => word(v, "ACTION") as Action;
const matchStatus = (v: unknown) => word(v, "MATCH_STATUS") as MatchStatus;

export function parseJson(text: string, field: string): unknown {
  try {
    return JSON.parse(text);
  } catch (e) {
    throw new TerritoryError("protocol_error", `\`${field}\` is not JSON: ${String(text).slice(0, 200)}`, {
      transport: "grpc",
      cause: e,
    });
  }
}

const spec = (text: string) => parseJson(text, "game_json") as GameSpec;

/** An optional scalar: null when unset. */
function opt<T>(value: T | undefined | null): T | null {
  return value === undefined ? null : value;
}

function cell(c: Wire): Cell {
  return { x: c?.x ?? 0, y: c?.y ?? 0 };
}

export function preset(p: Wire): Preset {
  return { name: p.name, game: spec(p.game_json) };
}

function startPolicy(p: Wire): Partial<Record<Action, number>> | null {
  if (!p) return null;
  const out: Partial<Record<Action, number>> = {};
  for (const a of p.actions as Wire[]) out[action(a.action)] = a.probability;
  return out;
}

export function solution(s: Wire): Solution {
  return {
    game_name: s.game_name,
    game: spec(s.game_json),
    value: s.value,
    invader_value: s.invader_value,
    defender_policy: startPolicy(s.defender_policy),
    invader_policy: startPolicy(s.invader_policy),
    states: s.states,
    sweeps: s.sweeps,
    tolerance: s.tolerance,
  };
}

/** An `Observation` message as the shared type. */
export function observation(o: Wire): Observation {
  return {
    role: role(o.role),
    episode: o.episode,
    step: o.step,
    invader: cell(o.invader),
    defender: cell(o.defender),
    territory: cell(o.territory),
    state_id: o.state_id,
    legal_actions: (o.legal_actions as Wire[]).map(action),
    done: o.done,
  };
}

function outcome(o: Wire): Outcome | null {
  if (!o) return null;
  return { kind: word(o.kind, "OUTCOME_KIND") as Outcome["kind"], distance: o.distance };
}

/** A `StepResult` message as the shared type. */
export function stepResult(s: Wire): StepResult {
  return {
    observation: observation(s.observation),
    reward: s.reward + 0,
    done: s.done,
    outcome: outcome(s.outcome),
    actions: { invader: action(s.actions?.invader), defender: action(s.actions?.defender) },
    timeouts: (s.timeouts as Wire[]).map(role),
    match_status: matchStatus(s.match_status),
  };
}

export function createdMatch(c: Wire): CreatedMatch {
  const tokens: Partial<Record<Role, string>> = {};
  for (const t of c.seats as Wire[]) tokens[role(t.role)] = t.token;
  const observations: Partial<Record<Role, Observation>> = {};
  for (const o of c.observations as Wire[]) {
    const obs = observation(o);
    observations[obs.role] = obs;
  }
  const first = observation(c.observation);
  return { id: c.id, tokens, token: tokens[first.role] ?? "", observation: first, observations };
}

function seatInfo(s: Wire): SeatInfo {
  return {
    role: role(s.role),
    kind: word(s.kind, "KIND") as SeatInfo["kind"],
    policy: opt(s.policy),
    policy_id: opt(s.policy_id),
    timeouts: s.timeouts,
    consecutive_timeouts: s.consecutive_timeouts,
    forfeited: s.forfeited,
  };
}

/** A `Match` message as the shared type. */
export function match(m: Wire): Match {
  const seats = {} as Record<Role, SeatInfo>;
  for (const s of m.seats as Wire[]) {
    const info = seatInfo(s);
    seats[info.role] = info;
  }
  const score = m.score ?? {};
  return {
    id: m.id,
    status: matchStatus(m.status),
    game_name: m.game_name,
    game: spec(m.game_json),
    seats,
    seed: m.seed,
    reproducible: m.reproducible === true,
    draw_secret: opt(m.draw_secret),
    move_deadline_ms: m.move_deadline_ms,
    episode: m.episode,
    step: m.step,
    invader: cell(m.invader),
    defender: cell(m.defender),
    done: m.done,
    score: {
      episodes: score.episodes ?? 0,
      captures: score.captures ?? 0,
      invasions: score.invasions ?? 0,
      truncations: score.truncations ?? 0,
      abandoned: score.abandoned ?? 0,
      total_distance: score.total_distance ?? 0,
      mean_distance: opt(score.mean_distance),
    },
    forfeited_by: m.forfeited_by === undefined || m.forfeited_by === null ? null : role(m.forfeited_by),
    created_at_ms: m.created_at_ms,
    updated_at_ms: m.updated_at_ms,
  };
}

function episode(e: Wire): Episode {
  return {
    number: e.number,
    invader_start: cell(e.invader_start),
    defender_start: cell(e.defender_start),
    moves: (e.moves as Wire[]).map((m) => ({
      invader: action(m.invader),
      defender: action(m.defender),
      timeouts: (m.timeouts as Wire[]).map(role),
    })),
    outcome: word(e.outcome, "OUTCOME_KIND") as Episode["outcome"],
    distance: opt(e.distance),
  };
}

export function replay(r: Wire): Replay {
  return { id: r.id, game: spec(r.game_json), episodes: (r.episodes as Wire[]).map(episode) };
}

export function policy(p: Wire): Policy {
  return {
    id: p.id,
    name: p.name,
    game: p.game,
    role: role(p.role),
    algorithm: p.algorithm,
    reference: p.reference,
    exploitability: opt(p.exploitability),
    hash: p.hash,
    iterations: p.iterations,
    seed: p.seed,
    parameters: (p.params_json ? parseJson(p.params_json, "params_json") : {}) as JsonObject,
    created_at_ms: p.created_at_ms,
  };
}

function learnerView(l: Wire): { algorithm: string; params: JsonObject } {
  return {
    algorithm: l?.algorithm ?? "",
    params: (l?.params_json ? parseJson(l.params_json, "params_json") : {}) as JsonObject,
  };
}

export function training(t: Wire): Training {
  return {
    id: t.id,
    status: word(t.status, "TRAINING_STATUS") as Training["status"],
    game: t.game,
    defender: learnerView(t.defender),
    invader: learnerView(t.invader),
    iterations: t.iterations,
    seed: t.seed,
    done: t.done,
    curve: (t.curve as Wire[]).map((c) => ({
      iteration: c.iteration,
      mean_distance: c.mean_distance,
      capture_rate: c.capture_rate,
      invasion_rate: c.invasion_rate,
      truncation_rate: c.truncation_rate,
      defender_start: [...c.defender_start],
      invader_start: [...c.invader_start],
    })),
    defender_policy: opt(t.defender_policy),
    invader_policy: opt(t.invader_policy),
    error: opt(t.error),
    created_at_ms: t.created_at_ms,
    updated_at_ms: t.updated_at_ms,
  };
}

// ----- batches -----

/** The `RecordMode` enum name of a record word (unknown words are refused, as REST does). */
function recordValue(record: RecordMode): string {
  if (!["full", "summary", "none"].includes(record)) {
    throw invalid("invalid_request", `record is full, summary or none, got ${JSON.stringify(record)}`);
  }
  return `RECORD_MODE_${record.toUpperCase()}`;
}

/**
 * A `CreateBatchRequest` message. A request the proto cannot carry as the REST API takes
 * it (both `opponent` and `opponents`, or neither; both `preset` and `game`) is refused
 * here with the REST API's code.
 */
export function createBatchRequest(options: CreateBatchOptions): Record<string, unknown> {
  if (options.preset !== undefined && options.game !== undefined) {
    throw invalid("invalid_request", 'give either "preset" or "game", not both');
  }
  const presetName = options.game === undefined ? (options.preset ?? "paper-6x6") : options.preset;
  const opponents = batchOpponents(options, presetName);
  if (typeof opponents === "string") throw invalid("invalid_request", opponents);
  if (options.role !== "invader" && options.role !== "defender") {
    throw invalid("invalid_request", `role is invader or defender, got ${JSON.stringify(options.role)}`);
  }
  const request: Record<string, unknown> = {
    game: options.game !== undefined ? { game_json: JSON.stringify(options.game) } : { preset: presetName },
    role: `ROLE_${options.role.toUpperCase()}`,
    opponents,
    num_matches: options.numMatches,
  };
  if (options.seed !== undefined) request["seed"] = options.seed;
  if (options.record !== undefined) request["record"] = recordValue(options.record);
  if (options.reproducible) request["reproducible"] = true;
  return request;
}

/** A `Batch` message as the shared type. */
export function batch(b: Wire): Batch {
  return {
    id: b.id,
    role: role(b.role),
    game_name: b.game_name,
    game: spec(b.game_json),
    match_ids: [...b.match_ids],
    opponents: [...b.opponents],
    // UNSPECIFIED is the server's default.
    record: (word(b.record, "RECORD_MODE") ?? "summary") as RecordMode,
    seed: b.seed,
    reproducible: b.reproducible === true,
    actions: (b.actions as Wire[]).map(action),
    opponent_actions: (b.opponent_actions as Wire[]).map(action),
    open_matches: b.open_matches,
    steps: b.steps,
    created_at_ms: b.created_at_ms,
  };
}

/**
 * A `BatchObservations` message as the shared type; the cells (which the message does not
 * carry) are computed from the state ids and the batch's grid.
 */
export function batchObservations(o: Wire, game: GameSpec): BatchObservations {
  const states = [...(o.state_id as number[])];
  const cells = states.map((s) => position(game, s));
  return {
    entry: (o.entry as Wire[]).map((e) => word(e, "BATCH_ENTRY") as BatchEntry),
    state_id: states,
    episode: [...o.episode],
    step: [...o.step],
    reward: (o.reward as number[]).map((r) => r + 0),
    terminated: [...o.terminated],
    truncated: [...o.truncated],
    outcome: (o.outcome as Wire[]).map((k) => word(k, "OUTCOME_KIND") as OutcomeKind | null),
    distance: [...o.distance],
    opponent_action: [...o.opponent_action],
    invader: cells.map(([i]) => i),
    defender: cells.map(([, d]) => d),
    errors: ((o.errors ?? []) as Wire[]).map((e) => ({ index: e.index, code: e.code, message: e.message })),
  };
}

// ----- tournaments -----

/** The error of a request the proto cannot carry as the REST API would take it. */
export function invalid(code: string, message: string): TerritoryError {
  return new TerritoryError(code, message, { grpcCode: 3, transport: "grpc" });
}

/** A `TournamentEntrant` message; refuses an entrant without exactly one kind, as REST does. */
export function entrant(e: EntrantArg): Record<string, unknown> {
  const kind = entrantKindOf(e);
  if (typeof kind === "string") throw invalid("invalid_entrant", `entrant ${JSON.stringify(e.name)}: ${kind}`);
  if ("policy" in kind) return { name: e.name, policy: kind.policy };
  if ("policies" in kind) return { name: e.name, policies: kind.policies };
  if ("remote" in kind) return { name: e.name, remote: {} };
  const l = kind.learner;
  // The proto reads 0 as "the default"; REST refuses it, and so does this client.
  if (l.iterations !== undefined && l.iterations < 1) {
    throw invalid(
      "invalid_iterations",
      `entrant ${JSON.stringify(e.name)}: iterations must be at least 1, got ${l.iterations}`,
    );
  }
  const parsed = learner(l.algorithm, `entrant ${JSON.stringify(e.name)}: learner`);
  const params = { ...(JSON.parse(parsed.params_json) as JsonObject), ...(l.params ?? {}) };
  const out: Record<string, unknown> = {
    learner: { algorithm: parsed.algorithm, params_json: JSON.stringify(params) },
    iterations: l.iterations ?? 0,
  };
  const o = l.opponent;
  if (typeof o === "string") {
    if (o !== "self") out["opponent"] = { defender: o, invader: o };
  } else if (o !== undefined) {
    out["opponent"] = { defender: o.defender, invader: o.invader };
  }
  return { name: e.name, learner: out };
}

function standingRow(s: Wire): Standing {
  const low = opt<number>(s.ci95_low);
  const high = opt<number>(s.ci95_high);
  return {
    name: s.name,
    episodes: s.episodes,
    mean_distance: opt(s.mean_distance),
    ci95: low === null || high === null ? null : [low, high],
    capture_rate: opt(s.capture_rate),
    invasion_rate: opt(s.invasion_rate),
    truncation_rate: opt(s.truncation_rate),
    timeouts: s.timeouts,
    forfeits: s.forfeits,
    rating: opt(s.rating),
    rating_se: opt(s.rating_se),
    exploitability: opt(s.exploitability),
  };
}

/**
 * The status of a message that carries `status_enum` beside the deprecated `status` word
 * (`Tournament`, `CreateTournamentResponse`, `CompeteTournamentEnded`): the enum, or the
 * word where the enum is unset (a server older than the enum).
 */
export function tournamentStatus(m: Wire): TournamentStatus {
  return (word(m.status_enum ?? 0, "TOURNAMENT_STATUS") ?? m.status) as TournamentStatus;
}

/** A `Tournament` message as the shared type. */
export function tournament(t: Wire): Tournament {
  const rows = t.pairwise as Wire[];
  return {
    id: t.id,
    status: tournamentStatus(t),
    game_name: t.game_name,
    game: spec(t.game_json),
    episodes: t.episodes,
    seed: t.seed,
    move_deadline_ms: t.move_deadline_ms,
    grace_ms: t.grace_ms,
    progress: { done: t.done, total: t.total, failed: t.failed ?? 0 },
    nash_distance: opt(t.nash_distance),
    entrants: (t.entrants as Wire[]).map((e) => ({
      name: e.name,
      kind: e.kind,
      defender: opt(e.defender_policy),
      invader: opt(e.invader_policy),
      connected: opt(e.connected),
      exploitability: { defender: opt(e.defender_exploitability), invader: opt(e.invader_exploitability) },
    })),
    standings: {
      defender: (t.defender_standings as Wire[]).map(standingRow),
      invader: (t.invader_standings as Wire[]).map(standingRow),
    },
    pairwise: {
      entrants: rows.map((r) => r.defender as string),
      mean_distance: rows.map((r) => (r.mean_distance as Wire[]).map((c) => opt<number>(c.value))),
    },
    error: opt(t.error),
    created_at_ms: t.created_at_ms,
    updated_at_ms: t.updated_at_ms,
  };
}

/** A `PairingEvent` message; `finished` says whether it carries a result. */
export function pairingEvent(p: Wire, finished: boolean): PairingEvent {
  return {
    tournament_id: p.tournament_id,
    pairing: p.pairing,
    defender: p.defender,
    invader: p.invader,
    match_id: opt(p.match_id),
    result: finished
      ? {
          episodes: p.episodes,
          mean_distance: opt(p.mean_distance),
          forfeited_by: word(p.forfeited_by, "ROLE") as Role | null,
          error: opt(p.error),
        }
      : null,
  };
}

/** A `WatchTournamentResponse` as the shared event type. */
export function tournamentEvent(m: Wire): TournamentEvent {
  switch (m.event) {
    case "tournament":
      return { type: "tournament", tournament: tournament(m.tournament) };
    case "match_started":
      return { type: "match_started", pairing: pairingEvent(m.match_started, false) };
    case "match_finished":
      return { type: "match_finished", pairing: pairingEvent(m.match_finished, true) };
    default:
      throw new TerritoryError("protocol_error", `an unknown tournament event \`${m.event}\``, { transport: "grpc" });
  }
}
