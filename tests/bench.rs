//! The benchmark runner: determinism across job counts, the contract keys of
//! benchmark.json, n/a rows, the Markdown layout, and well-formed SVG plots.

use std::path::{Path, PathBuf};

mod common;

use serde_json::Value;
use stickslip::control::ControllerSpec;
use stickslip::error::Error;
use stickslip::input::controller_from_toml_str;
use stickslip::plot::{self, HeatGrid, HeatMap, Series};
use stickslip::report::bench::{self, bench, BenchConfig};
use stickslip::report::bench::{BenchReport, BenchRow, Outcome, VERDICT_MAP_NAME};
use stickslip::report::verdict::Verdict;

#[allow(non_snake_case)]
fn TIMING_KEYS() -> Vec<&'static str> {
    stickslip::engine::columns::timing_names().collect()
}
use stickslip::sim::Trace;

/// The lab's plant and friction and the open loop u = 7.4 (each scenario writes its own
/// name, `[sim]` and `[operation]` before it).
const LAB: &str = concat!(common::lab_tables!(), "[controller]\nkind = \"open-loop\"\nu = 7.4\n");

/// A controller kind whose minimal file (`kind = "..."` alone) parses and needs a
/// signal the bare scenario lacks (speed reference or downhole sensor), not the WOB
/// actuator (which neither scenario has). The registry has several (pid, soft-torque,
/// ...): finding none means `requires()` or the registry is broken, and fails.
fn demanding_kind() -> &'static str {
    let found = ControllerSpec::KINDS.iter().copied().find(|k| {
        controller_from_toml_str(&format!("kind = \"{k}\"\n"), "probe.toml")
            .map(|s| {
                let r = s.requires();
                (r.speed_ref || r.bit_speed) && !r.wob_actuator
            })
            .unwrap_or(false)
    });
    found.unwrap_or_else(|| {
        panic!("no kind in {:?} needs a speed reference or a bit-speed sensor", ControllerSpec::KINDS)
    })
}

/// Two small scenarios and three controllers in `dir` (two open-loop, one demanding).
fn inputs(dir: &Path) -> (PathBuf, PathBuf, &'static str) {
    let sd = dir.join("scenarios");
    let cd = dir.join("controllers");
    std::fs::create_dir_all(&sd).unwrap();
    std::fs::create_dir_all(&cd).unwrap();
    // Bare: no speed reference, no downhole sensor.
    std::fs::write(
        sd.join("a-bare.toml"),
        format!(
            "name = \"bare\"\n[sim]\nduration = 12.0\nsample_time = 0.01\nwindow = [6.0, 12.0]\n[operation]\nwob = 100.0\n{LAB}"
        ),
    )
    .unwrap();
    // Instrumented: speed reference and a downhole bit-speed sensor with a delay.
    std::fs::write(
        sd.join("b-instrumented.toml"),
        format!(
            "name = \"instrumented\"\n[sim]\nduration = 10.0\nsample_time = 0.01\nwindow = [5.0, 10.0]\n\
             [operation]\nwob = 100.0\nspeed_ref = 5.0\n[sensors]\nbit_speed = {{ delay = 0.5, noise_std = 0.01 }}\nseed = 3\n{LAB}"
        ),
    )
    .unwrap();
    std::fs::write(cd.join("ol-7.4.toml"), "kind = \"open-loop\"\nu = 7.4\n").unwrap();
    std::fs::write(cd.join("ol-9.toml"), "kind = \"open-loop\"\nu = 9.0\n").unwrap();
    let demanding = demanding_kind();
    std::fs::write(cd.join("needs.toml"), format!("kind = \"{demanding}\"\n")).unwrap();
    (sd, cd, demanding)
}

fn cfg(sd: &Path, cd: &Path, out: &Path, jobs: usize) -> BenchConfig {
    BenchConfig {
        scenarios: vec![sd.to_path_buf()],
        controllers: vec![cd.to_path_buf()],
        out: out.to_path_buf(),
        jobs: Some(jobs),
    }
}

