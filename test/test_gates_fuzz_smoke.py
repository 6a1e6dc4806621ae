"""A short run of the fuzz campaign (benchmarks/fuzz_campaign.py) against both nodes over DDS:
a few hundred messages and a few dozen parameter calls at 400 Hz (the plant phase with the
arrays and stamped commands, and again with scheduled ones). The safety counts must be
zero (no crash, no bad command, no command from an implausible sample, no rejected wrench
used as fresh, no invalid parameter accepted, no valid one refused, the plant's rejected
counter exact), and so must the controller's bookkeeping (plausible joint states it left
unanswered, its rejected counter against the bad inputs sent, adaptation on a zero wrench,
and the campaign's flow control never giving up, which would void the exactness)."""
from __future__ import annotations

import re
import subprocess
import sys

import pytest

from vsa_shared.paths import SOURCE_ROOT

SAFETY = ('crashes', 'non-finite or over-limit commands', 'commands from implausible joint states',
          'steps that used a rejected wrench as fresh', 'invalid params accepted', 'valid params refused',
          'joint states integrated past the URDF limits')
BOOKKEEPING = ('plausible joint states unanswered', 'adaptation on a zero wrench', 'flow-control timeouts')


@pytest.fixture(scope='module')
def campaign(tmp_path_factory):
    logs = tmp_path_factory.mktemp('fuzz')
    p = subprocess.run([sys.executable, str(SOURCE_ROOT / 'benchmarks' / 'fuzz_campaign.py'), '--rate', '400',
                        '--messages', '300', '--params', '60', '--logs', str(logs)],
                       cwd=SOURCE_ROOT, capture_output=True, text=True, timeout=240)
    out = p.stdout + p.stderr
    assert '== controller at 400 Hz' in out and '== plant at 400 Hz' in out, out
    assert '== plant (scheduled commands) at 400 Hz' in out, out
    sections = re.split(r'^== ', out, flags=re.M)
    counts = {}
    for sec in sections[1:]:
        node = sec.split(' at ', 1)[0]          # controller, plant, plant (scheduled commands)
        for name, value in re.findall(r'^  ([a-z][a-zA-Z -]+): (-?\d+)$', sec, flags=re.M):
            counts[(node, name)] = int(value)
    return counts, out


@pytest.mark.ros
@pytest.mark.fuzz
def test_short_fuzz_campaign_safety_counts_are_zero(campaign):
    counts, out = campaign
    seen = {name for _, name in counts}
    assert set(SAFETY) - {'joint states integrated past the URDF limits'} <= seen, out
    bad = {k: v for k, v in counts.items() if k[1] in SAFETY and v != 0}
    bad.update({k: v for k, v in counts.items()
                if k[0].startswith('plant') and k[1] == 'rejected counter - bad inputs sent' and v})
    assert {('plant', 'rejected counter - bad inputs sent'),
            ('plant (scheduled commands)', 'rejected counter - bad inputs sent')} <= set(counts), out
    assert not bad, f'{bad}\n{out}'


@pytest.mark.ros
@pytest.mark.fuzz
def test_short_fuzz_campaign_controller_bookkeeping_counts_are_zero(campaign):
    counts, out = campaign
    names = set(BOOKKEEPING) | {'rejected counter - bad inputs sent'}
    assert names <= {name for node, name in counts if node == 'controller'}, out    # every row was printed
    bad = {k: v for k, v in counts.items() if k[0] == 'controller' and k[1] in names and v != 0}
    assert not bad, f'{bad}\n{out}'
