"""Monte Carlo study: every law on the same seeded scenarios beyond the paper's nominal point.

Yao, Chan and Wang, Automatica 30(9), 1994, Section 4 is one point: k_e = 5000 N/m, mu = 0.2,
the URDF's inertia, r_fe = 0.8 mm, no sensor noise, no command delay. A scenario here is that
task (config/paper_case1.yaml, the controller's knowledge unchanged) with the plant drawn
from ``FACTORS`` by a seed, so seed -> scenario is a pure function (numpy's default_rng(seed),
fixed draw order) and any row can be rerun alone. Each (scenario, law) is one run of the
ROS-free runner (vsa_tools.fast_run.run_scenario, controller parameter ``law``); the runs are
spread over dask.distributed workers (a LocalCluster on this machine's cores, or an existing
cluster by its scheduler address), with a progress counter.

Per run, after a start-up window (default 0.5 s; the start from the paper's initial point,
which a shifted surface turns into a gap or a deep press, is judged by max |f_n| only):
contact kept (true f_n < 0 at every step), no saturation runaway (no streak of saturated
commands longer than 0.1 s), no numerical fault; and over the whole run no supervisor trip,
judged as the controller node would judge that law (vsa_tools.supervised: the node's own
supervisor input for each step, the run's supervisor.* limits, defaults where unset); the
trip's limit, time and reason go into the row. Success is all of them. Metrics: rms e_f
(the TRUE normal force against the task's f_nd, beside the measured one), max |e_p|, the
torque's total variation per second (summed over joints), max |f_n| over the whole run, the
saturated fraction, the wall time. Outputs: a CSV (one row per scenario x law), box plots
per law (PNG) and a markdown summary with the trip reasons per law and the claims of the
study checked from the numbers. A nominal pair per law (the paper's plant without and with
0.05 N force noise) measures how much a little force noise raises the torque variation.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .fast_run import CONTROLLER, PLANT, load_params, run_scenario
from .recording import Recording
from .supervised import LIMITS, trip_row, verdict

BASE_PARAMS = 'config/paper_case1.yaml'
NOMINAL_R_FE = 0.0008          # [m] the paper's surface offset, shifted by r_fe_offset
STARTUP = 0.5                  # [s] start-up window excluded from the success criteria
RUNAWAY = 0.1                  # [s] a longer streak of saturated commands is a runaway
NOISE_CHECK_STD = 0.05         # [N] force noise of the nominal noise check

#: The baselines' gains in the study (controller parameters; a params file that sets one wins).
#: So that the claim is made against the hardest comparator, the baseline with the lowest
#: median rms e_f is tuned for it: hybrid_pi K_P_f 2, K_I_f 30 (defaults 1, 20), chosen on
#: seeds 1000-1029 (outside the study) where it lowered the median 0.32 -> 0.25 N with contact
#: kept as often (93 %); K_P_f 3-4 with K_I_f 40-60 went lower still but lost stiff scenarios.
#: On the study's first 60 seeds the price shows: median 0.35 -> 0.27 N, contact kept
#: 85 -> 65 % (stiff surfaces with delay). impedance (M_a 0.25 kg, D_a 70 N s/m: the same median
#: there, contact 85 -> 75 %) and arc (a lower gain_max: the same median, more trips) keep
#: their defaults, vsc the paper's gains.
BASELINE_GAINS: dict[str, Any] = {'hybrid_pi.K_P_f': [2.0], 'hybrid_pi.K_I_f': [30.0]}

#: The factors: name -> (low, high, how drawn, unit, plant parameter it sets).
FACTORS: dict[str, tuple[float, float, str, str, str]] = {
    'k_e': (500.0, 50000.0, 'log-uniform', 'N/m', 'surface.k_e'),
    'mu': (0.0, 0.6, 'uniform', '-', 'surface.mu'),
    'inertia_scale': (0.7, 1.6, 'uniform', 'x URDF', 'inertia_scale (every link)'),
    'r_fe_offset': (-0.002, 0.002, 'uniform', 'm', 'surface.r_fe = 0.0008 + offset'),
    'force_std': (0.0, 0.5, 'uniform', 'N', 'noise.force_std (each tool axis)'),
    'qd_std': (0.0, 0.01, 'uniform', 'rad/s', 'noise.qd_std (each joint)'),
    'command_delay': (0, 2, 'integer', 'periods', 'the runner\'s command_delay'),
}
COLUMNS = ('seed', 'law', *FACTORS, 'duration', 'success', 'contact_kept', 'saturation_runaway',
           'supervisor_tripped', 'trip_limit', 'trip_time', 'trip_at_start', 'trip_reason', 'faults', 'rms_e_f',
           'rms_e_f_measured', 'max_abs_e_p', 'tv_tau', 'max_abs_f_n', 'sat_fraction', 'wall_time', 'error')
NOMINAL_COLUMNS = ('law', 'force_std', 'tv_tau', 'rms_e_f', 'contact_kept', 'wall_time', 'error')


@dataclass(frozen=True)
class Scenario:
    """One draw of FACTORS (units there); ``seed`` also seeds the plant's sensor noise."""

    seed: int
    k_e: float
    mu: float
    inertia_scale: float
    r_fe_offset: float
    force_std: float
    qd_std: float
    command_delay: int


