//! Scenario and controller files -> typed, validated specs; `--set` overrides.
//!
//! A scenario file is TOML with keys named after the paper's symbols (see DESIGN.md,
//! "Files"). Loading is strict: an unknown key (at any level), a missing required key,
//! a wrong type, a non-finite number (`nan`, `inf`) or a non-physical value is an
//! [`InputError`] naming the file, the dotted key (`plant.J_r`, `friction.bit.mu_s`,
//! `operation.steps[1].wob`, `controller.u`), the line where it is known, the rule, and
//! for unknown keys and choices the allowed values.
//!
//! Pipeline: text -> `toml::Table` ([`ScenarioSource`]) -> `--set` overrides applied to
//! the table ([`overrides`]) -> serde into the file schema (`deny_unknown_fields`; key
//! paths from `serde_path_to_error`, structured errors from [`de`]) -> the typed
//! [`ScenarioSpec`] -> [`ScenarioSpec::validate`] (physical ranges and cross-key rules).
//! Overrides therefore go through exactly the same checks as the file; an error on an
//! overridden key names `--set` ([`SET_ORIGIN`]) as its file. Lines come from the spans
//! of the source text ([`locate`]), looked up only when an error needs one.
//!
//! Modules: `types` (the typed parts, most of them also the serde schema of their
//! table, each with `validate()`), `file` (schema of the other tables and the conversion),
//! `de` (serde plumbing), `overrides` (`--set`), `locate` (lines and blame).
//!
//! ```
//! use std::path::Path;
//! use stickslip::input::{ScenarioSource, ScenarioSpec};
//! let path = Path::new("scenarios/paper-fig3-u7.4.toml");
//! let s = ScenarioSpec::load(path, &["operation.wob=50".into()]).unwrap();
//! assert_eq!((s.operation.wob, s.sim.window), (50.0, (100.0, 200.0)));
//! let e = ScenarioSpec::load(path, &["plant.J_r=-1".into()]).unwrap_err();
//! assert_eq!((e.file.as_str(), e.key.as_deref()), ("--set", Some("plant.J_r")));
//! let text = std::fs::read_to_string(path).unwrap().replace("J_b", "J_x");
//! let e = ScenarioSpec::from_toml_str(&text, "demo.toml", &[]).unwrap_err();
//! assert_eq!((e.key.as_deref(), e.line), (Some("plant.J_x"), Some(12)));
//! assert!(e.message.contains("allowed keys: model, J_r, J_b, k, c"), "{e}");
//!
//! // One parsed source, many specs (e.g. the points of a sweep): no text is re-parsed.
//! let source = ScenarioSource::read(path).unwrap();
//! for wob in [60, 80] {
//!     let s = source.with_overrides(&[format!("operation.wob={wob}")]).unwrap();
//!     assert_eq!(s.operation.wob, wob as f64);
//! }
//! ```

mod de;
mod file;
mod locate;
mod overrides;
mod types;

use std::path::Path;
use std::sync::Arc;

use serde::de::DeserializeOwned;
use toml::{Table, Value};

/// The parts of a scenario that are the simulator's own types (each the serde schema of
/// its table, with its `validate()`), re-exported where the file format is described.
pub use crate::plant::{TorqueLimits, WobHoist};
pub use crate::sim::sensors::{BitSpeedSensor, SensorConfig};
pub use crate::sim::setup::{OperatingValues, ScheduleStep};
pub use overrides::{parse_override, split_controller_overrides};
pub use types::{
    NominalSpec, OperationSpec, SimSpec, SolverKind, StringTable, WellTable, DEFAULT_ATOL, DEFAULT_RTOL,
    MAX_FIXED_STEPS, MAX_SAMPLES, MAX_STRING_ELEMENTS,
};

