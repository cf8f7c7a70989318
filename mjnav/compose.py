"""Validated `Scenario` -> one compiled MuJoCo model holding the world and every robot.

The world's MJCF is parsed by MuJoCo itself; each kind of robot is its model file sized by
`robot_model.build_robot`, and every robot a copy of its kind's MJCF at its start pose, named "name/..."
(`mjnav.fleet`: linear in the number of robots).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np
from lxml import etree

from mjnav import constants as C
from mjnav import fleet, obstacles
from mjnav.colors import robot_colors
from mjnav.controllers import controller_class
from mjnav.params import MAX_MAGNITUDE
from mjnav.robot_model import RobotModelError, build_robot
from mjnav.spec import MoverSpec, RobotBody, RobotSpec, Scenario, ScenarioError, StaticGeom

INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


@dataclass(frozen=True)
class RobotIndex:
    """Where each robot lives inside the compiled model (arrays over robots, in scenario order)."""

    names: tuple[str, ...]
    base_body: np.ndarray
    qpos_adr: np.ndarray  # free joint: x y z qw qx qy qz
    qvel_adr: np.ndarray  # free joint: vx vy vz (world) wx wy wz (local)
    actuator_right: np.ndarray
    actuator_left: np.ndarray
    wheel_dof_right: np.ndarray
    wheel_dof_left: np.ndarray
    geom_robot: np.ndarray  # (ngeom,) robot index of each geom, -1 for the world

    def __len__(self) -> int:
        return len(self.names)


@dataclass(frozen=True)
class MoverIndex:
    names: tuple[str, ...]
    mocap: np.ndarray  # (m,) mocap index of each mover body
    geom_mover: np.ndarray  # (ngeom,) mover index of each geom, -1 otherwise

    def __len__(self) -> int:
        return len(self.names)


@dataclass
class CompiledScene:
    scenario: Scenario
    spec: mujoco.MjSpec
    model: mujoco.MjModel
    robots: RobotIndex
    movers: MoverIndex

    def to_xml(self) -> str:
        return fleet.to_xml(self.spec)


def compile_scene(scenario: Scenario) -> CompiledScene:
    try:
        spec = fleet.compose(world_spec(scenario), *_fleet(scenario))
    except ValueError as err:  # MuJoCo's parser: only from what a robot model or the world holds
        raise ScenarioError(f"MuJoCo cannot read the scene: {err}", path=scenario.path) from None
    for mover in scenario.movers:
        _add_mover(spec, mover)
    spec.memory = arena_bytes(len(spec.bodies), len(scenario.robots))
    try:
        model = spec.compile()
    except ValueError as err:
        raise ScenarioError(f"MuJoCo cannot compile the scene: {err}", path=scenario.path) from None
    check_placements(scenario, model)
    return CompiledScene(scenario, spec, model, _index(model, scenario), _mover_index(model, scenario))


def _fleet(scenario: Scenario) -> tuple[list[fleet.Template], list[fleet.Placement]]:
    """One template per kind of robot (`_kind`), and where each robot goes."""
    kinds: dict[tuple[Any, ...], int] = {}
    templates: list[fleet.Template] = []
    placements = []
    colors = robot_colors(len(scenario.robots))
    for k, robot in enumerate(scenario.robots):
        ramped = controller_class(robot.controller.type).profile(robot.controller.settings()) == "ramp"
        kind = (*_kind(robot), ramped)
        if kind not in kinds:
            try:
                templates.append(fleet.template(build_robot(robot.body, None, kind[1], ramped), len(templates)))
            except (RobotModelError, fleet.FleetError) as err:
                raise ScenarioError(str(err), path=scenario.path, line=robot.line,
                                    element=f"robot name='{robot.name}'", attribute="model") from None
            kinds[kind] = len(templates) - 1
        placements.append(fleet.Placement(robot.name, kinds[kind], robot.start, _yaw_quat(robot.yaw), colors[k]))
    return templates, placements


def arena_bytes(bodies: int, robots: int) -> int:
    """MuJoCo's arena for a scene of `bodies` bodies (the world's included) and `robots` robots (constants.py)."""
    return C.ARENA_BASE_BYTES + C.ARENA_BYTES_PER_ROBOT * robots + 4 * bodies**2


@dataclass(frozen=True)
class SceneSize:
    """What the compiled scene holds; `build_s` the estimated time to build it when it was not built."""

    bodies: int
    geoms: int
    actuators: int
    build_s: float | None = None


def check_scene(scenario: Scenario) -> SceneSize:
    """Every check `compile_scene` makes, without building a fleet larger than VALIDATE_BUILDS_UP_TO: the world,
    the movers and one robot of each kind (model, sizes, look-ahead) are built, and every robot's placement is
    checked against that world; the sizes are counted and the build time estimated."""
    robots = scenario.robots
    if len(robots) <= C.VALIDATE_BUILDS_UP_TO:
        model = compile_scene(scenario).model
        return SceneSize(model.nbody, model.ngeom, model.nu)
    kinds = {_kind(r): r for r in reversed(robots)}
    sample = compile_scene(replace(scenario, robots=tuple(kinds.values()))).model
    check_placements(scenario, sample)
    parts = {key: _parts(sample, robot.name) for key, robot in kinds.items()}
    extra = [parts[_kind(r)] for r in robots if kinds[_kind(r)] is not r]
    bodies, geoms, actuators = (getattr(sample, n) + sum(p[i] for p in extra)
                                for i, n in enumerate(("nbody", "ngeom", "nu")))
    return SceneSize(bodies, geoms, actuators, build_seconds(len(robots)))


def build_seconds(robots: int) -> float:
    """About how long `compile_scene` takes for `robots` default robots on the project's machine (constants.py)."""
    return C.BUILD_S_PER_ROBOT * robots + C.BUILD_S_PER_ROBOT_SQUARED * robots**2


