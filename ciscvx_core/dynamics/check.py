"""``check-dynamics``: the JAX maximal-coordinate dynamics against MuJoCo.

For random states (qpos uniform within the joint ranges, random root pose, Gaussian qvel) and
random torques within their bounds, with MuJoCo's contacts and joint limits disabled:

(a) our v_dot, mapped to qacc, against ``mj_forward``'s qacc (relative error, norm-wise);
(b) a free-flight simulation (default 1 s) with our RK4 (:func:`rk4_foh`) against MuJoCo's RK4
    integrator, both at the same small step (default 1e-4 s), compared at 10 checkpoints;
(c) contact point positions and velocities against MuJoCo's kinematics of the same body points
    (``xpos``/``xmat`` and ``mj_jac``).

The command ``python -m ciscvx_core check-dynamics --robot NAME [--json FILE]`` is
:func:`add_arguments` / :func:`run` (see :mod:`ciscvx_core.cli`); ``--json`` writes
:meth:`CheckReport.as_dict`.
"""
import json
import os
import sys
from dataclasses import asdict, dataclass

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from . import kinematics
from .integrator import rk4_foh
from .mujoco_map import from_mujoco, qacc_to_mujoco, to_mujoco
from .multibody import accelerations, join_control, make_rhs
from .terrain import Terrain

QACC_BOUND = 1e-6
TRAJ_BOUND = 1e-3
KIN_BOUND = 1e-9
# the bound of each figure of a CheckReport (a figure passes when it is below its bound)
BOUNDS = dict(qacc_rel_err=QACC_BOUND, traj_qpos_err=TRAJ_BOUND, traj_qvel_rel_err=TRAJ_BOUND,
              contact_pos_err=KIN_BOUND, contact_vel_err=KIN_BOUND)


def mujoco_model(model, *, free_flight=True):
    """A fresh ``mujoco.MjModel`` of the robot; ``free_flight`` disables contacts and limits."""
    m = mujoco.MjModel.from_xml_path(model.mjcf_path)
    if free_flight:
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    return m


def sample_states(model, rng, n, *, qvel_scale=1.0):
    """Random ``(qpos (n, nq_mj), qvel (n, nv_mj), ctrl (n, n_act))``: hinge angles uniform in
    their ranges (or [-pi, pi] when unlimited), root x in [-1, 1], root z around the standing
    height, root pitch in [-pi, pi], qvel ~ N(0, qvel_scale^2), ctrl uniform in ctrlrange."""
    qpos = np.tile(model.default_qpos, (n, 1))
    rx, rz, ry = model.root_qposadr
    qpos[:, rx] = rng.uniform(-1.0, 1.0, n)
    qpos[:, rz] += rng.uniform(0.0, 1.0, n)
    qpos[:, ry] = rng.uniform(-np.pi, np.pi, n)
    for k in range(model.n_joints):
        lo, hi = model.joint_range[k] if model.joint_limited[k] else (-np.pi, np.pi)
        qpos[:, model.joint_qposadr[k]] = rng.uniform(lo, hi, n)
    qvel = qvel_scale * rng.standard_normal((n, model.nv_mj))
    cr = np.where(np.isfinite(model.ctrlrange), model.ctrlrange, 1.0)
    ctrl = rng.uniform(cr[:, 0], cr[:, 1], (n, model.n_act))
    return qpos, qvel, ctrl


def _control(model, ctrl):
    nc = model.n_contacts
    return join_control(model, jnp.asarray(model.actuator_gear) * ctrl, jnp.zeros((nc, 2)),
                        jnp.zeros(nc))


def ours_qacc(model, qpos, qvel, ctrl, terrain=Terrain()):
    """Our qacc (nv_mj,) for one MuJoCo state and control, contacts off (phi = 0)."""
    q, v = from_mujoco(model, qpos, qvel)
    vdot = accelerations(model, terrain, q, v, _control(model, ctrl))
    return qacc_to_mujoco(model, q, v, vdot)


