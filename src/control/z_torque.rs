//! `z-torque`: speed set-point corrected by the estimated pipe torque (Dwars 2015,
//! SPE-173037, "Z-Torque"), into a stiff PI speed loop.
//!
//! # Control law
//! ```text
//! τ̂_p = T_m − J_est·dω_r/dt − c_sub·ω_r        (pipe-torque estimate)
//! τ_p  = LP(τ̂_p)                               (first-order low-pass, T_f)
//! e    = Ω − ω_r − a·H(τ_p)/ζ                   (H: band-pass of `soft-torque`)
//! u    = PI(e) + T_ff                           (stiff PI, back-calculation anti-windup)
//! (a·H(τ_p)/ζ clamped to [−Ω, Ω])
//! ```
//! The motor torque is the one applied during the last interval (`motor_torque`), so
//! the estimate needs no torque sensor on the string. With a tight PI the table moves
//! as ω_r ≈ Ω − a·H(τ_p)/ζ and looks to the string like a damper of impedance ζ/a in
//! the band (plus the part of c_r not subtracted: c_r − c_sub); H removes the mean
//! pipe torque so the mean speed is Ω. See `soft-torque` for the lumped-model damping
//! this buys.
//!
//! # Defaults: robust to a table-inertia error (issue 10)
//! The estimate subtracts J_est·dω_r/dt. With the true table J_r,true the estimate is
//! τ_p + (J_r,true − J_est)·dω_r/dt, and through the stiff speed loop the table moves
//! as ω_r ≈ Ω − (a/ζ)·H·LP(τ_p + (J_r,true − J_est)·s·ω_r): when J_est > J_r,true
//! this is positive acceleration feedback with loop gain about
//! (a/ζ)(J_est − J_r,true)·2ζ_f·ω_t, above 1 for a 25% over-estimate of J_r on both
//! sets with the former defaults (a = 0.5, J_est = J_r,nominal): measured,
//! field-exp-speed3 with nominal J_r = true/0.8 grew to 1e133 N·m and lab-exp-speed12
//! with nominal true/0.8 went non-finite at t = 41 s. With J_est <= J_r,true the
//! error term adds apparent table inertia instead (stable). Defaults:
//! * `inertia_estimate` = 0.5 (J_est = 0.5·J_r,nominal): stable for any true J_r
//!   above half the nominal, the "inertia compensation <= 0.5·J_r" of the issue; the
//!   derivative is filtered (the low-pass T_f below acts on the whole estimate, i.e.
//!   LP(T_m) − J_est·LP(Δω/Ts));
//! * `gain` a = 0.3, next to Dwars' 0.25 of the open implementation (REFERENCES.md),
//!   and `filter_damping` ζ_f = 2 (was 1): a wider band-pass, since the stick-slip
//!   frequency is not ω_t (open loop on the laboratory set: 0.74 rad/s against
//!   ω_t = 1.56 rad/s). Closed-loop sweeps from rest with J_est = 0.5·J_r and the
//!   clamp below: a = 0.5 loses lab-exp-speed12, a = 0.35 also lab-wob-actuator;
//!   ζ_f = 1 loses lab-quotient-speed12 (a = 0.25 and 0.3); a = 0.25 with ζ_f = 2
//!   loses lab-mismatch; a = 0.3 with ζ_f = 2 suppresses on every J_r ±20% case of
//!   field-exp-speed3 and lab-exp-speed12, on the issue's case (true J_r = 1900,
//!   nominal 2122) and on every shipped scenario where the former defaults did
//!   except lab-exp-speed5 (tests/controllers.rs, reports/benchmark.md);
//! * the correction is clamped to |a·H(τ_p)/ζ| <= Ω (corrected set-point in [0, 2Ω]).
//!   With J_est < J_r the estimate keeps (J_r − J_est)·dω_r/dt, which is large in the
//!   start-up kick from rest; its band-passed negative lobe raised the set-point and
//!   spun the laboratory table up to 98 rad/s (set-point 12) before the clamp, 27
//!   rad/s with it (the former defaults: 29 rad/s).
//!
//! Measured cost against the former defaults: lab-exp-speed5 and the laboratory
//! Coulomb set (paper-fig3-u7.4 with a speed loop) at Ω = 3 and 5 rad/s no longer
//! suppress.
//!
//! Signals: surface speed, motor torque. Needs a speed reference.
//!
//! # Discretisation
//! The input is held over each interval, so J_r(ω_k − ω_{k−1}) = ∫(T_m − load)dt
//! exactly; the estimate uses the interval-mean acceleration and speed,
//! τ̂_p,k = T_m,k − J_est(ω_k − ω_{k−1})/Ts − c_sub(ω_k + ω_{k−1})/2: with J_est = J_r
//! the mean pipe load over the last interval (exact for the nominal J_r and a linear
//! speed profile); the default J_est = 0.5·J_r leaves half the table's acceleration
//! torque in it (see the defaults above).
//! LP is step-invariant (ZOH): τ_p,k = α τ_p,k−1 + (1 − α) τ̂_p,k, α = exp(−Ts/T_f), so
//! LP(T_m) − J_est·LP(Δω/Ts) is the filtered-derivative form. H is the pre-warped
//! Tustin band-pass [`super::soft_torque::BandPass`].
//!
//! # Default tuning from the nominal plant
//! ζ = sqrt(k J_b); `gain` a (default 0.3); J_est = `inertia_estimate`·J_r (default 0.5);
//! c_sub = `damping_subtraction`·c_r (default 1); T_f =
//! `filter_time` (default 0.02·2π/ω_t); band-pass centre `center`·ω_t (default 1),
//! damping `filter_damping` (default 2); PI bandwidth `bandwidth`·ω_t (default 5),
//! Kp = ω_c(J_r + J_b), Ki = Kp ω_c/4.
//!
//! # On the n-element string (issue 19; replaces the issue-11 law)
//! The issue-11 law (measured surface torque, band-pass at 2ω_1 with damping 5, correction
//! H(τ)/Z into the stiff PI, Kp 15,980, Ki 25,578) is an active top: `stickslip impedance`
//! gives min Re Z_top = −5,827 N·m·s/rad (at 5 Hz) and |r| = 1.50, 1.60 at modes 3 and 4 of
//! string-field-exp-speed3; on the Coulomb-bit string (no weakening) it gave ssi 1.91 with
//! backspin where pid-stiff gives 0.058. The mechanism: Z_top = (Js + c + PI)/(1 + PI·F);
//! where |PI·F| ≈ 1 with the lag of the filter and the hold, the denominator rotates the
//! inertial numerator jωJ past 90°. Torque-path redesigns placing Z_top(jω_1) = Z exactly
//! ([`super::string_top::TopDrive::torque_gain_for`]: F = α·BP + β·HP, F = κ·BP_c² with ω_c solved for the phase,
//! K_h = 0.2-5·J_td·π·c/L, damping 0.3-2) were all active somewhere on 0.01-5 Hz (min Re
//! Z_top −4,168 … −410,834; at low frequency the integrator's spring times the torque path's
//! s-slope is a negative resistance −Ki·a). So on the string z-torque uses the passive
//! matched-band speed law of `string_top` ([`string_band`], module docs there), with `gain`
//! the target Z_top(jω_1)/Z (default 1), `center` the placement frequency / ω_1 (default 1),
//! `filter_damping` the biquad damping (default 0.5) and `stiffness` K_h/(J_td·π·c/L)
//! (default 1); the surface torque is read (diagnostics) but not fed back. `bandwidth`, `kp`,
//! `ki`, `inertia_estimate`, `damping_subtraction` are errors on a string plant. Passive on
//! every string scenario (Re Z_top ≥ 262 N·m·s/rad), matched at the lowest mode; it does
//! not suppress the undamped strings from rest (see `string_top` for the measured limits)
//! unless the top drive's fast inner loop is part of the plant (`[drive]`: then it does).
//!
//! A Dwars-form law on the string, the set-point corrected by a·H(τ_s)/Z into the SoftSpeed
//! PI of `soft-speed` (Kp = R − c_r, Ki = ω_1²·J_td), evaluated with the sampled-data top of
//! [`super::string_top::TopDrive::impedance`] on string-field-exp-speed3 (issue 19, this
//! branch): H a band-pass at ω_1 (damping 0.5) gives min Re Z_top = −240, −2,918, −8,668
//! N·m·s/rad for a = 0.1, 0.3, 1, a high-pass at 0.3ω_1 −6,590 … −13,784; it is passive only
//! for small a (≤ 0.05; 0.1-0.2 with a band-pass of damping 0.2 at 0.8ω_1; Dwars uses 0.25),
//! and then |r(ω_1)| ≈ 0.5: a speed law with a small torque term, not a matched top (the
//! issue's |r| < 0.3 at the lowest mode for a torque-feedback law fails).
//! On a matched base (Kp = max(Z − c_r, 0)) it is passive only at a = 0.05 with a narrow
//! band-pass (damping 0.2) and hardly widens the match (largest |r| over 0.155-0.23 Hz 0.84
//! against 0.94): Bode-Fano again. So z-torque and soft-torque keep the matched-band law.