fn masked_json(path: &Path) -> Value {
    let mut j: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    for row in j["rows"].as_array_mut().unwrap() {
        for k in TIMING_KEYS() {
            row[k] = Value::Null;
        }
    }
    j
}

fn masked_csv(path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let mask: Vec<bool> = header.iter().map(|h| TIMING_KEYS().contains(&h.as_str())).collect();
    let mut out = vec![header];
    for rec in r.records() {
        let rec = rec.unwrap();
        out.push(rec.iter().zip(&mask).map(|(v, m)| if *m { String::new() } else { v.to_string() }).collect());
    }
    out
}

/// The Markdown with the update-time columns and the wall-time lines blanked.
fn masked_md(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let mut timing_cols: Vec<usize> = Vec::new();
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with("| # |") {
            timing_cols = line.split('|').enumerate().filter(|(_, c)| c.contains("µs")).map(|(i, _)| i).collect();
        }
        let masked = if line.contains("wall time") {
            "<wall time>".to_string()
        } else if line.starts_with('|') && !timing_cols.is_empty() {
            line.split('|')
                .enumerate()
                .map(|(i, c)| if timing_cols.contains(&i) { " t " } else { c })
                .collect::<Vec<_>>()
                .join("|")
        } else {
            line.to_string()
        };
        out.push_str(&masked);
        out.push('\n');
    }
    out
}

