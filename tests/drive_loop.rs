//! The top drive's fast inner loop (issue 19, `[drive]`, src/sim/drive_loop.rs): the
//! must-shows on the undamped strings, the top impedance with the inner loop (passive,
//! matched at the lowest mode), the inner loop's sampled impedance against the time
//! domain, the apparent inertia, the energy input (the motor torque the drive applies)
//! and bad input.

mod common;

use common::*;
use nalgebra::Complex;
use stickslip::analysis::impedance::{top_impedance, InnerLoop};
use stickslip::control::ControllerSpec;
use stickslip::input::{load_controller, ScenarioSpec};
use stickslip::plant::drillstring::ix;
use stickslip::plant::HeldInput;
use stickslip::sim::drive_loop::DriveLoop;
use stickslip::sim::{PlantSolver, Stop};

const DRIVE_SCENARIOS: [&str; 4] = [
    "string-field-exp-speed3-drive",
    "string-field-mismatch-drive",
    "string-field-surface-noise-drive",
    "string-field-mud-damped-drive",
];

fn file_ctrl(name: &str) -> (String, ControllerSpec) {
    load_controller(&repo(&format!("controllers/{name}.toml"))).unwrap_or_else(|e| panic!("{e}"))
}

/// Must-show: on the undamped strings (and the mud-damped one) with the drive's inner loop,
/// z-torque and soft-speed suppress from rest (the bit never sticks in the window, ssi <= 0.1,
/// |tracking| <= 0.1 %).
/// Without the inner loop both stick (ssi 1.41-1.42: the start-up cycle persists; the same
/// scenarios without `[drive]`, reports/benchmark.md).
#[test]
fn z_torque_and_soft_speed_suppress_the_undamped_strings_with_the_drive_loop() {
    for sc in DRIVE_SCENARIOS {
        let spec = scenario(sc, &[]);
        assert!(spec.drive.is_some() && spec.string.is_some());
        for c in ["z-torque", "soft-speed"] {
            let (name, ctrl) = file_ctrl(c);
            let mut law = ctrl.build(&name);
            let out = stickslip::engine::simulate(&spec, law.as_mut(), &opts()).expect("run completes");
            let m = metrics_of(&out, &spec);
            println!("{sc} {c}: ssi {:.3e} sticks {} tracking {:.2e}", m.ssi, m.bit_sticks, m.tracking_error.unwrap());
            assert!(!m.bit_sticks && m.ssi <= 0.1, "{sc} {c}: ssi {} sticks {}", m.ssi, m.bit_sticks);
            assert!(m.tracking_error.unwrap().abs() <= 1e-3, "{sc} {c}: tracking {:?}", m.tracking_error);
            let end = out.trace.t.last().copied().unwrap();
            let bal = stickslip::metrics::energy_balance(&out.trace, (0.0, end)).relative;
            assert!(bal.abs() < 1e-8, "{sc} {c}: energy balance {bal}");
        }
    }
}

/// Must-show with the inner loop: every torque-feedback law is passive on 0.01-5 Hz and
/// |r| < 0.3 at the lowest mode (`stickslip impedance` on the drive scenarios).
#[test]
fn with_the_drive_loop_the_top_is_passive_and_matched_at_the_lowest_mode() {
    for sc in DRIVE_SCENARIOS {
        let spec = scenario(sc, &[]);
        for c in ["z-torque", "soft-speed", "soft-torque"] {
            let (name, ctrl) = file_ctrl(c);
            let t = top_impedance(&spec, &ctrl, &name).unwrap();
            let re_min = t.re_z_top.iter().copied().fold(f64::INFINITY, f64::min);
            let r1 = t.modes[0].reflection_top;
            println!("{sc} {c}: min Re Z_top {re_min:.1}, |r| modes 1-3 {:?}", &t.modes[..3]);
            assert!(re_min >= 0.0, "{sc} {c}: min Re Z_top {re_min}");
            assert!(r1 < 0.3, "{sc} {c}: |r| at the lowest mode {r1}");
        }
    }
}

