//! `mpc`: constrained model predictive control of the top-drive torque, solved by
//! Clarabel every sample, with offset-free Kalman estimation from the surface signals
//! (and, optionally, the delayed downhole bit speed).
//!
//! - [`model`]: the reduced slip model (11) with the corrected linearisation (16) of the
//!   *nominal friction laws* (law, T_s, T_c, gamma at both ends, from the context), two
//!   integrating torque disturbances (rotary and bit side); exact ZOH discretisation.
//! - [`estimator`]: steady-state Kalman filter (DARE) with as many integrating
//!   disturbances as measured outputs (d_r, d_b; plus the bit-speed sensor bias with the
//!   downhole channel), detectability checked; delay by state augmentation.
//! - [`linear`]: the linear model (dynamic size) the filter and the QP work on, from
//!   either; [`modal`]: the reduced modal model of the n-element string.
//! - [`qp`]: condensed QP (move blocking, hard u and du bounds, soft w_b >= w_min at every
//!   prediction step, terminal cost from the DARE of the linearised model), Clarabel
//!   solver built once per linearisation, q and b updated each sample.
//!
//! # Linearisation
//! The slip laws are linearised at the speed the string is going to: the set-point
//! (slip equilibrium w_r = w_b = r), and at the WOB measured. The model (and with it the
//! filter gain, the QP matrices and the Clarabel solver) is rebuilt when a slip-law
//! slope at the set-point differs from the model's by more than 5 % of the total damping
//! ([`RELINEARISE_SLOPE_SHIFT`]) or, torque-only, when the measured WOB moves by more
//! than 2 % from the WOB of the linearisation; the horizon is at most 2.4 free torsional
//! periods ([`model::torsional_period`]), so one rebuild costs < 1 ms; the estimate is carried over with the disturbances re-expressed
//! so that the total friction torque at the estimated speeds is unchanged. (Not a
//! successive linearisation along the previous plan: that needs a new P and A, hence a
//! new KKT factorisation pattern setup, every sample, which the 60 us budget does not
//! allow with Clarabel; between rebuilds the disturbance states absorb the curvature of
//! the law away from the set-point.)
//!
//! # On the n-element string
//! With `plant.model = "string"` the MPC predicts with the reduced modal model of the
//! nominal string ([`modal`], issue 19: the rigid rotation and the undamped modes below
//! `modal.cutoff_hz` = 2 Hz, Galerkin projection of the chain linearised at the
//! set-point: top inertia, pipe elements, BHA/bit, the friction slopes at both ends, the
//! slipping wellbore friction as a constant load; the truncation error is derived and
//! bounded there) and estimates its state with the steady-state Kalman filter of the
//! same model ([`estimator`], gain from the filter DARE). It is evaluated on the full
//! chain (60 to 1,000 elements). `modal.enabled = false` restores the equivalent
//! two-inertia prediction (lowest mode matched, [`super::StringInfo`]) that failed on
//! the pipe's higher modes. The noise covariances on the string (levels relative to the
//! speed scale w_s = r and the torque scale T_s of [`torque_scale`], which adds the
//! wellbore break-off torque (27) to the end friction):
//! - measurement: surface speed `estimator.speed_noise`·w_s, surface torque
//!   `estimator.string_torque_noise`·T_s (0.5 in `controllers/mpc.toml`: the top
//!   element's torque still carries the modes above the cut-off, several kN·m at 2-5 Hz
//!   on the undamped strings; read as a bit disturbance they drove d_b), bit speed
//!   `estimator.bit_speed_noise`·w_s;
//! - process: white torque at the top node and at the bit node, intensity
//!   (`process_torque`·T_s)² per Hz each, entering mode i through phi_i(0) and phi_i(N);
//!   random walks of d_r and d_b at `rotary_disturbance_rate`·T_s and
//!   `disturbance_rate`·T_s per sqrt(s); exact discretisation by Van Loan.
//!
//! Settings that apply on the string only (the two-inertia path is unchanged), each
//! against a failure measured on the shipped string scenarios:
//! - the disturbances handed to the target calculation and the QP are re-expressed at
//!   the set-point ([`Mpc`]'s `at_set_point`): the filter's d also carries the nominal
//!   law's curvature f(w) - tangent(w) at the estimated speed w above r; on a
//!   velocity-weakening law that is |s|·(w - r) and, kept as a constant in the holding
//!   input at r, it feeds back positively (faster, larger d, more torque);
//! - the slip laws are re-linearised at the low-passed measured surface speed (time
//!   constant one lowest-mode period) while it is above [`STRING_RELINEARISE_RATIO`]
//!   times the set-point, so that the filter's model is not the steep negative slope of
//!   the set-point far from it; with the modal model at most one rebuild (model, filter,
//!   QP: about 1-3 ms) per lowest-mode period, so that rebuilds stay below 1 % of the
//!   samples (update p99: string-tag-bottom's WOB ramp rebuilt 160 times in 6,000
//!   samples);
//! - while the low-passed surface speed is below [`STRING_STUCK_RATIO`] times the
//!   set-point (the string standing still: the bit stuck and the top drive rocking on
//!   the pipe's torsion) the QP is not solved and the input ramps at the rate bound to
//!   [`STRING_BREAKAWAY_FACTOR`] times the nominal break-away input (end friction plus
//!   the wellbore break-off torque; counted in `MpcStats::string_breakaway_samples`).
//!
//! Where the matched-top margin Z + c_b + f_b'(Omega) is negative (string-field-3000m and
//! string-field-low-speed1 at 1 rad/s) no top drive holds the bit slipping, the MPC
//! included: it stays in stick-slip there.
//!
//! # Steady-state target
//! Each sample the target speed is the set-point r unless the input holding it under
//! the current disturbance estimate, u_s = holding_input(r, d), lies outside [u_min,
//! u_max]; then u_s is clipped and the target is the slip equilibrium that input holds
//! (when the equilibrium branch is statically stable, damping sum > 0), so the QP
//! tracks a reachable steady state instead of winding up against the bound.
//!
//! # Failure handling
//! A solve whose status is not `Solved` (or whose solution is not finite) applies the
//! next move of the previous plan; once that plan is used up, a safe fallback: a ramp
//! at the rate bound, within the range bounds, towards the model's holding input for the
//! reference, or, while the estimated bit speed is below half the reference (the bit
//! stuck or about to stick), towards 1.05 times the nominal break-away input (T_s,r +
//! T_s,b)/k_m, so that the bit is broken free even if every solve fails. Each such
//! sample counts in the diagnostics' `fallbacks`. An `update` before `reset` (no plant
//! known) holds the measured motor torque (taking k_m = 1) and counts as a fallback and
//! in `updates_before_reset`: never a silent zero torque.

pub mod estimator;
pub mod linear;
pub mod modal;
pub mod model;
pub mod qp;

use serde::Deserialize;

use nalgebra::DVector;

