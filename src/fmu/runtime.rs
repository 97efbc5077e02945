//! The FMU at run time: the FMI 2.0 co-simulation state machine (instantiated ->
//! initialisation mode -> step mode -> terminated), value access by value reference,
//! and `doStep` over a [`Stepper`] (the steppable simulation). Every misuse is an
//! [`FmuError`] with the FMI status to return and a message naming the variable or the
//! argument; the C shell (`fmu/` crate) logs it and returns the status.

use std::path::{Path, PathBuf};

use super::model::{variables, Causality, Signal, VarKind, VarType, Variable};
use super::{Embedded, SCENARIO_RESOURCE, SETTINGS_RESOURCE};
use crate::control::Command;
use crate::error::SimError;
use crate::input::{ScenarioSource, ScenarioSpec};

/// The FMI status an [`FmuError`] maps to (`fmi2Status`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FmuStatus {
    /// `fmi2Error`: the call failed; the instance may be reset or freed.
    Error,
    /// `fmi2Fatal`: the instance is unusable.
    Fatal,
}

/// A failed FMI call: the status to return and the message to log.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct FmuError {
    /// Status to return.
    pub status: FmuStatus,
    /// What went wrong (names the variable or argument), for the importer's logger.
    pub message: String,
}

impl FmuError {
    fn error(message: impl Into<String>) -> Self {
        Self { status: FmuStatus::Error, message: message.into() }
    }
}

/// Everything the FMU reports at a communication point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outputs {
    /// Measured surface speed, rad/s.
    pub surface_speed: f64,
    /// Surface angle, rad.
    pub surface_angle: f64,
    /// Measured string torque at the surface, N·m.
    pub string_torque: f64,
    /// Motor torque applied over the last step, N·m.
    pub motor_torque: f64,
    /// Weight on bit in force, N.
    pub wob: f64,
    /// Measured bit speed (None without a downhole sensor), rad/s.
    pub bit_speed_measured: Option<f64>,
    /// True rotary speed, rad/s.
    pub w_r: f64,
    /// True bit speed, rad/s.
    pub w_b: f64,
    /// True rotary angle, rad.
    pub phi_r: f64,
    /// True bit angle, rad.
    pub phi_b: f64,
    /// Largest true bit speed over the last step (its end value before the first step), rad/s.
    pub bit_speed_max: f64,
    /// Smallest true bit speed over the last step, rad/s.
    pub bit_speed_min: f64,
    /// Time the bit has been stuck since t = 0, s.
    pub bit_stuck_time: f64,
    /// Input work since t = 0, J.
    pub energy_input: f64,
    /// Rotary mode code (1, 0, -1).
    pub mode_r: i8,
    /// Bit mode code (1, 0, -1).
    pub mode_b: i8,
}

impl Outputs {
    /// The value of a Real output.
    pub fn real(&self, s: Signal) -> f64 {
        match s {
            Signal::SurfaceSpeed => self.surface_speed,
            Signal::SurfaceAngle => self.surface_angle,
            Signal::StringTorque => self.string_torque,
            Signal::MotorTorque => self.motor_torque,
            Signal::Wob => self.wob,
            Signal::BitSpeedMeasured => self.bit_speed_measured.unwrap_or(f64::NAN),
            Signal::WR => self.w_r,
            Signal::WB => self.w_b,
            Signal::PhiR => self.phi_r,
            Signal::PhiB => self.phi_b,
            Signal::BitSpeedMax => self.bit_speed_max,
            Signal::BitSpeedMin => self.bit_speed_min,
            Signal::BitStuckTime => self.bit_stuck_time,
            Signal::EnergyInput => self.energy_input,
            Signal::ModeR => self.mode_r as f64,
            Signal::ModeB => self.mode_b as f64,
        }
    }
}

/// What the FMU needs of the steppable simulation: its time, its outputs, and an
/// advance to a later time with a command held over the interval.
pub trait Stepper: Send {
    /// Current time, s.
    fn time(&self) -> f64;
    /// Outputs at the current time.
    fn outputs(&self) -> Outputs;
    /// Integrates to `t_end` (> time) with `cmd` held (zero-order hold), events inside
    /// located; a run that fails (diverges, chatters) is the error.
    fn advance_to(&mut self, t_end: f64, cmd: Command) -> Result<(), SimError>;
    /// The last time the stepper can reach, s.
    fn horizon(&self) -> f64;
}

