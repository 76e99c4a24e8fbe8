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
- Batches as over the blocking clients: ``play_batch`` (:class:`BatchSession` on the
  gRPC ``PlayBatch`` stream, :class:`RestBatchSession` over REST), ``join_batch``
  (gRPC), ``get_batch``, ``close_batch``, and over REST ``create_batch``,
  ``step_batch``, ``reset_batch``.
- gRPC runs on ``grpc.aio``; REST on ``httpx`` (kept-alive connections, as many as
  requests in flight; a connection of its own for each event stream).
- The addresses are those of :mod:`territory_client.address`; :func:`connect` picks the
  transport by the address's form.
- A client belongs to the event loop it is first used in.
- A request for a resource that lives on another replica is followed to its owner as
  the blocking clients follow it (see :mod:`territory_client._redirect`).
"""

from __future__ import annotations

import asyncio
import contextlib
import inspect
import time
from typing import (
    Any,
    AsyncIterator,
    Awaitable,
    Callable,
    Generator,
    Mapping,
    Optional,
    Sequence,
    Union,
)

import grpc
import grpc.aio
import httpx

from . import _convert as cv
from ._pb import territory_pb2 as pb
from ._pb import territory_pb2_grpc as pb_grpc
from .address import BODY_LIMIT, DEFAULT_GRPC, DEFAULT_REST, grpc_address, rest_url, transport_of
from .base import BatchOperations, Operations, OwnerTokens, arun, played_match, summary_of
from ._takeover import DEFAULT_TAKEOVER_TIMEOUT, Takeover, at_owner, cut_note, lost
from .errors import TerritoryError
from .grpc_client import (
    _OVER,
    _STATUS_NAMES,
    GrpcOps,
    Rpc,
    _Stubs,
    _action,
    _batch_key,
    _match_key,
    _tournament_key,
    batch_closed,
    batch_reply,
    batch_request,
    batch_session_over,
    no_entrant_token,
    redirect_target,
    rpc_error,
    rpc_exchange,
    unexpected_batch_reply,
)
from ._redirect import Owners
from .rest import (
    Http,
    RestOps,
    Send,
    EventParser,
    _Cut,
    _url,
    assignment_play,
    http_failure,
    new_pool,
    rest_exchange,
    tournament_event,
    training_event,
)
from .types import (
    FINAL_TOURNAMENT_STATUSES,
    Assignment,
    Batch,
    BatchObservations,
    CompeteSummary,
    Match,
    MatchPlayed,
    Observation,
    StepResult,
    Tournament,
    TournamentEvent,
    Training,
)

__all__ = [
    "AsyncAgent",
    "BatchSession",
    "GrpcClient",
    "PlaySession",
    "RestBatchSession",
    "RestClient",
    "compete",
    "connect",
]

#: An agent of :meth:`compete`: the seat's observation -> an action name or an index
#: into ``observation.legal_actions``, returned or awaited.
AsyncAgent = Callable[[Observation], Union[str, int, Awaitable[Union[str, int]]]]


async def _choose(agent: AsyncAgent, observation: Observation) -> str:
    action = agent(observation)
    if inspect.isawaitable(action):
        action = await action
    if isinstance(action, str):
        return action
    if isinstance(action, int) and not isinstance(action, bool):
        return observation.legal_actions[action]
    raise TypeError(f"an agent returns an action name or an index, got {action!r}")


class _Client(Operations):
    """What both asyncio clients share: the operations of
    :class:`~territory_client.base.Operations` (awaited), and the helpers built on them."""

    async def _run(self, build: Callable[..., Any], *args: Any) -> Any:
        op = build(*args)
        return await arun(self._exchange(op), self._sender(op))

    def _exchange(self, op: Any) -> Generator[Any, Any, Any]:
        raise NotImplementedError

    def _sender(self, op: Any) -> Callable[[Any], Awaitable[Any]]:
        raise NotImplementedError

    def watch_training(self, training_id: str) -> AsyncIterator[Training]:
        """Follows a job: yields it now, then after every progress update."""
        raise NotImplementedError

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
        return played_match(a, moves, errors, m)

    async def _summary(
        self, tournament_id: str, entrant: str, status: Optional[str], played: list[MatchPlayed]
    ) -> CompeteSummary:
        try:
            t: Optional[Tournament] = await self.get_tournament(tournament_id)
        except TerritoryError:
            t = None
        return summary_of(tournament_id, entrant, status, played, t)

    async def __aenter__(self):
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()


# ----- REST -----


class RestClient(BatchOperations, _Client):
    """The REST API, as coroutines: ``aio.RestClient("http://127.0.0.1:8080")``.

    Every method of :class:`territory_client.RestClient`, ``async``. Requests may run
    concurrently (each on a kept-alive connection of its own). Redirects to the replica
    that owns a match, batch or tournament are followed as the blocking client follows
    them (the same method, body and headers, at most 3 hops; later requests on that
    resource go straight to its owner)."""

    transport = "rest"
    _ops = RestOps

    def __init__(self, url: str = DEFAULT_REST, *, timeout: Optional[float] = 120.0) -> None:
        self.url = rest_url(url)
        self.timeout = timeout
        self._http = new_pool(httpx.AsyncClient, timeout)
        self._blocking: Optional[httpx.Client] = None  # for a body past the server's limit
        # Resource -> the base URL of the replica that owns it, once redirected there.
        self._owners = Owners()
        # The owner tokens of the tournaments and trainings this client created.
        self._owner_tokens = OwnerTokens()

    # ----- transport -----

    def _exchange(self, op: Http) -> Generator[Send, Any, Any]:
        return rest_exchange(self, op)

    def _sender(self, op: Http) -> Callable[[Send], Awaitable[Any]]:
        return self._send if op.parse is not None else self._open

    async def _send(self, out: Send) -> httpx.Response:
        try:
            return await self._http.request(
                out.method, _url(out), content=out.data, headers=out.headers, timeout=out.timeout
            )
        except httpx.HTTPError as e:
            if out.data is not None and len(out.data) > BODY_LIMIT:
                # A server refuses a body past its limit (413 ``body_too_large``) and
                # closes the connection without reading the rest. An asyncio stream whose
                # write failed reads nothing more; a blocking one reads that answer: the
                # request (not read by the server) is sent again from a thread.
                return await asyncio.to_thread(self._send_blocking, out)
            # Off the event loop: telling the gRPC port apart probes the address.
            raise await asyncio.to_thread(http_failure, out, e) from e

    def _send_blocking(self, out: Send) -> httpx.Response:
        if self._blocking is None:
            self._blocking = new_pool(httpx.Client, self.timeout)
        try:
            return self._blocking.request(
                out.method, _url(out), content=out.data, headers=out.headers, timeout=out.timeout
            )
        except httpx.HTTPError as e:
            raise http_failure(out, e) from e

    async def _open(self, out: Send) -> httpx.Response:
        """An event stream's reply, its body left to read (read at once when it is not
        the stream: a redirect, an error)."""
        try:
            request = self._http.build_request(
                out.method, _url(out), headers=out.headers, timeout=out.timeout
            )
            reply = await self._http.send(request, stream=True)
            if reply.status_code >= 300:
                try:
                    await reply.aread()
                finally:
                    await reply.aclose()
            return reply
        except httpx.HTTPError as e:
            raise await asyncio.to_thread(http_failure, out, e) from e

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
        """The JSON reply of one request (redirects followed, errors raised)."""
        op = Http(
            method, path, body, raw=raw, token=token, admin_token=admin_token, timeout=timeout
        )
        return await arun(rest_exchange(self, op), self._send)

    async def _events(self, op: Http) -> AsyncIterator[tuple[str, str]]:
        """The (event, data) pairs of a Server-Sent Events endpoint, redirects followed."""
        reply = await arun(rest_exchange(self, op), self._open)
        parser = EventParser()
        try:
            async for line in reply.aiter_lines():
                done = parser.line(line)
                if done is not None:
                    yield done
        except httpx.HTTPError as e:
            raise TerritoryError("connection_failed", f"event stream: {e}", transport="rest") from e
        finally:
            await reply.aclose()

    # ----- batches -----

    async def play_batch(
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
        ``close``, as :meth:`GrpcClient.play_batch` gives over the ``PlayBatch``
        stream)."""
        created = await self.create_batch(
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

    async def watch_training(self, training_id: str) -> AsyncIterator[Training]:
        """Server-Sent Events of ``GET /v1/trainings/{id}/events``."""
        events = self._events(RestOps.watch_training(training_id))
        try:
            async for event, data in events:
                training = training_event(event, data)
                if training is not None:
                    yield training
                    if training.finished:
                        return
        finally:
            await events.aclose()

    async def watch_tournament(self, tournament_id: str) -> AsyncIterator[TournamentEvent]:
        """Server-Sent Events of ``GET /v1/tournaments/{id}/events``."""
        events = self._events(RestOps.watch_tournament(tournament_id))
        try:
            async for event, data in events:
                ev = tournament_event(event, data)
                if ev is not None:
                    yield ev
                    if ev.tournament is not None and ev.tournament.finished:
                        return
        finally:
            await events.aclose()

    # ----- tournaments -----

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
        """Plays one match of a tournament (see :func:`territory_client.rest.assignment_play`)."""

        async def send(item: Any) -> Any:
            if isinstance(item, Observation):
                return await _choose(agent, item)
            return await arun(rest_exchange(self, item), self._send)

        played = await arun(assignment_play(a, takeover, carried), send)
        return played if isinstance(played, _Cut) else await self._played(*played)

    async def close(self) -> None:
        """Closes the client's connections (not any match)."""
        await self._http.aclose()
        if self._blocking is not None:
            self._blocking.close()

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

    Every method of :class:`territory_client.GrpcClient`, ``async``: :meth:`play` for
    the ``Play`` stream (:class:`PlaySession`), :meth:`play_batch` and :meth:`join_batch`
    for the ``PlayBatch`` stream (:class:`BatchSession`). A call sent elsewhere (the resource
    lives on another replica) is made once more on the owner, as the blocking client
    does it."""

    transport = "grpc"
    _ops = GrpcOps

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
            self._batches = pb_grpc.BatchesStub(self._channel)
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

    def _exchange(self, op: Rpc) -> Generator[str, Any, Any]:
        return rpc_exchange(self, op)

    def _sender(self, op: Rpc) -> Callable[[str], Awaitable[Any]]:
        async def send(target: str) -> Any:
            try:
                return await getattr(getattr(self._on(target), op.service), op.name)(
                    op.request, timeout=self.timeout, metadata=op.metadata
                )
            except grpc.RpcError as e:
                raise await _rpc_error(e, target) from None

        return send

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

    # ----- streams -----

    async def play(self, match_id: str, token: str) -> "PlaySession":
        """Joins a seat on a ``Play`` stream (see :class:`PlaySession`)."""
        session = PlaySession(self, match_id, token)
        await session._join()
        return session

    # ----- batches -----

    async def play_batch(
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
    ) -> "BatchSession":
        """Creates a batch on a ``PlayBatch`` stream (see :class:`BatchSession`), with
        the arguments of :meth:`territory_client.GrpcClient.play_batch`. The batch is
        closed when the stream ends."""
        req = batch_request(preset, num_matches, role, opponent, seed, record, game, reproducible)
        session = BatchSession(self, pb.PlayBatchRequest(create=req), None)
        await session._open_stream()
        return session

    async def join_batch(self, batch_id: str, token: str) -> "BatchSession":
        """Plays a batch made over REST (``POST /v1/batches``) on a ``PlayBatch`` stream;
        the batch stays open when the stream ends."""
        join = pb.PlayBatchRequest(join=pb.PlayBatchRequest.Join(batch_id=batch_id, token=token))
        session = BatchSession(self, join, token)
        await session._open_stream()
        return session

    # ----- event streams -----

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

    # ----- tournaments -----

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


class BatchSession:
    """A batch on a ``PlayBatch`` stream, as coroutines: ``session = await
    client.play_batch(num_matches=64, ...)`` (or ``await client.join_batch(id, token)``);
    then :meth:`step`, :meth:`reset`, :meth:`close` and :meth:`leave`, as
    :class:`territory_client.BatchSession` has them, with the same replies
    (:class:`~territory_client.BatchObservations`) and errors. ``batch``, ``token`` and
    ``observations`` (the last reply) are attributes. A batch created on the stream is
    closed when the stream ends; a joined one stays open. One coroutine at a time uses a
    session."""

    def __init__(self, client: GrpcClient, first: Any, token: Optional[str]) -> None:
        self._client, self._first, self._joined = client, first, token
        self._call: Any = None
        self._open = False
        #: The batch as it was closed, once it has been.
        self.ended: Optional[Batch] = None

    async def _open_stream(self) -> None:
        key = _batch_key(self._first.join.batch_id) if self._joined is not None else None
        # Sent elsewhere (the batch lives on another replica), the stream moves to the owner.
        self._call, resp = await self._client._first_answer(
            "_batches", "PlayBatch", self._first, key
        )
        if resp is grpc.aio.EOF:
            self._call.cancel()
            raise TerritoryError(
                "stream_ended",
                "the server ended the PlayBatch stream before `opened`",
                transport="stream",
            )
        if resp.WhichOneof("response") != "opened":
            self._call.cancel()
            raise TerritoryError(
                "protocol_error",
                f"expected `opened`, got `{resp.WhichOneof('response')}`",
                transport="stream",
            )
        o = resp.opened
        self._open = True
        #: The batch when it was opened (its matches, their opponents, the actions).
        self.batch: Batch = cv.batch_from_pb(o.batch)
        #: The batch's token.
        self.token: str = o.token if self._joined is None else self._joined
        #: The last reply: every match's first observation, then each step's.
        self.observations: BatchObservations = cv.batch_observations_from_pb(o.observations)

    @property
    def batch_id(self) -> str:
        return self.batch.id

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
                "stream_ended", "the server ended the PlayBatch stream", transport="stream"
            )
        return resp

    async def _request(self, message: Any) -> BatchObservations:
        if not self._open:
            raise batch_session_over(self.batch, self.ended)
        with contextlib.suppress(grpc.RpcError, asyncio.InvalidStateError):
            await self._call.write(message)  # a stream already over says why at read()
        kind, value = batch_reply(await self._read())
        if kind == "observations":
            return value
        if kind == "closed":
            self.ended = value
            await self._leave()
            raise batch_closed(value)
        self._open = False
        self._call.cancel()
        raise unexpected_batch_reply(kind)

    async def step(self, actions: Any) -> BatchObservations:
        """Plays one action index per match (a sequence or an integer array, in column
        order); returns every match's reply."""
        a = cv.batch_actions(actions)
        step = pb.PlayBatchRequest(step=pb.PlayBatchRequest.Step(actions=a.tolist()))
        self.observations = await self._request(step)
        return self.observations

    async def reset(self, seed: Optional[int] = None) -> BatchObservations:
        """Starts a new episode in every open match; with ``seed``, match i's starts first
        draw anew from seed ``seed + i``."""
        reset = pb.PlayBatchRequest.Reset()
        if seed is not None:
            reset.seed = int(seed)
        self.observations = await self._request(pb.PlayBatchRequest(reset=reset))
        return self.observations

    async def close(self) -> Batch:
        """Closes every match of the batch and ends the stream; returns the closed batch."""
        if self.ended is not None:
            await self._leave()
            return self.ended
        try:
            await self._request(pb.PlayBatchRequest(close=pb.PlayBatchRequest.Close()))
        except TerritoryError:
            if self.ended is not None:
                return self.ended
            raise
        self._open = False
        self._call.cancel()
        raise TerritoryError(
            "protocol_error", "expected `closed`, got `observations`", transport="stream"
        )

    async def _leave(self) -> None:
        if self._open:
            self._open = False
            with contextlib.suppress(grpc.RpcError, asyncio.InvalidStateError):
                await self._call.done_writing()
            with contextlib.suppress(grpc.RpcError):
                while (await self._call.read()) is not grpc.aio.EOF:
                    pass

    async def leave(self) -> None:
        """Ends the stream: a batch created on it is closed by the server, a joined one
        stays open."""
        await self._leave()

    @property
    def is_open(self) -> bool:
        """Whether the stream can still carry requests."""
        return self._open

    async def __aenter__(self) -> "BatchSession":
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self._leave()


class RestBatchSession:
    """A batch played over REST, as coroutines, with the methods of :class:`BatchSession`:
    :meth:`step`, :meth:`reset`, :meth:`close`. ``batch``, ``token`` and
    ``observations`` (the last reply) are attributes. :meth:`leave` (and leaving an
    ``async with`` block) leaves the batch open."""

    def __init__(
        self,
        client: RestClient,
        batch: Batch,
        token: str,
        observations: Optional[BatchObservations] = None,
    ) -> None:
        self._client = client
        #: The batch when it was opened.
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

    async def step(self, actions: Any) -> BatchObservations:
        self.observations = await self._client.step_batch(self.batch.id, self.token, actions)
        return self.observations

    async def reset(self, seed: Optional[int] = None) -> BatchObservations:
        self.observations = await self._client.reset_batch(self.batch.id, self.token, seed=seed)
        return self.observations

    async def close(self) -> Batch:
        if self.ended is None:
            self.ended = await self._client.close_batch(self.batch.id, self.token)
        return self.ended

    async def leave(self) -> None:
        """Nothing to end over REST: the batch stays open."""

    @property
    def is_open(self) -> bool:
        return self.ended is None

    async def __aenter__(self) -> "RestBatchSession":
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.leave()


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

