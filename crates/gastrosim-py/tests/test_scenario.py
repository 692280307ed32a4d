"""Scenario: reading, writing, changing and validating, with the CLI's keys and messages."""

import warnings

import pytest

import gastrosim
from conftest import cli


def test_the_builtins_are_listed_and_read():
    names = gastrosim.scenarios()
    assert list(names) == [
        "electromechanical", "inflation", "inflation-mesh", "cylinder", "cable-hh1952", "waves",
        "slow-waves", "slow-waves-ectopic", "slow-waves-block", "slow-waves-depletion",
    ]
    for name, description in names.items():
        s = gastrosim.Scenario.builtin(name)
        assert s.name == name and description
        s.validate()


def test_toml_and_dict_round_trips_equal_the_cli_check():
    s = gastrosim.Scenario.builtin("waves")
    assert gastrosim.Scenario.from_toml(s.to_toml()) == s
    d = s.to_dict()
    assert d["electro"]["model"] == "smooth-muscle"
    assert gastrosim.Scenario.from_dict(d) == s
    # The resolved TOML is what `gastrosim check` prints.
    printed = cli("check", "--scenario", "waves").stdout
    assert s.to_toml().strip() in printed


def test_from_file(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(gastrosim.Scenario.builtin("cylinder").to_toml())
    assert gastrosim.Scenario.from_file(p) == gastrosim.Scenario.builtin("cylinder")
    with pytest.raises(gastrosim.ScenarioError, match="cannot read scenario file"):
        gastrosim.Scenario.from_file(tmp_path / "missing.toml")


def test_set_changes_validates_and_keeps_the_scenario_on_error():
    s = gastrosim.Scenario.builtin("cylinder")
    assert s.set("pressure.p_kPa", 0.3) is s
    assert s.to_dict()["pressure"]["p_kPa"] == 0.3
    s.set("grid.around", 24).set("pressure.law", "adiabatic")
    assert s.to_dict()["grid"]["around"] == 24
    before = s.to_toml()
    with pytest.raises(gastrosim.ScenarioError) as e:
        s.set("pressure.p_kPa", -1.0)
    assert s.to_toml() == before
    # The message is the CLI's one line (without "error: ").
    p = cli("check", "--scenario", "cylinder", "--set", "pressure.p_kPa=-1.0", check=False)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines()[-1] == f"error: {e.value}"
    with pytest.raises(gastrosim.ScenarioError, match="bogus"):
        s.set("material.bogus", 1)
    with pytest.raises(gastrosim.ScenarioError):
        s.set("grid.around", "many")
    with pytest.raises(TypeError):
        s.set("grid.around", object())


def test_old_key_names_warn_and_are_read_under_the_new_names():
    s = gastrosim.Scenario.builtin("cylinder")
    with pytest.warns(DeprecationWarning, match=r"`pressure.p_kpa` is the old name of `pressure.p_kPa`"):
        s.set("pressure.p_kpa", 0.25)
    assert s.to_dict()["pressure"]["p_kPa"] == 0.25
    text = s.to_toml().replace("p_kPa", "p_kpa")
    with pytest.warns(DeprecationWarning):
        assert gastrosim.Scenario.from_toml(text) == s
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gastrosim.Scenario.from_toml(s.to_toml())


def test_a_mesh_file_is_found_from_the_scenario_files_folder(tmp_path, monkeypatch):
    import pathlib
    root = pathlib.Path(__file__).resolve().parents[3]
    monkeypatch.chdir(tmp_path)
    s = gastrosim.Scenario.from_file(root / "examples" / "mesh-import.toml")
    mesh = root / "examples" / "meshes" / "segmented-stomach.ply"
    assert s.to_dict()["geometry"]["file"] == str(mesh.resolve())
    s.set("grid.around", 16)
    s.set("grid.along", 16)
    c = s.check()
    assert c["mesh"]["vertices"] == 9312 and c["mesh"]["triangles"] == 18432
    assert "greater curvature" in c["mesh"]["angle_origin"]
    s.set("geometry.file", "no-such-mesh.stl")
    with pytest.raises(gastrosim.ScenarioError, match="geometry.file"):
        s.check()


def test_check_builds_what_a_run_builds():
    c = gastrosim.Scenario.builtin("waves").check()
    assert c["layers"] == ["circular", "longitudinal"] and c["memory_bytes"] > 0
    assert c["preconditioner"] == "multigrid" and "electrical_grid" not in c
    # The resolution advice, as the CLI's check prints it: at 64² the longitudinal front
    # does not travel across its fibres.
    verdicts = [(a["layer"], a["direction"], a["verdict"]) for a in c["resolution"]]
    assert verdicts[3] == ("longitudinal", "across-fibres", "no-front"), verdicts
    assert all(v == "resolved" for _, _, v in verdicts[:3]), verdicts
    d = gastrosim.Scenario.builtin("electromechanical").check()
    assert d["electrical_grid"] == (128, 127)
    s = gastrosim.Scenario.builtin("waves")
    s.set("pacemaker.0.at_deg_cm", [0.0, 999.0])
    with pytest.raises(gastrosim.ScenarioError, match="outside the surface"):
        s.check()


def test_keys_are_the_clis():
    import json

    from conftest import cli

    keys = gastrosim.keys()
    assert keys == json.loads(cli("keys", "--json").stdout)
    p = next(k for k in keys if k["key"] == "pressure.p_kPa")
    assert p["unit"] == "kPa" and p["default"] == "0.2"
    assert ["inflation", "0.05"] in p["in_builtins"]
