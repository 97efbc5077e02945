//! Regression: with surface-sensor noise the MPC's QP returned `MaxTime` after 0
//! iterations on every sample and the controller ran on its fallback.
//!
//! Root cause: Clarabel 0.11 checks `time_limit` against the sum of its root timers, which
//! for a reused solver includes the one-off setup time and a "post-process" timer that is
//! never reset, so it accumulates over every previous solve (Clarabel.rs issue #233). After
//! some 10^4 solves (one per sample: 20 000 in a 200 s run at Ts = 0.01 s; fewer when a
//! loaded machine stretches one post-process) the accumulated time passes the limit and
//! from then on every solve stops at iteration 0. Noise made the solves longer, so the
//! noisy runs failed first. Fix: `qp::reset_accumulating_timers` before each solve.

use std::time::Instant;

use clarabel::solver::SolverStatus;
use stickslip::control::mpc::{Mpc, MpcSpec};
use stickslip::control::{ControlContext, Controller, ControllerSpec};
use stickslip::engine::control_context;
use stickslip::input::{controller_from_toml_str, ScenarioSpec};
use stickslip::sim::LoopOptions;

/// The repository's paper-fig3-u7.4 (laboratory set (10), Coulomb friction; open loop
/// sticks) with a 5 rad/s reference and noisy surface sensors, Ts = 0.01 s.
fn lab_noise() -> ScenarioSpec {
    let sets: Vec<String> = [
        "sim.sample_time=0.01",
        "operation.speed_ref=5.0",
        "sensors.surface_speed_noise_std=0.02",
        "sensors.surface_torque_noise_std=0.02",
        "sensors.seed=3",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper-fig3-u7.4.toml");
    ScenarioSpec::load(&path, &sets).unwrap()
}

const MPC_TOML: &str = include_str!("../controllers/mpc.toml");

fn mpc_spec(text: &str) -> MpcSpec {
    match controller_from_toml_str(text, "mpc.toml").expect("controller parses") {
        ControllerSpec::Mpc(s) => s,
        other => panic!("expected mpc, got {}", other.kind()),
    }
}

fn ctx() -> ControlContext {
    control_context(&lab_noise())
}

/// Time limit of these tests, s: effectively off, so that no result depends on the
/// machine's load (the budget that binds is `max_iter`, counted in iterations).
const NO_TIME_LIMIT: &str = "time_limit = 1e9";

/// Clarabel's reported solve time is the time of *this* solve: never more than the wall
/// time measured around the call. Before the fix it included the setup and every earlier
/// post-process, so it exceeded the wall time from the first solve on and grew.
/// Load-independent: both clocks measure the same interval (load only stretches both),
/// and with the time limit off no solve can be cut short by a descheduled thread.
#[test]
fn reported_solve_time_is_this_solves_time() {
    // Clarabel on every sample: its exact skip of unconstrained samples (solver.skip_unconstrained) off
    let text = set_line(MPC_TOML, "time_limit", &format!("{NO_TIME_LIMIT}\nskip_unconstrained = false"));
    let mut mpc = Mpc::new("mpc", mpc_spec(&text));
    mpc.reset(&ctx()).unwrap();
    let x0 = mpc.model().unwrap().equilibrium(5.0, (0.0, 0.0));
    let u0 = mpc.model().unwrap().holding_input(5.0, (0.0, 0.0));
    let qp = mpc.qp_mut().unwrap();
    let mut moves = vec![0.0; qp.moves()];
    let mut worst_excess = f64::NEG_INFINITY;
    for k in 0..3000 {
        // a realistic spread of states: the equilibrium with an oscillating bit
        let mut x = x0;
        let s = (k as f64 * 0.37).sin();
        x[0] += 0.5 * s;
        x[2] -= 3.0 * s;
        let t0 = Instant::now();
        let info = qp.solve(x.as_slice(), u0, 5.0, &mut moves);
        let wall = t0.elapsed().as_secs_f64();
        assert_eq!(info.status, SolverStatus::Solved, "solve {k}: {info:?}");
        assert!(info.iterations > 0);
        worst_excess = worst_excess.max(info.solve_time - wall);
    }
    assert!(worst_excess <= 0.0, "Clarabel's solve time exceeds the wall time of the solve by {worst_excess:e} s");
}

/// The closed loop of the bug report: 20 000 samples with surface noise, time limit off.
/// Before the fix every solve after the accumulated timers passed the limit stopped at
/// iteration 0 with `MaxTime`; here no solve may stop by time, every failure is an
/// iteration cap (counted, deterministic) and is accounted for by exactly one fallback,
/// and two runs give the same command sequence bit for bit.
#[test]
fn noisy_closed_loop_solves_every_sample() {
    let spec = lab_noise();
    let text = set_line(MPC_TOML, "time_limit", NO_TIME_LIMIT);
    let run = |text: &str| {
        let mut mpc = Mpc::new("mpc", mpc_spec(text));
        let out = stickslip::engine::simulate(&spec, &mut mpc, &LoopOptions::default()).expect("run completes");
        (mpc.stats(), out)
    };
    let (st, out) = run(&text);
    println!("time limit off: {st:?}");
    assert_eq!(st.solves, 20_000);
    assert_eq!(st.zero_iteration_failures, 0, "solves stopped before their first iteration: {st:?}");
    assert_eq!(st.failures_by_status[SolverStatus::MaxTime as usize], 0, "a solve stopped by time: {st:?}");
    let failures: u64 = st.failures_by_status.iter().sum();
    assert_eq!(failures, st.fallbacks, "one fallback per failed solve: {st:?}");
    assert_eq!(out.diagnostics.fallbacks, st.fallbacks);
    assert!(st.iterations_max <= 50);
    assert!(out.trace.u.iter().all(|u| u.is_finite()));
    let (st2, out2) = run(&text);
    assert_eq!(st.iterations, st2.iterations, "iteration counts differ between two identical runs");
    assert!(out.trace.u.iter().zip(&out2.trace.u).all(|(a, b)| a.to_bits() == b.to_bits()), "commands differ");

    // An iteration cap that binds on part of the samples (the uncapped run needs 8.3
    // iterations per solve on average, 11 at most): the failures are iteration-cap
    // outcomes only (`MaxIterations`, or `AlmostSolved` when the cap is reached with the
    // reduced tolerances met), none stops by time, no solve exceeds the cap, and each is
    // one fallback (plan or safe ramp).
    let capped = set_line(&text, "max_iter", "max_iter = 8");
    let (st, out) = run(&capped);
    println!("max_iter 8: {st:?}");
    assert_eq!(st.solves, 20_000);
    assert!(st.iterations_max <= 8);
    let failures: u64 = st.failures_by_status.iter().sum();
    assert!(failures > 0 && failures < st.solves, "an 8-iteration cap binds on some samples: {st:?}");
    let cap_outcomes = st.failures_by_status[SolverStatus::MaxIterations as usize]
        + st.failures_by_status[SolverStatus::AlmostSolved as usize];
    assert_eq!(cap_outcomes, failures, "{st:?}");
    assert_eq!(st.fallbacks, failures);
    assert_eq!(st.plan_fallbacks + st.safe_fallbacks, st.fallbacks);
    assert!(out.trace.u.iter().all(|u| u.is_finite()));
}

/// Replaces the line starting with `key` (a TOML key) by `line`.
fn set_line(text: &str, key: &str, line: &str) -> String {
    let mut hit = false;
    let out: Vec<&str> = text
        .lines()
        .map(|l| {
            if l.trim_start().starts_with(key) {
                hit = true;
                line
            } else {
                l
            }
        })
        .collect();
    assert!(hit, "no `{key}` line to replace");
    out.join("\n")
}
