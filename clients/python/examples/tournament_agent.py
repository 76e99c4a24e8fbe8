#!/usr/bin/env python3
"""A remote tournament entrant: plays every match the server assigns it until the end.

Joins a tournament with the entrant token its creator got (``POST /v1/tournaments``,
``remote: true``), plays each match with a greedy agent (the invader steps toward the
territory, the defender toward the invader; see greedy_agent.py) or a random one, prints
each match's result as it ends, then the final standings of both roles.

    python examples/tournament_agent.py --url 127.0.0.1:50051 --tournament tr_... --token ...
    python examples/tournament_agent.py --transport rest --url http://127.0.0.1:8080 \\
        --tournament tr_... --token ... --agent random
"""

from __future__ import annotations

import argparse
import random
import sys

from greedy_agent import greedy

from territory_client import (
    MatchPlayed,
    Observation,
    Standing,
    TerritoryError,
    Tournament,
    connect,
    transport_of,
)

DEFAULT_URLS = {"grpc": "127.0.0.1:50051", "rest": "http://127.0.0.1:8080"}


def greedy_agent(game: dict, rng: random.Random):
    """greedy_agent.py's greedy move, for the observations of a tournament match."""

    def act(obs: Observation) -> str:
        names = obs.legal_actions  # today every action of a seat is legal
        view = {
            "invader": obs.invader,
            "defender": obs.defender,
            "territory": obs.territory,
            "action_mask": [1] * len(names),
        }
        return names[greedy(obs.role, view, names, game, rng)]

    return act


def random_agent(rng: random.Random):
    return lambda obs: rng.choice(obs.legal_actions)


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--url",
        help="server address of the transport: host:port for gRPC (default 127.0.0.1:50051), http://host:port for REST (default http://127.0.0.1:8080)",
    )
    p.add_argument(
        "--transport",
        default=None,
        choices=["grpc", "rest"],
        help="grpc: the Compete stream; rest: the long-poll and the match endpoints "
        "(default: rest for an http:// or https:// --url, else grpc)",
    )
    p.add_argument("--tournament", required=True, help="the tournament id (tr_...)")
    p.add_argument("--token", required=True, help="the remote entrant's token")
    p.add_argument("--agent", default="greedy", choices=["greedy", "random"], help="default greedy")
    p.add_argument("--seed", type=int, default=0, help="seed of the agent's draws (default 0)")
    return p.parse_args(argv)


def describe(m: MatchPlayed) -> str:
    a = m.assignment
    mean = "-" if m.mean_distance is None else f"{m.mean_distance:.2f}"
    seat = m.match.seats.get(a.role) if m.match is not None else None
    timeouts = seat.timeouts if seat is not None else "?"
    return (
        f"match {a.match_id} (pairing {a.pairing}): {a.role} against {a.opponent}: "
        f"{m.status}, {m.episodes}/{a.episodes} episodes, mean distance {mean}, "
        f"{m.moves} moves, {timeouts} timeouts"
    )


def _num(v, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def standings_table(t: Tournament, role: str) -> list[str]:
    rows: tuple[Standing, ...] = getattr(t.standings, role)
    better = "higher" if role == "defender" else "lower"
    head = (
        f"  {'#':>2} {'entrant':<16} {'episodes':>8} {'mean dist':>9} {'95% interval':>15} "
        f"{'capture':>7} {'invasion':>8} {'timeouts':>8} {'forfeits':>8} {'rating':>7} "
        f"{'exploit.':>8}"
    )
    out = [f"{role} standings ({better} mean distance is better):", head]
    for k, s in enumerate(rows, 1):
        ci = "-" if s.ci95 is None else f"[{s.ci95[0]:.2f}, {s.ci95[1]:.2f}]"
        out.append(
            f"  {k:>2} {s.name:<16} {s.episodes:>8} {_num(s.mean_distance, '.3f'):>9} {ci:>15} "
            f"{_num(s.capture_rate, '.0%'):>7} {_num(s.invasion_rate, '.0%'):>8} {s.timeouts:>8} "
            f"{s.forfeits:>8} {_num(s.rating, '+.2f'):>7} {_num(s.exploitability, '.3f'):>8}"
        )
    return out


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.transport is None:
        args.transport = transport_of(args.url)
    url = args.url or DEFAULT_URLS[args.transport]
    rng = random.Random(args.seed)
    try:
        client = connect(url, args.transport)
    except TerritoryError as e:  # a bad --url: one line, no traceback
        print(f"error: {e.code}: {e.message}", file=sys.stderr)
        return 2
    with client:
        try:
            t = client.get_tournament(args.tournament)
        except TerritoryError as e:
            print(f"cannot read tournament {args.tournament}: {e}", file=sys.stderr)
            return 1
        agent = greedy_agent(t.game, rng) if args.agent == "greedy" else random_agent(rng)
        print(
            f"tournament {t.id} ({t.status}, {t.game_name}, {len(t.entrants)} entrants, "
            f"{t.episodes} episodes a pairing): playing {args.agent} over {args.transport}",
            flush=True,
        )
        try:
            summary = client.compete(
                args.tournament,
                args.token,
                agent,
                on_match_end=lambda m: print(describe(m), flush=True),
            )
        except TerritoryError as e:
            print(f"cannot play: {e}", file=sys.stderr)
            return 1
    print(
        f"tournament {summary.tournament_id} {summary.status}: entrant {summary.entrant} played "
        f"{len(summary.matches)} matches, {summary.episodes} episodes, {summary.moves} moves"
    )
    if summary.tournament is not None:
        for role in ("defender", "invader"):
            print("\n".join(standings_table(summary.tournament, role)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
