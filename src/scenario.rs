//! Scenario and controller files -> typed, validated specs; `--set` overrides.
//!
//! A scenario file is TOML with keys named after the paper's symbols (see DESIGN.md,
//! "Files"). Loading is strict: an unknown key (at any level), a missing required key,
//! a wrong type, a non-finite number (`nan`, `inf`) or a non-physical value is an
//! [`InputError`] naming the file, the dotted key (`plant.J_r`, `friction.bit.mu_s`,
//! `operation.steps[1].wob`, `controller.u`), the line where it is known, and the rule.
//!
//! Pipeline: text -> `toml::Table` -> `--set` overrides applied to the table -> walked
//! into the typed [`ScenarioSpec`] (structure, types, finiteness) -> [`ScenarioSpec::validate`]
//! (physical ranges and cross-field rules). Overrides therefore go through exactly the
//! same checks as the file; an error on an overridden key names `--set` as its file.
//!
//! ```
//! use stickslip::scenario::ScenarioSpec;
//! let text = r#"
//! name = "demo"
//! [sim]
//! duration = 10
//! sample_time = 0.01
//! [plant]
//! J_r = 0.518
//! J_b = 0.0318
//! k = 0.073
//! c = 0.0001
//! c_r = 0.18
//! c_b = 0.03
//! [friction.rotary]
//! law = "coulomb"
//! T_s = 0.3
//! T_c = 0.05
//! [friction.bit]
//! law = "coulomb"
//! mu_s = 0.8
//! mu_c = 0.5
//! R_b = 0.1
//! [operation]
//! wob = 100
//! [controller]
//! kind = "open-loop"
//! u = 7.4
//! "#;
//! let s = ScenarioSpec::from_toml_str(text, "demo.toml", &["operation.wob=50".into()]).unwrap();
//! assert_eq!(s.operation.wob, 50.0);
//! assert_eq!(s.sim.window, (0.0, 10.0));
//! let e = ScenarioSpec::from_toml_str(text, "demo.toml", &["plant.J_r=-1".into()]).unwrap_err();
//! assert_eq!(e.key.as_deref(), Some("plant.J_r"));
//! ```

use std::collections::HashMap;
use std::path::Path;

use toml::{Table, Value};

use crate::control::ControllerSpec;
use crate::error::{InputError, ParamError};
use crate::plant::friction::DEFAULT_D_V;
use crate::plant::{BitFriction, Friction, PlantParams, SlipLaw};

/// Default relative tolerance of the event solver.
pub const DEFAULT_RTOL: f64 = 1e-10;
/// Default absolute tolerance of the event solver.
pub const DEFAULT_ATOL: f64 = 1e-12;
/// Largest allowed number of controller samples in a run (duration / sample_time).
pub const MAX_SAMPLES: f64 = 1e9;
/// Largest allowed number of fixed RK4 steps in a run (duration / step).
pub const MAX_FIXED_STEPS: f64 = 1e10;
/// The `file` of errors caused by a `--set` override.
pub const SET_ORIGIN: &str = "--set";

/// A scenario: plant, friction, operation, sensors, actuators, default controller, run.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioSpec {
    /// `name` (required, non-empty).
    pub name: String,
    /// `description` (optional, default "").
    pub description: String,
    /// Path the scenario was loaded from (for messages).
    pub file: String,
    /// `[sim]`.
    pub sim: SimSpec,
    /// `[plant]` J_r, J_b, k, c, c_r, c_b (required), k_m (default 1).
    pub plant: PlantParams,
    /// `[plant]` u_min, u_max, du_max (optional).
    pub actuator: ActuatorLimits,
    /// `[friction.rotary]`: torques T_s, T_c in N·m.
    pub rotary: Friction,
    /// `[friction.bit]`: coefficients; torques follow from the WOB.
    pub bit: BitFriction,
    /// `[operation]`.
    pub operation: OperationSpec,
    /// `[sensors]`.
    pub sensors: SensorSpec,
    /// `[actuators.wob]` (optional): WOB as a controlled input.
    pub wob_actuator: Option<WobActuatorSpec>,
    /// `[controller]` (required): the default controller.
    pub controller: ControllerSpec,
    /// `[initial]` phi_r, w_r, phi_b, w_b (each optional, default 0: rest, no twist).
    pub initial: [f64; 4],
    /// `[nominal]` (optional): the plant values the controller is told (designed on);
    /// each key omitted defaults to the true value of `[plant]`/`[friction]`. See
    /// [`ScenarioSpec::nominal_plant`], [`ScenarioSpec::nominal_rotary`],
    /// [`ScenarioSpec::nominal_bit`].
    pub nominal: NominalSpec,
}

/// `[nominal]`: plant-model mismatch. The simulated plant is `[plant]`/`[friction]`;
/// the controller's [`ControlContext`](crate::control::ControlContext) is built from
/// these values where given (`None` = the true value). Keys: J_r, J_b, k, c, c_r, c_b,
/// k_m (as in `[plant]`), T_s_r, T_c_r (rotary static/Coulomb levels, N·m), mu_s, mu_c
/// (bit coefficients at the initial WOB). Validated by the same rules as the true values.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NominalSpec {
    /// `J_r`, kg·m² (> 0).
    pub j_r: Option<f64>,
    /// `J_b`, kg·m² (> 0).
    pub j_b: Option<f64>,
    /// `k`, N·m/rad (> 0).
    pub k: Option<f64>,
    /// `c`, N·m·s/rad (>= 0).
    pub c: Option<f64>,
    /// `c_r`, N·m·s/rad (>= 0).
    pub c_r: Option<f64>,
    /// `c_b`, N·m·s/rad (>= 0).
    pub c_b: Option<f64>,
    /// `k_m` (> 0).
    pub k_m: Option<f64>,
    /// `T_s_r`: rotary static limit, N·m (>= T_c_r).
    pub t_s_r: Option<f64>,
    /// `T_c_r`: rotary Coulomb level, N·m (>= 0).
    pub t_c_r: Option<f64>,
    /// `mu_s`: bit static coefficient, in (0, 1), >= mu_c.
    pub mu_s: Option<f64>,
    /// `mu_c`: bit Coulomb coefficient, in (0, 1).
    pub mu_c: Option<f64>,
}

impl NominalSpec {
    /// True when no nominal value is given (the controller sees the true plant).
    pub fn is_empty(&self) -> bool {
        *self == NominalSpec::default()
    }
}

/// `sim.solver`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverKind {
    /// `"event"` (default): exact stick/slip with located events.
    Event,
    /// `"fixed-step"`: fixed-step RK4 on the literal Karnopp model with band D_v.
    FixedStep,
}

impl SolverKind {
    /// The name as written in scenario files.
    pub fn name(&self) -> &'static str {
        match self {
            SolverKind::Event => "event",
            SolverKind::FixedStep => "fixed-step",
        }
    }
}

/// `[sim]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimSpec {
    /// `duration`, s (> 0).
    pub duration: f64,
    /// `sample_time`, s (0 < Ts <= duration).
    pub sample_time: f64,
    /// `window = [t_start, t_end]`, s: metrics window, 0 <= t_start < t_end <= duration,
    /// containing at least 2 sample instants. Default [0, duration].
    pub window: (f64, f64),
    /// `solver`, default event.
    pub solver: SolverKind,
    /// `step`, s: fixed RK4 step; required for fixed-step (sample_time an integer multiple of it).
    pub step: Option<f64>,
    /// `rtol` of the event solver, in (0, 1e-2], default 1e-10.
    pub rtol: f64,
    /// `atol` of the event solver, in (0, 1e-2], default 1e-12.
    pub atol: f64,
}

