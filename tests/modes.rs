//! Natural frequencies of the lumped string against the continuous pipe with end inertias.
//!
//! # The frequency equation (derivation)
//! Twist angle theta(x, t) of a uniform pipe, 0 <= x <= L (x = 0 at the top):
//! rho·J_p·theta_tt = G·J_p·theta_xx, torque T = G·J_p·theta_x, wave speed c = sqrt(G/rho).
//! A free vibration theta = (A cos kx + B sin kx)·e^{i w t}, k = w/c, so
//! G·J_p·k = w·J_p·sqrt(G·rho) = w·Z with the impedance Z = J_p·sqrt(G·rho).
//! Top inertia J_t driven by the pipe torque only (top drive as a torque source):
//!   J_t·theta_tt(0) = G·J_p·theta_x(0)  =>  -J_t w² A = Z w B  =>  B = -(J_t w/Z)·A.
//! Bottom inertia J_b (bit slipping, Coulomb slope 0):
//!   J_b·theta_tt(L) = -G·J_p·theta_x(L)  =>  J_b w (A cos kL + B sin kL) = Z (-A sin kL + B cos kL).
//! Substituting B: J_b w cos kL - (J_b J_t w²/Z) sin kL = -Z sin kL - J_t w cos kL, i.e.
//!   (J_b + J_t)·w·cos(wL/c) + (Z - J_b·J_t·w²/Z)·sin(wL/c) = 0,
//! the equation of REFERENCES.md; its positive roots are the non-rigid natural frequencies.
//! The lumped chain (element stiffness G·J_p·N/L, half element inertias at the nodes) is a
//! second-order finite-element discretisation: its frequencies converge as O(1/N²).

use stickslip::analysis::modes::{string_modes, two_inertia_modes, FrictionSlopes};
use stickslip::plant::string::StringParams;
use stickslip::plant::PlantParams;

fn undamped(n: usize) -> StringParams {
    StringParams { elements: n, c_r: 0.0, c_b: 0.0, damping: 0.0, ..StringParams::field_5in_3000m() }
}

/// The first `count` positive roots (rad/s) of the frequency equation, by scanning and bisection.
fn analytic_roots(s: &StringParams, count: usize) -> Vec<f64> {
    let (z, c, l) = (s.impedance(), s.wave_speed(), s.length());
    let (jt, jb) = (s.j_r, s.j_b);
    let f = |w: f64| (jb + jt) * w * (w * l / c).cos() + (z - jb * jt * w * w / z) * (w * l / c).sin();
    let dw = 1e-4 * c / l;
    let mut roots = Vec::new();
    let mut a = dw;
    while roots.len() < count {
        let b = a + dw;
        if (f(a) < 0.0) != (f(b) < 0.0) {
            let (mut lo, mut hi) = (a, b);
            for _ in 0..200 {
                let m = 0.5 * (lo + hi);
                if (f(lo) < 0.0) == (f(m) < 0.0) {
                    lo = m
                } else {
                    hi = m
                }
            }
            roots.push(0.5 * (lo + hi));
        }
        a = b;
    }
    roots
}

fn lumped(s: &StringParams, count: usize) -> Vec<f64> {
    let m = string_modes(s, FrictionSlopes::default());
    m.iter().take(count).map(|m| m.frequency_hz * 2.0 * std::f64::consts::PI).collect()
}

#[test]
fn first_three_modes_match_the_pipe_equation_within_half_a_percent() {
    let exact = analytic_roots(&undamped(60), 3);
    // Sanity of the references: a 3,000 m string has its lowest mode near 0.14 Hz.
    let f1 = exact[0] / (2.0 * std::f64::consts::PI);
    assert!(f1 > 0.1 && f1 < 0.2, "{f1} Hz");
    for n in [50, 60, 100] {
        let s = undamped(n);
        let m = string_modes(&s, FrictionSlopes::default());
        assert_eq!(m.len(), n, "N = {n}: one mode per element");
        for (i, (w, e)) in lumped(&s, 3).iter().zip(&exact).enumerate() {
            let rel = (w - e).abs() / e;
            assert!(rel < 5e-3, "N = {n}, mode {}: {w} vs {e} rad/s ({rel:e})", i + 1);
        }
        assert!(m.iter().all(|m| m.damping_ratio.abs() < 1e-8), "undamped: {:?}", &m[..3]);
    }
}

