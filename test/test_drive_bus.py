"""The CANopen master against the simulated CiA 402 drive, for real over python-can's virtual bus.

No ROS here: bring-up, the state machine, no-jump enable, envelope, command timeout, faults and
recover, heartbeat loss, shutdown sequence and every bad input of the bring-up.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Iterator, List
import uuid

import pytest

from collab_joint_force.drive import cia402
from collab_joint_force.drive.cia402 import Envelope
from collab_joint_force.drive.master import DriveError, DriveMaster, MasterConfig
from collab_joint_force.drive.sim_drive import DriveSim, EDS, make_plant, SimFaults

NODE = 5


class Rig:
    """A virtual bus with simulated drives and a master (started by :meth:`up`)."""

    def __init__(self) -> None:
        import canopen
        self.channel = f'h14-{uuid.uuid4().hex[:8]}'
        self.net = canopen.Network()
        self.net.NOTIFIER_CYCLE = 0.1
        self.net.connect(interface='virtual', channel=self.channel)
        self.sims: List[DriveSim] = []
        self.master: Any = None
        self.states: List[Any] = []

    def sim(self, node_id: int = NODE, q0: float = 0.2, **faults: Any) -> DriveSim:
        sim = DriveSim(self.net, node_id, make_plant(q0, 0.3, 0.0), faults=SimFaults(**faults))
        self.sims.append(sim)
        return sim

    def config(self, **kw: Any) -> MasterConfig:
        base = MasterConfig(interface='virtual', channel=self.channel, node_ids=(NODE,),
                            eds=EDS, sdo_timeout=1.0)   # the 2-core machine is shared
        return dataclasses.replace(base, **kw)

    def up(self, start: bool = True, **kw: Any) -> DriveMaster:
        self.master = DriveMaster(self.config(**kw),
                                  lambda stamp, samples: self.states.append(samples))
        self.master.open()
        self.master.bring_up()
        if start:
            self.master.start()
        return self.master

    def close(self) -> None:
        if self.master is not None:
            self.master.close()
        for sim in self.sims:
            sim.close()
        self.net.disconnect()


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    try:
        yield r
    finally:
        r.close()


def _transitions(sim: DriveSim) -> List[str]:
    return [e for e in sim.log if '->' in e]


def _enabled(rig: Rig) -> bool:
    return rig.master.wait(rig.master.all_enabled, 2.0)


def test_bring_up_configures_the_drive(rig: Rig) -> None:
    sim = rig.sim()
    master = rig.up(start=False)
    od = sim.node
    assert master.wait(lambda: sim.node.nmt.state == 'OPERATIONAL', 1.0)
    assert sim.mode == cia402.MODE_CSP
    assert (od.sdo[0x60C2][1].raw, od.sdo[0x60C2][2].raw) == (2, -3)
    assert od.sdo[0x1017].raw == 50
    mapped = [(v.index, v.subindex) for v in od.tpdo[1].map]
    assert mapped == [(0x6041, 0), (0x6064, 0), (0x6077, 0)]
    assert [(v.index, v.subindex) for v in od.tpdo[2].map] == [(0x606C, 0), (0x60E4, 1)]
    assert [(v.index, v.subindex) for v in od.rpdo[1].map] == [(0x6040, 0), (0x607A, 0)]
    assert not od.rpdo[2].enabled           # the EDS offers two of each; one RPDO used
    assert od.tpdo[1].trans_type == 1 and od.rpdo[1].trans_type == 1
    assert sim.state == cia402.SWITCH_ON_DISABLED      # nothing enabled before the cycle runs


def test_state_machine_to_operation_enabled_without_a_jump(rig: Rig) -> None:
    sim = rig.sim(q0=0.2)
    master = rig.up()
    master.set_command([0.6])                 # far away, sent before the drive is enabled
    assert _enabled(rig), sim.log
    assert _transitions(sim)[:3] == [
        'SWITCH ON DISABLED -> READY TO SWITCH ON (controlword 0x0006)',
        'READY TO SWITCH ON -> SWITCHED ON (controlword 0x0007)',
        'SWITCHED ON -> OPERATION ENABLED (controlword 0x000F)']
    assert master.wait(lambda: len(sim.targets) > 5, 1.0)
    first = sim.targets[0]
    assert abs(first - 0.2) < 1e-4, f'first target {first} rad, joint at 0.2 rad'
    steps = [abs(b - a) for a, b in zip(list(sim.targets), list(sim.targets)[1:])]
    assert max(steps) <= 0.002 + 1e-6            # max_step per cycle
    assert sim.error_code == 0                    # no following error on the way


def test_envelope_holds_the_range(rig: Rig) -> None:
    sim = rig.sim(q0=0.2)
    master = rig.up(envelope=Envelope(-1.0, 0.25, 0.01))
    assert _enabled(rig)
    master.set_command([0.9])
    assert master.wait(lambda: sim.targets and sim.targets[-1] >= 0.25 - 1e-6, 2.0)
    master.set_command([0.9])
    master.wait(lambda: False, 0.05)
    assert max(sim.targets) <= 0.25 + 1e-6
    assert master.joints[0].axis.limited > 0
    state = rig.states[-1][0][1]
    assert abs(state.position - 0.25) < 0.01


def test_command_timeout_holds_and_says_so(rig: Rig) -> None:
    sim = rig.sim(q0=0.2)
    master = rig.up(command_timeout=0.05)
    assert _enabled(rig)
    master.set_command([0.21])
    assert master.wait(lambda: sim.targets and abs(sim.targets[-1] - 0.21) < 1e-6, 1.0)
    assert master.wait(lambda: master.joints[0].axis.stale, 1.0)
    n = len(sim.targets)
    master.wait(lambda: len(sim.targets) > n + 20, 1.0)
    assert all(abs(t - 0.21) < 1e-6 for t in list(sim.targets)[n:])


def test_emcy_fault_holds_and_recover_re_enables_without_jump(rig: Rig) -> None:
    sim = rig.sim(q0=0.2)
    master = rig.up()
    assert _enabled(rig)
    sim.inject_fault(0x2310)
    joint = master.joints[0]
    assert master.wait(lambda: joint.axis.state == cia402.FAULT and joint.error, 1.0)
    assert joint.error == '0x2310 continuous over-current'
    master.set_command([0.5])                     # ignored while faulted
    master.wait(lambda: False, 0.05)
    assert joint.axis.state == cia402.FAULT and abs(sim.plant.measure().position - 0.2) < 1e-3
    n = len(sim.targets)
    actual = sim.plant.measure().position
    assert master.recover() == []
    assert _enabled(rig), sim.log
    assert 'FAULT -> SWITCH ON DISABLED (controlword 0x0080)' in sim.log
    master.wait(lambda: len(sim.targets) > n + 3, 1.0)
    assert abs(sim.targets[n] - actual) < 1e-4    # first target after recover: the actual one
    assert abs(sim.targets[n + 1] - actual) <= 0.002 + 1e-6   # then one step at a time


def test_fault_bit_without_emcy_reads_0x603f(rig: Rig) -> None:
    sim = rig.sim()
    master = rig.up()
    assert _enabled(rig)
    sim.inject_fault(0x4310, emcy=False)
    joint = master.joints[0]
    assert master.wait(lambda: bool(joint.error), 1.0)
    assert joint.error == '0x4310 excess temperature of the drive' and joint.emcy_count == 0


def test_heartbeat_loss_stops_the_joint_and_recover_needs_it_back(rig: Rig) -> None:
    sim = rig.sim()
    master = rig.up(heartbeat_timeout=0.15)
    assert _enabled(rig)
    sim.stop_heartbeat()
    joint = master.joints[0]
    assert master.wait(lambda: joint.lost, 1.0)
    n = len(rig.states)
    master.wait(lambda: False, 0.05)
    assert len(rig.states) == n                   # no more samples of the lost joint
    assert master.recover() == [f'node {NODE}: no heartbeat']
    sim.node.nmt.start_heartbeat(50)
    assert master.wait(lambda: time.monotonic() - joint.heartbeat < 0.1, 1.0)
    assert master.recover() == []
    assert master.wait(lambda: len(rig.states) > n + 5, 1.0)


def test_tpdo_drops_count_as_missed_cycles(rig: Rig) -> None:
    sim = rig.sim(tpdo_drop=0.2)
    master = rig.up()
    assert master.wait(lambda: master.syncs > 200, 3.0)
    assert sim.dropped > 10 and master.joints[0].missed >= sim.dropped - 2


def test_shutdown_sequence_within_100_ms(rig: Rig) -> None:
    sim = rig.sim()
    master = rig.up()
    assert _enabled(rig)
    t0 = time.monotonic()
    master.shutdown()
    elapsed = time.monotonic() - t0
    names = [e for _, e in master.events]
    assert names[-3:] == ['quick stop', 'disable voltage', 'NMT pre-operational']
    assert elapsed < 0.1, f'shutdown took {elapsed * 1e3:.0f} ms'
    assert _transitions(sim)[-2:] == [
        'OPERATION ENABLED -> QUICK STOP ACTIVE (controlword 0x0002)',
        'QUICK STOP ACTIVE -> SWITCH ON DISABLED (controlword 0x0000)']
    assert master.wait(lambda: sim.node.nmt.state == 'PRE-OPERATIONAL', 1.0)


@pytest.mark.parametrize('kw, sim_faults, expected', [
    ({'interface': ''}, {}, 'interface and channel must be set'),
    ({'channel': ''}, {}, 'interface and channel must be set'),
    ({'interface': 'no_such_interface'}, {}, "cannot open CAN interface 'no_such_interface'"),
    ({'node_ids': (9,)}, {}, 'node 9: object 0x1000:0 (device type): no answer'),
    ({}, {'omit': (0x60E4,)}, f'node {NODE}: object 0x60E4:1 (additional position actual'),
    ({}, {'refuse_mode': True}, 'refuses mode 8'),
    ({'eds': __file__}, {}, 'does not parse'),
])
def test_bad_inputs_fail_with_one_line_and_nothing_moves(
        rig: Rig, kw: dict, sim_faults: dict, expected: str) -> None:
    sim = rig.sim(**sim_faults)
    with pytest.raises(DriveError) as info:
        rig.up(**kw)
    message = str(info.value)
    assert expected in message and '\n' not in message, message
    assert sim.state == cia402.SWITCH_ON_DISABLED and not sim.targets


def test_two_joints_one_lost_the_other_goes_on(rig: Rig) -> None:
    rig.sim(NODE, q0=0.2)
    other = rig.sim(NODE + 1, q0=-0.3)
    master = rig.up(node_ids=(NODE, NODE + 1), heartbeat_timeout=0.15)
    assert _enabled(rig)
    assert master.wait(lambda: rig.states and len(rig.states[-1]) == 2, 1.0)
    positions = [s.position for _, s in rig.states[-1]]
    assert abs(positions[0] - 0.2) < 1e-3 and abs(positions[1] + 0.3) < 1e-3
    other.stop_heartbeat()
    assert master.wait(lambda: master.joints[1].lost, 1.0)
    n = len(rig.states)
    assert master.wait(lambda: len(rig.states) > n + 10, 1.0)
    assert all([i for i, _ in samples] == [0] for samples in rig.states[n + 1:])


def test_effort_sources(rig: Rig) -> None:
    sim = rig.sim(q0=0.0)
    master = rig.up()
    assert master.wait(lambda: bool(rig.states), 1.0)
    sample = rig.states[-1][0][1]
    gravity = 1.5 * 9.81 * 0.25                  # m g L at q = 0, the default plant
    assert abs(master.effort(sample) - gravity) < 0.1                  # dual encoder
    master.cfg.effort_source = 'torque_actual'
    assert abs(master.effort(sample) - gravity) < 0.1                  # 0x6077, 0.04 Nm steps
    assert abs(sim.plant.truth().tau_j - gravity) < 0.05


def test_delayed_tpdos_show_in_the_sync_to_tpdo_time(rig: Rig) -> None:
    sim = rig.sim(tpdo_delay=0.0008)              # the drive answers 0.8 ms after the SYNC
    master = rig.up()
    assert master.wait(lambda: master.syncs > 150, 3.0)
    stats = master.stats()
    # measured from the latest SYNC: a frame the loaded machine delays past the next SYNC
    # reads short, so the bound sits well below 800 us and above the undelayed ~100-200 us
    assert stats['tpdo_after_sync_p50_us'] > 400.0, stats
    assert len(rig.states) > 100 and sim.error_code == 0
