"""``solution.npz`` and ``summary.json`` of a solve (field names are a contract, see README).

:func:`write_npz` and :func:`read_npz` convert between a :class:`~ciscvx_core.plan.Plan` and
``solution.npz``; :func:`summary_dict` is ``summary.json`` of a ``pipeline.SolveResult``;
:func:`write_outputs` writes both and the figures.
"""
import dataclasses
import json
import os

import numpy as np

from ..dynamics.terrain import terrain_from_dict, terrain_to_dict
from ..plan import Plan

#: The keys of ``solution.npz``, in the order they are written: the name strings, then the
#: :class:`Plan` arrays of the same names (``terrain`` as JSON). ``Plan.effort`` is not written.
NPZ_STRINGS = ('robot', 'mjcf_path')
NPZ_NAMES = ('joint_names', 'actuator_names', 'contact_body', 'link_names', 'contact_names')
NPZ_KEYS = ('robot', 'mjcf_path', 'joint_names', 'actuator_names', 't_nodes', 't', 'qpos',
            'qvel', 'qacc', 'ctrl', 'tau', 'contact_body', 'contact_local', 'contact_force',
            'contact_impulse', 'sd', 'terrain', 'xmax', 'contact_point', 'contact_vt', 'gamma',
            'friction_margin', 'link_segments', 'com', 'contact_mode', 'impact', 'link_names',
            'contact_names')


def npz_arrays(plan):
    """``{key: array}`` of ``solution.npz`` for ``plan`` (:data:`NPZ_KEYS`; None fields left
    out): strings as 0-d and names as 1-d numpy str arrays, the terrain as a JSON string."""
    arrays = {}
    for key in NPZ_KEYS:
        if key == 'terrain':
            if plan.terrain is not None:
                arrays[key] = np.array(json.dumps(terrain_to_dict(plan.terrain)))
            continue
        value = getattr(plan, key)
        if value is None:
            continue
        arrays[key] = np.array(list(value) if key in NPZ_NAMES else value)
    return arrays


def write_npz(plan, path):
    """Write ``plan`` as ``solution.npz`` at ``path`` (see :func:`npz_arrays`)."""
    np.savez(path, **npz_arrays(plan))


def _str(value):
    """A Python str of a 0-d (or 1-element) numpy string array, bytes or str."""
    if isinstance(value, np.ndarray):
        if value.size != 1:
            raise ValueError(f'expected a scalar string, got an array of shape {value.shape}')
        value = value.reshape(()).item()
    return value.decode('utf-8') if isinstance(value, bytes) else str(value)


def read_npz(path):
    """The :class:`Plan` of a ``solution.npz`` (this version's or an earlier one with the keys
    of the README). A key the file lacks is None in the plan (``effort`` always is); raises
    ValueError when the arrays' first axes disagree (``Plan.check``)."""
    with np.load(os.fspath(path), allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    fields = {f.name: None for f in dataclasses.fields(Plan)}
    for key, value in arrays.items():
        if key not in fields:
            continue
        if key in NPZ_STRINGS:
            fields[key] = _str(value)
        elif key in NPZ_NAMES:
            fields[key] = tuple(_str(v) for v in np.asarray(value).reshape(-1))
        elif key == 'terrain':
            text = _str(value).strip()
            fields[key] = terrain_from_dict(json.loads(text)) if text else None
        else:
            fields[key] = value
    if fields['impact'] is not None:
        fields['impact'] = np.asarray(fields['impact'], dtype=bool)
    return Plan(**fields).check()


def history_rows(result):
    """``summary.json``'s ``history`` of a ``pipeline.SolveResult``: one dict per SCP iteration
    with its phase (``scp.profile.history_rows``)."""
    from ..scp.profile import history_rows as rows
    return rows(result.history, result.settings.delta_min)


def summary_dict(result):
    """The content of ``summary.json`` of a ``pipeline.SolveResult``; ``profile`` (iterations
    and seconds per phase, Algorithm 1's updates) and ``history`` (one record per iteration)
    come from ``scp.profile``; ``warm_start`` names the plan it started from (``naive``: none)."""
    return dict(status=str(result.status), message=result.message, valid=result.valid,
                robot=result.model.name, iterations=result.iterations,
                solve_time_s=result.solve_time_s, compile_time_s=result.compile_time_s,
                phase_ms=result.phase_ms, delta=result.delta, J_px=result.J_px,
                J_ep=result.J_ep, cost=result.cost, torque_cost=result.torque_cost,
                final_time_s=result.final_time_s,
                contact_modes=np.asarray(result.plan.contact_mode).tolist(),
                impacts=np.asarray(result.plan.impact).astype(int).tolist(),
                verification=result.verification.as_dict(),
                refinement=(None if result.refinement is None
                            else {k: v for k, v in dataclasses.asdict(result.refinement).items()
                                  if k != 'abandoned'}),
                settings=result.settings.as_dict(),
                warm_start=str(getattr(result, 'warm_start', 'naive')),
                profile=None if result.profile is None else result.profile.as_dict(),
                history=history_rows(result))


def write_outputs(result, out_dir, figures=True):
    """Write ``summary.json``, ``solution.npz`` and (optionally) the HTML figures of a
    ``pipeline.SolveResult``; returns the paths written."""
    os.makedirs(out_dir, exist_ok=True)
    paths = [os.path.join(out_dir, 'summary.json'), os.path.join(out_dir, 'solution.npz')]
    summary = summary_dict(result)
    with open(paths[0], 'w') as f:
        json.dump(summary, f, indent=2)
    write_npz(result.plan, paths[1])
    if figures:
        from ..plots import write_figures
        paths += write_figures(out_dir, result.plan, summary['history'])
    return paths