/// The inner loop's sampled-data impedance ([`InnerLoop::impedance`]) against the time
/// domain: the linear top J_r ω̇ = T_m − c ω + d(t) under the drive law held over h, driven
/// by d = D·sin(ωt), integrated by RK4 at h/40; Z = D̂/Ŵ from the fundamentals after the
/// transient. Agreement to 1 % of |Z| at 0.2, 1 and 5 Hz.
#[test]
fn inner_loop_impedance_matches_the_time_domain() {
    let spec = scenario("string-field-exp-speed3-drive", &[]);
    let inner = InnerLoop::of(&spec).unwrap().expect("a drive");
    let (j, c, h) = (inner.top.inertia, inner.top.damping, inner.top.sample_time);
    let (kw, kt) = (inner.law.speed.re, inner.law.torque.re);
    for f in [0.2, 1.0, 5.0] {
        let om = std::f64::consts::TAU * f;
        let d = |t: f64| 100.0 * (om * t).sin();
        let sub = 40;
        let dt = h / sub as f64;
        let period = 1.0 / f;
        let warm = 20.0;
        let n_per = (period / h).round() as usize;
        let tail_periods = (10.0 / period).ceil().max(4.0) as usize;
        let n = (warm / h).round() as usize + tail_periods * n_per;
        let n_tail = tail_periods * n_per;
        let (mut w, mut t) = (0.0f64, 0.0f64);
        let (mut acc_w, mut acc_d) = (Complex::new(0.0, 0.0), Complex::new(0.0, 0.0));
        for k in 0..n {
            // The law on the deviations: T_m = −K_ω ω − K_τ τ_s with τ_s = −d.
            let tm = -kw * w + kt * d(t);
            for _ in 0..sub {
                let fdot = |t: f64, w: f64| (tm - c * w + d(t)) / j;
                let k1 = fdot(t, w);
                let k2 = fdot(t + dt / 2.0, w + dt / 2.0 * k1);
                let k3 = fdot(t + dt / 2.0, w + dt / 2.0 * k2);
                let k4 = fdot(t + dt, w + dt * k3);
                w += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
                t += dt;
                if k >= n - n_tail {
                    let e = Complex::new(0.0, -om * t).exp() * dt;
                    acc_w += e * w;
                    acc_d += e * d(t);
                }
            }
        }
        let measured = acc_d / acc_w;
        let analytic = inner.impedance(om);
        let err = (measured - analytic).norm() / analytic.norm();
        println!("{f} Hz: measured {measured:.2} analytic {analytic:.2} ideal {:.2} (rel {err:.2e})", {
            Complex::new(inner.apparent.damping, om * inner.apparent.inertia)
        });
        assert!(err < 0.01, "{f} Hz: measured {measured} analytic {analytic}");
        // And the inner loop stands for the apparent top jωJ_v + c_app: what the hold adds is
        // the negative resistance of its lag h/2 on the apparent inertia, −J_v·ω²·h/2 (30 N·m·s/rad
        // at 5 Hz), to 10 %, and no reactance beyond 1 % of |Z|.
        let res = inner.residual(om);
        let lag = inner.apparent.inertia * om * om * h / 2.0;
        println!("  residual {res:.3} against -J_v w^2 h/2 = {:.3}", -lag);
        assert!((res.re + lag).abs() <= 0.1 * lag, "{f} Hz residual {res}");
        assert!(res.im.abs() <= 0.01 * analytic.norm(), "{f} Hz residual {res}");
    }
}

/// The drive makes the top light, and the motor torque is the energy input: on
/// string-field-exp-speed3-drive without rotary friction, a held torque reference of 500 N·m
/// from rest for 0.1 s gives the top speed of the apparent plant (the same string with
/// J_r = J_v and no drive, under the held 500 N·m) to 2 %, about 15 times the speed without
/// the drive; and the input work the wrapped solver integrates equals
/// Σ T_m,j·(φ_r(t_j+1) − φ_r(t_j)) of the torques the drive applied (exact under the hold).
#[test]
fn apparent_inertia_and_the_motor_torque_is_the_energy_input() {
    let sets = ["friction.rotary.T_s=0", "friction.rotary.T_c=0"];
    let spec = scenario("string-field-exp-speed3-drive", &sets);
    let setup = stickslip::engine::build::sim_setup(&spec);
    let d = setup.drive.expect("a drive");
    let plain = |j_r: f64| {
        let mut s = setup.clone();
        s.drive = None;
        s.plant.j_r = j_r;
        s.string = s.string.map(|st| st.with_ends(&s.plant));
        stickslip::sim::solver_for(&s).0
    };
    let input = |t_m: f64| HeldInput { t_m, rotary: setup.rotary, bit: setup.bit.at_wob(setup.schedule.initial.wob) };
    // 500 N·m: the drive's first torque (J_r/J_v)·T_ref = 33 kN·m stays inside the 40 kN·m
    // rating (2 kN·m would saturate it: the drive then accelerates the full J_r at 40 kN·m).
    let t_ref = 500.0;
    let mut sol = DriveLoop::new(plain(d.inertia), d);
    sol.reset(0.0, 10.0, [0.0; stickslip::plant::NY], input(t_ref));
    let h = d.sample_time;
    let (mut work, mut phi) = (0.0, 0.0);
    for k in 1..=50 {
        let t_k = k as f64 * h;
        while sol.advance(t_k).unwrap() != Stop::Reached {}
        // At the return at t_k the torque applied over (t_(k-1), t_k] is still in force.
        let y = sol.state();
        work += sol.motor_torque() * (y[ix::PHI_R] - phi);
        phi = y[ix::PHI_R];
    }
    let w = sol.state()[ix::W_R];
    let speed_of = |mut s: stickslip::sim::AnySolver| {
        s.reset(0.0, 10.0, [0.0; stickslip::plant::NY], input(t_ref));
        while s.advance(0.1).unwrap() != Stop::Reached {}
        s.state()[ix::W_R]
    };
    let (w_apparent, w_heavy) = (speed_of(plain(d.apparent_inertia)), speed_of(plain(d.inertia)));
    println!("w(0.1 s): drive {w}, apparent plant {w_apparent}, without the drive {w_heavy}");
    // Measured 1.8 % apart: the pipe's half element J_e/2 = 1.55 kg·m² on node 0 is not the
    // drive's (it scales it by J_v/J_r), but is the plain apparent plant's, 5 % of J_v.
    assert!((w / w_apparent - 1.0).abs() < 0.02, "drive {w} against the apparent plant {w_apparent}");
    assert!(w > 10.0 * w_heavy, "drive {w} against the heavy top {w_heavy}");
    let e_in = sol.state()[ix::E_IN];
    println!("input work {e_in} J, Σ T_m Δφ {work} J");
    assert!((e_in - work).abs() <= 1e-9 * work.abs(), "input work {e_in} against {work}");
}

