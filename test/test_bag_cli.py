"""The recorder and the player with rosbag2's command line: the README's lines, run as written.

The README's "Bags" block is read here; each ``recorder`` line runs as a process (``python -m``
for ``ros2 run``) while this process publishes /joint_states, until SIGINT; its bag must hold
messages and its messages be ROS log lines. The ``player`` line then plays the first bag. The
flag mapping itself (:func:`collab_joint_force.nodes.recorder.interpret`) is checked flag by
flag, with the former spellings and their deprecation lines.
"""

from __future__ import annotations

import os
import pathlib
import queue
import re
import shlex
import signal
import subprocess
import sys
import threading
import time
from typing import Any, List

import pytest

from conftest import REPO

MODULES = {'recorder': 'collab_joint_force.nodes.recorder',
           'player': 'collab_joint_force.nodes.player'}


def readme_lines(executable: str) -> List[List[str]]:
    """The README "Bags" block's ``ros2 run collab_joint_force <executable>`` lines, as argv."""
    text = (REPO / 'README.md').read_text(encoding='utf-8')
    block = text.split('## Bags', 1)[1].split('```bash', 1)[1].split('```', 1)[0]
    out = []
    for line in block.splitlines():
        words = shlex.split(line, comments=True)
        if words[:4] == ['ros2', 'run', 'collab_joint_force', executable]:
            out.append(words[4:])
    return out


def _parse(*args: str) -> Any:
    from collab_joint_force.nodes.recorder import _add_args, interpret
    from collab_joint_force.nodes.runtime import split_args
    ns, _ = split_args(['recorder', *args], 'test', _add_args)
    return interpret(ns)


def test_rosbag2_flags_map_to_the_parameters() -> None:
    values, notes, error = _parse('/a', 'b', '-o', 'run', '-d', '60', '-b', '2000000', '-s',
                                  'mcap', '--storage-preset-profile', 'zstd_fast',
                                  '--use-sim-time', '--compression-mode', 'none')
    assert values == {'uri': 'run', 'topics': ['/a', 'b'], 'max_bag_duration': 60.0,
                      'max_bag_size': 2000000, 'storage_preset_profile': 'zstd_fast',
                      'use_sim_time': True}
    assert notes == [] and error == ''
    assert _parse('--all', '--output', 'x')[0] == {'uri': 'x', 'all_topics': True}
    assert _parse('--topics', '/a', '-a')[0] == {'topics': ['/a'], 'all_topics': True}
    assert _parse('/joint_states')[0] == {'topics': ['/joint_states']}    # rosbag2's reading
    assert _parse('/robot1/joint_states')[0] == {'topics': ['/robot1/joint_states']}
    assert _parse('-o', 'x')[2] == ''
    error = _parse('-o', 'x', '--compression-mode', 'file', '--compression-format', 'zstd')[2]
    assert 'not supported' in error and 'zstd_fast' in error


def test_former_spellings_still_work_with_a_deprecation_line() -> None:
    values, notes, _ = _parse('my_run', '--all', '--max-duration', '60', '--max-size', '9000000')
    assert values == {'uri': 'my_run', 'all_topics': True, 'max_bag_duration': 60.0,
                      'max_bag_size': 9000000}
    assert len(notes) == 3 and all('deprecated' in n for n in notes), notes
    assert '-o my_run' in notes[0]
    values, notes, _ = _parse('old', '--topics', '/joint_states')
    assert values == {'uri': 'old', 'topics': ['/joint_states']} and len(notes) == 1
    assert _parse('/tmp/run')[0] == {'uri': '/tmp/run'}           # a path, not a topic
    assert _parse('my-run.1')[0] == {'uri': 'my-run.1'}


def test_compression_mode_file_refused_in_one_line(tmp_path: pathlib.Path) -> None:
    from collab_joint_force.nodes.recorder import main
    assert main(['recorder', '-o', str(tmp_path / 'x'), '--compression-mode', 'file']) == 2
    assert not (tmp_path / 'x').exists()


