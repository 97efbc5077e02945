//! The typed parts of a [`ScenarioSpec`](super::ScenarioSpec). Where a part has the
//! shape of its table it is also the serde schema of that table (`deny_unknown_fields`,
//! the documented defaults as serde defaults); each has a `validate()` whose error keys
//! are relative to its table (the caller adds the table and the file).

use serde::Deserialize;

pub(crate) use crate::error::rules::check;
use crate::error::rules::{nonneg, positive};
use crate::error::{InputError, InputErrorKind};
use crate::plant::string::{Section, StringParams, Well};
use crate::plant::{BitFriction, PlantParams};
use crate::sim::setup::ScheduleStep;

/// Default relative tolerance of the event solver.
pub const DEFAULT_RTOL: f64 = 1e-10;
/// Default absolute tolerance of the event solver.
pub const DEFAULT_ATOL: f64 = 1e-12;
/// Largest allowed number of controller samples in a run (duration / sample_time).
pub const MAX_SAMPLES: f64 = 1e9;
/// Largest allowed number of fixed RK4 steps in a run (duration / step).
pub const MAX_FIXED_STEPS: f64 = 1e10;
/// Largest allowed `string.elements`.
pub const MAX_STRING_ELEMENTS: usize = 10_000;

/// Prefixes the key of an error with `table` ([`InputError::within`]).
fn within(table: &str) -> impl Fn(InputError) -> InputError + '_ {
    move |e| e.within(table)
}

/// Of two keys `a`, `b` of which `broke` broke a rule, the one the input gave (the
/// `bool`s): the other one when `broke` was not given and the other was, else `broke`.
pub(crate) fn given<'a>(broke: &'a str, a: (&'a str, bool), b: (&'a str, bool)) -> &'a str {
    match (broke == a.0, broke == b.0) {
        (true, _) if !a.1 && b.1 => b.0,
        (_, true) if !b.1 && a.1 => a.0,
        _ => broke,
    }
}

/// `sim.solver`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SolverKind {
    /// `"event"` (default): exact stick/slip with located events.
    #[default]
    Event,
    /// `"exact"`: the exact chain solver (cached matrix exponentials for Coulomb laws,
    /// Taylor series otherwise) on the two-inertia model too; on the string `"event"`
    /// selects it as well.
    Exact,
    /// `"fixed-step"`: fixed-step RK4 on the literal Karnopp model with band D_v (the
    /// two-inertia model or the string; on the string `step` must be below RK4's
    /// stability limit of its highest mode).
    FixedStep,
}

/// `[sim]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSpec {
    /// `duration`, s (> 0), required.
    pub duration: f64,
    /// `sample_time`, s (0 < Ts <= duration), required.
    pub sample_time: f64,
    /// `window = [t_start, t_end]`, s: metrics window, 0 <= t_start < t_end <= duration,
    /// containing at least 2 sample instants. Default [0, duration].
    #[serde(default = "unset_window")]
    pub window: (f64, f64),
    /// `solver`, default event.
    #[serde(default)]
    pub solver: SolverKind,
    /// `step`, s: fixed RK4 step; required for fixed-step (sample_time an integer
    /// multiple of it), default none.
    pub step: Option<f64>,
    /// `rtol` of the event solver, in (0, 1e-2], default 1e-10.
    #[serde(default = "default_rtol")]
    pub rtol: f64,
    /// `atol` of the event solver, in (0, 1e-2], default 1e-12.
    #[serde(default = "default_atol")]
    pub atol: f64,
}

