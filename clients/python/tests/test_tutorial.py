"""clients/TUTORIAL.md's Python, run against the test server: every step of the journey,
from a match to the tournament's page."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import run_tutorial  # noqa: E402


def test_the_tutorial_has_its_steps():
    assert len(run_tutorial.blocks()) == 7  # steps 2 to 8


def test_the_tutorial_runs(server, capsys, rest):
    ns = run_tutorial.run(server.http_url, server.grpc_target)
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert re.match(r"a match: (capture|invasion|truncated) at distance \d+$", lines[0]), out
    assert re.search(r"^trained: the invader saw \d+ positions, the defender \d+$", out, re.M), out

    # The documents are the server's: it accepted their hashes as they are.
    mine = ns["mine"]
    for role, policy in mine.items():
        assert policy.role == role and policy.hash == ns["documents"][role]["hash"]
        assert policy.name == f"tutorial/{ns['tag']}/{role}"
    # The listing's exploitability is what the tutorial printed, and it is exact: none
    # below 0 (beyond the solver's tolerance), the Nash invader's 0.
    listed = {p.name: p for p in rest.list_policies()}
    for name in (mine["invader"].name, mine["defender"].name, "paper-6x6/invader/nash"):
        value = listed[name].exploitability
        assert value is not None and value >= -1e-9
        assert f"exploitability of {name}: {value:.3f}" in lines, out
    assert listed["paper-6x6/invader/nash"].exploitability == pytest.approx(0.0, abs=1e-9)

    # The tournament: three entrants, six pairings, four of them the remote agent's.
    final = rest.get_tournament(ns["created"].id)
    assert final.status == "finished" and final.progress.total == 6 == final.progress.done
    assert "greedy played 4 matches; the tournament is finished" in lines, out
    for role in ("defender", "invader"):
        rows = {s.name: s for s in getattr(final.standings, role)}
        assert sorted(rows) == ["greedy", "minimax-q", "q-table"]
        assert all(s.episodes == 20 for s in rows.values())  # two pairings of ten a role
        # A server-side entrant's exploitability in a role is its policy's.
        assert rows["q-table"].exploitability == pytest.approx(
            listed[mine[role].name].exploitability, abs=1e-9
        )
    assert lines[-1] == f"the tournament's page: {server.http_url}/#/tournaments/{final.id}"


def test_the_runner_is_a_program(server, tmp_path):
    """The script the browser tests run: it prints the page's address last."""
    import subprocess

    proc = subprocess.run(
        [
            sys.executable,
            str(Path(run_tutorial.__file__)),
            "--rest",
            server.http_url,
            "--grpc",
            server.grpc_target,
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"the tournament's page: http://\S+/#/tournaments/tr_\w+\n$", proc.stdout)
