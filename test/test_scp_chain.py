"""``scp.chain`` and ``scp.renumbered``: two SCP runs reported as one, on hand-built results."""
import dataclasses

import numpy as np
import pytest

from ciscvx_core import scp
from ciscvx_core.outcome import Outcome
from ciscvx_core.scp import IterationRecord, ScpResult


def _records(n, delta):
    return [IterationRecord(iteration=j + 1, delta=delta, J_px=0.1 / (j + 1), J_ep=0.0,
                            cost=float(j), subproblem_status='solved',
                            phase_ms={'solve': 1.0}, elapsed_s=0.01 * (j + 1))
            for j in range(n)]


def _result(status, n, *, z, delta, best, phase, message, t=1.0):
    return ScpResult(status=status, message=message, iterations=n, z=np.asarray(z, float),
                     history=_records(n, delta), delta=delta, J_px=0.5 * delta,
                     J_ep=0.1 * delta, cost=10 * delta, solve_time_s=t, phase_ms=phase,
                     best_iteration=best)


@pytest.fixture
def first():
    return _result(Outcome.CONVERGED, 3, z=[1.0, 2.0], delta=1e-3, best=3,
                   phase={'linearize': 2.0, 'solve': 5.0}, message='first converged', t=2.0)


def _second(status, n=2, message='second'):
    return _result(status, n, z=[3.0, 4.0], delta=2e-3, best=n,
                   phase={'solve': 1.5, 'other': 0.25}, message=message, t=0.5)


def test_chain_sums_iterations_times_and_phases_and_renumbers_the_second_history(first):
    second = _second(Outcome.CONVERGED)
    out = scp.chain(first, second, used=True)
    assert out.iterations == 5
    assert [r.iteration for r in out.history] == [1, 2, 3, 4, 5]
    assert out.history[3] == dataclasses.replace(second.history[0], iteration=4)
    assert out.solve_time_s == pytest.approx(2.5)
    assert out.phase_ms == {'linearize': 2.0, 'solve': 6.5, 'other': 0.25}
    # the inputs are untouched
    assert [r.iteration for r in second.history] == [1, 2] and first.iterations == 3


def test_chain_takes_the_iterate_and_figures_of_the_used_run(first):
    second = _second(Outcome.CONVERGED)
    used = scp.chain(first, second, used=True, label='refinement')
    np.testing.assert_array_equal(used.z, second.z)
    assert (used.delta, used.J_px, used.J_ep, used.cost) == (
        second.delta, second.J_px, second.J_ep, second.cost)
    assert used.best_iteration == 3 + 2
    assert used.status == Outcome.CONVERGED
    assert used.message == 'first converged; refinement second'
    kept = scp.chain(first, _second(Outcome.MAX_ITERATIONS), used=False)
    np.testing.assert_array_equal(kept.z, first.z)
    assert (kept.delta, kept.J_px, kept.J_ep, kept.cost) == (
        first.delta, first.J_px, first.J_ep, first.cost)
    assert kept.best_iteration == 3 and kept.iterations == 5


def test_chain_status_a_cancel_of_the_second_run_wins_else_the_first_runs(first):
    canceled = scp.chain(first, _second(Outcome.CANCELED, 1, 'canceled after 1'), used=False)
    assert canceled.status == Outcome.CANCELED and canceled.message == 'canceled after 1'
    np.testing.assert_array_equal(canceled.z, first.z)
    for status in (Outcome.MAX_ITERATIONS, Outcome.TIME_LIMIT,
                   Outcome.SUBPROBLEM_FAILED, Outcome.NUMERICAL_ERROR):
        out = scp.chain(first, _second(status, message=status.value), used=False)
        assert out.status == Outcome.CONVERGED and out.message == 'first converged', status


def test_chain_of_a_second_run_without_iterations(first):
    empty = ScpResult(status=Outcome.CANCELED, message='canceled before any', iterations=0,
                      z=first.z, history=[], delta=first.delta, J_px=np.nan, J_ep=np.nan,
                      cost=np.nan, solve_time_s=0.0, phase_ms={}, best_iteration=0)
    out = scp.chain(first, empty, used=False)
    assert out.iterations == 3 and len(out.history) == 3
    assert out.phase_ms == first.phase_ms and out.status == Outcome.CANCELED


def test_renumbered_shifts_each_record_and_keeps_none():
    assert scp.renumbered(None, 5) is None
    seen = []
    cb = scp.renumbered(seen.append, 5)
    for rec in _records(2, 1e-3):
        cb(rec)
    assert [r.iteration for r in seen] == [6, 7]
    assert seen[0].J_px == _records(1, 1e-3)[0].J_px
