"""The force law over its envelope: ``python -m collab_joint_force.sweep`` (``make sweep``).

* :mod:`.grid`: the cells (stiffness x surface motion x desired force x approach speed), each
  a validated scenario with ours and the constant-impedance baseline;
* :mod:`.offline`: one variant in closed loop through the nodes' cores and input rules, no
  DDS (the same metrics as the node runner, checked by ``test/test_sweep.py``);
* :mod:`.run`: cells in a worker pool; :mod:`.verdict`: the targets; :mod:`.report`:
  ``sweep.json``, heatmaps, ``report.md`` and the terminal table.
"""
