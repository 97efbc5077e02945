//! Metrics over the scenario's metrics window `[t0, t1]`, computed from a recorded
//! [`Trace`]. Every metric of DESIGN.md "Metrics" that can be derived from the
//! trajectory is computed here, and only here (controller cost such as update times
//! and fallbacks is measured by the runner, not from the trace).
//!
//! # Units
//! Angles rad, speeds rad/s, torques N·m, energies J, times s.
//!
//! # Trace semantics and exactness
//! Rows are written at every sample instant and at every mode switch (event rows; an
//! event row may share its time with another row). The modes (`mode_r`, `mode_b`) and
//! the motor torque `t_m` of a row hold from that row until the next row, so they are
//! piecewise constant and integrals of them (stuck time, ∫T_m² dt) are **exact**.
//! `phi_r`, `phi_b`, `e_in`, `e_visc`, `e_fric` are integrated by the solver, so
//! means and energies taken as differences of them are exact to solver accuracy, not
//! sampled. Only the extrema (`*_max`, `*_min`, hence `speed_ratio` and `ssi`) are
//! sampled: they are taken over the recorded rows (samples and events).
//!
//! # Window edges
//! The window edges normally coincide with sample rows. An edge within
//! `1e-9·max(1, |t|)` s of a row time is snapped to it (absorbs round-off in
//! `k·sample_time`). Otherwise the window is *clipped*: piecewise-constant intervals
//! are cut at the edge (exact), and the continuous columns (angles, speeds, cumulative
//! energies) are interpolated linearly between the two rows bracketing the edge (an
//! approximation of order dt²; the interpolated edge speeds also take part in the
//! extrema). The window must lie inside the trace's time span.
//!
//! # Interval conventions
//! Durations are measured on `[t0, t1]`. Counted things (mode switches, stick onsets)
//! are the rows with `t0 < t <= t1`, compared with the row before each: the state in
//! effect at `t0` is the starting state, so a switch exactly at `t0` belongs to the
//! window before. This makes counts and durations additive over adjacent windows.
//! A torque set by a row at exactly `t1` is not in effect inside the window and does
//! not count for `torque_peak`.
//!
//! # Top drive (`[drive]`)
//! With the drive's inner loop the motor torque changes at every drive sub-step (2 ms),
//! between the rows; the row's `t_m` is the torque applied from the row on (what a drive
//! logs at the sample instant), and the trace carries the sub-steps' cumulative ∫T_m dt,
//! ∫T_m² dt and per-row-interval peak |T_m|. Then `torque_rms` = sqrt(Δ∫T_m² dt / (t1 -
//! t0)) and `torque_std` = sqrt(Δ∫T_m² dt/(t1 - t0) - T̄_m²) are exact over the
//! sub-steps (the moments' difference loses about rms²/std² ulps; the cumulative
//! columns are interpolated linearly at a window edge that is not a row), and
//! `torque_peak` is the largest |T_m| of the sub-steps in the row intervals that
//! overlap the window (a drive's rating is checked against that). `energy` is e_in,
//! exact either way; `energy_positive` takes the row's `t_m` on an interval where w_r
//! changes sign between rows (fixed-step solvers only; the event solvers record the
//! crossing).
//!
//! # Context-dependent metrics
//! [`compute`] takes a [`MetricsContext`]: the speed set-point the run is judged
//! against (for `tracking_error`) and the period of the lowest torsional mode, which
//! sets the sliding windows of `time_to_suppress` and `ssi_p95`.
//!
//! # Sliding windows
//! Length L = [`SLIDING_WINDOW_PERIODS`]·T (three torsional periods T), started every
//! h = T/[`SLIDING_STEPS_PER_PERIOD`] (T/10): window j is `[τ_j, τ_j + L]`,
//! τ_j = τ_0 + j·h, for every j with τ_j + L <= t1 (within the snap tolerance). Each
//! window is evaluated by the same rules as the whole window (edges interpolated,
//! sticking = a stuck row in effect at any instant of the window, ssi = (max w_b -
//! min w_b)/(2·mean w_b) with the exact mean from phi_b). `ssi_p95` uses the windows
//! inside the metrics window (τ_0 = t0); `time_to_suppress` the windows from the start
//! of the recorded run (τ_0 = first trace time, normally t = 0) up to t1, so that it
//! measures the start-up or the recovery after a disturbance even when the metrics
//! window starts later. Its resolution is the step h.

