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
- Support: the row of an action of X ranges over the box of grid cells whose
  every coordinate is a bin some sample of X reached (per dimension, the bins
  B_d(X)). The constraints see only per-dimension marginals, so an action must
  be free to put mass in bins only other actions reached. A cell outside the
  box lies in a bin no sample of X reached in some dimension; the estimator is
  not allowed to invent such successors. (The thesis program ranges over all
  visited cells, which on the fully visited Double Integrator grid is the
  whole grid; the two agreed on every cell we compared, see
  docs/stochastic.md.) Unvisited cells keep their own coordinates here and are
  merged into the δ-MDP's "unknown" column afterwards.
- Variables: the likelihood involves only the observed entries y_j(X'), and
  the constraints only the marginals m_{j,d}. So each action gets y for its
  observed cells and one marginal vector per dimension, tied by
  m_{j,d} ≥ (marginal of y_j) and Σ_b m_{j,d}(b) = 1. Any residual marginals
  with equal totals are realisable on a full box (e.g. by their product), and
  extra mass on an observed cell only raises the likelihood, so this is exact
  for the box support — with about half the variables of one per box cell,
  and no exponential cone for unobserved entries. The residual mass
  1 − Σ y_j is spread over the box as the product of the residual marginals
  (the likelihood is indifferent to where it goes; the product is the
  maximum-entropy choice).
- A dimension with L_d = 0 (position in the Double Integrator, B_0 = 0) shares
  one marginal vector per cell instead of a chain of equalities.
- 1-D actions: constraints only between neighbours in sorted action order
  (they imply every pair by the triangle inequality). Otherwise every pair.
  Pairs of equal actions get equalities, one bin dropped (the row sums imply
  it; a redundant equality makes the KKT system singular).
- The problem separates by cell. Cells whose empirical estimate already meets
  every constraint are optimal as they are (it is the unconstrained optimum)
  and skip the solver; the rest are solved in groups of whole cells, one
  block-diagonal problem per group, in Clarabel's cone form built by
  ``mle_cone.py`` (``solver="cvxpy"`` has cvxpy compile the same problem: the
  previous implementation, the reference of the tests and the bench), in
  ``workers`` processes when asked (largest problems first; the results do not
  depend on where a problem was solved). A group the
  solver fails on is re-solved cell by cell; a cell that still fails falls back
  to its empirical estimate (eq. 4.12) and is counted in ``MLEReport``.
- Clarabel's "almost solved" answers are judged like the others, on their rows:
  kept within ACCEPT_VIOLATION and counted (``inaccurate_cells``), retried and
  eventually the fallback otherwise. Retrying them at tighter settings mostly
  ends "almost solved" again at 1.5–2× the time, and their rows lie as close to
  the tightest answer as solved answers at different settings do, while the
  fallback is far (docs/stochastic.md).
- Terminal successors have no bin in any dimension, so the per-dimension
  bound does not cover them: a batch with terminal transitions is refused.
"""
from __future__ import annotations

import multiprocessing
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import Optional, Sequence

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from .abstract_mdp import AbstractMDP, TaskModel
from .batch import Batch
from .grid import StateGrid
from .mle_cone import INACCURATE, SOLVED, solve_cone
from .pairs import merge_counts, ranges
from .point_models import FictitiousNext, cell_or_sample_reward, successor_counts

# A cell's solution is used when its final rows break no bound by more than this. Clarabel's "almost
# solved" answers on the largest cells (thousands of actions) miss by up to ~6e-5; the sampling error of
# the frequencies being smoothed is ~1/√k ≈ 0.02 there.
ACCEPT_VIOLATION = 1e-4
# Solver attempts, as (Clarabel settings, ridge on the marginal variables). Groups of cells get the
# first; a cell that fails (solver error, or rows off by more than ACCEPT_VIOLATION) is retried alone
# down the list, then keeps its empirical rows. Measured on Double Integrator batches
# (docs/stochastic.md): a 1e-7 gap without iterative refinement solves almost every cell in ~60 % of
# the default time; refinement, then a 1e-6 ridge (it picks the least-norm point of the optimal face
# — the marginals of a row with residual mass are not unique — and moves the objective by < 1e-5 per
# row) rescue the few cells where Clarabel stops without progress.
_TOL = {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7}
ATTEMPTS = (({**_TOL, "iterative_refinement_enable": False}, 0.0), (_TOL, 0.0), (_TOL, 1e-6))
EMPIRICAL_SLACK = 1e-12  # rounding of equal marginals summed in different orders
RESIDUAL_FUZZ = 1e-9  # interior-point residue below the solver's accuracy: treated as zero
DEFAULT_GROUP_VARIABLES = 5_000  # variables per problem (docs/stochastic.md: group sizes measured)
SOLVERS = ("clarabel", "cvxpy")
# Phases of a problem's solve: its cone form (cvxpy: the canonicalisation), Clarabel's set-up, its iterations.
SOLVE_PHASES = ("assembly", "clarabel_setup", "clarabel_iterations", "iterations")


@dataclass(frozen=True)
class MLEReport:
    cells: int
    solver_cells: int  # cells whose empirical estimate violated a constraint
    failed_cells: int  # solver failure or rows off the bounds: empirical estimate (eq. 4.12) kept
    inaccurate_cells: int  # accepted from Clarabel's "almost solved" answer (see INACCURATE below)
    problems: int  # solver problems, retries included
    variables: int
    max_violation: float  # over the accepted solutions
    iterations: int  # the solver's iterations over all problems
    seconds: dict  # wall: setup (the program), solve, recover; CPU: the solve's phases (SOLVE_PHASES)

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class MLESolution:
    rows: np.ndarray  # (T,) abstract action, sorted
    outcomes: np.ndarray  # (T,) flat grid id of the successor
    prob: np.ndarray  # (T,)
    report: MLEReport


@dataclass(frozen=True)
class _Cells:
    """What the estimate works on: samples, their cells and actions, and the observed entries."""

    sample_cell: np.ndarray  # (n,)
    rows: np.ndarray  # (E,) sorted by row then outcome
    outcomes: np.ndarray  # (E,) flat grid ids
    coords: np.ndarray  # (E, N) grid coordinates of the outcomes
    freq: np.ndarray  # (E,) empirical probability (eq. 4.12)
    bins: tuple
    lipschitz: np.ndarray  # (N,) nan: dimension unconstrained
    left: np.ndarray  # constraint pairs (sample ids) and their action distance
    right: np.ndarray
    dist: np.ndarray

    @property
    def n_cells(self) -> int:
        return int(self.sample_cell.max()) + 1

    def violation_per_cell(self, rows, coords, prob) -> np.ndarray:
        """Worst excess of |P_d(b|a) − P_d(b|ã)| over L_d‖a − ã‖ per cell, 0 where every bound holds."""
        worst = np.full(self.n_cells, -np.inf)
        for d, lip in enumerate(self.lipschitz):
            if np.isnan(lip):
                continue
            marginal = np.zeros((len(self.sample_cell), self.bins[d]))
            np.add.at(marginal, (rows, coords[:, d]), prob)
            excess = np.abs(marginal[self.left] - marginal[self.right]).max(axis=1) - lip * self.dist
            np.maximum.at(worst, self.sample_cell[self.left], excess)
        return np.maximum(worst, 0.0)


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


class _Program:
    """The whole batch's convex program in cvxpy-ready sparse form, rows and variables labelled by cell.

    Variables: [y (observed entries) | per dimension: marginal vectors]. Each
    group of cells is solved as the sub-program on its cells' labels.
    """

    def __init__(self, cells: _Cells, solve_cells: np.ndarray) -> None:
        self.cells = cells
        wanted = np.zeros(cells.n_cells, bool)
        wanted[solve_cells] = True
        self.entries = np.flatnonzero(wanted[cells.sample_cell[cells.rows]])
        rows = cells.rows[self.entries]
        self.entry_rows = rows
        self.n_y = len(self.entries)
        self.var_cell = [cells.sample_cell[rows]]
        self._eq, self._le = [], []  # (row cell labels, coo rows, coo cols, values, rhs)
        self.n_vars = self.n_y
        self.marginals = []  # per dimension, per (sample, bin) pair: variable, sample, bin; entry → pair
        samples = np.flatnonzero(wanted[cells.sample_cell])
        for d in range(len(cells.bins)):
            self.marginals.append(self._dimension(d, samples, rows, cells.coords[self.entries, d]))

    def _add(self, kind: list, cell, coo_rows, coo_cols, values, rhs) -> None:
        kind.append((cell, coo_rows, coo_cols, values, rhs))

    def _new_vars(self, cell_of_var: np.ndarray) -> np.ndarray:
        ids = self.n_vars + np.arange(len(cell_of_var))
        self.n_vars += len(cell_of_var)
        self.var_cell.append(cell_of_var)
        return ids

    def _dimension(self, d: int, samples: np.ndarray, rows: np.ndarray, coord: np.ndarray):
        cells = self.cells
        sample_cell = cells.sample_cell
        width = cells.bins[d]
        # Bins of dimension d reached by each cell: B_d(X), as sorted (cell, bin) keys.
        reached = np.unique(sample_cell[rows] * width + coord)
        reached_cell = reached // width
        start = np.searchsorted(reached, np.arange(cells.n_cells) * width)
        n_bins = np.bincount(reached_cell, minlength=cells.n_cells)
        # Every sample of a solved cell, paired with each bin of its cell.
        per = n_bins[sample_cell[samples]]
        pair_sample = np.repeat(samples, per)
        pair_key = reached[np.repeat(start[sample_cell[samples]], per) + ranges(per)]
        pair_bin = pair_key % width
        shared = cells.lipschitz[d] == 0  # one marginal per cell
        if shared:
            table_vars = self._new_vars(reached_cell)
            pair_var = table_vars[np.searchsorted(reached, pair_key)]
            self._sum_to_one(table_vars, reached_cell, np.searchsorted(np.unique(reached_cell), reached_cell))
        else:
            pair_var = self._new_vars(sample_cell[pair_sample])
            self._sum_to_one(pair_var, sample_cell[pair_sample], np.searchsorted(samples, pair_sample))
        # m_{j,d}(b) ≥ Σ_{entries of j in bin b} y: one row per (sample, bin). For a shared marginal the
        # rows of (sample, bin) without entries are redundant, but without them Clarabel stalls.
        n_pairs = len(pair_sample)
        base = self._rows(self._le)
        pair_index = np.searchsorted(pair_sample * width + pair_bin, rows * width + coord)
        self._add(self._le, sample_cell[pair_sample],
                  np.concatenate([base + pair_index, base + np.arange(n_pairs)]),
                  np.concatenate([np.arange(self.n_y), pair_var]),
                  np.concatenate([np.ones(self.n_y), -np.ones(n_pairs)]), np.zeros(n_pairs))
        if not shared and not np.isnan(cells.lipschitz[d]):
            self._neighbour_rows(d, samples, pair_sample, pair_bin, pair_var, n_bins)
        return pair_var, pair_sample, pair_bin, pair_index

    def _sum_to_one(self, var, cell_of_var, group) -> None:
        n_groups = int(group.max()) + 1 if len(group) else 0
        first = np.searchsorted(group, np.arange(n_groups))
        base = self._rows(self._eq)
        self._add(self._eq, cell_of_var[first], base + group, var, np.ones(len(var)), np.ones(n_groups))

    def _neighbour_rows(self, d, samples, pair_sample, pair_bin, pair_var, n_bins) -> None:
        """|m_t(b) − m_u(b)| ≤ L_d‖a_t − a_u‖ for each constraint pair (t, u) and bin b of their cell."""
        cells = self.cells
        wanted = np.isin(cells.left, samples)
        left, right, bound = cells.left[wanted], cells.right[wanted], cells.lipschitz[d] * cells.dist[wanted]
        first = np.searchsorted(pair_sample, samples)  # marginal vectors are contiguous per sample
        pos_l, pos_r = first[np.searchsorted(samples, left)], first[np.searchsorted(samples, right)]
        per = n_bins[cells.sample_cell[left]]
        offset = ranges(per)
        p = np.repeat(np.arange(len(left)), per)
        var_l, var_r = pair_var[np.repeat(pos_l, per) + offset], pair_var[np.repeat(pos_r, per) + offset]
        cell = cells.sample_cell[left[p]]
        equal = bound[p] == 0
        keep_eq = equal & (offset < per[p] - 1)  # the last bin is implied by both rows summing to one
        for kind, mask, signs, rhs in ((self._eq, keep_eq, (1.0,), np.zeros(int(keep_eq.sum()))),
                                       (self._le, ~equal, (1.0, -1.0), None)):
            for sign in signs:
                n = int(mask.sum())
                base = self._rows(kind)
                r = base + np.arange(n)
                self._add(kind, cell[mask], np.concatenate([r, r]), np.concatenate([var_l[mask], var_r[mask]]),
                          np.concatenate([np.full(n, sign), np.full(n, -sign)]),
                          rhs if rhs is not None else bound[p][mask])

    @staticmethod
    def _rows(kind: list) -> int:
        return sum(len(part[4]) for part in kind)

    def matrices(self):
        """(A_eq, b_eq, eq_cell, A_le, b_le, le_cell, var_cell) over the whole program."""
        out = []
        for kind in (self._eq, self._le):
            n_rows = self._rows(kind)
            mat = sp.csr_matrix((np.concatenate([p[3] for p in kind]),
                                 (np.concatenate([p[1] for p in kind]), np.concatenate([p[2] for p in kind]))),
                                shape=(n_rows, self.n_vars))
            out += [mat, np.concatenate([p[4] for p in kind]), np.concatenate([p[0] for p in kind])]
        return (*out, np.concatenate(self.var_cell))


def _coords(outcomes: np.ndarray, bins: tuple) -> np.ndarray:
    return np.stack(np.unravel_index(outcomes, bins), axis=1)


def _group_problem(program: _Program, matrices, cells: np.ndarray, attempt: int, solver: str) -> tuple:
    """The data of one solver problem over whole cells, picklable for a worker process: (variable ids,
    number of y variables, their frequencies, [(matrix, rhs, is equality)], attempt, solver)."""
    a_eq, b_eq, eq_cell, a_le, b_le, le_cell, var_cell = matrices
    var = np.flatnonzero(np.isin(var_cell, cells))
    n_y = int(np.searchsorted(var, program.n_y))  # the y variables come first
    freq = program.cells.freq[program.entries[var[:n_y]]]
    blocks = []
    for mat, rhs, row_cell, equality in ((a_eq, b_eq, eq_cell, True), (a_le, b_le, le_cell, False)):
        rows = np.flatnonzero(np.isin(row_cell, cells))
        if len(rows):
            blocks.append((mat[rows][:, var], rhs[rows], equality))
    return var, n_y, freq, blocks, attempt, solver


def _solve_problem(problem: tuple) -> tuple[Optional[np.ndarray], str, dict]:
    """(the variables' values or None if the solver failed, status: SOLVED, INACCURATE or the failure,
    CPU seconds per phase and the solver's iterations)."""
    *data, attempt, solver = problem
    options, ridge = ATTEMPTS[attempt]
    return (solve_cone if solver == "clarabel" else _solve_cvxpy)((*data, attempt), options, ridge)


def _solve_cvxpy(problem: tuple, options: dict, ridge: float) -> tuple[Optional[np.ndarray], str, dict]:
    """The same problem compiled by cvxpy: the previous implementation, kept as the reference the direct
    cone form is tested and benchmarked against. Its assembly phase is cvxpy's canonicalisation (wall
    seconds, as cvxpy reports it); Clarabel's set-up and iterations are one phase there."""
    var, n_y, freq, blocks, _ = problem
    start = time.process_time()
    x = cp.Variable(len(var))
    constraints = [mat @ x == rhs if equality else mat @ x <= rhs for mat, rhs, equality in blocks]
    objective = -freq @ cp.log(x[:n_y])
    if ridge:
        objective = objective + ridge * cp.sum_squares(x[n_y:])
    problem = cp.Problem(cp.Minimize(objective), constraints)
    with warnings.catch_warnings():
        # cvxpy warns "Solution may be inaccurate" for OPTIMAL_INACCURATE, and evaluating the objective at
        # an iterate with a slightly negative y warns of log's domain: the status below carries both.
        warnings.simplefilter("ignore")
        try:
            problem.solve(solver=cp.CLARABEL, **options)
        except cp.error.SolverError:
            return None, "solver error", {}
    total = time.process_time() - start
    seconds = {"assembly": problem.compilation_time, "clarabel_iterations": total - problem.compilation_time,
               "iterations": problem.solver_stats.num_iters}
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or x.value is None:
        return None, str(problem.status), seconds
    return x.value, SOLVED if problem.status == cp.OPTIMAL else INACCURATE, seconds


@lru_cache(maxsize=None)
def _solver_pool(workers: int) -> ProcessPoolExecutor:
    # One pool per process for its lifetime: starting workers (and importing cvxpy there) costs ~1 s.
    # "spawn": a forked copy of a process with ROS or BLAS threads running is not safe.
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))


