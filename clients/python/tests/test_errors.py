"""Errors: one exception type, the server's code, the transport's status."""

from __future__ import annotations

import asyncio
import contextlib
import json
import pickle
import socket
import time
import urllib.error
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable, Optional, Union

import grpc
import pytest

from conftest import Server
from territory_client import (
    ArgumentError,
    GrpcClient,
    Learner,
    RestClient,
    TerritoryError,
    aio,
    connect,
)
from territory_client.address import not_rest_error, speaks_only_http2
from territory_client.errors import HTTP_STATUS_OF_GRPC, parse_retry_after
from territory_client.grpc_client import rpc_error

def check(e: TerritoryError, client, code: str) -> None:
    """``e`` is ``code`` with the statuses of its row in the error table (TABLE, below)."""
    assert isinstance(e, TerritoryError)
    assert e.code == code, e
    assert e.message and code not in e.message.split(":")[0]
    assert str(e).startswith(f"{code}: ")
    http, grpc = EXPECTED[code].http, EXPECTED[code].grpc
    if client.transport == "rest":
        assert (e.http_status, e.grpc_status, e.transport) == (http, None, "rest")
        assert e.status == http
    else:
        assert (e.grpc_status, e.http_status, e.transport) == (grpc, None, "grpc")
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
    # gRPC has no value for it: refused before it is sent, under the server's code and status.
    check(e.value, client, "unknown_action")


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


NOT_A_NAME = (3, None, {"action": "right"}, 2.0, True)


def not_a_name_message(value: object) -> str:
    return (
        f"unknown action {value!r}: an action is one of up, down, left, right or stay "
        "(integers are action indices in a batch only)"
    )


def check_not_a_name(e: TerritoryError, transport: str, value: object) -> None:
    """A match step's action that is no action name: ``unknown_action`` before sending,
    with the status the server gives that code (REST 400, gRPC INVALID_ARGUMENT)."""
    assert type(e) is TerritoryError, repr(e)
    assert (e.code, e.message, e.transport) == ("unknown_action", not_a_name_message(value), transport)
    assert e.status == 400
    if transport == "rest":
        assert (e.http_status, e.grpc_status) == (400, None)
    else:
        assert (e.http_status, e.grpc_status) == (None, "INVALID_ARGUMENT")


def test_a_step_action_that_is_not_a_name_is_unknown_action_in_every_client(server):
    """A match step's action is a name; an integer is an action index in a batch step only.
    Every Python client refuses any other value before sending, with the same error."""
    sync = [RestClient(server.http_url, timeout=30), GrpcClient(server.grpc_target, timeout=30)]
    try:
        for c in sync:
            m = c.create_match("paper-6x6", defender="nash", seed=1)
            token = m.tokens["invader"]
            for value in NOT_A_NAME:
                with pytest.raises(TerritoryError) as e:
                    c.step(m.id, token, value)
                check_not_a_name(e.value, c.transport, value)
            if c.transport == "grpc":
                session = c.play(m.id, token)
                for value in NOT_A_NAME:
                    for act in (session.act, session.act_raw):
                        with pytest.raises(TerritoryError) as e:
                            act(value)
                        check_not_a_name(e.value, "stream", value)
                assert session.act("right").observation.step == 1  # nothing had moved
                session.close()  # closes the match
            else:
                assert c.step(m.id, token, "right").observation.step == 1  # nothing had moved
                c.close_match(m.id, token)
    finally:
        for c in sync:
            c.close()

    async def main():
        for c in (aio.RestClient(server.http_url), aio.GrpcClient(server.grpc_target)):
            async with c:
                m = await c.create_match("paper-6x6", defender="nash", seed=1)
                token = m.tokens["invader"]
                for value in NOT_A_NAME:
                    with pytest.raises(TerritoryError) as e:
                        await c.step(m.id, token, value)
                    check_not_a_name(e.value, c.transport, value)
                if c.transport == "grpc":
                    session = await c.play(m.id, token)
                    for value in NOT_A_NAME:
                        with pytest.raises(TerritoryError) as e:
                            await session.act(value)
                        check_not_a_name(e.value, "stream", value)
                    assert (await session.act("right")).observation.step == 1
                    await session.close()  # closes the match
                else:
                    assert (await c.step(m.id, token, "right")).observation.step == 1
                    await c.close_match(m.id, token)

    asyncio.run(main())


