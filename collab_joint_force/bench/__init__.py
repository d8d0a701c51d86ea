"""The benchmarks: ``python -m collab_joint_force.bench`` (``make bench``) prints the figures.

* :mod:`.__main__`: the whole benchmark, one command
* :mod:`.loop`: the loop benchmark (the loop as deployed, timed) and its processes
* :mod:`.node_cost`: each node's hot path, part by part
* :mod:`.core_cost`: the loop's pieces per step, no ROS graph
* :mod:`.observer_cost`: the observers per step
* :mod:`.can_loop`: the closed loop over a CAN bus in separate processes, the bus figures
* :mod:`.bag_bench`: the recorder at 1 kHz
"""
