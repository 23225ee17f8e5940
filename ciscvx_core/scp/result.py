"""Named results of the SCP loop: one record per iteration and the final result."""
from dataclasses import dataclass, field

import numpy as np

from ..outcome import Outcome


@dataclass(frozen=True)
class IterationRecord:
    """One SCP iteration j -> j+1 (passed to the ``callback`` of :func:`scp.solve`).

    Attributes:
        iteration: j + 1, the index of the iterate this subproblem produced (1-based).
        delta: delta_j, the tightness the subproblem was linearized at.
        J_px, J_ep: J^px_{j+1}, J^ep_{j+1} (NaN when the subproblem failed).
        cost: user objective at z_{j+1}; objective: the subproblem's objective value.
        subproblem_status: the :class:`SubproblemStatus` value (str).
        phase_ms: {'linearize', 'canonicalize', 'solve', 'other'} wall times of this iteration.
        elapsed_s: wall time since :func:`scp.init`.
        delta_next: delta_{j+1} from Algorithm 1 (NaN when the subproblem failed).
        rule: 'bisect', 'hold' or 'shrink' ('' when failed); M: Algorithm 1's reference index.
        sub_iterations: Clarabel iterations; inaccurate: Clarabel AlmostSolved.
        linearize_timings: the problem's own timings dict from ``Linearization.timings``.
        violation: l1 violation of the nonlinear rows at z_j, the point this subproblem was
            linearized at (the sum of :meth:`ConvexSubproblem.violations`, J_ep's units).
            J_ep measures the linearized rows at z_{j+1}; a violation that stays well above
            J_ep from one iteration to the next means the linearization does not predict the
            rows at the step it takes (e.g. a foot at the kink of a Huber ramp).
        worst_row: where the largest single row violation sits, ``'group[k=.., i=..]'``.
        w_px: the proximal weight of this subproblem (``ScpSettings.w_px`` unless the
            ratio test of ``prox_growth`` moved it; NaN when not recorded).
        backoff: the stall back-off (``homotopy_backoff``) raised delta_next above Algorithm
            1's ``rule``.
        w_ep: the exact-penalty weight of this subproblem (``ScpSettings.w_ep`` unless
            ``penalty_stall`` raised it; NaN when not recorded).
        retry: > 0 when this subproblem was solved again, with a larger proximal weight,
            after that many steps in a row were rejected (``nonfinite_retries``); 0 otherwise.
    """

    iteration: int
    delta: float
    J_px: float
    J_ep: float
    cost: float
    subproblem_status: str
    phase_ms: dict
    elapsed_s: float
    delta_next: float = float('nan')
    rule: str = ''
    M: int = 0
    objective: float = float('nan')
    sub_iterations: int = 0
    inaccurate: bool = False
    linearize_timings: dict = field(default_factory=dict)
    violation: float = float('nan')
    worst_row: str = ''
    w_px: float = float('nan')
    backoff: bool = False
    w_ep: float = float('nan')
    retry: int = 0


@dataclass(frozen=True)
class ScpResult:
    """Outcome of :func:`scp.solve` (or :func:`scp.result` of a state).

    Attributes:
        status: an :class:`~ciscvx_core.outcome.Outcome` (one of ``SCP_OUTCOMES``);
            message: readable reason.
        iterations: subproblems solved.
        z: (n,) physical iterate returned: the last one when converged, else the best one
            (see ``ScpState`` for the rule); z0 when no subproblem succeeded.
        history: list of :class:`IterationRecord`.
        delta: delta_j at the end (the current tightness).
        J_px, J_ep, cost: of the returned iterate (NaN for z0).
        solve_time_s: wall time since init; phase_ms: totals over iterations of phase_ms.
        best_iteration: the iteration index of ``z`` (0 = z0).
        early_stop: '' when the run ended by its own criteria (or failed); else the reason an
            extra termination criterion gave (``scp.run``'s ``stop_when``): then ``status`` is
            CONVERGED, ``z`` is the last iterate, and line 2's criteria need not hold.
    """

    status: Outcome
    message: str
    iterations: int
    z: np.ndarray
    history: list
    delta: float
    J_px: float
    J_ep: float
    cost: float
    solve_time_s: float
    phase_ms: dict
    best_iteration: int = 0
    early_stop: str = ''

    @property
    def converged(self) -> bool:
        return self.status == Outcome.CONVERGED
