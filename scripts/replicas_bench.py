#!/usr/bin/env python3
"""Replicas on one PostgreSQL database: trainings per minute and tournament pairings per
second with 1, 2 and 3 replicas, and the time from a replica's death to its work resuming.

    python3 scripts/replicas_bench.py [--bin target/release/territory]
        [--pg postgres://postgres@127.0.0.1:5432/postgres] [--replicas 1,2,3]

Each configuration gets a fresh database (dropped after). Work is sent round-robin to the
replicas, as a proxy would: trainings are queued work items that any replica with a free
worker claims; a tournament is coordinated by the replica it was created on, and its
pairings of server-side entrants are queued work items that any replica with a free
pairing worker claims. Each replica runs one training worker and one pairing worker, so
that each replica adds one core's worth of work. Standard library only.
"""
import argparse
import json
import os
import re
import subprocess
import sys
import threading
import time
import urllib.request

LISTENING = re.compile(r"listening.*http=(\S+).*grpc=(\S+).*replica=(\S+)")


def psql(admin, sql):
    subprocess.run(["psql", admin, "-qAtc", sql], check=True, capture_output=True)


class Replica:
    def __init__(self, binary, db, lease_ms):
        self.proc = subprocess.Popen(
            [binary, "serve", "--http", "127.0.0.1:0", "--grpc", "127.0.0.1:0", "--db", db,
             "--lease-ms", str(lease_ms), "--training-workers", "1", "--pairing-workers", "1"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            env={**os.environ, "RUST_LOG": "info"})
        self.lines = []
        ready = threading.Event()

        def read():
            for line in self.proc.stderr:
                self.lines.append((time.monotonic(), line))
                m = LISTENING.search(line)
                if m:
                    self.http = "http://" + m.group(1).strip('",')
                    self.id = m.group(3).strip('",')
                    ready.set()

        threading.Thread(target=read, daemon=True).start()
        if not ready.wait(180):
            raise SystemExit("a replica did not start:\n" + "".join(l for _, l in self.lines))
        while True:
            try:
                if urllib.request.urlopen(self.http + "/readyz", timeout=2).status == 200:
                    break
            except OSError:
                pass
            time.sleep(0.05)

    def when(self, *texts):
        return next((t for t, l in self.lines if all(x in l for x in texts)), None)

    def kill(self):
        self.proc.kill()
        self.proc.wait()


def call(method, url, body=None):
    data = json.dumps(body).encode() if body is not None else None
    req = urllib.request.Request(url, data=data, method=method,
                                 headers={"content-type": "application/json"})
    with urllib.request.urlopen(req, timeout=60) as r:
        return json.loads(r.read())


def wait_all(urls, done, limit=1800):
    started = time.monotonic()
    while True:
        if all(done(call("GET", u)) for u in urls):
            return
        if time.monotonic() - started > limit:
            raise SystemExit("work did not finish in time")
        time.sleep(0.1)


def run(args, n):
    name = f"territory_bench_{os.getpid()}_{n}"
    base = args.pg.rsplit("/", 1)[0]
    psql(args.pg, f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
    psql(args.pg, f'CREATE DATABASE "{name}"')
    replicas = []
    try:
        first = Replica(args.bin, f"{base}/{name}", args.lease_ms)
        replicas = [first] + [Replica(args.bin, f"{base}/{name}", args.lease_ms) for _ in range(n - 1)]
        out = {"replicas": n}
        # Trainings: queued work, claimed by whichever replica has a free worker.
        t0 = time.monotonic()
        ids = []
        for k in range(args.trainings):
            r = replicas[k % n]
            t = call("POST", r.http + "/v1/trainings", {
                "preset": "paper-6x6", "defender": "minimax-q", "invader": "minimax-q",
                "iterations": args.iterations, "seed": k, "eval_every": args.iterations})
            ids.append(t["id"])
        wait_all([f"{first.http}/v1/trainings/{i}" for i in ids],
                 lambda t: t["status"] in ("finished", "failed", "interrupted", "cancelled"))
        secs = time.monotonic() - t0
        out["trainings"] = args.trainings
        out["trainings_per_min"] = round(args.trainings * 60 / secs, 2)
        # Tournaments of server policies, each coordinated where it was created.
        entrants = [{"name": e, "policy": e} for e in ("nash", "random", "minimax-q", "wolf-phc")]
        t0 = time.monotonic()
        tids = []
        for k in range(args.tournaments):
            r = replicas[k % n]
            t = call("POST", r.http + "/v1/tournaments", {
                "preset": "paper-6x6", "episodes": args.episodes, "seed": k, "entrants": entrants})
            tids.append(t["id"])
        wait_all([f"{first.http}/v1/tournaments/{i}" for i in tids],
                 lambda t: t["status"] in ("finished", "failed", "cancelled"))
        secs = time.monotonic() - t0
        pairings = args.tournaments * 12
        out["pairings"] = pairings
        out["episodes_per_pairing"] = args.episodes
        out["pairings_per_s"] = round(pairings / secs, 2)
        # One tournament of 8 entrants (56 pairings), created on the first replica: its
        # pairings are played wherever a pairing worker is free.
        eight = [{"name": f"{e}-{k}", "policy": e} for k in range(2)
                 for e in ("nash", "random", "minimax-q", "wolf-phc")]
        t0 = time.monotonic()
        t = call("POST", first.http + "/v1/tournaments", {
            "preset": "paper-6x6", "episodes": args.episodes, "seed": 7, "entrants": eight})
        wait_all([f"{first.http}/v1/tournaments/{t['id']}"],
                 lambda t: t["status"] in ("finished", "failed", "cancelled"))
        secs = time.monotonic() - t0
        out["one_tournament_pairings_per_s"] = round(56 / secs, 2)
        out["one_tournament_played_on"] = sum(
            1 for r in replicas if r.when("played a queued pairing", t["id"]) is not None)
        # A death: the coordinator of a running tournament is killed; time until another
        # replica resumes it.
        if n > 1:
            t = call("POST", replicas[0].http + "/v1/tournaments", {
                "preset": "paper-6x6", "episodes": args.episodes * 4, "seed": 99, "entrants": entrants})
            url = f"{first.http}/v1/tournaments/{t['id']}"
            while call("GET", url)["progress"]["done"] == 0:
                time.sleep(0.05)
            killed = time.monotonic()
            replicas[0].kill()
            while True:
                resumed = [r.when("resuming a tournament", t["id"]) for r in replicas[1:]]
                resumed = [w for w in resumed if w is not None and w > killed]
                if resumed:
                    break
                time.sleep(0.02)
            out["death_to_resume_s"] = round(min(resumed) - killed, 2)
            out["lease_s"] = args.lease_ms / 1000
        return out
    finally:
        for r in replicas:
            if r.proc.poll() is None:
                r.kill()
        psql(args.pg, f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bin", default="target/release/territory")
    p.add_argument("--pg", default="postgres://postgres@127.0.0.1:5432/postgres")
    p.add_argument("--replicas", default="1,2,3")
    p.add_argument("--trainings", type=int, default=6)
    p.add_argument("--iterations", type=int, default=200000)
    p.add_argument("--tournaments", type=int, default=6)
    p.add_argument("--episodes", type=int, default=2000)
    p.add_argument("--lease-ms", type=int, default=10000)
    args = p.parse_args()
    for n in [int(x) for x in args.replicas.split(",")]:
        print(json.dumps(run(args, n)), flush=True)


if __name__ == "__main__":
    sys.exit(main())
