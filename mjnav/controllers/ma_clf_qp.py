"""MA-CLF-QP (Khan, Baranwal, Sukumar, AAMAS 2024): one small QP per robot per control step.

Two presets share the CLF, the cost and the QP (issue 8):

preset="default" (safe by default): the avoidance rows change, the rest is the paper's.
    min  u1^2 + u2^2 + rho delta
    s.t. CLF (5b) as below (soft, or hard with clf="hard")
         w_prev - a dt / R <= w_r, w_l <= w_prev + a dt / R, |w| <= w_max    wheels, one period
         n_ij . (J u) dt >= -dt s_i'(j)         for every sensed j          avoidance, hard
  - The wheels' reach: a = max_acceleration (the model's torque cap), so the command is one the
    wheels can follow within a period (centred on the previous command, which the actuators
    track; the measured state enters the safety rows instead).
  - Avoidance points: X_i = centre + l_a heading (l_a = avoid_lookahead, default half the CLF
    look-ahead) for this robot, and the same point of a sensed robot from its sensed heading
    (a mover: its centre). d = |X_i - X_j|, reach = clearance + l_a + l_a (or + 0), margin
    m = d - reach; |c_i - c_j| >= |X_i - X_j| - 2 l_a, so d >= reach keeps the centres apart.
  - Stopping horizon tau = R w_max / a + lag (lag = actuation_lag, default one period): the pair's
    closing speed may be at most S = m / tau. Proportional braking (the largest wheel step a dt / R
    scaling every wheel towards 0) shrinks every component of the point's velocity by at least
    dt / (R w_max / a) a period, so it keeps every such row satisfiable at once.
  - Responsibility (after Wang, Ames, Egerstedt 2017): with s_j = n . V_j the sensed
    neighbour's closing speed now, a cooperative neighbour leaves this robot half,
    s_i' <= S / 2 - max(s_j - S / 2, 0) + lent_j (it also takes up what the neighbour closes
    beyond its own half, e.g. while its wheels lag). lent_j is what a neighbour moving away lends:
    the part of its retreat it cannot undo within the reading's age and the next period, given its
    bounded acceleration (see `firm_closing`), so the pair still closes at most at S whatever the
    neighbour decides, and no neighbour is ever obliged to keep moving away; a robot spinning on
    the spot lends nothing. A mover or a neighbour of unknown velocity (NaN: assumed to come at
    max_neighbor_speed) leaves it all, s_i' <= S - max(s_j, 0). A NaN position: brake (counted).
    reciprocity="split" keeps the firm closing speeds now plus half the slack, s_i' <= s_i +
    (S - s_i - s_j) / 2.
  - Linearised at the current geometry along the pair's shared normal (not at the previous
    solution): the true distance is convex in the relative displacement, so the two halves add
    up to a guarantee for the pair.
  - Fallback when infeasible: each row relaxed to what the least-violating reachable input
    achieves (always solvable, counted).

preset="paper": the paper's literal formulation, the rest of this docstring (horizon = dt
unless set, no wheel-rate limit, the neighbour propagated with its sensed velocity, rows
linearised at the previous solution, the first step without (5c)).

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

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mjnav import kinematics, passages
from mjnav.constants import MOVING
from mjnav.controllers.base import (
    FAILED,
    RELAXED,
    SOLVED,
    Controller,
    Decision,
    EachAlone,
    GroupDecider,
    Observation,
    Observations,
    Split,
    Status,
    goal_wider_than_lookahead,
    register,
)
from mjnav.controllers.qp import QPWorkspace
from mjnav.params import Param, in_range, non_negative, positive
from mjnav.routes import Route
from mjnav.spec import RobotBody, RobotSpec

if TYPE_CHECKING:
    from mjnav.controllers.ma_clf_qp_batch import MaClfQpBatch

# Each robot's QP is preallocated with a row per kept neighbour and obstacle.
MAX_ROWS = 1000
ROWS_LIMIT = "rows of one robot's QP, preallocated"
MAX_SCP_ITERATIONS = 100

HELD_RAMP_S = 1.0  # seconds held back until the tie-break swing is full
JAM_RAMP_S = 3.0  # seconds held back until the swing is jam_angle
JAM_UNWIND = 1.5  # once free, held time above HELD_RAMP_S runs down this many times faster than it built up

PARAMS: dict[str, Param] = {
    "preset": Param("str", "default", "avoidance formulation: stopping-aware reciprocal (default) or the "
                    "paper's literal one", choices=("default", "paper")),
    "clf": Param("str", "soft", "CLF row with a slack (soft) or without (hard)", choices=("soft", "hard")),
    "actuation_lag": Param("float", None, "actuation lag in the braking margin (s); default one control "
                           "period", non_negative),
    "reciprocity": Param("str", "share", "preset default: each robot of a pair may close at half the allowed "
                         "speed, plus what a neighbour moving away lends (share, after Wang et al.), or keeps its "
                         "firm closing speed now plus half the slack (split)", choices=("share", "split")),
    "avoid_lookahead": Param("float", None, "preset default: distance of the avoidance point ahead of the "
                             "centre (m); default half the CLF look-ahead", positive),
    "max_neighbor_speed": Param("float", None, "speed assumed for a neighbour whose velocity is unknown "
                                "(m/s); default the robot's own top speed", non_negative),
    "max_neighbor_acceleration": Param("float", None, "preset default: bound on a neighbour's wheel acceleration "
                                       "(m/s^2), for the closing speed a neighbour moving away lends; default the "
                                       "robot's own max_acceleration", non_negative),
    "lookahead": Param("float", 0.1, "look-ahead distance l of the CLF point (m)", positive),
    "alpha": Param("float", 1.0, "CLF decay rate alpha (1/s)", positive),
    "finite_time_gain": Param("float", 16.0, "kappa of alpha(h) = alpha h + kappa sqrt(h): near the goal the CLF "
                              "asks for about kappa a' / 2 m/s (a' the CLF ellipse's axis: 0.4 m/s for the default "
                              "goal)", non_negative),
    "scp_iterations": Param("int", 1, "SCP re-linearisations per step", in_range(1, MAX_SCP_ITERATIONS)),
    "scp_tolerance": Param("float", 1e-3, "SCP stops when the input moves less (rad/s)", positive),
    "horizon": Param(
        "float", None, "look-ahead time of the avoidance constraint (s); preset paper: default the "
        "control period; preset default: the stopping horizon, default R w_max / a + actuation_lag",
        positive,
    ),
    "avoid_point": Param("str", "lookahead", "propagated point", choices=("center", "lookahead")),
    "tie_break": Param("str", "right", "symmetry breaking rule", choices=("right", "none")),
    "tie_break_angle": Param("float", 1.2, "largest right swing of the CLF goal when blocked (rad)",
                             non_negative),
    "tie_break_range": Param("float", 1.5, "a robot ahead closer than this blocks (m)", positive),
    "jam_angle": Param("float", 2.1, f"largest right swing of the CLF goal (rad) of a robot held back by its "
                       f"neighbours for {JAM_RAMP_S:g} s (tie_break_angle after {HELD_RAMP_S:g} s): past 90 degrees "
                       "its aim leads out of the crowd, so a ring of robots jammed side by side widens and turns",
                       non_negative),
    "slack_weight": Param("float", 1e3, "CLF slack penalty rho (linear)", positive),
    "deadlock_patience": Param("float", 3.0, "seconds stuck before backing off (0: never)", non_negative),
    "retreat_time": Param("float", 1.5, "seconds spent backing off", positive),
    "route": Param("str", "grid", "plan a route on the static map around its obstacles (grid: a cost-to-go "
                   "field, followed by a carrot) or head straight for the goal (none)", choices=("grid", "none")),
    "route_resolution": Param("float", 0.05, "cell size of the route grid (m)", positive),
    "route_lookahead": Param("float", 2.0, "the carrot is at most this far along the route (m)", positive),
    "route_margin": Param("float", 0.05, "route cells keep body_radius + obstacle_margin + this from "
                          "obstacles (m)", non_negative),
    "passage": Param("str", "yield", "at a stretch of the route too narrow for two robots, yield to a robot "
                     "from the other side that is in it or nearer its middle, waiting beside the mouth (yield), "
                     "or not (none)", choices=("yield", "none")),
    "solver": Param("str", "exact", "preset default: every robot's QP solved exactly, the group's decisions "
                    "vectorised in one call (exact), or each robot alone with OSQP, the reference implementation "
                    "(osqp); preset paper always runs the reference", choices=("exact", "osqp")),
    "max_neighbors": Param("int", 32, "avoidance rows; the nearest sensed robots are kept",
                           in_range(1, MAX_ROWS, ROWS_LIMIT)),
    "max_obstacles": Param("int", 12, "nearest sensed obstacles constrained (two rows each)",
                           in_range(1, MAX_ROWS, ROWS_LIMIT)),
}

IMPOSSIBLE = 1e10  # right-hand side of a row nothing can satisfy
HELD_SLACK = 0.05  # CLF slack (rad/s of u) above which the robot counts as held back by its safety rows
HELD_TOLERANCE = 1e-6  # a row this close to its bound binds
PROGRESS_STEP = 0.05  # m: getting this much closer to the goal counts as progress
BLOCKING_COS = 0.5  # tie-breaking: a neighbour within 60 degrees of the heading is "ahead"
GIVE_WAY_RANGE = 0.5  # m beyond r: a robot on its goal steps aside of one coming at it from closer
GIVE_WAY_STEP = 0.5  # m: how far aside it aims
REPLAN_HOLD_S = 30.0  # s a route replanned round blocking robots is kept before the map's own route
YIELD_PATIENCE_RATE = 0.25  # a robot yielding at a passage runs out of patience this much slower
ROW_CLF, ROW_WHEEL_R, ROW_WHEEL_L, ROW_SLACK, ROW_TURN, FIRST_AVOID = range(6)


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
    return float(alpha * h + kappa * np.copysign(np.sqrt(abs(h)), h))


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


def propagation(obs: Observation, cfg: dict[str, Any], geo: Geometry, tau: float,
                distance: float | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Own propagated point x~(u) = p0 + J u, and the radius it must keep from neighbour centres.

    The point is `distance` ahead of the centre (default the CLF look-ahead), the centre with
    avoid_point="center".
    """
    lookahead = (cfg["lookahead"] if distance is None else distance) if cfg["avoid_point"] == "lookahead" else 0.0
    yaw = obs.pose[2]
    p0 = kinematics.lookahead_point(obs.pose, lookahead)
    g = kinematics.input_matrix(yaw, geo.wheel_radius, geo.track_width)
    jac = tau * kinematics.point_jacobian(yaw, lookahead) @ g
    return p0, jac, cfg["safety_radius"] + lookahead


