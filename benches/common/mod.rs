//! What the benches share: [`Frozen`], a plant solver that does no work, so that a run
//! on it measures the loop alone.

use stickslip::error::SimError;
use stickslip::plant::{HeldInput, Mode, Modes, NY};
use stickslip::sim::{PlantSolver, SolverStats, Stop};

/// A plant solver that does nothing: it jumps to every stop with its state held, both
/// bodies at `speed` rad/s (stuck at 0, slipping forward otherwise).
pub struct Frozen {
    t: f64,
    y: [f64; NY],
    speed: f64,
    input: Option<HeldInput>,
}

impl Frozen {
    /// A frozen plant whose two bodies turn at `speed`, rad/s, from its reset on.
    pub fn new(speed: f64) -> Self {
        Frozen { t: 0.0, y: [0.0; NY], speed, input: None }
    }
}

impl PlantSolver for Frozen {
    fn reset(&mut self, t0: f64, _t_end: f64, y0: [f64; NY], input: HeldInput) -> Modes {
        (self.t, self.y, self.input) = (t0, y0, Some(input));
        self.y[1] = self.speed;
        self.y[3] = self.speed;
        self.modes()
    }
    fn set_input(&mut self, input: HeldInput) -> bool {
        self.input = Some(input);
        false
    }
    fn advance(&mut self, t_stop: f64) -> Result<Stop, SimError> {
        self.t = t_stop;
        Ok(Stop::Reached)
    }
    fn time(&self) -> f64 {
        self.t
    }
    fn state(&self) -> [f64; NY] {
        self.y
    }
    fn modes(&self) -> Modes {
        let m = if self.speed == 0.0 { Mode::Stuck } else { Mode::Forward };
        Modes { r: m, b: m }
    }
    fn stats(&self) -> SolverStats {
        SolverStats::default()
    }
    fn input(&self) -> HeldInput {
        self.input.expect("reset before use")
    }
    fn surface_torque(&self) -> f64 {
        0.0
    }
    fn stored_energy(&self) -> f64 {
        0.0
    }
}