#[test]
fn bench_outputs_are_identical_for_one_and_two_jobs() {
    let dir = common::tmpdir("jobs");
    let (sd, cd, _) = inputs(&dir);
    let (o1, o2) = (dir.join("out1"), dir.join("out2"));
    let r1 = bench(&cfg(&sd, &cd, &o1, 1)).unwrap();
    let r2 = bench(&cfg(&sd, &cd, &o2, 2)).unwrap();
    assert_eq!(r1.jobs, 1);
    assert_eq!(r2.jobs, 2);
    // + 1: the baseline row (each scenario's own [controller]).
    let n_ctrl = 4;
    assert_eq!(r1.rows.len(), 2 * n_ctrl);

    assert_eq!(masked_json(&o1.join("benchmark.json")), masked_json(&o2.join("benchmark.json")));
    assert_eq!(masked_csv(&o1.join("benchmark.csv")), masked_csv(&o2.join("benchmark.csv")));
    assert_eq!(masked_md(&o1.join("benchmark.md")), masked_md(&o2.join("benchmark.md")));
    // And the masking is not hiding everything: the physics columns are there.
    assert!(masked_md(&o1.join("benchmark.md")).contains("stick-slip"));
    // The plots do not depend on timing at all.
    for f in [VERDICT_MAP_NAME, "plots/bench-speeds-bare.svg", "plots/bench-speeds-instrumented.svg"] {
        assert_eq!(std::fs::read(o1.join(f)).unwrap(), std::fs::read(o2.join(f)).unwrap(), "{f}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn benchmark_json_has_contract_keys_and_matrix_order() {
    let dir = common::tmpdir("keys");
    let (sd, cd, _) = inputs(&dir);
    let out = dir.join("out");
    bench(&cfg(&sd, &cd, &out, 2)).unwrap();
    let j: Value = serde_json::from_str(&std::fs::read_to_string(out.join("benchmark.json")).unwrap()).unwrap();
    let rows = j["rows"].as_array().unwrap();
    let need = [
        "scenario",
        "controller",
        "status",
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
        "torque_peak",
        "torque_rms",
        "mode_switches",
        "update_time_median_us",
        "update_time_max_us",
        "fallbacks",
    ];
    for row in rows {
        for k in need {
            assert!(row.get(k).is_some(), "row lacks {k}: {row}");
        }
    }
    // Matrix order: scenarios by file, then controllers by file.
    let order: Vec<(String, String)> = rows
        .iter()
        .map(|r| (r["scenario"].as_str().unwrap().to_string(), r["controller"].as_str().unwrap().to_string()))
        .collect();
    let ctrls = ["baseline", "needs", "ol-7.4", "ol-9"];
    let want: Vec<(String, String)> = ["bare", "instrumented"]
        .iter()
        .flat_map(|s| ctrls.iter().map(move |c| (s.to_string(), c.to_string())))
        .collect();
    assert_eq!(order, want);
    // Open loop at 7.4 N·m sticks (Fig. 3 (2)): speed_ratio is null, status ok.
    let r = rows.iter().find(|r| r["scenario"] == "bare" && r["controller"] == "ol-7.4").unwrap();
    assert_eq!(r["status"], "ok");
    assert_eq!(r["bit_sticks"], true);
    assert!(r["speed_ratio"].is_null());
    assert_eq!(r["suppressed"], false);
    // CSV: same rows, same columns (header = JSON keys in order).
    let mut rd = csv::Reader::from_path(out.join("benchmark.csv")).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    let json_keys: Vec<String> = rows[0].as_object().unwrap().keys().cloned().collect();
    let mut h_sorted = header.clone();
    h_sorted.sort();
    let mut j_sorted = json_keys.clone();
    j_sorted.sort();
    assert_eq!(h_sorted, j_sorted);
    assert_eq!(rd.records().count(), rows.len());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unmet_requirements_give_na_rows_not_errors() {
    let dir = common::tmpdir("na");
    let (sd, cd, kind) = inputs(&dir);
    let out = dir.join("out");
    let rep = bench(&cfg(&sd, &cd, &out, 2)).unwrap();
    let row = rep.rows.iter().find(|r| r.scenario == "bare" && r.controller == "needs").unwrap();
    assert_eq!(row.outcome.status(), "n/a", "{kind} on a bare scenario");
    // Not n/a across the board: the instrumented scenario has what it needs.
    let row = rep.rows.iter().find(|r| r.scenario == "instrumented" && r.controller == "needs").unwrap();
    assert_eq!(row.outcome.status(), "ok", "{kind} on the instrumented scenario");
    let j: Value = serde_json::from_str(&std::fs::read_to_string(out.join("benchmark.json")).unwrap()).unwrap();
    let r =
        j["rows"].as_array().unwrap().iter().find(|r| r["scenario"] == "bare" && r["controller"] == "needs").unwrap();
    assert_eq!(r["status"], "n/a");
    assert!(r["reason"].as_str().unwrap().contains(kind), "{r}");
    assert!(r["ssi"].is_null());
    assert_eq!(r["suppressed"], false);
    let md = std::fs::read_to_string(out.join("benchmark.md")).unwrap();
    // n/a rows are one list per scenario (issue 21, item 7), not table rows.
    assert!(md.contains("Not run here (n/a): needs ("), "{md}");
    assert!(!md.contains("| needs | n/a"), "{md}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn markdown_has_one_ranked_table_per_scenario_and_the_summary() {
    let dir = common::tmpdir("md");
    let (sd, cd, _) = inputs(&dir);
    let out = dir.join("out");
    let rep = bench(&cfg(&sd, &cd, &out, 2)).unwrap();
    let md = std::fs::read_to_string(out.join("benchmark.md")).unwrap();
    // The page opens with the verdict map, then the wins table, then the scenarios.
    let first_content = md.lines().skip(1).find(|l| !l.trim().is_empty()).unwrap();
    assert!(
        first_content.starts_with("![") && first_content.ends_with(&format!("({VERDICT_MAP_NAME})")),
        "{first_content}"
    );
    let pos = |needle: &str| md.find(needle).unwrap_or_else(|| panic!("no {needle:?} in\n{md}"));
    assert!(pos("\n## Wins\n") < pos("\n## bare\n") && pos("\n## bare\n") < pos("\n## instrumented\n"));
    assert!(md.contains("Timing columns vary run to run"));
    assert_eq!(md.matches("\n| # | controller | verdict | ssi | tracking error (%) |").count(), 2);
    assert!(md.contains("(max w_b − min w_b) / (2·mean w_b)"));
    assert!(md.contains("Slowest pair"));
    // Each scenario says which controllers suppress stick-slip, or that none does.
    let verdict_lines = md
        .lines()
        .filter(|l| l.starts_with("Suppress stick-slip here: ") || *l == "No controller suppresses stick-slip here.")
        .count();
    assert_eq!(verdict_lines, 2);
    // Ranking: within each table, ok rows are ordered suppressed first, then by ssi
    // (no speed_ref in `bare`; in `instrumented` every suppressing row is compared on tracking first).
    for sc in &rep.scenarios {
        let ranked = bench::ranked(&rep, sc);
        let keys: Vec<(bool, bool, f64)> = ranked
            .iter()
            .filter_map(|r| r.summary())
            .map(|s| {
                let m = &s.metrics;
                let off = m.suppressed && m.tracking_error.is_some_and(|e| e.abs() > 1e-3 || e.is_nan());
                (!m.suppressed, off, if m.ssi.is_finite() { m.ssi } else { f64::INFINITY })
            })
            .collect();
        assert!(
            keys.windows(2).all(|w| w[0]
                .0
                .cmp(&w[1].0)
                .then(w[0].1.cmp(&w[1].1))
                .then(w[0].2.total_cmp(&w[1].2))
                .is_le()),
            "{keys:?}"
        );
        // n/a rows after every finished row.
        let first_na = ranked.iter().position(|r| r.summary().is_none()).unwrap_or(ranked.len());
        assert!(ranked[first_na..].iter().all(|r| r.summary().is_none()));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A finished row of `rep` re-labelled as a suppressing controller `name` with the
/// given tracking error, ssi and energy per radian.
fn suppressing(rep: &BenchReport, name: &str, tracking: Option<f64>, ssi: f64, e_rad: f64) -> BenchRow {
    let mut row = rep.rows.iter().find(|r| r.summary().is_some()).unwrap().clone();
    row.controller = name.to_string();
    if let Outcome::Ok(s) = &mut row.outcome {
        let m = &mut s.metrics;
        m.bit_sticks = false;
        m.stick_fraction = 0.0;
        m.ssi = ssi;
        m.suppressed = true;
        m.tracking_error = tracking;
        m.energy_per_rad = Some(e_rad);
    }
    row
}

#[test]
fn ranking_puts_tracking_before_ssi_and_energy() {
    let dir = common::tmpdir("rank");
    let (sd, cd, _) = inputs(&dir);
    let inputs = bench::load_inputs(&cfg(&sd, &cd, &dir.join("out"), 2)).unwrap();
    let rep = bench::run_matrix(&inputs, Some(2), &stickslip::engine::Silent).unwrap();
    // Tracking at 0.05% beats tracking at 0.5% although the latter has lower energy
    // (it runs slow) and a lower ssi.
    let close = suppressing(&rep, "close", Some(5e-4), 0.02, 4000.0);
    let slow = suppressing(&rep, "slow", Some(-5e-3), 0.01, 3900.0);
    assert_eq!(bench::rank_cmp(&close, &slow), std::cmp::Ordering::Less);
    // At equal tracking: ssi, then energy per radian.
    let close2 = suppressing(&rep, "close2", Some(-9e-4), 0.01, 4100.0);
    assert_eq!(bench::rank_cmp(&close2, &close), std::cmp::Ordering::Less);
    let close3 = suppressing(&rep, "close3", Some(1e-4), 0.01, 4050.0);
    assert_eq!(bench::rank_cmp(&close3, &close2), std::cmp::Ordering::Less);
    // A stick-slip row ranks after every suppressing one, whatever its energy.
    let mut sticking = suppressing(&rep, "sticking", Some(0.0), 0.5, 1.0);
    if let Outcome::Ok(s) = &mut sticking.outcome {
        s.metrics.bit_sticks = true;
        s.metrics.suppressed = false;
        s.metrics.stick_fraction = 0.2;
    }
    assert_eq!(bench::rank_cmp(&slow, &sticking), std::cmp::Ordering::Less);
    // Among rows that do not suppress, one that runs the string at 30x its set-point (a
    // small ssi only because ssi divides by the mean speed) ranks after one near it.
    let mut runaway = suppressing(&rep, "runaway", Some(29.0), 0.2, 9000.0);
    let mut near = suppressing(&rep, "near", Some(-0.05), 1.2, 4000.0);
    for r in [&mut runaway, &mut near] {
        if let Outcome::Ok(s) = &mut r.outcome {
            s.metrics.suppressed = false;
        }
    }
    assert_eq!(bench::rank_cmp(&near, &runaway), std::cmp::Ordering::Less);
    // ... but among rows that do not suppress, 0.1% tracking does not outrank a lower
    // ssi at 1% (only the 10% split applies there).
    let mut on_point = suppressing(&rep, "on-point", Some(5e-4), 1.7, 4000.0);
    let mut lower_ssi = suppressing(&rep, "lower-ssi", Some(1.1e-3), 1.4, 4000.0);
    for r in [&mut on_point, &mut lower_ssi] {
        if let Outcome::Ok(s) = &mut r.outcome {
            s.metrics.suppressed = false;
        }
    }
    assert_eq!(bench::rank_cmp(&lower_ssi, &on_point), std::cmp::Ordering::Less);
    let failed = BenchRow { outcome: Outcome::Failed("diverged".into()), trace: None, ..close.clone() };
    let na = BenchRow { outcome: Outcome::NotApplicable("no sensor".into()), trace: None, ..close.clone() };
    assert_eq!(bench::rank_cmp(&sticking, &na), std::cmp::Ordering::Less);
    assert_eq!(bench::rank_cmp(&na, &failed), std::cmp::Ordering::Less);
    // Through ranked() and the Markdown of a constructed report.
    let rows: Vec<BenchRow> = [&failed, &slow, &sticking, &close, &na]
        .iter()
        .enumerate()
        .map(|(k, r)| BenchRow { scenario: "s".into(), controller: format!("c{k}-{}", r.controller), ..(*r).clone() })
        .collect();
    let report = BenchReport {
        scenarios: vec!["s".into()],
        controllers: rows.iter().map(|r| r.controller.clone()).collect(),
        rows,
        wall_seconds: 0.0,
        jobs: 1,
        files: vec![],
        matched_top: Default::default(),
        reach: Default::default(),
    };
    let order: Vec<&str> = bench::ranked(&report, "s").iter().map(|r| r.controller.as_str()).collect();
    assert_eq!(order, ["c3-close", "c1-slow", "c2-sticking", "c4-close", "c0-close"]);
    let md = bench::benchmark_md(&report);
    let l = md.lines().find(|l| l.starts_with("| 1 | c3-close |")).expect(&md);
    assert!(l.contains("| suppressed | 0.0200 | +0.050 |"), "{l}");
    let l = md.lines().find(|l| l.starts_with("| 2 | c1-slow |")).unwrap();
    assert!(l.contains("| -0.500 |"), "{l}");
    assert!(md.contains("| – | c0-close | failed: diverged |"));
    // The verdict map: one cell per pair, ranked first starred.
    let grid = stickslip::report::bench_plots::verdict_map(&report);
    let texts: Vec<&str> = grid.cells.iter().map(|c| c.text.as_str()).collect();
    assert_eq!(texts, ["failed", "0.010", "0.500", "★ 0.020", "n/a"]);
    let classes: Vec<Verdict> = grid.cells.iter().map(|c| Verdict::ALL[c.class]).collect();
    assert_eq!(
        classes,
        [Verdict::Failed, Verdict::Suppressed, Verdict::StickSlip, Verdict::Suppressed, Verdict::NotApplicable]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

fn well_formed(svg: &str) {
    assert!(svg.trim_start().starts_with("<svg"), "{}", &svg[..svg.len().min(80)]);
    assert!(svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("<polyline") || svg.contains("<path"));
}

#[test]
fn bench_plots_are_well_formed_svg() {
    let dir = common::tmpdir("svg");
    let (sd, cd, _) = inputs(&dir);
    let out = dir.join("out");
    let rep = bench(&cfg(&sd, &cd, &out, 2)).unwrap();
    let svgs: Vec<&PathBuf> = rep.files.iter().filter(|f| f.extension().is_some_and(|x| x == "svg")).collect();
    assert_eq!(svgs.len(), 3, "{svgs:?}");
    for f in svgs {
        let s = std::fs::read_to_string(f).unwrap();
        if f.ends_with(VERDICT_MAP_NAME) {
            assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"));
        } else {
            well_formed(&s);
        }
    }
    let speeds = std::fs::read_to_string(out.join("plots/bench-speeds-bare.svg")).unwrap();
    assert!(speeds.contains("stroke-dasharray"), "surface speed is dashed");
    assert!(speeds.contains("ol-7.4: stick-slip") && speeds.contains("time (s)") && speeds.contains("rad/s"));
    assert!(speeds.contains("metrics window"));
    // Regression: the legend promised a shaded window that no panel drew (the bench left
    // SpeedTrace::window unset). Every ok row now carries its scenario's window and each
    // panel shades it (a translucent rect besides the legend swatch).
    for row in rep.rows.iter().filter(|r| r.summary().is_some()) {
        let w = row.trace.as_ref().and_then(|t| t.window).expect("ok rows carry the metrics window");
        assert!(w.0 < w.1, "{}: window {w:?}", row.scenario);
    }
    let ok_bare = rep.rows.iter().filter(|r| r.scenario == "bare" && r.summary().is_some()).count();
    let shaded = speeds.matches("opacity=\"0.7\" fill=\"#E2E2E2\"").count();
    assert_eq!(shaded, ok_bare, "one shaded window per panel");
    let map = std::fs::read_to_string(out.join(VERDICT_MAP_NAME)).unwrap();
    assert!(map.contains("<rect") && map.contains("instrumented") && map.contains("ol-7.4"));
    for v in Verdict::ALL {
        assert!(map.contains(v.label()), "legend lacks {v}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn generic_line_plot_and_heat_map() {
    let dir = common::tmpdir("generic");
    let sine: Vec<(f64, f64)> = (0..500).map(|i| (i as f64 * 0.01, (i as f64 * 0.01).sin())).collect();
    let s = plot::line_plot_svg(
        "sine",
        "t (s)",
        "y",
        &[Series::line("sin", sine.clone()).color(plot::palette(0)), Series::line("dashed", sine).dashed()],
        plot::SIZE,
    )
    .unwrap();
    well_formed(&s);
    assert_eq!(s.matches("stroke-dasharray").count(), 2, "one dashed polyline plus its legend sample");

    let (x, y): (Vec<f64>, Vec<f64>) = ((0..20).map(|i| i as f64).collect(), (0..10).map(|j| j as f64 * 0.5).collect());
    let values: Vec<f64> = y.iter().flat_map(|yy| x.iter().map(move |xx| xx * yy)).collect();
    let grid =
        HeatGrid { x: x.clone(), y: y.clone(), values, value_label: "x·y".into(), range: None, classes: vec![] };
    let boundary = Series::line("boundary", x.iter().map(|&v| (v, 4.5 - v * 0.2)).collect()).width(2);
    let map = |title: &str, grid: HeatGrid, overlay: Vec<Series>| HeatMap {
        title: title.into(),
        subtitle: String::new(),
        x_label: "x".into(),
        y_label: "y".into(),
        grid,
        overlay,
        notes: vec!["a note".into()],
        size: (900, 640),
    };
    let h = plot::heat_map_svg(&map("product", grid.clone(), vec![boundary])).unwrap();
    well_formed(&h);
    // 200 cells, of which the x = 0 column (all 0) is one merged run: 191 cell
    // rectangles plus the 64 of the colour bar.
    assert!(h.matches("<rect").count() >= 191 + 64, "{}", h.matches("<rect").count());
    assert!(h.contains("boundary") && h.contains("a note"));
    // Discrete classes.
    let classes = HeatGrid {
        values: (0..200).map(|k| (k % 3) as f64).collect(),
        classes: vec![
            ("stable".into(), (200, 230, 200)),
            ("stick-slip".into(), (230, 120, 120)),
            ("stuck".into(), (120, 120, 230)),
        ],
        ..grid.clone()
    };
    let h = plot::heat_map_svg(&map("classes", classes.clone(), vec![])).unwrap();
    assert!(h.contains("stick-slip"));
    // A 1000 x 1000 class map of two regions stays small: runs along y are merged.
    let n = 1000;
    let big = HeatGrid {
        x: (0..n).map(|i| i as f64).collect(),
        y: (0..n).map(|j| j as f64).collect(),
        values: (0..n * n).map(|k| if k / n > k % n { 1.0 } else { 0.0 }).collect(),
        ..classes
    };
    let h = plot::heat_map_svg(&map("big", big, vec![])).unwrap();
    let rects = h.matches("<rect").count();
    assert!((2 * n..2 * n + 50).contains(&rects), "{rects} rectangles");
    // A wrong value count is an error, not a panic.
    let bad = HeatGrid { values: vec![1.0; 3], ..grid };
    assert!(plot::heat_map_svg(&map("bad", bad, vec![])).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn decimation_keeps_extremes_and_bounds_points() {
    let mut tr = Trace::default();
    let n = 100_000;
    for i in 0..n {
        let t = i as f64 * 1e-3;
        tr.t.push(t);
        tr.w_b.push(if i == 54_321 {
            9.0
        } else if i == 77_777 {
            -2.0
        } else {
            t.sin()
        });
        tr.w_r.push(1.0);
    }
    let d = bench::decimate(&tr, 3000);
    assert!(d.t.len() <= 3002, "{}", d.t.len());
    assert!(d.w_b.contains(&9.0) && d.w_b.contains(&-2.0));
    assert!(d.t.windows(2).all(|w| w[0] < w[1]));
    assert_eq!(d.t.first(), tr.t.first());
    assert_eq!(d.t.last(), tr.t.last());
}

#[test]
fn bad_inputs_are_input_errors() {
    let dir = common::tmpdir("bad");
    let (sd, cd, _) = inputs(&dir);
    let out = dir.join("out");
    let missing = BenchConfig { scenarios: vec![dir.join("nope")], ..cfg(&sd, &cd, &out, 1) };
    assert!(matches!(bench(&missing), Err(Error::Input(_))));
    let bad = dir.join("bad-controllers");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("x.toml"), "kind = \"no-such-kind\"\n").unwrap();
    let e = bench(&BenchConfig { controllers: vec![bad.clone()], ..cfg(&sd, &cd, &out, 1) }).unwrap_err();
    assert!(matches!(e, Error::Input(_)), "{e}");
    assert!(e.to_string().contains("open-loop"), "lists the known kinds: {e}");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert!(matches!(bench(&BenchConfig { scenarios: vec![empty], ..cfg(&sd, &cd, &out, 1) }), Err(Error::Input(_))));
    assert!(!out.join("benchmark.json").exists(), "nothing written on bad input");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Metrics with only the fields a verdict reads set.
fn verdict_metrics(bit_sticks: bool, stick_fraction: f64, ssi: f64) -> stickslip::metrics::Metrics {
    stickslip::metrics::Metrics {
        speed_ratio: None,
        bit_sticks,
        ssi,
        stick_fraction,
        energy: 0.0,
        energy_per_rad: None,
        bit_speed_max: 0.0,
        bit_speed_min: 0.0,
        bit_speed_mean: 0.0,
        surface_speed_mean: 0.0,
        torque_peak: 0.0,
        torque_rms: 0.0,
        mode_switches: 0,
        stick_slip_period: None,
        stick_slip_frequency: None,
        surface_speed_max: 0.0,
        surface_speed_min: 0.0,
        suppressed: !bit_sticks && ssi <= stickslip::metrics::SUPPRESSION_SSI,
        tracking_error: None,
        torque_std: 0.0,
        energy_positive: 0.0,
        time_to_suppress: None,
        ssi_p95: None,
    }
}

/// The verdict definitions (moved from the unit tests of `report::verdict`: public API).
#[test]
fn verdict_definitions() {
    assert_eq!(Verdict::of(&verdict_metrics(false, 0.0, 0.1)), Verdict::Suppressed);
    assert_eq!(Verdict::of(&verdict_metrics(false, 0.0, 0.1000001)), Verdict::Oscillation);
    assert_eq!(Verdict::of(&verdict_metrics(false, 0.0, f64::INFINITY)), Verdict::Oscillation);
    // A bit that turns backwards without sticking is backspin, not oscillation; the
    // round-off of an exact stick (w_b ~ -1e-26) is not.
    let mut back = verdict_metrics(false, 0.0, 2.0);
    back.bit_speed_min = -1.5;
    assert_eq!(Verdict::of(&back), Verdict::Backspin);
    back.bit_speed_min = -7.5e-27;
    assert_eq!(Verdict::of(&back), Verdict::Oscillation);
    // A zero-length stick counts: the bit sticks at an instant of the window.
    assert_eq!(Verdict::of(&verdict_metrics(true, 0.0, 0.01)), Verdict::StickSlip);
    assert_eq!(Verdict::of(&verdict_metrics(true, 0.5, 1.2)), Verdict::StickSlip);
    assert_eq!(Verdict::of(&verdict_metrics(true, 1.0, f64::INFINITY)), Verdict::Stuck);
    assert_eq!(Verdict::of(&verdict_metrics(true, 1.0 - 1e-12, f64::INFINITY)), Verdict::Stuck);
    assert_eq!(Verdict::of(&verdict_metrics(true, 1.0 - 1e-6, 50.0)), Verdict::StickSlip);
    // Agrees with Metrics::suppressed.
    for (s, f, x) in [(false, 0.0, 0.05), (false, 0.0, 0.5), (true, 0.3, 0.05)] {
        let mm = verdict_metrics(s, f, x);
        assert_eq!(Verdict::of(&mm) == Verdict::Suppressed, mm.suppressed);
    }
    let labels: Vec<&str> = Verdict::ALL.iter().map(|v| v.label()).collect();
    assert_eq!(labels, ["suppressed", "oscillation", "backspin", "stick-slip", "stuck", "n/a", "failed"]);
    assert!(Verdict::ALL.iter().enumerate().all(|(k, v)| *v as usize == k), "the verdict map's class index");
}

/// Tick labels and colour maps (moved from the unit tests of `plot`: public API).
#[test]
fn ticks_and_colours() {
    assert_eq!(plot::fmt_tick(0.0), "0");
    assert_eq!(plot::fmt_tick(2.5), "2.5");
    assert_eq!(plot::fmt_tick(40000.0), "40000");
    assert_eq!(plot::fmt_tick(2e6), "2.00e6");
    assert_eq!(plot::viridis(1.0), (253, 231, 37));
    assert_eq!(plot::viridis(0.0), (68, 1, 84));
    assert_eq!(plot::text_on((0, 0, 0)), (255, 255, 255));
    assert_eq!(plot::text_on((255, 255, 255)), plot::BLACK_RGB);
}
