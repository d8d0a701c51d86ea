"""The impedance_controller node on bad joint states and stamps, its log rate and diagnostics.

The observer node has the same checks (test_observer_node.py); here the controller: every bad
joint state is refused with its reason, counted, logged at most once a second however fast it
comes, reported on /diagnostics, and the good input that follows is served with finite
commands that do not jump.
"""

from __future__ import annotations

import math
import time

from conftest import spin_until
from test_impedance_controller_node import _setup


class _Log:
    """Stands in for the node's logger: records what it would have printed."""

    def __init__(self) -> None:
        self.lines: list = []

    def warning(self, msg: str) -> None:
        self.lines.append(msg)

    def error(self, msg: str) -> None:
        self.lines.append(msg)

    def info(self, msg: str) -> None:
        pass


def _js(t: float, names: list, pos: list, vel: list) -> object:
    from sensor_msgs.msg import JointState
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(round(t * 1e9)), 1_000_000_000)
    m.name, m.position, m.velocity, m.effort = names, pos, vel, []
    return m


BAD = {   # what is sent -> a word the reason must contain
    'nan position': ((['joint1'], [math.nan], [0.0]), 'non-finite'),
    'inf velocity': ((['joint1'], [0.1], [math.inf]), 'non-finite'),
    'absurd position': ((['joint1'], [1e9], [0.0]), 'absurd'),
    'absurd velocity': ((['joint1'], [0.1], [2e4]), 'absurd'),
    'two positions': ((['joint1'], [0.1, 0.2], [0.0]), 'entries'),
    'name missing': ((['other'], [0.1], [0.0]), 'missing'),
    'duplicate name': ((['joint1', 'joint1'], [0.1, 0.1], [0.0, 0.0]), 'duplicate'),
}


def test_bad_joint_states_refused_counted_and_reported(context: object,
                                                       executor: object) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from collab_joint_force import qos
    ctl, rig = _setup(context, executor)
    log = _Log()
    ctl.get_logger = lambda: log
    diags: list = []
    rig.node.create_subscription(DiagnosticArray, '/diagnostics', diags.append,
                                 qos.DIAGNOSTICS)
    rig.q = 0.1
    rig.run(executor, 10)
    cycles0 = ctl.cycles
    for what, ((names, pos, vel), word) in BAD.items():
        n0 = ctl._bad.count
        rig.t += 0.002
        rig.js.publish(_js(rig.t, names, pos, vel))
        assert spin_until(executor, lambda: ctl._bad.count > n0, timeout=5.0), what
        assert word in ctl._last_reason, f'{what}: {ctl._last_reason!r}'
        assert ctl._last_reason.startswith('joint_states:'), ctl._last_reason
    assert ctl.cycles == cycles0, 'a refused joint state made a control cycle'
    # the diagnostics say it: WARN (ERROR once the good joint states are missed for long),
    # the count and the last reason
    n_bad = ctl._bad.count

    def reported() -> bool:
        for arr in diags:
            for st in arr.status:
                kv = {v.key: v.value for v in st.values}
                if int(kv.get('rejected', 0)) >= n_bad and st.level >= bytes([1]) \
                        and kv.get('last_rejected', '').startswith('joint_states:'):
                    return True
        return False
    assert spin_until(executor, reported, timeout=3.0), [
        (s.level, s.message, [(v.key, v.value) for v in s.values])
        for a in diags[-2:] for s in a.status]
    # good input that follows is served (after resume_settle, 0.3 s: the joint states were
    # missed long enough for the watchdog), commands finite and where they were
    rig.run(executor, 200)
    assert not rig.stale(executor) and ctl.cycles >= cycles0 + 20, ctl.cycles
    assert all(math.isfinite(v) for c in rig.cmds for v in c)
    assert abs(rig.cmds[-1][0] - 0.1) < 1e-6


