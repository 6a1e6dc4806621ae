"""No orphans: a SIGKILL of the launcher (run as a user runs it, a subprocess) ends every node
it started within 2 s, and the recorder writes what it has."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vsa_shared.paths import SOURCE_ROOT
from vsa_tools.launch import die_with_parent

GONE_WITHIN_S = 2.0


def children(pid: int) -> list[int]:
    """Direct children of ``pid`` (Linux /proc)."""
    out: list[int] = []
    for task in Path(f'/proc/{pid}/task').iterdir():
        out += [int(c) for c in (task / 'children').read_text().split()]
    return out


def running(pid: int) -> bool:
    """Alive and not a zombie (an orphan's zombie waits for a reaper; it runs nothing)."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return stat.rsplit(')', 1)[1].split()[0] not in ('Z', 'X')


def wait_for(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='PR_SET_PDEATHSIG is Linux')
def test_the_parent_death_signal_survives_exec_and_python_start_up(tmp_path):
    """A middle process starts a Python child with die_with_parent (the child re-executes
    itself the way the rclpy wheels' bootstrap does) and is SIGKILLed: the child gets SIGTERM."""
    marker = tmp_path / 'child.pid'
    child = (f"import os, signal, sys, time\n"
             f"if not os.environ.get('_REEXEC'):\n"
             f"    os.environ['_REEXEC'] = '1'; os.execv(sys.executable, sys.orig_argv)\n"
             f"open({str(marker)!r}, 'w').write(str(os.getpid()))\n"
             f"time.sleep(60)\n")
    middle = (f"import signal, subprocess, sys, time\n"
              f"from vsa_tools.launch import die_with_parent\n"
              f"subprocess.Popen([sys.executable, '-c', {child!r}], preexec_fn=die_with_parent(signal.SIGTERM),"
              f" start_new_session=True)\n"
              f"time.sleep(60)\n")
    mid = subprocess.Popen([sys.executable, '-c', middle], cwd=SOURCE_ROOT)
    try:
        assert wait_for(lambda: marker.exists() and marker.read_text(), 20.0)
        pid = int(marker.read_text())
        assert running(pid)
        mid.kill()
        mid.wait()
        assert wait_for(lambda: not running(pid), GONE_WITHIN_S), f'child {pid} outlived its parent'
    finally:
        mid.kill()
    assert die_with_parent() is not None


@pytest.mark.ros
@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='/proc and PR_SET_PDEATHSIG are Linux')
def test_sigkill_of_the_launcher_leaves_no_node_and_the_recording_is_written(tmp_path, ros_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    from vsa_tools.recording import Recording
    now = [-1.0]
    clock_node = rclpy.create_node('test_orphans_clock', context=ros_context)
    clock_node.create_subscription(Clock, '/clock', lambda m: now.__setitem__(0, m.clock.sec + 1e-9 * m.clock.nanosec),
                                   10)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(clock_node)
    record = tmp_path / 'run.npz'
    launcher = subprocess.Popen([sys.executable, '-m', 'vsa_tools.launch', '--params', 'paper_case1',
                                 '--mode', 'lockstep', '--duration', '60', '--record', str(record)],
                                cwd=SOURCE_ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    logs = tmp_path / 'run_logs'
    nodes: list[int] = []
    try:
        end = time.monotonic() + 90
        while time.monotonic() < end and now[0] < 0.25:   # the loop runs (sim time advances)
            executor.spin_once(timeout_sec=0.05)
        assert now[0] >= 0.25, 'the loop did not run'
        nodes += children(launcher.pid)
        assert len(nodes) == 3, nodes
        launcher.send_signal(signal.SIGKILL)
        launcher.wait()
        t0 = time.monotonic()
        gone = wait_for(lambda: not [p for p in nodes if running(p)], GONE_WITHIN_S)
        elapsed = time.monotonic() - t0
        assert gone, f'orphans after {GONE_WITHIN_S} s: {[p for p in nodes if running(p)]} (of {nodes})'
        assert wait_for(record.exists, GONE_WITHIN_S - elapsed), \
            'no recording written; recorder log:\n' + (logs / 'vsa_recorder.log').read_text()[-3000:]
        steps = len(Recording.load(record))
        assert steps > 0
        print(f'nodes gone {elapsed:.2f} s after the SIGKILL; {steps} steps recorded')
    finally:
        executor.shutdown()
        clock_node.destroy_node()
        launcher.kill()
        for pid in nodes:                      # a failed run must not leave its nodes behind either
            if running(pid):
                os.kill(pid, signal.SIGKILL)
