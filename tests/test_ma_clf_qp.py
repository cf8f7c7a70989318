"""The MA-CLF-QP maths, checked against independent computations."""

import numpy as np
import pytest

from mjnav import kinematics, scenario
from mjnav.controllers import ma_clf_qp as M
from mjnav.controllers import make_controller
from mjnav.controllers.base import RELAXED, SOLVED, Observation
from mjnav.task import NavigationTask
from tests.conftest import scenario_xml

PERIOD = 0.02


def robot_spec(controller: str = ""):
    scn = scenario.loads(scenario_xml('<robot name="a" pos="0 0" goal="1 0"/>', controller=controller))
    return scn.robots[0]


def controller(extra: str = ""):
    spec = robot_spec(extra)
    ctrl = make_controller(spec.body, spec.controller.settings(), PERIOD)
    ctrl.first_step = False  # tests look at steps with the avoidance rows in place
    return ctrl


def observation(pose, goal, positions=(), velocities=None, velocity=(0.0, 0.0)) -> Observation:
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    velocities = np.zeros_like(positions) if velocities is None else np.asarray(velocities, float).reshape(-1, 2)
    return Observation(0.0, np.asarray(pose, float), np.asarray(velocity, float), np.asarray(goal, float),
                       np.arange(len(positions)), positions, velocities)


def u_of(decision, ctrl) -> np.ndarray:
    R, L = ctrl.geo.wheel_radius, ctrl.geo.track_width
    return np.array([2 * decision.v / R, L * decision.omega / R])


def test_clf_gradient_matches_finite_differences():
    rng = np.random.default_rng(0)
    for _ in range(20):
        point, goal = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)
        axes = tuple(rng.uniform(0.05, 0.5, 2))
        _, grad = M.clf(point, goal, axes)
        eps = 1e-6
        fd = [(M.clf(point + e, goal, axes)[0] - M.clf(point - e, goal, axes)[0]) / (2 * eps)
              for e in np.eye(2) * eps]
        np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6)


def test_clf_is_the_ellipse():
    h, _ = M.clf(np.array([1.3, 2.0]), np.array([1.0, 2.0]), (0.3, 0.1))
    assert h == pytest.approx(0.0)  # on the boundary along the a axis
    assert M.clf(np.array([1.0, 2.05]), np.array([1.0, 2.0]), (0.3, 0.1))[0] < 0


def test_lie_derivative_matches_motion_of_the_lookahead_point():
    """L_g h . u is dh/dt when the robot moves with input u (the lookahead point rotates too)."""
    spec = robot_spec()
    ctrl = make_controller(spec.body, spec.controller.settings(), PERIOD)
    cfg, geo = ctrl.config, ctrl.geo
    axes = M.clf_axes(spec.goal.axes, cfg["lookahead"])
    rng = np.random.default_rng(1)
    for _ in range(20):
        pose = np.array([*rng.uniform(-1, 1, 2), rng.uniform(-3, 3)])
        goal, u = rng.uniform(-1, 1, 2), rng.uniform(-20, 20, 2)
        lg_h, _, h0 = M.clf_row(pose, goal, axes, cfg, geo)
        v, omega = kinematics.paper_inputs_to_unicycle(u[0], u[1], geo.wheel_radius, geo.track_width)
        dt = 1e-6
        moved = kinematics.integrate_arc(pose, v, omega, dt)
        h1 = M.clf(kinematics.lookahead_point(moved, cfg["lookahead"]), goal, axes)[0]
        assert (h1 - h0) / dt == pytest.approx(lg_h @ u, rel=1e-4, abs=1e-3)


def test_linearised_distance_is_first_order_accurate_and_never_above_the_true_distance():
    rng = np.random.default_rng(2)
    for _ in range(20):
        p0, jac = rng.normal(size=2), rng.normal(size=(2, 2)) * 0.05
        others, u_lin = rng.normal(size=(3, 2)), rng.normal(size=2)
        dist, grad = M.linearise(p0, jac, others, u_lin)
        def true(u, p0=p0, jac=jac, others=others):
            return np.linalg.norm(p0 + jac @ u - others, axis=1)

        np.testing.assert_allclose(dist, true(u_lin))
        direction = rng.normal(size=2)
        errors = []
        for step in (1e-1, 1e-2, 1e-3):
            u = u_lin + step * direction
            lin = dist + grad @ (u - u_lin)
            assert np.all(lin <= true(u) + 1e-12)  # a supporting plane of a convex function
            errors.append(np.max(np.abs(true(u) - lin)))
        assert errors[2] < 1e-3 * errors[0] + 1e-12  # error shrinks like step^2


def test_avoidance_rows_are_the_linearised_constraint():
    rng = np.random.default_rng(3)
    p0, jac = rng.normal(size=2), rng.normal(size=(2, 2)) * 0.05
    others, u_lin = rng.normal(size=(4, 2)), rng.normal(size=2)
    bound = np.full(4, 0.4)
    coef, rhs = M.avoidance_rows(p0, jac, others, u_lin, bound)
    dist, grad = M.linearise(p0, jac, others, u_lin)
    for u in rng.normal(size=(200, 2)) * 5:
        assert np.array_equal(coef @ u >= rhs, dist + grad @ (u - u_lin) >= bound)


