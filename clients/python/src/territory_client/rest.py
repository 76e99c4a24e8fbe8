"""The REST client: JSON over HTTP, through ``httpx`` (one pool of kept-alive connections,
shared by the client's threads); the calls of a step loop (a match's step and reset, a
batch's step) through :mod:`http.client`, on one kept-alive connection per thread."""

from __future__ import annotations

import http.client
import json
import socket
import ssl
import threading
import time
from typing import Any, Callable, Generator, Iterator, Mapping, Optional, Sequence, Union
from urllib.parse import quote, urlencode, urlsplit

import httpx

from . import _convert as cv
from .address import (
    DEFAULT_REST,
    is_refused,
    not_rest_error,
    refused_advice,
    rest_url,
)
from .base import (
    REMOTE,
    Agent,
    BatchOperations,
    Client,
    EntrantsArg,
    LearnerArg,
    OwnerTokens,
    check_batch_args,
    choose,
    compete_summary,
    finish,
    match_played,
    policy_name,
    run,
)
from ._redirect import (
    MAX_HOPS,
    OWNER_HEADER,
    REDIRECT_STATUSES,
    Owners,
    follow,
    resource_of,
    too_many_hops,
)
from ._takeover import DEFAULT_TAKEOVER_TIMEOUT, Takeover, at_owner, cut_note, lost
from .errors import TerritoryError, check_opponent, check_seats, check_step, parse_retry_after
from .types import (
    FINAL_TOURNAMENT_STATUSES,
    Assignment,
    Batch,
    BatchObservations,
    CompeteSummary,
    MatchPlayed,
    Observation,
    TournamentEvent,
    Training,
)

__all__ = ["RestClient", "RestBatchSession"]

_JSON = "application/json"
_EVENTS = "text/event-stream"


class Http:
    """One REST request of an operation and how its reply is read: ``parse`` takes the
    reply's JSON (None: the reply is an event stream, handed over open). ``timeout``: the
    least time the reply may take (a long-poll's), else the client's. ``remember``: the
    kind of owner token the reply carries (``"training"``, ``"tournament"``). ``hot``: a
    call of a step loop, which the blocking client sends over :mod:`http.client`."""

    __slots__ = (
        "method",
        "path",
        "data",
        "token",
        "admin_token",
        "timeout",
        "parse",
        "remember",
        "hot",
    )

    def __init__(
        self,
        method: str,
        path: str,
        body: Any = None,
        *,
        raw: Optional[bytes] = None,
        token: Optional[str] = None,
        admin_token: Optional[str] = None,
        timeout: Optional[float] = None,
        parse: Optional[Callable[[Any], Any]] = lambda reply: reply,
        remember: Optional[str] = None,
        hot: bool = False,
    ) -> None:
        self.method, self.path = method, path
        self.data = raw if raw is not None or body is None else json.dumps(body).encode()
        self.token, self.admin_token, self.timeout = token, admin_token, timeout
        self.parse, self.remember, self.hot = parse, remember, hot

    def headers(self) -> dict[str, str]:
        headers = {"accept": _JSON if self.parse is not None else _EVENTS}
        if self.data is not None:
            headers["content-type"] = _JSON
        if self.token is not None:
            # An empty token reads "Bearer" (a header value's trailing space is not sent).
            headers["authorization"] = f"Bearer {self.token}".rstrip()
        if self.admin_token is not None:
            headers["x-admin-token"] = self.admin_token
        return headers


class Send:
    """What an exchange asks its client to send: a request to one server (``base``)."""

    __slots__ = ("method", "base", "path", "data", "headers", "timeout", "stream", "hot")

    def __init__(
        self,
        op: Http,
        base: str,
        path: str,
        headers: dict[str, str],
        timeout: Optional[float],
    ) -> None:
        self.method, self.base, self.path, self.data = op.method, base, path, op.data
        self.headers, self.timeout = headers, timeout
        self.stream, self.hot = op.parse is None, op.hot

    @property
    def what(self) -> str:
        return f"{self.method} {self.base}{self.path}"


def _seg(value: str) -> str:
    """One path segment, percent-encoded (a policy name's ``/`` included)."""
    return quote(str(value), safe="")


# Encoded step bodies, one per action (a step is the hot path).
_STEP_BODIES = {a: json.dumps({"action": a}).encode() for a in cv.ACTION_VALUES}


