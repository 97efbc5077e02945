//! Outputs: run summaries (JSON / text), time-series CSV, benchmark tables, SVG plots.
//! Every file is written to a temporary name and renamed, so an interrupted run
//! never leaves a truncated output.

/// `writeln!` into a `String` (which cannot fail).
macro_rules! out {
    ($s:expr, $($t:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($s, $($t)*);
    }};
}

// Imports inside report/ go one way (no circle): format, verdict, timing import no
// sibling; matrix none; ranking -> matrix, verdict; bench_plots and markdown ->
// matrix, ranking, format, verdict (markdown also -> bench_plots for file names);
// string_compare -> matrix, ranking, format, verdict; bench -> all of these;
// paper -> verdict; run_plot -> none; aarsnes_shor -> none.
pub mod aarsnes_shor;
pub mod bench;
pub mod bench_plots;
pub mod format;
pub mod markdown;
pub mod matrix;
pub mod paper;
pub mod ranking;
pub mod run_plot;
pub mod string_compare;
pub mod timing;
pub mod verdict;

use crate::sim::Trace;

pub use crate::engine::RunSummary;

pub use crate::io::write_atomic;

impl RunSummary {
    /// A readable summary table.
    pub fn to_text(&self) -> String {
        let m = &self.metrics;
        let f = format::fixed;
        let opt = |v: Option<f64>| v.map(|x| f(x, 4)).unwrap_or_else(|| "inf (bit sticks or reverses)".into());
        let v = verdict::Verdict::of(m);
        let verdict = format!("{} ({})", v.label(), v.meaning());
        let mut s = String::new();
        let mut line = |k: &str, v: String| s.push_str(&format!("  {k:<24} {v}\n"));
        line("scenario", self.scenario.clone());
        line("controller", self.controller.clone());
        line("verdict", verdict.to_string());
        line("speed_ratio (max/min)", opt(m.speed_ratio));
        line("ssi", f(m.ssi, 4));
        line("stick_fraction", f(m.stick_fraction, 4));
        line("stick_slip_period", m.stick_slip_period.map(|p| format!("{} s", f(p, 4))).unwrap_or_else(|| "-".into()));
        line(
            "bit speed min/mean/max",
            format!("{} / {} / {} rad/s", f(m.bit_speed_min, 4), f(m.bit_speed_mean, 4), f(m.bit_speed_max, 4)),
        );
        line("surface_speed_mean", format!("{} rad/s", f(m.surface_speed_mean, 4)));
        line("torque peak / rms", format!("{} / {} N·m", f(m.torque_peak, 4), f(m.torque_rms, 4)));
        line("energy", format!("{:.6e} J", m.energy));
        line("energy_per_rad", m.energy_per_rad.map(|e| format!("{} J/rad", f(e, 6))).unwrap_or_else(|| "-".into()));
        line("mode_switches", m.mode_switches.to_string());
        line("steps / events / rhs", format!("{} / {} / {}", self.steps, self.events, self.rhs_evaluations));
        line("energy balance (rel.)", format!("{:.2e}", self.energy_balance_relative));
        line("update time med/max", format!("{:.2} / {:.2} µs", self.update_time_median_us, self.update_time_max_us));
        line("wall_seconds", format!("{:.6}", self.wall_seconds));
        line("setup_seconds", format!("{:.6}", self.setup_seconds));
        s
    }
}

/// The time-series CSV of DESIGN.md: `t,phi_r,w_r,phi_b,w_b,u,string_torque,mode_r,mode_b`
/// followed by `wob,e_in,e_visc,e_fric,event`. All rows (samples and events). A string
/// run (`[plant] model = "string"`) appends the node speeds `w_node_0 .. w_node_N`, rad/s
/// (node 0 the top drive, equal to `w_r`; node N the bit, equal to `w_b`); the
/// two-inertia CSV has no further column.
pub fn trace_csv(trace: &Trace) -> String {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(trace.len() * (120 + 20 * trace.nodes));
    s.push_str("t,phi_r,w_r,phi_b,w_b,u,string_torque,mode_r,mode_b,wob,e_in,e_visc,e_fric,event");
    for j in 0..trace.nodes {
        let _ = write!(s, ",w_node_{j}");
    }
    s.push('\n');
    for i in 0..trace.len() {
        let _ = write!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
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
        );
        for w in trace.node_speeds(i).unwrap_or_default() {
            let _ = write!(s, ",{w}");
        }
        s.push('\n');
    }
    s
}
