"""gastrosim: electromechanics of the human stomach as a thin, soft biological shell.

Scenarios, runs held in memory with their fields as numpy arrays, the CLI's runs with their
outputs, the single cell and the verification cases. The keys, units and checks are those of
the CLI (``docs/parameters.md``, ``docs/naming.md``)::

    import gastrosim
    s = gastrosim.Scenario.builtin("cylinder")
    s.set("pressure.p_kPa", 0.3)
    sim = gastrosim.Simulation(s)
    sim.run()
    f = sim.fields()          # name -> array (along, around), units in sim.units
    summary = gastrosim.run(s, "results")   # every output file, as `gastrosim run`
"""

from ._native import (
    RunError,
    Scenario,
    ScenarioError,
    Simulation,
    __version__,
    cell,
    keys,
    run,
    scenarios,
    verify,
)

__all__ = [
    "RunError",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "__version__",
    "cell",
    "keys",
    "run",
    "scenarios",
    "verify",
]
