//! `reports/aarsnes-shor-2018.md`: the reproduction of Aarsnes & Shor (2018), "Torsional
//! vibrations with bit off bottom" (J. Petroleum Sci. Eng. 163, 712-721), section 4, on
//! their synthetic Well A (`scenarios/well-a-startup-{40,60,80}rpm.toml`), written by
//! `stickslip report` beside paper.md.
//!
//! Analytic results of the paper (its numbering), for a string off bottom whose wellbore
//! friction per metre F_c(x) = μ·g·(ρ − ρ_mud)·A·sin(inc)·r_o (N·m/m) is the only load:
//! - (26) stuck torque profile τ(x) = ∫_x^L F_c dξ (N·m); (27)/(38) break-off torque at
//!   the top τ_m = τ(0) = ∫_0^L F_c dx.
//! - (29) static twist at the top φ_s = ∫_0^L τ(x)/(G·J_p) dx (rad); (33) the twist to
//!   rebuild after a slip phase Δφ(0) = 2(1 − f_rat)·φ_s; (34) build-up time
//!   t_bu = Δφ(0)/ω_TD (s).
//! - (30) minimum top torque τ_m·(1 − 2(1 − f_rat)), so (39) the swing 2(1 − f_rat)·τ_m.
//!   Derivation (ours): when the whole string breaks free at once, the friction drops by
//!   (1 − f_rat)·F_c everywhere, a step load on a string with a speed-held top (clamped
//!   in the moving frame) and a free bit. Its static effect is −(1 − f_rat)·τ(x); the
//!   free vibration about the new static state starts from that offset with zero speed,
//!   and at the clamped top the d'Alembert solution gives torque offsets between +1 and
//!   −1 times the static change (the up-going wave reflects with the sign of a fixed end,
//!   the free bit reflects the torque wave with the opposite sign), so the top torque
//!   swings from τ_m down to τ_m − 2(1 − f_rat)·τ_m, reached half a period t_fp/2 after
//!   the release. This needs every element to keep slipping forward until then.
//! - (35)/(40) period t_p ≈ t_bu + t_fp, t_fp the fundamental period of the string with
//!   the top held (the free vibration above); "stick dominated" when t_bu > t_fp.
//!
//! Every number is computed when the report is generated, from the scenario files and
//! the library; the reference scheme's numbers (Python, tools/reference/) are read from
//! the CSV that `tools/well/reference_results.py` writes (the Rust report cannot run it).
//!
//! Cycle statistics ([`CycleStats`]) use the same rules as that script, on the sample rows
//! (every sample time) only.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::analysis::modes::{large_chain_modes, transfer_matrix_frequencies, FrictionSlopes};
use crate::engine::{self, EngineOptions, Finished, Job, Silent};
use crate::error::{Error, InputError};
use crate::input::{ScenarioSource, ScenarioSpec};
use crate::io::write_atomic;
use crate::plant::string::StringParams;
use crate::plot::{
    heat_map_svg, line_plot_svg, palette, stacked_plot_svg, viridis, HeatGrid, HeatMap, Rgb, Series, StackPanel,
};
use crate::sim::{LoopOptions, Trace};

/// File name of the report, relative to the output directory.
pub const AARSNES_SHOR_NAME: &str = "aarsnes-shor-2018.md";
/// The reference results (CSV) written by `tools/well/reference_results.py`.
pub const REFERENCE_CSV: &str = "tools/well/aarsnes-shor-reference.csv";
/// A bit speed below this counts as stuck, rad/s (the well solver's stuck nodes are exactly 0).
pub const STUCK_SPEED: f64 = 1e-9;
/// A cycle starts where the bit leaves a stuck sample and then slips longer than this, s.
pub const LONG_SLIP: f64 = 1.0;
/// Elements of the sweeps (Figs. 9-11, bisection): coarser than the files' 1,000 to keep the
/// report's run time modest; the tables say where it is used.
pub const SWEEP_ELEMENTS: usize = 500;

/// Where the report reads from and writes to.
#[derive(Debug, Clone)]
pub struct WellReportConfig {
    /// Directory holding `well-a-startup-*rpm.toml`. Default `scenarios`.
    pub scenarios: PathBuf,
    /// Output directory. Default `reports`.
    pub out: PathBuf,
    /// The reference CSV. Default [`REFERENCE_CSV`].
    pub reference: PathBuf,
}

impl Default for WellReportConfig {
    fn default() -> Self {
        WellReportConfig {
            scenarios: PathBuf::from("scenarios"),
            out: PathBuf::from("reports"),
            reference: PathBuf::from(REFERENCE_CSV),
        }
    }
}

/// The analytic quantities of section 4 for one string (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WellAnalytic {
    /// (38) τ_m = ∫_0^L F_c dx, N·m.
    pub tau_m: f64,
    /// (29) static twist at the top at break-off ∫_0^L τ/(G J_p) dx, rad (lumped: Σ_j τ_j/k_j).
    pub static_twist: f64,
    /// f_rat (dynamic / static).
    pub f_rat: f64,
    /// Fundamental frequency with the top held (J_r → ∞), continuous string (transfer matrix), Hz.
    pub f_fixed_hz: f64,
    /// The same on the lumped chain of the scenario's N (Sturm bisection), Hz.
    pub f_fixed_lumped_hz: f64,
    /// Lowest flexible mode with the top drive a free inertia J_r (transfer matrix), Hz.
    pub f_free_hz: f64,
    /// Quarter-wave frequency c/(4L) of a uniform drill pipe of the whole length (no BHA), Hz.
    pub f_uniform_hz: f64,
}

