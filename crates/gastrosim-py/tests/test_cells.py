"""The cell models against an independent integration (scipy)."""
import numpy as np
import pytest

import gastrosim

scipy_integrate = pytest.importorskip("scipy.integrate")


def upward_crossings(t, y, level):
    i = np.nonzero((y[:-1] < level) & (y[1:] >= level))[0]
    return t[i] + (level - y[i]) * (t[i + 1] - t[i]) / (y[i + 1] - y[i])


def test_the_slow_wave_cell_matches_scipy_and_the_gastric_frequency():
    # gastrosim's second-order split step at 0.5 ms against LSODA at rtol 1e-10, from the
    # same start (the cell's fixed point) under the same kick (0.05 µA/cm², 10–210 ms).
    c = gastrosim.cell("aliev2000", dt_ms=0.5, record_every=20)
    t = c["t_ms"]
    assert c["units"]["phi"] == "mV" and c["units"]["v"] == "1"
    p = dict(k=7.0, a=0.5, beta=0.5, gamma=8.0, eps=0.0833, T=2230.7,
             rest=-70.0, amp=45.0, cm=1.0)

    def rhs(_t, y, i_stim):
        u = (y[0] - p["rest"]) / p["amp"]
        f = (p["k"] * u * (u - p["a"]) * (1.0 - u) - y[1]) / p["T"]
        dphi = p["amp"] * f + i_stim / p["cm"]
        dv = p["eps"] * (p["gamma"] * (u - p["beta"]) - y[1]) / p["T"]
        return [dphi, dv]

    y = [c["phi"][0], c["v"][0]]
    ts, phis = [], []
    for (a, b, i_stim) in [(0.0, 10.0, 0.0), (10.0, 210.0, 0.05), (210.0, t[-1], 0.0)]:
        sel = t[(t >= a) & (t <= b)]
        s = scipy_integrate.solve_ivp(rhs, (a, b), y, args=(i_stim,), method="LSODA",
                                      rtol=1e-10, atol=1e-10, t_eval=sel)
        assert s.success, s.message
        ts.append(s.t)
        phis.append(s.y[0])
        y = s.y[:, -1]
    t_ref = np.concatenate(ts)
    phi_ref = np.concatenate(phis)
    level = p["rest"] + 0.5 * p["amp"]
    mine = upward_crossings(t, c["phi"], level)
    ref = upward_crossings(t_ref, phi_ref, level)
    assert len(ref) >= 5 and len(mine) == len(ref), (mine, ref)
    period = np.diff(ref)[-3:].mean()
    # The frequency the time unit was fitted to, from the independent integration.
    assert abs(60000.0 / period - 2.83) < 0.01, 60000.0 / period
    # Every cycle within 0.1 % of a period (the records are 10 ms apart).
    assert np.max(np.abs(mine - ref)) < 1e-3 * period, np.abs(mine - ref)
    # The span the docs state: −72.95 … −22.05 mV.
    late = t > ref[1]
    assert abs(c["phi"][late].max() - phi_ref[t_ref > ref[1]].max()) < 0.05
    assert -73.5 < c["phi"][late].min() < -72.5 and -22.5 < c["phi"][late].max() < -21.5