/// Marks an absent window while parsing: the loader replaces it by [0, duration] (a NaN
/// written in a file is rejected before, by the finiteness rule).
fn unset_window() -> (f64, f64) {
    (f64::NAN, f64::NAN)
}
fn default_rtol() -> f64 {
    DEFAULT_RTOL
}
fn default_atol() -> f64 {
    DEFAULT_ATOL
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

    /// Checks the rules of `[sim]` (keys relative to it).
    pub fn validate(&self) -> Result<(), InputError> {
        use InputErrorKind::OutOfRange;
        check("duration", self.duration, self.duration > 0.0, "must be finite and > 0")?;
        let (ts, d) = (self.sample_time, self.duration);
        check("sample_time", ts, ts > 0.0 && ts <= d, "must be finite, > 0 and <= sim.duration")?;
        if d / ts > MAX_SAMPLES {
            let msg = format!("duration / sample_time = {:e} samples; at most {MAX_SAMPLES:e} allowed", d / ts);
            return Err(InputError::rule("sample_time", OutOfRange, msg));
        }
        let (t0, t1) = self.window;
        if !(t0.is_finite() && t1.is_finite() && t0 >= 0.0 && t0 < t1 && t1 <= d) {
            let msg = format!("[{t0}, {t1}] must satisfy 0 <= t_start < t_end <= sim.duration = {d}");
            return Err(InputError::rule("window", OutOfRange, msg));
        }
        if (t1 / ts + 1e-9).floor() - (t0 / ts - 1e-9).ceil() < 1.0 {
            let msg = format!("[{t0}, {t1}] must contain at least 2 sample instants (sample_time = {ts})");
            return Err(InputError::rule("window", OutOfRange, msg));
        }
        for (key, v) in [("rtol", self.rtol), ("atol", self.atol)] {
            check(key, v, v > 0.0 && v <= 1e-2, "must be in (0, 1e-2]")?;
        }
        if let Some(h) = self.step {
            check("step", h, h > 0.0 && h <= ts, "must be finite, > 0 and <= sim.sample_time")?;
        }
        if self.solver == SolverKind::FixedStep {
            let Some(h) = self.step else {
                let msg = "missing required key: solver = \"fixed-step\" needs a step (s)";
                return Err(InputError::rule("step", InputErrorKind::MissingKey, msg));
            };
            let ratio = ts / h;
            if (ratio - ratio.round()).abs() > 1e-9 * ratio {
                let msg = format!("sample_time = {ts} must be an integer multiple of step = {h} (ratio {ratio})");
                return Err(InputError::rule("step", InputErrorKind::BadValue, msg));
            }
            if d / h > MAX_FIXED_STEPS {
                let msg = format!("duration / step = {:e} steps; at most {MAX_FIXED_STEPS:e} allowed", d / h);
                return Err(InputError::rule("step", OutOfRange, msg));
            }
        }
        Ok(())
    }
}

/// `[string]` (with `plant.model = "string"`) as written in the file: either the uniform
/// pipe keys (`length`, `outer_diameter`, `inner_diameter`, `shear_modulus`, `density`)
/// or `[[string.sections]]` (top to bit), plus `damping` and `elements`. Converted once,
/// with `[well]` and the end data of `[plant]`, into the crate's one string type
/// [`StringParams`] ([`StringTable::into_params`]); nothing else reads this table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StringTable {
    /// `length` L, m (> 0): uniform pipe (not with `sections`).
    pub length: Option<f64>,
    /// `outer_diameter` OD, m (> 0): uniform pipe.
    pub outer_diameter: Option<f64>,
    /// `inner_diameter` ID, m (0 <= ID < OD): uniform pipe.
    pub inner_diameter: Option<f64>,
    /// `shear_modulus` G, Pa (> 0): uniform pipe.
    pub shear_modulus: Option<f64>,
    /// `density` rho, kg/m³ (> 0): uniform pipe.
    pub density: Option<f64>,
    /// `damping`: distributed viscous damping to the wellbore, N·m·s/rad per metre of
    /// pipe (>= 0), default 0.
    #[serde(default)]
    pub damping: f64,
    /// `elements` N for the whole string (integer, number of sections <= N <=
    /// [`MAX_STRING_ELEMENTS`]), required; shared among sections by length
    /// ([`StringParams::section_elements`]).
    pub elements: usize,
    /// `[[string.sections]]`, top to bit (instead of the uniform keys).
    pub sections: Option<Vec<Section>>,
}

