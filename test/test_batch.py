"""Gait-library batches (``ciscvx_core.batch``): grid files, and a tiny batch on Ray's local
cluster (one CPU, one worker) of the reduced monopod task.

One module-scoped batch of two goals serves the Ray tests: goal 0.2 m with the task's settings
(converges) and goal 0.25 m with ``solver.max_iterations: 1`` (fails fast, ``max_iterations``).
A rerun with a third goal whose value the task validation rejects checks resume: only the new
goal is solved, the two rows and their files stay as they were.
"""
import json
import os

import pytest
import yaml

from ciscvx_core.batch.grid import GridError, goal_id, load_grid, parse_grid

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BASE = os.path.join(REPO, 'config', 'monopod_reduced.yaml')


def base_task():
    with open(BASE) as f:
        return yaml.safe_load(f)


def grid(vary, mode='product', **extra):
    return parse_grid(dict(base=BASE, mode=mode, vary=vary, **extra), path='grid.yaml')


# ------------------------------------------------------------------------------------------
# grid files (no Ray)
# ------------------------------------------------------------------------------------------
def test_grid_product_is_the_cartesian_product_with_the_last_key_fastest():
    g = grid({'goal.qpos.0': [0.15, 0.2, 0.25], 'solver.seed': [0, 1]})
    assert len(g.goals) == 6 and g.keys == ('goal.qpos.0', 'solver.seed')
    assert [tuple(x.params.values()) for x in g.goals] == [
        (0.15, 0), (0.15, 1), (0.2, 0), (0.2, 1), (0.25, 0), (0.25, 1)]
    last = g.goals[-1].task
    assert last['goal']['qpos'] == [0.25, None, None, None]
    assert last['solver'] == {'nodes': 8, 'substeps': 8, 'seed': 1}
    assert last['name'] == g.goals[-1].id
    assert base_task()['goal']['qpos'][0] == 0.2          # the base is not changed


def test_grid_zip_pairs_the_lists_element_wise_and_set_applies_to_every_goal():
    g = grid({'goal.qpos.0': [0.2, 0.3], 'horizon.max': [1.0, 1.5]}, mode='zip',
             set={'terrain.type': 'sinusoid', 'terrain.amplitude': 0.02,
                  'terrain.wavelength': 1.0})
    assert [x.params for x in g.goals] == [{'goal.qpos.0': 0.2, 'horizon.max': 1.0},
                                           {'goal.qpos.0': 0.3, 'horizon.max': 1.5}]
    assert g.goals[1].task['horizon'] == {'min': 0.4, 'max': 1.5}
    assert g.goals[0].task['terrain'] == {'type': 'sinusoid', 'amplitude': 0.02,
                                          'wavelength': 1.0}


def test_goal_ids_come_from_the_values_so_a_reordered_grid_keeps_them():
    a = grid({'goal.qpos.0': [0.2, 0.3], 'solver.seed': [0]})
    b = grid({'solver.seed': [0], 'goal.qpos.0': [0.3, 0.2]})
    assert {x.id for x in a.goals} == {x.id for x in b.goals}
    assert len({x.id for x in a.goals}) == 2
    assert goal_id({'a': 1}) == goal_id({'a': 1}) != goal_id({'a': 2})


@pytest.mark.parametrize('vary, words', [
    ({'goal.qpos.4': [0.1]}, ['goal.qpos.4', 'index', '0..3']),
    ({'goal.qpso.0': [0.1]}, ['goal.qpso.0', 'goal.qpos.N']),
    ({'goal.qvel.0': [0.1]}, ['no list goal.qvel']),
    ({'solver.max_iteration': [1]}, ['max_iteration', 'did you mean', 'max_iterations']),
    ({'terrain.height': [0.1]}, ['terrain.height', 'terrain.amplitude']),
    ({'robot': ['biped']}, ["'robot'", 'a key starts with']),
    ({'goal.qpos.0': 0.1}, ['goal.qpos.0', 'non-empty list']),
    ({'goal.qpos.0': []}, ['non-empty list']),
    ({'goal.qpos.0': [[0.1]]}, ['numbers, strings']),
    ({}, ['vary must be a non-empty mapping']),
])
def test_grid_with_a_bad_key_or_value_list_is_a_clear_error(vary, words):
    with pytest.raises(GridError) as err:
        grid(vary)
    for word in words:
        assert word in str(err.value), str(err.value)