/// Builds the stepper of a validated scenario; `horizon` is the last time the importer
/// will ask for (its stop time, or the scenario's duration), s.
pub type StepperFactory = fn(&ScenarioSpec, f64) -> Result<Box<dyn Stepper>, FmuError>;

/// Where the instance is in the FMI 2.0 co-simulation state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Instantiated,
    Initialization,
    StepMode,
    Terminated,
    /// A step failed (the run diverged or chattered): only reset and free are allowed.
    Failed,
}

impl Phase {
    fn name(self) -> &'static str {
        match self {
            Phase::Instantiated => "the instantiated state (before fmi2EnterInitializationMode)",
            Phase::Initialization => "initialisation mode",
            Phase::StepMode => "step mode",
            Phase::Terminated => "the terminated state",
            Phase::Failed => "the error state after a failed step (call fmi2Reset or fmi2FreeInstance)",
        }
    }
}

/// One FMU instance.
pub struct Instance {
    embedded: Embedded,
    source: ScenarioSource,
    /// The scenario with the embedded overrides (start values come from it).
    base: ScenarioSpec,
    vars: Vec<Variable>,
    /// Current value of every input and parameter (outputs: unused), by variable index.
    values: Vec<f64>,
    phase: Phase,
    stop_time: Option<f64>,
    factory: StepperFactory,
    stepper: Option<Box<dyn Stepper>>,
    /// True when a parameter changed since the stepper was built.
    dirty: bool,
    /// Sample time of the scenario (communication points within 1e-9 Ts of its grid snap to it).
    sample_time: f64,
}

impl Instance {
    /// Reads the embedded scenario from `resources` (a directory), checks `guid`
    /// against it, and builds the instance with the given stepper factory.
    pub fn from_resources(resources: &Path, guid: &str, factory: StepperFactory) -> Result<Self, FmuError> {
        let read = |name: &str| {
            let p = resources.join(name);
            std::fs::read_to_string(&p).map_err(|e| FmuError {
                status: FmuStatus::Fatal,
                message: format!("cannot read the FMU resource {}: {e}", p.display()),
            })
        };
        let embedded = Embedded::from_resources(read(SCENARIO_RESOURCE)?, &read(SETTINGS_RESOURCE)?)
            .map_err(|e| FmuError { status: FmuStatus::Fatal, message: e.to_string() })?;
        if embedded.guid() != guid {
            return Err(FmuError {
                status: FmuStatus::Fatal,
                message: format!(
                    "fmuGUID {guid} does not match the resources of this FMU ({}): the model description and \
                     resources/ come from different builds",
                    embedded.guid()
                ),
            });
        }
        Self::new(embedded, factory)
    }

    /// An instance of the embedded scenario.
    pub fn new(embedded: Embedded, factory: StepperFactory) -> Result<Self, FmuError> {
        let fatal = |e: crate::error::InputError| FmuError { status: FmuStatus::Fatal, message: e.to_string() };
        let source = embedded.source().map_err(fatal)?;
        let base = source.with_overrides(&embedded.overrides).map_err(fatal)?;
        let vars = variables(&base);
        let values = vars.iter().map(|v| v.start.unwrap_or(0.0)).collect();
        let sample_time = base.sim.sample_time;
        Ok(Self {
            embedded,
            source,
            base,
            vars,
            values,
            phase: Phase::Instantiated,
            stop_time: None,
            factory,
            stepper: None,
            dirty: true,
            sample_time,
        })
    }

    /// The variables (value-reference order).
    pub fn variables(&self) -> &[Variable] {
        &self.vars
    }

