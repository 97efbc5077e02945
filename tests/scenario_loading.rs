//! Scenario files -> validated specs: the documented format, defaults, `--set`
//! overrides, operation steps, and one test per bad-input rule (error names file and key).

use std::path::Path;

mod common;

use approx::assert_relative_eq;
use stickslip::control::ControllerSpec;
use stickslip::error::InputError;
use stickslip::input::{load_controller, ScenarioSpec, SolverKind};
use stickslip::plant::SlipLaw;

const FILE: &str = "scenarios/contract-lab.toml";

/// The scenario of `contract/check` (DESIGN.md "Files").
const CONTRACT: &str = common::lab!(
    "name = \"contract-lab\"\ndescription = \"laboratory plant of eq. (10), Coulomb friction (5), open loop\"\n\
     [sim]\nduration = 60.0\nsample_time = 0.01\nwindow = [30.0, 60.0]\nsolver = \"event\"\n"
);

fn load(text: &str, sets: &[&str]) -> Result<ScenarioSpec, InputError> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    ScenarioSpec::from_toml_str(text, FILE, &sets)
}

/// Replaces the first line starting with `from` (whole line) by `to` ("" deletes it).
fn edit(from: &str, to: &str) -> String {
    let mut done = false;
    let out: Vec<String> = CONTRACT
        .lines()
        .filter_map(|l| {
            if !done && l.trim_start().starts_with(from) {
                done = true;
                (!to.is_empty()).then(|| to.to_string())
            } else {
                Some(l.to_string())
            }
        })
        .collect();
    assert!(done, "test bug: no line starts with {from:?}");
    out.join("\n") + "\n"
}

/// Asserts an InputError on `key`, blamed on the scenario file, whose message contains `needle`.
#[track_caller]
fn bad(r: Result<ScenarioSpec, InputError>, key: &str, needle: &str) -> InputError {
    let e = r.expect_err("expected an InputError");
    assert_eq!(e.key.as_deref(), Some(key), "wrong key in {e}");
    assert_eq!(e.file, FILE, "{e}");
    let text = e.to_string();
    assert!(text.contains(FILE), "Display must name the file: {text}");
    assert!(text.contains(key), "Display must name the key: {text}");
    assert!(text.contains(needle), "message should contain {needle:?}: {text}");
    e
}

#[allow(unreachable_patterns)]
fn open_loop_u(c: &ControllerSpec) -> f64 {
    match c {
        ControllerSpec::OpenLoop(o) => o.u,
        other => panic!("expected open-loop, got {other:?}"),
    }
}

fn line_of(text: &str, starts: &str) -> usize {
    text.lines().position(|l| l.trim_start().starts_with(starts)).unwrap() + 1
}

#[test]
fn contract_scenario_loads_with_expected_values() {
    let s = load(CONTRACT, &[]).unwrap();
    assert_eq!(s.name, "contract-lab");
    assert!(s.description.starts_with("laboratory plant"));
    assert_eq!(s.file, FILE);
    assert_eq!(s.sim.duration, 60.0);
    assert_eq!(s.sim.sample_time, 0.01);
    assert_eq!(s.sim.window, (30.0, 60.0));
    assert_eq!(s.sim.solver, SolverKind::Event);
    assert_eq!(s.sim.step, None);
    assert_eq!((s.sim.rtol, s.sim.atol), (1e-10, 1e-12));
    assert_eq!(s.sim.samples(), 6000);
    let p = s.plant;
    assert_eq!((p.j_r, p.j_b, p.k, p.c, p.c_r, p.c_b, p.k_m), (0.518, 0.0318, 0.073, 0.0001, 0.18, 0.03, 1.0));
    assert_eq!((s.rotary.t_s, s.rotary.t_c, s.rotary.law, s.rotary.d_v), (0.3, 0.05, SlipLaw::Coulomb, 1e-6));
    assert_eq!((s.bit.mu_s, s.bit.mu_c, s.bit.r_b, s.bit.law), (0.8, 0.5, 0.1, SlipLaw::Coulomb));
    assert_eq!(s.operation.wob, 100.0);
    assert_eq!(s.operation.speed_ref, None);
    assert!(s.operation.steps.is_empty());
    let tb = s.bit_friction_at(0.0);
    assert_relative_eq!(tb.t_s, 8.0, max_relative = 1e-12);
    assert_relative_eq!(tb.t_c, 5.0, max_relative = 1e-12);
    assert_eq!(open_loop_u(&s.controller), 7.4);
    assert_eq!(s.controller.kind(), "open-loop");
    assert_eq!(s.initial, [0.0; 4]);
    assert!(s.wob_actuator.is_none());
    assert!(s.sensors.bit_speed.is_none());
    assert_eq!(s.sensors.seed, 0);
    assert!(s.validate().is_ok());
}

#[test]
fn defaults_apply_when_keys_are_omitted() {
    let text = edit("window", "");
    let text = text.replace("description = \"laboratory plant of eq. (10), Coulomb friction (5), open loop\"\n", "");
    let text = text.replace("k_m = 1.0\n", "").replace("solver = \"event\"\n", "");
    let s = load(&text, &[]).unwrap();
    assert_eq!(s.description, "");
    assert_eq!(s.sim.window, (0.0, 60.0));
    assert_eq!(s.sim.solver, SolverKind::Event);
    assert_eq!(s.plant.k_m, 1.0);
    assert_eq!(s.actuator.u_min, f64::NEG_INFINITY);
    assert_eq!(s.actuator.u_max, f64::INFINITY);
    assert_eq!(s.actuator.du_max, f64::INFINITY);
    assert_eq!(s.sensors.surface_speed_noise_std, 0.0);
    assert_eq!(s.sensors.surface_torque_noise_std, 0.0);
    assert_eq!(s.bit.d_v, 1e-6);
}

#[test]
fn integers_are_accepted_where_floats_are_expected() {
    let text = CONTRACT
        .replace("wob = 100.0", "wob = 100")
        .replace("duration = 60.0", "duration = 60")
        .replace("window = [30.0, 60.0]", "window = [30, 60]")
        .replace("u = 7.4", "u = 7");
    let s = load(&text, &[]).unwrap();
    assert_eq!(s.operation.wob, 100.0);
    assert_eq!(s.sim.duration, 60.0);
    assert_eq!(s.sim.window, (30.0, 60.0));
    assert_eq!(open_loop_u(&s.controller), 7.0);
}

#[test]
fn full_featured_scenario_loads() {
    let text = format!(
        "{}\n{}",
        CONTRACT
            .replace("law = \"coulomb\"\nmu_s", "law = \"exponential\"\ngamma = 0.9\nD_v = 1e-5\nmu_s")
            .replace("[plant]", "[plant]\nu_min = -20\nu_max = 20\ndu_max = 100"),
        r#"[sensors]
bit_speed = { delay = 0.5, noise_std = 0.01 }
surface_speed_noise_std = 0.001
seed = 42
[actuators.wob]
time_constant = 2.0
rate_limit = 50
min = 20
max = 200
[initial]
w_r = 1.0
w_b = 0.5
"#
    );
    let s = load(&text, &[]).unwrap();
    assert_eq!(s.bit.law, SlipLaw::Exponential { gamma: 0.9 });
    assert_eq!(s.bit.d_v, 1e-5);
    assert_eq!((s.actuator.u_min, s.actuator.u_max, s.actuator.du_max), (-20.0, 20.0, 100.0));
    let b = s.sensors.bit_speed.unwrap();
    assert_eq!((b.delay, b.noise_std), (0.5, 0.01));
    assert_eq!(s.sensors.surface_speed_noise_std, 0.001);
    assert_eq!(s.sensors.seed, 42);
    let w = s.wob_actuator.unwrap();
    assert_eq!((w.time_constant, w.rate_limit, w.min, w.max), (2.0, 50.0, 20.0, 200.0));
    assert_eq!(s.initial, [0.0, 1.0, 0.0, 0.5]);
}