#[test]
fn lumped_frequencies_converge_as_one_over_n_squared() {
    let exact = analytic_roots(&undamped(1), 3);
    let err =
        |n: usize| -> Vec<f64> { lumped(&undamped(n), 3).iter().zip(&exact).map(|(w, e)| (w - e).abs() / e).collect() };
    let (e10, e20, e40) = (err(10), err(20), err(40));
    for i in 0..3 {
        for (a, b) in [(e10[i], e20[i]), (e20[i], e40[i])] {
            let ratio = a / b;
            assert!((3.5..4.5).contains(&ratio), "mode {}: error ratio {ratio} ({a:e} -> {b:e})", i + 1);
        }
    }
}

#[test]
fn friction_slope_and_damping_move_the_damping_ratio() {
    let s = StringParams::field_5in_3000m();
    let damped = string_modes(&s, FrictionSlopes::default());
    assert!(damped.iter().all(|m| m.damping_ratio > 0.0), "{:?}", &damped[..3]);
    // The velocity-weakening bit slope of the field set at 1 rad/s, 50 kN (-593 N·m·s/rad,
    // against c_b = 20) destabilises the string: some mode grows.
    let weak = string_modes(&s, FrictionSlopes { top: 0.0, bit: -593.0 });
    assert!(weak.iter().any(|m| m.damping_ratio < 0.0), "{:?}", &weak[..3]);
    // Ascending frequencies.
    assert!(damped.windows(2).all(|w| w[0].frequency_hz <= w[1].frequency_hz));
}

#[test]
fn string_with_one_element_has_the_two_inertia_mode() {
    let s = undamped(1);
    let half = 0.5 * s.pipe_inertia();
    let p =
        PlantParams { j_r: s.j_r + half, j_b: s.j_b + half, k: s.stiffness(), c: 0.0, c_r: 0.0, c_b: 0.0, k_m: 1.0 };
    let a = string_modes(&s, FrictionSlopes::default());
    let b = two_inertia_modes(&p, FrictionSlopes::default());
    assert_eq!(a.len(), 1);
    assert!((a[0].frequency_hz - b[0].frequency_hz).abs() < 1e-12 * b[0].frequency_hz);
    let f = p.torsional_frequency() / (2.0 * std::f64::consts::PI);
    assert!((a[0].frequency_hz - f).abs() < 1e-10 * f);
}

// (Moved from src/analysis/modes.rs.)
#[test]
fn two_inertia_mode_is_the_free_free_frequency() {
    let p = PlantParams::laboratory();
    let m = two_inertia_modes(&p, FrictionSlopes::default());
    assert_eq!(m.len(), 1);
    // With damping, |lambda| of the torsional pair is still close to sqrt(k(J_r+J_b)/(J_r J_b)).
    let undamped = PlantParams { c: 0.0, c_r: 0.0, c_b: 0.0, ..p };
    let mu = two_inertia_modes(&undamped, FrictionSlopes::default());
    let f = undamped.torsional_frequency() / (2.0 * std::f64::consts::PI);
    assert!((mu[0].frequency_hz - f).abs() < 1e-10 * f);
    assert!(mu[0].damping_ratio.abs() < 1e-10);
    assert!(m[0].damping_ratio > 0.0);
    // A slope beyond c_b (lab: c_b = 0.03) makes a mode grow.
    for slope in [-0.05, -0.5] {
        // Either an oscillatory mode with negative damping or a growing real root (listed
        // apart from the modes since issue 21.4).
        let (grow, roots) = stickslip::analysis::modes::chain_spectrum(
            &stickslip::plant::string::Chain::two_inertia(&p),
            FrictionSlopes { top: 0.0, bit: slope },
        );
        assert!(
            grow.iter().any(|m| m.damping_ratio < 0.0) || roots.iter().any(|r| r.growing),
            "{slope}: {grow:?} {roots:?}"
        );
        assert!(grow.iter().all(|m| m.damping_ratio.abs() < 1.0), "{grow:?}");
    }
    // Field set (Remark 2) at its velocity-weakening slope: an oscillating growing mode
    // (REFERENCES: poles 0.465 ± 0.938i at -593 N·m·s/rad).
    let f = two_inertia_modes(&PlantParams::field_remark2(), FrictionSlopes { top: 0.0, bit: -593.0 });
    let w = (0.465f64.powi(2) + 0.938f64.powi(2)).sqrt();
    assert!(
        f.iter().any(|m| (m.frequency_hz * 2.0 * std::f64::consts::PI - w).abs() < 0.01 * w
            && (m.damping_ratio + 0.465 / w).abs() < 0.01),
        "{f:?}"
    );
}
