"""Contact establishment for the robust VSA law: approach, detect, ramp, track; and the
stiffness identified on the way.

Beyond Yao, Chan and Wang, Automatica 30(9), 1994, whose Section 4 starts in contact with
the full f_nd(0) demanded at once (with r_f(0) 1 mm inside a k_e = 50000 N/m surface the
start reads -50 N). Phases (m normal directions, all arrays (m,)):

- APPROACH: no force demanded; the normal design function is a constant speed toward the
  surface, z_f = -v_a (normals point to the free side, so r_f decreases). z_f' = 0 exactly,
  so (21)-(22) carry no ^K_e term and no delta_Ke bound: nothing about the stiffness is
  used before contact.
- contact is detected when every filtered |f_n| >= f_det for t_det; the touch point
  (r_f0, f_0) is stored and RAMP starts at t_c.
- RAMP: f_d(t) = f_s + (f_nd(t) - f_s) h(sigma), sigma = (t - t_c)/t_ramp, from
  f_s = min(f_n(t_c), f_t), the force measured at detection but at least the light touch
  force f_t = -touch_force, to the task's f_nd(t), with the quintic smoothstep
  h = 10 sigma^3 - 15 sigma^4 + 6 sigma^5 (h, h', h'' vanish at both ends, so f_d, f_d',
  f_d'' of (16), (21) are continuous).
- TRACK (sigma >= 1): f_d = f_nd(t), the paper's task.
- Why from the measured force, also when the start presses harder than the task: f_d then
  starts where the force is (e_f = 0 at t_c, up to the filtered touch force), so neither a
  gentle touch nor an overloaded start puts a step into the force loop. A step release of
  |f_s - f_nd| on a stiff surface is a step of the normal speed r_f' = -D_f e_f of (16)
  that the delayed loop overshoots (lift-off); the ramp releases the overload within
  t_ramp instead, with |f_d'| <= 15/8 |f_s - f_nd| / t_ramp (the smoothstep's peak slope)
  plus |f_nd'|. For a start pressing harder than f_nd, f_d so reaches the task's force
  within t_ramp (the force follows as fast as the law's release allows, see (R5) of
  ``vsa_controller.robust``), a light touch is loaded smoothly; no start asks for more
  than it reads.
- In RAMP or TRACK, |f_n| < contact_threshold for t_lost sends it back to APPROACH.

Stiffness identification (least squares). While ramping, each normal's samples
(r_f - r_f0, f_n - f_0) from the touch point on are fitted by a line through least squares,
k_e,id = |S_rf| / S_rr with S_rf, S_rr the centred sums (f_n = k_e (r_f - r_fe) of (8), so
the unknown r_fe drops out of the slope; r_f comes from the known surface geometry and q,
which carry no noise worth the name, so force noise averages out instead of biasing it).
It is used once the force has moved by |f_n - f_0| >= f_id from the touch point (enough
excitation) and the fit is sure enough: with the residual variance
sigma^2 = (S_ff - S_rf^2 / S_rr) / (N - 2), the slope's standard error sigma / sqrt(S_rr)
must be at most rho_k / 3 of the slope (three standard errors inside the relative error
bound rho_k = ``robust.k_e_rel_error`` that the law then assumes; filter lag and
nonlinearity enlarge the residuals, so they delay the identification rather than spoil
it); N >= 5. The estimate is clipped to the prior interval [k_lo, k_hi] of (10),
and held from TRACK on (a normal not yet identified when the ramp ends keeps learning in
TRACK until it is).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

APPROACH, RAMP, TRACK = 0, 1, 2
RAMP_SLOPE = 15.0 / 8.0
"""max |dh/dsigma| of the smoothstep h (at sigma = 1/2): |f_d'| <= RAMP_SLOPE |f_nd - f_s| / t_ramp + |f_nd'|."""
PHASE_NAMES = ('approach', 'ramp', 'track')


@dataclass(frozen=True)
class PhaseState:
    """phase (APPROACH/RAMP/TRACK); t_above, t_below [s]: when the current run of
    |f_n| above f_det (APPROACH) / below the contact threshold (RAMP, TRACK) began (nan:
    none); t_c [s] the ramp's start; r_f0 (m,) [m], f_0 (m,) [N] the touch point;
    k_e_id (m,) [N/m] the identified stiffness (nan: not yet); f_start (m,) [N] where the
    ramp starts; sums (m, 6) the least-squares sums [N, sum dr, sum df, sum dr^2, sum dr df,
    sum df^2] of the identification (dr = r_f - r_f0, df = f_n - f_0)."""

    phase: int
    t_above: float
    t_below: float
    t_c: float
    r_f0: np.ndarray
    f_0: np.ndarray
    k_e_id: np.ndarray
    f_start: np.ndarray | None = None
    sums: np.ndarray | None = None

    @classmethod
    def initial(cls, m: int) -> PhaseState:
        nan_m = np.full(m, np.nan)
        return cls(APPROACH, np.nan, np.nan, np.nan, nan_m, nan_m.copy(), nan_m.copy(), nan_m.copy(), np.zeros((m, 6)))


def least_squares_slope(sums: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """|slope| (m,) of the line fitted to the samples behind sums (m, 6), and its relative
    standard error (m,) (nan where undefined): S_rr = sum dr^2 - (sum dr)^2 / N,
    S_rf = sum dr df - sum dr sum df / N, S_ff = sum df^2 - (sum df)^2 / N."""
    N, Sr, Sf, Srr, Srf, Sff = sums.T
    with np.errstate(invalid='ignore', divide='ignore'):
        S_rr, S_rf, S_ff = Srr - Sr * Sr / N, Srf - Sr * Sf / N, Sff - Sf * Sf / N
        slope = np.where(S_rr > 0, np.abs(S_rf) / S_rr, np.nan)
        var = np.maximum(S_ff - S_rf * S_rf / S_rr, 0.0) / (N - 2)
        rel = np.where((N > 2) & (slope > 0), np.sqrt(var / S_rr) / slope, np.nan)
    return slope, rel


@dataclass(frozen=True)
class PhaseSettings:
    """f_det [N], t_det [s], t_lost [s], t_ramp [s], f_id [N], the contact threshold [N],
    the prior stiffness interval k_lo, k_hi (m,) [N/m], the touch force f_t [N] (> 0) and
    the relative error bound rho_k of the identified stiffness."""

    detect_force: float
    detect_time: float
    lost_time: float
    ramp_time: float
    id_force: float
    contact_threshold: float
    k_lo: np.ndarray
    k_hi: np.ndarray
    touch_force: float = 1.0
    id_rel_error: float = 0.3


def smoothstep(sigma: float) -> tuple[float, float, float]:
    """h(sigma) = 10 s^3 - 15 s^4 + 6 s^5 on [0, 1] (0 before, 1 after) and dh/ds, d2h/ds2."""
    if sigma <= 0.0:
        return 0.0, 0.0, 0.0
    if sigma >= 1.0:
        return 1.0, 0.0, 0.0
    s = sigma
    return (s ** 3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2, 60 * s * (1 - s) * (1 - 2 * s))


def desired_force(ps: PhaseState, t: float, f_nd: tuple[np.ndarray, np.ndarray, np.ndarray], touch_force: float,
                  ramp_time: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(f_d, f_d', f_d'') (m,) [N], [N/s], [N/s^2] of the phase (module docstring)."""
    f, fd, fdd = f_nd
    if ps.phase == APPROACH:
        return np.full_like(f, -touch_force), np.zeros_like(f), np.zeros_like(f)
    f_t = ps.f_start
    h, h1, h2 = smoothstep((t - ps.t_c) / ramp_time)
    w, w1, w2 = h, h1 / ramp_time, h2 / ramp_time ** 2
    gap = f - f_t
    return f_t + w * gap, w * fd + w1 * gap, w * fdd + 2.0 * w1 * fd + w2 * gap