#[test]
fn quotient_rotary_law_needs_gamma() {
    let text = CONTRACT.replacen("law = \"coulomb\"", "law = \"quotient\"\ngamma = 2", 1);
    assert_eq!(load(&text, &[]).unwrap().rotary.law, SlipLaw::Quotient { gamma: 2.0 });
    let text = CONTRACT.replacen("law = \"coulomb\"", "law = \"quotient\"", 1);
    bad(load(&text, &[]), "friction.rotary.gamma", "missing");
    let text = CONTRACT.replacen("law = \"coulomb\"", "law = \"coulomb\"\ngamma = 2", 1);
    bad(load(&text, &[]), "friction.rotary.gamma", "only allowed");
    let text = CONTRACT.replacen("law = \"coulomb\"", "law = \"quotient\"\ngamma = 0", 1);
    bad(load(&text, &[]), "friction.rotary.gamma", "> 0");
    let text = CONTRACT.replacen("law = \"coulomb\"", "law = \"stribeck\"", 1);
    bad(load(&text, &[]), "friction.rotary.law", "coulomb, quotient, exponential");
}

#[test]
fn set_overrides_nested_keys() {
    let s = load(CONTRACT, &["friction.bit.mu_s=0.7", "operation.wob=50", "controller.u=8.3", "sim.window=[10,20]"])
        .unwrap();
    assert_eq!(s.bit.mu_s, 0.7);
    assert_eq!(s.operation.wob, 50.0);
    assert_eq!(open_loop_u(&s.controller), 8.3);
    assert_eq!(s.sim.window, (10.0, 20.0));
    // later overrides win; whitespace around = is fine
    let s = load(CONTRACT, &["operation.wob = 50", "operation.wob=60"]).unwrap();
    assert_eq!(s.operation.wob, 60.0);
}

#[test]
fn set_can_add_keys_and_tables_the_file_omits() {
    let s = load(CONTRACT, &["sim.solver=fixed-step", "sim.step=0.001", "initial.w_b=0.25", "operation.speed_ref=5"])
        .unwrap();
    assert_eq!(s.sim.solver, SolverKind::FixedStep);
    assert_eq!(s.sim.step, Some(0.001));
    assert_eq!(s.sim.steps_per_sample(), Some(10));
    assert_eq!(s.initial[3], 0.25);
    assert_eq!(s.operation.speed_ref, Some(5.0));
    let s = load(CONTRACT, &["sensors.bit_speed={ delay = 0.2, noise_std = 0 }"]).unwrap();
    assert_eq!(s.sensors.bit_speed.unwrap().delay, 0.2);
    let s = load(CONTRACT, &["sim.solver=\"fixed-step\"", "sim.step=0.0025"]).unwrap();
    assert_eq!(s.sim.solver, SolverKind::FixedStep);
}

#[test]
fn bad_set_is_an_input_error_naming_set() {
    let sets: &[(&str, &str, &str)] = &[
        ("plant.J_rx=1", "plant.J_rx", "unknown key"),
        ("plantx.J_r=1", "plantx", "unknown key"),
        ("friction.bit.mu_s=1.5", "friction.bit.mu_s", "(0, 1)"),
        ("plant.J_r=-1", "plant.J_r", "> 0"),
        ("controller.v=1", "controller.v", "unknown key"),
        ("controller.u=nan", "controller.u", "finite"),
        ("controller.kind=magic", "controller.kind", "open-loop"),
        ("sim.solver=rk45", "sim.solver", "event, exact, fixed-step"),
        ("sim.window=[10]", "sim.window", "an array of 2 elements"),
        ("sim.window=[50,40]", "sim.window", "t_start < t_end"),
        ("plant.J_r.x=1", "plant.J_r.x", "not a table"),
        ("operation.wob=1e", "operation.wob", "not a valid value"),
        ("operation.wob=[1,", "operation.wob", "not a valid value"),
        ("operation.wob=", "operation.wob", "missing VALUE"),
        ("operation.steps[0].wob=3", "operation.steps[0].wob", "does not exist"),
        ("operation..wob=3", "operation..wob", "dotted key"),
    ];
    for (set, key, needle) in sets {
        let e = load(CONTRACT, &[set]).expect_err(set);
        assert_eq!(e.file, "--set", "{set}: {e}");
        assert_eq!(e.key.as_deref(), Some(*key), "{set}: {e}");
        assert!(e.to_string().contains(needle), "{set}: {e}");
        assert!(e.to_string().contains("--set"), "{set}: {e}");
    }
    let e = load(CONTRACT, &["operation.wob"]).unwrap_err();
    assert_eq!(e.file, "--set");
    assert!(e.to_string().contains("KEY=VALUE"), "{e}");
    // An override that leads to a missing key elsewhere blames that key in the file.
    let e = load(CONTRACT, &["sim.solver=fixed-step"]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("sim.step"));
    assert_eq!(e.file, FILE);
}

#[test]
fn set_indexes_operation_steps() {
    let text = format!("{CONTRACT}[[operation.steps]]\nat = 10\nwob = 80\n[[operation.steps]]\nat = 20\nmu_c = 0.4\n");
    let s = load(&text, &["operation.steps.1.mu_c=0.3", "operation.steps[0].wob=70"]).unwrap();
    assert_eq!(s.operation.steps[1].mu_c, Some(0.3));
    assert_eq!(s.operation.steps[0].wob, Some(70.0));
    let e = load(&text, &["operation.steps[2].wob=1"]).unwrap_err();
    assert_eq!(e.file, "--set");
    assert!(e.message.contains("out of range"), "{e}");
}

#[test]
fn operation_steps_schedule_wob_and_friction() {
    let text = format!(
        "{}[[operation.steps]]\nat = 10\nwob = 80\n[[operation.steps]]\nat = 20.5\nmu_s = 0.6\nmu_c = 0.4\nspeed_ref = 3\n",
        CONTRACT.replace("wob = 100.0", "wob = 100.0\nspeed_ref = 2")
    );
    let s = load(&text, &[]).unwrap();
    assert_eq!(s.operation.steps.len(), 2);
    assert_eq!(s.operation.steps[0].at, 10.0);
    assert_eq!(s.operation.steps[0].wob, Some(80.0));
    assert_eq!(s.operation.steps[1].mu_s, Some(0.6));
    let p = s.operating_point_at(5.0);
    assert_eq!((p.wob, p.mu_s, p.mu_c, p.speed_ref), (100.0, 0.8, 0.5, Some(2.0)));
    let p = s.operating_point_at(10.0);
    assert_eq!((p.wob, p.mu_s, p.mu_c, p.speed_ref), (80.0, 0.8, 0.5, Some(2.0)));
    let p = s.operating_point_at(59.0);
    assert_eq!((p.wob, p.mu_s, p.mu_c, p.speed_ref), (80.0, 0.6, 0.4, Some(3.0)));
    let f = s.bit_friction_at(30.0);
    assert_relative_eq!(f.t_s, 0.6 * 80.0 * 0.1, max_relative = 1e-12);
    assert_relative_eq!(f.t_c, 0.4 * 80.0 * 0.1, max_relative = 1e-12);
}

