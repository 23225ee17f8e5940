"""The convex subproblem of one SCP iteration (paper Sec. V) in Clarabel's conic form.

Problem solved each iteration (physical ``z``, scaled ``zhat = (z - c)/D``, slacks ``nu``)::

    minimize   1/2 z' diag(Q) z + l' z  +  w_px ||zhat - zbarhat||^2  +  w_ep sum(nu)
    subject to linearized rows (penalized, slacks nu), hard linear rows, cones, bounds

Clarabel's variable is ``x = [zhat (n,); nu (n_slack,)]``. With ``z = D zhat + c``::

    P = diag(D^2 Q + 2 w_px, 0),   q = [D (Q c + l) - 2 w_px zbarhat;  w_ep 1]

The CSC patterns of ``A`` and ``P`` (and the cone list) are fixed in the constructor;
:meth:`ConvexSubproblem.update` only writes ``A.data``, ``P.data``, ``b`` and ``q``. The pattern
of ``A`` holds, per term group, the kept entries of each term (its ``Term.pattern``, or the whole
dense (K, r, w) block), the slack entries and the entries of cones and bounds; entries that two
terms write at the same (row, column) are summed. Clarabel's update path gets the values in this
original CSC order.
"""
import dataclasses
import time
from dataclasses import dataclass, field

import clarabel
import numpy as np
import scipy.sparse as sp

from .clarabel_backend import (ClarabelBackend, SubproblemSettings, SubproblemStatus,
                               status_message)
from .constraints import (NONNEG, SOC, ZERO, Bounds, GroupData, LinearEquality,
                          LinearInequality, canonicalize)
from .layout import VariableLayout

_CONE_ORDER = (ZERO, NONNEG, SOC)


@dataclass(frozen=True)
class Objective:
    """User objective in physical variables: ``1/2 z' diag(diag) z + linear' z``.

    Attributes:
        diag: (n,) >= 0 (convexity); linear: (n,).
    """

    diag: np.ndarray
    linear: np.ndarray


@dataclass(frozen=True)
class SubproblemResult:
    """Outcome of :meth:`ConvexSubproblem.solve`.

    Attributes:
        status: :class:`SubproblemStatus`; ok: solved (possibly to reduced accuracy);
        inaccurate: True for AlmostSolved; message: readable outcome.
        z: (n,) physical solution (NaN when none came back).
        J_px: ``||zhat - zbarhat||^2`` (unweighted, scaled variables).
        J_ep: l1 penalty ``sum(nu)`` (unweighted, row-scaled units), evaluated as the minimal
            slacks of the linearized rows at ``z`` (equal to the solver's slacks at an exact
            optimum, but free of interior-point residue on inactive rows).
        cost: user objective ``1/2 z' diag z + linear' z`` at ``z``.
        objective: Clarabel's objective plus the dropped constants, i.e. the subproblem's
            value ``cost + w_px J_px + w_ep sum(nu)``.
        iterations: Clarabel iterations; timings: {'canonicalize_ms', 'solve_ms'}.
        slack: {penalized group name: (K, r) slack values} (|residual| for equalities,
            max(residual, 0) for inequalities, row-scaled units).
        size: (n_x, m, nnz(A)) of the conic problem; used_update: Clarabel's update path used.
    """

    status: SubproblemStatus
    ok: bool
    message: str
    z: np.ndarray
    J_px: float
    J_ep: float
    cost: float
    objective: float
    iterations: int
    timings: dict
    slack: dict
    size: tuple
    inaccurate: bool = False
    used_update: bool = False
    x: np.ndarray = field(default=None, repr=False)


#: Clarabel outcomes of a solve through ``update`` that a fresh solver is tried on once: the
#: numerical ones, not the verdicts on the data (infeasible, unbounded) or the limits.
_FRESH_RETRY = frozenset({SubproblemStatus.NUMERICAL_ERROR,
                          SubproblemStatus.INSUFFICIENT_PROGRESS,
                          SubproblemStatus.SOLVER_ERROR})


