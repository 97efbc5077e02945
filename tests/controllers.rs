//! The classical controllers (`pid`, `soft-torque`, `soft-speed`, `z-torque`): each
//! law on its own against values derived here, bad controller files, and end-to-end
//! runs on laboratory and field stick-slip scenarios (which controllers suppress).

mod common;

use common::lab_context;
use nalgebra::{Complex, Matrix3, Vector3};
use stickslip::control::pid::{Pid, PidSpec};
use stickslip::control::soft_speed::SoftSpeedSpec;
use stickslip::control::soft_torque::{SoftTorque, SoftTorqueSpec};
use stickslip::control::z_torque::{ZTorque, ZTorqueSpec};
use stickslip::control::NamedSpec;
use stickslip::control::{ControlContext, Controller, ControllerSpec, Measurement, Tick};
use stickslip::engine as runner;
use stickslip::input::{controller_from_toml_str, load_controller, ScenarioSpec};
use stickslip::plant::PlantParams;
use stickslip::sim::LoopOptions;

const TS: f64 = 0.01;

fn ctx(plant: PlantParams, speed_ref: f64) -> ControlContext {
    lab_context(plant, TS, speed_ref)
}

fn meas(w: f64, surface_torque: f64, motor_torque: f64) -> Measurement {
    Measurement { surface_speed: w, surface_angle: 0.0, surface_torque, motor_torque, wob: 100.0, bit_speed: None }
}

fn tick(k: u64, r: f64) -> Tick {
    Tick { k, t: k as f64 * TS, speed_ref: Some(r) }
}

/// First-order plant J dw/dt = k_m u - c w - t_load under zero-order hold, solved
/// exactly; the controller sees w and the applied torque. Returns the speed trace.
fn first_order_loop(
    c: &mut dyn Controller,
    cx: &ControlContext,
    j: f64,
    damp: f64,
    t_load: f64,
    r: f64,
    n: u64,
) -> (Vec<f64>, Vec<f64>) {
    c.reset(cx).unwrap();
    let (mut w, mut u_prev) = (0.0, 0.0);
    let (mut ws, mut us) = (Vec::new(), Vec::new());
    let decay = (-damp * TS / j).exp();
    for k in 0..n {
        let u = c.update(tick(k, r), &meas(w, 0.0, cx.plant.k_m * u_prev)).u;
        let w_ss = (cx.plant.k_m * u - t_load) / damp;
        w = w_ss + (w - w_ss) * decay;
        u_prev = u;
        ws.push(w);
        us.push(u);
    }
    (ws, us)
}

fn pid(spec: PidSpec) -> Pid {
    Pid::new("pid", spec)
}

fn manual(kp: f64, ki: f64, kd: f64) -> PidSpec {
    PidSpec { kp: Some(kp), ki: Some(ki), kd: Some(kd), feed_forward: Some(false), ..PidSpec::default() }
}

// ------------------------------------------------------------------------------ PID

#[test]
fn pid_integral_action_removes_a_constant_error() {
    let cx = ctx(PlantParams::laboratory(), 3.0);
    let (j, damp, t_load, r) = (1.0, 0.5, 2.0, 3.0);
    // PI: closed loop s^2 + (c + Kp) s + Ki = s^2 + 2.5 s + 1, poles -0.5, -2: settled after 60 s.
    let (ws, _) = first_order_loop(&mut pid(manual(2.0, 1.0, 0.0)), &cx, j, damp, t_load, r, 6000);
    let w_end = *ws.last().unwrap();
    assert!((w_end - r).abs() < 1e-6, "PI leaves error {}", r - w_end);
    // P only: 0 = Kp e - c (r - e) - T_L  =>  e = (c r + T_L)/(Kp + c) = 3.5/2.5 = 1.4.
    let (ws, _) = first_order_loop(&mut pid(manual(2.0, 0.0, 0.0)), &cx, j, damp, t_load, r, 6000);
    let e = r - ws.last().unwrap();
    assert!((e - 1.4).abs() < 1e-6, "P-only error {e}, expected 1.4");
}

