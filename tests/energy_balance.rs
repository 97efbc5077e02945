//! Energy balance: input work = Δ(kinetic + spring energy) + viscous + friction
//! dissipation, closed to 1e-8 relative on every paper scenario (whole run and window).

mod common;

use common::*;
use stickslip::metrics::energy_balance;

const PAPER: &[&str] = &[
    "paper-fig3-u7.3",
    "paper-fig3-u7.4",
    "paper-fig3-u8.1",
    "paper-fig3-u8.3",
    "paper-fig4-1",
    "paper-fig4-2",
    "paper-fig4-3",
    "paper-fig4-4",
];

#[test]
fn energy_balance_closes_on_every_paper_scenario() {
    for name in PAPER {
        let spec = scenario(name, &[]);
        let fin = run(&spec);
        for window in [(0.0, spec.sim.duration), spec.sim.window] {
            let eb = energy_balance(&fin.output.trace, window);
            assert!(eb.relative < 1e-8, "{name} {window:?}: {eb:?}");
            assert!(eb.residual.abs() < 1e-8 * eb.input.max(1.0), "{name} {window:?}: {eb:?}");
        }
        // The friction and viscous dissipation are each a real share of the input.
        let eb = energy_balance(&fin.output.trace, (0.0, spec.sim.duration));
        assert!(eb.input > 1.0, "{name}: no work done? {eb:?}");
        assert!(eb.viscous > 0.0 && eb.friction > 0.0, "{name}: {eb:?}");
    }
}

/// A sign error anywhere (e.g. friction doing work) would break the balance; so would
/// a velocity jump at an event. Check that the balance is sensitive: dropping the
/// friction term leaves a residual of the size of the friction dissipation.
#[test]
fn the_balance_is_not_vacuous() {
    let spec = scenario("paper-fig3-u7.4", &[]);
    let fin = run(&spec);
    let eb = energy_balance(&fin.output.trace, (0.0, spec.sim.duration));
    let without_friction = eb.input - eb.stored_change - eb.viscous;
    assert!((without_friction - eb.friction).abs() < 1e-8 * eb.input);
    assert!(eb.friction > 0.1 * eb.input, "stick-slip dissipates a large share in friction: {eb:?}");
}