use nalgebra::Complex;
use serde::Deserialize;

use super::common::{check_fraction, check_opt, feed_forward, speed_ref, stiff_pi, PidCore, PlantScales};
use super::soft_torque::BandPass;
use super::string_top::{pi_response, reject_stiff_pi, string_band, BandSettings, MatchedBand};
use super::{Command, ControlContext, ControlError, Design, Law, Measurement, Tick};
use crate::error::ParamError;

/// Default `gain` a (Dwars 2015 uses 0.25).
pub const DEFAULT_GAIN: f64 = 0.3;
/// Default band-pass damping ζ_f.
pub const DEFAULT_FILTER_DAMPING: f64 = 2.0;
/// Default `inertia_estimate` (fraction of the nominal J_r subtracted in the estimate).
pub const DEFAULT_INERTIA_ESTIMATE: f64 = 0.5;

/// Default `gain` a on the string (the correction is a·H(τ_p)/Z): a matched top.
pub const STRING_GAIN: f64 = 1.0;
/// Default band-pass centre on the string, multiple of ω_t (the lowest mode).
pub const STRING_CENTER: f64 = 1.0;
/// Default band-pass damping on the string.
pub const STRING_FILTER_DAMPING: f64 = 0.5;
/// Default PI bandwidth on the string, multiple of ω_t.
pub const STRING_BANDWIDTH: f64 = 5.0;

