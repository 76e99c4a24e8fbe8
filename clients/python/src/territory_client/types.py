"""The typed results of both clients.

Every call of :class:`~territory_client.RestClient` and
:class:`~territory_client.GrpcClient` returns these dataclasses, built the same way from
either transport: enums are the lowercase words the REST API uses (``"invader"``,
``"right"``, ``"capture"``, ``"open"``), cells are :class:`Cell` ``(x, y)`` tuples, game
specs and policy documents are plain ``dict`` s (the JSON documents of the server), and
sequences are tuples.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple, Optional

__all__ = [
    "ACTIONS",
    "ROLES",
    "Cell",
    "Observation",
    "Outcome",
    "JointActions",
    "StepResult",
    "CreatedMatch",
    "SeatInfo",
    "Score",
    "Match",
    "Move",
    "Episode",
    "Replay",
    "Policy",
    "PolicyDocument",
    "Preset",
    "Solution",
    "Learner",
    "CurvePoint",
    "Training",
    "FINAL_TRAINING_STATUSES",
]

#: Every action the server knows, in the order of the protobuf enum.
ACTIONS: tuple[str, ...] = ("up", "down", "left", "right", "stay")
#: The two seats, invader first.
ROLES: tuple[str, ...] = ("invader", "defender")
#: Training statuses after which a job does not change.
FINAL_TRAINING_STATUSES = frozenset({"finished", "failed", "interrupted"})


class Cell(NamedTuple):
    """A cell: ``x`` is the column (0 = left), ``y`` the row (0 = top)."""

    x: int
    y: int


@dataclass(frozen=True, slots=True)
class Observation:
    """What one seat sees."""

    role: str
    episode: int
    step: int
    invader: Cell
    defender: Cell
    territory: Cell
    state_id: int
    legal_actions: tuple[str, ...]
    done: bool


@dataclass(frozen=True, slots=True)
class Outcome:
    """How an episode ended: ``capture``, ``invasion`` or ``truncated``, and the
    Manhattan distance from the invader to the territory at the end."""

    kind: str
    distance: int


@dataclass(frozen=True, slots=True)
class JointActions:
    """Both actions of a joint move."""

    invader: str
    defender: str


@dataclass(frozen=True, slots=True)
class StepResult:
    """The result of one seat's step."""

    observation: Observation
    reward: float
    done: bool
    outcome: Optional[Outcome]
    actions: JointActions
    #: Seats whose action was missing at the deadline (their default action was played).
    timeouts: tuple[str, ...]
    #: ``open``, or ``forfeited`` when a seat lost the match by timeouts.
    match_status: str


@dataclass(frozen=True, slots=True)
class CreatedMatch:
    """A new match: its id, one token per remote seat and their first observations."""

    id: str
    #: Role -> seat token (send it as ``authorization: Bearer <token>``).
    tokens: dict[str, str]
    #: The first observation of the first remote seat (the invader's when both are remote).
    observation: Observation
    #: Role -> first observation, for every remote seat.
    observations: dict[str, Observation]


@dataclass(frozen=True, slots=True)
class SeatInfo:
    """A seat as anyone may see it."""

    role: str
    #: ``remote`` or ``policy``.
    kind: str
    policy: Optional[str]
    policy_id: Optional[str]
    timeouts: int
    consecutive_timeouts: int
    forfeited: bool


@dataclass(frozen=True, slots=True)
class Score:
    """The running score of a match."""

    episodes: int
    captures: int
    invasions: int
    truncations: int
    abandoned: int
    total_distance: int
    mean_distance: Optional[float]


@dataclass(frozen=True, slots=True)
class Match:
    """A match as anyone may see it."""

    id: str
    #: ``open``, ``finished``, ``closed``, ``abandoned``, ``interrupted`` or ``forfeited``.
    status: str
    game_name: str
    game: dict[str, Any]
    #: Role -> seat.
    seats: dict[str, SeatInfo]
    seed: int
    move_deadline_ms: int
    episode: int
    step: int
    invader: Cell
    defender: Cell
    done: bool
    score: Score
    forfeited_by: Optional[str]
    created_at_ms: int
    updated_at_ms: int


@dataclass(frozen=True, slots=True)
class Move:
    """One joint move of a replay."""

    invader: str
    defender: str
    timeouts: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class Episode:
    """One episode of a replay."""

    number: int
    invader_start: Cell
    defender_start: Cell
    moves: tuple[Move, ...]
    #: ``capture``, ``invasion``, ``truncated``, ``abandoned``, or None while being played.
    outcome: Optional[str]
    distance: Optional[int]


@dataclass(frozen=True, slots=True)
class Replay:
    """Every episode of a match with its joint moves."""

    id: str
    game: dict[str, Any]
    episodes: tuple[Episode, ...]


@dataclass(frozen=True, slots=True)
class Policy:
    """A stored policy's description."""

    id: str
    name: str
    game: str
    role: str
    algorithm: str
    reference: bool
    exploitability: Optional[float]
    hash: str
    iterations: int
    seed: int
    parameters: dict[str, Any]
    created_at_ms: int


@dataclass(frozen=True, slots=True)
class PolicyDocument:
    """A policy and its full document (format ``territory-policy/v1``)."""

    policy: Policy
    document: dict[str, Any]


@dataclass(frozen=True, slots=True)
class Preset:
    """A preset game and its full spec."""

    name: str
    game: dict[str, Any]


@dataclass(frozen=True, slots=True)
class Solution:
    """The exact (Shapley) solution of a game."""

    game_name: str
    game: dict[str, Any]
    #: The defender's discounted value at the start.
    value: float
    invader_value: float
    #: Action -> probability at the start (None when the start is random).
    defender_policy: Optional[dict[str, float]]
    invader_policy: Optional[dict[str, float]]
    states: int
    sweeps: int
    tolerance: float


@dataclass(frozen=True, slots=True)
class Learner:
    """A learner of a training job: an algorithm and its parameters."""

    algorithm: str
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class CurvePoint:
    """One test during learning."""

    iteration: int
    mean_distance: float
    capture_rate: float
    invasion_rate: float
    truncation_rate: float
    defender_start: tuple[float, ...]
    invader_start: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Training:
    """A training job."""

    id: str
    #: ``queued``, ``running``, ``finished``, ``failed`` or ``interrupted``.
    status: str
    game: str
    defender: Learner
    invader: Learner
    iterations: int
    seed: int
    done: int
    curve: tuple[CurvePoint, ...]
    defender_policy: Optional[str]
    invader_policy: Optional[str]
    error: Optional[str]
    created_at_ms: int
    updated_at_ms: int

    @property
    def finished(self) -> bool:
        """Whether the job will not change any more (finished, failed or interrupted)."""
        return self.status in FINAL_TRAINING_STATUSES
