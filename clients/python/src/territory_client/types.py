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

import numpy as np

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
    "FINAL_TOURNAMENT_STATUSES",
    "Progress",
    "Entrant",
    "Standing",
    "Standings",
    "Pairwise",
    "Tournament",
    "CreatedEntrant",
    "CreatedTournament",
    "Assignment",
    "NextMatch",
    "PairingEvent",
    "TournamentEvent",
    "MatchPlayed",
    "CompeteSummary",
    "BATCH_ENTRIES",
    "BATCH_MOVED",
    "BATCH_RESET",
    "BATCH_OVER",
    "BATCH_OUTCOMES",
    "RECORD_MODES",
    "Batch",
    "BatchMatchError",
    "BatchObservations",
    "CreatedBatch",
]

#: Every action the server knows, in the order of the protobuf enum.
ACTIONS: tuple[str, ...] = ("up", "down", "left", "right", "stay")
#: The two seats, invader first.
ROLES: tuple[str, ...] = ("invader", "defender")
#: Training statuses after which a job does not change (``queued``, ``running`` and
#: ``cancelling`` are not final).
FINAL_TRAINING_STATUSES = frozenset({"finished", "failed", "interrupted", "cancelled"})
#: Tournament statuses after which a tournament does not change (``pending``,
#: ``running`` and ``cancelling`` are not final).
FINAL_TOURNAMENT_STATUSES = frozenset({"finished", "cancelled", "failed"})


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
    #: The public seed: it fixes every episode's start. It reproduces the server seats'
    #: moves only when :attr:`reproducible`.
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
    #: Whether the server seats' moves draw from the seed too (asked for at creation,
    #: ``reproducible=True``: such a match is never rated). Otherwise they draw from
    #: ChaCha20 keyed by a 256-bit secret of the match.
    reproducible: bool = False
    #: The hex key of the server seats' ChaCha20 draws: None while a match that is not
    #: reproducible is open, revealed once it is over (so that it can be replayed
    #: exactly); always set for a reproducible match (its key derives from the seed).
    draw_secret: Optional[str] = None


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
    #: ``queued``, ``running``, ``finished``, ``failed``, ``interrupted``, ``cancelling``
    #: (cancelled while running: its worker is stopping) or ``cancelled`` (no policy
    #: stored).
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
    #: The job's owner token: only in the reply of :meth:`~territory_client.Client.start_training`
    #: (None in every other result). It cancels the job (the client that started the
    #: job remembers it and sends it itself).
    owner_token: Optional[str] = None

    @property
    def finished(self) -> bool:
        """Whether the job will not change any more (finished, failed, interrupted or
        cancelled; not while ``cancelling``)."""
        return self.status in FINAL_TRAINING_STATUSES


# ----- tournaments -----


class Progress(NamedTuple):
    """Pairings stored so far and in all, and of the stored ones those that failed (a
    fault of the server stopped them; they count for no one)."""

    done: int
    total: int
    failed: int = 0


@dataclass(frozen=True, slots=True)
class Entrant:
    """A tournament entrant as anyone sees it."""

    name: str
    #: ``policy``, ``learner`` or ``remote``.
    kind: str
    #: The policy ids it defends and invades with, once known (None for a remote entrant).
    defender_policy: Optional[str]
    invader_policy: Optional[str]
    #: A learner entrant's algorithm and parameters. REST only: gRPC's ``EntrantInfo``
    #: does not carry it, so over gRPC it is None.
    learner: Optional[Learner]
    #: A remote entrant: whether an agent is connected now (None for the others).
    connected: Optional[bool]
    #: Exploitability in each role (the exact computation), for server-side entrants.
    defender_exploitability: Optional[float]
    invader_exploitability: Optional[float]


@dataclass(frozen=True, slots=True)
class Standing:
    """One entrant's row in one role's standings."""

    name: str
    #: Episodes it played in this role.
    episodes: int
    #: Mean terminal distance over them (a defender wants it high, an invader low).
    mean_distance: Optional[float]
    #: The mean's 95% confidence interval ``(low, high)``, from two episodes on.
    ci95: Optional[tuple[float, float]]
    capture_rate: Optional[float]
    invasion_rate: Optional[float]
    truncation_rate: Optional[float]
    #: Moves it missed in this role (its default action was played).
    timeouts: int
    #: Pairings it forfeited in this role.
    forfeits: int
    #: Bradley-Terry rating in this role (logits) and its standard error.
    rating: Optional[float]
    rating_se: Optional[float]
    #: Exploitability in this role, when the server knows it.
    exploitability: Optional[float]


@dataclass(frozen=True, slots=True)
class Standings:
    """Both roles' standings, best first."""

    #: Defenders, highest mean distance first.
    defender: tuple[Standing, ...]
    #: Invaders, lowest mean distance first.
    invader: tuple[Standing, ...]

    def row(self, role: str, name: str) -> Standing:
        """The row of entrant ``name`` in ``role``'s standings (KeyError when none)."""
        for s in getattr(self, role):
            if s.name == name:
                return s
        raise KeyError(f"no entrant {name!r} in the {role} standings")


