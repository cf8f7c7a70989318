"""Load the differential-drive MJCF model and size it for one robot through MjSpec.

Every size that depends on the robot's parameters (wheel radius R, track width L, body radius,
mass, wheel-speed limit, acceleration limit) is written here, so the compiled model holds
exactly what the scenario asked for.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco

from mjnav import constants as C
from mjnav.spec import RobotBody, ScenarioWarning


class RobotModelError(Exception):
    pass


def load_spec(path: Path) -> mujoco.MjSpec:
    """The model's spec; MuJoCo's warnings while reading it join the error or become ScenarioWarnings (its own
    handler would write MUJOCO_LOG.TXT into the working directory)."""
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as err:  # MuJoCo raises ValueError with its parser's message
        said = "".join(f" (MuJoCo: {m.strip()})" for m in messages)
        raise RobotModelError(f"{path}: cannot load robot model: {err}{said}") from None
    finally:
        mujoco.set_mju_user_warning(previous)
    for message in messages:
        warnings.warn(f"{path}: MuJoCo: {message.strip()}", ScenarioWarning, stacklevel=2)
    return spec


def build_robot(body: RobotBody, rgba: tuple[float, float, float] | None = None,
                lookahead: float | None = None, ramped: bool = False) -> mujoco.MjSpec:
    """A fresh robot spec sized for `body` (its own copy: attach it once), its wheels ramped to each
    command (`mjnav.actuation`) or not (`max_wheel_torque`)."""
    spec = load_spec(body.model)
    extra = scene_parts(spec)
    if extra:
        raise RobotModelError(f"{body.model}: a robot model holds the robot alone (its worldbody only the "
                              f"{C.BASE_BODY!r} body), this one also has {', '.join(extra)}: a scene file? "
                              "mjnav adds the floor and light itself, and obstacles belong in <world>")
    missing = missing_parts(spec, lookahead is not None)
    if missing:
        raise RobotModelError(f"{body.model}: not a diffdrive model mjnav can size: it lacks {'; '.join(missing)}")
    _resize(spec, body, ramped)
    if rgba is not None:
        spec.geom(C.CHASSIS_GEOM).rgba = [*rgba, 1.0]
    if lookahead is not None:
        spec.site(C.LOOKAHEAD_SITE).pos[0] = lookahead
    return spec


def scene_parts(spec: mujoco.MjSpec) -> list[str]:
    """What the model's worldbody holds besides the robot's base body: a scene's floor, lights, cameras, more."""
    world = spec.worldbody
    parts = [(kind, item) for kind in ("geom", "light", "camera", "site", "frame")
             for item in getattr(world, f"{kind}s")]
    parts += [("body", item) for item in world.bodies if item.name != C.BASE_BODY]
    return [f"a {kind} {item.name!r}" if item.name else f"a {kind}" for kind, item in parts]


def missing_parts(spec: mujoco.MjSpec, lookahead: bool) -> list[str]:
    """What the loader reads from a robot model (by name, see mjnav.constants) and this one lacks."""
    wanted: list[tuple[str, str, Callable[[str], Any]]] = [
        ("body", C.BASE_BODY, spec.body), ("geom", C.CHASSIS_GEOM, spec.geom), ("geom", C.CASTER_GEOM, spec.geom),
        *(("body", name, spec.body) for name in C.WHEEL_BODIES), *(("geom", name, spec.geom) for name in C.WHEEL_GEOMS),
    ]
    if lookahead:
        wanted.append(("site", C.LOOKAHEAD_SITE, spec.site))
    missing = [f"{kind} {name!r}" for kind, name, find in wanted if find(name) is None]
    joints = [(C.ROOT_JOINT, mujoco.mjtJoint.mjJNT_FREE, "free")]
    joints += [(name, mujoco.mjtJoint.mjJNT_HINGE, "hinge") for name in C.WHEEL_JOINTS]
    missing += [f"a {word} joint named {name!r}" for name, kind, word in joints
                if spec.joint(name) is None or spec.joint(name).type != kind]
    for actuator, joint in zip(C.WHEEL_ACTUATORS, C.WHEEL_JOINTS, strict=True):
        act = spec.actuator(actuator)
        if act is None or act.target != joint:
            missing.append(f"an actuator {actuator!r} on joint {joint!r}")
    return missing


