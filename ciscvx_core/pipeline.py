"""One solve, end to end: robot → transcription → SCP (canonicalizer + Clarabel) → verification.

:func:`solve` is the top-level composition every entry point uses (the CLI's ``solve``, the ROS
planner, the benchmarks): ``Task`` + ``SolverSettings`` in, a :class:`SolveResult` out, whose
``plan`` (a :class:`~ciscvx_core.plan.Plan`, built once here) every consumer reads. A failed solve
is a value: its ``status`` (an :class:`~ciscvx_core.outcome.Outcome`) says what happened, and the
plan of the best iterate and its verification report are still returned.
"""
import collections
import dataclasses
import threading
import time
from dataclasses import dataclass

import numpy as np

from . import scp
from .config import SolverSettings
from .outcome import Outcome
from .plan import Plan
from .robots import load_robot
from .transcription.modes import mode_fix
from .transcription.problem import CitoProblem
from .transcription.trajectory import Verification, plan_from_solution, verify

MODEL_CACHE_SIZE = 8        # robot models (with their compiled kernels) kept per process
_MODELS = collections.OrderedDict()
_MODELS_LOCK = threading.Lock()


def robot_model(name, settings=None):
    """The ``RobotModel`` for ``name`` with the contact parameters of ``settings``, built once
    per process (compiled kernels are keyed by the model, so reuse matters). The last
    ``MODEL_CACHE_SIZE`` distinct (robot, friction, restitution) are kept: goals that each
    override the friction cannot grow the process without bound."""
    settings = settings or SolverSettings()
    key = (name, settings.friction, settings.restitution)
    with _MODELS_LOCK:
        if key in _MODELS:
            _MODELS.move_to_end(key)
        else:
            _MODELS[key] = load_robot(name, friction=settings.friction,
                                      restitution=settings.restitution)
            while len(_MODELS) > MODEL_CACHE_SIZE:
                _MODELS.popitem(last=False)
        return _MODELS[key]


@dataclass(frozen=True, eq=False)
class SolveResult:
    """What :func:`solve` returns.

    ``status``: an :class:`Outcome` of kind ``solve``: one of ``scp.solve``'s (``converged``,
    ``max_iterations``, ``subproblem_failed``, ``time_limit``, ``canceled``,
    ``numerical_error``) or ``verification_failed`` (converged at the nodes but not between
    them); its string value is ``summary.json``'s ``status``. ``valid`` is true only for
    ``converged``. ``plan``: the :class:`Plan` of the returned iterate (fine grid, contact
    modes, impacts, robot and terrain). ``history``: the ``IterationRecord`` of every
    iteration (Algorithm 1's, then the refinement's). ``profile``: the
    :class:`~ciscvx_core.scp.IterationProfile` of ``history`` (iterations and seconds per phase,
    Algorithm 1's updates, its early stops). ``warm_start``: the ``source`` of the
    :class:`~ciscvx_core.warm_start.WarmStart` it started from (a request id, a library goal id,
    a directory), or ``'naive'``.
    """

    status: Outcome
    message: str
    iterations: int
    solve_time_s: float
    compile_time_s: float
    phase_ms: dict
    delta: float
    J_px: float
    J_ep: float
    cost: float
    torque_cost: float          # ∫ Σ τ² dt, N² m² s
    final_time_s: float
    verification: Verification
    plan: Plan
    history: list
    model: object
    task: object
    settings: SolverSettings
    refinement: object = None   # Refinement, or None when it did not run
    profile: object = None      # scp.IterationProfile
    warm_start: str = 'naive'   # where the start came from: a WarmStart's source, or 'naive'

    @property
    def valid(self):
        return self.status.valid

    @property
    def contact_modes(self):
        """(N−1, nc) 0 none, 1 stick, 2 slip (``plan.contact_mode``)."""
        return self.plan.contact_mode

    @property
    def impacts(self):
        """(N, nc) bool (``plan.impact``)."""
        return self.plan.impact


def build_problem(task, settings, model=None, modes=None):
    """The transcription of ``task``; kernels are shared with earlier tasks of the same robot.
    ``modes``: a ``transcription.modes.ModeFix``, the mode-fixed refinement's variant (with the
    stance rows; ``ModeFix.free`` fixes none), or None for Algorithm 1's problem."""
    model = model or robot_model(task.robot, settings)
    return CitoProblem(model, task, settings, modes=modes)


