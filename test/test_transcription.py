"""Problem (17) transcription: derivatives, validation, initial guess, verification, outputs."""
import json

import numpy as np
import pytest

import ciscvx_core  # noqa: F401  (float64, XLA flags)
from ciscvx_core import dynamics as dyn
from ciscvx_core.config import SolverSettings
from ciscvx_core.io.outputs import npz_arrays, read_npz, write_outputs
from ciscvx_core.outcome import Outcome
from ciscvx_core.io.tasks import task_from_dict
from ciscvx_core.pipeline import build_problem, robot_model, solve
from ciscvx_core.transcription.reference import ReferenceMotion
from ciscvx_core.transcription.task import TaskError, make_task
from ciscvx_core.transcription.trajectory import verify

SMALL = dict(nodes=4, substeps=3, verify_substeps=12, max_iterations=3)


def _monopod_task(model, dx=0.3):
    goal = np.full(model.nq_mj, np.nan)
    goal[0] = model.default_qpos[0] + dx
    return make_task(model, terrain={'kind': 'flat'}, initial_qpos=model.default_qpos,
                     goal_qpos=goal, t_min=0.4, t_max=1.0)


@pytest.fixture(scope='module')
def small():
    settings = SolverSettings(**SMALL)
    model = robot_model('monopod', settings)
    problem = build_problem(_monopod_task(model), settings, model)
    return settings, model, problem


def test_linearization_matches_central_differences(small):
    """Every linearized group's Jacobian blocks against central differences of its values."""
    _, _, p = small
    rng = np.random.default_rng(3)
    z = p.initial_guess() + 1e-2 * p.layout.scale * rng.standard_normal(p.layout.n)
    delta = 0.05
    lin = p.linearize(z, delta)
    groups = {g.name: g for g in p.groups}
    for name in ('dynamics', 'impact', 'theta', 'psi', 'endpoints', 'goal'):
        dz = rng.standard_normal(p.layout.n) * p.layout.scale
        h = 1e-6
        fd = (p.linearize(z + h * dz, delta).data[name].value
              - p.linearize(z - h * dz, delta).data[name].value) / (2 * h)
        pred = sum(np.einsum('krw,kw->kr', lin.data[name].jac[i], dz[t.cols])
                   for i, t in enumerate(groups[name].terms))
        scale = np.abs(fd).max()
        assert scale > 0, name
        assert np.abs(fd - pred).max() <= 1e-6 * scale, name


def test_flat_and_sinusoid_tasks_run_on_one_kernel_and_flat_stays_flat(small):
    """Both terrain kinds share one compiled kernel set (flat ground is the sinusoid of
    amplitude 0, whatever amplitude a flat terrain carries): the sinusoid task compiles nothing
    more; on flat ground the signed distance is the contact point's height to the last bit and
    the tangential velocity that of the flat-ground contact frame (t = +x)."""
    settings, model, flat = small
    z = flat.initial_guess()
    flat.linearize(z, 0.05)
    size = flat.kernels.linearize._cache_size()
    task = make_task(model, terrain={'kind': 'sinusoid', 'amplitude': 0.02, 'wavelength': 0.8},
                     initial_qpos=flat.task.initial_qpos + np.r_[0.0, 0.03, np.zeros(
                         model.nq_mj - 2)], goal_qpos=flat.task.goal_qpos, t_min=0.4, t_max=1.0)
    wavy = build_problem(task, settings, model)
    assert wavy.kernels is flat.kernels and wavy.params['amplitude'] == 0.02
    wavy.linearize(wavy.initial_guess(), 0.05)
    assert flat.kernels.linearize._cache_size() == size
    odd = make_task(model, terrain={'kind': 'flat', 'amplitude': 0.05},
                    initial_qpos=flat.task.initial_qpos, goal_qpos=flat.task.goal_qpos,
                    t_min=0.4, t_max=1.0)
    assert build_problem(odd, settings, model).params['amplitude'] == 0.0
    b = flat.layout.unpack(z)
    q, v = b['Xp'][:, :model.nq], b['Xp'][:, model.nq:model.nx]
    u = np.zeros((len(q), model.nu))
    out = flat.kernels.pointwise(flat.params, q, v, u)
    sd, p, vt = (np.asarray(out[i]) for i in (3, 4, 5))
    np.testing.assert_array_equal(sd, p[..., 1])
    ground = dyn.Terrain('flat')
    pdot = np.asarray([np.asarray(dyn.contact_kinematics(model, ground, qi, vi).vt)
                       for qi, vi in zip(q, v)])
    np.testing.assert_allclose(vt, pdot, rtol=0, atol=1e-13)


