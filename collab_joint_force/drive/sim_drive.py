"""``drive_sim``: a simulated CiA 402 joint drive, a CANopen slave on a CAN bus (no ROS graph).

A python-canopen ``LocalNode`` on the shipped EDS (``drive/eds/cia402_joint.eds``) wraps the
flexible-joint plant (:mod:`collab_joint_force.core.sim.plant`). The plant's own servo is the
drive's
dual-loop position controller; cyclic synchronous position (mode 8) is the only mode accepted.

On each SYNC, when NMT operational: the controlword of the last RPDO goes through the drive's
state machine (:func:`collab_joint_force.drive.cia402.drive_transition`), the TPDOs (whatever the
master mapped) are sent with the values at this SYNC, then the plant advances one interpolation
period (0x60C2) toward the target position of the RPDO. Outside Operation enabled a brake holds
the position where the joint was. A target farther than ``following_window`` from the actual
position raises a following error (0x8611): enabling with a jump is a fault, as on a real drive.
Heartbeat (0x1017) and EMCY are python-canopen's (``NmtSlave``, ``EmcyProducer``).

Fault injection (:class:`SimFaults`, options of ``drive_sim``): raise a fault with an error code
at a simulated time, stop the heartbeat, drop a share of TPDOs, delay TPDOs, refuse mode 8,
omit objects from the dictionary.
"""

from __future__ import annotations

import argparse
from collections import deque
from dataclasses import dataclass, field
import math
import os
import queue
import random
import sys
import threading
import time
from typing import Any, Deque, Dict, List, Optional, Sequence, Tuple

from collab_joint_force.drive import cia402
from collab_joint_force.drive.cia402 import Scaling
from collab_joint_force.core.sim.plant import FlexibleJointPlant, PlantConfig

NOTIFIER_CYCLE = 0.1   # s, python-canopen's receive poll: bounds how long closing the bus takes
EDS = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'eds', 'cia402_joint.eds')


@dataclass
class SimFaults:
    """What goes wrong, and when (simulated time from the first operational SYNC)."""

    fault_code: int = 0x2310           # error code raised at fault_at (EMCY and 0x603F)
    fault_at: float = math.inf         # s
    heartbeat_stop_at: float = math.inf  # s
    tpdo_drop: float = 0.0             # share of SYNCs whose TPDOs are not sent
    tpdo_delay: float = 0.0            # s, TPDOs sent this long after the SYNC
    refuse_mode: bool = False          # 0x6060 = 8 is aborted
    omit: Tuple[int, ...] = field(default_factory=tuple)  # object indices left out
    seed: int = 0