def scenario(seed: int) -> Scenario:
    """The scenario of ``seed`` (>= 0): the same seed gives the same scenario everywhere."""
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ValueError(f'seed: {seed!r} must be an integer >= 0')
    rng = np.random.default_rng(int(seed))
    lo, hi = FACTORS['k_e'][:2]
    k_e = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    u = {name: float(rng.uniform(*FACTORS[name][:2]))
         for name in ('mu', 'inertia_scale', 'r_fe_offset', 'force_std', 'qd_std')}
    delay = int(rng.integers(FACTORS['command_delay'][0], FACTORS['command_delay'][1] + 1))
    return Scenario(seed=int(seed), k_e=k_e, command_delay=delay, **u)


def overrides(sc: Scenario, law: str) -> dict[str, dict[str, Any]]:
    """run_scenario overrides of the scenario for ``law`` (the controller's knowledge is untouched)."""
    return {PLANT: {'surface.k_e': sc.k_e, 'surface.mu': sc.mu, 'inertia_scale': [sc.inertia_scale],
                    'surface.r_fe': NOMINAL_R_FE + sc.r_fe_offset, 'noise.force_std': [sc.force_std],
                    'noise.qd_std': [sc.qd_std], 'noise.seed': sc.seed},
            CONTROLLER: {'law': law}}


def study_params(base: str | Path | Mapping[str, Any] = BASE_PARAMS) -> dict[str, Any]:
    """The study's parameters: ``base`` (a params YAML or its loaded dict) with BASELINE_GAINS
    added where the controller section does not set them."""
    params = load_params(base)
    params[CONTROLLER] = {**BASELINE_GAINS, **params[CONTROLLER]}
    return params


def longest_streak(flags: np.ndarray) -> int:
    """Length of the longest run of True in ``flags`` (N,)."""
    best = run = 0
    for f in np.asarray(flags, dtype=bool):
        run = run + 1 if f else 0
        best = max(best, run)
    return best


