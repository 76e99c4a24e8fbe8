/**
 * Server addresses: one rule for every client and example (the Python client's too).
 *
 * - **gRPC** is addressed as `host:port` (`[::1]:50051` for IPv6). A gRPC client also
 *   takes `grpc://host:port` and `http://host:port` (the same plaintext port), and
 *   grpc-js's own target forms (`dns:`, `unix:`, `ipv4:`, `ipv6:`).
 * - **REST** is addressed as `http://host:port` (or `https://`, with an optional path
 *   prefix). A REST client also takes `host:port`, read as `http://host:port`.
 * - Where the transport is chosen from the address ({@link transportOf}: the examples),
 *   `http://` and `https://` mean REST and anything else means gRPC.
 *
 * Anything else is refused with a {@link TerritoryError} `invalid_address` whose message
 * names the form to give. A client pointed at the other transport's port is told so on
 * its first call (`wrong_port`).
 */

import { connect, type Socket } from "node:net";

import { TerritoryError, type Transport } from "./errors.js";

/** `territory serve`'s default gRPC address. */
export const DEFAULT_GRPC = "127.0.0.1:50051";
/** `territory serve`'s default REST address. */
export const DEFAULT_REST = "http://127.0.0.1:8080";

const GRPC_SCHEMES = ["dns:", "unix:", "unix-abstract:", "ipv4:", "ipv6:"];

function invalid(message: string, transport: Transport): TerritoryError {
  return new TerritoryError("invalid_address", message, { transport });
}

/** `host:port` or `[v6]:port` as a pair (undefined when it is neither). */
export function splitHostPort(text: string): { host: string; port: number } | undefined {
  let host: string;
  let port: string;
  if (text.startsWith("[")) {
    const close = text.indexOf("]");
    if (close < 0 || text[close + 1] !== ":") return undefined;
    host = text.slice(1, close);
    port = text.slice(close + 2);
  } else {
    const colon = text.lastIndexOf(":");
    if (colon < 0) return undefined;
    host = text.slice(0, colon);
    port = text.slice(colon + 1);
    if (host.includes(":") || host.includes("/")) return undefined;
  }
  if (!host || !/^\d+$/.test(port) || Number(port) < 1 || Number(port) > 65535) return undefined;
  return { host, port: Number(port) };
}

/** The transport an address names: `"rest"` for `http(s)://...`, else `"grpc"`. */
export function transportOf(address: string | undefined): "rest" | "grpc" {
  return address !== undefined && /^https?:\/\//i.test(address) ? "rest" : "grpc";
}

/**
 * The gRPC target of `address`: `host:port` from `host:port`, `grpc://host:port` or
 * `http://host:port`; grpc-js's own target forms unchanged. Throws `invalid_address`
 * for anything else.
 */
export function grpcAddress(address: string): string {
  const text = address.trim();
  const lower = text.toLowerCase();
  if (GRPC_SCHEMES.some((s) => lower.startsWith(s))) return text;
  if (lower.startsWith("https://")) {
    throw invalid(
      `${JSON.stringify(address)}: the server's gRPC port is plaintext (no TLS); give host:port, e.g. ${DEFAULT_GRPC}`,
      "grpc",
    );
  }
  for (const prefix of ["grpc://", "http://"]) {
    if (lower.startsWith(prefix)) {
      const rest = text.slice(prefix.length).replace(/\/+$/, "");
      if (splitHostPort(rest)) return rest;
      throw invalid(
        `${JSON.stringify(address)} is not a gRPC address: give host:port, e.g. ${DEFAULT_GRPC} (no path after the port)`,
        "grpc",
      );
    }
  }
  if (text.includes("://")) {
    throw invalid(
      `${JSON.stringify(address)}: a gRPC address is host:port (e.g. ${DEFAULT_GRPC}), not a ${text.split("://")[0]}:// URL`,
      "grpc",
    );
  }
  if (!splitHostPort(text)) {
    throw invalid(`${JSON.stringify(address)} is not a gRPC address: give host:port, e.g. ${DEFAULT_GRPC}`, "grpc");
  }
  return text;
}

/**
 * The REST base URL of `address`: `http(s)://host[:port][/prefix]` without a trailing
 * slash, or `http://host:port` from `host:port`. Throws `invalid_address` for anything
 * else.
 */
export function restUrl(address: string): string {
  const text = address.trim();
  const hint = `give http://host:port, e.g. ${DEFAULT_REST}`;
  if (!text.includes("://")) {
    if (!splitHostPort(text)) throw invalid(`${JSON.stringify(address)} is not a REST address: ${hint}`, "rest");
    return `http://${text}`;
  }
  const scheme = (text.split("://")[0] as string).toLowerCase();
  if (scheme === "grpc") {
    throw invalid(
      `${JSON.stringify(address)} is a gRPC address; the REST API takes http://host:port (e.g. ${DEFAULT_REST}), or use GrpcClient for gRPC`,
      "rest",
    );
  }
  if (scheme !== "http" && scheme !== "https") {
    throw invalid(
      `${JSON.stringify(address)}: a REST address is http://host:port or https://host:port (e.g. ${DEFAULT_REST})`,
      "rest",
    );
  }
  let url: URL;
  try {
    url = new URL(text);
  } catch {
    throw invalid(`${JSON.stringify(address)} is not a REST address: ${hint}`, "rest");
  }
  if (!url.hostname || url.search || url.hash) {
    throw invalid(`${JSON.stringify(address)} is not a REST address: ${hint}`, "rest");
  }
  return `${url.protocol}//${url.host}${url.pathname.replace(/\/+$/, "")}`;
}

