"""No import cycles in the package's Python modules (house style: "no import cycles anywhere").

The graph is read from the source with ``ast``, nothing is imported: an edge a -> b for
every ``import``/``from ... import`` of b anywhere in a (inside functions too: a deferred
import only hides a cycle until the function runs). Relative imports are resolved;
``from pkg import name`` points at the submodule ``pkg.name`` when that is a module.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('vsa_controller', 'vsa_plant_sim', 'vsa_tools', 'vsa_shared')


def module_files(root: Path, packages: tuple[str, ...]) -> dict[str, Path]:
    """Dotted module name -> file, for every .py under the packages (``pkg/__init__.py`` is ``pkg``)."""
    out: dict[str, Path] = {}
    for pkg in packages:
        for path in sorted((root / pkg).rglob('*.py')):
            parts = list(path.relative_to(root).with_suffix('').parts)
            if parts[-1] == '__init__':
                parts.pop()
            out['.'.join(parts)] = path
    return out


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Edges between the given modules (imports of anything else are left out)."""
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        is_pkg = path.name == '__init__.py'
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split('.') if is_pkg else name.split('.')[:-1]
                    base = base[:len(base) - (node.level - 1)]
                    mod = '.'.join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ''
                targets = [f'{mod}.{a.name}' if f'{mod}.{a.name}' in modules else mod for a in node.names]
            for target in targets:
                # 'import a.b.c' also runs a and a.b: the deepest known module is the edge
                while target and target not in modules:
                    target = target.rpartition('.')[0]
                if target and target != name:
                    graph[name].add(target)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle as a path [a, b, ..., a], or None (depth-first search, sorted for a stable answer)."""
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    stack: list[str] = []

    def visit(u: str) -> list[str] | None:
        state[u] = 1
        stack.append(u)
        for v in sorted(graph[u]):
            if state.get(v) == 1:
                return stack[stack.index(v):] + [v]
            if v not in state and (cycle := visit(v)):
                return cycle
        stack.pop()
        state[u] = 2
        return None

    for u in sorted(graph):
        if u not in state and (cycle := visit(u)):
            return cycle
    return None


def test_no_import_cycle_in_the_package() -> None:
    modules = module_files(ROOT, PACKAGES)
    assert len(modules) > 20, sorted(modules)  # the walk found the package
    graph = import_graph(modules)
    assert 'vsa_tools.recording' in graph['vsa_tools.report']  # relative imports resolved
    cycle = find_cycle(graph)
    assert cycle is None, 'import cycle: ' + ' -> '.join(cycle)


def test_a_deferred_relative_import_cycle_is_found(tmp_path: Path) -> None:
    pkg = tmp_path / 'pkg'
    (pkg / 'sub').mkdir(parents=True)
    (pkg / '__init__.py').write_text('')
    (pkg / 'sub' / '__init__.py').write_text('')
    (pkg / 'a.py').write_text('from .sub import b\n')
    (pkg / 'sub' / 'b.py').write_text('import os\nfrom . import c\n')
    (pkg / 'sub' / 'c.py').write_text('def f():\n    from ..a import g\n    return g\n')
    (pkg / 'd.py').write_text('import pkg.sub.c\n')
    graph = import_graph(module_files(tmp_path, ('pkg',)))
    assert graph['pkg.a'] == {'pkg.sub.b'} and graph['pkg.sub.b'] == {'pkg.sub.c'}
    assert graph['pkg.sub.c'] == {'pkg.a'} and graph['pkg.d'] == {'pkg.sub.c'}
    assert find_cycle(graph) == ['pkg.a', 'pkg.sub.b', 'pkg.sub.c', 'pkg.a']
    (pkg / 'sub' / 'c.py').write_text('def f():\n    return 1\n')
    assert find_cycle(import_graph(module_files(tmp_path, ('pkg',)))) is None
