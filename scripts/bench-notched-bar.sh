#!/usr/bin/env bash
# Whole-run cost of the coarse notched bar (paper example IV), relaxations included:
# runs the first STEPS steps REPEATS times and reports the median steps per second, the
# time per quadrature-point relaxation, and the share of time in relaxation.
# Usage: scripts/bench-notched-bar.sh [STEPS=5] [REPEATS=3] [SCENE=configs/notched-bar-coarse.toml]
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-5}
repeats=${2:-3}
scene=${3:-configs/notched-bar-coarse.toml}
cargo build --release --quiet
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
rates=()
for r in $(seq 1 "$repeats"); do
  ./target/release/mstz run "$scene" --out "$out/run$r" --quiet --set "time.max_steps=$steps" \
    --set output.final_fields=false --set 'output.fields_at=[]' --set 'output.maps_at=[]' >/dev/null
  rates+=("$(python3 - "$out/run$r/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
ph = s["phases_seconds"]
loop = ph["relaxation"] + ph["finite_elements"] + ph["output"]
print(f'{s["steps"] / loop:.4f} {1e3 * ph["relaxation"] / s["exact_relaxations"] * s["threads"]:.3f} '
      f'{100 * ph["relaxation"] / loop:.1f} {s["elements"]} {s["threads"]} {1e6 * ph["finite_elements"] / s["steps"] / s["elements"]:.3f}')
PY
)")
done
printf '%s\n' "${rates[@]}" | sort -n | awk -v n="$repeats" -v steps="$steps" -v scene="$scene" '
  { a[NR] = $0 }
  END {
    split(a[int((n + 1) / 2)], m, " ");
    printf "%s: %d elements, %d threads, first %d steps\n", scene, m[4], m[5], steps;
    printf "median %.3f steps/s; %.2f ms per relaxation per thread; %.1f %% of the loop in relaxation; FE part %.3f us per element per step\n", m[1], m[2], m[3], m[6];
  }'
