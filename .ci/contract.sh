#!/usr/bin/env bash
# The REST contract in CI: schemathesis (pinned, from PyPI) against the real server built
# by `cargo test --release`: every check (`--checks all`), all four phases, a fixed seed and
# a bounded budget (CONTRACT_SECONDS, default 90, and STATEFUL_SECONDS, default 45). Any failure fails the run. What the
# checks expect beyond their defaults is in .ci/schemathesis.toml, with the reasons.
# Fuzzing repeats until its budget is spent, so the stateful phase (sequences of calls
# along the document's links) runs second with a budget of its own (STATEFUL_SECONDS).
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${TERRITORY_BIN:-$PWD/target/release/territory}"
seconds="${CONTRACT_SECONDS:-90}"
stateful_seconds="${STATEFUL_SECONDS:-45}"
venv="$PWD/target/contract-venv"
python="${PYTHON:-python3}"

if [ ! -x "$venv/bin/schemathesis" ]; then
  "$python" -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "schemathesis==4.32.5"
fi

work="$(mktemp -d)"
port() { "$python" -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
http_port="$(port)"; grpc_port="$(port)"
"$bin" serve --http "127.0.0.1:$http_port" --grpc "127.0.0.1:$grpc_port" \
  --db "sqlite://$work/contract.db" > "$work/server.log" 2>&1 &
server=$!
cleanup() { kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; rm -rf "$work"; }
trap cleanup EXIT
base="http://127.0.0.1:$http_port"
for _ in $(seq 1 300); do
  if curl -fs "$base/readyz" > /dev/null 2>&1; then break; fi
  sleep 0.1
done
curl -fs "$base/readyz" > /dev/null || { cat "$work/server.log"; echo "the server did not get ready" >&2; exit 1; }

# Generator health checks are hypothesis's limits, not answers of the server: on a busy
# machine `filter_too_much` (a path parameter whose pattern few random strings match, as
# policy names with `/`) and `too_slow` stop an operation's fuzzing without one request
# failing. They are switched off; every check of the server's answers stays on.
status=0
"$venv/bin/schemathesis" --config-file .ci/schemathesis.toml run "$base/openapi.json" \
  --checks all --phases examples,coverage,fuzzing \
  --suppress-health-check=filter_too_much,too_slow \
  --seed 1 --max-time "$seconds" --no-color --workers 2 || status=$?
"$venv/bin/schemathesis" --config-file .ci/schemathesis.toml run "$base/openapi.json" \
  --checks all --phases stateful \
  --suppress-health-check=filter_too_much,too_slow \
  --seed 1 --max-time "$stateful_seconds" --no-color --workers 2 || status=$?
if ! kill -0 "$server" 2>/dev/null; then
  echo "the server died during the contract test:" >&2
  tail -50 "$work/server.log" >&2
  exit 1
fi
exit "$status"
