"""Who senses whom: the k-d tree range query against brute force; the separation probe's compiled distances."""

import numpy as np
import pytest

from mjnav import jit
from mjnav.probes import closest_squared
from mjnav.sensors.base import in_range


def brute_force(positions, radii, agents, own):
    gap = np.linalg.norm(positions[:, None] - agents[None], axis=2)
    near = gap <= radii[:, None]
    near[np.arange(len(own)), own] = False
    return near


@pytest.mark.parametrize("case", ["all robots", "with movers", "some robots"])
def test_the_range_query_finds_exactly_the_agents_within_each_radius(case):
    rng = np.random.default_rng(5)
    robots = rng.uniform(0, 6, (80, 2))
    agents = np.vstack([robots, rng.uniform(0, 6, (10, 2))]) if case == "with movers" else robots
    own = np.arange(0, 80, 3) if case == "some robots" else np.arange(80)
    radii = rng.uniform(0.5, 1.5, len(own))
    sensed = in_range(robots[own], radii, agents, own)
    assert np.array_equal(sensed.toarray(), brute_force(robots[own], radii, agents, own))
    assert sensed.has_sorted_indices and np.all(np.diff(sensed.indices[sensed.indptr[0]:sensed.indptr[1]]) > 0)


@pytest.mark.skipif(not jit.AVAILABLE, reason="the compiled loop needs numba")
def test_the_compiled_pair_distances_keep_the_smallest_squared_gap():
    rng = np.random.default_rng(2)
    positions, pairs = rng.uniform(0, 3, (50, 2)), rng.integers(0, 50, (200, 2))
    d2 = rng.uniform(0, 2, 200)
    expected = np.minimum(d2, np.sum((positions[pairs[:, 0]] - positions[pairs[:, 1]]) ** 2, axis=1))
    closest_squared(positions, pairs[:, 0].copy(), pairs[:, 1].copy(), d2)
    np.testing.assert_allclose(d2, expected, rtol=1e-15)


def test_a_pair_of_robots_keeps_the_larger_of_their_safety_radii():
    """One barrier per pair: with r = 0.3 and 0.35 both robots keep 0.35 from each other (each
    keeping its own r gave them slacks of opposite sign, and a big robot froze beside a small one)."""
    from mjnav import scenario
    from mjnav.sensing import Sensing

    s = scenario.loads('<scenario><robots><robot name="a" pos="0 0" goal="1 0"/>'
                       '<robot name="b" pos="0.5 0" goal="-1 0" safety_radius="0.35"/></robots>'
                       '<movers><mover name="m" radius="0.2" speed="0.3" path="0 2; 1 2"/></movers></scenario>')
    sensing = Sensing(s)
    np.testing.assert_allclose(sensing.clearance(np.array([0, 1]), np.array([1, 0])), [0.35, 0.35])
    # a mover (id 2): body radius + obstacle margin + its radius, whatever the robots' r
    reach = s.robots[0].body.body_radius + s.robots[0].controller.obstacle_margin + 0.2
    np.testing.assert_allclose(sensing.clearance(np.array([0, 1]), np.array([2, 2])), [reach, reach])