#[test]
fn pid_anti_windup_limits_overshoot_after_saturation() {
    let mut cx = ctx(PlantParams::laboratory(), 10.0);
    cx.u_range = (0.0, 2.0);
    // Plant dw/dt = u - 0.1 w: reaching w = 10 needs u = 1, the drive saturates at 2 for ~7 s.
    let run = |aw: bool| {
        let spec = PidSpec { anti_windup: Some(aw), ..manual(1.0, 0.5, 0.0) };
        let (ws, us) = first_order_loop(&mut pid(spec), &cx, 1.0, 0.1, 0.0, 10.0, 12000);
        assert!(us.iter().all(|&u| (0.0..=2.0).contains(&u)), "output leaves u_range");
        assert!((ws.last().unwrap() - 10.0).abs() < 1e-3, "does not settle: {}", ws.last().unwrap());
        ws.iter().fold(f64::MIN, |a, &b| a.max(b)) - 10.0
    };
    let (with, without) = (run(true), run(false));
    println!("overshoot after saturation: with anti-windup {with:.4}, without {without:.4} rad/s");
    // Linear (unsaturated) loop s^2 + 1.1 s + 0.5 has damping 0.78; the windup adds a lot.
    assert!(without > 2.0, "windup overshoot only {without}");
    assert!(with < 0.25 * without && with < 1.0, "anti-windup overshoot {with} vs {without}");
}

#[test]
fn pid_derivative_is_filtered_on_the_measurement() {
    let cx = ctx(PlantParams::laboratory(), 0.0);
    let (kd, tf) = (2.0, 0.1);
    let a = (-TS / tf).exp();
    let mut c = pid(PidSpec { filter_time: Some(tf), ..manual(0.0, 0.0, kd) });
    c.reset(&cx).unwrap();
    // Step of 1 rad/s in the measured speed at k = 5: u = -Kd (1 - a)/Ts at the step,
    // then decays by a per sample.
    let mut us = Vec::new();
    for k in 0..20 {
        let w = if k >= 5 { 1.0 } else { 0.0 };
        us.push(c.update(tick(k, 0.0), &meas(w, 0.0, 0.0)).u);
    }
    assert!(us[..5].iter().all(|&u| u == 0.0));
    let first = -kd * (1.0 - a) / TS;
    assert!((us[5] - first).abs() < 1e-12 * first.abs(), "{} vs {first}", us[5]);
    for k in 6..20 {
        assert!((us[k] / us[k - 1] - a).abs() < 1e-12, "ratio {} vs {a}", us[k] / us[k - 1]);
    }
    // A ramp of slope 0.3 rad/s^2 gives u -> -Kd·0.3 exactly in steady state.
    c.reset(&cx).unwrap();
    let mut u = 0.0;
    for k in 0..2000 {
        u = c.update(tick(k, 0.0), &meas(0.3 * k as f64 * TS, 0.0, 0.0)).u;
    }
    assert!((u + kd * 0.3).abs() < 1e-9, "ramp response {u}");
    // No derivative kick on a reference step: with Kp = 1, u jumps by exactly Kp·Δr.
    let mut c = pid(PidSpec { filter_time: Some(tf), ..manual(1.0, 0.0, kd) });
    c.reset(&cx).unwrap();
    let u0 = c.update(tick(0, 2.0), &meas(2.0, 0.0, 0.0)).u;
    let u1 = c.update(tick(1, 2.5), &meas(2.0, 0.0, 0.0)).u;
    assert!((u1 - u0 - 0.5).abs() < 1e-12, "reference step changed u by {}", u1 - u0);
}

#[test]
fn pid_default_gains_scale_with_the_plant() {
    for plant in [PlantParams::laboratory(), PlantParams::field_remark2()] {
        let cx = ctx(plant, 5.0);
        let core = PidSpec { bandwidth: Some(10.0), ..PidSpec::default() }.core(&cx);
        let wt = (plant.k * (plant.j_r + plant.j_b) / (plant.j_r * plant.j_b)).sqrt();
        let wc = 10.0 * wt;
        assert!((core.kp - wc * (plant.j_r + plant.j_b)).abs() < 1e-9 * core.kp);
        assert!((core.ki - core.kp * wc / 4.0).abs() < 1e-9 * core.ki);
        assert!((core.kd - 0.1 * core.kp / wc).abs() < 1e-9 * core.kd);
        // Feed-forward: with w = r and zero integral, u = (c_r + c_b) r + T_c,r + T_c,b.
        let mut c = pid(PidSpec { bandwidth: Some(10.0), ..PidSpec::default() });
        c.reset(&cx).unwrap();
        let u = c.update(tick(0, 5.0), &meas(5.0, 0.0, 0.0)).u;
        let ff = (plant.c_r + plant.c_b) * 5.0 + 0.05 + 5.0;
        assert!((u - ff).abs() < 1e-9 * ff, "{u} vs {ff}");
    }
}

