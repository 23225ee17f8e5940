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
        profile=IterationProfile(phases=phases, updates={}),
        verification=SimpleNamespace(as_dict=lambda: {'passed': True, 'max_defect': 1e-6}))


def test_bench_solve_writes_the_issue_shape_with_literal_and_default_runs(tmp_path, monkeypatch):
    from ciscvx_core import pipeline
    seen = []

    def fake_solve(task, settings, model=None, **kw):
        seen.append(settings)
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
    assert entry['runs']['warm'] is None and any('warm' in n for n in doc['notes'])
    for name in ('literal', 'default'):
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
    literal, default = seen
    assert doc['literal_settings'] == bench_solve.LITERAL
    for name, value in bench_solve.LITERAL.items():
        assert getattr(literal, name) == value != getattr(default, name)
    assert (literal.nodes, default.nodes) == (8, 8)       # the task file's own overrides


def test_bench_solve_rejects_an_unknown_run(tmp_path, capsys):
    assert cli.main(['bench-solve', '--tasks', 'x.yaml', '--json', str(tmp_path / 'b.json'),
                     '--runs', 'literal,fast']) == 2
    assert 'unknown run(s) fast' in capsys.readouterr().err


def test_the_literal_settings_turn_every_speed_rule_off():
    from ciscvx_core.config import SolverSettings
    s = SolverSettings().replace(**bench_solve.LITERAL)
    assert s.refine_after_stable == 0 and s.homotopy_settle_px == 0.0
