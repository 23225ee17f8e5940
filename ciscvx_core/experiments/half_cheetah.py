"""HalfCheetah study (paper Sec. VI-C, Fig. 4): a CI-SCvx plan tracked by predictive sampling vs
a standalone predictive-sampling baseline, both scored by Gymnasium's ``HalfCheetah-v5``.

::

    python -m ciscvx_core.experiments.half_cheetah --out DIR [--plan solution.npz] [--quick]

1. CI-SCvx: ``pipeline.solve`` on ``config/half_cheetah_flat.yaml`` (or ``--plan`` a
   ``solution.npz`` of an earlier ``ciscvx_core solve``, its ``summary.json`` beside it);
2. tracking in closed loop on the real env, one control per env step (50 ms): by default
   (``--tracker mpc``) receding-horizon iLQR (:class:`~ciscvx_core.control.ilqr.ILQRTracker`)
   on the env's own model, each control held over the env's 5 physics steps; ``--tracker ps``
   is :class:`~.predictive_sampling.PlanTracker` (LQR-style objective on the plan);
3. baseline: predictive sampling with the standalone reward
   (:class:`~.cheetah_env.BaselineObjective`), same horizon, same env seeds;
4. a sweep of the baseline's noise scale and control-cost weight (distance–torque trade-off) and
   the CI-SCvx result placed on it;
5. ``DIR/cheetah.json`` (contract: ``{"ci_scvx_tracked": {...}, "ps_baseline": {...}}``),
   ``DIR/rollouts.npz``, ``DIR/cheetah.html`` (Plotly) and ``DIR/cheetah_frames.png``
   (MUJOCO_GL=egl).

A plan that did not converge is never reported as the CI-SCvx result: ``ci_scvx_tracked`` then
carries its status, null metrics, and the tracking of the best iterate under
``unconverged_best_iterate``, labelled as such.
"""
import os

os.environ.setdefault('MUJOCO_GL', 'egl')    # headless rendering; must precede importing mujoco

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from . import cheetah_env as ce  # noqa: E402
from ..control.ilqr import ILQRTracker, MPCConfig  # noqa: E402
from ..control.predictive_sampling import (PlanReference, PlanTracker,  # noqa: E402
                                           PredictiveSampler, SamplerConfig)

DURATION_S = 3.2
FRAME_SKIP = 5                                   # HalfCheetah-v5
TASK_FILE = 'half_cheetah_flat.yaml'
# Predictive-sampling parameters (documented in the experiments README): one budget for both
# uses, so that the comparison is between objectives, not budgets: 256 samples, 1.0 s horizon
# (20 env steps), 8 cubic knots; knot noise (of the half control range) 0.5 for the baseline,
# 0.25 for tracking (with 0.3 s and 64 samples the tracker lost the plan, see the README).
SAMPLER = dict(n_samples=256, horizon_s=1.0, n_knots=8, spline='cubic')
BASELINE_SAMPLER = dict(SAMPLER, noise=0.5)
TRACKING_SAMPLER = dict(SAMPLER, noise=0.25)
SWEEP_NOISE = (0.1, 0.25, 0.5, 0.75, 1.0)
SWEEP_CTRL = (0.1, 0.4, 0.6, 0.7, 0.75, 0.8, 0.9, 1.0)
# iLQR tracking at the env's control period: 0.5 s horizon (10 env steps), a solve at every env
# step (the env's 50 ms step is ten times the replay tracker's), three iterations per solve.
MPC_TRACKING = dict(frame_skip=FRAME_SKIP, horizon_s=0.5, replan_steps=1, iterations=3,
                    first_iterations=6)
INIT_TOLERANCE = 0.1         # a warm start's distance is within 10 % of the goal distance
WARM_START_RULE = ('the least-torque fall-free baseline run (over the sweep\'s settings and '
                   f'seeds) whose distance is within {100 * INIT_TOLERANCE:g} % of the goal '
                   'distance, else the run closest to it')
METRIC_KEYS = ('env_reward', 'torque_cost', 'distance_m', 'max_abs_pitch', 'min_height', 'falls')
NOT_CONVERGED_LABEL = ('NOT CONVERGED: tracking of the best SCP iterate of an unconverged '
                       'CI-SCvx solve; not a CI-SCvx result')