// ---------------------------------------------------------------------- soft-torque

/// Least-squares amplitude of y ≈ a sin(w t) + b cos(w t) + c.
fn amplitude(ts: &[f64], ys: &[f64], w: f64) -> f64 {
    let (mut m, mut v) = (Matrix3::zeros(), Vector3::zeros());
    for (&t, &y) in ts.iter().zip(ys) {
        let row = Vector3::new((w * t).sin(), (w * t).cos(), 1.0);
        m += row * row.transpose();
        v += row * y;
    }
    let p = m.lu().solve(&v).unwrap();
    p[0].hypot(p[1])
}

/// |H(e^{jωTs})| of the documented design: the analog band-pass
/// 2ζω0 s/(s² + 2ζω0 s + ω0²) at s = K (1 − z⁻¹)/(1 + z⁻¹), K = ω0/tan(ω0 Ts/2).
fn bandpass_gain(w0: f64, zeta: f64, w: f64) -> f64 {
    let kw = w0 / (w0 * TS / 2.0).tan();
    let zinv = Complex::new(0.0, -w * TS).exp();
    let one = Complex::new(1.0, 0.0);
    let s = (one - zinv) / (one + zinv) * kw;
    let h = s * (2.0 * zeta * w0) / (s * s + s * (2.0 * zeta * w0) + w0 * w0);
    h.norm()
}

#[test]
fn soft_torque_filter_has_the_designed_gain() {
    let plant = PlantParams::laboratory();
    let wt = (plant.k * (plant.j_r + plant.j_b) / (plant.j_r * plant.j_b)).sqrt();
    let z = (plant.k * plant.j_b).sqrt();
    let cx = ctx(plant, 5.0);
    // Designed: unit gain at the torsional frequency (pre-warped Tustin: exact).
    assert!((bandpass_gain(wt, 1.0, wt) - 1.0).abs() < 1e-12);
    for (w, spec) in [
        (wt, SoftTorqueSpec::default()),
        (3.0 * wt, SoftTorqueSpec::default()),
        (0.2 * wt, SoftTorqueSpec::default()),
        (wt, SoftTorqueSpec { filter_damping: Some(0.3), center: Some(1.5), ..SoftTorqueSpec::default() }),
    ] {
        let (w0, zeta) = (spec.center.unwrap_or(1.0) * wt, spec.filter_damping.unwrap_or(1.0));
        let mut c = SoftTorque::new("st", spec);
        c.reset(&cx).unwrap();
        let r = c.impedance().unwrap();
        assert!((r - 2.0 * z).abs() < 1e-12 * r, "R = {r}, expected 2 sqrt(k J_b)");
        let (amp_in, n) = (0.7, 40000u64);
        let (mut ts, mut ys) = (Vec::new(), Vec::new());
        for k in 0..n {
            let t = k as f64 * TS;
            c.update(tick(k, 5.0), &meas(5.0, 5.0 + amp_in * (w * t).sin(), 5.0));
            if k >= n / 2 {
                ts.push(t);
                ys.push((5.0 - c.setpoint()) * r);
            }
        }
        let measured = amplitude(&ts, &ys, w) / amp_in;
        let expected = bandpass_gain(w0, zeta, w);
        println!("soft-torque filter at {w:.4} rad/s: measured {measured:.6}, |H| = {expected:.6}");
        assert!((measured - expected).abs() < 1e-6, "gain {measured} vs {expected}");
    }
    // Analog value at 3 ω_t for ζ_f = 1: 6/sqrt(64 + 36) = 0.6; the sampled filter is close.
    assert!((bandpass_gain(wt, 1.0, 3.0 * wt) - 0.6).abs() < 1e-3);
}

// ----------------------------------------------------------------------- soft-speed

