"""The exact 2-D QP solver (`mjnav.controllers.smallqp`, the default `solver="exact"`) against OSQP."""

import numpy as np
import pytest

from mjnav.controllers import smallqp
from mjnav.controllers.qp import QPWorkspace


def test_the_exact_solver_matches_osqp_on_random_polygons():
    rng = np.random.default_rng(3)
    n, m = 2000, 12
    angle = rng.uniform(0, 2 * np.pi, (n, m))
    G = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    H = rng.uniform(-2, 10, (n, m))
    c_angle = rng.uniform(0, 2 * np.pi, n)
    c, b = np.column_stack([np.cos(c_angle), np.sin(c_angle)]), rng.uniform(-15, 5, n)
    u, slack, ok = smallqp.solve(G, H, c, b, 100.0)
    u_np, _, ok_np = smallqp.solve(G, H, c, b, 100.0, use_numba=False)
    assert np.array_equal(ok, ok_np) and np.allclose(u[ok], u_np[ok], atol=1e-12)
    pattern = np.ones((m + 2, 3), dtype=bool)
    pattern[:m, 2] = pattern[m + 1, :2] = False
    qp = QPWorkspace(np.diag([2.0, 2.0, 0.0]), pattern, eps_abs=1e-7, eps_rel=1e-7)
    assert 0.2 < ok.mean() < 0.9  # both kinds are exercised
    for k in range(n):
        A = np.zeros((m + 2, 3))
        A[:m, :2], A[m, :2], A[m, 2], A[m + 1, 2] = G[k], c[k], -1.0, 1.0
        lower = np.concatenate([np.full(m + 1, -np.inf), [0.0]])
        upper = np.concatenate([H[k], [b[k], np.inf]])
        result = qp.solve(A, lower, upper, np.array([0.0, 0.0, 100.0]))
        margin = np.max(G[k] @ result.x[:2] - H[k]) if result.solved else None
        if margin is not None and abs(margin) < 1e-6 and not ok[k]:
            continue  # OSQP's tolerance accepts a point the exact test rejects: on the boundary of feasibility
        assert result.solved == ok[k]
        if ok[k]:
            assert np.allclose(result.x[:2], u[k], atol=1e-6)
            assert slack[k] == pytest.approx(max(result.x[2], 0.0), abs=1e-5)

