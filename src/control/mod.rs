//! Controllers: the [`Controller`] trait, the data it sees ([`ControlContext`],
//! [`Tick`], [`Measurement`]) and returns ([`Command`]), and the serde-tagged
//! registry [`ControllerSpec`].
//!
//! # Adding a controller
//! 1. Write `src/control/my_law.rs` with a spec struct (`#[serde(deny_unknown_fields)]`,
//!    documented fields with units and defaults, a `validate()`), and a type that
//!    implements [`Controller`].
//! 2. Add one variant to [`ControllerSpec`] (`MyLaw(my_law::MyLawSpec)`, serde renames it
//!    to `kind = "my-law"`).
//! 3. Add one arm to [`ControllerSpec::build`] (and to `validate`/`requires`).

pub mod d_oskil;
pub mod mpc;
pub mod open_loop;
pub mod pid;
pub mod soft_speed;
pub mod soft_torque;
pub mod z_torque;

use serde::Deserialize;

use crate::error::ParamError;
use crate::plant::{BitFriction, Friction, PlantParams};

/// What a controller knows about the plant and the loop when it is (re)started.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlContext {
    /// Nominal plant parameters (what the controller was designed on; the simulated
    /// plant may differ in mismatch scenarios).
    pub plant: PlantParams,
    /// Nominal rotary-table friction levels (T_s,r, T_c,r), N·m.
    pub rotary_friction: (f64, f64),
    /// Nominal bit friction levels (T_s,b, T_c,b) at the initial WOB, N·m.
    pub bit_friction: (f64, f64),
    /// Nominal rotary friction law (law, T_s, T_c, gamma), N·m: what the controller is
    /// told; `[nominal]` may make it differ from the simulated plant.
    pub rotary_law: Friction,
    /// Nominal bit friction coefficients and law (mu_s, mu_c, R_b, gamma); torques at a
    /// WOB follow from [`BitFriction::at_wob`].
    pub bit_law: BitFriction,
    /// Sample time Ts, s.
    pub sample_time: f64,
    /// Surface speed reference at start, rad/s (None when the scenario sets none).
    pub speed_ref: Option<f64>,
    /// Weight on bit at start, N.
    pub wob: f64,
    /// Actuator torque range (u_min, u_max) in input units.
    pub u_range: (f64, f64),
    /// Actuator rate limit |du/dt| <= du_max, input units per second (infinite when none).
    pub du_max: f64,
    /// Delay of the downhole bit-speed sensor, s (None when the scenario installs none).
    pub bit_speed_delay: Option<f64>,
    /// The WOB actuator (None when the scenario has no `[actuators.wob]`).
    pub wob_actuator: Option<WobLimits>,
}

/// Limits of the WOB actuator (`[actuators.wob]`): the hoist follows the set-point with a
/// first-order lag, rate-limited and clipped to the band, advanced once per sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WobLimits {
    /// Time constant of the lag, s.
    pub time_constant: f64,
    /// Rate limit, N/s.
    pub rate_limit: f64,
    /// Lowest WOB, N.
    pub min: f64,
    /// Highest WOB, N.
    pub max: f64,
}

/// The sample being processed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// Sample index k (t = t0 + k·Ts).
    pub k: u64,
    /// Sample time t_k, s.
    pub t: f64,
    /// Speed reference in force, rad/s (None when the scenario sets none).
    pub speed_ref: Option<f64>,
}

/// What the sensors deliver at a sample. Only physically measured quantities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Surface (rotary-table) speed w_r, rad/s.
    pub surface_speed: f64,
    /// Surface angle phi_r, rad.
    pub surface_angle: f64,
    /// Surface string torque k(phi_r - phi_b) + c(w_r - w_b), N·m.
    pub surface_torque: f64,
    /// Motor torque applied during the last interval, N·m.
    pub motor_torque: f64,
    /// Weight on bit, N.
    pub wob: f64,
    /// Downhole bit speed (delayed, noisy), rad/s; None without a downhole sensor.
    pub bit_speed: Option<f64>,
}

/// A controller's output for the next interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Motor input u (T_m = k_m·u) requested; the loop applies actuator limits.
    pub u: f64,
    /// Optional weight-on-bit set-point, N (only where the scenario has a WOB actuator).
    pub wob: Option<f64>,
}

impl Command {
    /// Torque-only command.
    pub fn torque(u: f64) -> Self {
        Self { u, wob: None }
    }
}

/// A sampled-data controller. The loop calls [`Controller::reset`] once before the
/// first sample and [`Controller::update`] exactly once per sample; the returned
/// command is held (zero-order hold) until the next sample.
pub trait Controller: Send {
    /// Human-readable name (the controller file's stem in benchmarks).
    fn name(&self) -> &str;
    /// Restart with a fresh context (nominal plant, sample time, references). A design
    /// that cannot be built for this context (e.g. a Riccati equation without a
    /// stabilising solution) is an error, reported as a failed run, never a panic.
    fn reset(&mut self, ctx: &ControlContext) -> Result<(), ControlError>;
    /// Compute the command for the interval [t_k, t_k + Ts).
    fn update(&mut self, tick: Tick, y: &Measurement) -> Command;
    /// What the controller wants reported about the run (fallbacks, solver work), as
    /// key/value pairs; they appear in `run --json` and the benchmark rows.
    fn diagnostics(&self) -> ControllerDiagnostics {
        ControllerDiagnostics::default()
    }
}

