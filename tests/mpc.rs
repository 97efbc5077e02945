//! MPC (issue 4): prediction model, Kalman filter, QP vs. finite-horizon LQ, constraints,
//! solver-failure fallback, and the laboratory stick-slip scenario.

use nalgebra::{Cholesky, DMatrix, DVector, Vector4};
use stickslip::control::mpc::estimator::{dare_residual, Estimator, NoiseModel};
use stickslip::control::mpc::model::{PredictionModel, WB};
use stickslip::control::mpc::{Mpc, MpcSpec};
use stickslip::control::{ControlContext, Controller, ControllerSpec};
use stickslip::plant::PlantParams;
use stickslip::scenario::{controller_from_toml_str, ScenarioSpec};
use stickslip::sim::noise::Gaussian;
use stickslip::sim::{self, LoopOptions, RunOutput};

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
    ControlContext {
        plant: PlantParams::laboratory(),
        rotary_friction: (0.3, 0.05),
        bit_friction: (8.0, 5.0),
        rotary_law: stickslip::plant::Friction::coulomb(0.3, 0.05),
        bit_law: stickslip::plant::BitFriction { mu_s: 0.8, mu_c: 0.5, r_b: 0.1, law: stickslip::plant::SlipLaw::Coulomb, d_v: stickslip::plant::friction::DEFAULT_D_V },
        sample_time: ts,
        speed_ref: Some(speed_ref),
        wob: 100.0,
        u_range: (f64::NEG_INFINITY, f64::INFINITY),
        du_max: f64::INFINITY,
        bit_speed_delay: None,
        wob_actuator: None,
    }
}

fn run_lab(ts: f64, text: &str) -> (Mpc, RunOutput, stickslip::metrics::Metrics) {
    let spec = lab_scenario(ts, 5.0);
    let mut mpc = Mpc::new("mpc", mpc_spec(text));
    let out = sim::run(&spec, &mut mpc, &LoopOptions::default()).expect("run completes");
    let m = stickslip::metrics::compute(&out.trace, spec.sim.window).expect("metrics");
    (mpc, out, m)
}

