//! Metrics on synthetic traces with known answers.

use approx::assert_relative_eq;
use proptest::prelude::*;
use stickslip::metrics::{compute, energy_balance, try_energy_balance, Metrics, MetricsError, SUPPRESSION_SSI};
use stickslip::plant::drillstring::ix;
use stickslip::plant::{Mode, Modes, PlantParams, NY};
use stickslip::sim::trace::{Row, Trace};

fn mode(c: i8) -> Mode {
    match c {
        0 => Mode::Stuck,
        1 => Mode::Forward,
        _ => Mode::Backward,
    }
}

/// A row at `t` with zero state, zero input and both inertias forward.
fn base(t: f64) -> Row {
    Row { t, y: [0.0; NY], u: 0.0, wob: 0.0, string_torque: 0.0, modes: Modes { r: Mode::Forward, b: Mode::Forward }, e_stored: 0.0 }
}

/// Bit kinematics only: phi_b, w_b, bit mode code.
fn bit_row(t: f64, phi_b: f64, w_b: f64, mb: i8) -> Row {
    let mut r = base(t);
    r.y[ix::PHI_B] = phi_b;
    r.y[ix::W_B] = w_b;
    r.modes.b = mode(mb);
    r
}

const W0: f64 = 2.0;
const P: f64 = 4.0;

/// w_b = W0 + A sin(2πt/P), phi_b its exact integral; w_r = 2, u = 3 (k_m = 1) so
/// e_in = 6 t exactly. Sampled every 1 ms on [0, 20].
fn sine_trace(a: f64) -> Trace {
    let n = 20_000;
    let mut tr = Trace::with_capacity(n + 1);
    let om = 2.0 * std::f64::consts::PI / P;
    for k in 0..=n {
        let t = k as f64 * 1e-3;
        let mut r = base(t);
        r.y[ix::W_B] = W0 + a * (om * t).sin();
        r.y[ix::PHI_B] = W0 * t - a / om * ((om * t).cos() - 1.0);
        r.y[ix::W_R] = 2.0;
        r.y[ix::PHI_R] = 2.0 * t;
        r.u = 3.0;
        r.y[ix::E_IN] = 6.0 * t;
        tr.push(&r, 1.0, false);
    }
    tr
}

#[test]
fn sine_bit_speed() {
    let a = 0.5;
    let m = compute(&sine_trace(a), (0.0, 20.0)).unwrap();
    // (max - min) / (2 mean) = 2A / (2 W0) = A / W0.
    assert_relative_eq!(m.ssi, a / W0, max_relative = 1e-6);
    assert_relative_eq!(m.speed_ratio.unwrap(), (W0 + a) / (W0 - a), max_relative = 1e-6);
    assert_relative_eq!(m.bit_speed_max, W0 + a, max_relative = 1e-6);
    assert_relative_eq!(m.bit_speed_min, W0 - a, max_relative = 1e-6);
    // Mean from the integrated angle: exact (5 whole periods).
    assert_relative_eq!(m.bit_speed_mean, W0, max_relative = 1e-13);
    assert_relative_eq!(m.surface_speed_mean, 2.0, max_relative = 1e-13);
    assert_relative_eq!(m.surface_speed_max, 2.0);
    assert_relative_eq!(m.surface_speed_min, 2.0);
    assert_relative_eq!(m.energy, 120.0, max_relative = 1e-13);
    assert_relative_eq!(m.energy_per_rad.unwrap(), 120.0 / 40.0, max_relative = 1e-13);
    assert_relative_eq!(m.torque_rms, 3.0, max_relative = 1e-13);
    assert_eq!(m.torque_peak, 3.0);
    assert!(!m.bit_sticks);
    assert_eq!(m.stick_fraction, 0.0);
    assert_eq!(m.mode_switches, 0);
    assert_eq!(m.stick_slip_period, None);
    assert_eq!(m.stick_slip_frequency, None);
    assert!(!m.suppressed, "ssi 0.25 > {SUPPRESSION_SSI}");

    // Small oscillation: ssi = 0.05 <= 0.1 and no sticking -> suppressed.
    let m = compute(&sine_trace(0.1), (0.0, 20.0)).unwrap();
    assert_relative_eq!(m.ssi, 0.05, max_relative = 1e-6);
    assert!(m.suppressed);
    // Partial window: mean still exact from phi_b.
    let m = compute(&sine_trace(0.5), (1.0, 2.5)).unwrap();
    let om = 2.0 * std::f64::consts::PI / P;
    let phi = |t: f64| W0 * t - 0.5 / om * ((om * t).cos() - 1.0);
    assert_relative_eq!(m.bit_speed_mean, (phi(2.5) - phi(1.0)) / 1.5, max_relative = 1e-12);
}

