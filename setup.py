"""ament_python package setup (the layout of ros2/demos demo_nodes_py)."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'collab_joint_force'


def tree(src: str, dst: str) -> list:
    """data_files entries installing every file under ``src`` to ``share/<pkg>/<dst>``."""
    entries = []
    for root, _dirs, files in os.walk(src):
        paths = [os.path.join(root, f) for f in sorted(files) if not f.endswith('.pyc')]
        if paths:
            rel = os.path.relpath(root, src)
            target = os.path.normpath(os.path.join('share', package_name, dst, rel))
            entries.append((target, paths))
    return entries


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('collab_joint_force/config/*.yaml')
         + glob('collab_joint_force/config/*.xml')),
        ('share/' + package_name + '/eds', glob('collab_joint_force/drive/eds/*.eds')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ] + tree('msg_defs', 'msg_defs') + tree('collab_joint_force/scenarios/files', 'scenarios'),
    package_data={package_name: ['config/*.yaml', 'config/*.xml', 'scenarios/files/*.yaml',
                                 'drive/eds/*.eds']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='collab_joint_force maintainers',
    maintainer_email='maintainers@collab-joint-force.invalid',
    description='Sensorless force tracking for a collaborative joint (ICIRA 2021).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_bridge = collab_joint_force.console:sim_bridge',
            'observer = collab_joint_force.console:observer',
            'impedance_controller = collab_joint_force.console:impedance_controller',
            'arm_controller = collab_joint_force.console:arm_controller',
            'recorder = collab_joint_force.console:recorder',
            'player = collab_joint_force.console:player',
            'drive_bridge = collab_joint_force.console:drive_bridge',
            'drive_sim = collab_joint_force.drive.sim_drive:main',
            'bag = collab_joint_force.bag_command:main',
            'demo = collab_joint_force.demo:main',
            'stack = collab_joint_force.console:stack',
        ],
    },
)