def evaluate(rec: Recording, startup: float = STARTUP, runaway: float = RUNAWAY) -> dict[str, Any]:
    """The metrics and the success verdict of one run (module docstring).

    rms_e_f [N]: rms of the TRUE force error truth_f_n - f_nd(t) (the plant's normal force
    against the task's, so sensor noise does not count as error; f_nd(t) = f_n - e_f of the
    recorded step), rms_e_f_measured [N] the same of the recorded (measured) e_f, max_abs_e_p
    [m], tv_tau [N m/s] (sum over joints of sum_k |tau_k+1 - tau_k| per second), sat_fraction
    [-], all over t >= startup; max_abs_f_n [N] over the whole run (true force). The
    supervisor's verdict (vsa_tools.supervised, as the node gives it) covers the whole run.
    """
    t = np.asarray(rec['t'])
    T = float(rec.meta.get('sample_time', t[1] - t[0]))
    w = t >= t[0] + startup - 1e-12
    if w.sum() < 2:
        raise ValueError(f'startup: {startup!r} s leaves fewer than 2 steps of a {t[-1] - t[0] + T:.3f} s run')
    e_f, e_p, tau, f_n = (np.asarray(rec[k], dtype=float)[w] for k in ('e_f', 'e_p', 'tau', 'f_n'))
    truth_f_n = np.asarray(rec['truth_f_n'], dtype=float)[w].reshape(len(e_f), -1)
    faults = int(np.sum(~np.isfinite(e_f).all(axis=1) | ~np.isfinite(e_p).all(axis=1)))
    ok = np.isfinite(e_f).all(axis=1) & np.isfinite(e_p).all(axis=1)
    e_f_true = truth_f_n - (f_n - e_f)
    contact_kept = bool(np.all(truth_f_n < 0))
    run_away = longest_streak(np.asarray(rec['saturated'])[w] > 0) * T > runaway + 1e-12
    trip = trip_row(verdict(rec), float(t[0]))
    span = float(t[w][-1] - t[w][0])
    return {
        'success': bool(contact_kept and not run_away and not trip['supervisor_tripped'] and faults == 0),
        'contact_kept': contact_kept,
        'saturation_runaway': bool(run_away),
        **trip,
        'faults': faults,
        'rms_e_f': float(np.sqrt(np.mean(e_f_true[ok] ** 2))) if ok.any() else math.nan,
        'rms_e_f_measured': float(np.sqrt(np.mean(e_f[ok] ** 2))) if ok.any() else math.nan,
        'max_abs_e_p': float(np.abs(e_p[ok]).max()) if ok.any() else math.nan,
        'tv_tau': float(np.abs(np.diff(tau, axis=0)).sum() / span),
        'max_abs_f_n': float(np.abs(np.asarray(rec['truth_f_n'])).max()),
        'sat_fraction': float(np.mean(np.asarray(rec['saturated'])[w] > 0)),
    }


@dataclass(frozen=True)
class Task:
    """One run for a worker: the scenario's seed (None: the nominal plant with ``force_std``)."""

    seed: int | None
    law: str
    duration: float
    base: Mapping[str, Any]
    startup: float = STARTUP
    force_std: float = 0.0


def run_one(task: Task) -> dict[str, Any]:
    """Run and evaluate one task; an exception in the run becomes the row's ``error`` (failure)."""
    if task.seed is None:
        over = {PLANT: {'noise.force_std': [task.force_std]}, CONTROLLER: {'law': task.law}}
        delay, row = 0, {'law': task.law, 'force_std': task.force_std}
    else:
        sc = scenario(task.seed)
        over, delay = overrides(sc, task.law), sc.command_delay
        row = {**asdict(sc), 'law': task.law, 'duration': task.duration}
    t0 = time.perf_counter()
    try:
        rec = run_scenario(task.base, task.duration, over, name=f'mc_{task.seed}_{task.law}', command_delay=delay)
        row.update(evaluate(rec, task.startup), error='')
    except Exception as err:          # noqa: BLE001 - a failing run is a result of the study, kept in its row
        row.update(success=False, contact_kept=False, error=f'{type(err).__name__}: {err}')
    row['wall_time'] = time.perf_counter() - t0
    return row


def check_laws(laws: Sequence[str]) -> None:
    """ValueError unless every name is a law that can be built here (vsa_controller.laws)."""
    from vsa_controller.laws import LAW_NAMES, available
    if not laws:
        raise ValueError('laws: at least one law is needed')
    for law in laws:
        if law not in LAW_NAMES:
            raise ValueError(f'laws: {law!r} is not a law (known: {", ".join(LAW_NAMES)})')
        if not available(law):
            raise ValueError(f'laws: {law!r} is not available here (its module is missing)')


Progress = Callable[[int, int, float], None]


