#!/usr/bin/env bash
# Speed of the working tree against an earlier commit, side by side:
#
#   scripts/compare-commits.sh BASE [REPEATS]
#
# Builds BASE in a worktree under target/compare/, then runs, alternating BASE and the
# working tree REPEATS times (default 3): the criterion benches of the pair kernel, the
# minimisers and the cache, and the default job (configs/default.toml without field files).
# Prints the median of each side, the ratio working tree / BASE, and whether the default
# job's stress_strain.csv is byte-identical between the two. Nothing else may run on the
# machine meanwhile; the benches take about 3 minutes a repeat on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."

BASE=${1:?usage: scripts/compare-commits.sh BASE [REPEATS]}
REPEATS=${2:-3}
case "$REPEATS" in '' | *[!0-9]*) echo "REPEATS must be a number, found '$REPEATS'" >&2; exit 2 ;; esac
base_sha=$(git rev-parse --verify "$BASE^{commit}")
head_sha=$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- src benches Cargo.toml || echo "+changes")
WT=$PWD/target/compare/$base_sha
if [ ! -d "$WT" ]; then
    git worktree add --detach "$WT" "$base_sha" >/dev/null
fi
say() { echo "[compare $(date +%H:%M:%S)] $*" >&2; }
say "building $BASE ($base_sha) and the working tree"
(cd "$WT" && cargo bench --no-run -q 2>/dev/null && cargo build --release -q)
cargo bench --no-run -q 2>/dev/null
cargo build --release -q

WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
# the newest bench executable NAME of the tree in $1
exe() { ls -t "$1"/target/release/deps/"$2"-* | grep -v '\.d$' | head -1; }
for rep in $(seq 1 "$REPEATS"); do
    for side in base head; do
        if [ $side = base ]; then dir=$WT; else dir=$PWD; fi
        for b in lj_forces minimise cache; do
            say "repeat $rep: $side $b"
            # bencher format: "test NAME ... bench: N ns/iter (+/- M)"
            bin=$(exe "$dir" $b)
            (cd "$dir" && "$bin" --bench --warm-up-time 1 --measurement-time 4 \
                --output-format bencher 2>/dev/null) |
                awk -v s=$side '/^test / {gsub(",", "", $5); print s, $2, $5}' >> "$WORK/bench"
        done
    done
    for side in base head; do
        if [ $side = base ]; then bin=$WT/target/release/mstz; else bin=target/release/mstz; fi
        say "repeat $rep: $side default job"
        rm -rf "$WORK/job-$side"
        "$bin" run configs/default.toml --out "$WORK/job-$side" --quiet \
            --set 'output.fields_at=[]' --set 'output.maps_at=[]' --set output.final_fields=false >/dev/null
        python3 -c "import json,sys; print(sys.argv[2], 'default_job', json.load(open(sys.argv[1]))['wall_seconds'] * 1e9)" \
            "$WORK/job-$side/summary.json" $side >> "$WORK/bench"
    done
done
same=no
cmp -s "$WORK/job-base/stress_strain.csv" "$WORK/job-head/stress_strain.csv" && same=yes
echo "BASE $BASE ($base_sha) against the working tree ($head_sha) on $(hostname), $(nproc) cores, $(date -u +%Y-%m-%d); medians of $REPEATS, alternating"
echo
python3 - "$WORK/bench" <<'PY'
import collections, statistics, sys
runs = collections.defaultdict(lambda: collections.defaultdict(list))
order = []
for line in open(sys.argv[1]):
    side, name, ns = line.split()
    if name not in order:
        order.append(name)
    runs[name][side].append(float(ns))
unit = lambda ns: f"{ns / 1e9:.2f} s" if ns >= 1e9 else f"{ns / 1e6:.2f} ms" if ns >= 1e6 else f"{ns / 1e3:.1f} µs"
print("| benchmark | base | working tree | ratio |")
print("|---|---|---|---|")
for name in order:
    b, h = statistics.median(runs[name]["base"]), statistics.median(runs[name]["head"])
    print(f"| {name} | {unit(b)} | {unit(h)} | {h / b:.3f} |")
PY
echo
echo "default job stress_strain.csv byte-identical: $same"
