"""Every MJCF model file is loaded and stepped, and must not raise MuJoCo warnings."""

import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjnav import compose, constants, scenario
from tests.conftest import scenario_xml

MODEL_FILES = sorted(constants.MODELS_DIR.rglob("*.xml"))


@pytest.mark.parametrize("path", MODEL_FILES, ids=lambda p: str(p.relative_to(constants.MODELS_DIR)))
def test_model_file_loads_and_steps_without_warnings(path: Path):
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    data.ctrl[:] = 0.5 * model.actuator_ctrlrange[:, 1]
    mujoco.mj_step(model, data, nstep=1000)
    assert all(w.number == 0 for w in data.warning), [
        mujoco.mjtWarning(k).name for k, w in enumerate(data.warning) if w.number
    ]
    assert np.all(np.isfinite(data.qpos))


def test_model_files_exist():
    names = {p.name for p in MODEL_FILES}
    assert {"diffdrive.xml", "scene.xml"} <= names


def _compiled(robots: str, controller: str = "", world: str = ""):
    scn = scenario.loads(scenario_xml(robots, controller=controller, world=world))
    return compose.compile_scene(scn)


def test_scenario_parameters_appear_exactly_in_the_compiled_model():
    scene = _compiled(
        '<robot name="a" pos="0 0" goal="1 0" wheel_radius="0.05" track_width="0.3" body_radius="0.2" '
        'mass="2.5" max_wheel_speed="12"/>'
        '<robot name="b" pos="2 2" goal="3 3"/>',
        controller='safety_radius="0.5"',
    )
    m = scene.model
    for name, (R, L, rb, mass, wmax) in {"a": (0.05, 0.3, 0.2, 2.5, 12.0), "b": (0.033, 0.16, 0.1, 1.0, 20.0)}.items():
        wheel_l, wheel_r = m.geom(f"{name}/wheel_left"), m.geom(f"{name}/wheel_right")
        assert wheel_l.size[:2] == pytest.approx([R, R]) and wheel_r.size[:2] == pytest.approx([R, R])
        assert m.body(f"{name}/wheel_left").pos[1] == pytest.approx(L / 2)
        assert m.body(f"{name}/wheel_right").pos[1] == pytest.approx(-L / 2)
        assert m.body(f"{name}/base").pos[2] == pytest.approx(R)  # axle one wheel radius up
        assert m.geom(f"{name}/chassis").size[0] == pytest.approx(rb)
        assert m.body(f"{name}/base").subtreemass[0] == pytest.approx(mass)
        for side in ("left", "right"):
            assert m.actuator(f"{name}/wheel_{side}").ctrlrange == pytest.approx([-wmax, wmax])


def test_caster_is_frictionless_and_wheels_grip():
    scene = _compiled('<robot name="a" pos="0 0" goal="1 0"/>')
    m, d = scene.model, mujoco.MjData(scene.model)
    mujoco.mj_step(m, d, nstep=200)
    floor = m.geom("floor").id
    contact_dim = {}
    for c in d.contact[: d.ncon]:
        other = c.geom[1] if c.geom[0] == floor else c.geom[0]
        contact_dim[m.geom(other).name] = (int(c.dim), float(c.friction[0]))
    assert set(contact_dim) == {"a/caster", "a/wheel_left", "a/wheel_right"}  # chassis clear of floor
    assert contact_dim["a/caster"][0] == 1  # normal force only: no friction at all
    assert contact_dim["a/wheel_left"] == (3, pytest.approx(1.0))


def test_one_constraint_problem_moves_the_robots_as_islands_do():
    """mjnav solves all contacts as one problem (faster for many robots); MuJoCo's default splits them into
    islands. The same motion, robots pushing each other and a wall included."""
    scene = _compiled(
        '<robot name="a" pos="0 0" yaw="0" goal="3 0"/><robot name="b" pos="0.25 0" yaw="3.14159" goal="-3 0"/>'
        '<robot name="c" pos="1.5 1.25" yaw="1.5708" goal="1.5 3"/><robot name="d" pos="-1 -1" yaw="0.5" goal="2 2"/>',
        world='<geom name="wall" type="box" size="1 0.1 0.2" pos="1.5 1.5 0.2"/>')
    m = scene.model
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_ISLAND
    # a and b head-on, c into the wall, each pushing with the wheels 1 rad/s behind their command: within the
    # wheels' grip (at the torque cap a stalled wheel pushes at about the friction limit, where slipping is chaotic)
    wheels = {"a": (1, 1), "b": (1, 1), "c": (1, 1), "d": (15, 9)}

    def positions(disableflags: int) -> np.ndarray:
        m.opt.disableflags = disableflags
        d = mujoco.MjData(m)
        for name, (right, left) in wheels.items():
            d.actuator(f"{name}/wheel_right").ctrl, d.actuator(f"{name}/wheel_left").ctrl = right, left
        mujoco.mj_step(m, d, nstep=1000)
        assert d.nisland == (0 if disableflags else 3)
        pushing = {tuple(sorted((m.geom(c.geom[0]).name[0], m.geom(c.geom[1]).name[0]))) for c in d.contact[:d.ncon]}
        assert {("a", "b"), ("c", "w")} <= pushing  # the pairs are still pressed together after 2 s
        return np.array([d.body(f"{name}/base").xpos for name in wheels])

    flags = int(m.opt.disableflags)
    ours, islands = positions(flags), positions(flags & ~int(mujoco.mjtDisableBit.mjDSBL_ISLAND))
    assert np.abs(ours - islands).max() < 1e-6  # the Euler integrator instead of implicitfast: 1.1e-4 m


