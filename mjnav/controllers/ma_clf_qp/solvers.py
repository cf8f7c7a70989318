"""The QP every robot solves, two ways: exactly (`smallqp`, batched) or with OSQP (the reference).

    min |u|^2 + rho delta   s.t.   G u <= H,   c . u - delta <= b,   delta >= 0

u = (u1, u2) the paper's inputs, c . u <= b the CLF row (unit c), delta its slack.
"""

from __future__ import annotations

import numpy as np

from mjnav.controllers import smallqp
from mjnav.controllers.qp import QPWorkspace

_WORKSPACES: dict[int, QPWorkspace] = {}


def exact(G: np.ndarray, H: np.ndarray, c: np.ndarray, b: np.ndarray, rho: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u (n, 2), delta (n,), feasible (n,)), every robot at once."""
    return smallqp.solve(G, H, c, b, rho)


def osqp(G: np.ndarray, H: np.ndarray, c: np.ndarray, b: np.ndarray, rho: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same with OSQP, one robot after the other (tight tolerances, status checked)."""
    n, m = H.shape
    u, delta, ok = np.zeros((n, 2)), np.zeros(n), np.zeros(n, dtype=bool)
    workspace = _workspace(m)
    for i in range(n):
        A = np.zeros((m + 2, 3))
        A[0] = [*c[i], -1.0]
        A[1, 2] = 1.0
        A[2:, :2] = G[i]
        lower = np.full(m + 2, -np.inf)
        upper = np.concatenate([[b[i], np.inf], np.where(np.isfinite(H[i]), H[i], np.inf)])
        lower[1] = 0.0
        result = workspace.solve(A, lower, upper, np.array([0.0, 0.0, rho[i]]))
        if result.solved:
            u[i], delta[i], ok[i] = result.x[:2], max(result.x[2], 0.0), True
    return u, delta, ok


def _workspace(rows: int) -> QPWorkspace:
    if rows not in _WORKSPACES:
        pattern = np.zeros((rows + 2, 3), dtype=bool)
        pattern[0] = True
        pattern[1, 2] = True
        pattern[2:, :2] = True
        # 1/2 z'Pz = u1^2 + u2^2, and a tiny quadratic on the slack for strict convexity
        _WORKSPACES[rows] = QPWorkspace(np.diag([2.0, 2.0, 1e-6]), pattern)
    return _WORKSPACES[rows]
