"""MA-CLF-QP (Khan, Baranwal, Sukumar, AAMAS 2024): one small QP per robot per control step.

Decision variable z = (u1, u2, delta) with the paper's inputs u1 = w_r + w_l, u2 = w_r - w_l
(so the cost ||u||^2 of (5a) is twice the sum of squared wheel speeds) and a CLF slack delta:

    min  u1^2 + u2^2 + rho delta
    s.t. (L_g h u + alpha(h)) / |L_g h| <= delta, delta >= 0           CLF (5b), softened
         |w_r| <= w_max, |w_l| <= w_max                                  input limits
         lin(||x~_i - x~_j||) >= r_eff        for every sensed j         avoidance (5c), hard

The slack has a linear (exact) penalty: for rho above the CLF row's multiplier (at most about
2 |u|max, ~113 here) the solution equals the hard-CLF solution whenever that is feasible, and
minimises the violation otherwise. A quadratic penalty rho delta^2 needs a huge rho for the same
effect and makes OSQP take thousands of iterations at the saturated vertex (measured: 30 us vs
0.5-25 ms per solve).

alpha(h) = alpha h + kappa sign(h) sqrt|h| is an extended class-K-infinity function. With the
paper's linear alpha h alone, h decays exponentially and the look-ahead point only approaches
the goal ellipse without ever entering it (h <= 0 is the arrival test); the square-root term
(`finite_time_gain` kappa, 0 disables it) makes arrival happen in finite time.

h is the ellipse CLF of the look-ahead point X_p = X_r + l (cos phi, sin phi). The goal set is
judged on the robot centre (`Goal.axes`), so the CLF's ellipse is the goal ellipse scaled by
1 - l / min(a, b): whenever X_p is inside it, the centre (l behind X_p) is inside the goal set,
and the task's arrival test agrees with the controller. The avoidance
rows compare positions propagated one control period dt, x~ = x + g(x) u dt (own) and
p_j + v_j dt (neighbour, from its sensed position and velocity), linearised as in (4) around
the previous solution. Because ||x~_i(u) - x~_j|| is convex in u, the linearisation never
exceeds the true distance: a solution of the linearised QP keeps the true propagated distance
at least at the bound.

The bound is the paper's r_eff when `horizon` equals the control period. A longer horizon tau
lets each step use up only the fraction dt/tau of the current margin d - r_eff:

    lin ||x~_i - x~_j|| >= r_eff + (1 - dt/tau) (d - r_eff),    d the distance now,

which to first order is d + tau d' >= r_eff, i.e. "still r_eff apart after tau seconds at the
present rates" (a discrete-time barrier with rate 1/tau). Robots then brake early and smoothly
instead of at the last step. Propagating the positions tau ahead instead would linearise at
points the robots have not reached, and robots crossing each other's path could jump past one
another in the prediction (measured: pairs at 0 m in the ideal-unicycle world).

`avoid_point` chooses which of the robot's points is propagated:
  center    - the paper's literal reading; the centre moves only along the heading, so this
              constraint can only brake (omega has no first-order effect);
  lookahead - X_p, whose velocity depends on omega too, so a robot can steer around others.
              The radius grows by l (r_eff = r + l) so that the centres stay >= r apart.
The neighbour's propagated point is always its centre (that is all a robot senses).

Tie-breaking (`tie_break="right"`): while a sensed robot or obstacle is ahead (within 60 degrees of the
heading and closer than `tie_break_range`), the CLF aims at the goal swung clockwise about X_p by up to
`tie_break_angle` (weighted continuously by how close and how straight ahead the blocker is).
The swing keeps |X_p - goal|, so h keeps its value; only the direction of "progress" turns
right. The robot thus steers to pass on the right while the CLF keeps its full strength, and
robots that all aim at the same spot (head-on pairs, a circle swap) form a right-hand
roundabout instead of freezing. The safety rows are untouched, and arrival is always judged
against the real goal. `tie_break="none"` is the paper's plain formulation.

Infeasibility: the CLF is soft; the safety rows are hard. When they cannot all hold (e.g. a
neighbour is already closer than r_eff), the fallback re-linearises at u = 0 and asks each
too-close neighbour only to get no closer than it is now (bound min(r_eff, current distance)):
u = 0 satisfies that, so the fallback always has a solution; the step is reported RELAXED.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mjnav import kinematics
from mjnav.controllers.base import FAILED, RELAXED, SOLVED, Controller, Decision, Observation, register
from mjnav.controllers.qp import QPWorkspace
from mjnav.params import Param, at_least, non_negative, positive
from mjnav.spec import RobotBody, RobotSpec

PARAMS: dict[str, Param] = {
    "lookahead": Param("float", 0.1, "look-ahead distance l of the CLF point (m)", positive),
    "alpha": Param("float", 1.0, "CLF decay rate alpha (1/s)", positive),
    "finite_time_gain": Param("float", 4.0, "kappa of alpha(h) = alpha h + kappa sqrt(h)", non_negative),
    "scp_iterations": Param("int", 1, "SCP re-linearisations per step", at_least(1)),
    "scp_tolerance": Param("float", 1e-3, "SCP stops when the input moves less (rad/s)", positive),
    "horizon": Param(
        "float", None, "look-ahead time of the avoidance constraint (s); default the control period",
        positive,
    ),
    "avoid_point": Param("str", "lookahead", "propagated point", choices=("center", "lookahead")),
    "tie_break": Param("str", "right", "symmetry breaking rule", choices=("right", "none")),
    "tie_break_angle": Param("float", 1.2, "largest right swing of the CLF goal when blocked (rad)",
                             non_negative),
    "tie_break_range": Param("float", 1.5, "a robot ahead closer than this blocks (m)", positive),
    "slack_weight": Param("float", 1e3, "CLF slack penalty rho (linear)", positive),
    "deadlock_patience": Param("float", 3.0, "seconds stuck before backing off (0: never)", non_negative),
    "retreat_time": Param("float", 1.5, "seconds spent backing off", positive),
    "max_neighbors": Param("int", 32, "avoidance rows; the nearest sensed robots are kept", at_least(1)),
    "max_obstacles": Param("int", 12, "nearest sensed obstacles constrained (two rows each)", at_least(1)),
}

IMPOSSIBLE = 1e10  # right-hand side of a row nothing can satisfy
PROGRESS_STEP = 0.05  # m: getting this much closer to the goal counts as progress
BLOCKING_COS = 0.5  # tie-breaking: a neighbour within 60 degrees of the heading is "ahead"
ROW_CLF, ROW_WHEEL_R, ROW_WHEEL_L, ROW_SLACK, FIRST_AVOID = range(5)


@dataclass(frozen=True)
class Geometry:
    """What the controller knows of its own robot."""

    wheel_radius: float
    track_width: float
    max_wheel_speed: float


def clf(point: np.ndarray, goal: np.ndarray, axes: tuple[float, float]) -> tuple[float, np.ndarray]:
    """h(X_p) = (x_p-x_G)^2/a^2 + (y_p-y_G)^2/b^2 - 1 and its gradient with respect to X_p."""
    inv_sq = 1.0 / np.square(axes)
    error = point - goal
    return float(error @ (inv_sq * error) - 1.0), 2.0 * inv_sq * error


def class_k(h: float, alpha: float, kappa: float) -> float:
    """alpha(h) = alpha h + kappa sign(h) sqrt|h|."""
    return alpha * h + kappa * np.copysign(np.sqrt(abs(h)), h)


def clf_axes(goal_axes: tuple[float, float], lookahead: float) -> tuple[float, float]:
    """The look-ahead point's ellipse: inside it, the centre is inside the goal ellipse."""
    scale = 1.0 - lookahead / min(goal_axes)
    return goal_axes[0] * scale, goal_axes[1] * scale


