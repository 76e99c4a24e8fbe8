#!/usr/bin/env python3
"""Runs the code blocks of the project's Markdown, each alone, against a running server.

Every fenced block in ```python, ```ts / ```typescript / ```js / ```javascript or
```sh / ```bash / ```shell of the files given is run on its own, as a reader who copies
it would run it, with a time limit: Python with the given interpreter (the client's
virtual environment), TypeScript and JavaScript compiled with the Node client's `tsc` in
a folder inside clients/node (so `import ... from "territory-client"` resolves to the
package, as in a project that installed it) and run with node, shell with
`bash -e -o pipefail` from the repository root.

A block that cannot run alone says so on the line before its fence, with the reason:

    <!-- not run: a fragment: continues the block above -->

(other HTML comments, such as the `<!-- run -->` markers the clients' own tests read, may
stand between the marker and the fence). Marked blocks are skipped and counted.

    doc_blocks.py --python .venv/bin/python FILE.md ...        # run them
    doc_blocks.py --list FILE.md ...                           # list them, run nothing

Exit status 0 when every unmarked block ran and exited 0; else 1, after naming each
failure by file, line and language, with its output.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

ROOT = Path(__file__).resolve().parents[1]
NODE_PACKAGE = ROOT / "clients" / "node"

LANGUAGES = {
    "python": "python",
    "py": "python",
    "ts": "ts",
    "typescript": "ts",
    "js": "js",
    "javascript": "js",
    "sh": "sh",
    "bash": "sh",
    "shell": "sh",
}
FENCE = re.compile(r"^```\s*([A-Za-z0-9_+-]*)\s*$")
COMMENT = re.compile(r"^\s*<!--(.*?)-->\s*$")
NOT_RUN = re.compile(r"^\s*not run:\s*(.+?)\s*$", re.S)


@dataclass
class Block:
    file: str  # relative to the repository root
    line: int  # of the opening fence, from 1
    language: str  # python, ts, js, sh
    code: str
    skip: Optional[str]  # the reason, for a block marked `not run`

    @property
    def where(self) -> str:
        return f"{self.file}:{self.line} ({self.language} block)"


def blocks_of(path: Path) -> list[Block]:
    """The runnable-language blocks of a Markdown file, with their markers."""
    lines = path.read_text(encoding="utf-8").splitlines()
    rel = str(path.resolve().relative_to(ROOT))
    found: list[Block] = []
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        start = i
        tag = m.group(1).lower()
        j = i + 1
        while j < len(lines) and not lines[j].startswith("```"):
            j += 1
        if tag in LANGUAGES:
            skip = None
            k = start - 1
            while k >= 0 and COMMENT.match(lines[k]):
                note = NOT_RUN.match(COMMENT.match(lines[k]).group(1))
                if note:
                    skip = note.group(1)
                k -= 1
            found.append(
                Block(rel, start + 1, LANGUAGES[tag], "\n".join(lines[start + 1 : j]) + "\n", skip)
            )
        i = j + 1
    return found


TSCONFIG = {
    "compilerOptions": {
        "target": "ES2022",
        "module": "NodeNext",
        "moduleResolution": "NodeNext",
        "lib": ["ES2022"],
        "types": ["node"],
        "strict": True,
        "skipLibCheck": True,
        "allowJs": True,
        "checkJs": False,
    }
}


def run_block(block: Block, python: str, timeout: float, work: Path) -> tuple[bool, str]:
    """Runs one block alone; returns (passed, output)."""
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    if block.language == "python":
        script = work / "block.py"
        script.write_text(block.code, encoding="utf-8")
        cmd = [python, str(script)]
        cwd = ROOT
    elif block.language == "sh":
        script = work / "block.sh"
        script.write_text(block.code, encoding="utf-8")
        # The client's virtual environment first on PATH: `python` and `pip` are its.
        env["PATH"] = f"{Path(python).parent}{os.pathsep}{env.get('PATH', '')}"
        cmd = ["bash", "-e", "-o", "pipefail", str(script)]
        cwd = ROOT
    else:
        # Inside the package, so that "territory-client" resolves to it (a package's
        # self-reference), with examples/agent.ts beside it as the README's `./agent.js`.
        folder = Path(tempfile.mkdtemp(prefix="doc-block-", dir=NODE_PACKAGE / "dist"))
        main = folder / ("main.ts" if block.language == "ts" else "main.mjs")
        main.write_text(block.code, encoding="utf-8")
        shutil.copy(NODE_PACKAGE / "examples" / "agent.ts", folder / "agent.ts")
        if block.language == "ts":
            config = dict(TSCONFIG, files=["main.ts", "agent.ts"])
            (folder / "tsconfig.json").write_text(json.dumps(config), encoding="utf-8")
            tsc = NODE_PACKAGE / "node_modules" / "typescript" / "bin" / "tsc"
            compiled = subprocess.run(
                ["node", str(tsc), "-p", str(folder / "tsconfig.json")],
                capture_output=True,
                text=True,
                timeout=timeout,
                check=False,
            )
            if compiled.returncode != 0:
                return False, "tsc refused the block:\n" + compiled.stdout + compiled.stderr
            cmd = ["node", str(folder / "main.js")]
        else:
            cmd = ["node", str(main)]
        cwd = folder
    # A session of its own, so that a time limit (or a block that leaves a process
    # behind) ends every process the block started, not only the first.
    proc = subprocess.Popen(
        cmd,
        cwd=cwd,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill_group(proc.pid)
        out, err = proc.communicate()
        return False, f"timed out after {timeout:.0f} s\n{out}{err}"
    finally:
        _kill_group(proc.pid)
    output = out + err
    if proc.returncode != 0:
        return False, f"exit status {proc.returncode}\n{output}"
    return True, output


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


CARGO = re.compile(r"(^|[\s;&|(])cargo\s", re.M)


def main(argv: Optional[list[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("files", nargs="+", type=Path, help="Markdown files")
    p.add_argument("--python", default=sys.executable, help="the interpreter of python blocks")
    p.add_argument("--timeout", type=float, default=120, help="seconds a block (default 120)")
    p.add_argument("--list", action="store_true", help="list the blocks and their markers")
    p.add_argument("--only", help="run only the blocks whose FILE:LINE starts with this")
    args = p.parse_args(argv)

    blocks = [b for f in args.files for b in blocks_of(f)]
    if args.only:
        blocks = [b for b in blocks if f"{b.file}:{b.line}".startswith(args.only)]
    if args.list:
        for b in blocks:
            first = b.code.strip().splitlines()[0] if b.code.strip() else ""
            mark = f"not run: {b.skip}" if b.skip else "run"
            print(f"{b.where}: {mark} | {first[:70]}")
        return 0

    failures: list[tuple[Block, str]] = []
    ran = 0
    marked: dict[str, list[Block]] = {}
    (NODE_PACKAGE / "dist").mkdir(exist_ok=True)
    for b in blocks:
        if b.skip:
            marked.setdefault(b.skip, []).append(b)
            continue
        ran += 1
        if b.language == "sh" and CARGO.search(b.code):
            # Never built here: a block that runs cargo compiles (minutes), or waits on a build.
            failures.append((b, "runs cargo: mark it <!-- not run: the reason --> (CI builds once, before)"))
            print(f"FAIL {b.where}: runs cargo and is not marked", flush=True)
            continue
        started = time.monotonic()
        with tempfile.TemporaryDirectory(prefix="doc-block-") as work:
            ok, output = run_block(b, args.python, args.timeout, Path(work))
        took = time.monotonic() - started
        print(f"{'ok  ' if ok else 'FAIL'} {b.where} in {took:.1f} s", flush=True)
        if not ok:
            failures.append((b, output))
            print("---- the block:\n" + b.code + "---- its output:\n" + output.rstrip() + "\n----", flush=True)
    for folder in (NODE_PACKAGE / "dist").glob("doc-block-*"):
        shutil.rmtree(folder, ignore_errors=True)

    skipped = sum(len(v) for v in marked.values())
    print(f"\ndoc blocks: {ran} run, {skipped} marked not run, {len(failures)} failed")
    for reason, bs in sorted(marked.items(), key=lambda kv: -len(kv[1])):
        print(f"  marked ({len(bs)}): {reason}: " + ", ".join(f"{b.file}:{b.line}" for b in bs))
    for b, _ in failures:
        print(f"  FAILED: {b.where}")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
