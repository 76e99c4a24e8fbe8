"""The asyncio clients: :class:`RestClient` and :class:`GrpcClient` with the methods of
the blocking ones (:class:`territory_client.RestClient`, :class:`territory_client.GrpcClient`),
as coroutines, for agents that play many seats in one event loop.

.. code-block:: python

    import asyncio
    from territory_client import aio

    async def main():
        async with aio.GrpcClient("127.0.0.1:50051") as client:
            match = await client.create_match("paper-6x6", defender="minimax-q", seed=7)
            session = await client.play(match.id, match.tokens["invader"])
            result = await session.act("right")
            await session.close()

    asyncio.run(main())

- The same arguments, results (the dataclasses of :mod:`territory_client.types`) and
  errors (:class:`~territory_client.TerritoryError`, with the same codes) as the blocking
  clients; ``watch_training`` and ``watch_tournament`` are async iterators;
  ``compete(id, token, agent)`` takes a plain or an ``async`` agent.
- gRPC runs on ``grpc.aio``; REST on a small HTTP/1.1 client over asyncio streams (one
  kept-alive connection per request in flight, a connection of its own for each event
  stream), with no dependency beyond the blocking client's.
- The addresses are those of :mod:`territory_client.address`; :func:`connect` picks the
  transport by the address's form.
- A client belongs to the event loop it is first used in.
- A request for a resource that lives on another replica is followed to its owner as
  the blocking clients follow it (see :mod:`territory_client._redirect`).
"""

from __future__ import annotations

import asyncio
import contextlib
from abc import ABC, abstractmethod
import inspect
import json
import socket
import ssl
import time
from typing import Any, AsyncIterator, Awaitable, Callable, Mapping, Optional, Sequence, Union
from urllib.parse import urlsplit

import grpc
import grpc.aio

