"""What every client shares: its operations (each declared once, for the blocking and the
asyncio clients over either transport), argument handling, and training helpers."""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from typing import Any, Awaitable, Callable, Generator, Iterator, Mapping, Optional, Sequence, Union

from ._takeover import DEFAULT_TAKEOVER_TIMEOUT
from .errors import TerritoryError
from .types import (
    Assignment,
    Batch,
    BatchObservations,
    CompeteSummary,
    CreatedBatch,
    CreatedMatch,
    CreatedTournament,
    Learner,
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

__all__ = [
    "Agent",
    "BatchOperations",
    "Client",
    "Operations",
    "OwnerTokens",
    "REFERENCE_ALGORITHMS",
    "REMOTE",
    "policy_name",
]

#: The algorithms of the server's reference policies (``{preset}/{role}/{algorithm}``).
REFERENCE_ALGORITHMS = frozenset({"nash", "random", "minimax-q", "wolf-phc", "q-learning"})

#: The seat value that means "a remote agent plays this seat" (it gets a token).
REMOTE = "remote"

LearnerArg = Union[str, Learner, Mapping[str, Any]]
#: Entrants of :meth:`Client.create_tournament`: entrant dicts, or a mapping name -> kind.
EntrantsArg = Union[Sequence[Mapping[str, Any]], Mapping[str, Any]]
#: An agent of :meth:`Client.compete`: the seat's observation -> an action name (or an
#: index into ``observation.legal_actions``).
Agent = Callable[[Observation], Union[str, int]]


def match_played(
    client: Client, a: Assignment, moves: int, errors: list[str], tries: int = 1
) -> MatchPlayed:
    """What :meth:`Client.compete` returns for one match: read from the match at its end
    (``tries`` times at most: a match cut by its replica's death is read twice, the first
    read may go to that replica)."""
    m: Optional[Match] = None
    for _ in range(tries):
        try:
            m = client.get_match(a.match_id)
            break
        except TerritoryError:
            m = None
    return played_match(a, moves, errors, m)


def played_match(
    a: Assignment, moves: int, errors: list[str], m: Optional[Match]
) -> MatchPlayed:
    """A match's :class:`MatchPlayed` from the match as it was read at its end (None: it
    could not be read)."""
    return MatchPlayed(
        assignment=a,
        status=m.status if m is not None else "unknown",
        episodes=m.score.episodes if m is not None else 0,
        mean_distance=m.score.mean_distance if m is not None else None,
        moves=moves,
        errors=tuple(errors),
        match=m,
    )


def compete_summary(
    client: Client,
    tournament_id: str,
    entrant: str,
    status: Optional[str],
    played: list[MatchPlayed],
) -> CompeteSummary:
    try:
        t: Optional[Tournament] = client.get_tournament(tournament_id)
    except TerritoryError:
        t = None
    return summary_of(tournament_id, entrant, status, played, t)


def summary_of(
    tournament_id: str,
    entrant: str,
    status: Optional[str],
    played: list[MatchPlayed],
    t: Optional[Tournament],
) -> CompeteSummary:
    """What :meth:`Client.compete` returns, from the tournament as it was read at the end
    (None: it could not be read)."""
    if t is not None:
        status = t.status if status is None or t.finished else status
    return CompeteSummary(
        tournament_id=tournament_id,
        entrant=entrant,
        status=status or "unknown",
        matches=tuple(played),
        tournament=t,
    )


def choose(agent: Agent, observation: Observation) -> str:
    """The agent's action for an observation, as an action name."""
    action = agent(observation)
    if isinstance(action, str):
        return action
    if isinstance(action, int) and not isinstance(action, bool):
        return observation.legal_actions[action]
    raise TypeError(f"an agent returns an action name or an index, got {action!r}")


def check_batch_args(role: str, record: Optional[str]) -> None:
    """A batch's ``role`` and ``record`` arguments, checked before a request is made."""
    if role not in ("invader", "defender"):
        raise ValueError(f"role is 'invader' or 'defender', got {role!r}")
    if record is not None and record not in ("full", "summary", "none"):
        raise ValueError(f"record is 'full', 'summary' or 'none', got {record!r}")


class OwnerTokens:
    """The owner tokens of what one client created, by kind (``"tournament"``,
    ``"training"``) and id: the creation's reply carries the token (only there), and the
    client's cancel sends it by itself. Thread-safe; kept for the client's lifetime."""

    def __init__(self) -> None:
        self._tokens: dict[tuple[str, str], str] = {}
        self._lock = threading.Lock()

    def remember(self, kind: str, id: str, token: Optional[str]) -> None:
        if token:
            with self._lock:
                self._tokens[(kind, id)] = token

    def get(self, kind: str, id: str) -> Optional[str]:
        return self._tokens.get((kind, id))

    def pick(self, kind: str, id: str, given: Optional[str]) -> Optional[str]:
        """The token a cancel sends: the one given (it wins), else the remembered one."""
        return given if given is not None else self.get(kind, id)


def policy_name(policy: str, preset: Optional[str], role: str) -> str:
    """The full name of a policy argument: a short reference name (``"minimax-q"``) with
    a preset becomes ``"{preset}/{role}/minimax-q"``; anything else is kept as it is."""
    if preset and policy in REFERENCE_ALGORITHMS:
        return f"{preset}/{role}/{policy}"
    return policy


def finish(client: Any, op: Any, reply: Any) -> Any:
    """An operation's result from its reply; a created tournament's or training's owner
    token is remembered by the client that created it."""
    result = op.parse(reply)
    if op.remember is not None:
        client._owner_tokens.remember(op.remember, result.id, result.owner_token)
    return result


def run(exchange: Generator[Any, Any, Any], send: Callable[[Any], Any]) -> Any:
    """Runs an exchange to its result: the exchange yields what to send and is given each
    reply (or thrown the :class:`TerritoryError` of a send that failed); ``send`` sends."""
    try:
        out = next(exchange)
        while True:
            try:
                reply = send(out)
            except TerritoryError as e:
                out = exchange.throw(e)
            else:
                out = exchange.send(reply)
    except StopIteration as done:
        return done.value


async def arun(exchange: Generator[Any, Any, Any], send: Callable[[Any], Awaitable[Any]]) -> Any:
    """:func:`run` with a coroutine that sends."""
    try:
        out = next(exchange)
        while True:
            try:
                reply = await send(out)
            except TerritoryError as e:
                out = exchange.throw(e)
            else:
                out = exchange.send(reply)
    except StopIteration as done:
        return done.value


class Operations:
    """The operations of every client, blocking and asyncio, over REST and gRPC: the same
    names, arguments, results and errors (:class:`~territory_client.TerritoryError`).
    The asyncio clients' are awaited.

    A seat argument of :meth:`create_match` is ``"remote"`` (a remote agent: the reply
    holds its token) or a server policy by id or name; a short reference name such as
    ``"minimax-q"`` is expanded to ``"{preset}/{role}/minimax-q"``.
    """

    transport: str = ""
    # The requests of the client's transport and the reading of their replies.
    _ops: Any = None
    _owner_tokens: OwnerTokens

    def _run(self, build: Callable[..., Any], *args: Any) -> Any:
        """The result of the operation ``build(*args)`` describes (awaitable in an
        asyncio client)."""
        raise NotImplementedError

    # ----- games -----

    def list_presets(self) -> list[Preset]:
        """Every preset game."""
        return self._run(self._ops.list_presets)

    def get_preset(self, name: str) -> Preset:
        """One preset (``unknown_preset`` when there is none)."""
        return self._run(self._ops.get_preset, name)

    def solution(
        self, preset: Optional[str] = None, *, game: Optional[Mapping[str, Any]] = None
    ) -> Solution:
        """The exact Nash solution of a preset, or of a full game spec given as ``game``."""
        return self._run(self._ops.solution, preset, game)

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
        """Opens a match of a preset (or of a full spec ``game``, with ``preset=None``).

        ``seed`` fixes every episode's start (drawn by the server when None). The policy
        seat's moves draw from ChaCha20 keyed by a secret of the match, revealed as
        :attr:`Match.draw_secret <territory_client.Match.draw_secret>` once the match is
        over; with ``reproducible=True`` they draw from the seed too, so that the same
        seed and the same actions give the same match (an opponent a learner can
        reproduce; such a match is never rated).
        """
        return self._run(
            self._ops.create_match,
            preset,
            invader,
            defender,
            seed,
            move_deadline_ms,
            game,
            reproducible,
        )

    def step(
        self, match_id: str, token: str, action: str, *, expected_step: Optional[int] = None
    ) -> StepResult:
        """Plays the seat's action (``up``, ``down``, ``left``, ``right`` or ``stay``).
        With a remote opponent it returns when both actions are in (or at the deadline).
        ``expected_step``: the step of the observation the action answers (refused as
        ``stale_step`` when the match has moved on)."""
        return self._run(self._ops.step, match_id, token, action, expected_step)

    def reset(self, match_id: str, token: str) -> Observation:
        """Starts the next episode; returns the seat's first observation of it."""
        return self._run(self._ops.reset, match_id, token)

    def get_match(self, match_id: str) -> Match:
        """A match, open or over."""
        return self._run(self._ops.get_match, match_id)

    def list_matches(self, limit: Optional[int] = None) -> list[Match]:
        """Recent matches, open ones first (``limit``: 1 to 1000, default 100)."""
        return self._run(self._ops.list_matches, limit)

    def replay(self, match_id: str) -> Replay:
        """Every episode of a match with its joint moves."""
        return self._run(self._ops.replay, match_id)

    def close_match(self, match_id: str, token: str) -> Match:
        """Closes a match (any of its seat tokens)."""
        return self._run(self._ops.close_match, match_id, token)

    # ----- batches -----

    def get_batch(self, batch_id: str) -> Batch:
        """An open batch (a closed one is forgotten, ``batch_not_found``; its matches stay
        in the match listing)."""
        return self._run(self._ops.get_batch, batch_id)

    def close_batch(self, batch_id: str, token: str) -> Batch:
        """Closes every open match of a batch (its token); returns the batch as it closed."""
        return self._run(self._ops.close_batch, batch_id, token)

    # ----- policies -----

    def list_policies(self) -> list[Policy]:
        """Every policy the server can seat."""
        return self._run(self._ops.list_policies)

    def get_policy(self, policy: str) -> PolicyDocument:
        """A policy by id or name, with its full document."""
        return self._run(self._ops.get_policy, policy)

    def upload_policy(
        self, name: str, document: Mapping[str, Any], *, admin_token: Optional[str] = None
    ) -> Policy:
        """Stores a policy document under a new name."""
        return self._run(self._ops.upload_policy, name, document, admin_token)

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
        """Queues a training job: a defender and an invader learner (an algorithm name,
        a :class:`~territory_client.Learner` or ``{"algorithm": ..., "params": {...}}``)
        learning against each other on the server. Without ``seed`` the server draws
        one (the job's ``seed`` says which).

        The reply's ``owner_token`` (given only here) cancels the job; this client
        remembers it, so that its :meth:`cancel_training` needs no token."""
        return self._run(
            self._ops.start_training,
            preset,
            defender,
            invader,
            iterations,
            seed,
            eval_every,
            eval_episodes,
            game,
            admin_token,
        )

    def get_training(self, training_id: str) -> Training:
        """A training job."""
        return self._run(self._ops.get_training, training_id)

    def list_trainings(self) -> list[Training]:
        """Every training job, oldest first."""
        return self._run(self._ops.list_trainings)

    def cancel_training(
        self,
        training_id: str,
        owner_token: Optional[str] = None,
        admin_token: Optional[str] = None,
    ) -> Training:
        """Cancels a queued or running job, for its owner or the operator. The owner token
        sent is ``owner_token``, else the one this client got when it started the job
        (none for a job another client started: ``missing_token``); ``admin_token`` is the
        operator's. Answers at once: a running job is ``cancelling`` (it becomes
        ``cancelled`` within about a second and stores no policy), a queued one
        ``cancelled``; a job already over is returned as it is. A token issued for
        something else: ``wrong_token`` (403); one never issued: ``invalid_token``."""
        token = self._owner_tokens.pick("training", training_id, owner_token)
        return self._run(self._ops.cancel_training, training_id, token, admin_token)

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
        """Creates a round-robin tournament and starts it (learner entrants train first,
        then every entrant meets every other one in both roles, ``episodes`` per pairing,
        100 by default).

        ``entrants``: two or more, as the REST API's entrant objects (``{"name": "mq",
        "policy": "minimax-q"}``, ``{"name": "x", "defender": ..., "invader": ...}``,
        ``{"name": "w", "learner": {"algorithm": "wolf-phc", "iterations": 20000}}``,
        ``{"name": "me", "remote": True}``) or a mapping name -> kind (``"remote"``, a
        policy, a :class:`~territory_client.Learner` or a dict of the kind's keys).
        The reply's ``tokens`` hold the remote entrants' tokens (given only here).
        ``grace_ms``: how long a remote entrant may be away before it forfeits.
        The reply's ``owner_token`` (given only here) cancels the tournament; this client
        remembers it, so that its :meth:`cancel_tournament` needs no token.
        """
        return self._run(
            self._ops.create_tournament,
            preset,
            entrants,
            episodes,
            seed,
            move_deadline_ms,
            grace_ms,
            game,
            admin_token,
        )

    def get_tournament(self, tournament_id: str) -> Tournament:
        """A tournament with its standings (``tournament_not_found`` when there is none)."""
        return self._run(self._ops.get_tournament, tournament_id)

    def list_tournaments(self, limit: Optional[int] = None) -> list[Tournament]:
        """Recent tournaments, newest first (``limit``: 1 to 500, default 50)."""
        return self._run(self._ops.list_tournaments, limit)

    def cancel_tournament(
        self,
        tournament_id: str,
        owner_token: Optional[str] = None,
        admin_token: Optional[str] = None,
    ) -> Tournament:
        """Cancels a running tournament, for its owner or the operator (its open matches
        close; stored pairings stay). The owner token sent is ``owner_token``, else the
        one this client got when it created the tournament (none for another client's
        tournament: ``missing_token``); ``admin_token`` is the operator's. Answers at
        once with the tournament ``cancelling``; it is ``cancelled`` once its work has
        stopped, within about a second (:meth:`watch_tournament` ends there). A token
        issued for something else (another tournament's owner token, an entrant's
        token): ``wrong_token`` (403); one never issued: ``invalid_token``; a tournament
        over already: ``tournament_over`` (409)."""
        token = self._owner_tokens.pick("tournament", tournament_id, owner_token)
        return self._run(self._ops.cancel_tournament, tournament_id, token, admin_token)

    def next_match(
        self,
        tournament_id: str,
        token: str,
        *,
        wait_ms: Optional[int] = None,
        after: Optional[str] = None,
    ) -> NextMatch:
        """A remote entrant's next match (REST long-poll): the one waiting now, else the
        first assigned within ``wait_ms`` (default 30000, at most 60000); ``after``
        skips the match just played. Over gRPC there is no long-poll: it raises
        ``not_supported`` (use :meth:`compete`, the ``Compete`` stream)."""
        return self._run(self._ops.next_match, tournament_id, token, wait_ms, after)


class BatchOperations:
    """The batch endpoints of the REST API (``POST /v1/batches[/{id}/step, /reset]``), for
    both REST clients; over gRPC a batch is played on the ``PlayBatch`` stream."""

    _run: Callable[..., Any]
    _ops: Any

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
        return self._run(
            self._ops.create_batch,
            preset,
            num_matches,
            role,
            opponent,
            seed,
            record,
            game,
            reproducible,
        )

    def step_batch(self, batch_id: str, token: str, actions: Any) -> BatchObservations:
        """``POST /v1/batches/{id}/step``: one action index per match (into the batch's
        ``actions``), in column order. A finished episode's match starts its next one
        instead of moving (entry ``reset``). The wrong number of actions is refused as
        ``batch_size_mismatch``, an index out of range as ``illegal_action`` (422):
        nothing moved."""
        return self._run(self._ops.step_batch, batch_id, token, actions)

    def reset_batch(
        self, batch_id: str, token: str, *, seed: Optional[int] = None
    ) -> BatchObservations:
        """``POST /v1/batches/{id}/reset``: a new episode in every open match; with
        ``seed``, match i's starts first draw anew from seed ``seed + i`` (and its
        opponent's moves, in a reproducible batch)."""
        return self._run(self._ops.reset_batch, batch_id, token, seed)


class Client(Operations, ABC):
    """The methods of :class:`~territory_client.RestClient` and
    :class:`~territory_client.GrpcClient`: the operations of :class:`Operations`, and
    these, the same over either transport."""

    def _run(self, build: Callable[..., Any], *args: Any) -> Any:
        op = build(*args)
        return run(self._exchange(op), self._sender(op))

    @abstractmethod
    def _exchange(self, op: Any) -> Generator[Any, Any, Any]:
        """The exchange of an operation (see :func:`run`)."""

    @abstractmethod
    def _sender(self, op: Any) -> Callable[[Any], Any]:
        """What sends an operation's requests."""

    @abstractmethod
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
    ) -> Any:
        """A new batch of ``num_matches`` matches stepped together, as a session with
        ``step(actions)``, ``reset(seed=None)`` and ``close()`` (gRPC: the ``PlayBatch``
        stream, :class:`~territory_client.BatchSession`; REST:
        :class:`~territory_client.RestBatchSession`). Match i's starts draw from
        ``seed + i``; its opponent's moves too only with ``reproducible=True``."""

    @abstractmethod
    def watch_training(self, training_id: str) -> Iterator[Training]:
        """Follows a job: yields it now, then after every progress update; the last one
        yielded is final: finished, failed, interrupted or cancelled (REST: Server-Sent
        Events; gRPC: ``WatchTraining``)."""

    def wait_training(self, training_id: str, timeout: Optional[float] = None) -> Training:
        """Follows a job to its end and returns its final state (``training_timeout``
        when ``timeout`` seconds pass first; the job goes on)."""
        started = time.monotonic()
        last: Optional[Training] = None
        for last in self.watch_training(training_id):
            if last.finished:
                return last
            if timeout is not None and time.monotonic() - started > timeout:
                break
        if last is not None and not last.finished and timeout is None:
            # The stream ended early (e.g. the server stopped): look once more.
            last = self.get_training(training_id)
            if last.finished:
                return last
        raise TerritoryError(
            "training_timeout",
            f"training {training_id} is {last.status if last else 'unknown'} after "
            f"{time.monotonic() - started:.1f} s",
            transport=self.transport,
        )

    @abstractmethod
    def watch_tournament(self, tournament_id: str) -> Iterator[TournamentEvent]:
        """Follows a tournament: a ``tournament`` event now, ``match_started`` and
        ``match_finished`` events as pairings are played, a ``tournament`` event after
        each stored pairing, and last one whose tournament is final (REST: Server-Sent
        Events; gRPC: ``WatchTournament``)."""

    @abstractmethod
    def compete(
        self,
        tournament_id: str,
        token: str,
        agent: Agent,
        *,
        on_match_start: Optional[Callable[[Assignment], None]] = None,
        on_match_end: Optional[Callable[[MatchPlayed], None]] = None,
        takeover_timeout: float = DEFAULT_TAKEOVER_TIMEOUT,
    ) -> CompeteSummary:
        """Plays a whole tournament as the remote entrant of ``token``: every match the
        server assigns, ``agent(observation) -> action`` choosing each move, until the
        tournament is over. Returns what was played (:class:`CompeteSummary`).

        gRPC: the ``Compete`` stream (one stream for the whole tournament). REST: the
        long-poll for each match, then the match endpoints. An action the server refuses
        (illegal) is asked for again; a move the agent is too late for is played by the
        server (the default action) and the agent gets the next position. An exception
        of the agent or of a callback ends the play (the entrant may come back within
        the tournament's grace period).

        Replicas: when the replica that coordinates the tournament dies (another one
        takes it over within its lease), the session is asked for again at the address
        the client was made for: after a connection error, ``tournament_resuming`` (its
        ``Retry-After`` honoured) or ``shutting_down``, for up to ``takeover_timeout``
        seconds of failures in a row (default 60; 0 raises at once). The match that was
        cut ends (it is in the summary with its status, ``interrupted`` once the new
        coordinator marked it, and ``cut: ...`` in its ``errors``); the server then
        assigns the pairing again as a new match, which is played as any other."""

    # ----- lifetime -----

    @abstractmethod
    def close(self) -> None:
        """Closes the client's connections (not any match)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
