//! The n-element string and the exact Taylor solver ([`ChainSolver`]): agreement with the
//! paper's two-inertia model and its DOPRI5 event solver, the N = 1 string equal to the
//! two-inertia model, energy balance, and agreement with a fine RK4 reference.

mod common;

use common::*;
use stickslip::metrics::{self, energy_balance, Metrics};
use stickslip::plant::string::StringParams;
use stickslip::scenario::ScenarioSpec;
use stickslip::sim::integrator::Settings;
use stickslip::sim::string_solver::ChainSolver;
use stickslip::sim::{run_with, EventSolver, LoopOptions, PlantSolver, RunOutput};

fn opts() -> LoopOptions {
    LoopOptions { time_updates: false }
}

fn run_solver<S: PlantSolver>(s: &mut S, spec: &ScenarioSpec) -> RunOutput {
    let mut ctrl = spec.controller.build("open-loop");
    run_with(s, spec, ctrl.as_mut(), &opts()).unwrap_or_else(|e| panic!("{e}"))
}

fn metrics_of(out: &RunOutput, spec: &ScenarioSpec) -> Metrics {
    metrics::compute(&out.trace, spec.sim.window).unwrap()
}

/// Relative agreement of the severity and energy metrics.
fn assert_metrics_close(a: &Metrics, b: &Metrics, tol: f64, what: &str) {
    let pairs = [
        ("ssi", a.ssi, b.ssi),
        ("stick_fraction", a.stick_fraction, b.stick_fraction),
        ("energy", a.energy, b.energy),
        ("bit_speed_max", a.bit_speed_max, b.bit_speed_max),
        ("bit_speed_min", a.bit_speed_min, b.bit_speed_min),
        ("bit_speed_mean", a.bit_speed_mean, b.bit_speed_mean),
        ("surface_speed_mean", a.surface_speed_mean, b.surface_speed_mean),
        ("surface_speed_max", a.surface_speed_max, b.surface_speed_max),
    ];
    for (k, x, y) in pairs {
        let scale = x.abs().max(y.abs()).max(1e-3);
        assert!((x - y).abs() <= tol * scale, "{what}: {k} {x} vs {y} (tol {tol})");
    }
    assert_eq!(a.bit_sticks, b.bit_sticks, "{what}: bit_sticks");
}

#[test]
fn two_inertia_chain_agrees_with_the_dopri5_event_solver_on_fig3() {
    for name in ["paper-fig3-u7.4", "paper-fig3-u8.1", "paper-fig4-1", "paper-fig4-3"] {
        let spec = scenario(name, &["sim.rtol=1e-12", "sim.atol=1e-14"]);
        let mut ev = EventSolver::new(spec.plant, Settings { rtol: 1e-12, atol: 1e-14, ..Settings::default() });
        let a = run_solver(&mut ev, &spec);
        let mut ex = ChainSolver::two_inertia(&spec.plant);
        let b = run_solver(&mut ex, &spec);
        let (ma, mb) = (metrics_of(&a, &spec), metrics_of(&b, &spec));
        eprintln!("{name}: dopri5 {:?}\n taylor {:?}\n stats {:?} vs {:?}", ma, mb, a.stats, b.stats);
        assert_metrics_close(&ma, &mb, 1e-6, name);
        let eb = energy_balance(&b.trace, (0.0, spec.sim.duration));
        assert!(eb.relative < 1e-10, "{name}: {eb:?}");
    }
}
