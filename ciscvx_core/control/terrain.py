"""The plan's terrain in MuJoCo: the MJCF's floor replaced by the plan's surface. ROS-free.

A flat plan is replayed on the MJCF as it is (its floor plane is z = 0). For a sinusoid
``z = a sin(2π x / λ)`` (``dynamics.terrain.Terrain``) :func:`replay_model` edits the MJCF with
``mujoco.MjSpec``: the floor plane goes, a height field named ``terrain`` comes, sampled every
``resolution`` m in x over the plan's x range plus ``margin`` on each side (its elevations
``(sin + 1) / 2`` scaled by ``2a`` and lowered by ``a``; MuJoCo's height field is linear between
samples, so its height is within ``a (π resolution / λ)² / 2`` of the sinusoid). The floor's
contact parameters (friction, solref, solimp) carry over. :func:`check_terrain` tells whether a
model carries the plan's terrain, by casting rays down at points of the plan's x range.
"""
import math

import mujoco
import numpy as np

TERRAIN_GEOM = 'terrain'


def _floor(spec):
    """The world's plane geoms of ``spec``."""
    return [g for g in spec.worldbody.geoms if g.type == mujoco.mjtGeom.mjGEOM_PLANE]


def sinusoid_hfield(spec, terrain, x_lo, x_hi, resolution=0.005, half_width=0.5):
    """Add the height field of ``terrain`` (a sinusoid) over ``[x_lo, x_hi]`` to ``spec`` and a
    geom ``terrain`` on it; removes the floor plane(s). Returns ``spec``."""
    floors = _floor(spec)
    template = floors[0] if floors else None
    a, lam = abs(float(terrain.amplitude)), float(terrain.wavelength)
    ncol = int(math.ceil((x_hi - x_lo) / resolution)) + 1
    xs = np.linspace(x_lo, x_hi, ncol)
    z = float(terrain.amplitude) * np.sin(2.0 * math.pi * xs / lam)
    span = max(2.0 * a, 1e-6)
    elev = np.clip((z + a) / span, 0.0, 1.0)
    nrow = 3
    hf = spec.add_hfield()
    hf.name = TERRAIN_GEOM
    hf.nrow, hf.ncol = nrow, ncol
    hf.size = [0.5 * (x_hi - x_lo), half_width, span, 0.1]
    hf.userdata = np.tile(elev, nrow).tolist()
    geom = spec.worldbody.add_geom()
    geom.name = TERRAIN_GEOM
    geom.type = mujoco.mjtGeom.mjGEOM_HFIELD
    geom.hfieldname = TERRAIN_GEOM
    geom.pos = [0.5 * (x_lo + x_hi), 0.0, -a]
    if template is not None:
        for attr in ('contype', 'conaffinity', 'condim', 'friction', 'solref', 'solimp',
                     'rgba', 'priority', 'margin', 'gap'):
            setattr(geom, attr, getattr(template, attr))
    for g in floors:
        spec.delete(g)
    return spec


def plan_x_range(plan, margin=2.0):
    """``(lo, hi)`` of the plan's root x (qpos column 0) widened by ``margin`` m."""
    x = np.asarray(plan.qpos, dtype=float)[:, 0]
    return float(np.min(x)) - margin, float(np.max(x)) + margin


def replay_model(mjcf_path, terrain=None, x_range=(-3.0, 3.0), resolution=0.005):
    """The ``MjModel`` to replay a plan on ``terrain`` (None or flat: the MJCF unchanged; a
    sinusoid: :func:`sinusoid_hfield` over ``x_range``)."""
    if terrain is None or terrain.kind == 'flat':
        return mujoco.MjModel.from_xml_path(mjcf_path)
    if terrain.kind != 'sinusoid':
        raise ValueError(f'no MuJoCo terrain for kind {terrain.kind!r}')
    spec = mujoco.MjSpec.from_file(mjcf_path)
    sinusoid_hfield(spec, terrain, x_range[0], x_range[1], resolution)
    return spec.compile()


def model_for_plan(plan, mjcf_path=None, margin=2.0):
    """:func:`replay_model` of ``plan`` (its MJCF, or ``mjcf_path``; its terrain, over its x
    range plus ``margin``)."""
    return replay_model(mjcf_path or plan.mjcf_path, plan.terrain, plan_x_range(plan, margin))


def surface_height(model, x, y=0.0, top=10.0):
    """Height of the world body's geoms below ``(x, y, top)`` (rays cast down, passing through
    the robot's geoms at the model's reference pose), or None."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    geomid = np.array([-1], dtype=np.int32)
    z = top
    for _ in range(32):
        dist = mujoco.mj_ray(model, data, np.array([x, y, z], dtype=float),
                             np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid)
        if dist < 0:
            return None
        if model.geom_bodyid[geomid[0]] == 0:
            return z - dist
        z = z - dist - 1e-6
    return None


def check_terrain(model, terrain, x_range, tol=2e-3, samples=7):
    """None when ``model``'s ground matches ``terrain`` (flat or sinusoid) at ``samples``
    points of ``x_range`` within ``tol`` m, else a sentence saying where it does not."""
    from ..dynamics.terrain import height
    kind = 'flat' if terrain is None else terrain.kind
    # points off any simple fraction of the range, so that a sinusoid is not probed at its zeros
    fractions = (np.arange(samples) + 0.5 + 0.1 * np.sqrt(2.0)) / (samples + 1.0)
    for x in x_range[0] + fractions * (x_range[1] - x_range[0]):
        want = 0.0 if kind == 'flat' else float(height(terrain, x))
        got = surface_height(model, float(x))
        if got is None or abs(got - want) > tol:
            return (f'the MuJoCo model\'s ground is at {got} m at x = {x:.3f} m, the plan\'s '
                    f'{kind} terrain at {want:.4f} m (build the model with '
                    'control.terrain.model_for_plan)')
    return None
