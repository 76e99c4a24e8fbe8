"""Tournaments: both clients' calls, compete() over gRPC and REST at once, the events, the
errors by code, cancelling, and the example entrant run as a script."""

from __future__ import annotations

import dataclasses
import random
import re
import subprocess
import sys
import threading
import time

import pytest

from conftest import EXAMPLES
from territory_client import (
    CompeteSummary,
    CreatedTournament,
    GrpcClient,
    Learner,
    TerritoryError,
    Tournament,
    TournamentEvent,
    compete,
)
from territory_client import _convert as cv

EPISODES = 5


def random_agent(seed: int):
    rng = random.Random(seed)
    return lambda obs: rng.choice(obs.legal_actions)


def without_learners(t: Tournament) -> Tournament:
    """A tournament as gRPC gives it: its EntrantInfo has no learner."""
    return dataclasses.replace(
        t, entrants=tuple(dataclasses.replace(e, learner=None) for e in t.entrants)
    )


def watch(client, tournament_id: str, into: list) -> threading.Thread:
    def run():
        try:
            for ev in client.watch_tournament(tournament_id):
                into.append(ev)
        except TerritoryError as e:  # pragma: no cover - shows in the assertion
            into.append(e)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def check_events(events: list, tournament_id: str) -> list[TournamentEvent]:
    assert events and all(isinstance(e, TournamentEvent) for e in events), events[-1:]
    assert events[0].kind == "tournament" and events[0].tournament.id == tournament_id
    assert events[-1].kind == "tournament" and events[-1].tournament.status == "finished"
    assert sum(e.tournament is not None and e.tournament.finished for e in events) == 1
    pairings = [e for e in events if e.kind != "tournament"]
    assert {e.kind for e in pairings} == {"match_started", "match_finished"}
    assert all(e.pairing.tournament_id == tournament_id for e in pairings)
    return pairings


@pytest.fixture(scope="module")
def played(rest, grpc_client):
    """A tournament of two policy entrants, a learner and two remote entrants, the remote
    ones played by compete() over gRPC and over REST at the same time, watched over both
    transports."""
    created = grpc_client.create_tournament(
        "paper-6x6",
        entrants=[
            {"name": "mq", "policy": "minimax-q"},
            {"name": "x", "defender": "paper-6x6/defender/nash", "invader": "random"},
            {"name": "w", "learner": {"algorithm": "wolf-phc", "iterations": 5000}},
            {"name": "g", "remote": True},
            {"name": "r", "remote": True},
        ],
        episodes=EPISODES,
        seed=1,
        move_deadline_ms=2000,
        grace_ms=20000,
    )
    rest_events: list = []
    grpc_events: list = []
    watchers = [watch(rest, created.id, rest_events), watch(grpc_client, created.id, grpc_events)]
    summaries: dict = {}
    ended: dict = {"g": [], "r": []}

    def play(name, client):
        try:
            summaries[name] = client.compete(
                created.id,
                created.tokens[name],
                random_agent(len(name)),
                on_match_end=ended[name].append,
            )
        except BaseException as e:  # noqa: BLE001 - shown by the test
            summaries[name] = e

    players = [
        threading.Thread(target=play, args=("g", grpc_client)),
        threading.Thread(target=play, args=("r", rest)),
    ]
    for t in players:
        t.start()
    for t in players + watchers:
        t.join(timeout=240)
    assert not any(t.is_alive() for t in players + watchers), "the tournament did not end"
    return created, summaries, ended, rest_events, grpc_events


def test_created(played):
    created, *_ = played
    assert isinstance(created, CreatedTournament)
    assert created.id.startswith("tr_") and created.status == "pending"
    assert [(e.name, e.kind) for e in created.entrants] == [
        ("mq", "policy"),
        ("x", "policy"),
        ("w", "learner"),
        ("g", "remote"),
        ("r", "remote"),
    ]
    assert set(created.tokens) == {"g", "r"}


