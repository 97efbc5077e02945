//! `soft-torque`: the soft-torque rotary system (Jansen & van den Steen 1995): the
//! speed set-point is lowered by band-pass filtered surface string torque, so the
//! top drive yields to torque fluctuations near the stick-slip frequency and absorbs
//! the torsional wave instead of reflecting it; an inner stiff PI tracks the
//! modified set-point.
//!
//! # Control law
//! ```text
//! ω_sp = Ω − H(T_s)/R                   (T_s = measured surface string torque)
//! u    = PI(ω_sp − ω_r) + T_ff          (stiff PI, back-calculation anti-windup)
//! H(s) = 2ζ_f ω_0 s / (s² + 2ζ_f ω_0 s + ω_0²)   (unit gain, zero phase at ω_0)
//! ```
//! With a tight inner loop the table moves as ω_r ≈ Ω − H(T_s)/R, i.e. near ω_0 it
//! looks to the string like a damper of impedance R; at DC H = 0 so the mean speed is
//! Ω (no droop), and above the band the loop is stiff again. In the lumped model a
//! pure damper R at the top turns the bit mode into s² + (c_b/J_b + k/R)s +
//! (k/J_b)(1 + c_b/R) = 0: R = ζ/2 (ζ = sqrt(k J_b)) makes it about critically
//! damped, while a stiff top (R → ∞) leaves only the bit's own damping.
//! That linear estimate ignores the breakaway: the softer the top, the further its
//! speed swings (about ΔT/R for a torque drop ΔT = T_s,b − T_c,b), and with R ≤ ζ the
//! table speed itself runs away and the cycle re-forms. Closed-loop sweeps from rest
//! (tests/controllers.rs) give suppression for R = 1.5ζ … 3ζ on every test case
//! (laboratory set (10) at Ω = 3, 5, 8 rad/s; field set of Remark 2 at
//! (3 rad/s, 50 kN) and (5 rad/s, 100 kN)); R ≤ ζ fails at the laboratory Ω = 3.
//!
//! Signals: surface speed, surface string torque, motor torque (applied input, for
//! the rate limit). Needs a speed reference.
//!
//! # Discretisation
//! H is discretised by Tustin with frequency pre-warping at ω_0 (K = ω_0/tan(ω_0 Ts/2)),
//! so the sampled filter has exactly unit gain and zero phase at ω_0:
//! ```text
//! H(z) = b0 (1 − z⁻²) / (1 + a1 z⁻¹ + a2 z⁻²),  with  D = K² + 2ζ_f ω_0 K + ω_0²,
//! b0 = 2ζ_f ω_0 K / D,  a1 = 2(ω_0² − K²)/D,  a2 = (K² − 2ζ_f ω_0 K + ω_0²)/D.
//! ```
//! The filter starts in steady state on the first torque sample (output 0).
//! The inner PI is [`PidCore`] (forward-Euler integral).
//!
//! # Default tuning from the nominal plant
//! ω_0 = `center`·ω_t (default 1, the torsional frequency), ζ_f = `filter_damping`
//! (default 1: a wide band, −3 dB at about 0.41 ω_0 and 2.41 ω_0), R = `impedance`·ζ
//! (default 2). Inner PI: ω_c = `bandwidth`·ω_t (default 5), Kp = ω_c(J_r + J_b),
//! Ki = Kp ω_c/4, T_t = T_i/2; feed-forward of the nominal slip torque.

//!
//! # On the n-element string (issue 19)
//! The two-inertia law above on the string (R = 2ζ of the equivalent model, inner PI at
//! 5ω_t) is active (`stickslip impedance`: min Re Z_top = −54,898 N·m·s/rad, |r| = 1.08 at
//! mode 3 of string-field-exp-speed3; ssi 11.7 on string-field-3000m). The torque path
//! through a stiff speed loop cannot be made passive at Ts = 50 ms with the full top inertia
//! (see `z-torque`), so on the string soft-torque uses the passive matched-band speed law of
//! `string_top` (as `z-torque`) with `impedance` the target Z_top(jω_1)/Z (default 1), `center` the placement
//! frequency / ω_1 (default 1), `filter_damping` the biquad damping (default 0.5) and
//! `stiffness` (default 1); `bandwidth`, `kp`, `ki` are errors there.

