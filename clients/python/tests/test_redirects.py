"""Following a resource to the replica that owns it, against real servers in front of the
real one: an HTTP server that answers every request with ``307`` to the same path and
query on the real server (as a replica that does not own the resource answers), and a
gRPC server that refuses every call with UNAVAILABLE and the owner's address in its
trailing metadata. Both count what reaches them, so that the tests see which requests
went to the owner directly (the resource's owner remembered)."""

from __future__ import annotations

import asyncio
import json
import pickle
import shutil
import threading
from concurrent.futures import ThreadPoolExecutor
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Optional

import grpc
import numpy as np
import pytest

from conftest import Server
from territory_client import (
    GrpcClient,
    RestClient,
    TerritoryEnv,
    TerritoryError,
    TerritoryParallelEnv,
    TerritoryVectorEnv,
    aio,
)
from territory_client.policy import policy_document

OWNER = "r_0123456789abcdef"
ADMIN = "redirect-admin-token"
PLAN = ["right", "down"]


# ----- the fronts -----


class Front:
    """A real HTTP/1.1 server on an ephemeral port that answers every request with
    ``307 Temporary Redirect`` to ``target`` + the same path and query (itself when
    ``target`` is None: a redirect loop), ``x-territory-owner`` and the error body of
    code ``elsewhere``. ``requests`` holds (method, path, headers, body) of each."""

    def __init__(self, target: Optional[str] = None) -> None:
        self.requests: list[tuple[str, str, dict[str, str], bytes]] = []
        self._lock = threading.Lock()
        front = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def answer(self) -> None:
                n = int(self.headers.get("content-length") or 0)
                body = self.rfile.read(n) if n else b""
                headers = {k.lower(): v for k, v in self.headers.items()}
                with front._lock:
                    front.requests.append((self.command, self.path, headers, body))
                payload = json.dumps(
                    {
                        "error": {
                            "code": "elsewhere",
                            "message": f"{self.path} lives on replica {OWNER}",
                        }
                    }
                ).encode()
                self.send_response(307)
                self.send_header("location", front.target + self.path)
                self.send_header("x-territory-owner", OWNER)
                self.send_header("content-type", "application/json")
                self.send_header("content-length", str(len(payload)))
                self.end_headers()
                self.wfile.write(payload)

            do_GET = do_POST = do_PUT = do_PATCH = do_DELETE = answer

            def log_message(self, *args: object) -> None:
                pass

        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self._httpd.server_address[1]}"
        self.target = target if target is not None else self.url
        self._thread = threading.Thread(target=self._httpd.serve_forever, daemon=True)
        self._thread.start()

    def count(self) -> int:
        with self._lock:
            return len(self.requests)

    def paths(self) -> list[str]:
        with self._lock:
            return [f"{m} {p}" for m, p, _, _ in self.requests]

    def close(self) -> None:
        self._httpd.shutdown()
        self._httpd.server_close()


class GrpcFront:
    """A real gRPC server on an ephemeral port that refuses every call (unary or
    stream) with UNAVAILABLE, ``elsewhere: ...`` and the trailing metadata of a replica
    that does not own the resource, naming ``owner_grpc`` (itself when None: a loop).
    ``calls`` holds the full method name of each call."""

    def __init__(self, owner_grpc: Optional[str], owner_http: str) -> None:
        self.calls: list[str] = []
        self._lock = threading.Lock()
        self._server = grpc.server(ThreadPoolExecutor(max_workers=8))
        port = self._server.add_insecure_port("127.0.0.1:0")
        self.target = f"127.0.0.1:{port}"
        owner = owner_grpc if owner_grpc is not None else self.target
        metadata = (
            ("x-error-code", "elsewhere"),
            ("x-territory-owner", OWNER),
            ("x-territory-owner-grpc", owner),
            ("x-territory-owner-http", owner_http),
        )
        front = self

        def refuse(requests, context):
            # As a replica does, read the first message (the join or create naming the
            # resource) before refusing: a stream refused before the client's first write
            # has landed may end, in grpc.aio, as INTERNAL "Internal error from Core"
            # (the status and its metadata lost), which made the aio loop test flaky.
            next(requests, None)
            context.set_trailing_metadata(metadata)
            context.abort(grpc.StatusCode.UNAVAILABLE, f"elsewhere: it lives on replica {OWNER}")

        class Refuse(grpc.GenericRpcHandler):
            def service(self, details):
                with front._lock:
                    front.calls.append(details.method)
                return grpc.stream_stream_rpc_method_handler(refuse)

        self._server.add_generic_rpc_handlers((Refuse(),))
        self._server.start()

    def count(self) -> int:
        with self._lock:
            return len(self.calls)

    def close(self) -> None:
        self._server.stop(0)


