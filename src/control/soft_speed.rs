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
//! # Defaults: robust to a table-inertia error (issue 10)
//! Inertia compensation J_c·d is positive acceleration feedback: its discrete pole is
//! J_c/J_r,true, so J_c = 0.9·J_r,nominal (the former default) diverges as soon as the
//! true J_r is more than 10% below nominal (measured: field-exp-speed3 with true
//! J_r = 1900 against nominal 2122 grew to 6.6e35 N·m; nominal = true/0.8 diverged on
//! both field-exp-speed3 and lab-exp-speed12). NORCE's open SoftSpeed implementation
//! defaults J_c to 0 with Kp = 4·ζ_pipe and Ki = ω_s²·(J_td − J_c) (REFERENCES.md).
//! In the lumped model J_c = 0 leaves the top a sharp resonator on the laboratory set
//! (J_r/J_b = 16, quality J_r ω_s/R about 4): measured (with `impedance` 4), it loses
//! suppression on 8 of the 10 shipped scenarios where the former default suppressed.
//! The defaults are therefore
//! * `inertia_compensation` = 0.5 (the largest the issue allows): stable for any true
//!   J_r above 0.5·J_r,nominal, i.e. for a nominal inertia up to twice too large;
//! * `impedance` = 3 (NORCE uses Kp = 4·ζ; here the table's own loss c_r counts in
//!   the resistance, Kp = max(3ζ − (c_r − c_comp), 0); 4 works as well at `frequency`
//!   0.5-0.6 but loses the laboratory Coulomb case at Ω = 5 rad/s at 0.7; 3 sits in
//!   the middle of the region that suppresses on every case below);
//! * `frequency` = 0.6: tune the reactance zero below the pendulum frequency
//!   sqrt(k/J_b). Sticking lengthens the cycle (measured open-loop stick-slip periods:
//!   5.6 s on the field set against 2π/ω_p = 5.6 s, 8.5 s on the laboratory set
//!   against 4.1 s), and a tuning below ω_p keeps the top resistive when the nominal
//!   J_r is off: with `frequency` 0.9 or 1 the cases with the nominal J_r 25% above
//!   the truth stick, with 0.5-0.7 and `impedance` 2-4 every J_r ±20% case of
//!   field-exp-speed3 and lab-exp-speed12 suppresses (closed-loop sweeps from rest;
//!   0.8 works with `impedance` 3-4 only);
//! * `filter_time` = 2·Ts: the acceleration is filtered (corner 1/(2Ts), far above
//!   the torsional band, half the noise gain of the plain difference). A filtered
//!   acceleration fed back positively adds a negative resistance
//!   J_c ω² T_f/(1 + ω² T_f²): at ω_s it is 48 N·m·s/rad = 0.11ζ on the field set
//!   (T_f = 0.1 s) and 0.09ζ on the laboratory set (T_f = 0.02 s), small against
//!   R = 3ζ (field) and c_r = 3.7ζ (laboratory).
//!
//! Closed loop from rest with these defaults (tests/controllers.rs): suppression on
//! field-exp-speed3 and lab-exp-speed12 with the true J_r, and with nominal J_r =
//! true/1.2 and true/0.8 (±20% error of the true value against the model), and on the
//! issue's case (true 1900, nominal 2122); and, new, on the field set at Ω = 2 rad/s,
//! 50 kN, where no controller suppressed before. Cost: the laboratory Coulomb set at
//! Ω = 3 rad/s (paper-fig3-u7.4 with a speed loop) and lab-quotient-speed12 no longer
//! suppress (they need the strong compensation that made the former default fragile).
//! On the laboratory set c_r = 3.7ζ already exceeds the target 3ζ: Kp = 0.
//!
//! Signals: surface speed, motor torque (applied input, for the rate limit). Needs a
//! speed reference.
//!
//! # Discretisation
//! Integral: forward Euler ([`PidCore`]); acceleration: the pole-matched, ramp-exact
//! filtered derivative [`super::common::FilteredDerivative`] with time constant T_f
//! (T_f = 0: the plain interval-mean difference (ω_k − ω_{k−1})/Ts).
//!
//! # Default tuning from the nominal plant
//! ζ = sqrt(k J_b), ω_s = `frequency`·ω_p (default 0.6), J_c = `inertia_compensation`·J_r
//! (default 0.5), c_comp = `damping_compensation`·c_r (default 0), Kp as above with
//! `impedance` = 3, Ki = ω_s²·(J_r − J_c), T_f = `filter_time` (default 2·Ts),
//! feed-forward of the nominal slip torque.
//!
//! # On the n-element string (issue 19; replaces the issue-11 tuning)
//! A pipe of impedance Z = J_p·sqrt(G·ρ) meeting a top of impedance Z_top reflects the torque
//! wave with r = (Z_top − Z)/(Z_top + Z) (`analysis::impedance`). The issue-11 law
//! (Kp = 4Z − c_r, Ki = ω_1²·J_td, half the top inertia cancelled by a sampled acceleration)
//! was active above 0.5 Hz: min Re Z_top = −7,679 N·m·s/rad at 3.2 Hz, |r| = 1.022 at the
//! second mode of string-field-exp-speed3 (`stickslip impedance`). The acceleration feedback
//! is the cause: sampled at Ts with the hold's delay ≈ Ts/2 + T_f, J_c·jω·e^{−jωτ} has the real
//! part −J_c·ω·sin(ωτ) < 0, which outweighs Kp + c_r ≈ 4Z at 5 Hz unless J_c ≲ 4Z/(ω sin ωτ)
//! ≈ 50 kg·m² (2.5 % of J_td): so on the string `inertia_compensation` defaults to 0 (the
//! inertia is taken out by the drive's own fast loop where there is one, `[drive]`).
//!
//! The string law is the SoftSpeed PI itself, tuned to the pipe (J_td = the equivalent J_r less
//! half the pipe inertia Z·L/c, the top drive's own; c_r its own loss `top_damping`):
//! ```text
//! T_m = T_ff + Kp·e + Ki·Σ e·Ts,  Ki = ω_s²·J_td (ω_s = `frequency`·ω_1),  Kp = max(R − c_r, 0)
//! R = sqrt(Z² + X_b²),  X_b = 2·δ·ω_s·J_td,  δ = STRING_BAND = 0.2   (`impedance` set: R = impedance·Z)
//! ```
//! Z_top ≈ R + j(ωJ_td − Ki/ω) is a series resonator, real at ω_s; its reactance reaches ±X_b
//! at the edges of the band (1 ± δ)·ω_s, and with |r|² = ((R − Z)² + X²)/((R + Z)² + X²) the R
//! that minimises the largest |r| over the band is R² = Z² + X_b², which gives the same
//! |r| = (R − Z)/(R + Z) at the centre and at both edges. Why a band and not a match at ω_1
//! (measured, `stickslip impedance`/`run` on string-field-mud-damped): a top with its full
//! inertia can absorb only ∫ln(1/|r|)dω ≤ π·Z/J = 0.46 rad/s (Bode-Fano); the matched-band
//! law of `z-torque`/`soft-torque` (`string_top`) spends it on |r| = 0.03 at 0.204 Hz and
//! reflects ≥ 0.90 at 0.193 and 0.218 Hz, while the closed-loop stick-slip cycle runs at
//! 0.16 Hz (period 6.1 s; the fixed-top mode is 0.187 Hz): it sticks (ssi 1.29). The band
//! design reflects ≤ 0.84 over 0.155-0.23 Hz and suppresses (ssi 1e-4) although |r(ω_1)| =
//! 0.50 and every mode's round trip is < 1 for both. Swept R/Z (plain PI): 2 sticks (|r_1|
//! 0.16), 2.5, 3, 3.5 suppress (|r_1| 0.31-0.49); the default gives R = 3.5Z there. With the
//! drive's inner loop the apparent J_td = J_v is small, X_b ≈ 0 and R → Z (matched):
//! Kp = max(Z − c_r, 0). Passive on every string scenario (`stickslip impedance`: min Re
//! Z_top ≥ 253 N·m·s/rad on 0.01-5 Hz; tests/impedance.rs); suppresses string-field-mud-damped
//! without the drive and the `*-drive` scenarios with it, except string-deep-6000m-drive
//! (tests/string_controllers.rs, tests/drive_loop.rs). The two-inertia model keeps the law and
//! defaults above unchanged.