def test_compete_over_both_transports(played, rest, grpc_client):
    created, summaries, ended, *_ = played
    n = len(created.entrants)
    for name in ("g", "r"):
        s = summaries[name]
        assert isinstance(s, CompeteSummary), s
        assert (s.tournament_id, s.entrant, s.status) == (created.id, name, "finished")
        # One match against every other entrant in each role.
        assert len(s.matches) == 2 * (n - 1)
        assert sorted((m.assignment.opponent, m.assignment.role) for m in s.matches) == sorted(
            (o, role)
            for o in ("mq", "x", "w", "g", "r")
            if o != name
            for role in ("invader", "defender")
        )
        assert list(s.matches) == ended[name]
        for m in s.matches:
            assert m.status == "finished" and m.episodes == EPISODES, m
            assert m.match is not None and m.match.id == m.assignment.match_id
            assert m.match.score.episodes == EPISODES and m.moves > 0
            assert m.assignment.episodes == EPISODES and m.assignment.tournament_id == created.id
        assert s.episodes == 2 * (n - 1) * EPISODES
        assert s.tournament is not None and s.tournament.status == "finished"
    # Assignments over REST carry the seat token; the Compete stream plays the seat itself.
    assert all(m.assignment.token for m in summaries["r"].matches)
    assert all(m.assignment.token is None for m in summaries["g"].matches)
    # The match of g against r is the same match, seen from both seats.
    g_vs_r = {m.assignment.match_id for m in summaries["g"].matches if m.assignment.opponent == "r"}
    r_vs_g = {m.assignment.match_id for m in summaries["r"].matches if m.assignment.opponent == "g"}
    assert g_vs_r == r_vs_g and len(g_vs_r) == 2


def test_standings(played, rest, grpc_client):
    created, *_ = played
    t = rest.get_tournament(created.id)
    n = len(t.entrants)
    assert t.status == "finished" and t.finished
    assert t.progress.done == t.progress.total == n * (n - 1)
    assert t.progress.failed == 0  # a failed pairing would be a fault of the server
    assert (t.game_name, t.episodes, t.seed, t.move_deadline_ms, t.grace_ms) == (
        "paper-6x6",
        EPISODES,
        1,
        2000,
        20000,
    )
    assert t.nash_distance is not None and t.error is None
    for role in ("defender", "invader"):
        rows = getattr(t.standings, role)
        assert sorted(r.name for r in rows) == ["g", "mq", "r", "w", "x"]
        for r in rows:
            # Every entrant meets every other one in each role, E episodes a pairing.
            assert r.forfeits == 0
            assert r.episodes == (n - 1) * EPISODES, r
            assert r.mean_distance is not None and r.ci95 is not None
            assert r.ci95[0] <= r.mean_distance <= r.ci95[1]
            assert r.capture_rate + r.invasion_rate + r.truncation_rate == pytest.approx(1)
        assert t.standings.row(role, "g").exploitability is None
        assert t.standings.row(role, "mq").exploitability is not None
    kinds = {e.name: e for e in t.entrants}
    assert kinds["w"].learner == Learner("wolf-phc", {})
    assert kinds["g"].connected is not None and kinds["g"].defender_policy is None
    assert kinds["mq"].defender_policy.startswith("pol_")
    assert t.pairwise.entrants == ("mq", "x", "w", "g", "r")
    for d, row in enumerate(t.pairwise.mean_distance):
        assert [v is None for v in row] == [i == d for i in range(n)]
    # The same tournament over gRPC (whose entrants carry no learner).
    assert grpc_client.get_tournament(created.id) == without_learners(t)
    with pytest.raises(KeyError):
        t.standings.row("defender", "nobody")


def test_list_tournaments(played, rest, grpc_client):
    created, *_ = played
    for client in (rest, grpc_client):
        listed = client.list_tournaments(500)
        assert created.id in [t.id for t in listed]
        assert len(client.list_tournaments(1)) == 1
    r = {t.id: t for t in rest.list_tournaments(500)}[created.id]
    g = {t.id: t for t in grpc_client.list_tournaments(500)}[created.id]
    assert g == without_learners(r)