/// A controller design that could not be built for the context it was given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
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

/// Per-run diagnostics of a controller: the number of fallbacks to a safe command
/// (every controller has it; 0 for laws that cannot fail) and any other named values
/// (e.g. MPC: `qp_iterations_mean`, `slack_max`), reported in declaration order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ControllerDiagnostics {
    /// Times the controller fell back to a safe command (e.g. a failed QP solve).
    pub fallbacks: u64,
    /// Further named values (key, value); keys are snake_case with their unit suffix.
    pub values: Vec<(&'static str, f64)>,
}

/// Signals a controller may need from the scenario's sensors and actuators.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Requirements {
    /// Needs the downhole bit-speed sensor.
    pub bit_speed: bool,
    /// Needs a speed reference (`operation.speed_ref`).
    pub speed_ref: bool,
    /// Needs the WOB actuator.
    pub wob_actuator: bool,
}

/// Controller specification as written in a controller file or a scenario's
/// `[controller]` table: `kind = "..."` selects the variant.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ControllerSpec {
    /// Constant input u.
    OpenLoop(open_loop::OpenLoopSpec),
    /// PID on rotary speed.
    Pid(pid::PidSpec),
    /// Soft-torque rotary system (Jansen & van den Steen 1995).
    SoftTorque(soft_torque::SoftTorqueSpec),
    /// Impedance-tuned PI (Kyllingstad & Nessjøen 2009).
    SoftSpeed(soft_speed::SoftSpeedSpec),
    /// Pipe-torque corrected speed loop (Dwars 2015).
    ZTorque(z_torque::ZTorqueSpec),
    /// Model predictive control on Clarabel with Kalman estimation.
    Mpc(mpc::MpcSpec),
    /// WOB modulation on a bit-speed observer (Canudas-de-Wit et al. 2008).
    DOskil(d_oskil::DOskilSpec),
}

impl ControllerSpec {
    /// The kinds known, as written in files.
    pub const KINDS: &'static [&'static str] =
        &["open-loop", "pid", "soft-torque", "soft-speed", "z-torque", "mpc", "d-oskil"];

    /// The `kind` string of this spec.
    pub fn kind(&self) -> &'static str {
        match self {
            ControllerSpec::OpenLoop(_) => "open-loop",
            ControllerSpec::Pid(_) => "pid",
            ControllerSpec::SoftTorque(_) => "soft-torque",
            ControllerSpec::SoftSpeed(_) => "soft-speed",
            ControllerSpec::ZTorque(_) => "z-torque",
            ControllerSpec::Mpc(_) => "mpc",
            ControllerSpec::DOskil(_) => "d-oskil",
        }
    }

    /// Checks the spec's values; the error key is the field name.
    pub fn validate(&self) -> Result<(), ParamError> {
        match self {
            ControllerSpec::OpenLoop(s) => s.validate(),
            ControllerSpec::Pid(s) => s.validate(),
            ControllerSpec::SoftTorque(s) => s.validate(),
            ControllerSpec::SoftSpeed(s) => s.validate(),
            ControllerSpec::ZTorque(s) => s.validate(),
            ControllerSpec::Mpc(s) => s.validate(),
            ControllerSpec::DOskil(s) => s.validate(),
        }
    }

    /// Signals this controller needs.
    pub fn requires(&self) -> Requirements {
        match self {
            ControllerSpec::OpenLoop(_) => Requirements::default(),
            ControllerSpec::Mpc(s) => s.requires(),
            ControllerSpec::DOskil(s) => s.requires(),
            ControllerSpec::Pid(_)
            | ControllerSpec::SoftTorque(_)
            | ControllerSpec::SoftSpeed(_)
            | ControllerSpec::ZTorque(_) => Requirements { speed_ref: true, ..Requirements::default() },
        }
    }

    /// Builds the controller. `name` is how it is reported.
    pub fn build(&self, name: &str) -> Box<dyn Controller> {
        match self {
            ControllerSpec::OpenLoop(s) => Box::new(open_loop::OpenLoop::new(name, s.clone())),
            ControllerSpec::Pid(s) => Box::new(pid::Pid::new(name, s.clone())),
            ControllerSpec::SoftTorque(s) => Box::new(soft_torque::SoftTorque::new(name, s.clone())),
            ControllerSpec::SoftSpeed(s) => Box::new(soft_speed::SoftSpeed::new(name, s.clone())),
            ControllerSpec::ZTorque(s) => Box::new(z_torque::ZTorque::new(name, s.clone())),
            ControllerSpec::Mpc(s) => Box::new(mpc::Mpc::new(name, s.clone())),
            ControllerSpec::DOskil(s) => Box::new(d_oskil::DOskil::new(name, s.clone())),
        }
    }
}

/// Something that can build a controller for a run: a registered kind with its spec, or a
/// law defined outside the crate (see `examples/custom_controller.rs`).
pub trait ControllerFactory: Send + Sync {
    /// Reported name (file stem / user label).
    fn name(&self) -> &str;
    /// Signals the controller needs (checked before the run).
    fn requires(&self) -> Requirements;
    /// A fresh controller.
    fn build(&self) -> Box<dyn Controller>;
}
