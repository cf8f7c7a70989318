"""The safety filter: every robot keeps its braking disc in its own share of the free space.

Model (the ideal world): each robot holds a wheel-speed command for a control period dt and
moves on the exact arc; it changes a wheel speed by at most a dt / R a period (its torque cap,
enforced by this filter's wheel box) and never beyond w_max. Braking both wheels by a dt / R a
period keeps omega and sheds a dt of v, so a robot that ran at v in the period just ended moves at
most b(v) = v^2 / (2 a) (`settings.stopping_radius`) from where it is until it stops: the disc of
radius b round it holds its motion up to its stop. Braking keeps the discs nested with room to
spare, b(v_b) + |v_b| dt = b(v) - a dt^2 / 2 (v_b = v - a dt; for |v| < a dt braking stops in place).

Rows, one set per sensed agent j (d the centre distance, n the unit vector from j to i, delta_i
the own displacement over the period, b_i now and b_i' after it):

  robot of the same kind   b_i' - n . delta_i <= b_i + s+ / 2,       s = d - r - b_i - b_j
  anything else            b_i' + V |v'| / a - n . delta_i <= d - r - V dt   (V: how fast it closes)
  obstacle footprint       b_i' - n . delta_i <= d - clearance          (n from its closest point)

V is a mover's sensed closing speed n . v_m plus the velocity error (a mover keeps its velocity
between waypoints, and the distance to a point moving on a line is convex in time, so the closing
speed now bounds it later); for a robot of another kind, or an agent of unknown velocity, the
fleet's top speed.

For a pair of robots the two rows add up to s' >= s - (s_i+ + s_j+) / 2 >= 0 whenever both
estimates s_i, s_j are at most the true slack s >= 0: the braking discs stay r apart at every
step, and the centres, moving along their chords in between, do at every instant (a buffered
Voronoi cell of the braking discs, split in the middle of the free gap; after Zhou, Wang,
Bandyopadhyay, Schwager 2017 and Wang, Ames, Egerstedt 2017). An obstacle row keeps the disc in
the half-plane of the footprint's closest point, which holds the (convex) footprint. Braking
satisfies every row at once whenever the invariant held a period before, so in the ideal world
with the sensing assumptions met every step is feasible by construction. Agents that do not share
the rows (movers) get passive safety: the disc stays clear of where the agent can be before the
robot stops; a mover that walks into a stopped robot breaks the row (eased to braking, counted).

Making the rows linear in u = (u1, u2) = (w_r + w_l, w_r - w_l) without losing the guarantee: b
over the box's speed range is bounded by its chords on [v_lo, 0] and [0, v_hi] (exact at the
braking speed, an end of one of them): two rows per agent. The displacement is v dt f(omega), f the
mean heading over the period; the wheel box keeps |omega - omega_b| <= 2 a dt / L (omega_b the
previous one, braking's), and |f(omega) - f(omega_b)| <= dt |omega - omega_b| / 2, so the chord
departs from v dt f(omega_b) by at most |v| a dt^3 / L and the arc from its chord by its sagitta,
at most |v| dt^2 |omega| / 8; a normal known only within an angle eps (noise, latency) costs
(1 - cos eps) |n . f| + sin eps |n_perp . f| per metre driven. All are charged per |v|, so the rows
do not depend on omega (turning in place is free). At the braking input they cost at most
|v_b| (a dt^3 / L + dt^2 (|omega_b| + 2 a dt / L) / 8 + dt (1 - cos eps)), which the nesting's
a dt^2 / 2 pays for while, with |v omega| <= v_max^2 / (2 L) for a differential drive,
v_max (5 dt / (4 L) + (1 - cos eps) / (a dt)) + v_max^2 / (16 a L) <= 1/2 (`Settings.premise`:
0.16 for the default robot at 50 Hz, 0.31 at 20 Hz, 0.47 at 12.5 Hz, 0.57 at 10 Hz). Where it fails a row can be
broken at the braking input: it is eased to braking and counted (measured, not proven, beyond it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjnav.controllers.base import Observations
from mjnav.controllers.ma_clf_qp_next.settings import Settings, stopping_radius
from mjnav.spec import FleetBounds

TINY = 1e-12


@dataclass(frozen=True)
class Motion:
    """What this period's rows need of each robot's own motion (arrays over robots)."""

    position: np.ndarray  # (n, 2)
    rho: np.ndarray  # (n,) stopping radius now
    lo: np.ndarray  # (n, 2) wheel box (right, left), rad/s
    hi: np.ndarray  # (n, 2)
    brake: np.ndarray  # (n, 2) the braking input u_b
    omega_b: np.ndarray  # (n,) its yaw rate
    mean_heading: np.ndarray  # (n, 2) f(omega_b): mean heading over the period at omega_b (norm <= 1)
    v_lo: np.ndarray  # (n,) speed range of the wheel box
    v_hi: np.ndarray
    arc: np.ndarray  # (n,) per unit |v|: the arc's departure from v dt f(omega_b) and its sagitta


def motion(settings: Settings, obs: Observations, u_prev: np.ndarray) -> Motion:
    """The wheel box round the previous command, the braking input and the stopping radius now."""
    dt, R, L = settings.period, settings.wheel_radius, settings.track
    wheels = np.column_stack([(u_prev[:, 0] + u_prev[:, 1]) / 2, (u_prev[:, 0] - u_prev[:, 1]) / 2])
    step, limit = settings.wheel_step[:, None], settings.max_wheel_speed[:, None]
    lo, hi = np.maximum(wheels - step, -limit), np.minimum(wheels + step, limit)
    v_prev = R * u_prev[:, 0] / 2
    shed = np.sign(v_prev) * np.minimum(np.abs(v_prev), settings.braking * dt)
    brake = np.column_stack([u_prev[:, 0] - 2 * shed / R, u_prev[:, 1]])
    brake_wheels = np.clip(np.column_stack([(brake[:, 0] + brake[:, 1]) / 2, (brake[:, 0] - brake[:, 1]) / 2]), lo, hi)
    brake = np.column_stack([brake_wheels.sum(axis=1), brake_wheels[:, 0] - brake_wheels[:, 1]])
    omega_b = R * u_prev[:, 1] / L
    yaw = obs.pose[:, 2]
    half = omega_b * dt / 2
    sinc = np.where(np.abs(half) > 1e-9, np.sin(half) / np.where(np.abs(half) > 1e-9, half, 1.0), 1.0)
    mean_heading = sinc[:, None] * np.column_stack([np.cos(yaw + half), np.sin(yaw + half)])
    heading = np.column_stack([np.cos(yaw), np.sin(yaw)])
    measured = np.einsum("nj,nj->n", obs.velocity, heading)
    speed_now = np.where(np.isfinite(measured), measured, v_prev)
    v_lo, v_hi = R * (lo[:, 0] + lo[:, 1]) / 2, R * (hi[:, 0] + hi[:, 1]) / 2
    return Motion(obs.pose[:, :2], stopping_radius(speed_now, settings.braking), lo, hi, brake, omega_b,
                  mean_heading, v_lo, v_hi,
                  settings.braking * dt**3 / L + dt**2 * (np.abs(omega_b) + 2 * settings.braking * dt / L) / 8)


def wheel_rows(settings: Settings, m: Motion) -> tuple[np.ndarray, np.ndarray]:
    """The wheel box as rows G u <= H: w_r <= hi_r, -w_r <= -lo_r, w_l <= hi_l, -w_l <= -lo_l."""
    box = np.array([[0.5, 0.5], [-0.5, -0.5], [0.5, -0.5], [-0.5, 0.5]])
    G = np.broadcast_to(box, (len(m.lo), 4, 2))
    H = np.column_stack([m.hi[:, 0], -m.lo[:, 0], m.hi[:, 1], -m.lo[:, 1]])
    return G, H


def _pieces(settings: Settings, m: Motion) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chords of rho over [v_lo, 0] and [0, v_hi] (or the whole box range when 0 is outside it).

    Returns slope and intercept (n, 2) and the sign of v on each piece (n, 2). A piece of zero
    width gets the tangent (a subgradient), which lies below rho and so never restricts.
    """
    a = settings.braking[:, None]
    mid = np.clip(0.0, m.v_lo, m.v_hi)
    start, end = np.column_stack([m.v_lo, mid]), np.column_stack([mid, m.v_hi])
    sign = np.column_stack([np.where(m.v_lo < 0, -1.0, 1.0), np.where(m.v_hi > 0, 1.0, -1.0)])
    width = end - start
    rho_start, rho_end = stopping_radius(start, a), stopping_radius(end, a)
    tangent = start / a
    slope = np.where(width > TINY, (rho_end - rho_start) / np.where(width > TINY, width, 1.0), tangent)
    return slope, rho_start - slope * start, sign


