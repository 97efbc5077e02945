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

use std::collections::{BTreeSet, HashMap};
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde_json::Value;

pub use super::markdown::{benchmark_md, rank_cmp, ranked, speeds_plot_name, write_plots, VERDICT_MAP_NAME};
use super::{write_atomic, RunSummary};
use crate::error::{Error, InputError};
use crate::runner::{self, ControllerChoice};
use crate::scenario::{load_controller, ScenarioSpec};
use crate::sim::{LoopOptions, Trace};

/// Default scenario directory.
pub const DEFAULT_SCENARIOS: &str = "scenarios";
/// Default controller directory.
pub const DEFAULT_CONTROLLERS: &str = "controllers";
/// Default output directory.
pub const DEFAULT_OUT: &str = "reports";
/// Name of the baseline row of every scenario: the scenario's own `[controller]`
/// (open loop at the set-point torque in the shipped scenarios). Listed first.
pub const BASELINE: &str = "baseline";
/// Keys of the JSON/CSV rows whose values vary run to run (wall-clock measurements).
pub const TIMING_KEYS: &[&str] = &["wall_seconds", "update_time_median_us", "update_time_p99_us", "update_time_max_us"];
/// Points per plotted trace, at most (min/max decimation keeps the peaks).
pub const PLOT_POINTS: usize = 3000;

/// Column order of the rows: identification, then the metrics of DESIGN.md, then run
/// cost. Keys a newer [`RunSummary`] adds are appended after these, sorted.
pub const COLUMNS: &[&str] = &[
    "scenario",
    "controller",
    "status",
    "reason",
    "suppressed",
    "speed_ratio",
    "bit_sticks",
    "ssi",
    "stick_fraction",
    "energy",
    "energy_per_rad",
    "bit_speed_max",
    "bit_speed_min",
    "bit_speed_mean",
    "surface_speed_mean",
    "surface_speed_max",
    "surface_speed_min",
    "torque_peak",
    "torque_rms",
    "mode_switches",
    "stick_slip_period",
    "stick_slip_frequency",
    "update_time_median_us",
    "update_time_p99_us",
    "update_time_max_us",
    "fallbacks",
    "time_at_limit",
    "steps",
    "events",
    "rhs_evaluations",
    "energy_balance_relative",
    "wall_seconds",
    "warnings",
];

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
    /// The scenario's metrics window (t0, t1), s, shaded in the plots; `None`: unknown.
    pub window: Option<(f64, f64)>,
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

/// Loads every scenario and controller, runs the matrix and writes all outputs to
/// `cfg.out`: `benchmark.json`, `benchmark.csv`, `benchmark.md` and the plots in
/// `plots/` (see [`write_outputs`]). Bad input files are [`Error::Input`]; a failed
/// run is a `failed` row, not an error.
pub fn bench(cfg: &BenchConfig) -> Result<BenchReport, Error> {
    let (scenarios, controllers) = load_inputs(cfg)?;
    let mut report = run_matrix(&scenarios, &controllers, cfg.jobs, cfg.progress)?;
    report.files = write_outputs(&report, &cfg.out)?;
    Ok(report)
}

/// Loads the scenario and controller files of `cfg` (directories expanded). Duplicate
/// scenario names or controller stems are input errors (rows are keyed by them).
pub fn load_inputs(cfg: &BenchConfig) -> Result<(Vec<ScenarioSpec>, Vec<ControllerChoice>), Error> {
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
        scenarios.push(s);
    }
    let mut controllers = Vec::with_capacity(cfiles.len() + 1);
    let mut seen: HashMap<String, String> = HashMap::new();
    // The baseline: each scenario's own controller (the spec here is a placeholder;
    // `run_pair` uses the scenario's).
    if let Some(s) = scenarios.first() {
        controllers.push(ControllerChoice { name: BASELINE.to_string(), spec: s.controller.clone() });
        seen.insert(BASELINE.to_string(), "the scenarios' own [controller]".to_string());
    }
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
        controllers.push(ControllerChoice { name: stem, spec });
    }
    Ok((scenarios, controllers))
}

/// Runs every scenario x controller on a pool of `jobs` threads (`None`: one per
/// core) and returns the rows in matrix order. Writes nothing.
pub fn run_matrix(
    scenarios: &[ScenarioSpec],
    controllers: &[ControllerChoice],
    jobs: Option<usize>,
    progress: bool,
) -> Result<BenchReport, Error> {
    let pairs: Vec<(&ScenarioSpec, &ControllerChoice)> =
        scenarios.iter().flat_map(|s| controllers.iter().map(move |c| (s, c))).collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.unwrap_or(0))
        .build()
        .map_err(|e| InputError::file("--jobs", format!("cannot start {jobs:?} worker threads: {e}")))?;
    let bar = if progress && std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(Some(pairs.len() as u64), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    if let Ok(style) = ProgressStyle::with_template("bench [{bar:30}] {pos}/{len} {elapsed} {wide_msg}") {
        bar.set_style(style.progress_chars("=> "));
    }
    let start = Instant::now();
    let rows: Vec<BenchRow> = pool.install(|| {
        pairs
            .par_iter()
            .map(|(s, c)| {
                let row = run_pair(s, c);
                bar.set_message(format!("{} x {}", s.name, c.name));
                bar.inc(1);
                row
            })
            .collect()
    });
    let wall_seconds = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    Ok(BenchReport {
        scenarios: scenarios.iter().map(|s| s.name.clone()).collect(),
        controllers: controllers.iter().map(|c| c.name.clone()).collect(),
        rows,
        wall_seconds,
        jobs: pool.current_num_threads(),
        files: Vec::new(),
    })
}

