"""The plan of one solve, as one typed value: what every consumer reads.

``pipeline.solve`` builds a :class:`Plan` once from the SCP iterate (``Plan`` ← ``fine_trajectory``
of the solution). The npz writer (``io.outputs``), the ROS message converter
(``ciscvx_ros.convert``), the figures and the MuJoCo replay (``control``) read this dataclass,
each in one function; the message converter also reads it back from a ``Plan`` message.

Shapes: ``M`` points of the fine time grid (every RK substep; a node with an impact appears twice,
pre- then post-impact), ``N`` nodes, ``nq``/``nv`` MuJoCo qpos/qvel sizes (1-dof joints, so
``nq == nv == len(joint_names)``), ``nu`` actuators, ``nc`` contacts, ``L`` links.
Fields marked *derived* are computed by our dynamics during the solve; a plan read back from a
``Plan`` message (which does not carry them) has them as ``None``, and so has every array the
message leaves empty (a hand-made message may carry only the joint trajectory). ``effort`` is the
other way round: the message carries it, ``solution.npz`` does not.
"""
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from .dynamics.terrain import Terrain


@dataclass(frozen=True, eq=False)
class Plan:
    """A trajectory on the fine grid plus the robot and terrain it is for.

    Attributes:
        robot: robot name (``robots.ROBOT_NAMES``); mjcf_path: its MJCF file.
        terrain: the terrain the plan was solved on.
        joint_names (nq,): MJCF joints in qpos order; actuator_names (nu,); contact_names (nc,).
        t_nodes (N,): node times, s. t (M,): fine grid times, s, non-decreasing.
        qpos (M, nq), qvel (M, nv): MuJoCo coordinates.
        ctrl (M, nu): MuJoCo actuator controls; tau (M, nu): joint torques, N m (ctrl · gear);
            from a message, ``tau`` is None (the message has no gear) and ``ctrl`` is None when
            the message has none (the replay then takes ``effort`` through the MJCF's gear).
        contact_force (M, nc, 2): (tangential, normal) in the contact frame, N.
        contact_impulse (N, nc, 2): (tangential, normal) impulses at the nodes, N s.
        sd (M, nc): signed distance of each contact to the terrain, m.
        xmax (M, 3 L): maximal coordinates (x, z, θ) per link.
        contact_mode (N−1, nc): 0 none, 1 stick, 2 slip per interval.
        impact (N, nc) bool: an impulse acts at that node and contact.
        qacc (M, nv), contact_point (M, nc, 2), contact_vt (M, nc), gamma (M, nc),
        friction_margin (M, nc), link_segments (M, L, 2, 2), com (M, 2): derived.
        link_names (L,), contact_body (nc,), contact_local (nc, 3): derived (from the model).
        effort (M, nq): joint efforts in joint order, N m or N: each actuated joint its
            actuator's torque, 0 on unactuated joints (the ``JointTrajectory`` efforts of the
            message); None for a plan read from ``solution.npz``.
    """

    robot: str
    mjcf_path: str
    terrain: Terrain
    joint_names: tuple
    actuator_names: tuple
    contact_names: tuple
    t_nodes: np.ndarray
    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    tau: np.ndarray
    contact_force: np.ndarray
    contact_impulse: np.ndarray
    sd: np.ndarray
    xmax: np.ndarray
    contact_mode: np.ndarray
    impact: np.ndarray
    qacc: Optional[np.ndarray] = None
    contact_point: Optional[np.ndarray] = None
    contact_vt: Optional[np.ndarray] = None
    gamma: Optional[np.ndarray] = None
    friction_margin: Optional[np.ndarray] = None
    link_segments: Optional[np.ndarray] = None
    com: Optional[np.ndarray] = None
    link_names: Optional[tuple] = None
    contact_body: Optional[tuple] = None
    contact_local: Optional[np.ndarray] = None
    effort: Optional[np.ndarray] = None

    #: Arrays on the fine grid (first axis M) and at the nodes (first axis N; N − 1 for
    #: ``contact_mode``): what :meth:`check` compares.
    FINE_FIELDS = ('qpos', 'qvel', 'ctrl', 'tau', 'contact_force', 'sd', 'xmax', 'qacc',
                   'contact_point', 'contact_vt', 'gamma', 'friction_margin', 'link_segments',
                   'com', 'effort')
    NODE_FIELDS = ('contact_impulse', 'impact')

    @property
    def duration(self):
        """Length of the plan, s."""
        return float(self.t[-1] - self.t[0])

    def replace(self, **changes):
        return replace(self, **changes)

    def check(self):
        """``self`` when the first axes agree (M for the fine-grid arrays, N for the node arrays,
        N − 1 for ``contact_mode``) and ``t`` does not decrease; else ValueError naming the
        field. Fields that are None are skipped."""
        if self.t is None or np.ndim(self.t) != 1 or len(self.t) == 0:
            raise ValueError('plan lacks the fine time grid t')
        if np.any(np.diff(self.t) < 0):
            raise ValueError('plan times t decrease')
        M = len(self.t)
        for name in self.FINE_FIELDS:
            value = getattr(self, name)
            if value is not None and np.shape(value)[:1] != (M,):
                raise ValueError(f'{name} has {np.shape(value)[:1]} rows but t has {M}')
        if self.t_nodes is None:
            if any(getattr(self, n) is not None for n in self.NODE_FIELDS + ('contact_mode',)):
                raise ValueError('plan has node arrays but no t_nodes')
            return self
        N = len(self.t_nodes)
        for name, rows in [(n, N) for n in self.NODE_FIELDS] + [('contact_mode', N - 1)]:
            value = getattr(self, name)
            if value is not None and np.shape(value)[:1] != (rows,):
                raise ValueError(f'{name} has {np.shape(value)[:1]} rows, expected {rows}')
        return self

    def at(self, times):
        """``(qpos, qvel, ctrl, tau)`` at ``times`` (scalar or (T,)), relative to ``t[0]``.

        Linear inside each segment of the fine grid and never across a repeated time: at an
        impact (pre-, then post-impact sample) the post-impact value holds from that time on
        (right-continuous). Before the start and past the end the end values hold. A field that
        is None (``ctrl``/``tau`` of a plan read from a message) comes back as None.
        """
        t = np.asarray(times, dtype=float) + self.t[0]
        tt = self.t
        j = np.clip(np.searchsorted(tt, t, side='right') - 1, 0, tt.size - 1)
        j1 = np.minimum(j + 1, tt.size - 1)
        h = tt[j1] - tt[j]
        a = np.where(h > 0, np.clip((t - tt[j]) / np.where(h > 0, h, 1.0), 0.0, 1.0), 0.0)
        a = a[..., None]
        return tuple(None if x is None else (1.0 - a) * x[j] + a * x[j1]
                     for x in (self.qpos, self.qvel, self.ctrl, self.tau))