def _solve_problems(problems: list[tuple], workers: int) -> list[tuple[Optional[np.ndarray], str, dict]]:
    """Every problem solved, in order; with workers > 1 in parallel, largest first (the few biggest
    cells dominate the solve). Each problem is solved the same way in any process: same results."""
    if workers <= 1 or len(problems) <= 1:
        return [_solve_problem(p) for p in problems]
    order = sorted(range(len(problems)), key=lambda k: -len(problems[k][0]))
    solved = dict(zip(order, _solver_pool(workers).map(_solve_problem, [problems[k] for k in order])))
    return [solved[k] for k in range(len(problems))]


def _recover(program: _Program, x: np.ndarray, accepted: np.ndarray):
    """Rows of the accepted samples: observed entries y, plus the residual mass as the product of the
    residual marginals over the box (one dimension at a time)."""
    cells = program.cells
    n = len(cells.sample_cell)
    y = np.maximum(x[:program.n_y], 0.0)
    take = accepted[program.entry_rows]
    y_rows, y_coords, y = program.entry_rows[take], cells.coords[program.entries[take]], y[take]
    residual = np.maximum(1.0 - np.bincount(y_rows, weights=y, minlength=n), 0.0)
    z_rows = np.flatnonzero(accepted & (residual > RESIDUAL_FUZZ))
    z_weight, z_coords = residual[z_rows], np.zeros((len(z_rows), 0), np.int64)
    for pair_var, pair_sample, pair_bin, pair_index in program.marginals:
        r = x[pair_var] - np.bincount(pair_index, weights=np.maximum(x[:program.n_y], 0.0),
                                      minlength=len(pair_var))
        keep = (r > RESIDUAL_FUZZ) & accepted[pair_sample]
        r_sample, r_bin, r = pair_sample[keep], pair_bin[keep], r[keep]
        r = r / np.bincount(r_sample, weights=r, minlength=n)[r_sample]
        # Join each partial z entry of a sample with every residual bin of that sample.
        count = np.bincount(r_sample, minlength=n)
        first = np.searchsorted(r_sample, np.arange(n))
        per = count[z_rows]
        pick = np.repeat(first[z_rows], per) + ranges(per)
        z_rows, z_weight = np.repeat(z_rows, per), np.repeat(z_weight, per) * r[pick]
        z_coords = np.hstack([np.repeat(z_coords, per, axis=0), r_bin[pick][:, None]])
    rows = np.concatenate([y_rows, z_rows])
    outcomes = np.ravel_multi_index(tuple(np.vstack([y_coords, z_coords]).T), cells.bins)
    return rows, outcomes, np.concatenate([y, z_weight])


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