class DriveSim:
    """One simulated drive on ``network`` (a connected ``canopen.Network``)."""

    def __init__(self, network: Any, node_id: int, plant: Optional[FlexibleJointPlant] = None,
                 scaling: Scaling = Scaling(), faults: Optional[SimFaults] = None,
                 eds: str = EDS, following_window: float = 0.05,
                 record_truth: bool = False) -> None:
        import canopen
        self.node_id = node_id
        self.plant = plant if plant is not None else FlexibleJointPlant(PlantConfig())
        self.scaling = scaling
        self.faults = faults or SimFaults()
        self.following_window = following_window
        od = canopen.import_od(eds, node_id)
        for index in self.faults.omit:
            if index in od:
                del od[index]
        self.node = canopen.LocalNode(node_id, od)
        self.network = network
        network.add_node(self.node)
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)
        self.state = cia402.SWITCH_ON_DISABLED
        self.mode = 0
        self.error_code = 0
        self.controlword = 0
        self.hold = self.plant.measure().position
        self.target: Optional[float] = None
        self.syncs = 0
        self.dropped = 0
        self.max_target_jump = 0.0       # largest |target - actual| seen while enabled
        self.targets: Deque[float] = deque(maxlen=20000)   # targets applied, rad
        #: per SYNC when ``record_truth``: (plant time, contact force [Nm], q, tau_ext)
        self.truth: Optional[List[Tuple[float, float, float, float]]] = \
            [] if record_truth else None
        self.log: List[str] = []         # state changes and faults, for tests and humans
        self.echo = False                # also print each entry, with its CLOCK_MONOTONIC time
        self._rng = random.Random(self.faults.seed)
        self._lock = threading.Lock()
        self._operational = False
        self._nmt_state = ''
        self._period = 0.002
        self._delayed: Any = queue.Queue()
        if self.faults.tpdo_delay > 0.0:
            threading.Thread(target=self._send_delayed, name='tpdo-delay', daemon=True).start()
        network.subscribe(0x80, self._on_sync)
        network.subscribe(0, self._on_nmt)
        # boot-up: INITIALISING -> PRE-OPERATIONAL sends the boot-up message, starts heartbeat
        self.node.nmt.state = 'INITIALISING'
        self.node.nmt.state = 'PRE-OPERATIONAL'

    # ------------------------------------------------------------ object dictionary
    def period(self) -> float:
        """The interpolation period 0x60C2 [s] (value x 10^index), read when going
        operational."""
        return self._period

    def _read_period(self) -> float:
        value = self.node.sdo[0x60C2][1].raw
        index = self.node.sdo[0x60C2][2].raw
        return value * 10.0 ** index if value > 0 else 0.002

    def _values(self) -> Dict[Tuple[int, int], int]:
        m, sc = self.plant.measure(), self.scaling
        sw = cia402.statusword(self.state, follows=self.mode == cia402.MODE_CSP)
        return {(0x6041, 0): sw, (0x6061, 0): self.mode, (0x603F, 0): self.error_code,
                (0x1001, 0): 0x01 if self.error_code else 0,
                (0x6064, 0): sc.motor_counts(m.motor_position),
                (0x606C, 0): sc.velocity_counts(m.velocity),
                (0x6077, 0): sc.torque_permille(m.motor_torque),
                (0x60E4, 1): sc.link_counts(m.position)}

    def _on_read(self, index: int, subindex: int, od: Any) -> Optional[int]:
        return self._values().get((index, subindex))

    def _on_write(self, index: int, subindex: int, od: Any, data: bytes) -> None:
        from canopen.sdo import SdoAbortedError
        if index == 0x6060:
            mode = od.decode_raw(data)
            if mode not in (0, cia402.MODE_CSP) or (mode and self.faults.refuse_mode):
                raise SdoAbortedError(0x06090030)     # value range of parameter exceeded
            self.mode = mode
        elif index == 0x6040:
            with self._lock:
                self._apply_controlword(od.decode_raw(data))

    # ------------------------------------------------------------ NMT, SYNC
    def _note(self, text: str) -> None:
        self.log.append(text)
        if self.echo:
            print(f'{time.monotonic():.6f} {text}', flush=True)

    def _on_nmt(self, can_id: int, data: bytes, timestamp: float) -> None:
        state = self.node.nmt.state
        if state != self._nmt_state:
            self._note(f'NMT {state}')
            self._nmt_state = state
        operational = state == 'OPERATIONAL'
        if operational and not self._operational:
            self.node.rpdo.read()
            self.node.tpdo.read()
            self._period = self._read_period()
        self._operational = operational

    def _on_sync(self, can_id: int, data: bytes, timestamp: float) -> None:
        if not self._operational:
            return
        with self._lock:
            self.syncs += 1
            t = self.syncs * self.period()
            if t >= self.faults.heartbeat_stop_at:
                self.node.nmt.stop_heartbeat()
            if t >= self.faults.fault_at and self.state != cia402.FAULT:
                self.faults.fault_at = math.inf
                self.raise_fault(self.faults.fault_code)
            rx = self._received()
            if rx is not None:
                self._apply_controlword(rx.get((0x6040, 0), self.controlword))
            self._send_tpdos()
            self._step(rx)

    def _received(self) -> Optional[Dict[Tuple[int, int], int]]:
        values = {}
        for pdo in self.node.rpdo.map.values():
            if pdo.enabled and pdo.is_received:
                for var in pdo.map:
                    values[(var.index, var.subindex)] = var.raw
        return values or None

    def _send_tpdos(self) -> None:
        if self.faults.tpdo_drop and self._rng.random() < self.faults.tpdo_drop:
            self.dropped += 1
            return
        values = self._values()
        frames = []
        for pdo in self.node.tpdo.map.values():
            if not pdo.enabled or not pdo.map:
                continue
            for var in pdo.map:
                var.raw = values.get((var.index, var.subindex), 0)
            frames.append((pdo.cob_id, bytes(pdo.data)))
        if self.faults.tpdo_delay > 0.0:
            self._delayed.put((time.monotonic() + self.faults.tpdo_delay, frames))
        else:
            self._send(frames)

    def _send_delayed(self) -> None:
        """One sender thread for ``tpdo_delay`` (the delay is constant: FIFO is due order)."""
        while True:
            item = self._delayed.get()
            if item is None:
                return
            due, frames = item
            time.sleep(max(0.0, due - time.monotonic()))
            self._send(frames)

    def _send(self, frames: Sequence[Tuple[int, bytes]]) -> None:
        try:
            for cob_id, data in frames:
                self.network.send_message(cob_id, data)
        except RuntimeError:     # a delayed send after the bus was closed: nobody listens
            pass

    def _step(self, rx: Optional[Dict[Tuple[int, int], int]]) -> None:
        actual = self.plant.measure().position
        if self.state == cia402.OPERATION_ENABLED and rx is not None and (0x607A, 0) in rx:
            target = self.scaling.target_angle(rx[(0x607A, 0)])
            jump = abs(target - actual)
            self.max_target_jump = max(self.max_target_jump, jump)
            if jump > self.following_window:
                self.raise_fault(0x8611)
            else:
                self.hold = target
                self.targets.append(target)
        self.plant.step(self.period(), self.hold)
        if self.truth is not None:
            g = self.plant.truth()
            self.truth.append((g.t, g.contact_force, g.q, g.tau_ext))

    def save_truth(self, path: str) -> None:
        """Write the recorded ground truth as .npz (t, contact_force, q, tau_ext)."""
        import numpy as np
        a = np.asarray(self.truth or [], dtype=float).reshape(-1, 4)
        np.savez(path, t=a[:, 0], contact_force=a[:, 1], q=a[:, 2], tau_ext=a[:, 3])

    # ------------------------------------------------------------ state machine
    def _apply_controlword(self, cw: int) -> None:
        new = cia402.drive_transition(self.state, cw, self.controlword)
        self.controlword = cw
        if new == self.state:
            return
        if self.state == cia402.FAULT:          # transition 15: fault reset
            self.error_code = 0
            self.node.emcy.reset()
        if new != cia402.OPERATION_ENABLED:
            self.hold = self.plant.measure().position    # brake where the joint is
        self._note(f'{self.state} -> {new} (controlword 0x{cw:04X})')
        self.state = new

    def raise_fault(self, code: int, emcy: bool = True) -> None:
        """Enter Fault with ``code`` (0x603F), send the EMCY (unless not ``emcy``), brake."""
        self.error_code = code
        self.hold = self.plant.measure().position
        self._note(f'{self.state} -> {cia402.FAULT} ({cia402.describe_error(code)})')
        self.state = cia402.FAULT
        if emcy:
            self.node.emcy.send(code, 0x01)

    def inject_fault(self, code: int, emcy: bool = True) -> None:
        """Raise a fault from another thread (tests)."""
        with self._lock:
            self.raise_fault(code, emcy)

    def stop_heartbeat(self) -> None:
        self.node.nmt.stop_heartbeat()

    def close(self) -> None:
        self._delayed.put(None)
        self.node.nmt.stop_heartbeat()
        self.network.unsubscribe(0x80, self._on_sync)
        self.network.unsubscribe(0, self._on_nmt)


