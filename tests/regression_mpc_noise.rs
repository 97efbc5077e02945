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
use stickslip::sim::LoopOptions;
use stickslip::spec::{controller_from_toml_str, ScenarioSpec};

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

/// Clarabel's reported solve time is the time of *this* solve: never more than the wall
/// time measured around the call. Before the fix it included the setup and every earlier
/// post-process, so it exceeded the wall time from the first solve on and grew.
/// Deterministic: both clocks measure the same interval, load only stretches both.
#[test]
fn reported_solve_time_is_this_solves_time() {
    let mut mpc = Mpc::new("mpc", mpc_spec(&set_line(MPC_TOML, "time_limit", "time_limit = 1.0")));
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
        let info = qp.solve(&x, u0, 5.0, &mut moves);
        let wall = t0.elapsed().as_secs_f64();
        assert_eq!(info.status, SolverStatus::Solved, "solve {k}: {info:?}");
        assert!(info.iterations > 0);
        worst_excess = worst_excess.max(info.solve_time - wall);
    }
    assert!(worst_excess <= 0.0, "Clarabel's solve time exceeds the wall time of the solve by {worst_excess:e} s");
}

/// The closed loop of the bug report: 20 000 samples with surface noise. Before the fix
/// thousands of solves stopped at iteration 0 with MaxTime (with a 2 ms limit the
/// accumulated time passes it within the first few thousand solves). A solve stopped by
/// time before its first iteration means the limit was consumed before the solve
/// started; only a thread descheduled in that short window can still do it (a handful
/// at most on a loaded machine, against thousands before the fix).
#[test]
fn noisy_closed_loop_solves_every_sample() {
    let spec = lab_noise();
    for limit in ["0.01", "0.002"] {
        let mut mpc = Mpc::new("mpc", mpc_spec(&set_line(MPC_TOML, "time_limit", &format!("time_limit = {limit}"))));
        let out = stickslip::engine::simulate(&spec, &mut mpc, &LoopOptions::default()).expect("run completes");
        let st = mpc.stats();
        let d = &out.diagnostics;
        println!(
            "time_limit {limit}: {st:?}; update median {:.1} us p99 {:.1} us max {:.1} us",
            d.update_time_median_us(),
            d.update_time_p99_us(),
            d.update_time_max_us()
        );
        assert_eq!(st.solves, 20_000);
        assert!(st.zero_iteration_failures <= 10, "solves stopped before their first iteration: {st:?}");
        // Fallbacks (a solve stretched past the wall-clock limit) are not asserted: on a
        // loaded 2-core machine a descheduled thread can push hundreds of 10 ms solves
        // over the limit (seen: 246 of 20 000 at load 11), which says nothing about the
        // bug. The bug is the zero-iteration count above (thousands before the fix).
        assert!(out.trace.u.iter().all(|u| u.is_finite()));
    }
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
