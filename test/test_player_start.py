"""The player's start: a subscriber waiting before ``player`` starts receives every message.

The player runs as its own process with default options (as ``ros2 run ... player`` does), so
it starts with an empty graph and must discover the waiting subscriber before playing.
"""

from __future__ import annotations

import itertools
import os
import pathlib
import subprocess
import sys
from typing import Callable, List

import pytest

from conftest import spin_until

_N = itertools.count()


def _ns() -> str:
    return f'/playstart_{os.getpid()}_{next(_N)}'


def _short_bag(uri: pathlib.Path, topic: str, n: int = 20) -> List[bytes]:
    """``n`` String messages 10 ms apart (0.2 s of bag time), padded to 4 bytes as DDS
    delivers (and a recorder stores) them."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    from collab_joint_force.bag.storage import BagWriter
    w = BagWriter(str(uri))
    tid = w.create_topic(topic, 'std_msgs/msg/String')
    out = []
    for i in range(n):
        data = serialize_message(String(data=str(i)))
        data += bytes(-len(data) % 4)
        w.write(tid, 5_000_000_000 + i * 10_000_000, data)
        out.append(data)
    w.close()
    return out


def _play(executor: object, args: List[str]) -> subprocess.CompletedProcess:
    proc = subprocess.Popen([sys.executable, '-m', 'collab_joint_force.nodes.player'] + args,
                            env=dict(os.environ), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        assert spin_until(executor, lambda: proc.poll() is not None, 60.0), 'player hangs'
    finally:
        if proc.poll() is None:
            proc.kill()
    out = proc.stdout.read()
    proc.stdout.close()
    return subprocess.CompletedProcess(proc.args, proc.returncode, out)


@pytest.mark.parametrize('which', ['short', 'talker'])
def test_waiting_subscriber_receives_every_message(context: object, executor: object,
                                                   tmp_path: pathlib.Path,
                                                   rosbag2: Callable, which: str) -> None:
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from std_msgs.msg import String
    from collab_joint_force.bag import Bag
    ns = _ns()
    if which == 'short':
        uri = tmp_path / 'short'
        want = _short_bag(uri, f'{ns}/chatter')
        args = [str(uri)]
    else:
        uri = rosbag2('talker') / 'talker'
        want = [m.data for m in Bag(str(uri)).messages(['/topic'])]
        args = [str(uri), '--topics', '/topic', '--remap', f'/topic:={ns}/chatter']
    assert len(want) >= 10
    node = Node('waiting_sub', context=context)
    got: List[bytes] = []
    node.create_subscription(String, f'{ns}/chatter', got.append, QoSProfile(depth=1000),
                             raw=True)
    executor.add_node(node)
    try:
        done = _play(executor, args)
        assert done.returncode == 0, done.stdout
        assert spin_until(executor, lambda: len(got) >= len(want), 3.0), (len(got), done.stdout)
        assert got == want
        assert 'WARN' not in done.stdout, done.stdout
    finally:
        executor.remove_node(node)
        node.destroy_node()


def test_no_subscriber_warns_after_the_timeout_and_plays(executor: object,
                                                         tmp_path: pathlib.Path) -> None:
    uri = tmp_path / 'short'
    _short_bag(uri, f'{_ns()}/nobody')
    done = _play(executor, [str(uri), '--ros-args', '-p', 'wait_for_subscribers:=0.3'])
    assert done.returncode == 0, done.stdout
    assert 'no subscription to a played topic appeared within 0.3 s' in done.stdout, done.stdout


def test_own_options_are_not_taken_for_ros_arguments() -> None:
    from collab_joint_force.nodes.runtime import ros_sections
    own, ros = ros_sections(['player', 'b', '--remap', '/a:=/b', '--ros-args', '-r',
                             '__ns:=/x', '--', '--rate', '2'])
    assert own == ['b', '--remap', '/a:=/b', '--rate', '2']
    assert ros == ['player', '--ros-args', '-r', '__ns:=/x', '--']
