"""Tabular agents as policy documents (territory_client.policy), checked against the
server: its content hashes, what it accepts, and exact exploitabilities derived by hand;
the names of trained policies; the admin token."""

from __future__ import annotations

import shutil
import uuid

import numpy as np
import pytest

from conftest import Server
from territory_client import GrpcClient, RestClient, TerritoryError
from territory_client.policy import (
    content_hash,
    greedy,
    is_live,
    live_states,
    policy_document,
    position,
    rust_float,
    state_id,
)


def unique(prefix: str) -> str:
    return f"tests/{prefix}/{uuid.uuid4().hex[:8]}"


def table_of(document) -> dict[int, list[float]]:
    game = document["game"]
    return {state_id(game, e["invader"], e["defender"]): e["probs"] for e in document["states"]}


def test_every_stored_policy_hashes_as_the_server_hashes_it(rest):
    """The server's own documents: our hash of each equals the one it stored, and the
    document rebuilt from its table (by state id) is the same policy."""
    policies = rest.list_policies()
    assert len(policies) >= 20
    for p in policies:
        doc = rest.get_policy(p.id).document
        assert content_hash(doc) == p.hash == doc["hash"], p.name
        # A policy of a custom game (uploaded by another test) carries its game itself.
        game = doc["game"] if p.game == "custom" else rest.get_preset(p.game).game
        rebuilt = policy_document(game, p.role, probabilities=table_of(doc), algorithm="copy")
        assert rebuilt["hash"] == p.hash, p.name
        assert rebuilt["states"] == doc["states"], p.name


def test_state_ids_are_the_observations(client):
    """The state id of a position is the one the server puts in its observations."""
    m = client.create_match("paper-6x6", defender="random", seed=3)
    token = m.tokens["invader"]
    game = client.get_match(m.id).game
    obs = m.observation
    for action in ["right", "down", "right", "down", "right"]:
        assert state_id(game, obs.invader, obs.defender) == obs.state_id
        assert position(game, obs.state_id) == (obs.invader, obs.defender)
        result = client.step(m.id, token, action)
        if result.done:
            break
        obs = result.observation
    client.close_match(m.id, token)


def test_live_states_by_the_rules(rest):
    six = rest.get_preset("paper-6x6").game
    # 36 invader cells less the territory; the defender anywhere outside the 3x3 block
    # around the invader (the block is clipped by the edges).
    expected = 0
    for ix in range(6):
        for iy in range(6):
            if (ix, iy) == (4, 4):
                continue
            block = (min(ix + 1, 5) - max(ix - 1, 0) + 1) * (min(iy + 1, 5) - max(iy - 1, 0) + 1)
            expected += 36 - block
    stored = rest.get_policy("paper-6x6/invader/nash").document["states"]
    assert len(live_states(six)) == expected == len(stored)
    two = rest.get_preset("paper-2x2").game
    # Three invader cells off the territory, three defender cells each off the invader's.
    assert len(live_states(two)) == 9
    assert not is_live(two, (1, 1), (0, 0)) and not is_live(two, (0, 0), (0, 0))
    assert is_live(six, (0, 0), (2, 0)) and not is_live(six, (0, 0), (1, 1))


def test_a_rebuilt_nash_policy_uploads_with_no_exploitability(client):
    """The Nash defender, rebuilt from its table and uploaded: the server accepts our hash,
    and its exact exploitability is zero (a Nash policy cannot be exploited)."""
    nash = client.get_policy("paper-6x6/defender/nash")
    game = client.get_preset("paper-6x6").game
    doc = policy_document(game, "defender", probabilities=table_of(nash.document), algorithm="copy")
    name = unique(f"{client.transport}/nash-copy")
    uploaded = client.upload_policy(name, doc)
    assert uploaded.hash == nash.policy.hash == doc["hash"]
    assert uploaded.algorithm == "copy" and uploaded.role == "defender"
    assert abs(uploaded.exploitability) < 1e-6
    listed = {p.name: p for p in client.list_policies()}[name]
    assert listed.exploitability == uploaded.exploitability and listed.id == uploaded.id


@pytest.mark.parametrize("role", ["invader", "defender"])
def test_exploitability_of_deterministic_2x2_policies(client, role):
    """paper-2x2 (GAME.md): V_D(s1) = -4 at Nash. An invader that always moves right is
    captured at distance 1 by a defender that moves up (value +1): exploitability
    1 - (-4) = 5. A defender that always moves up lets the invader go down, then right
    onto the territory (-10 a step later, -9 discounted): exploitability -4 - (-9) = 5.
    Built from Q-values played greedily."""
    game = client.get_preset("paper-2x2").game
    favourite = {"invader": "right", "defender": "up"}[role]
    actions = game[f"{role}_actions"]
    q = np.zeros(((game["width"] * game["height"]) ** 2, len(actions)))
    q[:, actions.index(favourite)] = 1.0
    doc = policy_document(game, role, q_values=q, algorithm=f"always-{favourite}")
    assert all(e["probs"][actions.index(favourite)] == 1.0 for e in doc["states"])
    uploaded = client.upload_policy(unique(f"{client.transport}/2x2-{role}"), doc)
    assert uploaded.exploitability == pytest.approx(5.0, abs=1e-6)


