//! Time stepping: the adaptive integrator, event location, the plant solvers, the
//! closed loop and the trace. No physics constants live here.

pub mod closed_loop;
pub mod events;
pub mod integrator;
pub mod noise;
pub mod solver;
pub mod string_solver;
pub mod trace;

pub use closed_loop::{run, run_with, Diagnostics, LoopOptions, RunOutput};
pub use solver::{EventSolver, FixedStepSolver, PlantSolver, SolverStats, Stop};
pub use trace::{Row, Trace};
