//! Criterion benchmarks of the exact solvers, timed in **CPU time of the benchmark thread**
//! (`CLOCK_THREAD_CPUTIME_ID`), so that other processes on a loaded machine do not enter.
//!
//! `cargo bench --bench string`:
//! * the timing target of issue 11: scenarios/string-field-3000m.toml, a 300 s
//!   stick-slip run of the 60-element 3,000 m string of 5" pipe (J_r = 2900, J_b = 400, c_r = 50, c_b = 20 N·m·s/rad, exponential
//!   friction of field-low-speed1 at both ends: T_s,r = 400, T_c,r = 150 N·m; bit
//!   mu_s = 0.8, mu_c = 0.5, R_b = 0.108 m, Wob = 50 kN; gamma = 0.9 s/rad), open loop at
//!   the torque holding the slip equilibrium at 1 rad/s (u = 3680.3 N·m), Ts = 0.05 s
//!   (target < 0.1 s);
//! * paper-fig3-u7.4 over 100 s at Ts = 0.1 (the whole `engine::simulate`: setup, loop,
//!   trace) with the DOPRI5 `EventSolver` (the default) and with the exact `ChainSolver`
//!   (`sim.solver = "exact"`; target 5x faster than DOPRI5).
//!
//! After the criterion groups the bench prints the median CPU time of each case over 30
//! runs and the DOPRI5 / exact ratio, and the loop alone: the same `simulate_with` with a
//! plant solver that does nothing ([`Frozen`]: it holds its state), i.e. the part of
//! every run's time that no plant solver can remove (setup and context, sensors,
//! controller call, actuator, envelope check, trace). DOPRI5 / (loop alone) bounds the
//! ratio any solver can reach; a loose bound: a real run also records its event and
//! extremum rows (31 on Fig. 3), which `Frozen` does not produce.

use std::path::Path;
use std::time::Duration;

mod common;

use common::Frozen;
use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use stickslip::input::ScenarioSpec;
use stickslip::plant::{HeldInput, NY};
use stickslip::sim::closed_loop::cpu_time::thread_cpu_seconds;
use stickslip::sim::string_solver::ChainSolver;
use stickslip::sim::Settings;
use stickslip::sim::{EventSolver, LoopOptions, PlantSolver, Stop};

/// CPU time of the calling thread, in ns.
struct CpuTime;

struct NsFormatter;

impl ValueFormatter for NsFormatter {
    fn scale_values(&self, typical: f64, values: &mut [f64]) -> &'static str {
        let (f, unit) = if typical < 1e3 {
            (1.0, "ns")
        } else if typical < 1e6 {
            (1e-3, "µs")
        } else if typical < 1e9 {
            (1e-6, "ms")
        } else {
            (1e-9, "s")
        };
        values.iter_mut().for_each(|v| *v *= f);
        unit
    }
    fn scale_throughputs(&self, _typical: f64, _t: &Throughput, _values: &mut [f64]) -> &'static str {
        "ns"
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

impl Measurement for CpuTime {
    type Intermediate = f64;
    type Value = f64;
    fn start(&self) -> f64 {
        thread_cpu_seconds()
    }
    fn end(&self, t0: f64) -> f64 {
        (thread_cpu_seconds() - t0) * 1e9
    }
    fn add(&self, a: &f64, b: &f64) -> f64 {
        a + b
    }
    fn zero(&self) -> f64 {
        0.0
    }
    fn to_f64(&self, v: &f64) -> f64 {
        *v
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &NsFormatter
    }
}

