"""Environments over a live server match: PettingZoo's :class:`TerritoryParallelEnv` and
Gymnasium's :class:`TerritoryEnv`.

Both play real matches on a territory server: every ``step`` is one move on the server,
``reset`` starts the next episode of the match (or opens a new match, see below), and the
opponent of a single seat is a server policy. The server is the authority on the rules,
the rewards and the random draws.

Addressing the server (the rule of :mod:`territory_client.address`): ``url`` is the
address of the transport, ``host:port`` for gRPC and ``http://host:port`` for REST.

- ``transport="grpc"`` (the default for a ``host:port`` url): steps and resets go over
  the ``Play`` stream (the fast path), creating and closing matches over unary gRPC calls.
- ``transport="grpc-unary"``: the same address, every move a unary ``Step`` call.
- ``transport="rest"`` (the default for an ``http://`` or ``https://`` url).

Without ``transport`` the url's form picks it; with one, either form of the address is
read for that transport (``http://host:port`` as the gRPC ``host:port``, ``host:port`` as
``http://host:port``).

Seeding: ``reset(seed=s)`` opens a new match with server seed ``s`` (closing the one
before), created ``reproducible``: the episodes' starts and the policy seat's moves both
draw from that seed, so the same seed and the same actions give the same trajectory. A
seeded environment thus plays a reproducible opponent, and such a match is never rated.
``reset()`` without a seed starts the next episode of the current match, whose draws
continue from where they were (and opens a match with a server-drawn seed when there is
none yet). ``options={"new_match": True}`` opens a new match without fixing the seed. A
match opened without a seed is not reproducible: the opponent's moves draw from a secret
key of the match (revealed as its ``draw_secret`` once it is over). The environments'
``reproducible`` argument overrides this: ``True`` makes every match they open
reproducible (from its seed, drawn by the server when not given), ``False`` none (a seed
then fixes the starts only).
"""

from __future__ import annotations

import functools
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Mapping, Optional, Sequence, Union

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .address import DEFAULT_GRPC, DEFAULT_REST, transport_of
from .base import Client, policy_name
from .errors import TerritoryError
from .grpc_client import GrpcClient, PlaySession
from .rest import RestClient
from .types import ROLES, Observation, StepResult

__all__ = ["ENV_ID", "TerritoryParallelEnv", "TerritoryEnv", "TRANSPORTS", "render_text"]

#: The transports an environment can use.
TRANSPORTS = ("grpc", "grpc-unary", "rest")

ActionArg = Union[int, np.integer, str]


def _other(role: str) -> str:
    return "defender" if role == "invader" else "invader"


def render_text(game: Mapping[str, Any], invader: Sequence[int], defender: Sequence[int]) -> str:
    """The grid as text: ``I`` invader, ``D`` defender, ``T`` territory, ``*`` the
    invader on the territory, ``X`` both players on one cell, ``.`` an empty cell."""
    w, h = int(game["width"]), int(game["height"])
    t = tuple(game["territory"])
    inv, dfd = tuple(invader), tuple(defender)
    rows = []
    for y in range(h):
        row = []
        for x in range(w):
            c = (x, y)
            if c == inv and c == dfd:
                row.append("X")
            elif c == inv:
                row.append("*" if c == t else "I")
            elif c == dfd:
                row.append("D")
            elif c == t:
                row.append("T")
            else:
                row.append(".")
        rows.append(" ".join(row))
    return "\n".join(rows)


