"""Warm starts from earlier plans: a plan cache (LRU), its distance, library loading, and the
iterate a solve starts from.

A :class:`PlanCache` keeps the last valid plans (:class:`~ciscvx_core.plan.Plan`), each as a
:class:`CacheEntry` keyed by robot and terrain kind, with the start state and the reached final
state of its plan. :meth:`PlanCache.nearest` returns the entry of a task's robot and terrain kind
whose start and goal are nearest in the scaled distance of :func:`task_distance`, or None when
none lies within the cache's radius. The planner node fills one cache with every valid plan it
serves (``plan_cache_size``, ``warm_start_radius``) and with the valid goals of a gait library
(``plan_library``, :meth:`PlanCache.load_library`); ``python -m ciscvx_core solve --warm-start
DIR`` reads one the same way.

A warm start (:class:`WarmStart`: the plan and the name of where it came from) enters
``pipeline.solve`` as a stored iterate (:func:`iterate_from_plan`: the plan's node states,
first-order-hold controls, dilations and impulses, exactly those of the solve that made it when
the node count agrees) straight into Algorithm 1's δ_min tail (:func:`warm_settings`), so the
contact modes it carries can be held by the mode-fixed refinement after a few iterations. The
plan that comes out faces the same convergence test and continuous-time verification as one from
the naive guess. docs/solver.md ("Warm starts") gives the measurements behind that choice.
"""
import collections
import json
import os
import threading
from dataclasses import dataclass, field

import numpy as np

#: ``SolveResult.warm_start`` / ``SolveStats.warm_start`` of a solve from the naive guess
NAIVE = 'naive'

#: s: the velocity differences of :func:`task_distance` count as the displacement over this time
VELOCITY_TIME_S = 0.1

#: default radius of :class:`PlanCache` (scaled distance, :func:`task_distance`; ~ m)
DEFAULT_RADIUS = 0.25

#: default size of the planner's cache (``plan_cache_size``)
DEFAULT_SIZE = 32

#: the warm start's entry into Algorithm 1: δ_0 = ``WARM_DELTA_RATIO`` · δ_min (the tail), and
#: the early refinement after ``WARM_REFINE_AFTER_STABLE`` iterates of unchanged contact modes
WARM_DELTA_RATIO = 2.0
WARM_REFINE_AFTER_STABLE = 3


@dataclass(frozen=True, eq=False)
class CacheEntry:
    """One cached plan.

    ``source``: the request id (or library goal id, or directory) it came from; ``robot`` and
    ``terrain_kind`` the key; ``start_qpos (nq_mj,)``, ``start_qvel (nv_mj,)``: the plan's first
    state; ``end_qpos``, ``end_qvel``: its last (the goal it reached); ``amplitude``,
    ``wavelength``: the terrain's (m); ``nodes``: N of its plan (``len(t_nodes)``); ``plan``:
    the :class:`~ciscvx_core.plan.Plan`.
    """

    source: str
    robot: str
    terrain_kind: str
    start_qpos: np.ndarray
    start_qvel: np.ndarray
    end_qpos: np.ndarray
    end_qvel: np.ndarray
    amplitude: float
    wavelength: float
    nodes: int = 0
    plan: object = field(repr=False, default=None)

    @classmethod
    def of_plan(cls, source, plan):
        """The entry of ``plan`` (a ``Plan`` with ``qpos``/``qvel`` on its fine grid)."""
        qpos, qvel = np.asarray(plan.qpos, dtype=float), np.asarray(plan.qvel, dtype=float)
        terrain = plan.terrain
        return cls(source=str(source), robot=str(plan.robot),
                   terrain_kind=str(getattr(terrain, 'kind', 'flat')),
                   start_qpos=qpos[0].copy(), start_qvel=qvel[0].copy(),
                   end_qpos=qpos[-1].copy(), end_qvel=qvel[-1].copy(),
                   amplitude=float(getattr(terrain, 'amplitude', 0.0) or 0.0),
                   wavelength=float(getattr(terrain, 'wavelength', 0.0) or 0.0),
                   nodes=0 if plan.t_nodes is None else len(plan.t_nodes), plan=plan)


