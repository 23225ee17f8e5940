"""Constraint groups (declared once) and their canonicalizers (one function per kind).

Every row value is affine in the physical variables ``z`` (paper Sec. V: linearized nonconvex
constraints, exact l1 penalty; convex constraints kept intact)::

    value[k] = const[k] + sum_terms J_term[k] @ z[cols_term[k]],    k = 0..K-1,  (r,) rows each

with Jacobian blocks ``J_term`` of shape (K, r, w) for ``Term(cols (K, w))``, always passed dense
(:class:`GroupData`). A term may declare a fixed boolean sparsity ``pattern`` (shared ``(r, w)``
or per instance ``(K, r, w)``): only the pattern's entries enter the CSC structure of ``A`` and
are written each iteration; every entry outside it must be exactly zero in every iterate (a
structural zero of the math, checked on every fill unless ``check_pattern`` is off). With
``P_t`` the pattern (all True when None), every identity below reads ``J_t`` as ``J_t * P_t``:
the rows, their right-hand sides and the hard-row normalization all use the kept entries only.

The canonicalizers produce Clarabel's conic form ``A x + s = b, s in cone`` over the solver vector
``x = [zhat (n,), slacks]``, where ``z = D zhat + c`` (the layout's affine scaling, Sec. VI), so
``J z = (J D) zhat + J c``. Each canonicalizer returns a :class:`GroupCanon` whose ``parts`` are
:class:`ConeRows` (COO entries in local row numbers, one cone family each); the assembler stacks
them, fixes the CSC pattern once and calls :meth:`GroupCanon.fill` every iteration, which writes
only the data-dependent entry values and right-hand sides.

Row scaling ``row_scale`` (shape (r,) or (K, r), fixed, > 0) multiplies a group's rows before
they enter ``A``; for penalized rows it defines the units of the l1 penalty ``J_ep``. Hard rows
(linear equalities/inequalities) are additionally row-normalized once (preconditioning, Sec. VI),
from the first data they receive (the max over the kept entries of each row); SOC rows are scaled
uniformly per cone.
"""
from dataclasses import dataclass, field

import numpy as np

ZERO, NONNEG, SOC = 'zero', 'nonneg', 'soc'


# ------------------------------------------------------------------------------------------------
# Declarations (structure, fixed at set-up)
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Term:
    """One Jacobian block of a group: instance k uses the variables ``z[cols[k]]``.

    Attributes:
        cols: (K, w) int global variable indices (from ``VariableLayout.index``).
        pattern: optional boolean structural sparsity of the block, shared by every instance
            ``(r, w)`` or per instance ``(K, r, w)``; None = dense (every entry kept). Entry
            ``[k, i, j]`` outside the pattern must be exactly zero in every iterate's Jacobian;
            only the kept entries enter the constraint matrix. Fixed at set-up like ``cols``.
    """

    cols: np.ndarray
    pattern: np.ndarray = None

    def __post_init__(self):
        cols = np.asarray(self.cols)
        if cols.ndim == 1:
            cols = cols[None, :]
        if cols.ndim != 2 or not np.issubdtype(cols.dtype, np.integer):
            raise ValueError(f'Term.cols must be a (K, w) int array, got {cols.dtype} '
                             f'of shape {cols.shape}')
        cols = cols.astype(np.int64)
        cols.setflags(write=False)
        object.__setattr__(self, 'cols', cols)
        if self.pattern is not None:
            pat = np.asarray(self.pattern)
            if pat.dtype != bool:
                if not (np.issubdtype(pat.dtype, np.number) and np.all((pat == 0) | (pat == 1))):
                    raise ValueError('Term.pattern must be boolean (or 0/1), got dtype '
                                     f'{pat.dtype}')
                pat = pat.astype(bool)
            w = cols.shape[1]
            if pat.ndim not in (2, 3) or pat.shape[-1] != w:
                raise ValueError(f'Term.pattern must have shape (r, {w}) or (K, r, {w}) for '
                                 f'cols of shape {cols.shape}, got {pat.shape}')
            if pat.ndim == 3 and pat.shape[0] != cols.shape[0]:
                raise ValueError(f'Term.pattern of shape {pat.shape} is per instance but cols '
                                 f'have K = {cols.shape[0]} instances')
            pat = pat.copy()
            pat.setflags(write=False)
            object.__setattr__(self, 'pattern', pat)

    @property
    def dense(self) -> bool:
        """True when the term has no pattern (every entry kept)."""
        return self.pattern is None

    def mask(self, K: int, r: int) -> np.ndarray:
        """The (K, r, w) boolean mask of the kept entries (a read-only broadcast view)."""
        w = self.cols.shape[1]
        if self.pattern is None:
            return np.broadcast_to(np.ones((), bool), (K, r, w))
        return np.broadcast_to(self.pattern, (K, r, w))


