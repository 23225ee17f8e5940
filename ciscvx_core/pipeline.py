"""One solve, end to end: robot → transcription → SCP (canonicalizer + Clarabel) → verification.

:func:`solve` is the top-level composition every entry point uses (the CLI's ``solve``, the ROS
planner, the benchmarks): ``Task`` + ``SolverSettings`` in, a :class:`SolveResult` out, whose
``plan`` (a :class:`~ciscvx_core.plan.Plan`, built once here) every consumer reads. A failed solve
is a value: its ``status`` (an :class:`~ciscvx_core.outcome.Outcome`) says what happened, and the
plan of the best iterate and its verification report are still returned.
"""
import threading
import time
from dataclasses import dataclass

import numpy as np

from . import scp
from .config import SolverSettings
from .outcome import Outcome
from .plan import Plan
from .robots import load_robot
from .transcription.modes import ModeFix, mode_fix
from .transcription.problem import CitoProblem
from .transcription.trajectory import Verification, plan_from_solution, verify

_MODELS = {}
_MODELS_LOCK = threading.Lock()


def robot_model(name, settings=None):
    """The ``RobotModel`` for ``name`` with the contact parameters of ``settings``, built once
    per process (compiled kernels are keyed by the model, so reuse matters)."""
    settings = settings or SolverSettings()
    key = (name, settings.friction, settings.restitution)
    with _MODELS_LOCK:
        if key not in _MODELS:
            _MODELS[key] = load_robot(name, friction=settings.friction,
                                      restitution=settings.restitution)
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
    iteration (Algorithm 1's, then the refinement's).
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
    1's (only when it converged)."""

    status: Outcome
    message: str
    iterations: int
    modes: tuple
    used: bool


def solve(task, settings=None, *, model=None, callback=None, should_stop=None,
          reference=None):
    """Solve ``task`` (a validated ``Task``) with CI-SCvx; returns a :class:`SolveResult`.

    ``callback(IterationRecord)`` runs after every SCP iteration; ``should_stop()`` is polled
    between iterations (cancel, time limits). ``reference``: an optional
    ``transcription.reference.ReferenceMotion`` to start from instead of the naive guess
    (``CitoProblem.initial_guess``); a bad one raises ValueError before any solve.
    """
    settings = settings or SolverSettings()
    problem = build_problem(task, settings, model)
    t0 = time.perf_counter()
    z0 = problem.initial_guess(reference=reference)
    problem.warmup(z0)                                 # jit compile or persistent-cache load
    compile_s = time.perf_counter() - t0               # kernels of the guess and linearization
    res = scp.solve(problem, z0, settings.scp(), callback=callback, should_stop=should_stop)
    refinement = None
    if settings.refine_modes and res.status is Outcome.CONVERGED:
        res, refinement, refine_compile_s = _refine(problem, res, callback, should_stop)
        compile_s += refine_compile_s
    sol = problem.layout.unpack(res.z)
    t0 = time.perf_counter()
    plan = plan_from_solution(problem, sol)
    verification = verify(problem, sol)
    phase_ms = dict(res.phase_ms)
    phase_ms['verify'] = 1e3 * (time.perf_counter() - t0)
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
        refinement=refinement)


def _refine(problem, res, callback=None, should_stop=None):
    """Mode-fixed refinement: from Algorithm 1's converged iterate, fix the contact modes it
    found (``modes.mode_fix``) and run the prox-linear SCP at the fixed δ_min until J_px and
    J_ep meet their tolerances. Returns ``(ScpResult, Refinement, compile seconds)``: the
    combined result (iterations, history, times and phases of both runs) with the refined
    iterate when it converged, else Algorithm 1's iterate and the refinement's reason."""
    s = problem.settings
    fix = mode_fix(problem, problem.layout.unpack(res.z), s.refine_min_load)
    rp = build_problem(problem.task, s, problem.model, modes=fix)
    t0 = time.perf_counter()
    rp.warmup(res.z)
    compile_s = time.perf_counter() - t0
    limit = 0.0
    if s.time_limit_s > 0:
        limit = max(s.time_limit_s - res.solve_time_s, 1e-3)
    ps = s.scp().replace(delta0=res.delta, fixed_delta=True, time_limit_s=limit,
                         max_iterations=int(s.refine_max_iterations),
                         eps_px=float(s.refine_eps_px or s.eps_px))
    r2 = scp.solve(rp, res.z, ps, callback=scp.renumbered(callback, res.iterations),
                   should_stop=should_stop)
    used = r2.status == Outcome.CONVERGED
    combined = scp.chain(res, r2, used, label='mode-fixed refinement')
    return combined, Refinement(status=r2.status, message=r2.message,
                                iterations=r2.iterations, modes=tuple(fix.describe()),
                                used=used), compile_s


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
    """Compile (or load from JAX's persistent cache) every kernel a solve of ``robot`` uses, for
    each terrain kind, so that the first real goal pays no compile time. Returns seconds spent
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
            problem.linearize(z0, settings.delta0)
            if settings.refine_modes:      # the refinement's kernel (with the stance rows)
                free = ModeFix.free(problem.N - 1, model.n_contacts)
                build_problem(task, settings, model, modes=free).linearize(z0, settings.delta0)
            sol = problem.layout.unpack(z0)
            plan_from_solution(problem, sol)
            verify(problem, sol)
        except Exception as exc:
            exc.add_note(f'while preloading {robot} on {kind} terrain')
            raise
        spent[kind] = time.perf_counter() - t0
    return spent
