"""Issue 26, hardening round two, what remained: each class closed at its root, with a clear error."""

import json
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import MODEL, scenario_xml

from mjnav import compose, metrics, robot_model, scenario
from mjnav.cli import main
from mjnav.constants import MAX_ROBOTS
from mjnav.scenario import generators
from mjnav.spec import ScenarioError

TWO = '<robot name="a" pos="-1 0" goal="1 0"/><robot name="b" pos="1 0" goal="-1 0"/>'


def cli(capsys, *argv):
    """Exit status and the `mjnav: error:` lines of `mjnav argv` (never a traceback)."""
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, [line for line in err.splitlines() if line.startswith("mjnav: error:")]


def with_model(model) -> str:
    return scenario_xml(TWO).replace(f'model="{MODEL}"', f'model="{model}"')


# -- a robot model is a robot ------------------------------------------------------------------


def test_a_scene_file_as_robot_model_is_refused_naming_the_file(write_scene, capsys):
    scene_file = MODEL.parent / "scene.xml"
    path = write_scene(with_model(scene_file))
    code, errors = cli(capsys, "validate", path)
    assert code == 2 and errors[0].startswith(f"mjnav: error: {path}:8: <robot name='a'> attribute 'model': "
                                              f"{scene_file}: a robot model holds the robot alone")
    assert "a geom 'floor', a light: a scene file?" in errors[0]


def test_a_robot_model_with_a_second_body_is_refused(write_scene, capsys):
    text = MODEL.read_text().replace("</worldbody>", '<body name="stowaway"><freejoint/><geom size="0.1"/></body>'
                                     "</worldbody>")
    model = write_scene(text, "robot.xml")
    code, errors = cli(capsys, "validate", write_scene(with_model(model)))
    assert code == 2 and "also has a body 'stowaway'" in errors[0]


