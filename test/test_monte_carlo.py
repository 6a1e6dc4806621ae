"""The Monte Carlo study (vsa_tools.monte_carlo): seeds -> scenarios, the metrics against
closed forms, and a small study through a real dask LocalCluster of 2 worker processes on
127.0.0.1 (CSV columns, one row per scenario x law, plots, markdown, reproducible by seed)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vsa_tools import monte_carlo as mc
from vsa_tools import supervised
from vsa_tools.fast_run import load_params, world_config
from vsa_tools.recording import Recording


def test_a_seed_is_a_reproducible_scenario_inside_the_factor_ranges():
    assert mc.scenario(17) == mc.scenario(17) and mc.scenario(17) != mc.scenario(18)
    draws = [mc.scenario(s) for s in range(300)]
    for name, (lo, hi, how, _, _) in mc.FACTORS.items():
        v = np.array([getattr(d, name) for d in draws])
        assert v.min() >= lo and v.max() <= hi, name
        assert v.max() - v.min() > 0.8 * (hi - lo) if how != 'log-uniform' else True
    k = np.log10([d.k_e for d in draws])
    assert k.min() < 2.85 and k.max() > 4.55 and abs(np.median(k) - 3.85) < 0.2    # log-uniform over 500..50000
    assert {d.command_delay for d in draws} == {0, 1, 2}
    with pytest.raises(ValueError, match='seed'):
        mc.scenario(-1)


def test_a_scenario_sets_the_plant_and_leaves_the_controllers_knowledge():
    sc = mc.scenario(3)
    params = load_params('config/paper_case1.yaml', mc.overrides(sc, 'arc'))
    cfg, _ = world_config(params['vsa_plant_sim'])
    assert (cfg.surface.k_e, cfg.surface.mu, cfg.inertia_scale) == (sc.k_e, sc.mu, (sc.inertia_scale,))
    assert cfg.surface.r_fe == pytest.approx(0.0008 + sc.r_fe_offset)
    assert (cfg.noise.force_std, cfg.noise.qd_std, cfg.noise.seed) == ((sc.force_std,), (sc.qd_std,), 3)
    base = load_params('config/paper_case1.yaml')['vsa_controller']
    assert params['vsa_controller'] == {**base, 'law': 'arc'}


def test_the_study_tunes_the_baselines_unless_the_params_file_does():
    params = mc.study_params()
    for key, value in mc.BASELINE_GAINS.items():
        assert params['vsa_controller'][key] == value
    base = load_params(mc.BASE_PARAMS)
    assert {k: v for k, v in params['vsa_controller'].items() if k not in mc.BASELINE_GAINS} == base['vsa_controller']
    own = load_params(mc.BASE_PARAMS, {'vsa_controller': {'hybrid_pi.K_P_f': [0.7]}})
    assert mc.study_params(own)['vsa_controller']['hybrid_pi.K_P_f'] == [0.7]


def synthetic(n=400, T=0.0025, f_n=None, saturated=None, tau=None, noise=0.0):
    """A recording of the paper's law ('vsa', default supervisor limits): measured f_n = -10 N
    (+ noise), e_f = 0.3 N measured, so f_nd = -10.3 N and the true error truth_f_n + 10.3."""
    t = np.arange(n) * T
    f_meas = np.full((n, 1), -10.0) + noise * np.random.default_rng(0).standard_normal((n, 1))
    return Recording({'t': t, 'e_f': f_meas + 10.3, 'e_p': np.full((n, 1), 0.002),
                      'f_n': f_meas, 's': np.zeros((n, 2)), 'q': np.tile([1.0, -2.0], (n, 1)), 'qd': np.zeros((n, 2)),
                      'tau': np.zeros((n, 2)) if tau is None else tau,
                      'truth_f_n': np.full(n, -10.0) if f_n is None else f_n,
                      'saturated': np.zeros(n) if saturated is None else saturated,
                      'contact_lost': np.zeros(n)}, {'sample_time': T, 'params': load_params(mc.BASE_PARAMS)})


def test_metrics_and_verdict_against_closed_forms():
    n, T = 4000, 0.0025                      # 10 s; start-up 0.5 s
    t = np.arange(n) * T
    A, f = 0.5, 20.0                         # square wave on joint 1: TV per second 4 A f
    tau = np.zeros((n, 2))
    tau[:, 0] = A * np.sign(np.sin(2 * np.pi * f * t + 0.1))
    m = mc.evaluate(synthetic(n, tau=tau), startup=0.5)
    assert m['success'] and m['contact_kept'] and not m['saturation_runaway'] and m['faults'] == 0
    assert m['rms_e_f'] == pytest.approx(0.3) and m['max_abs_e_p'] == pytest.approx(0.002)
    assert m['rms_e_f_measured'] == pytest.approx(0.3) and not m['supervisor_tripped'] and m['trip_reason'] == ''
    # sensor noise is not force error: the true error stays 0.3 N, the measured one grows to
    # sqrt(0.3^2 + 0.2^2) (the noise's own rms, 0.2 N)
    noisy = mc.evaluate(synthetic(n, tau=tau, noise=0.2), startup=0.5)
    assert noisy['rms_e_f'] == pytest.approx(0.3, abs=1e-12)
    assert noisy['rms_e_f_measured'] == pytest.approx(np.hypot(0.3, 0.2), rel=0.03)
    assert m['tv_tau'] == pytest.approx(4 * A * f, rel=0.006)      # +- one switch in 9.5 s
    n = 400                                  # 1 s; start-up 0.5 s -> steps 200..399
    # contact lost once after the start-up window fails the run; before it does not
    f_n = np.full(n, -10.0)
    f_n[50] = 0.0
    assert mc.evaluate(synthetic(f_n=f_n), startup=0.5)['success']
    f_n[300] = 0.0
    assert not mc.evaluate(synthetic(f_n=f_n), startup=0.5)['contact_kept']
    # saturation: a 0.1 s streak is tolerated, one step more is a runaway
    sat = np.zeros(n)
    sat[250:290] = 1
    assert not mc.evaluate(synthetic(saturated=sat), startup=0.5)['saturation_runaway']
    sat[290] = 1
    assert mc.evaluate(synthetic(saturated=sat), startup=0.5)['saturation_runaway']
    assert mc.longest_streak(np.array([1, 1, 0, 1, 1, 1, 0])) == 3
    # the supervisor's verdict, as the node gives it (default limits): a saturation of 0.05 s
    # (saturation_time) trips it, with the limit, time and reason in the row
    sat = np.zeros(n)
    sat[100:130] = 1                          # from t = 0.25 s: trips 0.05 s later (+- one step)
    m = mc.evaluate(synthetic(saturated=sat), startup=0.5)
    assert m['supervisor_tripped'] and not m['success'] and not m['saturation_runaway']
    assert m['trip_limit'] == 'saturation_time' and 0.3 - 1e-9 <= m['trip_time'] <= 0.3025 + 1e-9
    assert 'torque saturated' in m['trip_reason'] and not m['trip_at_start']


def test_claims_are_checked_from_the_numbers():
    summ = {'robust_vsa': {'contact_rate': 1.0, 'runs': 10, 'median_rms_e_f': 0.04},
            'hybrid_pi': {'median_rms_e_f': 0.2}, 'arc': {'median_rms_e_f': 0.09}}
    nominal = [{'law': 'robust_vsa', 'force_std': 0.0, 'tv_tau': 4.0},
               {'law': 'robust_vsa', 'force_std': 0.05, 'tv_tau': 24.0}]
    verdicts = [c.verdict for c in mc.check_claims(summ, nominal)]
    assert verdicts == ['holds', 'holds', 'DOES NOT HOLD']            # 0.04 / 0.09 = 0.44; 24 / 4 = 6
    assert [c.verdict for c in mc.check_claims({'arc': {'median_rms_e_f': 0.1}}, [])] == ['not checked'] * 3


LAWS = ['vsa', 'arc', 'robust_vsa']
SEEDS = 2
DURATION = 0.75


@pytest.fixture(scope='module')
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp('mc')
    with mc.make_client(workers=2, processes=True) as local:
        address = local.scheduler.address
        assert address.startswith('tcp://127.0.0.1:') and len(local.scheduler_info()['workers']) == 2
        # the study itself goes through the --scheduler path: a client on an existing cluster
        with mc.make_client(scheduler=address) as client:
            ticks = []
            res = mc.run_study(SEEDS, LAWS, DURATION, out, client, first_seed=5, command='test',
                               progress=lambda done, total, _: ticks.append((done, total)))
    return out, res, ticks


def test_the_study_writes_one_row_per_scenario_and_law_and_every_artefact(study):
    out, res, ticks = study
    rows = mc.read_csv(out / 'monte_carlo.csv')
    assert tuple(rows[0]) == mc.COLUMNS
    assert sorted((r['seed'], r['law']) for r in rows) == sorted((str(s), law) for s in (5, 6) for law in LAWS)
    assert all(r['error'] == '' for r in rows)
    nominal = mc.read_csv(out / 'monte_carlo_nominal.csv')
    assert sorted((r['law'], float(r['force_std'])) for r in nominal) == sorted(
        (law, std) for law in LAWS for std in (0.0, mc.NOISE_CHECK_STD))
    total = SEEDS * len(LAWS) + 2 * len(LAWS)
    assert ticks[-1] == (total, total) and len(ticks) == total               # progress on every run
    for p in res['figures']:
        assert p.is_file() and p.stat().st_size > 5000 and p.parent == out / 'figures'
    md = (out / 'monte_carlo.md').read_text()
    assert all(f'| {law} | 2 |' in md for law in LAWS)
    assert md.count('| robust_vsa ') >= 5 and 'robust_vsa keeps contact' in md   # tables and the claims
    for r in rows:                              # the supervisor's verdict in every row
        assert r['supervisor_tripped'] in ('True', 'False')
        tripped = r['supervisor_tripped'] == 'True'
        assert (r['trip_limit'] in supervised.LIMITS) == tripped and (r['trip_reason'] != '') == tripped
        assert (float(r['trip_time']) >= 0) == tripped
    assert all(f'figures/{p.name}' in md for p in res['figures'])


def test_every_row_reruns_alone_from_its_seed(study):
    out, _, _ = study
    base = mc.study_params()
    row = next(r for r in mc.read_csv(out / 'monte_carlo.csv') if r['seed'] == '6' and r['law'] == 'arc')
    again = mc.run_one(mc.Task(6, 'arc', DURATION, base))
    for key in ('k_e', 'mu', 'force_std', 'command_delay', 'rms_e_f', 'max_abs_e_p', 'tv_tau', 'max_abs_f_n'):
        assert float(row[key]) == pytest.approx(float(again[key]), rel=1e-12, abs=0), key
    assert row['success'] == str(again['success'])


def test_the_summary_is_the_rows_and_the_nominal_plant_keeps_contact(study):
    out, res, _ = study
    rows = mc.read_csv(out / 'monte_carlo.csv')
    summ = mc.summarize(rows, LAWS)
    md = (out / 'monte_carlo.md').read_text()
    for law in LAWS:
        mine = [r for r in rows if r['law'] == law]
        rate = np.mean([r['success'] == 'True' for r in mine])
        assert summ[law]['success_rate'] == rate
        assert f"| {law} | {len(mine)} | {100 * rate:.1f} % |" in md
        med = np.median([float(r['rms_e_f']) for r in mine])
        assert math.isclose(summ[law]['median_rms_e_f'], med)
    # the claim this small study can check: the paper's plant, without noise, keeps contact for
    # every law, and a little force noise raises the torque variation of the sliding laws
    for r in res['nominal']:
        assert r['contact_kept'] and r['error'] == '', r
    ratios = mc.noise_ratios(res['nominal'])
    assert set(ratios) == set(LAWS) and all(v > 1.0 for v in ratios.values())
