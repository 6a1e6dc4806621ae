"""Both nodes shut down cleanly (exit 0, no traceback) however many SIGINT/SIGTERM arrive,
also while they are already shutting down (as under `ros2 launch` and a terminal's Ctrl-C)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.ros

READY = {'vsa_controller.node': 'vsa_controller ready', 'vsa_plant_sim.node': 'realtime plant'}
ARGS = {'vsa_controller.node': [], 'vsa_plant_sim.node': ['-p', 'mode:=realtime', '-p', 'start_timeout:=0.0']}


@pytest.mark.parametrize('module', sorted(READY))
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_a_storm_of_signals_ends_the_node_with_0_and_no_traceback(tmp_path, module, signum):
    log = tmp_path / 'node.log'
    with open(log, 'w') as out:
        proc = subprocess.Popen([sys.executable, '-m', module, '--ros-args', *ARGS[module]], stdout=out,
                                stderr=subprocess.STDOUT, env=os.environ.copy())
    try:
        end = time.monotonic() + 60.0
        while READY[module] not in log.read_text() and time.monotonic() < end and proc.poll() is None:
            time.sleep(0.05)
        assert READY[module] in log.read_text(), log.read_text()
        time.sleep(0.3)
        for _ in range(20):                 # keeps coming while the node shuts down
            if proc.poll() is not None:
                break
            proc.send_signal(signum)
            time.sleep(0.01)
        assert proc.wait(timeout=30.0) == 0, log.read_text()[-3000:]
        text = log.read_text()
        assert 'Traceback' not in text and 'KeyboardInterrupt' not in text, text[-3000:]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
