"""NumPy-only helpers that read a solution dict (the arrays of ``solution.npz``) for plotting.

Nothing here imports plotly, so these helpers are cheap and testable on their own.
"""
import json
from collections.abc import Mapping

import numpy as np

#: Contact-mode codes of ``contact_mode`` (N-1, nc).
MODE_NONE, MODE_STICK, MODE_SLIP = 0, 1, 2

#: History keys plotted on the convergence figure (``cost`` gets its own linear axis).
HISTORY_KEYS = ('delta', 'J_px', 'J_ep', 'cost')


def as_str(value, default=''):
    """A Python str from a str, bytes or 0-d / 1-element numpy array (``np.savez`` of a str)."""
    if value is None:
        return default
    if isinstance(value, np.ndarray):
        if value.size != 1:
            raise ValueError('expected a scalar string, got an array of shape %s' % (value.shape,))
        value = value.reshape(()).item()
    if isinstance(value, bytes):
        value = value.decode('utf-8')
    return str(value)


def as_str_list(value):
    """A list of str from a 1-d array of names (or a list / None)."""
    if value is None:
        return []
    return [as_str(v) if isinstance(v, (bytes, np.ndarray)) else str(v)
            for v in np.asarray(value).reshape(-1).tolist()]


def normalize_solution(solution):
    """A plain dict of numpy arrays from a dict or an ``np.load`` result; checks the core shapes.

    Raises ValueError on missing required arrays or inconsistent first dimensions.
    """
    if not isinstance(solution, Mapping):
        raise TypeError('solution must be a mapping of arrays, got %s' % type(solution).__name__)
    sol = {k: np.asarray(solution[k]) for k in solution.keys()}
    for key in ('t_nodes', 't', 'qpos', 'contact_force', 'xmax'):
        if key not in sol:
            raise ValueError('solution lacks the array %r' % key)
    M = sol['t'].shape[0]
    for key in ('qpos', 'qvel', 'qacc', 'ctrl', 'tau', 'contact_force', 'sd', 'xmax',
                'contact_point', 'contact_vt', 'gamma', 'friction_margin', 'link_segments',
                'com'):
        if key in sol and sol[key].shape[0] != M:
            raise ValueError('%s has %d rows but t has %d' % (key, sol[key].shape[0], M))
    N = sol['t_nodes'].shape[0]
    for key, rows in (('contact_impulse', N), ('impact', N), ('contact_mode', N - 1)):
        if key in sol and sol[key].shape[0] != rows:
            raise ValueError('%s has %d rows, expected %d' % (key, sol[key].shape[0], rows))
    return sol


def terrain_spec(solution):
    """(kind, amplitude, wavelength) from the ``terrain`` JSON string (flat when absent)."""
    raw = solution.get('terrain')
    spec = {} if raw is None else raw
    if not isinstance(spec, Mapping):
        text = as_str(raw).strip()
        spec = json.loads(text) if text else {}
    kind = str(spec.get('kind', 'flat'))
    return kind, float(spec.get('amplitude', 0.0)), float(spec.get('wavelength', 1.0))


def terrain_height(solution, x):
    """Terrain height z(x) (z = A sin(2 pi x / wavelength) for ``sinusoid``, else 0)."""
    kind, amplitude, wavelength = terrain_spec(solution)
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


def contact_intervals(solution, contact):
    """List of (t0, t1, mode) for the node intervals with sustained contact (mode > 0)."""
    modes = solution.get('contact_mode')
    if modes is None:
        return []
    t_nodes = np.asarray(solution['t_nodes'], dtype=float)
    modes = np.asarray(modes)
    return [(float(t_nodes[k]), float(t_nodes[k + 1]), int(modes[k, contact]))
            for k in range(modes.shape[0]) if modes[k, contact] > MODE_NONE]


def contact_labels(solution):
    """A readable label per contact, e.g. ``'c0 (shin_left)'``."""
    nc = np.asarray(solution['contact_force']).shape[1]
    bodies = as_str_list(solution.get('contact_body'))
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


def log_floor(columns):
    """A positive floor for log axes: 1e-2 x the smallest positive finite value (1e-12 if none)."""
    vals = np.concatenate([np.ravel(c) for c in columns]) if columns else np.zeros(0)
    pos = vals[np.isfinite(vals) & (vals > 0)]
    return float(pos.min() * 1e-2) if pos.size else 1e-12
