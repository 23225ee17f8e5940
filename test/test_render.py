"""Replay pictures (``ciscvx_core.control.render``): a frame shows the robot under a sky, the plan
as a translucent ghost where it differs from the simulation, no dark line along the horizon, and
the recorder's PNG frames, MP4 and GIF.

MuJoCo picks its GL backend when it is first imported, so the rendering runs once, in a
subprocess with ``MUJOCO_GL=egl``; it saves its frames for the tests below to read.
"""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO

SCRIPT = r'''
import json, os, sys
os.environ['MUJOCO_GL'] = 'egl'
import mujoco
import numpy as np
from ciscvx_core.control.render import FrameRecorder, ReplayRenderer
from ciscvx_core.dynamics.terrain import Terrain
from ciscvx_core.plan import Plan
from ciscvx_core.robots import mjcf_path

out = sys.argv[1]
model = mujoco.MjModel.from_xml_path(mjcf_path('monopod'))
stand = np.array(model.key('stand').qpos)
n, duration = 11, 0.2
t = np.linspace(0.0, duration, n)
qpos = np.tile(stand, (n, 1))
qpos[:, 0] = np.linspace(0.0, 0.6, n)         # the plan walks 0.6 m away; the sim stands still
zeros = np.zeros((n, 4))
plan = Plan(robot='monopod', mjcf_path=mjcf_path('monopod'), terrain=Terrain(),
            joint_names=('rootx', 'rootz', 'rooty', 'knee'), actuator_names=('knee',),
            contact_names=('foot',), t_nodes=None, t=t, qpos=qpos, qvel=zeros,
            ctrl=np.zeros((n, 1)), tau=np.zeros((n, 1)), contact_force=None,
            contact_impulse=None, sd=None, xmax=None, contact_mode=None, impact=None)
data = mujoco.MjData(model)
data.qpos[:] = stand
mujoco.mj_forward(model, data)

frames = {}
r = ReplayRenderer(model, 640, 480, plan=plan, overlay=False)
data.time = 0.0
frames['together'] = r.render(data)            # plan and sim at the same state
data.time = duration
frames['apart'] = r.render(data)               # the ghost 0.6 m ahead
r.close()
r = ReplayRenderer(model, 640, 480, plan=None, overlay=False)
frames['no_ghost'] = r.render(data)
r.close()
np.savez(os.path.join(out, 'frames.npz'), **frames)

warnings = []
rec = FrameRecorder(model, os.path.join(out, 'rec'), every=2, fps=25.0, warn=warnings.append,
                    plan=plan)
data.time = 0.0
for step in range(9):                          # frames at steps 0, 2, 4, 6, 8
    data.qpos[2] = stand[2] + 0.05 * step
    mujoco.mj_forward(model, data)
    rec.capture(data, step)
    data.time += 0.02
video = rec.finish()
json.dump(dict(video=video, videos=rec.videos, paths=rec.paths, warnings=warnings),
          open(os.path.join(out, 'rec.json'), 'w'))
'''


