//! The ranking of the rows of one scenario, and the verdict of a row.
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

use super::matrix::{BenchReport, BenchRow};
use super::verdict::Verdict;
use crate::engine::Status;

/// Tracking tolerance of the ranking: |tracking_error| <= 1e-3 (0.1% of the set-point).
pub const TRACKING_TOL: f64 = 1e-3;

/// Tracking beyond which a row counts as off its set-point in the ranking: |tracking_error| > 0.1 (10%).
pub const OFF_SETPOINT_TOL: f64 = 0.1;

/// The verdict of a row: from the metrics of a finished run, else n/a or failed.
pub fn row_verdict(r: &BenchRow) -> Verdict {
    Verdict::of_status(&r.outcome)
}

/// True when a row tracks its set-point within [`TRACKING_TOL`] (or there is none).
pub(crate) fn tracks(r: &BenchRow) -> bool {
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
pub fn first(report: &BenchReport, scenario: &str) -> Option<String> {
    ranked(report, scenario).first().filter(|r| r.summary().is_some()).map(|r| r.controller.clone())
}
