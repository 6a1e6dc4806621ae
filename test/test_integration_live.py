"""A live lockstep run (plant and controller as processes, recorder and test clients
in-process over DDS): a mid-run K_s change through the parameter service takes effect at
a step and keeps the adaptation state, refused values change nothing; garbage joint states
published into the running loop produce no command and leave the run unchanged."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

PARAMS = 'package://vsa_control/config/paper_case1.yaml'
EXACT = dict(rtol=1e-9, atol=1e-9)
"""The lockstep run is deterministic and DDS carries float64 exactly (test_integration_lockstep)."""


def ros_free(duration: float, switch: tuple[int, dict] | None = None):
    """The fast runner's loop (vsa_tools.fast_run), with the gains changed before step k
    when ``switch = (k, {name: value})``; returns t, tau, beta_hat, s (arrays per step)."""
    from vsa_controller.config import STRUCTURAL_DEFAULTS, build
    from vsa_controller.controller import Measurement
    from vsa_controller.gains import GAIN_NAMES, make_gains
    from vsa_plant_sim.world import World
    from vsa_tools.fast_run import CONTROLLER, PLANT, joint_order, load_params, stamp_time, world_config
    params = load_params(PARAMS)
    ctrl, gains = build({k: v for k, v in params[CONTROLLER].items() if k in GAIN_NAMES or k in STRUCTURAL_DEFAULTS})
    out = {'t': [], 'tau': [], 'beta_hat': [], 's': []}
    with World(world_config(params[PLANT])[0]) as world:
        idx = joint_order(world.joint_names, list(params[CONTROLLER]['joints']))
        state, tau_world = ctrl.initial_state(gains), np.zeros(world.n)
        for k in range(int(round(duration / ctrl.T))):
            if switch is not None and k == switch[0]:
                values = {n: v for n, v in params[CONTROLLER].items() if n in GAIN_NAMES}
                gains = make_gains({**values, **switch[1]}, ctrl.dims)
            obs = world.observe()
            t, q, qd = stamp_time(obs.t), obs.q[idx], obs.qd[idx]
            res = ctrl.step(gains, state, Measurement(t, q, qd, ctrl.force_from_wrench(q, obs.force, t)))
            for name, v in (('t', t), ('tau', res.tau), ('beta_hat', state.beta_hat), ('s', res.diagnostics.s)):
                out[name].append(v)
            state = res.state
            tau_world[idx] = res.tau
            world.step(tau_world)
    return {k: np.array(v) for k, v in out.items()}


class Probe:
    """The in-process side: a recorder node, and a client node, in one executor."""

    def __init__(self, ctx):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from vsa_tools.recorder import RecorderNode
        self.rec = RecorderNode(context=ctx)
        self.client = rclpy.create_node('test_client', context=ctx)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.rec)
        self.ex.add_node(self.client)

    def start(self, launched, duration: float):
        """The controller first; the plant once this probe hears the controller, so no step is
        missed; the probe's recorder is an observer the plant waits for too."""
        launch = launched('paper_case1', duration=duration, plant=False, observers=1)
        topics = ('/vsa_controller/state', '/effort_controller/commands')
        assert self.spin(lambda: all(self.rec.count_publishers(t) for t in topics), 20.0)
        launch.start_plant()
        return launch

    def series(self) -> dict:
        """t and the controller's tau, s, beta_hat per answered step, from its state topic
        (the recorder's bag, closed here)."""
        rec = self.rec.recording()
        return {name: rec[name] for name in ('t', 'tau', 's', 'beta_hat')}

    def commands(self) -> np.ndarray:
        """The effort commands in the recorder's (closed) bag, in arrival order."""
        from vsa_tools.bag import read_topics
        msgs = read_topics(self.rec.close_bag(), ['/effort_controller/commands'])['/effort_controller/commands']
        return np.array([m.data for m in msgs])

    def latest(self) -> float:
        keys = self.rec.state_stamps
        return max(s + 1e-9 * ns for s, ns in keys) if keys else -1.0

    def spin(self, predicate, timeout: float, every=None) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end and not predicate():
            self.ex.spin_once(timeout_sec=0.002)
            if every is not None:
                every()
        return bool(predicate())

    def finish(self, launch, timeout: float = 60.0):
        plant = launch.procs['vsa_plant_sim']
        assert self.spin(lambda: plant.poll() is not None, timeout), 'the plant did not end'
        assert plant.returncode == 0, launch.log('vsa_plant_sim')[-2000:]
        from vsa_tools.recorder import drain
        drain(self.ex, self.rec)
        return self.series()

    def close(self):
        self.ex.shutdown()
        self.client.destroy_node()
        self.rec.destroy_node()


@pytest.fixture
def probe(ros_context):
    p = Probe(ros_context)
    try:
        yield p
    finally:
        p.close()