def test_grid_file_errors_name_the_problem(tmp_path):
    with pytest.raises(GridError, match='mode zip needs lists of one length.*2.*3'):
        grid({'goal.qpos.0': [0.2, 0.3], 'solver.seed': [0, 1, 2]}, mode='zip')
    with pytest.raises(GridError, match="mode must be one of product, zip, got 'cross'"):
        grid({'goal.qpos.0': [0.2]}, mode='cross')
    with pytest.raises(GridError, match="unknown grid key.*'vari'"):
        parse_grid({'base': BASE, 'vari': {}}, path='g.yaml')
    with pytest.raises(GridError, match='same values'):
        grid({'goal.qpos.0': [0.2, 0.2]})
    with pytest.raises(GridError, match='both in set and in vary'):
        grid({'goal.qpos.0': [0.2]}, set={'goal.qpos.0': 0.3})
    with pytest.raises(GridError, match='cannot read base task file'):
        parse_grid({'base': str(tmp_path / 'none.yaml'), 'vary': {'solver.seed': [0]}})
    path = tmp_path / 'g.yaml'
    path.write_text('base: [unclosed\n')
    with pytest.raises(GridError, match='not valid YAML'):
        load_grid(path)


def test_shipped_library_grid_is_twelve_step_lengths_of_the_flat_monopod():
    g = load_grid(os.path.join(REPO, 'config', 'library_monopod.yaml'))
    steps = [x.params['goal.qpos.0'] for x in g.goals]
    assert len(steps) == 12 and steps[0] == 0.3 and steps[-1] == 1.4
    assert all(abs(b - a - 0.1) < 1e-9 for a, b in zip(steps, steps[1:]))
    assert g.base.endswith('monopod_flat.yaml')


def test_cli_batch_with_a_bad_grid_exits_2_before_starting_ray(tmp_path, capsys):
    from ciscvx_core.cli import main
    path = tmp_path / 'g.yaml'
    path.write_text(yaml.safe_dump({'base': BASE, 'vary': {'solver.nodez': [8]}}))
    assert main(['batch', '--grid', str(path), '--out', str(tmp_path / 'lib')]) == 2
    assert 'did you mean nodes' in capsys.readouterr().err
    assert not (tmp_path / 'lib').exists()


def test_a_second_driver_on_the_same_library_folder_is_refused(tmp_path):
    from ciscvx_core.batch.index import LibraryError
    from ciscvx_core.batch.runner import library_lock, run_batch
    with library_lock(str(tmp_path)):
        with pytest.raises(LibraryError, match='another batch is writing'):
            run_batch(grid({'solver.seed': [0]}), str(tmp_path), progress=False)
    assert not (tmp_path / 'index.json').exists()


# ------------------------------------------------------------------------------------------
# a tiny batch on Ray's local cluster
# ------------------------------------------------------------------------------------------
GOOD, FAILING, INVALID = 0.2, 0.25, 1e6     # INVALID: beyond limits.py's 100 m


def tiny_grid(goals):
    return grid({'goal.qpos.0': [g for g, _ in goals],
                 'solver.max_iterations': [m for _, m in goals]}, mode='zip')


@pytest.fixture(scope='module')
def ray_session():
    """Ray's local cluster with one CPU, started once for the module's batches."""
    ray = pytest.importorskip('ray')
    ray.init(num_cpus=1, include_dashboard=False, logging_level='WARNING')
    try:
        yield ray
    finally:
        ray.shutdown()


@pytest.fixture(scope='module')
def library(ray_session, tmp_path_factory):
    """The two-goal batch (one worker), then its rerun with a third goal."""
    from ciscvx_core.batch.runner import run_batch
    out = str(tmp_path_factory.mktemp('library'))
    first = run_batch(tiny_grid([(GOOD, 2000), (FAILING, 1)]), out, workers=1, progress=False)
    with open(os.path.join(out, 'index.json')) as f:
        index1 = json.load(f)
    stamps = {name: os.stat(os.path.join(out, 'goals', name, 'solution.npz')).st_mtime_ns
              for name in os.listdir(os.path.join(out, 'goals'))}
    again = run_batch(tiny_grid([(GOOD, 2000), (FAILING, 1), (INVALID, 2000)]), out,
                      workers=1, progress=False)
    with open(os.path.join(out, 'index.json')) as f:
        index2 = json.load(f)
    return dict(out=out, first=first, index1=index1, stamps=stamps, again=again,
                index2=index2)


def test_batch_index_has_a_row_per_goal_with_the_contract_keys(library):
    rows = library['index1']['goals']
    assert library['first'] == dict(library['first'], total=2, skipped=0, solved=2, valid=1,
                                    failed=1, stopped=None, workers=1)
    assert [r['params'] for r in rows] == [
        {'goal.qpos.0': GOOD, 'solver.max_iterations': 2000},
        {'goal.qpos.0': FAILING, 'solver.max_iterations': 1}]
    for row in rows:
        assert {'id', 'params', 'status', 'valid', 'iterations', 'solve_time_s',
                'torque_cost', 'summary', 'solution'} <= set(row)
        assert row['summary'] == f'goals/{row["id"]}/summary.json'
        assert row['solution'] == f'goals/{row["id"]}/solution.npz'
        with open(os.path.join(library['out'], row['summary'])) as f:
            summary = json.load(f)
        assert summary['status'] == row['status'] and summary['iterations'] == row['iterations']
        assert summary['torque_cost'] == pytest.approx(row['torque_cost'])
    good = rows[0]
    assert good['status'] == 'converged' and good['valid'] and good['iterations'] > 1
    assert good['solve_time_s'] > 0 and good['torque_cost'] > 0
    assert good['worker_goal'] == 1 and rows[1]['worker'] == good['worker']   # one actor
    assert library['index1']['grid']['keys'] == ['goal.qpos.0', 'solver.max_iterations']


