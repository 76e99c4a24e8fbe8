"""Every client method, over both transports, against a live server."""

from __future__ import annotations

import dataclasses
import re
import threading
import uuid

import pytest

from territory_client import (
    Cell,
    GrpcClient,
    Learner,
    Match,
    Observation,
    PolicyDocument,
    RestClient,
    StepResult,
    TerritoryError,
    Training,
)
from territory_client.policy import policy_document

SMALL_GAME = {
    "width": 3,
    "height": 3,
    "territory": [2, 2],
    "invader_start": [0, 0],
    "defender_start": [2, 0],
}


def play_to_end(client, match_id, token, actions=("right", "down")):
    """Steps until the episode ends; returns the results."""
    results = []
    for k in range(400):
        r = client.step(match_id, token, actions[k % len(actions)])
        results.append(r)
        if r.done:
            return results
    raise AssertionError("the episode did not end")


def test_presets(client):
    names = [p.name for p in client.list_presets()]
    assert {"paper-2x2", "paper-6x6"} <= set(names)
    p = client.get_preset("paper-6x6")
    assert p.name == "paper-6x6"
    assert (p.game["width"], p.game["height"], p.game["territory"]) == (6, 6, [4, 4])
    assert p.game["invader_actions"] == ["up", "down", "left", "right"]


def test_solutions(client):
    s = client.solution("paper-2x2")
    assert s.game_name == "paper-2x2"
    assert s.value == pytest.approx(-4.0)
    assert s.invader_value == pytest.approx(4.0)
    assert s.defender_policy == pytest.approx({"up": 0.5, "left": 0.5})
    assert s.invader_policy == pytest.approx({"down": 0.5, "right": 0.5})
    assert client.solution("paper-6x6").value == pytest.approx(2 * 0.9**5, abs=1e-6)
    custom = client.solution(game=SMALL_GAME)
    assert custom.game_name == "custom" and custom.states > 0


def test_a_match_from_creation_to_close(client):
    created = client.create_match(
        "paper-6x6", invader="remote", defender="paper-6x6/defender/minimax-q", seed=7
    )
    assert created.id.startswith("m_")
    assert set(created.tokens) == {"invader"} and set(created.observations) == {"invader"}
    obs = created.observation
    assert isinstance(obs, Observation)
    assert (obs.role, obs.episode, obs.step, obs.done) == ("invader", 1, 0, False)
    assert (obs.invader, obs.defender, obs.territory) == (Cell(0, 0), Cell(0, 5), Cell(4, 4))
    assert obs.legal_actions == ("up", "down", "left", "right")
    token = created.tokens["invader"]

    results = play_to_end(client, created.id, token)
    last = results[-1]
    assert isinstance(last, StepResult)
    assert [r.observation.step for r in results] == list(range(1, len(results) + 1))
    assert all(not r.done and r.outcome is None and r.reward == 0 for r in results[:-1])
    assert last.done and last.observation.done and last.outcome is not None
    assert last.outcome.kind in ("capture", "invasion")
    expected = 10.0 if last.outcome.kind == "invasion" else -float(last.outcome.distance)
    assert last.reward == expected
    assert last.actions.invader in ("right", "down") and last.match_status == "open"

    with pytest.raises(TerritoryError) as e:
        client.step(created.id, token, "up")
    assert e.value.code == "episode_over"

    again = client.reset(created.id, token)
    assert (again.episode, again.step, again.done) == (2, 0, False)

    m = client.get_match(created.id)
    assert isinstance(m, Match)
    assert (m.id, m.status, m.game_name, m.seed, m.episode, m.step) == (
        created.id,
        "open",
        "paper-6x6",
        7,
        2,
        0,
    )
    assert m.seats["invader"].kind == "remote"
    assert m.seats["defender"].kind == "policy"
    assert m.seats["defender"].policy == "paper-6x6/defender/minimax-q"
    assert m.score.episodes == 1 and m.score.mean_distance == last.outcome.distance
    assert created.id in [x.id for x in client.list_matches()]
    assert len(client.list_matches(limit=1)) == 1

    replay = client.replay(created.id)
    assert replay.id == created.id and replay.game["width"] == 6
    (episode,) = replay.episodes
    assert episode.number == 1 and episode.outcome == last.outcome.kind
    assert episode.distance == last.outcome.distance
    assert (episode.invader_start, episode.defender_start) == (Cell(0, 0), Cell(0, 5))
    assert [(mv.invader, mv.defender) for mv in episode.moves] == [
        (r.actions.invader, r.actions.defender) for r in results
    ]

    closed = client.close_match(created.id, token)
    assert closed.status == "closed"
    assert client.get_match(created.id).status == "closed"
    with pytest.raises(TerritoryError) as e:
        client.step(created.id, token, "up")
    assert e.value.code == "match_over"


