#!/usr/bin/env python3
"""Tabular Q-learning over many matches at once: both seats learn in server batches.

Each role in turn (`--role both`, the default; or `invader`, `defender`) plays 64
paper-6x6 matches (by default) against `--opponent`: one server policy
(`minimax-q`, i.e. `paper-6x6/{other role}/minimax-q`, by default) or a mixture, one a
match in turn (`--opponent nash,random,minimax-q`), all stepped by one message a step
(`TerritoryVectorEnv`: the PlayBatch stream over gRPC, or REST). It keeps one Q-table a
role over the server's dense `state_id`, explores epsilon-greedily (the same table for
every match) and updates it with every match's transition, with NumPy and no loop over
the matches. It prints each role's learning curve, per chunk of steps: the episodes that
ended, their mean return, the invasion and capture rates, the mean terminal distance and
the env-steps per second. Then it turns each greedy Q-table into a `territory-policy/v1`
document, uploads it, and prints the server's exact evaluation of it: its
exploitability, what a best-responding opponent gains against it over the game's value
(0 for a Nash policy). A table that learned to beat one fixed opponent is a best
response to that opponent, not a step toward Nash: its exploitability stays well above
0, however long it trains.

With `--tournament` it then enters the pair (the uploaded defender and invader, one
entrant) in a round-robin tournament against the reference policies (nash, minimax-q,
random), waits for it to finish and prints both roles' standings.

    python examples/vector_q_learning.py --url 127.0.0.1:50051
    python examples/vector_q_learning.py --opponent nash,random,minimax-q --tournament
    python examples/vector_q_learning.py --role invader --envs 128 --steps 4000 --opponent random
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
from tournament_agent import standings_table

from territory_client import TerritoryError, TerritoryVectorEnv, connect, transport_of
from territory_client.address import DEFAULT_GRPC, DEFAULT_REST
from territory_client.policy import policy_document

#: The tournament's other entrants with --tournament: the server's reference policies.
REFERENCES = ("nash", "minimax-q", "random")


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
        "--role",
        choices=["both", "invader", "defender"],
        default="both",
        help="the seat that learns: both (the default: the invader, then the defender, "
        "each in its own batch), invader or defender",
    )
    p.add_argument(
        "--opponent",
        default="minimax-q",
        help="the other seat's server policy (default minimax-q, i.e. "
        "{preset}/{other role}/minimax-q; random, nash, a policy name or id), or a "
        "comma-separated mixture, one a match in turn (nash,random,minimax-q)",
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
        help="the uploaded policy's name (default examples/vector-q-learning/<random>); "
        "with --role both, NAME/invader and NAME/defender",
    )
    p.add_argument(
        "--no-upload",
        action="store_true",
        help="skip the upload and the exact evaluation",
    )
    p.add_argument(
        "--tournament",
        action="store_true",
        help="enter the uploaded pair (--role both) as one entrant in a tournament against "
        "the reference policies (nash, minimax-q, random) and print its standings",
    )
    p.add_argument(
        "--tournament-episodes",
        type=int,
        default=20,
        help="with --tournament: episodes per pairing (default 20)",
    )
    p.add_argument(
        "--entrant",
        default="vector-q",
        help="with --tournament: the pair's entrant name (default vector-q)",
    )
    p.add_argument(
        "--admin-token",
        help="the server's admin token, when it asks for one (sent with the uploads and "
        "the tournament)",
    )
    args = p.parse_args(argv)
    if args.tournament and args.role != "both":
        p.exit(2, f"error: --tournament enters a defender and an invader: use --role both, not --role {args.role}\n")
    if args.tournament and args.no_upload:
        p.exit(2, "error: --tournament enters the uploaded policies: drop --no-upload\n")
    if args.tournament and args.entrant in REFERENCES:
        p.exit(2, f"error: --entrant {args.entrant} is the name of a reference entrant\n")
    return args


def opponents(spec: str, num_envs: int):
    """``--opponent``: one policy for every match, or a mixture, one a match in turn."""
    names = [n.strip() for n in spec.split(",") if n.strip()]
    if len(names) <= 1:
        return spec.strip()
    return [names[i % len(names)] for i in range(num_envs)]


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


def train(args: argparse.Namespace, role: str):
    """Q-learning of ``role`` in one batch: (the Q-table, transitions, the game, the
    opponent as the server named it)."""
    env = TerritoryVectorEnv(
        args.url,
        args.envs,
        preset=args.preset,
        role=role,
        opponent=opponents(args.opponent, args.envs),
        transport=args.transport,
        record="none",  # the learning curve is printed here; the server keeps the scores
    )
    rng = np.random.default_rng(args.seed)
    n, k = env.num_envs, env.single_action_space.n
    q = np.zeros((env.single_observation_space["state_id"].n, k))
    try:
        obs, _ = env.reset(seed=args.seed)
        against = env.opponent if isinstance(env.opponent, str) else mixture(env.opponent)
        print(
            f"Q-learning {role} in {n} matches against {against} over "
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
        return q, transitions, env.game, against
    finally:
        env.close()


def mixture(names) -> str:
    """A mixture of opponents, e.g. ``a mixture of 3 policies (nash x3, random x3)``."""
    counts = {}
    for name in names:
        counts[name] = counts.get(name, 0) + 1
    parts = ", ".join(f"{name} x{c}" for name, c in counts.items())
    return f"a mixture of {len(counts)} policies ({parts})"


def upload(client, args, role, q, transitions, game, name):
    """Uploads ``role``'s table as a policy document and prints the server's exact
    exploitability of it; returns the stored policy."""
    # The table by state id, rows in the role's action order: greedy (ties shared
    # evenly), or softmax(Q / T).
    if args.temperature > 0:
        z = np.exp((q - q.max(axis=1, keepdims=True)) / args.temperature)
        table = {"probabilities": z / z.sum(axis=1, keepdims=True)}
        how = f"softmax(Q / {args.temperature:g})"
    else:
        table = {"q_values": q}
        how = "greedy"
    document = policy_document(
        game,
        role,
        **table,
        algorithm="q-learning",
        parameters={
            "alpha": args.alpha,
            "gamma": args.gamma,
            "epsilon": args.epsilon,
            "envs": args.envs,
            "temperature": args.temperature,
            "opponent": args.opponent,
        },
        iterations=transitions,
        seed=args.seed,
    )
    stored = client.upload_policy(name, document, admin_token=args.admin_token)
    ex = stored.exploitability
    print(
        f"uploaded {stored.name} ({stored.id}), the {role}'s Q-table played {how}: "
        "exploitability " + ("unknown" if ex is None else f"{ex:.4f}")
    )
    if args.preset:
        # For scale: the uniformly random policy's, from the server's reference.
        uniform = client.get_policy(f"{args.preset}/{role}/random").policy
        if uniform.exploitability is not None:
            print(
                f"for scale: {uniform.name} {uniform.exploitability:.4f}, a Nash "
                f"policy 0 (a best-responding opponent's gain over the game's value)"
            )
    return stored


def tournament(client, args, stored: dict) -> None:
    """The uploaded pair as one entrant against the reference policies, to the end."""
    entrants = [
        {"name": args.entrant, "defender": stored["defender"].id, "invader": stored["invader"].id}
    ] + [{"name": r, "policy": r} for r in REFERENCES]
    created = client.create_tournament(
        args.preset,
        entrants=entrants,
        episodes=args.tournament_episodes,
        seed=args.seed,
        admin_token=args.admin_token,
    )
    print(
        f"tournament {created.id}: {args.entrant} (defender {stored['defender'].name}, "
        f"invader {stored['invader'].name}) against {', '.join(REFERENCES)}, "
        f"{args.tournament_episodes} episodes a pairing"
    )
    final = None
    for event in client.watch_tournament(created.id):
        if event.kind == "tournament" and event.tournament is not None:
            final = event.tournament
    if final is None or not final.finished:
        final = client.get_tournament(created.id)
    print(f"tournament {final.id} {final.status}")
    for role in ("defender", "invader"):
        print("\n".join(standings_table(final, role)))
    for role in ("defender", "invader"):
        rows = getattr(final.standings, role)
        place = [s.name for s in rows].index(args.entrant) + 1
        print(f"{args.entrant} as {role}: {place} of {len(rows)}")


def run(args: argparse.Namespace) -> int:
    roles = ("invader", "defender") if args.role == "both" else (args.role,)
    base = args.name or f"examples/vector-q-learning/{uuid.uuid4().hex[:8]}"
    stored = {}
    client = None
    try:
        for role in roles:
            q, transitions, game, _ = train(args, role)
            if args.no_upload:
                continue
            if client is None:
                client = connect_like(args)
            name = base if len(roles) == 1 else f"{base}/{role}"
            stored[role] = upload(client, args, role, q, transitions, game, name)
        if args.tournament:
            tournament(client, args, stored)
    finally:
        if client is not None:
            client.close()
    return 0


def connect_like(args: argparse.Namespace):
    """A client of the server and transport the batches used."""
    transport = args.transport or ("grpc" if args.url is None else transport_of(args.url))
    default = DEFAULT_GRPC if transport == "grpc" else DEFAULT_REST
    return connect(args.url or default, transport=transport)


def main(argv=None) -> int:
    try:
        return run(parse_args(argv))
    except TerritoryError as e:  # a bad --url, a refusal: one line, no traceback
        print(f"error: {e.code}: {e.message}", file=sys.stderr)
        return 2 if e.code == "invalid_address" else 1


if __name__ == "__main__":
    raise SystemExit(main())
