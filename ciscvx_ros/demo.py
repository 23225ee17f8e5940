"""``make demo``: planner, tracker and a client node in one process, one goal, one table.

    python -m ciscvx_ros.demo [--task config/monopod_reduced.yaml] [--out out/demo]
                              [--real-time-factor 0] [--tracker-mode mpc] [--no-render]
                              [--timeout 900] [--bag DIR]

The planner preloads the task's robot with the task's solver settings, the client sends the task
as a PlanTrajectory goal and prints one line per SCP iteration from the feedback; the tracker
replays the resulting plan in MuJoCo (rendering PNG frames and a GIF/MP4 headless). The demo ends
with a table (status, iterations, times, tracking errors) and the paths it wrote:
``<out>/solve/<request_id>/`` (summary.json, solution.npz, figures) and
``<out>/replay/<request_id>/`` (frames, video); with ``--bag DIR`` also a rosbag2 bag (MCAP) of
every message the planner and the tracker published (``record_bag``), its path printed and its
size and message counts in ``<out>/bag.json``. Exit status: 0 when the plan is valid (converged)
and its replay finished without diverging; 1 otherwise; 2 for a task that cannot be solved.
"""
import os

os.environ.setdefault('MUJOCO_GL', 'egl')       # before anything imports mujoco
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import argparse  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402

from ciscvx_core.control.replay import DEFAULT_MODE, MODES  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_TASK = os.path.join('config', 'monopod_reduced.yaml')


def _find_task(path):
    """``path`` as given, else relative to the repository, else the installed share/config."""
    for candidate in (path, os.path.join(REPO, path)):
        if os.path.isfile(candidate):
            return candidate
    try:
        from ament_index_python.packages import get_package_share_directory
        candidate = os.path.join(get_package_share_directory('ciscvx_ros'), 'config',
                                 os.path.basename(path))
        if os.path.isfile(candidate):
            return candidate
    except Exception:
        pass
    return path


def _fmt(x, spec='.4g'):
    try:
        return format(float(x), spec)
    except (TypeError, ValueError):
        return str(x)


def phase_profile_text(profile):
    """One line of ``summary.json``'s ``profile``: iterations and seconds of the delta descent,
    the delta_min tail and the refinement, Algorithm 1's updates and how it ended."""
    ph, up = profile['phases'], profile['updates']
    parts = [f'{name} {ph[name]["iterations"]} it / {ph[name]["seconds"]:.1f} s'
             for name in ('descent', 'tail', 'refine')]
    return (', '.join(parts) + f'; Algorithm 1: {up["bisect"]} bisect, {up["hold"]} hold, '
            f'{up["shrink"]} shrink, ended by {profile["algorithm1_end"]}')


