"""Baselines on the same robots: registry entries, navground's parameters and mapping, one short run each,
and `mjnav compare`."""

import math
import sys
import textwrap

import numpy as np
import pandas as pd
import pytest

import mjnav
from mjnav import compare, sweep
from mjnav.cli import main
from mjnav.controllers import CONTROLLERS, Observation, make_controller
from mjnav.controllers.baselines import hl, hrvo, orca, social_force
from mjnav.controllers.baselines.navground import COMMON
from mjnav.scenario.parser import loads

BASELINES = ("orca", "hrvo", "social-force", "hl", "cbf", "go-to-goal")
NAVGROUND = {"orca": orca, "hrvo": hrvo, "social-force": social_force, "hl": hl}
# ours differs from navground's default on purpose (the fairest setting)
CHOSEN = {("orca", "effective_center"): True}


def test_every_baseline_is_a_registered_controller_with_declared_parameters():
    for name in BASELINES:
        cls = CONTROLLERS.get(name)
        assert cls.PARAMS and all(p.doc for p in cls.PARAMS.values())
        assert CONTROLLERS.doc(name)
    assert set(compare.COMPARED) <= set(CONTROLLERS.names())


@pytest.mark.parametrize("name", sorted(NAVGROUND))
def test_navground_parameters_are_navgrounds_own_with_its_defaults(name):
    ng = pytest.importorskip("navground.core")
    module = NAVGROUND[name]
    behavior = ng.Behavior.make_type(CONTROLLERS.get(name).BEHAVIOR)
    declared = {key: prop.default_value for key, prop in behavior.properties.items()}
    assert set(module.OWN) == set(declared)
    for key, param in module.OWN.items():
        expected = CHOSEN.get((name, key), declared[key])
        assert param.default == pytest.approx(expected, rel=1e-6), key
    assert COMMON["horizon"].default == ng.Behavior.make_type(CONTROLLERS.get(name).BEHAVIOR).horizon


def _controller(name, **params):
    scn = loads(f'<scenario><controller type="{name}" obstacle_margin="0.05" safety_radius="0.3"/>'
                '<robots><robot name="a" pos="0 0" goal="3 0"/></robots></scenario>', base_dir=".")
    robot = scn.robots[0]
    config = {**robot.controller.settings(), **params}
    return make_controller(robot.body, config, 0.02)


def _observation(**fields):
    base = {"time": 0.0, "pose": np.array([0.0, 0.0, 0.0]), "velocity": np.zeros(2), "goal": np.array([3.0, 0.0]),
                "neighbor_ids": np.array([1]), "neighbor_positions": np.array([[1.0, 0.0]]),
                "neighbor_velocities": np.array([[-0.3, 0.0]]), "neighbor_clearance": np.array([0.3])}
    return Observation(**{**base, **fields})


def test_navground_behaviour_gets_our_body_margin_and_neighbour_clearance():
    pytest.importorskip("navground.core")
    controller = _controller("orca")
    behavior = controller.behavior
    assert behavior.radius == pytest.approx(controller.body.body_radius)
    assert behavior.safety_margin == pytest.approx(0.05)
    assert behavior.kinematics.get("wheel_axis") == pytest.approx(controller.body.track_width)
    assert behavior.max_speed == pytest.approx(controller.body.max_speed, rel=1e-6)
    assert behavior.optimal_speed == pytest.approx(controller.body.max_speed, rel=1e-6)  # default: top speed
    assert behavior.get("effective_center") is True
    controller.decide(_observation())
    [neighbor] = behavior.environment_state.neighbors
    # navground keeps radius + safety_margin + neighbour radius between centres: our clearance r
    assert behavior.radius + behavior.safety_margin + neighbor.radius == pytest.approx(0.3, rel=1e-6)
    assert np.allclose(neighbor.velocity, (-0.3, 0.0))


def test_navground_command_fits_the_wheels_and_an_unknown_velocity_is_counted():
    pytest.importorskip("navground.core")
    for name in NAVGROUND:
        controller = _controller(name)
        decision = controller.decide(_observation(neighbor_velocities=np.array([[np.nan, np.nan]])))
        body = controller.body
        wheel = (abs(decision.v) + abs(decision.omega) * body.track_width / 2) / body.wheel_radius
        assert wheel <= body.max_wheel_speed * (1 + 1e-5), name
        assert decision.unknown_readings == 1, name


def test_a_navground_baseline_without_navground_fails_validation_saying_how_to_install(monkeypatch):
    from mjnav.controllers.baselines import navground

    monkeypatch.setattr(navground, "available", lambda: False)
    with pytest.raises(mjnav.ScenarioError, match=r"mjnav\[baselines\]"):
        mjnav.load_scenario("swap_2", {"controller.type": "hrvo"})