@pytest.fixture
def front(server):
    f = Front(server.http_url)
    yield f
    f.close()


@pytest.fixture
def loop_front():
    f = Front()
    yield f
    f.close()


@pytest.fixture
def grpc_front(server):
    f = GrpcFront(server.grpc_target, server.http_url)
    yield f
    f.close()


@pytest.fixture
def grpc_loop():
    f = GrpcFront(None, "http://127.0.0.1:1")
    yield f
    f.close()


def play_episode(step) -> list:
    """Steps ``step(action)`` through one episode; returns the results."""
    results = []
    while not results or not results[-1].done:
        results.append(step(PLAN[len(results) % 2]))
        assert len(results) < 100
    return results


# ----- REST -----


def test_rest_match_played_through_a_redirecting_front(front, rest):
    with RestClient(front.url, timeout=30) as client:
        created = client.create_match("paper-6x6", defender="minimax-q", seed=7)
        # The POST and its body were sent again to the real server.
        method, path, headers, body = front.requests[0]
        assert (method, path) == ("POST", "/v1/matches")
        assert json.loads(body)["seed"] == 7 and headers["content-type"] == "application/json"
        m = rest.get_match(created.id)
        assert m.seed == 7 and m.seats["defender"].policy == "paper-6x6/defender/minimax-q"
        token = created.tokens["invader"]
        before = front.count()
        # The step needs the seat token: it reached the real server after the redirect.
        results = play_episode(lambda a: client.step(created.id, token, a))
        assert results[-1].outcome is not None
        assert front.count() == before + 1, front.paths()
        assert front.requests[before][2]["authorization"] == f"Bearer {token}"
        # A second episode and the close: the match's owner is asked directly.
        assert client.reset(created.id, token).episode == 2
        play_episode(lambda a: client.step(created.id, token, a))
        closed = client.close_match(created.id, token)
        assert closed.status == "closed" and closed.score.episodes == 2
        assert front.count() == before + 1, front.paths()
    # The same replay over the real server and the front.
    with RestClient(front.url) as client:
        assert client.replay(created.id) == rest.replay(created.id)


def test_rest_token_headers_are_sent_again(front):
    """A wrong token is refused by the real server as invalid (not missing): the
    authorization header was sent on after the redirect."""
    with RestClient(front.url) as client:
        created = client.create_match("paper-2x2", defender="nash", seed=1)
        with pytest.raises(TerritoryError) as e:
            client.step(created.id, "0123456789abcdef0123456789abcdef", "down")
        assert e.value.code == "invalid_token" and e.value.http_status == 401
        client.close_match(created.id, created.tokens["invader"])


@pytest.fixture(scope="module")
def admin_server(server, tmp_path_factory):
    """A server that requires an admin token, on a copy of the session server's database."""
    work = tmp_path_factory.mktemp("redirect-admin")
    src = server.workdir / "territory.db"
    for suffix in ("", "-wal", "-shm"):
        if (src.parent / (src.name + suffix)).exists():
            shutil.copy(src.parent / (src.name + suffix), work / ("territory.db" + suffix))
    s = Server(work, env={"TERRITORY_ADMIN_TOKEN": ADMIN})
    try:
        yield s
    finally:
        s.stop()


def test_rest_admin_token_is_sent_again(admin_server):
    f = Front(admin_server.http_url)
    try:
        with RestClient(f.url) as client:
            doc = policy_document(client.get_preset("paper-6x6").game, "invader", probabilities={})
            with pytest.raises(TerritoryError) as e:
                client.upload_policy("redirect/no-token", doc)
            assert e.value.code == "admin_token_required"
            p = client.upload_policy("redirect/admin", doc, admin_token=ADMIN)
            assert p.name == "redirect/admin"
            assert f.requests[-1][2]["x-admin-token"] == ADMIN
    finally:
        f.close()


