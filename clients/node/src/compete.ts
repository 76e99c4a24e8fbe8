/**
 * `compete`: a remote entrant plays a whole tournament for an agent, over either
 * transport.
 *
 * - REST ({@link competeOverRest}): long-poll `GET /v1/tournaments/{id}/next` for each
 *   match, play it with the match endpoints (the match's own seat token), poll again with
 *   `after` = the match just played, until the tournament is over. The server starts every
 *   episode itself; the client reads each episode's first position from the match
 *   (`getMatch`), never with a reset (see {@link observationOf}).
 * - gRPC ({@link competeOverStream}): the `Compete` stream, a {@link CompeteStream}; the
 *   server sends a turn per move and the agent's action answers it.
 *
 * Both return the same {@link CompeteSummary}, built from the same calls at the end of
 * each match (`getMatch`) and of the tournament (`getTournament`).
 *
 * Both ride through the death of the replica that coordinates the tournament
 * (`takeover.ts`): the session is asked for again at the client's address until another
 * replica has taken the tournament over (`takeoverTimeoutMs`); the match the death cut
 * ends there (its result has `cut`), and the pairing comes again as a new match.
 */

import type { CompeteAgent, CompeteContext, CompeteOptions, TerritoryClient } from "./client.js";
import type { CompeteStream, CompeteTurn } from "./compete-stream.js";
import { TerritoryError, type Transport, isTerritoryError } from "./errors.js";
import { Takeover, cutNote, isLost, pauseFor } from "./takeover.js";
import {
  type Action,
  ACTIONS,
  type AssignedMatch,
  type CompeteMatchResult,
  type CompeteSummary,
  type GameSpec,
  type Match,
  type NextMatch,
  type Observation,
  type Role,
  type StepResult,
  type TournamentMatch,
  type TournamentStatus,
  isTournamentOver,
} from "./types.js";

/**
 * The observation of the seat `role` in an open match, built from the match as anyone
 * sees it (`getMatch`): the same fields the server's observation has.
 *
 * The REST `compete` uses it for the first position of each episode. A reset would also
 * give it, but in a tournament match a reset is refused (`move_pending`) once the other
 * seat has moved.
 */
export function observationOf(match: Match, role: Role): Observation {
  const { game } = match;
  const cells = game.width * game.height;
  const cell = (c: { x: number; y: number }) => c.y * game.width + c.x;
  const actions = (role === "invader" ? game.invader_actions : game.defender_actions) ?? ACTIONS;
  return {
    role,
    episode: match.episode,
    step: match.step,
    invader: { ...match.invader },
    defender: { ...match.defender },
    territory: { x: game.territory[0], y: game.territory[1] },
    state_id: cell(match.invader) * cells + cell(match.defender),
    legal_actions: [...actions],
    done: match.done,
  };
}

/** A match without its seat token. */
export function tournamentMatch(a: AssignedMatch): TournamentMatch {
  return {
    tournament_id: a.tournament_id,
    match_id: a.match_id,
    role: a.role,
    opponent: a.opponent,
    episodes: a.episodes,
    move_deadline_ms: a.move_deadline_ms,
    pairing: a.pairing,
  };
}

/** Asks the agent; an action that is not legal here is the agent's fault, not the server's. */
async function ask(
  agent: CompeteAgent,
  observation: Observation,
  context: CompeteContext,
  transport: Transport,
): Promise<Action> {
  const action = await agent(observation, context);
  if (!observation.legal_actions.includes(action)) {
    throw new TerritoryError(
      "illegal_action",
      `the agent answered ${JSON.stringify(action)} as the ${observation.role}; legal here: ${observation.legal_actions.join(", ")}`,
      { transport },
    );
  }
  return action;
}

/** How long {@link matchResult} waits for a match that is over to show as such. */
const SETTLE_MS = 5_000;

