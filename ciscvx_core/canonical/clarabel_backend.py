"""Clarabel back end: solver settings, the one place Clarabel statuses are mapped, the call.

Clarabel solves ``min 1/2 x'Px + q'x  s.t.  A x + s = b, s in K`` (P upper triangle, CSC).
Its data-update path (``solver.update``) needs ``presolve_enable=False`` and
``input_sparse_dropzeros=False`` and the values in the original CSC order; it keeps the
equilibration of the first data set. The back end uses it when ``SubproblemSettings.use_update``
is on and the solver allows it, else it builds a fresh ``DefaultSolver`` per solve.
"""
import dataclasses
import time
from dataclasses import dataclass, fields
from enum import Enum

import clarabel
import numpy as np


@dataclass(frozen=True)
class SubproblemSettings:
    """Settings of the convex subproblem solve (Clarabel).

    Attributes:
        tol_gap_abs, tol_gap_rel, tol_feas, tol_infeas_abs, tol_infeas_rel, tol_ktratio:
            Clarabel's termination tolerances.
        max_iter: interior-point iteration limit.
        time_limit_s: per-solve time limit in seconds, 0 = none.
        verbose: Clarabel's printing.
        use_update: reuse the solver through ``solver.update`` while the pattern is unchanged
            (measured faster than a fresh solver; see the package report), else build fresh.
        equilibrate_enable: Clarabel's Ruiz equilibration.
        direct_solve_method: 'qdldl' (default; 'faer' was 5-10 % slower here).
        max_threads: 0 = Clarabel's default.
        check_pattern: on every update, verify that no Jacobian of a term with a sparsity
            pattern (``Term(cols, pattern)``) has a nonzero outside it (``ValueError`` naming
            group, term, instance, row and column). Not a Clarabel setting; cheap (one
            ``count_nonzero`` per patterned block, 0.02-0.11 ms per iteration at N = 15), so on
            by default.
    """

    tol_gap_abs: float = 1e-8
    tol_gap_rel: float = 1e-8
    tol_feas: float = 1e-8
    tol_infeas_abs: float = 1e-8
    tol_infeas_rel: float = 1e-8
    tol_ktratio: float = 1e-6
    max_iter: int = 200
    time_limit_s: float = 0.0
    verbose: bool = False
    use_update: bool = True
    equilibrate_enable: bool = True
    direct_solve_method: str = 'qdldl'
    max_threads: int = 0
    check_pattern: bool = True

    def __post_init__(self):
        self.validate()

    def validate(self):
        """Raise ValueError with a readable message for invalid values."""
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name.startswith('tol_') and not (np.isfinite(v) and v > 0):
                raise ValueError(f'SubproblemSettings.{f.name} must be finite and > 0, got {v}')
        if int(self.max_iter) != self.max_iter or self.max_iter < 1:
            raise ValueError(f'SubproblemSettings.max_iter must be an int >= 1, '
                             f'got {self.max_iter}')
        if not (np.isfinite(self.time_limit_s) and self.time_limit_s >= 0):
            raise ValueError('SubproblemSettings.time_limit_s must be finite and >= 0 '
                             f'(0 = none), got {self.time_limit_s}')
        if self.direct_solve_method not in ('qdldl', 'faer', 'mkl', 'panua', 'cholmod'):
            raise ValueError('SubproblemSettings.direct_solve_method: unknown method '
                             f'{self.direct_solve_method!r}')
        return self

    def replace(self, **overrides):
        """A validated copy with ``overrides``."""
        return dataclasses.replace(self, **overrides)

    def to_clarabel(self):
        """The ``clarabel.DefaultSettings`` these settings describe."""
        s = clarabel.DefaultSettings()
        for name in ('tol_gap_abs', 'tol_gap_rel', 'tol_feas', 'tol_infeas_abs',
                     'tol_infeas_rel', 'tol_ktratio'):
            setattr(s, name, float(getattr(self, name)))
        s.max_iter = int(self.max_iter)
        if self.time_limit_s > 0:
            s.time_limit = float(self.time_limit_s)
        s.verbose = bool(self.verbose)
        s.equilibrate_enable = bool(self.equilibrate_enable)
        s.direct_solve_method = self.direct_solve_method
        s.max_threads = int(self.max_threads)
        # Required for solver.update (and harmless otherwise): keep the pattern as given.
        s.presolve_enable = False
        s.input_sparse_dropzeros = False
        return s


class SubproblemStatus(str, Enum):
    """Outcome of one convex subproblem solve."""

    SOLVED = 'solved'
    ALMOST_SOLVED = 'almost_solved'
    PRIMAL_INFEASIBLE = 'primal_infeasible'
    DUAL_INFEASIBLE = 'dual_infeasible'
    ALMOST_PRIMAL_INFEASIBLE = 'almost_primal_infeasible'
    ALMOST_DUAL_INFEASIBLE = 'almost_dual_infeasible'
    MAX_ITERATIONS = 'max_iterations'
    MAX_TIME = 'max_time'
    NUMERICAL_ERROR = 'numerical_error'
    INSUFFICIENT_PROGRESS = 'insufficient_progress'
    CALLBACK_TERMINATED = 'callback_terminated'
    UNSOLVED = 'unsolved'
    SOLVER_ERROR = 'solver_error'

    @property
    def ok(self) -> bool:
        """Solved, or solved to Clarabel's reduced tolerances (AlmostSolved)."""
        return self in (SubproblemStatus.SOLVED, SubproblemStatus.ALMOST_SOLVED)