def test_q_values_made_greedy(rest):
    assert greedy([0.0, 2.0, 1.0, 2.0]) == [0.0, 0.5, 0.0, 0.5]
    assert greedy([0, 0, 0, 0]) == [0.25] * 4
    game = rest.get_preset("paper-6x6").game
    s = state_id(game, (0, 0), (0, 5))
    doc = policy_document(game, "invader", q_values={s: {"right": 1.0, "down": 0.5}})
    by_id = table_of(doc)
    assert by_id[s] == [0.0, 0.0, 0.0, 1.0]  # up, down, left, right
    others = [p for k, p in by_id.items() if k != s]
    assert others and all(p == [0.25] * 4 for p in others)  # states the agent never saw


def test_rows_are_normalised_and_checked(rest):
    game = rest.get_preset("paper-6x6").game
    s = state_id(game, (0, 0), (0, 5))
    doc = policy_document(game, "invader", probabilities={s: [1, 1, 0, 2]})
    assert table_of(doc)[s] == [0.25, 0.25, 0.0, 0.5]
    for bad in ({s: [1, 2]}, {s: [-1, 1, 1, 1]}, {s: [0, 0, 0, 0]}, {s: {"stay": 1.0}}):
        with pytest.raises(ValueError):
            policy_document(game, "invader", probabilities=bad)
    with pytest.raises(ValueError):
        policy_document(game, "invader")
    with pytest.raises(ValueError):
        policy_document(game, "invader", probabilities={}, q_values={})
    with pytest.raises(ValueError):
        policy_document({"width": 6, "height": 6}, "invader", probabilities={})
    with pytest.raises(ValueError):
        policy_document(game, "referee", probabilities={})


def test_a_wrong_hash_is_refused(client):
    game = client.get_preset("paper-6x6").game
    doc = policy_document(game, "invader", probabilities={})
    doc["states"][0]["probs"] = [0.0, 0.0, 0.0, 1.0]  # changed after hashing
    with pytest.raises(TerritoryError) as e:
        client.upload_policy(unique(f"{client.transport}/tampered"), doc)
    assert e.value.code == "invalid_policy" and "does not match" in e.value.message
    # A document of the format that does not fit: 422 (INVALID_ARGUMENT, 400, over gRPC).
    assert e.value.status == (422 if client.transport == "rest" else 400)
    with pytest.raises(TerritoryError) as e:
        client.upload_policy(unique(f"{client.transport}/malformed"), {"format": doc["format"]})
    assert (e.value.code, e.value.status) == ("invalid_policy", 400)  # malformed
    doc["hash"] = content_hash(doc)
    assert client.upload_policy(unique(f"{client.transport}/fixed"), doc).hash == doc["hash"]


def test_floats_as_the_server_writes_them():
    cases = {
        10.0: "10.0",
        0.9: "0.9",
        0.1 + 0.2: "0.30000000000000004",
        1e-5: "0.00001",
        1e-6: "1e-6",
        1.5e-7: "1.5e-7",
        1e15: "1000000000000000.0",
        1e16: "1e+16",
        123.456: "123.456",
        -0.25: "-0.25",
        0.0: "0.0",
    }
    for x, text in cases.items():
        assert rust_float(x) == text, x


@pytest.mark.parametrize("transport", ["rest", "grpc"])
def test_trained_policies_are_named_by_their_training(url, transport):
    """A training's policies are stored as trainings/{id}/{role}/{algorithm}; without a
    preset a training plays paper-6x6, as a match does."""
    with (RestClient if transport == "rest" else GrpcClient)(url(transport)) as client:
        job = client.start_training(
            defender="minimax-q", invader="q-learning", iterations=600, seed=2, eval_every=300
        )
        assert job.game == "paper-6x6"
        done = client.wait_training(job.id, timeout=120)
        assert done.status == "finished"
        for role, algorithm, pid in (
            ("defender", "minimax-q", done.defender_policy),
            ("invader", "q-learning", done.invader_policy),
        ):
            named = client.get_policy(f"trainings/{job.id}/{role}/{algorithm}").policy
            assert named.id == pid and named.role == role and named.game == "paper-6x6"
            assert named.exploitability is not None and named.exploitability >= -1e-9


