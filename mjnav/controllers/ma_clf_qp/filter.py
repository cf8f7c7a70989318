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

import math
from dataclasses import dataclass

import numpy as np

from mjnav import jit
from mjnav.controllers.base import Observations
from mjnav.controllers.ma_clf_qp.settings import Settings, disc_radius_compiled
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
    # numpy's complex product rounds as its own (a fused multiply-add where the CPU has one): kept numpy
    early, late = ramp_weights(obs.pose[:, 2], R * u_prev[:, 1] / L * dt, dt)  # p' - p = v0 early + v' late
    out = np.empty((len(u_prev), MOTION_COLUMNS))
    _motion(np.asarray(u_prev, dtype=float), obs.pose, settings.wheel_step, settings.max_wheel_speed, R, L,
            settings.braking, dt, *settings.disc_terms, early, late, out)
    return Motion(position=out[:, 0:2], rho=out[:, 2], lo=out[:, 3:5], hi=out[:, 5:7], brake=out[:, 7:9],
                  omega_b=out[:, 9], drive=out[:, 10:12], drift=out[:, 12:14], speed=out[:, 14], v_lo=out[:, 15],
                  v_hi=out[:, 16])


MOTION_COLUMNS = 17  # `_motion`'s output, one row per robot: the fields of `Motion` side by side


def maximum(a: float, b: float) -> float:
    """np.maximum of two floats: NaN if either is."""
    if a != a or b != b:
        return math.nan
    return a if a > b else b


def minimum(a: float, b: float) -> float:
    """np.minimum of two floats: NaN if either is."""
    if a != a or b != b:
        return math.nan
    return a if a < b else b


def sign(a: float) -> float:
    """np.sign of a float."""
    if a != a:
        return math.nan
    return 1.0 if a > 0 else (-1.0 if a < 0 else 0.0)


def _motion(u_prev: np.ndarray, pose: np.ndarray, step: np.ndarray, limit: np.ndarray, R: np.ndarray, L: np.ndarray,
            braking: np.ndarray, dt: float, kappa: float, tau: float, floor: float, early: np.ndarray, late: np.ndarray,
            out: np.ndarray) -> None:
    """`motion`, robot by robot, into out (n, MOTION_COLUMNS)."""
    for i in range(u_prev.shape[0]):
        u1, u2 = u_prev[i, 0], u_prev[i, 1]
        lo_r, lo_l = maximum((u1 + u2) / 2 - step[i], -limit[i]), maximum((u1 - u2) / 2 - step[i], -limit[i])
        hi_r, hi_l = minimum((u1 + u2) / 2 + step[i], limit[i]), minimum((u1 - u2) / 2 + step[i], limit[i])
        v0 = R[i] * u1 / 2  # the ramp starts where the last one ended (`mjnav.actuation`)
        shed = sign(v0) * minimum(abs(v0), braking[i] * dt)
        b1 = u1 - 2 * shed / R[i]
        brake_r = minimum(maximum((b1 + u2) / 2, lo_r), hi_r)
        brake_l = minimum(maximum((b1 - u2) / 2, lo_l), hi_l)
        omega_b = R[i] * u2 / L[i]
        yaw = pose[i, 2]
        e0x, e0y = math.cos(yaw), math.sin(yaw)
        e1x, e1y = math.cos(yaw + omega_b * dt), math.sin(yaw + omega_b * dt)
        early_x, early_y, late_x, late_y = early[i, 0], early[i, 1], late[i, 0], late[i, 1]
        out[i, 0] = pose[i, 0] + dt / 2 * v0 * e0x
        out[i, 1] = pose[i, 1] + dt / 2 * v0 * e0y
        out[i, 2] = disc_radius_compiled(abs(v0), braking[i], kappa, tau, floor)
        out[i, 3], out[i, 4], out[i, 5], out[i, 6] = lo_r, lo_l, hi_r, hi_l
        out[i, 7], out[i, 8] = brake_r + brake_l, brake_r - brake_l
        out[i, 9] = omega_b
        out[i, 10], out[i, 11] = late_x + dt / 2 * e1x, late_y + dt / 2 * e1y
        out[i, 12], out[i, 13] = v0 * (early_x - dt / 2 * e0x), v0 * (early_y - dt / 2 * e0y)
        out[i, 14] = v0
        out[i, 15], out[i, 16] = R[i] * (lo_r + lo_l) / 2, R[i] * (hi_r + hi_l) / 2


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


maximum, minimum, sign = jit.njit(maximum), jit.njit(minimum), jit.njit(sign)
_motion = jit.njit(_motion)


def wheel_rows(settings: Settings, m: Motion) -> tuple[np.ndarray, np.ndarray]:
    """The wheel box as rows G u <= H: w_r <= hi_r, -w_r <= -lo_r, w_l <= hi_l, -w_l <= -lo_l."""
    box = np.array([[0.5, 0.5], [-0.5, -0.5], [0.5, -0.5], [-0.5, 0.5]])
    G = np.broadcast_to(box, (len(m.lo), 4, 2))
    H = np.column_stack([m.hi[:, 0], -m.lo[:, 0], m.hi[:, 1], -m.lo[:, 1]])
    return G, H


