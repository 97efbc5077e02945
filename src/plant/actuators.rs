//! The rig's actuators as data: the top-drive rating ([`TorqueLimits`]) and the WOB
//! hoist ([`WobHoist`], with its per-sample lag law). The loop's stateful torque
//! actuator is `sim::actuators::TorqueActuator`; the controller is told the same types.

use serde::Deserialize;

use crate::error::rules::{check, positive};
use crate::error::{InputError, InputErrorKind};

/// Limits of the torque actuator on the motor input u (T_m = k_m·u): the top-drive
/// rating, `[plant]` u_min, u_max, du_max of a scenario file (each optional).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueLimits {
    /// Lower bound on u (default -inf).
    pub u_min: f64,
    /// Upper bound on u (default +inf).
    pub u_max: f64,
    /// Rate limit |du/dt|, input units per second (default +inf).
    pub du_max: f64,
}

impl Default for TorqueLimits {
    fn default() -> Self {
        Self { u_min: f64::NEG_INFINITY, u_max: f64::INFINITY, du_max: f64::INFINITY }
    }
}

const OMIT: &str = "; omit it for no limit";

impl TorqueLimits {
    /// Checks u_min < u_max and du_max > 0 (keys relative to `[plant]`; infinite = no limit).
    pub fn validate(&self) -> Result<(), InputError> {
        let (lo, hi, rate) = (self.u_min, self.u_max, self.du_max);
        let (key, msg) = match () {
            _ if lo.is_nan() || lo == f64::INFINITY => ("u_min", format!("must be a finite number (got {lo}){OMIT}")),
            _ if hi.is_nan() || hi == f64::NEG_INFINITY => {
                ("u_max", format!("must be a finite number (got {hi}){OMIT}"))
            }
            _ if lo >= hi => ("u_max", format!("must be > plant.u_min = {lo} (got {hi})")),
            _ if rate.is_nan() || rate <= 0.0 => {
                ("du_max", format!("must be > 0, input units per second (got {rate})"))
            }
            _ => return Ok(()),
        };
        Err(InputError::rule(key, InputErrorKind::OutOfRange, msg))
    }
}

/// The input an actuator applies for the next interval, and whether it was at a limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Applied {
    /// Applied value.
    pub value: f64,
    /// The loop clamped the command, or the applied value sits on a range bound or
    /// moved by the full rate (controllers that saturate their own output never ask
    /// for more than the actuator gives, and still count as limited).
    pub at_limit: bool,
}

/// The WOB hoist (`[actuators.wob]`: WOB as a controlled input): follows the set-point
/// with a first-order lag, rate-limited and clipped to the band, advanced once per
/// sample. What the controller is told of it too ([`ControlContext`](crate::control::ControlContext)).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WobHoist {
    /// `time_constant` of the lag, s (> 0), required.
    pub time_constant: f64,
    /// `rate_limit`, N/s (> 0), required.
    pub rate_limit: f64,
    /// `min`: lowest WOB, N (> 0), required.
    pub min: f64,
    /// `max`: highest WOB, N (> min), required.
    pub max: f64,
}

impl WobHoist {
    /// Checks `[actuators.wob]` (keys relative to it).
    pub fn validate(&self) -> Result<(), InputError> {
        positive("time_constant", self.time_constant, "s")?;
        positive("rate_limit", self.rate_limit, "N/s")?;
        positive("min", self.min, "N")?;
        check("max", self.max, self.max > self.min, "must be finite and > actuators.wob.min")
    }

    /// The WOB after one sample interval `ts` from `wob` towards `set_point`: the
    /// exact ZOH step of the lag (alpha = 1 - exp(-ts/tau)), rate-limited, banded.
    pub fn step(&self, wob: f64, set_point: f64, ts: f64) -> Applied {
        let alpha = 1.0 - (-ts / self.time_constant).exp();
        let step = alpha * (set_point - wob);
        let lim = self.rate_limit * ts;
        let next = (wob + step.clamp(-lim, lim)).clamp(self.min, self.max);
        Applied { value: next, at_limit: (next - (wob + step)).abs() > 1e-12 * wob.abs().max(1.0) }
    }
}
