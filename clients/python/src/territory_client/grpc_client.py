"""The gRPC client: the unary calls of ``territory.v1`` and the ``Play`` stream."""

from __future__ import annotations

import json
import queue
import re
import threading
import time
from typing import Any, Callable, Generator, Iterator, Mapping, Optional, Sequence, Union

import grpc
import numpy as np

from . import _batchwire as wire
from . import _convert as cv
from ._pb import territory_pb2 as pb
from ._pb import territory_pb2_grpc as pb_grpc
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
    finish,
    match_played,
    policy_name,
)
from ._h2stream import Ended, H2Stream, split_host_port
from .address import (
    DEFAULT_GRPC,
    grpc_address,
    is_refused,
    not_grpc_error,
    refused_advice,
    speaks_http1,
)
from ._redirect import OWNER_GRPC, OWNER_HEADER, Owners
from ._takeover import DEFAULT_TAKEOVER_TIMEOUT, Takeover, at_owner, cut_note, lost
from .errors import (
    TerritoryError,
    check_opponent,
    check_seats,
    check_step,
    parse_retry_after,
    unknown_action,
)
from .types import (
    Assignment,
    Batch,
    BatchObservations,
    CompeteSummary,
    Match,
    MatchPlayed,
    Observation,
    PolicyDocument,
    StepResult,
    TournamentEvent,
    Training,
)

__all__ = ["BatchSession", "GrpcClient", "PlaySession", "grpc_target"]

_CODE_PREFIX = re.compile(r"^([a-z][a-z0-9_]*): (.*)$", re.DOTALL)
_STATUS_NAMES = {c.value[0]: c.name for c in grpc.StatusCode}
# Error codes after which the server ends a Play stream (the match is no longer open).
_OVER = frozenset({"match_over", "match_closed"})


def grpc_target(url: str) -> str:
    """A gRPC target from ``host:port``, ``grpc://host:port`` or ``http://host:port``
    (see :func:`territory_client.address.grpc_address`)."""
    return grpc_address(url)


# How a call fails when the port answers plain HTTP instead of gRPC.
_NOT_GRPC_STATUSES = frozenset(
    {grpc.StatusCode.UNIMPLEMENTED, grpc.StatusCode.INTERNAL, grpc.StatusCode.UNKNOWN}
)
_HTTP_STATUS = re.compile(r"(?:Received http2 header with status|HTTP status(?: code)?):? (\d{3})")


def rpc_error(
    e: grpc.RpcError, transport: str = "grpc", target: Optional[str] = None
) -> TerritoryError:
    """The :class:`TerritoryError` of a failed call: the code from ``x-error-code`` or
    the ``code: message`` status message, else the lowercase status name. A reply that
    is plain HTTP rather than gRPC (a REST port) is ``wrong_port``."""
    status = e.code() if hasattr(e, "code") else grpc.StatusCode.UNKNOWN
    details = (e.details() if hasattr(e, "details") else None) or ""
    metadata = {}
    try:
        metadata = {k: v for k, v in (e.trailing_metadata() or ())}
    except Exception:  # noqa: BLE001 - a channel-level failure has no metadata
        pass
    code = metadata.get("x-error-code")
    if code is None and status == grpc.StatusCode.CANCELLED and details == "Timeout expired":
        # The call's deadline, seen first by the server (its timeout layer cancels the
        # call): the same fault as the client seeing it first.
        return TerritoryError(
            "deadline_exceeded",
            "the call's deadline passed (the server cancelled it: Timeout expired)",
            grpc_status="DEADLINE_EXCEEDED",
            transport=transport,
        )
    if code is None and target is not None and status in _NOT_GRPC_STATUSES:
        plain = _HTTP_STATUS.search(details)
        if plain:
            return not_grpc_error(target, plain.group(1), transport)
        address = split_host_port(target)
        if address is not None and speaks_http1(*address):
            return not_grpc_error(target, None, transport)
    message = details
    m = _CODE_PREFIX.match(details)
    if m and (code is None or m.group(1) == code):
        code, message = m.group(1), m.group(2)
    if not code:
        code = status.name.lower()
        if status.name == "UNAVAILABLE" and is_refused(details):
            message += refused_advice("grpc")
    return TerritoryError(
        code,
        message,
        grpc_status=status.name,
        transport=transport,
        retry_after=parse_retry_after(metadata.get("retry-after")),
        owner=metadata.get(OWNER_HEADER),
        location=metadata.get(OWNER_GRPC),
    )


def _game(preset: Optional[str], game: Optional[Mapping[str, Any]]) -> Any:
    if game is not None:
        return pb.GameSelector(game_json=json.dumps(dict(game)))
    if preset is None:
        raise ValueError("name a preset or give a game spec")
    return pb.GameSelector(preset=preset)


def _seat(value: str, preset: Optional[str], role: str) -> Any:
    if value == REMOTE:
        return pb.Seat(remote=pb.Seat.Remote())
    return pb.Seat(policy=policy_name(value, preset, role))


def _learner(v: LearnerArg) -> Any:
    learner = cv.learner_arg(v)
    return pb.Learner(
        algorithm=learner.algorithm,
        params_json=json.dumps(dict(learner.params)) if learner.params else "",
    )


def _invalid(code: str, message: str) -> TerritoryError:
    """A request gRPC cannot express, refused before it is sent (as REST's server would)."""
    return TerritoryError(code, message, grpc_status="INVALID_ARGUMENT", transport="grpc")


def _entrant(e: Mapping[str, Any]) -> Any:
    """An entrant dict (the REST shape) as a ``TournamentEntrant``."""
    name = e.get("name")
    if not isinstance(name, str):
        raise _invalid("invalid_request", f"an entrant needs a name, got {dict(e)!r}")
    quoted = json.dumps(name)
    unknown = sorted(set(e) - {"name", *cv.ENTRANT_KINDS})
    if unknown:
        raise _invalid(
            "invalid_entrant",
            f"entrant {quoted}: unknown field {unknown[0]!r}; an entrant has name, "
            + ", ".join(cv.ENTRANT_KINDS),
        )
    given = {k for k in cv.ENTRANT_KINDS if e.get(k) is not None and k != "remote"}
    remote = e.get("remote")
    if remote is not None and not isinstance(remote, bool):
        raise _invalid("invalid_entrant", f"entrant {quoted}: remote is true or false")
    if remote:
        given.add("remote")
    msg = pb.TournamentEntrant(name=name)
    if given == {"policy"}:
        msg.policy = e["policy"]
    elif given == {"defender", "invader"}:
        msg.policies.CopyFrom(pb.PolicyPair(defender=e["defender"], invader=e["invader"]))
    elif given == {"learner"}:
        msg.learner.CopyFrom(_learner_entrant(quoted, e["learner"]))
    elif given == {"remote"}:
        msg.remote.CopyFrom(pb.RemoteEntrant())
    else:
        raise _invalid(
            "invalid_entrant",
            f'entrant {quoted}: an entrant has exactly one of "policy", "defender" '
            'with "invader", "learner", "remote": true',
        )
    return msg


def _learner_entrant(quoted: str, v: Any) -> Any:
    if not isinstance(v, Mapping) or not isinstance(v.get("algorithm"), str):
        raise _invalid("invalid_entrant", f"entrant {quoted}: learner needs an algorithm")
    unknown = sorted(set(v) - {"algorithm", "params", "iterations", "opponent"})
    if unknown:
        raise _invalid(
            "invalid_entrant", f"entrant {quoted}: learner: unknown field {unknown[0]!r}"
        )
    params = v.get("params") or {}
    out = pb.LearnerEntrant(
        learner=pb.Learner(
            algorithm=v["algorithm"], params_json=json.dumps(dict(params)) if params else ""
        )
    )
    iterations = v.get("iterations")
    if iterations is not None:
        if int(iterations) < 1:
            # gRPC reads 0 as "the default"; refused as REST refuses it.
            raise _invalid(
                "invalid_iterations",
                f"entrant {quoted}: iterations must be at least 1, got {iterations}",
            )
        out.iterations = int(iterations)
    opponent = v.get("opponent")
    if opponent is None or opponent == "self":
        pass
    elif isinstance(opponent, str):
        out.opponent.CopyFrom(pb.PolicyPair(defender=opponent, invader=opponent))
    elif (
        isinstance(opponent, Mapping)
        and set(opponent) == {"defender", "invader"}
        and all(isinstance(x, str) for x in opponent.values())
    ):
        out.opponent.CopyFrom(
            pb.PolicyPair(defender=opponent["defender"], invader=opponent["invader"])
        )
    else:
        raise _invalid(
            "invalid_entrant",
            f'entrant {quoted}: opponent is "self", a policy, or '
            '{"defender": ..., "invader": ...}',
        )
    return out


