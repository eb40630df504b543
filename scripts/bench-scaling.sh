#!/usr/bin/env bash
# Strong scaling over MPI ranks and threads, side by side:
#
#   scripts/bench-scaling.sh [REPEATS] [STEPS] [-- extra mstz run arguments]
#
# Builds mstz with `--features mpi` and runs the coarse Gmsh bar (configs/notched-bar-coarse.toml,
# 3,395 points) for its first STEPS steps (default 100), cached at the headline settings
# (docs/cache.md), in three layouts: 1 rank of 1 thread, 2 ranks of 1 thread, 1 rank of 2
# threads. The layouts alternate, REPEATS times (default 3). Prints, per layout, the median
# wall time, the speed-up and parallel efficiency over 1×1, the bytes each rank received per
# step, the relaxation phase's imbalance (the steps' slowest-rank time over their mean-rank
# time), and whether the curve is byte-identical to 1×1's. Nothing else may run on the machine meanwhile. docs/scaling.md fits
# its cost model to these numbers.
set -euo pipefail
cd "$(dirname "$0")/.."

REPEATS=${1:-3}
STEPS=${2:-100}
case "$REPEATS$STEPS" in *[!0-9]*) echo "REPEATS and STEPS must be numbers" >&2; exit 2 ;; esac
shift $(( $# >= 2 ? 2 : $# ))
[ "${1:-}" = "--" ] && shift
command -v mpirun >/dev/null || { echo "needs Open MPI's mpirun (apt-get install openmpi-bin libopenmpi-dev)" >&2; exit 2; }
say() { echo "[scaling $(date +%H:%M:%S)] $*" >&2; }
say "building mstz with --features mpi"
cargo build --release --features mpi -q
MSTZ=$PWD/target/release/mstz
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT

SETS=(--set relaxation.guess=extrapolate --set cache.enabled=true --set cache.tolerance=0.04
      --set cache.trust_radius=8e-3 --set cache.max_radius=3.2e-2 --set cache.marker_radius=2e-3
      --set cache.lookahead=0.75 --set cache.lookahead_evaluations=1
      --set cache.lookahead_spacing=4e-3 --set relaxation.refactor_contraction=0.95
      --set time.max_steps="$STEPS" --set output.fields_at=[] --set output.maps_at=[]
      --set output.final_fields=false --set relaxation.factor_memory_mb=inf)
# (the factor budget is per process: at its default one rank of the coarse bar runs over it
# at the first step and two ranks do not, so their work would differ; unlimited, every
# layout does the same work, bit for bit, and holds about 1.2 GB of factors in all)
LAYOUTS=("1 1" "2 1" "1 2")
for rep in $(seq 1 "$REPEATS"); do
    for layout in "${LAYOUTS[@]}"; do
        read -r ranks threads <<<"$layout"
        out=$WORK/r$ranks-t$threads-$rep
        say "repeat $rep: $ranks rank(s) of $threads thread(s)"
        mpirun --allow-run-as-root --oversubscribe -np "$ranks" --bind-to none "$MSTZ" run \
            configs/notched-bar-coarse.toml --quiet --threads "$threads" --out "$out" \
            "${SETS[@]}" "$@" >/dev/null 2>"$out.log" || { cat "$out.log" >&2; exit 1; }
    done
done

median() { sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
field() { jq -r "$2" "$1/summary.json"; }
base=$(for r in $(seq 1 "$REPEATS"); do field "$WORK/r1-t1-$r" .wall_seconds; done | median)
echo
echo "coarse bar, first $STEPS steps, cached; $REPEATS repeats, medians; $(nproc) cores, $(date -u +%F), commit $(git rev-parse --short HEAD)"
echo
echo "| layout | cores | wall (s) | speed-up | efficiency | bytes received per step and rank | imbalance (weighted) | busy per rank (s) | curve as 1×1 |"
echo "|---|---|---|---|---|---|---|---|---|"
for layout in "${LAYOUTS[@]}"; do
    read -r ranks threads <<<"$layout"
    runs=()
    for r in $(seq 1 "$REPEATS"); do runs+=("$WORK/r$ranks-t$threads-$r"); done
    wall=$(for d in "${runs[@]}"; do field "$d" .wall_seconds; done | median)
    bytes=$(field "${runs[0]}" .ranks.bytes_exchanged_per_step)
    imb=$(for d in "${runs[@]}"; do field "$d" .ranks.imbalance_weighted; done | median)
    busy=$(field "${runs[0]}" '[.ranks.busy_seconds[] | . * 10 | round / 10] | map(tostring) | join(" / ")')
    same=yes
    for d in "${runs[@]}"; do
        cmp -s "$d/stress_strain.csv" "$WORK/r1-t1-1/stress_strain.csv" || same=no
    done
    cores=$((ranks * threads))
    awk -v l="${ranks}×${threads}" -v c=$cores -v w="$wall" -v b="$base" -v by="$bytes" \
        -v i="$imb" -v bu="$busy" -v s=$same 'BEGIN {
        printf "| %s | %d | %.1f | %.2f | %.0f %% | %.0f | %.2f | %s | %s |\n",
               l, c, w, b / w, 100 * b / w / c, by, i, bu, s }'
done