/**
 * How a match that is over went, from the match as the server stored it. Just after a
 * match is closed (e.g. by a cancel) the server may still show its last stored state,
 * open, for a moment: it is read again until it is not.
 */
async function matchResult(
  client: TerritoryClient,
  match: TournamentMatch,
  moves: number,
  refused: number,
): Promise<CompeteMatchResult> {
  let m = await client.getMatch(match.match_id);
  for (const end = Date.now() + SETTLE_MS; m.status === "open" && Date.now() < end; ) {
    await new Promise((resolve) => setTimeout(resolve, 20));
    m = await client.getMatch(match.match_id);
  }
  return {
    match,
    status: m.status,
    episodes: m.score.episodes,
    mean_distance: m.score.mean_distance,
    moves,
    refused,
    timeouts: m.seats[match.role].timeouts,
    forfeited_by: m.forfeited_by,
  };
}

/** A match whose play a lost connection stopped (its replica went away): what was played of it. */
interface Cut {
  cut: true;
  match: TournamentMatch;
  moves: number;
  refused: number;
  error: TerritoryError;
}

function isCut(r: CompeteMatchResult | Cut): r is Cut {
  return (r as Cut).cut === true;
}

/**
 * How a cut match went, as the server shows it: read twice at most (the first read may
 * go to the replica that is gone), and again while it still shows as open (the replica
 * that took over marks it `interrupted`); `interrupted` when it cannot be read.
 */
async function cutResult(client: TerritoryClient, c: Cut): Promise<CompeteMatchResult> {
  const read = async (): Promise<Match | undefined> => {
    try {
      return await client.getMatch(c.match.match_id);
    } catch {
      return undefined;
    }
  };
  let m = (await read()) ?? (await read());
  for (const end = Date.now() + SETTLE_MS; m?.status === "open" && Date.now() < end; ) {
    await new Promise((resolve) => setTimeout(resolve, 50));
    m = (await read()) ?? m;
  }
  return {
    match: c.match,
    status: m === undefined || m.status === "open" ? "interrupted" : m.status,
    episodes: m?.score.episodes ?? 0,
    mean_distance: m?.score.mean_distance ?? null,
    moves: c.moves,
    refused: c.refused,
    timeouts: m?.seats[c.match.role].timeouts ?? 0,
    forfeited_by: m?.forfeited_by ?? null,
    cut: cutNote(c.error),
  };
}

/** An `aborted` error when the signal has fired. */
function checkAborted(signal: AbortSignal | undefined, transport: Transport, what: string): void {
  if (signal?.aborted) throw new TerritoryError("aborted", `${what}: aborted`, { transport, cause: signal.reason });
}

/** How much longer than the move deadline a REST step may take. */
const STEP_MARGIN_MS = 30_000;

/** Step refusals after which the agent is asked again about the position now. */
const ASK_AGAIN = new Set(["stale_step", "episode_over"]);

/**
 * Plays one assigned match over the match endpoints. A connection lost to the match's
 * replica (with `takeover` riding through one) ends the play: the {@link Cut} returned
 * holds what was played. `carried`: the cut play of this same match, to go on with.
 */
