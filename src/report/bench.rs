//! The benchmark: every scenario x every controller, run in parallel, reported as
//! `benchmark.json`, `benchmark.csv`, `benchmark.md` and SVG plots.
//!
//! # Determinism
//! Rows are collected in matrix order (scenarios sorted by file path, then
//! controllers sorted by file path), whatever the number of worker threads: each run
//! is single-threaded and independent, and rayon's indexed `collect` keeps the order.
//! Everything in the outputs is therefore identical across runs and `--jobs` counts
//! except the timing fields ([`TIMING_KEYS`] in JSON/CSV; the update-time columns and
//! the wall-time lines of the Markdown, which says so in its header).
//!
//! # Row status
//! - `ok`: the run finished; every metric is filled.
//! - `n/a`: the scenario does not provide what the controller needs (e.g. a downhole
//!   bit-speed sensor or a speed reference); `reason` says what is missing. Not an error.
//! - `failed`: the simulation stopped with an error (e.g. chattering); `reason` holds it.
//!
//! For `n/a` and `failed` rows every metric is `null` (CSV: empty) and `suppressed`
//! is `false`.
//!
//! ```no_run
//! use stickslip::report::bench::{bench, BenchConfig};
//! let cfg = BenchConfig { jobs: Some(2), ..BenchConfig::default() };
//! let report = bench(&cfg).unwrap();
//! println!("{} rows, written to {}", report.rows.len(), cfg.out.display());
//! ```

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::plot::{self, BarChart, BarSeries, Series};
use super::{write_atomic, RunSummary};
use crate::control::ControllerFactory;
use crate::engine::columns::Layout;
use crate::engine::{self, Cell, ControllerSource, EngineOptions, Job, Observer, RowView, RunStatus, StatusView};
use crate::error::{Error, InputError};
use crate::metrics::SUPPRESSION_SSI;
use crate::sim::Trace;
use crate::spec::{load_controller, ScenarioSpec};

/// Default scenario directory.
pub const DEFAULT_SCENARIOS: &str = "scenarios";
/// Default controller directory.
pub const DEFAULT_CONTROLLERS: &str = "controllers";
/// Default output directory.
pub const DEFAULT_OUT: &str = "reports";
/// Name of the baseline row of every scenario: the scenario's own `[controller]`
/// (open loop at the set-point torque in the shipped scenarios). Listed first.
pub const BASELINE: &str = "baseline";
/// Points per plotted trace, at most (min/max decimation keeps the peaks).
pub const PLOT_POINTS: usize = 3000;

/// What to benchmark and where to write it.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchConfig {
    /// Scenario files or directories (a directory stands for its `*.toml` files,
    /// sorted). Empty: [`DEFAULT_SCENARIOS`].
    pub scenarios: Vec<PathBuf>,
    /// Controller files or directories. Empty: [`DEFAULT_CONTROLLERS`].
    pub controllers: Vec<PathBuf>,
    /// Output directory (created if missing).
    pub out: PathBuf,
    /// Worker threads; `None`: one per core.
    pub jobs: Option<usize>,
    /// Show a progress bar on stderr (only when stderr is a terminal).
    pub progress: bool,
}

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig {
            scenarios: vec![PathBuf::from(DEFAULT_SCENARIOS)],
            controllers: vec![PathBuf::from(DEFAULT_CONTROLLERS)],
            out: PathBuf::from(DEFAULT_OUT),
            jobs: None,
            progress: true,
        }
    }
}

/// Outcome of one scenario x controller pair.
#[derive(Debug, Clone)]
pub enum Outcome {
    /// The run finished.
    Ok(Box<RunSummary>),
    /// The scenario lacks what the controller needs (the reason).
    NotApplicable(String),
    /// The run failed (the error text).
    Failed(String),
}

impl Outcome {
    /// `"ok"`, `"n/a"` or `"failed"`.
    pub fn status(&self) -> &'static str {
        match self {
            Outcome::Ok(_) => "ok",
            Outcome::NotApplicable(_) => "n/a",
            Outcome::Failed(_) => "failed",
        }
    }
}

