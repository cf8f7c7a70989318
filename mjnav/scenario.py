"""Scenario XML -> validated `Scenario` object.

Everything a scenario file can say is checked here, before any MuJoCo model exists: unknown
elements and attributes, value types and counts, and physically impossible set-ups. Errors are
`ScenarioError`s naming the file, line, element and attribute.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from lxml import etree

from mjnav import config
from mjnav.constants import WHEEL_HALF_WIDTH
from mjnav.controllers import controller_params, controller_names
from mjnav.movers import MoverSpec
from mjnav.params import Param, at_least, positive

TOP_LEVEL = ("physics", "robot_defaults", "controller", "world", "robots", "movers")
PER_ROBOT_FORBIDDEN = ("rate",)  # one control clock for the whole scenario


class ScenarioError(Exception):
    """A problem with a scenario, located as precisely as the input allows."""

    def __init__(
        self,
        message: str,
        *,
        path: Path | str | None = None,
        line: int | None = None,
        element: str | None = None,
        attribute: str | None = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.path = str(path) if path is not None else "<string>"
        self.line = line
        self.element = element
        self.attribute = attribute

    def __str__(self) -> str:
        where = self.path + (f":{self.line}" if self.line else "")
        what = f"<{self.element}>" if self.element else ""
        if self.attribute:
            what += f" attribute '{self.attribute}'"
        return f"{where}: {what + ': ' if what else ''}{self.message}"


@dataclass(frozen=True)
class RobotBody:
    """Physical parameters of one robot, as they go into its MuJoCo model."""

    model: Path
    wheel_radius: float
    track_width: float
    body_radius: float
    mass: float
    max_wheel_speed: float
    max_acceleration: float


@dataclass(frozen=True)
class RobotSpec:
    name: str
    start: tuple[float, float]
    yaw: float
    goal: tuple[float, float]
    body: RobotBody
    controller: dict[str, Any]  # 'type', the common controller settings and the type's own
    line: int | None = None


@dataclass(frozen=True)
class Scenario:
    name: str
    path: Path | None
    duration: float
    seed: int
    timestep: float
    integrator: str
    control_rate: float
    world_xml: str  # MJCF worldbody children, passed through to MuJoCo
    world_line: int | None
    robots: tuple[RobotSpec, ...]
    movers: tuple[MoverSpec, ...] = ()

    @property
    def control_period(self) -> float:
        return 1.0 / self.control_rate

    @property
    def substeps(self) -> int:
        return round(self.control_period / self.timestep)

    def robot(self, name: str) -> RobotSpec:
        for spec in self.robots:
            if spec.name == name:
                return spec
        raise KeyError(name)


def load(path: str | Path, overrides: dict[str, str] | None = None) -> Scenario:
    """Parse and validate a scenario file; `overrides` set scenario-wide attributes first."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError("no such scenario file", path=path)
    try:
        tree = etree.parse(str(path), etree.XMLParser(remove_comments=True))
    except etree.XMLSyntaxError as err:
        raise ScenarioError(f"malformed XML: {err.msg}", path=path, line=err.lineno) from None
    root = tree.getroot()
    apply_overrides(root, overrides or {}, path)
    return _Parser(path, path.parent).scenario(root)


def apply_overrides(root: Any, overrides: dict[str, str], path: Path | str) -> None:
    """Set attributes where they belong: <scenario>, <physics>, <robot_defaults> or <controller>.

    Per-robot attributes in the file still win over these, as they win over the defaults.
    """
    owners = {"scenario": config.SCENARIO_PARAMS, "physics": config.PHYSICS_PARAMS,
              "robot_defaults": config.ROBOT_PARAMS, "controller": _all_controller_params()}
    for key, value in overrides.items():
        tag = next((t for t, params in owners.items() if key in params), None)
        if tag is None:
            raise ScenarioError(f"--set: unknown setting {key!r}", path=path)
        el = root if tag == "scenario" else root.find(tag)
        if el is None:
            el = etree.SubElement(root, tag)
        el.set(key, value)


