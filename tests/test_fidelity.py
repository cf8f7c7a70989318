"""Physics fidelity: the MuJoCo robot against the ideal unicycle it is controlled as."""

import mujoco
import numpy as np
import pytest

from mjnav import compose, constants, fidelity, kinematics, scenario
from mjnav.worlds import UnicycleWorld
from tests.conftest import run, scenario_xml


@pytest.fixture(scope="module")
def default_report():
    return {row["manoeuvre"]: row for row in fidelity.report()}


@pytest.mark.parametrize("name", ["straight", "arc r=0.25", "arc r=0.5", "arc r=1", "arc r=2", "spin"])
def test_default_model_tracks_the_unicycle_within_2_percent(default_report, name):
    row = default_report[name]
    for key in ("v_error_pct", "omega_error_pct"):
        assert row[key] is None or row[key] < 2.0, (key, row[key])
    assert row["warnings"] == {}
    assert not row["tipped"] and not row["chassis_touched_floor"]


@pytest.mark.parametrize("name", ["arc r=0.25", "arc r=0.5", "arc r=1", "arc r=2"])
def test_arc_drift_after_5_s_is_under_2_percent_of_the_path(default_report, name):
    row = default_report[name]
    assert row["duration_s"] == 5.0
    assert row["drift_pct"] < 2.0


def test_spin_reversals_are_reported_with_the_centres_drift(default_report):
    """Turning back and forth at the wheel box's yaw acceleration: the ideal unicycle stays put, the
    MuJoCo robot's centre moves (README "Physics fidelity"); the report measures it, without warnings."""
    row = default_report["spin reversals"]
    assert row["warnings"] == {} and not row["tipped"] and not row["chassis_touched_floor"]
    assert row["path_m"] < 1e-6  # the ideal robot turns in place
    assert 0.0 < row["drift_m"] < 0.2
    assert row["drift_m"] > 10 * default_report["spin"]["drift_m"]


def test_speed_step_settles_quickly(default_report):
    assert 0.0 < default_report["speed step"]["rise_time_s"] < 0.3


def test_exact_arc_reference_matches_the_closed_form_circle():
    pose = np.array([0.0, 0.0, 0.0])
    for _ in range(1000):
        pose = kinematics.integrate_arc(pose, 0.5, 1.0, 0.001)  # radius 0.5, 1 rad
    assert pose[:2] == pytest.approx([0.5 * np.sin(1.0), 0.5 * (1 - np.cos(1.0))], abs=1e-9)


def test_wheels_commanded_beyond_the_limit_are_held_at_the_limit():
    setup = fidelity.Setup()
    scene = compose.compile_scene(fidelity.robot_scenario(setup))
    m, d = scene.model, mujoco.MjData(scene.model)
    d.ctrl[:] = 2 * setup.max_wheel_speed
    mujoco.mj_step(m, d, nstep=1500)
    wheels = d.qvel[[scene.robots.wheel_dof_right[0], scene.robots.wheel_dof_left[0]]]
    assert wheels == pytest.approx([setup.max_wheel_speed] * 2, rel=0.02)


def test_controller_never_commands_beyond_the_wheel_limit():
    rec = run(scenario.load(constants.SCENES_DIR / "circle_15.xml"), duration=6).recording
    assert np.abs(rec.wheel_command).max() <= 20.0 + 1e-9
    R, L = 0.033, 0.16
    w_r, w_l = kinematics.unicycle_to_wheels(rec.command[..., 0], rec.command[..., 1], R, L)
    assert max(np.abs(w_r).max(), np.abs(w_l).max()) <= 20.0 * (1 + 1e-9)  # before any clamping


def test_heterogeneous_robots_both_reach_their_goals():
    scn = scenario.loads(scenario_xml(
        '<robot name="small" pos="-1.5 0.6" goal="1.5 0.6"/>'
        '<robot name="big" pos="1.5 -0.6" goal="-1.5 -0.6" wheel_radius="0.05" track_width="0.3" '
        'body_radius="0.2" mass="3"/>',
        controller='safety_radius="0.45"', sensor='radius="2"',
    ))
    scene = compose.compile_scene(scn)
    assert scene.model.geom("big/wheel_left").size[0] == pytest.approx(0.05)
    assert scene.model.geom("small/wheel_left").size[0] == pytest.approx(0.033)
    result = run(scn).metrics
    assert result["n_reached"] == 2 and result["collisions"] == 0 and result["mujoco_warnings"] == {}


def test_ideal_world_drives_exact_arcs():
    scn = scenario.loads(scenario_xml('<robot name="a" pos="0 0" yaw="0" goal="3 0"/>'))
    world = UnicycleWorld(compose.compile_scene(scn))
    w = kinematics.unicycle_to_wheels(0.4, 0.8, 0.033, 0.16)
    world.set_wheel_speeds(np.array([w]))
    for _ in range(round(1.0 / scn.timestep)):
        world.step()
    expected = kinematics.integrate_arc(np.array([0.0, 0.0, 0.0]), 0.4, 0.8, 1.0)
    assert world.poses()[0] == pytest.approx(expected, abs=1e-9)


@pytest.mark.slow
def test_closed_loop_swap_2_agrees_with_the_ideal_unicycle():
    result = fidelity.closed_loop(scenario.load(constants.SCENES_DIR / "swap_2.xml"))
    assert result["reached_mujoco"] == result["reached_ideal"] == 2
    # documented bounds (README, "Closed loop"): arrival within 0.5 s, paths within 0.5 m
    assert result["max_abs_arrival_diff_s"] < 0.5
    assert result["max_deviation_m"] < 0.5
    assert abs(result["min_separation_mujoco"] - result["min_separation_ideal"]) < 0.05