use crate::control::{ControllerSpec, Requirements};
use crate::error::join_key;
use crate::error::{InputError, InputErrorKind, ParamError};
use crate::plant::{BitFriction, Friction, PlantParams};
use crate::sim::setup::Schedule;
use de::{de_failure, finite, Seg};
use locate::parse_table;
use overrides::apply_override;
use types::given;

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
    /// `[plant]` J_r, J_b, k, c, c_r, c_b (required), k_m (default 1). With
    /// `plant.model = "string"`, `k` = G·J_p/L of `[string]` and `c` = 0 (k and c are
    /// not allowed in the file then), so that 2-DOF consumers see the equivalent spring.
    pub plant: PlantParams,
    /// `[plant]` u_min, u_max, du_max (optional): the top-drive rating.
    pub actuator: TorqueLimits,
    /// `[friction.rotary]`: torques T_s, T_c in N·m.
    pub rotary: Friction,
    /// `[friction.bit]`: coefficients; torques follow from the WOB.
    pub bit: BitFriction,
    /// `[operation]`.
    pub operation: OperationSpec,
    /// `[sensors]`.
    pub sensors: SensorConfig,
    /// `[actuators.wob]` (optional): WOB as a controlled input.
    pub wob_actuator: Option<WobHoist>,
    /// `[controller]` (required): the default controller.
    pub controller: ControllerSpec,
    /// `[initial]` phi_r, w_r, phi_b, w_b (each optional, default 0: rest, no twist).
    pub initial: [f64; 4],
    /// `[nominal]` (optional): the plant values the controller is told (designed on);
    /// each key omitted defaults to the true value of `[plant]`/`[friction]`. See
    /// [`ScenarioSpec::nominal_plant`], [`ScenarioSpec::nominal_rotary`],
    /// [`ScenarioSpec::nominal_bit`].
    pub nominal: NominalSpec,
    /// `[string]`: the pipe of the n-element string model; `Some` exactly when
    /// `plant.model = "string"` (default `"two-inertia"`, the paper's model (4): `None`).
    pub string: Option<crate::plant::string::StringParams>,
    /// `[drive]` (optional): the top drive's fast inner loop ([`types::DriveSpec`]; None: off).
    pub drive: Option<types::DriveSpec>,
}

/// A parsed scenario file (or text), before overrides: build any number of specs from
/// it with [`ScenarioSource::with_overrides`], without re-parsing or re-serialising.
/// The source text is kept (shared) to give errors their line numbers.
#[derive(Debug, Clone)]
pub struct ScenarioSource {
    /// Path (or name) of the file, for messages.
    pub file: String,
    /// The parsed table. Change it in code to build variants; errors on keys it has and
    /// the text does not get no line.
    pub table: Table,
    text: Arc<str>,
}

/// A parsed controller file (a TOML table with `kind` plus that kind's fields, the same
/// as a scenario's `[controller]`), before overrides.
#[derive(Debug, Clone)]
pub struct ControllerFile {
    /// Path (or name) of the file, for messages.
    pub file: String,
    /// The file stem: the name the controller is reported by.
    pub stem: String,
    /// The parsed table.
    pub table: Table,
    text: Arc<str>,
}

impl ScenarioSource {
    /// Reads and parses a scenario file.
    pub fn read(path: &Path) -> Result<Self, InputError> {
        let file = path.display().to_string();
        Self::parse(&read_text(path, &file, "scenario")?, &file)
    }

    /// Parses scenario text; `file` names it in messages.
    pub fn parse(text: &str, file: &str) -> Result<Self, InputError> {
        Ok(Self { file: file.to_string(), table: parse_table(text, file)?, text: text.into() })
    }

    /// The validated spec with `--set KEY=VALUE` overrides applied to (a copy of) the
    /// table first. Checks the scenario's own controller's requirements.
    pub fn with_overrides(&self, overrides: &[String]) -> Result<ScenarioSpec, InputError> {
        let ctrl = [Seg::Key("controller".into())];
        load(self.table.clone(), (&self.file, &self.text), overrides, ("", &ctrl), |f: file::ScenarioFile| {
            let spec = f.into_spec(&self.file)?;
            spec.validate()?;
            spec.check_requirements(&spec.controller, &self.file)?;
            Ok(spec)
        })
    }
}

impl ControllerFile {
    /// Reads and parses a controller file.
    pub fn read(path: &Path) -> Result<Self, InputError> {
        let file = path.display().to_string();
        Self::parse(&read_text(path, &file, "controller")?, &file)
    }

