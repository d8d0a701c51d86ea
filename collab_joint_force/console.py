"""The node executables' console scripts: a Ctrl-C during start-up ends them quietly.

``ros2 run`` and ``ros2 launch`` start a console script, which imports the node's module
(rclpy, numpy, the message types: 1-3 s on a loaded machine) before its ``main()`` reaches
:func:`collab_joint_force.nodes.runtime.run`, which owns SIGINT and SIGTERM from then on. A
Ctrl-C in that window raised KeyboardInterrupt inside an import (measured under ``ros2 launch``
1-2 s after the start: every node "process has died", exit code -2, a traceback each).
:func:`guard_startup` makes both signals end the process with exit code 0 until ``run``
installs its own handlers. Only the standard library is imported here, so the guard is in
place before any of the package's imports.

May import: the standard library (the node module is imported by name, after the guard).
"""

import importlib
import signal
from typing import Any, Callable


def _exit_quietly(signum: int, frame: Any) -> None:
    """Nothing has started yet: nothing to clean up. Further signals are ignored: Python puts
    SIG_DFL back for the signals it handles when it finalizes, and launch's own SIGINT, which
    follows a terminal's, then killed the process there (exit code -2, no traceback)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    raise SystemExit(0)


def guard_startup() -> None:
    """SIGINT and SIGTERM exit 0 (``SystemExit``, no traceback) until ``run`` replaces them."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _exit_quietly)


def _entry(node: str) -> Callable[[], int]:
    def main() -> int:
        guard_startup()
        return importlib.import_module(f'collab_joint_force.nodes.{node}').main()
    main.__doc__ = f'``ros2 run collab_joint_force {node}``, start-up guarded.'
    return main


sim_bridge = _entry('sim_bridge')
observer = _entry('observer')
impedance_controller = _entry('impedance_controller')
arm_controller = _entry('arm_controller')
recorder = _entry('recorder')
player = _entry('player')
drive_bridge = _entry('drive_bridge')
stack = _entry('stack')

#: the executables above (each a console script of setup.py)
NODE_SCRIPTS = ('sim_bridge', 'observer', 'impedance_controller', 'arm_controller', 'recorder',
                'player', 'drive_bridge', 'stack')
