"""mjnav: decentralized safe navigation of differential-drive robots (MA-CLF-QP) in MuJoCo.

    import mjnav
    sim = mjnav.load("circle_15", overrides={"alpha": 2.0})   # a shipped scene's name or a path
    sim.reset(seed=3)
    while not sim.done:
        state = sim.step()
    result = sim.result()            # result.metrics, result.recording, result.save(directory)
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

# Off-screen rendering must pick its GL backend before mujoco is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

if TYPE_CHECKING:
    from mjnav.simulation import Simulation
    from mjnav.spec import Scenario


def load_scenario(scene: str | Path, overrides: dict[str, Any] | None = None) -> Scenario:
    """Parse and validate a scenario: a shipped scene's name (see `mjnav scenes`) or a file path.

    `overrides` set scenario-wide attributes before validation, as `--set KEY=VALUE` does.
    """
    from mjnav import resources, scenario
    from mjnav.spec import ScenarioError

    try:
        path = resources.resolve_scene(scene)
    except FileNotFoundError:
        shipped = ", ".join(resources.scene_names())
        raise ScenarioError(f"no such scenario file, nor a shipped scene (shipped: {shipped})", path=scene) from None
    text = {key: _setting_text(value) for key, value in (overrides or {}).items()}
    return scenario.load(path, overrides=text)


def load(scene: str | Path | Scenario, overrides: dict[str, Any] | None = None, *, world: str = "mujoco",
         duration: float | None = None, record_to: str | Path | None = None) -> Simulation:
    """A steppable `Simulation` of a scenario (name, path or `Scenario`), in the "mujoco" or "unicycle" world;
    `record_to`: an HDF5 file its recording is streamed to as it runs (else it is held in memory)."""
    from mjnav.simulation import Simulation
    from mjnav.spec import Scenario

    if isinstance(scene, Scenario) and overrides:
        raise TypeError("overrides apply to a scenario file or shipped name, which they are set on before validation; "
                        "for a Scenario, give them to mjnav.load_scenario or use dataclasses.replace")
    spec = scene if isinstance(scene, Scenario) else load_scenario(scene, overrides)
    return Simulation(spec, world=world, duration=duration, record_to=record_to)


def _setting_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (tuple, list)):
        return " ".join(repr(float(v)) for v in value)
    return str(value)



_LAZY = {
    "Simulation": ("mjnav.simulation", "Simulation"),
    "Result": ("mjnav.simulation", "Result"),
    "StepState": ("mjnav.simulation", "StepState"),
    "Observer": ("mjnav.simulation", "Observer"),
    "Scenario": ("mjnav.spec", "Scenario"),
    "ScenarioError": ("mjnav.spec", "ScenarioError"),
    "build_scenario": ("mjnav.scenario.build", "build"),
    "load_recording": ("mjnav.recording", "load_recording"),
    "Recording": ("mjnav.recording", "Recording"),
}


# sub-packages and modules reachable as `mjnav.NAME` after a plain `import mjnav` (imported on first use)
SUBMODULES = frozenset({
    "catalog", "compare", "controllers", "env", "fidelity", "kinematics", "metrics", "observers", "obstacles",
    "params", "plots", "probes", "recording", "registry", "render", "replay", "scenario", "sensors", "simulation",
    "spec", "stress", "sweep", "webreplay", "worlds",
})


def __getattr__(name: str) -> Any:
    """The public classes and modules, imported on first use (so `import mjnav` stays light)."""
    import importlib

    if name in _LAZY:
        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    if name in SUBMODULES:
        return importlib.import_module(f"mjnav.{name}")
    raise AttributeError(f"module 'mjnav' has no attribute {name!r}")


__all__ = ["__version__", "load", "load_scenario", *_LAZY]
