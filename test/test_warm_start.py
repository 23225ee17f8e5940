"""Warm starts from earlier plans (``ciscvx_core.warm_start``): the plan cache, the warm-started
solve, a gait library's plans, ``solve --warm-start`` and the planner's parameters.

The solves are the reduced monopod task of ``config/monopod_reduced.yaml`` (0.2 m forward, 8
nodes): its naive solve is shared by the module, and the warm-started solves of nearby goals
(0.21 m: +5 %, 0.225 m, 0.23 m) from it take a handful of iterations each. The naive solve they
are compared with is the 0.2 m one (``benchmarks/results/warm_start.json``: the naive solve of
0.21 m takes as many iterations), which keeps the module to one long solve.
"""
import dataclasses
import json
import math
import os
from types import SimpleNamespace

import numpy as np
import pytest

import ciscvx_core  # noqa: F401  (float64, XLA flags)
from ciscvx_core import cli
from ciscvx_core import warm_start as ws
from ciscvx_core.dynamics.terrain import Terrain
from ciscvx_core.io.outputs import write_outputs
from ciscvx_core.io.tasks import load_task_file
from ciscvx_core.pipeline import build_problem, robot_model, solve
from ciscvx_core.transcription.task import Task
from ciscvx_core.transcription.trajectory import plan_from_solution
from conftest import REPO

TASK = os.path.join(REPO, 'config', 'monopod_reduced.yaml')


# ------------------------------------------------------------------------- the cache, no solves
def _plan(x_end, robot='monopod', kind='flat', nodes=8):
    """A stand-in plan: the fields a cache entry reads (start at x = 0, end at ``x_end``)."""
    qpos = np.zeros((3, 4))
    qpos[-1, 0] = x_end
    return SimpleNamespace(robot=robot, terrain=Terrain(kind, 0.05 if kind != 'flat' else 0.0),
                           qpos=qpos, qvel=np.zeros((3, 4)), t_nodes=np.linspace(0, 1, nodes))


def _task(x_goal, robot='monopod', kind='flat'):
    nan = math.nan
    return Task(robot=robot, terrain=Terrain(kind, 0.05 if kind != 'flat' else 0.0),
                initial_qpos=np.zeros(4), initial_qvel=np.zeros(4),
                goal_qpos=np.array([x_goal, nan, nan, nan]), goal_qvel=np.full(4, nan),
                t_min=0.4, t_max=1.0)


def test_cache_picks_the_plan_whose_goal_is_nearest():
    cache = ws.PlanCache(size=8, radius=0.2)
    for x in (0.2, 0.4, 0.6):
        cache.add(f'x{x}', _plan(x))
    entry, d = cache.match(_task(0.45))
    assert entry.source == 'x0.4' and d == pytest.approx(0.05)
    assert cache.nearest(_task(0.45)) is entry
    assert cache.nearest(_task(0.21)).source == 'x0.2'
    assert cache.nearest(_task(0.9)) is None                   # 0.3 away: beyond the radius
    assert cache.nearest(_task(0.9), radius=0.5).source == 'x0.6'
    warm = cache.warm_start(_task(0.58))
    assert warm.source == 'x0.6' and warm.how == 'iterate-tail'


def test_cache_ignores_another_robot_terrain_kind_or_node_count():
    cache = ws.PlanCache(size=8, radius=10.0)
    cache.add('biped', _plan(0.2, robot='biped'))
    cache.add('wavy', _plan(0.2, kind='sinusoid'))
    cache.add('n5', _plan(0.2, nodes=5))
    assert cache.nearest(_task(0.2)).source == 'n5'         # the one flat monopod plan
    assert cache.nearest(_task(0.2), nodes=8) is None          # ... has 5 nodes
    assert cache.nearest(_task(0.2), nodes=5).source == 'n5'
    assert cache.nearest(_task(0.2, kind='sinusoid')).source == 'wavy'
    assert cache.nearest(_task(0.2, robot='biped')).source == 'biped'
    assert cache.nearest(_task(0.2, robot='half_cheetah')) is None
    assert ws.task_distance(_task(0.2), ws.CacheEntry.of_plan('b', _plan(0.2, 'biped'))) \
        == math.inf


def test_cache_size_zero_keeps_nothing_and_lru_evicts_the_least_recently_used():
    off = ws.PlanCache(size=0)
    assert off.add('a', _plan(0.2)) is None and len(off) == 0
    assert off.nearest(_task(0.2)) is None
    cache = ws.PlanCache(size=2, radius=1.0)
    cache.add('a', _plan(0.2))
    cache.add('b', _plan(0.4))
    assert cache.nearest(_task(0.2)).source == 'a'         # a is now the most recent
    cache.add('c', _plan(0.6))
    assert [e.source for e in cache.entries()] == ['a', 'c']  # b went out
    cache.configure(size=1)
    assert [e.source for e in cache.entries()] == ['c']
    cache.configure(size=0)
    assert len(cache) == 0


