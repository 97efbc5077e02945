//! `string-vs-two-inertia.md`: every controller's verdict on a 2-DOF scenario `X`
//! against the same scenario on the n-element string, `string-X`.
//!
//! A pair is any two scenarios of the benchmark named `X` and `string-X` (prefix
//! [`STRING_PREFIX`]). The shipped mirrors (`scenarios/string-field-*.toml`) give the
//! string the 2-DOF static stiffness (k = G·J_p/L, so L = G·J_p/k for the 5" pipe) and
//! end inertias J_r − J_pipe/2, J_b − J_pipe/2 (J_pipe = rho·J_p·L), so the equivalent
//! two-inertia model the controllers are designed on is close to the 2-DOF plant; what
//! differs is what the one-mode model leaves out: the higher torsional modes and the
//! travelling waves. Each pair gets one table (rows: the controllers of the benchmark, in
//! its order; columns: verdict, ssi and tracking error on both plants, and whether the
//! verdict changed), then a summary of the changes over all pairs. The internal damping c
//! of the 2-DOF model has no counterpart on the string (the equivalent model has c = 0),
//! so a verdict may change through it as well as through the higher modes.
//!
//! The same tables compare each string scenario `S` with its deviated version
//! `S-deviated` ([`DEVIATED_SUFFIX`]: the same pipe, ends, friction at the ends and
//! operation, plus a `[well]` path with side friction along the string; see
//! `tools/well/make_scenarios.py`), in a section "Vertical vs deviated" whose last column
//! says whether the verdict changes from the vertical to the deviated well
//! ([`deviated_pairs`], [`compare_deviated`]; the [`PairComparison`] fields `two_inertia`
//! and `string` then hold the vertical and the deviated scenario).
//!
//! Verdicts are [`Verdict`] (suppressed, oscillation, stick-slip, stuck, n/a, failed);
//! a verdict is *changed* when the two labels differ (n/a on both is the same).
//! ssi = (max w_b − min w_b)/(2·mean w_b) over the window (dimensionless); tracking
//! error = (mean w_b − speed_ref)/speed_ref, in % ("–" without a set-point).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::format::{md_cell, num, percent};
use super::matrix::{BenchReport, BenchRow};
use super::ranking::row_verdict;
use super::verdict::Verdict;
use crate::error::Error;
use crate::io::write_atomic;
use crate::metrics::Metrics;

/// File name of the comparison, relative to the output directory.
pub const STRING_COMPARE_NAME: &str = "string-vs-two-inertia.md";
/// Name prefix of the string mirror of a 2-DOF scenario.
pub const STRING_PREFIX: &str = "string-";
/// Name suffix of the deviated version of a (vertical) scenario.
pub const DEVIATED_SUFFIX: &str = "-deviated";

/// One controller on one scenario pair.
#[derive(Debug, Clone, PartialEq)]
pub struct PairLine {
    /// Controller name (as in the benchmark).
    pub controller: String,
    /// Verdict on the 2-DOF scenario (`n/a` when the row is missing).
    pub two_inertia: Verdict,
    /// Verdict on the string scenario (`n/a` when the row is missing).
    pub string: Verdict,
    /// ssi on (2-DOF, string); `None` unless the run finished.
    pub ssi: (Option<f64>, Option<f64>),
    /// Tracking error (dimensionless) on (2-DOF, string); `None` without a run or a set-point.
    pub tracking: (Option<f64>, Option<f64>),
}

impl PairLine {
    /// True when the two verdicts differ.
    pub fn changed(&self) -> bool {
        self.two_inertia != self.string
    }
}

/// One scenario pair: the 2-DOF name, the string name and one line per controller.
#[derive(Debug, Clone, PartialEq)]
pub struct PairComparison {
    /// The 2-DOF scenario `X`.
    pub two_inertia: String,
    /// Its string mirror `string-X`.
    pub string: String,
    /// One line per controller, in the benchmark's controller order.
    pub lines: Vec<PairLine>,
}

impl PairComparison {
    /// The lines whose verdict changed.
    pub fn changed(&self) -> impl Iterator<Item = &PairLine> {
        self.lines.iter().filter(|l| l.changed())
    }
}

/// The scenario pairs (`X`, `string-X`) of the report, in the report's scenario order of `X`.
pub fn pairs(report: &BenchReport) -> Vec<(String, String)> {
    pairs_by(report, |x| (!x.starts_with(STRING_PREFIX)).then(|| format!("{STRING_PREFIX}{x}")))
}

/// The (vertical `S`, deviated `S-deviated`) pairs of the report, in the report's scenario order of `S`.
pub fn deviated_pairs(report: &BenchReport) -> Vec<(String, String)> {
    pairs_by(report, |x| (!x.ends_with(DEVIATED_SUFFIX)).then(|| format!("{x}{DEVIATED_SUFFIX}")))
}