from . import _convert as cv
from ._pb import territory_pb2 as pb
from ._pb import territory_pb2_grpc as pb_grpc
from .address import (
    BODY_LIMIT,
    DEFAULT_GRPC,
    DEFAULT_REST,
    grpc_address,
    is_refused,
    not_rest_error,
    refused_advice,
    rest_url,
    transport_of,
)
from .base import REMOTE, EntrantsArg, LearnerArg, OwnerTokens
from ._takeover import DEFAULT_TAKEOVER_TIMEOUT, Takeover, at_owner, cut_note, lost
from .errors import TerritoryError, check_step
from .grpc_client import (
    _OVER,
    _STATUS_NAMES,
    _Stubs,
    _action,
    _game,
    _match_key,
    _tournament_key,
    admin_metadata,
    list_matches_request,
    list_tournaments_request,
    match_request,
    no_entrant_token,
    no_next_match,
    owner_metadata,
    redirect_target,
    rpc_error,
    step_request,
    tournament_request,
    training_request,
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
from .rest import (
    _Cut,
    _error,
    _message,
    _seg,
    match_body,
    next_match_path,
    step_body,
    training_body,
    tournament_body,
)
from .types import (
    FINAL_TOURNAMENT_STATUSES,
    Assignment,
    CompeteSummary,
    CreatedMatch,
    CreatedTournament,
    Match,
    MatchPlayed,
    NextMatch,
    Observation,
    Policy,
    PolicyDocument,
    Preset,
    Replay,
    Solution,
    StepResult,
    Tournament,
    TournamentEvent,
    Training,
)

__all__ = ["AsyncAgent", "GrpcClient", "PlaySession", "RestClient", "compete", "connect"]

#: An agent of :meth:`compete`: the seat's observation -> an action name or an index
#: into ``observation.legal_actions``, returned or awaited.
AsyncAgent = Callable[[Observation], Union[str, int, Awaitable[Union[str, int]]]]

_JSON = "application/json"


async def _choose(agent: AsyncAgent, observation: Observation) -> str:
    action = agent(observation)
    if inspect.isawaitable(action):
        action = await action
    if isinstance(action, str):
        return action
    if isinstance(action, int) and not isinstance(action, bool):
        return observation.legal_actions[action]
    raise TypeError(f"an agent returns an action name or an index, got {action!r}")


class _Client(ABC):
    """What both asyncio clients share: the helpers built on their methods."""

    transport = ""

    @abstractmethod
    async def get_match(self, match_id: str) -> Match:
        """A match, open or over."""

    @abstractmethod
    async def get_tournament(self, tournament_id: str) -> Tournament:
        """A tournament with its standings."""

    @abstractmethod
    def watch_training(self, training_id: str) -> AsyncIterator[Training]:
        """Follows a job: yields it now, then after every progress update."""

    @abstractmethod
    async def get_training(self, training_id: str) -> Training:
        """A training job."""

    @abstractmethod
    async def close(self) -> None:
        """Closes the client's connections (not any match)."""

    async def wait_training(self, training_id: str, timeout: Optional[float] = None) -> Training:
        """Follows a job to its end and returns its final state (``training_timeout``
        when ``timeout`` seconds pass first; the job goes on)."""
        started = time.monotonic()

        async def follow() -> Optional[Training]:
            last = None
            events = self.watch_training(training_id)
            try:
                async for last in events:
                    if last.finished:
                        return last
            finally:
                await events.aclose()  # type: ignore[attr-defined]
            return last

        try:
            last = await asyncio.wait_for(follow(), timeout)
        except asyncio.TimeoutError:
            last = await self.get_training(training_id)
        if last is not None and not last.finished:
            last = await self.get_training(training_id)  # the stream ended early
        if last is not None and last.finished:
            return last
        raise TerritoryError(
            "training_timeout",
            f"training {training_id} is {last.status if last else 'unknown'} after "
            f"{time.monotonic() - started:.1f} s",
            transport=self.transport,
        )

    async def _played(
        self, a: Assignment, moves: int, errors: list[str], tries: int = 1
    ) -> MatchPlayed:
        m: Optional[Match] = None
        for _ in range(tries):  # a cut match is read twice: the first may go to its owner
            try:
                m = await self.get_match(a.match_id)
                break
            except TerritoryError:
                m = None
        return MatchPlayed(
            assignment=a,
            status=m.status if m is not None else "unknown",
            episodes=m.score.episodes if m is not None else 0,
            mean_distance=m.score.mean_distance if m is not None else None,
            moves=moves,
            errors=tuple(errors),
            match=m,
        )

    async def _summary(
        self, tournament_id: str, entrant: str, status: Optional[str], played: list[MatchPlayed]
    ) -> CompeteSummary:
        try:
            t: Optional[Tournament] = await self.get_tournament(tournament_id)
        except TerritoryError:
            t = None
        if t is not None:
            status = t.status if status is None or t.finished else status
        return CompeteSummary(
            tournament_id=tournament_id,
            entrant=entrant,
            status=status or "unknown",
            matches=tuple(played),
            tournament=t,
        )

    async def __aenter__(self):
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()


# ----- REST -----


class _Stale(Exception):
    """A kept-alive connection the server closed before this request reached it."""


class _Redirect(Exception):
    """An event stream's request answered with a redirect (307/308 and a Location)."""

    def __init__(self, status: int, location: str, owner: Optional[str], payload: bytes) -> None:
        super().__init__(location)
        self.status, self.location, self.owner, self.payload = status, location, owner, payload


class _Http:
    """HTTP/1.1 over asyncio streams: a pool of kept-alive connections, bodies by
    ``content-length`` or chunked, an event stream on a connection of its own."""

    def __init__(self, base: str, timeout: Optional[float]) -> None:
        parts = urlsplit(base)
        self.base = base
        self.scheme = parts.scheme
        self.host = parts.hostname or "127.0.0.1"
        self.port = parts.port or (443 if parts.scheme == "https" else 80)
        self.prefix = parts.path.rstrip("/")
        authority = parts.netloc.rsplit("@", 1)[-1]
        self.authority = authority
        self.timeout = timeout
        self._idle: list[tuple[asyncio.StreamReader, asyncio.StreamWriter]] = []

    async def _open(self) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
        context = ssl.create_default_context() if self.scheme == "https" else None
        reader, writer = await asyncio.wait_for(
            asyncio.open_connection(self.host, self.port, ssl=context), self.timeout
        )
        sock = writer.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return reader, writer

    def _head(
        self, method: str, path: str, headers: Mapping[str, str], body: Optional[bytes]
    ) -> bytes:
        lines = [f"{method} {self.prefix}{path} HTTP/1.1", f"host: {self.authority}"]
        lines += [f"{k}: {v}" for k, v in headers.items()]
        lines.append(f"content-length: {len(body or b'')}")
        return ("\r\n".join(lines) + "\r\n\r\n").encode("latin-1") + (body or b"")

    async def _status_and_headers(
        self, reader: asyncio.StreamReader, fresh: bool
    ) -> tuple[int, dict[str, str]]:
        line = await reader.readline()
        if not line:
            raise (
                _Stale() if not fresh else ConnectionResetError("the server closed the connection")
            )
        if not line.startswith(b"HTTP/1."):
            raise ConnectionResetError(f"not an HTTP/1.1 reply: {line[:40]!r}")
        status = int(line.split()[1])
        headers: dict[str, str] = {}
        while True:
            h = await reader.readline()
            if h in (b"\r\n", b"\n", b""):
                break
            name, _, value = h.decode("latin-1").partition(":")
            headers[name.strip().lower()] = value.strip()
        return status, headers

    @staticmethod
    async def _chunks(reader: asyncio.StreamReader) -> AsyncIterator[bytes]:
        while True:
            size_line = await reader.readline()
            if not size_line:
                raise asyncio.IncompleteReadError(b"", None)
            size = int(size_line.split(b";")[0].strip() or b"0", 16)
            if size == 0:
                while (await reader.readline()) not in (b"\r\n", b"\n", b""):
                    pass  # trailers
                return
            data = await reader.readexactly(size)
            await reader.readexactly(2)
            yield data

    async def _body(
        self, reader: asyncio.StreamReader, status: int, headers: dict[str, str]
    ) -> tuple[bytes, bool]:
        """The body and whether the connection may be kept."""
        keep = headers.get("connection", "").lower() != "close"
        if "chunked" in headers.get("transfer-encoding", "").lower():
            return b"".join([c async for c in self._chunks(reader)]), keep
        if "content-length" in headers:
            return await reader.readexactly(int(headers["content-length"])), keep
        if status in (204, 304) or 100 <= status < 200:
            return b"", keep
        return await reader.read(), False

    @staticmethod
    async def _early_reply(
        writer: asyncio.StreamWriter,
        reply: Callable[[], Awaitable[tuple[int, bytes, bool, dict[str, str]]]],
        timeout: Optional[float],
    ) -> tuple[int, bytes, bool, dict[str, str]]:
        """The reply to a request with a large body, read while the body is sent: a server
        refuses a body past its limit (413 ``body_too_large``) and closes the connection
        without reading the rest, so sending it fails after the answer has arrived. That
        answer is the reply (the connection is not kept); where none arrived, the send's
        error."""
        answer = asyncio.ensure_future(asyncio.wait_for(reply(), timeout))

        def drop() -> None:
            answer.cancel()
            if answer.done() and not answer.cancelled():
                answer.exception()  # retrieved: the send's error is the one raised

        try:
            await writer.drain()
        except (ConnectionResetError, BrokenPipeError) as unsent:
            try:
                status, payload, _, headers = await asyncio.wait_for(answer, 1.0)
            except Exception:
                drop()
                raise unsent from None
            return status, payload, False, headers
        except BaseException:
            drop()
            raise
        return await answer

    async def request(
        self,
        method: str,
        path: str,
        body: Optional[bytes],
        headers: Mapping[str, str],
        timeout: Optional[float],
    ) -> tuple[int, bytes, dict[str, str]]:
        """The reply's status, body and headers (names in lowercase)."""
        what = f"{method} {self.base}{path}"
        for attempt in (0, 1):
            fresh = not self._idle
            conn = None
            try:
                conn = self._idle.pop() if self._idle else await self._open()
                reader, writer = conn

                async def reply() -> tuple[int, bytes, bool, dict[str, str]]:
                    status, hdrs = await self._status_and_headers(reader, fresh)
                    payload, keep = await self._body(reader, status, hdrs)
                    return status, payload, keep, hdrs

                writer.write(self._head(method, path, headers, body))
                if body is not None and len(body) > BODY_LIMIT:
                    status, payload, keep, reply_headers = await self._early_reply(
                        writer, reply, timeout
                    )
                else:
                    await writer.drain()
                    status, payload, keep, reply_headers = await asyncio.wait_for(
                        reply(), timeout
                    )
            except _Stale:
                _close(conn)
                if attempt == 0:
                    continue
                raise TerritoryError(
                    "connection_failed",
                    f"{what}: the server closed the connection",
                    transport="rest",
                ) from None
            except (ConnectionResetError, BrokenPipeError) as e:
                _close(conn)
                if not fresh and attempt == 0:
                    continue  # a kept-alive connection the server had closed
                size = len(body) if body is not None else 0
                raise await asyncio.to_thread(
                    not_rest_error, what, self.host, self.port, e, size
                ) from e
            except asyncio.TimeoutError as e:
                _close(conn)
                raise TerritoryError(
                    "connection_failed", f"{what}: no reply within {timeout} s", transport="rest"
                ) from e
            except ssl.SSLError as e:
                _close(conn)
                raise TerritoryError(
                    "connection_failed",
                    f"{what}: TLS failed ({e}); `territory serve` speaks plain HTTP: give "
                    "http://host:port",
                    transport="rest",
                ) from e
            except (OSError, asyncio.IncompleteReadError, ValueError) as e:
                _close(conn)
                raise TerritoryError(
                    "connection_failed",
                    f"{what}: {e}{refused_advice('rest') if is_refused(e) else ''}",
                    transport="rest",
                ) from e
            except BaseException:
                _close(conn)  # cancelled mid-request: the connection's state is unknown
                raise
            if keep:
                self._idle.append(conn)
            else:
                _close(conn)
            return status, payload, reply_headers
        raise AssertionError("unreachable")

    async def events(self, path: str) -> AsyncIterator[tuple[str, str]]:
        """The (event, data) pairs of a Server-Sent Events endpoint, on a connection of
        their own (closed when the iteration ends or is abandoned)."""
        what = f"GET {self.base}{path}"
        conn = None
        try:
            try:
                conn = await self._open()
                reader, writer = conn
                writer.write(self._head("GET", path, {"accept": "text/event-stream"}, None))
                await writer.drain()
                status, headers = await asyncio.wait_for(
                    self._status_and_headers(reader, True), self.timeout
                )
            except (OSError, asyncio.IncompleteReadError, asyncio.TimeoutError) as e:
                raise TerritoryError(
                    "connection_failed",
                    f"{what}: {e}{refused_advice('rest') if is_refused(e) else ''}",
                    transport="rest",
                ) from e
            if status >= 300:
                payload, _ = await self._body(reader, status, headers)
                location = headers.get("location") if status in REDIRECT_STATUSES else None
                if location:
                    raise _Redirect(status, location, headers.get(OWNER_HEADER), payload)
                raise _error(
                    status,
                    payload,
                    headers.get("retry-after"),
                    headers.get(OWNER_HEADER),
                    headers.get("location"),
                )
            if "chunked" in headers.get("transfer-encoding", "").lower():
                source = self._chunks(reader)
            else:
                source = _until_eof(reader)
            pending = b""
            event, data = "message", []
            try:
                async for chunk in source:
                    pending += chunk
                    *lines, pending = pending.split(b"\n")
                    for raw in lines:
                        text = raw.decode("utf-8").rstrip("\r")
                        if not text:
                            if data:
                                yield event, "\n".join(data)
                            event, data = "message", []
                        elif text.startswith(":"):
                            continue
                        else:
                            name, _, value = text.partition(":")
                            value = value[1:] if value.startswith(" ") else value
                            if name == "event":
                                event = value
                            elif name == "data":
                                data.append(value)
            except (OSError, asyncio.IncompleteReadError) as e:
                raise TerritoryError(
                    "connection_failed", f"event stream: {e}", transport="rest"
                ) from e
        finally:
            _close(conn)

    def close(self) -> None:
        idle, self._idle = self._idle, []
        for conn in idle:
            _close(conn)


async def _until_eof(reader: asyncio.StreamReader) -> AsyncIterator[bytes]:
    while True:
        data = await reader.read(1 << 16)
        if not data:
            return
        yield data


def _close(conn: Optional[tuple[asyncio.StreamReader, asyncio.StreamWriter]]) -> None:
    if conn is not None:
        try:
            conn[1].close()
        except Exception:  # noqa: BLE001 - closing a broken connection
            pass


class RestClient(_Client):
    """The REST API, as coroutines: ``aio.RestClient("http://127.0.0.1:8080")``.

    Every method of :class:`territory_client.RestClient`, ``async``. Requests may run
    concurrently (each on a kept-alive connection of its own). Redirects to the replica
    that owns a match, batch or tournament are followed as the blocking client follows
    them (the same method, body and headers, at most 3 hops; later requests on that
    resource go straight to its owner)."""

    transport = "rest"

    def __init__(self, url: str = DEFAULT_REST, *, timeout: Optional[float] = 120.0) -> None:
        self.url = rest_url(url)
        self.timeout = timeout
        self._http = _Http(self.url, timeout)
        # The connection pools of the servers this client has been sent to, by base URL.
        self._pools: dict[str, _Http] = {self.url: self._http}
        # Resource -> the base URL of the replica that owns it, once redirected there.
        self._owners = Owners()
        # The owner tokens of the tournaments and trainings this client created.
        self._owner_tokens = OwnerTokens()
        self._step_bodies = {a: json.dumps({"action": a}).encode() for a in cv.ACTION_VALUES}

    def _pool(self, base: str) -> _Http:
        pool = self._pools.get(base)
        if pool is None:
            pool = self._pools[base] = _Http(base, self.timeout)
        return pool

    async def _request(
        self,
        method: str,
        path: str,
        body: Optional[bytes],
        headers: Mapping[str, str],
        timeout: Optional[float],
    ) -> tuple[int, bytes, dict[str, str]]:
        """The final reply of a request, redirects followed (as
        :meth:`territory_client.RestClient._request` follows them)."""
        owner = self._owners.get(resource_of(path)) if self._owners else None
        http = self._http if owner is None else self._pool(owner)
        at, hops = path, 0
        while True:
            try:
                status, payload, reply = await http.request(method, at, body, headers, timeout)
            except TerritoryError as e:
                if hops == 0 and owner is not None:
                    self._owners.forget(resource_of(path), owner)  # the owner is gone
                if hops or owner is not None:
                    at_owner(e, http.base)  # not the base URL's fault (see compete)
                raise
            location = reply.get("location") if status in REDIRECT_STATUSES else None
            if not location:
                break
            if hops == MAX_HOPS:
                raise too_many_hops(
                    f"{method} {self.url}{path}",
                    status,
                    location,
                    reply.get(OWNER_HEADER),
                    _message(payload),
                )
            base, at = follow(http.base, at, location)
            http, hops = self._pool(base), hops + 1
        if hops and at == path:
            self._owners.put(resource_of(path), http.base)
        return status, payload, reply

    async def _events(self, path: str) -> AsyncIterator[tuple[str, str]]:
        """The (event, data) pairs of a Server-Sent Events endpoint, redirects followed."""
        owner = self._owners.get(resource_of(path)) if self._owners else None
        http = self._http if owner is None else self._pool(owner)
        at, hops = path, 0
        while True:
            try:
                async for item in http.events(at):
                    yield item
                return
            except _Redirect as r:
                if hops == MAX_HOPS:
                    raise too_many_hops(
                        f"GET {self.url}{path}", r.status, r.location, r.owner, _message(r.payload)
                    ) from None
                base, at = follow(http.base, at, r.location)
                http, hops = self._pool(base), hops + 1
                if at == path:
                    self._owners.put(resource_of(path), http.base)
            except TerritoryError:
                if hops == 0 and owner is not None:
                    self._owners.forget(resource_of(path), owner)
                raise

    async def _call(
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
        headers = {"accept": _JSON}
        data = raw
        if data is None and body is not None:
            data = json.dumps(body).encode()
        if data is not None:
            headers["content-type"] = _JSON
        if token is not None:
            headers["authorization"] = f"Bearer {token}"
        if admin_token is not None:
            headers["x-admin-token"] = admin_token
        status, payload, reply_headers = await self._request(
            method, path, data, headers, self.timeout if timeout is None else timeout
        )
        if status >= 300:
            raise _error(
                status,
                payload,
                reply_headers.get("retry-after"),
                reply_headers.get(OWNER_HEADER),
                reply_headers.get("location"),
            )
        try:
            return json.loads(payload)
        except ValueError as e:
            raise TerritoryError(
                "protocol_error",
                f"{method} {path}: the reply is not JSON: {payload[:200]!r}",
                http_status=status,
                transport="rest",
            ) from e

    # ----- games -----

    async def list_presets(self) -> list[Preset]:
        return [cv.preset_from_json(p) for p in (await self._call("GET", "/v1/presets"))["presets"]]

    async def get_preset(self, name: str) -> Preset:
        return cv.preset_from_json(await self._call("GET", f"/v1/presets/{_seg(name)}"))

    async def solution(
        self, preset: Optional[str] = None, *, game: Optional[Mapping[str, Any]] = None
    ) -> Solution:
        if game is not None:
            reply = await self._call("POST", "/v1/solutions", {"game": dict(game)})
        elif preset is None:
            raise ValueError("name a preset or give a game spec")
        else:
            reply = await self._call("GET", f"/v1/presets/{_seg(preset)}/solution")
        return cv.solution_from_json(reply)

    # ----- matches -----

    async def create_match(
        self,
        preset: Optional[str] = "paper-6x6",
        *,
        invader: str = REMOTE,
        defender: str = REMOTE,
        seed: Optional[int] = None,
        move_deadline_ms: Optional[int] = None,
        game: Optional[Mapping[str, Any]] = None,
        reproducible: bool = False,
    ) -> CreatedMatch:
        body = match_body(
            preset, invader, defender, seed, move_deadline_ms, game, reproducible
        )
        return cv.created_from_json(await self._call("POST", "/v1/matches", body))

    async def step(
        self, match_id: str, token: str, action: str, *, expected_step: Optional[int] = None
    ) -> StepResult:
        check_step(match_id, token, action, "rest")
        raw = self._step_bodies.get(action) if expected_step is None else None
        if raw is None:
            raw = step_body(action, expected_step)
        reply = await self._call("POST", f"/v1/matches/{_seg(match_id)}/step", token=token, raw=raw)
        return cv.step_from_json(reply)

    async def reset(self, match_id: str, token: str) -> Observation:
        reply = await self._call("POST", f"/v1/matches/{_seg(match_id)}/reset", token=token)
        return cv.observation_from_json(reply["observation"])

    async def get_match(self, match_id: str) -> Match:
        return cv.match_from_json(await self._call("GET", f"/v1/matches/{_seg(match_id)}"))

    async def list_matches(self, limit: Optional[int] = None) -> list[Match]:
        path = "/v1/matches" if limit is None else f"/v1/matches?limit={int(limit)}"
        return [cv.match_from_json(m) for m in (await self._call("GET", path))["matches"]]

    async def replay(self, match_id: str) -> Replay:
        return cv.replay_from_json(await self._call("GET", f"/v1/matches/{_seg(match_id)}/replay"))

    async def close_match(self, match_id: str, token: str) -> Match:
        reply = await self._call("DELETE", f"/v1/matches/{_seg(match_id)}", token=token)
        return cv.match_from_json(reply)

    # ----- policies -----

    async def list_policies(self) -> list[Policy]:
        return [
            cv.policy_from_json(p) for p in (await self._call("GET", "/v1/policies"))["policies"]
        ]

    async def get_policy(self, policy: str) -> PolicyDocument:
        return cv.policy_document_from_json(await self._call("GET", f"/v1/policies/{_seg(policy)}"))

    async def upload_policy(
        self, name: str, document: Mapping[str, Any], *, admin_token: Optional[str] = None
    ) -> Policy:
        body = {"name": name, "document": dict(document)}
        return cv.policy_from_json(
            await self._call("POST", "/v1/policies", body, admin_token=admin_token)
        )

    # ----- trainings -----

    async def start_training(
        self,
        preset: Optional[str] = "paper-6x6",
        *,
        defender: LearnerArg,
        invader: LearnerArg,
        iterations: int,
        seed: Optional[int] = None,
        eval_every: Optional[int] = None,
        eval_episodes: Optional[int] = None,
        game: Optional[Mapping[str, Any]] = None,
        admin_token: Optional[str] = None,
    ) -> Training:
        body = training_body(
            preset, defender, invader, iterations, seed, eval_every, eval_episodes, game
        )
        started = cv.training_from_json(
            await self._call("POST", "/v1/trainings", body, admin_token=admin_token)
        )
        self._owner_tokens.remember("training", started.id, started.owner_token)
        return started

    async def cancel_training(
        self,
        training_id: str,
        owner_token: Optional[str] = None,
        admin_token: Optional[str] = None,
    ) -> Training:
        """Cancels a queued or running job (see :meth:`territory_client.Client.cancel_training`)."""
        token = self._owner_tokens.pick("training", training_id, owner_token)
        reply = await self._call(
            "POST",
            f"/v1/trainings/{_seg(training_id)}/cancel",
            token=token,
            admin_token=admin_token,
        )
        return cv.training_from_json(reply)

    async def get_training(self, training_id: str) -> Training:
        return cv.training_from_json(await self._call("GET", f"/v1/trainings/{_seg(training_id)}"))

    async def list_trainings(self) -> list[Training]:
        reply = await self._call("GET", "/v1/trainings")
        return [cv.training_from_json(t) for t in reply["trainings"]]

    async def watch_training(self, training_id: str) -> AsyncIterator[Training]:
        """Server-Sent Events of ``GET /v1/trainings/{id}/events``."""
        async for event, data in self._events(f"/v1/trainings/{_seg(training_id)}/events"):
            if event in ("progress", "message"):
                training = cv.training_from_json(json.loads(data))
                yield training
                if training.finished:
                    return

    # ----- tournaments -----

    async def create_tournament(
        self,
        preset: Optional[str] = "paper-6x6",
        *,
        entrants: EntrantsArg,
        episodes: Optional[int] = None,
        seed: Optional[int] = None,
        move_deadline_ms: Optional[int] = None,
        grace_ms: Optional[int] = None,
        game: Optional[Mapping[str, Any]] = None,
        admin_token: Optional[str] = None,
    ) -> CreatedTournament:
        body = tournament_body(preset, entrants, episodes, seed, move_deadline_ms, grace_ms, game)
        created = cv.created_tournament_from_json(
            await self._call("POST", "/v1/tournaments", body, admin_token=admin_token)
        )
        self._owner_tokens.remember("tournament", created.id, created.owner_token)
        return created

    async def get_tournament(self, tournament_id: str) -> Tournament:
        reply = await self._call("GET", f"/v1/tournaments/{_seg(tournament_id)}")
        return cv.tournament_from_json(reply)

    async def list_tournaments(self, limit: Optional[int] = None) -> list[Tournament]:
        path = "/v1/tournaments" if limit is None else f"/v1/tournaments?limit={int(limit)}"
        return [cv.tournament_from_json(t) for t in (await self._call("GET", path))["tournaments"]]

    async def cancel_tournament(
        self,
        tournament_id: str,
        owner_token: Optional[str] = None,
        admin_token: Optional[str] = None,
    ) -> Tournament:
        """Cancels a running tournament (see
        :meth:`territory_client.Client.cancel_tournament`): ``cancelling`` at once."""
        token = self._owner_tokens.pick("tournament", tournament_id, owner_token)
        reply = await self._call(
            "POST",
            f"/v1/tournaments/{_seg(tournament_id)}/cancel",
            token=token,
            admin_token=admin_token,
        )
        return cv.tournament_from_json(reply)

    async def watch_tournament(self, tournament_id: str) -> AsyncIterator[TournamentEvent]:
        """Server-Sent Events of ``GET /v1/tournaments/{id}/events``."""
        path = f"/v1/tournaments/{_seg(tournament_id)}/events"
        async for event, data in self._events(path):
            if event not in ("tournament", "match_started", "match_finished"):
                continue
            ev = cv.tournament_event_from_json(event, json.loads(data))
            yield ev
            if ev.tournament is not None and ev.tournament.finished:
                return

    async def next_match(
        self,
        tournament_id: str,
        token: str,
        *,
        wait_ms: Optional[int] = None,
        after: Optional[str] = None,
    ) -> NextMatch:
        path, wait_s = next_match_path(tournament_id, wait_ms, after)
        timeout = max(self.timeout or 0.0, wait_s + 30.0)
        return cv.next_match_from_json(await self._call("GET", path, token=token, timeout=timeout))

    async def compete(
        self,
        tournament_id: str,
        token: str,
        agent: AsyncAgent,
        *,
        on_match_start: Optional[Callable[[Assignment], Any]] = None,
        on_match_end: Optional[Callable[[MatchPlayed], Any]] = None,
        wait_ms: int = 30_000,
        takeover_timeout: float = DEFAULT_TAKEOVER_TIMEOUT,
    ) -> CompeteSummary:
        """Plays the tournament over REST as :meth:`territory_client.RestClient.compete`
        does: the long-poll for each match, the match endpoints to play it, and a second
        long-poll kept open while a match is played (the entrant stays present). The
        death of the tournament's coordinator is ridden through for up to
        ``takeover_timeout`` seconds of failures in a row, as there."""
        takeover = Takeover(takeover_timeout)
        played: list[MatchPlayed] = []
        after: Optional[str] = None
        entrant, status = "", None
        cut: Optional[_Cut] = None  # a match a lost connection cut (see RestClient.compete)

        async def end_cut() -> None:
            nonlocal cut
            if cut is None:
                return
            result = await self._played(cut.assignment, cut.moves, cut.errors, tries=2)
            cut = None
            played.append(result)
            await _maybe(on_match_end, result)

        while True:
            try:
                nm = await self.next_match(tournament_id, token, wait_ms=wait_ms, after=after)
            except TerritoryError as e:
                if e.code == "tournament_over" and entrant:
                    break
                pause = takeover.pause(e, joined=bool(entrant))
                if pause is None:
                    raise
                await asyncio.sleep(pause)  # its coordinator is being replaced: ask again
                continue
            takeover.answered()
            entrant = nm.entrant
            if nm.match is None:
                if nm.status in FINAL_TOURNAMENT_STATUSES:
                    status = nm.status
                    break
                continue
            a = nm.match
            carried = cut if cut is not None and cut.assignment.match_id == a.match_id else None
            if carried is None:
                await end_cut()
                await _maybe(on_match_start, a)
            cut = None
            stop = asyncio.Event()
            presence = asyncio.create_task(self._presence(tournament_id, token, a.match_id, stop))
            try:
                result = await self._play_assignment(a, agent, takeover, carried)
            finally:
                # The flag as well as the cancellation: asyncio.wait_for (before Python
                # 3.12) drops a cancellation that arrives as its awaitable completes.
                stop.set()
                presence.cancel()
                with contextlib.suppress(asyncio.CancelledError, TerritoryError):
                    await presence
            if isinstance(result, _Cut):
                cut = result  # not `after` = this match: still offered, it is played on
                continue
            played.append(result)
            after = a.match_id
            await _maybe(on_match_end, result)
        await end_cut()
        return await self._summary(tournament_id, entrant, status, played)

    async def _presence(
        self, tournament_id: str, token: str, match_id: str, stop: asyncio.Event
    ) -> None:
        """Keeps a long-poll open while a match is played (until ``stop`` is set)."""
        while not stop.is_set():
            started = time.monotonic()
            pause = 0.05
            try:
                nm = await self.next_match(tournament_id, token, wait_ms=20_000, after=match_id)
                if nm.status in FINAL_TOURNAMENT_STATUSES:
                    return
            except TerritoryError as e:
                if e.code in ("tournament_over", "wrong_token", "tournament_not_found"):
                    return
                pause = min(e.retry_after or 0.5, 2.0)  # the coordinator may be gone
            if time.monotonic() - started < pause:
                await asyncio.sleep(pause)  # the next match is waiting: no busy loop

    async def _play_assignment(
        self,
        a: Assignment,
        agent: AsyncAgent,
        takeover: Optional[Takeover] = None,
        carried: Optional[_Cut] = None,
    ) -> Union[MatchPlayed, _Cut]:
        token = a.token or ""
        moves, errors = (0, []) if carried is None else (carried.moves, carried.errors)
        over = {"match_over", "match_closed", "match_not_found"}

        async def fresh() -> tuple[str, Optional[Observation]]:
            m = await self.get_match(a.match_id)
            return m.status, cv.observation_of_match(m, a.role) if m.status == "open" else None

        timeout = max(self.timeout or 0.0, a.move_deadline_ms / 1000 + 30.0)
        path = f"/v1/matches/{_seg(a.match_id)}/step"
        try:
            status, obs = await fresh()
            while status == "open" and obs is not None:
                action = await _choose(agent, obs)
                moves += 1
                raw = json.dumps({"action": action, "step": obs.step}).encode()
                try:
                    r = cv.step_from_json(
                        await self._call("POST", path, token=token, raw=raw, timeout=timeout)
                    )
                except TerritoryError as e:
                    if e.code in over:
                        break
                    if e.code in ("illegal_action", "unknown_action"):
                        errors.append(f"{e.code}: {e.message}")
                        continue
                    if e.code in ("stale_step", "episode_over", "move_pending"):
                        errors.append(f"{e.code}: {e.message}")
                        status, obs = await fresh()
                        continue
                    raise
                status = r.match_status
                if status != "open":
                    break
                if r.done:
                    status, obs = await fresh()  # the server has started the next episode
                else:
                    obs = r.observation
        except TerritoryError as e:
            if takeover is None or not takeover.enabled or not lost(e):
                raise
            errors.append(cut_note(e))  # its replica is gone: the match ends here
            return _Cut(a, moves, errors)
        return await self._played(a, moves, errors)

    async def close(self) -> None:
        """Closes the client's connections (not any match)."""
        for pool in self._pools.values():
            pool.close()

    def __repr__(self) -> str:
        return f"aio.RestClient({self.url!r})"


async def _maybe(callback: Optional[Callable[[Any], Any]], value: Any) -> None:
    if callback is not None:
        result = callback(value)
        if inspect.isawaitable(result):
            await result


# ----- gRPC -----


async def _rpc_error(e: grpc.RpcError, target: str, transport: str = "grpc") -> TerritoryError:
    # Off the event loop: telling a REST port apart may probe the address.
    return await asyncio.to_thread(rpc_error, e, transport, target)


class GrpcClient(_Client):
    """The gRPC API, as coroutines over ``grpc.aio``: ``aio.GrpcClient("127.0.0.1:50051")``.

    Every method of :class:`territory_client.GrpcClient`, ``async``, and :meth:`play`
    for the ``Play`` stream (:class:`PlaySession`). A call sent elsewhere (the resource
    lives on another replica) is made once more on the owner, as the blocking client
    does it."""

    transport = "grpc"

    def __init__(
        self,
        target: str = DEFAULT_GRPC,
        *,
        timeout: Optional[float] = 120.0,
        options: Sequence[tuple[str, Any]] = (),
    ) -> None:
        self.target = grpc_address(target)
        self.timeout = timeout
        self._options = list(options)
        self._channel: Optional[grpc.aio.Channel] = None
        # The stubs of the replicas this client has been sent to, by gRPC address.
        self._replicas: dict[str, _Stubs] = {}
        # Resource (``matches/m_1``) -> the gRPC address of the replica that owns it.
        self._owners = Owners()
        # The owner tokens of the tournaments and trainings this client created.
        self._owner_tokens = OwnerTokens()

    @property
    def channel(self) -> grpc.aio.Channel:
        """The ``grpc.aio`` channel (opened on first use, in the running event loop)."""
        if self._channel is None:
            self._channel = grpc.aio.insecure_channel(self.target, options=self._options)
            self._games = pb_grpc.GamesStub(self._channel)
            self._policies = pb_grpc.PoliciesStub(self._channel)
            self._trainings = pb_grpc.TrainingsStub(self._channel)
            self._matches = pb_grpc.MatchesStub(self._channel)
            self._tournaments = pb_grpc.TournamentsStub(self._channel)
        return self._channel

    def _stub(self, name: str) -> Any:
        self.channel  # noqa: B018 - opens the channel and its stubs
        return getattr(self, name)

    def _on(self, target: str) -> Any:
        """What holds the stubs of a server (``_matches``, ...): this client's target,
        or a replica it has been sent to (its channel opened on first use)."""
        if target == self.target:
            self.channel  # noqa: B018 - opens the channel and its stubs
            return self
        stubs = self._replicas.get(target)
        if stubs is None:
            channel = grpc.aio.insecure_channel(target, options=self._options)
            stubs = self._replicas[target] = _Stubs(channel)
        return stubs

    async def _call(
        self,
        service: str,
        method: str,
        request: Any,
        metadata: Any = None,
        key: Optional[str] = None,
    ) -> Any:
        """A unary call; one sent elsewhere is made once more on the owner (see
        :meth:`territory_client.GrpcClient._call`)."""
        sticky = self._owners.get(key)
        target = self.target if sticky is None else sticky
        try:
            return await getattr(getattr(self._on(target), service), method)(
                request, timeout=self.timeout, metadata=metadata
            )
        except grpc.RpcError as e:
            error = await _rpc_error(e, target)
        owner = redirect_target(error)
        if owner is None:
            if sticky is not None and error.grpc_status == "UNAVAILABLE":
                self._owners.forget(key, sticky)  # the owner is gone: ask the target again
            raise error
        try:
            reply = await getattr(getattr(self._on(owner), service), method)(
                request, timeout=self.timeout, metadata=metadata
            )
        except grpc.RpcError as e:
            error = await _rpc_error(e, owner)
            if error.grpc_status != "UNAVAILABLE":
                self._owners.put(key, owner)
            raise error from None
        self._owners.put(key, owner)
        return reply

    async def _watch(
        self, service: str, method: str, request: Any, key: Optional[str] = None
    ) -> AsyncIterator[Any]:
        """The messages of a server stream; one sent elsewhere before its first message
        is opened once more on the owner (a failure after it is raised)."""
        sticky = self._owners.get(key)
        target = self.target if sticky is None else sticky
        for again in (False, True):
            call = getattr(getattr(self._on(target), service), method)(request)
            started = False
            try:
                async for message in call:
                    started = True
                    yield message
                return
            except grpc.RpcError as e:
                error = await _rpc_error(e, target)
            finally:
                call.cancel()
            owner = None if started or again else redirect_target(error)
            if owner is None:
                raise error
            target = owner
            self._owners.put(key, owner)

    # ----- games -----

    async def list_presets(self) -> list[Preset]:
        r = await self._call("_games", "ListPresets", pb.ListPresetsRequest())
        return [cv.preset_from_pb(p) for p in r.presets]

    async def get_preset(self, name: str) -> Preset:
        r = await self._call("_games", "GetPreset", pb.GetPresetRequest(name=name))
        return cv.preset_from_pb(r.preset)

    async def solution(
        self, preset: Optional[str] = None, *, game: Optional[Mapping[str, Any]] = None
    ) -> Solution:
        r = await self._call(
            "_games", "GetSolution", pb.GetSolutionRequest(game=_game(preset, game))
        )
        return cv.solution_from_pb(r.solution)

    # ----- matches -----

    async def create_match(
        self,
        preset: Optional[str] = "paper-6x6",
        *,
        invader: str = REMOTE,
        defender: str = REMOTE,
        seed: Optional[int] = None,
        move_deadline_ms: Optional[int] = None,
        game: Optional[Mapping[str, Any]] = None,
        reproducible: bool = False,
    ) -> CreatedMatch:
        req = match_request(
            preset, invader, defender, seed, move_deadline_ms, game, reproducible
        )
        return cv.created_from_pb(await self._call("_matches", "CreateMatch", req))

    async def step(
        self, match_id: str, token: str, action: str, *, expected_step: Optional[int] = None
    ) -> StepResult:
        check_step(match_id, token, action, "grpc")
        req = step_request(match_id, action, expected_step)
        r = await self._call("_matches", "Step", req, _auth(token), _match_key(match_id))
        return cv.step_from_pb(r.result)

    async def reset(self, match_id: str, token: str) -> Observation:
        req = pb.ResetRequest(match_id=match_id)
        r = await self._call("_matches", "Reset", req, _auth(token), _match_key(match_id))
        return cv.observation_from_pb(r.observation)

    async def get_match(self, match_id: str) -> Match:
        req = pb.GetMatchRequest(id=match_id)
        r = await self._call("_matches", "GetMatch", req, None, _match_key(match_id))
        return cv.match_from_pb(r.match)

    async def list_matches(self, limit: Optional[int] = None) -> list[Match]:
        r = await self._call("_matches", "ListMatches", list_matches_request(limit))
        return [cv.match_from_pb(m) for m in r.matches]

    async def replay(self, match_id: str) -> Replay:
        return cv.replay_from_pb(
            await self._call(
                "_matches", "Replay", pb.ReplayRequest(id=match_id), None, _match_key(match_id)
            )
        )

    async def close_match(self, match_id: str, token: str) -> Match:
        req = pb.CloseMatchRequest(id=match_id)
        r = await self._call("_matches", "CloseMatch", req, _auth(token), _match_key(match_id))
        return cv.match_from_pb(r.match)

    async def play(self, match_id: str, token: str) -> "PlaySession":
        """Joins a seat on a ``Play`` stream (see :class:`PlaySession`)."""
        session = PlaySession(self, match_id, token)
        await session._join()
        return session

    # ----- policies -----

    async def list_policies(self) -> list[Policy]:
        r = await self._call("_policies", "ListPolicies", pb.ListPoliciesRequest())
        return [cv.policy_from_pb(p) for p in r.policies]

    async def get_policy(self, policy: str) -> PolicyDocument:
        r = await self._call("_policies", "GetPolicy", pb.GetPolicyRequest(policy=policy))
        return PolicyDocument(
            policy=cv.policy_from_pb(r.policy), document=json.loads(r.document_json)
        )

    async def upload_policy(
        self, name: str, document: Mapping[str, Any], *, admin_token: Optional[str] = None
    ) -> Policy:
        req = pb.UploadPolicyRequest(name=name, document_json=json.dumps(dict(document)))
        r = await self._call("_policies", "UploadPolicy", req, admin_metadata(admin_token))
        return cv.policy_from_pb(r.policy)

    # ----- trainings -----

    async def start_training(
        self,
        preset: Optional[str] = "paper-6x6",
        *,
        defender: LearnerArg,
        invader: LearnerArg,
        iterations: int,
        seed: Optional[int] = None,
        eval_every: Optional[int] = None,
        eval_episodes: Optional[int] = None,
        game: Optional[Mapping[str, Any]] = None,
        admin_token: Optional[str] = None,
    ) -> Training:
        req = training_request(
            preset, defender, invader, iterations, seed, eval_every, eval_episodes, game
        )
        r = await self._call("_trainings", "StartTraining", req, admin_metadata(admin_token))
        started = cv.training_from_pb(r.training, r.owner_token)
        self._owner_tokens.remember("training", started.id, started.owner_token)
        return started

    async def cancel_training(
        self,
        training_id: str,
        owner_token: Optional[str] = None,
        admin_token: Optional[str] = None,
    ) -> Training:
        """``CancelTraining`` (see :meth:`territory_client.Client.cancel_training`)."""
        token = self._owner_tokens.pick("training", training_id, owner_token)
        req = pb.CancelTrainingRequest(id=training_id)
        r = await self._call("_trainings", "CancelTraining", req, owner_metadata(token, admin_token))
        return cv.training_from_pb(r.training)

    async def get_training(self, training_id: str) -> Training:
        r = await self._call("_trainings", "GetTraining", pb.GetTrainingRequest(id=training_id))
        return cv.training_from_pb(r.training)

    async def list_trainings(self) -> list[Training]:
        r = await self._call("_trainings", "ListTrainings", pb.ListTrainingsRequest())
        return [cv.training_from_pb(t) for t in r.trainings]

    async def watch_training(self, training_id: str) -> AsyncIterator[Training]:
        """``WatchTraining``: the job now, then one message per progress update."""
        req = pb.WatchTrainingRequest(id=training_id)
        messages = self._watch("_trainings", "WatchTraining", req)
        try:
            async for message in messages:
                training = cv.training_from_pb(message.training)
                yield training
                if training.finished:
                    return
        finally:
            await messages.aclose()  # type: ignore[attr-defined]

    # ----- tournaments -----

    async def create_tournament(
        self,
        preset: Optional[str] = "paper-6x6",
        *,
        entrants: EntrantsArg,
        episodes: Optional[int] = None,
        seed: Optional[int] = None,
        move_deadline_ms: Optional[int] = None,
        grace_ms: Optional[int] = None,
        game: Optional[Mapping[str, Any]] = None,
        admin_token: Optional[str] = None,
    ) -> CreatedTournament:
        req = tournament_request(preset, entrants, episodes, seed, move_deadline_ms, grace_ms, game)
        r = await self._call("_tournaments", "CreateTournament", req, admin_metadata(admin_token))
        created = cv.created_tournament_from_pb(r)
        self._owner_tokens.remember("tournament", created.id, created.owner_token)
        return created

    async def get_tournament(self, tournament_id: str) -> Tournament:
        req = pb.GetTournamentRequest(id=tournament_id)
        return cv.tournament_from_pb(
            (
                await self._call(
                    "_tournaments", "GetTournament", req, None, _tournament_key(tournament_id)
                )
            ).tournament
        )

    async def list_tournaments(self, limit: Optional[int] = None) -> list[Tournament]:
        r = await self._call("_tournaments", "ListTournaments", list_tournaments_request(limit))
        return [cv.tournament_from_pb(t) for t in r.tournaments]

    async def cancel_tournament(
        self,
        tournament_id: str,
        owner_token: Optional[str] = None,
        admin_token: Optional[str] = None,
    ) -> Tournament:
        """``CancelTournament`` (see :meth:`territory_client.Client.cancel_tournament`):
        ``cancelling`` at once."""
        token = self._owner_tokens.pick("tournament", tournament_id, owner_token)
        req = pb.CancelTournamentRequest(id=tournament_id)
        md = owner_metadata(token, admin_token)
        key = _tournament_key(tournament_id)
        r = await self._call("_tournaments", "CancelTournament", req, md, key)
        return cv.tournament_from_pb(r.tournament)

    async def watch_tournament(self, tournament_id: str) -> AsyncIterator[TournamentEvent]:
        """``WatchTournament``: the tournament now, then its events until it is over."""
        req = pb.WatchTournamentRequest(id=tournament_id)
        key = _tournament_key(tournament_id)
        messages = self._watch("_tournaments", "WatchTournament", req, key)
        try:
            async for message in messages:
                ev = cv.tournament_event_from_pb(message)
                yield ev
                if ev.tournament is not None and ev.tournament.finished:
                    return
        finally:
            await messages.aclose()  # type: ignore[attr-defined]

    async def next_match(
        self,
        tournament_id: str,
        token: str,
        *,
        wait_ms: Optional[int] = None,
        after: Optional[str] = None,
    ) -> NextMatch:
        """Not over gRPC (its entrants play on the ``Compete`` stream): raises
        ``not_supported``, as :meth:`territory_client.GrpcClient.next_match` does."""
        raise no_next_match()

    async def compete(
        self,
        tournament_id: str,
        token: str,
        agent: AsyncAgent,
        *,
        on_match_start: Optional[Callable[[Assignment], Any]] = None,
        on_match_end: Optional[Callable[[MatchPlayed], Any]] = None,
        takeover_timeout: float = DEFAULT_TAKEOVER_TIMEOUT,
    ) -> CompeteSummary:
        """Plays the tournament on one ``Compete`` stream, as
        :meth:`territory_client.GrpcClient.compete` does (a stream lost with the
        tournament's coordinator is joined again, for up to ``takeover_timeout`` seconds
        of failures in a row)."""
        if not token:
            raise no_entrant_token()
        takeover = Takeover(takeover_timeout)
        join = pb.CompeteRequest(join=pb.CompeteJoin(tournament_id=tournament_id, token=token))
        key = _tournament_key(tournament_id)
        played: list[MatchPlayed] = []
        entrant, status = "", None
        current: Optional[Assignment] = None
        moves, errors = 0, []
        # Whether the stream of the current match was lost (its match is then cut).
        cut = False

        async def end_cut() -> None:
            nonlocal current, cut
            if current is not None and cut:
                done = await self._played(current, moves, errors, tries=2)
                current, cut = None, False
                played.append(done)
                await _maybe(on_match_end, done)

        while True:  # one pass per stream: a stream lost with its replica is joined again
            try:
                call, first = await self._first_answer("_tournaments", "Compete", join, key)
            except TerritoryError as e:
                if e.code == "tournament_over" and entrant:
                    break  # it ended while the stream was down
                pause = takeover.pause(e, joined=bool(entrant))
                if pause is None:
                    raise
                await asyncio.sleep(pause)  # its coordinator is being replaced: ask again
                continue
            at = self._owners.get(key) or self.target
            try:
                if first is grpc.aio.EOF:
                    raise TerritoryError(
                        "stream_ended",
                        "the server ended the Compete stream before `joined`",
                        transport="stream",
                    )
                if first.WhichOneof("kind") != "joined":
                    raise TerritoryError(
                        "protocol_error", f"expected `joined`, got {first}", transport="stream"
                    )
                entrant = first.joined.entrant
                takeover.answered()
                while True:
                    try:
                        resp = await call.read()
                    except grpc.RpcError as e:
                        if e.code() == grpc.StatusCode.OK:
                            break
                        if _core_failure(e):
                            # A move written as the connection died fails the call so.
                            raise TerritoryError(
                                "unavailable",
                                f"the Compete stream's connection failed ({e.details()})",
                                grpc_status="UNAVAILABLE",
                                transport="stream",
                            ) from None
                        raise await _rpc_error(e, at, "stream") from None
                    if resp is grpc.aio.EOF:
                        break
                    kind = resp.WhichOneof("kind")
                    if kind == "turn":
                        t = resp.turn
                        if t.HasField("error"):
                            errors.append(t.error)
                        action = await _choose(agent, cv.observation_from_pb(t.observation))
                        moves += 1
                        move = pb.CompeteMove(
                            match_id=t.match_id, turn=t.turn, action=_action(action)
                        )
                        with contextlib.suppress(grpc.RpcError, asyncio.InvalidStateError):
                            await call.write(pb.CompeteRequest(move=move))
                    elif kind == "match_started":
                        m = resp.match_started
                        if cut and current is not None and current.match_id == m.match_id:
                            cut = False  # the match a lost stream cut goes on
                            continue
                        await end_cut()
                        current = cv.assignment_from_pb(tournament_id, m)
                        moves, errors = 0, []
                        await _maybe(on_match_start, current)
                    elif kind == "match_ended":
                        if current is not None and current.match_id == resp.match_ended.match_id:
                            done = await self._played(current, moves, errors)
                            current, cut = None, False
                            played.append(done)
                            await _maybe(on_match_end, done)
                    elif kind == "tournament_ended":
                        status = cv.tournament_status_from_pb(resp.tournament_ended)
                break
            except TerritoryError as e:
                if status is not None or not takeover.enabled or not lost(e):
                    raise
                if at != self.target:
                    self._owners.forget(key, at)  # ask the target again
                pause = takeover.pause(e, joined=True)
                if pause is None:
                    raise
                if current is not None and not cut:
                    cut = True
                    errors.append(cut_note(e))
                await asyncio.sleep(pause)
            finally:
                call.cancel()
        await end_cut()
        return await self._summary(tournament_id, entrant, status, played)

    async def _first_answer(
        self, service: str, method: str, first: Any, key: str
    ) -> tuple[Any, Any]:
        """Opens a bidirectional stream, writes its first message and reads the first
        answer: (the call, the answer). A stream that fails with UNAVAILABLE naming the
        owner (``x-territory-owner-grpc``) at its first answer is opened once more on the
        owner with the same first message (see
        :func:`territory_client.grpc_client._first_answer`)."""
        sticky = self._owners.get(key)
        target = self.target if sticky is None else sticky
        for again in (False, True):
            call = getattr(getattr(self._on(target), service), method)()
            try:
                with contextlib.suppress(asyncio.InvalidStateError):
                    await call.write(first)  # a call already over says why at read()
                answer = await call.read()
            except grpc.RpcError as e:
                call.cancel()
                error = await _rpc_error(e, target, "stream")
                owner = None if again else redirect_target(error)
                if owner is None:
                    if target == sticky and error.grpc_status == "UNAVAILABLE":
                        self._owners.forget(key, sticky)  # the owner is gone
                    if target != self.target:
                        at_owner(error, target)  # not the target's fault (see compete)
                    raise error from None
                target = owner
                continue
            except BaseException:
                call.cancel()
                raise
            if target != self.target:
                self._owners.put(key, target)
            return call, answer
        raise AssertionError("unreachable")

    async def close(self) -> None:
        """Closes the channels (not any match)."""
        replicas, self._replicas = list(self._replicas.values()), {}
        for stubs in replicas:
            await stubs.channel.close()
        if self._channel is not None:
            await self._channel.close()
            self._channel = None

    def __repr__(self) -> str:
        return f"aio.GrpcClient({self.target!r})"


def _core_failure(e: grpc.RpcError) -> bool:
    """Whether a call failed in grpc's core rather than with a status of the server (which
    always names its error code): INTERNAL ``Internal error from Core``, what a stream
    gets when a message is written as its connection dies."""
    try:
        if e.code() != grpc.StatusCode.INTERNAL or e.details() != "Internal error from Core":
            return False
        return not any(k == "x-error-code" for k, _ in (e.trailing_metadata() or ()))
    except Exception:  # noqa: BLE001 - not an aio call error
        return False


def _auth(token: str) -> tuple[tuple[str, str], ...]:
    return (("authorization", f"Bearer {token}"),)


class PlaySession:
    """One seat on a ``Play`` stream, as coroutines: ``session = await client.play(id,
    token)``; then :meth:`act`, :meth:`reset`, :meth:`close` (closes the match) or
    :meth:`leave` (keeps it open), as :class:`territory_client.PlaySession` has them.
    A refused request raises :class:`~territory_client.TerritoryError` and the stream
    goes on; once the match is no longer open every call raises ``match_over``.
    :meth:`submit` and :meth:`receive` split :meth:`act` in two. One coroutine at a
    time uses a session."""

    def __init__(self, client: GrpcClient, match_id: str, token: str) -> None:
        self.match_id = match_id
        self._client, self._token = client, token
        self._call: Any = None
        self._open = False
        self._pending = 0
        #: The match as it ended (closed, forfeited, expired), once it has.
        self.ended: Optional[Match] = None

    async def _join(self) -> None:
        join = pb.PlayRequest(
            seq=0, join=pb.PlayRequest.Join(match_id=self.match_id, token=self._token)
        )
        # Sent elsewhere (the match lives on another replica), the stream moves to the owner.
        self._call, resp = await self._client._first_answer(
            "_matches", "Play", join, _match_key(self.match_id)
        )
        if resp is grpc.aio.EOF:
            self._call.cancel()
            raise TerritoryError(
                "stream_ended",
                "the server ended the Play stream before `joined`",
                transport="stream",
            )
        if resp.WhichOneof("response") != "joined":
            self._call.cancel()
            raise TerritoryError(
                "protocol_error", f"expected `joined`, got {resp}", transport="stream"
            )
        j = resp.joined
        self._open = True
        #: The seat's role.
        self.role: str = cv.ROLE_NAMES.get(j.role, "unspecified")
        #: The seat's last observation (when it joined, then after every act and reset).
        self.observation: Observation = cv.observation_from_pb(j.observation)
        #: The match when the seat joined (game spec, deadline, seats).
        self.match: Match = cv.match_from_pb(j.match)

    async def _read(self) -> Any:
        try:
            resp = await self._call.read()
        except grpc.RpcError as e:
            self._open = False
            self._call.cancel()
            raise await _rpc_error(e, self._client.target, "stream") from None
        if resp is grpc.aio.EOF:
            self._open = False
            raise TerritoryError(
                "stream_ended", "the server ended the Play stream", transport="stream"
            )
        return resp

    async def _answer(self, expected: str) -> Any:
        resp = await self._read()
        self._pending -= 1
        kind = resp.WhichOneof("response")
        if kind == expected:
            return getattr(resp, kind)
        if kind == "error":
            e = resp.error
            status = _STATUS_NAMES.get(e.status_code, "UNKNOWN")
            error = TerritoryError(e.code, e.message, grpc_status=status, transport="stream")
            if e.code in _OVER and self._pending == 0:
                with contextlib.suppress(TerritoryError):
                    end = await self._read()  # the server's `end` follows
                    if end.WhichOneof("response") == "end":
                        self.ended = cv.match_from_pb(end.end.match)
                await self._leave()
            raise error
        if kind == "end":
            self.ended = cv.match_from_pb(resp.end.match)
            self._pending = 0
            await self._leave()
            raise self._over()
        raise TerritoryError(
            "protocol_error", f"expected `{expected}`, got `{kind}`", transport="stream"
        )

    def _over(self) -> TerritoryError:
        status = self.ended.status if self.ended is not None else "over"
        return TerritoryError(
            "match_over",
            f"the match is {status}; open a new one",
            grpc_status="FAILED_PRECONDITION",
            transport="stream",
        )

    async def _put(self, request: Any) -> None:
        if not self._open:
            if self.ended is not None:
                raise self._over()
            raise TerritoryError("stream_ended", "this Play session has ended", transport="stream")
        try:
            await self._call.write(request)
        except (grpc.RpcError, asyncio.InvalidStateError):
            # The server finished the stream (the match ended): its last word is read.
            self._pending += 1
            await self._answer("")
        self._pending += 1

    async def _leave(self) -> None:
        if self._open:
            self._open = False
            with contextlib.suppress(grpc.RpcError, asyncio.InvalidStateError):
                await self._call.done_writing()
            with contextlib.suppress(grpc.RpcError):
                while (await self._call.read()) is not grpc.aio.EOF:
                    pass

    async def submit(self, action: str, *, expected_step: Optional[int] = None) -> None:
        """Sends the seat's action for the current move; :meth:`receive` gets its result."""
        m = pb.PlayRequest(act=pb.PlayRequest.Act(action=_action(action, "stream")))
        if expected_step is not None:
            m.act.expected_step = expected_step
        await self._put(m)

    async def receive(self) -> StepResult:
        """The result of the oldest :meth:`submit`."""
        result = cv.step_from_pb(await self._answer("step"))
        self.observation = result.observation
        return result

    async def act(self, action: str, *, expected_step: Optional[int] = None) -> StepResult:
        """Plays the seat's action and returns the result of the move."""
        await self.submit(action, expected_step=expected_step)
        return await self.receive()

    async def reset(self) -> Observation:
        """Starts the next episode; returns the seat's first observation of it."""
        await self._put(pb.PlayRequest(reset=pb.PlayRequest.Reset()))
        self.observation = cv.observation_from_pb(await self._answer("observation"))
        return self.observation

    async def close(self) -> Match:
        """Closes the match and ends the stream; returns the closed match."""
        if self.ended is not None:
            await self._leave()
            return self.ended
        await self._put(pb.PlayRequest(close=pb.PlayRequest.Close()))
        try:
            end = await self._answer("end")
        except TerritoryError:
            if self.ended is not None:
                return self.ended
            raise
        self.ended = cv.match_from_pb(end.match)
        await self._leave()
        return self.ended

    async def leave(self) -> None:
        """Ends the stream and leaves the match open (another stream may join the seat)."""
        await self._leave()

    @property
    def is_open(self) -> bool:
        """Whether the stream can still carry requests."""
        return self._open

    async def __aenter__(self) -> "PlaySession":
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self._leave()


def connect(
    url: str, transport: Optional[str] = None, **kwargs: Any
) -> Union[RestClient, GrpcClient]:
    """An asyncio client for ``url``: ``transport="grpc"`` or ``"rest"``; without one the
    url's form picks it (``http(s)://`` is REST, ``host:port`` gRPC)."""
    if transport is None:
        transport = transport_of(url)
    if transport == "rest":
        return RestClient(url, **kwargs)
    if transport in ("grpc", "grpc-unary", "stream"):
        return GrpcClient(url, **kwargs)
    raise ValueError(f"transport is 'grpc' or 'rest', got {transport!r}")


async def compete(
    url: str,
    tournament_id: str,
    token: str,
    agent: AsyncAgent,
    transport: Optional[str] = None,
    **kwargs: Any,
) -> CompeteSummary:
    """Plays a whole tournament as a remote entrant from an address (see
    :meth:`GrpcClient.compete` and :meth:`RestClient.compete`)."""
    async with connect(url, transport) as client:
        return await client.compete(tournament_id, token, agent, **kwargs)
