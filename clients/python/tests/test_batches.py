"""Batches (many matches stepped by one message) on both clients, against a live server:
``RestClient.create_batch`` / ``step_batch`` / ``reset_batch``, the ``PlayBatch`` stream
(``GrpcClient.play_batch``, ``join_batch``; both engines), ``get_batch`` and
``close_batch``."""

from __future__ import annotations

import time

import numpy as np
import pytest

from territory_client import (
    BATCH_MOVED,
    BATCH_OVER,
    BATCH_RESET,
    Batch,
    BatchObservations,
    BatchSession,
    GrpcClient,
    RestBatchSession,
    TerritoryError,
)

COLUMNS = (
    "entry",
    "state_id",
    "episode",
    "step",
    "reward",
    "terminated",
    "truncated",
    "outcome",
    "distance",
    "opponent_action",
)
# paper-6x6: the invader at [0, 0], the defender at [0, 5] (cells = 36).
START = (0 * 6 + 0) * 36 + (5 * 6 + 0)


def same(a: BatchObservations, b: BatchObservations) -> bool:
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in COLUMNS)


def play(session, steps, seed=0):
    """Replies of ``steps`` steps of seeded random actions."""
    rng = np.random.default_rng(seed)
    n, k = session.batch.num_matches, len(session.batch.actions)
    return [session.step(rng.integers(0, k, n)) for _ in range(steps)]


