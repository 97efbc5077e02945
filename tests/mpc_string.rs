//! MPC on the n-element string (issue 9 must-show, issue 11 "the MPC predicts with a
//! reduced model and is evaluated on the full string"): the MPC of `controllers/mpc.toml`
//! (surface sensing only) predicts with the equivalent two-inertia model of the nominal
//! string (`ControlContext::string`) and runs on the 60-element plant.

use stickslip::control::mpc::{Mpc, MpcSpec};
use stickslip::control::{Controller, ControllerSpec};
use stickslip::metrics::Metrics;
use stickslip::sim::LoopOptions;
use stickslip::spec::{controller_from_toml_str, ScenarioSpec};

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

fn mpc() -> Mpc {
    match controller_from_toml_str(MPC_TOML, "mpc.toml").expect("controller parses") {
        ControllerSpec::Mpc(s) => Mpc::new("mpc", s),
        other => panic!("expected mpc, got {}", other.kind()),
    }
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
    let (name, soft) = stickslip::spec::load_controller(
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

/// No runaway on the undamped deep string (string-deep-6000m: c_r = 50, no mud damping;
/// the pipe's second and third modes, 0.30 and 0.55 Hz, are negatively damped by the bit's
/// velocity weakening and unknown to the two-inertia prediction; no classical controller
/// suppresses here). The MPC need not suppress, but the surface speed must stay near the
/// set-point: before, the mean surface speed over the window was 84.8 rad/s at r = 2
/// (42 r, the input pinned at its bound). Stated bound: mean surface speed <= 4 r and
/// maximum <= 5 r over the window [100, 300] s (measured 3.3 r and 4.2 r).
#[test]
fn mpc_does_not_run_away_on_the_undamped_deep_string() {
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
    assert!(m.surface_speed_mean <= 4.0 * r, "mean surface speed {} > 4 r", m.surface_speed_mean);
    assert!(m.surface_speed_max <= 5.0 * r, "max surface speed {} > 5 r", m.surface_speed_max);
}

/// The string-only settings stay off the two-inertia model: the spec's
/// `estimator.string_torque_noise` is used only when the context carries a string.
#[test]
fn string_torque_noise_applies_on_the_string_only() {
    let spec: MpcSpec = match controller_from_toml_str(MPC_TOML, "mpc.toml").expect("parses") {
        ControllerSpec::Mpc(s) => s,
        _ => unreachable!(),
    };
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