impl WellAnalytic {
    /// From the string of a well scenario.
    pub fn of(sp: &StringParams) -> Self {
        let lim = sp.side_friction_limits();
        let el = sp.element_data();
        // Element j carries the static limits of the nodes below it (26).
        let mut below: f64 = lim.iter().sum::<f64>() - lim[0];
        let mut twist = 0.0;
        for (j, &(_, _, k, _)) in el.iter().enumerate() {
            twist += below / k;
            below -= lim[j + 1];
        }
        let mut held = sp.clone();
        held.j_r = 1e12;
        let hz = |w: &[f64]| w.first().map_or(f64::NAN, |w| w / std::f64::consts::TAU);
        let lumped = large_chain_modes(&held.chain(), FrictionSlopes::default(), 1);
        WellAnalytic {
            tau_m: sp.break_off_torque(),
            static_twist: twist,
            f_rat: sp.well.as_ref().map_or(1.0, |w| w.friction_ratio),
            f_fixed_hz: hz(&transfer_matrix_frequencies(&held, 1, 0.01)),
            f_fixed_lumped_hz: lumped.first().map_or(f64::NAN, |m| m.frequency_hz),
            f_free_hz: hz(&transfer_matrix_frequencies(sp, 1, 0.01)),
            f_uniform_hz: sp.wave_speed() / (4.0 * sp.length()),
        }
    }
    /// t_fp = 1/f_fixed, s.
    pub fn t_fp(&self) -> f64 {
        1.0 / self.f_fixed_hz
    }
    /// (33) Δφ(0) = 2(1 − f_rat)·φ_s, rad.
    pub fn build_up_twist(&self) -> f64 {
        2.0 * (1.0 - self.f_rat) * self.static_twist
    }
    /// (39) swing 2(1 − f_rat)·τ_m, N·m.
    pub fn swing(&self) -> f64 {
        2.0 * (1.0 - self.f_rat) * self.tau_m
    }
    /// (30) minimum top torque τ_m(1 − 2(1 − f_rat)), N·m.
    pub fn min_torque(&self) -> f64 {
        self.tau_m - self.swing()
    }
    /// (34) t_bu = Δφ(0)/ω_TD at top speed `w` (rad/s), s.
    pub fn build_up_time(&self, w: f64) -> f64 {
        self.build_up_twist() / w
    }
    /// (40) t_p = t_bu + t_fp at top speed `w`, s.
    pub fn period(&self, w: f64) -> f64 {
        self.build_up_time(w) + self.t_fp()
    }
}

/// Stick-slip cycle statistics of a run from its sample rows (rules in the module docs
/// and in `tools/well/reference_results.py`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleStats {
    /// Time of the first sample with the bit moving, s.
    pub first_release: Option<f64>,
    /// Top (string) torque at that sample, N·m.
    pub release_torque: Option<f64>,
    /// Time of the first cycle start (the bit leaves a stuck sample and slips longer than
    /// [`LONG_SLIP`]: the first full break-off), s.
    pub first_cycle: Option<f64>,
    /// Top torque at that sample, N·m.
    pub first_cycle_torque: Option<f64>,
    /// Cycles (between starts) in the window.
    pub cycles: usize,
    /// Mean spacing of the cycle starts in the window, s (`None` with fewer than 2).
    pub period: Option<f64>,
    /// Mean over the window's cycles of max − min top torque (without 2 starts: over the window), N·m.
    pub swing: f64,
    /// Mean over the window's cycles of max − min top torque during the slip phase only
    /// (from the cycle start to the bit's next stuck sample): what (39) describes, without
    /// the transient after the bit sticks, N·m. NaN without a cycle start in the window.
    pub slip_swing: f64,
    /// Mean over the window's cycles of the max top torque (or the window's max), N·m.
    pub torque_max: f64,
    /// Mean over the window's cycles of the min top torque (or the window's min), N·m.
    pub torque_min: f64,
    /// Largest top torque between the first and second cycle start (or in the window), N·m.
    pub peak: f64,
    /// Share of the window's samples with the bit stuck.
    pub stuck_share: f64,
}

impl CycleStats {
    /// Statistics of `trace` with metrics window `window` (s).
    pub fn of(trace: &Trace, window: (f64, f64)) -> Self {
        let rows: Vec<usize> = (0..trace.len()).filter(|&i| !trace.is_event[i]).collect();
        let t = |k: usize| trace.t[rows[k]];
        let tq = |k: usize| trace.string_torque[rows[k]];
        let stuck: Vec<bool> = rows.iter().map(|&i| trace.w_b[i].abs() < STUCK_SPEED).collect();
        let n = rows.len();
        let first = (0..n).find(|&k| !stuck[k]);
        let mut starts = Vec::new();
        for k in 1..n {
            if stuck[k - 1] && !stuck[k] {
                let end = (k..n).find(|&j| stuck[j]);
                if end.is_none_or(|j| t(j) - t(k) > LONG_SLIP) {
                    starts.push(k);
                }
            }
        }
        let inw = |k: usize| t(k) >= window.0 && t(k) <= window.1;
        let win: Vec<usize> = starts.iter().copied().filter(|&k| inw(k)).collect();
        let in_window: Vec<usize> = (0..n).filter(|&k| inw(k)).collect();
        let range = |a: usize, b: usize| {
            (a..b).fold((f64::NEG_INFINITY, f64::INFINITY), |(hi, lo), k| (hi.max(tq(k)), lo.min(tq(k))))
        };
        let (torque_max, torque_min, period) = if win.len() >= 2 {
            let m = (win.len() - 1) as f64;
            let (hi, lo) =
                win.windows(2).map(|w| range(w[0], w[1])).fold((0.0, 0.0), |(a, b), (hi, lo)| (a + hi, b + lo));
            (hi / m, lo / m, Some((t(win[win.len() - 1]) - t(win[0])) / m))
        } else {
            let (hi, lo) =
                in_window.iter().fold((f64::NEG_INFINITY, f64::INFINITY), |(h, l), &k| (h.max(tq(k)), l.min(tq(k))));
            (hi, lo, None)
        };
        let swing = if win.len() >= 2 {
            win.windows(2).map(|w| range(w[0], w[1])).map(|(h, l)| h - l).sum::<f64>() / (win.len() - 1) as f64
        } else {
            torque_max - torque_min
        };
        let slips: Vec<f64> =
            win.iter().filter_map(|&k| (k..n).find(|&j| stuck[j]).map(|j| range(k, j))).map(|(h, l)| h - l).collect();
        let slip_swing = slips.iter().sum::<f64>() / slips.len() as f64;
        let peak = if starts.len() >= 2 { range(starts[0], starts[1]).0 } else { torque_max };
        let stuck_share = in_window.iter().filter(|&&k| stuck[k]).count() as f64 / in_window.len().max(1) as f64;
        CycleStats {
            first_release: first.map(t),
            release_torque: first.map(tq),
            first_cycle: starts.first().map(|&k| t(k)),
            first_cycle_torque: starts.first().map(|&k| tq(k)),
            cycles: win.len().saturating_sub(1),
            period,
            swing,
            slip_swing,
            torque_max,
            torque_min,
            peak,
            stuck_share,
        }
    }
}