async function playMatch(
  client: TerritoryClient,
  assigned: AssignedMatch,
  game: GameSpec,
  agent: CompeteAgent,
  signal: AbortSignal,
  takeover?: Takeover,
  carried?: Cut | null,
): Promise<CompeteMatchResult | Cut> {
  const match = tournamentMatch(assigned);
  const { match_id: id, token, role } = assigned;
  let moves = carried?.moves ?? 0;
  let refused = carried?.refused ?? 0;
  let last: StepResult | null = null;
  const now = async () => {
    const view = await client.getMatch(id);
    return view.status === "open" ? observationOf(view, role) : null;
  };
  try {
    let observation = await now();
    while (observation !== null) {
      checkAborted(signal, client.transport, `compete ${match.tournament_id}`);
      const action = await ask(agent, observation, { match, game, last }, client.transport);
      let result: StepResult;
      try {
        moves++;
        // The step waits for the other seat up to the deadline, whatever the client's time limit.
        result = await client.step(id, token, action, {
          expectedStep: observation.step,
          timeoutMs: assigned.move_deadline_ms + STEP_MARGIN_MS,
        });
      } catch (e) {
        if (isTerritoryError(e, "match_over")) break;
        if (isTerritoryError(e) && ASK_AGAIN.has(e.code)) {
          // Too late: the deadline played the seat's default action.
          refused++;
          observation = await now();
          continue;
        }
        throw e;
      }
      last = result;
      if (result.match_status !== "open") break;
      // After an episode's end the server has started the next one already.
      observation = result.done ? await now() : result.observation;
    }
  } catch (e) {
    if (takeover?.enabled && isLost(e)) return { cut: true, match, moves, refused, error: e };
    throw e;
  }
  return matchResult(client, match, moves, refused);
}

/** A signal that fires with `outer` or when the returned `abort` is called. */
function linkedSignal(outer: AbortSignal | undefined): { signal: AbortSignal; abort: () => void; unlink: () => void } {
  const controller = new AbortController();
  const onAbort = () => controller.abort(outer?.reason);
  if (outer?.aborted) onAbort();
  outer?.addEventListener("abort", onAbort, { once: true });
  return {
    signal: controller.signal,
    abort: () => controller.abort(),
    unlink: () => outer?.removeEventListener("abort", onAbort),
  };
}

/**
 * Plays a tournament over REST: long-poll for the next match, play it, poll again.
 *
 * The poll for the next match is sent as soon as a match starts and kept open while it is
 * played, so the entrant shows as connected (and present: an absent entrant forfeits its
 * next pairings after the grace period) throughout a match, however long.
 */
export async function competeOverRest(
  client: TerritoryClient,
  tournamentId: string,
  token: string,
  agent: CompeteAgent,
  options: CompeteOptions = {},
): Promise<CompeteSummary> {
  const started = performance.now();
  const takeover = new Takeover(options.takeoverTimeoutMs);
  const { game } = await client.getTournament(tournamentId);
  const link = linkedSignal(options.signal);
  const { signal } = link;
  let answered = false;
  /**
   * The next match, or the end: asks again while the long-poll comes back empty, and
   * while the tournament's coordinator is replaced (up to `takeoverTimeoutMs` of failures).
   */
  const poll = async (after: string | undefined): Promise<NextMatch | "over"> => {
    const tries = new Takeover(takeover.timeoutMs);
    for (;;) {
      let next: NextMatch;
      try {
        next = await client.nextMatch(tournamentId, token, {
          ...(options.pollWaitMs === undefined ? {} : { waitMs: options.pollWaitMs }),
          ...(after === undefined ? {} : { after }),
          signal,
        });
      } catch (e) {
        // The tournament ended between two polls (it is no longer live).
        if (answered && isTerritoryError(e, "tournament_over")) return "over";
        const wait = tries.pause(e, answered);
        if (wait === undefined) throw e;
        // Its coordinator is gone or being replaced: ask the client's address again.
        await pauseFor(wait, signal, client.transport, `compete ${tournamentId}`);
        continue;
      }
      tries.answered();
      answered = true;
      if (next.match !== null || isTournamentOver(next)) return next;
    }
  };
  let entrant = "";
  let moves = 0;
  const matches: CompeteMatchResult[] = [];
  /** A match a lost connection cut: ended once the next assignment is another match. */
  let cut: Cut | null = null;
  const endCut = async () => {
    if (cut === null) return;
    const result = await cutResult(client, cut);
    cut = null;
    moves += result.moves;
    matches.push(result);
    options.onMatchEnded?.(result);
  };
  try {
    let pending = poll(undefined);
    for (;;) {
      const next = await pending;
      if (next === "over") break;
      entrant = next.entrant;
      if (next.match === null) break;
      const assigned = next.match;
      // The same match again after a lost connection: its replica is alive, play on.
      const carried: Cut | null = cut !== null && cut.match.match_id === assigned.match_id ? cut : null;
      if (carried === null) {
        await endCut();
        options.onMatchStarted?.(tournamentMatch(assigned));
      }
      cut = null;
      pending = poll(assigned.match_id);
      pending.catch(() => undefined); // awaited after the match; an early failure must not go unhandled
      const result = await playMatch(client, assigned, game, agent, signal, takeover, carried);
      if (isCut(result)) {
        cut = result;
        // Not `after` = this match: if it is still offered (its replica is alive), it is
        // played on. The poll already open goes on by itself until the end.
        pending = poll(undefined);
        continue;
      }
      moves += result.moves;
      matches.push(result);
      options.onMatchEnded?.(result);
    }
    await endCut();
  } catch (e) {
    if (options.signal?.aborted && !isTerritoryError(e, "aborted")) {
      throw new TerritoryError("aborted", `compete ${tournamentId}: aborted`, { transport: client.transport, cause: e });
    }
    throw e;
  } finally {
    link.abort(); // a long-poll still open
    link.unlink();
  }
  const tournament = await client.getTournament(tournamentId);
  return {
    tournament_id: tournamentId,
    entrant,
    status: tournament.status,
    matches,
    moves,
    seconds: (performance.now() - started) / 1000,
    tournament,
  };
}

