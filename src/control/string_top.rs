//! The passive, matched-band top-drive law on the n-element string (issue 19), shared by
//! `z-torque` and `soft-torque` on a string plant (`soft-speed` is its own PI there): the
//! sampled top drive as the pipe sees it ([`TopDrive`], its impedance and the exact inverses
//! that place Z_top(jω)), the matched-band speed law ([`MatchedBand`], below), its biquads
//! ([`Biquad`]) and the PI's transfer function ([`pi_response`]).
//!
//! # The matched-band law
//! On the speed error e = Ω − ω_r,
//! ```text
//! T_m = T_ff + Ki·Σ e·Ts + K_h·e + α·BP(e) + β·LP(e)
//! ```
//! BP, LP the unit band-pass and low-pass biquads at ω_s (Tustin pre-warped at ω_s, damping
//! 0.5), K_h = J_td·π·c/L (the top inertia's reactance at the pipe's half-wave frequency, near
//! the second mode), Ki = ω_s²·J_td, and (α, β) solved from the exact sampled-data inverse
//! [`TopDrive::speed_gain_for`] so that Z_top(jω_s) = target (default Z: matched). Outside the
//! band the top is the resistance K_h (≈ 10⁴ N·m·s/rad). Measured (`stickslip impedance`,
//! tests/impedance.rs): passive on 0.01-5 Hz on every string scenario, |r| < 0.2 at the nominal
//! lowest mode, 0.975 and 0.987 at modes 2 and 3 of string-field-exp-speed3. Bode-Fano
//! (∫ln(1/|r|)dω ≤ π·Z/J, 0.46 rad/s for J = 2029 kg·m²) makes the match narrow: |r| ≥ 0.90
//! 0.01 Hz either side of ω_1, so the stick-slip cycle of string-field-mud-damped (0.16 Hz)
//! is reflected and the bit sticks there without the drive's inner loop (`soft-speed`'s band
//! design holds it); with `[drive]` (J_v = 0.015·J_r) it suppresses the `*-drive` scenarios.
//!
//! Convention (also `analysis::impedance`): the reflection of the torque wave at the top is
//! r = (Z_top − Z)/(Z_top + Z): +1 at a fixed-speed (infinitely stiff) top, −1 at a free top,
//! 0 matched. REFERENCES.md states it for the velocity wave (−1 fixed-speed, +1 free); the
//! two differ in sign only, |r| is the same.

use nalgebra::Complex;

use super::common::PidCore;
use super::{ControlContext, ControlError, LinearResponse};

/// Default target Z_top(jω_s) of the matched-band string law, multiple of Z (matched).
pub const STRING_MATCH: f64 = 1.0;
/// Default number of placement frequencies of the string law.
pub const STRING_BANDS: u32 = 1;
/// Default spacing of the placement frequencies (fraction of ω_1).
pub const STRING_SPREAD: f64 = 0.15;

/// The settings of a [`MatchedBand`] design (None = the default named in each field).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BandSettings {
    /// Target Z_top(jω_i) as a multiple of the pipe impedance Z (> 0). Default 1 (matched).
    pub target: Option<f64>,
    /// Placement frequency as a multiple of the lowest mode ω_1 (> 0). Default 1.
    pub frequency: Option<f64>,
    /// K_h as a multiple of J_td·π·c/L (> 0). Default 1.
    pub stiffness: Option<f64>,
    /// Damping of the placing biquads (> 0). Default 0.5.
    pub band_damping: Option<f64>,
    /// Number of placement frequencies (1..=8). Default 1.
    pub bands: Option<u32>,
    /// Spacing of the placement frequencies, fraction of ω_1 (> 0). Default 0.15.
    pub band_spread: Option<f64>,
}

/// The top drive alone as a pipe sees it, linearised at the set-point: J ω̇ = T_m − c ω + d(t)
/// (J the top drive's own inertia, c = c_r + f_r'(Ω), d = −τ_s the pipe's torque on the top,
/// T_m the zero-order hold of the command over the sample time Ts). The sampled-data
/// frequency response of this top under a linear law is derived in
/// [`crate::analysis::impedance`] (module docs); [`TopDrive::impedance`] evaluates it and the
/// string designs below invert it to place Z_top(jω_1) = Z exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TopDrive {
    /// Inertia J, kg·m².
    pub inertia: f64,
    /// Viscous loss plus rotary friction slope c = c_r + f_r'(Ω), N·m·s/rad.
    pub damping: f64,
    /// Controller sample time Ts, s.
    pub sample_time: f64,
}

