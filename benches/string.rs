//! Criterion benchmarks of the exact Taylor solver ([`ChainSolver`]).
//!
//! `cargo bench --bench string`:
//! * the timing target of issue 11: scenarios/string-field-3000m.toml, a 300 s
//!   stick-slip run of the 60-element 3,000 m string of 5" pipe (J_r = 2900, J_b = 400, c_r = 50, c_b = 20 N·m·s/rad, exponential
//!   friction of field-low-speed1 at both ends: T_s,r = 400, T_c,r = 150 N·m; bit
//!   mu_s = 0.8, mu_c = 0.5, R_b = 0.108 m, Wob = 50 kN; gamma = 0.9 s/rad), open loop at
//!   the torque holding the slip equilibrium at 1 rad/s (u = 3680.3 N·m), Ts = 0.05 s;
//! * paper-fig3-u7.4 over 100 s at Ts = 0.1 with today's DOPRI5 `EventSolver` and with
//!   the `ChainSolver` of the two-inertia model (the ratio of the two is the speed-up).

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use stickslip::sim::string_solver::ChainSolver;
use stickslip::sim::Settings;
use stickslip::sim::{EventSolver, LoopOptions};
use stickslip::spec::ScenarioSpec;

fn bench(c: &mut Criterion) {
    let opts = LoopOptions { time_updates: false };
    let mut g = c.benchmark_group("string");
    g.sample_size(10);
    // The shipped scenario: `model = "string"` runs on the ChainSolver.
    let spec = ScenarioSpec::load(Path::new("scenarios/string-field-3000m.toml"), &[]).expect("scenario");
    g.bench_function("string N=60 3000 m, 300 s, exponential, Ts=0.05", |b| {
        b.iter(|| {
            let mut ctrl = spec.controller.build("open-loop");
            stickslip::engine::simulate(&spec, ctrl.as_mut(), &opts).unwrap()
        })
    });
    g.finish();

    let mut g = c.benchmark_group("paper-fig3-u7.4, 100 s, Ts=0.1");
    let sets: Vec<String> = vec!["sim.duration=100".into(), "sim.window=[50,100]".into()];
    let spec = ScenarioSpec::load(Path::new("scenarios/paper-fig3-u7.4.toml"), &sets).expect("scenario");
    g.bench_function("EventSolver (DOPRI5, rtol 1e-10)", |b| {
        b.iter(|| {
            let mut ctrl = spec.controller.build("open-loop");
            let settings = Settings { rtol: spec.sim.rtol, atol: spec.sim.atol, ..Settings::default() };
            let mut s = EventSolver::new(spec.plant, settings);
            stickslip::engine::simulate_with(&mut s, &spec, ctrl.as_mut(), &opts).unwrap()
        })
    });
    g.bench_function("ChainSolver (Taylor, exact)", |b| {
        b.iter(|| {
            let mut ctrl = spec.controller.build("open-loop");
            let mut s = ChainSolver::two_inertia(&spec.plant);
            stickslip::engine::simulate_with(&mut s, &spec, ctrl.as_mut(), &opts).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