class _Driver:
    """One live match and the seats this process plays in it, over one transport."""

    def __init__(
        self,
        url: Optional[str],
        *,
        preset: Optional[str],
        game: Optional[Mapping[str, Any]],
        seats: Sequence[str],
        opponent: Optional[str],
        transport: Optional[str],
        move_deadline_ms: Optional[int],
        client: Optional[Client],
        reproducible: Optional[bool] = None,
    ) -> None:
        if transport is None:
            if client is not None:
                transport = "rest" if isinstance(client, RestClient) else "grpc"
            else:
                transport = transport_of(url)
        if transport == "stream":
            transport = "grpc"
        if transport not in TRANSPORTS:
            raise ValueError(f"transport is one of {', '.join(TRANSPORTS)}, got {transport!r}")
        seats = tuple(seats)
        if not seats or len(set(seats)) != len(seats) or any(s not in ROLES for s in seats):
            raise ValueError(f"seats are 'invader' and/or 'defender', got {seats!r}")
        if len(seats) == 2 and opponent is not None:
            raise ValueError("both seats are played here: there is no opponent to name")
        self.transport = transport
        self.seats = tuple(r for r in ROLES if r in seats)
        self.preset = preset if game is None else None
        if client is None:
            if url is None:
                url = DEFAULT_REST if transport == "rest" else DEFAULT_GRPC
            client = RestClient(url) if transport == "rest" else GrpcClient(url)
            self._owns_client = True
        else:
            if transport != "rest" and not isinstance(client, GrpcClient):
                raise ValueError(f"transport {transport!r} needs a GrpcClient")
            self._owns_client = False
        self.client = client
        self.game: dict[str, Any] = (
            dict(game) if game is not None else client.get_preset(preset).game
        )  # type: ignore[arg-type]
        self.opponent: Optional[str] = None
        if len(self.seats) == 1:
            other = _other(self.seats[0])
            self.opponent = policy_name(opponent or "random", self.preset, other)
        self.move_deadline_ms = move_deadline_ms
        #: Whether the matches opened are reproducible: None for "when seeded".
        self.reproducible = reproducible
        self.match_id: Optional[str] = None
        self.tokens: dict[str, str] = {}
        self.sessions: dict[str, PlaySession] = {}
        self._pool: Optional[ThreadPoolExecutor] = None
        #: The last observation of each seat.
        self.observations: dict[str, Observation] = {}

    # ----- the match -----

    def open(self, seed: Optional[int]) -> dict[str, Observation]:
        self.close_match()
        kwargs: dict[str, Any] = {
            r: ("remote" if r in self.seats else self.opponent) for r in ROLES
        }
        created = self.client.create_match(
            self.preset,
            game=None if self.preset else self.game,
            seed=seed,
            move_deadline_ms=self.move_deadline_ms,
            reproducible=(seed is not None) if self.reproducible is None else self.reproducible,
            **kwargs,
        )
        self.match_id = created.id
        self.tokens = dict(created.tokens)
        if self.transport == "grpc":
            assert isinstance(self.client, GrpcClient)
            self.sessions = {r: self.client.play(created.id, self.tokens[r]) for r in self.seats}
            self.observations = {r: s.observation for r, s in self.sessions.items()}
        else:
            self.observations = {r: created.observations[r] for r in self.seats}
        return self.observations

    def reset(self, seed: Optional[int], new_match: bool = False) -> dict[str, Observation]:
        if seed is not None or new_match or self.match_id is None:
            return self.open(seed)
        try:
            if self.sessions:
                # The first reset starts the episode; the others (no move yet) change nothing.
                self.observations = {r: self.sessions[r].reset() for r in self.seats}
            else:
                assert self.match_id is not None
                self.observations = {
                    r: self.client.reset(self.match_id, self.tokens[r]) for r in self.seats
                }
        except TerritoryError as e:
            if e.code not in ("match_over", "match_not_found", "stream_ended"):
                raise
            # The match expired or was closed: go on in a new one.
            return self.open(None)
        return self.observations

    def step(self, actions: Mapping[str, str]) -> dict[str, StepResult]:
        seats = self.seats
        if len(seats) == 1:
            r = seats[0]
            if self.sessions:
                result = self.sessions[r].act(actions[r])
            else:
                assert self.match_id is not None
                result = self.client.step(self.match_id, self.tokens[r], actions[r])
            self.observations = {r: result.observation}
            return {r: result}
        if self.sessions:
            for r in seats:
                self.sessions[r].submit(actions[r])
            results = {r: self.sessions[r].receive() for r in seats}
        else:
            # Both seats must be in before the move resolves: one on a worker thread.
            if self._pool is None:
                self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="territory-seat")
            assert self.match_id is not None
            mid, first, second = self.match_id, seats[0], seats[1]
            later = self._pool.submit(self.client.step, mid, self.tokens[second], actions[second])
            try:
                results = {first: self.client.step(mid, self.tokens[first], actions[first])}
            finally:
                results_second = later.result()
            results[second] = results_second
        self.observations = {r: res.observation for r, res in results.items()}
        return results

    def close_match(self) -> None:
        if self.match_id is None:
            return
        try:
            if self.sessions:
                first, *rest = self.seats
                self.sessions[first].close()
                for r in rest:
                    self.sessions[r].leave()
            else:
                self.client.close_match(self.match_id, self.tokens[self.seats[0]])
        except TerritoryError:
            pass  # already over (expired, forfeited)
        self.match_id, self.tokens, self.sessions = None, {}, {}

    def close(self) -> None:
        self.close_match()
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None
        if self._owns_client:
            self.client.close()


