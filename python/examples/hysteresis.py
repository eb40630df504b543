"""Redraw a run's stress–strain loop and a map of one field from its folder.

    python hysteresis.py [RUN_DIR] [OUT.png]

RUN_DIR defaults to runs/default (what `mstz` with no command writes). The left panel is the
nominal stress against the nominal strain, coloured by loading leg; the right one shows the
equivalent shear strain of every element at the recorded field frame of the largest strain,
at the elements' centroids projected on the x–z plane.
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import mstz

run_dir = sys.argv[1] if len(sys.argv) > 1 else "runs/default"
out = sys.argv[2] if len(sys.argv) > 2 else "hysteresis.png"

run = mstz.read_run(run_dir)
ss = run["stress_strain"]
fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.5))
for leg in np.unique(ss["leg"]):
    on = ss["leg"] == leg
    left.plot(100 * ss["nominal_strain"][on], ss["nominal_stress_mpa"][on], label=f"leg {int(leg)}")
left.set_xlabel("nominal strain (%)")
left.set_ylabel("nominal stress (MPa)")
left.set_title(run["summary"]["title"], fontsize=9)
left.legend(fontsize=8)

fields = run["fields"]
if fields is not None:
    frame = int(np.nanargmax(np.abs(fields["nominal_strain"])))
    centroids = fields["points"][fields["tets"]].mean(axis=1)
    value = fields["cell_data"]["equivalent_shear_strain"][frame]
    dots = right.scatter(1e9 * centroids[:, 0], 1e9 * centroids[:, 2], c=value, cmap="viridis", s=40)
    fig.colorbar(dots, ax=right, label="equivalent shear strain")
    right.set_xlabel("x (nm)")
    right.set_ylabel("z (nm)")
    strain = fields["nominal_strain"][frame]
    right.set_title(f"step {fields['step'][frame]}, nominal strain {100 * strain:.2f} %", fontsize=9)
    right.set_aspect("equal")
else:
    right.text(0.5, 0.5, "this run recorded no fields", ha="center", transform=right.transAxes)
fig.tight_layout()
fig.savefig(out, dpi=120)
print(f"wrote {out}")
