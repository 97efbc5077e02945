//! Rendering of a [`BenchReport`]: the ranking, `benchmark.md` and its SVG plots
//! (the verdict map and one small-multiples speed figure per scenario).
//!
//! # Ranking (within a scenario)
//! Finished runs first, then n/a, then failed rows. Among finished runs: suppressing
//! controllers ([`Verdict::Suppressed`]) first; among those, the ones that track the
//! speed set-point within [`TRACKING_TOL`] (|tracking_error| <= 1e-3, i.e. mean bit
//! speed within 0.1% of `speed_ref`) before those that do not (no set-point: every
//! row tracks); then, suppressing or not, rows within [`OFF_SETPOINT_TOL`] (10%) before
//! rows further off (this matters among the rows that do not suppress: ssi divides by the mean bit
//! speed, so a controller that runs the string at several times its set-point gets a
//! small ssi and must not rank first by it); then smaller ssi; then smaller
//! energy_per_rad (missing or non-finite last); then controller name. Energy is only
//! compared at equal tracking: a controller that runs slow dissipates less and must
//! not win by it.

use std::cmp::Ordering;
use std::path::{Path, PathBuf};

use super::bench::{BenchReport, BenchRow};
use super::verdict::Verdict;
use super::write_atomic;
use crate::engine::Status;
use crate::metrics::SUPPRESSION_SSI;
use crate::plot::{self, CategoryGrid, Cell, Panel, Series, SmallMultiples};

/// Tracking tolerance of the ranking: |tracking_error| <= 1e-3 (0.1% of the set-point).
pub const TRACKING_TOL: f64 = 1e-3;

/// Tracking beyond which a row counts as off its set-point in the ranking: |tracking_error| > 0.1 (10%).
pub const OFF_SETPOINT_TOL: f64 = 0.1;

/// File name of the verdict map (scenarios x controllers), relative to the output directory.
pub const VERDICT_MAP_NAME: &str = "plots/bench-verdicts.svg";

/// The verdict of a row: from the metrics of a finished run, else n/a or failed.
pub fn row_verdict(r: &BenchRow) -> Verdict {
    Verdict::of_status(&r.outcome)
}

/// True when a row tracks its set-point within [`TRACKING_TOL`] (or there is none).
fn tracks(r: &BenchRow) -> bool {
    r.summary().is_some_and(|s| s.metrics.tracking_error.is_none_or(|e| e.abs() <= TRACKING_TOL))
}

/// Tracking class of a finished row: 0 within [`TRACKING_TOL`], 1 within [`OFF_SETPOINT_TOL`], 2 beyond.
fn tracking_class(r: &BenchRow) -> u8 {
    match r.summary().and_then(|s| s.metrics.tracking_error).map(f64::abs) {
        None => 0,
        Some(e) if e <= TRACKING_TOL => 0,
        Some(e) if e <= OFF_SETPOINT_TOL => 1,
        Some(_) => 2,
    }
}

/// The ranking order of the module docs.
pub fn rank_cmp(a: &BenchRow, b: &BenchRow) -> Ordering {
    let finite = |x: f64| if x.is_finite() { x } else { f64::INFINITY };
    let key = |r: &BenchRow| {
        let class = match r.outcome {
            Status::Ok(_) => 0u8,
            Status::NotApplicable(_) => 1,
            Status::Failed(_) => 2,
        };
        let sup = r.suppressed();
        match r.summary() {
            Some(s) => (
                class,
                !sup,
                // Suppressing rows: 0.1% / 10% / beyond; the others: only the 10% split
                // (a stick-slip row's mean speed is rarely within 0.1%, and when it is,
                // that must not outrank a lower ssi).
                if sup { tracking_class(r) } else { u8::from(tracking_class(r) == 2) },
                finite(s.metrics.ssi),
                s.metrics.energy_per_rad.map(finite).unwrap_or(f64::INFINITY),
            ),
            None => (class, true, 2, f64::INFINITY, f64::INFINITY),
        }
    };
    let (ka, kb) = (key(a), key(b));
    ka.0.cmp(&kb.0)
        .then(ka.1.cmp(&kb.1))
        .then(ka.2.cmp(&kb.2))
        .then(ka.3.total_cmp(&kb.3))
        .then(ka.4.total_cmp(&kb.4))
        .then(a.controller.cmp(&b.controller))
}