def default_task():
    """``config/half_cheetah_flat.yaml`` of the current directory, else of the working tree this
    module lies in. Raises ``FileNotFoundError`` (naming both places and ``--task``) when neither
    exists, e.g. for an installed package run outside the repository."""
    here = os.path.join(os.getcwd(), 'config', TASK_FILE)
    repo = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
        os.path.abspath(__file__)))), 'config', TASK_FILE)
    places = list(dict.fromkeys((here, repo)))
    for path in places:
        if os.path.isfile(path):
            return path
    raise FileNotFoundError(
        f'no task file {TASK_FILE} (looked for {" and ".join(places)}); run from the '
        f'repository root or pass --task PATH (an installed package ships it as '
        f'<prefix>/share/ciscvx_ros/config/{TASK_FILE})')


def log(msg):
    print(msg, file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------------------------
# Closed-loop runs
# ------------------------------------------------------------------------------------------------
def _closed_loop(controller_fn, seed, duration_s):
    times = []

    def ctrl(state, data):
        t0 = time.perf_counter()
        a = controller_fn(state, data)
        times.append(time.perf_counter() - t0)
        return a

    t0 = time.perf_counter()
    actions, rewards = ce.run_closed_loop(ctrl, seed, duration_s)
    wall = time.perf_counter() - t0
    metrics, trace = ce.evaluate_actions(actions, seed)
    metrics['replay_reward_diff'] = abs(metrics['env_reward'] - float(np.sum(rewards)))
    metrics['timing'] = dict(wall_s=wall, plan_ms_mean=1e3 * float(np.mean(times)),
                             plan_ms_max=1e3 * float(np.max(times)))
    return metrics, trace


def run_baseline(model, seed, weights=ce.BaselineWeights(), sampler=None,
                 duration_s=DURATION_S, nthread=1):
    """The standalone predictive-sampling baseline from ``env.reset(seed)`` (the perturbation
    seed is the env seed). Returns ``(metrics, trace)``."""
    cfg = SamplerConfig(frame_skip=FRAME_SKIP, seed=seed, nthread=nthread,
                        **(sampler or BASELINE_SAMPLER))
    with PredictiveSampler(model, ce.BaselineObjective(model, weights), cfg) as ps:
        metrics, trace = _closed_loop(
            lambda s, d: ps.plan(s, warmstart=d.qacc_warmstart).action, seed, duration_s)
    metrics.update(sampler=cfg.as_dict(), reward_weights=weights.as_dict())
    return metrics, trace


def run_tracking(model, plan, seed, sampler=None, weights=None, duration_s=DURATION_S,
                 nthread=1):
    """Predictive-sampling tracking of ``plan`` (a ``ciscvx_core.plan.Plan``) from
    ``env.reset(seed)``. Returns ``(metrics, trace)``; metrics include the RMS state error to
    the plan at the env steps."""
    cfg = SamplerConfig(frame_skip=FRAME_SKIP, seed=seed, nthread=nthread,
                        **(sampler or TRACKING_SAMPLER))
    ref = PlanReference(plan)
    tracker = PlanTracker(model, ref, cfg, weights=weights)
    try:
        metrics, trace = _closed_loop(lambda s, d: tracker.control(s, d.qacc_warmstart),
                                      seed, duration_s)
    finally:
        tracker.close()
    _tracking_errors(metrics, trace, ref, duration_s, model.actuator_gear[:, 0])
    w = tracker.objective.weights
    metrics.update(sampler=cfg.as_dict(), tracking_weights=dict(
        qpos=list(w.qpos), qvel=list(w.qvel), torque=list(w.torque), terminal=w.terminal))
    return metrics, trace


def run_mpc_tracking(model, plan, seed, config=None, duration_s=DURATION_S):
    """Receding-horizon iLQR tracking of ``plan`` from ``env.reset(seed)`` on ``model`` (the
    env's MJCF, so derivatives and rollouts are the env's own dynamics), one control per env
    step held over its ``FRAME_SKIP`` physics steps. Returns ``(metrics, trace)`` like
    :func:`run_tracking`, with the tracker's settings and counters under ``mpc``."""
    cfg = config or MPCConfig(**MPC_TRACKING)
    tracker = ILQRTracker(model, plan, cfg)
    metrics, trace = _closed_loop(lambda s, d: tracker.control(d), seed, duration_s)
    _tracking_errors(metrics, trace, PlanReference(plan), duration_s,
                     model.actuator_gear[:, 0])
    metrics['mpc'] = dict(config={k: getattr(cfg, k) for k in cfg.__dataclass_fields__},
                          solves=tracker.solves, iterations=tracker.iterations,
                          accepted=tracker.accepted, compute_time_s=tracker.compute_time_s,
                          cost_weights=dict(qpos=list(tracker.cost.qpos),
                                            qvel=list(tracker.cost.qvel),
                                            torque=list(tracker.cost.torque)))
    return metrics, trace


def _tracking_errors(metrics, trace, ref, duration_s, gear):
    """RMS state error to the plan at the env steps, and the executed against the planned torque
    cost over the env steps that start within the plan's duration (Σ_k Σ_j τ_kj² dt, the plan's
    τ sampled at the step starts, the executed one ``gear · action`` held over the step)."""
    err = trace['qpos'] - ref.at(trace['t'])['qpos']
    dt = float(metrics['dt'])
    t = trace['t'][:-1]
    inside = t < ref.duration - 1e-9
    tau_exec = np.asarray(metrics['actions']) * gear
    exec_cost = float(np.sum(tau_exec[inside] ** 2) * dt)
    plan_cost = float(np.sum(ref.at(t[inside])['tau'] ** 2) * dt)
    metrics['tracking'] = dict(
        rms_qpos=[float(v) for v in np.sqrt(np.mean(err ** 2, axis=0))],
        rms_root_x_m=float(np.sqrt(np.mean(err[:, 0] ** 2))),
        final_root_x_error_m=float(err[-1, 0]),
        plan_distance_m=float(ref.at([duration_s])['qpos'][0, 0] - ref.at([0.0])['qpos'][0, 0]),
        plan_duration_s=float(ref.duration),
        torque_executed_during_plan=exec_cost, torque_planned=plan_cost,
        torque_ratio=exec_cost / plan_cost if plan_cost > 0 else None)


# ------------------------------------------------------------------------------------------------
# CI-SCvx plan
# ------------------------------------------------------------------------------------------------
def reference_from_rollout(model, trace, actions, goal_x=None):
    """A :class:`~ciscvx_core.transcription.reference.ReferenceMotion` (warm start of the solve)
    from an env rollout: ``trace`` of :func:`~.cheetah_env.evaluate_actions` (states at the env
    steps, foot clearances after each step), ``actions`` its (n, na) actions (torques
    ``gear·a``, held over each step), feet on the ground where their clearance is below 1 cm.
    With ``goal_x`` the root's forward displacement is scaled to end there (a guess only: the
    solve re-decides every state)."""
    from ..transcription.reference import ReferenceMotion
    qpos, qvel = np.array(trace['qpos'], dtype=float), np.array(trace['qvel'], dtype=float)
    acts = np.asarray(actions, dtype=float)
    tau = model.actuator_gear * np.concatenate([acts, acts[-1:]], axis=0)
    clear = np.asarray(trace['foot_clearance'], dtype=float)
    contact = np.concatenate([np.zeros((1, clear.shape[1]), bool), clear < 0.01], axis=0)
    order = [list(ce.FEET).index(n) for n in model.contact_names]
    ix, vx = int(model.root_qposadr[0]), int(model.root_dofadr[0])
    if goal_x is not None:
        dist = qpos[-1, ix] - qpos[0, ix]
        if dist > 1e-3:
            scale = (goal_x - qpos[0, ix]) / dist
            qpos[:, ix] = qpos[0, ix] + scale * (qpos[:, ix] - qpos[0, ix])
            qvel[:, vx] *= scale
    return ReferenceMotion(t=np.asarray(trace['t'], dtype=float), qpos=qpos, qvel=qvel,
                           tau=tau, contact=contact[:, order])


def task_distance(task_path):
    """Forward distance (m) the task's goal asks for: goal root x minus initial root x."""
    from .. import pipeline
    from ..io.tasks import load_task_file
    task, _, model = load_task_file(task_path, pipeline.robot_model)
    i = int(model.root_qposadr[0])
    gx = float(task.goal_qpos[i])
    if not np.isfinite(gx):
        raise ValueError(f'{task_path}: the goal does not fix the forward position')
    return gx - float(task.initial_qpos[i])


def pick_warm_start(runs, goal_distance, tolerance=INIT_TOLERANCE):
    """The key of the baseline run to warm-start the solve from (``WARM_START_RULE``).

    ``runs``: {(noise, ctrl, seed): (metrics, trace)}. Among the runs without a fall whose
    distance is within ``tolerance`` (relative) of ``goal_distance``, the one with the least
    torque cost (its travel is scaled to the goal by :func:`reference_from_rollout`, so it should
    not be far off); when there is none, the run whose distance is closest to the goal.
    """
    if not runs:
        raise ValueError('no baseline run to warm-start from')
    ok = [k for k, (m, _) in runs.items()
          if m['falls'] == 0 and abs(m['distance_m'] - goal_distance)
          <= tolerance * abs(goal_distance)]
    if ok:
        return min(ok, key=lambda k: (runs[k][0]['torque_cost'], k))
    return min(runs, key=lambda k: (abs(runs[k][0]['distance_m'] - goal_distance), k))


def solve_plan(task_path, max_iterations=None, time_limit_s=None, init_rollout=None):
    """Solve the task with CI-SCvx, from the naive guess or, with ``init_rollout`` = ``(trace,
    actions)`` of an env rollout, warm-started from it (:func:`reference_from_rollout`, scaled
    to the task's forward goal). Returns ``(info, plan)``: ``info`` the solve summary (status,
    valid, …), ``plan`` the ``Plan`` of the returned (best) iterate."""
    from .. import pipeline
    from ..io.tasks import load_task_file
    task, settings, model = load_task_file(task_path, pipeline.robot_model)
    reference = None
    if init_rollout is not None:
        gx = task.goal_qpos[int(model.root_qposadr[0])]
        reference = reference_from_rollout(model, *init_rollout,
                                           goal_x=None if np.isnan(gx) else float(gx))
    overrides = {}
    if max_iterations:
        overrides['max_iterations'] = int(max_iterations)
    if time_limit_s:
        overrides['time_limit_s'] = float(time_limit_s)
    settings = settings.replace(**overrides) if overrides else settings

    def progress(rec):
        if rec.iteration % 25 == 0:
            log(f'  CI-SCvx iteration {rec.iteration}: delta={rec.delta:.3g} '
                f'J_px={rec.J_px:.3g} J_ep={rec.J_ep:.3g} violation={rec.violation:.3g} '
                f'({rec.worst_row}) cost={rec.cost:.4g}')

    res = pipeline.solve(task, settings, model=model, callback=progress,
                         reference=reference)
    info = dict(status=str(res.status), valid=bool(res.valid), message=res.message,
                iterations=res.iterations, solve_time_s=res.solve_time_s,
                compile_time_s=res.compile_time_s, delta=res.delta, J_px=res.J_px,
                J_ep=res.J_ep, cost=res.cost, plan_torque_cost=res.torque_cost,
                final_time_s=res.final_time_s, verification=res.verification.as_dict(),
                task=os.path.abspath(task_path), settings_overrides=overrides,
                initialization=dict(kind='naive' if reference is None else 'rollout'))
    return info, res.plan


SOLVE_INFO = 'ci_scvx_solve.json'     # the study's solve summary, beside ci_scvx_solution.npz


def load_plan(npz_path):
    """``(info, Plan)`` of a ``solution.npz`` and, for its status, the ``summary.json`` of
    ``ciscvx_core solve`` beside it, or this study's ``ci_scvx_solve.json`` (the solve info of
    the run that wrote ``ci_scvx_solution.npz``)."""
    from ..io.outputs import read_npz
    plan = read_npz(npz_path)
    where = os.path.dirname(os.path.abspath(npz_path))
    summary = os.path.join(where, 'summary.json')
    info = dict(status='unknown', valid=False, plan=os.path.abspath(npz_path),
                message=f'no summary.json or {SOLVE_INFO} beside the plan: its status is '
                'unknown')
    study = os.path.join(where, SOLVE_INFO)
    if not os.path.exists(summary) and os.path.exists(study):
        with open(study) as f:
            info = dict(json.load(f), plan=os.path.abspath(npz_path))
    elif os.path.exists(summary):
        with open(summary) as f:
            s = json.load(f)
        info.update(status=s.get('status', 'unknown'), valid=bool(s.get('valid', False)),
                    message=s.get('message', ''), iterations=s.get('iterations'),
                    plan_torque_cost=s.get('torque_cost'), final_time_s=s.get('final_time_s'))
    return info, plan


# ------------------------------------------------------------------------------------------------
# Sweep and trade-off
# ------------------------------------------------------------------------------------------------
def summarize(runs):
    """Mean, std (over seeds) of each metric; ``falls`` summed."""
    out = {}
    for k in METRIC_KEYS:
        v = np.array([r[k] for r in runs], dtype=float)
        if k == 'falls':
            out['falls'] = int(v.sum())
        else:
            out[k] = float(v.mean())
            out[k + '_std'] = float(v.std())
    out['seeds'] = [r['seed'] for r in runs]
    out['plan_ms_mean'] = float(np.mean([r['timing']['plan_ms_mean'] for r in runs]))
    return out


def at_distance(curve, distance):
    """Baseline torque cost and env reward at ``distance`` by linear interpolation of the mean
    curve in distance (points sorted by distance); ``None`` outside the curve's range."""
    pts = sorted((c['distance_m'], c['torque_cost'], c['env_reward']) for c in curve)
    d = np.array([p[0] for p in pts])
    if distance is None or not (d[0] <= distance <= d[-1]):
        return dict(distance_m=distance, inside_curve=False, baseline_torque_cost=None,
                    baseline_env_reward=None, curve_distance_range=[float(d[0]), float(d[-1])])
    torque = float(np.interp(distance, d, [p[1] for p in pts]))
    reward = float(np.interp(distance, d, [p[2] for p in pts]))
    return dict(distance_m=distance, inside_curve=True, baseline_torque_cost=torque,
                baseline_env_reward=reward, curve_distance_range=[float(d[0]), float(d[-1])])


def place_on_curve(result, curve):
    """Where a tracked result lies against a baseline curve: the baseline's torque and env
    reward at the same distance, and the relative improvements (positive = CI-SCvx better)."""
    at = at_distance(curve, result['distance_m'])
    if at['inside_curve']:
        at['torque_improvement'] = 1.0 - result['torque_cost'] / at['baseline_torque_cost']
        base_r = at['baseline_env_reward']
        at['env_reward_improvement'] = (result['env_reward'] - base_r) / abs(base_r)
    at.update(torque_cost=result['torque_cost'], env_reward=result['env_reward'])
    return at


def _improvement(ours, base):
    """Relative improvements of ``ours`` over ``base`` (positive = ours better): env reward
    (higher is better) and torque cost (lower is better)."""
    return dict(env_reward_improvement=(ours['env_reward'] - base['env_reward'])
                / abs(base['env_reward']),
                torque_improvement=1.0 - ours['torque_cost'] / base['torque_cost'])


# ------------------------------------------------------------------------------------------------
# Command
# ------------------------------------------------------------------------------------------------
def _floats(s):
    return tuple(float(x) for x in s.split(',') if x.strip()) if s else ()


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog='python -m ciscvx_core.experiments.half_cheetah',
                                description=__doc__.split('\n\n')[0])
    p.add_argument('--out', required=True, help='output directory')
    p.add_argument('--task', default=None, help='CI-SCvx task file (default: '
                   'config/half_cheetah_flat.yaml of the current directory, else of the '
                   'repository)')
    p.add_argument('--plan', help='track this solution.npz instead of solving')
    p.add_argument('--no-solve', action='store_true', help='baseline only (no CI-SCvx)')
    p.add_argument('--tracker', choices=('mpc', 'ps'), default='mpc',
                   help='controller that tracks the plan on the env: receding-horizon iLQR on '
                   'the env\'s model at its 50 ms step (default) or predictive sampling')
    p.add_argument('--baseline', metavar='CHEETAH_JSON',
                   help='reuse the ps_baseline (headline runs and sweep) of an earlier '
                   'cheetah.json instead of re-running it; its seeds, duration and sweep must '
                   'be the ones asked for here (needs --plan or --init naive)')
    p.add_argument('--solve-iterations', type=int, default=0,
                   help='SCP iteration limit of the solve (default 0: the task file\'s '
                   'max_iterations)')
    p.add_argument('--solve-time-limit', type=float, default=0.0, help='s, 0 = none')
    p.add_argument('--init', choices=('rollout', 'naive'), default='rollout',
                   help='start the solve from a baseline run of the sweep (default; '
                   f'{WARM_START_RULE.replace("%", "%%")}) or from the naive guess of the '
                   'paper (Sec. VI)')
    p.add_argument('--seeds', default='0,1,2', help='env.reset seeds; the first is the '
                   'headline run')
    p.add_argument('--sweep-noise', default=','.join(map(str, SWEEP_NOISE)),
                   help='baseline knot-noise scales to sweep ("" = none)')
    p.add_argument('--sweep-ctrl', default=','.join(map(str, SWEEP_CTRL)),
                   help='baseline control-cost weights to sweep ("" = none)')
    p.add_argument('--samples', type=int, default=SAMPLER['n_samples'],
                   help='samples per replanning step of the baseline and the tracker')
    p.add_argument('--duration', type=float, default=DURATION_S)
    p.add_argument('--nthread', type=int, default=1, help='mujoco.rollout threads')
    p.add_argument('--quick', action='store_true',
                   help='one seed, 3 noise values, no ctrl sweep, 50 SCP iterations')
    p.add_argument('--no-figures', action='store_true')
    a = p.parse_args(argv)
    if not (a.plan or a.no_solve):            # the task file is read only to solve
        try:
            a.task = a.task or default_task()
        except FileNotFoundError as exc:
            p.error(str(exc))
        if not os.path.isfile(a.task):
            p.error(f'--task {a.task}: no such file')
    if a.quick:
        a.seeds, a.sweep_noise, a.sweep_ctrl = '0', '0.25,0.5,1.0', ''
        a.solve_iterations = min(a.solve_iterations or 50, 50)
    if a.baseline:
        if not os.path.isfile(a.baseline):
            p.error(f'--baseline {a.baseline}: no such file')
        if not (a.plan or a.no_solve) and a.init == 'rollout':
            p.error('--baseline keeps no rollouts to warm-start from: pass --plan or '
                    '--init naive')
    return a


