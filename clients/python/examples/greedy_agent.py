#!/usr/bin/env python3
"""A greedy agent: the invader steps toward the territory, the defender toward the invader.

Each move takes the legal action whose resulting cell is closest to the target
(Manhattan distance; the defender breaks ties by Chebyshev distance, the shape of its
capture region), ties broken at random.

    python examples/greedy_agent.py --url 127.0.0.1:50051 --role both --episodes 10
    python examples/greedy_agent.py --role invader --opponent minimax-q
"""

from __future__ import annotations

import argparse
import random
import sys
from collections import Counter

from territory_client import TerritoryError, TerritoryParallelEnv

MOVES = {"up": (0, -1), "down": (0, 1), "left": (-1, 0), "right": (1, 0), "stay": (0, 0)}


def moved(cell, action, width, height):
    dx, dy = MOVES[action]
    x, y = cell[0] + dx, cell[1] + dy
    if 0 <= x < width and 0 <= y < height:
        return x, y
    return tuple(cell)  # a move off the grid leaves the player where it is


def greedy(role, obs, names, game, rng: random.Random) -> int:
    w, h = game["width"], game["height"]
    me = obs[role]
    target = obs["territory"] if role == "invader" else obs["invader"]

    def score(k):
        x, y = moved(me, names[k], w, h)
        manhattan = abs(x - target[0]) + abs(y - target[1])
        chebyshev = max(abs(x - target[0]), abs(y - target[1]))
        return (manhattan, chebyshev) if role == "defender" else (manhattan,)

    legal = [k for k in range(len(names)) if obs["action_mask"][k]]
    best = min(score(k) for k in legal)
    return rng.choice([k for k in legal if score(k) == best])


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
        default="both",
        choices=["invader", "defender", "both"],
        help="the seat(s) played greedily here (default both)",
    )
    p.add_argument(
        "--opponent",
        default=None,
        help="server policy of the other seat when one seat is played here (default random)",
    )
    p.add_argument("--episodes", type=int, default=10, help="episodes to play (default 10)")
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the match and of the tie breaks (default 0)"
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
    rng = random.Random(args.seed)
    outcomes: Counter[str] = Counter()
    distances, lengths = [], []
    returns = {a: 0.0 for a in env.possible_agents}
    try:
        for episode in range(args.episodes):
            obs, infos = env.reset(seed=args.seed if episode == 0 else None)
            while env.agents:
                actions = {}
                for a in env.agents:
                    # The seat's own observation holds both cells and the territory.
                    view = dict(obs[a])
                    actions[a] = greedy(a, view, env.action_names(a), env.game, rng)
                obs, rewards, _, _, infos = env.step(actions)
                for a, r in rewards.items():
                    returns[a] += r
            info = next(iter(infos.values()))
            outcomes[info["outcome"]] += 1
            distances.append(info["distance"])
            lengths.append(info["step"])
            print(
                f"episode {episode + 1}: {info['outcome']} at distance {info['distance']} after {info['step']} moves"
            )
        print(
            f"match {env.match_id}: greedy {', '.join(env.possible_agents)} against {env.opponent or 'each other'}"
        )
        for a in env.possible_agents:
            print(f"  {a}: mean return {returns[a] / args.episodes:+.3f}")
        print(
            f"  mean terminal distance {sum(distances) / len(distances):.3f}, mean length {sum(lengths) / len(lengths):.1f}; "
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
