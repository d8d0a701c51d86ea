"""Dying nodes: the loop as deployed (three processes over DDS), one node SIGKILLed at a time.

The bridge runs on wall time at 500 Hz pressing 2.9 Nm into a 10000 N/m surface. Killing the
observer must make the controller hold within its watchdog and report it, and a restarted
observer must bring the loop back without a command jump; killing the controller leaves the
bridge's servo holding the last command while the bridge reports the stale command; killing the
bridge makes the controller report stale joint states.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from typing import Dict, List

import pytest

from conftest import spin_until

# A bumpless resume starts from rest at the held command with a settled estimate: the force
# error is what tracking leaves (< 0.15 Nm, `tracking`), and the admittance moves at most
# ef / B_s = 0.15 / 45 rad/s (B_s at the learnt 1e4 N/m), 6.7e-5 rad in a missed-cycle period
# (dt_max, 20 ms, a loaded machine). The bound: 3x that, a tenth of the rate limiter's 2e-3 rad
# a 2 ms cycle (v_max dt; step_max is 4e-3), which alone would pass any resume.
RESUME_STEP = 2e-4
SURFACE = ['-p', 'surface_position:=0.02', '-p', 'surface_stiffness:=10000.0']


def _start(name: str, *ros_args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', f'collab_joint_force.nodes.{name}',
                             '--ros-args', *ros_args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ))


class _Watch:
    """Test-side node: drives Fd and records ground truth, controller status, diagnostics."""

    def __init__(self, context: object) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from collab_joint_force import qos
        from collab_joint_force.schemas.sim_bridge import TRUTH_FIELDS
        self.fields = TRUTH_FIELDS
        self.node = Node('fault_watch', context=context)
        self.truth: List[list] = []
        self.stamps: List[float] = []
        self.status: List[object] = []
        self.diag: Dict[str, object] = {}
        # a deep reader queue: DDS keeps receiving while this busy process is blocked (a
        # kill, a spawn), so no sample is lost to the 10-deep queue of qos.STATE
        deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                          reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(JointState, 'sim_bridge/ground_truth', self._on_truth,
                                      deep)
        self.node.create_subscription(JointState, 'impedance_controller/status',
                                      self.status.append, deep)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag,
                                      qos.DIAGNOSTICS)
        self.fd = self.node.create_publisher(Float64MultiArray, 'desired_force', qos.COMMAND)
        self.ref = self.node.create_publisher(Float64MultiArray, 'reference_position',
                                              qos.COMMAND)
        self.node.create_timer(0.05, self._drive)

    def _on_truth(self, msg: object) -> None:
        from collab_joint_force.conversions import stamp_to_sec
        self.truth.append(list(msg.position))
        self.stamps.append(stamp_to_sec(msg.header.stamp))

    def q_cmd_after(self, t: float) -> List[float]:
        """Commands the bridge held in samples stamped after wall time ``t``."""
        i = self.fields.index('q_cmd')
        return [row[i] for row, s in zip(self.truth, self.stamps) if s > t]

    def _drive(self) -> None:
        from std_msgs.msg import Float64MultiArray
        self.fd.publish(Float64MultiArray(data=[2.9]))
        self.ref.publish(Float64MultiArray(data=[0.03]))

    def _on_diag(self, msg: object) -> None:
        for st in msg.status:
            self.diag[st.name.split(':')[0]] = st

    def get(self, name: str) -> float:
        return self.truth[-1][self.fields.index(name)]

    def resumed_at(self) -> float:
        """Stamp [s] of the first cycle not held after the last held one."""
        from collab_joint_force.conversions import stamp_to_sec
        i = self.status[-1].name.index('joint1/stale')
        k = max(k for k, m in enumerate(self.status) if m.position[i] == 1.0)
        return stamp_to_sec(self.status[k + 1].header.stamp)

    def stale(self) -> bool:
        st = self.status[-1]
        return st.position[st.name.index('joint1/stale')] == 1.0


def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=5)


# Until 2026-12-15 about 1 run in 6 failed here: the watch lost samples (10-deep reader queues
# while this process was blocked) or asserted on ground truth not yet received. With deep
# queues and the waits below: 32 of 32 runs passed, 10 of them with the other core loaded.
def test_kill_and_restart_each_node(context: object, executor: object) -> None:
    procs = {'sim_bridge': _start('sim_bridge', *SURFACE),
             'observer': _start('observer'),
             'impedance_controller': _start('impedance_controller', '-p', 'Kv:=2000.0')}
    watch = _Watch(context)
    executor.add_node(watch.node)
    try:
        def tracking() -> bool:
            return bool(watch.truth) and abs(watch.get('contact_force') - 2.9) < 0.15
        assert spin_until(executor, tracking, timeout=30.0), \
            f'no force tracking: {watch.truth[-1] if watch.truth else "no ground truth"}'

        # -- observer dies: the controller holds within its watchdog and says so
        _kill(procs['observer'])
        t_kill = time.time()
        assert spin_until(executor, lambda: bool(watch.status) and watch.stale(), timeout=2.0)
        # by stamps (not by how fast this busy test process reads): the first held cycle
        # follows the last estimated one by the 10 ms watchdog plus a few cycles; the bound
        # leaves room for joint states dropped on a loaded 2-core machine (the in-process
        # test checks the 3-cycle figure exactly)
        from collab_joint_force.conversions import stamp_to_sec
        i = watch.status[-1].name.index('joint1/stale')
        marks = [(stamp_to_sec(m.header.stamp), m.position[i]) for m in watch.status]
        # the first hold after the kill (a late estimate before it may have held one cycle)
        first = next(k for k, (t, v) in enumerate(marks)
                     if v == 1.0 and k > 0 and t >= t_kill - 0.05)
        gap = marks[first][0] - marks[first - 1][0]
        assert gap <= 0.1, f'held {gap * 1e3:.1f} ms after the last estimate'
        assert spin_until(executor, lambda: bool(watch.q_cmd_after(t_kill + 0.6)), timeout=5.0)
        held = set(watch.q_cmd_after(t_kill + 0.2))
        assert len(held) == 1, f'command moved while holding: {sorted(held)[:3]}...'
        assert watch.get('contact_force') < 2.9 + 0.5

        # -- a restarted observer brings it back without a command jump: from the held command
        # on, through the resume (the first cycle not held, resume_settle after the return) and
        # 1 s beyond, the command moves by less than RESUME_STEP a cycle
        procs['observer'] = _start('observer')
        assert spin_until(executor, lambda: not watch.stale(), timeout=20.0)
        t_resume = watch.resumed_at()
        assert spin_until(executor, lambda: len(watch.q_cmd_after(t_resume)) > 500
                          and tracking(), timeout=20.0), \
            f'force {watch.get("contact_force"):.3f} Nm'
        # the held command and every one after the resume
        q_cmd = watch.q_cmd_after(t_resume - 0.0021)
        steps = [abs(b - a) for a, b in zip(q_cmd, q_cmd[1:])]
        assert max(steps) < RESUME_STEP, \
            f'command moved {max(steps):.2e} rad in one cycle after the resume'
        peak = max(row[watch.fields.index('contact_force')]
                   for row, s in zip(watch.truth, watch.stamps) if s > t_resume)
        assert peak < 2.9 + 0.5, f'force peaked at {peak:.3f} Nm on resume'

        # -- controller dies: the servo holds the last command, the bridge reports it stale
        _kill(procs['impedance_controller'])
        t_kill = time.time()

        def bridge_says_stale() -> bool:
            st = watch.diag.get('sim_bridge')
            return st is not None and 'stale' in st.message
        assert spin_until(executor, bridge_says_stale, timeout=5.0)
        # the 1 Hz diagnostics may say so 0.1 s after the kill: wait for samples past 0.6 s
        assert spin_until(executor, lambda: bool(watch.q_cmd_after(t_kill + 0.6)), timeout=5.0)
        assert len(set(watch.q_cmd_after(t_kill + 0.2))) == 1, 'servo command moved'
        assert abs(watch.get('contact_force') - 2.9) < 0.3, 'servo did not hold'

        # -- bridge dies: the (restarted) controller reports stale joint states
        procs['impedance_controller'] = _start('impedance_controller', '-p', 'Kv:=2000.0')
        n1 = len(watch.status)
        assert spin_until(executor, lambda: len(watch.status) > n1 + 100, timeout=20.0)
        _kill(procs['sim_bridge'])

        def controller_says_stale() -> bool:
            st = watch.diag.get('impedance_controller')
            return st is not None and 'joint_states stale' in st.message
        assert spin_until(executor, controller_says_stale, timeout=5.0)
    finally:
        for p in procs.values():
            _kill(p)
        errors = [p.stderr.read() for p in procs.values() if p.stderr]
        for text in errors:
            assert 'Traceback' not in text, text
        executor.remove_node(watch.node)
        watch.node.destroy_node()


if __name__ == '__main__':  # pragma: no cover
    sys.exit(pytest.main([__file__, '-q']))
