//! Criterion benchmarks of the plant solvers on `paper-fig3-u7.4` over 100 s simulated.
//!
//! `cargo bench --bench plant`. The event solver is timed at the scenario's settings
//! (rtol 1e-10) and at rtol 1e-8; the fixed-step Karnopp solver at a step and band
//! that match the event solver to 1% (see tests/solver_agreement.rs).

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use stickslip::input::ScenarioSpec;
use stickslip::sim::LoopOptions;

fn load(sets: &[&str]) -> ScenarioSpec {
    let mut o: Vec<String> = vec!["sim.duration=100".into(), "sim.window=[50,100]".into()];
    o.extend(sets.iter().map(|s| s.to_string()));
    ScenarioSpec::load(Path::new("scenarios/paper-fig3-u7.4.toml"), &o).expect("scenario")
}

fn bench(c: &mut Criterion) {
    let opts = LoopOptions { time_updates: false, record_nodes: true };
    let mut g = c.benchmark_group("paper-fig3-u7.4, 100 s");
    for (label, sets) in [
        ("event rtol=1e-10 (scenario file, Ts=0.1)", vec![]),
        ("event rtol=1e-8 Ts=0.1", vec!["sim.rtol=1e-8"]),
        ("event rtol=1e-10 Ts=0.01", vec!["sim.sample_time=0.01"]),
    ] {
        let spec = load(&sets);
        g.bench_function(label, |b| {
            b.iter(|| {
                let mut ctrl = spec.controller.build("open-loop");
                stickslip::engine::simulate(&spec, ctrl.as_mut(), &opts).unwrap()
            })
        });
    }
    g.sample_size(10);
    let spec = load(&["sim.solver=fixed-step", "sim.step=2e-5", "friction.bit.D_v=1e-2", "friction.rotary.D_v=1e-2"]);
    g.bench_function("fixed-step RK4 h=2e-5 D_v=1e-2", |b| {
        b.iter(|| {
            let mut ctrl = spec.controller.build("open-loop");
            stickslip::engine::simulate(&spec, ctrl.as_mut(), &opts).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
