"""What every node's ``main()`` shares: ``--ros-args``, the executor, clean exit, diagnostics.

``main()`` of each node calls :func:`run`. The executor is chosen with ``--executor
events|single`` before ``--ros-args`` (or ``CJF_EXECUTOR``); the default is rclpy's
``EventsExecutor``, measured here to cost 3-4x less CPU than ``SingleThreadedExecutor`` with far
fewer missed cycles (``MultiThreadedExecutor`` cannot hold 500 Hz and is not offered).
SIGINT and SIGTERM shut down cleanly (a second one during the cleanup too), the node's
``close()`` runs, and the exit code is 0; parameters rejected at startup print the reason and
exit with 2.

Real-time options (before ``--ros-args``; measured by ``python -m collab_joint_force.bench``):
``--decode cdr|rclpy`` (``CJF_DECODE``): received JointStates come from a raw subscription
through :func:`collab_joint_force.cdr.decode_joint_state` (3 us) instead of rclpy's
message objects (15-25 us, and more garbage); default ``cdr``. ``--gc freeze|default``
(``CJF_GC``): ``gc.freeze()`` once the nodes are built, so a full collection never walks the
~40k startup objects (a full collection took 20-90 ms here); default ``freeze``.
``--rt-priority N`` (``CJF_RT_PRIORITY``): SCHED_FIFO for every thread of the process, needs
CAP_SYS_NICE; default 0 (off): it holds the rate on a loaded machine but, on this VM, adds
latency when idle. ``--timer-slack-ns`` (``CJF_TIMER_SLACK_NS``): no measurable effect here
(the kernel's 50 us slack delays every wake-up alike, so periods do not change); default 0.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any, Callable, List, Optional, Sequence

from collab_joint_force.cdr import DECODERS
from collab_joint_force.params import ConfigError

EXECUTORS = ('events', 'single')
#: the end of every executable's --help: what goes to rcl
ROS_ARGS_HELP = """ROS arguments, after the options above (rcl's, as for any ROS 2 node):
  --ros-args -p NAME:=VALUE        set a parameter (refused at start-up with its reason:
                                   'parameter NAME: ...', exit code 2)
  --ros-args --params-file FILE    parameters from YAML (a section per node name, or /**)
  --ros-args -r FROM:=TO           remap a topic or the node (-r __node:=NAME, -r __ns:=/NS)
  --ros-args --log-level LEVEL     debug, info, warn, error or fatal"""
GC_MODES = ('freeze', 'default')


def make_executor(kind: str = 'events', context: Any = None) -> Any:
    """An executor of ``kind`` ('events' = EventsExecutor, 'single' = SingleThreadedExecutor)."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == 'single':
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)
    raise ValueError(f'unknown executor {kind!r}: use one of {", ".join(EXECUTORS)}')


def set_timer_slack(ns: int) -> bool:
    """``prctl(PR_SET_TIMERSLACK, ns)`` for the calling thread and threads it starts later
    (Linux; the default slack is 50 us). True when it was set."""
    import ctypes
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(29, ctypes.c_ulong(max(int(ns), 1)), 0, 0, 0) == 0  # PR_SET_TIMERSLACK
    except (OSError, AttributeError):
        return False


def tune_process(timer_slack_ns: int = 0, rt_priority: int = 0) -> List[str]:
    """Timer slack and real-time priority for this thread and the threads it starts later;
    what could not be applied is printed to stderr and returned."""
    failed = []
    if timer_slack_ns > 0 and not set_timer_slack(timer_slack_ns):
        failed.append(f'timer slack {timer_slack_ns} ns')
    if rt_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(min(rt_priority, 99)))
        except (OSError, AttributeError) as exc:
            failed.append(f'SCHED_FIFO {rt_priority}: {exc}')
    for f in failed:
        print(f'warning: could not set {f}; running without it', file=sys.stderr)
    return failed


def ros_sections(argv: Sequence[str]) -> tuple:
    """``argv`` -> (this package's own arguments, ``argv[0]`` + the ``--ros-args`` sections).

    A section runs from ``--ros-args`` to ``--`` or the end. Only the sections go to rcl: it
    would also take a bare ``FROM:=TO`` outside them as a (deprecated) global remap, which
    swallowed the player's and recorder's own ``--remap FROM:=TO`` values.
    """
    own: List[str] = []
    ros: List[str] = list(argv[:1])
    inside = False
    for arg in argv[1:]:
        if arg == '--ros-args':
            inside = True
        (ros if inside else own).append(arg)
        if inside and arg == '--':
            inside = False
    return own, ros


def split_args(argv: Optional[Sequence[str]], description: str,
               add_args: Optional[Callable[[argparse.ArgumentParser], None]] = None
               ) -> tuple:
    """Parse this package's own options; return (namespace, argv for rclpy.init)."""
    argv = list(sys.argv if argv is None else argv)
    own, ros = ros_sections(argv)
    parser = argparse.ArgumentParser(prog=os.path.basename(argv[0]) if argv else None,
                                     description=description, epilog=ROS_ARGS_HELP,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--executor', choices=EXECUTORS,
                        default=os.environ.get('CJF_EXECUTOR', 'events'),
                        help='rclpy executor (default: events)')
    parser.add_argument('--decode', choices=DECODERS,
                        default=os.environ.get('CJF_DECODE', 'cdr'),
                        help='received JointStates: cdr = raw subscription + a 3 us decoder, '
                        'rclpy = rclpy message objects, 15-25 us (default: cdr)')
    parser.add_argument('--timer-slack-ns', type=int,
                        default=int(os.environ.get('CJF_TIMER_SLACK_NS', '0')),
                        help='prctl(PR_SET_TIMERSLACK) of the process threads, 0 = leave '
                        "the kernel's (50 us) (default: 0)")
    parser.add_argument('--rt-priority', type=int,
                        default=int(os.environ.get('CJF_RT_PRIORITY', '0')),
                        help='SCHED_FIFO priority 1-99 of every thread (needs CAP_SYS_NICE); '
                        '0 = normal scheduling (default: 0)')
    parser.add_argument('--gc', choices=GC_MODES, default=os.environ.get('CJF_GC', 'freeze'),
                        help='freeze = gc.freeze() once the nodes are built, so a full '
                        'collection never walks the startup objects (default: freeze)')
    if add_args is not None:
        add_args(parser)
    ns = parser.parse_args(own)
    return ns, ros


def run(node_factory: Callable[[argparse.Namespace], Any], description: str,
        argv: Optional[List[str]] = None,
        add_args: Optional[Callable[[argparse.ArgumentParser], None]] = None,
        restore_signals: Optional[bool] = None) -> int:
    """Init rclpy with ``argv``, build the node(s), spin until Ctrl-C / SIGTERM, clean up.

    ``node_factory`` returns one node or a list of nodes (all spun by one executor).

    The main thread spins with ``spin_once`` and owns SIGINT and SIGTERM. rclpy's own handlers
    shut the context down in C++, which does not wake an ``EventsExecutor`` blocked in
    ``spin()`` (measured here: it never returns), and an ``EventsExecutor`` spun from a worker
    thread delivered nothing. ``spin_once`` returns to Python at least every 0.1 s, so a signal
    stops the loop within that; measured on a 1 kHz pub/sub pair it also costs less CPU than
    ``spin()`` (14 % against 32 %).

    A signal only ever records itself, from before the nodes are built to after they are
    closed: a terminal's Ctrl-C reaches every process of its group and
    ``ros2 launch`` then forwards its own SIGINT, so a second signal lands during ``close()``
    and ``destroy_node()``; Python's handler would raise KeyboardInterrupt there (a traceback,
    exit code -2, and a drive bridge that never sent its quick stop). ``restore_signals``
    (default: when ``argv`` is given, i.e. called as a function) puts the previous handlers
    back afterwards; a process's ``main()`` keeps ignoring them until it has exited.
    """
    import signal

    stop: List[int] = []
    handled = (signal.SIGINT, signal.SIGTERM)
    previous = {sig: signal.signal(sig, lambda signum, frame: stop.append(signum))
                for sig in handled}
    try:
        return _run(node_factory, description, argv, add_args, stop)
    finally:
        if restore_signals if restore_signals is not None else argv is not None:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        else:
            for sig in handled:
                signal.signal(sig, signal.SIG_IGN)


def _run(node_factory: Callable[[argparse.Namespace], Any], description: str,
         argv: Optional[List[str]],
         add_args: Optional[Callable[[argparse.ArgumentParser], None]],
         stop: List[int]) -> int:
    """:func:`run` once its signal handlers are in place (they append to ``stop``)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions
    ns, full = split_args(argv, description, add_args)
    tune_process(ns.timer_slack_ns, ns.rt_priority)   # before rclpy: its threads inherit it
    rclpy.init(args=full, signal_handler_options=SignalHandlerOptions.NO)
    context = rclpy.get_default_context()
    nodes: List[Any] = []
    try:
        try:
            made = node_factory(ns)
            nodes = list(made) if isinstance(made, (list, tuple)) else [made]
        except ConfigError as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 2
        executor = make_executor(ns.executor, context=context)
        for node in nodes:
            executor.add_node(node)
        if ns.gc == 'freeze':
            import gc
            gc.collect()
            gc.freeze()
        try:
            while not stop and context.ok():
                executor.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:
            pass
        finally:
            executor.shutdown()
    finally:
        for node in nodes:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        context.try_shutdown()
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


#: holds and observer resets: the first of a window is logged in full, the rest in one line [s]
LOG_WINDOW = 30.0


class Recurring:
    """Repeated occurrences (holds, observer resets) told as one line per ``window`` [s].

    The first occurrence after a quiet window is logged in full (:meth:`occur` returns True);
    the others of the window are only counted, with their length (a hold's duration, a
    reset's sample gap: :meth:`length`), and :meth:`summary`, called from a timer, returns one
    line for them once the window is over: how many, over what window, the longest and the
    total length. ``count`` and ``longest`` never reset (for the diagnostics).
    """

    def __init__(self, window: float = 10.0) -> None:
        self.window = window
        self.count = 0
        self.longest = 0.0
        self._start: Optional[float] = None
        self._folded = 0
        self._long = 0.0
        self._total = 0.0

    def occur(self, now: float) -> bool:
        """One occurrence at ``now`` [s]; True when it opens a window (log it in full)."""
        self.count += 1
        if self._start is not None and now - self._start < self.window:
            self._folded += 1
            return False
        self._start, self._folded, self._long, self._total = now, 0, 0.0, 0.0
        return True

    def length(self, seconds: float) -> None:
        """The length [s] of the latest occurrence (a hold's duration, a reset's gap)."""
        self.longest = max(self.longest, seconds)
        self._long = max(self._long, seconds)
        self._total += seconds

    def summary(self, now: float) -> Optional[str]:
        """Once the window is over: ``'N more in the last W s (longest L s, T s in all)'`` for
        the occurrences not logged, else None."""
        if self._start is None or now - self._start < self.window:
            return None
        start, folded = self._start, self._folded
        self._start = None
        if not folded:
            return None
        return (f'{folded} more in the last {now - start:.1f} s (longest {self._long:.3g} s, '
                f'{self._total:.3g} s in all)')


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