impl SimSpec {
    /// Number of whole sample intervals in the run, floor(duration / sample_time) (tolerant to 1e-9).
    pub fn samples(&self) -> u64 {
        (self.duration / self.sample_time + 1e-9).floor() as u64
    }

    /// Number of fixed steps per sample interval (fixed-step solver), >= 1.
    pub fn steps_per_sample(&self) -> Option<u64> {
        self.step.map(|h| ((self.sample_time / h).round() as u64).max(1))
    }
}

/// Actuator limits on the motor input u (`[plant]` u_min, u_max, du_max).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorLimits {
    /// Lower bound on u, default -inf.
    pub u_min: f64,
    /// Upper bound on u, default +inf (> u_min).
    pub u_max: f64,
    /// Rate limit |du/dt|, input units per second (> 0), default +inf.
    pub du_max: f64,
}

impl Default for ActuatorLimits {
    fn default() -> Self {
        Self { u_min: f64::NEG_INFINITY, u_max: f64::INFINITY, du_max: f64::INFINITY }
    }
}

/// `[operation]`.
#[derive(Debug, Clone, PartialEq)]
pub struct OperationSpec {
    /// `wob`: weight on bit at start, N (> 0, required).
    pub wob: f64,
    /// `speed_ref`: surface speed reference at start, rad/s (> 0), optional.
    pub speed_ref: Option<f64>,
    /// `[[operation.steps]]`, strictly increasing in `at`.
    pub steps: Vec<OperationStep>,
}

/// One `[[operation.steps]]` entry: from time `at` on, the given values hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperationStep {
    /// Time, s, in [0, duration).
    pub at: f64,
    /// New weight on bit, N (> 0).
    pub wob: Option<f64>,
    /// New static bit friction coefficient.
    pub mu_s: Option<f64>,
    /// New Coulomb bit friction coefficient.
    pub mu_c: Option<f64>,
    /// New speed reference, rad/s (> 0).
    pub speed_ref: Option<f64>,
}

/// The operating values scheduled at a time (after applying the steps up to it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatingPoint {
    /// Weight on bit (set-point when a WOB actuator is installed), N.
    pub wob: f64,
    /// Static bit friction coefficient.
    pub mu_s: f64,
    /// Coulomb bit friction coefficient.
    pub mu_c: f64,
    /// Speed reference, rad/s.
    pub speed_ref: Option<f64>,
}

/// `[sensors]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorSpec {
    /// `bit_speed = { delay, noise_std }`: downhole bit-speed sensor, if installed.
    pub bit_speed: Option<BitSpeedSensor>,
    /// `surface_speed_noise_std`, rad/s (>= 0), default 0.
    pub surface_speed_noise_std: f64,
    /// `surface_torque_noise_std`, N·m (>= 0), default 0.
    pub surface_torque_noise_std: f64,
    /// `seed` of the noise generator (integer >= 0), default 0.
    pub seed: u64,
}

impl Default for SensorSpec {
    fn default() -> Self {
        Self { bit_speed: None, surface_speed_noise_std: 0.0, surface_torque_noise_std: 0.0, seed: 0 }
    }
}

/// Downhole bit-speed sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BitSpeedSensor {
    /// `delay`, s (>= 0), default 0.
    pub delay: f64,
    /// `noise_std`, rad/s (>= 0), default 0.
    pub noise_std: f64,
}

/// `[actuators.wob]`: WOB as a controlled input, first-order lag with rate limit and band.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WobActuatorSpec {
    /// `time_constant`, s (> 0).
    pub time_constant: f64,
    /// `rate_limit`, N/s (> 0).
    pub rate_limit: f64,
    /// `min`, N (> 0).
    pub min: f64,
    /// `max`, N (> min).
    pub max: f64,
}

// ---------------------------------------------------------------------------------
// Allowed keys per table (also the text of "allowed keys" messages).

const TOP_KEYS: &[&str] = &[
    "name",
    "description",
    "sim",
    "plant",
    "friction",
    "operation",
    "sensors",
    "actuators",
    "controller",
    "initial",
    "nominal",
];
const SIM_KEYS: &[&str] = &["duration", "sample_time", "window", "solver", "step", "rtol", "atol"];
const PLANT_KEYS: &[&str] = &["J_r", "J_b", "k", "c", "c_r", "c_b", "k_m", "u_min", "u_max", "du_max"];
const FRICTION_KEYS: &[&str] = &["rotary", "bit"];
const ROTARY_KEYS: &[&str] = &["law", "T_s", "T_c", "gamma", "D_v"];
const BIT_KEYS: &[&str] = &["law", "mu_s", "mu_c", "R_b", "gamma", "D_v"];
const OPERATION_KEYS: &[&str] = &["wob", "speed_ref", "steps"];
const STEP_KEYS: &[&str] = &["at", "wob", "mu_s", "mu_c", "speed_ref"];
const SENSOR_KEYS: &[&str] = &["bit_speed", "surface_speed_noise_std", "surface_torque_noise_std", "seed"];
const BIT_SENSOR_KEYS: &[&str] = &["delay", "noise_std"];
const ACTUATORS_KEYS: &[&str] = &["wob"];
const WOB_ACT_KEYS: &[&str] = &["time_constant", "rate_limit", "min", "max"];
const INITIAL_KEYS: &[&str] = &["phi_r", "w_r", "phi_b", "w_b"];
const NOMINAL_KEYS: &[&str] = &["J_r", "J_b", "k", "c", "c_r", "c_b", "k_m", "T_s_r", "T_c_r", "mu_s", "mu_c"];
const LAWS: &[&str] = &["coulomb", "quotient", "exponential"];
const SOLVERS: &[&str] = &["event", "fixed-step"];

// ---------------------------------------------------------------------------------
// Public entry points.

