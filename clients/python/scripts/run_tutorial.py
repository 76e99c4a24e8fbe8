#!/usr/bin/env python3
"""Runs the Python of clients/TUTORIAL.md: its ```python blocks in order, in one
namespace, against the server at --rest and --grpc (the tutorial's default addresses
replaced). The tests run it (tests/test_tutorial.py), and so do the browser tests, which
then open the page of the tournament it creates.

    python clients/python/scripts/run_tutorial.py --rest http://127.0.0.1:8080 --grpc 127.0.0.1:50051
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

TUTORIAL = Path(__file__).resolve().parents[2] / "TUTORIAL.md"
BLOCK = re.compile(r"```python\n(.*?)\n```", re.DOTALL)


def blocks(path: Path = TUTORIAL) -> list[str]:
    """The tutorial's Python blocks, in order."""
    return BLOCK.findall(path.read_text(encoding="utf-8"))


def source(rest: str, grpc: str, path: Path = TUTORIAL) -> str:
    """The blocks as one program for the server at ``rest`` and ``grpc``."""
    code = "\n\n".join(blocks(path))
    return code.replace("http://127.0.0.1:8080", rest).replace("127.0.0.1:50051", grpc)


def run(rest: str, grpc: str, path: Path = TUTORIAL) -> dict:
    """Runs the tutorial; returns its namespace."""
    namespace: dict = {"__name__": "tutorial"}
    exec(compile(source(rest, grpc, path), str(path), "exec"), namespace)
    return namespace


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rest", required=True, help="the server's REST address, http://host:port")
    p.add_argument("--grpc", required=True, help="the server's gRPC address, host:port")
    args = p.parse_args(argv)
    run(args.rest, args.grpc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
