"""A persistent OSQP workspace for a small QP whose constraint sparsity never changes.

    minimise 1/2 z'Pz + q'z   subject to   l <= A z <= u

Set up once; each solve only updates q, l, u and the values of A (dense in, pattern-filtered).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

SETTINGS: dict[str, Any] = {
    "verbose": False,
    "eps_abs": 1e-9,
    "eps_rel": 1e-9,
    "eps_prim_inf": 1e-6,
    "eps_dual_inf": 1e-6,
    "polishing": True,
    "warm_starting": True,
    "max_iter": 20000,
}

_SOLVED = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
_INFEASIBLE = (
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE,
)


@dataclass(frozen=True)
class QPResult:
    x: np.ndarray
    status: str
    solved: bool
    infeasible: bool
    run_time_us: float


class QPWorkspace:
    def __init__(self, P: np.ndarray, pattern: np.ndarray, **settings: Any) -> None:
        """P: dense (n, n) cost matrix; pattern: (m, n) bool, the entries of A that may be non-zero."""
        self.pattern = np.asarray(pattern, dtype=bool)
        self._pattern_t = self.pattern.T  # CSC stores A column by column
        m, n = self.pattern.shape
        A = sp.csc_matrix(self.pattern.astype(float))  # ones: keeps every structural entry
        self._solver = osqp.OSQP()
        self._solver.setup(
            sp.triu(sp.csc_matrix(P), format="csc"),
            np.zeros(n),
            A,
            np.full(m, -np.inf),
            np.full(m, np.inf),
            **(SETTINGS | settings),
        )

    def solve(self, A: np.ndarray, lower: np.ndarray, upper: np.ndarray, q: np.ndarray) -> QPResult:
        if np.any(A[~self.pattern]):
            raise ValueError("A has entries outside the sparsity pattern set up")
        if not (np.all(lower <= upper) and np.all(lower < np.inf) and np.all(upper > -np.inf)
                and np.all(np.isfinite(A)) and np.all(np.isfinite(q))):
            raise ValueError("QP data invalid: NaN, infinite A or q, or bounds with l > u or l = +inf")
        self._solver.update(q=q, l=lower, u=upper, Ax=A.T[self._pattern_t])
        result = self._solver.solve(raise_error=False)
        status = result.info.status_val
        return QPResult(
            x=np.array(result.x),
            status=result.info.status,
            solved=status in _SOLVED,
            infeasible=status in _INFEASIBLE,
            run_time_us=result.info.run_time * 1e6,
        )
