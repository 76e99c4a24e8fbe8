/**
 * The gRPC client: `@grpc/grpc-js` with `territory.proto` loaded at run time by
 * `@grpc/proto-loader` (see {@link findProto}); seat tokens in the `authorization`
 * metadata, the admin token in `x-admin-token`; the `Play` stream as a {@link PlaySession}.
 *
 * A replica that does not own a match, batch or tournament fails a call about it with
 * UNAVAILABLE and the owner's address (`x-territory-owner-grpc`, see `redirect.ts`): a
 * unary call is then sent once more to the owner, and a stream that fails so before or
 * at its first answer is opened there again with the same first message. A stream that
 * fails after its first answer is not moved, and a second redirect is not followed.
 */

import * as grpc from "@grpc/grpc-js";

import {
  type CompeteAgent,
  type CompeteOptions,
  type CreateBatchOptions,
  type CreateMatchOptions,
  type CreateTournamentOptions,
  type GameArg,
  type NextMatchOptions,
  type StartTrainingOptions,
  type StepOptions,
  type TerritoryClient,
  type WaitOptions,
  type WaitTournamentOptions,
  type WatchOptions,
  REMOTE,
  policyName,
  waitTournament,
  waitTraining,
} from "./client.js";
import { grpcAddress } from "./address.js";
import { checkMatchAndToken, checkOpponents, checkSeats, checkStep } from "./args.js";
import { competeOverStreams } from "./compete.js";
import { CompeteStream } from "./compete-stream.js";
import { TerritoryError } from "./errors.js";
import {
  type Auth,
  type Wire,
  actionValue,
  batch,
  createdMatch,
  entrant,
  grpcError,
  invalid,
  isServiceError,
  learner,
  ownerOf,
  match,
  metadata,
  observation,
  parseJson,
  policy,
  portHint,
  preset,
  replay,
  selector,
  solution,
  stepResult,
  tournament,
  tournamentEvent,
  tournamentStatus,
  training,
} from "./grpc-wire.js";
import { PlaySession, type PlayOptions } from "./play.js";
import { BatchSession, type PlayBatchOptions, isJoin } from "./play-batch.js";
import { type ServiceConstructor, type TerritoryServices, findProto, loadServices } from "./proto.js";
import { Owners, resourceKey } from "./redirect.js";
import { OwnerTokens } from "./owner-tokens.js";
import { atOwner } from "./takeover.js";
import type {
  CancelOptions,
  StartedTraining,
  Action,
  Batch,
  BatchObservations,
  CompeteSummary,
  CreatedBatch,
  CreatedMatch,
  CreatedTournament,
  EntrantKind,
  JsonObject,
  Match,
  NextMatch,
  Observation,
  Policy,
  PolicyDocument,
  Preset,
  Replay,
  Role,
  Solution,
  StepResult,
  Tournament,
  TournamentEvent,
  Training,
} from "./types.js";

/** Options of {@link GrpcClient}. */
export interface GrpcClientOptions {
  /** The proto file to load (see {@link findProto} for where it is looked for otherwise). */
  protoPath?: string;
  /** Channel credentials (default: insecure, for `host:port` of a plain-text server). */
  credentials?: grpc.ChannelCredentials;
  /** Gives up on a unary call after this many milliseconds (DEADLINE_EXCEEDED); none by default. */
  timeoutMs?: number;
  /** Extra channel options of grpc-js. */
  channelOptions?: grpc.ChannelOptions;
}

/**
 * The gRPC client of a territory server, e.g. `new GrpcClient("127.0.0.1:50051")` (also
 * `grpc://host:port` or `http://host:port`; anything else throws `invalid_address`, see
 * `address.ts`).
 */
export class GrpcClient implements TerritoryClient {
  readonly transport = "grpc" as const;
  /** The server address, `host:port`. */
  readonly address: string;
  /** The proto file this client loaded. */
  readonly protoPath: string;
  private readonly timeoutMs: number | undefined;
  private readonly services: TerritoryServices;
  private readonly credentials: grpc.ChannelCredentials;
  private readonly channelOptions: grpc.ChannelOptions;
  /** The service clients of each address: this client's own, and the owners it was sent to. */
  private readonly stubs = new Map<string, Stubs>();
  /** The owning replica's gRPC address of each resource a call was redirected for. */
  private readonly owners = new Owners();
  /** The owner tokens of the tournaments and training jobs this client created. */
  private readonly ownerTokens = new OwnerTokens();
  /** The batches {@link createBatch} made, each held open by its `PlayBatch` stream. */
  private readonly held = new Map<string, BatchSession>();
  /** The Matches service client of this client's address (also used by {@link PlaySession}). */
  readonly matches: grpc.Client;

