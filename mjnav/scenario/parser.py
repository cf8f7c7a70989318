"""Scenario XML -> validated `spec.Scenario`.

Everything a scenario file can say is checked here, before any MuJoCo model exists: unknown
elements and attributes, value types and counts, and physically impossible set-ups. Errors are
`ScenarioError`s naming the file, line, element and attribute. Attributes that moved to a new
place (`config.MOVED`) are still read, with a one-line `ScenarioWarning` naming the new place.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import re
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from lxml import etree
from scipy.spatial import cKDTree

from mjnav import config, resources
from mjnav.constants import MAX_MOVER_RADIUS, MAX_MOVERS, MAX_ROBOTS, MAX_WORLD_COPIES, SAFE_XML, WHEEL_HALF_WIDTH
from mjnav.controllers import CONTROLLERS
from mjnav.params import Param, in_range, plain_name, positive
from mjnav.scenario.generators import GENERATORS, Keepout, Layout, Placement, seeded_rng
from mjnav.sensors import SENSORS
from mjnav.spec import (
    ControllerSpec,
    Goal,
    MoverSpec,
    RobotBody,
    RobotSpec,
    Scenario,
    ScenarioError,
    ScenarioErrors,
    ScenarioWarning,
    SensorSpec,
    StaticGeom,
    fleet_bounds,
    heading,
    option_source,
)

TOP_LEVEL = ("physics", "robot_defaults", "controller", "sensor", "world", "robots", "movers")
ATTRIBUTES_ONLY = ("physics", "robot_defaults", "controller", "sensor")
PER_ROBOT_FORBIDDEN = ("rate",)  # one control clock for the whole scenario
ROBOT_OWN = {
    "name": plain_name("robot name; its MuJoCo bodies are named 'name/...'"),
    "pos": Param("vec2", None, "start position x y", unit="m"),
    "yaw": Param("float", None, "start heading; default: facing the goal", unit="rad"),
    "goal": Param("vec2", None, "goal position x y", unit="m"),
}
_MOVER_RADIUS = in_range(0, MAX_MOVER_RADIUS, "mjnav.constants.MAX_MOVER_RADIUS: a person, a cart, a robot")
MOVER_OWN = {
    "name": plain_name("mover name (its MuJoCo body's)"),
    "radius": Param("float", 0.25, f"body radius, at most {MAX_MOVER_RADIUS:g} m",
                    lambda value: positive(value) or _MOVER_RADIUS(value), unit="m"),
    "speed": Param("float", 0.5, "speed along the path", positive, unit="m/s"),
    "path": Param("str", None, "waypoints 'x y; x y; ...'", unit="m"),
    "loop": Param("bool", True, "return to the first waypoint and go on"),
}
# SAFE_XML, dropping what a scenario has no use for
XML_PARSER = {**SAFE_XML, "remove_comments": True, "remove_pis": True}
# MJCF elements whose `count` makes that many bodies, geoms or flex vertices of one element (MAX_WORLD_COPIES)
MANIFOLD = ("replicate", "flexcomp", "composite")
XSI = "{http://www.w3.org/2001/XMLSchema-instance}"
Overridden = dict[str, tuple[str, str]]  # attribute -> (element it was set on, "KEY=VALUE" as given)


def load(path: str | Path, overrides: dict[str, str] | None = None) -> Scenario:
    """Parse and validate a scenario file; `overrides` set scenario-wide attributes first."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ScenarioError(f"cannot read the scenario file: {err.strerror or err}", path=path) from None
    root = _parse_xml(data, path)
    overridden = apply_overrides(root, overrides or {}, path)
    return _with_overrides(_Parser(path, path.parent, overridden).scenario(root), overrides)


def loads(text: str, base_dir: str | Path = ".", name: str = "<string>",
          overrides: dict[str, str] | None = None) -> Scenario:
    """Parse and validate scenario XML text (paths in it are relative to `base_dir`)."""
    root = _parse_xml(text.encode(errors="replace"), name)
    overridden = apply_overrides(root, overrides or {}, name)
    return _with_overrides(_Parser(name, Path(base_dir), overridden).scenario(root), overrides)


def _parse_xml(data: bytes, path: Path | str) -> Any:
    try:
        root = etree.fromstring(data, etree.XMLParser(**XML_PARSER))
    except etree.XMLSyntaxError as err:
        raise ScenarioError(f"malformed XML: {err.msg}", path=path, line=err.lineno) from None
    refuse_dtd(root, path)
    return root


def refuse_dtd(root: Any, path: Path | str) -> None:
    """A DOCTYPE could declare entities, which are never expanded (a reference would vanish): refuse it."""
    if root.getroottree().docinfo.doctype:
        raise ScenarioError("a DOCTYPE is not allowed: mjnav never reads DTDs or expands entities",
                            path=path, line=1)


def _with_overrides(scn: Scenario, overrides: dict[str, str] | None) -> Scenario:
    return dataclasses.replace(scn, overrides=tuple((overrides or {}).items()))


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """' (did you mean 'x'?)' for the closest of `choices` to a misspelt `word`, else ''."""
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def override_owners() -> dict[str, dict[str, Param]]:
    """Where `--set KEY=VALUE` puts a key, in the order the keys are looked up."""
    return {
        "scenario": config.SCENARIO_PARAMS,
        "physics": config.PHYSICS_PARAMS,
        "robot_defaults": {**config.ROBOT_PARAMS, **config.GOAL_PARAMS},
        "controller": all_controller_params(),
        "sensor": all_sensor_params(),
    }


