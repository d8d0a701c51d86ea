"""A scenario variant in closed loop without DDS: the nodes' cores and rules, called directly.

What :func:`collab_joint_force.scenarios.runner.run_inprocess` does with messages, this module
does with the same objects and in the same order, at about 0.1 ms per 2 ms cycle instead of
~1 ms:

* the bridge (``sim_bridge`` in lockstep): ``FlexibleJointPlant`` built from the bridge's
  validated configuration (``plant_config``, ``environment``), advanced one period on each
  command, the first period with ``q0`` as command; the joint state is stamped with the plant
  time rounded to the nanosecond, as ``sec_to_stamp`` does;
* the driver: ``desired_force(t)`` and ``reference(t)`` of the scenario on each cycle, before
  the estimate of that cycle reaches the controller (the executor's FIFO order in-process);
* the observer: ``MomentumObserver.step`` on the joint state (its ``external_torque`` is
  published before its ``contact``, so a changed flag reaches the controller one cycle later),
  then its :class:`~collab_joint_force.core.observer.collision.CollisionDetector` on the estimate,
  against the controller's ``expected_torque`` of the previous cycle (one cycle late, as over
  DDS: the controller answers the estimate the observer has just published);
* the controller: :class:`~collab_joint_force.core.law.cycle.ControlCycle` around
  ``ImpedanceController``, the node's own input rules; the detector's collision state goes to
  ``ControlCycle.collision`` after the contact flag (the observer node publishes
  ``collision`` after ``external_torque`` and ``contact``, so the live controller acts on it
  from its next cycle, and so does this loop).

The result is the :class:`~collab_joint_force.scenarios.measures.Series` :mod:`.score` would
read from the run's bag, so the same metrics apply; ``test/test_sweep.py`` checks that a
sample of sweep cells scores the same through the node runner. Parameter changes at run time
(``changes``) are not supported here.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Dict, List

import numpy as np

from collab_joint_force.params import node_config
from collab_joint_force.scenarios.measures import Series
from collab_joint_force.scenarios.spec import Scenario
from collab_joint_force.schemas import schema_module

PERIOD = 0.002


@dataclass
class OfflineRun:
    """One variant's run: the series to score and what the controller reported."""

    series: Series
    steps: int
    holds: int
    gave_up: bool
    osc_events: int


def _configs(sc: Scenario, variant: str) -> Dict[str, Dict[str, Any]]:
    params = sc.node_params(variant)
    return {n: node_config(schema_module(n).SCHEMA, schema_module(n).validate, params[n])
            for n in params}


def run_offline(sc: Scenario, variant: str) -> OfflineRun:
    """Run ``variant`` of ``sc`` for its duration; ValueError if a node refuses its
    parameters or the scenario changes parameters at run time."""
    if sc.changes:
        raise ValueError(f'{sc.name}: run-time parameter changes need the node runner')
    if not sc.controller:
        raise ValueError(f'{sc.name}: observer-only scenarios need the node runner')
    from collab_joint_force.core.law.cycle import ControlCycle
    from collab_joint_force.core.observer.collision import CollisionDetector
    from collab_joint_force.core.law.controller import ImpedanceController
    from collab_joint_force.core.observer.momentum import MomentumObserver
    from collab_joint_force.core.sim.plant import FlexibleJointPlant
    from collab_joint_force.schemas.impedance_controller import law_config
    from collab_joint_force.schemas.observer import build_model, contact_params, observer_params
    from collab_joint_force.schemas.sim_bridge import environment, plant_config

    cfg = _configs(sc, variant)
    bc, oc, cc = cfg['sim_bridge'], cfg['observer'], cfg['impedance_controller']
    surface, disturbance = environment(bc)
    plant = FlexibleJointPlant(plant_config(bc), surface, disturbance, seed=bc['seed'])
    plant.reset(bc['q0'])
    period = 1.0 / bc['rate']
    obs = MomentumObserver(build_model(oc), observer_params(oc), contact_params(oc))
    col = CollisionDetector(1, contact_params(oc), oc['expected_timeout'],
                            oc['collision_drift_rate'])
    core = ImpedanceController(law_config(cc), 1, cc['link_length'],
                               cc['surface_side'])
    clock = [0.0]
    out: List[Any] = []

    def publish(q_cmd: np.ndarray, status: Any, _key: Any) -> None:
        out.append((q_cmd, status))

    cyc = ControlCycle(core, 1, cc, lambda: clock[0], publish)
    n = int(math.floor(sc.duration / period + 1e-9)) + 1
    cols = {k: np.full(n, math.nan) for k in (
        't', 'force', 'tau', 'q', 'q_cmd', 'kv', 'est', 'flag', 'fd', 'ref', 'phase', 'k_est',
        'col', 'res', 'exp', 'react')}
    q_cmd = float(bc['q0'])
    last_flag = None
    status = None
    steps = 0
    for i in range(n):
        plant.step(period, q_cmd)
        steps += 1
        ns = int(round(plant.t * 1e9))
        sec, nsec = divmod(ns, 1_000_000_000)
        t = sec + nsec * 1e-9
        m, g = plant.measure(), plant.truth()
        cols['t'][i], cols['force'][i], cols['tau'][i] = t, g.contact_force, g.tau_ext
        cols['q'][i], cols['q_cmd'][i], cols['kv'][i] = g.q, q_cmd, g.kv
        clock[0] = t
        fd, ref = sc.desired_force(t), sc.reference(t)
        a = np.array(((m.position,), (m.velocity,), (m.effort,)), dtype=float)
        cyc.joint_state(ns, t, a[0], a[1], a[2])   # issue 24: effort, for holds
        cyc.desired_force(np.array([fd], dtype=float))
        cyc.reference(np.array([ref], dtype=float))
        cols['fd'][i], cols['ref'][i] = fd, ref
        res = obs.step(t, a[0], a[1], a[2])
        if res.status in ('rejected', 'held'):
            continue      # no estimate: no cycle, the servo keeps the last command
        cols['est'][i] = res.r[0]
        e_ctrl, _ = col.expected_at(t)      # the controller's, as a bag records it
        c = col.update(t, res.r)
        cols['col'][i], cols['res'][i], cols['exp'][i] = c.active[0], c.residual[0], e_ctrl[0]
        out.clear()
        cyc.estimate(ns, res.r.copy())
        flag = bool(res.contact.any())
        if flag != last_flag:
            last_flag = flag
            cyc.contact(flag)
        cols['flag'][i] = float(last_flag)
        cyc.collision(ns, c.active, c.residual)   # after contact: the node's FIFO order
        if out:
            q, status = out[-1]
            q_cmd = min(max(float(q[0]), bc['q_min']), bc['q_max'])
            cols['phase'][i] = float(status.phase[0])
            cols['k_est'][i] = float(status.k_env[0])
            cols['react'][i] = float(cyc.reactions.state)
            col.expect(t, status.expected)   # used at the next estimate (one cycle late)
    s = Series(t=cols['t'], force=cols['force'], tau_true=cols['tau'], est=cols['est'],
               flag=np.nan_to_num(cols['flag']) > 0.5, fd=cols['fd'], q=cols['q'],
               q_cmd=cols['q_cmd'], q_ref=cols['ref'], kv=cols['kv'], k_est=cols['k_est'],
               phase=cols['phase'], force_source='truth',
               collision=np.nan_to_num(cols['col']) > 0.5, residual=cols['res'],
               expected=cols['exp'], reaction=cols['react'])
    gave = bool(np.any(cols['phase'] == 4.0))
    return OfflineRun(s, steps, cyc.holds, gave, int(core.osc_events.sum()))
