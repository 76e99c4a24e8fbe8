"""Python client of the territory game server ("guarding a territory", Lu & Schwartz 2010).

- :class:`RestClient` (REST) and :class:`GrpcClient` (gRPC): the same methods, the same
  typed results (:mod:`territory_client.types`) and one error type, :class:`TerritoryError`.
- :class:`PlaySession` (``GrpcClient.play``): one seat on the gRPC ``Play`` stream, the
  fast path for agents.
- :class:`TerritoryParallelEnv` (PettingZoo) and :class:`TerritoryEnv` (Gymnasium):
  environments over a live server match.
"""

from .base import REFERENCE_ALGORITHMS, REMOTE, Client, policy_name
from .errors import TerritoryError
from .grpc_client import GrpcClient, PlaySession
from .rest import RestClient
from .types import (
    ACTIONS,
    ROLES,
    Cell,
    CreatedMatch,
    CurvePoint,
    Episode,
    JointActions,
    Learner,
    Match,
    Move,
    Observation,
    Outcome,
    Policy,
    PolicyDocument,
    Preset,
    Replay,
    Score,
    SeatInfo,
    Solution,
    StepResult,
    Training,
)

__version__ = "0.1.0"


def connect(url: str, transport: str = "grpc", **kwargs) -> Client:
    """A client for ``url``: ``transport="grpc"`` (``host:port``) or ``"rest"`` (``http://host:port``)."""
    if transport == "rest":
        return RestClient(url, **kwargs)
    if transport in ("grpc", "grpc-unary", "stream"):
        return GrpcClient(url, **kwargs)
    raise ValueError(f"transport is 'grpc' or 'rest', got {transport!r}")


def __getattr__(name: str):
    # The environments import gymnasium and pettingzoo: only when asked for.
    if name in ("TerritoryParallelEnv", "TerritoryEnv"):
        from . import env

        return getattr(env, name)
    raise AttributeError(f"module 'territory_client' has no attribute {name!r}")


__all__ = [
    "ACTIONS",
    "ROLES",
    "REFERENCE_ALGORITHMS",
    "REMOTE",
    "Cell",
    "Client",
    "CreatedMatch",
    "CurvePoint",
    "Episode",
    "GrpcClient",
    "JointActions",
    "Learner",
    "Match",
    "Move",
    "Observation",
    "Outcome",
    "PlaySession",
    "Policy",
    "PolicyDocument",
    "Preset",
    "Replay",
    "RestClient",
    "Score",
    "SeatInfo",
    "Solution",
    "StepResult",
    "TerritoryEnv",
    "TerritoryError",
    "TerritoryParallelEnv",
    "Training",
    "connect",
    "policy_name",
]