def test_events(played):
    created, _, _, rest_events, grpc_events = played
    n = len(created.entrants)
    rest_pairings = check_events(rest_events, created.id)
    grpc_pairings = check_events(grpc_events, created.id)
    finished = [e.pairing for e in rest_pairings if e.kind == "match_finished"]
    assert sorted(p.pairing for p in finished) == sorted(set(p.pairing for p in finished))
    assert len(finished) == n * (n - 1)
    assert all(p.episodes == EPISODES and p.mean_distance is not None for p in finished)
    assert all(p.forfeited_by is None and p.match_id for p in finished)
    assert all(p.error is None for p in finished)
    started = [e.pairing for e in rest_pairings if e.kind == "match_started"]
    # The pairings with a remote entrant are paced matches: they start, then finish.
    remote = {p.pairing for p in finished if {"g", "r"} & {p.defender, p.invader}}
    assert len(remote) == 2 * 2 * (n - 1) - 2  # g's and r's, the two between them once
    assert sorted(p.pairing for p in started) == sorted(remote)
    assert all(p.episodes == 0 and p.mean_distance is None and p.match_id for p in started)

    # Both transports give the same pairing events (REST's mean computed as the server's).
    def key(e):
        return (e.kind, e.pairing.pairing)

    assert sorted(rest_pairings, key=key) == sorted(grpc_pairings, key=key)
    last = rest_events[-1].tournament
    assert without_learners(last) == grpc_events[-1].tournament


def test_watch_a_finished_tournament(played, client):
    created, *_ = played
    events = list(client.watch_tournament(created.id))
    assert [e.kind for e in events] == ["tournament"]
    assert events[0].tournament.status == "finished"


def _remote_tournament(client, **kwargs):
    args = dict(entrants={"n": "nash", "me": "remote"}, episodes=3, seed=3, grace_ms=60000)
    args.update(kwargs)
    return client.create_tournament("paper-6x6", **args)


def test_entrant_token_errors(rest, grpc_client):
    created = _remote_tournament(rest)
    try:
        for c in (rest, grpc_client):
            with pytest.raises(TerritoryError) as e:
                c.compete(created.id, "0123456789abcdef0123456789abcdef", random_agent(0))
            assert e.value.code == "invalid_token" and e.value.status == 401
            with pytest.raises(TerritoryError) as e:
                c.compete(created.id, "", random_agent(0))
            assert e.value.code == "missing_token" and e.value.status == 401
            with pytest.raises(TerritoryError) as e:
                c.compete("tr_0000000000000000", "x", random_agent(0))
            assert e.value.code == "tournament_not_found" and e.value.status == 404
        with pytest.raises(TerritoryError) as e:
            rest.next_match(created.id, "nope", wait_ms=10)
        assert (e.value.code, e.value.http_status) == ("invalid_token", 401)
        other = _remote_tournament(rest)
        try:
            with pytest.raises(TerritoryError) as e:
                rest.next_match(created.id, other.tokens["me"], wait_ms=10)
            assert (e.value.code, e.value.http_status) == ("wrong_token", 403)
            # A token issued for another tournament's entrant, over both transports.
            for c in (rest, grpc_client):
                with pytest.raises(TerritoryError) as e:
                    c.compete(created.id, other.tokens["me"], random_agent(0))
                assert e.value.code == "wrong_token" and e.value.status == 403
        finally:
            rest.cancel_tournament(other.id)
        with pytest.raises(TerritoryError) as e:
            rest.next_match(created.id, "", wait_ms=10)
        assert (e.value.code, e.value.http_status) == ("missing_token", 401)
        with pytest.raises(TerritoryError) as e:
            rest.next_match("tr_0000000000000000", "x", wait_ms=10)
        assert (e.value.code, e.value.http_status) == ("tournament_not_found", 404)
        with pytest.raises(TerritoryError) as e:
            grpc_client.next_match(created.id, created.tokens["me"])
        assert e.value.code == "not_supported" and e.value.grpc_status == "UNIMPLEMENTED"
    finally:
        rest.cancel_tournament(created.id)


def test_next_match(rest):
    created = _remote_tournament(rest, move_deadline_ms=30000)
    try:
        token = created.tokens["me"]
        nm = rest.next_match(created.id, token, wait_ms=20000)
        assert nm.entrant == "me" and nm.status == "running" and nm.match is not None
        a = nm.match
        assert (a.tournament_id, a.opponent, a.episodes) == (created.id, "n", 3)
        assert a.role in ("invader", "defender") and a.token and a.match_id.startswith("m_")
        # Offered until it is over; `after` skips it.
        assert rest.next_match(created.id, token, wait_ms=0).match == a
        skipped = rest.next_match(created.id, token, wait_ms=50, after=a.match_id)
        assert skipped.match is None and skipped.status == "running"
        # The match is an ordinary one, played with its seat token.
        m = rest.get_match(a.match_id)
        assert m.status == "open" and m.seats[a.role].kind == "remote"
        obs = rest.reset(a.match_id, a.token)  # at an episode's start: just the observation
        assert obs == cv.observation_of_match(m, a.role)
        r = rest.step(a.match_id, a.token, obs.legal_actions[0], expected_step=obs.step)
        assert r.observation.step == 1
    finally:
        cancelled = rest.cancel_tournament(created.id)
    assert cancelled.status in ("cancelling", "cancelled")
    # Cancelled once its work has stopped (within about a second): its match is closed.
    deadline = time.monotonic() + 10
    while rest.get_tournament(created.id).status != "cancelled":
        assert time.monotonic() < deadline
        time.sleep(0.02)
    assert rest.get_match(a.match_id).status != "open"


