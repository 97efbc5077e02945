//! The benchmark's data: every scenario x every controller, run in parallel, as rows
//! ([`BenchReport`]) and their JSON / CSV renderings. Writing the files is
//! [`super::bench`]; the ranking [`super::ranking`]; Markdown [`super::markdown`]; plots
//! [`super::bench_plots`]. Nothing here imports those modules.
//!
//! # Determinism
//! Rows are collected in matrix order (scenarios sorted by file path, then
//! controllers sorted by file path), whatever the number of worker threads: each run
//! is single-threaded and independent, and rayon's indexed `collect` keeps the order.
//! Everything in the outputs is therefore identical across runs and `--jobs` counts
//! except the timing fields (the timing columns of [`crate::engine::COLUMNS`] in JSON/CSV;
//! the update-time columns and the wall-time lines of the Markdown, which says so).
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

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::sync::Arc;

use crate::control::{ControllerFactory, NamedSpec, ScenarioController};
use crate::engine::columns::Layout;
use crate::engine::RunSummary;
use crate::engine::{self, Cell, EngineOptions, Job, Observer, RowView, Status};
use crate::error::{Error, InputError};
use crate::input::{load_controller, ScenarioSpec};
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
}

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig {
            scenarios: vec![PathBuf::from(DEFAULT_SCENARIOS)],
            controllers: vec![PathBuf::from(DEFAULT_CONTROLLERS)],
            out: PathBuf::from(DEFAULT_OUT),
            jobs: None,
        }
    }
}

/// Outcome of one scenario x controller pair: the summary of a finished run, or the reason.
pub type Outcome = Status<Box<RunSummary>, String>;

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
        self.outcome.summary()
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
    /// Files written by [`super::bench::bench()`] (empty from [`run_matrix`]).
    pub files: Vec<PathBuf>,
    /// The bit behind a matched top drive ([`crate::analysis::modes::matched_top`]: the
    /// margin Z + c_b + f_b'(Ω)) of each string scenario with a speed reference, by scenario
    /// name; shown in the string comparison.
    pub matched_top: BTreeMap<String, crate::analysis::modes::MatchedTop>,
    /// The reach of a matched top ([`crate::analysis::impedance::reach`]: margin, basin and
    /// the verdict reason "out of reach for any top drive") of each string scenario with a
    /// speed reference, by scenario name; shown in each scenario's section of the benchmark.
    pub reach: BTreeMap<String, crate::analysis::impedance::Reach>,
}

impl BenchReport {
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

/// The scenarios and controllers of a benchmark (the columns of its matrix).
#[derive(Debug, Clone)]
pub struct BenchInputs {
    /// Validated scenarios, in order.
    pub scenarios: Vec<Arc<ScenarioSpec>>,
    /// (reported name, controller), in order; the first is the [`BASELINE`].
    pub controllers: Vec<(String, Arc<dyn ControllerFactory>)>,
}

impl BenchInputs {
    /// Adds a controller defined outside the crate, reported under its factory's name.
    pub fn with_factory(mut self, f: Arc<dyn ControllerFactory>) -> Self {
        self.controllers.push((f.name().to_string(), f));
        self
    }
}

/// Benchmark rows are keyed by scenario name: a name used twice is an input error naming
/// both files.
pub fn distinct_names(scenarios: &[Arc<ScenarioSpec>]) -> Result<(), InputError> {
    let mut seen: HashMap<&str, &str> = HashMap::new();
    for s in scenarios {
        if let Some(prev) = seen.insert(&s.name, &s.file) {
            let msg = format!("scenario name `{}` is also used by {prev}: benchmark rows need distinct names", s.name);
            return Err(InputError::key(s.file.clone(), "name", msg));
        }
    }
    Ok(())
}

/// Loads the scenario and controller files of `cfg` (directories expanded). Duplicate
/// scenario names or controller stems are input errors (rows are keyed by them).
pub fn load_inputs(cfg: &BenchConfig) -> Result<BenchInputs, Error> {
    let sfiles = expand_paths(&cfg.scenarios, DEFAULT_SCENARIOS, "scenario")?;
    let cfiles = expand_paths(&cfg.controllers, DEFAULT_CONTROLLERS, "controller")?;
    let mut scenarios = Vec::with_capacity(sfiles.len());
    for f in &sfiles {
        scenarios.push(Arc::new(ScenarioSpec::load(f, &[])?));
        distinct_names(&scenarios)?; // a duplicate is named before a later file's own error
    }
    let mut controllers: Vec<(String, Arc<dyn ControllerFactory>)> =
        vec![(BASELINE.to_string(), Arc::new(ScenarioController))];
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
        controllers.push((stem.clone(), Arc::new(NamedSpec::new(stem, spec))));
    }
    Ok(BenchInputs { scenarios, controllers })
}