use self::estimator::{Estimator, NoiseModel};
use self::linear::LinearModel;
use self::modal::{ModalSpec, StringModes};
use self::model::{torsional_period, FrictionTangent, PredictionModel};
use self::qp::{geometric_blocks, Qp, QpDesign, SolveInfo, SolverOptions, WobDesign};
use super::{
    Command, ControlContext, ControlError, Controller, ControllerDiagnostics, Measurement, Requirements, Tick,
};
use crate::error::ParamError;
use clarabel::solver::SolverStatus;

fn d_horizon_periods() -> f64 {
    1.2
}
fn d_moves() -> usize {
    10
}
fn d_q_bit() -> f64 {
    1.0
}
fn d_q_surface() -> f64 {
    0.1
}
fn d_r_move() -> f64 {
    1e-3
}
fn d_r_move_drive() -> f64 {
    1.0
}
fn d_slack_linear() -> f64 {
    10.0
}
fn d_slack_quadratic() -> f64 {
    100.0
}
fn d_bit_speed_min() -> f64 {
    0.3
}
fn d_soft_points() -> usize {
    0
}
fn d_soft_rows_per_period() -> f64 {
    8.0
}
fn d_terminal_weight() -> f64 {
    1.0
}
fn d_u_max_factor() -> f64 {
    2.5
}
fn d_du_max_factor() -> f64 {
    1.0
}
fn d_q_wob() -> f64 {
    0.1
}
fn d_r_wob() -> f64 {
    1e-3
}

/// Kalman-filter noise levels, relative to the plant's scales (speed scale w_s = the
/// speed reference, torque scale T_s = T_s,r + T_s,b), all optional.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorSpec {
    /// Surface-speed noise std / w_s. Default 0.01.
    pub speed_noise: f64,
    /// Surface-torque noise std / T_s. Default 0.01.
    pub torque_noise: f64,
    /// Surface-torque noise std / T_s on the n-element string plant (replaces
    /// `torque_noise` there). Default 0.5: the top element's torque carries the pipe's
    /// higher torsional modes, which the equivalent two-inertia model cannot represent
    /// (on the undamped strings several kN·m at 0.3-0.9 Hz); read as a bit-side
    /// disturbance they drove d_b to 26 kN·m on string-deep-6000m. Treated as
    /// measurement noise of half the torque scale they stay out of d_b.
    pub string_torque_noise: f64,
    /// Bit-speed noise std / w_s. Default 0.02.
    pub bit_speed_noise: f64,
    /// Process torque noise on each inertia / T_s, per sqrt(Hz). Default 0.01.
    pub process_torque: f64,
    /// Random-walk rate of the bit-side torque disturbance d_b / T_s, per sqrt(s). Default 1.0.
    pub disturbance_rate: f64,
    /// Random-walk rate of the rotary-side torque disturbance d_r / T_s, per sqrt(s).
    /// Default 0.05: the top-drive friction is small and slow next to the bit's, so the
    /// filter explains fast torque changes at the bit and keeps d_r for the steady part.
    pub rotary_disturbance_rate: f64,
    /// Random-walk rate of the bit-speed sensor bias d_s / w_s, per sqrt(s) (downhole
    /// channel only). Default 0.01.
    pub bias_rate: f64,
}

impl Default for EstimatorSpec {
    fn default() -> Self {
        Self {
            speed_noise: 0.01,
            torque_noise: 0.01,
            string_torque_noise: 0.5,
            bit_speed_noise: 0.02,
            process_torque: 0.01,
            disturbance_rate: 1.0,
            rotary_disturbance_rate: 0.05,
            bias_rate: 0.01,
        }
    }
}

/// `kind = "mpc"`. All fields optional; defaults in brackets.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcSpec {
    /// Horizon N in samples [ceil(horizon_periods · torsional period / Ts)].
    #[serde(default)]
    pub horizon: Option<usize>,
    /// Horizon in torsional periods of the nominal model when `horizon` is unset [1.2].
    #[serde(default = "d_horizon_periods")]
    pub horizon_periods: f64,
    /// Number of input moves M (geometric move blocking, first block one sample) [10].
    #[serde(default = "d_moves")]
    pub moves: usize,
    /// Explicit block lengths in samples (overrides `moves`; the sum sets the horizon).
    #[serde(default)]
    pub blocks: Option<Vec<usize>>,
    /// Weight on bit-speed tracking [1].
    #[serde(default = "d_q_bit")]
    pub q_bit: f64,
    /// Weight on surface-speed tracking [0.1].
    #[serde(default = "d_q_surface")]
    pub q_surface: f64,
    /// Weight on input moves (scaled by the torque scale; not used with the top drive's
    /// inner loop: `r_move_drive`) [1e-3].
    #[serde(default = "d_r_move")]
    pub r_move: f64,
    /// Weight on input moves with the top drive's inner loop (`[drive]`; replaces `r_move`
    /// there, times [`move_weight_factor`]) [1]. Measured on the five drive scenarios
    /// (string-field-{exp-speed3, mismatch, surface-noise, mud-damped}-drive,
    /// string-deep-6000m-drive): `r_move` = 1e-2 carried over (the heavy-top tuning in
    /// speed terms) suppresses the first four (ssi 0.0017, 0.0009, 0.017, 6e-12) but not
    /// the deep string (ssi 2.35, bit stuck 29 %; 0.1: 0.77; 0.3: 2.7); from 0.5 to 3 it
    /// suppresses there (0.0066 at 0.5, 0.0008 at 2), and 1 suppresses all five with
    /// |tracking| <= 6.3e-4 (10: tracking up to 0.76 %, too sluggish). The light top passes
    /// each move into the pipe unfiltered, so it wants a plan smoother than the heavy top's.
    #[serde(default = "d_r_move_drive")]
    pub r_move_drive: f64,
    /// Soft lower bound on the predicted bit speed, fraction of the reference [0.3].
    #[serde(default = "d_bit_speed_min")]
    pub bit_speed_min: f64,
    /// Linear slack penalty [10].
    #[serde(default = "d_slack_linear")]
    pub slack_linear: f64,
    /// Quadratic slack penalty [100].
    #[serde(default = "d_slack_quadratic")]
    pub slack_quadratic: f64,
    /// Prediction steps carrying the soft bound (evenly spaced); 0 = the whole horizon,
    /// `soft_rows_per_period` rows per torsional period (every step when Ts is coarser) [0].
    #[serde(default = "d_soft_points")]
    pub soft_points: usize,
    /// Soft-bound rows per torsional period when `soft_points` = 0 [8].
    #[serde(default = "d_soft_rows_per_period")]
    pub soft_rows_per_period: f64,
    /// Weight of the terminal cost from the DARE of the linearised model (1 = the LQR
    /// tail's cost, 0 = no terminal cost) [1].
    #[serde(default = "d_terminal_weight")]
    pub terminal_weight: f64,
    /// Lower input bound (intersected with the actuator's) [max(actuator u_min, 0)].
    #[serde(default)]
    pub u_min: Option<f64>,
    /// Upper input bound [min(actuator u_max, u_max_factor·(T_s,r + T_s,b)/k_m), T_s,b at
    /// the larger of the initial WOB and the WOB of the current linearisation].
    #[serde(default)]
    pub u_max: Option<f64>,
    /// Default upper bound in units of the breakaway input (T_s,r + T_s,b)/k_m [2.5].
    #[serde(default = "d_u_max_factor")]
    pub u_max_factor: f64,
    /// Rate bound |du/dt|, input units per second [min(actuator du_max, du_max_factor·(u_max - u_min) per s)].
    #[serde(default)]
    pub du_max: Option<f64>,
    /// Default rate bound in input ranges per second [1].
    #[serde(default = "d_du_max_factor")]
    pub du_max_factor: f64,
    /// Use the downhole bit-speed sensor [false].
    #[serde(default)]
    pub use_bit_speed: bool,
    /// Override of the bit-speed channel's delay, s (rounded to whole samples) [the
    /// scenario's sensor delay, `ControlContext::bit_speed_delay`, 0 when it has none].
    #[serde(default)]
    pub bit_speed_delay: Option<f64>,
    /// Move the WOB too, within the scenario's `[actuators.wob]` band and rate (needs a
    /// WOB actuator) [false]. The model gains the bit friction beta·(Wob - Wob_0) with
    /// beta = T_c,b/Wob_0 from the context.
    #[serde(default)]
    pub use_wob: bool,
    /// Weight on the WOB deviation from the nominal (scale: the nominal WOB) [0.1].
    #[serde(default = "d_q_wob")]
    pub q_wob: f64,
    /// Weight on WOB moves (scale: the nominal WOB) [1e-3].
    #[serde(default = "d_r_wob")]
    pub r_wob: f64,
    /// Kalman filter noise levels.
    #[serde(default)]
    pub estimator: EstimatorSpec,
    /// The reduced modal model on the n-element string ([`modal`]).
    #[serde(default)]
    pub modal: ModalSpec,
    /// Clarabel settings.
    #[serde(default)]
    pub solver: SolverOptions,
}

