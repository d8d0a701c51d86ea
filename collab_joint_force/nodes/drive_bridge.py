"""``drive_bridge``: CiA 402 joint drives over CANopen behind the same topics as ``sim_bridge``.

Publishes ``joint_states`` (sensor_msgs/JointState, stamped at the SYNC: position = link encoder
0x60E4 [rad], velocity 0x606C [rad/s], effort = joint torque [Nm] from ``effort_source``:
``dual_encoder`` K_t (motor angle / N - link angle), or ``torque_actual`` 0x6077 scaled) and
``/diagnostics``, and ``torque_resolution`` (std_msgs/Float64MultiArray, the effort's step per
joint [Nm], :meth:`~collab_joint_force.drive.master.DriveMaster.torque_resolution`; reliable,
transient_local: a consumer started later gets it at once); subscribes ``position_command``
(std_msgs/Float64MultiArray, one entry per joint). Services (std_srvs/Trigger, as
ros2_canopen's): ``~/recover`` (fault reset, re-enable from the actual position), ``~/enable``,
``~/disable``.

The bus work is :class:`collab_joint_force.drive.master.DriveMaster` (python-canopen), the
per-joint rules :class:`collab_joint_force.drive.cia402.Axis`, the parameters
:mod:`collab_joint_force.schemas.drive_bridge`; this node declares them, converts messages and
publishes. A joint whose heartbeat is lost is left out of
``joint_states`` (the controller's watchdog then holds) and its diagnostics go ERROR until
``~/recover``. On SIGINT/SIGTERM ``close()`` runs the shutdown sequence: quick stop, disable
voltage, NMT pre-operational. A bring-up failure prints one line naming the node id and the
object and exits with code 2; nothing has been enabled then.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from collab_joint_force import qos
from collab_joint_force.conversions import MessageError, float_array, sec_to_stamp
from collab_joint_force.drive.cia402 import Sample
from collab_joint_force.drive.bringup import DriveError
from collab_joint_force.drive.master import DriveMaster
from collab_joint_force.nodes.runtime import diagnostic_array, run, Throttle
from collab_joint_force.params import NodeParameters
from collab_joint_force.schemas.drive_bridge import master_config, SCHEMA, validate

SWITCH_INTERVAL = 2e-4   # s, sys.setswitchinterval of the drive_bridge process
SIGNAL_POLL = 0.02       # s, longest the executor waits before a signal is handled


class DriveBridge(Node):
    """The bridge; raises :class:`DriveError` when bring-up fails (nothing enabled)."""

    def __init__(self, node_name: str = 'drive_bridge', **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self.params = NodeParameters(self, SCHEMA, validate)
        cfg = self.params.values
        self.names = list(cfg['joint_names'])
        self.published = 0
        self.latency: List[float] = []        # s from SYNC to the command's arrival
        self._bad = Throttle(1.0)
        self._last_reason = ''
        self.js_pub = self.create_publisher(JointState, 'joint_states', qos.CONTROL_PUB)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
        self.master = DriveMaster(master_config(cfg), self._on_state)
        # the effort's step, latched for the observer's collision_threshold check
        self.resolution_pub = self.create_publisher(Float64MultiArray, 'torque_resolution',
                                                    qos.LATCHED)
        self.resolution_pub.publish(Float64MultiArray(data=self.master.torque_resolution()))
        self.master.on_event = self._on_event
        self._stale = False
        try:
            self.master.open()
            self.master.bring_up()
        except DriveError:
            self.master.close()
            self.destroy_node()
            raise
        self.cmd_sub = self.create_subscription(Float64MultiArray, 'position_command',
                                                self._on_command, qos.CONTROL_SUB)
        self.create_service(Trigger, '~/recover', self._srv(self._recover))
        self.create_service(Trigger, '~/enable', self._srv(self._enable))
        self.create_service(Trigger, '~/disable', self._srv(self._disable))
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        # spin_once returns after each callback: Ctrl-C is seen within SIGNAL_POLL, so the
        # shutdown sequence ends well within 100 ms even with no other traffic
        self.create_timer(SIGNAL_POLL, lambda: None, clock=steady)
        self.master.start()

    # ---------------------------------------------------------------- bus -> ROS
    def _on_state(self, stamp: float, samples: List[Tuple[int, Sample]]) -> None:
        js = JointState()
        sec_to_stamp(stamp, js.header.stamp)
        js.name = [self.names[i] for i, _ in samples]
        js.position = [s.position for _, s in samples]
        js.velocity = [s.velocity for _, s in samples]
        js.effort = [self.master.effort(s) for _, s in samples]
        self.js_pub.publish(js)
        self.published += 1

    def _on_event(self, what: str) -> None:
        # one call site per severity: rclpy refuses a call site that changes severity
        if any(w in what for w in ('EMCY', 'fault', '0x603F', 'lost')):
            self.get_logger().error(what)
        else:
            self.get_logger().info(what)

    # ---------------------------------------------------------------- ROS -> bus
    def _on_command(self, msg: Float64MultiArray) -> None:
        self.latency.append(time.monotonic() - self.master.sync_mono)
        if len(self.latency) > 100000:
            del self.latency[:50000]
        try:
            q = float_array(msg, len(self.names), 'position_command')
        except MessageError as exc:
            self._last_reason = str(exc)
            if self._bad.hit(time.monotonic()):
                self.get_logger().warning(str(exc))
            return
        self.master.set_command([float(v) for v in q])

    @staticmethod
    def _srv(fn: Any) -> Any:
        def handler(request: Any, response: Any) -> Any:
            response.success, response.message = fn()
            return response
        return handler

    def _recover(self) -> Tuple[bool, str]:
        problems = self.master.recover()
        return (not problems, '; '.join(problems) or 'fault reset, enabling from the actual '
                'position')

    def _enable(self) -> Tuple[bool, str]:
        self.master.enable()
        return True, 'enabling from the actual position'

    def _disable(self) -> Tuple[bool, str]:
        self.master.disable()
        return True, 'quick stop, then disable voltage'

    # ---------------------------------------------------------------- diagnostics
    def joint_status(self, i: int) -> Tuple[int, str]:
        """(level, message) of joint ``i``: 2 ERROR lost/fault, 1 WARN stale/limited/off."""
        j = self.master.joints[i]
        if j.lost:
            return 2, f'node {j.id}: heartbeat lost, joint_states stopped (~/recover)'
        if j.axis.state in ('FAULT', 'FAULT REACTION ACTIVE'):
            return 2, f'node {j.id}: fault {j.error or "(error code unknown)"}, holding'
        if not j.axis.enabled:
            return 1, f'node {j.id}: {j.axis.state.lower()}'
        if j.axis.stale:
            return 1, f'node {j.id}: command stale, holding the position'
        return 0, self._last_reason or 'operation enabled'

    def _publish_diagnostics(self) -> None:
        stamp = self.get_clock().now().to_msg()
        arr = DiagnosticArray()
        arr.header.stamp = stamp
        stale = any(j.axis.stale for j in self.master.joints)
        if stale and not self._stale:
            self.get_logger().warning(f'no position_command for {self.params["command_timeout"]:g}'
                                      ' s: holding the position')
        self._stale = stale
        stats = self.master.stats()
        lat = np.asarray(self.latency[-30000:] or [math.nan]) * 1e6
        timing = {'syncs': stats['syncs'], 'late_cycles': stats['late'],
                  'sync_err_p50_us': f"{stats['sync_err_p50_us']:.0f}",
                  'sync_err_p99_us': f"{stats['sync_err_p99_us']:.0f}",
                  'tpdo_after_sync_p50_us': f"{stats['tpdo_after_sync_p50_us']:.0f}",
                  'tpdo_after_sync_p99_us': f"{stats['tpdo_after_sync_p99_us']:.0f}",
                  'command_after_sync_p50_us': f'{np.percentile(lat, 50):.0f}',
                  'command_after_sync_p99_us': f'{np.percentile(lat, 99):.0f}'}
        for i, j in enumerate(self.master.joints):
            level, message = self.joint_status(i)
            values = {'node_id': j.id, 'state': j.axis.state, 'error': j.error,
                      'emcy': j.emcy_count, 'missed_cycles': j.missed,
                      'limited': j.axis.limited, **timing}
            arr.status += diagnostic_array(stamp, f'{self.get_name()}: {self.names[i]}',
                                           f'canopen/{j.id}', level, message, values).status
        self.diag_pub.publish(arr)

    def close(self) -> None:
        """Quick stop, disable voltage, NMT pre-operational; release the bus."""
        self.master.close()


def main(argv: Optional[List[str]] = None) -> int:
    """``ros2 run collab_joint_force drive_bridge [--ros-args ...]``."""
    def factory(ns: Any) -> DriveBridge:
        try:
            return DriveBridge()
        except DriveError as exc:
            print(f'drive_bridge: {exc}', file=sys.stderr)
            raise SystemExit(2) from None
    # the SYNC thread must get the GIL back within a fraction of a cycle when its sleep ends,
    # not after CPython's default 5 ms switch interval
    sys.setswitchinterval(SWITCH_INTERVAL)
    try:
        return run(factory, 'CiA 402 drives over CANopen (python-canopen).', argv)
    except SystemExit as exc:
        return int(exc.code or 0)


if __name__ == '__main__':
    sys.exit(main())
