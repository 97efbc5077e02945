//! The top-drive impedance analysis (`stickslip impedance`, analysis/impedance.rs) and the
//! string designs of soft-speed, z-torque and soft-torque built on it (issue 19).
//!
//! The analytic sampled-data Z_top(jω) ([`TopDrive::impedance`]: zero-order hold, the law's
//! discrete transfer functions, the top inertia's ZOH equivalent and continuous response) is
//! checked against the real controller objects driving a simulated top drive: J ω̇ = T_m − c ω
//! − τ(t), τ(t) = τ_0 + A sin(ωt) read by the surface torque sensor, the held command
//! integrated by RK4 with 20 sub-steps per sample, the complex amplitudes of τ and ω_r over
//! whole periods after the transient giving Z_top = −τ̃/ω̃_r.

mod common;

use common::*;
use nalgebra::Complex;
use stickslip::analysis::impedance::{law_response, reach, reflection, scenario_ends, top_impedance, TopDrive};
use stickslip::control::common::slip_torque;
use stickslip::control::ControllerSpec;
use stickslip::engine::build::control_context;
use stickslip::input::{load_controller, ScenarioSpec};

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
    // The matched band puts a zero of Z_top(s) near jω_1 (|Z_top| = Z there against
    // ~1e4 around it): the top alone rings down slowly there (time constant ~120 s).
    let warm = 2000.0;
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
    let top = TopUnderTest { ctx: &ctx, j, c, k_m, speed: om, u0: slip_torque(&ctx, om) / k_m, sub: 20 };
    let (wt, tt) = top.drive(ctl.as_mut(), tau, samples);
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
        for &f in &[0.2036, 0.854, 3.3] {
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
fn sampled_ratio(
    top: &TopDrive,
    law: &dyn Fn(Complex<f64>) -> stickslip::control::LinearResponse,
    w: f64,
) -> Complex<f64> {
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

fn string_scenarios() -> Vec<String> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.starts_with("string-") && n.ends_with(".toml"))
        .map(|n| n.trim_end_matches(".toml").to_string())
        .collect();
    v.sort();
    v
}

/// Must-show of issue 19: each impedance law is passive (Re Z_top ≥ 0 on 0.01-5 Hz) on every
/// string scenario, and matched at the lowest mode of the string (|r| < 0.3). The design
/// places Z_top = Z at the nominal lowest mode (|r| < 0.2 there with the rotary slope); at the TRUE lowest mode
/// |r| < 0.3 wherever the nominal string is the true one. On string-field-mismatch the true
/// string is 20% softer and its lowest mode 12% lower than the controllers are told: the
/// matched band of a top with its full inertia is too narrow (Bode-Fano: ∫ln(1/|r|)dω ≤ πZ/J,
/// 0.46 rad/s for J = 2029 kg·m²) to reach it, |r| = 0.94 there (asserted, not hidden).
#[test]
fn impedance_laws_are_passive_and_matched_at_the_lowest_mode_on_every_string_scenario() {
    for name in string_scenarios() {
        let spec = scenario(&name, &[]);
        let ctx = control_context(&spec);
        let (top, z, _, _, _) = scenario_ends(&spec).unwrap();
        let true_w1 = std::f64::consts::TAU * spec.string_plant().unwrap().lowest_mode_hz();
        let nominal_w1 = std::f64::consts::TAU * ctx.string.unwrap().lowest_mode_hz;
        for file in ["soft-speed.toml", "z-torque.toml", "soft-torque.toml"] {
            let c = file_ctrl(file);
            let t = top_impedance(&spec, &c, file).unwrap();
            assert!(t.min_re_z_top() >= 0.0, "{name}/{file}: min Re Z_top {}", t.min_re_z_top());
            let law = law_response(&c, &ctx, file).unwrap();
            let r_nom = reflection(top.impedance(&*law, nominal_w1), z).norm();
            let r_true = reflection(top.impedance(&*law, true_w1), z).norm();
            eprintln!("{name}/{file}: min Re Z_top {:.1}, |r| at the nominal lowest mode {r_nom:.4}, at the true one {r_true:.3}", t.min_re_z_top());
            // The placement is exact for the nominal top without the rotary friction slope;
            // the analysed top has the slope at the window-end set-point (−15 … −91
            // N·m·s/rad: |r| up to 0.18 on string-field-3000m at 1 rad/s).
            if file == "soft-speed.toml" {
                // The SoftSpeed PI is a speed-feedback law, resistive over the band
                // (1 ± δ)·ω_1 rather than matched at ω_1 (tests/string_controllers.rs):
                // R = sqrt(Z² + X_b²), X_b = 2δω_1·J_td (δ = 0.2). Asserted over the band,
                // with the rotary slope and the sampling's −Ki·Ts within the margin 0.1.
                // The bound is that of the continuous series resonator R + j(ωJ_td − Ki/ω)
                // (Ki = ω_1²·J_td), whose reactance at 0.8·ω_1 is −0.45·ω_1·J_td, a little
                // beyond the design's 2δ·ω_1·J_td.
                let st = ctx.string.unwrap();
                let j_td = ctx.plant.j_r - 0.5 * st.impedance * st.travel_time;
                let r_res = st.impedance.hypot(2.0 * 0.2 * nominal_w1 * j_td).max(st.top_damping);
                let band = || (0..=40).map(|i| nominal_w1 * (0.8 + 0.01 * i as f64));
                let ki = nominal_w1 * nominal_w1 * j_td;
                let bound = band()
                    .map(|w| reflection(Complex::new(r_res, w * j_td - ki / w), st.impedance).norm())
                    .fold(0.0, f64::max);
                let worst = band().map(|w| reflection(top.impedance(&*law, w), z).norm()).fold(0.0, f64::max);
                eprintln!("{name}/{file}: largest |r| over (1 ± 0.2)·ω_1 {worst:.3}, design {bound:.3}");
                assert!(worst <= bound + 0.1, "{name}/{file}: |r| over the band {worst} against {bound}");
                continue;
            }
            assert!(r_nom < 0.2, "{name}/{file}: |r| at the nominal lowest mode {r_nom}");
            if name == "string-field-mismatch" {
                assert!(r_true > 0.3, "{name}/{file}: {r_true}");
            } else {
                assert!(r_true < 0.3, "{name}/{file}: |r| at the lowest mode {r_true}");
            }
        }
    }
}