    /// Parses controller-file text; `file` names it in messages, its stem the controller.
    pub fn parse(text: &str, file: &str) -> Result<Self, InputError> {
        let stem = Path::new(file).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| file.into());
        Ok(Self { file: file.to_string(), stem, table: parse_table(text, file)?, text: text.into() })
    }

    /// The validated spec with `controller.KEY=VALUE` overrides (every key must start
    /// with `controller.`). Keys in errors are relative to the file (`u`); an error on an
    /// overridden key names `--set` and the full key (`controller.u`).
    pub fn with_overrides(&self, overrides: &[String]) -> Result<ControllerSpec, InputError> {
        load(self.table.clone(), (&self.file, &self.text), overrides, ("controller.", &[]), |spec: ControllerSpec| {
            spec.validate().map_err(|e| param_error(e, ""))?;
            Ok(spec)
        })
    }
}

/// The pipeline of both file kinds: overrides applied to `table` (each key must start
/// with `prefix`, which is stripped), serde into `T` (`ctrl`: the path of the controller
/// table, see [`de_failure`]), finiteness, then `then`; every error blamed on the file
/// (`source` = its name and text) or on `--set`.
fn load<T: DeserializeOwned, R>(
    mut table: Table,
    (file, text): (&str, &str),
    overrides: &[String],
    (prefix, ctrl): (&str, &[Seg]),
    then: impl FnOnce(T) -> Result<R, InputError>,
) -> Result<R, InputError> {
    let mut set_paths = Vec::new();
    for o in overrides {
        let rel = if prefix.is_empty() { Some(o.as_str()) } else { o.trim_start().strip_prefix(prefix) };
        let rel = rel.ok_or_else(|| {
            let msg = format!("`{o}`: a controller file takes only controller.KEY=VALUE overrides");
            InputError::file(SET_ORIGIN, msg).with_kind(InputErrorKind::Override)
        })?;
        let key = apply_override(&mut table, rel)
            .map_err(|e| InputError { key: e.key.map(|k| format!("{prefix}{k}")), ..e })?;
        set_paths.push(key);
    }
    let blame = |e| locate::blame(e, (file, text), &set_paths, prefix);
    let root = Value::Table(table);
    let parsed: T = de::from_value(&root).map_err(|(path, e)| blame(de_failure(&root, path, e, ctrl)))?;
    finite(&root, &mut Vec::new()).map_err(blame)?;
    then(parsed).map_err(blame)
}

fn read_text(path: &Path, file: &str, what: &str) -> Result<String, InputError> {
    std::fs::read_to_string(path)
        .map_err(|e| InputError::file(file, format!("cannot read {what} file: {e}")).with_kind(InputErrorKind::Io))
}

impl ScenarioSpec {
    /// Reads, parses and validates a scenario file, applying `--set KEY=VALUE` overrides.
    pub fn load(path: &Path, overrides: &[String]) -> Result<ScenarioSpec, InputError> {
        ScenarioSource::read(path)?.with_overrides(overrides)
    }

    /// Parses and validates scenario text; `file` is used in messages and stored in the spec.
    pub fn from_toml_str(text: &str, file: &str, overrides: &[String]) -> Result<ScenarioSpec, InputError> {
        ScenarioSource::parse(text, file)?.with_overrides(overrides)
    }

    /// The n-element string with the end data (J_r, J_b, c_r, c_b, k_m) of `plant` as it
    /// is now (None for the two-inertia model): the simulator's string.
    pub fn string_plant(&self) -> Option<crate::plant::string::StringParams> {
        self.string.as_ref().map(|s| s.clone().with_ends(&self.plant))
    }

    /// The resolved inner loop of `[drive]` (None when the table is absent): defaults of
    /// [`types::DriveSpec`] filled in from the true plant (the drive knows its own top).
    pub fn drive_settings(&self) -> Option<crate::sim::drive_loop::DriveSettings> {
        use crate::sim::drive_loop::{DriveSettings, DEFAULT_INERTIA_FRACTION, DEFAULT_SAMPLE_TIME};
        let d = self.drive?;
        let p = &self.plant;
        let z = self.string_plant().map_or((p.k * p.j_b).sqrt(), |s| s.impedance());
        Some(DriveSettings {
            sample_time: d.sample_time.unwrap_or(DEFAULT_SAMPLE_TIME.min(self.sim.sample_time)),
            inertia: p.j_r,
            apparent_inertia: d.inertia.unwrap_or(DEFAULT_INERTIA_FRACTION * p.j_r),
            damping: d.damping.unwrap_or((z - p.c_r).max(0.0)),
            loss: p.c_r,
            torque_range: (p.k_m * self.actuator.u_min, p.k_m * self.actuator.u_max),
        })
    }

