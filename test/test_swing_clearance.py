"""The minimum swing clearance path constraint (settings ``swing_clearance``, ``swing_speed``).

Per contact ``g = h tanh((vᵗ/v̄)²) − sd ≤ 0``, integrated as ``Σ ramp(g/L̄)`` in one more
auxiliary path state whose increase per interval is at most ε (eq. 13). Checked: the integrand
of a stuck foot on the ground, a foot sliding at ground level and a foot high enough; the new
state's Jacobian against central differences; the off setting gives today's layout exactly; a
reduced monopod solve with the clearance on converges, verifies, and its feet clear the ground
wherever they move along it faster than v̄.
"""
import os

import jax.numpy as jnp
import numpy as np
import pytest

import ciscvx_core  # noqa: F401  (float64, XLA flags)
from ciscvx_core.config import SolverSettings
from ciscvx_core.io.tasks import load_task_file
from ciscvx_core.pipeline import build_problem, robot_model, solve
from ciscvx_core.transcription.augmented import (N_PATH, PATH_SWING, swing_integrand,
                                                 swing_saturation)
from ciscvx_core.transcription.sparsity import group_patterns
from ciscvx_core.transcription.task import make_task
from ciscvx_core.transcription.trajectory import verify

TASK = os.path.join(os.path.dirname(__file__), '..', 'config', 'monopod_reduced.yaml')
SMALL = dict(nodes=4, substeps=3, verify_substeps=12, max_iterations=3)
H, VBAR = 0.002, 0.3


def _small_problem(**overrides):
    settings = SolverSettings(**{**SMALL, **overrides})
    model = robot_model('monopod', settings)
    goal = np.full(model.nq_mj, np.nan)
    goal[0] = model.default_qpos[0] + 0.3
    task = make_task(model, terrain={'kind': 'flat'}, initial_qpos=model.default_qpos,
                     goal_qpos=goal, t_min=0.4, t_max=1.0)
    return build_problem(task, settings, model)


@pytest.fixture(scope='module')
def on():
    return _small_problem(swing_clearance=H, swing_speed=VBAR)


def test_integrand_zero_when_stuck_positive_when_sliding_zero_when_high(on):
    sc = on.scales
    assert sc.swing and sc.swing_clearance == H and sc.swing_speed == VBAR

    def integrand(sd, vt):
        return float(swing_integrand(sc, jnp.array([sd]), jnp.array([vt])))
    assert integrand(0.0, 0.0) == 0.0                     # stance: stuck on the ground
    slide = integrand(0.0, 2 * VBAR)                      # sliding at ground level
    # a creeping stance foot (1 mm/s): g = h 1e-4, inside the ramp's quadratic part
    assert 0.0 < integrand(0.0, 1e-3) < 1e-6 * slide
    # g = h tanh(4) ≈ h, beyond the ramp's width: ramp(g/L̄) = g/L̄ − w/2
    g = H * np.tanh(4.0)
    assert slide == pytest.approx(g / sc.length - 0.5 * sc.ramp, rel=1e-9)
    assert integrand(1.001 * H, 2 * VBAR) == 0.0          # moving fast, but h above the ground
    assert integrand(0.5 * H, 2 * VBAR) > 0.0             # moving fast, only h/2 above it
    assert integrand(0.8 * H, VBAR) == 0.0                # at v̄ 76 % of h is needed
    assert float(swing_saturation(VBAR, VBAR)) == pytest.approx(np.tanh(1.0))


def test_off_gives_todays_layout_and_params():
    off = _small_problem()
    default = _small_problem(swing_clearance=0.0, swing_speed=2.0)   # speed alone: still off
    for p in (off, default):
        assert not p.scales.swing and not p.aug.swing
        assert p.aug.n_path == N_PATH == 2
        assert 'swing_clearance' not in p.params and 'swing_speed' not in p.params
    assert off.layout.n == default.layout.n
    assert off.aug.nxt == 2 * off.model.nq + 5 * off.model.n_contacts + N_PATH + 1
    # one kernel set serves both (the key holds the structure, not the values)
    assert off.kernels is default.kernels
    # the constraint groups are the same, row for row
    assert [(g.name, g.__class__, getattr(g, 'r', None)) for g in off.groups] == \
        [(g.name, g.__class__, getattr(g, 'r', None)) for g in default.groups]


