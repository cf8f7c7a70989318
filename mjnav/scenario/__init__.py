"""Scenarios: XML files (or Python objects) -> validated, frozen `spec.Scenario`."""

from mjnav.scenario.build import build
from mjnav.scenario.generators import GENERATORS, Generator, Layout, Placement
from mjnav.scenario.parser import apply_overrides, load, loads
from mjnav.spec import RobotBody, RobotSpec, Scenario, ScenarioError, ScenarioWarning

__all__ = ["GENERATORS", "Generator", "Layout", "Placement", "RobotBody", "RobotSpec", "Scenario",
           "ScenarioError", "ScenarioWarning", "apply_overrides", "build", "load", "loads"]