@dataclass(frozen=True, eq=False)
class WarmStart:
    """What ``pipeline.solve(..., warm_start=)`` starts from: ``plan`` (a ``Plan``),
    ``source``, the name the result reports (``SolveResult.warm_start``), ``distance`` (of
    :func:`task_distance`, NaN when unknown) and ``how`` it enters the solve (one of
    :data:`HOWS`, see :func:`prepare`; the default is the measured best)."""

    source: str
    plan: object
    distance: float = float('nan')
    how: str = 'iterate-tail'

    @classmethod
    def of_entry(cls, entry, distance=float('nan'), how='iterate-tail'):
        return cls(source=entry.source, plan=entry.plan, distance=float(distance), how=how)


def task_distance(task, entry):
    """The scaled distance between ``task`` (a ``Task``) and a :class:`CacheEntry`, ~ m.

    ``d = sqrt(Σ Δqpos² + Σ (T_v Δqvel)²)`` over the start state (every coordinate) and the
    goal's constrained coordinates (those not NaN in ``goal_qpos``/``goal_qvel``, compared with
    the plan's final state), plus, off flat ground, the terrain's amplitude and wavelength
    differences (m).
    Positions are in MuJoCo units (m for slides, rad for hinges: a radian counts as a metre);
    velocities count as the displacement over ``T_v`` = :data:`VELOCITY_TIME_S`. Infinite for
    another robot or terrain kind, or a coordinate count that differs.
    """
    if task.robot != entry.robot or task.terrain.kind != entry.terrain_kind:
        return float('inf')
    parts = []
    for now, then, scale in ((task.initial_qpos, entry.start_qpos, 1.0),
                             (task.initial_qvel, entry.start_qvel, VELOCITY_TIME_S),
                             (task.goal_qpos, entry.end_qpos, 1.0),
                             (task.goal_qvel, entry.end_qvel, VELOCITY_TIME_S)):
        now, then = np.asarray(now, dtype=float), np.asarray(then, dtype=float)
        if now.shape != then.shape:
            return float('inf')
        free = np.isnan(now)
        parts.append(scale * np.where(free, 0.0, now - then))
    if task.terrain.kind != 'flat':
        parts.append([float(task.terrain.amplitude) - entry.amplitude,
                      float(task.terrain.wavelength) - entry.wavelength])
    return float(np.sqrt(sum(float(np.sum(np.square(p))) for p in parts)))


class PlanCache:
    """The last ``size`` valid plans the planner served (least recently used first out;
    ``size`` 0 turns that off), plus the plans of a gait library (:meth:`load_library`), which
    stay. ``radius``: the largest :func:`task_distance` of a warm start. Thread-safe (one
    lock)."""

    def __init__(self, size=DEFAULT_SIZE, radius=DEFAULT_RADIUS):
        self._lock = threading.Lock()
        self._entries = collections.OrderedDict()     # source -> CacheEntry, oldest first
        self._library = {}                            # goal id -> CacheEntry (never evicted)
        self.size, self.radius = 0, 0.0
        self.configure(size, radius)

    def configure(self, size=None, radius=None):
        """Change the size (evicting the least recently used beyond it) or the radius."""
        with self._lock:
            if size is not None:
                if int(size) < 0:
                    raise ValueError(f'plan cache size must be >= 0, got {size}')
                self.size = int(size)
            if radius is not None:
                if not float(radius) >= 0:
                    raise ValueError(f'warm start radius must be >= 0, got {radius}')
                self.radius = float(radius)
            self._evict()

    def _evict(self):
        while len(self._entries) > self.size:
            self._entries.popitem(last=False)

    def __len__(self):
        with self._lock:
            return len(self._entries) + len(self._library)

    def entries(self):
        """The cached entries, least recently used first, then the library's."""
        with self._lock:
            return list(self._entries.values()) + list(self._library.values())

    def add(self, source, plan):
        """Keep ``plan`` (a valid plan) under ``source``; a source already cached is replaced.
        Returns the :class:`CacheEntry`, or None when the cache is off (``size`` 0)."""
        if self.size <= 0:
            return None
        entry = CacheEntry.of_plan(source, plan)
        with self._lock:
            self._entries.pop(entry.source, None)
            self._entries[entry.source] = entry
            self._evict()
        return entry

    def add_result(self, source, result):
        """Keep a ``pipeline.SolveResult``'s plan when it is valid; returns the entry or None."""
        if not result.valid:
            return None
        return self.add(source, result.plan)

    def nearest(self, task, radius=None, nodes=None):
        """The :class:`CacheEntry` of ``task``'s robot and terrain kind nearest to it
        (:func:`task_distance`; with ``nodes``, only plans of that many nodes, the ones whose
        iterate a solve can start from), or None when none is within ``radius`` (default: the
        cache's). A cached entry found becomes the most recently used."""
        found = self.match(task, radius, nodes)
        return None if found is None else found[0]

    def match(self, task, radius=None, nodes=None):
        """``(entry, distance)`` of :meth:`nearest`, or None."""
        radius = self.radius if radius is None else float(radius)
        with self._lock:
            candidates = list(self._entries.values()) + list(self._library.values())
            best = None
            for i, e in enumerate(candidates):
                if nodes is not None and e.nodes != int(nodes):
                    continue
                d = task_distance(task, e)
                if best is None or d < best[0]:
                    best = (d, e)
            if best is None or not best[0] <= radius:
                return None
            if best[1].source in self._entries and self._entries[best[1].source] is best[1]:
                self._entries.move_to_end(best[1].source)
            return best[1], best[0]

    def warm_start(self, task, radius=None, nodes=None):
        """The :class:`WarmStart` of :meth:`nearest`, or None."""
        found = self.match(task, radius, nodes)
        return None if found is None else WarmStart.of_entry(*found)

    def load_library(self, directory):
        """Add the valid goals of a gait library (``DIR/index.json`` of ``ciscvx_core batch``:
        ``{"goals": [{"id", "valid", "solution", ...}]}``, ``solution`` relative to DIR) under
        their goal ids, whatever the size (library entries are never evicted). Returns
        ``(added, skipped)``: the number added and ``(id, why)`` of each valid goal whose
        solution could not be read. Raises ValueError when ``DIR/index.json`` is missing or
        malformed."""
        plans, skipped = read_library(directory)
        with self._lock:
            for source, plan in plans:
                self._library[source] = CacheEntry.of_plan(source, plan)
        return len(plans), skipped


