"""Mesh import from a segmentation: a marching-cubes surface (scripts/segmentation_example.py)
imports with `gastrosim check` and the Python API (docs/geometry.md)."""

import subprocess
import sys

import pytest

import gastrosim
from conftest import ROOT, cli

vtk = pytest.importorskip("vtk")


def test_a_marching_cubes_segmentation_imports(tmp_path):
    vtp = tmp_path / "stomach.vtp"
    cli("surface", "--scenario", "inflation", "--set", "grid.around=96", "--set", "grid.along=97",
        "--out", str(vtp))
    stl = tmp_path / "segmented.stl"
    subprocess.run([sys.executable, str(ROOT / "scripts" / "segmentation_example.py"), str(vtp),
                    str(stl), "--spacing", "2.5", "--around", "96", "--along", "97"], check=True)
    p = cli("check", "--scenario", "inflation-mesh", "--set", f'geometry.file="{stl}"',
            "--set", "grid.around=48", "--set", "grid.along=48")
    line = next(l for l in p.stdout.splitlines() if l.startswith("# mesh "))
    assert "greater curvature" in line, line
    s = gastrosim.Scenario.builtin("inflation-mesh")
    s.set("geometry.file", str(stl))
    s.set("grid.around", 48)
    s.set("grid.along", 48)
    c = s.check()
    assert c["mesh"]["triangles"] > 10000, c["mesh"]
    # The clip planes sit 3 mm inside the built-in end rings: a shorter tube, and smaller.
    assert 14.0 < c["mesh"]["centreline_cm"] < 20.5, c["mesh"]
    assert 450.0 < c["reference_volume_mL"] < 683.0, c