#[test]
fn zoh_matches_integration_of_the_continuous_model() {
    let ctx = lab_ctx(0.01, 5.0);
    for ts in [0.01, 0.1, 0.7] {
        let model = PredictionModel::from_context(&ControlContext { sample_time: ts, ..ctx.clone() }, 5.0);
        let x0 = Vector4::new(4.0, 70.0, 6.5, 0.3);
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
    let xe = model.equilibrium(5.0, 0.4);
    let ue = model.holding_input(5.0, 0.4);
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
    // Augmented LQ system.
    let nx = 6;
    let mut a = DMatrix::<f64>::zeros(nx, nx);
    a.view_mut((0, 0), (4, 4)).copy_from(&model.a);
    for i in 0..4 {
        a[(i, 4)] = model.b[i];
        a[(i, 5)] = model.e[i];
    }
    a[(4, 4)] = 1.0;
    a[(5, 5)] = 1.0;
    let mut b = DMatrix::<f64>::zeros(nx, 1);
    for i in 0..4 {
        b[(i, 0)] = model.b[i];
    }
    b[(4, 0)] = 1.0;
    let cr = DMatrix::from_row_slice(1, nx, &[1.0, 0.0, 0.0, 0.0, 0.0, -r]);
    let cb = DMatrix::from_row_slice(1, nx, &[0.0, 0.0, 1.0, 0.0, 0.0, -r]);
    let q = (cr.transpose() * &cr) * (design.q_surface / (n as f64 * ws2))
        + (cb.transpose() * &cb) * (design.q_bit / (n as f64 * ws2));
    let rr = DMatrix::from_element(1, 1, design.r_move / us2);
    let mut p = q.clone();
    for _ in 1..n {
        let s = &rr + b.transpose() * &p * &b;
        let k = s.try_inverse().unwrap() * b.transpose() * &p * &a;
        p = &q + a.transpose() * &p * (&a - &b * k);
    }
    let k0 = (&rr + b.transpose() * &p * &b).try_inverse().unwrap() * b.transpose() * &p * &a;
    let cases = [
        (Vector4::new(5.2, 70.0, 4.4, 0.1), 6.0),
        (Vector4::new(4.6, 71.5, 5.9, -0.2), 6.4),
        (Vector4::new(5.0, 70.55, 5.0, 0.0), 6.1),
    ];
    let mut qp_moves = vec![0.0; mpc.qp().unwrap().moves()];
    let mut max_move = 0.0_f64;
    for (x0, u_prev) in cases {
        let xi = DVector::from_column_slice(&[x0[0], x0[1], x0[2], x0[3], u_prev, 1.0]);
        let du_lq = -(&k0 * &xi)[0];
        let info = mpc.qp_mut().unwrap().solve(&x0, u_prev, r, &mut qp_moves);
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
    let noise = NoiseModel { speed: 0.05, torque: 0.08, bit_speed: 0.1, process_torque: 0.05, disturbance_rate: 0.5 };
    let mut est = Estimator::new(&model, &noise, delay);
    assert!(dare_residual(&est.a, &est.c, &est.q, &est.r, &est.p_pred) < 1e-9, "DARE residual");
    let n = est.a.nrows();
    let ny = est.outputs();
    let chol = Cholesky::new(&est.q + DMatrix::identity(n, n) * 1e-18).expect("Q PSD").l();
    let mut g = Gaussian::new(seed);
    let mut x = DVector::zeros(n);
    let xe = model.equilibrium(5.0, 0.0);
    for i in 0..4 {
        x[i] = xe[i];
    }
    for i in 4..n {
        x[i] = xe[WB];
    }
    let u = model.holding_input(5.0, 0.0);
    // Wrong initial estimate: d off by 1 N·m, twist off by 5 rad.
    let mut x_hat = x.clone();
    x_hat[3] += 1.0;
    x_hat[1] -= 5.0;
    est.set_state(&x_hat);
    let r_std = [noise.speed, noise.torque, noise.bit_speed];
    let steps = 120_000;
    let burn = 20_000;
    let mut sum = [0.0; 4];
    let mut sum2 = [0.0; 4];
    for k in 0..steps {
        let w = &chol * DVector::from_fn(n, |_, _| g.sample(1.0));
        x = &est.a * &x + &est.b * u + &est.e + w;
        let y: Vec<f64> = (0..ny).map(|i| (est.c.row(i) * &x)[0] + g.sample(r_std[i])).collect();
        est.update(u, &y);
        if k >= burn {
            let e = est.augmented_state() - &x;
            for i in 0..4 {
                sum[i] += e[i];
                sum2[i] += e[i] * e[i];
            }
        }
    }
    let m = (steps - burn) as f64;
    let mean: Vec<f64> = sum.iter().map(|s| s / m).collect();
    let var: Vec<f64> = (0..4).map(|i| sum2[i] / m - mean[i] * mean[i]).collect();
    let theory: Vec<f64> = (0..4).map(|i| est.p_filt[(i, i)]).collect();
    (mean, var, theory)
}

#[test]
fn kalman_filter_converges_with_the_designed_error_statistics() {
    for (delay, seed) in [(None, 7_u64), (Some(0), 11), (Some(20), 13)] {
        let (mean, var, theory) = kalman_statistics(delay, seed);
        for i in 0..4 {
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
    let text = set_line(MPC_TOML, "time_limit", "time_limit = 1e-12");
    let spec = lab_scenario(0.1, 5.0);
    let mut mpc = Mpc::new("mpc", mpc_spec(&text));
    let out = sim::run(&spec, &mut mpc, &LoopOptions::default()).expect("run completes without NaN");
    let st = mpc.stats();
    assert_eq!(st.solves, out.diagnostics.updates);
    assert_eq!(st.fallbacks, st.solves, "every solve times out: {st:?}");
    assert_eq!(out.diagnostics.fallbacks, st.fallbacks);
    assert_eq!(st.safe_fallbacks, st.fallbacks, "no plan was ever solved");
    assert!(out.trace.u.iter().all(|u| u.is_finite()));
    // The safe fallback holds the reference speed on the model: the bit ends up turning.
    let m = stickslip::metrics::compute(&out.trace, spec.sim.window).unwrap();
    assert!(m.surface_speed_mean > 0.0);

    // A solve that fails once in a while: the previous plan's next move is used.
    // (time limit 1 s here so that a loaded machine cannot fail the first solve)
    let mut mpc = Mpc::new("mpc", mpc_spec(&set_line(MPC_TOML, "time_limit", "time_limit = 1.0")));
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
    let out = sim::run(&spec, &mut mpc, &LoopOptions::default()).expect("run completes");
    let m = stickslip::metrics::compute(&out.trace, spec.sim.window).unwrap();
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
        assert_eq!(mpc.estimator().unwrap().a.nrows(), 9);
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
fn mpc_wob_suppresses_where_torque_only_mpc_does_not() {
    let wob_file = include_str!("../controllers/mpc-wob.toml");
    let spec_w = mpc_spec(wob_file);
    assert!(ControllerSpec::Mpc(spec_w.clone()).requires().wob_actuator);
    for name in ["lab-wob-actuator", "field-wob-actuator"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
        let spec = ScenarioSpec::load(&path, &[]).unwrap();
        let act = spec.wob_actuator.unwrap();
        let run = |s: MpcSpec| {
            let mut mpc = Mpc::new("mpc", s);
            let out = sim::run(&spec, &mut mpc, &LoopOptions::default()).expect("run completes");
            let m = stickslip::metrics::compute(&out.trace, spec.sim.window).unwrap();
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
        // torque only on the same scenario: on the field case (1 rad/s, unstable slip
        // equilibrium) stick-slip stays; on the lab case the torque-only file suppresses too
        let (_, _, m0) = run(mpc_spec(MPC_TOML));
        println!("{name} mpc: sticks {} ssi {:.3}", m0.bit_sticks, m0.ssi);
        if name == "field-wob-actuator" {
            assert!(m0.bit_sticks, "{name}: the torque-only MPC was expected to fail here");
        }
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