def _kind(robot: RobotSpec) -> tuple[RobotBody, Any]:
    return robot.body, robot.controller.params.get("lookahead")


def _parts(model: mujoco.MjModel, name: str) -> tuple[int, int, int]:
    """Bodies, geoms and actuators of the robot `name` in `model`."""
    def count(kind: mujoco.mjtObj, n: int) -> int:
        return sum((mujoco.mj_id2name(model, kind, i) or "").startswith(f"{name}/") for i in range(n))

    return (count(mujoco.mjtObj.mjOBJ_BODY, model.nbody), count(mujoco.mjtObj.mjOBJ_GEOM, model.ngeom),
            count(mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu))


def compile_world(scenario: Scenario) -> mujoco.MjModel:
    """The static world alone (floor, light, obstacles; no robots, no movers), for the ideal world.

    MuJoCo's compiler grows quadratically with the number of bodies (`mj_setConst`; `benchmarks/mujoco_upstream.py`),
    so a run without physics never builds the robots.
    """
    try:
        model: mujoco.MjModel = world_spec(scenario).compile()
    except ValueError as err:
        raise ScenarioError(f"MuJoCo cannot compile the world: {err}", path=scenario.path) from None
    check_placements(scenario, model)
    return model


def check_placements(scenario: Scenario, model: mujoco.MjModel) -> None:
    """No robot may start, or have its goal, where its body would overlap a static obstacle."""
    check_bounded(scenario, model)
    footprints = obstacles.of_model(model)
    if len(footprints) == 0:
        return
    robots = scenario.robots
    body = np.array([r.body.body_radius for r in robots])
    for attribute, what in (("pos", "starts"), ("goal", "has its goal")):
        points = np.array([r.start if attribute == "pos" else r.goal.center for r in robots])
        distance = footprints.closest_many(points)[1]
        inside = np.flatnonzero(distance.min(axis=1) < body)
        if len(inside):
            k = int(inside[0])
            geom = int(footprints.geom_ids[np.argmin(distance[k])])
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom) or f"#{geom}"
            raise ScenarioError(f"robot {robots[k].name!r} {what} inside obstacle geom {name!r}: its body "
                                f"(radius {body[k]:g} m) would overlap it", path=scenario.path,
                                line=robots[k].line, element=f"robot name='{robots[k].name}'", attribute=attribute)


