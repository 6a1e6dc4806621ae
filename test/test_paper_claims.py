"""The paper's Section 4 claims on a short run, and the report's metrics on known signals.

Yao, Chan and Wang, Automatica 30(9), 1994, Section 4, Figs 3-6. The three cases run
with the ROS-free fast runner from the shipped params files (the same code path as
``scripts/run_paper.sh --fast``), for 2 s (half the motion period, a whole force period);
every claim of ``report.check_claims`` must hold. The metrics are checked first on
synthetic recordings whose answers are known in closed form.
"""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsa_tools import report
from vsa_tools.fast_run import load_params, run_scenario
from vsa_tools.recording import REQUIRED, Recording

T = 0.0025          # [s] the paper's sample time
RTOL_DFT = 1e-2     # relative error allowed for the DFT-based measure on sampled signals
SHORT_RUN = 2.0     # [s] simulated per case


def synthetic(t: np.ndarray, **series: np.ndarray) -> Recording:
    """A complete Recording: the given series, zeros for the other required ones."""
    N = len(t)
    base = {k: np.zeros(N) for k in REQUIRED}
    base.update(t=t, q=np.zeros((N, 2)), qd=np.zeros((N, 2)), tau=np.zeros((N, 2)), s=np.zeros((N, 2)),
                delta_r=np.zeros((N, 2)), e_p=np.zeros((N, 1)), e_f=np.zeros((N, 1)), f_n=-np.ones((N, 1)),
                beta_hat=np.full((N, 1), 0.002), truth_f_n=-np.ones(N))
    base.update(series)
    rec = Recording(base, {'params': {'vsa_plant_sim': {'surface.k_e': 5000.0}}})
    rec.check()
    return rec


def test_rms_and_max_of_sines() -> None:
    t = np.arange(1600) * T                     # 4 s: whole periods of 0.5 Hz and 2 Hz
    A_p, A_f = 3e-4, 0.7
    rec = synthetic(t, e_p=(A_p * np.sin(np.pi * t))[:, None], e_f=(A_f * np.cos(4 * np.pi * t))[:, None])
    m = report.metrics(rec)
    assert_allclose(m['rms_e_p'], A_p / np.sqrt(2), rtol=1e-12)
    assert_allclose(m['rms_e_f'], A_f / np.sqrt(2), rtol=1e-12)
    assert_allclose(m['max_e_p'], A_p, rtol=1e-12)   # t = 0.5 s is a sample
    assert_allclose(m['max_e_f'], A_f, rtol=1e-12)
    assert_allclose(m['duration'], 4.0, rtol=1e-12)


def test_total_variation_of_a_square_wave() -> None:
    t = np.arange(1600) * T
    A, f, phase = 2.5, 5.0, 0.1                      # sign changes at 2 pi f t + phase = k pi, each 2 A
    square = A * np.sign(np.sin(2 * np.pi * f * t + phase))
    tau = np.column_stack([square, 0.5 * t])        # joint 2: a ramp of 0.5 N m/s
    tv = report.total_variation_rate(t, tau)
    jumps = np.floor((2 * np.pi * f * t[-1] + phase) / np.pi)   # k = 1 .. with t_k <= t_N-1 (40 here)
    assert_allclose(tv[0], jumps * 2 * A / (t[-1] - t[0]), rtol=1e-12)
    assert_allclose(tv[1], 0.5, rtol=1e-9)


def test_high_frequency_rms_separates_chatter_from_motion() -> None:
    t = np.arange(1600) * T
    slow = 3.0 * np.sin(0.5 * np.pi * t) + 0.7 * t   # motion-like: 0.25 Hz and a drift
    A = 0.4
    fast = A * np.sin(2 * np.pi * 50.0 * t)
    hf = report.high_frequency_rms(t, np.column_stack([slow + fast, slow]))
    assert_allclose(hf[0], A / np.sqrt(2), rtol=RTOL_DFT)
    assert hf[1] < 1e-2 * A