def linearise(p0: np.ndarray, jac: np.ndarray, others: np.ndarray, u_lin: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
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
    """Rows coef . u >= rhs (coef (..., 2)) scaled to unit norm; a vanishing row keeps only the sign of rhs.

    0 . u >= IMPOSSIBLE is a finite, certainly infeasible row (OSQP rejects infinite lower bounds).
    """
    scale = np.linalg.norm(coef, axis=-1)
    ok = scale > 1e-9
    safe = np.where(ok, scale, 1.0)
    coef = np.where(ok[..., None], coef / safe[..., None], 0.0)
    # a NaN (an unknown reading) is a row nothing satisfies, never a dropped one
    rhs = np.where(np.isnan(rhs), IMPOSSIBLE, rhs)
    return coef, np.where(ok, rhs / safe, np.where(rhs > 1e-12, IMPOSSIBLE, -np.inf))


def centre_guard(offset: np.ndarray, vel: np.ndarray, reach: np.ndarray, tau: np.ndarray, coop: np.ndarray,
                 bad_vel: np.ndarray, unknown_speed: float | np.ndarray, velocity_error: float | np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The avoidance row on the centres, for a pair whose avoidance points are already inside their reach.

    The points' rule keeps |c_i - c_j| >= |X_i - X_j| - l_i - l_j >= r only while the points are
    at least their reach apart; a pair that starts (or is pushed) closer needs its centres guarded
    directly: the centre distance D may close at most at max(D - reach, 0) / tau, shared as the
    points' rows share (half each, the neighbour's closing beyond its half taken up; a mover or
    an unknown velocity leaves all of it). offset = own centre - neighbour centre (..., 2); returns
    the unit normal (..., 2) and this robot's allowed closing speed (...).
    """
    distance = np.linalg.norm(offset, axis=-1)
    normal = offset / np.maximum(distance, 1e-9)[..., None]
    total = np.maximum(distance - reach, 0.0) / tau
    other = np.sum(normal * np.where(np.isnan(vel), 0.0, vel), axis=-1) + velocity_error
    shared = 0.5 * total - np.maximum(other - 0.5 * total, 0.0)
    allowed = np.where(coop & ~bad_vel, shared, total - np.maximum(other, 0.0))
    allowed = np.where(bad_vel, total - unknown_speed, allowed)
    return normal, allowed


def least_violating(candidates: np.ndarray, coef: np.ndarray, rhs: np.ndarray, wall_coef: np.ndarray,
                    wall_rhs: np.ndarray) -> np.ndarray:
    """(n,) index of the candidate input (n, c, 2) that keeps the walls best, then every row best.

    A static obstacle never moves towards the robot, so an input that keeps every wall row exists
    whenever the walls alone allow one; among those (or those that break the walls least) the one
    that maximises the smallest slack of all rows (robots and walls) wins. Rows (n, r, 2), (n, r).
    """
    with np.errstate(invalid="ignore"):
        robots = np.einsum("nck,nrk->ncr", candidates, coef) - rhs[:, None, :]
        walls = np.einsum("nck,nrk->ncr", candidates, wall_coef) - wall_rhs[:, None, :]
    wall_worst = np.minimum(np.min(walls, axis=2, initial=np.inf), 0.0)
    worst = np.minimum(np.min(robots, axis=2, initial=np.inf), np.min(walls, axis=2, initial=np.inf))
    keeps_walls = wall_worst >= np.max(wall_worst, axis=1, keepdims=True) - 1e-12
    index: np.ndarray = np.argmax(np.where(keeps_walls, worst, -np.inf), axis=1)
    return index


def give_way_lines(vel: np.ndarray, headings: np.ndarray) -> np.ndarray:
    """(..., 2) unit line along which each neighbour comes: its velocity, or its heading while it
    stands (NaN when that is unknown)."""
    speed = np.linalg.norm(vel, axis=-1, keepdims=True)
    facing = np.stack([np.cos(headings), np.sin(headings)], axis=-1)
    line: np.ndarray = np.where(speed > MOVING, vel / np.maximum(speed, 1e-12), facing)
    return line


def stopping_horizon(body: RobotBody, period: float, lag: float) -> float:
    """tau = R w_max / a_max + lag: time to brake from top wheel speed, plus the actuation lag.

    Braking proportionally (every wheel speed scaled towards 0 by the largest step the torque cap
    allows, a dt / R on the fastest wheel) shrinks every component of the controlled point's
    velocity by the same fraction, at least dt / (R w_max / a) per period. A row that lets the
    margin shrink by at most the fraction dt / tau per period therefore stays satisfiable by
    braking for every neighbour at once when tau >= R w_max / a; the lag adds the time the
    wheels keep their old speed after a new command.
    """
    return body.wheel_radius * body.max_wheel_speed / body.max_acceleration + lag


def sensed_points(obs: Observation) -> np.ndarray:
    """Everything sensed around the robot as points: neighbour centres, nearest obstacle points."""
    if obs.obstacles is None or len(obs.obstacles) == 0:
        return obs.neighbor_positions
    return np.vstack([obs.neighbor_positions, obs.obstacles.closest(obs.pose[:2])[0]])


def held_time(held_s: np.ndarray | float, held: np.ndarray | bool, period: float) -> np.ndarray:
    """The time a robot counts as held back, after a period held (grows to JAM_RAMP_S) or free (runs
    down, JAM_UNWIND times faster above HELD_RAMP_S)."""
    held_s = np.asarray(held_s, dtype=float)
    down = np.where(held_s > HELD_RAMP_S, JAM_UNWIND * period, period)
    result: np.ndarray = np.where(held, np.minimum(held_s + period, JAM_RAMP_S), np.maximum(held_s - down, 0.0))
    return result


def held_swing(held_s: np.ndarray | float, tie_angle: np.ndarray | float, jam_angle: np.ndarray | float
               ) -> tuple[np.ndarray, np.ndarray]:
    """(floor on the blocking weight, extra swing in rad) of a robot held back for held_s seconds.

    The weight floor ramps to 1 over HELD_RAMP_S (the swing reaches tie_break_angle); then the swing
    grows on to jam_angle by JAM_RAMP_S. A ring of robots jammed side by side (none ahead of another)
    cannot turn while each still aims partly inwards: its gaps are too small for the share rule to
    let a robot follow the one ahead. Aiming past 90 degrees from the goal, outwards, widens the ring
    until it turns. Once free, the held time runs down only 1.5 times as fast as it grew, so the
    turn carries on a while (dropping the extra swing at once made circle_15 slower, 25-32 s;
    letting it run down as slowly as it grew flung a few robots of larger rings far out: 24-30
    robots, makespans up by a quarter; 1.5 times: up by 7 %).
    The extra swing is for jams of cooperative robots in open space only. With a mover (or a robot
    running another rule) in range, aiming away from the goal led a robot into a mover's way
    (pedestrians: one contact the robot was to blame for). On a map with obstacles the route,
    replanned round blocking robots, and the passage rule resolve jams; swinging out there broke
    the queue at a door (doorway over 5 seeds: 49 +- 3 s without it, 59 +- 11 s with it).
    """
    held_s = np.asarray(held_s, dtype=float)
    floor = np.minimum(held_s / HELD_RAMP_S, 1.0)
    extra = np.maximum(np.asarray(jam_angle) - np.asarray(tie_angle), 0.0) * np.clip(
        (held_s - HELD_RAMP_S) / (JAM_RAMP_S - HELD_RAMP_S), 0.0, 1.0)
    return floor, extra


def detour_goal(obs: Observation, cfg: dict[str, Any], r_eff: float, held: float | np.ndarray = 0.0,
                target: np.ndarray | None = None, jam: float | np.ndarray = 0.0) -> np.ndarray:
    """The goal the CLF aims at: `target` (default the goal), swung right around X_p while something blocks ahead.

    Blockers are the sensed robots and movers, and the nearest points of the sensed obstacles.

    Blocking weight of neighbour j: (distance closeness) x (bearing closeness to the heading) x
    (nearer than the goal), each ramping linearly from 0 to 1, so the swing changes continuously.
    `held` in [0, 1] is a floor on the weight: how long the robot has been held back by its
    safety rows (a ring of robots jammed side by side has no blocker ahead, yet must turn).
    """
    goal = obs.goal if target is None else target
    blockers = sensed_points(obs)
    if cfg["tie_break"] == "none" or len(blockers) == 0:
        return goal
    # "ahead" is towards the goal, not along the heading: a swing that depended on the heading
    # would move as the robot turns and feed back into the turn (an oscillation, seen in MuJoCo
    # once the wheels' reach per period is limited)
    to_goal = goal - obs.pose[:2]
    heading = to_goal / max(float(np.linalg.norm(to_goal)), 1e-9)
    offset = blockers - obs.pose[:2]
    dist = np.maximum(np.linalg.norm(offset, axis=1), 1e-9)
    reach = cfg["tie_break_range"]
    near = np.clip((reach - dist) / max(reach - r_eff, 1e-9), 0.0, 1.0)
    ahead = np.clip((offset @ heading / dist - BLOCKING_COS) / (1 - BLOCKING_COS), 0.0, 1.0)
    # a robot beyond the goal is not in the way
    before_goal = np.clip((np.linalg.norm(goal - obs.pose[:2]) - dist) / r_eff, 0.0, 1.0)
    angle = -cfg["tie_break_angle"] * max(float(np.max(near * ahead * before_goal)), float(held)) - float(jam)
    if angle == 0.0:
        return goal
    point = kinematics.lookahead_point(obs.pose, cfg["lookahead"])
    c, s = np.cos(angle), np.sin(angle)
    swung: np.ndarray = point + np.array([[c, -s], [s, c]]) @ (goal - point)
    return swung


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
        self.paper = config["preset"] == "paper"
        horizon = config["horizon"]
        if self.paper and horizon is None:
            horizon = period
        lag = config["actuation_lag"] if config["actuation_lag"] is not None else period
        if horizon is None:
            horizon = stopping_horizon(body, period, lag)
        self.horizon = horizon
        self.margin_rate = min(period / horizon, 1.0)  # share of the distance margin one step may use
        # default preset without a set horizon: tau from the speeds now (see `speed_horizon`)
        self.speed_dependent = not self.paper and config["horizon"] is None
        self.lag = lag
        # actuation: wheel-speed change one control period allows (torque cap / max_acceleration)
        self.wheel_step = np.inf if self.paper else body.max_acceleration * period / body.wheel_radius
        self.avoid_lookahead = (config["avoid_lookahead"] if config["avoid_lookahead"] is not None
                                else config["lookahead"] / 2)
        self.neighbor_acceleration = (config["max_neighbor_acceleration"] if config["max_neighbor_acceleration"]
                                      is not None else body.max_acceleration)
        self.unknown_speed = (config["max_neighbor_speed"] if config["max_neighbor_speed"] is not None
                              else body.max_wheel_speed * body.wheel_radius)
        self.capacity = config["max_neighbors"]
        self.obstacle_capacity = 2 * config["max_obstacles"]  # a centre row and a look-ahead row
        self.obstacle_clearance = body.body_radius + config["obstacle_margin"]
        rows = FIRST_AVOID + self.capacity + self.obstacle_capacity
        pattern = np.zeros((rows, 3), dtype=bool)
        pattern[ROW_CLF] = True
        pattern[ROW_WHEEL_R, :2] = pattern[ROW_WHEEL_L, :2] = True
        pattern[ROW_SLACK, 2] = True
        pattern[ROW_TURN, 1] = True
        pattern[FIRST_AVOID:, :2] = True  # robot rows, then obstacle rows
        self.pattern = pattern
        self._qp: QPWorkspace | None = None  # set up on first use (the reference path only)
        self.slack_cost = config["slack_weight"]
        self.reset()

    def reset(self) -> None:
        self.u_prev = np.zeros(2)
        self.first_step = True
        self.stuck_s = 0.0
        self.turn_band = (-np.inf, np.inf)
        self.held_s = 0.0  # time the safety rows have kept the CLF from being met (decays when free)
        self.retreat_s = 0.0
        self.best_distance = np.inf
        self.route: Route | None = None
        self.giving_way = False  # stepping aside from its goal for a robot coming at it
        self.replanned_s = 0.0  # time left on a route replanned round blocking robots
        rho = self.passage_rho
        self.passage_rule = None if rho is None else passages.PassageRule(rho, self.config["lookahead"], self.period)
        self._alone: MaClfQpBatch | None = None  # decides for this robot alone (decide() outside a group)

    @classmethod
    def check_robot(cls, robot: RobotSpec) -> tuple[str, str] | None:
        return goal_wider_than_lookahead(robot)

    def at_goal(self, obs: Observation) -> bool:
        """Whether the CLF is satisfied (the look-ahead point inside its ellipse)."""
        point = kinematics.lookahead_point(obs.pose, self.config["lookahead"])
        return clf(point, obs.goal, clf_axes(obs.goal_axes, self.config["lookahead"]))[0] <= 0.0

    # -- wheels ---------------------------------------------------------------------------------

    def wheel_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Wheel speeds (right, left) reachable within one period from the previous command."""
        w = self.geo.max_wheel_speed
        prev = np.array([(self.u_prev[0] + self.u_prev[1]) / 2, (self.u_prev[0] - self.u_prev[1]) / 2])
        return np.maximum(prev - self.wheel_step, -w), np.minimum(prev + self.wheel_step, w)

    def brake_input(self) -> np.ndarray:
        """The previous command scaled towards 0 as far as one period allows (same direction of motion)."""
        if not np.isfinite(self.wheel_step):
            return np.zeros(2)
        u = self.u_prev
        fastest = max(abs(u[0] + u[1]), abs(u[0] - u[1])) / 2
        scale = max(0.0, 1.0 - self.wheel_step / fastest) if fastest > 0 else 0.0
        return scale * u

    def speed_horizon(self, fastest: np.ndarray) -> np.ndarray:
        """tau(v) = v / a + dt + lag, v the fastest wheel's rim speed of the faster robot of the pair.

        Proportional braking cuts every wheel speed by the fraction a dt / (R w_fast) a period,
        so a row allowing the margin to shrink by dt / tau a period stays satisfiable when
        tau >= R w_fast / a; the extra dt covers the speed the next command may add, the lag the
        wheels' delay. Both robots of a pair measure both speeds, so they use the same tau. At top
        speed this is the fixed `stopping_horizon` + dt.
        """
        if not self.speed_dependent:
            return np.full(np.shape(fastest), self.horizon)
        # never below this robot's own top-speed stopping horizon (measured: the speed-only tau let
        # slow pairs near a parked robot close too fast, a pair 6 cm inside r in MuJoCo)
        tau: np.ndarray = np.maximum(np.asarray(fastest) / self.body.max_acceleration + self.period + self.lag,
                                     self.horizon)
        return tau

    def turn_limit(self, obs: Observation, aim: np.ndarray) -> tuple[float, float]:
        """Band of u2 (= L omega / R): never turn towards the aim faster than the wheels can stop in time.

        The CLF is myopic: with the slack's linear penalty it spins at full rate towards an aim
        off to the side, and with the wheels' reach limited to a dt / R a period it cannot stop
        when aligned, overshoots and spins back (a limit cycle, seen in MuJoCo). Braking the yaw
        rate at omega' = 2 a / L stops within the remaining heading error e when
        |omega| <= sqrt(2 omega' |e|); the band never excludes what one period can reach.
        """
        if self.paper:
            return -np.inf, np.inf
        offset = aim - obs.pose[:2]
        error = float(kinematics.wrap_angle(np.arctan2(offset[1], offset[0]) - obs.pose[2]))
        if abs(error) > np.pi / 2:  # the aim is behind: the CLF reverses rather than spins
            return -np.inf, np.inf
        yaw_accel = 2 * self.body.max_acceleration / self.geo.track_width
        prev = kinematics.paper_inputs_to_unicycle(self.u_prev[0], self.u_prev[1], self.geo.wheel_radius,
                                                   self.geo.track_width)[1]
        reachable = abs(float(prev)) - yaw_accel * self.period
        limit = max(np.sqrt(2 * yaw_accel * abs(error)), reachable) * self.geo.track_width / self.geo.wheel_radius
        return (-np.inf, limit) if error >= 0 else (-limit, np.inf)

    def own_rim_speed(self, obs: Observation) -> float:
        """R max(|w_r|, |w_l|) = |v| + |omega| L / 2, measured (or the previous command)."""
        half = self.geo.track_width / 2
        if np.isfinite(obs.yaw_rate) and np.all(np.isfinite(obs.velocity)):
            v = float(obs.velocity @ np.array([np.cos(obs.pose[2]), np.sin(obs.pose[2])]))
            return abs(v) + abs(obs.yaw_rate) * half
        v_cmd, omega = kinematics.paper_inputs_to_unicycle(self.u_prev[0], self.u_prev[1], self.geo.wheel_radius,
                                                           self.geo.track_width)
        return float(abs(v_cmd) + abs(omega) * half)

    # -- decision -------------------------------------------------------------------------------

    @property
    def qp(self) -> QPWorkspace:
        """The reference path's OSQP workspace: 1/2 z'Pz = u1^2 + u2^2, and a tiny quadratic on the slack
        for strict convexity."""
        if self._qp is None:
            self._qp = QPWorkspace(np.diag([2.0, 2.0, 1e-6]), self.pattern)
        return self._qp

    @property
    def batched(self) -> bool:
        """Decided by the vectorised `MaClfQpBatch` (preset default, solver exact)."""
        return not self.paper and self.config["solver"] == "exact"

    @classmethod
    def group(cls, controllers: Sequence[Controller]) -> GroupDecider:
        from mjnav.controllers.ma_clf_qp_batch import MaClfQpBatch

        rows = np.array([isinstance(c, MaClfQp) and c.batched for c in controllers], dtype=bool)
        together = [c for c in controllers if isinstance(c, MaClfQp) and c.batched]
        if rows.all():
            return MaClfQpBatch(together)
        alone = EachAlone([c for c, batched in zip(controllers, rows, strict=True) if not batched])
        if not rows.any():
            return alone
        return Split([(np.flatnonzero(rows), MaClfQpBatch(together)), (np.flatnonzero(~rows), alone)])

    def decide(self, obs: Observation) -> Decision:
        """This robot's decision: the vectorised path for a group of one, or the reference."""
        if not self.batched:
            return self.reference_decide(obs)
        if self._alone is None:
            from mjnav.controllers.ma_clf_qp_batch import MaClfQpBatch

            self._alone = MaClfQpBatch([self])
        return self._alone.decide(Observations.stack([obs]))[0].robot(0)

    def reference_decide(self, obs: Observation) -> Decision:
        """The per-robot implementation with OSQP: the reference the vectorised path is tested against."""
        cfg, geo = self.config, self.geo
        # the default preset's avoidance point may sit closer to the centre than the CLF's look-ahead point
        p0, jac, r_eff = propagation(obs, cfg, geo, self.period, None if self.paper else self.avoid_lookahead)
        # the tie-break judges closeness against the CLF point's radius r + l in both presets
        aim = self.aim(obs, cfg["safety_radius"] + (cfg["lookahead"] if cfg["avoid_point"] == "lookahead" else 0.0))
        axes = clf_axes(obs.goal_axes, cfg["lookahead"])
        self.turn_band = self.turn_limit(obs, aim)
        lg_h, clf_rhs, _ = clf_row(obs.pose, aim, axes, cfg, geo)
        q = np.array([0.0, 0.0, self.slack_cost])
        if self.paper:
            now, others, clearance = self.nearest(obs, p0)
            reach = clearance + (r_eff - cfg["safety_radius"])  # + l for the look-ahead point
            # Algorithm 1, line 3: the very first solve has no avoidance constraints.
            if self.first_step:
                others, reach = others[:0], reach[:0]
            margin = np.maximum(np.linalg.norm(p0 - now[: len(others)], axis=1) - reach, 0.0)
            bound = reach + (1.0 - self.margin_rate) * margin
            unknown = 0
        else:
            fixed, unknown, blind = self.reciprocal_rows(obs, p0, jac, r_eff)
            if blind:  # a neighbour at an unknown place: brake as hard as the wheels allow
                self.first_step = False
                return self.command(self.brake_input(), RELAXED, 0.0, 0, 0.0, unknown)
        self.first_step = False
        walls = self.obstacle_rows(obs, p0, jac)

        u_lin: np.ndarray = self.u_prev
        solved: np.ndarray | None = None
        x: np.ndarray | None = None
        total_us, iterations = 0.0, 0
        for iteration in range(1, (cfg["scp_iterations"] if self.paper else 1) + 1):
            iterations = iteration
            rows = avoidance_rows(p0, jac, others, u_lin, bound) if self.paper else fixed
            result = self.qp.solve(*self.assemble(lg_h, clf_rhs, rows, walls), q)
            total_us += result.run_time_us
            if not result.solved:
                break
            x, solved = result.x, result.x[:2]
            moved = np.linalg.norm(solved - u_lin)
            u_lin = solved
            if moved < cfg["scp_tolerance"]:
                break
        status: Status = SOLVED
        if solved is None and self.paper:
            status, x, extra_us = self.fallback(lg_h, clf_rhs, p0, jac, others, bound, walls, q)
            total_us += extra_us
        elif solved is None:
            status, x, extra_us = self.fallback_rows(lg_h, clf_rhs, fixed, walls, q)
            total_us += extra_us
        assert x is not None  # set by the last solve or by the fallback
        slack = float(max(x[2], 0.0))
        if not self.paper:  # held back: the CLF is not met because a robot row binds
            coef, rhs = fixed
            binding = len(rhs) > 0 and bool(np.any(coef @ x[:2] <= rhs + HELD_TOLERANCE))
            held = binding and slack > HELD_SLACK
            self.held_s = float(held_time(self.held_s, held, self.period))
        return self.command(x[:2], status, total_us, iterations, slack, unknown)

    def command(self, u: np.ndarray, status: Status, solve_us: float, iterations: int, slack: float,
                unknown: int) -> Decision:
        u = self.limit(u)
        self.u_prev = u
        v, omega = kinematics.paper_inputs_to_unicycle(u[0], u[1], self.geo.wheel_radius, self.geo.track_width)
        return Decision(float(v), float(omega), status, solve_us, iterations, slack, unknown)

    def reciprocal_rows(self, obs: Observation, p0: np.ndarray, jac: np.ndarray, r_eff: float
                        ) -> tuple[tuple[np.ndarray, np.ndarray], int, bool]:
        """Default preset: one avoidance row per sensed neighbour, coef . u >= rhs.

        Both robots of a pair constrain the same distance d = |X_i - X_j| between their avoidance
        points (the look-ahead point of each, from the sensed heading; a mover's centre), which
        must stay >= reach = clearance + l_i + l_j (so the centres stay >= clearance apart). With
        m = d - reach the pair's total closing speed may be at most S = m / tau (tau the stopping
        horizon), which braking can always keep up with (see `stopping_horizon`). Closing speeds
        now: own s_i = -n . V_i (previous command), neighbour's s_j = n . V_j (sensed).
          - cooperative neighbour (after Wang, Ames, Egerstedt 2017: each takes half):
            s_i' <= S / 2 - max(s_j - S / 2, 0) + lent_j, lent_j the retreat of a neighbour moving
            away that it cannot undo in time (no ratchet); one coming faster than its half makes
            this robot give way (reciprocity="split": s_i' <= s_i + (S - s_i - s_j) / 2 with firm
            closing speeds);
          - mover (non-cooperative): s_i' <= S - max(s_j, 0), all of the responsibility;
          - velocity unknown (NaN): s_j = max_neighbor_speed, all of the responsibility.
        Row: d + n . (x~_i(u) - X_i) >= d - dt s_i', the distance linearised at the current
        geometry, along the normal n both robots of the pair share. The true distance is convex
        in the pair's relative displacement, so if both rows hold the pair's distance after the
        step is at least d - dt (s_i' + s_j') >= d - dt S. (Linearising at the previous solution
        instead, as the paper does, credits each robot with the second-order gain of its own
        sideways motion; two robots driving side by side both claim it and creep together,
        measured 1-3 mm per step at 20 Hz.) Returns ((coef, rhs), unknown readings, blind).
        """
        now, vel, clearance, coop, heading, rate, age = self.nearest_all(obs, p0)
        # a reading `age` old: carried forward at its velocity; what it may have done meanwhile
        # (braking or accelerating at most a, the declared errors) widens the reach
        known = np.all(np.isfinite(vel), axis=1)
        now = now + np.where(known[:, None], vel * age[:, None], 0.0)
        slop = (obs.position_error + obs.velocity_error * age + 0.5 * self.body.max_acceleration * age**2
                + np.where(known, 0.0, self.unknown_speed * age))
        bad_pos = ~np.all(np.isfinite(now), axis=1)
        lookahead = r_eff - self.config["safety_radius"]  # own avoidance point (0: the centre)
        has_heading = np.isfinite(heading)
        # a robot with a heading but no yaw rate: its point's velocity is unknown
        bad_vel = (~np.all(np.isfinite(vel), axis=1) | (has_heading & ~np.isfinite(rate) & (lookahead > 0))) & ~bad_pos
        unknown = int(np.sum(bad_pos | bad_vel))
        if bad_pos.any():
            return (np.empty((0, 2)), np.empty(0)), unknown, True
        theta = np.where(has_heading, heading, 0.0)
        ahead = np.column_stack([np.cos(theta), np.sin(theta)])
        across = np.column_stack([-np.sin(theta), np.cos(theta)])
        l_j = np.where(has_heading, lookahead, 0.0)
        points = now + l_j[:, None] * ahead
        spin = l_j * np.where(np.isfinite(rate), rate, 0.0)  # the point's speed across the heading
        point_vel = np.where(bad_vel[:, None], 0.0, vel + spin[:, None] * across)
        reach = clearance + lookahead + l_j + slop
        offset = p0 - points
        d = np.linalg.norm(offset, axis=1)
        normal = offset / np.maximum(d, 1e-9)[:, None]
        their_rim = np.linalg.norm(np.where(bad_vel[:, None], 0.0, vel), axis=1) + \
            np.abs(np.where(np.isfinite(rate), rate, 0.0)) * self.geo.track_width / 2
        their_rim = np.where(bad_vel, self.unknown_speed, their_rim)
        tau = self.speed_horizon(np.maximum(self.own_rim_speed(obs), their_rim))
        total = np.maximum(d - reach, 0.0) / tau  # S: the pair's closing speed allowed
        own = -(normal @ self.own_point_velocity(obs, jac))
        other = np.sum(normal * point_vel, axis=1) + obs.velocity_error  # its closing speed, worst case
        if self.config["reciprocity"] == "split":
            # both robots of the pair compute the same two figures, so the halves add up to S
            own_firm = self.firm_closing(own, obs.velocity[None], np.array([obs.yaw_rate]), lookahead, 0.0)
            other_firm = self.firm_closing(other, vel, rate, l_j, age)
            shared = 0.5 * (total + own_firm - other_firm)
        else:  # "share": half of S, and the neighbour's closing beyond its half
            # plus what a neighbour moving away lends: the part of its retreat it cannot undo in time
            lent = np.maximum(-self.firm_closing(other, vel, rate, l_j, age), 0.0)
            shared = 0.5 * total - np.maximum(other - 0.5 * total, 0.0) + lent
        allowed = np.where(coop & ~bad_vel, shared, total - np.maximum(other, 0.0))
        allowed = np.where(bad_vel, total - self.unknown_speed, allowed)
        # started (or pushed) inside the points' reach: the points no longer keep the centres apart
        direction = normal @ jac
        inside = d < reach
        if inside.any():
            centre_normal, centre_allowed = centre_guard(obs.pose[:2] - now, vel, clearance + slop, tau, coop, bad_vel,
                                                         self.unknown_speed, obs.velocity_error)
            allowed = np.where(inside, centre_allowed, allowed)
            direction = np.where(inside[:, None], centre_normal @ self.centre_jacobian(obs), direction)
        return unit_rows(direction, -self.period * allowed), unknown, False

    def centre_jacobian(self, obs: Observation) -> np.ndarray:
        """(2, 2) how the paper inputs move the robot's centre over one period."""
        g = kinematics.input_matrix(obs.pose[2], self.geo.wheel_radius, self.geo.track_width)
        centre_jac: np.ndarray = self.period * kinematics.point_jacobian(obs.pose[2], 0.0) @ g
        return centre_jac

    def firm_closing(self, closing: np.ndarray | float, vel: np.ndarray, rate: np.ndarray,
                     lookahead: np.ndarray | float, age: np.ndarray | float) -> np.ndarray:
        """A robot's closing speed as far as it holds whatever it decides: moving away counts only
        as much as it cannot undo within the reading's age and the next period.

        Its avoidance point's velocity V = v h + l omega h_perp changes at most at
        A = a (1 + 2 l / L) + |v omega| + l omega^2 (a = max_neighbor_acceleration, L this robot's
        track width), so a point moving away at w still moves away at max(w - A (age + dt), 0).
        A robot spinning on the spot thus lends nothing (its point turns with it), one driving
        away does; an unknown yaw rate lends nothing. Closing speeds count in full.
        """
        closing = np.asarray(closing, dtype=float)
        known = np.isfinite(rate) & np.all(np.isfinite(vel), axis=1)
        rate, speed = np.where(known, rate, 0.0), np.where(known, np.linalg.norm(np.nan_to_num(vel), axis=1), 0.0)
        change = np.where(known, self.neighbor_acceleration * (1 + 2 * np.asarray(lookahead) / self.geo.track_width)
                          + speed * np.abs(rate) + np.asarray(lookahead) * rate**2, np.inf)
        away = np.nan_to_num(np.maximum(-closing - change * (np.asarray(age) + self.period), 0.0), nan=0.0)
        firm: np.ndarray = np.where(closing >= 0, closing, -away)
        return firm

    def own_point_velocity(self, obs: Observation, jac: np.ndarray) -> np.ndarray:
        """Velocity of the own avoidance point: measured (linear velocity and yaw rate) when known.

        The neighbour's share is computed from what it measures of us, so using the same measured
        state here makes the two halves add up to the pair's slack even while the wheels lag the
        command; without a measured yaw rate, the previous command stands in.
        """
        if np.isfinite(obs.yaw_rate) and np.all(np.isfinite(obs.velocity)):
            yaw, l_a = obs.pose[2], self.avoid_lookahead if self.config["avoid_point"] == "lookahead" else 0.0
            return obs.velocity + l_a * obs.yaw_rate * np.array([-np.sin(yaw), np.cos(yaw)])
        return (jac @ self.u_prev) / self.period

    def nearest_all(self, obs: Observation, p0: np.ndarray) -> tuple[np.ndarray, ...]:
        """Sensed neighbours (at most max_neighbors, nearest first; unknown positions always kept)."""
        now, vel = obs.neighbor_positions, obs.neighbor_velocities
        k = len(now)
        clearance = (obs.neighbor_clearance if obs.neighbor_clearance is not None
                     else np.full(k, self.config["safety_radius"]))
        coop = (np.asarray(obs.neighbor_cooperative, dtype=bool) if obs.neighbor_cooperative is not None
                else np.ones(k, dtype=bool))
        heading = obs.neighbor_headings if obs.neighbor_headings is not None else np.full(k, np.nan)
        rate = obs.neighbor_yaw_rates if obs.neighbor_yaw_rates is not None else np.full(k, np.nan)
        age = obs.neighbor_age if obs.neighbor_age is not None else np.zeros(k)
        fields: list[np.ndarray] = [now, vel, clearance, coop, heading, rate, age]
        if k > self.capacity:
            dist = np.linalg.norm(now - p0, axis=1)
            order = np.argsort(np.where(np.isfinite(dist), dist, -1.0))[: self.capacity]
            fields = [x[order] for x in fields]
        return tuple(fields)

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
        arrived = self.at_goal(obs)
        if arrived or self.giving_way:
            aside = self.give_way(obs)
            near_goal = np.linalg.norm(obs.goal - obs.pose[:2]) < GIVE_WAY_STEP + max(obs.goal_axes)
            self.giving_way = aside is not None and bool(near_goal)
            if aside is not None:
                return aside
        route = self.route_of(obs)
        if route is not None and self.replanned_s > 0:
            self.replanned_s -= self.period
            if self.replanned_s <= 0:  # the jam may have cleared: back to the route on the map alone
                route.restore()
                self.best_distance = np.inf
        position = obs.pose[:2]
        on_route = route is not None and route.reachable(position)
        # progress is measured along the route: a detour around a wall moves away from the goal
        distance = route.cost_to_go(position) if route is not None and on_route else float(
            np.linalg.norm(obs.goal - position))
        target = route.target(position) if route is not None and on_route else obs.goal
        at_passage, wait = self.passage_wait(obs, route) if route is not None and on_route else (False, None)
        target = target if wait is None else wait
        alone = len(obs.neighbor_ids) == 0 and (obs.obstacles is None or len(obs.obstacles) == 0)
        if distance < self.best_distance - PROGRESS_STEP or alone or arrived:
            self.best_distance, self.stuck_s = min(distance, self.best_distance), 0.0
        elif cfg["deadlock_patience"] > 0:
            self.stuck_s += self.period * (YIELD_PATIENCE_RATE if wait is not None else 1.0)
            if self.stuck_s >= self.patience:
                self.stuck_s, self.retreat_s = 0.0, cfg["retreat_time"]
                if route is not None and len(obs.neighbor_positions):
                    # blocked for long by robots: prefer another way round them, if there is one
                    route.replan(obs.neighbor_positions[np.all(np.isfinite(obs.neighbor_positions), axis=1)],
                                 cfg["safety_radius"])
                    self.replanned_s = REPLAN_HOLD_S
                    self.best_distance = np.inf
                return self.retreat_point(obs)
        # at a passage the passage rule breaks the symmetry; a swing would only aim at its walls
        held, jam = (0.0, 0.0) if at_passage else held_swing(self.held_s, cfg["tie_break_angle"], cfg["jam_angle"])
        movers_near = obs.neighbor_cooperative is not None and not np.all(obs.neighbor_cooperative)
        if route is not None or movers_near:  # see `held_swing`: open space, cooperative robots only
            jam = 0.0
        return detour_goal(obs, cfg, r_eff, held, target, jam)

    def give_way(self, obs: Observation) -> np.ndarray | None:
        """A robot on its goal steps aside, off the line of a robot coming at it; None: stay.

        With each robot of a pair taking half of the allowed closing speed, a robot standing on
        its goal is never made to move by the rows alone, and one whose way it blocks could only
        creep up to it; so the robot on its goal aims half a metre off the other's line, and keeps
        doing so while that robot still comes at it and it is within half a metre of its goal
        set; then the CLF brings it back. A robot standing close and facing it counts as coming
        along its heading: it may be pinned there, by a wall behind it, with its way through here.
        """
        coop = (np.ones(len(obs.neighbor_ids), dtype=bool) if obs.neighbor_cooperative is None
                else np.asarray(obs.neighbor_cooperative, dtype=bool))
        pos, vel = obs.neighbor_positions[coop], obs.neighbor_velocities[coop]
        known = np.all(np.isfinite(pos), axis=1) & np.all(np.isfinite(vel), axis=1)
        pos, vel = pos[known], vel[known]
        if len(pos) == 0:
            return None
        offset = obs.pose[:2] - pos
        gap = np.maximum(np.linalg.norm(offset, axis=1), 1e-9)
        headings = (np.full(len(obs.neighbor_ids), np.nan) if obs.neighbor_headings is None
                    else np.asarray(obs.neighbor_headings, dtype=float))[coop][known]
        line_of = give_way_lines(vel, headings)
        closing = np.sum(vel * offset, axis=1) / gap
        # coming at it, or standing close and facing it (it may be what keeps that robot stuck)
        facing = (np.linalg.norm(vel, axis=1) <= MOVING) & (np.nan_to_num(np.sum(line_of * offset, axis=1) / gap,
                                                                          nan=-1.0) > BLOCKING_COS)
        coming = ((closing > MOVING) | facing) & (gap < self.config["safety_radius"] + GIVE_WAY_RANGE)
        if not coming.any():
            return None
        k = int(np.argmin(np.where(coming, gap, np.inf)))
        line = line_of[k]
        side = offset[k] - (offset[k] @ line) * line
        norm = float(np.linalg.norm(side))
        side = side / norm if norm > 1e-6 else np.array([line[1], -line[0]])  # dead ahead: to its right
        for candidate in (obs.pose[:2] + GIVE_WAY_STEP * side, obs.pose[:2] - GIVE_WAY_STEP * side):
            if obs.static_map is None or obs.static_map.distance(candidate)[0] >= self.obstacle_clearance:
                aside: np.ndarray = candidate
                return aside
        return None  # walls on both sides: stay (the rows still keep it safe)

    def passage_wait(self, obs: Observation, route: Route) -> tuple[bool, np.ndarray | None]:
        """Whether a narrow stretch lies ahead, and what to aim at while a robot from the other side
        has it first (None: go); see `mjnav.passages`."""
        if self.passage_rule is None:
            return False, None
        coop = (np.ones(len(obs.neighbor_ids), dtype=bool) if obs.neighbor_cooperative is None
                else np.asarray(obs.neighbor_cooperative, dtype=bool))
        return self.passage_rule.aim(route, obs.pose, obs.neighbor_positions[coop], obs.neighbor_velocities[coop])

    @property
    def passage_rho(self) -> float | None:
        """Radius of the disc two robots need to pass abreast on the route grid; None: no passage rule."""
        cfg = self.config
        if cfg["passage"] == "none" or cfg["route"] == "none" or self.paper:
            return None
        l_a = self.avoid_lookahead if cfg["avoid_point"] == "lookahead" else 0.0
        return passages.passing_rho(self.obstacle_clearance + cfg["route_margin"], cfg["safety_radius"], l_a)

    def route_of(self, obs: Observation) -> Route | None:
        """The route to the goal on the robot's static map (planned once per goal); None without one."""
        cfg = self.config
        if cfg["route"] == "none" or obs.static_map is None or len(obs.static_map) == 0:
            return None
        if self.route is None or not np.array_equal(self.route.goal, obs.goal):
            self.route = Route(obs.static_map, obs.pose[:2], obs.goal, self.obstacle_clearance + cfg["route_margin"],
                               cfg["route_resolution"], cfg["route_lookahead"])
        return self.route

    def retreat_point(self, obs: Observation) -> np.ndarray:
        blockers = sensed_points(obs)
        if len(blockers) == 0:
            return obs.goal
        nearest = blockers[np.argmin(np.linalg.norm(blockers - obs.pose[:2], axis=1))]
        away = obs.pose[:2] - nearest
        point: np.ndarray = obs.pose[:2] + away / max(np.linalg.norm(away), 1e-9)
        return point

    def nearest(self, obs: Observation, p0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Neighbour centres now, propagated one period, and their clearances; at most max_neighbors."""
        now, vel, clearance = self.nearest_all(obs, p0)[:3]
        return now, now + self.period * vel, clearance

    def obstacle_rows(self, obs: Observation, p0: np.ndarray, jac: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Supporting half-planes of the nearest sensed obstacles, for the centre and for X_p.

        n . (x~(u) - q) >= bound, q the closest footprint point, x~ the point after one period,
        clearance body radius + obstacle_margin for both points. The centre row keeps the body
        clear in any direction; the look-ahead row keeps the robot from turning its nose into
        a wall faster than its wheels can brake. The step may use up the margin m = dist -
        clearance at the rate dt/horizon (paper), or at most dt S with S the braking speed of the
        whole margin (default: the obstacle does not move, the robot takes all of it).
        Returns (coef, rhs): rows coef . u >= rhs.
        """
        if obs.obstacles is None or len(obs.obstacles) == 0:
            return np.empty((0, 2)), np.empty(0)
        points = [(obs.pose[:2], self.centre_jacobian(obs))]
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
            margin = np.maximum(dist - clearance, 0.0)
            rate = self.margin_rate if self.paper else min(self.period / float(
                self.speed_horizon(np.array(self.own_rim_speed(obs)))), 1.0)
            bound = clearance + (1.0 - rate) * margin
            coef, rhs = unit_rows(normal @ point_jac, bound - dist)
            coefs.append(coef)
            rhss.append(rhs)
        return np.vstack(coefs), np.concatenate(rhss)

    def assemble(self, lg_h: np.ndarray, clf_rhs: float, rows: tuple[np.ndarray, np.ndarray],
                 walls: tuple[np.ndarray, np.ndarray], relaxed_at: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """QP data. `relaxed_at`: lower each wall row to what that input achieves, soften the CLF."""
        coef, rhs = rows
        m = FIRST_AVOID + self.capacity + self.obstacle_capacity
        A = np.zeros((m, 3))
        lower, upper = np.full(m, -np.inf), np.full(m, np.inf)
        scale = max(float(np.linalg.norm(lg_h)), 1e-12)
        A[ROW_CLF] = [*(lg_h / scale), -1.0]
        upper[ROW_CLF] = clf_rhs / scale
        A[ROW_WHEEL_R, :2] = [0.5, 0.5]  # w_r = (u1 + u2) / 2
        A[ROW_WHEEL_L, :2] = [0.5, -0.5]  # w_l = (u1 - u2) / 2
        lower[ROW_WHEEL_R:ROW_SLACK], upper[ROW_WHEEL_R:ROW_SLACK] = self.wheel_box()
        A[ROW_SLACK, 2], lower[ROW_SLACK] = 1.0, 0.0
        if self.config["clf"] == "hard" and relaxed_at is None:
            upper[ROW_SLACK] = 0.0
        A[ROW_TURN, 1] = 1.0
        if relaxed_at is None:  # the fallback may turn as it must
            lower[ROW_TURN], upper[ROW_TURN] = self.turn_band
        k = len(rhs)
        A[FIRST_AVOID:FIRST_AVOID + k, :2] = coef
        lower[FIRST_AVOID:FIRST_AVOID + k] = rhs
        wall_coef, wall_rhs = walls
        first = FIRST_AVOID + self.capacity
        w = len(wall_rhs)
        A[first:first + w, :2] = wall_coef
        lower[first:first + w] = wall_rhs if relaxed_at is None else np.minimum(wall_rhs, wall_coef @ relaxed_at)
        return A, lower, upper

    def fallback(self, lg_h: np.ndarray, clf_rhs: float, p0: np.ndarray, jac: np.ndarray, others: np.ndarray,
                 bound: np.ndarray, walls: tuple[np.ndarray, np.ndarray], q: np.ndarray
                 ) -> tuple[Status, np.ndarray, float]:
        """Re-linearise at the braking input u_b and lower each bound only to what u_b achieves.

        u_b is u = 0 in the paper preset (no acceleration limit) and the previous command scaled
        down by one period of braking otherwise; it satisfies every relaxed row and lies in the
        wheel box, so the fallback always has a solution. The CLF is soft here even when `clf` is
        hard.
        """
        brake = self.brake_input()
        standing = np.linalg.norm(p0 + jac @ brake - others, axis=1)  # propagated distance at u_b
        rows = avoidance_rows(p0, jac, others, brake, np.minimum(bound, standing))
        result = self.qp.solve(*self.assemble(lg_h, clf_rhs, rows, walls, relaxed_at=brake), q)
        if result.solved:
            return RELAXED, result.x, result.run_time_us
        return FAILED, np.array([*brake, 0.0]), result.run_time_us

    def fallback_rows(self, lg_h: np.ndarray, clf_rhs: float, rows: tuple[np.ndarray, np.ndarray],
                      walls: tuple[np.ndarray, np.ndarray], q: np.ndarray) -> tuple[Status, np.ndarray, float]:
        """Default preset: relax each row only to what the least-violating reachable input achieves.

        The candidate inputs are a grid over the one-period wheel box plus the braking input u_b;
        the one that keeps the walls best, then maximises the smallest row slack (robot and wall
        rows; `least_violating`) is u*, and each row's
        bound is lowered to min(bound, row(u*)), so u* is feasible and the fallback always has a
        solution; within that the QP still minimises effort and the CLF slack. A robot that is
        being closed on faster than it can avoid thus evades as well as its wheels allow (rather
        than only braking).
        """
        coef, rhs = rows
        wall_coef, wall_rhs = walls
        lo, hi = self.wheel_box()
        grid = np.linspace(0.0, 1.0, 9)
        w_r, w_l = np.meshgrid(lo[0] + grid * (hi[0] - lo[0]), lo[1] + grid * (hi[1] - lo[1]))
        candidates = np.vstack([np.column_stack([(w_r + w_l).ravel(), (w_r - w_l).ravel()]), self.brake_input()])
        if len(rhs) + len(wall_rhs):
            best = candidates[int(least_violating(candidates[None], coef[None], rhs[None], wall_coef[None],
                                                  wall_rhs[None])[0])]
        else:
            best = self.brake_input()
        relaxed = (coef, np.minimum(rhs, coef @ best))
        result = self.qp.solve(*self.assemble(lg_h, clf_rhs, relaxed, walls, relaxed_at=best), q)
        if result.solved:
            return RELAXED, result.x, result.run_time_us
        return FAILED, np.array([*best, 0.0]), result.run_time_us

    def limit(self, u: np.ndarray) -> np.ndarray:
        """Clip solver round-off so the wheel speeds never leave the limit or the one-period box."""
        lo, hi = self.wheel_box()
        w_r, w_l = np.clip([(u[0] + u[1]) / 2, (u[0] - u[1]) / 2], lo, hi)
        return np.array([w_r + w_l, w_r - w_l])