#[test]
fn bad_operation_steps() {
    let with = |steps: &str| format!("{CONTRACT}{steps}");
    bad(load(&with("[[operation.steps]]\nat = 10\n"), &[]), "operation.steps[0]", "at least one");
    bad(load(&with("[[operation.steps]]\nwob = 10\n"), &[]), "operation.steps[0].at", "missing");
    bad(load(&with("[[operation.steps]]\nat = 60\nwob = 10\n"), &[]), "operation.steps[0].at", "[0, sim.duration)");
    bad(load(&with("[[operation.steps]]\nat = -1\nwob = 10\n"), &[]), "operation.steps[0].at", "[0, sim.duration)");
    bad(
        load(&with("[[operation.steps]]\nat = 10\nwob = 10\n[[operation.steps]]\nat = 10\nwob = 20\n"), &[]),
        "operation.steps[1].at",
        "strictly increasing",
    );
    bad(load(&with("[[operation.steps]]\nat = 10\nwob = -1\n"), &[]), "operation.steps[0].wob", ">= 0");
    load(&with("[[operation.steps]]\nat = 10\nwob = 0\n"), &[]).expect("wob = 0 is the bit off bottom");
    // mu_c above the (unchanged) mu_s = 0.8: the step's mu_c is to blame
    bad(load(&with("[[operation.steps]]\nat = 10\nmu_c = 0.9\n"), &[]), "operation.steps[0].mu_c", "mu_c");
    bad(load(&with("[[operation.steps]]\nat = 10\nmu_s = 1.2\n"), &[]), "operation.steps[0].mu_s", "(0, 1)");
    let e =
        bad(load(&with("[[operation.steps]]\nat = 10\nwobb = 3\n"), &[]), "operation.steps[0].wobb", "allowed keys");
    assert_eq!(e.line, Some(CONTRACT.lines().count() + 3));
}

#[test]
fn unknown_key_at_any_level_names_key_and_line() {
    // the contract's own negative check: J_rx instead of J_r
    let text = edit("J_r", "J_rx = 0.518");
    let e = bad(load(&text, &[]), "plant.J_rx", "allowed keys: model, J_r, J_b, k, c, c_r, c_b, k_m");
    assert_eq!(e.line, Some(line_of(&text, "J_rx")));
    let text = format!("nme = 1\n{CONTRACT}");
    let e = bad(load(&text, &[]), "nme", "unknown key");
    assert_eq!(e.line, Some(1));
    let text = CONTRACT.replace("[controller]", "[controller]\ngain = 3");
    let e = bad(load(&text, &[]), "controller.gain", "unknown key `gain` for kind `open-loop`, allowed: u");
    assert_eq!(e.line, Some(line_of(&text, "gain")));
    let text = CONTRACT.replace("R_b = 0.1", "R_b = 0.1\nradius = 0.1");
    bad(load(&text, &[]), "friction.bit.radius", "unknown key");
    let text = CONTRACT.replace("[friction.bit]", "[friction.bitt]\nx = 1\n[friction.bit]");
    bad(load(&text, &[]), "friction.bitt", "allowed keys: rotary, bit");
    let text = format!("{CONTRACT}[sensors]\nbit_speed = {{ delay = 0.1, lag = 2 }}\n");
    let e = bad(load(&text, &[]), "sensors.bit_speed.lag", "delay, noise_std");
    assert_eq!(e.line, Some(line_of(&text, "bit_speed")));
}

#[test]
fn missing_required_keys() {
    bad(load(&edit("name", ""), &[]), "name", "missing");
    bad(load(&edit("c_b", ""), &[]), "plant.c_b", "missing");
    bad(load(&edit("duration", ""), &[]), "sim.duration", "missing");
    bad(load(&edit("sample_time", ""), &[]), "sim.sample_time", "missing");
    bad(load(&edit("wob", ""), &[]), "operation.wob", "missing");
    bad(load(&edit("T_c", ""), &[]), "friction.rotary.T_c", "missing");
    bad(load(&edit("mu_s", ""), &[]), "friction.bit.mu_s", "missing");
    let e = bad(load(&edit("u = 7.4", ""), &[]), "controller.u", "missing");
    assert_eq!(e.line, Some(line_of(CONTRACT, "[controller]")));
    let e = bad(load(&edit("kind", ""), &[]), "controller.kind", "open-loop");
    assert!(e.line.is_some());
    let text = CONTRACT.split("[controller]").next().unwrap().to_string();
    bad(load(&text, &[]), "controller", "missing");
    let text = CONTRACT.replace("[friction.bit]\nlaw = \"coulomb\"\nmu_s = 0.8\nmu_c = 0.5\nR_b = 0.1\n", "");
    bad(load(&text, &[]), "friction.bit", "missing");
}

#[test]
fn wrong_types() {
    bad(load(&edit("J_b", "J_b = \"heavy\""), &[]), "plant.J_b", "expected a number, found a string");
    bad(load(&edit("name", "name = 3"), &[]), "name", "expected a string");
    bad(load(&edit("window", "window = 30"), &[]), "sim.window", "expected an array of 2 elements");
    bad(load(&edit("window", "window = [30, \"end\"]"), &[]), "sim.window[1]", "expected a number");
    bad(load(&edit("solver", "solver = true"), &[]), "sim.solver", "expected a string");
    bad(load(&edit("wob", "wob = [1]"), &[]), "operation.wob", "expected a number");
    let e = bad(load(&edit("u = 7.4", "u = \"seven\""), &[]), "controller.u", "expected a number, found a string");
    assert_eq!(e.line, Some(line_of(CONTRACT, "u = 7.4")));
    bad(load(&edit("kind", "kind = 3"), &[]), "controller.kind", "open-loop");
    let text = CONTRACT.replace("[plant]", "plant = 3\n[plantx]");
    assert!(load(&text, &[]).is_err());
    bad(load(&format!("{CONTRACT}[sensors]\nseed = -1\n"), &[]), "sensors.seed", "integer >= 0");
    bad(load(&format!("{CONTRACT}[sensors]\nseed = 1.5\n"), &[]), "sensors.seed", "integer >= 0");
}

#[test]
fn nan_and_inf_literals_are_rejected_with_the_key() {
    for lit in ["nan", "inf", "-inf", "+nan"] {
        bad(load(&edit("J_r", &format!("J_r = {lit}")), &[]), "plant.J_r", "finite");
        bad(load(&edit("wob", &format!("wob = {lit}")), &[]), "operation.wob", "finite");
        bad(load(&edit("u = 7.4", &format!("u = {lit}")), &[]), "controller.u", "finite");
        bad(load(&edit("window", &format!("window = [0, {lit}]")), &[]), "sim.window", "finite");
    }
    bad(load(&CONTRACT.replace("[plant]", "[plant]\nu_max = inf"), &[]), "plant.u_max", "finite");
}

