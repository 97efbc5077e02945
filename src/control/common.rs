//! The building blocks the classical speed loops share (`pid`, `soft-torque`,
//! `soft-speed`, `z-torque`, `d-oskil`): the nominal plant's scales ([`PlantScales`]),
//! the slip-equilibrium torque (12) ([`slip_torque`]), the filtered derivative and the
//! discrete PID core with back-calculation anti-windup ([`PidCore`]; law and
//! discretisation in the docs of [`super::pid`]), and the checks of optional settings.

use super::{ControlContext, Tick};
use crate::error::ParamError;

/// Plant quantities every default tuning rule is scaled by (nominal plant).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantScales {
    /// Torsional (free-free) frequency ω_t = sqrt(k (J_r + J_b)/(J_r J_b)), rad/s.
    pub omega_t: f64,
    /// Pendulum frequency ω_p = sqrt(k/J_b) (bit on the string, table held), rad/s.
    pub omega_p: f64,
    /// Characteristic impedance of the lumped string ζ = sqrt(k·J_b), N·m·s/rad.
    pub impedance: f64,
    /// Rigid-body inertia J_r + J_b, kg·m².
    pub j_total: f64,
}

impl PlantScales {
    /// Scales of the nominal plant in `ctx`.
    pub fn of(ctx: &ControlContext) -> Self {
        let p = &ctx.plant;
        Self {
            omega_t: p.torsional_frequency(),
            omega_p: p.pendulum_frequency(),
            impedance: (p.k * p.j_b).sqrt(),
            j_total: p.j_r + p.j_b,
        }
    }
}

/// The stiff speed PI of `soft-torque` and `z-torque` (and the `pid` default):
/// ω_c = `bandwidth`·ω_t, Kp = ω_c (J_r + J_b), Ki = Kp ω_c/4 unless given, no derivative,
/// back-calculation with T_t = T_i/2 = Kp/(2 Ki) (Ts when a gain is 0).
pub(crate) fn stiff_pi(ctx: &ControlContext, bandwidth: f64, kp: Option<f64>, ki: Option<f64>) -> PidCore {
    let s = PlantScales::of(ctx);
    let wc = bandwidth * s.omega_t;
    let kp = kp.unwrap_or(wc * s.j_total);
    let ki = ki.unwrap_or(kp * wc / 4.0);
    let tt = if ki > 0.0 && kp > 0.0 { 0.5 * kp / ki } else { ctx.sample_time };
    PidCore::new(ctx, kp, ki, 0.0, ctx.sample_time, Some(tt))
}

/// The speed reference in force: the tick's, else the context's, else 0 (rad/s).
pub(crate) fn speed_ref(tick: &Tick, ctx: &ControlContext) -> f64 {
    tick.speed_ref.or(ctx.speed_ref).unwrap_or(0.0)
}

/// [`slip_torque`] at `omega` when `feed_forward` (default true) is on, else 0 (N·m).
pub(crate) fn feed_forward(ctx: &ControlContext, feed_forward: Option<bool>, omega: f64) -> f64 {
    if feed_forward.unwrap_or(true) {
        slip_torque(ctx, omega)
    } else {
        0.0
    }
}

/// Motor torque (N·m) that holds the nominal slip equilibrium (12) at surface speed
/// `omega`: (c_r + c_b)·Ω + sign(Ω)·(T_c,r + T_c,b).
pub fn slip_torque(ctx: &ControlContext, omega: f64) -> f64 {
    let p = &ctx.plant;
    let coulomb = ctx.rotary_friction.1 + ctx.bit_friction.1;
    (p.c_r + p.c_b) * omega
        + if omega > 0.0 {
            coulomb
        } else if omega < 0.0 {
            -coulomb
        } else {
            0.0
        }
}

/// First-order filtered derivative s/(1 + T_f s), pole-matched and ramp-exact:
/// d_k = a·d_{k−1} + (1 − a)·(x_k − x_{k−1})/Ts, a = exp(−Ts/T_f).
/// The first sample only stores x (d = 0).
#[derive(Debug, Clone, PartialEq)]
pub struct FilteredDerivative {
    a: f64,
    ts: f64,
    prev: Option<f64>,
    d: f64,
}

