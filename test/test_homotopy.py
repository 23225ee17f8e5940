"""Algorithm 1 (delta-homotopy) driven by scripted J sequences: exact delta values."""
import math

import pytest

from ciscvx_core.config import ScpSettings
from ciscvx_core.scp import (BISECT, HOLD, SHRINK, HomotopyHistory, next_delta, run_scripted,
                             should_continue)

ALPHA = 0.85


def bisect(a, b):
    return math.exp(0.5 * math.log(a * b))


def drive(seq, n_stall=10, delta0=1.0, delta_min=1e-3, eps_px=1e-6, eps_ep=1e-5):
    return run_scripted(seq, delta0, delta_min, eps_px, eps_ep, n_stall, ALPHA)


def test_first_iteration_holds_because_J0_is_zero():
    # j = 0: M = max(0 - N, 1) = 1 = j + 1 -> the bisection test compares J_1 with itself
    up = next_delta([0.0], [0.0], [1.0], 5.0, 3.0, n_stall=10, alpha=ALPHA)
    assert (up.rule, up.delta, up.M, up.j) == (HOLD, 1.0, 1, 0)
    # only J_1 = 0 exactly (both terms) shrinks at j = 0
    up = next_delta([0.0], [0.0], [1.0], 0.0, 0.0, n_stall=10, alpha=ALPHA)
    assert (up.rule, up.delta) == (SHRINK, ALPHA)
    up = next_delta([0.0], [0.0], [1.0], 0.0, 1e-12, n_stall=10, alpha=ALPHA)
    assert up.rule == HOLD


def test_shrink_on_monotone_decrease():
    seq = [(1.0 / (i + 1), 1.0 / (i + 1)) for i in range(8)]
    h = drive(seq)
    assert h.rules == (HOLD,) + (SHRINK,) * 7
    # exact products, in the order the algorithm forms them
    d = 1.0
    expect = [1.0, 1.0]
    for _ in range(7):
        d = ALPHA * d
        expect.append(d)
    assert list(h.delta) == expect


def test_hold_when_worse_than_previous_but_not_than_M():
    # J: 10, 5, 4, 6 -> at j = 3 (computing J_4 = 6): M = 1 (J_1 = 10): 6 < 10, but 6 > J_3 = 4
    seq = [(10.0, 0.0), (5.0, 0.0), (4.0, 0.0), (6.0, 0.0)]
    h = drive(seq)
    assert h.rules == (HOLD, SHRINK, SHRINK, HOLD)
    assert list(h.delta) == [1.0, 1.0, ALPHA, ALPHA * ALPHA, ALPHA * ALPHA]


def test_bisection_against_M_within_first_window():
    # J_1 = 1 then J_2 = 0.5 (shrink), J_3 = 2 > J_1 -> bisect between delta_2 and delta_1
    seq = [(1.0, 1.0), (0.5, 0.5), (2.0, 0.1)]
    h = drive(seq)
    assert h.rules == (HOLD, SHRINK, BISECT)
    assert h.delta[3] == bisect(h.delta[2], h.delta[1])
    assert h.delta[3] == math.exp(0.5 * math.log(ALPHA * 1.0))


def test_bisection_on_either_term():
    # J_ep grows past J_M while J_px decreases -> still a bisection ("or")
    seq = [(1.0, 1.0), (0.5, 0.5), (0.1, 1.5)]
    assert drive(seq).rules == (HOLD, SHRINK, BISECT)
    # equal to J_M is not larger (strict comparison) -> falls through to hold/shrink
    seq = [(1.0, 1.0), (0.5, 0.5), (1.0, 0.5)]
    assert drive(seq).rules == (HOLD, SHRINK, HOLD)


def test_j1_bisection_returns_delta1():
    # at j = 1, M = 1 = j, so the bisection between delta_1 and delta_M = delta_1 is delta_1
    seq = [(1.0, 1.0), (2.0, 1.0)]
    h = drive(seq)
    assert h.rules == (HOLD, BISECT)
    assert h.delta[2] == bisect(1.0, 1.0) == 1.0


