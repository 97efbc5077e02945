//! SoftSpeed and Z-Torque on the n-element string: the impedance-matched designs absorb
//! the torsional waves at the top and hold the slip equilibrium where the physics allows.
//!
//! # The linearised closed loop (independent of the event solver)
//! With both ends slipping, the string is linear plus the slopes of the friction laws at
//! the operating speed Ω (extra damping f'(Ω) at node 0 and node N, negative for
//! velocity-weakening laws) and constant torques f(Ω) − f'(Ω)·Ω. The chain's linear
//! matrix A ([`Chain::linear_matrix`], twist coordinates) is discretised with the
//! input held over each sample (zero-order hold, as the loop applies it):
//! x_{k+1} = Φ x_k + Γ_u u_k + Γ_c with [Φ Γ_u Γ_c] from the exponential of the augmented
//! matrix [[A, b_u, b_c], [0, 0, 0], [0, 0, 0]]·Ts. The real controller object is driven
//! by this model. Two runs from the equilibrium and from the equilibrium plus a small
//! twist perturbation differ by the homogeneous response of the closed loop, so the
//! decay (or growth) rate of their difference, in the energy norm, is the closed loop's
//! slowest rate on this linearisation.
//!
//! # The absorbing top, analytically
//! A uniform pipe carries waves w = f(t − x/c) + g(t + x/c) with torque τ = Z·(f − g)
//! (Z = J_p·sqrt(G·rho)). A top end with impedance Z_top (torque per speed, τ = Z_top·w
//! at the top) reflects an up-going wave with r = (Z_top − Z)/(Z_top + Z). When the top
//! absorbs (r = 0) the bit sees a semi-infinite pipe, i.e. a damper Z, and its
//! linearised equation is J_b·ẇ = −(Z + c_b + f_b'(Ω))·w: stable exactly when
//! Z + c_b + f_b'(Ω) > 0. With the exponential law f_b = T_c + (T_s − T_c)·e^{−γ|w|},
//! f_b'(Ω) = −γ(T_s − T_c)·e^{−γΩ}.

mod common;

use common::*;
use nalgebra::Complex;
use nalgebra::{DMatrix, DVector};
use stickslip::control::common::slip_torque;
use stickslip::control::{ControlContext, Controller, ControllerSpec, Measurement, NamedSpec, Tick};
use stickslip::engine::build::control_context;
use stickslip::input::{load_controller, ScenarioSpec};
use stickslip::plant::string::{Chain, StringParams};
use stickslip::sim::LoopOptions;

/// The linearised string of a scenario at its operating speed, discretised (ZOH).
struct LinearLoop {
    phi: DMatrix<f64>,
    gamma_u: DVector<f64>,
    gamma_c: DVector<f64>,
    /// Equilibrium state (twists, speeds) at Ω.
    x_eq: DVector<f64>,
    /// Energy weights (k_e per twist, m_i per speed).
    weights: DVector<f64>,
    k_e: f64,
    k_m: f64,
    ne: usize,
    ts: f64,
    omega: f64,
    wob: f64,
}

impl LinearLoop {
    fn new(spec: &ScenarioSpec) -> Self {
        let sp: StringParams = spec.string_plant().expect("a string scenario");
        let chain = sp.chain();
        let omega = spec.operation.speed_ref.expect("speed_ref");
        let bit = spec.bit.at_wob(spec.operation.wob);
        let rot = spec.rotary;
        let (sr, sb) = (rot.slip_slope(omega), bit.slip_slope(omega));
        let a = chain.linear_matrix(sr, sb);
        let n = chain.nodes();
        let ne = n - 1;
        let dim = ne + n;
        let mut aug = DMatrix::zeros(dim + 2, dim + 2);
        aug.view_mut((0, 0), (dim, dim)).copy_from(&a);
        aug[(ne, dim)] = sp.k_m / chain.m[0];
        // Constant part of the linearised bit friction: f(Ω) − f'(Ω)·Ω. At the top, the
        // constant torque is chosen so that the controller's own feed-forward (the nominal
        // slip torque) holds the equilibrium exactly: a controller started there (integral
        // 0, filters at rest) stays there, and a perturbed start is the homogeneous response.
        let load: f64 = (1..n).map(|i| chain.d[i] * omega).sum::<f64>() + bit.slip(omega);
        let u_ff = slip_torque(&control_context(spec), omega) / sp.k_m;
        // m_0 ẇ_0 = k_m u − (d_0 + s_r) w_0 − τ_e0 + C = 0 at w_0 = Ω, u = u_ff, τ_e0 = load.
        let top_constant = (chain.d[0] + sr) * omega + load - sp.k_m * u_ff;
        aug[(ne, dim + 1)] = top_constant / chain.m[0];
        aug[(dim - 1, dim + 1)] = -(bit.slip(omega) - sb * omega) / chain.m[n - 1];
        let ts = spec.sim.sample_time;
        let e = (aug * ts).exp();
        let phi = e.view((0, 0), (dim, dim)).into_owned();
        let gamma_u = e.view((0, dim), (dim, 1)).column(0).into_owned();
        let gamma_c = e.view((0, dim + 1), (dim, 1)).column(0).into_owned();
        // Equilibrium: all nodes at Ω; element j carries the load of every node below it.
        let mut x_eq = DVector::zeros(dim);
        for j in 0..ne {
            let below: f64 = (j + 1..n).map(|i| chain.d[i] * omega).sum::<f64>() + bit.slip(omega);
            x_eq[j] = below / chain.k[0];
        }
        for i in 0..n {
            x_eq[ne + i] = omega;
        }
        let mut weights = DVector::zeros(dim);
        for j in 0..ne {
            weights[j] = chain.k[0];
        }
        for i in 0..n {
            weights[ne + i] = chain.m[i];
        }
        LinearLoop {
            phi,
            gamma_u,
            gamma_c,
            x_eq,
            weights,
            k_e: chain.k[0],
            k_m: sp.k_m,
            ne,
            ts,
            omega,
            wob: spec.operation.wob,
        }
    }