def read_library(directory):
    """``([(goal id, Plan)], [(goal id, why skipped)])`` of the valid goals of a library
    directory (``index.json``); ValueError when the index cannot be read."""
    from .io.outputs import read_npz
    path = os.path.join(os.fspath(directory), 'index.json')
    try:
        with open(path) as f:
            goals = json.load(f)['goals']
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f'cannot read the plan library {path}: {exc}') from None
    if not isinstance(goals, list):
        raise ValueError(f'plan library {path}: "goals" is not a list')
    plans, skipped = [], []
    for goal in goals:
        if not isinstance(goal, dict) or not goal.get('valid') or not goal.get('solution'):
            continue
        gid = str(goal.get('id', ''))
        try:
            plans.append((gid, read_npz(os.path.join(os.fspath(directory),
                                                     str(goal['solution'])))))
        except (OSError, ValueError, KeyError) as exc:
            skipped.append((gid, str(exc)))
    return plans, skipped


def is_library(directory):
    """True when ``directory`` holds a library's ``index.json``."""
    return os.path.isfile(os.path.join(os.fspath(directory), 'index.json'))


def warm_start_from_dir(directory, task=None, nodes=None):
    """The :class:`WarmStart` of ``ciscvx_core solve --warm-start DIR``: DIR's ``solution.npz``
    (an earlier solve; ``source`` is DIR), or, when DIR is a library (``index.json``), its valid
    entry nearest to ``task`` (any distance; another robot or terrain kind never; with
    ``nodes``, a plan of that node count when there is one). Raises ValueError when there is
    none."""
    from .io.outputs import read_npz
    directory = os.fspath(directory)
    if is_library(directory):
        cache = PlanCache(size=0, radius=float('inf'))
        cache.load_library(directory)
        found = None if task is None else (
            (nodes is not None and cache.match(task, nodes=nodes)) or cache.match(task))
        if found is None:
            raise ValueError(f'plan library {directory} has no valid plan of this robot and '
                             f'terrain kind')
        return WarmStart.of_entry(*found)
    path = os.path.join(directory, 'solution.npz')
    if not os.path.isfile(path):
        raise ValueError(f'--warm-start {directory}: neither solution.npz nor index.json there')
    plan = read_npz(path)
    if task is not None and plan.robot != task.robot:
        raise ValueError(f'--warm-start {directory}: the plan is for {plan.robot}, the task for '
                         f'{task.robot}')
    entry = CacheEntry.of_plan(directory, plan)
    return WarmStart.of_entry(entry, task_distance(task, entry) if task is not None
                              else float('nan'))


# ---------------------------------------------------------------------------------------------
# the iterate a warm start begins from

