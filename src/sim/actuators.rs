//! The actuators of the loop: the top-drive torque (range and rate limits, applied to
//! the controller's command once per sample) and the WOB hoist (first-order lag,
//! rate limit and band, advanced once per sample; [`WobHoist::step`]).

pub use crate::plant::actuators::{Applied, TorqueLimits, WobHoist};

/// The torque actuator's state: the input applied over the last interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueActuator {
    limits: TorqueLimits,
    prev: f64,
    started: bool,
}

impl TorqueActuator {
    /// An actuator at rest (u = 0 before the first sample).
    pub fn new(limits: TorqueLimits) -> Self {
        TorqueActuator { limits, prev: 0.0, started: false }
    }

    /// Applies command `u` for an interval of `ts` seconds: rate limit against the
    /// previous applied input (from 0 at the first sample only when the rate is
    /// limited), then the range.
    pub fn apply(&mut self, u_cmd: f64, ts: f64) -> Applied {
        let a = &self.limits;
        if a.u_min == f64::NEG_INFINITY && a.u_max == f64::INFINITY && a.du_max == f64::INFINITY {
            // No limit: the clamps below return u_cmd and no test can be at a limit.
            self.started = true;
            self.prev = u_cmd;
            return Applied { value: u_cmd, at_limit: false };
        }
        let mut u = u_cmd;
        if self.started || a.du_max.is_finite() {
            let du = a.du_max * ts;
            u = u.clamp(self.prev - du, self.prev + du);
        }
        u = u.clamp(a.u_min, a.u_max);
        let tol = 1e-9 * u.abs().max(1.0);
        let on_range = (u - a.u_min).abs() <= tol || (a.u_max - u).abs() <= tol;
        let on_rate = a.du_max.is_finite() && (u - self.prev).abs() >= a.du_max * ts - tol;
        let clamped = (u - u_cmd).abs() > 1e-12 * u_cmd.abs().max(1.0);
        self.started = true;
        self.prev = u;
        Applied { value: u, at_limit: clamped || on_range || on_rate }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_then_range() {
        let mut a = TorqueActuator::new(TorqueLimits { u_min: -1.0, u_max: 5.0, du_max: 10.0 });
        // First sample from rest: at most 10 * 0.1 = 1.
        assert_eq!(a.apply(3.0, 0.1), Applied { value: 1.0, at_limit: true });
        assert_eq!(a.apply(1.5, 0.1), Applied { value: 1.5, at_limit: false });
        let r = a.apply(100.0, 1.0);
        assert_eq!(r, Applied { value: 5.0, at_limit: true });
    }

    #[test]
    fn unlimited_actuator_passes_the_command() {
        let mut a = TorqueActuator::new(TorqueLimits::default());
        assert_eq!(a.apply(-7.25, 0.01), Applied { value: -7.25, at_limit: false });
        assert_eq!(a.apply(1e6, 0.01), Applied { value: 1e6, at_limit: false });
    }

    #[test]
    fn hoist_lag_is_the_exact_zoh_step() {
        let h = WobHoist { time_constant: 2.0, rate_limit: 1e9, min: 0.0, max: 1e9 };
        let r = h.step(100.0, 200.0, 0.5);
        let expect = 100.0 + 100.0 * (1.0 - (-0.25f64).exp());
        assert!((r.value - expect).abs() < 1e-12 && !r.at_limit);
        let slow = WobHoist { rate_limit: 10.0, ..h };
        assert_eq!(slow.step(100.0, 200.0, 0.5), Applied { value: 105.0, at_limit: true });
    }
}
