//! MPC (issues 4 and 9): prediction model, Kalman filter, QP vs. finite-horizon LQ,
//! constraints, solver-failure fallback and break-away, offset-free tracking on
//! exponential friction, prediction against the nonlinear plant, and the scenarios.

mod common;

use common::lab_context;
use nalgebra::{Cholesky, DMatrix, DVector};
use stickslip::control::mpc::estimator::{dare_residual, Estimator, NoiseModel};
use stickslip::control::mpc::model::{FrictionTangent, PredictionModel, State, DB, NX, PHI, WB, WR};
use stickslip::control::mpc::{Mpc, MpcSpec};
use stickslip::control::{ControlContext, Controller, ControllerSpec};
use stickslip::input::{controller_from_toml_str, ScenarioSpec};
use stickslip::plant::PlantParams;
use stickslip::sim::noise::Gaussian;
use stickslip::sim::{LoopOptions, RunOutput};

const MPC_TOML: &str = include_str!("../controllers/mpc.toml");

/// The repository's paper-fig3-u7.4 (laboratory set (10), Coulomb friction; open loop
/// at 7.4 N·m sticks) at sample time `ts` with a speed reference, plus `extra` overrides.
fn lab_scenario_with(ts: f64, speed_ref: f64, extra: &[String]) -> ScenarioSpec {
    let mut sets = vec![format!("sim.sample_time={ts:?}"), format!("operation.speed_ref={speed_ref:?}")];
    sets.extend_from_slice(extra);
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper-fig3-u7.4.toml");
    ScenarioSpec::load(&path, &sets).expect("scenario parses")
}

fn lab_scenario(ts: f64, speed_ref: f64) -> ScenarioSpec {
    lab_scenario_with(ts, speed_ref, &[])
}

fn mpc_spec(text: &str) -> MpcSpec {
    match controller_from_toml_str(text, "mpc.toml").expect("controller parses") {
        ControllerSpec::Mpc(s) => s,
        other => panic!("expected mpc, got {}", other.kind()),
    }
}

fn lab_ctx(ts: f64, speed_ref: f64) -> ControlContext {
    lab_context(PlantParams::laboratory(), ts, speed_ref)
}

fn run_lab(ts: f64, text: &str) -> (Mpc, RunOutput, stickslip::metrics::Metrics) {
    let spec = lab_scenario(ts, 5.0);
    let mut mpc = Mpc::new("mpc", mpc_spec(text));
    let out = stickslip::engine::simulate(&spec, &mut mpc, &LoopOptions::default()).expect("run completes");
    let m = stickslip::metrics::compute(&out.trace, spec.sim.window, &stickslip::engine::metrics_context(&spec))
        .expect("metrics");
    (mpc, out, m)
}

