"""The plant node over real DDS: lockstep stepping, timeouts, reset, bad commands,
realtime staleness, parameters, and the process entry point (exit codes, SIGINT)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import rclpy.parameter
import pytest
from numpy.testing import assert_allclose
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from plant_ros import Peer, ros_context, running_plant, stamp
from vsa_plant_sim.config import WorldConfig
from vsa_plant_sim.world import World

pytestmark = pytest.mark.ros
T = 0.0025
LONG = 5.0
"""[s] a lockstep_timeout no test waits out unless it means to."""
DISCOVERY_S = 30.0
"""[s] at most for a service to appear in the graph: seconds on a loaded CI machine (returns at once otherwise)."""


@pytest.fixture
def context():
    with ros_context() as ctx:
        yield ctx


@pytest.fixture
def peer(context):
    p = Peer(context)
    yield p
    p.close()


def test_lockstep_one_command_advances_exactly_one_period(context, peer):
    commands = [[1.0, -0.5], [2.0, 0.25]]
    with running_plant(context, lockstep_timeout=LONG) as plant:
        assert peer.spin_until(lambda: len(peer.states) == 1)
        peer.spin_for(0.2)
        assert len(peer.states) == 1 and stamp(peer.states[0]) == 0.0   # it waits for the answer
        for k, u in enumerate(commands, start=1):
            peer.send(u)
            assert peer.spin_until(lambda: len(peer.states) == k + 1)
            peer.spin_for(0.1)
            assert len(peer.states) == k + 1                            # one command, one step
            assert stamp(peer.states[-1]) == pytest.approx(k * T, abs=1e-9)
            assert peer.spin_until(lambda: peer.clock and stamp(peer.clock[-1]) == pytest.approx(k * T))
            assert_allclose(peer.states[-1].effort, u)
        assert plant.counters['lockstep_misses'] == 0
        assert peer.states[0].name == ['joint1', 'joint2']
        assert peer.truth[-1].name == ['r_f', 'r_p', 'f_n', 'f_t', 'phi', 'x', 'y', 'cmd_delay']
    # and it is the same run as the ROS-free world's, step for step
    with World(WorldConfig()) as w:
        for u in commands:
            w.step(np.array(u))
        assert_allclose(peer.states[-1].position, w.observe().q, rtol=0, atol=0)


def test_lockstep_waits_for_the_answer_and_says_so_once(context, peer):
    with running_plant(context, lockstep_timeout=0.05) as plant:
        assert peer.spin_until(lambda: len(peer.states) == 1)
        peer.send([3.0, 1.0])
        assert peer.spin_until(lambda: len(peer.states) == 2)
        peer.spin_for(0.4)
        assert len(peer.states) == 2                                     # no answer: no step
        assert plant.counters['lockstep_misses'] == 1                    # one warning per wait
        peer.send([2.0, 0.0])
        assert peer.spin_until(lambda: len(peer.states) == 3)
        assert_allclose(peer.states[2].effort, [2.0, 0.0])
        assert_allclose(np.diff([stamp(m) for m in peer.states]), T, atol=1e-9)


def test_lockstep_state_sent_again_to_a_new_controller_is_still_one_wait(context, peer):
    """A new command writer and joint-state reader (a restarted controller) get the awaited
    state once more; waiting on past lockstep_timeout after that is the same wait: one miss,
    one warning, however long the new controller takes to answer."""
    with running_plant(context, lockstep_timeout=0.1) as plant:
        assert peer.spin_until(lambda: len(peer.states) == 1)
        peer.spin_for(0.3)
        assert plant.counters['lockstep_misses'] == 1
        second = Peer(context)
        try:
            def both() -> None:
                peer.spin_for(0.01)
                second.spin_for(0.01)
            deadline = time.monotonic() + 10.0
            while not second.states and time.monotonic() < deadline:
                both()
            assert len(second.states) == 1 and stamp(second.states[0]) == 0.0     # sent again
            assert plant.counters['state_resends'] == 1
            for _ in range(20):                                    # 0.4 s more without an answer
                both()
            assert plant.counters['lockstep_misses'] == 1          # the same wait: warned once
            second.send([1.0, 0.5])
            while len(second.states) < 2 and time.monotonic() < deadline + 5.0:
                both()
            assert stamp(second.states[-1]) == pytest.approx(T, abs=1e-9)
        finally:
            second.close()


def test_lockstep_stamped_answers_only_their_own_state(context, peer):
    """A late answer to an older state is dropped and counted, never taken for the newer one,
    so a stalled controller's backlog cannot shift the loop (issue: lockstep stall)."""
    with running_plant(context, lockstep_timeout=LONG) as plant:
        assert peer.spin_until(lambda: len(peer.states) == 1)
        s0 = peer.states[0]
        peer.send_stamped([1.0, 2.0], s0)
        assert peer.spin_until(lambda: len(peer.states) == 2)
        peer.send_stamped([9.0, 9.0], s0)                                # late: answers state 0 again
        peer.spin_for(0.2)
        assert len(peer.states) == 2 and plant.counters['late_commands'] == 1
        peer.send_stamped([0.5, -0.5], peer.states[1], names=['joint2', 'joint1'])
        assert peer.spin_until(lambda: len(peer.states) == 3)
        assert_allclose(peer.states[2].effort, [-0.5, 0.5])              # by name, not by position
        assert peer.spin_until(lambda: len(peer.truth) == 3)
        assert peer.truth[2].name[-1] == 'cmd_delay' and peer.truth[2].position[-1] == 0.0
        future = JointState(name=['joint1', 'joint2'], effort=[0.0, 0.0])
        future.header.stamp.sec = 100
        peer.pub_stamped.publish(future)
        peer.spin_for(0.2)
        assert len(peer.states) == 3 and plant.counters['rejected_commands'] == 1
        assert plant.counters['lockstep_misses'] == 0


