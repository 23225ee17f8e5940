"""The SCP loop (paper Sec. V): prox-linear steps with exact penalty and delta-homotopy.

``init`` -> ``step`` ... -> ``result``; ``run`` steps a state to its end (with a callback, a
cancel check and an optional early stop), ``solve`` is ``result(run(init(...)))``, and ``resume``
goes on from a state that an early stop ended.
Each step: linearize the problem at (z_j, delta_j) (the problem's job), write the data into the
fixed-pattern subproblem, solve it with Clarabel, take the full step z_{j+1} = subproblem solution
and update delta by Algorithm 1 (:mod:`.homotopy`). Plain Python, no jit.
"""
import dataclasses
import time
from dataclasses import dataclass, field
from typing import Callable, Optional, Protocol, runtime_checkable

import numpy as np

from ..canonical import ConvexSubproblem, Objective, VariableLayout
from ..config import ScpSettings
from .homotopy import HomotopyHistory, stalled
from .result import IterationRecord, ScpResult
from ..outcome import Outcome

PHASES = ('linearize', 'canonicalize', 'solve', 'other')


@dataclass(frozen=True)
class Linearization:
    """What :meth:`ScpProblem.linearize` returns for one (zbar, delta).

    Attributes:
        data: {group name: GroupData} for the subproblem's update.
        objective: :class:`Objective` (physical variables).
        timings: the problem's own timings in ms (free-form, reported per iteration).
        finite: False when the problem already knows its evaluation produced NaN/inf.
    """

    data: dict
    objective: Objective
    timings: dict = field(default_factory=dict)
    finite: bool = True


@runtime_checkable
class ScpProblem(Protocol):
    """A nonconvex problem the loop can solve (implemented by the transcription)."""

    layout: VariableLayout

    def linearize(self, zbar: np.ndarray, delta: float) -> Linearization:
        """Linearized data of every linearized group, and the objective, at (zbar, delta)."""

    def subproblem(self) -> ConvexSubproblem:
        """The convex subproblem (built once, the same object every call)."""


@dataclass(frozen=True)
class ScpState:
    """The loop's state after j iterations (immutable; ``step`` returns a new one).

    Attributes:
        settings: :class:`ScpSettings`; subproblem: the problem's ConvexSubproblem.
        z: (n,) current iterate z_j (physical); z0: the initial guess.
        homotopy: :class:`HomotopyHistory` (J_px, J_ep, delta indexed by j).
        records: tuple of :class:`IterationRecord`.
        best_z, best_iteration, best_key: the best iterate so far. Rule: prefer iterates whose
            linearized constraints held (J_ep <= eps_ep), then the smallest J_ep among the
            others; ties (and among the feasible ones) the smallest delta it was solved at, then
            the latest. A converged run returns its last iterate instead.
        status: None while running, else an :class:`~ciscvx_core.outcome.Outcome` (one of
            ``SCP_OUTCOMES``); message: readable reason.
        t_start: perf_counter at init (or at :func:`resume`); phase_ms: totals per phase
            (since then).
        early_stop: '' unless a ``stop_when`` hook of :func:`run` ended the run: then its
            reason, and ``status`` is CONVERGED although line 2's criteria do not hold; the
            caller owns the convergence test of that iterate (``pipeline.solve``: the mode-fixed
            refinement's criteria, else :func:`resume`).
        w_px: the proximal weight of the next subproblem (None: ``settings.w_px``); it moves
            with ``prox_growth`` > 1 (:func:`prox_weight`), and grows after a rejected
            step (:func:`_reject`).
        pending: what the ratio test of the next iteration needs of the last step, ``(merit
            at z_{j-1}, cost at z_j, J_ep_j, delta_{j-1})``, or None.
        last_backoff: the iteration of the last stall back-off of delta (0: none yet).
        w_ep: the exact-penalty weight of the next subproblem (None: ``settings.w_ep``); it
            moves only with ``penalty_stall`` > 0 (:data:`PENALTY_MAX_RAISES` times at most).
        last_penalty, penalty_raises: the iteration of the last raise of w_ep (0: none yet)
            and how many there were.
        prev_z: z_{j-1}, the iterate the last step was taken from (None before the first);
            rejections: how many steps in a row were rejected for a non-finite linearization
            at their end (``nonfinite_retries``, :func:`_reject`).
    """

    settings: ScpSettings
    subproblem: ConvexSubproblem
    z: np.ndarray
    z0: np.ndarray
    homotopy: HomotopyHistory
    records: tuple = ()
    best_z: np.ndarray = None
    best_iteration: int = 0
    best_key: tuple = None
    status: Optional[Outcome] = None
    message: str = ''
    t_start: float = 0.0
    phase_ms: dict = field(default_factory=lambda: {p: 0.0 for p in PHASES})
    early_stop: str = ''
    w_px: float = None
    pending: tuple = None
    last_backoff: int = 0
    w_ep: float = None
    last_penalty: int = 0
    penalty_raises: int = 0
    prev_z: np.ndarray = None
    rejections: int = 0

    @property
    def done(self) -> bool:
        return self.status is not None

    @property
    def iteration(self) -> int:
        """j: the number of subproblems solved successfully."""
        return self.homotopy.j

    @property
    def delta(self) -> float:
        """delta_j."""
        return self.homotopy.delta[-1]

    def elapsed_s(self) -> float:
        return time.perf_counter() - self.t_start


