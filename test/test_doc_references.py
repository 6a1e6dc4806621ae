"""Every document the code, configs and docs name exists in the project's own docs/.

A reference is any ``docs/<path>`` in a source, config or text file, and any relative
Markdown link ``](target)`` in a Markdown file (resolved against that file's folder; the
README drafts ``docs/_readme_<branch>.md`` against the repository root, where they go).
"""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SUFFIXES = {'.py', '.md', '.rst', '.yaml', '.yml', '.xml', '.sh', '.txt', '.cfg', '.ini', '.toml'}
SKIP = {'.git', '.venv', 'output', 'vsa_runs', 'build', 'install', 'log', '.pytest_cache', '.ruff_cache'}
DOCS_REF = re.compile(r'(?<![\w/.])docs/[\w./-]*[\w/]')
MD_LINK = re.compile(r'\]\(([^)\s#]+)(?:#[^)]*)?\)')


def text_files() -> list[Path]:
    return sorted(p for p in ROOT.rglob('*') if p.is_file() and p.suffix in SUFFIXES
                  and not SKIP & set(p.relative_to(ROOT).parts))


def broken_references(files: list[Path], root: Path = ROOT) -> list[str]:
    broken = []
    for path in files:
        text = path.read_text(errors='replace')
        rel = path.relative_to(root)
        for ref in DOCS_REF.findall(text):
            if not (root / ref).exists():
                broken.append(f'{rel}: {ref}')
        if path.suffix == '.md':
            base = root if path.name.startswith('_readme_') else path.parent  # README drafts link from the root
            for target in MD_LINK.findall(text):
                if '://' not in target and not target.startswith('mailto:') and not (base / target).exists():
                    broken.append(f'{rel}: ]({target})')
    return broken


def test_every_docs_reference_names_an_existing_file() -> None:
    files = [p for p in text_files() if p != Path(__file__).resolve()]  # this file's probes are not references
    assert any(p.name == 'paper_case1.yaml' for p in files)  # the configs cite docs/method.md
    assert not broken_references(files)


def test_a_missing_document_is_reported(tmp_path: Path) -> None:
    (tmp_path / 'docs').mkdir()
    (tmp_path / 'docs' / 'method.md').write_text('# method\n')
    probe = tmp_path / 'docs' / 'page.md'
    probe.write_text('See docs/no_such_page.md, [x](no_such_link.md), [m](method.md) and docs/method.md.\n')
    code = tmp_path / 'module.py'
    code.write_text('"""Layout: docs/topics.md; see docs/method.md."""\n')
    assert broken_references([probe, code], tmp_path) == [
        'docs/page.md: docs/no_such_page.md', 'docs/page.md: ](no_such_link.md)', 'module.py: docs/topics.md']
