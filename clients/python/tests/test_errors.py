"""Errors: one exception type, the server's code, the transport's status."""

from __future__ import annotations

import pickle
import socket

import pytest

from territory_client import GrpcClient, RestClient, TerritoryError
from territory_client.errors import HTTP_STATUS_OF_GRPC

# code -> (HTTP status, gRPC status)
EXPECTED = {
    "wrong_token": (403, "PERMISSION_DENIED"),
    "invalid_token": (401, "UNAUTHENTICATED"),
    "missing_token": (401, "UNAUTHENTICATED"),
    "illegal_action": (422, "INVALID_ARGUMENT"),
    "unknown_action": (400, "INVALID_ARGUMENT"),
    "policy_not_found": (404, "NOT_FOUND"),
    "match_not_found": (404, "NOT_FOUND"),
    "episode_over": (409, "FAILED_PRECONDITION"),
    "match_over": (409, "FAILED_PRECONDITION"),
}


def check(e: TerritoryError, client, code: str, *, client_side: bool = False) -> None:
    assert isinstance(e, TerritoryError)
    assert e.code == code, e
    assert e.message and code not in e.message.split(":")[0]
    assert str(e).startswith(f"{code}: ")
    http, grpc = EXPECTED[code]
    if client.transport == "rest":
        assert (e.http_status, e.grpc_status, e.transport) == (http, None, "rest")
    elif not client_side:
        assert (e.grpc_status, e.http_status, e.transport) == (grpc, None, "grpc")
    if client.transport == "rest":
        assert e.status == http
    elif not client_side:
        assert e.status == HTTP_STATUS_OF_GRPC[grpc]


@pytest.fixture
def match(client):
    created = client.create_match("paper-2x2", defender="nash", seed=1)
    yield created
    try:
        client.close_match(created.id, created.tokens["invader"])
    except TerritoryError:
        pass


def test_bad_token(client, match):
    # A token the server never issued is unauthenticated (RFC 6750 invalid_token)...
    with pytest.raises(TerritoryError) as e:
        client.step(match.id, "0123456789abcdef0123456789abcdef", "down")
    check(e.value, client, "invalid_token")
    with pytest.raises(TerritoryError) as e:
        client.reset(match.id, "nope")
    check(e.value, client, "invalid_token")
    with pytest.raises(TerritoryError) as e:
        client.close_match(match.id, "nope")
    check(e.value, client, "invalid_token")
    # ...one it issued for another match is forbidden here.
    other = client.create_match("paper-2x2", defender="nash", seed=2)
    try:
        with pytest.raises(TerritoryError) as e:
            client.step(match.id, other.tokens["invader"], "down")
        check(e.value, client, "wrong_token")
    finally:
        client.close_match(other.id, other.tokens["invader"])


def test_missing_token(client, match):
    with pytest.raises(TerritoryError) as e:
        client.step(match.id, "", "down")
    check(e.value, client, "missing_token")


def test_illegal_action(client, match):
    with pytest.raises(TerritoryError) as e:
        client.step(match.id, match.tokens["invader"], "up")  # paper-2x2: down or right
    check(e.value, client, "illegal_action")
    assert "down, right" in e.value.message
    # The seat can still play.
    assert client.step(match.id, match.tokens["invader"], "down").observation.step == 1


def test_unknown_action(client, match):
    with pytest.raises(TerritoryError) as e:
        client.step(match.id, match.tokens["invader"], "jump")
    # gRPC has no value for it: refused before it is sent, under the server's code.
    check(e.value, client, "unknown_action", client_side=client.transport == "grpc")


def test_unknown_policy(client):
    with pytest.raises(TerritoryError) as e:
        client.create_match("paper-6x6", defender="paper-6x6/defender/no-such-policy")
    check(e.value, client, "policy_not_found")
    with pytest.raises(TerritoryError) as e:
        client.get_policy("no-such-policy")
    check(e.value, client, "policy_not_found")


def test_unknown_match(client):
    with pytest.raises(TerritoryError) as e:
        client.get_match("m_0000000000000000")
    check(e.value, client, "match_not_found")
    with pytest.raises(TerritoryError) as e:
        client.replay("m_0000000000000000")
    check(e.value, client, "match_not_found")


def test_unknown_preset_and_bad_requests(client):
    with pytest.raises(TerritoryError) as e:
        client.get_preset("paper-9x9")
    assert e.value.code == "unknown_preset"
    with pytest.raises(TerritoryError) as e:
        client.create_match(None, game={"width": 0})
    assert e.value.code == "invalid_spec" and e.value.status == 400
    with pytest.raises(TerritoryError) as e:
        client.create_match(
            "paper-6x6", invader="paper-6x6/invader/nash", defender="paper-6x6/defender/nash"
        )
    assert e.value.code == "no_remote_seat"
    with pytest.raises(TerritoryError) as e:
        client.start_training(
            "paper-2x2", defender="no-such-algorithm", invader="nash", iterations=10
        )
    assert e.value.code == "invalid_learner" and e.value.status == 400
    with pytest.raises(TerritoryError) as e:
        client.get_training("t_0000000000000000")
    assert e.value.status == 404
    for limit in (0, 5000):
        with pytest.raises(TerritoryError) as e:
            client.list_matches(limit)
        assert e.value.code == "invalid_request" and e.value.status == 400


def test_episode_over_then_match_over(client, match):
    token = match.tokens["invader"]
    while not client.step(match.id, token, "down").done:
        pass
    with pytest.raises(TerritoryError) as e:
        client.step(match.id, token, "down")
    check(e.value, client, "episode_over")
    client.close_match(match.id, token)
    with pytest.raises(TerritoryError) as e:
        client.reset(match.id, token)
    check(e.value, client, "match_over")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_no_server():
    port = _free_port()
    with pytest.raises(TerritoryError) as e:
        RestClient(f"http://127.0.0.1:{port}", timeout=2).list_presets()
    assert e.value.code == "connection_failed" and e.value.transport == "rest"
    g = GrpcClient(f"127.0.0.1:{port}", timeout=2)
    with pytest.raises(TerritoryError) as e:
        g.list_presets()
    assert e.value.code in ("unavailable", "deadline_exceeded")
    assert e.value.grpc_status in ("UNAVAILABLE", "DEADLINE_EXCEEDED")
    with pytest.raises(TerritoryError) as e:
        g.play("m_0000000000000000", "x")
    assert e.value.code == "unavailable" and e.value.transport == "stream"
    g.close()


def test_a_grpc_time_limit_is_deadline_exceeded(grpc_client, server):
    """Whichever side sees the deadline first (the client, or the server's timeout layer,
    which cancels the call), the fault is deadline_exceeded. A step against a remote seat
    that never moves waits past a 0.1 s limit; twenty tries see both sides."""
    quick = GrpcClient(server.grpc_target, timeout=0.1)
    for _ in range(20):
        m = grpc_client.create_match("paper-6x6", seed=1, move_deadline_ms=5000)
        with pytest.raises(TerritoryError) as e:
            quick.step(m.id, m.tokens["invader"], "right")
        assert (e.value.code, e.value.grpc_status) == ("deadline_exceeded", "DEADLINE_EXCEEDED")
        grpc_client.close_match(m.id, m.tokens["invader"])
    quick.close()


def test_errors_pickle():
    e = TerritoryError("illegal_action", "no", grpc_status="INVALID_ARGUMENT", transport="grpc")
    back = pickle.loads(pickle.dumps(e))
    assert (back.code, back.message, back.grpc_status, back.status) == (
        "illegal_action",
        "no",
        "INVALID_ARGUMENT",
        400,
    )