#[test]
fn zoh_matches_integration_of_the_continuous_model() {
    let ctx = lab_ctx(0.01, 5.0);
    for ts in [0.01, 0.1, 0.7] {
        let model = PredictionModel::from_context(&ControlContext { sample_time: ts, ..ctx.clone() }, 5.0);
        let x0 = State::from_column_slice(&[4.0, 70.0, 6.5, 0.1, 0.3]);
        let u = 6.3;
        // RK4 with 20 000 substeps on x' = A x + B u + e.
        let n = 20_000;
        let h = ts / n as f64;
        let mut x = x0;
        for _ in 0..n {
            let k1 = model.rhs(&x, u);
            let k2 = model.rhs(&(x + k1 * (h / 2.0)), u);
            let k3 = model.rhs(&(x + k2 * (h / 2.0)), u);
            let k4 = model.rhs(&(x + k3 * h), u);
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        let xd = model.step(&x0, u);
        let err = (xd - x).amax() / x.amax();
        assert!(err < 1e-11, "ts = {ts}: ZOH vs RK4 relative error {err:e}");
    }
    // The equilibrium is a fixed point of the discrete model (affine terms included).
    let model = PredictionModel::from_context(&ctx, 5.0);
    let xe = model.equilibrium(5.0, (0.1, 0.4));
    let ue = model.holding_input(5.0, (0.1, 0.4));
    assert!((model.step(&xe, ue) - xe).amax() < 1e-10);
}

/// Finite-horizon LQ by backward Riccati recursion on xi = (x, u_prev, 1), input du,
/// with the QP's weights, compared with the QP's first move.
#[test]
fn first_move_equals_finite_horizon_lq_when_constraints_are_inactive() {
    let ctx = lab_ctx(0.01, 5.0);
    let text = String::from(
        "kind = \"mpc\"\nhorizon = 40\nmoves = 40\nq_bit = 1.0\nq_surface = 0.3\nr_move = 0.05\nbit_speed_min = 0.0\n\
         u_min = -1000.0\nu_max = 1000.0\ndu_max = 1e6\n[solver]\ntol_gap_abs = 1e-10\ntol_gap_rel = 1e-10\ntol_feas = 1e-10\nmax_iter = 100\ntime_limit = 10.0\n"
    );
    let mut mpc = Mpc::new("mpc", mpc_spec(&text));
    mpc.reset(&ctx).unwrap();
    let model = mpc.model().unwrap().clone();
    let design = mpc.qp().unwrap().design().clone();
    assert_eq!(design.blocks, vec![1; 40]);
    let n = design.horizon();
    let r = 5.0;
    let ws2 = design.speed_scale.powi(2);
    let us2 = design.input_scale.powi(2);
    // Augmented LQ system xi = (x (5), u_prev, 1).
    let nx = NX + 2;
    let (iu, i1) = (NX, NX + 1);
    let mut a = DMatrix::<f64>::zeros(nx, nx);
    a.view_mut((0, 0), (NX, NX)).copy_from(&model.a);
    for i in 0..NX {
        a[(i, iu)] = model.b[i];
        a[(i, i1)] = model.e[i];
    }
    a[(iu, iu)] = 1.0;
    a[(i1, i1)] = 1.0;
    let mut b = DMatrix::<f64>::zeros(nx, 1);
    for i in 0..NX {
        b[(i, 0)] = model.b[i];
    }
    b[(iu, 0)] = 1.0;
    let mut cr = DMatrix::<f64>::zeros(1, nx);
    cr[(0, WR)] = 1.0;
    cr[(0, i1)] = -r;
    let mut cb = DMatrix::<f64>::zeros(1, nx);
    cb[(0, WB)] = 1.0;
    cb[(0, i1)] = -r;
    let q = (cr.transpose() * &cr) * (design.q_surface / (n as f64 * ws2))
        + (cb.transpose() * &cb) * (design.q_bit / (n as f64 * ws2));
    let rr = DMatrix::from_element(1, 1, design.r_move / us2);
    // Terminal cost (x_N - x_s)' P_f (x_N - x_s) on (w_r, phi, w_b), x_s the slip
    // equilibrium at r under d_b. P_f is checked against its own Riccati equation
    // (control DARE of the 3-state slip model, R = r_move/(N u_s^2)) and written here as
    // a quadratic form in xi.
    let pf = DMatrix::from_fn(3, 3, |i, j| mpc.qp().unwrap().terminal[(i, j)]);
    assert!(pf.norm() > 0.0, "terminal cost is on by default");
    let a3 = DMatrix::from_fn(3, 3, |i, j| model.a[(i, j)]);
    let b3 = DMatrix::from_fn(3, 1, |i, _| model.b[i]);
    let mut q3 = DMatrix::<f64>::zeros(3, 3);
    q3[(WR, WR)] = design.q_surface / (n as f64 * ws2);
    q3[(WB, WB)] = design.q_bit / (n as f64 * ws2);
    let r3 = design.r_move / (n as f64 * us2);
    let s3 = (b3.transpose() * &pf * &b3)[0] + r3;
    let pf_rhs = a3.transpose() * &pf * &a3 - a3.transpose() * &pf * &b3 * (b3.transpose() * &pf * &a3) / s3 + &q3;
    assert!(
        (&pf_rhs - &pf).norm() <= 1e-7 * pf.norm(),
        "control DARE residual {:e}",
        (&pf_rhs - &pf).norm() / pf.norm()
    );
    let pm = &model.params;
    let mut e = DMatrix::<f64>::zeros(3, nx);
    e[(WR, WR)] = 1.0;
    e[(WR, i1)] = -r;
    e[(WB, WB)] = 1.0;
    e[(WB, i1)] = -r;
    e[(PHI, PHI)] = 1.0;
    e[(PHI, DB)] = -1.0 / pm.k;
    e[(PHI, i1)] = -((pm.c_b + model.bit.slope) * r + model.bit.offset(model.omega0)) / pm.k;
    let mut p = &q + e.transpose() * &pf * &e;
    for _ in 1..n {
        let s = &rr + b.transpose() * &p * &b;
        let k = s.try_inverse().unwrap() * b.transpose() * &p * &a;
        p = &q + a.transpose() * &p * (&a - &b * k);
    }
    let k0 = (&rr + b.transpose() * &p * &b).try_inverse().unwrap() * b.transpose() * &p * &a;
    let cases = [
        (State::from_column_slice(&[5.2, 70.0, 4.4, 0.05, 0.1]), 6.0),
        (State::from_column_slice(&[4.6, 71.5, 5.9, -0.1, -0.2]), 6.4),
        (State::from_column_slice(&[5.0, 70.55, 5.0, 0.0, 0.0]), 6.1),
    ];
    let mut qp_moves = vec![0.0; mpc.qp().unwrap().moves()];
    let mut max_move = 0.0_f64;
    for (x0, u_prev) in cases {
        let xi = DVector::from_column_slice(&[x0[0], x0[1], x0[2], x0[3], x0[4], u_prev, 1.0]);
        let du_lq = -(&k0 * &xi)[0];
        let info = mpc.qp_mut().unwrap().solve(x0.as_slice(), u_prev, r, &mut qp_moves);
        assert_eq!(info.status, clarabel::solver::SolverStatus::Solved);
        assert!(info.slack < 1e-8, "soft constraint inactive: slack {}", info.slack);
        let err = (qp_moves[0] - du_lq).abs();
        println!("LQ {du_lq:.9} QP {:.9} error {err:.2e}", qp_moves[0]);
        assert!(err < 1e-6, "first move: QP {} vs LQ {du_lq} (error {err:e})", qp_moves[0]);
        max_move = max_move.max(du_lq.abs());
    }
    assert!(max_move > 1e-2, "the cases must move the input ({max_move})");
}
/// Update-time measurement (estimation + QP), release build: `cargo test --release
/// --test mpc -- --ignored --nocapture`. Not a pass/fail test (timing depends on load).
#[test]
#[ignore]
fn update_time_lab() {
    let text = std::env::var("MPC_TOML").map(|p| std::fs::read_to_string(p).unwrap()).unwrap_or(MPC_TOML.to_string());
    for ts in [0.01, 0.1] {
        let (mpc, out, m) = run_lab(ts, &text);
        let d = &out.diagnostics;
        println!(
            "Ts = {ts}: horizon {} blocks {:?}; median {:.1} us, p99 {:.1} us, max {:.1} us; ssi {:.2e} sticks {}; {:?}",
            mpc.qp().unwrap().design().horizon(),
            mpc.qp().unwrap().design().blocks,
            d.update_time_median_us(),
            d.update_time_p99_us(),
            d.update_time_max_us(),
            m.ssi,
            m.bit_sticks,
            mpc.stats()
        );
    }
}

/// Kalman filter on the linear model with the noise it was designed for: the estimation
/// error is unbiased and its covariance matches the DARE's a-posteriori covariance.
fn kalman_statistics(delay: Option<usize>, seed: u64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let ctx = lab_ctx(0.01, 5.0);
    let model = PredictionModel::from_context(&ctx, 5.0);
    let noise = NoiseModel {
        speed: 0.05,
        torque: 0.08,
        bit_speed: 0.1,
        process_torque: 0.05,
        disturbance_rate: 0.5,
        rotary_disturbance_rate: 0.1,
        bias_rate: 0.01,
    };
    let mut est = Estimator::new(&model, &noise, delay).expect("detectable, DARE solvable");
    assert!(dare_residual(&est.a, &est.c, &est.q, &est.r, &est.p_pred) < 1e-9, "DARE residual");
    let n = est.a.nrows();
    let ny = est.outputs();
    let chol = Cholesky::new(&est.q + DMatrix::identity(n, n) * 1e-18).expect("Q PSD").l();
    let mut g = Gaussian::new(seed);
    let mut x = DVector::zeros(n);
    let xe = model.equilibrium(5.0, (0.0, 0.0));
    for i in 0..NX {
        x[i] = xe[i];
    }
    for i in NX..NX + delay.unwrap_or(0) {
        x[i] = xe[WB];
    }
    let u = model.holding_input(5.0, (0.0, 0.0));
    // Wrong initial estimate: d_r, d_b off by 1 N·m, twist off by 5 rad.
    let mut x_hat = x.clone();
    x_hat[3] += 1.0;
    x_hat[4] += 1.0;
    x_hat[1] -= 5.0;
    est.set_state(&x_hat);
    let r_std = [noise.speed, noise.torque, noise.bit_speed];
    let steps = 120_000;
    let burn = 20_000;
    let mut sum = [0.0; NX];
    let mut sum2 = [0.0; NX];
    for k in 0..steps {
        let w = &chol * DVector::from_fn(n, |_, _| g.sample(1.0));
        x = &est.a * &x + &est.b * u + &est.e + w;
        let y: Vec<f64> = (0..ny).map(|i| (est.c.row(i) * &x)[0] + g.sample(r_std[i])).collect();
        est.update(u, &y);
        if k >= burn {
            let e = est.augmented_state() - &x;
            for i in 0..NX {
                sum[i] += e[i];
                sum2[i] += e[i] * e[i];
            }
        }
    }
    let m = (steps - burn) as f64;
    let mean: Vec<f64> = sum.iter().map(|s| s / m).collect();
    let var: Vec<f64> = (0..NX).map(|i| sum2[i] / m - mean[i] * mean[i]).collect();
    let theory: Vec<f64> = (0..NX).map(|i| est.p_filt[(i, i)]).collect();
    (mean, var, theory)
}

#[test]
fn kalman_filter_converges_with_the_designed_error_statistics() {
    for (delay, seed) in [(None, 7_u64), (Some(0), 11), (Some(20), 13)] {
        let (mean, var, theory) = kalman_statistics(delay, seed);
        for i in 0..NX {
            let ratio = var[i] / theory[i];
            assert!(
                (0.8..1.25).contains(&ratio),
                "delay {delay:?}, state {i}: var {} vs P {} (ratio {ratio})",
                var[i],
                theory[i]
            );
            // mean error small against the std (errors are correlated: generous bound)
            assert!(
                mean[i].abs() < 0.2 * theory[i].sqrt(),
                "delay {delay:?}, state {i}: bias {} vs std {}",
                mean[i],
                theory[i].sqrt()
            );
        }
    }
    // The downhole channel helps: smaller bit-speed error variance than surface only,
    // and less help when it is older.
    let (_, _, p_surface) = kalman_statistics(None, 1);
    let (_, _, p_now) = kalman_statistics(Some(0), 1);
    let (_, _, p_late) = kalman_statistics(Some(20), 1);
    assert!(p_now[WB] < p_late[WB] && p_late[WB] <= p_surface[WB] * (1.0 + 1e-9), "{p_now:?} {p_late:?} {p_surface:?}");
}

#[test]
fn closed_loop_respects_hard_constraints_and_reports_slack() {
    let text = MPC_TOML.replace("use_bit_speed = false", "use_bit_speed = false\nu_max = 11.0\ndu_max = 4.0");
    let (mpc, out, _m) = run_lab(0.01, &text);
    let (lo, hi, du) = mpc.bounds();
    assert_eq!((lo, hi), (0.0, 11.0));
    assert!((du - 0.04).abs() < 1e-12);
    let tr = &out.trace;
    let mut prev = 0.0;
    let mut n = 0;
    for i in 0..tr.len() {
        if tr.is_event[i] || i + 1 == tr.len() {
            continue;
        }
        let u = tr.u[i];
        assert!(u.is_finite() && u >= lo - 1e-12 && u <= hi + 1e-12, "u = {u} at t = {}", tr.t[i]);
        assert!((u - prev).abs() <= du + 1e-12, "du = {} at t = {}", u - prev, tr.t[i]);
        prev = u;
        n += 1;
    }
    assert_eq!(n as u64, out.diagnostics.updates);
    let st = mpc.stats();
    assert!(st.max_slack.is_finite() && st.max_slack >= 0.0);
    println!("constrained run: stats {st:?}, fallbacks {}", out.diagnostics.fallbacks);
    assert_eq!(out.diagnostics.fallbacks, st.fallbacks);
}

#[test]
fn forced_solver_failure_uses_the_fallback_and_counts_it() {
    // the Clarabel skip would answer the unconstrained samples without a solve
    let no_skip = set_line(MPC_TOML, "max_iter", "max_iter = 50\nskip_unconstrained = false");
    let text = set_line(&no_skip, "time_limit", "time_limit = 1e-12");
    let spec = lab_scenario(0.1, 5.0);
    let mut mpc = Mpc::new("mpc", mpc_spec(&text));
    let out = stickslip::engine::simulate(&spec, &mut mpc, &LoopOptions::default()).expect("run completes without NaN");
    let st = mpc.stats();
    assert_eq!(st.solves, out.diagnostics.updates);
    assert_eq!(st.fallbacks, st.solves, "every solve times out: {st:?}");
    assert_eq!(out.diagnostics.fallbacks, st.fallbacks);
    assert_eq!(st.safe_fallbacks, st.fallbacks, "no plan was ever solved");
    assert!(out.trace.u.iter().all(|u| u.is_finite()));
    // The safe fallback holds the reference speed on the model: the bit ends up turning.
    let m =
        stickslip::metrics::compute(&out.trace, spec.sim.window, &stickslip::engine::metrics_context(&spec)).unwrap();
    assert!(m.surface_speed_mean > 0.0);

    // A solve that fails once in a while: the previous plan's next move is used.
    // (time limit 1 s here so that a loaded machine cannot fail the first solve)
    let mut mpc = Mpc::new("mpc", mpc_spec(&set_line(&no_skip, "time_limit", "time_limit = 1.0")));
    let ctx = lab_ctx(0.1, 5.0);
    mpc.reset(&ctx).unwrap();
    let y = stickslip::control::Measurement {
        surface_speed: 5.0,
        surface_angle: 0.0,
        surface_torque: 5.15,
        motor_torque: 6.0,
        wob: 100.0,
        bit_speed: None,
    };
    let tick = |k: u64| stickslip::control::Tick { k, t: k as f64 * 0.1, speed_ref: Some(5.0) };
    let c0 = mpc.update(tick(0), &y);
    assert_eq!(mpc.diagnostics().fallbacks, 0);
    assert!(mpc.plan().len() > 2);
    let expected = mpc.plan()[1];
    // Break the solver from now on: the next move of the previous plan is applied.
    mpc.qp_mut().unwrap().set_time_limit(1e-12);
    let y1 = stickslip::control::Measurement { motor_torque: c0.u, ..y };
    let c1 = mpc.update(tick(1), &y1);
    assert_eq!(mpc.diagnostics().fallbacks, 1);
    assert_eq!(mpc.stats().plan_fallbacks, 1);
    assert!((c1.u - expected).abs() < 1e-12, "plan move {expected}, applied {}", c1.u);
    // A non-finite reading never produces a non-finite command.
    let bad = stickslip::control::Measurement { motor_torque: f64::NAN, surface_torque: f64::NAN, ..y };
    let c2 = mpc.update(tick(2), &bad);
    assert!(c0.u.is_finite() && c2.u.is_finite());
    assert_eq!(mpc.diagnostics().fallbacks, 2);
}

#[test]
fn mpc_suppresses_lab_stick_slip_with_surface_sensing_only() {
    // Open loop at 7.4 sticks periodically (the paper's Fig. 3 (2)); with a speed
    // reference of 5 rad/s the MPC (surface speed + surface torque only) reaches steady
    // slip. Checked at the scenario's Ts = 0.01 s and at a coarse Ts = 0.1 s.
    for ts in [0.01, 0.1] {
        let (mpc, out, m) = run_lab(ts, MPC_TOML);
        println!(
            "Ts = {ts}: sticks {} ssi {:.3e} w_b in [{:.4}, {:.4}] energy/rad {:?} fallbacks {} stats {:?} update median {:.1} us p99 {:.1} us",
            m.bit_sticks,
            m.ssi,
            m.bit_speed_min,
            m.bit_speed_max,
            m.energy_per_rad,
            out.diagnostics.fallbacks,
            mpc.stats(),
            out.diagnostics.update_time_median_us(),
            out.diagnostics.update_time_p99_us()
        );
        assert!(!m.bit_sticks, "Ts = {ts}: bit sticks in the window");
        assert!(m.ssi <= 0.1, "Ts = {ts}: ssi = {}", m.ssi);
        assert!((m.bit_speed_mean - 5.0).abs() < 0.05, "offset-free: mean bit speed {}", m.bit_speed_mean);
    }
}

/// The lab scenario at Ts = 0.1 s with a downhole sensor (`delay`, `noise_std`) and
/// surface noise `surface_noise` (speed rad/s and torque N·m).
fn run_downhole(file: &str, delay: f64, bit_noise: f64, surface_noise: f64) -> (Mpc, stickslip::metrics::Metrics) {
    let sets = [
        format!("sensors.bit_speed={{ delay = {delay:?}, noise_std = {bit_noise:?} }}"),
        format!("sensors.surface_speed_noise_std={surface_noise:?}"),
        format!("sensors.surface_torque_noise_std={surface_noise:?}"),
        "sensors.seed=3".to_string(),
    ];
    let spec = lab_scenario_with(0.1, 5.0, &sets);
    let mut mpc = Mpc::new("mpc", mpc_spec(file));
    let out = stickslip::engine::simulate(&spec, &mut mpc, &LoopOptions::default()).expect("run completes");
    let m =
        stickslip::metrics::compute(&out.trace, spec.sim.window, &stickslip::engine::metrics_context(&spec)).unwrap();
    (mpc, m)
}

#[test]
fn mpc_downhole_with_a_delayed_bit_speed() {
    // The delay (0.5 s = 5 samples at Ts = 0.1) comes from the scenario's sensor through
    // the controller context: the controller file is scenario-independent.
    let file = include_str!("../controllers/mpc-downhole.toml");
    assert!(
        !file.lines().any(|l| l.trim_start().starts_with("bit_speed_delay")),
        "no scenario-specific delay in the file"
    );
    assert!(ControllerSpec::Mpc(mpc_spec(file)).requires().bit_speed);
    // An explicit override still wins over the context.
    let (mpc, _) = run_downhole(
        &file.replace("use_bit_speed = true", "use_bit_speed = true\nbit_speed_delay = 0.3"),
        0.5,
        0.0,
        0.0,
    );
    assert_eq!(mpc.estimator().unwrap().delay, Some(3));
    for (bit_noise, surface_noise) in [(0.0, 0.0), (0.05, 0.0), (0.05, 0.02)] {
        let (mpc, m) = run_downhole(file, 0.5, bit_noise, surface_noise);
        assert_eq!(mpc.estimator().unwrap().delay, Some(5));
        // 5 model states, 5 delay registers, the bit-speed bias
        assert_eq!(mpc.estimator().unwrap().a.nrows(), 11);
        println!(
            "downhole noise ({bit_noise}, {surface_noise}): sticks {} ssi {:.3e} stats {:?}",
            m.bit_sticks,
            m.ssi,
            mpc.stats()
        );
        // Achieved without surface noise only (see the report: with surface noise
        // 0.02 both files lose the bit; an open problem).
        if surface_noise == 0.0 {
            assert!(!m.bit_sticks && m.ssi <= 0.1, "downhole, noise {bit_noise}: ssi {}", m.ssi);
        }
        let (mpc, m) = run_downhole(MPC_TOML, 0.5, bit_noise, surface_noise);
        println!(
            "surface-only noise ({bit_noise}, {surface_noise}): sticks {} ssi {:.3e} stats {:?}",
            m.bit_sticks,
            m.ssi,
            mpc.stats()
        );
        if surface_noise == 0.0 {
            assert!(!m.bit_sticks && m.ssi <= 0.1, "surface only, noise {bit_noise}: ssi {}", m.ssi);
        }
    }
}

#[test]
fn controller_files_parse_and_validate() {
    for (name, text) in
        [("mpc.toml", MPC_TOML), ("mpc-downhole.toml", include_str!("../controllers/mpc-downhole.toml"))]
    {
        let spec = controller_from_toml_str(text, name).expect("parses");
        assert_eq!(spec.kind(), "mpc");
        spec.validate().expect("valid");
        assert!(spec.requires().speed_ref);
    }
    assert!(ControllerSpec::KINDS.contains(&"mpc"));
    assert!(
        controller_from_toml_str("kind = \"mpc\"\nhorizon_perods = 1.0\n", "typo.toml").is_err(),
        "unknown keys rejected"
    );
    let bad = controller_from_toml_str("kind = \"mpc\"\nbit_speed_min = 1.5\n", "bad.toml");
    assert!(bad.is_err() || bad.unwrap().validate().is_err());
}

/// `controllers/mpc-wob.toml` (issue 4 item 6): the MPC moves torque and WOB. On the WOB
/// scenarios it suppresses stick-slip where the torque-only MPC does not, the WOB stays
/// in the band and within the hoist's rate, and the torque within its bounds.
#[test]
fn mpc_wob_suppresses_stick_slip_within_the_wob_band() {
    let wob_file = include_str!("../controllers/mpc-wob.toml");
    let spec_w = mpc_spec(wob_file);
    assert!(ControllerSpec::Mpc(spec_w.clone()).requires().wob_actuator);
    for name in ["lab-wob-actuator", "field-wob-actuator"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
        let spec = ScenarioSpec::load(&path, &[]).unwrap();
        let act = spec.wob_actuator.unwrap();
        let run = |s: MpcSpec| {
            let mut mpc = Mpc::new("mpc", s);
            let out = stickslip::engine::simulate(&spec, &mut mpc, &LoopOptions::default()).expect("run completes");
            let m =
                stickslip::metrics::compute(&out.trace, spec.sim.window, &stickslip::engine::metrics_context(&spec))
                    .unwrap();
            (mpc, out, m)
        };
        let (mpc, out, m) = run(spec_w.clone());
        let design = mpc.qp().unwrap().design().clone();
        let w = design.wob.expect("WOB input in the QP");
        assert_eq!((w.min, w.max), (act.min, act.max));
        assert!((w.step - act.rate_limit * spec.sim.sample_time).abs() < 1e-9);
        assert!(mpc.model().unwrap().wob_gain > 0.0);
        let (lo, hi, _) = mpc.bounds();
        let tr = &out.trace;
        let lowest = tr.wob.iter().copied().fold(f64::INFINITY, f64::min);
        println!(
            "{name} mpc-wob: sticks {} ssi {:.3e} mean {:.4} lowest WOB {lowest:.1} fallbacks {} median {:.1} us p99 {:.1} us",
            m.bit_sticks,
            m.ssi,
            m.bit_speed_mean,
            out.diagnostics.fallbacks,
            out.diagnostics.update_time_median_us(),
            out.diagnostics.update_time_p99_us()
        );
        assert!(!m.bit_sticks && m.ssi <= 0.1, "{name}: ssi {}", m.ssi);
        // issue 9: offset-free with two inputs too (the QP's gap tolerance 1e-6 of
        // mpc-wob.toml; at 1e-5 the lab case settled at +2.8e-3)
        let r = spec.operation.speed_ref.unwrap();
        let err = (m.bit_speed_mean - r) / r;
        assert!(err.abs() <= 1e-3, "{name}: mean bit speed {} vs set-point {r} (error {err:.2e})", m.bit_speed_mean);
        assert!(tr.wob.iter().all(|&x| x >= act.min - 1e-9 && x <= act.max + 1e-9));
        let mut prev_w = spec.operation.wob;
        for i in 0..tr.len() {
            if tr.is_event[i] || i + 1 == tr.len() {
                continue;
            }
            assert!(tr.u[i] >= lo - 1e-9 && tr.u[i] <= hi + 1e-9);
            assert!((tr.wob[i] - prev_w).abs() <= act.rate_limit * spec.sim.sample_time * (1.0 + 1e-9) + 1e-9);
            prev_w = tr.wob[i];
        }
        assert!(out.diagnostics.fallbacks * 100 <= mpc.stats().solves, "{:?}", mpc.stats());
        // torque only on the same scenario: with the friction-aware model (issue 9) the
        // torque-only file also holds the unstable slip equilibrium of the field case
        // (1 rad/s), and the lab case
        let (_, _, m0) = run(mpc_spec(MPC_TOML));
        println!("{name} mpc: sticks {} ssi {:.3}", m0.bit_sticks, m0.ssi);
        assert!(!m0.bit_sticks && m0.ssi <= 0.1, "{name}: torque-only ssi {}", m0.ssi);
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

/// Runs `controllers/mpc.toml` (or `text`) on the shipped scenario `name` with overrides.
fn run_scenario(
    name: &str,
    text: &str,
    sets: &[String],
) -> (Mpc, RunOutput, stickslip::metrics::Metrics, ScenarioSpec) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
    let spec = ScenarioSpec::load(&path, sets).expect("scenario parses");
    let mut mpc = Mpc::new("mpc", mpc_spec(text));
    let out = stickslip::engine::simulate(&spec, &mut mpc, &LoopOptions::default()).expect("run completes");
    let m = stickslip::metrics::compute(&out.trace, spec.sim.window, &stickslip::engine::metrics_context(&spec))
        .expect("metrics");
    (mpc, out, m, spec)
}

/// Issue 9 item 1: offset-free on a plant with exponential slip laws (9) at both ends
/// (field set of Remark 2; the rotary law alone leaves 16.8 N·m at 3 rad/s that a single
/// bit-side disturbance cannot explain). With the two integrating disturbances the mean
/// bit speed is within 1e-3 of the set-point, at 3 rad/s (stable slip equilibrium) and at
/// 1 rad/s (unstable slip equilibrium, bit friction slope -593 N·m·s/rad against c_b = 20),
/// surface sensing only.
#[test]
fn offset_free_on_exponential_rotary_and_bit_friction() {
    for (name, r) in [("field-exp-speed3", 3.0), ("field-low-speed1", 1.0)] {
        let (mpc, out, m, spec) = run_scenario(name, MPC_TOML, &[]);
        let err = (m.bit_speed_mean - r) / r;
        println!(
            "{name}: sticks {} ssi {:.3e} mean {:.7} (error {err:.2e}) E/rad {:?} fallbacks {} stats {:?}",
            m.bit_sticks,
            m.ssi,
            m.bit_speed_mean,
            m.energy_per_rad,
            out.diagnostics.fallbacks,
            mpc.stats()
        );
        assert!(matches!(spec.rotary.law, stickslip::plant::SlipLaw::Exponential { .. }));
        assert!(matches!(spec.bit.law, stickslip::plant::SlipLaw::Exponential { .. }));
        assert!(!m.bit_sticks && m.ssi <= 0.1, "{name}: sticks {} ssi {}", m.bit_sticks, m.ssi);
        assert!(err.abs() <= 1e-3, "{name}: tracking error {err:e}");
        // The estimated disturbances explain the model's error at the set-point: the sum
        // equals what the tangent model misses of the true friction at r (zero here, the
        // nominal laws are the true ones, so both are small against the torque scale).
        let x = mpc.estimator().unwrap().state();
        assert!((x[3] + x[4]).abs() < 1e-2 * 4720.0, "d_r + d_b = {}", x[3] + x[4]);
    }
}

/// Issue 9 item 2: the linearised model (tangents of the nominal exponential laws at the
/// set-point, ZOH) against an independent RK4 integration of the nonlinear slip dynamics
/// (11) over one horizon, from a slip state off the equilibrium (w_r + 0.15, w_b - 0.3
/// rad/s, twist + 0.2 rad) under a varying input. Stated bound: the error e = x_nl - x_lin
/// obeys e' = A e + rho with rho the linearisation remainder, |rho_i| <= (1/2) max|f_i''|
/// delta_i^2 / J_i (delta_i the largest speed deviation from Omega_0 on the trajectory),
/// so |e(t)| <= int_0^t ||exp(A s)|| ds · |rho|_max. The Coulomb-tangent model (slopes 0,
/// what the MPC used before) is shown to be far worse on the same trajectory.
#[test]
fn linearised_prediction_matches_the_nonlinear_plant_over_one_horizon() {
    let p = PlantParams::field_remark2();
    let rot = stickslip::plant::Friction::exponential(400.0, 150.0, 0.9);
    let bitlaw = stickslip::plant::BitFriction {
        mu_s: 0.8,
        mu_c: 0.5,
        r_b: 0.108,
        law: stickslip::plant::SlipLaw::Exponential { gamma: 0.9 },
        d_v: stickslip::plant::friction::DEFAULT_D_V,
    };
    let wob = 50_000.0;
    let bit = bitlaw.at_wob(wob);
    let (r, ts) = (3.0, 0.05);
    let ctx = ControlContext {
        plant: p,
        rotary_friction: (rot.t_s, rot.t_c),
        bit_friction: (bit.t_s, bit.t_c),
        rotary_law: rot,
        bit_law: bitlaw,
        sample_time: ts,
        speed_ref: Some(r),
        wob,
        u_range: (f64::NEG_INFINITY, f64::INFINITY),
        du_max: f64::INFINITY,
        bit_speed_delay: None,
        wob_actuator: None,
        string: None,
        string_model: None,
        drive: None,
    };
    let model = PredictionModel::from_context(&ctx, r);
    assert!((model.bit.slope - bit.slip_slope(r)).abs() < 1e-12 && model.bit.slope < -50.0);
    let coulomb = PredictionModel::new(
        &p,
        FrictionTangent { level: rot.slip(r), slope: 0.0 },
        FrictionTangent { level: bit.slip(r), slope: 0.0 },
        r,
        ts,
    );
    let n = 125; // one horizon of controllers/mpc.toml at Ts = 0.05 s (1.2 periods)
    let mut x0 = model.equilibrium(r, (0.0, 0.0));
    x0[WR] += 0.15;
    x0[WB] -= 0.3;
    x0[PHI] += 0.2;
    let u_hold = model.holding_input(r, (0.0, 0.0));
    let u_at = |k: usize| u_hold + 300.0 * (k as f64 * ts * 0.8).sin();
    // nonlinear slip dynamics (both inertias slipping forward)
    let rhs = |x: &[f64; 3], u: f64| {
        let t_s = p.k * x[1] + p.c * (x[0] - x[2]);
        [
            (p.k_m * u - t_s - p.c_r * x[0] - rot.slip(x[0])) / p.j_r,
            x[0] - x[2],
            (t_s - p.c_b * x[2] - bit.slip(x[2])) / p.j_b,
        ]
    };
    let mut xn = [x0[WR], x0[PHI], x0[WB]];
    let (mut xl, mut xc) = (x0, x0);
    let (mut err, mut err_c, mut dr, mut db) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
    let (mut wmin, mut wmax) = (f64::INFINITY, 0.0_f64);
    let sub = 200;
    let h = ts / sub as f64;
    for k in 0..n {
        let u = u_at(k);
        for _ in 0..sub {
            let add = |a: &[f64; 3], b: &[f64; 3], s: f64| [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]];
            let k1 = rhs(&xn, u);
            let k2 = rhs(&add(&xn, &k1, h / 2.0), u);
            let k3 = rhs(&add(&xn, &k2, h / 2.0), u);
            let k4 = rhs(&add(&xn, &k3, h), u);
            for i in 0..3 {
                xn[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            assert!(xn[0] > 0.0 && xn[2] > 0.0, "stays in slip");
            dr = dr.max((xn[0] - r).abs());
            db = db.max((xn[2] - r).abs());
            wmin = wmin.min(xn[0].min(xn[2]));
            wmax = wmax.max(xn[0].max(xn[2]));
        }
        xl = model.step(&xl, u);
        xc = coulomb.step(&xc, u);
        err = err.max((xl[WB] - xn[2]).abs());
        err_c = err_c.max((xc[WB] - xn[2]).abs());
    }
    // a-priori bound from the remainder
    let f2 = |f: &stickslip::plant::Friction| match f.law {
        stickslip::plant::SlipLaw::Exponential { gamma } => (f.t_s - f.t_c) * gamma * gamma * (-gamma * wmin).exp(),
        _ => unreachable!(),
    };
    let rho = ((0.5 * f2(&rot) * dr * dr / p.j_r).powi(2) + (0.5 * f2(&bit) * db * db / p.j_b).powi(2)).sqrt();
    let a3 = model.ac.fixed_view::<3, 3>(0, 0).into_owned();
    let hh = ts / 10.0;
    let integral: f64 = (0..10 * n)
        .map(|j| (a3 * (j as f64 * hh)).exp().norm().max((a3 * ((j + 1) as f64 * hh)).exp().norm()) * hh)
        .sum();
    let bound = integral * rho;
    println!(
        "max |w_b error| over {n} steps: tangent model {err:.4e}, Coulomb-tangent {err_c:.4e} rad/s; bound {bound:.4e} (deviations w_r {dr:.3}, w_b {db:.3}, speeds in [{wmin:.3}, {wmax:.3}])"
    );
    assert!(db > 0.25, "the trajectory leaves the linearisation point");
    assert!(err <= bound, "error {err} above the stated bound {bound}");
    assert!(err <= 0.02 * r, "tangent model within 2 % of the set-point: {err}");
    assert!(err_c >= 3.0 * err, "the slopes matter: Coulomb-tangent error {err_c} vs {err}");
}

/// Issue 9 item 4: from rest, with every Clarabel solve failing (iteration limit 1), the
/// safe fallback alone ramps the torque within the rate and range bounds towards the
/// break-away input and brings the bit into slip (field-low-speed1 and the lab case).
#[test]
fn breakaway_from_rest_with_every_solve_failing() {
    let text = set_line(MPC_TOML, "max_iter", "max_iter = 1\nskip_unconstrained = false");
    for name in ["field-low-speed1", "lab-coulomb-speed12"] {
        let (mpc, out, _m, spec) =
            run_scenario(name, &text, &["sim.duration=60.0".into(), "sim.window=[30.0,60.0]".into()]);
        let st = mpc.stats();
        let (lo, hi, du) = mpc.bounds();
        let tr = &out.trace;
        let r = spec.operation.speed_ref.unwrap();
        let w_max = tr.w_b.iter().copied().fold(0.0, f64::max);
        let advanced = tr.phi_b[tr.len() - 1] - tr.phi_b[0];
        println!(
            "{name}: bit speed max {w_max:.3} rad/s, bit angle advanced {advanced:.1} rad, break-away input {:.2}, stats {st:?}",
            mpc.breakaway_input()
        );
        assert_eq!(st.fallbacks, st.solves, "every solve fails");
        assert_eq!(st.safe_fallbacks, st.fallbacks, "no plan ever solved");
        assert!(st.breakaway_fallbacks > 0);
        assert!(w_max > 0.5 * r, "{name}: the bit was broken free ({w_max})");
        assert!(advanced > 0.5 * r * 60.0 * 0.2, "{name}: the bit turns ({advanced} rad)");
        let mut prev = 0.0;
        for i in 0..tr.len() {
            if tr.is_event[i] || i + 1 == tr.len() {
                continue;
            }
            assert!(tr.u[i] >= lo - 1e-9 && tr.u[i] <= hi + 1e-9, "u = {} at {}", tr.u[i], tr.t[i]);
            assert!((tr.u[i] - prev).abs() <= du * (1.0 + 1e-9) + 1e-12, "rate at {}", tr.t[i]);
            prev = tr.u[i];
        }
    }
}

/// An update before reset never sends a silent zero: it holds the measured motor torque
/// and counts as a fallback.
#[test]
fn update_before_reset_holds_the_measured_torque_and_counts() {
    let mut mpc = Mpc::new("mpc", mpc_spec(MPC_TOML));
    let y = stickslip::control::Measurement {
        surface_speed: 1.0,
        surface_angle: 0.0,
        surface_torque: 3.0,
        motor_torque: 6.5,
        wob: 100.0,
        bit_speed: None,
    };
    let c = mpc.update(stickslip::control::Tick { k: 0, t: 0.0, speed_ref: Some(5.0) }, &y);
    assert_eq!(c.u, 6.5);
    let d = mpc.diagnostics();
    assert_eq!(d.fallbacks, 1);
    assert!(d.values.iter().any(|(k, v)| *k == "updates_before_reset" && *v == 1.0));
    assert!(d.values.iter().all(|(k, _)| k.chars().all(|c| c.is_ascii_lowercase() || c == '_')));
}

/// Issue 9 must-show: the MPC (surface sensing, `controllers/mpc.toml`) suppresses on
/// lab-mismatch, where soft-torque, soft-speed and z-torque do: the plant's k is 20%
/// softer, J_b 25% heavier and c_b 30% lower than the nominal the MPC predicts with.
/// With the soft bound at 0.6 r (the earlier file) the bit slipped after break-away and
/// fell back into stick-slip (ssi 2.06, tracking +8.2e-2).
#[test]
fn mpc_suppresses_lab_mismatch_with_the_nominal_model() {
    let (mpc, out, m, spec) = run_scenario("lab-mismatch", MPC_TOML, &[]);
    let r = spec.operation.speed_ref.unwrap();
    let err = (m.bit_speed_mean - r) / r;
    println!(
        "lab-mismatch: sticks {} ssi {:.3e} error {err:.2e} fallbacks {} stats {:?}",
        m.bit_sticks,
        m.ssi,
        out.diagnostics.fallbacks,
        mpc.stats()
    );
    assert!(!m.bit_sticks && m.ssi <= 0.1, "ssi {}", m.ssi);
    assert!(err.abs() <= 1e-3, "tracking error {err:.2e}");
    // the model really is the nominal one, not the plant's
    assert!((mpc.model().unwrap().params.k - 0.073).abs() < 1e-12);
}

/// Issue 9 item 3: the horizon (and with it the QP size and the rebuild cost) is bounded
/// at every linearisation point. On the lab start-up ramp's exponential laws the velocity
/// weakening nearly cancels the string's restoring dynamics at mid-ramp speeds: the
/// oscillatory part of the slip block's eigenvalues goes to 0 there (checked here from
/// the eigenvalues directly), and the uncapped period gave a 9,505-sample horizon (4.5 s
/// of CPU in one update). The period used is at most two free torsional periods.
#[test]
fn horizon_is_bounded_at_every_linearisation_point() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/lab-startup-ramp.toml");
    let spec = ScenarioSpec::load(&path, &[]).unwrap();
    let ctx = stickslip::engine::control_context(&spec);
    let mspec = mpc_spec(MPC_TOML);
    let free = 2.0 * std::f64::consts::PI / ctx.plant.torsional_frequency();
    let n_cap = (mspec.horizon_periods * 2.0 * free / ctx.sample_time).ceil() as usize;
    let mut longest_uncapped: f64 = 0.0;
    for i in 0..=300 {
        let w = 0.05 * 1.02f64.powi(i); // 0.05 .. 19 rad/s
        let model = PredictionModel::from_context(&ctx, w);
        let j = model.ac.fixed_view::<3, 3>(0, 0).into_owned();
        let im = j.complex_eigenvalues().iter().map(|l| l.im.abs()).fold(0.0, f64::max);
        if im > 0.0 {
            longest_uncapped = longest_uncapped.max(2.0 * std::f64::consts::PI / im);
        }
        let period = stickslip::control::mpc::model::torsional_period(&model);
        assert!(period <= 2.0 * free * (1.0 + 1e-12) && period > 0.0, "period {period} s at {w} rad/s");
        if im > 0.0 && 2.0 * std::f64::consts::PI / im <= 2.0 * free {
            assert!((period - 2.0 * std::f64::consts::PI / im).abs() < 1e-9 * period, "uncapped where short");
        }
        let design = Mpc::design(&mspec, &ctx, &model);
        assert!(design.horizon() <= n_cap, "horizon {} > {n_cap} at {w} rad/s", design.horizon());
    }
    println!("free period {free:.3} s, longest uncapped period {longest_uncapped:.1} s, horizon cap {n_cap}");
    assert!(longest_uncapped > 10.0 * free, "the ramp passes the near-cancellation ({longest_uncapped} s)");
}

/// The exact Clarabel skip (`qp::UnconstrainedShortcut`) on a QP solved by hand:
/// min 1/2 (2 x1^2 + x2^2) - t x1 - 2 t x2  s.t.  x1 + x2 <= b, i.e. P = diag(2, 1),
/// q = G theta and b = b_0 + K theta with theta = (t, 1), G = [[-1, 0], [-2, 0]],
/// b_0 = 0, K = [0, b]. Unconstrained minimiser x* = (t/2, 2 t), row margin b - 5 t/2. With the row active,
/// 2 x1 - t + l = 0 and x2 - 2 t + l = 0 with x1 + x2 = b give l = (5 t/2 - b)/(3/2) and
/// x = ((t - l)/2, 2 t - l): t = 1, b = 1 -> l = 1, x = (0, 1); t = 2, b = 1 -> l = 8/3,
/// x = (-1/3, 4/3).
#[test]
fn unconstrained_shortcut_on_a_qp_solved_by_hand() {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
    use stickslip::control::mpc::qp::UnconstrainedShortcut;
    let p = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 1.0]);
    // theta = (t, 1): q = (-t, -2 t), b = b_0 + K theta = 0 + b·1
    let g = DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, -2.0, 0.0]);
    let a = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
    let b0 = DVector::from_element(1, 0.0);
    let clarabel = |t: f64, b: f64| -> Vec<f64> {
        let pc = CscMatrix::new(2, 2, vec![0, 1, 2], vec![0, 1], vec![2.0, 1.0]);
        let ac = CscMatrix::new(1, 2, vec![0, 1, 2], vec![0, 0], vec![1.0, 1.0]);
        let st = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-12)
            .tol_gap_rel(1e-12)
            .tol_feas(1e-12)
            .build()
            .unwrap();
        let mut s =
            DefaultSolver::new(&pc, &[-t, -2.0 * t], &ac, &[b], &[SupportedConeT::NonnegativeConeT(1)], st).unwrap();
        s.solve();
        assert_eq!(s.solution.status, SolverStatus::Solved);
        s.solution.x.clone()
    };
    for (t, b, skip, want) in [
        (1.0, 3.0, true, [0.5, 2.0]),               // margin 1/2: inactive
        (1.0, 2.5, true, [0.5, 2.0]),               // margin 0: zero multiplier, still exact
        (-2.0, 0.0, true, [-1.0, -4.0]),            // margin 5
        (1.0, 1.0, false, [0.0, 1.0]),              // margin -3/2: the row binds, l = 1
        (2.0, 1.0, false, [-1.0 / 3.0, 4.0 / 3.0]), // l = (5 - 1)/1.5 = 8/3
    ] {
        let k = DMatrix::from_row_slice(1, 2, &[0.0, b]);
        let mut sc = UnconstrainedShortcut::new(&p, &g, &a, &k, &b0).expect("P positive definite");
        let mut x = [f64::NAN; 2];
        let took = sc.solve(&[t, 1.0], &mut x);
        assert_eq!(took, skip, "t = {t}, b = {b}: margin {}", b - 2.5 * t);
        let xc = clarabel(t, b);
        for i in 0..2 {
            // (the margin-0 case is degenerate: the interior point converges as the
            // square root of its gap there, 6e-7 at gap 1e-12)
            assert!((xc[i] - want[i]).abs() < 1e-5, "Clarabel x{i} = {} vs {}", xc[i], want[i]);
            if skip {
                assert!((x[i] - want[i]).abs() < 1e-14, "shortcut x{i} = {} vs {}", x[i], want[i]);
            } else {
                assert!(x[i].is_nan(), "a declined shortcut leaves x untouched");
            }
        }
    }
    // non-finite data declines, a singular P has no shortcut
    let k = DMatrix::from_row_slice(1, 2, &[0.0, 3.0]);
    let mut sc = UnconstrainedShortcut::new(&p, &g, &a, &k, &b0).unwrap();
    assert!(!sc.solve(&[f64::NAN, 1.0], &mut [0.0; 2]));
    let singular = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
    assert!(UnconstrainedShortcut::new(&singular, &g, &a, &k, &b0).is_none());
}

