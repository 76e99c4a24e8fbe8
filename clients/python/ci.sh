#!/usr/bin/env bash
# CI of the Python client, from any directory: `bash clients/python/ci.sh`.
#
# Makes a virtual environment (clients/python/.venv, kept between runs), installs the
# package with its test extra, checks that the committed gRPC stubs are what
# proto/territory/v1/territory.proto generates, and runs the tests against a server
# started from $TERRITORY_BIN (else target/release/territory, else target/debug/territory).
# Needs only python3 (3.10 or newer) and the package index.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/.venv"
python="${PYTHON:-python3}"

echo "== Python client: virtual environment ($venv)"
if [ ! -x "$venv/bin/python" ]; then
  "$python" -m venv "$venv"
fi
"$venv/bin/python" --version

echo "== pip install clients/python[test]"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "$here[test]"
# A kept environment may hold an older build of the same version: install this tree's.
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --force-reinstall "$here"

echo "== gRPC stubs match the proto"
"$venv/bin/python" "$here/scripts/gen_proto.py" --check

echo "== pytest"
cd "$here"
"$venv/bin/python" -m pytest -q tests