def reuse_baseline(path, seeds, duration_s, sweeps):
    """``(ps_baseline, trace)`` of an earlier ``cheetah.json``, its headline run replayed on the
    env for the trace (the actions are stored). Raises ``ValueError`` when its seeds, duration
    or swept values differ from the ones asked for: the comparison is at equal seeds."""
    with open(path) as f:
        b = json.load(f)['ps_baseline']
    have = dict(seeds=b['all_seeds']['seeds'], duration_s=b['env']['duration_s'],
                sweep={k: [r['value'] for r in v] for k, v in b['sweep'].items()})
    want = dict(seeds=list(seeds), duration_s=duration_s,
                sweep={k: list(v) for k, v in sweeps.items() if v})
    if have != want:
        raise ValueError(f'--baseline {path}: it ran {have}, this run asks for {want}')
    metrics, trace = ce.evaluate_actions(b['actions'], b['seed'])
    if abs(metrics['env_reward'] - b['env_reward']) > 1e-6 * max(1.0, abs(b['env_reward'])):
        raise ValueError(f'--baseline {path}: its actions replay to reward '
                         f'{metrics["env_reward"]:.6g}, not the stored {b["env_reward"]:.6g}')
    b['reused_from'] = os.path.abspath(path)
    return b, trace


def _strip(metrics):
    return {k: v for k, v in metrics.items() if k != 'actions'}