def test_cbf_keeps_the_barrier_where_go_to_goal_does_not():
    """Two robots head-on in the ideal world: the certificate keeps them r apart, no avoidance collides."""
    runs = {name: mjnav.load("swap_2", {"controller.type": name}, world="unicycle").run().metrics
            for name in ("cbf", "go-to-goal")}
    assert runs["go-to-goal"]["collisions"] > 0
    assert runs["cbf"]["collisions"] == 0 and runs["cbf"]["min_separation"] >= 0.3 - 0.01
    assert runs["cbf"]["n_reached"] == 2


@pytest.mark.parametrize("name", ["orca", "hrvo", "social-force", "hl"])
def test_one_short_run_of_each_navground_baseline_moves_towards_the_goals(name):
    pytest.importorskip("navground.core")
    sim = mjnav.load("swap_2", {"controller.type": name}, duration=2.0)
    result = sim.run()
    rec = result.recording
    start, end = rec.arrays["pose"][0, :, :2], rec.arrays["pose"][-1, :, :2]
    goals = np.asarray(rec.goals)
    assert np.all(np.linalg.norm(end - goals, axis=1) < np.linalg.norm(start - goals, axis=1) - 0.3)
    assert result.metrics["collisions"] == 0


def test_a_navground_run_repeats_exactly():
    pytest.importorskip("navground.core")
    poses = [mjnav.load("circle_15", {"controller.type": "orca"}, world="unicycle", duration=3.0).run()
             .recording.arrays["pose"] for _ in range(2)]
    assert np.array_equal(poses[0], poses[1])


def test_setting_the_controller_type_drops_the_files_settings_of_its_former_type():
    scn = mjnav.load_scenario("circle_15", {"controller.type": "cbf"})  # the file sets alpha and lookahead
    params = scn.robots[0].controller.params
    assert scn.robots[0].controller.type == "cbf" and "alpha" not in params
    assert params["lookahead"] == 0.05  # cbf's own default, not the file's 0.1 for ma-clf-qp
    assert scn.robots[0].controller.safety_radius == 0.3  # the common settings stay
    with pytest.raises(mjnav.ScenarioError, match="alpha"):  # given with the new type, it is checked against it
        mjnav.load_scenario("circle_15", {"controller.type": "cbf", "alpha": "2"})


def test_compare_prints_writes_and_plots_one_row_per_scene_and_controller(tmp_path, capsys):
    code = main(["compare", "swap_2", "--controllers", "ma-clf-qp,go-to-goal", "--seeds", "0-1", "--world",
                 "unicycle", "--duration", "8", "--workers", "2", "--out", str(tmp_path)])
    assert code == 0
    out = capsys.readouterr().out
    table = pd.read_csv(tmp_path / "compare.csv")
    assert list(table["controller"]) == ["ma-clf-qp", "go-to-goal"] and list(table["runs"]) == [2, 2]
    ours, floor = table.iloc[0], table.iloc[1]
    assert ours["contacts"] == 0 and ours["success"] == 1.0 and ours["closest_pair_m"] >= 0.29
    assert floor["contacts"] >= 2 and floor["success"] == 0.0  # each run touches: the table can tell them apart
    runs = pd.read_csv(tmp_path / "runs.csv")
    assert len(runs) == 4 and runs["recording"].notna().all()
    for name in (*compare.PLOTS.values(), "compare.md"):
        assert (tmp_path / name).stat().st_size > 0
    assert "go-to-goal" in out and "| scene" in (tmp_path / "compare.md").read_text()


def test_compare_rejects_an_unknown_controller_before_running(tmp_path, capsys):
    assert main(["compare", "swap_2", "--controllers", "ma-clf-qp,orka", "--out", str(tmp_path)]) == 2
    assert "unknown controller 'orka'" in capsys.readouterr().err
    assert not (tmp_path / "runs.csv").exists()