    /// Checks every value rule of a typed spec (ranges, cross-field rules). Called by the
    /// loaders; call it again after changing a spec in code. Errors carry the dotted key
    /// and `file` = the spec's file (no line).
    pub fn validate(&self) -> Result<(), InputError> {
        self.validate_in().map_err(|e| InputError { file: self.file.clone(), ..e })
    }

    /// [`ScenarioSpec::validate`] with keys dotted from the root and no file.
    fn validate_in(&self) -> Result<(), InputError> {
        let within = |table: &'static str| move |e: InputError| e.within(table);
        let pe = |table: &'static str| move |e: ParamError| param_error(e, table);
        if self.name.trim().is_empty() {
            return Err(InputError::rule("name", InputErrorKind::BadValue, "must be a non-empty string"));
        }
        self.sim.validate().map_err(within("sim"))?;
        self.string.as_ref().map_or(Ok(()), types::validate_string)?;
        self.plant.validate().map_err(pe("plant"))?;
        self.actuator.validate().map_err(within("plant"))?;
        self.rotary.validate().map_err(pe("friction.rotary"))?;
        self.bit.validate().map_err(pe("friction.bit"))?;
        self.validate_nominal()?;
        self.operation.validate(self.sim.duration, &self.bit).map_err(within("operation"))?;
        self.sensors.validate().map_err(within("sensors"))?;
        if let Some(w) = &self.wob_actuator {
            w.validate().map_err(within("actuators.wob"))?;
            let wob = self.operation.wob;
            if !(wob >= w.min && wob <= w.max) {
                let msg = format!("must lie within the WOB actuator band [{}, {}] (got {wob})", w.min, w.max);
                return Err(InputError::rule("operation.wob", InputErrorKind::OutOfRange, msg));
            }
        }
        self.controller.validate().map_err(pe("controller"))?;
        if let Some(d) = &self.drive {
            d.validate(self.sim.sample_time, self.plant.j_r).map_err(within("drive"))?;
        }
        for (key, v) in ["phi_r", "w_r", "phi_b", "w_b"].iter().zip(self.initial) {
            types::check(key, v, true, "must be a finite number").map_err(within("initial"))?;
        }
        Ok(())
    }

    /// `[nominal]` against the true values (already valid, so a failure involves a
    /// nominal key). Keys dotted from the root.
    fn validate_nominal(&self) -> Result<(), InputError> {
        let n = &self.nominal;
        // On the string the controller is told the equivalent two-inertia model of the
        // nominal string: k and c follow from [string], so a nominal k or c would be
        // silently ignored.
        if let (Some(_), Some(key)) = (&self.string, [("k", n.k), ("c", n.c)].iter().find(|(_, v)| v.is_some())) {
            let msg = "not allowed with plant.model = \"string\": the controller is told the equivalent two-inertia \
                       model of the string (k and c follow from [string]); allowed nominal keys here: J_r, J_b, c_r, \
                       c_b, k_m, T_s_r, T_c_r, mu_s, mu_c";
            return Err(InputError::rule(format!("nominal.{}", key.0), InputErrorKind::BadValue, msg));
        }
        self.nominal_plant().validate().map_err(|e| param_error(e, "nominal"))?;
        let out =
            |key: String, msg: String| Err(InputError::rule(format!("nominal.{key}"), InputErrorKind::OutOfRange, msg));
        let (r, b) = (self.nominal_rotary(), self.nominal_bit());
        if let Err(e) = r.validate() {
            // Friction names T_s / T_c; blame the nominal key that was given.
            let key = given(&e.key, ("T_s", n.t_s_r.is_some()), ("T_c", n.t_c_r.is_some()));
            return out(
                format!("{key}_r"),
                format!("nominal T_s_r = {}, T_c_r = {}: {} {}", r.t_s, r.t_c, e.key, e.rule),
            );
        }
        if let Err(e) = b.validate() {
            let key = given(&e.key, ("mu_s", n.mu_s.is_some()), ("mu_c", n.mu_c.is_some()));
            return out(key.into(), format!("nominal mu_s = {}, mu_c = {}: {} {}", b.mu_s, b.mu_c, e.key, e.rule));
        }
        Ok(())
    }

