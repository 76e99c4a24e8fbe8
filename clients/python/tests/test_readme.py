"""The ```sh blocks of clients/README.md marked `<!-- run -->`, run with bash against
the test server, so that the documented protocol cannot drift from the server."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[2] / "README.md"
BLOCK = re.compile(r"<!-- run -->\s*\n```sh\n(.*?)\n```", re.DOTALL)


def blocks() -> list[str]:
    return BLOCK.findall(README.read_text(encoding="utf-8"))


def test_the_readme_has_its_runnable_blocks():
    assert len(blocks()) == 3


@pytest.mark.skipif(shutil.which("curl") is None, reason="curl is not installed")
def test_the_curl_walkthrough_runs(server):
    script = "set -euo pipefail\n" + "\n".join(blocks()) + "\n"
    proc = subprocess.run(
        ["bash", "-c", script],
        env={**os.environ, "TERRITORY": server.http_url},
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    out = proc.stdout
    assert proc.returncode == 0, f"exit {proc.returncode}\nstdout:\n{out}\nstderr:\n{proc.stderr}"
    lines = out.splitlines()
    match_id = re.fullmatch(r"match (m_[0-9a-f]+)", lines[0]).group(1)
    assert lines[1].startswith(
        'first observation: {"role": "invader", "episode": 1, "step": 0, "invader": [0, 0]'
    )
    moves = [l for l in lines if l.startswith("move ")]
    assert moves and moves[0].startswith("move 1: invader right, defender ")
    over = next(l for l in lines if l.startswith("episode over: "))
    m = re.fullmatch(
        r'episode over: \{"kind": "(capture|invasion)", "distance": (\d+)\}, reward (-?[\d.]+)',
        over,
    )
    assert m, over
    kind, distance, reward = m.group(1), int(m.group(2)), float(m.group(3))
    assert reward == (10.0 if kind == "invasion" else -distance)
    rest = lines[lines.index(over) + 1 :]
    assert rest[0] == "2"  # the new episode
    assert f'"episodes": 1, "captures": {int(kind == "capture")}' in rest[1]
    assert re.fullmatch(
        rf"episode 1: {kind} at distance {distance}, moves( [rdlu]{{2}}){{{len(moves)}}}", rest[2]
    ), rest[2]
    assert rest[3] == "closed"
    assert rest[4].startswith('{"error":{"code":"match_over"') and rest[4].endswith("HTTP 409")
    assert match_id in rest[4]


PY_README = Path(__file__).resolve().parents[1] / "README.md"
PY_BLOCK = re.compile(r"```python\n(.*?)\n```", re.DOTALL)


def test_the_python_readme_examples_run(server, capsys):
    """The ```python blocks of clients/python/README.md in turn, in one namespace, with
    the test server's addresses."""
    blocks = PY_BLOCK.findall(PY_README.read_text(encoding="utf-8"))
    assert len(blocks) == 7
    namespace: dict = {}
    for index, block in enumerate(blocks):
        code = block.replace("http://127.0.0.1:8080", server.http_url).replace(
            "127.0.0.1:50051", server.grpc_target
        )
        exec(
            compile(code, f"clients/python/README.md, python block {index + 1}", "exec"), namespace
        )
    out = capsys.readouterr().out
    assert "Observation(role='invader', episode=1, step=0" in out
    assert re.search(r"Outcome\(kind='(capture|invasion)', distance=\d+\) -?\d+\.\d", out), out
    assert "match_over 409" in out
    # The uploaded table, with its exact exploitability from the server.
    uploaded = namespace["uploaded"]
    assert f"\n{uploaded.id} {uploaded.exploitability}\n" in out and uploaded.exploitability > 0
    assert uploaded.hash == namespace["doc"]["hash"]
    # The vector env: 64 matches a step, and a batch session's first step.
    assert "(64, 2) (64, 4) float64\n" in out
    m = re.search(r"^episodes: (\d+) batch b_\w+ of 64 matches$", out, re.M)
    assert m and int(m.group(1)) > 0, out
    assert "['moved' 'moved' 'moved' 'moved'] [1 1 6 6]\n" in out
    # Eight seats in one event loop, each one episode against the random defender.
    kinds = re.search(r"^\[('(capture|invasion|truncated)'(, )?){8}\]$", out, re.M)
    assert kinds, out
    # The tournament: six matches of 20 episodes for the remote entrant, then its row.
    assert "\nfinished 6 120\n" in out, out
    assert "Standing(name='me', episodes=60, " in out


@pytest.mark.skipif(shutil.which("curl") is None, reason="curl is not installed")
def test_the_readme_says_what_curl_prints_for_http1_on_the_grpc_port(server):
    """The protocol's paragraph on addresses quotes curl's own words for an HTTP/1.1
    request sent to the gRPC port."""
    proc = subprocess.run(
        ["curl", "-sS", f"http://{server.grpc_target}/v1/presets"],
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )
    assert proc.returncode != 0
    said = proc.stderr.strip()
    assert said, proc
    text = " ".join(README.read_text(encoding="utf-8").split())
    assert f"(curl says `{said}`)" in text, said
