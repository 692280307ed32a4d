"""A simulation's fields and positions equal the arrays of the CLI's last VTK frame, read
back with the VTK library (the `vtk` package; CI installs it and sets GASTROSIM_REQUIRE_VTK=1,
which turns its absence into a failure)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import gastrosim
from conftest import ROOT, SMALL_WAVES

READ_VTK = ROOT / "tests" / "python" / "read_vtk.py"


def read(path):
    p = subprocess.run([sys.executable, str(READ_VTK), str(path)], capture_output=True, text=True)
    if p.returncode != 0:
        if "cannot import vtk" in p.stderr and os.environ.get("GASTROSIM_REQUIRE_VTK") != "1":
            pytest.skip("the vtk package is not installed (pip install vtk)")
        raise AssertionError(p.stderr)
    return json.loads(p.stdout)


@pytest.mark.parametrize("name,sets", [("cylinder", ["grid.around=16", "grid.along=12"]), ("waves", SMALL_WAVES)])
def test_fields_equal_the_last_vtk_frame(tmp_path, name, sets):
    s = gastrosim.Scenario.builtin(name)
    for kv in sets:
        k, v = kv.split("=")
        s.set(k, float(v) if "." in v else int(v))
    gastrosim.run(s, tmp_path)
    frames = read(tmp_path / "fields.pvd")["frames"]
    last = read(tmp_path / frames[-1]["file"])
    sim = gastrosim.Simulation(s)
    sim.run()
    assert abs(last["time"] - sim.time) < 1e-12
    n2, n1 = sim.fields()["lambda_c"].shape if name == "cylinder" else sim.fields()["phi_c"].shape
    # The frames close the seam: (n1 + 1) × n2 points, the last column repeating the first.
    assert last["dims"][:2] == [n1 + 1, n2]
    def unseam(flat, width):
        a = np.asarray(flat, dtype=float).reshape(n2, n1 + 1, *([width] if width > 1 else []))
        return a[:, :n1]
    fields = sim.fields()
    compared = 0
    for key, arr in fields.items():
        if key not in last["arrays"]:
            continue
        vtk_arr = np.asarray(last["arrays"][key], dtype=float)
        if vtk_arr.ndim == 2:  # a vector in the frame (the displacement), its length here
            np.testing.assert_allclose(np.linalg.norm(unseam(vtk_arr, 3), axis=-1), arr,
                                       rtol=1e-14, atol=1e-14, err_msg=key)
        else:
            np.testing.assert_array_equal(unseam(vtk_arr, 1), arr, err_msg=key)
        compared += 1
    assert compared >= 5, sorted(last["arrays"])
    np.testing.assert_array_equal(unseam(last["points"], 3), sim.positions())


def test_a_run_from_a_dict(tmp_path):
    d = gastrosim.Scenario.builtin("cylinder").to_dict()
    d["name"] = "from-a-dict"
    d["grid"] = {"around": 12, "along": 10}
    d["pressure"]["p_kPa"] = 0.2
    s = gastrosim.Scenario.from_dict(d)
    got = gastrosim.run(s, tmp_path)
    assert got["status"] == "complete" and got["scenario"] == "from-a-dict"
    assert got["grid"] == [12, 10] and abs(got["pressure_kPa"] - 0.2) < 1e-12
    with pytest.raises(gastrosim.ScenarioError, match="grid"):
        gastrosim.Scenario.from_dict({**d, "grid": {"around": 2}})
    with pytest.raises(TypeError):
        gastrosim.Scenario.from_dict({**d, "name": object()})