@dataclass(frozen=True)
class Refinement:
    """Outcome of the mode-fixed refinement after Algorithm 1 (``transcription.modes``).

    ``status``/``message``/``iterations`` of its SCP run (fixed δ); ``modes``: per contact, one
    letter per interval (F flight, S stick, L slide); ``used``: its iterate replaced Algorithm
    1's (only when it converged); ``abandoned``: a refinement entered early was given up
    (``refine_early_cost_rise``; its message says why)."""

    status: Outcome
    message: str
    iterations: int
    modes: tuple
    used: bool
    abandoned: bool = False


def solve(task, settings=None, *, model=None, callback=None, should_stop=None,
          reference=None, warm_start=None):
    """Solve ``task`` (a validated ``Task``) with CI-SCvx; returns a :class:`SolveResult`.

    ``callback(IterationRecord)`` runs after every SCP iteration; ``should_stop()`` is polled
    between iterations (cancel, time limits). ``reference``: an optional
    ``transcription.reference.ReferenceMotion`` to start from instead of the naive guess
    (``CitoProblem.initial_guess``); a bad one raises ValueError before any solve.
    ``warm_start``: a ``warm_start.WarmStart`` (an earlier plan) to start from instead
    (``warm_start.prepare``: its iterate, into Algorithm 1's δ_min tail; the result's
    ``settings`` are those it ran with, its ``warm_start`` the plan's source, or 'naive' when
    the plan did not fit); the same convergence test and verification apply.
    """
    settings = settings or SolverSettings()
    source = 'naive'
    if warm_start is not None:                         # its iterate counts as compile time
        from .warm_start import prepare
        t0 = time.perf_counter()
        problem, z0, settings, source = prepare(warm_start, task, settings, model)
    else:
        problem = build_problem(task, settings, model)
        t0 = time.perf_counter()
        z0 = problem.initial_guess(reference=reference)
    problem.warmup(z0)                                 # jit compile or persistent-cache load
    compile_s = time.perf_counter() - t0               # kernels of the guess and linearization
    bad = _nonfinite_groups(problem, z0)
    if bad:                                  # no SCP from it: the answer is a typed failure
        res, refinement, stops = _unsolvable_guess(problem, z0, bad), None, []
    else:
        res, refinement, stops, refine_compile_s, problem = _algorithm1_and_refinement(
            problem, z0, callback, should_stop)
        compile_s += refine_compile_s
        settings = _reported_settings(problem.settings, settings)
    t0 = time.perf_counter()
    verification = verify(problem, problem.layout.unpack(res.z))
    verify_ms = 1e3 * (time.perf_counter() - t0)
    if res.status is Outcome.CONVERGED and refinement is not None and refinement.used:
        res, refinement, verification, c, ms = _pair_passes(
            problem, res, refinement, verification, callback, should_stop)
        compile_s += c
        verify_ms += ms
    sol = problem.layout.unpack(res.z)
    t0 = time.perf_counter()
    plan = plan_from_solution(problem, sol)
    phase_ms = dict(res.phase_ms)
    phase_ms['verify'] = verify_ms + 1e3 * (time.perf_counter() - t0)
    status, message = Outcome(res.status), res.message
    if status is Outcome.CONVERGED and not verification.passed:
        status = Outcome.VERIFICATION_FAILED
        message = 'converged at the nodes, but ' + verification.report
    if refinement is not None and not refinement.used:
        message += f' (mode-fixed refinement not used: {refinement.message})'
    aug = problem.aug
    y_cost = sol['Xm'][-1, aug.cost] - sol['Xp'][0, aug.cost]
    torque_cost = float(y_cost * problem.scales.cost * problem.scales.t_nominal)
    return SolveResult(
        status=status, message=message, iterations=res.iterations,
        solve_time_s=res.solve_time_s, compile_time_s=compile_s, phase_ms=phase_ms,
        delta=res.delta, J_px=res.J_px, J_ep=res.J_ep, cost=res.cost, torque_cost=torque_cost,
        final_time_s=float(np.sum(sol['S'])), verification=verification, plan=plan,
        history=list(res.history), model=problem.model, task=task, settings=settings,
        refinement=refinement, warm_start=source,
        profile=scp.iteration_profile(res.history, settings.delta_min,
                                      stops[-1]['end'] if stops else scp.profile.END_CRITERIA,
                                      [{k: v for k, v in st.items() if k != 'end'}
                                       for st in stops if st['reason']]))


