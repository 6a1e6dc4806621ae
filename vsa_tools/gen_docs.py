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
from vsa_controller.delay import DELAY_PARAMS, MAX_LOOP_DELAY
from vsa_controller.gains import GAIN_TABLE
from vsa_controller.laws import LAW_GAIN_TABLES, LAW_NAMES
from vsa_controller.node_params import CONTROLLER_SPECS
from vsa_controller.supervisor import PREFIX, SUPERVISOR_TABLE
from vsa_plant_sim.command_gate import STATE_LIMIT_TABLE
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
    lines += ['', "The controller node's own parameters (live; `vsa_controller.node_params`) and its input gates "
              '(`gate.*`, `vsa_controller.plausibility`), every one validated by its table (an integer is fine '
              'for a double):', '']
    lines += _spec_table(list(CONTROLLER_SPECS.values()))
    lines += ['', 'Realtime and safety (`vsa_controller.delay`, `vsa_controller.supervisor`; live):', '',
              '| parameter | meaning | unit | valid | default |', '|---|---|---|---|---|',
              f'| `loop_delay` | {DELAY_PARAMS["loop_delay"][1]} | periods | whole number in [0, {MAX_LOOP_DELAY}] '
              f'| `{DELAY_PARAMS["loop_delay"][0]}` |']
    lines += [f'| `{PREFIX}{spec.name}` | {spec.meaning} | {spec.unit} | {spec.valid_range()} | '
              f'`{_fmt(spec.default)}` |' for spec in SUPERVISOR_TABLE]
    lines += ['', "Read-only loop parameters of `vsa_controller`: `mode` (`lockstep` | `realtime`), "
              "`wrench_frame` (a URDF frame, '' = `tool_frame`), `wrench_convention` "
              '(`force_on_environment` | `force_on_sensor`), `law` (' + ' | '.join(f'`{n}`' for n in LAW_NAMES)
              + ', default `vsa`, the paper\'s).', '']
    for law, table in LAW_GAIN_TABLES.items():
        lines += [f'Gains of the baseline `{law}` (`{law}.*`, used when `law: {law}`):', '']
        lines += _spec_table(list(table), prefix=f'{law}.')
        lines += ['']
    lines += ['', 'Parameters of `vsa_plant_sim` (the truth the controller never reads; `joints` defaults to '
              'the URDF order):', '', '| parameter | meaning | default | live |', '|---|---|---|---|']
    for prm in NODE_PARAMS + WORLD_PARAMS:
        lines.append(f'| `{prm.name}` | {prm.description} | `{_fmt(prm.default)}` | '
                     f'{"no" if prm.read_only else "yes"} |')
    for spec in STATE_LIMIT_TABLE:
        lines.append(f'| `{spec.name}` | {spec.meaning} [{spec.unit}]; valid: {spec.valid_range()} | '
                     f'`{_fmt(spec.default)}` | no |')
    return '\n'.join(lines)


def _spec_table(specs: list, prefix: str = '') -> list[str]:
    """Rows of a parameter table from spec objects (name, meaning, unit, valid_range(), default)."""
    lines = ['| parameter | meaning | unit | valid | default |', '|---|---|---|---|---|']
    for spec in specs:
        valid = spec.valid_range() if hasattr(spec, 'valid_range') else ''
        lines.append(f'| `{prefix}{spec.name}` | {spec.meaning} | {getattr(spec, "unit", "")} | {valid} | '
                     f'`{_fmt(spec.default)}` |')
    return lines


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