impl MpcSpec {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ParamError> {
        let pos = |k: &str, v: f64| ParamError::check(k, v, v > 0.0, "must be finite and > 0");
        let nonneg = |k: &str, v: f64| ParamError::check(k, v, v >= 0.0, "must be finite and >= 0");
        if let Some(n) = self.horizon {
            ParamError::check("horizon", n as f64, n >= 1, "must be >= 1 sample")?;
        }
        pos("horizon_periods", self.horizon_periods)?;
        ParamError::check("moves", self.moves as f64, self.moves >= 1, "must be >= 1")?;
        if let Some(b) = &self.blocks {
            ParamError::check(
                "blocks",
                b.len() as f64,
                !b.is_empty() && b.iter().all(|&x| x >= 1),
                "must be a non-empty list of lengths >= 1",
            )?;
        }
        nonneg("q_bit", self.q_bit)?;
        nonneg("q_surface", self.q_surface)?;
        pos("r_move", self.r_move)?;
        pos("r_move_drive", self.r_move_drive)?;
        ParamError::check(
            "bit_speed_min",
            self.bit_speed_min,
            (0.0..1.0).contains(&self.bit_speed_min),
            "must be in [0, 1) (fraction of the reference)",
        )?;
        nonneg("slack_linear", self.slack_linear)?;
        pos("slack_quadratic", self.slack_quadratic)?;
        nonneg("terminal_weight", self.terminal_weight)?;
        pos("soft_rows_per_period", self.soft_rows_per_period)?;
        if let Some(v) = self.u_min {
            ParamError::check("u_min", v, true, "must be finite")?;
        }
        if let Some(v) = self.u_max {
            ParamError::check("u_max", v, self.u_min.is_none_or(|l| v > l), "must be finite and > u_min")?;
        }
        pos("u_max_factor", self.u_max_factor)?;
        if let Some(v) = self.du_max {
            pos("du_max", v)?;
        }
        pos("du_max_factor", self.du_max_factor)?;
        nonneg("q_wob", self.q_wob)?;
        pos("r_wob", self.r_wob)?;
        if let Some(v) = self.bit_speed_delay {
            nonneg("bit_speed_delay", v)?;
        }
        let e = &self.estimator;
        pos("estimator.speed_noise", e.speed_noise)?;
        pos("estimator.torque_noise", e.torque_noise)?;
        pos("estimator.string_torque_noise", e.string_torque_noise)?;
        pos("estimator.bit_speed_noise", e.bit_speed_noise)?;
        nonneg("estimator.process_torque", e.process_torque)?;
        pos("estimator.disturbance_rate", e.disturbance_rate)?;
        pos("estimator.bias_rate", e.bias_rate)?;
        pos("estimator.rotary_disturbance_rate", e.rotary_disturbance_rate)?;
        self.modal.validate().map_err(|e| ParamError { key: format!("modal.{}", e.key), ..e })?;
        self.solver.validate().map_err(|e| ParamError { key: format!("solver.{}", e.key), ..e })
    }

    /// Needs a speed reference; the bit-speed sensor when `use_bit_speed`.
    pub fn requires(&self) -> Requirements {
        Requirements { bit_speed: self.use_bit_speed, speed_ref: true, wob_actuator: self.use_wob }
    }
}

// Registration (see `control/registry.rs`; the kind's line is in `control/mod.rs`).
super::registry::register!(MpcSpec => Mpc, "mpc", "", |s| s.requires());

/// Run statistics of the MPC (beyond the loop's diagnostics).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MpcStats {
    /// Solves attempted.
    pub solves: u64,
    /// Fallbacks (status other than Solved, a non-finite solution, no estimate, or an
    /// update before reset).
    pub fallbacks: u64,
    /// Fallbacks that used the previous plan.
    pub plan_fallbacks: u64,
    /// Fallbacks that used the safe ramp (holding or break-away input).
    pub safe_fallbacks: u64,
    /// Safe fallbacks that ramped towards the break-away input.
    pub breakaway_fallbacks: u64,
    /// Interior-point iterations summed over the solves.
    pub iterations: u64,
    /// Samples on the string spent ramping to the break-away input (string standing still).
    pub string_breakaway_samples: u64,
    /// Most interior-point iterations of one solve.
    pub iterations_max: u32,
    /// Largest soft-constraint slack of a solved plan, rad/s.
    pub max_slack: f64,
    /// Solved samples with a slack above 1e-6 rad/s.
    pub slack_active: u64,
    /// Slack of the last solved plan, rad/s.
    pub last_slack: f64,
    /// Failed solves by Clarabel status code (`SolverStatus as usize`: 4 AlmostSolved, 7 MaxIterations,
    /// 8 MaxTime, 9 NumericalError, 10 InsufficientProgress).
    pub failures_by_status: [u64; 13],
    /// Failed solves that stopped before their first iteration (time or data problems
    /// before the solve started; see `qp::reset_accumulating_timers`).
    pub zero_iteration_failures: u64,
    /// Clarabel solve time summed over the solves, s.
    pub solve_time_total: f64,
    /// Largest Clarabel solve time of one solve, s.
    pub solve_time_max: f64,
    /// Models rebuilt after reset (set-point or WOB changes).
    pub relinearisations: u64,
    /// Rebuilds that failed (the previous model was kept).
    pub relinearisation_failures: u64,
    /// Solves whose steady-state target was limited by the input bounds.
    pub target_limited: u64,
    /// Updates received before the first reset.
    pub updates_before_reset: u64,
}