def test_rest_redirect_loop_ends_with_elsewhere(loop_front):
    with RestClient(loop_front.url) as client:
        with pytest.raises(TerritoryError) as e:
            client.step("m_0123", "tok", "down")
    err = e.value
    assert err.code == "elsewhere" and err.http_status == 307 and err.transport == "rest"
    assert err.owner == OWNER and err.location == f"{loop_front.url}/v1/matches/m_0123/step"
    assert "3 redirects" in err.message
    # The request and three hops, each the same method, body and token.
    assert loop_front.paths() == ["POST /v1/matches/m_0123/step"] * 4
    assert {r[2]["authorization"] for r in loop_front.requests} == {"Bearer tok"}
    assert {r[3] for r in loop_front.requests} == {b'{"action": "down"}'}


def test_rest_redirect_loop_of_an_event_stream(loop_front):
    with RestClient(loop_front.url) as client:
        with pytest.raises(TerritoryError) as e:
            next(iter(client.watch_training("tj_0")))
    assert e.value.code == "elsewhere" and len(loop_front.requests) == 4


def test_rest_sticky_gymnasium_env(front):
    """An environment pays one redirect for its match, then talks to its owner."""
    env = TerritoryEnv(front.url, role="invader", opponent="minimax-q", transport="rest")
    try:
        env.reset(seed=3)
        env.step(env.action_space.sample())
        after_first = front.count()
        assert front.paths()[-1] == f"POST /v1/matches/{env.match_id}/step"
        for _ in range(150):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()  # the next episode of the same match
        match_id = env.match_id
    finally:
        env.close()  # closes the match at its owner
    assert front.count() == after_first, front.paths()[after_first:]
    with RestClient(front.url) as c:
        assert c.get_match(match_id).status == "closed"


def test_rest_sticky_parallel_env_both_seats(front):
    """Both seats step at once (one on a worker thread): each pays the first redirect
    at most once."""
    env = TerritoryParallelEnv(front.url, seats=("invader", "defender"), transport="rest")
    try:
        env.reset(seed=5)
        before = front.count()
        for _ in range(40):
            _, _, terms, truncs, _ = env.step({a: 0 for a in env.agents})
            if any(terms.values()) or any(truncs.values()):
                env.reset()
        assert front.count() - before <= 2, front.paths()[before:]
    finally:
        env.close()


def test_rest_sticky_vector_env(front):
    env = TerritoryVectorEnv(front.url, num_envs=4, transport="rest", seed=11)
    try:
        env.reset()
        env.step(np.zeros(4, dtype=np.int64))
        after_first = front.count()
        assert front.paths()[-1] == f"POST /v1/batches/{env.batch_id}/step"
        for _ in range(30):
            env.step(env.action_space.sample())
        env.reset(seed=12)  # a reset of the same batch
        env.step(env.action_space.sample())
        assert front.count() == after_first, front.paths()[after_first:]
    finally:
        env.close()


def test_rest_compete_and_events_through_a_front(front, rest):
    created = rest.create_tournament(
        "paper-6x6", entrants={"n": "nash", "me": "remote"}, episodes=2, seed=3, grace_ms=60000
    )
    with RestClient(front.url, timeout=30) as client:
        summary = client.compete(created.id, created.tokens["me"], lambda obs: 0)
        assert summary.status == "finished" and summary.episodes == 4
        events = list(client.watch_tournament(created.id))
        assert events[-1].tournament is not None and events[-1].tournament.finished
    job = rest.start_training(defender="nash", invader="random", iterations=10)
    with RestClient(front.url, timeout=30) as client:
        assert client.wait_training(job.id, timeout=60).status == "finished"


def test_aio_rest_through_a_front(front, rest):
    async def main():
        async with aio.RestClient(front.url, timeout=30) as client:
            created = await client.create_match("paper-6x6", defender="random", seed=9)
            token = created.tokens["invader"]
            before = front.count()
            results = []
            while not results or not results[-1].done:
                results.append(await client.step(created.id, token, PLAN[len(results) % 2]))
            assert front.count() == before + 1, front.paths()
            closed = await client.close_match(created.id, token)
            assert closed.status == "closed" and front.count() == before + 1
            with pytest.raises(TerritoryError) as e:
                await client.step(created.id, "0123456789abcdef0123456789abcdef", "down")
            assert e.value.code in ("invalid_token", "match_over", "match_closed"), e.value
            job = await client.start_training(defender="nash", invader="random", iterations=10)
            assert (await client.wait_training(job.id, timeout=60)).status == "finished"
        async with aio.RestClient(front.url) as client:
            return await client.get_match(created.id)

    m = asyncio.run(main())
    assert m.status == "closed"


