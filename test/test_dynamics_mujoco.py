"""The JAX maximal-coordinate dynamics against MuJoCo (qacc and free-flight trajectories)."""
import dataclasses

import numpy as np
import pytest

from ciscvx_core.dynamics import check
from ciscvx_core.robots import ROBOT_NAMES, load_robot

SAMPLES = 40
TRAJECTORIES = 2


@pytest.fixture(scope='module', params=ROBOT_NAMES)
def robot(request):
    return load_robot(request.param)


@pytest.fixture(scope='module')
def states(robot):
    return check.sample_states(robot, np.random.default_rng(1), SAMPLES)


def test_qacc_matches_mujoco(robot, states):
    err = check.qacc_errors(robot, *states)
    assert err.max() < check.QACC_BOUND, err.max()


def test_free_flight_matches_mujoco_rk4(robot, states):
    qpos, qvel, ctrl = (a[:TRAJECTORIES] for a in states)
    ep, ev = check.free_flight_errors(robot, qpos, qvel, ctrl, duration=1.0, dt=1e-4)
    assert ep.max() < check.TRAJ_BOUND, ep
    assert ev.max() < check.TRAJ_BOUND, ev


def test_check_detects_missing_armature(robot, states):
    """Negative control: the comparison is sensitive to a modelling error (armature left out)."""
    if not np.any(robot.joint_armature > 0):
        pytest.skip('robot has no armature')
    Mdiag = np.diag(np.column_stack([robot.link_mass, robot.link_mass,
                                     robot.link_inertia]).ravel())
    wrong = dataclasses.replace(robot, M=Mdiag, Minv=np.linalg.inv(Mdiag))
    err = check.qacc_errors(wrong, *(a[:10] for a in states))
    assert err.max() > 1e-3


def test_check_dynamics_report_and_cli(capsys, tmp_path):
    import json
    from ciscvx_core.cli import main
    path = tmp_path / 'figures' / 'check.json'
    rc = main(['check-dynamics', '--robot', 'monopod', '--samples', '20', '--trajectories', '1',
               '--duration', '0.2', '--json', str(path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert 'max relative qacc error' in out and 'PASS' in out
    rep = json.loads(path.read_text())
    assert rep['robot'] == 'monopod' and rep['ok'] is True
    assert (rep['samples'], rep['trajectories'], rep['duration_s']) == (20, 1, 0.2)
    assert rep['bounds'] == check.BOUNDS and set(rep['passed']) == set(check.BOUNDS)
    for name, bound in check.BOUNDS.items():
        assert 0 <= rep[name] < bound and rep['passed'][name] is True
    assert '%.3e' % rep['qacc_rel_err'] in out        # the figures printed are the ones written


def test_default_pose_stands_on_floor(robot):
    import mujoco
    m = check.mujoco_model(robot, free_flight=False)
    d = mujoco.MjData(m)
    d.qpos[:] = robot.default_qpos
    mujoco.mj_kinematics(m, d)
    z = [(d.xpos[b] + d.xmat[b].reshape(3, 3) @ p)[2]
         for b, p in zip(robot.link_body_ids[robot.contact_link], robot.contact_local)]
    assert abs(min(z)) < 1e-12
    assert all(zi > -1e-12 for zi in z)


# ---- builder

_MERGE_XML = """
<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="a" pos="0 0 1">
      <joint name="rootx" type="slide" axis="1 0 0"/>
      <joint name="rootz" type="slide" axis="0 0 1"/>
      <joint name="rooty" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.04" mass="2"/>
      <body name="b" pos="0 0 -0.4" euler="0 0.3 0">
        <joint name="k" type="hinge" axis="0 -1 0" armature="0.01" damping="0.2"/>
        <geom type="capsule" fromto="0 0 0 0.1 0 -0.4" size="0.03" mass="1"/>
        <body name="shoe" pos="0.1 0 -0.4" euler="0 -0.5 0">
          <site name="foot_tip" pos="0.02 0 -0.03"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="k" gear="20" ctrlrange="-2 1"/></actuator>
</mujoco>
"""


def test_builder_merges_massless_body_and_handles_axis_sign(tmp_path):
    """A massless welded body (with the foot site) is merged into its parent link; a rotated
    child body and a -y hinge axis are handled; torque bounds are ctrlrange x gear, sorted."""
    path = tmp_path / 'merge.xml'
    path.write_text(_MERGE_XML)
    robot = load_robot(str(path))
    assert robot.link_names == ('a', 'b') and robot.contact_names == ('foot_tip',)
    assert list(robot.joint_sign) == [-1.0]
    np.testing.assert_allclose([robot.tau_min[0], robot.tau_max[0]], [-40.0, 20.0])
    qpos, qvel, ctrl = check.sample_states(robot, np.random.default_rng(0), 10)
    assert check.qacc_errors(robot, qpos, qvel, ctrl).max() < check.QACC_BOUND
    ep, ev = check.contact_kinematics_errors(robot, qpos, qvel)
    assert ep.max() < 1e-12 and ev.max() < 1e-12
    import mujoco
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    d.qpos[:] = qpos[0]
    mujoco.mj_kinematics(m, d)
    from ciscvx_core import dynamics as D
    q, _ = D.from_mujoco(robot, qpos[0], qvel[0])
    np.testing.assert_allclose(D.contact_points(robot, q)[0], d.site_xpos[0][[0, 2]],
                               atol=1e-12)


def test_builder_options_and_errors(tmp_path):
    cheetah = load_robot('half_cheetah', contacts=[('torso', (0.6, 0.0, 0.1))], friction=0.4,
                         restitution=0.2)
    assert cheetah.n_contacts == 1 and cheetah.nu == cheetah.n_act + 3
    np.testing.assert_allclose(cheetah.mu, [0.4])
    np.testing.assert_allclose(cheetah.restitution, [0.2])
    np.testing.assert_allclose(cheetah.contact_local_com[0],
                               np.array([0.6, 0.1]) - cheetah.link_ipos[0])
    default = load_robot('half_cheetah')
    np.testing.assert_allclose(default.contact_local, [[0.06734, 0.0, -0.23193],
                                                       [0.11050, 0.0, -0.16574]], atol=1e-4)
    assert default.nq == 21 and default.n_joints == 6 and default.nx == 42
    with pytest.raises(ValueError, match='unknown robot|neither'):
        load_robot('hexapod')
    bad = tmp_path / 'bad.xml'
    # a massless jointed body is rejected (by MuJoCo's compiler already, else by the builder)
    bad.write_text(_MERGE_XML.replace('mass="1"', 'mass="0"'))
    with pytest.raises(ValueError, match='mass'):
        load_robot(str(bad))
