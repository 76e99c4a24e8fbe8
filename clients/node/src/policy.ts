/**
 * Tabular agents as `territory-policy/v1` documents, the form the server stores, seats
 * and ranks (`uploadPolicy`). The Python client's `territory_client.policy` does the same.
 *
 * A document holds one role's action distribution for every *live* position of a game
 * (play goes on: the invader is not on the territory and not captured), the game's spec,
 * where the table came from, and a content hash the server checks:
 *
 * ```json
 * {"format": "territory-policy/v1", "role": "invader", "game": {...the game spec...},
 *  "algorithm": "q-learning", "parameters": {}, "iterations": 3000, "seed": 0,
 *  "actions": ["up", "down", "left", "right"],
 *  "states": [{"invader": [0, 0], "defender": [0, 5], "probs": [0, 0, 0, 1]}, ...],
 *  "hash": "sha256:..."}
 * ```
 *
 * Positions are numbered as the server's observations number them (`state_id`):
 * `(invader cell) * cells + (defender cell)`, a cell being `y * width + x` and
 * `cells = width * height`.
 */

import { createHash } from "node:crypto";

import type { Action, Cell, GameSpec, JsonObject, Role } from "./types.js";

/** The format tag of a policy document. */
export const POLICY_FORMAT = "territory-policy/v1";

const GAME_KEYS = [
  "width",
  "height",
  "territory",
  "invader_start",
  "defender_start",
  "capture",
  "invader_actions",
  "defender_actions",
  "invasion_reward",
  "discount",
  "max_steps",
] as const;
// The spec's fields that the server holds as floating-point numbers.
const FLOAT_KEYS = new Set(["invasion_reward", "discount"]);

/** A cell as `{x, y}` (observations) or `[x, y]` (documents, specs). */
export type CellArg = Cell | readonly [number, number];

/** A row of a table: one number per action of the role (in the game's order), or action -> number. */
export type PolicyRow = readonly number[] | Partial<Record<Action, number>>;

/** Rows by state id: a `Map`, an object keyed by state id, or an array indexed by it. */
export type PolicyTable =
  | ReadonlyMap<number, PolicyRow>
  | Readonly<Record<number, PolicyRow>>
  | readonly (PolicyRow | undefined | null)[];

/** One entry of a document's `states`. */
export type PolicyState = {
  invader: [number, number];
  defender: [number, number];
  probs: number[];
};

/** A `territory-policy/v1` document. */
export interface PolicyFile extends JsonObject {
  format: string;
  role: Role;
  game: JsonObject;
  algorithm: string;
  parameters: JsonObject;
  iterations: number;
  seed: number;
  actions: Action[];
  states: PolicyState[];
  hash: string;
}

/** What {@link policyDocument} builds a document from. */
export interface PolicyDocumentOptions {
  /** The game spec as the server gives it (`getPreset(name).game`, a match's `game`, `PlaySession.match.game`). */
  game: GameSpec;
  /** The seat the table plays. */
  role: Role;
  /** The action distribution per state id (a row that does not sum to 1 is scaled to; counts work too). */
  probabilities?: PolicyTable;
  /** Instead of `probabilities`: Q-values in the same shape, played greedily (ties share evenly). */
  qValues?: PolicyTable;
  /** Where the table came from (stored and shown with the policy; not part of its hash). */
  algorithm?: string;
  parameters?: JsonObject;
  iterations?: number;
  seed?: number;
}

function xy(c: CellArg): [number, number] {
  return Array.isArray(c) ? [c[0] as number, c[1] as number] : [(c as Cell).x, (c as Cell).y];
}

function spec(game: GameSpec): GameSpec {
  const missing = GAME_KEYS.filter((k) => game[k] === undefined);
  if (missing.length > 0) {
    throw new Error(
      `the game spec lacks ${missing.join(", ")}: give the spec as the server returns it (getPreset(name).game, or a match's game)`,
    );
  }
  return game;
}

/** The number of state ids of a game: `cells ** 2` (live or not). */
export function numStates(game: GameSpec): number {
  const cells = game.width * game.height;
  return cells * cells;
}

/** The dense id of a position, as in the server's observations. */
export function stateId(game: GameSpec, invader: CellArg, defender: CellArg): number {
  const cells = game.width * game.height;
  const [ix, iy] = xy(invader);
  const [dx, dy] = xy(defender);
  return (iy * game.width + ix) * cells + (dy * game.width + dx);
}

