//! The seed paper's claims for Figs. 3 and 4, from rest, window [100, 200] s.

mod common;

use common::*;

#[test]
fn fig3_claims() {
    // (1) u = 7.3: no sustained stick-slip: the string comes to rest for good.
    let m = run(&scenario("paper-fig3-u7.3", &[])).summary.metrics;
    assert!(m.stick_fraction == 1.0 && m.bit_speed_mean == 0.0, "{m:?}");
    // (2), (3) u = 7.4, 8.1: stick-slip at the bit, the bit peaking at several times its mean.
    for name in ["paper-fig3-u7.4", "paper-fig3-u8.1"] {
        let m = run(&scenario(name, &[])).summary.metrics;
        assert!(m.bit_sticks && m.stick_fraction > 0.3 && m.stick_fraction < 0.9, "{name}: {m:?}");
        assert!(m.stick_slip_period.is_some() && m.bit_speed_max > 3.0 * m.surface_speed_mean, "{name}: {m:?}");
    }
    // (4) u = 8.3: suppressed, on the slip equilibrium.
    let m = run(&scenario("paper-fig3-u8.3", &[])).summary.metrics;
    assert!(m.suppressed && m.ssi < 1e-6, "{m:?}");
}

#[test]
fn fig3_critical_inputs_lie_between_the_papers_values() {
    // Lower threshold in (7.3, 7.4), upper in (8.1, 8.3): bisection bracket from the
    // study in reports/paper.md; check both sides of each bracket.
    let sticks = |u: f64| {
        let m = run(&scenario("paper-fig3-u7.4", &[&format!("controller.u={u}")])).summary.metrics;
        m.bit_sticks && m.stick_fraction < 1.0
    };
    assert!(!sticks(7.3857) && sticks(7.3858));
    assert!(sticks(8.1538) && !sticks(8.1539));
}

#[test]
fn fig4_claims() {
    let m = run(&scenario("paper-fig4-1", &[])).summary.metrics;
    assert!(m.bit_sticks && m.stick_slip_period.is_some(), "case (1) sticks: {m:?}");
    for name in ["paper-fig4-2", "paper-fig4-3", "paper-fig4-4"] {
        let m = run(&scenario(name, &[])).summary.metrics;
        assert!(m.suppressed && m.bit_speed_mean > 1.0, "{name}: {m:?}");
    }
    // Case (4)'s threshold on c_b: just below it the bit still sticks.
    let below = run(&scenario("paper-fig4-4", &["plant.c_b=0.0403"])).summary.metrics;
    let above = run(&scenario("paper-fig4-4", &["plant.c_b=0.04031"])).summary.metrics;
    assert!(below.bit_sticks && !above.bit_sticks);
}

/// Agreement with the independent Python event-driven reference
/// (tools/reference/ref_sim.py, scipy DOP853 at rtol 1e-12), Fig. 4 (1).
#[test]
fn fig4_case1_matches_the_independent_reference() {
    let m = run(&scenario("paper-fig4-1", &[])).summary.metrics;
    let close = |a: f64, b: f64| (a - b).abs() < 1e-8 * b.abs();
    assert!(close(m.bit_speed_max, 46.10277822288848), "{}", m.bit_speed_max);
    assert!(close(m.stick_fraction, 0.6156170438835922), "{}", m.stick_fraction);
    assert!(close(m.stick_slip_period.unwrap(), 6.8011902441545065));
    assert!(close(m.bit_speed_mean, 10.40608365831435));
    assert_eq!(m.mode_switches, 30);
}

/// Fig. 3 (2) against the same independent reference (rtol 1e-12 there), window [100, 200] s.
#[test]
fn fig3_u74_matches_the_independent_reference() {
    let m = run(&scenario("paper-fig3-u7.4", &[])).summary.metrics;
    let close = |a: f64, b: f64| (a - b).abs() < 1e-8 * b.abs();
    assert!(close(m.bit_speed_max, 41.58648280209612), "{}", m.bit_speed_max);
    assert!(close(m.stick_slip_period.unwrap(), 9.91411610458476));
    assert!(close(m.stick_fraction, 0.7719292756478175), "{}", m.stick_fraction);
    assert!(close(m.bit_speed_mean, 5.749600183178041), "{}", m.bit_speed_mean);
    assert_eq!(m.mode_switches, 20);
}
