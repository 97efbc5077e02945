//! `soft-speed`: impedance-tuned PI speed control (Kyllingstad & Nessjøen 2009,
//! "SoftSpeed"): the PI gains are chosen so that, at the stick-slip frequency, the
//! top drive looks to the string like a pure damper matched to its characteristic
//! impedance, so the torsional wave is absorbed rather than reflected.
//!
//! # Control law
//! ```text
//! T_m = T_ff + Kp·e + Ki·∫e + J_c·d + c_comp·ω_r,   e = Ω − ω_r,  d = filtered dω_r/dt
//! ```
//! J_c·d is the inertia compensation (positive acceleration feedback: the table's
//! apparent inertia becomes J_td = J_r − J_c); c_comp·ω_r cancels part of the table's
//! own viscous loss c_r (apparent loss c_r − c_comp). Anti-windup by back-calculation.
//!
//! # Lumped-model equivalent of the impedance tuning
//! The top (table + drive) seen from the string has mechanical impedance
//! (torque per unit speed, s = jω)
//! ```text
//! Z_top(jω) = jω·J_td + (c_r − c_comp + Kp) + Ki/(jω).
//! ```
//! Kyllingstad & Nessjøen choose Ki = ω_s²·J_td, which cancels the reactance at
//! ω_s, and Kp ≈ ζ, so that Z_top(jω_s) = ζ is real and matched. For the continuous
//! string ζ = sqrt(GJ·ρJ) is the pipe's characteristic impedance; for the lumped
//! model the bit inertia J_b on the spring k plays that role, with ζ = sqrt(k·J_b)
//! and ω_s = ω_p = sqrt(k/J_b) (the stick-slip frequency with the table held). With a
//! purely resistive top R = Z_top(jω_s) the bit mode becomes
//! s² + (c_b/J_b + k/R)·s + (k/J_b)(1 + c_b/R) = 0, i.e. a damping ratio of about
//! ζ/(2R) + c_b/(2ζ): R = ζ gives 0.5 plus the bit's own damping, R = ζ/2 critical.
//! The physical loss c_r is part of R, so the rule used is
//! Kp = max(`impedance`·ζ − (c_r − c_comp), 0).
//!
//! Inertia compensation matters in the lumped model: with J_td = J_r ≫ J_b the top is
//! a sharp resonator (quality J_td ω_s / R) and absorbs only in a narrow band, so the
//! default cancels 90% of J_r. It must not be filtered: a filtered acceleration
//! J_c·s/(1 + T_f s) fed back positively adds a negative resistance
//! J_c ω² T_f/(1 + ω² T_f²), larger than ζ on the laboratory set for any useful T_f
//! (measured: the loop diverges with T_f = 0.05·2π/ω_s). The default uses the
//! interval-mean acceleration (ω_k − ω_{k−1})/Ts (T_f = 0), whose discrete pole is
//! J_c/J_r: stable for J_c < J_r, but a plant whose true J_r is more than 10% below
//! nominal makes the default unstable. Closed-loop sweeps from rest
//! (tests/controllers.rs): J_c = 0.9 J_r with `impedance` 2 … 4 suppresses on every
//! test case (laboratory Ω = 3, 5, 8 rad/s; field (3 rad/s, 50 kN), (5 rad/s, 100 kN));
//! J_c = 0.8 J_r fails at the laboratory Ω = 3, and so does 0.9 with `impedance` 6.
//! On the laboratory set c_r = 3.7ζ already exceeds the target, so Kp = 0 there.
//!
//! Signals: surface speed, motor torque (applied input, for the rate limit). Needs a
//! speed reference.
//!
//! # Discretisation
//! Integral: forward Euler ([`PidCore`]); acceleration: the pole-matched, ramp-exact
//! filtered derivative [`super::pid::FilteredDerivative`] with time constant T_f
//! (T_f = 0: the plain interval-mean difference (ω_k − ω_{k−1})/Ts).
//!
//! # Default tuning from the nominal plant
//! ζ = sqrt(k J_b), ω_s = `frequency`·ω_p (default 1), J_c = `inertia_compensation`·J_r
//! (default 0.9), c_comp = `damping_compensation`·c_r (default 0), Kp as above with
//! `impedance` = 3, Ki = ω_s²·(J_r − J_c), T_f = `filter_time` (default 0),
//! feed-forward of the nominal slip torque.

use serde::Deserialize;

use super::pid::{check_opt, slip_torque, FilteredDerivative, PidCore, PlantScales};
use super::{Command, ControlContext, ControlError, Controller, Measurement, Tick};
use crate::error::ParamError;

/// `kind = "soft-speed"`. Every field is optional (defaults from the nominal plant).
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SoftSpeedSpec {
    /// Target resistive top impedance at ω_s, as a multiple of ζ = sqrt(k J_b)
    /// (dimensionless, > 0), the table's own loss c_r − c_comp included. Default 3.
    pub impedance: Option<f64>,
    /// Stick-slip frequency ω_s as a multiple of the pendulum frequency sqrt(k/J_b)
    /// (dimensionless, > 0). Default 1.
    pub frequency: Option<f64>,
    /// Inertia compensation J_c as a fraction of J_r (dimensionless, in [0, 1)).
    /// Default 0.9.
    pub inertia_compensation: Option<f64>,
    /// Share of the nominal table loss c_r cancelled by feedback (dimensionless, in
    /// [0, 1]). Default 0.
    pub damping_compensation: Option<f64>,
    /// Proportional gain Kp, N·m·s/rad (>= 0); overrides the impedance rule.
    pub kp: Option<f64>,
    /// Integral gain Ki, N·m/rad (>= 0); overrides ω_s²·J_td.
    pub ki: Option<f64>,
    /// Acceleration filter time constant T_f, s (>= 0; 0 = interval-mean difference).
    /// Default 0.
    pub filter_time: Option<f64>,
    /// Add the nominal slip-equilibrium torque (default true).
    pub feed_forward: Option<bool>,
}

