//! Stiff but valid parameters end (issue 21, item 9): the event solver's step budget
//! ([`stickslip::sim::solver::STEP_BUDGET`]) turns a run whose adaptive step is held at
//! the stability limit of a stiff linear part into a typed `SimError::Stiff` naming the
//! fastest rate; so does the exact solver's ([`EXACT_STEP_BUDGET`]: its longest step
//! rho_max/||A|| shrinks with the stiff rate), and the divergence envelope keeps the
//! string's own speed scale at huge damping. The property test feeds extreme but valid
//! plant values to both solvers and checks that every run ends within its budget: a
//! finished run took at most twice the budget in steps, a failed one is a typed
//! simulation error. (No timed assertion: the budget bounds the work.)

use std::path::Path;

use proptest::prelude::*;
use stickslip::error::{Error, SimError};
use stickslip::input::ScenarioSpec;
use stickslip::sim::solver::STEP_BUDGET;
use stickslip::sim::string_solver::EXACT_STEP_BUDGET;
use stickslip::sim::LoopOptions;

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

fn stiff_with(solver: &str, set: &str) -> String {
    let sets = [set.to_string(), format!("sim.solver={solver}")];
    match run("paper-fig3-u7.4.toml", &sets).expect("valid input") {
        Err(Error::Sim(SimError::Stiff { quantity, steps, budget, .. })) => {
            assert!(steps > budget, "{solver} {set}: {steps} steps vs budget {budget}");
            quantity
        }
        other => panic!("{solver} {set}: expected a stiff failure, got {other:?}"),
    }
}

fn stiff(set: &str) -> String {
    stiff_with("event", set)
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
fn the_exact_solver_fails_the_same_three_runs_naming_the_same_rates() {
    // Its longest step is rho_max/||A|| (rho_max = 2 on the two-inertia chain), so 5 s need
    // 5·||A||/2 steps: ||A|| >= 3.3e12 (c), 5.8e6 (k), 1.8e8 (J_r) 1/s give 8e12, 1.4e7 and
    // 4.5e8 steps, all over the budget of 1e6; the text names the same fastest rate.
    let q = stiff_with("exact", "plant.c=99999999999");
    assert!(q.starts_with("c·(1/J_r + 1/J_b)") && q.contains("3.338e12"), "{q}");
    let q = stiff_with("exact", "plant.k=1e12");
    assert!(q.starts_with("sqrt(k·(1/J_r + 1/J_b))") && q.contains("5.777e6"), "{q}");
    let q = stiff_with("exact", "plant.J_r=1e-9");
    assert!(q.starts_with("c_r/J_r") && q.contains("1.800e8"), "{q}");
}

#[test]
fn the_exact_solver_still_runs_a_stiff_plant_within_its_budget() {
    // c = 1e3 N·m·s/rad (10^7 times the lab value): ||A|| ~ 3.9e4 1/s, ~1e5 steps for 5 s,
    // under the budget: the budget refuses only what it must, and such a run finishes.
    let a = run("paper-fig3-u7.4.toml", &["plant.c=1e3".into(), "sim.solver=exact".into()]).unwrap();
    let steps = a.expect("a finished run");
    assert!(steps as f64 > 1e4 && (steps as f64) < EXACT_STEP_BUDGET, "{steps}");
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
    // A fixed seed: the same 24 cases on every run (a random seed made CI depend on the
    // draw). An unseeded run drew a plant with a 2e-10 s torsional period whose metrics
    // allocated 24 GB and was OOM-killed (seed 28 reproduces it; fixed by the window cap,
    // tests/regression_tiny_torsional_period.rs). Other seeds by hand:
    // PROPTEST_RNG_SEED=N with `rng_seed` removed.
    #![proptest_config(ProptestConfig {
        cases: 24,
        rng_seed: proptest::test_runner::RngSeed::Fixed(1),
        ..ProptestConfig::default()
    })]

    #[test]
    fn every_run_with_extreme_valid_plant_values_ends(
        file in prop::sample::select(vec!["paper-fig3-u7.4.toml", "lab-exp-speed12.toml", "field-exp-speed3.toml"]),
        solver in prop::sample::select(vec!["event", "exact"]),
        j_r in extreme(), j_b in extreme(), k in extreme(), c in extreme(), c_r in extreme(), c_b in extreme(),
    ) {
        let mut sets: Vec<String> = [("J_r", j_r), ("J_b", j_b), ("k", k), ("c", c), ("c_r", c_r), ("c_b", c_b)]
            .iter()
            .filter_map(|(key, v)| v.map(|v| format!("plant.{key}={v:e}")))
            .collect();
        sets.push(format!("sim.solver={solver}"));
        let budget = if solver == "exact" { EXACT_STEP_BUDGET } else { STEP_BUDGET };
        // Values the loader refuses (e.g. a nominal model mismatch rule) are not runs.
        let Ok(outcome) = run(file, &sets) else { return Ok(()) };
        match outcome {
            Ok(steps) => prop_assert!((steps as f64) <= 2.0 * budget, "{file} {sets:?}: {steps} steps"),
            Err(Error::Sim(e)) => prop_assert!(!e.to_string().is_empty()),
            Err(e) => prop_assert!(false, "{file} {sets:?}: not a simulation failure: {e}"),
        }
    }
}
