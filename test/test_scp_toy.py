"""The SCP loop on a tiny complementarity problem written against the ScpProblem protocol.

    minimize (a - 1)^2 + (b - 0.5)^2   s.t.  FB^delta(a, b) = a + b - sqrt(a^2 + b^2 + delta) <= 0,
                                             a, b >= 0
FB^delta <= 0 is linearized and l1-penalized; the bounds are hard. As delta -> 0 the feasible set
tends to min(a, b) = 0; the better complementary point is (1, 0) (cost 0.25 vs 1 at (0, 0.5)).
"""
import dataclasses
import json

import numpy as np
import pytest

from ciscvx_core import scp
from ciscvx_core.canonical import (Block, Bounds, ConvexSubproblem, GroupData, LinearEquality,
                                   LinearizedEquality,
                                   LinearizedInequality, Objective, Term, VariableLayout)
from ciscvx_core.config import ScpSettings
from ciscvx_core.outcome import Outcome
from ciscvx_core.scp import Linearization, ScpProblem

SETTINGS = ScpSettings(w_px=1.0, w_ep=100.0)


class Toy:
    def __init__(self, extra_groups=(), nan_at=None, flag_nonfinite=False, nan_calls=()):
        self.layout = VariableLayout([Block('ab', (2,), scale=1.0, offset=0.0)])
        idx = self.layout.index('ab')
        groups = [LinearizedInequality('fb', 1, 1, (Term(idx[None, :]),)),
                  Bounds(idx, lo=0.0)] + [g(idx) for g in extra_groups]
        self._sub = ConvexSubproblem(self.layout, groups)
        self.nan_at = nan_at
        self.flag_nonfinite = flag_nonfinite
        self.nan_calls = set(nan_calls)
        self.calls = 0

    def subproblem(self):
        return self._sub

    def linearize(self, z, delta):
        self.calls += 1
        a, b = z
        s = np.sqrt(a * a + b * b + delta)
        g = np.array([[a + b - s]])
        jac = np.array([[[1.0 - a / s, 1.0 - b / s]]])
        finite = True
        if (self.nan_at is not None and self.calls >= self.nan_at) or self.calls in self.nan_calls:
            if self.flag_nonfinite:
                finite = False
            else:
                jac[0, 0, 1] = np.nan
        return Linearization({'fb': GroupData(g, {0: jac})},
                             Objective(np.array([2.0, 2.0]), np.array([-2.0, -1.0])),
                             timings={'fb_ms': 0.0}, finite=finite)


def test_protocol():
    assert isinstance(Toy(), ScpProblem)


def test_converges_to_better_complementary_point():
    records = []
    res = scp.solve(Toy(), np.array([0.5, 0.5]), SETTINGS, callback=records.append)
    assert res.status == Outcome.CONVERGED and res.converged, res.message
    assert res.status == 'converged'
    assert res.delta <= SETTINGS.delta_min
    assert res.J_px <= SETTINGS.eps_px and res.J_ep <= SETTINGS.eps_ep
    a, b = res.z
    assert min(a, b) <= SETTINGS.delta_min          # FB^delta = 0 <=> a b = delta / 2
    assert a == pytest.approx(1.0, abs=2e-3) and b == pytest.approx(0.0, abs=1e-3)
    assert res.cost == pytest.approx(a * a + b * b - 2 * a - b)
    # callback once per iteration, in order, with the documented fields
    assert len(records) == res.iterations == len(res.history)
    assert [r.iteration for r in records] == list(range(1, res.iterations + 1))
    assert records[0].delta == SETTINGS.delta0 and records[0].rule == 'hold'
    for prev, cur in zip(records, records[1:]):
        assert cur.delta == prev.delta_next
    assert set(records[-1].phase_ms) == {'linearize', 'canonicalize', 'solve', 'other'}
    assert records[-1].subproblem_status == 'solved'
    assert res.best_iteration == res.iterations
    assert res.phase_ms['solve'] > 0 and res.solve_time_s > 0