@dataclass(frozen=True, slots=True)
class Pairwise:
    """Mean terminal distance of every pairing: row = the defender, column = the invader."""

    #: Entrant names in entry order (the rows and the columns).
    entrants: tuple[str, ...]
    #: ``mean_distance[d][i]``: entrant ``d`` defending against ``i`` (None: not played).
    mean_distance: tuple[tuple[Optional[float], ...], ...]


@dataclass(frozen=True, slots=True)
class Tournament:
    """A tournament with its standings."""

    id: str
    #: ``pending`` (learners training, exploitability computed), ``running``,
    #: ``cancelling`` (cancelled: its work is stopping, within about a second),
    #: ``finished``, ``cancelled`` or ``failed``.
    status: str
    game_name: str
    game: dict[str, Any]
    #: Episodes per pairing (every entrant meets every other one in both roles).
    episodes: int
    seed: int
    move_deadline_ms: int
    grace_ms: int
    progress: Progress
    #: Mean terminal distance of exact Nash play from the start (the ratings' win line).
    nash_distance: Optional[float]
    #: In entry order.
    entrants: tuple[Entrant, ...]
    standings: Standings
    pairwise: Pairwise
    #: Why it failed, for a failed tournament.
    error: Optional[str]
    created_at_ms: int
    updated_at_ms: int

    @property
    def finished(self) -> bool:
        """Whether the tournament will not change any more (finished, cancelled or failed;
        not while ``cancelling``)."""
        return self.status in FINAL_TOURNAMENT_STATUSES


@dataclass(frozen=True, slots=True)
class CreatedEntrant:
    """An entrant as its creator sees it."""

    name: str
    kind: str
    #: A remote entrant's token (given only once, in the creation's reply).
    token: Optional[str]


@dataclass(frozen=True, slots=True)
class CreatedTournament:
    """A tournament just created (it runs in the background)."""

    id: str
    status: str
    entrants: tuple[CreatedEntrant, ...]
    #: The tournament's owner token (given only once, here): it cancels the tournament
    #: (the client that created it remembers it and sends it itself).
    owner_token: Optional[str] = None

    @property
    def tokens(self) -> dict[str, str]:
        """Entrant name -> token, for every remote entrant."""
        return {e.name: e.token for e in self.entrants if e.token is not None}


@dataclass(frozen=True, slots=True)
class Assignment:
    """A match a remote entrant is to play."""

    tournament_id: str
    match_id: str
    #: The seat's token in that match (None on the gRPC ``Compete`` stream, which plays
    #: the seat itself).
    token: Optional[str]
    #: The entrant's role in the match.
    role: str
    #: The other entrant's name.
    opponent: str
    #: Episodes the match lasts.
    episodes: int
    move_deadline_ms: int
    #: The pairing's number in the schedule.
    pairing: int


@dataclass(frozen=True, slots=True)
class NextMatch:
    """The answer to a remote entrant's long-poll."""

    #: The tournament's status; no match comes once it is final.
    status: str
    #: The entrant asking.
    entrant: str
    #: The match to play now; None when none came within the wait or it is over.
    match: Optional[Assignment]


@dataclass(frozen=True, slots=True)
class PairingEvent:
    """A pairing that started or finished."""

    tournament_id: str
    pairing: int
    #: The defending and the invading entrant.
    defender: str
    invader: str
    #: The match playing it (None for pairings forfeited unplayed).
    match_id: Optional[str]
    #: For a finished pairing: episodes played and their mean terminal distance
    #: (0 and None for a started one).
    episodes: int
    mean_distance: Optional[float]
    #: The role that forfeited the pairing, if one did.
    forfeited_by: Optional[str]
    #: Why the pairing failed, when a fault of the server (not of an entrant) stopped it:
    #: it counts for no one.
    error: Optional[str] = None


@dataclass(frozen=True, slots=True)
class TournamentEvent:
    """One event of :meth:`~territory_client.Client.watch_tournament`."""

    #: ``tournament`` (the tournament now: first, after every stored pairing, and last
    #: with a final status), ``match_started`` or ``match_finished``.
    kind: str
    #: For ``tournament`` events.
    tournament: Optional[Tournament] = None
    #: For ``match_started`` and ``match_finished`` events.
    pairing: Optional[PairingEvent] = None


@dataclass(frozen=True, slots=True)
class MatchPlayed:
    """One match that :meth:`~territory_client.Client.compete` played."""

    assignment: Assignment
    #: How the match ended: ``finished``, ``forfeited``, ``closed`` (cancelled), ...
    status: str
    #: Finished episodes and their mean terminal distance.
    episodes: int
    mean_distance: Optional[float]
    #: Actions the agent chose (refused ones included).
    moves: int
    #: Why some turns went wrong: a refused action, or a deadline that passed (the server
    #: played the default action), in the server's words.
    errors: tuple[str, ...]
    #: The match as it ended (score, seats with their timeouts); None if it could not be read.
    match: Optional[Match]


