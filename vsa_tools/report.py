"""Metrics, the paper's claims checked from them, the results table, and the figures.

Yao, Chan and Wang, Automatica 30(9), 1994, Section 4. The paper shows its three cases
only as plots: the position error e_p (Fig. 3), the force error e_f (Fig. 4), the
compliance estimate k_f_hat (Fig. 5) and the joint torques of cases 1 and 2 (Fig. 6).
:func:`metrics` reduces one :class:`~vsa_tools.recording.Recording` to numbers,
:func:`check_claims` turns the paper's statements about those plots into checks with
stated thresholds (``THRESHOLDS``), :func:`write_table` writes both as Markdown and CSV,
and :func:`write_figures` (in :mod:`vsa_tools.figures`) draws Figs 2-6 from the data.

Cases are keyed 1, 2, 3: boundary layer sat(s/Delta), pure sgn, non-adaptive.
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .cases import CASE_NAMES, K_F_TRUE_DEFAULT, scenario_params
from .recording import Recording

HF_CUTOFF = 20.0
"""[Hz] Torque content above this counts as chattering (the motion is at 0.25 Hz, the force
reference at 0.5 Hz, the sampling at 400 Hz, Nyquist 200 Hz)."""

THRESHOLDS: dict[str, float] = {
    'track_e_p_max': 2.8e-3,   # [m] "tracks motion": max |e_p| below 1 % of the 0.28 m stroke of r_pd
    'toward_fraction': 0.5,    # k_f_hat moves toward k_f: |k_end - k_f| <= 0.5 |k_0 - k_f|
    'chatter_ratio': 10.0,     # "far more": TV/s of case 2 >= 10 x case 1, on every joint
    'force_ratio': 2.0,        # "clearly exceeds": rms e_f case 3 >= 2 x the worse adaptive case
}


def total_variation_rate(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Total variation per second of each column of x: sum_k |x_k+1 - x_k| / (t_N-1 - t_0).

    t (N,) [s]; x (N,) or (N, p) -> (p,) [unit of x / s]. A square wave of amplitude A and
    frequency f gives 4 A f.
    """
    x = np.asarray(x, dtype=float).reshape(len(t), -1)
    return np.abs(np.diff(x, axis=0)).sum(axis=0) / float(t[-1] - t[0])


def high_frequency_rms(t: np.ndarray, x: np.ndarray, cutoff: float = HF_CUTOFF) -> np.ndarray:
    """RMS of the part of each column of x above ``cutoff`` [Hz], from its DFT.

    The line through the first and last samples is removed first, so that the periodic
    extension the DFT assumes has no jump (which would leak into every frequency).
    t (N,) [s] uniformly sampled; x (N,) or (N, p) -> (p,) [unit of x]. A sine of amplitude
    A above the cutoff gives A / sqrt(2).
    """
    x = np.asarray(x, dtype=float).reshape(len(t), -1)
    N = len(t)
    ramp = np.linspace(0.0, 1.0, N)[:, None]
    y = x - (x[0] + ramp * (x[-1] - x[0]))
    X = np.fft.rfft(y, axis=0)
    f = np.fft.rfftfreq(N, d=float(np.mean(np.diff(t))))
    X[f <= cutoff] = 0.0
    return np.sqrt(np.mean(np.fft.irfft(X, n=N, axis=0) ** 2, axis=0))


def _k_f_true(rec: Recording) -> float:
    k_e = scenario_params(rec).get('vsa_plant_sim', {}).get('surface.k_e')
    return 1.0 / float(k_e) if k_e else K_F_TRUE_DEFAULT


