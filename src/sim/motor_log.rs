//! [`MotorLogger`]: a decorator over any [`PlantSolver`] that integrates the motor torque
//! the plant is given, ∫T_m dt and ∫T_m² dt, and keeps its peak, so that the loop can
//! record the torque of a drive that changes it between the loop's stops (the top
//! drive's inner loop, [`super::drive_loop`], sets it every 2 ms while the loop samples
//! every Ts). The held input is piecewise constant between the wrapped solver's stops, so
//! the integrals are exact sums of T_m·Δt and T_m²·Δt over the intervals the solver
//! advanced (rounding only). Everything else is the wrapped solver's.

use super::solver::{MotorLog, PlantSolver, Snapshot, SolverStats, Stop};
use crate::error::SimError;
use crate::plant::{HeldInput, Modes, NY};

/// The wrapped solver with its motor torque integrated (module docs).
#[derive(Debug, Clone)]
pub struct MotorLogger<S> {
    inner: S,
    /// The held input's motor torque, N·m.
    t_m: f64,
    /// ∫ T_m dt since the reset, N·m·s.
    integral: f64,
    /// ∫ T_m² dt since the reset, N²·m²·s.
    square_integral: f64,
    /// max |T_m| applied for a positive time since the last [`PlantSolver::motor_log`], N·m.
    peak: f64,
}

impl<S: PlantSolver> MotorLogger<S> {
    /// `inner`, logged.
    pub fn new(inner: S) -> Self {
        MotorLogger { inner, t_m: 0.0, integral: 0.0, square_integral: 0.0, peak: 0.0 }
    }
}

impl<S: PlantSolver> PlantSolver for MotorLogger<S> {
    fn reset(&mut self, t0: f64, t_end: f64, y0: [f64; NY], input: HeldInput) -> Modes {
        (self.t_m, self.integral, self.square_integral, self.peak) = (input.t_m, 0.0, 0.0, 0.0);
        self.inner.reset(t0, t_end, y0, input)
    }
    fn set_input(&mut self, input: HeldInput) -> bool {
        self.t_m = input.t_m;
        self.inner.set_input(input)
    }
    fn advance(&mut self, t_stop: f64) -> Result<Stop, SimError> {
        let t0 = self.inner.time();
        let stop = self.inner.advance(t_stop);
        let dt = self.inner.time() - t0;
        if dt > 0.0 {
            self.integral += self.t_m * dt;
            self.square_integral += self.t_m * self.t_m * dt;
            self.peak = self.peak.max(self.t_m.abs());
        }
        stop
    }
    fn time(&self) -> f64 {
        self.inner.time()
    }
    fn state(&self) -> [f64; NY] {
        self.inner.state()
    }
    fn modes(&self) -> Modes {
        self.inner.modes()
    }
    fn stats(&self) -> SolverStats {
        self.inner.stats()
    }
    fn input(&self) -> HeldInput {
        self.inner.input()
    }
    fn surface_torque(&self) -> f64 {
        self.inner.surface_torque()
    }
    fn stored_energy(&self) -> f64 {
        self.inner.stored_energy()
    }
    fn string_node_speeds(&self) -> Option<&[f64]> {
        self.inner.string_node_speeds()
    }
    fn snapshot(&self) -> Snapshot {
        self.inner.snapshot()
    }
    fn motor_log(&mut self) -> Option<MotorLog> {
        let log =
            MotorLog { t_m: self.t_m, integral: self.integral, square_integral: self.square_integral, peak: self.peak };
        self.peak = 0.0;
        Some(log)
    }
}
