"""Stochastic δ-MDP by constrained maximum likelihood (thesis eqs. 4.29–4.31, per state dimension as in A.1).

Every abstract action a_j (the action of real sample j, cell X) has k_X real or
fictitious successors, one per state of X (``successor_counts``). Its row
P(·|X, a_j) maximises the multinomial likelihood  Σ_X' n(X'|a_j) log P(X'|a_j)
— the likelihood of the samples of eq. 4.29; without constraints the optimum is
the empirical frequency of eq. 4.12 — subject to, for every state dimension d
and every bin b of d,

    |P_d(b|X, a) − P_d(b|X, ã)| ≤ L_d ‖a − ã‖,    P_d(b|·) = Σ_{X' in bin b of d} P(X'|·)   (A.1, A.2)

with L_d = |B_d| / σ_d for linear-Gaussian dynamics: Pinsker bounds the total
variation of N(μ, σ_d) and N(μ + B_d Δa, σ_d) by |B_d Δa| / (2σ_d) (A.3–A.5),
and a cell probability moves by at most twice the total variation (eq. 4.28).

Formulation decisions:
- Successor variables: each row of cell X gets a variable for every grid cell
  some action of X reached (the union support U_X), not only for its own
  observed cells: the marginal constraints tie an action to bins only other
  actions reached, so those entries must be free. Cells no sample of X reached
  get no variable: the likelihood never asks for them, and the thesis program
  (A.1) likewise ranges over the cells seen in the data. Unvisited cells keep
  their own grid coordinates here (their bins matter) and are only merged into
  the δ-MDP's "unknown" column afterwards. Rows sum to one over U_X, which
  includes those unknown cells. Terminal successors have no bin in either
  dimension, so the per-dimension bound does not cover them: a batch with
  terminal transitions is refused.
- The problem separates by cell. Cells whose empirical estimate already meets
  every constraint are optimal as they are (it is the unconstrained optimum)
  and skip the solver; the rest are solved in groups of whole cells, one
  block-diagonal cvxpy problem per group (fewer compilations). A group the
  solver fails on is re-solved cell by cell; a cell that still fails falls back
  to its empirical estimate (eq. 4.12) and is counted in ``MLEReport``.
- 1-D actions: constraints only between neighbours in sorted action order
  (they imply every pair by the triangle inequality). Otherwise every pair.
- A dimension with L_d ‖a − ã‖ = 0 gives equalities; one bin of each such
  family is dropped because the row sums already imply it (a redundant
  equality makes the KKT system singular).
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Callable, Optional, Sequence

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from .abstract_mdp import AbstractMDP, TaskModel
from .batch import Batch
from .grid import StateGrid
from .point_models import FictitiousNext, cell_or_sample_reward, successor_counts

ACCEPT_VIOLATION = 1e-6  # largest constraint violation of an accepted solution (after renormalising rows)
# Clarabel stops at 1e-7 relative gap/feasibility rather than 1e-8: a quarter fewer interior-point
# iterations, and the result is still checked against ACCEPT_VIOLATION.
SOLVER_OPTIONS = {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7}
EMPIRICAL_SLACK = 1e-12  # rounding of equal marginals summed in different orders
DEFAULT_GROUP_VARIABLES = 20_000  # variables per cvxpy problem (see docs/mle_timing.md)


@dataclass(frozen=True)
class MLEReport:
    cells: int
    solver_cells: int  # cells whose empirical estimate violated a constraint
    failed_cells: int  # solver failure or inaccurate answer: empirical estimate (eq. 4.12) used instead
    problems: int  # cvxpy problems solved, retries included
    variables: int
    max_violation: float  # over the accepted solutions
    seconds: dict

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class MLESolution:
    row: np.ndarray  # (V,) abstract action of each probability
    outcome: np.ndarray  # (V,) successor id
    prob: np.ndarray  # (V,)
    report: MLEReport


class _Layout:
    """Variables (one per abstract action and outcome of its cell's union support) and constraint matrices."""

    def __init__(self, sample_cell, actions, rows, outcomes, counts, coords_of, lipschitz) -> None:
        n_cells = int(sample_cell.max()) + 1
        self.n_cells = n_cells
        # Union support per cell, ordered by cell then outcome id.
        key_base = int(outcomes.max()) + 1
        cell_out = np.unique(sample_cell[rows] * key_base + outcomes)
        out_cell, out_id = cell_out // key_base, cell_out % key_base
        m = np.bincount(out_cell, minlength=n_cells)
        out_start = np.cumsum(m) - m
        k = np.bincount(sample_cell, minlength=n_cells)
        # Variables: samples in cell order, each followed by its cell's outcomes.
        order = np.argsort(sample_cell, kind="stable")
        per_sample = m[sample_cell[order]]
        var_start = np.empty(len(sample_cell), np.int64)
        var_start[order] = np.cumsum(per_sample) - per_sample
        n_vars = int(per_sample.sum())
        self.var_row = np.repeat(order, per_sample)
        local = np.arange(n_vars) - np.repeat(var_start[order], per_sample)
        self.var_out = out_start[sample_cell[self.var_row]] + local  # index into the union tables
        self.outcome_id = out_id[self.var_out]
        self.var_cell = sample_cell[self.var_row]
        cell_vars = m * k
        self.cell_var_start = np.cumsum(cell_vars) - cell_vars
        self.cell_vars = cell_vars
        obs = var_start[rows] + np.searchsorted(cell_out, sample_cell[rows] * key_base + outcomes) - out_start[
            sample_cell[rows]]
        self.freq = np.zeros(n_vars)
        self.freq[obs] = counts / k[sample_cell[rows]]
        self.rowsum = sp.csr_matrix((np.ones(n_vars), (self.var_row, np.arange(n_vars))),
                                    shape=(len(sample_cell), n_vars))
        self.eq, self.eq_cell, self.ineq, self.ineq_cell, self.bound = self._constraints(
            sample_cell, actions, coords_of(out_id), out_cell, out_start, m, var_start, lipschitz)

    def _constraints(self, sample_cell, actions, coords, out_cell, out_start, m, var_start, lipschitz):
        left, right = _constraint_pairs(sample_cell, actions)
        dist = np.linalg.norm(actions[left] - actions[right], axis=1)
        pair_cell = sample_cell[left]
        # Each pair spans its cell's outcomes: +1 on the left action's variable, −1 on the right one's.
        reps = m[pair_cell]
        pair = np.repeat(np.arange(len(left)), reps)
        local = np.arange(int(reps.sum())) - np.repeat(np.cumsum(reps) - reps, reps)
        o = out_start[pair_cell[pair]] + local
        cols_l, cols_r = var_start[left[pair]] + local, var_start[right[pair]] + local
        eq_parts, ineq_parts = [], []
        for d, lip_d in enumerate(lipschitz):
            if lip_d is None or not np.isfinite(lip_d):
                continue
            rank, n_bins = _bin_rank(out_cell, coords[:, d], len(m))
            bound = lip_d * dist
            equality = bound[pair] == 0
            # Drop the last bin of equality families (implied by the row sums) and one-bin inequality families.
            keep = np.where(equality, rank[o] < n_bins[pair_cell[pair]] - 1, n_bins[pair_cell[pair]] > 1)
            eq_parts.append((pair, d, rank[o], cols_l, cols_r, keep & equality))
            ineq_parts.append((pair, d, rank[o], cols_l, cols_r, keep & ~equality))
        eq, eq_row_pair = _assemble(eq_parts, len(self.freq))
        ineq, ineq_row_pair = _assemble(ineq_parts, len(self.freq))
        lip = np.array([np.nan if v is None else v for v in lipschitz], float)
        bounds = lip[ineq_row_pair[:, 1]] * dist[ineq_row_pair[:, 0]]
        eq_cell = pair_cell[eq_row_pair[:, 0]] if len(eq_row_pair) else np.zeros(0, np.int64)
        ineq_cell = pair_cell[ineq_row_pair[:, 0]] if len(ineq_row_pair) else np.zeros(0, np.int64)
        return eq, eq_cell, ineq, ineq_cell, bounds

    def violation_per_cell(self, x: np.ndarray) -> np.ndarray:
        worst = np.zeros(self.n_cells)
        np.maximum.at(worst, self.eq_cell, np.abs(self.eq @ x))
        np.maximum.at(worst, self.ineq_cell, np.abs(self.ineq @ x) - self.bound)
        return worst

    def normalised(self, x: np.ndarray) -> np.ndarray:
        x = np.maximum(x, 0.0)
        return x / (self.rowsum @ x)[self.var_row]


def _constraint_pairs(sample_cell: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Neighbours in action order within each cell (1-D actions), else every pair of the cell."""
    if actions.shape[1] == 1:
        order = np.lexsort((actions[:, 0], sample_cell))
        same = sample_cell[order[1:]] == sample_cell[order[:-1]]
        return order[:-1][same], order[1:][same]
    left, right = [], []
    for c in np.unique(sample_cell):
        members = np.flatnonzero(sample_cell == c)
        a, b = np.triu_indices(len(members), k=1)
        left.append(members[a]), right.append(members[b])
    return np.concatenate(left), np.concatenate(right)


def _bin_rank(out_cell: np.ndarray, coord: np.ndarray, n_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Rank of each outcome's bin among the bins its cell reaches in one dimension, and bins per cell."""
    key = out_cell * (int(coord.max()) + 1) + coord
    uniq, inverse = np.unique(key, return_inverse=True)
    first_of_cell = np.searchsorted(uniq, np.arange(n_cells) * (int(coord.max()) + 1))
    rank = inverse - first_of_cell[out_cell]
    n_bins = np.bincount(uniq // (int(coord.max()) + 1), minlength=n_cells)
    return rank, n_bins


def _assemble(parts, n_vars: int):
    """Sparse rows (pair, dim, bin) in pair-major order, and the (pair, dim) of each row."""
    if not parts or not any(p[-1].any() for p in parts):
        return sp.csr_matrix((0, n_vars)), np.zeros((0, 2), np.int64)
    pair = np.concatenate([p[0][p[-1]] for p in parts])
    dim = np.concatenate([np.full(int(p[-1].sum()), p[1]) for p in parts])
    rank = np.concatenate([p[2][p[-1]] for p in parts])
    cols_l = np.concatenate([p[3][p[-1]] for p in parts])
    cols_r = np.concatenate([p[4][p[-1]] for p in parts])
    n_dims = int(dim.max()) + 1
    n_rank = int(rank.max()) + 1
    key = (pair * n_dims + dim) * n_rank + rank
    uniq, row = np.unique(key, return_inverse=True)
    mat = sp.csr_matrix((np.concatenate([np.ones(len(row)), -np.ones(len(row))]),
                         (np.concatenate([row, row]), np.concatenate([cols_l, cols_r]))),
                        shape=(len(uniq), n_vars))
    pd = uniq // n_rank
    return mat, np.stack([pd // n_dims, pd % n_dims], axis=1)


def _solve_group(layout: _Layout, cells: np.ndarray) -> tuple[Optional[np.ndarray], np.ndarray]:
    """One cvxpy/Clarabel problem over whole cells; returns (x of those variables or None, variable ids)."""
    var = np.concatenate([np.arange(s, s + n) for s, n in zip(layout.cell_var_start[cells], layout.cell_vars[cells])])
    in_group = np.zeros(layout.n_cells, bool)
    in_group[cells] = True
    freq = layout.freq[var]
    obs = freq > 0
    blocks = [(layout.rowsum[np.unique(layout.var_row[var])], None, "eq1"),
              (layout.eq[in_group[layout.eq_cell]], None, "eq0"),
              (layout.ineq[in_group[layout.ineq_cell]], layout.bound[in_group[layout.ineq_cell]], "le")]
    y = cp.Variable(int(obs.sum()))
    z = cp.Variable(int((~obs).sum())) if (~obs).any() else None
    constraints = [] if z is None else [z >= 0]
    for mat, bound, kind in blocks:
        if mat.shape[0] == 0:
            continue
        mat = mat[:, var].tocsc()
        expr = mat[:, np.flatnonzero(obs)] @ y
        if z is not None:
            expr = expr + mat[:, np.flatnonzero(~obs)] @ z
        # Two one-sided rows rather than cp.abs, which would add an auxiliary variable per row.
        constraints += [expr == 1] if kind == "eq1" else [expr == 0] if kind == "eq0" else [expr <= bound,
                                                                                           expr >= -bound]
    problem = cp.Problem(cp.Minimize(-freq[obs] @ cp.log(y)), constraints)
    try:
        problem.solve(solver=cp.CLARABEL, **SOLVER_OPTIONS)
    except cp.error.SolverError:
        return None, var
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or y.value is None:
        return None, var
    x = np.empty(len(var))
    x[obs] = y.value
    if z is not None:
        x[~obs] = z.value
    return x, var


def _groups(cells: np.ndarray, sizes: np.ndarray, budget: int) -> list[np.ndarray]:
    """Consecutive runs of cells with at most ``budget`` variables each (a larger cell is alone)."""
    groups, current, total = [], [], 0
    for c, size in zip(cells, sizes):
        if current and total + size > budget:
            groups.append(np.array(current)), current.clear()
            total = 0
        current.append(c)
        total += size
    if current:
        groups.append(np.array(current))
    return groups


def solve_mle(sample_cell: np.ndarray, actions: np.ndarray, rows: np.ndarray, outcomes: np.ndarray,
              counts: np.ndarray, coords_of: Callable[[np.ndarray], np.ndarray],
              lipschitz: Optional[Sequence[Optional[float]]],
              group_variables: int = DEFAULT_GROUP_VARIABLES) -> MLESolution:
    """Constrained MLE of every cell's rows.

    ``rows``, ``outcomes``, ``counts``: the observed (abstract action, successor
    id, count) entries; ``coords_of(ids)`` the integer bin of each successor id
    in every state dimension; ``lipschitz[d]`` the bound L_d (None: no
    constraint on d; ``lipschitz=None``: the unconstrained estimate).
    """
    start = time.perf_counter()
    sample_cell = np.asarray(sample_cell, np.int64)
    actions = np.asarray(actions, float).reshape(len(sample_cell), -1)
    layout = _Layout(sample_cell, actions, np.asarray(rows, np.int64), np.asarray(outcomes, np.int64),
                     np.asarray(counts, float), coords_of, list(lipschitz) if lipschitz is not None else [])
    x = layout.freq.copy()
    needs_solver = np.flatnonzero(layout.violation_per_cell(x) > EMPIRICAL_SLACK)
    setup = time.perf_counter()
    failed, problems = 0, 0
    queue = _groups(needs_solver, layout.cell_vars[needs_solver], group_variables)
    while queue:
        cells = queue.pop(0)
        solution, var = _solve_group(layout, cells)
        problems += 1
        if solution is not None:
            trial = x.copy()
            trial[var] = solution
            trial = layout.normalised(trial)
            if layout.violation_per_cell(trial)[cells].max() <= ACCEPT_VIOLATION:
                x = trial
                continue
        if len(cells) > 1:
            queue = [np.array([c]) for c in cells] + queue  # isolate the failing cell(s)
        else:
            failed += 1  # x keeps the empirical rows of this cell
    solved = time.perf_counter()
    violation = layout.violation_per_cell(x)
    report = MLEReport(cells=layout.n_cells, solver_cells=len(needs_solver), failed_cells=failed, problems=problems,
                       variables=len(x), max_violation=float(max(violation.max(), 0.0)),
                       seconds={"setup": setup - start, "solve": solved - setup})
    return MLESolution(row=layout.var_row, outcome=layout.outcome_id, prob=x, report=report)


def build_mle_mdp(batch: Batch, grid: StateGrid, task: TaskModel, next_state: FictitiousNext,
                  lipschitz: Optional[Sequence[Optional[float]]],
                  group_variables: int = DEFAULT_GROUP_VARIABLES) -> AbstractMDP:
    """δ-MDP whose rows are the constrained MLE over real and fictitious samples; diagnostics carry the report."""
    start = time.perf_counter()
    if lipschitz is not None and len(lipschitz) != grid.ndim:
        raise ValueError(f"mle needs one Lipschitz constant per state dimension ({grid.ndim}), got {len(lipschitz)}")
    index, rows, outcomes, counts, reward_sum, n_fict = successor_counts(batch, grid, task, next_state,
                                                                         by_grid_cell=True)
    if np.any(outcomes == grid.n_cells):
        raise ValueError("the mle model has no per-dimension bound for terminal transitions; "
                         "use it on tasks without terminal states")
    counted = time.perf_counter()
    sol = solve_mle(index.sample_cell, batch.actions, rows, outcomes, counts, grid.coords_from_ids, lipschitz,
                    group_variables)
    # Unvisited successors merge into the unknown column; their probabilities add up.
    n_cols = index.n_cells + 2
    keys, inverse = np.unique(sol.row * n_cols + index.columns_of_ids(sol.outcome), return_inverse=True)
    prob = np.bincount(inverse, weights=sol.prob, minlength=len(keys))
    per_action = index.samples_per_cell[index.sample_cell]
    report = sol.report.as_dict()
    report["seconds"] = {"fictitious": counted - start, **report["seconds"]}
    return AbstractMDP(cell_ids=index.cell_ids, sample_cell=index.sample_cell,
                       reward=cell_or_sample_reward(index, reward_sum, per_action), rows=keys // n_cols,
                       cols=keys % n_cols, prob_low=prob, prob_high=prob, interval=False, n_fictitious=n_fict,
                       diagnostics={"mle": report})
