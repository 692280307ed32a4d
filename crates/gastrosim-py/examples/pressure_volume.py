"""The pressure–volume curve of the inflated stomach (paper §5.1): one relaxation to static
equilibrium per pressure, with the volume, the largest forces and the wrinkled area.

    python3 pressure_volume.py            # 64 × 64 grid, 8 pressures, a figure pv.png
    GASTROSIM_EXAMPLE_QUICK=1 python3 pressure_volume.py   # 24 × 24, 4 pressures (a test)
"""

import os

import numpy as np

import gastrosim

quick = os.environ.get("GASTROSIM_EXAMPLE_QUICK") == "1"
n = 24 if quick else 64
pressures_kPa = np.linspace(0.01, 0.08, 4 if quick else 8)

rows = []
for p in pressures_kPa:
    s = gastrosim.Scenario.builtin("inflation")
    s.set("grid.around", n).set("grid.along", n).set("pressure.p_kPa", float(p))
    s.set("time.tolerance", 1e-4)
    sim = gastrosim.Simulation(s)
    status = sim.run()
    if status != "complete":
        raise SystemExit(f"p = {p:.3f} kPa: {status}: {sim.reason}")
    v = sim.scalars()
    f = sim.fields()
    rows.append((p, v["volume_mL"], f["T_c"].max(), f["T_l"].max(), v["wrinkled_fraction"]))
    print(f"p = {p:.3f} kPa  V = {v['volume_mL']:8.2f} mL  max T_c = {f['T_c'].max():6.2f} mN/cm  "
          f"max T_l = {f['T_l'].max():6.2f} mN/cm  wrinkled {100 * v['wrinkled_fraction']:.1f} %")

v0 = sim.scalars()["reference_volume_mL"]
volumes = np.array([r[1] for r in rows])
assert np.all(np.diff(volumes) > 0), "the volume grows with the pressure"
assert volumes[0] > v0, "the inflated stomach is larger than its reference"

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot([0.0, *pressures_kPa], [v0, *volumes], "o-")
    ax.set_xlabel("lumen pressure p (kPa)")
    ax.set_ylabel("enclosed volume V (mL)")
    ax.set_title(f"Pressure–volume curve of the stomach ({n} × {n} grid)")
    fig.tight_layout()
    fig.savefig("pv.png", dpi=120)
    print("wrote pv.png")
except ImportError:
    print("(matplotlib is not installed: no figure)")