/** The invader's and the defender's cells of a state id. */
export function position(game: GameSpec, state: number): [Cell, Cell] {
  const cells = game.width * game.height;
  const i = Math.floor(state / cells);
  const d = state % cells;
  return [
    { x: i % game.width, y: Math.floor(i / game.width) },
    { x: d % game.width, y: Math.floor(d / game.width) },
  ];
}

/**
 * Whether play goes on in a position: the invader is neither on the territory nor inside
 * the defender's capture region (the 3x3 block for `neighbourhood`, the defender's cell
 * for `same_cell`).
 */
export function isLive(game: GameSpec, invader: CellArg, defender: CellArg): boolean {
  const [ix, iy] = xy(invader);
  const [dx, dy] = xy(defender);
  if (ix === game.territory[0] && iy === game.territory[1]) return false;
  if (game.capture === "neighbourhood") return Math.abs(ix - dx) > 1 || Math.abs(iy - dy) > 1;
  return ix !== dx || iy !== dy;
}

/** The state ids of the live positions, in increasing order (the document's order). */
export function liveStates(game: GameSpec): number[] {
  const out: number[] = [];
  for (let s = 0; s < numStates(game); s++) {
    const [i, d] = position(game, s);
    if (isLive(game, i, d)) out.push(s);
  }
  return out;
}

/** The greedy distribution of a row of Q-values: the best actions share the probability evenly. */
export function greedy(values: readonly number[]): number[] {
  if (values.length === 0 || !values.every(Number.isFinite)) {
    throw new Error(`a row of Q-values needs finite numbers, got ${JSON.stringify(values)}`);
  }
  const best = Math.max(...values);
  const winners = values.filter((v) => v === best).length;
  return values.map((v) => (v === best ? 1 / winners : 0));
}

function rowOf(table: PolicyTable, s: number): PolicyRow | undefined {
  if (table instanceof Map) return table.get(s);
  const row = (table as Record<number, PolicyRow | undefined | null>)[s];
  return row ?? undefined;
}

function numbers(row: PolicyRow, actions: readonly Action[], s: number): number[] {
  if (!Array.isArray(row)) {
    const named = row as Partial<Record<string, number>>;
    const unknown = Object.keys(named).filter((a) => !actions.includes(a as Action));
    if (unknown.length > 0) throw new Error(`state ${s}: ${unknown[0]} is not one of the actions ${actions.join(", ")}`);
    return actions.map((a) => Number(named[a] ?? 0));
  }
  const values = (row as readonly number[]).map(Number);
  if (values.length !== actions.length) {
    throw new Error(`state ${s}: ${values.length} numbers for the ${actions.length} actions ${actions.join(", ")}`);
  }
  return values;
}

function normalised(values: number[], s: number): number[] {
  if (values.some((v) => !Number.isFinite(v) || v < 0)) {
    throw new Error(`state ${s}: probabilities must be finite and not negative: ${JSON.stringify(values)}`);
  }
  const total = values.reduce((a, b) => a + b, 0);
  if (!(total > 0)) throw new Error(`state ${s}: the probabilities sum to ${total}`);
  // A row that sums to 1 but for rounding keeps its numbers (and so the hash).
  return Math.abs(total - 1) <= 1e-9 ? values : values.map((v) => v / total);
}

/**
 * A `territory-policy/v1` document of a tabular agent, ready for `uploadPolicy`.
 *
 * A live state the table has no row for (one the agent never saw) gets the uniform
 * distribution; rows of positions that end the game are ignored. The `hash` is the one
 * the server computes ({@link contentHash}), so the server accepts the document as it is.
 */