    fn var(&self, vr: u32, ty: VarType, call: &str) -> Result<usize, FmuError> {
        self.vars.iter().position(|v| v.vr == vr && v.ty == ty).ok_or_else(|| {
            let names: Vec<String> =
                self.vars.iter().filter(|v| v.ty == ty).map(|v| format!("{} = {}", v.vr, v.name)).collect();
            FmuError::error(format!(
                "{call}: valueReference {vr} is not a{} {ty:?} variable of this FMU; they are: {}",
                if ty == VarType::Integer { "n" } else { "" },
                names.join(", ")
            ))
        })
    }

    /// `fmi2SetupExperiment`: the start time must be 0 (the scenario's schedule uses
    /// absolute times); the stop time, when defined, bounds the steps.
    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Result<(), FmuError> {
        if self.phase != Phase::Instantiated {
            return Err(FmuError::error(format!("fmi2SetupExperiment: not allowed in {}", self.phase.name())));
        }
        if start != 0.0 {
            return Err(FmuError::error(format!(
                "fmi2SetupExperiment: startTime = {start}: the scenario starts at t = 0 (its operating schedule \
                 uses absolute times); use startTime = 0"
            )));
        }
        if let Some(s) = stop {
            if !(s.is_finite() && s > 0.0) {
                return Err(FmuError::error(format!("fmi2SetupExperiment: stopTime = {s}: must be finite and > 0")));
            }
        }
        self.stop_time = stop;
        Ok(())
    }

    /// `fmi2EnterInitializationMode`.
    pub fn enter_initialization(&mut self) -> Result<(), FmuError> {
        if self.phase != Phase::Instantiated {
            return Err(FmuError::error(format!("fmi2EnterInitializationMode: not allowed in {}", self.phase.name())));
        }
        self.phase = Phase::Initialization;
        Ok(())
    }

    /// `fmi2ExitInitializationMode`: validates the parameters as a whole (the scenario
    /// rules, with every parameter an override) and builds the simulation.
    pub fn exit_initialization(&mut self) -> Result<(), FmuError> {
        if self.phase != Phase::Initialization {
            return Err(FmuError::error(format!("fmi2ExitInitializationMode: not allowed in {}", self.phase.name())));
        }
        self.ensure_stepper()?;
        self.phase = Phase::StepMode;
        Ok(())
    }

    /// The scenario with the parameters applied (as `--set` overrides after the embedded
    /// ones, so they pass exactly the checks of the scenario file).
    pub fn spec(&self) -> Result<ScenarioSpec, FmuError> {
        let mut sets = self.embedded.overrides.clone();
        for (v, &x) in self.vars.iter().zip(&self.values) {
            if let VarKind::Param(p) = v.kind {
                if Some(x) != v.start {
                    sets.push(format!("{}={x:?}", p.key));
                }
            }
        }
        self.source.with_overrides(&sets).map_err(|e| {
            let var = e.key.clone().unwrap_or_default();
            FmuError::error(format!("parameter {var}: {}", e.message))
        })
    }

    fn ensure_stepper(&mut self) -> Result<(), FmuError> {
        if self.stepper.is_none() || self.dirty {
            let spec = self.spec()?;
            // The run spans the scenario's duration, or the importer's stop time when later
            // (the same duration as `stickslip run`, hence the same solver steps, whenever
            // the importer stops within it).
            let horizon = self.stop_time.unwrap_or(spec.sim.duration).max(spec.sim.duration);
            self.stepper = Some((self.factory)(&spec, horizon)?);
            self.dirty = false;
        }
        Ok(())
    }

