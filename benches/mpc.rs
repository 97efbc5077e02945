//! Criterion benchmark of one MPC update (Kalman estimation + Clarabel QP) with the
//! default `controllers/mpc.toml` (horizon 1.2 torsional periods), on a realistic
//! closed-loop measurement sequence.
//!
//! `cargo bench --bench mpc`. The sequence is recorded once from the closed loop of
//! `scenarios/lab-coulomb-speed12.toml` (stick-slip in open loop; the MPC starts the
//! bit from rest and holds 12 rad/s) and `field-exp-speed3.toml`; each benchmark
//! iteration replays the next sample of the sequence on a controller that has seen
//! all the previous ones, so the QPs solved are exactly those of the closed loop
//! (the replayed `motor_torque` is the recorded one). Before criterion runs, one full
//! replay is timed per update and the median, p99 and max are printed (the issue's
//! targets: median <= 150 us, p99 <= 400 us). On a loaded machine use instruction
//! counts instead: `valgrind --tool=callgrind target/release/deps/mpc-* --replay-only`.

use std::path::Path;
use std::time::Instant;

use criterion::{black_box, Criterion};
use stickslip::control::mpc::Mpc;
use stickslip::control::{ControlContext, Controller, Measurement, Tick};
use stickslip::sim::LoopOptions;
use stickslip::spec::{load_controller, ScenarioSpec};

/// Records every (tick, measurement) the controller sees in a closed-loop run.
struct Recorder {
    inner: Box<dyn Controller>,
    ctx: Option<ControlContext>,
    seq: Vec<(Tick, Measurement)>,
}

impl Controller for Recorder {
    fn name(&self) -> &str {
        "recorder"
    }
    fn reset(&mut self, ctx: &ControlContext) -> Result<(), stickslip::control::ControlError> {
        self.ctx = Some(ctx.clone());
        self.inner.reset(ctx)
    }
    fn update(&mut self, tick: Tick, y: &Measurement) -> stickslip::control::Command {
        self.seq.push((tick, *y));
        self.inner.update(tick, y)
    }
}

struct Sequence {
    label: String,
    ctx: ControlContext,
    seq: Vec<(Tick, Measurement)>,
    controller: stickslip::control::ControllerSpec,
}

fn record(scenario: &str, duration: f64) -> Sequence {
    let (_, spec_c) = load_controller(Path::new("controllers/mpc.toml")).expect("controller file");
    let sets = vec![format!("sim.duration={duration}"), format!("sim.window=[{},{duration}]", duration / 2.0)];
    let spec = ScenarioSpec::load(Path::new(&format!("scenarios/{scenario}.toml")), &sets).expect("scenario");
    let mut rec = Recorder { inner: spec_c.build("mpc"), ctx: None, seq: Vec::new() };
    stickslip::engine::simulate(&spec, &mut rec, &LoopOptions { time_updates: false }).expect("closed loop runs");
    Sequence { label: scenario.to_string(), ctx: rec.ctx.unwrap(), seq: rec.seq, controller: spec_c }
}

fn fresh(s: &Sequence) -> Box<dyn Controller> {
    let mut c = s.controller.build("mpc");
    c.reset(&s.ctx).unwrap();
    c
}

/// One timed replay of the whole sequence: per-update times, µs.
fn replay_times(s: &Sequence) -> Vec<f64> {
    let mut c = fresh(s);
    let mut t = Vec::with_capacity(s.seq.len());
    for (tick, y) in &s.seq {
        let t0 = Instant::now();
        black_box(c.update(*tick, y));
        t.push(t0.elapsed().as_secs_f64() * 1e6);
    }
    t
}

fn pct(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let replay_only = std::env::args().any(|a| a == "--replay-only");
    let seqs = [record("lab-coulomb-speed12", 100.0), record("field-exp-speed3", 150.0)];
    for s in &seqs {
        let mut mpc = Mpc::new(
            "mpc",
            match &s.controller {
                stickslip::control::ControllerSpec::Mpc(m) => m.clone(),
                _ => unreachable!(),
            },
        );
        mpc.reset(&s.ctx).unwrap();
        for (tick, y) in &s.seq {
            mpc.update(*tick, y);
        }
        let st = mpc.stats();
        println!(
            "{}: {} solves, {:.2} iterations per solve, {} fallbacks, Clarabel solve time mean {:.1} us",
            s.label,
            st.solves,
            st.iterations as f64 / st.solves.max(1) as f64,
            st.fallbacks,
            st.solve_time_total / st.solves.max(1) as f64 * 1e6
        );
        let d = mpc.qp().unwrap().design();
        let mut t = replay_times(s);
        let n = t.len();
        println!(
            "{}: {} updates, Ts = {} s, horizon N = {} samples, {} moves: update median {:.1} us, p99 {:.1} us, max {:.1} us",
            s.label,
            n,
            s.ctx.sample_time,
            d.horizon(),
            d.blocks.len(),
            pct(&mut t, 0.5),
            pct(&mut t, 0.99),
            pct(&mut t, 1.0)
        );
    }
    if replay_only {
        return;
    }
    let mut crit = Criterion::default().configure_from_args();
    let mut g = crit.benchmark_group("mpc update (estimation + QP), controllers/mpc.toml");
    for s in &seqs {
        g.bench_function(s.label.as_str(), |b| {
            let mut c = fresh(s);
            let mut k = 0usize;
            b.iter_custom(|iters| {
                let mut total = std::time::Duration::ZERO;
                for _ in 0..iters {
                    if k == s.seq.len() {
                        c = fresh(s); // restart the sequence (untimed)
                        k = 0;
                    }
                    let (tick, y) = &s.seq[k];
                    let t0 = Instant::now();
                    black_box(c.update(*tick, y));
                    total += t0.elapsed();
                    k += 1;
                }
                total
            })
        });
    }
    g.finish();
    crit.final_summary();
}
