//! MPC on the n-element string (issue 9 must-show, issue 11 "the MPC predicts with a
//! reduced model and is evaluated on the full string", issue 19 item 3): the MPC of
//! `controllers/mpc.toml` (surface sensing only) predicts with the reduced modal model of
//! the nominal string (`ControlContext::string_model`, `control::mpc::modal`) and runs
//! on the full chain (60 to 1,000 elements).

use stickslip::control::mpc::{Mpc, MpcSpec};
use stickslip::control::{Controller, ControllerSpec};
use stickslip::input::{controller_from_toml_str, ScenarioSpec};
use stickslip::metrics::Metrics;
use stickslip::sim::LoopOptions;

const MPC_TOML: &str = include_str!("../controllers/mpc.toml");

fn scenario(name: &str) -> ScenarioSpec {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
    ScenarioSpec::load(&path, &[]).expect("scenario parses")
}

fn metrics(spec: &ScenarioSpec, ctrl: &mut dyn Controller) -> Metrics {
    let out = stickslip::engine::simulate(spec, ctrl, &LoopOptions::default()).expect("run completes");
    stickslip::metrics::compute(&out.trace, spec.sim.window, &stickslip::engine::metrics_context(spec))
        .expect("metrics")
}

fn mpc_spec() -> MpcSpec {
    match controller_from_toml_str(MPC_TOML, "mpc.toml").expect("controller parses") {
        ControllerSpec::Mpc(s) => s,
        other => panic!("expected mpc, got {}", other.kind()),
    }
}

fn mpc() -> Mpc {
    Mpc::new("mpc", mpc_spec())
}

/// Issue 9 must-show on the string: string-field-mud-damped (string-field-exp-speed3 with
/// 0.1 N·m·s/rad/m mud damping) was suppressed by soft-torque, so the MPC must suppress it
/// too, with |mean bit speed - r| <= 1e-3 r. Before the string-specific estimator settings
/// the MPC left ssi 0.237 and +21 % tracking error there (the pipe modes in the surface
/// torque read as a bit disturbance).
///
/// Premise changed (issue 19, measured): the issue-11 soft-torque suppressed here (ssi
/// 1.3e-12) as an active top (min Re Z_top −54,898 N·m·s/rad); its passive matched-band
/// replacement (the same law as string soft-speed and z-torque) does not leave the start-up
/// stick-slip cycle from rest: ssi 1.29, bit stuck 28.9 % of the window, for all three. The
/// scenario stays one the MPC must suppress (main's MPC does: ssi 7e-13); soft-torque is
/// run and printed for the record, not asserted.
#[test]
fn mpc_suppresses_the_mud_damped_string_where_soft_torque_does() {
    let spec = scenario("string-field-mud-damped");
    assert!(spec.string.is_some(), "the n-element plant");
    let r = spec.operation.speed_ref.expect("speed reference");
    let (name, soft) = stickslip::input::load_controller(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("controllers/soft-torque.toml"),
    )
    .expect("soft-torque parses");
    let mut soft = soft.build(&name);
    let ms = metrics(&spec, soft.as_mut());
    println!("soft-torque: suppressed {} ssi {:.3e} mean {:.6}", ms.suppressed, ms.ssi, ms.bit_speed_mean);

    let mut c = mpc();
    let m = metrics(&spec, &mut c);
    let err = (m.bit_speed_mean - r) / r;
    println!(
        "mpc: suppressed {} ssi {:.3e} mean {:.7} (error {err:.2e}) {:?}",
        m.suppressed,
        m.ssi,
        m.bit_speed_mean,
        c.stats()
    );
    assert!(m.suppressed && !m.bit_sticks, "MPC: suppressed {} ssi {}", m.suppressed, m.ssi);
    assert!(err.abs() <= 1e-3, "MPC tracking error {err:e}");
}