/// One row of the reference CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceRow {
    /// Scenario name.
    pub scenario: String,
    /// Band, rad/s.
    pub velocity_threshold: f64,
    /// Cells of the reference scheme.
    pub cells: usize,
    /// First release time, s; release torque, N·m; cycles; period, s; swing, N·m; peak, N·m.
    pub stats: CycleStats,
    /// Thread CPU of the reference run, s.
    pub cpu_seconds: f64,
}

/// Reads the reference CSV (header names as written by `tools/well/reference_results.py`).
pub fn read_reference(path: &Path) -> Result<Vec<ReferenceRow>, Error> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| InputError::file(&file, format!("cannot read: {e}")))?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col =
        |name: &str| head.iter().position(|h| *h == name).ok_or_else(|| InputError::key(&file, name, "missing column"));
    let c = [
        "scenario",
        "velocity_threshold",
        "cells",
        "first_release_s",
        "release_torque_nm",
        "first_cycle_s",
        "first_cycle_torque_nm",
        "cycles",
        "period_s",
        "swing_nm",
        "peak_nm",
        "cpu_seconds",
    ]
    .map(col);
    let mut idx = [0usize; 12];
    for (i, r) in c.into_iter().enumerate() {
        idx[i] = r?;
    }
    let mut rows = Vec::new();
    for (ln, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let f: Vec<&str> = line.split(',').collect();
        let num = |i: usize| -> Result<f64, Error> {
            f.get(idx[i])
                .and_then(|s| s.trim().parse::<f64>().ok())
                .ok_or_else(|| InputError::key(&file, head[idx[i]], format!("line {}: not a number", ln + 2)).into())
        };
        let opt = |v: f64| v.is_finite().then_some(v);
        rows.push(ReferenceRow {
            scenario: f.get(idx[0]).unwrap_or(&"").to_string(),
            velocity_threshold: num(1)?,
            cells: num(2)? as usize,
            stats: CycleStats {
                first_release: opt(num(3)?),
                release_torque: opt(num(4)?),
                first_cycle: opt(num(5)?),
                first_cycle_torque: opt(num(6)?),
                cycles: num(7)? as usize,
                period: opt(num(8)?),
                swing: num(9)?,
                peak: num(10)?,
                ..CycleStats::default()
            },
            cpu_seconds: num(11)?,
        });
    }
    Ok(rows)
}

/// A job's scenario: the file `name` of the config with overrides.
fn spec(cfg: &WellReportConfig, name: &str, sets: &[String]) -> Result<ScenarioSpec, Error> {
    Ok(ScenarioSource::read(&cfg.scenarios.join(format!("{name}.toml")))?.with_overrides(sets)?)
}

/// Runs the specs in parallel (engine::run_many), each with its own controller.
fn run_all(specs: Vec<ScenarioSpec>, record_nodes: bool) -> Result<Vec<Finished>, Error> {
    let jobs: Vec<Job> = specs.into_iter().map(|s| Job::own(Arc::new(s))).collect();
    let opts = EngineOptions { threads: None, sim: LoopOptions { time_updates: false, record_nodes } };
    engine::run_many(&jobs, &opts, &Silent, |_, st| st.into_result())?.into_iter().collect()
}

/// The proportional gain of the scenario's own controller (`kp` of a pid), N·m·s/rad; NaN otherwise.
fn base_kp(spec: &ScenarioSpec) -> f64 {
    match &spec.controller {
        crate::control::ControllerSpec::Pid(p) => p.kp.unwrap_or(f64::NAN),
        _ => f64::NAN,
    }
}

fn rpm(w: f64) -> f64 {
    w * 60.0 / std::f64::consts::TAU
}

fn opt(v: Option<f64>, d: usize) -> String {
    v.map_or_else(|| "–".into(), |x| format!("{x:.d$}"))
}

/// `x` to `d` decimals, or "–" where it is not finite (no cycle in the window).
fn fin(x: f64, d: usize) -> String {
    if x.is_finite() {
        format!("{x:.d$}")
    } else {
        "–".into()
    }
}

