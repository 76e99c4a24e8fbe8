"""Following a resource to its owner between REAL replicas: two ``territory serve``
processes (A and B) on one fresh PostgreSQL database per test. What lives in A's memory
(a match with a remote seat, a batch, a tournament's coordination) is created with a
client of A, then played with a client of B only: B answers 307 (REST) or UNAVAILABLE
(gRPC) naming A, the client follows it with the seat or entrant token, and sends the
resource's later requests to A directly. Each replica's ``/metrics`` counts the
requests it answered by route and status, so the tests see what reached B and what A
served. The last test kills A (SIGKILL) while an entrant competes through B: ``compete``
rides through B's takeover of the tournament (each transport, blocking and asyncio).

PostgreSQL: ``TERRITORY_TEST_POSTGRES`` (default ``postgres://postgres@127.0.0.1:5432``,
trust auth) with ``psql`` and ``pg_isready`` on the PATH. Where it does not answer the
tests are skipped, unless ``TERRITORY_REQUIRE_POSTGRES`` is set (CI): then they fail.
"""

from __future__ import annotations

import http.client
import json
import os
import random
import re
import shutil
import signal
import subprocess
import time
import urllib.request
import uuid
from pathlib import Path
from typing import Iterator, Optional
from urllib.parse import urlsplit

import numpy as np
import pytest

from conftest import territory_binary
from territory_client import GrpcClient, RestClient, TerritoryError

POSTGRES = os.environ.get("TERRITORY_TEST_POSTGRES", "postgres://postgres@127.0.0.1:5432")
REQUIRED = bool(os.environ.get("TERRITORY_REQUIRE_POSTGRES"))
PLAN = ["right", "down"]
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_LISTENING = re.compile(r"listening http=(\S+) grpc=(\S+) replica=(\S+)")
_METRIC = re.compile(
    r'^territory_requests_total\{transport="([^"]*)",route="([^"]*)",status="([^"]*)"\} (\d+)$',
    re.M,
)


# ----- PostgreSQL -----


class Postgres:
    """Where the test databases are made: host, port and user of ``POSTGRES``."""

    def __init__(self, url: str) -> None:
        parts = urlsplit(url)
        self.host = parts.hostname or "127.0.0.1"
        self.port = parts.port or 5432
        self.user = parts.username or "postgres"

    def url(self, db: str) -> str:
        return f"postgres://{self.user}@{self.host}:{self.port}/{db}"

    def psql(self, sql: str) -> None:
        r = subprocess.run(
            ["psql", "-h", self.host, "-p", str(self.port), "-U", self.user, "-d", "postgres",
             "-v", "ON_ERROR_STOP=1", "-qc", sql],
            capture_output=True, text=True, timeout=30,
            env={**os.environ, "PGCONNECT_TIMEOUT": "5"},
        )
        if r.returncode != 0:
            raise RuntimeError(f"psql -c {sql!r} failed ({r.returncode}): {r.stderr.strip()}")

    def why_not(self) -> Optional[str]:
        """None when PostgreSQL answers, else why not."""
        where = f"{self.host}:{self.port}"
        if shutil.which("psql") is None:
            return f"PostgreSQL at {where} cannot be used: no psql on the PATH"
        if shutil.which("pg_isready") is not None:
            check = ["pg_isready", "-h", self.host, "-p", str(self.port), "-t", "5"]
        else:
            check = ["psql", "-h", self.host, "-p", str(self.port), "-U", self.user,
                     "-d", "postgres", "-qAtc", "SELECT 1"]
        try:
            r = subprocess.run(
                check, capture_output=True, text=True, timeout=15,
                env={**os.environ, "PGCONNECT_TIMEOUT": "5"},
            )
        except subprocess.TimeoutExpired:
            return f"PostgreSQL does not answer at {where} ({check[0]} timed out)"
        if r.returncode != 0:
            return f"PostgreSQL does not answer at {where}: {(r.stdout + r.stderr).strip()}"
        return None


