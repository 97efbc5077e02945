//! Criterion benchmarks of the exact Taylor solver ([`ChainSolver`]).
//!
//! `cargo bench --bench string`:
//! * the timing target of issue 11: a 300 s stick-slip run of the 60-element 3,000 m
//!   string of 5" pipe (J_r = 2900, J_b = 400, c_r = 50, c_b = 20 N·m·s/rad, exponential
//!   friction of field-low-speed1 at both ends: T_s,r = 400, T_c,r = 150 N·m; bit
//!   mu_s = 0.8, mu_c = 0.5, R_b = 0.108 m, Wob = 50 kN; gamma = 0.9 s/rad), open loop at
//!   the torque holding the slip equilibrium at 1 rad/s (u = 3680.3 N·m), Ts = 0.05 s;
//! * paper-fig3-u7.4 over 100 s at Ts = 0.1 with today's DOPRI5 `EventSolver` and with
//!   the `ChainSolver` of the two-inertia model (the ratio of the two is the speed-up).

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use stickslip::plant::string::StringParams;
use stickslip::sim::string_solver::ChainSolver;
use stickslip::sim::Settings;
use stickslip::sim::{EventSolver, LoopOptions};
use stickslip::spec::ScenarioSpec;

/// The field string case as a scenario (the string data are in [`StringParams::field_5in_3000m`]).
pub const FIELD_STRING: &str = r#"name = "string-field-3000m"
[sim]
duration = 300.0
sample_time = 0.05
window = [100.0, 300.0]
[plant]
J_r = 2900
J_b = 400
k = 1.0
c = 0.0
c_r = 50
c_b = 20
[friction.rotary]
law = "exponential"
gamma = 0.9
T_s = 400.0
T_c = 150.0
[friction.bit]
law = "exponential"
gamma = 0.9
mu_s = 0.8
mu_c = 0.5
R_b = 0.108
[operation]
wob = 50000.0
[controller]
kind = "open-loop"
u = 3680.2852637149203
"#;

fn bench(c: &mut Criterion) {
    let opts = LoopOptions { time_updates: false };
    let mut g = c.benchmark_group("string");
    g.sample_size(10);
    let spec = ScenarioSpec::from_toml_str(FIELD_STRING, "string-field-3000m.toml", &[]).expect("scenario");
    let sp = StringParams::field_5in_3000m().with_ends(&spec.plant);
    g.bench_function("string N=60 3000 m, 300 s, exponential, Ts=0.05", |b| {
        b.iter(|| {
            let mut ctrl = spec.controller.build("open-loop");
            let mut s = ChainSolver::for_string(&sp);
            stickslip::engine::simulate_with(&mut s, &spec, ctrl.as_mut(), &opts).unwrap()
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
