"""A `Simulation`'s output files: with `out=` it writes the folder `gastrosim run --out`
writes (the same files, byte for byte, and the same summary but for wall times); `write`
gives the end-of-run files of the state now; `summary()` is `summary.json`."""

import pathlib

import pytest

import gastrosim
from conftest import SMALL_WAVES, cli, summary

WALL = {"wall_s", "node_steps_per_s"}


def small(name, sets):
    s = gastrosim.Scenario.builtin(name)
    for kv in sets:
        k, v = kv.split("=")
        try:
            v = float(v) if "." in v else int(v)
        except ValueError:
            pass  # a word: time.mode=dynamic
        s.set(k, v)
    return s


def files(folder):
    """Every file of a run folder but the lock, the manifest and the checkpoint."""
    root = pathlib.Path(folder)
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and not p.name.startswith(".gastrosim") and p.name != "checkpoint.gsck"
    }


def no_wall(d):
    return {k: v for k, v in d.items() if k not in WALL}


CASES = [
    ("cylinder", ["grid.around=16", "grid.along=12", "time.mode=dynamic", "time.t_end_s=0.004"]),
    ("waves", SMALL_WAVES),
    ("electromechanical", ["grid.around=12", "grid.along=12", "grid.electro_refinement=2",
                           "time.t_end_s=0.004", "output.every_s=0.002"]),
]


@pytest.mark.parametrize("name,sets", CASES)
def test_out_writes_the_folder_the_cli_writes(tmp_path, name, sets):
    s = small(name, sets)
    (tmp_path / "s.toml").write_text(s.to_toml())
    cli("run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "cli"), "--quiet")
    sim = gastrosim.Simulation(s, out=tmp_path / "py")
    assert sim.out == str(tmp_path / "py")
    assert summary(tmp_path / "py")["status"] == "running"
    assert sim.run() == "complete"
    a, b = files(tmp_path / "cli"), files(tmp_path / "py")
    assert sorted(a) == sorted(b)
    for k in a:
        if k == "summary.json":
            assert no_wall(summary(tmp_path / "cli")) == no_wall(summary(tmp_path / "py"))
        else:
            assert a[k] == b[k], k
    assert no_wall(sim.summary()) == no_wall(summary(tmp_path / "cli"))


def test_write_gives_the_state_now(tmp_path):
    s = small("waves", SMALL_WAVES)
    gastrosim.run(s, tmp_path / "run")
    sim = gastrosim.Simulation(s)
    assert sim.out is None
    sim.step(3)
    mid = sim.write(tmp_path / "w")
    assert mid["status"] == "running" and abs(mid["t_end_s"] - sim.time) < 1e-12
    assert sim.summary()["status"] == "running"
    sim.run()
    end = sim.write(tmp_path / "w")
    assert end["status"] == "complete"
    assert no_wall(end) == no_wall(summary(tmp_path / "run"))
    a, b = files(tmp_path / "run"), files(tmp_path / "w")
    for k in ["probes.csv", "regions.csv", "scenario.toml"]:
        assert a[k] == b[k], k
    last = max(k for k in a if k.startswith("fields/frame_"))
    assert a[last] == b["fields/frame_0000.vts"]
    assert [k for k in b if k.startswith("fields/")] == ["fields/frame_0000.vts"]


def test_write_refuses_the_own_folder_and_a_saved_run_goes_on_writing(tmp_path):
    s = small("waves", SMALL_WAVES)
    whole = gastrosim.Simulation(s, out=tmp_path / "whole")
    whole.run()
    sim = gastrosim.Simulation(s, out=tmp_path / "cut")
    with pytest.raises(gastrosim.ScenarioError, match="own output folder"):
        sim.write(tmp_path / "cut")
    sim.run(until=0.02)
    sim.save(tmp_path / "s.gsck")
    del sim
    again = gastrosim.Simulation.load(tmp_path / "s.gsck")
    assert again.out == str((tmp_path / "cut").resolve())
    assert again.run() == "complete"
    a, b = files(tmp_path / "whole"), files(tmp_path / "cut")
    assert sorted(a) == sorted(b)
    for k in a:
        if k != "summary.json":
            assert a[k] == b[k], k
    assert no_wall(summary(tmp_path / "whole")) == no_wall(summary(tmp_path / "cut"))