/// Bit slipping at 1 rad/s except stuck on the given [start, end) intervals; samples
/// every 0.25 s on [0, t_end], plus event rows at each stick and release. At a stick
/// the event row follows the sample row; at a release it precedes it (both orders occur).
fn stuck_trace(t_end: f64, stuck: &[(f64, f64)]) -> Trace {
    let is_stuck = |t: f64| stuck.iter().any(|&(a, b)| t >= a && t < b);
    let w = |t: f64| if stuck.iter().any(|&(a, b)| t >= a && t <= b) { 0.0 } else { 1.0 };
    let phi = |t: f64| t - stuck.iter().map(|&(a, b)| (t.min(b) - a).max(0.0)).sum::<f64>();
    let mut tr = Trace::default();
    let n = (t_end / 0.25).round() as usize;
    for k in 0..=n {
        let t = k as f64 * 0.25;
        for &(_, b) in stuck {
            if t == b {
                tr.push(&bit_row(t, phi(t), w(t), 1), 1.0, true);
            }
        }
        // A sample at a stick instant still carries the mode before the event.
        let m = if is_stuck(t) && !stuck.iter().any(|&(a, _)| a == t) { 0 } else { 1 };
        tr.push(&bit_row(t, phi(t), w(t), m), 1.0, false);
        for &(a, _) in stuck {
            if t == a {
                tr.push(&bit_row(t, phi(t), w(t), 0), 1.0, true);
            }
        }
    }
    tr
}

#[test]
fn known_stuck_interval() {
    let tr = stuck_trace(10.0, &[(2.0, 3.5)]);
    let m = compute(&tr, (0.0, 10.0)).unwrap();
    assert_eq!(m.stick_fraction, 0.15); // 1.5 s of 10 s, exactly
    assert!(m.bit_sticks);
    assert_eq!(m.speed_ratio, None);
    assert_eq!(m.bit_speed_min, 0.0);
    assert_eq!(m.bit_speed_max, 1.0);
    assert_relative_eq!(m.bit_speed_mean, 0.85, max_relative = 1e-15);
    assert_relative_eq!(m.ssi, 1.0 / (2.0 * 0.85), max_relative = 1e-15);
    assert_eq!(m.mode_switches, 2);
    assert_eq!(m.stick_slip_period, None); // one onset
    assert!(!m.suppressed);
    assert_eq!(m.energy, 0.0);
    assert_eq!(m.energy_per_rad, Some(0.0));

    let json = serde_json::to_string(&m).unwrap();
    assert!(json.contains("\"speed_ratio\":null"), "{json}");
    assert!(json.contains("\"stick_slip_period\":null"), "{json}");
    assert!(json.contains("\"bit_sticks\":true"), "{json}");
    assert!(json.contains("\"stick_fraction\":0.15"), "{json}");
}

#[test]
fn json_field_names_are_the_contract() {
    let m = compute(&sine_trace(0.5), (0.0, 20.0)).unwrap();
    let v: serde_json::Value = serde_json::to_value(&m).unwrap();
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(|s| s.as_str()).collect();
    let mut want = vec![
        "speed_ratio",
        "bit_sticks",
        "ssi",
        "stick_fraction",
        "energy",
        "energy_per_rad",
        "bit_speed_max",
        "bit_speed_min",
        "bit_speed_mean",
        "surface_speed_mean",
        "torque_peak",
        "torque_rms",
        "mode_switches",
        "stick_slip_period",
        "stick_slip_frequency",
        "surface_speed_max",
        "surface_speed_min",
        "suppressed",
    ];
    let mut got = keys.clone();
    got.sort();
    want.sort();
    assert_eq!(got, want);
    assert!(v["mode_switches"].is_u64());
}

