//! The serde schema of the tables whose shape differs from the typed spec (the top
//! level, `[sim]`, `[plant]`, `[friction.*]`, `[initial]`), and their conversion into
//! [`ScenarioSpec`]. Tables with the typed spec's shape are deserialised directly into
//! the types of [`super::types`].

use serde::de::DeserializeOwned;
use serde::Deserialize;

use super::de::names_of;
use super::types::{DriveSpec, NominalSpec, OperationSpec, SimSpec, StringTable, WellTable};
use super::ScenarioSpec;
use crate::control::ControllerSpec;
use crate::error::{InputError, InputErrorKind};
use crate::plant::friction::DEFAULT_D_V;
use crate::plant::{BitFriction, Friction, PlantParams, SlipLaw, TorqueLimits, WobHoist};
use crate::sim::sensors::SensorConfig;

/// A scenario file (the keys, defaults and rules are documented on [`ScenarioSpec`]).
/// Required tables are `Option` here so that a missing one is reported with its keys
/// ([`required`]).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ScenarioFile {
    name: String,
    #[serde(default)]
    description: String,
    sim: Option<SimSpec>,
    plant: Option<PlantFile>,
    string: Option<StringTable>,
    well: Option<WellTable>,
    friction: Option<FrictionFile>,
    operation: Option<OperationSpec>,
    #[serde(default)]
    sensors: SensorConfig,
    #[serde(default)]
    actuators: ActuatorsFile,
    controller: Option<ControllerSpec>,
    #[serde(default)]
    initial: InitialFile,
    #[serde(default)]
    nominal: NominalSpec,
    drive: Option<DriveSpec>,
}

/// `plant.model`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum PlantModel {
    /// The paper's 2-DOF model (4) (default).
    #[default]
    TwoInertia,
    /// The n-element string of `[string]`.
    String,
}

/// `[plant]`: the model, inertias, couplings, motor constant and top-drive rating.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct PlantFile {
    #[serde(default)]
    model: PlantModel,
    J_r: f64,
    J_b: f64,
    /// Required with two-inertia, not allowed with string (follows from `[string]`).
    k: Option<f64>,
    /// As `k`.
    c: Option<f64>,
    c_r: f64,
    c_b: f64,
    /// Default 1.
    k_m: Option<f64>,
    /// Default none (-inf).
    u_min: Option<f64>,
    /// Default none (+inf).
    u_max: Option<f64>,
    /// Default none (+inf).
    du_max: Option<f64>,
}

/// `law` of a friction table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum LawName {
    /// Coulomb (5).
    Coulomb,
    /// Quotient (8), needs gamma.
    Quotient,
    /// Exponential (9), needs gamma.
    Exponential,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FrictionFile {
    rotary: Option<RotaryFile>,
    bit: Option<BitFile>,
}

/// `[friction.rotary]`: torques, N·m.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct RotaryFile {
    law: Option<LawName>,
    T_s: f64,
    T_c: f64,
    /// Only (and required) with quotient / exponential.
    gamma: Option<f64>,
    /// Default [`DEFAULT_D_V`].
    D_v: Option<f64>,
}

/// `[friction.bit]`: coefficients; the torques follow from the WOB.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct BitFile {
    law: Option<LawName>,
    mu_s: f64,
    mu_c: f64,
    R_b: f64,
    gamma: Option<f64>,
    D_v: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ActuatorsFile {
    /// Default none.
    wob: Option<WobHoist>,
}

/// `[initial]`: each default 0.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct InitialFile {
    phi_r: f64,
    w_r: f64,
    phi_b: f64,
    w_b: f64,
}

/// A required table: missing, the error lists its keys.
fn required<T: DeserializeOwned>(v: Option<T>, key: &str) -> Result<T, InputError> {
    v.ok_or_else(|| {
        let keys = names_of::<T>().join(", ");
        InputError::rule(key, InputErrorKind::MissingKey, format!("missing required table; keys: {keys}"))
    })
}

fn slip_law(law: Option<LawName>, gamma: Option<f64>, table: &str) -> Result<SlipLaw, InputError> {
    use InputErrorKind::{BadValue, MissingKey};
    let fail = |key: &str, kind, msg: String| Err(InputError::rule(format!("{table}.{key}"), kind, msg));
    match (law, gamma) {
        (None, _) => {
            fail("law", MissingKey, format!("missing required key; one of: {}", names_of::<LawName>().join(", ")))
        }
        (Some(LawName::Coulomb), None) => Ok(SlipLaw::Coulomb),
        (Some(LawName::Coulomb), Some(_)) => fail(
            "gamma",
            BadValue,
            "only allowed with law = \"quotient\" or \"exponential\" (remove it for coulomb)".into(),
        ),
        (Some(_), None) => {
            fail("gamma", MissingKey, "missing required key: this law needs the decay rate gamma, s/rad (> 0)".into())
        }
        (Some(LawName::Quotient), Some(gamma)) => Ok(SlipLaw::Quotient { gamma }),
        (Some(LawName::Exponential), Some(gamma)) => Ok(SlipLaw::Exponential { gamma }),
    }
}

