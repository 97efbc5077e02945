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

/// The outcome of a result row: a finished run's summary `S`, or the reason `T` it was
/// not run (n/a) or failed. Owned in benchmark rows, borrowed ([`StatusView`]) by the columns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Status<S, T> {
    /// A finished run.
    Ok(S),
    /// Not applicable, with the reason.
    NotApplicable(T),
    /// Failed, with the reason.
    Failed(T),
}

/// The outcome of a row, as the columns see it.
pub type StatusView<'a> = Status<&'a RunSummary, &'a str>;

impl<S, T> Status<S, T> {
    /// `"ok"`, `"n/a"` or `"failed"` (the `status` column).
    pub fn status(&self) -> &'static str {
        match self {
            Status::Ok(_) => "ok",
            Status::NotApplicable(_) => "n/a",
            Status::Failed(_) => "failed",
        }
    }

    /// The reason of an n/a or failed row.
    pub fn reason(&self) -> Option<&T> {
        match self {
            Status::Ok(_) => None,
            Status::NotApplicable(r) | Status::Failed(r) => Some(r),
        }
    }
}

impl<S: std::ops::Deref<Target = RunSummary>, T: AsRef<str>> Status<S, T> {
    /// The summary of a finished run.
    pub fn summary(&self) -> Option<&RunSummary> {
        match self {
            Status::Ok(s) => Some(s),
            _ => None,
        }
    }

    /// Borrowed, as the columns see it.
    pub fn view(&self) -> StatusView<'_> {
        match self {
            Status::Ok(s) => Status::Ok(s),
            Status::NotApplicable(w) => Status::NotApplicable(w.as_ref()),
            Status::Failed(w) => Status::Failed(w.as_ref()),
        }
    }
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

/// A column of a finished run's summary `s` (null for other rows); not timing unless marked.
macro_rules! col {
    ($name:literal, $unit:literal, |$s:ident| $e:expr) => {
        col!($name, $unit, false, |$s| $e)
    };
    ($name:literal, $unit:literal, $timing:literal, |$s:ident| $e:expr) => {
        Column { name: $name, unit: $unit, timing: $timing, get: |r| r.status.summary().map_or(Cell::Null, |$s| $e) }
    };
}

