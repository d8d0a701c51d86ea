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


@pytest.fixture
def shared_dir() -> pathlib.Path:
    """../shared, or a skip that names what is missing."""
    if not SHARED.is_dir():
        pytest.skip(f'team shared folder {SHARED} is missing (needed for the rosbag2 fixtures)')
    return SHARED