def test_an_unknown_action_name_over_grpc_has_the_rest_status_and_message(rest, grpc_client):
    """gRPC has no value for a word that is no action, so the client refuses it before
    sending: under the server's code, with INVALID_ARGUMENT (400) and REST's message."""
    messages = []
    for c in (rest, grpc_client):
        m = c.create_match("paper-6x6", defender="nash", seed=1)
        with pytest.raises(TerritoryError) as e:
            c.step(m.id, m.tokens["invader"], "jump")
        assert (e.value.code, e.value.status) == ("unknown_action", 400)
        if c.transport == "grpc":
            assert e.value.grpc_status == "INVALID_ARGUMENT"
        messages.append(e.value.message)
        c.close_match(m.id, m.tokens["invader"])
    assert messages[0] == messages[1], messages


# ----- the error table -----------------------------------------------------------------
#
# Every code the server can send (the ErrorCode schema of /openapi.json): its REST status,
# its gRPC status, and how a client provokes it over each transport, or why a client test
# cannot. A provoking function takes the client and the server's Ctx and must raise.

ADMIN = "table-admin-token"
GRID = {"width": 3, "height": 3, "invader_start": [0, 0], "defender_start": [2, 2]}


@dataclass(frozen=True)
class Ctx:
    """What a provoking function may use: the admin token its server wants (None: none)."""

    admin: Optional[str]
    http_url: str


Provoke = Callable[[Any, Ctx], object]


@dataclass(frozen=True)
class Row:
    code: str
    #: The REST status of the provoked fault (a code may have others: invalid_spec is 400
    #: for a malformed spec, 422 for a well-formed one against a rule; unknown_preset 404
    #: for a preset's route, 400 in a body). None: the code is not sent over REST.
    http: Optional[int]
    #: The gRPC status name; over gRPC ``status`` is HTTP_STATUS_OF_GRPC of it. None: the
    #: code is not sent over gRPC.
    grpc: Optional[str]
    #: How to provoke it over REST / over gRPC, or a one-line reason a client cannot.
    rest: Union[Provoke, str]
    grpc_: Union[Provoke, str]
    #: "server": the session's server; "strict": one with an admin token and low limits.
    on: str = "server"


def both(f: Provoke) -> dict:
    return {"rest": f, "grpc_": f}


def neither(reason: str) -> dict:
    return {"rest": reason, "grpc_": reason}


def _open(c, seed: int = 1, **kw):
    return c.create_match("paper-6x6", defender="nash", seed=seed, **kw)


def _closing(c, m, f):
    try:
        return f()
    finally:
        with contextlib.suppress(TerritoryError):
            c.close_match(m.id, m.tokens.get("invader") or m.tokens["defender"])


def _in_match(f):
    """A provocation in a fresh match against the Nash defender, closed afterwards."""

    def provoke(c, ctx):
        m = _open(c)
        return _closing(c, m, lambda: f(c, m, m.tokens["invader"]))

    return provoke


def _swallow(f):
    try:
        return f()
    except TerritoryError as e:
        return e


def _two_remote(f):
    """A provocation while the invader's step waits for the defender (two remote seats)."""

    def provoke(c, ctx):
        m = c.create_match("paper-6x6", seed=1)
        pool = ThreadPoolExecutor(1)
        pool.submit(_swallow, lambda: c.step(m.id, m.tokens["invader"], "right"))
        time.sleep(0.3)
        try:
            return f(c, m)
        finally:
            with contextlib.suppress(TerritoryError):
                c.close_match(m.id, m.tokens["defender"])
            pool.shutdown(wait=True)

    return provoke


def _episode_over(c, m, token):
    while not c.step(m.id, token, "down").done:
        pass
    return c.step(m.id, token, "down")


