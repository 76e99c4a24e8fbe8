"""Owner tokens: a client cancels the tournaments and trainings it created with the token
their creation returned, which it remembers and sends itself; anyone else is refused
(no token, another's token, a token never issued), over REST and gRPC. The cancel
answers at once (``cancelling``); the tournament or job is ``cancelled`` shortly after,
and a training cancelled while it ran stores no policy."""

from __future__ import annotations

import re
import threading
import time

import pytest

from territory_client import GrpcClient, RestClient, TerritoryError, Training
from territory_client import _convert as cv
from territory_client._pb import territory_pb2 as pb

TRANSPORTS = ["rest", "grpc"]
#: As the server answers each refusal: the code, the HTTP status, the gRPC status.
REFUSALS = {
    "missing_token": (401, "UNAUTHENTICATED"),
    "invalid_token": (401, "UNAUTHENTICATED"),
    "wrong_token": (403, "PERMISSION_DENIED"),
    "tournament_over": (409, "FAILED_PRECONDITION"),
}
#: What a cancel of a running tournament or training answers: ``cancelling``, or
#: ``cancelled`` where its work stopped before the reply was made.
STOPPING = ("cancelling", "cancelled")
#: A training that runs far longer than any test waits: every test cancels it.
LONG = dict(defender="q-learning", invader="q-learning", iterations=1_000_000_000)


def new_client(server, transport: str):
    """A client instance of its own (it knows only the owner tokens of what it created)."""
    if transport == "rest":
        return RestClient(server.http_url, timeout=30)
    return GrpcClient(server.grpc_target, timeout=30)


def waiting_tournament(client):
    """A tournament that waits for a remote entrant that never comes (for a minute)."""
    return client.create_tournament(
        entrants={"nash": "nash", "away": "remote"}, episodes=1, grace_ms=60_000
    )


def refused(call, code: str, transport: str) -> TerritoryError:
    with pytest.raises(TerritoryError) as e:
        call()
    err = e.value
    status, grpc_status = REFUSALS[code]
    assert (err.code, err.status, err.transport) == (code, status, transport), err
    if transport == "rest":
        assert err.http_status == status
    else:
        assert err.grpc_status == grpc_status
    return err


def refused_when_over(cancel, transport: str) -> None:
    """A cancel of a tournament that is over: ``tournament_over``. In the instant between
    its final event and the end of its run on the server the cancel still answers it as
    it is (200, ``cancelled``): asked again then."""
    for _ in range(100):
        try:
            t = cancel()
        except TerritoryError:
            break
        assert t.status == "cancelled", t
        time.sleep(0.02)
    refused(cancel, "tournament_over", transport)


def until(what, ready, timeout: float = 60.0, every: float = 0.02):
    """Polls ``what()`` until ``ready(value)``; returns the value."""
    deadline = time.monotonic() + timeout
    while True:
        value = what()
        if ready(value):
            return value
        assert time.monotonic() < deadline, f"still {value!r} after {timeout} s"
        time.sleep(every)