def apply_overrides(root: Any, overrides: dict[str, str], path: Path | str) -> Overridden:
    """Set attributes where they belong: <scenario>, <physics>, <robot_defaults>, <controller>, <sensor>.

    A key is a plain attribute name (looked up in that order) or `element.attribute`, e.g.
    `sensor.radius`. Per-robot attributes in the file still win over these. Returns what was set
    where, so that errors in these values name the option rather than a line of the file.
    """
    owners = override_owners()
    overridden: Overridden = {}
    known = [*(name for params in owners.values() for name in params),
             *(f"{owner}.{name}" for owner, params in owners.items() for name in params)]
    # a new controller type first, so that the settings given with it are checked against it
    for key, value in sorted(overrides.items(), key=lambda item: item[0] not in ("type", "controller.type")):
        tag, _, attribute = key.rpartition(".")
        if tag:
            if tag not in owners or attribute not in owners[tag]:
                raise ScenarioError(f"--set: unknown setting {key!r}{did_you_mean(key, known)}", path=path)
        else:
            moved = next(((new_tag, new) for (old_tag, old), (new_tag, new) in config.MOVED.items()
                          if old == attribute and new_tag != "robot_defaults"), None)
            found = next((t for t, params in owners.items() if attribute in params), None)
            if found is None and moved is not None:
                found, attribute = moved
            if found is None:
                raise ScenarioError(f"--set: unknown setting {key!r}{did_you_mean(key, known)}", path=path)
            tag = found
        el = root if tag == "scenario" else root.find(tag)
        if el is None:
            el = etree.SubElement(root, tag)
        if tag == "controller" and attribute == "type":
            _drop_foreign(root, value)
        el.set(attribute, value)
        overridden[attribute] = (tag, f"{key}={value}")
    return overridden


def _drop_foreign(root: Any, ctype: str) -> None:
    """A controller type set from outside (`--set controller.type=orca`, `compare`): every robot runs it, and
    settings written for another type are dropped (a new type starts from its own defaults, as in the file):
    on each <controller>, and the controller attributes of each <robot> and generator. The settings every
    controller has stay, and so do the old spellings of settings that moved elsewhere (`config.MOVED`)."""
    if ctype not in CONTROLLERS:
        return  # the parser reports the unknown type where it is set
    common = set(config.CONTROLLER_PARAMS)
    moved = {old for (tag, old) in config.MOVED if tag == "controller"}
    specific = set(all_controller_params()) - common
    top = root.find("controller")
    inherited = top.get("type") if top is not None and top.get("type") else config.CONTROLLER_PARAMS["type"].default
    for el in root.iter("controller"):
        if (el.get("type") or inherited) != ctype:
            for attribute in [a for a in el.attrib if a not in common and a not in moved]:
                del el.attrib[attribute]
        if "type" in el.attrib:
            el.set("type", ctype)
    robots = root.find("robots")
    for el in robots.iter() if robots is not None else ():
        if el is robots or not isinstance(el.tag, str):
            continue
        own = ROBOT_OWN if el.tag == "robot" else GENERATORS.params(el.tag) if el.tag in GENERATORS else {}
        if (el.get("type") or inherited) != ctype:
            for attribute in [a for a in el.attrib if a in specific and a not in own]:
                del el.attrib[attribute]
        if "type" in el.attrib and "type" not in own:
            el.set("type", ctype)


def all_controller_params() -> dict[str, Param]:
    params = dict(config.CONTROLLER_PARAMS)
    for name in CONTROLLERS.names():
        params.update(CONTROLLERS.params(name))
    return params


def all_sensor_params() -> dict[str, Param]:
    params = dict(config.SENSOR_PARAMS)
    for name in SENSORS.names():
        params.update(SENSORS.params(name))
    return params


@dataclass(frozen=True)
class _Defaults:
    """Robot settings in force at some element: the scenario's, then each override on top."""

    body: dict[str, Any]
    goal: dict[str, Any]
    controller: dict[str, Any]
    sensor: dict[str, Any]


_T = TypeVar("_T")


