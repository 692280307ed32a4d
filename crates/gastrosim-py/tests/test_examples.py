"""The examples run (in their quick mode) and reach their own checks."""

import os
import pathlib
import subprocess
import sys

import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize("script", sorted(p.name for p in EXAMPLES.glob("*.py")))
def test_example_runs(tmp_path, script):
    env = dict(os.environ, GASTROSIM_EXAMPLE_QUICK="1")
    p = subprocess.run([sys.executable, str(EXAMPLES / script)], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "not installed" not in p.stdout, "install the examples' extras: pip install ./crates/gastrosim-py[examples]"