/// Decimated speed traces of one run, for plots.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SpeedTrace {
    /// Time, s.
    pub t: Vec<f64>,
    /// Bit speed, rad/s.
    pub w_b: Vec<f64>,
    /// Surface (rotary-table) speed, rad/s.
    pub w_r: Vec<f64>,
}

/// One row of the benchmark.
#[derive(Debug, Clone)]
pub struct BenchRow {
    /// Scenario name (its `name` key).
    pub scenario: String,
    /// Controller file stem.
    pub controller: String,
    /// What happened.
    pub outcome: Outcome,
    /// Decimated traces (ok rows only).
    pub trace: Option<SpeedTrace>,
}

impl BenchRow {
    /// The summary of an ok row.
    pub fn summary(&self) -> Option<&RunSummary> {
        match &self.outcome {
            Outcome::Ok(s) => Some(s),
            _ => None,
        }
    }

    /// True when the run finished and suppressed stick-slip.
    pub fn suppressed(&self) -> bool {
        self.summary().is_some_and(|s| s.metrics.suppressed)
    }
}

/// The benchmark results, in matrix order.
#[derive(Debug, Clone)]
pub struct BenchReport {
    /// Scenario names, in order.
    pub scenarios: Vec<String>,
    /// Controller stems, in order.
    pub controllers: Vec<String>,
    /// One row per scenario x controller, scenario-major.
    pub rows: Vec<BenchRow>,
    /// Wall time of the whole matrix (loading and writing excluded), s.
    pub wall_seconds: f64,
    /// Worker threads used.
    pub jobs: usize,
    /// Files written by [`bench()`] (empty from [`run_matrix`]).
    pub files: Vec<PathBuf>,
}

impl BenchReport {
    /// The rows of one scenario, in controller order.
    pub fn scenario_rows(&self, scenario: &str) -> Vec<&BenchRow> {
        self.rows.iter().filter(|r| r.scenario == scenario).collect()
    }

    /// The ok row with the largest simulation wall time: (scenario, controller, s).
    pub fn slowest(&self) -> Option<(&str, &str, f64)> {
        self.rows
            .iter()
            .filter_map(|r| r.summary().map(|s| (r.scenario.as_str(), r.controller.as_str(), s.wall_seconds)))
            .max_by(|a, b| a.2.total_cmp(&b.2))
    }
}

/// Expands files and directories into `*.toml` files. Directories contribute their
/// `*.toml` files sorted by name; explicit files are kept in the order given.
/// An empty `paths` means `default`. Missing paths and empty results are input errors.
pub fn expand_paths(paths: &[PathBuf], default: &str, what: &str) -> Result<Vec<PathBuf>, Error> {
    let defaults = [PathBuf::from(default)];
    let paths = if paths.is_empty() { &defaults[..] } else { paths };
    let mut out = Vec::new();
    for p in paths {
        let file = p.display().to_string();
        if p.is_dir() {
            let rd = std::fs::read_dir(p)
                .map_err(|e| InputError::file(file.clone(), format!("cannot list {what} directory: {e}")))?;
            let mut found: Vec<PathBuf> = rd
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.is_file() && f.extension().is_some_and(|x| x == "toml"))
                .collect();
            found.sort();
            if found.is_empty() {
                return Err(InputError::file(file, format!("no {what} files (*.toml) in this directory")).into());
            }
            out.extend(found);
        } else if p.is_file() {
            out.push(p.clone());
        } else {
            return Err(InputError::file(file, format!("no such {what} file or directory")).into());
        }
    }
    Ok(out)
}

/// [`bench_observed`] without progress reports.
pub fn bench(cfg: &BenchConfig) -> Result<BenchReport, Error> {
    bench_observed(cfg, &engine::Silent)
}

