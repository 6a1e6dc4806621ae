"""Shared fixtures for the tests that talk ROS (keep generic and small).

ROS tests use the runner's ROS_DOMAIN_ID (scripts/run_tests.sh picks a private one).
"""
from __future__ import annotations

import time
from typing import Callable, Iterator

import pytest


@pytest.fixture
def ros_context() -> Iterator[object]:
    """A fresh, initialised rclpy Context, shut down afterwards whatever happens."""
    from plant_ros import ros_context as context
    with context() as ctx:
        yield ctx


@pytest.fixture
def spin_until() -> Callable[..., bool]:
    """spin_until(executor, predicate, timeout=10.0) -> whether predicate() came true."""
    def spin(executor, predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            executor.spin_once(timeout_sec=0.01)
        return bool(predicate())
    return spin


@pytest.fixture
def launched(tmp_path) -> Iterator[Callable[..., object]]:
    """launched(params, **Launch kwargs): a started vsa_tools.launch.Launch, logs under
    tmp_path; every launch is stopped (SIGINT, then SIGKILL) at teardown."""
    from vsa_tools.launch import Launch
    started: list[Launch] = []

    def start(params: str = 'paper_case1', **kwargs) -> Launch:
        kwargs.setdefault('output_dir', tmp_path / f'logs{len(started)}')
        launch = Launch(params, **kwargs)
        started.append(launch)
        launch.start()
        return launch
    try:
        yield start
    finally:
        for launch in started:
            launch.stop()
