"""Both nodes over DDS in a REALTIME loop (wall clock), 2 s of the paper's case 1 with the
paper's Delta and the recorder: the timing contract holds on any machine, and the loop is
either held or safely stopped by the supervisor. Tolerances a loaded CI machine passes;
the statistics (20 runs, delays, CPU) are benchmarks/bench_realtime.py's business."""
from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.ros

DURATION = 2.0
EFFORT_LIMITS = np.array([100.0, 60.0])
"""[N m] the URDF's (urdf/two_link_arm.urdf)."""
SUPERVISOR_MAX_E_P = 0.005
"""[m] the supervisor's default max_e_p: a run that held never left it untripped."""


@pytest.fixture(scope='module')
def realtime_run(tmp_path_factory):
    from vsa_tools.launch import run
    from vsa_tools.recording import Recording
    out = tmp_path_factory.mktemp('realtime')
    res = run('realtime_case1', mode='realtime', duration=DURATION, record=out / 'rt.npz',
              output_dir=out / 'logs', timeout=180.0)
    logs = {p.stem: p.read_text() for p in (out / 'logs').glob('*.log')}
    assert res.returncode in (0, 3), f'{res.message}\n' + '\n'.join(v[-1500:] for v in logs.values())
    assert res.recording is not None, res.message
    return Recording.load(res.recording), logs, res


def test_the_realtime_contract_holds(realtime_run):
    rec, logs, _ = realtime_run
    steps = round(DURATION / 0.0025)
    assert 0.25 * steps <= len(rec) <= steps, 'the controller answered a good part of the states'
    t = rec['t']
    assert np.all(np.diff(t) > 0), 'answered in stamp order'
    gaps = np.round(np.diff(t) / 0.0025) - 1
    assert rec['dropped_states'][-1] >= np.sum(gaps[gaps > 0]) - 1, 'dropped states are counted'
    d = rec['truth_cmd_delay'][1:]                  # (row 0: none yet; the answer to state 0 starts the clock,
    d = d[np.isfinite(d)]                            # so it acts over the first period with d = 0)
    assert rec['truth_cmd_delay'][1] == 0.0
    assert d.size > 0.25 * steps and d[1:].min() >= 1 and np.all(d == np.round(d)), \
        'every later applied command answered an earlier state, a whole number of periods before'
    assert np.all(np.isfinite(rec['tau'])) and np.all(np.abs(rec['tau']) <= EFFORT_LIMITS)
    assert 'ready' in logs['vsa_controller'] and 'duration 2.0 s reached' in logs['vsa_plant_sim']


def test_the_loop_holds_or_the_supervisor_stops_it_safely(realtime_run):
    rec, logs, res = realtime_run
    tripped = np.flatnonzero(rec['safe_mode'] > 0)
    end = tripped[0] if tripped.size else len(rec)
    before = slice(np.searchsorted(rec['t'], 0.05), end)
    if tripped.size:
        assert res.returncode == 3 and 'supervisor tripped' in res.message
        assert np.all(rec['safe_mode'][tripped[0]:] > 0), 'latched'
    else:
        assert res.returncode == 0
        assert np.all(rec['truth_f_n'][before] < 0), 'contact kept'
        # held = inside the supervisor's envelope (its default max_e_p, 5 mm); the tight
        # figures (0.84 mm at most over 20 quiet runs) are bench_realtime.py's, not CI's
        assert np.nanmax(np.abs(rec['e_p'][before])) <= SUPERVISOR_MAX_E_P
    assert np.nanmax(np.abs(rec['e_f'][before])) < 25.0, 'never diverged unchecked'
    assert np.max(rec['compute_time']) < 0.1, 'no step compiled or loaded code (the node warms up first)'
