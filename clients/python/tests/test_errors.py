"""Errors: one exception type, the server's code, the transport's status."""

from __future__ import annotations

import asyncio
import pickle
import socket
from concurrent.futures import ThreadPoolExecutor

import grpc
import pytest

from conftest import Server
from territory_client import GrpcClient, Learner, RestClient, TerritoryError, aio, connect
from territory_client.errors import HTTP_STATUS_OF_GRPC, parse_retry_after
from territory_client.grpc_client import rpc_error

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
    "invalid_spec": (422, "INVALID_ARGUMENT"),
    "no_remote_seat": (422, "INVALID_ARGUMENT"),
    "policy_mismatch": (422, "INVALID_ARGUMENT"),
    "invalid_learner": (422, "INVALID_ARGUMENT"),
    "invalid_eval_every": (422, "INVALID_ARGUMENT"),
    "duplicate_entrant": (422, "INVALID_ARGUMENT"),
    "too_many_matches": (429, "RESOURCE_EXHAUSTED"),
    "too_many_streams": (429, "RESOURCE_EXHAUSTED"),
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
    if http != 429:
        assert e.retry_after is None, "only a limit says when to retry"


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


def test_rules_no_schema_states_are_422(client):
    """A request of the documented shape that breaks a rule between its fields."""
    grid = {"width": 3, "height": 3, "invader_start": [0, 0], "defender_start": [2, 2]}
    with pytest.raises(TerritoryError) as e:
        client.create_match(None, game={**grid, "territory": [5, 5]}, defender="remote")
    check(e.value, client, "invalid_spec")
    with pytest.raises(TerritoryError) as e:
        client.create_match(None, game={**grid, "territory": [0, 0]}, defender="remote")
    check(e.value, client, "invalid_spec")  # the invader would start on the territory
    with pytest.raises(TerritoryError) as e:
        client.create_match("paper-6x6", invader="nash", defender="nash")
    check(e.value, client, "no_remote_seat")
    with pytest.raises(TerritoryError) as e:
        client.create_match("paper-6x6", invader="paper-2x2/invader/nash")
    check(e.value, client, "policy_mismatch")
    with pytest.raises(TerritoryError) as e:
        client.start_training(
            defender=Learner("wolf-phc", {"no_such_parameter": 1}), invader="random", iterations=10
        )
    check(e.value, client, "invalid_learner")
    with pytest.raises(TerritoryError) as e:
        client.start_training(
            defender="minimax-q", invader="random", iterations=100_000, eval_every=1
        )
    check(e.value, client, "invalid_eval_every")
    with pytest.raises(TerritoryError) as e:
        client.create_tournament(
            "paper-6x6",
            entrants=[{"name": "a", "policy": "nash"}, {"name": "a", "policy": "random"}],
        )
    check(e.value, client, "duplicate_entrant")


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
    limit = TerritoryError("too_many_matches", "later", http_status=429, retry_after=2.0)
    assert pickle.loads(pickle.dumps(limit)).retry_after == 2.0


def test_parse_retry_after():
    assert parse_retry_after("1") == 1.0
    assert parse_retry_after(" 120 ") == 120.0
    now = 1797444000.0  # Wed, 16 Dec 2026 18:00:00 GMT
    assert parse_retry_after("Wed, 16 Dec 2026 18:00:30 GMT", now) == 30.0
    assert parse_retry_after("Wed, 16 Dec 2026 17:59:00 GMT", now) == 0.0
    for bad in (None, "", "soon", "-1", "1.5", "\u0663"):
        assert parse_retry_after(bad) is None, bad


class _Status(grpc.RpcError):
    """A failed call as grpcio raises it: a status code, details, trailing metadata."""

    def __init__(self, code, details, metadata):
        self._code, self._details, self._metadata = code, details, metadata

    def code(self):
        return self._code

    def details(self):
        return self._details

    def trailing_metadata(self):
        return self._metadata


def test_a_grpc_limit_carries_its_retry_after():
    metadata = (("x-error-code", "too_many_matches"), ("retry-after", "3"))
    e = rpc_error(_Status(grpc.StatusCode.RESOURCE_EXHAUSTED, "too_many_matches: full", metadata))
    assert (e.code, e.message, e.status, e.retry_after) == ("too_many_matches", "full", 429, 3.0)
    e = rpc_error(_Status(grpc.StatusCode.RESOURCE_EXHAUSTED, "too_many_matches: full", ()))
    assert e.retry_after is None


@pytest.fixture(scope="module")
def limited_server(tmp_path_factory):
    """A server that allows two open matches (a token's streams: the default, four)."""
    s = Server(tmp_path_factory.mktemp("limited"), "--max-open-matches", "2")
    try:
        yield s
    finally:
        s.stop()


@pytest.mark.parametrize("transport", ["rest", "grpc"])
def test_a_limit_is_429_with_retry_after(limited_server, transport):
    url = limited_server.http_url if transport == "rest" else limited_server.grpc_target
    with connect(url, transport=transport, timeout=30) as client:
        opened = [client.create_match("paper-6x6", defender="nash") for _ in range(2)]
        with pytest.raises(TerritoryError) as e:
            client.create_match("paper-6x6", defender="nash")
        check(e.value, client, "too_many_matches")
        if transport == "rest":
            # Retry-After is whole seconds, at least 1.
            assert e.value.retry_after is not None and e.value.retry_after >= 1
            assert e.value.retry_after == int(e.value.retry_after)
        # Closing one makes room.
        client.close_match(opened[0].id, opened[0].tokens["invader"])
        opened[0] = client.create_match("paper-6x6", defender="nash")
        for m in opened:
            client.close_match(m.id, m.tokens["invader"])


def test_the_asyncio_client_reads_retry_after(limited_server):
    async def main():
        async with aio.RestClient(limited_server.http_url, timeout=30) as client:
            opened = [await client.create_match("paper-6x6", defender="nash") for _ in range(2)]
            try:
                with pytest.raises(TerritoryError) as e:
                    await client.create_match("paper-6x6", defender="nash")
                assert (e.value.code, e.value.http_status) == ("too_many_matches", 429)
                assert e.value.retry_after is not None and e.value.retry_after >= 1
            finally:
                for m in opened:
                    await client.close_match(m.id, m.tokens["invader"])

    asyncio.run(main())


def test_too_many_streams_of_one_token(limited_server):
    """An entrant's token holds at most four long-polls: of five at once, one is 429."""
    rest = RestClient(limited_server.http_url, timeout=30)
    # Two remote entrants: no pairing starts while only one polls, so each poll waits.
    created = rest.create_tournament(
        "paper-2x2", entrants={"a": "remote", "b": "remote"}, episodes=1, grace_ms=60000
    )
    token = created.tokens["a"]

    def poll():
        with RestClient(limited_server.http_url, timeout=30) as c:
            try:
                return c.next_match(created.id, token, wait_ms=3000)
            except TerritoryError as e:
                return e

    try:
        with ThreadPoolExecutor(5) as pool:
            answers = list(pool.map(lambda _: poll(), range(5)))
        refused = [a for a in answers if isinstance(a, TerritoryError)]
        assert len(refused) == 1, answers
        check(refused[0], rest, "too_many_streams")
        assert refused[0].retry_after is not None and refused[0].retry_after >= 1
        assert all(a.match is None for a in answers if a not in refused)
    finally:
        rest.cancel_tournament(created.id)
        rest.close()