def test_aio_rest_redirect_loop(loop_front):
    async def main():
        async with aio.RestClient(loop_front.url) as client:
            with pytest.raises(TerritoryError) as e:
                await client.get_match("m_1")
            return e.value

    err = asyncio.run(main())
    assert err.code == "elsewhere" and err.owner == OWNER and err.http_status == 307
    assert loop_front.paths() == ["GET /v1/matches/m_1"] * 4


# ----- gRPC -----


def test_grpc_unary_calls_follow_the_owner(grpc_front, rest):
    with GrpcClient(grpc_front.target, timeout=30) as client:
        presets = client.list_presets()
        assert "paper-6x6" in {p.name for p in presets}
        assert grpc_front.calls == ["/territory.v1.Games/ListPresets"]
        created = client.create_match("paper-6x6", defender="minimax-q", seed=4)
        token = created.tokens["invader"]
        before = grpc_front.count()
        # Step needs the token (metadata): it reached the owner.
        results = play_episode(lambda a: client.step(created.id, token, a))
        assert results[-1].outcome is not None
        assert client.get_match(created.id).score.episodes == 1
        assert client.close_match(created.id, token).status == "closed"
        # One redirect for the match, then its owner directly.
        assert grpc_front.calls[before:] == ["/territory.v1.Matches/Step"]
    assert rest.get_match(created.id).status == "closed"


@pytest.mark.parametrize("engine", ["h2", "grpcio"])
def test_grpc_play_stream_follows_the_owner(grpc_front, rest, engine):
    created = rest.create_match("paper-6x6", defender="minimax-q", seed=8)
    with GrpcClient(grpc_front.target, timeout=30) as client:
        session = client.play(created.id, created.tokens["invader"], engine=engine)
        assert session.role == "invader" and session.match.id == created.id
        results = play_episode(session.act)
        assert results[-1].outcome is not None
        assert session.reset().episode == 2
        assert session.close().status == "closed"
        assert grpc_front.calls == ["/territory.v1.Matches/Play"]
        # The client remembers the match's owner: its unary calls go there directly.
        assert client.get_match(created.id).status == "closed"
        assert grpc_front.calls == ["/territory.v1.Matches/Play"]


@pytest.mark.parametrize("engine", ["h2", "grpcio"])
def test_grpc_batch_stream_follows_the_owner(grpc_front, engine):
    with GrpcClient(grpc_front.target, timeout=30) as client:
        with client.play_batch(num_matches=3, opponent="random", seed=5, engine=engine) as s:
            for _ in range(20):
                s.step(np.zeros(3, dtype=np.int64))
            batch_id = s.batch_id
            assert client.get_batch(batch_id).steps == 20
            assert s.close().id == batch_id
        assert grpc_front.calls == ["/territory.v1.Batches/PlayBatch"]


def test_grpc_compete_and_watch_follow_the_owner(grpc_front, rest):
    created = rest.create_tournament(
        "paper-6x6", entrants={"n": "nash", "me": "remote"}, episodes=2, seed=5, grace_ms=60000
    )
    with GrpcClient(grpc_front.target, timeout=30) as client:
        summary = client.compete(created.id, created.tokens["me"], lambda obs: 0)
        assert summary.status == "finished" and summary.episodes == 4
        assert grpc_front.calls[0] == "/territory.v1.Tournaments/Compete"
        events = list(client.watch_tournament(created.id))
        assert events[-1].tournament is not None and events[-1].tournament.finished
        job = client.start_training(defender="nash", invader="random", iterations=10)
        assert client.wait_training(job.id, timeout=60).status == "finished"
        assert "/territory.v1.Trainings/WatchTraining" in grpc_front.calls