def _match_over(c, ctx):
    m = _open(c)
    c.close_match(m.id, m.tokens["invader"])
    return c.step(m.id, m.tokens["invader"], "down")


def _wrong_token(c, ctx):
    m, other = _open(c), _open(c, seed=2)
    try:
        return _closing(c, m, lambda: c.step(m.id, other.tokens["invader"], "down"))
    finally:
        c.close_match(other.id, other.tokens["invader"])


def _batch(f):
    def provoke(c, ctx):
        session = c.play_batch("paper-6x6", num_matches=2, opponent="random", seed=1)
        try:
            return f(session)
        finally:
            with contextlib.suppress(TerritoryError):
                session.close()

    return provoke


def _a_policy_document(c):
    return dict(c.get_policy("paper-2x2/invader/nash").document)


def _upload(name, document=None, admin=True):
    def provoke(c, ctx):
        doc = _a_policy_document(c) if document is None else document
        return c.upload_policy(name, doc, admin_token=ctx.admin if admin else None)

    return provoke


def _policy_exists(c, ctx):
    name = f"table/policy-exists/{c.transport}/{time.monotonic_ns()}"
    doc = _a_policy_document(c)
    c.upload_policy(name, doc, admin_token=ctx.admin)
    return c.upload_policy(name, doc, admin_token=ctx.admin)


def _tournament(**kw):
    def provoke(c, ctx):
        kw.setdefault("entrants", {"a": "nash", "b": "random"})
        return c.create_tournament(kw.pop("preset", "paper-6x6"), admin_token=ctx.admin, **kw)

    return provoke


def _training(**kw):
    def provoke(c, ctx):
        args = {"defender": "minimax-q", "invader": "random", "iterations": 10, **kw}
        return c.start_training(args.pop("preset", "paper-2x2"), admin_token=ctx.admin, **args)

    return provoke


def _until(what, done, timeout=15.0):
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, f"{what} within {timeout} s"
        time.sleep(0.05)


def _tournament_over(c, ctx):
    t = c.create_tournament(
        "paper-2x2", entrants={"a": "remote", "b": "nash"}, episodes=1, admin_token=ctx.admin
    )
    c.cancel_tournament(t.id, admin_token=ctx.admin)
    _until("cancelled", lambda: c.get_tournament(t.id).status == "cancelled")
    return c.cancel_tournament(t.id, admin_token=ctx.admin)


def _too_many_matches(c, ctx):  # the strict server takes two open matches
    opened = [_open(c) for _ in range(2)]
    try:
        return _open(c)
    finally:
        for m in opened:
            c.close_match(m.id, m.tokens["invader"])


def _too_many_trainings(c, ctx):  # the strict server: one training per client address
    long = {"defender": "minimax-q", "invader": "random", "iterations": 10**8}
    t = c.start_training("paper-2x2", admin_token=ctx.admin, **long)
    try:
        return c.start_training("paper-2x2", admin_token=ctx.admin, **long)
    finally:
        c.cancel_training(t.id, admin_token=ctx.admin)
        _until("cancelled", lambda: c.get_training(t.id).finished)


def _too_many_tournaments(c, ctx):  # the strict server: one tournament per client address
    remote = {"a": "remote", "b": "remote"}
    t = c.create_tournament("paper-2x2", entrants=remote, grace_ms=60000, admin_token=ctx.admin)
    try:
        return c.create_tournament("paper-2x2", entrants=remote, admin_token=ctx.admin)
    finally:
        c.cancel_tournament(t.id, admin_token=ctx.admin)
        _until("cancelled", lambda: c.get_tournament(t.id).status == "cancelled")


_SOLVES = iter(range(1, 10**6))


def _a_new_game():
    """A custom game the server has not solved: the territory's column differs each call."""
    n = next(_SOLVES)
    return {"width": 2 + n, "height": 3, "territory": [n, 1], "invader_start": [0, 0], "defender_start": [1 + n, 2]}


def _too_many_solves(c, ctx):  # the strict server: one new solution a minute per client address
    c.solution(None, game=_a_new_game())  # over gRPC, after REST's, already over the limit
    return c.solution(None, game=_a_new_game())


