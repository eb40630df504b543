"""An AQS shear curve of one library cell, with its plastic events marked.

    python aqs_curve.py [LIBRARY] [CELL] [OUT.png]

LIBRARY defaults to cache/library.mstzlib (what `mstz` with no command builds).
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import mstz

library = sys.argv[1] if len(sys.argv) > 1 else "cache/library.mstzlib"
k = int(sys.argv[2]) if len(sys.argv) > 2 else 0
out = sys.argv[3] if len(sys.argv) > 3 else "aqs_curve.png"

cell = mstz.Library.load(library).cell(k)
G = cell.tangent()[0, 2, 0, 2]  # dP_xz/dF_xz at rest: the relaxed shear modulus


def progress(done, total, strain):
    if done % 25 == 0 or done == total:
        print(f"AQS step {done}/{total}, strain {strain:.3f}", file=sys.stderr)


curve = mstz.aqs(cell, path="shear-xz", max=0.15, step=1e-3, progress=progress)

gamma, s = curve["strain"], curve["sxz"]
events = curve["plastic_event"]
fig, ax = plt.subplots(figsize=(6, 4.5))
ax.plot(gamma, s, lw=1, label="AQS, relaxed at every step")
ax.plot(gamma[events], s[events], "rv", ms=4, label=f"{events.sum()} plastic events")
ax.plot(gamma[gamma < 0.03], G * gamma[gamma < 0.03], "k--", lw=0.8, label=f"relaxed tangent G = {G:.2f}")
ax.set_xlabel("shear strain γ")
ax.set_ylabel("σxz (reduced units)")
ax.set_title(f"{len(cell)} atoms, {cell.mixture['name']} {cell.cutoff}, cell {k}", fontsize=9)
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(out, dpi=120)
print(f"wrote {out}: peak σxz {s.max():.3f}, {events.sum()} events in {len(gamma)} steps")
