"""Static obstacles, line-of-sight sensing and moving non-cooperative agents."""

import mujoco
import numpy as np
import pytest

from mjnav import compose, obstacles, scenario
from tests.conftest import run, scenario_xml

WALL = '<geom name="wall" type="box" size="0.1 1 0.3" pos="0 0 0.3"/>'


def footprints(world: str) -> obstacles.Obstacles:
    scene = compose.compile_scene(
        scenario.loads(scenario_xml('<robot name="a" pos="-4 -4" goal="-3 -4"/>', world=world)))
    data = mujoco.MjData(scene.model)
    mujoco.mj_forward(scene.model, data)
    return obstacles.from_model(scene.model, data)


def box_outline(center, half, yaw, n=4000):
    t = np.linspace(0, 1, n, endpoint=False)
    local = np.concatenate([
        np.column_stack([-half[0] + 2 * half[0] * t, np.full(n, -half[1])]),
        np.column_stack([np.full(n, half[0]), -half[1] + 2 * half[1] * t]),
        np.column_stack([half[0] - 2 * half[0] * t, np.full(n, half[1])]),
        np.column_stack([np.full(n, -half[0]), half[1] - 2 * half[1] * t]),
    ])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.asarray(center) + local @ np.array([[c, s], [-s, c]])


def circle_outline(center, radius, n=8000):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.asarray(center) + radius * np.column_stack([np.cos(a), np.sin(a)])