/// Loads every scenario and controller, runs the matrix and writes all outputs to
/// `cfg.out`: `benchmark.json`, `benchmark.csv`, `benchmark.md` and the plots in
/// `plots/` (see [`write_outputs`]). Bad input files are [`Error::Input`]; a failed
/// run is a `failed` row, not an error. Progress goes to `observer`.
pub fn bench_observed(cfg: &BenchConfig, observer: &dyn Observer) -> Result<BenchReport, Error> {
    let inputs = load_inputs(cfg)?;
    let mut report = run_matrix(&inputs, cfg.jobs, observer)?;
    report.files = write_outputs(&report, &cfg.out)?;
    Ok(report)
}

/// The scenarios and controllers of a benchmark (the columns of its matrix).
#[derive(Debug, Clone)]
pub struct BenchInputs {
    /// Validated scenarios, in order.
    pub scenarios: Vec<Arc<ScenarioSpec>>,
    /// (reported name, controller), in order; the first is the [`BASELINE`].
    pub controllers: Vec<(String, ControllerSource)>,
}

impl BenchInputs {
    /// Adds a controller defined outside the crate, reported under its factory's name.
    pub fn with_factory(mut self, f: Arc<dyn ControllerFactory>) -> Self {
        self.controllers.push((f.name().to_string(), ControllerSource::Factory(f)));
        self
    }
}

/// Loads the scenario and controller files of `cfg` (directories expanded). Duplicate
/// scenario names or controller stems are input errors (rows are keyed by them).
pub fn load_inputs(cfg: &BenchConfig) -> Result<BenchInputs, Error> {
    let sfiles = expand_paths(&cfg.scenarios, DEFAULT_SCENARIOS, "scenario")?;
    let cfiles = expand_paths(&cfg.controllers, DEFAULT_CONTROLLERS, "controller")?;
    let mut scenarios = Vec::with_capacity(sfiles.len());
    let mut seen: HashMap<String, String> = HashMap::new();
    for f in &sfiles {
        let s = ScenarioSpec::load(f, &[])?;
        if let Some(prev) = seen.insert(s.name.clone(), s.file.clone()) {
            return Err(InputError::key(
                s.file.clone(),
                "name",
                format!("scenario name `{}` is also used by {prev}: benchmark rows need distinct names", s.name),
            )
            .into());
        }
        scenarios.push(Arc::new(s));
    }
    let mut controllers = vec![(BASELINE.to_string(), ControllerSource::Scenario)];
    let mut seen: HashMap<String, String> = HashMap::new();
    seen.insert(BASELINE.to_string(), "the scenarios' own [controller]".to_string());
    for f in &cfiles {
        let (stem, spec) = load_controller(f)?;
        let file = f.display().to_string();
        if let Some(prev) = seen.insert(stem.clone(), file.clone()) {
            return Err(InputError::file(
                file,
                format!("controller stem `{stem}` is also used by {prev}: benchmark rows need distinct file stems"),
            )
            .into());
        }
        controllers.push((stem, ControllerSource::Spec(spec)));
    }
    Ok(BenchInputs { scenarios, controllers })
}

/// Runs every scenario x controller through the engine on `jobs` threads (`None`: one
/// per core) and returns the rows in matrix order. Writes nothing.
pub fn run_matrix(inputs: &BenchInputs, jobs: Option<usize>, observer: &dyn Observer) -> Result<BenchReport, Error> {
    let list: Vec<Job> = inputs
        .scenarios
        .iter()
        .flat_map(|s| inputs.controllers.iter().map(move |(name, c)| Job::new(s.clone(), c.clone()).labelled(name)))
        .collect();
    let opts = EngineOptions { threads: jobs, ..EngineOptions::default() };
    let threads = engine::pool(jobs)?.current_num_threads();
    let (rows, wall_seconds) = engine::timed(|| {
        engine::run_many(&list, &opts, observer, |i, status| {
            let job = &list[i];
            let (outcome, trace) = match status {
                RunStatus::Ok(fin) => {
                    (Outcome::Ok(Box::new(fin.summary)), Some(decimate(&fin.output.trace, PLOT_POINTS)))
                }
                RunStatus::NotApplicable(na) => (Outcome::NotApplicable(na.reason), None),
                RunStatus::Failed(e) => (Outcome::Failed(e.to_string()), None),
            };
            BenchRow { scenario: job.scenario.name.clone(), controller: job.label.clone(), outcome, trace }
        })
    });
    Ok(BenchReport {
        scenarios: inputs.scenarios.iter().map(|s| s.name.clone()).collect(),
        controllers: inputs.controllers.iter().map(|(n, _)| n.clone()).collect(),
        rows: rows?,
        wall_seconds,
        jobs: threads,
        files: Vec::new(),
    })
}

