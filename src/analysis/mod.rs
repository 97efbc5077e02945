//! Analyses over grids of operating conditions: the analytic stability map of Fig. 5
//! ([`stability`]) and simulated parameter sweeps that scale out on a scheduler
//! ([`mod@sweep`]).
//!
//! # Grids
//! A grid axis is written `KEY=START:STOP:N` (`--grid`) or `START:STOP:N` (`--omega`,
//! `--wob`): N equally spaced values from START to STOP inclusive (the last value is
//! STOP exactly); N = 1 means the single value START (STOP is then ignored but must
//! still be >= START). Rules, each an [`InputError`] naming the argument:
//! N must be a positive integer, START and STOP finite numbers, START <= STOP, and
//! START < STOP when N > 1 (repeated values would make merged shards ambiguous).
//! Whether KEY exists and takes a number is checked against the scenario (or the
//! controller file) by [`sweep::sweep`] before any run starts.
//!
//! # Sharding
//! A multi-axis grid is flattened in row-major order (the first axis varies slowest);
//! point i (0-based) belongs to shard `i mod N`. Shard indices are **0-based**, K in
//! 0..N, so that scheduler indices can be passed through unchanged: Slurm's
//! `SLURM_ARRAY_TASK_ID` (with `--array=0-(N-1)`) and Kubernetes Indexed Jobs'
//! `JOB_COMPLETION_INDEX` both start at 0. See [`shard_from_env`].

pub mod impedance;
pub mod modes;
pub mod stability;
pub mod sweep;

use thiserror::Error;

use crate::error::{Error, InputError};
use crate::plant::linear::LinearError;

pub use stability::{stability_map, StabilityMap, StabilityRow};
pub use sweep::{merge, sweep, SweepRow, SweepTable};

/// Errors of the analyses.
#[derive(Debug, Error)]
pub enum AnalysisError {
    /// Bad input: grid specification, scenario, controller file, shard file (exit code 2).
    #[error(transparent)]
    Input(#[from] InputError),
    /// Any other library error (I/O while writing, ...). Exit code 2 for its `Input`
    /// variant, 1 otherwise.
    #[error(transparent)]
    Lib(#[from] Error),
    /// The Routh-Hurwitz conditions (17) and the eigenvalues of (16) disagree at a grid
    /// point of a stability map, outside the marginal band (exit code 1).
    #[error("stability map point omega = {omega} rad/s, wob = {wob} N: {source}")]
    VerdictMismatch {
        /// Equilibrium speed of the point, rad/s.
        omega: f64,
        /// Weight on bit of the point, N.
        wob: f64,
        /// The disagreement (both verdicts, a1..a3, max Re lambda).
        #[source]
        source: LinearError,
    },
}

impl AnalysisError {
    /// Process exit code of DESIGN.md: 2 for bad input, 1 otherwise.
    pub fn exit_code(&self) -> i32 {
        match self {
            AnalysisError::Input(_) | AnalysisError::Lib(Error::Input(_)) => 2,
            _ => 1,
        }
    }
}

/// One axis of a grid: `n` equally spaced values of `key` from `start` to `stop`.
#[derive(Debug, Clone, PartialEq)]
pub struct GridAxis {
    /// Dotted scenario key (`operation.wob`, `controller.u`, ...), or the axis name
    /// (`omega`, `wob`) for a stability map.
    pub key: String,
    /// First value.
    pub start: f64,
    /// Last value (ignored when n = 1).
    pub stop: f64,
    /// Number of values (>= 1).
    pub n: usize,
}

impl GridAxis {
    /// Builds and checks an axis (the rules of the module docs); `arg` names the
    /// argument in errors.
    pub fn new(key: &str, start: f64, stop: f64, n: usize, arg: &str) -> Result<GridAxis, InputError> {
        let bad = |m: String| InputError::key(arg, key, m);
        if n == 0 {
            return Err(bad("N = 0: a grid axis needs at least one value (N >= 1)".into()));
        }
        if !start.is_finite() || !stop.is_finite() {
            return Err(bad(format!("START = {start} and STOP = {stop} must be finite numbers")));
        }
        if start > stop {
            return Err(bad(format!("START = {start} > STOP = {stop}: write the range in increasing order")));
        }
        if n > 1 && start == stop {
            return Err(bad(format!("START = STOP = {start} with N = {n} repeats one value: use N = 1")));
        }
        Ok(GridAxis { key: key.to_string(), start, stop, n })
    }

    /// Parses `START:STOP:N` for the axis `key` (e.g. `--omega 0.1:10:1000`).
    pub fn parse_range(key: &str, range: &str) -> Result<GridAxis, InputError> {
        let arg = format!("--{key}");
        let parts: Vec<&str> = range.split(':').map(str::trim).collect();
        if parts.len() != 3 {
            return Err(InputError::key(arg, key, format!("`{range}`: expected START:STOP:N (e.g. 0.5:10:200)")));
        }
        let num = |what: &str, s: &str| -> Result<f64, InputError> {
            s.parse::<f64>().map_err(|_| InputError::key(arg.clone(), key, format!("{what} `{s}` is not a number")))
        };
        let start = num("START", parts[0])?;
        let stop = num("STOP", parts[1])?;
        let n = parts[2].parse::<usize>().map_err(|_| {
            InputError::key(arg.clone(), key, format!("N `{}` is not a non-negative integer", parts[2]))
        })?;
        GridAxis::new(key, start, stop, n, &arg)
    }

    /// The i-th value (i < n): start + i (stop - start)/(n - 1), the last exactly `stop`.
    #[inline]
    pub fn value(&self, i: usize) -> f64 {
        if self.n <= 1 || i == 0 {
            self.start
        } else if i + 1 == self.n {
            self.stop
        } else {
            self.start + (self.stop - self.start) * (i as f64 / (self.n - 1) as f64)
        }
    }

    /// All values, in order.
    pub fn values(&self) -> Vec<f64> {
        (0..self.n).map(|i| self.value(i)).collect()
    }
}

/// Parses a `--grid` argument `KEY=START:STOP:N` (see the module docs). The key's
/// syntax is checked here (letters, digits, `_`, `.`, `[i]`); whether the scenario has
/// it is checked by [`sweep::sweep`].
pub fn parse_grid(arg: &str) -> Result<GridAxis, InputError> {
    let Some((key, range)) = arg.split_once('=') else {
        return Err(InputError::file(
            "--grid",
            format!("`{arg}`: expected KEY=START:STOP:N (e.g. operation.wob=50:150:11)"),
        ));
    };
    let key = key.trim();
    let key_ok = !key.is_empty()
        && !key.starts_with('.')
        && !key.ends_with('.')
        && !key.contains("..")
        && key.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '[' | ']' | '-'));
    if !key_ok {
        return Err(InputError::file("--grid", format!("`{key}` is not a dotted key (e.g. friction.bit.mu_s)")));
    }
    GridAxis::parse_range(key, range).map_err(|mut e| {
        e.file = "--grid".into();
        e
    })
}