#[test]
fn non_physical_plant_values() {
    bad(load(&edit("J_r", "J_r = 0"), &[]), "plant.J_r", "> 0");
    bad(load(&edit("J_b", "J_b = -0.1"), &[]), "plant.J_b", "> 0");
    bad(load(&edit("k =", "k = 0"), &[]), "plant.k", "> 0");
    bad(load(&edit("k =", "k = -1"), &[]), "plant.k", "> 0");
    bad(load(&edit("c_r", "c_r = -0.1"), &[]), "plant.c_r", ">= 0");
    bad(load(&edit("c_b", "c_b = -1e-9"), &[]), "plant.c_b", ">= 0");
    bad(load(&edit("k_m", "k_m = 0"), &[]), "plant.k_m", "> 0");
    bad(load(&CONTRACT.replace("[plant]", "[plant]\nu_min = 5\nu_max = 5"), &[]), "plant.u_max", "> plant.u_min");
    bad(load(&CONTRACT.replace("[plant]", "[plant]\ndu_max = 0"), &[]), "plant.du_max", "> 0");
}

#[test]
fn non_physical_friction_values() {
    let e = bad(load(&edit("T_c", "T_c = 0.5"), &[]), "friction.rotary.T_s", ">= T_c");
    assert_eq!(e.line, Some(line_of(CONTRACT, "T_s")));
    bad(load(&edit("T_c", "T_c = -0.5"), &[]), "friction.rotary.T_c", ">= 0");
    bad(load(&edit("mu_s", "mu_s = 1.0"), &[]), "friction.bit.mu_s", "(0, 1)");
    bad(load(&edit("mu_s", "mu_s = 1.5"), &[]), "friction.bit.mu_s", "(0, 1)");
    bad(load(&edit("mu_c", "mu_c = 0"), &[]), "friction.bit.mu_c", "(0, 1)");
    bad(load(&edit("mu_c", "mu_c = -0.2"), &[]), "friction.bit.mu_c", "(0, 1)");
    bad(load(&edit("mu_c", "mu_c = 0.9"), &[]), "friction.bit.mu_s", ">= mu_c");
    bad(load(&edit("R_b", "R_b = 0"), &[]), "friction.bit.R_b", "> 0");
    bad(load(&CONTRACT.replace("R_b = 0.1", "R_b = 0.1\nD_v = 0"), &[]), "friction.bit.D_v", "> 0");
    load(&edit("wob", "wob = 0"), &[]).expect("wob = 0: bit off bottom");
    bad(load(&edit("wob", "wob = -100"), &[]), "operation.wob", ">= 0");
}

#[test]
fn sim_rules() {
    bad(load(&edit("sample_time", "sample_time = 0"), &[]), "sim.sample_time", "> 0");
    bad(load(&edit("sample_time", "sample_time = -0.01"), &[]), "sim.sample_time", "> 0");
    bad(load(&edit("sample_time", "sample_time = 61"), &[]), "sim.sample_time", "<= sim.duration");
    bad(load(&edit("duration", "duration = 0"), &[]), "sim.duration", "> 0");
    bad(load(&edit("window", "window = [30, 61]"), &[]), "sim.window", "<= sim.duration");
    bad(load(&edit("window", "window = [-1, 30]"), &[]), "sim.window", "0 <= t_start");
    bad(load(&edit("window", "window = [30, 30]"), &[]), "sim.window", "t_start < t_end");
    bad(load(&edit("window", "window = [30.001, 30.009]"), &[]), "sim.window", "2 sample instants");
    assert!(load(&edit("window", "window = [30.0, 30.01]"), &[]).is_ok());
    bad(load(&edit("window", "window = [1, 2, 3]"), &[]), "sim.window", "an array of 2 elements");
    bad(load(&edit("sample_time", "sample_time = 1e-12"), &[]), "sim.sample_time", "samples");
    let fixed = |step: &str| CONTRACT.replace("solver = \"event\"", &format!("solver = \"fixed-step\"\n{step}"));
    bad(load(&fixed(""), &[]), "sim.step", "missing");
    bad(load(&fixed("step = 0.003"), &[]), "sim.step", "integer multiple");
    bad(load(&fixed("step = 0.02"), &[]), "sim.step", "<= sim.sample_time");
    bad(load(&fixed("step = 0"), &[]), "sim.step", "> 0");
    assert_eq!(load(&fixed("step = 0.001"), &[]).unwrap().sim.steps_per_sample(), Some(10));
    assert_eq!(load(&fixed("step = 1e-4"), &[]).unwrap().sim.steps_per_sample(), Some(100));
    bad(load(&CONTRACT.replace("solver = \"event\"", "rtol = 0"), &[]), "sim.rtol", "(0, 1e-2]");
    bad(load(&CONTRACT.replace("solver = \"event\"", "atol = 0.1"), &[]), "sim.atol", "(0, 1e-2]");
    bad(load(&edit("solver", "solver = \"rk4\""), &[]), "sim.solver", "event, exact, fixed-step");
}

#[test]
fn sensor_and_actuator_rules() {
    let with = |extra: &str| format!("{CONTRACT}{extra}");
    bad(load(&with("[sensors]\nbit_speed = { delay = -1 }\n"), &[]), "sensors.bit_speed.delay", ">= 0");
    bad(load(&with("[sensors]\nbit_speed = { noise_std = -1 }\n"), &[]), "sensors.bit_speed.noise_std", ">= 0");
    bad(load(&with("[sensors]\nsurface_torque_noise_std = -1\n"), &[]), "sensors.surface_torque_noise_std", ">= 0");
    bad(load(&with("[sensors]\nbit_speed = 3\n"), &[]), "sensors.bit_speed", "expected a table");
    let act = |body: &str| with(&format!("[actuators.wob]\n{body}\n"));
    bad(
        load(&act("time_constant = 0\nrate_limit = 1\nmin = 10\nmax = 200"), &[]),
        "actuators.wob.time_constant",
        "> 0",
    );
    bad(load(&act("time_constant = 1\nrate_limit = -1\nmin = 10\nmax = 200"), &[]), "actuators.wob.rate_limit", "> 0");
    bad(load(&act("time_constant = 1\nrate_limit = 1\nmin = 0\nmax = 200"), &[]), "actuators.wob.min", "> 0");
    bad(
        load(&act("time_constant = 1\nrate_limit = 1\nmin = 10\nmax = 10"), &[]),
        "actuators.wob.max",
        "> actuators.wob.min",
    );
    bad(load(&act("time_constant = 1\nrate_limit = 1\nmin = 10\nmax = 50"), &[]), "operation.wob", "band");
    bad(load(&act("time_constant = 1\nrate_limit = 1\nmin = 10"), &[]), "actuators.wob.max", "missing");
    bad(load(&with("[initial]\nw_b = nan\n"), &[]), "initial.w_b", "finite");
    bad(load(&with("[initial]\nomega = 1\n"), &[]), "initial.omega", "phi_r, w_r, phi_b, w_b");
}

#[test]
fn controller_errors_list_kinds_and_name_fields() {
    let e = bad(load(&edit("kind", "kind = \"magic\""), &[]), "controller.kind", "unknown controller kind `magic`");
    for k in ControllerSpec::KINDS {
        assert!(e.message.contains(k), "{e}");
    }
    assert_eq!(e.line, Some(line_of(CONTRACT, "kind")));
    bad(load(&edit("u = 7.4", "u = nan"), &[]), "controller.u", "finite");
    bad(load(&edit("u = 7.4", "u = -inf"), &[]), "controller.u", "finite");
    let text = format!("controller = 3\n{}", CONTRACT.split("[controller]").next().unwrap());
    bad(load(&text, &[]), "controller", "expected a table");
    // Negative u is a valid open-loop command (reverse torque): accepted.
    assert!(load(&edit("u = 7.4", "u = -1"), &[]).is_ok());
}

