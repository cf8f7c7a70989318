"""MA-CLF-QP's default preset decided for many robots in one call (vectorised over robots).

The same controller as `MaClfQp.reference_decide` (the per-robot reference, whose docstrings
give the why of every rule), written over arrays: row i of every array is robot i, and nothing
in row i depends on another row except through robot i's own observation. Each robot's small
QP is solved exactly by `smallqp` (numba when installed, numpy otherwise) instead of OSQP.

Per robot and only where needed, plain Python remains: routes on the static map (planned once
per goal, replanned when stuck), closest points of the sensed obstacles, and the free-side
check of a robot stepping aside near walls.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from mjnav import kinematics, passages
from mjnav.controllers import kernels, smallqp
from mjnav.controllers.base import FAILED, RELAXED, SOLVED, Decisions, GroupDecider, Observations
from mjnav.controllers.ma_clf_qp import (
    BLOCKING_COS,
    GIVE_WAY_RANGE,
    GIVE_WAY_STEP,
    HELD_SLACK,
    HELD_TOLERANCE,
    MOVING,
    PROGRESS_STEP,
    REPLAN_HOLD_S,
    YIELD_PATIENCE_RATE,
    centre_guard,
    give_way_lines,
    held_swing,
    held_time,
    least_violating,
    unit_rows,
)
from mjnav.routes import Route

if TYPE_CHECKING:
    from mjnav.controllers.ma_clf_qp import MaClfQp

FALLBACK_GRID = 9  # wheel-box grid per wheel searched for the least-violating input


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product over the last axis (of length 2), broadcasting the others."""
    result: np.ndarray = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]
    return result


def _norm(vectors: np.ndarray) -> np.ndarray:
    """Length over the last axis (of length 2)."""
    result: np.ndarray = np.sqrt(_dot(vectors, vectors))
    return result


def _nan_to_zero(values: np.ndarray) -> np.ndarray:
    """NaN (an unknown reading) as 0; np.nan_to_num does the same several times slower."""
    result: np.ndarray = np.where(np.isnan(values), 0.0, values)
    return result


def _rotate(vectors: np.ndarray, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * vectors[..., 0] - s * vectors[..., 1], s * vectors[..., 0] + c * vectors[..., 1]], axis=-1)


