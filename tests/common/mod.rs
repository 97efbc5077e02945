//! Shared helpers for the integration tests.
#![allow(dead_code)]

use std::path::Path;

use stickslip::engine::{self as runner, Finished};
use stickslip::sim::LoopOptions;
use stickslip::spec::ScenarioSpec;

/// Loads a scenario file of the repository with overrides.
pub fn scenario(name: &str, sets: &[&str]) -> ScenarioSpec {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    ScenarioSpec::load(&path, &sets).unwrap_or_else(|e| panic!("{e}"))
}

/// Runs a scenario with its own controller.
pub fn run(spec: &ScenarioSpec) -> Finished {
    runner::run(spec, None, &LoopOptions { time_updates: false }).unwrap_or_else(|e| panic!("{e}"))
}

/// A laboratory scenario (parameters (10)) written inline, with Coulomb friction at
/// both ends; `extra` is appended (TOML tables/keys that the base does not set).
pub fn lab_toml(rotary: (f64, f64), bit_mu: (f64, f64), u: f64, extra: &str) -> String {
    format!(
        r#"name = "lab"
[sim]
duration = 20.0
sample_time = 0.01
window = [0.0, 20.0]
[plant]
J_r = 0.518
J_b = 0.0318
k = 0.073
c = 0.0001
c_r = 0.18
c_b = 0.03
[friction.rotary]
law = "coulomb"
T_s = {}
T_c = {}
[friction.bit]
law = "coulomb"
mu_s = {}
mu_c = {}
R_b = 0.1
[operation]
wob = 100.0
[controller]
kind = "open-loop"
u = {u}
{extra}
"#,
        rotary.0, rotary.1, bit_mu.0, bit_mu.1
    )
}

/// Parses an inline scenario.
pub fn inline(text: &str, sets: &[&str]) -> ScenarioSpec {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    ScenarioSpec::from_toml_str(text, "inline.toml", &sets).unwrap_or_else(|e| panic!("{e}"))
}

/// Times at which the bit enters the stuck mode (stick onsets), from a trace.
pub fn stick_onsets(tr: &stickslip::sim::Trace) -> Vec<f64> {
    (1..tr.len()).filter(|&i| tr.mode_b[i] == 0 && tr.mode_b[i - 1] != 0).map(|i| tr.t[i]).collect()
}
