"""The benchmarks: ``python -m collab_joint_force.bench`` (``make bench``) prints the figures.

* :mod:`.__main__`: the whole benchmark, one command
* :mod:`.loop_bench`: the loop as deployed, timed
* :mod:`.probe`: the loop benchmark's processes: the nodes plus timestamps
* :mod:`.floor`: the loop benchmark's floor in plain Python
* :mod:`.ros_floor`: the loop benchmark's floor over rclpy, no computation
* :mod:`.loop_stats`: the figures of one loop run
* :mod:`.node_cost`: each node's hot path, part by part
* :mod:`.core_cost`: the loop's pieces per step, no ROS graph
* :mod:`.observer_core`: the observers per step
* :mod:`.bag_bench`: the recorder at 1 kHz
* :mod:`.controller_offline`: the force controller's offline tuning harness
"""
