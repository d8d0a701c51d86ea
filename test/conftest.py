"""Shared test fixtures: a ROS context per test, spin-until helpers, isolation of DDS runs."""

from __future__ import annotations

import os
import pathlib
import sys
import time
from typing import Callable, Iterator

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
    """An EventsExecutor (the package default) on the test's context."""
    from collab_joint_force.nodes.runtime import make_executor
    ex = make_executor('events', context=context)
    try:
        yield ex
    finally:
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