/// Bad input: each `[drive]` rule names its key (exit 2 on the CLI).
#[test]
fn bad_drive_input_names_the_key() {
    let path = repo("scenarios/string-field-exp-speed3.toml");
    for (set, key) in [
        ("drive.inertia=-1", "drive.inertia"),
        ("drive.inertia=3000", "drive.inertia"),
        ("drive.sample_time=0.003", "drive.sample_time"),
        ("drive.sample_time=0.1", "drive.sample_time"),
        ("drive.damping=-5", "drive.damping"),
        ("drive.gain=1", "drive.gain"),
    ] {
        let e = ScenarioSpec::load(&path, &[set.to_string()]).expect_err(set);
        assert!(e.to_string().contains(key), "{set}: {e}");
        let out = bin().args(["run", path.to_str().unwrap(), "--set", set]).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{set}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(key), "{set}");
    }
}

/// Must-show (issue 19 item 4): where the matched-top margin Z + c_b + f_b'(Ω) is negative
/// (string-field-3000m and string-field-low-speed1, both at 1 rad/s: −276.3 N·m·s/rad) the
/// benchmark's section says "out of reach for any top drive" and no classical law
/// suppresses; with the drive's inner loop (the best top drive here) z-torque still does not.
#[test]
fn out_of_reach_scenarios_say_so_and_nothing_classical_suppresses() {
    use stickslip::report::bench::{self, BenchConfig};
    let classical = ["pid-stiff", "pid-soft", "soft-speed", "z-torque", "soft-torque", "td-pi-field"];
    let names = ["string-field-3000m", "string-field-low-speed1"];
    let cfg = BenchConfig {
        scenarios: names.iter().map(|n| repo(&format!("scenarios/{n}.toml"))).collect(),
        controllers: classical.iter().map(|c| repo(&format!("controllers/{c}.toml"))).collect(),
        out: tmpdir("out-of-reach"),
        jobs: None,
    };
    let inputs = bench::load_inputs(&cfg).unwrap();
    let rep = bench::run_matrix(&inputs, None, &stickslip::engine::Silent).unwrap();
    let md = bench::benchmark_md(&rep);
    for n in names {
        let sec = md.split(&format!("\n## {n}\n")).nth(1).expect(n).split("\n## ").next().unwrap();
        assert!(sec.contains("out of reach for any top drive"), "{n}: {sec}");
        assert!(sec.contains("No controller suppresses stick-slip here."), "{n}: {sec}");
        assert!(rep.reach[n].margin < 0.0 && rep.reach[n].loses_below.is_none());
    }
    for r in rep.rows.iter().filter(|r| classical.contains(&r.controller.as_str())) {
        assert!(!r.suppressed(), "{} x {} suppresses", r.scenario, r.controller);
    }
    let spec = scenario("string-field-low-speed1", &["drive.sample_time=0.002"]);
    let (name, ctrl) = file_ctrl("z-torque");
    let mut law = ctrl.build(&name);
    let out = stickslip::engine::simulate(&spec, law.as_mut(), &opts()).expect("run completes");
    let m = metrics_of(&out, &spec);
    println!("string-field-low-speed1 with the drive loop, z-torque: ssi {} sticks {}", m.ssi, m.bit_sticks);
    assert!(!m.suppressed, "z-torque with the drive suppresses where the margin is negative: ssi {}", m.ssi);
}