class RestOps:
    """Every operation's REST request and the reading of its reply."""

    @staticmethod
    def list_presets() -> Http:
        return Http(
            "GET", "/v1/presets", parse=lambda r: [cv.preset_from_json(p) for p in r["presets"]]
        )

    @staticmethod
    def get_preset(name: str) -> Http:
        return Http("GET", f"/v1/presets/{_seg(name)}", parse=cv.preset_from_json)

    @staticmethod
    def solution(preset: Optional[str], game: Optional[Mapping[str, Any]]) -> Http:
        if game is not None:
            return Http("POST", "/v1/solutions", {"game": dict(game)}, parse=cv.solution_from_json)
        if preset is None:
            raise ValueError("name a preset or give a game spec")
        return Http("GET", f"/v1/presets/{_seg(preset)}/solution", parse=cv.solution_from_json)

    @staticmethod
    def create_match(
        preset: Optional[str],
        invader: str,
        defender: str,
        seed: Optional[int],
        move_deadline_ms: Optional[int],
        game: Optional[Mapping[str, Any]],
        reproducible: bool,
    ) -> Http:
        body = match_body(preset, invader, defender, seed, move_deadline_ms, game, reproducible)
        return Http("POST", "/v1/matches", body, parse=cv.created_from_json)

    @staticmethod
    def step(match_id: str, token: str, action: str, expected_step: Optional[int]) -> Http:
        check_step(match_id, token, action, "rest")
        raw = _STEP_BODIES.get(action) if expected_step is None else None
        if raw is None:
            raw = step_body(action, expected_step)
        path = f"/v1/matches/{_seg(match_id)}/step"
        return Http("POST", path, raw=raw, token=token, parse=cv.step_from_json, hot=True)

    @staticmethod
    def reset(match_id: str, token: str) -> Http:
        return Http(
            "POST",
            f"/v1/matches/{_seg(match_id)}/reset",
            token=token,
            parse=lambda r: cv.observation_from_json(r["observation"]),
            hot=True,
        )

    @staticmethod
    def get_match(match_id: str) -> Http:
        return Http("GET", f"/v1/matches/{_seg(match_id)}", parse=cv.match_from_json)

    @staticmethod
    def list_matches(limit: Optional[int]) -> Http:
        path = "/v1/matches" if limit is None else f"/v1/matches?limit={int(limit)}"
        return Http("GET", path, parse=lambda r: [cv.match_from_json(m) for m in r["matches"]])

    @staticmethod
    def replay(match_id: str) -> Http:
        return Http("GET", f"/v1/matches/{_seg(match_id)}/replay", parse=cv.replay_from_json)

    @staticmethod
    def close_match(match_id: str, token: str) -> Http:
        return Http(
            "DELETE", f"/v1/matches/{_seg(match_id)}", token=token, parse=cv.match_from_json
        )

    @staticmethod
    def create_batch(
        preset: Optional[str],
        num_matches: int,
        role: str,
        opponent: Union[str, Sequence[str]],
        seed: Optional[int],
        record: Optional[str],
        game: Optional[Mapping[str, Any]],
        reproducible: bool,
    ) -> Http:
        body = batch_body(preset, num_matches, role, opponent, seed, record, game, reproducible)
        return Http("POST", "/v1/batches", body, parse=cv.created_batch_from_json)

    @staticmethod
    def step_batch(batch_id: str, token: str, actions: Any) -> Http:
        a = cv.batch_actions(actions)
        raw = b'{"actions":[' + ",".join(map(str, a.tolist())).encode() + b"]}"
        return Http(
            "POST",
            f"/v1/batches/{_seg(batch_id)}/step",
            raw=raw,
            token=token,
            parse=cv.batch_observations_from_json,
            hot=True,
        )

    @staticmethod
    def reset_batch(batch_id: str, token: str, seed: Optional[int]) -> Http:
        return Http(
            "POST",
            f"/v1/batches/{_seg(batch_id)}/reset",
            {} if seed is None else {"seed": int(seed)},
            token=token,
            parse=cv.batch_observations_from_json,
        )

    @staticmethod
    def get_batch(batch_id: str) -> Http:
        return Http("GET", f"/v1/batches/{_seg(batch_id)}", parse=cv.batch_from_json)

    @staticmethod
    def close_batch(batch_id: str, token: str) -> Http:
        return Http(
            "DELETE", f"/v1/batches/{_seg(batch_id)}", token=token, parse=cv.batch_from_json
        )

    @staticmethod
    def list_policies() -> Http:
        return Http(
            "GET", "/v1/policies", parse=lambda r: [cv.policy_from_json(p) for p in r["policies"]]
        )

    @staticmethod
    def get_policy(policy: str) -> Http:
        return Http("GET", f"/v1/policies/{_seg(policy)}", parse=cv.policy_document_from_json)

    @staticmethod
    def upload_policy(name: str, document: Mapping[str, Any], admin_token: Optional[str]) -> Http:
        body = {"name": name, "document": dict(document)}
        return Http(
            "POST", "/v1/policies", body, admin_token=admin_token, parse=cv.policy_from_json
        )

    @staticmethod
    def start_training(
        preset: Optional[str],
        defender: LearnerArg,
        invader: LearnerArg,
        iterations: int,
        seed: Optional[int],
        eval_every: Optional[int],
        eval_episodes: Optional[int],
        game: Optional[Mapping[str, Any]],
        admin_token: Optional[str],
    ) -> Http:
        body = training_body(
            preset, defender, invader, iterations, seed, eval_every, eval_episodes, game
        )
        return Http(
            "POST",
            "/v1/trainings",
            body,
            admin_token=admin_token,
            parse=cv.training_from_json,
            remember="training",
        )

    @staticmethod
    def get_training(training_id: str) -> Http:
        return Http("GET", f"/v1/trainings/{_seg(training_id)}", parse=cv.training_from_json)

    @staticmethod
    def list_trainings() -> Http:
        return Http(
            "GET",
            "/v1/trainings",
            parse=lambda r: [cv.training_from_json(t) for t in r["trainings"]],
        )

    @staticmethod
    def cancel_training(
        training_id: str, owner_token: Optional[str], admin_token: Optional[str]
    ) -> Http:
        return Http(
            "POST",
            f"/v1/trainings/{_seg(training_id)}/cancel",
            token=owner_token,
            admin_token=admin_token,
            parse=cv.training_from_json,
        )

    @staticmethod
    def watch_training(training_id: str) -> Http:
        return Http("GET", f"/v1/trainings/{_seg(training_id)}/events", parse=None)

    @staticmethod
    def create_tournament(
        preset: Optional[str],
        entrants: EntrantsArg,
        episodes: Optional[int],
        seed: Optional[int],
        move_deadline_ms: Optional[int],
        grace_ms: Optional[int],
        game: Optional[Mapping[str, Any]],
        admin_token: Optional[str],
    ) -> Http:
        body = tournament_body(preset, entrants, episodes, seed, move_deadline_ms, grace_ms, game)
        return Http(
            "POST",
            "/v1/tournaments",
            body,
            admin_token=admin_token,
            parse=cv.created_tournament_from_json,
            remember="tournament",
        )

    @staticmethod
    def get_tournament(tournament_id: str) -> Http:
        return Http(
            "GET", f"/v1/tournaments/{_seg(tournament_id)}", parse=cv.tournament_from_json
        )

    @staticmethod
    def list_tournaments(limit: Optional[int]) -> Http:
        path = "/v1/tournaments" if limit is None else f"/v1/tournaments?limit={int(limit)}"
        return Http(
            "GET", path, parse=lambda r: [cv.tournament_from_json(t) for t in r["tournaments"]]
        )

    @staticmethod
    def cancel_tournament(
        tournament_id: str, owner_token: Optional[str], admin_token: Optional[str]
    ) -> Http:
        return Http(
            "POST",
            f"/v1/tournaments/{_seg(tournament_id)}/cancel",
            token=owner_token,
            admin_token=admin_token,
            parse=cv.tournament_from_json,
        )

    @staticmethod
    def watch_tournament(tournament_id: str) -> Http:
        return Http("GET", f"/v1/tournaments/{_seg(tournament_id)}/events", parse=None)

    @staticmethod
    def next_match(
        tournament_id: str, token: str, wait_ms: Optional[int], after: Optional[str]
    ) -> Http:
        path, wait_s = next_match_path(tournament_id, wait_ms, after)
        return Http(
            "GET", path, token=token, timeout=wait_s + 30.0, parse=cv.next_match_from_json
        )