/// Every column, in output order: identification, the metrics of DESIGN.md, run cost.
pub const COLUMNS: &[Column] = &[
    Column { name: "scenario", unit: "", timing: false, get: |r| Cell::Text(r.scenario.to_string()) },
    Column { name: "controller", unit: "", timing: false, get: |r| Cell::Text(r.controller.to_string()) },
    Column { name: "status", unit: "", timing: false, get: |r| Cell::Text(r.status.status().into()) },
    Column {
        name: "reason",
        unit: "",
        timing: false,
        get: |r| match r.status {
            Status::Ok(_) => Cell::Null,
            Status::NotApplicable(w) | Status::Failed(w) => Cell::Text(w.to_string()),
        },
    },
    Column {
        name: "suppressed",
        unit: "",
        timing: false,
        get: |r| Cell::Bool(r.status.summary().is_some_and(|s| s.metrics.suppressed)),
    },
    col!("speed_ratio", "", |s| Cell::opt(s.metrics.speed_ratio)),
    col!("bit_sticks", "", |s| Cell::Bool(s.metrics.bit_sticks)),
    col!("ssi", "", |s| Cell::Num(s.metrics.ssi)),
    col!("stick_fraction", "", |s| Cell::Num(s.metrics.stick_fraction)),
    col!("energy", "J", |s| Cell::Num(s.metrics.energy)),
    col!("energy_per_rad", "J/rad", |s| Cell::opt(s.metrics.energy_per_rad)),
    col!("bit_speed_max", "rad/s", |s| Cell::Num(s.metrics.bit_speed_max)),
    col!("bit_speed_min", "rad/s", |s| Cell::Num(s.metrics.bit_speed_min)),
    col!("bit_speed_mean", "rad/s", |s| Cell::Num(s.metrics.bit_speed_mean)),
    col!("surface_speed_mean", "rad/s", |s| Cell::Num(s.metrics.surface_speed_mean)),
    col!("surface_speed_max", "rad/s", |s| Cell::Num(s.metrics.surface_speed_max)),
    col!("surface_speed_min", "rad/s", |s| Cell::Num(s.metrics.surface_speed_min)),
    col!("torque_peak", "N·m", |s| Cell::Num(s.metrics.torque_peak)),
    col!("torque_rms", "N·m", |s| Cell::Num(s.metrics.torque_rms)),
    col!("mode_switches", "", |s| Cell::Int(s.metrics.mode_switches)),
    col!("stick_slip_period", "s", |s| Cell::opt(s.metrics.stick_slip_period)),
    col!("stick_slip_frequency", "Hz", |s| Cell::opt(s.metrics.stick_slip_frequency)),
    col!("tracking_error", "", |s| Cell::opt(s.metrics.tracking_error)),
    col!("torque_std", "N·m", |s| Cell::Num(s.metrics.torque_std)),
    col!("energy_positive", "J", |s| Cell::Num(s.metrics.energy_positive)),
    col!("time_to_suppress", "s", |s| Cell::opt(s.metrics.time_to_suppress)),
    col!("ssi_p95", "", |s| Cell::opt(s.metrics.ssi_p95)),
    col!("update_time_median_us", "µs", true, |s| Cell::Num(s.update_time_median_us)),
    col!("update_time_p99_us", "µs", true, |s| Cell::Num(s.update_time_p99_us)),
    col!("update_time_max_us", "µs", true, |s| Cell::Num(s.update_time_max_us)),
    col!("fallbacks", "", |s| Cell::Int(s.fallbacks)),
    col!("time_at_limit", "s", |s| Cell::Num(s.time_at_limit)),
    col!("steps", "", |s| Cell::Int(s.steps)),
    col!("events", "", |s| Cell::Int(s.events)),
    col!("rhs_evaluations", "", |s| Cell::Int(s.rhs_evaluations)),
    col!("energy_balance_relative", "", |s| Cell::Num(s.energy_balance_relative)),
    col!("wall_seconds", "s", true, |s| Cell::Num(s.wall_seconds)),
    col!("setup_seconds", "s", true, |s| Cell::Num(s.setup_seconds)),
    col!("warnings", "", |s| Cell::List(s.warnings.clone())),
];

/// The column with this name.
pub fn column(name: &str) -> Option<&'static Column> {
    COLUMNS.iter().find(|c| c.name == name)
}

/// Names of the timing columns of [`COLUMNS`] (vary run to run).
pub fn timing_names() -> impl Iterator<Item = &'static str> {
    COLUMNS.iter().filter(|c| c.timing).map(|c| c.name)
}

/// A table layout: every column of [`COLUMNS`] (timing included), then the rows'
/// controller-diagnostics keys.
#[derive(Debug, Clone)]
pub struct Layout {
    /// Controller diagnostics keys appended after [`COLUMNS`], sorted.
    pub diagnostics: Vec<&'static str>,
}

impl Layout {
    /// Every column plus the diagnostics keys of `rows` (those that are not also a column).
    pub fn full<'a>(rows: impl IntoIterator<Item = RowView<'a>>) -> Layout {
        let mut keys: Vec<&'static str> = rows
            .into_iter()
            .filter_map(|r| if let Status::Ok(s) = r.status { Some(s) } else { None })
            .flat_map(|s| s.controller_diagnostics.iter().map(|(k, _)| *k))
            .filter(|k| column(k).is_none())
            .collect();
        keys.sort_unstable();
        keys.dedup();
        Layout { diagnostics: keys }
    }

    /// Header names.
    pub fn header(&self) -> Vec<&'static str> {
        COLUMNS.iter().map(|c| c.name).chain(self.diagnostics.iter().copied()).collect()
    }

    /// The cells of a row, in header order.
    pub fn cells(&self, r: &RowView) -> Vec<Cell> {
        let mut out: Vec<Cell> = COLUMNS.iter().map(|c| (c.get)(r)).collect();
        for k in &self.diagnostics {
            let v =
                r.status.summary().and_then(|s| s.controller_diagnostics.iter().find(|(n, _)| n == k)).map(|(_, v)| *v);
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
