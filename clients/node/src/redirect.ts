/**
 * Replicas: several `territory serve` processes may share one database, and a match with
 * remote seats, a batch or a tournament's coordination lives in the memory of one of them
 * (its owner). Any other replica answers a request for such a resource with the owner's
 * address:
 *
 * - REST: `307 Temporary Redirect` (or 308), `Location:` the same path and query on the
 *   owner, `x-territory-owner: r_<hex>`, and the error `elsewhere` as the body;
 * - gRPC: UNAVAILABLE, `elsewhere: ...`, with the trailing metadata `x-error-code:
 *   elsewhere`, `x-territory-owner`, `x-territory-owner-grpc: host:port` and
 *   `x-territory-owner-http: http://host:port`.
 *
 * Both clients follow these answers themselves ({@link RestClient}: the same method, body
 * and headers to the `Location`, at most {@link MAX_REDIRECTS} hops; {@link GrpcClient}:
 * the call once more on the owner, a stream reopened there when it fails before or at its
 * first answer), and remember, per resource, the owner that answered ({@link Owners}), so
 * that the later requests on it go there directly.
 */

/** How many redirects a REST request follows before it fails with `elsewhere`. */
export const MAX_REDIRECTS = 3;

/** The REST redirect statuses that keep the method and the body. */
export const REDIRECT_STATUSES: readonly number[] = [307, 308];

/** The metadata key of the owner's gRPC address (`host:port`) in a redirecting status. */
export const OWNER_GRPC_KEY = "x-territory-owner-grpc";

/** The header (and metadata key) naming the owning replica (`r_<hex>`). */
export const OWNER_KEY = "x-territory-owner";

/** The kinds of resource a replica may own, as the first segment after `/v1/`. */
const OWNED = /^\/v1\/(matches|batches|tournaments|trainings)\/([^/?#]+)/;

/**
 * The key of the resource a REST path is about (`matches/m_ab12` for
 * `/v1/matches/m_ab12/step`), or undefined for a path that names none (`/v1/matches`,
 * `/v1/presets`).
 */
export function resourceOfPath(path: string): string | undefined {
  const m = OWNED.exec(path);
  return m ? `${m[1]}/${m[2]}` : undefined;
}

/** The key of a resource, the same over both transports: `matches/m_ab12`. */
export function resourceKey(kind: "matches" | "batches" | "tournaments" | "trainings", id: string): string {
  return `${kind}/${encodeURIComponent(id)}`;
}

/**
 * The owner of each resource that was redirected, by resource key: a REST base URL or a
 * gRPC address. Only resources some request was redirected for are kept, the most recent
 * {@link Owners.limit} of them; an owner that cannot be reached is forgotten (the next
 * request goes to the client's own address again).
 */
export class Owners {
  private readonly map = new Map<string, string>();

  constructor(readonly limit = 1024) {}

  get(key: string | undefined): string | undefined {
    return key === undefined ? undefined : this.map.get(key);
  }

  set(key: string | undefined, owner: string): void {
    if (key === undefined) return;
    this.map.delete(key);
    this.map.set(key, owner);
    for (const oldest of this.map.keys()) {
      if (this.map.size <= this.limit) break;
      this.map.delete(oldest);
    }
  }

  forget(key: string | undefined): void {
    if (key !== undefined) this.map.delete(key);
  }

  get size(): number {
    return this.map.size;
  }
}
