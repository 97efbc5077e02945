//! The figure of one run (`run --out`): bit and surface speed, motor and string torque,
//! and the Karnopp modes of both ends over time, stacked on one time axis. Fast
//! oscillations are drawn as their min/max envelope per pixel column
//! ([`crate::plot::envelope`]).

use std::path::Path;

use crate::error::Error;
use crate::io::write_atomic;
use crate::plot::{palette, stacked_plot_svg, xy, Series, StackPanel};
use crate::sim::Trace;

/// Figure size, px.
pub const RUN_PLOT_SIZE: (u32, u32) = (1100, 820);

/// A held signal as a step function: the value of row i holds until row i + 1.
fn steps(t: &[f64], v: impl Iterator<Item = f64>) -> Vec<(f64, f64)> {
    let v: Vec<f64> = v.collect();
    let mut out = Vec::with_capacity(2 * t.len());
    for i in 0..t.len() {
        if i > 0 {
            out.push((t[i], v[i - 1]));
        }
        out.push((t[i], v[i]));
    }
    out
}

/// The SVG of a run's trace: speeds (rad/s), torques (N·m: motor torque T_m = k_m·u held,
/// string torque k·(phi_r − phi_b) + c·(w_r − w_b), on the string the top element's), and
/// modes (1 slipping forward, 0 stuck, −1 slipping backward), titled `title`.
pub fn run_plot_svg(trace: &Trace, title: &str) -> Result<String, Error> {
    let (bit, top, third) = (palette(0), palette(1), palette(2));
    let modes = |m: &[i8]| steps(&trace.t, m.iter().map(|&x| f64::from(x)));
    let panels = [
        StackPanel {
            y_label: "speed (rad/s)".into(),
            series: vec![
                Series::line("surface w_r", xy(&trace.t, &trace.w_r)).color(top).dashed(),
                Series::line("bit w_b", xy(&trace.t, &trace.w_b)).color(bit),
            ],
        },
        StackPanel {
            y_label: "torque (N·m)".into(),
            series: vec![
                Series::line("motor T_m", steps(&trace.t, trace.t_m.iter().copied())).color(third),
                Series::line("string torque", xy(&trace.t, &trace.string_torque)).color(bit),
            ],
        },
        StackPanel {
            y_label: "mode (1 fwd, 0 stuck, −1 back)".into(),
            series: vec![
                Series::line("surface", modes(&trace.mode_r)).color(top).dashed(),
                Series::line("bit", modes(&trace.mode_b)).color(bit),
            ],
        },
    ];
    stacked_plot_svg(title, "time (s)", &panels, RUN_PLOT_SIZE)
}

/// Writes [`run_plot_svg`] to `path` (atomically).
pub fn write_run_plot(path: &Path, trace: &Trace, title: &str) -> Result<(), Error> {
    write_atomic(path, run_plot_svg(trace, title)?.as_bytes())
}