def check_bounded(scenario: Scenario, model: mujoco.MjModel) -> None:
    """Every geom's place and size finite and within MAX_MAGNITUDE, as a scenario's own numbers are: MuJoCo takes
    `pos="inf 0 0"` or 1e300 (directly or through an include), the geometry and the route grid then overflow."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    numbers = np.hstack([data.geom_xpos, model.geom_size, model.geom_rbound[:, None]])
    bad = np.flatnonzero(~np.all(np.isfinite(numbers) & (np.abs(numbers) <= MAX_MAGNITUDE), axis=1))
    if len(bad):
        g = int(bad[0])
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"#{g}"
        raise ScenarioError(f"geom {name!r} is placed at {_shown(data.geom_xpos[g])} with size "
                            f"{_shown(model.geom_size[g])}: positions and sizes must be finite and at most "
                            f"{MAX_MAGNITUDE:g} m", path=scenario.path, line=scenario.world_line, element="world")


def _shown(values: np.ndarray) -> str:
    return " ".join(f"{v:g}" for v in values)


def world_spec(scenario: Scenario) -> mujoco.MjSpec:
    """The world of the scenario, with physics options, a floor and a light if it has none."""
    spec = _parse_world(scenario)
    for geom in scenario.world_geoms:
        _add_static_geom(spec, geom, scenario)
    spec.modelname = scenario.name
    spec.option.timestep = scenario.timestep
    spec.option.integrator = INTEGRATORS[scenario.integrator]
    # Many robots with three floor contacts each: one constraint problem for all of them, not an island each
    # (the islands' bookkeeping cost 10-22 % of mj_step at the start of antipodal runs of N = 10 to 1000, and
    # 10-13 % over a 12 s run at N = 100, `benchmarks/contact_solver.py`; see README "Speed and scale").
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_ISLAND
    if not any(g.type == mujoco.mjtGeom.mjGEOM_PLANE for g in spec.geoms):
        try:
            _add_floor(spec)
        except ValueError as err:  # a name the floor needs is taken
            raise ScenarioError(f"cannot add a floor: {err}", path=scenario.path, line=scenario.world_line,
                                element="world") from None
    if not spec.lights:
        spec.worldbody.add_light(pos=[0, 0, 6], dir=[0, 0, -1], diffuse=[0.45, 0.45, 0.45],
                                 specular=[0, 0, 0], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.visual.headlight.diffuse = [0.25, 0.25, 0.25]
    spec.visual.headlight.specular = [0, 0, 0]
    return spec


def _parse_world(scenario: Scenario) -> mujoco.MjSpec:
    try:
        return mujoco.MjSpec.from_string(_wrap(scenario.world_xml))
    except ValueError as err:
        line = _failing_child_line(scenario) or scenario.world_line
        raise ScenarioError(f"invalid MJCF: {err}", path=scenario.path, line=line,
                            element="world") from None


def _wrap(worldbody: str) -> str:
    """The <world> children inside <mujoco><worldbody>: parsed as elements, so that text which is not whole
    elements (a stray '</worldbody>') fails as MJCF instead of escaping the worldbody."""
    try:
        children = etree.fromstring(f"<worldbody>{worldbody}</worldbody>", etree.XMLParser(**C.SAFE_XML))
    except etree.XMLSyntaxError as err:
        raise ValueError(f"not well-formed MJCF elements: {err.msg}") from None
    root = etree.Element("mujoco")
    root.append(children)
    text: str = etree.tostring(root, encoding="unicode")
    return text


def _add_static_geom(spec: mujoco.MjSpec, geom: StaticGeom, scenario: Scenario) -> None:
    """A generator's obstacle, built through MjSpec: its name and numbers are data, never MJCF text."""
    if spec.geom(geom.name) is not None:
        raise ScenarioError(f"the generated geom name {geom.name!r} is already used in <world>; give the "
                            "generator another prefix", path=scenario.path, line=geom.line, element=geom.element,
                            attribute="prefix")
    spec.worldbody.add_geom(name=geom.name, type=getattr(mujoco.mjtGeom, f"mjGEOM_{geom.type.upper()}"),
                            size=[*geom.size, 0.0], pos=list(geom.pos), rgba=list(geom.rgba))


