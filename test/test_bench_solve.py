"""``python -m ciscvx_core bench-solve``: the JSON shape other tools read, on faked solves (the
real figures are the committed ``benchmarks/results/bench_solve.json``, not a timed test)."""
import json
import os
from types import SimpleNamespace

import pytest

from ciscvx_core import cli
from ciscvx_core.io import bench_solve
from ciscvx_core.outcome import Outcome
from ciscvx_core.scp.profile import IterationProfile, PhaseProfile
from conftest import REPO

RUN_KEYS = {'status', 'valid', 'iterations', 'iterations_by_phase', 'solve_time_s',
            'compile_time_s', 'torque_cost', 'verification'}


def _fake_result(settings):
    literal = settings.refine_after_stable == 0
    n = (400, 300, 30) if literal else (150, 0, 40)
    names = ('descent', 'tail', 'refine')
    phases = {name: PhaseProfile(iterations=k) for name, k in zip(names, n)}
    return SimpleNamespace(
        status=Outcome.CONVERGED, valid=True, iterations=sum(n), solve_time_s=sum(n) / 20.0,
        compile_time_s=1.5, torque_cost=63.0 if literal else 63.5,
        profile=IterationProfile(phases=phases, updates={}), plan=SimpleNamespace(robot='monopod'),
        verification=SimpleNamespace(as_dict=lambda: {'passed': True, 'max_defect': 1e-6}))


def test_bench_solve_writes_the_issue_shape_with_its_three_runs(tmp_path, monkeypatch):
    from ciscvx_core import pipeline
    seen, warm = [], []

    def fake_solve(task, settings, model=None, warm_start=None, **kw):
        seen.append(settings)
        warm.append((task, warm_start))
        return _fake_result(settings)
    monkeypatch.setattr(pipeline, 'solve', fake_solve)
    out = tmp_path / 'bench.json'
    task = os.path.join(REPO, 'config', 'monopod_reduced.yaml')
    assert cli.main(['bench-solve', '--tasks', task, '--json', str(out), '--no-preload']) == 0
    doc = json.loads(out.read_text())
    assert set(doc) == {'tasks', 'preload', 'literal_settings', 'notes'}
    entry, = doc['tasks']
    assert set(entry) == {'task', 'runs', 'ratio_iterations', 'ratio_time'}
    assert entry['task'] == task and set(entry['runs']) == {'literal', 'default', 'warm'}
    assert any('warm' in n for n in doc['notes'])
    for name in ('literal', 'default', 'warm'):
        run = entry['runs'][name]
        assert set(run) == RUN_KEYS
        assert set(run['iterations_by_phase']) == {'descent', 'tail', 'refine'}
        assert run['iterations'] == sum(run['iterations_by_phase'].values())
        assert run['status'] == 'converged' and run['valid'] is True
        assert run['verification'] == {'passed': True, 'max_defect': 1e-6}
    assert entry['ratio_iterations'] == pytest.approx(190 / 730)
    assert entry['ratio_time'] == pytest.approx(190 / 730)
    assert doc['preload'] == {}
    # the literal run: the task's settings with the speed rules off; the default run: as is
    literal, default, warm_settings = seen
    assert warm_settings == default
    # the warm run: the goal's x moved by +5 %, from the default run's plan
    (task0, none0), (task1, none1), (moved, start) = warm
    assert none0 is None and none1 is None and start.source == 'default'
    assert moved.goal_qpos[0] == pytest.approx(1.05 * task1.goal_qpos[0])
    assert doc['literal_settings'] == bench_solve.LITERAL
    for name, value in bench_solve.LITERAL.items():
        assert getattr(literal, name) == value != getattr(default, name)
    assert (literal.nodes, default.nodes) == (8, 8)       # the task file's own overrides


def test_bench_solve_rejects_an_unknown_run(tmp_path, capsys):
    assert cli.main(['bench-solve', '--tasks', 'x.yaml', '--json', str(tmp_path / 'b.json'),
                     '--runs', 'literal,fast']) == 2
    assert 'unknown run(s) fast' in capsys.readouterr().err


def test_bench_solve_refuses_a_warm_run_without_the_default_run(tmp_path, capsys):
    assert cli.main(['bench-solve', '--tasks', 'x.yaml', '--json', str(tmp_path / 'b.json'),
                     '--runs', 'literal,warm']) == 2
    assert 'add default' in capsys.readouterr().err


