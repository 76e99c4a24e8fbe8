#!/usr/bin/env python3
"""Env-steps per second of TerritoryVectorEnv against the single TerritoryEnv, in one run.

Against one server and one opponent policy (default `paper-6x6/defender/random`), with
random actions drawn beforehand, each repeated ``--runs`` times:

- ``single grpc``: one ``TerritoryEnv`` over gRPC (the ``Play`` stream), ``reset()``
  after every episode: steps per second;
- ``vector grpc``: ``TerritoryVectorEnv`` with ``--envs`` matches over the
  ``PlayBatch`` stream: env-steps per second (batch steps x matches);
- ``vector rest``: the same over REST (``POST /v1/batches/{id}/step``).

It prints every run, the medians and the ratio of each vector rate to the single env's.

    python scripts/vector_bench.py --grpc 127.0.0.1:50051 --rest http://127.0.0.1:8080
    python scripts/vector_bench.py --serve target/release/territory --runs 5
    python scripts/vector_bench.py --serve target/release/territory --profile 30

``--engine grpcio`` runs the ``vector grpc`` stream on grpcio instead of the h2 engine.
``--serve BIN`` starts ``BIN serve`` on free loopback ports with a temporary database
for the run (and stops it after). ``--profile N`` prints cProfile's N most expensive
functions (by own time) of one extra ``vector grpc`` run.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from territory_client import TerritoryEnv, TerritoryVectorEnv

_LISTENING = re.compile(r"listening http=(\S+) grpc=(\S+)")
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--grpc", default="127.0.0.1:50051", help="the gRPC address (host:port)")
    p.add_argument(
        "--rest", default="http://127.0.0.1:8080", help="the REST address (http://host:port)"
    )
    p.add_argument(
        "--serve",
        metavar="BIN",
        help="start `BIN serve` on free ports with a temporary database (ignores --grpc/--rest)",
    )
    p.add_argument("--preset", default="paper-6x6", help="default paper-6x6")
    p.add_argument("--opponent", default="random", help="the defender's policy (default random)")
    p.add_argument("--envs", type=int, default=64, help="matches of the vector env (default 64)")
    p.add_argument(
        "--single-steps", type=int, default=5000, help="steps of a single-env run (default 5000)"
    )
    p.add_argument(
        "--vector-steps",
        type=int,
        default=1000,
        help="batch steps of a vector run (default 1000, i.e. 64,000 env-steps at 64 envs)",
    )
    p.add_argument("--runs", type=int, default=5, help="repetitions of each (default 5)")
    p.add_argument("--warmup", type=int, default=200, help="untimed steps first (default 200)")
    p.add_argument("--no-rest", action="store_true", help="skip the vector env over REST")
    p.add_argument(
        "--engine",
        choices=("h2", "grpcio"),
        default=None,
        help="the PlayBatch stream's engine of the vector env over gRPC (default h2)",
    )
    p.add_argument(
        "--profile",
        type=int,
        metavar="N",
        default=0,
        help="profile one more vector grpc run and print its N costliest functions",
    )
    p.add_argument("--seed", type=int, default=1, help="seed of the matches (default 1)")
    return p.parse_args(argv)


class Served:
    """``BIN serve`` on free loopback ports with a temporary database."""

    def __init__(self, binary: str) -> None:
        self.tmp = tempfile.TemporaryDirectory(prefix="territory-bench-")
        self.log_path = Path(self.tmp.name) / "server.log"
        self._log = open(self.log_path, "wb")
        db = Path(self.tmp.name) / "territory.db"
        cmd = [binary, "serve", "--http", "127.0.0.1:0", "--grpc", "127.0.0.1:0"]
        cmd += ["--db", f"sqlite://{db}"]
        self.process = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env={**os.environ, "NO_COLOR": "1"},
        )
        deadline = time.monotonic() + 180
        while True:
            text = _ANSI.sub("", self.log_path.read_text(errors="replace"))
            m = _LISTENING.search(text)
            if m:
                self.rest, self.grpc = f"http://{m.group(1)}", m.group(2)
                return
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise SystemExit(f"the server did not start:\n{text[-2000:]}")
            time.sleep(0.05)

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()
        self.tmp.cleanup()


def single_run(args, url: str, seed: int) -> float:
    env = TerritoryEnv(url, preset=args.preset, opponent=args.opponent, transport="grpc")
    n = env.action_space.n
    plan = np.random.default_rng(seed).integers(0, n, 8192).tolist()
    try:
        env.reset(seed=seed)
        step, reset = env.step, env.reset
        for i in range(args.warmup):
            _, _, term, trunc, _ = step(plan[i & 8191])
            if term or trunc:
                reset()
        started = time.perf_counter()
        for i in range(args.single_steps):
            _, _, term, trunc, _ = step(plan[i & 8191])
            if term or trunc:
                reset()
        return args.single_steps / (time.perf_counter() - started)
    finally:
        env.close()


def vector_run(args, url: str, transport: str, seed: int, profile: int = 0) -> float:
    engine = args.engine if transport == "grpc" else None
    env = TerritoryVectorEnv(
        url,
        args.envs,
        preset=args.preset,
        opponent=args.opponent,
        transport=transport,
        engine=engine,
    )
    plan = np.random.default_rng(seed).integers(0, env.single_action_space.n, (64, args.envs))
    try:
        env.reset(seed=seed)
        step = env.step
        for i in range(min(args.warmup, 50)):
            step(plan[i & 63])
        profiler = cProfile.Profile() if profile else None
        if profiler is not None:
            profiler.enable()
        started = time.perf_counter()
        for i in range(args.vector_steps):
            step(plan[i & 63])
        elapsed = time.perf_counter() - started
        if profiler is not None:
            profiler.disable()
            out = io.StringIO()
            pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(profile)
            print(out.getvalue())
        return args.vector_steps * args.envs / elapsed
    finally:
        env.close()


def main(argv=None) -> int:
    args = parse_args(argv)
    served = Served(args.serve) if args.serve else None
    grpc_url, rest_url = (served.grpc, served.rest) if served else (args.grpc, args.rest)
    kinds = ["single grpc", "vector grpc"] + ([] if args.no_rest else ["vector rest"])
    rates: dict[str, list[float]] = {k: [] for k in kinds}
    try:
        print(
            f"{args.preset}, invader against {args.opponent}; single env {args.single_steps} "
            f"steps a run, vector env {args.envs} envs x {args.vector_steps} steps a run "
            f"(PlayBatch engine {args.engine or 'h2'})"
        )
        for run in range(args.runs):
            seed = args.seed + run
            for kind in kinds:
                if kind == "single grpc":
                    rate = single_run(args, grpc_url, seed)
                elif kind == "vector grpc":
                    rate = vector_run(args, grpc_url, "grpc", seed)
                else:
                    rate = vector_run(args, rest_url, "rest", seed)
                rates[kind].append(rate)
                print(f"run {run + 1}: {kind}: {rate:,.0f} env-steps/s")
        medians = {k: statistics.median(v) for k, v in rates.items()}
        print(f"medians over {args.runs} run(s):")
        base = medians["single grpc"]
        for kind in kinds:
            ratio = "" if kind == "single grpc" else f" ({medians[kind] / base:.1f}x single grpc)"
            print(f"  {kind}: {medians[kind]:,.0f} env-steps/s{ratio}")
        if args.profile:
            print(f"profile of one vector grpc run ({args.vector_steps} steps):")
            vector_run(args, grpc_url, "grpc", args.seed, profile=args.profile)
    finally:
        if served is not None:
            served.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