def clf_row(pose: np.ndarray, goal: np.ndarray, axes: tuple[float, float], cfg: dict[str, Any],
            geo: Geometry) -> tuple[np.ndarray, float, float]:
    """(L_g h, -alpha(h), h): the CLF condition reads L_g h . u <= -alpha(h) (L_f h = 0 here)."""
    yaw = pose[2]
    point = kinematics.lookahead_point(pose, cfg["lookahead"])
    h, grad = clf(point, goal, axes)
    g = kinematics.input_matrix(yaw, geo.wheel_radius, geo.track_width)
    lg_h = grad @ kinematics.point_jacobian(yaw, cfg["lookahead"]) @ g
    return lg_h, -class_k(h, cfg["alpha"], cfg["finite_time_gain"]), h


def propagation(obs: Observation, cfg: dict[str, Any], geo: Geometry, tau: float):
    """Own propagated point x~(u) = p0 + J u, and the radius it must keep from neighbour centres."""
    lookahead = cfg["lookahead"] if cfg["avoid_point"] == "lookahead" else 0.0
    yaw = obs.pose[2]
    p0 = kinematics.lookahead_point(obs.pose, lookahead)
    g = kinematics.input_matrix(yaw, geo.wheel_radius, geo.track_width)
    jac = tau * kinematics.point_jacobian(yaw, lookahead) @ g
    return p0, jac, cfg["safety_radius"] + lookahead


