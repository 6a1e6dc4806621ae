"""A recorder that stalls does not lose rows: stopped for 0.5 s (SIGSTOP) in the middle of
a lockstep run (the loop does not wait for it and runs on at 2-3x real time, some 300-500
periods), it records every period once it runs again, because the loop's writers keep a
backlog of STATE_DEPTH periods for a reliable reader that lags (the plant's state topics,
the controller's commands and diagnostics). With the former depth of 100 such a stall lost
the periods beyond it (a recorder busy for a moment at a run's start lost 41 in one CI run)."""
from __future__ import annotations

import pytest
from stopped_run import PERIOD, stopped_run

pytestmark = pytest.mark.ros

DURATION = 2.0
STALL = 0.5
"""[s] wall: at 2-3x real time the loop runs 400-600 periods meanwhile, beyond the old depth."""


def test_a_stalled_recorder_records_every_period(tmp_path):
    from vsa_plant_sim.node import STATE_QOS
    from vsa_tools.recording import Recording
    run = stopped_run(tmp_path, 'vsa_recorder', STALL, DURATION)
    assert run.inside, 'the recorder was never stopped inside the loop'
    periods = (run.resumed_at - run.stopped_at) / PERIOD
    assert periods > 100, f'the loop ran only {periods:.0f} periods while the recorder was stopped'
    assert periods < STATE_QOS.depth, f'{periods:.0f} periods: a longer stall than this test is for'
    rec = Recording.load(run.record)
    assert len(rec) == round(DURATION / PERIOD), (len(rec), rec.meta)
    assert rec.meta['unanswered_joint_states'] == 0 and rec.meta['rows_without_truth'] == 0