def _failing_child_line(scenario: Scenario) -> int | None:
    """Line of the first <world> child MuJoCo rejects on its own (None if only the whole fails)."""
    if scenario.path is None or scenario.world_line is None:
        return None
    try:
        root = etree.parse(str(scenario.path), etree.XMLParser(**C.SAFE_XML)).getroot()
    except (OSError, etree.XMLSyntaxError):  # changed since it was parsed: the whole is reported
        return None
    world = root.find("world")
    for child in world if world is not None else ():
        if not isinstance(child.tag, str):
            continue
        try:
            mujoco.MjSpec.from_string(_wrap(etree.tostring(child, encoding="unicode")))
        except ValueError:
            line: int | None = child.sourceline
            return line
    return None


def _add_floor(spec: mujoco.MjSpec) -> None:
    spec.add_texture(name="mjnav_grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, mark=mujoco.mjtMark.mjMARK_EDGE,
                     rgb1=[0.93, 0.93, 0.93], rgb2=[0.88, 0.88, 0.88], markrgb=[0.75, 0.75, 0.75],
                     width=200, height=200)
    spec.add_material(name="mjnav_floor", texrepeat=[1, 1], texuniform=True,
                      textures=["", "mjnav_grid"])
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                            material="mjnav_floor")


MOVER_HALF_HEIGHT = 0.15
MOVER_RGBA = [0.55, 0.55, 0.6, 1.0]


def _add_mover(spec: mujoco.MjSpec, mover: MoverSpec) -> None:
    body = spec.worldbody.add_body(name=mover.name, mocap=True,
                                   pos=[*mover.path[0], MOVER_HALF_HEIGHT + 0.001])
    body.add_geom(name=f"{mover.name}/body", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[mover.radius, MOVER_HALF_HEIGHT, 0], rgba=MOVER_RGBA)


def _mover_index(model: mujoco.MjModel, scenario: Scenario) -> MoverIndex:
    bodies = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, m.name) for m in scenario.movers]
    geom_mover = np.full(model.ngeom, -1)
    for k, b in enumerate(bodies):
        geom_mover[model.geom_bodyid == b] = k
    mocap = np.array([model.body_mocapid[b] for b in bodies], dtype=int)
    return MoverIndex(tuple(m.name for m in scenario.movers), mocap, geom_mover)


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def _index(model: mujoco.MjModel, scenario: Scenario) -> RobotIndex:
    def ids(kind: mujoco.mjtObj, local: str) -> np.ndarray:
        return np.array([mujoco.mj_name2id(model, kind, f"{r.name}/{local}") for r in scenario.robots])

    base = ids(mujoco.mjtObj.mjOBJ_BODY, C.BASE_BODY)
    root = ids(mujoco.mjtObj.mjOBJ_JOINT, C.ROOT_JOINT)
    wheel_l, wheel_r = (ids(mujoco.mjtObj.mjOBJ_JOINT, j) for j in C.WHEEL_JOINTS)
    act_l, act_r = (ids(mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in C.WHEEL_ACTUATORS)
    body_robot = np.full(model.nbody, -1)
    for k, b in enumerate(base):
        body_robot[b] = k
    for b in range(1, model.nbody):  # bodies come after their parents
        if body_robot[b] < 0 and model.body_parentid[b] > 0:
            body_robot[b] = body_robot[model.body_parentid[b]]
    return RobotIndex(
        names=tuple(r.name for r in scenario.robots),
        base_body=base,
        qpos_adr=model.jnt_qposadr[root],
        qvel_adr=model.jnt_dofadr[root],
        actuator_right=act_r,
        actuator_left=act_l,
        wheel_dof_right=model.jnt_dofadr[wheel_r],
        wheel_dof_left=model.jnt_dofadr[wheel_l],
        geom_robot=body_robot[model.geom_bodyid],
    )
