#!/usr/bin/env bash
# Reproduces the paper's four examples from the shipped scenes and regenerates
# docs/validation.md with its figures (docs/validation/*.png).
#
#   scripts/reproduce-paper.sh [--quick] [I|II|III|IV|all]
#
# Default mode runs the shipped scenes (108-element cubes, Gmsh notched bars to 10 % with the
# cache). --quick runs the same examples on 48-element cubes with shorter programs and the
# 720-element structured notched bar to 4 %, in about 20 minutes on 2 cores. Each run shows
# mstz's progress; finished runs are kept and skipped when the script is run again, and an
# interrupted run (Ctrl-C) is resumed from its checkpoint. Run folders: runs/paper-<mode>/.
# With one example named, only its sections of docs/validation.md are rewritten.
set -euo pipefail
cd "$(dirname "$0")/.."

mode=full
only=all
for a in "$@"; do
    case "$a" in
        --quick) mode=quick ;;
        I | II | III | IV | all) only="$a" ;;
        -h | --help) sed -n '2,12p' "$0"; exit 0 ;;
        *) echo "unknown argument '$a' (see --help)" >&2; exit 2 ;;
    esac
done

cargo build --release -q
M=./target/release/mstz
OUT=runs/paper-$mode
FIG=docs/validation
mkdir -p "$OUT" "$FIG"
say() { echo "[reproduce-paper $(date +%H:%M:%S)] $*" >&2; }

# run NAME SCENE [--set ...]: one run, skipped when completed earlier, resumed when a
# checkpoint is there.
run() {
    local name=$1 scene=$2
    shift 2
    local dir=$OUT/$name
    if [ -f "$dir/summary.json" ] && [ "$("$M" analyse summary "$dir" --get status 2>/dev/null)" = completed ]; then
        say "$name: completed earlier, kept"
        return
    fi
    if [ -f "$dir/checkpoint.mstzckpt" ]; then
        say "$name: resuming from its checkpoint"
        "$M" run --resume "$dir"
    else
        say "$name: running $scene $*"
        "$M" run "configs/$scene" --out "$dir" "$@"
    fi
}

wants() { [ "$only" = all ] || [ "$only" = "$1" ]; }

if [ "$mode" = quick ]; then
    CUBE=(--set 'mesh.divisions=[2,2,2]')
    I_PROGRAM='loading.program=[{strain=0.06},{stress_mpa=0.0},{strain=-0.06},{stress_mpa=0.0}]'
    I_RATES=(2e8 1e9)
    FIG5_PROGRAM='loading.program=[{strain=0.08},{stress_mpa=0.0}]'
    BIG_DIVISIONS='mesh.divisions=[2,2,2]'
    II_PROGRAM='loading.program=[{strain=0.10},{stress_mpa=0.0}]'
    II_RATES=(1e9 3e8)
    III=(--set 'loading.repeat=2' --set 'loading.program=[{strain=0.06},{strain=-0.06}]')
    IIIS=(--set 'loading.repeat=2' --set 'loading.program=[{strain=0.08},{strain=-0.08}]')
    IV_RUNS=(bar-720)
    IV_SETS=(--set mesh.nx=20 --set mesh.nz=6 --set 'loading.program=[{strain=0.04}]'
        --set 'output.maps_at=[0.02,0.03,0.04]' --set 'output.fields_at=[0.04]'
        --set cache.enabled=true --set cache.tolerance=0.02 --set cache.trust_radius=4e-3
        --set cache.max_radius=1.6e-2 --set cache.marker_radius=2e-3)
