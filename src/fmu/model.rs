//! The FMU's variables and its `modelDescription.xml` (FMI 2.0, co-simulation).
//!
//! Names are a contract (like the `run --json` keys). Value references are fixed per
//! name: inputs 0-1, Real outputs 10-23, Integer outputs 30-31, parameters 100 on.
//! Parameters are named by their scenario keys (the `--set` keys: `plant.J_r`,
//! `friction.bit.mu_s`, ...), so `variableNamingConvention = "structured"`.

use crate::input::ScenarioSpec;

/// FMI 2.0 causality of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// Set by the importer before each `fmi2DoStep`, held over the step.
    Input,
    /// Computed by the FMU.
    Output,
    /// A start parameter (variability `fixed`: set before initialisation only).
    Parameter,
}

/// FMI 2.0 base type of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    /// `fmi2Real`.
    Real,
    /// `fmi2Integer`.
    Integer,
}

/// The outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// Measured surface speed (noise and bias where installed), rad/s.
    SurfaceSpeed,
    /// Surface angle phi_r, rad.
    SurfaceAngle,
    /// Measured torque in the top of the string, N·m.
    StringTorque,
    /// Motor torque applied over the last communication step (after the actuator limits), N·m.
    MotorTorque,
    /// Weight on bit in force, N.
    Wob,
    /// Downhole bit speed with its delay and noise (only where the scenario installs the sensor), rad/s.
    BitSpeedMeasured,
    /// True rotary speed, rad/s.
    WR,
    /// True bit speed, rad/s.
    WB,
    /// True rotary angle, rad.
    PhiR,
    /// True bit angle, rad.
    PhiB,
    /// Largest true bit speed over the last communication step (events and extrema inside it), rad/s.
    BitSpeedMax,
    /// Smallest true bit speed over the last communication step, rad/s.
    BitSpeedMin,
    /// Time the bit has been stuck since t = 0, s.
    BitStuckTime,
    /// Input work ∫ T_m w_r dt since t = 0, J.
    EnergyInput,
    /// Rotary mode: 1 slip forward, 0 stuck, -1 slip backward.
    ModeR,
    /// Bit mode: 1 slip forward, 0 stuck, -1 slip backward.
    ModeB,
}

/// A start parameter: a scenario key, its unit and its validated range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Param {
    /// The scenario key (also the variable name).
    pub key: &'static str,
    /// Lower bound.
    pub min: f64,
    /// True when the lower bound itself is excluded (e.g. inertias > 0).
    pub min_open: bool,
    /// Upper bound (infinite: none).
    pub max: f64,
    /// True when the upper bound itself is excluded (friction coefficients < 1).
    pub max_open: bool,
}

impl Param {
    /// The range in words, e.g. "> 0" or "in (0, 1)".
    pub fn range_text(&self) -> String {
        match (self.max.is_finite(), self.min_open) {
            (false, true) => format!("> {}", self.min),
            (false, false) => format!(">= {}", self.min),
            (true, _) => format!(
                "in {}{}, {}{}",
                if self.min_open { "(" } else { "[" },
                self.min,
                self.max,
                if self.max_open { ")" } else { "]" }
            ),
        }
    }

    /// True when `v` is finite and inside the range.
    pub fn admits(&self, v: f64) -> bool {
        v.is_finite()
            && (if self.min_open { v > self.min } else { v >= self.min })
            && (if self.max_open { v < self.max } else { v <= self.max })
    }
}

/// What a variable is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VarKind {
    /// Input 0: the motor torque command u.
    TorqueCommand,
    /// Input 1: the WOB set-point (only with a WOB actuator).
    WobCommand,
    /// An output.
    Output(Signal),
    /// A start parameter.
    Param(Param),
}

/// One scalar variable of the model description.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// Name (a contract).
    pub name: &'static str,
    /// Value reference.
    pub vr: u32,
    /// Base type.
    pub ty: VarType,
    /// Causality.
    pub causality: Causality,
    /// What it is.
    pub kind: VarKind,
    /// Unit (a name of the model description's unit definitions), if dimensional.
    pub unit: Option<&'static str>,
    /// Description.
    pub description: String,
    /// Start value (inputs and parameters).
    pub start: Option<f64>,
}

