//! The plant as an FMI 2.0 co-simulation FMU: the variables (a contract, like the
//! `run --json` keys), `modelDescription.xml`, the packaging into a `.fmu` zip, and the
//! FMU's runtime ([`Instance`]: the FMI state machine over the steppable simulation).
//! The C ABI itself (`fmi2Instantiate`, `fmi2DoStep`, ...) is the thin `stickslip-fmu`
//! cdylib crate (`fmu/`), which calls [`Instance`]; everything testable lives here.
//!
//! # Why FMI 2.0
//! FMI 2.0 co-simulation is the version every importer reads: Simulink (FMU Import
//! block), OpenModelica (OMSimulator), Dymola, FMPy, Amesim, SimulationX. FMI 3.0
//! import is not yet in every tool users have; nothing here needs 3.0 (no clocks, no
//! arrays, no event mode in CS).
//!
//! # Contents of the FMU
//! ```text
//! modelDescription.xml
//! binaries/linux64/<modelIdentifier>.so     the stickslip-fmu cdylib
//! resources/scenario.toml                   the scenario file, verbatim
//! resources/stickslip-fmu.toml              the --set overrides and the source file name
//! ```
//! One FMU is one well: the scenario (plant, friction, sensors, actuator limits,
//! operating schedule; the controller is excluded) is read from `resources/` at
//! instantiation, and the `--set` overrides given to `stickslip fmu` are re-applied,
//! so the FMU simulates exactly what `stickslip run SCENARIO --set ...` simulates.
//!
//! # Time and the zero-order hold
//! `fmi2DoStep(t, h)` holds the inputs set before the call constant over [t, t + h]
//! (zero-order hold over the communication step: `canInterpolateInputs = false`) and
//! integrates the plant exactly to t + h, with every stick/slip event inside the step
//! located. Outputs at t + h are what a controller sampling there would see. The
//! communication step is the importer's choice (`canHandleVariableCommunicationStepSize`);
//! the scenario's `sim.sample_time` is only the default experiment step size.

pub mod model;
pub mod runtime;
pub mod stepper;
pub mod zip;

pub use model::{model_description, model_identifier, variables, Causality, Param, Signal, VarKind, VarType, Variable};
pub use runtime::{resource_dir, FmuError, FmuStatus, Instance, Outputs, Stepper};

use crate::error::InputError;
use crate::input::ScenarioSource;

/// Name of the embedded scenario in `resources/`.
pub const SCENARIO_RESOURCE: &str = "scenario.toml";
/// Name of the embedded FMU settings (overrides, source name) in `resources/`.
pub const SETTINGS_RESOURCE: &str = "stickslip-fmu.toml";

/// What the FMU embeds: the scenario text, its original file name (for messages) and
/// the `--set` overrides.
#[derive(Debug, Clone, PartialEq)]
pub struct Embedded {
    /// The scenario file's text, verbatim.
    pub scenario_text: String,
    /// The path the scenario was read from (named in error messages).
    pub scenario_file: String,
    /// `--set KEY=VALUE` overrides, applied in order.
    pub overrides: Vec<String>,
}

impl Embedded {
    /// The `resources/stickslip-fmu.toml` text.
    pub fn settings_toml(&self) -> String {
        let q = |s: &str| toml::Value::String(s.to_string()).to_string();
        let sets: Vec<String> = self.overrides.iter().map(|s| q(s)).collect();
        format!(
            "# Written by `stickslip fmu`: the scenario file the FMU was built from and the\n\
             # --set overrides re-applied to resources/scenario.toml at instantiation.\n\
             scenario_file = {}\noverrides = [{}]\n",
            q(&self.scenario_file),
            sets.join(", ")
        )
    }

    /// Reads the settings text back (with the scenario text), checking its keys.
    pub fn from_resources(scenario_text: String, settings: &str) -> Result<Self, InputError> {
        let file = SETTINGS_RESOURCE;
        let t: toml::Table = settings.parse().map_err(|e: toml::de::Error| InputError::file(file, e.to_string()))?;
        let scenario_file = match t.get("scenario_file") {
            Some(toml::Value::String(s)) => s.clone(),
            _ => return Err(InputError::key(file, "scenario_file", "must be a string")),
        };
        let overrides = match t.get("overrides") {
            Some(toml::Value::Array(a)) => a
                .iter()
                .map(|v| v.as_str().map(str::to_string))
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| InputError::key(file, "overrides", "must be an array of strings"))?,
            _ => return Err(InputError::key(file, "overrides", "must be an array of strings")),
        };
        if let Some(k) = t.keys().find(|k| !["scenario_file", "overrides"].contains(&k.as_str())) {
            return Err(InputError::key(file, k.clone(), "unknown key; allowed keys: scenario_file, overrides"));
        }
        Ok(Self { scenario_text, scenario_file, overrides })
    }

    /// The parsed scenario source.
    pub fn source(&self) -> Result<ScenarioSource, InputError> {
        ScenarioSource::parse(&self.scenario_text, &self.scenario_file)
    }

    /// The FMU's GUID: a hash of what determines the model (the crate version, the
    /// scenario text, the overrides), written as a UUID. The FMU recomputes it from its
    /// resources at `fmi2Instantiate` and refuses a model description that does not match.
    pub fn guid(&self) -> String {
        // FNV-1a, 64 bit, twice with different offsets: 128 bits.
        let fnv = |basis: u64| {
            let mut h = basis;
            let mut eat = |bytes: &[u8]| {
                for &b in bytes.iter().chain([0xFFu8].iter()) {
                    h ^= b as u64;
                    h = h.wrapping_mul(0x0000_0100_0000_01B3);
                }
            };
            eat(env!("CARGO_PKG_VERSION").as_bytes());
            eat(self.scenario_text.as_bytes());
            for s in &self.overrides {
                eat(s.as_bytes());
            }
            h
        };
        let (a, b) = (fnv(0xcbf2_9ce4_8422_2325), fnv(0x6c62_272e_07bb_0142));
        format!(
            "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
            a >> 32,
            (a >> 16) & 0xFFFF,
            a & 0xFFFF,
            b >> 48,
            b & 0xFFFF_FFFF_FFFF
        )
    }
}

/// Builds the `.fmu` archive (a stored zip) of the scenario in `embedded`, with the
/// shared library `library` (the `stickslip-fmu` cdylib for linux64). Validates the
/// scenario (with its overrides) first: a bad scenario is an input error, no archive.
pub fn package(embedded: &Embedded, library: &[u8]) -> Result<Vec<u8>, crate::error::Error> {
    let spec = embedded.source()?.with_overrides(&embedded.overrides)?;
    let id = model_identifier(&spec.name);
    let xml = model_description(&spec, &embedded.guid(), &id);
    let so = format!("binaries/linux64/{id}.so");
    let scenario = format!("resources/{SCENARIO_RESOURCE}");
    let settings = format!("resources/{SETTINGS_RESOURCE}");
    let settings_text = embedded.settings_toml();
    let entries: [(&str, &[u8]); 4] = [
        ("modelDescription.xml", xml.as_bytes()),
        (&so, library),
        (&scenario, embedded.scenario_text.as_bytes()),
        (&settings, settings_text.as_bytes()),
    ];
    zip::write_stored(&entries).map_err(|e| InputError::file("--out", e.to_string()).into())
}