/// `kind = "z-torque"`. Every field is optional (defaults from the nominal plant).
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ZTorqueSpec {
    /// Correction gain a (dimensionless, > 0): the table yields a·τ_p/ζ rad/s. Default
    /// 0.3 (Dwars 2015: 0.25); on a string plant ζ is the pipe impedance Z and the default 1
    /// (a matched, non-reflecting top; module docs).
    pub gain: Option<f64>,
    /// Share of the nominal table inertia J_r whose acceleration torque is subtracted in
    /// the pipe-torque estimate, J_est = `inertia_estimate`·J_r (dimensionless, in
    /// [0, 1]). Default 0.5. Two-inertia plants only (an error on a string plant,
    /// where the surface torque is measured).
    pub inertia_estimate: Option<f64>,
    /// Share of the nominal table loss c_r subtracted from the estimate
    /// (dimensionless, in [0, 1]). Default 1. Two-inertia plants only (as `inertia_estimate`).
    pub damping_subtraction: Option<f64>,
    /// Low-pass time constant T_f of the pipe-torque estimate, s (> 0).
    /// Default 0.02·2π/ω_t.
    pub filter_time: Option<f64>,
    /// Band-pass centre as a multiple of ω_t (dimensionless, > 0). Default 1; on a string
    /// plant ω_t is the lowest mode and the default 2.
    pub center: Option<f64>,
    /// Band-pass damping ζ_f (dimensionless, > 0). Default 2; on a string plant 5.
    pub filter_damping: Option<f64>,
    /// PI bandwidth as a multiple of ω_t (dimensionless, > 0). Default 5.
    pub bandwidth: Option<f64>,
    /// PI proportional gain, N·m·s/rad (>= 0). Default ω_c(J_r + J_b).
    pub kp: Option<f64>,
    /// PI integral gain, N·m/rad (>= 0). Default Kp ω_c/4.
    pub ki: Option<f64>,
    /// Add the nominal slip-equilibrium torque (default true).
    pub feed_forward: Option<bool>,
    /// String plants only: the top's resistance outside the matched band K_h as a multiple of
    /// J_td·π·c/L (dimensionless, > 0). Default 1 (module docs).
    pub stiffness: Option<f64>,
}