def match_request(
    preset: Optional[str],
    invader: str,
    defender: str,
    seed: Optional[int],
    move_deadline_ms: Optional[int],
    game: Optional[Mapping[str, Any]],
    reproducible: bool = False,
) -> Any:
    """The ``CreateMatchRequest``."""
    check_seats(invader, defender, "grpc")
    short = preset if game is None else None
    req = pb.CreateMatchRequest(
        game=_game(preset, game),
        invader=_seat(invader, short, "invader"),
        defender=_seat(defender, short, "defender"),
    )
    if seed is not None:
        req.seed = seed
    if move_deadline_ms is not None:
        req.move_deadline_ms = move_deadline_ms
    if reproducible:
        req.reproducible = True
    return req


def batch_request(
    preset: Optional[str],
    num_matches: int,
    role: str,
    opponent: Union[str, Sequence[str]],
    seed: Optional[int],
    record: Optional[str],
    game: Optional[Mapping[str, Any]],
    reproducible: bool = False,
) -> Any:
    """The ``CreateBatchRequest``."""
    check_batch_args(role, record)
    check_opponent("create_batch", opponent, "grpc")
    short = preset if game is None else None
    other = "defender" if role == "invader" else "invader"
    opponents = [opponent] if isinstance(opponent, str) else list(opponent)
    req = pb.CreateBatchRequest(
        game=_game(preset, game),
        role=cv.ROLE_VALUES[role],
        opponents=[policy_name(o, short, other) for o in opponents],
        num_matches=int(num_matches),
        record=cv.RECORD_VALUES[record] if record is not None else 0,
    )
    if seed is not None:
        req.seed = int(seed)
    if reproducible:
        req.reproducible = True
    return req


def step_request(match_id: str, action: str, expected_step: Optional[int]) -> Any:
    """The ``StepRequest``."""
    req = pb.StepRequest(match_id=match_id, action=_action(action))
    if expected_step is not None:
        req.expected_step = expected_step
    return req


def list_matches_request(limit: Optional[int]) -> Any:
    """The ``ListMatchesRequest`` (a limit below 1 refused, as REST refuses it: gRPC
    reads 0 as "the default")."""
    if limit is not None and limit < 1:
        raise _invalid("invalid_request", f"limit must be between 1 and 1000, got {limit}")
    return pb.ListMatchesRequest(limit=limit or 0)


def list_tournaments_request(limit: Optional[int]) -> Any:
    """The ``ListTournamentsRequest`` (a limit below 1 refused, as over REST)."""
    if limit is not None and limit < 1:
        raise _invalid("invalid_request", f"limit must be between 1 and 500, got {limit}")
    return pb.ListTournamentsRequest(limit=limit or 0)


def training_request(
    preset: Optional[str],
    defender: LearnerArg,
    invader: LearnerArg,
    iterations: int,
    seed: Optional[int],
    eval_every: Optional[int],
    eval_episodes: Optional[int],
    game: Optional[Mapping[str, Any]],
) -> Any:
    """The ``StartTrainingRequest`` (no ``seed``: the server draws one)."""
    req = pb.StartTrainingRequest(
        game=_game(preset, game),
        defender=_learner(defender),
        invader=_learner(invader),
        iterations=iterations,
    )
    if seed is not None:
        req.seed = seed
    if eval_every is not None:
        req.eval_every = eval_every
    if eval_episodes is not None:
        req.eval_episodes = eval_episodes
    return req


def tournament_request(
    preset: Optional[str],
    entrants: EntrantsArg,
    episodes: Optional[int],
    seed: Optional[int],
    move_deadline_ms: Optional[int],
    grace_ms: Optional[int],
    game: Optional[Mapping[str, Any]],
) -> Any:
    """The ``CreateTournamentRequest`` (0 episodes refused, as over REST)."""
    req = pb.CreateTournamentRequest(
        game=_game(preset, game),
        entrants=[_entrant(e) for e in cv.entrant_specs(entrants)],
    )
    if episodes is not None:
        if episodes < 1:
            raise _invalid(
                "invalid_episodes", f"episodes must be at least 1 per pairing, got {episodes}"
            )
        req.episodes = episodes
    if seed is not None:
        req.seed = seed
    if move_deadline_ms is not None:
        req.move_deadline_ms = move_deadline_ms
    if grace_ms is not None:
        req.grace_ms = grace_ms
    return req


def admin_metadata(admin_token: Optional[str]) -> Optional[tuple[tuple[str, str], ...]]:
    """The ``x-admin-token`` metadata, when a token is given."""
    return (("x-admin-token", admin_token),) if admin_token is not None else None


def owner_metadata(
    owner_token: Optional[str], admin_token: Optional[str]
) -> Optional[tuple[tuple[str, str], ...]]:
    """The metadata of a cancel: the owner token as ``authorization: Bearer``, the
    operator's ``x-admin-token``, either or both (None when neither is given)."""
    md: tuple[tuple[str, str], ...] = ()
    if owner_token is not None:
        md += (("authorization", f"Bearer {owner_token}"),)
    if admin_token is not None:
        md += (("x-admin-token", admin_token),)
    return md or None


def no_next_match() -> TerritoryError:
    """What ``next_match`` raises over gRPC (there is no long-poll)."""
    return TerritoryError(
        "not_supported",
        "gRPC has no long-poll for a tournament's next match: play with compete() "
        "(the Compete stream), or ask RestClient.next_match",
        grpc_status="UNIMPLEMENTED",
        transport="grpc",
    )


def no_entrant_token() -> TerritoryError:
    """``compete`` without a token, refused as REST refuses it (the server would read an
    empty token in ``join`` as a wrong one)."""
    return TerritoryError(
        "missing_token",
        "give the entrant's token (from the tournament's creation)",
        grpc_status="UNAUTHENTICATED",
        transport="stream",
    )


class Rpc:
    """One unary gRPC call of an operation and how its reply is read: the service's stub
    (``_matches``, ...), the method, the request, its metadata, ``key`` (the match,
    batch or tournament it is about: see :func:`rpc_exchange`), ``parse`` (the reply
    message -> the result) and ``remember`` (the kind of owner token the reply carries)."""

    __slots__ = ("service", "name", "request", "metadata", "key", "parse", "remember")

    def __init__(
        self,
        service: str,
        name: str,
        request: Any,
        parse: Callable[[Any], Any],
        *,
        metadata: Any = None,
        key: Optional[str] = None,
        remember: Optional[str] = None,
    ) -> None:
        self.service, self.name, self.request, self.parse = service, name, request, parse
        self.metadata, self.key, self.remember = metadata, key, remember


def _bearer(token: str) -> tuple[tuple[str, str], ...]:
    return (("authorization", f"Bearer {token}"),)


def _no_next_match(*_: Any) -> Rpc:
    raise no_next_match()


