"""A recorder that stalls does not lose rows: stopped for 0.5 s (SIGSTOP) in the middle of
a lockstep run (the loop does not wait for it and runs on at 2-3x real time, some 300-500
periods), it records every period once it runs again, because the loop's writers keep a
backlog of STATE_DEPTH periods for a reliable reader that lags (the plant's state topics,
the controller's commands and diagnostics). With the former depth of 100 such a stall lost
the periods beyond it (a recorder busy for a moment at a run's start lost 41 in one CI run)."""
from __future__ import annotations

import os
import signal
import time

import pytest
from test_lockstep_stall import ClockProbe

pytestmark = pytest.mark.ros

DURATION = 2.0
STALL = 0.5
"""[s] wall: at 2-3x real time the loop runs 400-600 periods meanwhile, beyond the old depth."""


def test_a_stalled_recorder_records_every_period(tmp_path):
    from vsa_plant_sim.node import STATE_QOS
    from vsa_tools.launch import Launch
    from vsa_tools.recording import Recording
    launch = Launch('paper_case1', 'lockstep', DURATION, tmp_path / 'run.npz', output_dir=tmp_path / 'logs',
                    stop_timeout=30.0)
    probe = ClockProbe()
    try:
        launch.start()
        recorder, plant = launch.procs['vsa_recorder'], launch.procs['vsa_plant_sim']
        assert probe.wait_for(0.1), 'the loop did not start'
        os.kill(recorder.pid, signal.SIGSTOP)
        stopped_at = probe.drain(0.05)
        time.sleep(STALL)
        ran_on = probe.drain(0.05) - stopped_at
        os.kill(recorder.pid, signal.SIGCONT)
        end = time.monotonic() + 120.0
        while plant.poll() is None and time.monotonic() < end:
            time.sleep(0.05)
        assert plant.returncode == 0, launch.log('vsa_plant_sim')[-2000:]
    finally:
        launch.stop()
        probe.close()
    periods = ran_on / 0.0025
    assert periods > 100, f'the loop ran only {periods:.0f} periods while the recorder was stopped'
    assert periods < STATE_QOS.depth, f'{periods:.0f} periods: a longer stall than this test is for'
    rec = Recording.load(tmp_path / 'run.npz')
    assert len(rec) == round(DURATION / 0.0025), (len(rec), rec.meta)
    assert rec.meta['unanswered_joint_states'] == 0 and rec.meta['rows_without_truth'] == 0