/// The undamped deep string (string-deep-6000m: c_r = 50, no mud damping; the pipe's
/// second and third modes, 0.30 and 0.55 Hz, are negatively damped by the bit's velocity
/// weakening; no classical controller suppresses here). With the equivalent two-inertia
/// prediction those modes were unknown to the MPC: the mean surface speed ran to 84.8
/// rad/s at r = 2 before the string settings, 3.3 r after them, in stick-slip. With the
/// modal model (8 modes below 2 Hz) they are predicted and the MPC suppresses (measured
/// ssi 0.024, tracking -1e-4); stated: suppressed, |tracking| <= 1 %, and the surface
/// speed bounded (mean <= 4 r, max <= 5 r).
#[test]
fn mpc_suppresses_the_undamped_deep_string_with_the_modal_model() {
    let spec = scenario("string-deep-6000m");
    let r = spec.operation.speed_ref.expect("speed reference");
    let mut c = mpc();
    let m = metrics(&spec, &mut c);
    println!(
        "mpc on string-deep-6000m: suppressed {} ssi {:?} surface mean {:.3} max {:.3} bit mean {:.3} {:?}",
        m.suppressed,
        m.ssi,
        m.surface_speed_mean,
        m.surface_speed_max,
        m.bit_speed_mean,
        c.stats()
    );
    assert!(m.surface_speed_mean > 0.0, "the string turns");
    assert!(c.modes().is_some_and(|md| md.flexible() >= 3), "predicts with the string's modes");
    assert!(m.suppressed, "suppressed: ssi {}", m.ssi);
    assert!(m.tracking_error.is_some_and(|e| e.abs() <= 0.01), "tracking {:?}", m.tracking_error);
    assert!(m.surface_speed_mean <= 4.0 * r, "mean surface speed {} > 4 r", m.surface_speed_mean);
    assert!(m.surface_speed_max <= 5.0 * r, "max surface speed {} > 5 r", m.surface_speed_max);
}

/// The string-only settings stay off the two-inertia model: the spec's
/// `estimator.string_torque_noise` is used only when the context carries a string.
#[test]
fn string_torque_noise_applies_on_the_string_only() {
    let spec = mpc_spec();
    let two = stickslip::engine::control_context(&scenario("field-exp-speed3"));
    let string = stickslip::engine::control_context(&scenario("string-field-exp-speed3"));
    let t_scale = |ctx: &stickslip::control::ControlContext| ctx.rotary_friction.0 + ctx.bit_friction.0;
    let n2 = Mpc::noise(&spec, &two);
    let ns = Mpc::noise(&spec, &string);
    assert!((n2.torque - spec.estimator.torque_noise * t_scale(&two)).abs() <= 1e-12 * n2.torque);
    assert!((ns.torque - spec.estimator.string_torque_noise * t_scale(&string)).abs() <= 1e-12 * ns.torque);
    assert!(spec.estimator.string_torque_noise > spec.estimator.torque_noise);
}

/// Tag-bottom (string-tag-bottom: off bottom at 1 kN, the WOB ramped to 50 kN at 60-90 s,
/// bit break-away torque 86 -> 4,320 N·m): the default input bound (2.5 x the break-away
/// torque) follows the WOB of the linearisation, so after the ramp the MPC can still
/// turn the bit. Before, the bound stayed at 2.5 x 486 = 1,216 N·m from the start, below
/// the 4,720 N·m the string needs to break free on bottom: bit and surface stuck over the
/// whole window (mean speed 0). Stated: over [150, 300] s the bit turns (mean > r/2),
/// bounded (surface mean <= 4 r).
#[test]
fn mpc_turns_the_string_after_tagging_bottom() {
    let spec = scenario("string-tag-bottom");
    let r = spec.operation.speed_ref.expect("speed reference");
    let mut c = mpc();
    let m = metrics(&spec, &mut c);
    println!(
        "mpc on string-tag-bottom: ssi {:?} bit mean {:.3} surface mean {:.3} torque peak {:.0}",
        m.ssi, m.bit_speed_mean, m.surface_speed_mean, m.torque_peak
    );
    assert!(m.torque_peak > 4720.0, "the input exceeds the on-bottom break-away torque: {}", m.torque_peak);
    assert!(m.bit_speed_mean > 0.5 * r, "bit mean {}", m.bit_speed_mean);
    assert!(m.surface_speed_mean <= 4.0 * r, "surface mean {}", m.surface_speed_mean);
}

