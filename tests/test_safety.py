"""The safety guarantee, tested: default settings, scenes nobody tuned.

In the ideal unicycle world no two robots get closer than r (README, "Safety", proven); in MuJoCo
(measured) no robot touches another and no pair comes closer than r - 1 cm.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjnav import scenario, stress
from tests.conftest import run

SAFETY_RADIUS = 0.3


def _apart(q: tuple[float, float], others: list[tuple[float, float]]) -> bool:
    return all(np.hypot(q[0] - o[0], q[1] - o[1]) > SAFETY_RADIUS + 0.02 for o in others)


@st.composite
def crowds(draw: st.DrawFn) -> str:
    """2-6 robots in a 3 x 3 m square: random starts, goals either random or swapped through the middle.

    Swaps (each goal near the antipode of the start) make the head-on meetings that break naive
    avoidance; every pair of starts and of goals is more than r apart.
    """
    count = draw(st.integers(2, 6))
    swap = draw(st.booleans())
    coordinate = st.floats(-1.5, 1.5, allow_nan=False)
    jitter = st.floats(-0.1, 0.1, allow_nan=False)
    starts: list[tuple[float, float]] = []
    goals: list[tuple[float, float]] = []
    for _ in range(count):
        starts.append(draw(st.tuples(coordinate, coordinate).filter(lambda q: _apart(q, starts))))
        if swap:
            goal = (-starts[-1][0] + draw(jitter), -starts[-1][1] + draw(jitter))
            if not _apart(goal, goals):
                goal = draw(st.tuples(coordinate, coordinate).filter(lambda q: _apart(q, goals)))
        else:
            goal = draw(st.tuples(coordinate, coordinate).filter(lambda q: _apart(q, goals)))
        goals.append(goal)
    points = [starts, goals]
    robots = "".join(f'<robot name="r{k}" pos="{s[0]:.4f} {s[1]:.4f}" goal="{g[0]:.4f} {g[1]:.4f}"/>'
                     for k, (s, g) in enumerate(zip(points[0], points[1], strict=True)))
    return f'<scenario duration="12"><robots>{robots}</robots></scenario>'


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(crowds())
def test_no_two_ideal_robots_ever_closer_than_r(text):
    result = run(scenario.loads(text), world="unicycle")
    closest = result.metrics["min_separation"]  # None: no pair ever came within the tracked range
    assert closest is None or closest >= SAFETY_RADIUS - 1e-6, result.metrics
    assert result.metrics["collisions"] == 0 and result.metrics["safety_violations"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("family", [name for name, f in stress.FAMILIES.items() if f.quick])
@pytest.mark.parametrize("noise", [False, True], ids=["exact", "noisy"])
def test_quick_stress_families_are_safe_in_mujoco(family, noise):
    row = stress.execute(stress.Run(family, 0, noise, "mujoco"))
    assert row["collisions"] == 0, row
    assert row["obstacle_collisions"] == 0, row
    # no pair below r - 1 cm in any run of the full suite (README, "The stress suite": 4.4 mm inside r at worst)
    assert row["safety_violations"] == 0, row
    assert row["n_reached"] == row["n_robots"], row


def test_a_pair_starting_close_keeps_its_centres_apart():
    """Found by the property test above on an earlier controller: centres 0.364 m apart (r = 0.3), which
    closed to 0.2895 m in the ideal world."""
    text = ('<scenario duration="12"><robots>'
            '<robot name="r0" pos="0.1875 0" goal="0 0"/><robot name="r1" pos="0 1" goal="0 1"/>'
            '<robot name="r2" pos="0 0.3125" goal="1 0"/></robots></scenario>')
    result = run(scenario.loads(text), world="unicycle")
    assert result.metrics["min_separation"] >= SAFETY_RADIUS - 1e-6
    assert result.metrics["n_reached"] == 3


@pytest.mark.parametrize("family", sorted(stress.FAMILIES))
def test_every_stress_family_builds_a_valid_scenario_on_default_settings(family):
    for noise in (False, True):
        scn = stress.scenario_of(stress.Run(family, 3, noise, "unicycle"))
        assert {r.controller.type for r in scn.robots} == {"ma-clf-qp"}
        assert all(r.sensor.radius >= 1.5 for r in scn.robots)


def test_the_stress_summary_keeps_controllers_apart():
    row = {"family": "f", "seed": 0, "noise": False, "world": "unicycle", "n_robots": 2, "n_reached": 2,
           "collisions": 0, "obstacle_collisions": 0, "mover_collisions_blamed": 0, "safety_violations": 0,
           "makespan": 5.0, "mean_time_to_goal": 4.0, "mean_wait_s": 0.0, "infeasible_steps": 0,
           "deepest_violation": 0.1}
    summary = stress.summarise([{**row, "controller": "a"}, {**row, "controller": "b", "n_reached": 1}])
    assert [(s["controller"], s["success"]) for s in summary] == [("a", 1.0), ("b", 0.5)]
