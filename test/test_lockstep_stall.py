"""A lockstep run whose controller is stopped for 1 s (SIGSTOP) mid-run recovers by itself:
the plant waits for the answer to its own state (stamped commands never answer a newer
state), so the run stays equal to the ROS-free fast runner step for step."""
from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

DURATION = 2.0
"""[s] sim: the stall starts at 0.1 s; at 2-3x real time the rest of the run takes most of
a second of wall time."""
STALL = 1.0
"""[s] wall: twice the plant's lockstep_timeout, so the plant's wait is long enough to be reported."""


class ClockProbe:
    """A /clock listener, started before the launch so it is matched before the loop runs."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('stall_probe', context=self.ctx)
        self.seen = 0.0
        self.node.create_subscription(Clock, '/clock', self._on_clock, 10)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def _on_clock(self, m) -> None:
        self.seen = m.clock.sec + 1e-9 * m.clock.nanosec

    def wait_for(self, t: float, timeout: float = 60.0) -> bool:
        """Spin until the plant's sim time reaches t (the loop is running)."""
        end = time.monotonic() + timeout
        while self.seen < t and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)
        return self.seen >= t

    def drain(self, seconds: float) -> float:
        """Spin for ``seconds`` of wall time (the /clock messages queued so far are taken);
        the newest sim time heard."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)
        return self.seen

    def close(self) -> None:
        import rclpy
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


PERIOD = 0.0025
"""[s] the control period of paper_case1."""
DRAIN = 0.2
"""[s] wall: the probe takes its queued /clock messages this long after the stop."""
ATTEMPTS = 3
"""Launches tried until the stop lands inside the loop: on a loaded machine the /clock probe
can hear 0.1 s so late that the plant has already reached the end (then the run is done
again; the verdict is only ever drawn from a run whose stall was inside the loop)."""


def _stalled_run(tmp_path):
    """One lockstep run with the controller stopped STALL s once the loop runs; the Launch,
    and whether the plant was still before its end when the controller was stopped."""
    from vsa_tools.launch import Launch
    launch = Launch('paper_case1', 'lockstep', DURATION, tmp_path / 'stall.npz', output_dir=tmp_path / 'logs',
                    stop_timeout=30.0)
    probe = ClockProbe()
    try:
        launch.start()
        ctrl, plant = launch.procs['vsa_controller'], launch.procs['vsa_plant_sim']
        assert probe.wait_for(0.1), 'the loop did not start'
        os.kill(ctrl.pid, signal.SIGSTOP)
        # Where the plant is: with the controller stopped it can advance one period at most,
        # and a probe that heard 0.1 s late has the rest of /clock queued. Inside the loop
        # means the plant is still short of its end, so it is waiting for the stopped
        # controller (not a log line the plant may not have written out yet).
        heard = probe.drain(DRAIN)
        inside = plant.poll() is None and heard < DURATION - 2 * PERIOD
        time.sleep(STALL - DRAIN)
        os.kill(ctrl.pid, signal.SIGCONT)
        end = time.monotonic() + 120.0
        while plant.poll() is None and time.monotonic() < end:
            time.sleep(0.05)
        assert plant.returncode == 0, launch.log('vsa_plant_sim')[-2000:]
    finally:
        launch.stop()
        probe.close()
    return launch, inside


def test_a_stalled_controller_loses_nothing_and_the_run_equals_the_fast_runner(tmp_path):
    from vsa_tools.fast_run import run_scenario
    from vsa_tools.recording import Recording
    for attempt in range(ATTEMPTS):
        out = tmp_path / f'attempt{attempt}'
        launch, inside = _stalled_run(out)
        if inside:
            break
    assert inside, f'in {ATTEMPTS} runs the stop never came before the run ended'
    plant_log = launch.log('vsa_plant_sim')
    assert 'waiting for the controller' in plant_log, 'the stall happened inside the loop'
    assert 'late_commands 0' in plant_log and 'rejected_commands 0' in plant_log
    rec = Recording.load(out / 'stall.npz')
    fast = run_scenario('package://vsa_control/config/paper_case1.yaml', DURATION)
    assert len(rec) == len(fast) == round(DURATION / 0.0025)
    np.testing.assert_array_equal(rec['t'], fast['t'])
    for name in ('q', 'qd', 'f_n', 'tau', 'e_f', 'beta_hat', 'truth_f_n'):
        np.testing.assert_allclose(rec[name], fast[name], rtol=1e-9, atol=1e-9, err_msg=name)
