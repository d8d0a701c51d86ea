"""Shutdown with a joint marked lost (issue 24): the drive, still on the bus, is stopped too.

python-can's virtual bus and the simulated CiA 402 drive, as ``test_drive_bus.py``: the drive
stops its heartbeat (so the master marks the joint lost) but keeps answering SYNCs; the
master's shutdown must still take it through Quick stop active and Switch on disabled before
NMT pre-operational, as it does for a joint that was never lost.
"""

from __future__ import annotations

import time
from typing import Iterator, List

import pytest

from collab_joint_force.drive.master import DriveMaster, MasterConfig
from collab_joint_force.drive.sim_drive import DriveSim, EDS, make_plant

STOPPED = ['OPERATION ENABLED -> QUICK STOP ACTIVE (controlword 0x0002)',
           'QUICK STOP ACTIVE -> SWITCH ON DISABLED (controlword 0x0000)']


@pytest.fixture
def bus() -> Iterator[tuple]:
    import uuid

    import canopen
    channel = f'h24-{uuid.uuid4().hex[:8]}'
    net = canopen.Network()
    net.NOTIFIER_CYCLE = 0.1
    net.connect(interface='virtual', channel=channel)
    sims: List[DriveSim] = []
    try:
        yield channel, net, sims
    finally:
        for sim in sims:
            sim.close()
        net.disconnect()


def _transitions(sim: DriveSim) -> List[str]:
    return [e for e in sim.log if '->' in e]


@pytest.mark.parametrize('ids, lost', [((5,), (0,)), ((5, 6), (1,)), ((5, 6), (0, 1))])
def test_a_lost_joint_still_gets_its_quick_stop_and_disable(bus: tuple, ids: tuple,
                                                            lost: tuple) -> None:
    channel, net, sims = bus
    for nid in ids:
        sims.append(DriveSim(net, nid, make_plant(0.2, 0.3, 0.0)))
    master = DriveMaster(MasterConfig(interface='virtual', channel=channel, node_ids=ids,
                                      eds=EDS, sdo_timeout=1.0, heartbeat_timeout=0.15))
    master.open()
    try:
        master.bring_up()
        master.start()
        assert master.wait(master.all_enabled, 2.0)
        for i in lost:
            sims[i].stop_heartbeat()
        assert master.wait(lambda: all(master.joints[i].lost for i in lost), 1.0)
        t0 = time.monotonic()
        master.shutdown()
        elapsed = time.monotonic() - t0
    finally:
        master.close()
    for sim in sims:
        assert _transitions(sim)[-2:] == STOPPED, sim.log
        assert sim.node.nmt.state == 'PRE-OPERATIONAL' or 'NMT PRE-OPERATIONAL' in sim.log[-1]
    assert elapsed < 0.1, f'shutdown took {elapsed * 1e3:.0f} ms'


def test_drive_bridge_close_after_a_lost_heartbeat_stops_the_drive(bus: tuple,
                                                                   context: object) -> None:
    """The node's path (Ctrl-C runs ``close()``): heartbeat lost, then close."""
    from conftest import ros_params
    from collab_joint_force.nodes.drive_bridge import DriveBridge
    channel, net, sims = bus
    sims.append(DriveSim(net, 7, make_plant(0.25, 0.3, 0.0)))
    bridge = DriveBridge(context=context, parameter_overrides=ros_params(dict(
        interface='virtual', channel=channel, node_ids=[7], sdo_timeout=1.0,
        heartbeat_timeout=0.15)))
    try:
        master = bridge.master
        assert master.wait(master.all_enabled, 2.0)
        sims[0].stop_heartbeat()
        assert master.wait(lambda: master.joints[0].lost, 1.0)
        assert bridge.joint_status(0)[0] == 2            # diagnostics ERROR: lost
    finally:
        bridge.close()
        bridge.destroy_node()
    assert _transitions(sims[0])[-2:] == STOPPED, sims[0].log