use serde::Serialize;
use thiserror::Error;

use crate::sim::trace::Trace;

/// Suppression threshold on [`Metrics::ssi`]: a controller suppresses stick-slip on a
/// scenario when the bit never sticks in the window and `ssi <= SUPPRESSION_SSI`.
pub const SUPPRESSION_SSI: f64 = 0.1;

/// Length of the sliding windows of `time_to_suppress` and `ssi_p95`, in periods of
/// the lowest torsional mode (DESIGN.md "Metrics": three torsional periods).
pub const SLIDING_WINDOW_PERIODS: f64 = 3.0;

/// Sliding windows start every T / `SLIDING_STEPS_PER_PERIOD` (T the torsional period).
pub const SLIDING_STEPS_PER_PERIOD: f64 = 10.0;

/// At most this many sliding windows per evaluation: when T / `SLIDING_STEPS_PER_PERIOD`
/// is shorter than span / `MAX_SLIDING_WINDOWS`, the windows start every
/// span / `MAX_SLIDING_WINDOWS` instead (still [`SLIDING_WINDOW_PERIODS`]·T long).
/// The scenarios in scenarios/ need far fewer (every report is unchanged by the cap); it
/// bounds a plant with an extreme torsional period (k = 10^12 N·m/rad,
/// J_b = 10^-9 kg·m²: T = 2·10^-10 s, 2.5·10^11 windows over 5 s) that aborted with a
/// 3-24 GB allocation (tests/regression_tiny_torsional_period.rs).
pub const MAX_SLIDING_WINDOWS: f64 = 1e5;

/// Percentile of the sliding-window ssi reported as [`Metrics::ssi_p95`].
pub const SSI_PERCENTILE: f64 = 0.95;

/// What the metrics need to know beyond the trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricsContext {
    /// The set-point the run is judged against, rad/s (> 0 and finite when given): the
    /// caller passes the reference in force over the window. `None`: no speed reference
    /// (open loop), and `tracking_error` is `None`.
    pub speed_ref: Option<f64>,
    /// Period of the lowest torsional mode, s (> 0, finite): 2π/ω with ω the lowest
    /// non-rigid natural frequency of the (nominal or true, the caller's choice) plant.
    /// Sets the sliding windows: length 3·T, step T/10.
    pub torsional_period: f64,
}

impl MetricsContext {
    /// A context; checked by [`MetricsContext::validate`] when [`compute`] runs.
    pub fn new(speed_ref: Option<f64>, torsional_period: f64) -> Self {
        Self { speed_ref, torsional_period }
    }

    /// `speed_ref` finite and > 0 when given; `torsional_period` finite and > 0.
    pub fn validate(&self) -> Result<(), MetricsError> {
        if let Some(r) = self.speed_ref {
            if !(r.is_finite() && r > 0.0) {
                return Err(MetricsError::InvalidContext {
                    field: "speed_ref",
                    value: r,
                    rule: "must be finite and > 0 rad/s (None when there is no reference)",
                });
            }
        }
        let p = self.torsional_period;
        if !(p.is_finite() && p > 0.0) {
            return Err(MetricsError::InvalidContext {
                field: "torsional_period",
                value: p,
                rule: "must be finite and > 0 s",
            });
        }
        Ok(())
    }
}