/// `[well]` (with `plant.model = "string"`): the survey and the wellbore friction
/// ([`crate::plant::string::Well`]).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WellTable {
    /// `survey = [[md_m, inclination_deg], ...]`, MD strictly increasing from 0,
    /// inclination in [0, 180] degrees, required.
    pub survey: Vec<[f64; 2]>,
    /// `mud_density`, kg/m³ (>= 0, below the pipe's), default 0 (in air, as the paper).
    #[serde(default)]
    pub mud_density: f64,
    /// `friction_static` mu (>= 0), required.
    pub friction_static: f64,
    /// `friction_ratio` f_rat = dynamic/static in (0, 1], required.
    pub friction_ratio: f64,
    /// `velocity_threshold`, rad/s (>= 0), default 0 = exact stick/slip.
    #[serde(default)]
    pub velocity_threshold: f64,
}

impl StringTable {
    /// The string of this table, `[well]` and the end data of `[plant]`. Shape errors
    /// (uniform keys mixed with sections, a uniform key missing) name the key, dotted
    /// from the root; value ranges are left to [`StringParams::validate`].
    pub fn into_params(self, well: Option<WellTable>, ends: &PlantParams) -> Result<StringParams, InputError> {
        let uniform = [
            ("length", self.length),
            ("outer_diameter", self.outer_diameter),
            ("inner_diameter", self.inner_diameter),
            ("shear_modulus", self.shear_modulus),
            ("density", self.density),
        ];
        let (sections, sectioned) = match self.sections {
            Some(list) => {
                if let Some((k, _)) = uniform.iter().find(|(_, v)| v.is_some()) {
                    let msg = "not allowed beside [[string.sections]]: give the pipe either as the uniform keys or as sections";
                    return Err(InputError::rule(format!("string.{k}"), InputErrorKind::BadValue, msg));
                }
                if list.is_empty() {
                    return Err(InputError::rule(
                        "string.sections",
                        InputErrorKind::BadValue,
                        "needs at least one section",
                    ));
                }
                (list, true)
            }
            None => {
                let mut v = [0.0; 5];
                for (slot, (k, val)) in v.iter_mut().zip(uniform) {
                    *slot = val.ok_or_else(|| {
                        let msg =
                            "missing required key (m, Pa or kg/m³): the uniform pipe needs length, outer_diameter, \
                                   inner_diameter, shear_modulus, density (or give [[string.sections]])";
                        InputError::rule(format!("string.{k}"), InputErrorKind::MissingKey, msg)
                    })?;
                }
                let sec = Section {
                    name: None,
                    length: v[0],
                    outer_diameter: v[1],
                    inner_diameter: v[2],
                    shear_modulus: v[3],
                    density: v[4],
                };
                (vec![sec], false)
            }
        };
        let well = well.map(|w| Well {
            survey: w.survey,
            mud_density: w.mud_density,
            friction_static: w.friction_static,
            friction_ratio: w.friction_ratio,
            velocity_threshold: w.velocity_threshold,
        });
        Ok(StringParams {
            sections,
            sectioned,
            damping: self.damping,
            elements: self.elements,
            well,
            ..StringParams::default()
        }
        .with_ends(ends))
    }
}

/// Checks a string's value rules with the keys of the file (dotted from the root).
pub(crate) fn validate_string(s: &StringParams) -> Result<(), InputError> {
    if s.elements == 0 || s.elements > MAX_STRING_ELEMENTS {
        let msg = format!("must be an integer in [1, {MAX_STRING_ELEMENTS}] (got {})", s.elements);
        return Err(InputError::rule("string.elements", InputErrorKind::OutOfRange, msg));
    }
    s.validate().map_err(|e| {
        let unit = if e.key.ends_with("shear_modulus") {
            " (Pa)"
        } else if e.key.ends_with("density") {
            " (kg/m³)"
        } else if e.key.ends_with("damping") {
            " (N·m·s/rad per metre)"
        } else if e.key.ends_with("length") || e.key.ends_with("diameter") {
            " (m)"
        } else {
            ""
        };
        InputError::rule(e.key.clone(), InputErrorKind::OutOfRange, format!("{}{unit} (got {})", e.rule, e.value))
    })
}

