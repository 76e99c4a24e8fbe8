#!/usr/bin/env python3
"""Tabular Q-learning over the network: an invader learns against a server policy.

The agent plays the invader of one live match against `paper-6x6/defender/minimax-q`
(by default), keeps a Q-table over the server's dense `state_id`, explores
epsilon-greedily, and prints its learning curve: per block of episodes, the mean return
and the mean terminal distance (lower is better for the invader; the game's Nash
value is a capture at distance 2), then the greedy policy's score.

    python examples/q_learning.py --url 127.0.0.1:50051
    python examples/q_learning.py --episodes 20000 --block 1000 --transport rest --url http://127.0.0.1:8080
    python examples/q_learning.py --upload mine/invader/q-learning   # then store the greedy table

With ``--upload NAME`` the learned table, played greedily, is stored on the server as a
``territory-policy/v1`` document (territory_client.policy): the server prints back its
exact exploitability, and tournaments and matches can seat it by that name.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from territory_client import TerritoryEnv, TerritoryError, transport_of
from territory_client.policy import policy_document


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
        choices=["invader", "defender"],
        help="the seat that learns (default invader)",
    )
    p.add_argument(
        "--opponent",
        default="minimax-q",
        help="server policy of the other seat (default minimax-q, i.e. {preset}/{other role}/minimax-q)",
    )
    p.add_argument("--episodes", type=int, default=3000, help="training episodes (default 3000)")
    p.add_argument(
        "--block",
        type=int,
        default=300,
        help="episodes per line of the learning curve (default 300)",
    )
    p.add_argument(
        "--eval-episodes",
        type=int,
        default=200,
        help="greedy episodes after training (default 200; 0 to skip)",
    )
    p.add_argument("--alpha", type=float, default=0.2, help="learning rate (default 0.2)")
    p.add_argument("--gamma", type=float, default=0.9, help="discount (default 0.9, the paper's)")
    p.add_argument(
        "--epsilon",
        type=float,
        default=0.2,
        help="exploration at the start, decayed linearly to --epsilon-end (default 0.2)",
    )
    p.add_argument(
        "--epsilon-end",
        type=float,
        default=0.02,
        help="exploration at the end of training (default 0.02)",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the match and of the agent (default 0)"
    )
    p.add_argument(
        "--upload",
        metavar="NAME",
        help="store the greedy table on the server as the policy NAME (a territory-policy/v1 document)",
    )
    p.add_argument(
        "--admin-token", help="the server's admin token, when it asks for one (uploads)"
    )
    return p.parse_args(argv)


def run_episode(env, q, rng, epsilon, alpha, gamma, learn):
    obs, _ = env.reset()
    total = 0.0
    while True:
        s = int(obs["state_id"])
        legal = np.flatnonzero(obs["action_mask"])
        if rng.random() < epsilon:
            a = int(rng.choice(legal))
        else:
            values = q[s, legal]
            a = int(rng.choice(legal[values == values.max()]))
        obs, reward, terminated, truncated, info = env.step(a)
        total += reward
        if learn:
            target = reward if terminated else reward + gamma * q[int(obs["state_id"])].max()
            q[s, a] += alpha * (target - q[s, a])
        if terminated or truncated:
            return total, info


def run(args: argparse.Namespace) -> int:
    env = TerritoryEnv(
        args.url,
        preset=args.preset,
        role=args.role,
        opponent=args.opponent,
        transport=args.transport,
    )
    rng = np.random.default_rng(args.seed)
    q = np.zeros((env.observation_space["state_id"].n, env.action_space.n))
    # The transport the environment plays over: the flag's, else the one --url's form picks.
    used = args.transport or (transport_of(args.url) if args.url else "grpc")
    print(
        f"Q-learning {args.role} against {env.opponent} over {used}: {args.episodes} episodes"
    )
    print(
        f"{'episodes':>13} {'epsilon':>7} {'mean return':>11} {'mean distance':>13} {'invasions':>9} {'steps/s':>8}"
    )
    started = time.perf_counter()
    try:
        env.reset(seed=args.seed)  # a fresh match with this seed; episodes follow in it
        block_returns, block_distances, invasions = [], [], 0
        steps_before, block_start = 0, time.perf_counter()
        steps = 0
        for episode in range(args.episodes):
            frac = episode / max(1, args.episodes - 1)
            epsilon = args.epsilon + (args.epsilon_end - args.epsilon) * frac
            ret, info = run_episode(env, q, rng, epsilon, args.alpha, args.gamma, learn=True)
            steps += info["step"]
            block_returns.append(ret)
            block_distances.append(info["distance"])
            invasions += info["outcome"] == "invasion"
            if len(block_returns) == args.block or episode == args.episodes - 1:
                rate = (steps - steps_before) / max(1e-9, time.perf_counter() - block_start)
                first = episode + 2 - len(block_returns)
                print(
                    f"{first:>6}-{episode + 1:<6} {epsilon:7.3f} {np.mean(block_returns):11.3f} "
                    f"{np.mean(block_distances):13.3f} {invasions / len(block_returns):9.1%} {rate:8.0f}"
                )
                block_returns, block_distances, invasions = [], [], 0
                steps_before, block_start = steps, time.perf_counter()
        if args.eval_episodes > 0:
            results = [
                run_episode(env, q, rng, 0.0, 0.0, args.gamma, learn=False)
                for _ in range(args.eval_episodes)
            ]
            print(
                f"greedy policy, {args.eval_episodes} episodes: mean return {np.mean([r for r, _ in results]):.3f}, "
                f"mean terminal distance {np.mean([i['distance'] for _, i in results]):.3f}"
            )
        elapsed = time.perf_counter() - started
        print(f"{steps} training moves in {elapsed:.1f} s; match {env.match_id}")
        if args.upload:
            # The table by state id, rows in the seat's action order: the document's form.
            document = policy_document(
                env.game,
                args.role,
                q_values=q,
                algorithm="q-learning",
                parameters={"alpha": args.alpha, "gamma": args.gamma, "epsilon": args.epsilon},
                iterations=args.episodes,
                seed=args.seed,
            )
            stored = env.client.upload_policy(args.upload, document, admin_token=args.admin_token)
            print(
                f"uploaded {stored.name} ({stored.id}): exploitability {stored.exploitability:.4f}"
            )
    finally:
        env.close()
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.admin_token is not None and not args.upload:
        print(
            "error: --admin-token is sent with the upload only: pass --upload NAME, or leave --admin-token out",
            file=sys.stderr,
        )
        return 2
    try:
        return run(args)
    except TerritoryError as e:
        if e.code in ("policy_not_found", "policy_mismatch"):
            # Raised by the match's creation, before any move: the flag is what to fix.
            print(f"error: --opponent {args.opponent}: {e.message}", file=sys.stderr)
            return 2  # a bad --url, a refusal: one line, no traceback
        print(f"error: {e.code}: {e.message}", file=sys.stderr)
        return 2 if e.code == "invalid_address" else 1


if __name__ == "__main__":
    raise SystemExit(main())
