"""The launcher as a user runs it (a subprocess), its failure and Ctrl-C paths, and the
`ros2 run` readiness of the install (run after scripts/env.sh, as the test command does)."""
from __future__ import annotations

import configparser
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from vsa_shared.paths import SOURCE_ROOT

STEPS_1S = 400   # 1 s / 2.5 ms


def launcher(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'vsa_tools.launch', *args], cwd=SOURCE_ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.mark.ros
def test_launcher_runs_one_second_and_records_every_step(tmp_path):
    from vsa_tools.recording import REQUIRED, Recording
    p = launcher('--params', 'paper_case1', '--duration', '1', '--record', str(tmp_path / 'run.npz'))
    out, _ = p.communicate(timeout=90)
    assert p.returncode == 0, out
    assert f'recording {tmp_path / "run.npz"}' in out and f'logs in {tmp_path / "run_logs"}' in out
    rec = Recording.load(tmp_path / 'run.npz')
    assert set(REQUIRED) <= set(rec.series)
    assert abs(len(rec) - STEPS_1S) <= 1, (len(rec), rec.meta)
    assert rec.meta['unanswered_joint_states'] == 0 and rec.meta['commands'] == STEPS_1S
    assert rec.meta['rows_without_truth'] == 0 and not np.isnan(rec['truth_f_n']).any(), rec.meta
    assert (tmp_path / 'run.csv').exists()
    from vsa_tools.bag import recording_from_bag
    assert f'bag {tmp_path / "run_bag"}' in out
    bag = recording_from_bag(tmp_path / 'run_bag')   # the table is the bag's, row for row
    for name in REQUIRED:
        np.testing.assert_array_equal(bag[name], rec[name], err_msg=name)
    assert {f.name for f in (tmp_path / 'run_logs').iterdir()} == {
        'vsa_plant_sim.log', 'vsa_controller.log', 'vsa_recorder.log'}


@pytest.mark.ros
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['ctrl-c', 'sigterm'])
def test_ctrl_c_or_sigterm_stops_every_node_cleanly_and_the_recording_is_flushed(tmp_path, signum, ros_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    now = [-1.0]
    clock_node = rclpy.create_node('test_clock', context=ros_context)
    clock_node.create_subscription(Clock, '/clock', lambda m: now.__setitem__(0, m.clock.sec + 1e-9 * m.clock.nanosec),
                                   10)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(clock_node)
    p = launcher('--params', 'paper_case2', '--mode', 'lockstep', '--record', str(tmp_path / 'r.npz'),
                 '--timeout', '60')
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and now[0] < 0.5:  # let the loop run a while (sim time)
            executor.spin_once(timeout_sec=0.05)
        assert now[0] >= 0.5, 'the loop did not run'
        ps = subprocess.run(['pgrep', '-P', str(p.pid)], capture_output=True, text=True)
        pids = [int(x) for x in ps.stdout.split()]
        assert len(pids) == 3, ps.stdout
        os.kill(p.pid, signum)
        out, _ = p.communicate(timeout=30)
    finally:
        executor.shutdown()
        clock_node.destroy_node()
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            p.wait(timeout=30)
    assert p.returncode == 128 + signum and 'interrupted' in out, out
    assert "'vsa_plant_sim': 0" in out and "'vsa_controller': 0" in out and "'vsa_recorder': 0" in out, out
    from vsa_tools.recording import Recording
    assert len(Recording.load(tmp_path / 'r.npz')) > 10
    assert all(gone(pid) for pid in pids)


@pytest.mark.ros
def test_a_failing_node_gives_a_nonzero_result(tmp_path):
    from vsa_tools.launch import run
    doc = yaml.safe_load((SOURCE_ROOT / 'config' / 'paper_case1.yaml').read_text())
    doc['vsa_plant_sim']['ros__parameters']['surface']['k_e'] = -1.0
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(doc))
    res = run(bad, duration=0.5, output_dir=tmp_path / 'logs', timeout=60)
    assert res.returncode == 1 and 'plant ended with 1' in res.message, res
    assert 'surface.k_e' in (tmp_path / 'logs' / 'vsa_plant_sim.log').read_text()


def test_a_supervisor_trip_is_reported_and_gives_exit_status_3(tmp_path):
    """A loop that trips the supervisor (here a tracking limit no run can meet) ends with the
    controller in safe mode: the launcher says so and returns 3."""
    from vsa_tools.launch import EXIT_SAFE_MODE, run
    doc = yaml.safe_load((SOURCE_ROOT / 'config' / 'paper_case1.yaml').read_text())
    doc['vsa_controller']['ros__parameters']['supervisor.max_e_p'] = 1e-9
    params = tmp_path / 'trip.yaml'
    params.write_text(yaml.safe_dump(doc))
    res = run(params, duration=0.1, output_dir=tmp_path / 'logs', timeout=120)
    assert res.returncode == EXIT_SAFE_MODE, res.message
    assert 'supervisor tripped' in res.message and 'SAFE MODE' in res.message and 'e_p' in res.message