def test_grpc_envs_follow_the_owner(grpc_front):
    env = TerritoryEnv(grpc_front.target, role="invader", opponent="random", transport="grpc")
    try:
        env.reset(seed=2)
        for _ in range(30):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
    finally:
        env.close()
    assert grpc_front.calls.count("/territory.v1.Matches/Play") == 1
    before = grpc_front.count()
    env = TerritoryEnv(grpc_front.target, role="invader", opponent="random", transport="grpc-unary")
    try:
        env.reset(seed=2)
        for _ in range(30):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
    finally:
        env.close()
    # get_preset, create_match and the first step of the match: once each.
    assert grpc_front.calls[before:] == [
        "/territory.v1.Games/GetPreset",
        "/territory.v1.Matches/CreateMatch",
        "/territory.v1.Matches/Step",
    ]
    with TerritoryVectorEnv(grpc_front.target, num_envs=4, transport="grpc", seed=1) as venv:
        venv.reset()
        for _ in range(20):
            venv.step(venv.action_space.sample())
    assert grpc_front.calls.count("/territory.v1.Batches/PlayBatch") == 1


def test_grpc_redirect_loop_ends_with_elsewhere(grpc_loop):
    with GrpcClient(grpc_loop.target, timeout=10) as client:
        with pytest.raises(TerritoryError) as e:
            client.get_match("m_1")
        err = e.value
        assert err.code == "elsewhere" and err.grpc_status == "UNAVAILABLE"
        assert err.owner == OWNER and err.location == grpc_loop.target
        assert grpc_loop.calls == ["/territory.v1.Matches/GetMatch"] * 2  # retried once
        for engine in ("h2", "grpcio"):
            with pytest.raises(TerritoryError) as e:
                client.play("m_1", "tok", engine=engine)
            assert e.value.code == "elsewhere" and e.value.transport == "stream"
        assert grpc_loop.calls[2:] == ["/territory.v1.Matches/Play"] * 4


def test_aio_grpc_follows_the_owner(grpc_front, rest):
    created = rest.create_match("paper-6x6", defender="random", seed=6)
    token = created.tokens["invader"]
    other = rest.create_tournament(
        "paper-6x6", entrants={"n": "nash", "me": "remote"}, episodes=1, seed=2, grace_ms=60000
    )

    async def main():
        async with aio.GrpcClient(grpc_front.target, timeout=30) as client:
            presets = await client.list_presets()
            assert "paper-6x6" in {p.name for p in presets}
            session = await client.play(created.id, token)
            result = await session.act("right")
            while not result.done:
                result = await session.act(PLAN[result.observation.step % 2])
            await session.close()
            assert (await client.get_match(created.id)).status == "closed"
            summary = await client.compete(other.id, other.tokens["me"], lambda obs: 0)
            assert summary.status == "finished"
            events = [ev async for ev in client.watch_tournament(other.id)]
            assert events[-1].tournament.finished

    asyncio.run(main())
    # The match's GetMatch went to its owner (known from its Play stream); those of the
    # tournament's matches (read once each at their end) were redirected.
    assert grpc_front.calls[:3] == [
        "/territory.v1.Games/ListPresets",
        "/territory.v1.Matches/Play",
        "/territory.v1.Tournaments/Compete",
    ]
    assert set(grpc_front.calls[3:]) == {"/territory.v1.Matches/GetMatch"}


def test_aio_grpc_redirect_loop(grpc_loop):
    async def main():
        async with aio.GrpcClient(grpc_loop.target, timeout=10) as client:
            errors = []
            for call in (client.get_match("m_1"), client.play("m_1", "tok")):
                with pytest.raises(TerritoryError) as e:
                    await call
                errors.append(e.value)
            return errors

    unary, stream = asyncio.run(main())
    assert unary.code == stream.code == "elsewhere"
    assert unary.location == grpc_loop.target and unary.owner == OWNER
    assert (
        grpc_loop.calls
        == ["/territory.v1.Matches/GetMatch"] * 2 + ["/territory.v1.Matches/Play"] * 2
    )


def test_elsewhere_errors_pickle():
    e = TerritoryError(
        "elsewhere", "m", http_status=307, transport="rest", owner=OWNER, location="http://x/"
    )
    back = pickle.loads(pickle.dumps(e))
    assert (back.code, back.owner, back.location, back.http_status) == (
        "elsewhere",
        OWNER,
        "http://x/",
        307,
    )
