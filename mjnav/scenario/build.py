"""Scenarios from Python objects, validated by the same parser as files (same checks, same messages).

    scenario = mjnav.scenario.build(
        name="pair", duration=20,
        controller={"rate": 50}, sensor={"type": "range", "radius": 2.0},
        robots=[("robot", {"name": "a", "pos": (-2, 0), "goal": (2, 0)}),
                ("circle", {"count": 6, "radius": 3})],
    )

Values are written as the XML would hold them (tuples as space-separated numbers), so an error
names the element and attribute exactly as for a file; its line is that of the generated
document (`mjnav.scenario.build(...).source` shows it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from lxml import etree

from mjnav.scenario.parser import loads
from mjnav.spec import Scenario

SECTIONS = ("physics", "robot_defaults", "controller", "sensor")


def build(
    *,
    robots: Sequence[tuple[str, Mapping[str, Any]]],
    name: str = "python",
    duration: float | None = None,
    seed: int | None = None,
    physics: Mapping[str, Any] | None = None,
    robot_defaults: Mapping[str, Any] | None = None,
    controller: Mapping[str, Any] | None = None,
    sensor: Mapping[str, Any] | None = None,
    world: str = "",
    movers: Sequence[Mapping[str, Any]] = (),
    base_dir: str | Path = ".",
) -> Scenario:
    """A validated scenario; `robots` are (element, attributes) pairs: "robot" or a generator name."""
    root = etree.Element("scenario", _attrs({"name": name, "duration": duration, "seed": seed}))
    for tag, values in zip(SECTIONS, (physics, robot_defaults, controller, sensor), strict=True):
        if values:
            etree.SubElement(root, tag, _attrs(values))
    if world:
        world_el = etree.fromstring(f"<world>{world}</world>")
        root.append(world_el)
    robots_el = etree.SubElement(root, "robots")
    for tag, values in robots:
        child = {k: v for k, v in values.items() if k != "sensor"}
        el = etree.SubElement(robots_el, tag, _attrs(child))
        if "sensor" in values:
            etree.SubElement(el, "sensor", _attrs(values["sensor"]))
    if movers:
        movers_el = etree.SubElement(root, "movers")
        for mover in movers:
            etree.SubElement(movers_el, "mover", _attrs(mover))
    etree.indent(root)
    return loads(etree.tostring(root, encoding="unicode"), base_dir=base_dir, name="<python>")


def _attrs(values: Mapping[str, Any]) -> dict[str, str]:
    return {key: _text(value) for key, value in values.items() if value is not None}


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, Sequence):
        if value and isinstance(value[0], Sequence):  # a path of waypoints
            return "; ".join(_text(p) for p in value)
        return " ".join(repr(float(v)) for v in value)
    if isinstance(value, float):
        return repr(value)
    return str(value)