def avoidance_targets(ctrl, obs, p0, r_eff):
    """Neighbours propagated one period, and the bound of (5c) with the horizon's margin rate."""
    horizon = ctrl.config["horizon"] or ctrl.period
    others = obs.neighbor_positions + ctrl.period * obs.neighbor_velocities
    margin = np.maximum(np.linalg.norm(p0 - obs.neighbor_positions, axis=1) - r_eff, 0.0)
    return others, r_eff + (1 - ctrl.period / horizon) * margin


def brute_force(ctrl, obs, u_lin, n=601):
    """Minimise the controller's objective over a fine grid of wheel speeds, independently of OSQP."""
    cfg, geo = ctrl.config, ctrl.geo
    w = geo.max_wheel_speed
    w_r, w_l = np.meshgrid(np.linspace(-w, w, n), np.linspace(-w, w, n))
    u = np.stack([w_r + w_l, w_r - w_l], axis=-1).reshape(-1, 2)
    p0, jac, r_eff = M.propagation(obs, cfg, geo, ctrl.period)
    axes = M.clf_axes(obs.goal_axes, cfg["lookahead"])
    lg_h, clf_rhs, _ = M.clf_row(obs.pose, M.detour_goal(obs, cfg, r_eff), axes, cfg, geo)
    scale = np.linalg.norm(lg_h)
    slack = np.maximum(0.0, (u @ lg_h - clf_rhs) / scale)
    cost = np.sum(u**2, axis=1) + cfg["slack_weight"] * slack
    others, bound = avoidance_targets(ctrl, obs, p0, r_eff)
    if len(others):
        dist, grad = M.linearise(p0, jac, others, u_lin)
        lin = dist[None, :] + (u - u_lin) @ grad.T
        cost = np.where(np.all(lin >= bound - 1e-9, axis=1), cost, np.inf)
    best = np.argmin(cost)
    return u[best], cost[best], (u, cost)


def objective(ctrl, obs, u):
    cfg, geo = ctrl.config, ctrl.geo
    _, _, r_eff = M.propagation(obs, cfg, geo, ctrl.period)
    axes = M.clf_axes(obs.goal_axes, cfg["lookahead"])
    lg_h, clf_rhs, _ = M.clf_row(obs.pose, M.detour_goal(obs, cfg, r_eff), axes, cfg, geo)
    slack = max(0.0, (u @ lg_h - clf_rhs) / np.linalg.norm(lg_h))
    return float(u @ u + cfg["slack_weight"] * slack)


@pytest.mark.parametrize("seed", range(12))
def test_qp_solution_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    ctrl = controller('horizon="0.4"')
    pose = np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
    goal = rng.uniform(-0.6, 0.6, 2) if seed % 3 == 0 else rng.uniform(-4, 4, 2)  # near and far goals
    k = seed % 4
    angles = rng.uniform(-np.pi, np.pi, k)
    dists = rng.uniform(0.55, 1.2, k)
    positions = np.column_stack([dists * np.cos(angles), dists * np.sin(angles)])
    obs = observation(pose, goal, positions, rng.normal(0, 0.2, (k, 2)))
    decision = ctrl.decide(obs)
    if decision.status != SOLVED:
        pytest.skip("grid check applies to feasible problems")
    u_qp = u_of(decision, ctrl)
    u_grid, best, _ = brute_force(ctrl, obs, np.zeros(2))
    f_qp = objective(ctrl, obs, u_qp)
    spacing = 2 * ctrl.geo.max_wheel_speed / 600
    # the QP is at least as good as every grid point, and no worse than a grid cell allows
    assert f_qp <= best + 1e-6
    assert f_qp >= best - (2 * np.linalg.norm(u_grid) + ctrl.config["slack_weight"]) * 2 * spacing
    w_r, w_l = (u_qp[0] + u_qp[1]) / 2, (u_qp[0] - u_qp[1]) / 2
    assert max(abs(w_r), abs(w_l)) <= ctrl.geo.max_wheel_speed + 1e-9


def test_goal_straight_ahead_drives_straight_at_full_speed():
    ctrl = controller()
    decision = ctrl.decide(observation([0, 0, 0], [5, 0]))
    assert decision.status == SOLVED
    assert decision.v == pytest.approx(ctrl.geo.max_wheel_speed * ctrl.geo.wheel_radius, rel=1e-5)
    assert decision.omega == pytest.approx(0.0, abs=1e-6)


