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
STALL = [1] * 100 + [116 - k for k in range(100, 116)] + [1] * 84
"""Arrival delays of 200 commands: one period, but the 16 answers to the states of steps
100-115 all arrive at step 116 (a controller stalled 16 periods: 8 of them stale)."""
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


@pytest.mark.parametrize('params, kwargs', [
    ('config/paper_case1.yaml', {}),
    ('config/paper_case2.yaml', {}),                        # sgn: any difference shows in the torque
    ('config/paper_case3.yaml', {'command_delay': 1}),      # the delayed plant, the fixed adaptation
    ('config/paper_case1.yaml', {'command_delay': [0, 2, 1, 1] * 50}),  # jittered: zero-effort periods
    ('config/paper_case1.yaml', {'command_delay': STALL,                 # a stall: the stale action
                                 'overrides': {'vsa_plant_sim': {'stale_damping': 20.0}}}),
], ids=['case1', 'case2', 'case3_delay1', 'case1_jitter', 'case1_stall_damped'])
def test_the_table_loop_equals_the_general_loop_number_for_number(params, kwargs) -> None:
    """vsa_tools.fast_loop (the paper's law, one table row per step) against run_scenario's
    general loop (Measurement, StepResult, RecordingBuilder): the same series, in the same
    order, with the same numbers."""
    fast = run_scenario(params, 0.5, **kwargs)
    general = run_scenario(params, 0.5, general_loop=True, **kwargs)
    assert list(fast.series) == list(general.series)
    differing = [k for k in fast.series if not np.array_equal(fast[k], general[k], equal_nan=True)]
    assert differing == []
    assert fast.meta == general.meta
    assert np.ptp(np.asarray(fast['tau'])[:, 0]) > 0.1      # a run that did something


def test_a_step_the_kernel_does_not_answer_is_the_reference_paths_in_both_loops(monkeypatch) -> None:
    """Steps the kernel refuses (here every 7th, as a fault would) are answered by
    step_reference; the table loop writes that answer into its row as ctrl.step returns it."""
    from vsa_controller.fast_step import FastStep
    answer = FastStep.kernel_into
    calls = {'n': 0, 'refused': 0}

    def refusing(self, *args):
        calls['n'] += 1
        if calls['n'] % 7 == 0:
            calls['refused'] += 1
            self.fallbacks += 1
            return False
        return answer(self, *args)

    monkeypatch.setattr(FastStep, 'kernel_into', refusing)
    fast = run_scenario('config/paper_case1.yaml', 0.25)
    refused_fast, calls['n'] = calls['refused'], 0
    general = run_scenario('config/paper_case1.yaml', 0.25, general_loop=True)
    assert refused_fast == 100 // 7 and calls['refused'] == 2 * refused_fast
    assert [k for k in fast.series if not np.array_equal(fast[k], general[k], equal_nan=True)] == []
