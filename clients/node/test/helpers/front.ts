/**
 * Redirecting fronts: small real servers that answer every request as a replica that
 * does not own the resource does, pointing at another address (a real server, or the
 * front itself for a loop).
 *
 * - {@link restFront}: `node:http` on an ephemeral port; every request gets `307`,
 *   `Location: <target><the same path and query>`, `x-territory-owner` and the JSON
 *   error `elsewhere`.
 * - {@link grpcFront}: a grpc-js server with every service of the proto the client
 *   loads; every call (unary or stream) fails with UNAVAILABLE, `elsewhere: ...`, and the
 *   trailing metadata `x-error-code`, `x-territory-owner`, `x-territory-owner-grpc`
 *   (`host:port`) and `x-territory-owner-http`.
 *
 * Both record what they were asked, to count the requests a client sent them.
 */

import { createServer } from "node:http";
import type { AddressInfo } from "node:net";

import * as grpc from "@grpc/grpc-js";

import { findProto, loadServices } from "../../src/proto.js";

/** The replica id the fronts name as the owner. */
export const OWNER_ID = "r_0a1b2c3d4e5f6071";

/** One request a REST front answered. */
export interface FrontRequest {
  method: string;
  /** The path and query. */
  url: string;
  headers: Record<string, string | string[] | undefined>;
  body: string;
}

/** A running REST front. */
export interface RestFront {
  /** Its base URL, `http://127.0.0.1:<port>`. */
  url: string;
  /** Every request it answered, in order. */
  requests: FrontRequest[];
  close(): Promise<void>;
}

/**
 * A REST front that redirects every request to `target()` (a base URL, asked per
 * request: `() => front.url` makes a loop).
 */
export async function restFront(target: (front: RestFront) => string): Promise<RestFront> {
  const requests: FrontRequest[] = [];
  const front = { url: "", requests } as RestFront;
  const server = createServer((req, res) => {
    let body = "";
    req.setEncoding("utf8");
    req.on("data", (chunk: string) => (body += chunk));
    req.on("end", () => {
      requests.push({ method: req.method ?? "", url: req.url ?? "", headers: { ...req.headers }, body });
      const location = `${target(front)}${req.url ?? "/"}`;
      res.writeHead(307, {
        location,
        "x-territory-owner": OWNER_ID,
        "content-type": "application/json",
      });
      res.end(JSON.stringify({ error: { code: "elsewhere", message: `owned by replica ${OWNER_ID} at ${location}` } }));
    });
  });
  await new Promise<void>((resolve) => server.listen(0, "127.0.0.1", () => resolve()));
  front.url = `http://127.0.0.1:${(server.address() as AddressInfo).port}`;
  front.close = () =>
    new Promise<void>((resolve) => {
      server.closeAllConnections();
      server.close(() => resolve());
    });
  return front;
}

/** A running gRPC front. */
export interface GrpcFront {
  /** Its address, `127.0.0.1:<port>`. */
  address: string;
  /** `Service/Method` of every call it failed, in order. */
  calls: string[];
  close(): void;
}

/**
 * A gRPC front that fails every call with the redirect to `owner` (`grpc`: `host:port`,
 * `http`: the REST base URL; asked per call, so `(front) => front.address` makes a loop).
 */
export async function grpcFront(owner: (front: GrpcFront) => { grpc: string; http: string }): Promise<GrpcFront> {
  const calls: string[] = [];
  const front = { address: "", calls } as GrpcFront;
  const server = new grpc.Server();
  const services = loadServices(findProto()) as unknown as Record<string, grpc.ServiceClientConstructor>;
  for (const [serviceName, constructor] of Object.entries(services)) {
    // The package holds the message types too: only services have a definition.
    if (typeof constructor !== "function" || constructor.service === undefined) continue;
    const definition = constructor.service;
    const handlers: grpc.UntypedServiceImplementation = {};
    for (const [method, m] of Object.entries(definition)) {
      const name = `${serviceName}/${method}`;
      const status = (): Partial<grpc.StatusObject> => {
        calls.push(name);
        const to = owner(front);
        const metadata = new grpc.Metadata();
        metadata.set("x-error-code", "elsewhere");
        metadata.set("x-territory-owner", OWNER_ID);
        metadata.set("x-territory-owner-grpc", to.grpc);
        metadata.set("x-territory-owner-http", to.http);
        return {
          code: grpc.status.UNAVAILABLE,
          details: `elsewhere: ${name} is served by replica ${OWNER_ID} at ${to.grpc}`,
          metadata,
        };
      };
      if (m.responseStream) {
        // Server and bidirectional streams: fail the call (a stream's first message is not awaited).
        handlers[method] = ((call: grpc.ServerWritableStream<unknown, unknown>) => {
          call.emit("error", status());
        }) as grpc.UntypedHandleCall;
      } else {
        handlers[method] = ((_call: unknown, callback: grpc.sendUnaryData<unknown>) => {
          callback(status() as grpc.ServiceError);
        }) as grpc.UntypedHandleCall;
      }
    }
    server.addService(definition, handlers);
  }
  const port = await new Promise<number>((resolve, reject) =>
    server.bindAsync("127.0.0.1:0", grpc.ServerCredentials.createInsecure(), (e, p) => (e ? reject(e) : resolve(p))),
  );
  front.address = `127.0.0.1:${port}`;
  front.close = () => server.forceShutdown();
  return front;
}
