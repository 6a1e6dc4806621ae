"""Command delay (what a realtime loop over DDS has and lockstep has not) against the
boundary layer's discrete-time margin, WITHOUT delay compensation: the paper's Delta holds
one period of delay and loses contact with two, a four times thicker layer (Delta =
[0.04, 0.06]) holds two. The shipped realtime params (config/realtime_case1.yaml) keep the
paper's Delta and compensate the delay instead (test_delay_compensation.py). ROS-free,
through the same core and world as the nodes (vsa_tools.fast_run)."""
import numpy as np
import pytest

from vsa_tools.fast_run import load_params, run_scenario

DURATION = 1.5


@pytest.fixture(scope='module')
def realtime_params():
    return load_params('config/realtime_case1.yaml')


def test_realtime_params_are_case_1_in_a_realtime_loop(realtime_params):
    case1 = load_params('config/paper_case1.yaml')
    assert realtime_params['vsa_plant_sim']['mode'] == 'realtime'
    assert realtime_params['vsa_controller']['mode'] == 'realtime'
    assert realtime_params['vsa_controller']['Delta'] == [0.01, 0.015]
    for node in ('vsa_plant_sim', 'vsa_controller'):
        differ = {k for k in set(case1[node]) | set(realtime_params[node])
                  if case1[node].get(k) != realtime_params[node].get(k)}
        assert differ <= {'mode', 'command_input', 'clock_decimation', 'stale_damping', 'max_command_delay',
                          'loop_delay', 'wrench_wait'}, differ


PAPER_DELTA = {'vsa_controller': {'Delta': [0.01, 0.015], 'loop_delay': 0}}
THICK = {'vsa_controller': {'Delta': [0.04, 0.06], 'loop_delay': 0}}


def test_the_papers_layer_tolerates_one_period_of_delay(realtime_params):
    one = run_scenario(realtime_params, DURATION, PAPER_DELTA, command_delay=1)
    assert np.all(one['truth_f_n'] < 0) and not one['saturated'].any()


def test_two_periods_of_delay_need_the_thicker_boundary_layer(realtime_params):
    thick = run_scenario(realtime_params, DURATION, THICK, command_delay=2)
    assert np.all(thick['truth_f_n'] < 0) and not thick['saturated'].any()
    assert np.sqrt(np.mean(thick['e_f'] ** 2)) < 0.2      # paper layer without delay: ~0.07 N
    paper = run_scenario(realtime_params, DURATION, PAPER_DELTA, command_delay=2)
    assert paper['contact_lost'].any() and paper['saturated'].any()