impl ScenarioSpec {
    /// Reads, parses and validates a scenario file, applying `--set KEY=VALUE` overrides.
    pub fn load(path: &Path, overrides: &[String]) -> Result<ScenarioSpec, InputError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| InputError::file(file.clone(), format!("cannot read scenario file: {e}")))?;
        Self::from_toml_str(&text, &file, overrides)
    }

    /// Parses and validates scenario text; `file` is used in messages and stored in the spec.
    pub fn from_toml_str(text: &str, file: &str, overrides: &[String]) -> Result<ScenarioSpec, InputError> {
        let mut root = parse_table(text, file)?;
        let index = LineIndex::build(text);
        let original = (!overrides.is_empty()).then(|| root.clone());
        let mut set_paths = Vec::new();
        for o in overrides {
            set_paths.push(apply_override(&mut root, o)?);
        }
        let finish = |e: InputError| {
            let e = locate(e, file, &index, &set_paths);
            match &original {
                Some(orig) if e.file != SET_ORIGIN => blame_new_tables(e, orig, &set_paths),
                _ => e,
            }
        };
        let spec = build_scenario(&root, file).map_err(finish)?;
        spec.validate().map_err(finish)?;
        spec.check_requirements(&spec.controller, file).map_err(finish)?;
        Ok(spec)
    }

    /// Checks every value rule of a typed spec (ranges, cross-field rules). Called by the
    /// loaders; call it again after changing a spec in code. Errors carry the dotted key
    /// and `file` = the spec's file (no line).
    pub fn validate(&self) -> Result<(), InputError> {
        let file = self.file.as_str();
        let pe = |e: ParamError, table: &str| param_error(file, e, table);
        let ke = |key: &str, msg: String| InputError::key(file, key, msg);
        if self.name.trim().is_empty() {
            return Err(ke("name", "must be a non-empty string".into()));
        }

        // [sim]
        let s = &self.sim;
        ParamError::check("duration", s.duration, s.duration > 0.0, "must be finite and > 0")
            .map_err(|e| pe(e, "sim"))?;
        ParamError::check(
            "sample_time",
            s.sample_time,
            s.sample_time > 0.0 && s.sample_time <= s.duration,
            "must be finite, > 0 and <= sim.duration",
        )
        .map_err(|e| pe(e, "sim"))?;
        if s.duration / s.sample_time > MAX_SAMPLES {
            return Err(ke(
                "sim.sample_time",
                format!(
                    "duration / sample_time = {:e} samples; at most {MAX_SAMPLES:e} allowed",
                    s.duration / s.sample_time
                ),
            ));
        }
        let (t0, t1) = s.window;
        if !(t0.is_finite() && t1.is_finite() && t0 >= 0.0 && t0 < t1 && t1 <= s.duration) {
            return Err(ke(
                "sim.window",
                format!("[{t0}, {t1}] must satisfy 0 <= t_start < t_end <= sim.duration = {}", s.duration),
            ));
        }
        let k0 = (t0 / s.sample_time - 1e-9).ceil();
        let k1 = (t1 / s.sample_time + 1e-9).floor();
        if k1 - k0 < 1.0 {
            return Err(ke(
                "sim.window",
                format!("[{t0}, {t1}] must contain at least 2 sample instants (sample_time = {})", s.sample_time),
            ));
        }
        for (key, v) in [("rtol", s.rtol), ("atol", s.atol)] {
            ParamError::check(key, v, v > 0.0 && v <= 1e-2, "must be in (0, 1e-2]").map_err(|e| pe(e, "sim"))?;
        }
        if let Some(h) = s.step {
            ParamError::check("step", h, h > 0.0 && h <= s.sample_time, "must be finite, > 0 and <= sim.sample_time")
                .map_err(|e| pe(e, "sim"))?;
        }
        if s.solver == SolverKind::FixedStep {
            let Some(h) = s.step else {
                return Err(ke("sim.step", "missing required key: solver = \"fixed-step\" needs a step (s)".into()));
            };
            let ratio = s.sample_time / h;
            if (ratio - ratio.round()).abs() > 1e-9 * ratio {
                return Err(ke(
                    "sim.step",
                    format!(
                        "sample_time = {} must be an integer multiple of step = {h} (ratio {ratio})",
                        s.sample_time
                    ),
                ));
            }
            if s.duration / h > MAX_FIXED_STEPS {
                return Err(ke(
                    "sim.step",
                    format!("duration / step = {:e} steps; at most {MAX_FIXED_STEPS:e} allowed", s.duration / h),
                ));
            }
        }

        // [plant]
        self.plant.validate().map_err(|e| pe(e, "plant"))?;
        let a = &self.actuator;
        if a.u_min.is_nan() || a.u_min == f64::INFINITY {
            return Err(ke("plant.u_min", format!("must be a finite number (got {}); omit it for no limit", a.u_min)));
        }
        if a.u_max.is_nan() || a.u_max == f64::NEG_INFINITY {
            return Err(ke("plant.u_max", format!("must be a finite number (got {}); omit it for no limit", a.u_max)));
        }
        if a.u_min >= a.u_max {
            return Err(ke("plant.u_max", format!("must be > plant.u_min = {} (got {})", a.u_min, a.u_max)));
        }
        if a.du_max.is_nan() || a.du_max <= 0.0 {
            return Err(ke("plant.du_max", format!("must be > 0, input units per second (got {})", a.du_max)));
        }

        // [friction]
        self.rotary.validate().map_err(|e| pe(e, "friction.rotary"))?;
        self.bit.validate().map_err(|e| pe(e, "friction.bit"))?;

        // [nominal] (true values already valid, so a failure involves a nominal key)
        let n = &self.nominal;
        self.nominal_plant().validate().map_err(|e| pe(e, "nominal"))?;
        if let Err(e) = self.nominal_rotary().validate() {
            // Friction names T_s / T_c; blame the nominal key that was given.
            let key = match (e.key.as_str(), n.t_s_r.is_some(), n.t_c_r.is_some()) {
                ("T_s", false, true) | ("T_c", _, true) => "T_c_r",
                _ => "T_s_r",
            };
            return Err(ke(
                &format!("nominal.{key}"),
                format!(
                    "nominal T_s_r = {}, T_c_r = {}: {} {}",
                    self.nominal_rotary().t_s,
                    self.nominal_rotary().t_c,
                    e.key,
                    e.rule
                ),
            ));
        }
        if let Err(e) = self.nominal_bit().validate() {
            let key = match (e.key.as_str(), n.mu_s.is_some(), n.mu_c.is_some()) {
                ("mu_s", false, true) => "mu_c",
                ("mu_c", true, false) => "mu_s",
                (k, _, _) => k,
            };
            return Err(ke(
                &format!("nominal.{key}"),
                format!(
                    "nominal mu_s = {}, mu_c = {}: {} {}",
                    self.nominal_bit().mu_s,
                    self.nominal_bit().mu_c,
                    e.key,
                    e.rule
                ),
            ));
        }

        // [operation]
        let op = &self.operation;
        ParamError::check("wob", op.wob, op.wob > 0.0, "must be finite and > 0 (N)").map_err(|e| pe(e, "operation"))?;
        if let Some(r) = op.speed_ref {
            ParamError::check("speed_ref", r, r > 0.0, "must be finite and > 0 (rad/s)")
                .map_err(|e| pe(e, "operation"))?;
        }
        let mut bit = self.bit;
        let mut prev_at = f64::NEG_INFINITY;
        for (i, st) in op.steps.iter().enumerate() {
            let table = format!("operation.steps[{i}]");
            ParamError::check("at", st.at, st.at >= 0.0 && st.at < s.duration, "must be in [0, sim.duration)")
                .map_err(|e| pe(e, &table))?;
            if st.at <= prev_at {
                return Err(ke(
                    &format!("{table}.at"),
                    format!("steps must be strictly increasing in `at` (got {} after {prev_at})", st.at),
                ));
            }
            prev_at = st.at;
            if st.wob.is_none() && st.mu_s.is_none() && st.mu_c.is_none() && st.speed_ref.is_none() {
                return Err(ke(
                    &table,
                    "a step must set at least one of wob, mu_s, mu_c, speed_ref besides `at`".into(),
                ));
            }
            if let Some(w) = st.wob {
                ParamError::check("wob", w, w > 0.0, "must be finite and > 0 (N)").map_err(|e| pe(e, &table))?;
            }
            if let Some(r) = st.speed_ref {
                ParamError::check("speed_ref", r, r > 0.0, "must be finite and > 0 (rad/s)")
                    .map_err(|e| pe(e, &table))?;
            }
            if let Some(m) = st.mu_s {
                bit.mu_s = m;
            }
            if let Some(m) = st.mu_c {
                bit.mu_c = m;
            }
            if let Err(e) = bit.validate() {
                // Name the key this step sets (mu_s vs mu_c), whichever broke the rule.
                let key = match (e.key.as_str(), st.mu_s.is_some(), st.mu_c.is_some()) {
                    ("mu_s", false, true) => "mu_c",
                    ("mu_c", true, false) => "mu_s",
                    (k, _, _) => k,
                };
                return Err(ke(
                    &format!("{table}.{key}"),
                    format!("after this step mu_s = {}, mu_c = {}: {} {}", bit.mu_s, bit.mu_c, e.key, e.rule),
                ));
            }
        }

        // [sensors]
        let sn = &self.sensors;
        if let Some(b) = sn.bit_speed {
            ParamError::check("delay", b.delay, b.delay >= 0.0, "must be finite and >= 0 (s)")
                .map_err(|e| pe(e, "sensors.bit_speed"))?;
            ParamError::check("noise_std", b.noise_std, b.noise_std >= 0.0, "must be finite and >= 0 (rad/s)")
                .map_err(|e| pe(e, "sensors.bit_speed"))?;
        }
        for (key, v) in [
            ("surface_speed_noise_std", sn.surface_speed_noise_std),
            ("surface_torque_noise_std", sn.surface_torque_noise_std),
        ] {
            ParamError::check(key, v, v >= 0.0, "must be finite and >= 0").map_err(|e| pe(e, "sensors"))?;
        }

        // [actuators.wob]
        if let Some(w) = &self.wob_actuator {
            let t = "actuators.wob";
            ParamError::check("time_constant", w.time_constant, w.time_constant > 0.0, "must be finite and > 0 (s)")
                .map_err(|e| pe(e, t))?;
            ParamError::check("rate_limit", w.rate_limit, w.rate_limit > 0.0, "must be finite and > 0 (N/s)")
                .map_err(|e| pe(e, t))?;
            ParamError::check("min", w.min, w.min > 0.0, "must be finite and > 0 (N)").map_err(|e| pe(e, t))?;
            ParamError::check("max", w.max, w.max > w.min, "must be finite and > actuators.wob.min")
                .map_err(|e| pe(e, t))?;
            if !(op.wob >= w.min && op.wob <= w.max) {
                return Err(ke(
                    "operation.wob",
                    format!("must lie within the WOB actuator band [{}, {}] (got {})", w.min, w.max, op.wob),
                ));
            }
        }

        // [controller]
        self.controller.validate().map_err(|e| pe(e, "controller"))?;

        // [initial]
        for (key, v) in INITIAL_KEYS.iter().zip(self.initial) {
            ParamError::check(key, v, true, "must be a finite number").map_err(|e| pe(e, "initial"))?;
        }
        Ok(())
    }

    /// Checks that the scenario provides every signal `controller` needs (bit-speed
    /// sensor, speed reference, WOB actuator). `file` is the file to blame (the
    /// scenario, or the controller file given with `--controller`).
    pub fn check_requirements(&self, controller: &ControllerSpec, file: &str) -> Result<(), InputError> {
        let r = controller.requires();
        let kind = controller.kind();
        if r.bit_speed && self.sensors.bit_speed.is_none() {
            return Err(InputError::key(
                file,
                "sensors.bit_speed",
                format!("controller kind `{kind}` needs a downhole bit-speed sensor: add `bit_speed = {{ delay = ..., noise_std = ... }}` to [sensors]"),
            ));
        }
        if r.speed_ref && self.operation.speed_ref.is_none() {
            return Err(InputError::key(
                file,
                "operation.speed_ref",
                format!("controller kind `{kind}` needs a speed reference: set operation.speed_ref (rad/s)"),
            ));
        }
        if r.wob_actuator && self.wob_actuator.is_none() {
            return Err(InputError::key(
                file,
                "actuators.wob",
                format!("controller kind `{kind}` commands the WOB: add an [actuators.wob] table"),
            ));
        }
        Ok(())
    }

    /// Plant parameters the controller is told (`[nominal]` where given, else `[plant]`).
    pub fn nominal_plant(&self) -> PlantParams {
        let (n, p) = (&self.nominal, &self.plant);
        PlantParams {
            j_r: n.j_r.unwrap_or(p.j_r),
            j_b: n.j_b.unwrap_or(p.j_b),
            k: n.k.unwrap_or(p.k),
            c: n.c.unwrap_or(p.c),
            c_r: n.c_r.unwrap_or(p.c_r),
            c_b: n.c_b.unwrap_or(p.c_b),
            k_m: n.k_m.unwrap_or(p.k_m),
        }
    }

    /// Rotary friction the controller is told: `[friction.rotary]` with T_s, T_c replaced
    /// by `nominal.T_s_r`, `nominal.T_c_r` where given.
    pub fn nominal_rotary(&self) -> Friction {
        Friction {
            t_s: self.nominal.t_s_r.unwrap_or(self.rotary.t_s),
            t_c: self.nominal.t_c_r.unwrap_or(self.rotary.t_c),
            ..self.rotary
        }
    }

    /// Bit friction coefficients the controller is told: `[friction.bit]` with mu_s, mu_c
    /// replaced by `nominal.mu_s`, `nominal.mu_c` where given.
    pub fn nominal_bit(&self) -> BitFriction {
        BitFriction {
            mu_s: self.nominal.mu_s.unwrap_or(self.bit.mu_s),
            mu_c: self.nominal.mu_c.unwrap_or(self.bit.mu_c),
            ..self.bit
        }
    }

    /// Operating values scheduled at time `t`: the `[operation]` values with every step
    /// whose `at <= t` applied in order.
    pub fn operating_point_at(&self, t: f64) -> OperatingPoint {
        let mut p = OperatingPoint {
            wob: self.operation.wob,
            mu_s: self.bit.mu_s,
            mu_c: self.bit.mu_c,
            speed_ref: self.operation.speed_ref,
        };
        for st in self.operation.steps.iter().take_while(|s| s.at <= t) {
            if let Some(v) = st.wob {
                p.wob = v;
            }
            if let Some(v) = st.mu_s {
                p.mu_s = v;
            }
            if let Some(v) = st.mu_c {
                p.mu_c = v;
            }
            if st.speed_ref.is_some() {
                p.speed_ref = st.speed_ref;
            }
        }
        p
    }

    /// Bit friction coefficients in force at time `t` (mu_s, mu_c after the steps).
    pub fn bit_coefficients_at(&self, t: f64) -> BitFriction {
        let p = self.operating_point_at(t);
        BitFriction { mu_s: p.mu_s, mu_c: p.mu_c, ..self.bit }
    }

    /// Bit friction torques at time `t` at the *scheduled* WOB (T_s = mu_s·Wob·R_b, ...).
    /// With a WOB actuator the actual WOB lags the set-point; use
    /// `bit_coefficients_at(t).at_wob(actual_wob)` then.
    pub fn bit_friction_at(&self, t: f64) -> Friction {
        let p = self.operating_point_at(t);
        self.bit_coefficients_at(t).at_wob(p.wob)
    }
}

