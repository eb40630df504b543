#!/usr/bin/env bash
# The large notched bar: meshes configs/meshes/notched-bar.geo with mesh size H (mm, default
# 0.0236: about 100,000 tetrahedra) into OUT (default configs/meshes/notched-bar-100k.msh,
# which is not committed: 4.8 MB), with Gmsh from PyPI in a virtual environment under
# target/ (made on first use; Debian's python3-venv where the venv module is missing).
#
#   scripts/make-bar-mesh.sh [H] [OUT]
#
# configs/notched-bar-100k.toml runs it. With gmsh 4.15.2 from PyPI, H = 0.0236 gives 102,067
# tetrahedra and 23,422 nodes; other Gmsh versions give slightly different counts.
set -euo pipefail
cd "$(dirname "$0")/.."
H=${1:-0.0236}
OUT=${2:-configs/meshes/notched-bar-100k.msh}
venv=target/gmsh-venv
if ! "$venv/bin/python" -c "import gmsh" >/dev/null 2>&1; then
    echo "[make-bar-mesh] making $venv with gmsh from PyPI" >&2
    rm -rf "$venv"
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check "gmsh>=4.11,<5"
fi
# (the gmsh launcher's #! line names the system python; run it with the environment's)
"$venv/bin/python" "$venv/bin/gmsh" -3 -format msh41 -setnumber h "$H" \
    configs/meshes/notched-bar.geo -o "$OUT" >"$OUT.log" 2>&1 || { cat "$OUT.log" >&2; exit 1; }
rm -f "$OUT.log"
echo "wrote $OUT (mesh size $H mm)"