def main(argv=None):
    args = parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    seeds = [int(s) for s in args.seeds.split(',') if s.strip()]
    model = ce.planning_model()
    base_sampler = dict(BASELINE_SAMPLER, n_samples=args.samples)
    track_sampler = dict(TRACKING_SAMPLER, n_samples=args.samples)
    t_start = time.perf_counter()
    traces = {}

    # baseline runs, cached --------------------------------------------------------------------
    sweeps = {}
    default_w = ce.BaselineWeights()
    runs_cache = {}

    def baseline(noise, ctrl_w, seed):
        key = (float(noise), float(ctrl_w), int(seed))
        if key not in runs_cache:
            w = ce.BaselineWeights(ctrl=ctrl_w)
            m, tr = run_baseline(model, seed, w, dict(base_sampler, noise=noise),
                                 args.duration, args.nthread)
            runs_cache[key] = (m, tr)
            log(f'  baseline noise={noise:g} ctrl={ctrl_w:g} seed={seed}: '
                f'reward {m["env_reward"]:.1f}, distance {m["distance_m"]:.2f} m, '
                f'torque {m["torque_cost"]:.0f}, falls {m["falls"]} '
                f'({m["timing"]["wall_s"]:.1f} s)')
        return runs_cache[key]

    head_noise, head_ctrl = base_sampler['noise'], default_w.ctrl

    # 1. baseline sweep (the headline baseline is the default setting, first seed) -----------
    swept = dict(noise=_floats(args.sweep_noise), ctrl=_floats(args.sweep_ctrl))
    if args.baseline:
        log(f'baseline reused from {args.baseline}')
        ps_baseline, traces['ps_baseline'] = reuse_baseline(args.baseline, seeds, args.duration,
                                                            swept)
        sweeps = ps_baseline['sweep']
    for name, values in swept.items():
        if not values or args.baseline:
            continue
        if not sweeps:
            log('predictive-sampling baseline ...')
        rows = []
        for v in values:
            noise, ctrl_w = (v, head_ctrl) if name == 'noise' else (head_noise, v)
            runs = [baseline(noise, ctrl_w, s)[0] for s in seeds]
            rows.append(dict(setting=name, value=v, noise=noise, ctrl_weight=ctrl_w,
                             **summarize(runs),
                             per_seed=[{k: r[k] for k in METRIC_KEYS + ('seed',)}
                                       for r in runs]))
        sweeps[name] = rows
    if not args.baseline:
        head_runs = [baseline(head_noise, head_ctrl, s) for s in seeds]
        ps_baseline, traces['ps_baseline'] = head_runs[0]
        ps_baseline = dict(ps_baseline)
        ps_baseline.update(env=dict(id=ce.ENV_ID, dt=ps_baseline['dt'],
                                    duration_s=args.duration),
                           all_seeds=summarize([r[0] for r in head_runs]), sweep=sweeps)

    # 2. CI-SCvx plan, warm-started from one of the sweep's runs ----------------------------
    plan_info, plan = None, None
    if args.plan:
        plan_info, plan = load_plan(args.plan)
        log(f'plan {args.plan}: status {plan_info["status"]}')
    elif not args.no_solve:
        init, key = None, None
        if args.init == 'rollout':
            goal = task_distance(args.task)
            key = pick_warm_start(runs_cache, goal)
            m0, tr0 = runs_cache[key]
            log(f'warm start: baseline run noise={key[0]:g} ctrl={key[1]:g} seed={key[2]} '
                f'({m0["distance_m"]:.2f} m, torque {m0["torque_cost"]:.0f}; goal {goal:.2f} m)')
            init = (tr0, m0['actions'])
        limit = args.solve_iterations or 'the task file\'s'
        log(f'CI-SCvx solve of {args.task} ({limit} iteration limit, {args.init} '
            'initialization) ...')
        plan_info, plan = solve_plan(args.task, args.solve_iterations, args.solve_time_limit,
                                     init_rollout=init)
        if init is not None:
            plan_info['initialization'].update(
                rule=WARM_START_RULE, noise=key[0], ctrl_weight=key[1], seed=key[2],
                distance_m=m0['distance_m'], torque_cost=m0['torque_cost'])
        from ..io.outputs import write_npz
        write_npz(plan, os.path.join(args.out, 'ci_scvx_solution.npz'))
        with open(os.path.join(args.out, SOLVE_INFO), 'w') as f:
            json.dump(plan_info, f, indent=1)
        log(f'  status {plan_info["status"]}: {plan_info["message"]}')

    # 3. tracking ----------------------------------------------------------------------------
    tracked = dict(status='not_run', valid=False, converged=False,
                   message='no CI-SCvx solve was run (--no-solve)', seed=seeds[0])
    tracked.update({k: None for k in METRIC_KEYS}, actions=None)
    if plan is not None:
        log(f'{args.tracker} tracking of the CI-SCvx plan ...')
        if args.tracker == 'mpc':
            runs = [run_mpc_tracking(model, plan, s, None, args.duration) for s in seeds]
        else:
            runs = [run_tracking(model, plan, s, track_sampler, None, args.duration,
                                 args.nthread) for s in seeds]
        for (m, _), s in zip(runs, seeds):
            log(f'  tracked seed={s}: reward {m["env_reward"]:.1f}, distance '
                f'{m["distance_m"]:.2f} m, torque {m["torque_cost"]:.0f}, falls {m["falls"]}, '
                f'rms x error {m["tracking"]["rms_root_x_m"]:.2f} m')
        head, traces['ci_scvx_tracked'] = runs[0]
        mean = summarize([r[0] for r in runs])
        # on the curves of seed means: the tracked mean over the same seeds
        curve_placement = {name: place_on_curve(mean, rows) for name, rows in sweeps.items()}
        against_headline = dict(
            first_seed=_improvement(head, ps_baseline),
            mean_over_seeds=_improvement(mean, ps_baseline['all_seeds']))
        body = dict(head, all_seeds=mean, on_baseline_curve=curve_placement,
                    vs_ps_baseline=against_headline,
                    tracking_per_seed=[dict(seed=s, **{k: v for k, v in m['tracking'].items()
                                                       if k != 'rms_qpos'})
                                       for (m, _), s in zip(runs, seeds)])
        tracked = dict(status=plan_info['status'], valid=plan_info['valid'],
                       converged=plan_info['valid'], message=plan_info['message'],
                       solve=plan_info, seed=seeds[0], tracker=args.tracker)
        if plan_info['valid']:
            tracked.update(body)
        else:
            tracked.update({k: None for k in METRIC_KEYS}, actions=None,
                           note='CI-SCvx did not converge (status above): there is no CI-SCvx '
                           'result to report. The best iterate was tracked anyway, below, '
                           'labelled as not converged.',
                           unconverged_best_iterate=dict(label=NOT_CONVERGED_LABEL, **body))
        tracked['env'] = dict(id=ce.ENV_ID, dt=head['dt'], duration_s=args.duration)

    out = {'ci_scvx_tracked': tracked, 'ps_baseline': ps_baseline}
    path = os.path.join(args.out, 'cheetah.json')
    with open(path, 'w') as f:
        json.dump(out, f, indent=1)
    np.savez(os.path.join(args.out, 'rollouts.npz'),
             **{f'{name}_{k}': v for name, tr in traces.items() for k, v in tr.items()})
    if not args.no_figures:
        from .cheetah_figure import write_figures
        try:
            written = write_figures(args.out, out, traces, plan)
            log('figures: ' + ', '.join(written))
        except Exception as exc:       # rendering is optional (no EGL); the JSON is the result
            log(f'figures skipped: {type(exc).__name__}: {exc}')
    print(format_table(out))
    log(f'wrote {path} ({time.perf_counter() - t_start:.0f} s)')
    return out