/// Min/max decimation of the speed columns to at most about `max_points` points:
/// rows are split into buckets of consecutive rows and each bucket contributes its
/// first row and the rows of its bit-speed extrema, in time order. Peaks and stuck
/// intervals (w_b = 0) survive, which plain every-n-th decimation would lose.
pub fn decimate(trace: &Trace, max_points: usize) -> SpeedTrace {
    let n = trace.len();
    let mut out = SpeedTrace::default();
    let push = |out: &mut SpeedTrace, i: usize| {
        out.t.push(trace.t[i]);
        out.w_b.push(trace.w_b[i]);
        out.w_r.push(trace.w_r[i]);
    };
    if n <= max_points.max(4) {
        (0..n).for_each(|i| push(&mut out, i));
        return out;
    }
    let buckets = (max_points / 3).max(1);
    let size = n.div_ceil(buckets);
    let mut start = 0;
    while start < n {
        let end = (start + size).min(n);
        let (mut lo, mut hi) = (start, start);
        for i in start..end {
            if trace.w_b[i] < trace.w_b[lo] {
                lo = i;
            }
            if trace.w_b[i] > trace.w_b[hi] {
                hi = i;
            }
        }
        let mut idx = [start, lo.min(hi), lo.max(hi)];
        idx.sort_unstable();
        let mut last = usize::MAX;
        for i in idx {
            if i != last {
                push(&mut out, i);
                last = i;
            }
        }
        start = end;
    }
    if out.t.last() != trace.t.last() {
        push(&mut out, n - 1);
    }
    out
}

// ---------------------------------------------------------------------------------
// Rows as key/value lists (shared by JSON and CSV).

impl BenchRow {
    /// The row as the column model sees it.
    pub fn view(&self) -> RowView<'_> {
        let status = match &self.outcome {
            Outcome::Ok(s) => StatusView::Ok(s),
            Outcome::NotApplicable(r) => StatusView::NotApplicable(r),
            Outcome::Failed(r) => StatusView::Failed(r),
        };
        RowView { scenario: &self.scenario, controller: &self.controller, status }
    }
}

/// The layout of the rows: every column of the model plus the controllers' diagnostics keys.
pub fn layout(report: &BenchReport) -> Layout {
    Layout::full(report.rows.iter().map(BenchRow::view))
}

/// `benchmark.json`: `{"rows": [...]}`, one object per scenario x controller, keys in
/// [`layout`] order, non-finite numbers and missing values as `null`.
pub fn to_json(report: &BenchReport) -> String {
    let lay = layout(report);
    let mut s = String::from("{\n  \"rows\": [");
    for (n, row) in report.rows.iter().enumerate() {
        s.push_str(if n == 0 { "\n    " } else { ",\n    " });
        s.push_str(&lay.json_object(&row.view(), 4));
    }
    s.push_str(if report.rows.is_empty() { "]\n}\n" } else { "\n  ]\n}\n" });
    s
}

