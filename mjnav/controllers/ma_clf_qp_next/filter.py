"""The safety filter: every robot keeps its braking disc in its own share of the free space.

Model (the ideal world, and MuJoCo to within its servo's tracking: `mjnav.actuation`, "ramp"): a
robot's command is the wheel speeds it is to have at the end of the control period dt, within
a dt / R of those at its start (the torque cap, enforced by this filter's wheel box) and never beyond
w_max; the wheels ramp linearly between the two. The filter works on the point half a period ahead,
c = p + (dt / 2) v e (v the speed and e the heading at the period's start): on a line, the ramp moves
c exactly as a held command moves p, c' - c = v' dt. Braking sheds a dt of v a period and keeps
omega, so c moves at most v^2 / (2 a) (`settings.stopping_radius`) until the robot stops, and the
disc b(v) = (1 + kappa) v^2 / (2 a) + tau |v| + floor round c (`settings.disc_terms`) holds the
robot's path up to its stop (kappa: c's own turn as braking turns) and the robot itself between
the steps (floor). Braking keeps the discs nested with room to spare: at least
kappa |v| dt + (1 - kappa) a dt^2 / 2 + tau a dt for |v| >= a dt; from |v| < a dt, c stops in the
period and b(v) - b(0) is left.

Rows, one set per sensed agent j (d the distance from this robot's c to the agent: a robot of the
same kind by its own point half a period ahead, anything else by its centre; n the unit vector from
j to i, delta_i the displacement of c over the period, b_i now and b_i' after it):

  robot of the same kind   b_i' - n . delta_i <= b_i + s+ / 2,       s = d - r - b_i - b_j
  anything else            b_i' + V (|v'| / a + dt) - n . delta_i <= d - r - V dt   (V: how fast it closes)
  obstacle footprint       b_i' - n . delta_i <= d - clearance          (n from its closest point)

V is a mover's sensed closing speed n . v_m plus the velocity error (a mover keeps its velocity
between waypoints, and the distance to a point moving on a line is convex in time, so the closing
speed now bounds it later); for a robot of another kind, or an agent of unknown velocity, the
fleet's top speed; |v'| / a + dt bounds how long braking from v' takes.

For a pair of robots the two rows add up to s' >= s - (s_i+ + s_j+) / 2 >= 0 whenever both
estimates s_i, s_j are at most the true slack s >= 0: the braking discs stay r apart at every
step, and, the rows being linear, so do the discs interpolated between two steps, which hold the
robots (a buffered Voronoi cell of the braking discs, split in the middle of the free gap; after
Zhou, Wang, Bandyopadhyay, Schwager 2017 and Wang, Ames, Egerstedt 2017). An obstacle row keeps
the disc in the half-plane of the footprint's closest point, which holds the (convex) footprint.
Braking satisfies every row at once whenever the invariant held a period before, so in the ideal
world with the sensing assumptions met every step is feasible by construction. Agents that do not
share the rows (movers) get passive safety: the disc stays clear of where the agent can be before
the robot stops; a mover that walks into a stopped robot breaks the row (eased to braking, counted).

Making the rows linear in u = (u1, u2) = (w_r + w_l, w_r - w_l) without losing the guarantee: b
over the box's speed range is bounded by its chords on [v_lo, 0] and [0, v_hi] (exact at the
braking speed, an end of one of them): two rows per agent. At the previous yaw rate omega_b, c's
displacement is exactly linear in v': v0 early + v' late + (dt / 2) (v' e1 - v0 e0) (`ramp_weights`;
e1 the heading at the period's end). The box keeps |omega' - omega_b| <= 2 a dt / L, which turns the
path by at most a t^2 / L (charged (|v0| + |v'|) a dt^3 / (3 L)) and c's lead by a dt^2 / L (charged
|v'| a dt^3 / (2 L)); a normal known only within an angle eps (noise, latency) costs
(1 - cos eps) |n . f| + sin eps |n_perp . f| <= 2 sin(eps / 2) per metre c moves. Charged per |v|,
the rows do not depend on omega' (turning in place is free). At the braking input (|v0| >= a dt)
c turns by at most |v0| |omega_b| dt^2 / 6, which kappa |v0| dt pays for, and the charges come to at
most v_max (7 a dt^3 / (6 L) + 2 dt sin(eps / 2)), which (1 - kappa) a dt^2 / 2 pays for while
v_max (7 dt / (6 L) + 2 sin(eps / 2) / (a dt)) + kappa / 2 <= 1/2, kappa = dt v_max / L
(`Settings.premise`: 0.14 for the default robot at 50 Hz, 0.34 at 20 Hz, 0.55 at 12.5 Hz, 0.69 at
10 Hz). From |v0| < a dt, tau pays for c's turn and the yaw-rate charge; with eps > 0 the cone on
that turn may miss by less than a (sin(eps) omega_max dt^2 / 6)^2 / 2 (under 0.5 um for the default
robot at 50 Hz). Where the premise fails a row can be broken at the braking input: it is eased to
braking and counted (measured, not proven, beyond it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjnav.controllers.base import Observations
from mjnav.controllers.ma_clf_qp_next.settings import Settings
from mjnav.spec import FleetBounds

TINY = 1e-12


@dataclass(frozen=True)
class Motion:
    """What this period's rows need of each robot's own motion (arrays over robots)."""

    position: np.ndarray  # (n, 2) the point half a period ahead, c = p + (dt / 2) v0 e0
    rho: np.ndarray  # (n,) braking disc now, b(v0)
    lo: np.ndarray  # (n, 2) wheel box (right, left), rad/s
    hi: np.ndarray  # (n, 2)
    brake: np.ndarray  # (n, 2) the braking input u_b
    omega_b: np.ndarray  # (n,) its yaw rate
    drive: np.ndarray  # (n, 2) c's displacement over the period per unit of v' at omega_b (norm <= dt)
    drift: np.ndarray  # (n, 2) c's displacement over the period at v' = 0 and omega_b (from v0)
    speed: np.ndarray  # (n,) v0, the speed the period starts at
    v_lo: np.ndarray  # (n,) speed range of the wheel box
    v_hi: np.ndarray


def motion(settings: Settings, obs: Observations, u_prev: np.ndarray) -> Motion:
    """The wheel box round the previous command, the braking input, the point half a period ahead and
    the braking disc now, and that point's displacement over the period as a function of v'."""
    dt, R, L = settings.period, settings.wheel_radius, settings.track
    wheels = np.column_stack([(u_prev[:, 0] + u_prev[:, 1]) / 2, (u_prev[:, 0] - u_prev[:, 1]) / 2])
    step, limit = settings.wheel_step[:, None], settings.max_wheel_speed[:, None]
    lo, hi = np.maximum(wheels - step, -limit), np.minimum(wheels + step, limit)
    v0 = R * u_prev[:, 0] / 2  # the ramp starts where the last one ended (`mjnav.actuation`)
    shed = np.sign(v0) * np.minimum(np.abs(v0), settings.braking * dt)
    brake = np.column_stack([u_prev[:, 0] - 2 * shed / R, u_prev[:, 1]])
    brake_wheels = np.clip(np.column_stack([(brake[:, 0] + brake[:, 1]) / 2, (brake[:, 0] - brake[:, 1]) / 2]), lo, hi)
    brake = np.column_stack([brake_wheels.sum(axis=1), brake_wheels[:, 0] - brake_wheels[:, 1]])
    omega_b = R * u_prev[:, 1] / L
    yaw = obs.pose[:, 2]
    e0 = np.column_stack([np.cos(yaw), np.sin(yaw)])
    e1 = np.column_stack([np.cos(yaw + omega_b * dt), np.sin(yaw + omega_b * dt)])
    early, late = ramp_weights(yaw, omega_b * dt, dt)  # p' - p = v0 early + v' late
    v_lo, v_hi = R * (lo[:, 0] + lo[:, 1]) / 2, R * (hi[:, 0] + hi[:, 1]) / 2
    return Motion(obs.pose[:, :2] + dt / 2 * v0[:, None] * e0, settings.disc(v0), lo, hi, brake, omega_b,
                  late + dt / 2 * e1, v0[:, None] * (early - dt / 2 * e0), v0, v_lo, v_hi)


def ramp_weights(yaw: np.ndarray, turn: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) twice: the integrals over the period of (1 - t / dt) e(yaw + turn t / dt) and of
    (t / dt) e(...) dt, so that a speed ramping from v0 to v' at a constant yaw rate moves the
    robot by v0 early + v' late."""
    th = np.asarray(turn, dtype=float)
    small = np.abs(th) < 1e-4
    safe = np.where(small, 1.0, th)
    # int_0^1 e^(i th s) ds and int_0^1 s e^(i th s) ds, by series where th is small
    whole = np.where(small, 1 - th**2 / 6 + 1j * (th / 2 - th**3 / 24), (np.exp(1j * safe) - 1) / (1j * safe))
    later = np.where(small, 0.5 - th**2 / 8 + 1j * (th / 3 - th**3 / 30),
                     np.exp(1j * safe) / (1j * safe) - (np.exp(1j * safe) - 1) / (1j * safe) ** 2)
    start = np.exp(1j * np.asarray(yaw)) * dt
    early, late = start * (whole - later), start * later
    return np.column_stack([early.real, early.imag]), np.column_stack([late.real, late.imag])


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
    rho_start, rho_end = settings.disc(start, a), settings.disc(end, a)
    kappa, tau, _ = settings.disc_terms
    tangent = (1 + kappa) * start / a + tau * np.sign(start)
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
    dt, R, a, L = settings.period, settings.wheel_radius, settings.braking, settings.track
    slope, icpt, sign = _pieces(settings, m)  # (n, 2): b is convex, so its chords bound it from above
    along = np.einsum("nkj,nj->nk", normal, m.drive) / dt
    heading = m.drive / np.maximum(np.linalg.norm(m.drive, axis=1, keepdims=True), TINY)
    across = np.abs(normal[..., 0] * heading[:, None, 1] - normal[..., 1] * heading[:, None, 0])
    cone = (1 - np.cos(eps)) * np.abs(along) + np.sin(eps) * across
    # a yaw rate other than omega_b within the box: the path's heading errs by up to a t^2 / L, and the
    # point half a period ahead turns by up to a dt^2 / L more (`settings.disc_terms`)
    per_speed = (dt * cone + 5 * a[:, None] * dt**3 / (6 * L[:, None]))[..., None]
    v_coef = (slope[:, None, :] + passive[..., None] * sign[:, None, :] / a[:, None, None]
              - dt * along[..., None] + sign[:, None, :] * per_speed)
    drift = np.einsum("nkj,nj->nk", normal, m.drift)
    fixed = (drift - np.abs(m.speed)[:, None] * a[:, None] * dt**3 / (3 * L[:, None])
             - np.sin(eps) * np.linalg.norm(m.drift, axis=1)[:, None] - passive * dt)
    rhs = budget[..., None] - icpt[:, None, :] + fixed[..., None]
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
    # a robot of the same kind keeps its disc round its point half a period ahead, as this one does
    ahead = np.where((shares & known)[..., None], centre + vel * dt / 2, centre)
    error = np.where(shares, error + np.where(known, e_v, bounds.max_speed) * dt / 2, error)
    offset = m.position[:, None, :] - np.where(np.isfinite(ahead), ahead, 0.0)
    distance = np.linalg.norm(offset, axis=2)
    normal = offset / np.maximum(distance, TINY)[..., None]
    closing = np.maximum(np.einsum("nkj,nkj->nk", normal, np.where(known[..., None], vel, 0.0)), 0.0) + e_v
    other_speed = np.where(mover, closing, other_speed)
    clearance = np.where(np.isfinite(obs.neighbor_clearance), obs.neighbor_clearance,
                         settings.safety_radius[:, None])
    margin = distance - error - clearance
    eps = np.arcsin(np.clip(error / np.maximum(distance - error, TINY), 0.0, 1.0))
    theirs = settings.disc(robot_speed, bounds.min_braking)
    slack = np.where(shares, margin - m.rho[:, None] - theirs, margin)
    budget = np.where(shares, m.rho[:, None] + np.maximum(slack, 0.0) / 2, margin - other_speed * dt)
    passive = np.where(shares, 0.0, other_speed)
    good = valid & np.all(np.isfinite(pos), axis=2)
    return Agents(good, shares & good, centre, normal, slack, np.where(good, eps, 0.0), np.where(good, passive, 0.0),
                  np.where(good, budget, np.inf), blind)


