//! Criterion benchmark of one MPC update (Kalman estimation + Clarabel QP) with the
//! default `controllers/mpc.toml` (horizon 1.2 torsional periods) and
//! `controllers/mpc-wob.toml` (torque and WOB), on realistic closed-loop measurement
//! sequences.
//!
//! `cargo bench --bench mpc` (`MPC_BENCH=string` or `two-inertia`: one group; the string
//! group replays the modal-model MPC of issue 19 on string-field-exp-speed3,
//! string-field-surface-noise, well-deviated-4500m-drilling and well-a-startup-60rpm).
//! The sequence is recorded once from the closed loop of
//! `scenarios/lab-coulomb-speed12.toml` (stick-slip in open loop; the MPC starts the
//! bit from rest and holds 12 rad/s) and `field-exp-speed3.toml`; each benchmark
//! iteration replays the next sample of the sequence on a controller that has seen
//! all the previous ones, so the QPs solved are exactly those of the closed loop
//! (the replayed `motor_torque` is the recorded one). Before criterion runs, one full
//! replay is timed per update with the bench thread's CPU time
//! (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`, Linux; wall time elsewhere), so that other
//! processes on a loaded machine do not enter, and the median, p99 and max are printed
//! with the Clarabel iterations per solve (issue 9's targets: torque-only median <= 60
//! us and p99 <= 150 us, mpc-wob median <= 150 us), and split by what the update did:
//! the QP answered by the exact unconstrained shortcut (`qp::UnconstrainedShortcut`,
//! Clarabel not called), solved by Clarabel, or no QP (start-up, break-away ramp). Criterion's own figures are wall
//! time of the bench thread (`Instant`). `cargo bench --bench mpc -- --replay-only`
//! prints the replay figures only.

use std::path::Path;
use std::time::Instant;

use clarabel::solver::SolverStatus;
use criterion::{black_box, Criterion};
use stickslip::control::mpc::Mpc;
use stickslip::control::{ControlContext, Controller, Measurement, Tick};
use stickslip::input::{load_controller, ScenarioSpec};
use stickslip::sim::LoopOptions;

/// CPU time of the calling thread, s (Linux: `clock_gettime(CLOCK_THREAD_CPUTIME_ID)`,
/// from the C library std already links; elsewhere wall time).
#[cfg(all(target_os = "linux", target_pointer_width = "64"))]
fn thread_cpu_seconds() -> f64 {
    #[repr(C)]
    struct Timespec {
        tv_sec: i64,
        tv_nsec: i64,
    }
    extern "C" {
        fn clock_gettime(clock: i32, tp: *mut Timespec) -> i32;
    }
    const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
    let mut t = Timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `t` is a valid, writable timespec; the clock id is Linux's constant.
    let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut t) };
    if rc == 0 {
        t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
    } else {
        wall_seconds()
    }
}

#[cfg(not(all(target_os = "linux", target_pointer_width = "64")))]
fn thread_cpu_seconds() -> f64 {
    wall_seconds()
}

fn wall_seconds() -> f64 {
    use std::sync::OnceLock;
    static T0: OnceLock<Instant> = OnceLock::new();
    T0.get_or_init(Instant::now).elapsed().as_secs_f64()
}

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

fn record(scenario: &str, controller: &str, duration: f64) -> Sequence {
    // `MPC_BENCH_CONTROLLER=FILE` replaces the controller file of every sequence (to
    // compare settings on the same closed loops).
    let file = std::env::var("MPC_BENCH_CONTROLLER").unwrap_or_else(|_| format!("controllers/{controller}.toml"));
    let (_, spec_c) = load_controller(Path::new(&file)).expect("controller file");
    let sets = vec![format!("sim.duration={duration}"), format!("sim.window=[{},{duration}]", duration / 2.0)];
    let spec = ScenarioSpec::load(Path::new(&format!("scenarios/{scenario}.toml")), &sets).expect("scenario");
    let mut rec = Recorder { inner: spec_c.build("mpc"), ctx: None, seq: Vec::new() };
    stickslip::engine::simulate(&spec, &mut rec, &LoopOptions { time_updates: false, record_nodes: true })
        .expect("closed loop runs");
    Sequence { label: format!("{controller} on {scenario}"), ctx: rec.ctx.unwrap(), seq: rec.seq, controller: spec_c }
}

fn fresh(s: &Sequence) -> Box<dyn Controller> {
    let mut c = s.controller.build("mpc");
    c.reset(&s.ctx).unwrap();
    c
}

/// What an update did.
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    /// No QP (start-up, break-away ramp).
    NoQp,
    /// The QP answered by the exact unconstrained shortcut, Clarabel not called.
    Skipped,
    /// Clarabel solved the QP.
    Clarabel,
}