/// `benchmark.csv`: the rows and columns of [`to_json`]; missing -> empty field.
pub fn to_csv(report: &BenchReport) -> Result<String, Error> {
    let lay = layout(report);
    let mut w = csv::Writer::from_writer(Vec::new());
    let err = |e: csv::Error| Error::Io { path: "benchmark.csv".into(), source: std::io::Error::other(e.to_string()) };
    w.write_record(lay.header()).map_err(err)?;
    for row in &report.rows {
        w.write_record(lay.cells(&row.view()).iter().map(Cell::to_csv)).map_err(err)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| Error::Io { path: "benchmark.csv".into(), source: std::io::Error::other(e.to_string()) })?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

// ---------------------------------------------------------------------------------
// Markdown.

/// The suppression verdict of a finished run: `stuck` (the bit never moves in the
/// window), `suppressed`, `stick-slip` (the bit sticks), `oscillation` (no sticking
/// but ssi above the threshold).
pub fn verdict(s: &RunSummary) -> &'static str {
    let m = &s.metrics;
    if m.stick_fraction >= 1.0 {
        "stuck"
    } else if m.suppressed {
        "suppressed"
    } else if m.bit_sticks {
        "stick-slip"
    } else {
        "oscillation"
    }
}

/// Ranking order: suppressing controllers first, then ssi, then energy_per_rad
/// (missing or non-finite last), then controller name; n/a and failed rows last.
fn rank_cmp(a: &BenchRow, b: &BenchRow) -> std::cmp::Ordering {
    let key = |r: &BenchRow| {
        let finite = |x: f64| if x.is_finite() { x } else { f64::INFINITY };
        match r.summary() {
            Some(s) => (
                0u8,
                !s.metrics.suppressed,
                finite(s.metrics.ssi),
                s.metrics.energy_per_rad.map(finite).unwrap_or(f64::INFINITY),
            ),
            None => {
                (if matches!(r.outcome, Outcome::NotApplicable(_)) { 1 } else { 2 }, true, f64::INFINITY, f64::INFINITY)
            }
        }
    };
    let (ka, kb) = (key(a), key(b));
    ka.0.cmp(&kb.0)
        .then(ka.1.cmp(&kb.1))
        .then(ka.2.total_cmp(&kb.2))
        .then(ka.3.total_cmp(&kb.3))
        .then(a.controller.cmp(&b.controller))
}

/// The rows of `scenario`, ranked (see [`benchmark_md`]).
pub fn ranked<'a>(report: &'a BenchReport, scenario: &str) -> Vec<&'a BenchRow> {
    let mut rows = report.scenario_rows(scenario);
    rows.sort_by(|a, b| rank_cmp(a, b));
    rows
}

fn num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else if x > 0.0 {
        "∞".into()
    } else {
        "–".into()
    }
}

fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// File name of a scenario's speed plot, relative to the output directory.
pub fn speeds_plot_name(scenario: &str) -> String {
    format!("plots/bench-speeds-{}.svg", plot::file_safe(scenario))
}

/// File name of the SSI bar chart, relative to the output directory.
pub const SSI_PLOT_NAME: &str = "plots/bench-ssi.svg";

