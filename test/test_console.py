"""A Ctrl-C or SIGTERM while a node executable is still importing ends it with exit code 0.

Each console script of a node (``collab_joint_force.console``) runs as a process whose import
of ``rclpy`` (inside the node module, before ``main()`` reaches ``runtime.run``) sends the
signal to the process itself: deterministically the window ``ros2 launch`` hit 1-2 s after a
start on a loaded machine (README, "Launch files"). Without ``guard_startup`` SIGINT raises
KeyboardInterrupt inside the import (a traceback, exit code -2) and SIGTERM kills (-15); with a
guard that does not ignore the later signals, the burst kills the process while Python
finalizes (it puts SIG_DFL back then): -2 or -15, no traceback.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys

import pytest

from collab_joint_force import console
from conftest import REPO

CHILD = '''
import os, signal, sys


class Interrupt:
    """On the first import of rclpy (the node module half imported) a shell sends the signal
    every 3 ms (a terminal's, then launch's), on into the interpreter's finalization."""

    def find_spec(self, name, path=None, target=None):
        if name == 'rclpy':
            sys.meta_path.remove(self)
            import subprocess, time
            burst = 'for i in $(seq 200); do kill -{sig} {{0}} || exit; sleep 0.003; done'
            subprocess.Popen(['sh', '-c', burst.format(os.getpid())], stdin=subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(10.0)
        return None


sys.meta_path.insert(0, Interrupt())
from collab_joint_force import console
sys.exit(getattr(console, '{node}')())
'''


# SIGTERM takes the same handler as SIGINT; its run (12 s) is -m slow (make test's budget)
@pytest.mark.parametrize('sig', ['SIGINT', pytest.param('SIGTERM', marks=pytest.mark.slow)])
def test_signal_during_the_imports_exits_0(sig: str) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    procs = {node: subprocess.Popen([sys.executable, '-c', CHILD.format(sig=sig[3:], node=node)],
                                    env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True, start_new_session=True)
             for node in console.NODE_SCRIPTS}
    failed = {}
    for node, proc in procs.items():
        try:
            out, _ = proc.communicate(timeout=60.0)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
        if proc.returncode != 0 or 'Traceback' in out:
            failed[node] = (proc.returncode, out[-800:])
    assert not failed, failed


def test_every_node_script_is_guarded() -> None:
    """setup.py starts each node through ``console``, none at its module's ``main`` directly."""
    text = (REPO / 'setup.py').read_text()
    direct = re.findall(r"'(\w+) = collab_joint_force\.nodes\.\w+:main'", text)
    guarded = re.findall(r"'(\w+) = collab_joint_force\.console:(\w+)'", text)
    assert not direct, direct
    assert all(a == b for a, b in guarded), guarded
    assert sorted(a for a, _ in guarded) == sorted(console.NODE_SCRIPTS)