def test_fixed_delta_holds_delta_and_ends_by_the_J_criteria():
    """fixed_delta: no homotopy; every subproblem at delta0, converged once J_px and J_ep meet
    their tolerances (the product a b then sits at the fixed relaxation delta0 / 2)."""
    fixed = SETTINGS.replace(delta0=0.02, delta_min=0.02, fixed_delta=True)
    records = []
    res = scp.solve(Toy(), np.array([0.5, 0.5]), fixed, callback=records.append)
    assert res.status == Outcome.CONVERGED, res.message
    assert 'fixed delta=0.02' in res.message
    assert all(r.delta == 0.02 and r.delta_next == 0.02 and r.rule == 'fixed' for r in records)
    assert res.J_px <= fixed.eps_px and res.J_ep <= fixed.eps_ep
    a, b = res.z
    assert a * b == pytest.approx(0.01, rel=1e-3)


def test_step_is_pure_and_matches_solve():
    prob = Toy()
    s0 = scp.init(prob, np.array([0.5, 0.5]), SETTINGS)
    s1 = scp.step(prob, s0)
    assert s0.iteration == 0 and s1.iteration == 1 and s0.records == ()
    np.testing.assert_array_equal(s0.z, [0.5, 0.5])
    assert s1.delta == SETTINGS.delta0               # first update holds (J_0 = 0)
    s2 = scp.step(prob, s1)
    assert s2.iteration == 2 and s2.delta == pytest.approx(SETTINGS.alpha * SETTINGS.delta0)


def test_recording_problem_keeps_every_linearization_and_changes_nothing():
    z0 = np.array([0.5, 0.5])
    plain = scp.solve(Toy(), z0, SETTINGS)
    rec = scp.RecordingProblem(Toy())
    assert isinstance(rec, ScpProblem) and rec.calls == 0     # forwards other attributes
    state, points = scp.init(rec, z0, SETTINGS), []
    while not state.done:
        points.append((state.z, state.delta))
        state = scp.step(rec, state)
    res = scp.result(state)
    np.testing.assert_array_equal(res.z, plain.z)
    assert res.iterations == plain.iterations == len(rec.log) == len(points)
    for entry, (z, delta) in zip(rec.log, points):
        assert isinstance(entry, scp.RecordedLinearization)
        zbar, d, lin = entry                                     # unpacks as a tuple
        np.testing.assert_array_equal(zbar, z)
        assert d == delta and isinstance(lin, Linearization)
    assert rec.log[0].zbar is not z0                             # a copy


def test_should_stop_cancels_and_returns_best_iterate():
    n_stop = 6
    seen = []
    res = scp.solve(Toy(), np.array([0.5, 0.5]), SETTINGS, callback=seen.append,
                    should_stop=lambda: len(seen) >= n_stop)
    assert res.status == Outcome.CANCELED and 'cancel' in res.message
    assert res.iterations == n_stop
    # reproduce with init/step and pick the best by the documented rule
    prob = Toy()
    state = scp.init(prob, np.array([0.5, 0.5]), SETTINGS)
    iterates = {}
    for _ in range(n_stop):
        state = scp.step(prob, state)
        iterates[state.iteration] = state.z
    keys = {r.iteration: (r.J_ep > SETTINGS.eps_ep, r.J_ep if r.J_ep > SETTINGS.eps_ep else 0.0,
                          r.delta, -r.iteration) for r in state.records}
    best = min(keys, key=keys.get)
    assert res.best_iteration == best
    np.testing.assert_allclose(res.z, iterates[best], rtol=1e-12, atol=1e-12)
    assert res.J_ep == res.history[best - 1].J_ep


def test_infeasible_bounds_end_subproblem_failed():
    res = scp.solve(Toy([lambda idx: Bounds(idx[:1], lo=2.0, hi=1.0, name='bad')]),
                    np.array([0.5, 0.5]), SETTINGS)
    assert res.status == Outcome.SUBPROBLEM_FAILED
    assert 'infeasible' in res.message and "'bad'" in res.message
    assert res.iterations == 1 and res.best_iteration == 0
    np.testing.assert_array_equal(res.z, [0.5, 0.5])


def test_contradictory_hard_rows_end_subproblem_failed():
    def rows(idx):   # a + b = 1 and a + b = 3
        return LinearEquality('sum', 2, 1, (Term(np.stack([idx, idx])),),
                              data=GroupData(np.array([[-1.0], [-3.0]]),
                                             {0: np.ones((2, 1, 2))}))
    res = scp.solve(Toy([rows]), np.array([0.5, 0.5]), SETTINGS)
    assert res.status == 'subproblem_failed' and 'infeasible' in res.message