def rest_exchange(client: Any, op: Http) -> Generator[Send, Any, Any]:
    """One REST operation over the network, for :func:`~territory_client.base.run`: it
    yields the requests to send and reads their replies (anything with ``status_code``,
    ``headers`` and ``content``).

    A 307 or 308 with a ``Location`` (a replica that does not own the resource, see
    :mod:`territory_client._redirect`) is answered by sending the same method, body and
    headers, ``authorization`` and ``x-admin-token`` included, to the Location, up to
    ``MAX_HOPS`` times; then it fails with ``elsewhere``. The owner a resource's request
    was redirected to gets that resource's later requests directly. A reply of status
    300 or more is the server's :class:`TerritoryError`."""
    path = op.path
    owner = client._owners.get(resource_of(path)) if client._owners else None
    base = client.url if owner is None else owner
    headers = op.headers()
    timeout = client.timeout if op.timeout is None else max(client.timeout or 0.0, op.timeout)
    at, hops = path, 0
    while True:
        try:
            reply = yield Send(op, base, at, headers, timeout)
        except TerritoryError as e:
            if hops == 0 and owner is not None:
                # The owner is gone: the next request asks the base URL again.
                client._owners.forget(resource_of(path), owner)
            if hops or owner is not None:
                at_owner(e, base)  # not the base URL's fault (see compete)
            raise
        status = reply.status_code
        location = reply.headers.get("location") if status in REDIRECT_STATUSES else None
        if not location:
            break
        if hops == MAX_HOPS:
            raise too_many_hops(
                f"{op.method} {client.url}{path}",
                status,
                location,
                reply.headers.get(OWNER_HEADER),
                _message(reply.content),
            )
        base, at = follow(base, at, location)
        hops += 1
    if hops and at == path:
        client._owners.put(resource_of(path), base)
    if status >= 300:
        raise _error(
            status,
            reply.content,
            reply.headers.get("retry-after"),
            reply.headers.get(OWNER_HEADER),
            reply.headers.get("location"),
        )
    if op.parse is None:
        return reply
    try:
        value = json.loads(reply.content)
    except ValueError as e:
        raise TerritoryError(
            "protocol_error",
            f"{op.method} {path}: the reply is not JSON: {reply.content[:200]!r}",
            http_status=status,
            transport="rest",
        ) from e
    return finish(client, op, value)


def http_failure(out: Send, e: BaseException) -> TerritoryError:
    """The error of a request that got no reply (``httpx``'s or the standard library's
    exception): ``wrong_port`` when the port speaks only HTTP/2 (see
    :func:`~territory_client.address.not_rest_error`), else ``connection_failed``."""
    parts = urlsplit(out.base)
    host = parts.hostname or "127.0.0.1"
    port = parts.port or (443 if parts.scheme == "https" else 80)
    cause = e.__cause__ or e.__context__
    if isinstance(e, ssl.SSLError) or isinstance(cause, ssl.SSLError):
        return TerritoryError(
            "connection_failed",
            f"{out.what}: TLS failed ({cause or e}); `territory serve` speaks plain HTTP: "
            "give http://host:port",
            transport="rest",
        )
    if isinstance(e, (httpx.TimeoutException, socket.timeout)):
        return TerritoryError(
            "connection_failed", f"{out.what}: no reply within {out.timeout} s", transport="rest"
        )
    refused = any(is_refused(c) for c in _causes(e))
    if refused or isinstance(e, httpx.ConnectError):
        advice = refused_advice("rest") if refused else ""
        return TerritoryError("connection_failed", f"{out.what}: {e}{advice}", transport="rest")
    # A port that breaks off HTTP/1.1 requests may be the gRPC port: say so.
    size = len(out.data) if out.data is not None else 0
    return not_rest_error(out.what, host, port, e, size)


