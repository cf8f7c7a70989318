"""The MA-CLF-QP maths, checked against independent computations."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import mjnav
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


def controller(extra: str = "", preset: str = "paper"):
    """The paper preset unless asked: most maths checks here are of the paper's formulation."""
    spec = robot_spec(f'preset="{preset}" {extra}')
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
    spec = robot_spec('tie_break="none" preset="paper"')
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


# -- the default preset (issue 8): actuation-aware, braking-aware, reciprocal -------------------

def default_controller(extra: str = ""):
    return controller(extra, preset="default")


def wheels_of(decision, ctrl) -> np.ndarray:
    return np.array(kinematics.unicycle_to_wheels(decision.v, decision.omega, ctrl.geo.wheel_radius,
                                                  ctrl.geo.track_width))


def test_default_commands_respect_the_acceleration_limit():
    """Each wheel changes by at most max_acceleration * dt / R per control period."""
    ctrl = default_controller()
    step = ctrl.body.max_acceleration * PERIOD / ctrl.geo.wheel_radius
    rng = np.random.default_rng(5)
    previous = np.zeros(2)
    for k in range(300):
        n = rng.integers(0, 4)
        obs = observation([*rng.uniform(-0.2, 0.2, 2), rng.uniform(-3, 3)], rng.uniform(-5, 5, 2),
                          rng.uniform(-1.5, 1.5, (n, 2)), rng.normal(0, 0.4, (n, 2)))
        wheels = wheels_of(ctrl.decide(obs), ctrl)
        assert np.all(np.abs(wheels - previous) <= step * (1 + 1e-9) + 1e-9), k
        assert np.all(np.abs(wheels) <= ctrl.geo.max_wheel_speed * (1 + 1e-12))
        previous = wheels


def test_paper_preset_has_no_acceleration_limit():
    ctrl = controller()  # paper
    d = ctrl.decide(observation([0, 0, 0], [5, 0]))
    assert d.v == pytest.approx(ctrl.geo.max_wheel_speed * ctrl.geo.wheel_radius, rel=1e-5)
    slow = default_controller().decide(observation([0, 0, 0], [5, 0]))
    assert slow.v == pytest.approx(ctrl.body.max_acceleration * PERIOD, rel=1e-6)  # one period of a_max


def ramp_up(ctrl, obs, steps=40):
    for _ in range(steps):
        d = ctrl.decide(obs)
    return d


def test_nan_neighbour_velocity_keeps_a_worst_case_row_and_is_counted():
    far = observation([0, 0, 0], [5, 0])
    # a neighbour 0.6 m ahead whose velocity is unknown: assumed to come at max_neighbor_speed
    unknown = observation([0, 0, 0], [5, 0], [[0.6, 0.0]], [[np.nan, np.nan]])
    known = observation([0, 0, 0], [5, 0], [[0.6, 0.0]], [[0.0, 0.0]])
    free, blind, seen = default_controller(), default_controller(), default_controller()
    # all at 0.36 m/s, below top speed: full braking does not bind, so the rows decide the speed
    ramp_up(free, far, 6), ramp_up(blind, far, 6), ramp_up(seen, far, 6)
    d_free, d_blind, d_seen = free.decide(far), blind.decide(unknown), seen.decide(known)
    assert d_blind.unknown_readings == 1 and d_seen.unknown_readings == 0
    assert d_blind.v < d_seen.v <= d_free.v + 1e-9  # the unknown one is treated as worse than still
    assert d_blind.v < d_free.v - 0.05


def test_nan_neighbour_position_brakes_and_is_counted():
    ctrl = default_controller()
    ramp_up(ctrl, observation([0, 0, 0], [5, 0]))
    v_before = ctrl.decide(observation([0, 0, 0], [5, 0])).v
    d = ctrl.decide(observation([0, 0, 0], [5, 0], [[np.nan, 0.0]], [[0.0, 0.0]]))
    assert d.unknown_readings == 1 and d.status == RELAXED
    assert d.v == pytest.approx(v_before - ctrl.body.max_acceleration * PERIOD, rel=1e-6)