class _Spaces:
    """The spaces and the observation dicts of one game."""

    def __init__(self, game: Mapping[str, Any]) -> None:
        w, h = int(game["width"]), int(game["height"])
        self.actions = {r: tuple(game[f"{r}_actions"]) for r in ROLES}
        self.cells = w * h
        self.observation = {r: self._observation_space(w, h, len(self.actions[r])) for r in ROLES}
        self.action = {r: spaces.Discrete(len(self.actions[r])) for r in ROLES}

    def _observation_space(self, w: int, h: int, n: int) -> spaces.Dict:
        cell = lambda: spaces.MultiDiscrete([w, h], dtype=np.int64)  # noqa: E731
        return spaces.Dict(
            {
                "invader": cell(),
                "defender": cell(),
                "territory": cell(),
                "state_id": spaces.Discrete(self.cells * self.cells),
                "action_mask": spaces.MultiBinary(n),
            }
        )

    def obs(self, o: Observation, role: str) -> dict[str, Any]:
        legal = o.legal_actions
        return {
            "invader": np.array(o.invader, dtype=np.int64),
            "defender": np.array(o.defender, dtype=np.int64),
            "territory": np.array(o.territory, dtype=np.int64),
            "state_id": np.int64(o.state_id),
            "action_mask": np.array([a in legal for a in self.actions[role]], dtype=np.int8),
        }

    def action_name(self, role: str, action: ActionArg) -> str:
        names = self.actions[role]
        if isinstance(action, str):
            if action not in names:
                raise ValueError(f"the {role}'s actions are {', '.join(names)}, got {action!r}")
            return action
        k = int(action)
        if not 0 <= k < len(names):
            raise ValueError(
                f"the {role}'s action is 0 to {len(names) - 1} ({', '.join(names)}), got {action!r}"
            )
        return names[k]


def _info(o: Observation, result: Optional[StepResult]) -> dict[str, Any]:
    info: dict[str, Any] = {"episode": o.episode, "step": o.step}
    if result is not None:
        info["actions"] = {"invader": result.actions.invader, "defender": result.actions.defender}
        info["outcome"] = result.outcome.kind if result.outcome else None
        info["distance"] = result.outcome.distance if result.outcome else None
        info["timeouts"] = list(result.timeouts)
    return info