/// Why metrics could not be computed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MetricsError {
    /// Window edges not finite or `t1 <= t0`.
    #[error("invalid metrics window [{t0}, {t1}]: need finite t0 < t1")]
    InvalidWindow {
        /// Window start, s.
        t0: f64,
        /// Window end, s.
        t1: f64,
    },
    /// The window is not inside the recorded time span (or the trace is empty).
    #[error("metrics window [{t0}, {t1}] is outside the recorded trace [{start}, {end}]")]
    OutsideTrace {
        /// Window start, s.
        t0: f64,
        /// Window end, s.
        t1: f64,
        /// First recorded time, s (NaN for an empty trace).
        start: f64,
        /// Last recorded time, s (NaN for an empty trace).
        end: f64,
    },
    /// A [`MetricsContext`] field out of range.
    #[error("invalid metrics context: {field} = {value} {rule}")]
    InvalidContext {
        /// Field name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The rule it breaks.
        rule: &'static str,
    },
    /// Fewer than two recorded rows with t in `[t0, t1]`.
    #[error("metrics window [{t0}, {t1}] holds {rows} recorded row(s); need at least 2")]
    TooFewRows {
        /// Window start, s.
        t0: f64,
        /// Window end, s.
        t1: f64,
        /// Rows found in the window.
        rows: usize,
    },
}

/// Metrics of one run over its metrics window. Field names are the contract of
/// `run --json` and of the benchmark rows (DESIGN.md "Metrics"); `None` and
/// non-finite values serialize as JSON `null`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// max w_b / min w_b over the window (sampled extrema). `None` (JSON `null`,
    /// "infinite") when min w_b <= 0 or the bit is stuck at any time in the window.
    pub speed_ratio: Option<f64>,
    /// True when the bit is stuck (mode_b == 0) at any instant of `[t0, t1]`.
    pub bit_sticks: bool,
    /// Stick-slip index, industry convention: (max w_b - min w_b) / (2·mean w_b),
    /// with mean w_b = [`Metrics::bit_speed_mean`]. Note that some codes use
    /// (max - min)/mean, twice this value. `+inf` (JSON `null`) when mean w_b <= 0.
    pub ssi: f64,
    /// Share of the window time with the bit stuck, in [0, 1] (exact: modes are
    /// piecewise constant between rows).
    pub stick_fraction: f64,
    /// Input work ∫ T_m w_r dt over the window = e_in(t1) - e_in(t0), J (exact to
    /// solver accuracy).
    pub energy: f64,
    /// Specific torsional energy of drilling: energy / (phi_b(t1) - phi_b(t0)), J/rad.
    /// `None` when the bit did not advance (angle advanced <= 0).
    pub energy_per_rad: Option<f64>,
    /// Largest bit speed over the window's rows, rad/s (sampled).
    pub bit_speed_max: f64,
    /// Smallest bit speed over the window's rows, rad/s (sampled).
    pub bit_speed_min: f64,
    /// Mean bit speed (phi_b(t1) - phi_b(t0)) / (t1 - t0), rad/s (exact).
    pub bit_speed_mean: f64,
    /// Mean rotary-table speed (phi_r(t1) - phi_r(t0)) / (t1 - t0), rad/s (exact).
    pub surface_speed_mean: f64,
    /// max |T_m| over the torque levels in effect during the window, N·m (with the drive's
    /// inner loop: over its sub-steps, module docs "Top drive").
    pub torque_peak: f64,
    /// sqrt(∫ T_m² dt / (t1 - t0)), N·m (exact: T_m is piecewise constant; with the
    /// drive's inner loop, over its sub-steps).
    pub torque_rms: f64,
    /// Number of rows with t0 < t <= t1 whose (mode_r, mode_b) differ from the
    /// previous row's.
    pub mode_switches: u64,
    /// Mean interval between successive bit stick onsets (rows with t0 < t <= t1 where
    /// mode_b becomes 0), s: (last onset - first onset) / (onsets - 1). `None` with
    /// fewer than 2 onsets.
    pub stick_slip_period: Option<f64>,
    /// 1 / stick_slip_period, Hz. `None` when the period is `None` (or zero).
    pub stick_slip_frequency: Option<f64>,
    /// Largest rotary-table speed over the window's rows, rad/s (sampled).
    pub surface_speed_max: f64,
    /// Smallest rotary-table speed over the window's rows, rad/s (sampled).
    pub surface_speed_min: f64,
    /// Stick-slip suppressed: the bit never sticks in the window and
    /// `ssi <= SUPPRESSION_SSI` (0.1).
    pub suppressed: bool,
    /// Relative tracking error (mean w_b - speed_ref) / speed_ref over the window,
    /// dimensionless (-0.008 = the bit runs 0.8% slow), with mean w_b =
    /// [`Metrics::bit_speed_mean`] (exact) and speed_ref the context's set-point.
    /// `None` (JSON `null`) without a speed reference.
    pub tracking_error: Option<f64>,
    /// Time-weighted standard deviation of the motor torque T_m over the window, N·m:
    /// sqrt(∫ (T_m - T̄_m)² dt / (t1 - t0)), T̄_m = ∫ T_m dt / (t1 - t0). Exact: T_m is
    /// the held (piecewise-constant) input.
    pub torque_std: f64,
    /// Positive motor work ∫ max(T_m·w_r, 0) dt over the window, J (regeneration not
    /// netted out; `energy_positive >= energy`, equal when the drive never brakes).
    /// T_m is constant on each hold interval, so on an interval where w_r keeps its
    /// sign the integrand keeps its sign and the piece is max(Δe_in, 0): exact to
    /// solver accuracy. The event solver records every zero crossing of w_r as a
    /// rotary mode switch (a row), so with it the whole metric is exact; where the
    /// recorded w_r changes sign between two rows (fixed-step solver), w_r is taken
    /// linear between them (error of order dt² on that interval).
    pub energy_positive: f64,
    /// First time (s, on the trace's clock: from the start of the run) after which
    /// every sliding window of three torsional periods up to the end of the metrics
    /// window has no sticking and ssi <= 0.1: the start τ_j of the first window of the
    /// final unbroken run of such windows (see the module docs: step T/10, windows from
    /// the first trace time to t1). `None` (JSON `null`) if the last window fails, or
    /// the run up to t1 is shorter than one window.
    pub time_to_suppress: Option<f64>,
    /// 95th percentile (nearest rank: the ceil(0.95·n)-th smallest of n) of the ssi of
    /// the sliding windows of three torsional periods inside the metrics window (step
    /// T/10, the first starting at t0), dimensionless. `None` when the metrics window
    /// is shorter than one sliding window. A window with mean w_b <= 0 has ssi = +inf,
    /// which serializes as JSON `null` too.
    pub ssi_p95: Option<f64>,
}