class GrpcOps:
    """Every operation's gRPC call and the reading of its reply."""

    @staticmethod
    def list_presets() -> Rpc:
        return Rpc(
            "_games",
            "ListPresets",
            pb.ListPresetsRequest(),
            lambda r: [cv.preset_from_pb(p) for p in r.presets],
        )

    @staticmethod
    def get_preset(name: str) -> Rpc:
        return Rpc(
            "_games",
            "GetPreset",
            pb.GetPresetRequest(name=name),
            lambda r: cv.preset_from_pb(r.preset),
        )

    @staticmethod
    def solution(preset: Optional[str], game: Optional[Mapping[str, Any]]) -> Rpc:
        return Rpc(
            "_games",
            "GetSolution",
            pb.GetSolutionRequest(game=_game(preset, game)),
            lambda r: cv.solution_from_pb(r.solution),
        )

    @staticmethod
    def create_match(
        preset: Optional[str],
        invader: str,
        defender: str,
        seed: Optional[int],
        move_deadline_ms: Optional[int],
        game: Optional[Mapping[str, Any]],
        reproducible: bool,
    ) -> Rpc:
        req = match_request(preset, invader, defender, seed, move_deadline_ms, game, reproducible)
        return Rpc("_matches", "CreateMatch", req, cv.created_from_pb)

    @staticmethod
    def step(match_id: str, token: str, action: str, expected_step: Optional[int]) -> Rpc:
        check_step(match_id, token, action, "grpc")
        return Rpc(
            "_matches",
            "Step",
            step_request(match_id, action, expected_step),
            lambda r: cv.step_from_pb(r.result),
            metadata=_bearer(token),
            key=_match_key(match_id),
        )

    @staticmethod
    def reset(match_id: str, token: str) -> Rpc:
        return Rpc(
            "_matches",
            "Reset",
            pb.ResetRequest(match_id=match_id),
            lambda r: cv.observation_from_pb(r.observation),
            metadata=_bearer(token),
            key=_match_key(match_id),
        )

    @staticmethod
    def get_match(match_id: str) -> Rpc:
        return Rpc(
            "_matches",
            "GetMatch",
            pb.GetMatchRequest(id=match_id),
            lambda r: cv.match_from_pb(r.match),
            key=_match_key(match_id),
        )

    @staticmethod
    def list_matches(limit: Optional[int]) -> Rpc:
        return Rpc(
            "_matches",
            "ListMatches",
            list_matches_request(limit),
            lambda r: [cv.match_from_pb(m) for m in r.matches],
        )

    @staticmethod
    def replay(match_id: str) -> Rpc:
        return Rpc(
            "_matches",
            "Replay",
            pb.ReplayRequest(id=match_id),
            cv.replay_from_pb,
            key=_match_key(match_id),
        )

    @staticmethod
    def close_match(match_id: str, token: str) -> Rpc:
        return Rpc(
            "_matches",
            "CloseMatch",
            pb.CloseMatchRequest(id=match_id),
            lambda r: cv.match_from_pb(r.match),
            metadata=_bearer(token),
            key=_match_key(match_id),
        )

    @staticmethod
    def get_batch(batch_id: str) -> Rpc:
        return Rpc(
            "_batches",
            "GetBatch",
            pb.GetBatchRequest(id=batch_id),
            lambda r: cv.batch_from_pb(r.batch),
            key=_batch_key(batch_id),
        )

    @staticmethod
    def close_batch(batch_id: str, token: str) -> Rpc:
        return Rpc(
            "_batches",
            "CloseBatch",
            pb.CloseBatchRequest(id=batch_id),
            lambda r: cv.batch_from_pb(r.batch),
            metadata=_bearer(token),
            key=_batch_key(batch_id),
        )

    @staticmethod
    def list_policies() -> Rpc:
        return Rpc(
            "_policies",
            "ListPolicies",
            pb.ListPoliciesRequest(),
            lambda r: [cv.policy_from_pb(p) for p in r.policies],
        )

    @staticmethod
    def get_policy(policy: str) -> Rpc:
        return Rpc(
            "_policies",
            "GetPolicy",
            pb.GetPolicyRequest(policy=policy),
            lambda r: PolicyDocument(
                policy=cv.policy_from_pb(r.policy), document=json.loads(r.document_json)
            ),
        )

    @staticmethod
    def upload_policy(name: str, document: Mapping[str, Any], admin_token: Optional[str]) -> Rpc:
        return Rpc(
            "_policies",
            "UploadPolicy",
            pb.UploadPolicyRequest(name=name, document_json=json.dumps(dict(document))),
            lambda r: cv.policy_from_pb(r.policy),
            metadata=admin_metadata(admin_token),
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
    ) -> Rpc:
        req = training_request(
            preset, defender, invader, iterations, seed, eval_every, eval_episodes, game
        )
        return Rpc(
            "_trainings",
            "StartTraining",
            req,
            lambda r: cv.training_from_pb(r.training, r.owner_token),
            metadata=admin_metadata(admin_token),
            remember="training",
        )

    @staticmethod
    def get_training(training_id: str) -> Rpc:
        return Rpc(
            "_trainings",
            "GetTraining",
            pb.GetTrainingRequest(id=training_id),
            lambda r: cv.training_from_pb(r.training),
        )

    @staticmethod
    def list_trainings() -> Rpc:
        return Rpc(
            "_trainings",
            "ListTrainings",
            pb.ListTrainingsRequest(),
            lambda r: [cv.training_from_pb(t) for t in r.trainings],
        )

    @staticmethod
    def cancel_training(
        training_id: str, owner_token: Optional[str], admin_token: Optional[str]
    ) -> Rpc:
        return Rpc(
            "_trainings",
            "CancelTraining",
            pb.CancelTrainingRequest(id=training_id),
            lambda r: cv.training_from_pb(r.training),
            metadata=owner_metadata(owner_token, admin_token),
        )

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
    ) -> Rpc:
        req = tournament_request(preset, entrants, episodes, seed, move_deadline_ms, grace_ms, game)
        return Rpc(
            "_tournaments",
            "CreateTournament",
            req,
            cv.created_tournament_from_pb,
            metadata=admin_metadata(admin_token),
            remember="tournament",
        )

    @staticmethod
    def get_tournament(tournament_id: str) -> Rpc:
        return Rpc(
            "_tournaments",
            "GetTournament",
            pb.GetTournamentRequest(id=tournament_id),
            lambda r: cv.tournament_from_pb(r.tournament),
            key=_tournament_key(tournament_id),
        )

    @staticmethod
    def list_tournaments(limit: Optional[int]) -> Rpc:
        return Rpc(
            "_tournaments",
            "ListTournaments",
            list_tournaments_request(limit),
            lambda r: [cv.tournament_from_pb(t) for t in r.tournaments],
        )

    @staticmethod
    def cancel_tournament(
        tournament_id: str, owner_token: Optional[str], admin_token: Optional[str]
    ) -> Rpc:
        return Rpc(
            "_tournaments",
            "CancelTournament",
            pb.CancelTournamentRequest(id=tournament_id),
            lambda r: cv.tournament_from_pb(r.tournament),
            metadata=owner_metadata(owner_token, admin_token),
            key=_tournament_key(tournament_id),
        )

    #: Not over gRPC: a tournament's entrants play on the ``Compete`` stream, which
    #: assigns the matches itself (``not_supported``; ``RestClient.next_match`` is the
    #: long-poll).
    next_match = staticmethod(_no_next_match)


def rpc_exchange(client: Any, op: Rpc) -> Generator[str, Any, Any]:
    """One unary call over the network, for :func:`~territory_client.base.run`: it yields
    the target to call (the client's, or the replica that owns the call's resource) and
    reads the reply. A call refused with UNAVAILABLE and the owner's address
    (``x-territory-owner-grpc``: the resource lives on another replica) is made once more
    there, and the resource's later calls go to that owner directly."""
    key = op.key
    sticky = client._owners.get(key)
    try:
        reply = yield client.target if sticky is None else sticky
    except TerritoryError as error:
        owner = redirect_target(error)
        if owner is None:
            if sticky is not None and error.grpc_status == "UNAVAILABLE":
                client._owners.forget(key, sticky)  # the owner is gone: ask the target again
            raise
        try:
            reply = yield owner
        except TerritoryError as again:
            if again.grpc_status != "UNAVAILABLE":
                client._owners.put(key, owner)  # the owner answered (a refusal of its own)
            raise again from None
        client._owners.put(key, owner)
    return finish(client, op, reply)