def reference_from_plan(plan):
    """The :class:`~.transcription.reference.ReferenceMotion` of ``plan``'s fine grid (a
    pre-impact copy of a node is dropped, so ``t`` increases strictly); contact where the normal
    force is positive."""
    from .transcription.reference import ReferenceMotion
    t = np.asarray(plan.t, dtype=float)
    keep = np.concatenate([np.diff(t) > 0, [True]])
    force = None if plan.contact_force is None else np.asarray(plan.contact_force)[keep]
    return ReferenceMotion(t=t[keep], qpos=np.asarray(plan.qpos)[keep],
                           qvel=np.asarray(plan.qvel)[keep],
                           tau=None if plan.tau is None else np.asarray(plan.tau)[keep],
                           contact=None if force is None else force[:, :, 1] > 0)


def _fine_index(plan, N):
    """Indices into the fine grid of ``plan`` (``trajectory.fine_trajectory``'s order): per
    node its pre- and post-impact point ``(N,)`` each, per interval its first and last RK point
    before the end ``(N−1,)`` each, and the substeps; None when the grid does not have that
    structure for N nodes."""
    M = len(plan.t)
    imp = np.asarray(plan.impact, dtype=bool).reshape(N, -1).any(axis=1)
    extra = int(imp[1:N - 1].sum()) + int(imp[-1])
    if (M - 1 - extra) % (N - 1):
        return None
    s = (M - 1 - extra) // (N - 1)
    if s < 1:
        return None
    pre, post, first, last = np.zeros(N, int), np.zeros(N, int), np.zeros(N - 1, int), \
        np.zeros(N - 1, int)
    i = 0
    for k in range(N - 1):
        if k > 0 and imp[k]:
            pre[k], i = i, i + 1
        elif k > 0:
            pre[k] = i
        post[k], first[k], last[k] = i, i, i + s - 1
        i += s
    pre[-1] = post[-1] = i
    if imp[-1]:
        post[-1] = i + 1
    if post[-1] != M - 1:
        return None
    return pre, post, first, last, s, imp


def iterate_from_plan(problem, plan):
    """The SCP iterate z (physical, ``layout.pack``) of ``plan`` for ``problem``: node states
    ``Xm``/``Xp`` (pre/post impact) from the fine grid at the nodes, the first-order-hold
    controls ``U (N−1, 2, nu)`` (τ, φ, γ at each interval's ends: the end value from the last RK
    point, u(1−1/s) = U₀/s + (1−1/s) U₁), the dilations ``S = diff(t_nodes)`` (scaled into the
    task's horizon) and the impulses ``Phi``; ``Gam`` zero. The first node is the task's initial
    state and the auxiliary states are integrated afresh, as in ``initial_guess``.

    For the plan of a solve with the same node count this is that solve's iterate (up to the
    re-integration of each interval from its post-impact node). None for a plan of another node
    count, or one that lacks the arrays or the grid structure (e.g. read from a message).
    """
    from . import dynamics as dyn
    model, task, N = problem.model, problem.task, problem.N
    t_nodes = None if plan.t_nodes is None else np.asarray(plan.t_nodes, dtype=float)
    idx = None
    if (t_nodes is not None and len(t_nodes) == N and plan.impact is not None
            and plan.tau is not None and plan.contact_force is not None
            and plan.gamma is not None and plan.contact_impulse is not None):
        idx = _fine_index(plan, N)
    if idx is None:
        return None
    pre, post, first, last, s, imp = idx
    nc, na = model.n_contacts, model.n_act
    u = np.concatenate([np.asarray(plan.tau, dtype=float).reshape(len(plan.t), na),
                        np.asarray(plan.contact_force, dtype=float).reshape(len(plan.t), 2 * nc),
                        np.asarray(plan.gamma, dtype=float).reshape(len(plan.t), nc)], axis=1)
    U = np.zeros((N - 1, 2, model.nu))
    U[:, 0] = u[first]
    if s > 1:
        U[:, 1] = (s * u[last] - U[:, 0]) / (s - 1)
    else:
        U[:, 1] = u[np.minimum(last + 1, len(plan.t) - 1)]
    U[-1, 1] = u[pre[-1]]                              # the end point carries U_{N-1,1}
    for k in range(1, N - 1):
        if imp[k]:                                     # the pre-impact copy carries U_{k-1,1}
            U[k - 1, 1] = u[pre[k]]
    lo, hi = model.tau_min, model.tau_max
    U[:, :, :na] = np.clip(U[:, :, :na], lo, hi)
    S = np.diff(t_nodes)
    S = np.maximum(S, 1e-6) * np.clip(np.sum(S), task.t_min, task.t_max) / np.sum(S)
    qpos, qvel = np.asarray(plan.qpos, dtype=float), np.asarray(plan.qvel, dtype=float)

    def state(i):
        return np.concatenate([np.asarray(a) for a in dyn.from_mujoco(model, qpos[i], qvel[i])])

    xm = np.array([state(i) for i in pre])
    xp = np.array([state(i) if i != j else xm[k] for k, (i, j) in enumerate(zip(post, pre))])
    xm[0] = problem.x_init
    if not imp[0]:
        xp[0] = problem.x_init
    ny = problem.aug.ny
    Xm = np.concatenate([xm, np.zeros((N, ny))], axis=1)
    Xp = np.concatenate([xp, np.zeros((N, ny))], axis=1)
    dy = np.asarray(problem.kernels.aux_increments(problem.params, Xp[:-1], U, S))
    Xm[1:, problem.aug.nx:] = np.cumsum(dy, axis=0)
    Xp[1:, problem.aug.nx:] = Xm[1:, problem.aug.nx:]
    Phi = np.asarray(plan.contact_impulse, dtype=float).reshape(N, nc, 2)
    return problem.layout.pack(dict(Xm=Xm, Xp=Xp, U=U, S=S, Phi=Phi, Gam=np.zeros((N, nc))))


