#!/usr/bin/env python3
"""Steps per second of one Python agent against a server policy.

One agent plays the invader of one paper-6x6 match against a server policy (default
`paper-6x6/defender/random`) with random actions, resetting after every episode, and
reports moves per second (the resets' time included) and the per-move latency.

    python examples/bench.py --transport stream --url 127.0.0.1:50051 --steps 20000
    python examples/bench.py --transport rest --url http://127.0.0.1:8080 --steps 20000
    python examples/bench.py --transport grpc --url 127.0.0.1:50051 --steps 20000 --runs 3

Transports: `stream` (the gRPC Play stream: `PlaySession.act`), `grpc` (unary `Step`
calls) and `rest` (`POST /v1/matches/{id}/step` on one kept-alive connection).
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import time

from territory_client import GrpcClient, RestClient, TerritoryError, transport_of
from territory_client.address import DEFAULT_GRPC, DEFAULT_REST


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--transport",
        default=None,
        choices=["stream", "grpc", "rest"],
        help="stream: the Play stream; grpc: a unary Step a move; rest "
        "(default: rest for an http:// or https:// --url, else stream)",
    )
    p.add_argument(
        "--url",
        help="host:port of the gRPC port (default 127.0.0.1:50051) or http://host:port of the REST port (default http://127.0.0.1:8080)",
    )
    p.add_argument("--steps", type=int, default=10000, help="moves per run (default 10000)")
    p.add_argument(
        "--runs",
        type=int,
        default=1,
        help="runs, each in a new match; the median is printed last (default 1)",
    )
    p.add_argument(
        "--warmup", type=int, default=500, help="moves before timing starts (default 500)"
    )
    p.add_argument("--preset", default="paper-6x6", help="default paper-6x6")
    p.add_argument(
        "--opponent", default="random", help="the defender's server policy (default random)"
    )
    p.add_argument(
        "--engine",
        choices=["h2", "grpcio"],
        help="stream only: how the Play stream runs (default h2; grpcio: the grpcio channel)",
    )
    p.add_argument(
        "--raw",
        action="store_true",
        help="stream only: skip the conversion to StepResult (PlaySession.act_raw)",
    )
    p.add_argument("--seed", type=int, default=1, help="match seed (default 1)")
    return p.parse_args(argv)


def one_run(args, client, seed: int) -> tuple[float, float, float]:
    created = client.create_match(args.preset, invader="remote", defender=args.opponent, seed=seed)
    mid, token = created.id, created.tokens["invader"]
    legal = list(created.observation.legal_actions)
    rng = random.Random(seed)
    plan = [rng.choice(legal) for _ in range(4096)]
    if args.transport == "stream":
        session = client.play(mid, token, engine=args.engine)
        if args.raw:
            act = session.act_raw
        else:
            act = session.act
        reset = session.reset
    else:

        def act(a):
            return client.step(mid, token, a)

        def reset():
            return client.reset(mid, token)

    clock = time.perf_counter
    for i in range(args.warmup):
        if act(plan[i & 4095]).done:
            reset()
    latencies = []
    started = clock()
    for i in range(args.steps):
        t = clock()
        result = act(plan[i & 4095])
        latencies.append(clock() - t)
        if result.done:
            reset()
    elapsed = clock() - started
    if args.transport == "stream":
        session.close()
    else:
        client.close_match(mid, token)
    latencies.sort()
    p50 = latencies[len(latencies) // 2] * 1e6
    p99 = latencies[min(len(latencies) - 1, int(len(latencies) * 0.99))] * 1e6
    return args.steps / elapsed, p50, p99


def label(args) -> str:
    extra = [x for x in (args.engine, "raw" if args.raw else None) if x]
    return args.transport + (f" ({', '.join(extra)})" if extra else "")


def run(args: argparse.Namespace) -> int:
    if args.transport is None:
        args.transport = "rest" if transport_of(args.url) == "rest" else "stream"
    if (args.raw or args.engine) and args.transport != "stream":
        print("error: --raw and --engine are for --transport stream", file=sys.stderr)
        return 2
    if args.transport == "rest":
        client = RestClient(args.url or DEFAULT_REST)
    else:
        client = GrpcClient(args.url or DEFAULT_GRPC)
    rates = []
    try:
        for run in range(args.runs):
            rate, p50, p99 = one_run(args, client, args.seed + run)
            rates.append(rate)
            print(
                f"run {run + 1}: {label(args)}: {rate:,.0f} steps/s, p50 {p50:.0f} us, p99 {p99:.0f} us ({args.steps} moves)"
            )
    finally:
        client.close()
    print(f"median {label(args)}: {statistics.median(rates):,.0f} steps/s over {args.runs} run(s)")
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    stream = (args.transport or ("rest" if args.url and transport_of(args.url) == "rest" else "stream")) == "stream"
    ignored = [f for f, v in (("--engine", args.engine), ("--raw", args.raw)) if v] if not stream else []
    if ignored:
        # A flag that would do nothing is a mistake to point out, not to ignore.
        print(
            f"error: {' and '.join(ignored)} {'apply' if len(ignored) > 1 else 'applies'} to the Play stream only: pass --transport stream "
            "(with a host:port --url), or leave them out",
            file=sys.stderr,
        )
        return 2
    try:
        return run(args)
    except TerritoryError as e:  # a bad --url, a refusal: one line, no traceback
        print(f"error: {e.code}: {e.message}", file=sys.stderr)
        return 2 if e.code == "invalid_address" else 1


if __name__ == "__main__":
    raise SystemExit(main())
