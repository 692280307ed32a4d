"""Type stubs of the native part of gastrosim (the Rust library through PyO3)."""

from os import PathLike
from typing import Any, Callable, Dict, List, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

class ScenarioError(ValueError):
    """A scenario, key or value is not valid (the CLI's exit code 2)."""

class RunError(RuntimeError):
    """A run failed after it started (the CLI's exit code 1)."""

class Scenario:
    """A validated scenario: geometry, grid, material, pressure, time, outputs, electrical
    layers, pacemakers and probes, with the keys of a scenario file."""

    @staticmethod
    def builtin(name: str) -> "Scenario":
        """A built-in scenario by name (see `scenarios()`)."""
    @staticmethod
    def from_file(path: Union[str, PathLike]) -> "Scenario":
        """A scenario file (TOML)."""
    @staticmethod
    def from_toml(text: str) -> "Scenario":
        """A scenario from TOML text."""
    @staticmethod
    def from_dict(d: Dict[str, Any]) -> "Scenario":
        """A scenario from a dict with the tables and keys of a scenario file."""
    def to_dict(self) -> Dict[str, Any]:
        """The resolved scenario as a dict (every key, defaults included)."""
    def to_toml(self) -> str:
        """The resolved scenario as TOML text."""
    def set(self, key: str, value: Any) -> "Scenario":
        """Set one value by its dotted key, as `--set key=value`, validate, return self."""
    def check(self) -> Dict[str, Any]:
        """Build what a run builds before its first step; its facts (grid, limits, memory,
        the electrical grid, the preconditioner and the resolution advice)."""
    def validate(self) -> None:
        """Raise ScenarioError if a value is not allowed."""
    @property
    def name(self) -> str: ...
    @property
    def description(self) -> str: ...

class Simulation:
    """A run of a scenario held in memory and stepped from Python (the steps of
    `gastrosim run`); fields and positions as numpy arrays of shape (along, around)."""

    def __init__(
        self,
        scenario: Scenario,
        out: Optional[Union[str, PathLike]] = None,
        progress: bool = False,
    ) -> None:
        """Build the run up to its first step (an electromechanical scenario is inflated).
        With `out`, the run writes the outputs of `gastrosim run --out OUT` into that folder
        as it goes and concludes them when it ends."""
    @staticmethod
    def load(path: Union[str, PathLike]) -> "Simulation":
        """Continue a run from a checkpoint that `save` wrote."""
    def save(self, path: Union[str, PathLike]) -> None:
        """Write a checkpoint of the run (scenario, loop state, inflated state)."""
    def summary(self) -> Dict[str, Any]:
        """The summary now, as summary.json holds it ('running' until the run ends)."""
    def write(self, out_dir: Union[str, PathLike]) -> Dict[str, Any]:
        """Write the run as it is now in the files of `gastrosim run` (one frame, probes.csv,
        maps, regions.csv, summary.json) into `out_dir`; the summary."""
    @property
    def out(self) -> Optional[str]:
        """The folder given as `out=` (absolute after `load`), or None."""
    def step(self, n: int = 1) -> bool:
        """Advance by up to n steps; True once the run has ended."""
    def run(self, until: Optional[float] = None) -> str:
        """Run to the end or to the first step at or after `until` (s); the status."""
    def add_callback(self, f: Callable[["Simulation"], Any], every_s: float) -> None:
        """Call f(simulation) every `every_s` of simulated time during `run`."""
    @property
    def time(self) -> float:
        """Simulated time (s)."""
    @property
    def steps(self) -> int: ...
    @property
    def dt(self) -> float:
        """The current time step (s)."""
    @property
    def t_end(self) -> float:
        """The scenario's end time (s)."""
    @property
    def status(self) -> str:
        """'running', 'complete', 'incomplete' or 'failed'."""
    @property
    def reason(self) -> Optional[str]: ...
    @property
    def scenario(self) -> Scenario: ...
    @property
    def units(self) -> Dict[str, str]:
        """Field name -> unit."""
    def probes(self) -> Dict[str, Any]:
        """The probes' traces so far: t_s, one array per column 'probe.quantity' of
        probes.csv, and units (column -> unit)."""
    def scalars(self) -> Dict[str, Any]:
        """t_s, steps, dt_s, pressure_kPa, volume_mL, reference_volume_mL,
        wrinkled_fraction, equilibrium_residual (None outside a relaxation)."""
    def fields(self) -> Dict[str, npt.NDArray[np.float64]]:
        """Field name -> array (along, around)."""
    def positions(self) -> npt.NDArray[np.float64]:
        """Node positions now (cm), shape (along, around, 3)."""
    def reference_positions(self) -> npt.NDArray[np.float64]:
        """Reference node positions (cm), shape (along, around, 3)."""
    def coordinates(self) -> Dict[str, Any]:
        """angle_deg (around), along_cm (along), region (along, around), region_names."""

def scenarios() -> Dict[str, str]:
    """The built-in scenarios: name -> description."""

def keys() -> List[Dict[str, Any]]:
    """Every scenario key (as `gastrosim keys --json`): key, table, unit, default,
    in_builtins ([scenario, value] pairs), allowed, meaning."""

def run(scenario: Scenario, out: Union[str, PathLike], progress: bool = False) -> Dict[str, Any]:
    """Run as `gastrosim run --out OUT` (every output file); the summary as a dict."""

def cell(model: str = "smooth-muscle", **params: Any) -> Dict[str, Any]:
    """One cell under a stimulus train (as `gastrosim cell`, without files): t_ms and every
    state variable and current as arrays, `units`, and `spec` (the resolved cell.toml)."""

def verify(only: Optional[str] = None) -> List[Dict[str, Any]]:
    """The verification cases of `gastrosim verify`: one dict per check."""