def test_draw_secret_is_revealed_once_the_match_is_over(client):
    """A match created without ``reproducible`` draws its policy seat's moves from a
    secret key: None while the match is open (also between episodes), revealed once it is
    over. A reproducible match's key derives from its seed: it is shown from the start."""
    created = client.create_match("paper-6x6", defender="random", seed=31)
    token = created.tokens["invader"]
    m = client.get_match(created.id)
    assert (m.status, m.seed, m.reproducible, m.draw_secret) == ("open", 31, False, None)
    play_to_end(client, created.id, token)
    client.reset(created.id, token)
    m = client.get_match(created.id)
    assert m.status == "open" and m.score.episodes == 1 and m.draw_secret is None
    listed = {x.id: x for x in client.list_matches(limit=1000)}
    assert listed[created.id].draw_secret is None and not listed[created.id].reproducible
    closed = client.close_match(created.id, token)
    assert closed.status == "closed" and not closed.reproducible
    secret = closed.draw_secret
    assert secret is not None and re.fullmatch(r"[0-9a-f]{64}", secret), secret
    assert client.get_match(created.id).draw_secret == secret
    listed = {x.id: x for x in client.list_matches(limit=1000)}
    assert listed[created.id].draw_secret == secret

    # Another match with the same seed has a key of its own.
    other = client.create_match("paper-6x6", defender="random", seed=31)
    assert client.get_match(other.id).draw_secret is None
    revealed = client.close_match(other.id, other.tokens["invader"]).draw_secret
    assert revealed is not None and revealed != secret

    # Reproducible: the key of the seed, the same for every match with that seed.
    keys = []
    for _ in range(2):
        rep = client.create_match("paper-6x6", defender="random", seed=31, reproducible=True)
        m = client.get_match(rep.id)
        assert m.status == "open" and m.reproducible and m.draw_secret is not None
        keys.append(m.draw_secret)
        assert client.close_match(rep.id, rep.tokens["invader"]).draw_secret == m.draw_secret
    assert keys[0] == keys[1] and keys[0] not in (secret, revealed)


def _toward(obs):
    """The invader's step toward the territory."""
    (x, y), (tx, ty) = obs.invader, obs.territory
    if x != tx:
        return "right" if x < tx else "left"
    return "down" if y < ty else "up"


def test_a_seed_fixes_the_starts_and_reproducible_the_moves_too(client, rest):
    """A game with random starts against a uniformly random defender: two matches with
    one seed share every episode's start, reproducible or not; only reproducible ones
    share the defender's moves."""
    game = {
        **rest.get_preset("paper-6x6").game,
        "invader_start": "random",
        "defender_start": "random",
    }
    name = f"tests/clients/uniform-{uuid.uuid4().hex[:8]}"
    uniform = rest.upload_policy(name, policy_document(game, "defender", probabilities={}))

    def run(seed, reproducible=False, episodes=6):
        created = client.create_match(
            None, game=game, defender=uniform.id, seed=seed, reproducible=reproducible
        )
        token = created.tokens["invader"]
        obs, starts, moves = created.observation, [], []
        for _ in range(episodes):
            starts.append((obs.invader, obs.defender))
            played = []
            while not obs.done:
                r = client.step(created.id, token, _toward(obs))
                played.append(r.actions.defender)
                obs = r.observation
            moves.append(tuple(played))
            obs = client.reset(created.id, token)
        closed = client.close_match(created.id, token)
        assert closed.reproducible == reproducible and closed.seed == seed
        return starts, moves, closed.draw_secret

    a, b = run(seed=5), run(seed=5)
    assert a[0] == b[0], "the seed fixes every episode's start"
    assert a[1] != b[1], "the defender's moves draw from each match's own secret"
    assert a[2] != b[2]
    assert run(seed=6)[0] != a[0]
    r1, r2 = run(seed=5, reproducible=True), run(seed=5, reproducible=True)
    assert r1[0] == r2[0] == a[0], "the same starts, reproducible or not"
    assert r1[1] == r2[1], "reproducible: the defender's moves draw from the seed"
    assert sum(map(len, r1[1])) >= 6