  constructor(address: string, options: GrpcClientOptions = {}) {
    this.address = grpcAddress(address);
    this.protoPath = findProto(options.protoPath);
    this.timeoutMs = options.timeoutMs;
    this.services = loadServices(this.protoPath);
    this.credentials = options.credentials ?? grpc.credentials.createInsecure();
    this.channelOptions = options.channelOptions ?? {};
    this.matches = this.stubsAt(this.address).matches;
  }

  /** The service clients of `address`, made on first use: one channel for all of them. */
  private stubsAt(address: string): Stubs {
    const known = this.stubs.get(address);
    if (known !== undefined) return known;
    const matches = new this.services.Matches(address, this.credentials, this.channelOptions);
    const shared = { ...this.channelOptions, channelOverride: matches.getChannel() };
    const make = (service: ServiceConstructor | undefined) => service && new service(address, this.credentials, shared);
    const stubs: Stubs = {
      matches,
      games: make(this.services.Games) as grpc.Client,
      policies: make(this.services.Policies) as grpc.Client,
      trainings: make(this.services.Trainings) as grpc.Client,
      tournaments: make(this.services.Tournaments),
      batches: make(this.services.Batches),
    };
    this.stubs.set(address, stubs);
    return stubs;
  }

  /** One service's client at `address` (throws when the loaded proto has no such service). */
  private service(name: ServiceName, address: string = this.address): grpc.Client {
    const client = this.stubsAt(address)[name];
    if (client === undefined) {
      const service = name === "batches" ? "Batches" : "Tournaments";
      throw new TerritoryError("protocol_error", `the loaded proto (${this.protoPath}) has no ${service} service`, {
        transport: "grpc",
      });
    }
    return client;
  }

  // ----- transport -----

  /**
   * Runs `attempt` at the address of `resource` (its owner, once a call about it was
   * redirected; else this client's), and once more at the owner that a redirecting status
   * names (UNAVAILABLE with `x-territory-owner-grpc` metadata, see {@link ownerOf}). The
   * owner that answered is remembered for `resource`, or for the resource `created` names
   * in the result (a stream that made a batch); one that cannot be reached (UNAVAILABLE)
   * is forgotten. A second redirect is not followed: its `elsewhere` error is thrown.
   */
  private async redirected<T>(
    resource: string | undefined,
    attempt: (address: string) => Promise<T>,
    created?: (result: T) => string,
  ): Promise<T> {
    const at = this.owners.get(resource) ?? this.address;
    try {
      return await attempt(at);
    } catch (e) {
      const owner = ownerOf(e);
      if (owner === undefined || owner === at) {
        if (at !== this.address && unreachable(e)) this.owners.forget(resource);
        // An owner's failure is not this client's address's (compete rides that through).
        throw at !== this.address ? atOwner(e) : e;
      }
      let result: T;
      try {
        result = await attempt(owner);
      } catch (again) {
        if (unreachable(again)) this.owners.forget(resource);
        else this.owners.set(resource, owner);
        throw atOwner(again);
      }
      this.owners.set(resource ?? created?.(result), owner);
      return result;
    }
  }

  /**
   * One unary call, about `resource` when it names one (`matches/<id>`, ...): redirected
   * once to the owning replica ({@link redirected}); the call's deadline covers both tries.
   */
  private unary(
    service: ServiceName,
    method: string,
    request: object,
    auth: Auth = {},
    timeoutMs: number | undefined = this.timeoutMs,
    resource?: string,
  ): Promise<Wire> {
    const deadline = timeoutMs === undefined ? undefined : new Date(Date.now() + timeoutMs);
    return this.redirected(resource, (address) => this.unaryAt(address, service, method, request, auth, deadline));
  }