use nalgebra::Complex;
use serde::Deserialize;

use super::common::{check_fraction, check_opt, slip_torque, speed_ref, FilteredDerivative, PidCore, PlantScales};
use super::string_top::pi_response;
use super::{Command, ControlContext, ControlError, Design, Law, Measurement, Tick};
use crate::error::ParamError;

/// Default `impedance` (multiple of ζ = sqrt(k J_b), table loss included).
pub const DEFAULT_IMPEDANCE: f64 = 3.0;
/// Default `frequency` (multiple of ω_p = sqrt(k/J_b)).
pub const DEFAULT_FREQUENCY: f64 = 0.6;
/// Default `inertia_compensation` (fraction of the nominal J_r).
pub const DEFAULT_INERTIA_COMPENSATION: f64 = 0.5;
/// Default `filter_time` in sample periods.
pub const DEFAULT_FILTER_SAMPLES: f64 = 2.0;

/// Default `frequency` on the string (multiple of the lowest mode ω_1).
pub const STRING_FREQUENCY: f64 = 1.0;
/// Half-width δ of the band (1 ± δ)·ω_1 the string default absorbs (module docs).
pub const STRING_BAND: f64 = 0.2;
/// Default `inertia_compensation` on the string: none (module docs: sampled acceleration
/// feedback at Ts makes the top active).
pub const STRING_INERTIA_COMPENSATION: f64 = 0.0;