def test_the_literal_settings_turn_every_speed_rule_off():
    from ciscvx_core.config import SolverSettings
    s = SolverSettings().replace(**bench_solve.LITERAL)
    assert s.refine_after_stable == 0 and s.homotopy_settle_px == 0.0
    assert s.homotopy_backoff == 0 and s.prox_growth == 1.0 and s.refine_prox_growth == 1.0
    assert s.restart_start_stall == 0 and s.nonfinite_retries == 0


# ------------------------------------------------------------------------------------------------
# --sweep (issue 17, point 3): the grid and the JSON shape, on faked solves
# ------------------------------------------------------------------------------------------------
SWEEP_ROW_KEYS = {'task', 'params', 'status', 'iterations', 'solve_time_s'}


def _fake_sweep_result(task, settings, status=Outcome.CONVERGED):
    from ciscvx_core.scp import IterationRecord
    rec = IterationRecord(250, 5e-3, 1e-7, 1e-9, 0.3, 'solved', {}, 12.5, rule='shrink',
                          violation=1e-8, worst_row='dynamics[k=0, i=3]')
    phases = {name: PhaseProfile(iterations=k)
              for name, k in zip(('descent', 'tail', 'refine'), (200, 0, 50))}
    return SimpleNamespace(
        status=status, valid=status is Outcome.CONVERGED, iterations=250,
        solve_time_s=12.5, torque_cost=400.0, final_time_s=float(task.t_max),
        message=str(status), J_ep=1e-9, delta=5e-3, history=[rec],
        profile=IterationProfile(phases=phases, updates={}), settings=settings,
        refinement=None,
        verification=SimpleNamespace(passed=status is Outcome.CONVERGED, report=''))


def test_sweep_grid_is_the_issues_grid():
    goals = bench_solve.sweep_grid()
    mono = [p for t, p in goals if t == 'config/monopod_flat.yaml']
    biped = [p for t, p in goals if t == 'config/biped_sinusoid.yaml']
    assert len(goals) == len(mono) + len(biped) == 25 + 6
    assert sorted({p['goal_x'] for p in mono}) == [0.3, 0.6, 0.9, 1.2, 1.5]
    assert sorted({p['seed'] for p in mono}) == [0, 1, 2, 3, 4]
    assert sorted({(p['goal_x'], p['amplitude']) for p in biped}) == [
        (x, a) for x in (0.6, 1.0, 1.4) for a in (0.03, 0.06)]
    assert bench_solve.sweep_grid(['biped']) == [
        ('config/biped_sinusoid.yaml', p) for p in biped]
    assert bench_solve.sweep_grid(['monopod'], [('goal_x', (1.2,)), ('seed', (3, 4))]) == [
        ('config/monopod_flat.yaml', {'goal_x': 1.2, 'seed': s}) for s in (3, 4)]
    with pytest.raises(ValueError, match='unknown sweep robot'):
        bench_solve.sweep_grid(['hexapod'])


def test_sweep_task_dict_applies_goal_seed_and_amplitude():
    import yaml
    with open(os.path.join(REPO, 'config', 'monopod_flat.yaml')) as f:
        base = yaml.safe_load(f)
    d = bench_solve.sweep_task_dict(base, {'goal_x': 1.2, 'seed': 3})
    assert d['goal']['qpos'][0] == 1.2 and d['solver']['seed'] == 3
    assert base['goal']['qpos'][0] == 1.0 and base['solver']['seed'] == 0     # a copy
    with open(os.path.join(REPO, 'config', 'biped_sinusoid.yaml')) as f:
        biped = yaml.safe_load(f)
    d = bench_solve.sweep_task_dict(biped, {'goal_x': 0.6, 'amplitude': 0.03})
    assert d['terrain']['amplitude'] == 0.03 and d['terrain']['wavelength'] == 1.0