#[test]
fn soft_speed_gains_follow_the_impedance_rule() {
    // Defaults (robust to a J_r error): impedance 3, frequency 0.6·ω_p,
    // J_c = 0.5·J_r, T_f = 2·Ts.
    for plant in [PlantParams::laboratory(), PlantParams::field_remark2()] {
        let cx = ctx(plant, 5.0);
        let g = SoftSpeedSpec::default().gains(&cx);
        let zeta = (plant.k * plant.j_b).sqrt();
        let ws2 = 0.36 * plant.k / plant.j_b;
        let j_td = 0.5 * plant.j_r;
        let kp = (3.0 * zeta - plant.c_r).max(0.0);
        assert!((g.kp - kp).abs() <= 1e-9 * kp.max(1e-9), "Kp {} vs {kp}", g.kp);
        assert!((g.ki - ws2 * j_td).abs() < 1e-9 * g.ki, "Ki {} vs {}", g.ki, ws2 * j_td);
        assert!((g.j_c - 0.5 * plant.j_r).abs() < 1e-12 * plant.j_r);
        assert!((g.omega_s - 0.6 * (plant.k / plant.j_b).sqrt()).abs() < 1e-12);
        assert_eq!(g.filter_time, 2.0 * TS);
        // The top impedance j w J_td + (c_r + Kp) + Ki/(j w) is real at w_s.
        let w = g.omega_s;
        assert!((w * (plant.j_r - g.j_c) - g.ki / w).abs() < 1e-9 * g.ki / w);
        println!("soft-speed on J_r = {}: Kp = {:.6}, Ki = {:.6}, zeta = {:.6}", plant.j_r, g.kp, g.ki, zeta);
    }
    // Laboratory: c_r = 0.18 > 3 sqrt(k J_b) = 0.1445, so the rule gives Kp = 0;
    // field: 3·sqrt(473·374) − 425 = 836.8.
    let lab = SoftSpeedSpec::default().gains(&ctx(PlantParams::laboratory(), 5.0));
    assert_eq!(lab.kp, 0.0);
    let field = SoftSpeedSpec::default().gains(&ctx(PlantParams::field_remark2(), 5.0));
    assert!((field.kp - (3.0 * (473.0f64 * 374.0).sqrt() - 425.0)).abs() < 1e-9);
    // At constant speed on the reference the command is the slip torque (feed-forward).
    let cx = ctx(PlantParams::laboratory(), 5.0);
    let mut c = ControllerSpec::SoftSpeed(SoftSpeedSpec::default()).build("ss");
    c.reset(&cx).unwrap();
    for k in 0..3 {
        let u = c.update(tick(k, 5.0), &meas(5.0, 5.0, 7.0)).u;
        let ff = (0.18 + 0.03) * 5.0 + 0.05 + 5.0;
        assert!((u - ff).abs() < 1e-12, "u = {u}, slip torque {ff}");
    }
}

// ------------------------------------------------------------------------ z-torque

#[test]
fn z_torque_estimates_pipe_torque_on_a_ramp() {
    let plant = PlantParams::laboratory();
    let cx = ctx(plant, 5.0);
    let (w0, slope, t_m) = (2.0, 0.4, 3.0);
    // (damping subtraction, inertia fraction of the estimate; None = default 0.5)
    for (sub, frac) in [(0.0, None), (1.0, None), (0.0, Some(1.0)), (1.0, Some(1.0))] {
        let spec = ZTorqueSpec { damping_subtraction: Some(sub), inertia_estimate: frac, ..ZTorqueSpec::default() };
        let j_est = frac.unwrap_or(0.5) * plant.j_r;
        let mut c = ZTorque::new("zt", spec);
        c.reset(&cx).unwrap();
        for k in 0..3000u64 {
            let w = w0 + slope * k as f64 * TS;
            c.update(tick(k, 5.0), &meas(w, 0.0, t_m));
            if k >= 1 {
                // Interval means: acceleration = slope, speed = w - slope·Ts/2.
                let expected = t_m - j_est * slope - sub * plant.c_r * (w - 0.5 * slope * TS);
                assert!(
                    (c.raw_pipe_torque() - expected).abs() < 1e-9,
                    "k = {k}: {} vs {expected}",
                    c.raw_pipe_torque()
                );
            }
        }
        if sub == 0.0 {
            // Constant estimate T_m − J_est·slope: the low-pass output converges to it.
            let expected = t_m - j_est * slope;
            assert!((c.pipe_torque() - expected).abs() < 1e-9, "{} vs {expected}", c.pipe_torque());
        }
    }
}

