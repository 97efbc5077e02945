//! The benchmark's SVG plots: the verdict map (scenarios x controllers) and one
//! small-multiples speed figure per scenario.

use std::path::{Path, PathBuf};

use super::format::num;
use super::matrix::{BenchReport, BenchRow};
use super::ranking::{first, row_verdict};
use super::verdict::Verdict;
use crate::engine::Status;
use crate::io::write_atomic;
use crate::metrics::SUPPRESSION_SSI;
use crate::plot::{self, CategoryGrid, Cell, Panel, Series, SmallMultiples};

/// File name of the verdict map (scenarios x controllers), relative to the output directory.
pub const VERDICT_MAP_NAME: &str = "plots/bench-verdicts.svg";

/// File name of a scenario's speed plot, relative to the output directory.
pub fn speeds_plot_name(scenario: &str) -> String {
    format!("plots/bench-speeds-{}.svg", plot::file_safe(scenario))
}

/// Text of a verdict-map cell: the ssi of a finished run (★: ranked first), else
/// `n/a` / `failed`.
fn cell_text(r: &BenchRow, is_first: bool) -> String {
    let Some(x) = r.summary() else { return row_verdict(r).label().to_string() };
    // Three decimals at any size, as in the speed panels' titles.
    let v = num(x.metrics.ssi, 3);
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