def test_bad_entrants(client):
    cases = [
        (
            [{"name": "a", "policy": "nash", "remote": True}, {"name": "b", "remote": True}],
            "invalid_entrant",
        ),
        ([{"name": "a", "defender": "nash"}, {"name": "b", "remote": True}], "invalid_entrant"),
        ({"a": {}, "b": "remote"}, "invalid_entrant"),
        ({"a b": "nash", "b": "remote"}, "invalid_entrant"),
        ({"a": "nash"}, "too_few_entrants"),
        ([], "too_few_entrants"),
        ({"a": "nash", "b": "paper-6x6/defender/no-such-policy"}, "policy_not_found"),
    ]
    for entrants, code in cases:
        with pytest.raises(TerritoryError) as e:
            client.create_tournament("paper-6x6", entrants=entrants)
        assert e.value.code == code, (entrants, e.value)
        assert e.value.status == (404 if code == "policy_not_found" else 400)
    with pytest.raises(TerritoryError) as e:
        client.create_tournament("paper-6x6", entrants={"a": "nash", "b": "remote"}, episodes=0)
    assert e.value.code == "invalid_episodes" and e.value.status == 400
    with pytest.raises(TerritoryError) as e:
        client.create_tournament(
            "paper-6x6",
            entrants={"a": "nash", "b": {"learner": {"algorithm": "q-learning", "iterations": 0}}},
        )
    assert e.value.code == "invalid_iterations" and e.value.status == 400
    with pytest.raises(TerritoryError) as e:
        client.create_tournament("paper-9x9", entrants={"a": "nash", "b": "remote"})
    assert e.value.code == "unknown_preset"
    for limit in (0, 501):
        with pytest.raises(TerritoryError) as e:
            client.list_tournaments(limit)
        assert e.value.code == "invalid_request" and e.value.status == 400


def test_unknown_tournament(client):
    for call in (client.get_tournament, client.cancel_tournament):
        with pytest.raises(TerritoryError) as e:
            call("tr_0000000000000000")
        assert e.value.code == "tournament_not_found" and e.value.status == 404
    with pytest.raises(TerritoryError) as e:
        list(client.watch_tournament("tr_0000000000000000"))
    assert e.value.code == "tournament_not_found" and e.value.status == 404


def test_cancel(client):
    # The remote entrant never comes: the tournament waits for it (the grace period).
    created = _remote_tournament(
        client,
        entrants=[
            {"name": "n", "policy": "nash"},
            {"name": "l", "learner": {"algorithm": "q-learning", "iterations": 2000}},
            {"name": "me", "remote": True},
        ],
    )
    events: list = []
    watcher = watch(client, created.id, events)
    deadline = time.monotonic() + 60
    while client.get_tournament(created.id).status == "pending":
        assert time.monotonic() < deadline
        time.sleep(0.05)
    # The client created it: it sends the tournament's owner token itself. The answer
    # comes at once: cancelling until its work has stopped (or cancelled already).
    t = client.cancel_tournament(created.id)
    assert t.status in ("cancelling", "cancelled") and t.progress.done < t.progress.total
    watcher.join(timeout=30)
    assert not watcher.is_alive()
    assert events[0].kind == "tournament"
    assert events[-1].kind == "tournament" and events[-1].tournament.status == "cancelled"
    assert events[-1].tournament.finished
    # Over: refused (in the instant between its final event and the end of its run on the
    # server, the cancel still answers it, cancelled: asked again).
    for _ in range(100):
        try:
            assert client.cancel_tournament(created.id).status == "cancelled"
        except TerritoryError:
            break
        time.sleep(0.02)
    with pytest.raises(TerritoryError) as e:
        client.cancel_tournament(created.id)
    assert e.value.code == "tournament_over" and e.value.status == 409
    # Playing a tournament that is over.
    with pytest.raises(TerritoryError) as e:
        client.compete(created.id, created.tokens["me"], random_agent(0))
    assert e.value.code == "tournament_over" and e.value.status == 409
    assert client.get_tournament(created.id).status == "cancelled"