def test_short_reference_names_and_custom_games(client):
    created = client.create_match("paper-2x2", invader="nash", defender="remote", seed=3)
    m = client.get_match(created.id)
    assert m.seats["invader"].policy == "paper-2x2/invader/nash"
    assert created.observation.role == "defender"
    assert created.observation.legal_actions == ("up", "left")
    client.close_match(created.id, created.tokens["defender"])

    custom = client.create_match(None, game=SMALL_GAME, seed=1)
    assert set(custom.tokens) == {"invader", "defender"}
    assert client.get_match(custom.id).game_name == "custom"
    client.close_match(custom.id, custom.tokens["invader"])


NASH_GAME = {"width": 3, "height": 4, "territory": [2, 3], "invader_start": [0, 0], "defender_start": [2, 2]}


@pytest.mark.parametrize("seat", ["defender", "invader"])
def test_nash_plays_a_custom_game_to_its_end(client, seat):
    """``nash`` exists on every game: seated on a custom game, it is solved on first use,
    stored and listed as ``custom-HASH/ROLE/nash`` (exploitability 0), and plays an
    episode against the remote seat to its end."""
    remote = "invader" if seat == "defender" else "defender"
    created = client.create_match(None, game=NASH_GAME, seed=1, **{seat: "nash", remote: "remote"})
    token = created.tokens[remote]
    try:
        name = client.get_match(created.id).seats[seat].policy
        assert re.fullmatch(rf"custom-[0-9a-f]{{12}}/{seat}/nash", name), name
        obs, steps = created.observation, 0
        assert obs.role == remote
        while not obs.done:
            steps += 1
            assert steps < 400, "the episode did not end"
            action = _toward(obs) if remote == "invader" else obs.legal_actions[0]
            r = client.step(created.id, token, action)
            obs = r.observation
        assert r.done and r.outcome is not None and steps >= 1
    finally:
        client.close_match(created.id, token)
    listed = {p.name: p for p in client.list_policies()}
    assert name in listed, sorted(listed)
    assert listed[name].algorithm == "nash" and listed[name].role == seat
    assert listed[name].exploitability == pytest.approx(0.0, abs=1e-9)


def test_a_learned_label_on_a_custom_game_says_what_to_do_instead(client):
    """The learned labels (``minimax-q``, ...) exist for the presets only: on a custom game
    the seat is policy_not_found, and the message says to enter a learner entrant (or
    train or upload one)."""
    with pytest.raises(TerritoryError) as e:
        client.create_match(None, game=NASH_GAME, defender="minimax-q", seed=1)
    assert e.value.code == "policy_not_found", e.value
    assert e.value.status == 404
    assert "learner entrant" in e.value.message, e.value.message
    assert "minimax-q" in e.value.message


def test_both_seats_remote_move_together(client):
    created = client.create_match("paper-6x6", seed=11, move_deadline_ms=10_000)
    assert set(created.tokens) == {"invader", "defender"}
    assert created.observations["defender"].role == "defender"
    results = {}

    def defender():
        results["defender"] = client.step(created.id, created.tokens["defender"], "up")

    t = threading.Thread(target=defender)
    t.start()
    results["invader"] = client.step(created.id, created.tokens["invader"], "right")
    t.join(timeout=30)
    inv, dfd = results["invader"], results["defender"]
    assert inv.actions == dfd.actions
    assert (inv.actions.invader, inv.actions.defender) == ("right", "up")
    assert inv.observation.role == "invader" and dfd.observation.role == "defender"
    assert (inv.observation.invader, inv.observation.defender) == (Cell(1, 0), Cell(0, 4))
    assert inv.timeouts == () and dfd.timeouts == ()
    client.close_match(created.id, created.tokens["defender"])


