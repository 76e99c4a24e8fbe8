"""The PettingZoo and Gymnasium environments against a live server."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from pettingzoo.test import parallel_api_test, parallel_seed_test

from territory_client import TerritoryEnv, TerritoryError, TerritoryParallelEnv
from territory_client.env import ENV_ID

TRANSPORTS = ["grpc", "grpc-unary", "rest"]
SEATS = [("invader", "defender"), ("invader",), ("defender",)]


def make(url, transport, seats=("invader", "defender"), **kw):
    opponent = kw.pop("opponent", None if len(seats) == 2 else "minimax-q")
    return TerritoryParallelEnv(
        url(transport), seats=seats, opponent=opponent, transport=transport, **kw
    )


@pytest.mark.parametrize("transport", TRANSPORTS)
@pytest.mark.parametrize("seats", SEATS, ids=["both", "invader", "defender"])
def test_parallel_api(url, transport, seats):
    env = make(url, transport, seats)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the API test reports its findings as warnings
        parallel_api_test(env, num_cycles=300)
    env.close()


@pytest.mark.parametrize("transport", TRANSPORTS)
@pytest.mark.parametrize("seats", SEATS[:2], ids=["both", "invader"])
def test_parallel_seed(url, transport, seats):
    parallel_seed_test(lambda: make(url, transport, seats))


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_gymnasium_env_checker(url, transport):
    env = TerritoryEnv(url(transport), role="invader", opponent="minimax-q", transport=transport)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)
    env.close()


def test_gymnasium_make(url):
    env = gymnasium.make(
        f"territory_client.env:{ENV_ID}",
        url=url("grpc"),
        role="defender",
        opponent="random",
        render_mode="ansi",
    )
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=3)
    assert obs in env.observation_space
    assert "D" in env.render()
    env.close()


def trajectory(env, seed, episodes=3):
    """Observations, rewards and infos of whole episodes with seeded random actions."""
    out = []
    for k in range(episodes):
        obs, infos = env.reset(seed=seed if k == 0 else None)
        for i, a in enumerate(env.possible_agents):
            if k == 0:
                env.action_space(a).seed(seed + i)
        out.append((obs, infos))
        while env.agents:
            actions = {
                a: env.action_space(a).sample(mask=obs[a]["action_mask"]) for a in env.agents
            }
            obs, rew, term, trunc, infos = env.step(actions)
            out.append((actions, obs, rew, term, trunc, infos))
    return out


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_the_same_seed_gives_the_same_trajectory(url, transport):
    """What the seed test checks for one step, over whole episodes of one match."""
    runs = []
    for _ in range(2):
        env = make(url, transport, ("invader",), opponent="random")
        runs.append(trajectory(env, seed=5))
        env.close()
    assert len(runs[0]) == len(runs[1]) > 3
    assert data_equivalence(runs[0], runs[1])
    other = make(url, transport, ("invader",), opponent="random")
    assert not data_equivalence(trajectory(other, seed=6), runs[0])
    other.close()


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_a_seeded_env_plays_a_reproducible_match(url, transport, rest):
    """A seed asks for a reproducible opponent (never rated); a match opened without one
    is not reproducible; ``reproducible=`` overrides both."""
    env = make(url, transport, ("invader",), opponent="random")
    env.reset(seed=12)
    m = rest.get_match(env.match_id)
    assert (m.seed, m.reproducible) == (12, True) and m.draw_secret is not None
    first = env.match_id
    env.reset()  # the next episode of the same match
    assert env.match_id == first
    env.reset(options={"new_match": True})
    m = rest.get_match(env.match_id)
    assert env.match_id != first and (m.reproducible, m.draw_secret) == (False, None)
    env.close()
    assert rest.get_match(m.id).draw_secret is not None  # over: revealed
    # reproducible=False: the seed fixes the starts only.
    env = TerritoryEnv(
        url(transport), opponent="random", transport=transport, reproducible=False
    )
    env.reset(seed=12)
    m = rest.get_match(env.match_id)
    assert (m.seed, m.reproducible, m.draw_secret) == (12, False, None)
    env.close()
    # reproducible=True: every match, also one with a seed the server draws.
    env = make(url, transport, ("defender",), opponent="random", reproducible=True)
    env.reset()
    assert rest.get_match(env.match_id).reproducible
    env.close()


def test_transports_give_the_same_trajectory(url):
    runs = []
    for transport in TRANSPORTS:
        env = make(url, transport, ("invader", "defender"))
        runs.append(trajectory(env, seed=8, episodes=2))
        env.close()
    assert data_equivalence(runs[0], runs[1]) and data_equivalence(runs[0], runs[2])


def test_spaces_observations_and_rewards(url, grpc_client):
    env = make(url, "grpc", ("invader", "defender"), preset="paper-2x2")
    assert env.possible_agents == ["invader", "defender"]
    assert env.action_names("invader") == ("down", "right") and env.action_names("defender") == (
        "up",
        "left",
    )
    assert env.action_space("invader").n == 2
    obs, infos = env.reset(seed=1)
    o = obs["invader"]
    assert o in env.observation_space("invader")
    assert (
        list(o["invader"]) == [0, 0]
        and list(o["defender"]) == [1, 1]
        and list(o["territory"]) == [1, 1]
    )
    assert int(o["state_id"]) == 3 and list(o["action_mask"]) == [1, 1]
    assert infos["invader"] == {"episode": 1, "step": 0}
    assert env.match_id and grpc_client.get_match(env.match_id).status == "open"
    # Invader right, defender up: the invader reaches [1, 0] and the defender [1, 0]: a capture.
    obs, rew, term, trunc, infos = env.step({"invader": "right", "defender": 0})
    assert term == {"invader": True, "defender": True} and trunc == {
        "invader": False,
        "defender": False,
    }
    assert rew == {"invader": -1.0, "defender": 1.0}
    assert infos["invader"]["outcome"] == "capture" and infos["invader"]["distance"] == 1
    assert infos["defender"]["actions"] == {"invader": "right", "defender": "up"}
    assert env.agents == []
    with pytest.raises(RuntimeError):
        env.step({"invader": 0, "defender": 0})
    np.testing.assert_array_equal(env.state(), [1, 0, 1, 0, 1, 1])
    match_id = env.match_id
    env.close()
    assert grpc_client.get_match(match_id).status == "closed"


def test_bad_arguments(url):
    with pytest.raises(ValueError):
        TerritoryParallelEnv(url("grpc"), seats=("invader", "invader"))
    with pytest.raises(ValueError):
        TerritoryParallelEnv(url("grpc"), seats=("invader", "defender"), opponent="nash")
    # A transport given with the other transport's port: told which port it is.
    with pytest.raises(TerritoryError) as e:
        TerritoryParallelEnv(url("rest"), transport="grpc")
    assert e.value.code == "wrong_port" and "REST port" in e.value.message
    with pytest.raises(TerritoryError) as e:
        TerritoryParallelEnv(url("grpc"), transport="rest")
    assert e.value.code == "wrong_port" and "gRPC port" in e.value.message
    with pytest.raises(ValueError):
        TerritoryParallelEnv(url("grpc"), transport="carrier-pigeon")
    env = make(url, "grpc", ("invader",))
    env.reset(seed=1)
    with pytest.raises(ValueError):
        env.step({"invader": 7})
    with pytest.raises(ValueError):
        env.step({})
    with pytest.raises(ValueError):
        env.step({"invader": "stay"})  # not one of the 6x6 invader's actions
    assert env.step({"invader": "right"})[0]["invader"]["invader"].tolist() == [1, 0]
    env.close()
    with pytest.raises(TerritoryError) as e:
        TerritoryParallelEnv(url("grpc"), seats=("invader",), opponent="no-such-policy").reset()
    assert e.value.code == "policy_not_found"


@pytest.mark.parametrize("transport", ["grpc", "rest"])
def test_reset_goes_on_in_a_new_match_when_the_old_one_is_gone(url, transport, rest):
    env = make(url, transport, ("invader",), opponent="random")
    env.reset(seed=2)
    first = env.match_id
    rest.close_match(first, env._driver.tokens["invader"])
    obs, _ = env.reset()
    assert env.match_id != first and obs["invader"] in env.observation_space("invader")
    env.close()


def test_render(url, capsys):
    env = make(url, "grpc", ("invader",), render_mode="ansi")
    assert "reset" in env.render()
    env.reset(seed=1)
    text = env.render()
    assert text.splitlines()[0] == "episode 1, step 0"
    assert text.splitlines()[1:] == [
        "I . . . . .",
        ". . . . . .",
        ". . . . . .",
        ". . . . . .",
        ". . . . T .",
        "D . . . . .",
    ]
    env.close()
    human = TerritoryEnv(url("grpc"), render_mode="human", opponent="random")
    human.reset(seed=1)
    human.step(3)
    assert "episode 1, step 1 (invader right" in capsys.readouterr().out
    human.close()


def test_an_env_on_a_given_client(server, grpc_client):
    from territory_client import connect

    env = TerritoryParallelEnv(seats=("defender",), opponent="nash", client=grpc_client)
    obs, _ = env.reset(seed=4)
    assert env.opponent == "paper-6x6/invader/nash" and obs["defender"]["defender"].tolist() == [0, 5]
    env.close()
    assert grpc_client.list_presets()  # the given client stays open
    with connect(server.http_url, "rest") as c:
        env = TerritoryEnv(role="invader", transport="rest", client=c)
        env.reset(seed=1)
        match_id = env.match_id
        env.close()
        assert c.get_match(match_id).status == "closed"
    with pytest.raises(ValueError):
        connect(server.grpc_target, "carrier-pigeon")
