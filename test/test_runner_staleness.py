"""The ROS-free runner's realtime plant: the stale bound D (``max_command_delay``) and the
stale action (``stale_damping``) across a controller stall, as the plant node applies them."""
from __future__ import annotations

import numpy as np
import pytest

from vsa_tools.fast_run import plant_staleness, run_scenario, stalled_delays
from vsa_tools.params_file import PLANT, load_params

REALTIME = 'config/realtime_case1.yaml'
T = 0.0025


def test_a_stalls_answers_all_arrive_when_it_ends():
    assert stalled_delays(10, 3, 4).tolist() == [1, 1, 1, 4, 3, 2, 1, 1, 1, 1]
    assert stalled_delays(6, 1, 2, background=[2, 0, 2, 2, 2, 2]).tolist() == [2, 2, 1, 2, 2, 2]
    assert stalled_delays(5, 3, 4).tolist() == [1, 1, 1, 4, 3]          # a stall past the end
    with pytest.raises(ValueError, match='command_delay'):
        stalled_delays(4, 1, 2, background=-1)


def test_the_plants_bound_and_damping_come_from_its_section_and_are_checked():
    assert plant_staleness({}) == (8, 0.0)                        # the node's defaults
    assert plant_staleness({'max_command_delay': 4.5, 'stale_damping': 20}) == (4, 20.0)
    for bad in ({'stale_damping': -1.0}, {'max_command_delay': 0.0}, {'stale_damping': float('nan')}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            plant_staleness(bad)


@pytest.mark.parametrize('D', [8, 4])
def test_a_stall_longer_than_D_leaves_its_tail_stale(D):
    steps, k_s, S = 400, 200, 16
    rec = run_scenario('config/paper_case1.yaml', steps * T, {'vsa_plant_sim': {'max_command_delay': float(D)}},
                       command_delay=stalled_delays(steps, k_s, S))
    d = np.asarray(rec['cmd_delay'])
    assert d[0] == -1                                             # before the first answer
    assert np.flatnonzero(d == -1).tolist() == [0] + list(range(k_s + D, k_s + S))   # S - D stale
    assert d[k_s + D - 1] == D and d[k_s + S] == 1                # the oldest one applied, then the newest


def test_damping_rides_a_stall_better_than_zero_effort():
    """realtime_case1 (b_s = 20 N m s/rad) against b_s = 0 across a 16-period stall while the
    tool slides fast (t = 9 s), with the node's default bound of 8 periods (8 of them stale):
    the force error over the 0.3 s from the stall's start."""
    steps, k_s, S = 3800, 3600, 16
    runs = {b: run_scenario(REALTIME, steps * T, {'vsa_plant_sim': {'stale_damping': b, 'max_command_delay': 8.0}},
                            command_delay=stalled_delays(steps, k_s, S), delay_known=True) for b in (0.0, 20.0)}
    window = slice(k_s, k_s + 120)
    rms = {b: float(np.sqrt(np.mean(np.asarray(r['e_f'])[window] ** 2))) for b, r in runs.items()}
    assert np.array_equal(runs[0.0]['tau'][:k_s + 8], runs[20.0]['tau'][:k_s + 8])   # the same until stale
    assert rms[20.0] < 0.7 * rms[0.0], rms
    assert np.all(np.isfinite(runs[20.0]['tau']))


def test_a_stall_beyond_the_prediction_horizon_is_predicted_over_the_horizon():
    """delay_known with a stall of 25 periods (> MAX_LOOP_DELAY = 20): the controller
    predicts over at most 20 periods, as the node does, instead of refusing."""
    rec = run_scenario(REALTIME, 0.5, command_delay=stalled_delays(200, 100, 25), delay_known=True)
    assert len(rec) == 200 and np.all(np.isfinite(rec['tau']))


def test_realtime_case1s_bound_rides_a_75_ms_controller_stall_that_damping_does_not():
    """A stall of the controller alone for 30 periods (75 ms, the longest this project's
    machines gave) while the tool slides fastest (t = 9 s): with realtime_case1's
    max_command_delay the plant keeps the newest command through it and the path error stays
    within the issue's 1 mm; with the node's default bound of 8 periods the 22 damped periods
    let the tool fall behind its path past the supervisor's max_e_p of 5 mm
    (benchmarks/bench_stale_bound.py has the study)."""
    steps, k_s, S = 3700, 3600, 30
    D_file, _ = plant_staleness(load_params(REALTIME)[PLANT])
    assert D_file >= S
    runs = {D: run_scenario(REALTIME, steps * T, {'vsa_plant_sim': {'max_command_delay': float(D)}},
                            command_delay=stalled_delays(steps, k_s, S), delay_known=True) for D in (D_file, 8)}
    e_p = {D: float(np.max(np.abs(np.asarray(r['e_p'])[k_s:]))) for D, r in runs.items()}
    d = np.asarray(runs[D_file]['cmd_delay'])
    assert np.all(d[k_s:] >= 1) and d[k_s + S - 1] == S       # no stale period: the oldest held to the end
    assert e_p[D_file] < 1e-3 < 5e-3 < e_p[8], e_p
    assert np.all(np.isfinite(runs[D_file]['tau']))