def _finish(state: ScpState, status: Outcome, message: str, **changes) -> ScpState:
    return dataclasses.replace(state, status=status, message=message, **changes)


def _nonfinite_groups(lin: Linearization) -> list:
    bad = []
    for name, d in lin.data.items():
        arrays = ([] if d.value is None else [d.value]) + list(d.jac.values())
        if not all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays):
            bad.append(name)
    obj = lin.objective
    if not (np.all(np.isfinite(obj.diag)) and np.all(np.isfinite(obj.linear))):
        bad.append('<objective>')
    return bad


#: the factor on the proximal weight of a step solved again after a rejection
#: (``nonfinite_retries``)
NONFINITE_GROWTH = 10.0


def _reject(state: ScpState, reason: str, phase: dict):
    """The state after the linearization at z_j failed (``reason``): with
    ``nonfinite_retries`` left, the step z_{j-1} -> z_j is rejected, i.e. the iterate goes back
    to z_{j-1} and the next subproblem, solved there again at delta_j, gets the proximal weight
    of the rejected step times :data:`NONFINITE_GROWTH` (a step that much shorter; the ratio
    test of that step is skipped); the best iterate falls back to z_{j-1} if it was z_j. Else
    (no retries left, no step yet, or z_j is the iterate a rejection went back to) the run ends
    with NUMERICAL_ERROR."""
    s = state.settings
    if (state.prev_z is None or state.z is state.prev_z
            or state.rejections >= s.nonfinite_retries):
        tried = (f' after {state.rejections} rejected step(s) with a larger proximal weight'
                 if state.rejections else '')
        return _finish(state, Outcome.NUMERICAL_ERROR, reason + tried, phase_ms=phase)
    j = state.iteration
    w_px = (s.w_px if state.w_px is None else float(state.w_px)) * NONFINITE_GROWTH
    best = {}
    if state.best_iteration == j:
        prev = {r.iteration: r for r in state.records}.get(j - 1)
        best = dict(best_z=state.prev_z, best_iteration=j - 1,
                    best_key=(_best_key(prev.J_ep, prev.delta, j - 1, s.eps_ep) if prev
                              else None))
    return dataclasses.replace(state, z=state.prev_z, w_px=w_px, pending=None, phase_ms=phase,
                               rejections=state.rejections + 1, **best)


#: how many times ``penalty_stall`` may raise w_ep in one run (w_ep · penalty_growth² at most)
PENALTY_MAX_RAISES = 2


def penalty_weight(settings: ScpSettings, state: 'ScpState', J_ep) -> float:
    """The exact-penalty weight after the iterate ``J_ep`` (the J_ep history, indexed by j)
    ends: the current one, times ``penalty_growth`` when J_ep has stalled above eps_ep for
    ``penalty_stall`` iterations (:func:`~ciscvx_core.scp.homotopy.stalled`, since the last
    raise) and fewer than :data:`PENALTY_MAX_RAISES` raises were made.

    The ℓ1 penalty is exact only while w_ep exceeds the multipliers of the rows; below them
    the subproblems trade violation for cost, and J_ep settles above eps_ep at a point that
    is stationary for the penalized problem, not feasible (seen in the mode-fixed refinement,
    where J_ep crawled towards ~1e-4 while the cost rose)."""
    s = settings
    w_ep = s.w_ep if state.w_ep is None else float(state.w_ep)
    if (s.penalty_stall > 0 and s.penalty_growth > 1.0
            and state.penalty_raises < PENALTY_MAX_RAISES
            and stalled(J_ep, s.eps_ep, s.penalty_stall, state.last_penalty)):
        return w_ep * s.penalty_growth
    return w_ep