def metrics(rec: Recording) -> dict[str, Any]:
    """The numbers of one run (SI units; per-joint values as lists).

    rms_e_p, max_e_p [m] (Fig. 3); rms_e_f, max_e_f [N] (Fig. 4); max_f_n [N]: the
    largest true normal force (< 0: contact kept throughout, (8)); contact_lost_steps;
    k_f_hat_start, k_f_hat_end [m/N] and k_f_true (Fig. 5), k_f_hat_cross_time [s]: the
    first time k_f_hat reaches k_f (nan if never); tv_tau [N m/s] and hf_rms_tau [N m]
    per joint (Fig. 6; see total_variation_rate, high_frequency_rms); max_abs_tau [N m];
    saturated_steps; duration [s].
    """
    rec.check()
    t = np.asarray(rec['t'], dtype=float)
    e_p, e_f = np.abs(rec['e_p']).reshape(len(t), -1), np.abs(rec['e_f']).reshape(len(t), -1)
    k = np.asarray(rec['beta_hat'], dtype=float).reshape(len(t), -1)[:, 0]
    k_true = _k_f_true(rec)
    side = np.sign(k - k_true)
    crossed = np.nonzero(side != side[0])[0]
    tau = np.asarray(rec['tau'], dtype=float).reshape(len(t), -1)
    return {
        'duration': float(t[-1] - t[0] + (t[1] - t[0])),
        'rms_e_p': float(np.sqrt(np.mean(e_p ** 2))), 'max_e_p': float(e_p.max()),
        'rms_e_f': float(np.sqrt(np.mean(e_f ** 2))), 'max_e_f': float(e_f.max()),
        'max_f_n': float(np.max(rec['truth_f_n'])),
        'contact_lost_steps': int(np.sum(rec['contact_lost'])),
        'k_f_hat_start': float(k[0]), 'k_f_hat_end': float(k[-1]), 'k_f_true': k_true,
        'k_f_hat_cross_time': float(t[crossed[0]]) if crossed.size else float('nan'),
        'tv_tau': total_variation_rate(t, tau).tolist(),
        'hf_rms_tau': high_frequency_rms(t, tau).tolist(),
        'max_abs_tau': np.abs(tau).max(axis=0).tolist(),
        'saturated_steps': int(np.sum(rec['saturated'])),
    }


Claim = tuple[str, bool, str]


