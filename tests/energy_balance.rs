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

/// The balance must be able to fail. Drop the friction column from the bookkeeping (as a
/// solver that forgot the friction power would): the balance then misses the friction
/// work, which is computed here without the trace's energy columns. Fig. 3 (2) has
/// Coulomb friction at both ends (T_c,r = 0.05 N·m, T_c,b = mu_c R_b Wob = 5 N·m) and an
/// event solver, so a slipping inertia dissipates T_c |w| and a stuck one (w = 0 exactly)
/// nothing: the friction work is T_c,r·|path of phi_r| + T_c,b·|path of phi_b|, the angle
/// paths summed row by row (each speed sign change is an event row, checked). The input
/// work is u·Δphi_r (constant u) and the stored energy ½J_r w_r² + ½J_b w_b² +
/// ½k(phi_r − phi_b)², both from the state columns, as independent checks of those terms.
#[test]
fn dropping_the_friction_column_breaks_the_balance_by_the_independent_friction_work() {
    let spec = scenario("paper-fig3-u7.4", &[]);
    let fin = run(&spec);
    let tr = &fin.output.trace;
    let eb = energy_balance(tr, (0.0, spec.sim.duration));
    assert!(eb.relative < 1e-8, "{eb:?}");

    let (u, t_cr, t_cb) = (7.4, 0.05, 0.5 * 0.1 * 100.0);
    let (j_r, j_b, k) = (0.518, 0.0318, 0.073);
    let n = tr.len();
    // Every sign change of a speed lies on a recorded row (an event), so within a row
    // interval the speed keeps one sign and |∫w dt| = |Δphi|.
    for (name, w) in [("w_r", &tr.w_r), ("w_b", &tr.w_b)] {
        let flips = (1..n).filter(|&i| w[i - 1] * w[i] < 0.0).count();
        assert_eq!(flips, 0, "{name} changes sign between two rows");
    }
    let path = |phi: &[f64]| (1..n).map(|i| (phi[i] - phi[i - 1]).abs()).sum::<f64>();
    let friction_work = t_cr * path(&tr.phi_r) + t_cb * path(&tr.phi_b);
    let input_work = u * (tr.phi_r[n - 1] - tr.phi_r[0]);
    let stored = |i: usize| {
        0.5 * j_r * tr.w_r[i].powi(2) + 0.5 * j_b * tr.w_b[i].powi(2) + 0.5 * k * (tr.phi_r[i] - tr.phi_b[i]).powi(2)
    };
    let scale = eb.input;
    assert!((eb.input - input_work).abs() < 1e-9 * scale, "input {} vs u·Δphi_r {input_work}", eb.input);
    assert!(
        (eb.stored_change - (stored(n - 1) - stored(0))).abs() < 1e-9 * scale,
        "stored {} vs {}",
        eb.stored_change,
        stored(n - 1) - stored(0)
    );
    // The independent terms close the balance on their own with the trace's viscous column.
    let closed = input_work - (stored(n - 1) - stored(0)) - eb.viscous - friction_work;
    assert!(closed.abs() < 1e-8 * scale, "independent balance residual {closed} of {scale}");

    // The perturbation: the balance without the friction column.
    let without_friction = eb.input - eb.stored_change - eb.viscous;
    let relative = without_friction.abs() / eb.input;
    assert!(relative > 0.5, "the perturbed balance must fail, and by a lot: {relative}");
    assert!(
        (without_friction - friction_work).abs() < 1e-8 * scale,
        "missing {without_friction} J, the friction work is {friction_work} J"
    );
    // And the reference's own bookkeeping of this run (tools/reference/RESULTS.md, energy
    // balance table, Fig. 3 u = 7.4 over 200 s: W_in 9298.652 J, D_fric 5882.249 J).
    assert!((input_work - 9298.652).abs() < 1e-3, "{input_work}");
    assert!((friction_work - 5882.249).abs() < 1e-3, "{friction_work}");
}
