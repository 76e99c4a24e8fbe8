#!/usr/bin/env python3
"""Tabular Q-learning over many matches at once: an invader learns in a server batch.

The agent plays the invader of 64 paper-6x6 matches (by default) against
`paper-6x6/defender/minimax-q`, all stepped by one message a step
(`TerritoryVectorEnv`: the PlayBatch stream over gRPC, or REST). It keeps one Q-table
over the server's dense `state_id`, explores epsilon-greedily (the same table for every
match) and updates it with every match's transition, with NumPy and no loop over the
matches. It prints its learning curve, per chunk of steps: the episodes that ended, their
mean return, the invasion and capture rates, the mean terminal distance and the
env-steps per second. Then it turns the greedy Q-table into a `territory-policy/v1`
document, uploads it, and prints the server's exact evaluation of it: its
exploitability (what a best-responding defender gains over the game's value).

    python examples/vector_q_learning.py --url 127.0.0.1:50051
    python examples/vector_q_learning.py --envs 128 --steps 4000 --opponent random
    python examples/vector_q_learning.py --url http://127.0.0.1:8080    # over REST

Autoreset is Gymnasium's NEXT_STEP: the step after an episode ended starts the next one
and is not a transition (its entry is "reset"), so it is left out of the updates.
"""

from __future__ import annotations

import argparse
import sys
import time
import uuid

import numpy as np

from territory_client import TerritoryError, TerritoryVectorEnv
from territory_client.policy import policy_document


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--url",
        help="server address of the transport: host:port for gRPC (default "
        "127.0.0.1:50051), http://host:port for REST",
    )
    p.add_argument(
        "--transport",
        choices=["grpc", "rest"],
        help="grpc: the PlayBatch stream; rest: POST /v1/batches/{id}/step "
        "(default: rest for an http:// or https:// --url, else grpc)",
    )
    p.add_argument("--preset", default="paper-6x6", help="preset game (default paper-6x6)")
    p.add_argument(
        "--opponent",
        default="minimax-q",
        help="the defender's server policy (default minimax-q, i.e. "
        "{preset}/defender/minimax-q; random, nash, a policy name or id)",
    )
    p.add_argument("--envs", type=int, default=64, help="matches in the batch (default 64)")
    p.add_argument(
        "--steps",
        type=int,
        default=3000,
        help="batch steps of training; each is one move in every match (default 3000)",
    )
    p.add_argument(
        "--chunk", type=int, default=300, help="batch steps per line of the curve (default 300)"
    )
    p.add_argument("--alpha", type=float, default=0.3, help="learning rate (default 0.3)")
    p.add_argument("--gamma", type=float, default=0.9, help="discount (default 0.9, the paper's)")
    p.add_argument(
        "--epsilon",
        type=float,
        default=0.3,
        help="exploration at the start, decayed linearly to --epsilon-end (default 0.3)",
    )
    p.add_argument(
        "--epsilon-end", type=float, default=0.02, help="exploration at the end (default 0.02)"
    )
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the batch and of the agent (default 0)"
    )
    p.add_argument(
        "--temperature",
        type=float,
        default=0.0,
        help="the uploaded policy: 0 plays the Q-table greedily (the default); T > 0 plays "
        "softmax(Q / T)",
    )
    p.add_argument(
        "--name",
        help="the uploaded policy's name (default examples/vector-q-learning/<random>)",
    )
    p.add_argument(
        "--no-upload",
        action="store_true",
        help="skip the upload and the exact evaluation",
    )
    p.add_argument("--admin-token", help="the server's admin token, when it asks for one")
    return p.parse_args(argv)


class Chunk:
    """What the episodes that ended in a chunk of steps did."""

    def __init__(self) -> None:
        self.returns: list[np.ndarray] = []
        self.outcomes: list[np.ndarray] = []
        self.distances: list[np.ndarray] = []

    def add(self, returns, outcomes, distances) -> None:
        self.returns.append(returns)
        self.outcomes.append(outcomes)
        self.distances.append(distances)

    def line(self, first, last, epsilon, rate) -> str:
        ret = np.concatenate(self.returns) if self.returns else np.zeros(0)
        out = np.concatenate(self.outcomes) if self.outcomes else np.zeros(0, dtype="<U1")
        dist = np.concatenate(self.distances) if self.distances else np.zeros(0)
        n = len(ret)
        if n == 0:
            return f"{first:>6}-{last:<6} {epsilon:7.3f} {0:>8} {'':>44} {rate:>10,.0f}"
        return (
            f"{first:>6}-{last:<6} {epsilon:7.3f} {n:>8} {ret.mean():11.3f} "
            f"{np.mean(out == 'invasion'):9.1%} {np.mean(out == 'capture'):8.1%} "
            f"{dist.mean():13.3f} {rate:>10,.0f}"
        )


