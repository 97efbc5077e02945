//! The summary of one finished run: the metrics of DESIGN.md plus identification and
//! cost. Its fields are rendered through the one column model ([`super::columns`]).

use crate::metrics::Metrics;
use crate::sim::RunOutput;

/// One run's summary, as printed by `run --json` and as a benchmark or sweep row.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    /// Scenario name.
    pub scenario: String,
    /// Controller name (controller file stem, or the kind for the scenario's own).
    pub controller: String,
    /// Trace metrics over the window.
    pub metrics: Metrics,
    /// Accepted integration steps.
    pub steps: u64,
    /// Mode switches (stick/slip events).
    pub events: u64,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: u64,
    /// Wall time of the stepping (first step to end), without set-up and file I/O, s.
    pub wall_seconds: f64,
    /// Wall time of the set-up before the first step (plant, solver, initial modes), s.
    pub setup_seconds: f64,
    /// Median controller update time (the loop thread's CPU time), µs.
    pub update_time_median_us: f64,
    /// 99th-percentile controller update time (CPU), µs.
    pub update_time_p99_us: f64,
    /// Largest controller update time (CPU), µs.
    pub update_time_max_us: f64,
    /// Controller fallbacks (e.g. QP failures).
    pub fallbacks: u64,
    /// Time the torque actuator was at a limit (range bound, full rate, or clamped), s.
    pub time_at_limit: f64,
    /// Relative closure of the energy balance over the whole run.
    pub energy_balance_relative: f64,
    /// Warnings (e.g. a fixed step that cannot resolve the Karnopp band).
    pub warnings: Vec<String>,
    /// The controller's own diagnostics (key, value), e.g. QP iterations.
    pub controller_diagnostics: Vec<(&'static str, f64)>,
}

impl RunSummary {
    /// Assembles a summary; the energy balance is closed over the whole trace.
    pub fn new(scenario: &str, controller: &str, metrics: Metrics, out: &RunOutput) -> Self {
        let d = &out.diagnostics;
        let end = out.trace.t.last().copied().unwrap_or(0.0);
        let energy_rel = crate::metrics::energy_balance(&out.trace, (0.0, end)).relative;
        RunSummary {
            scenario: scenario.to_string(),
            controller: controller.to_string(),
            metrics,
            steps: out.stats.steps,
            events: out.stats.events,
            rhs_evaluations: out.stats.rhs,
            wall_seconds: out.wall_seconds,
            setup_seconds: out.setup_seconds,
            update_time_median_us: d.update_time_median_us(),
            update_time_p99_us: d.update_time_p99_us(),
            update_time_max_us: d.update_time_max_us(),
            fallbacks: d.fallbacks,
            time_at_limit: d.time_at_limit,
            energy_balance_relative: energy_rel,
            warnings: out.warnings.clone(),
            controller_diagnostics: d.controller.clone(),
        }
    }
}