#[test]
fn syntax_errors_give_a_line() {
    let text = CONTRACT.replace("k = 0.073", "k = = 0.073");
    let e = load(&text, &[]).unwrap_err();
    assert_eq!(e.file, FILE);
    assert_eq!(e.line, Some(line_of(&text, "k = =")));
    assert!(e.to_string().contains(FILE));
    let text = CONTRACT.replace("c = 0.0001", "c = 0.0001\nc = 0.0002");
    let e = load(&text, &[]).unwrap_err();
    assert!(e.line.is_some(), "{e}");
}

#[test]
fn load_reads_files_and_reports_missing_ones() {
    let dir = std::env::temp_dir().join(format!("stickslip-scenario-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("lab.toml");
    std::fs::write(&path, CONTRACT).unwrap();
    let s = ScenarioSpec::load(&path, &["operation.wob=90".into()]).unwrap();
    assert_eq!(s.file, path.display().to_string());
    assert_eq!(s.operation.wob, 90.0);
    std::fs::write(&path, CONTRACT.replace("J_r = 0.518", "J_r = 0")).unwrap();
    let e = ScenarioSpec::load(&path, &[]).unwrap_err();
    assert_eq!(e.file, path.display().to_string());
    assert!(e.to_string().contains("lab.toml"), "{e}");

    let e = ScenarioSpec::load(Path::new("/nonexistent/x.toml"), &[]).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/x.toml"), "{e}");

    let cpath = dir.join("open-7.toml");
    std::fs::write(&cpath, "kind = \"open-loop\"\nu = 7\n").unwrap();
    let (stem, spec) = load_controller(&cpath).unwrap();
    assert_eq!(stem, "open-7");
    assert_eq!(open_loop_u(&spec), 7.0);
    std::fs::write(&cpath, "kind = \"open-loop\"\nu = 7\nbias = 1\n").unwrap();
    let e = load_controller(&cpath).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("bias"));
    assert_eq!(e.line, Some(3));
    assert!(e.to_string().contains("open-7.toml"), "{e}");
    std::fs::write(&cpath, "kind = \"pidd\"\n").unwrap();
    let e = load_controller(&cpath).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("kind"));
    assert!(e.message.contains("open-loop"), "{e}");
    std::fs::write(&cpath, "kind = \"open-loop\"\nu = inf\n").unwrap();
    let e = load_controller(&cpath).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("u"));
    std::fs::write(&cpath, "kind = \"open-loop\"\n").unwrap();
    assert_eq!(load_controller(&cpath).unwrap_err().key.as_deref(), Some("u"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn shipped_scenario_and_controller_files_load() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut n = 0;
    for dir in ["scenarios", "controllers"] {
        let Ok(entries) = std::fs::read_dir(root.join(dir)) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.extension().and_then(|e| e.to_str()) != Some("toml") {
                continue;
            }
            if dir == "scenarios" {
                let s = ScenarioSpec::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"));
                assert!(s.validate().is_ok());
            } else {
                load_controller(&path).unwrap_or_else(|e| panic!("{e}"));
            }
            n += 1;
        }
    }
    assert!(n > 0, "no scenario files found");
}

#[test]
fn controller_file_overrides() {
    use stickslip::input::{split_controller_overrides, ControllerFile};
    let sets: Vec<String> =
        ["operation.wob=50", "controller.u=9", " controller.u=9.5"].iter().map(|s| s.to_string()).collect();
    let (scen, ctrl) = split_controller_overrides(&sets);
    assert_eq!(scen, vec!["operation.wob=50".to_string()]);
    assert_eq!(ctrl.len(), 2);
    let text = "kind = \"open-loop\"\nu = 7\n";
    let src = ControllerFile::parse(text, "c.toml").unwrap();
    let spec = src.with_overrides(&ctrl).unwrap();
    assert_eq!(open_loop_u(&spec), 9.5);
    let e = src.with_overrides(&["controller.u=nan".into()]).unwrap_err();
    assert_eq!((e.file.as_str(), e.key.as_deref()), ("--set", Some("controller.u")));
    let e = src.with_overrides(&["controller.gain=1".into()]).unwrap_err();
    assert_eq!((e.file.as_str(), e.key.as_deref()), ("--set", Some("controller.gain")));
    let e = src.with_overrides(&["controller.u=".into()]).unwrap_err();
    assert_eq!((e.file.as_str(), e.key.as_deref()), ("--set", Some("controller.u")));
    let e = src.with_overrides(&["operation.wob=1".into()]).unwrap_err();
    assert_eq!(e.file, "--set");
}

// ---------------------------------------------------------------------------------
// [nominal]: plant-model mismatch (the controller's context vs the simulated plant).

#[test]
fn nominal_defaults_to_the_true_plant() {
    use stickslip::engine::control_context;
    let s = load(CONTRACT, &[]).unwrap();
    assert_eq!(s.nominal, stickslip::input::NominalSpec::default());
    assert_eq!(s.nominal_plant(), s.plant);
    let ctx = control_context(&s);
    assert_eq!(ctx.plant, s.plant);
    assert_eq!(ctx.rotary_friction, (0.3, 0.05));
    assert_relative_eq!(ctx.bit_friction.0, 8.0, max_relative = 1e-12);
    assert_relative_eq!(ctx.bit_friction.1, 5.0, max_relative = 1e-12);
}

#[test]
fn nominal_values_reach_the_control_context_not_the_plant() {
    use stickslip::engine::control_context;
    let text = format!(
        "{CONTRACT}[nominal]\nJ_r = 0.4\nJ_b = 0.04\nk = 0.09\nc = 0.0002\nc_r = 0.2\nc_b = 0.02\nk_m = 1.1\nT_s_r = 0.4\nT_c_r = 0.1\nmu_s = 0.7\nmu_c = 0.4\n"
    );
    let s = load(&text, &[]).unwrap();
    // The simulated plant is untouched.
    assert_eq!(s.plant.j_r, 0.518);
    assert_eq!(s.rotary.t_s, 0.3);
    assert_eq!(s.bit.mu_s, 0.8);
    let ctx = control_context(&s);
    let p = ctx.plant;
    assert_eq!((p.j_r, p.j_b, p.k, p.c, p.c_r, p.c_b, p.k_m), (0.4, 0.04, 0.09, 0.0002, 0.2, 0.02, 1.1));
    assert_eq!(ctx.rotary_friction, (0.4, 0.1));
    // Bit levels at the initial WOB with the nominal coefficients: 0.7·100·0.1, 0.4·100·0.1.
    assert_relative_eq!(ctx.bit_friction.0, 7.0, max_relative = 1e-12);
    assert_relative_eq!(ctx.bit_friction.1, 4.0, max_relative = 1e-12);
    // Partial table: only the given keys change; --set reaches nominal keys too.
    let s = load(&format!("{CONTRACT}[nominal]\nk = 0.0584\n"), &["nominal.mu_c=0.45"]).unwrap();
    let ctx = control_context(&s);
    assert_eq!(ctx.plant, stickslip::plant::PlantParams { k: 0.0584, ..s.plant });
    assert_eq!(ctx.rotary_friction, (0.3, 0.05));
    assert_relative_eq!(ctx.bit_friction.0, 8.0, max_relative = 1e-12);
    assert_relative_eq!(ctx.bit_friction.1, 4.5, max_relative = 1e-12);
    let s = load(CONTRACT, &["nominal.J_r=0.6"]).unwrap();
    assert_eq!(control_context(&s).plant.j_r, 0.6);
}