// ----------------------------------------------------------------------- bad input

fn bad(text: &str) -> stickslip::error::InputError {
    controller_from_toml_str(text, "controllers/bad.toml").expect_err(text)
}

#[test]
fn unknown_kind_lists_the_known_kinds() {
    let e = bad("kind = \"pdi\"\nkp = 1.0\n");
    let msg = e.to_string();
    assert_eq!(e.key.as_deref(), Some("kind"));
    for k in ["open-loop", "pid", "soft-torque", "soft-speed", "z-torque"] {
        assert!(msg.contains(k), "{msg} lacks {k}");
    }
}

#[test]
fn wrong_gains_are_rejected_with_the_key_named() {
    let cases = [
        ("kind = \"pid\"\nkp = -1.0\n", "kp"),
        ("kind = \"pid\"\nki = nan\n", "ki"),
        ("kind = \"pid\"\nkd = -0.1\n", "kd"),
        ("kind = \"pid\"\nbandwidth = inf\n", "bandwidth"),
        ("kind = \"pid\"\ntracking_time = 0.0\n", "tracking_time"),
        ("kind = \"pid\"\nkq = 1.0\n", "kq"),
        ("kind = \"soft-torque\"\nimpedance = -2.0\n", "impedance"),
        ("kind = \"soft-torque\"\nkp = -inf\n", "kp"),
        ("kind = \"soft-speed\"\ninertia_compensation = 1.5\n", "inertia_compensation"),
        ("kind = \"soft-speed\"\nki = -3.0\n", "ki"),
        ("kind = \"soft-speed\"\nimpedance = nan\n", "impedance"),
        ("kind = \"z-torque\"\ngain = -0.25\n", "gain"),
        ("kind = \"z-torque\"\ngain = inf\n", "gain"),
        ("kind = \"z-torque\"\ndamping_subtraction = 2.0\n", "damping_subtraction"),
        ("kind = \"z-torque\"\ninertia_estimate = 1.5\n", "inertia_estimate"),
    ];
    for (text, key) in cases {
        let e = bad(text);
        assert_eq!(e.key.as_deref(), Some(key), "{text}: {e}");
        assert!(e.to_string().contains(key), "{e}");
    }
}

#[test]
fn controller_files_load_and_need_a_speed_reference() {
    for (f, kind) in [
        ("pid-stiff", "pid"),
        ("pid-soft", "pid"),
        ("soft-torque", "soft-torque"),
        ("soft-speed", "soft-speed"),
        ("z-torque", "z-torque"),
    ] {
        let (stem, spec) = load_controller(std::path::Path::new(&format!("controllers/{f}.toml"))).unwrap();
        assert_eq!(stem, f);
        assert_eq!(spec.kind(), kind);
        assert!(spec.requires().speed_ref);
        // A scenario without operation.speed_ref is refused, naming the key.
        let s = lab_spec(None);
        let e = runner::run(&s, Some(&NamedSpec { name: f.into(), spec }), &LoopOptions::default()).unwrap_err();
        assert!(e.to_string().contains("operation.speed_ref"), "{e}");
    }
}

// ---------------------------------------------------------------------- end to end

/// paper-fig3-u7.4 (laboratory set (10), Coulomb friction, open loop sticks) at
/// Ts = 0.01 s, with an optional speed reference: the repository's scenario file.
fn lab_spec(speed_ref: Option<f64>) -> ScenarioSpec {
    let mut sets = vec!["sim.sample_time=0.01".to_string()];
    if let Some(r) = speed_ref {
        sets.push(format!("operation.speed_ref={r}"));
    }
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper-fig3-u7.4.toml");
    ScenarioSpec::load(&path, &sets).unwrap()
}

/// Field set of the paper's Remark 2 (J_r = 2122, J_b = 374, k = 473, c = 100,
/// c_r = 425, c_b = 20, T_c,r = 150, T_s,r = 400, gamma = 0.9, exponential law (15) at
/// both ends); R_b, mu_s, mu_c are not restated there: those of (10) are assumed.
fn field_spec(speed_ref: f64, wob: f64) -> ScenarioSpec {
    ScenarioSpec::from_toml_str(&field_text(speed_ref, wob), "field.toml", &[]).unwrap()
}