def _too_many_streams_rest(c, ctx):
    """An entrant's token holds at most four long-polls: of five at once, one is refused."""
    t = c.create_tournament(
        "paper-2x2", entrants={"a": "remote", "b": "remote"}, episodes=1, grace_ms=60000
    )

    def poll():
        with RestClient(ctx.http_url, timeout=30) as other:
            return _swallow(lambda: other.next_match(t.id, t.tokens["a"], wait_ms=2000))

    try:
        with ThreadPoolExecutor(5) as pool:
            answers = list(pool.map(lambda _: poll(), range(5)))
    finally:
        c.cancel_tournament(t.id)
    refused = [a for a in answers if isinstance(a, TerritoryError)]
    assert len(refused) == 1, answers
    raise refused[0]


DM_ENV = "dm_env_rpc only (the Environment service): the clients do not speak dm_env_rpc; tests/test_dm_env_rpc.py"
STREAM_PROTOCOL = "a Play/PlayBatch/Compete stream message out of protocol order: the clients' stream sessions never send one"
GRPC_ONLY = "gRPC only: " + STREAM_PROTOCOL

TABLE = [
    Row("action_pending", 409, "FAILED_PRECONDITION", **both(_two_remote(lambda c, m: c.step(m.id, m.tokens["invader"], "right")))),
    Row("admin_token_required", 401, "UNAUTHENTICATED", **both(_upload("table/no-admin", admin=False)), on="strict"),
    Row("already_exists", 409, "ALREADY_EXISTS", **neither("a storage conflict that one replica's requests do not reach (a policy name taken is policy_exists)")),
    Row("already_joined", None, "INVALID_ARGUMENT", rest="gRPC only: a stream's second join", grpc_=STREAM_PROTOCOL),
    Row("bad_admin_token", 403, "PERMISSION_DENIED", rest=lambda c, ctx: c.upload_policy("table/bad-admin", _a_policy_document(c), admin_token="wrong"), grpc_=lambda c, ctx: c.upload_policy("table/bad-admin", _a_policy_document(c), admin_token="wrong"), on="strict"),
    Row("bad_authorization", 401, "UNAUTHENTICATED", **neither("an authorization that is not `Bearer <token>`: the clients always send that form")),
    Row("batch_not_found", 404, "NOT_FOUND", **both(lambda c, ctx: c.get_batch("b_0000000000000000"))),
    Row("batch_size_mismatch", 422, "INVALID_ARGUMENT", **both(_batch(lambda s: s.step([0])))),
    Row("body_too_large", 413, "INVALID_ARGUMENT", rest=lambda c, ctx: c.create_match(None, game={**GRID, "territory": [1, 1], "pad": "x" * 100_000}, defender="nash"), grpc_="a stream message past the size limit; a unary request past gRPC's 4 MiB is OUT_OF_RANGE from the transport, with no code"),
    Row("cancelled", None, None, **neither("listed, but no request is answered with it: the server constructs no error of this code")),
    Row("duplicate_entrant", 422, "INVALID_ARGUMENT", **both(_tournament(entrants=[{"name": "a", "policy": "nash"}, {"name": "a", "policy": "random"}]))),
    Row("elsewhere", 307, "UNAVAILABLE", **neither("needs a second replica (tests/test_replicas.py), and the clients follow the redirect themselves")),
    Row("empty_request", None, "INVALID_ARGUMENT", rest="gRPC only: a stream request that sets no field", grpc_=STREAM_PROTOCOL),
    Row("episode_over", 409, "FAILED_PRECONDITION", **both(_in_match(_episode_over))),
    Row("game_too_large", 413, "INVALID_ARGUMENT", **both(lambda c, ctx: c.solution(None, game={"width": 60, "height": 60, "territory": [1, 1], "invader_start": [0, 0], "defender_start": [59, 59]}))),
    Row("illegal_action", 422, "INVALID_ARGUMENT", **both(_in_match(lambda c, m, t: c.step(m.id, t, "stay")))),
    Row("internal", 500, "INTERNAL", **neither("a fault of the server")),
    Row("interrupted", 503, "UNAVAILABLE", **neither("the server stopping while the request runs")),
    Row("invalid_batch_size", 400, "INVALID_ARGUMENT", **both(lambda c, ctx: c.play_batch("paper-6x6", num_matches=0))),
    Row("invalid_deadline", 400, "INVALID_ARGUMENT", **both(lambda c, ctx: _open(c, move_deadline_ms=10**9))),
    Row("invalid_entrant", 400, "INVALID_ARGUMENT", **both(_tournament(entrants=[{"name": "a", "policy": "nash"}, {"name": "", "policy": "random"}]))),
    Row("invalid_episodes", 400, "INVALID_ARGUMENT", **both(_tournament(episodes=0))),
    Row("invalid_eval_episodes", 400, "INVALID_ARGUMENT", **both(_training(eval_every=10, eval_episodes=0))),
    Row("invalid_eval_every", 422, "INVALID_ARGUMENT", **both(_training(iterations=100_000, eval_every=1))),
    Row("invalid_grace", 400, "INVALID_ARGUMENT", **both(_tournament(grace_ms=10**9))),
    Row("invalid_iterations", 400, "INVALID_ARGUMENT", **both(_training(iterations=0))),
    Row("invalid_learner", 422, "INVALID_ARGUMENT", **both(_training(defender=Learner("wolf-phc", {"no_such_parameter": 1})))),
    Row("invalid_name", 400, "INVALID_ARGUMENT", **both(_upload("bad\nname"))),
    Row("invalid_opponents", 422, "INVALID_ARGUMENT", **both(lambda c, ctx: c.play_batch("paper-6x6", num_matches=2, opponent=["random"] * 3))),
    Row("invalid_policy", 400, "INVALID_ARGUMENT", **both(_upload("table/invalid-policy", {"hello": 1}))),
    Row("invalid_request", 400, "INVALID_ARGUMENT", **both(lambda c, ctx: c.list_matches(0))),
    Row("invalid_setting", None, "INVALID_ARGUMENT", **neither(DM_ENV)),
    Row("invalid_tensor", None, "INVALID_ARGUMENT", **neither(DM_ENV)),
    Row("invalid_spec", 422, "INVALID_ARGUMENT", **both(lambda c, ctx: c.create_match(None, game={**GRID, "territory": [5, 5]}, defender="remote"))),
    Row("invalid_token", 401, "UNAUTHENTICATED", **both(_in_match(lambda c, m, t: c.step(m.id, "0123456789abcdef0123456789abcdef", "down")))),
    Row("join_first", None, "INVALID_ARGUMENT", rest="gRPC only: a stream whose first request is not a join", grpc_=STREAM_PROTOCOL),
    Row("malformed_json", 400, None, rest="a body that is not JSON: the client always sends JSON", grpc_="REST only: gRPC bodies are protobuf"),
    Row("match_closed", 503, "UNAVAILABLE", **neither("a waiting step whose match is dropped from memory under it: closing the match answers the waiting step match_over")),
    Row("match_not_found", 404, "NOT_FOUND", **both(lambda c, ctx: c.get_match("m_0000000000000000"))),
    Row("match_over", 409, "FAILED_PRECONDITION", **both(_match_over)),
    Row("method_not_allowed", 405, None, rest="a method a route does not take: the client sends each route's own", grpc_="REST only: a gRPC method is its path"),
    Row("missing_token", 401, "UNAUTHENTICATED", **both(_in_match(lambda c, m, t: c.step(m.id, "", "down")))),
    Row("move_pending", 409, "FAILED_PRECONDITION", **both(_two_remote(lambda c, m: c.reset(m.id, m.tokens["defender"])))),
    Row("no_remote_seat", 422, "INVALID_ARGUMENT", **both(lambda c, ctx: c.create_match("paper-6x6", invader="nash", defender="nash"))),
    Row("not_found", 404, "NOT_FOUND", rest=lambda c, ctx: c.get_policy(""), grpc_="REST only, a path no route serves (an empty name); gRPC answers the resource's own code (policy_not_found)"),
    Row("not_ready", 503, "UNAVAILABLE", **neither("the server starting or stopping")),
    Row("not_joined", None, "FAILED_PRECONDITION", **neither(DM_ENV)),
    Row("not_world_member", None, "PERMISSION_DENIED", **neither(DM_ENV)),
    Row("policy_exists", 409, "ALREADY_EXISTS", **both(_policy_exists)),
    Row("policy_mismatch", 422, "INVALID_ARGUMENT", **both(lambda c, ctx: c.create_match("paper-6x6", invader="paper-2x2/invader/nash"))),
    Row("policy_not_found", 404, "NOT_FOUND", **both(lambda c, ctx: c.get_policy("no-such-policy"))),
    Row("request_timeout", 503, "UNAVAILABLE", **neither("no reply within the server's request time limit (minutes)")),
    Row("seat_taken", None, "FAILED_PRECONDITION", **neither(DM_ENV)),
    Row("shutting_down", 503, "UNAVAILABLE", **neither("the server stopping")),
    Row("stale_step", 409, "FAILED_PRECONDITION", **both(_in_match(lambda c, m, t: c.step(m.id, t, "down", expected_step=5)))),
    Row("too_few_entrants", 400, "INVALID_ARGUMENT", **both(_tournament(entrants={"a": "nash"}))),
    Row("too_many_connections", 503, "UNAVAILABLE", **neither("a connection limit low enough to trip also refuses the test's own connections to that server")),
    Row("too_many_entrants", 400, "INVALID_ARGUMENT", **both(_tournament(entrants={f"e{i}": "random" for i in range(200)}))),
    Row("too_many_matches", 429, "RESOURCE_EXHAUSTED", **both(_too_many_matches), on="strict"),
    Row("too_many_solves", 429, "RESOURCE_EXHAUSTED", **both(_too_many_solves), on="strict"),
    Row("too_many_streams", 429, "RESOURCE_EXHAUSTED", rest=_too_many_streams_rest, grpc_="a token's streams over gRPC are Compete streams, each held by compete() until the tournament ends"),
    Row("too_many_tournaments", 429, "RESOURCE_EXHAUSTED", **both(_too_many_tournaments), on="strict"),
    Row("too_many_trainings", 429, "RESOURCE_EXHAUSTED", **both(_too_many_trainings), on="strict"),
    Row("tournament_not_found", 404, "NOT_FOUND", **both(lambda c, ctx: c.get_tournament("tr_0000000000000000"))),
    Row("tournament_over", 409, "FAILED_PRECONDITION", **both(_tournament_over)),
    Row("tournament_resuming", 503, "UNAVAILABLE", **neither("a second replica taking over a tournament whose coordinator is gone (tests/test_replicas.py)")),
    Row("tournament_too_large", 422, "INVALID_ARGUMENT", **both(_tournament(entrants={f"e{i}": "random" for i in range(30)}, episodes=100_000))),
    Row("training_not_found", 404, "NOT_FOUND", **both(lambda c, ctx: c.get_training("t_0000000000000000"))),
    Row("training_queue_full", 429, "RESOURCE_EXHAUSTED", **neither("the training queue (workers + 8) full: that many long trainings would take the test machine's cores")),
    Row("unknown_action", 400, "INVALID_ARGUMENT", **both(_in_match(lambda c, m, t: c.step(m.id, t, "jump")))),
    Row("unknown_preset", 404, "NOT_FOUND", **both(lambda c, ctx: c.get_preset("paper-9x9"))),
    Row("world_in_use", None, "FAILED_PRECONDITION", **neither(DM_ENV)),
    Row("world_not_found", None, "NOT_FOUND", **neither(DM_ENV)),
    Row("wrong_token", 403, "PERMISSION_DENIED", **both(_wrong_token)),
]
EXPECTED = {row.code: row for row in TABLE}


