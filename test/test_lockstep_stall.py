"""A lockstep run whose controller is stopped for 1 s (SIGSTOP) mid-run recovers by itself:
the plant waits for the answer to its own state (stamped commands never answer a newer
state), so the run stays equal to the ROS-free fast runner step for step."""
from __future__ import annotations

import numpy as np
import pytest
from stopped_run import ATTEMPTS, PERIOD, stopped_run

pytestmark = pytest.mark.ros

DURATION = 2.0
"""[s] sim: the stall starts at 0.1 s; at 2-3x real time the rest of the run takes most of
a second of wall time."""
STALL = 1.0
"""[s] wall: twice the plant's lockstep_timeout, so the plant's wait is long enough to be reported."""


def test_a_stalled_controller_loses_nothing_and_the_run_equals_the_fast_runner(tmp_path):
    from vsa_tools.fast_run import run_scenario
    from vsa_tools.recording import Recording
    run = stopped_run(tmp_path, 'vsa_controller', STALL, DURATION)
    assert run.inside, f'in {ATTEMPTS} runs the stop never came before the run ended'
    plant_log = run.launch.log('vsa_plant_sim')
    assert 'waiting for the controller' in plant_log, 'the stall happened inside the loop'
    assert 'late_commands 0' in plant_log and 'rejected_commands 0' in plant_log
    assert run.resumed_at - run.stopped_at <= PERIOD + 1e-9, 'the plant stepped without its answer'
    rec = Recording.load(run.record)
    fast = run_scenario('package://vsa_control/config/paper_case1.yaml', DURATION)
    assert len(rec) == len(fast) == round(DURATION / 0.0025)
    np.testing.assert_array_equal(rec['t'], fast['t'])
    for name in ('q', 'qd', 'f_n', 'tau', 'e_f', 'beta_hat', 'truth_f_n'):
        np.testing.assert_allclose(rec[name], fast[name], rtol=1e-9, atol=1e-9, err_msg=name)
