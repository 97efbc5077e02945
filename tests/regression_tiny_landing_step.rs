//! Regression: a stop a few ulps after the previous one (a delayed sensor capture at
//! k·Ts - delay next to a sample instant) made the event solver take a step of ~1e-15 s
//! while landing on stops; that step's size became the proposal for the next step,
//! which then fell below h_min: "step size underflow at t = 0.05 s".

mod common;

use stickslip::sim::integrator::{Dopri5, Rhs, Settings};

#[test]
fn downhole_delay_scenario_runs_with_closed_loop_landing() {
    let spec = common::scenario("field-downhole-delay", &[]);
    let fin = common::run(&spec);
    assert!(fin.summary.steps > 100);
    // with a controller that changes its command every sample (landing mode)
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("controllers/soft-torque.toml");
    let (name, c) = stickslip::spec::load_controller(&path).unwrap();
    let choice = stickslip::runner::ControllerChoice { name, spec: c };
    stickslip::runner::run(&spec, Some(&choice), &Default::default()).unwrap();
}

struct Decay;
impl Rhs<1> for Decay {
    fn eval(&self, y: &[f64; 1], dy: &mut [f64; 1]) {
        dy[0] = -y[0];
    }
}

#[test]
fn a_step_cut_to_a_tiny_limit_does_not_shrink_the_next_proposal() {
    let mut integ = Dopri5::new(Settings::default());
    let (y, k1) = ([1.0], [-1.0]);
    let s = integ.step(&Decay, 0.0, &y, &k1, 1.0).unwrap();
    let before = integ.h_next.unwrap();
    let s2 = integ.step(&Decay, s.t1(), &s.y1, &s.f1, 1e-15).unwrap();
    assert_eq!(s2.h, 1e-15);
    assert!(integ.h_next.unwrap() >= before, "{} < {before}", integ.h_next.unwrap());
}
