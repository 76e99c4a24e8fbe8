#!/usr/bin/env bash
# Every Python, TypeScript/JavaScript and shell block of the README, the clients' READMEs
# and the tutorial, each run alone, as written, against a server started as the README's
# first command starts it (the default ports, 127.0.0.1:8080 and 127.0.0.1:50051, which
# the blocks use), on a temporary database. Blocks that cannot run alone carry
# `<!-- not run: the reason -->` on the line before their fence; .ci/doc_blocks.py skips
# and counts them.
#
#   bash .ci/doc-blocks.sh                    # from anywhere
#   DOC_BLOCKS_ONLY=clients/README.md bash .ci/doc-blocks.sh   # one file (or FILE:LINE)
#
# The server binary is $TERRITORY_BIN, else target/release/territory. The Python blocks
# run in the Python client's virtual environment (clients/python/.venv) and the
# TypeScript ones with the Node client's compiler: what clients/python/ci.sh and
# clients/node/ci.sh install; when either is missing this script installs it the same way.
set -euo pipefail
cd "$(dirname "$0")/.."
root="$PWD"

bin="${TERRITORY_BIN:-$root/target/release/territory}"
if [[ ! -x "$bin" ]]; then
  echo ".ci/doc-blocks.sh: no server binary at $bin (set TERRITORY_BIN or cargo build --release)" >&2
  exit 1
fi

venv="$root/clients/python/.venv"
if [[ ! -x "$venv/bin/python" ]]; then
  echo "== doc blocks: no $venv: making it as clients/python/ci.sh does"
  python3 -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "$root/clients/python[test]"
fi
if [[ ! -x "$root/clients/node/node_modules/typescript/bin/tsc" || ! -f "$root/clients/node/dist/src/index.js" ]]; then
  echo "== doc blocks: the Node client is not built: npm ci and npm run build, as clients/node/ci.sh does"
  (cd "$root/clients/node" && npm ci --no-audit --no-fund && npm run build)
fi

for port in 8080 50051; do
  if (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; then
    echo ".ci/doc-blocks.sh: port $port is taken: the blocks need the default ports free (stop the server on it)" >&2
    exit 1
  fi
done

work="$(mktemp -d)"
server_pid=""
cleanup() {
  if [[ -n "$server_pid" ]] && kill -0 "$server_pid" 2>/dev/null; then
    kill -TERM "$server_pid"
    wait "$server_pid" 2>/dev/null || true
  fi
  rm -rf "$work"
  rm -rf "$root/my-agent"  # what a tutorial block may leave
}
trap cleanup EXIT

echo "== doc blocks: $bin serve (127.0.0.1:8080, 127.0.0.1:50051) on $work/territory.db"
"$bin" serve --db "sqlite://$work/territory.db" >"$work/server.log" 2>&1 &
server_pid=$!
for _ in $(seq 1 300); do
  if curl -sf http://127.0.0.1:8080/readyz >/dev/null 2>&1; then break; fi
  if ! kill -0 "$server_pid" 2>/dev/null; then
    echo "the server exited:" >&2
    cat "$work/server.log" >&2
    exit 1
  fi
  sleep 0.2
done
curl -sf http://127.0.0.1:8080/readyz >/dev/null

files=(README.md clients/README.md clients/python/README.md clients/node/README.md clients/TUTORIAL.md)
only=()
if [[ -n "${DOC_BLOCKS_ONLY:-}" ]]; then only=(--only "$DOC_BLOCKS_ONLY"); fi
status=0
"$venv/bin/python" .ci/doc_blocks.py --python "$venv/bin/python" --timeout "${DOC_BLOCKS_TIMEOUT:-120}" \
  "${only[@]}" "${files[@]}" || status=$?
if [[ $status -ne 0 ]]; then
  echo "== the server's log (last 40 lines)"
  tail -40 "$work/server.log"
fi
exit $status