  /** One unary call at one address. */
  private unaryAt(
    address: string,
    service: ServiceName,
    method: string,
    request: object,
    auth: Auth,
    deadline: Date | undefined,
  ): Promise<Wire> {
    const client = this.service(service, address);
    const call = (client as unknown as Record<string, Function>)[method];
    if (typeof call !== "function") {
      return Promise.reject(
        new TerritoryError("protocol_error", `the loaded proto has no method ${method}`, { transport: "grpc" }),
      );
    }
    const options: grpc.CallOptions = {};
    if (deadline !== undefined) options.deadline = deadline;
    return new Promise((resolve, reject) => {
      call.call(client, request, metadata(auth), options, (err: grpc.ServiceError | null, response: Wire) => {
        if (err) reject(portHint(grpcError(err, "grpc"), address));
        else resolve(response);
      });
    });
  }

  /**
   * A server stream (`WatchTraining`, `WatchTournament`) about `resource`, each message
   * converted. A stream that fails with a redirect before its first message is opened once
   * more at the owner; after a message has come, a failure ends the iteration with it.
   */
  private async *watch<T>(
    service: ServiceName,
    method: string,
    request: object,
    resource: string,
    what: string,
    signal: AbortSignal | undefined,
    convert: (message: Wire) => T,
  ): AsyncGenerator<T> {
    let at = this.owners.get(resource) ?? this.address;
    for (let tries = 0; ; tries++) {
      const client = this.service(service, at);
      const open = (client as unknown as Record<string, Function>)[method] as Function;
      const call: grpc.ClientReadableStream<Wire> = open.call(client, request, new grpc.Metadata());
      const abort = () => call.cancel();
      if (signal?.aborted) abort();
      signal?.addEventListener("abort", abort, { once: true });
      let received = false;
      try {
        for await (const message of call) {
          received = true;
          yield convert(message);
        }
        return;
      } catch (e) {
        if (signal?.aborted) {
          throw new TerritoryError("aborted", `${what}: aborted`, { transport: "grpc", cause: e });
        }
        const error = portHint(isServiceError(e) ? grpcError(e, "grpc") : e, at);
        const owner = received || tries > 0 ? undefined : ownerOf(error);
        if (owner === undefined || owner === at) {
          if (at !== this.address && unreachable(error)) this.owners.forget(resource);
          throw error;
        }
        this.owners.set(resource, owner);
        at = owner;
      } finally {
        signal?.removeEventListener("abort", abort);
        call.cancel();
      }
    }
  }

  // ----- games -----

  async listPresets(): Promise<Preset[]> {
    const r = await this.unary("games", "ListPresets", {});
    return (r.presets as Wire[]).map(preset);
  }

  async getPreset(name: string): Promise<Preset> {
    const r = await this.unary("games", "GetPreset", { name });
    return preset(r.preset);
  }

  async solution(game: GameArg): Promise<Solution> {
    const r = await this.unary("games", "GetSolution", { game: selector(game) });
    return solution(r.solution);
  }

  // ----- matches -----

  async createMatch(options: CreateMatchOptions = {}): Promise<CreatedMatch> {
    checkSeats(options, "grpc");
    oneGame(options);
    const presetName = options.game === undefined ? (options.preset ?? "paper-6x6") : options.preset;
    const seat = (s: string | undefined, role: Role) =>
      (s ?? REMOTE) === REMOTE ? { remote: {} } : { policy: policyName(s as string, presetName, role) };
    const request: Record<string, unknown> = {
      game: options.game !== undefined ? { game_json: JSON.stringify(options.game) } : { preset: presetName },
      invader: seat(options.invader, "invader"),
      defender: seat(options.defender, "defender"),
    };
    if (options.seed !== undefined) request["seed"] = options.seed;
    if (options.moveDeadlineMs !== undefined) request["move_deadline_ms"] = options.moveDeadlineMs;
    if (options.reproducible) request["reproducible"] = true;
    return createdMatch(await this.unary("matches", "CreateMatch", request));
  }

  async step(matchId: string, token: string, action: Action, options: StepOptions = {}): Promise<StepResult> {
    checkStep(matchId, token, action, "grpc");
    const request: Record<string, unknown> = { match_id: matchId, action: actionValue(action) };
    if (options.expectedStep !== undefined) request["expected_step"] = options.expectedStep;
    const r = await this.unary(
      "matches",
      "Step",
      request,
      { token },
      options.timeoutMs ?? this.timeoutMs,
      resourceKey("matches", matchId),
    );
    return stepResult(r.result);
  }