#[test]
fn two_onsets_give_the_period() {
    // Onsets at 2 and 6 in the window; a third at 11 lies outside [0, 10].
    let tr = stuck_trace(12.0, &[(2.0, 3.0), (6.0, 7.0), (11.0, 11.5)]);
    let m = compute(&tr, (0.0, 10.0)).unwrap();
    assert_eq!(m.stick_slip_period, Some(4.0));
    assert_eq!(m.stick_slip_frequency, Some(0.25));
    assert_eq!(m.stick_fraction, 0.2);
    assert_eq!(m.mode_switches, 4);
    // Whole trace: onsets 2, 6, 11 -> mean interval 4.5.
    let m = compute(&tr, (0.0, 12.0)).unwrap();
    assert_eq!(m.stick_slip_period, Some(4.5));
    assert_eq!(m.mode_switches, 6);
    // Window starting stuck: stuck at t0 counts for bit_sticks, not as an onset.
    let m = compute(&tr, (2.5, 10.0)).unwrap();
    assert!(m.bit_sticks);
    assert_eq!(m.stick_slip_period, None);
    assert_relative_eq!(m.stick_fraction, 1.5 / 7.5, max_relative = 1e-15);
    // A window between sticks: the bit never sticks there.
    let m = compute(&tr, (3.5, 5.5)).unwrap();
    assert!(!m.bit_sticks);
    assert_eq!(m.speed_ratio, Some(1.0));
    assert_eq!(m.ssi, 0.0);
    assert!(m.suppressed);
}

/// k_m = 2; rows every 0.5 s; u = 3 on [0,2), -4 on [2,5), 1 on [5,10), 100 at t = 10;
/// w_r = 1 so e_in = ∫ T_m dt.
fn torque_trace() -> Trace {
    let k_m = 2.0;
    let u = |t: f64| {
        if t < 2.0 {
            3.0
        } else if t < 5.0 {
            -4.0
        } else if t < 10.0 {
            1.0
        } else {
            100.0
        }
    };
    let mut tr = Trace::default();
    let mut e = 0.0;
    for k in 0..=20 {
        let t = k as f64 * 0.5;
        if k > 0 {
            e += k_m * u(t - 0.5) * 0.5;
        }
        let mut r = base(t);
        r.y[ix::W_R] = 1.0;
        r.y[ix::PHI_R] = t;
        r.y[ix::W_B] = 1.0;
        r.y[ix::PHI_B] = t;
        r.y[ix::E_IN] = e;
        r.u = u(t);
        tr.push(&r, k_m, false);
    }
    tr
}

#[test]
fn piecewise_constant_torque() {
    let tr = torque_trace();
    assert_eq!(tr.t_m[0], 6.0);
    let m = compute(&tr, (0.0, 10.0)).unwrap();
    // T_m = 6 for 2 s, -8 for 3 s, 2 for 5 s.
    assert_relative_eq!(m.torque_rms, ((36.0 * 2.0 + 64.0 * 3.0 + 4.0 * 5.0) / 10.0f64).sqrt(), max_relative = 1e-14);
    assert_eq!(m.torque_peak, 8.0); // the 200 N·m set at t1 = 10 is not in effect inside
    assert_relative_eq!(m.energy, 12.0 - 24.0 + 10.0, epsilon = 1e-12);
    assert_relative_eq!(m.energy_per_rad.unwrap(), -2.0 / 10.0, epsilon = 1e-12);
    let m = compute(&tr, (1.0, 9.0)).unwrap();
    assert_relative_eq!(m.energy, (12.0 - 24.0 + 8.0) - 6.0, epsilon = 1e-12);
    // Clipped window: pieces cut at the edges, e_in interpolated (linear here: exact).
    let m = compute(&tr, (1.2, 9.9)).unwrap();
    let rms = ((36.0 * 0.8 + 64.0 * 3.0 + 4.0 * 4.9) / 8.7f64).sqrt();
    assert_relative_eq!(m.torque_rms, rms, max_relative = 1e-12);
    assert_relative_eq!(m.energy, 6.0 * 0.8 - 8.0 * 3.0 + 2.0 * 4.9, epsilon = 1e-12);
    assert_eq!(m.torque_peak, 8.0);
    let m = compute(&tr, (5.0, 10.0)).unwrap();
    assert_eq!(m.torque_peak, 2.0);
    assert_relative_eq!(m.torque_rms, 2.0, max_relative = 1e-15);
}