/// The unconstrained minimiser of the MPC's QP in the moves, computed here from the
/// public Hessian and gradient map (Delta* = -H^-1 G theta), and whether it satisfies the
/// hard rows (range, rate) and the soft bound at *every* prediction step (stricter than
/// the QP's soft rows). Returns (Delta*, hard rows hold, all rows hold at every step).
fn unconstrained_moves(mpc: &Mpc, x0: &[f64], u_prev: f64, r: f64) -> (Vec<f64>, bool, bool) {
    let qp = mpc.qp().unwrap();
    let d = qp.design();
    let mut theta: Vec<f64> = x0.to_vec();
    theta.extend_from_slice(&[u_prev, 1.0, r, 0.0]);
    let theta = DVector::from_vec(theta);
    let dl = -Cholesky::new(qp.hessian.clone()).unwrap().solve(&(&qp.g * &theta));
    let (mut u, mut hard) = (u_prev, true);
    for &m in dl.iter() {
        u += m;
        hard &= u >= d.u_min && u <= d.u_max && m.abs() <= d.du_step;
    }
    let pred = &qp.pred_f * &theta + &qp.pred_theta * &dl;
    let mut all = hard;
    for i in 0..d.horizon() {
        // pred_f's reference column is zero: rows are the predicted speeds themselves
        all &= pred[2 * i + 1] >= d.bit_speed_min_frac * r;
    }
    (dl.iter().copied().collect(), hard, all)
}

