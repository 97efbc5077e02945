//! `pid`: PID control of the rotary (surface) speed on the [`PidCore`] of
//! [`super::common`] (the building blocks the other classical laws reuse).
//!
//! # Control law
//! With e = Ω − ω_r (Ω = `tick.speed_ref`, ω_r = measured surface speed):
//!
//! ```text
//! v   = T_ff + Kp·e + I − Kd·d          (torque, N·m)
//! d   = filtered dω_r/dt                (derivative on measurement: no kick on Ω steps)
//! u   = sat(v / k_m)                    (rate limit du_max·Ts around the applied u, then u_range)
//! I  += Ts·( Ki·e + (k_m·u − v)/T_t )   (integral with back-calculation anti-windup)
//! ```
//! T_ff (optional) is the torque that holds the slip equilibrium (12) of the nominal
//! plant at Ω: T_ff = (c_r + c_b)·Ω + T_c,r + T_c,b (both ends slipping forward, the
//! string twisted by (T_c,b + c_b·Ω)/k). The saturation mirrors the loop's actuator
//! model exactly (rate limit against the previously *applied* input, read from
//! `motor_torque`, then the range), so the back-calculation sees what the plant got.
//!
//! Signals: surface speed, motor torque (to know the applied input). Needs a speed
//! reference.
//!
//! # Discretisation (sample time Ts)
//! - Integral: forward Euler, updated after the output is formed (I_k is used at k).
//! - Derivative: first-order filtered derivative D(s) = s/(1 + T_f s), pole matched
//!   (z-pole a = exp(−Ts/T_f)) and gain fixed so a ramp of slope r gives exactly r in
//!   steady state: d_k = a·d_{k−1} + (1 − a)·(ω_k − ω_{k−1})/Ts. A unit step in ω gives
//!   d = (1 − a)/Ts at the step and then decays by a per sample.
//!
//! # Default tuning from the nominal plant
//! ω_t = sqrt(k (J_r + J_b)/(J_r J_b)) is the torsional (free-free) frequency and
//! J = J_r + J_b the rigid-body inertia. With ω_c = `bandwidth`·ω_t:
//! Kp = ω_c·J, Ki = Kp·ω_c/4 (T_i = 4/ω_c), Kd = `derivative`·Kp/ω_c,
//! T_f = max(T_d/10, Ts) with T_d = Kd/Kp, T_t = T_i/2. A large bandwidth (≫ 1,
//! `controllers/pid-stiff.toml`) makes the table a fixed-speed end that reflects the
//! torsional wave back to the bit: stick-slip persists. A small one (≪ 1,
//! `controllers/pid-soft.toml`) only regulates the mean speed.

use serde::Deserialize;

use super::common::{check_opt, feed_forward, speed_ref, PidCore, PlantScales};
use super::{Command, ControlContext, ControlError, Design, Law, Measurement, Tick};
use crate::error::ParamError;

/// `kind = "pid"`. Every field is optional; absent gains are derived from the
/// nominal plant (module docs).
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PidSpec {
    /// Closed-loop bandwidth ω_c as a multiple of the torsional frequency ω_t
    /// (dimensionless, > 0). Default 5. Used for every gain not given explicitly.
    pub bandwidth: Option<f64>,
    /// Proportional gain Kp, N·m·s/rad (>= 0). Default ω_c·(J_r + J_b).
    pub kp: Option<f64>,
    /// Integral gain Ki, N·m/rad (>= 0). Default Kp·ω_c/4.
    pub ki: Option<f64>,
    /// Derivative gain Kd, N·m·s²/rad (>= 0), on the measured speed. Default
    /// `derivative`·Kp/ω_c.
    pub kd: Option<f64>,
    /// Derivative time relative to 1/ω_c (dimensionless, >= 0), used when `kd` is
    /// absent. Default 0.1.
    pub derivative: Option<f64>,
    /// Derivative filter time constant T_f, s (> 0). Default max(T_d/10, Ts).
    pub filter_time: Option<f64>,
    /// Back-calculation anti-windup on (default true).
    pub anti_windup: Option<bool>,
    /// Anti-windup tracking time T_t, s (> 0). Default T_i/2 = Kp/(2 Ki).
    pub tracking_time: Option<f64>,
    /// Add the nominal slip-equilibrium torque (c_r + c_b)·Ω + T_c,r + T_c,b
    /// (default true).
    pub feed_forward: Option<bool>,
    /// Set-point filter time constant tau, s (> 0): the speed reference passes a
    /// first-order lag r_f' = (r - r_f)/tau (discretised exactly at Ts, started at the
    /// measured surface speed of the first sample), as the field top drive of the
    /// Aarsnes-Shor open code (tau = 1 s). Default none (the reference unfiltered).
    pub setpoint_filter: Option<f64>,
}

