"""Every shipped scene validates, compiles and steps; the headline scenes succeed safely."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjnav import compose, constants, scenario
from mjnav.worlds import MujocoWorld
from tests.conftest import run as run_scenario

SCENES = sorted(constants.SCENES_DIR.glob("*.xml"))


def test_the_required_scenes_ship():
    assert {"circle_15.xml", "swap_2.xml", "crossing.xml"} <= {p.name for p in SCENES}


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_scene_compiles_and_steps_one_second_without_warnings(path: Path):
    scene = compose.compile_scene(scenario.load(path))
    world = MujocoWorld(scene)
    world.set_wheel_speeds(np.full((len(scene.robots), 2), 5.0))
    steps = round(1.0 / scene.model.opt.timestep)
    mujoco.mj_step(world.model, world.data, nstep=steps)
    assert world.warnings() == {}
    assert np.all(np.isfinite(world.data.qpos))


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_exported_mjcf_loads_in_plain_mujoco(path: Path, tmp_path: Path):
    scene = compose.compile_scene(scenario.load(path))
    out = tmp_path / "exported.xml"
    out.write_text(scene.to_xml())
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.nbody == scene.model.nbody and model.nu == scene.model.nu


def run(name: str) -> dict:
    return run_scenario(scenario.load(constants.SCENES_DIR / f"{name}.xml")).metrics


def assert_success_and_safety(result: dict, safety_radius: float) -> None:
    assert result["n_reached"] == result["n_robots"], result
    assert result["collisions"] == 0, result
    assert result["safety_violations"] == 0, result
    assert result["min_separation"] >= safety_radius - 0.01, result
    assert result["mujoco_warnings"] == {}, result


@pytest.mark.slow
def test_circle_15_all_reach_without_contact():
    result = run("circle_15")
    assert result["n_robots"] == 15
    assert_success_and_safety(result, 0.3)


@pytest.mark.slow
def test_swap_2_head_on_does_not_deadlock():
    result = run("swap_2")
    assert_success_and_safety(result, 0.3)
    assert result["makespan"] < 15.0  # 4 m at 0.66 m/s plus the detour, not a freeze


@pytest.mark.slow
def test_crossing_all_reach_without_contact():
    result = run("crossing")
    assert result["n_robots"] == 16
    assert_success_and_safety(result, 0.3)


def test_the_environment_scenes_ship():
    assert {"warehouse.xml", "doorway.xml", "pedestrians.xml", "pillars.xml", "u_trap.xml", "long_wall.xml"} <= {
        p.name for p in SCENES}


@pytest.mark.slow
def test_pillars_all_reach_without_touching_pillars_or_robots():
    result = run("pillars")
    assert result["n_robots"] == 30
    assert_success_and_safety(result, 0.3)
    assert result["obstacle_collisions"] == 0 and result["min_obstacle_clearance"] > 0.0


@pytest.mark.slow
@pytest.mark.parametrize("name,at_least", [("doorway", 12), ("warehouse", 20)])
def test_cluttered_scenes_are_safe_and_make_progress(name, at_least):
    result = run(name)
    assert result["obstacle_collisions"] == 0, result
    assert result["collisions"] == 0, result
    assert result["safety_violations"] == 0, result
    assert result["min_obstacle_clearance"] > 0.0, result
    # every robot (README, "Shipped scenes"); doorway as written is the slowest of 20 perturbed draws
    # (59.4 s of its 90, "Spread of outcomes")
    assert result["n_reached"] >= at_least, result


@pytest.mark.slow
def test_pedestrians_all_reach_without_blamed_mover_contacts():
    result = run("pedestrians")
    assert result["mover_collisions_blamed"] == 0, result
    assert_success_and_safety(result, 0.3)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["u_trap", "long_wall"])
def test_map_scenes_all_arrive_round_the_walls(name):
    """A robot heading straight for its goal stops for good in front of these walls (route="none")."""
    result = run(name)
    assert_success_and_safety(result, 0.3)
    assert result["obstacle_collisions"] == 0 and result["min_obstacle_clearance"] > 0.0, result