def test_a_flood_of_bad_input_logs_once_a_second(context: object, executor: object) -> None:
    ctl, rig = _setup(context, executor)
    log = _Log()
    ctl.get_logger = lambda: log
    rig.run(executor, 5)
    n0, t0 = ctl._bad.count, time.monotonic()
    for _ in range(400):   # one at a time: the subscription keeps the last message only
        n = ctl._bad.count
        rig.t += 0.002
        rig.js.publish(_js(rig.t, ['joint1'], [math.nan], [0.0]))
        assert spin_until(executor, lambda: ctl._bad.count > n, timeout=5.0)
    elapsed = time.monotonic() - t0
    assert ctl._bad.count - n0 == 400
    rejected_lines = [m for m in log.lines if 'non-finite' in m]
    assert 1 <= len(rejected_lines) <= math.ceil(elapsed) + 1, \
        f'{len(rejected_lines)} log lines for 400 bad messages in {elapsed:.1f} s'


def test_stamps_zero_repeated_backwards_and_jumps(context: object, executor: object) -> None:
    """A stamp of zero, a repeated or an older one takes no cycle; a jump of seconds, taken in
    contact with a force error (the command moving), is one cycle integrated as dt_max
    (20 ms): the command moves by about ten 2 ms cycles' worth, far below the rate limit
    (integrated over 5 s, the admittance would hit the limiter: step_max). The watchdog is
    0.5 s here: the test waits 0.2 s after each message, which the 10 ms default would take
    for stale joint states; and the desired force never times out (2 s of wall time by
    default: a loaded machine takes that long to get to the jump)."""
    from std_msgs.msg import Bool, Float64MultiArray
    from collab_joint_force.core.law.status import PHASE_CONTACT
    ctl, rig = _setup(context, executor, watchdog_timeout=0.5, desired_force_timeout=1000.0)
    rig.q = 0.1
    rig.run(executor, 10)
    # pressed: the observer flags contact and reads 1 Nm (tau_ext = -1 on side +1), Fd = 2 Nm
    rig.contact.publish(Bool(data=True))
    rig.fd.publish(Float64MultiArray(data=[2.0]))
    phase = rig.status[-1].name.index('joint1/phase')

    def pressed() -> bool:
        rig.run(executor, 1, tau_ext=-1.0)
        return rig.status[-1].position[phase] == PHASE_CONTACT
    assert spin_until(executor, pressed, timeout=10.0), 'never in contact'
    rig.run(executor, 20, tau_ext=-1.0)
    t_good = rig.t

    def send(t: float, topics: tuple = ('et', 'js')) -> None:
        from sensor_msgs.msg import JointState
        from collab_joint_force.conversions import fill_joint_state
        for topic in topics:
            if topic == 'js':
                rig.js.publish(fill_joint_state(JointState(), t, ['joint1'], [rig.q], [0.0],
                                                [0.0]))
            else:
                rig.et.publish(fill_joint_state(JointState(), t, ['joint1'], [], [], [-1.0]))
            deadline = time.monotonic() + 0.2
            spin_until(executor, lambda: time.monotonic() > deadline, timeout=1.0)
    for t in (0.0, t_good, t_good - 1.0):
        c0 = ctl.cycles
        send(t)
        assert ctl.cycles == c0, f'stamp {t} made a cycle'
    step_2ms = rig.cmds[-1][0] - rig.cmds[-2][0]
    assert step_2ms > 1e-6, f'the command is not moving ({step_2ms:.2e} rad a cycle)'
    # the jump: its estimate first, so the pair is complete when the joint state comes (the
    # other order holds on the stamp watchdog, and no cycle spans the jump)
    n0, c0 = len(rig.cmds), ctl.cycles
    send(t_good + 5.0)
    assert spin_until(executor, lambda: len(rig.cmds) > n0, timeout=2.0)
    assert ctl.cycles == c0 + 1 and ctl.holds == 0
    step_jump = rig.cmds[-1][0] - rig.cmds[-2][0]
    assert all(math.isfinite(v) for c in rig.cmds for v in c)
    # dt_max / 2 ms = 10 cycles' worth at most; the damped admittance (B_s / M_s = 37.5 1/s)
    # gives 4.8 of them. Integrated over 5 s: the rate limit, -step_max (the admittance
    # overshoots), bit exactly dt_max: test_impedance_core.py
    assert 2.0 * step_2ms < step_jump < 10.0 * step_2ms, (step_2ms, step_jump)
    assert step_jump < 0.1 * ctl.params['step_max']
