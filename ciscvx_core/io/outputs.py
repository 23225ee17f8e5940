"""``solution.npz`` and ``summary.json`` of a solve (field names are a contract)."""
import dataclasses
import json
import os

import numpy as np

from ..dynamics.terrain import terrain_to_dict


def solution_arrays(result):
    """The arrays of ``solution.npz`` for a ``SolveResult`` (see README for each field)."""
    model, tr = result.model, result.trajectory
    arrays = dict(
        robot=np.array(model.name), mjcf_path=np.array(model.mjcf_path),
        joint_names=np.array(model.joint_names), actuator_names=np.array(model.actuator_names),
        t_nodes=tr['t_nodes'], t=tr['t'], qpos=tr['qpos'], qvel=tr['qvel'], qacc=tr['qacc'],
        ctrl=tr['ctrl'], tau=tr['tau'],
        contact_body=np.array([model.link_names[i] for i in model.contact_link]),
        contact_local=np.asarray(model.contact_local, dtype=float),
        contact_force=tr['contact_force'], contact_impulse=tr['contact_impulse'], sd=tr['sd'],
        terrain=np.array(json.dumps(terrain_to_dict(result.task.terrain))), xmax=tr['xmax'])
    for extra in ('contact_point', 'contact_vt', 'gamma', 'friction_margin', 'link_segments',
                  'com'):
        arrays[extra] = tr[extra]
    arrays.update(contact_mode=result.contact_modes, impact=result.impacts,
                  link_names=np.array(model.link_names),
                  contact_names=np.array(model.contact_names))
    return arrays


def summary_dict(result):
    """The content of ``summary.json``."""
    return dict(status=result.status, message=result.message, valid=result.valid,
                robot=result.model.name, iterations=result.iterations,
                solve_time_s=result.solve_time_s, compile_time_s=result.compile_time_s,
                phase_ms=result.phase_ms, delta=result.delta, J_px=result.J_px,
                J_ep=result.J_ep, cost=result.cost, torque_cost=result.torque_cost,
                final_time_s=result.final_time_s,
                contact_modes=result.contact_modes.tolist(),
                impacts=result.impacts.astype(int).tolist(),
                verification=result.verification.as_dict(),
                refinement=(None if result.refinement is None
                            else dataclasses.asdict(result.refinement)),
                settings=result.settings.as_dict())


def write_outputs(result, out_dir, figures=True):
    """Write ``summary.json``, ``solution.npz`` and (optionally) the HTML figures; returns
    the paths written."""
    os.makedirs(out_dir, exist_ok=True)
    paths = [os.path.join(out_dir, 'summary.json'), os.path.join(out_dir, 'solution.npz')]
    with open(paths[0], 'w') as f:
        json.dump(summary_dict(result), f, indent=2)
    arrays = solution_arrays(result)
    np.savez(paths[1], **arrays)
    if figures:
        from ..plots import write_figures
        history = [dict(iteration=r.iteration, delta=r.delta, J_px=r.J_px, J_ep=r.J_ep,
                        cost=r.cost) for r in result.history]
        paths += write_figures(out_dir, arrays, history)
    return paths
