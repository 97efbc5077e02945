//! Regression: a stop a few ulps after the previous one (a delayed sensor capture at
//! k·Ts - delay next to a sample instant) made the event solver take a step of ~1e-15 s
//! while landing on stops; that step's size became the proposal for the next step,
//! which then fell below h_min: "step size underflow at t = 0.05 s". The integrator-level
//! half of this regression is a unit test in `src/sim/integrator.rs`.

mod common;

#[test]
fn downhole_delay_scenario_runs_with_closed_loop_landing() {
    let spec = common::scenario("field-downhole-delay", &[]);
    let fin = common::run(&spec);
    assert!(fin.summary.steps > 100);
    // with a controller that changes its command every sample (landing mode)
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("controllers/soft-torque.toml");
    let (name, c) = stickslip::input::load_controller(&path).unwrap();
    let choice = stickslip::control::NamedSpec { name, spec: c };
    stickslip::engine::run(&spec, Some(&choice), &Default::default()).unwrap();
}
