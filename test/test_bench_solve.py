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