impl FilteredDerivative {
    /// Filter for sample time `ts` (s) and filter time constant `tf` (s, >= 0; 0 gives
    /// the plain difference (x_k − x_{k−1})/Ts).
    pub fn new(ts: f64, tf: f64) -> Self {
        Self { a: (-ts / tf).exp(), ts, prev: None, d: 0.0 }
    }
    /// Feeds x_k, returns d_k.
    pub fn update(&mut self, x: f64) -> f64 {
        if let Some(p) = self.prev {
            self.d = self.a * self.d + (1.0 - self.a) * (x - p) / self.ts;
        }
        self.prev = Some(x);
        self.d
    }
}

/// The discrete PID core shared by the speed loops of `pid`, `soft-torque`,
/// `soft-speed` and `z-torque` (law and discretisation in the module docs).
/// Gains are in torque units (N·m per rad/s, ...); the output is the input u.
#[derive(Debug, Clone, PartialEq)]
pub struct PidCore {
    /// Proportional gain Kp, N·m·s/rad.
    pub kp: f64,
    /// Integral gain Ki, N·m/rad.
    pub ki: f64,
    /// Derivative gain Kd, N·m·s²/rad (on the measurement).
    pub kd: f64,
    /// Back-calculation tracking time T_t, s; None disables anti-windup.
    pub tracking_time: Option<f64>,
    ts: f64,
    k_m: f64,
    u_range: (f64, f64),
    du_max: f64,
    integral: f64,
    deriv: FilteredDerivative,
}

impl PidCore {
    /// A core for the loop described by `ctx` (Ts, k_m, actuator limits); `tf` is
    /// the derivative filter time constant, s.
    pub fn new(ctx: &ControlContext, kp: f64, ki: f64, kd: f64, tf: f64, tracking_time: Option<f64>) -> Self {
        Self {
            kp,
            ki,
            kd,
            tracking_time,
            ts: ctx.sample_time,
            k_m: ctx.plant.k_m,
            u_range: ctx.u_range,
            du_max: ctx.du_max,
            integral: 0.0,
            deriv: FilteredDerivative::new(ctx.sample_time, tf),
        }
    }

    /// One sample: error `e` (rad/s), measured speed `w` (for the derivative), extra
    /// torque `extra` added to v (feed-forward, compensations; N·m), and the input
    /// applied during the last interval `u_applied` (for the rate limit). Returns u.
    pub fn step(&mut self, e: f64, w: f64, extra: f64, u_applied: f64) -> f64 {
        let d = if self.kd != 0.0 { self.deriv.update(w) } else { 0.0 };
        let v = extra + self.kp * e + self.integral - self.kd * d;
        let mut u = v / self.k_m;
        if self.du_max.is_finite() {
            let du = self.du_max * self.ts;
            u = u.clamp(u_applied - du, u_applied + du);
        }
        u = u.clamp(self.u_range.0, self.u_range.1);
        let track = match self.tracking_time {
            Some(tt) => (self.k_m * u - v) / tt,
            None => 0.0,
        };
        self.integral += self.ts * (self.ki * e + track);
        u
    }
}

/// Checks an optional field: finite and (>= 0, or > 0 when `positive`).
pub(crate) fn check_opt(key: &str, v: Option<f64>, positive: bool) -> Result<(), ParamError> {
    match v {
        None => Ok(()),
        Some(x) if positive => ParamError::check(key, x, x > 0.0, "must be finite and > 0"),
        Some(x) => ParamError::check(key, x, x >= 0.0, "must be finite and >= 0"),
    }
}

/// Checks an optional fraction: finite, >= 0 and < 1 (or <= 1 when `closed`); `of` names
/// the quantity it is a fraction of (for the message).
pub(crate) fn check_fraction(key: &str, v: Option<f64>, closed: bool, of: &str) -> Result<(), ParamError> {
    match v {
        Some(x) if closed => {
            ParamError::check(key, x, (0.0..=1.0).contains(&x), &format!("must be in [0, 1] (fraction of {of})"))
        }
        Some(x) => ParamError::check(key, x, (0.0..1.0).contains(&x), &format!("must be in [0, 1) (fraction of {of})")),
        None => Ok(()),
    }
}