def _nonfinite_groups(problem, z):
    """Names of the variable groups of ``z`` (``layout.unpack``) with non-finite entries."""
    return [name for name, a in problem.layout.unpack(z).items()
            if not np.all(np.isfinite(np.asarray(a, dtype=float)))]


def _unsolvable_guess(problem, z0, bad):
    """The ``ScpResult`` of a start the SCP cannot take: the initial guess has non-finite
    entries in groups ``bad`` (e.g. the auxiliary states integrated over long intervals of a
    steep terrain overflow). Status NUMERICAL_ERROR, no iteration; the returned iterate is
    ``z0`` with its non-finite entries set to 0 (the plan integrated from it may still hold
    non-finite samples; it is not valid and its verification fails)."""
    s = problem.settings
    nan = float('nan')
    return scp.ScpResult(
        status=Outcome.NUMERICAL_ERROR,
        message=(f'the initial guess has non-finite values in {", ".join(bad)} (horizon '
                 f'{problem.task.t_min:g}-{problem.task.t_max:g} s over {problem.N - 1} '
                 'intervals); try more nodes, a shorter horizon or a gentler terrain'),
        iterations=0, z=np.nan_to_num(np.asarray(z0, dtype=float), nan=0.0, posinf=0.0,
                                      neginf=0.0),
        history=[], delta=float(s.delta0), J_px=nan, J_ep=nan, cost=nan, solve_time_s=0.0,
        phase_ms={})


def _mode_key(fix):
    """What identifies a ``modes.ModeFix`` reading: its contact and slide masks."""
    return (fix.contact.tobytes(), fix.slide.tobytes())


def modes_stable(problem, settings, exclude=(), at_delta_min=()):
    """The early stop of Algorithm 1 into the refinement (``scp.run``'s ``stop_when``), or
    None when ``refine_after_stable`` is 0 (the literal rule: the refinement waits for line
    2's criteria) or the refinement is off.

    The hook reads the contact modes of each iterate (``modes.mode_fix``: per contact and
    interval flight, stick or slide, as the refinement would hold them) and stops Algorithm 1 at
    the first iterate z_{j+1} whose modes have been the same for the last
    ``refine_after_stable`` iterates, solved at δ_j ≤ ``refine_switch_ratio`` · δ_min with its
    linearized constraints held (J_ep ≤ ε_ep; at δ_min ≤ ``refine_tail_ep`` · ε_ep, since
    in the δ_min tail J_ep may settle above ε_ep with the modes long settled, and the
    refinement's own test judges the plan). ``exclude``: readings (:func:`_mode_key`) an
    earlier early refinement failed on; the hook does not stop on them again.
    ``at_delta_min``: readings whose refinement, entered above δ_min, its cost guard gave up
    (:func:`_cost_guard`: Algorithm 1's relaxed cost there was still far below what holding
    the modes costs); the hook stops on them again only at δ_min, the δ the literal rule
    refines from.
    """
    n = int(settings.refine_after_stable)
    if not settings.refine_modes or n <= 0:
        return None
    delta_max = settings.refine_switch_ratio * settings.delta_min
    exclude, at_delta_min = frozenset(exclude), frozenset(at_delta_min)
    seen = {'key': None, 'count': 0}

    def hook(state):
        fix = mode_fix(problem, problem.layout.unpack(state.z), settings.refine_min_load)
        key = _mode_key(fix)
        seen.update(count=seen['count'] + 1 if key == seen['key'] else 1, key=key)
        rec = state.records[-1]
        tail = rec.delta <= settings.delta_min * (1 + 1e-12)
        eps_ep = settings.eps_ep * (settings.refine_tail_ep if tail else 1.0)
        if (seen['count'] < n or rec.delta > delta_max * (1 + 1e-12)
                or not rec.J_ep <= eps_ep or key in exclude
                or (key in at_delta_min and not tail)):
            return ''
        return (f'contact modes ({", ".join(fix.describe())}) unchanged for {seen["count"]} '
                f'iterations, delta={rec.delta:.3g} <= {delta_max:g}')
    return hook