@pytest.fixture(scope="module")
def strict_server(tmp_path_factory):
    """A server with an admin token and low limits: two open matches, one training, one
    tournament and one new solution a minute per client address."""
    s = Server(
        tmp_path_factory.mktemp("strict"),
        "--admin-token", ADMIN,
        "--max-open-matches", "2",
        "--max-trainings-per-address", "1",
        "--max-tournaments-per-address", "1",
        "--max-solves-per-address", "1",
    )
    try:
        yield s
    finally:
        s.stop()


def test_the_error_table_has_every_code_of_the_server_and_no_other(server):
    """The ErrorCode schema of /openapi.json lists every code the server can send: the
    table has a row for each, and none for a code the server no longer has."""
    with urllib.request.urlopen(f"{server.http_url}/openapi.json", timeout=30) as r:
        document = json.load(r)
    codes = document["components"]["schemas"]["ErrorCode"]["enum"]
    assert len(codes) == len(set(codes))
    assert sorted(EXPECTED) == sorted(r.code for r in TABLE), "one row a code"
    missing = sorted(set(codes) - set(EXPECTED))
    stale = sorted(set(EXPECTED) - set(codes))
    assert not missing, f"codes of the server without a row: {missing}"
    assert not stale, f"rows of codes the server no longer has: {stale}"
    for row in TABLE:
        assert row.grpc is None or row.grpc in HTTP_STATUS_OF_GRPC, row
        for how in (row.rest, row.grpc_):
            assert callable(how) or (isinstance(how, str) and how), row
        if callable(row.rest):
            assert row.http is not None, row
        if callable(row.grpc_):
            assert row.grpc is not None, row