/// Mechanical energy balance over a window, J:
/// `input = stored_change + viscous + friction + residual`, with stored energy
/// ½J_r w_r² + ½J_b w_b² + ½k(phi_r - phi_b)².
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EnergyBalance {
    /// Input work ∫ T_m w_r dt = Δe_in, J.
    pub input: f64,
    /// Change of stored (kinetic + elastic) energy, J.
    pub stored_change: f64,
    /// Viscous dissipation Δe_visc, J.
    pub viscous: f64,
    /// Dry-friction dissipation Δe_fric, J.
    pub friction: f64,
    /// input - stored_change - viscous - friction, J (solver error; 0 ideally).
    pub residual: f64,
    /// |residual| / max(|input|, 1e-300).
    pub relative: f64,
}

/// Tolerance for snapping a window edge onto a row time, s.
fn snap_tol(t: f64) -> f64 {
    1e-9 * t.abs().max(1.0)
}

/// Resolved window on a trace.
struct Span {
    t0: f64,
    t1: f64,
    /// Last row with t <= t0: its modes / torque are in effect at t0+.
    s: usize,
    /// First row with t >= t0.
    first: usize,
    /// Last row with t <= t1.
    last: usize,
}

/// Snaps `t` onto the nearest row time when within tolerance.
fn snap(times: &[f64], t: f64) -> f64 {
    let i = times.partition_point(|&x| x < t);
    let tol = snap_tol(t);
    let mut best = t;
    let mut dist = f64::INFINITY;
    for j in [i.wrapping_sub(1), i] {
        if let Some(&x) = times.get(j) {
            let d = (x - t).abs();
            if d <= tol && d < dist {
                best = x;
                dist = d;
            }
        }
    }
    best
}