def qacc_errors(model, qpos, qvel, ctrl):
    """Relative qacc errors (n,): ``|ours - mujoco|_2 / max(|mujoco|_2, 1)`` per sample."""
    m = mujoco_model(model)
    d = mujoco.MjData(m)
    ours = np.asarray(jax.jit(jax.vmap(lambda a, b, c: ours_qacc(model, a, b, c)))(
        qpos, qvel, ctrl))
    err = np.zeros(len(qpos))
    for i in range(len(qpos)):
        d.qpos[:], d.qvel[:], d.ctrl[:] = qpos[i], qvel[i], ctrl[i]
        mujoco.mj_forward(m, d)
        err[i] = np.linalg.norm(ours[i] - d.qacc) / max(np.linalg.norm(d.qacc), 1.0)
    return err


def free_flight_errors(model, qpos, qvel, ctrl, *, duration=1.0, dt=1e-4, checkpoints=10):
    """Free-flight trajectory errors of our RK4 against MuJoCo's RK4 at the same step.

    Returns ``(qpos_err (n,), qvel_err (n,))``: the largest absolute qpos difference and the
    largest qvel difference relative to ``max(|qvel|_inf, 1)`` over the checkpoints.
    """
    steps = int(round(duration / dt / checkpoints))
    s = steps * dt
    rhs = make_rhs(model, Terrain())

    @jax.jit
    @jax.vmap
    def ours(qp, qv, c):
        u = _control(model, c)
        q, v = from_mujoco(model, qp, qv)

        def chunk(x, _):
            x1 = rk4_foh(rhs, x, u, u, s, steps)
            return x1, x1
        _, xs = jax.lax.scan(chunk, jnp.concatenate([q, v]), None, length=checkpoints)
        return jax.vmap(lambda x: jnp.concatenate(
            to_mujoco(model, x[:model.nq], x[model.nq:])))(xs)

    traj = np.asarray(ours(qpos, qvel, ctrl))    # (n, checkpoints, nq_mj + nv_mj)
    m = mujoco_model(model)
    m.opt.timestep = dt
    m.opt.integrator = int(mujoco.mjtIntegrator.mjINT_RK4)
    d = mujoco.MjData(m)
    nqm = model.nq_mj
    ep = np.zeros(len(qpos))
    ev = np.zeros(len(qpos))
    for i in range(len(qpos)):
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:], d.ctrl[:] = qpos[i], qvel[i], ctrl[i]
        for k in range(checkpoints):
            mujoco.mj_step(m, d, nstep=steps)
            ep[i] = max(ep[i], np.abs(traj[i, k, :nqm] - d.qpos).max())
            ev[i] = max(ev[i], np.abs(traj[i, k, nqm:] - d.qvel).max()
                        / max(np.abs(d.qvel).max(), 1.0))
    return ep, ev


def contact_kinematics_errors(model, qpos, qvel):
    """Largest contact point position and velocity differences against MuJoCo, (n,) each."""
    m = mujoco_model(model)
    d = mujoco.MjData(m)

    @jax.jit
    @jax.vmap
    def ours(qp, qv):
        q, v = from_mujoco(model, qp, qv)
        return kinematics.contact_points(model, q), kinematics.contact_velocities(model, q, v)

    P, V = (np.asarray(a) for a in ours(qpos, qvel))
    jacp = np.zeros((3, m.nv))
    ep = np.zeros(len(qpos))
    ev = np.zeros(len(qpos))
    for i in range(len(qpos)):
        d.qpos[:], d.qvel[:] = qpos[i], qvel[i]
        mujoco.mj_forward(m, d)
        for c, (lk, pl) in enumerate(zip(model.contact_link, model.contact_local)):
            b = int(model.link_body_ids[lk])
            pw = d.xpos[b] + d.xmat[b].reshape(3, 3) @ pl
            mujoco.mj_jac(m, d, jacp, None, pw, b)
            vw = jacp @ d.qvel
            ep[i] = max(ep[i], np.abs(P[i, c] - pw[[0, 2]]).max())
            ev[i] = max(ev[i], np.abs(V[i, c] - vw[[0, 2]]).max())
    return ep, ev