/// The MPC controller.
pub struct Mpc {
    name: String,
    spec: MpcSpec,
    ctx: Option<ControlContext>,
    model: Option<PredictionModel>,
    /// The model the filter and the QP use: `model`'s, or the string's modal model.
    lin: Option<LinearModel>,
    /// The kept modes of the nominal string (modal model on the string only).
    modes: Option<StringModes>,
    estimator: Option<Estimator>,
    qp: Option<Qp>,
    /// Per-sample input plan of the last solved QP, from its first sample.
    plan: Vec<f64>,
    /// Index in `plan` of the input for the current sample.
    plan_pos: usize,
    moves: Vec<f64>,
    y: [f64; 3],
    stats: MpcStats,
    last_info: Option<SolveInfo>,
    speed_ref: f64,
    target: f64,
    bounds: (f64, f64, f64),
    last_u: f64,
    /// WOB input: (nominal Wob_0, lag factor alpha = 1 - exp(-Ts/tau)) when in use.
    wob: Option<(f64, f64)>,
    /// Per-sample plan of the applied WOB deviation (with `plan`).
    wob_plan: Vec<f64>,
    /// Delay of the bit-speed channel in samples (None: not used).
    delay: Option<usize>,
    /// Last measured WOB, N.
    wob_meas: f64,
    /// On the string plant: the low-passed measured surface speed (see the module docs,
    /// "On the n-element string"); None on the two-inertia model.
    string_lp: Option<LowPass>,
    /// Samples since the last (re)build of model, filter and QP.
    since_build: u64,
}

impl std::fmt::Debug for Mpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpc").field("name", &self.name).field("stats", &self.stats).finish()
    }
}

impl Mpc {
    /// A controller from its spec (built for a plant on [`Controller::reset`]).
    pub fn new(name: &str, spec: MpcSpec) -> Self {
        Self {
            name: name.to_string(),
            spec,
            ctx: None,
            model: None,
            lin: None,
            modes: None,
            estimator: None,
            qp: None,
            plan: Vec::new(),
            plan_pos: 0,
            moves: Vec::new(),
            y: [0.0; 3],
            stats: MpcStats::default(),
            last_info: None,
            speed_ref: 1.0,
            target: 1.0,
            bounds: (0.0, 1.0, 1.0),
            last_u: 0.0,
            wob: None,
            wob_plan: Vec::new(),
            delay: None,
            wob_meas: 0.0,
            string_lp: None,
            since_build: 0,
        }
    }

    /// Statistics of the run so far.
    pub fn stats(&self) -> MpcStats {
        self.stats
    }

    /// The two-inertia prediction model (after reset; on the string the equivalent
    /// two-inertia model, which sets the horizon, and predicts only when the modal model
    /// is off).
    pub fn model(&self) -> Option<&PredictionModel> {
        self.model.as_ref()
    }

    /// The linear model the filter and the QP work on (after reset).
    pub fn linear_model(&self) -> Option<&LinearModel> {
        self.lin.as_ref()
    }

    /// The kept string modes (modal model on the string only).
    pub fn modes(&self) -> Option<&StringModes> {
        self.modes.as_ref()
    }

    /// The estimator (after reset).
    pub fn estimator(&self) -> Option<&Estimator> {
        self.estimator.as_ref()
    }

    /// The QP (after reset).
    pub fn qp(&self) -> Option<&Qp> {
        self.qp.as_ref()
    }

    /// The QP, mutable (tests solve it directly).
    pub fn qp_mut(&mut self) -> Option<&mut Qp> {
        self.qp.as_mut()
    }

    /// The per-sample input plan of the last solved QP.
    pub fn plan(&self) -> &[f64] {
        &self.plan
    }

    /// Info of the last solve.
    pub fn last_solve(&self) -> Option<SolveInfo> {
        self.last_info
    }

    /// Effective hard bounds (u_min, u_max, du_max·Ts).
    pub fn bounds(&self) -> (f64, f64, f64) {
        self.bounds
    }

    /// Target speed of the last solve, rad/s (the set-point unless the input bounds limit it).
    pub fn target_speed(&self) -> f64 {
        self.target
    }

    /// The QP design the spec gives on `ctx` (bounds, blocks, weights, scales).
    pub fn design(spec: &MpcSpec, ctx: &ControlContext, model: &PredictionModel) -> QpDesign {
        let ts = ctx.sample_time;
        let t_scale = torque_scale(ctx);
        let w_scale = ctx.speed_ref.filter(|r| *r > 0.0).unwrap_or(1.0);
        let k_m = ctx.plant.k_m;
        let u_min = spec.u_min.unwrap_or(0.0).max(ctx.u_range.0);
        // break-away torque at the WOB of the linearisation (a rebuild after a WOB rise,
        // tag-bottom, raises the default bound with it; it never falls below the start's)
        let breakaway = ctx.rotary_law.t_s + ctx.bit_law.at_wob(model.wob0).t_s + side_break_off(ctx);
        let u_max_default = u_min.max(0.0) + spec.u_max_factor * t_scale.max(breakaway) / k_m;
        let u_max = spec.u_max.unwrap_or(u_max_default).min(ctx.u_range.1);
        let u_max = if u_max > u_min { u_max } else { u_min + 1e-9 * t_scale.max(1.0) };
        let du = spec.du_max.unwrap_or(spec.du_max_factor * (u_max - u_min)).min(ctx.du_max);
        let period = torsional_period(model);
        let blocks = match &spec.blocks {
            Some(b) => b.clone(),
            None => {
                let n = spec.horizon.unwrap_or_else(|| (spec.horizon_periods * period / ts).ceil().max(1.0) as usize);
                geometric_blocks(n, spec.moves)
            }
        };
        QpDesign {
            blocks,
            q_bit: spec.q_bit,
            q_surface: spec.q_surface,
            r_move: if ctx.drive.is_some() { spec.r_move_drive } else { spec.r_move } * move_weight_factor(ctx),
            slack_linear: spec.slack_linear,
            slack_quadratic: spec.slack_quadratic,
            bit_speed_min_frac: spec.bit_speed_min,
            soft_points: spec.soft_points,
            soft_spacing: ((period / (spec.soft_rows_per_period * ts)).floor() as usize).max(1),
            terminal_weight: spec.terminal_weight,
            u_min,
            u_max,
            du_step: du * ts,
            speed_scale: w_scale,
            input_scale: t_scale / k_m,
            solver: spec.solver,
            wob: match (spec.use_wob, &ctx.wob_actuator) {
                (true, Some(w)) => Some(WobDesign {
                    nominal: ctx.wob,
                    min: w.min,
                    max: w.max,
                    step: w.rate_limit * ts,
                    q_wob: spec.q_wob,
                    r_wob: spec.r_wob,
                }),
                _ => None,
            },
        }
    }