  async reset(matchId: string, token: string): Promise<Observation> {
    checkMatchAndToken("reset(matchId, token)", matchId, token, "grpc");
    const r = await this.unary(
      "matches",
      "Reset",
      { match_id: matchId },
      { token },
      this.timeoutMs,
      resourceKey("matches", matchId),
    );
    return observation(r.observation);
  }

  async getMatch(matchId: string): Promise<Match> {
    const r = await this.unary(
      "matches",
      "GetMatch",
      { id: matchId },
      {},
      this.timeoutMs,
      resourceKey("matches", matchId),
    );
    return match(r.match);
  }

  async listMatches(options: { limit?: number } = {}): Promise<Match[]> {
    // The proto reads 0 as "the default"; REST refuses it, and so does this client.
    if (options.limit === 0) {
      throw new TerritoryError("invalid_request", "limit must be between 1 and 1000, got 0", {
        grpcCode: 3,
        transport: "grpc",
      });
    }
    const r = await this.unary("matches", "ListMatches", { limit: options.limit ?? 0 });
    return (r.matches as Wire[]).map(match);
  }

  async replay(matchId: string): Promise<Replay> {
    return replay(
      await this.unary("matches", "Replay", { id: matchId }, {}, this.timeoutMs, resourceKey("matches", matchId)),
    );
  }

  async closeMatch(matchId: string, token: string): Promise<Match> {
    checkMatchAndToken("closeMatch(matchId, token)", matchId, token, "grpc");
    const r = await this.unary(
      "matches",
      "CloseMatch",
      { id: matchId },
      { token },
      this.timeoutMs,
      resourceKey("matches", matchId),
    );
    return match(r.match);
  }

  /**
   * Opens a `Play` stream and joins the seat of `token` in the match: every request on it
   * is answered in order, a refused one with a {@link TerritoryError} while the stream
   * goes on. Rejects with the join's error (e.g. `invalid_token`, `wrong_token`).
   */
  play(matchId: string, token: string, options: PlayOptions = {}): Promise<PlaySession> {
    try {
      checkMatchAndToken("play(matchId, token)", matchId, token, "grpc");
    } catch (e) {
      return Promise.reject(e);
    }
    return this.redirected(resourceKey("matches", matchId), (address) =>
      PlaySession.open(this.service("matches", address), matchId, token, options).catch((e: unknown) => {
        throw portHint(e, address);
      }),
    );
  }

  // ----- batches -----

  /**
   * Opens a `PlayBatch` stream for one batch: `create` (the options of
   * {@link createBatch}: a new batch, closed when the stream ends) or `join` (`{ batchId,
   * token }`: a batch made elsewhere, left open when the stream ends). Every request on it
   * is answered in order, a refused one with a {@link TerritoryError} while the stream
   * goes on. Rejects with the create's or the join's error.
   */
  playBatch(options: PlayBatchOptions): Promise<BatchSession> {
    if (!isJoin(options)) {
      try {
        checkOpponents("playBatch", options, "grpc");
      } catch (e) {
        return Promise.reject(e);
      }
    }
    return this.redirected(
      isJoin(options) ? resourceKey("batches", options.batchId) : undefined,
      (address) =>
        BatchSession.open(this.service("batches", address), options).catch((e: unknown) => {
          throw portHint(e, address);
        }),
      (session) => resourceKey("batches", session.batchId),
    );
  }

  /**
   * Opens a batch. gRPC has no unary create: the batch is made by a `PlayBatch` stream
   * that this client holds open (and steps it over) until {@link closeBatch} or
   * {@link close}, when the server closes the batch. Use {@link playBatch} to hold the
   * stream yourself.
   */
  async createBatch(options: CreateBatchOptions): Promise<CreatedBatch> {
    checkOpponents("createBatch", options, "grpc");
    const session = await this.playBatch(options).catch((e: unknown) => {
      throw unaryError(e);
    });
    this.held.set(session.batchId, session);
    return { batch: session.batch, token: session.token, observations: session.observations };
  }

