/** The one error class of both clients. */

/** Where an error came from. */
export type Transport = "rest" | "grpc" | "stream";

/** gRPC status code names by number (google.rpc.Code). */
export const GRPC_STATUS_NAMES: readonly string[] = [
  "OK",
  "CANCELLED",
  "UNKNOWN",
  "INVALID_ARGUMENT",
  "DEADLINE_EXCEEDED",
  "NOT_FOUND",
  "ALREADY_EXISTS",
  "PERMISSION_DENIED",
  "RESOURCE_EXHAUSTED",
  "FAILED_PRECONDITION",
  "ABORTED",
  "OUT_OF_RANGE",
  "UNIMPLEMENTED",
  "INTERNAL",
  "UNAVAILABLE",
  "DATA_LOSS",
  "UNAUTHENTICATED",
];

/**
 * The HTTP status the REST API gives the same fault as a gRPC status code. A REST 422 (a
 * request of the documented shape that breaks a rule its schema cannot state, such as an
 * illegal action) and a 413 are INVALID_ARGUMENT over gRPC, so they read as 400 here.
 */
export const HTTP_STATUS_OF_GRPC: Readonly<Record<number, number>> = {
  3: 400, // INVALID_ARGUMENT
  16: 401, // UNAUTHENTICATED
  7: 403, // PERMISSION_DENIED
  5: 404, // NOT_FOUND
  6: 409, // ALREADY_EXISTS
  9: 409, // FAILED_PRECONDITION
  8: 429, // RESOURCE_EXHAUSTED
  14: 503, // UNAVAILABLE
  13: 500, // INTERNAL
};

/** What a {@link TerritoryError} is built from. */
export interface TerritoryErrorInit {
  /** The HTTP status of a REST reply. */
  httpStatus?: number;
  /** The gRPC status code (a number, e.g. 3 = INVALID_ARGUMENT) of a gRPC fault. */
  grpcCode?: number;
  transport: Transport;
  /** How long the server asks to wait before trying again, in milliseconds. */
  retryAfterMs?: number;
  cause?: unknown;
}

/**
 * A failed call, over either transport.
 *
 * `code` is the server's stable error code, e.g. `illegal_action`, `wrong_token`,
 * `policy_not_found`: the same over REST, gRPC and the Play stream. A fault that never
 * reached the server has a client-side code: `connection_failed`, `protocol_error`,
 * `stream_ended`, `timeout`, `aborted`, `training_timeout`, `tournament_timeout`,
 * `unsupported`, or the lowercase gRPC status name (`unavailable`,
 * `deadline_exceeded`, ...) when a gRPC status carries no server code.
 */
export class TerritoryError extends Error {
  /** The stable error code. */
  readonly code: string;
  /** The HTTP status of a REST reply (undefined over gRPC). */
  readonly httpStatus: number | undefined;
  /** The gRPC status code of a gRPC fault (undefined over REST). */
  readonly grpcCode: number | undefined;
  /** `rest`, `grpc` or `stream`. */
  readonly transport: Transport;
  /**
   * For a limit the server reached (429 / RESOURCE_EXHAUSTED: `too_many_matches`,
   * `too_many_streams`, `too_many_solves`, ...): how long it asks the caller to wait
   * before trying again, in milliseconds, from the reply's `Retry-After` header (gRPC:
   * `retry-after` metadata). Undefined when the server gave none.
   */
  readonly retryAfterMs: number | undefined;

  constructor(code: string, message: string, init: TerritoryErrorInit) {
    super(message, init.cause === undefined ? undefined : { cause: init.cause });
    this.name = "TerritoryError";
    this.code = code;
    this.httpStatus = init.httpStatus;
    this.grpcCode = init.grpcCode;
    this.transport = init.transport;
    this.retryAfterMs = init.retryAfterMs;
  }

  /** The gRPC status code's name, e.g. `INVALID_ARGUMENT` (undefined over REST). */
  get grpcStatus(): string | undefined {
    return this.grpcCode === undefined ? undefined : (GRPC_STATUS_NAMES[this.grpcCode] ?? String(this.grpcCode));
  }

  /** The HTTP status of the fault: the reply's over REST, the REST equivalent over gRPC. */
  get status(): number | undefined {
    if (this.httpStatus !== undefined) return this.httpStatus;
    if (this.grpcCode !== undefined) return HTTP_STATUS_OF_GRPC[this.grpcCode];
    return undefined;
  }

  override toString(): string {
    const where = this.httpStatus ?? this.grpcStatus;
    return `TerritoryError: ${this.code}: ${this.message}${where === undefined ? "" : ` (${where})`}`;
  }
}

/**
 * A `Retry-After` value in milliseconds: whole seconds (`"3"`) or an HTTP date, counted
 * from `now`; undefined for a missing or unreadable value. A date in the past is 0.
 */
export function parseRetryAfter(value: string | null | undefined, now: number = Date.now()): number | undefined {
  if (value === null || value === undefined) return undefined;
  const text = value.trim();
  if (/^\d+$/.test(text)) return Number(text) * 1000;
  const at = Date.parse(text);
  if (Number.isNaN(at) || !/[a-z]/i.test(text)) return undefined;
  return Math.max(0, at - now);
}

/** Whether `e` is a {@link TerritoryError}, optionally with this code. */
export function isTerritoryError(e: unknown, code?: string): e is TerritoryError {
  return e instanceof TerritoryError && (code === undefined || e.code === code);
}
