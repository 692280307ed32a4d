"""Simulation and run: the same scenario gives the CLI's results; fields as numpy arrays."""

import math
import os
import signal
import threading

import numpy as np
import pytest

import gastrosim
from conftest import SMALL_CYLINDER, SMALL_WAVES, cli, summary


def scenario(name, sets):
    s = gastrosim.Scenario.builtin(name)
    for kv in sets:
        k, v = kv.split("=")
        s.set(k, float(v) if "." in v or "e" in v else int(v))
    return s


def assert_same_summary(a, b):
    """Equal summaries apart from the wall times."""
    for k in ("wall_s", "node_steps_per_s"):
        a.pop(k, None)
        b.pop(k, None)
    assert a == b


@pytest.mark.parametrize("name,sets", [("cylinder", SMALL_CYLINDER), ("waves", SMALL_WAVES)])
def test_run_equals_the_cli(tmp_path, name, sets):
    s = scenario(name, sets)
    got = gastrosim.run(s, tmp_path / "py")
    args = ["run", "--scenario", name, "--out", str(tmp_path / "cli")]
    for kv in sets:
        args += ["--set", kv]
    cli(*args)
    assert got["status"] == "complete"
    assert_same_summary(got, summary(tmp_path / "cli"))
    assert_same_summary(summary(tmp_path / "py"), summary(tmp_path / "cli"))


@pytest.mark.parametrize("name,sets", [("cylinder", SMALL_CYLINDER), ("waves", SMALL_WAVES)])
def test_a_simulation_ends_with_the_fields_of_the_run(tmp_path, name, sets):
    s = scenario(name, sets)
    ref = gastrosim.run(s, tmp_path / "run")
    sim = gastrosim.Simulation(s)
    assert sim.status == "running" and sim.time == 0.0
    assert sim.run() == "complete"
    assert sim.steps == ref["steps"]
    assert math.isclose(sim.time, ref["t_end_s"], rel_tol=0, abs_tol=1e-12)
    n1, n2 = ref["grid"]
    fields = sim.fields()
    for name_, arr in fields.items():
        assert arr.shape == (n2, n1) and arr.dtype == np.float64
        stats = ref["fields"][name_]
        finite = arr[np.isfinite(arr)]
        if finite.size:
            assert finite.min() == stats["min"] and finite.max() == stats["max"], name_
    assert set(sim.units) == set(fields)
    assert sim.positions().shape == (n2, n1, 3)
    c = sim.coordinates()
    assert c["angle_deg"].shape == (n1,) and c["along_cm"].shape == (n2,)
    assert c["region"].shape == (n2, n1) and c["region"].max() < len(c["region_names"])


def test_step_and_run_until_take_the_steps_of_the_whole_run(tmp_path):
    s = scenario("waves", SMALL_WAVES)
    whole = gastrosim.Simulation(s)
    whole.run()
    parts = gastrosim.Simulation(s)
    assert parts.step(3) is False and parts.steps == 3
    assert parts.run(until=0.02) == "running"
    assert 0.02 - 1e-12 <= parts.time < 0.02 + parts.dt + 1e-12
    assert parts.run() == "complete"
    assert parts.steps == whole.steps
    for k, v in whole.fields().items():
        np.testing.assert_array_equal(parts.fields()[k], v)
    # Activation times are in seconds and the wave spread.
    act = whole.fields()["act_c"]
    assert whole.units["act_c"] == "s"
    assert np.isfinite(act).any() and np.nanmax(act) <= whole.t_end


def test_probes_equal_probes_csv(tmp_path):
    s = scenario("waves", SMALL_WAVES)
    gastrosim.run(s, tmp_path)
    sim = gastrosim.Simulation(s)
    sim.run()
    p = sim.probes()
    rows = (tmp_path / "probes.csv").read_text().splitlines()
    header = rows[0].split(",")
    data = np.array([[float(x) for x in r.split(",")] for r in rows[1:]])
    assert header[0] == "t (s)"
    np.testing.assert_allclose(data[:, 0], p["t_s"], rtol=0, atol=5e-7)
    for j, h in enumerate(header[1:], start=1):
        col, unit = h[: h.index(" (")], h[h.index(" (") + 2 : -1]
        assert p["units"][col] == unit
        # probes.csv prints 7 significant digits.
        np.testing.assert_allclose(data[:, j], p[col], rtol=1e-6, atol=1e-300, err_msg=col)
    assert len(header) - 1 == len(p) - 2  # every column, plus t_s and units