/// `kind = "soft-speed"`. Every field is optional (defaults from the nominal plant).
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SoftSpeedSpec {
    /// Target resistive top impedance at ω_s, as a multiple of ζ = sqrt(k J_b)
    /// (dimensionless, > 0), the table's own loss c_r − c_comp included. Default 3
    /// (NORCE: Kp = 4·ζ_pipe without a table loss; see the module docs). On a string
    /// plant ζ is the pipe impedance Z, the loss is the table's own `[plant] c_r` and the
    /// default R = sqrt(Z² + (2·0.2·ω_s·J_td)²) (the band design of the module docs).
    pub impedance: Option<f64>,
    /// Stick-slip frequency ω_s as a multiple of the pendulum frequency sqrt(k/J_b)
    /// (dimensionless, > 0). Default 0.6 (below ω_p: see the module docs). On a string
    /// plant a multiple of the lowest mode ω_1, default 1.
    pub frequency: Option<f64>,
    /// Inertia compensation J_c as a fraction of J_r (dimensionless, in [0, 1)).
    /// Default 0.5 (stable while the true J_r exceeds J_c). On a string plant a fraction
    /// of the top drive's own inertia J_td = J_r,eq − Z·(L/c)/2, default 0 (module docs).
    pub inertia_compensation: Option<f64>,
    /// Share of the nominal table loss c_r cancelled by feedback (dimensionless, in
    /// [0, 1]). Default 0.
    pub damping_compensation: Option<f64>,
    /// Proportional gain Kp, N·m·s/rad (>= 0); overrides the impedance rule.
    pub kp: Option<f64>,
    /// Integral gain Ki, N·m/rad (>= 0); overrides ω_s²·J_td.
    pub ki: Option<f64>,
    /// Acceleration filter time constant T_f, s (>= 0; 0 = interval-mean difference).
    /// Default 2·Ts.
    pub filter_time: Option<f64>,
    /// Add the nominal slip-equilibrium torque (default true).
    pub feed_forward: Option<bool>,
}