/// The pairs (`X`, `partner(X)`) whose partner is also a scenario of the report, in its order of `X`.
fn pairs_by(report: &BenchReport, partner: impl Fn(&str) -> Option<String>) -> Vec<(String, String)> {
    let has = |p: &String| report.scenarios.contains(p);
    report.scenarios.iter().filter_map(|x| partner(x).filter(has).map(|p| (x.clone(), p))).collect()
}

/// Every pair of the report, compared controller by controller.
pub fn compare(report: &BenchReport) -> Vec<PairComparison> {
    compare_pairs(report, pairs(report))
}

/// Every vertical/deviated pair of the report, compared controller by controller.
pub fn compare_deviated(report: &BenchReport) -> Vec<PairComparison> {
    compare_pairs(report, deviated_pairs(report))
}

fn compare_pairs(report: &BenchReport, pairs: Vec<(String, String)>) -> Vec<PairComparison> {
    let find = |sc: &str, c: &str| report.rows.iter().find(|r| r.scenario == sc && r.controller == c);
    let verdict = |r: Option<&BenchRow>| r.map_or(Verdict::NotApplicable, row_verdict);
    let get = |r: Option<&BenchRow>, f: fn(&Metrics) -> Option<f64>| {
        r.and_then(BenchRow::summary).and_then(|s| f(&s.metrics))
    };
    let pair = |(a, b): (Option<&BenchRow>, Option<&BenchRow>), f: fn(&Metrics) -> Option<f64>| (get(a, f), get(b, f));
    pairs
        .into_iter()
        .map(|(x, s)| {
            let lines = report
                .controllers
                .iter()
                .map(|c| {
                    let ab = (find(&x, c), find(&s, c));
                    PairLine {
                        controller: c.clone(),
                        two_inertia: verdict(ab.0),
                        string: verdict(ab.1),
                        ssi: pair(ab, |m| Some(m.ssi)),
                        tracking: pair(ab, |m| m.tracking_error),
                    }
                })
                .collect();
            PairComparison { two_inertia: x, string: s, lines }
        })
        .collect()
}

/// The Markdown of [`STRING_COMPARE_NAME`]: header, one table per pair, summary.
pub fn string_compare_md(report: &BenchReport) -> String {
    let cmp = compare(report);
    let mut s = String::new();
    out!(
        s,
        "# Controllers on the 2-DOF model and on the n-element string\n\n\
         Each 2-DOF scenario `X` of the benchmark that has a string mirror `string-X` (same static \
         stiffness k = G·J_p/L, end inertias reduced by half the pipe inertia each, same friction, \
         operation, sensors, nominal design and window; see the scenario files) gets one table: \
         each controller's verdict on both plants, the stick-slip index ssi = (max w_b − min w_b)/(2·mean w_b) \
         and the tracking error (mean w_b − speed_ref)/speed_ref in % over the window, and **changed** \
         where the verdict differs. Verdicts: suppressed (no sticking, ssi <= 0.1), oscillation \
         (no sticking, ssi > 0.1), stick-slip, stuck, n/a (not run), failed. Generated by `stickslip bench`.\n\n\
         A verdict can change for two reasons: the string carries the higher torsional modes and waves \
         the one-mode model leaves out, and the 2-DOF model's internal damping c (between top and bit) \
         has no counterpart on the string (its equivalent two-inertia model has c = 0; mud damping is the \
         `[string]` damping, 0 unless the file says otherwise). The scenario descriptions state both."
    );
    if cmp.is_empty() {
        out!(s, "\nNo scenario pair (`X`, `string-X`) in this benchmark.");
        return s;
    }
    for p in &cmp {
        pair_table(&mut s, p, ("##", "2-DOF", "string"), ("changed", ""));
    }
    summary(&cmp, &mut s);
    deviated_section(report, &mut s);
    matched_top_table(report, &mut s);
    s
}

/// One pair's table under a `heading` ("##" or "###"): per controller the verdict, ssi and
/// tracking error of both sides (column names `a`, `b`), and the last column `last.0` with
/// "**changed**" or `last.1`.
fn pair_table(s: &mut String, p: &PairComparison, (heading, a, b): (&str, &str, &str), last: (&str, &str)) {
    let ssi = |x: Option<f64>| x.map_or_else(|| "–".into(), |v| num(v, 4));
    out!(
        s,
        "\n{heading} {} vs {}\n\n\
         | controller | verdict {a} | verdict {b} | ssi {a} | ssi {b} | tracking error {a} (%) | tracking error {b} (%) | {} |\n\
         |---|---|---|---:|---:|---:|---:|---|",
        md_cell(&p.two_inertia),
        md_cell(&p.string),
        last.0
    );
    for l in &p.lines {
        out!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            md_cell(&l.controller),
            l.two_inertia.label(),
            l.string.label(),
            ssi(l.ssi.0),
            ssi(l.ssi.1),
            percent(l.tracking.0),
            percent(l.tracking.1),
            if l.changed() { "**changed**" } else { last.1 }
        );
    }
}