/// Reads a controller file (a TOML table with `kind` plus that kind's fields, the same
/// as a scenario's `[controller]`) and returns (file stem, validated spec).
pub fn load_controller(path: &Path) -> Result<(String, ControllerSpec), InputError> {
    load_controller_with(path, &[])
}

/// [`load_controller`] with `--set` overrides of the controller, written as for a
/// scenario: `controller.u=8.3` (every key must start with `controller.`; see
/// [`split_controller_overrides`] to separate them from the scenario's).
pub fn load_controller_with(path: &Path, overrides: &[String]) -> Result<(String, ControllerSpec), InputError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| InputError::file(file.clone(), format!("cannot read controller file: {e}")))?;
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| file.clone());
    let spec = controller_from_toml_str_with(&text, &file, overrides)?;
    Ok((stem, spec))
}

/// Parses and validates controller-file text (see [`load_controller`]).
pub fn controller_from_toml_str(text: &str, file: &str) -> Result<ControllerSpec, InputError> {
    controller_from_toml_str_with(text, file, &[])
}

/// Parses and validates controller-file text with `controller.KEY=VALUE` overrides.
/// Keys in errors are relative to the file (`u`); on an overridden key the error names
/// `--set` and the full key (`controller.u`).
pub fn controller_from_toml_str_with(
    text: &str,
    file: &str,
    overrides: &[String],
) -> Result<ControllerSpec, InputError> {
    let mut root = parse_table(text, file)?;
    let index = LineIndex::build(text);
    let mut set_paths = Vec::new();
    for o in overrides {
        let rel = o.trim_start().strip_prefix("controller.").ok_or_else(|| {
            InputError::file(SET_ORIGIN, format!("`{o}`: a controller file takes only controller.KEY=VALUE overrides"))
        })?;
        let key = apply_override(&mut root, rel).map_err(|mut e| {
            e.key = e.key.map(|k| join("controller", &k));
            e
        })?;
        set_paths.push(key);
    }
    let finish = |e: InputError| {
        let mut e = locate(e, file, &index, &set_paths);
        if e.file == SET_ORIGIN {
            e.key = e.key.map(|k| join("controller", &k));
        }
        e
    };
    let spec = parse_controller(&Value::Table(root), "").map_err(finish)?;
    spec.validate().map_err(|e| finish(param_error(file, e, "")))?;
    Ok(spec)
}