impl PidSpec {
    /// Gains finite and >= 0; bandwidth, filter and tracking times finite and > 0.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_opt("bandwidth", self.bandwidth, true)?;
        check_opt("kp", self.kp, false)?;
        check_opt("ki", self.ki, false)?;
        check_opt("kd", self.kd, false)?;
        check_opt("derivative", self.derivative, false)?;
        check_opt("filter_time", self.filter_time, true)?;
        check_opt("tracking_time", self.tracking_time, true)?;
        check_opt("setpoint_filter", self.setpoint_filter, true)?;
        Ok(())
    }

    /// The PID core these settings give on the nominal plant of `ctx`.
    pub fn core(&self, ctx: &ControlContext) -> PidCore {
        let s = PlantScales::of(ctx);
        let wc = self.bandwidth.unwrap_or(5.0) * s.omega_t;
        let kp = self.kp.unwrap_or(wc * s.j_total);
        let ki = self.ki.unwrap_or(kp * wc / 4.0);
        let kd = self.kd.unwrap_or(self.derivative.unwrap_or(0.1) * kp / wc);
        let td = if kp > 0.0 { kd / kp } else { 0.0 };
        let tf = self.filter_time.unwrap_or((td / 10.0).max(ctx.sample_time));
        let tt = if self.anti_windup.unwrap_or(true) {
            Some(self.tracking_time.unwrap_or(if ki > 0.0 && kp > 0.0 { 0.5 * kp / ki } else { ctx.sample_time }))
        } else {
            None
        };
        PidCore::new(ctx, kp, ki, kd, tf, tt)
    }
}

/// PID speed controller: the [`PidCore`] of the spec with the slip-torque feed-forward.
pub type Pid = Law<PidLoop>;

/// The state of [`Pid`].
#[derive(Debug, Clone)]
pub struct PidLoop {
    /// The core in use.
    pub core: PidCore,
    ctx: ControlContext,
    /// Filtered set-point (with `setpoint_filter`), rad/s; None before the first sample.
    r_f: Option<f64>,
}

impl Design for PidLoop {
    type Spec = PidSpec;
    fn design(spec: &PidSpec, ctx: &ControlContext, _name: &str) -> Result<Self, ControlError> {
        Ok(PidLoop { core: spec.core(ctx), ctx: ctx.clone(), r_f: None })
    }
    fn update(&mut self, spec: &PidSpec, tick: Tick, y: &Measurement) -> Command {
        let mut r = speed_ref(&tick, &self.ctx);
        if let Some(tau) = spec.setpoint_filter {
            let a = 1.0 - (-self.ctx.sample_time / tau).exp();
            let rf = self.r_f.get_or_insert(y.surface_speed);
            *rf += a * (r - *rf);
            r = *rf;
        }
        let ff = feed_forward(&self.ctx, spec.feed_forward, r);
        Command::torque(self.core.step(r - y.surface_speed, y.surface_speed, ff, y.motor_torque / self.ctx.plant.k_m))
    }
}

// Registration (see `control/registry.rs`; the kind's line is in `control/mod.rs`).
super::registry::register!(PidSpec => Pid, "pid", "", |_| super::Requirements::SPEED_REF);
