/**
 * `territory-client`: the TypeScript client of the territory game server.
 *
 * - {@link RestClient} (built-in `fetch`) and {@link GrpcClient} (`@grpc/grpc-js`, the
 *   proto loaded at run time) share one method set ({@link TerritoryClient}), one set of
 *   result types and one error class ({@link TerritoryError}).
 * - {@link GrpcClient.play} opens the `Play` stream of a seat ({@link PlaySession}).
 * - Batches (many matches stepped by one message, columnar replies, NEXT_STEP autoreset):
 *   `createBatch`, `stepBatch`, `resetBatch`, `getBatch`, `closeBatch` on both clients,
 *   and {@link GrpcClient.playBatch}, the `PlayBatch` stream ({@link BatchSession}).
 * - `compete(tournamentId, token, agent)` plays a whole tournament as a remote entrant
 *   (gRPC: the `Compete` stream, {@link CompeteStream}; REST: long-poll and match calls).
 * - Both clients follow a replica's redirect to the replica that owns a match, batch or
 *   tournament, and keep using the owner for it (`redirect.ts`).
 */

export * from "./types.js";
export * from "./errors.js";
export {
  type CompeteAgent,
  type CompeteContext,
  type CompeteOptions,
  type CreateBatchOptions,
  type CreateMatchOptions,
  type CreateTournamentOptions,
  type EntrantArg,
  type LearnerEntrantArg,
  type NextMatchOptions,
  type WaitTournamentOptions,
  type GameArg,
  type LearnerArg,
  type SeatArg,
  type StartTrainingOptions,
  type StepOptions,
  type TerritoryClient,
  type WaitOptions,
  type WatchOptions,
  REFERENCE_ALGORITHMS,
  REMOTE,
  policyName,
} from "./client.js";
export { RestClient, type RestClientOptions, type ServerSentEvent, serverSentEvents } from "./rest.js";
export { GrpcClient, type GrpcClientOptions } from "./grpc.js";
export { PlaySession, type PlayEnd, type PlayOptions } from "./play.js";
export { BatchSession, type JoinBatchOptions, type PlayBatchOptions } from "./play-batch.js";
export { CompeteStream, type CompeteMatchEnd, type CompeteMessage, type CompeteTurn } from "./compete-stream.js";
export { observationOf } from "./compete.js";
export { findProto, protoCandidates, PROTO_FILE } from "./proto.js";
export {
  DEFAULT_GRPC,
  DEFAULT_REST,
  grpcAddress,
  restUrl,
  splitHostPort,
  transportOf,
} from "./address.js";
export {
  type CellArg,
  type PolicyDocumentOptions,
  type PolicyFile,
  type PolicyRow,
  type PolicyState,
  type PolicyTable,
  POLICY_FORMAT,
  contentHash,
  greedy,
  isLive,
  liveStates,
  numStates,
  policyDocument,
  position,
  rustFloat,
  stateId,
} from "./policy.js";