  /**
   * Over the stream this client holds for a batch it created; for any other batch, over
   * a `PlayBatch` stream that joins it for this one request.
   */
  stepBatch(batchId: string, token: string, actions: number[]): Promise<BatchObservations> {
    return this.onBatch(batchId, token, (s) => s.step(actions));
  }

  resetBatch(batchId: string, token: string, seed?: number): Promise<BatchObservations> {
    return this.onBatch(batchId, token, (s) => s.reset(seed));
  }

  async getBatch(batchId: string): Promise<Batch> {
    const r = await this.unary(
      "batches",
      "GetBatch",
      { id: batchId },
      {},
      this.timeoutMs,
      resourceKey("batches", batchId),
    );
    return batch(r.batch);
  }

  /** A batch this client holds is closed on its stream; any other with `CloseBatch`. */
  async closeBatch(batchId: string, token: string): Promise<Batch> {
    const held = this.heldSession(batchId, token);
    if (held !== undefined) {
      this.held.delete(batchId);
      try {
        return await held.close();
      } catch (e) {
        throw unaryError(e);
      }
    }
    const r = await this.unary(
      "batches",
      "CloseBatch",
      { id: batchId },
      { token },
      this.timeoutMs,
      resourceKey("batches", batchId),
    );
    return batch(r.batch);
  }

  /** The open stream this client holds for the batch, when `token` is its token. */
  private heldSession(batchId: string, token: string): BatchSession | undefined {
    const s = this.held.get(batchId);
    if (s !== undefined && !s.open) this.held.delete(batchId);
    return s !== undefined && s.open && s.token === token ? s : undefined;
  }

  /** One request on the batch's held stream, or on a stream that joins it for the request. */
  private async onBatch<T>(batchId: string, token: string, f: (s: BatchSession) => Promise<T>): Promise<T> {
    try {
      const held = this.heldSession(batchId, token);
      if (held !== undefined) return await f(held);
      const session = await this.playBatch({ batchId, token });
      try {
        return await f(session);
      } finally {
        await session.leave();
      }
    } catch (e) {
      throw unaryError(e);
    }
  }

  // ----- policies -----

  async listPolicies(): Promise<Policy[]> {
    const r = await this.unary("policies", "ListPolicies", {});
    return (r.policies as Wire[]).map(policy);
  }

  async getPolicy(name: string): Promise<PolicyDocument> {
    const r = await this.unary("policies", "GetPolicy", { policy: name });
    return { policy: policy(r.policy), document: parseJson(r.document_json, "document_json") as JsonObject };
  }

  async uploadPolicy(name: string, document: JsonObject, options: { adminToken?: string } = {}): Promise<Policy> {
    const r = await this.unary(
      "policies",
      "UploadPolicy",
      { name, document_json: JSON.stringify(document) },
      { adminToken: options.adminToken },
    );
    return policy(r.policy);
  }

  // ----- trainings -----

  async startTraining(options: StartTrainingOptions): Promise<StartedTraining> {
    oneGame(options);
    const presetName = options.game === undefined ? (options.preset ?? "paper-6x6") : options.preset;
    const request: Record<string, unknown> = {
      game: options.game !== undefined ? { game_json: JSON.stringify(options.game) } : { preset: presetName },
      defender: learner(options.defender, "defender"),
      invader: learner(options.invader, "invader"),
      iterations: options.iterations,
    };
    if (options.seed !== undefined) request["seed"] = options.seed;
    if (options.evalEvery !== undefined) request["eval_every"] = options.evalEvery;
    if (options.evalEpisodes !== undefined) request["eval_episodes"] = options.evalEpisodes;
    const r = await this.unary("trainings", "StartTraining", request, { adminToken: options.adminToken });
    const started: StartedTraining = { ...training(r.training), owner_token: r.owner_token };
    this.ownerTokens.remember("training", started.id, started.owner_token);
    return started;
  }

  async cancelTraining(trainingId: string, options: CancelOptions = {}): Promise<Training> {
    const r = await this.unary(
      "trainings",
      "CancelTraining",
      { id: trainingId },
      { token: this.ownerTokens.pick("training", trainingId, options.ownerToken), adminToken: options.adminToken },
      this.timeoutMs,
      resourceKey("trainings", trainingId),
    );
    return training(r.training);
  }

