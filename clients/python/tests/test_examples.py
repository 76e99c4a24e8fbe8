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
    "name",
    ["random_agent.py", "greedy_agent.py", "q_learning.py", "bench.py", "vector_q_learning.py"],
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


@pytest.mark.parametrize("transport", ["grpc", "rest"])
def test_vector_q_learning(url, rest, transport):
    """The vector example on a small budget, one role: its curve, then its table uploaded
    and the server's exact exploitability of it."""
    name = f"tests/vector-q-learning/{uuid.uuid4().hex[:8]}"
    out = run(
        str(EXAMPLES / "vector_q_learning.py"),
        "--url",
        url(transport),
        "--role",
        "invader",
        "--envs",
        "8",
        "--steps",
        "120",
        "--chunk",
        "40",
        "--name",
        name,
    )
    lines = [line for line in out.splitlines() if re.match(r"\s*\d+-\d+\s", line)]
    assert [line.split()[0] for line in lines] == ["1-40", "41-80", "81-120"]
    assert f"in 8 matches against paper-6x6/defender/minimax-q over {transport}" in out
    assert re.search(r"^960 env-steps|\(960 env-steps\)", out, re.M), out
    m = re.search(
        rf"^uploaded {re.escape(name)} \((pol_\w+)\), the invader's Q-table played greedy: "
        r"exploitability (\d+\.\d{4})$",
        out,
        re.M,
    )
    assert m, out
    listed = {p.name: p for p in rest.list_policies()}[name]
    assert listed.id == m.group(1) and listed.algorithm == "q-learning"
    assert f"{listed.exploitability:.4f}" == m.group(2)
    assert "for scale: paper-6x6/invader/random 3.7985" in out


@pytest.mark.parametrize("transport", ["grpc", "rest"])
def test_vector_q_learning_trains_both_roles_and_enters_the_pair_in_a_tournament(
    url, rest, transport
):
    """By default the vector example trains the invader, then the defender (here against
    a mixture of the reference policies, one a match in turn); uploads both tables; and
    with --tournament enters the pair, as one entrant, in a round-robin against nash,
    minimax-q and random, which finishes with the entrant in both roles' standings."""
    name = f"tests/vector-pair/{uuid.uuid4().hex[:8]}"
    entrant = f"pair-{uuid.uuid4().hex[:6]}"
    out = run(
        str(EXAMPLES / "vector_q_learning.py"),
        "--url",
        url(transport),
        "--envs",
        "6",
        "--steps",
        "60",
        "--chunk",
        "60",
        "--opponent",
        "nash,random,minimax-q",
        "--name",
        name,
        "--tournament",
        "--tournament-episodes",
        "2",
        "--entrant",
        entrant,
    )
    for role, other in (("invader", "defender"), ("defender", "invader")):
        assert (
            f"Q-learning {role} in 6 matches against a mixture of 3 policies "
            f"(paper-6x6/{other}/nash x2, paper-6x6/{other}/random x2, "
            f"paper-6x6/{other}/minimax-q x2) over {transport}"
        ) in out, out
    policies = {p.name: p for p in rest.list_policies()}
    uploaded = {}
    for role in ("invader", "defender"):
        m = re.search(
            rf"^uploaded {re.escape(name)}/{role} \((pol_\w+)\), the {role}'s Q-table "
            r"played greedy: exploitability (\d+\.\d{4})$",
            out,
            re.M,
        )
        assert m, out
        stored = policies[f"{name}/{role}"]
        assert (stored.id, stored.role, stored.algorithm) == (m.group(1), role, "q-learning")
        assert f"{stored.exploitability:.4f}" == m.group(2)
        uploaded[role] = stored
    m = re.search(r"^tournament (tr_\w+): ", out, re.M)
    assert m, out
    t = rest.get_tournament(m.group(1))
    assert t.status == "finished", t.status
    assert [e.name for e in t.entrants] == [entrant, "nash", "minimax-q", "random"]
    pair = t.entrants[0]
    assert (pair.kind, pair.defender_policy, pair.invader_policy) == (
        "policy",
        uploaded["defender"].id,
        uploaded["invader"].id,
    )
    for role in ("defender", "invader"):
        rows = getattr(t.standings, role)
        assert sorted(r.name for r in rows) == sorted([entrant, "nash", "minimax-q", "random"])
        row = t.standings.row(role, entrant)
        assert row.episodes == 3 * 2  # three opponents, two episodes a pairing
        assert row.exploitability == pytest.approx(uploaded[role].exploitability)
        place = [r.name for r in rows].index(entrant) + 1
        assert f"{entrant} as {role}: {place} of 4" in out
    assert f"tournament {t.id} finished" in out
    assert "defender standings (higher mean distance is better):" in out


def test_vector_q_learning_softmax(url):
    out = run(
        str(EXAMPLES / "vector_q_learning.py"),
        "--url",
        url("grpc"),
        "--envs",
        "4",
        "--steps",
        "50",
        "--chunk",
        "50",
        "--opponent",
        "random",
        "--temperature",
        "0.5",
    )
    for role in ("invader", "defender"):
        assert f"the {role}'s Q-table played softmax(Q / 0.5): exploitability" in out


def test_vector_bench(server):
    out = run(
        str(EXAMPLES.parent / "scripts" / "vector_bench.py"),
        "--grpc",
        server.grpc_target,
        "--rest",
        server.http_url,
        "--envs",
        "8",
        "--single-steps",
        "200",
        "--vector-steps",
        "50",
        "--warmup",
        "10",
        "--runs",
        "2",
        "--profile",
        "5",
    )
    for kind in ("single grpc", "vector grpc", "vector rest"):
        assert re.search(rf"^run 2: {kind}: [\d,]+ env-steps/s$", out, re.M), out
    assert re.search(r"^  vector grpc: [\d,]+ env-steps/s \(\d+\.\dx single grpc\)$", out, re.M)
    assert "function calls" in out  # the profile
