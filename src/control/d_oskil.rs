//! `d-oskil`: WOB as a second actuator, after D-OSKIL (Canudas-de-Wit, Rubio & Corchero,
//! "D-OSKIL: a new mechanism for controlling stick-slip oscillations in oil well
//! drillstrings", IEEE TCST 16(6), 2008): the bit friction torque is proportional to
//! the WOB and its velocity weakening is the source of the negative damping, so lower
//! the WOB when the (estimated) bit speed drops and restore it when the bit runs, while
//! an ordinary PI loop holds the surface speed.
//!
//! # Law
//! With Omega the speed reference, w_b^ the bit-speed estimate and Wob_0 the nominal WOB:
//! ```text
//! Wob_sp = clip( Wob_0 - K_w (Omega - w_b^),  Wob_min,  min(Wob_max, wob_ceiling·Wob_0) )
//! K_w    = wob_gain · Wob_0 / Omega                          (N per rad/s)
//! u      = PI(Omega - w_r)                                   (the `pid` core, [speed])
//! ```
//! so with `wob_gain = 1` a bit at rest asks for no WOB (the band's minimum) and a bit at
//! the reference for the nominal; above the reference the WOB may rise to the ceiling
//! (default 1: never above the nominal). The hoist's lag and rate limit are the
//! scenario's (`[actuators.wob]`); the set-point is what is commanded.
//!
//! # Bit-speed observer
//! The steady-state Kalman filter of the MPC ([`super::mpc::estimator`]) on the nominal
//! model from surface speed and surface torque, with the WOB's effect on the bit
//! friction as a known input (beta = f_b(Omega)/Wob_0, the nominal bit law at the
//! reference, see [`super::mpc::model`]; the model carries the tangents of the nominal
//! slip laws at the reference) and integrating rotary- and bit-side disturbances for the
//! rest; with `use_bit_speed` the downhole sensor is a third channel (plus its bias), its
//! delay (from the context) handled by state augmentation.
//!
//! Needs a speed reference and `[actuators.wob]` (and the downhole sensor when
//! `use_bit_speed`).

use serde::Deserialize;

use super::mpc::estimator::Estimator;
use super::mpc::model::{PredictionModel, WB};
use super::mpc::{noise_model, EstimatorSpec};
use super::common::{slip_torque, speed_ref, PidCore};
use super::pid::PidSpec;
use super::{Command, ControlContext, ControlError, Design, Law, Measurement, Requirements, Tick};
use crate::error::ParamError;

/// `kind = "d-oskil"`. All fields optional; defaults in brackets.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DOskilSpec {
    /// WOB gain relative to Wob_0/Omega (dimensionless, >= 0) [1].
    pub wob_gain: f64,
    /// Highest WOB set-point as a multiple of the nominal (>= 1) [1].
    pub wob_ceiling: f64,
    /// Use the downhole bit-speed sensor in the observer [false].
    pub use_bit_speed: bool,
    /// The surface-speed PI loop (the `pid` fields) [bandwidth = 1].
    pub speed: PidSpec,
    /// Observer noise levels (as the MPC's `[estimator]`).
    pub estimator: EstimatorSpec,
}

impl Default for DOskilSpec {
    fn default() -> Self {
        Self {
            wob_gain: 1.0,
            wob_ceiling: 1.0,
            use_bit_speed: false,
            speed: PidSpec { bandwidth: Some(1.0), ..PidSpec::default() },
            estimator: EstimatorSpec::default(),
        }
    }
}

impl DOskilSpec {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ParamError> {
        ParamError::check("wob_gain", self.wob_gain, self.wob_gain >= 0.0, "must be finite and >= 0")?;
        ParamError::check("wob_ceiling", self.wob_ceiling, self.wob_ceiling >= 1.0, "must be finite and >= 1")?;
        self.speed.validate().map_err(|e| ParamError { key: format!("speed.{}", e.key), ..e })?;
        let e = &self.estimator;
        for (key, v) in [
            ("estimator.speed_noise", e.speed_noise),
            ("estimator.torque_noise", e.torque_noise),
            ("estimator.bit_speed_noise", e.bit_speed_noise),
            ("estimator.disturbance_rate", e.disturbance_rate),
        ] {
            ParamError::check(key, v, v > 0.0, "must be finite and > 0")?;
        }
        // The MPC's string-only noise level: d-oskil's observer does not use it.
        let stn = e.string_torque_noise;
        let unused = stn == EstimatorSpec::default().string_torque_noise;
        ParamError::check("estimator.string_torque_noise", stn, unused, "is an MPC setting; d-oskil does not use it")?;
        let p = e.process_torque;
        ParamError::check("estimator.process_torque", p, p >= 0.0, "must be finite and >= 0")
    }

    /// Speed reference and the WOB actuator; the bit-speed sensor when `use_bit_speed`.
    pub fn requires(&self) -> Requirements {
        Requirements { bit_speed: self.use_bit_speed, speed_ref: true, wob_actuator: true }
    }