def test_on_adds_one_path_state_and_its_row(on):
    off = _small_problem()
    N, nc = on.N, on.model.n_contacts
    assert on.aug.n_path == 3 and on.aug.nxt == off.aug.nxt + 1
    assert on.layout.n == off.layout.n + 2 * N            # one more state in Xm and Xp
    path = {g.name: g for g in on.groups}['path']
    assert path.r == 3 and path.K == N - 1
    # other clearances share the compiled kernels (h, v̄ are traced parameters)
    other = _small_problem(swing_clearance=0.05, swing_speed=0.3)
    assert other.kernels is on.kernels and other.params['swing_clearance'] == 0.05
    assert nc == 1


def test_swing_state_jacobian_matches_central_differences(on):
    """The dynamics rows of the swing state (its increase over each interval) against central
    differences, at an iterate whose foot slides along the ground (so g > 0 on the ramp)."""
    p = on
    rng = np.random.default_rng(7)
    b = p.layout.unpack(p.initial_guess())
    nq = p.model.nq
    b['Xp'][:, nq:p.model.nx:3] = 0.5            # every link slides forward at 0.5 m/s
    z = p.layout.pack(b) + 1e-3 * p.layout.scale * rng.standard_normal(p.layout.n)
    row = p.aug.path.start + PATH_SWING
    lin = p.linearize(z, 0.05)
    dyn_g = {g.name: g for g in p.groups}['dynamics']
    inc = -lin.data['dynamics'].value[:, row] + (p.layout.unpack(z)['Xm'][1:, row]
                                                 - p.layout.unpack(z)['Xp'][:-1, row])
    assert inc.max() > 1e-3, 'the foot must violate the clearance at this iterate'
    for _ in range(3):
        dz = rng.standard_normal(p.layout.n) * p.layout.scale
        h = 1e-6
        fd = (p.linearize(z + h * dz, 0.05).data['dynamics'].value[:, row]
              - p.linearize(z - h * dz, 0.05).data['dynamics'].value[:, row]) / (2 * h)
        pred = sum(np.einsum('krw,kw->kr', lin.data['dynamics'].jac[i], dz[t.cols])
                   for i, t in enumerate(dyn_g.terms))[:, row]
        assert np.abs(fd).max() > 0
        assert np.abs(fd - pred).max() <= 1e-6 * np.abs(fd).max()


def test_swing_node_rows_and_their_jacobian_match_central_differences(on):
    """The ``swing`` rows g/L̄ at both ends of each interval: their value at an iterate whose
    links all slide at 0.5 m/s on the ground is h σ(0.5)/L̄ (sd = 0), and their Jacobian matches
    central differences of the linearization's values."""
    p = on
    rng = np.random.default_rng(5)
    b = p.layout.unpack(p.initial_guess())
    nq, nx, nc = p.model.nq, p.model.nx, p.model.n_contacts
    for blk in ('Xp', 'Xm'):
        b[blk][:, nq:nx] = 0.0
        b[blk][:, nq:nx:3] = 0.5
    z0 = p.layout.pack(b)
    sw = p.linearize(z0, 0.05).data['swing']
    assert sw.value.shape == (p.N - 1, 2 * nc)
    # the same rows from the contact kinematics of each end state, written out
    from ciscvx_core import dynamics as dyn
    ends = np.concatenate([b['Xp'][:-1, None, :nx], b['Xm'][1:, None, :nx]], axis=1)
    want = np.zeros_like(sw.value)
    for k in range(p.N - 1):
        for e in range(2):
            x = ends[k, e]
            ck = dyn.contact_kinematics(p.model, p.terrain, x[:nq], x[nq:])
            sd, vt = np.asarray(ck.sd), np.asarray(ck.vt)
            assert np.all(np.abs(vt) > VBAR)              # sliding fast: σ near 1
            want[k, e * nc:(e + 1) * nc] = (H * np.tanh((vt / VBAR) ** 2) - sd) / p.scales.length
    assert np.allclose(sw.value, want, rtol=1e-9, atol=1e-12)
    assert (sw.value > 0.5 * H / p.scales.length).any()  # some end violates it by more than h/2
    z = z0 + 1e-3 * p.layout.scale * rng.standard_normal(p.layout.n)
    lin = p.linearize(z, 0.05)
    group = {g.name: g for g in p.groups}['swing']
    for _ in range(3):
        dz = rng.standard_normal(p.layout.n) * p.layout.scale
        h = 1e-6
        fd = (p.linearize(z + h * dz, 0.05).data['swing'].value
              - p.linearize(z - h * dz, 0.05).data['swing'].value) / (2 * h)
        pred = sum(np.einsum('krw,kw->kr', lin.data['swing'].jac[i], dz[t.cols])
                   for i, t in enumerate(group.terms))
        assert np.abs(fd).max() > 0
        assert np.abs(fd - pred).max() <= 1e-6 * np.abs(fd).max()