def test_a_late_agent_keeps_in_step(client):
    """A move later than its deadline is played by the server (a timeout); the agent gets
    the next position and its later moves count (no turn after it is lost)."""
    deadline_ms = 400
    created = _remote_tournament(client, move_deadline_ms=deadline_ms, episodes=2)
    calls = [0]

    def agent(obs):
        calls[0] += 1
        if calls[0] == 3:
            time.sleep(deadline_ms * 1.5 / 1000)  # late once
        return obs.legal_actions[0]

    s = client.compete(created.id, created.tokens["me"], agent)
    assert s.status == "finished" and len(s.matches) == 2
    first, second = s.matches
    assert first.status == second.status == "finished"
    assert first.match.seats[first.assignment.role].timeouts == 1, first
    assert second.match.seats[second.assignment.role].timeouts == 0, second
    assert second.errors == ()
    assert len(first.errors) <= 2  # the deadline passed, the late move refused


def test_compete_on_grpcio_and_from_an_address(rest, server):
    """The Compete stream on grpcio's channel; territory_client.compete from an address;
    an agent that answers with an index into the legal actions."""
    created = _remote_tournament(rest, episodes=2)
    with GrpcClient(server.grpc_target) as g:
        s = g.compete(created.id, created.tokens["me"], lambda obs: 0, engine="grpcio")
    assert s.status == "finished" and [m.episodes for m in s.matches] == [2, 2]
    for transport, address in (("grpc", server.grpc_target), ("rest", server.http_url)):
        created = _remote_tournament(rest, episodes=2)
        s = compete(address, created.id, created.tokens["me"], lambda obs: -1, transport)
        assert s.status == "finished" and s.episodes == 4 and s.entrant == "me"


def test_rest_entrant_stays_present_through_a_long_match(rest):
    """Playing a match that outlasts the grace period does not forfeit the next one."""
    created = _remote_tournament(rest, grace_ms=1000, episodes=4, move_deadline_ms=5000)

    def slow(obs):
        time.sleep(0.1)
        return "right" if obs.role == "invader" else "up"

    s = rest.compete(created.id, created.tokens["me"], slow)
    assert [m.status for m in s.matches] == ["finished", "finished"]
    assert max((m.match.updated_at_ms - m.match.created_at_ms) for m in s.matches) > 1000, (
        "a match shorter than the grace period proves nothing"
    )
    for role in ("defender", "invader"):
        assert s.tournament.standings.row(role, "me").forfeits == 0


@pytest.mark.parametrize(
    "game",
    [
        None,
        {
            "width": 5,
            "height": 3,
            "territory": [3, 1],
            "invader_start": [0, 0],
            "defender_start": [4, 2],
            "invader_actions": ["down", "right"],
        },
    ],
)
def test_observation_of_match(rest, game):
    """The client builds an observation from a match view as the server does."""
    created = rest.create_match("paper-6x6" if game is None else None, game=game, seed=5)
    tokens = created.tokens
    for role in ("invader", "defender"):
        seen = cv.observation_of_match(rest.get_match(created.id), role)
        assert seen == created.observations[role]
    for _ in range(3):
        results = {}

        def act(role, results=results):
            obs = created.observations[role]
            results[role] = rest.step(created.id, tokens[role], obs.legal_actions[-1])

        other = threading.Thread(target=act, args=("defender",))
        other.start()
        act("invader")
        other.join()
        if results["invader"].done:
            break
        for role in ("invader", "defender"):
            seen = cv.observation_of_match(rest.get_match(created.id), role)
            assert seen == results[role].observation
    rest.close_match(created.id, tokens["invader"])