    /// `fmi2SetReal` of one variable.
    pub fn set_real(&mut self, vr: u32, value: f64) -> Result<(), FmuError> {
        let i = self.var(vr, VarType::Real, "fmi2SetReal")?;
        let v = &self.vars[i];
        match v.kind {
            VarKind::Output(_) => return Err(FmuError::error(format!("fmi2SetReal: {} is an output", v.name))),
            VarKind::TorqueCommand | VarKind::WobCommand => {
                if !matches!(self.phase, Phase::Initialization | Phase::StepMode) {
                    return Err(FmuError::error(format!(
                        "fmi2SetReal: input {} set in {}; inputs can be set in initialisation mode and step mode \
                         (FMI 2.0: from fmi2EnterInitializationMode on; in FMPy pass inputs as input=, not start_values)",
                        v.name,
                        self.phase.name()
                    )));
                }
                if !value.is_finite() {
                    return Err(FmuError::error(format!("fmi2SetReal: input {} = {value}: must be finite", v.name)));
                }
            }
            VarKind::Param(p) => {
                if !matches!(self.phase, Phase::Instantiated | Phase::Initialization) {
                    return Err(FmuError::error(format!(
                        "fmi2SetReal: parameter {} is fixed (a start parameter): it can be set before \
                         fmi2ExitInitializationMode only, not in {}",
                        v.name,
                        self.phase.name()
                    )));
                }
                if !p.admits(value) {
                    return Err(FmuError::error(format!(
                        "fmi2SetReal: parameter {} = {value} is outside its range: must be {}",
                        v.name,
                        p.range_text()
                    )));
                }
                self.dirty |= self.values[i] != value;
            }
        }
        self.values[i] = value;
        Ok(())
    }

    fn outputs(&mut self, call: &str) -> Result<Outputs, FmuError> {
        match self.phase {
            Phase::Instantiated => {
                return Err(FmuError::error(format!("{call}: outputs are available from initialisation mode on")))
            }
            Phase::Failed => return Err(FmuError::error(format!("{call}: not allowed in {}", Phase::Failed.name()))),
            Phase::Initialization => self.ensure_stepper()?,
            Phase::StepMode | Phase::Terminated => {}
        }
        Ok(self.stepper.as_ref().map(|s| s.outputs()).unwrap_or_default())
    }

    /// `fmi2GetReal` of one variable.
    pub fn get_real(&mut self, vr: u32) -> Result<f64, FmuError> {
        let i = self.var(vr, VarType::Real, "fmi2GetReal")?;
        match self.vars[i].kind {
            VarKind::Output(s) => Ok(self.outputs("fmi2GetReal")?.real(s)),
            _ => Ok(self.values[i]),
        }
    }

    /// `fmi2GetInteger` of one variable.
    pub fn get_integer(&mut self, vr: u32) -> Result<i32, FmuError> {
        let i = self.var(vr, VarType::Integer, "fmi2GetInteger")?;
        match self.vars[i].kind {
            VarKind::Output(s) => Ok(self.outputs("fmi2GetInteger")?.real(s) as i32),
            _ => Ok(self.values[i] as i32),
        }
    }

    /// `fmi2SetInteger`: the FMU has no settable Integer variable.
    pub fn set_integer(&mut self, vr: u32) -> Result<(), FmuError> {
        let i = self.var(vr, VarType::Integer, "fmi2SetInteger")?;
        Err(FmuError::error(format!("fmi2SetInteger: {} is an output", self.vars[i].name)))
    }

    /// Current simulation time (0 before initialisation), s.
    pub fn time(&self) -> f64 {
        self.stepper.as_ref().map_or(0.0, |s| s.time())
    }