def run(args: argparse.Namespace) -> int:
    env = TerritoryVectorEnv(
        args.url,
        args.envs,
        preset=args.preset,
        role="invader",
        opponent=args.opponent,
        transport=args.transport,
        record="none",  # the learning curve is printed here; the server keeps the scores
    )
    rng = np.random.default_rng(args.seed)
    n, k = env.num_envs, env.single_action_space.n
    q = np.zeros((env.single_observation_space["state_id"].n, k))
    try:
        obs, _ = env.reset(seed=args.seed)
        print(
            f"Q-learning invader in {n} matches against {env.opponent} over "
            f"{env.transport}: {args.steps} steps x {n} matches"
        )
        print(
            f"{'steps':>13} {'epsilon':>7} {'episodes':>8} {'mean return':>11} "
            f"{'invasions':>9} {'captures':>8} {'mean distance':>13} {'env-steps/s':>10}"
        )
        state = obs["state_id"]
        returns = np.zeros(n)
        after_end = np.zeros(n, dtype=bool)  # the next step of these starts a new episode
        chunk, chunk_start, clock = Chunk(), 0, time.perf_counter()
        started = clock
        transitions = 0
        for t in range(args.steps):
            frac = t / max(1, args.steps - 1)
            epsilon = args.epsilon + (args.epsilon_end - args.epsilon) * frac
            # Greedy with random tie-breaking, epsilon-greedy per match.
            values = q[state] + rng.random((n, k)) * 1e-9
            actions = np.where(
                rng.random(n) < epsilon, rng.integers(0, k, n), values.argmax(axis=1)
            )
            obs, reward, terminated, truncated, info = env.step(actions)
            nxt = obs["state_id"]
            # Transitions: the matches that moved (not the autoreset steps, not "over").
            moved = ~after_end & (info["entry"] == "moved")
            if moved.any():
                s, a = state[moved], actions[moved]
                target = reward[moved] + args.gamma * np.where(
                    terminated[moved], 0.0, q[nxt[moved]].max(axis=1)
                )
                td = target - q[s, a]
                # Matches that share (state, action) this step: their mean update.
                flat = s * k + a
                sums = np.bincount(flat, weights=td, minlength=q.size)
                counts = np.bincount(flat, minlength=q.size)
                hit = counts > 0
                q.reshape(-1)[hit] += args.alpha * sums[hit] / counts[hit]
                returns[moved] += reward[moved]
                transitions += int(moved.sum())
            done = terminated | truncated
            if done.any():
                chunk.add(returns[done], info["outcome"][done], info["distance"][done])
                returns[done] = 0.0
            after_end = done
            state = nxt
            if (t + 1) % args.chunk == 0 or t == args.steps - 1:
                now = time.perf_counter()
                rate = (t + 1 - chunk_start) * n / max(1e-9, now - clock)
                print(chunk.line(chunk_start + 1, t + 1, epsilon, rate))
                chunk, chunk_start, clock = Chunk(), t + 1, now
        elapsed = time.perf_counter() - started
        print(
            f"{transitions} transitions ({args.steps * n} env-steps) in {elapsed:.1f} s: "
            f"{args.steps * n / elapsed:,.0f} env-steps/s; batch {env.batch_id}"
        )
        if not args.no_upload:
            # The table by state id, rows in the invader's action order: greedy (ties
            # shared evenly), or softmax(Q / T).
            if args.temperature > 0:
                z = np.exp((q - q.max(axis=1, keepdims=True)) / args.temperature)
                table = {"probabilities": z / z.sum(axis=1, keepdims=True)}
                how = f"softmax(Q / {args.temperature:g})"
            else:
                table = {"q_values": q}
                how = "greedy"
            document = policy_document(
                env.game,
                "invader",
                **table,
                algorithm="q-learning",
                parameters={
                    "alpha": args.alpha,
                    "gamma": args.gamma,
                    "epsilon": args.epsilon,
                    "envs": n,
                    "temperature": args.temperature,
                },
                iterations=transitions,
                seed=args.seed,
            )
            name = args.name or f"examples/vector-q-learning/{uuid.uuid4().hex[:8]}"
            stored = env.client.upload_policy(name, document, admin_token=args.admin_token)
            ex = stored.exploitability
            print(
                f"uploaded {stored.name} ({stored.id}), the Q-table played {how}: "
                "exploitability " + ("unknown" if ex is None else f"{ex:.4f}")
            )
            if args.preset:
                # For scale: the uniformly random invader's, from the server's reference.
                uniform = env.client.get_policy(f"{args.preset}/invader/random").policy
                if uniform.exploitability is not None:
                    print(
                        f"for scale: {uniform.name} {uniform.exploitability:.4f}, a Nash "
                        "policy 0 (a best-responding defender's gain over the game's value)"
                    )
    finally:
        env.close()
    return 0


def main(argv=None) -> int:
    try:
        return run(parse_args(argv))
    except TerritoryError as e:  # a bad --url, a refusal: one line, no traceback
        print(f"error: {e.code}: {e.message}", file=sys.stderr)
        return 2 if e.code == "invalid_address" else 1


if __name__ == "__main__":
    raise SystemExit(main())