    /// The estimator noise model the spec gives on `ctx` (on the string the surface-torque
    /// level is `estimator.string_torque_noise`).
    pub fn noise(spec: &MpcSpec, ctx: &ControlContext) -> NoiseModel {
        let e = &spec.estimator;
        let e = if ctx.string.is_some() { EstimatorSpec { torque_noise: e.string_torque_noise, ..*e } } else { *e };
        noise_model(&e, ctx)
    }

    /// The prediction model the spec gives on `ctx`, linearised at `omega0` and the
    /// context's WOB (with the WOB input when `use_wob` and the scenario has a WOB actuator).
    pub fn prediction_model(spec: &MpcSpec, ctx: &ControlContext, omega0: f64) -> PredictionModel {
        Self::prediction_model_at(spec, ctx, omega0, ctx.wob)
    }

    /// [`Self::prediction_model`] at weight on bit `wob`, N.
    pub fn prediction_model_at(spec: &MpcSpec, ctx: &ControlContext, omega0: f64, wob: f64) -> PredictionModel {
        let model = PredictionModel::from_context_at(ctx, omega0, wob);
        if spec.use_wob && ctx.wob_actuator.is_some() && wob > 0.0 {
            let beta = model.bit.level / wob;
            model.with_wob_gain(beta)
        } else {
            model
        }
    }

    /// Builds model, filter and QP at speed `omega0` and WOB `wob` (all or nothing).
    fn build(&mut self, omega0: f64, wob: f64) -> Result<(), ControlError> {
        let ctx = self.ctx.as_ref().ok_or_else(|| ControlError::new(&self.name, "no context"))?;
        let err = |m: String| ControlError::new(&self.name, m);
        let model = Self::prediction_model_at(&self.spec, ctx, omega0, wob);
        let design = Self::design(&self.spec, ctx, &model);
        let lin = match &self.modes {
            Some(modes) => modes.linear_model(
                (model.rotary, model.bit),
                omega0,
                (model.wob0, model.wob_gain),
                ctx.plant.k_m,
                ctx.sample_time,
            ),
            None => model.linear(),
        };
        let mut est = Estimator::from_linear(&lin, &Self::noise(&self.spec, ctx), self.delay)
            .map_err(|m| err(format!("estimator at {omega0} rad/s: {m}")))?;
        let qp = Qp::new(&lin, design).map_err(|m| err(format!("QP at {omega0} rad/s: {m}")))?;
        if let (Some(old), Some(old_est)) = (&self.lin, &self.estimator) {
            if old_est.is_initialised() && old.n() == lin.n() {
                est.set_state(old_est.augmented_state());
                est.set_model_state(lin.transfer_state(old, old_est.state().as_slice()).as_slice());
            }
        }
        self.bounds = {
            let d = qp.design();
            (d.u_min, d.u_max, d.du_step)
        };
        self.moves = vec![0.0; qp.variables()];
        self.model = Some(model);
        self.lin = Some(lin);
        self.since_build = 0;
        self.estimator = Some(est);
        self.qp = Some(qp);
        Ok(())
    }
}

/// The wellbore's break-off torque (27)/(38) of the nominal string, N·m (0 without a
/// `[well]` or on the two-inertia model).
pub fn side_break_off(ctx: &ControlContext) -> f64 {
    ctx.string_model.as_ref().map_or(0.0, |s| s.break_off_torque())
}

/// The torque scale of the MPC, N·m: the larger of the static and Coulomb friction
/// sums at both ends at the initial WOB, plus the wellbore break-off torque on a string
/// with a `[well]` (off bottom, with Coulomb-free top-drive bearings, that is the only
/// friction there is: without it the scale was 1e-12 N·m on the Well A start-ups and
/// the filter's Riccati equation, with noise levels of 1e-14 N·m, had no solution).
pub fn torque_scale(ctx: &ControlContext) -> f64 {
    let ends = (ctx.rotary_friction.0 + ctx.bit_friction.0).max(ctx.rotary_friction.1 + ctx.bit_friction.1);
    (ends + side_break_off(ctx)).max(1e-12)
}

/// One-sample speed response of a lone inertia with a viscous damper, (rad/s)/(N·m):
/// J·ω̇ = Δu − c·ω from ω(0) = 0 under a torque step Δu held over one sample Ts gives
/// ```text
/// ω(Ts) = γ(J, c)·Δu,   γ(J, c) = (1 − e^{−c·Ts/J}) / c   (→ Ts/J as c → 0),
/// ```
/// `j` in kg·m², `c` in N·m·s/rad (>= 0), `ts` in s.
pub fn one_sample_speed_gain(j: f64, c: f64, ts: f64) -> f64 {
    let x = c * ts / j;
    if x.abs() < 1e-12 {
        ts / j
    } else {
        -(-x).exp_m1() / c
    }
}

/// Factor on the QP's move weight with the top drive's inner loop (1 without one): the
/// weight (`r_move_drive`) is stated for the mechanical top drive in *speed* terms.
///
/// The move cost r_move·(Δu/u_s)² (`qp`, u_s the torque scale [`torque_scale`]) prices a
/// torque step; what it is meant to price is the jolt that step gives the top, the speed
/// change it makes within one sample. With `[drive]` the controller commands the
/// apparent top (J_v = 0.015·J_r by default, loss c_r + Z_d: [`crate::sim::drive_loop`]),
/// on which the same Δu moves the top speed γ_v/γ_r times further than on the mechanical
/// top (J_r, c_r), γ = [`one_sample_speed_gain`]. In the first sample the pipe below the
/// top is a damper of its impedance Z (a wave returns from the bit only after the round
/// trip 2L/c, 1.25 s on the 2 km field strings, against Ts = 0.05 s), so on the string
/// both tops carry Z as well; on the two-inertia model the spring adds no damping:
/// ```text
/// γ_v = γ(J_v, c_r + Z_d + Z),   γ_r = γ(J_r, c_r + Z),   factor = (γ_v/γ_r)²,
/// ```
/// so that a move Δu on the apparent top costs r_move·(Δu_r/u_s)², Δu_r = (γ_v/γ_r)·Δu
/// the step that gives the mechanical top the same one-sample speed change γ_v·Δu. On string-field-exp-speed3-drive
/// (J_r = 2,029.1, J_v = 30.4 kg·m², c_r = 425, Z_d = 0, Z = 296.5 N·m·s/rad, Ts = 0.05 s)
/// γ_v/γ_r = 39.4, factor 1,552. Without it the move weight r_move = 1e-2 of
/// `controllers/mpc.toml` was that much lighter in speed terms and the command slammed
/// between 0 and the break-away torque every few samples (ssi 2.41, the bit stuck 49 % of
/// the window; with the factor and r_move: ssi 0.0017, no sticking; with `r_move_drive` =
/// 1, for the deep string, 0.0004). Exactly 1 (today's weight, bit
/// for bit) without a `[drive]`: every two-inertia scenario and every string without the
/// inner loop. Only the cost changes (and with it the DARE terminal cost, whose R is the
/// same weight); the QP's variable scaling stays the torque scale.
pub fn move_weight_factor(ctx: &ControlContext) -> f64 {
    let Some(d) = ctx.drive else { return 1.0 };
    let pipe = ctx.string.map_or(0.0, |s| s.impedance);
    let ts = ctx.sample_time;
    let g_v = one_sample_speed_gain(d.apparent_inertia, d.loss + d.damping + pipe, ts);
    let g_r = one_sample_speed_gain(d.inertia, d.loss + pipe, ts);
    let f = (g_v / g_r).powi(2);
    if f.is_finite() && f > 0.0 {
        f
    } else {
        1.0
    }
}