@pytest.mark.parametrize("name,sets", [
    ("waves", SMALL_WAVES),
    ("electromechanical", ["grid.around=16", "grid.along=16", "time.t_end_s=0.004"]),
])
def test_save_and_load_continue_bit_for_bit(tmp_path, name, sets):
    s = scenario(name, sets)
    whole = gastrosim.Simulation(s)
    whole.run()
    first = gastrosim.Simulation(s)
    first.step(whole.steps // 2)
    first.save(tmp_path / "half.gsck")
    second = gastrosim.Simulation.load(tmp_path / "half.gsck")
    assert second.steps == whole.steps // 2 and second.scenario == first.scenario
    assert second.run() == "complete" and second.steps == whole.steps
    for k, v in whole.fields().items():
        np.testing.assert_array_equal(second.fields()[k], v, err_msg=k)
    np.testing.assert_array_equal(second.positions(), whole.positions())
    gastrosim.run(s, tmp_path / "cli")
    with pytest.raises(gastrosim.ScenarioError, match="gastrosim run --resume"):
        gastrosim.Simulation.load(tmp_path / "cli" / "checkpoint.gsck")
    (tmp_path / "junk.gsck").write_bytes(b"not a checkpoint")
    with pytest.raises(gastrosim.ScenarioError, match="not a gastrosim checkpoint"):
        gastrosim.Simulation.load(tmp_path / "junk.gsck")


def test_callbacks_run_on_their_schedule():
    s = scenario("waves", SMALL_WAVES)
    sim = gastrosim.Simulation(s)
    seen = []
    sim.add_callback(lambda m: seen.append(round(m.time, 6)), every_s=0.01)
    sim.run()
    assert seen[0] == 0.0 and len(seen) >= 5
    assert all(b > a for a, b in zip(seen, seen[1:]))
    with pytest.raises(gastrosim.ScenarioError):
        sim.add_callback(print, every_s=0.0)


def test_a_failing_run_raises_run_error_with_the_cli_words(tmp_path):
    s = scenario("cylinder", ["pressure.p_kPa=0.5", "pressure.ramp_s=0", "time.dt_s=3.0e-3"])
    with pytest.raises(gastrosim.RunError, match="non-finite.*reduce time.dt_s"):
        gastrosim.run(s, tmp_path / "blow")
    assert summary(tmp_path / "blow")["status"] == "failed"
    sim = gastrosim.Simulation(s)
    assert sim.run() == "failed"
    assert "non-finite" in sim.reason and "reduce time.dt_s" in sim.reason


def interrupt_after(seconds):
    t = threading.Timer(seconds, lambda: os.kill(os.getpid(), signal.SIGINT))
    t.start()
    return t


def test_ctrl_c_stops_a_run_cleanly_and_a_simulation_goes_on(tmp_path):
    # Long enough that the interrupt always lands inside the run (5 s of this run took under
    # 1 s of wall time on a CI machine, and finished before the signal).
    s = scenario("waves", ["grid.around=32", "grid.along=32", "time.t_end_s=100.0"])
    t = interrupt_after(1.0)
    with pytest.raises(KeyboardInterrupt):
        gastrosim.run(s, tmp_path / "run")
    t.join()
    got = summary(tmp_path / "run")
    assert got["status"] == "interrupted" and got["t_end_s"] < 100.0
    assert (tmp_path / "run" / "checkpoint.gsck").is_file()
    sim = gastrosim.Simulation(s)
    t = interrupt_after(1.0)
    with pytest.raises(KeyboardInterrupt):
        sim.run()
    t.join()
    assert sim.status == "running" and 0 < sim.time < 100.0
    steps = sim.steps
    sim.step(2)
    assert sim.steps == steps + 2


def test_cell_equals_the_cli(tmp_path):
    c = gastrosim.cell("hh1952", t_end_ms=10.0, stimulus={"amplitude_uA_per_cm2": 25.0})
    assert c["units"]["phi"] == "mV" and c["units"]["i_na"] == "µA/cm²"
    cli("cell", "--model", "hh1952", "--out", str(tmp_path), "--set", "t_end_ms=10.0",
        "--set", "stimulus.amplitude_uA_per_cm2=25.0")
    rows = (tmp_path / "cell.csv").read_text().splitlines()
    header = rows[0].split(",")
    data = np.array([[float(x) for x in r.split(",")] for r in rows[1:]])
    assert header[0] == "t (ms)" and data.shape[0] == c["t_ms"].size
    np.testing.assert_array_equal(data[:, 0], c["t_ms"])
    for j, h in enumerate(header[1:], start=1):
        name = h.split(" ")[0]
        np.testing.assert_array_equal(data[:, j], c[name], err_msg=name)
    assert c["phi"].max() > 20.0  # it fired
    with pytest.raises(gastrosim.ScenarioError, match="unknown cell model"):
        gastrosim.cell("heart")
    with pytest.raises(gastrosim.ScenarioError, match="dt_ms"):
        gastrosim.cell("hh1952", dt_ms=-1.0)


def test_verify_returns_the_checks():
    checks = gastrosim.verify("mechanics/cylinder-volume")
    assert checks and all(c["pass"] for c in checks)
    assert {"case", "quantity", "expected", "obtained", "error", "tolerance"} <= set(checks[0])
    with pytest.raises(gastrosim.ScenarioError, match="matches no case"):
        gastrosim.verify("nothing-like-this")


def test_a_live_run_refuses_electrode_arrays_that_it_would_not_record(tmp_path):
    s = scenario("slow-waves", ["grid.around=16", "grid.along=16", "time.t_end_s=1.0"])
    with pytest.raises(gastrosim.ScenarioError, match="electrodes"):
        gastrosim.Simulation(s)
    # gastrosim.run records them: electrograms/<array>.csv and summary.json.
    got = gastrosim.run(s, tmp_path / "run")
    assert got["status"] == "complete"
    assert set(got["electro"]["electrodes"]) == {"pacemaker", "corpus", "antrum"}
    head = open(tmp_path / "run" / "electrograms" / "corpus.csv").readline()
    assert head.startswith("t (s),corpus.r1c1 (mV),")