def _causes(e: BaseException) -> Iterator[BaseException]:
    """An exception and the ones it was raised from."""
    seen: Optional[BaseException] = e
    for _ in range(8):
        if seen is None:
            return
        yield seen
        seen = seen.__cause__ or seen.__context__


def _url(out: Send) -> str:
    return out.base + out.path


class EventParser:
    """The events of a ``text/event-stream`` body, fed one line at a time."""

    def __init__(self) -> None:
        self.event, self.data = "message", []

    def line(self, text: str) -> Optional[tuple[str, str]]:
        """The (event, data) pair a line completes, if it completes one."""
        text = text.rstrip("\r\n")
        if not text:
            done = (self.event, "\n".join(self.data)) if self.data else None
            self.event, self.data = "message", []
            return done
        if text.startswith(":"):
            return None
        name, _, value = text.partition(":")
        value = value[1:] if value.startswith(" ") else value
        if name == "event":
            self.event = value
        elif name == "data":
            self.data.append(value)
        return None


def training_event(event: str, data: str) -> Optional[Training]:
    """The training of a ``watch_training`` event (None: not a progress event)."""
    if event in ("progress", "message"):
        return cv.training_from_json(json.loads(data))
    return None


def tournament_event(event: str, data: str) -> Optional[TournamentEvent]:
    """The event of a ``watch_tournament`` event (None: an event of another kind)."""
    if event in ("tournament", "match_started", "match_finished"):
        return cv.tournament_event_from_json(event, json.loads(data))
    return None


def new_pool(cls: Any, timeout: Optional[float]) -> Any:
    """An ``httpx`` client (``cls``: ``httpx.Client`` or ``httpx.AsyncClient``) sending the
    headers the requests name and no others of its own (identity encoding, no user
    agent); redirects are followed by :func:`rest_exchange`."""
    pool = cls(timeout=timeout, follow_redirects=False, trust_env=False)
    pool.headers.clear()
    pool.headers["accept-encoding"] = "identity"
    return pool


# Errors of a kept-alive connection that the server closed in the meantime: the request
# was not processed, so it is sent once more on a fresh connection.
_STALE = (http.client.RemoteDisconnected, BrokenPipeError, ConnectionResetError)


class _Reply:
    """A reply read with :mod:`http.client` (the attributes ``httpx``'s replies have)."""

    __slots__ = ("status_code", "headers", "content")

    def __init__(self, resp: http.client.HTTPResponse) -> None:
        self.status_code = resp.status
        self.content = resp.read()
        self.headers = _Headers(resp)


class _Headers:
    __slots__ = ("_resp",)

    def __init__(self, resp: http.client.HTTPResponse) -> None:
        self._resp = resp

    def get(self, name: str, default: Optional[str] = None) -> Optional[str]:
        return self._resp.getheader(name, default)


class _Steps:
    """The calls of a step loop (a match's step and reset, a batch's step), on one
    kept-alive :mod:`http.client` connection per thread and server: less than half the
    time ``httpx`` takes for such a request (see the README's "Speed")."""

    def __init__(self) -> None:
        self._local = threading.local()
        self._all: list[http.client.HTTPConnection] = []
        self._lock = threading.Lock()

    def _connection(self, base: str, timeout: Optional[float]) -> http.client.HTTPConnection:
        conns = getattr(self._local, "conns", None)
        if conns is None:
            conns = self._local.conns = {}
        conn = conns.get(base)
        if conn is None:
            parts = urlsplit(base)
            cls = (
                http.client.HTTPSConnection
                if parts.scheme == "https"
                else http.client.HTTPConnection
            )
            conn = cls(parts.hostname or "127.0.0.1", parts.port, timeout=timeout)
            conn.connect()
            conn.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            conn._prefix = parts.path.rstrip("/")  # type: ignore[attr-defined]
            conns[base] = conn
            with self._lock:
                self._all.append(conn)
        elif conn.timeout != timeout:
            conn.timeout = timeout
            conn.sock.settimeout(timeout)
        return conn

    def _drop(self, base: str) -> None:
        conns = getattr(self._local, "conns", None)
        conn = conns.pop(base, None) if conns else None
        if conn is not None:
            conn.close()
            with self._lock:
                if conn in self._all:
                    self._all.remove(conn)

    def send(self, out: Send) -> _Reply:
        for attempt in (0, 1):
            conns = getattr(self._local, "conns", None)
            fresh = not conns or out.base not in conns
            try:
                conn = self._connection(out.base, out.timeout)
                conn.request(
                    out.method,
                    conn._prefix + out.path,  # type: ignore[attr-defined]
                    body=out.data,
                    headers=out.headers,
                )
                resp = conn.getresponse()
                reply = _Reply(resp)
                if resp.will_close:
                    self._drop(out.base)
                return reply
            except _STALE as e:
                self._drop(out.base)
                if fresh or attempt == 1:
                    raise http_failure(out, e) from e
            except (OSError, http.client.HTTPException) as e:
                self._drop(out.base)
                raise http_failure(out, e) from e
        raise AssertionError("unreachable")

    def close(self) -> None:
        with self._lock:
            conns, self._all = self._all, []
        for c in conns:
            c.close()
        self._local = threading.local()