/// A deterministic part of a grid: point i belongs to shard `k` of `n` when i mod n = k.
/// `k` is 0-based (0..n).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Index of this shard, 0-based.
    pub k: usize,
    /// Number of shards (>= 1).
    pub n: usize,
}

impl Shard {
    /// Checks n >= 1 and k < n.
    pub fn new(k: usize, n: usize) -> Result<Shard, InputError> {
        if n == 0 {
            return Err(InputError::file("--shard", "N = 0: the number of shards must be >= 1"));
        }
        if k >= n {
            return Err(InputError::file(
                "--shard",
                format!("K = {k} is not in 0..{n}: shard indices are 0-based (0 to N-1), like SLURM_ARRAY_TASK_ID and JOB_COMPLETION_INDEX"),
            ));
        }
        Ok(Shard { k, n })
    }

    /// True when grid point `i` belongs to this shard.
    #[inline]
    pub fn contains(&self, i: usize) -> bool {
        i % self.n == self.k
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

/// Parses `--shard K/N` (K 0-based, 0 <= K < N).
pub fn parse_shard(arg: &str) -> Result<Shard, InputError> {
    let Some((k, n)) = arg.split_once('/') else {
        return Err(InputError::file("--shard", format!("`{arg}`: expected K/N with 0 <= K < N (e.g. 0/4)")));
    };
    Shard::new(uint("--shard", &format!("`{arg}`: K "), k)?, uint("--shard", &format!("`{arg}`: N "), n)?)
}

/// `s` as a non-negative integer, or an error in `file` whose message starts with `what`.
fn uint(file: &str, what: &str, s: &str) -> Result<usize, InputError> {
    s.trim().parse().map_err(|_| InputError::file(file, format!("{what}`{s}` is not a non-negative integer")))
}

/// Environment variables read by [`shard_from_env`], in order of precedence.
pub const SHARD_ENV: [(&str, &str); 2] =
    [("SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_COUNT"), ("JOB_COMPLETION_INDEX", "STICKSLIP_SHARD_COUNT")];

/// The shard given by a scheduler, if any:
/// - Slurm job arrays: `SLURM_ARRAY_TASK_ID` (K) and `SLURM_ARRAY_TASK_COUNT` (N);
///   the array must be `--array=0-(N-1)` (IDs 0-based and contiguous);
/// - Kubernetes Indexed Jobs: `JOB_COMPLETION_INDEX` (K, set by Kubernetes) and
///   `STICKSLIP_SHARD_COUNT` (N: set it in the pod template to the Job's `completions`;
///   Kubernetes does not export the count itself).
///
/// Returns `None` when neither pair is fully present; an explicit `--shard` takes
/// precedence (the caller's choice). A present but invalid pair is an error.
pub fn shard_from_env() -> Result<Option<Shard>, InputError> {
    shard_from_lookup(|k| std::env::var(k).ok())
}

/// [`shard_from_env`] with an explicit variable lookup (for tests).
pub fn shard_from_lookup(get: impl Fn(&str) -> Option<String>) -> Result<Option<Shard>, InputError> {
    for (kv, nv) in SHARD_ENV {
        if let (Some(k), Some(n)) = (get(kv), get(nv)) {
            return Shard::new(uint(kv, "", &k)?, uint(nv, "", &n)?).map(Some).map_err(|mut e| {
                e.file = format!("{kv}/{nv}");
                e
            });
        }
    }
    Ok(None)
}

// ---------------------------------------------------------------------------------
// Number formatting for the CSV outputs (plots: crate::plot).
// ---------------------------------------------------------------------------------

/// Formats a number for CSV: the shortest representation that reads back to the same
/// f64 (ryu, as in JSON: `0.0`, `0.25`, `1e-7`); `inf`, `-inf`, `NaN` for non-finite values.
#[inline]
pub(crate) fn fmt_num(x: f64) -> String {
    let mut b = Vec::with_capacity(24);
    push_num(&mut b, x);
    String::from_utf8(b).unwrap_or_default()
}

/// Appends [`fmt_num`]`(x)` to a byte buffer.
#[inline]
pub(crate) fn push_num(buf: &mut Vec<u8>, x: f64) {
    if x.is_finite() {
        // serde_json formats finite floats with ryu (writing to a Vec cannot fail).
        let _ = serde_json::to_writer(&mut *buf, &x);
    } else {
        let _ = std::io::Write::write_fmt(buf, format_args!("{x}"));
    }
}
