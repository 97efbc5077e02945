//! The motor torque in the trace with the top drive's inner loop (`[drive]`, issue 19):
//! the trace's `t_m` is the torque the drive applies (its law at the sample instants, not
//! the supervisory reference `u`), and `torque_rms`, `torque_std`, `torque_peak` are the
//! motor's over the drive's 2 ms sub-steps, checked against a run whose rows are the
//! sub-steps themselves and against the input work ∫T_m·w_r dt.

mod common;

use common::{opts, scenario};
use stickslip::control::Command;
use stickslip::control::NamedSpec;
use stickslip::engine::{self, sim_setup, Simulation};
use stickslip::input::load_controller;
use stickslip::metrics;
use stickslip::sim::{Trace, UpdateTimer};

#[test]
fn the_trace_t_m_is_the_drive_law_at_every_sample_instant() {
    // SoftSpeed on string-field-exp-speed3-drive (Ts 0.05 s, drive h = 2 ms): at a sample
    // row the drive applies, from that instant on,
    // T_m = (J_r/J_v)(T_ref - Z_d w) - ((J_r - J_v)/J_v)(tau_p + c_r w), clamped to the
    // rating, with T_ref = k_m u the row's command, w = w_r and tau_p the pipe torque at
    // the top (the row's string torque), written out here from the drive's settings.
    let spec = scenario("string-field-exp-speed3-drive", &["sim.duration=20", "sim.window=[10,20]"]);
    let d = sim_setup(&spec).drive.expect("a [drive] table");
    let (name, cs) = load_controller("controllers/soft-speed.toml".as_ref()).unwrap();
    let fin = engine::run(&spec, Some(&NamedSpec { name, spec: cs }), &opts()).unwrap();
    let tr = &fin.output.trace;
    let k_m = spec.plant.k_m;
    let (j_r, j_v, z_d, c_r) = (d.inertia, d.apparent_inertia, d.damping, d.loss);
    let mut differs = 0.0_f64;
    let mut rows = 0;
    for i in (0..tr.len() - 1).filter(|&i| !tr.is_event[i]) {
        let (w, tau, t_ref) = (tr.w_r[i], tr.string_torque[i], k_m * tr.u[i]);
        let law = (j_r / j_v * (t_ref - z_d * w) - (j_r - j_v) / j_v * (tau + c_r * w))
            .clamp(d.torque_range.0, d.torque_range.1);
        assert!((tr.t_m[i] - law).abs() <= 1e-9 * law.abs().max(1.0), "t = {}: {} vs {law}", tr.t[i], tr.t_m[i]);
        differs = differs.max((tr.t_m[i] - t_ref).abs());
        rows += 1;
    }
    assert_eq!(rows, 400);
    // The motor torque is not the reference: the drive takes the top's inertia out.
    assert!(differs > 100.0, "largest |T_m - T_ref| = {differs} N·m");
    // Without [drive] the trace carries no sub-step log and t_m is k_m·u.
    assert!(!tr.t_m_integral.is_empty());
}

/// `string-field-exp-speed3-drive` open loop at a constant reference u = 4310.7 N·m (no
/// rate limit, so that any communication step applies it at once), 20 s: stepped at
/// Ts = 0.05 s, or with `advance_to` at every drive sub-step (h = 2 ms).
fn constant_reference(sub_steps: bool) -> (Trace, metrics::Metrics) {
    let spec =
        scenario("string-field-exp-speed3-drive", &["sim.duration=20", "sim.window=[10,20]", "plant.du_max=1e30"]);
    let mut sim = Simulation::new(&spec, &opts()).unwrap();
    let u = Command::torque(4310.7);
    let mut j = 0u64;
    while !sim.done() {
        if sub_steps {
            j += 1;
            sim.advance_to((j as f64 * 0.002).min(20.0), u).unwrap();
        } else {
            sim.step(u).unwrap();
        }
    }
    let m = sim.metrics().unwrap();
    (sim.finish(None, UpdateTimer::new(false, 0)).trace, m)
}

#[test]
fn torque_metrics_are_the_motor_torque_over_the_drive_sub_steps() {
    let (_, sampled) = constant_reference(false);
    let (fine, _) = constant_reference(true);
    // With a row at every sub-step, T_m is constant between rows: the window's
    // ∫T_m² dt, mean, peak and ∫T_m·w_r dt = Σ T_m,i·(phi_r,i+1 - phi_r,i) from the rows.
    let (t0, t1) = (10.0, 20.0);
    let (mut sq, mut int, mut peak, mut work) = (0.0, 0.0, 0.0_f64, 0.0);
    for i in 0..fine.len() - 1 {
        let (a, b) = (fine.t[i], fine.t[i + 1]);
        if a < t0 - 1e-9 || b > t1 + 1e-9 || b <= a {
            continue;
        }
        let tm = fine.t_m[i];
        sq += tm * tm * (b - a);
        int += tm * (b - a);
        peak = peak.max(tm.abs());
        work += tm * (fine.phi_r[i + 1] - fine.phi_r[i]);
    }
    let rms = (sq / (t1 - t0)).sqrt();
    let mean = int / (t1 - t0);
    let std = (sq / (t1 - t0) - mean * mean).sqrt();
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
    assert!(rel(sampled.torque_rms, rms) < 1e-9, "rms {} vs {rms}", sampled.torque_rms);
    assert!(rel(sampled.torque_peak, peak) < 1e-9, "peak {} vs {peak}", sampled.torque_peak);
    assert!(rel(sampled.torque_std, std) < 1e-6, "std {} vs {std}", sampled.torque_std);
    // The input work the solver integrated is ∫T_m·w_r dt of these torques.
    assert!(rel(sampled.energy, work) < 1e-9, "energy {} vs {work}", sampled.energy);
    // The drive moves the torque around the constant reference: rms above it, std > 0.
    assert!(sampled.torque_std > 1.0 && peak > 4310.7 + 1.0, "std {}, peak {peak}", sampled.torque_std);
}

#[test]
fn without_a_drive_the_trace_has_no_sub_step_log_and_t_m_is_k_m_u() {
    let spec = scenario("string-field-exp-speed3", &["sim.duration=5", "sim.window=[0,5]"]);
    let fin = engine::run(&spec, None, &opts()).unwrap();
    let tr = &fin.output.trace;
    assert!(tr.t_m_integral.is_empty() && tr.t_m_square_integral.is_empty() && tr.t_m_peak.is_empty());
    assert!((0..tr.len()).all(|i| tr.t_m[i] == spec.plant.k_m * tr.u[i]));
}
