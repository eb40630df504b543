#!/usr/bin/env bash
# Paired benchmarks: each comparison runs both sides in this one invocation, alternating
# them, and reports medians of REPEATS (at least 3) runs. The tables replace the blocks
# `<!-- bench:NAME:begin -->` ... `<!-- bench:NAME:end -->` of docs/benchmarks.md, with
# the machine, its core count, the date and the commit.
#
#   scripts/bench.sh [kernel|aqs|cache|bar|all] [--no-write]
#
#   kernel  criterion benches: pair kernel, neighbour list, newton pieces, one relaxation
#           per minimiser, the cache's hit and insert, the FE step
#   aqs     mstz aqs (newton, lbfgs, cg, fire) against LAMMPS CG, 250 steps of shear 1e-3,
#           and one relaxation after shear 1e-3 (mstz point --relax against LAMMPS minimize)
#   cache   the coarse notched bar with the cache at the settings of its runs against exact,
#           both over the first CACHE_STEPS steps
#   bar     the coarse notched bar's first BAR_STEPS steps, newton (the scene's) against lbfgs
#
# Environment: REPEATS (3), CACHE_STEPS (400), BAR_STEPS (5), AQS_STEPS (250).
# Needs LAMMPS (`lmp`, Debian's lammps package) for aqs.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=scripts/lammps-common.sh
source scripts/lammps-common.sh

what=all
write=1
for arg in "$@"; do
    case "$arg" in
        kernel | aqs | cache | bar | all) what=$arg ;;
        --no-write) write=0 ;;
        *) echo "usage: scripts/bench.sh [kernel|aqs|cache|bar|all] [--no-write]" >&2; exit 2 ;;
    esac
done
REPEATS=${REPEATS:-3}
CACHE_STEPS=${CACHE_STEPS:-400}
BAR_STEPS=${BAR_STEPS:-5}
AQS_STEPS=${AQS_STEPS:-250}
if ! [[ "$REPEATS" =~ ^[0-9]+$ ]] || [ "$REPEATS" -lt 3 ]; then
    echo "REPEATS must be at least 3 (medians of three or more), found $REPEATS" >&2
    exit 2
fi

cargo build --release --quiet
MSTZ=$PWD/target/release/mstz
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
DATA=tests/data/ka250_glass.data
now() { date +%s.%N; }
# seconds since $1
since() { awk -v a="$1" -v b="$(now)" 'BEGIN {printf "%.4f", b - a}'; }
# ratio a / b with two decimals
ratio() { awk -v a="$1" -v b="$2" 'BEGIN {printf "%.2f", a / b}'; }
# summary FILE KEY...: the values of KEYs of a summary.json, on one line (read and checked
# by `mstz analyse summary`)
summary() {
    local dir=${1%/summary.json} values=()
    shift
    for k in "$@"; do values+=("$("$MSTZ" analyse summary "$dir" --get "$k")"); done
    echo "${values[*]}"
}
# med FILE KEY COL: the median of column COL over the rows of FILE whose first field is KEY
med() { awk -v k="$2" -v c="$3" '$1 == k {print $c}' "$1" | median; }

stamp() {
    local cpu commit
    cpu=$(awk -F': ' '/^model name/ {print $2; exit}' /proc/cpuinfo 2>/dev/null || echo unknown)
    commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
    if ! git diff --quiet HEAD -- src Cargo.toml Cargo.lock benches configs scripts 2>/dev/null; then
        commit="$commit with uncommitted changes"
    fi
    echo "Machine: $(hostname), $cpu, $(nproc) cores, $(awk '/MemTotal/ {printf "%.0f GiB", $2 / 1048576}' /proc/meminfo) memory; $(date -u +%Y-%m-%d) (UTC); commit $commit; \`$1\`."
}

# write_block NAME FILE: the block NAME of docs/benchmarks.md becomes FILE's text
write_block() {
    local doc=docs/benchmarks.md
    if [ "$write" -eq 0 ]; then return; fi
    if ! grep -qx "<!-- bench:$1:begin -->" "$doc" || ! grep -qx "<!-- bench:$1:end -->" "$doc"; then
        echo "$doc lacks the lines <!-- bench:$1:begin --> and <!-- bench:$1:end -->; the table is printed only" >&2
        return
    fi
    awk -v name="$1" -v file="$2" '
        $0 == "<!-- bench:" name ":begin -->" {print; while ((getline l < file) > 0) print l; skip = 1; next}
        $0 == "<!-- bench:" name ":end -->" {skip = 0}
        !skip {print}' "$doc" > "$WORK/doc.md"
    mv "$WORK/doc.md" "$doc"
    echo "[bench.sh] wrote block '$1' of $doc"
}

