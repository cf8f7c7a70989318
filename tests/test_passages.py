"""Keep-right lanes, shortcuts that respect them, and one direction at a time through a narrow passage."""

import numpy as np
import pytest

from mjnav import passages, routes, scenario
from tests.conftest import run, scenario_xml
from tests.test_obstacles import footprints

# a wall along x = 0 with a door 0.7 m wide round y = 0 (the shipped doorway's)
DOOR = ('<geom type="box" size="0.1 2.825 0.25" pos="0 -3.175 0.25"/>'
        '<geom type="box" size="0.1 2.825 0.25" pos="0 3.175 0.25"/>')
CLEARANCE = 0.2  # body 0.1 + obstacle margin 0.05 + route margin 0.05
RHO = passages.passing_rho(CLEARANCE, 0.3, 0.05)


def door_route(start, goal) -> routes.Route:
    return routes.Route(footprints(DOOR), np.array(start, float), np.array(goal, float), CLEARANCE, 0.05, 2.0)


def crossing_height(r: routes.Route, start) -> float:
    """Mean y of the route's cells inside the door."""
    points = r.grid.centre(np.array(r.path(r.grid.nearest_free(np.array(start, float)), 20.0)))
    return float(points[np.abs(points[:, 0]) <= 0.1, 1].mean())


@pytest.mark.parametrize("y", [-1.5, 0.3, 1.5])
def test_each_direction_keeps_to_its_right_hand_half_of_the_door(y):
    eastbound = crossing_height(door_route((-3, y), (3.5, y)), (-3, y))
    westbound = crossing_height(door_route((3.5, y), (-3, y)), (3.5, y))
    assert eastbound < -0.05 and westbound > 0.05  # heading +x the right is -y, heading -x it is +y


def test_a_shortcut_does_not_cut_across_the_oncoming_lane():
    r = door_route((3.5, -0.3), (-3, -0.3))  # westbound: its lane is the door's north half
    target = r.target(np.array([1.0, -0.3]))  # pushed south of its lane, before the mouth
    assert target[1] > 0.0 and target[0] > -0.5  # it first crosses to its own half
    # in the open, beyond the wall's end: the goal itself
    assert np.all(door_route((-3, 8), (3, 8)).target(np.array([-3.0, 8.0])) == (3, 8))


def test_the_carrot_is_never_so_near_that_the_clf_would_stop():
    r = door_route((-3, -0.3), (3.5, -0.3))
    for position in ([-0.33, -0.35], [-0.34, -0.21], [-0.3, 0.1], [0.03, -0.16]):
        target = r.target(np.array(position))
        assert np.linalg.norm(target - position) >= routes.MIN_CARROT - 1e-9


def test_the_door_is_narrow_and_open_ground_and_a_wide_corridor_are_not():
    r = door_route((-3, 0), (3.5, 0))
    narrow = passages.narrow_stretches(r.grid, RHO)[0] > 0
    rows, cols = np.nonzero(narrow)
    points = r.grid.centre(rows * r.grid.shape[1] + cols)
    assert len(points) and np.all(np.abs(points[:, 0]) <= 0.15) and np.all(np.abs(points[:, 1]) <= 0.2)
    corridor = ('<geom type="box" size="3 0.1 0.25" pos="0 0.7 0.25"/>'
                '<geom type="box" size="3 0.1 0.25" pos="0 -0.7 0.25"/>')  # 1.2 m between the walls
    wide = routes.Route(footprints(corridor), np.array([-2.0, 0]), np.array([2.0, 0]), CLEARANCE, 0.05, 2.0)
    assert not passages.narrow_stretches(wide.grid, RHO)[0].any()


def passage(at=(-0.6, -0.15)):
    r = door_route((-3, -0.3), (3.5, -0.3))
    found = passages.passage_ahead(r, np.array(at), RHO)
    assert found is not None and not found.inside and found.direction[0] > 0.9
    return found


@pytest.mark.parametrize("other,velocity,in_narrow,yields", [
    ((0.05, 0.1), (-0.3, 0.0), True, True),  # coming through the door at it
    ((0.05, 0.1), (0.3, 0.0), True, False),  # going through ahead of it, the same way
    ((0.4, 0.6), (0.0, 0.0), False, False),  # waiting on the far side, farther from the middle
    ((0.3, 0.2), (-0.2, 0.0), False, True),  # on the far side and nearer the middle
    ((0.3, 0.2), (0.3, 0.0), False, False),  # on the far side, moving away
    ((-1.2, 1.0), (0.0, 0.0), False, False),  # on its own side
])
def test_who_yields_at_a_door(other, velocity, in_narrow, yields):
    ours = passage()
    got = passages.must_yield(ours, np.array([-0.6, -0.15]), np.array([other]), np.array([velocity]),
                              np.array([in_narrow]))
    assert got == yields


def test_a_robot_inside_never_yields_and_a_tie_is_broken_the_same_way_by_both():
    r = door_route((-3, -0.3), (3.5, -0.3))
    inside = passages.passage_ahead(r, np.array([0.0, -0.1]), RHO)
    assert inside is not None and inside.inside
    assert not passages.must_yield(inside, np.array([0.0, -0.1]), np.array([[0.3, 0.1]]), np.zeros((1, 2)),
                                   np.array([False]))
    west = door_route((3.5, 0.3), (-3, 0.3))
    a, b = np.array([-0.5, -0.1]), np.array([0.5, 0.1])  # the same distance from the middle
    pa, pb = passages.passage_ahead(r, a, RHO), passages.passage_ahead(west, b, RHO)
    assert pa is not None and pb is not None
    ya = passages.must_yield(pa, a, b[None], np.zeros((1, 2)), np.array([False]))
    yb = passages.must_yield(pb, b, a[None], np.zeros((1, 2)), np.array([False]))
    assert ya != yb


def test_the_waiting_point_is_beside_the_mouth_on_the_right_and_clear_of_the_exit():
    r = door_route((-3, -0.3), (3.5, -0.3))
    wait = passages.waiting_point(r, passage(), RHO)
    assert wait[0] < -0.1 and wait[1] < -0.6  # west of the wall, south of the door
    assert r.grid.free[r.grid.cell(wait)]


@pytest.mark.parametrize("solver", ["exact", "osqp"])
def test_two_pairs_pass_a_door_both_ways(solver):
    robots = ''.join(f'<robot name="{n}" pos="{x} {y}" yaw="{yaw}" goal="{-x} {y}"/>' for n, x, y, yaw in (
        ("e0", -2.0, -0.4, 0.0), ("e1", -2.0, 0.4, 0.0), ("w0", 2.0, -0.4, np.pi), ("w1", 2.0, 0.4, np.pi)))
    scn = scenario.loads(scenario_xml(robots, world=DOOR, controller=f'safety_radius="0.3" solver="{solver}"',
                                      head='duration="40"'))
    result = run(scn, world="unicycle")
    m = result.metrics
    assert m["n_reached"] == 4 and m["collisions"] == 0 and m["obstacle_collisions"] == 0
    y = result.recording.pose[:, :, 1]
    assert np.abs(y).max() < 2.0  # all four through the door, none round the wall
