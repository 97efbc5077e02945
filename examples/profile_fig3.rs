//! Profiling probe: runs paper-fig3-u7.4 over 100 s N times (for callgrind/perf):
//! `cargo run --release --example profile_fig3 -- 100 sim.rtol=1e-8`.
use std::path::Path;
use stickslip::input::ScenarioSpec;
use stickslip::sim::LoopOptions;
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args.first().map(|s| s.parse().unwrap()).unwrap_or(100);
    let mut o: Vec<String> = vec!["sim.duration=100".into(), "sim.window=[50,100]".into()];
    o.extend(args.iter().skip(1).cloned());
    let spec = ScenarioSpec::load(Path::new("scenarios/paper-fig3-u7.4.toml"), &o).unwrap();
    let opts = LoopOptions { time_updates: false, record_nodes: true };
    let t = std::time::Instant::now();
    let mut steps = 0;
    for _ in 0..n {
        let mut c = spec.controller.build("x");
        let out = stickslip::engine::simulate(&spec, c.as_mut(), &opts).unwrap();
        steps += out.stats.steps;
    }
    println!("{:?} per run, steps {}", t.elapsed() / n as u32, steps / n as u64);
}