def linearise(p0: np.ndarray, jac: np.ndarray, others: np.ndarray, u_lin: np.ndarray):
    """Equation (4): ||x~_i(u) - x~_j|| ~ dist_j + grad_j . (u - u_lin), exact at u = u_lin."""
    delta = (p0 + jac @ u_lin) - others
    dist = np.linalg.norm(delta, axis=1)
    # coincident propagated points: take the direction of the current offset instead
    delta = np.where(dist[:, None] > 1e-9, delta, p0 - others)
    normal = delta / np.maximum(np.linalg.norm(delta, axis=1, keepdims=True), 1e-12)
    return dist, normal @ jac


def avoidance_rows(
    p0: np.ndarray, jac: np.ndarray, others: np.ndarray, u_lin: np.ndarray, bound: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rows a_j . u >= b_j equivalent to the linearised distance >= bound_j, scaled to unit norm.

    A row whose direction vanishes keeps only its sign in b (always or never satisfied).
    """
    dist, coef = linearise(p0, jac, others, u_lin)
    return unit_rows(coef, bound - dist + coef @ u_lin)


def unit_rows(coef: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows coef . u >= rhs scaled to unit norm; a vanishing row keeps only the sign of rhs.

    0 . u >= IMPOSSIBLE is a finite, certainly infeasible row (OSQP rejects infinite lower bounds).
    """
    scale = np.linalg.norm(coef, axis=1)
    ok = scale > 1e-9
    safe = np.where(ok, scale, 1.0)
    coef = np.where(ok[:, None], coef / safe[:, None], 0.0)
    return coef, np.where(ok, rhs / safe, np.where(rhs > 1e-12, IMPOSSIBLE, -np.inf))


def sensed_points(obs: Observation) -> np.ndarray:
    """Everything sensed around the robot as points: neighbour centres, nearest obstacle points."""
    if obs.obstacles is None or len(obs.obstacles) == 0:
        return obs.neighbor_positions
    return np.vstack([obs.neighbor_positions, obs.obstacles.closest(obs.pose[:2])[0]])


def detour_goal(obs: Observation, cfg: dict[str, Any], r_eff: float) -> np.ndarray:
    """The goal the CLF aims at: the real one, swung right around X_p while something blocks ahead.

    Blockers are the sensed robots and movers, and the nearest points of the sensed obstacles.

    Blocking weight of neighbour j: (distance closeness) x (bearing closeness to the heading) x
    (nearer than the goal), each ramping linearly from 0 to 1, so the swing changes continuously.
    """
    blockers = sensed_points(obs)
    if cfg["tie_break"] == "none" or len(blockers) == 0:
        return obs.goal
    heading = np.array([np.cos(obs.pose[2]), np.sin(obs.pose[2])])
    offset = blockers - obs.pose[:2]
    dist = np.maximum(np.linalg.norm(offset, axis=1), 1e-9)
    reach = cfg["tie_break_range"]
    near = np.clip((reach - dist) / max(reach - r_eff, 1e-9), 0.0, 1.0)
    ahead = np.clip((offset @ heading / dist - BLOCKING_COS) / (1 - BLOCKING_COS), 0.0, 1.0)
    # a robot beyond the goal is not in the way
    before_goal = np.clip((np.linalg.norm(obs.goal - obs.pose[:2]) - dist) / r_eff, 0.0, 1.0)
    angle = -cfg["tie_break_angle"] * float(np.max(near * ahead * before_goal))
    if angle == 0.0:
        return obs.goal
    point = kinematics.lookahead_point(obs.pose, cfg["lookahead"])
    c, s = np.cos(angle), np.sin(angle)
    return point + np.array([[c, -s], [s, c]]) @ (obs.goal - point)


@register("ma-clf-qp")
class MaClfQp(Controller):
    """MA-CLF-QP (AAMAS 2024): minimum-effort QP with a CLF on the look-ahead point and avoidance rows."""

    PARAMS = PARAMS

    def __init__(self, body: RobotBody, config: dict[str, Any], period: float, seed: int = 0) -> None:
        super().__init__(body, config, period, seed)
        rng = np.random.default_rng(seed)
        # each robot's patience differs (seeded), so two stuck robots do not back off in step
        self.patience = config["deadlock_patience"] * (1.0 + rng.uniform())
        self.geo = Geometry(body.wheel_radius, body.track_width, body.max_wheel_speed)
        horizon = config["horizon"] if config["horizon"] is not None else period
        self.margin_rate = min(period / horizon, 1.0)  # share of the distance margin one step may use
        self.capacity = config["max_neighbors"]
        self.obstacle_capacity = 2 * config["max_obstacles"]  # a centre row and a look-ahead row
        self.obstacle_clearance = body.body_radius + config["obstacle_margin"]
        rows = FIRST_AVOID + self.capacity + self.obstacle_capacity
        pattern = np.zeros((rows, 3), dtype=bool)
        pattern[ROW_CLF] = True
        pattern[ROW_WHEEL_R, :2] = pattern[ROW_WHEEL_L, :2] = True
        pattern[ROW_SLACK, 2] = True
        pattern[FIRST_AVOID:, :2] = True  # robot rows, then obstacle rows
        # 1/2 z'Pz: u1^2 + u2^2, and a tiny quadratic on the slack for strict convexity
        self.qp = QPWorkspace(np.diag([2.0, 2.0, 1e-6]), pattern)
        self.slack_cost = config["slack_weight"]
        self.reset()

    def reset(self) -> None:
        self.u_prev = np.zeros(2)
        self.first_step = True
        self.stuck_s = 0.0
        self.retreat_s = 0.0
        self.best_distance = np.inf

    @classmethod
    def check_robot(cls, robot: RobotSpec) -> tuple[str, str] | None:
        lookahead = robot.controller.params["lookahead"]
        if min(robot.goal.axes) <= lookahead:
            return "goal_axes", (f"the goal ellipse ({robot.goal.axes[0]:g} x {robot.goal.axes[1]:g} m) must be "
                                 f"wider than the look-ahead distance {lookahead:g} m: the CLF steers the "
                                 "look-ahead point, and the centre must be inside the goal when it is")
        return None

    def at_goal(self, obs: Observation) -> bool:
        """Whether the CLF is satisfied (the look-ahead point inside its ellipse)."""
        point = kinematics.lookahead_point(obs.pose, self.config["lookahead"])
        return clf(point, obs.goal, clf_axes(obs.goal_axes, self.config["lookahead"]))[0] <= 0.0

    def decide(self, obs: Observation) -> Decision:
        cfg, geo = self.config, self.geo
        p0, jac, r_eff = propagation(obs, cfg, geo, self.period)
        axes = clf_axes(obs.goal_axes, cfg["lookahead"])
        lg_h, clf_rhs, _ = clf_row(obs.pose, self.aim(obs, r_eff), axes, cfg, geo)
        now, others, clearance = self.nearest(obs, p0)
        reach = clearance + (r_eff - cfg["safety_radius"])  # + l for the look-ahead point
        q = np.array([0.0, 0.0, self.slack_cost])
        # Algorithm 1, line 3: the very first solve has no avoidance constraints.
        if self.first_step:
            others, reach = others[:0], reach[:0]
        self.first_step = False
        margin = np.maximum(np.linalg.norm(p0 - now[: len(others)], axis=1) - reach, 0.0)
        bound = reach + (1.0 - self.margin_rate) * margin
        walls = self.obstacle_rows(obs, geo, p0, jac)

        u_lin, solved, total_us, iterations, x = self.u_prev, None, 0.0, 0, None
        for iterations in range(1, cfg["scp_iterations"] + 1):
            rows = avoidance_rows(p0, jac, others, u_lin, bound)
            result = self.qp.solve(*self.assemble(lg_h, clf_rhs, rows, walls), q)
            total_us += result.run_time_us
            if not result.solved:
                break
            x, solved = result.x, result.x[:2]
            moved = np.linalg.norm(solved - u_lin)
            u_lin = solved
            if moved < cfg["scp_tolerance"]:
                break
        status = SOLVED
        if solved is None:
            status, x, extra_us = self.fallback(lg_h, clf_rhs, p0, jac, others, bound, walls, q)
            total_us += extra_us
        u = self.limit(x[:2])
        self.u_prev = u
        v, omega = kinematics.paper_inputs_to_unicycle(u[0], u[1], geo.wheel_radius, geo.track_width)
        return Decision(float(v), float(omega), status, total_us, iterations, float(max(x[2], 0.0)))

    def aim(self, obs: Observation, r_eff: float) -> np.ndarray:
        """The CLF's target: the (tie-break swung) goal, or a retreat point while backing off.

        Deadlock escape: a robot that has not come 5 cm closer to its goal for its patience
        (about `deadlock_patience`, different per robot), with something in sensing range,
        backs away from the nearest robot or obstacle for `retreat_time`.
        """
        cfg = self.config
        if self.retreat_s > 0:
            self.retreat_s -= self.period
            if self.retreat_s <= 0:
                self.best_distance = np.inf  # progress is measured afresh after backing off
            return self.retreat_point(obs)
        distance = float(np.linalg.norm(obs.goal - obs.pose[:2]))
        alone = len(obs.neighbor_ids) == 0 and (obs.obstacles is None or len(obs.obstacles) == 0)
        if distance < self.best_distance - PROGRESS_STEP or alone or self.at_goal(obs):
            self.best_distance, self.stuck_s = min(distance, self.best_distance), 0.0
        elif cfg["deadlock_patience"] > 0:
            self.stuck_s += self.period
            if self.stuck_s >= self.patience:
                self.stuck_s, self.retreat_s = 0.0, cfg["retreat_time"]
                return self.retreat_point(obs)
        return detour_goal(obs, cfg, r_eff)

    def retreat_point(self, obs: Observation) -> np.ndarray:
        blockers = sensed_points(obs)
        if len(blockers) == 0:
            return obs.goal
        nearest = blockers[np.argmin(np.linalg.norm(blockers - obs.pose[:2], axis=1))]
        away = obs.pose[:2] - nearest
        return obs.pose[:2] + away / max(np.linalg.norm(away), 1e-9)

    def nearest(self, obs: Observation, p0: np.ndarray):
        """Neighbour centres now, propagated one period, and their clearances; at most max_neighbors."""
        now, vel = obs.neighbor_positions, obs.neighbor_velocities
        clearance = (obs.neighbor_clearance if obs.neighbor_clearance is not None
                     else np.full(len(now), self.config["safety_radius"]))
        if len(now) > self.capacity:
            order = np.argsort(np.linalg.norm(now - p0, axis=1))[: self.capacity]
            now, vel, clearance = now[order], vel[order], clearance[order]
        return now, now + self.period * vel, clearance

    def obstacle_rows(self, obs: Observation, geo: Geometry, p0: np.ndarray, jac: np.ndarray):
        """Supporting half-planes of the nearest sensed obstacles, for the centre and for X_p.

        n . (x~(u) - q) >= bound, q the closest footprint point, x~ the point after one period,
        clearance body radius + obstacle_margin for both points. The centre row keeps the body
        clear in any direction; the look-ahead row keeps the robot from turning its nose into
        a wall faster than its wheels can brake. Returns (coef, rhs, standing): rows
        coef . u >= rhs, and the rhs that u = 0 satisfies.
        """
        if obs.obstacles is None or len(obs.obstacles) == 0:
            return np.empty((0, 2)), np.empty(0), np.empty(0)
        g = kinematics.input_matrix(obs.pose[2], geo.wheel_radius, geo.track_width)
        centre_jac = self.period * kinematics.point_jacobian(obs.pose[2], 0.0) @ g
        points = [(obs.pose[:2], centre_jac)]
        if self.config["avoid_point"] == "lookahead":
            points.append((p0, jac))
        keep = self.obstacle_capacity // len(points)
        coefs, rhss = [], []
        for point, point_jac in points:
            surface, dist = obs.obstacles.closest(point)
            order = np.argsort(dist)[:keep]
            surface, dist = surface[order], dist[order]
            normal = (point - surface) * np.sign(dist)[:, None]
            normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
            clearance = self.obstacle_clearance
            bound = clearance + (1.0 - self.margin_rate) * np.maximum(dist - clearance, 0.0)
            coef, rhs = unit_rows(normal @ point_jac, bound - dist)
            coefs.append(coef)
            rhss.append(rhs)
        coef, rhs = np.vstack(coefs), np.concatenate(rhss)
        return coef, rhs, np.minimum(rhs, 0.0)

    def assemble(self, lg_h: np.ndarray, clf_rhs: float, rows: tuple[np.ndarray, np.ndarray],
                 walls: tuple[np.ndarray, np.ndarray, np.ndarray], relaxed: bool = False):
        coef, rhs = rows
        m = FIRST_AVOID + self.capacity + self.obstacle_capacity
        A = np.zeros((m, 3))
        lower, upper = np.full(m, -np.inf), np.full(m, np.inf)
        scale = max(float(np.linalg.norm(lg_h)), 1e-12)
        A[ROW_CLF] = [*(lg_h / scale), -1.0]
        upper[ROW_CLF] = clf_rhs / scale
        w = self.geo.max_wheel_speed
        A[ROW_WHEEL_R, :2] = [0.5, 0.5]  # w_r = (u1 + u2) / 2
        A[ROW_WHEEL_L, :2] = [0.5, -0.5]  # w_l = (u1 - u2) / 2
        lower[ROW_WHEEL_R:ROW_SLACK], upper[ROW_WHEEL_R:ROW_SLACK] = -w, w
        A[ROW_SLACK, 2], lower[ROW_SLACK] = 1.0, 0.0
        k = len(rhs)
        A[FIRST_AVOID:FIRST_AVOID + k, :2] = coef
        lower[FIRST_AVOID:FIRST_AVOID + k] = rhs
        wall_coef, wall_rhs, wall_standing = walls
        first = FIRST_AVOID + self.capacity
        w = len(wall_rhs)
        A[first:first + w, :2] = wall_coef
        lower[first:first + w] = wall_standing if relaxed else wall_rhs
        return A, lower, upper

    def fallback(self, lg_h, clf_rhs, p0, jac, others, bound, walls, q):
        """Re-linearise at u = 0 and lower each bound only to what u = 0 achieves (so it is feasible)."""
        zero = np.zeros(2)
        standing = np.linalg.norm(p0 - others, axis=1)  # propagated distance if this robot stops
        rows = avoidance_rows(p0, jac, others, zero, np.minimum(bound, standing))
        result = self.qp.solve(*self.assemble(lg_h, clf_rhs, rows, walls, relaxed=True), q)
        if result.solved:
            return RELAXED, result.x, result.run_time_us
        return FAILED, np.zeros(3), result.run_time_us

    def limit(self, u: np.ndarray) -> np.ndarray:
        """Clip solver round-off so the wheel speeds never exceed the limit."""
        w = self.geo.max_wheel_speed
        w_r, w_l = np.clip([(u[0] + u[1]) / 2, (u[0] - u[1]) / 2], -w, w)
        return np.array([w_r + w_l, w_r - w_l])
