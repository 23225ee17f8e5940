"""Small message helpers: durations, labelled multiarrays, joint trajectories, short texts and
texts for log lines."""
import array

import numpy as np
from builtin_interfaces.msg import Duration
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

MESSAGE_LIMIT = 500
LOG_LIMIT = 80


def short(text, limit=MESSAGE_LIMIT):
    """``text`` cut to ``limit`` characters: an error message stays readable (and a log line
    short) whatever a client sent, e.g. a robot name of a megabyte."""
    text = str(text)
    return text if len(text) <= limit else text[:limit - 3] + '...'


def log_text(text, limit=LOG_LIMIT):
    """``text`` fit for one log line: every character that is not printable (newlines, carriage
    returns, tabs, terminal escapes, line separators, lone surrogates) written as its ``repr``
    escape, then cut to ``limit`` characters (``...`` marks a cut). Only the first ``limit``
    characters are looked at, so a request id of a megabyte costs nothing.

    ``log_text('a\\nb') == 'a\\\\nb'``; ``log_text('x' * 100, 10) == 'xxxxxxx...'``.
    """
    text = str(text)
    head = text[:limit]
    out = ''.join(c if c.isprintable() else repr(c)[1:-1] for c in head)
    if len(text) > limit or len(out) > limit:
        out = out[:max(limit - 3, 0)] + '...'
    return out


def seconds_to_duration(t):
    ns = int(round(float(t) * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def duration_to_seconds(d):
    return d.sec + d.nanosec * 1e-9


def multiarray(values, labels):
    """A ``Float64MultiArray`` of ``values`` (row-major) with one labelled dim per axis."""
    arr = np.ascontiguousarray(values, dtype=float)
    if arr.ndim != len(labels):
        raise ValueError(f'array of shape {arr.shape} for labels {labels}')
    msg = Float64MultiArray()
    stride = int(arr.size)
    dims = []
    for label, size in zip(labels, arr.shape):
        dims.append(MultiArrayDimension(label=label, size=int(size), stride=stride))
        stride = stride // int(size) if size else 0
    msg.layout.dim = dims
    msg.layout.data_offset = 0
    msg.data = array.array('d', arr.ravel())
    return msg


def multiarray_to_numpy(msg):
    """The array of a ``Float64MultiArray`` written by :func:`multiarray` (shape from its dims).
    Raises ValueError when the dims do not match the data."""
    data = np.asarray(msg.data, dtype=float)[msg.layout.data_offset:]
    shape = tuple(int(d.size) for d in msg.layout.dim)
    if not shape:
        return data
    if int(np.prod(shape)) != data.size:
        raise ValueError(f'multiarray layout {shape} does not match its {data.size} values')
    return data.reshape(shape)


def joint_trajectory(joint_names, t, qpos, qvel, effort, stamp=None, frame_id=''):
    """A ``JointTrajectory`` of ``M`` points: ``t (M,)`` s from the start, ``qpos``, ``qvel``,
    ``effort`` (M, n_joints) in ``joint_names`` order."""
    traj = JointTrajectory()
    if stamp is not None:
        traj.header.stamp = stamp
    traj.header.frame_id = frame_id
    traj.joint_names = [str(n) for n in joint_names]
    points = []
    for k in range(len(t)):
        points.append(JointTrajectoryPoint(
            positions=array.array('d', qpos[k]), velocities=array.array('d', qvel[k]),
            effort=array.array('d', effort[k]), time_from_start=seconds_to_duration(t[k])))
    traj.points = points
    return traj