#[test]
fn mode_switch_counting() {
    // (t, mode_r, mode_b, event); the two rows at t = 2 share their time.
    let rows = [
        (0.0, 1, 1, false),
        (1.0, 1, 0, false),
        (2.0, 1, 0, false),
        (2.0, 0, 0, true),
        (3.0, 0, 0, false),
        (4.0, 1, 1, false),
        (4.5, 1, -1, true),
        (5.0, 1, -1, false),
        (6.0, 1, 1, false),
    ];
    let mut tr = Trace::default();
    for &(t, r, b, ev) in &rows {
        let mut row = base(t);
        row.modes = Modes { r: mode(r), b: mode(b) };
        tr.push(&row, 1.0, ev);
    }
    let n = |w| compute(&tr, w).unwrap().mode_switches;
    assert_eq!(n((0.0, 6.0)), 5);
    assert_eq!(n((0.0, 1.0)), 1); // the switch at t1 counts
    assert_eq!(n((1.0, 6.0)), 4); // ...and not again in the next window
    assert_eq!(n((2.0, 6.0)), 3); // the duplicate row at t0 is the starting state
    assert_eq!(n((0.0, 2.0)), 2);
    let m = compute(&tr, (0.0, 6.0)).unwrap();
    assert_relative_eq!(m.stick_fraction, 3.0 / 6.0, max_relative = 1e-15);
    let m = compute(&tr, (4.0, 6.0)).unwrap();
    assert!(!m.bit_sticks);
}

#[test]
fn window_clipping_and_snapping() {
    // Rows each second on [0, 10]; w_b = t, phi_b = t²/2; bit stuck on [0, 1).
    let mut tr = Trace::default();
    for k in 0..=10 {
        let t = k as f64;
        tr.push(&bit_row(t, 0.5 * t * t, t, if k == 0 { 0 } else { 1 }), 1.0, false);
    }
    let m = compute(&tr, (0.5, 9.25)).unwrap();
    // Edge values of the continuous columns interpolated linearly.
    let phi0 = 0.25; // between 0 and 0.5
    let phi1 = 40.5 + 0.25 * 9.5; // between 40.5 and 50
    assert_relative_eq!(m.bit_speed_mean, (phi1 - phi0) / 8.75, max_relative = 1e-14);
    assert_eq!(m.bit_speed_min, 0.5);
    assert_eq!(m.bit_speed_max, 9.25);
    // The stuck interval is clipped: 0.5 s of 8.75 s; stuck at t0 -> bit_sticks.
    assert_relative_eq!(m.stick_fraction, 0.5 / 8.75, max_relative = 1e-15);
    assert!(m.bit_sticks);
    assert_eq!(m.speed_ratio, None);
    assert_eq!(m.mode_switches, 1);

    // Edges within round-off of a row snap onto it.
    let a = compute(&tr, (2.0, 8.0)).unwrap();
    let b = compute(&tr, (2.0 + 1e-12, 8.0 - 1e-12)).unwrap();
    assert_eq!(a, b);
    assert_eq!(compute(&tr, (-1e-12, 10.0 + 1e-11)).unwrap(), compute(&tr, (0.0, 10.0)).unwrap());
    assert_eq!(a.bit_speed_min, 2.0);
    assert!(!a.bit_sticks);
    assert_relative_eq!(a.speed_ratio.unwrap(), 4.0);
}

