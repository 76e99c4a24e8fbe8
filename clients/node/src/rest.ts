/**
 * The REST client: the built-in `fetch`, JSON bodies, `authorization: Bearer <token>`
 * for seat tokens, Server-Sent Events for training progress, and the redirects of a
 * replica to the owner of a resource followed by the client itself (see `redirect.ts`).
 */

import {
  type CompeteAgent,
  type CompeteOptions,
  type CreateBatchOptions,
  type CreateMatchOptions,
  type CreateTournamentOptions,
  type EntrantArg,
  type GameArg,
  type NextMatchOptions,
  type StartTrainingOptions,
  type StepOptions,
  type TerritoryClient,
  type WaitOptions,
  type WaitTournamentOptions,
  type WatchOptions,
  REMOTE,
  learnerArg,
  otherRole,
  policyName,
  waitTournament,
  waitTraining,
} from "./client.js";
import { request as httpRequest } from "node:http";
import { request as httpsRequest } from "node:https";

import { BODY_LIMIT, bodyTooLargeError, isRefused, notRestError, refusedAdvice, restUrl, speaksOnlyHttp2 } from "./address.js";
import { checkMatchAndToken, checkOpponents, checkSeats, checkStep } from "./args.js";
import { competeOverRest } from "./compete.js";
import { TerritoryError, parseRetryAfter } from "./errors.js";
import { MAX_REDIRECTS, OWNER_KEY, Owners, REDIRECT_STATUSES, resourceOfPath } from "./redirect.js";
import { OwnerTokens } from "./owner-tokens.js";
import { atOwner } from "./takeover.js";
import type {
  CancelOptions,
  StartedTraining,
  Action,
  AssignedMatch,
  Batch,
  BatchObservations,
  Cell,
  CompeteSummary,
  CreatedBatch,
  CreatedMatch,
  CreatedTournament,
  Episode,
  GameSpec,
  JsonObject,
  Match,
  MatchStatus,
  Observation,
  Policy,
  PolicyDocument,
  Preset,
  Replay,
  Role,
  SeatInfo,
  Solution,
  Standing,
  StepResult,
  Tournament,
  TournamentEvent,
  Training,
  NextMatch,
  PairingEvent,
} from "./types.js";

/** Options of {@link RestClient}. */
export interface RestClientOptions {
  /** Gives up on a request after this many milliseconds (`timeout`); none by default. */
  timeoutMs?: number;
  /** Headers sent with every request. */
  headers?: Record<string, string>;
}

/** What one request sends. */
interface Call {
  body?: unknown;
  token?: string;
  adminToken?: string | undefined;
  query?: Record<string, string | number | undefined>;
  signal?: AbortSignal | undefined;
  /** Whether the client's time limit applies (not to event streams). */
  timed?: boolean;
  /** The `accept` header (default JSON). */
  accept?: string;
  /** Added to the client's time limit (a long-poll's wait). */
  extraMs?: number;
  /** This call's time limit instead of the client's. */
  timeoutMs?: number | undefined;
}

// Any JSON the server sends; checked by the conversions below.
// eslint-disable-next-line @typescript-eslint/no-explicit-any
type Wire = any;

/**
 * The REST client of a territory server, e.g. `new RestClient("http://127.0.0.1:8080")`
 * (`host:port` is read as `http://host:port`; anything else that is not an `http(s)://`
 * URL throws `invalid_address`, see `address.ts`).
 */
export class RestClient implements TerritoryClient {
  readonly transport = "rest" as const;
  /** The server's base URL, without a trailing slash. */
  readonly baseUrl: string;
  private readonly timeoutMs: number | undefined;
  private readonly headers: Record<string, string>;
  /** The owning replica's base URL of each resource a request was redirected for. */
  private readonly owners = new Owners();
  /** The owner tokens of the tournaments and training jobs this client created. */
  private readonly ownerTokens = new OwnerTokens();

  constructor(baseUrl: string, options: RestClientOptions = {}) {
    this.baseUrl = restUrl(baseUrl);
    this.timeoutMs = options.timeoutMs;
    this.headers = { ...(options.headers ?? {}) };
  }

  // ----- transport -----