/// `benchmark.md`: one ranked table per scenario with the verdict, a line naming the
/// controllers that suppress stick-slip (or saying none does), a summary table of
/// wins, the SSI convention, and the wall time with the slowest pair. The update-time
/// columns and the wall-time lines vary run to run; everything else is deterministic.
pub fn benchmark_md(report: &BenchReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Benchmark: every controller on every scenario");
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "Generated by `stickslip bench`: {} scenarios x {} controllers. Timing columns vary run to run \
         (update time, µs, and the wall-time lines); everything else is deterministic and identical for any `--jobs`.",
        report.scenarios.len(),
        report.controllers.len()
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "Conventions: ssi = (max w_b − min w_b) / (2·mean w_b) over the scenario's metrics window (the industry \
         stick-slip index; some codes use (max − min)/mean, twice this value). A controller **suppresses** \
         stick-slip when the bit never sticks in the window and ssi ≤ {SUPPRESSION_SSI}. Verdicts: suppressed; \
         stick-slip (the bit sticks); oscillation (no sticking, ssi > {SUPPRESSION_SSI}); stuck (the bit never \
         moves in the window). Ranking: suppressing controllers first, then by ssi, then by energy_per_rad. \
         speed_ratio = max w_b / min w_b (∞ when the bit sticks). Units: rad/s, N·m, J/rad. \
         n/a: the scenario lacks a signal the controller needs."
    );
    for name in &report.scenarios {
        let _ = writeln!(s);
        let _ = writeln!(s, "## {name}");
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "| # | controller | verdict | ssi | stick_fraction | speed_ratio | bit speed mean (rad/s) | energy_per_rad (J/rad) | torque rms (N·m) | at torque limit (s) | update median (µs) | update max (µs) | fallbacks |"
        );
        let _ = writeln!(s, "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
        let rows = ranked(report, name);
        let mut rank = 0;
        for r in &rows {
            match &r.outcome {
                Outcome::Ok(x) => {
                    rank += 1;
                    let m = &x.metrics;
                    let _ = writeln!(
                        s,
                        "| {rank} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                        md_cell(&r.controller),
                        verdict(x),
                        num(m.ssi, 4),
                        num(m.stick_fraction, 4),
                        m.speed_ratio.map(|v| num(v, 3)).unwrap_or_else(|| "∞".into()),
                        num(m.bit_speed_mean, 4),
                        m.energy_per_rad.map(|v| num(v, 4)).unwrap_or_else(|| "–".into()),
                        num(m.torque_rms, 4),
                        num(x.time_at_limit, 2),
                        num(x.update_time_median_us, 2),
                        num(x.update_time_max_us, 2),
                        x.fallbacks
                    );
                }
                Outcome::NotApplicable(why) => {
                    let _ =
                        writeln!(s, "| – | {} | n/a: {} | | | | | | | | | | |", md_cell(&r.controller), md_cell(why));
                }
                Outcome::Failed(why) => {
                    let _ = writeln!(
                        s,
                        "| – | {} | failed: {} | | | | | | | | | | |",
                        md_cell(&r.controller),
                        md_cell(why)
                    );
                }
            }
        }
        let winners: Vec<&str> = rows.iter().filter(|r| r.suppressed()).map(|r| r.controller.as_str()).collect();
        let _ = writeln!(s);
        if winners.is_empty() {
            let _ = writeln!(s, "No controller suppresses stick-slip here.");
        } else {
            let _ = writeln!(s, "Suppress stick-slip here: {}.", winners.join(", "));
        }
        let _ = writeln!(s);
        let _ = writeln!(s, "![bit (solid) and surface (dashed) speed, {name}]({})", speeds_plot_name(name));
    }

    let _ = writeln!(s);
    let _ = writeln!(s, "## Wins");
    let _ = writeln!(s);
    let _ = writeln!(s, "| controller | scenarios suppressed | scenarios ranked first | runs ok | n/a | failed |");
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|");
    let firsts: Vec<String> = report
        .scenarios
        .iter()
        .filter_map(|n| ranked(report, n).first().filter(|r| r.summary().is_some()).map(|r| r.controller.clone()))
        .collect();
    for c in &report.controllers {
        let mine: Vec<&BenchRow> = report.rows.iter().filter(|r| &r.controller == c).collect();
        let count = |f: &dyn Fn(&BenchRow) -> bool| mine.iter().filter(|r| f(r)).count();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            md_cell(c),
            count(&|r| r.suppressed()),
            firsts.iter().filter(|f| *f == c).count(),
            count(&|r| matches!(r.outcome, Outcome::Ok(_))),
            count(&|r| matches!(r.outcome, Outcome::NotApplicable(_))),
            count(&|r| matches!(r.outcome, Outcome::Failed(_))),
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "![ssi per controller and scenario]({SSI_PLOT_NAME})");
    let _ = writeln!(s);
    let _ = writeln!(s, "## Cost");
    let _ = writeln!(s);
    let sum: f64 = report.rows.iter().filter_map(|r| r.summary().map(|x| x.wall_seconds)).sum();
    let _ = writeln!(
        s,
        "Total wall time: {:.3} s for {} runs on {} threads (sum of simulation times {:.3} s).",
        report.wall_seconds,
        report.rows.len(),
        report.jobs,
        sum
    );
    let _ = writeln!(s);
    match report.slowest() {
        Some((sc, c, w)) => {
            let _ = writeln!(s, "Slowest pair (wall time): {sc} x {c}, {w:.3} s.");
        }
        None => {
            let _ = writeln!(s, "Slowest pair (wall time): none (no run finished).");
        }
    }
    s
}