def console_progress(done: int, total: int, elapsed: float) -> None:
    """'  12/40 runs (30 %), 8 s elapsed, about 19 s to go' (every run)."""
    eta = elapsed / done * (total - done) if done else math.nan
    print(f'  {done}/{total} runs ({100 * done / total:.0f} %), {elapsed:.0f} s elapsed, about {eta:.0f} s to go',
          flush=True)


def make_client(scheduler: str | None = None, workers: int | None = None, processes: bool = True):
    """A dask.distributed Client: on ``scheduler`` (e.g. 'tcp://host:8786'), else on a new
    LocalCluster on 127.0.0.1 with ``workers`` single-threaded workers (default: every core)."""
    from dask.distributed import Client, LocalCluster
    if scheduler:
        return Client(scheduler)
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=processes,
                           host='127.0.0.1', dashboard_address=None)
    return Client(cluster)


def run_tasks(client, tasks: Sequence[Task], progress: Progress | None = console_progress) -> list[dict[str, Any]]:
    """Every task on the client's workers, results in the tasks' order; progress as they finish."""
    from dask.distributed import as_completed
    futures = client.map(run_one, list(tasks), pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    out: list[dict[str, Any] | None] = [None] * len(futures)
    t0 = time.perf_counter()
    for done, fut in enumerate(as_completed(futures), 1):
        out[index[fut.key]] = fut.result()
        if progress is not None:
            progress(done, len(futures), time.perf_counter() - t0)
    return [r for r in out if r is not None]


def study_tasks(seeds: Iterable[int], laws: Sequence[str], duration: float, base: Mapping[str, Any],
                startup: float = STARTUP) -> list[Task]:
    """One task per (seed, law), seeds outermost."""
    return [Task(seed, law, duration, base, startup) for seed in seeds for law in laws]


def nominal_tasks(laws: Sequence[str], duration: float, base: Mapping[str, Any], startup: float = STARTUP
                  ) -> list[Task]:
    """The nominal pair per law: the paper's plant without and with NOISE_CHECK_STD force noise."""
    return [Task(None, law, duration, base, startup, std) for law in laws for std in (0.0, NOISE_CHECK_STD)]


def write_csv(rows: Sequence[Mapping[str, Any]], path: Path, columns: Sequence[str] = COLUMNS) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns), extrasaction='ignore')
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, '') for k in columns})
    return path


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline='') as fh:
        return list(csv.DictReader(fh))


def _num(v: Any) -> float:
    if isinstance(v, str):
        return float(v) if v not in ('', 'nan') else math.nan
    return float(v)


def _true(v: Any) -> bool:
    return v is True or v == 'True'


def summarize(rows: Sequence[Mapping[str, Any]], laws: Sequence[str]) -> dict[str, dict[str, float]]:
    """Per law: runs, success / contact / runaway / trip rates [-], errors, and the median and 90th
    percentile of rms e_f (true) and rms e_f measured [N], max |e_p| [m], TV [N m/s] over
    every run (NaN ignored)."""
    out = {}
    for law in laws:
        rs = [r for r in rows if r['law'] == law]
        if not rs:
            continue

        def col(k, rs=rs):
            return np.array([_num(r[k]) for r in rs], dtype=float)

        trips = [r.get('supervisor_tripped', '') for r in rs]
        out[law] = {
            'runs': len(rs),
            'success_rate': float(np.mean([_true(r['success']) for r in rs])),
            'contact_rate': float(np.mean([_true(r['contact_kept']) for r in rs])),
            'runaway_rate': float(np.mean([_true(r.get('saturation_runaway')) for r in rs])),
            'trip_rate': (float(np.mean([_true(x) for x in trips])) if all(x not in ('', None) for x in trips)
                          else math.nan),
            'errors': sum(1 for r in rs if r.get('error')),
            **{f'{stat}_{k}': float(fn(col(k))) if np.isfinite(col(k)).any() else math.nan
               for k in ('rms_e_f', 'rms_e_f_measured', 'max_abs_e_p', 'tv_tau', 'wall_time')
               for stat, fn in (('median', np.nanmedian), ('p90', lambda a: np.nanpercentile(a, 90)))},
        }
    return out