/// The unit definitions: name and SI base-unit exponents (kg, m, s, rad).
const UNITS: [(&str, [i32; 4]); 9] = [
    ("rad/s", [0, 0, -1, 1]),
    ("rad", [0, 0, 0, 1]),
    ("N.m", [1, 2, -2, 0]),
    ("N", [1, 1, -2, 0]),
    ("J", [1, 2, -2, 0]),
    ("s", [0, 0, 1, 0]),
    ("kg.m2", [1, 2, 0, 0]),
    ("N.m/rad", [1, 2, -2, -1]),
    ("N.m.s/rad", [1, 2, -1, -1]),
];

/// The start parameters of a scenario: inertias, string stiffness and damping
/// (two-inertia model only: on the string they follow from `[string]`), end dampings,
/// friction levels, WOB. Ranges are those `ScenarioSpec::validate` enforces per key;
/// cross-key rules (T_c <= T_s, mu_c <= mu_s, the WOB within the actuator band) are
/// checked when the FMU leaves initialisation.
pub fn params(spec: &ScenarioSpec) -> Vec<(Param, f64, &'static str, &'static str)> {
    let p = |key, min, min_open, max, max_open| Param { key, min, min_open, max, max_open };
    let inf = f64::INFINITY;
    let mut v = vec![
        (p("plant.J_r", 0.0, true, inf, false), spec.plant.j_r, "kg.m2", "Rotary-table (top-drive) inertia J_r"),
        (p("plant.J_b", 0.0, true, inf, false), spec.plant.j_b, "kg.m2", "Bit (+ BHA) inertia J_b"),
    ];
    if spec.string.is_none() {
        v.push((p("plant.k", 0.0, true, inf, false), spec.plant.k, "N.m/rad", "Torsional stiffness of the string k"));
        v.push((p("plant.c", 0.0, false, inf, false), spec.plant.c, "N.m.s/rad", "Torsional damping of the string c"));
    }
    v.extend([
        (
            p("plant.c_r", 0.0, false, inf, false),
            spec.plant.c_r,
            "N.m.s/rad",
            "Viscous damping at the rotary table c_r",
        ),
        (p("plant.c_b", 0.0, false, inf, false), spec.plant.c_b, "N.m.s/rad", "Viscous damping at the bit c_b"),
        (
            p("friction.rotary.T_s", 0.0, false, inf, false),
            spec.rotary.t_s,
            "N.m",
            "Static rotary friction T_s,r (>= T_c,r)",
        ),
        (p("friction.rotary.T_c", 0.0, false, inf, false), spec.rotary.t_c, "N.m", "Coulomb rotary friction T_c,r"),
        (
            p("friction.bit.mu_s", 0.0, true, 1.0, true),
            spec.bit.mu_s,
            "",
            "Static bit friction coefficient mu_s,b (>= mu_c,b)",
        ),
        (p("friction.bit.mu_c", 0.0, true, 1.0, true), spec.bit.mu_c, "", "Coulomb bit friction coefficient mu_c,b"),
        (
            p("operation.wob", 0.0, false, inf, false),
            spec.operation.wob,
            "N",
            "Weight on bit at t = 0 (the set-point with a WOB actuator)",
        ),
    ]);
    v
}

