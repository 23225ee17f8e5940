"""Packaging: the colcon/ament layout a real ROS install needs, the ROS-free core, and lint."""
import os
import shutil
import subprocess
import sys

import pytest

from conftest import REPO


def _source_files():
    out = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard'], cwd=REPO,
                         check=True, capture_output=True, text=True).stdout.split()
    return [f for f in out if os.path.isfile(os.path.join(REPO, f))]


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    """``colcon build`` of both packages from a clean copy of the sources (as a ROS user would)."""
    colcon = os.path.join(os.path.dirname(sys.executable), 'colcon')
    if not os.path.exists(colcon):
        pytest.fail('colcon is not installed in the test environment (run `make setup`)')
    ws = tmp_path_factory.mktemp('ws')
    src = ws / 'src' / 'ciscvx_ros'
    for rel in _source_files():
        dest = src / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(os.path.join(REPO, rel), dest)
    env = dict(os.environ)
    env['AMENT_PREFIX_PATH'] = sys.prefix
    # colcon does not descend into a package it found: name the nested interface package too.
    cmd = [colcon, 'build', '--base-paths', str(src), str(src / 'msg_defs'),
           '--build-base', str(ws / 'build'), '--install-base', str(ws / 'install'),
           '--cmake-args', '-DBUILD_TESTING=OFF', f'-DPython3_EXECUTABLE={sys.executable}',
           '--event-handlers', 'console_direct-']
    proc = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    return ws / 'install'


def test_colcon_lists_both_packages_only_when_named():
    colcon = os.path.join(os.path.dirname(sys.executable), 'colcon')
    both = subprocess.run([colcon, 'list', '--names-only', '--base-paths', REPO,
                           os.path.join(REPO, 'msg_defs')],
                          capture_output=True, text=True, check=True).stdout.split()
    assert sorted(both) == ['ciscvx_interfaces', 'ciscvx_ros']


def test_colcon_install_has_ament_index_entries(colcon_install):
    for pkg in ('ciscvx_ros', 'ciscvx_interfaces'):
        index = colcon_install / pkg / 'share' / 'ament_index' / 'resource_index'
        marker = index / 'packages' / pkg
        assert marker.is_file(), f'missing ament index entry for {pkg}'
        assert (colcon_install / pkg / 'share' / pkg / 'package.xml').is_file()
    config = colcon_install / 'ciscvx_ros' / 'share' / 'ciscvx_ros' / 'config'
    shipped = sorted(f for f in os.listdir(os.path.join(REPO, 'config'))
                     if f.endswith(('.yaml', '.rviz')))
    installed = sorted(os.listdir(config)) if config.is_dir() else []
    assert installed == shipped and 'ciscvx.rviz' in installed


def test_colcon_installs_the_launch_file_where_ros2_launch_looks(colcon_install):
    """``ros2 launch ciscvx_ros planner.launch.py`` finds share/ciscvx_ros/launch/; the file is
    imported (where ``launch`` is installed) in test_launch.py."""
    launch = colcon_install / 'ciscvx_ros' / 'share' / 'ciscvx_ros' / 'launch'
    shipped = sorted(f for f in os.listdir(os.path.join(REPO, 'launch'))
                     if f.endswith('.launch.py'))
    assert shipped == ['planner.launch.py']
    assert sorted(os.listdir(launch)) == shipped
    installed = (launch / 'planner.launch.py').read_text()
    with open(os.path.join(REPO, 'launch', 'planner.launch.py')) as f:
        assert installed == f.read()


def test_colcon_installed_interfaces_import(colcon_install):
    prefix = colcon_install / 'ciscvx_interfaces'
    site = prefix / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}' \
        / 'site-packages'
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(site), env.get('PYTHONPATH', '')])
    env['LD_LIBRARY_PATH'] = os.pathsep.join([str(prefix / 'lib'), env.get('LD_LIBRARY_PATH', '')])
    code = ('import ciscvx_interfaces.msg as m, ciscvx_interfaces.action as a; '
            'print(m.__file__); print(a.PlanTrajectory.Goal().goal.robot == "")')
    proc = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                          cwd=str(colcon_install))
    assert proc.returncode == 0, proc.stderr
    first, second = proc.stdout.split()
    assert first.startswith(str(site)) and second == 'True'


def test_colcon_installs_executables(colcon_install):
    """The layout `ros2 run ciscvx_ros <exe>` needs: install/ciscvx_ros/lib/ciscvx_ros/<exe>."""
    from importlib.metadata import distribution
    exes = [ep.name for ep in distribution('ciscvx_ros').entry_points
            if ep.group == 'console_scripts']
    lib = colcon_install / 'ciscvx_ros' / 'lib' / 'ciscvx_ros'
    for exe in exes:
        assert os.access(lib / exe, os.X_OK), f'{exe} is not installed where ros2 run looks'
    stray = {'planner', 'tracker'} - set(exes)
    for exe in stray:  # a node that does not exist yet must not have an entry point either
        assert not (lib / exe).exists()


def test_core_imports_without_rclpy():
    code = ('import sys\n'
            'import ciscvx_core, ciscvx_core.robots, ciscvx_core.dynamics  # noqa\n'
            'import pkgutil, importlib\n'
            'for m in pkgutil.walk_packages(ciscvx_core.__path__, "ciscvx_core."):\n'
            '    if not m.name.endswith("__main__"):\n'
            '        importlib.import_module(m.name)\n'
            'bad = sorted(k for k in sys.modules if k.split(".")[0] in ("rclpy", "ciscvx_ros"))\n'
            'assert not bad, bad\n'
            'print("ok")\n')
    proc = subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0 and proc.stdout.strip().endswith('ok'), proc.stderr[-3000:]


def test_flake8_clean():
    proc = subprocess.run([sys.executable, '-m', 'flake8', 'ciscvx_core', 'ciscvx_ros', 'test',
                           'benchmarks', 'launch', 'setup.py'], cwd=REPO, capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stdout[-4000:]