class GrpcClient(Client):
    """The gRPC API of a territory server.

    ``GrpcClient("127.0.0.1:50051")`` (also ``grpc://host:port`` or ``http://host:port``;
    see :mod:`territory_client.address`). Every method of
    :class:`~territory_client.Client`, plus :meth:`play` for the ``Play`` stream (the
    fast path). Errors are :class:`~territory_client.TerritoryError` with the server's
    ``code`` and the gRPC status name. Safe to share between threads.

    A call refused by a replica that does not own its match, batch or tournament
    (UNAVAILABLE with ``x-territory-owner-grpc``) is made once more on the owner; a
    stream refused so at its first answer is opened again there with the same first
    message. The resource's later calls and streams go to the owner directly (see the
    README's "Replicas").
    """

    transport = "grpc"
    _ops = GrpcOps

    def __init__(
        self,
        target: str = DEFAULT_GRPC,
        *,
        timeout: Optional[float] = 120.0,
        options: Sequence[tuple[str, Any]] = (),
        stream_engine: Optional[str] = None,
    ) -> None:
        self.target = grpc_target(target)
        if stream_engine is None:
            stream_engine = "h2" if split_host_port(self.target) else "grpcio"
        #: How :meth:`play` runs the Play stream: ``"h2"`` or ``"grpcio"`` (see :class:`PlaySession`).
        self.stream_engine = stream_engine
        self.timeout = timeout
        self._options = list(options)
        self.channel = grpc.insecure_channel(self.target, options=self._options)
        home = _Stubs(self.channel)
        self._home = home
        self._games, self._policies, self._trainings = (
            home._games,
            home._policies,
            home._trainings,
        )
        self._matches, self._tournaments, self._batches = (
            home._matches,
            home._tournaments,
            home._batches,
        )
        # The stubs of every server this client talks to: its target and the replicas
        # it has been sent to (``x-territory-owner-grpc``), by target.
        self._stubs: dict[str, _Stubs] = {self.target: home}
        self._stubs_lock = threading.Lock()
        # Resource (``matches/m_1``) -> the gRPC address of the replica that owns it.
        self._owners = Owners()
        # The owner tokens of the tournaments and trainings this client created.
        self._owner_tokens = OwnerTokens()

    def _on(self, target: str) -> "_Stubs":
        """The stubs of a server: this client's, or a replica's (its channel opened on
        first use, closed by :meth:`close`)."""
        stubs = self._stubs.get(target)
        if stubs is None:
            with self._stubs_lock:
                stubs = self._stubs.get(target)
                if stubs is None:
                    channel = grpc.insecure_channel(target, options=self._options)
                    stubs = self._stubs[target] = _Stubs(channel)
        return stubs

    def _exchange(self, op: Rpc) -> Generator[str, Any, Any]:
        return rpc_exchange(self, op)

    def _sender(self, op: Rpc) -> Callable[[str], Any]:
        def send(target: str) -> Any:
            try:
                return getattr(getattr(self._on(target), op.service), op.name)(
                    op.request, timeout=self.timeout, metadata=op.metadata
                )
            except grpc.RpcError as e:
                raise rpc_error(e, target=target) from None

        return send

    # ----- streams -----

    def play(self, match_id: str, token: str, *, engine: Optional[str] = None) -> "PlaySession":
        """Joins a seat on a ``Play`` stream (see :class:`PlaySession`)."""
        return PlaySession(self, match_id, token, engine)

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
        engine: Optional[str] = None,
        reproducible: bool = False,
    ) -> "BatchSession":
        """Creates a batch on a ``PlayBatch`` stream (see :class:`BatchSession`):
        ``num_matches`` matches (1 to 1024) in which the agent plays ``role`` against
        ``opponent`` (one policy for every match, or a list of one per match; a reference
        algorithm name such as ``"minimax-q"`` is expanded as for :meth:`create_match`).
        Match i's starts draw from seed ``seed + i``; with ``reproducible=True`` its
        opponent's moves too (and a reset with a seed replays them), otherwise from a
        secret key of the match. ``record``: ``"full"``, ``"summary"`` (the default) or
        ``"none"``. The batch is closed when the stream ends."""
        req = batch_request(preset, num_matches, role, opponent, seed, record, game, reproducible)
        return BatchSession(self, create=req, engine=engine)

    def join_batch(
        self, batch_id: str, token: str, *, engine: Optional[str] = None
    ) -> "BatchSession":
        """Plays a batch made over REST (``POST /v1/batches``) on a ``PlayBatch`` stream;
        the batch stays open when the stream ends."""
        return BatchSession(self, join=(batch_id, token), engine=engine)

    # ----- event streams -----

    def watch_training(self, training_id: str) -> Iterator[Training]:
        """``WatchTraining``: the job now, then one message per progress update."""
        req = pb.WatchTrainingRequest(id=training_id)
        messages = self._watch("_trainings", "WatchTraining", req)
        try:
            for message in messages:
                training = cv.training_from_pb(message.training)
                yield training
                if training.finished:
                    return
        finally:
            messages.close()

    def _watch(
        self, service: str, name: str, request: Any, key: Optional[str] = None
    ) -> Iterator[Any]:
        """The messages of a server stream. One refused before its first message because
        the resource lives on another replica (as :meth:`_call` reads it) is opened once
        more on the owner; a failure after the first message is raised."""
        sticky = self._owners.get(key)
        target = self.target if sticky is None else sticky
        for again in (False, True):
            call = getattr(getattr(self._on(target), service), name)(request)
            started = False
            try:
                for message in call:
                    started = True
                    yield message
                return
            except grpc.RpcError as e:
                error = rpc_error(e, target=target)
            finally:
                call.cancel()
            owner = None if started or again else redirect_target(error)
            if owner is None:
                raise error
            target = owner
            self._owners.put(key, owner)

    def watch_tournament(self, tournament_id: str) -> Iterator[TournamentEvent]:
        """``WatchTournament``: the tournament now, then its events until it is over."""
        req = pb.WatchTournamentRequest(id=tournament_id)
        messages = self._watch(
            "_tournaments", "WatchTournament", req, _tournament_key(tournament_id)
        )
        try:
            for message in messages:
                ev = cv.tournament_event_from_pb(message)
                yield ev
                if ev.tournament is not None and ev.tournament.finished:
                    return
        finally:
            messages.close()

    def compete(
        self,
        tournament_id: str,
        token: str,
        agent: Agent,
        *,
        on_match_start: Optional[Callable[[Assignment], None]] = None,
        on_match_end: Optional[Callable[[MatchPlayed], None]] = None,
        engine: Optional[str] = None,
        takeover_timeout: float = DEFAULT_TAKEOVER_TIMEOUT,
    ) -> CompeteSummary:
        """Plays the tournament on one ``Compete`` stream: the server sends a turn for
        every move of every match of the entrant, the agent's action answers it.

        ``engine``: as for :meth:`play` (``"h2"``: the stream on an HTTP/2 connection
        of its own, driven in this thread; ``"grpcio"``: the client's channel). The
        stream has no deadline: it lasts as long as the tournament.

        A stream lost with its replica (the tournament's coordinator died) is opened and
        joined again at this client's target (see :mod:`territory_client._takeover`),
        for up to ``takeover_timeout`` seconds of failures in a row; the match it cut
        ends there, and the pairing comes again as a new match once another replica took
        the tournament over."""
        if not token:
            raise no_entrant_token()
        takeover = Takeover(takeover_timeout)
        key = _tournament_key(tournament_id)
        join = pb.CompeteRequest(join=pb.CompeteJoin(tournament_id=tournament_id, token=token))
        played: list[MatchPlayed] = []
        entrant, status = "", None
        playing = _Playing(tournament_id)

        def ended(done: Optional[MatchPlayed]) -> None:
            if done is not None:
                played.append(done)
                if on_match_end is not None:
                    on_match_end(done)

        while True:  # one pass per stream: a stream lost with its replica is joined again
            try:
                stream, first, at = _first_answer(
                    self,
                    engine,
                    self._owners.get(key) or self.target,
                    key,
                    _COMPETE_PATH,
                    pb.CompeteResponse.FromString,
                    None,
                    join,
                    "the server ended the Compete stream before `joined`",
                )
            except TerritoryError as e:
                if e.code == "tournament_over" and entrant:
                    break  # it ended while the stream was down
                pause = takeover.pause(e, joined=bool(entrant))
                if pause is None:
                    raise
                time.sleep(pause)  # its coordinator is being replaced: ask again
                continue
            try:
                if first.WhichOneof("kind") != "joined":
                    raise TerritoryError(
                        "protocol_error", f"expected `joined`, got {first}", transport="stream"
                    )
                entrant = first.joined.entrant
                takeover.answered()
                while True:
                    try:
                        resp = stream.recv()
                    except Ended:
                        break
                    kind = resp.WhichOneof("kind")
                    if kind == "turn":
                        t = resp.turn
                        move = playing.turn(t, agent)
                        if move is not None:
                            try:
                                stream.send(move)
                            except Ended:
                                pass  # the server finished the stream: its last word is next
                    elif kind == "match_started":
                        if playing.resumes(resp.match_started):
                            continue  # the match a lost stream cut goes on
                        ended(playing.cut_played(self))
                        a = playing.start(resp.match_started)
                        if on_match_start is not None:
                            on_match_start(a)
                    elif kind == "match_ended":
                        ended(playing.end(self, resp.match_ended))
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
                playing.cut(e)
                time.sleep(pause)
            finally:
                stream.cancel()
        ended(playing.cut_played(self))
        return compete_summary(self, tournament_id, entrant, status, played)

    # ----- lifetime -----

    def close(self) -> None:
        with self._stubs_lock:
            stubs, self._stubs = list(self._stubs.values()), {self.target: self._home}
        for s in stubs:
            s.channel.close()

    def __repr__(self) -> str:
        return f"GrpcClient({self.target!r})"