#[test]
fn bad_nominal_values_are_rejected_with_the_key() {
    let with = |body: &str| format!("{CONTRACT}[nominal]\n{body}\n");
    bad(load(&with("J_r = 0"), &[]), "nominal.J_r", "> 0");
    bad(load(&with("J_b = -1"), &[]), "nominal.J_b", "> 0");
    bad(load(&with("k = 0"), &[]), "nominal.k", "> 0");
    bad(load(&with("c_r = -0.1"), &[]), "nominal.c_r", ">= 0");
    bad(load(&with("k_m = 0"), &[]), "nominal.k_m", "> 0");
    bad(load(&with("J_r = nan"), &[]), "nominal.J_r", "finite");
    bad(load(&with("k = \"stiff\""), &[]), "nominal.k", "expected a number");
    bad(load(&with("J = 1"), &[]), "nominal.J", "allowed keys");
    bad(load(&with("T_s = 1"), &[]), "nominal.T_s", "T_s_r");
    bad(load(&with("mu_s = 1.2"), &[]), "nominal.mu_s", "(0, 1)");
    bad(load(&with("mu_c = 0"), &[]), "nominal.mu_c", "(0, 1)");
    // Cross-field rules against the true values the table leaves alone.
    bad(load(&with("mu_c = 0.85"), &[]), "nominal.mu_c", ">= mu_c");
    bad(load(&with("mu_s = 0.4"), &[]), "nominal.mu_s", ">= mu_c");
    bad(load(&with("T_c_r = 0.5"), &[]), "nominal.T_c_r", ">= T_c");
    bad(load(&with("T_s_r = 0.01"), &[]), "nominal.T_s_r", ">= T_c");
    bad(load(&with("T_c_r = -1"), &[]), "nominal.T_c_r", ">= 0");
    bad(load(&format!("nominal = 3\n{CONTRACT}"), &[]), "nominal", "expected a table");
    // The line is known for keys in the file.
    let text = with("k = -2");
    let e = load(&text, &[]).unwrap_err();
    assert_eq!(e.line, Some(line_of(&text, "k = -2")));
    // Through --set, blamed on --set.
    let e = load(CONTRACT, &["nominal.J_b=0"]).unwrap_err();
    assert_eq!((e.file.as_str(), e.key.as_deref()), ("--set", Some("nominal.J_b")));
}

// ---------------------------------------------------------------------------------
// Schema additions: the string plant, ramped operation steps, sensor biases.

/// CONTRACT with `plant.model = "string"`: k and c removed, a 3,000 m string of 5" pipe.
fn string_scenario(string_body: &str) -> String {
    CONTRACT.replace("[plant]", "[plant]\nmodel = \"string\"").replace("k = 0.073\nc = 0.0001\n", "")
        + "[string]\n"
        + string_body
}

const PIPE: &str = "length = 3000.0\nouter_diameter = 0.127\ninner_diameter = 0.1086\n\
shear_modulus = 79.3e9\ndensity = 7850.0\nelements = 60\n";

#[test]
fn string_model_gives_the_equivalent_spring() {
    let s = load(&string_scenario(PIPE), &[]).unwrap();
    let st = s.string.clone().expect("model = string exposes [string]");
    let sec = &st.sections[0];
    assert_eq!(
        (sec.length, sec.outer_diameter, sec.inner_diameter, sec.shear_modulus, sec.density, st.damping, st.elements),
        (3000.0, 0.127, 0.1086, 79.3e9, 7850.0, 0.0, 60)
    );
    // J_p = pi/32 (0.127^4 - 0.1086^4) = pi/32 (2.60144641e-4 - 1.39097492e-4) = 1.18837760e-5 m^4;
    // k = G J_p / L = 79.3e9 * 1.18837760e-5 / 3000 = 314.1278 N·m/rad; c = 0.
    assert_relative_eq!(st.polar_moment(), 1.188377602e-5, max_relative = 1e-9);
    assert_relative_eq!(s.plant.k, 314.12781, max_relative = 1e-7);
    assert_eq!(s.plant.c, 0.0);
    // pipe inertia rho J_p L = 7850 * 1.18837760e-5 * 3000 = 279.863 kg·m²
    assert_relative_eq!(st.pipe_inertia(), 279.86293, max_relative = 1e-7);
    assert_eq!((s.plant.j_r, s.plant.c_r), (0.518, 0.18));
    // The default model has no [string].
    assert!(load(CONTRACT, &[]).unwrap().string.is_none());
    let s = load(&string_scenario(&format!("{PIPE}damping = 0.5\n")), &["string.elements=1"]).unwrap();
    let st = s.string.unwrap();
    assert_eq!((st.damping, st.elements), (0.5, 1));
}

#[test]
fn string_model_rules() {
    let with = |from: &str, to: &str| string_scenario(&PIPE.replace(from, to));
    bad(
        load(&with("inner_diameter = 0.1086", "inner_diameter = 0.127"), &[]),
        "string.inner_diameter",
        "< string.outer_diameter",
    );
    bad(
        load(&with("inner_diameter = 0.1086", "inner_diameter = 0.2"), &[]),
        "string.inner_diameter",
        "< string.outer_diameter",
    );
    bad(load(&with("inner_diameter = 0.1086", "inner_diameter = -0.01"), &[]), "string.inner_diameter", ">= 0");
    bad(load(&with("elements = 60", "elements = 0"), &[]), "string.elements", "[1, 10000]");
    bad(load(&with("elements = 60", "elements = -3"), &[]), "string.elements", "integer >= 0");
    bad(load(&with("elements = 60", "elements = 6.5"), &[]), "string.elements", "integer >= 0");
    bad(load(&with("length = 3000.0", "length = 0"), &[]), "string.length", "> 0");
    bad(load(&with("shear_modulus = 79.3e9", "shear_modulus = -1"), &[]), "string.shear_modulus", "> 0");
    bad(load(&with("density = 7850.0", "density = 0"), &[]), "string.density", "> 0");
    bad(load(&string_scenario(&format!("{PIPE}damping = -1\n")), &[]), "string.damping", ">= 0");
    bad(load(&with("elements = 60", ""), &[]), "string.elements", "missing");
    let e = bad(load(&string_scenario(&format!("{PIPE}modulus = 1\n")), &[]), "string.modulus", "allowed keys");
    assert!(e.message.contains("length, outer_diameter, inner_diameter"), "{e}");
    // k or c given with model = "string": named, with the reason.
    let text = string_scenario(PIPE).replace("J_b = 0.0318", "J_b = 0.0318\nk = 300");
    let e = bad(load(&text, &[]), "plant.k", "not allowed with plant.model = \"string\"");
    assert!(e.message.contains("follow from [string]"), "{e}");
    assert_eq!(e.line, Some(line_of(&text, "k = 300")));
    let text = string_scenario(PIPE).replace("J_b = 0.0318", "J_b = 0.0318\nc = 0.1");
    bad(load(&text, &[]), "plant.c", "not allowed");
    // [string] without model = "string", and model = "string" without [string].
    let text = format!("{CONTRACT}[string]\n{PIPE}");
    let e = bad(load(&text, &[]), "string", "only allowed with plant.model = \"string\"");
    assert_eq!(e.line, Some(line_of(&text, "[string]")));
    let text = CONTRACT.replace("[plant]", "[plant]\nmodel = \"string\"").replace("k = 0.073\nc = 0.0001\n", "");
    let e = bad(load(&text, &[]), "string", "needs [string]");
    assert!(e.message.contains("shear_modulus"), "{e}");
    bad(load(&edit("J_r", "model = \"n-dof\"\nJ_r = 0.518"), &[]), "plant.model", "two-inertia, string");
    // Through --set: blamed on --set (the [string] table exists only because of it).
    let e = load(CONTRACT, &["string.length=3000"]).unwrap_err();
    assert_eq!(e.file, "--set", "{e}");
}