@pytest.mark.parametrize('flag', [False, True])
@pytest.mark.parametrize('retries', [0, 3])
def test_nan_linearization_ends_numerical_error(flag, retries):
    """NaN from the 4th linearization on (at z_3, then at z_2 the rejection went back to):
    with or without rejections, the run ends with numerical_error at a finite iterate."""
    res = scp.solve(Toy(nan_at=4, flag_nonfinite=flag), np.array([0.5, 0.5]),
                    SETTINGS.replace(nonfinite_retries=retries))
    assert res.status == Outcome.NUMERICAL_ERROR
    assert 'non-finite' in res.message and res.iterations == 3
    assert ('after 1 rejected step' in res.message) == (retries > 0)
    assert np.all(np.isfinite(res.z))


def test_a_step_to_a_nonfinite_linearization_is_rejected_and_retried_shorter():
    """The 4th linearization (at z_3) is not finite, the one at z_2 again is: the step z_2 ->
    z_3 is rejected, the subproblem at z_2 is solved again with 10x the proximal weight, and
    the run converges to the point of a run without the NaN; with nonfinite_retries 0 (the
    literal rule) it ends at the NaN."""
    z0 = np.array([0.5, 0.5])
    plain = scp.solve(Toy(), z0, SETTINGS)
    toy = Toy(nan_calls={4})
    res = scp.solve(toy, z0, SETTINGS)
    assert res.converged and plain.converged
    retried = [r for r in res.history if r.retry]
    # records count subproblems: the rejected step was iteration 3, the retry from z_2 is 4
    assert len(retried) == 1 and retried[0].iteration == 4 and retried[0].retry == 1
    before = res.history[2]
    assert retried[0].w_px == pytest.approx(10.0 * before.w_px)
    assert res.history[retried[0].iteration].w_px == pytest.approx(SETTINGS.w_px)
    assert len(res.history) == toy.calls - 1          # the rejected step's NaN call: no record
    rows = scp.history_rows(res.history, SETTINGS.delta_min)
    assert [r['retry'] for r in rows] == [int(r.iteration == 4) for r in res.history]
    np.testing.assert_allclose(res.z, plain.z, atol=1e-4)
    off = scp.solve(Toy(nan_calls={4}), z0, SETTINGS.replace(nonfinite_retries=0))
    assert off.status == Outcome.NUMERICAL_ERROR and off.iterations == 3


def test_max_iterations_and_time_limit():
    res = scp.solve(Toy(), np.array([0.5, 0.5]), SETTINGS.replace(max_iterations=5))
    assert res.status == Outcome.MAX_ITERATIONS and res.iterations == 5
    res = scp.solve(Toy(), np.array([0.5, 0.5]), SETTINGS.replace(time_limit_s=1e-9))
    assert res.status == Outcome.TIME_LIMIT and res.iterations <= 1


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match='z0'):
        scp.init(Toy(), np.array([0.5]), SETTINGS)
    with pytest.raises(ValueError, match='non-finite'):
        scp.init(Toy(), np.array([np.nan, 0.5]), SETTINGS)


# -- the nonlinear rows' violation at each linearization point ---------------------------------
class Circle:
    """minimize x + y  s.t.  x^2 + y^2 = 1 (linearized, l1-penalized, row scale 2): the optimum
    is -(1, 1)/sqrt(2). With a proximal weight too small for the circle's curvature, the full
    prox-linear step overshoots along the tangent and the iterates cycle off the circle."""

    RS = 2.0

    def __init__(self):
        self.layout = VariableLayout([Block('xy', (2,), scale=1.0, offset=0.0)])
        idx = self.layout.index('xy')
        self._sub = ConvexSubproblem(self.layout, [
            LinearizedEquality('circle', 1, 1, (Term(idx[None, :]),), row_scale=self.RS)])

    def subproblem(self):
        return self._sub

    def linearize(self, z, delta):
        x, y = z
        return Linearization({'circle': GroupData(np.array([[x * x + y * y - 1.0]]),
                                                  {0: np.array([[[2 * x, 2 * y]]])})},
                             Objective(np.zeros(2), np.array([1.0, 1.0])))