/// string-field-low-speed1 (1 rad/s, 50 kN, bit slope -593 N·m·s/rad at r): standing
/// still, the string is broken free by the ramp to 1.05 x the break-away input (before,
/// the top drive rocked on the pipe's torsion and the bit never moved: max 0.58 rad/s).
/// Stated: the bit slips above the set-point at least once (max bit speed > r) and the
/// surface stays bounded (mean <= 4 r). No suppression is claimed (none here suppresses).
#[test]
fn mpc_breaks_the_bit_free_on_the_low_speed_string() {
    let spec = scenario("string-field-low-speed1");
    let r = spec.operation.speed_ref.expect("speed reference");
    let mut c = mpc();
    let m = metrics(&spec, &mut c);
    println!(
        "mpc on string-field-low-speed1: ssi {:?} bit max {:.3} mean {:.3} stick fraction {:.3} breakaway samples {}",
        m.ssi,
        m.bit_speed_max,
        m.bit_speed_mean,
        m.stick_fraction,
        c.stats().string_breakaway_samples
    );
    assert!(c.stats().string_breakaway_samples > 0);
    assert!(m.bit_speed_max > r, "bit max {}", m.bit_speed_max);
    assert!(m.surface_speed_mean <= 4.0 * r, "surface mean {}", m.surface_speed_mean);
}

/// Issue 19 must-show: the MPC suppresses every string scenario where a classical law
/// does. Before issue 19 the (active) classical laws suppressed string-field-mud-damped
/// (above) and well-deviated-4500m-drilling (soft-speed ssi 0.030, soft-torque 0.058);
/// issue 19 asks z-torque and soft-speed to suppress string-field-exp-speed3,
/// string-field-mismatch and string-field-surface-noise. Measured after the impedance
/// branch: the passive string laws suppress none of the string or well scenarios from
/// rest (well-deviated-4500m-drilling ssi 1.16 for all three; printed here, not asserted).
/// The MPC with the modal model suppresses all four (with the two-inertia prediction:
/// surface-noise ssi 0.126 and the deviated well ssi 0.135 with +7 % tracking, neither
/// suppressed).
#[test]
fn mpc_suppresses_where_the_classical_laws_do() {
    let spec = scenario("well-deviated-4500m-drilling");
    let (name, soft) = stickslip::input::load_controller(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("controllers/soft-torque.toml"),
    )
    .expect("soft-torque parses");
    let ms = metrics(&spec, soft.build(&name).as_mut());
    println!("soft-torque on the deviated well: suppressed {} ssi {:.3}", ms.suppressed, ms.ssi);
    for name in [
        "well-deviated-4500m-drilling",
        "string-field-exp-speed3",
        "string-field-mismatch",
        "string-field-surface-noise",
    ] {
        let spec = scenario(name);
        let mut c = mpc();
        let m = metrics(&spec, &mut c);
        println!(
            "mpc on {name}: suppressed {} ssi {:.3e} tracking {:?} fallbacks {}",
            m.suppressed,
            m.ssi,
            m.tracking_error,
            c.stats().fallbacks
        );
        assert!(m.suppressed && !m.bit_sticks, "{name}: suppressed {} ssi {}", m.suppressed, m.ssi);
        assert!(m.tracking_error.is_some_and(|e| e.abs() <= 0.01), "{name}: tracking {:?}", m.tracking_error);
    }
}

