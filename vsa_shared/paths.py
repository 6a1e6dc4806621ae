"""Resolve ``package://vsa_control/...`` URIs and plain paths to files on disk.

In a ROS install (``colcon build`` or ``scripts/env.sh``) the files live under
``<prefix>/share/vsa_control``, found through the ament index; in a source checkout they
live at the repository root. Both are tried, the running code's own copy first.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE = 'vsa_control'
SOURCE_ROOT = Path(__file__).resolve().parents[1]


def share_dirs() -> list[Path]:
    """Candidate share directories of the package. Code running from a source checkout
    uses that checkout's files first (so an older install never shadows them); an
    installed copy uses the ament index, then the running Python's own prefix (an install
    without AMENT_PREFIX_PATH set)."""
    dirs: list[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(Path(get_package_share_directory(PACKAGE)))
    except Exception:  # not on AMENT_PREFIX_PATH, or ament_index_python missing
        pass
    dirs.append(Path(sys.prefix) / 'share' / PACKAGE)
    if (SOURCE_ROOT / 'package.xml').is_file():
        return [SOURCE_ROOT] + dirs
    return dirs + [SOURCE_ROOT]


def resolve(uri: str | os.PathLike) -> Path:
    """Return the file ``uri`` names.

    ``uri``: ``package://vsa_control/urdf/two_link_arm.urdf``, a path relative to the
    package share (``urdf/two_link_arm.urdf``) or an absolute or working-directory path.
    Raises ``FileNotFoundError`` naming every place looked in.
    """
    text = os.fspath(uri)
    prefix = f'package://{PACKAGE}/'
    rel = text[len(prefix):] if text.startswith(prefix) else text
    candidates = [Path(rel)] if not text.startswith(prefix) else []
    candidates += [d / rel for d in share_dirs()]
    for c in candidates:
        if c.is_file():
            return c.resolve()
    raise FileNotFoundError(f'{text!r} not found; looked in: ' + ', '.join(str(c) for c in candidates))


def shipped_params() -> list[str]:
    """Names of the params files that ship with the package (the stems of every
    ``config/*.yaml`` in :func:`share_dirs`, sorted): what ``--params NAME`` accepts."""
    return sorted({p.stem for d in share_dirs() for p in (d / 'config').glob('*.yaml')})


DEFAULT_URDF = f'package://{PACKAGE}/urdf/two_link_arm.urdf'