bench_kernel() {
    echo "[bench.sh] kernel: cargo bench (criterion)" >&2
    cargo bench --quiet --bench lj_forces --bench minimise --bench cache --bench fe_step -- \
        --warm-up-time 1 --measurement-time 4 2>/dev/null | tee "$WORK/criterion.txt" >&2
    {
        stamp "scripts/bench.sh kernel"
        echo
        echo "| benchmark | time (criterion's estimate, [95 % interval]) |"
        echo "|---|---|"
        # criterion prints the name on its own line when it is long, then "time: [lo est hi]"
        awk '
            /time:/ {
                line = $0; sub(/^.*time: *\[/, "", line); sub(/\].*$/, "", line)
                n = split(line, w, " ")
                name = ($1 == "time:") ? last : $1
                printf "| `%s` | **%s %s** [%s %s, %s %s] |\n", name, w[3], w[4], w[1], w[2], w[5], w[6]
                next
            }
            NF > 0 && $0 !~ /^ / {last = $1}' "$WORK/criterion.txt"
        echo
        echo "Each benchmark: 1 s warm-up, 4 s of samples."
    } > "$WORK/kernel.md"
    cat "$WORK/kernel.md"
    write_block kernel "$WORK/kernel.md"
}

bench_aqs() {
    command -v lmp >/dev/null || { echo "aqs needs LAMMPS (lmp): apt-get install lammps" >&2; exit 1; }
    local dgamma=1e-3 ftol=1e-10 max
    max=$(awk -v n="$AQS_STEPS" -v d="$dgamma" 'BEGIN {printf "%.17g", n * d}')
    # The shear increment of the tilt is computed by LAMMPS from its own box length (lz), at
    # full precision: the path is the same as mstz's F13 = k·dgamma.
    { lammps_setup "$PWD/$DATA"; cat <<LMP
thermo_style custom step pe press pxz
thermo_modify norm no
thermo 100000
min_style cg
min_modify norm max
variable dxz equal ${dgamma}*lz
variable i loop ${AQS_STEPS}
label loop
change_box all xz delta \${dxz} remap units box
minimize 0 ${ftol} 100000 100000
print "AQS \$i \$(-pxz:%.17g)"
next i
jump SELF loop
LMP
    } > "$WORK/aqs.lmp"
    { lammps_setup "$PWD/$DATA"; cat <<LMP
variable dxz equal ${dgamma}*lz
change_box all xz delta \${dxz} remap units box
min_style cg
min_modify norm max
thermo_modify norm no
minimize 0 ${ftol} 100000 100000
LMP
    } > "$WORK/one.lmp"
    local minimisers=(newton lbfgs cg fire)
    : > "$WORK/aqs-times.txt"
    : > "$WORK/one-times.txt"
    for r in $(seq "$REPEATS"); do
        echo "[bench.sh] aqs: repeat $r of $REPEATS" >&2
        local t0
        t0=$(now)
        (cd "$WORK" && lmp -in aqs.lmp -log aqs.log -screen none -nocite)
        echo "lammps $(since "$t0")" >> "$WORK/aqs-times.txt"
        (cd "$WORK" && lmp -in one.lmp -log one.log -screen none -nocite)
        echo "lammps $(awk '/^Loop time of/ {t = $4} END {print t}' "$WORK/one.log")" >> "$WORK/one-times.txt"
        for m in "${minimisers[@]}"; do
            t0=$(now)
            "$MSTZ" aqs --cell "$DATA" --path shear-xz --max "$max" --step "$dgamma" \
                --minimiser "$m" --ftol "$ftol" --out "$WORK/aqs-$m.csv" 2>/dev/null
            echo "$m $(since "$t0")" >> "$WORK/aqs-times.txt"
            "$MSTZ" point --cell "$DATA" --deform "1,0,$dgamma,0,1,0,0,0,1" --relax \
                --minimiser "$m" --ftol "$ftol" --json > "$WORK/one-$m.json"
            echo "$m $(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["relax_seconds"])' "$WORK/one-$m.json")" >> "$WORK/one-times.txt"
        done
    done
    grep '^AQS' "$WORK/aqs.log" | awk '{print $3}' > "$WORK/lammps-sxz.txt"
    local lmp_evals lmp_t lmp_one lmp_one_evals
    lmp_evals=$(awk '/Iterations, force evaluations/ {s += $NF} END {print s}' "$WORK/aqs.log")
    lmp_t=$(med "$WORK/aqs-times.txt" lammps 2)
    lmp_one=$(med "$WORK/one-times.txt" lammps 2)
    lmp_one_evals=$(awk '/Iterations, force evaluations/ {print $NF}' "$WORK/one.log")
    {
        stamp "scripts/bench.sh aqs"
        echo
        echo "AQS: $AQS_STEPS steps of simple shear xz of $dgamma on \`$DATA\` (a library glass, 250 atoms), relaxed at every step to a largest atomic force of $ftol; LAMMPS \`min_style cg\` with \`min_modify norm max\`, serial. Whole runs, start-up included; $REPEATS repeats, each running LAMMPS and then every mstz minimiser; medians. σxz difference: the largest |σxz(mstz) − σxz(LAMMPS)| over the path at equal strain (LJ units)."
        echo
        echo "| code | wall time (s) | force evaluations | LAMMPS / mstz | largest σxz difference |"
        echo "|---|---|---|---|---|"
        printf '| LAMMPS CG | %.3f | %s | 1.00 | – |\n' "$lmp_t" "$lmp_evals"
        for m in "${minimisers[@]}"; do
            local t ev diff
            t=$(med "$WORK/aqs-times.txt" "$m" 2)
            ev=$(awk -F, 'NR > 2 {s += $10} END {print s}' "$WORK/aqs-$m.csv")
            # mstz row k + 1 (strain k·dgamma) is LAMMPS step k
            diff=$(awk -F, 'NR > 2 {print $8}' "$WORK/aqs-$m.csv" | paste -d' ' - "$WORK/lammps-sxz.txt" |
                awk '{d = $1 - $2; if (d < 0) d = -d; if (d > m) m = d} END {printf "%.1e", m}')
            printf '| mstz %s | %.3f | %s | **%s×** | %s |\n' "$m" "$t" "$ev" "$(ratio "$lmp_t" "$t")" "$diff"
        done
        echo
        echo "A σxz difference of round-off size means the same basins all along the path; one of order 0.1 means that minimiser left LAMMPS's trajectory at a plastic event for another, equally valid basin (the dynamics of FIRE can)."
        echo
        echo "One relaxation after a shear of $dgamma (the relaxation loop only: LAMMPS's \"Loop time\", mstz's \`relax_seconds\`):"
        echo
        echo "| code | ms | force evaluations | LAMMPS / mstz |"
        echo "|---|---|---|---|"
        printf '| LAMMPS CG | %.2f | %s | 1.00 |\n' "$(awk -v t="$lmp_one" 'BEGIN {print 1e3 * t}')" "$lmp_one_evals"
        for m in "${minimisers[@]}"; do
            local t ev
            t=$(med "$WORK/one-times.txt" "$m" 2)
            ev=$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["force_evals"])' "$WORK/one-$m.json")
            printf '| mstz %s | %.2f | %s | %s× |\n' "$m" "$(awk -v t="$t" 'BEGIN {print 1e3 * t}')" "$ev" "$(ratio "$lmp_one" "$t")"
        done
    } > "$WORK/aqs.md"
    cat "$WORK/aqs.md"
    write_block aqs "$WORK/aqs.md"
}