/// Median CPU time of `f` over `n` runs, s.
fn median_cpu(n: usize, mut f: impl FnMut()) -> f64 {
    let mut v: Vec<f64> = (0..n)
        .map(|_| {
            let t0 = thread_cpu_seconds();
            f();
            thread_cpu_seconds() - t0
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[n / 2]
}

fn fig3() -> ScenarioSpec {
    let sets: Vec<String> = vec!["sim.duration=100".into(), "sim.window=[50,100]".into()];
    ScenarioSpec::load(Path::new("scenarios/paper-fig3-u7.4.toml"), &sets).expect("scenario")
}

fn bench(c: &mut Criterion<CpuTime>) {
    let opts = LoopOptions { time_updates: false, record_nodes: true };
    let string = ScenarioSpec::load(Path::new("scenarios/string-field-3000m.toml"), &[]).expect("scenario");
    let run_string = || {
        let mut ctrl = string.controller.build("open-loop");
        stickslip::engine::simulate(&string, ctrl.as_mut(), &opts).unwrap()
    };
    // STRING_BENCH_QUICK=1: only the medians and the ratio (no criterion groups).
    let quick = std::env::var_os("STRING_BENCH_QUICK").is_some();
    if !quick {
        let mut g = c.benchmark_group("string");
        g.sample_size(10);
        // The shipped scenario: `model = "string"` runs on the ChainSolver.
        g.bench_function("string N=60 3000 m, 300 s, exponential, Ts=0.05", |b| b.iter(run_string));
        g.finish();
    }

    let spec = fig3();
    let mut exact = spec.clone();
    exact.sim.solver = stickslip::input::SolverKind::Exact;
    let run_dopri = || {
        let mut ctrl = spec.controller.build("open-loop");
        stickslip::engine::simulate(&spec, ctrl.as_mut(), &opts).unwrap()
    };
    let run_exact = || {
        let mut ctrl = exact.controller.build("open-loop");
        stickslip::engine::simulate(&exact, ctrl.as_mut(), &opts).unwrap()
    };
    let run_taylor = || {
        let mut ctrl = spec.controller.build("open-loop");
        let mut s = ChainSolver::two_inertia(&spec.plant);
        s.affine_fast_path = false;
        stickslip::engine::simulate_with(&mut s, &spec, ctrl.as_mut(), &opts).unwrap()
    };
    let run_dopri_solver = || {
        let mut ctrl = spec.controller.build("open-loop");
        let settings = Settings { rtol: spec.sim.rtol, atol: spec.sim.atol, ..Settings::default() };
        let mut s = EventSolver::new(spec.plant, settings);
        stickslip::engine::simulate_with(&mut s, &spec, ctrl.as_mut(), &opts).unwrap()
    };
    if !quick {
        let mut g = c.benchmark_group("paper-fig3-u7.4, 100 s, Ts=0.1");
        g.bench_function("EventSolver (DOPRI5, rtol 1e-10, the default)", |b| b.iter(run_dopri));
        g.bench_function("ChainSolver exact (sim.solver = exact)", |b| b.iter(run_exact));
        g.bench_function("ChainSolver Taylor only (no cached exponentials)", |b| b.iter(run_taylor));
        g.finish();
    }

    // The solvers alone: advance sample by sample under the held open-loop input (no
    // controller, trace or setup).
    let input = HeldInput { t_m: 7.4 * spec.plant.k_m, rotary: spec.rotary, bit: spec.bit.at_wob(spec.operation.wob) };
    fn drive<S: PlantSolver>(s: &mut S, input: HeldInput) -> f64 {
        s.reset(0.0, 100.0, [0.0; NY], input);
        for k in 1..=1000 {
            while s.advance(k as f64 * 0.1).unwrap() != Stop::Reached {}
        }
        s.state()[3]
    }
    let settings = Settings { rtol: spec.sim.rtol, atol: spec.sim.atol, ..Settings::default() };
    let n = if quick { 200 } else { 30 };
    let s_dopri = median_cpu(n, || {
        std::hint::black_box(drive(&mut EventSolver::new(spec.plant, settings), input));
    });
    let s_exact = median_cpu(n, || {
        std::hint::black_box(drive(&mut ChainSolver::two_inertia(&spec.plant), input));
    });
    let mut warm = ChainSolver::two_inertia(&spec.plant);
    let s_warm = median_cpu(n, || {
        std::hint::black_box(drive(&mut warm, input));
    });
    let t_setup = median_cpu(n, || {
        std::hint::black_box(stickslip::engine::sim_setup(&spec));
        std::hint::black_box(stickslip::engine::control_context(&spec));
    });
    let t_string = median_cpu(5, || {
        std::hint::black_box(run_string());
    });
    let t_dopri = median_cpu(n, || {
        std::hint::black_box(run_dopri());
    });
    let t_dopri_s = median_cpu(n, || {
        std::hint::black_box(run_dopri_solver());
    });
    let t_exact = median_cpu(n, || {
        std::hint::black_box(run_exact());
    });
    let t_taylor = median_cpu(n, || {
        std::hint::black_box(run_taylor());
    });
    let t_loop = median_cpu(n, || {
        let mut ctrl = spec.controller.build("open-loop");
        let mut s = Frozen::new(1.0);
        std::hint::black_box(stickslip::engine::simulate_with(&mut s, &spec, ctrl.as_mut(), &opts).unwrap());
    });
    println!("median CPU time (thread), s:");
    println!("  string N=60 300 s:           {t_string:.4} (target < 0.1)");
    println!("  fig3 100 s DOPRI5 simulate:  {t_dopri:.6}  (EventSolver via simulate_with: {t_dopri_s:.6})");
    println!("  fig3 100 s exact simulate:   {t_exact:.6}");
    println!("  fig3 100 s Taylor only:      {t_taylor:.6}");
    println!("  ratio DOPRI5 / exact:        {:.2} (target >= 5)", t_dopri / t_exact);
    println!(
        "  loop alone (a solver that does nothing): {t_loop:.6}; no solver can beat DOPRI5 by more than {:.2}x",
        t_dopri / t_loop
    );
    println!(
        "  solvers alone (advance over the 1000 samples): DOPRI5 {s_dopri:.6}, exact {s_exact:.6}, ratio {:.2}",
        s_dopri / s_exact
    );
    println!(
        "  exact solver alone with its exponentials already cached: {s_warm:.6}; setup + context alone: {t_setup:.6}"
    );
}

fn cpu() -> Criterion<CpuTime> {
    Criterion::default().with_measurement(CpuTime).measurement_time(Duration::from_secs(3))
}

criterion_group! { name = benches; config = cpu(); targets = bench }
criterion_main!(benches);