def rows(settings: Settings, m: Motion, normal: np.ndarray, eps: np.ndarray, passive: np.ndarray,
         budget: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two rows G u <= H per agent (n, k), one per speed piece: rho(v') + passive T(v') - n . delta(u) <= budget.

    normal (n, k, 2) from the agent to this robot; eps (n, k) the angle it is known within;
    passive (n, k) the speed of an agent that does not share the rows (0 for one that does and for
    obstacles); budget (n, k) the right-hand side. Invalid slots get rows that never bind.
    The rows do not depend on omega: turning in place is always allowed.
    """
    dt, R = settings.period, settings.wheel_radius
    slope, icpt, sign = _pieces(settings, m)  # (n, 2): rho is convex, so its chords bound it from above
    along = np.einsum("nkj,nj->nk", normal, m.mean_heading)
    across = np.abs(normal[..., 0] * m.mean_heading[:, None, 1] - normal[..., 1] * m.mean_heading[:, None, 0])
    cone = (1 - np.cos(eps)) * np.abs(along) + np.sin(eps) * across
    # (n, k, piece): |v| costs the arc's departure from the mean heading at omega_b and the cone
    v_coef = (slope[:, None, :] + passive[..., None] * sign[:, None, :] / settings.braking[:, None, None]
              - dt * along[..., None] + sign[:, None, :] * (dt * cone + m.arc[:, None])[..., None])
    rhs = budget[..., None] - icpt[:, None, :] - (passive * dt)[..., None]
    ok = valid & np.isfinite(budget)
    G = np.zeros((*v_coef.shape, 2))
    G[..., 0] = np.where(ok[..., None], (R / 2)[:, None, None] * v_coef, 0.0)
    H = np.where(ok[..., None], rhs, np.inf)
    n, k = valid.shape
    return G.reshape(n, 2 * k, 2), H.reshape(n, 2 * k)


@dataclass(frozen=True)
class Agents:
    """The sensed agents as the rows and the give-way rule see them (arrays (n, k))."""

    valid: np.ndarray
    shares: np.ndarray  # runs these rows too (a robot of the same kind)
    centre: np.ndarray  # (n, k, 2) estimated centre now
    normal: np.ndarray  # (n, k, 2) unit, from the agent to this robot
    slack: np.ndarray  # estimated pair slack s (robots sharing the rows), else the distance margin
    eps: np.ndarray
    passive: np.ndarray
    budget: np.ndarray
    blind: np.ndarray  # (n,) an agent at an unknown place: brake


def agents(settings: Settings, m: Motion, obs: Observations, bounds: FleetBounds) -> Agents:
    """Estimates of each sensed agent now, from readings `age` old within the declared errors."""
    dt = settings.period
    valid = obs.valid
    pos, vel, age = obs.neighbor_positions, obs.neighbor_velocities, obs.neighbor_age
    blind = np.any(valid & ~np.all(np.isfinite(pos), axis=2), axis=1)
    known = np.all(np.isfinite(vel), axis=2)
    e_p, e_v = obs.position_error[:, None], obs.velocity_error[:, None]
    shares = valid & obs.neighbor_cooperative
    speed = np.linalg.norm(np.where(known[..., None], vel, 0.0), axis=2)
    # a robot of the same kind: carried forward at its velocity over the reading's age
    centre = np.where((shares & known)[..., None], pos + vel * age[..., None], pos)
    error = np.where(shares & known, e_p + e_v * age + bounds.centre_acceleration * age * (age + 2 * dt) / 2,
                     np.nan)
    robot_speed = np.where(known, np.minimum(speed + e_v + bounds.max_acceleration * age, bounds.max_speed),
                           bounds.max_speed)
    # a mover keeps its velocity between waypoints (`MoverSpec`): carried forward over the reading's
    # age, it closes at its speed towards the robot; a turn at a waypoint breaks that (eased, counted).
    # Anything else of unknown motion: held where it was read, moving at most at the fastest speed.
    is_robot = np.isfinite(obs.neighbor_headings)
    mover = known & ~is_robot & ~shares
    centre = np.where(mover[..., None], pos + vel * age[..., None], centre)
    other_speed = np.full(valid.shape, max(bounds.mover_speed, bounds.max_speed))
    error = np.where(shares & ~known, e_p + bounds.max_speed * age, error)
    error = np.where(mover, e_p + e_v * age, np.where(shares, error, e_p + other_speed * age))
    offset = m.position[:, None, :] - np.where(np.isfinite(centre), centre, 0.0)
    distance = np.linalg.norm(offset, axis=2)
    normal = offset / np.maximum(distance, TINY)[..., None]
    closing = np.maximum(np.einsum("nkj,nkj->nk", normal, np.where(known[..., None], vel, 0.0)), 0.0) + e_v
    other_speed = np.where(mover, closing, other_speed)
    clearance = np.where(np.isfinite(obs.neighbor_clearance), obs.neighbor_clearance,
                         settings.safety_radius[:, None])
    margin = distance - error - clearance
    eps = np.arcsin(np.clip(error / np.maximum(distance - error, TINY), 0.0, 1.0))
    theirs = stopping_radius(robot_speed, bounds.min_braking)
    slack = np.where(shares, margin - m.rho[:, None] - theirs, margin)
    budget = np.where(shares, m.rho[:, None] + np.maximum(slack, 0.0) / 2, margin - other_speed * dt)
    passive = np.where(shares, 0.0, other_speed)
    good = valid & np.all(np.isfinite(pos), axis=2)
    return Agents(good, shares & good, centre, normal, slack, np.where(good, eps, 0.0), np.where(good, passive, 0.0),
                  np.where(good, budget, np.inf), blind)


def nearest_obstacles(settings: Settings, obs: Observations) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each robot's nearest sensed obstacles (at most `max_obstacles`): closest footprint points
    (n, w, 2), signed distances (n, w) (< 0 inside) and which slots are real (n, w)."""
    w = settings.max_obstacles if int(obs.obstacle_counts.max(initial=0)) else 0
    n = len(obs)
    surface, distance, valid = np.zeros((n, w, 2)), np.full((n, w), np.inf), np.zeros((n, w), dtype=bool)
    for i in np.flatnonzero(obs.obstacle_counts):
        sensed = obs.obstacles[i]
        assert sensed is not None
        points, signed = sensed.closest(obs.pose[i, :2])
        keep = np.argsort(signed)[:w]
        surface[i, :len(keep)], distance[i, :len(keep)], valid[i, :len(keep)] = points[keep], signed[keep], True
    return surface, distance, valid


def walls(settings: Settings, m: Motion, obs: Observations) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nearest sensed obstacles: normal (n, w, 2) from the closest point, budget d - clearance, valid."""
    surface, distance, valid = nearest_obstacles(settings, obs)
    offset = (m.position[:, None, :] - surface) * np.where(valid, np.sign(distance), 0.0)[..., None]
    normal = offset / np.maximum(np.linalg.norm(offset, axis=2, keepdims=True), TINY)
    budget = np.where(valid, distance - settings.clearance[:, None], np.inf)
    return normal, budget, valid