class _Stubs:
    """The service stubs of one channel."""

    def __init__(self, channel: grpc.Channel) -> None:
        self.channel = channel
        self._games = pb_grpc.GamesStub(channel)
        self._policies = pb_grpc.PoliciesStub(channel)
        self._trainings = pb_grpc.TrainingsStub(channel)
        self._matches = pb_grpc.MatchesStub(channel)
        self._tournaments = pb_grpc.TournamentsStub(channel)
        self._batches = pb_grpc.BatchesStub(channel)


def batch_reply(resp: Any) -> tuple[str, Any]:
    """A `PlayBatch` reply, read alike by the blocking and the asyncio session:
    `("observations", BatchObservations)`, `("closed", BatchView)` when the server closed
    the batch, or `(kind, None)` for a reply of any other kind; an error reply is raised."""
    kind = resp.WhichOneof("response")
    if kind == "observations":
        return kind, cv.batch_observations_from_pb(resp.observations)
    if kind == "error":
        e = resp.error
        raise TerritoryError(
            e.code,
            e.message,
            grpc_status=_STATUS_NAMES.get(e.status_code, "UNKNOWN"),
            transport="stream",
        )
    if kind == "closed":
        return kind, cv.batch_from_pb(resp.closed.batch)
    return kind, None


def batch_closed(batch: Any) -> TerritoryError:
    """The error a batch session raises when the server closed its batch."""
    return TerritoryError(
        "batch_closed",
        f"batch {batch.id} was closed",
        grpc_status="FAILED_PRECONDITION",
        transport="stream",
    )


def batch_session_over(batch: Any, ended: Any) -> TerritoryError:
    """The error a batch session raises when asked to play after its stream is over: the
    batch closed (`ended`, its final view) or the stream ended without closing it."""
    if ended is not None:
        return TerritoryError(
            "batch_closed",
            f"batch {batch.id} is closed; open a new one",
            grpc_status="FAILED_PRECONDITION",
            transport="stream",
        )
    return TerritoryError("stream_ended", "this PlayBatch session has ended", transport="stream")


def unexpected_batch_reply(kind: Optional[str]) -> TerritoryError:
    """The error a batch session raises on a reply that is no answer to a step or reset."""
    return TerritoryError(
        "protocol_error", f"expected `observations`, got `{kind}`", transport="stream"
    )


def _match_key(match_id: str) -> str:
    return f"matches/{match_id}"


def _batch_key(batch_id: str) -> str:
    return f"batches/{batch_id}"


def _tournament_key(tournament_id: str) -> str:
    return f"tournaments/{tournament_id}"


def redirect_target(error: TerritoryError) -> Optional[str]:
    """The owner's gRPC address of a call refused because the resource lives on another
    replica (UNAVAILABLE with ``x-territory-owner-grpc``), or None."""
    where = error.location
    if error.grpc_status == "UNAVAILABLE" and where and split_host_port(where) is not None:
        return where
    return None


def _action(action: str, transport: str = "grpc") -> int:
    """The proto ``Action`` value of an action name; anything else is refused here as
    ``unknown_action`` (INVALID_ARGUMENT), as the REST server refuses it."""
    value = cv.ACTION_VALUES.get(action) if isinstance(action, str) else None
    if value is None:
        raise unknown_action(action, transport)
    return value


_END = object()
_PLAY_PATH = "/territory.v1.Matches/Play"
_PLAY_BATCH_PATH = "/territory.v1.Batches/PlayBatch"
_COMPETE_PATH = "/territory.v1.Tournaments/Compete"
# A Play connection idle this long is checked before the next request.
_IDLE_CHECK_S = 1.0


class _GrpcioStream:
    """A bidirectional call over grpcio's synchronous API (a thread consumes the requests)."""

    def alive(self) -> bool:
        return True  # grpcio's own threads keep the connection

    def __init__(
        self, method: Any, timeout: Optional[float] = None, target: Optional[str] = None
    ) -> None:
        self._target = target
        self._requests: "queue.SimpleQueue[Any]" = queue.SimpleQueue()
        self._call = method(iter(self._requests.get, _END), timeout=timeout)
        self._finished = False

    def send(self, message: Any, data: Optional[bytes] = None) -> None:
        self._requests.put(message)

    def recv(self) -> Any:
        try:
            return next(self._call)
        except StopIteration:
            raise Ended() from None
        except grpc.RpcError as e:
            raise rpc_error(e, "stream", self._target) from None

    def finish(self) -> None:
        if not self._finished:
            self._finished = True
            self._requests.put(_END)

    def drain(self) -> None:
        try:
            for _ in self._call:
                pass
        except grpc.RpcError:
            pass

    def cancel(self) -> None:
        self.finish()
        self._call.cancel()


class _H2Stream:
    """A bidirectional call on an HTTP/2 connection of its own, driven in the caller's thread."""

    def __init__(
        self,
        address: tuple[str, int],
        path: str,
        parse: Callable[[bytes], Any],
        timeout: Optional[float],
    ) -> None:
        self._stream = H2Stream(address[0], address[1], path, parse, timeout=timeout)

    def alive(self) -> bool:
        """Whether the connection survived an idle time (the server closes one whose
        keep-alive pings go unanswered, and nothing reads them while the agent idles)."""
        if time.monotonic() - self._stream.last_io < _IDLE_CHECK_S:
            return True
        return self._stream.poll()

    def send(self, message: Any, data: Optional[bytes] = None) -> None:
        self._stream.send(data if data is not None else message.SerializeToString())

    def recv(self) -> Any:
        return self._stream.recv()

    def finish(self) -> None:
        self._stream.finish()

    def drain(self) -> None:
        self._stream.drain()

    def cancel(self) -> None:
        self._stream.cancel()


# The grpcio method of each stream (a stub attribute of _Stubs and the method's name).
_STREAM_METHODS = {
    _PLAY_PATH: ("_matches", "Play"),
    _PLAY_BATCH_PATH: ("_batches", "PlayBatch"),
    _COMPETE_PATH: ("_tournaments", "Compete"),
}


