#!/usr/bin/env python3
"""A random agent: plays seats of a live match with uniformly random legal actions.

python examples/random_agent.py --url 127.0.0.1:50051 --episodes 20
python examples/random_agent.py --url http://127.0.0.1:8080 --transport rest --role defender --opponent nash
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter

from territory_client import TerritoryError, TerritoryParallelEnv


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--url",
        help="server address of the transport: host:port for gRPC (default 127.0.0.1:50051), http://host:port for REST (default http://127.0.0.1:8080)",
    )
    p.add_argument(
        "--transport",
        default=None,
        choices=["grpc", "grpc-unary", "rest"],
        help="grpc: the Play stream; grpc-unary: a Step call a move; rest "
        "(default: rest for an http:// or https:// --url, else grpc)",
    )
    p.add_argument("--preset", default="paper-6x6", help="preset game (default paper-6x6)")
    p.add_argument(
        "--role",
        default="invader",
        choices=["invader", "defender", "both"],
        help="the seat(s) played here (default invader)",
    )
    p.add_argument(
        "--opponent",
        default=None,
        help="server policy of the other seat, e.g. minimax-q or paper-6x6/defender/nash (default random)",
    )
    p.add_argument("--episodes", type=int, default=20, help="episodes to play (default 20)")
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the match and of the agent (default 0)"
    )
    p.add_argument("--render", action="store_true", help="print the grid after every move")
    return p.parse_args(argv)


def run(args: argparse.Namespace) -> int:
    seats = ("invader", "defender") if args.role == "both" else (args.role,)
    env = TerritoryParallelEnv(
        args.url,
        preset=args.preset,
        seats=seats,
        opponent=None if args.role == "both" else args.opponent,
        transport=args.transport,
        render_mode="human" if args.render else None,
    )
    returns = {a: 0.0 for a in env.possible_agents}
    outcomes: Counter[str] = Counter()
    distances = []
    steps = 0
    try:
        for episode in range(args.episodes):
            obs, _ = env.reset(seed=args.seed if episode == 0 else None)
            if episode == 0:
                for i, agent in enumerate(env.possible_agents):
                    env.action_space(agent).seed(args.seed + i)
            while env.agents:
                actions = {
                    a: env.action_space(a).sample(mask=obs[a]["action_mask"]) for a in env.agents
                }
                obs, rewards, _, _, infos = env.step(actions)
                steps += 1
                for a, r in rewards.items():
                    returns[a] += r
            info = next(iter(infos.values()))
            outcomes[info["outcome"]] += 1
            distances.append(info["distance"])
        print(
            f"match {env.match_id}: {args.episodes} episodes, {steps} moves, opponent {env.opponent or '(both seats here)'}"
        )
        for a in env.possible_agents:
            print(f"  {a}: mean return {returns[a] / args.episodes:+.3f}")
        print(
            f"  mean terminal distance {sum(distances) / len(distances):.3f}; "
            + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items()))
        )
    finally:
        env.close()
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.role == "both" and args.opponent is not None:
        # A flag that would do nothing is a mistake to point out, not to ignore.
        print(
            f"error: --opponent {args.opponent} names the server policy of the other seat, and with "
            "--role both (the default) both seats are played here: pass --role invader or "
            "--role defender, or leave --opponent out",
            file=sys.stderr,
        )
        return 2
    if args.opponent is None and args.role != "both":
        args.opponent = "random"
    try:
        return run(args)
    except TerritoryError as e:  # a bad --url, a refusal: one line, no traceback
        if e.code in ("policy_not_found", "policy_mismatch") and args.opponent is not None:
            # Raised by the match's creation, before any move: the flag is what to fix.
            print(f"error: --opponent {args.opponent}: {e.message}", file=sys.stderr)
            return 2
        print(f"error: {e.code}: {e.message}", file=sys.stderr)
        return 2 if e.code == "invalid_address" else 1


if __name__ == "__main__":
    raise SystemExit(main())