def test_k_f_hat_end_and_crossing_time() -> None:
    t = np.arange(800) * T
    beta = np.interp(t, [0.0, 1.0, 2.0], [0.002, 0.0002 - 1e-5, 0.0001])
    m = report.metrics(synthetic(t, beta_hat=beta[:, None]))
    assert_allclose(m['k_f_hat_start'], 0.002)
    assert_allclose(m['k_f_hat_end'], beta[-1])
    assert_allclose(m['k_f_true'], 1 / 5000.0)
    t_cross = (0.002 - 0.0002) / (0.002 - 0.00019)   # on the first segment
    assert t_cross - T <= m['k_f_hat_cross_time'] <= t_cross + T


def _good_metrics() -> dict[int, dict]:
    base = dict(max_e_p=3e-4, max_f_n=-4.8, contact_lost_steps=0, k_f_hat_start=0.002, k_f_hat_end=2.5e-4,
                k_f_true=2e-4, tv_tau=[2.0, 2.0], hf_rms_tau=[0.002, 0.001], rms_e_f=0.05, max_e_f=0.3)
    return {1: dict(base), 2: {**base, 'tv_tau': [1000.0, 2000.0], 'hf_rms_tau': [2.0, 3.0], 'rms_e_f': 0.07},
            3: {**base, 'k_f_hat_end': 0.002, 'rms_e_f': 1.0}}


@pytest.mark.parametrize('case, key, value, broken', [
    (1, 'max_e_p', 5e-3, 0), (3, 'max_f_n', 0.1, 1), (2, 'k_f_hat_end', 0.0015, 2),
    (2, 'tv_tau', [15.0, 2000.0], 3), (1, 'rms_e_f', 0.08, 4), (3, 'rms_e_f', 0.12, 5)])
def test_each_claim_fails_when_its_numbers_do(case: int, key: str, value, broken: int) -> None:
    ms = _good_metrics()
    assert all(ok for _, ok, _ in report.check_claims(ms))
    ms[case][key] = value
    verdicts = [ok for _, ok, _ in report.check_claims(ms)]
    assert verdicts == [i != broken for i in range(len(verdicts))]


def test_table_and_figures_are_written(tmp_path) -> None:
    t = np.arange(400) * T
    recs = {c: synthetic(t, e_f=(0.1 * c * np.sin(2 * np.pi * t))[:, None],
                         truth_phi=3 * np.pi / 8 - np.pi / 8 * np.cos(np.pi * t / 2),
                         q=np.column_stack([0.9 + 0.1 * t, -2.0 + 0.1 * t])) for c in (1, 2, 3)}
    ms, claims, paths = report.report(recs, tmp_path)
    md = (tmp_path / 'results.md').read_text()
    assert 'DOES NOT HOLD' in md                    # synthetic case 2 does not chatter
    rows = (tmp_path / 'results.csv').read_text().strip().splitlines()
    assert len(rows) == 4 and rows[1].startswith('1,')
    for p in paths:
        assert p.exists() and p.stat().st_size > 0


@pytest.fixture(scope='module')
def paper_runs() -> dict[int, Recording]:
    return {c: run_scenario(f'config/paper_case{c}.yaml', SHORT_RUN) for c in (1, 2, 3)}


def test_recordings_are_complete(paper_runs: dict[int, Recording]) -> None:
    for rec in paper_runs.values():
        rec.check()
        assert len(rec) == round(SHORT_RUN / T)
        assert_allclose(np.diff(rec['t']), T, atol=1e-9)


def test_paper_claims_hold_on_a_short_run(paper_runs: dict[int, Recording]) -> None:
    ms = {c: report.metrics(r) for c, r in paper_runs.items()}
    failed = [(claim, ev) for claim, ok, ev in report.check_claims(ms) if not ok]
    assert not failed, failed


def test_params_files_give_the_three_cases() -> None:
    got = {c: load_params(f'config/paper_case{c}.yaml')['vsa_controller'] for c in (1, 2, 3)}
    assert [got[c]['switching'] for c in (1, 2, 3)] == ['sat', 'sgn', 'sat']
    assert [got[c]['adaptation'] for c in (1, 2, 3)] == ['adaptive', 'adaptive', 'fixed']
    assert_allclose(got[1]['Delta'], [0.01, 0.015])
    assert_allclose(got[3]['beta_hat_0'], [0.002])
