//! The error types of the library: a bad parameter ([`ParamError`]), bad input
//! ([`InputError`], with the rule helpers every `validate()` uses), a controller that
//! cannot be designed ([`ControlError`]), a failed run ([`SimError`]), and [`Error`],
//! which wraps them and I/O (also `stickslip::Error`). This module imports nothing of the
//! crate, so every layer can use it without an import circle; an error that needs an
//! upper layer's type belongs to that layer (an `Error` variant wrapping one would move
//! `Error` up to the crate root). `anyhow` is used only in `main.rs`.

use thiserror::Error;

/// A physical parameter outside its allowed range. `key` is the scenario-file key.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{key} = {value}: {rule}")]
pub struct ParamError {
    /// Scenario-file key of the offending value (e.g. `J_r`, `T_c`).
    pub key: String,
    /// The offending value.
    pub value: f64,
    /// The rule it breaks, in words.
    pub rule: String,
}

impl ParamError {
    /// Returns an error for `key` unless `value` is finite and `ok` holds.
    pub fn check(key: &str, value: f64, ok: bool, rule: &str) -> Result<(), ParamError> {
        if value.is_finite() && ok {
            Ok(())
        } else {
            Err(ParamError { key: key.to_string(), value, rule: rule.to_string() })
        }
    }
}

/// What kind of bad input an [`InputError`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InputErrorKind {
    /// The file cannot be read.
    Io,
    /// Not valid TOML (the line is the parser's).
    Syntax,
    /// A key the schema does not have; the message lists the allowed keys.
    UnknownKey,
    /// A required key or table is absent.
    MissingKey,
    /// A value of the wrong type (a string where a number belongs, ...).
    WrongType,
    /// A number outside its physical range, or not finite.
    OutOfRange,
    /// Any other rule (a choice not among the allowed values, a cross-field rule).
    #[default]
    BadValue,
    /// A malformed `--set KEY=VALUE` argument.
    Override,
}

/// Bad input: a file that cannot be read, parsed or validated. Exit code 2.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{file}: {}{message}", key.as_ref().map(|k| format!("key `{k}`{}: ", line.map(|l| format!(" (line {l})")).unwrap_or_default())).unwrap_or_default())]
pub struct InputError {
    /// The file (or `--set` / command-line argument) the problem is in.
    pub file: String,
    /// Dotted key path, when the problem is tied to one key.
    pub key: Option<String>,
    /// 1-based line number, where the parser knows it.
    pub line: Option<usize>,
    /// What is wrong and what is allowed.
    pub message: String,
    /// The kind of problem (for programs; the message says it in words).
    pub kind: InputErrorKind,
}

impl InputError {
    /// An error tied to a key (kind [`InputErrorKind::BadValue`]; see [`InputError::with_kind`]).
    pub fn key(file: impl Into<String>, key: impl Into<String>, message: impl Into<String>) -> Self {
        Self { file: file.into(), key: Some(key.into()), line: None, message: message.into(), kind: Default::default() }
    }
    /// An error not tied to one key (kind [`InputErrorKind::BadValue`]).
    pub fn file(file: impl Into<String>, message: impl Into<String>) -> Self {
        Self { file: file.into(), key: None, line: None, message: message.into(), kind: Default::default() }
    }
    /// The same error with `kind`.
    pub fn with_kind(mut self, kind: InputErrorKind) -> Self {
        self.kind = kind;
        self
    }

    /// An error on `key` (relative to the table being validated; no file yet) of `kind`.
    pub fn rule(key: impl Into<String>, kind: InputErrorKind, message: impl Into<String>) -> Self {
        Self::key("", key, message).with_kind(kind)
    }

    /// The same error with its key prefixed by `table` (`table.key`; see [`join_key`]).
    pub fn within(self, table: &str) -> Self {
        InputError { key: self.key.map(|k| join_key(table, &k)), ..self }
    }
}

/// `table.key` (`key` alone when `table` is empty).
pub fn join_key(table: &str, key: &str) -> String {
    if table.is_empty() {
        key.to_string()
    } else {
        format!("{table}.{key}")
    }
}

/// The rules the `validate()` of the input types check; errors carry the key relative to
/// the table being validated (the caller prefixes the table with [`InputError::within`]).
pub mod rules {
    use super::{InputError, InputErrorKind};

    /// `Ok` when `v` is finite and `ok` holds, else an out-of-range error "`rule` (got v)".
    pub fn check(key: &str, v: f64, ok: bool, rule: &str) -> Result<(), InputError> {
        if v.is_finite() && ok {
            Ok(())
        } else {
            Err(InputError::rule(key, InputErrorKind::OutOfRange, format!("{rule} (got {v})")))
        }
    }

