"""TerritoryVectorEnv (a Gymnasium VectorEnv over a server batch) against a live server:
spaces, Gymnasium's checks as they apply to a vector env, seeding, the equivalence of
match i with a single TerritoryEnv seeded s + i, NEXT_STEP autoreset, refused actions,
matches closed elsewhere, zero-sum rewards, and both transports."""

from __future__ import annotations

import uuid
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_action_space, check_observation_space
from gymnasium.utils.env_checker import data_equivalence as _data_equivalence
from gymnasium.utils.passive_env_checker import check_obs
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space, iterate

from territory_client import TerritoryEnv, TerritoryError, TerritoryVectorEnv
from territory_client.policy import policy_document

TRANSPORTS = ["grpc", "rest"]


def data_equivalence(a, b) -> bool:
    # exact: the infos hold arrays of words (entry, outcome), which allclose cannot take.
    return _data_equivalence(a, b, exact=True)


def make(url, transport="grpc", num_envs=4, **kw):
    kw.setdefault("opponent", "minimax-q")
    return TerritoryVectorEnv(url(transport), num_envs, transport=transport, **kw)


def trajectory(env, seed, steps, action_seed=0, reset=True):
    """Everything the env returns over ``steps`` seeded random steps."""
    rng = np.random.default_rng(action_seed)
    out = []
    if reset:
        out.append(env.reset(seed=seed))
    for _ in range(steps):
        actions = rng.integers(0, env.single_action_space.n, env.num_envs)
        out.append((actions, *env.step(actions)))
    return out


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_spaces_and_shapes(url, transport, rest):
    env = make(url, transport, num_envs=5)
    single = TerritoryEnv(url(transport), role="invader", opponent="minimax-q", transport=transport)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.num_envs == 5
    assert env.single_observation_space == single.observation_space
    assert env.observation_space == batch_space(single.observation_space, 5)
    assert env.single_action_space == single.action_space == gymnasium.spaces.Discrete(4)
    assert env.action_space == gymnasium.spaces.MultiDiscrete([4] * 5)
    assert env.action_names() == single.action_names() == ("up", "down", "left", "right")
    assert env.opponent_action_names() == ("up", "down", "left", "right")
    check_observation_space(env.single_observation_space)
    check_action_space(env.single_action_space)
    single.close()

    assert env.batch is None and env.match_ids == ()
    with pytest.raises(RuntimeError):
        env.step(np.zeros(5, dtype=np.int64))
    obs, infos = env.reset(seed=3)
    assert obs in env.observation_space
    assert env.batch is not None and len(env.match_ids) == 5 and env.token
    expect = {"invader": (5, 2), "defender": (5, 2), "territory": (5, 2), "state_id": (5,)}
    for key, shape in {**expect, "action_mask": (5, 4)}.items():
        assert obs[key].shape == shape and obs[key].dtype == env.observation_space[key].dtype
    assert obs["invader"].tolist() == [[0, 0]] * 5 and obs["defender"].tolist() == [[0, 5]] * 5
    assert obs["territory"].tolist() == [[4, 4]] * 5 and (obs["action_mask"] == 1).all()
    assert list(infos["entry"]) == ["reset"] * 5 and (infos["episode"] == 1).all()
    assert (infos["step"] == 0).all() and infos["_entry"].all() and infos["_step"].all()
    # Every env's observation is one of the single space.
    for o in iterate(env.observation_space, obs):
        assert o in env.single_observation_space
        check_obs(o, env.single_observation_space, "reset")

    obs, rew, term, trunc, infos = env.step(env.action_space.sample())
    assert obs in env.observation_space
    assert rew.shape == (5,) and rew.dtype == np.float64
    assert term.shape == trunc.shape == (5,) and term.dtype == trunc.dtype == np.bool_
    assert list(infos["entry"]) == ["moved"] * 5 and (infos["step"] == 1).all()
    assert infos["_opponent_action"].all() and not infos["_outcome"].any()
    assert set(infos["opponent_action"]) <= {0, 1, 2, 3}
    # The cells follow from state_id: invader_cell * cells + defender_cell, cell = y * w + x.
    inv, dfd = np.divmod(obs["state_id"], 36)
    assert (obs["invader"] == np.stack((inv % 6, inv // 6), 1)).all()
    assert (obs["defender"] == np.stack((dfd % 6, dfd // 6), 1)).all()
    batch_id, ids = env.batch_id, env.match_ids
    env.close()
    assert env.closed
    env.close()  # twice is fine
    assert [rest.get_match(mid).status for mid in ids] == ["closed"] * 5
    with pytest.raises(TerritoryError) as e:
        rest.get_batch(batch_id)
    assert e.value.code == "batch_not_found"
    with pytest.raises(RuntimeError):
        env.reset()


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_gymnasium_checks(url, transport):
    """What Gymnasium's check_env checks, as it applies to a vector env."""
    env = make(url, transport, num_envs=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Reset seed determinism (check_reset_seed_determinism).
        obs_1, info_1 = env.reset(seed=123)
        assert obs_1 in env.observation_space
        seq_1 = trajectory(env, None, 30, action_seed=1, reset=False)
        obs_2, info_2 = env.reset(seed=123)
        assert data_equivalence(obs_1, obs_2)
        seq_2 = trajectory(env, None, 30, action_seed=1, reset=False)
        # The same draws (the episode numbers go on: infos are left out).
        assert data_equivalence([s[:5] for s in seq_1], [s[:5] for s in seq_2])
        # The reset's np_random follows the seed (the base VectorEnv's).
        a = env.np_random.random()
        env.reset(seed=123)
        assert env.np_random.random() == a
        # A reset without a seed plays on.
        obs_3, info_3 = env.reset()
        assert obs_3 in env.observation_space and (info_3["episode"] > info_2["episode"]).all()
        # Returned data is not reused between calls (check_returned_data_not_reused).
        o1, *_ = env.step(env.action_space.sample())
        o2, *_ = env.step(env.action_space.sample())
        for k in o1:
            assert not np.shares_memory(o1[k], o2[k]), k
        # Every step's data is in its space, and the seeded action space samples the same.
        env.action_space.seed(5)
        first = env.action_space.sample()
        env.action_space.seed(5)
        assert (env.action_space.sample() == first).all()
        for _ in range(50):
            obs, rew, term, trunc, infos = env.step(env.action_space.sample())
            assert obs in env.observation_space
            assert np.isfinite(rew).all()
        with pytest.raises(ValueError):
            env.reset(options={"reset_mask": np.ones(3, bool)})
        # A list of seeds is the server's: s, s + 1, ...
        obs_4, _ = env.reset(seed=[123, 124, 125])
        assert data_equivalence(obs_4, obs_1)
        with pytest.raises(ValueError):
            env.reset(seed=[1, 5, 9])
    env.close()


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_the_same_seed_gives_the_same_trajectory(url, transport):
    runs = []
    for _ in range(2):
        env = make(url, transport, num_envs=6)
        runs.append(trajectory(env, seed=17, steps=300, action_seed=2))
        env.close()
    assert data_equivalence(runs[0], runs[1])
    env = make(url, transport, num_envs=6)
    other = trajectory(env, seed=18, steps=300, action_seed=2)
    env.close()
    assert not data_equivalence(runs[0], other)
    # The constructor's seed, taken by the first reset without one.
    env = make(url, transport, num_envs=6, seed=17)
    obs, infos = env.reset()
    again = [(obs, infos), *trajectory(env, None, 300, action_seed=2, reset=False)]
    env.close()
    assert data_equivalence(runs[0], again)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_a_seeded_batch_is_reproducible(url, transport, rest):
    """A seed asks for a reproducible batch: a seeded reset of a batch that is not goes on
    in a new one; ``reproducible=False`` keeps the seed to the starts."""
    env = make(url, transport, num_envs=2, opponent="random")
    env.reset()
    assert not env.batch.reproducible
    assert [rest.get_match(m).draw_secret for m in env.match_ids] == [None, None]
    first, first_matches = env.batch_id, env.match_ids
    env.reset(seed=3)
    assert env.batch_id != first and env.batch.reproducible and env.batch.seed == 3
    assert all(rest.get_match(m).reproducible for m in env.match_ids)
    for m in map(rest.get_match, first_matches):
        assert m.status == "closed" and m.draw_secret is not None
    second = env.batch_id
    env.reset(seed=4)  # already reproducible: reseeded where it is
    env.reset()
    assert env.batch_id == second
    env.close()
    # The constructor's seed counts as a seed.
    env = make(url, transport, num_envs=2, opponent="random", seed=5)
    env.reset()
    assert env.batch.reproducible and env.batch.seed == 5
    env.close()
    env = make(url, transport, num_envs=2, opponent="random", reproducible=False)
    env.reset(seed=3)
    assert not env.batch.reproducible and env.batch.seed == 3
    kept = env.batch_id
    env.reset(seed=4)
    assert env.batch_id == kept
    assert [rest.get_match(m).draw_secret for m in env.match_ids] == [None, None]
    env.close()


def test_rest_and_grpc_agree(url):
    runs = []
    for transport in TRANSPORTS:
        env = make(url, transport, num_envs=8, opponent="nash")
        runs.append(trajectory(env, seed=31, steps=200, action_seed=4))
        runs[-1].append(env.reset(seed=9))
        runs[-1].extend(trajectory(env, None, 50, action_seed=5, reset=False))
        env.close()
    assert data_equivalence(runs[0], runs[1])
    env = make(url, "grpc", num_envs=8, opponent="nash", engine="grpcio")
    grpcio = trajectory(env, seed=31, steps=200, action_seed=4)
    env.close()
    assert data_equivalence(grpcio, runs[0][: len(grpcio)])


def single_obs_equal(vec_obs, i, single_obs):
    return all(np.array_equal(vec_obs[k][i], single_obs[k]) for k in single_obs)


def check_equivalence(url, transport, seed, steps, opponent, num_envs=3, warm=False, **kw):
    """Match i of the batch plays as a TerritoryEnv reset with seed + i, given the same
    actions, episode after episode (the single env reset after each end, where the vector
    env resets on the next step). ``warm``: the batch is opened and played with another
    seed first, so that the seed comes with the server's reset rather than the batch's
    creation."""
    env = make(url, transport, num_envs=num_envs, opponent=opponent, **kw)
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, env.single_action_space.n, (steps, num_envs))
    if warm:
        trajectory(env, seed + 1000, 37, action_seed=seed)
    vec = [env.reset(seed=seed)]
    base = vec[0][1]["episode"] - 1  # the episodes before (none unless warm)
    for a in actions:
        vec.append(env.step(a))
    env.close()
    ends = 0
    for i in range(num_envs):
        single = TerritoryEnv(
            url(transport), role="invader", opponent=opponent, transport=transport, **kw
        )
        obs, info = single.reset(seed=seed + i)
        assert single_obs_equal(vec[0][0], i, obs)
        done = False
        for t, a in enumerate(actions):
            vobs, vrew, vterm, vtrunc, vinfo = vec[t + 1]
            if done:
                # The vector env starts the next episode now; the single env resets.
                assert vinfo["entry"][i] == "reset" and vrew[i] == 0
                assert not vterm[i] and not vtrunc[i]
                obs, info = single.reset()
                assert single_obs_equal(vobs, i, obs), (i, t)
                assert vinfo["episode"][i] - base[i] == info["episode"]
                assert vinfo["step"][i] == 0
                done = False
                continue
            obs, rew, term, trunc, info = single.step(int(a[i]))
            assert vinfo["entry"][i] == "moved"
            assert single_obs_equal(vobs, i, obs), (i, t)
            assert (vrew[i], vterm[i], vtrunc[i]) == (rew, term, trunc), (i, t)
            assert vinfo["step"][i] == info["step"]
            assert vinfo["episode"][i] - base[i] == info["episode"]
            opponent_action = env.opponent_action_names()[vinfo["opponent_action"][i]]
            assert opponent_action == info["actions"]["defender"]
            if term or trunc:
                assert vinfo["outcome"][i] == info["outcome"] and vinfo["_outcome"][i]
                assert vinfo["distance"][i] == info["distance"]
                ends += 1
            done = term or trunc
        single.close()
    return ends


@pytest.mark.parametrize(
    "transport, warm", [("grpc", False), ("rest", False), ("grpc", True), ("rest", True)]
)
def test_match_i_plays_as_a_single_env_seeded_s_plus_i(url, transport, warm):
    ends = check_equivalence(url, transport, seed=1234, steps=300, opponent="minimax-q", warm=warm)
    assert ends >= 3  # episode ends are part of what is compared


def test_equivalence_with_random_starts(url, rest):
    """A game with random starts: the starts are drawn from the seeds too."""
    game = {
        **rest.get_preset("paper-6x6").game,
        "invader_start": "random",
        "defender_start": "random",
    }
    name = f"tests/vector/uniform-{uuid.uuid4().hex[:8]}"
    uploaded = rest.upload_policy(name, policy_document(game, "defender", probabilities={}))
    ends = check_equivalence(
        url, "grpc", seed=77, steps=300, opponent=uploaded.id, num_envs=3, preset=None, game=game
    )
    assert ends >= 3


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_next_step_autoreset(url, transport):
    """The step after terminated or truncated: entry reset, reward 0, both flags false,
    the action ignored."""
    env = make(url, transport, num_envs=8, opponent="random")
    other = make(url, transport, num_envs=8, opponent="random")
    obs, _ = env.reset(seed=50)
    other.reset(seed=50)
    rng = np.random.default_rng(0)
    seen = 0
    done = np.zeros(8, dtype=bool)
    for _ in range(400):
        a = rng.integers(0, 4, 8)
        b = a.copy()
        b[done] = (b[done] + 1) % 4  # a different action where it must be ignored
        res_a = env.step(a)
        res_b = other.step(b)
        assert data_equivalence(res_a, res_b)
        obs, rew, term, trunc, infos = res_a
        if done.any():
            seen += int(done.sum())
            assert (infos["entry"][done] == "reset").all()
            assert (rew[done] == 0).all() and not term[done].any() and not trunc[done].any()
            assert (infos["step"][done] == 0).all()
            assert (obs["invader"][done] == [0, 0]).all() and (
                obs["defender"][done] == [0, 5]
            ).all()
        assert (infos["entry"][~done] == "moved").all()
        done = term | trunc
        assert (infos["_outcome"] == done).all() and (infos["outcome"][done] != "").all()
    assert seen >= 5
    env.close()
    other.close()


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_bad_actions_are_refused_and_nothing_moves(url, transport):
    env = make(url, transport, num_envs=4, opponent="random")
    env.reset(seed=2)
    env.step([0, 1, 2, 3])
    client = env.client
    steps_before = [client.get_match(m).step for m in env.match_ids]
    batch_steps = client.get_batch(env.batch_id).steps
    for bad, code in (
        ([0, 1, 2], "batch_size_mismatch"),
        (np.zeros(5, dtype=np.int64), "batch_size_mismatch"),
        ([0, 1, 4, 3], "illegal_action"),
        ([0, -1, 2, 3], "illegal_action"),
    ):
        with pytest.raises(TerritoryError) as e:
            env.step(bad)
        assert e.value.code == code and e.value.message
    assert [client.get_match(m).step for m in env.match_ids] == steps_before
    assert client.get_batch(env.batch_id).steps == batch_steps
    with pytest.raises(TypeError):
        env.step([0.5, 1, 2, 3])
    obs, *_ = env.step([3, 3, 3, 3])  # it goes on
    assert obs in env.observation_space
    env.close()


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_a_match_closed_elsewhere_is_over(url, transport, rest):
    env = make(url, transport, num_envs=4, opponent="random")
    env.reset(seed=4)
    env.step([3, 3, 3, 3])
    gone = env.match_ids[1]
    rest.close_match(gone, env.token)
    for _ in range(20):
        obs, rew, term, trunc, infos = env.step(env.action_space.sample())
        assert infos["entry"][1] == "over" and rew[1] == 0 and not term[1] and not trunc[1]
        assert infos["_error"].tolist() == [False, True, False, False] and infos["error"][1]
        assert set(infos["entry"][[0, 2, 3]]) <= {"moved", "reset"}
        assert obs in env.observation_space
    assert env.client.get_batch(env.batch_id).open_matches == 3
    obs, infos = env.reset()
    assert list(infos["entry"]) == ["reset", "over", "reset", "reset"]
    env.close()


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_reset_goes_on_in_a_new_batch_when_the_old_one_is_gone(url, transport, rest):
    env = make(url, transport, num_envs=3, opponent="random")
    env.reset(seed=5)
    env.step([0, 1, 2])
    first = env.batch_id
    rest.close_batch(first, env.token)
    with pytest.raises(TerritoryError) as e:
        env.step([0, 1, 2])
    assert e.value.code == "batch_not_found"
    obs, infos = env.reset(seed=5)
    assert env.batch_id != first and obs in env.observation_space
    assert list(infos["entry"]) == ["reset"] * 3
    env.step([0, 1, 2])
    env.close()


def test_rewards_are_zero_sum(url, rest):
    """The invader's reward is minus the defender's: an invader batch against a server
    defender, then a defender batch replaying that defender's moves (opponent_action)
    against an invader policy that plays what the first batch's invader played."""
    game = rest.get_preset("paper-6x6").game
    # A deterministic invader: right on the top row, then down (a table by state id).
    table = {}
    for s in range(36 * 36):
        x = (s // 36) % 6
        table[s] = [0, 0, 0, 1] if x < 4 else [0, 1, 0, 0]
    name = f"tests/vector/right-then-down-{uuid.uuid4().hex[:8]}"
    invader = rest.upload_policy(name, policy_document(game, "invader", probabilities=table))

    def invader_action(state_ids):
        return np.where((state_ids // 36) % 6 < 4, 3, 1)

    inv_env = make(url, "grpc", num_envs=6, opponent="random")
    def_env = make(url, "grpc", num_envs=6, opponent=invader.id, role="defender")
    assert def_env.single_observation_space == inv_env.single_observation_space
    obs_i, _ = inv_env.reset(seed=60)
    obs_d, _ = def_env.reset(seed=1)
    assert def_env.opponents == (invader.id,) * 6
    assert data_equivalence(obs_i, obs_d)
    ends = 0
    for _ in range(300):
        played = invader_action(obs_i["state_id"])
        obs_i, rew_i, term_i, trunc_i, info_i = inv_env.step(played)
        # What the server's defender just played, played by the defender batch.
        defender_moves = np.where(info_i["_opponent_action"], info_i["opponent_action"], 0)
        obs_d, rew_d, term_d, trunc_d, info_d = def_env.step(defender_moves)
        assert data_equivalence(obs_i, obs_d)
        assert (rew_i == -rew_d).all()
        assert (term_i == term_d).all() and (trunc_i == trunc_d).all()
        assert (info_i["entry"] == info_d["entry"]).all()
        moved = info_d["_opponent_action"]
        assert (info_d["opponent_action"][moved] == played[moved]).all()
        ends += int((term_i | trunc_i).sum())
    assert ends >= 3
    inv_env.close()
    def_env.close()


def test_per_env_opponents_and_record(url, rest):
    names = ["random", "minimax-q", "nash", "random"]
    env = make(url, "rest", num_envs=4, opponent=names, record="full")
    env.reset(seed=1)
    ids = [rest.get_policy(f"paper-6x6/defender/{n}").policy.id for n in names]
    assert list(env.opponents) == ids and env.batch.record == "full"
    assert env.opponent == tuple(f"paper-6x6/defender/{n}" for n in names)
    env.close()
    with pytest.raises(ValueError):
        make(url, "grpc", num_envs=3, opponent=names)
    with pytest.raises(ValueError):
        make(url, "grpc", num_envs=2, record="everything")
    with pytest.raises(ValueError):
        TerritoryVectorEnv(url("grpc"), 2, transport="grpc-unary")
    with pytest.raises(ValueError):
        TerritoryVectorEnv(url("grpc"), 2, role="both")
    env = make(url, "grpc", num_envs=2, opponent="no-such-policy")
    with pytest.raises(TerritoryError) as e:
        env.reset()
    assert e.value.code == "policy_not_found"
    env.close()


def test_the_address_picks_the_transport(server):
    env = TerritoryVectorEnv(server.http_url, 2)
    assert env.transport == "rest"
    env.close()
    env = TerritoryVectorEnv(server.grpc_target, 2)
    assert env.transport == "grpc"
    env.reset(seed=1)
    assert env.session.engine == "h2"
    env.close()
    # A transport given with the other transport's port: told which port it is.
    with pytest.raises(TerritoryError) as e:
        TerritoryVectorEnv(server.http_url, 2, transport="grpc")
    assert e.value.code == "wrong_port"


def test_a_wrapper_of_gymnasium(url):
    """Gymnasium's vector RecordEpisodeStatistics over the env (its stats under another
    key than the env's own ``episode``)."""
    from gymnasium.wrappers.vector import RecordEpisodeStatistics

    env = RecordEpisodeStatistics(
        make(url, "grpc", num_envs=4, opponent="random"), stats_key="stats"
    )
    env.reset(seed=8)
    lengths = []
    for _ in range(300):
        _, rew, term, trunc, infos = env.step(env.action_space.sample())
        if "stats" in infos:
            done = infos["_stats"]
            lengths.extend(infos["stats"]["l"][done])
            assert (infos["stats"]["l"][done] == infos["step"][done]).all()
            assert (infos["stats"]["r"][done] == rew[done]).all()  # one reward, at the end
    assert lengths and len(env.length_queue) == min(len(lengths), 100)
    env.close()