/// Splits `--set` arguments into (scenario overrides, controller overrides): those whose
/// key starts with `controller.` go to the second list. Use it with `--controller FILE`:
/// the controller overrides then apply to the file's controller
/// ([`load_controller_with`]), not to the scenario's inline one.
pub fn split_controller_overrides(overrides: &[String]) -> (Vec<String>, Vec<String>) {
    overrides.iter().cloned().partition(|o| !o.trim_start().starts_with("controller."))
}

/// Parses one `--set` argument `KEY=VALUE` into (dotted key, TOML value). VALUE is a
/// TOML value (number, bool, array, inline table, quoted string); an unquoted word that
/// is not a number is taken as a string (`sim.solver=fixed-step`).
pub fn parse_override(arg: &str) -> Result<(String, Value), InputError> {
    let Some((k, v)) = arg.split_once('=') else {
        return Err(InputError::file(SET_ORIGIN, format!("`{arg}`: expected KEY=VALUE (e.g. friction.bit.mu_s=0.7)")));
    };
    let key = k.trim();
    if key.is_empty() {
        return Err(InputError::file(SET_ORIGIN, format!("`{arg}`: empty KEY before `=` (expected KEY=VALUE)")));
    }
    let segs = parse_key_path(key).map_err(|m| InputError::key(SET_ORIGIN, key, m))?;
    let key = path_string(&segs);
    let v = v.trim();
    if v.is_empty() {
        return Err(InputError::key(SET_ORIGIN, key, "missing VALUE after `=`"));
    }
    match toml::from_str::<Table>(&format!("v = {v}")) {
        Ok(mut t) if t.len() == 1 && t.contains_key("v") => Ok((key, t.remove("v").unwrap_or(Value::Boolean(false)))),
        _ => {
            let numeric_looking = v.starts_with(|c: char| c.is_ascii_digit() || c == '+' || c == '-' || c == '.');
            let structured = v.starts_with(['[', '{', '"', '\'']);
            let word = v.chars().all(|c| c.is_alphanumeric() || matches!(c, '-' | '_' | '.' | '+' | '/' | ':'));
            if !numeric_looking && !structured && word {
                Ok((key, Value::String(v.to_string())))
            } else {
                Err(InputError::key(
                    SET_ORIGIN,
                    key,
                    format!(
                        "`{v}` is not a valid value: use a number, true/false, [a, b], a quoted string or a bare word"
                    ),
                ))
            }
        }
    }
}

// ---------------------------------------------------------------------------------
// Parsing helpers.

type R<T> = Result<T, InputError>;

/// An error tied to `key`; the file and line are filled in by [`locate`].
fn kerr(key: &str, message: impl Into<String>) -> InputError {
    InputError { file: String::new(), key: Some(key.to_string()), line: None, message: message.into() }
}

fn param_error(file: &str, e: ParamError, table: &str) -> InputError {
    let key = if table.is_empty() { e.key.clone() } else { format!("{table}.{}", e.key) };
    InputError::key(file, key, format!("{} (got {})", e.rule, e.value))
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end].iter().filter(|&&b| b == b'\n').count() + 1
}

fn parse_table(text: &str, file: &str) -> R<Table> {
    text.parse::<Table>().map_err(|e| InputError {
        file: file.to_string(),
        key: None,
        line: e.span().map(|s| line_of(text, s.start)),
        message: format!(
            "{}invalid TOML: {}",
            e.span().map(|s| format!("line {}: ", line_of(text, s.start))).unwrap_or_default(),
            e.message().trim().replace('\n', "; ")
        ),
    })
}

/// Fills in file and line: errors on a key set (or under a key set) by `--set` are
/// blamed on `--set`; others on `file`, with the key's line from the source.
fn locate(mut e: InputError, file: &str, index: &LineIndex, set_paths: &[String]) -> InputError {
    let from_set = e.key.as_deref().is_some_and(|k| {
        set_paths.iter().any(|p| k == p || k.starts_with(&format!("{p}.")) || k.starts_with(&format!("{p}[")))
    });
    if from_set {
        e.file = SET_ORIGIN.to_string();
        e.line = None;
    } else {
        e.file = file.to_string();
        if e.line.is_none() {
            e.line = e.key.as_deref().and_then(|k| index.lookup(k));
        }
    }
    e
}

/// An error on a table that exists only because a `--set` created it (e.g. the unknown
/// table `plantx` of `--set plantx.J_r=1`) is blamed on `--set`.
fn blame_new_tables(mut e: InputError, original: &Table, set_paths: &[String]) -> InputError {
    let Some(key) = e.key.as_deref() else {
        return e;
    };
    let created_by_set =
        set_paths.iter().any(|p| p.starts_with(&format!("{key}.")) || p.starts_with(&format!("{key}[")));
    if created_by_set && !path_exists(original, key) {
        e.file = SET_ORIGIN.to_string();
        e.line = None;
    }
    e
}

fn path_exists(root: &Table, key: &str) -> bool {
    let Ok(segs) = parse_key_path(key) else {
        return false;
    };
    let mut cur = match segs.first() {
        Some(Seg::Key(k)) => match root.get(k) {
            Some(v) => v,
            None => return false,
        },
        _ => return false,
    };
    for seg in &segs[1..] {
        let next = match (seg, cur) {
            (Seg::Key(k), Value::Table(t)) => t.get(k),
            (Seg::Index(i), Value::Array(a)) => a.get(*i),
            _ => None,
        };
        match next {
            Some(v) => cur = v,
            None => return false,
        }
    }
    true
}

fn type_name(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a float",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a datetime",
        Value::Array(_) => "an array",
        Value::Table(_) => "a table",
    }
}

/// A table being read, with its dotted path.
struct Node<'a> {
    path: String,
    table: &'a Table,
}

impl<'a> Node<'a> {
    /// Opens `v` as the table at `path`, rejecting keys outside `allowed`.
    fn open(path: &str, v: &'a Value, allowed: &[&str]) -> R<Node<'a>> {
        let Value::Table(table) = v else {
            return Err(kerr(path, format!("must be a table, found {}", type_name(v))));
        };
        let node = Node { path: path.to_string(), table };
        for k in table.keys() {
            if !allowed.contains(&k.as_str()) {
                return Err(kerr(&node.key(k), format!("unknown key; allowed keys: {}", allowed.join(", "))));
            }
        }
        Ok(node)
    }

    fn key(&self, k: &str) -> String {
        join(&self.path, k)
    }

    fn table(&self, k: &str, allowed: &[&str], required: bool) -> R<Option<Node<'a>>> {
        match self.table.get(k) {
            Some(v) => Node::open(&self.key(k), v, allowed).map(Some),
            None if required => {
                Err(kerr(&self.key(k), format!("missing required table; keys: {}", allowed.join(", "))))
            }
            None => Ok(None),
        }
    }

