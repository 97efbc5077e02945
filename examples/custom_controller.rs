//! A controller defined OUTSIDE the crate, benched beside the built-in ones without
//! touching `src/`: implement [`Controller`] for the law and [`ControllerFactory`] to
//! build it, then add the factory to the benchmark's inputs.
//!
//! `cargo test` builds and runs this example (it is a test target with `harness = false`);
//! `cargo run --release --example custom_controller` prints the table.
//!
//! The law: an impedance-matched PI on surface speed, Kp = Z = sqrt(k·J_b) (the lumped
//! string's characteristic impedance, N·m·s/rad) and Ki = w_t²·J_r / 4, with the
//! holding torque of the nominal friction as feed-forward; the output is clipped to
//! the actuator range.

use std::sync::Arc;

use stickslip::control::{
    Command, ControlContext, ControlError, Controller, ControllerFactory, Measurement, NamedSpec, Requirements,
    ScenarioController, Tick,
};
use stickslip::engine::Silent;
use stickslip::input::{load_controller, ScenarioSpec};
use stickslip::report::bench::{run_matrix, BenchInputs, Outcome};

/// The law's state.
struct ImpedancePi {
    kp: f64,
    ki: f64,
    feed_forward: f64,
    integral: f64,
    ts: f64,
    range: (f64, f64),
}

impl Controller for ImpedancePi {
    fn name(&self) -> &str {
        "impedance-pi"
    }
    fn reset(&mut self, ctx: &ControlContext) -> Result<(), ControlError> {
        let p = &ctx.plant;
        if !(p.k > 0.0 && p.j_b > 0.0) {
            return Err(ControlError::new("impedance-pi", "needs k > 0 and J_b > 0"));
        }
        let w_t = (p.k * (p.j_r + p.j_b) / (p.j_r * p.j_b)).sqrt();
        self.kp = (p.k * p.j_b).sqrt();
        self.ki = w_t * w_t * p.j_r / 4.0;
        let r = ctx.speed_ref.unwrap_or(0.0);
        self.feed_forward = ctx.rotary_friction.1 + ctx.bit_friction.1 + (p.c_r + p.c_b) * r;
        self.integral = 0.0;
        self.ts = ctx.sample_time;
        self.range = ctx.u_range;
        Ok(())
    }
    fn update(&mut self, tick: Tick, y: &Measurement) -> Command {
        let e = tick.speed_ref.unwrap_or(0.0) - y.surface_speed;
        let unclipped = self.feed_forward + self.kp * e + self.integral + self.ki * e * self.ts;
        let u = unclipped.clamp(self.range.0, self.range.1);
        if u == unclipped {
            self.integral += self.ki * e * self.ts; // no wind-up while saturated
        }
        Command::torque(u)
    }
}

/// Builds the law for each run.
struct ImpedancePiFactory;

impl ControllerFactory for ImpedancePiFactory {
    fn name(&self) -> &str {
        "impedance-pi"
    }
    fn requires(&self) -> Requirements {
        Requirements { speed_ref: true, ..Requirements::default() }
    }
    fn build(&self) -> Box<dyn Controller> {
        Box::new(ImpedancePi { kp: 0.0, ki: 0.0, feed_forward: 0.0, integral: 0.0, ts: 0.0, range: (0.0, 0.0) })
    }
}

fn main() {
    let short = ["sim.duration=60".to_string(), "sim.window=[30,60]".to_string()];
    let scenarios = ["scenarios/lab-exp-speed12.toml", "scenarios/lab-coulomb-speed12.toml"]
        .iter()
        .map(|p| Arc::new(ScenarioSpec::load(p.as_ref(), &short).expect("scenario loads")))
        .collect();
    let mut inputs = BenchInputs { scenarios, controllers: vec![("baseline".into(), Arc::new(ScenarioController))] };
    for f in ["controllers/soft-torque.toml", "controllers/pid-stiff.toml"] {
        let (stem, spec) = load_controller(f.as_ref()).expect("controller loads");
        inputs.controllers.push((stem.clone(), Arc::new(NamedSpec::new(stem, spec))));
    }
    let inputs = inputs.with_factory(Arc::new(ImpedancePiFactory));
    let report = run_matrix(&inputs, Some(2), &Silent).expect("bench runs");
    println!("{:<22} {:<14} {:>8} {:>8} {:>10}", "scenario", "controller", "status", "ssi", "mean w_b");
    for row in &report.rows {
        match &row.outcome {
            Outcome::Ok(s) => println!(
                "{:<22} {:<14} {:>8} {:>8.4} {:>10.4}",
                row.scenario, row.controller, "ok", s.metrics.ssi, s.metrics.bit_speed_mean
            ),
            other => println!("{:<22} {:<14} {:>8}", row.scenario, row.controller, other.status()),
        }
    }
    // The external law ran on every scenario, beside the built-in ones, with finite results.
    let mine: Vec<_> = report.rows.iter().filter(|r| r.controller == "impedance-pi").collect();
    assert_eq!(mine.len(), 2);
    for r in mine {
        let s = r.summary().unwrap_or_else(|| panic!("impedance-pi on {}: {:?}", r.scenario, r.outcome));
        assert!(s.metrics.bit_speed_mean.is_finite() && s.metrics.bit_speed_mean > 0.0, "{s:?}");
    }
}