@dataclass(frozen=True)
class GroupData:
    """Per-iteration data of a term-based group.

    Attributes:
        value: (K, r). For linearized groups the value ``g(zbar)``; for hard linear groups the
            constant ``const`` (None = 0).
        jac: ``{term index: (K, r, w) Jacobian}`` for every term of the group.
    """

    value: object = None
    jac: dict = field(default_factory=dict)


@dataclass(frozen=True)
class _TermGroup:
    name: str
    K: int
    r: int
    terms: tuple
    row_scale: object = 1.0

    def __post_init__(self):
        terms = tuple(t if isinstance(t, Term) else Term(t) for t in self.terms)
        object.__setattr__(self, 'terms', terms)
        object.__setattr__(self, 'K', int(self.K))
        object.__setattr__(self, 'r', int(self.r))
        if self.K < 0 or self.r < 0:
            raise ValueError(f'group {self.name!r}: K and r must be >= 0')
        for i, t in enumerate(terms):
            if t.cols.shape[0] != self.K:
                raise ValueError(f'group {self.name!r}: term {i} has cols of shape '
                                 f'{t.cols.shape}, expected ({self.K}, w)')
            if t.pattern is not None and t.pattern.shape[-2] != self.r:
                raise ValueError(f'group {self.name!r}: term {i} has a pattern of shape '
                                 f'{t.pattern.shape}, expected (r, w) or (K, r, w) with '
                                 f'r = {self.r}')
        try:
            rs = np.broadcast_to(np.asarray(self.row_scale, dtype=float),
                                 (self.K, self.r)).copy()
        except ValueError as exc:
            raise ValueError(f'group {self.name!r}: row_scale not broadcastable to '
                             f'(K, r) = ({self.K}, {self.r})') from exc
        if not np.all(np.isfinite(rs)) or np.any(rs <= 0.0):
            raise ValueError(f'group {self.name!r}: row_scale must be finite and > 0')
        rs.setflags(write=False)
        object.__setattr__(self, 'row_scale', rs)


@dataclass(frozen=True)
class LinearizedEquality(_TermGroup):
    """Linearized nonconvex equality ``g(zbar) + grad g(zbar)(z - zbar) = 0``, l1-penalized."""


@dataclass(frozen=True)
class LinearizedInequality(_TermGroup):
    """Linearized nonconvex inequality ``g(zbar) + grad g(zbar)(z - zbar) <= 0``, l1-penalized."""


@dataclass(frozen=True)
class LinearEquality(_TermGroup):
    """Hard affine equality ``const + J z = 0``; optional initial ``data`` (else first update)."""

    data: GroupData = None


@dataclass(frozen=True)
class LinearInequality(_TermGroup):
    """Hard affine inequality ``const + J z <= 0``; optional initial ``data``."""

    data: GroupData = None


