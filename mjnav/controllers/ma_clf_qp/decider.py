"""One control step of a group of MA-CLF-QP robots: aim -> rows -> solve -> command, batch-first.

Row i of every array is robot i's own observation and memory; a robot alone is a batch of one.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from mjnav import jit
from mjnav.controllers import smallqp
from mjnav.controllers.base import RELAXED, SOLVED, Decisions, GroupDecider, Observations
from mjnav.controllers.ma_clf_qp.aim import Context, Memory, aim
from mjnav.controllers.ma_clf_qp.filter import Agents, Motion, agents, maximum, minimum, motion, rows, walls, wheel_rows
from mjnav.controllers.ma_clf_qp.settings import Settings
from mjnav.controllers.ma_clf_qp.solvers import exact, osqp
from mjnav.spec import FleetBounds

BROKEN_TOLERANCE = 1e-6  # m: a row the braking input misses by more was broken before this step (not round-off)
NEIGHBOR_FIELDS = ("neighbor_ids", "neighbor_positions", "neighbor_velocities", "neighbor_clearance",
                   "neighbor_cooperative", "neighbor_headings", "neighbor_yaw_rates", "neighbor_age")


class Decider(GroupDecider):
    """A group of ma-clf-qp robots; keeps each robot's previous command and route."""

    def __init__(self, settings: Settings, bounds: FleetBounds) -> None:
        self.settings = settings
        self.bounds = bounds  # used when an observation carries none
        self.reset()

    def reset(self) -> None:
        n = len(self.settings)
        self.u_prev = np.zeros((n, 2))
        self.memory = Memory.empty(n)

    def decide(self, obs: Observations) -> tuple[Decisions, np.ndarray | None]:
        s = self.settings
        obs = nearest(obs, s.max_neighbors)
        safe = self.safety_rows(obs)
        target = aim(Context(s, obs, safe.sensed, safe.bounds, self.memory))
        # the wheels ramp to a command over the period (`mjnav.actuation`), so it acts half a period
        # late on average: posed at the pose now, the CLF turns a robot back and forth at low rates
        c, b = clf_row(s, obs, target.target, s.clf_axes(obs.goal_axes), s.kappa, lead=s.period / 2)
        started = time.perf_counter()
        u, slack, ok = solve(s, safe.G, safe.H, c, b)
        solve_us = (time.perf_counter() - started) * 1e6 / max(len(u), 1)
        u, backup = self._settle(u, ok, safe)
        return self._decisions(obs, u, np.where(backup, 0.0, slack), np.where(backup | safe.broken, RELAXED, SOLVED),
                               solve_us, target.rule), None

    def shield(self, obs: Observations, v: np.ndarray, omega: np.ndarray) -> Decisions:
        """The least change to each robot's command (v, omega) that keeps its safety rows (the filter of
        `decide`, without the CLF): the projection of its wheel input onto them, braking where it fails.
        Every robot of the group is shielded (the rows share each pair's avoidance between the two)."""
        s = self.settings
        obs = nearest(obs, s.max_neighbors)
        safe = self.safety_rows(obs)
        wanted = np.column_stack([2 * np.asarray(v) / s.wheel_radius, np.asarray(omega) * s.track / s.wheel_radius])
        started = time.perf_counter()
        u, ok = smallqp.project(wanted, safe.G, safe.H)
        solve_us = (time.perf_counter() - started) * 1e6 / max(len(u), 1)
        u, backup = self._settle(u, ok, safe)
        return self._decisions(obs, u, np.zeros(len(u)), np.where(backup | safe.broken, RELAXED, SOLVED), solve_us,
                               np.zeros(len(u), np.int8))

    def safety_rows(self, obs: Observations) -> SafetyRows:
        """Every robot's safety rows G u <= H (wheel limits, agents, walls), eased to hold at braking and unit."""
        s = self.settings
        bounds = obs.bounds if obs.bounds is not None else self.bounds
        m = motion(s, obs, self.u_prev)
        sensed = agents(s, m, obs, bounds)
        wall_normal, wall_budget, wall_valid = walls(s, m, obs)
        zeros = np.zeros(wall_budget.shape)
        parts = [wheel_rows(s, m),
                 rows(s, m, sensed.normal, sensed.eps, sensed.passive, sensed.budget, sensed.valid),
                 rows(s, m, wall_normal, zeros, zeros, wall_budget, wall_valid)]
        G = np.concatenate([p[0] for p in parts], axis=1)
        H = np.concatenate([p[1] for p in parts], axis=1)
        broken = np.empty(len(H), dtype=np.bool_)
        _ease_and_scale(G, H, m.brake, broken)
        return SafetyRows(m, sensed, bounds, G, H, broken)

    def _settle(self, u: np.ndarray, ok: np.ndarray, safe: SafetyRows) -> tuple[np.ndarray, np.ndarray]:
        """The solution, braking where the solver failed or an agent is at an unknown place, within the box;
        remembered as the previous command."""
        backup = ~ok | safe.sensed.blind
        u = within_box(np.where(backup[:, None], safe.motion.brake, u), safe.motion)
        self.u_prev = u
        return u, backup

    def _decisions(self, obs: Observations, u: np.ndarray, slack: np.ndarray, status: np.ndarray, solve_us: float,
                   rule: np.ndarray) -> Decisions:
        s = self.settings
        unknown = np.sum(obs.valid & ~np.all(np.isfinite(obs.neighbor_positions) & np.isfinite(
            obs.neighbor_velocities), axis=2), axis=1)
        return Decisions(v=s.wheel_radius * u[:, 0] / 2, omega=s.wheel_radius * u[:, 1] / s.track,
                         status=status.astype(np.int8), solve_us=np.full(len(u), solve_us),
                         iterations=np.ones(len(u), int), clf_slack=slack, unknown_readings=unknown, aim_rule=rule)