  async getTraining(trainingId: string): Promise<Training> {
    const r = await this.unary(
      "trainings",
      "GetTraining",
      { id: trainingId },
      {},
      this.timeoutMs,
      resourceKey("trainings", trainingId),
    );
    return training(r.training);
  }

  async listTrainings(): Promise<Training[]> {
    const r = await this.unary("trainings", "ListTrainings", {});
    return (r.trainings as Wire[]).map(training);
  }

  watchTraining(trainingId: string, options: WatchOptions = {}): AsyncGenerator<Training> {
    return this.watch(
      "trainings",
      "WatchTraining",
      { id: trainingId },
      resourceKey("trainings", trainingId),
      `WatchTraining ${trainingId}`,
      options.signal,
      (message) => training(message.training),
    );
  }

  waitTraining(trainingId: string, options: WaitOptions = {}): Promise<Training> {
    return waitTraining(this, trainingId, options);
  }

  // ----- tournaments -----

  async createTournament(options: CreateTournamentOptions): Promise<CreatedTournament> {
    oneGame(options);
    // The proto reads 0 as "the default"; REST refuses it, and so does this client.
    if (options.episodes !== undefined && options.episodes < 1) {
      throw invalid("invalid_episodes", `episodes must be at least 1 per pairing, got ${options.episodes}`);
    }
    const presetName = options.game === undefined ? (options.preset ?? "paper-6x6") : options.preset;
    const request: Record<string, unknown> = {
      game: options.game !== undefined ? { game_json: JSON.stringify(options.game) } : { preset: presetName },
      episodes: options.episodes ?? 0,
      entrants: options.entrants.map(entrant),
    };
    if (options.seed !== undefined) request["seed"] = options.seed;
    if (options.moveDeadlineMs !== undefined) request["move_deadline_ms"] = options.moveDeadlineMs;
    if (options.graceMs !== undefined) request["grace_ms"] = options.graceMs;
    const r = await this.unary("tournaments", "CreateTournament", request, {
      adminToken: options.adminToken,
    });
    const entrants = (r.entrants as Wire[]).map((e) => ({
      name: e.name as string,
      kind: e.kind as EntrantKind,
      token: (e.token ?? null) as string | null,
    }));
    const tokens: Record<string, string> = {};
    for (const e of entrants) if (e.token !== null) tokens[e.name] = e.token;
    this.ownerTokens.remember("tournament", r.id, r.owner_token);
    return { id: r.id, status: tournamentStatus(r), entrants, tokens, owner_token: r.owner_token };
  }

  async getTournament(tournamentId: string): Promise<Tournament> {
    const r = await this.unary(
      "tournaments",
      "GetTournament",
      { id: tournamentId },
      {},
      this.timeoutMs,
      resourceKey("tournaments", tournamentId),
    );
    return tournament(r.tournament);
  }

  async listTournaments(options: { limit?: number } = {}): Promise<Tournament[]> {
    if (options.limit === 0) throw invalid("invalid_request", "limit must be between 1 and 500, got 0");
    const r = await this.unary("tournaments", "ListTournaments", { limit: options.limit ?? 0 });
    return (r.tournaments as Wire[]).map(tournament);
  }

  async cancelTournament(tournamentId: string, options: CancelOptions = {}): Promise<Tournament> {
    const r = await this.unary(
      "tournaments",
      "CancelTournament",
      { id: tournamentId },
      {
        token: this.ownerTokens.pick("tournament", tournamentId, options.ownerToken),
        adminToken: options.adminToken,
      },
      this.timeoutMs,
      resourceKey("tournaments", tournamentId),
    );
    return tournament(r.tournament);
  }

  watchTournament(tournamentId: string, options: WatchOptions = {}): AsyncGenerator<TournamentEvent> {
    return this.watch(
      "tournaments",
      "WatchTournament",
      { id: tournamentId },
      resourceKey("tournaments", tournamentId),
      `WatchTournament ${tournamentId}`,
      options.signal,
      tournamentEvent,
    );
  }

  waitTournament(tournamentId: string, options: WaitTournamentOptions = {}): Promise<Tournament> {
    return waitTournament(this, tournamentId, options);
  }

