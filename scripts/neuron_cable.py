#!/usr/bin/env python3
"""The HH-1952 cable in NEURON beside gastrosim's `cable-hh1952` scenario: CV and wall time.

    pip install neuron
    cargo build --release
    python3 scripts/neuron_cable.py [path/to/gastrosim]

The cable is matched to the scenario: radius 238 µm, Ri = 35.4 Ω·cm, Cm = 1 µF/cm², 6 cm,
18.5 °C, the `hh` mechanism with e_l = −54.387 mV (the scenario's leak reversal), a 0.5 ms
pulse at one end; CV between 2 and 4 cm from the −20 mV crossings (linearly interpolated),
20 ms simulated. NEURON runs on one core; gastrosim with its defaults (all cores) and with
RAYON_NUM_THREADS=1. Prints one row per run: segments (nodes along), dt, CV, its error from
the converged 18.734 m/s, and the wall time of the simulation alone (NEURON: `continuerun`;
gastrosim: `wall_s` of summary.json, the whole run including output).
"""
import json
import os
import subprocess
import sys
import tempfile
import time

CONVERGED = 18.734  # m/s: NEURON, Crank–Nicolson, 600 segments, dt → 0


def crossing(t, v, thr=-20.0):
    for k in range(1, len(v)):
        if v[k - 1] < thr <= v[k]:
            return t[k - 1] + (thr - v[k - 1]) / (v[k] - v[k - 1]) * (t[k] - t[k - 1])
    return float("nan")


def neuron_cv(nseg, dt, second_order):
    from neuron import h

    h.load_file("stdrun.hoc")
    cable = h.Section(name="cable")
    cable.L = 6e4  # µm
    cable.diam = 476.0
    cable.Ra = 35.4
    cable.cm = 1.0
    cable.nseg = nseg
    cable.insert("hh")
    for seg in cable:
        seg.hh.el = -54.387
    h.celsius = 18.5
    stim = h.IClamp(cable(0.0))
    stim.delay, stim.dur, stim.amp = 0.0, 0.5, 1e4  # nA
    h.dt = dt
    h.secondorder = second_order
    tv = h.Vector().record(h._ref_t)
    v2 = h.Vector().record(cable(2.0 / 6.0)._ref_v)
    v4 = h.Vector().record(cable(4.0 / 6.0)._ref_v)
    h.finitialize(-65.0)
    start = time.perf_counter()
    h.continuerun(20.0)
    wall = time.perf_counter() - start
    t = list(tv)
    t2, t4 = crossing(t, list(v2)), crossing(t, list(v4))
    cable = None
    return 2.0 / (t4 - t2) * 10.0, wall  # cm/ms → m/s


def gastrosim_cv(exe, threads):
    with tempfile.TemporaryDirectory() as out:
        env = dict(os.environ)
        if threads:
            env["RAYON_NUM_THREADS"] = str(threads)
        subprocess.run(
            [exe, "run", "--scenario", "cable-hh1952", "--set", "time.t_end_s=0.02",
             "--set", "output.vtk=false", "--out", out],
            check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        s = json.load(open(os.path.join(out, "summary.json")))
    p = s["electro"]["probes"]
    t2 = p["z2cm"]["activation_s"]["longitudinal"]
    t4 = p["z4cm"]["activation_s"]["longitudinal"]
    return 0.02 / (t4 - t2), s["wall_s"]


def main():
    exe = sys.argv[1] if len(sys.argv) > 1 else "target/release/gastrosim"
    rows = []
    for nseg, dt, so in [(300, 0.01, 0), (300, 0.005, 2), (600, 0.005, 2), (600, 0.0025, 2)]:
        cv, wall = neuron_cv(nseg, dt, so)
        scheme = "Crank–Nicolson" if so else "backward Euler"
        rows.append((f"NEURON, {scheme}, {nseg} segments", dt, cv, wall))
    for threads in (None, 1):
        cv, wall = gastrosim_cv(exe, threads)
        label = "gastrosim, cable-hh1952 (8 × 301), " + ("1 thread" if threads else "all threads")
        rows.append((label, 0.005, cv, wall))
    print(f"{'run':<52} {'dt (ms)':>8} {'CV (m/s)':>9} {'vs 18.734':>10} {'wall (s)':>9}")
    for name, dt, cv, wall in rows:
        print(f"{name:<52} {dt:>8} {cv:>9.4f} {100 * (cv / CONVERGED - 1):>+9.3f}% {wall:>9.3f}")


if __name__ == "__main__":
    main()