/// The estimator noise model of `e` on `ctx` (levels relative to the plant's scales).
pub fn noise_model(e: &EstimatorSpec, ctx: &ControlContext) -> NoiseModel {
    let t_scale = match ctx.string_model {
        Some(_) => torque_scale(ctx),
        None => (ctx.rotary_friction.0 + ctx.bit_friction.0).max(1e-12),
    };
    let w_scale = ctx.speed_ref.filter(|r| *r > 0.0).unwrap_or(1.0);
    NoiseModel {
        speed: e.speed_noise * w_scale,
        torque: e.torque_noise * t_scale,
        bit_speed: e.bit_speed_noise * w_scale,
        process_torque: e.process_torque * t_scale,
        disturbance_rate: e.disturbance_rate * t_scale,
        rotary_disturbance_rate: e.rotary_disturbance_rate * t_scale,
        bias_rate: e.bias_rate * w_scale,
    }
}

impl Mpc {
    /// The command for torque `u` and, with the WOB input, the set-point that makes the
    /// hoist (lag factor alpha per sample) apply the planned WOB deviation `v_next` from
    /// `v_prev` in one sample; without a plan (safe fallback) the nominal WOB.
    fn command(&self, u: f64, v_prev: f64, v_next: Option<f64>) -> Command {
        let Some((w0, alpha)) = self.wob else { return Command::torque(u) };
        let sp = match v_next {
            Some(v) if v.is_finite() && alpha > 0.0 => w0 + v_prev + (v - v_prev) / alpha,
            _ => w0,
        };
        Command { u, wob: Some(if sp.is_finite() { sp } else { w0 }) }
    }

    /// The per-sample plan of the applied WOB deviation of the last solved QP (empty or
    /// zeros without the WOB input).
    pub fn wob_plan(&self) -> &[f64] {
        &self.wob_plan
    }

    /// Nominal break-away input (T_s,r + T_s,b at the measured WOB) / k_m.
    pub fn breakaway_input(&self) -> f64 {
        let Some(ctx) = &self.ctx else { return 0.0 };
        let wob = if self.wob_meas.is_finite() && self.wob_meas > 0.0 { self.wob_meas } else { ctx.wob };
        (ctx.rotary_law.t_s + ctx.bit_law.at_wob(wob).t_s + side_break_off(ctx)) / ctx.plant.k_m
    }

    /// The safe input (see the module docs): a ramp at the rate bound from `u_prev`
    /// towards the holding input, or towards 1.05 x the break-away input while the bit
    /// is estimated below half the reference; within the range bounds.
    fn safe_input(&mut self, u_prev: f64) -> f64 {
        let (lo, hi, du) = self.bounds;
        let (hold, moving) = match (&self.lin, &self.estimator) {
            (Some(m), Some(e)) if e.is_initialised() => {
                let x = e.state();
                (
                    m.holding_input(self.speed_ref, (x[m.dr()], x[m.db()])),
                    m.bit_speed(x.as_slice()) >= 0.5 * self.speed_ref,
                )
            }
            _ => (u_prev, false),
        };
        let hold = if hold.is_finite() { hold } else { u_prev };
        let target = if moving {
            hold
        } else {
            self.stats.breakaway_fallbacks += 1;
            hold.max(1.05 * self.breakaway_input())
        };
        let base = if u_prev.is_finite() { u_prev } else { lo.max(0.0).min(hi) };
        target.clamp(base - du, base + du).clamp(lo, hi)
    }

    /// The estimate `x` with its disturbances re-expressed for a prediction that goes to
    /// the set-point: the filter's d absorbs the law's curvature between the tangent at
    /// Omega_0 and the nominal law at the estimated speed, f(w) - tangent(w); with the
    /// string far from Omega_0 on a velocity-weakening law that term is large (|s|·|w -
    /// Omega_0|) and, carried as a constant into the holding input at Omega_0, it feeds
    /// back positively (faster -> larger d -> more torque). Removing it leaves d as the
    /// friction error at Omega_0, where the tangent is exact.
    fn at_set_point(&self, x: &DVector<f64>) -> DVector<f64> {
        let (Some(m), Some(ctx)) = (&self.lin, &self.ctx) else { return x.clone() };
        let bit = ctx.bit_law.at_wob(m.wob0);
        let mut y = x.clone();
        let r = self.speed_ref;
        let (wr, wb) = (m.surface_speed(x.as_slice()).max(r), m.bit_speed(x.as_slice()).max(r));
        y[m.dr()] -=
            ctx.rotary_law.slip(wr) - m.rotary.at(wr, m.omega0) - ctx.rotary_law.slip(r) + m.rotary.at(r, m.omega0);
        y[m.db()] -= bit.slip(wb) - m.bit.at(wb, m.omega0) - bit.slip(r) + m.bit.at(r, m.omega0);
        y
    }

    /// Where the slip laws are linearised: the set-point, or on the string, while the
    /// low-passed measured surface speed is above [`STRING_RELINEARISE_RATIO`] times the
    /// set-point, that speed (see the module docs).
    fn linearisation_speed(&self) -> f64 {
        match self.string_lp.as_ref().map(|lp| lp.value) {
            Some(w) if w.is_finite() && w > STRING_RELINEARISE_RATIO * self.speed_ref => w,
            _ => self.speed_ref,
        }
    }

    /// Steady-state target speed for set-point `r` under the disturbances of `x0`.
    fn target_speed_for(&mut self, r: f64, d: (f64, f64)) -> f64 {
        let (Some(m), (lo, hi, _)) = (&self.lin, self.bounds) else { return r };
        let u_s = m.holding_input(r, d);
        if !u_s.is_finite() || (lo..=hi).contains(&u_s) || m.damping_sum <= 0.0 {
            return r;
        }
        match m.equilibrium_speed(u_s.clamp(lo, hi), d) {
            Some(w) if w.is_finite() => {
                self.stats.target_limited += 1;
                w.max(0.0)
            }
            _ => r,
        }
    }

