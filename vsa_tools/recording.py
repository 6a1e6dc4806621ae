"""The time series of one run, written by the recorder and the fast runner, read by the report.

One file format for every way a run is made (through the nodes over DDS, or ROS-free), so
the report and the comparison tests read them alike. A recording is a set of named arrays
with a common first axis (the control steps k = 0 .. N-1, at t_k):

    t (N,) [s]                      the stamp of the joint state each step answered
    q, qd (N, n)                    measured joint positions [rad] and velocities [rad/s]
    f_n (N, m)                      the normal force the controller used [N]
    tau (N, n)                      the effort command applied from t_k to t_k+1 [N m]
    e_p (N, n-m) [m], e_f (N, m) [N] tracking errors
    s (N, n), delta_r (N, n)        switching function [m/s] and robust bound (25) [N]
    beta_hat (N, k)                 compliance estimate [m/N]
    saturated, contact_lost (N,)    flags (0/1)
    truth_r_f, truth_r_p, truth_f_n, truth_f_t, truth_phi (N,)   plant ground truth

plus ``meta``, a JSON object (scenario name, mode, parameters). Saved as ``.npz``
(lossless, what tools read back) with a ``.csv`` beside it for other tools.
"""
from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

#: Series every complete recording has.
REQUIRED = ('t', 'q', 'qd', 'f_n', 'tau', 'e_p', 'e_f', 's', 'delta_r', 'beta_hat', 'saturated',
            'contact_lost', 'truth_r_f', 'truth_r_p', 'truth_f_n', 'truth_f_t', 'truth_phi')


@dataclass
class Recording:
    """Named series with a common first axis, and a JSON-able ``meta`` mapping."""

    series: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.series[name]

    def __len__(self) -> int:
        return len(self.series['t']) if 't' in self.series else 0

    def check(self) -> None:
        """ValueError when a required series is missing or the lengths differ."""
        missing = [k for k in REQUIRED if k not in self.series]
        if missing:
            raise ValueError(f'recording: missing series {missing!r}')
        lengths = {k: len(v) for k, v in self.series.items()}
        if len(set(lengths.values())) != 1:
            raise ValueError(f'recording: series lengths differ {lengths!r}')

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (.npz) and the same name with .csv; returns the .npz path."""
        self.check()
        path = Path(path).with_suffix('.npz')
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, __meta__=np.array(json.dumps(self.meta)), **self.series)
        columns, header = [], []
        for name, arr in self.series.items():
            a = np.asarray(arr, dtype=float).reshape(len(arr), -1)
            columns.append(a)
            header += [name] if a.shape[1] == 1 else [f'{name}[{i}]' for i in range(a.shape[1])]
        with open(path.with_suffix('.csv'), 'w', newline='') as fh:
            w = csv.writer(fh)
            w.writerow(header)
            w.writerows(np.hstack(columns).tolist())
        return path

    @classmethod
    def load(cls, path: str | Path) -> 'Recording':
        with np.load(Path(path).with_suffix('.npz'), allow_pickle=False) as z:
            meta = json.loads(str(z['__meta__']))
            series = {k: z[k] for k in z.files if k != '__meta__'}
        return cls(series, meta)


_SCALARS = (float, int, bool)


class RecordingBuilder:
    """Collects one row per control step; ``build()`` stacks them into a Recording."""

    def __init__(self, meta: Mapping[str, Any] | None = None):
        self._rows: dict[str, list] = {}
        self.meta = dict(meta or {})

    def append(self, **values: Any) -> None:
        for k, v in values.items():
            # plain numbers are kept as they are (build converts them; the same floats), arrays
            # as float arrays now (a caller may reuse a non-float buffer)
            self._rows.setdefault(k, []).append(v if type(v) in _SCALARS else np.asarray(v, dtype=float))

    def __len__(self) -> int:
        return len(self._rows.get('t', []))

    def build(self) -> Recording:
        return Recording({k: np.array(v, dtype=float) for k, v in self._rows.items()}, dict(self.meta))
