#!/usr/bin/env bash
# The whole test suite of uvs: Rust (cargo test) then Python (pytest against the installed wheel).
# Usage: bash scripts/test.sh        (uses python3 on PATH, or $PYTHON)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}

echo "== cargo test --workspace"
cargo test --workspace --locked

echo "== pip install .[test,ray]"
"$PY" -m pip install --quiet --disable-pip-version-check ".[test,ray]"

echo "== README quick start (smoke): uvs demo, examples/first_run.py"
tmp=$(mktemp -d)
(cd "$tmp" && "$PY" -m uvs.cli demo --duration 2 --quiet && test -s uvs-demo.rrd)
"$PY" examples/first_run.py > /dev/null
rm -rf "$tmp"
echo "quick start: ok"

echo "== pytest"
"$PY" -m pytest -q tests