def test_the_scenes_physics_options_reach_the_model_without_attach_warnings(capfd):
    """The robot file sets its own timestep and integrator; the scenario's win, and MuJoCo has nothing to warn of."""
    scn = scenario.loads(scenario_xml('<robot name="a" pos="0 0" goal="1 0"/><robot name="b" pos="1 1" goal="0 1"/>',
                                      physics='timestep="0.001" integrator="rk4"'))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = compose.compile_scene(scn).model
    assert model.opt.timestep == 0.001 and model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    out, err = capfd.readouterr()
    assert "conflict" not in (out + err + " ".join(str(w.message) for w in caught)).lower()


@pytest.mark.parametrize("robot", ['', 'wheel_radius="0.05" track_width="0.3" body_radius="0.2" mass="2.5" '
                                   'max_acceleration="1.5" safety_radius="0.45"'])
def test_a_full_speed_step_accelerates_at_the_declared_max_acceleration(robot):
    """Wheels given each command at once (preset paper's "hold" profile): the torque cap accounts for
    everything the wheels turn (the robot's mass, the wheels' own spin inertia and the joints'
    armature), so braking and starting take what the safety filter assumes. (Ramped wheels are
    rate-limited by the ramp and have torque to spare for turning: the next test.)"""
    scene = _compiled(f'<robot name="a" pos="0 0" goal="1 0" {robot}/>', controller='preset="paper"')
    m, d = scene.model, mujoco.MjData(scene.model)
    body = scene.scenario.robots[0].body
    d.ctrl[:] = body.max_wheel_speed
    base = m.body("a/base").id
    speeds = []
    for _ in range(int(0.6 * body.max_speed / body.max_acceleration / m.opt.timestep)):
        mujoco.mj_step(m, d)
        speeds.append(float(d.cvel[base][3:5] @ d.xmat[base].reshape(3, 3)[:2, 0]))
    # the middle of the ramp, away from the servo's start and the speed limit
    speeds = np.array(speeds)
    steps = slice(len(speeds) // 3, 2 * len(speeds) // 3)
    slope = np.polyfit(np.arange(len(speeds))[steps] * m.opt.timestep, speeds[steps], 1)[0]
    assert slope == pytest.approx(body.max_acceleration, rel=0.05)


@pytest.mark.parametrize(("preset", "ramped"), [("default", True), ("paper", False)])
def test_ramped_wheels_follow_a_fast_turn_reversed_at_the_wheel_box_rate(preset, ramped):
    """Reversing a spin at top speed on the ramp (each wheel a dt / R a period, `mjnav.actuation`) also
    has to hold the centre of mass, 3 cm behind the axle, on its circle: the ramped robot's torque cap
    covers it (`robot_model.max_wheel_torque`) and the wheels stay within 1 rad/s of the ramp; with the
    straight line's cap (a held command's) they fall more than 3 rad/s behind."""
    scn = scenario.loads(f'<scenario><controller preset="{preset}"/><robots>'
                         '<robot name="a" pos="0 0" goal="1 0"/></robots></scenario>')
    m = compose.compile_scene(scn).model
    d, body = mujoco.MjData(m), scn.robots[0].body
    right, left = m.actuator("a/wheel_right"), m.actuator("a/wheel_left")
    joints = [m.joint("a/wheel_right").dofadr[0], m.joint("a/wheel_left").dofadr[0]]
    substeps = round(scn.control_period / m.opt.timestep)
    step, top = body.max_acceleration * scn.control_period / body.wheel_radius, body.max_wheel_speed
    wheels, lag = np.zeros(2), []
    for target in [np.array([top, -top])] * 40 + [np.array([-top, top])] * 40:
        end = np.clip(target, wheels - step, wheels + step)
        slope = (end - wheels) / scn.control_period
        for k in range(substeps):
            ramp = wheels + slope * (k + 1) * m.opt.timestep
            d.ctrl[right.id], d.ctrl[left.id] = ramp + constants.WHEEL_TIME_CONSTANT * slope
            mujoco.mj_step(m, d)
        wheels = end
        lag.append(np.abs(d.qvel[joints] - wheels).max())
    assert (max(lag) < 1.0) == ramped and (max(lag) > 3.0) == (not ramped), max(lag)