@dataclass(frozen=True)
class SecondOrderCone:
    """Hard cones ``||z[cols_t[k]]||_2 <= mu[k] z[cols_n[k]]``, k = 0..K-1 (friction cones).

    Attributes:
        cols_t: (K, d) int, tangential components; cols_n: (K,) int; mu: (K,) >= 0.
    """

    name: str
    K: int
    cols_t: np.ndarray
    cols_n: np.ndarray
    mu: object = 1.0

    def __post_init__(self):
        K = int(self.K)
        object.__setattr__(self, 'K', K)
        ct = np.asarray(self.cols_t)
        cn = np.asarray(self.cols_n).reshape(-1)
        if ct.ndim != 2 or ct.shape[0] != K or not np.issubdtype(ct.dtype, np.integer):
            raise ValueError(f'SOC {self.name!r}: cols_t must be (K={K}, d) int, got {ct.shape}')
        if cn.shape != (K,) or not np.issubdtype(cn.dtype, np.integer):
            raise ValueError(f'SOC {self.name!r}: cols_n must be (K={K},) int, got {cn.shape}')
        mu = np.broadcast_to(np.asarray(self.mu, dtype=float), (K,)).copy()
        if not np.all(np.isfinite(mu)) or np.any(mu < 0.0):
            raise ValueError(f'SOC {self.name!r}: mu must be finite and >= 0')
        object.__setattr__(self, 'cols_t', ct.astype(np.int64))
        object.__setattr__(self, 'cols_n', cn.astype(np.int64))
        object.__setattr__(self, 'mu', mu)


@dataclass(frozen=True)
class Bounds:
    """Hard box ``lo <= z[cols] <= hi``; an infinite side gets no row.

    Attributes:
        cols: (m,) int; lo, hi: (m,) (broadcastable), +-inf allowed.
    """

    cols: np.ndarray
    lo: object = -np.inf
    hi: object = np.inf
    name: str = None

    def __post_init__(self):
        cols = np.asarray(self.cols).reshape(-1)
        if not np.issubdtype(cols.dtype, np.integer):
            raise ValueError(f'Bounds {self.name!r}: cols must be int')
        lo = np.broadcast_to(np.asarray(self.lo, dtype=float), cols.shape).copy()
        hi = np.broadcast_to(np.asarray(self.hi, dtype=float), cols.shape).copy()
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo == np.inf) or np.any(
                hi == -np.inf):
            raise ValueError(f'Bounds {self.name!r}: lo/hi must not be NaN, lo != +inf, '
                             'hi != -inf')
        object.__setattr__(self, 'cols', cols.astype(np.int64))
        object.__setattr__(self, 'lo', lo)
        object.__setattr__(self, 'hi', hi)


# ------------------------------------------------------------------------------------------------
# Canonical pieces
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ConeRows:
    """Rows of one cone family from one group: ``A_loc x + s = b_loc, s in cone``.

    Attributes:
        cone: ZERO, NONNEG or SOC.
        m: number of rows.
        soc_dims: sizes of the individual second-order cones (sum = m) when cone == SOC.
        rows: (E,) local row of each entry; cols: (E,) column in ``x = [zhat, slacks]``.
        vals: (E,) initial entry values (the entries a fill rewrites come first).
        b: (m,) initial right-hand side.
    """

    cone: str
    m: int
    rows: np.ndarray
    cols: np.ndarray
    vals: np.ndarray
    b: np.ndarray
    soc_dims: tuple = ()