/// Well A off bottom (wob = 0, Coulomb top drive with T_s = T_c = 0): the only friction is
/// the wellbore's. The MPC's torque scale is the break-off torque (27) of the nominal
/// string, tau_m = int_0^L mu g rho A r_o sin(inc) dx (before: the end friction sum, 0,
/// floored at 1e-12 N·m; noise levels of 1e-14 N·m left the filter Riccati equation
/// without a solution and every Well A start-up failed). Checked against the integral
/// computed here from the survey (trapezoid on 1 m steps, exact for this piecewise-linear
/// inclination up to O(h²)), and the MPC builds on all three start-ups.
#[test]
fn torque_scale_on_the_well_is_the_break_off_torque() {
    for name in ["well-a-startup-40rpm", "well-a-startup-60rpm", "well-a-startup-80rpm"] {
        let spec = scenario(name);
        let ctx = stickslip::engine::control_context(&spec);
        let sp = ctx.string_model.clone().expect("string");
        let well = sp.well.clone().expect("well");
        let g = 9.80665;
        let mut tau = 0.0;
        let mut start = 0.0;
        for sec in &sp.sections {
            let area = std::f64::consts::PI / 4.0 * (sec.outer_diameter.powi(2) - sec.inner_diameter.powi(2));
            let per_m = well.friction_static * g * (sec.density - well.mud_density) * area * 0.5 * sec.outer_diameter;
            let steps = sec.length.ceil() as usize;
            let h = sec.length / steps as f64;
            for k in 0..steps {
                let (a, b) = (start + k as f64 * h, start + (k + 1) as f64 * h);
                tau += per_m * 0.5 * h * (well.inclination(a).sin() + well.inclination(b).sin());
            }
            start += sec.length;
        }
        let scale = stickslip::control::mpc::torque_scale(&ctx);
        println!("{name}: torque scale {scale:.2} N·m, integral {tau:.2} N·m");
        assert!(ctx.rotary_friction.0 + ctx.bit_friction.0 == 0.0, "premise: no end friction");
        assert!((scale - tau).abs() <= 1e-3 * tau, "{scale} vs {tau}");
        let mut c = mpc();
        c.reset(&ctx).expect("the MPC builds (filter DARE solved)");
        assert!(c.modes().is_some_and(|m| m.flexible() >= 3));
    }
}

/// Well A start-up at 80 rpm under the MPC: runs to the end without a failed solve and
/// the bit never sticks in the window (measured ssi 0.16; the classical laws leave 0.35
/// to 0.71, pid-stiff 1.25 with sticking).
#[test]
fn mpc_starts_well_a_without_sticking() {
    let spec = scenario("well-a-startup-80rpm");
    let mut c = mpc();
    let m = metrics(&spec, &mut c);
    println!("mpc on well-a-startup-80rpm: ssi {:.3} sticks {} {:?}", m.ssi, m.bit_sticks, c.stats());
    assert!(!m.bit_sticks, "the bit sticks (ssi {})", m.ssi);
    assert_eq!(c.stats().fallbacks, 0);
    assert!(m.ssi < 0.3, "ssi {}", m.ssi);
}