fn field_text(speed_ref: f64, wob: f64) -> String {
    format!(
        concat!(
            "name = \"field-speed-ref\"\n[sim]\nduration = 300.0\nsample_time = 0.01\nwindow = [200.0, 300.0]\n",
            common::field_tables!(),
            "[operation]\nwob = {wob}\nspeed_ref = {speed_ref}\n[controller]\nkind = \"open-loop\"\nu = 0.0\n"
        ),
        wob = wob,
        speed_ref = speed_ref
    )
}

const CONTROLLERS: [&str; 5] = ["pid-stiff", "pid-soft", "soft-torque", "soft-speed", "z-torque"];

/// Runs every controller file on a scenario; returns (name, suppressed) and prints a table.
fn matrix(label: &str, spec: &ScenarioSpec) -> Vec<(String, bool)> {
    let mut out = Vec::new();
    for f in CONTROLLERS {
        let (name, cs) = load_controller(std::path::Path::new(&format!("controllers/{f}.toml"))).unwrap();
        let fin = runner::run(spec, Some(&NamedSpec { name: name.clone(), spec: cs }), &LoopOptions::default())
            .unwrap_or_else(|e| panic!("{label} / {f}: {e}"));
        let m = &fin.summary.metrics;
        println!(
            "{label:28} {name:12} suppressed={:5} bit_sticks={:5} ssi={:8.4} stick_fraction={:.3} w_b=[{:.3}, {:.3}] mean={:.3}",
            m.suppressed, m.bit_sticks, m.ssi, m.stick_fraction, m.bit_speed_min, m.bit_speed_max, m.bit_speed_mean
        );
        out.push((name, m.suppressed));
    }
    out
}

/// The stiff PID leaves stick-slip; the absorbers named in `winners` remove it, the
/// other absorbers do not (the verdicts measured with the shipped defaults).
fn assert_absorbers_win(label: &str, rows: &[(String, bool)], winners: &[&str]) {
    for (name, suppressed) in rows {
        match name.as_str() {
            "pid-stiff" => assert!(!suppressed, "{label}: the stiff PID suppressed stick-slip"),
            "soft-torque" | "soft-speed" | "z-torque" => {
                let want = winners.contains(&name.as_str());
                assert_eq!(*suppressed, want, "{label}: {name} suppressed = {suppressed}, measured {want}")
            }
            _ => {}
        }
    }
}

const ALL_ABSORBERS: &[&str] = &["soft-torque", "soft-speed", "z-torque"];

fn suppressed(rows: &[(String, bool)], name: &str) -> bool {
    rows.iter().find(|r| r.0 == name).unwrap().1
}

#[test]
fn lab_speed_5_absorbers_suppress_stiff_pid_does_not() {
    let rows = matrix("lab Ω=5", &lab_spec(Some(5.0)));
    // z-torque with the J_r-robust defaults (J_est = 0.5·J_r) sticks here (issue 10).
    assert_absorbers_win("lab Ω=5", &rows, &["soft-torque", "soft-speed"]);
    assert!(!suppressed(&rows, "pid-soft"));
}

#[test]
fn lab_speed_3_absorbers_suppress_stiff_pid_does_not() {
    let rows = matrix("lab Ω=3", &lab_spec(Some(3.0)));
    // soft-speed and z-torque needed the J_r-fragile inertia compensation (0.9·J_r,
    // resp. the full J_r) here; with the robust defaults they stick (issue 10).
    assert_absorbers_win("lab Ω=3", &rows, &["soft-torque"]);
    assert!(!suppressed(&rows, "pid-soft"));
}

#[test]
fn lab_speed_8_absorbers_suppress_stiff_pid_does_not() {
    let rows = matrix("lab Ω=8", &lab_spec(Some(8.0)));
    assert_absorbers_win("lab Ω=8", &rows, ALL_ABSORBERS);
    assert!(!suppressed(&rows, "pid-soft"));
}

#[test]
fn field_speed_3_wob_50k_absorbers_suppress_stiff_pid_does_not() {
    let rows = matrix("field Ω=3 Wob=50kN", &field_spec(3.0, 50_000.0));
    assert_absorbers_win("field Ω=3 Wob=50kN", &rows, ALL_ABSORBERS);
    assert!(!suppressed(&rows, "pid-soft"));
}