START_STALL_SHARE = 0.6   # of the window's iterations, for start_stalled


def start_stalled(settings):
    """The restart's hook of Algorithm 1 (``scp.run``'s ``stop_when``), or None when
    ``restart_start_stall`` is 0 or the start settings it restarts with are both on already.

    It fires when, in the last ``restart_start_stall`` iterations, at least
    :data:`START_STALL_SHARE` of them ended with J_ep > 100 ε_ep and the worst row on the first
    interval's dynamics (``dynamics[k=0, …]``): the relaxation has launched the robot from its
    fixed start, and the linearized rows of that interval cannot be met from there (the
    monopod's stall on the first interval's non-penetration integral). The solve then starts
    again from the static, impulse-free start (:func:`_restart_from_static_start`)."""
    n = int(settings.restart_start_stall)
    if n <= 0 or (settings.start_no_impulse and settings.guess_start_static):
        return None
    floor = 100.0 * settings.eps_ep
    marks = collections.deque(maxlen=n)

    def hook(state):
        rec = state.records[-1]
        marks.append(rec.J_ep > floor and rec.worst_row.startswith('dynamics[k=0,'))
        hits = sum(marks)
        if len(marks) < n or hits < START_STALL_SHARE * n:
            return ''
        hook.fired = True
        return (f'J_ep above {floor:g} with the worst row on the first interval in {hits} of '
                f'the last {n} iterations ({rec.worst_row}, J_ep={rec.J_ep:.3g})')
    hook.fired = False
    return hook


def _first_reason(*hooks):
    """One ``stop_when`` of several (None ones left out): the first non-empty reason."""
    hooks = [h for h in hooks if h is not None]
    if not hooks:
        return None
    if len(hooks) == 1:
        return hooks[0]
    return lambda state: next((r for r in (h(state) for h in hooks) if r), '')


def _reported_settings(ran, given):
    """The settings a result reports: ``given``, with the start settings ``ran`` had (those of
    a restart, :func:`_restart_from_static_start`, or ``given``'s own)."""
    return given.replace(start_no_impulse=ran.start_no_impulse,
                         guess_start_static=ran.guess_start_static)


def _restart_from_static_start(problem, res, callback=None, should_stop=None):
    """After :func:`start_stalled` stopped Algorithm 1: solve again, from Sec. VI's guess with
    the first interval in static balance and no impulse at the first node
    (``guess_start_static`` and ``start_no_impulse``), within what is left of
    ``max_iterations`` and ``time_limit_s``. Returns :func:`_algorithm1_and_refinement`'s
    tuple, the result chaining both runs (history numbered on, its status the second run's),
    the stops of both and the second run's problem."""
    s = problem.settings
    left = max(int(s.max_iterations) - res.iterations, 1)
    again = s.replace(start_no_impulse=True, guess_start_static=True, max_iterations=left,
                      time_limit_s=_remaining(s, res.solve_time_s))
    rp = build_problem(problem.task, again, problem.model)
    t0 = time.perf_counter()
    z0 = rp.initial_guess()
    rp.warmup(z0)
    compile_s = time.perf_counter() - t0
    res2, refinement, stops, c, rp = _algorithm1_and_refinement(
        rp, z0, scp.renumbered(callback, res.iterations), should_stop, restart=False)
    n1 = res.iterations
    combined = dataclasses.replace(
        scp.chain(res, res2, used=True, label='restarted from the static, impulse-free start:'),
        status=res2.status, early_stop=res2.early_stop)
    first = dict(iteration=n1, reason=res.early_stop, refinement='restarted from the static, '
                 'impulse-free start', end='start_stall')
    stops = [first] + [dict(st, iteration=st['iteration'] + n1) for st in stops]
    return combined, refinement, stops, compile_s + c, rp