/// The variables of a scenario's FMU, in value-reference order.
pub fn variables(spec: &ScenarioSpec) -> Vec<Variable> {
    let open_loop_u = match &spec.controller {
        crate::control::ControllerSpec::OpenLoop(o) => o.u,
        #[allow(unreachable_patterns)]
        _ => 0.0,
    };
    let mut v = vec![Variable {
        name: "u",
        vr: 0,
        ty: VarType::Real,
        causality: Causality::Input,
        kind: VarKind::TorqueCommand,
        unit: Some("N.m"),
        description: "Motor torque command (T_m = k_m u), held over each communication step; the actuator limits \
                      of the scenario apply. Start: the scenario's open-loop u, else 0"
            .into(),
        start: Some(open_loop_u),
    }];
    if spec.wob_actuator.is_some() {
        v.push(Variable {
            name: "wob_command",
            vr: 1,
            ty: VarType::Real,
            causality: Causality::Input,
            kind: VarKind::WobCommand,
            unit: Some("N"),
            description: "Weight-on-bit set-point of the WOB actuator (its time constant, rate limit and band apply)"
                .into(),
            start: Some(spec.operation.wob),
        });
    }
    let outputs: [(&str, Signal, VarType, Option<&str>, &str); 16] = [
        ("surface_speed", Signal::SurfaceSpeed, VarType::Real, Some("rad/s"), "Measured surface (rotary) speed"),
        ("surface_angle", Signal::SurfaceAngle, VarType::Real, Some("rad"), "Surface angle phi_r"),
        ("string_torque", Signal::StringTorque, VarType::Real, Some("N.m"), "Measured torque in the top of the string"),
        ("motor_torque", Signal::MotorTorque, VarType::Real, Some("N.m"), "Motor torque applied over the last step"),
        ("wob", Signal::Wob, VarType::Real, Some("N"), "Weight on bit in force"),
        (
            "bit_speed_measured",
            Signal::BitSpeedMeasured,
            VarType::Real,
            Some("rad/s"),
            "Downhole bit speed with the sensor's delay and noise",
        ),
        ("w_r", Signal::WR, VarType::Real, Some("rad/s"), "True rotary speed"),
        ("w_b", Signal::WB, VarType::Real, Some("rad/s"), "True bit speed"),
        ("phi_r", Signal::PhiR, VarType::Real, Some("rad"), "True rotary angle"),
        ("phi_b", Signal::PhiB, VarType::Real, Some("rad"), "True bit angle"),
        (
            "bit_speed_max",
            Signal::BitSpeedMax,
            VarType::Real,
            Some("rad/s"),
            "Largest true bit speed over the last communication step (exact: extrema inside the step are located)",
        ),
        (
            "bit_speed_min",
            Signal::BitSpeedMin,
            VarType::Real,
            Some("rad/s"),
            "Smallest true bit speed over the last communication step",
        ),
        (
            "bit_stuck_time",
            Signal::BitStuckTime,
            VarType::Real,
            Some("s"),
            "Time the bit has been stuck since the start",
        ),
        (
            "energy_input",
            Signal::EnergyInput,
            VarType::Real,
            Some("J"),
            "Input work, the integral of T_m w_r dt since the start",
        ),
        (
            "mode_r",
            Signal::ModeR,
            VarType::Integer,
            None,
            "Rotary-table mode: 1 slip forward, 0 stuck, -1 slip backward",
        ),
        ("mode_b", Signal::ModeB, VarType::Integer, None, "Bit mode: 1 slip forward, 0 stuck, -1 slip backward"),
    ];
    for (i, (name, sig, ty, unit, desc)) in outputs.into_iter().enumerate() {
        if sig == Signal::BitSpeedMeasured && spec.sensors.bit_speed.is_none() {
            continue; // no downhole sensor in this scenario: no such signal
        }
        let vr = if ty == VarType::Integer { 30 + (i as u32 - 14) } else { 10 + i as u32 };
        v.push(Variable {
            name,
            vr,
            ty,
            causality: Causality::Output,
            kind: VarKind::Output(sig),
            unit,
            description: desc.into(),
            start: None,
        });
    }
    for (i, (p, start, unit, desc)) in params(spec).into_iter().enumerate() {
        v.push(Variable {
            name: p.key,
            vr: 100 + i as u32,
            ty: VarType::Real,
            causality: Causality::Parameter,
            kind: VarKind::Param(p),
            unit: (!unit.is_empty()).then_some(unit),
            description: format!("{desc}; {}", p.range_text()),
            start: Some(start),
        });
    }
    v
}

/// The FMI model identifier (the shared library's name): `stickslip_` plus the scenario
/// name with every character outside [A-Za-z0-9_] replaced by `_` (a C identifier).
pub fn model_identifier(name: &str) -> String {
    let s: String = name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' }).collect();
    format!("stickslip_{s}")
}

fn xml_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\n' | '\r' | '\t' => o.push(' '),
            c => o.push(c),
        }
    }
    o
}

