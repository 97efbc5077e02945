//! The controller registry (src/control/registry.rs): every registered kind parses from
//! its minimal example, validates, builds, resets on a real scenario's context and runs a
//! 5 s closed loop; `ControllerSpec::KINDS` is exactly the set of registration blocks in
//! src/control (a kind whose registry line is missing fails here).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use stickslip::control::{ControllerFactory, ControllerSpec, NamedSpec, Requirements};
use stickslip::engine::{self as runner, Finished};
use stickslip::input::ScenarioSpec;
use stickslip::sim::LoopOptions;

const DURATION: f64 = 5.0;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn example(kind: &str) -> ControllerSpec {
    let text = ControllerSpec::example(kind).unwrap_or_else(|| panic!("no example for registered kind `{kind}`"));
    toml::from_str(&text).unwrap_or_else(|e| panic!("example of `{kind}` does not parse: {e}\n{text}"))
}

/// The scenario a kind runs on, chosen by its requirements: lab-wob-actuator (the same
/// plant plus a WOB hoist) for a kind that moves the WOB, lab-exp-speed12 otherwise; a
/// downhole bit-speed sensor is added when the kind needs one. Shortened to 5 s, with the
/// kind's example as the scenario's own `[controller]`, loaded through the scenario parser.
fn scenario_for(kind: &str, req: Requirements) -> ScenarioSpec {
    let name = if req.wob_actuator { "lab-wob-actuator" } else { "lab-exp-speed12" };
    let path = root().join("scenarios").join(format!("{name}.toml"));
    let text = std::fs::read_to_string(&path).unwrap();
    let at = text.find("\n[controller]\n").unwrap_or_else(|| panic!("{name}: no [controller] table"));
    assert!(!text[at + 1..].contains("\n["), "{name}: [controller] must be the last table");
    let mut text = format!("{}\n[controller]\n{}\n", &text[..at], ControllerSpec::example(kind).unwrap());
    if req.bit_speed {
        text.push_str("\n[sensors]\nbit_speed = { delay = 0.1, noise_std = 0.02 }\n");
    }
    let sets = [format!("sim.duration={DURATION}"), format!("sim.window=[0.0, {DURATION}]")];
    ScenarioSpec::from_toml_str(&text, &format!("{name}.toml"), &sets).unwrap_or_else(|e| panic!("{kind}: {e}"))
}

/// The one use of the current run path (to be replaced by the engine).
fn run_closed_loop(spec: &ScenarioSpec, controller: &NamedSpec) -> Finished {
    let choice = NamedSpec { name: controller.name.clone(), spec: controller.spec.clone() };
    runner::run(spec, Some(&choice), &LoopOptions { time_updates: false, record_nodes: true })
        .unwrap_or_else(|e| panic!("{}: {e}", controller.name))
}

#[test]
fn every_registered_kind_parses_validates_builds_resets_and_runs() {
    assert!(ControllerSpec::KINDS.len() >= 7, "{:?}", ControllerSpec::KINDS);
    for &kind in ControllerSpec::KINDS {
        let spec = example(kind);
        assert_eq!(spec.kind(), kind);
        spec.validate().unwrap_or_else(|e| panic!("example of `{kind}` does not validate: {e}"));
        let req = spec.requires();
        let scenario = scenario_for(kind, req);
        // The scenario's own controller is the kind: the scenario parser accepted it.
        assert_eq!(scenario.controller, spec, "{kind}");

        let named = NamedSpec::new(format!("registry-{kind}"), spec.clone());
        assert_eq!(named.name(), format!("registry-{kind}"));
        assert_eq!(named.requires(), req);
        let mut ctrl = named.build();
        assert_eq!(ctrl.name(), named.name());
        let ctx = stickslip::engine::control_context(&scenario);
        ctrl.reset(&ctx).unwrap_or_else(|e| panic!("{kind}: reset on {}: {e}", scenario.name));

        let fin = run_closed_loop(&scenario, &named);
        let tr = &fin.output.trace;
        let ts = scenario.sim.sample_time;
        assert!((tr.t.last().unwrap() - DURATION).abs() < 1e-9, "{kind}: stopped at {:?}", tr.t.last());
        assert!(tr.len() as f64 > DURATION / ts, "{kind}: {} rows for {} samples", tr.len(), DURATION / ts);
        for (col, v) in [("w_r", &tr.w_r), ("w_b", &tr.w_b), ("u", &tr.u), ("wob", &tr.wob)] {
            assert!(v.iter().all(|x| x.is_finite()), "{kind}: non-finite {col}");
        }
        // The controller acted: the surface left rest (the plant starts at rest and every
        // example drives towards 12 rad/s or holds the open-loop set-point torque).
        assert!(tr.w_r.iter().any(|&w| w > 0.1), "{kind}: the table never turned");
        assert_eq!(fin.summary.controller, named.name());
        assert_eq!(fin.summary.fallbacks, 0, "{kind}: {:?}", fin.summary);
        assert!(fin.summary.energy_balance_relative < 1e-8, "{kind}: {}", fin.summary.energy_balance_relative);
    }
}

#[test]
fn open_loop_example_applies_its_constant_input() {
    // A check that the run used the example's spec and not the scenario's file
    // controller: open-loop's example input is the set-point torque 9.5201 of
    // lab-exp-speed12 (its description), applied unchanged on every sample.
    let spec = example("open-loop");
    let fin = run_closed_loop(&scenario_for("open-loop", spec.requires()), &NamedSpec::new("ol", spec));
    assert!(fin.output.trace.u.iter().skip(1).all(|&u| u == 9.5201), "{:?}", &fin.output.trace.u[..5]);
}

