/**
 * Arguments checked at the call, before anything is sent: plain JavaScript (or a cast)
 * can pass an object where a string is wanted, or leave an argument out, and the server
 * would then answer about a value the caller never wrote (`no policy with id or name
 * "[object Object]"`, `missing field action`, `unknown action undefined`). A wrong
 * argument throws {@link TerritoryError} `invalid_argument` naming the call, the
 * parameter and the shape it takes.
 */

import { TerritoryError, type Transport } from "./errors.js";

/** How a value reads in an error message: its JSON, or its type where it has none. */
export function shown(value: unknown): string {
  if (value === undefined) return "undefined";
  if (typeof value === "function") return "a function";
  try {
    const text = JSON.stringify(value);
    if (text !== undefined) return text.length > 80 ? `${text.slice(0, 77)}...` : text;
  } catch {
    // a cycle, a BigInt: fall through
  }
  return typeof value;
}

/** The `invalid_argument` error of `call`'s parameter `name`, which takes `shape`. */
export function argumentError(call: string, name: string, shape: string, value: unknown, transport: Transport): TerritoryError {
  const what =
    value === undefined
      ? `${call}: the argument ${name} is missing: it is ${shape}`
      : `${call}: ${name} is ${shape}, got ${typeof value === "object" && value !== null ? (Array.isArray(value) ? "an array" : "an object") : `a ${typeof value}`} (${shown(value)})`;
  return new TerritoryError("invalid_argument", what, { transport });
}

/**
 * Throws unless `value` is a string (an empty one goes to the server, which says what it
 * lacks: `missing_token`, `unknown_action`, ...).
 */
export function needString(call: string, name: string, value: unknown, shape: string, transport: Transport): asserts value is string {
  if (typeof value !== "string") throw argumentError(call, name, shape, value, transport);
}

/** Throws unless `value` is absent or a non-empty string. */
export function optionalString(call: string, name: string, value: unknown, shape: string, transport: Transport): void {
  if (value !== undefined && value !== null) needString(call, name, value, shape, transport);
}

export const SEAT_SHAPE = 'a string: "remote" (your agent, which gets a token) or a server policy\'s id, name or label, e.g. "minimax-q"';
export const POLICY_SHAPE = 'a string: a server policy\'s id, name or label, e.g. "minimax-q"';
export const TOKEN_SHAPE = "a string: the seat's token (createMatch's reply: match.token, or match.tokens[role])";
export const MATCH_ID_SHAPE = "a string: the match's id (createMatch's reply: match.id)";

/**
 * The `unknown_action` error of a match step's action, as the server gives that code: 400
 * over REST, INVALID_ARGUMENT over gRPC and on a Play stream. A match step's action is a
 * name (`up`, `down`, `left`, `right`, `stay`); an integer is an action index only in a
 * batch step, whose batch lists its actions. So a value that is not a string (`3`,
 * `undefined`, an object) is refused before it is sent (over gRPC the enum would take 3 as
 * ACTION_LEFT), and over gRPC a word that is no action too (the enum has no value for it),
 * with REST's message.
 */
export function unknownAction(action: unknown, transport: Transport): TerritoryError {
  const message =
    typeof action === "string"
      ? `unknown action ${JSON.stringify(action)} (expected up, down, left, right or stay)`
      : `unknown action ${shown(action)}: an action is one of up, down, left, right or stay (integers are action indices in a batch only)`;
  return new TerritoryError(
    "unknown_action",
    message,
    transport === "rest" ? { httpStatus: 400, transport } : { grpcCode: 3 /* INVALID_ARGUMENT */, transport },
  );
}

/** Throws {@link unknownAction} unless a match step's `action` is a string. */
export function checkAction(action: unknown, transport: Transport): asserts action is string {
  if (typeof action !== "string") throw unknownAction(action, transport);
}

/** The arguments of `step(matchId, token, action)`, on either transport. */
export function checkStep(matchId: unknown, token: unknown, action: unknown, transport: Transport): void {
  const call = "step(matchId, token, action)";
  needString(call, "matchId", matchId, MATCH_ID_SHAPE, transport);
  needString(call, "token", token, TOKEN_SHAPE, transport);
  checkAction(action, transport);
}

/** The arguments of a call that takes a match id and a seat token. */
export function checkMatchAndToken(call: string, matchId: unknown, token: unknown, transport: Transport): void {
  needString(call, "matchId", matchId, MATCH_ID_SHAPE, transport);
  needString(call, "token", token, TOKEN_SHAPE, transport);
}

/** The seats of `createMatch`. */
export function checkSeats(options: { invader?: unknown; defender?: unknown }, transport: Transport): void {
  optionalString("createMatch", "invader", options.invader, SEAT_SHAPE, transport);
  optionalString("createMatch", "defender", options.defender, SEAT_SHAPE, transport);
}

/** The opponents of `createBatch` / `playBatch`. */
export function checkOpponents(call: string, options: { opponent?: unknown; opponents?: unknown }, transport: Transport): void {
  optionalString(call, "opponent", options.opponent, POLICY_SHAPE, transport);
  if (options.opponents !== undefined && options.opponents !== null) {
    if (!Array.isArray(options.opponents)) {
      throw argumentError(call, "opponents", `an array of strings, one policy a match (${POLICY_SHAPE})`, options.opponents, transport);
    }
    options.opponents.forEach((o, i) => needString(call, `opponents[${i}]`, o, POLICY_SHAPE, transport));
  }
}
