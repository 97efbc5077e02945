//! The [`Stepper`] of the FMU over the plant solvers, until `engine::Simulation`
//! (the steppable loop of the one-type issue) replaces it.
//!
//! TEMPORARY: the torque actuator and the sensors act once per `advance_to` (one
//! communication step = one sample), the measured signals are the true ones, the WOB
//! actuator and in-step schedule steps are not modelled.

use super::runtime::{FmuError, Outputs, Stepper};
use crate::control::Command;
use crate::engine::sim_setup;
use crate::error::SimError;
use crate::plant::drillstring::ix;
use crate::plant::{HeldInput, Mode, NY};
use crate::sim::actuators::TorqueActuator;
use crate::sim::string_solver::ChainSolver;
use crate::sim::{EventSolver, FixedStepSolver, PlantSolver, Settings, SimSetup, SolverSetup, Stop};
use crate::sim::chain_fixed::ChainFixedStepSolver;
use crate::spec::ScenarioSpec;

/// The stepper of a scenario (the [`super::runtime::StepperFactory`] of the FMU).
pub fn stepper(spec: &ScenarioSpec, horizon: f64) -> Result<Box<dyn Stepper>, FmuError> {
    let setup = sim_setup(spec);
    let solver: Box<dyn PlantSolver + Send> = match (&setup.string, setup.solver) {
        (Some(sp), SolverSetup::FixedStep { h }) => Box::new(ChainFixedStepSolver::for_string(sp, h)),
        (Some(sp), _) => Box::new(ChainSolver::for_string(sp)),
        (None, SolverSetup::Exact) => Box::new(ChainSolver::two_inertia(&setup.plant)),
        (None, SolverSetup::Event { rtol, atol }) => {
            Box::new(EventSolver::new(setup.plant, Settings { rtol, atol, ..Settings::default() }))
        }
        (None, SolverSetup::FixedStep { h }) => Box::new(FixedStepSolver::new(setup.plant, h)),
    };
    let mut s = SolverStepper { torque: TorqueActuator::new(setup.torque), setup, solver, u: 0.0, wob: 0.0, max: 0.0, min: 0.0, stuck: 0.0 };
    s.wob = s.setup.schedule.at(0.0).wob;
    let mut y0 = [0.0; NY];
    y0[..4].copy_from_slice(&s.setup.initial);
    let input = s.held(0.0);
    s.solver.reset(0.0, horizon, y0, input);
    s.max = y0[ix::W_B];
    s.min = y0[ix::W_B];
    Ok(Box::new(s))
}

struct SolverStepper {
    setup: SimSetup,
    solver: Box<dyn PlantSolver + Send>,
    torque: TorqueActuator,
    u: f64,
    wob: f64,
    max: f64,
    min: f64,
    stuck: f64,
}

impl SolverStepper {
    fn held(&self, t: f64) -> HeldInput {
        HeldInput {
            t_m: self.setup.plant.k_m * self.u,
            rotary: self.setup.rotary,
            bit: self.setup.bit_coefficients_at(t).at_wob(self.wob),
        }
    }
}

impl Stepper for SolverStepper {
    fn time(&self) -> f64 {
        self.solver.time()
    }

    fn outputs(&self) -> Outputs {
        let y = self.solver.state();
        let m = self.solver.modes();
        Outputs {
            surface_speed: y[ix::W_R],
            surface_angle: y[ix::PHI_R],
            string_torque: self.solver.surface_torque(),
            motor_torque: self.setup.plant.k_m * self.u,
            wob: self.wob,
            bit_speed_measured: self.setup.sensors.bit_speed.map(|_| y[ix::W_B]),
            w_r: y[ix::W_R],
            w_b: y[ix::W_B],
            phi_r: y[ix::PHI_R],
            phi_b: y[ix::PHI_B],
            bit_speed_max: self.max,
            bit_speed_min: self.min,
            bit_stuck_time: self.stuck,
            energy_input: y[4],
            mode_r: m.r.code(),
            mode_b: m.b.code(),
        }
    }

    fn advance_to(&mut self, t_end: f64, cmd: Command) -> Result<(), SimError> {
        let t0 = self.solver.time();
        self.u = self.torque.apply(cmd.u, t_end - t0).value;
        self.wob = self.setup.schedule.at(t0).wob;
        let input = self.held(t0);
        self.solver.set_input(input);
        let w = self.solver.state()[ix::W_B];
        (self.max, self.min) = (w, w);
        loop {
            let (t, stuck) = (self.solver.time(), self.solver.modes().b == Mode::Stuck);
            let stop = self.solver.advance(t_end)?;
            if stuck {
                self.stuck += self.solver.time() - t;
            }
            let w = self.solver.state()[ix::W_B];
            self.max = self.max.max(w);
            self.min = self.min.min(w);
            if stop == Stop::Reached {
                return Ok(());
            }
        }
    }
}