def test_launcher_arguments_and_ready_markers():
    from vsa_controller.node import READY as CONTROLLER_READY
    from vsa_tools.launch import READY, Launch, params_path
    from vsa_tools.recorder import HEARS_PLANT, READY as RECORDER_READY
    from vsa_tools.visualizer import READY as VISUALIZER_READY
    assert READY == {'vsa_controller': CONTROLLER_READY, 'vsa_recorder': RECORDER_READY,
                     'vsa_recorder_plant': HEARS_PLANT, 'vsa_visualizer': VISUALIZER_READY}
    assert params_path('paper_case3').name == 'paper_case3.yaml'
    with pytest.raises(ValueError, match='paper_case9'):
        params_path('paper_case9')
    with pytest.raises(ValueError, match='mode'):
        Launch('paper_case1', mode='fast')
    cmd = Launch('paper_case1', mode='realtime', duration=1, gui=True).command('vsa_plant_sim')
    assert cmd[:3] == [sys.executable, '-m', 'vsa_plant_sim.node']
    assert ['-p', 'mode:=realtime'] == cmd[-6:-4] and ['-p', 'duration:=1.0'] == cmd[-4:-2]


def test_ros2_run_finds_the_installed_package_and_its_executables(monkeypatch):
    monkeypatch.setenv('AMENT_PREFIX_PATH', sys.prefix)
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    prefix = Path(get_package_prefix('vsa_control'))
    assert prefix == Path(sys.prefix)
    share = Path(get_package_share_directory('vsa_control'))
    assert (share / 'package.xml').is_file() and (share / 'config' / 'paper_case1.yaml').is_file()
    for exe in ('vsa_controller', 'vsa_plant_sim', 'vsa_launch'):
        path = prefix / 'lib' / 'vsa_control' / exe
        assert path.is_file() and os.access(path, os.X_OK), path
    pkg = ET.parse(SOURCE_ROOT / 'package.xml').getroot()
    assert pkg.get('format') == '3' and pkg.findtext('export/build_type') == 'ament_python'
    cfg = configparser.ConfigParser()
    cfg.read(SOURCE_ROOT / 'setup.cfg')
    assert cfg['develop']['script_dir'] == '$base/lib/vsa_control'
    assert cfg['install']['install_scripts'] == '$base/lib/vsa_control'


def test_realtime_runs_give_the_loop_sched_fifo_and_the_observers_a_lower_priority():
    """In a realtime run the plant and controller run SCHED_FIFO (where the launcher may ask
    for it) and the recorder at a higher nice value; lockstep asks for nothing."""
    from vsa_tools.launch import LOOP_PRIORITY, OBSERVER_NICE, scheduling
    assert scheduling('vsa_controller', False) is None
    probe = [sys.executable, '-c', 'import os; print(os.sched_getscheduler(0), os.sched_getparam(0).sched_priority, '
             'os.nice(0))']
    loop = subprocess.run(probe, capture_output=True, text=True, preexec_fn=scheduling('vsa_plant_sim', True))
    observer = subprocess.run(probe, capture_output=True, text=True, preexec_fn=scheduling('vsa_recorder', True))
    policy, prio, _ = map(int, loop.stdout.split())
    if os.geteuid() == 0:
        assert (policy, prio) == (os.SCHED_FIFO, LOOP_PRIORITY)
    _, _, nice = map(int, observer.stdout.split())
    assert nice >= min(19, os.nice(0) + OBSERVER_NICE) or os.geteuid() != 0


def test_the_controller_alone_against_an_external_plant_with_ros_args_passed_through(tmp_path):
    """vsa_launch --no-plant starts the controller (and nothing else) and hands it what
    follows --ros-args; the run ends at --timeout with status 0."""
    out = tmp_path / 'logs'
    done = subprocess.run([sys.executable, '-m', 'vsa_tools.launch', '--no-plant', '--timeout', '8', '--output-dir',
                           str(out), '--ros-args', '-p', 'K_s:=[70, 80]'], capture_output=True, text=True,
                          timeout=120, env=os.environ.copy())
    assert done.returncode == 0, done.stdout + done.stderr
    assert sorted(p.name for p in out.glob('*.log')) == ['vsa_controller.log']
    assert 'vsa_controller active' in (out / 'vsa_controller.log').read_text()
    from vsa_tools.launch import Launch
    launch = Launch('paper_case1', plant=False, output_dir=out, ros_args=['-p', 'K_s:=[70, 80]'])
    assert launch.command('vsa_controller')[-2:] == ['-p', 'K_s:=[70, 80]']
    assert launch.command('vsa_plant_sim')[-2:] == ['-p', 'K_s:=[70, 80]']   # to every node