/**
 * Plays a tournament over an open {@link CompeteStream}: answers every turn with the
 * agent's action, and returns once the server has said the tournament ended.
 *
 * A turn that a newer one (the deadline played the move) or the end of its match has
 * already overtaken is not answered. A stream that fails is not opened again (see
 * {@link competeOverStreams}).
 */
export async function competeOverStream(
  client: TerritoryClient,
  stream: CompeteStream,
  game: GameSpec,
  agent: CompeteAgent,
  options: CompeteOptions = {},
): Promise<CompeteSummary> {
  return competeOn(client, stream, undefined, new Takeover(options.takeoverTimeoutMs), game, agent, options);
}

/**
 * Plays a tournament over Compete streams that `open` opens and joins: the first one, and
 * a new one whenever the stream is lost with its replica (the tournament's coordinator
 * died) or the join is refused while another replica takes the tournament over, up to
 * `takeoverTimeoutMs` of failures in a row. The match a lost stream cut ends there; the
 * server assigns its pairing again as a new match.
 */
export async function competeOverStreams(
  client: TerritoryClient,
  open: () => Promise<CompeteStream>,
  game: GameSpec,
  agent: CompeteAgent,
  options: CompeteOptions = {},
): Promise<CompeteSummary> {
  const takeover = new Takeover(options.takeoverTimeoutMs);
  const first = await join(open, takeover, false, options.signal, "compete");
  if (first === "over") throw new TerritoryError("tournament_over", "compete: the tournament is over", { transport: "stream" });
  return competeOn(client, first, open, takeover, game, agent, options);
}

/** A stream from `open`, tried again while the failures are those of a takeover; "over" when the tournament ended meanwhile. */
async function join(
  open: () => Promise<CompeteStream>,
  takeover: Takeover,
  joined: boolean,
  signal: AbortSignal | undefined,
  what: string,
): Promise<CompeteStream | "over"> {
  for (;;) {
    checkAborted(signal, "stream", what);
    try {
      const stream = await open();
      takeover.answered();
      return stream;
    } catch (e) {
      if (joined && isTerritoryError(e, "tournament_over")) return "over";
      const wait = takeover.pause(e, joined);
      if (wait === undefined) throw e;
      await pauseFor(wait, signal, "stream", what);
    }
  }
}

