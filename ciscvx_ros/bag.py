"""rosbag2 recording and reading without a ROS install: MCAP storage, CDR serialization.

The nodes' ``record_bag`` parameter opens a :class:`BagRecorder` (through :func:`recorder`):
every message a node publishes is serialized by rclpy (``rclpy.serialization``, the same CDR
bytes the middleware sends) and written by `rosbags <https://pypi.org/project/rosbags/>`_'
rosbag2 writer (a maintained pure-Python library) with the topic's QoS and the message
definition, so ``ros2 bag info``/``ros2 bag play`` and Foxglove read the bag and its schemas.
The definitions come from ``rosbags``' Jazzy type store, and for packages it does not know
(``ciscvx_interfaces``) from the ``.msg`` files installed under the package's share folder.

Reading: :func:`read_messages` (rclpy messages back from the raw CDR), :func:`read_plans`
(``ciscvx_core.plan.Plan`` of every recorded ``Plan`` message, via ``convert.plan_from_msg``),
:func:`summary` (size and counts per topic). From the command line::

    python -m ciscvx_ros.bag BAG                         # topics, counts, size
    python -m ciscvx_ros.bag BAG --out DIR [--png]       # DIR/<request_id>/solution.npz
                                                         # (and markers.png) per recorded plan
"""
import argparse
import glob
import importlib
import os
import sys
import threading

#: rosbag2 metadata version written (ROS 2 Jazzy's).
BAG_VERSION = 9


# ------------------------------------------------------------------------------------------------
# types
# ------------------------------------------------------------------------------------------------
def msgtype_of(msg):
    """``'pkg/msg/Name'`` of an rclpy message instance or class."""
    cls = msg if isinstance(msg, type) else type(msg)
    return f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'


def message_class(msgtype):
    """The rclpy message class of ``'pkg/msg/Name'`` (``'pkg/Name'`` accepted)."""
    parts = msgtype.split('/')
    return getattr(importlib.import_module(f'{parts[0]}.msg'), parts[-1])


def _definition_dirs(package):
    """Folders that may hold ``package``'s ``.msg`` files: its installed share folder, and for
    this repository's interfaces the source folder ``msg_defs/msg``."""
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(os.path.join(get_package_share_directory(package), 'msg'))
    except Exception:   # not installed, or no ament index
        pass
    if package == 'ciscvx_interfaces':
        repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        dirs.append(os.path.join(repo, 'msg_defs', 'msg'))
    return [d for d in dirs if os.path.isdir(d)]


def typestore():
    """A rosbags type store: ROS 2 Jazzy's standard types (``rosbags.typesys.Stores``)."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def ensure_type(store, msgtype):
    """Register ``msgtype`` and the rest of its package in ``store`` from the package's ``.msg``
    files when the store does not know it; raises LookupError when they cannot be found."""
    if msgtype in store.types:
        return
    from rosbags.typesys import get_types_from_msg
    package = msgtype.split('/')[0]
    for folder in _definition_dirs(package):
        found = {}
        for path in sorted(glob.glob(os.path.join(folder, '*.msg'))):
            with open(path, encoding='utf-8') as f:
                name = f'{package}/msg/{os.path.splitext(os.path.basename(path))[0]}'
                found.update(get_types_from_msg(f.read(), name))
        if msgtype in found:
            store.register({k: v for k, v in found.items() if k not in store.types})
            return
    raise LookupError(f'no message definition of {msgtype} (looked in the type store and in '
                      f'the share folder of {package})')


def _qos(profile):
    """rosbags' ``Qos`` of an rclpy ``QoSProfile`` (None: no offered profile)."""
    if profile is None:
        return []
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    def time(d):        # 0 is rmw's "unspecified" (the default), as ros2 bag writes it
        ns = max(0, int(getattr(d, 'nanoseconds', 0)))
        return QosTime(sec=ns // 10 ** 9, nsec=ns % 10 ** 9)

    return [Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
                reliability=QosReliability(int(profile.reliability)),
                durability=QosDurability(int(profile.durability)),
                deadline=time(profile.deadline), lifespan=time(profile.lifespan),
                liveliness=QosLiveliness(int(profile.liveliness)),
                liveliness_lease_duration=time(profile.liveliness_lease_duration),
                avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))]


