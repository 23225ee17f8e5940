"""One-step derivatives of MuJoCo's own dynamics, careful at contact onset. ROS-free.

The state of a replayed robot is ``x = (qpos, qvel)`` (``n = 2 nv``; the replayed MJCFs have
1-dof joints and no actuator activations, so MuJoCo's tangent space is the coordinates
themselves) and one MuJoCo step is ``x' = f(x, u)``. :func:`transition` gives
``A = ∂f/∂x`` (n, n) and ``B = ∂f/∂u`` (n, nu) from ``mujoco.mjd_transitionFD``.

Contact onset. MuJoCo's soft contact force jumps when a contact becomes active: at distance 0
the reference acceleration of the constraint still has its damping term ``-b v``. A finite
difference whose step crosses that switch gives a derivative of size ``jump / eps``: huge and
wrong on both sides of the switch. Plans sit exactly there (a planned contact keeps its foot at
distance 0, a planned flight a few millimetres above), so :func:`transition` takes a one-sided
difference forwards and one backwards (``mjd_transitionFD`` with ``+eps`` and ``-eps``) and keeps,
per column, their mean where the two agree (the central difference) and the one of smaller norm
where they do not: the derivative of the side the state is on, not the jump between them.
"""
import mujoco
import numpy as np


def transition(model, data, eps=1e-6, agree=0.1, out=None):
    """``(A (n, n), B (n, nu))`` of one step of ``model`` from ``data``'s state and ``ctrl``.

    ``data`` holds the state (qpos, qvel, ctrl, time, and the constraint solver's warm start):
    ``mjd_transitionFD`` steps copies of it and leaves it as it was. Columns whose forward and
    backward differences differ by more than ``agree`` times the larger norm (plus 1e-9) are
    taken from the smaller one (see the module docstring); ``out``: optional preallocated
    ``(A+, B+, A-, B-)`` work arrays.
    """
    n, nu = 2 * model.nv + model.na, model.nu
    if out is None:
        out = (np.zeros((n, n)), np.zeros((n, nu)), np.zeros((n, n)), np.zeros((n, nu)))
    af, bf, ab, bb = out
    mujoco.mjd_transitionFD(model, data, eps, False, af, bf, None, None)
    mujoco.mjd_transitionFD(model, data, -eps, False, ab, bb, None, None)
    return one_sided(af, ab, agree), one_sided(bf, bb, agree)


def near_contact_onset(data, band=2e-3):
    """Whether ``data`` (after ``mj_forward`` or ``mj_step``, which detect contacts at the
    state the step starts from) has a contact within ``band`` m of switching on or off: its
    distance in ``(-band, band)``. Contacts are reported before they switch on only within the
    geoms' ``gap`` (the project's foot spheres have 2 mm)."""
    n = data.ncon
    return bool(n) and bool(np.min(np.abs(data.contact.dist[:n])) < band)


def trajectory_transitions(model, data, xs, us, warms, t0, eps, work, near=None, agree=0.1):
    """``(A (T, n, n), B (T, n, nu))`` of one step from each state ``xs[k]`` (T+1 or T, n) under
    ``us[k]`` (T, nu), with the solver warm starts ``warms[k]`` (T, nv), at times
    ``t0 + k dt``: :func:`transition` along a trajectory. ``near`` (T,) bool: the steps near a
    contact onset (:func:`near_contact_onset`); only those get the backward difference and the
    per-column choice, the others the forward difference (None: all of them).
    ``work``: ``(AF, BF, AB, BB)`` arrays of shapes (T, n, n), (T, n, nu), (T, n, n),
    (T, n, nu), overwritten."""
    af, bf, ab, bb = work
    dt = float(model.opt.timestep)
    T = len(us)
    near = np.ones(T, dtype=bool) if near is None else np.asarray(near, dtype=bool)
    for k in range(T):
        set_state(model, data, xs[k], us[k], t0 + k * dt, warms[k])
        mujoco.mjd_transitionFD(model, data, eps, False, af[k], bf[k], None, None)
        if near[k]:
            mujoco.mjd_transitionFD(model, data, -eps, False, ab[k], bb[k], None, None)
    A, B = af[:T].copy(), bf[:T].copy()
    idx = np.flatnonzero(near)
    if idx.size:
        A[idx] = one_sided(af[idx], ab[idx], agree)
        B[idx] = one_sided(bf[idx], bb[idx], agree)
    return A, B


def one_sided(fwd, bwd, agree=0.1):
    """Per column of ``fwd`` and ``bwd`` (…, n, k): their mean (the central difference) where
    they agree within ``agree`` times the larger norm (plus 1e-9), else the one of smaller
    norm."""
    nf = np.linalg.norm(fwd, axis=-2)
    nb = np.linalg.norm(bwd, axis=-2)
    differ = np.linalg.norm(fwd - bwd, axis=-2) > agree * np.maximum(nf, nb) + 1e-9
    mean = 0.5 * (fwd + bwd)
    side = np.where((nf <= nb)[..., None, :], fwd, bwd)
    return np.where(differ[..., None, :], side, mean)


def state_of(data):
    """``x = (qpos, qvel)`` (2 nv,) of ``data`` (a copy)."""
    return np.concatenate([data.qpos, data.qvel])


def set_state(model, data, x, ctrl=None, time=None, warmstart=None):
    """Write ``x = (qpos, qvel)`` (and the controls, time, solver warm start) into ``data``."""
    nq = model.nq
    data.qpos[:] = x[:nq]
    data.qvel[:] = x[nq:nq + model.nv]
    if ctrl is not None:
        data.ctrl[:] = ctrl
    if time is not None:
        data.time = time
    if warmstart is not None:
        data.qacc_warmstart[:] = warmstart
