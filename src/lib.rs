//! # stickslip
//!
//! A workbench for controllers that suppress stick-slip vibration in oilwell
//! drillstrings, built on the 2-DOF torsional model of Navarro-López & Suárez
//! (the seed paper; equation numbers (N) refer to it).
//!
//! ## The model
//! State x = (phi_r, w_r, phi_b, w_b). The rotary table J_r and the bit J_b are
//! coupled by a string of stiffness k and damping c (eq. (1)/(4)):
//! J_r w_r' = T_m - c(w_r - w_b) - k(phi_r - phi_b) - c_r w_r - T_f,r and
//! J_b w_b' = c(w_r - w_b) + k(phi_r - phi_b) - c_b w_b - T_f,b, with T_m = k_m·u.
//! Dry friction at each end has a static limit T_s and a slip law f(|w|):
//! Coulomb (5), quotient (8) or exponential (9); at the bit T_s = mu_s·Wob·R_b and
//! T_c = mu_c·Wob·R_b. Each inertia is stuck (w = 0 exactly, friction balancing the
//! external torque (6)), or slipping forward/backward; switches are located as events
//! on the dense output of an adaptive DOPRI5 ([`sim::EventSolver`]).
//!
//! ## Layout
//! Each layer imports only those below it (no cycle; `python3 tools/check-import-cycles.py`
//! checks every directory level, `cargo test --test import_cycles` runs it):
//! ```text
//! main.rs     CLI: parse, call the library, print; progress bars are engine observers
//! report/     benchmark.md/.csv/.json, paper.md, string-vs-two-inertia (one verdict enum)
//! analysis/   stability maps (Routh-Hurwitz (17)), sweeps + merge (through the engine), modes
//! engine/     Job = scenario + controller source -> run_many -> RunStatus (ok / n/a / failed);
//!             build.rs: spec -> SimSetup + ControlContext, and the rules only the built
//!             solver knows; columns.rs: the one column model
//! input/      scenario and controller files -> validated specs (serde); --set overrides; a
//!             table that is a simulator or controller type deserializes into that type
//! metrics.rs  every metric over the window
//! sim/        plant solvers (event-driven, fixed-step Karnopp, n-element string), THE closed
//!             loop, sensors, actuators, SimSetup (plain data; knows no file format)
//! control/    Controller trait, registry (a kind = one file + one line), the controllers;
//!             common.rs: the PID core and helpers the classical laws share
//! plant/      physics: parameters, friction laws (5), (8), (9), model (4), string, linear
//!             (11)-(17), the rig's actuators (TorqueLimits, WobHoist)
//! plot.rs     the one SVG stack (plotters): line plots, heat maps, small multiples, category grids
//! io.rs       atomic output files
//! error.rs    the error types (ParamError, InputError, ControlError, SimError, and Error that
//!             wraps them, also [`Error`] at the crate root); imports nothing of the crate
//! ```
//! [`prelude`] re-exports what a script or an outside controller needs.
//!
//! ## Example
//! ```
//! use stickslip::engine as runner;
//! use stickslip::input::ScenarioSpec;
//! use stickslip::sim::LoopOptions;
//!
//! let text = std::fs::read_to_string("scenarios/paper-fig3-u7.4.toml").unwrap();
//! // Fig. 3 (2) of the paper, shortened to 60 s with the window at [30, 60] s.
//! let sets = ["sim.duration=60".to_string(), "sim.window=[30,60]".to_string()];
//! let spec = ScenarioSpec::from_toml_str(&text, "paper-fig3-u7.4.toml", &sets).unwrap();
//! let run = runner::run(&spec, None, &LoopOptions::default()).unwrap();
//! let m = &run.summary.metrics;
//! assert!(m.bit_sticks);                       // stick-slip at the bit
//! assert!(m.speed_ratio.is_none());            // max/min is infinite when the bit sticks
//! assert!(m.bit_speed_max > 5.0 * m.bit_speed_mean);
//! // Energy in = stored + dissipated, to solver accuracy.
//! assert!(run.summary.energy_balance_relative < 1e-8);
//! println!("stick-slip period {:.3} s", m.stick_slip_period.unwrap());
//! ```

pub mod analysis;
pub mod control;
pub mod engine;
pub mod error;
pub mod fmu;
pub mod input;
pub mod io;
pub mod metrics;
pub mod plant;
pub mod plot;
pub mod report;
pub mod sim;

/// Any library error (defined in [`error`] beside the leaf errors it wraps).
pub use error::Error;

/// What a script or a controller written outside the crate needs, in one import.
pub mod prelude {
    pub use crate::control::{
        Command, ControlContext, ControlError, Controller, ControllerDiagnostics, ControllerFactory, ControllerSpec,
        Measurement, NamedSpec, Requirements, ScenarioController, Tick,
    };
    pub use crate::engine::{run_many, run_one, EngineOptions, Finished, Job, Observer, RunStatus, RunSummary, Silent};
    pub use crate::error::{InputError, SimError};
    pub use crate::input::{load_controller, load_controller_with, ScenarioSpec};
    pub use crate::sim::LoopOptions;
    pub use crate::Error;
}
