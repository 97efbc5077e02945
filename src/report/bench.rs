//! The benchmark: every scenario x every controller, run in parallel, reported as
//! `benchmark.json`, `benchmark.csv`, `benchmark.md`, SVG plots and the string
//! comparison. The data types and the run are [`super::matrix`] (re-exported here);
//! this module writes the files.
//!
//! # Determinism
//! Rows are collected in matrix order (scenarios sorted by file path, then
//! controllers sorted by file path), whatever the number of worker threads: each run
//! is single-threaded and independent, and rayon's indexed `collect` keeps the order.
//! Everything in the outputs is therefore identical across runs and `--jobs` counts
//! except the timing fields (the timing columns of [`crate::engine::COLUMNS`] in JSON/CSV;
//! the update-time columns and the wall-time lines of the Markdown, which says so).
//! An existing `benchmark.{json,csv,md}` that differs from the new one only there is
//! left as it is; the fresh times go to [`TIMING_NAME`] (see [`super::timing`]).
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

use std::path::{Path, PathBuf};

pub use super::bench_plots::{speeds_plot_name, write_plots, VERDICT_MAP_NAME};
pub use super::markdown::benchmark_md;
pub use super::matrix::*;
pub use super::ranking::{rank_cmp, ranked};
pub use super::timing::TIMING_NAME;
use super::timing::{is_timing, write_unless_only_timing};
use crate::engine::{self, Observer};
use crate::error::Error;
use crate::io::write_atomic;

/// [`bench_observed`] without progress reports.
pub fn bench(cfg: &BenchConfig) -> Result<BenchReport, Error> {
    bench_observed(cfg, &engine::Silent)
}

/// Loads every scenario and controller, runs the matrix and writes all outputs to
/// `cfg.out` (see [`write_outputs`]). Bad input files are [`Error::Input`]; a failed
/// run is a `failed` row, not an error. Progress goes to `observer`.
pub fn bench_observed(cfg: &BenchConfig, observer: &dyn Observer) -> Result<BenchReport, Error> {
    let inputs = load_inputs(cfg)?;
    let mut report = run_matrix(&inputs, cfg.jobs, observer)?;
    report.files = write_outputs(&report, &cfg.out)?;
    Ok(report)
}

/// [`TIMING_NAME`]: `scenario,controller` and every timing column of the layout, one row per run.
pub fn timing_csv(report: &BenchReport) -> String {
    let lay = layout(report);
    let header = lay.header();
    let keep: Vec<usize> = (0..header.len()).filter(|&i| i < 2 || is_timing(header[i])).collect();
    let rows = report.rows.iter().map(|r| {
        let cells = lay.cells(&r.view());
        keep.iter().map(|&i| cells[i].to_csv()).collect::<Vec<_>>()
    });
    crate::io::csv_text(keep.iter().map(|&i| header[i].to_string()), rows)
}

/// Writes into `out`: `benchmark.json`, `benchmark.csv`, `benchmark.md` (each only when
/// missing or different outside the timing fields), [`TIMING_NAME`] (always), the
/// verdict map and one speed figure per scenario ([`write_plots`]) and the string
/// comparison; atomically, file by file. Returns the paths of the outputs (kept or
/// written).
pub fn write_outputs(report: &BenchReport, out: &Path) -> Result<Vec<PathBuf>, Error> {
    let mut files = Vec::new();
    for (name, text) in
        [("benchmark.json", to_json(report)), ("benchmark.csv", to_csv(report)), ("benchmark.md", benchmark_md(report))]
    {
        let p = out.join(name);
        write_unless_only_timing(&p, &text)?;
        files.push(p);
    }
    let p = out.join(TIMING_NAME);
    write_atomic(&p, timing_csv(report).as_bytes())?;
    files.push(p);
    files.extend(write_plots(report, out)?);
    files.push(super::string_compare::write_string_compare(report, out)?);
    Ok(files)
}
