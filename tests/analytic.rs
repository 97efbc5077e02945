//! Analytic references for the event solver: Coulomb spin-down, static friction
//! holding, the linear free oscillation, and the slip equilibria (12)-(14).

mod common;

use common::*;
use stickslip::plant::linear::{full_jacobian, SlipModel};
use stickslip::plant::Friction;

/// A bit spinning at w0 with Coulomb friction T_c and viscous c_b, the string
/// (k = 1e-12, c = 0) not loading it, rotary table held by a huge static limit:
/// J_b w' = -c_b w - T_c  =>  w(t) = (w0 + T_c/c_b) e^{-c_b t / J_b} - T_c/c_b,
/// which reaches 0 at t* = (J_b / c_b) ln(1 + c_b w0 / T_c); then |T_e| = 0 <= T_s: stuck.
#[test]
fn coulomb_spin_down_stops_at_the_predicted_time_and_sticks() {
    let (j_b, c_b, t_c, w0) = (0.0318_f64, 0.03_f64, 5.0_f64, 3.0_f64);
    let t_star = j_b / c_b * (1.0 + c_b * w0 / t_c).ln();
    let text = lab_toml((1e6, 1e5), (0.8, 0.5), 0.0, "[initial]\nw_b = 3.0\n");
    let spec = inline(
        &text,
        &["plant.k=1e-12", "plant.c=0", "sim.duration=0.1", "sim.window=[0,0.1]", "sim.sample_time=0.001"],
    );
    let fin = run(&spec);
    let tr = &fin.output.trace;
    let onsets = stick_onsets(tr);
    assert_eq!(onsets.len(), 1, "exactly one stick: {onsets:?}");
    assert!((onsets[0] - t_star).abs() < 1e-10, "stick at {} s, analytic {t_star} s", onsets[0]);
    // Before the stop the speed follows the closed form; after it the bit stays stuck at w = 0.
    for i in 0..tr.len() {
        let t = tr.t[i];
        if t < t_star - 1e-9 {
            let w = (w0 + t_c / c_b) * (-c_b * t / j_b).exp() - t_c / c_b;
            assert!((tr.w_b[i] - w).abs() < 1e-8, "t = {t}: {} vs {w}", tr.w_b[i]);
        } else if t > t_star + 1e-9 {
            assert_eq!(tr.w_b[i], 0.0, "t = {t}");
            assert_eq!(tr.mode_b[i], 0);
        }
    }
    // The bit angle stops at ∫ w dt = (J_b/c_b)(w0 - (T_c/c_b)·(c_b t*/J_b)) ... computed directly:
    let phi_end = (j_b / c_b) * (w0 + t_c / c_b) * (1.0 - (-c_b * t_star / j_b).exp()) - t_c / c_b * t_star;
    assert!((tr.phi_b[tr.len() - 1] - phi_end).abs() < 1e-9);
}

/// A motor torque below the table's static limit never moves it, and a string twist
/// below the bit's static limit never moves the bit.
#[test]
fn torque_below_the_static_limit_never_moves_a_stuck_inertia() {
    // Table: T_s,r = 0.3, u = 0.299.
    let spec = inline(&lab_toml((0.3, 0.05), (0.8, 0.5), 0.299, ""), &[]);
    let fin = run(&spec);
    let tr = &fin.output.trace;
    assert!(tr.w_r.iter().all(|&w| w == 0.0) && tr.phi_r.iter().all(|&p| p == 0.0));
    assert!(tr.mode_r.iter().all(|&m| m == 0));
    assert_eq!(fin.output.stats.events, 0);
    // Bit: initial twist giving k·Δφ = 0.99 T_s,b = 7.92 N·m, table held by friction.
    let twist = 0.99 * 8.0 / 0.073;
    let extra = format!("[initial]\nphi_r = {twist}\n");
    let spec = inline(&lab_toml((1e3, 1e2), (0.8, 0.5), 0.0, &extra), &[]);
    let fin = run(&spec);
    let tr = &fin.output.trace;
    assert!(tr.w_b.iter().all(|&w| w == 0.0) && tr.mode_b.iter().all(|&m| m == 0));
    // ... and just above the limit it breaks away at once.
    let extra = format!("[initial]\nphi_r = {}\n", 1.01 * 8.0 / 0.073);
    let fin = run(&inline(&lab_toml((1e3, 1e2), (0.8, 0.5), 0.0, &extra), &[]));
    assert!(fin.output.trace.w_b.iter().any(|&w| w > 0.0));
}