def prox_weight(settings: ScpSettings, w_px: float, pending, merit_j: float,
                delta_j: float, w_ep: float = None) -> float:
    """The proximal weight of the subproblem at z_j: a trust-region ratio test on the step
    z_{j-1} -> z_j (``prox_growth`` > 1; 1 keeps ``w_px`` fixed, the literal method).

    The merit is ``m(z) = cost(z) + w_ep v(z)``, ``v`` the l1 violation of the nonlinear rows
    (``violation`` of the records, J_ep's units). The subproblem at z_{j-1} predicted
    ``m_lin = cost(z_j) + w_ep J_ep_j``; the ratio is ``rho = (m(z_{j-1}) - m(z_j)) /
    (m(z_{j-1}) - m_lin)``. Below ``prox_ratio_low`` the linearization did not hold over the
    step: when the step also claimed the linearized rows met (J_ep_j <= eps_ep: the cycle
    that J_ep hides, the violation at z_j far above J_ep_j), the weight grows by
    ``prox_growth`` (at most ``prox_max_factor`` w_px); otherwise it is kept, or grown back
    toward w_px when below it. Above ``prox_ratio_high``, or when no decrease was predicted (a
    settled iterate), it shrinks by it (at least ``prox_min_factor`` w_px: below 1 the steps
    may grow where the linearization holds, e.g. a J_ep that crawls). A step across a change
    of delta (its rows changed, not only the iterate) keeps the weight.

    Args:
        w_px: the weight the step z_{j-1} -> z_j was taken with.
        pending: ``(m(z_{j-1}), cost(z_j), J_ep_j, delta_{j-1})`` or None (no step yet).
        merit_j: m(z_j) at delta_j; delta_j: the delta of the subproblem at z_j.
        w_ep: the penalty weight of the merit (None: ``settings.w_ep``).
    """
    s = settings
    w_ep = s.w_ep if w_ep is None else w_ep
    base = float(s.w_px)
    if w_px is None:
        return base
    if s.prox_growth <= 1.0:             # fixed w_px; back from a rejection's larger weight
        return float(w_px) if pending is None else max(base, w_px / NONFINITE_GROWTH)
    if pending is None:
        return float(w_px)
    m_prev, cost_j, J_ep_j, delta_prev = pending
    if delta_prev != delta_j:
        return float(w_px)
    predicted = m_prev - (cost_j + w_ep * J_ep_j)
    actual = m_prev - merit_j
    if predicted > 1e-9 * (1.0 + abs(m_prev)):
        rho = actual / predicted
        if rho < s.prox_ratio_low:
            if J_ep_j > s.eps_ep:      # the step did not claim the rows: no cycle to damp
                return min(w_px * s.prox_growth, base) if w_px < base else float(w_px)
            return min(w_px * s.prox_growth, base * s.prox_max_factor)
        if rho <= s.prox_ratio_high:
            return float(w_px)
    return max(w_px / s.prox_growth, base * s.prox_min_factor)


def _converged_px(settings: ScpSettings, J_px: float, w_px: float) -> bool:
    """Line 2's J_px test, on the step the fixed weight w_px would take: ``J_px (w /
    w_px)^2 <= eps_px`` (a step with a larger proximal weight is that much shorter)."""
    return J_px * (w_px / settings.w_px) ** 2 <= settings.eps_px


def init(problem: ScpProblem, z0: np.ndarray, settings: ScpSettings = None) -> ScpState:
    """Line 1 of Algorithm 1: j = 0, J_0 = 0, delta_0; z0 is the initial guess (physical).

    Raises:
        ValueError: invalid settings or a z0 of the wrong shape / with non-finite entries.
    """
    settings = (settings if settings is not None else ScpSettings()).validate()
    sub = problem.subproblem()
    z0 = np.array(z0, dtype=float)
    n = problem.layout.n
    if z0.shape != (n,):
        raise ValueError(f'z0 has shape {z0.shape}, expected ({n},)')
    if not np.all(np.isfinite(z0)):
        raise ValueError('z0 has non-finite entries')
    z0.setflags(write=False)
    state = ScpState(settings=settings, subproblem=sub, z=z0, z0=z0,
                     homotopy=HomotopyHistory.start(settings.delta0), best_z=z0,
                     t_start=time.perf_counter())
    if (not settings.fixed_delta
            and state.homotopy.done(settings.eps_px, settings.eps_ep, settings.delta_min)):
        return _finish(state, Outcome.CONVERGED, 'converged at initialization')
    return state


