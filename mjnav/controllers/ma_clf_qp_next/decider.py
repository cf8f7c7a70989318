"""One control step of a group of MA-CLF-QP robots: aim -> rows -> solve -> command, batch-first.

Row i of every array is robot i's own observation and memory; a robot alone is a batch of one.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from mjnav.controllers.base import RELAXED, SOLVED, Decisions, GroupDecider, Observations
from mjnav.controllers.ma_clf_qp_next.aim import Context, Memory, aim
from mjnav.controllers.ma_clf_qp_next.filter import Motion, agents, motion, rows, walls, wheel_rows
from mjnav.controllers.ma_clf_qp_next.settings import Settings
from mjnav.controllers.ma_clf_qp_next.solvers import exact, osqp
from mjnav.spec import FleetBounds

BROKEN_TOLERANCE = 1e-6  # m: a row the braking input misses by more was broken before this step (not round-off)
NEIGHBOR_FIELDS = ("neighbor_ids", "neighbor_positions", "neighbor_velocities", "neighbor_clearance",
                   "neighbor_cooperative", "neighbor_headings", "neighbor_yaw_rates", "neighbor_age")


class Decider(GroupDecider):
    """A group of ma-clf-qp-next robots; keeps each robot's previous command and route."""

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
        bounds = obs.bounds if obs.bounds is not None else self.bounds
        m = motion(s, obs, self.u_prev)
        sensed = agents(s, m, obs, bounds)
        target = aim(Context(s, obs, sensed, bounds, self.memory))
        # the wheels ramp to a command over the period (`mjnav.actuation`), so it acts half a period
        # late on average: posed at the pose now, the CLF turns a robot back and forth at low rates
        c, b = clf_row(s, obs, target.target, s.clf_axes(obs.goal_axes), s.kappa, lead=s.period / 2)
        wall_normal, wall_budget, wall_valid = walls(s, m, obs)
        zeros = np.zeros(wall_budget.shape)
        parts = [wheel_rows(s, m),
                 rows(s, m, sensed.normal, sensed.eps, sensed.passive, sensed.budget, sensed.valid),
                 rows(s, m, wall_normal, zeros, zeros, wall_budget, wall_valid)]
        rows_G = np.concatenate([p[0] for p in parts], axis=1)
        rows_H = np.concatenate([p[1] for p in parts], axis=1)
        # exact arithmetic keeps the braking input feasible (`filter`); round-off, a broken premise (a mover
        # too fast, an agent sensed too late) may not: each row is eased to what braking achieves, and counted
        at_brake = np.einsum("nkj,nj->nk", rows_G, m.brake)
        broken = np.any(at_brake > rows_H + BROKEN_TOLERANCE, axis=1)
        rows_H = np.maximum(rows_H, at_brake)
        # unit rows: the solvers' tolerances are absolute, and a row's coefficients can be tiny
        # (a zero row, already eased to hold at braking, is dropped)
        norm = np.linalg.norm(rows_G, axis=2)
        live = norm > 1e-12
        rows_G = np.where(live[..., None], rows_G / np.where(live, norm, 1.0)[..., None], 0.0)
        rows_H = np.divide(rows_H, norm, out=np.full_like(rows_H, np.inf), where=live)
        started = time.perf_counter()
        u, slack, ok = solve(s, rows_G, rows_H, c, b)
        solve_us = (time.perf_counter() - started) * 1e6 / max(len(u), 1)
        backup = ~ok | sensed.blind  # a solver failure or an agent at an unknown place: the braking input
        u = np.where(backup[:, None], m.brake, u)
        slack = np.where(backup, 0.0, slack)
        status = np.where(backup | broken, RELAXED, SOLVED).astype(np.int8)
        u = within_box(u, m)
        self.u_prev = u
        unknown = np.sum(obs.valid & ~np.all(np.isfinite(obs.neighbor_positions) & np.isfinite(
            obs.neighbor_velocities), axis=2), axis=1)
        decisions = Decisions(v=s.wheel_radius * u[:, 0] / 2, omega=s.wheel_radius * u[:, 1] / s.track,
                              status=status, solve_us=np.full(len(u), solve_us), iterations=np.ones(len(u), int),
                              clf_slack=slack, unknown_readings=unknown, aim_rule=target.rule)
        return decisions, None


def solve(s: Settings, G: np.ndarray, H: np.ndarray, c: np.ndarray, b: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each robot's QP with its solver: exact for the batch, OSQP where asked and where the exact
    solver's tolerances fail on a (feasible by construction) problem."""
    u, slack, ok = np.zeros((len(H), 2)), np.zeros(len(H)), np.zeros(len(H), dtype=bool)
    exact_rows = np.flatnonzero(~s.osqp)
    if len(exact_rows):
        u[exact_rows], slack[exact_rows], ok[exact_rows] = exact(
            G[exact_rows], H[exact_rows], c[exact_rows], b[exact_rows], s.slack_weight[exact_rows])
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
    rate = np.where(np.isfinite(obs.yaw_rate), obs.yaw_rate, 0.0)  # unknown: the heading is not led
    velocity = np.where(np.isfinite(obs.velocity), obs.velocity, 0.0)
    yaw = obs.pose[:, 2] + rate * lead
    heading = np.column_stack([np.cos(yaw), np.sin(yaw)])
    across = np.column_stack([-heading[:, 1], heading[:, 0]])
    error = obs.pose[:, :2] + velocity * lead + s.lookahead[:, None] * heading - target
    inv_sq = 1.0 / np.square(axes)
    h = np.einsum("nj,nj->n", error, inv_sq * error) - 1.0
    grad = 2.0 * inv_sq * error
    # d X_p / d u: v = R u1 / 2 along the heading, omega = R u2 / L turning the point l ahead
    lg_h = np.column_stack([np.einsum("nj,nj->n", grad, heading) * s.wheel_radius / 2,
                            np.einsum("nj,nj->n", grad, across) * s.lookahead * s.wheel_radius / s.track])
    alpha_h = s.alpha * h + kappa * np.copysign(np.sqrt(np.abs(h)), h)
    scale = np.maximum(np.linalg.norm(lg_h, axis=1), 1e-12)
    return lg_h / scale[:, None], -alpha_h / scale


def within_box(u: np.ndarray, m: Motion) -> np.ndarray:
    """Solver round-off clipped, so the wheel speeds never leave the limit or the one-period box."""
    wheels = np.clip(np.column_stack([(u[:, 0] + u[:, 1]) / 2, (u[:, 0] - u[:, 1]) / 2]), m.lo, m.hi)
    return np.column_stack([wheels[:, 0] + wheels[:, 1], wheels[:, 0] - wheels[:, 1]])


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