def format_table(out):
    """A plain-text summary of cheetah.json."""
    b, t = out['ps_baseline'], out['ci_scvx_tracked']
    lines = ['| run | setting | seeds | env reward | distance m | torque cost N²m²s | falls |',
             '|---|---|---|---|---|---|---|']
    for name, rows in b.get('sweep', {}).items():
        for r in rows:
            lines.append(f'| baseline | {name}={r["value"]:g} | {",".join(map(str, r["seeds"]))} '
                         f'| {r["env_reward"]:.1f} ± {r["env_reward_std"]:.1f} '
                         f'| {r["distance_m"]:.2f} ± {r["distance_m_std"]:.2f} '
                         f'| {r["torque_cost"]:.0f} ± {r["torque_cost_std"]:.0f} '
                         f'| {r["falls"]} |')
    body = t if t.get('converged') else t.get('unconverged_best_iterate')
    label = 'CI-SCvx tracked' if t.get('converged') else \
        f'best iterate tracked, NOT CONVERGED ({t["status"]})'
    if body:
        s = body['all_seeds']
        lines.append(f'| {label} | - | {",".join(map(str, s["seeds"]))} '
                     f'| {s["env_reward"]:.1f} ± {s["env_reward_std"]:.1f} '
                     f'| {s["distance_m"]:.2f} ± {s["distance_m_std"]:.2f} '
                     f'| {s["torque_cost"]:.0f} ± {s["torque_cost_std"]:.0f} | {s["falls"]} |')
    else:
        lines.append(f'| CI-SCvx tracked | - | - | {t["status"]}: {t["message"]} | | | |')
    return '\n'.join(lines)


if __name__ == '__main__':
    main()