def _all_controller_params() -> dict[str, Param]:
    params = dict(config.CONTROLLER_PARAMS)
    for name in controller_names():
        params.update(controller_params(name))
    return params


def loads(text: str, base_dir: str | Path = ".", name: str = "<string>") -> Scenario:
    try:
        root = etree.fromstring(text.encode(), etree.XMLParser(remove_comments=True))
    except etree.XMLSyntaxError as err:
        raise ScenarioError(f"malformed XML: {err.msg}", path=name, line=err.lineno) from None
    return _Parser(name, Path(base_dir)).scenario(root)


class _Parser:
    def __init__(self, path: Path | str, base_dir: Path) -> None:
        self.path = path
        self.base_dir = base_dir

    def error(self, message: str, el: Any = None, attribute: str | None = None) -> ScenarioError:
        return ScenarioError(
            message,
            path=self.path,
            line=getattr(el, "sourceline", None),
            element=_describe(el) if el is not None else None,
            attribute=attribute,
        )

    # -- top level -----------------------------------------------------------------------

    def scenario(self, root: Any) -> Scenario:
        if root.tag != "scenario":
            raise self.error(f"the root element must be <scenario>, got <{root.tag}>", root)
        head = self.attributes(root, config.SCENARIO_PARAMS)
        sections = self.sections(root)
        physics = self.attributes(sections.get("physics"), config.PHYSICS_PARAMS)
        body_defaults = self.attributes(sections.get("robot_defaults"), config.ROBOT_PARAMS)
        self.robot_body(body_defaults, sections.get("robot_defaults", root))  # checked where written
        ctrl_el = sections.get("controller")
        ctrl_defaults = self.controller_attributes(ctrl_el, {}, config.CONTROLLER_PARAMS)
        self.check_rate(ctrl_defaults["rate"], physics["timestep"], ctrl_el)
        if "robots" not in sections:
            raise self.error("a scenario needs a <robots> section", root)
        robots = tuple(self.robots(sections["robots"], body_defaults, ctrl_defaults))
        self.check_robots(robots, sections["robots"])
        movers = tuple(self.movers(sections.get("movers"), robots))
        world_el = sections.get("world")
        name = head["name"] or Path(str(self.path)).stem
        return Scenario(
            name=name,
            path=Path(self.path) if isinstance(self.path, Path) else None,
            duration=head["duration"],
            seed=head["seed"],
            timestep=physics["timestep"],
            integrator=physics["integrator"],
            control_rate=ctrl_defaults["rate"],
            world_xml=_world_xml(world_el),
            world_line=getattr(world_el, "sourceline", None),
            robots=robots,
            movers=movers,
        )

    def sections(self, root: Any) -> dict[str, Any]:
        found: dict[str, Any] = {}
        for child in root:
            if child.tag not in TOP_LEVEL:
                raise self.error(
                    f"unknown element; a scenario holds {', '.join(TOP_LEVEL)}", child
                )
            if child.tag in found:
                raise self.error("may appear only once", child)
            found[child.tag] = child
        for tag in ("physics", "robot_defaults", "controller"):
            if tag in found and len(found[tag]):
                raise self.error("takes attributes only, no child elements", found[tag][0])
        return found

    def attributes(
        self, el: Any, params: dict[str, Param], base: dict[str, Any] | None = None
    ) -> dict[str, Any]:
        """Parse `el`'s attributes against `params`; anything not declared is an error."""
        values = dict(base) if base is not None else {k: p.default for k, p in params.items()}
        if el is None:
            return values
        for key, text in el.attrib.items():
            if key not in params:
                raise self.error(f"unknown attribute; allowed: {', '.join(params)}", el, key)
            values[key] = self.parse(params[key], text, el, key)
        return values

    def parse(self, param: Param, text: str, el: Any, key: str) -> Any:
        try:
            return param.parse(text)
        except ValueError as err:
            raise self.error(str(err), el, key) from None

    def controller_attributes(
        self, el: Any, base: dict[str, Any], common: dict[str, Param]
    ) -> dict[str, Any]:
        """Controller settings: the common ones plus those of the chosen controller type."""
        type_text = el.get("type") if el is not None else None
        ctype = type_text if type_text is not None else base.get("type", common["type"].default)
        if ctype not in controller_names():
            raise self.error(
                f"unknown controller {ctype!r}; known: {', '.join(controller_names())}", el, "type"
            )
        params = {**common, **controller_params(ctype)}
        if base and base.get("type") != ctype:  # a new type starts from its own defaults
            base = {k: base[k] for k in common if k in base}
        start = {k: p.default for k, p in params.items()} | base
        values = self.attributes(el, params, start)
        values["type"] = ctype
        if values["sensing_radius"] <= values["safety_radius"]:
            raise self.error(
                f"sensing_radius ({values['sensing_radius']:g}) must exceed safety_radius "
                f"({values['safety_radius']:g}), or no neighbour is ever sensed in time",
                el,
                "sensing_radius",
            )
        return values

    def check_rate(self, rate: float, timestep: float, el: Any) -> None:
        ratio = 1.0 / (rate * timestep)
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise self.error(
                f"the control period 1/{rate:g} s must be a whole number of physics steps "
                f"({timestep:g} s)",
                el,
                "rate",
            )

    # -- robots ----------------------------------------------------------------------------

    def robots(self, el: Any, body: dict[str, Any], ctrl: dict[str, Any]) -> Iterable[RobotSpec]:
        if len(el.attrib):
            raise self.error("takes no attributes", el, next(iter(el.attrib)))
        makers = {"robot": self.robot, "circle": self.circle, "line": self.line}
        for index, child in enumerate(el):
            if child.tag not in makers:
                raise self.error(f"unknown element; <robots> holds {', '.join(makers)}", child)
            yield from makers[child.tag](child, index, body, ctrl)

    def split_overrides(
        self, el: Any, own: dict[str, Param]
    ) -> tuple[dict[str, str], dict[str, str], dict[str, str]]:
        """Split attributes into the element's own, robot-body overrides and controller overrides."""
        mine, body, ctrl = {}, {}, {}
        ctrl_keys = set(_all_controller_params())
        for key, text in el.attrib.items():
            if key in own:
                mine[key] = text
            elif key in config.ROBOT_PARAMS:
                body[key] = text
            elif key in PER_ROBOT_FORBIDDEN:
                raise self.error(
                    "cannot be set per robot: all robots share the control clock of <controller>",
                    el,
                    key,
                )
            elif key in ctrl_keys:
                ctrl[key] = text
            else:
                allowed = ", ".join([*own, "robot_defaults and controller attributes"])
                raise self.error(f"unknown attribute; allowed: {allowed}", el, key)
        return mine, body, ctrl

    def resolve(
        self, el: Any, body_over: dict[str, str], ctrl_over: dict[str, str],
        body: dict[str, Any], ctrl: dict[str, Any],
    ) -> tuple[RobotBody, dict[str, Any]]:
        body_values = dict(body)
        for key, text in body_over.items():
            body_values[key] = self.parse(config.ROBOT_PARAMS[key], text, el, key)
        ctrl_el = _Attrs(el, ctrl_over)
        ctrl_values = self.controller_attributes(ctrl_el, ctrl, config.CONTROLLER_PARAMS)
        return self.robot_body(body_values, el), ctrl_values

    def robot_body(self, values: dict[str, Any], el: Any) -> RobotBody:
        model = Path(values["model"])
        if not model.is_absolute():
            model = (self.base_dir / model).resolve()
        if not model.is_file():
            raise self.error(f"robot model file not found: {model}", el, "model")
        if values["track_width"] / 2 + WHEEL_HALF_WIDTH > values["body_radius"]:
            raise self.error(
                f"the wheels (track_width {values['track_width']:g} m) must fit inside the body "
                f"(body_radius {values['body_radius']:g} m)",
                el,
                "track_width",
            )
        return RobotBody(model=model, **{k: v for k, v in values.items() if k != "model"})

    def robot(self, el: Any, index: int, body: dict[str, Any], ctrl: dict[str, Any]):
        own = {
            "name": Param("str", f"r{index}", "robot name"),
            "pos": Param("vec2", None, "start position x y (m)"),
            "yaw": Param("float", None, "start heading (rad); default: facing the goal"),
            "goal": Param("vec2", None, "goal position x y (m)"),
        }
        mine, body_over, ctrl_over = self.split_overrides(el, own)
        for key in ("pos", "goal"):
            if key not in mine:
                raise self.error("is required", el, key)
        values = {k: self.parse(own[k], v, el, k) for k, v in mine.items()}
        start, goal = values["pos"], values["goal"]
        yaw = values.get("yaw", _heading(start, goal))
        robot_body, ctrl_values = self.resolve(el, body_over, ctrl_over, body, ctrl)
        name = values.get("name", own["name"].default)
        yield RobotSpec(name, start, yaw, goal, robot_body, ctrl_values, el.sourceline)

    def circle(self, el: Any, index: int, body: dict[str, Any], ctrl: dict[str, Any]):
        own = {
            "count": Param("int", None, "number of robots", at_least(1)),
            "radius": Param("float", None, "circle radius (m)", positive),
            "center": Param("vec2", (0.0, 0.0), "circle centre x y (m)"),
            "phase": Param("float", 0.0, "angle of the first robot (rad)"),
            "prefix": Param("str", f"c{index}_", "robot names are prefix + index"),
        }
        values, body_over, ctrl_over = self.generator_values(el, own, ("count", "radius"))
        robot_body, ctrl_values = self.resolve(el, body_over, ctrl_over, body, ctrl)
        cx, cy = values["center"]
        for k in range(values["count"]):
            angle = values["phase"] + 2 * math.pi * k / values["count"]
            start = (cx + values["radius"] * math.cos(angle), cy + values["radius"] * math.sin(angle))
            goal = (2 * cx - start[0], 2 * cy - start[1])
            name = f"{values['prefix']}{k}"
            yield RobotSpec(name, start, _heading(start, goal), goal, robot_body, ctrl_values, el.sourceline)

    def line(self, el: Any, index: int, body: dict[str, Any], ctrl: dict[str, Any]):
        own = {
            "count": Param("int", None, "number of robots", at_least(1)),
            "from": Param("vec2", None, "first start x y (m)"),
            "to": Param("vec2", None, "last start x y (m)"),
            "shift": Param("vec2", None, "goal = start + shift (m)"),
            "prefix": Param("str", f"l{index}_", "robot names are prefix + index"),
        }
        values, body_over, ctrl_over = self.generator_values(el, own, ("count", "from", "to", "shift"))
        robot_body, ctrl_values = self.resolve(el, body_over, ctrl_over, body, ctrl)
        (x0, y0), (x1, y1), (dx, dy) = values["from"], values["to"], values["shift"]
        n = values["count"]
        for k in range(n):
            t = k / (n - 1) if n > 1 else 0.0
            start = (x0 + t * (x1 - x0), y0 + t * (y1 - y0))
            goal = (start[0] + dx, start[1] + dy)
            name = f"{values['prefix']}{k}"
            yield RobotSpec(name, start, math.atan2(dy, dx), goal, robot_body, ctrl_values, el.sourceline)

    def generator_values(self, el: Any, own: dict[str, Param], required: tuple[str, ...]):
        mine, body_over, ctrl_over = self.split_overrides(el, own)
        for key in required:
            if key not in mine:
                raise self.error("is required", el, key)
        values = {k: p.default for k, p in own.items()}
        values.update({k: self.parse(own[k], v, el, k) for k, v in mine.items()})
        return values, body_over, ctrl_over

    # -- movers ------------------------------------------------------------------------------

    def movers(self, el: Any, robots: tuple[RobotSpec, ...]) -> Iterable[MoverSpec]:
        if el is None:
            return
        if len(el.attrib):
            raise self.error("takes no attributes", el, next(iter(el.attrib)))
        own = {
            "name": Param("str", None, "mover name"),
            "radius": Param("float", 0.25, "body radius (m)", positive),
            "speed": Param("float", 0.5, "speed along the path (m/s)", positive),
            "path": Param("str", None, "waypoints 'x y; x y; ...' (m)"),
            "loop": Param("bool", True, "return to the first waypoint and go on"),
        }
        names = {r.name for r in robots}
        for index, child in enumerate(el):
            if child.tag != "mover":
                raise self.error("unknown element; <movers> holds mover", child)
            values = self.attributes(child, own)
            if values["path"] is None:
                raise self.error("is required", child, "path")
            path = self.waypoints(values["path"], child)
            name = values["name"] or f"m{index}"
            if name in names:
                raise self.error(f"name {name!r} is already used", child, "name")
            names.add(name)
            yield MoverSpec(name, values["radius"], values["speed"], path, values["loop"], child.sourceline)

    def waypoints(self, text: str, el: Any) -> tuple[tuple[float, float], ...]:
        point = Param("vec2", None, "waypoint")
        parts = [p for p in text.split(";") if p.strip()]
        if not parts:
            raise self.error("needs at least one waypoint 'x y'", el, "path")
        return tuple(self.parse(point, p, el, "path") for p in parts)

    # -- whole-scenario checks ---------------------------------------------------------------

    def check_robots(self, robots: tuple[RobotSpec, ...], el: Any) -> None:
        if not robots:
            raise self.error("no robots defined", el)
        seen: dict[str, RobotSpec] = {}
        for spec in robots:
            if spec.name in seen:
                raise self.error(f"duplicate robot name {spec.name!r}", _Line(spec.line, "robot"), "name")
            seen[spec.name] = spec
        largest = max(s.body.body_radius for s in robots)
        for spec in robots:
            needed = spec.body.body_radius + largest
            if spec.controller["safety_radius"] < needed - 1e-12:
                raise self.error(
                    f"safety_radius {spec.controller['safety_radius']:g} m of robot {spec.name!r} "
                    f"is smaller than two body radii ({needed:g} m): robots could touch",
                    _Line(spec.line, "robot"),
                    "safety_radius",
                )
        for i, a in enumerate(robots):
            for b in robots[i + 1:]:
                self.check_pair(a, b)

    def check_pair(self, a: RobotSpec, b: RobotSpec) -> None:
        gap = math.dist(a.start, b.start)
        if gap < a.body.body_radius + b.body.body_radius:
            raise self.error(
                f"robots {a.name!r} and {b.name!r} start overlapping ({gap:.3f} m apart)",
                _Line(b.line, "robot"),
                "pos",
            )
        need = max(a.controller["safety_radius"], b.controller["safety_radius"])
        gap = math.dist(a.goal, b.goal)
        if gap < need:
            raise self.error(
                f"goals of {a.name!r} and {b.name!r} are {gap:.3f} m apart, closer than the "
                f"safety radius {need:g} m: both cannot be reached",
                _Line(b.line, "robot"),
                "goal",
            )


class _Attrs:
    """An element seen through a subset of its attributes (for controller overrides)."""

    def __init__(self, el: Any, attrib: dict[str, str]) -> None:
        self.attrib = attrib
        self.tag = el.tag
        self.sourceline = el.sourceline
        self._el = el

    def get(self, key: str, default: Any = None) -> Any:
        if key == "name":  # errors name the robot element itself
            return self._el.get("name", default)
        return self.attrib.get(key, default)

    def __iter__(self):
        return iter(())

    def __len__(self) -> int:
        return 0


@dataclass(frozen=True)
class _Line:
    """A stand-in element carrying only a line, for errors found after parsing."""

    sourceline: int | None
    tag: str


def _describe(el: Any) -> str:
    tag = getattr(el, "tag", "?")
    name = el.get("name") if hasattr(el, "get") else None
    return f"{tag} name='{name}'" if name else tag


def _heading(start: tuple[float, float], goal: tuple[float, float]) -> float:
    return math.atan2(goal[1] - start[1], goal[0] - start[0])


def _world_xml(el: Any) -> str:
    if el is None:
        return ""
    return "".join(etree.tostring(child, encoding="unicode") for child in el)
