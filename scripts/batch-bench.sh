#!/usr/bin/env bash
# The batch transport against the single-match Play stream, in one invocation on one
# server: `territory loadgen --transport stream --agents 64` (the baseline), then
# `--transport batch` with each record mode, ROUNDS interleaved rounds of SECONDS each;
# prints every run and the medians with their ratio to the baseline's median.
#
#   bash scripts/batch-bench.sh [ROUNDS] [SECONDS]       (defaults: 3 rounds of 5 s)
#
# Needs the release binary (cargo build --release). Client and server share the machine.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds="${1:-3}"
seconds="${2:-5}"
bin="${TERRITORY_BIN:-target/release/territory}"
dir="$(mktemp -d)"
pids=()
trap 'kill "${pids[@]}" 2>/dev/null || true; rm -rf "$dir"' EXIT
# shellcheck source=scripts/serve-lib.sh
source scripts/serve-lib.sh
serve t "$bin" "$dir"
run() { "$bin" loadgen --http "http://$http" --grpc "$grpc" --seconds "$seconds" --json "$@"; }
configs=(
  "stream|--transport stream --agents 64"
  "batch 1x256 summary (default)|--transport batch --agents 1 --batch 256"
  "batch 1x256 full|--transport batch --agents 1 --batch 256 --record full"
  "batch 1x256 none|--transport batch --agents 1 --batch 256 --record none"
  "batch 4x64 summary (default)|--transport batch --agents 4 --batch 64"
  "batch 64x64 summary (default)|--transport batch --agents 64 --batch 64"
)
: >"$dir/runs"
for r in $(seq 1 "$rounds"); do
  for c in "${configs[@]}"; do
    name="${c%%|*}"
    # shellcheck disable=SC2086
    line=$(run ${c#*|})
    echo "round $r  $name  $line"
    echo "$name|$line" >>"$dir/runs"
  done
done
python3 - "$dir/runs" <<'PY'
import json, statistics, sys
runs = {}
for line in open(sys.argv[1]):
    name, data = line.rstrip("\n").split("|", 1)
    runs.setdefault(name, []).append(json.loads(data))
base = statistics.median(r["steps_per_second"] for r in runs["stream"])
print(f"\n{'configuration':34} {'median steps/s':>15} {'x stream':>9} {'message p50 us':>15} {'episodes/s':>11}")
for name, rs in runs.items():
    rate = statistics.median(r["steps_per_second"] for r in rs)
    p50 = statistics.median(r.get("message_p50_us") or r.get("p50_us") for r in rs)
    eps = statistics.median(r["episodes"] / r["seconds"] for r in rs)
    print(f"{name:34} {rate:15,.0f} {rate / base:8.1f}x {p50:15,.0f} {eps:11,.0f}")
PY
