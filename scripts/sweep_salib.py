#!/usr/bin/env python3
"""Check a Saltelli sweep of `gastrosim sweep` against SALib, an independent code.

    python3 scripts/sweep_salib.py RESULTS_DIR [--tol 1e-9]

1. The design: SALib's `sample.sobol.sample(problem, N, calc_second_order=False,
   scramble=False, skip_values=2^m ≥ N)` must give the points of `design.csv`.
2. The indices: SALib's `analyze.sobol.analyze(problem, Y, calc_second_order=False)` on the
   outputs of `table.csv` must give the first-order and total indices of `sensitivity.csv`
   (the point estimates; SALib's intervals are normal approximations, ours percentiles).

Needs `pip install SALib`. Linear scales only (SALib's bounds are linear). Exit 1 on a
mismatch.
"""
import argparse
import csv
import math
import os
import sys
import tomllib

import numpy as np
from SALib.analyze import sobol as sobol_analyze
from SALib.sample import sobol as sobol_sample


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir")
    ap.add_argument("--tol", type=float, default=1e-9, help="largest allowed difference")
    a = ap.parse_args()
    spec = tomllib.load(open(os.path.join(a.dir, "sweep.toml"), "rb"))
    if spec["design"]["kind"] != "saltelli":
        sys.exit("not a saltelli sweep")
    params = spec["parameter"]
    if any(p.get("scale", "linear") != "linear" for p in params):
        sys.exit("SALib's bounds are linear: this check takes linear scales only")
    n = spec["design"]["samples"]
    problem = {
        "num_vars": len(params),
        "names": [p["key"] for p in params],
        "bounds": [[p["min"], p["max"]] for p in params],
    }
    skip = 1 << max(0, math.ceil(math.log2(n)))
    x = sobol_sample.sample(problem, n, calc_second_order=False, scramble=False, skip_values=skip)
    design = np.loadtxt(os.path.join(a.dir, "design.csv"), delimiter=",", skiprows=1)[:, 1:]
    d = float(np.max(np.abs(design - x)))
    print(f"design: {len(x)} points, largest difference from SALib's {d:.2e}")
    ok = d <= a.tol * max(1.0, float(np.max(np.abs(x))))

    rows = list(csv.DictReader(open(os.path.join(a.dir, "table.csv"))))
    sens = list(csv.DictReader(open(os.path.join(a.dir, "sensitivity.csv"))))
    outputs = sorted({r["output"] for r in sens if r["parameter"]})
    worst = 0.0
    for out in outputs:
        col = next(c for c in rows[0] if c == out or c.startswith(out + " ("))
        y = np.array([float(r[col]) for r in rows])
        si = sobol_analyze.analyze(problem, y, calc_second_order=False, print_to_console=False)
        for k, name in enumerate(problem["names"]):
            ours = next(r for r in sens if r["output"] == out and r["parameter"] == name)
            for ours_v, theirs in [(ours["first_order"], si["S1"][k]), (ours["total"], si["ST"][k])]:
                worst = max(worst, abs(float(ours_v) - float(theirs)))
        print(f"{out}: S1 {np.round(si['S1'], 3)}, ST {np.round(si['ST'], 3)} (SALib)")
    print(f"indices: largest difference from SALib's {worst:.2e}")
    ok = ok and worst <= a.tol
    if not ok:
        print(f"MISMATCH (tolerance {a.tol})")
        sys.exit(1)
    print("SALib agrees")


if __name__ == "__main__":
    main()
