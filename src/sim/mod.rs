//! Time stepping: the adaptive integrator, event location, the plant solvers, the
//! closed loop and the trace. No physics constants live here.

pub mod actuators;
pub(crate) mod affine;
pub mod chain_fixed;
pub mod closed_loop;
pub mod drive_loop;
pub(crate) mod events;
pub(crate) mod integrator;
pub mod noise;
pub mod sensors;
pub mod setup;
pub mod solver;
pub mod string_solver;
pub mod trace;
pub mod well_solver;

pub use chain_fixed::ChainFixedStepSolver;
pub use closed_loop::{
    drive, run, run_with, solver_for, AnySolver, Diagnostics, LoopOptions, RunOutput, Stepper, Truth, UpdateTimer,
};
pub use integrator::Settings;
pub use setup::{Envelope, Schedule, ScheduleStep, SimSetup, SolverSetup, Timing};
pub use solver::{EventSolver, MotorLog, PlantSolver, Snapshot, SolverStats, Stop};
pub use trace::{Row, Trace};