CIRCLE = ScpSettings(w_px=0.3, w_ep=10.0, fixed_delta=True, eps_px=1e-10, eps_ep=1e-8,
                     max_iterations=100, prox_growth=1.0)     # w_px fixed: the literal SCP


def _run(prob, settings, z0):
    state = scp.init(prob, z0, settings)
    iterates = [state.z]
    while not state.done:
        state = scp.step(prob, state)
        iterates.append(state.z)
    return state, iterates


@pytest.mark.parametrize('w_px, converges', [(0.3, False), (3.0, True)])
def test_violation_shows_the_cycle_that_J_ep_hides(w_px, converges):
    """Each record's violation is the circle row's |x^2 + y^2 - 1| times its row scale at the
    point the subproblem was linearized at. When the steps cycle, J_ep (the linearized row at
    the new iterate) is ~0 at every iteration while the violation stays O(1); when they
    converge, both vanish."""
    state, z = _run(Circle(), CIRCLE.replace(w_px=w_px), np.array([1.0, 0.0]))
    assert (state.status == Outcome.CONVERGED) == converges, state.message
    for r, zj in zip(state.records, z):
        assert r.violation == pytest.approx(Circle.RS * abs(zj @ zj - 1.0), rel=1e-12,
                                            abs=1e-15)
        assert r.worst_row == ('circle[k=0, i=0]' if r.violation > 0 else '')
    last = state.records[-5:]
    if converges:
        np.testing.assert_allclose(z[-1], -np.ones(2) / np.sqrt(2.0), atol=1e-4)
        assert all(r.violation < 1e-6 for r in last)
    else:
        assert all(r.J_ep < 1e-8 and r.violation > 0.1 and r.J_px > 0.1 for r in last)
        np.testing.assert_allclose(z[-1], z[-3], atol=1e-6)           # period two


def test_the_prox_ratio_test_turns_the_cycle_into_convergence():
    """The cycle above (w_px too small for the circle's curvature): with the ratio test
    (``prox_growth``) the weight grows while the linearization does not predict the merit
    decrease, and the run converges to the optimum, the weight back near w_px at the end."""
    state, z = _run(Circle(), CIRCLE.replace(prox_growth=2.0), np.array([1.0, 0.0]))
    assert state.status == Outcome.CONVERGED, state.message
    np.testing.assert_allclose(z[-1], -np.ones(2) / np.sqrt(2.0), atol=1e-4)
    weights = [r.w_px for r in state.records]
    assert weights[0] == 0.3 and max(weights) > 0.3 and max(weights) <= 0.3 * 100
    assert state.records[-1].w_px * state.records[-1].J_px ** 0.5 < 1e-4
    # the literal reading: with the weight fixed, every record carries w_px itself
    literal, _ = _run(Circle(), CIRCLE, np.array([1.0, 0.0]))
    assert {r.w_px for r in literal.records} == {0.3}


def test_prox_weight_grows_on_a_poor_ratio_shrinks_on_a_good_one_and_holds_across_delta():
    s = ScpSettings(w_px=10.0, w_ep=100.0, prox_growth=2.0, prox_max_factor=4.0)
    pending = (10.0, 2.0, 0.0, 0.5)     # m(z_{j-1}) = 10; predicted m_lin = 2 + 100 * 0 = 2
    # actual merit at z_j 9 (ratio 1/8 < 0.25) after a step that claimed the rows: grow,
    # capped at 4 w_px
    assert scp.loop.prox_weight(s, 10.0, pending, 9.0, 0.5) == 20.0
    assert scp.loop.prox_weight(s, 40.0, pending, 9.0, 0.5) == 40.0
    # the same ratio after a step that left J_ep > eps_ep (m_lin = 1 + 100 * 0.01): kept
    assert scp.loop.prox_weight(s, 10.0, (10.0, 1.0, 0.01, 0.5), 9.0, 0.5) == 10.0
    # ratio 1 (> 0.75): back toward w_px, never below it
    assert scp.loop.prox_weight(s, 40.0, pending, 2.0, 0.5) == 20.0
    assert scp.loop.prox_weight(s, 10.0, pending, 2.0, 0.5) == 10.0
    # ratio 0.5: kept; a step across a change of delta: kept; no step yet: w_px
    assert scp.loop.prox_weight(s, 20.0, pending, 6.0, 0.5) == 20.0
    assert scp.loop.prox_weight(s, 20.0, pending, 9.0, 0.25) == 20.0
    assert scp.loop.prox_weight(s, None, None, 9.0, 0.5) == 10.0
    # no decrease predicted (a settled iterate): back toward w_px
    assert scp.loop.prox_weight(s, 20.0, (2.0, 2.0, 0.0, 0.5), 2.5, 0.5) == 10.0
    # prox_growth 1: the weight never moves (the literal rule)
    assert scp.loop.prox_weight(s.replace(prox_growth=1.0), 10.0, pending, 9.0, 0.5) == 10.0


