"""A flag an example would ignore, or an opponent the server does not have, is an error:
exit status 2 and one line on stderr saying what to fix, before anything plays."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from conftest import EXAMPLES


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, timeout=120, check=False
    )


def refused(*args: str) -> str:
    proc = run(*args)
    assert proc.returncode == 2, f"{args} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    # Nothing played: no episode's line, no block of a learning curve.
    assert not re.search(r"^episode \d|^\s*\d+-\d+\s", proc.stdout, re.M), proc.stdout
    return lines[0]


@pytest.mark.parametrize("name", ["greedy_agent.py", "random_agent.py"])
def test_an_opponent_with_both_roles_is_an_error(url, name):
    line = refused(str(EXAMPLES / name), "--url", url("grpc"), "--role", "both", "--opponent", "minimaxq")
    assert "--opponent minimaxq" in line and "--role invader or --role defender" in line
    if name == "greedy_agent.py":  # its default role is both
        line = refused(str(EXAMPLES / name), "--url", url("grpc"), "--opponent", "minimaxq")
        assert "--role both (the default)" in line


@pytest.mark.parametrize("name", ["greedy_agent.py", "random_agent.py", "q_learning.py"])
def test_an_unknown_opponent_is_an_error_before_anything_plays(url, name):
    line = refused(
        str(EXAMPLES / name), "--url", url("grpc"), "--role", "invader", "--opponent", "minimaxq", "--episodes", "2"
    )
    assert line.startswith('error: --opponent minimaxq: no policy with id or name "minimaxq"'), line


def test_bench_refuses_stream_flags_without_the_stream(url):
    line = refused(str(EXAMPLES / "bench.py"), "--url", url("grpc"), "--transport", "grpc", "--engine", "h2")
    assert line.startswith("error: --engine applies to the Play stream only")
    line = refused(str(EXAMPLES / "bench.py"), "--url", url("rest"), "--raw")
    assert line.startswith("error: --raw applies to the Play stream only")


def test_q_learning_refuses_an_admin_token_without_an_upload(url):
    line = refused(str(EXAMPLES / "q_learning.py"), "--url", url("grpc"), "--admin-token", "x")
    assert "--admin-token is sent with the upload only" in line


@pytest.mark.parametrize("transport", ["grpc", "rest"])
def test_q_learning_names_the_transport_it_plays_over(url, transport):
    proc = run(
        str(EXAMPLES / "q_learning.py"), "--url", url(transport), "--episodes", "2", "--block", "1", "--eval-episodes", "0"
    )
    assert proc.returncode == 0, proc.stderr
    first = proc.stdout.splitlines()[0]
    assert first.endswith(f"over {transport}: 2 episodes"), first


def test_vector_q_learning_enters_a_tournament_with_both_roles_uploaded_only(url):
    base = (str(EXAMPLES / "vector_q_learning.py"), "--url", url("grpc"), "--tournament")
    line = refused(*base, "--role", "invader")
    assert line == "error: --tournament enters a defender and an invader: use --role both, not --role invader"
    line = refused(*base, "--no-upload")
    assert line == "error: --tournament enters the uploaded policies: drop --no-upload"
    line = refused(*base, "--entrant", "nash")
    assert line == "error: --entrant nash is the name of a reference entrant"