def test_inside_goal_set_the_robot_stays_put():
    ctrl = controller()
    goal = kinematics.lookahead_point(np.array([1.0, 1.0, 0.3]), ctrl.config["lookahead"])
    decision = ctrl.decide(observation([1.0, 1.0, 0.3], goal))
    assert abs(decision.v) < 1e-6 and abs(decision.omega) < 1e-6
    obs = observation([1.0, 1.0, 0.3], goal)
    assert ctrl.at_goal(obs)
    assert NavigationTask(scenario.loads(scenario_xml('<robot name="a" pos="1 1" goal="1.05 1.03"/>'))).reached(
        np.array([[1.0, 1.0, 0.3]]))[0]  # the task agrees: the centre is inside the goal set


def test_first_step_solves_without_avoidance_rows():
    spec = robot_spec('tie_break="none"')
    ctrl = make_controller(spec.body, spec.controller.settings(), PERIOD)
    # a robot right ahead: its centre 0.505 m from ours, 0.405 m from the look-ahead point
    obs = observation([0, 0, 0], [5, 0], [[0.505, 0.0]])
    first, second = ctrl.decide(obs), ctrl.decide(obs)
    assert first.v == pytest.approx(0.66, rel=1e-4)  # Algorithm 1, line 3: no (5c) yet
    # now (5c) holds: 5 mm of room in one 20 ms step allows at most 0.25 m/s
    assert second.status == SOLVED and second.v == pytest.approx(0.25, rel=1e-3)


def test_infeasible_avoidance_falls_back_to_no_closer_than_standing_still():
    ctrl = controller()
    # two robots pinch it from both sides, closer than r + l, and keep coming
    obs = observation([0, 0, 0], [5, 0], [[0.2, 0.25], [0.2, -0.25]], [[0, -0.5], [0, 0.5]])
    decision = ctrl.decide(obs)
    assert decision.status == RELAXED
    p0, jac, _ = M.propagation(obs, ctrl.config, ctrl.geo, ctrl.period)
    others = obs.neighbor_positions + ctrl.period * obs.neighbor_velocities
    u = u_of(decision, ctrl)
    dist0, grad = M.linearise(p0, jac, others, np.zeros(2))
    assert np.all(dist0 + grad @ u >= dist0 - 1e-6)  # no closer than if it stopped (linearised)


def test_commands_never_exceed_the_wheel_speed_limit():
    ctrl = controller()
    rng = np.random.default_rng(4)
    w_max = ctrl.geo.max_wheel_speed
    for _ in range(200):
        k = rng.integers(0, 5)
        obs = observation([*rng.uniform(-1, 1, 2), rng.uniform(-3, 3)], rng.uniform(-5, 5, 2),
                          rng.uniform(-1.5, 1.5, (k, 2)), rng.normal(0, 0.5, (k, 2)))
        d = ctrl.decide(obs)
        w_r, w_l = kinematics.unicycle_to_wheels(d.v, d.omega, ctrl.geo.wheel_radius, ctrl.geo.track_width)
        assert max(abs(w_r), abs(w_l)) <= w_max * (1 + 1e-12)


@pytest.mark.parametrize("rule,sign", [("none", 0), ("right", -1)])
def test_tie_break_rule_on_an_exact_head_on(rule, sign):
    ctrl = controller(f'tie_break="{rule}"')
    decision = ctrl.decide(observation([0, 0, 0], [4, 0], [[0.6, 0.0]], [[-0.6, 0.0]], velocity=(0.6, 0.0)))
    if sign == 0:
        assert decision.omega == pytest.approx(0.0, abs=1e-6)  # symmetric problem, symmetric answer
    else:
        assert decision.omega < -0.1  # passes on the right


def test_scp_iterations_converge_to_a_fixed_point():
    ctrl = controller('scp_iterations="20" scp_tolerance="1e-6" horizon="0.4"')
    obs = observation([0, 0, 0.2], [4, 0], [[0.7, 0.1]], [[-0.3, 0.0]])
    decision = ctrl.decide(obs)
    assert 1 < decision.iterations < 20
    u = u_of(decision, ctrl)
    p0, jac, r_eff = M.propagation(obs, ctrl.config, ctrl.geo, ctrl.period)
    others, bound = avoidance_targets(ctrl, obs, p0, r_eff)
    true = np.linalg.norm(p0 + jac @ u - others, axis=1)
    assert np.all(true >= bound - 1e-6)  # the converged input keeps the true propagated distance


@pytest.mark.parametrize("horizon", [0.02, 0.2, 0.5])
def test_horizon_limits_the_closing_speed_to_margin_over_horizon(horizon):
    """Linearised, (5c) with horizon tau reads d + tau d' >= r_eff: closing speed <= margin / tau."""
    ctrl = controller(f'horizon="{horizon}" tie_break="none"')
    d = 0.5  # look-ahead point to the still neighbour's centre: 0.1 m of margin
    obs = observation([0, 0, 0], [5, 0], [[d + ctrl.config["lookahead"], 0.0]])
    decision = ctrl.decide(obs)
    r_eff = ctrl.config["safety_radius"] + ctrl.config["lookahead"]
    allowed = min((d - r_eff) / horizon, 0.66)
    assert decision.v == pytest.approx(allowed, rel=1e-3)