def test_a_robot_model_that_is_not_mjcf_is_refused_and_leaves_no_mujoco_log(write_scene, tmp_path, capsys,
                                                                            monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, errors = cli(capsys, "validate", write_scene(with_model("/etc/passwd")))
    assert code == 2 and "a robot model is an MJCF file ending in .xml, got 'passwd'" in errors[0]
    with pytest.raises(robot_model.RobotModelError, match=r"cannot load robot model.*MuJoCo: Must provide extension"):
        robot_model.load_spec(Path("/etc/passwd"))
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


# -- resources: counted before anything is built ---------------------------------------------------


def test_explicit_robots_count_against_the_robot_limit(write_scene, capsys):
    rows = "".join(f'<robot name="r{k}" pos="{k} 0" goal="{k} 5"/>\n' for k in range(MAX_ROBOTS + 1))
    path = write_scene(scenario_xml(rows))
    code, errors = cli(capsys, "validate", path)
    line = 8 + MAX_ROBOTS
    assert code == 2 and errors == [f"mjnav: error: {path}:{line}: <robot name='r{MAX_ROBOTS}'>: more than "
                                    f"{MAX_ROBOTS} robots in the scenario (mjnav.constants.MAX_ROBOTS)"]


FLEX = '<flexcomp name="fx" type="grid" count="200 200 200" spacing="0.01 0.01 0.01" pos="5 5 1" dim="3"/>'


@pytest.mark.parametrize("world, included, attribute", [
    (FLEX, None, "count"),
    ('<include file="inc.xml"/>', FLEX, "file"),
    ('<replicate count="20" offset="1 0 0"><flexcomp type="grid" count="30 30 1" dim="2"/></replicate>', None,
     "count"),
])
def test_a_flexcomp_counts_its_points_against_the_copy_limit(write_scene, world, included, attribute):
    if included is not None:
        write_scene(f"<mujoco>{included}</mujoco>", "inc.xml")
    with pytest.raises(ScenarioError, match=r"<flexcomp count> makes [0-9]+ copies") as info:
        scenario.load(write_scene(scenario_xml(TWO, world=world)))
    assert info.value.line == 6 and info.value.attribute == attribute


def test_a_crowded_pillar_field_fails_at_once_naming_the_pillars(write_scene, capsys):
    path = write_scene(scenario_xml('<pillars count="30" pillars="500" half_size="15.2" seed="7"/>'))
    started = time.perf_counter()
    code, errors = cli(capsys, "validate", path)
    assert time.perf_counter() - started < 10  # 28 s when every point had 200 x 500 draws against every other
    assert code == 2 and errors == [f"mjnav: error: {path}:8: <pillars> attribute 'pillars': cannot place 500 points "
                                    "1.3 m apart in the area; make the area larger or the pillars or pillar_spacing "
                                    "smaller"]


def test_scattered_points_are_those_drawn_one_at_a_time():
    low, high = np.array([-3.0, -3.0]), np.array([3.0, 3.0])
    rng, again = np.random.default_rng(5), np.random.default_rng(5)
    points = generators.scatter(rng, 20, 0.8, low, high, [generators.Keepout((0.0, 0.0), 0.5)], 0.2)
    expected = []
    while len(expected) < 20:
        p = again.uniform(low, high)
        if all(np.linalg.norm(np.array(expected).reshape(-1, 2) - p, axis=1) >= 0.8) and np.linalg.norm(p) >= 0.7:
            expected.append(p)
    assert np.array_equal(points, np.round(np.array(expected), 3))
    assert rng.random() == again.random()  # the generator is left where one draw at a time leaves it


MIXED = ('<circle count="8" radius="3"/><line count="3" from="-6 -1" to="-6 1" shift="12 0" body_radius="0.12"/>'
         '<robot name="far" pos="0 6" goal="0 8"/>')


def test_a_large_fleet_is_checked_from_one_robot_of_each_kind(monkeypatch):
    scn = scenario.loads(scenario_xml(MIXED, world='<geom type="box" size="0.2 0.2 0.2" pos="0 -6 0.2"/>'))
    whole = compose.compile_scene(scn).model
    assert compose.check_scene(scn) == compose.SceneSize(whole.nbody, whole.ngeom, whole.nu)
    monkeypatch.setattr(compose.C, "VALIDATE_BUILDS_UP_TO", 1)
    size = compose.check_scene(scn)
    assert (size.bodies, size.geoms, size.actuators) == (whole.nbody, whole.ngeom, whole.nu)
    assert size.build_s == pytest.approx(compose.build_seconds(12))


def test_a_large_fleet_still_has_every_placement_checked(monkeypatch):
    scn = scenario.loads(scenario_xml(MIXED, world='<geom name="w" type="box" size="0.5 0.5 0.2" pos="0 8 0.2"/>'))
    monkeypatch.setattr(compose.C, "VALIDATE_BUILDS_UP_TO", 1)
    with pytest.raises(ScenarioError, match="robot 'far' has its goal inside obstacle geom 'w'"):
        compose.check_scene(scn)


def test_validate_answers_a_fleet_of_thousands_in_seconds_with_the_build_time(write_scene, capsys):
    path = write_scene(scenario_xml('<circle count="3000" radius="400"/>'))
    started = time.perf_counter()
    code = main(["validate", str(path)])
    assert time.perf_counter() - started < 30  # building the model took minutes
    out = capsys.readouterr().out
    assert code == 0 and "3000 robots, 9001 bodies, 15001 geoms, 6000 actuators" in out
    assert f"building it takes about {compose.build_seconds(3000):.0f} s (one robot of each kind built)" in out


# -- metrics that agree with each other ------------------------------------------------------------


def test_a_robot_that_touched_anything_is_not_a_success():
    rec = SimpleNamespace(n_robots=4, contact_pairs=np.array([[0, 1]]), obstacle_contact_pairs=np.array([[2, 7]]),
                          mover_contact_pairs=np.zeros((0, 2)))
    assert metrics.touched(rec).tolist() == [True, True, True, False]


def test_a_run_with_contacts_is_not_called_a_success(tmp_path, capsys):
    """Sensor radius 0.35 with r = 0.3, the guarantee waived: both robots arrive, but they touched on the way."""
    code = main(["run", "swap_2", "--set", "sensor.radius=0.35", "--set", "short_range=allow", "--no-video",
                 "--quiet", "--out", str(tmp_path),
                 "--metrics", str(tmp_path / "m.json")])
    report = json.loads((tmp_path / "m.json").read_text())
    assert code == 0 and (report["n_reached"], report["collisions"], report["success_rate"]) == (2, 1, 0.0)


def test_thousands_of_robots_of_one_name_are_a_duplicate_error_before_any_build(write_scene, capsys, monkeypatch):
    monkeypatch.setattr(compose, "compile_scene", lambda scn: pytest.fail("built"))
    rows = "".join(f'<robot name="twin" pos="{k} 0" goal="{k} 5"/>\n' for k in range(5000))
    path = write_scene(scenario_xml(rows))
    code, errors = cli(capsys, "validate", path)
    assert code == 2 and errors[0] == f"mjnav: error: {path}:9: <robot> attribute 'name': duplicate " \
                                      "robot name 'twin'"