def _provoked(row: Row, transport: str, client, ctx: Ctx) -> TerritoryError:
    provoke = row.rest if transport == "rest" else row.grpc_
    with pytest.raises(TerritoryError) as e:
        provoke(client, ctx)
    return e.value


@pytest.mark.parametrize("row", [r for r in TABLE if callable(r.rest) or callable(r.grpc_)], ids=lambda r: r.code)
def test_each_error_of_the_table_over_both_transports(row, server, strict_server):
    """Each provokable row, provoked through the client over REST and over gRPC: the code,
    the status, the transport's own status, and the same code over both."""
    s = strict_server if row.on == "strict" else server
    ctx = Ctx(admin=ADMIN if row.on == "strict" else None, http_url=s.http_url)
    got = {}
    for transport, url in (("rest", s.http_url), ("grpc", s.grpc_target)):
        if not callable(row.rest if transport == "rest" else row.grpc_):
            continue
        with connect(url, transport=transport, timeout=30) as client:
            e = _provoked(row, transport, client, ctx)
        assert isinstance(e, TerritoryError) and not isinstance(e, ArgumentError), repr(e)
        assert e.code == row.code, f"{transport}: {e!r}"
        assert e.message and not e.message.startswith(f"{row.code}:")
        assert str(e).startswith(f"{row.code}: ")
        if transport == "rest":
            assert (e.http_status, e.grpc_status, e.transport) == (row.http, None, "rest"), repr(e)
            assert e.status == row.http
        else:
            assert (e.grpc_status, e.http_status) == (row.grpc, None), repr(e)
            assert e.transport in ("grpc", "stream"), e.transport
            assert e.status == HTTP_STATUS_OF_GRPC[row.grpc]
        if e.status == 429:
            assert e.retry_after is not None and e.retry_after >= 1, repr(e)
        else:
            assert e.retry_after is None, "only a limit says when to retry"
        got[transport] = e.code
    assert len(set(got.values())) == 1, got