def trip_breakdown(rows: Sequence[Mapping[str, Any]], laws: Sequence[str]) -> dict[str, dict[str, tuple[int, int]]]:
    """Per law, per supervisor limit that tripped (supervised.LIMITS order, only those that
    tripped some run): (runs tripped by it, of them on the first sample, before any command acted)."""
    out: dict[str, dict[str, tuple[int, int]]] = {}
    for law in laws:
        counts = {}
        for lim in LIMITS:
            mine = [r for r in rows if r['law'] == law and _true(r.get('supervisor_tripped'))
                    and r.get('trip_limit') == lim]
            if mine:
                counts[lim] = (len(mine), sum(_true(r.get('trip_at_start')) for r in mine))
        out[law] = counts
    return out


def rate_by(rows: Sequence[Mapping[str, Any]], laws: Sequence[str], key: str, bins: Sequence[tuple[str, Callable]]
            ) -> dict[str, list[float]]:
    """Success rate per law in each bin (label, predicate on the factor ``key``); NaN for an empty bin."""
    out = {}
    for law in laws:
        rates = []
        for _, pred in bins:
            sel = [r for r in rows if r['law'] == law and pred(_num(r[key]))]
            rates.append(float(np.mean([_true(r['success']) for r in sel])) if sel else math.nan)
        out[law] = rates
    return out


def write_plots(rows: Sequence[Mapping[str, Any]], laws: Sequence[str], figdir: Path) -> list[Path]:
    """Box plots per law of rms e_f, max |e_p| and TV (log scale), and the success rates (PNGs)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    figdir.mkdir(parents=True, exist_ok=True)
    paths = []
    panels = (('rms_e_f', 'rms e_f (true force) after start-up [N]', 1.0),
              ('max_abs_e_p', 'max |e_p| after start-up [mm]', 1e3),
              ('tv_tau', 'torque total variation [N m/s]', 1.0))
    for key, label, scale in panels:
        data = []
        for law in laws:
            a = np.array([_num(r[key]) for r in rows if r['law'] == law]) * scale
            data.append(np.clip(a[np.isfinite(a)], 1e-6, None))
        fig, ax = plt.subplots(figsize=(7.0, 3.6))
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(laws) + 1), laws)
        ax.set_yscale('log')
        ax.set_ylabel(label)
        ax.set_title(f'{label.split(" [")[0]} per law, {len(data[0]) if data else 0} scenarios')
        ax.grid(True, which='both', axis='y', alpha=0.3)
        fig.tight_layout()
        p = figdir / f'monte_carlo_{key}.png'
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    summ = summarize(rows, laws)
    fig, ax = plt.subplots(figsize=(7.0, 3.2))
    x = np.arange(len(laws))
    ax.bar(x - 0.2, [summ[law]['success_rate'] for law in laws], 0.4, label='success')
    ax.bar(x + 0.2, [summ[law]['contact_rate'] for law in laws], 0.4, label='contact kept')
    ax.set_xticks(x, laws)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel('fraction of scenarios')
    ax.legend(loc='lower right')
    ax.grid(True, axis='y', alpha=0.3)
    fig.tight_layout()
    p = figdir / 'monte_carlo_success.png'
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return [*paths, p]


@dataclass(frozen=True)
class Claim:
    text: str
    verdict: str          # 'holds', 'DOES NOT HOLD', 'not checked'
    evidence: str


BASELINES = ('vsc', 'hybrid_pi', 'impedance', 'arc')


def check_claims(summary: Mapping[str, Mapping[str, float]], nominal: Sequence[Mapping[str, Any]]) -> list[Claim]:
    """The study's claims (the robust variant against the baselines), from the numbers."""
    claims = []
    r = summary.get('robust_vsa')
    base = {law: summary[law] for law in BASELINES if law in summary}
    text = 'robust_vsa keeps contact in 100 % of the scenarios'
    claims.append(Claim(text, 'not checked', 'robust_vsa not run') if r is None else
                  Claim(text, 'holds' if r['contact_rate'] == 1.0 else 'DOES NOT HOLD',
                        f"contact kept in {100 * r['contact_rate']:.1f} % of {r['runs']} runs"))
    text = 'robust_vsa median rms e_f <= 0.5 x the best baseline'
    if r is None or not base:
        claims.append(Claim(text, 'not checked', 'robust_vsa or the baselines not run'))
    else:
        best = min(base, key=lambda law: base[law]['median_rms_e_f'])
        ratio = r['median_rms_e_f'] / base[best]['median_rms_e_f']
        claims.append(Claim(text, 'holds' if ratio <= 0.5 else 'DOES NOT HOLD',
                            f"{r['median_rms_e_f']:.4f} N vs {best} {base[best]['median_rms_e_f']:.4f} N "
                            f'({ratio:.2f} x)'))
    text = f'robust_vsa torque TV at {NOISE_CHECK_STD} N force noise <= 5 x its noiseless value (nominal plant)'
    ratio = noise_ratios(nominal).get('robust_vsa')
    claims.append(Claim(text, 'not checked', 'robust_vsa not run') if ratio is None else
                  Claim(text, 'holds' if ratio <= 5.0 else 'DOES NOT HOLD', f'{ratio:.2f} x'))
    return claims


