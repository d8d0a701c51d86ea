"""CANopen master for CiA 402 joints over python-canopen (NMT, SDO, PDO, SYNC, EMCY, heartbeat).

No ROS here: ``drive_bridge`` wraps it. The per-joint logic (state machine, no-jump enable,
envelope, command timeout) is :class:`collab_joint_force.drive.cia402.Axis`, which knows nothing
of CAN, so an EtherCAT (CoE) master could drive the same objects.

Bring-up (:meth:`DriveMaster.bring_up`) is :mod:`.bringup`: SDO configuration, PDO mapping,
NMT. BaseNode402 of python-canopen is not used for the state machine: its transitions block the
caller for up to 0.8 s, a cycle is 2 ms.

The cycle thread, every ``sync_period``: heartbeat check, per joint ``Axis.output`` -> RPDO1,
then SYNC. The drives answer with their TPDOs; once a joint's TPDOs of this SYNC are in,
:attr:`on_state` is called with the samples (from python-canopen's notifier thread).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import threading
import time
from typing import Any, Callable, Deque, Dict, List, Optional, Sequence, Tuple, Union

from collab_joint_force.drive import cia402
from collab_joint_force.drive.cia402 import Axis, Envelope, Sample, Scaling
from collab_joint_force.drive.bringup import (configure, DriveError, interpolation_period,
                                              map_pdos, TPDOS)

__all__ = ['DriveError', 'DriveMaster', 'EFFORT_SOURCES', 'interpolation_period',
           'MasterConfig']

EFFORT_SOURCES = ('dual_encoder', 'torque_actual')
NOTIFIER_CYCLE = 0.1   # s, python-canopen's receive poll: bounds how long closing the bus takes
STOP_CYCLES = 2        # SYNC cycles each shutdown phase is sent for, at least


@dataclass
class MasterConfig:
    interface: str = 'virtual'
    channel: str = 'can0'
    bitrate: int = 1000000
    node_ids: Sequence[int] = (1,)
    eds: str = ''
    sync_period: float = 0.002
    heartbeat_period: float = 0.05       # s, written to 0x1017 of each drive
    heartbeat_timeout: float = 0.2       # s without a heartbeat: the joint is lost
    sdo_timeout: float = 0.3
    scaling: Union[Scaling, Sequence[Scaling]] = field(default_factory=Scaling)  # or per joint
    envelope: Union[Envelope, Sequence[Envelope]] = field(default_factory=Envelope)
    command_timeout: float = 0.1
    effort_source: str = 'dual_encoder'


def _of(value: Any, i: int) -> Any:
    """``value`` itself, or its entry ``i`` when it is one per joint."""
    return value[i] if isinstance(value, (list, tuple)) else value


class Joint:
    """What the master keeps of one drive."""

    def __init__(self, node: Any, axis: Axis, scaling: Scaling) -> None:
        self.node = node
        self.axis = axis
        self.scaling = scaling
        self.raw: Dict[Tuple[int, int], int] = {}
        self.rx: set = set()         # COB-IDs of the TPDOs received since the last SYNC
        self.fresh = False
        self.heartbeat = time.monotonic()
        self.nmt_state = 0
        self.lost = False
        self.error = ''              # 'code meaning' of the last fault, '' when none
        self.emcy_count = 0
        self.missed = 0              # SYNCs whose TPDOs were not all in before the next one
        self.rx_delay: Deque[float] = deque(maxlen=60000)   # s, SYNC to the last TPDO in

    @property
    def id(self) -> int:
        return self.node.id


class DriveMaster:
    """Drives ``config.node_ids`` over one CAN bus. ``on_state(stamp, samples)`` is called each
    cycle with ``[(joint index, Sample)]`` of the joints that reported and are not lost."""

    def __init__(self, config: MasterConfig,
                 on_state: Optional[Callable[[float, List[Tuple[int, Sample]]], None]] = None
                 ) -> None:
        self.cfg = config
        self.on_state = on_state
        #: called with each event text (bring-up steps, faults, heartbeat loss, shutdown)
        self.on_event: Optional[Callable[[str], None]] = None
        self.network: Any = None
        self.joints: List[Joint] = []
        self.events: List[Tuple[float, str]] = []      # (monotonic time, what)
        self.sync_times: List[float] = []              # monotonic time of each SYNC sent
        self.sync_stamp = 0.0                          # wall time of the last SYNC
        self.sync_mono = 0.0
        self.syncs = 0
        self.late = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None

    # ------------------------------------------------------------ bring-up
    def open(self) -> None:
        import canopen
        if not self.cfg.interface or not self.cfg.channel:
            raise DriveError('interface and channel must be set (e.g. socketcan / can0)')
        self.network = canopen.Network()
        self.network.NOTIFIER_CYCLE = NOTIFIER_CYCLE
        try:
            self.network.connect(interface=self.cfg.interface, channel=self.cfg.channel,
                                 bitrate=self.cfg.bitrate)
        except Exception as exc:   # python-can: CanError, ValueError, OSError, ImportError
            self.network = None
            raise DriveError(f'cannot open CAN interface {self.cfg.interface!r} channel '
                             f'{self.cfg.channel!r}: {exc}'.splitlines()[0]) from None

    def bring_up(self) -> None:
        """Configure every drive and make it operational (see the module docstring)."""
        import canopen
        try:
            ods = {nid: canopen.import_od(self.cfg.eds, nid) for nid in self.cfg.node_ids}
        except Exception as exc:
            raise DriveError(f'eds {self.cfg.eds!r} does not parse: {exc}'.splitlines()[0]
                             ) from None
        for nid in self.cfg.node_ids:
            node = canopen.RemoteNode(nid, ods[nid])
            self.network.add_node(node)
            node.sdo.RESPONSE_TIMEOUT = self.cfg.sdo_timeout
            i = len(self.joints)
            joint = Joint(node, Axis(_of(self.cfg.envelope, i), self.cfg.command_timeout),
                          _of(self.cfg.scaling, i))
            configure(node, self.cfg)
            map_pdos(node)
            for pdo in list(node.tpdo.map.values())[:len(TPDOS)]:
                pdo.add_callback(lambda m, j=joint: self._on_tpdo(j, m))
            node.nmt.add_heartbeat_callback(lambda state, j=joint: self._on_heartbeat(j, state))
            node.emcy.add_callback(lambda err, j=joint: self._on_emcy(j, err))
            self._event(f'node {nid} configured')
            self.joints.append(joint)
        for joint in self.joints:
            joint.heartbeat = time.monotonic()
            joint.node.nmt.state = 'OPERATIONAL'
        self._event('NMT operational')

    # ------------------------------------------------------------ bus callbacks
    def _event(self, what: str) -> None:
        self.events.append((time.monotonic(), what))
        if self.on_event is not None:
            self.on_event(what)

    def _on_heartbeat(self, joint: Joint, state: int) -> None:
        joint.heartbeat = time.monotonic()
        joint.nmt_state = state

    def _on_emcy(self, joint: Joint, err: Any) -> None:
        joint.emcy_count += 1
        if err.code & 0xFF00:
            joint.error = cia402.describe_error(err.code)
            self._event(f'node {joint.id}: EMCY {joint.error}')

    def _read_error_code(self, joint: Joint) -> None:
        try:
            code = joint.node.sdo[0x603F].raw
        except Exception:   # a drive in trouble may not answer: keep what the EMCY said
            return
        if code and not joint.error:
            joint.error = cia402.describe_error(code)
            self._event(f'node {joint.id}: 0x603F {joint.error}')

    def _on_tpdo(self, joint: Joint, pdo: Any) -> None:
        ready: List[Tuple[int, Sample]] = []
        with self._lock:
            for var in pdo.map:
                joint.raw[(var.index, var.subindex)] = var.raw
            if pdo.cob_id in joint.rx:   # a late one of the last cycle, or repeated
                return
            joint.rx.add(pdo.cob_id)
            if len(joint.rx) < len(TPDOS):
                return
            joint.rx_delay.append(time.monotonic() - self.sync_mono)
            was_fault = joint.axis.state == cia402.FAULT
            joint.axis.update(self._sample(joint))
            if joint.axis.state == cia402.FAULT and not was_fault:
                self._event(f'node {joint.id}: fault bit set')
                threading.Thread(target=self._read_error_code, args=(joint,),
                                 daemon=True).start()
            joint.fresh = True
            live = [j for j in self.joints if not j.lost]
            if live and all(j.fresh for j in live):
                ready = [(i, j.axis.sample) for i, j in enumerate(self.joints) if j.fresh
                         and not j.lost]
                for j in live:
                    j.fresh = False
            stamp = self.sync_stamp
        if ready and self.on_state is not None:
            self.on_state(stamp, ready)

    def _sample(self, joint: Joint) -> Sample:
        r, sc = joint.raw, joint.scaling
        q, theta = sc.link_angle(r.get((0x60E4, 1), 0)), sc.motor_angle(r.get((0x6064, 0), 0))
        return Sample(statusword=r.get((0x6041, 0), 0), position=q,
                      velocity=sc.velocity(r.get((0x606C, 0), 0)), motor_angle=theta,
                      torque_actual=sc.torque(r.get((0x6077, 0), 0)),
                      joint_torque=sc.joint_torque(theta, q))

    def torque_resolution(self) -> List[float]:
        """Step of the published effort [Nm] per joint, from ``effort_source``: one count of
        the coarser encoder across the transmission for ``dual_encoder``,
        ``K_t max(2 pi / link_cpr, 2 pi / (motor_cpr N))``; one 0x6077 count (a thousandth of
        the rated torque, link side) for ``torque_actual``, ``rated_torque N / 1000``."""
        import math
        out = []
        for i in range(len(self.cfg.node_ids)):
            sc = _of(self.cfg.scaling, i)
            if self.cfg.effort_source == 'torque_actual':
                out.append(1e-3 * sc.rated_torque * sc.gear_ratio)
            else:
                out.append(sc.transmission_stiffness * max(
                    2.0 * math.pi / sc.link_cpr, 2.0 * math.pi / (sc.motor_cpr * sc.gear_ratio)))
        return out

    def effort(self, sample: Sample) -> float:
        """The published joint torque [Nm] of a sample, from ``effort_source``."""
        if self.cfg.effort_source == 'torque_actual':
            return sample.torque_actual
        return sample.joint_torque

    # ------------------------------------------------------------ the cycle
    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name='cia402-sync', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period = self.cfg.sync_period
        deadline = time.monotonic()
        while not self._stop.is_set():
            self._tick()
            deadline += period
            delay = deadline - time.monotonic()
            if delay > 0.0:
                time.sleep(delay)
            elif delay < -period:        # fell a whole cycle behind: count it, do not burst
                self.late += 1
                deadline = time.monotonic()

    def _tick(self) -> None:
        now = time.monotonic()
        with self._lock:
            for joint in self.joints:
                if self.syncs and len(joint.rx) < len(TPDOS) and not joint.lost:
                    joint.missed += 1
                joint.rx = set()
                if not joint.lost and now - joint.heartbeat > self.cfg.heartbeat_timeout:
                    joint.lost = True
                    joint.axis.frozen = True
                    self._event(f'node {joint.id}: heartbeat lost')
                if joint.axis.sample is None:
                    continue
                cw, target = joint.axis.output(now)
                rpdo = joint.node.rpdo[1]
                rpdo[0].raw = cw
                rpdo[1].raw = joint.scaling.target_counts(target)
                rpdo.transmit()
            self.network.sync.transmit()
            self.sync_mono = time.monotonic()
            self.sync_stamp = time.time()
            self.syncs += 1
            self.sync_times.append(self.sync_mono)
            if len(self.sync_times) > 100000:
                del self.sync_times[:50000]

    # ------------------------------------------------------------ commands
    def set_command(self, positions: Sequence[float], t: Optional[float] = None) -> None:
        t = time.monotonic() if t is None else t
        with self._lock:
            for joint, q in zip(self.joints, positions):
                joint.axis.set_command(float(q), t)

    def enable(self) -> None:
        with self._lock:
            for joint in self.joints:
                joint.axis.enable()

    def disable(self) -> None:
        with self._lock:
            for joint in self.joints:
                joint.axis.disable()

    def recover(self) -> List[str]:
        """Reset faults and re-enable (no jump); a lost joint whose heartbeat is back is taken
        back. Returns what could not be recovered."""
        now, problems = time.monotonic(), []
        with self._lock:
            for joint in self.joints:
                if now - joint.heartbeat > self.cfg.heartbeat_timeout:
                    problems.append(f'node {joint.id}: no heartbeat')
                    continue
                joint.lost = False
                joint.error = ''
                joint.axis.recover()
        self._event('recover')
        return problems

    def wait(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Wait (by cycles) until ``predicate()`` or ``timeout`` [s]."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            time.sleep(self.cfg.sync_period)
        return True

    def all_enabled(self) -> bool:
        return all(j.axis.enabled for j in self.joints)

    # ------------------------------------------------------------ shutdown
    def shutdown(self, timeout: float = 0.04) -> None:
        """Quick stop, then disable voltage, then NMT pre-operational.

        Each phase is sent by the SYNC thread for at least :data:`STOP_CYCLES` cycles and
        until every drive's statusword shows it, at most ``timeout`` [s]. A joint marked lost
        is included: a lost heartbeat does not mean the drive is off the bus, and a drive that
        still answers must not go from Operation enabled straight to pre-operational (issue
        24); one that is really gone only costs the ``timeout``.
        """
        if self.network is None:
            return
        running = self._thread is not None and self._thread.is_alive()
        if running and self.joints:
            self._stop_phase('quick stop', 'quick_stop',
                             lambda j: j.axis.state != cia402.OPERATION_ENABLED, timeout)
            self._stop_phase('disable voltage', 'disable',
                             lambda j: j.axis.state in (cia402.SWITCH_ON_DISABLED, cia402.FAULT),
                             timeout)
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
            self._thread = None
        for joint in self.joints:
            joint.node.nmt.state = 'PRE-OPERATIONAL'
        if self.joints:
            self._event('NMT pre-operational')

    def _stop_phase(self, what: str, phase: str, done: Callable[[Joint], bool],
                    timeout: float) -> bool:
        """One shutdown phase on every joint, lost ones included; True when all show it."""
        self._event(what)
        with self._lock:
            for joint in self.joints:
                joint.axis.stop(phase)
            first = self.syncs
        return self.wait(lambda: self.syncs >= first + STOP_CYCLES
                         and all(done(j) for j in self.joints), timeout)

    def close(self) -> None:
        """Shut down (if not yet) and release the bus."""
        if self.network is None:
            return
        self.shutdown()
        try:
            self.network.disconnect()
        finally:
            self.network = None

    def stats(self) -> Dict[str, Any]:
        """SYNC period error p50/p99 [us] over the recorded SYNCs, missed and late cycles."""
        import numpy as np
        with self._lock:             # the notifier thread appends to rx_delay
            rx = np.asarray([d for j in self.joints for d in j.rx_delay] or [np.nan]) * 1e6
            t = np.asarray(self.sync_times[-60000:])
        err = np.abs(np.diff(t) - self.cfg.sync_period) * 1e6 if len(t) > 2 else np.zeros(1)
        return {'syncs': self.syncs, 'late': self.late,
                'tpdo_after_sync_p50_us': float(np.percentile(rx, 50)),
                'tpdo_after_sync_p99_us': float(np.percentile(rx, 99)),
                'missed': sum(j.missed for j in self.joints),
                'sync_err_p50_us': float(np.percentile(err, 50)),
                'sync_err_p99_us': float(np.percentile(err, 99)),
                'sync_err_max_us': float(err.max())}