/// CONTRACT with a speed reference and `steps` appended.
fn with_steps(steps: &str) -> String {
    format!("{}{steps}", CONTRACT.replace("wob = 100.0", "wob = 100.0\nspeed_ref = 5.0"))
}

#[test]
fn ramped_steps_interpolate_wob_and_speed_ref() {
    let text = with_steps(
        "[[operation.steps]]\nat = 10\nramp = 4\nwob = 80\nspeed_ref = 7\n\
         [[operation.steps]]\nat = 20\nmu_c = 0.4\n[[operation.steps]]\nat = 30\nwob = 60\nramp = 10\n",
    );
    let s = load(&text, &[]).unwrap();
    assert_eq!(s.operation.steps[0].ramp, Some(4.0));
    assert_eq!(s.operation.steps[1].ramp, None);
    let at = |t: f64| {
        let p = s.operating_point_at(t);
        (p.wob, p.speed_ref.unwrap(), p.mu_c)
    };
    // Before the ramp: the initial values.
    assert_eq!(at(9.99), (100.0, 5.0, 0.5));
    assert_eq!(at(10.0), (100.0, 5.0, 0.5));
    // A quarter in: wob = 100 + (80 - 100)/4 = 95, speed_ref = 5 + (7 - 5)/4 = 5.5.
    let (w, r, _) = at(11.0);
    assert_relative_eq!(w, 95.0, max_relative = 1e-14);
    assert_relative_eq!(r, 5.5, max_relative = 1e-14);
    // Half way: 90 and 6.
    let (w, r, _) = at(12.0);
    assert_relative_eq!(w, 90.0, max_relative = 1e-14);
    assert_relative_eq!(r, 6.0, max_relative = 1e-14);
    // The end of the ramp and after: exactly the new values.
    assert_eq!(at(14.0), (80.0, 7.0, 0.5));
    assert_eq!(at(19.0), (80.0, 7.0, 0.5));
    // mu_c jumps at its step (no ramp).
    assert_eq!(at(20.0), (80.0, 7.0, 0.4));
    // Second ramp from the value in force (80) to 60 over [30, 40]: 75 at 32.5.
    assert_relative_eq!(at(32.5).0, 75.0, max_relative = 1e-14);
    assert_eq!(at(40.0).0, 60.0);
    // The bit friction follows the ramped WOB: T_s = mu_s·Wob·R_b = 0.8·95·0.1 = 7.6 N·m.
    assert_relative_eq!(s.bit_friction_at(11.0).t_s, 7.6, max_relative = 1e-14);
}

#[test]
fn ramp_rules() {
    // A ramp ending exactly at the next step is fine; one reaching past it overlaps.
    let ok = with_steps("[[operation.steps]]\nat = 10\nramp = 10\nwob = 80\n[[operation.steps]]\nat = 20\nwob = 70\n");
    assert!(load(&ok, &[]).is_ok());
    let text =
        with_steps("[[operation.steps]]\nat = 10\nramp = 15\nwob = 80\n[[operation.steps]]\nat = 20\nwob = 70\n");
    let e = bad(load(&text, &[]), "operation.steps[0].ramp", "overlaps the next step at 20 s");
    assert_eq!(e.line, Some(line_of(&text, "ramp = 15")));
    bad(load(&with_steps("[[operation.steps]]\nat = 10\nramp = 0\nwob = 80\n"), &[]), "operation.steps[0].ramp", "> 0");
    bad(
        load(&with_steps("[[operation.steps]]\nat = 10\nramp = -2\nwob = 80\n"), &[]),
        "operation.steps[0].ramp",
        "> 0",
    );
    bad(
        load(&with_steps("[[operation.steps]]\nat = 10\nramp = 2\nmu_s = 0.7\n"), &[]),
        "operation.steps[0].ramp",
        "sets neither",
    );
    // A speed_ref ramp needs a speed_ref before it.
    let text = format!("{CONTRACT}[[operation.steps]]\nat = 10\nramp = 2\nspeed_ref = 5\n");
    bad(load(&text, &[]), "operation.steps[0].ramp", "set operation.speed_ref");
    // Through --set on an array element.
    let e = load(&ok, &["operation.steps[0].ramp=11"]).unwrap_err();
    assert_eq!((e.file.as_str(), e.key.as_deref()), ("--set", Some("operation.steps[0].ramp")));
}

#[test]
fn sensor_biases() {
    let s = load(CONTRACT, &[]).unwrap();
    assert_eq!((s.sensors.surface_torque_bias, s.sensors.surface_speed_bias), (0.0, 0.0));
    let text = format!("{CONTRACT}[sensors]\nsurface_torque_bias = -12.5\nsurface_speed_bias = 0.02\n");
    let s = load(&text, &[]).unwrap();
    assert_eq!((s.sensors.surface_torque_bias, s.sensors.surface_speed_bias), (-12.5, 0.02));
    let s = load(CONTRACT, &["sensors.surface_torque_bias=3"]).unwrap();
    assert_eq!(s.sensors.surface_torque_bias, 3.0);
    bad(
        load(&format!("{CONTRACT}[sensors]\nsurface_torque_bias = nan\n"), &[]),
        "sensors.surface_torque_bias",
        "finite",
    );
    bad(
        load(&format!("{CONTRACT}[sensors]\nsurface_speed_bias = \"x\"\n"), &[]),
        "sensors.surface_speed_bias",
        "expected a number",
    );
}

#[test]
fn set_of_nested_and_array_keys() {
    let text = format!("{CONTRACT}[[operation.steps]]\nat = 10\nwob = 80\n");
    let s = load(&text, &["operation.steps[0].wob=5", "friction.rotary.T_c=0.04"]).unwrap();
    assert_eq!(s.operation.steps[0].wob, Some(5.0));
    assert_eq!(s.rotary.t_c, 0.04);
    // The same through a parsed source, many times, without re-parsing.
    let source = stickslip::input::ScenarioSource::parse(&text, FILE).unwrap();
    for w in [5.0, 6.0] {
        let s = source.with_overrides(&[format!("operation.steps[0].wob={w}")]).unwrap();
        assert_eq!(s.operation.steps[0].wob, Some(w));
    }
    assert_eq!(source.with_overrides(&[]).unwrap(), load(&text, &[]).unwrap());
    // An error from the source keeps the line of the file.
    let e = source.with_overrides(&["operation.steps[0].at=99".into()]).unwrap_err();
    assert_eq!((e.file.as_str(), e.key.as_deref()), ("--set", Some("operation.steps[0].at")));
    let e = source.with_overrides(&["friction.rotary.T_c=0.5".into()]).unwrap_err();
    assert_eq!(
        (e.file.as_str(), e.key.as_deref(), e.line),
        (FILE, Some("friction.rotary.T_s"), Some(line_of(&text, "T_s")))
    );
}

