"""Shared helpers: the CLI binary (built by `cargo test` / `cargo build`) to compare with."""

import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]


def cli_binary():
    """The `gastrosim` CLI of this checkout: $GASTROSIM_BIN, or target/debug/gastrosim (which
    the README's test command builds first)."""
    if os.environ.get("GASTROSIM_BIN"):
        return os.environ["GASTROSIM_BIN"]
    p = ROOT / "target" / "debug" / "gastrosim"
    if not p.is_file():
        pytest.fail("no target/debug/gastrosim: run `cargo build` first (the README's test command does)")
    return str(p)


def cli(*args, check=True):
    """Run the CLI; the completed process."""
    p = subprocess.run([cli_binary(), *args], capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"gastrosim {' '.join(args)} exited {p.returncode}: {p.stderr}")
    return p


def summary(folder):
    return json.loads((pathlib.Path(folder) / "summary.json").read_text())


# Small, fast versions of the built-in scenarios.
SMALL_CYLINDER = ["grid.around=16", "grid.along=12"]
SMALL_WAVES = ["grid.around=16", "grid.along=16", "time.t_end_s=0.05"]
