// The REST API client: JSON requests, the API's error body turned into an Error,
// Server-Sent Event streams that stop when the resource reaches a final state, and the
// owner tokens of what this browser created.

/** An error answered by the API (`{"error": {"code", "message"}}`) or by the network. */
export class ApiError extends Error {
  constructor(status, code, message) {
    super(message);
    this.name = 'ApiError';
    this.status = status;
    this.code = code;
  }

  /** One line for a person: what failed and why. */
  describe() {
    if (this.status === 0) return `The server could not be reached: ${this.message}`;
    return `${this.message} (${this.code}, HTTP ${this.status})`;
  }
}

/**
 * Sends a request and returns the parsed JSON reply.
 * @param {string} path e.g. `/v1/matches`
 * @param {{method?: string, body?: any, token?: string, signal?: AbortSignal}} [opts]
 */
export async function api(path, opts = {}) {
  const headers = { accept: 'application/json' };
  if (opts.body !== undefined) headers['content-type'] = 'application/json';
  if (opts.token) headers.authorization = `Bearer ${opts.token}`;
  let res;
  try {
    res = await fetch(path, {
      method: opts.method || (opts.body !== undefined ? 'POST' : 'GET'),
      headers,
      body: opts.body !== undefined ? JSON.stringify(opts.body) : undefined,
      signal: opts.signal,
    });
  } catch (e) {
    if (e.name === 'AbortError') throw e;
    throw new ApiError(0, 'network', e.message || String(e));
  }
  const text = await res.text();
  let data = null;
  if (text) {
    try {
      data = JSON.parse(text);
    } catch {
      data = null;
    }
  }
  if (!res.ok) {
    const err = data && data.error;
    if (err && err.code) throw new ApiError(res.status, err.code, err.message || err.code);
    throw new ApiError(res.status, 'http_error', text.slice(0, 200) || res.statusText);
  }
  return data;
}

const OWNER_KEY = 'territory.owner';

/**
 * Keeps the owner token a creation returned (`POST /v1/tournaments`, `POST /v1/trainings`)
 * in this browser's localStorage, keyed by kind (`tournament`, `training`) and id: only
 * its owner (or the operator) may cancel what it created.
 */
export function rememberOwner(kind, id, token) {
  if (!id || !token) return;
  try {
    localStorage.setItem(`${OWNER_KEY}.${kind}.${id}`, token);
  } catch {
    // Storage refused (a private window's quota): the page just cannot cancel it later.
  }
}

/** The owner token this browser kept for a tournament or a training, or null. */
export function ownerToken(kind, id) {
  try {
    return localStorage.getItem(`${OWNER_KEY}.${kind}.${id}`);
  } catch {
    return null;
  }
}

/** A path segment, encoded (policy names contain `/`, which the API takes as `%2F`). */
export function seg(s) {
  return encodeURIComponent(s);
}

/**
 * Follows a Server-Sent Events stream. `handlers` maps event names to functions of the
 * parsed data; a handler that returns `true` ends the stream (the resource reached its
 * final state: the server closes the stream then, and the browser would reconnect).
 * Returns a function that closes the stream.
 */
export function follow(path, handlers, onError) {
  const source = new EventSource(path);
  let closed = false;
  const close = () => {
    closed = true;
    source.close();
  };
  for (const [name, fn] of Object.entries(handlers)) {
    source.addEventListener(name, (ev) => {
      if (closed) return;
      let data;
      try {
        data = JSON.parse(ev.data);
      } catch {
        return;
      }
      if (fn(data) === true) close();
    });
  }
  source.onerror = () => {
    if (closed) return;
    // CLOSED: the server refused the stream (e.g. 404); CONNECTING: the browser retries.
    if (source.readyState === EventSource.CLOSED) {
      closed = true;
      if (onError) onError(new ApiError(0, 'stream', `the live stream ${path} closed`));
    }
  };
  return close;
}