/// A real in the model description: shortest round-trip form (`{:?}` of f64).
fn real(v: f64) -> String {
    format!("{v:?}")
}

/// `modelDescription.xml` of a scenario's FMU (FMI 2.0 co-simulation).
pub fn model_description(spec: &ScenarioSpec, guid: &str, model_identifier: &str) -> String {
    use std::fmt::Write;
    let vars = variables(spec);
    let mut x = String::new();
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="{}" guid="{}" description="{}" generationTool="stickslip {}" variableNamingConvention="structured" numberOfEventIndicators="0">"#,
        xml_escape(&spec.name),
        guid,
        xml_escape(&format!(
            "{} plant of scenario {} ({}), controller excluded. {}",
            if spec.string.is_some() { "n-element string" } else { "Two-inertia drillstring" },
            spec.name,
            spec.file,
            spec.description
        )),
        env!("CARGO_PKG_VERSION"),
    );
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{model_identifier}" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>"#
    );
    x.push_str("  <UnitDefinitions>\n");
    for (name, [kg, m, s, rad]) in UNITS {
        let mut b = String::new();
        for (k, e) in [("kg", kg), ("m", m), ("s", s), ("rad", rad)] {
            if e != 0 {
                let _ = write!(b, r#" {k}="{e}""#);
            }
        }
        let _ = writeln!(x, r#"    <Unit name="{name}"><BaseUnit{b}/></Unit>"#);
    }
    x.push_str("  </UnitDefinitions>\n");
    // The categories the FMU logs under (every error is logged; logAll only with debug logging on).
    x.push_str(
        "  <LogCategories>\n    <Category name=\"logStatusError\" description=\"fmi2Error and fmi2Fatal: what went \
         wrong, naming the variable or argument\"/>\n    <Category name=\"logAll\" description=\"Everything else \
         (debug logging)\"/>\n  </LogCategories>\n",
    );
    let _ = writeln!(
        x,
        r#"  <DefaultExperiment startTime="0.0" stopTime="{}" stepSize="{}"/>"#,
        real(spec.sim.duration),
        real(spec.sim.sample_time)
    );
    x.push_str("  <ModelVariables>\n");
    let mut output_index = Vec::new();
    for (i, v) in vars.iter().enumerate() {
        let (causality, variability, initial) = match (v.causality, v.ty) {
            (Causality::Input, _) => ("input", "continuous", ""),
            (Causality::Output, VarType::Real) => ("output", "continuous", ""),
            (Causality::Output, VarType::Integer) => ("output", "discrete", ""),
            (Causality::Parameter, _) => ("parameter", "fixed", r#" initial="exact""#),
        };
        if v.causality == Causality::Output {
            output_index.push(i + 1);
        }
        let _ = writeln!(
            x,
            r#"    <!-- index {} -->
    <ScalarVariable name="{}" valueReference="{}" description="{}" causality="{causality}" variability="{variability}"{initial}>"#,
            i + 1,
            v.name,
            v.vr,
            xml_escape(&v.description)
        );
        let mut attrs = String::new();
        if let Some(u) = v.unit {
            let _ = write!(attrs, r#" unit="{u}""#);
        }
        if let VarKind::Param(p) = v.kind {
            let _ = write!(attrs, r#" min="{}""#, real(p.min));
            if p.max.is_finite() {
                let _ = write!(attrs, r#" max="{}""#, real(p.max));
            }
        }
        if let Some(s) = v.start {
            let _ = write!(attrs, r#" start="{}""#, real(s));
        }
        let tag = if v.ty == VarType::Real { "Real" } else { "Integer" };
        let _ = writeln!(x, "      <{tag}{attrs}/>\n    </ScalarVariable>");
    }
    x.push_str("  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n");
    // No direct feedthrough: every output at t + h depends on the inputs held over the
    // step just ended, not on the inputs set at t + h.
    for i in &output_index {
        let _ = writeln!(x, r#"      <Unknown index="{i}" dependencies=""/>"#);
    }
    x.push_str("    </Outputs>\n    <InitialUnknowns>\n");
    for i in &output_index {
        let _ = writeln!(x, r#"      <Unknown index="{i}"/>"#);
    }
    x.push_str("    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n");
    x
}