def _cost_guard(settings, cost):
    """``stop_when`` of a refinement entered early: a reason once an iterate's cost exceeds
    ``cost`` (Algorithm 1's at the stop) by ``refine_early_cost_rise`` · |cost|; None when the
    setting is 0."""
    rise = settings.refine_early_cost_rise
    if rise <= 0 or not np.isfinite(cost):
        return None
    limit = cost + rise * abs(cost)

    def guard(state):
        c = state.records[-1].cost
        if c > limit:
            return (f'its cost {c:.4g} exceeds {limit:.4g} ({1 + rise:g} x Algorithm 1\'s '
                    f'{cost:.4g} at the stop)')
        return ''
    return guard


def _remaining(settings, spent_s):
    """The time limit left after ``spent_s`` (0: none)."""
    if settings.time_limit_s > 0:
        return max(settings.time_limit_s - spent_s, 1e-3)
    return 0.0


def _algorithm1_and_refinement(problem, z0, callback=None, should_stop=None, restart=True):
    """Algorithm 1, then the mode-fixed refinement; returns ``(ScpResult, Refinement or None,
    stops, compile seconds, problem)``, the result chaining every run, ``problem`` the one its
    iterate belongs to (another one after a restart).

    With ``restart_start_stall`` > 0 (and ``restart``) the first run of Algorithm 1 may also be
    stopped by :func:`start_stalled`; the solve then starts again from the static,
    impulse-free start (:func:`_restart_from_static_start`).

    With ``refine_after_stable`` > 0 Algorithm 1 may stop early (:func:`modes_stable`); the
    refinement then starts from that iterate. If it converges, that is the plan (the
    refinement's criteria are its convergence test). If it fails (other than by a cancel or the
    time limit), Algorithm 1 resumes where it stopped. While fewer than
    ``refine_early_attempts`` early refinements have run, it may stop early again, on modes
    other than those that failed; after the last one it goes on without the early stop, and the
    refinement runs again after it converges, as in the literal rule. ``stops``: one dict per
    run of Algorithm 1, ``{'iteration', 'reason', 'refinement', 'end'}`` (``reason`` '' and
    ``end`` 'criteria' when it ended by its own criteria)."""
    s = problem.settings
    stall = start_stalled(s) if restart else None
    hook = _first_reason(stall, modes_stable(problem, s))
    if hook is None:                       # the literal rule
        res, state = scp.solve(problem, z0, s.scp(), callback, should_stop), None
    else:
        state = scp.run(problem, scp.init(problem, z0, s.scp()), callback, should_stop,
                        stop_when=hook)
        res = scp.result(state)
    if stall is not None and stall.fired:
        return _restart_from_static_start(problem, res, callback, should_stop)
    refinement, compile_s, stops, failed, given_up = None, 0.0, [], [], []
    while res.early_stop:
        key = _mode_key(mode_fix(problem, problem.layout.unpack(res.z), s.refine_min_load))
        above_min = res.history[-1].delta > s.delta_min * (1 + 1e-12)
        combined, refinement, c = _refine(problem, res, callback, should_stop,
                                          stop_when=_cost_guard(s, res.cost))
        (given_up if refinement.abandoned and above_min else failed).append(key)
        compile_s += c
        stops.append(dict(iteration=res.iterations, reason=res.early_stop,
                          refinement=refinement.message if refinement.abandoned
                          else str(refinement.status), end='modes_stable'))
        if refinement.used or refinement.status in (Outcome.CANCELED, Outcome.TIME_LIMIT):
            status = Outcome.CONVERGED if refinement.used else refinement.status
            return (dataclasses.replace(combined, status=status), refinement, stops,
                    compile_s, problem)
        # the modes were not final: Algorithm 1 goes on from where it stopped, and may stop
        # again on other modes while early entries are left (refine_early_attempts)
        again = (modes_stable(problem, s, exclude=failed, at_delta_min=given_up)
                 if len(failed) + len(given_up) < s.refine_early_attempts else None)
        ps = s.scp().replace(time_limit_s=_remaining(s, combined.solve_time_s))
        state = scp.run(problem, scp.resume(state, ps),
                        scp.renumbered(callback, combined.iterations - state.iteration),
                        should_stop, stop_when=again)
        more = scp.result(state)
        res = dataclasses.replace(
            scp.chain(combined, more, used=True),
            status=more.status, early_stop=more.early_stop,
            message=f'{combined.message}; Algorithm 1 resumed: {more.message}')
        refinement = None
    stops.append(dict(iteration=res.iterations, reason='', refinement='',
                      end=scp.profile.END_CRITERIA))
    if s.refine_modes and res.status is Outcome.CONVERGED:
        res, refinement, c = _refine(problem, res, callback, should_stop)
        compile_s += c
    return res, refinement, stops, compile_s, problem


