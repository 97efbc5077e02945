//! Parameter sweeps: a scenario run at every point of a grid of scenario or controller
//! keys, in parallel, with sharding for scheduler job arrays and a merge that rebuilds
//! the unsharded table byte for byte.
//!
//! # Grid keys
//! Any dotted scenario key (`operation.wob`, `friction.bit.mu_s`, `plant.c_b`,
//! `controller.u` for the scenario's inline controller), applied exactly like
//! `--set KEY=VALUE`. With `--controller FILE`, keys `controller.<field>` (dotted for
//! nested tables) set fields of that file's table instead, which is then parsed and
//! validated like the file itself. Values are written as TOML integers when integral
//! (so integer fields such as `sensors.seed` work) and as floats otherwise; float fields
//! accept both. Before any run, the grid's corner points are built: an unknown key, a
//! key whose value is not a number, or a value outside its allowed range is an
//! [`InputError`] (file `--grid`) and nothing runs. A point that fails validation in
//! the interior of the grid also aborts the sweep (after the runs, first in grid order).
//!
//! # Output (CSV)
//! Columns: `point` (0-based index in the full grid, row-major, first key slowest),
//! one column per grid key (its value), `status` (`ok` or `failed`), the result columns
//! of the engine's one column model ([`sweep_columns`]: `scenario`, `controller`, the
//! metrics, solver counts, ...; `None` -> empty; non-finite -> `inf`/`NaN`; `warnings`
//! joined by `; `), and `error` last (the error text of a failed run, empty otherwise).
//! A failed run is a row with `status = failed` and empty metric cells, not an abort.
//!
//! The timing columns of the model (`wall_seconds`, `update_time_median_us`,
//! `update_time_p99_us`, `update_time_max_us`) are **omitted**:
//! they vary between runs and machines, and without them the CSV is a pure function of
//! the inputs, identical whatever the thread count, and merged shards are byte-identical
//! to the unsharded run. (Controller updates are not timed in sweeps.)
//!
//! # Sharding and merging
//! Shard K/N runs the points with `point mod N = K` (0-based, see [`super::Shard`]) and
//! writes the same columns with only its rows. [`merge`] checks that the headers agree,
//! that no point is duplicated, that the points are 0..M-1 without gaps, and that M is
//! the product of the numbers of distinct values of the key columns (a complete grid),
//! then writes the rows sorted by point with the same CSV writer.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::{fmt_num, AnalysisError, GridAxis, Shard};
use crate::engine::{self, Column, EngineOptions, Job, Observer, RowView, Status, StatusView, COLUMNS};
use crate::error::InputError;
use crate::input::{split_controller_overrides, ControllerFile, ScenarioSource, ScenarioSpec, SET_ORIGIN};
use crate::io::write_atomic;
use crate::plant::linear::{critical_wob, SlipModel};
use crate::plot::{heat_map_svg, HeatGrid, HeatMap, Series};
use crate::sim::LoopOptions;

/// File name used in errors about grid values.
const GRID_ORIGIN: &str = "--grid";

/// One grid point's result.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepRow {
    /// Index in the full grid (row-major, first axis slowest), 0-based.
    pub point: usize,
    /// Values of the grid keys at this point.
    pub values: Vec<f64>,
    /// The outcome: the result cells of a finished run, aligned with [`sweep_columns`],
    /// or the reason (one line) of a failed one.
    pub status: Status<Vec<String>, String>,
}

/// A sweep's results (one shard's rows when sharded).
#[derive(Debug, Clone)]
pub struct SweepTable {
    /// The base scenario as loaded (no grid override).
    pub base: ScenarioSpec,
    /// Grid axes, in order.
    pub axes: Vec<GridAxis>,
    /// Shard run, if any.
    pub shard: Option<Shard>,
    /// Controller kind in use (for the analytic overlay).
    pub controller_kind: String,
    /// Rows in grid order.
    pub rows: Vec<SweepRow>,
    /// Wall time of the whole sweep, s (not written to the CSV).
    pub wall_seconds: f64,
}