    fn f64_opt(&self, k: &str) -> R<Option<f64>> {
        match self.table.get(k) {
            None => Ok(None),
            Some(v) => number(&self.key(k), v).map(Some),
        }
    }

    fn f64_req(&self, k: &str, what: &str) -> R<f64> {
        self.f64_opt(k)?.ok_or_else(|| kerr(&self.key(k), format!("missing required key: {what}")))
    }

    fn str_opt(&self, k: &str) -> R<Option<&'a str>> {
        match self.table.get(k) {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(s.as_str())),
            Some(v) => Err(kerr(&self.key(k), format!("expected a string, found {}", type_name(v)))),
        }
    }

    fn choice(&self, k: &str, allowed: &[&str]) -> R<Option<&'a str>> {
        match self.str_opt(k) {
            Ok(None) => Ok(None),
            Ok(Some(s)) if allowed.contains(&s) => Ok(Some(s)),
            Ok(Some(s)) => Err(kerr(&self.key(k), format!("`{s}` is not allowed; one of: {}", allowed.join(", ")))),
            Err(e) => Err(InputError { message: format!("{}; one of: {}", e.message, allowed.join(", ")), ..e }),
        }
    }
}

fn number(key: &str, v: &Value) -> R<f64> {
    let x = match v {
        Value::Float(x) => *x,
        Value::Integer(i) => *i as f64,
        other => return Err(kerr(key, format!("expected a number, found {}", type_name(other)))),
    };
    if x.is_finite() {
        Ok(x)
    } else {
        Err(kerr(key, format!("must be a finite number; nan and inf are not allowed (got {x})")))
    }
}

fn build_scenario(root: &Table, file: &str) -> R<ScenarioSpec> {
    let top_value = Value::Table(root.clone());
    let top = Node::open("", &top_value, TOP_KEYS)?;
    let name =
        top.str_opt("name")?.ok_or_else(|| kerr("name", "missing required key: the scenario's name (a string)"))?;
    let description = top.str_opt("description")?.unwrap_or("");

    // [sim]
    let sim_t = top.table("sim", SIM_KEYS, true)?.expect("required");
    let duration = sim_t.f64_req("duration", "run length, s (> 0)")?;
    let sample_time = sim_t.f64_req("sample_time", "controller sample time, s (> 0)")?;
    let window = match sim_t.table.get("window") {
        None => (0.0, duration),
        Some(Value::Array(a)) if a.len() == 2 => {
            let k = sim_t.key("window");
            (number(&k, &a[0])?, number(&k, &a[1])?)
        }
        Some(v) => {
            return Err(kerr(
                &sim_t.key("window"),
                format!("expected an array of two numbers [t_start, t_end], found {}", describe(v)),
            ))
        }
    };
    let solver = match sim_t.choice("solver", SOLVERS)? {
        None | Some("event") => SolverKind::Event,
        Some(_) => SolverKind::FixedStep,
    };
    let sim = SimSpec {
        duration,
        sample_time,
        window,
        solver,
        step: sim_t.f64_opt("step")?,
        rtol: sim_t.f64_opt("rtol")?.unwrap_or(DEFAULT_RTOL),
        atol: sim_t.f64_opt("atol")?.unwrap_or(DEFAULT_ATOL),
    };

    // [plant]
    let p = top.table("plant", PLANT_KEYS, true)?.expect("required");
    let plant = PlantParams {
        j_r: p.f64_req("J_r", "rotary-table inertia, kg·m² (> 0)")?,
        j_b: p.f64_req("J_b", "bit inertia, kg·m² (> 0)")?,
        k: p.f64_req("k", "string stiffness, N·m/rad (> 0)")?,
        c: p.f64_req("c", "string damping, N·m·s/rad (>= 0)")?,
        c_r: p.f64_req("c_r", "rotary-table viscous damping, N·m·s/rad (>= 0)")?,
        c_b: p.f64_req("c_b", "bit viscous damping, N·m·s/rad (>= 0)")?,
        k_m: p.f64_opt("k_m")?.unwrap_or(1.0),
    };
    let d = ActuatorLimits::default();
    let actuator = ActuatorLimits {
        u_min: p.f64_opt("u_min")?.unwrap_or(d.u_min),
        u_max: p.f64_opt("u_max")?.unwrap_or(d.u_max),
        du_max: p.f64_opt("du_max")?.unwrap_or(d.du_max),
    };

    // [friction]
    let fr = top.table("friction", FRICTION_KEYS, true)?.expect("required");
    let rt = fr.table("rotary", ROTARY_KEYS, true)?.expect("required");
    let rotary = Friction {
        t_s: rt.f64_req("T_s", "static (break-away) torque, N·m (>= T_c)")?,
        t_c: rt.f64_req("T_c", "Coulomb torque, N·m (>= 0)")?,
        law: slip_law(&rt)?,
        d_v: rt.f64_opt("D_v")?.unwrap_or(DEFAULT_D_V),
    };
    let bt = fr.table("bit", BIT_KEYS, true)?.expect("required");
    let bit = BitFriction {
        mu_s: bt.f64_req("mu_s", "static friction coefficient, in (0, 1)")?,
        mu_c: bt.f64_req("mu_c", "Coulomb friction coefficient, in (0, 1)")?,
        r_b: bt.f64_req("R_b", "bit radius, m (> 0)")?,
        law: slip_law(&bt)?,
        d_v: bt.f64_opt("D_v")?.unwrap_or(DEFAULT_D_V),
    };

    // [operation]
    let op = top.table("operation", OPERATION_KEYS, true)?.expect("required");
    let mut steps = Vec::new();
    match op.table.get("steps") {
        None => {}
        Some(Value::Array(a)) => {
            for (i, v) in a.iter().enumerate() {
                let st = Node::open(&format!("operation.steps[{i}]"), v, STEP_KEYS)?;
                steps.push(OperationStep {
                    at: st.f64_req("at", "time of the step, s, in [0, sim.duration)")?,
                    wob: st.f64_opt("wob")?,
                    mu_s: st.f64_opt("mu_s")?,
                    mu_c: st.f64_opt("mu_c")?,
                    speed_ref: st.f64_opt("speed_ref")?,
                });
            }
        }
        Some(v) => {
            return Err(kerr(
                "operation.steps",
                format!("expected an array of tables [[operation.steps]], found {}", type_name(v)),
            ))
        }
    }
    let operation =
        OperationSpec { wob: op.f64_req("wob", "weight on bit, N (> 0)")?, speed_ref: op.f64_opt("speed_ref")?, steps };

    // [sensors]
    let mut sensors = SensorSpec::default();
    if let Some(sn) = top.table("sensors", SENSOR_KEYS, false)? {
        if let Some(b) = sn.table("bit_speed", BIT_SENSOR_KEYS, false)? {
            sensors.bit_speed = Some(BitSpeedSensor {
                delay: b.f64_opt("delay")?.unwrap_or(0.0),
                noise_std: b.f64_opt("noise_std")?.unwrap_or(0.0),
            });
        }
        sensors.surface_speed_noise_std = sn.f64_opt("surface_speed_noise_std")?.unwrap_or(0.0);
        sensors.surface_torque_noise_std = sn.f64_opt("surface_torque_noise_std")?.unwrap_or(0.0);
        sensors.seed = match sn.table.get("seed") {
            None => 0,
            Some(Value::Integer(i)) if *i >= 0 => *i as u64,
            Some(v) => return Err(kerr("sensors.seed", format!("expected an integer >= 0, found {}", describe(v)))),
        };
    }

    // [actuators.wob]
    let mut wob_actuator = None;
    if let Some(act) = top.table("actuators", ACTUATORS_KEYS, false)? {
        if let Some(w) = act.table("wob", WOB_ACT_KEYS, false)? {
            wob_actuator = Some(WobActuatorSpec {
                time_constant: w.f64_req("time_constant", "first-order lag, s (> 0)")?,
                rate_limit: w.f64_req("rate_limit", "rate limit, N/s (> 0)")?,
                min: w.f64_req("min", "lowest WOB, N (> 0)")?,
                max: w.f64_req("max", "highest WOB, N (> min)")?,
            });
        }
    }

    // [controller]
    let controller = match root.get("controller") {
        Some(v) => parse_controller(v, "controller")?,
        None => {
            return Err(kerr(
                "controller",
                format!(
                    "missing required table: the default controller, `kind` = one of {}",
                    ControllerSpec::KINDS.join(", ")
                ),
            ))
        }
    };

    // [initial]
    let mut initial = [0.0; 4];
    if let Some(init) = top.table("initial", INITIAL_KEYS, false)? {
        for (slot, k) in initial.iter_mut().zip(INITIAL_KEYS) {
            *slot = init.f64_opt(k)?.unwrap_or(0.0);
        }
    }

    // [nominal]
    let mut nominal = NominalSpec::default();
    if let Some(nt) = top.table("nominal", NOMINAL_KEYS, false)? {
        let slots: [(&str, &mut Option<f64>); 11] = [
            ("J_r", &mut nominal.j_r),
            ("J_b", &mut nominal.j_b),
            ("k", &mut nominal.k),
            ("c", &mut nominal.c),
            ("c_r", &mut nominal.c_r),
            ("c_b", &mut nominal.c_b),
            ("k_m", &mut nominal.k_m),
            ("T_s_r", &mut nominal.t_s_r),
            ("T_c_r", &mut nominal.t_c_r),
            ("mu_s", &mut nominal.mu_s),
            ("mu_c", &mut nominal.mu_c),
        ];
        for (k, slot) in slots {
            *slot = nt.f64_opt(k)?;
        }
    }

    Ok(ScenarioSpec {
        name: name.to_string(),
        description: description.to_string(),
        file: file.to_string(),
        sim,
        plant,
        actuator,
        rotary,
        bit,
        operation,
        sensors,
        wob_actuator,
        controller,
        initial,
        nominal,
    })
}