/// The rows of `scenario`, ranked (see the module docs).
pub fn ranked<'a>(report: &'a BenchReport, scenario: &str) -> Vec<&'a BenchRow> {
    let mut rows: Vec<&BenchRow> = report.rows.iter().filter(|r| r.scenario == scenario).collect();
    rows.sort_by(|a, b| rank_cmp(a, b));
    rows
}

/// The first-ranked finished row of `scenario`, if any.
fn first(report: &BenchReport, scenario: &str) -> Option<String> {
    ranked(report, scenario).first().filter(|r| r.summary().is_some()).map(|r| r.controller.clone())
}

/// A number for the tables: `digits` decimals; `∞` for +∞, `–` for other non-finite values.
pub(crate) fn num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else if x > 0.0 {
        "∞".into()
    } else {
        "–".into()
    }
}

/// A tracking error (dimensionless) in % with sign and 3 decimals; `–` without a set-point.
pub(crate) fn percent(e: Option<f64>) -> String {
    e.map(|e| format!("{:+.3}", 100.0 * e)).unwrap_or_else(|| "–".into())
}

/// Text made safe for a Markdown table cell.
pub(crate) fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// File name of a scenario's speed plot, relative to the output directory.
pub fn speeds_plot_name(scenario: &str) -> String {
    format!("plots/bench-speeds-{}.svg", plot::file_safe(scenario))
}