def _table(rows):
    width = max(len(k) for k, _ in rows)
    return '\n'.join(f'  {k.ljust(width)}  {v}' for k, v in rows)


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog='python -m ciscvx_ros.demo', description=__doc__.split(
        '\n\n')[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--task', default=DEFAULT_TASK, help='task file (YAML), default %(default)s')
    p.add_argument('--out', default=os.path.join('out', 'demo'), help='output folder')
    p.add_argument('--real-time-factor', type=float, default=0.0,
                   help='replay speed (0 = as fast as possible, 1 = real time)')
    p.add_argument('--tracker-mode', default=DEFAULT_MODE, choices=MODES,
                   help="the tracker's replay mode, default %(default)s")
    p.add_argument('--no-render', action='store_true', help='do not render the replay')
    p.add_argument('--no-figures', action='store_true', help='do not write the HTML figures')
    p.add_argument('--timeout', type=float, default=900.0, help='give up after this many s')
    p.add_argument('--bag', metavar='DIR', default='',
                   help='record the run to a rosbag2 bag in DIR (a new folder; DIR_1, ... when '
                        'DIR exists) and write its size and counts to <out>/bag.json')
    return p.parse_args(argv)


def run(args):
    import rclpy
    import yaml
    from ciscvx_interfaces.action import PlanTrajectory
    from ciscvx_interfaces.msg import ErrorCode, TrackingState
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.parameter import Parameter

    import ciscvx_core  # noqa: F401  (JAX set-up before any solver import)
    from ciscvx_core.io.tasks import load_task_file
    from ciscvx_core.pipeline import robot_model
    from ciscvx_core.transcription.task import TaskError

    from . import bag, convert, qos
    from .action_client import SafeActionClient
    from .planner import PlannerNode, output_folder
    from .tracker import TrackerNode

    task_path = _find_task(args.task)
    try:
        task, settings, _ = load_task_file(task_path, robot_model)
    except TaskError as exc:
        print(f'demo: task {task_path}: {exc.code}: {exc.message}', file=sys.stderr)
        return 2
    with open(task_path) as f:
        task_dict = yaml.safe_load(f)
    request_id = f'{task_dict.get("name") or task.robot}-{time.strftime("%Y%m%d-%H%M%S")}'
    out = os.path.abspath(args.out)
    solve_dir, replay_dir = os.path.join(out, 'solve'), os.path.join(out, 'replay')
    print(f'demo: {task_path}: {task.robot} on {task.terrain.kind} ground, horizon '
          f'[{task.t_min:g}, {task.t_max:g}] s, {settings.nodes} nodes x {settings.substeps} '
          f'substeps')

    bag_path = bag.free_path(args.bag) if args.bag else ''
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = MultiThreadedExecutor(num_threads=8, context=context)
    nodes, action = [], None
    stop = threading.Event()

    def spin():
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, name='demo-spin', daemon=True)
    try:
        solver_params = [Parameter('solver.' + k, value=v)
                         for k, v in settings.as_dict().items()]
        print('demo: starting the planner (compiles the solver kernels, or loads them from '
              'the JAX cache) ...')
        t0 = time.monotonic()
        planner = PlannerNode(context=context, parameter_overrides=[
            Parameter('robots', value=[task.robot]),
            Parameter('preload_terrains', value=[task.terrain.kind]),
            Parameter('output_dir', value=solve_dir),
            Parameter('write_figures', value=not args.no_figures),
            Parameter('record_bag', value=bag_path)] + solver_params)
        nodes.append(planner)
        print(f'demo: planner ready after {time.monotonic() - t0:.1f} s')
        tracker = TrackerNode(context=context, parameter_overrides=[
            Parameter('real_time_factor', value=float(args.real_time_factor)),
            Parameter('mode', value=args.tracker_mode),
            Parameter('render_dir', value='' if args.no_render else replay_dir),
            Parameter('record_bag', value=bag_path)])
        nodes.append(tracker)
        client = rclpy.create_node('demo_client', context=context)
        nodes.append(client)
        for n in nodes:
            executor.add_node(n)
        spinner.start()

        states = []
        done = threading.Event()

        def on_tracking(msg):
            if msg.request_id == request_id:
                states.append(msg)
                if msg.done:
                    done.set()

        client.create_subscription(TrackingState, '/tracker/tracking', on_tracking,
                                   qos.TRACKING)
        # sent from this thread while `spinner` spins: see action_client.py
        action = SafeActionClient(client, PlanTrajectory, '/planner/plan_trajectory',
                                  callback_group=ReentrantCallbackGroup())
        if not action.wait_for_server(timeout_sec=30.0):
            print('demo: the planner action server did not appear', file=sys.stderr)
            return 1

        def on_feedback(msg):
            f = msg.feedback
            print(f'  iter {f.iteration:4d}  delta {_fmt(f.delta, ".3e")}  J_px '
                  f'{_fmt(f.j_px, ".3e")}  J_ep {_fmt(f.j_ep, ".3e")}  cost {_fmt(f.cost, ".4g")}'
                  f'  {f.elapsed_s:7.2f} s', flush=True)

        goal = convert.goal_from_task_file(task_dict, request_id)
        print(f'demo: sending goal {request_id}')
        t_goal = time.monotonic()
        sent = action.send_goal_async(PlanTrajectory.Goal(goal=goal),
                                      feedback_callback=on_feedback)
        deadline = t_goal + args.timeout
        while not sent.done() and time.monotonic() < deadline:
            time.sleep(0.05)
        handle = sent.result() if sent.done() else None
        if handle is None or not handle.accepted:
            print('demo: the goal was not accepted', file=sys.stderr)
            return 1
        fut = handle.get_result_async()
        while not fut.done() and time.monotonic() < deadline:
            time.sleep(0.05)
        if not fut.done():
            print(f'demo: no result within {args.timeout:g} s; canceling', file=sys.stderr)
            handle.cancel_goal_async()
            return 1
        result = fut.result().result
        plan = result.plan
        replayed = bool(plan.joint_trajectory.points)
        if replayed:
            done.wait(max(1.0, min(120.0, deadline - time.monotonic())))
        last = states[-1] if states and states[-1].done else None

        st = plan.stats
        rows = [('status', f'{plan.status_text or "-"} ({convert.error_name(result.error_code)})'
                 + ('' if plan.valid else ', NOT valid')),
                ('message', result.error_msg or plan.message),
                ('iterations', str(st.iterations)),
                ('solve time', f'{st.solve_time_s:.2f} s (+ {st.compile_time_s:.1f} s compile '
                 f'or cache load; action round trip {time.monotonic() - t_goal:.1f} s)'),
                ('final time', f'{st.final_time_s:.3f} s'),
                ('objective', _fmt(st.cost)),
                ('verification', 'passed' if plan.verification.passed else
                 (plan.verification.report or 'not passed'))]
        if last is not None:
            names = {TrackingState.STATUS_DONE: 'done', TrackingState.STATUS_DIVERGED:
                     'DIVERGED', TrackingState.STATUS_REJECTED: 'REJECTED'}
            summary = tracker.last_summary or {}
            rows += [('replay', f'{names.get(last.status, last.status)} after '
                      f'{last.sim_time:.3f} of {last.plan_duration:.3f} s ({last.mode})'),
                     ('root position err', f'final {last.root_position_error:.4f} m, max '
                      f'{_fmt(summary.get("max_root_position_error"))} m'),
                     ('root pitch err', f'final {last.root_pitch_error:.4f} rad, max '
                      f'{_fmt(summary.get("max_root_pitch_error"))} rad'),
                     ('joint err', f'rms {_fmt(summary.get("joint_error_rms"))} rad, max '
                      f'{_fmt(summary.get("max_joint_error"))} rad'),
                     ('replay torque cost', f'{last.cumulative_torque_cost:.4g} N^2 m^2 s '
                      f'(plan {_fmt(summary.get("planned_torque_cost"))})')]
        else:
            rows.append(('replay', 'none' if not replayed else 'no final tracking state'))
        solved_dir = output_folder(solve_dir, request_id)
        try:
            import json
            with open(os.path.join(solved_dir, 'summary.json')) as f:
                solved = json.load(f)
            rows.insert(6, ('torque cost', f'{solved["torque_cost"]:.4g} N^2 m^2 s '
                            '(integral of the squared joint torques)'))
            rows.insert(3, ('phase profile', phase_profile_text(solved['profile'])))
        except (OSError, ValueError, KeyError, TypeError):
            pass
        if os.path.isdir(solved_dir):
            files = sorted(os.listdir(solved_dir))
            rows.append(('solution', f'{solved_dir}/ ({", ".join(files)})'))
        summary = tracker.last_summary or {}
        if summary.get('frames'):
            rows.append(('replay frames', f'{summary["frames_dir"]}/ ({summary["frames"]} PNG)'))
        if summary.get('video'):
            rows.append(('replay video', summary['video']))
        print('\n' + _table(rows) + '\n')
        ok = plan.valid and last is not None and last.status == TrackingState.STATUS_DONE
        if not ok:
            why = ('the plan is not valid' if not plan.valid else
                   'the replay did not finish cleanly')
            print(f'demo: FAILED: {why}', file=sys.stderr)
        return 0 if ok and result.error_code.value == ErrorCode.NONE else 1
    finally:
        stop.set()
        if spinner.is_alive():
            spinner.join(10.0)
        if action is not None:
            action.destroy()
        for n in reversed(nodes):
            executor.remove_node(n)
            n.destroy_node()
        executor.shutdown(timeout_sec=5.0)
        if context.ok():
            rclpy.shutdown(context=context)
        if bag_path:                  # the nodes are gone, so the bag is closed
            _report_bag(bag_path, out, args, task_path, request_id)


def _report_bag(path, out, args, task_path, request_id):
    """Print the bag's path and size; write ``<out>/bag.json`` (``bag.summary`` and the run)."""
    import json

    from . import bag
    try:
        info = bag.summary(path)
    except Exception as exc:
        print(f'demo: the bag {path} cannot be read: {exc!r}', file=sys.stderr)
        return
    task = os.path.relpath(task_path, REPO) if os.path.abspath(task_path).startswith(REPO) \
        else task_path
    info.update(request_id=request_id, task=task, tracker_mode=args.tracker_mode,
                real_time_factor=args.real_time_factor,
                command='python -m ciscvx_ros.demo --bag DIR')
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, 'bag.json'), 'w') as f:
        json.dump(info, f, indent=2)
        f.write('\n')
    print(f'demo: bag {path} ({info["size_bytes"] / 2 ** 20:.2f} MiB, {info["messages"]} '
          f'messages on {len(info["topics"])} topics; {os.path.join(out, "bag.json")}): '
          f'ros2 bag info {path}')


def main(argv=None):
    return run(parse_args(argv))


def console():
    """Console-script entry point (``demo``): exits with :func:`main`'s status."""
    sys.exit(main())


if __name__ == '__main__':
    sys.exit(main())
