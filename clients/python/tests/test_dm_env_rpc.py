"""DeepMind's dm_env_rpc against the server: the protocol's own compliance tests, and the
stock ``dm_env_adaptor`` playing whole episodes (against a server policy, and two of them
against each other in one world), checked against the match's replay over REST."""

from __future__ import annotations

import json
import random
import threading
import urllib.request

import grpc
import numpy as np
import pytest
from dm_env import StepType
from dm_env_rpc.v1 import compliance, dm_env_adaptor, dm_env_rpc_pb2, error, tensor_utils
from dm_env_rpc.v1 import connection as dm_connection

#: The seats' actions in the order of the action's values (paper-6x6).
ACTIONS = ["up", "down", "left", "right"]


def connect(server) -> dm_connection.Connection:
    return dm_connection.Connection(grpc.insecure_channel(server.grpc_target))


def pack(settings: dict) -> dict:
    return {k: tensor_utils.pack_tensor(v) for k, v in settings.items()}


def create_world(conn, **settings) -> str:
    return conn.send(dm_env_rpc_pb2.CreateWorldRequest(settings=pack(settings))).world_name


def get_json(server, path: str):
    with urllib.request.urlopen(server.http_url + path, timeout=30) as r:
        return json.loads(r.read())


def match_with_seed(server, seed: int) -> dict:
    found = [m for m in get_json(server, "/v1/matches?limit=500")["matches"] if m["seed"] == seed]
    assert len(found) == 1, found
    return found[0]


def fresh_seed() -> int:
    return random.SystemRandom().randrange(1, 1 << 40)


class _World:
    """A connection and a world it created (paper-6x6, the agent as invader against the
    reference Minimax-Q defender), for each test; destroyed afterwards."""

    join_first = False

    @pytest.fixture(autouse=True)
    def _world(self, server):
        self._conn = connect(server)
        self._world_name = create_world(self._conn, seed=fresh_seed())
        self._specs = None
        if self.join_first:
            self._specs = self._conn.send(
                dm_env_rpc_pb2.JoinWorldRequest(world_name=self._world_name)
            ).specs
        yield
        self._conn.send(dm_env_rpc_pb2.LeaveWorldRequest())
        self._conn.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=self._world_name))
        self._conn.close()

    @property
    def connection(self):
        return self._conn

    @property
    def world_name(self):
        return self._world_name


class TestCreateDestroyWorld(_World, compliance.CreateDestroyWorld):
    @property
    def required_world_settings(self):
        return {}

    @property
    def invalid_world_settings(self):
        return {
            "board": tensor_utils.pack_tensor("chess"),
            "preset": tensor_utils.pack_tensor("paper-9x9"),
            "game": tensor_utils.pack_tensor("{not json"),
            "opponent": tensor_utils.pack_tensor("nobody/at/all"),
            "seed": tensor_utils.pack_tensor(-1),
            "move_deadline_ms": tensor_utils.pack_tensor(0),
        }

    @property
    def has_multiple_world_support(self):
        return True


class TestJoinLeaveWorld(_World, compliance.JoinLeaveWorld):
    @property
    def invalid_join_settings(self):
        return {
            "role": tensor_utils.pack_tensor("referee"),
            "colour": tensor_utils.pack_tensor("red"),
        }


class TestStep(_World, compliance.Step):
    join_first = True

    @property
    def specs(self):
        return self._specs


class TestReset(_World, compliance.Reset):
    def join_world(self):
        return self._conn.send(
            dm_env_rpc_pb2.JoinWorldRequest(world_name=self._world_name)
        ).specs


class TestResetWorld(_World, compliance.ResetWorld):
    pass


