/**
 * Riding through a tournament's takeover: what `compete` does when the replica that
 * coordinates the tournament dies.
 *
 * A remote entrant's session (the REST long-poll for the next match, the gRPC `Compete`
 * stream) lives on the coordinating replica; the other replicas send the client there
 * (`redirect.ts`). When that replica dies its leases run out, another replica takes the
 * tournament over from the stored pairings, and the pairing whose match was cut is played
 * again as a new match. Meanwhile the session calls fail:
 *
 * - a connection error (refused, reset) to the dead owner the client was sent to;
 * - `503 tournament_resuming` (gRPC: UNAVAILABLE, `x-error-code: tournament_resuming`)
 *   with `Retry-After`, from a live replica, between the lease's end and the takeover;
 * - `shutting_down` from a replica that is stopping.
 *
 * `compete` then forgets the owner it was sent to, waits a little (the server's
 * `Retry-After` when it gives one) and asks the address the client was made for again,
 * until `takeoverTimeoutMs` ({@link DEFAULT_TAKEOVER_TIMEOUT_MS} of failures in a row)
 * runs out; then it throws the last error. Before the session has been joined once, a
 * connection error at the client's own address is thrown at once (a wrong address fails
 * fast); one at an owner the client was sent to, and `tournament_resuming`, are ridden
 * through from the first call on.
 */

import { setTimeout as sleep } from "node:timers/promises";

import { TerritoryError, type Transport } from "./errors.js";

/** How long, in milliseconds of failures in a row, `compete` keeps asking while a tournament's coordinator is replaced. */
export const DEFAULT_TAKEOVER_TIMEOUT_MS = 60_000;

/** The server says: the tournament is between coordinators, or this replica is stopping or starting. */
const RESUMING: ReadonlySet<string> = new Set(["tournament_resuming", "shutting_down", "not_ready"]);
/** The connection is lost: the server (or a proxy's upstream) is gone. */
const LOST: ReadonlySet<string> = new Set([
  "connection_failed",
  "unavailable",
  "stream_ended",
  "http_502",
  "http_503",
  "http_504",
]);

/** The errors of a replica a client was sent to (an owner), not of the address it was made for. */
const AT_OWNER = new WeakSet<object>();

/** Marks `e` as an error of an owner the client was sent to; returns it. */
export function atOwner<E>(e: E): E {
  if (e instanceof TerritoryError) AT_OWNER.add(e);
  return e;
}

/** Whether `e` came from an owner the client was sent to (see {@link atOwner}). */
export function isAtOwner(e: unknown): boolean {
  return e instanceof TerritoryError && AT_OWNER.has(e);
}

/**
 * Whether `e` says the connection to the server is lost or that the server is being
 * replaced: a session, or a match the server held, is cut.
 */
export function isLost(e: unknown): e is TerritoryError {
  return e instanceof TerritoryError && (LOST.has(e.code) || RESUMING.has(e.code));
}

/** The pauses between tries after a connection error: doubled from the first to the last. */
const FIRST_PAUSE_MS = 200;
const LAST_PAUSE_MS = 2_000;
/** The longest `Retry-After` honoured as it is. */
const MAX_RETRY_AFTER_MS = 5_000;

/**
 * The deadline of `compete`'s tries while a tournament's coordinator is replaced:
 * `timeoutMs` of failures in a row (0: thrown at once, as before the clients rode
 * through takeovers).
 */
export class Takeover {
  readonly timeoutMs: number;
  private until: number | undefined;
  private tries = 0;

  constructor(timeoutMs: number | undefined) {
    const t = timeoutMs ?? DEFAULT_TAKEOVER_TIMEOUT_MS;
    if (!(t >= 0)) throw new RangeError(`takeoverTimeoutMs is a number of milliseconds >= 0, got ${String(timeoutMs)}`);
    this.timeoutMs = t;
  }

  get enabled(): boolean {
    return this.timeoutMs > 0;
  }

  /** A session call succeeded: the next failure starts a new deadline. */
  answered(): void {
    this.until = undefined;
    this.tries = 0;
  }

  /**
   * How long to wait (ms) before the session call is made again after `e`, or undefined
   * when `e` is to be thrown: not an error of a takeover, or the deadline has passed.
   * `joined`: whether the session was joined before.
   */
  pause(e: unknown, joined: boolean): number | undefined {
    if (!this.enabled || !(e instanceof TerritoryError)) return undefined;
    if (!RESUMING.has(e.code) && (!LOST.has(e.code) || !(joined || isAtOwner(e)))) return undefined;
    const now = Date.now();
    this.until ??= now + this.timeoutMs;
    const left = this.until - now;
    if (left <= 0) return undefined;
    const wait =
      e.retryAfterMs !== undefined && e.retryAfterMs > 0
        ? Math.min(e.retryAfterMs, MAX_RETRY_AFTER_MS)
        : Math.min(FIRST_PAUSE_MS * 2 ** Math.min(this.tries, 8), LAST_PAUSE_MS);
    this.tries++;
    return Math.max(0, Math.min(wait, left));
  }
}

/** Waits `ms`; rejects with `aborted` when `signal` fires first. */
export async function pauseFor(ms: number, signal: AbortSignal | undefined, transport: Transport, what: string): Promise<void> {
  try {
    await sleep(ms, undefined, signal === undefined ? undefined : { signal });
  } catch (e) {
    throw new TerritoryError("aborted", `${what}: aborted`, { transport, cause: e });
  }
}

/** What a cut match's result says in `cut`. */
export function cutNote(e: TerritoryError): string {
  return `${e.code}: ${e.message}`;
}