class _Publisher:
    """/joint_states at 200 Hz from a thread of this process (what a bridge would publish)."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from collab_joint_force import qos
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, args=[])
        self.node = Node('cli_source', context=self.ctx)
        self.pub = self.node.create_publisher(JointState, '/joint_states', qos.CONTROL_PUB)
        self.msg = JointState(name=['joint1'], position=[0.1], velocity=[0.0], effort=[1.0])
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.wait(0.005):
            self.pub.publish(self.msg)

    def close(self) -> None:
        self.stop.set()
        self.thread.join()
        self.node.destroy_node()
        self.ctx.try_shutdown()


def _start(executable: str, args: List[str], cwd: pathlib.Path) -> tuple:
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED='1')
    proc = subprocess.Popen([sys.executable, '-m', MODULES[executable], *args], cwd=cwd,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    lines: 'queue.Queue[str]' = queue.Queue()
    seen: List[str] = []

    def pump() -> None:
        for line in proc.stdout:
            seen.append(line)
            lines.put(line)
    threading.Thread(target=pump, daemon=True).start()
    return proc, lines, seen


def _until(lines: 'queue.Queue[str]', pattern: str, timeout: float) -> str:
    deadline = time.monotonic() + timeout
    while True:
        try:
            line = lines.get(timeout=max(0.01, deadline - time.monotonic()))
        except queue.Empty:
            raise AssertionError(f'{pattern!r} not seen within {timeout} s') from None
        if re.search(pattern, line):
            return line


def _stop(proc: subprocess.Popen, seen: List[str]) -> str:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=20.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    time.sleep(0.1)                         # the pump thread reads the last lines
    return ''.join(seen)


LOG = r'\[(INFO|WARN)\] \[[0-9.]+\] \[recorder\]: '


def test_readme_recorder_and_player_lines_run(tmp_path: pathlib.Path) -> None:
    from collab_joint_force.bag.storage import Bag
    recorders, players = readme_lines('recorder'), readme_lines('player')
    assert len(recorders) >= 3 and players, (recorders, players)
    assert any('-o' in a for a in recorders) and any('-d' in a for a in recorders)
    source = _Publisher()
    try:
        for args in recorders:
            proc, lines, seen = _start('recorder', args, tmp_path)
            try:
                _until(lines, LOG + r'subscribed to /joint_states', 30.0)
                time.sleep(0.3)       # some messages: 60 at 200 Hz
            finally:
                out = _stop(proc, seen)
            assert proc.returncode == 0 and 'Traceback' not in out, (args, out)
            assert re.search(LOG + r'closed \S+: [1-9]\d* messages in 1 file', out), out
            assert '\n[recorder]' not in '\n' + out, out       # no bare print left
            uri = args[args.index('-o') + 1]
            bag = Bag(str(tmp_path / uri))
            assert bag.metadata.message_count > 10, (args, bag.metadata.message_count)
    finally:
        source.close()
    for args in players:
        proc, lines, seen = _start('player', args, tmp_path)
        try:
            _until(lines, r'\[player\]: .*(playing|playing anyway)', 30.0)
        finally:
            out = _stop(proc, seen)
        assert proc.returncode == 0 and 'Traceback' not in out, (args, out)


@pytest.mark.parametrize('args', [['old_style', '--topics', '/joint_states',
                                   '--max-duration', '60']])
def test_former_spelling_as_a_process_logs_its_deprecation(tmp_path: pathlib.Path,
                                                           args: List[str]) -> None:
    proc, lines, seen = _start('recorder', args, tmp_path)
    try:
        _until(lines, LOG + r'recording to old_style', 30.0)
    finally:
        out = _stop(proc, seen)
    assert proc.returncode == 0, out
    assert re.search(r'\[WARN\] .*\[recorder\]: --max-duration is deprecated: use '
                     r'-d/--max-bag-duration', out), out
    assert (tmp_path / 'old_style' / 'metadata.yaml').is_file()