#[test]
fn unknown_key_lines_in_nested_and_inline_tables() {
    use stickslip::error::InputErrorKind;
    // A nested table written with a dotted header.
    let text = CONTRACT.replace("T_c = 0.05", "T_c = 0.05\nT_k = 1");
    let e = bad(load(&text, &[]), "friction.rotary.T_k", "allowed keys: law, T_s, T_c, gamma, D_v");
    assert_eq!((e.line, e.kind), (Some(line_of(&text, "T_k")), InputErrorKind::UnknownKey));
    // An inline table on its own line, after other keys.
    let text = format!("{CONTRACT}[sensors]\nseed = 1\n\nbit_speed = {{ noise_std = 0.1, lag = 2 }}\n");
    let e = bad(load(&text, &[]), "sensors.bit_speed.lag", "allowed keys: delay, noise_std");
    assert_eq!(e.line, Some(line_of(&text, "bit_speed")));
    // An inline table nested in a controller table.
    let text = CONTRACT
        .replace("kind = \"open-loop\"\nu = 7.4", "kind = \"d-oskil\"\nwob_gain = 0.5\nspeed = { kp = 1.0, kpp = 2 }");
    let e = load(&text, &[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("controller.speed.kpp"), "{e}");
    assert!(e.message.contains("for kind `d-oskil`"), "{e}");
    assert_eq!(e.line, Some(line_of(&text, "speed = ")));
    // Two unknown keys in one nested table: the first is named, in that table.
    let e = load(&text, &["controller.speed={ kpx = 1, kpy = 2 }"]).unwrap_err();
    assert_eq!((e.file.as_str(), e.key.as_deref()), ("--set", Some("controller.speed.kpx")), "{e}");
    // An override that creates an unknown key, and one that creates an unknown table.
    let e = load(CONTRACT, &["sim.durration=3"]).unwrap_err();
    assert_eq!((e.file.as_str(), e.key.as_deref(), e.line), ("--set", Some("sim.durration"), None));
    assert!(e.message.contains("allowed keys: duration, sample_time"), "{e}");
    let e = load(CONTRACT, &["actuators.wobb.min=3"]).unwrap_err();
    assert_eq!((e.file.as_str(), e.key.as_deref()), ("--set", Some("actuators.wobb")));
}

#[test]
fn controller_source_overrides() {
    use stickslip::input::ControllerFile;
    let src = ControllerFile::parse("kind = \"open-loop\"\nu = 7\n", "dir/my-open.toml").unwrap();
    assert_eq!(src.stem, "my-open");
    assert_eq!(open_loop_u(&src.with_overrides(&["controller.u=8.3".into()]).unwrap()), 8.3);
    assert_eq!(open_loop_u(&src.with_overrides(&[]).unwrap()), 7.0);
    let e = src.with_overrides(&["controller.bandwidth=5".into()]).unwrap_err();
    assert_eq!((e.file.as_str(), e.key.as_deref()), ("--set", Some("controller.bandwidth")));
    assert!(e.message.contains("unknown key `bandwidth` for kind `open-loop`, allowed: u"), "{e}");
    let e = ControllerFile::parse("kind = \"pid\"\nkp = \"x\"\n", "p.toml").unwrap().with_overrides(&[]).unwrap_err();
    assert_eq!((e.key.as_deref(), e.line), (Some("kp"), Some(2)));
}

/// Regression (found by the string2 work): `[nominal] k` on a string plant was accepted
/// and silently ignored (the controller is told the equivalent model of the string).
#[test]
fn nominal_k_or_c_on_a_string_plant_is_an_error() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/string-field-3000m.toml");
    for key in ["k", "c"] {
        let e = ScenarioSpec::load(&path, &[format!("nominal.{key}=400")]).unwrap_err();
        assert_eq!(e.key.as_deref(), Some(format!("nominal.{key}").as_str()), "{e}");
        assert!(e.message.contains("plant.model = \"string\""), "{e}");
    }
    // Other nominal keys stay allowed.
    ScenarioSpec::load(&path, &["nominal.J_b=450".to_string()]).unwrap();
}

/// The `--set` language (moved from `spec/overrides.rs`; public API).
#[test]
fn override_keys_and_values() {
    use stickslip::input::parse_override;
    use toml::Value;
    let key = |arg: &str| parse_override(arg).map(|(k, _)| k);
    assert_eq!(key("operation.steps.1.wob=1").unwrap(), "operation.steps[1].wob");
    assert_eq!(key("operation.steps[1].wob=1").unwrap(), "operation.steps[1].wob");
    for bad in ["a..b=1", "a b=1", "[0]=1", "a[x]=1", "a[0]b=1"] {
        assert!(key(bad).unwrap_err().message.contains("is not a dotted key"), "{bad}");
    }
    assert_eq!(parse_override("sim.solver=fixed-step").unwrap().1, Value::String("fixed-step".into()));
    assert_eq!(parse_override("a=1").unwrap().1, Value::Integer(1));
    assert_eq!(parse_override("a = \"x y\"").unwrap().1, Value::String("x y".into()));
    assert_eq!(parse_override("a=[1, 2.5]").unwrap().1, Value::Array(vec![Value::Integer(1), Value::Float(2.5)]));
    for bad in ["a=1e", "a=[1,", "a", "=1", "a="] {
        assert_eq!(parse_override(bad).unwrap_err().file, "--set", "{bad}");
    }
}

/// Lines of keys in nested tables, inline tables and arrays of tables (the spans of
/// the text; moved from a unit test of `spec/locate.rs`).
#[test]
fn error_lines_follow_the_spans_of_the_text() {
    let text = format!("{CONTRACT}[sensors]\nbit_speed = {{ delay = -1, noise_std = 2 }}\n");
    let e = load(&text, &[]).unwrap_err();
    assert_eq!((e.key.as_deref(), e.line), (Some("sensors.bit_speed.delay"), Some(line_of(&text, "bit_speed ="))));
    let text = with_steps("[[operation.steps]]\nat = 1\nwob = 90\n[[operation.steps]]\nat = 2\nwob = -1\n");
    let e = load(&text, &[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("operation.steps[1].wob"), "{e}");
    let last = text.lines().position(|l| l == "wob = -1").unwrap() + 1;
    assert_eq!(e.line, Some(last), "{e}");
    // A key missing from a written table: the line of the table's header.
    let e = load(&edit("duration = 60.0", ""), &[]).unwrap_err();
    assert_eq!((e.key.as_deref(), e.line), (Some("sim.duration"), Some(line_of(CONTRACT, "[sim]"))), "{e}");
}

/// A table key given an array is a type error, not a table read field by field (serde
/// reads structs from sequences positionally; `operation=[1]` used to load as wob = 1).
#[test]
fn an_array_is_not_a_table() {
    for (set, key) in
        [("operation=[1]", "operation"), ("plant=[1]", "plant"), ("friction.bit=[0.8, 0.5]", "friction.bit")]
    {
        let e = load(CONTRACT, &[set]).unwrap_err();
        assert_eq!((e.file.as_str(), e.key.as_deref()), ("--set", Some(key)), "{e}");
        assert!(e.message.starts_with("expected a table, found an array of"), "{e}");
    }
}
