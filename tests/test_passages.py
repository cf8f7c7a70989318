"""Keep-right lanes, shortcuts that respect them, and the narrow stretches of a route."""

import numpy as np
import pytest

from mjnav import constants, passages, routes, scenario
from mjnav.controllers.ma_clf_qp.settings import Settings
from tests.test_obstacles import footprints

# a wall along x = 0 with a door 0.7 m wide round y = 0 (the shipped doorway's)
DOOR = ('<geom type="box" size="0.1 2.825 0.25" pos="0 -3.175 0.25"/>'
        '<geom type="box" size="0.1 2.825 0.25" pos="0 3.175 0.25"/>')
_SWAP = scenario.load(constants.SCENES_DIR / "swap_2.xml")
_DEFAULT = Settings.of([r.body for r in _SWAP.robots], [r.controller.settings() for r in _SWAP.robots],
                       _SWAP.control_period)
CLEARANCE = float(_DEFAULT.clearance[0] + _DEFAULT.body_radius[0] / 2)  # the route's (`aim.route`): 0.2 m
RHO = float(_DEFAULT.passage_rho[0])  # clearance + r / 2 + the braking disc at top speed: 0.379 m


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
    found = passages.passage_ahead(r, np.array(at), RHO, 2.5)
    assert found is not None and not found.inside and found.direction[0] > 0.9
    return found


def test_a_robot_finds_the_door_ahead_and_who_stands_in_it():
    ours = passage()
    inside = passages.in_stretch(door_route((-3, -0.3), (3.5, -0.3)).grid, RHO, ours,
                                 np.array([[0.0, 0.05], [0.6, 0.1], [-1.2, 1.0]]))
    assert inside.tolist() == [True, False, False]
    at_the_door = passages.passage_ahead(door_route((-3, -0.3), (3.5, -0.3)), np.array([0.0, -0.1]), RHO, 2.5)
    assert at_the_door is not None and at_the_door.inside
    assert passages.passage_ahead(door_route((-3, 8), (3, 8)), np.array([-3.0, 8.0]), RHO, 2.5) is None