def test_initial_guess_follows_the_paper(small):
    settings, model, p = small
    z0 = p.initial_guess()
    assert np.array_equal(z0, p.initial_guess()), 'seeded: the guess must be reproducible'
    assert not np.array_equal(z0, p.initial_guess(seed=settings.seed + 1))
    b = p.layout.unpack(z0)
    nq, na = model.nq, model.n_act
    np.testing.assert_allclose(b['Xm'][0, :model.nx], p.x_init)
    assert np.all(b['Xm'][1:, nq:model.nx] == 0.0), 'zero velocities'
    assert np.all(b['U'][:, :, :na] == 0.0), 'zero torques'
    phi = b['U'][:, :, na:na + 2 * model.n_contacts].reshape(-1, 2)
    assert np.all(phi[:, 1] >= 0) and np.all(np.abs(phi[:, 0]) <= model.mu[0] * phi[:, 1])
    assert np.ptp(phi[:, 1]) > 0, 'forces are sampled, not constant'
    # poses interpolated: the last node reaches the goal's fixed coordinate
    from ciscvx_core.dynamics import to_mujoco
    qpos_end, _ = to_mujoco(model, b['Xp'][-1, :nq], b['Xp'][-1, nq:model.nx])
    assert float(qpos_end[0]) == pytest.approx(model.default_qpos[0] + 0.3, abs=1e-12)
    assert p.params['mask_q'].tolist() == [1.0, 0.0, 0.0, 0.0]


def _reference(model, K=30, T=1.2):
    """A hopping-like motion in MuJoCo coordinates with torques and a contact pattern."""
    t = np.linspace(0.0, T, K)
    qpos = np.tile(model.default_qpos, (K, 1))
    qpos[:, 0] += 0.3 * t / T
    qpos[:, 1] += 0.05 * np.sin(np.pi * t / T)
    qvel = np.gradient(qpos, t, axis=0)
    tau = 40.0 * np.sin(2 * np.pi * t / T)[:, None] * np.ones(model.n_act)
    contact = (t < 0.3 * T)[:, None] | (t > 0.7 * T)[:, None]
    return ReferenceMotion(t=t + 5.0, qpos=qpos, qvel=qvel, tau=tau,
                           contact=np.repeat(contact, model.n_contacts, axis=1))


def test_initial_guess_from_a_reference_motion(small):
    """Warm start: node states, FOH torques and loads come from the reference at the nominal
    node times (its own clock may start anywhere); the first node stays the task's start."""
    _, model, p = small
    ref = _reference(model)
    b = p.layout.unpack(p.initial_guess(reference=ref))
    nq, nx, na = model.nq, model.nx, model.n_act
    S = b['S']
    nodes = np.concatenate([[0.0], np.cumsum(S)])
    np.testing.assert_allclose(S, p.scales.t_nominal)
    from ciscvx_core.dynamics import from_mujoco
    at = ref.sample(nodes)
    np.testing.assert_allclose(at['qpos'][0], ref.qpos[0])
    for k in range(1, p.N):
        q, v = from_mujoco(model, at['qpos'][k], at['qvel'][k])
        np.testing.assert_allclose(b['Xm'][k, :nq], np.asarray(q), atol=1e-12)
        np.testing.assert_allclose(b['Xm'][k, nq:nx], np.asarray(v), atol=1e-12)
    np.testing.assert_allclose(b['Xm'][0, :nx], p.x_init)
    ends = ref.sample(nodes[1:] - 1e-9)
    np.testing.assert_allclose(b['U'][:, 1, :na], np.clip(
        ends['tau'], model.tau_min, model.tau_max), atol=1e-6)
    on = ref.sample(nodes[:-1])['contact'][:, 0]
    assert on.any() and not on.all()
    fn = b['U'][:, 0, na + 1:na + 2 * model.n_contacts:2]
    np.testing.assert_allclose(fn[:, 0], np.where(on, p.scales.force / model.n_contacts, 0.0))
    assert np.all(b['U'][:, :, na:na + 2 * model.n_contacts:2] == 0.0), 'no tangential guess'
    assert np.all(b['Phi'] == 0.0) and np.all(b['Gam'] == 0.0)
    # auxiliary states are integrated from the guess (cost state grows with the torques)
    cost = b['Xm'][:, p.aug.cost]
    assert cost[0] == 0.0 and np.all(np.diff(cost) > 0)