BIG_GAME = {"width": 3, "height": 3, "territory": [1, 1], "invader_start": [0, 0], "defender_start": [2, 2]}


@pytest.mark.parametrize("size", [1_000_000, 5_300_000, 20_000_000])
def test_a_body_far_past_the_limit_is_body_too_large(server, size):
    """The server answers 413 and closes the connection without reading a body far past its
    limit: the client reads that answer (``body_too_large``) although sending the rest of
    the body failed, on a fresh connection and on a kept-alive one, not ``wrong_port``;
    and the connection after it works."""
    game = {**BIG_GAME, "pad": "x" * size}
    with RestClient(server.http_url, timeout=30) as c:
        for connection in ("fresh", "kept alive"):
            if connection == "kept alive":
                c.list_presets()
            with pytest.raises(TerritoryError) as e:
                c.create_match(None, game=game, defender="nash")
            assert (e.value.code, e.value.http_status) == ("body_too_large", 413), f"{connection}: {e.value!r}"
            assert "65536 bytes" in e.value.message, e.value.message
        assert c.list_presets()

    async def main():
        async with aio.RestClient(server.http_url, timeout=30) as c:
            for connection in ("fresh", "kept alive"):
                if connection == "kept alive":
                    await c.list_presets()
                with pytest.raises(TerritoryError) as e:
                    await c.create_match(None, game=game, defender="nash")
                assert (e.value.code, e.value.http_status) == ("body_too_large", 413), f"asyncio, {connection}: {e.value!r}"
            assert await c.list_presets()

    asyncio.run(main())