@dataclass(frozen=True, slots=True)
class CompeteSummary:
    """What :meth:`~territory_client.Client.compete` did for one entrant."""

    tournament_id: str
    entrant: str
    #: The tournament's final status.
    status: str
    matches: tuple[MatchPlayed, ...]
    #: The tournament at the end, with its standings (None if it could not be read).
    tournament: Optional[Tournament]

    @property
    def episodes(self) -> int:
        """Finished episodes over every match played."""
        return sum(m.episodes for m in self.matches)

    @property
    def moves(self) -> int:
        """Actions the agent chose over every match."""
        return sum(m.moves for m in self.matches)


# ----- batches -----

#: The entries of a batch reply by code (:attr:`BatchObservations.entry`): ``moved`` (the
#: match's action was played), ``reset`` (a new episode began; its action, if any, was
#: ignored), ``over`` (the match is no longer open: nothing moved).
BATCH_ENTRIES: tuple[str, ...] = ("unspecified", "moved", "reset", "over")
BATCH_MOVED, BATCH_RESET, BATCH_OVER = 1, 2, 3
#: The outcomes of a batch reply by code (:attr:`BatchObservations.outcome`); ``""`` (code
#: 0) while the episode goes on.
BATCH_OUTCOMES: tuple[str, ...] = ("", "capture", "invasion", "truncated", "abandoned")
#: What a batch keeps of each finished episode: every move, a summary (the default), nothing.
RECORD_MODES: tuple[str, ...] = ("full", "summary", "none")

_ENTRY_WORDS = np.array(BATCH_ENTRIES)
_OUTCOME_WORDS = np.array(BATCH_OUTCOMES)


@dataclass(frozen=True, slots=True)
class Batch:
    """A batch as anyone may see it: ``num_matches`` ordinary matches in which the agent
    plays the same seat (``role``) against server policies, stepped together."""

    id: str
    #: The agent's seat in every match.
    role: str
    game_name: str
    game: dict[str, Any]
    #: The matches, in column order (column i of every reply is ``match_ids[i]``).
    match_ids: tuple[str, ...]
    #: The opponent's policy id in each match.
    opponents: tuple[str, ...]
    #: ``full``, ``summary`` or ``none``.
    record: str
    #: The seed of match 0 (match i's starts draw from ``seed + i``; its opponent's
    #: moves too when :attr:`reproducible`).
    seed: int
    #: The agent's actions: action index k of a step means ``actions[k]``.
    actions: tuple[str, ...]
    #: The opponent's actions: :attr:`BatchObservations.opponent_action` indexes these.
    opponent_actions: tuple[str, ...]
    #: Matches still open.
    open_matches: int
    #: Steps played.
    steps: int
    created_at_ms: int
    #: Whether the opponents' moves draw from the seeds too (``reproducible=True`` at
    #: creation; then a reset with a seed replays them as well).
    reproducible: bool = False

    @property
    def num_matches(self) -> int:
        return len(self.match_ids)


@dataclass(frozen=True, slots=True)
class BatchMatchError:
    """Why one match of a batch did not move (its entry is ``over``)."""

    index: int
    code: str
    message: str


@dataclass(frozen=True, slots=True, eq=False)
class BatchObservations:
    """One reply of a batch, as columns: NumPy arrays whose entry i is match i.

    ``entry`` (codes of :data:`BATCH_ENTRIES`: 1 moved, 2 reset, 3 over), ``state_id``
    (the position: ``invader_cell * cells + defender_cell``, a cell ``y * width + x``),
    ``episode``, ``step``, ``reward`` (the agent's, float64; 0 unless moved),
    ``terminated`` and ``truncated`` (bool), ``outcome`` (codes of
    :data:`BATCH_OUTCOMES`: 0 while the episode goes on, 1 capture, 2 invasion, 3
    truncated), ``distance`` (the invader's distance to the territory at the end; 0
    while the episode goes on) and ``opponent_action`` (an index into the batch's
    ``opponent_actions``; 0 unless moved) are int64 unless said otherwise. ``errors``
    say why the ``over`` entries did not move.
    """

    entry: np.ndarray
    state_id: np.ndarray
    episode: np.ndarray
    step: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    outcome: np.ndarray
    distance: np.ndarray
    opponent_action: np.ndarray
    errors: tuple[BatchMatchError, ...] = ()

    def __len__(self) -> int:
        return len(self.entry)

    def entry_names(self) -> np.ndarray:
        """The entries as words (``moved``, ``reset``, ``over``)."""
        return _ENTRY_WORDS.take(self.entry, mode="clip")

    def outcome_names(self) -> np.ndarray:
        """The outcomes as words (``capture``, ``invasion``, ``truncated``; ``""`` while
        the episode goes on)."""
        return _OUTCOME_WORDS.take(self.outcome, mode="clip")

    @property
    def done(self) -> np.ndarray:
        """``terminated | truncated``: the episodes that ended with this reply (their
        matches begin the next one at the next step)."""
        return self.terminated | self.truncated


@dataclass(frozen=True, slots=True)
class CreatedBatch:
    """A new batch (``POST /v1/batches``): the batch, its token (the seat token of each
    of its matches) and every match's first observation."""

    batch: Batch
    token: str
    observations: BatchObservations