def running(client, job: Training) -> Training:
    """The job once it runs (a worker may be busy with another job first)."""
    return until(lambda: client.get_training(job.id), lambda t: t.status != "queued", 120)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_the_creator_cancels_its_tournament(server, transport):
    with new_client(server, transport) as c:
        created = waiting_tournament(c)
        assert re.fullmatch(r"[0-9a-f]{32}", created.owner_token or ""), created
        events: list = []
        first = threading.Event()

        def follow():
            for ev in c.watch_tournament(created.id):
                events.append(ev)
                first.set()

        watcher = threading.Thread(target=follow, daemon=True)
        watcher.start()
        assert first.wait(30)
        # No token given: the client sends the one the creation returned.
        t = c.cancel_tournament(created.id)
        assert t.id == created.id and t.status in STOPPING, t
        watcher.join(timeout=10)
        assert not watcher.is_alive(), "the watch did not end within 10 s"
        statuses = [ev.tournament.status for ev in events if ev.tournament is not None]
        assert statuses[-1] == "cancelled" and events[-1].tournament.finished
        assert "cancelled" not in statuses[:-1]
        assert c.get_tournament(created.id).status == "cancelled"
        assert created.id in [x.id for x in c.list_tournaments() if x.status == "cancelled"]
        refused_when_over(lambda: c.cancel_tournament(created.id), transport)
        # An entrant may no longer play it.
        refused(
            lambda: c.compete(created.id, created.tokens["away"], lambda o: "stay"),
            "tournament_over",
            "rest" if transport == "rest" else "stream",  # gRPC: the Compete stream
        )


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_the_creator_cancels_its_running_training(server, transport):
    with new_client(server, transport) as c:
        job = c.start_training(**LONG, seed=5)
        try:
            assert re.fullmatch(r"[0-9a-f]{32}", job.owner_token or ""), job
            assert job.status in ("queued", "running")
            assert c.get_training(job.id).owner_token is None  # only in the start's reply
            now = running(c, job)
            assert now.status == "running", now
            t = c.cancel_training(job.id)
            # Cancelling until the worker stops (cancelled already where it stopped
            # before the reply was made).
            assert (t.id, t.owner_token) == (job.id, None)
            assert t.status in STOPPING and t.finished == (t.status == "cancelled"), t
        except BaseException:
            c.cancel_training(job.id)
            raise
        started = time.monotonic()
        final = c.wait_training(job.id, timeout=10)
        assert final.status == "cancelled" and final.finished, final
        assert time.monotonic() - started < 5
        assert final.defender_policy is None and final.invader_policy is None
        assert final.done < final.iterations
        for role in ("defender", "invader"):
            with pytest.raises(TerritoryError) as e:
                c.get_policy(f"trainings/{job.id}/{role}/q-learning")
            assert e.value.code == "policy_not_found"
        names = {p.name for p in c.list_policies()}
        assert not any(n.startswith(f"trainings/{job.id}/") for n in names)
        # Over already: the job as it is.
        again = c.cancel_training(job.id)
        assert (again.status, again.done) == ("cancelled", final.done)
        assert [j.status for j in c.list_trainings() if j.id == job.id] == ["cancelled"]


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_the_creator_cancels_its_queued_training(server, transport):
    """One training worker: a second job waits queued, and a cancel ends it at once."""
    with new_client(server, transport) as c:
        first = c.start_training(**LONG, seed=6)
        try:
            assert running(c, first).status == "running"
            queued = c.start_training(defender="q-learning", invader="q-learning", iterations=10)
            assert queued.status == "queued"
            t = c.cancel_training(queued.id)
            assert (t.status, t.finished) == ("cancelled", True)
            assert c.get_training(queued.id).status == "cancelled"
        finally:
            c.cancel_training(first.id)
        assert c.wait_training(first.id, timeout=10).status == "cancelled"
        # The queued job never ran, and stays cancelled after the worker is free.
        time.sleep(0.3)
        after = c.get_training(queued.id)
        assert (after.status, after.done, after.defender_policy) == ("cancelled", 0, None)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_a_stranger_may_not_cancel(server, transport):
    with new_client(server, transport) as owner, new_client(server, transport) as stranger:
        mine, other = waiting_tournament(owner), waiting_tournament(owner)
        job = owner.start_training(**LONG, seed=7)
        try:
            for cancel, what in (
                (stranger.cancel_tournament, mine.id),
                (stranger.cancel_training, job.id),
            ):
                err = refused(lambda: cancel(what), "missing_token", transport)
                assert "owner token" in err.message
                # Another tournament's owner token, and the other kind's.
                refused(lambda: cancel(what, owner_token=other.owner_token), "wrong_token", transport)
                refused(lambda: cancel(what, "0" * 32), "invalid_token", transport)
            refused(
                lambda: stranger.cancel_training(job.id, owner_token=mine.owner_token),
                "wrong_token",
                transport,
            )
            refused(
                lambda: stranger.cancel_tournament(mine.id, owner_token=job.owner_token),
                "wrong_token",
                transport,
            )
            # An entrant's token is no owner's.
            refused(
                lambda: stranger.cancel_tournament(mine.id, owner_token=mine.tokens["away"]),
                "wrong_token",
                transport,
            )
            # A token given wins over the one the client remembers.
            refused(
                lambda: owner.cancel_tournament(mine.id, owner_token=other.owner_token),
                "wrong_token",
                transport,
            )
            # Nothing was cancelled by the refusals.
            assert owner.get_tournament(mine.id).status in ("pending", "running")
            assert owner.get_training(job.id).status in ("queued", "running")
            # Whoever holds the owner token may cancel.
            t = stranger.cancel_tournament(mine.id, owner_token=mine.owner_token)
            assert t.status in STOPPING
            j = stranger.cancel_training(job.id, owner_token=job.owner_token)
            assert j.status in ("cancelling", "cancelled")
        finally:
            for t in (mine, other):
                try:
                    owner.cancel_tournament(t.id)
                except TerritoryError as e:
                    assert e.code == "tournament_over"
            owner.cancel_training(job.id)
        assert owner.wait_training(job.id, timeout=10).status == "cancelled"
        for t in (mine, other):
            until(lambda: owner.get_tournament(t.id).status, lambda s: s == "cancelled", 10)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_unknown_ids(server, transport):
    with new_client(server, transport) as c:
        for cancel, code in (
            (c.cancel_tournament, "tournament_not_found"),
            (c.cancel_training, "training_not_found"),
        ):
            with pytest.raises(TerritoryError) as e:
                cancel("x_0000000000000000", owner_token="0" * 32)
            assert e.value.code == code and e.value.status == 404


def test_the_new_statuses():
    def training(status: int) -> Training:
        return cv.training_from_pb(pb.Training(id="t_1", status=status))

    assert training(pb.TRAINING_STATUS_CANCELLING).status == "cancelling"
    assert not training(pb.TRAINING_STATUS_CANCELLING).finished
    assert training(pb.TRAINING_STATUS_CANCELLED).status == "cancelled"
    assert training(pb.TRAINING_STATUS_CANCELLED).finished
    t = cv.tournament_status_from_pb(pb.Tournament(status_enum=pb.TOURNAMENT_STATUS_CANCELLING))
    assert t == "cancelling"
    assert cv.tournament_from_pb(
        pb.Tournament(status_enum=pb.TOURNAMENT_STATUS_CANCELLING, game_json="{}")
    ).finished is False
    started = pb.StartTrainingResponse(training=pb.Training(id="t_1"), owner_token="ab" * 16)
    assert cv.training_from_pb(started.training, started.owner_token).owner_token == "ab" * 16
    assert cv.training_from_pb(started.training).owner_token is None
    created = cv.created_tournament_from_pb(pb.CreateTournamentResponse(id="tr_1", owner_token="cd"))
    assert created.owner_token == "cd"
    assert cv.created_tournament_from_pb(pb.CreateTournamentResponse(id="tr_1")).owner_token is None
