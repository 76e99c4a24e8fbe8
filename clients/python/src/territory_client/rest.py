"""The REST client: JSON over HTTP/1.1 with one persistent connection per thread.

Built on the standard library's :mod:`http.client` rather than a general HTTP client:
a step is one small request, and the per-request overhead of the client decides the
steps per second an agent gets.
"""

from __future__ import annotations

import http.client
import json
import socket
import ssl
import threading
import time
from typing import Any, Callable, Iterator, Mapping, Optional, Sequence, Union
from urllib.parse import quote, urlencode, urlsplit

from . import _convert as cv
from .address import (
    BODY_LIMIT,
    DEFAULT_REST,
    is_refused,
    not_rest_error,
    refused_advice,
    rest_url,
)
from .base import (
    REMOTE,
    Agent,
    Client,
    EntrantsArg,
    LearnerArg,
    OwnerTokens,
    check_batch_args,
    choose,
    compete_summary,
    match_played,
    policy_name,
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
    CreatedBatch,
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

__all__ = ["RestClient", "RestBatchSession"]

_JSON = "application/json"
# Errors of a kept-alive connection that the server closed in the meantime: the request
# was not processed, so it is sent once more on a fresh connection.
_STALE = (http.client.RemoteDisconnected, BrokenPipeError, ConnectionResetError)


class RestClient(Client):
    """The REST API of a territory server.

    ``RestClient("http://127.0.0.1:8080")`` (``host:port`` is read as
    ``http://host:port``; see :mod:`territory_client.address`). Every method of
    :class:`~territory_client.Client`; errors are
    :class:`~territory_client.TerritoryError` with the server's ``code`` and the HTTP
    status. Safe to share between threads (each thread gets its own connection).

    A replica that does not own a match, batch or tournament answers ``307`` with the
    owner's ``Location``: the client sends the same request there (method, body and
    headers, the tokens included; at most 3 redirects, then ``elsewhere``) and sends that
    resource's later requests to the owner directly (see the README's "Replicas").
    """

    transport = "rest"

    def __init__(self, url: str = DEFAULT_REST, *, timeout: float = 120.0) -> None:
        self.url = rest_url(url)
        self._home = _Origin(self.url)
        # The servers this client has been sent to (replicas owning a resource), by base.
        self._origins: dict[str, _Origin] = {self.url: self._home}
        self.timeout = timeout
        self._local = threading.local()
        self._all: list[http.client.HTTPConnection] = []
        self._lock = threading.Lock()
        # Resource -> the base URL of the replica that owns it, once redirected there.
        self._owners = Owners()
        # The owner tokens of the tournaments and trainings this client created.
        self._owner_tokens = OwnerTokens()
        # Encoded step bodies, one per action (a step is the hot path).
        self._step_bodies = {a: json.dumps({"action": a}).encode() for a in cv.ACTION_VALUES}

    # ----- transport -----

    def _origin(self, base: str) -> "_Origin":
        origin = self._origins.get(base)
        if origin is None:
            origin = _Origin(base)
            if len(self._origins) < 256:
                self._origins[base] = origin
        return origin

    def _connection(self, origin: "_Origin") -> http.client.HTTPConnection:
        conns = getattr(self._local, "conns", None)
        if conns is None:
            conns = self._local.conns = {}
        conn = conns.get(origin.base)
        if conn is None:
            conn = origin.connection(self.timeout)
            conn.connect()
            conn.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            conns[origin.base] = conn
            with self._lock:
                self._all.append(conn)
        return conn

    def _drop(self, origin: "_Origin") -> None:
        conns = getattr(self._local, "conns", None)
        conn = conns.pop(origin.base, None) if conns else None
        if conn is not None:
            conn.close()
            with self._lock:
                if conn in self._all:
                    self._all.remove(conn)

    def _send(
        self,
        method: str,
        origin: "_Origin",
        path: str,
        body: Optional[bytes],
        headers: dict[str, str],
        timeout: Optional[float] = None,
    ) -> http.client.HTTPResponse:
        what = f"{method} {origin.base}{path}"
        for attempt in (0, 1):
            conns = getattr(self._local, "conns", None)
            fresh = not conns or origin.base not in conns
            try:
                conn = self._connection(origin)
                want = self.timeout if timeout is None else timeout
                if getattr(conn, "_read_timeout", self.timeout) != want:
                    conn.sock.settimeout(want)  # a long-poll waits longer than a call
                    conn._read_timeout = want  # type: ignore[attr-defined]
                try:
                    conn.request(method, origin.prefix + path, body=body, headers=headers)
                except _STALE as unsent:
                    if body is None or len(body) <= BODY_LIMIT:
                        raise
                    return self._early_reply(conn, unsent)
                return conn.getresponse()
            except _STALE as e:
                self._drop(origin)
                if fresh or attempt == 1:
                    # A port that resets HTTP/1.1 requests may be the gRPC port: say so.
                    size = len(body) if body is not None else 0
                    raise not_rest_error(what, origin.host, origin.port, e, size) from e
            except ssl.SSLError as e:
                self._drop(origin)
                raise TerritoryError(
                    "connection_failed",
                    f"{what}: TLS failed ({e}); `territory serve` speaks "
                    "plain HTTP: give http://host:port",
                    transport="rest",
                ) from e
            except http.client.BadStatusLine as e:
                self._drop(origin)
                raise not_rest_error(what, origin.host, origin.port, e) from e
            except (OSError, http.client.HTTPException) as e:
                self._drop(origin)
                advice = refused_advice("rest") if is_refused(e) else ""
                raise TerritoryError(
                    "connection_failed", f"{what}: {e}{advice}", transport="rest"
                ) from e
        raise AssertionError("unreachable")

    @staticmethod
    def _early_reply(
        conn: http.client.HTTPConnection, unsent: BaseException
    ) -> http.client.HTTPResponse:
        """The reply to a request whose body could not all be sent: a server refuses a
        body past its limit (413 ``body_too_large``) and closes the connection without
        reading the rest, so sending it fails after the answer has arrived. The
        connection is not kept. Where no reply can be read, the send's error again."""
        try:
            resp = conn.getresponse()
        except (OSError, http.client.HTTPException):
            raise unsent from None
        resp.will_close = True
        return resp

    def _request(
        self,
        method: str,
        path: str,
        body: Optional[bytes],
        headers: dict[str, str],
        timeout: Optional[float] = None,
    ) -> tuple[int, bytes, http.client.HTTPResponse]:
        """The final reply (status, body, response) of a request, redirects followed.

        A 307 or 308 with a ``Location`` (a replica that does not own the resource, see
        :mod:`territory_client._redirect`) is answered by sending the same method, body
        and headers, ``authorization`` and ``x-admin-token`` included, to the Location,
        up to ``MAX_HOPS`` times; then it fails with ``elsewhere``. The owner a
        resource's request was redirected to gets that resource's later requests
        directly."""
        owner = self._owners.get(resource_of(path)) if self._owners else None
        origin = self._home if owner is None else self._origin(owner)
        at, hops = path, 0
        while True:
            try:
                resp = self._send(method, origin, at, body, headers, timeout)
                payload = resp.read()
            except (OSError, http.client.HTTPException) as e:
                self._drop(origin)
                advice = refused_advice("rest") if is_refused(e) else ""
                error = TerritoryError(
                    "connection_failed",
                    f"{method} {origin.base}{at}: {e}{advice}",
                    transport="rest",
                )
                if hops == 0 and owner is not None:
                    self._owners.forget(resource_of(path), owner)
                if hops or owner is not None:
                    at_owner(error, origin.base)
                raise error from e
            except TerritoryError as e:
                if hops == 0 and owner is not None:
                    # The owner is gone: the next request asks the base URL again.
                    self._owners.forget(resource_of(path), owner)
                if hops or owner is not None:
                    at_owner(e, origin.base)  # not the base URL's fault (see compete)
                raise
            if resp.will_close:
                self._drop(origin)
            location = resp.getheader("location") if resp.status in REDIRECT_STATUSES else None
            if not location:
                break
            if hops == MAX_HOPS:
                raise too_many_hops(
                    f"{method} {self.url}{path}",
                    resp.status,
                    location,
                    resp.getheader(OWNER_HEADER),
                    _message(payload),
                )
            base, at = follow(origin.base, at, location)
            origin, hops = self._origin(base), hops + 1
        if hops and at == path:
            self._owners.put(resource_of(path), origin.base)
        return resp.status, payload, resp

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
        status, payload, resp = self._request(method, path, data, headers, timeout)
        if status >= 300:
            raise _error(
                status,
                payload,
                resp.getheader("retry-after"),
                resp.getheader(OWNER_HEADER),
                resp.getheader("location"),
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

    def list_presets(self) -> list[Preset]:
        return [cv.preset_from_json(p) for p in self._call("GET", "/v1/presets")["presets"]]

    def get_preset(self, name: str) -> Preset:
        return cv.preset_from_json(self._call("GET", f"/v1/presets/{_seg(name)}"))

    def solution(
        self, preset: Optional[str] = None, *, game: Optional[Mapping[str, Any]] = None
    ) -> Solution:
        if game is not None:
            return cv.solution_from_json(self._call("POST", "/v1/solutions", {"game": dict(game)}))
        if preset is None:
            raise ValueError("name a preset or give a game spec")
        return cv.solution_from_json(self._call("GET", f"/v1/presets/{_seg(preset)}/solution"))

    # ----- matches -----

    def create_match(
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
        body = match_body(preset, invader, defender, seed, move_deadline_ms, game, reproducible)
        return cv.created_from_json(self._call("POST", "/v1/matches", body))

    def step(
        self, match_id: str, token: str, action: str, *, expected_step: Optional[int] = None
    ) -> StepResult:
        check_step(match_id, token, action, "rest")
        raw = self._step_bodies.get(action) if expected_step is None else None
        if raw is None:
            raw = step_body(action, expected_step)
        return cv.step_from_json(
            self._call("POST", f"/v1/matches/{_seg(match_id)}/step", token=token, raw=raw)
        )

    def reset(self, match_id: str, token: str) -> Observation:
        reply = self._call("POST", f"/v1/matches/{_seg(match_id)}/reset", token=token)
        return cv.observation_from_json(reply["observation"])

    def get_match(self, match_id: str) -> Match:
        return cv.match_from_json(self._call("GET", f"/v1/matches/{_seg(match_id)}"))

    def list_matches(self, limit: Optional[int] = None) -> list[Match]:
        path = "/v1/matches" if limit is None else f"/v1/matches?limit={int(limit)}"
        return [cv.match_from_json(m) for m in self._call("GET", path)["matches"]]

    def replay(self, match_id: str) -> Replay:
        return cv.replay_from_json(self._call("GET", f"/v1/matches/{_seg(match_id)}/replay"))

    def close_match(self, match_id: str, token: str) -> Match:
        return cv.match_from_json(
            self._call("DELETE", f"/v1/matches/{_seg(match_id)}", token=token)
        )

    # ----- batches -----

    def create_batch(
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
    ) -> CreatedBatch:
        """``POST /v1/batches``: ``num_matches`` matches (1 to 1024) in which the agent
        plays ``role`` against ``opponent`` (one policy for every match, or a list of one
        per match; a reference algorithm name such as ``"minimax-q"`` is expanded as for
        :meth:`create_match`). Match i's starts draw from seed ``seed + i``; with
        ``reproducible=True`` its opponent's moves too (and :meth:`reset_batch` with a
        seed replays them), otherwise from a secret key of the match. ``record``:
        ``"full"``, ``"summary"`` (the server's default) or ``"none"``. The batch stays
        open until :meth:`close_batch` (or its matches expire)."""
        body = batch_body(preset, num_matches, role, opponent, seed, record, game, reproducible)
        return cv.created_batch_from_json(self._call("POST", "/v1/batches", body))

    def step_batch(self, batch_id: str, token: str, actions: Any) -> BatchObservations:
        """``POST /v1/batches/{id}/step``: one action index per match (into the batch's
        ``actions``), in column order. A finished episode's match starts its next one
        instead of moving (entry ``reset``). The wrong number of actions is refused as
        ``batch_size_mismatch``, an index out of range as ``illegal_action`` (422):
        nothing moved."""
        a = cv.batch_actions(actions)
        raw = b'{"actions":[' + ",".join(map(str, a.tolist())).encode() + b"]}"
        reply = self._call("POST", f"/v1/batches/{_seg(batch_id)}/step", token=token, raw=raw)
        return cv.batch_observations_from_json(reply)

    def reset_batch(
        self, batch_id: str, token: str, *, seed: Optional[int] = None
    ) -> BatchObservations:
        """``POST /v1/batches/{id}/reset``: a new episode in every open match; with
        ``seed``, match i's starts first draw anew from seed ``seed + i`` (and its
        opponent's moves, in a reproducible batch)."""
        body = {} if seed is None else {"seed": int(seed)}
        reply = self._call("POST", f"/v1/batches/{_seg(batch_id)}/reset", body, token=token)
        return cv.batch_observations_from_json(reply)

    def get_batch(self, batch_id: str) -> Batch:
        return cv.batch_from_json(self._call("GET", f"/v1/batches/{_seg(batch_id)}"))

    def close_batch(self, batch_id: str, token: str) -> Batch:
        return cv.batch_from_json(
            self._call("DELETE", f"/v1/batches/{_seg(batch_id)}", token=token)
        )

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

    # ----- policies -----

    def list_policies(self) -> list[Policy]:
        return [cv.policy_from_json(p) for p in self._call("GET", "/v1/policies")["policies"]]

    def get_policy(self, policy: str) -> PolicyDocument:
        return cv.policy_document_from_json(self._call("GET", f"/v1/policies/{_seg(policy)}"))

    def upload_policy(
        self, name: str, document: Mapping[str, Any], *, admin_token: Optional[str] = None
    ) -> Policy:
        body = {"name": name, "document": dict(document)}
        return cv.policy_from_json(
            self._call("POST", "/v1/policies", body, admin_token=admin_token)
        )

    # ----- trainings -----

    def start_training(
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
            self._call("POST", "/v1/trainings", body, admin_token=admin_token)
        )
        self._owner_tokens.remember("training", started.id, started.owner_token)
        return started

    def cancel_training(
        self,
        training_id: str,
        owner_token: Optional[str] = None,
        admin_token: Optional[str] = None,
    ) -> Training:
        token = self._owner_tokens.pick("training", training_id, owner_token)
        return cv.training_from_json(
            self._call(
                "POST",
                f"/v1/trainings/{_seg(training_id)}/cancel",
                token=token,
                admin_token=admin_token,
            )
        )

    def get_training(self, training_id: str) -> Training:
        return cv.training_from_json(self._call("GET", f"/v1/trainings/{_seg(training_id)}"))

    def list_trainings(self) -> list[Training]:
        return [cv.training_from_json(t) for t in self._call("GET", "/v1/trainings")["trainings"]]

    def watch_training(self, training_id: str) -> Iterator[Training]:
        """Server-Sent Events of ``GET /v1/trainings/{id}/events``, on a connection of
        their own (closed when the iteration ends or is abandoned)."""
        for event, data in self._events(f"/v1/trainings/{_seg(training_id)}/events"):
            if event in ("progress", "message"):
                training = cv.training_from_json(json.loads(data))
                yield training
                if training.finished:
                    return

    def _events(self, path: str) -> Iterator[tuple[str, str]]:
        """The (event, data) pairs of a Server-Sent Events endpoint, on a connection of
        their own (closed when the iteration ends or is abandoned); redirects are
        followed as for any request, each hop on a connection of its own."""
        owner = self._owners.get(resource_of(path)) if self._owners else None
        origin = self._home if owner is None else self._origin(owner)
        at, hops = path, 0
        conn: Optional[http.client.HTTPConnection] = None
        try:
            while True:
                conn = origin.connection(self.timeout)
                what = f"GET {origin.base}{at}"
                try:
                    conn.request("GET", origin.prefix + at, headers={"accept": "text/event-stream"})
                    resp = conn.getresponse()
                    location = (
                        resp.getheader("location") if resp.status in REDIRECT_STATUSES else None
                    )
                    payload = resp.read() if location or resp.status >= 300 else b""
                except (OSError, http.client.HTTPException) as e:
                    if hops == 0 and owner is not None:
                        self._owners.forget(resource_of(path), owner)
                    raise TerritoryError(
                        "connection_failed", f"{what}: {e}", transport="rest"
                    ) from e
                if not location:
                    break
                conn.close()
                conn = None
                if hops == MAX_HOPS:
                    raise too_many_hops(
                        f"GET {self.url}{path}",
                        resp.status,
                        location,
                        resp.getheader(OWNER_HEADER),
                        _message(payload),
                    )
                base, at = follow(origin.base, at, location)
                origin, hops = self._origin(base), hops + 1
            if resp.status >= 300:
                raise _error(
                    resp.status,
                    payload,
                    resp.getheader("retry-after"),
                    resp.getheader(OWNER_HEADER),
                    resp.getheader("location"),
                )
            if hops and at == path:
                self._owners.put(resource_of(path), origin.base)
            yield from _sse(resp)
        finally:
            if conn is not None:
                conn.close()

    # ----- tournaments -----

    def create_tournament(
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
        body = tournament_body(
            preset, entrants, episodes, seed, move_deadline_ms, grace_ms, game
        )
        created = cv.created_tournament_from_json(
            self._call("POST", "/v1/tournaments", body, admin_token=admin_token)
        )
        self._owner_tokens.remember("tournament", created.id, created.owner_token)
        return created

    def get_tournament(self, tournament_id: str) -> Tournament:
        return cv.tournament_from_json(self._call("GET", f"/v1/tournaments/{_seg(tournament_id)}"))

    def list_tournaments(self, limit: Optional[int] = None) -> list[Tournament]:
        path = "/v1/tournaments" if limit is None else f"/v1/tournaments?limit={int(limit)}"
        return [cv.tournament_from_json(t) for t in self._call("GET", path)["tournaments"]]

    def cancel_tournament(
        self,
        tournament_id: str,
        owner_token: Optional[str] = None,
        admin_token: Optional[str] = None,
    ) -> Tournament:
        token = self._owner_tokens.pick("tournament", tournament_id, owner_token)
        return cv.tournament_from_json(
            self._call(
                "POST",
                f"/v1/tournaments/{_seg(tournament_id)}/cancel",
                token=token,
                admin_token=admin_token,
            )
        )

    def watch_tournament(self, tournament_id: str) -> Iterator[TournamentEvent]:
        """Server-Sent Events of ``GET /v1/tournaments/{id}/events``."""
        for event, data in self._events(f"/v1/tournaments/{_seg(tournament_id)}/events"):
            if event not in ("tournament", "match_started", "match_finished"):
                continue
            ev = cv.tournament_event_from_json(event, json.loads(data))
            yield ev
            if ev.tournament is not None and ev.tournament.finished:
                return

    def next_match(
        self,
        tournament_id: str,
        token: str,
        *,
        wait_ms: Optional[int] = None,
        after: Optional[str] = None,
    ) -> NextMatch:
        path, wait_s = next_match_path(tournament_id, wait_ms, after)
        reply = self._call(
            "GET", path, token=token, timeout=max(self.timeout or 0.0, wait_s + 30.0)
        )
        return cv.next_match_from_json(reply)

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
        """Plays one match of a tournament over the match endpoints. Observations come
        from the moves' results and, at each episode's start, from the match view (a
        reset would also give it, but abandons an episode the server has already moved on
        in when this seat was late).

        A connection lost to the match's replica (with ``takeover`` riding through one)
        ends the play: the :class:`_Cut` returned holds what was played."""
        token = a.token or ""
        moves, errors = (0, []) if carried is None else (carried.moves, carried.errors)
        over = {"match_over", "match_closed", "match_not_found"}

        def fresh() -> tuple[str, Optional[Observation]]:
            m = self.get_match(a.match_id)
            return m.status, cv.observation_of_match(m, a.role) if m.status == "open" else None

        # A step waits for the other seat up to the move's deadline.
        timeout = max(self.timeout or 0.0, a.move_deadline_ms / 1000 + 30.0)
        path = f"/v1/matches/{_seg(a.match_id)}/step"
        try:
            status, obs = fresh()
            while status == "open" and obs is not None:
                action = choose(agent, obs)
                moves += 1
                raw = json.dumps({"action": action, "step": obs.step}).encode()
                try:
                    r = cv.step_from_json(
                        self._call("POST", path, token=token, raw=raw, timeout=timeout)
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
                        status, obs = fresh()
                        continue
                    raise
                status = r.match_status
                if status != "open":
                    break
                if r.done:
                    # The server has started the next episode already.
                    status, obs = fresh()
                else:
                    obs = r.observation
        except TerritoryError as e:
            if takeover is None or not takeover.enabled or not lost(e):
                raise
            errors.append(cut_note(e))
            return _Cut(a, moves, errors)
        return match_played(self, a, moves, errors)

    # ----- lifetime -----

    def close(self) -> None:
        with self._lock:
            conns, self._all = self._all, []
        for c in conns:
            c.close()
        self._local = threading.local()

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


def _seg(value: str) -> str:
    """One path segment, percent-encoded (a policy name's ``/`` included)."""
    return quote(str(value), safe="")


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


class _Origin:
    """A server a client sends requests to (its base URL, parsed once): the one it was
    made for, or a replica a redirect sent it to."""

    __slots__ = ("base", "scheme", "host", "port", "prefix")

    def __init__(self, base: str) -> None:
        parts = urlsplit(base)
        self.base = base
        self.scheme = parts.scheme
        self.host = parts.hostname or "127.0.0.1"
        self.port = parts.port or (443 if parts.scheme == "https" else 80)
        self.prefix = parts.path.rstrip("/")

    def connection(self, timeout: Optional[float]) -> http.client.HTTPConnection:
        """A new connection (not yet connected)."""
        cls = http.client.HTTPSConnection if self.scheme == "https" else http.client.HTTPConnection
        return cls(self.host, self.port, timeout=timeout)


def _sse(resp: http.client.HTTPResponse) -> Iterator[tuple[str, str]]:
    """(event, data) pairs of a text/event-stream body."""
    event, data = "message", []
    while True:
        try:
            line = resp.readline()
        except (OSError, http.client.HTTPException) as e:
            raise TerritoryError("connection_failed", f"event stream: {e}", transport="rest") from e
        if not line:
            return
        text = line.decode("utf-8").rstrip("\r\n")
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