def advance(ps: PhaseState, t: float, f_n: np.ndarray, r_f: np.ndarray, cfg: PhaseSettings) -> PhaseState:
    """The phase after seeing the filtered f_n (m,) [N] and r_f (m,) [m] at t [s]."""
    mag = np.abs(f_n)
    if ps.phase == APPROACH:
        if np.all(mag >= cfg.detect_force):
            t_above = t if np.isnan(ps.t_above) else ps.t_above
            if t - t_above >= cfg.detect_time - 1e-12:
                f_s = np.minimum(f_n, -cfg.touch_force)
                return PhaseState(RAMP, np.nan, np.nan, t, r_f.copy(), f_n.copy(), ps.k_e_id, f_s,
                                  np.zeros((r_f.size, 6)))
            return PhaseState(APPROACH, t_above, np.nan, ps.t_c, ps.r_f0, ps.f_0, ps.k_e_id, ps.f_start, ps.sums)
        return PhaseState(APPROACH, np.nan, np.nan, ps.t_c, ps.r_f0, ps.f_0, ps.k_e_id, ps.f_start, ps.sums)
    if np.any(mag < cfg.contact_threshold):
        t_below = t if np.isnan(ps.t_below) else ps.t_below
        if t - t_below >= cfg.lost_time - 1e-12:
            return PhaseState(APPROACH, np.nan, np.nan, ps.t_c, ps.r_f0, ps.f_0, ps.k_e_id, ps.f_start, ps.sums)
    else:
        t_below = np.nan
    phase = TRACK if t - ps.t_c >= cfg.ramp_time else ps.phase
    k_e_id, sums = ps.k_e_id, ps.sums
    learn = np.full(r_f.size, ps.phase == RAMP) | np.isnan(k_e_id)
    if np.any(learn):
        dr, df = r_f - ps.r_f0, f_n - ps.f_0
        sums = ps.sums + learn[:, None] * np.stack([np.ones_like(dr), dr, df, dr * dr, dr * df, df * df], axis=1)
        slope, rel = least_squares_slope(sums)
        ok = learn & (np.abs(df) >= cfg.id_force) & (sums[:, 0] >= 5) & (rel <= cfg.id_rel_error / 3.0)
        if np.any(ok):
            k_e_id = k_e_id.copy()
            k_e_id[ok] = np.clip(slope[ok], cfg.k_lo[ok], cfg.k_hi[ok])
    return PhaseState(phase, np.nan, t_below, ps.t_c, ps.r_f0, ps.f_0, k_e_id, ps.f_start, sums)