// ---------------------------------------------------------------------------------
// Files.

/// Writes `benchmark.json`, `benchmark.csv`, `benchmark.md`, one speed plot per
/// scenario and the SSI bar chart into `out` (atomically, file by file). Returns the
/// paths written.
pub fn write_outputs(report: &BenchReport, out: &Path) -> Result<Vec<PathBuf>, Error> {
    let mut files = Vec::new();
    let mut put = |name: &str, text: String| -> Result<(), Error> {
        let p = out.join(name);
        write_atomic(&p, text.as_bytes())?;
        files.push(p);
        Ok(())
    };
    put("benchmark.json", to_json(report))?;
    put("benchmark.csv", to_csv(report)?)?;
    put("benchmark.md", benchmark_md(report))?;
    files.extend(write_plots(report, out)?);
    Ok(files)
}

/// Writes the plots: per scenario, bit (solid) and surface (dashed) speed of every
/// controller over the whole run; and the SSI bar chart (one group per scenario).
pub fn write_plots(report: &BenchReport, out: &Path) -> Result<Vec<PathBuf>, Error> {
    let mut files = Vec::new();
    for name in &report.scenarios {
        let mut series = Vec::new();
        for (k, c) in report.controllers.iter().enumerate() {
            let Some(r) = report.rows.iter().find(|r| &r.scenario == name && &r.controller == c) else { continue };
            let Some(tr) = &r.trace else { continue };
            let color = plot::palette(k);
            series.push(Series::line(c, tr.t.iter().copied().zip(tr.w_b.iter().copied()).collect()).color(color));
            series.push(
                Series::line("", tr.t.iter().copied().zip(tr.w_r.iter().copied()).collect()).color(color).dashed(),
            );
        }
        if series.is_empty() {
            continue;
        }
        series.push(Series::line("bit speed (solid)", Vec::new()).color(plot::BLACK_RGB));
        series.push(Series::line("surface speed (dashed)", Vec::new()).color(plot::BLACK_RGB).dashed());
        let p = out.join(speeds_plot_name(name));
        plot::line_plot(&p, &format!("{name}: bit and surface speed"), "time (s)", "speed (rad/s)", &series)?;
        files.push(p);
    }
    let bars: Vec<BarSeries> = report
        .controllers
        .iter()
        .enumerate()
        .map(|(k, c)| BarSeries {
            label: c.clone(),
            color: plot::palette(k),
            values: report
                .scenarios
                .iter()
                .map(|sc| {
                    report
                        .rows
                        .iter()
                        .find(|r| &r.scenario == sc && &r.controller == c)
                        .and_then(|r| r.summary())
                        .map(|s| s.metrics.ssi)
                })
                .collect(),
        })
        .collect();
    let chart = BarChart {
        title: "Stick-slip index per scenario and controller: ssi = (max − min)/(2·mean) of the bit speed (log scale)"
            .into(),
        value_label: "ssi".into(),
        groups: report.scenarios.clone(),
        series: bars,
        threshold: Some((SUPPRESSION_SSI, format!("suppression threshold {SUPPRESSION_SSI}"))),
        value_max: None,
        log_floor: Some(1e-3),
    };
    let p = out.join(SSI_PLOT_NAME);
    plot::bar_chart(&p, &chart)?;
    files.push(p);
    Ok(files)
}
