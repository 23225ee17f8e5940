#!/usr/bin/env python3
"""Render the result tables of README.md, docs/*.md and benchmarks/README.md from the JSON files
under benchmarks/results/, so that a table and the run it shows cannot disagree.

    python scripts/render_tables.py            # rewrite every table in place
    python scripts/render_tables.py --check    # exit 1, naming each table that is out of date
    python scripts/render_tables.py --root DIR # another checkout (the tests use a copy)

A table sits in a document between two markers, ``<!-- table:NAME -->`` and ``<!-- /table -->``;
everything between them belongs to this script. ``NAME`` is a key of :data:`TABLES`, whose spec
gives the rows (one JSON file each, with a label), the columns (a header, a dotted key path into
the file or a function of it, and a format) and the command that wrote the files. A table whose
files are not all committed renders as one sentence saying which file is missing and how to make
it; a key missing from a committed file is an error (exit 2), never a blank cell.

Exit status: 0 up to date (or rewritten), 1 ``--check`` found a table that differs, 2 a spec or
marker error (unknown table name, unterminated marker, missing key, a spec placed nowhere).
"""
import argparse
import difflib
import glob
import json
import math
import os
import re
import sys
from dataclasses import dataclass

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join('benchmarks', 'results')
DOCS = ('README.md', os.path.join('docs', '*.md'), os.path.join('benchmarks', 'README.md'))
BEGIN = re.compile(r'<!-- table:([A-Za-z0-9_-]+) -->')
END = '<!-- /table -->'


class SpecError(Exception):
    """A table spec or a marker that cannot be rendered (exit status 2)."""


