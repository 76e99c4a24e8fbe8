#!/usr/bin/env bash
# Two server binaries side by side, in one invocation: BEFORE and AFTER each serve on
# their own ports and SQLite files, and one client (the AFTER binary's `loadgen`) drives
# each in turn, ROUNDS interleaved rounds of SECONDS a configuration: REST (keep-alive),
# the gRPC Play stream, and a PlayBatch of 4x64 matches. Prints every run, then per
# configuration the median steps/s and p50 latency of each binary and their ratio.
#
#   bash scripts/ab-bench.sh BEFORE_BIN AFTER_BIN [ROUNDS] [SECONDS]   (3 rounds of 5 s)
#
# Client and servers share the machine; only one server is driven at a time.
set -euo pipefail
before="$1"
after="$2"
rounds="${3:-3}"
seconds="${4:-5}"
dir="$(mktemp -d)"
pids=()
trap 'kill "${pids[@]}" 2>/dev/null || true; rm -rf "$dir"' EXIT
# Every load agent runs from 127.0.0.1: the per-address limits are off, as in the README's
# load tests.
export TERRITORY_MAX_MATCHES_PER_ADDRESS=0 TERRITORY_MAX_STREAMS_PER_ADDRESS=0
export TERRITORY_MAX_CONNECTIONS_PER_ADDRESS=0

# shellcheck source=scripts/serve-lib.sh
source "$(dirname "$0")/serve-lib.sh"
serve before "$before" "$dir"
before_http=$http before_grpc=$grpc
serve after "$after" "$dir"
after_http=$http after_grpc=$grpc
configs=(
  "rest 16 agents|--transport rest --agents 16"
  "stream 64 agents|--transport stream --agents 64"
  "batch 4x64|--transport batch --agents 4 --batch 64"
)
: >"$dir/runs"
for r in $(seq 1 "$rounds"); do
  for c in "${configs[@]}"; do
    name="${c%%|*}"
    for side in before after; do
      if [ "$side" = before ]; then http=$before_http grpc=$before_grpc; else http=$after_http grpc=$after_grpc; fi
      # shellcheck disable=SC2086
      line=$("$after" loadgen --http "http://$http" --grpc "$grpc" --seconds "$seconds" --json ${c#*|})
      echo "round $r  $name  $side  $line"
      echo "$name|$side|$line" >>"$dir/runs"
    done
  done
done
python3 - "$dir/runs" <<'PY'
import json, statistics, sys
runs = {}
for line in open(sys.argv[1]):
    name, side, data = line.rstrip("\n").split("|", 2)
    runs.setdefault(name, {}).setdefault(side, []).append(json.loads(data))
def med(rs, key):
    return statistics.median(r.get(key) or r.get("message_" + key) for r in rs)
print(f"\n{'configuration':18} {'before steps/s':>15} {'after steps/s':>14} {'after/before':>13} {'before p50 us':>14} {'after p50 us':>13}")
for name, sides in runs.items():
    b, a = med(sides["before"], "steps_per_second"), med(sides["after"], "steps_per_second")
    bp, ap = med(sides["before"], "p50_us"), med(sides["after"], "p50_us")
    print(f"{name:18} {b:15,.0f} {a:14,.0f} {a / b:12.3f}x {bp:14,.0f} {ap:13,.0f}")
PY