_MESSAGES = {
    SubproblemStatus.SOLVED: 'solved',
    SubproblemStatus.ALMOST_SOLVED: 'solved to reduced accuracy (Clarabel AlmostSolved)',
    SubproblemStatus.PRIMAL_INFEASIBLE:
        'the convex subproblem is primal infeasible: the hard constraints (bounds, hard linear '
        'rows, cones) admit no point; penalized rows cannot cause this',
    SubproblemStatus.ALMOST_PRIMAL_INFEASIBLE:
        'the convex subproblem is (almost) primal infeasible: the hard constraints (bounds, '
        'hard linear rows, cones) admit no point to reduced accuracy',
    SubproblemStatus.DUAL_INFEASIBLE:
        'the convex subproblem is dual infeasible (unbounded below): some variable is free '
        'in a direction that decreases the objective; the proximal term should prevent this, '
        'check for non-finite data',
    SubproblemStatus.ALMOST_DUAL_INFEASIBLE:
        'the convex subproblem is (almost) dual infeasible (unbounded below)',
    SubproblemStatus.MAX_ITERATIONS: 'Clarabel reached its iteration limit (max_iter)',
    SubproblemStatus.MAX_TIME: 'Clarabel reached its time limit',
    SubproblemStatus.NUMERICAL_ERROR:
        'Clarabel stopped with a numerical error (ill-conditioned data: check scales and row '
        'scaling)',
    SubproblemStatus.INSUFFICIENT_PROGRESS:
        'Clarabel stopped for insufficient progress (ill-conditioned or nearly infeasible data)',
    SubproblemStatus.CALLBACK_TERMINATED: 'Clarabel was stopped by its termination callback',
    SubproblemStatus.UNSOLVED: 'Clarabel returned without solving',
    SubproblemStatus.SOLVER_ERROR: 'Clarabel raised an error',
}

_FROM_CLARABEL = {
    'Solved': SubproblemStatus.SOLVED,
    'AlmostSolved': SubproblemStatus.ALMOST_SOLVED,
    'PrimalInfeasible': SubproblemStatus.PRIMAL_INFEASIBLE,
    'DualInfeasible': SubproblemStatus.DUAL_INFEASIBLE,
    'AlmostPrimalInfeasible': SubproblemStatus.ALMOST_PRIMAL_INFEASIBLE,
    'AlmostDualInfeasible': SubproblemStatus.ALMOST_DUAL_INFEASIBLE,
    'MaxIterations': SubproblemStatus.MAX_ITERATIONS,
    'MaxTime': SubproblemStatus.MAX_TIME,
    'NumericalError': SubproblemStatus.NUMERICAL_ERROR,
    'InsufficientProgress': SubproblemStatus.INSUFFICIENT_PROGRESS,
    'CallbackTerminated': SubproblemStatus.CALLBACK_TERMINATED,
    'Unsolved': SubproblemStatus.UNSOLVED,
}


def map_status(clarabel_status) -> SubproblemStatus:
    """The one mapping of Clarabel's ``SolverStatus`` to :class:`SubproblemStatus`."""
    name = str(clarabel_status).split('.')[-1]
    return _FROM_CLARABEL.get(name, SubproblemStatus.SOLVER_ERROR)


def status_message(status: SubproblemStatus, detail: str = '') -> str:
    """A readable message for ``status`` (plus ``detail`` when given)."""
    msg = _MESSAGES[status]
    return f'{msg}: {detail}' if detail else msg


@dataclass(frozen=True)
class BackendSolution:
    """Raw outcome of one Clarabel call.

    Attributes:
        status: mapped status; x: (n_x,) primal solution (NaN when none came back);
        obj_val: Clarabel's objective (without constants); iterations; solve_ms: wall time of
        the call (set-up included on the fresh path); used_update: whether ``update`` was used;
        detail: exception text for SOLVER_ERROR, else ''.
    """

    status: SubproblemStatus
    x: np.ndarray
    obj_val: float
    iterations: int
    solve_ms: float
    used_update: bool
    detail: str = ''


class ClarabelBackend:
    """Holds one Clarabel solver across iterations and calls it (plain Python)."""

    def __init__(self, settings: SubproblemSettings):
        self.settings = settings
        self._clarabel_settings = settings.to_clarabel()
        self._solver = None

    def reset(self):
        """Drop the held solver; the next solve builds a fresh one."""
        self._solver = None

    def solve(self, P, q, A, b, cones) -> BackendSolution:
        """Solve with the current data (P upper-triangular CSC, A CSC; patterns fixed)."""
        t0 = time.perf_counter()
        used_update = False
        try:
            if (self.settings.use_update and self._solver is not None
                    and self._solver.is_data_update_allowed()):
                self._solver.update(P=P.data, q=q, A=A.data, b=b)
                used_update = True
            else:
                self._solver = clarabel.DefaultSolver(P, q, A, b, cones,
                                                      self._clarabel_settings)
            sol = self._solver.solve()
        except Exception as exc:  # Clarabel raises on malformed data (e.g. NaN, bad cones)
            self._solver = None
            return BackendSolution(SubproblemStatus.SOLVER_ERROR, np.full(A.shape[1], np.nan),
                                   np.nan, 0, 1e3 * (time.perf_counter() - t0), used_update,
                                   f'{type(exc).__name__}: {exc}')
        solve_ms = 1e3 * (time.perf_counter() - t0)
        status = map_status(sol.status)
        x = np.asarray(sol.x, dtype=float)
        if x.shape != (A.shape[1],):
            x = np.full(A.shape[1], np.nan)
        if not status.ok:
            # A failed solve may leave poor equilibration/state behind: start fresh next time.
            self._solver = None
        return BackendSolution(status, x, float(sol.obj_val), int(sol.iterations), solve_ms,
                               used_update)