/// Small free oscillations about the slip equilibrium have the frequency and decay of
/// the complex eigenvalue pair of the linearised model (4) (Coulomb friction: constant
/// in slip, so the linearisation is exact up to the affine terms).
#[test]
fn free_oscillation_in_slip_matches_the_linear_eigenvalues() {
    let p = stickslip::plant::PlantParams::laboratory();
    let (t_cr, t_cb, u) = (0.05, 5.0, 8.3);
    let omega = (u - t_cr - t_cb) / (p.c_r + p.c_b);
    let phi = (p.c_b * omega + t_cb) / p.k;
    let delta = 2.0; // rad of extra twist: bit speed swings by about ±2·sqrt(k/J_b) ≈ ±3 rad/s < Ω
    let extra = format!("[initial]\nphi_r = {}\nw_r = {omega}\nw_b = {omega}\n", phi + delta);
    let spec = inline(
        &lab_toml((0.3, t_cr), (0.8, 0.5), u, &extra),
        &["sim.duration=12", "sim.window=[0,12]", "sim.sample_time=0.001"],
    );
    let fin = run(&spec);
    let tr = &fin.output.trace;
    assert!(tr.mode_b.iter().all(|&m| m == 1) && tr.mode_r.iter().all(|&m| m == 1), "must stay in slip");
    // Eigenvalues of the 4x4 Jacobian: the complex pair with the largest |Im|.
    let jac = full_jacobian(&p, 0.0, 0.0);
    let ev = jac.complex_eigenvalues();
    let pair = ev.iter().max_by(|a, b| a.im.abs().total_cmp(&b.im.abs())).unwrap();
    let (sigma, wd) = (-pair.re, pair.im.abs());
    // Measure from the trace: successive maxima of the bit-speed deviation (exact extremum rows).
    let mut peaks = vec![];
    for i in 1..tr.len() - 1 {
        let d = tr.w_b[i] - omega;
        if tr.w_b[i] > tr.w_b[i - 1] && tr.w_b[i] >= tr.w_b[i + 1] && d > 0.0 {
            peaks.push((tr.t[i], d));
        }
    }
    assert!(peaks.len() >= 3, "{peaks:?}");
    let (t0, a0) = peaks[0];
    let (t2, a2) = peaks[2];
    let period = (t2 - t0) / 2.0;
    let decay = (a0 / a2).ln() / (t2 - t0);
    // The slow real mode of the table perturbs the bit slightly; 1e-3 relative suffices
    // to tell the frequency apart from sqrt(k/J_b) = 1.5151 (1.5519 expected here).
    assert!(
        (2.0 * std::f64::consts::PI / period - wd).abs() < 1e-3 * wd,
        "w_d {} vs {wd}",
        2.0 * std::f64::consts::PI / period
    );
    assert!((decay - sigma).abs() < 2e-2 * sigma, "decay {decay} vs {sigma}");
}

/// Long slip runs settle on the equilibria (12)-(14): Coulomb (paper Fig. 3 (4)) and
/// exponential (Fig. 4 (2)) friction. The references are computed by hand here.
#[test]
fn long_slip_runs_settle_on_the_slip_equilibria() {
    // Fig. 3 (4): Ω = (u - T_c,r - T_c,b)/(c_r + c_b) = (8.3 - 0.05 - 5)/0.21,
    // twist = (c_b Ω + T_c,b)/k  (the sign of (12) corrected).
    let fin = run(&scenario("paper-fig3-u8.3", &[]));
    let tr = &fin.output.trace;
    let n = tr.len() - 1;
    let omega = 3.25 / 0.21;
    let twist = (0.03 * omega + 5.0) / 0.073;
    assert!((tr.w_b[n] - omega).abs() < 1e-7 && (tr.w_r[n] - omega).abs() < 1e-7, "{} {}", tr.w_b[n], tr.w_r[n]);
    assert!((tr.phi_r[n] - tr.phi_b[n] - twist).abs() < 1e-6);
    // Fig. 4 (2): exponential law at both ends; equilibrium solves
    // u = (c_r + c_b)Ω + f_r(Ω) + f_b(Ω). Newton by hand on that scalar equation:
    let fin = run(&scenario("paper-fig4-2", &[]));
    let tr = &fin.output.trace;
    let n = tr.len() - 1;
    let (fr, fb) = (Friction::exponential(0.3, 0.05, 0.9), Friction::exponential(8.0, 5.0, 0.9));
    let g = |w: f64| 10.0 - 0.21 * w - fr.slip(w) - fb.slip(w);
    let mut w = 20.0;
    for _ in 0..50 {
        let d = (g(w + 1e-7) - g(w - 1e-7)) / 2e-7;
        w -= g(w) / d;
    }
    assert!((tr.w_b[n] - w).abs() < 1e-6, "{} vs {w}", tr.w_b[n]);
    assert!((tr.phi_r[n] - tr.phi_b[n] - (0.03 * w + fb.slip(w)) / 0.073).abs() < 1e-5);
    // ... and the library's equilibrium solver agrees with the simulation.
    let m = SlipModel::new(&stickslip::plant::PlantParams::laboratory(), &fr, &fb);
    let eqs = m.equilibria(10.0);
    assert!(eqs.iter().any(|e| (e.omega - w).abs() < 1e-9), "{eqs:?}");
}
