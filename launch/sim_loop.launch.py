"""The simulated loop: sim_bridge, observer and impedance_controller, each with its installed
``config/<node>.yaml``; ``record:=true`` adds the recorder.

    ros2 launch collab_joint_force sim_loop.launch.py [record:=true] [bag:=my_run]

The bridge runs on wall time (``mode: wall``, 500 Hz). The controller holds the start position
until a reference arrives. As in the README ("With ROS 2 Jazzy installed"), first the desired
force, left running (the controller drops a desired force older than desired_force_timeout,
2 s, and it repeats at 1 Hz), then, in another terminal, a reference beyond the surface: the
approach is then guarded (approach_speed); the other order starts with a free-motion impact.

    ros2 topic pub /desired_force std_msgs/msg/Float64MultiArray "{data: [2.0]}"
    ros2 topic pub --once /reference_position std_msgs/msg/Float64MultiArray "{data: [0.25]}"

launch is not installable from the PyPI wheels this package is tested with: test/test_launch.py
checks this file statically against launch's Jazzy signatures (README, "Launch files").
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'collab_joint_force'
LOOP = ('sim_bridge', 'observer', 'impedance_controller')


def generate_launch_description() -> LaunchDescription:
    """The three loop nodes and, with ``record:=true``, the recorder."""
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    loop = [Node(package=PACKAGE, executable=name, name=name, output='screen',
                 parameters=[os.path.join(config, f'{name}.yaml')]) for name in LOOP]
    recorder = Node(package=PACKAGE, executable='recorder', name='recorder', output='screen',
                    parameters=[os.path.join(config, 'recorder.yaml'),
                                {'uri': LaunchConfiguration('bag')}],
                    condition=IfCondition(LaunchConfiguration('record')))
    return LaunchDescription([
        DeclareLaunchArgument('record', default_value='false',
                              description='also record the loop (true or false)'),
        DeclareLaunchArgument('bag', default_value='',
                              description='bag directory to record to (empty: '
                              'rosbag2_<date>-<time>)'),
        *loop,
        recorder,
    ])