@pytest.fixture(scope='module')
def rendered(tmp_path_factory):
    out = tmp_path_factory.mktemp('render')
    env = dict(os.environ, MUJOCO_GL='egl', PYTHONPATH=REPO)
    proc = subprocess.run([sys.executable, '-c', SCRIPT, str(out)], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with np.load(out / 'frames.npz') as f:
        frames = {k: f[k] for k in f.files}
    with open(out / 'rec.json') as f:
        rec = json.load(f)
    return out, frames, rec


def robot_mask(img):
    """Pixels of the monopod's warm (brown, pink) capsules: red well above green and blue,
    unlike the green floor, the blue sky and the blue ghost."""
    x = img.astype(int)
    return (x[..., 0] > x[..., 1] + 25) & (x[..., 0] > x[..., 2] + 40)


def test_a_frame_shows_the_robot_under_a_blue_sky_not_a_black_image(rendered):
    _, frames, _ = rendered
    img = frames['no_ghost']
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    assert img.std() > 10                          # not an empty, uniform image
    sky = img[:60].astype(float)                   # the top rows look above the horizon
    assert sky.mean() > 120, 'the sky is dark'
    assert np.all(sky[..., 2] > sky[..., 0] + 20), 'the sky is not blue'
    floor = img[-60:].astype(float)
    assert floor.mean() > 80 and np.mean(floor[..., 1] > floor[..., 2]) > 0.9   # a green floor
    robot = robot_mask(img)
    assert robot.sum() > 2000, 'the robot is not in the frame'
    cols = np.nonzero(robot.any(axis=0))[0]
    assert 200 < cols.mean() < 440                 # the camera follows the root: centred
    colours = img[robot].astype(float).mean(axis=0)
    assert np.abs(colours - sky.reshape(-1, 3).mean(axis=0)).max() > 60
    assert np.abs(colours - floor.reshape(-1, 3).mean(axis=0)).max() > 60


def test_the_plan_is_drawn_as_a_translucent_ghost_where_it_differs_from_the_sim(rendered):
    _, frames, _ = rendered
    apart, together, plain = (frames[k].astype(int) for k in ('apart', 'together', 'no_ghost'))
    ghost = np.abs(apart - plain).sum(axis=-1) > 40
    assert ghost.sum() > 1500, 'no ghost where plan and sim differ'
    cols = np.nonzero(ghost.any(axis=0))[0]
    assert cols.mean() > 360                       # 0.6 m ahead of the robot: to its right
    tint = apart[ghost].mean(axis=0)
    assert tint[2] > tint[0] + 20                  # bluish
    # translucent: the floor and sky behind the ghost still show through (not a solid colour)
    behind = plain[ghost]
    assert np.corrcoef(behind[:, 1], apart[ghost][:, 1])[0, 1] > 0.3
    assert robot_mask(frames['apart']).sum() > 2000   # the simulated robot is still drawn
    # plan and sim at the same state: the ghost lies on the robot, the frame right of it is
    # the plain one
    assert (np.abs(together - plain).sum(axis=-1)[:, 420:] > 40).sum() < 50


def test_the_horizon_has_no_dark_line(rendered):
    _, frames, _ = rendered
    img = frames['no_ghost'].astype(float)
    lum = img[:240, :160].mean(axis=(1, 2))       # left of the robot, above the floor's middle
    for i in range(2, len(lum) - 2):
        assert lum[i] > 0.9 * min(lum[i - 2], lum[i + 2]), f'dark row {i}: {lum[i - 2:i + 3]}'


def test_recorder_writes_png_frames_a_decodable_mp4_and_a_gif(rendered):
    out, _, rec = rendered
    assert rec['warnings'] == []
    assert len(rec['paths']) == 5 and all(os.path.isfile(p) for p in rec['paths'])
    mp4, gif = rec['videos']['mp4'], rec['videos']['gif']
    assert rec['video'] == mp4 and mp4.endswith('replay.mp4') and gif.endswith('replay.gif')
    import imageio.v2 as iio
    import imageio_ffmpeg
    frames, _ = imageio_ffmpeg.count_frames_and_secs(mp4)
    assert frames == 5
    reader = iio.get_reader(mp4)
    first = reader.get_data(0)
    reader.close()
    assert first.shape == (480, 640, 3) and first.std() > 10
    assert len(iio.mimread(gif)) == 5
    png = iio.imread(rec['paths'][0])
    assert png.shape == (480, 640, 3) and robot_mask(png).sum() > 2000


def test_recorder_reports_failures_instead_of_raising(tmp_path):
    from ciscvx_core.control.render import FrameRecorder
    blocker = tmp_path / 'a_file'
    blocker.write_text('')
    warnings = []
    rec = FrameRecorder(None, str(blocker / 'frames'), warn=warnings.append)
    rec.capture(None, 0)
    assert rec.finish() == '' and rec.paths == [] and rec.videos == {}
    assert len(warnings) == 1 and 'rendering disabled' in warnings[0]
