"""Every robot of a scene in one MJCF document, built in time linear in the number of robots.

`MjSpec.attach` rebuilds the parent's element lists on every call and grows with the child's size squared, so
attaching N robots one by one, or in groups, costs O(N^2) (8.7 s for 1000 robots on the project's 2-core
machine, 0.27 s for parsing the same model as text). So each kind of robot (model file, sizes, look-ahead, wheel
profile) is attached once, under a placeholder prefix, into an empty spec; the MJCF MuJoCo writes for it is the
template every robot of that kind copies, the placeholder replaced by "name/". The scene's document (the world
as MuJoCo writes it, then the robots in scenario order) is parsed once: the compiled model is the one attaching
each robot would give, but that the robots of a kind share its assets (one mesh, material, texture), where
attaching copies them per robot (`tests/test_fleet.py` compares them array by array).
"""

from __future__ import annotations

import copy
import ctypes
import functools
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import mujoco
from lxml import etree

from mjnav import constants as C

PLACEHOLDER = "mjnav:robot/"  # the template's name prefix; a MuJoCo name may hold ':', MJCF attributes anything
# top-level sections whose elements each robot copies, in the order they are written; the scene's own
# compiler, option, size, visual and statistic apply to every robot (the world's options are the robots' too)
SECTIONS = ("default", "asset", "contact", "equality", "tendon", "actuator", "sensor")
SCENE_OWNED = ("compiler", "option", "size", "visual", "statistic")
SHARED = ("default", "asset")  # written once per kind of robot
SHARED_REFERENCES = frozenset({"class", "childclass", "material", "mesh", "texture", "hfield"})
XML_PRECISION = 17  # significant digits: every double MuJoCo writes reads back as itself


class FleetError(ValueError):
    """A robot model holds parts one template cannot carry (keyframes, plugins, flexes)."""


@dataclass(frozen=True)
class Template:
    """One kind of robot as MJCF elements: `shared` (its default classes and assets, written once for every robot of
    the kind, named "mjnav.kind<k>/..."), `bodies` for the worldbody and `parts` per section (actuators, sensors,
    ...), named with PLACEHOLDER."""

    shared: dict[str, tuple[etree._Element, ...]]
    bodies: tuple[etree._Element, ...]
    parts: dict[str, tuple[etree._Element, ...]]


def template(child: mujoco.MjSpec, kind: int) -> Template:
    """The template of the robot spec `child` (sized, as `robot_model.build_robot` returns it; attached once),
    the `kind`-th of its scene."""
    holder = mujoco.MjSpec()
    for name in option_fields():
        setattr(child.option, name, getattr(holder.option, name))
    _absolute_files(child)
    holder.attach(child, frame=holder.worldbody.add_frame(), prefix=PLACEHOLDER)
    root = parse(to_xml(holder))
    unsupported = [e.tag for e in root if isinstance(e.tag, str) and e.tag not in (*SECTIONS, *SCENE_OWNED, "worldbody")
                   and len(e)]
    if unsupported:
        raise FleetError(f"a robot model may not hold <{'>, <'.join(unsupported)}> (one model is copied per robot)")
    # one copy of the classes and assets per kind: MuJoCo's parser looks a class up among all of them (so N
    # robots with classes each parse in O(N^2): 3.2 s for 4000 robots, 0.26 s shared)
    kind_prefix = f"mjnav.kind{kind}/"
    sections = {tag: tuple(found) for tag in SECTIONS if (found := root.find(tag)) is not None and len(found)}
    shared = {tag: tuple(_renamed(e, kind_prefix) for e in sections.pop(tag)) for tag in SHARED if tag in sections}
    worldbody = root.find("worldbody")
    assert worldbody is not None, "MuJoCo writes the attached robot's bodies"
    bodies = tuple(_renamed(e, kind_prefix, SHARED_REFERENCES) for e in worldbody)
    parts = {tag: tuple(_renamed(e, kind_prefix, SHARED_REFERENCES) for e in found) for tag, found in sections.items()}
    return Template(shared, bodies, parts)


def _absolute_files(spec: mujoco.MjSpec) -> None:
    """Every asset file of `spec` as an absolute path: the composed text is parsed with no directory of its own."""
    base = Path(spec.modelfiledir or ".")
    folders = {"meshes": spec.meshdir, "hfields": spec.meshdir, "skins": spec.meshdir, "textures": spec.texturedir}
    for kind, folder in folders.items():
        for asset in getattr(spec, kind):
            if asset.file and not Path(asset.file).is_absolute():
                asset.file = str((base / (folder or "") / asset.file).resolve())
            if kind == "textures" and any(asset.cubefiles):
                asset.cubefiles = [f if not f or Path(f).is_absolute() else str((base / (folder or "") / f).resolve())
                                   for f in asset.cubefiles]
    spec.meshdir = spec.texturedir = ""