def test_expected_step_refuses_a_stale_action(client):
    created = client.create_match("paper-6x6", defender="random", seed=2)
    token = created.tokens["invader"]
    assert client.step(created.id, token, "right", expected_step=0).observation.step == 1
    with pytest.raises(TerritoryError) as e:
        client.step(created.id, token, "right", expected_step=0)
    assert e.value.code == "stale_step" and e.value.status == 409
    client.close_match(created.id, token)


def test_policies(client):
    policies = client.list_policies()
    names = {p.name for p in policies}
    for preset in ("paper-2x2", "paper-6x6"):
        for role in ("invader", "defender"):
            for algo in ("nash", "random", "minimax-q", "wolf-phc", "q-learning"):
                assert f"{preset}/{role}/{algo}" in names
    nash = next(p for p in policies if p.name == "paper-6x6/defender/nash")
    assert nash.role == "defender" and nash.algorithm == "nash" and nash.reference
    assert nash.exploitability == pytest.approx(0.0, abs=1e-6)
    doc = client.get_policy("paper-6x6/defender/nash")
    assert isinstance(doc, PolicyDocument)
    assert doc.policy == nash
    assert doc.document["format"] == "territory-policy/v1"
    assert client.get_policy(nash.id).policy.name == nash.name


def test_upload_policy(client):
    doc = client.get_policy("paper-2x2/defender/nash").document
    name = f"tests/{client.transport}/defender-copy"
    uploaded = client.upload_policy(name, doc)
    assert uploaded.name == name and uploaded.role == "defender" and not uploaded.reference
    assert client.get_policy(name).policy == uploaded
    with pytest.raises(TerritoryError) as e:
        client.upload_policy(name, doc)
    assert e.value.code in ("policy_exists", "already_exists") and e.value.status == 409


def test_training_start_follow_get(client):
    started = client.start_training(
        "paper-2x2",
        defender="minimax-q",
        invader=Learner("wolf-phc", {}),
        iterations=2000,
        seed=1,
        eval_every=500,
        eval_episodes=20,
    )
    assert isinstance(started, Training)
    assert started.game == "paper-2x2" and started.iterations == 2000
    assert started.defender.algorithm == "minimax-q" and started.invader.algorithm == "wolf-phc"
    seen = list(client.watch_training(started.id))
    assert seen, "no progress event"
    final = seen[-1]
    assert final.status == "finished" and final.finished and final.done == 2000
    assert [p.iteration for p in final.curve] == [0, 500, 1000, 1500, 2000]
    assert all(0.0 <= p.capture_rate <= 1.0 for p in final.curve)
    assert len(final.curve[0].defender_start) == 2
    assert final.defender_policy and final.invader_policy
    got = client.get_training(started.id)
    assert dataclasses.replace(got, updated_at_ms=0) == dataclasses.replace(final, updated_at_ms=0)
    assert started.id in [t.id for t in client.list_trainings()]
    assert client.wait_training(started.id).status == "finished"
    trained = client.get_policy(final.defender_policy).policy
    assert trained.algorithm == "minimax-q" and trained.iterations == 2000


def test_training_takes_the_learner_string_form(client):
    started = client.start_training(
        "paper-2x2",
        defender="minimax-q:exploration=0.3",
        invader="wolf-phc:exploration=0.05,initial_q=1",
        iterations=10,
        seed=1,
        eval_episodes=1,
    )
    assert started.defender == Learner("minimax-q", {"exploration": 0.3})
    assert started.invader == Learner("wolf-phc", {"exploration": 0.05, "initial_q": 1})
    with pytest.raises(ValueError):
        client.start_training("paper-2x2", defender="minimax-q:alpha", invader="random",
                              iterations=10)