def test_M_window_slides_after_n_stall():
    n_stall = 3
    # strictly decreasing J for 6 iterations, then a jump
    seq = [(2.0 ** -i, 0.0) for i in range(6)]
    h = drive(seq, n_stall=n_stall)
    assert h.rules == (HOLD,) + (SHRINK,) * 5
    j = h.j                          # = 6
    M = max(j - n_stall, 1)          # = 3
    assert M == 3
    # J_7 above J_{j} but below J_M -> hold
    up = next_delta(h.J_px, h.J_ep, h.delta, 0.5 * (h.J_px[j] + h.J_px[M]), 0.0, n_stall, ALPHA)
    assert (up.rule, up.M, up.delta) == (HOLD, 3, h.delta[j])
    # J_7 above J_M = J_3 (but below J_1) -> bisect between delta_6 and delta_3
    jump = 0.5 * (h.J_px[M] + h.J_px[1])
    up = next_delta(h.J_px, h.J_ep, h.delta, jump, 0.0, n_stall, ALPHA)
    assert (up.rule, up.M) == (BISECT, 3)
    assert up.delta == math.exp(0.5 * math.log(h.delta[6] * h.delta[3]))
    # M is clamped at 1 up to j = n_stall + 1
    for jj, expect in [(0, 1), (1, 1), (3, 1), (4, 1), (5, 2), (6, 3)]:
        hist = HomotopyHistory((0.0,) + (1.0,) * jj, (0.0,) + (1.0,) * jj, (1.0,) * (jj + 1))
        assert next_delta(hist.J_px, hist.J_ep, hist.delta, 0.5, 0.5, n_stall, ALPHA).M == expect


def test_termination_needs_all_three_and_no_clamping():
    s = ScpSettings()
    assert should_continue(0.0, 0.0, 1.0, s.eps_px, s.eps_ep, s.delta_min)   # j = 0: delta0
    assert not should_continue(1e-6, 1e-5, 1e-3, s.eps_px, s.eps_ep, s.delta_min)  # <= is done
    assert should_continue(2e-6, 0.0, 1e-4, s.eps_px, s.eps_ep, s.delta_min)
    assert should_continue(0.0, 2e-5, 1e-4, s.eps_px, s.eps_ep, s.delta_min)
    # tiny J all along: hold once, then shrink until delta <= delta_min, and stop right there
    h = drive([(1e-9, 0.0)] * 200)
    k = next(i for i, d in enumerate(h.delta) if d <= 1e-3)
    assert h.j == k and h.delta[-1] <= 1e-3 < h.delta[-2]
    assert h.delta[-1] == ALPHA * h.delta[-2]          # no clamp to delta_min
    assert h.rules[0] == HOLD and set(h.rules[1:]) == {SHRINK}
    # if J never gets small, delta shrinking alone does not stop the loop
    h = drive([(1.0 / (i + 1), 1.0) for i in range(100)])   # J_ep stays 1 > eps_ep
    assert h.j == 100


def test_history_is_immutable_and_indexed_by_j():
    h = HomotopyHistory.start(0.5)
    assert (h.j, h.J_px, h.J_ep, h.delta) == (0, (0.0,), (0.0,), (0.5,))
    h1, up = h.advance(1.0, 2.0, 10, ALPHA)
    assert h.j == 0 and h1.j == 1 and h1.J_px == (0.0, 1.0) and h1.J_ep == (0.0, 2.0)
    assert h1.delta == (0.5, 0.5) and up.rule == HOLD


def test_settings_validation():
    s = ScpSettings()
    assert (s.w_px, s.w_ep, s.delta0, s.delta_min, s.n_stall, s.alpha) == (
        2000.0, 50000.0, 1.0, 1e-3, 10, 0.85)
    with pytest.raises(ValueError, match='alpha'):
        s.replace(alpha=1.0)
    with pytest.raises(ValueError, match='delta_min'):
        s.replace(delta_min=2.0)
    with pytest.raises(ValueError, match='n_stall'):
        s.replace(n_stall=0)
    with pytest.raises(ValueError, match='w_px'):
        ScpSettings(w_px=float('nan'))
    assert s.replace(max_iterations=5).max_iterations == 5