class MaClfQpBatch(GroupDecider):
    """The default preset for a group of robots: one vectorised decision per control step."""

    def __init__(self, controllers: Sequence[MaClfQp]) -> None:
        self.controllers = list(controllers)
        cs = self.controllers

        def each(get: Callable[[MaClfQp], float]) -> np.ndarray:
            return np.array([get(c) for c in cs], dtype=float)

        self.n = len(cs)
        self.period = cs[0].period
        if any(c.period != self.period for c in cs):
            raise ValueError("a batch decides for robots with one control period")
        cfg = [c.config for c in cs]
        self.radius_r = each(lambda c: c.geo.wheel_radius)
        self.track = each(lambda c: c.geo.track_width)
        self.w_max = each(lambda c: c.geo.max_wheel_speed)
        self.accel = each(lambda c: c.body.max_acceleration)
        self.safety = np.array([c["safety_radius"] for c in cfg], dtype=float)
        self.lookahead = np.array([c["lookahead"] for c in cfg], dtype=float)
        uses_lookahead = np.array([c["avoid_point"] == "lookahead" for c in cfg])
        self.l_a = np.where(uses_lookahead, each(lambda c: c.avoid_lookahead), 0.0)  # avoidance point
        self.l_aim = np.where(uses_lookahead, self.lookahead, 0.0)  # tie-break radius r + l
        self.alpha = np.array([c["alpha"] for c in cfg], dtype=float)
        self.kappa = np.array([c["finite_time_gain"] for c in cfg], dtype=float)
        self.tie_break = np.array([c["tie_break"] == "right" for c in cfg])
        self.tie_angle = np.array([c["tie_break_angle"] for c in cfg], dtype=float)
        self.tie_range = np.array([c["tie_break_range"] for c in cfg], dtype=float)
        self.jam_angle = np.array([c["jam_angle"] for c in cfg], dtype=float)
        self.rho = np.array([c["slack_weight"] for c in cfg], dtype=float)
        self.hard = np.array([c["clf"] == "hard" for c in cfg])
        self.split = np.array([c["reciprocity"] == "split" for c in cfg])
        self.use_patience = np.array([c["deadlock_patience"] > 0 for c in cfg])
        self.retreat_time = np.array([c["retreat_time"] for c in cfg], dtype=float)
        self.routed = np.array([c["route"] != "none" for c in cfg])
        self.capacity = np.array([c["max_neighbors"] for c in cfg], dtype=int)
        self.obstacle_keep = np.array([c.obstacle_capacity // (2 if u else 1) for c, u in zip(cs, uses_lookahead,
                                                                                              strict=True)])
        self.uses_lookahead = uses_lookahead
        self.patience = each(lambda c: c.patience)
        self.horizon = each(lambda c: c.horizon)
        self.speed_dependent = np.array([c.speed_dependent for c in cs])
        self.lag = each(lambda c: c.lag)
        self.wheel_step = each(lambda c: c.wheel_step)
        self.neighbor_accel = each(lambda c: c.neighbor_acceleration)
        self.unknown_speed = each(lambda c: c.unknown_speed)
        self.obstacle_clearance = each(lambda c: c.obstacle_clearance)
        self.passage_rho = [c.passage_rho for c in cs]
        self.use_kernel = True  # the compiled loops (`kernels`), when numba is installed
        own = np.zeros((self.n, kernels.OWN_COLUMNS))  # the kernel's per-robot inputs; fixed ones set here
        for column, values in ((kernels.L_A, self.l_a), (kernels.ACCEL, self.accel),
                               (kernels.UNKNOWN_SPEED, self.unknown_speed), (kernels.TRACK, self.track),
                               (kernels.HORIZON, self.horizon), (kernels.SPEED_DEPENDENT, self.speed_dependent),
                               (kernels.LAG, self.lag), (kernels.NEIGHBOR_ACCEL, self.neighbor_accel),
                               (kernels.SPLIT, self.split), (kernels.HALF_R, self.radius_r / 2)):
            own[:, column] = values
        self._own = own
        self.reset()

    def reset(self) -> None:
        n = self.n
        self.u_prev = np.zeros((n, 2))
        self.stuck_s = np.zeros(n)
        self.held_s = np.zeros(n)
        self.retreat_s = np.zeros(n)
        self.best_distance = np.full(n, np.inf)
        self.giving_way = np.zeros(n, dtype=bool)
        self.replanned_s = np.zeros(n)
        self.yielding = np.zeros(n, dtype=bool)
        self.at_passage = np.zeros(n, dtype=bool)  # a narrow stretch lies ahead on the route
        self.passage_rules = [None if rho is None else passages.PassageRule(rho, float(lookahead), self.period)
                         for rho, lookahead in zip(self.passage_rho, self.lookahead, strict=True)]
        self.routes: list[Route | None] = [None] * n

    # -- geometry -------------------------------------------------------------------------------

    def jacobian(self, yaw: np.ndarray, distance: np.ndarray) -> np.ndarray:
        """d X / d u (n, 2, 2) of the point `distance` ahead of the centre, over one unit of time."""
        c, s = np.cos(yaw), np.sin(yaw)
        half, turn = self.radius_r / 2, self.radius_r / self.track
        return np.stack([np.stack([half * c, -distance * s * turn], axis=-1),
                         np.stack([half * s, distance * c * turn], axis=-1)], axis=-2)

    def wheel_box(self) -> tuple[np.ndarray, np.ndarray]:
        u = self.u_prev
        prev = np.column_stack([(u[:, 0] + u[:, 1]) / 2, (u[:, 0] - u[:, 1]) / 2])
        step, w = self.wheel_step[:, None], self.w_max[:, None]
        return np.maximum(prev - step, -w), np.minimum(prev + step, w)

    def brake_input(self) -> np.ndarray:
        u = self.u_prev
        fastest = np.maximum(np.abs(u[:, 0] + u[:, 1]), np.abs(u[:, 0] - u[:, 1])) / 2
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(fastest > 0, np.maximum(0.0, 1.0 - self.wheel_step / fastest), 0.0)
        scale = np.where(np.isfinite(self.wheel_step), scale, 0.0)
        brake: np.ndarray = scale[:, None] * u
        return brake

    def speed_horizon(self, fastest: np.ndarray) -> np.ndarray:
        """tau per robot (and neighbour: fastest (n,) or (n, k)); see `MaClfQp.speed_horizon`."""
        extra = fastest.ndim - 1
        shape = (-1, *([1] * extra))
        horizon = self.horizon.reshape(shape)
        by_speed = np.maximum(fastest / self.accel.reshape(shape) + (self.period + self.lag).reshape(shape), horizon)
        tau: np.ndarray = np.where(self.speed_dependent.reshape(shape), by_speed, horizon)
        return tau

    def known_motion(self, obs: Observations) -> np.ndarray:
        known: np.ndarray = np.isfinite(obs.yaw_rate) & np.all(np.isfinite(obs.velocity), axis=1)
        return known

    def own_rim_speed(self, obs: Observations) -> np.ndarray:
        half = self.track / 2
        heading = np.column_stack([np.cos(obs.pose[:, 2]), np.sin(obs.pose[:, 2])])
        measured = np.abs(_dot(_nan_to_zero(obs.velocity), heading)) + np.abs(_nan_to_zero(obs.yaw_rate)) * half
        v_cmd = self.radius_r * self.u_prev[:, 0] / 2
        omega = self.radius_r * self.u_prev[:, 1] / self.track
        rim: np.ndarray = np.where(self.known_motion(obs), measured, np.abs(v_cmd) + np.abs(omega) * half)
        return rim

    def own_point_velocity(self, obs: Observations, jac: np.ndarray) -> np.ndarray:
        yaw = obs.pose[:, 2]
        spin = (self.l_a * _nan_to_zero(obs.yaw_rate))[:, None] * np.column_stack([-np.sin(yaw), np.cos(yaw)])
        measured = _nan_to_zero(obs.velocity) + spin
        commanded = np.einsum("nij,nj->ni", jac, self.u_prev) / self.period
        velocity: np.ndarray = np.where(self.known_motion(obs)[:, None], measured, commanded)
        return velocity

    def firm_closing(self, closing: np.ndarray, vel: np.ndarray, rate: np.ndarray, lookahead: np.ndarray,
                     age: np.ndarray) -> np.ndarray:
        """See `MaClfQp.firm_closing`; arrays (n, k) (vel (n, k, 2)), or (n,) for the robot itself."""
        shape = (-1, *([1] * (closing.ndim - 1)))
        known = np.isfinite(rate) & np.all(np.isfinite(vel), axis=-1)
        rate = np.where(known, rate, 0.0)
        speed = np.where(known, _norm(_nan_to_zero(vel)), 0.0)
        change = np.where(known, self.neighbor_accel.reshape(shape) * (1 + 2 * lookahead / self.track.reshape(shape))
                          + speed * np.abs(rate) + lookahead * rate**2, np.inf)
        with np.errstate(invalid="ignore"):
            away = _nan_to_zero(np.maximum(-closing - change * (age + self.period), 0.0))
        firm: np.ndarray = np.where(closing >= 0, closing, -away)
        return firm

    # -- what the robot senses ------------------------------------------------------------------

    def nearest(self, obs: Observations, p0: np.ndarray) -> dict[str, np.ndarray]:
        """The sensed neighbours, nearest first (unknown positions first), at most max_neighbors each."""
        valid = obs.valid
        fields = {"now": obs.neighbor_positions, "vel": obs.neighbor_velocities, "clearance": obs.neighbor_clearance,
                  "coop": obs.neighbor_cooperative, "heading": obs.neighbor_headings, "rate": obs.neighbor_yaw_rates,
                  "age": obs.neighbor_age}
        if valid.shape[1] <= self.capacity.min():  # every robot keeps all it senses, in the order sensed
            clearance = np.where(np.isnan(obs.neighbor_clearance), self.safety[:, None], obs.neighbor_clearance)
            return {"valid": valid, **fields, "clearance": clearance}
        dist = _norm(obs.neighbor_positions - p0[:, None])
        key = np.where(valid, np.where(np.isfinite(dist), dist, -1.0), np.inf)
        k = min(int(self.capacity.max()), key.shape[1])
        order = np.argsort(key, axis=1, kind="stable")[:, :k]
        rank_ok = np.arange(k)[None, :] < self.capacity[:, None]

        def take(array: np.ndarray) -> np.ndarray:
            index = order.reshape(*order.shape, *([1] * (array.ndim - 2)))
            picked: np.ndarray = np.take_along_axis(array, index, axis=1)
            return picked

        kept = {name: take(array) for name, array in fields.items()}
        kept["clearance"] = np.where(np.isnan(kept["clearance"]), self.safety[:, None], kept["clearance"])
        return {"valid": take(valid) & rank_ok, **kept}

    def obstacle_points(self, obs: Observations) -> tuple[np.ndarray, np.ndarray, dict[int, tuple[np.ndarray, ...]]]:
        """Nearest points of each robot's sensed obstacles to its centre, padded: (n, w, 2) and valid (n, w);
        and per robot with obstacles, `Obstacles.closest` of its centre (reused by the wall rows)."""
        counts = obs.obstacle_counts
        width = int(counts.max(initial=0))
        points, valid = np.zeros((self.n, width, 2)), np.zeros((self.n, width), dtype=bool)
        closest: dict[int, tuple[np.ndarray, ...]] = {}
        for i in np.flatnonzero(counts):
            obstacles = obs.obstacles[i]
            assert obstacles is not None
            closest[int(i)] = obstacles.closest(obs.pose[i, :2])
            points[i, :counts[i]] = closest[int(i)][0]
            valid[i, :counts[i]] = True
        return points, valid, closest

    # -- the decision ---------------------------------------------------------------------------

    def decide(self, obs: Observations) -> tuple[Decisions, np.ndarray | None]:
        n, dt = self.n, self.period
        pose, position = obs.pose, obs.pose[:, :2]
        heading = np.column_stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])])
        p0 = position + self.l_a[:, None] * heading
        jac = dt * self.jacobian(pose[:, 2], self.l_a)
        walls_near, walls_valid, centre_closest = self.obstacle_points(obs)
        blockers = np.concatenate([obs.neighbor_positions, walls_near], axis=1)
        blocker_valid = np.concatenate([obs.valid, walls_valid], axis=1)
        aim = self.aim(obs, blockers, blocker_valid, self.safety + self.l_aim)
        band_lo, band_hi = self.turn_limit(obs, aim)
        axes = obs.goal_axes * (1.0 - self.lookahead / obs.goal_axes.min(axis=1))[:, None]
        lg_h, clf_rhs = self.clf_row(pose, aim, axes)
        coef, rhs, row_valid, unknown, blind = self.reciprocal_rows(obs, p0, jac)
        wall_coef, wall_rhs = self.obstacle_rows(obs, p0, jac, centre_closest)

        lo, hi = self.wheel_box()
        G, H = self.polygon(lo, hi, band_lo, band_hi, coef, rhs, wall_coef, wall_rhs)
        scale = np.maximum(_norm(lg_h), 1e-12)
        c, b = lg_h / scale[:, None], clf_rhs / scale
        started = time.perf_counter()
        u, slack, ok = smallqp.solve(G, H, c, b, self.rho, self.hard)
        status = np.where(ok, SOLVED, RELAXED).astype(np.int8)
        failed = ~ok & ~blind
        if failed.any():
            u_f, slack_f, ok_f = self.fallback(np.flatnonzero(failed), lo, hi, coef, rhs, wall_coef, wall_rhs, c, b)
            u[failed], slack[failed] = u_f, slack_f
            status[failed] = np.where(ok_f, RELAXED, FAILED)
        solve_us = (time.perf_counter() - started) * 1e6 / max(n, 1)
        # held back: the CLF is not met because a robot row binds
        binding = np.any(row_valid & (_dot(coef, u[:, None, :]) <= rhs + HELD_TOLERANCE), axis=1)
        held = binding & (slack > HELD_SLACK)
        held_s = held_time(self.held_s, held, dt)
        self.held_s = np.where(blind, self.held_s, held_s)
        # a neighbour at an unknown place: brake as hard as the wheels allow
        u = np.where(blind[:, None], self.brake_input(), u)
        slack = np.where(blind, 0.0, slack)
        status[blind] = RELAXED
        u = self.limit(u, lo, hi)
        self.u_prev = u
        decisions = Decisions(
            v=self.radius_r * u[:, 0] / 2, omega=self.radius_r * u[:, 1] / self.track, status=status,
            solve_us=np.where(blind, 0.0, solve_us), iterations=np.where(blind, 0, 1),
            clf_slack=slack, unknown_readings=unknown)
        return decisions, None

    def clf_row(self, pose: np.ndarray, aim: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(L_g h (n, 2), -alpha(h) (n,)) of the CLF at the aim."""
        yaw = pose[:, 2]
        point = pose[:, :2] + self.lookahead[:, None] * np.column_stack([np.cos(yaw), np.sin(yaw)])
        inv_sq = 1.0 / np.square(axes)
        error = point - aim
        h = _dot(error, inv_sq * error) - 1.0
        grad = 2.0 * inv_sq * error
        lg_h = np.einsum("nj,nju->nu", grad, self.jacobian(yaw, self.lookahead))
        alpha_h = self.alpha * h + self.kappa * np.copysign(np.sqrt(np.abs(h)), h)
        return lg_h, -alpha_h

    def at_goal(self, obs: Observations) -> np.ndarray:
        heading = np.column_stack([np.cos(obs.pose[:, 2]), np.sin(obs.pose[:, 2])])
        point = obs.pose[:, :2] + self.lookahead[:, None] * heading
        axes = obs.goal_axes * (1.0 - self.lookahead / obs.goal_axes.min(axis=1))[:, None]
        error = point - obs.goal
        at: np.ndarray = _dot(error, error / np.square(axes)) - 1.0 <= 0.0
        return at

    def turn_limit(self, obs: Observations, aim: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        offset = aim - obs.pose[:, :2]
        error = kinematics.wrap_angle(np.arctan2(offset[:, 1], offset[:, 0]) - obs.pose[:, 2])
        yaw_accel = 2 * self.accel / self.track
        prev = self.radius_r * self.u_prev[:, 1] / self.track
        reachable = np.abs(prev) - yaw_accel * self.period
        limit = np.maximum(np.sqrt(2 * yaw_accel * np.abs(error)), reachable) * self.track / self.radius_r
        behind = np.abs(error) > np.pi / 2
        lower = np.where(behind | (error >= 0), -np.inf, -limit)
        upper = np.where(behind | (error < 0), np.inf, limit)
        return lower, upper

    def reciprocal_rows(self, obs: Observations, p0: np.ndarray, jac: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One row per kept neighbour, coef . u >= rhs; see `MaClfQp.reciprocal_rows` for the rules.

        Returns coef (n, k, 2), rhs (n, k), valid (n, k), unknown readings (n,) and blind (n,).
        Compiled (`kernels`) when numba is installed, else `reciprocal_rows_numpy`.
        """
        if not (self.use_kernel and kernels.AVAILABLE):
            return self.reciprocal_rows_numpy(obs, p0, jac)
        nb = self.nearest(obs, p0)
        own = self._own
        own[:, kernels.P0_X], own[:, kernels.P0_Y] = p0[:, 0], p0[:, 1]
        own[:, kernels.X], own[:, kernels.Y], own[:, kernels.YAW] = obs.pose.T
        own[:, kernels.POSITION_ERROR] = obs.position_error
        own[:, kernels.VELOCITY_ERROR] = obs.velocity_error
        own[:, kernels.OWN_RIM] = self.own_rim_speed(obs)
        own[:, kernels.OWN_VX:kernels.OWN_VY + 1] = self.own_point_velocity(obs, jac)
        own[:, kernels.VX:kernels.VY + 1] = obs.velocity
        own[:, kernels.YAW_RATE] = obs.yaw_rate
        coef, rhs, unknown, blind = kernels.reciprocal_rows(
            own, jac, nb["valid"], nb["now"], nb["vel"], nb["clearance"], nb["coop"], nb["heading"], nb["rate"],
            nb["age"], self.period)
        return coef, rhs, nb["valid"], unknown, blind

    def reciprocal_rows_numpy(self, obs: Observations, p0: np.ndarray, jac: np.ndarray
                              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """`reciprocal_rows` over (robot, neighbour) arrays: the fallback without numba."""
        nb = self.nearest(obs, p0)
        valid, vel, rate, age = nb["valid"], nb["vel"], nb["rate"], nb["age"]
        known = np.all(np.isfinite(vel), axis=2)
        now = nb["now"] + np.where(known[..., None], vel * age[..., None], 0.0)
        slop = (obs.position_error[:, None] + obs.velocity_error[:, None] * age
                + 0.5 * self.accel[:, None] * age**2 + np.where(known, 0.0, self.unknown_speed[:, None] * age))
        bad_pos = ~np.all(np.isfinite(now), axis=2) & valid
        l_a = self.l_a[:, None]
        has_heading = np.isfinite(nb["heading"])
        bad_vel = (~known | (has_heading & ~np.isfinite(rate) & (l_a > 0))) & ~bad_pos & valid
        unknown = np.sum(bad_pos | bad_vel, axis=1)
        blind = bad_pos.any(axis=1)
        theta = np.where(has_heading, nb["heading"], 0.0)
        ahead = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        across = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
        l_j = np.where(has_heading, l_a, 0.0)
        finite_rate = np.where(np.isfinite(rate), rate, 0.0)
        points = now + l_j[..., None] * ahead
        point_vel = np.where(bad_vel[..., None], 0.0, _nan_to_zero(vel) + (l_j * finite_rate)[..., None] * across)
        reach = nb["clearance"] + l_a + l_j + slop
        offset = p0[:, None] - points
        d = _norm(offset)
        normal = offset / np.maximum(_nan_to_zero(d), 1e-9)[..., None]
        their_rim = (_norm(np.where(bad_vel[..., None], 0.0, _nan_to_zero(vel)))
                     + np.abs(finite_rate) * self.track[:, None] / 2)
        their_rim = np.where(bad_vel, self.unknown_speed[:, None], their_rim)
        tau = self.speed_horizon(np.maximum(self.own_rim_speed(obs)[:, None], their_rim))
        total = np.maximum(d - reach, 0.0) / tau
        own = -_dot(normal, self.own_point_velocity(obs, jac)[:, None, :])
        other = _dot(normal, point_vel) + obs.velocity_error[:, None]
        other_firm = self.firm_closing(other, vel, rate, l_j, age)
        shared = 0.5 * total - np.maximum(other - 0.5 * total, 0.0) + np.maximum(-other_firm, 0.0)
        if self.split.any():
            own_firm = self.firm_closing(own, np.broadcast_to(obs.velocity[:, None], vel.shape),
                                         np.broadcast_to(obs.yaw_rate[:, None], rate.shape), l_a, np.zeros_like(age))
            shared = np.where(self.split[:, None], 0.5 * (total + own_firm - other_firm), shared)
        allowed = np.where(nb["coop"] & ~bad_vel, shared, total - np.maximum(other, 0.0))
        allowed = np.where(bad_vel, total - self.unknown_speed[:, None], allowed)
        direction = np.einsum("nkj,nju->nku", normal, jac)
        inside = valid & (d < reach)  # the points no longer keep the centres apart: guard the centres
        if inside.any():
            centre_jac = self.period * self.jacobian(obs.pose[:, 2], np.zeros(self.n))
            centre_normal, centre_allowed = centre_guard(
                obs.pose[:, None, :2] - now, vel, nb["clearance"] + slop, tau, nb["coop"], bad_vel,
                self.unknown_speed[:, None], obs.velocity_error[:, None])
            direction = np.where(inside[..., None], np.einsum("nkj,nju->nku", centre_normal, centre_jac), direction)
            allowed = np.where(inside, centre_allowed, allowed)
        coef, rhs = unit_rows(direction, -self.period * allowed)
        coef = np.where(valid[..., None], coef, 0.0)
        rhs = np.where(valid, rhs, -np.inf)
        return coef, rhs, valid, unknown, blind

    def obstacle_rows(self, obs: Observations, p0: np.ndarray, jac: np.ndarray,
                      centre_closest: dict[int, tuple[np.ndarray, ...]]) -> tuple[np.ndarray, np.ndarray]:
        """Supporting half-planes of the nearest sensed obstacles (see `MaClfQp.obstacle_rows`), padded.

        `centre_closest`: `Obstacles.closest` of each robot's centre, from `obstacle_points`.
        """
        counts = obs.obstacle_counts
        width = int(np.max(np.minimum(counts, self.obstacle_keep) * np.where(self.uses_lookahead, 2, 1), initial=0))
        coef, rhs = np.zeros((self.n, width, 2)), np.full((self.n, width), -np.inf)
        if width == 0:
            return coef, rhs
        centre_jac = self.period * self.jacobian(obs.pose[:, 2], np.zeros(self.n))
        rate = np.minimum(self.period / self.speed_horizon(self.own_rim_speed(obs)), 1.0)
        for i in np.flatnonzero(counts):
            obstacles = obs.obstacles[i]
            assert obstacles is not None
            points = [(obs.pose[i, :2], centre_jac[i], centre_closest[int(i)])]
            if self.uses_lookahead[i]:
                points.append((p0[i], jac[i], obstacles.closest(p0[i])))
            start = 0
            for point, point_jac, (surface, dist) in points:
                order = np.argsort(dist)[: self.obstacle_keep[i]]
                surface, dist = surface[order], dist[order]
                normal = (point - surface) * np.sign(dist)[:, None]
                normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
                clearance = self.obstacle_clearance[i]
                bound = clearance + (1.0 - rate[i]) * np.maximum(dist - clearance, 0.0)
                row_coef, row_rhs = unit_rows(normal @ point_jac, bound - dist)
                coef[i, start:start + len(dist)], rhs[i, start:start + len(dist)] = row_coef, row_rhs
                start += len(dist)
        return coef, rhs

    @staticmethod
    def polygon(lo: np.ndarray, hi: np.ndarray, band_lo: np.ndarray | None, band_hi: np.ndarray | None,
                coef: np.ndarray, rhs: np.ndarray, wall_coef: np.ndarray, wall_rhs: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """Every row but the CLF's as G u <= H: wheel box, turn band (if given), robot rows, wall rows."""
        n = len(lo)
        box = np.array([[0.5, 0.5], [-0.5, -0.5], [0.5, -0.5], [-0.5, 0.5]])
        G = [np.broadcast_to(box, (n, 4, 2))]
        H = [np.column_stack([hi[:, 0], -lo[:, 0], hi[:, 1], -lo[:, 1]])]
        if band_lo is not None and band_hi is not None:
            G.append(np.broadcast_to(np.array([[0.0, 1.0], [0.0, -1.0]]), (n, 2, 2)))
            H.append(np.column_stack([band_hi, -band_lo]))
        G += [-coef, -wall_coef]
        H += [-rhs, -wall_rhs]
        return np.concatenate(G, axis=1), np.concatenate(H, axis=1)

    def fallback(self, rows: np.ndarray, lo: np.ndarray, hi: np.ndarray, coef: np.ndarray, rhs: np.ndarray,
                 wall_coef: np.ndarray, wall_rhs: np.ndarray, c: np.ndarray, b: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Relax each row to what the least-violating reachable input achieves (`MaClfQp.fallback_rows`)."""
        lo, hi, coef, rhs, wall_coef, wall_rhs = lo[rows], hi[rows], coef[rows], rhs[rows], wall_coef[rows], \
            wall_rhs[rows]
        grid = np.linspace(0.0, 1.0, FALLBACK_GRID)
        w_r = lo[:, 0, None, None] + grid[None, None, :] * (hi[:, 0] - lo[:, 0])[:, None, None]
        w_l = lo[:, 1, None, None] + grid[None, :, None] * (hi[:, 1] - lo[:, 1])[:, None, None]
        w_r, w_l = np.broadcast_arrays(w_r, w_l)
        candidates = np.concatenate([np.stack([(w_r + w_l).reshape(len(rows), -1), (w_r - w_l).reshape(len(rows), -1)],
                                              axis=-1), self.brake_input()[rows, None, :]], axis=1)
        best = candidates[np.arange(len(rows)), least_violating(candidates, coef, rhs, wall_coef, wall_rhs)]
        any_row = np.isfinite(rhs).any(axis=1) | np.isfinite(wall_rhs).any(axis=1)
        best = np.where(any_row[:, None], best, self.brake_input()[rows])
        relaxed = np.minimum(rhs, _dot(coef, best[:, None, :]))
        relaxed_walls = np.minimum(wall_rhs, _dot(wall_coef, best[:, None, :]))
        G, H = self.polygon(lo, hi, None, None, coef, relaxed, wall_coef, relaxed_walls)
        u, slack, ok = smallqp.solve(G, H, c[rows], b[rows], self.rho[rows], False)
        return np.where(ok[:, None], u, best), np.where(ok, slack, 0.0), ok

    def limit(self, u: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Clip solver round-off so the wheel speeds never leave the limit or the one-period box."""
        wheels = np.clip(np.column_stack([(u[:, 0] + u[:, 1]) / 2, (u[:, 0] - u[:, 1]) / 2]), lo, hi)
        return np.column_stack([wheels[:, 0] + wheels[:, 1], wheels[:, 0] - wheels[:, 1]])

    # -- where the CLF aims ---------------------------------------------------------------------

    def aim(self, obs: Observations, blockers: np.ndarray, blocker_valid: np.ndarray, r_eff: np.ndarray
            ) -> np.ndarray:
        """The CLF's target per robot; see `MaClfQp.aim` (retreat, step aside, route, tie-break)."""
        dt = self.period
        position = obs.pose[:, :2]
        aim = np.array(obs.goal, dtype=float)
        retreating = self.retreat_s > 0
        self.retreat_s = np.where(retreating, self.retreat_s - dt, self.retreat_s)
        self.best_distance[retreating & (self.retreat_s <= 0)] = np.inf
        if retreating.any():
            aim[retreating] = self.retreat_point(obs.goal, position, blockers, blocker_valid, retreating)
        rest = ~retreating
        arrived = self.at_goal(obs)
        check = rest & (arrived | self.giving_way)
        if check.any():
            aside, has_aside = self.give_way(obs, check)
            near_goal = _norm(obs.goal - position) < GIVE_WAY_STEP + obs.goal_axes.max(axis=1)
            self.giving_way = np.where(check, has_aside & near_goal, self.giving_way)
            use = check & has_aside
            aim[use] = aside[use]
            rest &= ~use
        target, distance = np.array(obs.goal, dtype=float), _norm(obs.goal - position)
        routes = self.follow_routes(obs, rest, target, distance)
        alone = ~blocker_valid.any(axis=1)
        progress = (distance < self.best_distance - PROGRESS_STEP) | alone | arrived
        self.best_distance = np.where(rest & progress, np.minimum(distance, self.best_distance), self.best_distance)
        self.stuck_s = np.where(rest & progress, 0.0, self.stuck_s)
        waiting = rest & ~progress & self.use_patience
        self.stuck_s = np.where(waiting, self.stuck_s + dt * np.where(self.yielding, YIELD_PATIENCE_RATE, 1.0),
                                self.stuck_s)
        start = waiting & (self.stuck_s >= self.patience)
        for i in np.flatnonzero(start):
            self.stuck_s[i], self.retreat_s[i] = 0.0, self.retreat_time[i]
            route, here = routes[i], obs.valid[i]
            if route is not None and here.any():
                positions = obs.neighbor_positions[i, here]
                route.replan(positions[np.all(np.isfinite(positions), axis=1)], float(self.safety[i]))
                self.replanned_s[i] = REPLAN_HOLD_S
                self.best_distance[i] = np.inf
        if start.any():
            aim[start] = self.retreat_point(obs.goal, position, blockers, blocker_valid, start)
        rest &= ~start
        # at a passage the passage rule breaks the symmetry; a swing would only aim at its walls
        floor, jam = held_swing(self.held_s, self.tie_angle, self.jam_angle)
        # the jam swing: in open space among cooperative robots only (see `held_swing`)
        open_jam = ~np.any(obs.valid & ~obs.neighbor_cooperative, axis=1) & ~(self.routed & (obs.map_counts > 0))
        held, jam = np.where(self.at_passage, 0.0, floor), np.where(open_jam, jam, 0.0)
        swung = self.detour_goal(obs, target, blockers, blocker_valid, r_eff, held, jam)
        aim[rest] = swung[rest]
        return aim

    def follow_routes(self, obs: Observations, rest: np.ndarray, target: np.ndarray, distance: np.ndarray
                      ) -> list[Route | None]:
        """Routes on the static map: fills in each routed robot's carrot and cost to go (in place)."""
        routes: list[Route | None] = [None] * self.n
        self.yielding[:] = self.at_passage[:] = False
        for i in map(int, np.flatnonzero(rest & self.routed & (obs.map_counts > 0))):
            static = obs.static_map[i]
            assert static is not None
            route = self.routes[i]
            if route is None or not np.array_equal(route.goal, obs.goal[i]):
                cfg = self.controllers[i].config
                route = Route(static, obs.pose[i, :2], obs.goal[i],
                              float(self.obstacle_clearance[i]) + cfg["route_margin"], cfg["route_resolution"],
                              cfg["route_lookahead"])
                self.routes[i] = route
            routes[i] = route
            if self.replanned_s[i] > 0:
                self.replanned_s[i] -= self.period
                if self.replanned_s[i] <= 0:
                    route.restore()
                    self.best_distance[i] = np.inf
            position = obs.pose[i, :2]
            if route.reachable(position):
                distance[i] = route.cost_to_go(position)
                target[i] = route.target(position)
                self.at_passage[i], wait = self.passage_wait(obs, i, route)
                self.yielding[i] = wait is not None
                if wait is not None:
                    target[i] = wait
        return routes

    def passage_wait(self, obs: Observations, i: int, route: Route) -> tuple[bool, np.ndarray | None]:
        """`MaClfQp.passage_wait` for robot i."""
        rule = self.passage_rules[i]
        if rule is None:
            return False, None
        here = obs.valid[i] & obs.neighbor_cooperative[i]
        return rule.aim(route, obs.pose[i], obs.neighbor_positions[i, here], obs.neighbor_velocities[i, here])

    def detour_goal(self, obs: Observations, target: np.ndarray, blockers: np.ndarray, valid: np.ndarray,
                    r_eff: np.ndarray, held: np.ndarray, jam: np.ndarray) -> np.ndarray:
        """The target swung right about X_p while something blocks ahead (`ma_clf_qp.detour_goal`)."""
        position = obs.pose[:, :2]
        if self.use_kernel and kernels.AVAILABLE:
            weight = kernels.blocking_weight(position, target, blockers, valid, self.tie_range, r_eff)
        else:
            weight = self.blocking_weight_numpy(position, target, blockers, valid, r_eff)
        angle = -self.tie_angle * np.maximum(weight, held) - jam
        active = self.tie_break & valid.any(axis=1) & (angle != 0.0)
        point = position + self.lookahead[:, None] * np.column_stack([np.cos(obs.pose[:, 2]), np.sin(obs.pose[:, 2])])
        swung = point + _rotate(target - point, angle)
        result: np.ndarray = np.where(active[:, None], swung, target)
        return result

    def blocking_weight_numpy(self, position: np.ndarray, target: np.ndarray, blockers: np.ndarray,
                              valid: np.ndarray, r_eff: np.ndarray) -> np.ndarray:
        """(n,) the largest blocking weight of each robot's blockers (`ma_clf_qp.detour_goal`)."""
        to_goal = target - position
        goal_distance = _norm(to_goal)
        heading = to_goal / np.maximum(goal_distance, 1e-9)[:, None]
        offset = blockers - position[:, None]
        dist = np.maximum(_norm(offset), 1e-9)
        reach = self.tie_range[:, None]
        with np.errstate(invalid="ignore"):
            near = np.clip((reach - dist) / np.maximum(reach - r_eff[:, None], 1e-9), 0.0, 1.0)
            ahead = np.clip((_dot(offset, heading[:, None]) / dist - BLOCKING_COS) / (1 - BLOCKING_COS), 0.0, 1.0)
            before = np.clip((goal_distance[:, None] - dist) / r_eff[:, None], 0.0, 1.0)
        weight: np.ndarray = np.max(np.where(valid, near * ahead * before, 0.0), axis=1, initial=0.0)
        return weight

    def retreat_point(self, goal: np.ndarray, position: np.ndarray, blockers: np.ndarray, valid: np.ndarray,
                      rows: np.ndarray) -> np.ndarray:
        """For robots `rows`: a metre away from the nearest sensed robot or obstacle point (the goal if none)."""
        goal, position, blockers, valid = goal[rows], position[rows], blockers[rows], valid[rows]
        if blockers.shape[1] == 0:
            return np.array(goal, dtype=float)
        gaps = np.where(valid, _norm(blockers - position[:, None]), np.inf)
        gaps = np.where(np.isnan(gaps), np.inf, gaps)
        nearest = blockers[np.arange(len(position)), np.argmin(gaps, axis=1)]
        away = position - nearest
        point = position + away / np.maximum(_norm(away), 1e-9)[:, None]
        result: np.ndarray = np.where(np.any(valid, axis=1)[:, None], point, goal)
        return result

    def give_way(self, obs: Observations, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per robot: the point half a metre off the line of a robot coming at it, and whether there is one."""
        position = obs.pose[:, :2]
        pos, vel = obs.neighbor_positions, obs.neighbor_velocities
        if pos.shape[1] == 0:
            return np.array(position, dtype=float), np.zeros(self.n, dtype=bool)
        usable = (obs.valid & obs.neighbor_cooperative & np.all(np.isfinite(pos), axis=2)
                  & np.all(np.isfinite(vel), axis=2))
        offset = position[:, None] - _nan_to_zero(pos)
        gap = np.maximum(_norm(offset), 1e-9)
        velocity = _nan_to_zero(vel)
        line_of = give_way_lines(velocity, obs.neighbor_headings)
        # coming at it, or standing close and facing it (see `MaClfQp.give_way`)
        facing = (_norm(velocity) <= MOVING) & (np.nan_to_num(_dot(line_of, offset) / gap, nan=-1.0) > BLOCKING_COS)
        coming = usable & ((_dot(velocity, offset) / gap > MOVING) | facing) & (
            gap < self.safety[:, None] + GIVE_WAY_RANGE)
        found: np.ndarray = rows & coming.any(axis=1)
        k = np.argmin(np.where(coming, gap, np.inf), axis=1)
        index = np.arange(self.n)
        line, off_k = np.nan_to_num(line_of[index, k]), offset[index, k]
        side = off_k - _dot(off_k, line)[:, None] * line
        norm = _norm(side)
        side = np.where((norm > 1e-6)[:, None], side / np.maximum(norm, 1e-12)[:, None],
                        np.column_stack([line[:, 1], -line[:, 0]]))
        aside = position + GIVE_WAY_STEP * side
        for i in np.flatnonzero(found):
            static = obs.static_map[i]
            if static is None:
                continue
            for candidate in (position[i] + GIVE_WAY_STEP * side[i], position[i] - GIVE_WAY_STEP * side[i]):
                if static.distance(candidate)[0] >= self.obstacle_clearance[i]:
                    aside[i] = candidate
                    break
            else:  # walls on both sides: stay
                found[i] = False
        return aside, found