#[test]
fn field_speed_5_wob_100k_absorbers_suppress_stiff_pid_does_not() {
    let rows = matrix("field Ω=5 Wob=100kN", &field_spec(5.0, 100_000.0));
    assert_absorbers_win("field Ω=5 Wob=100kN", &rows, ALL_ABSORBERS);
}

/// At 2 rad/s the exponential (Stribeck) bit law has slope −(T_s − T_c)·γ·e^{−γΩ} ≈
/// −223 N·m·s/rad against c_b = 20: of the five controllers only soft-speed with the
/// issue-10 defaults (ω_s = 0.6·ω_p, J_c = 0.5·J_r) suppresses from rest.
#[test]
fn field_speed_2_wob_50k_only_soft_speed_suppresses() {
    let rows = matrix("field Ω=2 Wob=50kN", &field_spec(2.0, 50_000.0));
    for (name, s) in &rows {
        assert_eq!(*s, name == "soft-speed", "field Ω=2: {name} suppressed = {s}");
    }
}

// ------------------------------------------------- table-inertia mismatch (issue 10)

/// Runs `controller` on `scenario` with `sets`; the run must complete, every speed
/// of the trace be finite and below 10x the set-point, and the motor torque below
/// 10x the slip torque at the set-point. Returns whether stick-slip was suppressed.
fn robust_run(scenario: &str, controller: &str, sets: &[String]) -> bool {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let spec = ScenarioSpec::load(&root.join("scenarios").join(scenario), sets).unwrap();
    let (name, cs) = load_controller(&root.join("controllers").join(controller)).unwrap();
    let label = format!("{scenario} {sets:?} / {name}");
    let fin = runner::run(&spec, Some(&NamedSpec { name, spec: cs }), &LoopOptions::default())
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    let tr = &fin.output.trace;
    let w_ref = spec.operation.speed_ref.unwrap();
    let w_max =
        tr.w_r.iter().chain(&tr.w_b).fold(0.0_f64, |a, w| if w.is_finite() { a.max(w.abs()) } else { f64::INFINITY });
    assert!(w_max < 10.0 * w_ref, "{label}: speed reached {w_max} rad/s");
    let m = &fin.summary.metrics;
    // The holding torque at the set-point is below T_s,r + T_s,b + (c_r + c_b)·Ω.
    let hold = spec.rotary.t_s + spec.bit_friction_at(0.0).t_s + (spec.plant.c_r + spec.plant.c_b) * w_ref;
    assert!(m.torque_peak < 10.0 * hold, "{label}: torque peak {} N·m", m.torque_peak);
    println!(
        "{label:70} suppressed={} ssi={:.3e} bit_sticks={} torque_peak={:.4} w_max={w_max:.3}",
        m.suppressed, m.ssi, m.bit_sticks, m.torque_peak
    );
    m.suppressed
}

/// Nominal J_r = true/1.2 and true/0.8 (the truth 20% above / below the model), and
/// the case (true J_r = 1900 against the nominal 2122 of the Remark 2 set).
fn mismatch_cases(scenario: &str, j_r: f64) -> Vec<Vec<String>> {
    let mut v = vec![vec![], vec![format!("nominal.J_r={}", j_r / 1.2)], vec![format!("nominal.J_r={}", j_r / 0.8)]];
    if scenario.starts_with("field") {
        v.push(vec!["plant.J_r=1900".into(), format!("nominal.J_r={j_r}")]);
    }
    v
}

fn assert_robust(controller: &str) {
    for (scenario, j_r) in [("field-exp-speed3.toml", 2122.0), ("lab-exp-speed12.toml", 0.518)] {
        for sets in mismatch_cases(scenario, j_r) {
            // Measured with the defaults: every case suppresses (stick-slip from rest
            // in open loop on both scenarios).
            assert!(robust_run(scenario, controller, &sets), "{scenario} {sets:?} / {controller}: not suppressed");
        }
    }
}

#[test]
fn soft_speed_is_stable_and_suppresses_with_j_r_off_by_20_percent() {
    assert_robust("soft-speed.toml");
}

#[test]
fn z_torque_is_stable_and_suppresses_with_j_r_off_by_20_percent() {
    assert_robust("z-torque.toml");
}