class GroupCanon:
    """A canonicalized group: its ``parts`` and, for term groups, the per-iteration ``fill``.

    Attributes:
        name, kind: the group's name and kind ('linearized_eq', 'linearized_ineq', 'linear_eq',
            'linear_ineq', 'soc', 'bounds').
        parts: tuple of :class:`ConeRows`; for term groups ``parts[0]`` holds the group's K*r
            rows (row k*r + i is instance k, row i) and its first ``n_dyn`` entries are rewritten
            by :meth:`fill`.
        n_slack: slack variables the group adds (columns ``slack_start ...``).
        penalized: whether ``parts[0]`` rows are l1-penalized (J_ep counts them).
        message: diagnostic for set-up conflicts (e.g. bounds with lo > hi), or ''.
    """

    def __init__(self, name, kind, parts, n_slack=0, slack_start=0, penalized=False,
                 filler=None, message=''):
        self.name = name
        self.kind = kind
        self.parts = tuple(parts)
        self.n_slack = n_slack
        self.slack_start = slack_start
        self.penalized = penalized
        self.filler = filler
        self.message = message

    @property
    def dynamic(self) -> bool:
        return self.filler is not None

    @property
    def n_dyn(self) -> int:
        return 0 if self.filler is None else self.filler.n_entries

    def fill(self, data, zbar):
        """(vals (n_dyn,), b (parts[0].m,)) for this iteration's data; see the kind's docs."""
        return self.filler.fill(data, zbar)


class _TermEntries:
    """The kept entries of one term of a group, in ravel order of its (K, r, w) Jacobian.

    Attributes:
        sel: (E,) flat indices into the (K, r, w) Jacobian of the kept entries (None = dense,
            every entry in ravel order); n_outside: how many entries the pattern drops.
        rows: (E,) local row ``k r + i``; cols: (E,) global variable; dscale: (E,) ``D[cols]``
            (patterned terms; a dense term uses ``scale_cols`` (K, 1, w)).
    """

    def __init__(self, term, K, r, scale):
        w = term.cols.shape[1]
        self.shape = (K, r, w)
        self.dense = term.pattern is None
        if self.dense:
            self.sel, self.n_outside, self.dscale = None, 0, None
            self.rows = np.broadcast_to(
                np.arange(K * r, dtype=np.int64).reshape(K, r)[:, :, None], (K, r, w)).ravel()
            self.cols = np.broadcast_to(term.cols[:, None, :], (K, r, w)).ravel()
            self.scale_cols = scale[term.cols][:, None, :]                       # (K, 1, w)
        else:
            flat = term.mask(K, r).ravel()
            self.sel = np.flatnonzero(flat)
            self.n_outside = int(flat.size - self.sel.size)
            k, i, j = np.unravel_index(self.sel, (K, r, w))
            self.rows = (k * r + i).astype(np.int64)
            self.cols = term.cols[k, j]
            self.scale_cols = None
            self.dscale = scale[self.cols]
        self.n = self.rows.size


def _describe_variable(layout, index):
    """'z[i] (block 'X'[k, j])' for a global variable index."""
    for blk in getattr(layout, 'blocks', ()):
        sl = layout.slice(blk.name)
        if sl.start <= index < sl.stop:
            pos = np.unravel_index(index - sl.start, blk.shape) if blk.shape else ()
            return f'z[{index}] (block {blk.name!r}{list(int(p) for p in pos)})'
    return f'z[{index}]'