    /// [`check`] of `v > 0` ("must be finite and > 0 (unit)").
    pub fn positive(key: &str, v: f64, unit: &str) -> Result<(), InputError> {
        check(key, v, v > 0.0, &format!("must be finite and > 0 ({unit})"))
    }

    /// [`check`] of `v >= 0` ("must be finite and >= 0 (unit)").
    pub fn nonneg(key: &str, v: f64, unit: &str) -> Result<(), InputError> {
        check(key, v, v >= 0.0, &format!("must be finite and >= 0 ({unit})"))
    }
}

/// A controller design that could not be built for the context it was given.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("controller `{controller}`: {message}")]
pub struct ControlError {
    /// Controller name.
    pub controller: String,
    /// What went wrong, with the numbers.
    pub message: String,
}

impl ControlError {
    /// An error of controller `name`.
    pub fn new(controller: impl Into<String>, message: impl Into<String>) -> Self {
        Self { controller: controller.into(), message: message.into() }
    }
}

/// A simulation that could not be completed. Exit code 1.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SimError {
    /// More mode switches than allowed within one sample interval (chattering / Zeno).
    #[error("more than {limit} mode switches within one sample at t = {t} s (state {state:?}): chattering")]
    TooManySwitches {
        /// Time, s.
        t: f64,
        /// Limit in force.
        limit: usize,
        /// State (phi_r, w_r, phi_b, w_b).
        state: [f64; 4],
    },
    /// The state or a derivative became non-finite.
    #[error("state became non-finite at t = {t} s (state {state:?})")]
    NonFinite {
        /// Time, s.
        t: f64,
        /// State (phi_r, w_r, phi_b, w_b).
        state: [f64; 4],
    },
    /// The adaptive step size fell below its floor.
    #[error("step size underflow at t = {t} s (h = {h} s, state {state:?})")]
    StepUnderflow {
        /// Time, s.
        t: f64,
        /// Step size, s.
        h: f64,
        /// State (phi_r, w_r, phi_b, w_b).
        state: [f64; 4],
    },
    /// The plant is too stiff (or oscillates too fast) for the adaptive explicit
    /// integrator to reach the end of the run: its step proposals stayed so small that the
    /// rest of the run would need more than `budget` steps. `quantity` names the fastest
    /// rate of the plant's linear part (the parameter to check).
    #[error(
        "stiff plant at t = {t:.4} s: the adaptive step stays at {h:.3e} s, {steps:.2e} more steps to the end \
         (budget {budget:.0e}); fastest rate {quantity}; check these parameters (valid, but far outside \
         drillstring scales)"
    )]
    Stiff {
        /// Time, s.
        t: f64,
        /// The step size the integrator proposes, s.
        h: f64,
        /// Steps the rest of the run would need at that size.
        steps: f64,
        /// The budget they exceed.
        budget: f64,
        /// The fastest rate of the linear part and its parameters, e.g. `c_b/J_b = 1e12/0.0318 = 3.1e13 1/s`.
        quantity: String,
    },
    /// The controller could not be designed for the run's context.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// The run left its physical envelope (see `sim::setup::Envelope`): diverged.
    #[error("diverged at t = {t:.4} s ({quantity} = {value:e}, envelope {limit:e})")]
    Diverged {
        /// Time, s.
        t: f64,
        /// The quantity that left the envelope, with its unit.
        quantity: &'static str,
        /// Its value.
        value: f64,
        /// The envelope it left.
        limit: f64,
    },
    /// A controller produced a non-finite command.
    #[error("controller `{controller}` returned a non-finite command at t = {t} s")]
    BadCommand {
        /// Controller name.
        controller: String,
        /// Time, s.
        t: f64,
    },
    /// A steppable simulation was stepped after its end (or after a failure).
    #[error("the simulation has ended at t = {t} s: no further step")]
    Finished {
        /// Time of the end, s.
        t: f64,
    },
    /// `advance_to` was asked for an end time that is not after the current time or
    /// beyond the run's duration.
    #[error("advance_to({t_end}) at t = {t} s: the end must lie in (t, {duration}] s")]
    BadStep {
        /// Current time, s.
        t: f64,
        /// Requested end, s.
        t_end: f64,
        /// The run's duration, s.
        duration: f64,
    },
}

/// Any library error.
#[derive(Debug, Error)]
pub enum Error {
    /// Bad input (exit code 2).
    #[error(transparent)]
    Input(#[from] InputError),
    /// Failed run (exit code 1).
    #[error(transparent)]
    Sim(#[from] SimError),
    /// I/O while writing outputs (exit code 1).
    #[error("{path}: {source}")]
    Io {
        /// Path being written or read.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
}
