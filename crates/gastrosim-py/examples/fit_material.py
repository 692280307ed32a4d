"""Fit two material constants (c1, c2 of paper eq 6) to the paper's §5.1 results with
scipy.optimize. At a given lumen pressure the membrane forces are set by equilibrium
(Laplace's law: T ≈ p r), nearly whatever the material, so the constants are fitted to what
they do govern, the stretches: the largest longitudinal stretch, 1.35, and the mean
circumferential stretch of the body's lesser curvature, 1.24 (docs/paper-comparison.md);
the largest circumferential force is printed beside the paper's 34.7 mN/cm. (Measured: c1
ends at its lower bound 0.5 and c2 at 12.2 mN/cm, max λ_l 1.342: with the other constants of
docs/parameters.md, c1 and c2 alone do not reach λ_l = 1.35; free c4 or c14 as well.)

    python3 fit_material.py                      # 48 × 48 grid, ≈ 3 min on 2 cores
    GASTROSIM_EXAMPLE_QUICK=1 python3 fit_material.py   # 20 × 20, a few evaluations (a test)
"""

import os

import numpy as np
from scipy.optimize import least_squares

import gastrosim

quick = os.environ.get("GASTROSIM_EXAMPLE_QUICK") == "1"
n = 20 if quick else 48
TARGET = {"max lambda_l": 1.35, "mean lambda_c, body lesser curvature": 1.24}

base = gastrosim.Scenario.builtin("inflation")
base.set("grid.around", n).set("grid.along", n).set("time.tolerance", 1e-4)
probe = gastrosim.Simulation(base)  # for the region map only (nothing is run)
coords = probe.coordinates()
names = coords["region_names"]
body_lesser = np.isin(coords["region"], [k for k, r in enumerate(names) if r.startswith("body-lesser")])
assert body_lesser.any()


def outcome(c):
    s = gastrosim.Scenario.from_dict(base.to_dict())
    s.set("material.c1", float(c[0])).set("material.c2", float(c[1]))
    sim = gastrosim.Simulation(s)
    if sim.run() != "complete":
        raise RuntimeError(sim.reason)
    f = sim.fields()
    return np.array([f["lambda_l"].max(), f["lambda_c"][body_lesser].mean(), f["T_c"].max()])


def residual(c):
    got = outcome(c)
    r = got[:2] - np.array(list(TARGET.values()))
    print(f"c1 = {c[0]:7.3f}, c2 = {c[1]:7.3f} mN/cm -> max λ_l = {got[0]:.4f}, "
          f"body lesser λ_c = {got[1]:.4f}, max T_c = {got[2]:.2f} mN/cm")
    return r


start = np.array([5.0, 10.0])  # the defaults of docs/parameters.md
fit = least_squares(residual, start, bounds=([0.5, 0.5], [50.0, 50.0]), x_scale=start,
                    diff_step=0.05, max_nfev=4 if quick else 30)
print(f"fitted c1 = {fit.x[0]:.3f} mN/cm, c2 = {fit.x[1]:.3f} mN/cm "
      f"(largest stretch misfit {np.abs(fit.fun).max():.4f}, {fit.nfev} evaluations)")
assert np.isfinite(fit.x).all()