/** The `wrong_port` error of a gRPC call that a plain HTTP server answered. */
export function notGrpcError(target: string, httpStatus: string | undefined, transport: Transport): TerritoryError {
  const answer = httpStatus === undefined ? "as plain HTTP" : `with HTTP status ${httpStatus}`;
  return new TerritoryError(
    "wrong_port",
    `${target} answered the gRPC call ${answer}, not gRPC: this looks like the REST port; gRPC is on the server's ` +
      `other port (\`territory serve --grpc\`, ${DEFAULT_GRPC} by default). For the REST API, use new RestClient("http://${target}").`,
    { grpcCode: 12, transport },
  );
}

/** The `wrong_port` error of a REST request sent to a port that speaks only HTTP/2. */
export function notRestError(what: string, host: string, port: number): TerritoryError {
  const target = host.includes(":") ? `[${host}]:${port}` : `${host}:${port}`;
  return new TerritoryError(
    "wrong_port",
    `${what}: the port does not speak HTTP/1.1 but answers HTTP/2: this looks like the gRPC port; the REST API is ` +
      `on the server's other port (\`territory serve --http\`, ${DEFAULT_REST} by default). For gRPC, use new GrpcClient("${target}").`,
    { transport: "rest" },
  );
}

/** Sends `request` to `host:port` and resolves with the first `want` bytes of the answer (fewer when it ends). */
function probe(host: string, port: number, request: Buffer, want: number, timeoutMs = 2000): Promise<Buffer> {
  return new Promise((resolve) => {
    const chunks: Buffer[] = [];
    let got = 0;
    let socket: Socket | undefined;
    const done = () => {
      socket?.destroy();
      resolve(Buffer.concat(chunks).subarray(0, want));
    };
    socket = connect({ host, port }, () => socket?.write(request));
    socket.setTimeout(timeoutMs, done);
    socket.on("data", (d: Buffer) => {
      chunks.push(d);
      got += d.length;
      if (got >= want) done();
    });
    socket.on("error", done);
    socket.on("end", done);
  });
}

/** Whether `host:port` answers an HTTP/1.1 request (a probe, made only after a gRPC call there failed oddly). */
export async function speaksHttp1(host: string, port: number): Promise<boolean> {
  const authority = host.includes(":") ? `[${host}]:${port}` : `${host}:${port}`;
  const head = await probe(
    host,
    port,
    Buffer.from(`GET /healthz HTTP/1.1\r\nHost: ${authority}\r\nConnection: close\r\n\r\n`),
    7,
  );
  return head.toString("latin1") === "HTTP/1.";
}

/**
 * Whether `host:port` answers the HTTP/2 preface with a SETTINGS frame and does not answer
 * an HTTP/1.1 request (probes, made only after an HTTP/1.1 request failed: the REST port
 * speaks both, so a REST request that failed there for another reason, a body the server
 * stopped reading, is not taken for one sent to the gRPC port).
 */
export async function speaksOnlyHttp2(host: string, port: number): Promise<boolean> {
  const preface = Buffer.concat([
    Buffer.from("PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n", "latin1"),
    Buffer.from([0, 0, 0, 4, 0, 0, 0, 0, 0]),
  ]);
  const head = await probe(host, port, preface, 9);
  return head.length === 9 && head[3] === 0x04 && !(await speaksHttp1(host, port));
}

/**
 * A request body of more than this many bytes may be refused by the server before it has
 * read it all (its limit is 64 KiB, 16 MiB for a policy upload).
 */
export const BODY_LIMIT = 65_536;

/**
 * The error of a REST request whose connection failed while its body of `size` bytes (more
 * than {@link BODY_LIMIT}) was sent, with no answer that could be read: the body is most
 * likely past the server's limit (the server answers such a body 413 `body_too_large` and
 * closes the connection without reading the rest; the client reports that answer where it
 * could read it).
 */
export function bodyTooLargeError(what: string, size: number, cause: unknown): TerritoryError {
  const reason = cause instanceof Error && cause.cause instanceof Error ? `; ${cause.cause.message}` : "";
  return new TerritoryError(
    "connection_failed",
    `${what}: the server closed the connection before it read the request's body (${size} bytes${reason}): the body ` +
      `is most likely too large for the server, which takes at most ${BODY_LIMIT} bytes (16777216 for a policy upload) ` +
      "and answers a larger one 413 body_too_large",
    { transport: "rest", cause },
  );
}

/** What to do when nothing listens at a client's address (connection refused); which port is which. */
export function refusedAdvice(transport: Transport): string {
  const form = transport === "rest" ? "http://host:port of its REST port" : "host:port of its gRPC port";
  return (
    "; nothing is listening there: start the server (`territory serve`, or `cargo run --release -- serve` from the " +
    `repository), which listens on ${DEFAULT_REST} for REST and ${DEFAULT_GRPC} for gRPC, or pass the address of a ` +
    `running server (${form})`
  );
}

/** Whether an error's text says the connection was refused (no server at the address). */
export function isRefused(text: string): boolean {
  return /ECONNREFUSED|Connection refused/.test(text);
}