    /// Runs the controller on the linear model for `samples` samples from `x0`; returns
    /// the state after each sample.
    fn run_with(
        &self,
        c: &mut dyn Controller,
        ctx: &ControlContext,
        x0: &DVector<f64>,
        samples: usize,
    ) -> Vec<DVector<f64>> {
        c.reset(ctx).unwrap();
        let mut x = x0.clone();
        let mut u_prev = 0.0;
        let mut out = Vec::with_capacity(samples);
        for k in 0..samples {
            let y = Measurement {
                surface_speed: x[self.ne],
                surface_angle: 0.0,
                surface_torque: self.k_e * x[0],
                motor_torque: self.k_m * u_prev,
                wob: self.wob,
                bit_speed: None,
            };
            let tick = Tick { k: k as u64, t: k as f64 * self.ts, speed_ref: Some(self.omega) };
            let u = c.update(tick, &y).u;
            let u = u.clamp(ctx.u_range.0, ctx.u_range.1);
            x = &self.phi * &x + &self.gamma_u * u + &self.gamma_c;
            u_prev = u;
            out.push(x.clone());
        }
        out
    }

    /// Growth rate (1/s, negative = decaying) of the closed loop's homogeneous response: the
    /// deviation from the equilibrium after a small twist perturbation, in the energy norm,
    /// between the windows [t1 − 10 s, t1] and [t2 − 10 s, t2] (maxima, so that the
    /// oscillation is enveloped).
    fn growth_rate(&self, ctrl: &ControllerSpec, ctx: &ControlContext, t1: f64, t2: f64) -> f64 {
        let samples = (t2 / self.ts).round() as usize;
        let mut x0 = self.x_eq.clone();
        for j in 0..self.ne {
            x0[j] *= 1.0 + 1e-6 * ((j as f64) * 0.37).sin();
        }
        // Two runs (from the equilibrium and from the perturbed state) differenced: the
        // controller's own start-up transient (filters starting at rest into the
        // equilibrium torque) cancels, what is left is the homogeneous response.
        let a = self.run_with(ctrl.build("linear-a").as_mut(), ctx, &self.x_eq, samples);
        let b = self.run_with(ctrl.build("linear-b").as_mut(), ctx, &x0, samples);
        let energy = |k: usize| {
            let d = &b[k] - &a[k];
            d.component_mul(&d).dot(&self.weights).sqrt()
        };
        let win = (10.0 / self.ts) as usize;
        let envelope = |t: f64| {
            let end = ((t / self.ts).round() as usize).min(samples) - 1;
            (end + 1 - win..=end).map(energy).fold(0.0, f64::max)
        };
        (envelope(t2) / envelope(t1)).ln() / (t2 - t1)
    }
}

fn file_ctrl(name: &str) -> ControllerSpec {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("controllers").join(name);
    load_controller(&path).unwrap_or_else(|e| panic!("{e}")).1
}

/// Largest real part of the chain's eigenvalues (1/s) with the bit slope `slope_bit`.
fn max_growth(ch: &Chain, slope_bit: f64) -> f64 {
    ch.linear_modes(0.0, slope_bit).iter().map(|m| -m.0 * m.1).fold(f64::NEG_INFINITY, f64::max)
}

