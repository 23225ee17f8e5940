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

Branch codes are those of ``nodes.psi``: 0 keeps FB^δ, 1 fixes the first argument, 2 the
second.
"""
from dataclasses import dataclass

import numpy as np

from .augmented import CC_GAMMA, CC_LAMBDA, CC_PHI, CC_RHO, CC_SD, N_CC


@dataclass(frozen=True, eq=False)
class ModeFix:
    """Fixed modes of one solution.

    Attributes:
        branch: ``(N−1, 3 nc)`` branch code per pair (``nodes.psi`` row order).
        contact: ``(N−1, nc)`` bool, held in contact (the stance mask).
        slide: ``(N−1, nc)`` bool, in contact and sliding on the cone edge.
    """

    branch: np.ndarray
    contact: np.ndarray
    slide: np.ndarray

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


def mode_fix(problem, sol, min_load=0.0):
    """The :class:`ModeFix` of ``sol`` (node blocks of a converged iterate); an interval whose
    average φⁿ is below ``min_load`` (normalized) is read as flight."""
    d = interval_averages(problem, sol)
    contact = ((d[..., CC_PHI] > np.maximum(d[..., CC_LAMBDA], d[..., CC_SD]))
               & (d[..., CC_PHI] > min_load))
    slide = contact & (d[..., CC_GAMMA] > d[..., CC_RHO])
    first, second = 1, 2
    b_sd = np.where(contact, second, first)                 # (φⁿ, sd)
    b_lam = np.where(contact, 0, first)                     # (φⁿ, |λ|~): stance rows hold λ
    b_rho = np.where(slide, second, first)                  # (γ, ρ)
    b_rho = np.where(contact, b_rho, np.where(d[..., CC_GAMMA] <= d[..., CC_RHO], first, second))
    branch = np.stack([b_sd, b_lam, b_rho], axis=-1).reshape(problem.N - 1, -1)
    return ModeFix(branch=branch.astype(float), contact=contact, slide=slide)