def test_realtime_applies_the_newest_stamped_command_with_its_delay(context, peer):
    """An answer acts from a period boundary after its state (delay >= 1, whole periods);
    answers more than max_command_delay periods old are never applied (zero effort)."""
    peer.ignore('/clock')
    peer.answer_stamped = lambda msg: [5.0, 1.0]
    # (the peer shares this process with the plant: on a slow machine its answers come 4-8
    # periods after their state, so the plant trusts them for 40)
    with running_plant(context, mode='realtime', max_command_delay=40.0) as plant:
        assert peer.spin_until(lambda: len(peer.truth) > 40)
        delays = np.array([m.position[-1] for m in peer.truth[5:]])
        delays = delays[np.isfinite(delays)]                             # (NaN: no fresh command)
        assert delays.size and delays.min() >= 1.0 and np.all(delays == np.round(delays))
        # (1 when the answer beats the next boundary; the distribution is bench_realtime's business)
        assert any(list(m.effort) == [5.0, 1.0] for m in peer.states[5:])
        peer.answer_stamped = None
        n = len(peer.states)
        assert peer.spin_until(lambda: len(peer.states) > n + 5 and list(peer.states[-1].effort) == [0.0, 0.0])
        assert plant.counters['stale_steps'] >= 1
        zero = stamp(peer.states[-1])
        assert peer.spin_until(lambda: any(stamp(m) == zero for m in peer.truth))
        assert np.isnan(next(m for m in peer.truth if stamp(m) == zero).position[-1])   # no command acted


