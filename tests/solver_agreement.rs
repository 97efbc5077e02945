//! The exact event solver against the paper's literal fixed-step Karnopp scheme, and
//! against itself at a tighter tolerance.
//!
//! Resolving the band needs h <= D_v·J_b/T_s,b (an explicit step changes w_b by up to
//! about (torque/J_b)·h); with the laboratory bit (J_b/T_s,b = 0.0318/8) and D_v = 1e-2
//! that is 4e-5 s. The band itself biases the result by O(D_v / w) ~ 1e-3.

mod common;

use common::*;
use stickslip::metrics::Metrics;

fn metrics(sets: &[&str]) -> (Metrics, Vec<String>) {
    let mut all = vec!["sim.duration=60", "sim.window=[20,60]"];
    all.extend_from_slice(sets);
    let fin = run(&scenario("paper-fig3-u7.4", &all));
    (fin.summary.metrics, fin.summary.warnings)
}

#[test]
fn event_and_fixed_step_solvers_agree_where_the_band_is_resolved() {
    let (ev, w_ev) = metrics(&[]);
    let (fx, w_fx) =
        metrics(&["sim.solver=fixed-step", "sim.step=2e-5", "friction.bit.D_v=1e-2", "friction.rotary.D_v=1e-2"]);
    assert!(w_ev.is_empty() && w_fx.is_empty(), "{w_ev:?} {w_fx:?}");
    assert!(ev.bit_sticks && fx.bit_sticks, "both see stick-slip");
    let rel = |a: f64, b: f64| (a - b).abs() / a.abs();
    assert!(rel(ev.bit_speed_max, fx.bit_speed_max) < 0.01, "max w_b {} vs {}", ev.bit_speed_max, fx.bit_speed_max);
    let (pe, pf) = (ev.stick_slip_period.unwrap(), fx.stick_slip_period.unwrap());
    assert!(rel(pe, pf) < 0.01, "period {pe} vs {pf}");
    assert!(rel(ev.stick_fraction, fx.stick_fraction) < 0.02, "{} vs {}", ev.stick_fraction, fx.stick_fraction);
    // Where nothing sticks, both agree on the verdict too (Fig. 3 (4)).
    let f4 = |sets: &[&str]| {
        let mut all = vec!["sim.duration=60", "sim.window=[40,60]"];
        all.extend_from_slice(sets);
        run(&scenario("paper-fig3-u8.3", &all)).summary.metrics
    };
    let (a, b) =
        (f4(&[]), f4(&["sim.solver=fixed-step", "sim.step=2e-5", "friction.bit.D_v=1e-2", "friction.rotary.D_v=1e-2"]));
    assert!(!a.bit_sticks && !b.bit_sticks);
    assert!(rel(a.bit_speed_mean, b.bit_speed_mean) < 1e-3);
}

/// The paper's D_v = 1e-6 with a practical step jumps over the band: the bit never
/// sticks, a silently wrong answer; the solver warns.
#[test]
fn a_too_large_step_jumps_the_band_and_warns() {
    let (ev, _) = metrics(&[]);
    let (fx, warnings) = metrics(&["sim.solver=fixed-step", "sim.step=1e-3"]);
    assert!(ev.bit_sticks);
    assert!(!fx.bit_sticks, "with h = 1e-3 and D_v = 1e-6 the band is jumped: {fx:?}");
    assert!(warnings.iter().any(|w| w.contains("Karnopp band")), "{warnings:?}");
}

/// Refining the tolerance does not move the results (events located on the dense
/// output inside every step, not by end-point signs).
#[test]
fn refining_the_tolerance_does_not_move_results() {
    let (a, _) = metrics(&["sim.rtol=1e-9", "sim.atol=1e-11"]);
    let (b, _) = metrics(&["sim.rtol=1e-12", "sim.atol=1e-14"]);
    let rel = |x: f64, y: f64| (x - y).abs() / x.abs();
    assert!(rel(a.bit_speed_max, b.bit_speed_max) < 1e-6);
    assert!(rel(a.stick_slip_period.unwrap(), b.stick_slip_period.unwrap()) < 1e-6);
    assert!(rel(a.stick_fraction, b.stick_fraction) < 1e-6);
    assert_eq!(a.mode_switches, b.mode_switches);
}