# ------------------------------------------------------------------------------------------------
# formats: value -> cell text
# ------------------------------------------------------------------------------------------------
def _finite(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def fixed(digits):
    """``12.34`` with ``digits`` decimals."""
    return lambda v: f'{v:.{digits}f}' if _finite(v) else str(v)


def sig(digits):
    """``digits`` significant digits, exponent as ``e-6`` (no padding zero)."""
    def fmt(v):
        if not _finite(v):
            return str(v)
        text = f'{v:.{digits}g}'
        return re.sub(r'e([+-])0*(\d)', lambda m: 'e' + m.group(1).replace('+', '') + m.group(2),
                      text)
    return fmt


def scaled(factor, digits):
    """``v * factor`` with ``digits`` decimals (e.g. m -> mm)."""
    return lambda v: f'{v * factor:.{digits}f}' if _finite(v) else str(v)


def integer(v):
    return str(int(v)) if _finite(v) else str(v)


def code(v):
    return f'`{v}`'


def codes(v):
    return ', '.join(f'`{x}`' for x in v) if v else '–'


def yes_no(v):
    return 'yes' if v else 'no'


def text(v):
    return '–' if v is None else str(v)


def numbers(v):
    """A list of integers, space-separated."""
    return ' '.join(str(int(x)) for x in v)


def percent(digits=0):
    return lambda v: f'{100.0 * v:.{digits}f} %' if _finite(v) else str(v)


# ------------------------------------------------------------------------------------------------
# values derived from a file (a column's key may be one of these instead of a dotted path)
# ------------------------------------------------------------------------------------------------
def refinement_iterations(d):
    """SCP iterations of the mode-fixed refinement (0 when it did not run)."""
    return (d.get('refinement') or {}).get('iterations') or 0


def algorithm1_iterations(d):
    """``iterations`` counts Algorithm 1 and the refinement together (summary.json)."""
    return d['iterations'] - refinement_iterations(d)


def iterations_split(d):
    return f'{algorithm1_iterations(d)} + {refinement_iterations(d)}'


def clarabel_share(d):
    """Clarabel's share of the SCP phases (linearize, canonicalize, solve, other)."""
    ph = d['phase_ms']
    total = sum(ph[k] for k in ('linearize', 'canonicalize', 'solve', 'other'))
    return ph['solve'] / total


def contact_modes(d):
    """The refinement's modes per contact (F flight, S stick, L slide), else '–'."""
    return (d.get('refinement') or {}).get('modes') or []


def impacts(d):
    return sum(sum(row) for row in d['impacts'])


def code_counts(v):
    """``{name: count}`` as '`NAME` count, ...' (most frequent first)."""
    return ', '.join(f'`{k}` {n}' for k, n in sorted(v.items(), key=lambda kv: (-kv[1], kv[0])))


def answered_of_sent(d):
    c = d['counts']
    return f"{c['answered']} / {c['sent']}"


def topic_answered_of_sent(d):
    c = d['counts']
    return f"{c['topic_answered']} / {c['topic']}"


def bursts(d):
    return f"{d['counts']['bursts']} × {d['settings']['burst_size']}"


def oversized_sent(d):
    """Oversized goals of all kinds (``oversized_keys``, ``_request_id``, ``_qpos``)."""
    return sum(v['sent'] for k, v in d['by_kind'].items() if k.startswith('oversized_'))


def answer_times(d):
    a = d['answer_s']
    return f"{a['p50']:.2f} / {d['p99_answer_s']:.2f} / {a['max']:.2f}"


def track_rows(d):
    """One row per task and mode of ``track_bench.json``, labelled by the task file's stem."""
    return [(f"`{os.path.splitext(os.path.basename(r['task']))[0]}`", r) for r in d['rows']]


def track_default_rows(d):
    """The rows of ``track_bench.json`` of the default mode (``mpc``) only."""
    return [(label, r) for label, r in track_rows(d) if r['mode'] == 'mpc']


def swing_rows(d):
    """``swing_clearance.json``: one row per task and clearance h, labelled by the task file's
    stem; the tracking figures flattened (``None`` for a plan that was not valid)."""
    out = []
    for r in d['rows']:
        t = r.get('track') or {}
        out.append((f"`{os.path.splitext(os.path.basename(r['task']))[0]}`",
                    {**r, **{f'track_{k}': v for k, v in t.items()}}))
    return out


def mm_or_dash(v):
    return '–' if v is None else f'{1e3 * v:.1f}'


def exploration_track_rows(d):
    """``track_exploration.json``: one row per replay, labelled by the task file's stem."""
    return [(f"`{os.path.splitext(os.path.basename(r['task']))[0]}`", r) for r in d['rows']]


def changed_settings(d):
    """The settings a row of ``track_exploration.json`` changed, as ``name value`` text."""
    def flat(prefix, value):
        if isinstance(value, dict):
            return [x for k, v in value.items() for x in flat(f'{prefix}{k}.', v)]
        return [f'`{prefix[:-1]}` {value}']
    return ', '.join(flat('', d['changed'])) or '–'


BENCH_RUNS = ('literal', 'default', 'warm')


def bench_solve_rows(d):
    """One row per task and run of ``bench_solve.json`` (a run that is null is left out): the
    run's fields, its task's ratios and its torque against the literal run."""
    rows = []
    for t in d['tasks']:
        stem = os.path.splitext(os.path.basename(t['task']))[0]
        literal = t['runs'].get('literal')
        for name in BENCH_RUNS:
            run = t['runs'].get(name)
            if run is None:
                continue
            row = dict(run, run=name, ratio_iterations=t['ratio_iterations'],
                       ratio_time=t['ratio_time'])
            row['torque_change'] = (run['torque_cost'] / literal['torque_cost'] - 1.0
                                    if literal else None)
            rows.append((f'`{stem}`', row))
    return rows


# issue 17's targets on this 2-core CPU (iterations, seconds of the default solve); the warm
# repeat's target is 60 iterations for every task
SPEED_TARGETS = {'monopod_reduced': (200, 5.0), 'monopod_flat': (400, 20.0),
                 'biped_sinusoid': (300, 60.0), 'half_cheetah_flat': (300, 240.0)}
WARM_TARGET_ITERATIONS = 60


def bench_target_rows(d):
    """One row per task of ``bench_solve.json`` with a target: the default run's iterations and
    seconds and the warm repeat's iterations against issue 17's targets."""
    rows = []
    for t in d['tasks']:
        stem = os.path.splitext(os.path.basename(t['task']))[0]
        if stem not in SPEED_TARGETS:
            continue
        it, sec = SPEED_TARGETS[stem]
        run, warm = t['runs']['default'], t['runs'].get('warm')
        row = dict(iterations=f"{run['iterations']} (≤ {it}: "
                              f"{'met' if run['iterations'] <= it else 'missed'})",
                   seconds=f"{run['solve_time_s']:.1f} (≤ {sec:g}: "
                           f"{'met' if run['solve_time_s'] <= sec else 'missed'})",
                   warm='–' if warm is None else (
                       f"{warm['iterations']} (≤ {WARM_TARGET_ITERATIONS}: "
                       f"{'met' if warm['iterations'] <= WARM_TARGET_ITERATIONS else 'missed'})"),
                   verified=run['verification']['passed'] and (
                       warm is None or warm['verification']['passed']))
        rows.append((f'`{stem}`', row))
    return rows


def bench_task_rows(d):
    """One row per task of ``bench_solve.json``: its ``literal`` and ``default`` runs side by
    side (``literal.*``, ``default.*``) and its ratios."""
    rows = []
    for t in d['tasks']:
        stem = os.path.splitext(os.path.basename(t['task']))[0]
        runs = t['runs']
        row = dict(literal=runs['literal'], default=runs['default'],
                   ratio_iterations=t['ratio_iterations'], ratio_time=t['ratio_time'])
        row['torque_change'] = (runs['default']['torque_cost'] / runs['literal']['torque_cost']
                                - 1.0)
        row['verified'] = (runs['literal']['verification']['passed']
                           and runs['default']['verification']['passed'])
        rows.append((f'`{stem}`', row))
    return rows


def exploration_refine_rows(d):
    """``speed_exploration.json``: one row per refinement started from a traced iterate."""
    rows = []
    for task, runs in d['refine_from'].items():
        literal = d['literal_torque_cost'][task]
        for r in runs:
            rows.append((f'`{task}`', dict(r, torque_change=r['torque_cost'] / literal - 1.0,
                                           total=r['start_iteration'] + r['iterations'])))
    return rows


def exploration_rule_rows(d):
    """``speed_exploration.json``: one row per solve with a choice of the rules' settings."""
    rows = []
    for r in d['rules']:
        literal = d['literal_torque_cost'][r['task']]
        text = ', '.join(f'`{k}` {v:g}' for k, v in r['settings'].items())
        rows.append((f"`{r['task']}`", dict(r, settings_text=text,
                                            torque_change=r['torque_cost'] / literal - 1.0)))
    return rows


SETTLE_FILES = tuple(f'settle_choice/settle_{v}.json' for v in ('0.01', '0.03', '0.05'))
#: the benchmark run on the settle runs' code, whose literal plans they are compared with
SETTLE_BASELINE = 'before_shared_points/bench_solve.json'


def _literal_torques(results):
    """``{task stem: torque cost}`` of the literal runs of :data:`SETTLE_BASELINE` in the
    folder ``results`` (the baseline the settle rows are compared with)."""
    with open(os.path.join(results, SETTLE_BASELINE)) as f:
        d = json.load(f)
    return {os.path.splitext(os.path.basename(t['task']))[0]: t['runs']['literal']['torque_cost']
            for t in d['tasks'] if t['runs'].get('literal')}


def settle_rows(d, results):
    """A ``bench-solve --runs default --set homotopy_settle_px=V`` file: one row per task, its
    default run with V, and the torque against the literal run of ``results``'
    :data:`SETTLE_BASELINE`."""
    literal = _literal_torques(results)
    value = _settle_value(d)
    rows = []
    for t in d['tasks']:
        stem = os.path.splitext(os.path.basename(t['task']))[0]
        run = t['runs']['default']
        rows.append((f'`{stem}`', dict(run, settle=value,
                                       torque_change=run['torque_cost'] / literal[stem] - 1.0)))
    return rows


def _settle_value(d):
    """The value of the file's ``--set homotopy_settle_px=V`` (bench-solve's note on it)."""
    for note in d['notes']:
        m = re.search(r"'homotopy_settle_px': '?([0-9.e+-]+)'?", note)
        if m:
            return m.group(1)
    raise KeyError('homotopy_settle_px')


def stance_rows(d):
    """``sparsity_stance.json``: one row per task, its refinement subproblem with the stance
    rows dense and patterned."""
    return [(f"`{os.path.splitext(os.path.basename(r['task']))[0]}`",
             dict(r, held_text=f"{r['held']} of {r['intervals_contacts']}"))
            for r in d['stance']]


def compile_rows(d):
    """``compile_profile.json``: one row per robot, sensitivities unrolled or looped (its
    default marked, setting ``rk_stage_loop_links``), with the seconds of the linearization
    kernel apart and summed over the others."""
    out = []
    for r in d['rows']:
        lin = r['kernels']['linearize']
        rest = [v for k, v in r['kernels'].items() if k != 'linearize']
        out.append((f"`{r['robot']}`", dict(
            r, loop=('looped' if r['rk_stage_loop'] else 'unrolled')
            + (' (default)' if r.get('default') else ''),
            lin_trace=lin['trace_s'] + lin['lower_s'], lin_compile=lin['compile_s'],
            rest=sum(sum(v.values()) for v in rest))))
    return out


def preload_before_rows(d):
    """``compile_profile.json``'s ``before``: the committed preload figures at its git ref."""
    b = d.get('before') or {}
    return [(f'`{robot}`', dict(p, ref=b['ref']))
            for robot, p in sorted(b.get('preload', {}).items())]


def iteration_cost_rows(d):
    """``compile_profile.json``'s ``iteration_costs``: one row per shipped task."""
    return [(f"`{r['task']}`", r) for r in d.get('iteration_costs') or []]


def sweep_rows(d):
    """``bench_sweep.json``: one row per goal of the sweep, labelled by its base task."""
    rows = []
    for r in d['sweep']:
        stem = os.path.splitext(os.path.basename(r['task']))[0]
        params = ', '.join(f'{k} {v:g}' for k, v in r['params'].items())
        rows.append((f'`{stem}`', dict(r, params_text=params)))
    return rows


def sweep_phase_split(d):
    """``descent + tail + refine`` of a sweep row; '–' for a goal that raised."""
    return phase_split(d) if d.get('iterations_by_phase') else '–'


def sweep_summary_rows(d):
    """``bench_sweep.json``: one row per base task (the goals converged of those solved),
    then the whole sweep."""
    groups = {}
    for r in d['sweep']:
        groups.setdefault(os.path.splitext(os.path.basename(r['task']))[0], []).append(r)
    rows = []
    for stem, rs in groups.items() if len(groups) > 1 else ():
        n = sum(r['status'] == 'converged' for r in rs)
        rows.append((f'`{stem}`', dict(goals=len(rs), converged=n, fraction=n / len(rs))))
    n = sum(r['status'] == 'converged' for r in d['sweep'])
    rows.append(('all', dict(goals=len(d['sweep']), converged=n,
                             fraction=d['converged_fraction'])))
    return rows


def diagnosis_rows(d):
    """``sweep_diagnosis.json``: one row per investigation solve."""
    rows = []
    for r in d['rows']:
        params = ', '.join(f'{k} {v:g}' for k, v in r['params'].items())
        refine = r.get('refinement') or {}
        rows.append((f'`monopod_flat` {params}', dict(
            r, refine_text=(f"{refine.get('status')}{'' if refine.get('used') else ', not used'}"
                            if refine else '–'),
            early_text=', '.join(f"{s['iteration']}: {s['refinement']}"
                                 for s in r['early_stops']) or '–')))
    return rows


def start_rows(d):
    """``sweep_start.json``: one row per solve of the start-settings runs."""
    return [(f"`monopod_flat` goal_x {r['params']['goal_x']:g}, seed {r['params']['seed']}", r)
            for r in d['rows']]


def backoff_rows(d):
    """``sweep_diagnosis.json``: the goals solved with the stall back-off on."""
    return [(f"`monopod_flat` goal_x {r['params']['goal_x']:g}, seed {r['params']['seed']}", r)
            for r in d['backoff_runs']]


def preload_rows(d):
    return [(f'`{robot}`', p) for robot, p in sorted(d['preload'].items())]


def phase_split(d):
    by = d['iterations_by_phase']
    return f"{by['descent']} + {by['tail']} + {by['refine']}"


def ratio_on_default(key):
    """The task's ratio on its ``default`` row, '–' on the others."""
    def value(d):
        return d[key] if d['run'] == 'default' else None
    value.__name__ = key
    return value


def library_rows(d):
    """``library.json``: one row per ``--workers`` run on its goals (goals per hour against
    the one-worker run), then the whole grid's run (``full_grid``) when there is one."""
    one = d['runs']['workers_1']['goals_per_hour']
    values = ', '.join(f'{v:g}' for v in d['values'])
    rows = [(f"`--workers {r['workers']}`, `{d['key']}` {values}",
             dict(r, ratio=r['goals_per_hour'] / one)) for _, r in sorted(d['runs'].items())]
    whole = d.get('whole_grid_runs')
    if whole:
        one = whole['runs']['workers_1']['goals_per_hour']
        rows += [(f"`--workers {r['workers']}`, the whole grid, one run for both",
                  dict(r, ratio=r['goals_per_hour'] / one))
                 for _, r in sorted(whole['runs'].items())]
    full = d.get('full_grid')
    if full:
        rows.append((f"`--workers {full['workers']}`, the whole grid", dict(full, ratio=None)))
    return rows


def signed_percent(v):
    return '–' if v is None else f'{100.0 * v:+.1f} %'


def optional(fmt):
    return lambda v: '–' if v is None else fmt(v)


def warm_shift_rows(d):
    """``warm_start.json``: per goal shift its naive and its warm-started solve (the warm row
    with its torque against the naive one)."""
    rows = []
    for s in d['shifts']:
        label = f"+{100 * s['shift']:.0f} % (x = {s['goal_x']:.3f} m)"
        rows.append((label, dict(s['naive'], start='naive', torque_change=None)))
        rows.append((label, dict(s['warm'], start='warm', torque_change=s['torque_change'])))
    return rows


def warm_entry_rows(d):
    """``warm_start.json``: the +5 % goal from the default plan, one row per way into the solve
    (``hows``) and per tail entry (``entries``: δ_0 / δ_min, stable iterates before the
    refinement)."""
    rows = []
    for r in d['hows']:
        rows.append((f"`{r['how']}`", dict(r, entry='defaults' if not r['how'].endswith('-tail')
                                           else _entry_text(d['warm_entry']))))
    for r in d['entries']:
        rows.append(('`iterate-tail`', dict(r, entry=_entry_text(r))))
    return rows


def _entry_text(r):
    return f"δ_0 = {r['delta_ratio']:g} δ_min, k = {r['refine_after_stable']}"


# ------------------------------------------------------------------------------------------------
# specs
# ------------------------------------------------------------------------------------------------
def _mean_std(key, digits):
    return lambda d: f"{d[key]:.{digits}f} ± {d[key + '_std']:.{digits}f}"


def cheetah_rows(d):
    """``cheetah.json``: one row per baseline sweep setting (means over the seeds), then the
    tracked CI-SCvx plan (its mean over the same seeds; labelled when the solve did not
    converge, and then the best iterate's)."""
    rows = []
    for name, sweep in d['ps_baseline']['sweep'].items():
        for r in sweep:
            rows.append((f'baseline, {name} = {r["value"]:g}', r))
    t = d['ci_scvx_tracked']
    body = t if t['converged'] else t['unconverged_best_iterate']
    label = (f'CI-SCvx plan tracked ({t.get("tracker", "ps")})' if t['converged'] else
             f'best iterate tracked, NOT CONVERGED ({t["status"]})')
    rows.append((label, body['all_seeds']))
    return rows


def cheetah_curve_rows(d):
    """``cheetah.json``: the tracked plan against each baseline curve at equal distance."""
    t = d['ci_scvx_tracked']
    body = t if t['converged'] else t['unconverged_best_iterate']
    return [(f'{name} sweep', at) for name, at in body['on_baseline_curve'].items()]


def cheetah_solve_rows(d):
    """``cheetah.json``: the solve (iterations, seconds, planned torque) and the baseline run it
    was warm-started from, beside the tracked plan's mean and the tracker's time per env step."""
    t = d['ci_scvx_tracked']
    body = t if t['converged'] else t['unconverged_best_iterate']
    init = t['solve']['initialization']
    warm = None
    for r in d['ps_baseline']['sweep']['noise'] + d['ps_baseline']['sweep']['ctrl']:
        if r['noise'] == init['noise'] and r['ctrl_weight'] == init['ctrl_weight']:
            warm = next(p for p in r['per_seed'] if p['seed'] == init['seed'])
    mean = body['all_seeds']
    return [('`config/half_cheetah_flat.yaml`', dict(
        solve=t['solve'], warm=warm, init=init, mean=mean, timing=body['timing'],
        torque_vs_warm=mean['torque_cost'] / warm['torque_cost'] - 1.0,
        reward_vs_warm=(mean['env_reward'] - warm['env_reward']) / abs(warm['env_reward'])))]


def cheetah_seed_rows(d):
    """``cheetah.json``: per env seed, the tracked plan's executed against planned torque."""
    t = d['ci_scvx_tracked']
    body = t if t['converged'] else t['unconverged_best_iterate']
    return [(str(r['seed']), r) for r in body['tracking_per_seed']]


def code_ab_rows(d):
    """``benchmarks/code_ab.py``'s file: one row per task and code version (``before`` at its
    git revision, ``after`` the change), the repeats' seconds and the milliseconds per SCP
    iteration of the linearization and of Clarabel, each the median over the repeats."""
    import statistics
    out = []
    for task in dict.fromkeys(r['task'] for r in d['rows']):
        for code_ in ('before', 'after'):
            rows = [r for r in d['rows'] if r['task'] == task and r['code'] == code_]
            per = [{k: v / max(r['iterations'], 1) for k, v in r['phase_ms'].items()}
                   for r in rows]
            stem = os.path.splitext(os.path.basename(task))[0]
            label = d['before'] if code_ == 'before' else 'this change'
            out.append((f'`{stem}`', dict(
                version=label, iterations=' / '.join(str(r['iterations']) for r in rows),
                seconds=' / '.join(f"{r['solve_time_s']:.1f}" for r in rows),
                median_s=statistics.median(r['solve_time_s'] for r in rows),
                lin_ms=statistics.median(p['linearize'] for p in per),
                solve_ms=statistics.median(p['solve'] for p in per),
                verified=all(r['verified'] and r['valid'] for r in rows))))
    return out


def compile_ab_rows(d):
    """``benchmarks/code_ab.py --compile-robots``'s ``compile_rows``: one row per robot and way of
    the linearization's RK stages, each version's seconds over its repeats (the median, and
    each repeat), all kernels and the linearization's alone (trace, lower and XLA compile)."""
    import statistics
    out = []
    rows = d['compile_rows']
    for robot in dict.fromkeys(r['robot'] for r in rows):
        for loop in (False, True):
            pick = {c: [r for r in rows if r['robot'] == robot and r['rk_stage_loop'] == loop
                        and r['code'] == c] for c in ('before', 'after')}
            lin = {c: [sum(r['kernels']['linearize'].values()) for r in v]
                   for c, v in pick.items()}
            now_default = any(r.get('default') for r in pick['after'])
            out.append((f'`{robot}`', dict(
                loop=('looped' if loop else 'unrolled') + (' (default)' if now_default else ''),
                before_s=statistics.median(r['total_s'] for r in pick['before']),
                after_s=statistics.median(r['total_s'] for r in pick['after']),
                each=' / '.join(f"{a['total_s']:.1f} → {b['total_s']:.1f}"
                                for a, b in zip(pick['before'], pick['after'])),
                before_lin=statistics.median(lin['before']),
                after_lin=statistics.median(lin['after']))))
    return out


@dataclass(frozen=True)
class Column:
    header: str
    key: object            # dotted path ('verification.max_penetration', 'a.0') or d -> value
    fmt: object = text     # value -> cell text


@dataclass(frozen=True)
class Table:
    rows: tuple            # ((label, path under benchmarks/results/), ...)
    columns: tuple         # (Column, ...)
    command: str           # how the files were written (shown under the table)
    label: str = 'run'     # header of the label column
    transpose: bool = False    # one row per column spec, one column per file
    note: str = ''         # a sentence after the table (no figures in it)
    missing: str = ''      # a sentence shown while a file is not committed
    placeholder_keys: bool = False   # key names are guesses: refused once the files exist
    expand: object = None  # data -> [(label, row dict)]: several rows from one file
    expand_reads: bool = False  # expand is (data, results folder): it reads another file there


COMPILE_COLUMNS = (
    Column("linearization's RK stages", 'loop'),
    Column('linearization: trace + lower [s]', 'lin_trace', fixed(1)),
    Column('linearization: XLA compile [s]', 'lin_compile', fixed(1)),
    Column('other kernels [s]', 'rest', fixed(1)),
    Column('all kernels [s]', 'total_s', fixed(1)),
    Column('linearization, Algorithm 1 [ms/call]', 'linearize_run_ms.algorithm_1', fixed(1)),
    Column('linearization, refinement [ms/call]', 'linearize_run_ms.refinement', fixed(1)),
)
# this code's file also times Algorithm 1's call of a kernel whose stance rows are apart
COMPILE_COLUMNS_APART = COMPILE_COLUMNS + (
    Column('linearization, Algorithm 1, stance rows apart [ms/call]',
           'linearize_run_ms.algorithm_1_apart', fixed(1)),
)
COMPILE_NOTE = ('Seconds: each row in a fresh process on an empty JAX cache, the preload task on '
                'sinusoid terrain; ms per call: the median at that task\'s initial guess, both '
                'ways\' kernels in one process, their calls interleaved in rounds.')


BENCH_SOLVE_CMD = ('python -m ciscvx_core bench-solve --tasks config/monopod_reduced.yaml,'
                   'config/monopod_flat.yaml,config/biped_sinusoid.yaml --json '
                   'benchmarks/results/bench_solve.json')
BENCH_CHEETAH_CMD = (BENCH_SOLVE_CMD + '; bench_solve_cheetah.json: the same with --tasks '
                     'config/half_cheetah_flat.yaml --runs default,warm --no-preload')
SOLVE_CMD = ('python -m ciscvx_core solve --task config/TASK.yaml --out DIR --no-figures '
             '--quiet')
SHIPPED_TASKS = ('monopod_reduced', 'monopod_flat', 'biped_sinusoid')
CHEETAH_CMD = ('python -m ciscvx_core.experiments.half_cheetah --out DIR; cp DIR/cheetah.json '
               'benchmarks/results/cheetah.json')
WARM_CMD = ('python -m benchmarks.warm_start --task config/monopod_reduced.yaml --json '
            'benchmarks/results/warm_start.json')


def _solve_rows():
    return tuple((f'`config/{t}.yaml`', f'solve/{t}/summary.json') for t in SHIPPED_TASKS)


TABLES = {
    # README.md: one row per shipped task solve
    'solves': Table(
        rows=_solve_rows(), label='task', command=SOLVE_CMD,
        columns=(
            Column('status', 'status', code),
            Column('SCP iterations (Alg. 1 + refinement)', iterations_split),
            Column('solve [s]', 'solve_time_s', fixed(1)),
            Column('compile [s]', 'compile_time_s', fixed(1)),
            Column('torque cost [N²m²s]', 'torque_cost', fixed(1)),
            Column('final time [s]', 'final_time_s', fixed(3)),
            Column('cross-compl.', 'verification.max_complementarity', sig(2)),
            Column('defect', 'verification.max_shooting_defect', sig(2)),
            Column('penetration [mm]', 'verification.max_penetration', scaled(1e3, 2)),
            Column('verified', 'verification.passed', yes_no),
        )),
    # docs/solver.md: where the time of each solve goes, and what the solve found
    'solve_phases': Table(
        rows=_solve_rows(), label='task', command=SOLVE_CMD,
        columns=(
            Column('nodes', 'settings.nodes', integer),
            Column('substeps', 'settings.substeps', integer),
            Column('RK order', 'settings.integrator_order', integer),
            Column('Clarabel [s]', 'phase_ms.solve', scaled(1e-3, 1)),
            Column('linearize [s]', 'phase_ms.linearize', scaled(1e-3, 1)),
            Column('canonicalize [s]', 'phase_ms.canonicalize', scaled(1e-3, 1)),
            Column('other [s]', 'phase_ms.other', scaled(1e-3, 1)),
            Column('Clarabel share', clarabel_share, percent(0)),
            Column('verify [s]', 'phase_ms.verify', scaled(1e-3, 1)),
            Column('contact modes (refinement)', contact_modes, codes),
            Column('impulses (node × contact)', impacts, integer),
        )),
    # docs/method.md: every continuous-time check with its tolerance and the shipped solves
    'verification': Table(
        rows=_solve_rows(), label='task', command=SOLVE_CMD, transpose=True,
        columns=(
            Column('shooting defect', 'verification.max_shooting_defect', sig(2)),
            Column('tolerance `tol_defect`', 'settings.tol_defect', sig(2)),
            Column('joint drift [m]', 'verification.max_joint_drift', sig(2)),
            Column('tolerance `tol_joint_drift`', 'settings.tol_joint_drift', sig(2)),
            Column('penetration [mm]', 'verification.max_penetration', scaled(1e3, 2)),
            Column('tolerance `tol_penetration`', 'settings.tol_penetration', scaled(1e3, 2)),
            Column('cross-complementarity', 'verification.max_complementarity', sig(2)),
            Column('tolerance `tol_complementarity`', 'settings.tol_complementarity', sig(2)),
            Column('friction cone [N]', 'verification.max_friction_cone', sig(2)),
            Column('goal distance', 'verification.goal_distance', sig(2)),
            Column('tolerance `tol_goal`', 'settings.tol_goal', sig(2)),
            Column('loaded lift [mm] (reported)', 'verification.max_loaded_lift',
                   scaled(1e3, 2)),
            Column('loaded slip [mm/s] (reported)', 'verification.max_loaded_slip',
                   scaled(1e3, 1)),
            Column('verification substeps', 'settings.verify_substeps', integer),
            Column('passed', 'verification.passed', yes_no),
        )),
    # docs/method.md: the JAX dynamics against MuJoCo.
    'dynamics': Table(
        rows=tuple((f'`{r}`', f'dynamics/{r}.json')
                   for r in ('monopod', 'biped', 'half_cheetah')),
        label='robot',
        command=('python -m ciscvx_core check-dynamics --robot ROBOT --json '
                 'benchmarks/results/dynamics/ROBOT.json'),
        columns=(
            Column('qacc rel. error', 'qacc_rel_err', sig(2)),
            Column('free-flight qpos error', 'traj_qpos_err', sig(2)),
            Column('free-flight qvel rel. error', 'traj_qvel_rel_err', sig(2)),
            Column('contact position error [m]', 'contact_pos_err', sig(2)),
            Column('contact velocity error [m/s]', 'contact_vel_err', sig(2)),
            Column('pass', 'ok', yes_no),
        ),
        missing='The table appears when they are.'),
    # docs/reliability.md: the soak runs, one per result_timeout_s (the default's is soak.json)
    # README.md: the soak at the default result_timeout_s, in one row
    'soak_summary': Table(
        rows=(('10 goals/s, 3 clients, bursts of 100, oversized goals', 'soak.json'),),
        label='soak (`goal_policy` queue)',
        command=('python scripts/soak.py --result-timeout 60 --json '
                 'benchmarks/results/soak.json'),
        columns=(
            Column('traffic [s]', 'traffic_s', fixed(0)),
            Column('action goals answered / sent', answered_of_sent),
            Column('lost', 'lost', integer),
            Column('topic goals answered / sent', topic_answered_of_sent),
            Column('answer p99 [s]', 'p99_answer_s', fixed(2)),
            Column('planner RSS start → end [MiB]', lambda d: (
                f"{d['rss_mib']['start']:.0f} → {d['rss_mib']['end']:.0f}")),
            Column('crashed', 'crashed', yes_no),
        ),
        note='All figures and the other `result_timeout_s`: docs/reliability.md.'),
    'soak': Table(
        rows=(('`result_timeout_s` 30 s', 'soak_result_timeout_30.json'),
              ('60 s (the default)', 'soak.json'),
              ('300 s', 'soak_result_timeout_300.json')),
        label='figure', transpose=True,
        command=('python scripts/soak.py --result-timeout 60 --json '
                 'benchmarks/results/soak.json'),
        note=('The other columns: the same with `--result-timeout 30 --json '
              'benchmarks/results/soak_result_timeout_30.json`, and with 300.'),
        columns=(
            Column('traffic [s]', 'traffic_s', fixed(0)),
            Column('goals per second (action and topic)', 'goals_per_s', fixed(1)),
            Column('clients', 'settings.clients', integer),
            Column('goal policy', 'settings.policy', code),
            Column('planner `result_timeout_s` [s]', 'settings.result_timeout_s', fixed(0)),
            Column('bursts × goals sent at once', bursts),
            Column('oversized goals sent', oversized_sent, integer),
            Column('action goals answered / sent', answered_of_sent),
            Column('action goals lost', 'lost', integer),
            Column('action goals failed (wrong answer or lost)', 'counts.failed', integer),
            Column('topic goals answered / sent', topic_answered_of_sent),
            Column('answer time p50 / p99 / max [s]', answer_times),
            Column('client-side errors', 'counts.client_errors', integer),
            Column('valid goals sent', 'by_kind.valid.sent', integer),
            Column('malformed goals sent', 'by_kind.malformed.sent', integer),
            Column('canceled goals sent', 'by_kind.cancel.sent', integer),
            Column('answers by error code', 'codes', code_counts),
            Column('planner crashed', 'crashed', yes_no),
            Column('planner RSS at start [MiB]', 'rss_mib.start', fixed(0)),
            Column('planner RSS at the end [MiB]', 'rss_mib.end', fixed(0)),
            Column('planner RSS max [MiB]', 'rss_mib.max', fixed(0)),
            Column('RSS growth per action goal [KiB]', 'rss_growth_kib_per_goal', fixed(1)),
        )),
    # README.md: the rosbag2 bag of one `make demo` run (ciscvx_ros.bag.summary + the run)
    'demo_bag': Table(
        rows=(('`config/monopod_reduced.yaml`', 'demo_bag.json'),), label='demo task',
        command=('make demo DEMO_ARGS="--bag DIR"; cp out/demo/bag.json '
                 'benchmarks/results/demo_bag.json'),
        columns=(
            Column('bag [MiB]', 'size_bytes', scaled(1.0 / 2 ** 20, 2)),
            Column('messages', 'messages', integer),
            Column('`/planner/plan`', 'topics./planner/plan.count', integer),
            Column('`/planner/plan_markers`', 'topics./planner/plan_markers.count', integer),
            Column('`/tracker/joint_states`', 'topics./tracker/joint_states.count', integer),
            Column('`/tracker/markers`', 'topics./tracker/markers.count', integer),
            Column('`/tracker/tracking`', 'topics./tracker/tracking.count', integer),
            Column('`/tf`', 'topics./tf.count', integer),
            Column('tracker mode', 'tracker_mode', code),
        ),
        note='MCAP storage, CDR messages, no compression; the tracker publishes at its '
             '`publish_rate_hz` (50) of simulated time.'),
    # docs/solver.md and README.md: the solve benchmark, literal Algorithm 1 against the defaults
    'bench_solve': Table(
        rows=(('', 'bench_solve.json'), ('', 'bench_solve_cheetah.json')),
        label='task', expand=bench_solve_rows,
        command=BENCH_CHEETAH_CMD,
        columns=(
            Column('run', 'run', code),
            Column('status', 'status', code),
            Column('SCP iterations', 'iterations', integer),
            Column('descent + tail + refine', phase_split),
            Column('solve [s]', 'solve_time_s', fixed(1)),
            Column('torque cost [N²m²s]', 'torque_cost', fixed(1)),
            Column('torque vs literal', 'torque_change', signed_percent),
            Column('iterations / literal', ratio_on_default('ratio_iterations'),
                   optional(fixed(2))),
            Column('time / literal', ratio_on_default('ratio_time'), optional(fixed(2))),
            Column('verified', 'verification.passed', yes_no),
        ),
        note=('`literal`: the defaults before the speed rules (Algorithm 1 to its own '
              'criteria, then the refinement); `default`: the defaults of '
              '`ciscvx_core/config.py`; `warm`: the goal\'s x moved by +5 %, started from the '
              '`default` plan.')),
    # README.md: the same file, one row per task
    'bench_summary': Table(
        rows=(('', 'bench_solve.json'),), label='task', expand=bench_task_rows,
        command=BENCH_SOLVE_CMD,
        columns=(
            Column('SCP iterations, literal → default', lambda d: (
                f"{d['literal']['iterations']} → {d['default']['iterations']}")),
            Column('solve [s], literal → default', lambda d: (
                f"{d['literal']['solve_time_s']:.1f} → {d['default']['solve_time_s']:.1f}")),
            Column('iterations / literal', 'ratio_iterations', fixed(2)),
            Column('torque vs literal', 'torque_change', signed_percent),
            Column('both verified', 'verified', yes_no),
        )),
    # README.md: issue 17's targets against the benchmark
    'bench_targets': Table(
        rows=(('', 'bench_solve.json'), ('', 'bench_solve_cheetah.json')),
        label='task', expand=bench_target_rows,
        command=BENCH_CHEETAH_CMD,
        columns=(
            Column('default: SCP iterations (target)', 'iterations'),
            Column('default: solve [s] (target)', 'seconds'),
            Column('warm repeat, goal x +5 %: iterations (target)', 'warm'),
            Column('verified', 'verified', yes_no),
        ),
        note='Targets of issue 17 for this 2-core CPU; the seconds were measured on a shared '
             'machine (see benchmarks/results/README.md for its load).'),
    # docs/solver.md: the measurements behind the rules
    'speed_refine_from': Table(
        rows=(('', 'speed_exploration.json'),), label='task', expand=exploration_refine_rows,
        command=('python -m benchmarks.speed_exploration trace|refine-from (see '
                 'benchmarks/results/README.md)'),
        columns=(
            Column('refinement started at iteration', 'start_iteration', integer),
            Column('δ there', 'start_delta', sig(3)),
            Column('refinement', 'status', code),
            Column('its iterations', 'iterations', integer),
            Column('total', 'total', integer),
            Column('torque vs literal', 'torque_change', signed_percent),
            Column('verified', 'verified', yes_no),
        )),
    'speed_rules': Table(
        rows=(('', 'speed_exploration.json'),), label='task', expand=exploration_rule_rows,
        command='python -m ciscvx_core bench-solve --runs default --set NAME=VALUE ...',
        columns=(
            Column('settings', 'settings_text'),
            Column('status', 'status', code),
            Column('SCP iterations', 'iterations', integer),
            Column('descent + tail + refine', phase_split),
            Column('torque vs literal', 'torque_change', signed_percent),
            Column('verified', 'verified', yes_no),
        )),
    # docs/solver.md: convergence on goals no one tuned for (bench-solve --sweep)
    'bench_sweep': Table(
        rows=(('', 'bench_sweep.json'),), label='base task', expand=sweep_rows,
        command=('python -m ciscvx_core bench-solve --sweep --sweep-robots monopod|biped '
                 '[--sweep-only NAME=V,...] --out DIR --json FILE, parts of the grid merged (the '
                 "file's notes)"),
        columns=(
            Column('goal', 'params_text'),
            Column('status', 'status', code),
            Column('SCP iterations', 'iterations', integer),
            Column('descent + tail + refine', sweep_phase_split),
            Column('solve [s]', 'solve_time_s', fixed(1)),
            Column('torque cost [N²m²s]', lambda d: d.get('torque_cost'), optional(fixed(1))),
            Column('last worst row', lambda d: d.get('worst_row') or None, optional(code)),
        ),
        note=('`goal_x`: the goal root x [m]; `seed`: `solver.seed` (the naive start\'s '
              'sampled contact forces); `amplitude`: the sinusoid\'s [m], the start\'s feet '
              'moved onto it.')),
    'sweep_diagnosis': Table(
        rows=(('', 'sweep_diagnosis.json'),), label='goal', expand=diagnosis_rows,
        command=('python -m ciscvx_core bench-solve --sweep --sweep-robots monopod '
                 '--sweep-only goal_x=X --sweep-only seed=S --out DIR [--set ...] (see the '
                 "file's how)"),
        columns=(
            Column('settings', 'settings'),
            Column('status', 'status', code),
            Column('SCP iterations', 'iterations', integer),
            Column('descent + tail + refine', phase_split),
            Column('early stops: refinement', 'early_text'),
            Column('refinement at the end', 'refine_text'),
            Column('δ back-offs', 'backoffs', integer),
            Column('Algorithm 1 ends in', 'algorithm1_end.mode', code),
            Column('median J_ep', 'algorithm1_end.median_J_ep', sig(2)),
            Column('median violation', 'algorithm1_end.median_violation', sig(2)),
            Column('its worst row', 'algorithm1_end.worst_row', code),
            Column('verification', 'verification_report', lambda v: v or 'passed'),
        )),
    'sweep_start': Table(
        rows=(('', 'sweep_start.json'),), label='goal', expand=start_rows,
        command=('python -m ciscvx_core bench-solve --sweep --sweep-robots monopod '
                 '--sweep-only goal_x=X --sweep-only seed=S [--set start_no_impulse=true] '
                 "[--set guess_start_static=true] (see the file's how)"),
        columns=(
            Column('settings', 'settings'),
            Column('status', 'status', code),
            Column('SCP iterations', 'iterations', integer),
            Column('descent + tail + refine', phase_split),
            Column('torque cost [N²m²s]', 'torque_cost', fixed(1)),
            Column('Algorithm 1 ends in', 'algorithm1_end.mode', code),
            Column('median J_ep', 'algorithm1_end.median_J_ep', sig(2)),
            Column('last worst row', 'worst_row', code),
            Column('verification', 'verification_report', lambda v: v or 'passed'),
        ),
        note='The torque of a run that did not converge is that of its last iterate.'),
    'sweep_backoff': Table(
        rows=(('', 'sweep_diagnosis.json'),), label='goal', expand=backoff_rows,
        command=('python -m ciscvx_core bench-solve --sweep --sweep-robots monopod '
                 '--sweep-only NAME=V,... --set homotopy_backoff=100 --out DIR (see the file\'s '
                 'how)'),
        columns=(
            Column('status', 'status', code),
            Column('SCP iterations', 'iterations', integer),
            Column('δ back-offs', 'backoffs', integer),
            Column('smallest δ of Algorithm 1', 'min_delta', sig(2)),
            Column('its last δ', 'final_delta', sig(2)),
        )),
    'bench_sweep_summary': Table(
        rows=(('', 'bench_sweep.json'),), label='base task', expand=sweep_summary_rows,
        command=('python -m ciscvx_core bench-solve --sweep --sweep-robots monopod|biped '
                 '[--sweep-only NAME=V,...] --out DIR --json FILE, parts of the grid merged (the '
                 "file's notes)"),
        columns=(
            Column('goals solved', 'goals', integer),
            Column('converged', 'converged', integer),
            Column('converged fraction', 'fraction', percent(0)),
        )),
    'bench_preload': Table(
        rows=(('', 'bench_solve.json'),), label='robot', expand=preload_rows,
        command=BENCH_SOLVE_CMD,
        columns=(
            Column('preload, cold JAX cache [s]', 'cold_s', fixed(1)),
            Column('preload, warm JAX cache [s]', 'warm_s', fixed(1)),
        )),
    'compile_profile': Table(
        rows=(('', 'compile_profile.json'),), label='robot', expand=compile_rows,
        command='python -m benchmarks.compile_profile --json benchmarks/results/'
                'compile_profile.json',
        columns=COMPILE_COLUMNS_APART,
        note=COMPILE_NOTE + ' Stance rows apart: the same kernel with `refine_substeps` twice '
        'the dynamics\' substeps, whose stance rows are integrated apart, so that its Algorithm '
        '1 call keeps only the dynamics\' end points, as before the points were shared.'),
    'compile_profile_before': Table(
        rows=(('', 'before_shared_points/compile_profile.json'),), label='robot',
        expand=compile_rows,
        command='python -m benchmarks.compile_profile --json benchmarks/results/'
                'before_shared_points/compile_profile.json, on the code of 05385c0',
        columns=COMPILE_COLUMNS,
        note=COMPILE_NOTE + ' The code before the stance rows moved onto the dynamics\' points '
        'and before the loop was chosen by the link count, run just before the table above.'),
    'preload_before': Table(
        rows=(('', 'compile_profile.json'),), label='robot', expand=preload_before_rows,
        command='python -m benchmarks.compile_profile --json benchmarks/results/'
                'compile_profile.json --before 01fd418',
        columns=(
            Column('commit', 'ref', code),
            Column('preload, cold JAX cache [s]', 'cold_s', fixed(1)),
            Column('preload, warm JAX cache [s]', 'warm_s', fixed(1)),
        ),
        note=('The figures of `bench_solve.json` as committed at that commit, before one kernel '
              'set served both terrain kinds and the refinement and before the stage loop.')),
    'compile_ab': Table(
        rows=(('', 'shared_points_compile_ab.json'),), label='robot', expand=compile_ab_rows,
        command='python -m benchmarks.code_ab --before 05385c0 --compile-robots monopod,biped '
                '--repeats 3 --json benchmarks/results/shared_points_compile_ab.json',
        columns=(
            Column("linearization's RK stages", 'loop'),
            Column('all kernels [s], 05385c0', 'before_s', fixed(1)),
            Column('all kernels [s], this change', 'after_s', fixed(1)),
            Column('all kernels [s], each repeat', 'each'),
            Column('linearization [s], 05385c0', 'before_lin', fixed(1)),
            Column('linearization [s], this change', 'after_lin', fixed(1)),
        ),
        note=('Each compile in a fresh process on an empty JAX cache, the preload task on '
              'sinusoid terrain; the two versions alternating in each repeat, on one machine '
              'in one sitting; medians over the repeats. "(default)": this change\'s default '
              'for the robot (05385c0 unrolled on both).')),
    'code_ab': Table(
        rows=(('', 'shared_points_ab.json'),), label='task', expand=code_ab_rows,
        command='python -m benchmarks.code_ab --before 05385c0 --tasks '
                'config/biped_sinusoid.yaml --repeats 2 --json '
                'benchmarks/results/shared_points_ab.json',
        columns=(
            Column('code', 'version', code),
            Column('SCP iterations, each repeat', 'iterations'),
            Column('solve [s], each repeat', 'seconds'),
            Column('solve [s], median', 'median_s', fixed(1)),
            Column('linearize [ms/iteration]', 'lin_ms', fixed(1)),
            Column('Clarabel [ms/iteration]', 'solve_ms', fixed(1)),
            Column('converged and verified', 'verified', yes_no),
        ),
        note=('Each solve in a fresh process, the two versions alternating, on one machine in '
              'one sitting.')),
    'settle_choice': Table(
        rows=tuple(('', f) for f in SETTLE_FILES), label='task', expand=settle_rows,
        expand_reads=True,
        command='python -m ciscvx_core bench-solve --tasks config/monopod_reduced.yaml,'
                'config/monopod_flat.yaml,config/biped_sinusoid.yaml --runs default '
                '--no-preload --set homotopy_settle_px=V --json '
                'benchmarks/results/settle_choice/settle_V.json',
        columns=(
            Column('`homotopy_settle_px`', 'settle'),
            Column('SCP iterations', 'iterations', integer),
            Column('descent + tail + refine', phase_split),
            Column('torque cost [N²m²s]', 'torque_cost', fixed(1)),
            Column('torque vs literal', 'torque_change', signed_percent),
            Column('verified', 'verification.passed', yes_no),
        ),
        note=('One process per value, one after the other, on the code of that change; torque '
              'against the `literal` runs of the benchmark on the same code, '
              '`before_shared_points/bench_solve.json`.')),
    'stance_pattern': Table(
        rows=(('', 'sparsity_stance.json'),), label='task', expand=stance_rows,
        command='python -m benchmarks.sparsity_patterns --stance config/TASK.yaml='
                'benchmarks/results/solve/TASK/summary.json ... --iterations 6 --json '
                'benchmarks/results/sparsity_stance.json',
        columns=(
            Column('held (interval, contact)', 'held_text'),
            Column('A nnz, dense stance rows', 'nnz_dense', integer),
            Column('patterned', 'nnz_patterned', integer),
            Column('Clarabel [ms, median], dense', 'solve_ms.dense', fixed(1)),
            Column('patterned', 'solve_ms.patterned', fixed(1)),
            Column('interior-point iterations, dense', 'ip_iterations.dense', numbers),
            Column('patterned', 'ip_iterations.patterned', numbers),
            Column('optimum, max rel. difference', 'objective_rel_diff_max', sig(1)),
        ),
        note=('The same recorded refinement subproblems (from the naive guess at δ_min, '
              'with the modes of the committed plan) solved both ways in one process, the '
              'order alternating.')),
    'iteration_costs': Table(
        rows=(('', 'compile_profile.json'),), label='task', expand=iteration_cost_rows,
        command='python -m benchmarks.compile_profile --json benchmarks/results/'
                'compile_profile.json --before 01fd418',
        columns=(
            Column('linearize [ms/iteration], before', 'before.linearize', fixed(1)),
            Column('now', 'now.linearize', fixed(1)),
            Column('Clarabel [ms/iteration], before', 'before.solve', fixed(1)),
            Column('now', 'now.solve', fixed(1)),
            Column('SCP iterations, before', 'iterations_before', integer),
            Column('now', 'iterations_now', integer),
        ),
        note=('Before: the default solves committed at that commit; now: those of '
              '`bench_solve.json` (`solve/<task>/summary.json`), each on the shared machine of '
              'its day.')),
    # docs/solver.md: warm starts from an earlier plan (benchmarks/warm_start.py)
    'warm_start': Table(
        rows=(('', 'warm_start.json'),), label='goal', expand=warm_shift_rows,
        command=WARM_CMD,
        columns=(
            Column('start', 'start', code),
            Column('status', 'status', code),
            Column('SCP iterations', 'iterations', integer),
            Column('descent + tail + refine', phase_split),
            Column('solve [s]', 'solve_time_s', fixed(2)),
            Column('torque cost [N²m²s]', 'torque_cost', fixed(2)),
            Column('torque vs naive', 'torque_change', signed_percent),
            Column('verified', 'verification.passed', yes_no),
        ),
        note=('`warm`: from the plan of the task\'s own naive solve (0.2 m), the stored '
              'iterate into the δ_min tail (`ciscvx_core/warm_start.py`).')),
    'warm_entries': Table(
        rows=(('', 'warm_start.json'),), label='entry', expand=warm_entry_rows,
        command=WARM_CMD,
        columns=(
            Column('settings', 'entry'),
            Column('status', 'status', code),
            Column('SCP iterations', 'iterations', integer),
            Column('descent + tail + refine', phase_split),
            Column('solve [s]', 'solve_time_s', fixed(2)),
            Column('torque vs naive', 'torque_change', signed_percent),
            Column('verified', 'verification.passed', yes_no),
        ),
        note=('The goal moved +5 %, started from the 0.2 m plan; k: the stable-mode iterates '
              'before the refinement (`refine_after_stable` of the warm start).')),
    # docs/library.md and README.md: gait-library batches on Ray (benchmarks/bench_library.py)
    'library': Table(
        rows=(('', 'library.json'),), label='run', expand=library_rows,
        command=('python -m benchmarks.bench_library --every 3; '
                 'python -m benchmarks.bench_library --full-grid 2; '
                 'python -m benchmarks.bench_library --skip-kill --json FILE (its runs copied '
                 'into whole_grid_runs)'),
        columns=(
            Column('goals', 'goals', integer),
            Column('valid', 'valid', integer),
            Column('driver wall [s]', 'wall_s', fixed(0)),
            Column('goals per hour', 'goals_per_hour', fixed(1)),
            Column('vs 1 worker', 'ratio', optional(fixed(2))),
            Column('compile per worker [s]', 'compile_s_per_worker_mean', fixed(1)),
            Column('load avg (mean / max)', lambda d: (
                f"{d['load']['mean']:.1f} / {d['load']['max']:.1f}")),
        ),
        note=('Goals per hour: goals over the driver\'s wall time (Ray start, worker start '
              'and compile included); compile: `compile_time_s` of each worker\'s first goal; '
              'load: the 1-minute load average of the shared 2-core machine during the run.')),
    'library_warm': Table(
        rows=(('naive', 'library.json'),), label='start', expand=lambda d: [
            (f'`{name}`', dict(d['library_vs_naive'][name], value=d['library_vs_naive']['value'],
                               ratio=d['library_vs_naive']['ratio_iterations']
                               if name == 'library' else None))
            for name in ('naive', 'library')],
        command=('python -m benchmarks.bench_library --library-vs-naive out/library '
                 '--between 0.75'),
        columns=(
            Column('goal x [m]', 'value', fixed(2)),
            Column('status', 'status', code),
            Column('SCP iterations', 'iterations', integer),
            Column('iterations / naive', 'ratio', optional(fixed(3))),
            Column('solve [s]', 'solve_time_s', fixed(1)),
            Column('torque cost [N²m²s]', 'torque_cost', fixed(1)),
            Column('started from', 'warm_start', code),
            Column('verified', 'verification_passed', yes_no),
        ),
        note=('`out/library`: the 12-goal library of the `full_grid` run (valid entries '
              '0.5-1.1 m); the warm start took the entry of 0.8 m (`started from`), 0.05 m '
              'away.')),
    'library_kill': Table(
        rows=(('`--workers 2`', 'library.json'),), label='kill test',
        command='python -m benchmarks.bench_library --every 3',
        columns=(
            Column('goals', 'kill.goals', integer),
            Column('SIGTERM after rows', 'kill.kill_after_rows', integer),
            Column('driver exit code', 'kill.driver_exit_code', integer),
            Column('exit after SIGTERM [s]', 'kill.driver_exit_after_sigterm_s', fixed(1)),
            Column('rows at the kill', 'kill.done_at_kill', integer),
            Column('in flight, dropped', 'kill.in_flight_dropped', integer),
            Column('rerun solved', 'kill.rerun_solved', integer),
            Column('done goals lost', 'kill.done_goals_lost', integer),
            Column('goals solved twice', 'kill.solved_twice', integer),
        ),
        note=('Done goals lost: rows written before the kill that the rerun did not keep as '
              'they were; solved twice: goals in flight at the kill (started again by the '
              'rerun) and done goals solved again.')),
    # docs/cheetah.md: the HalfCheetah study (baseline sweep and the tracked plan)
    'cheetah': Table(
        rows=(('', 'cheetah.json'),), label='run', expand=cheetah_rows, command=CHEETAH_CMD,
        columns=(
            Column('env seeds', lambda d: ','.join(map(str, d['seeds']))),
            Column('env reward', _mean_std('env_reward', 1)),
            Column('distance [m]', _mean_std('distance_m', 2)),
            Column('torque cost [N²m²s]', _mean_std('torque_cost', 0)),
            Column('falls', 'falls', integer),
        ),
        note='Means ± standard deviations over the env seeds, 3.2 s episodes of '
             '`HalfCheetah-v5` scored by the env itself; torque cost Σ_k Σ_j (gear_j a_kj)² dt.'),
    'cheetah_curve': Table(
        rows=(('', 'cheetah.json'),), label='baseline curve', expand=cheetah_curve_rows,
        command=CHEETAH_CMD,
        columns=(
            Column('at distance [m]', 'distance_m', fixed(2)),
            Column('baseline torque there', 'baseline_torque_cost', fixed(0)),
            Column('tracked plan torque', 'torque_cost', fixed(0)),
            Column('torque saved', 'torque_improvement', signed_percent),
            Column('baseline reward there', 'baseline_env_reward', fixed(1)),
            Column('tracked plan reward', 'env_reward', fixed(1)),
            Column('reward gained', 'env_reward_improvement', signed_percent),
        ),
        note='The baseline\'s mean curve interpolated linearly in distance at the tracked '
             'plan\'s mean distance; positive = the tracked plan better.'),
    'cheetah_solve': Table(
        rows=(('', 'cheetah.json'),), label='task', expand=cheetah_solve_rows,
        command=CHEETAH_CMD,
        columns=(
            Column('status', 'solve.status', code),
            Column('SCP iterations', 'solve.iterations', integer),
            Column('solve [s]', 'solve.solve_time_s', fixed(0)),
            Column('planned torque', 'solve.plan_torque_cost', fixed(0)),
            Column('warm start: distance [m], torque, reward', lambda d: (
                f"{d['warm']['distance_m']:.2f}, {d['warm']['torque_cost']:.0f}, "
                f"{d['warm']['env_reward']:.1f}")),
            Column('tracked (mean): torque, reward vs the warm start', lambda d: (
                f"{100 * d['torque_vs_warm']:+.1f} %, {100 * d['reward_vs_warm']:+.1f} %")),
            Column('iLQR ms per 50 ms env step (mean / max)', lambda d: (
                f"{d['timing']['plan_ms_mean']:.1f} / {d['timing']['plan_ms_max']:.1f}")),
        ),
        note='The warm start: the baseline run picked by the rule of `pick_warm_start` '
             '(`ci_scvx_tracked.solve.initialization`). Seconds of a 2-core machine running '
             'two other jobs.'),
    'cheetah_seeds': Table(
        rows=(('', 'cheetah.json'),), label='env seed', expand=cheetah_seed_rows,
        command=CHEETAH_CMD,
        columns=(
            Column('torque executed, during the plan', 'torque_executed_during_plan', fixed(0)),
            Column('torque planned', 'torque_planned', fixed(0)),
            Column('executed / planned', 'torque_ratio', fixed(2)),
            Column('RMS root x error [m]', 'rms_root_x_m', fixed(3)),
            Column('final root x error [m]', 'final_root_x_error_m', fixed(3)),
        ),
        note='Over the env steps that start within the plan\'s duration; the plan\'s τ sampled '
             'at the step starts.'),
    # docs/tracking.md: the minimum swing clearance (a path constraint) on and off
    'swing_clearance': Table(
        rows=(('', 'swing_clearance.json'),), label='task', expand=swing_rows,
        command='python -m benchmarks.swing_clearance --json FILE --clearances 0 0.002 0.005',
        columns=(
            Column('h [mm]', 'swing_clearance', scaled(1e3, 0)),
            Column('status', 'status', code),
            Column('SCP iterations', 'iterations', integer),
            Column('solve [s]', 'solve_time_s', fixed(1)),
            Column('torque cost [N²m²s]', 'torque_cost', fixed(1)),
            Column('lowest fast unloaded foot [mm]', 'min_fast_clearance_m', mm_or_dash),
            Column('fastest unloaded foot within 5 mm [m/s]', 'max_scuff_speed_m_s', fixed(2)),
            Column('lowest flight apex [mm]', 'flight_apex_min_m', mm_or_dash),
            Column('tracked: final root error [cm]', lambda d: (
                '–' if d.get('track_final_root_error_m') is None
                else f"{100 * d['track_final_root_error_m']:.2f}")),
            Column('tracked: max root error [cm]', lambda d: (
                '–' if d.get('track_max_root_error_m') is None
                else f"{100 * d['track_max_root_error_m']:.2f}")),
            Column('tracked: executed / planned torque', lambda d: (
                '–' if d.get('track_torque_ratio') is None
                else f"{d['track_torque_ratio']:.2f}")),
        ),
        note='Fast: moving along the terrain at v̄ = `swing_speed` or more; unloaded: normal '
             'force below 1 % of the weight. Tracked with the default controller (`mpc`) on '
             'the MJCF, as `ciscvx_core track` does; – where the plan was not valid. Seconds '
             'of a 2-core machine running another job.'),
    # docs/tracking.md: each shipped task tracked in MuJoCo with each mode
    'track_bench': Table(
        rows=(('', 'track_bench.json'),), label='task', expand=track_rows,
        command='make track-bench',
        columns=(
            Column('mode', 'mode', code),
            Column('final root error [cm]', 'final_root_error_m', scaled(100, 1)),
            Column('max root error [cm]', 'max_root_error_m', scaled(100, 1)),
            Column('final pitch error [rad]', 'final_pitch_error_rad', fixed(3)),
            Column('joint rms [rad]', 'joint_rms_rad', fixed(3)),
            Column('torque executed / planned [N²m²s]', lambda d: (
                f"{d['torque_executed']:.0f} / {d['torque_planned']:.0f}")),
            Column('ratio', 'torque_ratio', fixed(2)),
            Column('fell', 'fell', yes_no),
            Column('gains [s]', 'gain_time_s', fixed(2)),
            Column('controller ms / 2 ms step', 'control_ms_per_step', fixed(2)),
            Column('× real time', 'real_time_ratio', fixed(1)),
        ),
        note=('`mpc`: receding-horizon iLQR on MuJoCo (the default); `tvlqr`: LQR gains '
              'on the plan; ratio: executed over planned torque cost; × real time: the '
              "controller's wall time per simulated second.")),
    # docs/tracking.md: how the controller's and the contact's settings were chosen
    'track_exploration': Table(
        rows=(('', 'track_exploration.json'),), label='task', expand=exploration_track_rows,
        command=('track_plan replays with one setting changed at a time (see its "how" and '
                 '"stages")'),
        columns=(
            Column('stage', 'stage', code),
            Column('mode', 'mode', code),
            Column('changed', changed_settings),
            Column('final root error [cm]', 'final_root_error_m', scaled(100, 1)),
            Column('max root error [cm]', 'max_root_error_m', scaled(100, 1)),
            Column('final pitch error [rad]', 'final_pitch_error_rad', fixed(3)),
            Column('torque executed / planned', 'torque_ratio', fixed(2)),
            Column('fell', 'fell', yes_no),
        ),
        note=('Stages, each on top of the one before: `capsule` the first version (shin '
              'capsules as feet, horizon 0.2 s past the plan end, terminal weight 0.05), '
              '`spheres` the foot spheres, `solimp` the foot solimp and a 0.3 s horizon, '
              '`shrink` the horizon ending at the plan end, `iterations` iterations per solve, '
              'steps between solves, horizon and root weight (the defaults: 2, 4, 0.3 s and '
              '`cost.root` 3). `cost.root`, `cost.torque`: factors on the default '
              'weights; `cost.terminal`: the terminal weight; `solimp`, `solref`, `impratio`, '
              '`elliptic` in the `spheres` stage: set on every geom of the model.')),
    # README.md: the default mode's rows of the same file
    'track_summary': Table(
        rows=(('', 'track_bench.json'),), label='task', expand=track_default_rows,
        command='make track-bench',
        columns=(
            Column('final / max root error [cm]', lambda d: (
                f"{100 * d['final_root_error_m']:.1f} / {100 * d['max_root_error_m']:.1f}")),
            Column('final pitch error [rad]', 'final_pitch_error_rad', fixed(3)),
            Column('torque executed / planned', 'torque_ratio', fixed(2)),
            Column('fell', 'fell', yes_no),
        )),
    # benchmarks/README.md: our SCP iteration against the CVXPY baseline (keys of bench.py's
    # --json output, as documented in benchmarks/README.md)
    'bench': Table(
        rows=tuple((f'`{r}`', f'bench/{r}.json') for r in ('monopod', 'biped', 'half_cheetah')),
        label='robot',
        command='make bench',
        columns=(
            Column('N', 'nodes', integer),
            Column('iterations', 'iterations', integer),
            Column('ours: iteration [ms]', 'ours.iteration_ms', fixed(1)),
            Column('Clarabel share', 'ours.solve_fraction', percent(0)),
            Column('baseline (per node)', 'baseline.status', code),
            Column('baseline timings from', 'baseline.timings_from', text),
            Column('baseline: iteration [ms]', 'baseline.iteration_ms', fixed(1)),
            Column('speedup per iteration', 'speedup_per_iteration', sig(2)),
            Column('speedup, whole run', 'speedup', sig(2)),
        ),
        missing='No benchmark run is committed yet.'),
}


# ------------------------------------------------------------------------------------------------
# rendering
# ------------------------------------------------------------------------------------------------
def lookup(data, key, where):
    """``data`` at the dotted path ``key`` (list indices allowed), or ``key(data)``."""
    if callable(key):
        try:
            return key(data)
        except (KeyError, IndexError, TypeError) as exc:
            raise SpecError(f'{where}: {key.__name__} failed on this file ({exc!r})') from None
    value = data
    for part in key.split('.'):
        if isinstance(value, dict) and part in value:
            value = value[part]
        elif isinstance(value, list) and part.isdigit() and int(part) < len(value):
            value = value[int(part)]
        else:
            raise SpecError(f'{where}: no key {key!r} in this file')
    return value


def _row(cells):
    return '| ' + ' | '.join(c.replace('|', '\\|') for c in cells) + ' |'


def render(name, spec, root):
    """The lines between the markers of table ``name``."""
    paths = [os.path.join(root, RESULTS, p) for _, p in spec.rows]
    absent = [os.path.join(RESULTS, p) for (_, p), full in zip(spec.rows, paths)
              if not os.path.isfile(full)]
    files = ', '.join(f'`{p}`' for _, p in spec.rows)
    if absent:
        return ['', f'*Not measured yet: {", ".join(f"`{a}`" for a in absent)} '
                    f'{"is" if len(absent) == 1 else "are"} not committed; `{spec.command}` '
                    f'writes {"it" if len(absent) == 1 else "them"}.'
                    f'{" " + spec.missing if spec.missing else ""}*', '']
    if spec.placeholder_keys:
        raise SpecError(f'table {name!r}: its files are committed, but its key names are '
                        'placeholders; check them against the files and set '
                        'placeholder_keys=False in scripts/render_tables.py')
    data = []
    for (label, rel), full in zip(spec.rows, paths):
        with open(full) as f:
            data.append((label, rel, json.load(f)))
    if spec.expand is not None:
        try:
            args = (os.path.join(root, RESULTS),) if spec.expand_reads else ()
            data = [(label, rel, row) for _, rel, d in data
                    for label, row in spec.expand(d, *args)]
        except (KeyError, IndexError, TypeError) as exc:
            raise SpecError(f'table {name!r}: {spec.expand.__name__} failed on its file '
                            f'({exc!r})') from None
    cells = [[c.fmt(lookup(d, c.key, f'table {name!r}, {os.path.join(RESULTS, rel)}, '
                                     f'column {c.header!r}')) for c in spec.columns]
             for _, rel, d in data]
    if spec.transpose:
        header = [spec.label] + [label for label, _, _ in data]
        body = [[c.header] + [row[k] for row in cells] for k, c in enumerate(spec.columns)]
    else:
        header = [spec.label] + [c.header for c in spec.columns]
        body = [[label] + row for (label, _, _), row in zip(data, cells)]
    lines = ['', _row(header), _row(['---'] * len(header))] + [_row(r) for r in body]
    lines += ['', f'<sub>Rendered by `scripts/render_tables.py` from {files} under '
                  f'`{RESULTS}/`, written by `{spec.command}`.'
                  f'{" " + spec.note if spec.note else ""}</sub>', '']
    return lines


def documents(root):
    out = []
    for pattern in DOCS:
        out += sorted(glob.glob(os.path.join(root, pattern)))
    return out


def rewrite(path, root, tables):
    """(new text, [names of the tables found]) of the document at ``path``."""
    with open(path, encoding='utf-8') as f:
        lines = f.read().split('\n')
    out, found, k = [], [], 0
    rel = os.path.relpath(path, root)
    while k < len(lines):
        m = BEGIN.fullmatch(lines[k].strip())
        out.append(lines[k])
        k += 1
        if not m:
            continue
        name = m.group(1)
        if name not in tables:
            raise SpecError(f'{rel}:{k}: unknown table {name!r} (known: {", ".join(tables)})')
        end = next((j for j in range(k, len(lines)) if lines[j].strip() == END), None)
        if end is None or any(BEGIN.fullmatch(lines[j].strip()) for j in range(k, end)):
            raise SpecError(f'{rel}:{k}: table {name!r} has no {END} before the next table')
        out += render(name, tables[name], root)
        out.append(lines[end])
        found.append(name)
        k = end + 1
    return '\n'.join(out), found


def run(root, check, tables=None, out=sys.stdout):
    tables = TABLES if tables is None else tables
    stale, placed = [], set()
    for path in documents(root):
        new, found = rewrite(path, root, tables)
        placed.update(found)
        with open(path, encoding='utf-8') as f:
            old = f.read()
        if new == old:
            continue
        rel = os.path.relpath(path, root)
        if not check:
            with open(path, 'w', encoding='utf-8') as f:
                f.write(new)
            print(f'render_tables: rewrote {rel} ({", ".join(found)})', file=out)
            continue
        old_blocks = _blocks(old)
        new_blocks = _blocks(new)
        for name in found:
            if old_blocks.get(name) != new_blocks.get(name):
                srcs = ', '.join(os.path.join(RESULTS, p) for _, p in tables[name].rows)
                stale.append(name)
                print(f'render_tables: {rel}: table {name!r} differs from {srcs}', file=out)
                diff = difflib.unified_diff(old_blocks.get(name, []), new_blocks.get(name, []),
                                            'in the document', 'from the files', lineterm='',
                                            n=0)
                for line in list(diff)[2:12]:
                    print('    ' + line, file=out)
    nowhere = sorted(set(tables) - placed)
    if nowhere:
        raise SpecError(f'table(s) {", ".join(nowhere)} placed in no document '
                        f'({", ".join(DOCS)})')
    if stale:
        print('render_tables: run `python scripts/render_tables.py` and commit the documents',
              file=out)
        return 1
    return 0


def _blocks(textual):
    """{table name: its lines} of a document's text."""
    blocks, lines, k = {}, textual.split('\n'), 0
    while k < len(lines):
        m = BEGIN.fullmatch(lines[k].strip())
        k += 1
        if m:
            end = next((j for j in range(k, len(lines)) if lines[j].strip() == END), len(lines))
            blocks[m.group(1)] = lines[k:end]
            k = end
    return blocks


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--check', action='store_true',
                   help='change nothing; exit 1 when a table differs from its files')
    p.add_argument('--root', default=ROOT, help='the checkout (default: this script\'s)')
    args = p.parse_args(argv)
    try:
        return run(os.path.abspath(args.root), args.check)
    except SpecError as exc:
        print(f'render_tables: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