use nalgebra::Complex;
use serde::Deserialize;

use super::common::{check_opt, feed_forward, speed_ref, stiff_pi, PidCore, PlantScales};
use super::string_top::{pi_response, reject_stiff_pi, string_band, BandSettings, MatchedBand};
use super::{Command, ControlContext, ControlError, Design, Law, Measurement, Tick};
use crate::error::ParamError;

/// Second-order band-pass, Tustin with pre-warping at its centre (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct BandPass {
    /// Numerator coefficient b0 (b1 = 0, b2 = −b0).
    pub b0: f64,
    /// Denominator coefficient a1.
    pub a1: f64,
    /// Denominator coefficient a2.
    pub a2: f64,
    x: [f64; 2],
    y: [f64; 2],
    started: bool,
}

impl BandPass {
    /// Band-pass centred at `omega0` (rad/s) with damping `zeta` for sample time `ts`.
    pub fn new(omega0: f64, zeta: f64, ts: f64) -> Self {
        let kw = omega0 / (omega0 * ts / 2.0).tan();
        let den = kw * kw + 2.0 * zeta * omega0 * kw + omega0 * omega0;
        Self {
            b0: 2.0 * zeta * omega0 * kw / den,
            a1: 2.0 * (omega0 * omega0 - kw * kw) / den,
            a2: (kw * kw - 2.0 * zeta * omega0 * kw + omega0 * omega0) / den,
            x: [0.0; 2],
            y: [0.0; 2],
            started: false,
        }
    }

    /// The filter's transfer function H(z) = b0 (1 − z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²) at `z`.
    pub fn response(&self, z: Complex<f64>) -> Complex<f64> {
        let zi = z.inv();
        (1.0 - zi * zi) * self.b0 / (1.0 + zi * self.a1 + zi * zi * self.a2)
    }

    /// Feeds x_k, returns y_k. The first call initialises the filter in steady state
    /// on x_0 (output 0).
    pub fn update(&mut self, x: f64) -> f64 {
        if !self.started {
            self.x = [x, x];
            self.y = [0.0, 0.0];
            self.started = true;
        }
        let y = self.b0 * (x - self.x[1]) - self.a1 * self.y[0] - self.a2 * self.y[1];
        self.x = [x, self.x[0]];
        self.y = [y, self.y[0]];
        y
    }
}

/// `kind = "soft-torque"`. Every field is optional (defaults from the nominal plant).
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SoftTorqueSpec {
    /// Apparent top impedance R in the band, as a multiple of the characteristic
    /// impedance ζ = sqrt(k J_b) (dimensionless, > 0). Default 2.
    pub impedance: Option<f64>,
    /// Band-pass centre ω_0 as a multiple of the torsional frequency ω_t
    /// (dimensionless, > 0). Default 1.
    pub center: Option<f64>,
    /// Band-pass damping ζ_f (dimensionless, > 0; bandwidth 2ζ_f ω_0). Default 1.
    pub filter_damping: Option<f64>,
    /// Inner speed-loop bandwidth as a multiple of ω_t (dimensionless, > 0). Default 5.
    pub bandwidth: Option<f64>,
    /// Inner-loop proportional gain, N·m·s/rad (>= 0). Default ω_c(J_r + J_b).
    pub kp: Option<f64>,
    /// Inner-loop integral gain, N·m/rad (>= 0). Default Kp ω_c/4.
    pub ki: Option<f64>,
    /// Add the nominal slip-equilibrium torque (default true).
    pub feed_forward: Option<bool>,
    /// String plants only: the top's resistance outside the matched band K_h as a multiple of
    /// J_td·π·c/L (dimensionless, > 0). Default 1 (module docs).
    pub stiffness: Option<f64>,
}

impl SoftTorqueSpec {
    /// Every value finite; gains >= 0, ratios > 0.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_opt("impedance", self.impedance, true)?;
        check_opt("center", self.center, true)?;
        check_opt("filter_damping", self.filter_damping, true)?;
        check_opt("bandwidth", self.bandwidth, true)?;
        check_opt("kp", self.kp, false)?;
        check_opt("ki", self.ki, false)?;
        check_opt("stiffness", self.stiffness, true)?;
        Ok(())
    }
}

/// Soft-torque controller.
pub type SoftTorque = Law<SoftTorqueLoop>;

