"""A reference motion to initialize the SCP from (warm start), instead of Sec. VI's interpolation.

Any motion of the robot in MuJoCo coordinates serves: a MuJoCo rollout of another controller, an
earlier plan, motion capture retargeted to the model. It only seeds the iterate; the SCP still
decides the contact sequence, the timing and the torques, and the plan is judged by the same
convergence test and continuous-time verification as one from the naive guess.
"""
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class ReferenceMotion:
    """A motion sampled at increasing times.

    Attributes:
        t: (K,) s, strictly increasing; the plan's time 0 is ``t[0]``.
        qpos: (K, nq_mj) MuJoCo positions; qvel: (K, nv_mj) MuJoCo velocities.
        tau: (K, na) joint torques in N m (actuator order), or None (zero torques).
        contact: (K, nc) bool, contact point on the ground (the model's contact order), or None
            (all in flight: the initial contact forces are then zero).
    """

    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    tau: np.ndarray = None
    contact: np.ndarray = None

    def validate(self, model):
        """Raise ValueError with a readable message when a shape or value is wrong."""
        t = np.asarray(self.t, dtype=float)
        K = t.shape[0] if t.ndim == 1 else -1
        if K < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ValueError('reference motion: t must be a finite, strictly increasing (K,) '
                             'array with K >= 2')
        want = dict(qpos=(K, model.nq_mj), qvel=(K, model.nv_mj), tau=(K, model.n_act),
                    contact=(K, model.n_contacts))
        for name, shape in want.items():
            a = getattr(self, name)
            if a is None and name in ('tau', 'contact'):
                continue
            a = np.asarray(a, dtype=float)
            if a.shape != shape:
                raise ValueError(f'reference motion: {name} has shape {a.shape}, expected '
                                 f'{shape} for {model.name}')
            if not np.all(np.isfinite(a)):
                raise ValueError(f'reference motion: {name} has non-finite values')
        return self

    def sample(self, times):
        """Linear interpolation at ``times`` (M,) (clamped to the ends); returns a dict of
        ``qpos`` (M, nq_mj), ``qvel`` (M, nv_mj), ``tau`` (M, na) or None and ``contact``
        (M, nc) bool (nearest earlier sample) or None."""
        t = np.asarray(self.t, dtype=float)
        times = np.clip(np.asarray(times, dtype=float) + t[0], t[0], t[-1])

        def interp(a):
            a = np.asarray(a, dtype=float)
            return np.stack([np.interp(times, t, a[:, i]) for i in range(a.shape[1])], axis=-1)

        out = dict(qpos=interp(self.qpos), qvel=interp(self.qvel),
                   tau=None if self.tau is None else interp(self.tau), contact=None)
        if self.contact is not None:
            idx = np.clip(np.searchsorted(t, times, side='right') - 1, 0, len(t) - 1)
            out['contact'] = np.asarray(self.contact, dtype=bool)[idx]
        return out