def test_a_batch_from_creation_to_close(client, rest):
    session = client.play_batch(num_matches=5, role="invader", opponent="minimax-q", seed=11)
    assert isinstance(session, BatchSession if isinstance(client, GrpcClient) else RestBatchSession)
    b = session.batch
    assert isinstance(b, Batch) and b.id.startswith("b_")
    assert (b.role, b.game_name, b.num_matches, b.seed, b.record) == (
        "invader",
        "paper-6x6",
        5,
        11,
        "summary",
    )
    assert b.actions == ("up", "down", "left", "right") == tuple(b.game["invader_actions"])
    assert b.opponent_actions == tuple(b.game["defender_actions"])
    mq = rest.get_policy("paper-6x6/defender/minimax-q").policy.id
    assert b.opponents == (mq,) * 5
    assert (b.open_matches, b.steps) == (5, 0)
    assert session.token

    o = session.observations
    assert isinstance(o, BatchObservations) and len(o) == 5
    assert (o.entry == BATCH_RESET).all() and (o.state_id == START).all()
    assert (o.episode == 1).all() and (o.step == 0).all()
    assert o.reward.dtype == np.float64 and (o.reward == 0).all()
    assert o.terminated.dtype == bool and not o.done.any()
    assert list(o.entry_names()) == ["reset"] * 5

    # Every match is an ordinary match, seated as asked.
    for mid in b.match_ids:
        m = client.get_match(mid)
        assert m.status == "open" and m.seats["defender"].policy_id == mq
        assert m.seats["invader"].kind == "remote"
    assert [client.get_match(mid).seed for mid in b.match_ids] == [11, 12, 13, 14, 15]
    # Not reproducible: the opponents draw from a secret key a match, hidden while open.
    assert not b.reproducible and not client.get_batch(b.id).reproducible
    assert all(
        (m.reproducible, m.draw_secret) == (False, None)
        for m in map(client.get_match, b.match_ids)
    )

    o = session.step([3, 3, 1, 1, 0])  # right, right, down, down, up
    assert (o.entry == BATCH_MOVED).all() and (o.step == 1).all()
    inv = o.state_id // 36
    assert list(inv) == [1, 1, 6, 6, 0]  # [1, 0], [1, 0], [0, 1], [0, 1], [0, 0]
    for i, mid in enumerate(b.match_ids):
        m = client.get_match(mid)
        assert m.step == 1 and m.invader == (inv[i] % 6, inv[i] // 6)
        assert (m.defender.y * 6 + m.defender.x) == o.state_id[i] % 36
    # The opponent's action moved its defender from [0, 5].
    names = [b.opponent_actions[k] for k in o.opponent_action]
    moves = {"up": (0, 4), "down": (0, 5), "left": (0, 5), "right": (1, 5)}
    for i, name in enumerate(names):
        x, y = moves[name]
        assert o.state_id[i] % 36 == y * 6 + x
    assert client.get_batch(b.id).steps == 1

    closed = session.close()
    assert closed.id == b.id and closed.open_matches == 0
    assert all(client.get_match(mid).status == "closed" for mid in b.match_ids)
    secrets = [client.get_match(mid).draw_secret for mid in b.match_ids]
    assert all(s is not None and len(s) == 64 for s in secrets) and len(set(secrets)) == 5
    with pytest.raises(TerritoryError) as e:
        client.get_batch(b.id)
    assert e.value.code == "batch_not_found" and e.value.status == 404


def test_episodes_reset_on_the_next_step(client):
    """NEXT_STEP: the step after an episode ended starts the next one (entry reset,
    reward 0, flags false), whatever the action."""
    with client.play_batch(num_matches=8, opponent="random", seed=3) as session:
        seen = 0
        rng = np.random.default_rng(0)
        prev = session.observations
        for _ in range(600):
            o = session.step(rng.integers(0, 4, 8))
            after = prev.done
            if after.any():
                seen += int(after.sum())
                assert (o.entry[after] == BATCH_RESET).all()
                assert (o.reward[after] == 0).all() and not o.done[after].any()
                assert (o.step[after] == 0).all()
                assert (o.episode[after] == prev.episode[after] + 1).all()
                assert (o.state_id[after] == START).all()
            assert (o.entry[~after] == BATCH_MOVED).all()
            assert (o.step[~after] == prev.step[~after] + 1).all()
            ended = o.done
            # Rewards: +10 an invasion, -distance a capture, 0 otherwise.
            inv = o.outcome == 2
            cap = o.outcome == 1
            assert (o.reward[inv] == 10).all() and (o.reward[cap] == -o.distance[cap]).all()
            assert (o.terminated == (inv | cap)).all() and (o.truncated == (o.outcome == 3)).all()
            assert (o.outcome[~ended] == 0).all() and (o.distance[~ended] == 0).all()
            prev = o
        assert seen > 0
        session.close()


def test_refused_steps_move_nothing(client):
    with client.play_batch(num_matches=3, opponent="random", seed=5) as session:
        b = session.batch
        session.step([0, 1, 2])
        before = [client.get_match(mid).step for mid in b.match_ids]
        for bad, code in (
            ([0, 1], "batch_size_mismatch"),
            ([0, 1, 2, 3], "batch_size_mismatch"),
            ([], "batch_size_mismatch"),
            ([0, 4, 1], "illegal_action"),
            ([0, 1, 1000], "illegal_action"),
            ([0, -1, 1], "illegal_action"),
        ):
            with pytest.raises(TerritoryError) as e:
                session.step(bad)
            assert e.value.code == code, (bad, e.value)
            assert e.value.status in (400, 422), e.value
        assert [client.get_match(mid).step for mid in b.match_ids] == before
        assert client.get_batch(b.id).steps == 1
        o = session.step([3, 3, 3])  # the stream (or the batch) goes on
        assert (o.step == np.array(before) + 1).all()
        session.close()


def test_the_wire_errors_are_the_servers(server, rest, grpc_client):
    """The refusals as each transport has them: 422 over REST, INVALID_ARGUMENT in the
    stream's ``error``."""
    created = rest.create_batch(num_matches=2, seed=1)
    try:
        with pytest.raises(TerritoryError) as e:
            rest.step_batch(created.batch.id, created.token, [0])
        assert (e.value.code, e.value.http_status) == ("batch_size_mismatch", 422)
        with pytest.raises(TerritoryError) as e:
            rest.step_batch(created.batch.id, created.token, [0, 9])
        assert (e.value.code, e.value.http_status) == ("illegal_action", 422)
        with pytest.raises(TerritoryError) as e:
            rest.step_batch(created.batch.id, "not-the-token", [0, 0])
        assert e.value.http_status in (401, 403)
        session = grpc_client.join_batch(created.batch.id, created.token)
        with pytest.raises(TerritoryError) as e:
            session.step([0, 9])
        assert (e.value.code, e.value.grpc_status) == ("illegal_action", "INVALID_ARGUMENT")
        with pytest.raises(TerritoryError) as e:
            session.step([0])
        assert (e.value.code, e.value.grpc_status) == ("batch_size_mismatch", "INVALID_ARGUMENT")
        session.step([0, 0])
        session.leave()
    finally:
        rest.close_batch(created.batch.id, created.token)
    with pytest.raises(TerritoryError) as e:
        rest.get_batch("b_nope")
    assert (e.value.code, e.value.http_status) == ("batch_not_found", 404)
    with pytest.raises(TerritoryError) as e:
        grpc_client.get_batch("b_nope")
    assert (e.value.code, e.value.grpc_status) == ("batch_not_found", "NOT_FOUND")
    # A failed create ends the stream with the error's status.
    with pytest.raises(TerritoryError) as e:
        grpc_client.play_batch(num_matches=2, opponent="no-such-policy")
    assert e.value.code == "policy_not_found"
    with pytest.raises(TerritoryError) as e:
        rest.create_batch(num_matches=2, opponent="no-such-policy")
    assert e.value.code == "policy_not_found"
    # Sizes and opponent lists the server refuses: the same code over both transports.
    for kwargs in (
        {"num_matches": 0},
        {"num_matches": 1025},
        {"num_matches": 3, "opponent": ["random", "nash"]},
    ):
        codes = []
        for client in (rest, grpc_client):
            with pytest.raises(TerritoryError) as e:
                client.play_batch(**kwargs)
            assert e.value.status in (400, 422), (kwargs, e.value)
            codes.append(e.value.code)
        assert codes[0] == codes[1], (kwargs, codes)
    for client in (rest, grpc_client):
        with pytest.raises(ValueError):
            client.play_batch(num_matches=2, role="both")
        with pytest.raises(ValueError):
            client.play_batch(num_matches=2, record="everything")
    with pytest.raises(TerritoryError) as e:
        grpc_client.join_batch("b_nope", "t")
    assert e.value.code == "batch_not_found"


def test_the_same_seed_plays_the_same_batch(client):
    """Reproducible batches against a random opponent: one seed, one play; another seed,
    another (Minimax-Q plays nearly purely here, so its moves would hardly tell)."""
    runs = []
    for _ in range(2):
        with client.play_batch(num_matches=4, opponent="random", seed=21, reproducible=True) as s:
            assert s.batch.reproducible
            runs.append([s.observations, *play(s, 150, seed=1)])
            s.close()
    assert all(same(a, b) for a, b in zip(*runs))
    with client.play_batch(num_matches=4, opponent="random", seed=22, reproducible=True) as s:
        other = [s.observations, *play(s, 150, seed=1)]
        s.close()
    assert not all(same(a, b) for a, b in zip(runs[0], other))


def test_a_batch_without_reproducible_shares_only_the_starts(client):
    """Two batches with one seed, not reproducible: the same starts (paper-6x6's are
    fixed), the random opponents' moves their own; reproducible: the same moves."""
    def run(reproducible):
        with client.play_batch(
            num_matches=4, opponent="random", seed=61, reproducible=reproducible
        ) as s:
            assert s.batch.reproducible == reproducible
            assert client.get_batch(s.batch.id).reproducible == reproducible
            assert all(
                client.get_match(m).reproducible == reproducible for m in s.batch.match_ids
            )
            replies = [s.observations, *play(s, 60, seed=3)]
            s.close()
        return replies

    a, b = run(False), run(False)
    assert same(a[0], b[0])
    assert not all(np.array_equal(x.opponent_action, y.opponent_action) for x, y in zip(a, b))
    r1, r2 = run(True), run(True)
    assert same(r1[0], a[0]) and all(same(x, y) for x, y in zip(r1, r2))


def test_match_i_draws_from_seed_plus_i(client):
    """Match i of a batch with seed s plays as match 0 of a batch with seed s + i."""
    actions = np.random.default_rng(4).integers(0, 4, (200, 3))
    with client.play_batch(num_matches=3, opponent="minimax-q", seed=40, reproducible=True) as s:
        wide = [s.step(a) for a in actions]
        s.close()
    for i in range(3):
        with client.play_batch(
            num_matches=1, opponent="minimax-q", seed=40 + i, reproducible=True
        ) as s:
            single = [s.step(a[i : i + 1]) for a in actions]
            s.close()
        for w, o in zip(wide, single):
            for k in COLUMNS:
                assert getattr(w, k)[i] == getattr(o, k)[0], k


def test_reset_with_a_seed_replays_the_draws(client):
    with client.play_batch(num_matches=4, opponent="minimax-q", seed=7, reproducible=True) as s:
        first = play(s, 120, seed=2)
        o = s.reset(seed=7)
        assert (o.entry == BATCH_RESET).all() and (o.step == 0).all()
        again = play(s, 120, seed=2)
        for a, b in zip(first, again):
            for k in COLUMNS:
                if k != "episode":
                    assert np.array_equal(getattr(a, k), getattr(b, k)), k
        # Without a seed: a new episode in every match, the draws going on (a match
        # whose episode has just begun, at step 0, stays in it).
        o = s.reset()
        assert (o.entry == BATCH_RESET).all() and (o.step == 0).all()
        begun = (again[-1].step == 0) | again[-1].done
        assert (o.episode[~begun] == again[-1].episode[~begun] + 1).all()
        assert (o.episode[begun] >= again[-1].episode[begun]).all()
        s.close()


def test_rest_and_grpc_agree(rest, grpc_client):
    runs = []
    for client in (rest, grpc_client):
        with client.play_batch(
            num_matches=6, opponent="minimax-q", seed=99, reproducible=True
        ) as s:
            runs.append([s.observations, *play(s, 200, seed=9), s.reset(seed=5), *play(s, 50)])
            s.close()
    assert len(runs[0]) == len(runs[1])
    assert all(same(a, b) for a, b in zip(*runs))


@pytest.mark.parametrize("engine", ["h2", "grpcio"])
def test_both_engines(grpc_client, engine):
    with grpc_client.play_batch(
        num_matches=4, opponent="random", seed=2, engine=engine, reproducible=True
    ) as s:
        assert s.engine == engine
        replies = [s.observations, *play(s, 80, seed=3)]
        with pytest.raises(TerritoryError):
            s.step([0, 0])
        replies.append(s.step([1, 1, 1, 1]))
        s.close()
        assert not s.is_open
    with grpc_client.play_batch(num_matches=4, opponent="random", seed=2, reproducible=True) as s:
        other = [s.observations, *play(s, 80, seed=3), s.step([1, 1, 1, 1])]
        s.close()
    assert all(same(a, b) for a, b in zip(replies, other))


def test_a_match_closed_elsewhere_is_over_and_the_others_play_on(client, rest):
    with client.play_batch(num_matches=4, opponent="random", seed=8) as s:
        s.step([0, 1, 2, 3])
        gone = s.batch.match_ids[2]
        rest.close_match(gone, s.token)  # the batch's token is every match's seat token
        for _ in range(5):
            o = s.step([3, 3, 3, 3])
            assert list(o.entry_names()) == ["moved", "moved", "over", "moved"] or o.done.any()
            assert o.entry[2] == BATCH_OVER and o.reward[2] == 0 and not o.done[2]
            assert [e.index for e in o.errors] == [2] and o.errors[0].code
        assert client.get_batch(s.batch.id).open_matches == 3
        o = s.reset()
        assert list(o.entry_names()) == ["reset", "reset", "over", "reset"]
        assert client.get_match(gone).status == "closed"
        s.close()


def test_per_match_opponents_and_the_defender_seat(client, rest):
    names = ["random", "minimax-q", "nash"]
    with client.play_batch(num_matches=3, role="defender", opponent=names, seed=1) as s:
        b = s.batch
        assert b.role == "defender" and b.actions == ("up", "down", "left", "right")
        ids = tuple(rest.get_policy(f"paper-6x6/invader/{n}").policy.id for n in names)
        assert b.opponents == ids
        for mid, pid in zip(b.match_ids, ids):
            m = client.get_match(mid)
            assert m.seats["invader"].policy_id == pid and m.seats["defender"].kind == "remote"
        replies = play(s, 300, seed=4)
        ended = np.concatenate([o.outcome[o.done] for o in replies])
        rewards = np.concatenate([o.reward[o.done] for o in replies])
        dist = np.concatenate([o.distance[o.done] for o in replies])
        assert ended.size > 0
        # The defender's rewards: -10 an invasion, +distance a capture.
        assert (rewards[ended == 2] == -10).all() and (
            rewards[ended == 1] == dist[ended == 1]
        ).all()
        s.close()


def test_join_a_rest_batch_over_the_stream(rest, grpc_client):
    created = rest.create_batch(num_matches=3, opponent="random", seed=12)
    b = created.batch
    rest.step_batch(b.id, created.token, [3, 3, 3])
    with grpc_client.join_batch(b.id, created.token) as s:
        assert s.batch.id == b.id and s.token == created.token
        o = s.observations
        assert (o.step == 1).all() and (o.entry == BATCH_RESET).all()
        o = s.step([1, 1, 1])
        assert (o.step == 2).all()
    # Leaving the stream leaves a joined batch open; REST goes on with it.
    assert rest.get_batch(b.id).open_matches == 3 and rest.get_batch(b.id).steps == 2
    o = rest.step_batch(b.id, created.token, [0, 0, 0])
    assert (o.step == 3).all()
    o = rest.reset_batch(b.id, created.token, seed=12)
    assert (o.step == 0).all() and (o.state_id == START).all()
    closed = grpc_client.close_batch(b.id, created.token)
    assert closed.open_matches == 0
    with pytest.raises(TerritoryError) as e:
        rest.step_batch(b.id, created.token, [0, 0, 0])
    assert e.value.code == "batch_not_found"


def test_a_batch_made_on_a_stream_closes_with_it(grpc_client):
    s = grpc_client.play_batch(num_matches=2, opponent="random")
    ids = s.batch.match_ids
    s.step([0, 0])
    s.leave()
    assert not s.is_open
    deadline = time.monotonic() + 10
    while grpc_client.get_match(ids[0]).status == "open" and time.monotonic() < deadline:
        time.sleep(0.05)
    assert [grpc_client.get_match(m).status for m in ids] == ["closed", "closed"]
    with pytest.raises(TerritoryError) as e:
        s.step([0, 0])
    assert e.value.code == "stream_ended"


def test_record_modes(client):
    def replay_of(mid, want):
        deadline = time.monotonic() + 10
        while True:
            r = client.replay(mid)
            if len(r.episodes) >= want or time.monotonic() > deadline:
                return r
            time.sleep(0.1)

    for record in ("full", "summary", "none"):
        with client.play_batch(num_matches=2, opponent="random", seed=6, record=record) as s:
            assert s.batch.record == record
            moves = 0
            while not s.observations.done[0]:
                s.step([3, 3])
                moves += 1
            mid = s.batch.match_ids[0]
            s.close()
        m = client.get_match(mid)
        assert m.score.episodes >= 1  # whatever is kept, the score counts the episode
        r = replay_of(mid, 1 if record != "none" else 0)
        if record == "none":
            assert r.episodes == ()
        else:
            first = r.episodes[0]
            assert first.outcome in ("capture", "invasion", "truncated")
            assert len(first.moves) == (moves if record == "full" else 0)


def test_rest_columns_agree_with_the_state_ids(server, rest):
    """The REST reply's ``invader`` and ``defender`` cells are the ones its
    ``state_id`` encodes (the client computes them from ``state_id``)."""
    created = rest.create_batch(num_matches=4, seed=3)
    try:
        for k in range(20):
            raw = rest._call(
                "POST",
                f"/v1/batches/{created.batch.id}/step",
                {"actions": [k % 4, 3, 1, (k * 7) % 4]},
                token=created.token,
            )
            sid = np.array(raw["state_id"])
            inv, dfd = np.divmod(sid, 36)
            assert raw["invader"] == np.stack((inv % 6, inv // 6), 1).tolist()
            assert raw["defender"] == np.stack((dfd % 6, dfd // 6), 1).tolist()
            assert set(raw["entry"]) <= {"moved", "reset"}
            assert all(o in (None, "capture", "invasion", "truncated") for o in raw["outcome"])
    finally:
        rest.close_batch(created.batch.id, created.token)