#: how a :class:`WarmStart` enters the solve (``WarmStart.how``): the stored iterate or the
#: plan as a ``ReferenceMotion``, each into Algorithm 1's tail or from its δ_0
HOWS = ('iterate-tail', 'iterate', 'reference-tail', 'reference')


def prepare(warm, task, settings, model=None):
    """``(problem, z0, settings, source)`` of a solve of ``task`` warm-started from ``warm`` (a
    :class:`WarmStart`): ``warm.how`` 'iterate…' starts from :func:`iterate_from_plan`,
    'reference…' from ``initial_guess(reference=reference_from_plan(plan))``; '…-tail' with
    :func:`warm_settings`, else with ``settings`` as given. ``source`` is ``warm.source``, or
    :data:`NAIVE` when the plan's iterate does not fit the problem (another node count): the
    solve then starts from the naive guess with ``settings`` (a reference start into the tail
    found worse plans, docs/solver.md). Raises ValueError for a plan of another robot."""
    from .pipeline import build_problem
    if warm.how not in HOWS:
        raise ValueError(f'warm start: unknown entry {warm.how!r} (one of {", ".join(HOWS)})')
    if warm.plan.robot != task.robot:
        raise ValueError(f'warm start {warm.source}: the plan is for {warm.plan.robot}, the '
                         f'task for {task.robot}')
    run_settings = warm_settings(settings) if warm.how.endswith('-tail') else settings
    problem = build_problem(task, run_settings, model)
    if warm.how.startswith('iterate'):
        z0 = iterate_from_plan(problem, warm.plan)
        if z0 is None:
            problem = build_problem(task, settings, problem.model)
            return problem, problem.initial_guess(), settings, NAIVE
    else:
        z0 = problem.initial_guess(reference=reference_from_plan(warm.plan))
    return problem, z0, run_settings, warm.source


def warm_settings(settings, delta_ratio=None, refine_after_stable=None):
    """The settings of a warm-started solve: Algorithm 1 starts in its tail, at δ_0 =
    ``delta_ratio`` · δ_min (clipped into (δ_min, δ_0]), and, when the early refinement is on
    (``refine_after_stable`` > 0), enters the mode-fixed refinement once the contact modes have
    stood for ``refine_after_stable`` iterates (defaults: :data:`WARM_DELTA_RATIO`,
    :data:`WARM_REFINE_AFTER_STABLE`). Every tolerance is the same."""
    delta_ratio = WARM_DELTA_RATIO if delta_ratio is None else delta_ratio
    if refine_after_stable is None:
        refine_after_stable = WARM_REFINE_AFTER_STABLE
    delta0 = min(settings.delta0, max(delta_ratio, 1.0 + 1e-9) * settings.delta_min)
    changes = dict(delta0=delta0)
    if settings.refine_after_stable > 0 and refine_after_stable:
        changes['refine_after_stable'] = int(refine_after_stable)
    return settings.replace(**changes)