def test_reference_motion_sampling():
    """Linear in time from the reference's own start, clamped at the ends; contacts are the
    latest sample's (no interpolation of a boolean)."""
    ref = ReferenceMotion(t=np.array([2.0, 3.0, 4.0]), qpos=np.array([[0.0], [1.0], [3.0]]),
                          qvel=np.array([[1.0], [2.0], [2.0]]),
                          contact=np.array([[True], [False], [True]]))
    at = ref.sample([0.0, 0.5, 1.5, 1.99, 9.0])
    np.testing.assert_allclose(at['qpos'][:, 0], [0.0, 0.5, 2.0, 2.98, 3.0])
    np.testing.assert_allclose(at['qvel'][:, 0], [1.0, 1.5, 2.0, 2.0, 2.0])
    assert at['contact'][:, 0].tolist() == [True, True, False, False, True]
    assert at['tau'] is None


@pytest.mark.parametrize('change, message', [
    (dict(t=np.zeros(30)), 'strictly increasing'),
    (dict(qpos=np.zeros((30, 2))), 'qpos has shape'),
    (dict(tau=np.full((30, 1), np.nan)), 'tau has non-finite'),
    (dict(contact=np.zeros((29, 1))), 'contact has shape'),
])
def test_reference_motion_validation_names_the_problem(small, change, message):
    _, model, p = small
    ref = _reference(model)
    bad = ReferenceMotion(**{**ref.__dict__, **change})
    with pytest.raises(ValueError, match=message):
        p.initial_guess(reference=bad)


def test_verification_catches_penetration(small):
    """Lowering the standing robot 5 mm must show up as ~5 mm penetration between nodes."""
    _, model, p = small
    b = p.layout.unpack(p.initial_guess())
    for blk in ('Xm', 'Xp'):
        b[blk][:, 1:model.nq:3] -= 0.005        # every link's z down by 5 mm
        b[blk][:, model.nq:model.nx] = 0.0
    b['U'][:] = 0.0
    b['S'][:] = 1e-3          # 1 ms intervals: the free fall while re-integrating is ~5 µm
    v = verify(p, b)
    assert not v.passed
    assert v.max_penetration == pytest.approx(0.005, abs=2e-3)
    assert 'max_penetration' in v.report


@pytest.mark.parametrize('change, code', [
    (dict(robot='hexapod'), 'unknown_robot'),
    (dict(terrain={'type': 'stairs'}), 'unknown_terrain'),
    (dict(terrain={'type': 'sinusoid', 'amplitude': 0.1, 'wavelength': 0.0}), 'unknown_terrain'),
    (dict(initial={'qpos': [0.0, 0.0, 0.0]}), 'invalid_state'),
    (dict(initial={'qpos': [0.0, float('nan'), 0.1, -0.3]}), 'invalid_state'),
    (dict(goal={'qpos': [1.0, None, None, 3.0]}), 'goal_outside_limits'),
    (dict(initial={'qpos': [0.0, -0.09, 0.15, -0.3]}), 'invalid_state'),   # 11 mm underground
    (dict(horizon={'min': 2.0, 'max': 1.0}), 'invalid_horizon'),
    (dict(horizon={'min': 0.0, 'max': 1.0}), 'invalid_horizon'),
    (dict(solver={'nodes': 1}), 'invalid_solver_override'),
    (dict(solver={'no_such_setting': 1}), 'invalid_solver_override'),
    (dict(extra_key=1), 'invalid_task'),
])
def test_task_validation_names_the_problem(change, code):
    task = dict(robot='monopod', terrain={'type': 'flat'},
                initial={'qpos': [0.0, -0.0788, 0.15, -0.3]},
                goal={'qpos': [1.0, None, None, None]}, horizon={'min': 1.0, 'max': 2.0})
    task.update(change)
    with pytest.raises(TaskError) as err:
        task_from_dict(task, robot_model)
    assert err.value.code == code and err.value.code is Outcome(code)
    assert err.value.message