def noise_ratios(nominal: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """TV(with NOISE_CHECK_STD force noise) / TV(noiseless) per law, from the nominal pairs."""
    tv: dict[str, dict[float, float]] = {}
    for r in nominal:
        tv.setdefault(r['law'], {})[round(_num(r['force_std']), 9)] = _num(r['tv_tau'])
    return {law: v[NOISE_CHECK_STD] / v[0.0] for law, v in tv.items() if 0.0 in v and NOISE_CHECK_STD in v}


def _f(x: float, fmt: str) -> str:
    return 'n/a' if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def write_markdown(rows: Sequence[Mapping[str, Any]], nominal: Sequence[Mapping[str, Any]], laws: Sequence[str],
                   path: Path, command: str, figures: Sequence[Path]) -> Path:
    """docs/monte_carlo.md: how it was made, the factors, the summary per law, rates by factor,
    the nominal noise check, the claims, the figures (paths relative to the markdown)."""
    summ = summarize(rows, laws)
    n_sc = len({r['seed'] for r in rows})
    lines = ['# Monte Carlo study', '',
             (f'{n_sc} seeded scenarios x {len(laws)} laws, made with `{command}`; every number below '
              'comes from `monte_carlo.csv` beside this file (one row per scenario x law).'), '',
             '| factor | range | drawn | unit | plant parameter |', '|---|---|---|---|---|']
    for name, (lo, hi, how, unit, par) in FACTORS.items():
        lines.append(f'| {name} | {lo:g} .. {hi:g} | {how} | {unit} | {par} |')
    lines += ['', ('Every law runs on the same estimated model and the paper\'s gains; the baselines\' own gains '
                   'are their defaults except ' + ', '.join(f'{k} = {v}' for k, v in BASELINE_GAINS.items())
                   + ' (`BASELINE_GAINS` in vsa_tools/monte_carlo.py: the baseline with the lowest median rms '
                   'e_f tuned for it on seeds 1000-1029, outside the study, so that the claim below is made against '
                   'the hardest comparator; the price, fewer contacts kept on stiff surfaces, is in its rates).')]
    lines += ['', ('Success: after the start-up window, true f_n < 0 at every step, no streak of saturated '
                   f'commands longer than {RUNAWAY} s, no numerical fault; and over the whole run no supervisor '
                   'trip, judged as the controller node judges that law (its own boundary layer and tracked force '
                   'when it reports them, vsa_tools.supervised; default limits). rms e_f is the TRUE normal force '
                   'against the task\'s f_nd after the start-up window (the measured one, sensor noise included, '
                   'beside it). Medians and 90th percentiles are over every run of the law, failures included.'), '',
              ('| law | runs | success | contact kept | runaway | supervisor trip | errors | median rms e_f [N] | '
               'p90 rms e_f [N] | median rms e_f measured [N] | median max abs e_p [mm] | median TV tau [N m/s] | '
               'median wall [s] |'),
              '|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for law in laws:
        if law not in summ:
            continue
        s = summ[law]
        lines.append(f"| {law} | {s['runs']} | {100 * s['success_rate']:.1f} % | {100 * s['contact_rate']:.1f} % | "
                     f"{100 * s['runaway_rate']:.1f} % | "
                     f"{_f(100 * s['trip_rate'], '.1f') + ' %' if not math.isnan(s['trip_rate']) else 'n/a'} | "
                     f"{s['errors']} | {_f(s['median_rms_e_f'], '.4f')} | {_f(s['p90_rms_e_f'], '.4f')} | "
                     f"{_f(s['median_rms_e_f_measured'], '.4f')} | "
                     f"{_f(1e3 * s['median_max_abs_e_p'], '.3f')} | {_f(s['median_tv_tau'], '.1f')} | "
                     f"{_f(s['median_wall_time'], '.2f')} |")
    trips = trip_breakdown(rows, laws)
    used = [lim for lim in LIMITS if any(lim in trips[law] for law in laws)]
    if used:
        lines += ['', ('Supervisor trips by the limit that tripped, per law: runs (of them on the first sample, '
                       'before any command acted: the scenario starts outside the envelope). The reasons and trip '
                       'times of every run are in the CSV (trip_limit, trip_time, trip_reason).'), '',
                  '| law | ' + ' | '.join(used) + ' |', '|---|' + '---|' * len(used)]
        for law in laws:
            if law in summ:
                cells = [f'{trips[law][lim][0]} ({trips[law][lim][1]})' if lim in trips[law] else '0' for lim in used]
                lines.append(f'| {law} | ' + ' | '.join(cells) + ' |')
    for key, bins, title in (
            ('command_delay', [(f'{d}', lambda x, d=d: x == d) for d in (0, 1, 2)], 'command delay [periods]'),
            ('k_e', [('500-2000', lambda x: x < 2000), ('2000-10000', lambda x: 2000 <= x < 10000),
                     ('10000-50000', lambda x: x >= 10000)], 'k_e [N/m]'),
            ('force_std', [('0-0.1', lambda x: x < 0.1), ('0.1-0.3', lambda x: 0.1 <= x < 0.3),
                           ('0.3-0.5', lambda x: x >= 0.3)], 'force noise [N]')):
        rates = rate_by(rows, laws, key, bins)
        lines += ['', f'Success rate by {title}:', '',
                  '| law | ' + ' | '.join(label for label, _ in bins) + ' |', '|---|' + '---|' * len(bins)]
        lines += [f'| {law} | ' + ' | '.join(_f(100 * v, '.0f') + (' %' if not math.isnan(v) else '')
                                             for v in rates[law]) + ' |' for law in laws if law in summ]
    if nominal:
        ratios = noise_ratios(nominal)
        lines += ['', (f'Nominal plant (the paper\'s), torque total variation without and with {NOISE_CHECK_STD} '
                       'N force noise:'), '',
              '| law | TV noiseless [N m/s] | TV noisy [N m/s] | ratio |', '|---|---|---|---|']
        for law in laws:
            tv = {round(_num(r['force_std']), 9): _num(r['tv_tau']) for r in nominal if r['law'] == law}
            if tv:
                lines.append(f"| {law} | {_f(tv.get(0.0, math.nan), '.1f')} | "
                             f"{_f(tv.get(NOISE_CHECK_STD, math.nan), '.1f')} | "
                             f"{_f(ratios.get(law, math.nan), '.1f')} |")
    lines += ['', '| claim | verdict | evidence |', '|---|---|---|']
    lines += [f'| {c.text} | {c.verdict} | {c.evidence} |' for c in check_claims(summ, nominal)]
    for p in figures:
        lines += ['', f'![{p.stem}]({os.path.relpath(p, path.parent)})']
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines) + '\n')
    return path