else
    CUBE=()
    I_PROGRAM=''
    I_RATES=(2e8 1e9)
    FIG5_PROGRAM='loading.program=[{strain=0.10},{stress_mpa=0.0}]'
    BIG_DIVISIONS='mesh.divisions=[4,4,3]'
    II_PROGRAM=''
    II_RATES=(1e9 3e8 1e8)
    III=()
    IIIS=()
    IV_RUNS=(coarse fine)
    # the settings of the Gmsh-bar runs (docs/cache.md): tolerance 0.04, starts extrapolated
    # along the path, the instability look-ahead at 0.75 of the extrapolated distance with its
    # one-evaluation estimate, and the laxer refactorisation threshold
    IV_SETS=(--set relaxation.guess=extrapolate --set cache.enabled=true --set cache.tolerance=0.04
        --set cache.trust_radius=8e-3 --set cache.max_radius=3.2e-2 --set cache.marker_radius=2e-3
        --set cache.lookahead=0.75 --set cache.lookahead_evaluations=1
        --set cache.lookahead_spacing=4e-3 --set relaxation.refactor_contraction=0.95)
fi
# the cache tolerance of example IV, for the text
IV_TOL=$(printf '%s\n' "${IV_SETS[@]}" | sed -n 's/^cache.tolerance=//p')
sets() { [ -n "$1" ] && printf -- '--set\n%s\n' "$1"; return 0; }

if wants I; then
    for r in "${I_RATES[@]}"; do
        mapfile -t extra < <(sets "$I_PROGRAM")
        run "I-uniaxial-rate-$r" cube-uniaxial.toml "${CUBE[@]}" --set "loading.rate=$r" "${extra[@]}"
    done
    # Fig. 5: one cell with random orientations, library cells, and a 1000x larger cube.
    run I-fig5-one-cell cube-uniaxial.toml "${CUBE[@]}" --set cells.assignment=\"single\" --set "$FIG5_PROGRAM"
    run I-fig5-library cube-uniaxial.toml "${CUBE[@]}" --set "$FIG5_PROGRAM"
    # The paper's (C): 1000x larger at a 1000x lower rate, so the grips move at the same speed.
    run I-fig5-100um cube-uniaxial.toml --set 'mesh.size=[1e-4,1e-4,1e-4]' --set "$BIG_DIVISIONS" \
        --set "$FIG5_PROGRAM" --set loading.rate=2e5 --set loading.ramp_seconds=2e-7
fi
if wants II; then
    for r in "${II_RATES[@]}"; do
        mapfile -t extra < <(sets "$II_PROGRAM")
        run "II-shear-rate-$r" cube-shear.toml "${CUBE[@]}" --set "loading.rate=$r" "${extra[@]}"
    done
    run II-clusters cube-shear-clusters.toml
fi
if wants III; then
    run III-cyclic-uniaxial cube-cyclic.toml "${CUBE[@]}" "${III[@]}"
    run III-cyclic-shear cube-cyclic-shear.toml "${CUBE[@]}" "${IIIS[@]}"
fi
if wants IV; then
    for b in "${IV_RUNS[@]}"; do
        case $b in
            bar-720) run IV-bar-720 notched-bar-generated.toml "${IV_SETS[@]}" ;;
            *) run "IV-$b" "notched-bar-$b.toml" "${IV_SETS[@]}" ;;
        esac
    done
fi

