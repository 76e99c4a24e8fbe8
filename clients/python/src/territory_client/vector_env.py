"""A Gymnasium vector environment over a server batch: :class:`TerritoryVectorEnv`.

``num_envs`` matches of one game, in which the agent plays the same seat against server
policies, stepped by one message: over gRPC the ``PlayBatch`` stream (the fast path),
over REST ``POST /v1/batches/{id}/step``. The server plays every match, resets finished
episodes itself (Gymnasium's ``NEXT_STEP`` autoreset) and sends every match's reply as
columns, which arrive here as NumPy arrays.

Addressing the server follows :mod:`territory_client.address`: ``url`` is ``host:port``
for gRPC and ``http://host:port`` for REST; without ``transport`` the url's form picks
it.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .address import DEFAULT_GRPC, DEFAULT_REST, transport_of
from .base import Client, policy_name
from .errors import TerritoryError
from .grpc_client import GrpcClient
from .rest import RestClient
from .types import (
    BATCH_MOVED,
    BATCH_OUTCOMES,
    ROLES,
    Batch,
    BatchObservations,
)

__all__ = ["TerritoryVectorEnv", "VECTOR_TRANSPORTS"]

#: The transports of a vector environment.
VECTOR_TRANSPORTS = ("grpc", "rest")

# The codes of a batch that is no longer there: a reset goes on in a new one.
_GONE = frozenset({"batch_not_found", "stream_ended", "batch_closed"})
# What the spaces are made of.
_SPEC_KEYS = ("width", "height", "territory", "invader_actions", "defender_actions")
_ENTRY_WORDS = np.array(("unspecified", "moved", "reset", "over"))
_OUTCOME_WORDS = np.array(BATCH_OUTCOMES)


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


class TerritoryVectorEnv(VectorEnv):
    """A Gymnasium ``VectorEnv``: ``num_envs`` matches of one seat against server
    policies, stepped together on the server (a batch).

    Args:
        url: the server address of ``transport``: ``host:port`` for gRPC (default
            ``127.0.0.1:50051``), ``http://host:port`` for REST.
        num_envs: the number of matches (1 to 1024).
        preset: the preset game (``paper-6x6``, ``paper-2x2``); or ``game``.
        role: the seat played here in every match: ``"invader"`` or ``"defender"``.
        opponent: the server policy in the other seat: a policy name or id, or a
            reference algorithm name (``"minimax-q"`` becomes
            ``"{preset}/{other role}/minimax-q"``); or a list of one per match. Default
            ``"random"``.
        transport: ``"grpc"`` (the ``PlayBatch`` stream; the default for a
            ``host:port`` url) or ``"rest"`` (the default for ``http(s)://``).
        seed: the seed of the batch when the first :meth:`reset` is given none (the
            server draws one when None).
        reproducible: whether the batch's opponents draw their moves from the seeds
            too. None (the default): exactly when the batch is seeded (a seed given to
            :meth:`reset`, or ``seed`` here), so that a seeded environment plays a
            reproducible opponent (such matches are never rated); ``True``: always;
            ``False``: never (a seed fixes the starts only; the opponents draw from a
            secret key per match, each match's ``draw_secret`` once it is over).
        record: what the server keeps of each finished episode: ``"full"`` (every move),
            ``"summary"`` (the server's default) or ``"none"``.
        game: a full game spec instead of a preset (then give ``preset=None``).
        client: an existing client to use instead of ``url`` (not closed by ``close``).
        engine: gRPC only: ``"h2"`` or ``"grpcio"`` (see
            :class:`~territory_client.BatchSession`).

    Spaces: ``single_observation_space`` is :class:`~territory_client.TerritoryEnv`'s (a
    ``Dict`` of ``invader``, ``defender``, ``territory`` cells ``MultiDiscrete([w, h])``,
    ``state_id`` ``Discrete(cells**2)`` and ``action_mask`` ``MultiBinary(n)``),
    ``observation_space`` its batch (arrays with a leading ``num_envs`` axis);
    ``single_action_space`` is ``Discrete(n)`` (indices into :meth:`action_names`),
    ``action_space`` ``MultiDiscrete([n] * num_envs)``.

    Episodes: ``metadata["autoreset_mode"]`` is ``NEXT_STEP``: the step after a match's
    episode ended (terminated or truncated) starts its next episode, ignores that
    match's action and returns the new episode's first observation with reward 0 and
    both flags false (``infos["entry"]`` is ``"reset"`` there). ``reset(seed=s)`` seeds
    every match of a reproducible batch: match i's starts and its opponent's moves draw
    from seed ``s + i``, so it plays exactly as a :class:`~territory_client.TerritoryEnv`
    reset with seed ``s + i`` against the same opponent, given the same actions (a seeded
    reset of a batch that is not reproducible goes on in a new, reproducible batch, unless
    ``reproducible=False``). ``reset()`` without a seed starts a new episode in every
    match (the draws go on). The batch is created at the first reset; a reset after it
    was closed elsewhere (or expired) goes on in a new batch.

    ``infos`` are arrays, one entry per match, each with its ``"_key"`` mask (Gymnasium's
    vector convention): ``entry`` (``"moved"``, ``"reset"``, or ``"over"`` for a match
    that is no longer open, e.g. closed elsewhere: nothing moved there, reward 0),
    ``episode``, ``step``, and after a step ``outcome`` and ``distance`` (masked to the
    episodes that ended) and ``opponent_action`` (an index into
    :meth:`opponent_action_names`; masked to the matches that moved); ``error`` (the
    server's code) for the ``over`` matches, when there are any. Note: Gymnasium's
    ``RecordEpisodeStatistics`` writes ``infos["episode"]`` too: give it another
    ``stats_key``.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        url: Optional[str] = None,
        num_envs: int = 8,
        preset: Optional[str] = "paper-6x6",
        role: str = "invader",
        opponent: Union[str, Sequence[str], None] = None,
        transport: Optional[str] = None,
        seed: Optional[int] = None,
        record: Optional[str] = None,
        game: Optional[Mapping[str, Any]] = None,
        *,
        client: Optional[Client] = None,
        engine: Optional[str] = None,
        reproducible: Optional[bool] = None,
    ) -> None:
        if role not in ROLES:
            raise ValueError(f"role is 'invader' or 'defender', got {role!r}")
        num_envs = int(num_envs)
        if num_envs < 1:
            raise ValueError(f"num_envs is 1 or more, got {num_envs}")
        if transport is None:
            if client is not None:
                transport = "rest" if isinstance(client, RestClient) else "grpc"
            else:
                transport = transport_of(url)
        if transport == "stream":
            transport = "grpc"
        if transport not in VECTOR_TRANSPORTS:
            raise ValueError(
                f"transport is 'grpc' (the PlayBatch stream) or 'rest', got {transport!r}"
            )
        if record is not None and record not in ("full", "summary", "none"):
            raise ValueError(f"record is 'full', 'summary' or 'none', got {record!r}")
        if opponent is None:
            opponent = "random"
        if not isinstance(opponent, str):
            opponent = [str(o) for o in opponent]
            if len(opponent) != num_envs:
                raise ValueError(
                    f"opponent is one policy or a list of one per match: {len(opponent)} "
                    f"for {num_envs} matches"
                )
        self.transport = transport
        self.role = role
        self.num_envs = num_envs
        self.render_mode = None
        self.preset = preset if game is None else None
        if client is None:
            if url is None:
                url = DEFAULT_REST if transport == "rest" else DEFAULT_GRPC
            client = RestClient(url) if transport == "rest" else GrpcClient(url)
            self._owns_client = True
        else:
            if transport == "grpc" and not isinstance(client, GrpcClient):
                raise ValueError("transport 'grpc' needs a GrpcClient")
            if transport == "rest" and not isinstance(client, RestClient):
                raise ValueError("transport 'rest' needs a RestClient")
            self._owns_client = False
        self._client: Client = client
        other = "defender" if role == "invader" else "invader"
        if isinstance(opponent, str):
            self._opponent: Union[str, list[str]] = policy_name(opponent, self.preset, other)
        else:
            self._opponent = [policy_name(o, self.preset, other) for o in opponent]
        self._seed = seed
        self._reproducible = reproducible
        self._record = record
        self._engine = engine
        self._session: Any = None
        self._opened_once = False
        try:
            self.game: dict[str, Any] = (
                dict(game) if game is not None else client.get_preset(preset).game  # type: ignore[arg-type]
            )
        except BaseException:
            if self._owns_client:
                client.close()
            raise
        missing = [k for k in _SPEC_KEYS if k not in self.game]
        if missing:
            if self._owns_client:
                client.close()
            raise ValueError(
                f"the game spec lacks {', '.join(missing)}: give the full spec (as the server "
                "returns it: get_preset(name).game, or a match's game)"
            )

        w, h = int(self.game["width"]), int(self.game["height"])
        self._actions = tuple(self.game[f"{role}_actions"])
        other = "defender" if role == "invader" else "invader"
        self._opponent_actions = tuple(self.game[f"{other}_actions"])
        n_actions = len(self._actions)
        cells = w * h
        self._cells = cells
        cell = lambda: spaces.MultiDiscrete([w, h], dtype=np.int64)  # noqa: E731
        self.single_observation_space = spaces.Dict(
            {
                "invader": cell(),
                "defender": cell(),
                "territory": cell(),
                "state_id": spaces.Discrete(cells * cells),
                "action_mask": spaces.MultiBinary(n_actions),
            }
        )
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.single_action_space = spaces.Discrete(n_actions)
        self.action_space = spaces.MultiDiscrete([n_actions] * num_envs)
        # (x, y) of the invader and of the defender for every state id:
        # invader_cell = state_id // cells, defender_cell = state_id % cells,
        # x = cell % width, y = cell // width.
        sid = np.arange(cells * cells, dtype=np.int64)
        inv, dfd = np.divmod(sid, cells)
        self._invader_xy = np.stack((inv % w, inv // w), axis=1)
        self._defender_xy = np.stack((dfd % w, dfd // w), axis=1)
        tx, ty = self.game["territory"]
        self._territory = np.tile(np.array([tx, ty], dtype=np.int64), (num_envs, 1))
        # Every action of the seat is legal in every game this server plays.
        self._mask = np.ones((num_envs, n_actions), dtype=np.int8)
        self._all = _readonly(np.ones(num_envs, dtype=bool))

    # ----- what is played -----

    @property
    def client(self) -> Client:
        """The client the environment talks to the server with."""
        return self._client

    @property
    def opponent(self) -> Union[str, tuple[str, ...]]:
        """The opponent's policy as named (``"minimax-q"`` expanded to
        ``"{preset}/{other role}/minimax-q"``), or the names of one per match."""
        return self._opponent if isinstance(self._opponent, str) else tuple(self._opponent)

    @property
    def session(self) -> Any:
        """The batch session (:class:`~territory_client.BatchSession` over gRPC,
        :class:`~territory_client.RestBatchSession` over REST); None before the first
        reset."""
        return self._session

    @property
    def batch(self) -> Optional[Batch]:
        """The batch as it was opened (None before the first reset)."""
        return None if self._session is None else self._session.batch

    @property
    def batch_id(self) -> Optional[str]:
        return None if self._session is None else self._session.batch.id

    @property
    def token(self) -> Optional[str]:
        """The batch's token (also the seat token of each of its matches)."""
        return None if self._session is None else self._session.token

    @property
    def match_ids(self) -> tuple[str, ...]:
        """The matches, in env order (empty before the first reset)."""
        return () if self._session is None else self._session.batch.match_ids

    @property
    def opponents(self) -> tuple[str, ...]:
        """The opponent's policy id in each match (empty before the first reset)."""
        return () if self._session is None else self._session.batch.opponents

    def action_names(self) -> tuple[str, ...]:
        """The seat's actions, in the order of the action space."""
        return self._actions

    def opponent_action_names(self) -> tuple[str, ...]:
        """The opponent's actions: ``infos["opponent_action"]`` indexes these."""
        return self._opponent_actions

    # ----- the batch -----

    def _reproducible_for(self, seed: Optional[int]) -> bool:
        """Whether a batch seeded with ``seed`` (None: drawn by the server) is opened
        reproducible."""
        return (seed is not None) if self._reproducible is None else self._reproducible

    def _open(self, seed: Optional[int]) -> BatchObservations:
        kwargs = dict(
            num_matches=self.num_envs,
            role=self.role,
            opponent=self._opponent,
            seed=seed,
            record=self._record,
            game=None if self.preset else self.game,
            reproducible=self._reproducible_for(seed),
        )
        if isinstance(self._client, GrpcClient):
            session = self._client.play_batch(self.preset, engine=self._engine, **kwargs)
        else:
            session = self._client.play_batch(self.preset, **kwargs)
        if tuple(session.batch.actions) != self._actions:
            session.close()
            raise TerritoryError(
                "protocol_error",
                f"the batch's actions {session.batch.actions} are not the game's "
                f"{self.role} actions {self._actions}",
            )
        self._session = session
        return session.observations

    def reset(
        self,
        *,
        seed: Optional[Union[int, Sequence[int]]] = None,
        options: Optional[dict[str, Any]] = None,
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        if self.closed:
            raise RuntimeError("the environment is closed")
        if options:
            raise ValueError(f"reset takes no options, got {options!r}")
        if seed is not None and not isinstance(seed, (int, np.integer)):
            seeds = [int(s) for s in seed]
            if seeds != [seeds[0] + i for i in range(len(seeds))] or len(seeds) != self.num_envs:
                raise ValueError(
                    "the server seeds match i with seed + i: give one seed, or the list "
                    "[s, s + 1, ...] of one per match"
                )
            seed = seeds[0]
        if seed is not None:
            seed = int(seed)
        super().reset(seed=seed)
        if self._session is not None and not self._session.is_open:
            # The stream ended (a created batch closes with it): go on in a new batch.
            self._session.leave()
            self._session = None
        if (
            self._session is not None
            and seed is not None
            and self._session.batch.reproducible != self._reproducible_for(seed)
        ):
            # A seed reproduces the opponents' moves only in a batch created reproducible
            # (the server fixes that at creation): go on in a new batch.
            session, self._session = self._session, None
            try:
                session.close()
            except TerritoryError:
                pass  # already over, or the stream is gone
            finally:
                session.leave()
        o = None
        if self._session is not None:
            try:
                o = self._session.reset(seed)
            except TerritoryError as e:
                if e.code not in _GONE:
                    raise
                # The batch was closed elsewhere (or expired): go on in a new one.
                self._session.leave()
                self._session = None
        if o is None:
            first = not self._opened_once
            o = self._open(seed if seed is not None or not first else self._seed)
            self._opened_once = True
        self._check(o)
        return self._obs(o), self._reset_infos(o)

    def step(
        self, actions: Any
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._session is None:
            raise RuntimeError("call reset() first")
        o = self._session.step(actions)
        self._check(o)
        return self._obs(o), o.reward, o.terminated, o.truncated, self._step_infos(o)

    def _check(self, o: BatchObservations) -> None:
        if len(o.entry) != self.num_envs:
            raise TerritoryError(
                "protocol_error",
                f"the server answered {len(o.entry)} matches for {self.num_envs}",
                transport=self.transport,
            )

    def _obs(self, o: BatchObservations) -> dict[str, np.ndarray]:
        sid = o.state_id
        return {
            "invader": self._invader_xy.take(sid, axis=0, mode="clip"),
            "defender": self._defender_xy.take(sid, axis=0, mode="clip"),
            "territory": self._territory.copy(),
            "state_id": sid,
            "action_mask": self._mask.copy(),
        }

    def _reset_infos(self, o: BatchObservations) -> dict[str, Any]:
        all_ = self._all
        infos = {
            "entry": _ENTRY_WORDS.take(o.entry, mode="clip"),
            "_entry": all_,
            "episode": o.episode,
            "_episode": all_,
            "step": o.step,
            "_step": all_,
        }
        if o.errors:
            self._errors(o, infos)
        return infos

    def _step_infos(self, o: BatchObservations) -> dict[str, Any]:
        all_ = self._all
        done = o.terminated | o.truncated
        infos = {
            "entry": _ENTRY_WORDS.take(o.entry, mode="clip"),
            "_entry": all_,
            "episode": o.episode,
            "_episode": all_,
            "step": o.step,
            "_step": all_,
            "outcome": _OUTCOME_WORDS.take(o.outcome, mode="clip"),
            "_outcome": done,
            "distance": o.distance,
            "_distance": done,
            "opponent_action": o.opponent_action,
            "_opponent_action": o.entry == BATCH_MOVED,
        }
        if o.errors:
            self._errors(o, infos)
        return infos

    def _errors(self, o: BatchObservations, infos: dict[str, Any]) -> None:
        codes = np.full(self.num_envs, "", dtype=object)
        mask = np.zeros(self.num_envs, dtype=bool)
        for e in o.errors:
            if 0 <= e.index < self.num_envs:
                codes[e.index] = e.code
                mask[e.index] = True
        infos["error"], infos["_error"] = codes, mask

    def close_extras(self, **kwargs: Any) -> None:
        """Closes the batch on the server, and the client when the environment made it."""
        session, self._session = self._session, None
        try:
            if session is not None:
                try:
                    session.close()
                except TerritoryError:
                    pass  # already over, or the stream is gone (a created batch closes with it)
                finally:
                    session.leave()
        finally:
            if self._owns_client:
                self._client.close()

    def __enter__(self) -> "TerritoryVectorEnv":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (
            f"TerritoryVectorEnv(num_envs={self.num_envs}, role={self.role!r}, "
            f"transport={self.transport!r}, batch={self.batch_id!r})"
        )