def test_entrant_arguments():
    """Entrants as dicts, or as a mapping name -> kind."""
    assert cv.entrant_specs(
        {
            "a": "remote",
            "b": "nash",
            "c": Learner("wolf-phc", {"alpha": 0.5}),
            "d": {"learner": "phc"},
            "e": {"defender": "nash", "invader": "random"},
        }
    ) == [
        {"name": "a", "remote": True},
        {"name": "b", "policy": "nash"},
        {"name": "c", "learner": {"algorithm": "wolf-phc", "params": {"alpha": 0.5}}},
        {"name": "d", "learner": {"algorithm": "phc"}},
        {"name": "e", "defender": "nash", "invader": "random"},
    ]
    assert cv.entrant_specs([{"name": "a", "policy": "nash"}]) == [{"name": "a", "policy": "nash"}]
    with pytest.raises(TypeError):
        cv.entrant_specs("nash")


def test_learner_entrant_over_both_transports(rest, grpc_client):
    """A learner entrant with parameters, iterations and an opponent, over either transport."""
    for client in (rest, grpc_client):
        created = client.create_tournament(
            "paper-2x2",
            entrants={
                "l": {
                    "learner": {
                        "algorithm": "q-learning",
                        "params": {"alpha": 0.5},
                        "iterations": 500,
                        "opponent": "random",
                    }
                },
                "n": "nash",
            },
            episodes=2,
        )
        t = client.get_tournament(created.id)
        deadline = time.monotonic() + 60
        while not t.finished:
            assert time.monotonic() < deadline
            time.sleep(0.05)
            t = client.get_tournament(created.id)
        assert t.status == "finished", t.error
        assert t.standings.row("defender", "l").episodes == 2
        learner = rest.get_tournament(created.id).entrants[0].learner
        assert learner.algorithm == "q-learning" and learner.params["alpha"] == 0.5


def run_example(*args: str, timeout: float = 180) -> str:
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "tournament_agent.py"), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    assert proc.returncode == 0, f"exit {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def test_example_help():
    out = run_example("--help")
    assert out.startswith("usage:") and "--tournament" in out and "--token" in out


@pytest.mark.parametrize(("transport", "agent"), [("grpc", "greedy"), ("rest", "random")])
def test_example(rest, url, transport, agent):
    created = rest.create_tournament(
        "paper-6x6", entrants={"mq": "minimax-q", "me": "remote"}, episodes=3, seed=2
    )
    out = run_example(
        "--url",
        url(transport),
        "--transport",
        transport,
        "--agent",
        agent,
        "--tournament",
        created.id,
        "--token",
        created.tokens["me"],
    )
    assert f"playing {agent} over {transport}" in out
    matches = re.findall(
        r"match m_\w+ \(pairing \d+\): (invader|defender) against mq: finished, 3/3 episodes",
        out,
    )
    assert sorted(matches) == ["defender", "invader"], out
    assert f"tournament {created.id} finished: entrant me played 2 matches, 6 episodes" in out
    assert "defender standings" in out and "invader standings" in out
    assert re.search(r"^\s+\d\s+me\s+3\s", out, re.MULTILINE), out
    assert rest.get_tournament(created.id).status == "finished"


def test_example_unknown_tournament(url):
    proc = subprocess.run(
        [
            sys.executable,
            str(EXAMPLES / "tournament_agent.py"),
            "--url",
            url("grpc"),
            "--tournament",
            "tr_0000000000000000",
            "--token",
            "x",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 1 and "tournament_not_found" in proc.stderr


def test_the_status_enum_comes_before_the_deprecated_word():
    from territory_client._pb import territory_pb2 as pb

    def status(**fields):
        return cv.tournament_status_from_pb(pb.Tournament(**fields))

    assert status(status_enum=pb.TOURNAMENT_STATUS_CANCELLED) == "cancelled"
    assert status(status_enum=pb.TOURNAMENT_STATUS_CANCELLING, status="running") == "cancelling"
    assert status(status_enum=pb.TOURNAMENT_STATUS_FAILED, status="running") == "failed"
    assert status(status="pending") == "pending"  # a server older than the enum
    ended = pb.CompeteTournamentEnded(status_enum=pb.TOURNAMENT_STATUS_FINISHED)
    assert cv.tournament_status_from_pb(ended) == "finished"
    running = pb.Tournament(
        status_enum=pb.TOURNAMENT_STATUS_RUNNING, done=3, total=12, failed=1, game_json="{}"
    )
    t = cv.tournament_from_pb(running)
    assert (t.status, t.progress) == ("running", (3, 12, 1))
