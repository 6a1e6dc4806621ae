"""Two complete loops side by side in one ROS graph, under /arm1 and /arm2 (plant, controller
and recorder each, relative names, each loop on its own sim clock): neither hears the
other, so each run is the ROS-free run step for step."""
from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.ros

DURATION = 0.5


def test_two_namespaced_loops_run_side_by_side_without_hearing_each_other(tmp_path):
    import time

    from vsa_tools.fast_run import run_scenario
    from vsa_tools.launch import Launch
    from vsa_tools.recording import Recording
    cases = {'arm1': 'paper_case1', 'arm2': 'paper_case3'}   # two cases: a crossed wire shows in the numbers
    launches = {ns: Launch(case, 'lockstep', DURATION, tmp_path / ns / 'run.npz', output_dir=tmp_path / ns / 'logs',
                           namespace=ns) for ns, case in cases.items()}
    try:
        for launch in launches.values():
            launch.start()
        end = time.monotonic() + 180.0
        while any(launch.procs['vsa_plant_sim'].poll() is None for launch in launches.values()) \
                and time.monotonic() < end:
            time.sleep(0.05)
    finally:
        codes = {ns: launch.stop() for ns, launch in launches.items()}
    for ns, case in cases.items():
        assert all(c == 0 for c in codes[ns].values()), (ns, codes[ns])
        rec = Recording.load(tmp_path / ns / 'run.npz')
        assert rec.meta['namespace'].strip('/') == ns
        fast = run_scenario(f'package://vsa_control/config/{case}.yaml', DURATION)
        assert len(rec) == len(fast)
        for name in ('q', 'tau', 'e_f', 'beta_hat'):
            np.testing.assert_allclose(rec[name], fast[name], rtol=1e-9, atol=1e-9, err_msg=f'{ns} {name}')