def test_realtime_scheduled_command_acts_from_its_boundary_never_earlier(context, peer):
    """command_input 'scheduled': an answer computed for a delay of D periods acts from the
    boundary t_s + D T (later only when it came after it: a missed schedule, counted), never
    from the first boundary after it arrived as a stamped one would; the effort carries the
    answered state's index, so the applied command names its own state."""
    # The peer shares this process (and its GIL) with the plant: on a slow or loaded machine
    # its answers come 4-8 periods after their state (measured), so the schedule leaves them
    # D = 12 periods and the plant trusts a command for 40; it does not read /clock,
    # and the count waited for is of periods some command acted in, however long that takes.
    D = 12
    peer.ignore('/clock')
    peer.answer_scheduled = lambda msg: ([round(stamp(msg) / T) % 1000 / 100.0, 0.0], D * 1_000_000_000 // 400)
    with running_plant(context, mode='realtime', command_input='scheduled', max_command_delay=40.0) as plant:
        def acted() -> list[tuple[int, float]]:
            """(j, delay) of the ground truth rows whose period a command acted in, from period
            D + 10 on (the first answer acts at once: it starts the clock, docs/architecture.md)."""
            rows = ((round(stamp(m) / T), m.position[-1]) for m in peer.truth)
            return [(j, d) for j, d in rows if j > D + 10 and np.isfinite(d)]
        assert peer.spin_until(lambda: len(acted()) > 150, timeout=60.0)
        by_stamp = {round(stamp(m) / T): m for m in peer.states}
        delays = []
        for j, d in acted():
            if j not in by_stamp:
                continue
            delays.append(d)
            # state j reports the effort and delay of the period before it, [t_j-1, t_j): the
            # answer to state j - 1 - d
            assert by_stamp[j].effort[0] == pytest.approx((j - 1 - round(d)) % 1000 / 100.0), (j, d)
        delays = np.array(delays)
        assert delays.size > 100 and delays.min() >= D                # never before its boundary
        assert np.any(delays == D)                                    # from the boundary itself when on time
        if np.any(delays > D):                                          # late ones were counted
            assert plant.counters['missed_schedules'] > 0
        assert plant.counters['rejected_commands'] == 0


def test_scheduled_commands_that_cannot_act_are_rejected(context, peer):
    """More than one point, a delay beyond max_command_delay or a wrong joint set: rejected,
    counted, never applied; a due one in lockstep steps the plant like a stamped answer."""
    with running_plant(context, command_input='scheduled', lockstep_timeout=LONG, max_command_delay=4.0) as plant:
        assert peer.spin_until(lambda: len(peer.states) == 1)
        s0 = peer.states[0]
        peer.send_scheduled([1.0, 1.0], s0, 0, points=2)
        peer.send_scheduled([1.0, 1.0], s0, 5 * 2_500_000)
        peer.send_scheduled([1.0], s0, 0)
        assert peer.spin_until(lambda: plant.counters['rejected_commands'] == 3)
        peer.spin_for(0.2)
        assert len(peer.states) == 1                                   # none was an answer
        peer.send_scheduled([2.0, -1.0], s0, 0)
        assert peer.spin_until(lambda: len(peer.states) == 2)
        assert_allclose(peer.states[1].effort, [2.0, -1.0])


def test_injected_faults_drop_the_wrench_in_the_gap_and_change_the_stiffness(context, peer):
    """fault.wrench_gap: no wrench for states in [start, start + length); fault.stiffness_jump:
    the true k_e changes at its time (the contact force jumps with it)."""
    gap = [4 * T, 3 * T]
    with running_plant(context, lockstep_timeout=LONG, **{'fault.wrench_gap': gap,
                                                          'fault.stiffness_jump': [8 * T, 20000.0]}) as plant:
        peer.answer = lambda msg: [0.0, 0.0]
        assert peer.spin_until(lambda: len(peer.states) >= 12)
        peer.spin_for(0.1)
        wrench_t = {round(stamp(m) / T) for m in peer.wrench}
        assert {4, 5, 6}.isdisjoint(wrench_t) and {0, 1, 2, 3, 7, 8, 9} <= wrench_t
        assert plant.world.config.surface.k_e == 20000.0
        f_n = {round(stamp(m) / T): m.position[2] for m in peer.truth}
        assert abs(f_n[10]) > 2.0 * abs(f_n[7])


def test_reset_returns_the_initial_state(context, peer):
    with running_plant(context, lockstep_timeout=LONG) as plant:
        assert peer.spin_until(lambda: len(peer.states) == 1)
        initial = peer.states[0]
        peer.answer = lambda msg: [20.0, 10.0]
        peer.send([20.0, 10.0])
        assert peer.spin_until(lambda: len(peer.states) >= 30)
        assert np.max(np.abs(np.subtract(peer.states[-1].position, initial.position))) > 1e-4
        client = peer.node.create_client(Trigger, 'vsa_plant_sim/reset')
        assert client.wait_for_service(timeout_sec=DISCOVERY_S)
        future = client.call_async(Trigger.Request())
        peer.answer = None
        assert peer.spin_until(future.done) and future.result().success
        assert peer.spin_until(lambda: stamp(peer.states[-1]) < 10 * T)
        after = next(m for m in reversed(peer.states) if stamp(m) == 0.0)
        assert_allclose(after.position, initial.position, atol=1e-12)
        assert_allclose(after.velocity, 0.0, atol=1e-12)
        assert_allclose(after.effort, 0.0)
        assert plant.world.t < 10 * T


def test_malformed_command_is_rejected_and_is_not_an_answer(context, peer):
    with running_plant(context, lockstep_timeout=0.1) as plant:
        assert peer.spin_until(lambda: len(peer.states) == 1)
        peer.send([4.0, -2.0])
        assert peer.spin_until(lambda: len(peer.states) == 2)
        peer.send([1.0, 2.0, 3.0])
        peer.send([float('nan'), 0.0])
        peer.spin_for(0.3)
        assert len(peer.states) == 2                                    # not an answer: still waiting
        assert plant.counters['rejected_commands'] == 2
        assert plant.counters['lockstep_misses'] == 1
        peer.send([1.0, 1.0])
        assert peer.spin_until(lambda: len(peer.states) == 3)
        assert_allclose(peer.states[2].effort, [1.0, 1.0])


def test_realtime_stale_or_malformed_command_goes_to_zero_effort(context, peer):
    peer.ignore('/clock')
    with running_plant(context, mode='realtime', command_timeout=0.05) as plant:
        def fresh():
            peer.send([5.0, 1.0])
            return len(peer.states) > 20 and list(peer.states[-1].effort) == [5.0, 1.0]
        assert peer.spin_until(fresh)
        peer.send([5.0, 1.0, 0.0])
        n = len(peer.states)
        assert peer.spin_until(lambda: len(peer.states) > n and list(peer.states[-1].effort) == [0.0, 0.0],
                               timeout=2.0)
        assert plant.counters['rejected_commands'] == 1
        ts = [stamp(m) for m in peer.states]
        assert_allclose(np.diff(ts), T, atol=1e-9)                      # sim time in steps of T


def test_realtime_stale_periods_damp_the_joints_at_the_published_velocity(context, peer):
    """With stale_damping b_s, a period without a fresh command (the controller silent for
    more than max_command_delay periods) holds tau = -b_s q' of the state just published,
    clipped to the effort limits; a fresh command takes over again."""
    b_s = 20.0
    peer.ignore('/clock')
    # (the peer shares this process with the plant: on a slow machine its answers come 4-8
    # periods after their state, so the plant trusts them for 16)
    with running_plant(context, mode='realtime', command_input='stamped', stale_damping=b_s,
                       max_command_delay=16.0) as plant:
        peer.answer_stamped = lambda msg: [3.0, 1.0]
        assert peer.spin_until(lambda: len(peer.states) > 40)
        peer.answer_stamped = None                                      # the controller goes silent
        n = len(peer.states)
        assert peer.spin_until(lambda: len(peer.states) > n + 60)
        limits = plant.world.effort_limits
        damped = []
        for before, after in zip(peer.states[n:], peer.states[n + 1:]):
            if list(after.effort) != [3.0, 1.0]:                        # held up to 16 periods, then stale
                expected = np.clip(-b_s * np.asarray(before.velocity), -limits, limits)
                assert_allclose(after.effort, expected, rtol=0, atol=0)
                damped.append(after.effort)
        assert len(damped) >= 30 and plant.counters['stale_steps'] >= len(damped)
        assert np.max(np.abs(damped)) > 1e-3                            # not zero effort
        peer.answer_stamped = lambda msg: [3.0, 1.0]
        assert peer.spin_until(lambda: list(peer.states[-1].effort) == [3.0, 1.0], timeout=5.0)


def test_joints_parameter_orders_commands_and_states(context, peer):
    with running_plant(context, joints=['joint2', 'joint1'], lockstep_timeout=LONG):
        assert peer.spin_until(lambda: len(peer.states) == 1)
        peer.send([7.0, -3.0])
        assert peer.spin_until(lambda: len(peer.states) == 2)
        assert peer.states[1].name == ['joint2', 'joint1']
        assert_allclose(peer.states[1].effort, [7.0, -3.0])
    with World(WorldConfig()) as w:
        w.step(np.array([-3.0, 7.0]))
        assert_allclose(peer.states[1].position, w.observe().q[::-1], rtol=0, atol=0)


@pytest.mark.parametrize('params, field', [({'mode': 'fast'}, 'mode'),
                                           ({'joints': ['joint1', 'elbow']}, 'joints'),
                                           ({'surface.k_e': -1.0}, 'surface.k_e'),
                                           ({'lockstep_timeout': 0.0}, 'lockstep_timeout')])
def test_bad_parameters_are_refused_with_their_name(context, params, field):
    with pytest.raises(ValueError, match=field.replace('.', r'\.')):
        with running_plant(context, **params):
            pass


def run_node(*ros_args: str, timeout: float = 60.0, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'vsa_plant_sim.node', '--ros-args', *ros_args],
                          capture_output=True, text=True, timeout=timeout, env=os.environ.copy(), **kw)