def test_training_seed_drawn_when_absent(client):
    def start(seed=None):
        return client.start_training(
            "paper-2x2",
            defender="random",
            invader="random",
            iterations=10,
            eval_episodes=1,
            seed=seed,
        )

    drawn = [start(), start()]
    # Two draws of a 64-bit seed agree with a chance far below 2**-50.
    assert drawn[0].seed != drawn[1].seed
    given = [start(0), start(7)]
    assert [t.seed for t in given] == [0, 7]
    for t in drawn + given:
        assert client.wait_training(t.id).seed == t.seed


def _same(a, b, **ignore):
    return dataclasses.replace(a, **ignore) == dataclasses.replace(b, **ignore)


def test_both_transports_give_the_same_results(rest, grpc_client):
    """The same seed and actions give equal dataclasses over REST and gRPC (reproducible
    matches: the policy seat's moves draw from the seed too)."""
    runs = {}
    for c in (rest, grpc_client):
        created = c.create_match("paper-6x6", defender="minimax-q", seed=123, reproducible=True)
        token = created.tokens["invader"]
        steps = play_to_end(c, created.id, token, actions=("down", "right", "right", "down"))
        reset = c.reset(created.id, token)
        runs[c.transport] = (created, steps, reset, c.get_match(created.id), c.replay(created.id))
        c.close_match(created.id, token)
    (c1, s1, r1, m1, p1), (c2, s2, r2, m2, p2) = runs["rest"], runs["grpc"]
    assert c1.observation == c2.observation and c1.observations == c2.observations
    assert s1 == s2
    assert r1 == r2
    assert _same(m1, m2, id="", created_at_ms=0, updated_at_ms=0)
    assert _same(p1, p2, id="")
    assert rest.solution("paper-6x6") == grpc_client.solution("paper-6x6")
    assert rest.list_presets() == grpc_client.list_presets()
    assert rest.get_policy("paper-2x2/invader/wolf-phc") == grpc_client.get_policy(
        "paper-2x2/invader/wolf-phc"
    )


def test_clients_are_context_managers_and_safe_across_threads(server):
    with RestClient(server.http_url) as r, GrpcClient(server.grpc_target) as g:
        out = []

        def work(c):
            out.append(len(c.list_presets()))

        threads = [threading.Thread(target=work, args=(c,)) for c in (r, g) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=30)
        assert out == [2] * 8


def test_missed_deadlines_and_forfeit(client):
    """A remote seat that does not act plays its default action at the deadline; three
    misses in a row forfeit the match."""
    created = client.create_match("paper-6x6", seed=1, move_deadline_ms=30)
    token = created.tokens["invader"]
    results = [client.step(created.id, token, a) for a in ("right", "right", "down")]
    assert [r.timeouts for r in results] == [("defender",)] * 3
    assert results[0].actions.defender == "up"  # its first action: the 6x6 seats have no `stay`
    assert [r.match_status for r in results] == ["open", "open", "forfeited"]
    m = client.get_match(created.id)
    assert (m.status, m.forfeited_by) == ("forfeited", "defender")
    assert m.seats["defender"].forfeited and m.seats["defender"].timeouts == 3
    replay = client.replay(created.id)
    assert all(mv.timeouts == ("defender",) for mv in replay.episodes[-1].moves)
    with pytest.raises(TerritoryError) as e:
        client.step(created.id, token, "up")
    assert e.value.code == "match_over"


def test_a_forfeit_ends_the_play_stream(grpc_client):
    created = grpc_client.create_match("paper-6x6", seed=1, move_deadline_ms=30)
    s = grpc_client.play(created.id, created.tokens["invader"])
    statuses = [s.act("right").match_status for _ in range(3)]
    assert statuses == ["open", "open", "forfeited"]
    with pytest.raises(TerritoryError) as e:
        s.act("right")
    assert e.value.code == "match_over" and s.ended is not None and s.ended.status == "forfeited"
