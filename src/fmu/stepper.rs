//! The FMU's [`Stepper`]: [`engine::Simulation`](crate::engine::Simulation), the
//! steppable closed loop of a scenario without its controller (the same solver,
//! sensors with delay and noise, actuator limits, schedule and divergence envelope as
//! `stickslip run`). A communication step that is exactly the next controller sample
//! is [`Simulation::step`](crate::sim::Stepper::step), bit for bit the loop of `run`;
//! any other is [`advance_to`](crate::sim::Stepper::advance_to) (its docs define the
//! actuator rate limit, the WOB hoist and the sampled bit-speed channel over an
//! interval that is not the sample time).

use super::runtime::{FmuError, FmuStatus, Outputs, Stepper};
use crate::control::Command;
use crate::engine::Simulation;
use crate::error::SimError;
use crate::input::{ScenarioSpec, MAX_SAMPLES};
use crate::plant::Mode;
use crate::sim::{LoopOptions, PlantSolver};

/// The stepper of a scenario run to `horizon` seconds (the
/// [`super::runtime::StepperFactory`] of the FMU): the scenario with `sim.duration` =
/// `horizon` (the FMU does not use the metrics window).
pub fn stepper(spec: &ScenarioSpec, horizon: f64) -> Result<Box<dyn Stepper>, FmuError> {
    let mut spec = spec.clone();
    if !(horizon.is_finite() && horizon > 0.0 && horizon / spec.sim.sample_time <= MAX_SAMPLES) {
        return Err(FmuError {
            status: FmuStatus::Error,
            message: format!(
                "stopTime = {horizon}: must be finite, > 0 and at most {MAX_SAMPLES:e} sample times ({} s each)",
                spec.sim.sample_time
            ),
        });
    }
    spec.sim.duration = horizon;
    let opts = LoopOptions { time_updates: false, record_nodes: false };
    let sim = Simulation::new(&spec, &opts)
        .map_err(|e| FmuError { status: FmuStatus::Error, message: format!("the initial state: {e}") })?;
    let y = sim.truth();
    let rows = sim.trace().t.len();
    Ok(Box::new(SimStepper {
        rows,
        last_t: y.t,
        last_stuck: y.mode_b == Mode::Stuck,
        stuck: 0.0,
        max: y.w_b,
        min: y.w_b,
        sim,
    }))
}

struct SimStepper {
    sim: Simulation,
    /// Trace rows already accounted for in `stuck`, `max`, `min` (the loop writes a row per
    /// sample and per event or bit-speed extremum; the modes of a row hold until the next).
    rows: usize,
    /// Time and bit mode (stuck?) of the last row accounted for.
    last_t: f64,
    last_stuck: bool,
    /// Time the bit has been stuck since t = 0, s.
    stuck: f64,
    /// Bit-speed extrema over the last communication step, rad/s.
    max: f64,
    min: f64,
}

impl SimStepper {
    /// Time of controller sample `k` (the run's end for k >= n), as the loop computes it.
    fn grid(&self, k: u64) -> f64 {
        if k < self.sim.samples() {
            k as f64 * self.sim.setup().timing.sample_time
        } else {
            self.sim.setup().timing.duration
        }
    }

    /// Folds the trace rows written by the last step (samples, events, bit-speed
    /// extrema) into the stuck time and the step's extrema: the modes of a row hold
    /// until the next row, so the stuck time is exact.
    fn account(&mut self, w0: f64) {
        let tr = self.sim.trace();
        let (mut max, mut min) = (w0, w0);
        for j in self.rows..tr.t.len() {
            if self.last_stuck {
                self.stuck += tr.t[j] - self.last_t;
            }
            self.last_t = tr.t[j];
            self.last_stuck = tr.mode_b[j] == 0;
            max = max.max(tr.w_b[j]);
            min = min.min(tr.w_b[j]);
        }
        self.rows = tr.t.len();
        (self.max, self.min) = (max, min);
    }
}

impl Stepper for SimStepper {
    fn time(&self) -> f64 {
        self.sim.t()
    }

    fn outputs(&self) -> Outputs {
        let m = self.sim.measurement();
        let y = self.sim.truth();
        Outputs {
            surface_speed: m.surface_speed,
            surface_angle: m.surface_angle,
            string_torque: m.surface_torque,
            motor_torque: m.motor_torque,
            wob: m.wob,
            bit_speed_measured: m.bit_speed,
            w_r: y.w_r,
            w_b: y.w_b,
            phi_r: y.phi_r,
            phi_b: y.phi_b,
            bit_speed_max: self.max,
            bit_speed_min: self.min,
            bit_stuck_time: self.stuck + if self.last_stuck { y.t - self.last_t } else { 0.0 },
            energy_input: self.sim.solver().state()[4],
            mode_r: y.mode_r.code(),
            mode_b: y.mode_b.code(),
        }
    }

    fn advance_to(&mut self, t_end: f64, cmd: Command) -> Result<(), SimError> {
        let w0 = self.sim.truth().w_b;
        let k = self.sim.tick().k;
        if self.sim.t() == self.grid(k) && t_end == self.grid(k + 1) {
            self.sim.step(cmd)?;
        } else {
            self.sim.advance_to(t_end, cmd)?;
        }
        self.account(w0);
        Ok(())
    }

    fn horizon(&self) -> f64 {
        self.sim.setup().timing.duration
    }
}
