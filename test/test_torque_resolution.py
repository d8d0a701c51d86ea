"""The bridges publish the effort's step on ``torque_resolution`` (latched), for the observer.

A subscriber that joins *after* the bridge (reliable, transient_local, as the observer will)
gets the value at once: the sim bridge's equals its ``torque_resolution`` parameter and follows a
runtime change of the encoder or the effort source; the drive bridge's (on python-can's virtual
bus with the simulated drive) is one count of the coarser encoder across K_t, or one 0x6077
count with ``effort_source: torque_actual``.
"""

from __future__ import annotations

import math
from typing import Any, List
import uuid

import pytest

from conftest import ros_params, spin_until


def _listener(context: Any, executor: Any) -> List[List[float]]:
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    from collab_joint_force import qos
    got: List[List[float]] = []
    node = Node('resolution_probe', context=context)
    node.create_subscription(Float64MultiArray, 'torque_resolution',
                             lambda m: got.append(list(m.data)), qos.LATCHED)
    executor.add_node(node)
    return got


def test_sim_bridge_latches_its_resolution_and_follows_changes(context: Any,
                                                               executor: Any) -> None:
    from rclpy.parameter import Parameter
    from collab_joint_force.nodes.sim_bridge import SimBridge
    bridge = SimBridge(context=context, parameter_overrides=ros_params({'mode': 'lockstep'}))
    got = _listener(context, executor)             # joins after the bridge published
    executor.add_node(bridge)
    stated = bridge.get_parameter('torque_resolution').value
    assert stated > 0.0
    assert spin_until(executor, lambda: bool(got), 5.0), 'no latched torque_resolution'
    assert got[-1] == [pytest.approx(stated)]
    bridge.set_parameters([Parameter('link_encoder_bits', value=19)])
    assert spin_until(executor, lambda: len(got) >= 2, 5.0)
    assert got[-1][0] == pytest.approx(1e4 * 2.0 * math.pi / 2 ** 19, rel=1e-3)  # 0.12 Nm
    bridge.set_parameters([Parameter('effort_source', value='motor_current')])
    assert spin_until(executor, lambda: len(got) >= 3, 5.0)
    assert got[-1] == [0.0]
    bridge.set_parameters([Parameter('surface_stiffness', value=2000.0)])
    spin_until(executor, lambda: len(got) >= 4, 0.3)
    assert len(got) == 3                            # unchanged: not published again


@pytest.mark.parametrize('source', ['dual_encoder', 'torque_actual'])
def test_drive_bridge_latches_its_resolution(context: Any, executor: Any, source: str) -> None:
    import canopen
    from collab_joint_force.drive.sim_drive import DriveSim, make_plant
    from collab_joint_force.nodes.drive_bridge import DriveBridge
    channel = f'h25-{uuid.uuid4().hex[:8]}'
    net = canopen.Network()
    net.NOTIFIER_CYCLE = 0.1
    net.connect(interface='virtual', channel=channel)
    sim = DriveSim(net, 7, make_plant(0.25, 0.3, 0.0))
    bridge = None
    try:
        bridge = DriveBridge(context=context, parameter_overrides=ros_params(dict(
            interface='virtual', channel=channel, node_ids=[7], sdo_timeout=1.0,
            effort_source=source)))
        got = _listener(context, executor)
        executor.add_node(bridge)
        assert spin_until(executor, lambda: bool(got), 5.0), 'no latched torque_resolution'
        p = {k: bridge.get_parameter(k).value[0] for k in (
            'motor_cpr', 'link_cpr', 'gear_ratio', 'rated_torque', 'transmission_stiffness')}
        if source == 'torque_actual':
            expected = 1e-3 * p['rated_torque'] * p['gear_ratio']
        else:
            expected = p['transmission_stiffness'] * 2.0 * math.pi * max(
                1.0 / p['link_cpr'], 1.0 / (p['motor_cpr'] * p['gear_ratio']))
        assert got[-1] == [pytest.approx(expected)], (got, p)
    finally:
        if bridge is not None:
            executor.remove_node(bridge)
            bridge.close()
            bridge.destroy_node()
        sim.close()
        net.disconnect()


def _observer_with_bridge(context: Any, executor: Any, threshold: float) -> Any:
    from collab_joint_force.nodes.observer import ObserverNode
    from collab_joint_force.nodes.sim_bridge import SimBridge
    observer = ObserverNode(context=context, parameter_overrides=ros_params(
        {'collision_threshold': threshold}))
    executor.add_node(observer)
    bridge = SimBridge(context=context, parameter_overrides=ros_params({'mode': 'lockstep'}))
    executor.add_node(bridge)
    stated = bridge.get_parameter('torque_resolution').value
    assert spin_until(executor, lambda: observer.resolution.received > 0, 5.0), \
        "the observer never got the bridge's torque_resolution"
    return observer, stated


def test_observer_refuses_a_threshold_finer_than_the_bridge_states(context: Any,
                                                                   executor: Any) -> None:
    """A plain start (torque_resolution parameter 0): a runtime set below 2 x the bridge's
    resolution is refused with both numbers; the default threshold is left as it is."""
    from rclpy.parameter import Parameter
    observer, stated = _observer_with_bridge(context, executor, 0.2)
    assert observer.resolution.value == pytest.approx(stated) and stated > 0.01
    res = observer.set_parameters([Parameter('collision_threshold', value=0.01)])[0]
    assert not res.successful
    assert 'collision_threshold 0.01 Nm' in res.reason and f'{stated:.4g} Nm' in res.reason, \
        res.reason
    assert "the bridge's" in res.reason, res.reason
    assert observer.get_parameter('collision_threshold').value == 0.2
    ok = observer.set_parameters([Parameter('collision_threshold', value=2.0 * stated)])[0]
    assert ok.successful, ok.reason
    assert observer.resolution.raised == 0


def test_observer_raises_a_too_fine_startup_threshold_when_the_bridge_speaks(
        context: Any, executor: Any) -> None:
    """``-p collision_threshold:=0.01`` at start-up, before any bridge: accepted then (nothing
    is known), raised to 2 x the resolution once the bridge states it, through the
    parameters, so the detector never runs on a threshold quantization alone would cross."""
    observer, stated = _observer_with_bridge(context, executor, 0.01)
    assert spin_until(executor, lambda: observer.resolution.raised == 1, 2.0)
    value = observer.get_parameter('collision_threshold').value
    assert value == pytest.approx(2.0 * stated)
    assert observer.params.values['collision_threshold'] == pytest.approx(2.0 * stated)


def test_use_bridge_resolution_false_leaves_the_bridges_value_out(
        context: Any, executor: Any) -> None:
    from rclpy.parameter import Parameter
    observer, stated = _observer_with_bridge(context, executor, 0.2)
    off = observer.set_parameters([Parameter('use_bridge_resolution', value=False)])[0]
    assert off.successful, off.reason
    res = observer.set_parameters([Parameter('collision_threshold', value=0.01)])[0]
    assert res.successful, res.reason
    back = observer.set_parameters([Parameter('use_bridge_resolution', value=True)])[0]
    assert not back.successful and f'{stated:.4g} Nm' in back.reason, back.reason