class _TermFiller:
    """Entry values and right-hand sides of a term group, shared by the four term kinds.

    With ``rs`` the (K, r) row scale, ``eta`` the (K, r) hard-row normalization (1 for penalized
    rows), ``D``/``c`` the layout scaling and ``P_t`` term t's sparsity pattern (all True when
    dense), it writes, for the kept entries ``P_t[k, i, j]`` only::

        A entries of term t, instance k, row i, column j:  eta rs J_t[k, i, j] D[cols_t[k, j]]
        penalized:  b = rs (J (zbar - c) - g(zbar))            (g = data.value)
        hard:       b = -eta rs (const + J c)                  (const = data.value or 0)

    where ``J`` means ``sum_t J_t * P_t``. Entries are gathered with precomputed flat indices
    (no per-entry Python work). ``check_pattern`` (default True): every fill verifies that the
    Jacobian of each patterned term has no nonzero outside its pattern (one ``count_nonzero``
    of the dense block against that of the kept entries) and raises a ``ValueError`` naming the
    group, term, instance, row and column otherwise.
    """

    def __init__(self, group, layout, penalized):
        self.group = group
        self.layout = layout
        self.penalized = penalized
        self.scale = np.asarray(layout.scale)
        self.offset = np.asarray(layout.offset)
        self.widths = [t.cols.shape[1] for t in group.terms]
        self.entries = [_TermEntries(t, group.K, group.r, self.scale) for t in group.terms]
        self.n_entries = sum(e.n for e in self.entries)
        self.check_pattern = True
        # Hard rows: normalization fixed from the first data seen, then kept (Sec. VI).
        self.eta = None if not penalized else np.ones((group.K, group.r))
        self.last = None

    def _check(self, data):
        g = self.group
        if data is None:
            raise ValueError(f'group {g.name!r}: no data given')
        jac = data.jac
        unknown = set(jac) - set(range(len(g.terms)))
        if unknown:
            raise ValueError(f'group {g.name!r}: unknown term index(es) {sorted(unknown)}; '
                             f'the group has {len(g.terms)} term(s)')
        out = []
        for t, w in enumerate(self.widths):
            if t not in jac:
                raise ValueError(f'group {g.name!r}: missing Jacobian for term {t}')
            J = np.asarray(jac[t], dtype=float)
            if J.shape != (g.K, g.r, w):
                raise ValueError(f'group {g.name!r}: term {t} Jacobian has shape {J.shape}, '
                                 f'expected (K, r, w) = ({g.K}, {g.r}, {w}); the sparsity '
                                 'pattern is fixed at set-up')
            out.append(J)
        value = data.value
        if value is None:
            if self.penalized:
                raise ValueError(f'group {g.name!r}: value g(zbar) is required')
            value = np.zeros((g.K, g.r))
        else:
            value = np.asarray(value, dtype=float)
            if value.shape != (g.K, g.r):
                raise ValueError(f'group {g.name!r}: value has shape {value.shape}, expected '
                                 f'(K, r) = ({g.K}, {g.r})')
        return value, out

    def _outside_error(self, t, J):
        """The readable error for nonzeros of term t's Jacobian outside its pattern."""
        g = self.group
        term = g.terms[t]
        bad = (J != 0.0) & ~term.mask(g.K, g.r)
        k, i, j = (int(a) for a in np.argwhere(bad)[0])
        count = int(bad.sum())
        worst = float(np.nanmax(np.abs(J[bad]))) if np.any(~np.isnan(J[bad])) else np.nan
        var = _describe_variable(self.layout, int(term.cols[k, j]))
        return ValueError(
            f'group {g.name!r}: term {t} Jacobian has {count} nonzero entr'
            f'{"y" if count == 1 else "ies"} outside its sparsity pattern (largest |J| = '
            f'{worst:.3g}); first at instance k={k}, row i={i}, column j={j} (variable {var}): '
            f'J = {J[k, i, j]:.6g}. The pattern must contain every entry that can be nonzero.')

    def fill(self, data, zbar):
        g = self.group
        value, jacs = self._check(data)
        rs = g.row_scale
        kr = g.K * g.r
        kept, scaled = [], []
        for t, (J, e) in enumerate(zip(jacs, self.entries)):
            if e.dense:
                kept.append(None)
                scaled.append(J * e.scale_cols)                               # J D, (K, r, w)
                continue
            flat = J.reshape(-1)
            js = flat[e.sel]
            if self.check_pattern and e.n_outside and (
                    np.count_nonzero(flat) != np.count_nonzero(js)):
                raise self._outside_error(t, J)
            kept.append(js)
            scaled.append(js * e.dscale)                                      # (E,)
        if self.eta is None:
            # Row normalization of hard rows, fixed once: eta = 1 / max_j |rs (J D)_ij| over
            # the kept entries.
            rowmax = np.zeros(kr)
            for S, e in zip(scaled, self.entries):
                if not S.size:
                    continue
                if e.dense:
                    rowmax = np.maximum(rowmax, np.abs(S).max(axis=2).ravel())
                else:
                    np.maximum.at(rowmax, e.rows, np.abs(S))
            rowmax = rowmax.reshape(g.K, g.r) * rs
            self.eta = np.where(rowmax > 0.0, 1.0 / np.where(rowmax > 0.0, rowmax, 1.0), 1.0)
        factor = self.eta * rs                                              # (K, r)
        fflat = factor.ravel()
        vals = [(S * factor[:, :, None]).ravel() if e.dense else S * fflat[e.rows]
                for S, e in zip(scaled, self.entries)]
        vals = np.concatenate(vals) if vals else np.zeros(0)
        if self.penalized:
            b = rs * (self._apply(jacs, kept, zbar - self.offset) - value)
        else:
            b = -factor * (value + self._apply(jacs, kept, self.offset))
        self.last = data
        return vals, b.ravel()

    def _apply(self, jacs, kept, vec):
        """(K, r) = sum_t (J_t * P_t)[k] @ vec[cols_t[k]]."""
        g = self.group
        kr = g.K * g.r
        acc = np.zeros(kr)
        for t, J, js, e in zip(g.terms, jacs, kept, self.entries):
            if e.dense:
                acc += np.einsum('krw,kw->kr', J, vec[t.cols]).ravel()
            elif e.n:
                acc += np.bincount(e.rows, weights=js * vec[e.cols], minlength=kr)
        return acc.reshape(g.K, g.r)