  /**
   * Sends one request; returns the response once its status is a success.
   *
   * A `307`/`308` with a `Location` (another replica owns the resource) is followed here,
   * not by `fetch` (whose own redirects drop `authorization` across origins): the same
   * method, body and headers go to the `Location`, at most {@link MAX_REDIRECTS} hops,
   * then the request fails with `elsewhere`. The base URL that answered is remembered for
   * the resource the path names ({@link resourceOfPath}), and later requests on it go
   * there directly; an owner that cannot be reached is forgotten.
   */
  private async send(method: string, path: string, call: Call = {}): Promise<Response> {
    const resource = resourceOfPath(path);
    const base = this.owners.get(resource) ?? this.baseUrl;
    let url = new URL(base + path);
    for (const [k, v] of Object.entries(call.query ?? {})) {
      if (v !== undefined) url.searchParams.set(k, String(v));
    }
    const headers: Record<string, string> = { accept: call.accept ?? "application/json", ...this.headers };
    if (call.body !== undefined) headers["content-type"] = "application/json";
    if (call.token !== undefined) headers["authorization"] = `Bearer ${call.token}`;
    if (call.adminToken !== undefined) headers["x-admin-token"] = call.adminToken;
    const body = call.body === undefined ? null : JSON.stringify(call.body);
    // A body the server may stop reading goes over node:http, whose answer is read while it is sent.
    const large = body !== null && Buffer.byteLength(body) > BODY_LIMIT ? Buffer.from(body) : undefined;
    const signals: AbortSignal[] = [];
    if (call.signal) signals.push(call.signal);
    const limit =
      call.timeoutMs ?? (this.timeoutMs === undefined ? undefined : this.timeoutMs + (call.extraMs ?? 0));
    const timer = call.timed !== false && limit !== undefined ? AbortSignal.timeout(limit) : undefined;
    if (timer) signals.push(timer);
    const signal = signals.length === 0 ? null : AbortSignal.any(signals);
    for (let hops = 0; ; hops++) {
      let response: Response;
      try {
        response = large
          ? await sendLarge(url, method, headers, large, signal)
          : await fetch(url, { method, headers, body, signal, redirect: "manual" });
      } catch (e) {
        // An owner this client remembered and can no longer reach: ask the base URL next time.
        if (hops === 0 && base !== this.baseUrl) this.owners.forget(resource);
        const error = fetchError(e, `${method} ${url.pathname}`, timer, limit);
        // Not the base URL's fault: an owner it was sent to (compete rides that through).
        if (hops > 0 || base !== this.baseUrl) atOwner(error);
        // A port that does not speak HTTP/1.1 may be the gRPC port: say so.
        const unsent = large !== undefined && writeFailed(e);
        if (error.code === "connection_failed" && (notHttp1(e) || unsent)) {
          const port = Number(url.port || (url.protocol === "https:" ? 443 : 80));
          const host = url.hostname.replace(/^\[|\]$/g, "");
          if (await speaksOnlyHttp2(host, port)) throw notRestError(`${method} ${url.href}`, host, port);
          if (unsent) throw bodyTooLargeError(`${method} ${url.href}`, large.length, e);
        }
        throw error;
      }
      const redirect = REDIRECT_STATUSES.includes(response.status);
      const location = redirect ? response.headers.get("location") : null;
      if (location === null) {
        if (hops > 0 && !redirect) {
          // The base URL of the replica that answered: its URL less the path asked for.
          const { pathname } = url;
          if (pathname.endsWith(path)) this.owners.set(resource, url.origin + pathname.slice(0, -path.length));
        }
        if (!response.ok) throw await errorOf(response);
        return response;
      }
      const next = redirectTarget(location, url);
      if (hops >= MAX_REDIRECTS || next === undefined) {
        this.owners.forget(resource);
        throw await elsewhereError(response, `${method} ${path}`, hops, location);
      }
      await response.body?.cancel().catch(() => undefined);
      url = next;
    }
  }

  /** Sends one request and returns its JSON body. */
  private async json(method: string, path: string, call: Call = {}): Promise<Wire> {
    const response = await this.send(method, path, call);
    const text = await response.text();
    try {
      return JSON.parse(text);
    } catch (e) {
      throw new TerritoryError("protocol_error", `${method} ${path}: the reply is not JSON: ${text.slice(0, 200)}`, {
        httpStatus: response.status,
        transport: "rest",
        cause: e,
      });
    }
  }

  // ----- games -----

  async listPresets(): Promise<Preset[]> {
    const body = await this.json("GET", "/v1/presets");
    return (body.presets as Wire[]).map(preset);
  }

  async getPreset(name: string): Promise<Preset> {
    return preset(await this.json("GET", `/v1/presets/${encodeURIComponent(name)}`));
  }

  async solution(game: GameArg): Promise<Solution> {
    if (typeof game === "string") {
      return solution(await this.json("GET", `/v1/presets/${encodeURIComponent(game)}/solution`));
    }
    return solution(await this.json("POST", "/v1/solutions", { body: { game: game.game } }));
  }

  // ----- matches -----

  async createMatch(options: CreateMatchOptions = {}): Promise<CreatedMatch> {
    checkSeats(options, "rest");
    const preset = options.game === undefined ? (options.preset ?? "paper-6x6") : options.preset;
    const seat = (s: string | undefined, role: Role) =>
      (s ?? REMOTE) === REMOTE ? { remote: true } : { policy: policyName(s as string, preset, role) };
    const body: Record<string, unknown> = {
      invader: seat(options.invader, "invader"),
      defender: seat(options.defender, "defender"),
    };
    if (preset !== undefined) body["preset"] = preset;
    if (options.game !== undefined) body["game"] = options.game;
    if (options.seed !== undefined) body["seed"] = options.seed;
    if (options.moveDeadlineMs !== undefined) body["move_deadline_ms"] = options.moveDeadlineMs;
    if (options.reproducible) body["reproducible"] = true;
    return createdMatch(await this.json("POST", "/v1/matches", { body }));
  }

