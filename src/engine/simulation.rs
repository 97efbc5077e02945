//! The steppable simulation of a scenario: [`Simulation`] is the closed loop of
//! [`crate::sim::Stepper`] built from a validated scenario, with the scenario's solver,
//! sensors, delays, noise, actuator limits, schedule and divergence envelope, and the
//! scenario's metrics window. It has no controller: the caller (the engine's own loop,
//! Python, a Gymnasium agent, an FMU master) computes the commands.
//!
//! ```
//! use stickslip::control::Command;
//! use stickslip::engine::Simulation;
//! use stickslip::sim::LoopOptions;
//! use stickslip::input::ScenarioSpec;
//!
//! let sets = ["sim.duration=30".to_string(), "sim.window=[10,30]".to_string()];
//! let spec = ScenarioSpec::load("scenarios/paper-fig3-u7.4.toml".as_ref(), &sets).unwrap();
//! let mut sim = Simulation::new(&spec, &LoopOptions::default()).unwrap();
//! let mut m = sim.measurement(); // at t = 0
//! while !sim.done() {
//!     m = sim.step(Command::torque(7.4)).unwrap(); // one sample Ts = 0.1 s
//! }
//! assert!(m.surface_speed > 0.0 && sim.t() == 30.0);
//! assert!(sim.metrics().unwrap().bit_sticks);
//! ```
//!
//! API: [`Simulation::new`]; [`Stepper::measurement`] (the sensors at `t()`),
//! [`Stepper::step`] (hold a command for one sample), [`Stepper::advance_to`] (hold it
//! to any later time, for co-simulation), [`Stepper::t`], [`Stepper::done`],
//! [`Stepper::tick`] (what a controller is told with the measurement),
//! [`Stepper::trace`], [`Stepper::truth`] (true state, modes, string torque),
//! [`Simulation::metrics`], [`Simulation::warnings`], [`Simulation::context`] (the nominal
//! context a controller is reset with) and [`Simulation::finish`] (the run's output).
//! `Simulation` dereferences to its [`Stepper`] for the stepping methods.

use std::ops::{Deref, DerefMut};

use super::build::{control_context, sim_setup};
use super::{metrics_context, RunSummary};
use crate::control::{ControlContext, Controller};
use crate::error::{Error, InputError, SimError};
use crate::input::ScenarioSpec;
use crate::metrics::{self, Metrics, MetricsContext};
use crate::sim::{self, AnySolver, LoopOptions, RunOutput, Stepper, UpdateTimer};

/// A scenario's closed loop, stepped by the caller (see the module docs).
pub struct Simulation {
    stepper: Stepper<AnySolver>,
    file: String,
    name: String,
    window: (f64, f64),
    metrics: MetricsContext,
    context: ControlContext,
    warnings: Vec<String>,
}

impl Simulation {
    /// The simulation of a validated scenario at t = 0, with the first measurement read.
    /// Fails only when the initial state is already outside the divergence envelope.
    pub fn new(spec: &ScenarioSpec, opts: &LoopOptions) -> Result<Simulation, SimError> {
        let t0 = std::time::Instant::now();
        let setup = sim_setup(spec);
        let (solver, warnings) = sim::solver_for(&setup);
        let mut stepper = Stepper::with_solver(setup, solver, opts)?;
        stepper.count_setup_from(t0);
        Ok(Simulation {
            stepper,
            file: spec.file.clone(),
            name: spec.name.clone(),
            window: spec.sim.window,
            metrics: metrics_context(spec),
            context: control_context(spec),
            warnings,
        })
    }

    /// What a controller of this scenario is told at its reset (the nominal plant).
    pub fn context(&self) -> &ControlContext {
        &self.context
    }

    /// Warnings about the run (e.g. a fixed step that cannot resolve the Karnopp band).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The metrics over the scenario's window, as `run` computes them, from the trace so
    /// far (an error while the window is not yet simulated).
    pub fn metrics(&self) -> Result<Metrics, Error> {
        metrics::compute(self.stepper.trace(), self.window, &self.metrics)
            .map_err(|e| InputError::key(self.file.clone(), "sim.window", e.to_string()).into())
    }

    /// The summary of the run so far (metrics over the window, solver work, warnings),
    /// reported under the controller name `label`, as a row of `run --json`.
    pub fn summary(&self, label: &str) -> Result<RunSummary, Error> {
        let mut out = self.stepper.snapshot();
        out.warnings = self.warnings.clone();
        Ok(RunSummary::new(&self.name, label, self.metrics()?, &out))
    }

    /// The scenario's metrics window, s.
    pub fn window(&self) -> (f64, f64) {
        self.window
    }

    /// Closes the loop with `controller` (reset with [`Simulation::context`]) until the end
    /// or the first error; the trace up to an error is kept.
    pub fn run_controller(&mut self, controller: &mut dyn Controller, timer: &mut UpdateTimer) -> Result<(), SimError> {
        let ctx = self.context.clone();
        sim::drive(&mut self.stepper, controller, &ctx, timer)
    }

    /// The run's output (trace, solver work, diagnostics, warnings); `controller` gives
    /// its diagnostics and `timer` the update times where a controller closed the loop.
    pub fn finish(self, controller: Option<&dyn Controller>, timer: UpdateTimer) -> RunOutput {
        let mut out = self.stepper.into_output(controller, timer);
        out.warnings = self.warnings;
        out
    }
}

impl Deref for Simulation {
    type Target = Stepper<AnySolver>;
    fn deref(&self) -> &Self::Target {
        &self.stepper
    }
}

impl DerefMut for Simulation {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.stepper
    }
}
