"""Ctrl-C and SIGTERM as a terminal and ``ros2 launch`` send them, to every executable.

Each executable runs as its own process (``python -m ...``, what ``ros2 run`` executes) in its
own process group and namespace. Once it is on the graph, it gets either a burst of SIGINTs to
its whole group (a terminal's Ctrl-C reaches every process of the group, then launch forwards
its own: the later ones land during ``close()`` / ``destroy_node()``), or one SIGTERM (what
launch escalates to). Every one must exit 0 with no traceback. The processes of one case run
side by side, so the file takes about the time of one start-up per case.
"""

from __future__ import annotations

import os
import pathlib
import random
import signal
import subprocess
import sys
import threading
import time
from typing import Dict, List, Tuple

import pytest

from conftest import REPO

NS = f'sig{os.getpid()}'


def _tiny_bag(path: pathlib.Path) -> None:
    """Two /chatter strings 30 s apart: the player is still playing when signalled."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    from collab_joint_force.bag.storage import BagWriter
    w = BagWriter(str(path))
    tid = w.create_topic('/chatter', 'std_msgs/msg/String')
    for k in range(2):
        w.write(tid, 1_000_000_000 + k * 30_000_000_000, serialize_message(String(data='x')))
    w.close()


def _commands(tmp: pathlib.Path, case: str, group: str) -> Dict[str, Tuple[List[str], str]]:
    """name -> (argv after ``python -m``, the node name it puts on the graph)."""
    bag = tmp / f'play_{case}'
    _tiny_bag(bag)
    return {
        'sim_bridge': (['collab_joint_force.nodes.sim_bridge'], 'sim_bridge'),
        'observer': (['collab_joint_force.nodes.observer'], 'observer'),
        'impedance_controller': (['collab_joint_force.nodes.impedance_controller'],
                                 'impedance_controller'),
        'recorder': (['collab_joint_force.nodes.recorder', '-o', str(tmp / f'rec_{case}'),
                      '-a'], 'recorder'),
        'player': (['collab_joint_force.nodes.player', str(bag)], 'player'),
        'stack': (['collab_joint_force.nodes.stack', '--nodes', 'observer',
                   'impedance_controller', 'sim_bridge'], 'impedance_controller'),
        'drive_bridge': (['collab_joint_force.nodes.drive_bridge', '--ros-args', '-p',
                          'interface:=udp_multicast', '-p', f'channel:={group}', '-p',
                          'sdo_timeout:=1.0'], 'drive_bridge'),
    }


def _with_namespace(argv: List[str], ns: str) -> List[str]:
    extra = ['-r', f'__ns:=/{ns}']
    return argv + extra if '--ros-args' in argv else argv + ['--ros-args'] + extra


def _on_graph(names: Dict[str, str], timeout: float) -> List[str]:
    """Wait until every ``/ns: node`` of ``names`` (ns -> node) is on the graph; the missing."""
    import rclpy
    from rclpy.node import Node
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[])
    node = Node('signal_probe', context=ctx)
    try:
        deadline = time.monotonic() + timeout
        while True:
            seen = set(node.get_node_names_and_namespaces())
            missing = [ns for ns, n in names.items() if (n, f'/{ns}') not in seen]
            if not missing or time.monotonic() > deadline:
                return missing
            time.sleep(0.1)
    finally:
        node.destroy_node()
        ctx.try_shutdown()


def _wait_for(lines: List[str], text: str, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not any(text in line for line in list(lines)):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def _burst(pgid: int, seconds: float = 0.5, gap: float = 0.002) -> None:
    """SIGINT to the group every ``gap`` s until it is gone or ``seconds`` pass."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            os.killpg(pgid, signal.SIGINT)
        except ProcessLookupError:
            return
        time.sleep(gap)


@pytest.mark.parametrize('case', ['sigint_burst', 'sigterm'])
def test_every_executable_exits_0_without_traceback(tmp_path: pathlib.Path, case: str) -> None:
    group = f'239.74.{random.randint(1, 254)}.{random.randint(1, 254)}'
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED='1')
    sim = subprocess.Popen([sys.executable, '-m', 'collab_joint_force.drive.sim_drive',
                            '--interface', 'udp_multicast', '--channel', group],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                           start_new_session=True)
    procs: Dict[str, subprocess.Popen] = {}
    try:
        sim_lines: List[str] = []
        threading.Thread(target=lambda: sim_lines.extend(sim.stdout), daemon=True).start()
        assert _wait_for(sim_lines, 'drive_sim: node 1 on', 30.0), sim_lines
        names = {}
        for name, (argv, node) in _commands(tmp_path, case, group).items():
            ns = f'{NS}_{case}_{name}'
            names[ns] = node
            procs[name] = subprocess.Popen(
                [sys.executable, '-m', *_with_namespace(argv, ns)], env=env,
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                start_new_session=True)
        missing = _on_graph(names, 40.0)
        assert not missing, f'not on the graph: {missing}'
        assert _wait_for(sim_lines, 'SWITCHED ON -> OPERATION ENABLED', 30.0), sim_lines
        for proc in procs.values():
            if case == 'sigterm':
                proc.send_signal(signal.SIGTERM)
            else:
                _burst(proc.pid)
        failed = {}
        for name, proc in procs.items():
            out, _ = proc.communicate(timeout=20.0)
            if proc.returncode != 0 or 'Traceback' in out:
                failed[name] = (proc.returncode, out[-1500:])
        assert not failed, f'{sorted(failed)} failed: {failed}'
        for step in ('OPERATION ENABLED -> QUICK STOP ACTIVE',
                     'QUICK STOP ACTIVE -> SWITCH ON DISABLED', 'NMT PRE-OPERATIONAL'):
            assert _wait_for(sim_lines, step, 2.0), f'the drive never saw {step}: {sim_lines}'
        if case == 'sigterm':                # drive_sim, an executable too
            sim.send_signal(signal.SIGTERM)
        else:
            _burst(sim.pid)
        assert sim.wait(timeout=20.0) == 0, sim_lines
        assert not any('Traceback' in line for line in sim_lines), sim_lines
    finally:
        for proc in [*procs.values(), sim]:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
