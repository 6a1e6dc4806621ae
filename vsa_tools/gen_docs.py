"""Generate the README's parameter lists from the nodes' tables (one table drives everything).

``python -m vsa_tools.gen_docs`` rewrites the part of README.md between the markers
``<!-- gains:begin -->`` and ``<!-- gains:end -->``; a test checks it is up to date.
"""
from __future__ import annotations

import sys
from pathlib import Path

from vsa_controller.config import STRUCTURAL_DEFAULTS, STRUCTURAL_DOC
from vsa_controller.gains import GAIN_TABLE
from vsa_plant_sim.params import NODE_PARAMS, WORLD_PARAMS

BEGIN, END = '<!-- gains:begin -->', '<!-- gains:end -->'
README = Path(__file__).resolve().parents[1] / 'README.md'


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


def render(readme: str) -> str:
    """README text with the generated block replaced."""
    head, rest = readme.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f'{head}{BEGIN}\n{gains_markdown()}\n{END}{tail}'


def main(argv: list[str] | None = None) -> int:
    text = README.read_text()
    new = render(text)
    if new != text:
        README.write_text(new)
        print(f'updated {README.name}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