impl ZTorqueSpec {
    /// Every value finite; gains >= 0, ratios > 0, fractions in range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_opt("gain", self.gain, true)?;
        check_fraction("inertia_estimate", self.inertia_estimate, true, "J_r")?;
        check_fraction("damping_subtraction", self.damping_subtraction, true, "c_r")?;
        check_opt("filter_time", self.filter_time, true)?;
        check_opt("center", self.center, true)?;
        check_opt("filter_damping", self.filter_damping, true)?;
        check_opt("bandwidth", self.bandwidth, true)?;
        check_opt("kp", self.kp, false)?;
        check_opt("ki", self.ki, false)?;
        check_opt("stiffness", self.stiffness, true)?;
        Ok(())
    }
}

/// Z-torque controller.
pub type ZTorque = Law<ZTorqueLoop>;

/// The state of [`ZTorque`].
#[derive(Debug, Clone)]
pub struct ZTorqueLoop {
    ctx: ControlContext,
    core: PidCore,
    filter: BandPass,
    alpha: f64,
    gain_over_z: f64,
    c_sub: f64,
    j_est: f64,
    measured: bool,
    prev_w: Option<f64>,
    raw: f64,
    tau_p: Option<f64>,
    /// The matched-band law of a string plant (module docs), None on the two-inertia model.
    pub band: Option<MatchedBand>,
}

impl ZTorque {
    /// Unfiltered pipe-torque estimate τ̂_p of the last update, N·m (0 before the
    /// second sample).
    pub fn raw_pipe_torque(&self) -> f64 {
        self.state().map_or(0.0, |s| s.raw)
    }
    /// Low-passed pipe-torque estimate τ_p of the last update, N·m.
    pub fn pipe_torque(&self) -> f64 {
        self.state().and_then(|s| s.tau_p).unwrap_or(0.0)
    }
}

impl ZTorqueLoop {
    /// The linearised update (limits and the clamp off), see [`super::LinearResponse`]:
    /// k_m·δu = PI(z)·(−δω_r − (a/ζ)·H(z)·LP(z)·δτ̂), LP(z) = (1 − α)/(1 − α z⁻¹), with
    /// τ̂ = τ_s on the string and τ̂ = T_m,k − J_est(ω_k − ω_{k−1})/Ts − c_sub(ω_k + ω_{k−1})/2
    /// on the two-inertia model (T_m,k the torque applied over the previous interval).
    pub fn response(&self, z: Complex<f64>) -> super::LinearResponse {
        let pi = pi_response(&self.core, self.ctx.sample_time, z);
        if let Some(b) = &self.band {
            return super::LinearResponse { speed: pi + b.proportional(z), torque: Complex::new(0.0, 0.0), motor: Complex::new(0.0, 0.0) };
        }
        let zi = z.inv();
        let lp = (1.0 - zi * self.alpha).inv() * (1.0 - self.alpha);
        let g = pi * self.filter.response(z) * lp * self.gain_over_z;
        let zero = Complex::new(0.0, 0.0);
        if self.measured {
            super::LinearResponse { speed: pi, torque: g, motor: zero }
        } else {
            let ts = self.ctx.sample_time;
            let d_raw = -(1.0 - zi) * (self.j_est / ts) - (1.0 + zi) * (0.5 * self.c_sub);
            super::LinearResponse { speed: pi + g * d_raw, torque: zero, motor: g }
        }
    }
}

