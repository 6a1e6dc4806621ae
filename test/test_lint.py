"""Lint: ruff (pyflakes F, pycodestyle E/W at the project's line length, ``ruff.toml``) over the
package, its tests, benchmarks, scripts and launch files. Fails with ruff's own report."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINTED = ('vsa_controller', 'vsa_plant_sim', 'vsa_tools', 'vsa_shared', 'test', 'benchmarks', 'scripts',
          'launch', 'setup.py')
LINE_LENGTH = 120


def ruff(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache', '--config', str(ROOT / 'ruff.toml'),
                           *args], cwd=ROOT, input=stdin, capture_output=True, text=True, timeout=120)


def test_ruff_finds_nothing() -> None:
    paths = [p for p in LINTED if (ROOT / p).exists()]
    res = ruff('--output-format', 'concise', *paths)
    assert res.returncode == 0, f'ruff check {" ".join(paths)}:\n{res.stdout}{res.stderr}'


def test_the_config_checks_the_line_length_and_unused_names() -> None:
    ok = 'x = 1' + ' ' * (LINE_LENGTH - 9) + '# ok\n'
    assert len(ok.rstrip('\n')) == LINE_LENGTH
    assert ruff('--stdin-filename', 'probe.py', '-', stdin=ok).returncode == 0
    long = ruff('--stdin-filename', 'probe.py', '-', stdin=ok.replace('# ok', '# too long'))
    assert long.returncode == 1 and 'E501' in long.stdout
    unused = ruff('--stdin-filename', 'probe.py', '-', stdin='import os\n')
    assert unused.returncode == 1 and 'F401' in unused.stdout