/// Validates the window and locates it; `min_rows` rows must lie in `[t0, t1]`.
fn resolve(trace: &Trace, window: (f64, f64), min_rows: usize) -> Result<Span, MetricsError> {
    let (t0, t1) = window;
    if !(t0.is_finite() && t1.is_finite() && t1 > t0) {
        return Err(MetricsError::InvalidWindow { t0, t1 });
    }
    let ts = &trace.t;
    let (start, end) = match (ts.first(), ts.last()) {
        (Some(&a), Some(&b)) => (a, b),
        _ => return Err(MetricsError::OutsideTrace { t0, t1, start: f64::NAN, end: f64::NAN }),
    };
    let (s0, s1) = (snap(ts, t0), snap(ts, t1));
    if s1 <= s0 {
        return Err(MetricsError::InvalidWindow { t0, t1 });
    }
    if s0 < start || s1 > end {
        return Err(MetricsError::OutsideTrace { t0, t1, start, end });
    }
    let sp = locate(ts, s0, s1);
    let rows = (sp.last + 1).saturating_sub(sp.first);
    if rows < min_rows {
        return Err(MetricsError::TooFewRows { t0, t1, rows });
    }
    Ok(sp)
}

/// Locates `[t0, t1]` (already snapped, inside the trace span `ts[0] <= t0 < t1`).
/// `last` may be below `first` when no row lies in the window.
fn locate(ts: &[f64], t0: f64, t1: f64) -> Span {
    let first = ts.partition_point(|&x| x < t0);
    let after_t0 = ts.partition_point(|&x| x <= t0); // >= 1 since ts[0] <= t0
    let after_t1 = ts.partition_point(|&x| x <= t1); // >= after_t0
    Span { t0, t1, s: after_t0 - 1, first, last: after_t1 - 1 }
}

/// Value of a continuous column at time `t` (inside the trace span): the row value
/// at a row time (the last such row), else linear interpolation between the
/// bracketing rows.
fn at(times: &[f64], col: &[f64], t: f64) -> f64 {
    let j = times.partition_point(|&x| x <= t).saturating_sub(1);
    if times[j] == t || j + 1 >= times.len() {
        return col[j];
    }
    let (ta, tb) = (times[j], times[j + 1]);
    col[j] + (col[j + 1] - col[j]) * (t - ta) / (tb - ta)
}

/// Max and min of a continuous column over the window's rows plus the interpolated
/// edge values when an edge is not a row time.
fn extrema(trace: &Trace, col: &[f64], sp: &Span) -> (f64, f64) {
    let mut hi = f64::NEG_INFINITY;
    let mut lo = f64::INFINITY;
    let mut take = |v: f64| {
        hi = hi.max(v);
        lo = lo.min(v);
    };
    for &v in col.get(sp.first..=sp.last).unwrap_or(&[]) {
        take(v);
    }
    for t in [sp.t0, sp.t1] {
        if trace.t.binary_search_by(|x| x.total_cmp(&t)).is_err() {
            take(at(&trace.t, col, t));
        }
    }
    (hi, lo)
}

/// Hold intervals of the window: (row i, a, b) with row i in effect on
/// `[a, b] = [max(t_i, t0), min(t_{i+1}, t1)]`, b > a.
fn pieces<'a>(ts: &'a [f64], sp: &Span) -> impl Iterator<Item = (usize, f64, f64)> + 'a {
    let (t0, t1) = (sp.t0, sp.t1);
    (sp.s..ts.len().saturating_sub(1))
        .take_while(move |&i| ts[i] < t1)
        .map(move |i| (i, ts[i].max(t0), ts[i + 1].min(t1))) // ts[i+1] exists: ts.last() >= t1 > ts[i]
        .filter(|&(_, a, b)| b > a)
}

