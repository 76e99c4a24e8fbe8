#!/usr/bin/env bash
# Browser tests of the web application, as CI runs them from the repository root:
#   bash web/e2e/ci.sh
# Installs Debian's Chromium when it is missing (CI runs as root), the test's npm
# packages from the lock file, then runs the tests against the server binary in
# TERRITORY_BIN (default: target/release/territory). Screenshots and the server's log
# land in web/e2e/artifacts/.
set -euo pipefail
cd "$(dirname "$0")"

if ! command -v chromium >/dev/null 2>&1 && [ -z "${CHROMIUM_PATH:-}" ]; then
  echo "== installing chromium"
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y --no-install-recommends chromium \
    || { apt-get update && apt-get install -y --no-install-recommends chromium; }
fi

echo "== npm ci"
npm ci --no-audit --no-fund

echo "== browser tests"
rm -rf artifacts
node --test --test-concurrency=1 --test-reporter=spec tests/
