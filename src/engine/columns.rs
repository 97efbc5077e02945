//! The one column model of every result table: `run --json`, `benchmark.csv/.json`,
//! sweep CSVs and their merge all render rows through [`COLUMNS`] (name, unit, timing
//! or not, getter) plus the controllers' own diagnostics keys after them.
//!
//! Cells render to JSON (`null` for missing and non-finite numbers) and to CSV (empty
//! for missing; `inf`, `-inf`, `NaN` spelled out so that an infinite ssi of a string at
//! rest is not confused with a missing value).

use std::fmt::Write as _;

use serde_json::Value;

use super::RunSummary;

/// One cell of a result row.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    /// No value (n/a or failed rows, `None` metrics).
    Null,
    /// A flag.
    Bool(bool),
    /// A count.
    Int(u64),
    /// A number (may be non-finite).
    Num(f64),
    /// Text.
    Text(String),
    /// A list of texts (warnings).
    List(Vec<String>),
}

impl Cell {
    fn opt(v: Option<f64>) -> Cell {
        v.map_or(Cell::Null, Cell::Num)
    }

    /// As a JSON value (`null` for missing and non-finite numbers).
    pub fn to_json(&self) -> Value {
        match self {
            Cell::Null => Value::Null,
            Cell::Bool(b) => Value::from(*b),
            Cell::Int(i) => Value::from(*i),
            Cell::Num(x) => serde_json::Number::from_f64(*x).map_or(Value::Null, Value::Number),
            Cell::Text(s) => Value::from(s.clone()),
            Cell::List(l) => Value::from(l.clone()),
        }
    }

    /// As a CSV field: empty for missing, lists joined with "; ", non-finite numbers
    /// as `inf` / `-inf` / `NaN`.
    pub fn to_csv(&self) -> String {
        match self {
            Cell::Null => String::new(),
            Cell::Num(x) if !x.is_finite() => format!("{x}"),
            Cell::Text(s) => s.clone(),
            Cell::List(l) => l.join("; "),
            other => other.to_json().to_string(),
        }
    }
}

/// The outcome of a row, as the columns see it.
#[derive(Debug, Clone, Copy)]
pub enum StatusView<'a> {
    /// A finished run.
    Ok(&'a RunSummary),
    /// Not applicable, with the reason.
    NotApplicable(&'a str),
    /// Failed, with the reason.
    Failed(&'a str),
}

/// One result row: identification plus the outcome.
#[derive(Debug, Clone, Copy)]
pub struct RowView<'a> {
    /// Scenario name.
    pub scenario: &'a str,
    /// Controller name.
    pub controller: &'a str,
    /// Outcome.
    pub status: StatusView<'a>,
}

impl RowView<'_> {
    fn summary(&self) -> Option<&RunSummary> {
        match self.status {
            StatusView::Ok(s) => Some(s),
            _ => None,
        }
    }
}

/// A column: name (the contract key), unit, whether it is a timing measurement (varies
/// run to run; excluded from byte comparisons and from sweep CSVs), and its getter.
pub struct Column {
    /// Key in JSON / header in CSV.
    pub name: &'static str,
    /// Unit ("" for dimensionless, counts and text).
    pub unit: &'static str,
    /// True for wall/CPU-time measurements.
    pub timing: bool,
    /// The value of a row.
    pub get: fn(&RowView) -> Cell,
}

impl std::fmt::Debug for Column {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Column({})", self.name)
    }
}

macro_rules! metric {
    ($name:literal, $unit:literal, |$m:ident| $e:expr) => {
        Column {
            name: $name,
            unit: $unit,
            timing: false,
            get: |r| {
                r.summary().map_or(Cell::Null, |s| {
                    let $m = &s.metrics;
                    $e
                })
            },
        }
    };
}
macro_rules! field {
    ($name:literal, $unit:literal, $timing:literal, |$s:ident| $e:expr) => {
        Column { name: $name, unit: $unit, timing: $timing, get: |r| r.summary().map_or(Cell::Null, |$s| $e) }
    };
}