def _best_key(J_ep: float, delta: float, iteration: int, eps_ep: float) -> tuple:
    infeasible = J_ep > eps_ep
    return (infeasible, J_ep if infeasible else 0.0, delta, -iteration)


def _violation(sub: ConvexSubproblem, lin: Linearization) -> dict:
    """{'violation', 'worst_row'} of an :class:`IterationRecord`: the l1 violation of the
    nonlinear rows at the linearization point and where its largest row sits."""
    rows = sub.violations(lin.data)
    total = float(sum(v.sum() for v in rows.values()))
    worst, where = 0.0, ''
    for name, v in rows.items():
        if v.size and v.max() > worst:
            k, i = np.unravel_index(int(np.argmax(v)), v.shape)
            worst, where = float(v[k, i]), f'{name}[k={k}, i={i}]'
    return dict(violation=total, worst_row=where)


def step(problem: ScpProblem, state: ScpState) -> ScpState:
    """One SCP iteration j -> j+1 (lines 3-12 of Algorithm 1), then the termination checks.

    Returns a new state; a finished state is returned unchanged. Failures are values: a
    non-finite linearization ends with NUMERICAL_ERROR, a failed subproblem with
    SUBPROBLEM_FAILED (the iterate stays z_j).
    """
    if state.done:
        return state
    s = state.settings
    t0 = time.perf_counter()
    j, delta_j = state.iteration, state.delta
    phase = dict(state.phase_ms)
    try:
        lin = problem.linearize(state.z, delta_j)
    except ArithmeticError as exc:  # overflow / floating-point errors of the model evaluation
        phase['linearize'] += 1e3 * (time.perf_counter() - t0)
        return _reject(state, f'linearization at iteration {j} (delta={delta_j:.3g}) failed: '
                              f'{type(exc).__name__}: {exc}', phase)
    t_lin = time.perf_counter()
    bad = [] if lin.finite else ['<reported by linearize>']
    bad += _nonfinite_groups(lin)
    if bad:
        phase['linearize'] += 1e3 * (t_lin - t0)
        return _reject(state, f'linearization at iteration {j} (delta={delta_j:.3g}) produced '
                              f'non-finite values in {", ".join(bad)}', phase)
    sub = state.subproblem
    diag = _violation(sub, lin)
    obj = lin.objective
    z_j = np.asarray(state.z)
    w_ep = s.w_ep if state.w_ep is None else state.w_ep
    merit_j = float(0.5 * z_j @ (obj.diag * z_j) + obj.linear @ z_j) + w_ep * diag['violation']
    w_px = prox_weight(s, state.w_px, state.pending, merit_j, delta_j, w_ep)
    sub.update(state.z, lin.data, lin.objective, w_px, w_ep)
    res = sub.solve()
    t_end = time.perf_counter()
    ms = {'linearize': 1e3 * (t_lin - t0), 'canonicalize': res.timings['canonicalize_ms'],
          'solve': res.timings['solve_ms']}
    ms['other'] = max(0.0, 1e3 * (t_end - t0) - sum(ms.values()))
    for p in PHASES:
        phase[p] += ms[p]
    elapsed = t_end - state.t_start
    status_str = res.status.value
    if not res.ok:
        rec = IterationRecord(j + 1, delta_j, res.J_px, res.J_ep, res.cost, status_str, ms,
                              elapsed, objective=res.objective, sub_iterations=res.iterations,
                              linearize_timings=dict(lin.timings), **diag)
        return _finish(state, Outcome.SUBPROBLEM_FAILED,
                       f'subproblem of iteration {j + 1} (delta={delta_j:.3g}) failed: '
                       f'{res.message}', records=state.records + (rec,), phase_ms=phase)
    if not (np.all(np.isfinite(res.z)) and np.isfinite(res.J_px) and np.isfinite(res.J_ep)):
        return _finish(state, Outcome.NUMERICAL_ERROR,
                       f'subproblem of iteration {j + 1} returned non-finite values',
                       phase_ms=phase)
    backoff = False
    if s.fixed_delta:
        homotopy, up = state.homotopy.hold(res.J_px, res.J_ep)
        done = _converged_px(s, res.J_px, w_px) and res.J_ep <= s.eps_ep
    else:
        homotopy, up = state.homotopy.advance(
            res.J_px, res.J_ep, s.n_stall, s.alpha,
            max(s.homotopy_floor_px, s.homotopy_settle_px), s.homotopy_floor_ep,
            s.delta_min if s.clamp_delta else None)
        if stalled(homotopy.J_ep, s.eps_ep, s.homotopy_backoff, state.last_backoff):
            raised = min(up.delta * s.homotopy_backoff_factor, s.delta0)
            if raised > up.delta:
                homotopy = homotopy.with_delta(raised)
                up = dataclasses.replace(up, delta=raised)
                backoff = True
        done = (homotopy.done(s.eps_px, s.eps_ep, s.delta_min)
                and _converged_px(s, res.J_px, w_px))
    # a step from the iterate a rejection went back to keeps the count; one from a new
    # iterate (its linearization was finite) starts it again
    retrying = state.prev_z is not None and state.z is state.prev_z
    rec = IterationRecord(j + 1, delta_j, res.J_px, res.J_ep, res.cost, status_str, ms, elapsed,
                          delta_next=up.delta, rule=up.rule, M=up.M, objective=res.objective,
                          sub_iterations=res.iterations, inaccurate=res.inaccurate,
                          linearize_timings=dict(lin.timings), w_px=w_px, backoff=backoff,
                          w_ep=w_ep, retry=state.rejections if retrying else 0, **diag)
    z = res.z.copy()
    z.setflags(write=False)
    key = _best_key(res.J_ep, delta_j, j + 1, s.eps_ep)
    best = {}
    if state.best_key is None or key < state.best_key:
        best = dict(best_z=z, best_iteration=j + 1, best_key=key)
    w_next = penalty_weight(s, state, homotopy.J_ep)
    raised = w_next != w_ep          # the next merit differs: no ratio test across the raise
    new = dataclasses.replace(state, z=z, homotopy=homotopy, records=state.records + (rec,),
                              phase_ms=phase, w_px=w_px, w_ep=w_next,
                              pending=None if raised else (merit_j, res.cost, res.J_ep, delta_j),
                              last_backoff=j + 1 if backoff else state.last_backoff,
                              last_penalty=j + 1 if raised else state.last_penalty,
                              penalty_raises=state.penalty_raises + int(raised),
                              prev_z=state.z, rejections=state.rejections if retrying else 0,
                              **best)
    if done:
        scaled = ('' if w_px == s.w_px else
                  f' (x (w_px {w_px:.3g} / {s.w_px:g})^2 = {res.J_px * (w_px / s.w_px) ** 2:.3g})')
        at = (f'fixed delta={up.delta:.3g}' if s.fixed_delta
              else f'delta={up.delta:.3g} <= {s.delta_min:g}')
        return _finish(new, Outcome.CONVERGED,
                       f'converged after {j + 1} iterations: J_px={res.J_px:.3g}{scaled} <= '
                       f'{s.eps_px:g}, J_ep={res.J_ep:.3g} <= {s.eps_ep:g}, {at}',
                       best_z=z, best_iteration=j + 1, best_key=key)
    if j + 1 >= s.max_iterations:
        return _finish(new, Outcome.MAX_ITERATIONS,
                       f'reached max_iterations={s.max_iterations} (J_px={res.J_px:.3g}, '
                       f'J_ep={res.J_ep:.3g}, delta={up.delta:.3g})')
    if s.time_limit_s > 0 and elapsed >= s.time_limit_s:
        return _finish(new, Outcome.TIME_LIMIT,
                       f'time limit {s.time_limit_s:g} s reached after {j + 1} iterations')
    return new


