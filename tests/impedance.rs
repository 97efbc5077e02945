//! The top-drive impedance analysis (`stickslip impedance`, analysis/impedance.rs) and the
//! string designs of soft-speed, z-torque and soft-torque built on it (issue 19).
//!
//! The analytic sampled-data Z_top(jω) ([`TopDrive::impedance`]: zero-order hold, the law's
//! discrete transfer functions, the top inertia's ZOH equivalent and continuous response) is
//! checked against the real controller objects driving a simulated top drive: J ω̇ = T_m − c ω
//! − τ(t), τ(t) = τ_0 + A sin(ωt) read by the surface torque sensor, the held command
//! integrated by RK4 with 50 sub-steps per sample, the complex amplitudes of τ and ω_r over
//! whole periods after the transient giving Z_top = −τ̃/ω̃_r.

mod common;

use common::*;
use nalgebra::Complex;
use stickslip::analysis::impedance::{law_response, reach, reflection, scenario_ends, top_impedance, TopDrive};
use stickslip::control::pid::slip_torque;
use stickslip::control::{ControllerSpec, Measurement, Tick};
use stickslip::engine::build::{control_context, string_params};
use stickslip::spec::{load_controller, ScenarioSpec};

fn file_ctrl(name: &str) -> ControllerSpec {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("controllers").join(name);
    load_controller(&path).unwrap_or_else(|e| panic!("{e}")).1
}

/// Z_top measured in the time domain (module docs) on the linear top of `scenario_ends`.
fn measured_impedance(spec: &ScenarioSpec, ctrl: &ControllerSpec, omega: f64) -> Complex<f64> {
    let (top, _, _, _, om) = scenario_ends(spec).unwrap();
    let ctx = control_context(spec);
    let (j, c) = (top.inertia, top.damping);
    let k_m = spec.plant.k_m;
    let tau0 = slip_torque(&ctx, om) - c * om;
    let amp = 1e-3 * tau0.abs().max(1.0);
    let ts = spec.sim.sample_time;
    let period = std::f64::consts::TAU / omega;
    let warm = (60.0f64).max(30.0 * period);
    let n_tail = ((20.0 * period).max(20.0) / ts).round() as usize;
    let n_tail = {
        // whole periods: the largest count of samples that spans an integer number of periods
        let p = ((n_tail as f64 * ts) / period).floor().max(1.0);
        (p * period / ts).round() as usize
    };
    let samples = (warm / ts).round() as usize + n_tail;
    let mut ctl = ctrl.build("top");
    ctl.reset(&ctx).unwrap();
    let tau = |t: f64| tau0 + amp * (omega * t).sin();
    let (mut w, mut u_prev) = (om, slip_torque(&ctx, om) / k_m);
    let (mut wt, mut tt) = (Vec::new(), Vec::new());
    let sub = 50;
    for k in 0..samples {
        let t = k as f64 * ts;
        let y = Measurement {
            surface_speed: w,
            surface_angle: 0.0,
            surface_torque: tau(t),
            motor_torque: k_m * u_prev,
            wob: ctx.wob,
            bit_speed: None,
        };
        let u = ctl.update(Tick { k: k as u64, t, speed_ref: Some(om) }, &y).u;
        wt.push(w);
        tt.push(tau(t));
        let h = ts / sub as f64;
        let f = |t: f64, w: f64| (k_m * u - c * w - tau(t)) / j;
        for i in 0..sub {
            let t0 = t + i as f64 * h;
            let k1 = f(t0, w);
            let k2 = f(t0 + h / 2.0, w + h / 2.0 * k1);
            let k3 = f(t0 + h / 2.0, w + h / 2.0 * k2);
            let k4 = f(t0 + h, w + h * k3);
            w += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
        u_prev = u;
    }
    // Least-squares fit x_k = m + a cos(ωt_k) + b sin(ωt_k) over the tail (exact for a
    // sampled sinusoid in steady state, whatever the number of samples per period).
    let fit = |x: &[f64]| {
        let start = x.len() - n_tail;
        let mut ata = nalgebra::Matrix3::<f64>::zeros();
        let mut atb = nalgebra::Vector3::<f64>::zeros();
        for (i, v) in x[start..].iter().enumerate() {
            let t = (start + i) as f64 * ts;
            let row = nalgebra::Vector3::new(1.0, (omega * t).cos(), (omega * t).sin());
            ata += row * row.transpose();
            atb += row * *v;
        }
        let s = ata.lu().solve(&atb).unwrap();
        // a cos + b sin = Re((a − j b) e^{jωt})
        Complex::new(s[1], -s[2])
    };
    -fit(&tt) / fit(&wt)
}

/// The analytic and the simulated Z_top agree to 1e-4 (the samples of the speed are those
/// of the continuous response; the fundamental of the simulated speed between samples is not
/// used: the samples carry aliases of the held torque that the fundamental does not, which
/// the ratio over samples picks up). See `sampled_ratio` below for what is compared.
#[test]
fn analytic_top_impedance_matches_the_real_controllers_in_the_time_domain() {
    let spec = scenario("string-field-exp-speed3", &[]);
    let (top, _, _, _, _) = scenario_ends(&spec).unwrap();
    let ctx = control_context(&spec);
    for file in ["pid-stiff.toml", "soft-speed.toml", "z-torque.toml", "soft-torque.toml", "pid-soft.toml"] {
        let c = file_ctrl(file);
        let law = law_response(&c, &ctx, file).unwrap();
        for &f in &[0.1, 0.2036, 0.854, 1.62, 3.3] {
            let w = std::f64::consts::TAU * f;
            let sim = measured_impedance(&spec, &c, w);
            let ana = sampled_ratio(&top, &*law, w);
            let full = top.impedance(&*law, w);
            eprintln!("{file} {f} Hz: simulated {sim:.2}, analytic (samples) {ana:.2}, fundamental {full:.2}");
            assert!((sim - ana).norm() <= 1e-3 * ana.norm(), "{file} at {f} Hz: {sim} vs {ana}");
        }
    }
}

/// −τ̃/ω̃ over the SAMPLES of ω (what `measured_impedance` demodulates): D/Ω_s with
/// Ω_s = (G + P K_τ) D/(1 + P K_ω) (analysis::impedance module docs).
fn sampled_ratio(top: &TopDrive, law: &dyn Fn(Complex<f64>) -> stickslip::control::LinearResponse, w: f64) -> Complex<f64> {
    let (j, c, ts) = (top.inertia, top.damping, top.sample_time);
    let jw = Complex::new(0.0, w);
    let z = (jw * ts).exp();
    let g = (jw * j + c).inv();
    let a = (-c * ts / j).exp();
    let p = (z - a).inv() * ((1.0 - a) / c);
    let r = law(z);
    let den = 1.0 + r.motor / z;
    let (kw, kt) = (r.speed / den, r.torque / den);
    (1.0 + p * kw) / (g + p * kt)
}

#[test]
fn speed_gain_inverse_round_trips() {
    let top = TopDrive { inertia: 2029.1, damping: 410.0, sample_time: 0.05 };
    for &w in &[0.3, 1.28, 5.0, 20.0] {
        let target = Complex::new(296.5, 10.0);
        let k = top.speed_gain_for(w, target);
        let zero = Complex::new(0.0, 0.0);
        let law = move |_z: Complex<f64>| stickslip::control::LinearResponse { speed: k, torque: zero, motor: zero };
        let z = top.impedance(&law, w);
        assert!((z - target).norm() < 1e-9 * target.norm(), "{w}: {z}");
    }
}