def test_prox_weight_below_w_px_with_prox_min_factor():
    s = ScpSettings(w_px=10.0, w_ep=100.0, prox_growth=2.0, prox_min_factor=0.25)
    good = (10.0, 2.0, 0.01, 0.5)       # m_lin = 2 + 100 * 0.01 = 3; actual merit 3: ratio 1
    assert scp.loop.prox_weight(s, 10.0, good, 3.0, 0.5) == 5.0
    assert scp.loop.prox_weight(s, 5.0, good, 3.0, 0.5) == 2.5
    assert scp.loop.prox_weight(s, 2.5, good, 3.0, 0.5) == 2.5          # the floor
    # a poor ratio below w_px grows back toward it, whatever J_ep (no cycle needed)
    assert scp.loop.prox_weight(s, 2.5, good, 9.5, 0.5) == 5.0
    assert scp.loop.prox_weight(s, 10.0, good, 9.5, 0.5) == 10.0


def test_the_convergence_test_reads_j_px_at_the_fixed_weight():
    s = ScpSettings(w_px=10.0, eps_px=1e-6)
    assert scp.loop._converged_px(s, 1e-6, 10.0)
    assert not scp.loop._converged_px(s, 1e-6, 20.0)       # a 2x weight: a 2x shorter step
    assert scp.loop._converged_px(s, 2.5e-7, 20.0)


def test_violations_are_the_slack_the_rows_need_at_the_linearization_point():
    lay = VariableLayout([Block('v', (2,), scale=1.0, offset=0.0)])
    idx = lay.index('v')
    sub = ConvexSubproblem(lay, [
        LinearizedEquality('eq', 2, 1, (Term(np.stack([idx, idx])),), row_scale=[[3.0], [0.5]]),
        LinearizedInequality('le', 1, 2, (Term(idx[None, :]),), row_scale=[2.0, 4.0])])
    data = {'eq': GroupData(np.array([[-0.2], [0.4]]), {0: np.ones((2, 1, 2))}),
            'le': GroupData(np.array([[0.25, -1.0]]), {0: np.ones((1, 2, 2))})}
    rows = sub.violations(data)
    np.testing.assert_allclose(rows['eq'], [[0.6], [0.2]])
    np.testing.assert_allclose(rows['le'], [[0.5, 0.0]])
    penalty = sum(v.sum() for v in rows.values())
    assert penalty == pytest.approx(1.3)
    # ... the l1 slack the subproblem reports when a heavy proximal term keeps it at zbar
    sub.update(np.zeros(2), data, Objective(np.zeros(2), np.zeros(2)), 1e6, 1e-9)
    res = sub.solve()
    assert res.ok and res.J_ep == pytest.approx(penalty, rel=1e-6)