def cancel(state: ScpState, message: str = 'canceled') -> ScpState:
    """Mark a running state CANCELED (the best iterate is kept)."""
    if state.done:
        return state
    return _finish(state, Outcome.CANCELED, message)


def result(state: ScpState) -> ScpResult:
    """The :class:`ScpResult` of a (normally finished) state."""
    rec = {r.iteration: r for r in state.records}.get(state.best_iteration)
    nan = float('nan')
    return ScpResult(status=state.status, message=state.message, iterations=len(state.records),
                     z=np.array(state.best_z), history=list(state.records), delta=state.delta,
                     J_px=rec.J_px if rec else nan, J_ep=rec.J_ep if rec else nan,
                     cost=rec.cost if rec else nan, solve_time_s=state.elapsed_s(),
                     phase_ms=dict(state.phase_ms), best_iteration=state.best_iteration,
                     early_stop=state.early_stop)


def stop_early(state: ScpState, reason: str) -> ScpState:
    """End a running state at its current iterate z_j with ``reason`` (an extra termination
    criterion, see :func:`run`): status CONVERGED, ``early_stop = reason``, the
    returned iterate is z_j."""
    if state.done:
        return state
    j = state.iteration
    rec = state.records[-1] if state.records else None
    key = _best_key(rec.J_ep, rec.delta, j, state.settings.eps_ep) if rec else state.best_key
    return _finish(state, Outcome.CONVERGED,
                   f'stopped early after {j} iterations: {reason}', early_stop=reason,
                   best_z=state.z, best_iteration=j, best_key=key)