@pytest.mark.parametrize("cooperative", [True, False])
def test_arrived_robot_gives_way_when_approached(cooperative):
    """A robot standing on its goal moves away from a neighbour coming at it too fast."""
    ctrl = default_controller('tie_break="none"')
    pose = np.array([0.0, 0.0, np.pi / 2])  # facing +y; the neighbour comes from +x
    goal = kinematics.lookahead_point(pose, ctrl.config["lookahead"])
    assert ctrl.at_goal(observation(pose, goal))
    still = ctrl.decide(observation(pose, goal, [[0.6, 0.0]], [[0.0, 0.0]]))
    assert abs(still.v) < 1e-6 and abs(still.omega) < 1e-6  # nobody coming: it stays put
    obs = Observation(0.0, pose, np.zeros(2), goal, np.array([1]), np.array([[0.5, 0.0]]),
                      np.array([[-0.6, 0.0]]), neighbor_cooperative=np.array([cooperative]),
                      neighbor_headings=np.array([np.pi if cooperative else np.nan]),
                      neighbor_yaw_rates=np.array([0.0 if cooperative else np.nan]))
    x, other = pose.copy(), obs.neighbor_positions.copy()
    for _ in range(12):  # the neighbour keeps coming at 0.6 m/s (it does not brake)
        d = ctrl.decide(dataclasses.replace(obs, pose=x, neighbor_positions=other))
        x = kinematics.integrate_arc(x, d.v, d.omega, PERIOD)
        other = other + PERIOD * obs.neighbor_velocities
    # its avoidance point moved away from the neighbour (towards -x)
    point = kinematics.lookahead_point(x, ctrl.avoid_lookahead)
    start = kinematics.lookahead_point(pose, ctrl.avoid_lookahead)
    assert point[0] < start[0] - 0.01


def test_a_robot_on_its_goal_steps_off_the_line_of_one_creeping_up_to_it():
    """Each robot takes only half, so the rows alone never move it: it steps aside instead."""
    ctrl = default_controller()
    pose = np.array([0.0, 0.02, 0.0])
    goal = kinematics.lookahead_point(pose, ctrl.config["lookahead"])
    obs = Observation(0.0, pose, np.zeros(2), goal, np.array([1]), np.array([[0.7, 0.0]]),
                      np.array([[-0.1, 0.0]]), neighbor_cooperative=np.array([True]),
                      neighbor_headings=np.array([np.pi]), neighbor_yaw_rates=np.array([0.0]))
    x = pose.copy()
    for _ in range(150):  # the neighbour creeps along y = 0 at 0.1 m/s, this robot 2 cm off its line
        d = ctrl.decide(dataclasses.replace(obs, pose=x, velocity=np.zeros(2)))
        x = kinematics.integrate_arc(x, d.v, d.omega, PERIOD)
    assert x[1] > 0.15  # off the line, on the side it was already on
    alone = default_controller()
    calm = dataclasses.replace(obs, neighbor_velocities=np.zeros((1, 2)), neighbor_headings=np.array([0.0]))
    nobody = dataclasses.replace(calm, neighbor_ids=np.array([]), neighbor_positions=np.empty((0, 2)),
                                 neighbor_velocities=np.empty((0, 2)), neighbor_cooperative=np.array([], dtype=bool),
                                 neighbor_headings=np.empty(0), neighbor_yaw_rates=np.empty(0))
    assert np.allclose(alone.aim(calm, 0.4), alone.aim(nobody, 0.4))  # at rest and facing away: it stays


def test_a_robot_on_its_goal_steps_aside_of_one_standing_close_and_facing_it():
    """A robot pinned facing it (a wall behind that one, say) gets its way: the one on its goal steps off its line."""
    ctrl = default_controller()
    pose = np.array([0.0, 0.02, 0.0])
    goal = kinematics.lookahead_point(pose, ctrl.config["lookahead"])
    obs = Observation(0.0, pose, np.zeros(2), goal, np.array([1]), np.array([[0.6, 0.0]]), np.zeros((1, 2)),
                      neighbor_cooperative=np.array([True]), neighbor_headings=np.array([np.pi]),
                      neighbor_yaw_rates=np.array([0.0]))
    aim = ctrl.aim(obs, 0.4)
    assert aim[1] > 0.4  # half a metre off the standing robot's heading line, on the side it already was


def test_a_robot_on_its_goal_steps_aside_to_the_free_side_of_a_wall():
    from tests.test_obstacles import footprints

    wall = footprints('<geom type="box" size="2 0.1 0.25" pos="0 -0.45 0.25"/>')  # face at y = -0.35
    ctrl = default_controller()
    pose = np.array([0.1, -0.01, 0.0])
    goal = kinematics.lookahead_point(pose, ctrl.config["lookahead"])
    obs = Observation(0.0, pose, np.zeros(2), goal, np.array([1]), np.array([[0.5, 0.05]]),
                      np.array([[-0.3, 0.0]]), neighbor_cooperative=np.array([True]),
                      neighbor_headings=np.array([np.pi]), neighbor_yaw_rates=np.array([0.0]), static_map=wall)
    aside = ctrl.give_way(obs)
    assert aside is not None and aside[1] > pose[1]  # away from the wall, though the line favoured it