    /// The WOB set-point of the law for bit-speed estimate `w_b`, reference `omega`,
    /// nominal WOB `wob0` and band `(lo, hi)`, N.
    pub fn wob_setpoint(&self, w_b: f64, omega: f64, wob0: f64, band: (f64, f64)) -> f64 {
        let hi = band.1.min(self.wob_ceiling * wob0).max(band.0);
        if !(w_b.is_finite() && omega > 0.0) {
            return wob0.clamp(band.0, hi);
        }
        let kw = self.wob_gain * wob0 / omega;
        (wob0 - kw * (omega - w_b)).clamp(band.0, hi)
    }
}

/// The D-OSKIL controller.
pub type DOskil = Law<DOskilLoop>;

/// The state of [`DOskil`]: the speed loop, the observer and its model.
pub struct DOskilLoop {
    ctx: ControlContext,
    core: PidCore,
    model: PredictionModel,
    estimator: Estimator,
    y: [f64; 3],
    last_estimate: f64,
}

impl DOskil {
    /// The bit-speed estimate of the last update, rad/s (NaN before the first).
    pub fn bit_speed_estimate(&self) -> f64 {
        self.state().map_or(f64::NAN, |s| s.last_estimate)
    }

    /// The observer (after reset).
    pub fn estimator(&self) -> Option<&Estimator> {
        self.state().map(|s| &s.estimator)
    }
}

impl Design for DOskilLoop {
    type Spec = DOskilSpec;

    fn design(spec: &DOskilSpec, ctx: &ControlContext, name: &str) -> Result<Self, ControlError> {
        let r = ctx.speed_ref.filter(|r| *r > 0.0).unwrap_or(1.0);
        let mut model = PredictionModel::from_context(ctx, r);
        if ctx.wob > 0.0 {
            let beta = model.bit.level / ctx.wob;
            model = model.with_wob_gain(beta);
        }
        let delay = spec.use_bit_speed.then(|| (ctx.bit_speed_delay.unwrap_or(0.0) / ctx.sample_time).round() as usize);
        let estimator = Estimator::new(&model, &noise_model(&spec.estimator, ctx), delay)
            .map_err(|m| ControlError::new(name, format!("observer: {m}")))?;
        let core = spec.speed.core(ctx);
        Ok(DOskilLoop { ctx: ctx.clone(), core, model, estimator, y: [0.0; 3], last_estimate: f64::NAN })
    }

    fn update(&mut self, spec: &DOskilSpec, tick: Tick, y: &Measurement) -> Command {
        let (ctx, core, model, est) = (&self.ctx, &mut self.core, &self.model, &mut self.estimator);
        let r = speed_ref(&tick, ctx);
        let k_m = ctx.plant.k_m;
        let u_prev = y.motor_torque / k_m;
        let v_prev = if y.wob.is_finite() { y.wob - ctx.wob } else { 0.0 };
        // Observer.
        self.y[0] = y.surface_speed;
        self.y[1] = y.surface_torque;
        let ny = est.outputs();
        if ny == 3 {
            self.y[2] = y.bit_speed.unwrap_or(y.surface_speed);
        }
        let finite = self.y[..ny].iter().all(|v| v.is_finite()) && u_prev.is_finite();
        if est.is_initialised() {
            if finite {
                est.update_wob(u_prev, v_prev, &self.y[..ny]);
            } else if u_prev.is_finite() {
                est.predict_wob(u_prev, v_prev);
            }
        } else if finite {
            est.initialise(model, &self.y[..ny], u_prev);
        }
        let w_b = if est.is_initialised() { est.state()[WB] } else { y.surface_speed };
        self.last_estimate = w_b;
        // WOB law.
        let band = ctx.wob_actuator.map(|a| (a.min, a.max)).unwrap_or((ctx.wob, ctx.wob));
        let wob = spec.wob_setpoint(w_b, r, ctx.wob, band);
        // Surface-speed PI with the slip-torque feed-forward at the commanded WOB (the
        // bit's Coulomb level scales with the WOB).
        let ff = if spec.speed.feed_forward.unwrap_or(true) {
            slip_torque(ctx, r) + (wob - ctx.wob) * model.wob_gain * r.signum()
        } else {
            0.0
        };
        let u_applied = if u_prev.is_finite() { u_prev } else { 0.0 };
        let w = if y.surface_speed.is_finite() { y.surface_speed } else { r };
        let u = core.step(r - w, w, ff, u_applied);
        let u = if u.is_finite() { u } else { u_applied };
        Command { u, wob: Some(if wob.is_finite() { wob } else { ctx.wob }) }
    }
}

// Registration (see `control/registry.rs`; the kind's line is in `control/mod.rs`).
super::registry::register!(DOskilSpec => DOskil, "d-oskil", "", |s| s.requires());
