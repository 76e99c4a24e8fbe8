/**
 * One server per test file, started in `before` and stopped in `after`, with a client of
 * each transport.
 */

import { after, before } from "node:test";

import { GrpcClient, RestClient, type TerritoryClient } from "../../src/index.js";
import { type Server, startServer } from "./server.js";

/** What a test file gets: filled in once `before` has run. */
export interface Fixture {
  server: Server;
  rest: RestClient;
  grpc: GrpcClient;
  /** Both clients, REST first. */
  clients: TerritoryClient[];
}

/** Starts a server for this file (and stops it after the file's tests). */
export function useServer(options: Parameters<typeof startServer>[0] = {}): Fixture {
  const fixture = {} as Fixture;
  before(async () => {
    fixture.server = await startServer(options);
    fixture.rest = new RestClient(fixture.server.http, { timeoutMs: 30_000 });
    fixture.grpc = new GrpcClient(fixture.server.grpc, { timeoutMs: 30_000 });
    fixture.clients = [fixture.rest, fixture.grpc];
  });
  after(async () => {
    fixture.rest?.close();
    fixture.grpc?.close();
    await fixture.server?.stop();
  });
  return fixture;
}

/** The transports, for `for (const t of TRANSPORTS) describe(t, ...)`. */
export const TRANSPORTS = ["rest", "grpc"] as const;

/** The client of a transport. */
export function clientOf(f: Fixture, transport: (typeof TRANSPORTS)[number]): TerritoryClient {
  return transport === "rest" ? f.rest : f.grpc;
}