# ---------------------------------------------------------------- command line
def _int(text: str) -> int:
    return int(text, 0)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='drive_sim', description='Simulated CiA 402 joint drive '
                                '(CANopen slave) on a CAN bus; Ctrl-C stops it.')
    p.add_argument('--interface', default='udp_multicast', help='python-can interface')
    p.add_argument('--channel', default='239.74.163.2', help='python-can channel')
    p.add_argument('--bitrate', type=int, default=1000000)
    p.add_argument('--node-id', type=int, default=1, help='CANopen node id 1-127')
    p.add_argument('--eds', default=EDS, help='object dictionary (default: the shipped EDS)')
    p.add_argument('--q0', type=float, default=0.0, help='initial link angle [rad]')
    p.add_argument('--surface-position', type=float, default=0.3, help='[rad]')
    p.add_argument('--surface-stiffness', type=float, default=0.0,
                   help='N/m at the link end, 0 = no surface')
    p.add_argument('--fault-code', type=_int, default=0x2310)
    p.add_argument('--fault-at', type=float, default=math.inf, help='s of simulated time')
    p.add_argument('--heartbeat-stop-at', type=float, default=math.inf)
    p.add_argument('--tpdo-drop', type=float, default=0.0, help='share of cycles')
    p.add_argument('--tpdo-delay', type=float, default=0.0, help='s')
    p.add_argument('--refuse-mode', action='store_true')
    p.add_argument('--omit', type=_int, nargs='*', default=[], help='object indices')
    p.add_argument('--truth-out', default='', help='write the ground truth per SYNC (t, '
                   'contact_force, q, tau_ext) to this .npz on exit')
    return p


