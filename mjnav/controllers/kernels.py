"""Parts of the default preset's batched decision as compiled loops over robots and neighbours (numba).

`MaClfQpBatch` computes every rule with numpy over (robots, neighbours) arrays. At N = 100 the
avoidance rows take about sixty array operations per control step and the tie-break's blocking
weight about twenty, each costing microseconds whatever its size, so their fixed cost dominates
(0.4 and 0.1 ms a step). These loops compute the same numbers, neighbour by neighbour, in tens
of microseconds. The numpy versions stay the fallback without numba, and `tests/test_batch.py`
checks that the two agree.

Every formula is the numpy version's, in the same order (see `MaClfQp.reciprocal_rows` and
`detour_goal` for the why of each); NaN propagates as in numpy (an unknown reading makes an
unsatisfiable row).
"""

from __future__ import annotations

import math

import numpy as np

from mjnav import jit
from mjnav.controllers.ma_clf_qp import BLOCKING_COS, IMPOSSIBLE

AVAILABLE = jit.AVAILABLE

# per-robot inputs, columns of one (n, OWN_COLUMNS) array (fewer arguments: each costs a call)
(P0_X, P0_Y, X, Y, L_A, POSITION_ERROR, VELOCITY_ERROR, ACCEL, UNKNOWN_SPEED, TRACK, OWN_RIM, OWN_VX, OWN_VY,
 HORIZON, SPEED_DEPENDENT, LAG, NEIGHBOR_ACCEL, SPLIT, VX, VY, YAW_RATE, YAW, HALF_R) = range(23)
OWN_COLUMNS = 23


def _maximum(a: float, b: float) -> float:
    """np.maximum: NaN if either is NaN."""
    if a != a or b != b:
        return math.nan
    return a if a > b else b


def _zero_if_nan(a: float) -> float:
    return 0.0 if a != a else a


def _firm(closing: float, vx: float, vy: float, rate: float, lookahead: float, age: float, period: float,
          neighbor_accel: float, track: float) -> float:
    """`MaClfQpBatch.firm_closing` for one reading."""
    known = math.isfinite(rate) and math.isfinite(vx) and math.isfinite(vy)
    if known:
        speed = math.sqrt(vx * vx + vy * vy)
        change = neighbor_accel * (1 + 2 * lookahead / track) + speed * abs(rate) + lookahead * rate * rate
    else:
        change = math.inf
    away = _zero_if_nan(_maximum(-closing - change * (age + period), 0.0))
    return closing if closing >= 0 else -away


def _rows(own: np.ndarray, jac: np.ndarray, valid: np.ndarray, now0: np.ndarray,
          vel: np.ndarray, clearance: np.ndarray, coop: np.ndarray, heading: np.ndarray, rate: np.ndarray,
          age: np.ndarray, period: float, coef: np.ndarray, rhs: np.ndarray, unknown: np.ndarray,
          blind: np.ndarray) -> None:
    n, k_max = valid.shape
    for i in range(n):
        o = own[i]
        l_a = o[L_A]
        count, is_blind = 0, False
        for k in range(k_max):
            coef[i, k, 0] = coef[i, k, 1] = 0.0
            rhs[i, k] = -math.inf
            if not valid[i, k]:
                continue
            vx, vy, a = vel[i, k, 0], vel[i, k, 1], age[i, k]
            known = math.isfinite(vx) and math.isfinite(vy)
            now_x = now0[i, k, 0] + (vx * a if known else 0.0)
            now_y = now0[i, k, 1] + (vy * a if known else 0.0)
            slop = (o[POSITION_ERROR] + o[VELOCITY_ERROR] * a + 0.5 * o[ACCEL] * a * a
                    + (0.0 if known else o[UNKNOWN_SPEED] * a))
            bad_pos = not (math.isfinite(now_x) and math.isfinite(now_y))
            theta_raw, r_raw = heading[i, k], rate[i, k]
            has_heading = math.isfinite(theta_raw)
            bad_vel = (not known or (has_heading and not math.isfinite(r_raw) and l_a > 0)) and not bad_pos
            count += bad_pos or bad_vel
            is_blind = is_blind or bad_pos
            theta = theta_raw if has_heading else 0.0
            l_j = l_a if has_heading else 0.0
            fr = r_raw if math.isfinite(r_raw) else 0.0
            c, s = math.cos(theta), math.sin(theta)
            px, py = now_x + l_j * c, now_y + l_j * s
            zx, zy = _zero_if_nan(vx), _zero_if_nan(vy)
            if bad_vel:
                pvx = pvy = 0.0
            else:
                pvx, pvy = zx - l_j * fr * s, zy + l_j * fr * c
            reach = clearance[i, k] + l_a + l_j + slop
            ox, oy = o[P0_X] - px, o[P0_Y] - py
            d = math.sqrt(ox * ox + oy * oy)
            scale = _maximum(_zero_if_nan(d), 1e-9)
            nx, ny = ox / scale, oy / scale
            their_rim = o[UNKNOWN_SPEED] if bad_vel else math.sqrt(zx * zx + zy * zy) + abs(fr) * o[TRACK] / 2
            fastest = _maximum(o[OWN_RIM], their_rim)
            tau = o[HORIZON]
            if o[SPEED_DEPENDENT] > 0:
                tau = _maximum(fastest / o[ACCEL] + period + o[LAG], o[HORIZON])
            total = _maximum(d - reach, 0.0) / tau
            own_closing = -(nx * o[OWN_VX] + ny * o[OWN_VY])
            other = nx * pvx + ny * pvy + o[VELOCITY_ERROR]
            other_firm = _firm(other, vx, vy, r_raw, l_j, a, period, o[NEIGHBOR_ACCEL], o[TRACK])
            if o[SPLIT] > 0:
                own_firm = _firm(own_closing, o[VX], o[VY], o[YAW_RATE], l_a, 0.0, period,
                                 o[NEIGHBOR_ACCEL], o[TRACK])
                shared = 0.5 * (total + own_firm - other_firm)
            else:
                shared = 0.5 * total - _maximum(other - 0.5 * total, 0.0) + _maximum(-other_firm, 0.0)
            if bad_vel:
                allowed = total - o[UNKNOWN_SPEED]
            elif coop[i, k]:
                allowed = shared
            else:
                allowed = total - _maximum(other, 0.0)
            dx = nx * jac[i, 0, 0] + ny * jac[i, 1, 0]
            dy = nx * jac[i, 0, 1] + ny * jac[i, 1, 1]
            if d < reach:  # the points no longer keep the centres apart: guard the centres (`centre_guard`)
                cx, cy = o[X] - now_x, o[Y] - now_y
                distance = math.sqrt(cx * cx + cy * cy)
                gap = _maximum(distance, 1e-9)
                cnx, cny = cx / gap, cy / gap
                centre_total = _maximum(distance - (clearance[i, k] + slop), 0.0) / tau
                centre_other = cnx * (0.0 if vx != vx else vx) + cny * (0.0 if vy != vy else vy) + o[VELOCITY_ERROR]
                if bad_vel:
                    allowed = centre_total - o[UNKNOWN_SPEED]
                elif coop[i, k]:
                    allowed = 0.5 * centre_total - _maximum(centre_other - 0.5 * centre_total, 0.0)
                else:
                    allowed = centre_total - _maximum(centre_other, 0.0)
                # the centre moves along the heading only: d centre / d u = dt (R / 2) (cos, sin) on u1
                dx = cnx * (period * (o[HALF_R] * math.cos(o[YAW]))) + cny * (period * (o[HALF_R] * math.sin(o[YAW])))
                dy = 0.0
            bound = -period * allowed
            if bound != bound:
                bound = IMPOSSIBLE
            length = math.sqrt(dx * dx + dy * dy)
            if length > 1e-9:
                coef[i, k, 0], coef[i, k, 1] = dx / length, dy / length
                rhs[i, k] = bound / length
            else:
                rhs[i, k] = IMPOSSIBLE if bound > 1e-12 else -math.inf
        unknown[i], blind[i] = count, is_blind