class RestClient(BatchOperations, Client):
    """The REST API of a territory server.

    ``RestClient("http://127.0.0.1:8080")`` (``host:port`` is read as
    ``http://host:port``; see :mod:`territory_client.address`). Every method of
    :class:`~territory_client.Client`; errors are
    :class:`~territory_client.TerritoryError` with the server's ``code`` and the HTTP
    status. Safe to share between threads.

    A replica that does not own a match, batch or tournament answers ``307`` with the
    owner's ``Location``: the client sends the same request there (method, body and
    headers, the tokens included; at most 3 redirects, then ``elsewhere``) and sends that
    resource's later requests to the owner directly (see the README's "Replicas").
    """

    transport = "rest"
    _ops = RestOps

    def __init__(self, url: str = DEFAULT_REST, *, timeout: float = 120.0) -> None:
        self.url = rest_url(url)
        self.timeout = timeout
        self._http = new_pool(httpx.Client, timeout)
        self._steps = _Steps()
        # Resource -> the base URL of the replica that owns it, once redirected there.
        self._owners = Owners()
        # The owner tokens of the tournaments and trainings this client created.
        self._owner_tokens = OwnerTokens()

    # ----- transport -----

    def _exchange(self, op: Http) -> Generator[Send, Any, Any]:
        return rest_exchange(self, op)

    def _sender(self, op: Http) -> Callable[[Send], Any]:
        if op.parse is None:
            return self._open
        return self._steps.send if op.hot else self._send

    def _send(self, out: Send) -> httpx.Response:
        try:
            return self._http.request(
                out.method, _url(out), content=out.data, headers=out.headers, timeout=out.timeout
            )
        except httpx.HTTPError as e:
            raise http_failure(out, e) from e

    def _open(self, out: Send) -> httpx.Response:
        """An event stream's reply, its body left to read (read at once when it is not
        the stream: a redirect, an error)."""
        try:
            request = self._http.build_request(
                out.method, _url(out), headers=out.headers, timeout=out.timeout
            )
            reply = self._http.send(request, stream=True)
            if reply.status_code >= 300:
                try:
                    reply.read()
                finally:
                    reply.close()
            return reply
        except httpx.HTTPError as e:
            raise http_failure(out, e) from e

    def _call(
        self,
        method: str,
        path: str,
        body: Any = None,
        *,
        token: Optional[str] = None,
        admin_token: Optional[str] = None,
        raw: Optional[bytes] = None,
        timeout: Optional[float] = None,
    ) -> Any:
        """The JSON reply of one request (redirects followed, errors raised)."""
        op = Http(
            method, path, body, raw=raw, token=token, admin_token=admin_token, timeout=timeout
        )
        return run(rest_exchange(self, op), self._send)

    def _events(self, op: Http) -> Iterator[tuple[str, str]]:
        """The (event, data) pairs of a Server-Sent Events endpoint, on a connection of
        their own (closed when the iteration ends or is abandoned)."""
        reply = run(rest_exchange(self, op), self._open)
        parser = EventParser()
        try:
            for line in reply.iter_lines():
                done = parser.line(line)
                if done is not None:
                    yield done
        except httpx.HTTPError as e:
            raise TerritoryError("connection_failed", f"event stream: {e}", transport="rest") from e
        finally:
            reply.close()

    # ----- batches -----

    def play_batch(
        self,
        preset: Optional[str] = "paper-6x6",
        *,
        num_matches: int,
        role: str = "invader",
        opponent: Union[str, Sequence[str]] = "random",
        seed: Optional[int] = None,
        record: Optional[str] = None,
        game: Optional[Mapping[str, Any]] = None,
        reproducible: bool = False,
    ) -> "RestBatchSession":
        """A new batch as a session (:class:`RestBatchSession`: ``step``, ``reset``,
        ``close``, as :meth:`GrpcClient.play_batch <territory_client.GrpcClient.play_batch>`
        gives over the ``PlayBatch`` stream)."""
        created = self.create_batch(
            preset,
            num_matches=num_matches,
            role=role,
            opponent=opponent,
            seed=seed,
            record=record,
            game=game,
            reproducible=reproducible,
        )
        return RestBatchSession(self, created.batch, created.token, created.observations)

    # ----- event streams -----

    def watch_training(self, training_id: str) -> Iterator[Training]:
        """Server-Sent Events of ``GET /v1/trainings/{id}/events``, on a connection of
        their own (closed when the iteration ends or is abandoned)."""
        for event, data in self._events(RestOps.watch_training(training_id)):
            training = training_event(event, data)
            if training is not None:
                yield training
                if training.finished:
                    return

    def watch_tournament(self, tournament_id: str) -> Iterator[TournamentEvent]:
        """Server-Sent Events of ``GET /v1/tournaments/{id}/events``."""
        for event, data in self._events(RestOps.watch_tournament(tournament_id)):
            ev = tournament_event(event, data)
            if ev is not None:
                yield ev
                if ev.tournament is not None and ev.tournament.finished:
                    return

    # ----- tournaments -----

    def compete(
        self,
        tournament_id: str,
        token: str,
        agent: Agent,
        *,
        on_match_start: Optional[Callable[[Assignment], None]] = None,
        on_match_end: Optional[Callable[[MatchPlayed], None]] = None,
        wait_ms: int = 30_000,
        takeover_timeout: float = DEFAULT_TAKEOVER_TIMEOUT,
    ) -> CompeteSummary:
        """Plays the tournament over REST: the long-poll (``GET
        /v1/tournaments/{id}/next``) for each match, then the match endpoints with the
        match's seat token. While a match is played a second long-poll stays open in a
        thread, so that the entrant counts as present however long the match lasts.

        When the replica coordinating the tournament dies, the long-poll is sent again to
        this client's URL (see :mod:`territory_client._takeover`) for up to
        ``takeover_timeout`` seconds of failures in a row; a match whose replica went away
        ends there, and the pairing comes again as a new match once another replica took
        the tournament over."""
        takeover = Takeover(takeover_timeout)
        played: list[MatchPlayed] = []
        after: Optional[str] = None
        entrant, status = "", None
        # A match a lost connection cut: ended once the next assignment is another match.
        cut: Optional[_Cut] = None
        presence = _Presence(self, tournament_id, token)

        def end_cut() -> None:
            nonlocal cut
            if cut is None:
                return
            result = match_played(self, cut.assignment, cut.moves, cut.errors, tries=2)
            cut = None
            played.append(result)
            if on_match_end is not None:
                on_match_end(result)

        try:
            while True:
                try:
                    nm = self.next_match(tournament_id, token, wait_ms=wait_ms, after=after)
                except TerritoryError as e:
                    if e.code == "tournament_over" and entrant:
                        break  # it ended after this entrant's last match
                    pause = takeover.pause(e, joined=bool(entrant))
                    if pause is None:
                        raise  # a tournament over before it joined raises, as over gRPC
                    time.sleep(pause)  # its coordinator is being replaced: ask again
                    continue
                takeover.answered()
                entrant = nm.entrant
                if nm.match is None:
                    if nm.status in FINAL_TOURNAMENT_STATUSES:
                        status = nm.status
                        break
                    continue
                a = nm.match
                # The same match again after a lost connection: its owner is alive, play on.
                carried = cut if cut is not None and cut.assignment.match_id == a.match_id else None
                if carried is None:
                    end_cut()
                    if on_match_start is not None:
                        on_match_start(a)
                cut = None
                presence.during(a.match_id)
                try:
                    result = self._play_assignment(a, agent, takeover, carried)
                finally:
                    presence.during(None)
                if isinstance(result, _Cut):
                    # Not `after` = this match: if it is still offered, it is played on.
                    cut = result
                    continue
                played.append(result)
                after = a.match_id
                if on_match_end is not None:
                    on_match_end(result)
            end_cut()
        finally:
            presence.stop()
        return compete_summary(self, tournament_id, entrant, status, played)

    def _play_assignment(
        self,
        a: Assignment,
        agent: Agent,
        takeover: Optional[Takeover] = None,
        carried: Optional["_Cut"] = None,
    ) -> Union[MatchPlayed, "_Cut"]:
        """Plays one match of a tournament (see :func:`assignment_play`)."""

        def send(item: Any) -> Any:
            if isinstance(item, Observation):
                return choose(agent, item)
            return run(rest_exchange(self, item), self._send)

        played = run(assignment_play(a, takeover, carried), send)
        return played if isinstance(played, _Cut) else match_played(self, *played)

    # ----- lifetime -----

    def close(self) -> None:
        self._http.close()
        self._steps.close()

    def __repr__(self) -> str:
        return f"RestClient({self.url!r})"


