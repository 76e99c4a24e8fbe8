"""Steps per second of dm_env_rpc's stock ``dm_env_adaptor`` against a server.

    python scripts/dm_env_bench.py --target 127.0.0.1:50051 [--steps 3000]
    python scripts/dm_env_bench.py --catch /tmp/catch_environment.py [--steps 3000]

``--target`` plays paper-6x6 against the reference defender on a running territory
server; ``--catch`` serves dm_env_rpc's example Catch environment (the file
``examples/catch_environment.py`` of the upstream repository, which the PyPI package does
not ship) from a child process on a free port, as its own test does (a one-thread grpcio
server), and plays it. Either way the client is one adaptor in this process stepping with
random actions, rolling episodes over by plain steps. Prints one JSON line: steps/s and
the client's CPU seconds per step (the rest of the wall time is the server's and the
transport's).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import grpc
import numpy as np
from dm_env_rpc.v1 import connection, dm_env_adaptor, dm_env_rpc_pb2

CATCH_SERVER = """
import importlib.util, sys
from concurrent import futures
import grpc
from dm_env_rpc.v1 import dm_env_rpc_pb2_grpc
spec = importlib.util.spec_from_file_location("catch_environment", sys.argv[1])
catch = importlib.util.module_from_spec(spec)
spec.loader.exec_module(catch)
server = grpc.server(futures.ThreadPoolExecutor(max_workers=1))
dm_env_rpc_pb2_grpc.add_EnvironmentServicer_to_server(catch.CatchEnvironmentService(), server)
port = server.add_insecure_port("127.0.0.1:0")
server.start()
print(port, flush=True)
server.wait_for_termination()
"""


def play(target: str, steps: int, settings: dict, action_name: str, values: list[int],
         dtype) -> dict:
    conn = connection.Connection(grpc.insecure_channel(target))
    env, world = dm_env_adaptor.create_and_join_world(conn, settings, {})
    rng = np.random.default_rng(0)
    env.step({})
    for _ in range(100):  # warm-up
        env.step({action_name: dtype(values[rng.integers(len(values))])})
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        env.step({action_name: dtype(values[rng.integers(len(values))])})
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    env.close()
    conn.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=world))
    conn.close()
    return {
        "steps": steps,
        "steps_per_s": round(steps / wall, 1),
        "client_cpu_ms_per_step": round(1000 * cpu / steps, 3),
        "wall_ms_per_step": round(1000 * wall / steps, 3),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--target", help="a territory server's gRPC address")
    ap.add_argument("--catch", help="path of dm_env_rpc's examples/catch_environment.py")
    ap.add_argument("--steps", type=int, default=3000)
    args = ap.parse_args()
    if args.target:
        r = play(args.target, args.steps, {"seed": 1}, "action", [0, 1, 2, 3], np.int32)
        print(json.dumps({"server": "territory", **r}))
    if args.catch:
        child = subprocess.Popen(
            [sys.executable, "-c", CATCH_SERVER, args.catch],
            stdout=subprocess.PIPE, text=True, env={**os.environ},
        )
        try:
            port = int(child.stdout.readline())
            r = play(f"127.0.0.1:{port}", args.steps, {}, "paddle", [-1, 0, 1], np.int8)
            print(json.dumps({"server": "catch", **r}))
        finally:
            child.terminate()
            child.wait()


if __name__ == "__main__":
    main()