/// The pieces of the sampled top at ω: (z = e^{jωTs}, G(jω) = 1/(jωJ + c), P(z) the ZOH
/// equivalent of G, H₀(jω) = (1 − e^{−jωTs})/(jωTs)).
fn top_parts(t: &TopDrive, omega: f64) -> (Complex<f64>, Complex<f64>, Complex<f64>, Complex<f64>) {
    let (j, c, ts) = (t.inertia, t.damping, t.sample_time);
    let jw = Complex::new(0.0, omega);
    let z = (jw * ts).exp();
    let g = (jw * j + c).inv();
    let p = if (c * ts / j).abs() < 1e-12 {
        (z - 1.0).inv() * (ts / j)
    } else {
        let a = (-c * ts / j).exp();
        (z - a).inv() * ((1.0 - a) / c)
    };
    let h0 = (1.0 - (-jw * ts).exp()) / (jw * ts);
    (z, g, p, h0)
}

impl TopDrive {
    /// The nominal top drive of a string context: the equivalent model's J_r less half the
    /// pipe inertia Z·L/c, and the top drive's own c_r. The slope of the rotary friction law
    /// is left out: it depends on the set-point, which ramps and steps (string-startup-ramp
    /// starts at 0.02 rad/s, where the slope is −221 N·m·s/rad against −37 at its final 2
    /// rad/s); at the set-points of the shipped scenarios it is −15 … −91 N·m·s/rad, which
    /// moves |r| at the lowest mode by about |f_r'|/(2Z) ≤ 0.16. None on the two-inertia model.
    pub fn of_string(ctx: &ControlContext) -> Option<TopDrive> {
        let st = ctx.string?;
        Some(TopDrive {
            inertia: ctx.plant.j_r - 0.5 * st.impedance * st.travel_time,
            damping: st.top_damping,
            sample_time: ctx.sample_time,
        })
    }

    /// Z_top(jω), N·m·s/rad, under the linear law `law` (ω > 0, rad/s).
    pub fn impedance(&self, law: &dyn Fn(Complex<f64>) -> LinearResponse, omega: f64) -> Complex<f64> {
        let (z, g, p, h0) = top_parts(self, omega);
        let r = law(z);
        let den = 1.0 + r.motor / z;
        let (kw, kt) = (r.speed / den, r.torque / den);
        let omega_s = (g + p * kt) / (1.0 + p * kw);
        let u = -kw * omega_s + kt;
        (g * (1.0 + h0 * u)).inv()
    }

    /// The speed feedback K_ω(e^{jωTs}) (no torque feedback) that makes Z_top(jω) = `target`:
    /// 1/(Z_top·G) = (1 + (P − H₀G)K_ω)/(1 + PK_ω), so with y = 1/(target·G),
    /// K_ω = (y − 1)/(P(1 − y) − H₀G) (the inverse of [`TopDrive::impedance`]).
    pub fn speed_gain_for(&self, omega: f64, target: Complex<f64>) -> Complex<f64> {
        let (_, g, p, h0) = top_parts(self, omega);
        let y = (target * g).inv();
        (y - 1.0) / (p * (1.0 - y) - h0 * g)
    }

    /// The torque feedback K_τ(e^{jωTs}) that makes Z_top(jω) = `target` beside the speed
    /// feedback `k_w`: K_τ = (1/(target·G) − 1 + H₀K_ωG/(1 + PK_ω))·(1 + PK_ω)/H₀.
    pub fn torque_gain_for(&self, omega: f64, target: Complex<f64>, k_w: Complex<f64>) -> Complex<f64> {
        let (_, g, p, h0) = top_parts(self, omega);
        let den = 1.0 + p * k_w;
        ((target * g).inv() - 1.0 + h0 * k_w * g / den) * den / h0
    }
}

/// An error naming the first key in `keys` that is set (true): the stiff-PI keys of the
/// two-inertia `z-torque`/`soft-torque`, which have no effect on a string plant.
pub(crate) fn reject_stiff_pi<const N: usize>(name: &str, keys: [(&str, bool); N]) -> Result<(), ControlError> {
    match keys.iter().find(|k| k.1) {
        Some((key, _)) => Err(ControlError::new(
            name,
            format!(
                "`{key}` sets the two-inertia law's stiff PI; on a string plant the speed loop is \
                 K_h + Ki/s from `stiffness` and the lowest mode (module docs): remove `{key}`"
            ),
        )),
        None => Ok(()),
    }
}