def _open_stream(
    client: GrpcClient,
    engine: Optional[str],
    target: str,
    path: str,
    parse: Callable[[bytes], Any],
    timeout: Optional[float],
) -> Any:
    """A bidirectional call to ``target`` (the client's, or a replica's) on the
    ``engine`` asked for (default: the client's)."""
    if engine is None:
        engine = client.stream_engine
    if engine not in ("h2", "grpcio"):
        raise ValueError(f"engine is 'h2' or 'grpcio', got {engine!r}")
    if engine == "grpcio":
        service, name = _STREAM_METHODS[path]
        return _GrpcioStream(getattr(getattr(client._on(target), service), name), timeout, target)
    address = split_host_port(target)
    if address is None:
        raise ValueError(
            f"the h2 engine needs a host:port target, got {target!r}; use engine='grpcio'"
        )
    return _H2Stream(address, path, parse, timeout)


def _first_answer(
    client: GrpcClient,
    engine: Optional[str],
    target: str,
    key: Optional[str],
    path: str,
    parse: Callable[[bytes], Any],
    timeout: Optional[float],
    first: Any,
    ended: str,
) -> tuple[Any, Any, str]:
    """Opens a stream at ``target``, sends its ``first`` message and reads the first
    answer: (the stream, the answer, the target that gave it).

    A stream that fails with UNAVAILABLE naming the owner's address
    (``x-territory-owner-grpc``: the resource lives on another replica) before or at its
    first answer is opened once more on the owner with the same first message, and the
    owner is remembered for ``key``. A failure after the first answer is not retried
    (the caller raises it). ``ended``: the message of a stream ended before any answer."""
    sticky = client._owners.get(key)
    for again in (False, True):
        stream = None
        try:
            stream = _open_stream(client, engine, target, path, parse, timeout)
            stream.send(first)
            answer = stream.recv()
        except Ended:
            stream.cancel()  # type: ignore[union-attr]
            raise TerritoryError("stream_ended", ended, transport="stream") from None
        except TerritoryError as e:
            if stream is not None:
                stream.cancel()
            owner = None if again else redirect_target(e)
            if owner is None:
                if target == sticky and e.grpc_status == "UNAVAILABLE":
                    client._owners.forget(key, sticky)  # the owner is gone
                if target != client.target:
                    at_owner(e, target)  # not the client's target's fault (see compete)
                raise
            target = owner
            continue
        if target != client.target:
            client._owners.put(key, target)
        return stream, answer, target
    raise AssertionError("unreachable")


# The turn error of the Compete stream after a deadline turn: the server played the
# seat's default action.
_LATE = "the deadline passed"


class _Playing:
    """The Compete stream's matches as they are played: turns answered, errors seen.

    Every turn is answered. A move that comes after its deadline answers a turn the
    server has already moved past (it played the default action and sent a new turn);
    the server drops such a move, so the answers never fall behind.
    """

    def __init__(self, tournament_id: str) -> None:
        self.tournament_id = tournament_id
        self.assignment: Optional[Assignment] = None
        self.moves = 0
        self.errors: list[str] = []
        #: Deadline turns of the current match.
        self.late = 0

    def start(self, m: Any) -> Assignment:
        self.assignment = cv.assignment_from_pb(self.tournament_id, m)
        self.moves, self.errors, self.late = 0, [], 0
        self.lost = False
        return self.assignment

    #: Whether the stream of the current match was lost (see :meth:`cut`).
    lost = False

    def cut(self, error: TerritoryError) -> None:
        """The stream was lost while the current match (if any) was played."""
        if self.assignment is not None and not self.lost:
            self.lost = True
            self.errors.append(cut_note(error))

    def resumes(self, m: Any) -> bool:
        """Whether a ``match_started`` on a stream joined again is the cut match's (its
        replica is alive after all): it goes on, its moves counted on."""
        a = self.assignment
        if self.lost and a is not None and a.match_id == m.match_id:
            self.lost = False
            return True
        return False

    def cut_played(self, client: GrpcClient) -> Optional[MatchPlayed]:
        """The match a lost stream cut, as played (once another match starts or the
        tournament ends), or None."""
        a = self.assignment
        if a is None or not self.lost:
            return None
        self.assignment, self.lost = None, False
        return match_played(client, a, self.moves, self.errors, tries=2)

    def turn(self, t: Any, agent: Agent) -> Optional[Any]:
        """The move answering a turn."""
        error = t.error if t.HasField("error") else None
        if error is not None:
            self.errors.append(error)
            if error.startswith(_LATE):
                self.late += 1
        action = choose(agent, cv.observation_from_pb(t.observation))
        self.moves += 1
        return pb.CompeteRequest(
            move=pb.CompeteMove(match_id=t.match_id, turn=t.turn, action=_action(action))
        )

    def end(self, client: GrpcClient, m: Any) -> Optional[MatchPlayed]:
        a = self.assignment
        if a is None or a.match_id != m.match_id:
            return None
        self.assignment, self.lost = None, False
        return match_played(client, a, self.moves, self.errors)


