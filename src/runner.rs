//! Orchestration: a validated scenario and a controller spec in, a trace and a
//! summary out. Shared by `run`, `bench`, `sweep` and the tests.

use crate::control::ControllerSpec;
use crate::error::{Error, InputError};
use crate::metrics;
use crate::report::RunSummary;
use crate::scenario::ScenarioSpec;
use crate::sim::{self, LoopOptions, RunOutput};

/// The controller a run uses and the name it is reported under.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerChoice {
    /// Reported name (controller file stem; `scenario` for the scenario's own).
    pub name: String,
    /// The spec.
    pub spec: ControllerSpec,
}

impl ControllerChoice {
    /// The scenario's own `[controller]`, reported as its kind.
    pub fn of_scenario(spec: &ScenarioSpec) -> Self {
        ControllerChoice { name: spec.controller.kind().to_string(), spec: spec.controller.clone() }
    }
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct Finished {
    /// Raw output (trace, stats, diagnostics).
    pub output: RunOutput,
    /// Summary with metrics.
    pub summary: RunSummary,
}

/// Runs `spec` with `choice` (or the scenario's own controller), computes metrics over
/// the window and the energy balance over the whole run.
pub fn run(spec: &ScenarioSpec, choice: Option<&ControllerChoice>, opts: &LoopOptions) -> Result<Finished, Error> {
    let own = ControllerChoice::of_scenario(spec);
    let choice = choice.unwrap_or(&own);
    spec.check_requirements(&choice.spec, &spec.file)?;
    let mut ctrl = choice.spec.build(&choice.name);
    let output = sim::run(spec, ctrl.as_mut(), opts)?;
    let mctx = metrics::MetricsContext::new(
        spec.operating_point_at(spec.sim.window.1).speed_ref,
        std::f64::consts::TAU / spec.plant.torsional_frequency(),
    );
    let m = metrics::compute(&output.trace, spec.sim.window, &mctx)
        .map_err(|e| InputError::key(spec.file.clone(), "sim.window", e.to_string()))?;
    let eb = metrics::energy_balance(&output.trace, (0.0, spec.sim.duration));
    let summary = RunSummary::new(&spec.name, &choice.name, m, &output, eb.relative);
    Ok(Finished { output, summary })
}
