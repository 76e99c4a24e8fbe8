"""The gRPC Play stream: both engines."""

from __future__ import annotations

import pytest

from territory_client import Cell, TerritoryError


@pytest.fixture(params=["h2", "grpcio"])
def engine(request):
    return request.param


def test_join_act_reset_close(grpc_client, engine):
    created = grpc_client.create_match(
        "paper-6x6", defender="minimax-q", seed=7, reproducible=True
    )
    s = grpc_client.play(created.id, created.tokens["invader"], engine=engine)
    assert s.engine == engine and s.role == "invader"
    assert s.observation == created.observation
    assert s.match.id == created.id and s.match.game["width"] == 6
    results = []
    while True:
        r = s.act("right" if len(results) % 2 else "down")
        results.append(r)
        assert s.observation == r.observation
        if r.done:
            break
    # The same seed and actions over unary calls give the same results (reproducible: the
    # policy seat's moves draw from the seed too).
    other = grpc_client.create_match("paper-6x6", defender="minimax-q", seed=7, reproducible=True)
    unary = [
        grpc_client.step(other.id, other.tokens["invader"], "right" if k % 2 else "down")
        for k in range(len(results))
    ]
    assert unary == results
    with pytest.raises(TerritoryError) as e:
        s.act("up")
    assert e.value.code == "episode_over" and e.value.grpc_status == "FAILED_PRECONDITION"
    obs = s.reset()
    assert (obs.episode, obs.step) == (2, 0)
    raw = s.act_raw("up")
    assert raw.observation.step == 1
    closed = s.close()
    assert closed.status == "closed" and closed.id == created.id
    assert not s.is_open
    with pytest.raises(TerritoryError) as e:
        s.act("up")
    assert e.value.code == "match_over"
    grpc_client.close_match(other.id, other.tokens["invader"])


def test_two_seats_from_one_thread(grpc_client, engine):
    created = grpc_client.create_match("paper-6x6", seed=5, move_deadline_ms=10_000)
    inv = grpc_client.play(created.id, created.tokens["invader"], engine=engine)
    dfd = grpc_client.play(created.id, created.tokens["defender"], engine=engine)
    for _ in range(3):
        inv.submit("right")
        dfd.submit("up")
        a, b = inv.receive(), dfd.receive()
        assert a.actions == b.actions and (a.actions.invader, a.actions.defender) == ("right", "up")
        assert a.observation.invader == b.observation.invader
    assert inv.observation.invader == Cell(3, 0) and dfd.observation.defender == Cell(0, 2)
    dfd.leave()
    ended = inv.close()
    assert ended.status == "closed"


def test_refusals_keep_the_stream_going(grpc_client, engine):
    created = grpc_client.create_match("paper-2x2", defender="nash", seed=1)
    s = grpc_client.play(created.id, created.tokens["invader"], engine=engine)
    with pytest.raises(TerritoryError) as e:
        s.act("up")  # the paper-2x2 invader moves down or right only
    assert e.value.code == "illegal_action" and e.value.grpc_status == "INVALID_ARGUMENT"
    with pytest.raises(TerritoryError) as e:
        s.act("jump")
    assert e.value.code == "unknown_action"
    with pytest.raises(TerritoryError) as e:
        s.act("down", expected_step=5)
    assert e.value.code == "stale_step"
    assert s.act("down").observation.step == 1
    s.close()


def test_leave_keeps_the_match_open_and_the_seat_can_rejoin(grpc_client, engine):
    created = grpc_client.create_match("paper-6x6", defender="random", seed=9)
    token = created.tokens["invader"]
    with grpc_client.play(created.id, token, engine=engine) as s:
        s.act("right")
    assert grpc_client.get_match(created.id).status == "open"
    again = grpc_client.play(created.id, token, engine=engine)
    assert again.observation.step == 1 and again.observation.invader == Cell(1, 0)
    again.close()


def test_a_match_closed_elsewhere_ends_the_stream(grpc_client, engine):
    created = grpc_client.create_match("paper-6x6", defender="random", seed=4)
    token = created.tokens["invader"]
    s = grpc_client.play(created.id, token, engine=engine)
    grpc_client.close_match(created.id, token)
    with pytest.raises(TerritoryError) as e:
        s.act("up")
    assert e.value.code == "match_over"
    assert not s.is_open
    assert s.ended is not None and s.ended.status == "closed"


def test_a_bad_join_is_refused(grpc_client, engine):
    created = grpc_client.create_match("paper-6x6", defender="random", seed=4)
    with pytest.raises(TerritoryError) as e:
        grpc_client.play(created.id, "not-a-token", engine=engine)
    assert e.value.code == "invalid_token" and e.value.grpc_status == "UNAUTHENTICATED"
    other = grpc_client.create_match("paper-6x6", defender="random", seed=5)
    with pytest.raises(TerritoryError) as e:
        grpc_client.play(created.id, other.tokens["invader"], engine=engine)
    assert e.value.code == "wrong_token" and e.value.grpc_status == "PERMISSION_DENIED"
    with pytest.raises(TerritoryError) as e:
        grpc_client.play("m_0000000000000000", "x", engine=engine)
    assert e.value.code == "match_not_found" and e.value.grpc_status == "NOT_FOUND"
    grpc_client.close_match(created.id, created.tokens["invader"])


def test_a_connection_lost_while_idle_is_replaced(grpc_client):
    """The server closes a connection whose keep-alive pings go unanswered (nothing reads
    an h2 session's socket while its agent idles); the next request takes the seat again
    on a new connection."""
    import socket

    created = grpc_client.create_match("paper-6x6", defender="random", seed=3)
    s = grpc_client.play(created.id, created.tokens["invader"], engine="h2")
    assert s.act("right").observation.step == 1
    inner = s._stream._stream
    inner._sock.shutdown(socket.SHUT_RDWR)  # as if the server had dropped it
    inner.last_io -= 60
    r = s.act("right")
    assert r.observation.step == 2 and r.observation.invader == Cell(2, 0)
    assert s._stream._stream is not inner
    s.close()