class RestBatchSession:
    """A batch played over REST, with the methods of the gRPC
    :class:`~territory_client.BatchSession`: :meth:`step`, :meth:`reset`,
    :meth:`close`. ``batch``, ``token`` and ``observations`` (the last reply) are
    attributes. :meth:`leave` (and leaving a ``with`` block) leaves the batch open."""

    def __init__(
        self,
        client: RestClient,
        batch: Batch,
        token: str,
        observations: Optional[BatchObservations] = None,
    ) -> None:
        self._client = client
        #: The batch when it was opened (or joined).
        self.batch = batch
        #: The batch's token.
        self.token = token
        #: The last reply.
        self.observations = observations
        #: The batch as it was closed, once it has been.
        self.ended: Optional[Batch] = None

    @property
    def batch_id(self) -> str:
        return self.batch.id

    def step(self, actions: Any) -> BatchObservations:
        self.observations = self._client.step_batch(self.batch.id, self.token, actions)
        return self.observations

    def reset(self, seed: Optional[int] = None) -> BatchObservations:
        self.observations = self._client.reset_batch(self.batch.id, self.token, seed=seed)
        return self.observations

    def close(self) -> Batch:
        if self.ended is None:
            self.ended = self._client.close_batch(self.batch.id, self.token)
        return self.ended

    def leave(self) -> None:
        """Nothing to end over REST: the batch stays open."""

    @property
    def is_open(self) -> bool:
        return self.ended is None

    def __enter__(self) -> "RestBatchSession":
        return self

    def __exit__(self, *exc: object) -> None:
        self.leave()


