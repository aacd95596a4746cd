#!/usr/bin/env bash
# The whole test suite of uvs: Rust (cargo test) then Python (pytest against the installed wheel).
# Usage: bash scripts/test.sh        (uses python3 on PATH, or $PYTHON)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}

echo "== cargo test --workspace"
cargo test --workspace --locked

echo "== maturin build --release, then pip install the wheel [test,ray] (the README's wheel route)"
pipq=("$PY" -m pip install --quiet --disable-pip-version-check)
"${pipq[@]}" "maturin>=1.9.4,<2"
wheels=$(mktemp -d)
"$PY" -m maturin build --release --locked --out "$wheels"
whl=$(ls "$wheels"/uvs-*.whl)
"${pipq[@]}" --force-reinstall --no-deps "$whl"
"${pipq[@]}" "$whl[test,ray]"
rm -rf "$wheels"

echo "== README quick start (smoke): uvs demo, examples/first_run.py"
tmp=$(mktemp -d)
# (exit 1: the 2-s run does not meet its [success] criterion yet — it ran and recorded)
(cd "$tmp" && { "$PY" -m uvs.cli demo --duration 2 --quiet || [ $? -eq 1 ]; } && test -s uvs-demo.rrd)
"$PY" examples/first_run.py > /dev/null
rm -rf "$tmp"
echo "quick start: ok"

echo "== pytest"
"$PY" -m pytest -q tests