class _Parser:
    """Parses one document; a problem in one element is recorded and parsing goes on with the next,
    so that one `ScenarioErrors` lists them all."""

    def __init__(self, path: Path | str, base_dir: Path, overridden: Overridden | None = None) -> None:
        self.path = path
        self.base_dir = base_dir
        self.overridden = overridden or {}
        self.seed = 0
        self.errors: list[ScenarioError] = []

    def error(self, message: str, el: Any = None, attribute: str | None = None) -> ScenarioError:
        option = self.overridden.get(attribute) if attribute else None
        # an overridden setting is also inherited by robots that do not set it themselves
        inherited = option is not None and option[0] != "scenario" and attribute not in getattr(el, "attrib", {})
        if option is not None and (getattr(el, "tag", None) == option[0] or inherited):
            return ScenarioError(message, path=option_source(self.path, option[1]),
                                 element=_describe(el) if el is not None else None, attribute=attribute)
        return ScenarioError(
            message,
            path=self.path,
            line=getattr(el, "sourceline", None),
            element=_describe(el) if el is not None else None,
            attribute=attribute,
        )

    def attempt(self, fallback: _T, parse: Callable[..., _T], *args: Any) -> _T:
        """`parse(*args)`, or `fallback` after recording the error it raised."""
        try:
            return parse(*args)
        except ScenarioError as err:
            self.errors.append(err)
            return fallback

    def warn_moved(self, el: Any, attribute: str, new: tuple[str, str], note: str = "") -> None:
        message = (f"{self.path}:{el.sourceline}: <{el.tag}> attribute '{attribute}' is deprecated: "
                   f"use <{new[0]} {new[1]}=...>" + (f" ({note})" if note else ""))
        warnings.warn_explicit(message, ScenarioWarning, str(self.path), el.sourceline or 0)

    # -- top level -----------------------------------------------------------------------

    def scenario(self, root: Any) -> Scenario:
        if root.tag != "scenario":
            raise self.error(f"the root element must be <scenario>, got <{_tag(root)}>", root)
        self.stray_text(root)
        head = self.attempt({k: p.default for k, p in config.SCENARIO_PARAMS.items()},
                            self.attributes, root, config.SCENARIO_PARAMS)
        self.seed = head["seed"]
        sections = self.sections(root)
        physics = self.attempt(None, self.attributes, sections.get("physics"), config.PHYSICS_PARAMS)
        defaults, defaults_ok = self.scenario_defaults(sections)
        if physics is not None and defaults_ok:
            if physics["timestep"] is None:
                physics["timestep"] = config.default_timestep(defaults.controller["rate"])
            else:
                self.attempt(None, self.check_rate, defaults.controller["rate"], physics["timestep"],
                             sections.get("controller"))
        robots: tuple[RobotSpec, ...] = ()
        extra_geoms: list[StaticGeom] = []
        if "robots" not in sections:
            self.errors.append(self.error("a scenario needs a <robots> section", root))
        else:  # with broken scenario settings, parsed for their own errors only (the checks need the settings)
            robots, extra_geoms = self.robots_checked(sections["robots"], defaults, defaults_ok)
        movers = tuple(self.movers(sections.get("movers"), robots))
        if robots and defaults_ok:
            self.check_fleet(robots, movers, defaults.controller["rate"])
            for mover in movers:
                self.attempt(None, self.check_mover_path, mover, robots)
        world_el = sections.get("world")
        world_xml = self.attempt("", self.world_xml, world_el)
        if self.errors:
            raise ScenarioErrors.of(self.errors)
        assert physics is not None
        name = head["name"] or Path(str(self.path)).stem
        return Scenario(
            name=name,
            path=Path(self.path) if isinstance(self.path, Path) else None,
            duration=head["duration"],
            seed=head["seed"],
            timestep=physics["timestep"],
            integrator=physics["integrator"],
            control_rate=defaults.controller["rate"],
            world_xml=world_xml,
            world_geoms=tuple(extra_geoms),
            world_line=getattr(world_el, "sourceline", None),
            robots=robots,
            movers=movers,
            source=etree.tostring(root, encoding="unicode"),
            line=root.sourceline,
            duration_option=self.overridden.get("duration", (None, None))[1],
        )

    def stray_text(self, root: Any) -> None:
        """Text between the elements of a scenario (outside <world>, which is MJCF) would be ignored: refuse it."""
        for el in root.iter():
            if el.tag == "world" or any(a.tag == "world" for a in el.iterancestors()):
                continue
            if (el.text or "").strip():
                self.errors.append(self.error(f"text is not allowed here ({_shown(el.text)}); "
                                              "settings are attributes", el))
            for child in el:
                if child.tag != "world" and (child.tail or "").strip():
                    self.errors.append(self.error(f"text is not allowed here ({_shown(child.tail)}); "
                                                  "settings are attributes", el))

    def sections(self, root: Any) -> dict[str, Any]:
        found: dict[str, Any] = {}
        for child in root:
            if child.tag not in TOP_LEVEL:
                self.errors.append(self.error(f"unknown element{did_you_mean(child.tag, TOP_LEVEL)}; a scenario "
                                              f"holds {', '.join(TOP_LEVEL)}", child))
            elif child.tag in found:
                self.errors.append(self.error("may appear only once", child))
            else:
                found[child.tag] = child
        for tag in ATTRIBUTES_ONLY:
            if tag in found and len(found[tag]):
                self.errors.append(self.error("takes attributes only, no child elements", found[tag][0]))
                del found[tag]
        return found

    def scenario_defaults(self, sections: dict[str, Any]) -> tuple[_Defaults, bool]:
        """The scenario-wide robot settings, and whether they parsed: each section's errors are recorded
        and its declared defaults stand in, so that the robots' own errors are found too."""
        before = len(self.errors)
        body_el = sections.get("robot_defaults")
        ctrl_el = sections.get("controller")
        params = {**config.ROBOT_PARAMS, **config.GOAL_PARAMS}
        values = self.attempt({k: p.default for k, p in params.items()}, self.attributes, body_el, params)
        body = {k: v for k, v in values.items() if k in config.ROBOT_PARAMS}
        goal = {k: v for k, v in values.items() if k in config.GOAL_PARAMS}
        if len(self.errors) == before:  # checked where written
            self.attempt(None, self.robot_body, body, body_el if body_el is not None else sections.get("robots"))
        nothing_moved: tuple[dict[str, str], dict[str, tuple[str, Any, str]]] = ({}, {})
        ctrl_attrs, sensor_moved = self.attempt(nothing_moved, self.moved_sensor_attributes, ctrl_el)
        controller = self.attempt(None, self.controller_attributes, _Attrs(ctrl_el, ctrl_attrs), {})
        if controller is None:
            controller = self.controller_attributes(None, {})
        elif ctrl_el is not None and "goal_axes" in ctrl_el.attrib:
            goal["goal_axes"] = self.attempt(goal["goal_axes"], self.moved_goal_axes, ctrl_el, ctrl_el.get("goal_axes"),
                                             controller)
        sensor = self.attempt(None, self.sensor_attributes, sections.get("sensor"), {}, sensor_moved)
        if sensor is None:
            sensor = self.sensor_attributes(None, {})
        return _Defaults(body, goal, controller, sensor), len(self.errors) == before

    def attributes(
        self, el: Any, params: dict[str, Param], base: dict[str, Any] | None = None
    ) -> dict[str, Any]:
        """Parse `el`'s attributes against `params`; anything not declared is an error."""
        values = dict(base) if base is not None else {k: p.default for k, p in params.items()}
        if el is None:
            return values
        problems: list[ScenarioError] = []  # every attribute's, together
        for key, text in el.attrib.items():
            if key.startswith(XSI):  # where an editor finds the schema: not a setting
                continue
            if key not in params:
                problems.append(self.error(f"unknown attribute{did_you_mean(key, params)}; allowed: "
                                           f"{', '.join(params)}", el, key))
                continue
            try:
                values[key] = self.parse(params[key], text, el, key)
            except ScenarioError as err:
                problems.append(err)
        if problems:
            raise ScenarioErrors.of(problems)
        return values

    def parse(self, param: Param, text: str, el: Any, key: str) -> Any:
        try:
            return param.parse(text)
        except ValueError as err:
            raise self.error(str(err), el, key) from None

    def moved_sensor_attributes(self, el: Any) -> tuple[dict[str, str], dict[str, tuple[str, Any, str]]]:
        """Controller attributes of `el`, and the sensor settings still written there (deprecated)."""
        attrs: dict[str, str] = {}
        moved: dict[str, tuple[str, Any, str]] = {}
        if el is None:
            return attrs, moved
        for key, text in el.attrib.items():
            new = config.MOVED.get(("controller", key))
            if new is not None and new[0] == "sensor":
                self.warn_moved(el, key, new)
                moved[new[1]] = (text, el, key)
            elif key != "goal_axes":
                attrs[key] = text
        return attrs, moved

    def moved_goal_axes(self, el: Any, text: str, controller: dict[str, Any]) -> tuple[float, float]:
        """Old `<controller goal_axes>`: the look-ahead point's ellipse; the goal set is wider by l."""
        old = self.parse(config.GOAL_PARAMS["goal_axes"], text, el, "goal_axes")
        lookahead = float(controller.get("lookahead") or 0.0)
        self.warn_moved(el, "goal_axes", ("robot_defaults", "goal_axes"),
                        f"it now bounds the robot centre: {old[0] + lookahead:g} {old[1] + lookahead:g} "
                        f"is the same goal")
        return old[0] + lookahead, old[1] + lookahead

    def controller_attributes(self, el: Any, base: dict[str, Any]) -> dict[str, Any]:
        """Controller settings: the common ones plus those of the chosen controller type."""
        common = config.CONTROLLER_PARAMS
        type_text = el.get("type") if el is not None else None
        ctype = type_text if type_text is not None else base.get("type", common["type"].default)
        if ctype not in CONTROLLERS:
            raise self.error(f"unknown controller {ctype!r}{did_you_mean(ctype, CONTROLLERS.names())}; known: "
                             f"{', '.join(CONTROLLERS.names())}", el, "type")
        params = {**common, **CONTROLLERS.params(ctype)}
        if base and base.get("type") != ctype:  # a new type starts from its own defaults
            base = {k: base[k] for k in common if k in base}
        start = {k: p.default for k, p in params.items()} | base
        values = self.attributes(el, params, start)
        values["type"] = ctype
        return values

    def sensor_attributes(self, el: Any, base: dict[str, Any],
                          moved: dict[str, tuple[str, Any, str]] | None = None) -> dict[str, Any]:
        """Sensor settings: common ones plus the type's; `moved` are (text, element, attribute) written elsewhere."""
        common = config.SENSOR_PARAMS
        moved = moved or {}
        type_text = el.get("type") if el is not None else None
        if type_text is None and "type" in moved:
            type_text = moved["type"][0]
        stype = type_text if type_text is not None else base.get("type", common["type"].default)
        if stype not in SENSORS:
            where = ((el, "type") if el is not None and "type" in el.attrib
                     else moved.get("type", (None, el, "type"))[1:])
            raise self.error(f"unknown sensor {stype!r}{did_you_mean(stype, SENSORS.names())}; known: "
                             f"{', '.join(SENSORS.names())}", *where)
        params = {**common, **SENSORS.params(stype)}
        if base and base.get("type") != stype:
            base = {k: base[k] for k in common if k in base}
        values = {k: p.default for k, p in params.items()} | base
        for key, (text, src, src_key) in moved.items():
            if key not in params:
                raise self.error(f"the {stype!r} sensor has no attribute {key!r}", src, src_key)
            if el is not None and key in el.attrib:  # which one holds would be a guess
                raise self.error(f"set twice: here (deprecated) and as <sensor {key}> on line {el.sourceline}; "
                                 f"keep only the <sensor> one", src, src_key)
            values[key] = self.parse(params[key], text, src, src_key)
        values = self.attributes(el, params, values)
        values["type"] = stype
        return values

    def check_rate(self, rate: float, timestep: float, el: Any) -> None:
        ratio = 1.0 / (rate * timestep)
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise self.error(
                f"the control period 1/{rate:g} s must be a whole number of physics steps ({timestep:g} s)",
                el,
                "rate",
            )

    def world_xml(self, el: Any) -> str:
        if el is None:
            return ""
        if len(el.attrib):
            raise self.error("takes no attributes (its children are MJCF)", el, next(iter(el.attrib)))
        self.refuse_text(el)
        el = copy.deepcopy(el)  # a copy (lines kept, entities refused already): include paths are made absolute
        for include in el.iter("include"):
            self.include(include)
        for many in el.iter(*MANIFOLD):
            self.check_copies(many)
        return "".join(etree.tostring(child, encoding="unicode") for child in el)

    def refuse_text(self, world: Any) -> None:
        """Text or CDATA in <world> would be dropped by MuJoCo without a word (MJCF holds no text)."""
        for el in world.iter():
            for text, holder in ((el.text, el), *((child.tail, el) for child in el)):
                if (text or "").strip():
                    raise self.error(f"text is not allowed in <world> ({_shown(text)}): MJCF is elements and "
                                     "attributes only, and MuJoCo would ignore it", holder)

    def include(self, el: Any) -> None:
        """An MJCF <include> in <world>: its file is relative to the scenario, as every path is."""
        file = el.get("file")
        if file is None:
            raise self.error("is required", el, "file")
        path = self.base_dir / file
        if not resources.is_file(path):
            raise self.error(f"included file not found: {path}", el, "file")
        path = path.resolve()
        el.set("file", str(path))
        included = self.included_root(path, el)
        outer = _copies(el)
        for many in included.iter(*MANIFOLD):
            self.check_copies(many, outer, el)
        if next(included.iter("include"), None) is not None:
            raise self.error(f"{path} includes another file; an included file must not include others", el, "file")

    def included_root(self, path: Path, el: Any) -> Any:
        """The included MJCF, read as the scenario is (no DTD, no entities), errors at the <include>."""
        try:
            root = etree.parse(str(path), etree.XMLParser(**XML_PARSER)).getroot()
            refuse_dtd(root, path)
        except (OSError, etree.XMLSyntaxError) as err:
            raise self.error(f"cannot read the included file {path}: {err}", el, "file") from None
        except ScenarioError as err:
            raise self.error(f"included file {path}: {err.message}", el, "file") from None
        return root

    def check_copies(self, el: Any, outer: int = 1, at: Any = None) -> None:
        """`outer`: the copies the include holding `el` is in (`at`, where the error is reported)."""
        copies = outer * _copies(el)
        if copies > MAX_WORLD_COPIES:
            inside = "" if at is None else f" (line {el.sourceline} of the included file)"
            what = "nested <replicate> elements make" if el.tag == "replicate" else f"<{el.tag} count> makes"
            raise self.error(f"{what} {copies} copies{inside}; at most {MAX_WORLD_COPIES} (mjnav.constants."
                             "MAX_WORLD_COPIES: each copy is a body, geom or flex vertex MuJoCo builds)",
                             el if at is None else at, "count" if at is None else "file")

    # -- robots ----------------------------------------------------------------------------

    def robots_checked(self, el: Any, defaults: _Defaults, check: bool = True
                       ) -> tuple[tuple[RobotSpec, ...], list[StaticGeom]]:
        """The robots of <robots>, and their whole-scenario checks once each of them parsed (and `check`)."""
        before = len(self.errors)
        robots, geoms = self.robots(el, defaults)
        if check and len(self.errors) == before:
            self.attempt(None, self.check_robots, robots, el)
        return robots, geoms

    def robots(self, el: Any, defaults: _Defaults) -> tuple[tuple[RobotSpec, ...], list[StaticGeom]]:
        if len(el.attrib):
            self.errors.append(self.error("takes no attributes", el, next(iter(el.attrib))))
        robots: list[RobotSpec] = []
        geoms: list[StaticGeom] = []
        keepouts: list[Keepout] = []
        explicit = [child for child in el if child.tag == "robot"]
        if len(explicit) > MAX_ROBOTS:  # counted before any is parsed
            self.errors.append(self.too_many(explicit[MAX_ROBOTS], None))
            return (), geoms
        for index, child in enumerate(el):
            if child.tag == "robot":
                if len(robots) >= MAX_ROBOTS:
                    self.errors.append(self.too_many(child, None))
                    break
                robots.extend(self.attempt([], self.robot, child, index, defaults))
            elif child.tag in GENERATORS:
                layout, settings = self.attempt((Layout(), defaults), self.generated, child, index, defaults, keepouts)
                if len(robots) + len(layout.robots) > MAX_ROBOTS:
                    self.errors.append(self.too_many(child, "count"))
                    break
                robots.extend(self.attempt([], self.make_robots, child, layout.robots, settings))
                geoms.extend(dataclasses.replace(g, line=child.sourceline, element=child.tag) for g in layout.geoms)
                keepouts.extend(layout.keepouts)
            else:
                makers = ("robot", *GENERATORS.names())
                self.errors.append(self.error(f"unknown element{did_you_mean(child.tag, makers)}; <robots> holds "
                                              f"{', '.join(makers)}", child))
        return tuple(robots), geoms

    def too_many(self, el: Any, attribute: str | None) -> ScenarioError:
        return self.error(f"more than {MAX_ROBOTS} robots in the scenario (mjnav.constants.MAX_ROBOTS)", el, attribute)

    def split_overrides(self, el: Any, own: dict[str, Param]) -> dict[str, dict[str, str]]:
        """Sort an element's attributes into its own, body, goal, controller and moved sensor ones."""
        parts: dict[str, dict[str, str]] = {"own": {}, "body": {}, "goal": {}, "controller": {}, "sensor": {}}
        ctrl_keys = set(all_controller_params())
        for key, text in el.attrib.items():
            moved = config.MOVED.get(("controller", key))
            if key in own:
                parts["own"][key] = text
            elif key in config.ROBOT_PARAMS:
                parts["body"][key] = text
            elif key in config.GOAL_PARAMS:
                parts["goal"][key] = text
            elif key in PER_ROBOT_FORBIDDEN:
                raise self.error("cannot be set per robot: all robots share the control clock of <controller>",
                                 el, key)
            elif moved is not None and moved[0] == "sensor":
                self.warn_moved(el, key, ("sensor", moved[1]), "as a child element of this one")
                parts["sensor"][moved[1]] = text
            elif key in ctrl_keys:
                parts["controller"][key] = text
            else:
                allowed = ", ".join([*own, "robot_defaults, goal and controller attributes"])
                known = [*own, *config.ROBOT_PARAMS, *config.GOAL_PARAMS, *ctrl_keys]
                raise self.error(f"unknown attribute{did_you_mean(key, known)}; allowed: {allowed}", el, key)
        return parts

    def resolve(self, el: Any, parts: dict[str, dict[str, str]], defaults: _Defaults) -> _Defaults:
        """The settings in force for the robots `el` makes: defaults with its overrides on top."""
        body = dict(defaults.body)
        for key, text in parts["body"].items():
            body[key] = self.parse(config.ROBOT_PARAMS[key], text, el, key)
        goal = self.attributes(_Attrs(el, parts["goal"]), config.GOAL_PARAMS, defaults.goal)
        controller = self.controller_attributes(_Attrs(el, parts["controller"]), defaults.controller)
        sensor_el = self.sensor_child(el)
        moved = {k: (text, el, k) for k, text in parts["sensor"].items()}
        sensor = self.sensor_attributes(sensor_el, defaults.sensor, moved)
        return _Defaults(body, goal, controller, sensor)

    def sensor_child(self, el: Any) -> Any:
        found = None
        for child in el:
            if child.tag != "sensor":
                raise self.error(f"unknown child element{did_you_mean(child.tag, ['sensor'])}; <{el.tag}> may "
                                 "hold one <sensor>", child)
            if found is not None:
                raise self.error("may appear only once", child)
            if len(child):
                raise self.error("takes attributes only, no child elements", child[0])
            found = child
        return found

    def robot_body(self, values: dict[str, Any], el: Any) -> RobotBody:
        model = Path(values["model"])
        if not model.is_absolute():
            model = self.base_dir / model
        if not resources.is_file(model):  # a symlink loop is not a file either
            raise self.error(f"robot model file not found: {model}", el, "model")
        if model.suffix.lower() != ".xml":  # MuJoCo picks its decoder by the suffix
            raise self.error(f"a robot model is an MJCF file ending in .xml, got {model.name!r}", el, "model")
        model = model.resolve()
        if values["track_width"] / 2 + WHEEL_HALF_WIDTH > values["body_radius"]:
            raise self.error(
                f"the wheels (track_width {values['track_width']:g} m) must fit inside the body "
                f"(body_radius {values['body_radius']:g} m)",
                el,
                "track_width",
            )
        return RobotBody(model=model, **{k: v for k, v in values.items() if k != "model"})

    def make_robot(self, el: Any, placement: Placement, settings: _Defaults) -> RobotSpec:
        ctrl = settings.controller
        sensor = settings.sensor
        spec = RobotSpec(
            name=placement.name,
            start=placement.start,
            yaw=placement.yaw,
            goal=Goal(placement.goal, settings.goal["goal_axes"]),
            body=self.robot_body(settings.body, el),
            sensor=SensorSpec(sensor["type"], sensor["radius"],
                              {k: v for k, v in sensor.items() if k not in config.SENSOR_PARAMS},
                              sensor["position_noise"], sensor["velocity_noise"], sensor["latency"],
                              sensor["dropout"]),
            controller=ControllerSpec(
                ctrl["type"], ctrl["safety_radius"], ctrl["obstacle_margin"],
                {k: v for k, v in ctrl.items() if k not in config.CONTROLLER_PARAMS},
            ),
            line=el.sourceline,
        )
        if spec.sensor.radius <= spec.controller.safety_radius:
            raise self.error(
                f"the sensor radius ({spec.sensor.radius:g}) must exceed safety_radius "
                f"({spec.controller.safety_radius:g}), or no neighbour is ever sensed in time", el, "radius")
        problem = CONTROLLERS.get(ctrl["type"]).check_robot(spec)
        if problem is not None:
            raise self.error(problem[1], el, problem[0])
        return spec

    def make_robots(self, el: Any, placements: list[Placement], settings: _Defaults) -> list[RobotSpec]:
        return [self.make_robot(el, p, settings) for p in placements]

    def robot(self, el: Any, index: int, defaults: _Defaults) -> list[RobotSpec]:
        parts = self.split_overrides(el, ROBOT_OWN)
        for key in ("pos", "goal"):
            if key not in parts["own"]:
                raise self.error("is required", el, key)
        values = {k: self.parse(ROBOT_OWN[k], v, el, k) for k, v in parts["own"].items()}
        start, goal = values["pos"], values["goal"]
        yaw = values.get("yaw", heading(start, goal))
        placement = Placement(values.get("name", f"r{index}"), start, goal, yaw)
        return [self.make_robot(el, placement, self.resolve(el, parts, defaults))]

    def generated(self, el: Any, index: int, defaults: _Defaults,
                  keepouts: list[Keepout]) -> tuple[Layout, _Defaults]:
        gen = GENERATORS.get(el.tag)
        parts = self.split_overrides(el, gen.PARAMS)
        for key in gen.REQUIRED:
            if key not in parts["own"]:
                raise self.error("is required", el, key)
        values = {k: p.default for k, p in gen.PARAMS.items()}
        values.update({k: self.parse(gen.PARAMS[k], v, el, k) for k, v in parts["own"].items()})
        if values.get("prefix", "") is None:
            values["prefix"] = f"{el.tag[0]}{index}_"
        rng = seeded_rng(values.get("seed"), self.seed, index)
        try:
            layout = gen().generate(values, rng, keepouts)
        except ValueError as err:
            attribute, _, message = str(err).partition(": ")
            raise self.error(message, el, attribute) from None
        return layout, self.resolve(el, parts, defaults)

    # -- movers ------------------------------------------------------------------------------

    def movers(self, el: Any, robots: tuple[RobotSpec, ...]) -> Iterable[MoverSpec]:
        if el is None:
            return
        if len(el.attrib):
            self.errors.append(self.error("takes no attributes", el, next(iter(el.attrib))))
        if len(el) > MAX_MOVERS:
            self.errors.append(self.error(f"{len(el)} movers; at most {MAX_MOVERS} (mjnav.constants.MAX_MOVERS)",
                                          el[MAX_MOVERS]))
            return
        names = {r.name for r in robots}
        for index, child in enumerate(el):
            none: list[MoverSpec] = []
            yield from self.attempt(none, self.mover, child, index, names)

    def mover(self, el: Any, index: int, names: set[str]) -> list[MoverSpec]:
        if el.tag != "mover":
            raise self.error(f"unknown element{did_you_mean(el.tag, ['mover'])}; <movers> holds mover", el)
        if len(el):
            raise self.error("takes attributes only, no child elements", el[0])
        values = self.attributes(el, MOVER_OWN)
        if values["path"] is None:
            raise self.error("is required", el, "path")
        path = self.waypoints(values["path"], el)
        name = values["name"] or f"m{index}"
        if name in names:
            raise self.error(f"name {name!r} is already used", el, "name")
        names.add(name)
        return [MoverSpec(name, values["radius"], values["speed"], path, values["loop"], el.sourceline)]

    def waypoints(self, text: str, el: Any) -> tuple[tuple[float, float], ...]:
        point = Param("vec2", None, "waypoint")
        parts = [p for p in text.split(";") if p.strip()]
        if not parts:
            raise self.error("needs at least one waypoint 'x y'", el, "path")
        return tuple(self.parse(point, p, el, "path") for p in parts)

    def check_mover_path(self, mover: MoverSpec, robots: tuple[RobotSpec, ...]) -> None:
        """A mover may not start on a robot (an error); a path through a robot's start is warned of (the robot
        may be gone when the mover comes), both at the mover's line."""
        starts = np.array([r.start for r in robots], dtype=float)
        reach = mover.radius + np.array([r.body.body_radius for r in robots])
        where = _Line(mover.line, "mover")
        first = np.linalg.norm(starts - np.array(mover.path[0]), axis=1)
        if (hit := np.flatnonzero(first < reach)).size:
            raise self.error(f"mover {mover.name!r} starts on robot {robots[hit[0]].name!r} (centres "
                             f"{first[hit[0]]:.3g} m apart, less than the two radii {reach[hit[0]]:.3g} m)",
                             where, "path")
        gap = _path_distance(mover.path, mover.loop, starts)
        if (hit := np.flatnonzero(gap < reach)).size:
            warnings.warn_explicit(
                f"{self.path}:{mover.line}: <mover name={mover.name!r}> attribute 'path': passes within "
                f"{gap[hit[0]]:.3g} m of the start of robot {robots[hit[0]].name!r} (less than the two radii "
                f"{reach[hit[0]]:.3g} m)" + (f", and near {hit.size - 1} other robots' starts" if hit.size > 1 else ""),
                ScenarioWarning, str(self.path), mover.line or 0)

    # -- whole-scenario checks ---------------------------------------------------------------

    def check_robots(self, robots: tuple[RobotSpec, ...], el: Any) -> None:
        if not robots:
            raise self.error("no robots defined", el)
        errors: list[ScenarioError] = []
        seen: dict[str, RobotSpec] = {}
        for spec in robots:
            if spec.name in seen:
                errors.append(self.error(f"duplicate robot name {spec.name!r}", _Line(spec.line, "robot"), "name"))
            seen[spec.name] = spec
        largest = max(s.body.body_radius for s in robots)
        for spec in robots:
            needed = spec.body.body_radius + largest
            if spec.controller.safety_radius < needed - 1e-12:
                errors.append(self.error(
                    f"safety_radius {spec.controller.safety_radius:g} m of robot {spec.name!r} "
                    f"is smaller than two body radii ({needed:g} m): robots could touch",
                    _Line(spec.line, "robot"),
                    "safety_radius",
                ))
        errors.extend(e for i, j in self.close_pairs(robots) for e in self.check_pair(robots[i], robots[j]))
        if errors:
            raise ScenarioErrors.of(errors)

    def check_fleet(self, robots: tuple[RobotSpec, ...], movers: tuple[MoverSpec, ...], rate: float) -> None:
        """Each controller's checks against the scenario's declared bounds (one error per robot element)."""
        fleet, seen = fleet_bounds(robots, movers), set()
        for spec in robots:
            problem = CONTROLLERS.get(spec.controller.type).check_in_fleet(spec, fleet, 1.0 / rate)
            if problem is not None and (spec.line, problem) not in seen:
                seen.add((spec.line, problem))
                self.errors.append(self.error(problem[1], _Line(spec.line, "robot"), problem[0]))

    @staticmethod
    def close_pairs(robots: tuple[RobotSpec, ...]) -> list[tuple[int, int]]:
        """Pairs (i < j, sorted) whose starts or goals are close enough to fail `check_pair` (k-d trees)."""
        starts = np.array([r.start for r in robots])
        goals = np.array([r.goal.center for r in robots])
        overlap = 2 * max(r.body.body_radius for r in robots)
        spacing = max(r.controller.safety_radius for r in robots)
        pairs = cKDTree(starts).query_pairs(overlap) | cKDTree(goals).query_pairs(spacing)
        return sorted(pairs)

    def check_pair(self, a: RobotSpec, b: RobotSpec) -> list[ScenarioError]:
        gap = math.dist(a.start, b.start)
        if gap < a.body.body_radius + b.body.body_radius:
            return [self.error(
                f"robots {a.name!r} and {b.name!r} start overlapping ({gap:.3f} m apart)",
                _Line(b.line, "robot"),
                "pos",
            )]
        need = max(a.controller.safety_radius, b.controller.safety_radius)
        gap = math.dist(a.goal.center, b.goal.center)
        if gap < need:
            return [self.error(
                f"goals of {a.name!r} and {b.name!r} are {gap:.3f} m apart, closer than the "
                f"safety radius {need:g} m: both cannot be reached",
                _Line(b.line, "robot"),
                "goal",
            )]
        return []


