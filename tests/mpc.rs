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

/// scenarios/paper-fig3-u7.4.toml as committed (Ts = 0.01 s), inline so the test does not
/// move with the file; `{SPEED_REF}` is replaced by the `[operation]` speed reference.
const LAB: &str = r#"
name = "paper-fig3-u7.4-speed-ref"
description = "Fig. 3 (2) laboratory stick-slip case with a speed reference"
[sim]
duration = 200.0
sample_time = {TS}
window = [100.0, 200.0]
solver = "event"
[plant]
J_r = 0.518
J_b = 0.0318
k = 0.073
c = 0.0001
c_r = 0.18
c_b = 0.03
k_m = 1.0
[friction.rotary]
law = "coulomb"
T_s = 0.3
T_c = 0.05
[friction.bit]
law = "coulomb"
mu_s = 0.8
mu_c = 0.5
R_b = 0.1
[operation]
wob = 100.0
speed_ref = {SPEED_REF}
[controller]
kind = "open-loop"
u = 7.4
"#;

const MPC_TOML: &str = include_str!("../controllers/mpc.toml");

fn lab_scenario(ts: f64, speed_ref: f64) -> ScenarioSpec {
    let text = LAB.replace("{TS}", &format!("{ts:?}")).replace("{SPEED_REF}", &format!("{speed_ref:?}"));
    ScenarioSpec::from_toml_str(&text, "lab-speed-ref.toml", &[]).expect("scenario parses")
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
        sample_time: ts,
        speed_ref: Some(speed_ref),
        wob: 100.0,
        u_range: (f64::NEG_INFINITY, f64::INFINITY),
        du_max: f64::INFINITY,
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
    let text = format!(
        "kind = \"mpc\"\nhorizon = 40\nmoves = 40\nq_bit = 1.0\nq_surface = 0.3\nr_move = 0.05\nbit_speed_min = 0.0\n\
         u_min = -1000.0\nu_max = 1000.0\ndu_max = 1e6\n[solver]\ntol_gap_abs = 1e-12\ntol_gap_rel = 1e-12\ntol_feas = 1e-12\nmax_iter = 100\n"
    );
    let mut mpc = Mpc::new("mpc", mpc_spec(&text));
    mpc.reset(&ctx);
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
    let q = (cr.transpose() * &cr) * (design.q_surface / (n as f64 * ws2)) + (cb.transpose() * &cb) * (design.q_bit / (n as f64 * ws2));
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
    let qp = mpc.qp().unwrap();
    let mut qp_moves = vec![0.0; qp.moves()];
    let _ = qp;
    for (x0, u_prev) in cases {
        let xi = DVector::from_column_slice(&[x0[0], x0[1], x0[2], x0[3], u_prev, 1.0]);
        let du_lq = -(&k0 * &xi)[0];
        let mut qp = Qp2::take(&mut mpc);
        let info = qp.solve(&x0, u_prev, r, &mut qp_moves);
        assert_eq!(info.status, clarabel::solver::SolverStatus::Solved);
        assert!(info.slack < 1e-8, "soft constraint inactive: slack {}", info.slack);
        let err = (qp_moves[0] - du_lq).abs();
        assert!(err < 1e-6, "first move: QP {} vs LQ {du_lq} (error {err:e})", qp_moves[0]);
        assert!(du_lq.abs() > 1e-3, "the case must move the input ({du_lq})");
        Qp2::give(&mut mpc, qp);
    }
}
#[test]
#[ignore]
fn explore_lab() {
    let spec = lab_scenario(5.0, "");
    let text = std::env::var("MPC_TOML").map(|p| std::fs::read_to_string(p).unwrap()).unwrap_or(MPC_TOML.to_string());
    let mut mpc = Mpc::new("mpc", mpc_spec(&text));
    let out = sim::run(&spec, &mut mpc, &LoopOptions::default()).unwrap();
    let m = stickslip::metrics::compute(&out.trace, spec.sim.window).unwrap();
    let d = &out.diagnostics;
    println!("{m:#?}");
    println!("stats {:?}", mpc.stats());
    println!("median {} p99 {} max {}", d.update_time_median_us(), d.update_time_p99_us(), d.update_time_max_us());
    println!("blocks {:?} bounds {:?}", mpc.qp().unwrap().design().blocks, mpc.bounds());
    let tr = &out.trace;
    let _ = tr;
}