class _Cut:
    """A tournament match whose play a lost connection stopped: what was played of it."""

    __slots__ = ("assignment", "moves", "errors")

    def __init__(self, assignment: Assignment, moves: int, errors: list[str]) -> None:
        self.assignment, self.moves, self.errors = assignment, moves, errors


class _Presence:
    """A long-poll kept open in a thread while a match is played over the match
    endpoints. The server counts a remote entrant as present while it has a poll (or a
    Compete stream) open, or within the grace period after one; playing a match's moves
    does not count, so without this an entrant whose match outlasts the grace period
    would forfeit its next pairing the moment that match ends."""

    def __init__(self, client: "RestClient", tournament_id: str, token: str) -> None:
        self._client, self._tid, self._token = client, tournament_id, token
        self._after: Optional[str] = None
        self._stopped = False
        self._cond = threading.Condition()
        self._thread: Optional[threading.Thread] = None

    def during(self, match_id: Optional[str]) -> None:
        """Polls while match ``match_id`` is played (None: not any more)."""
        with self._cond:
            self._after = match_id
            self._cond.notify_all()
        if match_id is not None and self._thread is None:
            self._thread = threading.Thread(
                target=self._run, name="territory-presence", daemon=True
            )
            self._thread.start()

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            self._after = None
            self._cond.notify_all()

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._after is None and not self._stopped:
                    self._cond.wait()
                if self._stopped:
                    return
                after = self._after
            started = time.monotonic()
            pause = 0.05
            try:
                nm = self._client.next_match(self._tid, self._token, wait_ms=20_000, after=after)
                if nm.status in FINAL_TOURNAMENT_STATUSES:
                    return
            except TerritoryError as e:
                if e.code in ("tournament_over", "wrong_token", "tournament_not_found"):
                    return
                # The coordinator may be gone (compete rides that through): no busy loop.
                pause = min(e.retry_after or 0.5, 2.0)
            if time.monotonic() - started < pause:
                # The next match is waiting, or the poll failed: no busy loop until then.
                with self._cond:
                    if not self._stopped:
                        self._cond.wait(pause)


def assignment_play(
    a: Assignment, takeover: Optional[Takeover], carried: Optional[_Cut]
) -> Generator[Any, Any, Any]:
    """One match of a tournament played over the match endpoints, for
    :func:`~territory_client.base.run`: it yields the requests to make (:class:`Http`)
    and the observations to choose an action for, and returns ``(assignment, moves,
    errors)`` once the match is over. Observations come from the moves' results and, at
    each episode's start, from the match view (a reset would also give it, but abandons
    an episode the server has already moved on in when this seat was late).

    A connection lost to the match's replica (with ``takeover`` riding through one) ends
    the play: the :class:`_Cut` returned holds what was played."""
    token = a.token or ""
    moves, errors = (0, []) if carried is None else (carried.moves, carried.errors)
    over = {"match_over", "match_closed", "match_not_found"}

    def fresh() -> Generator[Any, Any, tuple[str, Optional[Observation]]]:
        m = yield RestOps.get_match(a.match_id)
        return m.status, cv.observation_of_match(m, a.role) if m.status == "open" else None

    # A step waits for the other seat up to the move's deadline.
    timeout = a.move_deadline_ms / 1000 + 30.0
    path = f"/v1/matches/{_seg(a.match_id)}/step"
    try:
        status, obs = yield from fresh()
        while status == "open" and obs is not None:
            action = yield obs
            moves += 1
            raw = json.dumps({"action": action, "step": obs.step}).encode()
            try:
                r = yield Http(
                    "POST", path, raw=raw, token=token, timeout=timeout, parse=cv.step_from_json
                )
            except TerritoryError as e:
                if e.code in over:
                    break
                if e.code in ("illegal_action", "unknown_action"):
                    errors.append(f"{e.code}: {e.message}")
                    continue  # the same position again
                if e.code in ("stale_step", "episode_over", "move_pending"):
                    # The server moved on without this seat (its deadline passed).
                    errors.append(f"{e.code}: {e.message}")
                    status, obs = yield from fresh()
                    continue
                raise
            status = r.match_status
            if status != "open":
                break
            if r.done:
                # The server has started the next episode already.
                status, obs = yield from fresh()
            else:
                obs = r.observation
    except TerritoryError as e:
        if takeover is None or not takeover.enabled or not lost(e):
            raise
        errors.append(cut_note(e))  # its replica is gone: the match ends here
        return _Cut(a, moves, errors)
    return a, moves, errors


def match_body(
    preset: Optional[str],
    invader: str,
    defender: str,
    seed: Optional[int],
    move_deadline_ms: Optional[int],
    game: Optional[Mapping[str, Any]],
    reproducible: bool = False,
) -> dict[str, Any]:
    """The body of ``POST /v1/matches``."""
    check_seats(invader, defender, "rest")
    body: dict[str, Any] = {
        "invader": _seat(invader, preset if game is None else None, "invader"),
        "defender": _seat(defender, preset if game is None else None, "defender"),
    }
    if game is not None:
        body["game"] = dict(game)
    if preset is not None and game is None:
        body["preset"] = preset
    if seed is not None:
        body["seed"] = seed
    if move_deadline_ms is not None:
        body["move_deadline_ms"] = move_deadline_ms
    if reproducible:
        body["reproducible"] = True
    return body


