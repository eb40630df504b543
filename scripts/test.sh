#!/usr/bin/env bash
# The full test suite, exactly as CI runs it. Installs what the tests need on a fresh
# Debian machine (LAMMPS for the parity tests, Chromium for the cluster report, meshio in a
# Python virtual environment for the VTU reader test, maturin and pytest there for the Python
# module, Open MPI for the MPI build), then runs every test in release mode, the Python
# module's after the Rust ones, the MPI tests last. Afterwards target/release/mstz is the
# plain build, as `cargo build --release` makes it.
set -euo pipefail
cd "$(dirname "$0")/.."

# installs the Debian packages named, if any
install_debian() {
    [ $# -gt 0 ] || return 0
    echo "[test.sh] installing Debian packages: $*"
    SUDO=""
    if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
    export DEBIAN_FRONTEND=noninteractive
    $SUDO apt-get update -qq
    $SUDO apt-get install -y -qq "$@" >/dev/null
}
# Debian packages the tests use: LAMMPS (parity tests) and Chromium (the cluster report is
# rendered headless).
missing=()
command -v lmp >/dev/null 2>&1 || missing+=(lammps)
command -v chromium >/dev/null 2>&1 || missing+=(chromium)
install_debian "${missing[@]}"
# Python packages the tests use (meshio reads the VTU files back), from PyPI into a virtual
# environment under target/ (Debian's python3-venv where the venv module is missing).
venv=target/test-venv
if ! "$venv/bin/python" -c "import meshio, numpy, maturin, pytest, matplotlib" >/dev/null 2>&1; then
    if ! python3 -m venv --help >/dev/null 2>&1 || ! python3 -c "import ensurepip" >/dev/null 2>&1; then
        install_debian python3-venv
    fi
    echo "[test.sh] making $venv with meshio, numpy, maturin, pytest and matplotlib from PyPI"
    rm -rf "$venv"
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check "meshio==5.3.5" "numpy>=1.24,<3" \
        "maturin>=1.5,<2" "pytest>=7" "matplotlib>=3.5"
    # ase is optional: its interop tests are skipped without it
    "$venv/bin/pip" install --quiet --disable-pip-version-check "ase>=3.22" || true
fi
export MSTZ_TEST_PYTHON="$PWD/$venv/bin/python"
echo "[test.sh] $("$MSTZ_TEST_PYTHON" -c 'import meshio; print("meshio", meshio.__version__)')"
echo "[test.sh] $(lmp -h | grep -m1 'Large-scale' || true)"
echo "[test.sh] $(cargo --version)"

cargo build --release --all-targets
# benchmarks once each, as a smoke test (criterion's test mode; no timing)
cargo test --release --benches "$@"
# the tests proper (every test binary, also after one fails); their summary closes the output
log=$(mktemp)
trap 'rm -f "$log"' EXIT
set +e
cargo test --release --lib --bins --tests --no-fail-fast "$@" 2>&1 | tee "$log"
status=${PIPESTATUS[0]}
set -e
# The Python module (python/): built by maturin into the virtual environment, then its
# pytest suite, which also runs the example scripts of docs/python.md.
echo "[test.sh] pip install ./python"
"$venv/bin/pip" install --quiet --disable-pip-version-check --force-reinstall --no-deps ./python
set +e
MSTZ_BIN="$PWD/target/release/mstz" "$venv/bin/python" -m pytest -q python/tests 2>&1 | tee -a "$log"
py_status=${PIPESTATUS[0]}
set -e
if [ "$status" -eq 0 ]; then status=$py_status; fi
# The MPI build (`--features mpi`) and its tests: runs on two and three ranks, bitwise against
# one. Open MPI, and libclang for the MPI bindings, from Debian when missing (`libclang-dev`
# names the release's own LLVM). The MPI build writes its binary over target/release/mstz, so
# afterwards the plain binary is built again exactly as `cargo build --release` makes it
# (about 2 minutes on 2 cores: without the dev-dependencies a few dependencies are built
# with other features; a target directory of its own for MPI would rebuild them all).
mpi_missing=()
for pkg in openmpi-bin libopenmpi-dev; do
    dpkg -s "$pkg" >/dev/null 2>&1 || mpi_missing+=("$pkg")
done
if ! { ls /usr/lib/llvm-*/lib/libclang*.so* && ls -d /usr/lib/llvm-*/lib/clang/*/include; } >/dev/null 2>&1; then
    mpi_missing+=(libclang-dev)
fi
install_debian "${mpi_missing[@]}"
echo "[test.sh] $(mpirun --version | head -1)"
set +e
cargo test --release --features mpi --test mpi "$@" 2>&1 | tee -a "$log"
mpi_status=${PIPESTATUS[0]}
set -e
cargo build --release --bin mstz
if [ "$status" -eq 0 ]; then status=$mpi_status; fi
# cargo's "test result: ok. P passed; F failed" lines, and pytest's "P passed, F failed in T s"
awk '/^test result:/ {p += $4; f += $6}
     !/^test result:/ && / (passed|failed).* in [0-9.]+s/ {for (i = 2; i <= NF; i++) {
         if ($i ~ /^passed/) p += $(i-1); if ($i ~ /^failed/) f += $(i-1)}}
     END {printf "tests: %d passed, %d failed\n", p, f}' "$log"
exit "$status"