def test_tournament_learners_are_named_by_their_tournament(rest):
    created = rest.create_tournament(
        "paper-6x6",
        entrants=[
            {"name": "nash", "policy": "nash"},
            {"name": "learner", "learner": {"algorithm": "q-learning", "iterations": 600}},
        ],
        episodes=1,
        seed=4,
    )
    final = [e for e in rest.watch_tournament(created.id)][-1].tournament
    assert final.status == "finished"
    learner = {e.name: e for e in final.entrants}["learner"]
    for role in ("defender", "invader"):
        named = rest.get_policy(f"tournaments/{created.id}/learner/{role}").policy
        assert named.id == getattr(learner, f"{role}_policy") and named.role == role


ADMIN = "s3cret-admin"


@pytest.fixture(scope="module")
def admin_server(server, tmp_path_factory):
    """A second server that requires an admin token, started on a copy of the session
    server's database (its reference policies are built already)."""
    work = tmp_path_factory.mktemp("admin")
    src = server.workdir / "territory.db"
    for suffix in ("", "-wal", "-shm"):
        if (src.parent / (src.name + suffix)).exists():
            shutil.copy(src.parent / (src.name + suffix), work / ("territory.db" + suffix))
    s = Server(work, env={"TERRITORY_ADMIN_TOKEN": ADMIN})
    try:
        yield s
    finally:
        s.stop()


@pytest.mark.parametrize("transport", ["rest", "grpc"])
def test_the_admin_token(admin_server, transport):
    url = admin_server.http_url if transport == "rest" else admin_server.grpc_target
    with (RestClient if transport == "rest" else GrpcClient)(url) as client:
        doc = policy_document(client.get_preset("paper-6x6").game, "invader", probabilities={})
        name = unique(f"{transport}/admin")
        with pytest.raises(TerritoryError) as e:
            client.upload_policy(name, doc)
        assert e.value.code == "admin_token_required"
        with pytest.raises(TerritoryError) as e:
            client.upload_policy(name, doc, admin_token="wrong")
        assert e.value.code == "bad_admin_token"
        assert client.upload_policy(name, doc, admin_token=ADMIN).name == name
        with pytest.raises(TerritoryError) as e:
            client.start_training(defender="nash", invader="random", iterations=10)
        assert e.value.code == "admin_token_required"
        job = client.start_training(
            defender="nash", invader="random", iterations=10, admin_token=ADMIN
        )
        assert client.wait_training(job.id, timeout=60).status == "finished"
        # Matches need no token.
        m = client.create_match(defender="nash")
        client.close_match(m.id, m.tokens["invader"])


@pytest.mark.parametrize("transport", ["rest", "grpc"])
def test_the_admin_token_cancels_anything(admin_server, transport):
    """The operator's admin token cancels a tournament or a training it did not create;
    a wrong one is refused; the creator's client needs none (its owner token does)."""
    url = admin_server.http_url if transport == "rest" else admin_server.grpc_target
    kind = RestClient if transport == "rest" else GrpcClient
    with kind(url) as creator, kind(url) as operator:
        waiting = dict(entrants={"nash": "nash", "away": "remote"}, episodes=1, grace_ms=60_000)
        created = creator.create_tournament(**waiting, admin_token=ADMIN)
        mine = creator.create_tournament(**waiting, admin_token=ADMIN)
        job = creator.start_training(
            defender="q-learning", invader="q-learning", iterations=1_000_000_000, admin_token=ADMIN
        )
        try:
            for cancel, what in (
                (operator.cancel_tournament, created.id),
                (operator.cancel_training, job.id),
            ):
                with pytest.raises(TerritoryError) as e:
                    cancel(what, admin_token="wrong")
                assert (e.value.code, e.value.status) == ("bad_admin_token", 403)
                with pytest.raises(TerritoryError) as e:
                    cancel(what)
                assert (e.value.code, e.value.status) == ("missing_token", 401)
            t = operator.cancel_tournament(created.id, admin_token=ADMIN)
            assert t.status in ("cancelling", "cancelled")
            j = operator.cancel_training(job.id, admin_token=ADMIN)
            assert j.status in ("cancelling", "cancelled")
            # The creator's client cancels its own with the owner token it kept.
            assert creator.cancel_tournament(mine.id).status in ("cancelling", "cancelled")
        finally:
            creator.cancel_training(job.id)
        final = creator.wait_training(job.id, timeout=10)
        assert final.status == "cancelled" and final.defender_policy is None
        for t in (created, mine):
            last = list(creator.watch_tournament(t.id))[-1]
            assert last.tournament.status == "cancelled"