class ConvexSubproblem:
    """Canonicalized subproblem with a fixed sparsity pattern, refreshed every iteration.

    Args:
        layout: the variable layout (n physical variables).
        groups: constraint group declarations (see :mod:`.constraints`); names must be unique.
        settings: :class:`SubproblemSettings`.
    """

    def __init__(self, layout: VariableLayout, groups, settings: SubproblemSettings = None):
        self.layout = layout
        self.settings = settings if settings is not None else SubproblemSettings()
        n = layout.n
        # 1. canonicalize each group; slack columns follow the n scaled variables.
        canons, names, slack_start, named = [], set(), n, []
        for i, g in enumerate(groups):
            if isinstance(g, Bounds) and g.name is None:
                g = dataclasses.replace(g, name=f'bounds#{i}')
            if g.name in names:
                raise ValueError(f'duplicate constraint group name {g.name!r}')
            names.add(g.name)
            c = canonicalize(g, layout, slack_start)
            if c.filler is not None:
                c.filler.check_pattern = bool(self.settings.check_pattern)
            slack_start += c.n_slack
            canons.append(c)
            named.append(g)
        self.groups = tuple(named)
        self._canons = {c.name: c for c in canons}
        self.n = n
        self.n_slack = slack_start - n
        self.n_x = slack_start
        # 2. stack the parts by cone family: zero rows, then nonnegative rows, then SOCs.
        parts = [(c, j, p) for c in canons for j, p in enumerate(c.parts)]
        ordered = [t for cone in _CONE_ORDER for t in parts if t[2].cone == cone]
        row0, ent0 = 0, 0
        self._row_start, self._ent_start = {}, {}
        rows, cols, vals, b = [], [], [], []
        soc_dims = []
        for c, j, p in ordered:
            self._row_start[(c.name, j)] = row0
            self._ent_start[(c.name, j)] = ent0
            rows.append(p.rows + row0)
            cols.append(p.cols)
            vals.append(p.vals)
            b.append(p.b)
            soc_dims.extend(p.soc_dims)
            row0 += p.m
            ent0 += p.rows.size
        self.m = row0
        m_zero = sum(p.m for _, _, p in ordered if p.cone == ZERO)
        m_nonneg = sum(p.m for _, _, p in ordered if p.cone == NONNEG)
        self.cones = ([clarabel.ZeroConeT(m_zero)] if m_zero else []) + (
            [clarabel.NonnegativeConeT(m_nonneg)] if m_nonneg else []) + [
            clarabel.SecondOrderConeT(int(d)) for d in soc_dims]
        rows = np.concatenate(rows) if rows else np.zeros(0, np.int64)
        cols = np.concatenate(cols) if cols else np.zeros(0, np.int64)
        self._vals = np.concatenate(vals) if vals else np.zeros(0)
        self._b = np.concatenate(b) if b else np.zeros(0)
        # 3. fix the CSC pattern once: unique (col, row) keys, duplicates summed by bincount.
        keys = cols * max(self.m, 1) + rows
        uniq, self._pos = np.unique(keys, return_inverse=True)
        self.nnz = uniq.size
        indices = (uniq % max(self.m, 1)).astype(np.int32)
        counts = np.bincount(uniq // max(self.m, 1), minlength=self.n_x)
        indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self._A = sp.csc_matrix((np.zeros(self.nnz), indices, indptr), shape=(self.m, self.n_x))
        self._write_A()
        # P: diagonal on the n scaled variables, no entries for the slack columns.
        p_indptr = np.concatenate([np.arange(n + 1), np.full(self.n_slack, n)]).astype(np.int32)
        self._P = sp.csc_matrix((np.zeros(n), np.arange(n, dtype=np.int32), p_indptr),
                                shape=(self.n_x, self.n_x))
        self._q = np.zeros(self.n_x)
        # 4. hard linear groups with data at declaration are filled (and normalized) now.
        for g in self.groups:
            if isinstance(g, (LinearEquality, LinearInequality)) and g.data is not None:
                self._fill(self._canons[g.name], g.data, layout.offset)
        self._backend = ClarabelBackend(self.settings)
        self._updated = False
        self._zbar_hat = None
        self._objective = None
        self._w = (np.nan, np.nan)
        self._canon_ms = 0.0
        self._penalized = [c for c in canons if c.penalized]
        self._bound_message = '; '.join(c.message for c in canons if c.message)

    # -- data ------------------------------------------------------------------------------------
    @property
    def A(self) -> sp.csc_matrix:
        """The constraint matrix (fixed pattern; its ``.data`` is rewritten by update)."""
        return self._A

    @property
    def P(self) -> sp.csc_matrix:
        """The upper-triangular objective matrix (diagonal pattern)."""
        return self._P

    @property
    def b(self) -> np.ndarray:
        return self._b

    @property
    def q(self) -> np.ndarray:
        return self._q

    @property
    def size(self) -> tuple:
        """(n_x, m, nnz(A))."""
        return (self.n_x, self.m, self.nnz)

    def group_rows(self, name: str) -> slice:
        """Global rows of group ``name``'s main part (its K*r rows, row k*r + i)."""
        c = self._canons[name]
        s = self._row_start[(name, 0)]
        return slice(s, s + c.parts[0].m)

    def _write_A(self):
        data = np.bincount(self._pos, weights=self._vals, minlength=self.nnz)
        if data.size != self._A.data.size:
            raise ValueError(f'nnz mismatch: pattern has {self._A.data.size} entries, data has '
                             f'{data.size}')
        self._A.data[:] = data

    def _fill(self, canon, data, zbar):
        vals, b = canon.fill(data, zbar)
        e0 = self._ent_start[(canon.name, 0)]
        if vals.size != canon.n_dyn:
            raise ValueError(f'group {canon.name!r}: nnz mismatch ({vals.size} values for '
                             f'{canon.n_dyn} pattern entries)')
        self._vals[e0:e0 + vals.size] = vals
        r0 = self._row_start[(canon.name, 0)]
        self._b[r0:r0 + b.size] = b

    def update(self, zbar: np.ndarray, data: dict, objective: Objective, w_px: float,
               w_ep: float) -> None:
        """Write this iteration's data (values only; the pattern never changes).

        Args:
            zbar: (n,) physical linearization point / proximal centre.
            data: {group name: GroupData}; required for every linearized group, optional for
                hard linear groups (refresh), not allowed for cones and bounds.
            objective: :class:`Objective` (physical variables).
            w_px, w_ep: proximal and exact-penalty weights (> 0 and >= 0).

        Raises:
            ValueError: wrong shapes (e.g. a Jacobian not (K, r, w)), missing or unknown data,
                non-finite values, an nnz mismatch, a Jacobian with a nonzero outside its
                term's sparsity pattern (with ``settings.check_pattern``).
        """
        t0 = time.perf_counter()
        lay = self.layout
        zbar = np.asarray(zbar, dtype=float)
        if zbar.shape != (self.n,):
            raise ValueError(f'zbar has shape {zbar.shape}, expected ({self.n},)')
        if not np.all(np.isfinite(zbar)):
            raise ValueError('zbar has non-finite entries')
        if not (np.isfinite(w_px) and w_px > 0 and np.isfinite(w_ep) and w_ep >= 0):
            raise ValueError(f'need w_px > 0 and w_ep >= 0 (finite), got {w_px}, {w_ep}')
        unknown = set(data) - set(self._canons)
        if unknown:
            raise ValueError(f'data for unknown group(s) {sorted(unknown)}')
        for name, canon in self._canons.items():
            d = data.get(name)
            if not canon.dynamic:
                if d is not None:
                    raise ValueError(f'group {name!r} ({canon.kind}) takes no per-iteration '
                                     'data')
                continue
            if d is None:
                if canon.penalized:
                    raise ValueError(f'missing data for linearized group {name!r}')
                if canon.filler.last is None:
                    raise ValueError(f'hard linear group {name!r} has never received data '
                                     '(give it at declaration or in the first update)')
                continue
            if not isinstance(d, GroupData):
                raise ValueError(f'data for {name!r} must be a GroupData')
            self._fill(canon, d, zbar)
        if not np.all(np.isfinite(self._vals)) or not np.all(np.isfinite(self._b)):
            raise ValueError('constraint data has non-finite entries')
        self._write_A()
        Q = np.asarray(objective.diag, dtype=float)
        lin = np.asarray(objective.linear, dtype=float)
        if Q.shape != (self.n,) or lin.shape != (self.n,):
            raise ValueError(f'objective diag/linear must have shape ({self.n},), got '
                             f'{Q.shape} and {lin.shape}')
        if not (np.all(np.isfinite(Q)) and np.all(np.isfinite(lin))):
            raise ValueError('objective has non-finite entries')
        if np.any(Q < 0):
            raise ValueError('objective diag must be >= 0 (convex)')
        D, c = lay.scale, lay.offset
        zbar_hat = (zbar - c) / D
        self._P.data[:] = D * D * Q + 2.0 * w_px
        self._q[:self.n] = D * (Q * c + lin) - 2.0 * w_px * zbar_hat
        self._q[self.n:] = w_ep
        self._zbar_hat = zbar_hat
        self._objective = (Q, lin)
        self._w = (float(w_px), float(w_ep))
        self._const = 0.5 * c @ (Q * c) + lin @ c + w_px * zbar_hat @ zbar_hat
        self._updated = True
        self._canon_ms = 1e3 * (time.perf_counter() - t0)

    # -- solve -----------------------------------------------------------------------------------
    def solve(self) -> SubproblemResult:
        """Solve the current subproblem with Clarabel; failures come back as values."""
        if not self._updated:
            raise RuntimeError('ConvexSubproblem.solve() before the first update()')
        sol = self._backend.solve(self._P, self._q, self._A, self._b, self.cones)
        solve_ms = sol.solve_ms
        if sol.used_update and sol.status in _FRESH_RETRY:
            # The update path keeps the equilibration of the first data set; data that have
            # drifted far from it can fail numerically where a fresh solver (equilibrated on
            # these data) does not. The failed solve dropped the held solver: solve again.
            sol = self._backend.solve(self._P, self._q, self._A, self._b, self.cones)
            solve_ms += sol.solve_ms
        timings = {'canonicalize_ms': self._canon_ms, 'solve_ms': solve_ms}
        status = sol.status
        x = sol.x
        detail = sol.detail
        if status in (SubproblemStatus.PRIMAL_INFEASIBLE,
                      SubproblemStatus.ALMOST_PRIMAL_INFEASIBLE) and self._bound_message:
            detail = self._bound_message
        message = status_message(status, detail)
        nan = float('nan')
        if not np.all(np.isfinite(x)):
            return SubproblemResult(status, False, message, np.full(self.n, np.nan), nan, nan,
                                    nan, nan, sol.iterations, timings, {}, self.size,
                                    used_update=sol.used_update, x=x)
        zhat = x[:self.n]
        z = self.layout.from_scaled(zhat)
        J_px = float(np.sum((zhat - self._zbar_hat) ** 2))
        xz = np.concatenate([zhat, np.zeros(self.n_slack)])
        resid = self._A @ xz - self._b
        slack, J_ep = {}, 0.0
        for c in self._penalized:
            g = c.filler.group
            r = resid[self.group_rows(c.name)].reshape(g.K, g.r)
            s = np.abs(r) if c.kind == 'linearized_eq' else np.maximum(r, 0.0)
            slack[c.name] = s
            J_ep += float(s.sum())
        Q, lin = self._objective
        cost = float(0.5 * z @ (Q * z) + lin @ z)
        objective = float(sol.obj_val + self._const)
        ok = status.ok
        return SubproblemResult(status, ok, message, z, J_px, J_ep, cost, objective,
                                sol.iterations, timings, slack, self.size,
                                inaccurate=status == SubproblemStatus.ALMOST_SOLVED,
                                used_update=sol.used_update, x=x)

    def violations(self, data: dict) -> dict:
        """Violation of each nonlinear row at its linearization point zbar.

        Returns {penalized group name: (K, r) array}: ``rs |g(zbar)|`` for linearized
        equalities, ``rs max(g(zbar), 0)`` for linearized inequalities (``g = data[name].value``,
        rs the group's row scale), in J_ep's row-scaled units: the slack each row would need
        at ``z = zbar``; their sum is the l1 penalty of the nonlinear rows there.
        """
        out = {}
        for c in self._penalized:
            g = c.filler.group
            r = g.row_scale * np.asarray(data[c.name].value, dtype=float)
            out[c.name] = np.abs(r) if c.kind == 'linearized_eq' else np.maximum(r, 0.0)
        return out

    def reset_solver(self):
        """Forget the held Clarabel solver (the next solve builds a fresh one)."""
        self._backend.reset()