# ------------------------------------------------------------------------- solves
@pytest.fixture(scope='module')
def solved():
    """The task, its naive solve (0.2 m: ``base`` and ``naive``) and the +5 % task (0.21 m)."""
    task, settings, model = load_task_file(TASK, robot_model)
    base = solve(task, settings, model=model)
    assert base.valid, base.message
    return SimpleNamespace(task=task, settings=settings, model=model, base=base,
                           moved=_moved(task, 0.21), naive=base)


def _moved(task, x):
    goal = np.array(task.goal_qpos, dtype=float)
    goal[0] = x
    return dataclasses.replace(task, goal_qpos=goal)


def test_iterate_from_plan_is_the_solve_s_own_iterate(solved):
    problem = build_problem(solved.task, solved.settings, solved.model)
    z = ws.iterate_from_plan(problem, solved.base.plan)
    again = plan_from_solution(problem, problem.layout.unpack(z))
    plan = solved.base.plan
    np.testing.assert_allclose(again.t_nodes, plan.t_nodes, atol=1e-12)
    np.testing.assert_allclose(again.tau, plan.tau, atol=1e-9)
    np.testing.assert_allclose(again.contact_force, plan.contact_force, atol=1e-9)
    # the states re-integrated from the node states: equal up to the plan's shooting defects
    np.testing.assert_allclose(again.qpos, plan.qpos, atol=2e-3)
    five = build_problem(solved.task, solved.settings.replace(nodes=5), solved.model)
    assert ws.iterate_from_plan(five, plan) is None


def test_warm_started_reduced_solve_converges_in_fewer_iterations_and_verifies(solved):
    warm = solve(solved.moved, solved.settings, model=solved.model,
                 warm_start=ws.WarmStart('base', solved.base.plan))
    assert warm.valid and warm.status == 'converged', warm.message
    assert warm.verification.passed, warm.verification.report
    assert warm.warm_start == 'base' and solved.naive.warm_start == ws.NAIVE
    assert warm.iterations <= 60 < solved.naive.iterations
    assert warm.iterations < solved.naive.iterations
    last = warm.history[-1]                          # the same convergence test
    assert last.J_px <= solved.settings.eps_px and last.J_ep <= solved.settings.eps_ep
    assert warm.torque_cost <= 1.05 * solved.naive.torque_cost
    # a plan of another node count cannot seed the iterate: the solve starts naive, says so
    other = solve(solved.moved, solved.settings.replace(max_iterations=1), model=solved.model,
                  warm_start=ws.WarmStart('base', solved.base.plan.replace(
                      t_nodes=solved.base.plan.t_nodes[:5])))
    assert other.warm_start == ws.NAIVE


def _library(tmp_path, goals):
    """A library directory as ``ciscvx_core batch`` writes it: ``goals`` is a list of
    ``(id, x, result or None)``; None is a failed goal (no files)."""
    rows = []
    for gid, x, result in goals:
        row = dict(id=gid, params={'goal.qpos.0': x}, status='max_iterations', valid=False,
                   iterations=0, solve_time_s=0.0, torque_cost=None, summary=None,
                   solution=None)
        if result is not None:
            write_outputs(result, str(tmp_path / 'goals' / gid), figures=False)
            row.update(status=str(result.status), valid=bool(result.valid),
                       iterations=result.iterations, solve_time_s=result.solve_time_s,
                       torque_cost=result.torque_cost, summary=f'goals/{gid}/summary.json',
                       solution=f'goals/{gid}/solution.npz')
        rows.append(row)
    (tmp_path / 'index.json').write_text(json.dumps({'goals': rows}))
    return tmp_path


@pytest.fixture(scope='module')
def library(solved, tmp_path_factory):
    """Grid points 0.20 (the naive base plan), 0.23 (warm-solved from it) and a failed 0.26."""
    far = solve(_moved(solved.task, 0.23), solved.settings, model=solved.model,
                warm_start=ws.WarmStart('base', solved.base.plan))
    assert far.valid, far.message
    return _library(tmp_path_factory.mktemp('library'),
                    [('x0.20', 0.20, solved.base), ('x0.23', 0.23, far), ('x0.26', 0.26, None)])


def test_library_loads_its_valid_plans_and_picks_the_nearest(solved, library):
    cache = ws.PlanCache(size=0, radius=0.05)              # library plans serve with size 0
    added, skipped = cache.load_library(str(library))
    assert added == 2 and skipped == [] and len(cache) == 2
    assert cache.nearest(_moved(solved.task, 0.205)).source == 'x0.20'
    assert cache.nearest(_moved(solved.task, 0.225)).source == 'x0.23'
    assert cache.nearest(_moved(solved.task, 0.30)) is None     # 0.07 from 0.23
    with pytest.raises(ValueError, match='index.json'):
        ws.PlanCache().load_library(str(library / 'goals'))


