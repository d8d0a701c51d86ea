"""The benchmarks: ``python -m collab_joint_force.bench`` (``make bench``) prints the figures.

* :mod:`.__main__`: the whole benchmark, one command
* :mod:`.loop`: the closed loop as processes, timed: as deployed over DDS (against two
  floors) and over a CAN bus (``loop/can.py``)
* :mod:`.node_cost`: each node's hot path, part by part
* :mod:`.core_cost`: the loop's pieces per step, no ROS graph
* :mod:`.observer_cost`: the observers per step
* :mod:`.bag_bench`: the recorder at 1 kHz
* :mod:`.arm_cost`: the 7-joint arm's observer and end-effector law per cycle
* :mod:`.arm_nodes`: the 7-joint arm's nodes composed in one process: CPU per cycle, the rate
  bound

May import: ``scenarios/`` and every layer below it; only the modules that start or time nodes
import ``nodes/`` (``test/test_imports.py``: ``RUNS_NODES``); not ``sweep/`` or the commands.
"""
