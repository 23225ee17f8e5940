"""Mode fixing after Algorithm 1: which side of each complementarity pair must vanish.

Algorithm 1 ends at δ_min, where each relaxed pair (16) still allows ``a b ≤ δ/2``: a loaded
foot may creep or lift (measured on the monopod: |λ| up to ~1.5 % of V̄ inside stance
intervals with the (φⁿ, |λ|~) pair on its bound, and lifts of ~1.6 mm under load right before
a node). The contact sequence it found is what matters; :func:`mode_fix` reads it from
the interval integrals, and the refinement (``pipeline.solve``) re-solves (17) with every pair
fixed on that side, so the conditions hold with δ = 0 up to the path tolerance ε of (13):

* contact i on interval k when the average of φⁿ exceeds both the average of |λ|~ and that of
  sd (the other sides of pairs (ii) and (i): holding contact is then the smaller change) and a
  minimum load (``refine_min_load``; a lighter, grazing contact is read as flight); then
  ∫sd ≤ ε (pair i), and |λ| ≤ ε_λ and sd ≤ ε_sd at every RK point (``nodes.stance_rows``: max
  dissipation (4a) pointwise; the integral pair's smooth |λ|~ is flat at λ = 0, so its
  linearization would not hold λ there); otherwise ∫φⁿ ≤ ε (pairs i, ii);
* pair (iii) on the smaller of ∫γ and ∫ρ: sticking (∫γ ≤ ε) or sliding on the cone (∫ρ ≤ ε).

The verification measures each pair of (8) on an interval as (max a)·(max b) over it, so a
stance interval that carries a peak load φⁿ_max (over m g) and sits on the bounds ε_λ, ε_sd
gives φⁿ_max·ε: with ε = 3e-3 a peak of 3.4 m g already reaches tol_complementarity = 0.01.
With ``refine_pair_share`` c > 0, :func:`mode_fix` tightens both bounds on such an interval to
c·tol/φⁿ_max (the FOH load's peak is the larger of its two node values), through the stance
row's multiplier ``hold`` ≥ 1 (``m λ ≤ ε`` is ``λ ≤ ε/m``): the products then stay below
c·tol, with 1 − c left for the load's change during the refinement and for λ between the RK
points that carry the rows.

Branch codes are those of ``nodes.psi``: 0 keeps FB^δ, 1 fixes the first argument, 2 the
second.

A :class:`ModeFix` is the refinement's variant of problem (17): ``CitoProblem(..., modes=fix)``
holds it, and its arrays enter the one compiled linearization as traced arguments (a new fix
does not recompile).
"""
from dataclasses import dataclass

import numpy as np

from .augmented import CC_GAMMA, CC_LAMBDA, CC_PHI, CC_RHO, CC_SD, N_CC
from .nodes import PSI_LAMBDA, PSI_RHO, PSI_ROWS, PSI_SD, psi_rows

KEEP, FIRST, SECOND = 0, 1, 2       # branch codes of ``nodes.psi``


def _frozen(a, dtype):
    a = np.array(a, dtype=dtype)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ModeFix:
    """Fixed modes of one solution (read-only arrays).

    Attributes:
        branch: ``(N−1, 3 nc)`` float branch code per pair (``nodes.psi`` row order:
            ``nodes.psi_rows``), one of ``KEEP``, ``FIRST``, ``SECOND``.
        contact: ``(N−1, nc)`` bool, held in contact (the stance mask).
        slide: ``(N−1, nc)`` bool, in contact and sliding on the cone edge.
        hold: ``(N−1, nc)`` float ≥ 1, the stance rows' multiplier: a held contact's bounds
            are ε_λ/hold and ε_sd/hold (None: all ones, the bounds as set).

    Raises:
        ValueError: shapes that disagree, a code other than 0, 1, 2, or a hold below 1.
    """

    branch: np.ndarray
    contact: np.ndarray
    slide: np.ndarray
    hold: np.ndarray = None

    def __post_init__(self):
        branch = _frozen(self.branch, float)
        contact, slide = _frozen(self.contact, bool), _frozen(self.slide, bool)
        if contact.ndim != 2 or slide.shape != contact.shape:
            raise ValueError(f'contact {contact.shape} and slide {slide.shape} must be one '
                             f'(N−1, nc) shape')
        hold = _frozen(np.ones(contact.shape) if self.hold is None else self.hold, float)
        if hold.shape != contact.shape or not np.all(np.isfinite(hold)) or np.any(hold < 1.0):
            raise ValueError(f'hold must be an (N−1, nc) = {contact.shape} array of finite '
                             f'values >= 1, got shape {hold.shape}')
        object.__setattr__(self, 'hold', hold)
        if branch.shape != (contact.shape[0], PSI_ROWS * contact.shape[1]):
            raise ValueError(f'branch has shape {branch.shape}, expected '
                             f'{(contact.shape[0], PSI_ROWS * contact.shape[1])}')
        if not np.all(np.isin(branch, (KEEP, FIRST, SECOND))):
            raise ValueError('branch codes must be 0 (keep), 1 (first) or 2 (second)')
        object.__setattr__(self, 'branch', branch)
        object.__setattr__(self, 'contact', contact)
        object.__setattr__(self, 'slide', slide)

    @classmethod
    def free(cls, intervals, nc):
        """No mode fixed: every pair keeps FB^δ and no stance row is active (Algorithm 1's
        problem (17); with the stance rows, the refinement's structure before a fix)."""
        off = np.zeros((int(intervals), int(nc)), bool)
        return cls(branch=np.zeros((off.shape[0], PSI_ROWS * off.shape[1])), contact=off,
                   slide=off)

    @property
    def stance_mask(self):
        """``(N−1, nc)`` float, ``hold`` where a contact is held, else 0
        (``nodes.stance_rows``' mask)."""
        return self.contact * self.hold

    def kernel_arrays(self):
        """The traced arguments of the linearization kernel: ``{'branch': (N−1, 3 nc),
        'stance_mask': (N−1, nc)}``, float."""
        return {'branch': self.branch, 'stance_mask': self.stance_mask}

    def describe(self):
        """One string per contact: ``F`` flight, ``S`` stick, ``L`` slide, per interval."""
        code = np.where(self.contact, np.where(self.slide, 'L', 'S'), 'F')
        return [''.join(code[:, i]) for i in range(code.shape[1])]