_PG = Postgres(POSTGRES)
_PG_STATE: list[Optional[str]] = []  # the check's result, once made


@pytest.fixture
def postgres() -> Postgres:
    if not _PG_STATE:
        _PG_STATE.append(_PG.why_not())
    why = _PG_STATE[0]
    if why is not None:
        if REQUIRED:
            pytest.fail(f"TERRITORY_REQUIRE_POSTGRES is set, but {why}", pytrace=False)
        pytest.skip(f"{why} (these tests need it; set TERRITORY_REQUIRE_POSTGRES to fail instead)")
    return _PG


# ----- the replicas -----


class Replica:
    """One ``territory serve`` process on a PostgreSQL database, started without waiting
    (:meth:`wait` waits for its ``listening`` line and its ``/readyz``)."""

    def __init__(self, workdir: Path, name: str, db_url: str) -> None:
        self.name = name
        self.log_path = workdir / f"replica-{name}.log"
        self._log = open(self.log_path, "wb")
        cmd = [
            territory_binary(), "serve",
            "--http", "127.0.0.1:0", "--grpc", "127.0.0.1:0",
            "--db", db_url, "--lease-ms", "1500",
        ]
        env = {**os.environ, "NO_COLOR": "1", "RUST_LOG": "info", "TERRITORY_LOG_FORMAT": "text"}
        self.process = subprocess.Popen(
            cmd, stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT, env=env
        )
        self.http_url = self.grpc_target = self.id = ""

    def log(self) -> str:
        return _ANSI.sub("", self.log_path.read_text(errors="replace"))

    def wait(self, timeout: float = 120.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = _LISTENING.search(self.log())
            if m:
                self.http_url = f"http://{m.group(1)}"
                self.grpc_target, self.id = m.group(2), m.group(3)
                break
            if self.process.poll() is not None:
                raise RuntimeError(self._failed(f"exited with {self.process.returncode}"))
            time.sleep(0.05)
        else:
            raise RuntimeError(self._failed(f"did not listen within {timeout} s"))
        while time.monotonic() < deadline:
            try:
                with urllib.request.urlopen(f"{self.http_url}/readyz", timeout=5) as r:
                    if r.status == 200:
                        return
            except OSError:
                pass
            time.sleep(0.05)
        raise RuntimeError(self._failed(f"was not ready within {timeout} s"))

    def _failed(self, what: str) -> str:
        return f"replica {self.name} {what}:\n{self.log()[-3000:]}"

    def requests(self, transport: str) -> dict[tuple[str, str], int]:
        """What this replica answered over ``transport`` (``http`` or ``grpc``): (route,
        status) -> count, from its ``/metrics``."""
        with urllib.request.urlopen(f"{self.http_url}/metrics", timeout=10) as r:
            text = r.read().decode()
        return {
            (route, status): int(n)
            for t, route, status, n in _METRIC.findall(text)
            if t == transport
        }

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()


@pytest.fixture
def replicas(postgres, tmp_path) -> Iterator[tuple[Replica, Replica]]:
    """Two replicas, A and B, started at once on a fresh database, dropped afterwards."""
    db = f"territory_test_{os.getpid()}_{uuid.uuid4().hex[:10]}"
    postgres.psql(f'CREATE DATABASE "{db}"')
    started: list[Replica] = []
    try:
        for name in ("a", "b"):
            started.append(Replica(tmp_path, name, postgres.url(db)))
        for r in started:
            r.wait()
        a, b = started
        assert a.id != b.id and a.id.startswith("r_")
        yield a, b
    finally:
        for r in started:
            r.stop()
        postgres.psql(f'DROP DATABASE IF EXISTS "{db}" WITH (FORCE)')


def requests_about(seen: dict[tuple[str, str], int], part: str) -> dict[tuple[str, str], int]:
    return {k: n for k, n in seen.items() if part in k[0]}


def eventually(check, timeout: float = 5.0) -> None:
    """Runs ``check`` until it passes: a replica counts a request in its metrics when
    it has answered it, which may be just after the client saw the answer."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            check()
            return
        except AssertionError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def play_episode(step) -> list:
    """Steps ``step(action)`` through one episode; returns the results."""
    results = []
    while not results or not results[-1].done:
        results.append(step(PLAN[len(results) % 2]))
        assert len(results) < 200
    return results


def random_agent(seed: int):
    rng = random.Random(seed)
    return lambda obs: rng.choice(obs.legal_actions)


# ----- matches -----


def test_rest_match_made_on_a_is_played_through_b(replicas):
    a, b = replicas
    with RestClient(a.http_url, timeout=30) as on_a, RestClient(b.http_url, timeout=30) as via_b:
        created = on_a.create_match("paper-6x6", defender="minimax-q", seed=7)
        token = created.tokens["invader"]
        # B does not hold the match: it names A (the same path, the owner's id).
        conn = http.client.HTTPConnection(urlsplit(b.http_url).netloc, timeout=10)
        conn.request("POST", f"/v1/matches/{created.id}/reset", body=b"{}",
                     headers={"content-type": "application/json"})
        r = conn.getresponse()
        body = json.loads(r.read())
        conn.close()
        assert r.status == 307, body
        assert r.getheader("location") == f"{a.http_url}/v1/matches/{created.id}/reset"
        assert r.getheader("x-territory-owner") == a.id and body["error"]["code"] == "elsewhere"

        first = play_episode(lambda act: via_b.step(created.id, token, act))
        assert first[-1].outcome is not None and first[-1].match_status == "open"
        assert via_b.reset(created.id, token).episode == 2
        second = play_episode(lambda act: via_b.step(created.id, token, act))
        seen_by_b = via_b.get_match(created.id)
        # A wrong token, from a client that does not know the owner: B redirects it, A
        # refuses it as invalid (not as missing: the header went with the redirect).
        with RestClient(b.http_url, timeout=30) as fresh:
            with pytest.raises(TerritoryError) as e:
                fresh.step(created.id, "0123456789abcdef0123456789abcdef", "down")
            assert e.value.code == "invalid_token" and e.value.http_status == 401, e.value
        closed = via_b.close_match(created.id, token)
        assert closed.status == "closed" and closed.score.episodes == 2

        # A's view: the match B's client played, both episodes, closed.
        m = on_a.get_match(created.id)
        assert m.status == "closed" and m.score.episodes == 2
        assert m.seats["defender"].policy == "paper-6x6/defender/minimax-q"
        assert seen_by_b.score.episodes == 2 and seen_by_b.status == "open"
        assert len(on_a.replay(created.id).episodes) == 2

    # B saw the raw reset, the first step (then the client stuck to A), and the fresh
    # client's step; A served every step, the reset, the view and the close.
    def counted() -> None:
        assert requests_about(b.requests("http"), "/v1/matches/{id}") == {
            ("/v1/matches/{id}/reset", "307"): 1,
            ("/v1/matches/{id}/step", "307"): 2,
        }
        on_a_seen = a.requests("http")
        assert on_a_seen[("/v1/matches/{id}/step", "200")] == len(first) + len(second)
        assert on_a_seen[("/v1/matches/{id}/step", "401")] == 1
        assert on_a_seen[("/v1/matches/{id}/reset", "200")] == 1

    eventually(counted)


@pytest.mark.parametrize("engine", ["h2", "grpcio"])
def test_grpc_match_made_on_a_is_played_through_b(replicas, engine):
    a, b = replicas
    with GrpcClient(a.grpc_target, timeout=30) as on_a, \
            GrpcClient(b.grpc_target, timeout=30) as via_b:
        # Unary calls: the first Step is refused by B and made again on A.
        created = on_a.create_match("paper-6x6", defender="minimax-q", seed=4)
        token = created.tokens["invader"]
        results = play_episode(lambda act: via_b.step(created.id, token, act))
        assert results[-1].outcome is not None
        assert via_b.reset(created.id, token).episode == 2
        assert via_b.close_match(created.id, token).status == "closed"
        m = on_a.get_match(created.id)
        assert m.status == "closed" and m.score.episodes == 1

        # A Play stream opened on B: reopened on A with the same join.
        other = on_a.create_match("paper-6x6", defender="minimax-q", seed=5)
        session = via_b.play(other.id, other.tokens["invader"], engine=engine)
        assert session.role == "invader" and session.match.id == other.id
        streamed = play_episode(session.act)
        assert streamed[-1].outcome is not None
        assert session.reset().episode == 2
        play_episode(session.act)
        assert session.close().status == "closed"
        # The client remembers the owner: this GetMatch goes to A.
        assert via_b.get_match(other.id).score.episodes == 2
        m = on_a.get_match(other.id)
        assert m.status == "closed" and m.score.episodes == 2

    def counted() -> None:
        # B: the first Step and the Play stream; every later call went to A.
        assert requests_about(b.requests("grpc"), "Matches/") == {
            ("/territory.v1.Matches/Step", "UNAVAILABLE"): 1,
            ("/territory.v1.Matches/Play", "UNAVAILABLE"): 1,
        }
        on_a_seen = a.requests("grpc")
        assert on_a_seen[("/territory.v1.Matches/Step", "OK")] == len(results)
        assert on_a_seen[("/territory.v1.Matches/Play", "OK")] == 1
        assert on_a_seen[("/territory.v1.Matches/CloseMatch", "OK")] == 1

    eventually(counted)


# ----- batches -----


def test_rest_batch_made_on_a_is_stepped_through_b(replicas):
    a, b = replicas
    with RestClient(a.http_url, timeout=30) as on_a, RestClient(b.http_url, timeout=30) as via_b:
        created = on_a.create_batch("paper-6x6", num_matches=4, opponent="minimax-q", seed=1)
        bid, token = created.batch.id, created.token
        rng = np.random.default_rng(0)
        for _ in range(12):
            obs = via_b.step_batch(bid, token, rng.integers(0, 4, size=4))
            assert len(obs) == 4
        obs = via_b.reset_batch(bid, token, seed=9)
        assert list(obs.step) == [0, 0, 0, 0]
        for _ in range(5):
            via_b.step_batch(bid, token, rng.integers(0, 4, size=4))
        assert via_b.get_batch(bid).steps == on_a.get_batch(bid).steps
        seen = on_a.get_batch(bid)
        assert seen.open_matches == 4 and seen.steps >= 17
        closed = via_b.close_batch(bid, token)
        assert closed.id == bid and closed.open_matches == 0
        # A forgot the closed batch; its matches stay, closed, with what was played.
        with pytest.raises(TerritoryError) as e:
            on_a.get_batch(bid)
        assert e.value.code == "batch_not_found"
        for mid in closed.match_ids:
            m = on_a.get_match(mid)
            assert m.status == "closed"
            assert m.seats["defender"].policy == "paper-6x6/defender/minimax-q"

    def counted() -> None:
        assert requests_about(b.requests("http"), "/v1/batches/") == {
            ("/v1/batches/{id}/step", "307"): 1
        }
        on_a_seen = a.requests("http")
        assert on_a_seen[("/v1/batches/{id}/step", "200")] == 17
        assert on_a_seen[("/v1/batches/{id}/reset", "200")] == 1

    eventually(counted)


@pytest.mark.parametrize("engine", ["h2", "grpcio"])
def test_grpc_batch_made_on_a_is_joined_through_b(replicas, engine):
    a, b = replicas
    with RestClient(a.http_url, timeout=30) as rest_a, \
            GrpcClient(a.grpc_target, timeout=30) as on_a, \
            GrpcClient(b.grpc_target, timeout=30) as via_b:
        # A batch made over REST on A, joined on a PlayBatch stream opened on B.
        created = rest_a.create_batch("paper-6x6", num_matches=3, opponent="random", seed=2)
        bid, token = created.batch.id, created.token
        with via_b.join_batch(bid, token, engine=engine) as s:
            assert s.batch_id == bid
            for _ in range(10):
                s.step(np.zeros(3, dtype=np.int64))
            s.reset(seed=4)
            s.step(np.ones(3, dtype=np.int64))
        # A joined batch stays open when its stream ends; a second join goes to A directly.
        with via_b.join_batch(bid, token, engine=engine) as s:
            s.step(np.zeros(3, dtype=np.int64))
        assert on_a.get_batch(bid).steps == via_b.get_batch(bid).steps == 12
        assert via_b.close_batch(bid, token).open_matches == 0

        # A batch made on a PlayBatch stream held on A, joined through B as well.
        with on_a.play_batch(num_matches=2, opponent="minimax-q", seed=3, engine=engine) as held:
            held.step(np.zeros(2, dtype=np.int64))
            with via_b.join_batch(held.batch_id, held.token, engine=engine) as joined:
                for _ in range(4):
                    joined.step(np.ones(2, dtype=np.int64))
            held.step(np.zeros(2, dtype=np.int64))
            assert on_a.get_batch(held.batch_id).steps == 6
            assert held.close().open_matches == 0

    def counted() -> None:
        # B: the first join of each batch; the second join of the first went to A.
        assert requests_about(b.requests("grpc"), "Batches/") == {
            ("/territory.v1.Batches/PlayBatch", "UNAVAILABLE"): 2,
        }
        assert requests_about(a.requests("grpc"), "Batches/PlayBatch") == {
            ("/territory.v1.Batches/PlayBatch", "OK"): 4,
        }

    eventually(counted)


# ----- tournaments -----


@pytest.mark.parametrize("transport", ["rest", "grpc"])
def test_tournament_made_on_a_is_competed_through_b(replicas, transport):
    a, b = replicas
    with RestClient(a.http_url, timeout=30) as on_a:
        created = on_a.create_tournament(
            "paper-2x2", entrants={"n": "nash", "me": "remote"}, episodes=3, seed=3,
            move_deadline_ms=5000, grace_ms=30000,
        )
        started: list = []
        client = (
            RestClient(b.http_url, timeout=30) if transport == "rest"
            else GrpcClient(b.grpc_target, timeout=30)
        )
        with client:
            summary = client.compete(
                created.id, created.tokens["me"], random_agent(1), on_match_start=started.append
            )
        assert summary.status == "finished" and summary.entrant == "me"
        # "me" meets "n" in both roles: two matches of three episodes.
        assert len(summary.matches) == 2 and len(started) == 2
        assert {m.assignment.role for m in summary.matches} == {"invader", "defender"}
        assert all(m.status == "finished" and m.episodes == 3 for m in summary.matches), summary
        assert summary.episodes == 6 and not any(m.errors for m in summary.matches)
        # A's view: finished, every pairing played.
        t = on_a.get_tournament(created.id)
        assert t.status == "finished" and t.finished
        for m in summary.matches:
            played = on_a.get_match(m.assignment.match_id)
            assert played.status == "finished" and played.score.episodes == 3

    def counted() -> None:
        if transport == "rest":
            seen = b.requests("http")
            # The first long-poll (and maybe the presence thread's first, sent at once)
            # was redirected, the others went to A; each match's first request (its view,
            # or its first step) was redirected once, its later ones went to A.
            assert 1 <= seen.get(("/v1/tournaments/{id}/next", "307"), 0) <= 2, seen
            about_matches = requests_about(seen, "/v1/matches/{id}")
            assert all(status == "307" for (_, status) in about_matches), seen
            assert sum(about_matches.values()) == 2, seen
            assert ("/v1/tournaments/{id}/next", "200") not in seen
            on_a_seen = a.requests("http")
            assert on_a_seen[("/v1/tournaments/{id}/next", "200")] >= 2
            assert on_a_seen[("/v1/matches/{id}/step", "200")] == summary.moves
        else:
            seen = b.requests("grpc")
            assert requests_about(seen, "Tournaments/") == {
                ("/territory.v1.Tournaments/Compete", "UNAVAILABLE"): 1
            }
            assert a.requests("grpc")[("/territory.v1.Tournaments/Compete", "OK")] == 1

    eventually(counted)


# ----- the coordinator dies -----


def _compete_through_b(transport: str, b: Replica, tid: str, token: str, agent, started: list):
    """``compete`` of the ``transport`` asked for, played through B."""
    if transport.startswith("aio-"):
        import asyncio

        from territory_client import aio

        async def main():
            client = (
                aio.RestClient(b.http_url, timeout=30) if transport == "aio-rest"
                else aio.GrpcClient(b.grpc_target, timeout=30)
            )
            async with client:
                return await client.compete(tid, token, agent, on_match_start=started.append)

        return asyncio.run(main())
    if transport == "rest":
        with RestClient(b.http_url, timeout=30) as client:
            return client.compete(tid, token, agent, on_match_start=started.append)
    engine = transport.split("-", 1)[1]
    with GrpcClient(b.grpc_target, timeout=30) as client:
        return client.compete(tid, token, agent, on_match_start=started.append, engine=engine)


@pytest.mark.parametrize("transport", ["rest", "grpc-h2", "grpc-grpcio", "aio-rest", "aio-grpc"])
def test_compete_rides_through_the_death_of_the_coordinator(replicas, transport):
    """The tournament is made on A, which coordinates it; the entrant competes through B
    (sent to A). A is killed (SIGKILL) two moves into the entrant's first match: its
    leases run out, B takes the tournament over and plays the cut pairing again as a new
    match. ``compete`` rides through it (asking B again while B answers that A is gone,
    then that the tournament is resuming) and ends with the tournament finished, the
    entrant's three episodes in each role played and nothing forfeited."""
    a, b = replicas
    with RestClient(a.http_url, timeout=30) as on_a:
        created = on_a.create_tournament(
            "paper-6x6",
            entrants=[{"name": "nash", "policy": "nash"}, {"name": "me", "remote": True}],
            episodes=3, seed=11, move_deadline_ms=10_000, grace_ms=120_000,
        )
    started: list = []
    moves = {"first": 0}
    killed_at: list[float] = []
    rng = random.Random(5)

    def agent(obs):
        if len(started) == 1:
            moves["first"] += 1
            if moves["first"] == 2 and not killed_at:
                a.process.kill()  # SIGKILL: no goodbye to anyone
                a.process.wait()
                killed_at.append(time.monotonic())
        return rng.choice(obs.legal_actions)

    summary = _compete_through_b(transport, b, created.id, created.tokens["me"], agent, started)
    assert killed_at, "the coordinator was never killed"
    assert summary.status == "finished" and summary.entrant == "me", summary

    # The cut match, then the pairing again as a new match, then the other role's.
    assert len(started) == 3, started
    cut, replayed = started[0], started[1]
    assert replayed.match_id != cut.match_id
    assert (replayed.role, replayed.opponent) == (cut.role, cut.opponent)
    assert {s.role for s in started[1:]} == {"invader", "defender"}
    by_id = {m.assignment.match_id: m for m in summary.matches}
    assert set(by_id) == {s.match_id for s in started}, summary.matches
    lost = by_id[cut.match_id]
    assert lost.status == "interrupted", lost
    assert any(e.startswith("cut: ") for e in lost.errors), lost.errors
    for s in started[1:]:
        m = by_id[s.match_id]
        assert m.status == "finished" and m.episodes == 3, m

    with RestClient(b.http_url, timeout=30) as on_b:
        t = on_b.get_tournament(created.id)
        assert t.status == "finished", t
        for role in ("defender", "invader"):
            row = t.standings.row(role, "me")
            assert row.episodes == 3 and row.forfeits == 0, (role, row)
        assert on_b.get_match(cut.match_id).status == "interrupted"