@dataclass(frozen=True)
class Placement:
    """One robot: its name, kind (an index into the templates), start pose and chassis colour."""

    name: str
    kind: int
    pos: tuple[float, float]
    yaw_quat: tuple[float, float, float, float]
    rgba: tuple[float, float, float] | None


def compose(world: mujoco.MjSpec, templates: Sequence[Template], robots: Sequence[Placement]) -> mujoco.MjSpec:
    """The spec of `world` with every robot placed: a frame at its start pose per robot, in order."""
    root = parse(to_xml(world))
    worldbody = _section(root, "worldbody")
    sections = {tag: _section(root, tag) for tag in SECTIONS}
    chassis = PLACEHOLDER + C.CHASSIS_GEOM
    for kind in templates:
        for tag, elements in kind.shared.items():
            sections[tag].extend(copy.deepcopy(e) for e in elements)
    for robot in robots:
        kind = templates[robot.kind]
        prefix = f"{robot.name}/"
        frame = etree.SubElement(worldbody, "frame", pos=_numbers((*robot.pos, 0.0)), quat=_numbers(robot.yaw_quat))
        for body in kind.bodies:
            frame.append(_renamed(body, prefix, chassis=chassis, rgba=robot.rgba))
        for tag, elements in kind.parts.items():
            for element in elements:
                sections[tag].append(_renamed(element, prefix))
    for section in sections.values():
        if len(section) == 0:
            root.remove(section)
    return mujoco.MjSpec.from_string(etree.tostring(root, encoding="unicode"))


def _renamed(element: etree._Element, prefix: str, keys: frozenset[str] | None = None, chassis: str = "",
             rgba: tuple[float, float, float] | None = None) -> etree._Element:
    """A copy of `element` whose PLACEHOLDER names in the attributes `keys` (all if None) start with `prefix`, the
    geom named `chassis` coloured `rgba`."""
    out = copy.deepcopy(element)
    for node in out.iter():
        attrib = node.attrib
        if rgba is not None and attrib.get("name") == chassis:
            attrib["rgba"] = _numbers((*rgba, 1.0))
        for key, value in attrib.items():
            if (keys is None or key in keys) and PLACEHOLDER in value:
                attrib[key] = value.replace(PLACEHOLDER, prefix)
    return out


def _section(root: etree._Element, tag: str) -> etree._Element:
    found = root.find(tag)
    return found if found is not None else etree.SubElement(root, tag)


def _numbers(values: Sequence[float]) -> str:
    return " ".join(repr(float(v)) for v in values)


def parse(text: str) -> etree._Element:
    return etree.fromstring(text.encode(), etree.XMLParser(**C.SAFE_XML))


def to_xml(spec: mujoco.MjSpec) -> str:
    """MuJoCo's MJCF of `spec` with every number written in full (its default is six digits)."""
    with _precision(XML_PRECISION):
        text: str = spec.to_xml()
    return text


@contextmanager
def _precision(digits: int) -> Iterator[None]:
    """MuJoCo's XML writer's precision (an exported function MuJoCo's own tests use, `xml_numeric_format.h`);
    without it (another build) numbers keep MuJoCo's six digits, which moves a body by up to a few micrometres."""
    library = _library()
    if library is None:
        yield
        return
    before = library._mjPRIVATE__get_xml_precision()
    library._mjPRIVATE__set_xml_precision(digits)
    try:
        yield
    finally:
        library._mjPRIVATE__set_xml_precision(before)


@functools.cache
def _library() -> ctypes.CDLL | None:
    folder = Path(mujoco.__file__).parent
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        for path in sorted(folder.glob(pattern)):
            try:
                library = ctypes.CDLL(str(path))
                library._mjPRIVATE__get_xml_precision.restype = ctypes.c_int
                library._mjPRIVATE__set_xml_precision.argtypes = [ctypes.c_int]
            except (OSError, AttributeError):
                continue
            return library
    return None


@functools.cache
def option_fields() -> tuple[str, ...]:
    option = mujoco.MjSpec().option
    return tuple(name for name in dir(option) if not name.startswith("_") and not callable(getattr(option, name)))