@dataclass
class CheckReport:
    robot: str
    samples: int
    trajectories: int
    qacc_rel_err: float
    traj_qpos_err: float
    traj_qvel_rel_err: float
    contact_pos_err: float
    contact_vel_err: float

    @property
    def ok(self):
        return all(getattr(self, k) < b for k, b in BOUNDS.items())

    def as_dict(self):
        """JSON-ready figures: the fields, ``bounds`` (figure name -> bound), ``passed``
        (figure name -> below its bound) and ``ok`` (all passed)."""
        return dict(asdict(self), bounds=dict(BOUNDS),
                    passed={k: bool(getattr(self, k) < b) for k, b in BOUNDS.items()},
                    ok=bool(self.ok))

    def lines(self):
        def row(label, val, bound):
            return '  %-34s %.3e  (bound %.0e)  %s' % (label, val, bound,
                                                       'ok' if val < bound else 'FAIL')
        return ['check-dynamics %s: %d states, %d free-flight trajectories'
                % (self.robot, self.samples, self.trajectories),
                row('max relative qacc error', self.qacc_rel_err, QACC_BOUND),
                row('max free-flight qpos error', self.traj_qpos_err, TRAJ_BOUND),
                row('max free-flight qvel error (rel.)', self.traj_qvel_rel_err, TRAJ_BOUND),
                row('max contact point error [m]', self.contact_pos_err, KIN_BOUND),
                row('max contact velocity error [m/s]', self.contact_vel_err, KIN_BOUND),
                '  result: %s' % ('PASS' if self.ok else 'FAIL')]


def check_dynamics(model, *, samples=100, trajectories=4, seed=0, duration=1.0, dt=1e-4):
    """Run checks (a)-(c) and return a :class:`CheckReport`."""
    rng = np.random.default_rng(seed)
    qpos, qvel, ctrl = sample_states(model, rng, samples)
    eq = qacc_errors(model, qpos, qvel, ctrl)
    k = min(trajectories, samples)
    tp, tv = free_flight_errors(model, qpos[:k], qvel[:k], ctrl[:k], duration=duration, dt=dt)
    cp, cv = contact_kinematics_errors(model, qpos, qvel)
    return CheckReport(robot=model.name, samples=samples, trajectories=k,
                       qacc_rel_err=float(eq.max()), traj_qpos_err=float(tp.max()),
                       traj_qvel_rel_err=float(tv.max()), contact_pos_err=float(cp.max()),
                       contact_vel_err=float(cv.max()))


# ---- the ``check-dynamics`` command

def add_arguments(p):
    """Options of ``python -m ciscvx_core check-dynamics``."""
    from ..robots import ROBOT_NAMES
    p.add_argument('--robot', required=True,
                   help='robot name (%s) or MJCF path' % ', '.join(ROBOT_NAMES))
    p.add_argument('--samples', type=int, default=100, help='random states (default 100)')
    p.add_argument('--trajectories', type=int, default=4,
                   help='free-flight simulations of --duration s (default 4)')
    p.add_argument('--duration', type=float, default=1.0, help='free-flight time [s]')
    p.add_argument('--dt', type=float, default=1e-4, help='RK4 step of both simulators [s]')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--json', default=None, metavar='FILE',
                   help='also write the report\'s figures, bounds and result to FILE')


def run(args):
    """Run the check for ``args.robot``, print the report; exit code 0 = pass, 1 = fail,
    2 = unknown robot."""
    from ..robots import load_robot
    try:
        model = load_robot(args.robot)
    except ValueError as e:
        print('check-dynamics: %s' % e, file=sys.stderr)
        return 2
    rep = check_dynamics(model, samples=args.samples, trajectories=args.trajectories,
                         seed=args.seed, duration=args.duration, dt=args.dt)
    print('\n'.join(rep.lines()))
    if args.json:
        out = dict(rep.as_dict(), duration_s=args.duration, dt_s=args.dt, seed=args.seed)
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, 'w') as f:
            json.dump(out, f, indent=1)
        print('wrote %s' % args.json)
    return 0 if rep.ok else 1
