"""Params files: both nodes' sections of one ROS 2 params YAML, as flat parameter dicts.

A params file holds a ``vsa_plant_sim`` and a ``vsa_controller`` section, each with its
``ros__parameters`` (nested mappings are dotted ROS names: ``surface.k_e``). The launcher
passes the file to both nodes; the fast runner, the report and the paper run read it here.
"""
from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any, Mapping

import yaml

from vsa_shared.paths import resolve

PLANT, CONTROLLER = 'vsa_plant_sim', 'vsa_controller'
#: yaml.safe_load's loader on libyaml's parser where PyYAML has it: the same constructor and
#: resolver (the same values and types), about ten times faster than the pure-Python
#: parser, which took ~10 ms of each fast run's set-up.
_SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def _flatten(values: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested YAML mappings to dotted ROS parameter names ({'a': {'b': 1}} -> {'a.b': 1})."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, Mapping):
            out.update(_flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def _sections(doc: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """The flat ``ros__parameters`` of each node of a params file (a section is the node's
    name, or a fully qualified or wildcard one: ``/arm1/vsa_plant_sim``, ``/**/vsa_plant_sim``)."""
    out: dict[str, dict[str, Any]] = {PLANT: {}, CONTROLLER: {}}
    for node, body in doc.items():
        name = str(node).rsplit('/', 1)[-1]
        if name not in out:
            continue
        if not isinstance(body, Mapping):
            raise ValueError(f'params: section {node!r} must be a mapping, got {body!r}')
        params = body.get('ros__parameters', body)
        out[name] = _flatten(params)
    return out


_parsed: dict[Path, tuple[tuple[int, int, int], dict[str, dict[str, Any]]]] = {}
"""The sections of each params file read so far (absolute path), with the (inode, mtime_ns,
size) they were read at."""


def _file_sections(path: Path) -> dict[str, dict[str, Any]]:
    """:func:`_sections` of the YAML file ``path``, parsed again only when the file changed
    (its inode, modification time or size): a sweep reads one file hundreds of times, and parsing
    it was a fifth of each short run's set-up. The caller copies what it may change."""
    st = path.stat()
    stamp = (st.st_ino, st.st_mtime_ns, st.st_size)
    hit = _parsed.get(path)
    if hit is None or hit[0] != stamp:
        with open(path) as fh:
            hit = (stamp, _sections(yaml.load(fh, Loader=_SAFE_LOADER) or {}))
        _parsed[path] = hit
    return hit[1]


def load_params(source: str | Path | Mapping[str, Any],
                overrides: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, dict[str, Any]]:
    """Both nodes' parameters, flat: ``{'vsa_plant_sim': {...}, 'vsa_controller': {...}}``.

    source: a params YAML (path, or ``package://vsa_control/config/...``) or the same
    structure as a mapping. overrides: ``{'vsa_controller': {'Delta': [...]}, ...}``,
    applied on top (nested or dotted keys). ValueError names an unknown node.
    """
    if isinstance(source, Mapping):
        params = _sections(copy.deepcopy(dict(source)))
    else:
        params = copy.deepcopy(_file_sections(Path(os.path.abspath(resolve(source)))))
    for node, values in (overrides or {}).items():
        if node not in params:
            raise ValueError(f'overrides: unknown node {node!r} (expected {PLANT!r} or {CONTROLLER!r})')
        params[node].update(_flatten(values))
    return params