def test_live_K_s_change_applies_at_a_step_keeps_beta_hat_and_bad_values_are_refused(probe, launched):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    # (lockstep runs at 2-3x real time here: 6 s of sim leave the parameter calls after 0.5 s
    # about 2 s of wall time, where 2 s of sim could end before the valid one landed)
    duration, new = 6.0, [20.0, 20.0]
    launch = probe.start(launched, duration)
    params = AsyncParameterClient(probe.client, 'vsa_controller')
    assert probe.spin(lambda: params.services_are_ready(), 20.0)
    assert probe.spin(lambda: probe.latest() >= 0.5, 30.0), 'the run did not start'

    def set_k_s(value):
        fut = params.set_parameters([Parameter('K_s', value=value)])
        assert probe.spin(fut.done, 10.0)
        return fut.result().results[0]
    for bad in ([-1.0, 100.0], [math.nan, 100.0], [100.0]):
        r = set_k_s(bad)
        assert not r.successful and r.reason.startswith('K_s:'), (bad, r.reason)
    t_before = probe.latest()
    assert set_k_s(new).successful
    t_after = probe.latest()
    fut = params.get_parameters(['K_s'])
    assert probe.spin(fut.done, 10.0) and list(fut.result().values[0].double_array_value) == new
    rec = probe.finish(launch)

    base = ros_free(duration)
    n = len(rec['t'])
    assert n == len(base['t'])
    k0 = int(np.searchsorted(base['t'], rec['t'][0]))
    differs = np.flatnonzero(np.any(rec['tau'] != base['tau'][k0:k0 + n], axis=1))
    assert differs.size, 'the new K_s had no effect'
    k_c = k0 + differs[0]
    t_c = base['t'][k_c]
    assert t_before < t_c <= t_after + 0.1, (t_before, t_c, t_after)  # refused values changed nothing
    switched = ros_free(duration, (k_c, {'K_s': new}))
    for name in ('tau', 's', 'beta_hat'):   # beta_hat continues: the adaptation state is kept
        np.testing.assert_allclose(rec[name], switched[name][k0:k0 + n], err_msg=name, **EXACT)
    assert np.abs(rec['tau'][differs[0]:] - base['tau'][k_c:k0 + n]).max() > 1e-3


def test_garbage_joint_states_in_a_running_loop_change_nothing(probe, launched):
    from sensor_msgs.msg import JointState
    from vsa_controller.node import QOS
    duration = 1.0
    pub = probe.client.create_publisher(JointState, '/joint_states', QOS)
    bad = [(['joint1', 'joint2'], [math.nan, -2.0], [0.0, 0.0]), (['joint1'], [1.0], [0.0]),
           (['jointA', 'jointB'], [1.0, -2.0], [0.0, 0.0]), (['joint1', 'joint2'], [1.0, -2.0], [math.inf, 0.0]),
           (['joint1', 'joint2'], [1.0], [0.0, 0.0])]
    sent, seen = [], set()

    def inject():
        # two bad messages per new state, stamped like it: the rate of a second, broken publisher
        # (a flood far above the loop rate would overrun the DDS queues of any subscriber)
        stamps = probe.rec.state_stamps - seen
        for stamp in sorted(stamps):
            seen.add(stamp)
            for _ in range(2):
                names, q, qd = bad[len(sent) % len(bad)]
                msg = JointState(name=names, position=q, velocity=qd)
                msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
                pub.publish(msg)
                sent.append(msg)
    launch = probe.start(launched, duration)
    plant = launch.procs['vsa_plant_sim']
    assert probe.spin(lambda: plant.poll() is not None, 60.0, every=inject)
    rec = probe.finish(launch)
    assert len(sent) > 600, 'garbage was published during the run'
    cmds = probe.commands()
    assert np.all(np.isfinite(cmds)) and np.all(np.abs(cmds) <= [100.0, 60.0])
    # at most one command per plant state (1 s / 2.5 ms), none for garbage; the probe may miss the
    # first one while DDS still matches its reader to the controller's writer
    assert 399 <= len(cmds) <= 400, len(cmds)
    assert len(rec['t']) >= 399, 'the state topic of (nearly) every step reached this probe'
    logs = {n: launch.log(n)[-1500:] for n in ('vsa_plant_sim', 'vsa_controller')}
    assert 'lockstep_misses 0' in logs['vsa_plant_sim'], logs
    base = ros_free(duration)
    rows = np.searchsorted(base['t'], rec['t'])          # align by stamp
    np.testing.assert_array_equal(base['t'][rows], rec['t'])
    np.testing.assert_allclose(rec['tau'], base['tau'][rows], **EXACT)
    assert 'joint state rejected' in launch.log('vsa_controller')
    assert 'lockstep_misses 0' in launch.log('vsa_plant_sim')