/// The matched-band speed law [`MatchedBand`] with its integral core, as `z-torque` and
/// `soft-torque` use it on a string plant (module docs).
pub(crate) fn string_band(
    ctx: &ControlContext,
    name: &str,
    settings: &BandSettings,
) -> Result<(MatchedBand, PidCore), ControlError> {
    let b = MatchedBand::design(settings, ctx, name)?.expect("a string context");
    let tt = if b.ki > 0.0 { 0.5 * b.k_high / b.ki } else { ctx.sample_time };
    let core = PidCore::new(ctx, 0.0, b.ki, 0.0, ctx.sample_time, Some(tt));
    Ok((b, core))
}

/// The matched-band string law (module docs): on the speed error e,
/// C(z) = Ki·Ts/(z − 1) + K_h + Σ_i [α_i·BP_i(z) + β_i·LP_i(z)], BP_i and LP_i the unit
/// band-pass and low-pass biquads at ω_i (Tustin, pre-warped at ω_i), with (α_i, β_i) solved
/// so that the sampled top has Z_top(jω_i) = target exactly at every placement frequency.
#[derive(Debug, Clone)]
pub struct MatchedBand {
    /// Resistance outside the bands K_h, N·m·s/rad.
    pub k_high: f64,
    /// Integral gain Ki, N·m/rad.
    pub ki: f64,
    /// Placement frequencies ω_i, rad/s.
    pub omegas: Vec<f64>,
    /// Band-pass weights α_i, N·m·s/rad.
    pub alpha: Vec<f64>,
    /// Low-pass weights β_i, N·m·s/rad.
    pub beta: Vec<f64>,
    /// Target Z_top(jω_i), N·m·s/rad.
    pub target: f64,
    /// The nominal top drive the design inverts.
    pub top: TopDrive,
    bands: Vec<(Biquad, Biquad)>,
}

/// A biquad (b0 + b1 z⁻¹ + b2 z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²), direct form I, starting at rest.
#[derive(Debug, Clone, PartialEq)]
pub struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    x: [f64; 2],
    y: [f64; 2],
}

impl Biquad {
    /// Tustin image of (n2 s² + n1 s + n0)/(s² + 2ζω s + ω²), pre-warped at ω (exact gain and
    /// phase at ω), sample time `ts`.
    pub fn tustin(n: [f64; 3], omega: f64, zeta: f64, ts: f64) -> Self {
        let k = omega / (omega * ts / 2.0).tan();
        let (d2, d1, d0) = (1.0, 2.0 * zeta * omega, omega * omega);
        let den = d2 * k * k + d1 * k + d0;
        let [n2, n1, n0] = n;
        Biquad {
            b: [
                (n2 * k * k + n1 * k + n0) / den,
                (2.0 * n0 - 2.0 * n2 * k * k) / den,
                (n2 * k * k - n1 * k + n0) / den,
            ],
            a: [(2.0 * d0 - 2.0 * d2 * k * k) / den, (d2 * k * k - d1 * k + d0) / den],
            x: [0.0; 2],
            y: [0.0; 2],
        }
    }
    /// Unit band-pass 2ζω s/(s² + 2ζω s + ω²) (gain 1, phase 0 at ω).
    pub fn band_pass(omega: f64, zeta: f64, ts: f64) -> Self {
        Self::tustin([0.0, 2.0 * zeta * omega, 0.0], omega, zeta, ts)
    }
    /// Unit low-pass ω²/(s² + 2ζω s + ω²) (gain 1 at DC, phase −90° at ω).
    pub fn low_pass(omega: f64, zeta: f64, ts: f64) -> Self {
        Self::tustin([0.0, 0.0, omega * omega], omega, zeta, ts)
    }
    /// H(z).
    pub fn response(&self, z: Complex<f64>) -> Complex<f64> {
        let zi = z.inv();
        (zi * zi * self.b[2] + zi * self.b[1] + self.b[0]) / (zi * zi * self.a[1] + zi * self.a[0] + 1.0)
    }
    /// Feeds x_k, returns y_k.
    pub fn update(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.b[1] * self.x[0] + self.b[2] * self.x[1]
            - self.a[0] * self.y[0]
            - self.a[1] * self.y[1];
        self.x = [x, self.x[0]];
        self.y = [y, self.y[0]];
        y
    }
}