/// "Vertical vs deviated": one table per (S, S-deviated) pair with the verdict change.
fn deviated_section(report: &BenchReport, s: &mut String) {
    let cmp = compare_deviated(report);
    if cmp.is_empty() {
        return;
    }
    out!(
        s,
        "\n## Vertical vs deviated\n\n\
         Each string scenario `S` with a deviated version `S-deviated` (the same pipe, ends, friction at the \
         ends, operation and window, plus a well path whose side friction acts along the string, and an open-loop \
         torque raised by the slipping side friction; see the scenario descriptions): each controller's verdict, \
         ssi and tracking error in the vertical and the deviated well, and whether the verdict changes."
    );
    for p in &cmp {
        pair_table(s, p, ("###", "vertical", "deviated"), ("vertical vs deviated", "same"));
    }
    let total: usize = cmp.iter().map(|p| p.lines.len()).sum();
    let changed: usize = cmp.iter().map(|p| p.changed().count()).sum();
    out!(s, "\n{changed} of {total} verdicts change from the vertical to the deviated well ({} pairs).", cmp.len());
}

/// Every string scenario's matched-top margin beside the controllers that suppress there.
fn matched_top_table(report: &BenchReport, s: &mut String) {
    if report.matched_top.is_empty() {
        return;
    }
    out!(
        s,
        "\n## Can a matched top drive hold the bit?\n\n\
         For each string scenario of the benchmark: the bit's slip equilibrium behind a top drive that \
         absorbs the up-going torsional wave (impedance matched to the pipe, Z = J_p·sqrt(G·rho)) is \
         stable when the margin Z + c_b + f_b'(Ω) > 0, f_b'(Ω) being the slope of the bit's slip law at the \
         set-point Ω in force at the window end (negative for velocity weakening). The pipe is taken \
         lossless (mud damping only adds to the margin). A negative margin means that no surface \
         controller which makes the top a matched damper can hold the bit at that speed \
         (`stickslip modes` prints the same numbers; derivation in `analysis::modes::MatchedTop`).\n\n\
         | string scenario | Ω (rad/s) | Z | c_b | f_b'(Ω) | margin (N·m·s/rad) | suppressed by |\n\
         |---|---:|---:|---:|---:|---:|---|"
    );
    for (name, m) in &report.matched_top {
        let by: Vec<&str> = report
            .rows
            .iter()
            .filter(|r| &r.scenario == name && row_verdict(r) == Verdict::Suppressed)
            .map(|r| r.controller.as_str())
            .collect();
        out!(
            s,
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:+.1} | {} |",
            md_cell(name),
            num(m.speed, 4),
            m.impedance,
            m.bit_damping,
            m.bit_slope,
            m.margin(),
            if by.is_empty() { "none".to_string() } else { by.join(", ") }
        );
    }
}

/// The summary: changes per pair, transitions over all pairs, changes per controller.
fn summary(cmp: &[PairComparison], s: &mut String) {
    let total: usize = cmp.iter().map(|p| p.lines.len()).sum();
    let changed: usize = cmp.iter().map(|p| p.changed().count()).sum();
    out!(
        s,
        "\n## Summary\n\n{changed} of {total} verdicts change from the 2-DOF model to the string ({} pairs).\n",
        cmp.len()
    );
    let mut moves: BTreeMap<(Verdict, Verdict), usize> = BTreeMap::new();
    for p in cmp {
        let list: Vec<String> = p
            .changed()
            .map(|l| format!("{} ({} → {})", md_cell(&l.controller), l.two_inertia.label(), l.string.label()))
            .collect();
        let what = if list.is_empty() { "no verdict changes".to_string() } else { list.join(", ") };
        out!(s, "- `{}` → `{}`: {what}.", p.two_inertia, p.string);
        p.changed().for_each(|l| *moves.entry((l.two_inertia, l.string)).or_default() += 1);
    }
    if !moves.is_empty() {
        out!(s, "\n| 2-DOF verdict | string verdict | count |\n|---|---|---:|");
        for ((a, b), n) in &moves {
            out!(s, "| {} | {} | {n} |", a.label(), b.label());
        }
    }
    // Every pair lists the benchmark's controllers in the same order.
    out!(s, "\n| controller | verdicts changed | pairs |\n|---|---:|---:|");
    for (k, l) in cmp[0].lines.iter().enumerate() {
        let n = cmp.iter().filter(|p| p.lines[k].changed()).count();
        out!(s, "| {} | {n} | {} |", md_cell(&l.controller), cmp.len());
    }
}

/// Writes [`string_compare_md`] to `out/`[`STRING_COMPARE_NAME`] (atomically) and returns the path.
pub fn write_string_compare(report: &BenchReport, out: &Path) -> Result<PathBuf, Error> {
    let p = out.join(STRING_COMPARE_NAME);
    write_atomic(&p, string_compare_md(report).as_bytes())?;
    Ok(p)
}