/// Value of a continuous column at `t` inside the hold interval of row i,
/// `ts[i] <= t <= ts[i+1]`: the row's own value at its ends, linear in between.
fn in_piece(ts: &[f64], col: &[f64], i: usize, t: f64) -> f64 {
    if t == ts[i] {
        col[i]
    } else if t == ts[i + 1] {
        col[i + 1]
    } else {
        col[i] + (col[i + 1] - col[i]) * (t - ts[i]) / (ts[i + 1] - ts[i])
    }
}

/// True when the bit is stuck at any instant of the span (the row in effect at t0,
/// every row in `[t0, t1]`).
fn sticks_in(trace: &Trace, sp: &Span) -> bool {
    let lo_row = sp.s.min(sp.first);
    trace.mode_b[lo_row..=sp.last.max(sp.s)].contains(&0)
}

/// ssi of a span: (max w_b - min w_b) / (2·mean w_b), +inf when mean w_b <= 0.
fn ssi_in(trace: &Trace, sp: &Span) -> f64 {
    let ts = &trace.t;
    let mean = (at(ts, &trace.phi_b, sp.t1) - at(ts, &trace.phi_b, sp.t0)) / (sp.t1 - sp.t0);
    let (hi, lo) = extrema(trace, &trace.w_b, sp);
    if mean > 0.0 {
        (hi - lo) / (2.0 * mean)
    } else {
        f64::INFINITY
    }
}

/// The sliding windows `[τ_j, τ_j + L]`, τ_j = start + j·h, that end by `end`
/// (within the snap tolerance), evaluated as (τ_j, sticks, ssi).
fn sliding(trace: &Trace, start: f64, end: f64, period: f64) -> Vec<(f64, bool, f64)> {
    let len = SLIDING_WINDOW_PERIODS * period;
    let h = (period / SLIDING_STEPS_PER_PERIOD).max((end - start) / MAX_SLIDING_WINDOWS);
    let ts = &trace.t;
    let mut out = Vec::new();
    for j in 0u64.. {
        let a = start + j as f64 * h;
        let b = snap(ts, a + len);
        if b > end + snap_tol(end) {
            break;
        }
        let (a, b) = (snap(ts, a), b.min(end));
        if b <= a {
            continue;
        }
        let sp = locate(ts, a, b);
        out.push((a, sticks_in(trace, &sp), ssi_in(trace, &sp)));
    }
    out
}

/// Nearest-rank percentile q in (0, 1] of `v` (non-empty): the ceil(q·n)-th smallest.
fn nearest_rank(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let k = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len());
    s[k - 1]
}

/// The motor torque's (∫ T_m² dt, variance, peak) over the window from the drive's
/// sub-step log (module docs "Top drive"), or `None` without one.
fn drive_torque(trace: &Trace, sp: &Span) -> Option<(f64, f64, f64)> {
    if trace.t_m_integral.is_empty() {
        return None;
    }
    let ts = &trace.t;
    let dur = sp.t1 - sp.t0;
    let over = |col: &[f64]| at(ts, col, sp.t1) - at(ts, col, sp.t0);
    let (int, sq) = (over(&trace.t_m_integral), over(&trace.t_m_square_integral));
    let mean = int / dur;
    let var = (sq / dur - mean * mean).max(0.0);
    let peak = pieces(ts, sp).map(|(i, _, _)| trace.t_m_peak[i + 1]).fold(0.0, f64::max);
    Some((sq, var, peak))
}

