"""Generate the README's parameter lists from the nodes' tables (one table drives everything).

``python -m vsa_tools.gen_docs`` rewrites the parts of README.md between the markers
``<!-- gains:begin -->`` / ``<!-- gains:end -->`` (parameter lists) and
``<!-- results:begin -->`` / ``<!-- results:end -->`` (the tables of docs/results.md, which
``./scripts/run_paper.sh --docs`` regenerates and then calls this); a test checks both.
"""
from __future__ import annotations

import sys
from pathlib import Path

from vsa_controller.config import STRUCTURAL_DEFAULTS, STRUCTURAL_DOC
from vsa_controller.gains import GAIN_TABLE
from vsa_plant_sim.params import NODE_PARAMS, WORLD_PARAMS

BEGIN, END = '<!-- gains:begin -->', '<!-- gains:end -->'
RESULTS_BEGIN, RESULTS_END = '<!-- results:begin -->', '<!-- results:end -->'
README = Path(__file__).resolve().parents[1] / 'README.md'
RESULTS = README.parent / 'docs' / 'results.md'


def _fmt(v) -> str:
    if isinstance(v, float):
        return f'{v:.6g}'
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(_fmt(x) for x in v) + ']'
    return str(v).lower() if isinstance(v, bool) else str(v)


def gains_markdown() -> str:
    """The Markdown tables of the controller's gains and structural parameters and of the
    plant's parameters."""
    lines = ['| parameter | paper symbol | meaning | unit | valid | default (Section 4) |',
             '|---|---|---|---|---|---|']
    for g in GAIN_TABLE:
        lines.append(f'| `{g.name}` | {g.symbol} | {g.meaning} | {g.unit} | {g.valid_range()} | `{_fmt(g.default)}` |')
    lines += ['', 'Read-only (structural) parameters of `vsa_controller`:', '',
              '| parameter | meaning | default |', '|---|---|---|']
    for k, v in STRUCTURAL_DEFAULTS.items():
        lines.append(f'| `{k}` | {STRUCTURAL_DOC[k]} | `{_fmt(v)}` |')
    lines += ['', 'Parameters of `vsa_plant_sim` (the truth the controller never reads; `joints` defaults to '
              'the URDF order):', '', '| parameter | meaning | default | live |', '|---|---|---|---|']
    for prm in NODE_PARAMS + WORLD_PARAMS:
        lines.append(f'| `{prm.name}` | {prm.description} | `{_fmt(prm.default)}` | '
                     f'{"no" if prm.read_only else "yes"} |')
    return '\n'.join(lines)


def _replace(text: str, begin: str, end: str, body: str) -> str:
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return f'{head}{begin}\n{body}\n{end}{tail}'


def results_markdown(results_md: str) -> str:
    """The results table and the claims table of docs/results.md (written by the paper run)."""
    tables, current = [], []
    for line in results_md.splitlines() + ['']:
        if line.startswith('|'):
            current.append(line)
        elif current:
            tables.append('\n'.join(current))
            current = []
    return '\n\n'.join(tables[:2])


def render(readme: str, results_md: str | None = None) -> str:
    """README text with the generated blocks replaced (parameters; results when given)."""
    text = _replace(readme, BEGIN, END, gains_markdown())
    if results_md is not None:
        text = _replace(text, RESULTS_BEGIN, RESULTS_END, results_markdown(results_md))
    return text


def main(argv: list[str] | None = None) -> int:
    text = README.read_text()
    new = render(text, RESULTS.read_text() if RESULTS.is_file() else None)
    if new != text:
        README.write_text(new)
        print(f'updated {README.name}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
