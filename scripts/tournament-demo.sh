#!/usr/bin/env bash
# A hosted tournament from start to end: the server's minimax-q, wolf-phc, q-learning,
# nash and random entrants against one Python and one TypeScript remote agent (the
# client examples), then the standings. The README's "Tournaments" section runs this.
#
#   bash scripts/tournament-demo.sh [EPISODES]      (default 200 episodes per pairing)
#
# Needs the server binary ($TERRITORY_BIN, else target/release/territory, else
# target/debug/territory), the Python client's environment (clients/python/.venv, made by
# `bash clients/python/ci.sh` or `python3 -m venv ... && pip install ./clients/python`) and
# the built TypeScript client (`cd clients/node && npm ci && npm run build`).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
episodes="${1:-200}"
bin="${TERRITORY_BIN:-}"
for candidate in "$root/target/release/territory" "$root/target/debug/territory"; do
  [[ -n "$bin" ]] && break
  [[ -x "$candidate" ]] && bin="$candidate"
done
[[ -x "$bin" ]] || { echo "error: no server binary; run cargo build --release or set TERRITORY_BIN" >&2; exit 2; }
python="$root/clients/python/.venv/bin/python"
[[ -x "$python" ]] || { echo "error: no Python client environment; run bash clients/python/ci.sh" >&2; exit 2; }
node_agent="$root/clients/node/dist/examples/tournament-agent.js"
[[ -f "$node_agent" ]] || { echo "error: the TypeScript client is not built; run (cd clients/node && npm ci && npm run build)" >&2; exit 2; }

work="$(mktemp -d)"
server_pid=""
cleanup() { [[ -n "$server_pid" ]] && kill "$server_pid" 2>/dev/null; wait 2>/dev/null; rm -rf "$work"; }
trap cleanup EXIT

# The server on free ports, with a fresh database.
"$bin" serve --http 127.0.0.1:0 --grpc 127.0.0.1:0 --db "sqlite://$work/territory.db" 2>"$work/server.log" &
server_pid=$!
for _ in $(seq 1 600); do
  grep -q "listening" "$work/server.log" && break
  sleep 0.1
done
line="$(grep -m1 listening "$work/server.log")" || { cat "$work/server.log" >&2; exit 1; }
http="$(sed -E 's/.*http=([0-9.:]+).*/\1/' <<<"$line")"
grpc="$(sed -E 's/.*grpc=([0-9.:]+).*/\1/' <<<"$line")"
base="http://$http"
until curl -sf "$base/readyz" >/dev/null; do sleep 0.1; done
echo "server: REST $base, gRPC $grpc"

created="$(curl -sf "$base/v1/tournaments" -H 'content-type: application/json' -d "{
  \"preset\": \"paper-6x6\", \"episodes\": $episodes, \"seed\": 1, \"move_deadline_ms\": 5000,
  \"entrants\": [
    {\"name\": \"minimax-q\", \"policy\": \"minimax-q\"},
    {\"name\": \"wolf-phc\", \"policy\": \"wolf-phc\"},
    {\"name\": \"q-learning\", \"policy\": \"q-learning\"},
    {\"name\": \"nash\", \"policy\": \"nash\"},
    {\"name\": \"random\", \"policy\": \"random\"},
    {\"name\": \"python\", \"remote\": true},
    {\"name\": \"typescript\", \"remote\": true}
  ]}")"
field() { "$python" -c "import json,sys; d=json.load(sys.stdin); print($1)" <<<"$created"; }
id="$(field 'd["id"]')"
py_token="$(field '[e["token"] for e in d["entrants"] if e["name"] == "python"][0]')"
ts_token="$(field '[e["token"] for e in d["entrants"] if e["name"] == "typescript"][0]')"
echo "tournament $id: 7 entrants, 42 pairings, $episodes episodes each"

# The two remote agents, each in its own language, over the gRPC Compete stream.
"$python" "$root/clients/python/examples/tournament_agent.py" --url "$grpc" \
  --tournament "$id" --token "$py_token" >"$work/python.log" 2>&1 &
py_pid=$!
node "$node_agent" --url "$grpc" --tournament "$id" --token "$ts_token" >"$work/typescript.log" 2>&1 &
ts_pid=$!
status=0
wait "$py_pid" || status=$?
wait "$ts_pid" || status=$?
if [[ $status -ne 0 ]]; then
  echo "an agent failed:" >&2
  cat "$work/python.log" "$work/typescript.log" >&2
  exit 1
fi
echo "both agents played to the end ($(grep -c . "$work/python.log") lines of Python output, $(grep -c . "$work/typescript.log") of TypeScript)"

# The standings, as the server computed them.
cat >"$work/standings.py" <<'PY'
import json, sys

t = json.load(sys.stdin)
done, total = t["progress"]["done"], t["progress"]["total"]
print(f"\nstatus {t['status']}, {done}/{total} pairings; "
      f"a defender wins an episode that ends beyond {t['nash_distance']:.3f}")


def fmt(v, d=3):
    return "-" if v is None else f"{v:.{d}f}"


for role in ("defender", "invader"):
    print(f"\n{role:<12} {'episodes':>8} {'mean':>7} {'95% interval':>17} "
          f"{'rating (se)':>14} {'exploitability':>14} {'timeouts':>8} {'forfeits':>8}")
    for r in t["standings"][role]:
        ci = "-" if r["ci95"] is None else f"[{r['ci95'][0]:.3f}, {r['ci95'][1]:.3f}]"
        rating = "-" if r["rating"] is None else f"{r['rating']:+.2f} ({r['rating_se']:.2f})"
        print(f"{r['name']:<12} {r['episodes']:>8} {fmt(r['mean_distance']):>7} {ci:>17} "
              f"{rating:>14} {fmt(r['exploitability'], 4):>14} {r['timeouts']:>8} {r['forfeits']:>8}")
if t["status"] != "finished" or done != total:
    sys.exit("the tournament did not finish every pairing")
PY
curl -sf "$base/v1/tournaments/$id" | "$python" "$work/standings.py"