fn describe(v: &Value) -> String {
    match v {
        Value::Array(a) => format!("an array of {} elements", a.len()),
        Value::Integer(i) => format!("{} ({i})", type_name(v)),
        Value::Float(x) => format!("{} ({x})", type_name(v)),
        other => type_name(other).to_string(),
    }
}

fn slip_law(t: &Node) -> R<SlipLaw> {
    let law = t
        .choice("law", LAWS)?
        .ok_or_else(|| kerr(&t.key("law"), format!("missing required key; one of: {}", LAWS.join(", "))))?;
    let gamma = t.f64_opt("gamma")?;
    match (law, gamma) {
        ("coulomb", None) => Ok(SlipLaw::Coulomb),
        ("coulomb", Some(_)) => Err(kerr(
            &t.key("gamma"),
            "only allowed with law = \"quotient\" or \"exponential\" (remove it for coulomb)",
        )),
        (_, None) => Err(kerr(
            &t.key("gamma"),
            format!("missing required key: law = \"{law}\" needs the decay rate gamma, s/rad (> 0)"),
        )),
        ("quotient", Some(g)) => Ok(SlipLaw::Quotient { gamma: g }),
        (_, Some(g)) => Ok(SlipLaw::Exponential { gamma: g }),
    }
}

/// Reads a controller table (`kind` + fields). `prefix` is its dotted path ("" for a
/// controller file). Value rules (validate) are left to the caller.
fn parse_controller(v: &Value, prefix: &str) -> R<ControllerSpec> {
    let Value::Table(t) = v else {
        return Err(kerr(
            if prefix.is_empty() { "kind" } else { prefix },
            format!("must be a table, found {}", type_name(v)),
        ));
    };
    let kinds = ControllerSpec::KINDS.join(", ");
    let kind_key = join(prefix, "kind");
    let kind = match t.get("kind") {
        None => return Err(kerr(&kind_key, format!("missing required key: the controller kind, one of {kinds}"))),
        Some(Value::String(s)) => s.as_str(),
        Some(v) => {
            return Err(kerr(&kind_key, format!("expected a string, found {}; known kinds: {kinds}", type_name(v))))
        }
    };
    if !ControllerSpec::KINDS.contains(&kind) {
        return Err(kerr(&kind_key, format!("unknown controller kind `{kind}`; known kinds: {kinds}")));
    }
    // Non-finite numbers anywhere in the table.
    fn finite(v: &Value, key: &str) -> R<()> {
        match v {
            Value::Float(x) if !x.is_finite() => {
                Err(kerr(key, format!("must be a finite number; nan and inf are not allowed (got {x})")))
            }
            Value::Array(a) => a.iter().enumerate().try_for_each(|(i, x)| finite(x, &format!("{key}[{i}]"))),
            Value::Table(t) => t.iter().try_for_each(|(k, x)| finite(x, &join(key, k))),
            _ => Ok(()),
        }
    }
    for (k, x) in t {
        finite(x, &join(prefix, k))?;
    }
    let first = match Value::Table(t.clone()).try_into::<ControllerSpec>() {
        Ok(spec) => return Ok(spec),
        Err(e) => e.message().trim().to_string(),
    };
    if let Some(f) = backticked_after(&first, "unknown field `") {
        let allowed = first
            .split_once("expected ")
            .map(|(_, rest)| rest.trim_start_matches("one of ").replace('`', ""))
            .unwrap_or_default();
        let allowed = if allowed.contains("no fields") || allowed.is_empty() {
            "kind".to_string()
        } else {
            format!("kind, {allowed}")
        };
        return Err(kerr(&join(prefix, &f), format!("unknown key for kind `{kind}`; allowed keys: {allowed}")));
    }
    if let Some(f) = backticked_after(&first, "missing field `") {
        return Err(kerr(&join(prefix, &f), format!("missing required key for controller kind `{kind}`")));
    }
    // A wrong type or value: the message does not name the field. Find it by removing one
    // field at a time; the culprit is the field whose removal changes the error.
    for k in t.keys().filter(|k| k.as_str() != "kind") {
        let mut t2 = t.clone();
        t2.remove(k);
        let changed = match Value::Table(t2).try_into::<ControllerSpec>() {
            Ok(_) => true,
            Err(e) => e.message().trim() != first,
        };
        if changed {
            return Err(kerr(&join(prefix, k), format!("wrong type or value: {first}")));
        }
    }
    Err(kerr(if prefix.is_empty() { "kind" } else { prefix }, first))
}

fn backticked_after(msg: &str, pat: &str) -> Option<String> {
    let start = msg.find(pat)? + pat.len();
    let len = msg[start..].find('`')?;
    Some(msg[start..start + len].to_string())
}

// ---------------------------------------------------------------------------------
// --set overrides.

#[derive(Debug, Clone, PartialEq)]
enum Seg {
    Key(String),
    Index(usize),
}

