#!/usr/bin/env bash
# The same AQS path in mstz and in LAMMPS (serial): STEPS steps of simple shear xz of
# DGAMMA each, relaxing at every step to the same tolerance (max atomic force FTOL,
# LAMMPS `min_modify norm max`, `min_style cg`). Prints wall times (whole runs, medians of
# REPEATS), force evaluations, and the ratio LAMMPS / mstz for each mstz minimiser, plus the
# largest stress difference to LAMMPS over the path.
#
#   scripts/bench-aqs-vs-lammps.sh [STEPS] [DGAMMA] [FTOL] [REPEATS]
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=scripts/lammps-common.sh
source scripts/lammps-common.sh
STEPS=${1:-250}
DGAMMA=${2:-1e-3}
FTOL=${3:-1e-10}
REPEATS=${4:-3}
DATA=tests/data/ka250_glass.data
command -v lmp >/dev/null || { echo "needs LAMMPS (lmp): apt-get install lammps" >&2; exit 1; }
cargo build --release --quiet
MSTZ=$PWD/target/release/mstz
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
LZ=$(awk '/zlo zhi/ {print $2 - $1}' "$DATA")
MAX=$(python3 -c "print($STEPS*$DGAMMA)")

{ lammps_setup "$PWD/$DATA"; cat <<LMP
thermo_style custom step pe press pxz
thermo_modify norm no
thermo 100000
min_style cg
min_modify norm max
variable dxz equal ${DGAMMA}*${LZ}
variable i loop ${STEPS}
label loop
change_box all xz delta \${dxz} remap units box
minimize 0 ${FTOL} 100000 100000
print "AQS \$i \$(-pxz:%.15g)"
next i
jump SELF loop
LMP
} > "$WORK/in.lmp"

now() { date +%s.%N; }

ts=()
for _ in $(seq "$REPEATS"); do
    t0=$(now); (cd "$WORK" && lmp -in in.lmp -log log.lammps -screen none -nocite); t1=$(now)
    ts+=("$(python3 -c "print($t1-$t0)")")
done
LMP_T=$(printf '%s\n' "${ts[@]}" | median)
LMP_EVALS=$(awk '/Iterations, force evaluations/ {s += $NF} END {print s}' "$WORK/log.lammps")
grep '^AQS' "$WORK/log.lammps" | awk '{print $3}' > "$WORK/lammps_sxz.txt"

printf "AQS simple shear xz: %s steps of %s, ftol %s (max atomic force); medians of %s runs\n" "$STEPS" "$DGAMMA" "$FTOL" "$REPEATS"
printf "%-14s %10s %12s %10s %22s\n" "code" "seconds" "force evals" "ratio" "max |dsxz| vs LAMMPS"
printf "%-14s %10.3f %12s %10s %22s\n" "lammps-cg" "$LMP_T" "$LMP_EVALS" "1.00" "-"
for m in cg fire lbfgs newton; do
    ts=()
    for _ in $(seq "$REPEATS"); do
        t0=$(now)
        "$MSTZ" aqs --cell "$DATA" --path shear-xz --max "$MAX" --step "$DGAMMA" --minimizer "$m" --ftol "$FTOL" --out "$WORK/$m.csv" 2>/dev/null
        t1=$(now)
        ts+=("$(python3 -c "print($t1-$t0)")")
    done
    T=$(printf '%s\n' "${ts[@]}" | median)
    EV=$(awk -F, 'NR>2 {s += $10} END {print s}' "$WORK/$m.csv")
    # compare sxz per step (mstz row k+1 is LAMMPS step k)
    DIFF=$(awk -F, 'NR>2 {print $8}' "$WORK/$m.csv" | paste -d' ' - "$WORK/lammps_sxz.txt" | awk '{d=$1-$2; if (d<0) d=-d; if (d>m) m=d} END {printf "%.3e", m}')
    RATIO=$(python3 -c "print(f'{$LMP_T/$T:.2f}')")
    printf "%-14s %10.3f %12s %9sx %22s\n" "mstz-$m" "$T" "$EV" "$RATIO" "$DIFF"
done
echo "(a difference of order 0.1 after the first plastic event is the chaotic divergence of"
echo " trajectories through different basins, not an error; before it they agree to ~1e-9)"