def _term_structure(group):
    """Local rows and columns of the kept J entries of ``group``, term by term, each term's in
    ravel order of its (K, r, w) block restricted to its pattern (the order ``fill`` writes)."""
    K, r = group.K, group.r
    rows, cols = [], []
    local = np.arange(K * r, dtype=np.int64).reshape(K, r)
    for t in group.terms:
        w = t.cols.shape[1]
        r_all = np.broadcast_to(local[:, :, None], (K, r, w))
        c_all = np.broadcast_to(t.cols[:, None, :], (K, r, w))
        if t.pattern is None:
            rows.append(r_all.ravel())
            cols.append(c_all.ravel())
        else:
            m = t.mask(K, r)
            rows.append(r_all[m])
            cols.append(c_all[m])
    if not rows:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(rows), np.concatenate(cols)


def _check_cols(name, cols, n):
    if cols.size and (cols.min() < 0 or cols.max() >= n):
        raise ValueError(f'group {name!r}: variable index out of range [0, {n})')


# ------------------------------------------------------------------------------------------------
# Canonicalizers: one function per constraint kind
# ------------------------------------------------------------------------------------------------
def canonicalize_linearized_equality(group, layout, slack_start):
    """Linearized equality with exact l1 penalty (Sec. V, prox-linear with exact penalization).

    Identity: ``rs (g(zbar) + J (z - zbar)) = nu+ - nu-,  nu+, nu- >= 0``, cost ``w_ep sum(nu)``.
    Conic form with ``x = [zhat; nu+ (Kr); nu- (Kr)]``::

        [rs J D, -I, +I] x + s = rs (J (zbar - c) - g(zbar)),   s in {0}^(Kr)
        [0, -I, 0; 0, 0, -I] x + s = 0,                          s in R+^(2Kr)

    ``J`` is ``sum_t J_t * P_t`` (the term patterns): ``rs J D`` has one structural entry per
    kept Jacobian entry, and the identity is exact because ``J_t`` vanishes outside ``P_t``.
    """
    rows, cols = _term_structure(group)
    _check_cols(group.name, cols, layout.n)
    kr = group.K * group.r
    loc = np.arange(kr, dtype=np.int64)
    sp, sm = slack_start + loc, slack_start + kr + loc
    main = ConeRows(ZERO, kr,
                    rows=np.concatenate([rows, loc, loc]),
                    cols=np.concatenate([cols, sp, sm]),
                    vals=np.concatenate([np.zeros(rows.size), -np.ones(kr), np.ones(kr)]),
                    b=np.zeros(kr))
    pos = ConeRows(NONNEG, 2 * kr, rows=np.arange(2 * kr, dtype=np.int64),
                   cols=np.concatenate([sp, sm]), vals=-np.ones(2 * kr), b=np.zeros(2 * kr))
    return GroupCanon(group.name, 'linearized_eq', (main, pos), n_slack=2 * kr,
                      slack_start=slack_start, penalized=True,
                      filler=_TermFiller(group, layout, penalized=True))