# ---- docs/validation.md from whatever runs exist ----
say "writing docs/validation.md"
# A run's folder: this mode's; in full mode the quick mode's where the full run is missing
# (its label then says "quick").
run_dir() {
    if [ -f "$OUT/$1/summary.json" ]; then
        echo "$OUT/$1"
    elif [ "$mode" = full ] && [ -f "runs/paper-quick/$1/summary.json" ]; then
        echo "runs/paper-quick/$1"
    fi
}
have() { [ -n "$(run_dir "$1")" ]; }
label() { if [ "$(run_dir "$1")" = "$OUT/$1" ]; then echo "$1"; else echo "$1 (quick mode)"; fi; }
table() { "$M" analyse curve "$(run_dir "$1")"; }
field() { "$M" analyse summary "$(run_dir "$1")" --get "$2"; }
curves() { # out title [--shear] runs...
    local out=$1 title=$2
    shift 2
    local flag=()
    if [ "${1:-}" = --shear ]; then flag=(--shear); shift; fi
    local dirs=() labels=()
    for r in "$@"; do
        if have "$r"; then dirs+=("$(run_dir "$r")"); labels+=("$(label "$r")"); fi
    done
    [ ${#dirs[@]} -gt 0 ] || return 0
    "$M" analyse curves "${dirs[@]}" --out "$FIG/$out" --title "$title" "${flag[@]}" \
        --labels "$(IFS=,; echo "${labels[*]}")" >/dev/null
    echo "![$title](validation/$out)"
}
# The headline table: the bar runs of example IV; the accuracy of the same cache settings
# against an exact run of the 720-element bar (`mstz ablate configs/ablation-notched-bar.toml`)
# and, where one was made, against an exact run of the coarse Gmsh bar.
headline() {
    local runs=()
    for b in "${IV_RUNS[@]}"; do if have "IV-$b"; then runs+=("$(run_dir "IV-$b")"); fi; done
    [ ${#runs[@]} -gt 0 ] || return 0
    echo "## Headline: the notched bar to 10 % with the cache ($(nproc) cores)"
    echo
    # First the table (MESH empty), then each mesh's comparison with its exact run, figure and
    # bands after it.
    local mesh ex
    for mesh in "" coarse fine; do
    MESH=$mesh EXACT_DIR=$OUT python3 - "$IV_TOL" runs/ablation-notched-bar/ablation.csv "${runs[@]}" <<'PY'
import csv, json, os, sys
tol, ablation, runs = sys.argv[1], sys.argv[2], sys.argv[3:]
only = os.environ.get("MESH", "")
if not only:
    print("| run | elements | atoms | steps | wall | exact relaxations | answers | fewer exact | hit rate | peak stress | final strain |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in runs:
        s = json.load(open(os.path.join(r, "summary.json")))
        c = s.get("cache") or {}
        answers = s["exact_relaxations"] + s["cached_answers"]
        fewer = answers / max(s["exact_relaxations"], 1)
        print(f"| {os.path.basename(r)} | {s['elements']:,} | {s['atoms_total']:,} | {s['steps']:,} "
              f"| {s['wall_seconds']:,.0f} s ({s['wall_seconds'] / 60:.1f} min) | {s['exact_relaxations']:,} "
              f"| {answers:,} | {fewer:.1f}x | {100 * c.get('hit_rate', 0):.1f} % "
              f"| {s['peak_nominal_stress_mpa']:.1f} MPa | {s['final_nominal_strain']:.3f} |")
    print()
    rows = list(csv.DictReader(open(ablation))) if os.path.exists(ablation) else []
    ref = next((r for r in rows if r["role"] == "reference"), None)
    match = next((r for r in rows if r["variant"] == f"cache-tol-{tol}"), None)
    # The floor columns carry the largest error of the ablation's noise-floor runs.
    floor = match if match and match.get("noise_floor", "NaN") != "NaN" else None
    if ref and match:
        print(f"Curve error of the same cache settings against an exact run, measured on the 720-element "
              f"bar to 10 % (`{ablation}`, docs/ablation/notched-bar.md): "
              + (f"{100 * float(match['curve_error_to_peak']):.1f} % up to the exact run's peak stress"
                 + (f" (noise floor {100 * float(floor['noise_floor_to_peak']):.2f} %), " if floor and floor.get('noise_floor_to_peak') else ", ")
                 if match.get("curve_error_to_peak") else "")
              + f"{100 * float(match['curve_error']):.1f} % over the whole run"
              + (f" (noise floor {100 * float(floor['noise_floor']):.1f} %)" if floor else "")
              + f"; {float(match['speedup']):.2f}x less wall time and {float(match['exact_reduction']):.1f}x "
              f"fewer exact relaxations than the exact run ({float(ref['wall_seconds']):,.0f} s).")
    else:
        print(f"No ablation with a `cache-tol-{tol}` variant in `{ablation}` here: the last one is "
              "docs/ablation/notched-bar.md (`mstz ablate configs/ablation-notched-bar.toml` makes it anew).")
    print()
# An exact run of a Gmsh bar, if one was made (about 75 minutes for the coarse one here, about
# 8 hours for the fine one: not run by this script). Same scene and loading as the cached run,
# cache off:
# mstz run configs/notched-bar-coarse.toml --out <OUT>/IV-coarse-exact
# (a shorter reference keeps the loading program and stops with --set time.max_steps=N, or is
# a run stopped on the way, whose checkpoint `mstz run --resume` continues: a shorter program
# is another experiment). Its band maps are compared with the cached run's.
series = lambda path: {int(r["step"]): (float(r["nominal_strain"]), float(r["nominal_stress_mpa"]))
                       for r in csv.DictReader(open(path))}
for mesh in [only] if only else []:
    exact = os.path.join(os.environ.get("EXACT_DIR", ""), f"IV-{mesh}-exact")
    cached = next((r for r in runs if os.path.basename(r) == f"IV-{mesh}"), None)
    if not cached:
        continue
    if not os.path.exists(os.path.join(exact, "stress_strain.csv")):
        hours = "about 75 minutes" if mesh == "coarse" else "about 8 hours"
        print(f"The exact run of the {mesh} Gmsh bar has not been made ({hours} on this machine).")
        print()
        continue
    e, c = series(os.path.join(exact, "stress_strain.csv")), series(os.path.join(cached, "stress_strain.csv"))
    common = sorted(k for k in e if k in c)
    peak = max(common, key=lambda k: e[k][1])
    top = max(abs(e[k][1]) for k in common)
    sp = os.path.join(exact, "summary.json")
    se = json.load(open(sp)) if os.path.exists(sp) else {"status": "running"}
    sc = json.load(open(os.path.join(cached, "summary.json")))
    last = common[-1]
    whole = se["status"] == "completed" and last == max(c)
    print(f"### The {mesh} Gmsh bar: cached against exact (`{exact}`)")
    print()
    print("Same scene, same loading; the exact run relaxes every quadrature point at every step. "
          "Curve error: max |Δσ| over the recorded steps both runs share, divided by the exact "
          f"run's largest |σ| ({top:.1f} MPa). The exact run is made separately, not by this script, "
          "so the wall-time ratio compares runs made at different times and is not a paired "
          "measurement (docs/benchmarks.md).")
    print()
    print("| | exact | cached | exact / cached |")
    print("|---|---|---|---|")
    def row(name, key, fmt=lambda v: f"{v:,.0f}"):
        a, b = se.get(key), sc.get(key)
        if a is None or b is None:
            return
        ratio = f"{a / b:.1f}x" if whole and b else "–"
        print(f"| {name} | {fmt(a)} | {fmt(b)} | {ratio} |")
    row("steps", "steps")
    row("wall time (s)", "wall_seconds")
    row("exact relaxations", "exact_relaxations")
    row("force evaluations", "force_evaluations")
    row("Hessian factorisations", "factorisations")
    row("plastic events", "plastic_events")
    print(f"| peak nominal stress | {e[peak][1]:.1f} MPa at {100 * e[peak][0]:.2f} % | "
          f"{max(v[1] for v in c.values()):.1f} MPa at "
          f"{100 * max(c.values(), key=lambda v: v[1])[0]:.2f} % | – |")
    print()
    if not whole:
        print(f"The exact run stopped at {100 * e[last][0]:.2f} % strain (step {last:,}; "
              f"{se['status']}), before the cached run's end: no whole-run ratios, and its "
              "largest stress so far stands in for the peak.")
        print()
    # The curve error of run `o` against the exact run, up to each mark and over the run.
    def errors(o, common):
        cells = []
        for m in [0.01, 0.025, None, 0.06, 0.08]:
            upto = e[peak][0] if m is None else m
            ks = [k for k in common if e[k][0] <= upto + 1e-12]
            if ks and upto < e[common[-1]][0]:
                label = "the exact peak" if m is None else f"{100 * m:g} %"
                err = 100 * max(abs(o[k][1] - e[k][1]) for k in ks) / top
                cells.append(f"{err:.2f} % up to {label} ({100 * e[ks[-1]][0]:.2f} %)")
        err = 100 * max(abs(o[k][1] - e[k][1]) for k in common) / top
        cells.append(f"{err:.2f} % over all {len(common):,} shared steps (to {100 * e[common[-1]][0]:.2f} %)")
        return "; ".join(cells)
    print("Curve error: " + errors(c, common) + ".")
    print()
    # The noise floor: a second exact run that differs only in the relaxations' starting guess
    # (extrapolated along the path, as the cached run's), if one was made:
    # mstz run configs/notched-bar-coarse.toml --set relaxation.guess=extrapolate --out <OUT>/IV-coarse-exact-extrapolated
    floor = exact + "-extrapolated"
    if os.path.exists(os.path.join(floor, "stress_strain.csv")):
        f = series(os.path.join(floor, "stress_strain.csv"))
        shared = sorted(k for k in e if k in f)
        sf = json.load(open(os.path.join(floor, "summary.json"))) if os.path.exists(
            os.path.join(floor, "summary.json")) else {}
        print(f"Noise floor (`{floor}`: exact, relaxations started from the extrapolated guess "
              f"instead of the affine one; {sf.get('status', 'unfinished')}, "
              f"{sf.get('wall_seconds', 0):,.0f} s, {sf.get('plastic_events', 0):,} plastic events, "
              f"peak {max(v[1] for v in f.values()):.1f} MPa): " + errors(f, shared) + ".")
        print()
PY
        [ -n "$mesh" ] || continue
        ex=$OUT/IV-$mesh-exact
        have "IV-$mesh" && [ -f "$ex/stress_strain.csv" ] || continue
        local more=() labels="cached (tol $IV_TOL),exact"
        if [ -f "$ex-extrapolated/stress_strain.csv" ]; then
            more=("$ex-extrapolated")
            labels="$labels,exact (extrapolated guess: noise floor)"
        fi
        "$M" analyse curves "$(run_dir "IV-$mesh")" "$ex" "${more[@]}" --out "$FIG/fig10-$mesh-exact-vs-cached.png" \
            --title "$mesh Gmsh bar: cached against exact" --labels "$labels" >/dev/null
        echo "![$mesh Gmsh bar: cached against exact](validation/fig10-$mesh-exact-vs-cached.png)"
        echo
        if ls "$ex"/maps/*.csv >/dev/null 2>&1; then
            echo "Bands of the exact run (same analysis as the cached run's in example IV):"
            echo
            "$M" analyse bands "$ex"
            echo
        fi
    done
}
{
    echo "# Validation: the paper's four examples"
    echo
    flag=""
    [ "$mode" = quick ] && flag=" --quick"
    echo "Generated by \`scripts/reproduce-paper.sh$flag\` on $(date -u +%Y-%m-%d) ($(nproc) cores); runs in \`$OUT/\`."
    echo "Mode: **$mode**. Units: nominal stress in MPa (σ = 3.385 Å, ε = 2.4503 kJ/mol, stress unit 104.9 MPa)."
    if [ "$mode" = full ]; then
        echo "Where a full-mode run is missing, the quick-mode run of the same name is shown, labelled *(quick mode)*."
    fi
    echo
    cat <<'TEXT'
How to read this page: every number below is measured by `mstz analyse` from the run folders
(modulus: secant between 10 % and 40 % of a load leg's peak; yield: 0.2 % offset from that
line; residual strain: strain where an unload leg reaches zero stress). Where we differ from
the paper, the reason is given under each example.

## Example I — uniaxial load–unload (paper Figs. 4, 5)

Paper: 100 nm cube, 100 elements, one RS-cell per element, loops unloaded at ±0.04 … 0.2 at
2e8 and 2e7 /s (Fig. 4); yield stress lower at the lower rate, residual strain larger at the
*higher* rate; tension and compression not symmetric. Fig. 5: one cell with random
orientations, 100 library cells, and a 100 µm cube (288 elements) at a 1000× lower rate give
similar curves.

Ours: the cube is 6 tetrahedra per box cell (108 for the shipped scene, 48 in quick mode). The
second rate is 1e9 /s instead of 2e7 /s: our relaxations are converged to 1e-8, so there is no
thermal activation and the rate enters only through inertia and wave transit; a 10× slower
rate is 10× more steps, beyond this machine's budget for the whole script. The 100 µm cube
runs at 2e5 /s so its grips move at the same 20 m/s as the 100 nm cube at 2e8 /s.
TEXT
    echo
    curves fig4-uniaxial.png "uniaxial load-unload, two strain rates" $(for r in "${I_RATES[@]}"; do echo "I-uniaxial-rate-$r"; done)
    echo
    for r in "${I_RATES[@]}"; do
        if have "I-uniaxial-rate-$r"; then
            echo "$(label "I-uniaxial-rate-$r"), rate $r /s ($(field "I-uniaxial-rate-$r" elements) elements, $(field "I-uniaxial-rate-$r" steps) steps, $(field "I-uniaxial-rate-$r" wall_seconds | cut -c1-6) s):"
            echo
            table "I-uniaxial-rate-$r"
            echo
        fi
    done
    curves fig5-comparison.png "Fig. 5: one cell vs library cells vs 100 um cube" I-fig5-one-cell I-fig5-library I-fig5-100um
    echo
    for r in I-fig5-one-cell I-fig5-library I-fig5-100um; do
        if have "$r"; then echo "$(label "$r"):"; echo; table "$r"; echo; fi
    done
    cat <<'TEXT'
## Example II — simple shear at several rates (paper Figs. 6, 7, 8)

Paper: shear loops at 1e8, 1e7, 1e6 /s; yield stress lower at lower rates, residual strain
larger at lower rates; clusters rearrange (Fig. 7); per-atom F13 spreads with strain (Fig. 8).

Ours: rates 1e9, 3e8 (and 1e8 in full mode); for the reason above (converged relaxation, no
thermal activation) the rate can enter only through inertia: compare the first loop's peak
and residual strain between the rates. At 1e9 /s the 100 nm cube reaches 10 % strain in 0.1 ns,
about the time a shear wave takes to cross it, so its loops are dynamic. The 0.2 % yield stress follows the
secant modulus of the leg, which the start-up of the faster loadings stiffens, so it is no
measure of a rate trend here. The F13 distributions and cluster images come from
`configs/cube-shear-clusters.toml`.
TEXT
    echo
    curves fig6-shear.png "simple shear load-unload" --shear $(for r in "${II_RATES[@]}"; do echo "II-shear-rate-$r"; done)
    echo
    for r in "${II_RATES[@]}"; do
        if have "II-shear-rate-$r"; then echo "$(label "II-shear-rate-$r"), rate $r /s:"; echo; table "II-shear-rate-$r"; echo; fi
    done
    if have II-clusters; then
        cp "$(run_dir II-clusters)/clusters/img/f13_all_cells.png" "$FIG/fig8-f13.png"
        echo "Per-atom F13 of the followed cells (paper Fig. 8); the full cluster report is"
        echo "\`$(run_dir II-clusters)/clusters/index.html\`:"
        echo
        echo "![per-atom F13](validation/fig8-f13.png)"
        echo
    fi
    cat <<'TEXT'
## Example III — cyclic loading (paper Fig. 9)

Paper: three cycles of uniaxial (±) and shear loading; loops become "curly" after the second
cycle; both tension and compression yield stresses fall from cycle to cycle (a shrinking yield
surface rather than a metal's Bauschinger effect). The tables list the 0.2 % yield stress of
every load leg, so the change per cycle can be read off (alternate legs are tension and
compression).
TEXT
    echo
    curves fig9-cyclic-uniaxial.png "cyclic uniaxial" III-cyclic-uniaxial
    echo
    curves fig9-cyclic-shear.png "cyclic simple shear" --shear III-cyclic-shear
    echo
    for r in III-cyclic-uniaxial III-cyclic-shear; do
        if have "$r"; then echo "$(label "$r") (yield per load leg):"; echo; table "$r"; echo; fi
    done
    cat <<'TEXT'
## Example IV — shear bands in the notched bar (paper Fig. 10)

Paper: 3 mm × 0.1 mm × 1 mm single-notched bar, 3,396 and 9,344 elements, ends pulled at
30 m/s (2e5 /s), time step 0.1 ns; a V-shaped band grows from the notch to the top side by
8 % strain; the fine mesh gives a narrower band. We use half the stable explicit step (4.5 ns on
the coarse mesh, 1.9 ns on the fine one: 45× and 19× the paper's 0.1 ns) and the history-aware
cache. Band geometry: elements above the 90th percentile of the equivalent shear strain, split
at the notch, a line fitted to each side; widths (the full width of a uniform band with the
same spread across the fitted line) in mean element sizes of that mesh and in µm. Quick mode
uses the 720-element structured bar to 4 %.

Where we differ: the paper shows the band growing up to 8 %; our bars also carry it on. Once
the ligament above the notch has sheared through (past about 6 % strain) the two arms spring
back elastically while the grips keep moving at 30 m/s, so the nominal stress swings negative
and rings: that part of the curve is wave dynamics of a failed bar, not a constitutive
response, and after it the band maps at 10 % measure a broken ligament (the angle drops).
Comparisons between meshes are therefore made at 4 % and 8 %.
TEXT
    echo
    echo "Cache tolerance in these runs: $IV_TOL (reduced stress units; docs/cache.md); all their settings: \`${IV_SETS[*]}\`."
    echo
    curves fig10-bar-curves.png "notched bar: nominal stress-strain" $(for b in "${IV_RUNS[@]}"; do echo "IV-$b"; done)
    echo
    for b in "${IV_RUNS[@]}"; do
        r=IV-$b
        if have "$r"; then
            echo "$r: $(field "$r" elements) elements, $(field "$r" steps) steps, $(field "$r" wall_seconds | cut -c1-7) s wall, $(field "$r" exact_relaxations) exact relaxations, $(field "$r" cached_answers) cached answers."
            echo
            "$M" analyse bands "$(run_dir "$r")" | tee "$FIG/.bands-$b.md.tmp"
            echo
            rm -f "$FIG/${r}-"*.png # maps of an earlier run of this name (other step numbers)
            for png in "$(run_dir "$r")"/maps/*.png; do
                [ -f "$png" ] || continue
                cp "$png" "$FIG/${r}-$(basename "$png")"
                echo "![map](validation/${r}-$(basename "$png"))"
            done
            echo
        fi
    done
    # The angle between the two bands, compared across meshes at each map's strain.
    python3 - "$FIG" "${IV_RUNS[@]}" <<'PY'
import glob, os, re, sys
fig, meshes = sys.argv[1], sys.argv[2:]
angles, widths = {}, {}
for m in meshes:
    path = os.path.join(fig, f".bands-{m}.md.tmp")
    if not os.path.exists(path):
        continue
    for line in open(path):
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        hit = re.search(r"_(\d\.\d+)_step", cells[0]) if cells else None
        if hit and len(cells) >= 3:
            angles.setdefault(hit.group(1), {})[m] = cells[2]
        if hit and len(cells) >= 5:
            widths.setdefault(hit.group(1), {})[m] = cells[4]
    os.remove(path)
def by_mesh(title, table):
    """One row per map strain, one column per mesh; only when two meshes have values."""
    if len([m for m in meshes if any(m in row for row in table.values())]) < 2:
        return
    print(f"{title} by mesh, at each map's nominal strain:")
    print()
    print("| strain | " + " | ".join(meshes) + " |")
    print("|---" * (len(meshes) + 1) + "|")
    for strain in sorted(table):
        print(f"| {strain} | " + " | ".join(table[strain].get(m, "–") for m in meshes) + " |")
    print()
by_mesh("Angle between the two bands (°)", angles)
by_mesh("Band widths (µm, left and right band)", widths)
PY
    headline
    # What the script's runs cost: the wall time of each (from its summary.json), per example
    # and in all, so a full regeneration can be planned.
    names=()
    for r in "${I_RATES[@]}"; do names+=("I:I-uniaxial-rate-$r"); done
    for r in I-fig5-one-cell I-fig5-library I-fig5-100um; do names+=("I:$r"); done
    for r in "${II_RATES[@]}"; do names+=("II:II-shear-rate-$r"); done
    names+=(II:II-clusters III:III-cyclic-uniaxial III:III-cyclic-shear)
    for b in "${IV_RUNS[@]}"; do names+=("IV:IV-$b"); done
    python3 - "$OUT" "${names[@]}" <<'PY'
import json, os, sys
out, names = sys.argv[1], sys.argv[2:]
rows, total, missing = [], {}, []
for item in names:
    ex, name = item.split(":", 1)
    path = os.path.join(out, name, "summary.json")
    s = json.load(open(path)) if os.path.exists(path) else None
    if s is None or s.get("status") != "completed":
        missing.append(name)
        continue
    rows.append((ex, name, s))
    total[ex] = total.get(ex, 0.0) + s["wall_seconds"]
print(f"## Run times of this page (`{out}`)")
print()
print("Wall time of each completed run of this mode, from its `summary.json` (a run kept from an "
      "earlier invocation of the script keeps the time it took then).")
print()
print("| example | run | elements | steps | relaxations: exact / served | wall |")
print("|---|---|---|---|---|---|")
for ex, name, s in rows:
    print(f"| {ex} | {name} | {s['elements']:,} | {s['steps']:,} | {s['exact_relaxations']:,} / "
          f"{s.get('cached_answers', 0):,} | {s['wall_seconds'] / 60:.1f} min |")
print()
parts = ", ".join(f"{ex}: {t / 60:.0f} min" for ex, t in total.items())
print(f"In all {sum(total.values()) / 3600:.2f} h ({parts})"
      + (f"; not run in this mode yet: {', '.join(missing)}." if missing else "."))
print()
PY
} > docs/validation.md.tmp
# One example alone: splice its sections into the existing page and keep the others as they
# were (the header says so), so a rerun of one example never drops the rest.
if [ "$only" != all ] && [ -f docs/validation.md ]; then
    python3 - "$only" docs/validation.md docs/validation.md.tmp "$(date -u +%Y-%m-%d)" <<'PY'
import re, sys
only, old_path, new_path, today = sys.argv[1:]
def split(text):
    parts = re.split(r"(?m)^(?=## )", text)
    return parts[0], parts[1:]
def mine(section):
    title = section.split("\n", 1)[0]
    m = re.match(r"## Example (I|II|III|IV) ", title)
    return bool(m and m.group(1) == only) or (only == "IV" and title.startswith("## Headline"))
old_head, old = split(open(old_path).read())
new_head, new = split(open(new_path).read())
# The run-time table is rebuilt from all runs each time and always goes last.
times = lambda s: s.startswith("## Run times")
ours = [s for s in new if mine(s) and not times(s)]
tail = [s for s in new if times(s)]
old = [s for s in old if not times(s)]
note = (f"Only example {only} was rerun on {today}; the other sections are kept from the "
        "page's previous version.")
head = re.sub(r"(?m)^(Generated by .*)$", lambda m: m.group(1) + "\n" + note, new_head, count=1)
out, placed = [head], False
for s in old:
    if not mine(s):
        out.append(s)
    elif not placed:
        out.extend(ours)
        placed = True
if not placed:
    out.extend(ours)
out.extend(tail)
open(new_path, "w").write("".join(out))
PY
fi
mv docs/validation.md.tmp docs/validation.md
say "done: docs/validation.md ($only, $mode mode: this invocation took $((SECONDS / 3600)) h $((SECONDS % 3600 / 60)) min)"
