"""The fast runner equals a lockstep run through the nodes, step for step.

docs/architecture.md, "Time": in lockstep the controller computes with the stamp of the
state it answers, so a run of the plant and controller nodes over DDS and a ROS-free run
of the same core and world from the same params file give the same recording. Case 2
(pure sgn, Yao, Chan and Wang 1994, Section 4) is the strictest check: its switching
amplifies any difference in the inputs into a different torque sign.
"""
from __future__ import annotations

import numpy as np
import pytest

from vsa_tools.fast_run import run_scenario
from vsa_tools.launch import run
from vsa_tools.paper import COMPARED, difference
from vsa_tools.recording import Recording

DURATION = 0.25          # [s] 100 control steps
EXACT = 1e-12            # same code, same inputs: equal up to nothing but printing
MIN_COMMON_ROWS = 50     # the recorder can miss the first rows while its subscriptions are
                         # discovered (a known launcher race); the rows it has must be exact


@pytest.mark.ros
def test_lockstep_through_the_nodes_equals_the_fast_runner(tmp_path) -> None:
    res = run('paper_case2', mode='lockstep', duration=DURATION, record=tmp_path / 'case2.npz',
              output_dir=tmp_path / 'logs', timeout=120.0)
    assert res.returncode == 0 and res.recording is not None, res.message
    nodes = Recording.load(res.recording)
    fast = run_scenario('config/paper_case2.yaml', DURATION)
    assert len(fast) == round(DURATION / 0.0025)
    d = difference(nodes, fast)
    assert d['rows'] >= MIN_COMMON_ROWS, (d, nodes.meta)
    assert nodes.meta['unanswered_joint_states'] == 0
    assert nodes.meta['commands_differing_from_state_tau'] == 0
    worst = {k: d[k] for k in COMPARED}
    assert all(v <= EXACT for v in worst.values()), worst
    assert np.ptp(np.asarray(fast['tau'])[:, 0]) > 0.5   # case 2 chatters: the check is not vacuous