/// Runs one pair; never fails (unmet requirements and errors become rows).
fn run_pair(spec: &ScenarioSpec, choice: &ControllerChoice) -> BenchRow {
    let mut row = BenchRow {
        scenario: spec.name.clone(),
        controller: choice.name.clone(),
        outcome: Outcome::Failed(String::new()),
        trace: None,
    };
    let own = choice.name == BASELINE;
    let ctrl = if own { &spec.controller } else { &choice.spec };
    if let Err(e) = spec.check_requirements(ctrl, &spec.file) {
        row.outcome = Outcome::NotApplicable(e.message);
        return row;
    }
    let choice = (!own).then_some(choice);
    match runner::run(spec, choice, &LoopOptions::default()) {
        Ok(fin) => {
            row.trace = Some(SpeedTrace { window: Some(spec.sim.window), ..decimate(&fin.output.trace, PLOT_POINTS) });
            row.outcome = Outcome::Ok(Box::new(fin.summary));
        }
        Err(e) => row.outcome = Outcome::Failed(e.to_string()),
    }
    row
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

/// The column names of the rows: [`COLUMNS`] plus any key a summary has beyond them.
pub fn columns(report: &BenchReport) -> Vec<String> {
    let known: BTreeSet<&str> = COLUMNS.iter().copied().collect();
    let mut extra = BTreeSet::new();
    for r in &report.rows {
        if let Some(Value::Object(m)) = r.summary().and_then(|s| serde_json::to_value(s).ok()) {
            extra.extend(m.keys().filter(|k| !known.contains(k.as_str())).cloned());
        }
    }
    COLUMNS.iter().map(|s| s.to_string()).chain(extra).collect()
}

/// One row as (column, value) in `columns` order. Missing values are `null`.
pub fn row_values(row: &BenchRow, columns: &[String]) -> Vec<(String, Value)> {
    let summary = match row.summary().map(serde_json::to_value) {
        Some(Ok(Value::Object(m))) => m,
        _ => serde_json::Map::new(),
    };
    columns
        .iter()
        .map(|c| {
            let v = match c.as_str() {
                "scenario" => Value::from(row.scenario.clone()),
                "controller" => Value::from(row.controller.clone()),
                "status" => Value::from(row.outcome.status()),
                "reason" => match &row.outcome {
                    Outcome::Ok(_) => Value::Null,
                    Outcome::NotApplicable(r) | Outcome::Failed(r) => Value::from(r.clone()),
                },
                "suppressed" => Value::from(row.suppressed()),
                k => summary.get(k).cloned().unwrap_or(Value::Null),
            };
            (c.clone(), v)
        })
        .collect()
}

/// `benchmark.json`: `{"rows": [...]}`, one object per scenario x controller, keys in
/// [`columns`] order, non-finite numbers and missing values as `null`.
pub fn to_json(report: &BenchReport) -> String {
    let cols = columns(report);
    let mut s = String::from("{\n  \"rows\": [");
    for (n, row) in report.rows.iter().enumerate() {
        s.push_str(if n == 0 { "\n    {" } else { ",\n    {" });
        for (k, (key, v)) in row_values(row, &cols).iter().enumerate() {
            let key = serde_json::to_string(key).unwrap_or_default();
            let val = serde_json::to_string(v).unwrap_or_else(|_| "null".into());
            let _ = write!(s, "{}\n      {key}: {val}", if k == 0 { "" } else { "," });
        }
        s.push_str("\n    }");
    }
    s.push_str(if report.rows.is_empty() { "]\n}\n" } else { "\n  ]\n}\n" });
    s
}

/// A JSON value as a CSV field: null -> empty, arrays joined with "; ".
fn csv_field(v: &Value) -> String {
    match v {
        Value::Null => String::new(),
        Value::String(s) => s.clone(),
        Value::Array(a) => a.iter().map(csv_field).collect::<Vec<_>>().join("; "),
        other => other.to_string(),
    }
}

/// `benchmark.csv`: the rows and columns of [`to_json`]; `null` -> empty field.
pub fn to_csv(report: &BenchReport) -> Result<String, Error> {
    let cols = columns(report);
    let mut w = csv::Writer::from_writer(Vec::new());
    let err = |e: csv::Error| Error::Io { path: "benchmark.csv".into(), source: std::io::Error::other(e.to_string()) };
    w.write_record(&cols).map_err(err)?;
    for row in &report.rows {
        w.write_record(row_values(row, &cols).iter().map(|(_, v)| csv_field(v))).map_err(err)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| Error::Io { path: "benchmark.csv".into(), source: std::io::Error::other(e.to_string()) })?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

// ---------------------------------------------------------------------------------
// Files.

/// Writes `benchmark.json`, `benchmark.csv`, `benchmark.md`, the verdict map and one
/// speed figure per scenario ([`write_plots`]) into `out` (atomically, file by file). Returns the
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