impl MatchedBand {
    /// The design on a string context (module docs); None on the two-inertia model.
    pub fn design(spec: &BandSettings, ctx: &ControlContext, name: &str) -> Result<Option<Self>, ControlError> {
        let Some(st) = ctx.string else { return Ok(None) };
        let top = TopDrive::of_string(ctx).expect("a string context");
        let ts = ctx.sample_time;
        let w1 = spec.frequency.unwrap_or(1.0) * std::f64::consts::TAU * st.lowest_mode_hz;
        let half_wave = std::f64::consts::PI / st.travel_time;
        let m = spec.bands.unwrap_or(STRING_BANDS) as usize;
        let spread = spec.band_spread.unwrap_or(STRING_SPREAD);
        let omegas: Vec<f64> = (0..m).map(|i| w1 * (1.0 + spread * (i as f64 - 0.5 * (m - 1) as f64))).collect();
        let target = spec.target.unwrap_or(STRING_MATCH) * st.impedance;
        let k_high = spec.stiffness.unwrap_or(1.0) * top.inertia * half_wave;
        let ki = w1 * w1 * top.inertia;
        let zeta = spec.band_damping.unwrap_or(0.5);
        let bands: Vec<(Biquad, Biquad)> =
            omegas.iter().map(|&w| (Biquad::band_pass(w, zeta, ts), Biquad::low_pass(w, zeta, ts))).collect();
        // Σ_j α_j BP_j(z_i) + β_j LP_j(z_i) = K_need(z_i) − Ki·Ts/(z_i − 1) − K_h, real and
        // imaginary parts: 2m equations in 2m unknowns.
        let mut a = nalgebra::DMatrix::<f64>::zeros(2 * m, 2 * m);
        let mut rhs = nalgebra::DVector::<f64>::zeros(2 * m);
        for (i, &w) in omegas.iter().enumerate() {
            let z = Complex::new(0.0, w * ts).exp();
            let need = top.speed_gain_for(w, Complex::new(target, 0.0)) - (z - 1.0).inv() * (ki * ts) - k_high;
            rhs[2 * i] = need.re;
            rhs[2 * i + 1] = need.im;
            for (j, (bp, lp)) in bands.iter().enumerate() {
                let (hb, hl) = (bp.response(z), lp.response(z));
                a[(2 * i, 2 * j)] = hb.re;
                a[(2 * i + 1, 2 * j)] = hb.im;
                a[(2 * i, 2 * j + 1)] = hl.re;
                a[(2 * i + 1, 2 * j + 1)] = hl.im;
            }
        }
        let x = a.lu().solve(&rhs).filter(|x| x.iter().all(|v| v.is_finite())).ok_or_else(|| {
            ControlError::new(name, format!("the placement at {omegas:?} rad/s is singular: use fewer `bands`"))
        })?;
        let alpha = (0..m).map(|j| x[2 * j]).collect();
        let beta = (0..m).map(|j| x[2 * j + 1]).collect();
        Ok(Some(MatchedBand { k_high, ki, omegas, alpha, beta, target, top, bands }))
    }

    /// The proportional part of C(z) (without the integral, which the [`PidCore`] carries).
    pub fn proportional(&self, z: Complex<f64>) -> Complex<f64> {
        let mut c = Complex::new(self.k_high, 0.0);
        for (j, (bp, lp)) in self.bands.iter().enumerate() {
            c += bp.response(z) * self.alpha[j] + lp.response(z) * self.beta[j];
        }
        c
    }

    /// The proportional part of the command for the speed error `e`, N·m.
    pub fn step(&mut self, e: f64) -> f64 {
        let mut v = self.k_high * e;
        for (j, (bp, lp)) in self.bands.iter_mut().enumerate() {
            v += self.alpha[j] * bp.update(e) + self.beta[j] * lp.update(e);
        }
        v
    }
}

/// The transfer function of a [`PidCore`]'s output (N·m) to its error at `z`, limits off:
/// Kp + Ki·Ts/(z − 1) (forward-Euler integral, I_k holds the errors up to k − 1), the
/// derivative on the measurement left out (the callers have Kd = 0 or add it themselves).
pub fn pi_response(core: &PidCore, ts: f64, z: Complex<f64>) -> Complex<f64> {
    (z - 1.0).inv() * (core.ki * ts) + core.kp
}
