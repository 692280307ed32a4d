"""The §5.2 wave's activation map: the time each node of the circular and the longitudinal
layer first depolarised, on the open surface, with matplotlib.

    python3 activation_map.py            # the `waves` scenario (96 × 96, §5.2 setting), 1.0 s
    GASTROSIM_EXAMPLE_QUICK=1 python3 activation_map.py   # 32 × 32, 0.2 s (a test)
"""

import os

import numpy as np

import gastrosim

quick = os.environ.get("GASTROSIM_EXAMPLE_QUICK") == "1"
s = gastrosim.Scenario.builtin("waves")
s.set("time.t_end_s", 0.2 if quick else 1.0)
if quick:
    s.set("grid.around", 32).set("grid.along", 32)
sim = gastrosim.Simulation(s, progress=not quick)
print(sim.run(), f"t = {sim.time:.3f} s")
f = sim.fields()
c = sim.coordinates()
for layer in ("c", "l"):
    act = f[f"act_{layer}"]  # s, NaN where never activated
    print(f"act_{layer}: activated {np.isfinite(act).mean():.1%} of the nodes, "
          f"latest at {np.nanmax(act) if np.isfinite(act).any() else float('nan'):.3f} {sim.units[f'act_{layer}']}")
assert np.isfinite(f["act_c"]).any(), "the circular layer activated"

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 4.5), sharey=True)
    extent = [c["angle_deg"][0], 360.0, c["along_cm"][-1], c["along_cm"][0]]
    for ax, layer, title in zip(axes, "cl", ("circular layer", "longitudinal layer")):
        im = ax.imshow(f[f"act_{layer}"], aspect="auto", extent=extent, cmap="viridis")
        ax.set_title(f"activation time, {title}")
        ax.set_xlabel("angle from the greater curvature (deg)")
        fig.colorbar(im, ax=ax, label="t (s)")
    axes[0].set_ylabel("distance along the centreline from the cardia (cm)")
    fig.tight_layout()
    fig.savefig("activation_map.png", dpi=120)
    print("wrote activation_map.png")
except ImportError:
    print("(matplotlib is not installed: no figure)")