def test_the_stock_adaptor_plays_episodes_against_a_server_policy(server):
    seed = fresh_seed()
    conn = connect(server)
    env, world = dm_env_adaptor.create_and_join_world(conn, {"seed": seed}, {})
    rng = np.random.default_rng(seed)
    episodes = []  # per episode: the actions sent, the last reward and discount
    actions: list[str] = []
    step = env.reset()
    assert step.step_type == StepType.FIRST
    assert set(step.observation) == {
        "invader", "defender", "territory", "state_id", "legal_actions"
    }
    assert env.action_spec()["action"].num_values == 4
    while len(episodes) < 3:
        a = int(rng.integers(4))
        step = env.step({"action": np.int32(a)})
        actions.append(ACTIONS[a])
        if step.step_type == StepType.LAST:
            episodes.append((actions, float(step.reward), float(step.discount)))
            actions = []
            step = env.step({})
            assert step.step_type == StepType.FIRST
    env.close()
    conn.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=world))
    conn.close()

    m = match_with_seed(server, seed)
    assert world not in json.dumps(m)
    assert m["status"] == "closed"
    assert m["seats"]["defender"]["policy"] == "paper-6x6/defender/minimax-q"
    replay = get_json(server, f"/v1/matches/{m['id']}/replay")["episodes"]
    finished = [e for e in replay if e["outcome"] in ("capture", "invasion", "truncated")]
    assert len(finished) == 3
    for (sent, reward, discount), e in zip(episodes, finished):
        assert [mv["invader"] for mv in e["moves"]] == sent
        if e["outcome"] == "capture":
            assert (reward, discount) == (-e["distance"], 0.0)
        elif e["outcome"] == "invasion":
            assert (reward, discount) == (10.0, 0.0)
        else:
            assert discount == 1.0


def _agent(server, world, role, episodes, out, errors):
    try:
        conn = connect(server)
        env = dm_env_adaptor.join_world(conn, world, {"role": role})
        rng = np.random.default_rng(hash(role) & 0xFFFF)
        record, actions = [], []
        step = env.step({})
        assert step.step_type == StepType.FIRST
        while len(record) < episodes:
            a = int(rng.integers(4))
            step = env.step({"action": np.int32(a)})
            actions.append(ACTIONS[a])
            if step.step_type == StepType.LAST:
                record.append((actions, float(step.reward)))
                actions = []
                env.step({})
        env.close()
        conn.close()
        out[role] = record
    except Exception as e:  # noqa: BLE001 - handed to the test's thread
        errors.append(e)


def test_two_stock_adaptors_play_each_other_in_one_world(server):
    seed = fresh_seed()
    conn = connect(server)
    world = create_world(conn, opponent="remote", seed=seed, move_deadline_ms=60_000)
    out: dict = {}
    errors: list = []
    threads = [
        threading.Thread(target=_agent, args=(server, world, role, 2, out, errors))
        for role in ("invader", "defender")
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors, errors
    conn.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=world))
    conn.close()

    m = match_with_seed(server, seed)
    assert m["seats"]["invader"]["kind"] == "remote"
    assert m["seats"]["defender"]["kind"] == "remote"
    assert m["seats"]["invader"]["timeouts"] == 0 and m["seats"]["defender"]["timeouts"] == 0
    replay = get_json(server, f"/v1/matches/{m['id']}/replay")["episodes"]
    finished = [e for e in replay if e["outcome"] in ("capture", "invasion", "truncated")]
    assert len(finished) == 2
    for k, e in enumerate(finished):
        inv_actions, inv_reward = out["invader"][k]
        def_actions, def_reward = out["defender"][k]
        assert [mv["invader"] for mv in e["moves"]] == inv_actions
        assert [mv["defender"] for mv in e["moves"]] == def_actions
        if e["outcome"] != "truncated":
            assert inv_reward == -def_reward != 0


def test_refusals_name_our_error_codes(server):
    conn = connect(server)
    world = create_world(conn)
    other = connect(server)
    with pytest.raises(error.DmEnvRpcError, match="not_world_member"):
        other.send(dm_env_rpc_pb2.ResetWorldRequest(world_name=world))
    conn.send(dm_env_rpc_pb2.JoinWorldRequest(world_name=world))
    with pytest.raises(error.DmEnvRpcError, match="world_in_use"):
        conn.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=world))
    with pytest.raises(error.DmEnvRpcError, match="seat_taken"):
        other.send(dm_env_rpc_pb2.JoinWorldRequest(world_name=world))
    # The stream is still usable after the refusals.
    conn.send(dm_env_rpc_pb2.LeaveWorldRequest())
    conn.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=world))
    with pytest.raises(error.DmEnvRpcError, match="world_not_found"):
        conn.send(dm_env_rpc_pb2.JoinWorldRequest(world_name=world))
    other.close()
    conn.close()
