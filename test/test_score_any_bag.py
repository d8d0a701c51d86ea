"""``bag score`` on a bag recorded without ``/scenario`` (by hand, a real joint's).

The bag is written here with the package's BagWriter, as the recorder writes a real joint's
topics: 6 s at 500 Hz, one contact from 1.5 s to 4.5 s with Fd = 2 Nm held, a 50 ms spike to
30 Nm (above the controller's force_max) at 3 s, a 0.1 s hole in /joint_states at 2 s, the
estimate's noise 0.01 Nm; no ground truth, no /collision, no controller status.
"""

from __future__ import annotations

import json
import pathlib
from typing import List

import numpy as np
import pytest

T0 = 1000.0
RATE = 500.0
NOISE = 0.01


def _force(t: float) -> float:
    if not 1.5 <= t < 4.5:
        return 0.0
    if 3.0 <= t < 3.05:
        return 30.0
    return min(2.0, (t - 1.5) * 20.0)


def _write(path: pathlib.Path, topics: List[str]) -> None:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool, Float64MultiArray
    from collab_joint_force.bag.storage import BagWriter
    w = BagWriter(str(path))
    ids = {name: w.create_topic(name, kind) for name, kind in (
        ('/joint_states', 'sensor_msgs/msg/JointState'),
        ('/external_torque', 'sensor_msgs/msg/JointState'),
        ('/contact', 'std_msgs/msg/Bool'),
        ('/desired_force', 'std_msgs/msg/Float64MultiArray'),
        ('/collision', 'sensor_msgs/msg/JointState')) if name in topics}
    rng = np.random.default_rng(3)
    contact = None
    for k in range(int(6.0 * RATE)):
        t = k / RATE
        if 2.0 <= t < 2.1:                   # the joint state's hole
            continue
        ns = int((T0 + t) * 1e9)

        def stamped(value: float, field: str) -> bytes:
            m = JointState(name=['joint1'])
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            setattr(m, field, [value])
            return serialize_message(m)
        w.write(ids['/joint_states'], ns, stamped(0.3, 'position'))
        if '/external_torque' in ids:
            est = -_force(t) + rng.normal(0.0, NOISE)
            w.write(ids['/external_torque'], ns, stamped(est, 'effort'))
        if '/contact' in ids and contact != (1.5 <= t < 4.5):
            contact = 1.5 <= t < 4.5
            w.write(ids['/contact'], ns, serialize_message(Bool(data=contact)))
        if '/desired_force' in ids and k == int(1.0 * RATE):
            w.write(ids['/desired_force'], ns, serialize_message(Float64MultiArray(data=[2.0])))
    w.close()


ALL = ['/joint_states', '/external_torque', '/contact', '/desired_force']


def test_scores_what_a_real_joint_bag_carries(tmp_path: pathlib.Path) -> None:
    from collab_joint_force.scenarios.score import score_bag
    _write(tmp_path / 'run', ALL)
    res = score_bag(str(tmp_path / 'run'))
    m, why = res['metrics'], res['not_computed']
    assert res['force_source'] == 'estimate' and res['force_max'] == 25.0
    assert m['contacts'] == 1.0 and m['contact_s'] == pytest.approx(3.0, abs=0.01)
    assert m['longest_contact_s'] == pytest.approx(3.0, abs=0.01)
    assert m['above_force_max_s'] == pytest.approx(0.05, abs=0.005)
    assert m['peak_force'] == pytest.approx(30.0, abs=0.1)
    assert m['input_gaps'] == 1.0 and m['longest_input_gap_s'] == pytest.approx(0.1, abs=0.01)
    assert m['estimate_gaps'] == 1.0          # the estimate is written with the joint state
    assert m['free_noise_std'] == pytest.approx(NOISE, rel=0.15)
    # the 0.1 s ramp (mean error 1 Nm) and the 50 ms spike (28 Nm) over 3 s of contact
    assert m['mean_abs_ef'] == pytest.approx((0.1 * 1.0 + 0.05 * 28.0) / 3.0, abs=0.02)
    assert m['max_abs_ef'] == pytest.approx(28.0, abs=0.1)
    assert set(why) == {'collisions', 'reactions'}, why
    assert '/collision' in why['collisions']
    assert m['duration_s'] == pytest.approx(6.0, abs=0.01)


def test_says_why_without_the_estimate_or_the_desired_force(tmp_path: pathlib.Path) -> None:
    from collab_joint_force.scenarios.score import score_bag
    _write(tmp_path / 'js', ['/joint_states'])
    res = score_bag(str(tmp_path / 'js'))
    assert set(res['metrics']) == {'duration_s', 'input_gaps', 'longest_input_gap_s'}
    why = res['not_computed']
    assert '/desired_force not recorded' in why['mean_abs_ef']
    assert 'no contact known' in why['contacts']
    assert '/external_torque' in why['free_noise_std'] and '/external_torque' in \
        why['estimate_gaps']
    _write(tmp_path / 'no_fd', ['/joint_states', '/external_torque', '/contact'])
    res = score_bag(str(tmp_path / 'no_fd'), force_max=1.0)
    # above 1 Nm: the contact but the first half of its 0.1 s ramp
    assert res['metrics']['above_force_max_s'] == pytest.approx(2.95, abs=0.01)
    assert '/desired_force not recorded' in res['not_computed']['rms_ef']


def test_bag_score_command_exits_0_with_the_reasons(tmp_path: pathlib.Path,
                                                    capsys: pytest.CaptureFixture) -> None:
    from collab_joint_force.bag_command import main
    _write(tmp_path / 'run', ALL)
    assert main(['score', str(tmp_path / 'run'), '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['metrics']['contacts'] == 1 and 'reactions' in doc['not_computed']
    assert main(['score', str(tmp_path / 'run')]) == 0
    out = capsys.readouterr().out
    assert 'scored as any recorded run' in out and 'not computed: /collision' in out


def test_a_recorded_collision_topic_without_messages_is_zero_collisions(
        tmp_path: pathlib.Path) -> None:
    """The observer sends ``collision`` only on a change: a bag that recorded the topic (its
    channel is there) but holds no message of it had no collision, not an unknown count."""
    from collab_joint_force.scenarios.score import score_bag
    _write(tmp_path / 'run', ALL + ['/collision'])
    out = score_bag(str(tmp_path / 'run'))
    assert out['metrics']['collisions'] == 0.0
    assert 'collisions' not in out['not_computed'], out['not_computed']