def check_claims(metrics_by_case: Mapping[int, Mapping[str, Any]],
                 thresholds: Mapping[str, float] | None = None) -> list[Claim]:
    """The paper's Section 4 statements, each as (claim, verdict, evidence) from the metrics
    of cases 1, 2 and 3 (keys 1, 2, 3). Thresholds: ``THRESHOLDS`` unless given."""
    th = {**THRESHOLDS, **(thresholds or {})}
    m = {int(c): v for c, v in metrics_by_case.items()}
    missing = {1, 2, 3} - set(m)
    if missing:
        raise ValueError(f'metrics_by_case: cases {sorted(missing)} missing (need 1, 2, 3)')
    out: list[Claim] = []
    ep = {c: m[c]['max_e_p'] for c in (1, 2, 3)}
    out.append((f"Motion is tracked in all three cases (Fig. 3): max |e_p| < {1e3 * th['track_e_p_max']:.1f} mm",
                all(v < th['track_e_p_max'] for v in ep.values()),
                ', '.join(f'case {c}: {1e3 * v:.3f} mm' for c, v in ep.items())))
    fn = {c: (m[c]['max_f_n'], m[c]['contact_lost_steps']) for c in (1, 2, 3)}
    out.append(('Contact is kept, f_n < 0 throughout, in all three cases (Figs 3-4 text)',
                all(v < 0 and lost == 0 for v, lost in fn.values()),
                ', '.join(f'case {c}: max f_n = {v:.3f} N, {lost} steps flagged contact_lost'
                          for c, (v, lost) in fn.items())))
    frac = th['toward_fraction']
    toward = {}
    for c in (1, 2):
        d0 = abs(m[c]['k_f_hat_start'] - m[c]['k_f_true'])
        d1 = abs(m[c]['k_f_hat_end'] - m[c]['k_f_true'])
        toward[c] = (m[c]['k_f_hat_start'], m[c]['k_f_hat_end'], d1 <= frac * d0 and d1 < d0)
    out.append((f"k_f_hat moves from 0.002 toward the true {m[1]['k_f_true']:.4g} m/N (Fig. 5): "
                f'|k_f_hat(end) - k_f| <= {frac:g} |k_f_hat(0) - k_f| in cases 1 and 2',
                all(ok for *_, ok in toward.values()),
                ', '.join(f'case {c}: {k0:.3e} -> {k1:.3e} m/N' for c, (k0, k1, _) in toward.items())))
    ratio = np.asarray(m[2]['tv_tau']) / np.maximum(np.asarray(m[1]['tv_tau']), 1e-12)
    hf = np.asarray(m[2]['hf_rms_tau']) / np.maximum(np.asarray(m[1]['hf_rms_tau']), 1e-12)
    out.append((f"Case 2 (sgn) chatters far more than case 1 (boundary layer) (Fig. 6): torque total "
                f"variation per second >= {th['chatter_ratio']:g} x case 1 on every joint",
                bool(np.all(ratio >= th['chatter_ratio'])),
                'TV/s case 2 / case 1 per joint: ' + ', '.join(f'{r:.0f}x' for r in ratio)
                + f'; RMS above {HF_CUTOFF:g} Hz: ' + ', '.join(f'{r:.0f}x' for r in hf)))
    out.append(('Case 1 tracks force at least as well as case 2 (Fig. 4): rms e_f case 1 <= case 2',
                m[1]['rms_e_f'] <= m[2]['rms_e_f'],
                f"rms e_f {m[1]['rms_e_f']:.4f} N vs {m[2]['rms_e_f']:.4f} N; "
                f"max |e_f| {m[1]['max_e_f']:.3f} N vs {m[2]['max_e_f']:.3f} N"))
    worse = max(m[1]['rms_e_f'], m[2]['rms_e_f'])
    out.append((f"Case 3 (non-adaptive) has a clearly larger force error (Fig. 4): rms e_f case 3 >= "
                f"{th['force_ratio']:g} x the worse adaptive case",
                m[3]['rms_e_f'] >= th['force_ratio'] * worse,
                f"rms e_f case 3 {m[3]['rms_e_f']:.4f} N = {m[3]['rms_e_f'] / worse:.1f} x {worse:.4f} N"))
    return out


_COLUMNS = (('rms_e_p', 'rms e_p [mm]', 1e3, '.4f'), ('max_e_p', 'max abs e_p [mm]', 1e3, '.4f'),
            ('rms_e_f', 'rms e_f [N]', 1.0, '.4f'), ('max_e_f', 'max abs e_f [N]', 1.0, '.4f'),
            ('max_f_n', 'max f_n [N]', 1.0, '.3f'), ('k_f_hat_end', 'k_f_hat(end) [m/N]', 1.0, '.3e'))


def _md(text: str) -> str:
    """Text safe inside a Markdown table cell."""
    return text.replace('|', '\\|')


def _row(c: int, m: Mapping[str, Any]) -> list[str]:
    cells = [format(m[key] * scale, fmt) for key, _, scale, fmt in _COLUMNS]
    cells += ['; '.join(f'{v:.1f}' for v in m['tv_tau']), '; '.join(f'{v:.3f}' for v in m['hf_rms_tau'])]
    return [str(c)] + cells