/// Computes the [`Metrics`] of `trace` over `window = (t0, t1)` (s), with the set-point
/// and torsional period of `ctx`.
///
/// Errors: non-finite window or `t1 <= t0`; window outside the trace's time span
/// (after snapping edges within 1e-9 s·max(1,|t|) onto rows); fewer than 2 rows with
/// t in `[t0, t1]`; a context field out of range ([`MetricsContext::validate`]).
pub fn compute(trace: &Trace, window: (f64, f64), ctx: &MetricsContext) -> Result<Metrics, MetricsError> {
    ctx.validate()?;
    let sp = resolve(trace, window, 2)?;
    let ts = &trace.t;
    let (t0, t1) = (sp.t0, sp.t1);
    let dur = t1 - t0;

    // Piecewise-constant pieces: row i in effect on [max(t_i, t0), min(t_{i+1}, t1)].
    let mut stuck = 0.0;
    let mut t_m_sq = 0.0;
    let mut t_m_int = 0.0;
    let mut torque_peak = 0.0_f64;
    let mut energy_positive = 0.0;
    for (i, a, b) in pieces(ts, &sp) {
        let d = b - a;
        if trace.mode_b[i] == 0 {
            stuck += d;
        }
        let tm = trace.t_m[i];
        t_m_sq += tm * tm * d;
        t_m_int += tm * d;
        torque_peak = torque_peak.max(tm.abs());
        // Positive motor power on the piece (T_m constant on it).
        let (wa, wb) = (in_piece(ts, &trace.w_r, i, a), in_piece(ts, &trace.w_r, i, b));
        if wa * wb >= 0.0 {
            let de = in_piece(ts, &trace.e_in, i, b) - in_piece(ts, &trace.e_in, i, a);
            energy_positive += de.max(0.0);
        } else {
            // Unrecorded zero crossing of w_r: w_r linear between the piece's ends.
            let tz = a + d * wa / (wa - wb);
            energy_positive += (0.5 * tm * wa * (tz - a)).max(0.0) + (0.5 * tm * wb * (b - tz)).max(0.0);
        }
    }
    let t_m_mean = t_m_int / dur;
    let t_m_var: f64 = pieces(ts, &sp).map(|(i, a, b)| (trace.t_m[i] - t_m_mean).powi(2) * (b - a)).sum::<f64>() / dur;
    let (t_m_sq, t_m_var, torque_peak) = match drive_torque(trace, &sp) {
        Some(d) => d,
        None => (t_m_sq, t_m_var, torque_peak),
    };

    // Instants: stuck at any time of [t0, t1] (incl. zero-length sticks and t1).
    let bit_sticks = sticks_in(trace, &sp);

    // Counts over rows with t0 < t <= t1, i.e. indices s+1 ..= last.
    let mut mode_switches = 0u64;
    let mut onsets: Vec<f64> = Vec::new();
    #[allow(clippy::needless_range_loop)]
    for i in (sp.s + 1)..=sp.last {
        if (trace.mode_r[i], trace.mode_b[i]) != (trace.mode_r[i - 1], trace.mode_b[i - 1]) {
            mode_switches += 1;
        }
        if trace.mode_b[i] == 0 && trace.mode_b[i - 1] != 0 {
            onsets.push(ts[i]);
        }
    }
    let stick_slip_period =
        if onsets.len() >= 2 { Some((onsets[onsets.len() - 1] - onsets[0]) / (onsets.len() - 1) as f64) } else { None };
    let stick_slip_frequency = stick_slip_period.filter(|&p| p > 0.0).map(|p| 1.0 / p);

    // Exact differences of integrated columns.
    let d_phi_b = at(ts, &trace.phi_b, t1) - at(ts, &trace.phi_b, t0);
    let d_phi_r = at(ts, &trace.phi_r, t1) - at(ts, &trace.phi_r, t0);
    let energy = at(ts, &trace.e_in, t1) - at(ts, &trace.e_in, t0);
    let bit_speed_mean = d_phi_b / dur;
    let surface_speed_mean = d_phi_r / dur;
    let energy_per_rad = if d_phi_b > 0.0 { Some(energy / d_phi_b) } else { None };

    let (bit_speed_max, bit_speed_min) = extrema(trace, &trace.w_b, &sp);
    let (surface_speed_max, surface_speed_min) = extrema(trace, &trace.w_r, &sp);

    let speed_ratio = if bit_sticks || bit_speed_min <= 0.0 { None } else { Some(bit_speed_max / bit_speed_min) };
    let ssi = ssi_in(trace, &sp);
    let suppressed = !bit_sticks && ssi <= SUPPRESSION_SSI;

    let tracking_error = ctx.speed_ref.map(|r| (bit_speed_mean - r) / r);
    let period = ctx.torsional_period;
    let inner = sliding(trace, t0, t1, period);
    let ssi_p95 = if inner.is_empty() {
        None
    } else {
        Some(nearest_rank(&inner.iter().map(|w| w.2).collect::<Vec<_>>(), SSI_PERCENTILE))
    };
    let from_start = sliding(trace, ts[0], t1, period);
    let good = |w: &(f64, bool, f64)| !w.1 && w.2 <= SUPPRESSION_SSI;
    let time_to_suppress = match from_start.iter().rposition(|w| !good(w)) {
        None => from_start.first().map(|w| w.0),
        Some(j) => from_start.get(j + 1).map(|w| w.0),
    };

    Ok(Metrics {
        speed_ratio,
        bit_sticks,
        ssi,
        stick_fraction: (stuck / dur).clamp(0.0, 1.0),
        energy,
        energy_per_rad,
        bit_speed_max,
        bit_speed_min,
        bit_speed_mean,
        surface_speed_mean,
        torque_peak,
        torque_rms: (t_m_sq / dur).sqrt(),
        mode_switches,
        stick_slip_period,
        stick_slip_frequency,
        surface_speed_max,
        surface_speed_min,
        suppressed,
        tracking_error,
        torque_std: t_m_var.max(0.0).sqrt(),
        energy_positive,
        time_to_suppress,
        ssi_p95,
    })
}