def _resize(spec: mujoco.MjSpec, body: RobotBody, ramped: bool) -> None:
    R, L, rb, m = body.wheel_radius, body.track_width, body.body_radius, body.mass
    base = spec.body(C.BASE_BODY)
    base.pos = [0.0, 0.0, R]  # origin on the axle
    wheel_mass = C.WHEEL_MASS_FRACTION * m
    chassis_mass = m - 2 * wheel_mass
    hc = C.CHASSIS_HALF_HEIGHT
    chassis = spec.geom(C.CHASSIS_GEOM)
    chassis.size = [rb, hc, 0.0]
    chassis.pos = [0.0, 0.0, C.CHASSIS_CLEARANCE * R + hc - R]
    rc = C.CASTER_RADIUS * R
    caster = spec.geom(C.CASTER_GEOM)
    caster.size = [rc, 0.0, 0.0]
    caster.pos = [-C.CASTER_X * rb, 0.0, rc - R]
    base.mass = chassis_mass
    base.ipos = [-C.COM_X * rb, 0.0, 0.0]
    base.inertia = _cylinder_inertia(chassis_mass, rb, 2 * hc)
    base.explicitinertial = True
    heading = spec.geom(C.HEADING_GEOM)
    if heading is not None:
        heading.pos = [0.6 * rb, 0.0, chassis.pos[2] + hc + 0.004]
        heading.size = [0.3 * rb, 0.12 * rb, 0.004]
    for site_name in (C.LOOKAHEAD_SITE, C.SENSOR_SITE):
        site = spec.site(site_name)
        if site is not None:
            site.pos[2] = chassis.pos[2] + hc + 0.005
    for side, body_name, geom_name in zip((1.0, -1.0), C.WHEEL_BODIES, C.WHEEL_GEOMS, strict=True):
        spec.body(body_name).pos = [0.0, side * L / 2, 0.0]
        wheel = spec.geom(geom_name)
        wheel.size = [R, R, C.WHEEL_HALF_WIDTH]
        wheel.mass = wheel_mass
    wheel_spin = 2 * wheel_mass * R**2 / 5  # the ellipsoid (R, R, w) about its axle
    armature = max(float(spec.joint(name).armature) for name in C.WHEEL_JOINTS)
    offset = C.COM_X * rb
    yaw_inertia = (base.inertia[2] + chassis_mass * offset**2  # about the axle's middle
                   + 2 * wheel_mass * ((L / 2) ** 2 + (R**2 + C.WHEEL_HALF_WIDTH**2) / 5))
    kv = wheel_kv(body)
    torque = (max_wheel_torque(body, wheel_spin + armature, chassis_mass * offset, yaw_inertia) if ramped
              else max_wheel_torque(body, wheel_spin + armature))
    for name in C.WHEEL_ACTUATORS:
        act = spec.actuator(name)
        act.set_to_velocity(kv=kv)
        act.ctrllimited = True
        act.ctrlrange = [-body.max_wheel_speed, body.max_wheel_speed]
        act.forcelimited = True
        act.forcerange = [-torque, torque]


def _cylinder_inertia(mass: float, radius: float, height: float) -> list[float]:
    side = mass * (3 * radius**2 + height**2) / 12
    return [side, side, mass * radius**2 / 2]


def wheel_kv(body: RobotBody) -> float:
    """Velocity-actuator gain for a wheel-speed time constant of WHEEL_TIME_CONSTANT."""
    return body.mass * body.wheel_radius**2 / (2 * C.WHEEL_TIME_CONSTANT)


def max_wheel_torque(body: RobotBody, wheel_inertia: float = 0.0, offset_moment: float = 0.0,
                     yaw_inertia: float = 0.0) -> float:
    """Torque per wheel that lets each wheel's rim accelerate at max_acceleration a in every state the
    wheel-speed limit allows, so the robot follows any command within the controllers' wheel box.

    With the chassis' centre of mass d behind the axle (offset_moment m_c d, kg m), the yaw inertia I
    about the axle's middle (kg m^2), rim accelerations s_r, s_l and wheel speeds w_r, w_l, the right
    wheel's ground force is (m / 4 + I / L^2) s_r + (m / 4 - I / L^2) s_l - m_c d omega R w_l / L (the
    last term holds the centre of mass on its circle while the robot turns, |.| <= 2 m_c d v_max^2 / L^2;
    the left's is its mirror). So tau = R (max(m / 2, 2 I / L^2) a + 2 m_c d v_max^2 / L^2) + J a / R,
    J the wheel's spin inertia plus the joint's armature (`wheel_inertia`, kg m^2). Without the turning
    term, a robot reversing a fast turn lags its command by several rad/s and drifts.

    The turning term is for wheels whose speeds ramp at a (the "ramp" profile, `mjnav.actuation`: the
    rate limit is the ramp's, the torque only has to deliver it). Wheels given each command at once
    ("hold") have no limit but the torque, so theirs is the straight line's (offset_moment and
    yaw_inertia 0), which holds a start from rest at a."""
    R, L, a = body.wheel_radius, body.track_width, body.max_acceleration
    rim_force = max(body.mass / 2, 2 * yaw_inertia / L**2) * a + 2 * offset_moment * body.max_speed**2 / L**2
    return R * rim_force + wheel_inertia * a / R
