"""Every example, run as a script on a small budget."""

from __future__ import annotations

import re
import subprocess
import uuid
import sys

import pytest

from conftest import EXAMPLES


def run(*args: str, timeout: float = 120) -> str:
    proc = subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, timeout=timeout, check=False
    )
    assert proc.returncode == 0, f"{args} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


@pytest.mark.parametrize(
    "name", ["random_agent.py", "greedy_agent.py", "q_learning.py", "bench.py"]
)
def test_help(name):
    out = run(str(EXAMPLES / name), "--help")
    assert out.startswith("usage:") and "--url" in out


@pytest.mark.parametrize("transport", ["grpc", "grpc-unary", "rest"])
def test_random_agent(url, transport):
    out = run(
        str(EXAMPLES / "random_agent.py"),
        "--url",
        url(transport),
        "--transport",
        transport,
        "--episodes",
        "3",
        "--role",
        "both",
    )
    assert re.search(r"match m_\w+: 3 episodes", out)
    assert "invader: mean return" in out and "defender: mean return" in out


def test_random_agent_against_a_policy(url):
    out = run(
        str(EXAMPLES / "random_agent.py"),
        "--url",
        url("grpc"),
        "--role",
        "defender",
        "--opponent",
        "nash",
        "--episodes",
        "3",
    )
    assert "opponent paper-6x6/invader/nash" in out


def test_greedy_agent(url):
    out = run(
        str(EXAMPLES / "greedy_agent.py"), "--url", url("grpc"), "--episodes", "2", "--render"
    )
    assert out.count("episode 1: ") == 1 and "episode 2: " in out
    assert "I . . . . ." in out  # the rendered start
    out = run(
        str(EXAMPLES / "greedy_agent.py"),
        "--url",
        url("rest"),
        "--transport",
        "rest",
        "--role",
        "invader",
        "--opponent",
        "minimax-q",
        "--episodes",
        "2",
    )
    assert "greedy invader against paper-6x6/defender/minimax-q" in out


def test_q_learning(url):
    out = run(
        str(EXAMPLES / "q_learning.py"),
        "--url",
        url("grpc"),
        "--episodes",
        "60",
        "--block",
        "20",
        "--eval-episodes",
        "5",
    )
    lines = [l for l in out.splitlines() if re.match(r"\s*\d+-\d+\s", l)]
    assert [l.split()[0] for l in lines] == ["1-20", "21-40", "41-60"]
    assert "against paper-6x6/defender/minimax-q" in out
    assert "greedy policy, 5 episodes" in out


def test_q_learning_uploads_its_table(url, rest):
    """--upload stores the greedy table: the server takes the document as it is, and its
    exploitability is the one the listing shows."""
    name = f"tests/q-learning/{uuid.uuid4().hex[:8]}"
    out = run(
        str(EXAMPLES / "q_learning.py"),
        "--url",
        url("rest"),
        "--episodes",
        "40",
        "--block",
        "20",
        "--eval-episodes",
        "0",
        "--upload",
        name,
    )
    m = re.search(r"^uploaded (\S+) \((pol_\w+)\): exploitability (\d+\.\d{4})$", out, re.M)
    assert m and m.group(1) == name, out
    listed = {p.name: p for p in rest.list_policies()}[name]
    assert listed.id == m.group(2) and listed.algorithm == "q-learning" and listed.iterations == 40
    assert f"{listed.exploitability:.4f}" == m.group(3)
    assert rest.get_policy(name).document["parameters"]["alpha"] == 0.2


@pytest.mark.parametrize("transport", ["stream", "grpc", "rest"])
def test_bench(url, transport):
    out = run(
        str(EXAMPLES / "bench.py"),
        "--url",
        url("rest" if transport == "rest" else "grpc"),
        "--transport",
        transport,
        "--steps",
        "300",
        "--warmup",
        "20",
        "--runs",
        "2",
    )
    assert re.search(rf"median {transport}: [\d,]+ steps/s over 2 run\(s\)", out)