/// Wins per controller, sorted by scenarios suppressed, then ranked first, then name.
fn wins_table(report: &BenchReport, s: &mut String) {
    let firsts: Vec<String> = report.scenarios.iter().filter_map(|n| first(report, n)).collect();
    let mut lines: Vec<(usize, usize, &String, String)> = report
        .controllers
        .iter()
        .map(|c| {
            let mine: Vec<&BenchRow> = report.rows.iter().filter(|r| &r.controller == c).collect();
            let count = |v: Verdict| mine.iter().filter(|r| row_verdict(r) == v).count();
            let sup = count(Verdict::Suppressed);
            let fst = firsts.iter().filter(|f| *f == c).count();
            let ok = mine.iter().filter(|r| r.summary().is_some()).count();
            let line = format!(
                "| {} | {sup} | {fst} | {} | {} | {} | {} | {} | {ok} | {} | {} |",
                md_cell(c),
                count(Verdict::Oscillation),
                count(Verdict::Backspin),
                count(Verdict::StickSlip),
                count(Verdict::Stuck),
                mine.iter().filter(|r| r.suppressed() && !tracks(r)).count(),
                count(Verdict::NotApplicable),
                count(Verdict::Failed),
            );
            (sup, fst, c, line)
        })
        .collect();
    lines.sort_by(|a, b| b.0.cmp(&a.0).then(b.1.cmp(&a.1)).then(a.2.cmp(b.2)));
    out!(
        s,
        "| controller | suppressed | ranked first | oscillation | backspin | stick-slip | stuck | suppressed off set-point | runs ok | n/a | failed |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    lines.iter().for_each(|l| out!(s, "{}", l.3));
}

/// `benchmark.md`. Layout: the verdict map (scenarios x controllers, colour =
/// verdict, text = ssi) first; the wins table; the conventions; one section per
/// scenario with its ranked table (verdict, ssi, tracking error, ...), the line naming
/// the controllers that suppress stick-slip (or saying none does) and its speed
/// figure; the cost section. The update-time columns and the wall-time lines vary run
/// to run; everything else is deterministic.
pub fn benchmark_md(report: &BenchReport) -> String {
    let mut s = String::new();
    out!(
        s,
        "# Benchmark: every controller on every scenario\n\n\
         ![verdict of every controller (columns) on every scenario (rows); cell text: ssi, ★ ranked first]({VERDICT_MAP_NAME})\n\n\
         ## Wins\n"
    );
    wins_table(report, &mut s);
    out!(
        s,
        "\nGenerated by `stickslip bench`: {} scenarios x {} controllers. Timing columns vary run to run \
         (update time, µs, and the wall-time lines); everything else is deterministic and identical for any `--jobs`.\n",
        report.scenarios.len(),
        report.controllers.len()
    );
    out!(
        s,
        "Conventions, over the scenario's metrics window: ssi = (max w_b − min w_b) / (2·mean w_b) (the industry \
         stick-slip index; some codes use (max − min)/mean, twice this value). Verdicts: **suppressed** = the bit \
         never sticks and ssi ≤ {SUPPRESSION_SSI}; **oscillation** = the bit never sticks or turns back but ssi > {SUPPRESSION_SSI}; \
         **backspin** = the bit never sticks but turns backwards (min w_b < 0); \
         **stick-slip** = the bit sticks during part of the window; **stuck** = the bit is stuck for the whole window \
         (string at rest); **n/a** = the scenario lacks a signal or actuator the controller needs; **failed** = the run \
         stopped with an error. tracking error = (mean w_b − speed_ref)/speed_ref, in %. Ranking: suppressing \
         controllers first; among them those tracking the set-point within 0.1% (|tracking error| ≤ 0.1%) before \
         those that do not; then rows within 10% of the set-point before rows further off (ssi divides by the mean \
         speed: running the string fast is not suppression); then by ssi; then by energy_per_rad (energy is only compared at equal tracking: running \
         slow is not efficiency). speed_ratio = max w_b / min w_b (∞ when the bit sticks). Units: rad/s, N·m, J/rad."
    );
    for name in &report.scenarios {
        scenario_section(report, name, &mut s);
    }
    out!(
        s,
        "\n## Cost\n\n\
         Controller update times (`update_time_median_us`, `_p99_us`, `_max_us`) are the CPU time of the \
         loop's thread around each `update` call (`CLOCK_THREAD_CPUTIME_ID`, about 0.1 µs resolution; the \
         clock reads themselves cost about 0.2 µs, the floor of the trivial laws), so preemption by other \
         processes does not enter them; they still vary slightly run to run. Wall time is kept for the \
         simulation as a whole (`wall_seconds`).\n"
    );
    let sum: f64 = report.rows.iter().filter_map(|r| r.summary().map(|x| x.wall_seconds)).sum();
    out!(
        s,
        "Total wall time: {:.3} s for {} runs on {} threads (sum of simulation times {:.3} s).\n",
        report.wall_seconds,
        report.rows.len(),
        report.jobs,
        sum
    );
    match report.slowest() {
        Some((sc, c, w)) => out!(s, "Slowest pair (wall time): {sc} x {c}, {w:.3} s."),
        None => out!(s, "Slowest pair (wall time): none (no run finished)."),
    }
    s
}

fn scenario_section(report: &BenchReport, name: &str, s: &mut String) {
    out!(
        s,
        "\n## {name}\n\n\
         | # | controller | verdict | ssi | tracking error (%) | stick_fraction | speed_ratio | bit speed mean (rad/s) | energy_per_rad (J/rad) | torque rms (N·m) | at torque limit (s) | update median (µs) | update max (µs) | fallbacks |\n\
         |---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    let rows = ranked(report, name);
    for (rank, r) in rows.iter().enumerate() {
        let c = md_cell(&r.controller);
        match &r.outcome {
            Status::Ok(x) => {
                let m = &x.metrics;
                out!(
                    s,
                    "| {} | {c} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    rank + 1,
                    Verdict::of(m).label(),
                    num(m.ssi, 4),
                    percent(m.tracking_error),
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
            Status::NotApplicable(why) | Status::Failed(why) => {
                out!(s, "| – | {c} | {}: {} | | | | | | | | | | | |", row_verdict(r).label(), md_cell(why));
            }
        }
    }
    let winners: Vec<&str> = rows.iter().filter(|r| r.suppressed()).map(|r| r.controller.as_str()).collect();
    if winners.is_empty() {
        out!(s, "\nNo controller suppresses stick-slip here.\n");
    } else {
        out!(s, "\nSuppress stick-slip here: {}.\n", winners.join(", "));
    }
    out!(
        s,
        "![bit (solid) and surface (dashed) speed per controller, metrics window shaded, {name}]({})",
        speeds_plot_name(name)
    );
}

// ---------------------------------------------------------------------------------
// Plots.

/// Text of a verdict-map cell: the ssi of a finished run (★: ranked first), else
/// `n/a` / `failed`.
fn cell_text(r: &BenchRow, is_first: bool) -> String {
    let Some(x) = r.summary() else { return row_verdict(r).label().to_string() };
    let v = match x.metrics.ssi {
        ssi if !ssi.is_finite() => "∞".to_string(),
        ssi if ssi < 10.0 => format!("{ssi:.3}"),
        ssi => format!("{ssi:.0}"),
    };
    if is_first {
        format!("★ {v}")
    } else {
        v
    }
}

/// The verdict map: scenarios (rows) x controllers (columns), colour = verdict.
pub fn verdict_map(report: &BenchReport) -> CategoryGrid {
    let mut cells = Vec::with_capacity(report.scenarios.len() * report.controllers.len());
    for sc in &report.scenarios {
        let best = first(report, sc);
        for c in &report.controllers {
            let row = report.rows.iter().find(|r| &r.scenario == sc && &r.controller == c);
            cells.push(match row {
                // The classes are `Verdict::ALL`, in declaration order.
                Some(r) => Cell { class: row_verdict(r) as usize, text: cell_text(r, best.as_deref() == Some(c)) },
                None => Cell { class: usize::MAX, text: String::new() },
            });
        }
    }
    CategoryGrid {
        title: "Verdict per scenario and controller".into(),
        subtitle: format!(
            "cell text: ssi = (max − min)/(2·mean) of the bit speed over the metrics window; suppressed = no sticking and ssi ≤ {SUPPRESSION_SSI}; ★ ranked first"
        ),
        rows: report.scenarios.clone(),
        columns: report.controllers.clone(),
        cells,
        classes: Verdict::ALL.iter().map(|v| (v.label().to_string(), v.color())).collect(),
    }
}

/// One scenario's speeds as small multiples: a panel per controller that ran
/// (matrix order), all on the same axes, bit speed solid, surface speed dashed, the
/// metrics window shaded; failed rows get an empty panel with the start of the error;
/// n/a rows are listed in the footer. `None` when no run of the scenario finished.
pub fn speed_panels(report: &BenchReport, scenario: &str) -> Option<SmallMultiples> {
    let (bit, surface) = (plot::palette(0), plot::palette(1));
    let mut panels = Vec::new();
    let mut na = Vec::new();
    for c in &report.controllers {
        let Some(r) = report.rows.iter().find(|r| r.scenario == scenario && &r.controller == c) else { continue };
        let v = row_verdict(r);
        match (&r.trace, &r.outcome) {
            (Some(tr), Status::Ok(x)) => {
                panels.push(Panel {
                    title: format!("{c}: {v}, ssi {}", num(x.metrics.ssi, 3)),
                    series: vec![
                        Series::line("", plot::xy(&tr.t, &tr.w_r)).color(surface).dashed(),
                        Series::line("", plot::xy(&tr.t, &tr.w_b)).color(bit),
                    ],
                    shade: tr.window,
                    note: String::new(),
                });
            }
            (_, Status::NotApplicable(_)) => na.push(c.as_str()),
            (_, outcome) => {
                let why = if let Status::Failed(why) = outcome { why.as_str() } else { "no trace" };
                let short: String = why.chars().take(44).collect();
                let ell = if why.chars().count() > 44 { "…" } else { "" };
                panels.push(Panel {
                    title: format!("{c}: {v}"),
                    series: Vec::new(),
                    shade: None,
                    note: format!("{short}{ell}"),
                });
            }
        }
    }
    if !panels.iter().any(|p| !p.series.is_empty()) {
        return None;
    }
    let columns = if panels.len() <= 4 { panels.len().clamp(1, 2) } else { 3 };
    Some(SmallMultiples {
        title: format!("{scenario}: bit and surface speed per controller (same axes)"),
        x_label: "time (s)".into(),
        y_label: "speed (rad/s)".into(),
        panels,
        columns,
        legend: vec![
            Series::line("bit speed w_b (solid)", Vec::new()).color(bit),
            Series::line("surface speed w_r (dashed)", Vec::new()).color(surface).dashed(),
        ],
        shade_label: "metrics window".into(),
        footer: if na.is_empty() { String::new() } else { format!("not run here (n/a): {}", na.join(", ")) },
        width: 1200,
        panel_height: 220,
    })
}

/// Writes the plots: the verdict map ([`VERDICT_MAP_NAME`]) and, per scenario with a
/// finished run, its speed small multiples ([`speeds_plot_name`]). Returns the paths.
pub fn write_plots(report: &BenchReport, out: &Path) -> Result<Vec<PathBuf>, crate::error::Error> {
    let mut files = Vec::new();
    let p = out.join(VERDICT_MAP_NAME);
    write_atomic(&p, plot::category_grid_svg(&verdict_map(report))?.as_bytes())?;
    files.push(p);
    for name in &report.scenarios {
        let Some(sm) = speed_panels(report, name) else { continue };
        let p = out.join(speeds_plot_name(name));
        write_atomic(&p, plot::small_multiples_svg(&sm)?.as_bytes())?;
        files.push(p);
    }
    Ok(files)
}