/// One timed replay of the whole sequence: per-update times, µs, and what each did.
fn replay_times(s: &Sequence) -> Vec<(f64, Kind)> {
    let mut c = Mpc::new("mpc", mpc_spec(s));
    c.reset(&s.ctx).unwrap();
    let mut t = Vec::with_capacity(s.seq.len());
    let mut solves = 0;
    for (tick, y) in &s.seq {
        let t0 = thread_cpu_seconds();
        black_box(c.update(*tick, y));
        let dt = (thread_cpu_seconds() - t0) * 1e6;
        let st = c.stats();
        let kind = match c.last_solve() {
            Some(i) if st.solves > solves && i.iterations == 0 && i.status == SolverStatus::Solved => Kind::Skipped,
            Some(_) if st.solves > solves => Kind::Clarabel,
            _ => Kind::NoQp,
        };
        solves = st.solves;
        t.push((dt, kind));
    }
    t
}

fn mpc_spec(s: &Sequence) -> stickslip::control::mpc::MpcSpec {
    match &s.controller {
        stickslip::control::ControllerSpec::Mpc(m) => m.clone(),
        _ => unreachable!(),
    }
}

fn pct(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let replay_only = std::env::args().any(|a| a == "--replay-only");
    // `MPC_BENCH=string` (or `two-inertia`) runs one group only.
    let only = std::env::var("MPC_BENCH").unwrap_or_default();
    let two_inertia = [
        ("lab-coulomb-speed12", "mpc", 100.0),
        ("field-exp-speed3", "mpc", 150.0),
        ("field-low-speed1", "mpc", 150.0),
        ("lab-wob-actuator", "mpc-wob", 100.0),
    ];
    // the modal model of the string (issue 19: median <= 100 us, p99 <= 300 us)
    let string = [
        ("string-field-exp-speed3", "mpc", 150.0),
        ("string-field-surface-noise", "mpc", 150.0),
        ("well-deviated-4500m-drilling", "mpc", 120.0),
        ("well-a-startup-60rpm", "mpc", 60.0),
    ];
    let mut cases = Vec::new();
    if only != "string" {
        cases.extend(two_inertia);
    }
    if only != "two-inertia" {
        cases.extend(string);
    }
    let seqs: Vec<Sequence> = cases.iter().map(|&(s, c, d)| record(s, c, d)).collect();
    for s in &seqs {
        let mut mpc = Mpc::new("mpc", mpc_spec(s));
        mpc.reset(&s.ctx).unwrap();
        for (tick, y) in &s.seq {
            mpc.update(*tick, y);
        }
        let st = mpc.stats();
        println!(
            "{}: {} solves, Clarabel iterations per solve (0 when skipped) mean {:.2} max {}, {} fallbacks, Clarabel solve time per solve mean {:.1} us (wall)",
            s.label,
            st.solves,
            st.iterations as f64 / st.solves.max(1) as f64,
            st.iterations_max,
            st.fallbacks,
            st.solve_time_total / st.solves.max(1) as f64 * 1e6
        );
        let d = mpc.qp().unwrap().design();
        let timed = replay_times(s);
        let mut t: Vec<f64> = timed.iter().map(|p| p.0).collect();
        let n = t.len();
        let states = mpc.linear_model().map_or(0, |m| m.n());
        let modes = mpc.modes().map_or(String::new(), |m| format!(", {} modes below {} Hz", m.flexible(), m.cutoff_hz));
        println!(
            "{}: {} updates, Ts = {} s, {states} model states{modes}, horizon N = {} samples, {} moves, {} QP rows: update thread CPU time median {:.1} us, p99 {:.1} us, max {:.1} us",
            s.label,
            n,
            s.ctx.sample_time,
            d.horizon(),
            d.blocks.len(),
            mpc.qp().unwrap().rows(),
            pct(&mut t, 0.5),
            pct(&mut t, 0.99),
            pct(&mut t, 1.0)
        );
        for (kind, what) in
            [(Kind::Skipped, "skipped (unconstrained)"), (Kind::Clarabel, "Clarabel"), (Kind::NoQp, "no QP")]
        {
            let mut tk: Vec<f64> = timed.iter().filter(|p| p.1 == kind).map(|p| p.0).collect();
            if !tk.is_empty() {
                println!(
                    "    {what}: {} updates ({:.1} %), median {:.1} us, p99 {:.1} us",
                    tk.len(),
                    100.0 * tk.len() as f64 / n as f64,
                    pct(&mut tk, 0.5),
                    pct(&mut tk, 0.99)
                );
            }
        }
    }
    if replay_only {
        return;
    }
    let mut crit = Criterion::default().configure_from_args();
    let mut g = crit.benchmark_group("mpc update (estimation + QP)");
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