class PlaySession:
    """One seat on a ``Play`` stream: the low-latency way to play.

    ``session = client.play(match_id, token)`` joins the seat (``role``,
    ``observation`` and ``match`` hold what the server answered); then :meth:`act` plays
    one action and returns the :class:`~territory_client.StepResult`, :meth:`reset`
    starts the next episode and :meth:`close` closes the match. A refused request (an
    illegal action, a step after the episode ended) raises
    :class:`~territory_client.TerritoryError` and the stream goes on; once the match is
    no longer open (closed, forfeited, expired) every call raises ``match_over``.

    :meth:`submit` and :meth:`receive` split :meth:`act` in two, so that one thread can
    drive several seats at once (submit every seat's action, then receive every result).
    Use it as a context manager, or call :meth:`leave` (keeps the match open) or
    :meth:`close` (closes it). One session is used by one thread at a time.

    ``engine``: ``"h2"`` (the default for a ``host:port`` target) runs the stream on an
    HTTP/2 connection of its own in the calling thread; ``"grpcio"`` uses the client's
    grpcio channel (any target grpcio takes; about 2.5 times slower per move).
    """

    def __init__(
        self, client: GrpcClient, match_id: str, token: str, engine: Optional[str] = None
    ) -> None:
        self.match_id = match_id
        # Where the stream goes: the client's target, or the replica that owns the match
        # once the client knows it (a stream sent elsewhere moves there, see _join).
        self._key = _match_key(match_id)
        self._target = client._owners.get(self._key) or client.target
        if engine is None:
            engine = client.stream_engine
        if engine == "h2" and split_host_port(self._target) is None:
            raise ValueError(
                f"the h2 engine needs a host:port target, got {client.target!r}; use engine='grpcio'"
            )
        if engine not in ("h2", "grpcio"):
            raise ValueError(f"engine is 'h2' or 'grpcio', got {engine!r}")
        self.engine = engine
        self._client, self._token = client, token
        self._open = True
        self._pending = 0
        #: The match as it ended (closed, forfeited, expired), once it has.
        self.ended: Optional[Match] = None
        self._acts = {}
        for name, value in cv.ACTION_VALUES.items():
            m = pb.PlayRequest(act=pb.PlayRequest.Act(action=value))
            self._acts[name] = (m, m.SerializeToString())
        m = pb.PlayRequest(reset=pb.PlayRequest.Reset())
        self._reset = (m, m.SerializeToString())
        self._join()

    def _join(self) -> None:
        """Opens the stream and takes the seat (on the match's owner when the replica
        asked first says the match lives there: see :func:`_first_answer`)."""
        join = pb.PlayRequest(
            seq=0, join=pb.PlayRequest.Join(match_id=self.match_id, token=self._token)
        )
        self._stream, resp, self._target = _first_answer(
            self._client,
            self.engine,
            self._target,
            self._key,
            _PLAY_PATH,
            pb.PlayResponse.FromString,
            self._client.timeout,
            join,
            "the server ended the Play stream before `joined`",
        )
        if resp.WhichOneof("response") != "joined":
            self._stream.cancel()
            raise TerritoryError(
                "protocol_error", f"expected `joined`, got {resp}", transport="stream"
            )
        j = resp.joined
        self._open = True
        self._pending = 0
        #: The seat's role.
        self.role: str = cv.ROLE_NAMES.get(j.role, "unspecified")
        #: The seat's last observation (when it joined, then after every act and reset).
        self.observation: Observation = cv.observation_from_pb(j.observation)
        #: The match when the seat joined (game spec, deadline, seats).
        self.match: Match = cv.match_from_pb(j.match)

    # ----- the stream -----

    def _answer(self, expected: str) -> Any:
        """The answer to the oldest request, or the error it got."""
        try:
            resp = self._stream.recv()
        except Ended:
            self._open = False
            self._stream.cancel()
            raise TerritoryError(
                "stream_ended", "the server ended the Play stream", transport="stream"
            ) from None
        except TerritoryError:
            self._open = False
            self._stream.cancel()
            raise
        self._pending -= 1
        kind = resp.WhichOneof("response")
        if kind == expected:
            return getattr(resp, kind)
        if kind == "error":
            e = resp.error
            status = _STATUS_NAMES.get(e.status_code, "UNKNOWN")
            error = TerritoryError(e.code, e.message, grpc_status=status, transport="stream")
            if e.code in _OVER and self._pending == 0:
                # The match is no longer open: the server's `end` follows.
                self._take_end()
            raise error
        if kind == "end":
            self.ended = cv.match_from_pb(resp.end.match)
            self._pending = 0
            self._leave()
            raise self._over()
        raise TerritoryError(
            "protocol_error", f"expected `{expected}`, got `{kind}`", transport="stream"
        )

    def _take_end(self) -> None:
        try:
            resp = self._stream.recv()
        except (Ended, TerritoryError):
            resp = None
        if resp is not None and resp.WhichOneof("response") == "end":
            self.ended = cv.match_from_pb(resp.end.match)
            self._leave()
        else:
            self._open = False
            self._stream.cancel()

    def _over(self) -> TerritoryError:
        status = self.ended.status if self.ended is not None else "over"
        return TerritoryError(
            "match_over",
            f"the match is {status}; open a new one",
            grpc_status="FAILED_PRECONDITION",
            transport="stream",
        )

    def _put(self, request: tuple[Any, Optional[bytes]]) -> None:
        if not self._open:
            if self.ended is not None:
                raise self._over()
            raise TerritoryError("stream_ended", "this Play session has ended", transport="stream")
        if self._pending == 0 and not self._stream.alive():
            # The connection did not survive an idle time: take the seat again on a new
            # one (nothing was in flight, so nothing is lost or played twice).
            self._stream.cancel()
            self._join()
        try:
            self._stream.send(request[0], request[1])
        except Ended:
            # The server finished the stream (the match ended after the last answer):
            # its `end` is read and the request is refused.
            self._pending += 1
            self._answer("")
        self._pending += 1

    def _leave(self) -> None:
        if self._open:
            self._open = False
            self._stream.finish()
            self._stream.drain()

    # ----- playing -----

    def submit(self, action: str, *, expected_step: Optional[int] = None) -> None:
        """Sends the seat's action for the current move; :meth:`receive` gets its result."""
        if not isinstance(action, str):
            raise unknown_action(action, "stream")
        request = self._acts.get(action) if expected_step is None else None
        if request is None:
            m = pb.PlayRequest(act=pb.PlayRequest.Act(action=_action(action, "stream")))
            if expected_step is not None:
                m.act.expected_step = expected_step
            request = (m, None)
        self._put(request)

    def receive(self) -> StepResult:
        """The result of the oldest :meth:`submit`."""
        result = cv.step_from_pb(self._answer("step"))
        self.observation = result.observation
        return result

    def act(self, action: str, *, expected_step: Optional[int] = None) -> StepResult:
        """Plays the seat's action and returns the result of the move."""
        self.submit(action, expected_step=expected_step)
        return self.receive()

    def act_raw(self, action: str) -> Any:
        """:meth:`act` without the conversion: the ``territory.v1.StepResult`` message."""
        request = self._acts.get(action) if isinstance(action, str) else None
        if request is None:
            _action(action, "stream")
        self._put(request)  # type: ignore[arg-type]
        return self._answer("step")

    def reset(self) -> Observation:
        """Starts the next episode; returns the seat's first observation of it."""
        self._put(self._reset)
        self.observation = cv.observation_from_pb(self._answer("observation"))
        return self.observation

    def close(self) -> Match:
        """Closes the match and ends the stream; returns the closed match."""
        if self.ended is not None:
            self._leave()
            return self.ended
        m = pb.PlayRequest(close=pb.PlayRequest.Close())
        self._put((m, None))
        try:
            end = self._answer("end")
        except TerritoryError:
            if self.ended is not None:
                return self.ended
            raise
        self.ended = cv.match_from_pb(end.match)
        self._leave()
        return self.ended

    def leave(self) -> None:
        """Ends the stream and leaves the match open (another stream may join the seat)."""
        self._leave()

    @property
    def is_open(self) -> bool:
        """Whether the stream can still carry requests."""
        return self._open

    def __enter__(self) -> "PlaySession":
        return self

    def __exit__(self, *exc: object) -> None:
        self._leave()

    def __del__(self) -> None:
        try:
            if getattr(self, "_open", False):
                self._open = False
                self._stream.cancel()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


def _identity(data: bytes) -> bytes:
    return data


# A batch made on a PlayBatch stream lives as long as its connection, and the server drops
# a connection whose keep-alive pings (every 30 s) go unanswered for 10 s. Nothing reads
# the h2 engine's socket while the agent does something else (a learner's update between
# two steps), so a thread polls an idle connection this often.
_KEEP_ALIVE_S = 5.0


class _Keeper:
    """Answers the server's pings on an idle h2 PlayBatch connection, from a thread."""

    def __init__(self, stream: _H2Stream, lock: threading.Lock) -> None:
        self._stop = threading.Event()
        threading.Thread(
            target=self._run,
            args=(stream._stream, lock, self._stop),
            name="territory-batch-keepalive",
            daemon=True,
        ).start()

    @staticmethod
    def _run(stream: H2Stream, lock: threading.Lock, stop: threading.Event) -> None:
        while not stop.wait(_KEEP_ALIVE_S):
            if not lock.acquire(blocking=False):
                continue  # a request is in flight: its reads answer the pings
            try:
                if time.monotonic() - stream.last_io >= _KEEP_ALIVE_S and not stream.poll():
                    return  # the connection is gone
            finally:
                lock.release()

    def stop(self) -> None:
        self._stop.set()