/** The play of {@link competeOverStream}; a lost stream is joined again with `reopen`, when given. */
async function competeOn(
  client: TerritoryClient,
  first: CompeteStream,
  reopen: (() => Promise<CompeteStream>) | undefined,
  takeover: Takeover,
  game: GameSpec,
  agent: CompeteAgent,
  options: CompeteOptions,
): Promise<CompeteSummary> {
  const started = performance.now();
  let stream = first;
  const tournamentId = stream.tournamentId;
  let entrant = stream.entrant;
  const onAbort = () => stream.cancel();
  if (options.signal?.aborted) onAbort();
  options.signal?.addEventListener("abort", onAbort, { once: true });
  let status: TournamentStatus | undefined;
  let moves = 0;
  const matches: CompeteMatchResult[] = [];
  try {
    /** The match being played; `cut` once a lost stream cut it. */
    let current: { match: TournamentMatch; moves: number; refused: number; cut?: TerritoryError } | null = null;
    const endCut = async () => {
      if (current?.cut === undefined) return;
      const { match, moves: played, refused, cut } = current;
      current = null;
      const result = await cutResult(client, { cut: true, match, moves: played, refused, error: cut });
      matches.push(result);
      options.onMatchEnded?.(result);
    };
    const turnOf = (turn: CompeteTurn) => {
      if (current === null || current.match.match_id !== turn.match_id) {
        throw new TerritoryError("protocol_error", `a turn of match ${turn.match_id} came outside its match`, {
          transport: "stream",
        });
      }
      return current;
    };
    for (;;) {
      let message;
      try {
        message = await stream.next();
      } catch (e) {
        if (reopen === undefined || status !== undefined || !takeover.enabled || !isLost(e)) throw e;
        // The stream is lost with its replica: join again at the client's address.
        stream.cancel();
        if (current !== null && current.cut === undefined) current.cut = e;
        const again = await join(reopen, takeover, true, options.signal, `compete ${tournamentId}`);
        if (again === "over") break; // it ended while the stream was down
        stream = again;
        entrant = again.entrant;
        continue;
      }
      if (message === null) {
        if (status !== undefined) break;
        throw new TerritoryError("stream_ended", "the Compete stream ended before `tournament_ended`", {
          transport: "stream",
        });
      }
      switch (message.type) {
        case "match_started":
          if (current?.cut !== undefined && current.match.match_id === message.match.match_id) {
            current.cut = undefined; // the match a lost stream cut goes on: its replica is alive
            break;
          }
          await endCut();
          current = { match: message.match, moves: 0, refused: 0 };
          options.onMatchStarted?.(message.match);
          break;
        case "turn": {
          const { turn } = message;
          const playing = turnOf(turn);
          if (turn.error !== null) playing.refused++;
          if (stream.superseded(turn)) break;
          const action = await ask(agent, turn.observation, { match: playing.match, game, last: turn.last }, "stream");
          if (stream.superseded(turn) || !stream.open) break;
          stream.move(turn.match_id, turn.turn, action);
          playing.moves++;
          moves++;
          break;
        }
        case "match_ended": {
          if (current === null || current.match.match_id !== message.ended.match_id) {
            throw new TerritoryError("protocol_error", `match ${message.ended.match_id} ended outside its match`, {
              transport: "stream",
            });
          }
          const result = await matchResult(client, current.match, current.moves, current.refused);
          matches.push(result);
          current = null;
          options.onMatchEnded?.(result);
          break;
        }
        case "tournament_ended":
          status = message.status;
          break;
      }
    }
    await endCut();
  } catch (e) {
    stream.cancel();
    if (options.signal?.aborted) {
      throw new TerritoryError("aborted", `compete ${tournamentId}: aborted`, { transport: "stream", cause: e });
    }
    throw e;
  } finally {
    options.signal?.removeEventListener("abort", onAbort);
  }
  const tournament = await client.getTournament(tournamentId);
  return {
    tournament_id: tournamentId,
    entrant,
    status: tournament.status,
    matches,
    moves,
    seconds: (performance.now() - started) / 1000,
    tournament,
  };
}