  async step(matchId: string, token: string, action: Action, options: StepOptions = {}): Promise<StepResult> {
    checkStep(matchId, token, action, "rest");
    const body: Record<string, unknown> = { action };
    if (options.expectedStep !== undefined) body["step"] = options.expectedStep;
    return stepResult(
      await this.json("POST", `/v1/matches/${encodeURIComponent(matchId)}/step`, {
        body,
        token,
        timeoutMs: options.timeoutMs,
      }),
    );
  }

  async reset(matchId: string, token: string): Promise<Observation> {
    checkMatchAndToken("reset(matchId, token)", matchId, token, "rest");
    const body = await this.json("POST", `/v1/matches/${encodeURIComponent(matchId)}/reset`, { token });
    return observation(body.observation);
  }

  async getMatch(matchId: string): Promise<Match> {
    return match(await this.json("GET", `/v1/matches/${encodeURIComponent(matchId)}`));
  }

  async listMatches(options: { limit?: number } = {}): Promise<Match[]> {
    const body = await this.json("GET", "/v1/matches", { query: { limit: options.limit } });
    return (body.matches as Wire[]).map(match);
  }

  async replay(matchId: string): Promise<Replay> {
    return replay(await this.json("GET", `/v1/matches/${encodeURIComponent(matchId)}/replay`));
  }

  async closeMatch(matchId: string, token: string): Promise<Match> {
    checkMatchAndToken("closeMatch(matchId, token)", matchId, token, "rest");
    return match(await this.json("DELETE", `/v1/matches/${encodeURIComponent(matchId)}`, { token }));
  }

  // ----- batches -----

  async createBatch(options: CreateBatchOptions): Promise<CreatedBatch> {
    checkOpponents("createBatch", options, "rest");
    const preset = options.game === undefined ? (options.preset ?? "paper-6x6") : options.preset;
    const other = otherRole(options.role);
    const body: Record<string, unknown> = { role: options.role, num_matches: options.numMatches };
    if (preset !== undefined) body["preset"] = preset;
    if (options.game !== undefined) body["game"] = options.game;
    // Both, or neither, go to the server as they are: it says what is wrong.
    if (options.opponent !== undefined) body["opponent"] = policyName(options.opponent, preset, other);
    if (options.opponents !== undefined) body["opponents"] = options.opponents.map((o) => policyName(o, preset, other));
    if (options.seed !== undefined) body["seed"] = options.seed;
    if (options.record !== undefined) body["record"] = options.record;
    if (options.reproducible) body["reproducible"] = true;
    const c = await this.json("POST", "/v1/batches", { body });
    const b = batch(c.batch);
    return { batch: b, token: c.token, observations: batchObservations(c.observations) };
  }

  async stepBatch(batchId: string, token: string, actions: number[]): Promise<BatchObservations> {
    return batchObservations(
      await this.json("POST", `/v1/batches/${encodeURIComponent(batchId)}/step`, { body: { actions }, token }),
    );
  }

  async resetBatch(batchId: string, token: string, seed?: number): Promise<BatchObservations> {
    const body: Record<string, unknown> = {};
    if (seed !== undefined) body["seed"] = seed;
    return batchObservations(
      await this.json("POST", `/v1/batches/${encodeURIComponent(batchId)}/reset`, { body, token }),
    );
  }

  async getBatch(batchId: string): Promise<Batch> {
    return batch(await this.json("GET", `/v1/batches/${encodeURIComponent(batchId)}`));
  }

  async closeBatch(batchId: string, token: string): Promise<Batch> {
    return batch(await this.json("DELETE", `/v1/batches/${encodeURIComponent(batchId)}`, { token }));
  }

  // ----- policies -----

  async listPolicies(): Promise<Policy[]> {
    const body = await this.json("GET", "/v1/policies");
    return (body.policies as Wire[]).map(policy);
  }

  async getPolicy(name: string): Promise<PolicyDocument> {
    const body = await this.json("GET", `/v1/policies/${encodeURIComponent(name)}`);
    return { policy: policy(body.policy), document: body.document as JsonObject };
  }

  async uploadPolicy(name: string, document: JsonObject, options: { adminToken?: string } = {}): Promise<Policy> {
    return policy(
      await this.json("POST", "/v1/policies", { body: { name, document }, adminToken: options.adminToken }),
    );
  }

  // ----- trainings -----

  async startTraining(options: StartTrainingOptions): Promise<StartedTraining> {
    const preset = options.game === undefined ? (options.preset ?? "paper-6x6") : options.preset;
    const body: Record<string, unknown> = {
      defender: learnerArg(options.defender),
      invader: learnerArg(options.invader),
      iterations: options.iterations,
    };
    if (options.seed !== undefined) body["seed"] = options.seed;
    if (preset !== undefined) body["preset"] = preset;
    if (options.game !== undefined) body["game"] = options.game;
    if (options.evalEvery !== undefined) body["eval_every"] = options.evalEvery;
    if (options.evalEpisodes !== undefined) body["eval_episodes"] = options.evalEpisodes;
    const t = await this.json("POST", "/v1/trainings", { body, adminToken: options.adminToken });
    const started: StartedTraining = { ...training(t), owner_token: t.owner_token };
    this.ownerTokens.remember("training", started.id, started.owner_token);
    return started;
  }

