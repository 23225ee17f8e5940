"""ciscvx_ros: one distribution with the ROS-free solver core and the rclpy nodes."""
import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'ciscvx_ros'


def data_tree(dest_root, src_root, pattern):
    """Data-file entries that keep the folder layout of ``src_root`` under ``dest_root``."""
    entries = {}
    for path in glob.glob(os.path.join(src_root, '**', pattern), recursive=True):
        if os.path.isfile(path):
            rel = os.path.relpath(os.path.dirname(path), src_root)
            entries.setdefault(os.path.normpath(os.path.join(dest_root, rel)), []).append(path)
    return sorted(entries.items())


# The nodes' executables (ament layout: lib/ciscvx_ros/<name>, where `ros2 run` looks).
CONSOLE_SCRIPTS = [
    'planner = ciscvx_ros.planner:main',
    'tracker = ciscvx_ros.tracker:main',
    'demo = ciscvx_ros.demo:console',
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=['ciscvx_core', 'ciscvx_core.*',
                                    'ciscvx_ros', 'ciscvx_ros.*']),
    package_data={'ciscvx_core': ['robots/*.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/launch', sorted(glob.glob('launch/*.launch.py'))),
    ] + data_tree('share/' + PACKAGE + '/config', 'config', '*.yaml')
    + data_tree('share/' + PACKAGE + '/config', 'config', '*.rviz'),
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='ciscvx developers',
    maintainer_email='dev@ciscvx.invalid',
    description='CI-SCvx contact-implicit trajectory planner for legged robots (ROS 2 Jazzy)',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={'console_scripts': CONSOLE_SCRIPTS},
)
