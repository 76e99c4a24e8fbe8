"""A client whose address has no server says what to do: start `territory serve`, or pass
a running server's address, and which port is which (REST 8080, gRPC 50051)."""

from __future__ import annotations

import asyncio
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from territory_client import GrpcClient, RestClient, TerritoryError, aio

ADVICE = re.compile(
    r"; nothing is listening there: start the server \(`territory serve`, or "
    r"`cargo run --release -- serve` from the repository\), which listens on "
    r"http://127\.0\.0\.1:8080 for REST and 127\.0\.0\.1:50051 for gRPC, or pass the "
    r"address of a running server \((http://host:port of its REST port|host:port of its gRPC port)\)$"
)
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_rest_says_to_start_the_server_or_pass_the_address():
    with pytest.raises(TerritoryError) as e:
        RestClient(f"http://127.0.0.1:{free_port()}").list_presets()
    assert e.value.code == "connection_failed"
    assert ADVICE.search(e.value.message) and e.value.message.endswith("REST port)")


def test_grpc_says_the_same():
    with pytest.raises(TerritoryError) as e:
        GrpcClient(f"127.0.0.1:{free_port()}", timeout=5).list_presets()
    assert e.value.code == "unavailable"
    assert ADVICE.search(e.value.message) and e.value.message.endswith("gRPC port)")


def test_the_asyncio_clients_say_it_too():
    async def main():
        for c in (aio.RestClient(f"http://127.0.0.1:{free_port()}"), aio.GrpcClient(f"127.0.0.1:{free_port()}")):
            with pytest.raises(TerritoryError) as e:
                await c.list_presets()
            assert ADVICE.search(e.value.message), e.value.message
            await c.close()

    asyncio.run(main())


def test_an_example_with_no_server_prints_the_advice_in_one_line():
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "random_agent.py"), "--url", f"127.0.0.1:{free_port()}", "--episodes", "1"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: unavailable: "), proc.stderr
    assert ADVICE.search(lines[0]), lines[0]
