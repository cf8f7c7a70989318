"""Everything a scenario can say, gathered: `default_config()` and the `mjnav list` table."""

from __future__ import annotations

import re
from dataclasses import asdict
from typing import Any

from mjnav import config
from mjnav.controllers import CONTROLLERS
from mjnav.params import Param, defaults
from mjnav.render import VideoOptions
from mjnav.scenario.generators import GENERATORS
from mjnav.sensors import SENSORS

_UNIT_IN_DOC = re.compile(r"\s*\(([^()]*)\)\s*$")
UNITS = {"m", "s", "rad", "rad/s", "m/s", "m/s^2", "1/s", "Hz", "kg"}


def default_config() -> dict[str, Any]:
    """Every default in one plain dictionary (what a scenario gets when it says nothing)."""
    controller = config.CONTROLLER_PARAMS["type"].default
    sensor = config.SENSOR_PARAMS["type"].default
    return {
        "scenario": defaults(config.SCENARIO_PARAMS),
        "physics": defaults(config.PHYSICS_PARAMS),
        "robot": defaults({**config.ROBOT_PARAMS, **config.GOAL_PARAMS}),
        "controller": {**defaults(config.CONTROLLER_PARAMS), **defaults(CONTROLLERS.params(controller))},
        "sensor": {**defaults(config.SENSOR_PARAMS), **defaults(SENSORS.params(sensor))},
        "video": asdict(VideoOptions()),
    }


def describe(param: Param) -> tuple[str, str, str]:
    """(unit, default, doc) of a parameter as a listing shows them."""
    doc, unit = param.doc, param.unit
    match = _UNIT_IN_DOC.search(doc)
    if not unit and match and match.group(1) in UNITS:
        unit, doc = match.group(1), doc[: match.start()]
    default = "-" if param.default is None else _text(param.default)
    if param.choices:
        doc += f" [{' | '.join(param.choices)}]"
    return unit, default, doc


def _text(value: Any) -> str:
    if isinstance(value, tuple):
        return " ".join(f"{v:g}" for v in value)
    if isinstance(value, float):
        return f"{value:g}"
    return str(value).lower() if isinstance(value, bool) else str(value)


def sections() -> list[tuple[str, str, dict[str, Param]]]:
    """(heading, one-line doc, params) for every element and registered type."""
    rows: list[tuple[str, str, dict[str, Param]]] = [
        ("<scenario>", "the document", config.SCENARIO_PARAMS),
        ("<physics>", "MuJoCo options", config.PHYSICS_PARAMS),
        ("<robot_defaults>", "every robot's body and goal set (each <robot> or generator may override)",
         {**config.ROBOT_PARAMS, **config.GOAL_PARAMS}),
        ("<controller>", "settings every controller has", config.CONTROLLER_PARAMS),
        ("<sensor>", "settings every sensor has", config.SENSOR_PARAMS),
    ]
    for kind, registry in (("controller", CONTROLLERS), ("sensor", SENSORS), ("generator", GENERATORS)):
        for name, cls in registry:
            rows.append((f"{kind} {name}", registry.doc(name), cls.PARAMS))
    return rows


def table() -> str:
    """Every controller, sensor and generator with each parameter: type, default, unit, doc."""
    lines = []
    for heading, doc, params in sections():
        lines.append(f"{heading}: {doc}" if doc else heading)
        width = max((len(k) for k in params), default=0)
        for key, param in params.items():
            unit, default, text = describe(param)
            lines.append(f"  {key:<{width}}  {param.kind:<5}  {default:<12} {unit:<6} {text}")
        if not params:
            lines.append("  (no parameters)")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def markdown() -> str:
    """`table` as Markdown, one table per element and registered type (the docs' scenario reference)."""
    lines = []
    for heading, doc, params in sections():
        lines += [f"### `{heading}`", "", doc, ""] if doc else [f"### `{heading}`", ""]
        if not params:
            lines += ["(no parameters)", ""]
            continue
        lines += ["| attribute | type | default | unit | meaning |", "|---|---|---|---|---|"]
        for key, param in params.items():
            unit, default, text = describe(param)
            cells = [f"`{key}`", param.kind, f"`{default}`", unit, text.replace("|", "\\|")]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)