/// The absorbing-top criterion of the module docs, on the lumped string: with the top
/// replaced by a damper of impedance Z (no top inertia, the ideal non-reflecting end), every
/// mode decays when Z + c_b + f_b'(Ω) > 0 (string-field-exp-speed3 at 3 rad/s: +218.5) and
/// one grows when it is negative (string-field-3000m at 1 rad/s: −276.3). With the top
/// drive's full inertia behind the damper (a top drive without reactance cancellation), the
/// 3 rad/s case grows too: the controller must cancel the table inertia in the band.
#[test]
fn a_matched_top_holds_the_bit_where_z_exceeds_the_negative_friction_slope_and_not_below() {
    for (name, stable) in [("string-field-exp-speed3", true), ("string-field-3000m", false)] {
        let spec = scenario(name, &[]);
        let sp = spec.string_plant().unwrap();
        let om = spec.operation.speed_ref.unwrap();
        let f = spec.bit.at_wob(spec.operation.wob);
        // f_b' = −γ (T_s − T_c) e^{−γΩ} for the exponential law (γ = 0.9), by hand.
        let slope = -0.9 * (f.t_s - f.t_c) * (-0.9 * om).exp();
        assert!((slope - f.slip_slope(om)).abs() < 1e-9 * slope.abs(), "{name}: slope {slope}");
        let margin = sp.impedance() + sp.c_b + slope;
        assert_eq!(margin > 0.0, stable, "{name}: margin {margin}");
        // The library's margin (`stickslip modes`, the string comparison report) is this one.
        let lib = stickslip::analysis::modes::matched_top(&spec).expect("a string scenario with a set-point");
        assert_eq!(lib.speed, om);
        assert!((lib.margin() - margin).abs() < 1e-9 * margin.abs(), "{name}: library margin {}", lib.margin());
        let mut ch = sp.chain();
        ch.m[0] = 0.5 * sp.element_inertia();
        ch.d[0] = sp.impedance();
        let g = max_growth(&ch, slope);
        eprintln!("{name}: Z + c_b + f_b' = {margin:.1} N·m·s/rad, damper-Z top: max growth {g:+.5} 1/s");
        assert_eq!(g < 0.0, stable, "{name}: growth {g}");
        if stable {
            ch.m[0] += sp.j_r;
            let g = max_growth(&ch, slope);
            eprintln!("{name}: damper Z behind J_r = {}: max growth {g:+.5} 1/s", sp.j_r);
            assert!(g > 0.01, "{name}: with the full top inertia {g}");
        }
    }
}

/// The top boundary a controller makes, measured: the top drive alone (its own inertia J_top
/// and loss c_r from the scenario, no friction) under the real sampled controller, loaded by
/// a pipe torque τ(t) = τ_0 + A sin(ω t) that the surface torque sensor reads. After the
/// transient, the complex amplitudes of τ and of the top speed ω_r over whole periods give the
/// top impedance seen by the pipe, Z_top = −τ̃/ω̃_r (a damper R gives R, an inertia J gives
/// jωJ), and the reflection coefficient of an up-going wave r = (Z_top − Z)/(Z_top + Z).
fn top_impedance(spec: &ScenarioSpec, ctrl: &ControllerSpec, omega: f64) -> Complex<f64> {
    let ctx = control_context(spec);
    let (j, c_r, k_m) = (spec.plant.j_r, spec.plant.c_r, spec.plant.k_m);
    let om = spec.operation.speed_ref.unwrap();
    let tau0 = slip_torque(&ctx, om) - c_r * om;
    let amp = 0.05 * tau0;
    let ts = spec.sim.sample_time;
    let period = std::f64::consts::TAU / omega;
    let samples = ((60.0 * period) / ts).round() as usize;
    let mut c = ctrl.build("top");
    c.reset(&ctx).unwrap();
    let tau = |t: f64| tau0 + amp * (omega * t).sin();
    // J ẇ = k_m u − c_r w − τ(t) over the held interval: RK4, 50 sub-steps.
    let top = TopUnderTest { ctx: &ctx, j, c: c_r, k_m, speed: om, u0: 0.0, sub: 50 };
    let (wt, tt) = top.drive(c.as_mut(), tau, samples);
    // Demodulate over the last 40 whole periods.
    let n = ((40.0 * period) / ts).round() as usize;
    let demod = |x: &[f64]| {
        let tail = &x[x.len() - n..];
        let mean = tail.iter().sum::<f64>() / n as f64;
        let t_start = (x.len() - n) as f64 * ts;
        tail.iter().enumerate().fold(Complex::new(0.0, 0.0), |acc, (i, v)| {
            acc + Complex::from_polar(v - mean, -omega * (t_start + i as f64 * ts))
        })
    };
    -demod(&tt) / demod(&wt)
}