def test_library_warm_start_converges_in_fewer_iterations_than_naive(solved, library):
    warm = ws.warm_start_from_dir(str(library), solved.moved, solved.settings.nodes)
    assert warm.source == 'x0.20' and warm.distance == pytest.approx(0.01, abs=1e-3)
    result = solve(solved.moved, solved.settings, model=solved.model, warm_start=warm)
    assert result.valid and result.verification.passed, result.message
    assert result.warm_start == 'x0.20'
    assert result.iterations < solved.naive.iterations


def test_solve_command_warm_start_from_a_solve_dir_and_from_a_library(solved, library,
                                                                      tmp_path):
    import yaml
    with open(TASK) as f:
        doc = yaml.safe_load(f)
    doc['goal']['qpos'][0] = 0.21
    task_file = tmp_path / 'moved.yaml'
    task_file.write_text(yaml.safe_dump(doc))
    earlier = str(library / 'goals' / 'x0.20')
    for source, expect in ((earlier, earlier), (str(library), 'x0.20')):
        out = tmp_path / os.path.basename(source)
        rc = cli.main(['solve', '--task', str(task_file), '--out', str(out), '--no-figures',
                       '--quiet', '--warm-start', source])
        summary = json.loads((out / 'summary.json').read_text())
        assert rc == 0 and summary['valid'], summary['message']
        assert summary['warm_start'] == expect
        assert summary['iterations'] < solved.naive.iterations
    assert cli.main(['solve', '--task', str(task_file), '--out', str(tmp_path / 'x'),
                     '--warm-start', str(tmp_path)]) == 2          # neither npz nor index


# ------------------------------------------------------------------------- the planner
def _goal(solved, request_id, x, **overrides):
    from ciscvx_interfaces.msg import GoalState
    from diagnostic_msgs.msg import KeyValue
    task = solved.task
    g = GoalState(request_id=request_id, robot='monopod', min_final_time=task.t_min,
                  max_final_time=task.t_max)
    g.terrain.type = 'flat'
    g.initial_qpos = [float(v) for v in task.initial_qpos]
    g.initial_qvel = [float(v) for v in task.initial_qvel]
    g.goal_qpos = [x, math.nan, math.nan, math.nan]
    g.solver_overrides = [KeyValue(key=k, value=str(v)) for k, v in overrides.items()]
    return g


def _planner(ros, solved, **extra):
    from rclpy.parameter import Parameter

    from ciscvx_ros.planner import PlannerNode
    values = {'robots': ['monopod'], 'preload_terrains': ['flat'], 'solver.nodes': 8,
              'solver.substeps': 8}
    values.update(extra)
    overrides = [Parameter(k, value=v) for k, v in values.items()]
    return ros.add(PlannerNode(context=ros.context, parameter_overrides=overrides))


def _plan_goal(planner, goal):
    """Validate and solve one goal the way the scheduler's worker does; the action result."""
    from ciscvx_ros.planner.node import GoalJob
    job = GoalJob(goal, 'topic')
    assert planner._validate(job) is None
    return planner._solve(job)


def test_planner_parameters_declared_and_validated(ros, solved):
    from rclpy.parameter import Parameter
    planner = _planner(ros, solved)
    assert planner.get_parameter('plan_cache_size').value == ws.DEFAULT_SIZE == 32
    assert planner.get_parameter('warm_start_radius').value == ws.DEFAULT_RADIUS
    assert planner.get_parameter('plan_library').value == ''
    assert planner.describe_parameter('plan_cache_size').integer_range[0].from_value == 0
    assert planner.describe_parameter('plan_library').read_only
    for bad in (Parameter('plan_cache_size', value=-1),
                Parameter('warm_start_radius', value=-0.5)):
        assert not planner.set_parameters([bad])[0].successful
    ok = planner.set_parameters([Parameter('plan_cache_size', value=3),
                                 Parameter('warm_start_radius', value=0.1)])
    assert all(r.successful for r in ok)
    assert (planner.plan_cache.size, planner.plan_cache.radius) == (3, 0.1)


def test_planner_starts_from_the_nearest_library_plan_then_from_its_own(ros, solved, library):
    from rclpy.parameter import Parameter
    planner = _planner(ros, solved, plan_library=str(library), warm_start_radius=0.05)
    assert len(planner.plan_cache) == 2
    first = _plan_goal(planner, _goal(solved, 'near-0.23', 0.225)).plan
    assert first.valid and first.stats.warm_start == 'x0.23', first.message
    assert first.stats.iterations < solved.naive.iterations
    again = _plan_goal(planner, _goal(solved, 'repeat', 0.226)).plan
    assert again.valid and again.stats.warm_start == 'near-0.23'   # its own plan, nearer
    # plan_cache_size 0: the planner keeps none of its plans (the library's stay)
    assert planner.set_parameters([Parameter('plan_cache_size', value=0)])[0].successful
    assert [e.source for e in planner.plan_cache.entries()] == ['x0.20', 'x0.23']
    far = _plan_goal(planner, _goal(solved, 'far', 0.5, max_iterations=2)).plan  # none near
    assert far.stats.warm_start == ws.NAIVE