class BatchSession:
    """A batch on a ``PlayBatch`` stream: many matches, one message a step.

    ``session = client.play_batch(num_matches=64, role="invader", opponent="minimax-q")``
    creates the batch (``batch``, ``token`` and ``observations`` hold what the server
    answered: every match's first observation); ``client.join_batch(batch_id, token)``
    takes a batch made over REST. Then :meth:`step` plays one action index per match
    (into ``batch.actions``) and returns the :class:`~territory_client.BatchObservations`
    (columns as NumPy arrays), :meth:`reset` starts a new episode in every match (with
    ``seed``: match i's starts draw anew from ``seed + i``, and its opponent's moves in a
    reproducible batch) and :meth:`close` closes every match.

    A finished episode's match starts its next one at the next step (entry ``reset``,
    reward 0, its action ignored: Gymnasium's ``NEXT_STEP`` autoreset). A refused step
    (the wrong number of actions: ``batch_size_mismatch``; an index out of range:
    ``illegal_action``) raises :class:`~territory_client.TerritoryError`, nothing moved,
    and the stream goes on. A match closed elsewhere answers entry ``over`` from then on
    (its reason in ``errors``); the others play on.

    A batch created here is closed when the stream ends (:meth:`leave`, leaving a
    ``with`` block, or the session being dropped); a joined one stays open. On the h2
    engine a thread answers the server's keep-alive pings while the session idles (a
    learner's update between two steps), so that an idle connection, and the batch with
    it, is not dropped. One session is used by one thread at a time.

    ``engine``: ``"h2"`` (the default for a ``host:port`` target) runs the stream on an
    HTTP/2 connection of its own in the calling thread, steps written from the action
    array's bytes and replies decoded straight into NumPy; ``"grpcio"`` uses the
    client's grpcio channel and protobuf's messages.
    """

    def __init__(
        self,
        client: GrpcClient,
        *,
        create: Optional[Any] = None,
        join: Optional[tuple[str, str]] = None,
        engine: Optional[str] = None,
    ) -> None:
        if (create is None) == (join is None):
            raise ValueError("give exactly one of create= and join=")
        # Where the stream goes: the client's target, or the replica that owns the batch
        # once the client knows it (a stream sent elsewhere moves there).
        self._key = _batch_key(join[0]) if join is not None else None
        self._target = client._owners.get(self._key) or client.target
        if engine is None:
            engine = client.stream_engine
        if engine not in ("h2", "grpcio"):
            raise ValueError(f"engine is 'h2' or 'grpcio', got {engine!r}")
        if engine == "h2" and split_host_port(self._target) is None:
            raise ValueError(
                f"the h2 engine needs a host:port target, got {client.target!r}; use engine='grpcio'"
            )
        self.engine = engine
        self._client = client
        self._create, self._join_args = create, join
        self._open = False
        self._lock = threading.Lock()
        self._keeper: Optional[_Keeper] = None
        #: The batch as it was closed, once it has been.
        self.ended: Optional[Batch] = None
        m = pb.PlayBatchRequest(reset=pb.PlayBatchRequest.Reset())
        self._reset = (m, m.SerializeToString())
        with self._lock:
            self._open_stream()

    # ----- the stream -----

    def _open_stream(self) -> None:
        if self._create is not None:
            first = pb.PlayBatchRequest(create=self._create)
        else:
            batch_id, token = self._join_args  # type: ignore[misc]
            first = pb.PlayBatchRequest(
                join=pb.PlayBatchRequest.Join(batch_id=batch_id, token=token)
            )
        # Sent elsewhere (the batch lives on another replica), the stream moves to the
        # owner: see _first_answer.
        self._stream, item, self._target = _first_answer(
            self._client,
            self.engine,
            self._target,
            self._key,
            _PLAY_BATCH_PATH,
            _identity,
            self._client.timeout,
            first,
            "the server ended the PlayBatch stream before `opened`",
        )
        try:
            resp = self._message(item)
        except Exception:
            self._stream.cancel()
            raise
        if resp.WhichOneof("response") != "opened":
            self._stream.cancel()
            raise TerritoryError(
                "protocol_error",
                f"expected `opened`, got `{resp.WhichOneof('response')}`",
                transport="stream",
            )
        o = resp.opened
        self._open = True
        if self._target != self._client.target and self._key is None:
            # A batch created on another replica: its unary calls (close_batch, get_batch)
            # go there too.
            self._client._owners.put(_batch_key(o.batch.id), self._target)
        if self.engine == "h2":
            if self._keeper is not None:
                self._keeper.stop()
            self._keeper = _Keeper(self._stream, self._lock)
        #: The batch when it was opened (its matches, their opponents, the actions).
        self.batch: Batch = cv.batch_from_pb(o.batch)
        if self._create is not None:
            #: The batch's token (``authorization: Bearer <token>`` for ``close_batch``,
            #: or to close one of its matches).
            self.token: str = o.token
        else:
            self.token = self._join_args[1]  # type: ignore[index]
        #: The last reply: every match's first observation, then each step's.
        self.observations: BatchObservations = cv.batch_observations_from_pb(o.observations)

    @staticmethod
    def _message(item: Any) -> Any:
        return pb.PlayBatchResponse.FromString(item) if isinstance(item, bytes) else item

    def _recv(self) -> Any:
        try:
            return self._stream.recv()
        except Ended:
            self._open = False
            self._stream.cancel()
            raise TerritoryError(
                "stream_ended", "the server ended the PlayBatch stream", transport="stream"
            ) from None
        except TerritoryError:
            self._open = False
            self._stream.cancel()
            raise

    def _send(self, message: Optional[Any], data: Optional[bytes]) -> None:
        if not self._open:
            raise batch_session_over(self.batch, self.ended)
        if not self._stream.alive():
            # The connection did not survive an idle time (nothing was in flight).
            self._stream.cancel()
            if self._create is not None:
                self._open = False
                raise TerritoryError(
                    "stream_ended",
                    "the PlayBatch connection closed while idle, and the batch it created "
                    "with it; open a new one",
                    transport="stream",
                )
            self._open_stream()
        try:
            self._stream.send(message, data)
        except Ended:
            # The server finished the stream: its last word is read and raised.
            self._answer()
            raise TerritoryError(
                "stream_ended", "the server ended the PlayBatch stream", transport="stream"
            ) from None

    def _answer(self) -> BatchObservations:
        item = self._recv()
        if isinstance(item, bytes):
            fast = wire.decode_observations(item)
            if fast is not None:
                return fast[1]
        kind, value = batch_reply(self._message(item))
        if kind == "observations":
            return value
        if kind == "closed":
            self.ended = value
            self._leave()
            raise batch_closed(value)
        self._open = False
        self._stream.cancel()
        raise unexpected_batch_reply(kind)

    def _leave(self) -> None:
        if self._keeper is not None:
            self._keeper.stop()
        if self._open:
            self._open = False
            self._stream.finish()
            self._stream.drain()

    # ----- playing -----

    @property
    def batch_id(self) -> str:
        return self.batch.id

    def step(self, actions: Any) -> BatchObservations:
        """Plays one action index per match (a sequence or an integer array, in column
        order); returns every match's reply."""
        data = None
        if self.engine == "h2" and type(actions) is np.ndarray and actions.dtype == np.int64:
            # The hot path (Gymnasium's samples, NumPy policies): indices 0 to 127 are
            # written as they are; anything else takes the checks below.
            data = wire.encode_small_step(actions)
        message = None
        if data is None:
            a = cv.batch_actions(actions)
            data = wire.encode_step(a) if self.engine == "h2" else None
            if data is None:
                message = pb.PlayBatchRequest(step=pb.PlayBatchRequest.Step(actions=a.tolist()))
        with self._lock:
            self._send(message, data)
            self.observations = self._answer()
        return self.observations

    def reset(self, seed: Optional[int] = None) -> BatchObservations:
        """Starts a new episode in every open match (one being played is recorded as
        abandoned); with ``seed``, match i's starts first draw anew from seed
        ``seed + i`` (and its opponent's moves, in a reproducible batch)."""
        if seed is None:
            message, data = self._reset
        else:
            message = pb.PlayBatchRequest(reset=pb.PlayBatchRequest.Reset(seed=int(seed)))
            data = None
        with self._lock:
            self._send(message, data)
            self.observations = self._answer()
        return self.observations

    def close(self) -> Batch:
        """Closes every match of the batch and ends the stream; returns the closed batch."""
        with self._lock:
            if self.ended is not None:
                self._leave()
                return self.ended
            self._send(pb.PlayBatchRequest(close=pb.PlayBatchRequest.Close()), None)
            try:
                self._answer()
            except TerritoryError:
                if self.ended is not None:
                    return self.ended
                raise
            self._open = False
            self._stream.cancel()
            raise TerritoryError(
                "protocol_error", "expected `closed`, got `observations`", transport="stream"
            )

    def leave(self) -> None:
        """Ends the stream: a batch created on it is closed by the server, a joined one
        stays open."""
        with self._lock:
            self._leave()

    @property
    def is_open(self) -> bool:
        """Whether the stream can still carry requests."""
        return self._open

    def __enter__(self) -> "BatchSession":
        return self

    def __exit__(self, *exc: object) -> None:
        self.leave()

    def __del__(self) -> None:
        try:
            keeper = getattr(self, "_keeper", None)
            if keeper is not None:
                keeper.stop()
            if getattr(self, "_open", False):
                self._open = False
                self._stream.cancel()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass
