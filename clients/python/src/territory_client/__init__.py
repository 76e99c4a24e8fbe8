"""Python client of the territory game server ("guarding a territory", Lu & Schwartz 2010).

- :class:`RestClient` (REST) and :class:`GrpcClient` (gRPC): the same methods, the same
  typed results (:mod:`territory_client.types`) and one error type, :class:`TerritoryError`.
- :class:`PlaySession` (``GrpcClient.play``): one seat on the gRPC ``Play`` stream, the
  fast path for agents.
- Tournaments: ``create_tournament``, ``watch_tournament``, ... on both clients, and
  :func:`compete` (``Client.compete``): a remote entrant's agent plays a whole tournament.
- :class:`TerritoryParallelEnv` (PettingZoo) and :class:`TerritoryEnv` (Gymnasium):
  environments over a live server match; :class:`TerritoryVectorEnv` (a Gymnasium
  ``VectorEnv``): many matches stepped by one message (a server batch).
- Batches: ``play_batch``, ``get_batch``, ``close_batch`` on both clients
  (:class:`BatchSession` on the gRPC ``PlayBatch`` stream, :class:`RestBatchSession`),
  and ``RestClient.create_batch`` / ``step_batch`` / ``reset_batch``.
- :mod:`territory_client.aio`: the same clients for asyncio.
- :mod:`territory_client.policy`: a tabular agent as a ``territory-policy/v1`` document,
  for ``upload_policy``.
- :mod:`territory_client.address`: the address rule (``host:port`` for gRPC,
  ``http(s)://`` for REST).
"""

from typing import Optional

from .address import AddressError, grpc_address, rest_url, transport_of
from .base import REFERENCE_ALGORITHMS, REMOTE, Agent, Client, policy_name
from .errors import ArgumentError, TerritoryError
from .grpc_client import BatchSession, GrpcClient, PlaySession
from .rest import RestBatchSession, RestClient
from .types import (
    ACTIONS,
    BATCH_ENTRIES,
    BATCH_MOVED,
    BATCH_OUTCOMES,
    BATCH_OVER,
    BATCH_RESET,
    RECORD_MODES,
    ROLES,
    Assignment,
    Batch,
    BatchMatchError,
    BatchObservations,
    Cell,
    CompeteSummary,
    CreatedBatch,
    CreatedEntrant,
    CreatedMatch,
    CreatedTournament,
    CurvePoint,
    Entrant,
    Episode,
    JointActions,
    Learner,
    Match,
    MatchPlayed,
    Move,
    NextMatch,
    Observation,
    Outcome,
    PairingEvent,
    Pairwise,
    Policy,
    PolicyDocument,
    Preset,
    Progress,
    Replay,
    Score,
    SeatInfo,
    Solution,
    Standing,
    Standings,
    StepResult,
    Tournament,
    TournamentEvent,
    Training,
)

__version__ = "0.1.0"


def connect(url: str, transport: Optional[str] = None, **kwargs) -> Client:
    """A client for ``url``: ``transport="grpc"`` (``host:port``) or ``"rest"``
    (``http://host:port``); without ``transport``, the url's form picks it (``http://``
    and ``https://`` are REST, anything else gRPC; see :mod:`territory_client.address`)."""
    if transport is None:
        transport = transport_of(url)
    if transport == "rest":
        return RestClient(url, **kwargs)
    if transport in ("grpc", "grpc-unary", "stream"):
        return GrpcClient(url, **kwargs)
    raise ValueError(f"transport is 'grpc' or 'rest', got {transport!r}")


def compete(
    url: str,
    tournament_id: str,
    token: str,
    agent: Agent,
    transport: Optional[str] = None,
    **kwargs,
) -> CompeteSummary:
    """Plays a whole tournament as a remote entrant (see :meth:`Client.compete`):
    ``transport="grpc"`` (``url`` is ``host:port``; the ``Compete`` stream) or ``"rest"``
    (``url`` is ``http://host:port``; the long-poll and the match endpoints); by default
    the url's form picks it. ``kwargs`` go to :meth:`Client.compete` (``on_match_start``,
    ``on_match_end``, ``takeover_timeout``: seconds of failures in a row while the
    tournament's coordinating replica is replaced, default 60, ...)."""
    with connect(url, transport) as client:
        return client.compete(tournament_id, token, agent, **kwargs)


def __getattr__(name: str):
    # The environments import gymnasium and pettingzoo: only when asked for.
    if name in ("TerritoryParallelEnv", "TerritoryEnv"):
        from . import env

        return getattr(env, name)
    if name == "TerritoryVectorEnv":
        from . import vector_env

        return vector_env.TerritoryVectorEnv
    raise AttributeError(f"module 'territory_client' has no attribute {name!r}")


__all__ = [
    "ACTIONS",
    "AddressError",
    "ArgumentError",
    "BATCH_ENTRIES",
    "BATCH_MOVED",
    "BATCH_OUTCOMES",
    "BATCH_OVER",
    "BATCH_RESET",
    "Batch",
    "BatchMatchError",
    "BatchObservations",
    "BatchSession",
    "CreatedBatch",
    "RECORD_MODES",
    "RestBatchSession",
    "ROLES",
    "REFERENCE_ALGORITHMS",
    "REMOTE",
    "Agent",
    "Assignment",
    "Cell",
    "Client",
    "CompeteSummary",
    "CreatedEntrant",
    "CreatedMatch",
    "CreatedTournament",
    "CurvePoint",
    "Entrant",
    "Episode",
    "GrpcClient",
    "JointActions",
    "Learner",
    "Match",
    "MatchPlayed",
    "Move",
    "NextMatch",
    "Observation",
    "Outcome",
    "PairingEvent",
    "Pairwise",
    "PlaySession",
    "Policy",
    "PolicyDocument",
    "Preset",
    "Progress",
    "Replay",
    "RestClient",
    "Score",
    "SeatInfo",
    "Solution",
    "Standing",
    "Standings",
    "StepResult",
    "TerritoryEnv",
    "TerritoryError",
    "TerritoryParallelEnv",
    "TerritoryVectorEnv",
    "Tournament",
    "TournamentEvent",
    "Training",
    "compete",
    "connect",
    "grpc_address",
    "policy_name",
    "rest_url",
    "transport_of",
]
