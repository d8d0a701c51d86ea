"""Shared test fixtures: a ROS context per test, spin-until helpers, isolation of DDS runs."""

from __future__ import annotations

import os
import pathlib
import sys
import time
from typing import Any, Callable, Dict, Iterator, Optional

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
SHARED = REPO.parent / 'shared'

# Runs never see each other's nodes: localhost discovery and a per-run domain (.ci/run sets one;
# a bare `pytest` picks one from its pid).
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
os.environ.setdefault('PYTHONPATH', str(REPO))
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)


@pytest.fixture
def context() -> Iterator[object]:
    """A fresh rclpy context, initialised for one test and shut down after it."""
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[])
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


@pytest.fixture
def executor(context: object) -> Iterator[object]:
    """An EventsExecutor (the package default) on the test's context. Teardown removes and
    destroys every node still in it, then shuts it down (before the context)."""
    from collab_joint_force.nodes.runtime import make_executor
    ex = make_executor('events', context=context)
    try:
        yield ex
    finally:
        for node in reversed(list(ex.get_nodes())):
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown()


def spin_until(executor: object, predicate: Callable[[], bool], timeout: float = 5.0) -> bool:
    """Spin ``executor`` until ``predicate()`` is true or ``timeout`` [s] passes; return it."""
    deadline = time.monotonic() + timeout
    while not predicate():
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return bool(predicate())
        executor.spin_once(timeout_sec=min(0.05, remaining))
    return True


def ros_params(values: Dict[str, Any]) -> list:
    """``parameter_overrides`` from a dict."""
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in values.items()]


class ClosedLoop:
    """The loop in one executor: ``sim_bridge`` (lockstep, a spring surface at 0.02 rad,
    10000 N/m unless ``bridge`` says otherwise), ``observer`` and ``impedance_controller`` on
    simulated time, and a ``driver`` node publishing ``desired_force`` and
    ``reference_position`` (``fd_pub``, ``ref_pub``). ``bridge``, ``observer``, ``controller``:
    parameter overrides; ``namespace``: all four in it.

    The observer, controller and driver join the executor at once (``spin=False``: the
    caller adds them, e.g. after a recorder); the bridge with :meth:`start`, from when the
    lockstep simulation steps (``start=True``: at once). :meth:`destroy` removes and destroys
    all four (the ``closed_loop`` fixture does in teardown).
    """

    def __init__(self, context: object, executor: object, namespace: str = '',
                 bridge: Optional[Dict[str, Any]] = None,
                 observer: Optional[Dict[str, Any]] = None,
                 controller: Optional[Dict[str, Any]] = None, spin: bool = True,
                 start: bool = True) -> None:
        from rclpy.node import Node
        from std_msgs.msg import Float64MultiArray
        from collab_joint_force import qos
        from collab_joint_force.nodes.impedance_controller import ImpedanceControllerNode
        from collab_joint_force.nodes.observer import ObserverNode
        from collab_joint_force.nodes.sim_bridge import SimBridge
        kw: Dict[str, Any] = {'context': context}
        if namespace:
            kw['namespace'] = namespace
        self.executor = executor
        self.bridge = SimBridge(**kw, parameter_overrides=ros_params(dict(
            dict(mode='lockstep', surface_position=0.02, surface_stiffness=10000.0),
            **(bridge or {}))))
        self.obs = ObserverNode(**kw, parameter_overrides=ros_params(dict(
            use_sim_time=True, **(observer or {}))))
        self.ctl = ImpedanceControllerNode(**kw, parameter_overrides=ros_params(dict(
            use_sim_time=True, **(controller or {}))))
        self.driver = Node('fd_driver', **kw)
        self.fd_pub = self.driver.create_publisher(Float64MultiArray, 'desired_force',
                                                   qos.CONTROL_PUB)
        self.ref_pub = self.driver.create_publisher(Float64MultiArray, 'reference_position',
                                                    qos.CONTROL_PUB)
        self.nodes = (self.bridge, self.obs, self.ctl, self.driver)
        if spin:
            for node in self.nodes[1:]:
                executor.add_node(node)
            if start:
                self.start()

    def start(self) -> None:
        """The bridge joins the executor: the simulation steps from now."""
        self.executor.add_node(self.bridge)

    def stop(self) -> None:
        """The bridge leaves the executor: the simulation stops."""
        self.executor.remove_node(self.bridge)

    def drive(self, until: float, fd: Callable[[float], Optional[float]],
              ref: Callable[[float], float], each: Optional[Callable[[float], None]] = None,
              timeout: float = 60.0) -> None:
        """Spin until simulated time ``until`` [s]; at each new bridge step publish
        ``fd(t)`` (None: nothing) and ``ref(t)``, then call ``each(t)``."""
        from std_msgs.msg import Float64MultiArray
        last = [-1]

        def step() -> bool:
            if self.bridge.steps == last[0]:
                return False
            last[0] = self.bridge.steps
            t = self.bridge.plant.t
            force = fd(t)
            if force is not None:
                self.fd_pub.publish(Float64MultiArray(data=[force]))
            self.ref_pub.publish(Float64MultiArray(data=[ref(t)]))
            if each is not None:
                each(t)
            return t >= until
        assert spin_until(self.executor, step, timeout), \
            f'sim reached {self.bridge.plant.t:.3f} s of {until} s'

    def destroy(self) -> None:
        spun = set(self.executor.get_nodes())
        for node in self.nodes:
            if node in spun:
                self.executor.remove_node(node)
            node.destroy_node()


@pytest.fixture
def closed_loop(context: object, executor: object) -> Iterator[Callable[..., ClosedLoop]]:
    """``closed_loop(**kw)``: a :class:`ClosedLoop` on the test's context and executor,
    destroyed in teardown."""
    made: list = []

    def make(**kw: Any) -> ClosedLoop:
        made.append(ClosedLoop(context, executor, **kw))
        return made[-1]
    try:
        yield make
    finally:
        for loop in reversed(made):
            loop.destroy()


def spin_future(executor: object, future: object, timeout: float = 5.0) -> object:
    """Spin until ``future`` is done; return its result or fail the test."""
    assert spin_until(executor, future.done, timeout), f'future not done within {timeout} s'
    return future.result()


#: the team's real rosbag2 bags (recorded by rosbag2 itself), outside the repository
ROSBAG2 = SHARED / 'fixtures' / 'rosbag2'
ALL_ROSBAG2 = ('bag_with_topics_and_service_events', 'cdr_test', 'only_topics', 'talker')


def in_ci() -> bool:
    """CI is set (.ci/run exports CI=true): a test that cannot run there fails, never skips."""
    return os.environ.get('CI', '').strip().lower() not in ('', '0', 'false', 'no')


@pytest.fixture
def rosbag2() -> Callable[..., pathlib.Path]:
    """``rosbag2(*names)``: the folder ../shared/fixtures/rosbag2 once every named bag is in it.

    A clone of the repository alone has no ../shared: the test skips, naming each path it
    needs; with CI set it fails instead. A ../shared that lacks one of them fails too.
    """
    def need(*names: str) -> pathlib.Path:
        missing = [str(ROSBAG2 / n) for n in names if not (ROSBAG2 / n).exists()]
        if missing:
            why = (f'needs {", ".join(missing)}: the rosbag2 fixture bags of the team shared '
                   f'folder {SHARED}, next to the repository')
            if in_ci() or SHARED.is_dir():
                pytest.fail(why + (' (CI is set)' if in_ci() else ''))
            pytest.skip(why)
        return ROSBAG2
    return need
