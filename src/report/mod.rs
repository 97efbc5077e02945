//! Outputs: run summaries (JSON / text), time-series CSV, benchmark tables, SVG plots.
//! Every file is written to a temporary name and renamed, so an interrupted run
//! never leaves a truncated output.

pub mod bench;
pub mod markdown;
pub mod paper;
pub mod verdict;

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use crate::error::Error;
use crate::metrics::Metrics;
use crate::sim::{RunOutput, Trace};

/// One run, as printed by `run --json` and as a benchmark row: the metrics of
/// DESIGN.md plus identification and cost. Key names are a user contract.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// Scenario name.
    pub scenario: String,
    /// Controller name (controller file stem, or `<scenario>` for the scenario's own).
    pub controller: String,
    /// Trace metrics over the window.
    #[serde(flatten)]
    pub metrics: Metrics,
    /// Accepted integration steps.
    pub steps: u64,
    /// Mode switches (stick/slip events).
    pub events: u64,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: u64,
    /// Wall time of the simulation itself, without file I/O, s.
    pub wall_seconds: f64,
    /// Median controller update time, µs.
    pub update_time_median_us: f64,
    /// 99th-percentile controller update time, µs.
    pub update_time_p99_us: f64,
    /// Largest controller update time, µs.
    pub update_time_max_us: f64,
    /// Controller fallbacks (e.g. QP failures).
    pub fallbacks: u64,
    /// Time the torque actuator was at a limit (range bound, full rate, or clamped), s.
    pub time_at_limit: f64,
    /// Relative closure of the energy balance over the whole run.
    pub energy_balance_relative: f64,
    /// Warnings (e.g. a fixed step that cannot resolve the Karnopp band).
    pub warnings: Vec<String>,
}

impl RunSummary {
    /// Assembles a summary.
    pub fn new(scenario: &str, controller: &str, metrics: Metrics, out: &RunOutput, energy_rel: f64) -> Self {
        let d = &out.diagnostics;
        RunSummary {
            scenario: scenario.to_string(),
            controller: controller.to_string(),
            metrics,
            steps: out.stats.steps,
            events: out.stats.events,
            rhs_evaluations: out.stats.rhs,
            wall_seconds: out.wall_seconds,
            update_time_median_us: d.update_time_median_us(),
            update_time_p99_us: d.update_time_p99_us(),
            update_time_max_us: d.update_time_max_us(),
            fallbacks: d.fallbacks,
            time_at_limit: d.time_at_limit,
            energy_balance_relative: energy_rel,
            warnings: out.warnings.clone(),
        }
    }

    /// A readable summary table.
    pub fn to_text(&self) -> String {
        let m = &self.metrics;
        let opt =
            |v: Option<f64>| v.map(|x| format!("{x:.4}")).unwrap_or_else(|| "inf (bit sticks or reverses)".into());
        let v = verdict::Verdict::of(m);
        let verdict = format!("{} ({})", v.label(), v.meaning());
        let mut s = String::new();
        let mut line = |k: &str, v: String| s.push_str(&format!("  {k:<24} {v}\n"));
        line("scenario", self.scenario.clone());
        line("controller", self.controller.clone());
        line("verdict", verdict.to_string());
        line("speed_ratio (max/min)", opt(m.speed_ratio));
        line("ssi", format!("{:.4}", m.ssi));
        line("stick_fraction", format!("{:.4}", m.stick_fraction));
        line("stick_slip_period", m.stick_slip_period.map(|p| format!("{p:.4} s")).unwrap_or_else(|| "-".into()));
        line(
            "bit speed min/mean/max",
            format!("{:.4} / {:.4} / {:.4} rad/s", m.bit_speed_min, m.bit_speed_mean, m.bit_speed_max),
        );
        line("surface_speed_mean", format!("{:.4} rad/s", m.surface_speed_mean));
        line("torque peak / rms", format!("{:.4} / {:.4} N·m", m.torque_peak, m.torque_rms));
        line("energy", format!("{:.6e} J", m.energy));
        line("energy_per_rad", m.energy_per_rad.map(|e| format!("{e:.6} J/rad")).unwrap_or_else(|| "-".into()));
        line("mode_switches", m.mode_switches.to_string());
        line("steps / events / rhs", format!("{} / {} / {}", self.steps, self.events, self.rhs_evaluations));
        line("energy balance (rel.)", format!("{:.2e}", self.energy_balance_relative));
        line("update time med/max", format!("{:.2} / {:.2} µs", self.update_time_median_us, self.update_time_max_us));
        line("wall_seconds", format!("{:.6}", self.wall_seconds));
        s
    }
}

/// Writes `contents` to `path` atomically (temporary file in the same directory, then rename).
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), Error> {
    let io = |e: std::io::Error| Error::Io { path: path.display().to_string(), source: e };
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(io)?;
    let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(contents)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res.map_err(io)
}

/// The time-series CSV of DESIGN.md: `t,phi_r,w_r,phi_b,w_b,u,string_torque,mode_r,mode_b`
/// followed by `wob,e_in,e_visc,e_fric,event`. All rows (samples and events).
pub fn trace_csv(trace: &Trace) -> String {
    let mut s = String::with_capacity(trace.len() * 120);
    s.push_str("t,phi_r,w_r,phi_b,w_b,u,string_torque,mode_r,mode_b,wob,e_in,e_visc,e_fric,event\n");
    for i in 0..trace.len() {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            trace.t[i],
            trace.phi_r[i],
            trace.w_r[i],
            trace.phi_b[i],
            trace.w_b[i],
            trace.u[i],
            trace.string_torque[i],
            trace.mode_r[i],
            trace.mode_b[i],
            trace.wob[i],
            trace.e_in[i],
            trace.e_visc[i],
            trace.e_fric[i],
            u8::from(trace.is_event[i])
        ));
    }
    s
}