def stadium_outline(a, b, radius, n=8000):
    t = np.linspace(0, 1, 400)[:, None]
    axis = np.asarray(a) + t * (np.asarray(b) - np.asarray(a))
    ring = circle_outline((0, 0), radius, n // 20)
    return (axis[:, None, :] + ring[None, :, :]).reshape(-1, 2)  # union of circles along the axis


SHAPES = [
    ('<geom type="box" size="0.4 0.2 0.3" pos="1 0.5 0.3" euler="0 0 30"/>',
     box_outline((1, 0.5), (0.4, 0.2), np.radians(30))),
    ('<geom type="cylinder" size="0.3 0.2" pos="-1 1 0.2"/>', circle_outline((-1, 1), 0.3)),
    ('<geom type="capsule" fromto="-1 -1 0.2 0.5 -0.5 0.2" size="0.15"/>',
     stadium_outline((-1, -1), (0.5, -0.5), 0.15)),
    ('<geom type="sphere" size="0.25" pos="2 -1 0.25"/>', circle_outline((2, -1), 0.25)),
]


@pytest.mark.parametrize("geom,outline", SHAPES)
def test_distance_to_footprint_matches_the_true_outline(geom, outline):
    obs = footprints(geom)
    assert len(obs) == 1
    rng = np.random.default_rng(0)
    for point in rng.uniform(-3, 3, (40, 2)):
        _, dist = obs.closest(point)
        nearest = np.min(np.linalg.norm(outline - point, axis=1))
        if dist[0] >= 0:  # outside: the distance to the outline (stadium: to its union of circles)
            assert dist[0] == pytest.approx(nearest, abs=0.004)


@pytest.mark.parametrize("geom,outline", SHAPES)
def test_closest_point_lies_on_the_outline(geom, outline):
    obs = footprints(geom)
    rng = np.random.default_rng(1)
    for point in rng.uniform(-3, 3, (20, 2)):
        surface, dist = obs.closest(point)
        assert abs(obs.closest(surface[0])[1][0]) < 1e-9
        if dist[0] >= 0:
            assert np.min(np.linalg.norm(outline - surface[0], axis=1)) < 0.004


def test_static_obstacles_exclude_floor_robots_and_movers():
    text = scenario_xml('<robot name="a" pos="-2 0" goal="2 0"/>', world=WALL).replace(
        "</robots>", '</robots><movers><mover name="m" path="0 3; 1 3"/></movers>')
    scene = compose.compile_scene(scenario.loads(text))
    data = mujoco.MjData(scene.model)
    mujoco.mj_forward(scene.model, data)
    obs = obstacles.from_model(scene.model, data)
    assert [scene.model.geom(g).name for g in obs.geom_ids] == ["wall"]


@pytest.mark.parametrize("world", ["mujoco", "unicycle"])
@pytest.mark.parametrize("mode,expected", [("line_of_sight", False), ("range", True)])
def test_a_wall_hides_robots_only_in_line_of_sight_mode(mode, expected, world):
    scn = scenario.loads(scenario_xml('<robot name="a" pos="-0.6 0" goal="-0.6 1"/>'
                                      '<robot name="b" pos="0.6 0" goal="0.6 1"/>',
                                      world=WALL, sensor=f'type="{mode}"'))
    rec = run(scn, duration=0.1, world=world).recording
    assert rec.sensed[0, 0, 1] == expected and rec.sensed[0, 1, 0] == expected


def test_a_robot_coming_round_the_corner_is_sensed_from_then_on():
    # b drives north past the wall's end; a waits still behind the wall
    scn = scenario.loads(scenario_xml(
        '<robot name="a" pos="-0.6 0" yaw="1.5708" goal="-0.6 0.1"/>'
        '<robot name="b" pos="0.7 -0.2" yaw="1.5708" goal="0.7 3.2"/>',
        world=WALL, sensor='type="line_of_sight" radius="4"', head='duration="12"'))
    rec = run(scn, duration=8).recording
    seen = rec.sensed[:, 0, 1]
    assert not seen[0]
    first = int(np.argmax(seen))
    assert first > 0 and rec.pose[first, 1, 1] > 0.9  # seen once past the wall's end (y = 1)
    b_in_range = np.linalg.norm(rec.pose[:, 1, :2] - rec.pose[:, 0, :2], axis=1) < 3
    assert np.all(seen[first:][b_in_range[first:]])


def test_a_robot_driving_at_a_wall_never_touches_it():
    scn = scenario.loads(scenario_xml('<robot name="a" pos="-2 0" goal="2 0.3"/>', world=WALL,
                                      head='duration="25"'))
    result = run(scn).metrics
    assert result["obstacle_collisions"] == 0
    assert result["min_obstacle_clearance"] >= 0.05 - 0.01  # obstacle_margin, 1 cm tolerance


def test_a_crossing_mover_is_avoided():
    # the mover walks south across the robot's straight path and would hit it at t ~ 3 s
    text = scenario_xml('<robot name="a" pos="-2 0" goal="3 0"/>', sensor='radius="2"',
                        head='duration="20"').replace(
        "</robots>",
        '</robots><movers><mover name="m" radius="0.2" speed="0.5" path="0 1.5; 0 -4" loop="false"/></movers>')
    result = run(scenario.loads(text)).metrics
    assert result["mover_collisions"] == 0
    assert result["n_reached"] == 1


def test_mover_follows_its_path_at_constant_speed():
    from mjnav.movers import MoverSpec, MoverTrack

    track = MoverTrack(MoverSpec("m", 0.2, 0.5, ((0, 0), (2, 0), (2, 1)), loop=True))
    assert track.state(1.0)[0] == pytest.approx([0.5, 0])
    assert track.state(5.0)[0] == pytest.approx([2, 0.5]) and track.state(5.0)[1] == pytest.approx([0, 0.5])
    period = track.total / 0.5
    assert track.state(period + 1.0)[0] == pytest.approx([0.5, 0])  # loops


def test_the_ideal_world_reports_overlaps_as_contacts():
    from mjnav.worlds import UnicycleWorld

    scn = scenario.loads(scenario_xml('<robot name="a" pos="-0.35 0" goal="-0.35 1"/>'
                                      '<robot name="b" pos="0.25 0" goal="0.25 1"/>', world=WALL))
    world = UnicycleWorld(compose.compile_scene(scn))
    contacts = world.contacts()
    assert contacts.robots.tolist() == [] and contacts.obstacles.tolist() == []
    world._pose[1, 0] = -0.1  # b now inside the wall, still 0.25 m from a
    contacts = world.contacts()
    assert [0, 1] not in contacts.robots.tolist()
    assert len(contacts.obstacles) == 1 and contacts.obstacles[0][0] == 1
    world._pose[1, 0] = -0.2  # 0.15 m from a: bodies of 0.1 m overlap
    assert world.contacts().robots.tolist() == [[0, 1]]
