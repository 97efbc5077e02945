//! `d-oskil` (issue 4 item 6): the WOB law on its own, the requirement of a WOB
//! actuator, the bit-speed observer, and the closed loop on the WOB scenarios.

use std::path::Path;

use stickslip::control::d_oskil::{DOskil, DOskilSpec};
use stickslip::control::{Controller, ControllerSpec};
use stickslip::input::{controller_from_toml_str, ScenarioSpec};
use stickslip::sim::LoopOptions;

const FILE: &str = include_str!("../controllers/d-oskil.toml");

fn spec_of(text: &str) -> DOskilSpec {
    match controller_from_toml_str(text, "d-oskil.toml").expect("controller parses") {
        ControllerSpec::DOskil(s) => s,
        other => panic!("expected d-oskil, got {}", other.kind()),
    }
}

fn scenario(name: &str) -> ScenarioSpec {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
    ScenarioSpec::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn wob_law_lowers_the_wob_when_the_bit_slows_and_restores_it_when_it_runs() {
    let s = spec_of(FILE);
    assert_eq!((s.wob_gain, s.wob_ceiling), (1.0, 1.0));
    let (w0, omega, band) = (100.0, 12.0, (30.0, 120.0));
    // bit at the reference: the nominal WOB
    assert!((s.wob_setpoint(12.0, omega, w0, band) - 100.0).abs() < 1e-12);
    // linear in between: K_w = gain·Wob_0/Omega, half speed -> half WOB
    assert!((s.wob_setpoint(6.0, omega, w0, band) - 50.0).abs() < 1e-12);
    assert!((s.wob_setpoint(9.0, omega, w0, band) - 75.0).abs() < 1e-12);
    // a stuck bit asks for the band's minimum
    assert_eq!(s.wob_setpoint(0.0, omega, w0, band), 30.0);
    assert_eq!(s.wob_setpoint(-1.0, omega, w0, band), 30.0);
    // a fast bit never raises the WOB above the ceiling (1·Wob_0) nor the band
    assert_eq!(s.wob_setpoint(30.0, omega, w0, band), 100.0);
    let s2 = DOskilSpec { wob_ceiling: 1.5, wob_gain: 2.0, ..s.clone() };
    assert_eq!(s2.wob_setpoint(30.0, omega, w0, band), 120.0);
    assert!((s2.wob_setpoint(10.5, omega, w0, band) - 75.0).abs() < 1e-12);
    // monotone in the bit speed
    let mut prev = f64::NEG_INFINITY;
    for i in 0..100 {
        let w = s.wob_setpoint(i as f64 * 0.2, omega, w0, band);
        assert!(w >= prev);
        prev = w;
    }
    // a non-finite estimate holds the nominal
    assert_eq!(s.wob_setpoint(f64::NAN, omega, w0, band), 100.0);
    // validation
    assert!(DOskilSpec { wob_gain: -1.0, ..s.clone() }.validate().is_err());
    assert!(DOskilSpec { wob_ceiling: 0.5, ..s.clone() }.validate().is_err());
    assert!(controller_from_toml_str("kind = \"d-oskil\"\nwob_gian = 1.0\n", "typo.toml").is_err());
}

#[test]
fn scenarios_without_a_wob_actuator_reject_the_wob_controllers() {
    for (file, text) in [("d-oskil.toml", FILE), ("mpc-wob.toml", include_str!("../controllers/mpc-wob.toml"))] {
        let c = controller_from_toml_str(text, file).expect("parses");
        c.validate().expect("valid");
        assert!(c.requires().wob_actuator, "{file}");
        let err = scenario("lab-exp-speed12").check_requirements(&c, file).expect_err("no [actuators.wob]");
        let msg = err.to_string();
        assert!(msg.contains("actuators.wob") && msg.contains(file), "{msg}");
        scenario("lab-wob-actuator").check_requirements(&c, file).expect("has [actuators.wob]");
    }
}

/// Lab WOB scenario (lab-exp-speed12 plus a hoist): d-oskil suppresses stick-slip; the
/// same PI loop with the WOB law switched off (wob_gain = 0) does not, so the WOB is the
/// mechanism. The WOB stays in the band, is lowered during the start-up, and is back at
/// the nominal in the window. The observer (surface signals only) follows the bit.
#[test]
fn d_oskil_suppresses_lab_stick_slip_through_the_wob() {
    let spec = scenario("lab-wob-actuator");
    let band = spec.wob_actuator.map(|w| (w.min, w.max)).unwrap();
    let run = |s: DOskilSpec| {
        let mut c = DOskil::new("d-oskil", s);
        let out = stickslip::engine::simulate(&spec, &mut c, &LoopOptions::default()).expect("run completes");
        let m = stickslip::metrics::compute(&out.trace, spec.sim.window, &stickslip::engine::metrics_context(&spec))
            .unwrap();
        (c, out, m)
    };
    let (_, out, m) = run(spec_of(FILE));
    println!(
        "d-oskil: sticks {} ssi {:.3e} mean {:.4} energy/rad {:?}",
        m.bit_sticks, m.ssi, m.bit_speed_mean, m.energy_per_rad
    );
    assert!(!m.bit_sticks && m.ssi <= 0.1, "ssi {}", m.ssi);
    assert!((m.bit_speed_mean - 12.0).abs() < 0.05);
    let tr = &out.trace;
    assert!(tr.wob.iter().all(|&w| w >= band.0 - 1e-9 && w <= band.1 + 1e-9));
    let lowest = tr.wob.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(lowest < 0.9 * spec.operation.wob, "the WOB was lowered (lowest {lowest})");
    let in_window: Vec<f64> = (0..tr.len()).filter(|&i| tr.t[i] >= spec.sim.window.0).map(|i| tr.wob[i]).collect();
    assert!(
        in_window.iter().all(|&w| (w - spec.operation.wob).abs() < 0.01 * spec.operation.wob),
        "WOB restored in the window"
    );

    let (_, _, m0) = run(DOskilSpec { wob_gain: 0.0, ..spec_of(FILE) });
    println!("PI alone (wob_gain = 0): sticks {} ssi {:.3}", m0.bit_sticks, m0.ssi);
    assert!(m0.bit_sticks, "without the WOB law the same PI loop leaves stick-slip");

    // Observer accuracy on the closed loop: replay and compare with the true bit speed.
    let mut c = DOskil::new("d-oskil", spec_of(FILE));
    let mut worst = 0.0_f64;
    let mut probe = Probe { inner: &mut c, errs: Vec::new() };
    let out = stickslip::engine::simulate(&spec, &mut probe, &LoopOptions::default()).unwrap();
    // estimate at sample k vs the recorded bit speed at t_k (sample rows)
    let rows: Vec<usize> = (0..out.trace.len()).filter(|&i| !out.trace.is_event[i]).collect();
    for (k, &est) in probe.errs.iter().enumerate() {
        if let Some(&i) = rows.get(k) {
            if out.trace.t[i] > 20.0 {
                worst = worst.max((est - out.trace.w_b[i]).abs());
            }
        }
    }
    println!("observer: worst |w_b^ - w_b| after 20 s = {worst:.3e} rad/s");
    assert!(worst < 0.05 * 12.0, "observer error {worst}");
}

struct Probe<'a> {
    inner: &'a mut DOskil,
    errs: Vec<f64>,
}