/// `[operation]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperationSpec {
    /// `wob`: weight on bit at start, N (>= 0, required; 0 = bit off bottom: no bit torque).
    pub wob: f64,
    /// `speed_ref`: surface speed reference at start, rad/s (> 0), optional (default none).
    pub speed_ref: Option<f64>,
    /// `[[operation.steps]]`, strictly increasing in `at`; default none.
    #[serde(default)]
    pub steps: Vec<ScheduleStep>,
}

impl OperationSpec {
    /// Checks `[operation]` (keys relative to it): positive values, steps strictly
    /// increasing in `at` within [0, duration), ramps that do not overlap the next step,
    /// and bit friction `bit` valid after every step.
    pub fn validate(&self, duration: f64, bit: &BitFriction) -> Result<(), InputError> {
        use InputErrorKind::BadValue;
        nonneg("wob", self.wob, "N; 0 = bit off bottom, no bit torque")?;
        self.speed_ref.map_or(Ok(()), |r| positive("speed_ref", r, "rad/s"))?;
        let mut bit = *bit;
        let mut speed_ref = self.speed_ref;
        for (i, st) in self.steps.iter().enumerate() {
            let step = format!("steps[{i}]");
            let within = within(&step);
            let rule = |key: &str, msg: String| Err(within(InputError::rule(key, BadValue, msg)));
            check("at", st.at, st.at >= 0.0 && st.at < duration, "must be in [0, sim.duration)").map_err(&within)?;
            if let Some(prev) = i.checked_sub(1).map(|j| self.steps[j].at).filter(|&prev| st.at <= prev) {
                return rule("at", format!("steps must be strictly increasing in `at` (got {} after {prev})", st.at));
            }
            if st.wob.is_none() && st.mu_s.is_none() && st.mu_c.is_none() && st.speed_ref.is_none() {
                let msg = "a step must set at least one of wob, mu_s, mu_c, speed_ref besides `at`";
                return Err(InputError::rule(step.clone(), InputErrorKind::MissingKey, msg));
            }
            st.wob.map_or(Ok(()), |w| nonneg("wob", w, "N; 0 = bit off bottom")).map_err(&within)?;
            st.speed_ref.map_or(Ok(()), |r| positive("speed_ref", r, "rad/s")).map_err(&within)?;
            if let Some(r) = st.ramp {
                positive("ramp", r, "s").map_err(&within)?;
                if st.wob.is_none() && st.speed_ref.is_none() {
                    let msg = "a ramp applies to wob and speed_ref; this step sets neither (mu_s, mu_c jump)";
                    return rule("ramp", msg.into());
                }
                if st.speed_ref.is_some() && speed_ref.is_none() {
                    let msg = "a speed_ref ramp starts from the speed_ref in force before the step; none is set \
                               (set operation.speed_ref)";
                    return rule("ramp", msg.into());
                }
                if let Some(next) = self.steps.get(i + 1).filter(|n| st.at + r > n.at) {
                    let (a, b, n) = (st.at, st.at + r, next.at);
                    let msg = format!("the ramp over [{a}, {b}] s overlaps the next step at {n} s; ramps must end by");
                    return rule("ramp", format!("{msg} the next step"));
                }
            }
            speed_ref = st.speed_ref.or(speed_ref);
            bit.mu_s = st.mu_s.unwrap_or(bit.mu_s);
            bit.mu_c = st.mu_c.unwrap_or(bit.mu_c);
            if let Err(e) = bit.validate() {
                // Name the key this step sets (mu_s vs mu_c), whichever broke the rule.
                let key = given(&e.key, ("mu_s", st.mu_s.is_some()), ("mu_c", st.mu_c.is_some()));
                let msg = format!("after this step mu_s = {}, mu_c = {}: {} {}", bit.mu_s, bit.mu_c, e.key, e.rule);
                return Err(within(InputError::rule(key, InputErrorKind::OutOfRange, msg)));
            }
        }
        Ok(())
    }
}

