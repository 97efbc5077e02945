//! Criterion benchmark of one `Simulation::step`: the per-sample cost of the steppable
//! loop (sensors, actuator limits, schedule, envelope check, the trace row, the command
//! check) beyond the plant solver.
//!
//! `cargo bench --bench step`. Three timings per sample, all over the 1,000 samples of
//! the Fig. 3 scenario (Ts = 0.1 s, 100 s) with the trivial law u = 7.4:
//! - `loop only`: the [`Stepper`] on a solver that does no work ([`Frozen`]) (its `advance` reaches
//!   the stop at once): the loop's own overhead per sample;
//! - `Simulation::step`: the scenario's real solver, boxed as `Simulation` holds it;
//! - `EventSolver alone`: the same solver advanced sample to sample with the same held
//!   input changes, without the loop, so that the difference of the two is the overhead.
//!
//! Times are the thread's CPU time (read once per run of 1,000 samples), so that other
//! processes on a loaded machine do not inflate them.

mod common;

use std::path::Path;
use std::time::Duration;

use common::Frozen;
use criterion::{criterion_group, Criterion};
use stickslip::control::Command;
use stickslip::engine::sim_setup;
use stickslip::input::ScenarioSpec;
use stickslip::plant::{HeldInput, NY};
use stickslip::sim::closed_loop::cpu_time::thread_cpu_seconds;
use stickslip::sim::{solver_for, EventSolver, LoopOptions, PlantSolver, Settings, Stepper, Stop};

const OPTS: LoopOptions = LoopOptions { time_updates: false, record_nodes: false };

fn spec() -> ScenarioSpec {
    let sets = ["sim.duration=100".to_string(), "sim.window=[50,100]".to_string()];
    ScenarioSpec::load(Path::new("scenarios/paper-fig3-u7.4.toml"), &sets).expect("scenario")
}

/// Steps `sim` to its end with u = 7.4; the number of samples. Not inlined, so that
/// `valgrind --tool=callgrind --toggle-collect='*step_to_end*'` counts the loop's
/// instructions alone (see [`main`]'s `STEP_CALLGRIND_RUNS`).
#[inline(never)]
fn step_to_end<S: PlantSolver>(sim: &mut Stepper<S>) -> u64 {
    let mut n = 0;
    while !sim.done() {
        std::hint::black_box(sim.step(Command::torque(7.4)).unwrap());
        n += 1;
    }
    n
}

/// Time per sample of `iters` samples, stepping fresh runs of 1,000 samples each.
fn per_sample<S: PlantSolver>(iters: u64, mut make: impl FnMut() -> Stepper<S>) -> Duration {
    let mut total = Duration::ZERO;
    let mut left = iters;
    while left > 0 {
        let mut sim = make();
        let t0 = thread_cpu_seconds();
        while left > 0 && !sim.done() {
            std::hint::black_box(sim.step(Command::torque(7.4)).unwrap());
            left -= 1;
        }
        total += Duration::from_secs_f64(thread_cpu_seconds() - t0);
    }
    total
}

fn bench(c: &mut Criterion) {
    let spec = spec();
    let setup = sim_setup(&spec);
    let mut g = c.benchmark_group("one sample of paper-fig3-u7.4 (Ts 0.1 s), u = 7.4");
    g.bench_function("loop only (Stepper on a solver that does no work)", |b| {
        b.iter_custom(|iters| {
            per_sample(iters, || Stepper::with_solver(setup.clone(), Frozen::new(0.0), &OPTS).unwrap())
        })
    });
    g.bench_function("Simulation::step (the scenario's event solver, boxed)", |b| {
        // What `Simulation::new` builds: the setup's solver behind a box.
        b.iter_custom(|iters| {
            per_sample(iters, || Stepper::with_solver(setup.clone(), solver_for(&setup).0, &OPTS).unwrap())
        })
    });
    g.bench_function("EventSolver alone, sample to sample", |b| {
        b.iter_custom(|iters| {
            let settings = Settings { rtol: spec.sim.rtol, atol: spec.sim.atol, ..Settings::default() };
            let ts = setup.timing.sample_time;
            let n = setup.timing.samples();
            let input =
                |t_m: f64| HeldInput { t_m, rotary: setup.rotary, bit: setup.bit_coefficients_at(0.0).at_wob(100.0) };
            let mut total = Duration::ZERO;
            let mut left = iters;
            while left > 0 {
                let mut s = EventSolver::new(setup.plant, settings);
                s.reset(0.0, setup.timing.duration, [0.0; NY], input(0.0));
                let t0 = thread_cpu_seconds();
                let mut k = 0;
                while left > 0 && k < n {
                    s.set_input(input(7.4));
                    let t_next = if k + 1 < n { (k + 1) as f64 * ts } else { setup.timing.duration };
                    while !matches!(s.advance(t_next).unwrap(), Stop::Reached) {}
                    std::hint::black_box(s.state());
                    k += 1;
                    left -= 1;
                }
                total += Duration::from_secs_f64(thread_cpu_seconds() - t0);
            }
            total
        })
    });
    g.finish();
}

criterion_group!(benches, bench);

/// `STEP_CALLGRIND_RUNS=R target/release/deps/step-*` (no criterion): R runs of the
/// `loop only` case through [`step_to_end`], for an instruction count per sample:
/// `valgrind --tool=callgrind --toggle-collect='*step_to_end*' ...` then Ir / (R·1,000).
/// `STEP_CALLGRIND_SOLVER=1` runs the scenario's solver instead of [`Frozen`].
fn main() {
    if let Some(runs) = std::env::var("STEP_CALLGRIND_RUNS").ok().and_then(|r| r.parse::<u64>().ok()) {
        let setup = sim_setup(&spec());
        let real = std::env::var_os("STEP_CALLGRIND_SOLVER").is_some();
        let mut samples = 0;
        for _ in 0..runs {
            samples += if real {
                step_to_end(&mut Stepper::with_solver(setup.clone(), solver_for(&setup).0, &OPTS).unwrap())
            } else {
                step_to_end(&mut Stepper::with_solver(setup.clone(), Frozen::new(0.0), &OPTS).unwrap())
            };
        }
        println!("{samples} samples stepped");
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
