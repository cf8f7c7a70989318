"""An exact solver for the controller's QP over the 2-D input, batched over robots.

Every robot's problem has two input variables u and one CLF slack delta:

    min  |u|^2 + rho delta   s.t.   G u <= h (input box, turn band, safety rows),
                                     c . u - delta <= b,  delta >= 0     (soft CLF; hard: delta = 0)

With the slack's linear penalty, delta = max(c . u - b, 0), so the cost is the convex piecewise
quadratic |u|^2 + rho max(c . u - b, 0) over the polygon G u <= h. Its minimum is the better of
two projections of a point onto a polygon: of 0 onto {G u <= h, c . u <= b}, and of -rho c / 2
onto {G u <= h, c . u >= b} (where the cost is |u + rho c / 2|^2 up to a constant).

Each projection is Seidel's incremental method for strictly convex LP-type problems: take the
rows in order; while the optimum of the rows so far satisfies the next row it stays optimal,
otherwise the new optimum lies on that row's line and is a clamped 1-D projection over the
interval the earlier rows leave. Exact in at most M^2 / 2 row evaluations for M rows, without
iterations to converge or tolerances to tune. With numba it runs as a compiled loop per robot
(about 1 us for 50 rows); without numba the same method is vectorised over robots with numpy.
"""

from __future__ import annotations

import numpy as np

from mjnav import jit

FEASIBILITY = 1e-9  # a row violated by less than this holds (rows have unit-norm coefficients)
PARALLEL = 1e-12  # |g_j . d| below this: row j is parallel to the line being searched



def _project_one(p: np.ndarray, G: np.ndarray, h: np.ndarray, x: np.ndarray) -> bool:
    """min |x - p|^2 s.t. G x <= h for one robot, written into x; False if the rows are infeasible."""
    x[0], x[1] = p[0], p[1]
    for i in range(G.shape[0]):
        gx, gy, hi = G[i, 0], G[i, 1], h[i]
        if gx * x[0] + gy * x[1] <= hi + FEASIBILITY:
            continue
        norm_sq = gx * gx + gy * gy
        if norm_sq < PARALLEL:  # 0 . x <= h < 0
            return False
        # the line g . x = h: x0 + t d
        x0x, x0y = gx * hi / norm_sq, gy * hi / norm_sq
        inv = 1.0 / np.sqrt(norm_sq)
        dx, dy = -gy * inv, gx * inv
        t = dx * (p[0] - x0x) + dy * (p[1] - x0y)
        lo, up = -np.inf, np.inf
        for j in range(i):
            gd = G[j, 0] * dx + G[j, 1] * dy
            room = h[j] - (G[j, 0] * x0x + G[j, 1] * x0y)
            if gd > PARALLEL:
                up = min(up, room / gd)
            elif gd < -PARALLEL:
                lo = max(lo, room / gd)
            elif room < -FEASIBILITY:
                return False
        if lo > up + FEASIBILITY:
            return False
        t = min(max(t, lo), up)
        x[0], x[1] = x0x + t * dx, x0y + t * dy
    return True


def _project_loop(P: np.ndarray, G: np.ndarray, H: np.ndarray, X: np.ndarray, ok: np.ndarray) -> None:
    for k in range(P.shape[0]):
        ok[k] = _project_one(P[k], G[k], H[k], X[k])


_project_one = jit.njit(_project_one)  # the loop below calls the compiled one
_project_loop_compiled = jit.njit(_project_loop)


