"""A lockstep run of paper_case1 (with the recorder) in which one node is stopped (SIGSTOP)
for a while once the loop runs, then continued: the scaffolding of the stall tests.

The probe that tells where the loop is reads the plant's joint states (their stamps are the
sim time) and its ground truth, and the plant is told to wait for it as for an observer:
the loop takes its first step only once the probe is matched, so the probe hears the loop
from state 0 on. (A bare /clock listener is not waited for: on a loaded machine it was
matched so late that a short run had ended before it heard a tick.)"""
from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path

PERIOD = 0.0025
"""[s] the control period of paper_case1."""
DRAIN = 0.05
"""[s] wall: the probe takes the joint states queued so far this long (after the stop, after the stall)."""
PROBE_DEPTH = 10
"""The probe's reliable history (see LoopProbe)."""
ATTEMPTS = 3
"""Launches tried until the stop lands inside the loop (a probe that hears late can find the
plant at its end; the verdict is only ever drawn from a run whose stall was inside it)."""


class LoopProbe:
    """The sim time of the newest joint state heard ([s]; -1 before any), in its own context."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import JointState
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('stall_probe', context=self.ctx)
        self.seen = -1.0
        # Shallow: the probe is not spun while it waits out a stall, and a reliable reader
        # that leaves a deep history unread slowed the loop 4-7x here (depth 2000: 60-120
        # periods in 0.45 s, depth 10: 460; the newest stamp is all the probe needs).
        qos = QoSProfile(depth=PROBE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(JointState, 'joint_states', self._on_state, qos)
        self.node.create_subscription(JointState, 'vsa_plant_sim/ground_truth', lambda _m: None, qos)
        # (and the wrench: the plant counts an observer on its wrench, joint states and ground
        # truth alike; without it the plant waited out its 30 s start timeout in every run)
        self.node.create_subscription(WrenchStamped, 'ft_sensor/wrench', lambda _m: None, qos)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def _on_state(self, m) -> None:
        self.seen = max(self.seen, m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)

    def wait_for(self, t: float, alive, timeout: float = 90.0) -> bool:
        """Spin until the loop's sim time reaches t; False if ``alive()`` turns false first."""
        end = time.monotonic() + timeout
        while self.seen < t and time.monotonic() < end and alive():
            self.ex.spin_once(timeout_sec=0.01)
        return self.seen >= t

    def drain(self, seconds: float) -> float:
        """Spin for ``seconds`` of wall time; the newest sim time heard."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)
        return self.seen

    def close(self) -> None:
        import rclpy
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@dataclass
class StoppedRun:
    launch: object
    """The vsa_tools.launch.Launch of the run (stopped; its logs readable)."""
    record: Path
    stopped_at: float
    """[s] sim: the newest state heard just after the stop."""
    resumed_at: float
    """[s] sim: the newest state heard at the end of the stall."""
    inside: bool
    """Whether the stop came before the plant's end (the plant still short of it)."""


def stopped_run(tmp_path: Path, node: str, stall: float, duration: float, at: float = 0.1) -> StoppedRun:
    """Up to ATTEMPTS lockstep runs of ``duration`` [s] sim, ``node`` stopped for ``stall``
    wall seconds once the loop passed ``at`` [s]: the first run whose stop was inside the
    loop (else the last). Every run's plant must end with exit code 0."""
    from vsa_tools.launch import Launch
    for attempt in range(ATTEMPTS):
        out = tmp_path / f'attempt{attempt}'
        launch = Launch('paper_case1', 'lockstep', duration, out / 'run.npz', output_dir=out / 'logs',
                        stop_timeout=30.0, observers=2)      # the recorder and the probe
        probe = LoopProbe()
        try:
            launch.start()
            target, plant = launch.procs[node], launch.procs['vsa_plant_sim']
            running = probe.wait_for(at, lambda: plant.poll() is None)
            os.kill(target.pid, signal.SIGSTOP)
            stopped_at = probe.drain(DRAIN)
            inside = running and plant.poll() is None and stopped_at < duration - 2 * PERIOD
            time.sleep(max(0.0, stall - 2 * DRAIN))
            resumed_at = probe.drain(DRAIN)
            os.kill(target.pid, signal.SIGCONT)
            end = time.monotonic() + 120.0
            while plant.poll() is None and time.monotonic() < end:
                time.sleep(0.05)
            assert plant.returncode == 0, launch.log('vsa_plant_sim')[-2000:]
        finally:
            launch.stop()
            probe.close()
        if inside:
            break
    return StoppedRun(launch, out / 'run.npz', stopped_at, resumed_at, inside)