/// Runs every scenario x controller through the engine on `jobs` threads (`None`: one
/// per core) and returns the rows in matrix order. Writes nothing.
pub fn run_matrix(inputs: &BenchInputs, jobs: Option<usize>, observer: &dyn Observer) -> Result<BenchReport, Error> {
    let threads = engine::pool(jobs)?.current_num_threads();
    let (rows, wall_seconds) = engine::timed(|| matrix_rows(inputs, jobs, observer, true, &|o| o));
    Ok(BenchReport {
        scenarios: inputs.scenarios.iter().map(|s| s.name.clone()).collect(),
        controllers: inputs.controllers.iter().map(|(n, _)| n.clone()).collect(),
        rows: rows?,
        wall_seconds,
        jobs: threads,
        files: Vec::new(),
        matched_top: inputs
            .scenarios
            .iter()
            .filter_map(|s| crate::analysis::modes::matched_top(s).map(|m| (s.name.clone(), m)))
            .collect(),
        reach: inputs
            .scenarios
            .iter()
            .filter(|s| s.string.is_some())
            .filter_map(|s| crate::analysis::impedance::reach(s).ok().map(|r| (s.name.clone(), r)))
            .collect(),
    })
}

/// The rows of the matrix, in matrix order, on `jobs` threads: every scenario x controller
/// through the engine (update times measured, node speeds not recorded), with decimated
/// speed traces of the ok rows when `traces`; `amend` sees each row's outcome on the
/// worker right after its run (the Python bindings name a Python exception there).
pub fn matrix_rows(
    inputs: &BenchInputs,
    jobs: Option<usize>,
    observer: &dyn Observer,
    traces: bool,
    amend: &(dyn Fn(Outcome) -> Outcome + Sync),
) -> Result<Vec<BenchRow>, Error> {
    let list: Vec<Job> = inputs
        .scenarios
        .iter()
        .flat_map(|s| inputs.controllers.iter().map(move |(name, c)| Job::new(s.clone(), c.clone()).labelled(name)))
        .collect();
    let opts = EngineOptions { threads: jobs, sim: LoopOptions { record_nodes: false, ..LoopOptions::default() } };
    engine::run_many(&list, &opts, observer, |i, status| {
        let job = &list[i];
        let mut trace = None;
        let outcome = amend(status.into_status(|fin| {
            let window = Some(job.scenario.sim.window);
            trace = traces.then(|| SpeedTrace { window, ..decimate(&fin.output.trace, PLOT_POINTS) });
            Box::new(fin.summary)
        }));
        BenchRow { scenario: job.scenario.name.clone(), controller: job.label.clone(), outcome, trace }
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
        RowView { scenario: &self.scenario, controller: &self.controller, status: self.outcome.view() }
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
pub fn to_csv(report: &BenchReport) -> String {
    let lay = layout(report);
    let rows = report.rows.iter().map(|r| lay.cells(&r.view()).iter().map(Cell::to_csv).collect::<Vec<_>>());
    crate::io::csv_text(lay.header().into_iter().map(String::from), rows)
}
