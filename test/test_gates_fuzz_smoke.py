"""A short run of the fuzz campaign (benchmarks/fuzz_campaign.py) against both nodes over DDS:
a few hundred messages and a few dozen parameter calls at 400 Hz; every count of the
campaign must be zero (no crash, no bad command, no command from an implausible sample, no
invalid parameter accepted, no valid one refused, the rejected counters exact)."""
from __future__ import annotations

import subprocess
import sys

import pytest

from vsa_shared.paths import SOURCE_ROOT


@pytest.mark.ros
@pytest.mark.fuzz
def test_short_fuzz_campaign_counts_are_all_zero(tmp_path):
    p = subprocess.run([sys.executable, str(SOURCE_ROOT / 'benchmarks' / 'fuzz_campaign.py'), '--rate', '400',
                        '--messages', '300', '--params', '60', '--strict', '--logs', str(tmp_path)],
                       cwd=SOURCE_ROOT, capture_output=True, text=True, timeout=240)
    out = p.stdout + p.stderr
    assert '== controller at 400 Hz' in out and '== plant at 400 Hz' in out, out
    assert p.returncode == 0 and 'all counts zero' in out, out