def test_process_runs_a_params_file_for_its_duration_and_exits_0(tmp_path):
    params = tmp_path / 'plant.yaml'
    params.write_text(textwrap.dedent('''\
        vsa_plant_sim:
          ros__parameters:
            mode: realtime
            duration: 0.01
            start_timeout: 0.2
            surface.k_e: 2500
            contact_model: pybullet
        '''))
    done = run_node('--params-file', str(params))
    assert done.returncode == 0, done.stderr
    assert 'duration 0.01 s reached' in done.stderr + done.stdout
    assert 'steps 4,' in done.stderr + done.stdout   # 0.01 s = 4 steps, zero effort: nobody answered
    bad = run_node('-p', 'contact_model:=magic')
    assert bad.returncode == 1 and 'contact_model' in bad.stderr


def test_sigint_ends_the_process_cleanly(context, peer):
    proc = subprocess.Popen([sys.executable, '-m', 'vsa_plant_sim.node', '--ros-args', '-p', 'mode:=realtime'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    try:
        assert peer.spin_until(lambda: len(peer.states) > 10, timeout=30.0)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20.0)
        assert proc.returncode == 0, err
        assert 'stopped at t =' in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


CONTRACT_PARAMETERS = [
    'robot_description_file', 'joints', 'tool_frame', 'mode', 'control_period', 'physics_steps_per_control',
    'lockstep_timeout', 'command_timeout', 'start_timeout', 'duration', 'gravity', 'gui', 'contact_model',
    'surface.phi_mean', 'surface.phi_amplitude', 'surface.phi_omega', 'surface.center', 'surface.k_e',
    'surface.mu', 'surface.r_fe', 'surface.damping', 'surface.friction_velocity_eps', 'initial.r_f',
    'initial.r_p', 'initial.q_guess', 'inertia_scale', 'joint_viscous_friction', 'joint_coulomb_friction',
    'disturbance.amplitude', 'disturbance.frequency', 'noise.qd_std', 'noise.qd_bias', 'noise.force_std',
    'noise.force_bias', 'noise.seed']
"""The names the scenario YAML and the launcher rely on."""


def test_declares_the_contract_parameters_with_descriptions(context):
    with running_plant(context, start_timeout=0.0) as plant:
        descriptors = plant.describe_parameters(CONTRACT_PARAMETERS)
        assert all(d.description for d in descriptors)
        read_only = {d.name for d in descriptors if d.read_only}
        assert {'robot_description_file', 'joints', 'mode', 'control_period', 'contact_model'} <= read_only
        assert 'lockstep_timeout' not in read_only
        assert plant.get_parameter('surface.k_e').value == 5000.0
        assert plant.get_parameter('joints').value == ['joint1', 'joint2']
        result = plant.set_parameters([rclpy.parameter.Parameter('lockstep_timeout', value=-1.0)])[0]
        assert not result.successful and 'lockstep_timeout' in result.reason


def test_diagnostics_are_stamped_with_sim_time_and_levelled_over_the_last_second(context, peer):
    """/diagnostics: the stamp is the plant's sim time; a rejected command makes that second
    WARN, and the next second without events is OK again (not a running total)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    diags: list = []
    peer.node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
    with running_plant(context, lockstep_timeout=LONG) as plant:
        peer.answer = lambda msg: [0.0, 0.0]
        assert peer.spin_until(lambda: len(peer.states) == 1)
        peer.send([0.0, 0.0])
        peer.send([1.0, 2.0, 3.0])                                      # rejected
        assert peer.spin_until(lambda: any(d.status[0].level == DiagnosticStatus.WARN for d in diags), 3.0)
        warn = next(d for d in diags if d.status[0].level == DiagnosticStatus.WARN)
        assert abs(stamp(warn) - plant.world.t) < 5.0 and stamp(warn) < 1e6   # sim time, not the wall clock
        n = len(diags)
        assert peer.spin_until(lambda: len(diags) > n and diags[-1].status[0].level == DiagnosticStatus.OK, 4.0)
        values = {kv.key: kv.value for kv in diags[-1].status[0].values}
        assert values['rejected_commands'] == '1' and values['rejected_last_s'] == '0'


def test_state_goes_out_as_cdr_bytes_and_the_ground_truth_only_to_its_readers(context, peer):
    """The per-period messages are published as bytes (the middleware agreed with the
    encoders), read back as the same messages; ~/ground_truth is not sent while nobody reads
    it, and a reader that matches mid-run gets it from the next look on."""
    from vsa_plant_sim.node import READERS_CHECK_S, STATE_QOS
    for sub in [s for s in peer.node.subscriptions if s.topic_name.endswith('ground_truth')]:
        peer.node.destroy_subscription(sub)
    with running_plant(context, lockstep_timeout=LONG) as plant:
        assert plant._out.raw
        peer.answer = lambda msg: [0.5, -0.25]
        assert peer.spin_until(lambda: len(peer.states) > 20)
        assert not plant._truth_read and not peer.truth
        late: list = []
        peer.node.create_subscription(JointState, 'vsa_plant_sim/ground_truth', late.append, STATE_QOS)
        t_join = plant.world.t
        assert peer.spin_until(lambda: len(late) > 5, timeout=10.0)
        assert stamp(late[0]) > t_join and stamp(late[0]) <= t_join + READERS_CHECK_S + 2.0
        assert late[-1].name == ['r_f', 'r_p', 'f_n', 'f_t', 'phi', 'x', 'y', 'cmd_delay']
        assert np.isnan(late[-1].position[-1])        # cmd_delay: the commands are unstamped
        assert late[-1].velocity.tolist() == [] and late[-1].effort.tolist() == []
        assert_allclose(peer.states[-1].effort, [0.5, -0.25])
        assert peer.wrench and peer.wrench[-1].header.frame_id == 'tool'
