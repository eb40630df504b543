#!/usr/bin/env bash
# One relaxation after a simple-shear increment, in mstz (each minimiser) and in LAMMPS
# (serial, min_style cg), from the same glass at the same tolerance (max atomic force,
# `min_modify norm max`). Prints medians of REPEATS runs and the wall-time ratios.
#
#   scripts/bench-vs-lammps.sh [GAMMA] [FTOL] [REPEATS]
#
# Times are the relaxation loop only: LAMMPS's "Loop time" of `minimize`, mstz's
# relax_seconds; neither includes start-up or file reading.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=scripts/lammps-common.sh
source scripts/lammps-common.sh
GAMMA=${1:-1e-3}
FTOL=${2:-1e-10}
REPEATS=${3:-5}
DATA=tests/data/ka250_glass.data
command -v lmp >/dev/null || { echo "needs LAMMPS (lmp): apt-get install lammps" >&2; exit 1; }
cargo build --release --quiet
MSTZ=target/release/mstz
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT

LZ=$(awk '/zlo zhi/ {print $2 - $1}' "$DATA")
{ lammps_setup "$PWD/$DATA"; cat <<LMP
variable dxz equal ${GAMMA}*${LZ}
change_box all xz delta \${dxz} remap units box
min_style cg
min_modify norm max
thermo_modify norm no
minimize 0 ${FTOL} 100000 100000
LMP
} > "$WORK/in.lmp"


lmp_times=()
for _ in $(seq "$REPEATS"); do
    lmp -in "$WORK/in.lmp" -log "$WORK/log.lammps" -screen none -nocite
    lmp_times+=("$(awk '/^Loop time of/ {t=$4} END {print t}' "$WORK/log.lammps")")
done
LMP_EVALS=$(awk '/Iterations, force evaluations/ {print $NF}' "$WORK/log.lammps")
LMP_ITERS=$(awk '/Iterations, force evaluations/ {print $(NF-1)}' "$WORK/log.lammps")
LMP_T=$(printf '%s\n' "${lmp_times[@]}" | median)
LMP_E=$(awk '/Energy initial, next-to-last, final/ {getline; printf "%.10f", $3/250}' "$WORK/log.lammps")
printf "shear increment %s, ftol %s (max atomic force), %s repeats, medians\n" "$GAMMA" "$FTOL" "$REPEATS"
printf "%-12s %12s %10s %10s %18s %10s\n" "code" "seconds" "iters" "evals" "energy/atom" "ratio"
printf "%-12s %12.6f %10s %10s %18.10f %10s\n" "lammps-cg" "$LMP_T" "$LMP_ITERS" "$LMP_EVALS" "$LMP_E" "1.00"
for m in cg fire lbfgs; do
    ts=()
    for _ in $(seq "$REPEATS"); do
        out=$($MSTZ point --cell "$DATA" --deform "1,0,$GAMMA,0,1,0,0,0,1" --relax --minimizer "$m" --ftol "$FTOL" --json)
        ts+=("$(echo "$out" | python3 -c 'import json,sys; print(json.load(sys.stdin)["relax_seconds"])')")
    done
    T=$(printf '%s\n' "${ts[@]}" | median)
    read -r IT EV E < <(echo "$out" | python3 -c 'import json,sys; d=json.load(sys.stdin); print(d["iterations"], d["force_evals"], d["energy_per_atom"])')
    RATIO=$(python3 -c "print(f'{$LMP_T/$T:.2f}')")
    printf "%-12s %12.6f %10s %10s %18.10f %9sx\n" "mstz-$m" "$T" "$IT" "$EV" "$E" "$RATIO"
done