/// Energy balance of `trace` over `window` (s), strict version: same window rules as
/// [`compute`] except that no minimum number of rows is required (only the values at
/// the edges are used, interpolated linearly when an edge is not a row time).
pub fn try_energy_balance(trace: &Trace, window: (f64, f64)) -> Result<EnergyBalance, MetricsError> {
    let sp = resolve(trace, window, 0)?;
    Ok(balance_between(trace, sp.t0, sp.t1))
}

/// Energy balance of `trace` over `window` (s): input work, change of stored energy
/// ½J_r w_r² + ½J_b w_b² + ½k(phi_r - phi_b)², viscous and friction dissipation from
/// the cumulative columns, and the residual. Never fails: the window is clipped to
/// the trace's time span (edges snapped as in [`compute`]; an inverted window after
/// clipping gives a zero balance); an empty trace gives NaN fields. Use
/// [`try_energy_balance`] to reject bad windows instead.
pub fn energy_balance(trace: &Trace, window: (f64, f64)) -> EnergyBalance {
    let ts = &trace.t;
    let (start, end) = match (ts.first(), ts.last()) {
        (Some(&a), Some(&b)) => (a, b),
        _ => {
            let n = f64::NAN;
            return EnergyBalance { input: n, stored_change: n, viscous: n, friction: n, residual: n, relative: n };
        }
    };
    let clip = |t: f64| snap(ts, t).clamp(start, end);
    let (t0, t1) = (clip(window.0), clip(window.1));
    let t1 = if t1 >= t0 { t1 } else { t0 };
    balance_between(trace, t0, t1)
}

fn balance_between(trace: &Trace, t0: f64, t1: f64) -> EnergyBalance {
    let ts = &trace.t;
    let diff = |col: &[f64]| at(ts, col, t1) - at(ts, col, t0);
    // The loop records the plant's own stored energy (any plant model).
    let stored_change = at(ts, &trace.e_stored, t1) - at(ts, &trace.e_stored, t0);
    let input = diff(&trace.e_in);
    let viscous = diff(&trace.e_visc);
    let friction = diff(&trace.e_fric);
    let residual = input - stored_change - viscous - friction;
    EnergyBalance {
        input,
        stored_change,
        viscous,
        friction,
        residual,
        relative: residual.abs() / input.abs().max(1e-300),
    }
}