def _pieces(lo: float, hi: float, a: float, kappa: float, tau: float, floor: float
            ) -> tuple[float, float, float, float, float, float]:
    """Chords of rho over [v_lo, 0] and [0, v_hi] (or the whole box range when 0 is outside it).

    Returns slope, intercept and the sign of v on the first piece, then on the second. A piece of
    zero width gets the tangent (a subgradient), which lies below rho and so never restricts.
    """
    mid = minimum(maximum(0.0, lo), hi)
    first = _piece(lo, mid, a, kappa, tau, floor)
    second = _piece(mid, hi, a, kappa, tau, floor)
    return first[0], first[1], -1.0 if lo < 0 else 1.0, second[0], second[1], 1.0 if hi > 0 else -1.0


def _piece(start: float, end: float, a: float, kappa: float, tau: float, floor: float) -> tuple[float, float]:
    """(slope, intercept) of rho's chord over [start, end], or its tangent at start if that is empty."""
    rho_start = disc_radius_compiled(abs(start), a, kappa, tau, floor)
    width = end - start
    if width > TINY:
        slope = (disc_radius_compiled(abs(end), a, kappa, tau, floor) - rho_start) / width
    else:
        slope = (1 + kappa) * start / a + tau * sign(start)
    return slope, rho_start - slope * start