def test_summary_means_over_seeds_and_makespan_only_where_all_arrived():
    table = pd.DataFrame({
        "scene": ["s"] * 3, compare.KEY: ["a"] * 3, "seed": [0, 1, 2], "error": ["", "", ""],
        "n_robots": [2, 2, 2], "n_reached": [2, 1, 2], "success_rate": [1.0, 0.5, 1.0], "collisions": [0, 1, 0],
        "obstacle_collisions": [0, 0, 0], "mover_collisions": [0, 0, 0], "safety_violations": [0, 2, 0],
        "min_separation": [0.31, 0.1, 0.35], "mean_time_to_goal": [5.0, 7.0, 6.0], "makespan": [6.0, None, 8.0],
        "mean_wait_s": [0.0, 1.0, 2.0], "infeasible_steps": [0, 3, 0], "control_us_median": [10.0, 30.0, 20.0]})
    [row] = compare.summarise(table).to_dict("records")
    assert row["success"] == pytest.approx(2.5 / 3) and row["contacts"] == 1 and row["pairs_below_r"] == 2
    assert row["closest_pair_m"] == 0.1 and row["makespan_s"] == 7.0 and row["complete_runs"] == 2
    assert row["decide_us"] == 20.0 and row["infeasible_steps"] == 3 and row["arrived"] == pytest.approx(5 / 6)


PLUGIN = '''
from mjnav.controllers import register
from mjnav.controllers.baselines.go_to_goal import GoToGoal


@register("plugin-go")
class PluginGo(GoToGoal):
    """A plugin's controller."""
'''


def test_a_plugins_controller_runs_on_ray_workers(tmp_path, monkeypatch):
    ray = pytest.importorskip("ray")
    (tmp_path / "mjnav_test_plugin.py").write_text(textwrap.dedent(PLUGIN))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}:{':'.join(p for p in sys.path if p)}")
    monkeypatch.setattr(CONTROLLERS, "_types", dict(CONTROLLERS._types))  # the registry as it was, afterwards
    from mjnav.registry import load_plugin

    load_plugin("mjnav_test_plugin")
    items = compare.plan(["swap_2"], ["plugin-go"], [0], world="unicycle", duration=0.5,
                         plugins=["mjnav_test_plugin"])
    table = sweep.run_sweep(items, workers=1, backend="ray")
    assert not ray.is_initialized()
    assert list(table["error"]) == [""] and table["n_robots"][0] == 2


def test_obstacles_become_navgrounds_discs_and_segments():
    ng = pytest.importorskip("navground.core")
    from mjnav.controllers.baselines.navground import footprints
    from mjnav.obstacles import BOX, CIRCLE, STADIUM, Obstacles

    obstacles = Obstacles(geom_ids=np.arange(3), kind=np.array([CIRCLE, BOX, STADIUM]),
                          center=np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]]),
                          axes=np.tile(np.eye(2), (3, 1, 1)), half=np.array([[0, 0], [0.5, 0.25], [1.0, 0]]),
                          radius=np.array([0.2, 0.0, 0.1]))
    discs, lines = footprints(ng, obstacles)
    assert len(discs) == 3 and len(lines) == 6
    corners = {tuple(np.round(p, 6)) for segment in lines[:4] for p in (segment.p1, segment.p2)}
    assert corners == {(2.5, 0.25), (1.5, 0.25), (1.5, -0.25), (2.5, -0.25)}
    assert math.isclose(discs[0].radius, 0.2, rel_tol=1e-6)


def test_compare_video_renders_a_run_per_scene_and_controller(tmp_path, capsys):
    code = main(["compare", "swap_2", "--controllers", "go-to-goal", "--seeds", "0", "--world", "unicycle",
                 "--duration", "1", "--workers", "1", "--out", str(tmp_path), "--video"])
    assert code == 0
    [video] = (tmp_path / "videos").glob("*.mp4")
    assert video.name == "swap_2__go-to-goal__seed0.mp4" and video.stat().st_size > 0


def test_a_type_override_drops_the_per_robot_settings_of_the_former_type_and_keeps_moved_ones():
    xml = ('<scenario><controller type="ma-clf-qp" alpha="2" sensing_radius="3.0"/><robots>'
           '<robot name="a" pos="0 0" goal="3 0" alpha="2.0"/>'
           '<robot name="b" pos="0 2" goal="3 2" type="ma-clf-qp" lookahead="0.12"/>'
           '<circle count="4" radius="2" center="10 0" alpha="0.5"/></robots></scenario>')
    with pytest.warns(mjnav.spec.ScenarioWarning, match="deprecated"):
        scn = loads(xml, base_dir=".", overrides={"controller.type": "cbf"})
    assert {r.controller.type for r in scn.robots} == {"cbf"}
    assert {r.controller.params["lookahead"] for r in scn.robots} == {0.05}  # cbf's own default everywhere
    assert {r.sensor.radius for r in scn.robots} == {3.0}  # the moved setting still holds


def test_compare_refuses_a_scene_given_twice(tmp_path, capsys):
    assert main(["compare", "swap_2", "swap_2", "--controllers", "cbf", "--out", str(tmp_path)]) == 2
    assert "two scenes of one name" in capsys.readouterr().err