/// The one-sample speed response of a lone inertia with a damper, γ(J, c) = (1 −
/// e^{−c·Ts/J})/c (rad/s per N·m), against an independent integration of J·ω̇ = Δu − c·ω
/// (classical RK4, 10,000 steps over Ts, from rest, Δu = 1 N·m), against its c → 0 limit
/// Ts/J, and by hand at the apparent top of string-field-exp-speed3-drive: J_v = 0.015 ·
/// 2,029.1 = 30.4365 kg·m², c = c_r + Z = 425 + 296.5 = 721.5 N·m·s/rad, Ts = 0.05 s:
/// c·Ts/J = 1.18525, e^{−1.18525} = 0.30567, γ = 0.69433/721.5 = 9.6234e-4.
#[test]
fn one_sample_speed_gain_of_a_lone_inertia() {
    use stickslip::control::mpc::one_sample_speed_gain as gain;
    let rk4 = |j: f64, c: f64, ts: f64| {
        let n = 10_000;
        let h = ts / n as f64;
        let f = |w: f64| (1.0 - c * w) / j;
        let mut w = 0.0;
        for _ in 0..n {
            let k1 = f(w);
            let k2 = f(w + 0.5 * h * k1);
            let k3 = f(w + 0.5 * h * k2);
            let k4 = f(w + h * k3);
            w += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
        w
    };
    for (j, c, ts) in [(2029.1, 425.0, 0.05), (30.4365, 721.5, 0.05), (0.1, 0.05, 0.01), (30.0, 1e4, 0.05)] {
        let (g, i) = (gain(j, c, ts), rk4(j, c, ts));
        assert!((g - i).abs() <= 1e-10 * i, "J {j} c {c}: formula {g:e}, RK4 {i:e}");
    }
    assert_eq!(gain(30.0, 0.0, 0.05), 0.05 / 30.0);
    assert!((gain(30.0, 1e-9, 0.05) - 0.05 / 30.0).abs() < 1e-12 * 0.05 / 30.0);
    let g = gain(30.4365, 721.5, 0.05);
    assert!((g - 9.6234e-4).abs() < 1e-8, "by hand 9.6234e-4, got {g:e}");
}

/// The move-weight factor of the MPC with the top drive's inner loop
/// (`control::mpc::move_weight_factor`): (γ_v/γ_r)² with γ_v = γ(J_v, c_r + Z_d + Z) the
/// apparent top's and γ_r = γ(J_r, c_r + Z) the mechanical top's one-sample speed
/// response. On string-field-exp-speed3-drive by hand: γ_v = 9.6234e-4 (above), γ_r:
/// c·Ts/J_r = 721.5·0.05/2029.1 = 0.0177788, 1 − e^{−0.0177788} = 0.0176217, γ_r =
/// 2.44237e-5; ratio 39.402, factor 1,552.5. Exactly 1 without a `[drive]` (the same
/// string, and a two-inertia scenario), where the QP keeps `r_move` (today's weight, bit
/// for bit); with the drive the QP's weight is `r_move_drive` times the factor.
#[test]
fn move_weight_factor_carries_the_weight_to_the_apparent_top() {
    use stickslip::control::mpc::move_weight_factor;
    let ctx = stickslip::engine::control_context(&scenario("string-field-exp-speed3-drive"));
    let d = ctx.drive.expect("the scenario has a [drive]");
    assert_eq!((d.inertia, d.loss, d.damping), (2029.1, 425.0, 0.0));
    assert!((d.apparent_inertia - 30.4365).abs() < 1e-9);
    let f = move_weight_factor(&ctx);
    assert!((f / 1552.5 - 1.0).abs() < 1e-4, "factor {f}, by hand 1,552.5");
    // the QP's weight: r_move_drive times the factor with the drive, r_move without
    let spec = mpc_spec();
    let design = |ctx: &stickslip::control::ControlContext| {
        let model = Mpc::prediction_model(&spec, ctx, ctx.speed_ref.expect("speed reference"));
        Mpc::design(&spec, ctx, &model).r_move
    };
    assert_eq!(design(&ctx), spec.r_move_drive * f);
    for name in ["string-field-exp-speed3", "field-exp-speed3"] {
        let ctx = stickslip::engine::control_context(&scenario(name));
        assert!(ctx.drive.is_none());
        assert_eq!(move_weight_factor(&ctx), 1.0, "{name}");
        assert_eq!(design(&ctx), spec.r_move, "{name}");
    }
}

/// Issue 19 must-show "the MPC suppresses every string scenario where any classical law
/// does" with the top drive's inner loop: on string-field-{exp-speed3, mismatch,
/// surface-noise, mud-damped}-drive soft-speed and z-torque suppress (ssi <= 0.0067).
/// Before the move weight was carried to the apparent top (`move_weight_factor`,
/// `r_move_drive`) the MPC's command slammed between 0 and the break-away torque: ssi 2.41,
/// 2.33, 2.30, the bit stuck 44-49 % of the window, tracking −70 %. Measured after: ssi
/// 4.0e-4, 2.0e-4, 0.0086, 6.6e-6, and 0.0034 on string-deep-6000m-drive (where no
/// classical law suppresses: soft-speed and z-torque ssi 1.41); no sticking, |tracking| <=
/// 6.3e-4. Stated: suppressed, no sticking, ssi <= 0.1, |tracking| <= 0.1 %.
#[test]
fn mpc_suppresses_the_strings_with_the_drive_loop() {
    for name in [
        "string-field-exp-speed3-drive",
        "string-field-mismatch-drive",
        "string-field-surface-noise-drive",
        "string-field-mud-damped-drive",
        "string-deep-6000m-drive",
    ] {
        let spec = scenario(name);
        assert!(spec.drive.is_some(), "{name}: the drive's inner loop");
        let mut c = mpc();
        let m = metrics(&spec, &mut c);
        println!(
            "mpc on {name}: suppressed {} ssi {:.3e} stick {:.3} tracking {:?} {:?}",
            m.suppressed,
            m.ssi,
            m.stick_fraction,
            m.tracking_error,
            c.stats()
        );
        assert!(m.suppressed && !m.bit_sticks, "{name}: suppressed {} sticks {}", m.suppressed, m.bit_sticks);
        assert!(m.ssi <= 0.1, "{name}: ssi {}", m.ssi);
        assert!(m.tracking_error.is_some_and(|e| e.abs() <= 1e-3), "{name}: tracking {:?}", m.tracking_error);
    }
}
