"""Fault tests of the loop's processes: SIGKILL of either node in a running lockstep loop,
then a fresh one in its place (as a supervisor such as systemd or ros2 launch's respawn
would start it). The survivor must neither crash nor crawl, and the loop must run again
with the new process: the controller says that the plant is silent and then that it is
back, and answers the new plant from its first state; the plant waits, without
stepping, for a new controller and then runs to its end. Each test takes 15-30 s."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vsa_shared.paths import SOURCE_ROOT
from vsa_tools.launch import params_path

pytestmark = pytest.mark.ros
STARTUP_S = 90.0
"""[s] at most for a node process to start and the loop to run (a loaded CI machine)."""


def start(module: str, log: Path, *params: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED='1',
               PYTHONPATH=os.pathsep.join(filter(None, [str(SOURCE_ROOT), os.environ.get('PYTHONPATH')])))
    return subprocess.Popen([sys.executable, '-m', module, '--ros-args', '--params-file',
                             str(params_path('paper_case1')), *[a for p in params for a in ('-p', p)]],
                            cwd=SOURCE_ROOT, env=env, stdout=log.open('w'), stderr=subprocess.STDOUT)


def logs(tmp_path: Path) -> str:
    """The tails of every node log of the test (for a failure's message)."""
    return '\n'.join(f'--- {log.name}\n{log.read_text()[-2500:]}' for log in sorted(tmp_path.glob('*.log')))


def stop(proc: subprocess.Popen) -> int | None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            return proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


class SimClock:
    """The loop's /clock as the test hears it ([s]; -1 before any)."""

    def __init__(self, context) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock
        self.now = -1.0
        self.node = rclpy.create_node('test_restart_clock', context=context)
        self.sub = self.node.create_subscription(Clock, '/clock', self._on, 100)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def _on(self, msg) -> None:
        self.now = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def spin_until(self, predicate, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end and not predicate():
            self.executor.spin_once(timeout_sec=0.05)
        return bool(predicate())

    def matched(self) -> bool:
        """Whether a /clock writer (the plant's) is matched with our reader: from then on no
        tick of the loop is missed. A short lockstep run can end before discovery between the
        plant and this reader is done (seen on a loaded machine: the whole run, never a tick)."""
        return self.sub.get_publisher_count() > 0

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def clock(ros_context):
    c = SimClock(ros_context)
    yield c
    c.close()


def test_the_plant_killed_and_restarted_the_controller_resumes_by_itself(tmp_path, clock):
    controller = start('vsa_controller.node', tmp_path / 'controller.log', 'silent_plant_timeout:=0.5')
    plant = start('vsa_plant_sim.node', tmp_path / 'plant.log', 'duration:=60.0')
    second = None
    try:
        assert clock.spin_until(lambda: clock.now >= 0.25, STARTUP_S), 'the loop did not run\n' + logs(tmp_path)
        plant.send_signal(signal.SIGKILL)
        plant.wait()
        clock.spin_for(1.5)                                     # > silent_plant_timeout
        assert controller.poll() is None, (tmp_path / 'controller.log').read_text()[-3000:]
        clock.now = -1.0
        second = start('vsa_plant_sim.node', tmp_path / 'plant2.log', 'duration:=0.5')
        assert second.wait(timeout=STARTUP_S) == 0, (tmp_path / 'plant2.log').read_text()[-3000:]
        assert controller.poll() is None
        log = (tmp_path / 'plant2.log').read_text()
        assert 'duration 0.5 s reached' in log and 'steps 200,' in log, log[-3000:]   # every state answered
        # (its state 0 may wait about a second: the controller's command writers discover the
        # new plant's readers after its readers found them, and DDS delivers an answer written
        # in between only on the writers' repair)
    finally:
        code = stop(controller)
        stop(plant)
        if second is not None:
            stop(second)
    out = (tmp_path / 'controller.log').read_text()
    silent = out.index('the plant is silent')              # once per silence, and back each time
    assert out.index('the plant is back') > silent, out[-3000:]
    assert out.count('the plant is back') >= out.count('the plant is silent') - 1, out[-3000:]
    assert 'Traceback' not in out and code in (0, 3), (code, out[-3000:])


def test_the_controller_killed_and_restarted_the_plant_waits_then_runs_to_its_end(tmp_path, clock):
    plant = start('vsa_plant_sim.node', tmp_path / 'plant.log', 'duration:=2.0', 'lockstep_timeout:=0.3')
    controller = second = None
    try:
        # the plant waits for the controller before its first step: with our reader matched
        # first, the controller's kill lands inside the run
        assert clock.spin_until(clock.matched, STARTUP_S), 'no /clock writer\n' + logs(tmp_path)
        controller = start('vsa_controller.node', tmp_path / 'controller.log')
        assert clock.spin_until(lambda: clock.now >= 0.25, STARTUP_S), 'the loop did not run\n' + logs(tmp_path)
        controller.send_signal(signal.SIGKILL)
        controller.wait()
        clock.spin_for(0.5)
        held = clock.now
        clock.spin_for(1.5)                                     # several lockstep_timeouts
        assert clock.now == held, f'the plant stepped without a controller: {held} -> {clock.now} s'
        assert plant.poll() is None, (tmp_path / 'plant.log').read_text()[-3000:]
        second = start('vsa_controller.node', tmp_path / 'controller2.log')
        assert plant.wait(timeout=STARTUP_S) == 0, (tmp_path / 'plant.log').read_text()[-3000:]
    finally:
        stop(plant)
        if controller is not None:
            stop(controller)
        if second is not None:
            stop(second)
    log = (tmp_path / 'plant.log').read_text()
    assert 'duration 2.0 s reached' in log, log[-3000:]
    assert log.count('waiting for the controller') == 1, log[-3000:]   # said once, no crawl
    assert log.count('goes out again') == 1, log[-3000:]       # the state the new controller never saw
    assert 'Traceback' not in log