#[test]
fn errors() {
    let empty = Trace::default();
    assert!(matches!(compute(&empty, (0.0, 1.0)), Err(MetricsError::OutsideTrace { .. })));
    let tr = stuck_trace(2.0, &[]);
    for w in [(1.0, 1.0), (1.5, 1.0), (f64::NAN, 1.0), (0.0, f64::INFINITY)] {
        assert!(matches!(compute(&tr, w), Err(MetricsError::InvalidWindow { .. })), "{w:?}");
    }
    assert!(matches!(compute(&tr, (0.0, 2.5)), Err(MetricsError::OutsideTrace { .. })));
    assert!(matches!(compute(&tr, (-0.1, 1.0)), Err(MetricsError::OutsideTrace { .. })));
    // Rows every 0.25 s: (0.3, 0.45) holds none, (0.3, 0.6) holds one.
    assert_eq!(compute(&tr, (0.3, 0.45)), Err(MetricsError::TooFewRows { t0: 0.3, t1: 0.45, rows: 0 }));
    let e = compute(&tr, (0.3, 0.6)).unwrap_err();
    assert_eq!(e, MetricsError::TooFewRows { t0: 0.3, t1: 0.6, rows: 1 });
    assert!(e.to_string().contains("1 recorded row"), "{e}");
    assert!(compute(&tr, (0.2, 0.6)).is_ok());
}

#[test]
fn backward_and_motionless_bit() {
    // Bit turning backward briefly (mode -1): not stuck, but no finite speed ratio.
    let mut tr = Trace::default();
    let ws = [1.0, 0.5, -0.2, 0.3, 1.0];
    let mut phi = 0.0;
    for (k, &w) in ws.iter().enumerate() {
        if k > 0 {
            phi += 0.5 * (w + ws[k - 1]);
        }
        tr.push(&bit_row(k as f64, phi, w, if w < 0.0 { -1 } else { 1 }), 1.0, false);
    }
    let m: Metrics = compute(&tr, (0.0, 4.0)).unwrap();
    assert!(!m.bit_sticks);
    assert_eq!(m.speed_ratio, None);
    assert_eq!(m.bit_speed_min, -0.2);
    assert_eq!(m.mode_switches, 2);
    assert!(m.ssi.is_finite() && m.ssi > 0.0);

    // Bit stuck throughout: no advance -> energy_per_rad None, ssi infinite (JSON null).
    let mut tr = Trace::default();
    for k in 0..=4 {
        let mut r = bit_row(k as f64, 0.0, 0.0, 0);
        r.y[ix::E_IN] = k as f64;
        tr.push(&r, 1.0, false);
    }
    let m = compute(&tr, (0.0, 4.0)).unwrap();
    assert_eq!(m.stick_fraction, 1.0);
    assert_eq!(m.energy, 4.0);
    assert_eq!(m.energy_per_rad, None);
    assert_eq!(m.ssi, f64::INFINITY);
    assert!(!m.suppressed);
    let json = serde_json::to_string(&m).unwrap();
    assert!(json.contains("\"ssi\":null") && json.contains("\"energy_per_rad\":null"), "{json}");
}

fn params() -> PlantParams {
    PlantParams { j_r: 0.5, j_b: 0.03, k: 0.07, c: 0.0, c_r: 0.0, c_b: 0.0, k_m: 1.0 }
}

#[test]
fn energy_balance_of_a_free_oscillation() {
    // Rotary table held at 0, bit a free undamped pendulum: stored energy constant,
    // no input, no dissipation -> balance closes to round-off.
    let p = params();
    let om = (p.k / p.j_b).sqrt();
    let mut tr = Trace::default();
    for k in 0..=1000 {
        let t = k as f64 * 0.01;
        let mut r = base(t);
        r.y[ix::PHI_B] = 0.3 * (om * t).cos();
        r.y[ix::W_B] = -0.3 * om * (om * t).sin();
        r.e_stored = 0.5 * p.j_b * r.y[ix::W_B].powi(2) + 0.5 * p.k * r.y[ix::PHI_B].powi(2);
        tr.push(&r, 1.0, false);
    }
    let b = energy_balance(&tr, (1.0, 9.0));
    assert!(b.stored_change.abs() < 1e-15, "{b:?}");
    assert_eq!((b.input, b.viscous, b.friction), (0.0, 0.0, 0.0));
    assert!(b.residual.abs() < 1e-15);
}