class _Attrs:
    """An element seen through a subset of its attributes (for overrides written on it)."""

    def __init__(self, el: Any, attrib: dict[str, str]) -> None:
        self.attrib = attrib
        self.tag = el.tag if el is not None else "robot_defaults"
        self.sourceline = el.sourceline if el is not None else None
        self._el = el

    def get(self, key: str, default: Any = None) -> Any:
        if key == "name" and self._el is not None:  # errors name the robot element itself
            return self._el.get("name", default)
        return self.attrib.get(key, default)

    def __iter__(self) -> Iterable[Any]:
        return iter(())

    def __len__(self) -> int:
        return 0


@dataclass(frozen=True)
class _Line:
    """A stand-in element carrying only a line, for errors found after parsing."""

    sourceline: int | None
    tag: str


def _copies(el: Any) -> int:
    """Copies MuJoCo makes of `el` (a flexcomp's or composite's points) through the <replicate> elements holding
    it (itself included)."""
    copies = 1
    for many in (el, *el.iterancestors("replicate")):
        if many.tag not in MANIFOLD:
            continue
        counts = many.get("count", "1").split()
        if all(re.fullmatch(r"\+?[0-9]{1,30}", n) for n in counts):  # MuJoCo reads "+1000000" too; it judges the rest
            copies *= math.prod(int(n) for n in counts)
    return copies


def _describe(el: Any) -> str:
    tag = _tag(el)
    name = el.get("name") if hasattr(el, "get") else None
    return f"{tag} name='{name}'" if name else tag


def _tag(el: Any) -> str:
    """An element's tag; entity references and other nodes have none of their own."""
    tag = getattr(el, "tag", "?")
    return tag if isinstance(tag, str) else "&entity;"


def _shown(text: str, limit: int = 30) -> str:
    text = text.strip()
    return repr(text if len(text) <= limit else text[:limit] + "...")


def _path_distance(path: tuple[tuple[float, float], ...], loop: bool, points: np.ndarray) -> np.ndarray:
    """(n,) each point's distance to a mover's path (its segments, the closing one too when it loops)."""
    corners = np.array(path, dtype=float)
    ends = np.roll(corners, -1, axis=0) if loop else corners[1:]
    best: np.ndarray = np.linalg.norm(points - corners[0], axis=1)
    for a, b in zip(corners, ends, strict=False):  # one segment at a time: n points, never n x k
        span = b - a
        t = np.clip((points - a) @ span / max(float(span @ span), 1e-300), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + t[:, None] * span), axis=1))
    return best