def batch_body(
    preset: Optional[str],
    num_matches: int,
    role: str,
    opponent: Union[str, Sequence[str]],
    seed: Optional[int],
    record: Optional[str],
    game: Optional[Mapping[str, Any]],
    reproducible: bool = False,
) -> dict[str, Any]:
    """The body of ``POST /v1/batches``."""
    check_batch_args(role, record)
    check_opponent("create_batch", opponent, "rest")
    short = preset if game is None else None
    other = "defender" if role == "invader" else "invader"
    body: dict[str, Any] = {"role": role, "num_matches": int(num_matches)}
    if game is not None:
        body["game"] = dict(game)
    elif preset is not None:
        body["preset"] = preset
    if isinstance(opponent, str):
        body["opponent"] = policy_name(opponent, short, other)
    else:
        body["opponents"] = [policy_name(o, short, other) for o in opponent]
    if seed is not None:
        body["seed"] = int(seed)
    if record is not None:
        body["record"] = record
    if reproducible:
        body["reproducible"] = True
    return body


def step_body(action: str, expected_step: Optional[int]) -> bytes:
    """The encoded body of ``POST /v1/matches/{id}/step``."""
    body: dict[str, Any] = {"action": action}
    if expected_step is not None:
        body["step"] = expected_step
    return json.dumps(body).encode()


def training_body(
    preset: Optional[str],
    defender: LearnerArg,
    invader: LearnerArg,
    iterations: int,
    seed: Optional[int],
    eval_every: Optional[int],
    eval_episodes: Optional[int],
    game: Optional[Mapping[str, Any]],
) -> dict[str, Any]:
    """The body of ``POST /v1/trainings`` (no ``seed``: the server draws one)."""
    body: dict[str, Any] = {
        "defender": _learner(defender),
        "invader": _learner(invader),
        "iterations": iterations,
    }
    if seed is not None:
        body["seed"] = seed
    if game is not None:
        body["game"] = dict(game)
    elif preset is not None:
        body["preset"] = preset
    if eval_every is not None:
        body["eval_every"] = eval_every
    if eval_episodes is not None:
        body["eval_episodes"] = eval_episodes
    return body


def tournament_body(
    preset: Optional[str],
    entrants: EntrantsArg,
    episodes: Optional[int],
    seed: Optional[int],
    move_deadline_ms: Optional[int],
    grace_ms: Optional[int],
    game: Optional[Mapping[str, Any]],
) -> dict[str, Any]:
    """The body of ``POST /v1/tournaments``."""
    body: dict[str, Any] = {"entrants": cv.entrant_specs(entrants)}
    if game is not None:
        body["game"] = dict(game)
    elif preset is not None:
        body["preset"] = preset
    for key, value in (
        ("episodes", episodes),
        ("seed", seed),
        ("move_deadline_ms", move_deadline_ms),
        ("grace_ms", grace_ms),
    ):
        if value is not None:
            body[key] = value
    return body


def next_match_path(
    tournament_id: str, wait_ms: Optional[int], after: Optional[str]
) -> tuple[str, float]:
    """The path of the long-poll ``GET /v1/tournaments/{id}/next`` and how long the server
    may hold it, in seconds (``wait_ms``: default 30 s, at most 60 s)."""
    query: dict[str, Any] = {}
    if wait_ms is not None:
        query["wait_ms"] = int(wait_ms)
    if after is not None:
        query["after"] = after
    path = f"/v1/tournaments/{_seg(tournament_id)}/next"
    if query:
        path += "?" + urlencode(query)
    return path, (30_000 if wait_ms is None else min(int(wait_ms), 60_000)) / 1000


def _seat(value: str, preset: Optional[str], role: str) -> dict[str, Any]:
    if value == REMOTE:
        return {"remote": True}
    return {"policy": policy_name(value, preset, role)}


def _learner(v: LearnerArg) -> dict[str, Any]:
    learner = cv.learner_arg(v)
    return {"algorithm": learner.algorithm, "params": dict(learner.params)}


def _error(
    status: int,
    payload: bytes,
    retry_after: Optional[str] = None,
    owner: Optional[str] = None,
    location: Optional[str] = None,
) -> TerritoryError:
    """The error of a reply of status >= 300; ``retry_after`` is its ``Retry-After``,
    ``owner`` and ``location`` its ``x-territory-owner`` and ``Location`` (a redirect's)."""
    after = parse_retry_after(retry_after)
    try:
        detail = json.loads(payload)["error"]
        return TerritoryError(
            detail["code"],
            detail["message"],
            http_status=status,
            transport="rest",
            retry_after=after,
            owner=owner,
            location=location,
        )
    except (ValueError, KeyError, TypeError):
        text = payload[:200].decode("utf-8", "replace")
        return TerritoryError(
            f"http_{status}",
            text or f"HTTP {status}",
            http_status=status,
            transport="rest",
            retry_after=after,
            owner=owner,
            location=location,
        )


def _message(payload: bytes) -> str:
    """The message of an error body (empty when it has none)."""
    try:
        return str(json.loads(payload)["error"]["message"])
    except (ValueError, KeyError, TypeError):
        return ""