@dataclasses.dataclass(frozen=True)
class SafetyRows:
    """A group's safety rows at one step and what they were built from."""

    motion: Motion
    sensed: Agents
    bounds: FleetBounds
    G: np.ndarray  # (n, m, 2) unit rows
    H: np.ndarray  # (n, m)
    broken: np.ndarray  # (n,) a row braking misses: broken before this step


def _ease_and_scale(G: np.ndarray, H: np.ndarray, brake: np.ndarray, broken: np.ndarray) -> None:
    """Every robot's rows G u <= H (n, m, 2 and n, m) made ready to solve, in place; broken (n,) set."""
    for i in range(H.shape[0]):
        broken[i] = False
        for r in range(H.shape[1]):
            gx, gy = G[i, r, 0], G[i, r, 1]
            # exact arithmetic keeps the braking input feasible (`filter`); round-off, a broken premise (a mover
            # too fast, an agent sensed too late) may not: each row is eased to what braking achieves, and counted
            at_brake = gx * brake[i, 0] + gy * brake[i, 1]
            broken[i] = broken[i] or at_brake > H[i, r] + BROKEN_TOLERANCE
            eased = maximum(H[i, r], at_brake)
            # unit rows: the solvers' tolerances are absolute, and a row's coefficients can be tiny
            # (a zero row, already eased to hold at braking, is dropped)
            norm = math.sqrt(gx**2 + gy**2)
            if norm > 1e-12:
                G[i, r, 0], G[i, r, 1], H[i, r] = gx / norm, gy / norm, eased / norm
            else:
                G[i, r, 0], G[i, r, 1], H[i, r] = 0.0, 0.0, math.inf


_ease_and_scale = jit.njit(_ease_and_scale)