def make_plant(q0: float, surface_position: float, stiffness: float) -> FlexibleJointPlant:
    """The default plant (paper Table 1), optionally with a still surface."""
    from collab_joint_force.core.sim.environment import Surface
    cfg = PlantConfig()
    surface = (Surface(position=surface_position, stiffness=stiffness,
                       length=cfg.link_length) if stiffness > 0.0 else None)
    plant = FlexibleJointPlant(cfg, surface)
    plant.reset(q0)
    return plant


def main(argv: Optional[List[str]] = None) -> int:
    """``ros2 run collab_joint_force drive_sim [options]``."""
    import signal

    import canopen
    args = _parser().parse_args(argv)
    if not 1 <= args.node_id <= 127:
        print(f'drive_sim: node id {args.node_id} outside 1-127', file=sys.stderr)
        return 2
    network = canopen.Network()
    network.NOTIFIER_CYCLE = NOTIFIER_CYCLE
    try:
        network.connect(interface=args.interface, channel=args.channel, bitrate=args.bitrate)
    except Exception as exc:   # python-can raises many types for a bad interface or channel
        print(f'drive_sim: cannot open {args.interface} {args.channel}: {exc}'.splitlines()[0],
              file=sys.stderr)
        return 2
    faults = SimFaults(args.fault_code, args.fault_at, args.heartbeat_stop_at, args.tpdo_drop,
                       args.tpdo_delay, args.refuse_mode, tuple(args.omit))
    try:
        sim = DriveSim(network, args.node_id,
                       make_plant(args.q0, args.surface_position, args.surface_stiffness),
                       faults=faults, eds=args.eds, record_truth=bool(args.truth_out))
    except Exception as exc:
        print(f'drive_sim: node {args.node_id}: {exc}'.splitlines()[0], file=sys.stderr)
        network.disconnect()
        return 2
    sim.echo = True
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f'drive_sim: node {args.node_id} on {args.interface} {args.channel}', flush=True)
    stop.wait()
    for sig in (signal.SIGINT, signal.SIGTERM):   # a later one must not kill the exit either
        signal.signal(sig, signal.SIG_IGN)
    sim.close()
    network.disconnect()
    if args.truth_out:
        sim.save_truth(args.truth_out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
