"""The force law over its envelope: ``python -m collab_joint_force.sweep`` (``make sweep``).

* :mod:`.__main__`: the command line
* :mod:`.grid`: the cells (stiffness x surface motion x desired force x approach speed)
* :mod:`.offline`: one variant in closed loop (``core.closed_loop``: the nodes' cores and
  rules, no DDS) as the series a bag would give
* :mod:`.run`: cells in a worker pool, ours and the baseline on identical inputs
* :mod:`.verdict`: the four targets
* :mod:`.report`: ``sweep.json``, the heatmaps, ``report.md``, the terminal table

``test/test_sweep.py`` checks that :mod:`.offline` scores as the node runner does.

May import: ``scenarios/`` and every layer below it except ``nodes/`` (no rclpy: the parameter
tables come from ``schemas/``); not ``bench/`` or the commands.
"""