class TerritoryParallelEnv(ParallelEnv):
    """A PettingZoo ``ParallelEnv`` over a live server match.

    Args:
        url: the server address of ``transport`` (see the module's documentation):
            ``host:port`` for gRPC, ``http://host:port`` for REST.
        preset: the preset game (``paper-6x6``, ``paper-2x2``).
        seats: the seats this process plays: ``("invader", "defender")`` (both: the
            default), ``("invader",)`` or ``("defender",)``.
        opponent: the server policy of the other seat when one seat is played here: a
            policy name or id, or a reference algorithm name (``"minimax-q"`` becomes
            ``"{preset}/{other role}/minimax-q"``); default ``"random"``.
        transport: ``"grpc"`` (the ``Play`` stream), ``"grpc-unary"`` or ``"rest"``;
            by default the url's form picks ``"rest"`` (``http(s)://``) or ``"grpc"``.
        render_mode: ``"ansi"`` (``render()`` returns the grid as text), ``"human"``
            (prints it) or None.
        game: a full game spec instead of a preset (then give ``preset=None``).
        move_deadline_ms: the match's per-move deadline (the server's default when None).
        client: an existing client to use instead of ``url`` (not closed by ``close``).
        reproducible: whether the matches opened draw the opponent's moves from their
            seed. None (the default): exactly when ``reset`` is given a seed, so that a
            seeded environment plays a reproducible opponent (such a match is never
            rated); ``True``: every match; ``False``: none (a seed fixes the starts only).

    ``reset(seed=s)`` opens a new match with seed ``s``: with the same actions it plays
    the same trajectory, episode after episode (see the module's documentation).

    ``agents`` are the seats played here. Observations are dicts: both players' cells
    ``[x, y]``, the territory, the dense ``state_id`` of the position, and
    ``action_mask`` (1 for each of the seat's actions that is legal now). An action is
    an index into the seat's actions in the game's order (``action_names(agent)``), or
    an action name. Rewards are the server's: zero until the end, then ``+10`` / ``-10``
    for an invasion and ``-distance`` / ``+distance`` for a capture (invader / defender).
    A capture or an invasion terminates every agent; the game's ``max_steps`` truncates.
    """

    metadata = {
        "render_modes": ["ansi", "human"],
        "render_fps": 4,
        "name": "territory_v0",
        "is_parallelizable": True,
    }

    def __init__(
        self,
        url: Optional[str] = None,
        preset: Optional[str] = "paper-6x6",
        seats: Sequence[str] = ("invader", "defender"),
        opponent: Optional[str] = None,
        transport: Optional[str] = None,
        *,
        render_mode: Optional[str] = None,
        game: Optional[Mapping[str, Any]] = None,
        move_deadline_ms: Optional[int] = None,
        client: Optional[Client] = None,
        reproducible: Optional[bool] = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode is 'ansi', 'human' or None, got {render_mode!r}")
        if isinstance(seats, str):
            seats = (seats,)
        self._driver = _Driver(
            url,
            preset=preset,
            game=game,
            seats=seats,
            opponent=opponent,
            transport=transport,
            move_deadline_ms=move_deadline_ms,
            client=client,
            reproducible=reproducible,
        )
        self.render_mode = render_mode
        self.game = self._driver.game
        self._spaces = _Spaces(self.game)
        self.possible_agents = list(self._driver.seats)
        self.agents: list[str] = []
        self._last: Optional[Observation] = None
        self._last_result: Optional[StepResult] = None

    # ----- spaces -----

    @functools.lru_cache(maxsize=None)  # noqa: B019 - one space object per agent, as PettingZoo asks
    def observation_space(self, agent: str) -> spaces.Dict:
        return self._spaces.observation[agent]

    @functools.lru_cache(maxsize=None)  # noqa: B019
    def action_space(self, agent: str) -> spaces.Discrete:
        return self._spaces.action[agent]

    def action_names(self, agent: str) -> tuple[str, ...]:
        """The seat's actions, in the order of its action space."""
        return self._spaces.actions[agent]

    # ----- the match -----

    @property
    def match_id(self) -> Optional[str]:
        """The id of the live match (None before the first reset)."""
        return self._driver.match_id

    @property
    def opponent(self) -> Optional[str]:
        """The server policy in the other seat (None when both seats are played here)."""
        return self._driver.opponent

    @property
    def client(self) -> Client:
        """The client the environment talks to the server with."""
        return self._driver.client

    def reset(
        self, seed: Optional[int] = None, options: Optional[dict] = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        new_match = bool((options or {}).get("new_match", False))
        observations = self._driver.reset(seed, new_match)
        self.agents = list(self.possible_agents)
        self._last = next(iter(observations.values()))
        self._last_result = None
        obs = {r: self._spaces.obs(o, r) for r, o in observations.items()}
        infos = {r: _info(o, None) for r, o in observations.items()}
        return obs, infos

    def step(self, actions: Mapping[str, ActionArg]):
        if not self.agents:
            raise RuntimeError("the episode is over (or not started): call reset()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {', '.join(missing)}: every agent acts in every move")
        names = {r: self._spaces.action_name(r, actions[r]) for r in self.agents}
        results = self._driver.step(names)
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for r, res in results.items():
            obs[r] = self._spaces.obs(res.observation, r)
            rewards[r] = float(res.reward)
            kind = res.outcome.kind if res.outcome else None
            # A match that is no longer open (a seat forfeited by missing deadlines)
            # truncates the episode: the next reset goes on in a new match.
            over = res.match_status != "open"
            terms[r] = res.done and kind != "truncated"
            truncs[r] = (res.done and kind == "truncated") or (over and not res.done)
            infos[r] = _info(res.observation, res)
            if over:
                infos[r]["match_status"] = res.match_status
        first = next(iter(results.values()))
        self._last, self._last_result = first.observation, first
        if first.done or first.match_status != "open":
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terms, truncs, infos

    def render(self) -> Optional[str]:
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() without a render_mode: pass render_mode='ansi' or 'human'"
            )
            return None
        text = self._text()
        if self.render_mode == "human":
            print(text)
            return None
        return text

    def _text(self) -> str:
        if self._last is None:
            return "(no episode yet: call reset())"
        o = self._last
        head = f"episode {o.episode}, step {o.step}"
        res = self._last_result
        if res is not None:
            head += f" (invader {res.actions.invader}, defender {res.actions.defender})"
            if res.outcome is not None:
                head += f": {res.outcome.kind} at distance {res.outcome.distance}"
        return head + "\n" + render_text(self.game, o.invader, o.defender)

    def state(self) -> np.ndarray:
        """The global state: the invader's cell, the defender's cell and the territory."""
        if self._last is None:
            raise RuntimeError("call reset() first")
        o = self._last
        return np.array([*o.invader, *o.defender, *o.territory], dtype=np.int64)

    def close(self) -> None:
        """Closes the match on the server, and the client when the environment made it."""
        self._driver.close()
        self.agents = []


class TerritoryEnv(gymnasium.Env):
    """A Gymnasium environment: one seat against a server policy.

    ``TerritoryEnv(url, preset="paper-6x6", role="invader", opponent="minimax-q")``;
    the other arguments, the observations, actions, rewards and seeding are those of
    :class:`TerritoryParallelEnv` for its one agent. ``terminated`` is a capture or an
    invasion, ``truncated`` the game's ``max_steps``. ``reset(seed=s)`` opens a
    reproducible match with seed ``s`` (the opponent's moves drawn from it too, never
    rated), so the same seed and actions give the same trajectory; ``reproducible``
    overrides that as for :class:`TerritoryParallelEnv`.
    """

    metadata = {"render_modes": ["ansi", "human"], "render_fps": 4}

    def __init__(
        self,
        url: Optional[str] = None,
        preset: Optional[str] = "paper-6x6",
        role: str = "invader",
        opponent: Optional[str] = None,
        transport: Optional[str] = None,
        *,
        render_mode: Optional[str] = None,
        game: Optional[Mapping[str, Any]] = None,
        move_deadline_ms: Optional[int] = None,
        client: Optional[Client] = None,
        reproducible: Optional[bool] = None,
    ) -> None:
        if role not in ROLES:
            raise ValueError(f"role is 'invader' or 'defender', got {role!r}")
        self._env = TerritoryParallelEnv(
            url,
            preset,
            seats=(role,),
            opponent=opponent,
            transport=transport,
            render_mode=None if render_mode is None else "ansi",
            game=game,
            move_deadline_ms=move_deadline_ms,
            client=client,
            reproducible=reproducible,
        )
        self.role = role
        self.render_mode = render_mode
        self.observation_space = self._env.observation_space(role)
        self.action_space = self._env.action_space(role)

    @property
    def match_id(self) -> Optional[str]:
        """The id of the live match (None before the first reset)."""
        return self._env.match_id

    @property
    def opponent(self) -> Optional[str]:
        """The server policy in the other seat."""
        return self._env.opponent

    @property
    def game(self) -> dict[str, Any]:
        """The game spec."""
        return self._env.game

    @property
    def client(self) -> Client:
        """The client the environment talks to the server with."""
        return self._env.client

    def action_names(self) -> tuple[str, ...]:
        """The seat's actions, in the order of the action space."""
        return self._env.action_names(self.role)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        obs, infos = self._env.reset(seed=seed, options=options)
        return obs[self.role], infos[self.role]

    def step(self, action: ActionArg):
        obs, rewards, terms, truncs, infos = self._env.step({self.role: action})
        r = self.role
        if self.render_mode == "human":
            self.render()
        return obs[r], rewards[r], terms[r], truncs[r], infos[r]

    def render(self) -> Optional[str]:
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() without a render_mode: pass render_mode='ansi' or 'human'"
            )
            return None
        text = self._env._text()
        if self.render_mode == "human":
            print(text)
            return None
        return text

    def close(self) -> None:
        self._env.close()


#: The Gymnasium id of :class:`TerritoryEnv`:
#: ``gymnasium.make("territory_client.env:territory/Territory-v0", url=...)``.
ENV_ID = "territory/Territory-v0"
if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="territory_client.env:TerritoryEnv")