def test_failing_goal_is_a_row_with_its_status_and_the_batch_goes_on(library):
    bad = library['index1']['goals'][1]
    assert bad['status'] == 'max_iterations' and not bad['valid']
    assert bad['iterations'] == 1 and bad['message']
    assert bad['worker_goal'] == 2                      # the same worker, after the good goal
    assert os.path.exists(os.path.join(library['out'], bad['solution']))   # best iterate


def test_batch_solution_is_a_plan_and_the_page_links_each_gait_figure(library):
    from ciscvx_core.io.outputs import read_npz
    out, good = library['out'], library['index1']['goals'][0]
    plan = read_npz(os.path.join(out, good['solution']))
    assert plan.robot == 'monopod' and abs(plan.qpos[-1, 0] - GOOD) < 1e-3
    assert good['figure'] == f'goals/{good["id"]}/gait.html'
    with open(os.path.join(out, good['figure'])) as f:
        assert '../../plotly.min.js' in f.read()
    assert os.path.getsize(os.path.join(out, 'plotly.min.js')) > 1e6
    with open(os.path.join(out, 'library.html')) as f:
        page = f.read()
    assert 'plotly_click' in page and f'href="{good["figure"]}"' in page      # the table
    assert good['figure'].replace('/', '\\u002f') in page     # a point's customdata (JSON)
    assert 'failed' in page and 'max_iterations' in page


def test_rerun_skips_done_goals_and_solves_only_the_new_one(library):
    again, rows = library['again'], library['index2']['goals']
    assert again == dict(again, total=3, skipped=2, solved=1, valid=0, failed=1)
    assert rows[:2] == library['index1']['goals']
    for name, stamp in library['stamps'].items():      # no file of a done goal rewritten
        path = os.path.join(library['out'], 'goals', name, 'solution.npz')
        assert os.stat(path).st_mtime_ns == stamp
    new = rows[2]
    assert new['params']['goal.qpos.0'] == INVALID
    assert new['status'] == 'invalid_state' and 'outside' in new['message'], new
    assert new['solution'] is None and new['summary'] is None and new['message']


def test_worker_that_dies_is_restarted_and_its_goal_retried_once(
        ray_session, tmp_path, monkeypatch):
    """A stand-in worker (no solve) whose process exits on seed 2's first call and on every
    call of seed 1: seed 2 is retried by Ray and done, seed 1 dies twice and is an
    ``internal_error`` row, and seed 3 is then solved by a fresh worker."""
    from ciscvx_core.batch import runner
    marker = str(tmp_path / 'seed-2-crashed')

    def crashing_worker_class():
        class CrashingWorker(runner.GoalWorker):
            def solve(self, task_dict, figures=True):
                seed = task_dict['solver']['seed']
                if seed == 1 or (seed == 2 and not os.path.exists(marker)):
                    open(marker if seed == 2 else os.devnull, 'a').close()
                    os._exit(1)
                self.goals += 1
                return {'row': dict(status='converged', valid=True, message='stand-in',
                                    iterations=1, solve_time_s=0.0, compile_time_s=0.0,
                                    torque_cost=1.0, final_time_s=1.0, wall_time_s=0.0,
                                    worker=f'{self.name}', worker_goal=self.goals),
                        'files': {}}
        return ray_session.remote(**runner.ACTOR_OPTIONS)(CrashingWorker)

    monkeypatch.setattr(runner, 'worker_class', crashing_worker_class)
    out = str(tmp_path / 'lib')
    summary = runner.run_batch(grid({'solver.seed': [2, 1, 3]}), out, workers=1,
                               progress=False)
    assert summary == dict(summary, total=3, solved=3, valid=2, failed=1)
    with open(os.path.join(out, 'index.json')) as f:
        rows = {r['params']['solver.seed']: r for r in json.load(f)['goals']}
    assert rows[2]['valid'] and os.path.exists(marker)          # died once, retried, done
    assert rows[1]['status'] == 'internal_error' and 'died' in rows[1]['message']
    assert rows[3]['valid'] and rows[3]['worker'] != rows[2]['worker']   # a fresh process