def test_sweep_start_on_terrain_puts_the_feet_on_the_new_amplitude():
    import numpy as np
    import yaml
    from ciscvx_core.pipeline import robot_model
    from ciscvx_core.transcription.task import _start_signed_distances
    from ciscvx_core.dynamics.terrain import Terrain
    with open(os.path.join(REPO, 'config', 'biped_sinusoid.yaml')) as f:
        biped = yaml.safe_load(f)
    model = robot_model('biped')
    for amplitude in (0.03, 0.06):
        d = bench_solve.start_on_terrain(
            bench_solve.sweep_task_dict(biped, {'amplitude': amplitude}), model)
        sd = _start_signed_distances(model, Terrain('sinusoid', amplitude, 1.0),
                                     np.array(d['initial']['qpos']))
        assert np.min(sd) == pytest.approx(0.0, abs=1e-9)


def test_sweep_writes_rows_after_every_goal_and_the_converged_fraction(tmp_path, monkeypatch):
    from ciscvx_core import pipeline
    out = tmp_path / 'sweep.json'
    seen = []

    def fake_solve(task, settings, model=None, **kw):
        seen.append((float(task.goal_qpos[0]), settings.seed))
        if len(seen) == 2:     # the first goal's row is on disk before the second solve ends
            on_disk = json.loads(out.read_text())['sweep']
            assert [r['params'] for r in on_disk] == [{'goal_x': 0.6, 'seed': 0}]
            return _fake_sweep_result(task, settings, Outcome.MAX_ITERATIONS)
        if len(seen) == 3:
            raise RuntimeError('boom')
        return _fake_sweep_result(task, settings)
    monkeypatch.setattr(pipeline, 'solve', fake_solve)
    assert cli.main(['bench-solve', '--sweep', '--sweep-robots', 'monopod', '--sweep-only',
                     'seed=1', '--sweep-only', 'goal_x=0.3', '--json', str(out)]) == 0
    assert seen == [(0.3, 1)]
    seen.clear()
    assert cli.main(['bench-solve', '--sweep', '--sweep-robots', 'monopod', '--sweep-only',
                     'goal_x=0.6', '--json', str(out), '--set', 'max_iterations=500']) == 0
    doc = json.loads(out.read_text())
    assert set(doc) == {'sweep', 'converged_fraction', 'notes'}
    rows = doc['sweep']
    assert [r['params'] for r in rows] == [{'goal_x': 0.6, 'seed': s} for s in range(5)]
    for row in rows:
        assert SWEEP_ROW_KEYS <= set(row) and row['task'] == 'config/monopod_flat.yaml'
    assert [r['status'] for r in rows] == ['converged', 'max_iterations', 'exception',
                                           'converged', 'converged']
    assert rows[0]['worst_row'] == 'dynamics[k=0, i=3]' and rows[0]['iterations'] == 250
    assert rows[0]['algorithm1_end']['mode'] == 'settled'
    assert 'RuntimeError: boom' in rows[2]['message']
    assert doc['converged_fraction'] == pytest.approx(3 / 5)
    # --sweep-keep adds to the file's other rows
    assert cli.main(['bench-solve', '--sweep', '--sweep-robots', 'monopod', '--sweep-only',
                     'goal_x=0.3', '--sweep-only', 'seed=0', '--json', str(out),
                     '--sweep-keep']) == 0
    doc = json.loads(out.read_text())
    assert len(doc['sweep']) == 6 and doc['converged_fraction'] == pytest.approx(4 / 6)


def test_bench_solve_needs_tasks_or_sweep(tmp_path, capsys):
    assert cli.main(['bench-solve', '--json', str(tmp_path / 'b.json')]) == 2
    assert '--tasks is required' in capsys.readouterr().err


def test_failure_diagnosis_tells_a_cycle_from_a_stall():
    def rows(J_ep, violation):
        return [dict(phase='tail', J_px=1e-4, J_ep=J_ep, violation=violation,
                     worst_row='dynamics[k=2, i=14]')] * 50 + [
            dict(phase='refine', J_px=1e-7, J_ep=0.0, violation=0.0, worst_row='')] * 5
    cycle = bench_solve.failure_diagnosis(rows(1e-10, 1e-2), 1e-5)
    assert cycle['mode'] == 'cycle' and cycle['window'] == 50
    assert cycle['worst_row'] == 'dynamics[k=2, i=14]'
    assert bench_solve.failure_diagnosis(rows(2e-3, 3e-3), 1e-5)['mode'] == 'stall'
    assert bench_solve.failure_diagnosis(rows(1e-10, 1e-9), 1e-5)['mode'] == 'settled'
    assert bench_solve.failure_diagnosis([], 1e-5) == {}
