"""Algorithm 1 (delta-homotopy with backtracking), as pure functions on the J/delta history.

Algorithm 1 of the paper, verbatim::

    j = 0, J^px_0 = 0, J^ep_0 = 0
    while J^px_j > eps_px or J^ep_j > eps_ep or delta_j > delta_min:
        z_{j+1}, J^px_{j+1}, J^ep_{j+1} = solve_subproblem(z_j, delta_j)
        M = max(j - N_stall, 1)
        if J^px_{j+1} > J^px_M or J^ep_{j+1} > J^ep_M:   delta_{j+1} = exp(log(delta_j delta_M)/2)
        elif J^px_{j+1} > J^px_j or J^ep_{j+1} > J^ep_j: delta_{j+1} = delta_j
        else:                                             delta_{j+1} = alpha delta_j
        j += 1

Reading of the indexing (reproduced exactly here):

* History arrays are indexed by j: ``J_px[0] = J_ep[0] = 0`` (line 1, not a subproblem result),
  ``delta[0] = delta0``; ``J_*[j]`` (j >= 1) come from the j-th subproblem, solved at
  ``delta[j-1]``. The loop condition at j = 0 therefore reduces to ``delta0 > delta_min``.
* M is 1-based-clamped: ``M = max(j - N_stall, 1)``, so J_0 = 0 is never a reference for the
  bisection test (it would always fire).
* j = 0: M = 1 = j + 1, i.e. the reference J_M is the new value itself, so the bisection test
  ``J_1 > J_1`` is false; the hold test compares with J_0 = 0, so the first update holds
  (``delta_1 = delta_0``) unless both J_1 are exactly 0 (then it shrinks). delta_M is never
  needed in this case (it would be delta_1, not yet known).
* 1 <= j <= N_stall + 1: M = 1, the reference is the first subproblem's (J_1, delta_1 = delta_0).
  At j = 1, M = j, so the bisection between delta_1 and delta_M = delta_1 returns delta_1.
* j > N_stall + 1: M = j - N_stall, a sliding window N_stall iterations back.
* Comparisons are strict. With the defaults of :func:`next_delta` (no floors, no clamp) this is
  the pseudo-code exactly: delta falls below delta_min only through the shrink rule, and the loop
  ends when ``J_px_j <= eps_px and J_ep_j <= eps_ep and delta_j <= delta_min``.

Two numerical readings, both settings (``ScpSettings.homotopy_floor_px``,
``homotopy_floor_ep``, ``clamp_delta``):

* **Numerical-zero floor.** "J has not decreased" is read on values clipped from below at a floor:
  ``max(J, floor)``. Once J_ep sits at the interior-point noise of the subproblem (1e-10..1e-9 in
  row-scaled units, far below eps_ep), its strict comparisons are coin flips and the bisection
  fires on noise; clipped at a floor (default 1e-2 eps_ep) two such values compare equal, so the
  rule falls through to the shrink (neither term increased). Floors of 0 reproduce the exact rule.
* **Clamp.** With ``clamp_delta`` the shrink gives ``max(alpha delta_j, delta_min)``, so delta
  never goes below delta_min (the bisection, a geometric mean of two values >= delta_min, cannot
  either); once at delta_min the loop ends by line 2's own criteria on J_px and J_ep. Without it,
  delta keeps shrinking while J_px > eps_px, into a range where the fixed-delta SCP no longer
  converges (measured on the monopod: below ~2e-4).
"""
import math
from dataclasses import dataclass

BISECT, HOLD, SHRINK, FIXED = 'bisect', 'hold', 'shrink', 'fixed'


@dataclass(frozen=True)
class DeltaUpdate:
    """One application of lines 4-11.

    Attributes:
        delta: delta_{j+1}; rule: BISECT, HOLD or SHRINK; M: the reference index used; j: the
        iteration index the update was made at.
    """

    delta: float
    rule: str
    M: int
    j: int


def should_continue(J_px_j: float, J_ep_j: float, delta_j: float, eps_px: float,
                    eps_ep: float, delta_min: float) -> bool:
    """Line 2: ``J_px_j > eps_px or J_ep_j > eps_ep or delta_j > delta_min``."""
    return J_px_j > eps_px or J_ep_j > eps_ep or delta_j > delta_min