def _refine(problem, res, callback=None, should_stop=None, stop_when=None):
    """Mode-fixed refinement: from Algorithm 1's iterate (converged, or stopped early by
    :func:`modes_stable`), fix the contact modes it found (``modes.mode_fix``) and run the
    prox-linear SCP at the fixed δ Algorithm 1 ended at (after an early stop: min(δ_j, δ_min))
    until J_px and J_ep meet their tolerances; with ``refine_prox_growth`` > 1 its proximal
    weight follows the ratio test of ``scp.loop.prox_weight`` (J_px then read at the fixed
    weight, ``scp.loop._converged_px``); with ``refine_penalty_stall`` > 0 its exact-penalty
    weight grows where J_ep stalls (``ScpSettings.penalty_stall``). Returns ``(ScpResult,
    Refinement, compile seconds)``: the combined result (iterations, history, times and
    phases of both runs) with the refined iterate when it converged, else Algorithm 1's
    iterate and the refinement's reason."""
    s = problem.settings
    fix = mode_fix(problem, problem.layout.unpack(res.z), s.refine_min_load,
                   s.refine_pair_share)
    rp = build_problem(problem.task, s, problem.model, modes=fix)
    t0 = time.perf_counter()
    rp.warmup(res.z)
    compile_s = time.perf_counter() - t0
    delta = min(res.delta, s.delta_min) if res.early_stop else res.delta
    ps = s.scp().replace(delta0=delta, fixed_delta=True,
                         time_limit_s=_remaining(s, res.solve_time_s),
                         max_iterations=int(s.refine_max_iterations),
                         eps_px=float(s.refine_eps_px or s.eps_px),
                         penalty_stall=int(s.refine_penalty_stall))
    if s.refine_prox_growth > 1.0:
        ps = ps.replace(prox_growth=float(s.refine_prox_growth),
                        prox_min_factor=float(s.refine_prox_min_factor),
                        prox_ratio_high=float(s.refine_prox_ratio_high))
    kw = {} if stop_when is None else dict(stop_when=stop_when)
    r2 = scp.solve(rp, res.z, ps, callback=scp.renumbered(callback, res.iterations),
                   should_stop=should_stop, **kw)
    abandoned = bool(r2.early_stop)
    used = r2.status == Outcome.CONVERGED and not abandoned
    message = f'given up: {r2.message}' if abandoned else r2.message
    combined = scp.chain(res, dataclasses.replace(r2, message=message), used,
                         label='mode-fixed refinement')
    return combined, Refinement(status=r2.status, message=message,
                                iterations=r2.iterations, modes=tuple(fix.describe()),
                                used=used, abandoned=abandoned), compile_s


