//! The FMU (issue 20) from Rust: the archive, the model description, the instance's
//! FMI state machine and its stepping. The C ABI is exercised through FMPy
//! (python/tests/test_fmu.py).

mod common;

use stickslip::fmu::{self, zip, Embedded, FmuStatus, Instance, VarKind};

const FIG3: &str = "scenarios/paper-fig3-u7.4.toml";

fn embedded(path: &str, sets: &[&str]) -> Embedded {
    Embedded {
        scenario_text: std::fs::read_to_string(common::repo(path)).unwrap(),
        scenario_file: path.to_string(),
        overrides: sets.iter().map(|s| s.to_string()).collect(),
    }
}

fn instance(path: &str, sets: &[&str]) -> Instance {
    Instance::new(embedded(path, sets), fmu::stepper::stepper).unwrap()
}

fn vr(i: &Instance, name: &str) -> u32 {
    i.variables().iter().find(|v| v.name == name).unwrap_or_else(|| panic!("no {name}")).vr
}

#[test]
fn archive_holds_the_description_library_and_scenario() {
    let e = embedded(FIG3, &["operation.wob=90"]);
    let lib = b"\x7fELF not really a library".to_vec();
    let z = fmu::package(&e, &lib).unwrap();
    let entries = zip::read_stored(&z).unwrap();
    let names: Vec<&str> = entries.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "modelDescription.xml",
            "binaries/linux64/stickslip_paper_fig3_u7_4.so",
            "resources/scenario.toml",
            "resources/stickslip-fmu.toml"
        ]
    );
    assert_eq!(entries[1].1, lib);
    assert_eq!(entries[2].1, e.scenario_text.as_bytes());
    // The settings read back to the same embedding (hence the same GUID).
    let back = Embedded::from_resources(e.scenario_text.clone(), std::str::from_utf8(&entries[3].1).unwrap()).unwrap();
    assert_eq!(back, e);
    // Deterministic, byte for byte; the GUID depends on the overrides.
    assert_eq!(z, fmu::package(&e, &lib).unwrap());
    assert_ne!(e.guid(), embedded(FIG3, &[]).guid());
    // A bad override is an input error naming the key, and no archive.
    let err = fmu::package(&embedded(FIG3, &["plant.J_r=-1"]), &lib).unwrap_err();
    assert!(err.to_string().contains("plant.J_r"), "{err}");
}