    /// Rebuilds the model when the linearisation at the set-point differs from the
    /// model's: a slip-law slope at the set-point r differs from the model's by more than
    /// [`RELINEARISE_SLOPE_SHIFT`] of the total damping c_r + c_b + |s_r| + |s_b| (the
    /// dynamics, A, change), or (torque-only) the measured WOB moved by more than
    /// [`RELINEARISE_SHIFT`] (relative) from the WOB of the linearisation. A set-point
    /// change that leaves the slopes in place (Coulomb laws, or the flat tail of a
    /// decaying law at high speed) needs no rebuild: the tangent's level error at r is
    /// second order and the disturbance states absorb it (offset-free). On the field
    /// start-up ramp (0.03 -> 3 rad/s) this is 21 rebuilds instead of 148 (2% speed steps),
    /// so that the rebuild samples stay below 1% of the run (update-time p99).
    fn maybe_relinearise(&mut self) {
        let (Some(m), Some(ctx)) = (&self.model, &self.ctx) else { return };
        // With the modal model at most one rebuild per lowest-mode period (module docs).
        if let (Some(_), Some(st)) = (&self.modes, &ctx.string) {
            let gap = (1.0 / (st.lowest_mode_hz * ctx.sample_time)).ceil() as u64;
            if self.since_build < gap {
                return;
            }
        }
        let r = self.linearisation_speed();
        let ref_moved = (r - m.omega0).abs() > 1e-12 * r.abs().max(1e-9) && {
            let rot = FrictionTangent::of(&ctx.rotary_law, r);
            let bit = FrictionTangent::of(&ctx.bit_law.at_wob(m.wob0), r);
            let damping = m.params.c_r + m.params.c_b + m.rotary.slope.abs() + m.bit.slope.abs();
            let shift = (rot.slope - m.rotary.slope).abs().max((bit.slope - m.bit.slope).abs());
            shift > RELINEARISE_SLOPE_SHIFT * damping
        };
        let wob_moved = self.wob.is_none()
            && self.wob_meas.is_finite()
            && self.wob_meas > 0.0
            && (self.wob_meas - m.wob0).abs() > RELINEARISE_SHIFT * m.wob0.abs();
        if !(ref_moved || wob_moved) {
            return;
        }
        let wob = if wob_moved { self.wob_meas } else { m.wob0 };
        match self.build(r, wob) {
            Ok(()) => {
                self.stats.relinearisations += 1;
                self.plan.clear();
                self.plan_pos = 0;
            }
            Err(_) => self.stats.relinearisation_failures += 1,
        }
    }
}

/// On the string: the low-passed surface speed below this multiple of the set-point
/// means the string stands still (the bit stuck, the top drive rocking on the pipe's
/// torsion); the MPC then ramps to [`STRING_BREAKAWAY_FACTOR`] x the break-away input
/// (0.25).
pub const STRING_STUCK_RATIO: f64 = 0.25;

/// Multiple of the nominal break-away input (T_s,r + T_s,b)/k_m the MPC ramps to on a
/// string standing still (1.05, as the safe fallback).
pub const STRING_BREAKAWAY_FACTOR: f64 = 1.05;

/// On the string: the low-passed surface speed above this multiple of the set-point
/// moves the linearisation to that speed (1.5).
pub const STRING_RELINEARISE_RATIO: f64 = 1.5;

/// First-order low-pass y += (x - y)·min(Ts/tau, 1), started at the first finite input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass {
    /// Filtered value (NaN before the first finite input).
    pub value: f64,
    /// Ts/tau, at most 1.
    pub alpha: f64,
}

impl LowPass {
    /// A filter with time constant `tau` (s) sampled every `ts` (s).
    pub fn new(tau: f64, ts: f64) -> Self {
        let alpha = if tau.is_finite() && tau > 0.0 { (ts / tau).min(1.0) } else { 1.0 };
        Self { value: f64::NAN, alpha }
    }

    /// One sample; non-finite inputs are skipped.
    pub fn update(&mut self, x: f64) {
        if x.is_finite() {
            self.value = if self.value.is_finite() { self.value + (x - self.value) * self.alpha } else { x };
        }
    }
}

/// Relative move of the measured WOB away from the WOB of the linearisation that
/// triggers a rebuild of the prediction model (2%).
pub const RELINEARISE_SHIFT: f64 = 0.02;

/// Change of a slip-law slope at the set-point, relative to the model's total damping
/// c_r + c_b + |s_r| + |s_b|, that triggers a rebuild of the prediction model (5%).
pub const RELINEARISE_SLOPE_SHIFT: f64 = 0.05;

impl Controller for Mpc {
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(&mut self, ctx: &ControlContext) -> Result<(), ControlError> {
        let r = ctx.speed_ref.filter(|r| *r > 0.0).unwrap_or(1.0);
        self.speed_ref = r;
        self.target = r;
        self.ctx = Some(ctx.clone());
        self.model = None;
        self.lin = None;
        self.estimator = None;
        self.qp = None;
        self.modes = match (&ctx.string_model, self.spec.modal.enabled) {
            (Some(sp), true) => {
                let cutoff = self.spec.modal.cutoff_hz.min(0.25 / ctx.sample_time);
                Some(
                    StringModes::new(sp, cutoff, self.spec.modal.max_modes)
                        .map_err(|m| ControlError::new(&self.name, format!("modal model: {m}")))?,
                )
            }
            _ => None,
        };
        self.wob = match (self.spec.use_wob, &ctx.wob_actuator) {
            (true, Some(a)) => Some((ctx.wob, 1.0 - (-ctx.sample_time / a.time_constant).exp())),
            _ => None,
        };
        self.wob_meas = ctx.wob;
        self.string_lp = ctx.string.map(|s| LowPass::new(1.0 / s.lowest_mode_hz, ctx.sample_time));
        self.delay = self.spec.use_bit_speed.then(|| {
            let d = self.spec.bit_speed_delay.or(ctx.bit_speed_delay).unwrap_or(0.0);
            (d / ctx.sample_time).round() as usize
        });
        self.build(r, ctx.wob)?;
        self.wob_plan.clear();
        self.plan.clear();
        self.plan_pos = 0;
        self.stats = MpcStats::default();
        self.last_info = None;
        self.last_u = 0.0;
        Ok(())
    }

