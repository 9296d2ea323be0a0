"""The MLE's cell problems in Clarabel's cone form, built with numpy and handed to Clarabel directly.

A problem (``mle_model._group_problem``) is: minimise −Σ f_i log y_i (+ a ridge
on the marginal variables) over x = [y | marginals] subject to sparse
equalities and inequalities. In Clarabel's form, min ½zᵀPz + qᵀz s.t.
Az + s = b, s ∈ K, over z = [x | t]: each log becomes an epigraph variable t_i
with (t_i, 1, y_i) in the exponential cone {(a, b, c): b e^{a/b} ≤ c, b > 0},
the objective is −Σ f_i t_i, and the rows are the equalities (zero cone), the
inequalities (nonnegative cone) and three rows per cone. This is the program
cvxpy compiled for Clarabel, without cvxpy's canonicalisation per problem
(about a tenth of the solve time on Double Integrator batches, docs/stochastic.md).
"""
from __future__ import annotations

import time
from typing import Optional

import clarabel
import numpy as np
import scipy.sparse as sp

SOLVED, INACCURATE = "solved", "inaccurate"
# Clarabel's statuses whose x is a solution: "AlmostSolved" met its reduced (looser) tolerances only.
_STATUS = {"Solved": SOLVED, "AlmostSolved": INACCURATE}


def cone_form(n_x: int, n_y: int, freq: np.ndarray, blocks: list, ridge: float):
    """(P, q, A, b, cones) of the problem over z = [x (n_x) | t (n_y)]."""
    n = n_x + n_y
    eq = [mat for mat, _, equality in blocks if equality]
    le = [mat for mat, _, equality in blocks if not equality]
    rhs = [rhs for _, rhs, equality in blocks if equality] + [rhs for _, rhs, equality in blocks if not equality]
    linear = sp.vstack(eq + le, format="csr") if blocks else sp.csr_matrix((0, n_x))
    linear = sp.hstack([linear, sp.csr_matrix((linear.shape[0], n_y))], format="csr")
    # Exponential cone i: rows (t_i, 1, y_i) = b − A z with A rows (−e_{t_i}, 0, −e_{y_i}) and b = (0, 1, 0).
    i = np.arange(n_y)
    cone_rows = np.concatenate([3 * i, 3 * i + 2])
    cone_cols = np.concatenate([n_x + i, i])
    cones_a = sp.csr_matrix((-np.ones(2 * n_y), (cone_rows, cone_cols)), shape=(3 * n_y, n))
    cones_b = np.tile([0.0, 1.0, 0.0], n_y)
    a = sp.vstack([linear, cones_a], format="csc")
    b = np.concatenate(rhs + [cones_b]) if rhs else cones_b
    q = np.concatenate([np.zeros(n_x), -np.asarray(freq, float)])
    marginal = np.zeros(n)
    marginal[n_y:n_x] = 2.0 * ridge  # ridge · Σ m² = ½ mᵀ(2 ridge I)m
    p = sp.diags(marginal, format="csc")
    n_eq, n_le = sum(m.shape[0] for m in eq), sum(m.shape[0] for m in le)
    cones = [c for c, k in ((clarabel.ZeroConeT(n_eq), n_eq), (clarabel.NonnegativeConeT(n_le), n_le)) if k]
    return p, q, a, b, cones + [clarabel.ExponentialConeT()] * n_y


def solve_cone(problem: tuple, options: dict, ridge: float) -> tuple[Optional[np.ndarray], str, dict]:
    """(x, status, CPU seconds per phase): x the variables' values (None if Clarabel failed), status
    "solved", "inaccurate" (Clarabel's AlmostSolved) or Clarabel's own status word on failure; the phases
    are the cone form's assembly here, Clarabel's set-up (equilibration, KKT structure and ordering) and
    its iterations."""
    var, n_y, freq, blocks, _ = problem
    start = time.process_time()
    p, q, a, b, cones = cone_form(len(var), n_y, freq, blocks, ridge)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for key, value in options.items():
        setattr(settings, key, value)
    assembled = time.process_time()
    solver = clarabel.DefaultSolver(p, q, a, b, cones, settings)
    set_up = time.process_time()
    solution = solver.solve()
    seconds = {"assembly": assembled - start, "clarabel_setup": set_up - assembled,
               "clarabel_iterations": time.process_time() - set_up, "iterations": solution.iterations}
    status = _STATUS.get(str(solution.status), str(solution.status))
    if status not in (SOLVED, INACCURATE):
        return None, status, seconds
    return np.asarray(solution.x)[:len(var)], status, seconds