/// `a.b[0].c` or `a.b.0.c` -> segments.
fn parse_key_path(key: &str) -> Result<Vec<Seg>, String> {
    let bad = || format!("`{key}` is not a dotted key (e.g. friction.bit.mu_s or operation.steps[0].wob)");
    if key.is_empty() {
        return Err("empty KEY before `=`".into());
    }
    let mut segs = Vec::new();
    for part in key.split('.') {
        let part = part.trim();
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if name.is_empty() && segs.is_empty() {
            return Err(bad());
        }
        if !name.is_empty() {
            if !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
                return Err(bad());
            }
            if name.chars().all(|c| c.is_ascii_digit()) && !segs.is_empty() {
                segs.push(Seg::Index(name.parse().map_err(|_| bad())?));
            } else {
                segs.push(Seg::Key(name.to_string()));
            }
        } else if rest.is_empty() {
            return Err(bad());
        }
        while !rest.is_empty() {
            let close = rest.find(']').ok_or_else(bad)?;
            let idx: usize = rest[1..close].trim().parse().map_err(|_| bad())?;
            segs.push(Seg::Index(idx));
            rest = &rest[close + 1..];
            if !rest.is_empty() && !rest.starts_with('[') {
                return Err(bad());
            }
        }
    }
    Ok(segs)
}

fn path_string(segs: &[Seg]) -> String {
    let mut s = String::new();
    for seg in segs {
        match seg {
            Seg::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Seg::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// Applies one `KEY=VALUE` to the parsed table; returns the normalised dotted key.
fn apply_override(root: &mut Table, arg: &str) -> R<String> {
    let (key, value) = parse_override(arg)?;
    let segs = parse_key_path(&key).map_err(|m| InputError::key(SET_ORIGIN, key.as_str(), m))?;
    let mut cur = Value::Table(std::mem::take(root));
    let res = set_in(&mut cur, &segs, value, &mut Vec::new());
    if let Value::Table(t) = cur {
        *root = t;
    }
    res.map_err(|m| InputError::key(SET_ORIGIN, key.as_str(), m))?;
    Ok(key)
}

fn set_in(cur: &mut Value, segs: &[Seg], value: Value, done: &mut Vec<Seg>) -> Result<(), String> {
    let Some((seg, rest)) = segs.split_first() else {
        *cur = value;
        return Ok(());
    };
    let here = if done.is_empty() { "the scenario".to_string() } else { format!("`{}`", path_string(done)) };
    match (seg, cur) {
        (Seg::Key(k), Value::Table(t)) => {
            let child = t.entry(k.clone()).or_insert_with(|| Value::Table(Table::new()));
            done.push(seg.clone());
            set_in(child, rest, value, done)
        }
        (Seg::Index(i), Value::Array(a)) => {
            let n = a.len();
            let child = a.get_mut(*i).ok_or_else(|| format!("index {i} out of range: {here} has {n} elements"))?;
            done.push(seg.clone());
            set_in(child, rest, value, done)
        }
        (Seg::Key(_), other) => Err(format!("{here} is {}, not a table", type_name(other))),
        (Seg::Index(_), other) => Err(format!("{here} is {}, not an array", type_name(other))),
    }
}

// ---------------------------------------------------------------------------------
// Key -> line map of the original text (best effort; toml 0.8 keeps no spans in Value).

struct LineIndex {
    map: HashMap<String, usize>,
}

impl LineIndex {
    fn build(text: &str) -> Self {
        let mut map = HashMap::new();
        let mut prefix = String::new();
        let mut aot: HashMap<String, usize> = HashMap::new();
        for (i, raw) in text.lines().enumerate() {
            let line = i + 1;
            let s = raw.trim();
            if s.is_empty() || s.starts_with('#') {
                continue;
            }
            if let Some(inner) = s.strip_prefix("[[") {
                if let Some(end) = inner.find("]]") {
                    let p = norm_key(&inner[..end]);
                    let n = aot.entry(p.clone()).or_insert(0);
                    prefix = format!("{p}[{n}]");
                    *n += 1;
                    map.entry(p).or_insert(line);
                    map.entry(prefix.clone()).or_insert(line);
                }
                continue;
            }
            if let Some(inner) = s.strip_prefix('[') {
                if let Some(end) = inner.find(']') {
                    prefix = norm_key(&inner[..end]);
                    map.entry(prefix.clone()).or_insert(line);
                }
                continue;
            }
            Self::pairs(s, &prefix, line, &mut map);
        }
        LineIndex { map }
    }

    /// Records `key = value` pairs of one line (recursing into inline tables).
    fn pairs(s: &str, prefix: &str, line: usize, map: &mut HashMap<String, usize>) {
        for part in split_top(s) {
            let Some(eq) = part.find('=') else { continue };
            let raw_key = &part[..eq];
            if !raw_key.chars().all(|c| c.is_alphanumeric() || matches!(c, '_' | '-' | '.' | ' ' | '\t' | '"' | '\'')) {
                continue;
            }
            let k = norm_key(raw_key);
            if k.is_empty() {
                continue;
            }
            let full = join(prefix, &k);
            map.entry(full.clone()).or_insert(line);
            let rest = part[eq + 1..].trim();
            if let Some(inner) = rest.strip_prefix('{') {
                let inner = inner.strip_suffix('}').unwrap_or(inner);
                Self::pairs(inner, &full, line, map);
            }
        }
    }

    /// Line of `key`, else of its closest enclosing table.
    fn lookup(&self, key: &str) -> Option<usize> {
        let mut k = key;
        loop {
            if let Some(&l) = self.map.get(k) {
                return Some(l);
            }
            let cut = k.rfind(['.', '['])?;
            k = &k[..cut];
        }
    }
}

/// Splits a line at top-level commas (outside strings, brackets and braces); stops at a comment.
fn split_top(s: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let (mut depth, mut start, mut quote) = (0i32, 0usize, None::<char>);
    for (i, c) in s.char_indices() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(&s[start..i]);
                start = i + 1;
            }
            (None, '#') => {
                out.push(&s[start..i]);
                return out;
            }
            _ => {}
        }
    }
    out.push(&s[start..]);
    out
}

fn norm_key(k: &str) -> String {
    k.split('.').map(|p| p.trim().trim_matches(|c| c == '"' || c == '\'')).collect::<Vec<_>>().join(".")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_index_finds_keys_tables_and_inline_tables() {
        let text = "name = \"x\"\n[sim]\nduration = 1 # c\n[sensors]\nbit_speed = { delay = 0.1, noise_std = 2 }\n[[operation.steps]]\nat = 1\n[[operation.steps]]\nat = 2\n";
        let ix = LineIndex::build(text);
        assert_eq!(ix.lookup("name"), Some(1));
        assert_eq!(ix.lookup("sim.duration"), Some(3));
        assert_eq!(ix.lookup("sim.window"), Some(2));
        assert_eq!(ix.lookup("sensors.bit_speed.noise_std"), Some(5));
        assert_eq!(ix.lookup("operation.steps[1].at"), Some(9));
        assert_eq!(ix.lookup("operation.steps[0].wob"), Some(6));
        assert_eq!(ix.lookup("plant.J_r"), None);
    }

    #[test]
    fn key_paths() {
        assert_eq!(path_string(&parse_key_path("operation.steps.1.wob").unwrap()), "operation.steps[1].wob");
        assert_eq!(path_string(&parse_key_path("operation.steps[1].wob").unwrap()), "operation.steps[1].wob");
        assert!(parse_key_path("a..b").is_err());
        assert!(parse_key_path("a b").is_err());
        assert!(parse_key_path("[0]").is_err());
    }

    #[test]
    fn override_values() {
        assert_eq!(parse_override("sim.solver=fixed-step").unwrap().1, Value::String("fixed-step".into()));
        assert_eq!(parse_override("a=1").unwrap().1, Value::Integer(1));
        assert_eq!(parse_override("a = \"x y\"").unwrap().1, Value::String("x y".into()));
        assert!(parse_override("a=1e").is_err());
        assert!(parse_override("a=[1,").is_err());
        assert!(parse_override("a").is_err());
        assert!(parse_override("=1").is_err());
    }
}
