"""The loop benchmark: the control loop as deployed, timed against two floors (``make bench``
runs it through :mod:`collab_joint_force.bench`).

* :mod:`.run`: starts and times the configurations, the recorder run and the replay speed
* :mod:`.probe`: its processes: the real nodes plus timestamps
* :mod:`.floor`: the same three-process loop in plain Python, no ROS
* :mod:`.ros_floor`: the loop's three hops over rclpy with no work
* :mod:`.stats`: the figures of one loop run from the timestamps
"""