def test_swing_state_jacobian_stays_inside_its_sparsity_pattern(on):
    p = on
    pats = group_patterns(p)
    rng = np.random.default_rng(11)
    for _ in range(2):
        z = p.initial_guess() + 0.05 * p.layout.scale * rng.standard_normal(p.layout.n)
        lin = p.linearize(z, 0.05)
        for name in ('dynamics', 'swing'):
            for t, pat in pats[name].items():
                J = np.broadcast_to(lin.data[name].jac[t], (p.N - 1,) + pat.shape)
                assert not ((J != 0) & ~pat).any(), (name, t)
                assert (J != 0).any(), (name, t)
    row = p.aug.path.start + PATH_SWING
    # the swing row of ∂x̃₁/∂x̃₀ sees the foot's link pose and velocity, not the other y
    A = pats['dynamics'][0]
    assert A[row, row] and not A[row, p.aug.cost] and A[row, :p.model.nx].any()


def test_verification_reports_and_gates_the_clearance(on):
    """A robot sliding along the ground at 0.5 m/s with its foot on it violates the
    clearance by about h; off, the same iterate's verification has no swing figures."""
    p = on
    off = _small_problem()
    for prob, gated in ((p, True), (off, False)):
        b = prob.layout.unpack(prob.initial_guess())
        nq, nx = prob.model.nq, prob.model.nx
        b['Xp'][:, nq:nx] = 0.0
        b['Xp'][:, nq:nx:3] = 0.5                  # every link slides forward
        b['Xm'][:, nq:nx] = b['Xp'][:, nq:nx]
        b['U'][:] = 0.0
        b['S'][:] = 1e-3
        v = verify(prob, b)
        d = v.as_dict()
        if gated:
            need = H * np.tanh((0.5 / VBAR) ** 2)
            assert v.max_swing_violation == pytest.approx(need, rel=0.05)
            assert 'max_swing_violation' in v.report and not v.passed
            assert v.min_swing_clearance == pytest.approx(0.0, abs=2e-4)
            assert 'min_swing_clearance' in d
        else:
            assert v.max_swing_violation is None and 'max_swing_violation' not in d
            assert 'min_swing_clearance' not in d and 'swing' not in v.report


@pytest.fixture(scope='module')
def reduced_on():
    task, settings, model = load_task_file(TASK, robot_model)
    settings = settings.replace(swing_clearance=H)
    return task, settings, model, solve(task, settings, model=model)


def test_reduced_monopod_with_clearance_converges_and_its_feet_clear_the_ground(reduced_on):
    task, settings, model, result = reduced_on
    assert result.status == 'converged', result.message
    ver = result.verification
    assert ver.passed, ver.report
    assert ver.max_swing_violation <= settings.tol_penetration
    plan = result.plan
    sd, vt = np.asarray(plan.sd), np.asarray(plan.contact_vt)
    v = settings.swing_speed
    fast = np.abs(vt) >= 1.5 * v                          # σ ≥ 0.98 there
    assert fast.any(), 'the monopod moves its foot: some points are fast'
    assert sd[fast].min() >= 0.98 * H - settings.tol_penetration
    need = H * np.tanh((vt / v) ** 2)
    assert (sd - need).min() >= -settings.tol_penetration