# ------------------------------------------------------------------------------------------------
# Numerical readings (settings): the numerical-zero floor and the clamp at delta_min
# ------------------------------------------------------------------------------------------------
def test_defaults_of_the_numerical_readings():
    s = ScpSettings()
    assert s.clamp_delta is True
    assert s.homotopy_floor_ep == pytest.approx(1e-2 * s.eps_ep)
    assert s.homotopy_floor_px == pytest.approx(1e-2 * s.eps_px)
    with pytest.raises(ValueError, match='homotopy_floor_ep'):
        s.replace(homotopy_floor_ep=-1.0)


def test_floor_makes_noise_compare_equal():
    # J_ep at interior-point noise, J_px decreasing: the exact rule bisects/holds on the noise
    noise = [3e-10, 8e-10, 2e-10, 9e-10, 5e-10, 1e-9]
    seq = [(1.0 / (i + 1), e) for i, e in enumerate(noise)]
    exact = drive(seq)
    assert HOLD in exact.rules[1:] or BISECT in exact.rules[1:]
    floored = run_scripted(seq, 1.0, 1e-3, 1e-6, 1e-5, 10, ALPHA, floor_ep=1e-7)
    assert floored.rules == (HOLD,) + (SHRINK,) * 5
    # above the floor the comparison is the exact one
    up = next_delta([0.0, 1.0, 0.5], [0.0, 1e-6, 1e-6], [1.0, 1.0, ALPHA], 0.4, 2e-6, 10, ALPHA,
                    floor_ep=1e-7)
    assert up.rule == BISECT   # 2e-6 > J_ep_M = J_ep_1 = 1e-6, both above the floor
    up = next_delta([0.0, 1.0, 0.5], [0.0, 1e-6, 1e-6], [1.0, 1.0, ALPHA], 0.4, 2e-6, 10, ALPHA,
                    floor_ep=1e-5)
    assert up.rule == SHRINK  # both below the floor: equal
    # the px floor works the same way
    up = next_delta([0.0, 1e-9, 1e-9], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0], 5e-9, 0.0, 10, ALPHA,
                    floor_px=1e-8)
    assert up.rule == SHRINK
    up = next_delta([0.0, 1e-9, 1e-9], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0], 5e-9, 0.0, 10, ALPHA)
    assert up.rule == BISECT


def test_clamp_keeps_delta_at_delta_min_and_ends_by_the_J_criteria():
    # J_px stays above eps_px for 150 iterations, then drops: delta stops at delta_min exactly
    seq = [(1e-5 * 0.99 ** i, 0.0) for i in range(150)] + [(1e-7, 0.0)] * 5
    h = run_scripted(seq, 1.0, 1e-3, 1e-6, 1e-5, 10, ALPHA, clamp_delta=True)
    assert min(h.delta) == 1e-3
    k = h.delta.index(1e-3)
    assert h.delta[k - 1] * ALPHA < 1e-3 < h.delta[k - 1]
    assert all(d == 1e-3 for d in h.delta[k:])
    assert h.J_px[-1] <= 1e-6 and h.j == 151      # ends at the first J_px <= eps_px
    # without the clamp the same script drives delta far below delta_min
    h = run_scripted(seq, 1.0, 1e-3, 1e-6, 1e-5, 10, ALPHA, clamp_delta=False)
    assert min(h.delta) < 1e-5
    # the bisection never needs the clamp: a geometric mean of two values >= delta_min
    up = next_delta([0.0, 1.0, 0.5], [0.0, 0.0, 0.0], [1.0, 1e-3, 1e-3], 2.0, 0.0, 10, ALPHA,
                    delta_min=1e-3)
    assert up.rule == BISECT and up.delta == pytest.approx(1e-3)
