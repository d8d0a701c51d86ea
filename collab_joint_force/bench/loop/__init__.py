"""The loop benchmark: the control loop as deployed, timed against two floors.

:mod:`.run` starts and times the configurations (``make bench`` runs it through
:mod:`collab_joint_force.bench`); the processes it starts are its roles: :mod:`.probe` (the
real nodes with timestamps), :mod:`.floor` (the same three-process loop in plain Python, no
ROS) and :mod:`.ros_floor` (the three hops over rclpy with no work); :mod:`.stats` turns
their timestamps into the figures.
"""