impl Design for ZTorqueLoop {
    type Spec = ZTorqueSpec;
    fn design(sp: &ZTorqueSpec, ctx: &ControlContext, name: &str) -> Result<Self, ControlError> {
        let s = PlantScales::of(ctx);
        if ctx.string.is_some() && (sp.inertia_estimate.is_some() || sp.damping_subtraction.is_some()) {
            return Err(ControlError::new(
                name,
                "`inertia_estimate` and `damping_subtraction` shape the motor-torque estimate of the pipe torque; \
                 on a string plant z-torque feeds back the measured surface torque, so they have no effect: remove them",
            ));
        }
        if let Some(st) = ctx.string.as_ref() {
            reject_stiff_pi(name, [("bandwidth", sp.bandwidth.is_some()), ("kp", sp.kp.is_some()), ("ki", sp.ki.is_some())])?;
            let w1 = sp.center.unwrap_or(1.0) * std::f64::consts::TAU * st.lowest_mode_hz;
            let (band, core) = string_band(ctx, name, &BandSettings { target: sp.gain, frequency: sp.center, stiffness: sp.stiffness, band_damping: sp.filter_damping, ..Default::default() })?;
            return Ok(ZTorqueLoop {
                ctx: ctx.clone(),
                core,
                filter: BandPass::new(w1, 1.0, ctx.sample_time),
                alpha: 0.0,
                gain_over_z: 0.0,
                c_sub: 0.0,
                j_est: 0.0,
                measured: true,
                prev_w: None,
                raw: 0.0,
                tau_p: None,
                band: Some(band),
            });
        }
        // On the string: the pipe impedance Z and the measured surface torque (module docs).
        let (zeta, gain, center, damping, bandwidth) = match ctx.string {
            Some(st) => (st.impedance, STRING_GAIN, STRING_CENTER, STRING_FILTER_DAMPING, STRING_BANDWIDTH),
            None => (s.impedance, DEFAULT_GAIN, 1.0, DEFAULT_FILTER_DAMPING, 5.0),
        };
        let tf = sp.filter_time.unwrap_or(0.02 * std::f64::consts::TAU / s.omega_t);
        Ok(ZTorqueLoop {
            ctx: ctx.clone(),
            core: stiff_pi(ctx, sp.bandwidth.unwrap_or(bandwidth), sp.kp, sp.ki),
            filter: BandPass::new(
                sp.center.unwrap_or(center) * s.omega_t,
                sp.filter_damping.unwrap_or(damping),
                ctx.sample_time,
            ),
            alpha: (-ctx.sample_time / tf).exp(),
            gain_over_z: sp.gain.unwrap_or(gain) / zeta,
            c_sub: sp.damping_subtraction.unwrap_or(1.0) * ctx.plant.c_r,
            j_est: sp.inertia_estimate.unwrap_or(DEFAULT_INERTIA_ESTIMATE) * ctx.plant.j_r,
            measured: ctx.string.is_some(),
            prev_w: None,
            raw: 0.0,
            tau_p: None,
            band: None,
        })
    }
    fn update(&mut self, spec: &ZTorqueSpec, tick: Tick, y: &Measurement) -> Command {
        let st = self;
        let omega = speed_ref(&tick, &st.ctx);
        let w = y.surface_speed;
        let ts = st.ctx.sample_time;
        if let Some(b) = &mut st.band {
            st.raw = y.surface_torque;
            let e = omega - w;
            let extra = b.step(e) + feed_forward(&st.ctx, spec.feed_forward, omega);
            return Command::torque(st.core.step(e, w, extra, y.motor_torque / st.ctx.plant.k_m));
        }
        let correction = if let Some(wp) = st.prev_w {
            st.raw = if st.measured {
                y.surface_torque
            } else {
                y.motor_torque - st.j_est * (w - wp) / ts - st.c_sub * 0.5 * (w + wp)
            };
            let tp = match st.tau_p {
                Some(t) => st.alpha * t + (1.0 - st.alpha) * st.raw,
                None => st.raw,
            };
            st.tau_p = Some(tp);
            // The corrected set-point stays in [0, 2Ω]: bounds the start-up transient,
            // where the band-passed acceleration torque is large (see the module docs).
            (st.gain_over_z * st.filter.update(tp)).clamp(-omega.abs(), omega.abs())
        } else {
            0.0
        };
        st.prev_w = Some(w);
        let ff = feed_forward(&st.ctx, spec.feed_forward, omega);
        let u = st.core.step(omega - w - correction, w, ff, y.motor_torque / st.ctx.plant.k_m);
        Command::torque(u)
    }
}

// Registration (see `control/registry.rs`; the kind's line is in `control/mod.rs`).
super::registry::register!(ZTorqueSpec => ZTorque, "z-torque", "", |_| super::Requirements::SPEED_REF);