/// Total number of points of a grid (product of the axis sizes).
pub fn grid_len(axes: &[GridAxis]) -> usize {
    axes.iter().map(|a| a.n).product()
}

/// Values of the grid keys at flat index `i` (row-major, first axis slowest).
pub fn grid_point(axes: &[GridAxis], mut i: usize) -> Vec<f64> {
    let mut idx = vec![0; axes.len()];
    for (d, a) in axes.iter().enumerate().rev() {
        idx[d] = i % a.n;
        i /= a.n;
    }
    axes.iter().zip(idx).map(|(a, j)| a.value(j)).collect()
}

/// TOML text of a grid value: an integer when integral (|v| < 1e15), a float otherwise.
fn toml_number(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v:?}")
    }
}

/// What the sweep needs to build the run of one point: the parsed scenario (and
/// controller) tables; each point applies its grid values to them as `--set` overrides
/// (no text is written or re-read).
struct Builder {
    scenario: ScenarioSource,
    controller: Option<ControllerFile>,
    axes: Vec<GridAxis>,
}

fn regrid(mut e: InputError) -> InputError {
    if e.file == SET_ORIGIN {
        e.file = GRID_ORIGIN.to_string();
    }
    e
}

impl Builder {
    /// The job of the grid point with key values `values` (validated, requirements checked).
    fn job(&self, values: &[f64]) -> Result<Job, InputError> {
        let sets: Vec<String> =
            self.axes.iter().zip(values).map(|(a, v)| format!("{}={}", a.key, toml_number(*v))).collect();
        let Some(src) = &self.controller else {
            let spec = self.scenario.with_overrides(&sets).map_err(regrid)?;
            return Ok(Job::own(Arc::new(spec)));
        };
        let (scenario_sets, controller_sets) = split_controller_overrides(&sets);
        let spec = self.scenario.with_overrides(&scenario_sets).map_err(regrid)?;
        let c = src.with_overrides(&controller_sets).map_err(regrid)?;
        spec.check_requirements(&c, &src.file)?;
        Ok(Job::spec(Arc::new(spec), src.stem.clone(), c))
    }
}

/// How a sweep runs: which shard, how many threads.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SweepOptions {
    /// Run only this shard's points (None: the whole grid).
    pub shard: Option<Shard>,
    /// Worker threads (None: one per core). Rows do not depend on it.
    pub jobs: Option<usize>,
}

