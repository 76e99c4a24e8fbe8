"""One address rule for every client, environment and example: ``host:port`` for gRPC,
``http(s)://host:port`` for REST, either form read for a transport that is given, the
transport picked by the form where it is not; a clear error otherwise, and a client on
the other transport's port told so."""

from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import EXAMPLES
from territory_client import (
    AddressError,
    GrpcClient,
    RestClient,
    TerritoryEnv,
    TerritoryError,
    connect,
    grpc_address,
    rest_url,
    transport_of,
)


def test_grpc_addresses():
    for given, target in [
        ("127.0.0.1:50051", "127.0.0.1:50051"),
        ("localhost:1", "localhost:1"),
        ("[::1]:50051", "[::1]:50051"),
        ("grpc://127.0.0.1:50051", "127.0.0.1:50051"),
        ("http://127.0.0.1:50051", "127.0.0.1:50051"),
        ("http://127.0.0.1:50051/", "127.0.0.1:50051"),
        ("dns:///example.org:50051", "dns:///example.org:50051"),
        ("unix:/tmp/territory.sock", "unix:/tmp/territory.sock"),
    ]:
        assert grpc_address(given) == target, given
    for bad, hint in [
        ("https://127.0.0.1:50051", "no TLS"),
        ("127.0.0.1", "host:port"),
        ("http://127.0.0.1:50051/v1", "host:port"),
        ("ftp://127.0.0.1:21", "host:port"),
        ("127.0.0.1:http", "host:port"),
        ("", "host:port"),
    ]:
        with pytest.raises(AddressError) as e:
            grpc_address(bad)
        assert e.value.code == "invalid_address" and hint in e.value.message, bad
        assert isinstance(e.value, ValueError) and isinstance(e.value, TerritoryError)


def test_rest_addresses():
    for given, base in [
        ("http://127.0.0.1:8080", "http://127.0.0.1:8080"),
        ("http://127.0.0.1:8080/", "http://127.0.0.1:8080"),
        ("HTTP://example.org", "http://example.org"),
        ("https://example.org/territory/", "https://example.org/territory"),
        ("127.0.0.1:8080", "http://127.0.0.1:8080"),
        ("[::1]:8080", "http://[::1]:8080"),
    ]:
        assert rest_url(given) == base, given
    for bad, hint in [
        ("grpc://127.0.0.1:50051", "gRPC address"),
        ("ftp://127.0.0.1", "http://host:port"),
        ("127.0.0.1", "http://host:port"),
        ("http://:8080", "http://host:port"),
        ("http://127.0.0.1:port", "http://host:port"),
    ]:
        with pytest.raises(AddressError) as e:
            rest_url(bad)
        assert e.value.code == "invalid_address" and hint in e.value.message, bad
    with pytest.raises(AddressError):
        RestClient("grpc://127.0.0.1:1")
    with pytest.raises(AddressError):
        GrpcClient("https://127.0.0.1:1")


def test_the_form_picks_the_transport():
    assert transport_of("http://127.0.0.1:8080") == "rest"
    assert transport_of("https://example.org") == "rest"
    assert transport_of("127.0.0.1:50051") == "grpc"
    assert transport_of("grpc://127.0.0.1:50051") == "grpc"
    assert transport_of(None) == "grpc"


def test_each_client_takes_both_forms(server):
    with GrpcClient(f"http://{server.grpc}") as g, RestClient(server.http) as r:
        assert g.target == server.grpc and r.url == server.http_url
        assert [p.name for p in g.list_presets()] == [p.name for p in r.list_presets()]
    with connect(server.http_url) as c:
        assert isinstance(c, RestClient)
    with connect(server.grpc_target) as c:
        assert isinstance(c, GrpcClient)
    with connect(server.grpc_target, "rest") as c:  # the transport given: host:port for REST
        assert isinstance(c, RestClient) and c.url == f"http://{server.grpc}"


def test_an_environment_picks_its_transport_by_the_url(server):
    env = TerritoryEnv(server.http_url, opponent="random")
    assert env._env._driver.transport == "rest"
    env.reset(seed=1)
    env.close()
    env = TerritoryEnv(server.grpc_target, opponent="random")
    assert env._env._driver.transport == "grpc"
    env.close()


def check_rest_port(e: TerritoryError, server) -> None:
    assert e.code == "wrong_port", e
    assert "looks like the REST port" in e.message and "gRPC is on" in e.message, e.message
    assert f"RestClient('http://{server.http}')" in e.message


def test_a_grpc_client_on_the_rest_port_is_told_so(server):
    g = GrpcClient(server.http, timeout=10)
    with pytest.raises(TerritoryError) as e:
        g.list_presets()
    check_rest_port(e.value, server)
    assert e.value.grpc_status == "UNIMPLEMENTED" and e.value.transport == "grpc"
    for engine in ("h2", "grpcio"):
        with pytest.raises(TerritoryError) as e:
            g.play("m_0000000000000000", "token", engine=engine)
        check_rest_port(e.value, server)
        assert e.value.transport == "stream"
        with pytest.raises(TerritoryError) as e:
            g.compete("tr_0000000000000000", "token", lambda obs: "up", engine=engine)
        check_rest_port(e.value, server)
    with pytest.raises(TerritoryError) as e:
        next(iter(g.watch_tournament("tr_0000000000000000")))
    check_rest_port(e.value, server)
    g.close()


def test_a_rest_client_on_the_grpc_port_is_told_so(server):
    with RestClient(server.grpc, timeout=10) as r:
        with pytest.raises(TerritoryError) as e:
            r.list_presets()
    assert e.value.code == "wrong_port" and e.value.transport == "rest"
    assert "looks like the gRPC port" in e.value.message, e.value.message
    assert f"GrpcClient('{server.grpc}')" in e.value.message


def run_example(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, timeout=120, check=False
    )


EXAMPLE_RUNS = {
    "random_agent.py": ["--episodes", "2"],
    "greedy_agent.py": ["--episodes", "2", "--role", "invader"],
    "q_learning.py": ["--episodes", "20", "--block", "10", "--eval-episodes", "2"],
    "bench.py": ["--steps", "100", "--warmup", "10"],
}


@pytest.mark.parametrize("name", sorted(EXAMPLE_RUNS))
def test_every_example_takes_an_http_url(server, name):
    """An http:// --url picks REST; host:port picks gRPC."""
    for url in (server.http_url, server.grpc_target):
        proc = run_example(str(EXAMPLES / name), "--url", url, *EXAMPLE_RUNS[name])
        assert proc.returncode == 0, f"{name} --url {url}: {proc.stdout}\n{proc.stderr}"
        assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("name", sorted(EXAMPLE_RUNS) + ["tournament_agent.py"])
def test_every_example_explains_a_wrong_address(server, name):
    extra = ["--tournament", "tr_0", "--token", "x"] if name == "tournament_agent.py" else []
    args = EXAMPLE_RUNS.get(name, []) + extra
    bad = ["--url", "https://127.0.0.1:1", "--transport", "grpc"]
    proc = run_example(str(EXAMPLES / name), *bad, *args)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "invalid_address" in proc.stderr
    # The REST port given to gRPC: one line that names it.
    transport = "stream" if name == "bench.py" else "grpc"
    proc = run_example(str(EXAMPLES / name), "--url", server.http, "--transport", transport, *args)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr and "looks like the REST port" in proc.stderr