def next_delta(J_px, J_ep, delta, J_px_new: float, J_ep_new: float, n_stall: int,
               alpha: float, floor_px: float = 0.0, floor_ep: float = 0.0,
               delta_min: float = None) -> DeltaUpdate:
    """Lines 4-11 at iteration ``j = len(delta) - 1``.

    Args:
        J_px, J_ep: sequences indexed 0..j (``J_px[0] = J_ep[0] = 0``).
        delta: sequence indexed 0..j (``delta[0] = delta0``).
        J_px_new, J_ep_new: J^px_{j+1}, J^ep_{j+1} of the subproblem just solved at delta[j].
        n_stall, alpha: N_stall and the shrink factor.
        floor_px, floor_ep: numerical-zero floors; the comparisons use ``max(J, floor)``
            (0: the exact rule).
        delta_min: when given, the shrink is clamped: ``max(alpha delta_j, delta_min)``.

    Returns:
        :class:`DeltaUpdate` with delta_{j+1}.
    """
    j = len(delta) - 1
    if len(J_px) != j + 1 or len(J_ep) != j + 1 or j < 0:
        raise ValueError('J_px, J_ep and delta must all hold indices 0..j')
    px = [max(float(v), floor_px) for v in list(J_px) + [J_px_new]]   # index j+1: the new value
    ep = [max(float(v), floor_ep) for v in list(J_ep) + [J_ep_new]]
    M = max(j - n_stall, 1)
    if px[j + 1] > px[M] or ep[j + 1] > ep[M]:
        if M > j:  # unreachable: M = j + 1 only at j = 0, where J_{j+1} > J_M is false
            raise RuntimeError(f'bisection at j={j} would need delta_{M}, not yet known')
        return DeltaUpdate(math.exp(0.5 * math.log(delta[j] * delta[M])), BISECT, M, j)
    if px[j + 1] > px[j] or ep[j + 1] > ep[j]:
        return DeltaUpdate(delta[j], HOLD, M, j)
    shrunk = alpha * delta[j]
    if delta_min is not None:
        shrunk = max(shrunk, delta_min)
    return DeltaUpdate(shrunk, SHRINK, M, j)


@dataclass(frozen=True)
class HomotopyHistory:
    """The J/delta history of Algorithm 1, indexed by j (immutable; ``advance`` returns new).

    Attributes:
        J_px, J_ep: tuples, index 0 is Algorithm 1's initial 0; delta: tuple, delta[0] = delta0.
        rules: tuple of the rule applied at each update (len = j).
    """

    J_px: tuple
    J_ep: tuple
    delta: tuple
    rules: tuple = ()

    @classmethod
    def start(cls, delta0: float) -> 'HomotopyHistory':
        """Line 1: j = 0, J_px_0 = J_ep_0 = 0, delta_0 = delta0."""
        return cls((0.0,), (0.0,), (float(delta0),))

    @property
    def j(self) -> int:
        return len(self.delta) - 1

    def done(self, eps_px: float, eps_ep: float, delta_min: float) -> bool:
        """Negation of line 2 at the current j."""
        return not should_continue(self.J_px[-1], self.J_ep[-1], self.delta[-1], eps_px,
                                   eps_ep, delta_min)

    def advance(self, J_px_new: float, J_ep_new: float, n_stall: int, alpha: float,
                floor_px: float = 0.0, floor_ep: float = 0.0, delta_min: float = None) -> tuple:
        """Lines 4-12: (the history at j + 1, the :class:`DeltaUpdate`); ``floor_*`` and
        ``delta_min`` (the clamp) as in :func:`next_delta`."""
        up = next_delta(self.J_px, self.J_ep, self.delta, J_px_new, J_ep_new, n_stall, alpha,
                        floor_px, floor_ep, delta_min)
        return (HomotopyHistory(self.J_px + (float(J_px_new),), self.J_ep + (float(J_ep_new),),
                                self.delta + (up.delta,), self.rules + (up.rule,)), up)

    def with_delta(self, delta: float) -> 'HomotopyHistory':
        """The same history with delta_j replaced (the stall back-off raising delta_{j+1})."""
        return HomotopyHistory(self.J_px, self.J_ep, self.delta[:-1] + (float(delta),),
                               self.rules)

    def hold(self, J_px_new: float, J_ep_new: float) -> tuple:
        """Append iterate j + 1 with delta unchanged (a fixed-delta run, no Algorithm 1)."""
        up = DeltaUpdate(self.delta[-1], FIXED, self.j, self.j)
        return (HomotopyHistory(self.J_px + (float(J_px_new),), self.J_ep + (float(J_ep_new),),
                                self.delta + (up.delta,), self.rules + (up.rule,)), up)


def stalled(J_ep, eps_ep: float, window: int, since: int = 0) -> bool:
    """The stall of the back-off rule (``ScpSettings.homotopy_backoff``) at j = len(J_ep) - 1:
    the last ``window`` values ``J_ep[j-window+1..j]`` (all after index ``since``, the last
    back-off or 0) exceed ``eps_ep`` and ``J_ep[j] > J_ep[j-window+1] / 2`` (less than halved
    over the window). ``window`` 0: never."""
    j = len(J_ep) - 1
    if window <= 0 or j - window < since:
        return False
    recent = [float(v) for v in J_ep[j - window + 1:]]
    return min(recent) > eps_ep and recent[-1] > 0.5 * recent[0]


def run_scripted(J_sequence, delta0: float, delta_min: float, eps_px: float, eps_ep: float,
                 n_stall: int, alpha: float, floor_px: float = 0.0, floor_ep: float = 0.0,
                 clamp_delta: bool = False) -> HomotopyHistory:
    """Algorithm 1 driven by a scripted sequence of (J_px_{j+1}, J_ep_{j+1}) instead of solves.

    Stops when line 2 fails or the script runs out; returns the history (for tests/analysis).
    The defaults are the exact rule (no floors, no clamp).
    """
    h = HomotopyHistory.start(delta0)
    for J_px_new, J_ep_new in J_sequence:
        if h.done(eps_px, eps_ep, delta_min):
            break
        h, _ = h.advance(J_px_new, J_ep_new, n_stall, alpha, floor_px, floor_ep,
                         delta_min if clamp_delta else None)
    return h