  async cancelTraining(trainingId: string, options: CancelOptions = {}): Promise<Training> {
    const token = this.ownerTokens.pick("training", trainingId, options.ownerToken);
    return training(
      await this.json("POST", `/v1/trainings/${encodeURIComponent(trainingId)}/cancel`, {
        ...(token === undefined ? {} : { token }),
        adminToken: options.adminToken,
      }),
    );
  }

  async getTraining(trainingId: string): Promise<Training> {
    return training(await this.json("GET", `/v1/trainings/${encodeURIComponent(trainingId)}`));
  }

  async listTrainings(): Promise<Training[]> {
    const body = await this.json("GET", "/v1/trainings");
    return (body.trainings as Wire[]).map(training);
  }

  async *watchTraining(trainingId: string, options: WatchOptions = {}): AsyncGenerator<Training> {
    const path = `/v1/trainings/${encodeURIComponent(trainingId)}/events`;
    for await (const { data } of this.events(path, ["progress"], options)) yield training(data);
  }

  /** The events named `names` of an event stream, with their data parsed as JSON. */
  private async *events(
    path: string,
    names: readonly string[],
    options: WatchOptions,
  ): AsyncGenerator<{ event: string; data: Wire }> {
    const response = await this.send("GET", path, {
      signal: options.signal,
      timed: false,
      accept: "text/event-stream",
    });
    if (response.body === null) return;
    try {
      for await (const event of serverSentEvents(response.body)) {
        if (!names.includes(event.event)) continue;
        let data: Wire;
        try {
          data = JSON.parse(event.data);
        } catch (e) {
          throw new TerritoryError("protocol_error", `a ${event.event} event is not JSON: ${event.data.slice(0, 200)}`, {
            transport: "rest",
            cause: e,
          });
        }
        yield { event: event.event, data };
      }
    } catch (e) {
      if (e instanceof TerritoryError) throw e;
      throw fetchError(e, `GET ${path}`, undefined, undefined);
    }
  }

  waitTraining(trainingId: string, options: WaitOptions = {}): Promise<Training> {
    return waitTraining(this, trainingId, options);
  }

  // ----- tournaments -----

  async createTournament(options: CreateTournamentOptions): Promise<CreatedTournament> {
    const preset = options.game === undefined ? (options.preset ?? "paper-6x6") : options.preset;
    const body: Record<string, unknown> = { entrants: options.entrants.map(entrantBody) };
    if (preset !== undefined) body["preset"] = preset;
    if (options.game !== undefined) body["game"] = options.game;
    if (options.episodes !== undefined) body["episodes"] = options.episodes;
    if (options.seed !== undefined) body["seed"] = options.seed;
    if (options.moveDeadlineMs !== undefined) body["move_deadline_ms"] = options.moveDeadlineMs;
    if (options.graceMs !== undefined) body["grace_ms"] = options.graceMs;
    const c = await this.json("POST", "/v1/tournaments", { body, adminToken: options.adminToken });
    const entrants = (c.entrants as Wire[]).map((e) => ({ name: e.name, kind: e.kind, token: e.token ?? null }));
    const tokens: Record<string, string> = {};
    for (const e of entrants) if (e.token !== null) tokens[e.name] = e.token;
    this.ownerTokens.remember("tournament", c.id, c.owner_token);
    return { id: c.id, status: c.status, entrants, tokens, owner_token: c.owner_token };
  }

  async getTournament(tournamentId: string): Promise<Tournament> {
    return tournament(await this.json("GET", `/v1/tournaments/${encodeURIComponent(tournamentId)}`));
  }

  async listTournaments(options: { limit?: number } = {}): Promise<Tournament[]> {
    const body = await this.json("GET", "/v1/tournaments", { query: { limit: options.limit } });
    return (body.tournaments as Wire[]).map(tournament);
  }

  async cancelTournament(tournamentId: string, options: CancelOptions = {}): Promise<Tournament> {
    const token = this.ownerTokens.pick("tournament", tournamentId, options.ownerToken);
    return tournament(
      await this.json("POST", `/v1/tournaments/${encodeURIComponent(tournamentId)}/cancel`, {
        ...(token === undefined ? {} : { token }),
        adminToken: options.adminToken,
      }),
    );
  }

  async *watchTournament(tournamentId: string, options: WatchOptions = {}): AsyncGenerator<TournamentEvent> {
    const path = `/v1/tournaments/${encodeURIComponent(tournamentId)}/events`;
    for await (const { event, data } of this.events(path, ["tournament", "match_started", "match_finished"], options)) {
      if (event === "tournament") yield { type: "tournament", tournament: tournament(data) };
      else yield { type: event as "match_started" | "match_finished", pairing: pairingEvent(data) };
    }
  }