def canonicalize_linearized_inequality(group, layout, slack_start):
    """Linearized inequality with exact l1 penalty (Sec. V).

    Identity: ``rs (g(zbar) + J (z - zbar)) <= nu,  nu >= 0``, cost ``w_ep sum(nu)``.
    Conic form with ``x = [zhat; nu (Kr)]``::

        [rs J D, -I] x + s = rs (J (zbar - c) - g(zbar)),   s in R+^(Kr)
        [0, -I] x + s = 0,                                   s in R+^(Kr)

    ``J`` is ``sum_t J_t * P_t`` (one structural entry per kept Jacobian entry).
    """
    rows, cols = _term_structure(group)
    _check_cols(group.name, cols, layout.n)
    kr = group.K * group.r
    loc = np.arange(kr, dtype=np.int64)
    sv = slack_start + loc
    main = ConeRows(NONNEG, kr, rows=np.concatenate([rows, loc]), cols=np.concatenate([cols, sv]),
                    vals=np.concatenate([np.zeros(rows.size), -np.ones(kr)]), b=np.zeros(kr))
    pos = ConeRows(NONNEG, kr, rows=loc.copy(), cols=sv, vals=-np.ones(kr), b=np.zeros(kr))
    return GroupCanon(group.name, 'linearized_ineq', (main, pos), n_slack=kr,
                      slack_start=slack_start, penalized=True,
                      filler=_TermFiller(group, layout, penalized=True))


def _canonicalize_linear(group, layout, cone, kind):
    rows, cols = _term_structure(group)
    _check_cols(group.name, cols, layout.n)
    kr = group.K * group.r
    main = ConeRows(cone, kr, rows=rows, cols=cols, vals=np.zeros(rows.size), b=np.zeros(kr))
    return GroupCanon(group.name, kind, (main,), filler=_TermFiller(group, layout, False))


def canonicalize_linear_equality(group, layout, slack_start=0):
    """Hard affine equality (a convex constraint of (17), kept intact).

    Identity: ``const + J z = 0``. With the fixed normalization ``eta = 1/max|rs J D|`` per row
    (the max over the row's kept entries)::

        eta rs J D zhat + s = -eta rs (const + J c),   s in {0}^(Kr)

    with ``J = sum_t J_t * P_t`` (identity blocks declared with an identity pattern cost one
    entry per row, not w).
    """
    return _canonicalize_linear(group, layout, ZERO, 'linear_eq')


def canonicalize_linear_inequality(group, layout, slack_start=0):
    """Hard affine inequality (convex constraint of (17), e.g. parts of (17d)).

    Identity: ``const + J z <= 0``::

        eta rs J D zhat + s = -eta rs (const + J c),   s in R+^(Kr)

    with ``J = sum_t J_t * P_t`` and ``eta`` as for :func:`canonicalize_linear_equality`.
    """
    return _canonicalize_linear(group, layout, NONNEG, 'linear_ineq')