/// The `KIND` strings of every registration block (`impl ControllerKind for ...`) under
/// src/control, read from the source.
fn registration_blocks(dir: &Path, out: &mut Vec<(String, PathBuf)>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            registration_blocks(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            // Code only: doc comments (the recipe in control/mod.rs) show a block too.
            let text: String = std::fs::read_to_string(&path)
                .unwrap()
                .lines()
                .filter(|l| !l.trim_start().starts_with("//"))
                .map(|l| format!("{l}\n"))
                .collect();
            // The one-line form `register!(Spec => Controller, "kind", ...)`.
            for (i, _) in text.match_indices("register!(") {
                let rest = &text[i..];
                let Some(q) = rest.find(", \"").filter(|&q| q < rest.find(')').unwrap_or(0)) else { continue };
                let kind = &rest[q + 3..];
                out.push((kind[..kind.find('"').unwrap()].to_string(), path.clone()));
            }
            // The written-out form (the macro's own definition, `for $spec`, is not a block).
            for (i, _) in text.match_indices("ControllerKind for ") {
                let rest = &text[i..];
                if rest["ControllerKind for ".len()..].starts_with('$') {
                    continue;
                }
                let needle = "const KIND: &'static str = \"";
                let at = rest.find(needle).unwrap_or_else(|| panic!("{}: impl without KIND", path.display()));
                let kind = &rest[at + needle.len()..];
                out.push((kind[..kind.find('"').unwrap()].to_string(), path.clone()));
            }
        }
    }
}

#[test]
fn kinds_are_exactly_the_registration_blocks() {
    let mut blocks = Vec::new();
    registration_blocks(&root().join("src/control"), &mut blocks);
    let found: BTreeSet<&str> = blocks.iter().map(|(k, _)| k.as_str()).collect();
    assert_eq!(found.len(), blocks.len(), "a kind registered twice: {blocks:?}");
    let listed: BTreeSet<&str> = ControllerSpec::KINDS.iter().copied().collect();
    assert_eq!(listed.len(), ControllerSpec::KINDS.len(), "duplicate in KINDS: {:?}", ControllerSpec::KINDS);
    assert_eq!(found, listed, "registration blocks (left) vs the registry list in src/control/mod.rs (right)");
    for k in ["open-loop", "pid", "soft-torque", "soft-speed", "z-torque", "mpc", "d-oskil"] {
        assert!(listed.contains(k), "{k} missing");
    }
}

#[test]
fn serde_tags_are_the_kinds_and_unknown_kinds_and_keys_are_rejected() {
    // serde's own list of variants (its error text) names every kind and nothing else.
    let err = toml::from_str::<ControllerSpec>("kind = \"no-such-kind\"").unwrap_err().to_string();
    for k in ControllerSpec::KINDS {
        assert!(err.contains(&format!("`{k}`")), "{k} not a serde tag: {err}");
    }
    assert_eq!(err.matches('`').count(), 2 * (ControllerSpec::KINDS.len() + 1), "{err}");
    assert!(ControllerSpec::example("no-such-kind").is_none());
    for &kind in ControllerSpec::KINDS {
        let text = format!("{}\nno_such_key = 1\n", ControllerSpec::example(kind).unwrap());
        let err = toml::from_str::<ControllerSpec>(&text).unwrap_err().to_string();
        assert!(err.contains("unknown field `no_such_key`"), "{kind}: {err}");
    }
}

#[test]
fn a_spec_from_a_kind_type_is_its_variant() {
    let s: ControllerSpec = stickslip::control::pid::PidSpec::default().into();
    assert_eq!(s.kind(), "pid");
    assert!(s.requires().speed_ref && !s.requires().wob_actuator && !s.requires().bit_speed);
    let d: ControllerSpec = stickslip::control::d_oskil::DOskilSpec::default().into();
    assert!(d.requires().wob_actuator);
}

#[test]
fn the_scenarios_own_controller_is_one_more_factory() {
    use std::sync::Arc;
    use stickslip::control::ScenarioController;
    use stickslip::engine::{Job, RunStatus};
    let opts = LoopOptions { time_updates: false, record_nodes: false };
    let own: Arc<dyn ControllerFactory> = Arc::new(ScenarioController);
    for kind in ["pid", "open-loop"] {
        let scenario = Arc::new(scenario_for(kind, example(kind).requires()));
        // One factory serves every scenario: the job names and builds the scenario's kind,
        // and runs bit for bit as the same spec handed over as a registered kind.
        let job = Job::new(scenario.clone(), own.clone());
        assert_eq!(job.label, kind);
        let RunStatus::Ok(a) = runner::run_one(&job, &opts) else { panic!("{kind}") };
        let named = Job::spec(scenario.clone(), kind, scenario.controller.clone());
        let RunStatus::Ok(b) = runner::run_one(&named, &opts) else { panic!("{kind}") };
        assert_eq!(a.output.trace.w_b, b.output.trace.w_b, "{kind}");
        assert_eq!(a.summary.controller, kind);
    }
    // Its requirements are the scenario's controller's: a speed loop on a scenario whose
    // speed reference was removed after loading is n/a, naming the key.
    let mut s = scenario_for("pid", Requirements::SPEED_REF);
    s.operation.speed_ref = None;
    match runner::run_one(&Job::new(Arc::new(s), own.clone()), &opts) {
        RunStatus::NotApplicable(na) => assert_eq!(na.key, "operation.speed_ref"),
        other => panic!("{:?}", other.reason()),
    }
    // Outside a job there is no scenario to take the controller from: reset says so.
    let scenario = scenario_for("pid", Requirements::SPEED_REF);
    let e = own.build().reset(&stickslip::engine::control_context(&scenario)).unwrap_err();
    assert!(e.message.contains("built per scenario"), "{e}");
}