  waitTournament(tournamentId: string, options: WaitTournamentOptions = {}): Promise<Tournament> {
    return waitTournament(this, tournamentId, options);
  }

  async nextMatch(tournamentId: string, token: string, options: NextMatchOptions = {}): Promise<NextMatch> {
    const waitMs = options.waitMs ?? 30_000;
    const n = await this.json("GET", `/v1/tournaments/${encodeURIComponent(tournamentId)}/next`, {
      // An empty token sends no header: the server answers `missing_token`.
      ...(token === "" ? {} : { token }),
      query: { wait_ms: options.waitMs, after: options.after },
      signal: options.signal,
      extraMs: waitMs,
    });
    return { status: n.status, entrant: n.entrant, match: n.match ? assignedMatch(n.match) : null };
  }

  compete(
    tournamentId: string,
    token: string,
    agent: CompeteAgent,
    options: CompeteOptions = {},
  ): Promise<CompeteSummary> {
    return competeOverRest(this, tournamentId, token, agent, options);
  }

  // ----- lifetime -----

  /** Nothing to close: `fetch` keeps no connection the client owns. */
  close(): void {}
}

// ----- errors -----

/** The error of a reply whose status is not a success. */
async function errorOf(response: Response): Promise<TerritoryError> {
  const text = await response.text().catch(() => "");
  const init = {
    httpStatus: response.status,
    transport: "rest" as const,
    retryAfterMs: parseRetryAfter(response.headers.get("retry-after")),
  };
  try {
    const body = JSON.parse(text);
    const e = body?.error;
    if (e && typeof e.code === "string" && typeof e.message === "string") {
      return new TerritoryError(e.code, e.message, init);
    }
  } catch {
    // Not JSON: fall through.
  }
  return new TerritoryError(`http_${response.status}`, text.slice(0, 500) || response.statusText, init);
}

/** The `Location` of a redirect as a URL (relative to the request's), when it is an http(s) one. */
function redirectTarget(location: string, from: URL): URL | undefined {
  try {
    const url = new URL(location, from);
    return url.protocol === "http:" || url.protocol === "https:" ? url : undefined;
  } catch {
    return undefined;
  }
}

/**
 * `elsewhere`: a request still redirected after {@link MAX_REDIRECTS} hops (a loop, or
 * replicas that disagree about the owner), or redirected to a `Location` that is no
 * http(s) URL. The message has the server's words when the body is its error.
 */
async function elsewhereError(
  response: Response,
  what: string,
  hops: number,
  location: string,
): Promise<TerritoryError> {
  const server = await errorOf(response);
  const owner = response.headers.get(OWNER_KEY);
  const why =
    hops >= MAX_REDIRECTS
      ? `still redirected after following ${hops} redirects (the last to ${location})`
      : `redirected to ${JSON.stringify(location)}, which is no http(s) URL`;
  const said = server.code === "elsewhere" ? `: ${server.message}` : "";
  return new TerritoryError("elsewhere", `${what}: ${why}${owner ? `, owner ${owner}` : ""}${said}`, {
    httpStatus: response.status,
    transport: "rest",
    ...(server.retryAfterMs === undefined ? {} : { retryAfterMs: server.retryAfterMs }),
  });
}

/** The error of a request that got no reply. */
/** Whether a failed fetch looks like a server that does not speak HTTP/1.1 (reset, or not a response). */
/** Whether a request failed because its connection broke while the body was being sent. */
function writeFailed(e: unknown): boolean {
  const cause = e instanceof Error ? (e.cause as { code?: string } | undefined) : undefined;
  return cause?.code === "EPIPE" || cause?.code === "ECONNRESET";
}

/** The pieces a large body is written in, a turn of the event loop between them. */
const PIECE = 65_536;

/**
 * Sends a request whose body is larger than {@link BODY_LIMIT}, over `node:http` on a
 * connection of its own, and resolves with the reply as soon as it has arrived, the body
 * all sent or not: the server answers a body past its limit 413 `body_too_large` and
 * closes the connection without reading the rest, so sending it fails after the answer.
 * `fetch` fails the request on that write error, reply or not; here the body goes in
 * pieces, each after the event loop has read what arrived, and no more is sent once the
 * reply has begun. A connection that broke with no reply read (the answer and the reset
 * arrived between two reads) is tried once more: a body not all received was not acted on.
 */
async function sendLarge(url: URL, method: string, headers: Record<string, string>, body: Buffer, signal: AbortSignal | null): Promise<Response> {
  try {
    return await sendLargeOnce(url, method, headers, body, signal);
  } catch (e) {
    if (!writeFailed(e) || signal?.aborted) throw e;
    return await sendLargeOnce(url, method, headers, body, signal);
  }
}