def resume(state: ScpState, settings: ScpSettings = None) -> ScpState:
    """A state that :func:`stop_early` ended, running again from its iterate and its homotopy
    history (Algorithm 1 goes on as if it had not stopped). The new state is a new window: its
    records, phase totals and timer start afresh (``settings``, e.g. a smaller time limit,
    replaces the old ones), and its iterations go on from j + 1."""
    if not state.early_stop:
        raise ValueError('only a state ended by an early stop can be resumed')
    settings = (settings if settings is not None else state.settings).validate()
    return dataclasses.replace(state, settings=settings, status=None, message='', records=(),
                               early_stop='', t_start=time.perf_counter(),
                               phase_ms={p: 0.0 for p in PHASES})


def run(problem: ScpProblem, state: ScpState,
        callback: Callable[[IterationRecord], None] = None,
        should_stop: Callable[[], bool] = None,
        stop_when: Callable[[ScpState], str] = None) -> ScpState:
    """Step ``state`` until it is done.

    Args:
        callback: called with each new :class:`IterationRecord` (e.g. ROS feedback).
        should_stop: checked before each iteration; True ends the run as CANCELED.
        stop_when: an extra termination criterion, checked after each iteration that leaves
            the run going: a non-empty reason ends it by :func:`stop_early`. None: Algorithm 1
            (or the fixed-δ run) ends by its own criteria only.

    Returns:
        the finished :class:`ScpState`.
    """
    while not state.done:
        if should_stop is not None and should_stop():
            state = cancel(state, f'canceled by request after {state.iteration} iterations')
            break
        s = state.settings
        if s.time_limit_s > 0 and state.elapsed_s() >= s.time_limit_s:
            state = _finish(state, Outcome.TIME_LIMIT,
                            f'time limit {s.time_limit_s:g} s reached after '
                            f'{state.iteration} iterations')
            break
        n_rec = len(state.records)
        state = step(problem, state)
        if callback is not None and len(state.records) > n_rec:
            callback(state.records[-1])
        if stop_when is not None and not state.done and len(state.records) > n_rec:
            reason = stop_when(state)
            if reason:
                state = stop_early(state, reason)
    return state


def solve(problem: ScpProblem, z0: np.ndarray, settings: ScpSettings = None,
          callback: Callable[[IterationRecord], None] = None,
          should_stop: Callable[[], bool] = None,
          stop_when: Callable[[ScpState], str] = None) -> ScpResult:
    """Run Algorithm 1 to termination: ``result(run(problem, init(problem, z0, settings),
    ...))``.

    Args:
        problem: the :class:`ScpProblem`; z0: (n,) physical initial guess; settings.
        callback, should_stop, stop_when: as in :func:`run`.

    Returns:
        :class:`ScpResult` (statuses: converged, max_iterations, subproblem_failed, time_limit,
        canceled, numerical_error; ``early_stop`` says when ``stop_when`` ended it).
    """
    return result(run(problem, init(problem, z0, settings), callback, should_stop, stop_when))
