"""ma-clf-qp-next (issue 21, in progress): its guarantee, tested in the ideal world.

The filter's claim (`mjnav.controllers.ma_clf_qp_next.filter`): in the ideal unicycle world, with
the sensing assumptions met, braking always satisfies every row, so no step is infeasible and no
pair gets closer than r, for any mix of robot bodies and control rates.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjnav import scenario
from mjnav.controllers import controller_params
from mjnav.controllers.ma_clf_qp_next import filter as safety
from mjnav.controllers.ma_clf_qp_next.settings import Settings, stopping_radius
from tests.conftest import run

SAFETY_RADIUS = 0.3


def _apart(q: tuple[float, float], others: list[tuple[float, float]]) -> bool:
    return all(np.hypot(q[0] - o[0], q[1] - o[1]) > SAFETY_RADIUS + 0.02 for o in others)


@st.composite
def fleets(draw: st.DrawFn) -> str:
    """2-8 robots of different speeds, accelerations and sizes in a 3.5 x 3.5 m square at 10-50 Hz;
    goals random or near the antipode of the start (head-on meetings)."""
    count = draw(st.integers(2, 8))
    rate = draw(st.sampled_from([10, 20, 50]))
    swap = draw(st.booleans())
    coordinate = st.floats(-1.75, 1.75, allow_nan=False)
    starts: list[tuple[float, float]] = []
    goals: list[tuple[float, float]] = []
    robots = []
    for k in range(count):
        start = draw(st.tuples(coordinate, coordinate).filter(lambda q: _apart(q, starts)))
        starts.append(start)
        goal = (-start[0], -start[1]) if swap and _apart((-start[0], -start[1]), goals) else draw(
            st.tuples(coordinate, coordinate).filter(lambda q: _apart(q, goals)))
        goals.append(goal)
        speed = draw(st.floats(8.0, 30.0))  # rad/s at the wheel
        accel = draw(st.floats(1.0, 4.0))  # m/s^2
        body = draw(st.floats(0.1, 0.15))
        robots.append(f'<robot name="r{k}" pos="{start[0]:.4f} {start[1]:.4f}" goal="{goal[0]:.4f} {goal[1]:.4f}" '
                      f'max_wheel_speed="{speed:.3f}" max_acceleration="{accel:.3f}" body_radius="{body:.3f}"/>')
    return (f'<scenario duration="10"><controller type="ma-clf-qp-next" rate="{rate}" '
            f'safety_radius="{SAFETY_RADIUS}"/><robots>{"".join(robots)}</robots></scenario>')


@settings(max_examples=30, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(fleets())
def test_ideal_robots_never_closer_than_r_and_no_step_infeasible(text):
    metrics = run(scenario.loads(text), world="unicycle").metrics
    closest = metrics["min_separation"]
    assert closest is None or closest >= SAFETY_RADIUS - 1e-6, metrics
    assert metrics["infeasible_steps"] == 0, metrics


def test_braking_discs_nest_with_room_for_the_linearisation():
    """b(v - a dt) + (v - a dt) dt = b(v) - a dt^2 / 2: the room `filter.rows` charges its bounds to."""
    a, dt = 3.0, 0.02
    v = np.linspace(a * dt, 1.0, 50)
    braked = stopping_radius(v - a * dt, a) + (v - a * dt) * dt
    np.testing.assert_allclose(braked, stopping_radius(v, a) - a * dt**2 / 2, atol=1e-15)


def test_the_rows_never_charge_turning():
    """Turning in place is free: a robot whose braking disc touches a wall or a robot can still turn."""
    robot = scenario.loads(CIRCLE.format(count=2, radius=1.0)).robots[0]
    config = dict(robot.controller.params, safety_radius=0.3, obstacle_margin=0.05)
    s = Settings.of([robot.body], [config], 0.02)
    still = np.zeros((1, 2))
    m = safety.Motion(position=still, rho=np.zeros(1), lo=np.full((1, 2), -1.0), hi=np.full((1, 2), 1.0),
                      brake=still, omega_b=np.zeros(1), mean_heading=np.array([[1.0, 0.0]]),
                      v_lo=np.array([-0.03]), v_hi=np.array([0.03]), arc=np.array([1e-4]))
    G, H = safety.rows(s, m, np.array([[[-1.0, 0.0]]]), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)),
                       np.ones((1, 1), dtype=bool))
    assert np.all(G[..., 1] == 0) and np.all(H == 0)


CIRCLE = ('<scenario duration="40"><controller type="ma-clf-qp-next"/><robots>'
          '<circle count="{count}" radius="{radius}" prefix="c"/></robots></scenario>')


@pytest.mark.slow
@pytest.mark.parametrize(("count", "radius"), [(2, 1.0), (15, 3.0)])
def test_antipodal_circles_arrive_in_the_ideal_world(count, radius):
    metrics = run(scenario.loads(CIRCLE.format(count=count, radius=radius)), world="unicycle").metrics
    assert metrics["success_rate"] == 1.0 and metrics["infeasible_steps"] == 0, metrics
    assert metrics["safety_violations"] == 0, metrics


def test_at_most_twelve_declared_parameters():
    assert len(controller_params("ma-clf-qp-next")) <= 12


def test_a_thin_feasible_slab_is_solved_not_braked():
    """Found by the property test: a spinning robot whose rows leave u1 in [-7.5e-6, 3.2e-3] with
    coefficients of 1e-7; both solvers missed it until the rows were scaled to unit norm."""
    robots = (('r0', '0.4 0', '-0.4 0', 8.0, 3.897, 0.142), ('r1', '0 0.9119', '0 -0.9119', 8.0, 1.156, 0.125),
              ('r2', '0 0', '0 0', 20.0, 2.215, 0.106), ('r3', '0 1.5', '0 -1.5', 8.0, 2.0, 0.125))
    text = ('<scenario duration="1"><controller type="ma-clf-qp-next" rate="50" safety_radius="0.3"/><robots>'
            + "".join(f'<robot name="{n}" pos="{p}" goal="{g}" max_wheel_speed="{w}" max_acceleration="{a}" '
                      f'body_radius="{b}"/>' for n, p, g, w, a, b in robots) + "</robots></scenario>")
    assert run(scenario.loads(text), world="unicycle").metrics["infeasible_steps"] == 0