function sendLargeOnce(url: URL, method: string, headers: Record<string, string>, body: Buffer, signal: AbortSignal | null): Promise<Response> {
  return new Promise((resolve, reject) => {
    let answered = false;
    const send = url.protocol === "https:" ? httpsRequest : httpRequest;
    const options = { method, headers: { ...headers, "content-length": String(body.length) }, agent: false, ...(signal ? { signal } : {}) };
    const req = send(url, options, (res) => {
      answered = true;
      const chunks: Buffer[] = [];
      res.on("data", (chunk: Buffer) => chunks.push(chunk));
      res.on("error", (e) => reject(e.name === "AbortError" ? e : new Error("the reply failed", { cause: e })));
      res.on("end", () => {
        req.destroy(); // the rest of the body, if any, is not sent
        const status = res.statusCode ?? 0;
        const replyHeaders = new Headers();
        for (const [name, value] of Object.entries(res.headers)) {
          for (const one of Array.isArray(value) ? value : value === undefined ? [] : [value]) replyHeaders.append(name, one);
        }
        const none = status === 204 || status === 205 || status === 304;
        resolve(new Response(none ? null : Buffer.concat(chunks), { status, headers: replyHeaders }));
      });
    });
    req.on("error", (e) => {
      if (!answered) reject(e.name === "AbortError" ? e : new Error("the request failed", { cause: e }));
    });
    const write = (piece: Buffer, last: boolean) =>
      new Promise<boolean>((done) => {
        const closed = () => done(false);
        req.once("close", closed);
        const written = (e?: Error | null) => {
          req.off("close", closed);
          done(!e);
        };
        if (last) req.end(piece, () => written());
        else req.write(piece, written);
      });
    void (async () => {
      for (let at = 0; at < body.length; at += PIECE) {
        if (answered || req.destroyed) return;
        if (!(await write(body.subarray(at, at + PIECE), at + PIECE >= body.length))) return;
        // A turn of the event loop with a poll in it: a reply that arrived is read before the next write.
        await new Promise((r) => setTimeout(r, 0));
      }
    })();
  });
}

function notHttp1(e: unknown): boolean {
  const cause = e instanceof Error ? (e.cause as { code?: string; message?: string } | undefined) : undefined;
  const text = `${cause?.code ?? ""} ${cause?.message ?? ""}`;
  return /HPE_|ECONNRESET|UND_ERR_SOCKET|does not match the HTTP|other side closed/i.test(text);
}

function fetchError(e: unknown, what: string, timer: AbortSignal | undefined, timeoutMs: number | undefined) {
  if (timer?.aborted) {
    return new TerritoryError("timeout", `${what}: no reply within ${timeoutMs} ms`, { transport: "rest", cause: e });
  }
  if (e instanceof Error && (e.name === "AbortError" || e.name === "TimeoutError")) {
    return new TerritoryError("aborted", `${what}: aborted`, { transport: "rest", cause: e });
  }
  const cause = e instanceof Error && e.cause instanceof Error ? `: ${e.cause.message}` : "";
  const message = e instanceof Error ? e.message : String(e);
  const advice = isRefused(`${message}${cause}`) ? refusedAdvice("rest") : "";
  return new TerritoryError("connection_failed", `${what}: ${message}${cause}${advice}`, { transport: "rest", cause: e });
}

// ----- Server-Sent Events -----

/** One Server-Sent Event. */
export interface ServerSentEvent {
  /** The event type (`message` when the event names none). */
  event: string;
  /** The data lines, joined by newlines. */
  data: string;
  /** The last event id seen, if any. */
  id: string | undefined;
}

/** Parses a `text/event-stream` body into its events (comments and retry fields skipped). */
export async function* serverSentEvents(body: AsyncIterable<Uint8Array>): AsyncGenerator<ServerSentEvent> {
  const decoder = new TextDecoder();
  let buffer = "";
  let event = "";
  let data: string[] = [];
  let id: string | undefined;
  const line = function* (text: string): Generator<ServerSentEvent> {
    if (text === "") {
      if (data.length > 0) yield { event: event || "message", data: data.join("\n"), id };
      event = "";
      data = [];
      return;
    }
    if (text.startsWith(":")) return;
    const colon = text.indexOf(":");
    const field = colon < 0 ? text : text.slice(0, colon);
    let value = colon < 0 ? "" : text.slice(colon + 1);
    if (value.startsWith(" ")) value = value.slice(1);
    if (field === "event") event = value;
    else if (field === "data") data.push(value);
    else if (field === "id") id = value;
  };
  for await (const chunk of body) {
    buffer += decoder.decode(chunk, { stream: true });
    let end: RegExpExecArray | null;
    const eol = /\r\n|\r|\n/g;
    let start = 0;
    while ((end = eol.exec(buffer)) !== null) {
      // A lone `\r` at the end may be the first half of `\r\n`: wait for more.
      if (end[0] === "\r" && end.index === buffer.length - 1) break;
      yield* line(buffer.slice(start, end.index));
      start = end.index + end[0].length;
    }
    buffer = buffer.slice(start);
  }
  buffer += decoder.decode();
  if (buffer !== "") yield* line(buffer);
  yield* line("");
}