def rows(settings: Settings, m: Motion, normal: np.ndarray, eps: np.ndarray, passive: np.ndarray,
         budget: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two rows G u <= H per agent (n, k), one per speed piece: rho(v') + passive T(v') - n . delta(u) <= budget.

    normal (n, k, 2) from the agent to this robot; eps (n, k) the angle it is known within;
    passive (n, k) the speed of an agent that does not share the rows (0 for one that does and for
    obstacles); budget (n, k) the right-hand side. Invalid slots get rows that never bind.
    The rows do not depend on omega: turning in place is always allowed.
    """
    n, k = valid.shape
    G, H = np.zeros((n, 2 * k, 2)), np.empty((n, 2 * k))
    _rows(settings.period, settings.period**3, settings.wheel_radius, settings.braking, settings.track,
          *settings.disc_terms, m.v_lo, m.v_hi, m.drive, m.drift, m.speed, normal, eps, passive, budget, valid, G, H)
    return G, H


def _rows(dt: float, dt3: float, R: np.ndarray, a: np.ndarray, L: np.ndarray, kappa: float, tau: float, floor: float,
          v_lo: np.ndarray, v_hi: np.ndarray, drive: np.ndarray, drift: np.ndarray, speed: np.ndarray,
          normal: np.ndarray, eps: np.ndarray, passive: np.ndarray, budget: np.ndarray, valid: np.ndarray,
          G: np.ndarray, H: np.ndarray) -> None:
    """`rows`, robot by robot and agent by agent, into G (n, 2 k, 2; zeros) and H (n, 2 k)."""
    n, k = valid.shape
    for i in range(n):
        pieces = _pieces(v_lo[i], v_hi[i], a[i], kappa, tau, floor)  # b is convex: its chords bound it from above
        size = maximum(math.sqrt(drive[i, 0] ** 2 + drive[i, 1] ** 2), TINY)
        head_x, head_y = drive[i, 0] / size, drive[i, 1] / size
        drift_size = math.sqrt(drift[i, 0] ** 2 + drift[i, 1] ** 2)
        # a yaw rate other than omega_b within the box: the path's heading errs by up to a t^2 / L, and the
        # point half a period ahead turns by up to a dt^2 / L more (`settings.disc_terms`)
        turn = 5 * a[i] * dt3 / (6 * L[i])
        lead = abs(speed[i]) * a[i] * dt3 / (3 * L[i])
        for j in range(k):
            nx, ny, e = normal[i, j, 0], normal[i, j, 1], eps[i, j]
            along = (nx * drive[i, 0] + ny * drive[i, 1]) / dt
            across = abs(nx * head_y - ny * head_x)
            cone = (1 - math.cos(e)) * abs(along) + math.sin(e) * across
            per_speed = dt * cone + turn
            fixed = (nx * drift[i, 0] + ny * drift[i, 1]) - lead - math.sin(e) * drift_size - passive[i, j] * dt
            ok = valid[i, j] and math.isfinite(budget[i, j])
            for p in range(2):
                slope, icpt, sign = pieces[3 * p], pieces[3 * p + 1], pieces[3 * p + 2]
                if ok:
                    v_coef = slope + passive[i, j] * sign / a[i] - dt * along + sign * per_speed
                    G[i, 2 * j + p, 0] = R[i] / 2 * v_coef
                    H[i, 2 * j + p] = budget[i, j] - icpt + fixed
                else:
                    H[i, 2 * j + p] = math.inf


_piece, _pieces, _rows = jit.njit(_piece), jit.njit(_pieces), jit.njit(_rows)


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
    n, k = obs.neighbor_ids.shape
    good, shares, blind = np.empty((n, k), dtype=bool), np.empty((n, k), dtype=bool), np.empty(n, dtype=bool)
    centre, normal, values = np.empty((n, k, 2)), np.empty((n, k, 2)), np.empty((4, n, k))
    _agents(settings.period, *settings.disc_terms, bounds.centre_acceleration, bounds.max_acceleration,
            bounds.max_speed, max(bounds.mover_speed, bounds.max_speed), bounds.min_braking,
            obs.neighbor_ids, obs.neighbor_positions, obs.neighbor_velocities, obs.neighbor_age,
            obs.neighbor_cooperative, obs.neighbor_headings, obs.neighbor_clearance, obs.position_error,
            obs.velocity_error, settings.safety_radius, m.position, m.rho, good, shares, blind, centre, normal, values)
    slack, eps, passive, budget = values
    return Agents(good, shares, centre, normal, slack, eps, passive, budget, blind)


def _agents(dt: float, kappa: float, tau: float, floor: float, centre_acceleration: float, max_acceleration: float,
            max_speed: float, fastest: float, min_braking: float, ids: np.ndarray, pos: np.ndarray, vel: np.ndarray,
            age: np.ndarray, cooperative: np.ndarray, headings: np.ndarray, clearances: np.ndarray,
            position_error: np.ndarray, velocity_error: np.ndarray, safety_radius: np.ndarray, position: np.ndarray,
            rho: np.ndarray, good: np.ndarray, shared: np.ndarray, blind: np.ndarray, centre: np.ndarray,
            normal: np.ndarray, values: np.ndarray) -> None:
    """`agents`, robot by robot and agent by agent: the fields of `Agents` (slack, eps, passive and
    budget stacked in values (4, n, k)); `fastest` is the fleet's top speed, movers' included."""
    n, k = ids.shape
    for i in range(n):
        e_p, e_v = position_error[i], velocity_error[i]
        blind[i] = False
        for j in range(k):
            valid = ids[i, j] >= 0
            px, py, vx, vy, t = pos[i, j, 0], pos[i, j, 1], vel[i, j, 0], vel[i, j, 1], age[i, j]
            placed = math.isfinite(px) and math.isfinite(py)
            blind[i] = blind[i] or (valid and not placed)
            known = math.isfinite(vx) and math.isfinite(vy)
            kvx, kvy = (vx, vy) if known else (0.0, 0.0)
            shares = valid and cooperative[i, j]
            speed = math.sqrt(kvx**2 + kvy**2)
            robot_speed = minimum(speed + e_v + max_acceleration * t, max_speed) if known else max_speed
            # a robot of the same kind: carried forward at its velocity over the reading's age.
            # a mover keeps its velocity between waypoints (`MoverSpec`): carried forward over the reading's
            # age, it closes at its speed towards the robot; a turn at a waypoint breaks that (eased, counted).
            # Anything else of unknown motion: held where it was read, moving at most at the fastest speed.
            mover = known and not math.isfinite(headings[i, j]) and not shares
            cx, cy = (px + vx * t, py + vy * t) if (shares and known) or mover else (px, py)
            if mover:
                error = e_p + e_v * t
            elif not shares:
                error = e_p + fastest * t
            elif known:
                error = e_p + e_v * t + centre_acceleration * t * (t + 2 * dt) / 2
            else:
                error = e_p + max_speed * t
            # a robot of the same kind keeps its disc round its point half a period ahead, as this one does
            ax, ay = (cx + vx * dt / 2, cy + vy * dt / 2) if shares and known else (cx, cy)
            if shares:
                error = error + (e_v if known else max_speed) * dt / 2
            ox = position[i, 0] - (ax if math.isfinite(ax) else 0.0)
            oy = position[i, 1] - (ay if math.isfinite(ay) else 0.0)
            distance = math.sqrt(ox**2 + oy**2)
            nx, ny = ox / maximum(distance, TINY), oy / maximum(distance, TINY)
            closing = maximum(nx * kvx + ny * kvy, 0.0) + e_v
            other_speed = closing if mover else fastest
            clearance = clearances[i, j] if math.isfinite(clearances[i, j]) else safety_radius[i]
            margin = distance - error - clearance
            eps = math.asin(minimum(maximum(error / maximum(distance - error, TINY), 0.0), 1.0))
            if shares:
                theirs = disc_radius_compiled(abs(robot_speed), min_braking, kappa, tau, floor)
                slack = margin - rho[i] - theirs
                budget = rho[i] + maximum(slack, 0.0) / 2
            else:
                slack = margin
                budget = margin - other_speed * dt
            ok = valid and placed
            good[i, j], shared[i, j] = ok, shares and ok
            centre[i, j, 0], centre[i, j, 1], normal[i, j, 0], normal[i, j, 1] = cx, cy, nx, ny
            values[0, i, j] = slack
            values[1, i, j] = eps if ok else 0.0
            values[2, i, j] = (0.0 if shares else other_speed) if ok else 0.0
            values[3, i, j] = budget if ok else math.inf


_agents = jit.njit(_agents)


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