fn reflection(z_top: Complex<f64>, z: f64) -> f64 {
    ((z_top - z) / (z_top + z)).norm()
}

#[test]
fn z_torque_makes_the_top_drive_a_matched_end_at_the_lowest_modes() {
    let spec = scenario("string-field-exp-speed3", &[]);
    let st = control_context(&spec).string.unwrap();
    let w1 = std::f64::consts::TAU * st.lowest_mode_hz;
    let z = st.impedance;
    let zt = file_ctrl("z-torque.toml");
    let z_top = top_impedance(&spec, &zt, w1);
    let r = reflection(z_top, z);
    eprintln!("z-torque, lowest mode: Z_top = {z_top:.1} N·m·s/rad (Z = {z:.1}), |r| = {r:.3}");
    assert!(r < 0.2, "lowest mode: |r| = {r}");
    // The second mode (0.854 Hz, `stickslip modes`) lies above the PI's bandwidth (5·ω_t =
    // 6.4 rad/s): the table inertia shows and the top reflects most of the wave (measured
    // |r| = 0.69), which is why the undamped string is not held (see the module docs).
    let r2 = reflection(top_impedance(&spec, &zt, std::f64::consts::TAU * 0.854), z);
    eprintln!("z-torque, second mode: |r| = {r2:.3}");
    assert!(r2 > 0.5, "second mode |r| {r2} (lowest {r})");
    // The stiff speed loop (pid-stiff) reflects nearly everything: the top is held.
    let z_top = top_impedance(&spec, &file_ctrl("pid-stiff.toml"), w1);
    let r = reflection(z_top, z);
    eprintln!("pid-stiff, lowest mode: Z_top = {z_top:.1}, |r| = {r:.3}");
    assert!(r > 0.8, "pid-stiff |r| = {r}");
}

/// soft-speed on the string (issue 19): the SoftSpeed PI (Kyllingstad & Nessjøen 2009; NORCE's
/// open implementation), Ki = ω_1²·J_td with J_td the top drive's own inertia (the equivalent
/// model's J_r less half the pipe), so the inertia's reactance cancels at ω_1, and
/// Kp = R − c_r with the resistance R = sqrt(Z² + X_b²), X_b = 2·δ·ω_1·J_td (δ = 0.2): the
/// resistive end that minimises the largest |r| over the band (1 ± δ)·ω_1, where the top's
/// reactance ωJ − Ki/ω ≈ 2J(ω − ω_1) reaches ±X_b (|r|² = ((R − Z)² + X²)/((R + Z)² + X²),
/// d/dR = 0 at R² = Z² + X²). The sampled law, derived: the speed is sampled and the torque
/// held (a delay Ts/2, which on Kp only adds reactance), and the integral is forward Euler
/// (another Ts/2): Ki/(jω)·(1 − jωTs) adds −Ki·Ts. So Re Z_top(jω_1) ≈ c_r + Kp − Ki·Ts =
/// R − Ki·Ts; the reactance left is about −Kp·ω_1·Ts/2 (the hold's delay on Kp).
#[test]
fn soft_speed_is_resistive_at_the_lowest_mode_of_the_string() {
    let spec = scenario("string-field-3000m", &[]);
    let ctx = control_context(&spec);
    let st = ctx.string.unwrap();
    let w1 = std::f64::consts::TAU * st.lowest_mode_hz;
    let ss = file_ctrl("soft-speed.toml");
    let z_top = top_impedance(&spec, &ss, w1);
    let j_td = ctx.plant.j_r - 0.5 * st.impedance * st.travel_time;
    let r = st.impedance.hypot(2.0 * 0.2 * w1 * j_td);
    let ki = w1 * w1 * j_td;
    let expect = r - ki * ctx.sample_time;
    let phase = z_top.arg().to_degrees();
    eprintln!("soft-speed, lowest mode: Z_top = {z_top:.1} (R = {r:.1}, R − Ki·Ts = {expect:.1}), phase {phase:.1}°");
    assert!(r > 2.0 * st.impedance, "R {r}");
    assert!(phase.abs() < 15.0, "phase {phase}");
    assert!((z_top.re / expect - 1.0).abs() < 0.05, "Re Z_top {} vs R − Ki·Ts {expect}", z_top.re);
    // Off the band the table inertia dominates: at 4·ω_1 the top reflects.
    let r4 = reflection(top_impedance(&spec, &ss, 4.0 * w1), st.impedance);
    assert!(r4 > 0.8, "|r| at 4 ω_1 = {r4}");
}