# the cache settings of the Gmsh-bar runs (docs/cache.md, "The settings of the notched-bar runs")
CACHED_SETS=(--set relaxation.guess=extrapolate --set cache.enabled=true --set cache.tolerance=0.04
    --set cache.trust_radius=8e-3 --set cache.max_radius=3.2e-2 --set cache.marker_radius=2e-3
    --set cache.lookahead=0.75 --set cache.lookahead_evaluations=1
    --set cache.lookahead_spacing=4e-3 --set relaxation.refactor_contraction=0.95)
QUIET_OUTPUT=(--set output.final_fields=false --set 'output.fields_at=[]' --set 'output.maps_at=[]')

BAR=configs/notched-bar-coarse.toml

# bar_run NAME STEPS [ARGS...]: the coarse bar's first STEPS steps into $WORK/bar-NAME, with
# the field outputs off
bar_run() {
    local name=$1 steps=$2
    shift 2
    rm -rf "$WORK/bar-$name"
    "$MSTZ" run "$BAR" --out "$WORK/bar-$name" --quiet --set "time.max_steps=$steps" \
        "${QUIET_OUTPUT[@]}" "$@" >/dev/null
}

bench_cache() {
    local f=$WORK/cache.txt
    : > "$f"
    for r in $(seq "$REPEATS"); do
        echo "[bench.sh] cache: repeat $r of $REPEATS, exact and cached, $CACHE_STEPS steps" >&2
        bar_run exact "$CACHE_STEPS"
        bar_run cached "$CACHE_STEPS" "${CACHED_SETS[@]}"
        for side in exact cached; do
            echo "$side $(summary "$WORK/bar-$side/summary.json" wall_seconds exact_relaxations force_evaluations final_nominal_strain)" >> "$f"
        done
    done
    local te tc
    te=$(med "$f" exact 2)
    tc=$(med "$f" cached 2)
    # largest difference of the nominal stress at equal steps, relative to the exact peak
    local diff
    diff=$(join -t, <(awk -F, 'NR > 1 {print $1 "," $4}' "$WORK/bar-exact/stress_strain.csv" | sort -t, -k1,1) \
        <(awk -F, 'NR > 1 {print $1 "," $4}' "$WORK/bar-cached/stress_strain.csv" | sort -t, -k1,1) |
        awk -F, '{d = $2 - $3; if (d < 0) d = -d; if (d > m) m = d; a = $2 < 0 ? -$2 : $2; if (a > p) p = a}
                 END {printf "%.2f %% (largest %.3f MPa of a peak %.2f MPa)", 100 * m / p, m, p}')
    {
        stamp "scripts/bench.sh cache"
        echo
        echo "\`$BAR\` (3,395 elements, \`newton\`), the first $CACHE_STEPS steps (to a nominal strain of $(awk -v e="$(med "$f" exact 5)" 'BEGIN {printf "%.2f %%", 100 * e}')); a window, not the whole run to 10 %: a full exact run takes over an hour here. Cached: the settings of docs/cache.md, \"The settings of the notched-bar runs\" (\`${CACHED_SETS[*]}\`). $REPEATS repeats, each running exact and then cached; medians."
        echo
        echo "| run | wall time (s) | exact relaxations | force evaluations |"
        echo "|---|---|---|---|"
        printf '| exact | %.1f | %s | %s |\n' "$te" "$(med "$f" exact 3)" "$(med "$f" exact 4)"
        printf '| cached | %.1f | %s | %s |\n' "$tc" "$(med "$f" cached 3)" "$(med "$f" cached 4)"
        echo "| exact / cached | **$(ratio "$te" "$tc")×** | $(ratio "$(med "$f" exact 3)" "$(med "$f" cached 3)")× | $(ratio "$(med "$f" exact 4)" "$(med "$f" cached 4)")× |"
        echo
        echo "Nominal stress of the cached run against the exact one over the window: $diff."
    } > "$WORK/cache.md"
    cat "$WORK/cache.md"
    write_block cache "$WORK/cache.md"
}

bench_bar() {
    local f=$WORK/bar.txt
    : > "$f"
    for r in $(seq "$REPEATS"); do
        for m in newton lbfgs; do
            echo "[bench.sh] bar: repeat $r of $REPEATS, $m, $BAR_STEPS steps" >&2
            bar_run "$m" "$BAR_STEPS" --set "relaxation.minimiser=\"$m\""
            python3 - "$WORK/bar-$m/summary.json" "$m" >> "$f" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
ph = s["phases_seconds"]
loop = ph["relaxation"] + ph["finite_elements"] + ph["output"]
print(sys.argv[2], loop / s["steps"], 1e3 * ph["relaxation"] * s["threads"] / s["exact_relaxations"],
      100 * ph["relaxation"] / loop, s["force_evaluations"] / s["exact_relaxations"], s["threads"])
PY
        done
    done
    {
        stamp "scripts/bench.sh bar"
        echo
        echo "\`$BAR\` (3,395 elements, 848,750 atoms), the first $BAR_STEPS steps, on $(med "$f" newton 6) threads; the scene's \`newton\` against \`lbfgs\`, $REPEATS repeats alternating, medians. Setup (library, mesh, cells) is left out; the first step of \`newton\` factorises every point's Hessian."
        echo
        echo "| minimiser | seconds per step | ms per relaxation per thread | share of the loop in relaxation | force evaluations per relaxation |"
        echo "|---|---|---|---|---|"
        for m in newton lbfgs; do
            printf '| %s | %.3f | %.2f | %.2f %% | %.1f |\n' "$m" "$(med "$f" "$m" 2)" "$(med "$f" "$m" 3)" "$(med "$f" "$m" 4)" "$(med "$f" "$m" 5)"
        done
        echo
        echo "lbfgs / newton time per step: **$(ratio "$(med "$f" lbfgs 2)" "$(med "$f" newton 2)")×**."
    } > "$WORK/bar.md"
    cat "$WORK/bar.md"
    write_block bar "$WORK/bar.md"
}

case "$what" in
    kernel) bench_kernel ;;
    aqs) bench_aqs ;;
    cache) bench_cache ;;
    bar) bench_bar ;;
    all) bench_kernel; bench_aqs; bench_bar; bench_cache ;;
esac
