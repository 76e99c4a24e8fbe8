/**
 * The owner tokens of what one client created: a tournament's or a training job's
 * creation returns its owner token (only there), and the client's `cancelTournament` /
 * `cancelTraining` send it by themselves.
 */

/** What an owner token opens. */
export type Owned = "tournament" | "training";

/** Owner tokens by kind and id, kept for the client's lifetime. */
export class OwnerTokens {
  private readonly tokens = new Map<string, string>();

  /** Keeps the token of a tournament or job just created (an empty one is ignored). */
  remember(kind: Owned, id: string, token: string | null | undefined): void {
    if (token) this.tokens.set(`${kind}/${id}`, token);
  }

  /** The token a client has for it, if it created it. */
  get(kind: Owned, id: string): string | undefined {
    return this.tokens.get(`${kind}/${id}`);
  }

  /** The token a cancel sends: the one given (it wins), else the one remembered. */
  pick(kind: Owned, id: string, given: string | undefined): string | undefined {
    return given ?? this.get(kind, id);
  }
}
