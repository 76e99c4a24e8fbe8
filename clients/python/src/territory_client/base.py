"""What both clients share: the method set, argument handling, and training helpers."""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from typing import Any, Iterator, Mapping, Optional, Union

from .errors import TerritoryError
from .types import (
    CreatedMatch,
    Learner,
    Match,
    Observation,
    Policy,
    PolicyDocument,
    Preset,
    Replay,
    Solution,
    StepResult,
    Training,
)

__all__ = ["Client", "REFERENCE_ALGORITHMS", "REMOTE", "policy_name"]

#: The algorithms of the server's reference policies (``{preset}/{role}/{algorithm}``).
REFERENCE_ALGORITHMS = frozenset({"nash", "random", "minimax-q", "wolf-phc", "q-learning"})

#: The seat value that means "a remote agent plays this seat" (it gets a token).
REMOTE = "remote"

LearnerArg = Union[str, Learner, Mapping[str, Any]]


def policy_name(policy: str, preset: Optional[str], role: str) -> str:
    """The full name of a policy argument: a short reference name (``"minimax-q"``) with
    a preset becomes ``"{preset}/{role}/minimax-q"``; anything else is kept as it is."""
    if preset and policy in REFERENCE_ALGORITHMS:
        return f"{preset}/{role}/{policy}"
    return policy


class Client(ABC):
    """The methods of :class:`~territory_client.RestClient` and
    :class:`~territory_client.GrpcClient`: the same names, arguments, results and
    errors (:class:`~territory_client.TerritoryError`) over either transport.

    A seat argument of :meth:`create_match` is ``"remote"`` (a remote agent: the reply
    holds its token) or a server policy by id or name; a short reference name such as
    ``"minimax-q"`` is expanded to ``"{preset}/{role}/minimax-q"``.
    """

    transport: str = ""

    # ----- games -----

    @abstractmethod
    def list_presets(self) -> list[Preset]:
        """Every preset game."""

    @abstractmethod
    def get_preset(self, name: str) -> Preset:
        """One preset (``unknown_preset`` when there is none)."""

    @abstractmethod
    def solution(
        self, preset: Optional[str] = None, *, game: Optional[Mapping[str, Any]] = None
    ) -> Solution:
        """The exact Nash solution of a preset, or of a full game spec given as ``game``."""

    # ----- matches -----

    @abstractmethod
    def create_match(
        self,
        preset: Optional[str] = "paper-6x6",
        *,
        invader: str = REMOTE,
        defender: str = REMOTE,
        seed: Optional[int] = None,
        move_deadline_ms: Optional[int] = None,
        game: Optional[Mapping[str, Any]] = None,
    ) -> CreatedMatch:
        """Opens a match of a preset (or of a full spec ``game``, with ``preset=None``).

        ``seed`` fixes the server's draws (random starts and the policy seats' actions):
        the same seed and the same actions give the same match.
        """

    @abstractmethod
    def step(
        self, match_id: str, token: str, action: str, *, expected_step: Optional[int] = None
    ) -> StepResult:
        """Plays the seat's action (``up``, ``down``, ``left``, ``right`` or ``stay``).
        With a remote opponent it returns when both actions are in (or at the deadline).
        ``expected_step``: the step of the observation the action answers (refused as
        ``stale_step`` when the match has moved on)."""

    @abstractmethod
    def reset(self, match_id: str, token: str) -> Observation:
        """Starts the next episode; returns the seat's first observation of it."""

    @abstractmethod
    def get_match(self, match_id: str) -> Match:
        """A match, open or over."""

    @abstractmethod
    def list_matches(self, limit: Optional[int] = None) -> list[Match]:
        """Recent matches, open ones first (``limit``: 1 to 1000, default 100)."""

    @abstractmethod
    def replay(self, match_id: str) -> Replay:
        """Every episode of a match with its joint moves."""

    @abstractmethod
    def close_match(self, match_id: str, token: str) -> Match:
        """Closes a match (any of its seat tokens)."""

    # ----- policies -----

    @abstractmethod
    def list_policies(self) -> list[Policy]:
        """Every policy the server can seat."""

    @abstractmethod
    def get_policy(self, policy: str) -> PolicyDocument:
        """A policy by id or name, with its full document."""

    @abstractmethod
    def upload_policy(
        self, name: str, document: Mapping[str, Any], *, admin_token: Optional[str] = None
    ) -> Policy:
        """Stores a policy document under a new name."""

    # ----- trainings -----

    @abstractmethod
    def start_training(
        self,
        preset: Optional[str] = "paper-2x2",
        *,
        defender: LearnerArg,
        invader: LearnerArg,
        iterations: int,
        seed: int = 0,
        eval_every: Optional[int] = None,
        eval_episodes: Optional[int] = None,
        game: Optional[Mapping[str, Any]] = None,
        admin_token: Optional[str] = None,
    ) -> Training:
        """Queues a training job: a defender and an invader learner (an algorithm name,
        a :class:`~territory_client.Learner` or ``{"algorithm": ..., "params": {...}}``)
        learning against each other on the server."""

    @abstractmethod
    def get_training(self, training_id: str) -> Training:
        """A training job."""

    @abstractmethod
    def list_trainings(self) -> list[Training]:
        """Every training job, oldest first."""

    @abstractmethod
    def watch_training(self, training_id: str) -> Iterator[Training]:
        """Follows a job: yields it now, then after every progress update; the last one
        yielded is finished, failed or interrupted (REST: Server-Sent Events; gRPC:
        ``WatchTraining``)."""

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

    # ----- lifetime -----

    @abstractmethod
    def close(self) -> None:
        """Closes the client's connections (not any match)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