def nearest_obstacles(settings: Settings, obs: Observations, points: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each robot's nearest sensed obstacles (at most `max_obstacles`) to `points` (n, 2; default
    the robots' centres): closest footprint points (n, w, 2), signed distances (n, w) (< 0 inside)
    and which slots are real (n, w)."""
    points = obs.pose[:, :2] if points is None else points
    w = settings.max_obstacles if int(obs.obstacle_counts.max(initial=0)) else 0
    n = len(obs)
    surface, distance, valid = np.zeros((n, w, 2)), np.full((n, w), np.inf), np.zeros((n, w), dtype=bool)
    for i in np.flatnonzero(obs.obstacle_counts):
        sensed = obs.obstacles[i]
        assert sensed is not None
        closest, signed = sensed.closest(points[i])
        keep = np.argsort(signed)[:w]
        surface[i, :len(keep)], distance[i, :len(keep)], valid[i, :len(keep)] = closest[keep], signed[keep], True
    return surface, distance, valid


def walls(settings: Settings, m: Motion, obs: Observations) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nearest sensed obstacles: normal (n, w, 2) from the closest point, budget d - clearance, valid."""
    surface, distance, valid = nearest_obstacles(settings, obs, m.position)
    offset = (m.position[:, None, :] - surface) * np.where(valid, np.sign(distance), 0.0)[..., None]
    normal = offset / np.maximum(np.linalg.norm(offset, axis=2, keepdims=True), TINY)
    budget = np.where(valid, distance - settings.clearance[:, None], np.inf)
    return normal, budget, valid