def test_small_solve_reports_honestly_and_writes_the_contract(small, tmp_path):
    """A solve cut at 3 iterations is a value: status, best iterate, verification, files."""
    settings, model, p = small
    records = []
    result = solve(p.task, settings, model=model, callback=records.append)
    assert result.status is Outcome.MAX_ITERATIONS and not result.valid
    assert [r.iteration for r in records] == [1, 2, 3]
    plan = result.plan
    N, M = settings.nodes, plan.t.size
    assert plan.t_nodes.shape == (N,)
    assert np.all(np.diff(plan.t) >= 0)
    assert result.final_time_s == pytest.approx(plan.t[-1])
    assert plan.check() is plan and plan.terrain == p.task.terrain
    nc = model.n_contacts
    for key, shape in dict(qpos=(M, model.nq_mj), qvel=(M, model.nv_mj), qacc=(M, model.nv_mj),
                           ctrl=(M, model.n_act), tau=(M, model.n_act),
                           contact_force=(M, nc, 2), contact_impulse=(N, nc, 2), sd=(M, nc),
                           xmax=(M, model.nq), contact_local=(nc, 3),
                           contact_mode=(N - 1, nc), impact=(N, nc),
                           effort=(M, model.nq_mj)).items():
        assert getattr(plan, key).shape == shape, key
    np.testing.assert_allclose(plan.ctrl * model.actuator_gear, plan.tau)
    np.testing.assert_allclose(plan.qpos[0], model.default_qpos, atol=1e-9)
    assert np.array_equal(result.contact_modes, plan.contact_mode)
    paths = write_outputs(result, str(tmp_path), figures=False)
    summary = json.load(open(paths[0]))
    for key in ('status', 'iterations', 'solve_time_s', 'compile_time_s', 'phase_ms', 'delta',
                'J_px', 'J_ep', 'cost', 'final_time_s', 'verification'):
        assert key in summary, key
    assert summary['status'] == 'max_iterations' and summary['iterations'] == 3
    assert summary['refinement'] is None, 'the refinement runs only after Algorithm 1 converged'
    assert set(summary['verification']) >= {'passed', 'max_penetration', 'max_shooting_defect'}
    npz = np.load(paths[1])
    assert list(npz['joint_names']) == list(model.joint_names)
    assert json.loads(str(npz['terrain']))['kind'] == 'flat'
    assert sorted(npz.files) == sorted(npz_arrays(plan))
    back = read_npz(paths[1])             # every field but effort (not in the file) comes back
    for name in back.__dataclass_fields__:
        want, got = getattr(plan, name), getattr(back, name)
        if name == 'effort':
            assert got is None
        elif isinstance(want, np.ndarray):
            assert got.dtype == want.dtype and np.array_equal(got, want), name
        else:
            assert got == want, name


def test_initial_guess_with_start_load_holds_the_weight_on_the_first_interval(small):
    """``guess_start_load``: the first interval's normal forces carry m g (shared by the contacts
    on the ground at the start), no tangential force, no impulse at the first node; the other
    intervals keep Sec. VI's samples (the same as without it)."""
    settings, model, p = small
    loaded = build_problem(p.task, settings.replace(guess_start_load=True), model)
    a, b = p.layout.unpack(p.initial_guess()), loaded.layout.unpack(loaded.initial_guess())
    na, nc = model.n_act, model.n_contacts
    phi = b['U'][0, :, na:na + 2 * nc].reshape(2, nc, 2)
    np.testing.assert_allclose(phi[..., 1].sum(axis=-1), p.scales.force)
    assert np.all(phi[..., 0] == 0.0) and np.all(b['Phi'][0] == 0.0)
    np.testing.assert_array_equal(b['U'][1:], a['U'][1:])
    np.testing.assert_array_equal(b['Phi'][1:], a['Phi'][1:])