def _clip01(a: float) -> float:
    """np.clip(a, 0, 1): NaN stays NaN."""
    if a != a:
        return a
    return 0.0 if a < 0.0 else (1.0 if a > 1.0 else a)


def _blocking(position: np.ndarray, target: np.ndarray, blockers: np.ndarray, valid: np.ndarray,
              tie_range: np.ndarray, r_eff: np.ndarray, weight: np.ndarray) -> None:
    for i in range(len(position)):
        gx, gy = target[i, 0] - position[i, 0], target[i, 1] - position[i, 1]
        goal_distance = math.sqrt(gx * gx + gy * gy)
        scale = _maximum(goal_distance, 1e-9)
        hx, hy = gx / scale, gy / scale
        span = _maximum(tie_range[i] - r_eff[i], 1e-9)
        w = 0.0
        for b in range(blockers.shape[1]):
            if not valid[i, b]:
                continue
            ox, oy = blockers[i, b, 0] - position[i, 0], blockers[i, b, 1] - position[i, 1]
            dist = _maximum(math.sqrt(ox * ox + oy * oy), 1e-9)
            near = _clip01((tie_range[i] - dist) / span)
            ahead = _clip01(((ox * hx + oy * hy) / dist - BLOCKING_COS) / (1 - BLOCKING_COS))
            before = _clip01((goal_distance - dist) / r_eff[i])
            w = _maximum(w, near * ahead * before)
        weight[i] = w


_maximum, _zero_if_nan, _clip01, _firm = (jit.njit(_maximum), jit.njit(_zero_if_nan), jit.njit(_clip01),
                                          jit.njit(_firm))
_rows_compiled, _blocking_compiled = jit.njit(_rows), jit.njit(_blocking)


def reciprocal_rows(own: np.ndarray, jac: np.ndarray, valid: np.ndarray, now: np.ndarray,
                    vel: np.ndarray, clearance: np.ndarray, coop: np.ndarray, heading: np.ndarray, rate: np.ndarray,
                    age: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """coef (n, k, 2), rhs (n, k), unknown readings (n,) and blind (n,); a plain Python loop without numba
    (slow: use `MaClfQpBatch.reciprocal_rows_numpy` then)."""
    n, k = valid.shape
    coef, rhs = np.empty((n, k, 2)), np.empty((n, k))
    unknown, blind = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.bool_)
    c = np.ascontiguousarray
    _rows_compiled(c(own), c(jac), c(valid), c(now), c(vel), c(clearance), c(coop), c(heading), c(rate), c(age),
                   float(period), coef, rhs, unknown, blind)
    return coef, rhs, unknown, blind


def blocking_weight(position: np.ndarray, target: np.ndarray, blockers: np.ndarray, valid: np.ndarray,
                    tie_range: np.ndarray, r_eff: np.ndarray) -> np.ndarray:
    """(n,) how much something blocks each robot's way to its target (`MaClfQpBatch.detour_goal`)."""
    weight = np.empty(len(position))
    _blocking_compiled(np.ascontiguousarray(position, dtype=float), np.ascontiguousarray(target, dtype=float),
                       np.ascontiguousarray(blockers, dtype=float), np.ascontiguousarray(valid),
                       np.ascontiguousarray(tie_range, dtype=float), np.ascontiguousarray(r_eff, dtype=float), weight)
    return weight