impl Controller for Probe<'_> {
    fn name(&self) -> &str {
        "probe"
    }
    fn reset(&mut self, ctx: &stickslip::control::ControlContext) -> Result<(), stickslip::control::ControlError> {
        self.inner.reset(ctx)
    }
    fn update(
        &mut self,
        tick: stickslip::control::Tick,
        y: &stickslip::control::Measurement,
    ) -> stickslip::control::Command {
        let c = self.inner.update(tick, y);
        self.errs.push(self.inner.bit_speed_estimate());
        c
    }
}

/// Field WOB scenario (field-low-speed1 plus a hoist, 1 rad/s): the slip equilibrium is
/// unstable even at the band's lowest WOB, and d-oskil does not suppress it (recorded
/// here so the bench's entry is not a surprise); the WOB stays in the band.
#[test]
fn d_oskil_on_the_field_wob_scenario_stays_in_band() {
    let spec = scenario("field-wob-actuator");
    let band = spec.wob_actuator.map(|w| (w.min, w.max)).unwrap();
    let mut c = DOskil::new("d-oskil", spec_of(FILE));
    let out = stickslip::engine::simulate(&spec, &mut c, &LoopOptions::default()).expect("run completes");
    let m =
        stickslip::metrics::compute(&out.trace, spec.sim.window, &stickslip::engine::metrics_context(&spec)).unwrap();
    println!("field d-oskil: sticks {} ssi {:.3}", m.bit_sticks, m.ssi);
    assert!(out.trace.wob.iter().all(|&w| w >= band.0 - 1e-6 && w <= band.1 + 1e-6));
    assert!(out.trace.u.iter().all(|u| u.is_finite()));
}
