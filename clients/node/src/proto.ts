/**
 * Finds and loads `territory/v1/territory.proto` at run time (no generated code).
 *
 * Where it is looked for, first found wins:
 * 1. the `protoPath` option of {@link GrpcClient};
 * 2. the `TERRITORY_PROTO` environment variable;
 * 3. the copy this package ships in its own `proto/` folder (written from the
 *    repository's `proto/` by every build, `scripts/copy-proto.mjs`, and packed), so
 *    that an installed package, a packed one, or a copy of the folder made after a build
 *    speaks the API it was built for.
 */

import { existsSync } from "node:fs";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath } from "node:url";

import * as grpc from "@grpc/grpc-js";
import * as protoLoader from "@grpc/proto-loader";

/** The proto file's path under a `proto/` root. */
export const PROTO_FILE = join("territory", "v1", "territory.proto");

/** This package's root folder (`dist/src/proto.js` is two levels below it). */
export const PACKAGE_ROOT = resolve(dirname(fileURLToPath(import.meta.url)), "..", "..");

/** The candidate paths, in the order they are tried. */
export function protoCandidates(explicit?: string): string[] {
  const out: string[] = [];
  if (explicit) out.push(resolve(explicit));
  const env = process.env["TERRITORY_PROTO"];
  if (env) out.push(resolve(env));
  out.push(join(PACKAGE_ROOT, "proto", PROTO_FILE));
  return out;
}

/** The proto file the client loads. */
export function findProto(explicit?: string): string {
  const candidates = protoCandidates(explicit);
  // An explicit path is used even when missing, so that its error names it.
  if (explicit) return candidates[0] as string;
  const found = candidates.find((p) => existsSync(p));
  if (!found) {
    throw new Error(
      `territory.proto not found; looked at ${candidates.join(", ")} (set TERRITORY_PROTO or the protoPath option)`,
    );
  }
  return found;
}

/**
 * How messages are turned into objects: field names as in the proto (snake_case, like
 * the REST JSON), enums as their names, 64-bit integers as numbers, default values
 * filled in, and the name of the set member of every oneof.
 */
export const LOADER_OPTIONS: protoLoader.Options = {
  keepCase: true,
  longs: Number,
  enums: String,
  defaults: true,
  oneofs: true,
};

/** A service client constructor of the loaded package. */
export type ServiceConstructor = grpc.ServiceClientConstructor;

/** The services of `territory.v1`. */
export interface TerritoryServices {
  Games: ServiceConstructor;
  Policies: ServiceConstructor;
  Trainings: ServiceConstructor;
  Matches: ServiceConstructor;
  /** Absent from a proto older than tournaments. */
  Tournaments?: ServiceConstructor;
  /** Absent from a proto older than batches. */
  Batches?: ServiceConstructor;
}

const cache = new Map<string, TerritoryServices>();

/** Loads the `territory.v1` services from the proto file at `path` (cached per path). */
export function loadServices(path: string): TerritoryServices {
  const hit = cache.get(path);
  if (hit) return hit;
  const definition = protoLoader.loadSync(path, LOADER_OPTIONS);
  const root = grpc.loadPackageDefinition(definition) as unknown as {
    territory: { v1: TerritoryServices };
  };
  const services = root.territory.v1;
  cache.set(path, services);
  return services;
}