def interval_averages(problem, sol):
    """Interval averages of the cross-complementarity integrands, ``(N−1, nc, 5)``
    (the arguments of ``nodes.psi`` with ``complementarity_average``)."""
    aug = problem.aug
    d = sol['Xm'][1:, aug.cc] - sol['Xp'][:-1, aug.cc]
    if problem.settings.complementarity_average:
        d = d * (problem.scales.t_nominal / np.asarray(sol['S']))[:, None]
    return d.reshape(problem.N - 1, -1, N_CC)


def peak_loads(problem, sol):
    """``(N−1, nc)`` largest normal force over m g on each interval: the FOH control's larger
    node value (``sol['U']`` is ``(N−1, 2, nu)``), 0 for a pulling one."""
    na, nc = problem.model.n_act, problem.model.n_contacts
    U = np.asarray(sol['U'])
    phi = U[:, :, na:na + 2 * nc].reshape(U.shape[0], 2, nc, 2)    # [φᵗ, φⁿ] per contact
    return np.maximum(phi[..., 1].max(axis=1), 0.0) / problem.scales.force


def stance_hold(problem, sol, contact, pair_share):
    """``(N−1, nc)`` multipliers ≥ 1 of the stance rows that keep φⁿ_max·ε below
    ``pair_share`` · tol_complementarity on the held intervals (module docstring); all ones
    when ``pair_share`` is 0."""
    hold = np.ones(contact.shape)
    if pair_share <= 0.0:
        return hold
    s = problem.settings
    eps = max(float(s.refine_slip), float(s.refine_lift))
    need = peak_loads(problem, sol) * eps / (float(pair_share) * float(s.tol_complementarity))
    return np.where(contact, np.maximum(hold, need), hold)


def mode_fix(problem, sol, min_load=0.0, pair_share=0.0):
    """The :class:`ModeFix` of ``sol`` (node blocks of a converged iterate); an interval whose
    average φⁿ is below ``min_load`` (normalized) is read as flight; ``pair_share`` > 0
    tightens the stance bounds of heavily loaded intervals (:func:`stance_hold`)."""
    d = interval_averages(problem, sol)
    contact = ((d[..., CC_PHI] > np.maximum(d[..., CC_LAMBDA], d[..., CC_SD]))
               & (d[..., CC_PHI] > min_load))
    slide = contact & (d[..., CC_GAMMA] > d[..., CC_RHO])
    branch = np.zeros((problem.N - 1, PSI_ROWS * contact.shape[1]))
    rows = {kind: psi_rows(kind, contact.shape[1]) for kind in (PSI_SD, PSI_LAMBDA, PSI_RHO)}
    branch[:, rows[PSI_SD]] = np.where(contact, SECOND, FIRST)          # (φⁿ, sd)
    branch[:, rows[PSI_LAMBDA]] = np.where(contact, KEEP, FIRST)        # stance rows hold λ
    branch[:, rows[PSI_RHO]] = np.where(                                # (γ, ρ)
        contact, np.where(slide, SECOND, FIRST),
        np.where(d[..., CC_GAMMA] <= d[..., CC_RHO], FIRST, SECOND))
    return ModeFix(branch=branch, contact=contact, slide=slide,
                   hold=stance_hold(problem, sol, contact, pair_share))