# -- the iteration profile and the early stop ----------------------------------------------------
def test_profile_counts_each_phase_and_update_of_the_toy_run():
    """Algorithm 1 on the toy, then a fixed-δ run from its iterate (the refinement's shape):
    the profile splits the history at δ_min and at the fixed run, its counts and seconds add
    up to the history's, and every history row names its phase. (A tight ε_px keeps the
    toy at δ_min for a few iterations: a tail.)"""
    settings = SETTINGS.replace(eps_px=1e-12)
    res = scp.solve(Toy(), np.array([0.5, 0.5]), settings)
    fixed = settings.replace(delta0=res.delta, fixed_delta=True, eps_px=1e-6)
    out = scp.chain(res, scp.solve(Toy(), res.z, fixed), used=True)
    prof = scp.iteration_profile(out.history, SETTINGS.delta_min)
    by = prof.iterations_by_phase
    assert list(by) == list(scp.PHASE_NAMES) == ['descent', 'tail', 'refine']
    assert sum(by.values()) == out.iterations and all(n > 0 for n in by.values())
    n_descent = sum(r.delta > SETTINGS.delta_min for r in res.history)
    assert by['descent'] == n_descent and by['refine'] == out.iterations - res.iterations
    p = prof.phases
    assert (p['descent'].first, p['tail'].first, p['refine'].first) == (
        1, n_descent + 1, res.iterations + 1)
    assert p['refine'].last == out.iterations
    ms = [sum(r.phase_ms.values()) for r in out.history]
    assert sum(q.seconds for q in p.values()) == pytest.approx(1e-3 * sum(ms), rel=1e-12)
    assert sum(prof.updates.values()) == res.iterations
    assert prof.updates == {rule: sum(r.rule == rule for r in res.history)
                            for rule in ('bisect', 'hold', 'shrink')}
    assert prof.algorithm1_end == 'criteria' and prof.early_stops == ()
    d = prof.as_dict()
    assert set(d) == {'phases', 'updates', 'algorithm1_end', 'early_stops'}
    assert d['phases']['tail'] == dict(iterations=by['tail'], seconds=p['tail'].seconds,
                                       first=p['tail'].first, last=p['tail'].last)
    rows = scp.history_rows(out.history, SETTINGS.delta_min)
    assert [r['iteration'] for r in rows] == list(range(1, out.iterations + 1))
    assert set(rows[0]) == {'iteration', 'phase', 'delta', 'rule', 'J_px', 'J_ep', 'cost',
                            'violation', 'worst_row', 'retry', 'linearize_ms',
                            'canonicalize_ms', 'solve_ms', 'other_ms'}
    assert [r['phase'] for r in rows] == (['descent'] * by['descent'] + ['tail'] * by['tail']
                                          + ['refine'] * by['refine'])
    assert rows[-1]['rule'] == 'fixed' and rows[0]['delta'] == SETTINGS.delta0
    assert rows[3]['solve_ms'] == out.history[3].phase_ms['solve']


def test_history_rows_write_nan_as_null_and_a_failed_record_keeps_its_phase():
    res = scp.solve(Toy([lambda idx: Bounds(idx[:1], lo=2.0, hi=1.0, name='bad')]),
                    np.array([0.5, 0.5]), SETTINGS)
    ok = scp.solve(Toy(), np.array([0.5, 0.5]), SETTINGS.replace(max_iterations=3)).history
    failed = dataclasses.replace(res.history[0], iteration=4, J_px=float('nan'),
                                 delta=SETTINGS.delta_min)
    assert failed.rule == ''
    rows = scp.history_rows(ok + [failed], SETTINGS.delta_min)
    assert rows[-1]['J_px'] is None and rows[-1]['phase'] == 'descent'    # not 'tail'
    assert scp.history_rows([failed], SETTINGS.delta_min)[0]['phase'] == 'tail'
    json.loads(json.dumps(rows, allow_nan=False))