def solve(s: Settings, G: np.ndarray, H: np.ndarray, c: np.ndarray, b: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each robot's QP with its solver: exact for the batch, OSQP where asked and where the exact
    solver's tolerances fail on a (feasible by construction) problem."""
    if s.osqp.any():
        u, slack, ok = np.zeros((len(H), 2)), np.zeros(len(H)), np.zeros(len(H), dtype=bool)
        exact_rows = np.flatnonzero(~s.osqp)
        if len(exact_rows):
            u[exact_rows], slack[exact_rows], ok[exact_rows] = exact(
                G[exact_rows], H[exact_rows], c[exact_rows], b[exact_rows], s.slack_weight[exact_rows])
    else:  # every robot's exact: no copies of the rows
        u, slack, ok = exact(G, H, c, b, s.slack_weight)
    which = np.flatnonzero(~ok)
    if len(which):
        u[which], slack[which], ok[which] = osqp(G[which], H[which], c[which], b[which], s.slack_weight[which])
    return u, slack, ok


def clf_row(s: Settings, obs: Observations, target: np.ndarray, axes: np.ndarray, kappa: np.ndarray,
            lead: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The CLF condition L_g h . u <= -alpha(h) as a unit row c . u <= b (5b).

    h is the ellipse of semi-axes `axes` (n, 2) of the look-ahead point X_p = X_r + l (cos phi, sin phi)
    round the target; alpha(h) = alpha h + kappa sqrt(h). It is posed `lead` seconds ahead, at the
    pose the robot's measured motion reaches by then (0: the pose now, as the paper does).
    """
    c, b = np.empty((len(obs), 2)), np.empty(len(obs))
    _clf_row(obs.pose, obs.velocity, obs.yaw_rate, np.asarray(target, dtype=float), np.asarray(axes, dtype=float),
             np.broadcast_to(np.asarray(kappa, dtype=float), (len(obs),)), s.lookahead, s.alpha, s.wheel_radius,
             s.track, lead, c, b)
    return c, b


def _clf_row(pose: np.ndarray, velocity: np.ndarray, yaw_rate: np.ndarray, target: np.ndarray, axes: np.ndarray,
             kappa: np.ndarray, lookahead: np.ndarray, alpha: np.ndarray, R: np.ndarray, L: np.ndarray, lead: float,
             c: np.ndarray, b: np.ndarray) -> None:
    """`clf_row`, robot by robot, into c (n, 2) and b (n,)."""
    for i in range(pose.shape[0]):
        rate = yaw_rate[i] if math.isfinite(yaw_rate[i]) else 0.0  # unknown: the heading is not led
        vx = velocity[i, 0] if math.isfinite(velocity[i, 0]) else 0.0
        vy = velocity[i, 1] if math.isfinite(velocity[i, 1]) else 0.0
        yaw = pose[i, 2] + rate * lead
        hx, hy = math.cos(yaw), math.sin(yaw)
        ex = pose[i, 0] + vx * lead + lookahead[i] * hx - target[i, 0]
        ey = pose[i, 1] + vy * lead + lookahead[i] * hy - target[i, 1]
        ix, iy = 1.0 / axes[i, 0] ** 2, 1.0 / axes[i, 1] ** 2
        h = (ex * (ix * ex) + ey * (iy * ey)) - 1.0
        gx, gy = 2.0 * ix * ex, 2.0 * iy * ey
        # d X_p / d u: v = R u1 / 2 along the heading, omega = R u2 / L turning the point l ahead
        lg1 = (gx * hx + gy * hy) * R[i] / 2
        lg2 = (gx * -hy + gy * hx) * lookahead[i] * R[i] / L[i]
        alpha_h = alpha[i] * h + kappa[i] * math.copysign(math.sqrt(abs(h)), h)
        scale = maximum(math.sqrt(lg1**2 + lg2**2), 1e-12)
        c[i, 0], c[i, 1], b[i] = lg1 / scale, lg2 / scale, -alpha_h / scale


_clf_row = jit.njit(_clf_row)


def within_box(u: np.ndarray, m: Motion) -> np.ndarray:
    """Solver round-off clipped, so the wheel speeds never leave the limit or the one-period box."""
    result = np.empty((len(u), 2))
    _within_box(np.asarray(u, dtype=float), m.lo, m.hi, result)
    return result


def _within_box(u: np.ndarray, lo: np.ndarray, hi: np.ndarray, out: np.ndarray) -> None:
    for i in range(u.shape[0]):
        right = minimum(maximum((u[i, 0] + u[i, 1]) / 2, lo[i, 0]), hi[i, 0])
        left = minimum(maximum((u[i, 0] - u[i, 1]) / 2, lo[i, 1]), hi[i, 1])
        out[i, 0], out[i, 1] = right + left, right - left


_within_box = jit.njit(_within_box)


def nearest(obs: Observations, k: int) -> Observations:
    """Each robot's observation with at most its k nearest sensed agents (unknown positions kept first)."""
    if obs.neighbor_ids.shape[1] <= k:
        return obs
    offset = obs.neighbor_positions - obs.pose[:, None, :2]
    distance = np.where(obs.valid, np.linalg.norm(offset, axis=2), np.inf)
    order = np.argsort(np.where(np.isnan(distance), -1.0, distance), axis=1)[:, :k]

    def take(values: np.ndarray) -> np.ndarray:
        index = order.reshape(*order.shape, *([1] * (values.ndim - 2)))
        result: np.ndarray = np.take_along_axis(values, index, axis=1)
        return result

    kept: dict[str, Any] = {name: take(getattr(obs, name)) for name in NEIGHBOR_FIELDS}
    return dataclasses.replace(obs, **kept)