    /// Checks that the scenario provides every signal `controller` needs (bit-speed
    /// sensor, speed reference, WOB actuator). `file` is the file to blame (the
    /// scenario, or the controller file given with `--controller`).
    pub fn check_requirements(&self, controller: &ControllerSpec, file: &str) -> Result<(), InputError> {
        self.check_requirements_of(controller.requires(), controller.kind(), file)
    }

    /// [`ScenarioSpec::check_requirements`] for any controller (a registered kind or a
    /// factory): `r` what it needs, `kind` how the message names it.
    pub fn check_requirements_of(&self, r: Requirements, kind: &str, file: &str) -> Result<(), InputError> {
        let need = |key, msg| Err(InputError::key(file, key, format!("controller kind `{kind}` {msg}")));
        if r.bit_speed && self.sensors.bit_speed.is_none() {
            let add = "add `bit_speed = { delay = ..., noise_std = ... }` to [sensors]";
            return need("sensors.bit_speed", format!("needs a downhole bit-speed sensor: {add}"));
        }
        if r.speed_ref && self.operation.speed_ref.is_none() {
            return need("operation.speed_ref", "needs a speed reference: set operation.speed_ref (rad/s)".into());
        }
        if r.wob_actuator && self.wob_actuator.is_none() {
            return need("actuators.wob", "commands the WOB: add an [actuators.wob] table".into());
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
        let n = &self.nominal;
        Friction { t_s: n.t_s_r.unwrap_or(self.rotary.t_s), t_c: n.t_c_r.unwrap_or(self.rotary.t_c), ..self.rotary }
    }

    /// Bit friction coefficients the controller is told: `[friction.bit]` with mu_s, mu_c
    /// replaced by `nominal.mu_s`, `nominal.mu_c` where given.
    pub fn nominal_bit(&self) -> BitFriction {
        let n = &self.nominal;
        BitFriction { mu_s: n.mu_s.unwrap_or(self.bit.mu_s), mu_c: n.mu_c.unwrap_or(self.bit.mu_c), ..self.bit }
    }

    /// The operating schedule of the run (initial `[operation]` values and the steps),
    /// as the simulator takes it.
    pub fn schedule(&self) -> Schedule {
        let (op, b) = (&self.operation, &self.bit);
        let initial = OperatingValues { wob: op.wob, mu_s: b.mu_s, mu_c: b.mu_c, speed_ref: op.speed_ref };
        Schedule { initial, steps: op.steps.clone() }
    }

    /// Operating values scheduled at time `t`: the `[operation]` values with every step
    /// whose `at <= t` applied in order. A step with `ramp` moves `wob` and `speed_ref`
    /// linearly from the values in force before it, reaching the new values at
    /// `at + ramp` (exactly); `mu_s`, `mu_c` jump at `at` ([`Schedule::at`]).
    pub fn operating_point_at(&self, t: f64) -> OperatingValues {
        self.schedule().at(t)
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
        self.bit_coefficients_at(t).at_wob(self.operating_point_at(t).wob)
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
    let source = ControllerFile::read(path)?;
    Ok((source.stem.clone(), source.with_overrides(overrides)?))
}

/// Parses and validates controller-file text (see [`load_controller`]).
pub fn controller_from_toml_str(text: &str, file: &str) -> Result<ControllerSpec, InputError> {
    ControllerFile::parse(text, file)?.with_overrides(&[])
}

/// A [`ParamError`] of the table `table` (dotted from the root; "" for the root).
pub(crate) fn param_error(e: ParamError, table: &str) -> InputError {
    InputError::rule(join_key(table, &e.key), InputErrorKind::OutOfRange, format!("{} (got {})", e.rule, e.value))
}