def _merged(rows, outcomes, prob, n_outcomes: int):
    """Duplicate (row, outcome) entries summed, rows renormalised to one, sorted by row then outcome."""
    rows, outcomes, prob = merge_counts(rows, outcomes, prob, n_outcomes)
    return rows, outcomes, prob / np.bincount(rows, weights=prob)[rows]


def solve_mle(sample_cell: np.ndarray, actions: np.ndarray, rows: np.ndarray, outcomes: np.ndarray,
              counts: np.ndarray, bins: Sequence[int], lipschitz: Optional[Sequence[Optional[float]]],
              group_variables: int = DEFAULT_GROUP_VARIABLES, workers: int = 1,
              solver: str = "clarabel") -> MLESolution:
    """Constrained MLE of every cell's rows; ``workers`` processes solve the cells' problems.

    ``rows``, ``outcomes``, ``counts``: the observed (abstract action, flat grid
    id of the successor, count) entries; ``bins``: the grid shape;
    ``lipschitz[d]``: L_d (None: dimension d unconstrained; ``lipschitz=None``:
    every dimension unconstrained, i.e. the empirical estimate); ``solver``:
    "clarabel" (the cone form built here) or "cvxpy" (the same problems compiled by cvxpy, the reference).
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
    start = time.perf_counter()
    sample_cell = np.asarray(sample_cell, np.int64)
    actions = np.asarray(actions, float).reshape(len(sample_cell), -1)
    bins = tuple(int(b) for b in bins)
    lip = np.full(len(bins), np.nan) if lipschitz is None else np.array(
        [np.nan if v is None else v for v in lipschitz], float)
    if len(lip) != len(bins):
        raise ValueError(f"mle needs one Lipschitz constant per state dimension ({len(bins)}), got {len(lip)}")
    order = np.lexsort((outcomes, rows))
    rows, outcomes = (np.asarray(v, np.int64)[order] for v in (rows, outcomes))
    counts = np.asarray(counts, float)[order]
    left, right = _constraint_pairs(sample_cell, actions)
    cells = _Cells(sample_cell=sample_cell, rows=rows, outcomes=outcomes,
                   coords=_coords(outcomes, bins), freq=counts / np.bincount(rows, weights=counts)[rows], bins=bins,
                   lipschitz=lip, left=left, right=right, dist=np.linalg.norm(actions[left] - actions[right], axis=1))
    needs_solver = np.flatnonzero(cells.violation_per_cell(cells.rows, cells.coords, cells.freq) > EMPIRICAL_SLACK)
    program = _Program(cells, needs_solver)
    matrices = program.matrices()
    setup = time.perf_counter()
    x = np.zeros(program.n_vars)
    solved = np.zeros(cells.n_cells, bool)
    inaccurate_answer = np.zeros(cells.n_cells, bool)  # its accepted x came from an "almost solved" problem
    attempts = np.zeros(cells.n_cells, np.int64)  # problems of its own a cell has had
    problems = 0
    phases = dict.fromkeys(SOLVE_PHASES, 0.0)  # CPU seconds summed over problems, wherever solved
    sizes = np.bincount(matrices[-1], minlength=cells.n_cells)[needs_solver]
    pending = _groups(needs_solver, sizes, group_variables)
    while pending:
        retry, round_problems = [], []
        for group in pending:
            attempts[group] += len(group) == 1
            round_problems.append(_group_problem(program, matrices, group, max(attempts[group[0]] - 1, 0),
                                                 solver))
        problems += len(round_problems)
        for group, problem, (values, status, seconds) in zip(pending, round_problems,
                                                             _solve_problems(round_problems, workers)):
            for key, value in seconds.items():
                phases[key] += value
            if values is None:
                retry += [np.array([c]) for c in group if attempts[c] < len(ATTEMPTS)]
                continue
            x[problem[0]] = values
            solved[group] = True
            inaccurate_answer[group] = status == INACCURATE
        # Judge every solved cell on its final rows; one off its bounds gets a (further) problem of its own.
        rows_, outcomes_, prob_ = _recover(program, x, solved[sample_cell])
        off_bounds = solved & (cells.violation_per_cell(rows_, _coords(outcomes_, bins), prob_) > ACCEPT_VIOLATION)
        solved &= ~off_bounds
        retry += [np.array([c]) for c in np.flatnonzero(off_bounds & (attempts < len(ATTEMPTS)))]
        pending = retry
    failed = np.zeros(cells.n_cells, bool)
    failed[needs_solver] = ~solved[needs_solver]
    solve_end = time.perf_counter()
    accepted = solved[sample_cell]
    z_rows, z_outcomes, z_prob = _recover(program, x, accepted)
    keep = ~accepted[cells.rows]  # every other cell keeps its empirical rows (eq. 4.12)
    n_outcomes = int(np.prod(bins))
    out_rows, out_outcomes, prob = _merged(np.concatenate([cells.rows[keep], z_rows]),
                                           np.concatenate([cells.outcomes[keep], z_outcomes]),
                                           np.concatenate([cells.freq[keep], z_prob]), n_outcomes)
    violation = cells.violation_per_cell(out_rows, _coords(out_outcomes, bins), prob)
    report = MLEReport(cells=cells.n_cells, solver_cells=len(needs_solver), failed_cells=int(failed.sum()),
                       inaccurate_cells=int((solved & inaccurate_answer).sum()),
                       problems=problems, variables=program.n_vars,
                       max_violation=float(violation[solved].max(initial=0.0)),
                       iterations=int(phases.pop("iterations")),
                       seconds={"setup": setup - start, "solve": solve_end - setup,
                                **{f"solve.{k}_cpu": v for k, v in phases.items()},
                                "recover": time.perf_counter() - solve_end})
    return MLESolution(rows=out_rows, outcomes=out_outcomes, prob=prob, report=report)


def build_mle_mdp(batch: Batch, grid: StateGrid, task: TaskModel, next_state: FictitiousNext,
                  lipschitz: Optional[Sequence[Optional[float]]],
                  group_variables: int = DEFAULT_GROUP_VARIABLES, workers: int = 1) -> AbstractMDP:
    """δ-MDP whose rows are the constrained MLE over real and fictitious samples; diagnostics carry the report."""
    start = time.perf_counter()
    index, rows, outcomes, counts, reward_sum, n_fict = successor_counts(batch, grid, task, next_state,
                                                                         by_grid_cell=True)
    if np.any(outcomes == grid.n_cells):
        raise ValueError("the mle model has no per-dimension bound for terminal transitions; "
                         "use it on tasks without terminal states")
    counted = time.perf_counter()
    sol = solve_mle(index.sample_cell, batch.actions, rows, outcomes, counts, grid.bins, lipschitz, group_variables,
                     workers)
    # Unvisited successors merge into the unknown column; their probabilities add up.
    n_cols = index.n_cells + 2
    keys, inverse = np.unique(sol.rows * n_cols + index.columns_of_ids(sol.outcomes), return_inverse=True)
    prob = np.bincount(inverse, weights=sol.prob, minlength=len(keys))
    per_action = index.samples_per_cell[index.sample_cell]
    report = sol.report.as_dict()
    report["seconds"] = {"fictitious": counted - start, **report["seconds"]}
    return AbstractMDP(cell_ids=index.cell_ids, sample_cell=index.sample_cell,
                       reward=cell_or_sample_reward(index, reward_sum, per_action), rows=keys // n_cols,
                       cols=keys % n_cols, prob_low=prob, prob_high=prob, interval=False, n_fictitious=n_fict,
                       diagnostics={"mle": report})