#[test]
fn model_description_declares_every_variable_with_units() {
    let spec = stickslip::input::ScenarioSpec::load(&common::repo(FIG3), &[]).unwrap();
    let xml = fmu::model_description(&spec, "{g}", "id");
    let vars = fmu::variables(&spec);
    let names: Vec<&str> = vars.iter().map(|v| v.name).collect();
    for n in ["u", "surface_speed", "surface_angle", "string_torque", "motor_torque", "wob", "w_r", "w_b", "phi_r"] {
        assert!(names.contains(&n), "{n}");
    }
    // No WOB actuator and no downhole sensor in Fig. 3: no wob_command, no bit_speed_measured.
    assert!(!names.contains(&"wob_command") && !names.contains(&"bit_speed_measured"));
    assert_eq!(xml.matches("<ScalarVariable ").count(), vars.len());
    // Every unit used is defined; value references are unique.
    for v in &vars {
        if let Some(u) = v.unit {
            assert!(xml.contains(&format!(r#"<Unit name="{u}">"#)), "{u}");
        }
        assert_eq!(vars.iter().filter(|w| w.vr == v.vr && w.ty == v.ty).count(), 1, "{}", v.name);
    }
    // The open-loop input is the start of u; the parameters start at the scenario's values.
    assert!(xml.contains(r#"<Real unit="N.m" start="7.4"/>"#), "{xml}");
    assert!(xml.contains(r#"name="plant.J_r""#) && xml.contains(r#"min="0.0" start="0.518""#));
    assert!(xml.contains(r#"<DefaultExperiment startTime="0.0" stopTime="200.0" stepSize="0.1"/>"#));
    // The WOB-actuator lab scenario with a downhole sensor adds both.
    let spec = stickslip::input::ScenarioSpec::load(&common::repo("scenarios/lab-wob-actuator.toml"), &[]).unwrap();
    let names: Vec<&str> = fmu::variables(&spec).iter().map(|v| v.name).collect();
    assert!(names.contains(&"wob_command"));
}

#[test]
fn state_machine_refuses_misuse_with_the_variable_named() {
    let mut i = instance(FIG3, &[]);
    let u = vr(&i, "u");
    let err = i.set_real(u, 7.0).unwrap_err();
    assert!(err.message.contains("input u") && err.status == FmuStatus::Error, "{err}");
    assert!(i.get_real(vr(&i, "w_b")).is_err());
    let err = i.set_real(vr(&i, "plant.J_b"), 0.0).unwrap_err();
    assert!(err.message.contains("plant.J_b = 0") && err.message.contains("> 0"), "{err}");
    // mu_c above mu_s: each value in range, the pair refused when initialisation ends.
    i.set_real(vr(&i, "friction.bit.mu_c"), 0.9).unwrap();
    i.enter_initialization().unwrap();
    let err = i.exit_initialization().unwrap_err();
    assert!(err.message.contains("friction.bit.mu"), "{err}");
    i.reset();
    i.enter_initialization().unwrap();
    i.exit_initialization().unwrap();
    assert!(i.do_step(0.0, -1.0).unwrap_err().message.contains("communicationStepSize = -1"));
    assert!(i.do_step(0.0, f64::NAN).is_err());
    assert!(i.do_step(1.0, 0.1).unwrap_err().message.contains("currentCommunicationPoint = 1"));
    i.do_step(0.0, 0.1).unwrap();
    assert!(i.set_real(vr(&i, "plant.k"), 0.08).unwrap_err().message.contains("fixed"));
}

/// Outputs of the Fig. 3 FMU stepped to 30 s with communication step `h` (u = 7.4 held).
fn stepped(h: f64, every: usize) -> Vec<(f64, f64, f64, f64)> {
    let mut i = instance(FIG3, &[]);
    i.enter_initialization().unwrap();
    i.set_real(vr(&i, "u"), 7.4).unwrap();
    i.exit_initialization().unwrap();
    let names = ["w_b", "phi_b", "bit_stuck_time", "energy_input"];
    let refs: Vec<u32> = names.iter().map(|n| vr(&i, n)).collect();
    let mut out = Vec::new();
    let n = (30.0 / h).round() as usize;
    for k in 0..n {
        i.do_step(k as f64 * h, h).unwrap();
        if (k + 1) % every == 0 {
            let g: Vec<f64> = refs.iter().map(|&r| i.get_real(r).unwrap()).collect();
            out.push((g[0], g[1], g[2], g[3]));
        }
    }
    out
}

#[test]
fn any_communication_step_gives_the_same_trajectory() {
    // 0.1 s (the scenario's Ts) against 0.025 s and 0.5 s: the plant integrates
    // exactly with events inside each step, so the trajectory at the common instants
    // (every 0.5 s) agrees to the event solver's tolerance, sticks included (measured:
    // 1.4e-10 rad/s, 2.3e-12 s of stuck time, 1.4e-8 J of input work over 60 s).
    let a = stepped(0.1, 5);
    let b = stepped(0.025, 20);
    let c = stepped(0.5, 1);
    assert_eq!(a.len(), 60);
    let stuck = a.last().unwrap().2;
    assert!(stuck > 5.0, "the bit sticks in the first 30 s: {stuck}");
    for other in [&b, &c] {
        for (x, y) in a.iter().zip(other.iter()) {
            assert!((x.0 - y.0).abs() <= 1e-8, "w_b {x:?} {y:?}");
            assert!((x.1 - y.1).abs() <= 1e-8, "phi_b {x:?} {y:?}");
            assert!((x.2 - y.2).abs() <= 1e-9, "stuck time {x:?} {y:?}");
            assert!((x.3 - y.3).abs() <= 1e-9 * x.3.max(1.0), "energy {x:?} {y:?}");
        }
    }
    let params = instance(FIG3, &[]).variables().iter().filter(|v| matches!(v.kind, VarKind::Param(_))).count();
    assert_eq!(params, 11);
}