def run_study(n_scenarios: int, laws: Sequence[str], duration: float, out: Path, client, first_seed: int = 0,
              base: str | Path | Mapping[str, Any] = BASE_PARAMS, startup: float = STARTUP, command: str = '',
              progress: Progress | None = console_progress) -> dict[str, Any]:
    """The whole study: runs, CSVs (out/monte_carlo.csv, out/monte_carlo_nominal.csv), plots
    (out/figures/monte_carlo_*.png) and out/monte_carlo.md. Returns the paths and the rows."""
    check_laws(laws)
    if duration <= startup:
        raise ValueError(f'duration: {duration!r} s must exceed the start-up window {startup!r} s')
    params = study_params(base)
    tasks = study_tasks(range(first_seed, first_seed + n_scenarios), laws, duration, params, startup)
    tasks += nominal_tasks(laws, duration, params, startup)
    results = run_tasks(client, tasks, progress)
    rows, nominal = results[:-2 * len(laws)], results[-2 * len(laws):]
    out = Path(out)
    csv_path = write_csv(rows, out / 'monte_carlo.csv')
    nominal_path = write_csv(nominal, out / 'monte_carlo_nominal.csv', NOMINAL_COLUMNS)
    figures = write_plots(rows, laws, out / 'figures')
    md = write_markdown(rows, nominal, laws, out / 'monte_carlo.md', command, figures)
    return {'csv': csv_path, 'nominal_csv': nominal_path, 'figures': figures, 'markdown': md, 'rows': rows,
            'nominal': nominal}