# ------------------------------------------------------------------------------------------------
# writing
# ------------------------------------------------------------------------------------------------
def free_path(path):
    """``path`` when nothing is there (an empty folder is removed), else the first of
    ``path_1``, ``path_2``, ... that is free: a bag never overwrites another."""
    path = os.path.abspath(path)
    if os.path.isdir(path) and not os.listdir(path):
        os.rmdir(path)
    if not os.path.exists(path):
        return path
    k = 1
    while os.path.exists(f'{path}_{k}'):
        k += 1
    return f'{path}_{k}'


class BagRecorder:
    """One rosbag2 bag (MCAP, CDR) being written at ``path`` (a new folder; see
    :func:`free_path`). Thread-safe: nodes publish from their worker threads.

    ``write(topic, msg, qos_profile, stamp_ns)`` serializes an rclpy message and appends it;
    the first message of a topic adds its connection (type, definition, offered QoS).
    ``counts``: messages per topic so far. ``close()`` writes ``metadata.yaml``; a bag whose
    process died before has none (``ros2 bag reindex`` restores it).
    """

    def __init__(self, path):
        from rosbags.rosbag2 import StoragePlugin, Writer
        self.path = free_path(path)
        os.makedirs(os.path.dirname(self.path), exist_ok=True)
        self._store = typestore()
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections = {}
        self._lock = threading.Lock()
        self.counts = {}
        self.closed = False
        self._users = 0

    def write(self, topic, msg, qos_profile=None, stamp_ns=None):
        """Append ``msg`` (an rclpy message) on ``topic`` at ``stamp_ns`` (default: now, ns
        since the epoch). A closed recorder ignores it."""
        import time

        from rclpy.serialization import serialize_message
        data = serialize_message(msg)
        msgtype = msgtype_of(msg)
        stamp = time.time_ns() if stamp_ns is None else int(stamp_ns)
        with self._lock:
            if self.closed:
                return
            conn = self._connections.get((topic, msgtype))
            if conn is None:
                ensure_type(self._store, msgtype)
                conn = self._writer.add_connection(topic, msgtype, typestore=self._store,
                                                   offered_qos_profiles=_qos(qos_profile))
                self._connections[(topic, msgtype)] = conn
            self._writer.write(conn, stamp, data)
            self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self):
        """Finish the bag (idempotent)."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self._writer.close()

    def release(self):
        """Drop one user of a recorder from :func:`recorder`; the last one closes it."""
        with _SHARED_LOCK:
            self._users -= 1
            last = self._users <= 0
            if last:
                for key, rec in list(_SHARED.items()):
                    if rec is self:
                        del _SHARED[key]
        if last:
            self.close()


_SHARED = {}
_SHARED_LOCK = threading.Lock()


def recorder(path):
    """The process' open :class:`BagRecorder` for the folder ``path`` (one is opened when there
    is none): nodes of one process given the same ``record_bag`` write one bag. Each caller
    calls :meth:`BagRecorder.release` once. None for an empty ``path``; ValueError when no bag
    can be opened there."""
    if not path:
        return None
    key = os.path.abspath(path)
    with _SHARED_LOCK:
        rec = _SHARED.get(key)
        if rec is None or rec.closed:
            try:
                rec = BagRecorder(key)
            except Exception as exc:   # a folder we cannot write: a parameter error
                raise ValueError(f'record_bag {path!r}: cannot open a bag there: {exc}') from exc
            _SHARED[key] = rec
        rec._users += 1
        return rec


# ------------------------------------------------------------------------------------------------
# reading
# ------------------------------------------------------------------------------------------------
def read_raw(path, topics=None):
    """``(topic, msgtype, stamp_ns, cdr bytes)`` of every message of the bag at ``path`` in
    time order (``topics``: only those)."""
    from rosbags.rosbag2 import Reader
    with Reader(path) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, stamp, data in reader.messages(connections=conns):
            yield conn.topic, conn.msgtype, stamp, bytes(data)


def read_messages(path, topics=None):
    """``(topic, stamp_ns, msg)`` with ``msg`` the rclpy message (``deserialize_message`` of the
    recorded CDR) of every message of the bag, in time order."""
    from rclpy.serialization import deserialize_message
    classes = {}
    for topic, msgtype, stamp, data in read_raw(path, topics):
        if msgtype not in classes:
            classes[msgtype] = message_class(msgtype)
        yield topic, stamp, deserialize_message(data, classes[msgtype])


def plan_messages(path):
    """Every ``ciscvx_interfaces/Plan`` message of the bag (any topic), in time order."""
    from rosbags.rosbag2 import Reader
    with Reader(path) as reader:
        topics = sorted({c.topic for c in reader.connections
                         if c.msgtype == 'ciscvx_interfaces/msg/Plan'})
    return [msg for _, _, msg in read_messages(path, topics)] if topics else []


def read_plans(path):
    """The :class:`ciscvx_core.plan.Plan` of every recorded ``Plan`` message with a trajectory
    (``convert.plan_from_msg``; the geometry of ``convert.markers.with_geometry``)."""
    from .convert import plan_from_msg
    from .convert.markers import with_geometry
    return [with_geometry(plan_from_msg(m)) for m in plan_messages(path)
            if len(m.joint_trajectory.points) >= 2]


def summary(path):
    """``{path, size_bytes, messages, duration_s, topics: {topic: {type, count}}}`` of the bag
    at ``path`` (``size_bytes``: every file in its folder)."""
    from rosbags.rosbag2 import Reader
    size = sum(os.path.getsize(os.path.join(d, f)) for d, _, files in os.walk(path)
               for f in files)
    with Reader(path) as reader:
        topics = {}
        for c in reader.connections:
            entry = topics.setdefault(c.topic, {'type': c.msgtype, 'count': 0})
            entry['count'] += c.msgcount
        return {'path': os.path.abspath(path), 'size_bytes': int(size),
                'messages': int(reader.message_count),
                'duration_s': reader.duration * 1e-9 if reader.message_count else 0.0,
                'topics': dict(sorted(topics.items()))}


# ------------------------------------------------------------------------------------------------
# command line
# ------------------------------------------------------------------------------------------------
def export(path, out, png=False):
    """Write ``<out>/<request_id>/solution.npz`` (and with ``png`` ``markers.png``) for every
    recorded plan of the bag at ``path``; returns the folders written."""
    from ciscvx_core.io.outputs import write_npz
    from ciscvx_core.io.paths import safe_name

    from .convert import plan_from_msg
    from .convert.markers import plan_markers, with_geometry
    written = []
    for k, msg in enumerate(plan_messages(path)):
        if len(msg.joint_trajectory.points) < 2:
            continue
        plan = with_geometry(plan_from_msg(msg))
        folder = os.path.join(out, safe_name(msg.request_id, f'plan-{k + 1}'))
        if folder in written:
            folder = f'{folder}_{k + 1}'
        os.makedirs(folder, exist_ok=True)
        write_npz(plan, os.path.join(folder, 'solution.npz'))
        if png:
            from .marker_png import render_png
            render_png(plan_markers(plan, msg.header.frame_id or 'world'),
                       os.path.join(folder, 'markers.png'), title=msg.request_id)
        written.append(folder)
    return written


def main(argv=None):
    p = argparse.ArgumentParser(prog='python -m ciscvx_ros.bag', description=__doc__.split(
        '\n\n')[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bag', help='a rosbag2 folder (written with record_bag, or by ros2 bag)')
    p.add_argument('--out', help='write <out>/<request_id>/solution.npz per recorded plan')
    p.add_argument('--png', action='store_true',
                   help="with --out: also markers.png, the plan's markers drawn by matplotlib")
    args = p.parse_args(argv)
    try:
        info = summary(args.bag)
    except Exception as exc:
        print(f'bag: cannot read {args.bag}: {exc}', file=sys.stderr)
        return 2
    print(f'{info["path"]}: {info["size_bytes"] / 2 ** 20:.2f} MiB, {info["messages"]} '
          f'messages over {info["duration_s"]:.2f} s')
    for topic, t in info['topics'].items():
        print(f'  {topic:32s} {t["type"]:40s} {t["count"]:6d}')
    if args.out:
        for folder in export(args.bag, args.out, args.png):
            print(f'wrote {folder}/ ({", ".join(sorted(os.listdir(folder)))})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