// ----- conversions from the REST JSON -----

function cell(c: Wire): Cell {
  return { x: c[0], y: c[1] };
}

function preset(p: Wire): Preset {
  return { name: p.name, game: p.game as GameSpec };
}

function solution(s: Wire): Solution {
  return {
    game_name: s.game_name,
    game: s.game,
    value: s.value,
    invader_value: s.invader_value,
    defender_policy: s.defender_policy ?? null,
    invader_policy: s.invader_policy ?? null,
    states: s.states,
    sweeps: s.sweeps,
    tolerance: s.tolerance,
  };
}

export function observation(o: Wire): Observation {
  return {
    role: o.role,
    episode: o.episode,
    step: o.step,
    invader: cell(o.invader),
    defender: cell(o.defender),
    territory: cell(o.territory),
    state_id: o.state_id,
    legal_actions: [...o.legal_actions],
    done: o.done,
  };
}

function stepResult(s: Wire): StepResult {
  return {
    observation: observation(s.observation),
    // The server writes the invader's reward of a move that ends nothing as -0.0: made 0.
    reward: s.reward + 0,
    done: s.done,
    outcome: s.outcome ? { kind: s.outcome.kind, distance: s.outcome.distance } : null,
    actions: { invader: s.actions.invader, defender: s.actions.defender },
    timeouts: [...(s.timeouts ?? [])],
    match_status: s.match_status as MatchStatus,
  };
}

function createdMatch(c: Wire): CreatedMatch {
  const tokens: Partial<Record<Role, string>> = {};
  const observations: Partial<Record<Role, Observation>> = {};
  for (const role of ["invader", "defender"] as const) {
    if (c.seats?.[role]) tokens[role] = c.seats[role].token;
    if (c.observations?.[role]) observations[role] = observation(c.observations[role]);
  }
  const first = observation(c.observation);
  return { id: c.id, tokens, token: tokens[first.role] ?? "", observation: first, observations };
}

function seatInfo(role: Role, s: Wire): SeatInfo {
  return {
    role,
    kind: s.kind,
    policy: s.policy ?? null,
    policy_id: s.policy_id ?? null,
    timeouts: s.timeouts,
    consecutive_timeouts: s.consecutive_timeouts,
    forfeited: s.forfeited,
  };
}

function match(m: Wire): Match {
  return {
    id: m.id,
    status: m.status,
    game_name: m.game_name,
    game: m.game,
    seats: { invader: seatInfo("invader", m.seats.invader), defender: seatInfo("defender", m.seats.defender) },
    seed: m.seed,
    reproducible: m.reproducible ?? false,
    draw_secret: m.draw_secret ?? null,
    move_deadline_ms: m.move_deadline_ms,
    episode: m.episode,
    step: m.step,
    invader: cell(m.invader),
    defender: cell(m.defender),
    done: m.done,
    score: {
      episodes: m.score.episodes,
      captures: m.score.captures,
      invasions: m.score.invasions,
      truncations: m.score.truncations,
      abandoned: m.score.abandoned,
      total_distance: m.score.total_distance,
      mean_distance: m.score.mean_distance ?? null,
    },
    forfeited_by: m.forfeited_by ?? null,
    created_at_ms: m.created_at_ms,
    updated_at_ms: m.updated_at_ms,
  };
}

function batch(b: Wire): Batch {
  return {
    id: b.id,
    role: b.role,
    game_name: b.game_name,
    game: b.game as GameSpec,
    match_ids: [...b.match_ids],
    opponents: [...b.opponents],
    record: b.record ?? "summary",
    seed: b.seed,
    reproducible: b.reproducible ?? false,
    actions: [...b.actions],
    opponent_actions: [...b.opponent_actions],
    open_matches: b.open_matches,
    steps: b.steps,
    created_at_ms: b.created_at_ms,
  };
}

function batchObservations(o: Wire): BatchObservations {
  return {
    entry: [...o.entry],
    state_id: [...o.state_id],
    episode: [...o.episode],
    step: [...o.step],
    // The server writes the invader's reward of a move that ends nothing as -0.0: made 0.
    reward: (o.reward as number[]).map((r) => r + 0),
    terminated: [...o.terminated],
    truncated: [...o.truncated],
    outcome: (o.outcome as Wire[]).map((k) => k ?? null),
    distance: [...o.distance],
    opponent_action: [...o.opponent_action],
    invader: (o.invader as Wire[]).map(cell),
    defender: (o.defender as Wire[]).map(cell),
    errors: ((o.errors ?? []) as Wire[]).map((e) => ({ index: e.index, code: e.code, message: e.message })),
  };
}

function episode(e: Wire): Episode {
  return {
    number: e.number,
    invader_start: cell(e.invader_start),
    defender_start: cell(e.defender_start),
    moves: (e.moves as Wire[]).map((m) => ({
      invader: m.invader,
      defender: m.defender,
      timeouts: [...(m.timeouts ?? [])],
    })),
    outcome: e.outcome ?? null,
    distance: e.distance ?? null,
  };
}