/// `[nominal]`: plant-model mismatch. The simulated plant is `[plant]`/`[friction]`;
/// the controller's [`ControlContext`](crate::control::ControlContext) is built from
/// these values where given (`None` = the true value, the default of every key). Keys:
/// J_r, J_b, k, c, c_r, c_b, k_m (as in `[plant]`), T_s_r, T_c_r (rotary static/Coulomb
/// levels, N·m), mu_s, mu_c (bit coefficients at the initial WOB). Validated by the same
/// rules as the true values ([`ScenarioSpec::validate`](super::ScenarioSpec::validate)).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NominalSpec {
    /// `J_r`, kg·m² (> 0).
    #[serde(rename = "J_r")]
    pub j_r: Option<f64>,
    /// `J_b`, kg·m² (> 0).
    #[serde(rename = "J_b")]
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
    #[serde(rename = "T_s_r")]
    pub t_s_r: Option<f64>,
    /// `T_c_r`: rotary Coulomb level, N·m (>= 0).
    #[serde(rename = "T_c_r")]
    pub t_c_r: Option<f64>,
    /// `mu_s`: bit static coefficient, in (0, 1), >= mu_c.
    pub mu_s: Option<f64>,
    /// `mu_c`: bit Coulomb coefficient, in (0, 1).
    pub mu_c: Option<f64>,
}

/// `[drive]` (optional; the table's presence, even empty, or any `drive.*` key switches it
/// on): the top drive's own fast inner loop, modelled as part of the plant
/// ([`crate::sim::drive_loop`]). The supervisory controller's command is then the drive's
/// torque reference, and the controller is told the apparent top drive (inertia `inertia`,
/// loss c_r + `damping`, rotary friction scaled by J_v/J_r).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveSpec {
    /// Inner-loop sample time h, s (> 0, <= sim.sample_time, which must be an integer
    /// multiple of it). Default 0.002 (real VFD loops: 1-10 ms).
    pub sample_time: Option<f64>,
    /// Apparent top-drive inertia J_v the loop leaves, kg·m² (0 < J_v <= plant.J_r).
    /// Default 0.015·J_r (30.4 kg·m² for J_r = 2,029.1).
    pub inertia: Option<f64>,
    /// Damper Z_d the loop adds, N·m·s/rad (>= 0). Default max(Z − c_r, 0): with the top
    /// drive's own loss c_r a matched top (Z the pipe impedance on the string, sqrt(k·J_b)
    /// on the two-inertia model).
    pub damping: Option<f64>,
}

impl DriveSpec {
    /// Value rules that need no other table (keys relative to `[drive]`).
    pub fn validate(&self, sample_time: f64, j_r: f64) -> Result<(), InputError> {
        use InputErrorKind::OutOfRange;
        if let Some(h) = self.sample_time {
            if !(h.is_finite() && h > 0.0 && h <= sample_time) {
                let msg = format!("must be a number in (0, sim.sample_time = {sample_time}] s (got {h})");
                return Err(InputError::rule("sample_time", OutOfRange, msg));
            }
        }
        let h = self.sample_time.unwrap_or(crate::sim::drive_loop::DEFAULT_SAMPLE_TIME.min(sample_time));
        let m = sample_time / h;
        if (m - m.round()).abs() > 1e-9 * m {
            let msg = format!(
                "= {h} s: sim.sample_time = {sample_time} s must be an integer multiple of it (ratio {m}); \
                 the supervisory samples are sub-step instants of the drive"
            );
            return Err(InputError::rule("sample_time", OutOfRange, msg));
        }
        if let Some(j) = self.inertia {
            if !(j.is_finite() && j > 0.0 && j <= j_r) {
                let msg = format!("must be a number in (0, plant.J_r = {j_r}] kg·m² (got {j})");
                return Err(InputError::rule("inertia", OutOfRange, msg));
            }
        }
        if let Some(z) = self.damping {
            if !(z.is_finite() && z >= 0.0) {
                return Err(InputError::rule("damping", OutOfRange, format!("must be a finite number >= 0 (got {z})")));
            }
        }
        Ok(())
    }
}
