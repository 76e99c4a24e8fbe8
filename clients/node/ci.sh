#!/usr/bin/env bash
# CI of the TypeScript client, from the repository root: bash clients/node/ci.sh
#
# Installs from package-lock.json, builds (the build copies the repository's proto into
# the package's proto/, a build output git ignores), checks that git tracks no copy of the
# proto in the package, and runs the tests against real servers (one of them packs
# a copy of this folder and installs it into a fresh project: it needs the npm registry,
# or npm's cache). Needs only Node 20. The server binary is $TERRITORY_BIN, else
# target/release/territory, else target/debug/territory.
set -euo pipefail
cd "$(dirname "$0")"

if [[ -z "${TERRITORY_BIN:-}" ]]; then
  for profile in release debug; do
    if [[ -x "../../target/$profile/territory" ]]; then
      TERRITORY_BIN="$(cd ../../target/$profile && pwd)/territory"
      break
    fi
  done
fi
if [[ -z "${TERRITORY_BIN:-}" || ! -x "$TERRITORY_BIN" ]]; then
  echo "clients/node/ci.sh: no server binary (set TERRITORY_BIN or cargo build)" >&2
  exit 1
fi
export TERRITORY_BIN
echo "== clients/node: server $TERRITORY_BIN, node $(node --version)"

echo "== npm ci"
npm ci --no-audit --no-fund

echo "== npm run build"
npm run build

# The repository's proto/ is the one copy under version control: the package's proto/ is
# written by the build (scripts/copy-proto.mjs), and ignored.
if git -C ../.. rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  echo "== the package's proto is a build output, not committed"
  if [[ -n "$(git -C ../.. ls-files -- clients/node/proto)" ]]; then
    echo "clients/node/ci.sh: git tracks clients/node/proto/: the package's copy of the proto is written by the build; git rm -r --cached clients/node/proto" >&2
    exit 1
  fi
  git -C ../.. check-ignore -q clients/node/proto/territory/v1/territory.proto || {
    echo "clients/node/ci.sh: clients/node/proto/ is not ignored by git (.gitignore)" >&2
    exit 1
  }
fi

# One server start on an empty database trains the reference policies; every test server
# then starts from a copy of that database and is ready at once.
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
echo "== warm database"
node dist/test/helpers/warm.js "$work/seed.db"
export TERRITORY_TEST_SEED_DB="$work/seed.db"

echo "== node --test"
node --test dist/test/*.test.js