def test_stop_when_ends_algorithm_1_early_and_resume_goes_on_as_if_it_had_not_stopped():
    """An extra termination criterion: the run ends CONVERGED with ``early_stop`` set at the
    iterate it stopped at; resumed, Algorithm 1 makes the same updates as the run that never
    stopped (its homotopy history is kept), numbered on, and ends by its own criteria."""
    z0 = np.array([0.5, 0.5])
    plain = scp.solve(Toy(), z0, SETTINGS)
    k = 7
    calls = []

    def stop_when(state):
        calls.append(state.iteration)
        return 'seven is enough' if state.iteration == k else ''
    prob = Toy()
    state = scp.run(prob, scp.init(prob, z0, SETTINGS), stop_when=stop_when)
    early = scp.result(state)
    assert calls == list(range(1, k + 1))
    assert early.status == Outcome.CONVERGED and early.early_stop == 'seven is enough'
    assert early.iterations == k and early.best_iteration == k
    assert early.message == 'stopped early after 7 iterations: seven is enough'
    np.testing.assert_array_equal(early.z, state.z)
    np.testing.assert_allclose(early.z, scp.solve(Toy(), z0, SETTINGS.replace(
        max_iterations=k)).z, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match='early stop'):
        scp.resume(scp.init(prob, z0, SETTINGS))
    more = scp.result(scp.run(prob, scp.resume(state)))
    assert more.status == Outcome.CONVERGED and more.early_stop == ''
    assert more.iterations == plain.iterations - k
    assert [r.iteration for r in more.history] == list(range(k + 1, plain.iterations + 1))
    for a, b in zip(more.history, plain.history[k:]):
        assert (a.delta, a.rule) == (b.delta, b.rule)
        assert a.J_px == pytest.approx(b.J_px, rel=1e-6, abs=1e-12)
    np.testing.assert_allclose(more.z, plain.z, rtol=1e-8, atol=1e-10)
    out = scp.chain(early, more, used=True)
    assert [r.iteration for r in out.history] == list(range(1, plain.iterations + 1))


def test_stop_when_is_not_asked_after_the_run_ended():
    seen = []
    res = scp.solve(Toy(), np.array([0.5, 0.5]), SETTINGS,
                    stop_when=lambda state: seen.append(state.iteration) or '')
    assert res.status == Outcome.CONVERGED and res.early_stop == ''
    assert seen == list(range(1, res.iterations))      # not after the last, converged one


def test_the_solve_table_prints_a_line_where_each_phase_begins():
    from ciscvx_core.io.solve_command import PhaseTracker
    settings = SETTINGS.replace(eps_px=1e-12)
    res = scp.solve(Toy(), np.array([0.5, 0.5]), settings)
    fixed = settings.replace(delta0=res.delta, fixed_delta=True, eps_px=1e-6)
    out = scp.chain(res, scp.solve(Toy(), res.z, fixed), used=True)
    tracker = PhaseTracker(SETTINGS.delta_min)
    lines = {r.iteration: tracker.boundary(r) for r in out.history}
    starts = {k: v for k, v in lines.items() if v}
    prof = scp.iteration_profile(out.history, SETTINGS.delta_min).phases
    assert list(starts) == [1, prof['tail'].first, prof['refine'].first]
    assert starts[1].startswith('-- δ descent') and 'δ_min tail' in starts[prof['tail'].first]
    assert starts[prof['refine'].first].endswith(f'from iteration {prof["refine"].first}')


def test_homotopy_settle_px_reads_small_steps_as_settled_and_0_is_the_literal_rule():
    """On the toy, as on the monopod, most of the literal rule's updates are bisections: each
    shrink from a settled iterate makes a step larger than the settled ones N_stall back.
    ``homotopy_settle_px`` compares J_px below it as equal (as ``homotopy_floor_px`` does): the
    same point, reached in a fraction of the iterations; 0 changes nothing."""
    z0 = np.array([0.5, 0.5])
    literal = scp.solve(Toy(), z0, SETTINGS.replace(homotopy_settle_px=0.0))
    assert [r.rule for r in literal.history] == [r.rule for r in scp.solve(
        Toy(), z0, SETTINGS.replace(homotopy_settle_px=0.0, homotopy_floor_px=1e-8)).history]
    settle = scp.solve(Toy(), z0, SETTINGS.replace(homotopy_settle_px=1e-3))
    floor = scp.solve(Toy(), z0, SETTINGS.replace(homotopy_settle_px=0.0,
                                                  homotopy_floor_px=1e-3))
    assert [r.rule for r in settle.history] == [r.rule for r in floor.history]
    counts = [scp.iteration_profile(r.history, SETTINGS.delta_min).updates
              for r in (literal, settle)]
    assert counts[0]['bisect'] > counts[0]['shrink'] / 2 and counts[1]['bisect'] == 0
    assert settle.converged and settle.iterations < literal.iterations / 3
    np.testing.assert_allclose(settle.z, literal.z, atol=1e-4)