def test_start_no_impulse_holds_the_first_node_without_impulse(small):
    """``start_no_impulse``: off, the literal layout (no ``start_impulse`` group, the first
    node's impulses free); on, with the start at rest, the hard rows fix the first node's
    impulses and impulse multipliers at zero in the guess and in the solved iterate (a solve cut
    at 3 iterations), and they are the only change; a start that moves keeps the literal
    problem."""
    settings, model, p = small
    names = [g.name for g in p.groups]
    assert 'start_impulse' not in names and not p.start_at_rest
    on = build_problem(p.task, settings.replace(start_no_impulse=True), model)
    assert on.start_at_rest and on.layout.n == p.layout.n
    assert [g.name for g in on.groups if g.name != 'start_impulse'] == names
    g = {g.name: g for g in on.groups}['start_impulse']
    idx, nc = on.idx, model.n_contacts
    assert sorted(g.terms[0].cols[0].tolist()) == sorted(
        idx['Phi'][0].reshape(-1).tolist() + idx['Gam'][0].tolist())
    assert g.r == 3 * nc
    assert np.all(on.layout.unpack(on.initial_guess())['Phi'][0] == 0.0)
    assert np.any(p.layout.unpack(p.initial_guess())['Phi'][0] != 0.0), 'sampled when off'
    # one subproblem from an iterate whose first node has an impulse and a multiplier
    b = p.layout.unpack(p.initial_guess())
    b['Gam'][0] = on.scales.velocity
    z0 = on.layout.pack(b)
    s = on.settings
    lin = on.linearize(z0, s.delta0)
    sub = on.subproblem()
    sub.update(z0, lin.data, lin.objective, s.w_px, s.w_ep)
    res = sub.solve()
    assert res.ok, res.message
    z = on.layout.unpack(np.asarray(res.z))
    assert np.abs(z['Phi'][0]).max() <= 1e-7 * on.scales.impulse
    assert np.abs(z['Gam'][0]).max() <= 1e-7 * on.scales.velocity
    result = solve(on.task, settings.replace(start_no_impulse=True), model=model)
    assert np.abs(result.plan.contact_impulse[0]).max() <= 1e-7 * on.scales.impulse
    qvel = np.zeros(model.nv_mj)
    qvel[0] = 0.1
    moving = make_task(model, terrain={'kind': 'flat'}, initial_qpos=model.default_qpos,
                       initial_qvel=qvel, goal_qpos=p.task.goal_qpos, t_min=0.4, t_max=1.0)
    mp = build_problem(moving, settings.replace(start_no_impulse=True), model)
    assert not mp.start_at_rest and [g.name for g in mp.groups] == names


def test_initial_guess_with_start_static_balances_the_start(small):
    """``guess_start_static``: the first interval's controls (both ends) hold the start at rest
    (generalized accelerations far below those of the sampled guess, forces in the friction
    cone), no impulse at the first node; the other intervals keep Sec. VI's samples."""
    from ciscvx_core import dynamics as dyn
    settings, model, p = small
    st = build_problem(p.task, settings.replace(guess_start_static=True), model)
    a, b = p.layout.unpack(p.initial_guess()), st.layout.unpack(st.initial_guess())
    na, nc = model.n_act, model.n_contacts
    np.testing.assert_array_equal(b['U'][0, 0], b['U'][0, 1])
    phi = b['U'][0, 0, na:na + 2 * nc].reshape(nc, 2)
    assert np.all(phi[:, 1] > 0) and np.all(np.abs(phi[:, 0]) <= model.mu * phi[:, 1] + 1e-12)
    q, v = p.x_init[:model.nq], np.zeros(model.nq)
    u0 = b['U'][0, 0]
    a_static = np.asarray(dyn.accelerations(model, p.terrain, q, v, u0))
    a_sampled = np.asarray(dyn.accelerations(model, p.terrain, q, v, a['U'][0, 0]))
    # the monopod's standing pose is not exactly balanceable (one point contact, one joint):
    # the least-squares accelerations are small, not zero; the weight is carried (vertical
    # accelerations of the link frames, rows 3 l + 1, near zero instead of -g)
    assert np.abs(a_static).max() <= 0.05 * np.abs(a_sampled).max(), (a_static, a_sampled)
    assert np.abs(a_static[1::3]).max() <= 0.01 * 9.81, a_static
    assert np.all(b['Phi'][0] == 0.0)
    np.testing.assert_array_equal(b['U'][1:], a['U'][1:])
    np.testing.assert_array_equal(b['Phi'][1:], a['Phi'][1:])


def test_rk_stage_loop_links_loops_the_sensitivities_of_the_small_robots_only():
    """``rk_stage_loop_links``: by default (2) the 2-link monopod's linearization loops its RK
    stages and the 5-link biped's unrolls them; 0 unrolls both, 5 loops both; a negative count
    is refused."""
    from ciscvx_core.transcription.problem import stage_loop
    mono, biped = robot_model('monopod'), robot_model('biped')
    assert (mono.n_links, biped.n_links) == (2, 5)
    assert stage_loop(mono, SolverSettings()) and not stage_loop(biped, SolverSettings())
    assert not stage_loop(mono, SolverSettings(rk_stage_loop_links=0))
    assert stage_loop(biped, SolverSettings(rk_stage_loop_links=5))
    with pytest.raises(ValueError, match='rk_stage_loop_links'):
        SolverSettings(rk_stage_loop_links=-1)