    fn update(&mut self, tick: Tick, y: &Measurement) -> Command {
        let Some(k_m) = self.model.as_ref().map(|m| m.params.k_m) else {
            // No plant known (update before reset): hold the measured motor torque.
            self.stats.updates_before_reset += 1;
            self.stats.fallbacks += 1;
            let u = if y.motor_torque.is_finite() { y.motor_torque } else { self.last_u };
            self.last_u = u;
            return Command::torque(u);
        };
        // The input applied over the last interval (after the actuator's limits); a
        // non-finite reading is replaced by the last command.
        let u_meas = y.motor_torque / k_m;
        let u_prev = if u_meas.is_finite() { u_meas } else { self.last_u };
        // The WOB applied over the last interval, as a deviation from the nominal.
        let v_prev = match self.wob {
            Some((w0, _)) if y.wob.is_finite() => y.wob - w0,
            _ => 0.0,
        };
        if y.wob.is_finite() {
            self.wob_meas = y.wob;
        }
        self.y[0] = y.surface_speed;
        self.y[1] = y.surface_torque;
        {
            let (Some(model), Some(est)) = (&self.lin, &mut self.estimator) else { unreachable!() };
            let ny = est.outputs();
            if ny == 3 {
                self.y[2] = y.bit_speed.unwrap_or(y.surface_speed);
            }
            let finite = self.y[..ny].iter().all(|v| v.is_finite());
            if est.is_initialised() {
                if finite {
                    est.update_wob(u_prev, v_prev, &self.y[..ny]);
                } else {
                    est.predict_wob(u_prev, v_prev); // a bad reading: model prediction only
                }
            } else if finite {
                est.initialise_linear(model, &self.y[..ny], u_prev);
            }
        }
        if let Some(lp) = self.string_lp.as_mut() {
            lp.update(y.surface_speed);
        }
        if let Some(r) = tick.speed_ref.filter(|r| *r > 0.0 && r.is_finite()) {
            self.speed_ref = r;
        }
        self.since_build += 1;
        self.maybe_relinearise();
        let initialised = self.estimator.as_ref().is_some_and(|e| e.is_initialised());
        if !initialised {
            self.stats.fallbacks += 1;
            self.stats.safe_fallbacks += 1;
            let u = self.safe_input(u_prev);
            self.last_u = u;
            return self.command(u, v_prev, None);
        }
        if self.string_lp.is_some_and(|lp| lp.value.is_finite() && lp.value < STRING_STUCK_RATIO * self.speed_ref) {
            // On the string, standing still: ramp to the break-away input (module docs).
            self.stats.string_breakaway_samples += 1;
            let (lo, hi, du) = self.bounds;
            let base = if u_prev.is_finite() { u_prev } else { lo.max(0.0).min(hi) };
            let u = (STRING_BREAKAWAY_FACTOR * self.breakaway_input()).clamp(base - du, base + du).clamp(lo, hi);
            self.plan.clear();
            self.plan_pos = 0;
            self.last_u = u;
            return self.command(u, v_prev, None);
        }
        let Some(lin) = self.lin.as_ref() else { unreachable!() };
        let x0 = self.estimator.as_ref().map(|e| e.state()).unwrap_or_else(|| DVector::zeros(lin.n()));
        let x0 = if self.string_lp.is_some() { self.at_set_point(&x0) } else { x0 };
        // the WOB deviation held now adds beta·v to the bit friction the target must hold
        let d_t = (x0[lin.dr()], x0[lin.db()] + lin.wob_gain * v_prev);
        let target = self.target_speed_for(self.speed_ref, d_t);
        self.target = target;
        let info = match self.qp.as_mut() {
            Some(qp) if x0.iter().all(|v| v.is_finite()) && u_prev.is_finite() => {
                qp.solve_wob(x0.as_slice(), u_prev, v_prev, target, &mut self.moves)
            }
            _ => SolveInfo::not_attempted(),
        };
        self.stats.solves += 1;
        self.stats.iterations += info.iterations as u64;
        self.stats.iterations_max = self.stats.iterations_max.max(info.iterations);
        self.stats.solve_time_total += info.solve_time;
        self.stats.solve_time_max = self.stats.solve_time_max.max(info.solve_time);
        self.last_info = Some(info);
        let ok = info.status == SolverStatus::Solved && self.moves.iter().all(|v| v.is_finite());
        let (lo, hi, du) = self.bounds;
        if let (true, Some(qp)) = (ok, self.qp.as_ref()) {
            self.stats.max_slack = self.stats.max_slack.max(info.slack);
            self.stats.last_slack = info.slack;
            if info.slack > 1e-6 {
                self.stats.slack_active += 1;
            }
            // Per-sample plan.
            let blocks = &qp.design().blocks;
            let m = blocks.len();
            let with_wob = self.moves.len() > m;
            self.plan.clear();
            self.wob_plan.clear();
            let (mut u, mut v) = (u_prev, v_prev);
            for (j, &len) in blocks.iter().enumerate() {
                u += self.moves[j];
                if with_wob {
                    v += self.moves[m + j];
                }
                for _ in 0..len {
                    self.plan.push(u);
                    self.wob_plan.push(v);
                }
            }
            self.plan_pos = 0;
            // Guard the solver's tolerance: never command outside the hard bounds.
            let u0 = self.plan[0].clamp(u_prev - du, u_prev + du).clamp(lo, hi);
            self.last_u = u0;
            let v0 = self.wob_plan[0];
            return self.command(u0, v_prev, Some(v0));
        }
        self.stats.fallbacks += 1;
        self.stats.failures_by_status[(info.status as usize).min(12)] += 1;
        if info.iterations == 0 {
            self.stats.zero_iteration_failures += 1;
        }
        self.plan_pos += 1;
        let (u, v) = if self.plan_pos < self.plan.len() {
            self.stats.plan_fallbacks += 1;
            (
                self.plan[self.plan_pos].clamp(u_prev - du, u_prev + du).clamp(lo, hi),
                self.wob_plan.get(self.plan_pos).copied(),
            )
        } else {
            self.stats.safe_fallbacks += 1;
            (self.safe_input(u_prev), None)
        };
        let u = if u.is_finite() { u } else { lo.max(0.0).min(hi) };
        self.last_u = u;
        self.command(u, v_prev, v)
    }

    fn diagnostics(&self) -> ControllerDiagnostics {
        let s = &self.stats;
        let solves = s.solves.max(1) as f64;
        ControllerDiagnostics {
            fallbacks: s.fallbacks,
            values: vec![
                ("qp_solves", s.solves as f64),
                ("qp_iterations_mean", s.iterations as f64 / solves),
                ("qp_iterations_max", s.iterations_max as f64),
                ("qp_solve_time_mean_us", s.solve_time_total / solves * 1e6),
                ("qp_solve_time_max_us", s.solve_time_max * 1e6),
                ("slack_max", s.max_slack),
                ("slack_active_samples", s.slack_active as f64),
                ("plan_fallbacks", s.plan_fallbacks as f64),
                ("safe_fallbacks", s.safe_fallbacks as f64),
                ("breakaway_fallbacks", s.breakaway_fallbacks as f64),
                ("relinearisations", s.relinearisations as f64),
                ("relinearisation_failures", s.relinearisation_failures as f64),
                ("target_limited_samples", s.target_limited as f64),
                ("updates_before_reset", s.updates_before_reset as f64),
            ],
        }
    }
}
