"""Routes on the static map: the cost-to-go field, its carrot, and robots that follow it."""

import numpy as np
import pytest

from mjnav import routes, scenario
from tests.conftest import run, scenario_xml
from tests.test_obstacles import footprints

WALL = '<geom name="wall" type="box" size="0.1 2 0.25" pos="0 0 0.25"/>'  # 4 m long, x = -0.1 .. 0.1
U_TRAP = ('<geom type="box" size="0.1 1.2 0.25" pos="1 0 0.25"/>'
          '<geom type="box" size="1 0.1 0.25" pos="0 1.1 0.25"/>'
          '<geom type="box" size="1 0.1 0.25" pos="0 -1.1 0.25"/>')


def route(world: str, start, goal, clearance=0.2) -> routes.Route:
    return routes.Route(footprints(world), np.array(start, float), np.array(goal, float), clearance, 0.05, 2.0)


def follow(r: routes.Route, start, step=0.05, limit=2000) -> np.ndarray:
    """Move a point towards the carrot in short steps; the path it takes."""
    p, path = np.array(start, float), []
    for _ in range(limit):
        path.append(p.copy())
        target = r.target(p)
        gap = np.linalg.norm(target - p)
        if gap < step:
            break
        p = p + step * (target - p) / gap
    return np.array(path)


def test_obstacle_distance_field_matches_the_closest_points():
    obs = footprints(WALL + '<geom type="cylinder" size="0.3 0.2" pos="2 1 0.2"/>')
    points = np.random.default_rng(0).uniform(-3, 3, (300, 2))
    expected = [obs.closest(p)[1].min() for p in points]
    assert obs.distance(points) == pytest.approx(expected, abs=1e-12)


def test_the_carrot_goes_round_a_wall_and_the_goal_is_aimed_at_once_in_sight():
    r = route(WALL, (-1, 0), (1, 0))
    first = r.target(np.array([-1.0, 0.0]))
    assert abs(first[1]) > 0.5  # not through the wall
    path = follow(r, (-1, 0))
    assert np.linalg.norm(path[-1] - (1, 0)) < 0.05
    clear = footprints(WALL).distance(path)
    assert clear.min() >= 0.2 - 0.05  # the route keeps the clearance (up to a cell)
    assert np.all(r.target(np.array([0.5, 0.0])) == (1, 0))  # in straight sight: the goal itself


def test_cost_to_go_falls_along_the_route_even_where_the_distance_to_the_goal_grows():
    r = route(U_TRAP, (0.3, 0), (3, 0))  # inside the U, the goal beyond its closed end
    path = follow(r, (0.3, 0))
    assert np.linalg.norm(path[-1] - (3, 0)) < 0.05
    costs = np.array([r.cost_to_go(p) for p in path[::5]])
    assert np.all(np.diff(costs) <= 0.05)  # falls, up to a cell where the straight carrot line cuts a corner
    assert costs[-1] < costs[0] - 3.0
    assert np.max(np.linalg.norm(path - (3, 0), axis=1)) > 3.5  # it had to back out first


def test_an_unreachable_goal_falls_back_to_the_goal_itself():
    box = ('<geom type="box" size="1 0.1 0.25" pos="0 1 0.25"/><geom type="box" size="1 0.1 0.25" pos="0 -1 0.25"/>'
           '<geom type="box" size="0.1 1 0.25" pos="1 0 0.25"/><geom type="box" size="0.1 1 0.25" pos="-1 0 0.25"/>')
    r = route(box, (3, 0), (0, 0))
    assert not r.reachable(np.array([3.0, 0.0]))
    assert np.all(r.target(np.array([3.0, 0.0])) == (0, 0))


def test_robots_on_one_map_share_its_grid_and_other_maps_do_not():
    a, b = route(WALL, (-1, 0), (1, 0)), route(WALL, (-1, 1), (1, -1.5))
    assert a.grid is b.grid
    assert route(U_TRAP, (0.3, 0), (3, 0)).grid is not a.grid
    assert route(WALL, (-1, 0), (1, 0), clearance=0.3).grid is not a.grid


def test_from_off_the_grid_the_cost_still_falls_towards_it():
    r = route(WALL, (-1, 0), (1, 0))
    outside = r.grid.origin - 2.0  # beyond the padded bounds
    assert r.grid.cell(outside) is None
    costs = [r.cost_to_go(outside + t) for t in (0.0, 0.5, 1.0)]
    assert np.all(np.isfinite(costs)) and costs[0] > costs[1] > costs[2]


def test_a_grid_too_fine_for_the_map_is_refused_with_the_way_out():
    with pytest.raises(ValueError, match="coarser route_resolution"):
        routes.Route(footprints(WALL), np.array([-1.0, 0.0]), np.array([1.0, 0.0]), 0.2, 0.0005, 2.0)


@pytest.mark.slow
@pytest.mark.parametrize("route_kind,arrive", [("grid", True), ("none", False)])
def test_a_robot_behind_a_long_wall_arrives_only_with_a_route(route_kind, arrive):
    scn = scenario.loads(scenario_xml('<robot name="a" pos="-1 0" yaw="0" goal="1 0"/>', world=WALL,
                                      controller=f'route="{route_kind}"', head='duration="25"'))
    m = run(scn, world="unicycle").metrics
    assert (m["n_reached"] == 1) == arrive
    assert m["obstacle_collisions"] == 0