    /// `fmi2DoStep(t, h)`: the inputs held over [t, t + h], the plant integrated exactly
    /// to t + h. `t` must be the FMU's current time (no rollback). A target within
    /// 1e-9 sample times of the scenario's sample grid k·Ts lands on it exactly.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), FmuError> {
        if self.phase != Phase::StepMode {
            return Err(FmuError::error(format!(
                "fmi2DoStep: not allowed in {}; call fmi2ExitInitializationMode first",
                self.phase.name()
            )));
        }
        if !(h.is_finite() && h > 0.0) {
            return Err(FmuError::error(format!("fmi2DoStep: communicationStepSize = {h}: must be finite and > 0")));
        }
        let now = self.time();
        if !(t.is_finite() && (t - now).abs() <= 1e-9 * self.sample_time.max(now.abs() * 1e-3)) {
            return Err(FmuError::error(format!(
                "fmi2DoStep: currentCommunicationPoint = {t} but the FMU is at t = {now} (steps must follow each \
                 other; this FMU does not roll back)"
            )));
        }
        let mut target = now + h;
        let k = (target / self.sample_time).round();
        if (target - k * self.sample_time).abs() <= 1e-9 * self.sample_time {
            target = k * self.sample_time;
        }
        if let Some(stop) = self.stop_time {
            if target > stop * (1.0 + 1e-12) + 1e-9 * self.sample_time {
                return Err(FmuError::error(format!(
                    "fmi2DoStep: t + h = {target} is beyond the stopTime = {stop} given to fmi2SetupExperiment"
                )));
            }
        }
        let cmd = {
            let input = |k: VarKind| self.vars.iter().position(|v| v.kind == k).map(|i| self.values[i]);
            Command { u: input(VarKind::TorqueCommand).unwrap_or(0.0), wob: input(VarKind::WobCommand) }
        };
        let stepper = self.stepper.as_mut().ok_or_else(|| FmuError::error("fmi2DoStep: no simulation"))?;
        let horizon = stepper.horizon();
        if (target - horizon).abs() <= 1e-9 * self.sample_time {
            target = horizon;
        }
        if target > horizon {
            return Err(FmuError::error(format!(
                "fmi2DoStep: t + h = {target} is beyond the end of the run, t = {horizon} (the stopTime given to \
                 fmi2SetupExperiment, else the scenario's sim.duration)"
            )));
        }
        stepper.advance_to(target, cmd).map_err(|e| {
            self.phase = Phase::Failed;
            FmuError::error(format!("fmi2DoStep from t = {now} to {target}: the run failed: {e}"))
        })
    }

    /// `fmi2Terminate`.
    pub fn terminate(&mut self) -> Result<(), FmuError> {
        if !matches!(self.phase, Phase::StepMode | Phase::Initialization) {
            return Err(FmuError::error(format!("fmi2Terminate: not allowed in {}", self.phase.name())));
        }
        self.phase = Phase::Terminated;
        Ok(())
    }

    /// `fmi2Reset`: back to the instantiated state with the start values.
    pub fn reset(&mut self) {
        self.values = self.vars.iter().map(|v| v.start.unwrap_or(0.0)).collect();
        self.phase = Phase::Instantiated;
        self.stepper = None;
        self.dirty = true;
        self.stop_time = None;
    }

    /// The scenario the instance was built from (embedded overrides applied).
    pub fn scenario(&self) -> &ScenarioSpec {
        &self.base
    }

    /// True for a variable that is an input or parameter (has a start value).
    pub fn is_settable(&self, vr: u32) -> bool {
        self.vars.iter().any(|v| v.vr == vr && v.causality != Causality::Output)
    }
}

/// The directory of an `fmuResourceLocation` URI: `file:///path`, `file:/path` or
/// `file://localhost/path`, percent-decoded. None for anything else.
pub fn resource_dir(uri: &str) -> Option<PathBuf> {
    let rest = uri.strip_prefix("file:")?;
    let path = match rest.strip_prefix("//") {
        Some(r) if r.starts_with('/') => r,
        Some(r) => r.strip_prefix("localhost")?,
        None => rest,
    };
    let b = path.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = (b[i] == b'%').then(|| b.get(i + 1..i + 3)).flatten();
        match hex.and_then(|h| u8::from_str_radix(std::str::from_utf8(h).ok()?, 16).ok()) {
            Some(v) => {
                out.push(v);
                i += 3;
            }
            None => {
                out.push(b[i]);
                i += 1;
            }
        }
    }
    Some(PathBuf::from(String::from_utf8(out).ok()?))
}

#[cfg(test)]
mod tests {
    use super::resource_dir;

    #[test]
    fn resource_uris() {
        for (uri, path) in [
            ("file:///tmp/x/resources", "/tmp/x/resources"),
            ("file:/tmp/x/resources/", "/tmp/x/resources/"),
            ("file://localhost/tmp/a%20b/resources", "/tmp/a b/resources"),
            ("file:///tmp/100%25", "/tmp/100%"),
            ("file:///tmp/50%", "/tmp/50%"),
        ] {
            assert_eq!(resource_dir(uri).unwrap().to_str().unwrap(), path, "{uri}");
        }
        assert!(resource_dir("http://x/y").is_none());
        assert!(resource_dir("file://otherhost/y").is_none());
    }
}
