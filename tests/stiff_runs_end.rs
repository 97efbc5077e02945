//! Stiff but valid parameters end (issue 21, item 9): the event solver's step budget
//! ([`stickslip::sim::solver::STEP_BUDGET`]) turns a run whose adaptive step is held at
//! the stability limit of a stiff linear part into a typed `SimError::Stiff` naming the
//! fastest rate, and the divergence envelope keeps the string's own speed scale at huge
//! damping. The property test feeds extreme but valid plant values and checks that every
//! run ends within the budget: a finished run took at most twice the budget in steps, a
//! failed one is a typed simulation error. (No timed assertion: the budget bounds the work.)

use std::path::Path;

use proptest::prelude::*;
use stickslip::error::{Error, SimError};
use stickslip::sim::solver::STEP_BUDGET;
use stickslip::sim::LoopOptions;
use stickslip::spec::ScenarioSpec;

fn load(file: &str, sets: &[String]) -> Result<ScenarioSpec, Error> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(file);
    Ok(ScenarioSpec::load(&path, sets)?)
}

fn run(file: &str, extra: &[String]) -> Result<Result<u64, Error>, Error> {
    let mut sets = vec!["sim.duration=5".to_string(), "sim.window=[0, 5]".to_string()];
    sets.extend_from_slice(extra);
    let spec = load(file, &sets)?;
    let opts = LoopOptions { time_updates: false, record_nodes: false };
    Ok(stickslip::engine::run(&spec, None, &opts).map(|f| f.summary.steps))
}

fn stiff(set: &str) -> String {
    match run("paper-fig3-u7.4.toml", &[set.to_string()]).expect("valid input") {
        Err(Error::Sim(SimError::Stiff { quantity, steps, budget, .. })) => {
            assert!(steps > budget, "{set}: {steps} steps vs budget {budget}");
            quantity
        }
        other => panic!("{set}: expected a stiff failure, got {other:?}"),
    }
}

#[test]
fn the_three_stiff_runs_of_the_issue_fail_naming_the_stiff_quantity() {
    // c = 1e11 N·m·s/rad: the coupling damper's rate c·(1/J_r + 1/J_b) = 1e11·33.38 = 3.34e12 1/s.
    let q = stiff("plant.c=99999999999");
    assert!(q.starts_with("c·(1/J_r + 1/J_b)") && q.contains("3.338e12"), "{q}");
    // k = 1e12 N·m/rad: ω = sqrt(1e12·33.38) = 5.78e6 rad/s.
    let q = stiff("plant.k=1e12");
    assert!(q.starts_with("sqrt(k·(1/J_r + 1/J_b))") && q.contains("5.777e6"), "{q}");
    // J_r = 1e-9 kg·m²: c_r/J_r = 0.18/1e-9 = 1.8e8 1/s (above c/J_r = 1e5 and ω = 8.5e3).
    let q = stiff("plant.J_r=1e-9");
    assert!(q.starts_with("c_r/J_r") && q.contains("1.800e8"), "{q}");
}

#[test]
fn huge_bit_damping_does_not_diverge_on_a_collapsed_speed_scale() {
    // c_b = 1e12 made the viscous terminal speed T/(c_r + c_b) 8e-12 rad/s, and the
    // table's first 1.4 rad/s a "divergence". u = 7.4 < T_s,b = 8 N·m: the bit never breaks
    // away, the spring winds up and holds the table: a finished run with the bit stuck.
    let steps = run("paper-fig3-u7.4.toml", &["plant.c_b=1e12".into()]).unwrap().expect("a finished run");
    assert!(steps > 0);
}

fn extreme() -> impl Strategy<Value = Option<f64>> {
    prop::option::weighted(0.7, (-9.0f64..12.0).prop_map(|e| 10f64.powf(e)))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn every_run_with_extreme_valid_plant_values_ends(
        file in prop::sample::select(vec!["paper-fig3-u7.4.toml", "lab-exp-speed12.toml", "field-exp-speed3.toml"]),
        j_r in extreme(), j_b in extreme(), k in extreme(), c in extreme(), c_r in extreme(), c_b in extreme(),
    ) {
        let sets: Vec<String> = [("J_r", j_r), ("J_b", j_b), ("k", k), ("c", c), ("c_r", c_r), ("c_b", c_b)]
            .iter()
            .filter_map(|(key, v)| v.map(|v| format!("plant.{key}={v:e}")))
            .collect();
        // Values the loader refuses (e.g. a nominal model mismatch rule) are not runs.
        let Ok(outcome) = run(file, &sets) else { return Ok(()) };
        match outcome {
            Ok(steps) => prop_assert!((steps as f64) <= 2.0 * STEP_BUDGET, "{file} {sets:?}: {steps} steps"),
            Err(Error::Sim(e)) => prop_assert!(!e.to_string().is_empty()),
            Err(e) => prop_assert!(false, "{file} {sets:?}: not a simulation failure: {e}"),
        }
    }
}