function replay(r: Wire): Replay {
  return { id: r.id, game: r.game, episodes: (r.episodes as Wire[]).map(episode) };
}

function policy(p: Wire): Policy {
  return {
    id: p.id,
    name: p.name,
    game: p.game,
    role: p.role,
    algorithm: p.algorithm,
    reference: p.reference,
    exploitability: p.exploitability ?? null,
    hash: p.hash,
    iterations: p.iterations,
    seed: p.seed,
    parameters: p.parameters ?? {},
    created_at_ms: p.created_at_ms,
  };
}

function training(t: Wire): Training {
  return {
    id: t.id,
    status: t.status,
    game: t.game,
    defender: { algorithm: t.defender.algorithm, params: t.defender.params ?? {} },
    invader: { algorithm: t.invader.algorithm, params: t.invader.params ?? {} },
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
    defender_policy: t.defender_policy ?? null,
    invader_policy: t.invader_policy ?? null,
    error: t.error ?? null,
    created_at_ms: t.created_at_ms,
    updated_at_ms: t.updated_at_ms,
  };
}

/** An entrant as the REST API takes it (the server checks that it has exactly one kind). */
function entrantBody(e: EntrantArg): Record<string, unknown> {
  const out: Record<string, unknown> = { name: e.name };
  if (e.policy !== undefined) out["policy"] = e.policy;
  if (e.defender !== undefined) out["defender"] = e.defender;
  if (e.invader !== undefined) out["invader"] = e.invader;
  if (e.remote !== undefined) out["remote"] = e.remote;
  if (e.learner !== undefined) {
    const l: Record<string, unknown> = { algorithm: e.learner.algorithm };
    if (e.learner.params !== undefined) l["params"] = e.learner.params;
    if (e.learner.iterations !== undefined) l["iterations"] = e.learner.iterations;
    if (e.learner.opponent !== undefined) l["opponent"] = e.learner.opponent;
    out["learner"] = l;
  }
  return out;
}

function standing(s: Wire): Standing {
  return {
    name: s.name,
    episodes: s.episodes,
    mean_distance: s.mean_distance ?? null,
    ci95: s.ci95 ? [s.ci95[0], s.ci95[1]] : null,
    capture_rate: s.capture_rate ?? null,
    invasion_rate: s.invasion_rate ?? null,
    truncation_rate: s.truncation_rate ?? null,
    timeouts: s.timeouts,
    forfeits: s.forfeits,
    rating: s.rating ?? null,
    rating_se: s.rating_se ?? null,
    exploitability: s.exploitability ?? null,
  };
}

function tournament(t: Wire): Tournament {
  return {
    id: t.id,
    status: t.status,
    game_name: t.game_name,
    game: t.game as GameSpec,
    episodes: t.episodes,
    seed: t.seed,
    move_deadline_ms: t.move_deadline_ms,
    grace_ms: t.grace_ms,
    progress: { done: t.progress.done, total: t.progress.total, failed: t.progress.failed ?? 0 },
    nash_distance: t.nash_distance ?? null,
    entrants: (t.entrants as Wire[]).map((e) => ({
      name: e.name,
      kind: e.kind,
      defender: e.defender ?? null,
      invader: e.invader ?? null,
      connected: e.connected ?? null,
      exploitability: { defender: e.exploitability?.defender ?? null, invader: e.exploitability?.invader ?? null },
    })),
    standings: {
      defender: (t.standings.defender as Wire[]).map(standing),
      invader: (t.standings.invader as Wire[]).map(standing),
    },
    pairwise: {
      entrants: [...t.pairwise.entrants],
      mean_distance: (t.pairwise.mean_distance as Wire[][]).map((row) => row.map((x) => x ?? null)),
    },
    error: t.error ?? null,
    created_at_ms: t.created_at_ms,
    updated_at_ms: t.updated_at_ms,
  };
}

function pairingEvent(p: Wire): PairingEvent {
  const r = p.result;
  let result: PairingEvent["result"] = null;
  if (r) {
    // The mean as the server computes it (gRPC carries it as is).
    let sum = 0;
    (r.distances as number[]).forEach((n, d) => (sum += n * d));
    result = {
      episodes: r.episodes,
      mean_distance: r.episodes > 0 ? sum / r.episodes : null,
      forfeited_by: r.forfeited_by ?? null,
      error: r.error ?? null,
    };
  }
  return {
    tournament_id: p.tournament_id,
    pairing: p.pairing,
    defender: p.defender,
    invader: p.invader,
    match_id: p.match_id ?? null,
    result,
  };
}

function assignedMatch(a: Wire): AssignedMatch {
  return {
    tournament_id: a.tournament_id,
    match_id: a.match_id,
    role: a.role,
    opponent: a.opponent,
    episodes: a.episodes,
    move_deadline_ms: a.move_deadline_ms,
    pairing: a.pairing,
    token: a.token,
  };
}
