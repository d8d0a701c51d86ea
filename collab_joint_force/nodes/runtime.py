"""What every node's ``main()`` shares: ``--ros-args``, the executor, clean exit, diagnostics.

``main()`` of each node calls :func:`run`. The executor is chosen with ``--executor
events|single`` before ``--ros-args`` (or ``CJF_EXECUTOR``); the default is rclpy's
``EventsExecutor``, measured here to cost 3-4x less CPU than ``SingleThreadedExecutor`` with far
fewer missed cycles (``MultiThreadedExecutor`` cannot hold 500 Hz and is not offered).
SIGINT and SIGTERM shut down cleanly (rclpy's signal handlers), the node's ``close()`` runs, and
the exit code is 0; parameters rejected at startup print the reason and exit with 2.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any, Callable, List, Optional, Sequence

from collab_joint_force.params import ConfigError

EXECUTORS = ('events', 'single')


def make_executor(kind: str = 'events', context: Any = None) -> Any:
    """An executor of ``kind`` ('events' = EventsExecutor, 'single' = SingleThreadedExecutor)."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == 'single':
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)
    raise ValueError(f'unknown executor {kind!r}: use one of {", ".join(EXECUTORS)}')


def split_args(argv: Optional[Sequence[str]], description: str,
               add_args: Optional[Callable[[argparse.ArgumentParser], None]] = None
               ) -> tuple:
    """Parse this package's own options; return (namespace, full argv for rclpy.init)."""
    from rclpy.utilities import remove_ros_args
    argv = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(prog=os.path.basename(argv[0]) if argv else None,
                                     description=description)
    parser.add_argument('--executor', choices=EXECUTORS,
                        default=os.environ.get('CJF_EXECUTOR', 'events'),
                        help='rclpy executor (default: events)')
    if add_args is not None:
        add_args(parser)
    ns = parser.parse_args(remove_ros_args(args=argv)[1:])
    return ns, argv


def run(node_factory: Callable[[argparse.Namespace], Any], description: str,
        argv: Optional[List[str]] = None,
        add_args: Optional[Callable[[argparse.ArgumentParser], None]] = None) -> int:
    """Init rclpy with ``argv``, build the node, spin until Ctrl-C / SIGTERM, clean up."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    ns, full = split_args(argv, description, add_args)
    rclpy.init(args=full)
    node = None
    try:
        try:
            node = node_factory(ns)
        except ConfigError as exc:
            print(f'error: parameters rejected: {exc}', file=sys.stderr)
            return 2
        executor = make_executor(ns.executor)
        executor.add_node(node)
        try:
            executor.spin()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            executor.shutdown()
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


class Throttle:
    """Counts events and says when to log them: at most once per ``period`` seconds of ``now``."""

    def __init__(self, period: float = 1.0) -> None:
        self.period = period
        self._last = -float('inf')
        self.count = 0
        self.suppressed = 0

    def hit(self, now: float) -> bool:
        """Record one event at ``now`` [s]; True when it should be logged."""
        self.count += 1
        if now - self._last >= self.period:
            self._last = now
            return True
        self.suppressed += 1
        return False


def diagnostic_array(stamp: Any, name: str, hardware_id: str, level: int, message: str,
                     values: dict) -> Any:
    """A diagnostic_msgs/DiagnosticArray with one status (level 0 OK, 1 WARN, 2 ERROR, 3 STALE)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    status = DiagnosticStatus(level=bytes([level]), name=name, message=message,
                              hardware_id=hardware_id)
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    arr.status = [status]
    return arr