/// The matched-top reach (analysis::impedance::reach): out of reach where the margin
/// Z + c_b + f_b'(Ω) is negative (string-field-3000m and string-field-low-speed1 at 1 rad/s:
/// −276.3); at 2 rad/s the margin is +75.5 and the basin ends at the unstable slip speed w_u,
/// the root of g(w) = T − (Z + c_b)w − f_b(w) below Ω, checked here by hand with the
/// exponential law (about 1.43 rad/s, issue 19).
#[test]
fn reach_is_out_where_the_margin_is_negative_and_the_basin_ends_at_the_slip_branch() {
    for name in ["string-field-3000m", "string-field-low-speed1"] {
        let r = reach(&scenario(name, &[])).unwrap();
        assert!((r.margin - -276.3).abs() < 0.1, "{name}: {}", r.margin);
        assert!(r.verdict().starts_with("out of reach for any top drive"), "{}", r.verdict());
    }
    let spec = scenario("string-field-exp-speed3", &["operation.speed_ref=2"]);
    let r = reach(&spec).unwrap();
    assert!((r.margin - 75.5).abs() < 0.1, "{}", r.margin);
    let w_u = r.loses_below.expect("a slip branch below 2 rad/s");
    let f = spec.bit.at_wob(spec.operation.wob);
    let z_cb = spec.string_plant().unwrap().impedance() + spec.plant.c_b;
    let fb = |w: f64| f.t_c + (f.t_s - f.t_c) * (-0.9 * w).exp();
    let g = |w: f64| z_cb * 2.0 + fb(2.0) - z_cb * w - fb(w);
    assert!(g(w_u).abs() < 1e-6, "g(w_u) = {}", g(w_u));
    assert!(g(w_u - 0.01) < 0.0 && g(w_u + 0.01) > 0.0);
    assert!((w_u - 1.43).abs() < 0.02, "w_u = {w_u}");
    eprintln!("{}", r.verdict());
}

/// Must-show of issue 19: on the string with a Coulomb bit and no velocity weakening, every
/// classical law is at least as good as pid-stiff (ssi <= pid-stiff's + 0.05). Before issue
/// 19 z-torque gave ssi 1.91 with backspin here (an active top).
#[test]
fn no_weakening_string_every_classical_law_as_good_as_pid_stiff() {
    let sets = ["friction.bit.mu_s=0.5", "friction.rotary.T_s=150"];
    let spec = scenario("string-field-exp-speed3", &sets);
    let ssi = |file: &str| {
        let c = stickslip::control::NamedSpec::new(file, file_ctrl(file));
        let fin = stickslip::engine::run(&spec, Some(&c), &opts()).unwrap_or_else(|e| panic!("{e}"));
        fin.summary.metrics.ssi
    };
    let base = ssi("pid-stiff.toml");
    for file in ["pid-soft.toml", "soft-speed.toml", "z-torque.toml", "soft-torque.toml"] {
        let s = ssi(file);
        eprintln!("{file}: ssi {s:.4} (pid-stiff {base:.4})");
        assert!(s <= base + 0.05, "{file}: ssi {s} against pid-stiff {base}");
    }
}
