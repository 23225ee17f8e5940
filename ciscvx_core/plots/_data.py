"""NumPy-only helpers that read a :class:`~ciscvx_core.plan.Plan` for plotting.

Nothing here imports plotly, so these helpers are cheap and testable on their own.
"""
from collections.abc import Mapping

import numpy as np

#: Contact-mode codes of ``contact_mode`` (N-1, nc).
MODE_NONE, MODE_STICK, MODE_SLIP = 0, 1, 2

#: History keys plotted on the convergence figure (``cost`` gets its own linear axis).
HISTORY_KEYS = ('delta', 'J_px', 'J_ep', 'cost')


def check_plan(plan):
    """``plan`` (a :class:`~ciscvx_core.plan.Plan`) when it has what the figures draw (``t``,
    ``t_nodes``, ``qpos``, ``contact_force``, ``xmax``) with consistent first axes
    (``Plan.check``); else ValueError naming the field."""
    from ..plan import Plan
    if not isinstance(plan, Plan):
        raise TypeError('the figures read a ciscvx_core.plan.Plan, got %s' % type(plan).__name__)
    plan.check()
    for key in ('t_nodes', 't', 'qpos', 'contact_force', 'xmax'):
        if getattr(plan, key) is None:
            raise ValueError('plan lacks the array %r' % key)
    return plan


def terrain_spec(plan):
    """(kind, amplitude, wavelength) of the plan's terrain (flat when it has none)."""
    terrain = plan.terrain
    if terrain is None:
        return 'flat', 0.0, 1.0
    return str(terrain.kind), float(terrain.amplitude), float(terrain.wavelength)


def terrain_height(plan, x):
    """Terrain height z(x) (z = A sin(2 pi x / wavelength) for ``sinusoid``, else 0)."""
    kind, amplitude, wavelength = terrain_spec(plan)
    x = np.asarray(x, dtype=float)
    if kind == 'sinusoid':
        return amplitude * np.sin(2.0 * np.pi * x / wavelength)
    if kind == 'flat':
        return np.zeros_like(x)
    raise ValueError('unknown terrain kind %r' % kind)


def _tolerance(t):
    span = float(np.nanmax(t) - np.nanmin(t)) if t.size else 0.0
    return 1e-9 * max(1.0, span)


def node_fine_indices(t, t_nodes, post_impact=True):
    """Index into the fine grid ``t`` of each node time.

    ``t`` is non-decreasing and repeats a node time at an impact (pre then post); with
    ``post_impact`` the last matching index is returned, else the first. A node time that is not
    on the grid (beyond a 1e-9 relative tolerance) maps to the nearest fine sample.
    """
    t = np.asarray(t, dtype=float)
    t_nodes = np.asarray(t_nodes, dtype=float)
    if t.size == 0:
        raise ValueError('empty fine time grid')
    tol = _tolerance(t)
    if post_impact:
        idx = np.searchsorted(t, t_nodes + tol, side='right') - 1
    else:
        idx = np.searchsorted(t, t_nodes - tol, side='left')
    idx = np.clip(idx, 0, t.size - 1)
    off = np.abs(t[idx] - t_nodes) > tol
    if np.any(off):
        idx[off] = np.abs(t[None, :] - t_nodes[off, None]).argmin(axis=1)
    return idx.astype(int)


def intermediate_indices(t, t_nodes, per_interval):
    """Fine-grid indices of ``per_interval`` evenly spaced poses strictly inside each node
    interval (between the post-impact index of node k and the pre-impact index of node k+1)."""
    if per_interval <= 0 or len(t_nodes) < 2:
        return np.zeros(0, dtype=int)
    post = node_fine_indices(t, t_nodes, post_impact=True)
    pre = node_fine_indices(t, t_nodes, post_impact=False)
    out = []
    for k in range(len(t_nodes) - 1):
        lo, hi = post[k], pre[k + 1]
        inner = np.arange(lo + 1, hi)
        if inner.size == 0:
            continue
        if inner.size <= per_interval:
            out.extend(inner.tolist())
            continue
        pick = np.linspace(-1.0, inner.size, per_interval + 2)[1:-1]
        out.extend(inner[np.unique(np.clip(np.round(pick), 0, inner.size - 1).astype(int))])
    return np.asarray(out, dtype=int)


def contact_intervals(plan, contact):
    """List of (t0, t1, mode) for the node intervals with sustained contact (mode > 0)."""
    modes = plan.contact_mode
    if modes is None:
        return []
    t_nodes = np.asarray(plan.t_nodes, dtype=float)
    modes = np.asarray(modes)
    return [(float(t_nodes[k]), float(t_nodes[k + 1]), int(modes[k, contact]))
            for k in range(modes.shape[0]) if modes[k, contact] > MODE_NONE]


def contact_labels(plan):
    """A readable label per contact, e.g. ``'c0 (shin_left)'``."""
    nc = np.asarray(plan.contact_force).shape[1]
    bodies = [str(b) for b in (plan.contact_body or ())]
    return ['c%d (%s)' % (i, bodies[i]) if i < len(bodies) else 'c%d' % i for i in range(nc)]


def history_columns(history):
    """``(iterations, {key: float array})`` from a list of dicts (or records with attributes).

    A key missing from every entry is left out; a missing entry of a present key is NaN.
    """
    history = list(history or [])

    def get(rec, key):
        if isinstance(rec, Mapping):
            return rec.get(key)
        return getattr(rec, key, None)

    its = [get(r, 'iteration') for r in history]
    if any(i is None for i in its):
        its = list(range(1, len(history) + 1))
    cols = {}
    for key in HISTORY_KEYS:
        vals = [get(r, key) for r in history]
        if all(v is None for v in vals):
            continue
        cols[key] = np.array([np.nan if v is None else float(v) for v in vals], dtype=float)
    return np.asarray(its, dtype=float), cols


#: labels of the phases of ``summary.json``'s history (``scp.profile``), as drawn
PHASE_LABELS = {'descent': 'δ descent', 'tail': 'δ<sub>min</sub> tail',
                'refine': 'mode-fixed refinement'}


def phase_starts(history):
    """``[(iteration, phase)]`` where each phase of ``history`` begins (records or dicts with a
    ``phase``, as ``summary.json``'s history has); ``[]`` when no entry names its phase."""
    history = list(history or [])

    def get(rec, key):
        return rec.get(key) if isinstance(rec, Mapping) else getattr(rec, key, None)

    labels = [get(r, 'phase') for r in history]
    if not any(labels):
        return []
    its, _ = history_columns(history)
    return [(float(its[k]), lab) for k, lab in enumerate(labels)
            if lab and (k == 0 or lab != labels[k - 1])]


def log_floor(columns):
    """A positive floor for log axes: 1e-2 x the smallest positive finite value (1e-12 if none)."""
    vals = np.concatenate([np.ravel(c) for c in columns]) if columns else np.zeros(0)
    pos = vals[np.isfinite(vals) & (vals > 0)]
    return float(pos.min() * 1e-2) if pos.size else 1e-12