def _pair_passes(problem, res, refinement, verification, callback=None, should_stop=None):
    """After a refinement that converged to a plan whose pairs (8) miss tol_complementarity:
    refine again from that plan, its stance bounds now read at its own loads
    (``refine_pair_share``: the loads of Algorithm 1's iterate, which the first refinement
    was bounded by, may grow while it holds the feet), up to ``refine_pair_passes``
    refinements in all. The verification's tolerances are not touched. A pass replaces the
    plan only when it converged; one that did not ends the passes, its iterations counted in
    the result. Returns ``(ScpResult, Refinement, Verification, compile seconds, verify
    ms)``, unchanged when no pass ran."""
    s = problem.settings
    compile_s, verify_ms = 0.0, 0.0
    if s.refine_pair_share <= 0.0:
        return res, refinement, verification, compile_s, verify_ms
    for k in range(2, int(s.refine_pair_passes) + 1):
        if verification.max_complementarity <= s.tol_complementarity or (
                should_stop is not None and should_stop()):
            break
        combined, again, c = _refine(problem, res, callback, should_stop)
        compile_s += c
        note = (f'refinement {k} of at most {s.refine_pair_passes}, its stance bounds read at '
                f"the loads of refinement {k - 1}'s plan (max_complementarity "
                f'{verification.max_complementarity:.3g} > {s.tol_complementarity:g})')
        if not again.used:
            res = dataclasses.replace(combined, message=(
                f'{combined.message}; {note} did not converge: the plan is refinement '
                f"{k - 1}'s"))
            break
        t0 = time.perf_counter()
        verification = verify(problem, problem.layout.unpack(combined.z))
        verify_ms += 1e3 * (time.perf_counter() - t0)
        res = dataclasses.replace(combined, message=f'{combined.message}; {note}')
        refinement = dataclasses.replace(again, iterations=refinement.iterations
                                         + again.iterations, message=f'{again.message}; {note}')
    return res, refinement, verification, compile_s, verify_ms


PRELOAD_CLEARANCE = 1e-3   # m: the preload task's lowest contact point above the terrain


def preload_qpos(model, terrain, qpos=None, clearance=PRELOAD_CLEARANCE):
    """``qpos`` (default: the model's standing pose, ``(nq_mj,)``) with ``rootz`` raised so that
    every contact point is at least ``clearance`` m above ``terrain``.

    The contact points ``p (nc, 2)`` come from ``dynamics.contact_kinematics``; ``rootz`` is a
    world-z slide, so raising it by ``max_i(height(p_ix) − p_iz) + clearance`` (0 when already
    clear) lifts every point onto the terrain: ``h(p) ≥ clearance`` and the signed distance
    (eq. 18) is positive, as the start-above-terrain check of ``make_task`` requires.
    """
    from . import dynamics as dyn
    qpos = np.array(model.default_qpos if qpos is None else qpos, dtype=float)
    q, v = dyn.from_mujoco(model, qpos, np.zeros(model.nv_mj))
    p = np.asarray(dyn.contact_kinematics(model, terrain, q, v).p)
    gap = np.asarray(dyn.height(terrain, p[:, 0])) - p[:, 1]
    qpos[model.root_qposadr[1]] += max(0.0, float(np.max(gap)) + clearance)
    return qpos


def preload_task(model, kind):
    """The warm-up task of ``preload`` for terrain ``kind``: stand still for 1-2 s from the
    standing pose lifted onto the terrain (:func:`preload_qpos`); a valid ``Task``."""
    from .dynamics.terrain import Terrain
    from .transcription.task import make_task
    terrain = Terrain(kind, 0.05 if kind == 'sinusoid' else 0.0, 1.0)
    qpos = preload_qpos(model, terrain)
    return make_task(model, terrain=terrain, initial_qpos=qpos, goal_qpos=qpos, t_min=1.0,
                     t_max=2.0, name=f'preload-{kind}')


def preload(robot, settings=None, terrain_kinds=('flat', 'sinusoid')):
    """Compile (or load from JAX's persistent cache) every kernel a solve of ``robot`` uses, and
    run a stand-still task through them on each terrain kind, so that the first real goal pays
    no compile time (both kinds and the refinement share one kernel set,
    ``transcription.kernels``: the first kind compiles, the others only run). Returns seconds spent
    per terrain kind. Raises (a ``TaskError`` or the compile's error) when a kind fails; the
    exception names the robot and the terrain kind."""
    settings = settings or SolverSettings()
    model = robot_model(robot, settings)
    spent = {}
    for kind in terrain_kinds:
        t0 = time.perf_counter()
        try:
            task = preload_task(model, kind)
            problem = build_problem(task, settings, model)
            z0 = problem.initial_guess()
            problem.linearize(z0, settings.delta0)   # the refinement's too (kernels.py)
            sol = problem.layout.unpack(z0)
            plan_from_solution(problem, sol)
            verify(problem, sol)
        except Exception as exc:
            exc.add_note(f'while preloading {robot} on {kind} terrain')
            raise
        spent[kind] = time.perf_counter() - t0
    return spent