impl SoftSpeedSpec {
    /// Every value finite; gains >= 0, ratios > 0, fractions in range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_opt("impedance", self.impedance, true)?;
        check_opt("frequency", self.frequency, true)?;
        check_fraction("inertia_compensation", self.inertia_compensation, false, "J_r")?;
        check_fraction("damping_compensation", self.damping_compensation, true, "c_r")?;
        check_opt("kp", self.kp, false)?;
        check_opt("ki", self.ki, false)?;
        check_opt("filter_time", self.filter_time, false)?;
        Ok(())
    }

    /// The gains (Kp, Ki, J_c, c_comp, T_f) on the nominal plant of `ctx`.
    pub fn gains(&self, ctx: &ControlContext) -> SoftSpeedGains {
        let s = PlantScales::of(ctx);
        // (ζ, base frequency, top inertia, default impedance, default frequency): on the
        // string the pipe impedance Z, the lowest mode ω_1 and the top drive's own inertia
        // (the equivalent J_r less half the pipe inertia Z·L/c); see the module docs.
        // On the string the table's own loss is `top_damping`: the equivalent model's c_r
        // also holds half the pipe's mud damping, which is not a loss of the top drive.
        let (zeta, w_base, j_top, c_r, freq, jc) = match ctx.string {
            Some(st) => (
                st.impedance,
                std::f64::consts::TAU * st.lowest_mode_hz,
                ctx.plant.j_r - 0.5 * st.impedance * st.travel_time,
                st.top_damping,
                STRING_FREQUENCY,
                STRING_INERTIA_COMPENSATION,
            ),
            None => (
                s.impedance,
                s.omega_p,
                ctx.plant.j_r,
                ctx.plant.c_r,
                DEFAULT_FREQUENCY,
                DEFAULT_INERTIA_COMPENSATION,
            ),
        };
        let ws = self.frequency.unwrap_or(freq) * w_base;
        let j_c = self.inertia_compensation.unwrap_or(jc) * j_top;
        let c_comp = self.damping_compensation.unwrap_or(0.0) * c_r;
        // The resistance R of the top at ω_s: `impedance`·ζ when given; on the string by
        // default the R that absorbs best over the band (1 ± δ)·ω_s of the top's reactance
        // ±X_b = ±2·δ·ω_s·(J_td − J_c) (module docs): R = sqrt(Z² + X_b²).
        let r = match (self.impedance, ctx.string) {
            (Some(i), _) => i * zeta,
            (None, Some(_)) => zeta.hypot(2.0 * STRING_BAND * ws * (j_top - j_c)),
            (None, None) => DEFAULT_IMPEDANCE * zeta,
        };
        let kp = self.kp.unwrap_or((r - (c_r - c_comp)).max(0.0));
        let ki = self.ki.unwrap_or(ws * ws * (j_top - j_c));
        let tf = self.filter_time.unwrap_or(DEFAULT_FILTER_SAMPLES * ctx.sample_time);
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
pub type SoftSpeed = Law<SoftSpeedLoop>;

/// The state of [`SoftSpeed`].
#[derive(Debug, Clone)]
pub struct SoftSpeedLoop {
    /// The gains in use.
    pub gains: SoftSpeedGains,
    ctx: ControlContext,
    core: PidCore,
    accel: FilteredDerivative,
}

impl SoftSpeedLoop {
    /// The linearised update (limits off), see [`super::LinearResponse`]:
    /// k_m·δu = −(Kp + Ki·Ts/(z − 1) − J_c·D(z) − c_comp)·δω_r, D(z) the filtered derivative
    /// (1 − a)(1 − z⁻¹)/(Ts (1 − a z⁻¹)), a = exp(−Ts/T_f).
    pub fn response(&self, z: Complex<f64>) -> super::LinearResponse {
        let ts = self.ctx.sample_time;
        let pi = pi_response(&self.core, ts, z);
        let zero = Complex::new(0.0, 0.0);
        let d = derivative_response(ts, self.gains.filter_time, z);
        super::LinearResponse { speed: pi - d * self.gains.j_c - self.gains.c_comp, torque: zero, motor: zero }
    }
}

/// The transfer function of [`FilteredDerivative`] with sample time `ts` and filter time
/// `tf` (s) at `z`: (1 − a)(1 − z⁻¹)/(Ts (1 − a z⁻¹)), a = exp(−Ts/T_f) (1/s).
pub fn derivative_response(ts: f64, tf: f64, z: Complex<f64>) -> Complex<f64> {
    let a = (-ts / tf).exp();
    let zi = z.inv();
    (1.0 - zi) * ((1.0 - a) / ts) / (1.0 - zi * a)
}

impl Design for SoftSpeedLoop {
    type Spec = SoftSpeedSpec;
    fn design(spec: &SoftSpeedSpec, ctx: &ControlContext, _name: &str) -> Result<Self, ControlError> {
        let g = spec.gains(ctx);
        let tt = if g.ki > 0.0 && g.kp > 0.0 { 0.5 * g.kp / g.ki } else { 1.0 / g.omega_s };
        let core = PidCore::new(ctx, g.kp, g.ki, 0.0, ctx.sample_time, Some(tt));
        let accel = FilteredDerivative::new(ctx.sample_time, g.filter_time);
        Ok(SoftSpeedLoop { ctx: ctx.clone(), gains: g, core, accel })
    }
    fn update(&mut self, spec: &SoftSpeedSpec, tick: Tick, y: &Measurement) -> Command {
        let omega = speed_ref(&tick, &self.ctx);
        let w = y.surface_speed;
        let d = self.accel.update(w);
        let mut extra = self.gains.j_c * d + self.gains.c_comp * w;
        if spec.feed_forward.unwrap_or(true) {
            extra += slip_torque(&self.ctx, omega) - self.gains.c_comp * omega;
        }
        Command::torque(self.core.step(omega - w, w, extra, y.motor_torque / self.ctx.plant.k_m))
    }
}

// Registration (see `control/registry.rs`; the kind's line is in `control/mod.rs`).
super::registry::register!(SoftSpeedSpec => SoftSpeed, "soft-speed", "", |_| super::Requirements::SPEED_REF);
