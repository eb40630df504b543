#!/usr/bin/env bash
# A relaxation from Python against the same relaxation from Rust, alternating, medians:
#   scripts/bench-python.sh [REPEATS]
# Builds mstz and the Python module (into target/test-venv, as scripts/test.sh makes it)
# and uses the default library (cache/library.mstzlib, built if missing).
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/test-venv
cargo build --release
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet "numpy>=1.24,<3" "maturin>=1.5,<2"
fi
"$venv/bin/pip" install --quiet --force-reinstall --no-deps ./python
[ -f cache/library.mstzlib ] || target/release/mstz library build
"$venv/bin/python" python/bench/relax_overhead.py target/release/mstz cache/library.mstzlib "${1:-5}"