def test_paper_preset_equals_the_old_formulation():
    """Decisions recorded from the controller before issue 8 (commit e9e8371), horizon 0.3, no tie-break."""
    spec = robot_spec('horizon="0.3" preset="paper" tie_break="none"')
    ctrl = make_controller(spec.body, spec.controller.settings(), PERIOD)
    for (pose, goal, pos, vel), (v, omega, status) in zip(PAPER_CASES, PAPER_EXPECTED, strict=True):
        d = ctrl.decide(observation(pose, goal, pos, vel))
        assert (d.v, d.omega, d.status) == pytest.approx((v, omega, status), abs=1e-9)


def test_hard_clf_matches_soft_when_feasible_and_falls_back_otherwise():
    soft, hard = controller(), controller('clf="hard"')
    obs = observation([0, 0, 0], [5, 0])
    assert hard.decide(obs).v == pytest.approx(soft.decide(obs).v, rel=1e-6)
    # a still neighbour straight ahead blocks the CLF's wish: the hard CLF row makes it infeasible
    block = observation([0, 0, 0], [5, 0], [[0.41, 0.0]])
    assert hard.decide(block).status == RELAXED


PAPER_DATA = json.loads((Path(__file__).parent / "data" / "paper_cases.json").read_text())
PAPER_CASES, PAPER_EXPECTED = PAPER_DATA["cases"], PAPER_DATA["expected"]


def test_a_nan_reading_never_removes_a_row_in_either_preset():
    _, rhs = M.unit_rows(np.array([[1.0, 0.0], [0.0, 0.0]]), np.array([np.nan, np.nan]))
    assert np.all(rhs >= M.IMPOSSIBLE / 10)  # nothing satisfies them: never dropped as -inf
    paper = controller()
    blind = paper.decide(observation([0, 0, 0], [5, 0], [[0.6, 0.0]], [[np.nan, np.nan]]))
    assert blind.status != SOLVED and blind.v <= 0.0 + 1e-9  # it does not drive on into the unknown


def test_a_robot_held_back_for_long_swings_its_aim_out_of_the_crowd():
    cfg = controller(preset="default").config
    obs = observation([0, 0, 0], [4, 0], [[0.0, 0.45]])  # a neighbour beside it: nothing ahead
    point = kinematics.lookahead_point(obs.pose, cfg["lookahead"])

    def swing(held_s: float) -> float:
        held, jam = M.held_swing(held_s, cfg["tie_break_angle"], cfg["jam_angle"])
        aim = M.detour_goal(obs, cfg, cfg["safety_radius"] + cfg["lookahead"], float(held), None, float(jam))
        to_aim, to_goal = aim - point, obs.goal - point
        return float(np.arctan2(to_aim[1], to_aim[0]) - np.arctan2(to_goal[1], to_goal[0]))

    assert swing(0.0) == pytest.approx(0.0)
    assert swing(M.HELD_RAMP_S) == pytest.approx(-cfg["tie_break_angle"])  # clockwise: pass on the right
    assert swing(M.JAM_RAMP_S) == pytest.approx(-cfg["jam_angle"])
    assert cfg["jam_angle"] > np.pi / 2  # held for long, it aims away from the goal, out of the crowd
    assert swing(10.0) == swing(M.JAM_RAMP_S)


@pytest.mark.slow
def test_a_ring_of_robots_jammed_side_by_side_turns_and_clears():
    # circle_15 (MuJoCo robots): the ring jams at ~1 m radius; without the jam swing it held until
    # t = 9 s and the makespan was 27.3 s (issue 8's target: 20 s). The run is chaotic: the scene as
    # written took 19.7-19.9 s under three equivalent contact-solver settings, and 19.9-20.2 s with
    # its starts moved by 1 nm (README "Spread of outcomes"), and over seeds 0-4 19.9-21.6 s. Issue 8's
    # 20 s is therefore not asserted exactly: the bound leaves a second of chaos and still fails on a jam.
    result = mjnav.load("circle_15").run()
    assert result.metrics["n_reached"] == 15 and result.metrics["collisions"] == 0
    assert result.metrics["makespan"] <= 21.0