class FarToy(Toy):
    """The toy with one more penalized row, ``a + b + 1 = 0``, that no a, b >= 0 meets:
    J_ep stays at 1 whatever delta, the stall the back-off rule reads."""

    def __init__(self):
        super().__init__(extra_groups=(
            lambda idx: LinearizedEquality('far', 1, 1, (Term(idx[None, :]),)),))

    def linearize(self, z, delta):
        lin = super().linearize(z, delta)
        far = GroupData(np.array([[z[0] + z[1] + 1.0]]), {0: np.array([[[1.0, 1.0]]])})
        return dataclasses.replace(lin, data={**lin.data, 'far': far})


def test_stalled_reads_the_last_window_of_j_ep():
    from ciscvx_core.scp.homotopy import stalled
    J = [0.0] + [1.0] * 5
    assert stalled(J, 1e-5, 5) and not stalled(J, 1e-5, 6) and not stalled(J, 1e-5, 0)
    assert not stalled(J, 1e-5, 5, since=1)                  # the window starts after it
    assert not stalled([0.0, 1.0, 1.0, 1.0, 0.4], 1e-5, 4)    # more than halved
    assert not stalled([0.0, 1.0, 1e-6, 1.0, 1.0], 1e-5, 4)   # met eps_ep on the way


def test_backoff_raises_delta_after_a_stall_and_never_above_delta0():
    s = SETTINGS.replace(homotopy_backoff=5, homotopy_backoff_factor=10.0, max_iterations=60,
                         delta0=0.5)
    res = scp.solve(FarToy(), np.array([0.5, 0.5]), s)
    assert res.status == Outcome.MAX_ITERATIONS
    raised = [r for r in res.history if r.backoff]
    assert len(raised) >= 2 and raised[0].iteration >= 5
    for r in raised:       # 10 x what Algorithm 1 gave (>= alpha delta_j), up to delta0
        assert min(0.5, 10.0 * s.alpha * r.delta) * (1 - 1e-12) <= r.delta_next <= 0.5
    assert np.all(np.diff([r.iteration for r in raised]) >= 5)
    assert max(r.delta_next for r in res.history) <= 0.5
    # homotopy_backoff 0: the literal rule, delta only as Algorithm 1 moves it
    literal = scp.solve(FarToy(), np.array([0.5, 0.5]), s.replace(homotopy_backoff=0))
    assert not any(r.backoff for r in literal.history)
    assert [r.delta for r in literal.history[:5]] == [r.delta for r in res.history[:5]]


def test_a_penalty_below_the_multiplier_stalls_and_penalty_stall_raises_it_until_exact():
    """At (1, 0) the FB row's multiplier is 1 (cost gradient (0, -1), row gradient (0, 1)
    as δ -> 0). With w_ep = 0.05 the l1 penalty is not exact: each subproblem keeps a
    violation, J_ep settles above eps_ep and the fixed-δ run ends at its limit. With
    ``penalty_stall`` the weight grows by ``penalty_growth`` each time J_ep has not halved
    over the window, at most twice (0.05 -> 0.5 -> 5), and from the weight above the
    multiplier on the run converges to the complementary point."""
    base = SETTINGS.replace(w_ep=0.05, delta0=1e-6, fixed_delta=True, max_iterations=200)
    literal, _ = _run(Toy(), base, np.array([0.5, 0.5]))
    assert literal.status == Outcome.MAX_ITERATIONS
    assert min(r.J_ep for r in literal.records[-20:]) > 10 * base.eps_ep
    assert {r.w_ep for r in literal.records} == {0.05}
    state, z = _run(Toy(), base.replace(penalty_stall=5, penalty_growth=10.0),
                    np.array([0.5, 0.5]))
    assert state.status == Outcome.CONVERGED, state.message
    np.testing.assert_allclose(z[-1], [1.0, 0.0], atol=1e-3)
    weights = [r.w_ep for r in state.records]
    assert weights[0] == 0.05 and weights[-1] == pytest.approx(5.0)
    assert sorted(set(weights)) == pytest.approx([0.05, 0.5, 5.0])
    assert weights == sorted(weights) and state.penalty_raises == 2
    first = weights.index(pytest.approx(0.5))
    assert first >= 5, 'not before a full window of stalled J_ep'