def project_numpy(P: np.ndarray, G: np.ndarray, H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The same method, vectorised over robots: rows in order, every robot that violates row i at once."""
    n, m = H.shape
    X = P.astype(float).copy()
    ok = np.ones(n, dtype=bool)
    for i in range(m):
        g, hi = G[:, i], H[:, i]
        bad = ok & (np.einsum("kj,kj->k", g, X) > hi + FEASIBILITY)
        if not bad.any():
            continue
        rows = np.flatnonzero(bad)
        g, hi, p = g[rows], hi[rows], P[rows]
        norm_sq = np.einsum("kj,kj->k", g, g)
        degenerate = norm_sq < PARALLEL
        safe = np.where(degenerate, 1.0, norm_sq)
        x0 = g * (hi / safe)[:, None]
        d = np.column_stack([-g[:, 1], g[:, 0]]) / np.sqrt(safe)[:, None]
        t = np.einsum("kj,kj->k", d, p - x0)
        earlier_g, earlier_h = G[rows, :i], H[rows, :i]
        gd = np.einsum("kij,kj->ki", earlier_g, d)
        room = earlier_h - np.einsum("kij,kj->ki", earlier_g, x0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = room / gd
        up = np.min(np.where(gd > PARALLEL, ratio, np.inf), axis=1, initial=np.inf)
        lo = np.max(np.where(gd < -PARALLEL, ratio, -np.inf), axis=1, initial=-np.inf)
        parallel_bad = np.any((np.abs(gd) <= PARALLEL) & (room < -FEASIBILITY), axis=1)
        feasible = ~degenerate & ~parallel_bad & (lo <= up + FEASIBILITY)
        t = np.clip(t, lo, np.maximum(lo, up))
        X[rows] = np.where(feasible[:, None], x0 + t[:, None] * d, X[rows])
        ok[rows] = feasible
    return X, ok


def project(P: np.ndarray, G: np.ndarray, H: np.ndarray, *, use_numba: bool | None = None
            ) -> tuple[np.ndarray, np.ndarray]:
    """Per robot k: argmin |x - P[k]|^2 s.t. G[k] x <= H[k]; and whether the rows are feasible.

    P (n, 2), G (n, m, 2), H (n, m). Rows with H = +inf never bind; numba when installed.
    """
    if use_numba is None:
        use_numba = jit.AVAILABLE
    if not use_numba:
        return project_numpy(P, G, H)
    X = np.empty((len(P), 2))
    ok = np.empty(len(P), dtype=np.bool_)
    _project_loop_compiled(np.ascontiguousarray(P, dtype=float), np.ascontiguousarray(G, dtype=float),
                     np.ascontiguousarray(H, dtype=float), X, ok)
    return X, ok


def solve(G: np.ndarray, H: np.ndarray, c: np.ndarray, b: np.ndarray, rho: float | np.ndarray,
          hard: bool | np.ndarray = False, *, use_numba: bool | None = None
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """min |u|^2 + rho max(c . u - b, 0) s.t. G u <= H (hard: also c . u <= b), per robot.

    G (n, m, 2), H (n, m), c (n, 2), b (n,). Returns u (n, 2), delta (n,) and feasible (n,).
    With numba, one compiled loop over robots (`_solve_loop`); without, the same with numpy.
    """
    n = len(H)
    rho = np.broadcast_to(np.asarray(rho, dtype=float), (n,))
    hard = np.broadcast_to(np.asarray(hard, dtype=bool), (n,))
    if use_numba is None:
        use_numba = jit.AVAILABLE
    if use_numba:
        u, delta, ok = np.empty((n, 2)), np.empty(n), np.empty(n, dtype=np.bool_)
        _solve_loop(np.ascontiguousarray(G, dtype=float), np.ascontiguousarray(H, dtype=float),
                    np.ascontiguousarray(c, dtype=float), np.ascontiguousarray(b, dtype=float),
                    np.ascontiguousarray(rho), np.ascontiguousarray(hard), u, delta, ok)
        return u, delta, ok
    below_G = np.concatenate([c[:, None, :], G], axis=1)  # the CLF row first: it shapes the rest
    below_H = np.concatenate([b[:, None], H], axis=1)
    u_in, ok_in = project_numpy(np.zeros((n, 2)), below_G, below_H)
    above_G = np.concatenate([-c[:, None, :], G], axis=1)
    above_H = np.concatenate([-b[:, None], H], axis=1)
    u_out, ok_out = project_numpy(-0.5 * rho[:, None] * c, above_G, above_H)
    ok_out &= ~hard

    def cost(u: np.ndarray) -> np.ndarray:
        result: np.ndarray = np.einsum("kj,kj->k", u, u) + rho * np.maximum(np.einsum("kj,kj->k", c, u) - b, 0.0)
        return result

    take_out = ok_out & (~ok_in | (cost(u_out) < cost(u_in)))
    u = np.where(take_out[:, None], u_out, u_in)
    delta = np.where(hard, 0.0, np.maximum(np.einsum("kj,kj->k", c, u) - b, 0.0))
    return u, delta, ok_in | ok_out


def _solve_loop(G: np.ndarray, H: np.ndarray, c: np.ndarray, b: np.ndarray, rho: np.ndarray, hard: np.ndarray,
                U: np.ndarray, delta: np.ndarray, ok: np.ndarray) -> None:
    """`solve` robot by robot (the numpy path's steps, in its order), into U, delta and ok."""
    n, m = H.shape
    rows_G, rows_H = np.empty((m + 1, 2)), np.empty(m + 1)  # the CLF row (or its reverse) first, then G
    p, u_in, u_out = np.zeros(2), np.empty(2), np.empty(2)
    for k in range(n):
        rows_G[1:], rows_H[1:] = G[k], H[k]
        rows_G[0, 0], rows_G[0, 1], rows_H[0] = c[k, 0], c[k, 1], b[k]
        p[0], p[1] = 0.0, 0.0
        ok_in = _project_one(p, rows_G, rows_H, u_in)
        rows_G[0, 0], rows_G[0, 1], rows_H[0] = -c[k, 0], -c[k, 1], -b[k]
        p[0], p[1] = -0.5 * rho[k] * c[k, 0], -0.5 * rho[k] * c[k, 1]
        ok_out = _project_one(p, rows_G, rows_H, u_out) and not hard[k]
        take_out = ok_out and (not ok_in or _cost(u_out, c[k], b[k], rho[k]) < _cost(u_in, c[k], b[k], rho[k]))
        u = u_out if take_out else u_in
        U[k, 0], U[k, 1] = u[0], u[1]
        delta[k] = 0.0 if hard[k] else _nan_max(c[k, 0] * u[0] + c[k, 1] * u[1] - b[k], 0.0)
        ok[k] = ok_in or ok_out


def _cost(u: np.ndarray, c: np.ndarray, b: float, rho: float) -> float:
    """`solve`'s cost of u: |u|^2 + rho max(c . u - b, 0)."""
    result: float = u[0] * u[0] + u[1] * u[1] + rho * _nan_max(c[0] * u[0] + c[1] * u[1] - b, 0.0)
    return result


def _nan_max(a: float, b: float) -> float:
    """np.maximum of two floats: NaN if either is."""
    if a != a or b != b:
        return np.nan
    return a if a > b else b


_nan_max, _cost = jit.njit(_nan_max), jit.njit(_cost)
_solve_loop = jit.njit(_solve_loop)