def main(argv: list[str] | None = None) -> int:
    from vsa_controller.laws import LAW_NAMES, available
    ap = argparse.ArgumentParser(prog='vsa_monte_carlo', description=__doc__.split('\n\n')[0])
    ap.add_argument('--scenarios', type=int, default=500, help='number of seeded scenarios (default 500)')
    ap.add_argument('--first-seed', type=int, default=0, help='seeds are first-seed .. first-seed + N - 1')
    ap.add_argument('--duration', type=float, default=4.0, help='simulated seconds per run (default 4)')
    ap.add_argument('--laws', default=','.join(n for n in LAW_NAMES if available(n)),
                    help='comma-separated laws (default: every law available here)')
    ap.add_argument('--out', type=Path, default=Path('docs'), help='output folder (default docs)')
    ap.add_argument('--params', default=BASE_PARAMS, help=f'base scenario params YAML (default {BASE_PARAMS})')
    ap.add_argument('--startup', type=float, default=STARTUP, help=f'start-up window [s] (default {STARTUP})')
    ap.add_argument('--scheduler', help='address of an existing dask scheduler, e.g. tcp://host:8786 '
                                        '(default: a LocalCluster on this machine)')
    ap.add_argument('--workers', type=int, help='LocalCluster workers (default: every core)')
    args = ap.parse_args(argv)
    laws = [s.strip() for s in args.laws.split(',') if s.strip()]
    if args.scenarios < 1:
        ap.error(f'--scenarios {args.scenarios}: must be >= 1')
    try:
        check_laws(laws)
    except ValueError as err:
        ap.error(f'--laws: {err}')
    command = 'vsa_monte_carlo ' + ' '.join(argv if argv is not None else sys.argv[1:])
    t0 = time.perf_counter()
    with make_client(args.scheduler, args.workers) as client:
        print(f'dask: {client}', flush=True)
        res = run_study(args.scenarios, laws, args.duration, args.out, client, args.first_seed, args.params,
                        args.startup, command.strip())
    wall = time.perf_counter() - t0
    runs = len(res['rows']) + len(res['nominal'])
    per = np.median([r['wall_time'] for r in res['rows']])
    print(f"{runs} runs in {wall:.0f} s wall; median {per:.2f} s per {args.duration} s run (one worker)")
    for key in ('csv', 'nominal_csv', 'markdown'):
        print(f'wrote {res[key]}')
    for p in res['figures']:
        print(f'wrote {p}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