impl SoftSpeedSpec {
    /// Every value finite; gains >= 0, ratios > 0, fractions in range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_opt("impedance", self.impedance, true)?;
        check_opt("frequency", self.frequency, true)?;
        check_opt("inertia_compensation", self.inertia_compensation, false)?;
        if let Some(x) = self.inertia_compensation {
            ParamError::check("inertia_compensation", x, x < 1.0, "must be in [0, 1) (fraction of J_r)")?;
        }
        check_opt("damping_compensation", self.damping_compensation, false)?;
        if let Some(x) = self.damping_compensation {
            ParamError::check("damping_compensation", x, x <= 1.0, "must be in [0, 1] (fraction of c_r)")?;
        }
        check_opt("kp", self.kp, false)?;
        check_opt("ki", self.ki, false)?;
        check_opt("filter_time", self.filter_time, false)?;
        Ok(())
    }

    /// The gains (Kp, Ki, J_c, c_comp, T_f) on the nominal plant of `ctx`.
    pub fn gains(&self, ctx: &ControlContext) -> SoftSpeedGains {
        let s = PlantScales::of(ctx);
        let ws = self.frequency.unwrap_or(1.0) * s.omega_p;
        let j_c = self.inertia_compensation.unwrap_or(0.9) * ctx.plant.j_r;
        let c_comp = self.damping_compensation.unwrap_or(0.0) * ctx.plant.c_r;
        let kp = self.kp.unwrap_or((self.impedance.unwrap_or(3.0) * s.impedance - (ctx.plant.c_r - c_comp)).max(0.0));
        let ki = self.ki.unwrap_or(ws * ws * (ctx.plant.j_r - j_c));
        let tf = self.filter_time.unwrap_or(0.0);
        SoftSpeedGains { kp, ki, j_c, c_comp, omega_s: ws, filter_time: tf }
    }
}

/// The gains of a soft-speed design.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftSpeedGains {
    /// Kp, N·m·s/rad.
    pub kp: f64,
    /// Ki, N·m/rad.
    pub ki: f64,
    /// Inertia compensation J_c, kg·m².
    pub j_c: f64,
    /// Viscous compensation c_comp, N·m·s/rad.
    pub c_comp: f64,
    /// Tuning frequency ω_s, rad/s.
    pub omega_s: f64,
    /// Acceleration filter time constant, s.
    pub filter_time: f64,
}

/// Soft-speed controller.
#[derive(Debug, Clone)]
pub struct SoftSpeed {
    name: String,
    spec: SoftSpeedSpec,
    state: Option<State>,
}

#[derive(Debug, Clone)]
struct State {
    ctx: ControlContext,
    gains: SoftSpeedGains,
    core: PidCore,
    accel: FilteredDerivative,
}

impl SoftSpeed {
    /// A soft-speed controller; the gains are fixed at [`Controller::reset`].
    pub fn new(name: &str, spec: SoftSpeedSpec) -> Self {
        Self { name: name.to_string(), spec, state: None }
    }
    /// The gains in use (after reset).
    pub fn gains(&self) -> Option<SoftSpeedGains> {
        self.state.as_ref().map(|s| s.gains)
    }
}

impl Controller for SoftSpeed {
    fn name(&self) -> &str {
        &self.name
    }
    fn reset(&mut self, ctx: &ControlContext) -> Result<(), ControlError> {
        let g = self.spec.gains(ctx);
        let tt = if g.ki > 0.0 && g.kp > 0.0 { 0.5 * g.kp / g.ki } else { 1.0 / g.omega_s };
        let core = PidCore::new(ctx, g.kp, g.ki, 0.0, ctx.sample_time, Some(tt));
        let accel = FilteredDerivative::new(ctx.sample_time, g.filter_time);
        self.state = Some(State { ctx: ctx.clone(), gains: g, core, accel });
        Ok(())
    }
    fn update(&mut self, tick: Tick, y: &Measurement) -> Command {
        let Some(st) = self.state.as_mut() else {
            return Command::torque(0.0);
        };
        let omega = tick.speed_ref.or(st.ctx.speed_ref).unwrap_or(0.0);
        let w = y.surface_speed;
        let d = st.accel.update(w);
        let mut extra = st.gains.j_c * d + st.gains.c_comp * w;
        if self.spec.feed_forward.unwrap_or(true) {
            extra += slip_torque(&st.ctx, omega) - st.gains.c_comp * omega;
        }
        let u = st.core.step(omega - w, w, extra, y.motor_torque / st.ctx.plant.k_m);
        Command::torque(u)
    }
}

// Registration (see `control/registry.rs`; the kind's line is in `control/mod.rs`).
impl super::ControllerKind for SoftSpeedSpec {
    const KIND: &'static str = "soft-speed";
    const EXAMPLE: &'static str = "";
    type Controller = SoftSpeed;
    fn validate(&self) -> Result<(), crate::error::ParamError> {
        SoftSpeedSpec::validate(self)
    }
    /// Needs a speed reference.
    fn requires(&self) -> super::Requirements {
        super::Requirements { speed_ref: true, ..super::Requirements::default() }
    }
    fn build(self, name: &str) -> SoftSpeed {
        SoftSpeed::new(name, self)
    }
}