fn nm(x: f64) -> String {
    if !x.is_finite() {
        return "–".into();
    }
    let s = format!("{:.0}", x.abs());
    let mut out = String::new();
    for (i, ch) in s.chars().enumerate() {
        if i > 0 && (s.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(ch);
    }
    if x < -0.5 {
        format!("−{out}")
    } else {
        out
    }
}

/// Top-drive torque with the analytic bounds, and top and bit speed (rpm), of one run.
fn torque_speed_svg(title: &str, tr: &Trace, a: &WellAnalytic) -> Result<String, Error> {
    let (t0, t1) = (tr.t[0], tr.t[tr.len() - 1]);
    let hline = |label: &str, v: f64, c: Rgb| Series::line(label, vec![(t0, v), (t1, v)]).color(c).dashed();
    let to_rpm = |v: &[f64]| tr.t.iter().zip(v).map(|(&t, &w)| (t, rpm(w))).collect::<Vec<_>>();
    let panels = [
        StackPanel {
            y_label: "top-drive torque (N·m)".into(),
            series: vec![
                Series::line("pipe torque at the top", crate::plot::xy(&tr.t, &tr.string_torque)).color(palette(0)),
                hline("(38) τ_m", a.tau_m, palette(3)),
                hline("f_rat·τ_m", a.f_rat * a.tau_m, palette(2)),
                hline("(30) τ_m(1 − 2(1 − f_rat))", a.min_torque(), palette(4)),
            ],
        },
        StackPanel {
            y_label: "speed (rpm)".into(),
            series: vec![
                Series::line("top drive", to_rpm(&tr.w_r)).color(palette(1)).dashed(),
                Series::line("bit", to_rpm(&tr.w_b)).color(palette(0)),
            ],
        },
    ];
    stacked_plot_svg(title, "time (s)", &panels, (1100, 720))
}

/// Depth x time map of the pipe speed (node speeds of the trace) in classes of the
/// set-point speed `w_ref`: stuck, backward, then bands of w/w_ref.
fn speed_map_svg(title: &str, tr: &Trace, depths: &[f64], w_ref: f64) -> Result<String, Error> {
    let rows: Vec<usize> = (0..tr.len()).filter(|&i| !tr.is_event[i]).collect();
    let cols = 240usize.min(rows.len());
    let step_t = (rows.len() / cols).max(1);
    let picked: Vec<usize> = rows.iter().copied().step_by(step_t).collect();
    let nodes = tr.nodes;
    let step_x = (nodes / 80).max(1);
    let ix: Vec<usize> = (0..nodes).step_by(step_x).collect();
    // y increasing upwards: the bit (deepest) first, drawn at the bottom.
    let y: Vec<f64> = ix.iter().rev().map(|&j| -depths[j]).collect();
    let x: Vec<f64> = picked.iter().map(|&i| tr.t[i]).collect();
    let bands = [0.5, 1.0, 1.5, 2.0, 3.0];
    let class = |w: f64| -> f64 {
        if w.abs() < STUCK_SPEED {
            0.0
        } else if w < 0.0 {
            1.0
        } else {
            (2 + bands.iter().filter(|&&b| w / w_ref >= b).count()) as f64
        }
    };
    let mut values = Vec::with_capacity(x.len() * y.len());
    for &j in ix.iter().rev() {
        for &i in &picked {
            values.push(class(tr.w_nodes[i * nodes + j]));
        }
    }
    let mut classes =
        vec![("stuck (w = 0)".to_string(), (200, 30, 30)), ("backward (w < 0)".to_string(), (120, 0, 160))];
    let names = ["0-0.5", "0.5-1", "1-1.5", "1.5-2", "2-3", "> 3"];
    for (k, nme) in names.iter().enumerate() {
        classes.push((format!("{nme} × set-point"), viridis(k as f64 / (names.len() - 1) as f64)));
    }
    let map = HeatMap {
        title: title.into(),
        subtitle: "pipe speed at each node over time; the stuck lower string in red".into(),
        x_label: "time (s)".into(),
        y_label: "− measured depth (m)".into(),
        grid: HeatGrid { x, y, values, value_label: "pipe speed".into(), range: None, classes },
        overlay: Vec::new(),
        notes: vec![format!("every {step_t}th sample, every {step_x}th node")],
        size: (1100, 620),
    };
    heat_map_svg(&map)
}

/// Generates the report; returns the Markdown (also written to `out/`[`AARSNES_SHOR_NAME`]).
pub fn aarsnes_shor_report(cfg: &WellReportConfig) -> Result<String, Error> {
    let rpms = [40u32, 60, 80];
    let name = |r: u32| format!("well-a-startup-{r}rpm");
    let base = spec(cfg, &name(60), &[])?;
    let sp = base.string_plant().ok_or_else(|| InputError::file(&base.file, "Well A must be a string scenario"))?;
    let well = sp.well.clone().ok_or_else(|| InputError::key(&base.file, "well", "Well A needs a [well] table"))?;
    let a = WellAnalytic::of(&sp);
    let window = base.sim.window;
    let thr = |v: f64| vec![format!("well.velocity_threshold={v}")];
    let band = well.velocity_threshold;

    // ---- the runs (parallel batches)
    // Main table: 40/60/80 rpm x (band, exact), the files' N; 60 rpm with node speeds.
    let mut main_specs = Vec::new();
    for &r in &rpms {
        for v in [band, 0.0] {
            main_specs.push(spec(cfg, &name(r), &thr(v))?);
        }
    }
    let plotted = run_all(vec![main_specs.remove(2), main_specs.remove(2)], true)?; // 60 rpm band, exact
    let others = run_all(main_specs, false)?;
    let main: Vec<&Finished> = vec![&others[0], &others[1], &plotted[0], &plotted[1], &others[2], &others[3]];
    let sweep_n = format!("string.elements={SWEEP_ELEMENTS}");
    // The assumptions of (39)/(40) tested: a speed-held top (J_r, kp, ki x 30), and slow
    // (stick-dominated) start-ups at 5/10/20/30 rpm (long runs); the open code's damping.
    let stiff = [
        format!("plant.J_r={}", 30.0 * base.plant.j_r),
        "controller.kp=1140000".to_string(),
        "controller.ki=3000000".to_string(),
    ];
    let slow_rpm = [5.0, 10.0, 20.0, 30.0];
    let mut extra = vec![spec(cfg, &name(60), &stiff)?];
    for r in slow_rpm {
        let dur = if r < 8.0 { 200.0 } else { 150.0 };
        extra.push(spec(
            cfg,
            &name(60),
            &[
                format!("operation.speed_ref={}", r * std::f64::consts::TAU / 60.0),
                format!("sim.duration={dur}"),
                format!("sim.window=[30, {dur}]"),
                sweep_n.clone(),
            ],
        )?);
    }
    extra.push(spec(cfg, &name(60), &[format!("string.damping={OPEN_CODE_DAMPING}")])?);
    // Fig. 9: break-off against mu at a slow start-up (0.5 rad/s, below the band).
    let mus = [0.15, 0.3, 0.45];
    for mu in mus {
        extra.push(spec(
            cfg,
            &name(60),
            &[
                format!("well.friction_static={mu}"),
                "operation.speed_ref=0.5".into(),
                "string.elements=250".into(),
                "sim.duration=100".into(),
                "sim.window=[50, 100]".into(),
            ],
        )?);
    }
    // Fig. 10: f_rat sweep at 60 rpm.
    let frats = [0.6, 0.7, 0.8, 0.9, 0.95, 1.0];
    for f in frats {
        extra.push(spec(cfg, &name(60), &[format!("well.friction_ratio={f}"), sweep_n.clone()])?);
    }
    let extra = run_all(extra, false)?;
    let (stiff_run, rest) = extra.split_first().expect("runs");
    let (slow_runs, rest) = rest.split_at(slow_rpm.len());
    let (damped, rest) = rest.split_first().expect("runs");
    let (mu_runs, frat_runs) = rest.split_at(mus.len());

    let mut md = String::new();
    out!(
        md,
        "# Aarsnes & Shor (2018) on Well A: the analytic results against the simulation\n\n\
         Generated by `stickslip report` (src/report/aarsnes_shor.rs) from `scenarios/well-a-startup-{{40,60,80}}rpm.toml`: \
         the paper's synthetic well (Fig. 4; sections and survey of the open code's `parameters_Synthetic_Case.m`), \
         {} elements, μ = {}, f_rat = {}, pipe in air, bit off bottom (no bit torque), the open code's PI top drive \
         (Kp 38e3 N·m·s/rad, Ki 100e3 N·m/rad, set-point through a 1 s filter), from rest, 60 s, metrics window \
         [{}, {}] s. Two friction variants side by side: the paper's **band** (its open code: a cell slower than \
         ω_threshold = {band} rad/s takes whatever torque keeps it stuck, up to F_c) and **exact** friction \
         (threshold 0: a node is stuck only at exactly zero speed; any motion drops it to f_rat·F_c). Every number \
         is computed when the report is generated.\n",
        sp.elements,
        well.friction_static,
        well.friction_ratio,
        window.0,
        window.1
    );
    out!(md, "## Analytic quantities (section 4 of the paper)\n");
    out!(
        md,
        "- (38) break-off torque τ_m = ∫F_c dx = **{} N·m** (F_c = μ·g·ρ·A·r_o·sin(inc); the open code omits g, so \
         its μ is not ours).",
        nm(a.tau_m)
    );
    out!(
        md,
        "- (29) static twist at the top at break-off ∫τ/(GJ_p) dx = {:.2} rad; (33) Δφ(0) = 2(1 − f_rat)·that = \
         {:.2} rad; (34) t_bu = Δφ(0)/ω_TD = {:.2} / {:.2} / {:.2} s at 40 / 60 / 80 rpm.",
        a.static_twist,
        a.build_up_twist(),
        a.build_up_time(40.0 * std::f64::consts::TAU / 60.0),
        a.build_up_time(std::f64::consts::TAU),
        a.build_up_time(80.0 * std::f64::consts::TAU / 60.0)
    );
    out!(
        md,
        "- (30) minimum top torque τ_m(1 − 2(1 − f_rat)) = {} N·m; (39) swing 2(1 − f_rat)·τ_m = {} N·m.",
        nm(a.min_torque()),
        nm(a.swing())
    );
    out!(
        md,
        "- t_fp, the fundamental of the string with the top held (J_r → ∞; the PI top drive is stiff: Kp = 38e3 \
         against the pipe impedance Z = {:.0} N·m·s/rad): **{:.4} Hz, {:.2} s** (transfer-matrix root of the \
         continuous sectioned string; the lumped chain of {} elements: {:.4} Hz). With the top drive a free \
         {:.0} kg·m² inertia: {:.4} Hz. The paper's Fig. 8 reads 0.22 Hz (4.5 s): that is the quarter-wave \
         frequency c/(4L) = {:.4} Hz ({:.2} s) of a uniform drill pipe over the whole {:.0} m, i.e. without the \
         BHA. Our string carries the 230 m BHA as its own sections (collars up to 0.222 m OD: 3-6x the pipe's \
         polar moment, so more inertia per metre at the free end), which lowers the fundamental by {:.0}%; the \
         open code averages the BHA into one section.\n",
        sp.impedance(),
        a.f_fixed_hz,
        a.t_fp(),
        sp.elements,
        a.f_fixed_lumped_hz,
        sp.j_r,
        a.f_free_hz,
        a.f_uniform_hz,
        1.0 / a.f_uniform_hz,
        sp.length(),
        100.0 * (1.0 - a.f_fixed_hz / a.f_uniform_hz)
    );

    // ---- main table
    out!(md, "## The reproduction table: band and exact friction at 40, 60 and 80 rpm\n");
    out!(
        md,
        "Release torque: top-drive (pipe) torque at the first sample with the bit moving (a wave can nudge the bit \
         early); first break-off: the first cycle start, i.e. the first release after which the bit slips longer \
         than {LONG_SLIP} s. Period: mean spacing of \
         the cycle starts in the window (the bit leaves a stuck sample and slips for more than {LONG_SLIP} s). Swing: \
         mean over those cycles of max − min top torque (over the window when the bit does not stick); slip-phase \
         swing: the same from each cycle start to the bit's next stop only.\n\n\
         | rpm | friction | first release (s) | release torque (N·m) | / (38) τ_m | / f_rat·τ_m | first break-off (s) | torque then / τ_m | bit stuck (share of window) | period (s) | (40) t_bu + t_fp (s) | period / (40) | swing (N·m) | swing / (39) | slip-phase swing / (39) | peak / τ_m |\n\
         |---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    let mut main_stats = Vec::new();
    for (k, f) in main.iter().enumerate() {
        let r = rpms[k / 2];
        let w = f64::from(r) * std::f64::consts::TAU / 60.0;
        let s = CycleStats::of(&f.output.trace, window);
        let p40 = a.period(w);
        out!(
            md,
            "| {r} | {} | {} | {} | {} | {} | {} | {} | {:.3} | {} | {:.2} | {} | {} | {:.3} | {} | {:.3} |",
            if k % 2 == 0 { format!("band {band} rad/s") } else { "exact".into() },
            opt(s.first_release, 2),
            s.release_torque.map_or("–".into(), nm),
            opt(s.release_torque.map(|x| x / a.tau_m), 3),
            opt(s.release_torque.map(|x| x / (a.f_rat * a.tau_m)), 3),
            opt(s.first_cycle, 2),
            opt(s.first_cycle_torque.map(|x| x / a.tau_m), 3),
            s.stuck_share,
            opt(s.period, 2),
            p40,
            opt(s.period.map(|p| p / p40), 3),
            nm(s.swing),
            s.swing / a.swing(),
            if s.slip_swing.is_finite() { format!("{:.3}", s.slip_swing / a.swing()) } else { "–".into() },
            s.peak / a.tau_m
        );
        main_stats.push(s);
    }
    out!(
        md,
        "\n**(38)** holds for the band in a slow start-up (the top slower than the band, so every node keeps its \
         full static level until the bit moves): tests/well.rs `band_release_torque_is_38` measures it within 2% \
         (and Fig. 9 below, at 0.5 rad/s). In these fast start-ups the upper string already turns faster than the \
         band and carries only f_rat·F_c, so the first release comes below τ_m. **Exact friction** drops every node \
         that moves to f_rat·F_c at once, so while the slip front runs down the twisted upper string carries only \
         its dynamic friction and the release torque is near f_rat·τ_m = {} N·m (tests/well.rs \
         `exact_release_torque_is_f_rat_times_38`: 0.95-1.07 of it in a slow start-up). With exact friction the bit \
         does not stick at these speeds in the window at all: a node needs exactly zero speed to hold its static \
         level, and the velocity wave keeps the BHA turning.\n",
        nm(a.f_rat * a.tau_m)
    );

    // ---- figures of the 60 rpm runs
    let depths = sp.node_depths();
    for (f, tag, label) in [(&plotted[0], "band", "band 1.0 rad/s"), (&plotted[1], "exact", "exact friction")] {
        let tr = &f.output.trace;
        let svg = torque_speed_svg(&format!("Well A, 60 rpm, {label}: top-drive torque and speeds"), tr, &a)?;
        write_atomic(&cfg.out.join(format!("aarsnes-shor-60rpm-{tag}.svg")), svg.as_bytes())?;
        if tr.nodes == depths.len() {
            let map = speed_map_svg(
                &format!("Well A, 60 rpm, {label}: pipe speed over depth and time"),
                tr,
                &depths,
                std::f64::consts::TAU,
            )?;
            write_atomic(&cfg.out.join(format!("aarsnes-shor-60rpm-{tag}-depth.svg")), map.as_bytes())?;
        }
    }
    out!(
        md,
        "Figures (60 rpm): top-drive torque with the analytic levels τ_m (38), f_rat·τ_m and the minimum (30), and \
         the top and bit speed: [band](aarsnes-shor-60rpm-band.svg), [exact](aarsnes-shor-60rpm-exact.svg); the pipe \
         speed over depth and time (the stuck lower string in red): [band](aarsnes-shor-60rpm-band-depth.svg), \
         [exact](aarsnes-shor-60rpm-exact-depth.svg).\n"
    );

    // ---- why (39) and (40) differ
    out!(md, "## Why (39) and (40) are off at 40-80 rpm, and where they hold\n");
    out!(
        md,
        "Both formulas assume the **stick-dominated** cycle of the paper's section 4: the whole frictional string \
         comes to rest after each slip phase with the undershoot profile (2f_rat − 1)·τ(x), and the top then \
         rebuilds the full twist Δφ(0) at ω_TD (t_bu) before the next break-off; the slip phase lasts one period \
         of the held string (t_fp); and (39) needs every element to keep slipping forward until the minimum. At \
         40-80 rpm Well A is **inertia dominated** by the paper's own criterion: t_bu = {:.2}-{:.2} s < t_fp = \
         {:.2} s. The depth map shows it: after a slip only the lower string (the build section and below) \
         re-sticks, in patches, while the velocity wave still runs; the next break-off comes before the \
         twist is rebuilt (period well below (40)), and the residual wave adds to the next swing (swing above (39); \
         nodes even turn backwards, where their friction reverses and pushes the torque further down).\n",
        a.build_up_time(80.0 * std::f64::consts::TAU / 60.0),
        a.build_up_time(40.0 * std::f64::consts::TAU / 60.0),
        a.t_fp()
    );
    out!(
        md,
        "Tests of these assumptions (band friction; slow runs at N = {SWEEP_ELEMENTS}, window from 30 s to the end):\n\n\
         | case | t_bu (s) | t_bu / t_fp | period (s) | (40) (s) | period / (40) | swing / (39), whole cycle | swing / (39), slip phase | mean max / τ_m | mean min / (30) min | lowest bit speed in the window (rad/s) |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    let row = |md: &mut String, label: String, w: f64, f: &Finished, win: (f64, f64)| {
        let s = CycleStats::of(&f.output.trace, win);
        let p40 = a.period(w);
        out!(
            md,
            "| {label} | {:.2} | {:.2} | {} | {:.2} | {} | {:.3} | {} | {:.3} | {:.3} | {:.2} |",
            a.build_up_time(w),
            a.build_up_time(w) / a.t_fp(),
            opt(s.period, 2),
            p40,
            opt(s.period.map(|p| p / p40), 3),
            s.swing / a.swing(),
            fin(s.slip_swing / a.swing(), 3),
            s.torque_max / a.tau_m,
            s.torque_min / a.min_torque(),
            f.summary.metrics.bit_speed_min
        );
        s
    };
    for (r, f) in slow_rpm.iter().zip(slow_runs) {
        let w = r * std::f64::consts::TAU / 60.0;
        let d = f.output.trace.t[f.output.trace.len() - 1];
        row(&mut md, format!("{r} rpm"), w, f, (30.0, d));
    }
    let w60 = std::f64::consts::TAU;
    row(&mut md, "60 rpm (the file)".into(), w60, &plotted[0], window);
    let lowest_node = plotted[0].output.trace.w_nodes.iter().copied().fold(f64::INFINITY, f64::min);
    let s_stiff = row(&mut md, "60 rpm, speed-held top (J_r, Kp, Ki x 30)".into(), w60, stiff_run, window);
    let s_damped =
        row(&mut md, format!("60 rpm, open-code damping {OPEN_CODE_DAMPING} N·m·s/rad per m"), w60, damped, window);
    let slow_stats: Vec<CycleStats> = slow_runs
        .iter()
        .map(|f| CycleStats::of(&f.output.trace, (30.0, f.output.trace.t[f.output.trace.len() - 1])))
        .collect();
    let p_slow: Vec<Option<f64>> = slow_runs
        .iter()
        .zip(slow_rpm)
        .map(|(f, r)| {
            let d = f.output.trace.t[f.output.trace.len() - 1];
            CycleStats::of(&f.output.trace, (30.0, d)).period.map(|p| p / a.period(r * std::f64::consts::TAU / 60.0))
        })
        .collect();
    out!(
        md,
        "\nIn the stick-dominated regime (5 and 10 rpm: t_bu = {:.1}x and {:.1}x t_fp) the period is (40) to \
         {} and {} of it, as the paper says (\"a little below (40)\"), and the peak torque is τ_m: the formulas' \
         picture holds. It fails progressively as t_bu falls towards and below t_fp. The top drive is not the \
         cause: a 30x stiffer top (speed held) gives period {} s and swing {} N·m against {} s and {} N·m with the \
         file's PI (whose Kp is already {:.0} Z). The swing over the whole cycle stays above (39) even when slow ({:.2}x and \
         {:.2}x at 5 and 10 rpm), but the swing of the slip phase alone (from break-off to the bit's stop: the \
         motion (30) describes) is (39) to {:.3} at 5 rpm: the excess is the arrest transient after the bit \
         sticks. The band stops each slowed element within a step with up to its full F_c, so the lower string is \
         arrested abruptly while it still carries kinetic energy; the arrest sends a wave up (nodes rebound \
         backwards: the lowest node speed of the 60 rpm band run is {:.2} rad/s) that dips the top torque below \
         (30) after the bit has stopped, where the paper's analysis has already ended. At higher speed the slip \
         phase itself swings more ({:.2}x at 60 rpm): the next break-off comes before those waves have died out \
         (inertia dominated). Viscous damping at the open code's level (last row): {}.\n",
        a.build_up_time(5.0 * std::f64::consts::TAU / 60.0) / a.t_fp(),
        a.build_up_time(10.0 * std::f64::consts::TAU / 60.0) / a.t_fp(),
        opt(p_slow[0], 3),
        opt(p_slow[1], 3),
        opt(s_stiff.period, 2),
        nm(s_stiff.swing),
        opt(main_stats[2].period, 2),
        nm(main_stats[2].swing),
        base_kp(&base) / sp.impedance(),
        slow_stats[0].swing / a.swing(),
        slow_stats[1].swing / a.swing(),
        slow_stats[0].slip_swing / a.swing(),
        lowest_node,
        main_stats[2].slip_swing / a.swing(),
        match s_damped.period {
            Some(p) => format!("the period becomes {p:.2} s and the whole-cycle swing {:.2}x (39)", s_damped.swing / a.swing()),
            None => format!(
                "no stick-slip cycle is left in the window (no period; the torque swing is {:.2}x (39) and the bit's \
                 lowest speed in the scoring window {:.2} rad/s): at 60 rpm the damping alone suppresses it",
                s_damped.swing / a.swing(),
                damped.summary.metrics.bit_speed_min
            ),
        }
    );

    // ---- Fig. 9
    out!(
        md,
        "## Fig. 9: break-off torque proportional to μ\n\n\
         Slow start-up (set-point 0.5 rad/s, below the band), band friction, N = 250, 100 s: the top torque at the \
         bit's first release against (38).\n\n| μ | (38) τ_m (N·m) | release torque (N·m) | ratio | release torque / μ (N·m) |\n|---:|---:|---:|---:|---:|"
    );
    for (mu, f) in mus.iter().zip(mu_runs) {
        let s = CycleStats::of(&f.output.trace, (50.0, 100.0));
        let t38 = a.tau_m * mu / well.friction_static;
        out!(
            md,
            "| {mu} | {} | {} | {} | {} |",
            nm(t38),
            s.release_torque.map_or("–".into(), nm),
            opt(s.release_torque.map(|x| x / t38), 4),
            s.release_torque.map_or("–".into(), |x| nm(x / mu))
        );
    }

    // ---- Fig. 10
    out!(
        md,
        "\n## Fig. 10: amplitude against f_rat, and where the oscillation dies out\n\n\
         60 rpm, band friction, N = {SWEEP_ELEMENTS}, window [{}, {}] s: the top-torque swing against (39) and the \
         bit's stuck share.\n\n| f_rat | (39) 2(1 − f_rat)τ_m (N·m) | swing (N·m) | ratio | bit stuck (share) | ssi |\n|---:|---:|---:|---:|---:|---:|",
        window.0,
        window.1
    );
    for (fr, f) in frats.iter().zip(frat_runs) {
        let s = CycleStats::of(&f.output.trace, window);
        let amp = 2.0 * (1.0 - fr) * a.tau_m;
        out!(
            md,
            "| {fr} | {} | {} | {} | {:.3} | {:.3} |",
            nm(amp),
            nm(s.swing),
            if amp > 0.0 { format!("{:.3}", s.swing / amp) } else { "–".into() },
            s.stuck_share,
            f.summary.metrics.ssi
        );
    }
    let source = ScenarioSource::read(&cfg.scenarios.join(format!("{}.toml", name(60))))?;
    let sticks = |fr: f64| -> Result<bool, Error> {
        let s = source.with_overrides(&[format!("well.friction_ratio={fr}"), sweep_n.clone()])?;
        Ok(run_all(vec![s], false)?[0].summary.metrics.bit_sticks)
    };
    let (mut lo, mut hi) = (0.9, 1.0);
    let bracket = if sticks(lo)? && !sticks(hi)? {
        while hi - lo > 0.004 {
            let m = 0.5 * (lo + hi);
            if sticks(m)? {
                lo = m;
            } else {
                hi = m;
            }
        }
        Some((lo, hi))
    } else {
        None
    };
    match bracket {
        Some((lo, hi)) => out!(
            md,
            "\n**Bifurcation (bisection on f_rat, \"the bit sticks in the window\"):** between f_rat = {lo:.4} and \
             {hi:.4}; the paper puts it between 0.7 and 1 (Fig. 10). Above it the bit no longer sticks; without \
             damping the torsional oscillation itself decays only slowly (ssi in the table).\n"
        ),
        None => out!(md, "\n**Bifurcation:** the bit's sticking does not change between f_rat 0.9 and 1.0 here.\n"),
    }

    // ---- Fig. 11
    out!(md, "## Fig. 11: period falls with rpm\n\n| rpm | period (s) | (40) (s) | ratio |\n|---:|---:|---:|---:|");
    let mut fig11 = Vec::new();
    for (r, f) in slow_rpm.iter().zip(slow_runs) {
        let d = f.output.trace.t[f.output.trace.len() - 1];
        fig11.push((*r, CycleStats::of(&f.output.trace, (30.0, d)).period));
    }
    for (k, &r) in rpms.iter().enumerate() {
        fig11.push((f64::from(r), main_stats[2 * k].period));
    }
    for (r, p) in &fig11 {
        let p40 = a.period(r * std::f64::consts::TAU / 60.0);
        out!(md, "| {r} | {} | {p40:.2} | {} |", opt(*p, 2), opt(p.map(|p| p / p40), 3));
    }
    let sim: Vec<(f64, f64)> = fig11.iter().filter_map(|(r, p)| p.map(|p| (*r, p))).collect();
    let formula: Vec<(f64, f64)> =
        (5..=80).step_by(5).map(|r| (f64::from(r), a.period(f64::from(r) * std::f64::consts::TAU / 60.0))).collect();
    let svg = line_plot_svg(
        "Well A: stick-slip period against top-drive speed (band friction)",
        "top-drive set-point (rpm)",
        "period (s)",
        &[
            Series::line("(40) t_bu + t_fp", formula).color(palette(3)).dashed(),
            Series::line("simulated", sim).color(palette(0)).width(2),
            Series::line("t_fp", vec![(5.0, a.t_fp()), (80.0, a.t_fp())]).color(palette(7)).dashed(),
        ],
        (900, 520),
    )?;
    write_atomic(&cfg.out.join("aarsnes-shor-fig11.svg"), svg.as_bytes())?;
    out!(
        md,
        "\n([svg](aarsnes-shor-fig11.svg)) The period falls with rpm as in the paper; (40) is met in the \
         stick-dominated range (t_bu > t_fp by a margin) and overestimates it above.\n"
    );

    // ---- reference
    out!(
        md,
        "## Our simulation and the reference scheme side by side\n\n\
         The reference is tools/reference/aarsnes_shor.py, the paper's own scheme (first-order upwind on the \
         Riemann invariants with the Coulomb inclusion, numpy), written from the paper. Its results are read from \
         `{}` (written by `tools/well/reference_results.py`; regenerate with `target/py-venv/bin/python \
         tools/well/reference_results.py`, about 6 s CPU per case), computed with the same cycle rules. Band \
         friction only: the paper's scheme has no exact variant (with a zero band a resting cell gets no friction).\n",
        cfg.reference.display()
    );
    match read_reference(&cfg.reference) {
        Ok(refs) => {
            let mut worst_period: f64 = 0.0;
            out!(
                md,
                "| rpm | scheme | first release (s) | release torque (N·m) | first break-off (s) | torque then (N·m) | cycles in window | period (s) | swing (N·m) | first-cycle peak (N·m) |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"
            );
            for (k, &r) in rpms.iter().enumerate() {
                let ours = &main_stats[2 * k];
                let line = |md: &mut String, who: &str, s: &CycleStats| {
                    out!(
                        md,
                        "| {r} | {who} | {} | {} | {} | {} | {} | {} | {} | {} |",
                        opt(s.first_release, 2),
                        s.release_torque.map_or("–".into(), nm),
                        opt(s.first_cycle, 2),
                        s.first_cycle_torque.map_or("–".into(), nm),
                        s.cycles,
                        opt(s.period, 2),
                        nm(s.swing),
                        nm(s.peak)
                    );
                };
                line(&mut md, &format!("stickslip ({} elements)", sp.elements), ours);
                match refs.iter().find(|x| x.scenario == name(r) && (x.velocity_threshold - band).abs() < 1e-12) {
                    Some(x) => {
                        line(&mut md, &format!("reference ({} cells)", x.cells), &x.stats);
                        if let (Some(p), Some(q)) = (ours.period, x.stats.period) {
                            worst_period = worst_period.max((p / q - 1.0).abs());
                        }
                    }
                    None => out!(md, "| {r} | reference | no row in the CSV | | | | | | | |"),
                }
            }
            out!(
                md,
                "\nThe mean periods agree within {:.1}% at all three speeds. The first release and the swing are \
                 threshold phenomena of an irregular cycle (whether a wave nudges the bit early, whether it re-sticks \
                 within a second) and differ more between the two schemes.",
                100.0 * worst_period
            );
        }
        Err(e) => out!(md, "**The reference CSV could not be read** ({e}); regenerate it as above.\n"),
    }

    // ---- field
    out!(
        md,
        "\n## Which friction variant a field well resembles\n\n\
         The band. The paper's field fits (Well B, Figs. 15-16) need ω_threshold = 0.9 rad/s and its open code uses \
         1.5 rad/s for the field wells: static friction that holds while the pipe creeps below about 1 rad/s. In \
         the field data the surface torque at the first break-off of a start-up is the full static level and the \
         bit sticks for seconds in every cycle; exact friction gives neither here (release near f_rat·τ_m, and at \
         40-80 rpm no bit sticking in the window).\n"
    );
    write_atomic(&cfg.out.join(AARSNES_SHOR_NAME), md.as_bytes())?;
    Ok(md)
}

/// The open code's viscous damping as it acts per metre, N·m·s/rad per m. Its source
/// (`torsionalWaveStep.m`) subtracts dt·S from the Riemann invariants with
/// S = dt·kt·(α + β) = 2·dt·kt·ω, i.e. dω/dt = −2·kt·dt·ω: a damping per metre
/// c = 2·kt·dt·ρ·J_p that depends on its step. With `parameters_Synthetic_Case.m` (kt = 100,
/// 1,000 cells over 3,100 m: dx = 3.1 m, dt = 0.99·dx/c_t = 1.10e-3 s, ρ·J_p = 0.179 kg·m)
/// c = 2·100·1.10e-3·0.179 = 0.0394.
pub const OPEN_CODE_DAMPING: f64 = 0.0394;