def canonicalize_second_order_cone(group, layout, slack_start=0):
    """Friction cones ``||z_t||_2 <= mu z_n`` (the cone in set U of (17d)).

    Identity, per cone k with the uniform factor ``sigma_k = 1/max(mu_k D_n, max D_t)``::

        s_k = sigma_k [mu_k z_n; z_t] in Q^(d+1)
        <=>  -sigma_k [mu_k D_n e_n; D_t E_t] zhat + s_k = sigma_k [mu_k c_n; c_t]
    """
    K, d = group.cols_t.shape
    _check_cols(group.name, group.cols_t, layout.n)
    _check_cols(group.name, group.cols_n, layout.n)
    D, c = np.asarray(layout.scale), np.asarray(layout.offset)
    mu = group.mu
    dn, dt = D[group.cols_n], D[group.cols_t]                               # (K,), (K, d)
    big = np.maximum(mu * dn, dt.max(axis=1) if d else 0.0)
    sigma = np.where(big > 0.0, 1.0 / np.where(big > 0.0, big, 1.0), 1.0)  # uniform per cone
    base = (np.arange(K, dtype=np.int64) * (d + 1))[:, None]
    rows = np.concatenate([base, base + 1 + np.arange(d)[None, :]], axis=1).ravel()
    cols = np.concatenate([group.cols_n[:, None], group.cols_t], axis=1).ravel()
    vals = (-sigma[:, None] * np.concatenate([(mu * dn)[:, None], dt], axis=1)).ravel()
    b = (sigma[:, None] * np.concatenate([(mu * c[group.cols_n])[:, None], c[group.cols_t]],
                                         axis=1)).ravel()
    part = ConeRows(SOC, K * (d + 1), rows=rows, cols=cols, vals=vals, b=b,
                    soc_dims=(d + 1,) * K)
    return GroupCanon(group.name, 'soc', (part,))


def canonicalize_bounds(group, layout, slack_start=0):
    """Hard box ``lo <= z <= hi`` on single variables (already unit rows in scaled variables).

    Identity, for each finite side (no row for an infinite one)::

        -zhat_i + s = -(lo_i - c_i)/D_i,   zhat_i + s = (hi_i - c_i)/D_i,   s in R+
    """
    cols = group.cols
    _check_cols(group.name, cols, layout.n)
    D, c = np.asarray(layout.scale)[cols], np.asarray(layout.offset)[cols]
    has_lo, has_hi = np.isfinite(group.lo), np.isfinite(group.hi)
    n_lo, n_hi = int(has_lo.sum()), int(has_hi.sum())
    m = n_lo + n_hi
    part = ConeRows(NONNEG, m, rows=np.arange(m, dtype=np.int64),
                    cols=np.concatenate([cols[has_lo], cols[has_hi]]),
                    vals=np.concatenate([-np.ones(n_lo), np.ones(n_hi)]),
                    b=np.concatenate([-(group.lo[has_lo] - c[has_lo]) / D[has_lo],
                                      (group.hi[has_hi] - c[has_hi]) / D[has_hi]]))
    bad = np.nonzero(group.lo > group.hi)[0]
    message = ''
    if bad.size:
        shown = ', '.join(f'z[{cols[i]}]: lo={group.lo[i]:g} > hi={group.hi[i]:g}'
                          for i in bad[:5])
        message = (f'bounds {group.name!r} are contradictory at {bad.size} variable(s) '
                   f'({shown}{", ..." if bad.size > 5 else ""})')
    return GroupCanon(group.name, 'bounds', (part,), message=message)


CANONICALIZERS = {
    LinearizedEquality: canonicalize_linearized_equality,
    LinearizedInequality: canonicalize_linearized_inequality,
    LinearEquality: canonicalize_linear_equality,
    LinearInequality: canonicalize_linear_inequality,
    SecondOrderCone: canonicalize_second_order_cone,
    Bounds: canonicalize_bounds,
}


def canonicalize(group, layout, slack_start):
    """Dispatch ``group`` to its kind's canonicalizer; returns a :class:`GroupCanon`."""
    fn = CANONICALIZERS.get(type(group))
    if fn is None:
        raise TypeError(f'unknown constraint group type {type(group).__name__}')
    return fn(group, layout, slack_start)