export function policyDocument(options: PolicyDocumentOptions): PolicyFile {
  const { role } = options;
  if (role !== "invader" && role !== "defender") throw new Error(`role is invader or defender, got ${String(role)}`);
  if ((options.probabilities === undefined) === (options.qValues === undefined)) {
    throw new Error("give exactly one of probabilities and qValues");
  }
  const game = spec(options.game);
  const actions = [...(game[`${role}_actions`] as Action[])];
  const uniform = actions.map(() => 1 / actions.length);
  const table = (options.probabilities ?? options.qValues) as PolicyTable;
  const states: PolicyState[] = liveStates(game).map((s) => {
    const row = rowOf(table, s);
    const probs =
      row === undefined
        ? uniform
        : options.qValues !== undefined
          ? greedy(numbers(row, actions, s))
          : normalised(numbers(row, actions, s), s);
    const [i, d] = position(game, s);
    return { invader: [i.x, i.y], defender: [d.x, d.y], probs };
  });
  const gameJson: JsonObject = {};
  for (const k of GAME_KEYS) gameJson[k] = game[k] as JsonObject[string];
  const doc: Omit<PolicyFile, "hash"> & { hash?: string } = {
    format: POLICY_FORMAT,
    role,
    game: gameJson,
    algorithm: options.algorithm ?? "tabular",
    parameters: options.parameters ?? {},
    iterations: options.iterations ?? 0,
    seed: options.seed ?? 0,
    actions,
    states,
  };
  doc.hash = contentHash(doc as PolicyFile);
  return doc as PolicyFile;
}

/**
 * The content hash of a policy document, as the server computes it: SHA-256 over the
 * format tag, the role, the game spec (compact JSON, keys sorted, floats in the server's
 * notation) and every state id's probabilities as little-endian 64-bit floats (the live
 * states' from the document, the uniform distribution for the others); `sha256:<hex>`.
 */
export function contentHash(document: Pick<PolicyFile, "game" | "role" | "states">): string {
  const game = spec(document.game as GameSpec);
  const n = (game[`${document.role}_actions`] as Action[]).length;
  const rows = new Map<number, readonly number[]>();
  for (const e of document.states) rows.set(stateId(game, e.invader, e.defender), e.probs);
  const h = createHash("sha256");
  h.update(POLICY_FORMAT);
  h.update(document.role);
  h.update(canonicalJson(game));
  const buffer = Buffer.alloc(8 * n);
  const uniform = new Array<number>(n).fill(1 / n);
  for (let s = 0; s < numStates(game); s++) {
    const row = rows.get(s) ?? uniform;
    for (let k = 0; k < n; k++) buffer.writeDoubleLE(Number(row[k]), 8 * k);
    h.update(buffer);
  }
  return `sha256:${h.digest("hex")}`;
}

/** Compact JSON as the server writes it: keys sorted, its floats' notation for its float fields. */
function canonicalJson(value: unknown, key?: string): string {
  if (Array.isArray(value)) return `[${value.map((v) => canonicalJson(v)).join(",")}]`;
  if (value !== null && typeof value === "object") {
    const entries = Object.entries(value as Record<string, unknown>)
      .filter(([, v]) => v !== undefined)
      .sort(([a], [b]) => (a < b ? -1 : a > b ? 1 : 0));
    return `{${entries.map(([k, v]) => `${JSON.stringify(k)}:${canonicalJson(v, k)}`).join(",")}}`;
  }
  if (typeof value === "number" && key !== undefined && FLOAT_KEYS.has(key)) return rustFloat(value);
  return JSON.stringify(value);
}

/**
 * A 64-bit float as the server's JSON writes it: the shortest digits that read back as
 * `x`, in plain notation for exponents -5 to 15 (`10.0`, `0.9`, `0.00001`), else
 * `1.5e-7` / `1e+16`.
 */
export function rustFloat(x: number): string {
  if (!Number.isFinite(x)) throw new Error(`JSON has no ${x}`);
  if (x === 0) return Object.is(x, -0) ? "-0.0" : "0.0";
  const sign = x < 0 ? "-" : "";
  // toExponential() without digits gives the shortest digits that read back as x.
  const [mantissa, exponent] = Math.abs(x).toExponential().split("e") as [string, string];
  const digits = mantissa.replace(".", "");
  const e = Number(exponent);
  const n = digits.length;
  let text: string;
  if (e >= -5 && e <= 15) {
    if (n - 1 <= e) text = digits + "0".repeat(e - n + 1) + ".0";
    else if (e >= 0) text = `${digits.slice(0, e + 1)}.${digits.slice(e + 1)}`;
    else text = `0.${"0".repeat(-e - 1)}${digits}`;
  } else {
    text = `${digits[0]}${n > 1 ? `.${digits.slice(1)}` : ""}e${e < 0 ? "-" : "+"}${Math.abs(e)}`;
  }
  return sign + text;
}