/// The exact Clarabel skip inside the MPC's QP, against Clarabel solving the same QPs
/// (tolerances 1e-10, skip off), on states of the linear model driven from the slip
/// equilibrium by random inputs of growing amplitude, on the two-inertia lab model and
/// on the modal model of string-field-exp-speed3: where the unconstrained minimiser
/// (computed independently above) meets every row at every step, the skip is taken and
/// equals Clarabel's moves; where it breaks a hard row, Clarabel is called; both kinds
/// of case occur.
#[test]
fn skip_path_equals_clarabel_on_random_states() {
    let mut tight = MPC_TOML.to_string();
    for key in ["tol_feas", "tol_gap_abs", "tol_gap_rel"] {
        tight = set_line(&tight, key, &format!("{key} = 1e-10"));
    }
    let tight = set_line(&tight, "max_iter", "max_iter = 200\nskip_unconstrained = false");
    let string_spec = {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/string-field-exp-speed3.toml");
        ScenarioSpec::load(&path, &[]).unwrap()
    };
    let cases = [("lab", lab_ctx(0.01, 5.0), 5.0), ("string", stickslip::engine::control_context(&string_spec), 3.0)];
    for (label, ctx, r) in cases {
        let mut fast = Mpc::new("mpc", mpc_spec(MPC_TOML));
        let mut slow = Mpc::new("mpc", mpc_spec(&tight));
        fast.reset(&ctx).unwrap();
        slow.reset(&ctx).unwrap();
        assert!(fast.qp().unwrap().has_shortcut() && !slow.qp().unwrap().has_shortcut());
        let lin = fast.linear_model().unwrap().clone();
        let d = fast.qp().unwrap().design().clone();
        let u_hold = lin.holding_input(r, (0.0, 0.0));
        let mut g = Gaussian::new(7);
        let (mut skipped, mut declined, mut worst) = (0, 0, 0.0_f64);
        for case in 0..200 {
            // amplitude from 1 % to 100 % of the torque scale
            let amp = d.input_scale * 10f64.powf(-2.0 + 2.0 * (case % 20) as f64 / 19.0);
            let mut x = lin.equilibrium(r, (0.0, 0.0));
            let mut u = u_hold;
            for _ in 0..(5 + case % 37) {
                u = (u + g.sample(amp)).clamp(d.u_min, d.u_max);
                x = &lin.a * &x + &lin.b * u + &lin.e;
            }
            let u_prev = (u_hold + g.sample(amp)).clamp(d.u_min, d.u_max);
            let (dl, hard, all) = unconstrained_moves(&fast, x.as_slice(), u_prev, r);
            let before = fast.qp().unwrap().skipped();
            let mut mf = vec![0.0; d.blocks.len()];
            let mut ms = vec![0.0; d.blocks.len()];
            let inf = fast.qp_mut().unwrap().solve(x.as_slice(), u_prev, r, &mut mf);
            let ins = slow.qp_mut().unwrap().solve(x.as_slice(), u_prev, r, &mut ms);
            assert_eq!(ins.status, clarabel::solver::SolverStatus::Solved, "{label} case {case}");
            assert_eq!(inf.status, clarabel::solver::SolverStatus::Solved, "{label} case {case}");
            let took = fast.qp().unwrap().skipped() > before;
            if all {
                assert!(took, "{label} case {case}: every row holds, the skip must be taken");
            }
            if !hard {
                assert!(!took, "{label} case {case}: a hard row is broken, Clarabel must solve");
            }
            if took {
                skipped += 1;
                assert_eq!(inf.iterations, 0);
                for j in 0..mf.len() {
                    // the skip is the exact minimiser computed above ...
                    assert!((mf[j] - dl[j]).abs() <= 1e-9 * d.input_scale, "{label} case {case} move {j}");
                    // ... and Clarabel's answer to the same QP (an interior point: near a
                    // row with a vanishing margin it stays inside by ~ the square root of its
                    // gap, 2e-6 of the torque scale here at tolerances 1e-10)
                    let err = (mf[j] - ms[j]).abs() / d.input_scale;
                    worst = worst.max(err);
                    assert!(err < 1e-5, "{label} case {case} move {j}: skip {} Clarabel {} ({err:e})", mf[j], ms[j]);
                }
                assert!(ins.slack < 1e-6 * d.speed_scale, "Clarabel's slack {}", ins.slack);
            } else {
                declined += 1;
                assert!(inf.iterations > 0);
                // Clarabel's constrained answer is not the unconstrained minimiser
                let dev = mf.iter().zip(&dl).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                assert!(dev > 1e-6 * d.input_scale || ins.slack > 0.0, "{label} case {case}: dev {dev:e}");
            }
        }
        println!("{label}: {skipped} skipped, {declined} to Clarabel; skip vs Clarabel worst {worst:e}");
        assert!(skipped >= 20 && declined >= 20, "{label}: both kinds of case ({skipped}, {declined})");
    }
}
