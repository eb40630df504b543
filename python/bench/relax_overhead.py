"""The cost of a relaxation called from Python against the same relaxation in Rust.

    python relax_overhead.py MSTZ_BIN LIBRARY [REPEATS]

For each case (library cell, deformation, minimiser) it alternates, REPEATS times: the
relaxation's own time reported by `mstz point --relax --json` (`relax_seconds`: the Rust
call alone, process start-up and file reading left out) and the wall time of the whole
Python call `cell.relax(F)` (argument conversion, workspace, relaxation, final evaluation
and the numpy results). Prints the medians and their ratio per case and overall.
"""

import json
import statistics
import subprocess
import sys
import time

import numpy as np

import mstz

mstz_bin, library = sys.argv[1], sys.argv[2]
repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 5
lib = mstz.Library.load(library)


def shear(g):
    F = np.eye(3)
    F[0, 2] = g
    return F


CASES = [(0, shear(0.03), "newton"), (1, shear(0.08), "newton"), (2, np.diag([1.04, 1, 1]), "lbfgs"), (0, shear(0.05), "cg")]

print(f"mstz {mstz.__version__}, library {library} ({len(lib)} cells), {repeats} repeats, alternating")
print("| cell | F | minimiser | evaluations | Rust (ms) | Python (ms) | Python / Rust |")
print("|---|---|---|---|---|---|---|")
ratios = []
for k, F, minimiser in CASES:
    cell = lib.cell(k % len(lib))
    rust, py = [], []
    for _ in range(repeats):
        deform = ",".join(repr(float(x)) for x in F.reshape(9))
        out = subprocess.run([mstz_bin, "point", "--cell", f"library:{k % len(lib)}", "--library", library,
                              "--deform", deform, "--relax", "--minimiser", minimiser, "--json"],
                             capture_output=True, text=True, check=True)
        ref = json.loads(out.stdout)
        rust.append(ref["relax_seconds"])
        t0 = time.perf_counter()
        r = cell.relax(F, minimiser=minimiser)
        py.append(time.perf_counter() - t0)
        assert r["evaluations"] == ref["force_evals"], (r["evaluations"], ref["force_evals"])
    mr, mp = statistics.median(rust), statistics.median(py)
    ratios.append(mp / mr)
    label = "shear xz {:.2f}".format(F[0, 2]) if F[0, 2] else "uniaxial x {:.2f}".format(F[0, 0] - 1)
    print(f"| {k} | {label} | {minimiser} | {ref['force_evals']} | {1e3 * mr:.2f} | {1e3 * mp:.2f} | {mp / mr:.3f} |")
print(f"median ratio over the cases: {statistics.median(ratios):.3f} (largest {max(ratios):.3f})")