/// The state of [`SoftTorque`].
#[derive(Debug, Clone)]
pub struct SoftTorqueLoop {
    /// Apparent impedance R, N·m·s/rad.
    pub r: f64,
    /// Speed set-point ω_sp of the last update, rad/s.
    pub setpoint: f64,
    ctx: ControlContext,
    filter: BandPass,
    core: PidCore,
    /// The matched-band law of a string plant (module docs), None on the two-inertia model.
    pub band: Option<MatchedBand>,
}

impl SoftTorque {
    /// Speed set-point ω_sp of the last update, rad/s (0 before reset).
    pub fn setpoint(&self) -> f64 {
        self.state().map_or(0.0, |s| s.setpoint)
    }
    /// Apparent impedance R, N·m·s/rad (after reset).
    pub fn impedance(&self) -> Option<f64> {
        self.state().map(|s| s.r)
    }
}

impl SoftTorqueLoop {
    /// The linearised update (limits off): k_m·δu = PI(z)·(−δω_r − H(z)·δτ_s/R), see
    /// [`super::LinearResponse`].
    pub fn response(&self, z: Complex<f64>) -> super::LinearResponse {
        let pi = pi_response(&self.core, self.ctx.sample_time, z);
        if let Some(b) = &self.band {
            return super::LinearResponse { speed: pi + b.proportional(z), torque: Complex::new(0.0, 0.0), motor: Complex::new(0.0, 0.0) };
        }
        super::LinearResponse { speed: pi, torque: pi * self.filter.response(z) / self.r, motor: Complex::new(0.0, 0.0) }
    }
}

impl Design for SoftTorqueLoop {
    type Spec = SoftTorqueSpec;
    fn design(sp: &SoftTorqueSpec, ctx: &ControlContext, name: &str) -> Result<Self, ControlError> {
        let s = PlantScales::of(ctx);
        if let Some(st) = ctx.string {
            reject_stiff_pi(name, [("bandwidth", sp.bandwidth.is_some()), ("kp", sp.kp.is_some()), ("ki", sp.ki.is_some())])?;
            let w1 = sp.center.unwrap_or(1.0) * std::f64::consts::TAU * st.lowest_mode_hz;
            let (band, core) =
                string_band(ctx, name, &BandSettings { target: sp.impedance, frequency: sp.center, stiffness: sp.stiffness, band_damping: sp.filter_damping, ..Default::default() })?;
            let filter = BandPass::new(w1, 1.0, ctx.sample_time);
            return Ok(SoftTorqueLoop { ctx: ctx.clone(), filter, r: band.target, core, setpoint: 0.0, band: Some(band) });
        }
        let w0 = sp.center.unwrap_or(1.0) * s.omega_t;
        let filter = BandPass::new(w0, sp.filter_damping.unwrap_or(1.0), ctx.sample_time);
        let core = stiff_pi(ctx, sp.bandwidth.unwrap_or(5.0), sp.kp, sp.ki);
        let r = sp.impedance.unwrap_or(2.0) * s.impedance;
        Ok(SoftTorqueLoop { ctx: ctx.clone(), filter, r, core, setpoint: 0.0, band: None })
    }
    fn update(&mut self, spec: &SoftTorqueSpec, tick: Tick, y: &Measurement) -> Command {
        let omega = speed_ref(&tick, &self.ctx);
        if let Some(b) = &mut self.band {
            self.setpoint = omega;
            let w = y.surface_speed;
            let extra = b.step(omega - w) + feed_forward(&self.ctx, spec.feed_forward, omega);
            return Command::torque(self.core.step(omega - w, w, extra, y.motor_torque / self.ctx.plant.k_m));
        }
        let h = self.filter.update(y.surface_torque);
        self.setpoint = omega - h / self.r;
        let ff = feed_forward(&self.ctx, spec.feed_forward, omega);
        let w = y.surface_speed;
        Command::torque(self.core.step(self.setpoint - w, w, ff, y.motor_torque / self.ctx.plant.k_m))
    }
}

// Registration (see `control/registry.rs`; the kind's line is in `control/mod.rs`).
super::registry::register!(SoftTorqueSpec => SoftTorque, "soft-torque", "", |_| super::Requirements::SPEED_REF);