#[test]
fn energy_balance_residual() {
    let p = params();
    let y0 = [0.1, 0.5, -0.2, 0.3];
    let y1 = [2.0, 1.5, 1.0, 2.5];
    let stored =
        |y: &[f64; 4]| 0.5 * p.j_r * y[1] * y[1] + 0.5 * p.j_b * y[3] * y[3] + 0.5 * p.k * (y[0] - y[2]).powi(2);
    let ds = stored(&y1) - stored(&y0);
    let mut tr = Trace::default();
    for (t, y, e) in [(0.0, y0, [0.0; 3]), (1.0, y1, [ds + 0.7 + 0.2 + 0.01, 0.7, 0.2])] {
        let mut r = base(t);
        r.y[..4].copy_from_slice(&y);
        r.y[ix::E_IN] = e[0];
        r.y[ix::E_VISC] = e[1];
        r.y[ix::E_FRIC] = e[2];
        r.e_stored = stored(&y);
        tr.push(&r, 1.0, false);
    }
    let b = energy_balance(&tr, (0.0, 1.0));
    assert_relative_eq!(b.stored_change, ds, max_relative = 1e-14);
    assert_relative_eq!(b.viscous, 0.7);
    assert_relative_eq!(b.friction, 0.2);
    assert_relative_eq!(b.residual, 0.01, max_relative = 1e-10);
    assert_relative_eq!(b.relative, 0.01 / b.input, max_relative = 1e-10);
    // The lenient version clips to the trace span; the strict one refuses.
    assert_eq!(energy_balance(&tr, (-5.0, 5.0)), b);
    assert_eq!(try_energy_balance(&tr, (0.0, 1.0)), Ok(b));
    assert!(try_energy_balance(&tr, (0.0, 2.0)).is_err());
    assert!(energy_balance(&Trace::default(), (0.0, 1.0)).residual.is_nan());
}

proptest! {
    /// Durations, counts and ∫T_m² are additive over adjacent windows, and the stick
    /// fraction is a fraction.
    #[test]
    fn additive_over_adjacent_windows(
        modes in proptest::collection::vec((-1i8..=1, -1i8..=1, -5.0f64..5.0), 4..40),
        extra in proptest::collection::vec((0.0f64..1.0, -1i8..=1), 0..20),
        cut in 0.0f64..1.0,
    ) {
        // Sample rows at integer times; event rows at random times in between
        // (sorted, possibly sharing a sample's time).
        let n = modes.len();
        let mut rows: Vec<(f64, i8, i8, f64, bool)> = modes
            .iter()
            .enumerate()
            .map(|(k, &(r, b, u))| (k as f64, r, b, u, false))
            .collect();
        for &(x, b) in &extra {
            let t = (x * (n - 1) as f64 * 4.0).floor() / 4.0;
            rows.push((t, 1, b, 0.0, true));
        }
        rows.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.4.cmp(&b.4)));
        let mut tr = Trace::default();
        for &(t, r, b, u, ev) in &rows {
            let mut row = base(t);
            row.modes = Modes { r: mode(r), b: mode(b) };
            row.u = u;
            tr.push(&row, 1.0, ev);
        }
        let (a, c) = (0.0, (n - 1) as f64);
        let bmid = (1.0 + (cut * (n - 3) as f64).floor()).min(c - 1.0);
        let whole = compute(&tr, (a, c)).unwrap();
        let left = compute(&tr, (a, bmid)).unwrap();
        let right = compute(&tr, (bmid, c)).unwrap();
        prop_assert!((0.0..=1.0).contains(&whole.stick_fraction));
        let st = |m: &Metrics, d: f64| m.stick_fraction * d;
        prop_assert!((st(&whole, c - a) - st(&left, bmid - a) - st(&right, c - bmid)).abs() < 1e-9);
        prop_assert_eq!(whole.mode_switches, left.mode_switches + right.mode_switches);
        let sq = |m: &Metrics, d: f64| m.torque_rms * m.torque_rms * d;
        prop_assert!((sq(&whole, c - a) - sq(&left, bmid - a) - sq(&right, c - bmid)).abs() < 1e-9);
        prop_assert_eq!(whole.torque_peak, left.torque_peak.max(right.torque_peak));
        prop_assert_eq!(whole.bit_sticks, left.bit_sticks || right.bit_sticks);
    }
}
