"""The server fixture: one territory server for the session (free ports, a temporary
database), started from the binary in ``TERRITORY_BIN`` or the repository's build."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path
from typing import Iterator, Optional

import pytest

from territory_client import GrpcClient, RestClient

REPO = Path(__file__).resolve().parents[3]
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_LISTENING = re.compile(r"listening http=(\S+) grpc=(\S+)")


def territory_binary() -> str:
    """``$TERRITORY_BIN``, else ``target/release/territory``, else ``target/debug/territory``."""
    env = os.environ.get("TERRITORY_BIN")
    if env:
        if not Path(env).is_file():
            raise RuntimeError(f"TERRITORY_BIN={env} is not a file")
        return env
    for build in ("release", "debug"):
        path = REPO / "target" / build / "territory"
        if path.is_file():
            return str(path)
    raise RuntimeError(
        "no territory binary: set TERRITORY_BIN or build it (cargo build) so that "
        f"{REPO / 'target/release/territory'} exists"
    )


class Server:
    """A territory server process on free loopback ports."""

    def __init__(self, workdir: Path, *args: str, env: Optional[dict[str, str]] = None) -> None:
        self.workdir = workdir
        workdir.mkdir(parents=True, exist_ok=True)
        self.log_path = workdir / "server.log"
        self._log = open(self.log_path, "wb")
        db = workdir / "territory.db"
        cmd = [
            territory_binary(),
            "serve",
            "--http",
            "127.0.0.1:0",
            "--grpc",
            "127.0.0.1:0",
            "--db",
            f"sqlite://{db}",
            *args,
        ]
        full_env = {**os.environ, "NO_COLOR": "1", **(env or {})}
        self.process = subprocess.Popen(
            cmd, stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT, env=full_env
        )
        self.http, self.grpc = self._wait_listening(timeout=180)
        #: The REST base url, e.g. ``http://127.0.0.1:40123``.
        self.http_url = f"http://{self.http}"
        #: The gRPC target, e.g. ``127.0.0.1:40124``.
        self.grpc_target = self.grpc

    def log(self) -> str:
        return _ANSI.sub("", self.log_path.read_text(errors="replace"))

    def _wait_listening(self, timeout: float) -> tuple[str, str]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = _LISTENING.search(self.log())
            if m:
                return m.group(1), m.group(2)
            if self.process.poll() is not None:
                raise RuntimeError(
                    f"the server exited with {self.process.returncode}:\n{self.log()[-3000:]}"
                )
            time.sleep(0.05)
        self.stop()
        raise RuntimeError(f"the server did not listen within {timeout} s:\n{self.log()[-3000:]}")

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()


@pytest.fixture(scope="session")
def server(tmp_path_factory) -> Iterator[Server]:
    s = Server(tmp_path_factory.mktemp("server"))
    try:
        yield s
    finally:
        s.stop()


@pytest.fixture(scope="session")
def rest(server) -> Iterator[RestClient]:
    with RestClient(server.http_url, timeout=30) as c:
        yield c


@pytest.fixture(scope="session")
def grpc_client(server) -> Iterator[GrpcClient]:
    with GrpcClient(server.grpc_target, timeout=30) as c:
        yield c


@pytest.fixture(params=["rest", "grpc"])
def client(request, rest, grpc_client):
    """Each test that takes ``client`` runs once over REST and once over gRPC."""
    return rest if request.param == "rest" else grpc_client


@pytest.fixture
def url(server):
    """The address of a transport: ``url(transport)``."""

    def pick(transport: str) -> str:
        return server.http_url if transport == "rest" else server.grpc_target

    return pick