impl ScenarioFile {
    /// The typed spec (structure and cross-key shape rules; value ranges are left to
    /// [`ScenarioSpec::validate`]). Error keys are dotted from the root; file empty.
    pub(super) fn into_spec(self, file: &str) -> Result<ScenarioSpec, InputError> {
        use InputErrorKind::{BadValue, MissingKey};
        let mut sim = required(self.sim, "sim")?;
        if sim.window.0.is_nan() {
            sim.window = (0.0, sim.duration);
        }
        let p = required(self.plant, "plant")?;
        let string = match (p.model, self.string) {
            (PlantModel::TwoInertia, Some(_)) => {
                let msg = "only allowed with plant.model = \"string\" (the default model is \"two-inertia\")";
                return Err(InputError::rule("string", BadValue, msg));
            }
            (PlantModel::String, None) => {
                let keys = names_of::<StringTable>().join(", ");
                let msg = format!("missing required table: plant.model = \"string\" needs [string] with {keys}");
                return Err(InputError::rule("string", MissingKey, msg));
            }
            (_, string) => string,
        };
        if let (None, Some(_)) = (&string, &self.well) {
            let msg = "only allowed with plant.model = \"string\" ([well] is the path of the n-element string)";
            return Err(InputError::rule("well", BadValue, msg));
        }
        let (k, c) = match (&string, p.k, p.c) {
            (None, Some(k), Some(c)) => (k, c),
            (None, None, _) => {
                return Err(InputError::rule(
                    "plant.k",
                    MissingKey,
                    "missing required key: string stiffness, N·m/rad (> 0)",
                ))
            }
            (None, _, None) => {
                return Err(InputError::rule(
                    "plant.c",
                    MissingKey,
                    "missing required key: string damping, N·m·s/rad (>= 0)",
                ))
            }
            (Some(_), None, None) => (f64::NAN, 0.0),
            (Some(_), k, _) => {
                let msg = "not allowed with plant.model = \"string\": k and c follow from [string] \
                           (k = G·J_p/L, damping from string.damping)";
                return Err(InputError::rule(if k.is_some() { "plant.k" } else { "plant.c" }, BadValue, msg));
            }
        };
        let no = TorqueLimits::default();
        let fr = required(self.friction, "friction")?;
        let rt = required(fr.rotary, "friction.rotary")?;
        let rotary = slip_law(rt.law, rt.gamma, "friction.rotary")?;
        let bt = required(fr.bit, "friction.bit")?;
        let bit = slip_law(bt.law, bt.gamma, "friction.bit")?;
        let operation = required(self.operation, "operation")?;
        let controller = self.controller.ok_or_else(|| {
            let kinds = ControllerSpec::KINDS.join(", ");
            InputError::rule(
                "controller",
                MissingKey,
                format!("missing required table: the default controller, `kind` = one of {kinds}"),
            )
        })?;
        let i = self.initial;
        let ends = PlantParams { j_r: p.J_r, j_b: p.J_b, k, c, c_r: p.c_r, c_b: p.c_b, k_m: p.k_m.unwrap_or(1.0) };
        let string = match string {
            Some(t) => Some(t.into_params(self.well, &ends)?),
            None => None,
        };
        // On the string, k is the whole pipe's static stiffness G·J_p/L (sections in series).
        let k = string.as_ref().map_or(k, |s| s.stiffness());
        Ok(ScenarioSpec {
            name: self.name,
            description: self.description,
            file: file.to_string(),
            sim,
            plant: PlantParams { j_r: p.J_r, j_b: p.J_b, k, c, c_r: p.c_r, c_b: p.c_b, k_m: p.k_m.unwrap_or(1.0) },
            actuator: TorqueLimits {
                u_min: p.u_min.unwrap_or(no.u_min),
                u_max: p.u_max.unwrap_or(no.u_max),
                du_max: p.du_max.unwrap_or(no.du_max),
            },
            rotary: Friction { t_s: rt.T_s, t_c: rt.T_c, law: rotary, d_v: rt.D_v.unwrap_or(DEFAULT_D_V) },
            bit: BitFriction {
                mu_s: bt.mu_s,
                mu_c: bt.mu_c,
                r_b: bt.R_b,
                law: bit,
                d_v: bt.D_v.unwrap_or(DEFAULT_D_V),
            },
            operation,
            sensors: self.sensors,
            wob_actuator: self.actuators.wob,
            controller,
            initial: [i.phi_r, i.w_r, i.phi_b, i.w_b],
            nominal: self.nominal,
            string,
            drive: self.drive,
        })
    }
}