def test_a_body_the_server_stopped_reading_without_an_answer_says_it_is_too_large(server):
    """Where the 413 could not be read (the connection reset first), the error says that
    the body is most likely too large for the server, not that the port is the gRPC one:
    the REST port answers the HTTP/2 preface as well, and HTTP/1.1 too."""
    host, port = server.http.rsplit(":", 1)
    grpc_host, grpc_port = server.grpc_target.rsplit(":", 1)
    assert not speaks_only_http2(host, int(port)) and speaks_only_http2(grpc_host, int(grpc_port))
    e = not_rest_error(f"POST {server.http_url}/v1/matches", host, int(port), BrokenPipeError(32, "Broken pipe"), 5_300_000)
    assert e.code == "connection_failed", e
    assert "5300000 bytes" in e.message and "too large" in e.message and "body_too_large" in e.message, e.message
    small = not_rest_error(f"POST {server.http_url}/v1/matches", host, int(port), BrokenPipeError(32, "Broken pipe"), 100)
    assert small.code == "connection_failed" and "too large" not in small.message, small.message


def test_a_big_body_sent_to_the_grpc_port_is_still_wrong_port(server):
    """A REST request with a body the gRPC port stops reading is ``wrong_port``, as a small one."""
    with RestClient(server.grpc_target, timeout=30) as c:
        with pytest.raises(TerritoryError) as e:
            c.create_match(None, game={**BIG_GAME, "pad": "x" * 5_300_000}, defender="nash")
        assert e.value.code == "wrong_port" and "gRPC port" in e.value.message, repr(e.value)

    async def main():
        async with aio.RestClient(server.grpc_target, timeout=30) as c:
            with pytest.raises(TerritoryError) as e:
                await c.create_match(None, game={**BIG_GAME, "pad": "x" * 5_300_000}, defender="nash")
            assert e.value.code == "wrong_port" and "gRPC port" in e.value.message, repr(e.value)

    asyncio.run(main())


def test_the_rest_server_refuses_an_integer_action_as_the_clients_do(rest):
    """The clients' refusal of ``{"action": 3}`` is the server's own answer to it: the REST
    server says ``unknown_action``, 400, with the same message after the field's name."""
    m = rest.create_match("paper-6x6", defender="nash", seed=1)
    token = m.tokens["invader"]
    try:
        with pytest.raises(TerritoryError) as client_side:
            rest.step(m.id, token, 3)
        request = urllib.request.Request(
            f"{rest.url}/v1/matches/{m.id}/step",
            data=b'{"action": 3}',
            headers={"content-type": "application/json", "authorization": f"Bearer {token}"},
            method="POST",
        )
        with pytest.raises(urllib.error.HTTPError) as raw:
            urllib.request.urlopen(request, timeout=30)
        assert raw.value.code == 400
        error = json.load(raw.value)["error"]
        assert error["code"] == client_side.value.code == "unknown_action", error
        assert error["message"] == f"`action`: {client_side.value.message}", error
    finally:
        rest.close_match(m.id, token)