/// Runs `base` at every grid point (or at the points of `shard`), in parallel.
///
/// `controller`: a controller file to use instead of the scenario's `[controller]`
/// (reported under its stem). `jobs`: number of worker threads (None: rayon's default, i.e.
/// `RAYON_NUM_THREADS` or the number of cores; Some(0) is an input error). Progress goes to `observer`.
/// Rows are in grid order whatever the thread count.
pub fn sweep(
    base: &Path,
    axes: &[GridAxis],
    controller: Option<&Path>,
    opts: &SweepOptions,
    observer: &dyn Observer,
) -> Result<SweepTable, AnalysisError> {
    let (shard, jobs) = (opts.shard, opts.jobs);
    let t0 = std::time::Instant::now();
    let scenario = ScenarioSource::read(base)?;
    let base_spec = scenario.with_overrides(&[])?;
    if axes.is_empty() {
        return Err(InputError::file(GRID_ORIGIN, "no --grid axis given (need at least one KEY=START:STOP:N)").into());
    }
    let twice = axes.iter().enumerate().find(|(i, a)| axes[..*i].iter().any(|b| b.key == a.key));
    if let Some((_, a)) = twice {
        let e = InputError::key(GRID_ORIGIN, a.key.clone(), "given twice: each key may appear in one --grid only");
        return Err(e.into());
    }
    let controller = controller.map(ControllerFile::read).transpose()?;
    let controller_kind = match &controller {
        Some(src) => src.with_overrides(&[])?.kind(),
        None => base_spec.controller.kind(),
    }
    .to_string();
    let builder = Builder { scenario, controller, axes: axes.to_vec() };

    // Corners first: bad keys or values fail before anything runs.
    for mask in 0..(1usize << axes.len().min(16)) {
        let values: Vec<f64> =
            axes.iter().enumerate().map(|(k, a)| if (mask >> k) & 1 == 1 { a.stop } else { a.start }).collect();
        builder.job(&values)?;
    }
    let points: Vec<usize> = (0..grid_len(axes)).filter(|&i| shard.is_none_or(|s| s.contains(i))).collect();
    // Every point's spec is built (and validated) before anything runs.
    let jobs_list = points.iter().map(|&i| builder.job(&grid_point(axes, i))).collect::<Result<Vec<_>, _>>()?;
    let metric_columns: Vec<&'static Column> = sweep_columns().collect();
    let opts = EngineOptions { threads: jobs, sim: LoopOptions { time_updates: false, record_nodes: false } };
    let rows = engine::run_many(&jobs_list, &opts, observer, |k, status| {
        let job = &jobs_list[k];
        let status = match status.into_status(|f| {
            let v =
                RowView { scenario: &job.scenario.name, controller: &job.label, status: StatusView::Ok(&f.summary) };
            metric_columns.iter().map(|c| (c.get)(&v).to_csv()).collect()
        }) {
            Status::NotApplicable(r) => Status::NotApplicable(one_line(&r)),
            Status::Failed(r) => Status::Failed(one_line(&r)),
            ok => ok,
        };
        SweepRow { point: points[k], values: grid_point(axes, points[k]), status }
    })?;
    Ok(SweepTable {
        base: base_spec,
        axes: axes.to_vec(),
        shard,
        controller_kind,
        rows,
        wall_seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The result columns of a sweep row after `status`: every column of the model except
/// the timing columns (they vary run to run) and `status`/`reason` (a sweep row has its
/// own `status` and, last, `error`).
pub fn sweep_columns() -> impl Iterator<Item = &'static Column> {
    COLUMNS.iter().filter(|c| !c.timing && c.name != "status" && c.name != "reason")
}

fn one_line(s: &str) -> String {
    s.replace(['\n', '\r'], " ")
}

impl SweepTable {
    /// CSV header fields.
    pub fn header(&self) -> Vec<String> {
        let mut h = vec!["point".to_string()];
        h.extend(self.axes.iter().map(|a| a.key.clone()));
        h.push("status".into());
        h.extend(sweep_columns().map(|c| c.name.to_string()));
        h.push("error".into());
        h
    }

    fn record(&self, r: &SweepRow) -> Vec<String> {
        let mut v = vec![r.point.to_string()];
        v.extend(r.values.iter().map(|x| fmt_num(*x)));
        v.push(r.status.status().into());
        match &r.status {
            Status::Ok(cells) => v.extend(cells.iter().cloned()),
            _ => v.extend(sweep_columns().map(|_| String::new())),
        }
        v.push(r.status.reason().cloned().unwrap_or_default());
        v
    }

    /// The CSV text (see the module docs for the columns).
    pub fn to_csv(&self) -> String {
        let recs: Vec<Vec<String>> = self.rows.iter().map(|r| self.record(r)).collect();
        crate::io::csv_text(&self.header(), &recs)
    }

    /// Number of failed points.
    pub fn failed(&self) -> usize {
        self.rows.iter().filter(|r| !matches!(r.status, Status::Ok(_))).count()
    }

    /// SVG heat map of `metric` (any metric column, e.g. `ssi`; booleans as 0/1) over
    /// the first two grid keys (further keys at their first value; one key: a single
    /// strip), with the analytic boundary of the scenario drawn on top where it applies
    /// (see [`heat_map_from_csv`]).
    pub fn heat_map_svg(&self, metric: &str) -> Result<String, InputError> {
        heat_map_from_csv(&self.to_csv(), metric, Some(&self.base), Some(&self.controller_kind))
    }

    /// Writes the CSV to `out` and, unless `metric` is None, the heat map next to it
    /// (`out` with extension `svg`). Returns the paths written.
    pub fn write(&self, out: &Path, metric: Option<&str>) -> Result<Vec<PathBuf>, AnalysisError> {
        // Check the metric before writing anything.
        let svg = match metric {
            Some(m) => Some(self.heat_map_svg(m)?),
            None => None,
        };
        write_atomic(out, self.to_csv().as_bytes())?;
        let mut paths = vec![out.to_path_buf()];
        if let Some(svg) = svg {
            let p = out.with_extension("svg");
            write_atomic(&p, svg.as_bytes())?;
            paths.push(p);
        }
        Ok(paths)
    }
}

/// Joins shard CSVs (any order) into the unsharded CSV, byte-identical to a single run.
/// Errors (bad input, naming the file): unreadable or malformed file, headers that differ,
/// a point index that is not an integer, duplicated points, missing points (gaps in
/// 0..M-1, or M not the full grid size as given by the distinct key values).
pub fn merge(parts: &[PathBuf]) -> Result<String, AnalysisError> {
    if parts.is_empty() {
        return Err(InputError::file("merge", "no part files given").into());
    }
    let mut header: Option<(Vec<String>, String)> = None;
    let mut recs: Vec<(usize, Vec<String>, String)> = Vec::new();
    for p in parts {
        let file = p.display().to_string();
        let text = std::fs::read_to_string(p)
            .map_err(|e| InputError::file(file.clone(), format!("cannot read part file: {e}")))?;
        let mut rd = csv::ReaderBuilder::new().has_headers(true).from_reader(text.as_bytes());
        let h: Vec<String> = rd
            .headers()
            .map_err(|e| InputError::file(file.clone(), format!("not a CSV file: {e}")))?
            .iter()
            .map(str::to_string)
            .collect();
        if h.first().map(String::as_str) != Some("point") || !h.iter().any(|c| c == "status") {
            return Err(InputError::file(
                file,
                "not a sweep CSV: the header must start with `point` and contain `status`",
            )
            .into());
        }
        match &header {
            None => header = Some((h, file.clone())),
            Some((h0, f0)) if *h0 != h => {
                return Err(InputError::file(
                    file,
                    format!("header differs from that of {f0}: parts must come from the same sweep (same scenario, grid and version)"),
                )
                .into())
            }
            _ => {}
        }
        for (n, rec) in rd.records().enumerate() {
            let rec = rec.map_err(|e| InputError::file(file.clone(), format!("record {}: {e}", n + 1)))?;
            let point = rec.get(0).and_then(|s| s.parse::<usize>().ok()).ok_or_else(|| {
                InputError::file(file.clone(), format!("record {}: `point` is not a non-negative integer", n + 1))
            })?;
            recs.push((point, rec.iter().map(str::to_string).collect(), file.clone()));
        }
    }
    let (header, _) = header.unwrap_or_default();
    recs.sort_by_key(|r| r.0);
    for w in recs.windows(2) {
        if w[0].0 == w[1].0 {
            return Err(InputError::file(
                w[1].2.clone(),
                format!("point {} appears twice (also in {}): overlapping shards", w[1].0, w[0].2),
            )
            .into());
        }
    }
    for (i, r) in recs.iter().enumerate() {
        if r.0 != i {
            return Err(InputError::file(
                "merge",
                format!("point {i} is missing (a shard file is missing or incomplete)"),
            )
            .into());
        }
    }
    let status = header.iter().position(|c| c == "status").unwrap_or(1);
    let mut expected: usize = 1;
    for c in 1..status {
        let distinct: BTreeSet<&str> = recs.iter().map(|r| r.1[c].as_str()).collect();
        expected = expected.saturating_mul(distinct.len());
    }
    if status > 1 && expected != recs.len() {
        return Err(InputError::file(
            "merge",
            format!(
                "the parts hold {} points but the grid has {expected} (product of the distinct key values): points {}..{} are missing",
                recs.len(),
                recs.len(),
                expected.saturating_sub(1)
            ),
        )
        .into());
    }
    let rows: Vec<Vec<String>> = recs.into_iter().map(|r| r.1).collect();
    Ok(crate::io::csv_text(&header, &rows))
}

// ---------------------------------------------------------------------------------
// Heat map
// ---------------------------------------------------------------------------------

/// SVG heat map of `metric` from sweep CSV text over its first two key columns (further
/// keys: rows at their first value). With `spec`, the analytic stability boundary of
/// the reduced model (11) (Wob_crit(Omega), [`critical_wob`]) is drawn on top when the
/// two keys are `operation.wob` and `operation.speed_ref` (the equilibrium speed of a
/// speed-controlled loop is the reference; the overlay is the open-loop analysis, for
/// reference), or `operation.wob` and `controller.u` with an open-loop controller
/// (`controller_kind = "open-loop"`; the curve is (u(Omega, Wob_crit), Wob_crit), u the
/// input holding the equilibrium of speed Omega). Otherwise no overlay.
pub fn heat_map_from_csv(
    csv: &str,
    metric: &str,
    spec: Option<&ScenarioSpec>,
    controller_kind: Option<&str>,
) -> Result<String, InputError> {
    let mut rd = csv::ReaderBuilder::new().has_headers(true).from_reader(csv.as_bytes());
    let header: Vec<String> =
        rd.headers().map_err(|e| InputError::file("sweep CSV", e.to_string()))?.iter().map(str::to_string).collect();
    let status =
        header.iter().position(|c| c == "status").ok_or_else(|| InputError::file("sweep CSV", "no `status` column"))?;
    let keys: Vec<String> = header[1..status].to_vec();
    let mcol = header
        .iter()
        .position(|c| c == metric)
        .filter(|&c| c > status && header[c] != "error" && header[c] != "scenario" && header[c] != "controller")
        .ok_or_else(|| {
            InputError::key(
                "--metric",
                metric,
                format!(
                    "not a metric column of this sweep; choose one of: {}",
                    header[status + 1..header.len().saturating_sub(1)].join(", ")
                ),
            )
        })?;
    if keys.is_empty() {
        return Err(InputError::file("sweep CSV", "no grid key columns"));
    }
    let recs: Vec<Vec<String>> =
        rd.records().filter_map(|r| r.ok()).map(|r| r.iter().map(str::to_string).collect()).collect();
    let num = |s: &str| -> f64 {
        match s {
            "true" => 1.0,
            "false" => 0.0,
            _ => s.parse::<f64>().unwrap_or(f64::NAN),
        }
    };
    // Distinct values of the first two keys; other keys at their smallest value.
    let distinct = |c: usize| -> Vec<f64> {
        let mut v: Vec<f64> = recs.iter().map(|r| num(&r[c])).filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    let xs = distinct(1);
    let ys = if keys.len() >= 2 { distinct(2) } else { vec![0.0] };
    let fixed: Vec<(usize, f64)> = (3..status).map(|c| (c, distinct(c).first().copied().unwrap_or(f64::NAN))).collect();
    let mut z = vec![f64::NAN; xs.len() * ys.len()];
    // A finished run whose metric is not finite (ssi of a bit stuck for the whole
    // window, speed_ratio of a bit that sticks) is +∞ (its own colour), not "failed".
    let stuck_col = header.iter().position(|c| c == "stick_fraction");
    let (mut failed, mut undefined, mut stuck) = (0usize, 0usize, 0usize);
    for r in &recs {
        if fixed.iter().any(|&(c, v)| num(&r[c]) != v) {
            continue;
        }
        let xi = xs.binary_search_by(|a| a.total_cmp(&num(&r[1])));
        let yi = if keys.len() >= 2 { ys.binary_search_by(|a| a.total_cmp(&num(&r[2]))) } else { Ok(0) };
        if let (Ok(xi), Ok(yi)) = (xi, yi) {
            let v = num(&r[mcol]);
            z[yi * xs.len() + xi] = if r[status] != "ok" {
                failed += 1;
                f64::NAN
            } else if v.is_finite() {
                v
            } else {
                undefined += 1;
                stuck += usize::from(stuck_col.is_some_and(|c| num(&r[c]) >= 1.0 - 1e-9));
                f64::INFINITY
            };
        }
    }
    if xs.is_empty() || ys.is_empty() {
        return Err(InputError::file("sweep CSV", "no rows"));
    }
    let half = |v: &[f64]| if v.len() > 1 { 0.5 * (v[v.len() - 1] - v[0]) / (v.len() - 1) as f64 } else { 0.5 };
    let xr = (xs[0] - half(&xs), xs[xs.len() - 1] + half(&xs));
    let yr = (ys[0] - half(&ys), ys[ys.len() - 1] + half(&ys));
    let scen = recs
        .first()
        .and_then(|r| header.iter().position(|c| c == "scenario").map(|c| r[c].clone()))
        .unwrap_or_default();
    let mut subtitle = format!("{} x {} points", xs.len(), ys.len());
    for (c, v) in &fixed {
        let _ = write!(subtitle, ", {} = {}", header[*c], fmt_num(*v));
    }
    let mut overlay = Vec::new();
    if let (Some(spec), true) = (spec, keys.len() >= 2) {
        if let Some(pts) = boundary_overlay(spec, &keys[0], &keys[1], controller_kind, xr, yr) {
            overlay.push(Series::line("", pts.clone()).color((255, 255, 255)).width(4));
            overlay.push(
                Series::line(
                    "analytic boundary Wob_crit(Omega) of the slip equilibrium, model (11), corrected (16)-(17)",
                    pts,
                )
                .width(2)
                .dashed(),
            );
        }
    }
    let map = HeatMap {
        title: format!("{metric} over {} ({scen})", keys[..keys.len().min(2)].join(" x ")),
        subtitle,
        x_label: keys[0].clone(),
        y_label: if keys.len() >= 2 { keys[1].clone() } else { String::new() },
        grid: HeatGrid { x: xs, y: ys, values: z, value_label: metric.to_string(), range: None, classes: vec![] },
        overlay,
        notes: {
            let mut notes = Vec::new();
            if undefined > 0 {
                let why = if stuck > 0 {
                    format!(", {stuck} of them with the bit stuck for the whole window (a verdict, not a failure)")
                } else {
                    String::new()
                };
                notes.push(format!("pink: {metric} undefined on a finished run ({undefined} points{why})"));
            }
            if failed > 0 {
                notes.push(format!("grey: failed or not applicable run ({failed} points)"));
            }
            notes
        },
        size: (900, 640),
    };
    heat_map_svg(&map).map_err(|e| InputError::file("sweep CSV", format!("heat map of `{metric}`: {e}")))
}

/// The analytic overlay (in plot coordinates), if the keys allow one.
fn boundary_overlay(
    spec: &ScenarioSpec,
    kx: &str,
    ky: &str,
    controller_kind: Option<&str>,
    xr: (f64, f64),
    yr: (f64, f64),
) -> Option<Vec<(f64, f64)>> {
    let (p, rot, bit) = (&spec.plant, &spec.rotary, &spec.bit);
    let wob_is_y = ky == "operation.wob";
    let other = if wob_is_y {
        kx
    } else if kx == "operation.wob" {
        ky
    } else {
        return None;
    };
    let or = if wob_is_y { xr } else { yr };
    let pts: Vec<(f64, f64)> = match other {
        "operation.speed_ref" => {
            let lo = or.0.max(1e-9);
            (0..=400)
                .map(|i| {
                    let om = lo + (or.1 - lo) * i as f64 / 400.0;
                    (om, critical_wob(p, rot, bit, om).critical.unwrap_or(f64::NAN))
                })
                .collect()
        }
        "controller.u" if controller_kind == Some("open-loop") => (0..=2000)
            .map(|i| {
                let om = 1e-3 * 10f64.powf(6.0 * i as f64 / 2000.0);
                match critical_wob(p, rot, bit, om).critical {
                    Some(w) if w > 0.0 => {
                        let u = SlipModel::new(p, rot, &bit.at_wob(w)).holding_input(om);
                        (u, w)
                    }
                    _ => (f64::NAN, f64::NAN),
                }
            })
            .collect(),
        _ => return None,
    };
    let pts: Vec<(f64, f64)> = if wob_is_y { pts } else { pts.into_iter().map(|(a, b)| (b, a)).collect() };
    // Only when some of the curve is inside the plot.
    let inside = |(x, y): &(f64, f64)| *x >= xr.0 && *x <= xr.1 && *y >= yr.0 && *y <= yr.1;
    pts.iter().any(inside).then_some(pts)
}
