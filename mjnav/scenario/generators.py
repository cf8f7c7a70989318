"""Robot generators: elements of <robots> that place many robots (and, for layouts, obstacles).

Each generator is a registered type with declared PARAMS. It is seeded: `seed` on the element,
else derived from the scenario's seed and the element's position, so a file always yields the
same layout. Besides these attributes, a generator element takes the same per-robot overrides
as <robot> (body, goal, controller settings, a <sensor> child).
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from mjnav import config
from mjnav.constants import MAX_PILLARS, MAX_ROBOTS
from mjnav.params import Param, in_range, non_negative, positive
from mjnav.registry import Registry
from mjnav.spec import Point, StaticGeom, heading


@dataclass(frozen=True)
class Placement:
    name: str
    start: Point
    goal: Point
    yaw: float


@dataclass(frozen=True)
class Keepout:
    """A disc the later generators keep starts and goals out of (e.g. a generated pillar)."""

    center: Point
    radius: float


@dataclass
class Layout:
    """What a generator adds: robots, and static geoms for the world with their keep-out discs."""

    robots: list[Placement] = field(default_factory=list)
    geoms: list[StaticGeom] = field(default_factory=list)
    keepouts: list[Keepout] = field(default_factory=list)


class Generator(abc.ABC):
    """A registered robot generator. `generate` gets its parsed attributes and a seeded rng."""

    PARAMS: ClassVar[dict[str, Param]] = {}
    REQUIRED: tuple[str, ...] = ()

    @abc.abstractmethod
    def generate(self, values: dict[str, Any], rng: np.random.Generator, keepouts: list[Keepout]) -> Layout:
        """Raise ValueError('attribute: message') for impossible requests."""


GENERATORS: Registry[Generator] = Registry("generator", "mjnav.generators")
register = GENERATORS.register

PREFIX = Param("str", None, "robot (and generated geom) names are prefix + index (default: element letter + "
               "position + _)", pattern="name_prefix")
SEED = config.seed("seed of this layout (default: from the scenario seed)")
ROBOT_LIMIT = "mjnav.constants.MAX_ROBOTS"


def robot_count(least: int) -> Param:
    return Param("int", None, "number of robots", in_range(least, MAX_ROBOTS, ROBOT_LIMIT))


@register("circle")
class Circle(Generator):
    """Robots evenly spaced on a circle, each going to its antipode."""

    PARAMS: ClassVar[dict[str, Param]] = {
        "count": robot_count(1),
        "radius": Param("float", None, "circle radius", positive, unit="m"),
        "center": Param("vec2", (0.0, 0.0), "circle centre x y", unit="m"),
        "phase": Param("float", 0.0, "angle of the first robot", unit="rad"),
        "prefix": PREFIX,
    }
    REQUIRED = ("count", "radius")

    def generate(self, values: dict[str, Any], rng: np.random.Generator, keepouts: list[Keepout]) -> Layout:
        cx, cy = values["center"]
        count, radius = values["count"], values["radius"]
        robots = []
        for k in range(count):
            angle = values["phase"] + 2 * math.pi * k / count
            start = (cx + radius * math.cos(angle), cy + radius * math.sin(angle))
            goal = (2 * cx - start[0], 2 * cy - start[1])
            robots.append(Placement(f"{values['prefix']}{k}", start, goal, heading(start, goal)))
        return Layout(robots)


@register("line")
class Line(Generator):
    """A column of robots from `from` to `to`; each goal is its start plus `shift`."""

    PARAMS: ClassVar[dict[str, Param]] = {
        "count": robot_count(1),
        "from": Param("vec2", None, "first start x y", unit="m"),
        "to": Param("vec2", None, "last start x y", unit="m"),
        "shift": Param("vec2", None, "goal = start + shift", unit="m"),
        "prefix": PREFIX,
    }
    REQUIRED = ("count", "from", "to", "shift")

    def generate(self, values: dict[str, Any], rng: np.random.Generator, keepouts: list[Keepout]) -> Layout:
        (x0, y0), (x1, y1), (dx, dy) = values["from"], values["to"], values["shift"]
        n = values["count"]
        robots = []
        for k in range(n):
            t = k / (n - 1) if n > 1 else 0.0
            start = (x0 + t * (x1 - x0), y0 + t * (y1 - y0))
            robots.append(Placement(f"{values['prefix']}{k}", start, (start[0] + dx, start[1] + dy),
                                    math.atan2(dy, dx)))
        return Layout(robots)


MAX_DRAWS = 200  # tries per point of a field, on average, before it is declared too crowded


def scatter(rng: np.random.Generator, count: int, spacing: float, low: np.ndarray, high: np.ndarray,
            keepouts: list[Keepout], clearance: float, names: tuple[str, str] = ("count", "min_spacing")) -> np.ndarray:
    """`count` uniform points in the box, `spacing` apart and `clearance` clear of the keep-outs, drawn one at a
    time; at most MAX_DRAWS * count draws in all, each judged against the points of its neighbouring cells only,
    so a crowded field fails in a bounded time. `names`: the count's and the spacing's attributes, for the error."""
    crowded = ValueError(f"{names[0]}: cannot place {count} points {spacing:g} m apart in the area; "
                         f"make the area larger or the {names[0]} or {names[1]} smaller")
    if count > _room(spacing, low, high):
        raise crowded
    placed = _Cells(spacing)
    blocked = _Cells(max((k.radius + clearance for k in keepouts), default=0.0) or 1.0)
    for k in keepouts:
        blocked.add(*k.center, k.radius + clearance)
    points: list[tuple[float, float]] = []
    for x, y in _uniform(rng, low, high, MAX_DRAWS * count, lambda: len(points) == count):
        if all(_distance(px - x, py - y) >= spacing for px, py, _ in placed.near(x, y)) and \
                all(_distance(cx - x, cy - y) >= reach for cx, cy, reach in blocked.near(x, y)):
            points.append((x, y))
            placed.add(x, y, spacing)
    if len(points) < count:
        raise crowded
    return np.round(np.array(points).reshape(-1, 2), 3)  # millimetre grid, as a file would hold


def _uniform(rng: np.random.Generator, low: np.ndarray, high: np.ndarray, most: int,
             done: Callable[[], bool], batch: int = 1024) -> Iterator[tuple[float, float]]:
    """Points `rng.uniform(low, high)` would give one call at a time, drawn a batch at a time; the generator
    is left as if only those taken had been drawn."""
    taken = 0
    while taken < most and not done():
        state = rng.bit_generator.state
        size = min(batch, most - taken)
        block = rng.uniform(low, high, size=(size, 2)).tolist()
        used = 0
        for x, y in block:
            if done():
                break
            used += 1
            yield x, y
        taken += used
        if used < size:
            rng.bit_generator.state = state
            rng.uniform(low, high, size=(used, 2))
            return


def _distance(dx: float, dy: float) -> float:
    return math.sqrt(dx * dx + dy * dy)  # as np.linalg.norm rounds it: layouts stay as they were


class _Cells:
    """Points by square cell: every point closer than `size` to (x, y) is in its cell or the 8 around it."""

    def __init__(self, size: float) -> None:
        self.size = size * (1 + 1e-9)  # a hair wider, so that rounding never hides a neighbour
        self.cells: dict[tuple[int, int], list[tuple[float, float, float]]] = {}

    def key(self, x: float, y: float) -> tuple[int, int]:
        return math.floor(x / self.size), math.floor(y / self.size)

    def add(self, x: float, y: float, reach: float) -> None:
        self.cells.setdefault(self.key(x, y), []).append((x, y, reach))

    def near(self, x: float, y: float) -> list[tuple[float, float, float]]:
        i, j = self.key(x, y)
        return [p for di in (-1, 0, 1) for dj in (-1, 0, 1) for p in self.cells.get((i + di, j + dj), ())]


def _room(spacing: float, low: np.ndarray, high: np.ndarray) -> float:
    """Most points `spacing` apart a box can hold: discs of radius spacing / 2 around them, packed
    hexagonally (density pi / (2 sqrt 3)) into the box grown by spacing / 2 on every side."""
    width, height = high - low + spacing
    return float(width * height * (math.pi / (2 * math.sqrt(3))) / (math.pi * spacing**2 / 4))


@register("random")
class RandomField(Generator):
    """Random starts and goals in a rectangle, `min_spacing` apart, clear of generated pillars."""

    PARAMS: ClassVar[dict[str, Param]] = {
        "count": robot_count(1),
        "area": Param("vec4", None, "rectangle x_min y_min x_max y_max", unit="m"),
        "min_spacing": Param("float", 0.8, "least distance between two starts and between two goals",
                             positive, unit="m"),
        "clearance": Param("float", 0.55, "least distance from a start or goal to a generated pillar's centre "
                           "beyond its radius", non_negative, unit="m"),
        "seed": SEED,
        "prefix": PREFIX,
    }
    REQUIRED = ("count", "area")

    def generate(self, values: dict[str, Any], rng: np.random.Generator, keepouts: list[Keepout]) -> Layout:
        x0, y0, x1, y1 = values["area"]
        if not (x1 > x0 and y1 > y0):
            raise ValueError("area: must be x_min y_min x_max y_max with x_max > x_min and y_max > y_min")
        low, high = np.array([x0, y0]), np.array([x1, y1])
        args = (values["count"], values["min_spacing"], low, high, keepouts, values["clearance"])
        starts, goals = scatter(rng, *args), scatter(rng, *args)
        return Layout(_placements(values["prefix"], starts, goals))


PILLAR_RGBA = (0.5, 0.5, 0.55, 1.0)


@register("pillars")
class Pillars(Generator):
    """A seeded field of cylindrical pillars in a square, with robots going between random points."""

    PARAMS: ClassVar[dict[str, Param]] = {
        "count": robot_count(0),
        "pillars": Param("int", None, "number of pillars", in_range(0, MAX_PILLARS, "mjnav.constants.MAX_PILLARS")),
        "half_size": Param("float", 5.0, "the field is the square [-s, s]^2 around the centre", positive,
                           unit="m"),
        "center": Param("vec2", (0.0, 0.0), "field centre x y", unit="m"),
        "pillar_radius": Param("float", 0.15, "pillar radius", positive, unit="m"),
        "pillar_height": Param("float", 0.8, "pillar height", positive, unit="m"),
        "pillar_spacing": Param("float", 1.3, "least distance between pillar centres", positive, unit="m"),
        "min_spacing": Param("float", 0.8, "least distance between starts and between goals", positive,
                             unit="m"),
        "clearance": Param("float", 0.55, "least distance from a start or goal to a pillar's centre",
                           non_negative, unit="m"),
        "seed": SEED,
        "prefix": PREFIX,
    }
    REQUIRED = ("count", "pillars")

    def generate(self, values: dict[str, Any], rng: np.random.Generator, keepouts: list[Keepout]) -> Layout:
        centre, half = np.array(values["center"]), values["half_size"]
        edge = half - 1.0  # pillars keep a metre from the border, robots 0.4 m
        if edge <= 0:
            raise ValueError("half_size: must exceed 1 m (pillars keep 1 m from the border)")
        pillars = scatter(rng, values["pillars"], values["pillar_spacing"], centre - edge, centre + edge, [], 0.0,
                          ("pillars", "pillar_spacing"))
        # pillars are keep-outs of radius 0: `clearance` is measured from their centres
        keep = keepouts + [Keepout((float(x), float(y)), 0.0) for x, y in pillars]
        low, high = centre - (half - 0.4), centre + (half - 0.4)
        args = (values["count"], values["min_spacing"], low, high, keep, values["clearance"])
        starts, goals = scatter(rng, *args), scatter(rng, *args)
        r, hz = values["pillar_radius"], values["pillar_height"] / 2
        geoms = [StaticGeom(f"{values['prefix']}pillar_{k}", "cylinder", (r, hz), (float(x), float(y), hz), PILLAR_RGBA)
                 for k, (x, y) in enumerate(pillars)]
        return Layout(_placements(values["prefix"], starts, goals), geoms,
                      [Keepout((float(x), float(y)), r) for x, y in pillars])


def _placements(prefix: str, starts: np.ndarray, goals: np.ndarray) -> list[Placement]:
    return [Placement(f"{prefix}{k}", (float(s[0]), float(s[1])), (float(g[0]), float(g[1])),
                      heading((float(s[0]), float(s[1])), (float(g[0]), float(g[1]))))
            for k, (s, g) in enumerate(zip(starts, goals, strict=True))]


def seeded_rng(own_seed: int | None, scenario_seed: int, position: int) -> np.random.Generator:
    """The element's own seed, else one derived from the scenario's seed and the element's place."""
    return np.random.default_rng(own_seed if own_seed is not None else [scenario_seed, position])