/// Every column, in output order: identification, the metrics of DESIGN.md, run cost.
pub const COLUMNS: &[Column] = &[
    Column { name: "scenario", unit: "", timing: false, get: |r| Cell::Text(r.scenario.to_string()) },
    Column { name: "controller", unit: "", timing: false, get: |r| Cell::Text(r.controller.to_string()) },
    Column {
        name: "status",
        unit: "",
        timing: false,
        get: |r| {
            Cell::Text(
                match r.status {
                    StatusView::Ok(_) => "ok",
                    StatusView::NotApplicable(_) => "n/a",
                    StatusView::Failed(_) => "failed",
                }
                .into(),
            )
        },
    },
    Column {
        name: "reason",
        unit: "",
        timing: false,
        get: |r| match r.status {
            StatusView::Ok(_) => Cell::Null,
            StatusView::NotApplicable(w) | StatusView::Failed(w) => Cell::Text(w.to_string()),
        },
    },
    Column {
        name: "suppressed",
        unit: "",
        timing: false,
        get: |r| Cell::Bool(r.summary().is_some_and(|s| s.metrics.suppressed)),
    },
    metric!("speed_ratio", "", |m| Cell::opt(m.speed_ratio)),
    metric!("bit_sticks", "", |m| Cell::Bool(m.bit_sticks)),
    metric!("ssi", "", |m| Cell::Num(m.ssi)),
    metric!("stick_fraction", "", |m| Cell::Num(m.stick_fraction)),
    metric!("energy", "J", |m| Cell::Num(m.energy)),
    metric!("energy_per_rad", "J/rad", |m| Cell::opt(m.energy_per_rad)),
    metric!("bit_speed_max", "rad/s", |m| Cell::Num(m.bit_speed_max)),
    metric!("bit_speed_min", "rad/s", |m| Cell::Num(m.bit_speed_min)),
    metric!("bit_speed_mean", "rad/s", |m| Cell::Num(m.bit_speed_mean)),
    metric!("surface_speed_mean", "rad/s", |m| Cell::Num(m.surface_speed_mean)),
    metric!("surface_speed_max", "rad/s", |m| Cell::Num(m.surface_speed_max)),
    metric!("surface_speed_min", "rad/s", |m| Cell::Num(m.surface_speed_min)),
    metric!("torque_peak", "N·m", |m| Cell::Num(m.torque_peak)),
    metric!("torque_rms", "N·m", |m| Cell::Num(m.torque_rms)),
    metric!("mode_switches", "", |m| Cell::Int(m.mode_switches)),
    metric!("stick_slip_period", "s", |m| Cell::opt(m.stick_slip_period)),
    metric!("stick_slip_frequency", "Hz", |m| Cell::opt(m.stick_slip_frequency)),
    metric!("tracking_error", "", |m| Cell::opt(m.tracking_error)),
    metric!("torque_std", "N·m", |m| Cell::Num(m.torque_std)),
    metric!("energy_positive", "J", |m| Cell::Num(m.energy_positive)),
    metric!("time_to_suppress", "s", |m| Cell::opt(m.time_to_suppress)),
    metric!("ssi_p95", "", |m| Cell::opt(m.ssi_p95)),
    field!("update_time_median_us", "µs", true, |s| Cell::Num(s.update_time_median_us)),
    field!("update_time_p99_us", "µs", true, |s| Cell::Num(s.update_time_p99_us)),
    field!("update_time_max_us", "µs", true, |s| Cell::Num(s.update_time_max_us)),
    field!("fallbacks", "", false, |s| Cell::Int(s.fallbacks)),
    field!("time_at_limit", "s", false, |s| Cell::Num(s.time_at_limit)),
    field!("steps", "", false, |s| Cell::Int(s.steps)),
    field!("events", "", false, |s| Cell::Int(s.events)),
    field!("rhs_evaluations", "", false, |s| Cell::Int(s.rhs_evaluations)),
    field!("energy_balance_relative", "", false, |s| Cell::Num(s.energy_balance_relative)),
    field!("wall_seconds", "s", true, |s| Cell::Num(s.wall_seconds)),
    field!("warnings", "", false, |s| Cell::List(s.warnings.clone())),
];

/// The column with this name.
pub fn column(name: &str) -> Option<&'static Column> {
    COLUMNS.iter().find(|c| c.name == name)
}

/// Names of the timing columns of [`COLUMNS`] (vary run to run).
pub fn timing_names() -> impl Iterator<Item = &'static str> {
    COLUMNS.iter().filter(|c| c.timing).map(|c| c.name)
}

/// True when a column or controller-diagnostics key is a time measurement (varies run to
/// run): a timing column of [`COLUMNS`], or a diagnostics key ending in `_us` or
/// `_seconds` (e.g. the MPC's `qp_solve_time_mean_us`).
pub fn is_timing(name: &str) -> bool {
    column(name).map_or(name.ends_with("_us") || name.ends_with("_seconds"), |c| c.timing)
}

/// The controller-diagnostics keys of a set of rows (after [`COLUMNS`]), sorted.
pub fn diagnostic_keys<'a>(rows: impl IntoIterator<Item = RowView<'a>>) -> Vec<&'static str> {
    let mut keys: Vec<&'static str> = rows
        .into_iter()
        .filter_map(|r| r.summary().map(|s| s.controller_diagnostics.iter().map(|(k, _)| *k).collect::<Vec<_>>()))
        .flatten()
        .filter(|k| column(k).is_none())
        .collect();
    keys.sort_unstable();
    keys.dedup();
    keys
}

/// A table layout: which columns, in order, plus diagnostics keys.
#[derive(Debug, Clone)]
pub struct Layout {
    /// Columns of [`COLUMNS`] in use.
    pub columns: Vec<&'static Column>,
    /// Controller diagnostics keys appended after them.
    pub diagnostics: Vec<&'static str>,
}

impl Layout {
    /// Every column (timing included) plus the rows' diagnostics keys.
    pub fn full<'a>(rows: impl IntoIterator<Item = RowView<'a>>) -> Layout {
        Layout { columns: COLUMNS.iter().collect(), diagnostics: diagnostic_keys(rows) }
    }

    /// Header names.
    pub fn header(&self) -> Vec<&'static str> {
        self.columns.iter().map(|c| c.name).chain(self.diagnostics.iter().copied()).collect()
    }

    /// The cells of a row, in header order.
    pub fn cells(&self, r: &RowView) -> Vec<Cell> {
        let mut out: Vec<Cell> = self.columns.iter().map(|c| (c.get)(r)).collect();
        for k in &self.diagnostics {
            let v = r.summary().and_then(|s| s.controller_diagnostics.iter().find(|(n, _)| n == k)).map(|(_, v)| *v);
            out.push(Cell::opt(v));
        }
        out
    }

    /// One row as a JSON object text (keys in header order), `indent` spaces deep.
    pub fn json_object(&self, r: &RowView, indent: usize) -> String {
        let pad = " ".repeat(indent);
        let mut s = String::from("{");
        for (k, (name, cell)) in self.header().iter().zip(self.cells(r)).enumerate() {
            let key = Value::from(*name).to_string();
            let _ = write!(s, "{}\n{pad}  {key}: {}", if k == 0 { "" } else { "," }, cell.to_json());
        }
        let _ = write!(s, "\n{pad}}}");
        s
    }
}
