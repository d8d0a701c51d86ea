"""The force law over its envelope: ``python -m collab_joint_force.sweep`` (``make sweep``).

* :mod:`.__main__`: the command line
* :mod:`.grid`: the cells (stiffness x surface motion x desired force x approach speed, and
  issue 23's rows: moving from t = 0, a velocity step, stiffness and Fd steps while moving)
* :mod:`.draw`: ``--random N --seed S``, cells drawn from the envelope
* :mod:`.offline`: one variant in closed loop (``core.closed_loop``: the nodes' cores and
  rules, no DDS) as the series a bag would give, with the law's surface estimate
* :mod:`.bound`: each cell's physical bound from the configured delays, and its class
* :mod:`.run`: cells (and the moving cells' still twins) in a worker pool, ours and the
  baseline on identical inputs
* :mod:`.verdict`: the targets, against the baseline and against the bound
* :mod:`.report`, :mod:`.plot_bound`: ``sweep.json``, the heatmaps, ``report.md``, the
  terminal table; :mod:`.panels`: the heatmaps' shared layout
* :mod:`.arm_row`: the end-effector law on the simulated 7-joint arm, ours and the baseline
  against the bound (the whole grid's run adds it)

``test/test_sweep.py`` checks that :mod:`.offline` scores as the node runner does;
``test/test_sweep_bound.py`` the bound, its verdicts and a quick random draw.

May import: ``scenarios/`` and every layer below it except ``nodes/`` (no rclpy: the parameter
tables come from ``schemas/``); not ``bench/`` or the commands.
"""