/// The linearised closed loop on a string with mud damping 0.1 N·m·s/rad per metre
/// (199 N·m·s/rad in all, the order of the 2-DOF model's internal c = 100): z-torque makes
/// the slip equilibrium at 3 rad/s decay, the stiff PI leaves it growing.
#[test]
fn z_torque_stabilises_the_linearised_damped_string_and_the_stiff_pi_does_not() {
    let spec = scenario("string-field-exp-speed3", &["string.damping=0.1"]);
    let ctx = control_context(&spec);
    let lin = LinearLoop::new(&spec);
    let gz = lin.growth_rate(&file_ctrl("z-torque.toml"), &ctx, 30.0, 60.0);
    let gp = lin.growth_rate(&file_ctrl("pid-stiff.toml"), &ctx, 30.0, 60.0);
    eprintln!("damped string, growth rates: z-torque {gz:+.4} 1/s, pid-stiff {gp:+.4} 1/s");
    assert!(gz < -0.01, "z-torque {gz}");
    assert!(gp > 0.0, "pid-stiff {gp}");
}

/// The metrics of `spec` run from rest with the controller file `file`.
fn closed_loop_metrics(spec: &ScenarioSpec, file: &str) -> stickslip::metrics::Metrics {
    let opts = LoopOptions { time_updates: false, record_nodes: false };
    let choice = NamedSpec::new(file, file_ctrl(file));
    stickslip::engine::run(spec, Some(&choice), &opts).unwrap_or_else(|e| panic!("{e}")).summary.metrics
}

/// Closed loop with the event solver from rest: on the damped string z-torque suppresses
/// stick-slip (3 rad/s, 50 kN) and the stiff PI does not, both commanding the top drive's
/// fast inner loop (`[drive]`, issue 19). Without the inner loop the passive matched-band
/// z-torque does not leave the start-up cycle (measured ssi 1.29, the bit sticks; the former
/// active law did): its match is too narrow for the 0.16 Hz cycle (see the test below).
#[test]
fn z_torque_suppresses_stick_slip_on_the_damped_string() {
    let spec = scenario("string-field-exp-speed3", &["string.damping=0.1", "drive.sample_time=0.002"]);
    let run = |file: &str| closed_loop_metrics(&spec, file);
    let z = run("z-torque.toml");
    let p = run("pid-stiff.toml");
    eprintln!("z-torque ssi {:.4} sticks {}; pid-stiff ssi {:.4} sticks {}", z.ssi, z.bit_sticks, p.ssi, p.bit_sticks);
    assert!(z.suppressed && z.ssi < 0.01, "z-torque ssi {}", z.ssi);
    assert!((z.bit_speed_mean / 3.0 - 1.0).abs() < 1e-3, "mean {}", z.bit_speed_mean);
    assert!(p.bit_sticks, "pid-stiff");
}

/// The mud-damped string without the drive loop (string-field-mud-damped, from rest): the
/// SoftSpeed PI, resistive over (1 ± 0.2)·ω_1 (|r| ≤ 0.5 there), suppresses; the matched-band
/// law of z-torque, matched at ω_1 only (|r| 0.03 at 0.204 Hz but ≥ 0.90 at 0.193 and 0.218 Hz:
/// Bode-Fano, ∫ln(1/|r|)dω ≤ πZ/J = 0.46 rad/s), does not: the stick-slip cycle runs at
/// 0.16 Hz (period 6.1 s), below the fixed-top mode 0.187 Hz, where it reflects 96 %.
#[test]
fn soft_speed_suppresses_the_mud_damped_string_without_the_drive_loop() {
    let spec = scenario("string-field-mud-damped", &[]);
    assert!(spec.drive.is_none());
    let run = |file: &str| closed_loop_metrics(&spec, file);
    let s = run("soft-speed.toml");
    let z = run("z-torque.toml");
    eprintln!(
        "soft-speed ssi {:.3e} sticks {}; z-torque ssi {:.3} sticks {}",
        s.ssi, s.bit_sticks, z.ssi, z.bit_sticks
    );
    assert!(s.suppressed && !s.bit_sticks && s.ssi < 0.01, "soft-speed ssi {}", s.ssi);
    assert!(s.tracking_error.unwrap().abs() <= 1e-3, "soft-speed tracking {:?}", s.tracking_error);
    assert!(z.bit_sticks, "z-torque ssi {}", z.ssi);
}