  /**
   * Not over gRPC: the proto has no long-poll; a gRPC entrant learns of its matches on
   * its Compete stream ({@link compete}, {@link competeStream}), which carries no seat
   * token to play them elsewhere. Always rejects with `unsupported`; use
   * {@link RestClient.nextMatch} to play a tournament's matches over REST.
   */
  nextMatch(tournamentId: string, _token: string, _options: NextMatchOptions = {}): Promise<NextMatch> {
    return Promise.reject(
      new TerritoryError(
        "unsupported",
        `nextMatch ${tournamentId}: gRPC has no long-poll for the next match; play over the Compete stream (compete, competeStream) or use RestClient.nextMatch`,
        { grpcCode: grpc.status.UNIMPLEMENTED, transport: "grpc" },
      ),
    );
  }

  /**
   * Opens a `Compete` stream and joins as the remote entrant of `token`: the server's
   * messages come one by one from {@link CompeteStream.next}, each turn answered with
   * {@link CompeteStream.move}. Rejects with the join's error (`invalid_token`,
   * `wrong_token`, `too_many_streams`, `tournament_over`, `tournament_not_found`).
   */
  competeStream(tournamentId: string, token: string): Promise<CompeteStream> {
    return this.redirected(resourceKey("tournaments", tournamentId), (address) =>
      CompeteStream.open(this.service("tournaments", address), tournamentId, token).catch((e: unknown) => {
        throw portHint(e, address);
      }),
    );
  }

  async compete(
    tournamentId: string,
    token: string,
    agent: CompeteAgent,
    options: CompeteOptions = {},
  ): Promise<CompeteSummary> {
    const { game } = await this.getTournament(tournamentId);
    const key = resourceKey("tournaments", tournamentId);
    let first = true;
    const open = () => {
      // A stream lost with its replica: ask this client's address again, not that owner.
      if (!first) this.owners.forget(key);
      first = false;
      return this.competeStream(tournamentId, token);
    };
    return competeOverStreams(this, open, game, agent, options);
  }

  // ----- lifetime -----

  /** Closes the channel; the batches {@link createBatch} made (their streams end) are closed too. */
  close(): void {
    // The batches made by createBatch: ending their streams closes them.
    for (const s of this.held.values()) void s.leave();
    this.held.clear();
    for (const stubs of this.stubs.values()) {
      stubs.batches?.close();
      stubs.tournaments?.close();
      stubs.games.close();
      stubs.policies.close();
      stubs.trainings.close();
      stubs.matches.close();
    }
  }
}

/** The service clients of one server address. */
interface Stubs {
  matches: grpc.Client;
  games: grpc.Client;
  policies: grpc.Client;
  trainings: grpc.Client;
  /** Absent when the loaded proto has no Tournaments service. */
  tournaments: grpc.Client | undefined;
  /** Absent when the loaded proto has no Batches service. */
  batches: grpc.Client | undefined;
}

type ServiceName = keyof Stubs;

/** Whether a call failed with UNAVAILABLE: the server is down, unreachable, or not the owner. */
function unreachable(e: unknown): boolean {
  return e instanceof TerritoryError && e.grpcCode === grpc.status.UNAVAILABLE;
}

/**
 * Refuses a request that names its game twice, as the REST API does (the proto's oneof
 * would silently keep one of the two).
 */
function oneGame(options: { preset?: string | undefined; game?: unknown }): void {
  if (options.preset !== undefined && options.game !== undefined) {
    throw new TerritoryError("invalid_request", 'give either "preset" or "game", not both', {
      grpcCode: 3,
      transport: "grpc",
    });
  }
}

/**
 * An error of a stream the REST-shaped batch calls used, as a unary call's (transport
 * `grpc`, the same code, message and status).
 */
function unaryError(e: unknown): unknown {
  if (!(e instanceof TerritoryError) || e.transport !== "stream") return e;
  const init: ConstructorParameters<typeof TerritoryError>[2] = { transport: "grpc", cause: e };
  if (e.grpcCode !== undefined) init.grpcCode = e.grpcCode;
  if (e.retryAfterMs !== undefined) init.retryAfterMs = e.retryAfterMs;
  return new TerritoryError(e.code, e.message, init);
}
