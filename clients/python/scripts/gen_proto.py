#!/usr/bin/env python3
"""Generates the gRPC stubs of territory_client from proto/territory/v1/territory.proto.

    python scripts/gen_proto.py            # regenerate src/territory_client/_pb/
    python scripts/gen_proto.py --check    # regenerate into a temporary folder, diff, exit 1 on a change

grpc_tools writes `from territory.v1 import territory_pb2` into the service module (the
proto's package path); the stubs live in `territory_client._pb`, so that import is
rewritten to a relative one. The rewrite is checked: the script fails if the expected
line is missing (a grpcio-tools release that changes its output must be looked at).
Needs the `grpcio-tools` version pinned in pyproject.toml's `test` extra, so that the
committed files are reproducible byte for byte.
"""

from __future__ import annotations

import argparse
import difflib
import re
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
PACKAGE = HERE.parent / "src" / "territory_client" / "_pb"
PROTO_ROOT = HERE.parent.parent.parent / "proto"
PROTO = "territory/v1/territory.proto"
FILES = ("territory_pb2.py", "territory_pb2.pyi", "territory_pb2_grpc.py")
ABSOLUTE_IMPORT = re.compile(r"^from territory\.v1 import territory_pb2 as ", re.MULTILINE)


def generate(out: Path) -> None:
    """Writes the three stub files into `out`."""
    from grpc_tools import protoc

    import grpc_tools

    with tempfile.TemporaryDirectory() as tmp:
        include = Path(grpc_tools.__file__).parent / "_proto"
        args = [
            "grpc_tools.protoc",
            f"-I{PROTO_ROOT}",
            f"-I{include}",
            f"--python_out={tmp}",
            f"--pyi_out={tmp}",
            f"--grpc_python_out={tmp}",
            str(PROTO_ROOT / PROTO),
        ]
        if protoc.main(args) != 0:
            raise SystemExit("protoc failed")
        generated = Path(tmp) / "territory" / "v1"
        out.mkdir(parents=True, exist_ok=True)
        for name in FILES:
            text = (generated / name).read_text(encoding="utf-8")
            if name == "territory_pb2_grpc.py":
                text, n = ABSOLUTE_IMPORT.subn("from . import territory_pb2 as ", text)
                if n != 1:
                    raise SystemExit(
                        f"{name}: expected one `from territory.v1 import territory_pb2` line, found {n}"
                    )
            elif "from territory.v1" in text or "import territory.v1" in text:
                raise SystemExit(f"{name}: an absolute import of territory.v1 was not rewritten")
            (out / name).write_text(text, encoding="utf-8")


def check() -> int:
    """Regenerates into a temporary folder and diffs against the committed stubs."""
    with tempfile.TemporaryDirectory() as tmp:
        generate(Path(tmp))
        changed = []
        for name in FILES:
            fresh = (Path(tmp) / name).read_text(encoding="utf-8")
            path = PACKAGE / name
            committed = path.read_text(encoding="utf-8") if path.exists() else ""
            if fresh != committed:
                changed.append(name)
                diff = difflib.unified_diff(
                    committed.splitlines(keepends=True),
                    fresh.splitlines(keepends=True),
                    f"committed/{name}",
                    f"regenerated/{name}",
                    n=1,
                )
                sys.stdout.writelines(list(diff)[:40])
    if changed:
        print(
            f"gRPC stubs are out of date: {', '.join(changed)}; "
            "run `python clients/python/scripts/gen_proto.py` and commit the result"
        )
        return 1
    print(f"gRPC stubs are up to date with {PROTO}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--check", action="store_true", help="fail if regenerating would change the committed stubs"
    )
    args = parser.parse_args()
    if args.check:
        return check()
    generate(PACKAGE)
    print(f"wrote {', '.join(FILES)} to {PACKAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