def write_table(metrics_by_case: Mapping[int, Mapping[str, Any]], claims: Sequence[Claim], outdir: str | Path,
                run_info: str = '') -> tuple[Path, Path]:
    """Write ``results.md`` (the table, thresholds, claims with verdicts, notes) and
    ``results.csv`` (the table) into ``outdir``; returns both paths."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    header = ['case'] + [h for _, h, _, _ in _COLUMNS] + ['TV tau per joint [N m/s]',
                                                          f'tau RMS above {HF_CUTOFF:g} Hz per joint [N m]']
    rows = [_row(c, metrics_by_case[c]) for c in sorted(metrics_by_case)]
    csv_path = outdir / 'results.csv'
    with open(csv_path, 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    lines = ['# Results: the paper\'s Section 4, reproduced', '']
    if run_info:
        lines += [run_info, '']
    lines += ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
    lines += ['', ', '.join(f'{c} = {CASE_NAMES[c]}' for c in sorted(metrics_by_case) if c in CASE_NAMES) + '.',
              'TV tau: total variation of each joint torque per second, sum |tau_k+1 - tau_k| / duration. '
              f'tau RMS above {HF_CUTOFF:g} Hz: RMS of the torque with its content at or below '
              f'{HF_CUTOFF:g} Hz removed (DFT, after removing the line through the end points).', '',
              '## The paper\'s claims, checked', '',
              'Thresholds: ' + '; '.join(f'{k} = {v:g}' for k, v in THRESHOLDS.items())
              + ' (see vsa_tools/report.py THRESHOLDS).', '',
              '| claim | verdict | evidence |', '|---|---|---|']
    lines += [f'| {_md(claim)} | {"holds" if ok else "**DOES NOT HOLD**"} | {_md(ev)} |' for claim, ok, ev in claims]
    notes = [f'case {c}: k_f_hat first reaches the true k_f at t = {m["k_f_hat_cross_time"]:.3f} s and ends at '
             f'{m["k_f_hat_end"]:.3e} m/N (the paper: k_f_hat approximates k_f but does not converge to it '
             'in the short run, Fig. 5)'
             for c, m in sorted(metrics_by_case.items()) if np.isfinite(m['k_f_hat_cross_time'])]
    notes += [f'case {c}: the torque command hit the effort limit in {m["saturated_steps"]} steps'
              for c, m in sorted(metrics_by_case.items()) if m['saturated_steps']]
    if notes:
        lines += ['', '## Notes', ''] + [f'- {n}' for n in notes]
    md_path = outdir / 'results.md'
    md_path.write_text('\n'.join(lines) + '\n')
    return md_path, csv_path


def write_figures(recs_by_case: Mapping[int, Recording], outdir: str | Path) -> list[Path]:
    """Figs 2-6 as PNG in ``outdir`` (see :mod:`vsa_tools.figures`); returns the paths."""
    from .figures import write_figures as _write
    return _write(recs_by_case, outdir)


def report(recs_by_case: Mapping[int, Recording], outdir: str | Path, run_info: str = ''
           ) -> tuple[dict[int, dict[str, Any]], list[Claim], list[Path]]:
    """Metrics, claims, table and figures of the three cases into ``outdir``."""
    ms = {c: metrics(r) for c, r in recs_by_case.items()}
    claims = check_claims(ms)
    md, csv_path = write_table(ms, claims, outdir, run_info)
    figs = write_figures(recs_by_case, Path(outdir) / 'figures')
    with open(md, 'a') as fh:
        fh.write('\n## Figures\n\n' + ''.join(f'![{p.stem}](figures/{p.name})\n\n' for p in figs))
    return ms, claims, [md, csv_path] + figs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='vsa_report', description='Metrics, claims and figures from the '
                                 'recordings of the paper\'s three cases.')
    ap.add_argument('recordings', nargs=3, type=Path, help='case 1, case 2, case 3 recordings (.npz)')
    ap.add_argument('--out', type=Path, default=Path('output/paper'), help='output directory')
    args = ap.parse_args(argv)
    try:
        recs = {c: Recording.load(p) for c, p in zip((1, 2, 3), args.recordings)}
    except (OSError, ValueError) as err:  # a missing or unreadable recording: one line, no traceback
        print(f'vsa_report: error: {err}', file=sys.stderr)
        return 2
    _, claims, paths = report(recs, args.out)
    for claim, ok, ev in claims:
        print(f'[{"holds" if ok else "DOES NOT HOLD"}] {claim}: {ev}')
    for p in paths:
        print(f'wrote {p}')
    return 0 if all(ok for _, ok, _ in claims) else 1


if __name__ == '__main__':
    sys.exit(main())
