//! The top drive's own fast inner loop as part of the plant (issue 19): a decorator
//! [`DriveLoop`] over any [`PlantSolver`] that sub-steps the wrapped solver at the drive's
//! sample time h (default 2 ms; real VFD speed/torque loops run at 1-10 ms) and sets the
//! motor torque at every sub-step. The supervisory controller (sampled at Ts, an integer
//! multiple of h) and the closed loop are unchanged: the supervisory command k_m·u is the
//! drive's torque reference T_ref, and the plant the supervisor sees is the top drive made
//! light and damped by the drive.
//!
//! # The law
//! The top drive (node 0) obeys J_r·ω̇ = T_m − τ_p − c_r·ω − f_r(ω), τ_p the torque in the
//! top of the pipe. The drive wants the apparent top
//! ```text
//! J_v·ω̇ = T_ref − Z_d·ω − τ_p − c_r·ω          (J_v < J_r: inertia taken out, Z_d: a damper)
//! ```
//! Eliminating ω̇ between the two (and leaving f_r out: the drive does not know it) gives
//! ```text
//! T_m = (J_r/J_v)·(T_ref − Z_d·ω) − (J_c/J_v)·(τ_p + c_r·ω),   J_c = J_r − J_v,
//! ```
//! clamped to the drive's torque range [k_m·u_min, k_m·u_max] (the `[plant]` rating) and
//! held over each sub-step (zero-order hold). ω and τ_p are read at the sub-step instant:
//! the drive's encoder and the torque in the top of the pipe (a torque sub, or the motor
//! current with the drive's own inertia identified at commissioning); both exact (no
//! sensor noise in the drive). The rotary friction appears scaled by J_v/J_r in the
//! apparent top: J_v·ω̇ = T_ref − (Z_d + c_r)·ω − τ_p − (J_v/J_r)·f_r(ω).
//!
//! Why the pipe torque and not a filtered acceleration: positive acceleration feedback
//! T_m = T_ref + J_c·(ω_k − ω_{k−1})/h gives, with the interval-mean acceleration
//! (T_m,k−1 − τ̄_p − c_r ω̄)/J_r, the recursion T_m,k = (J_c/J_r)·T_m,k−1 + …: a pole at
//! z = J_c/J_r = 1 − J_v/J_r, i.e. a lag of h·J_c/J_v (134 ms for J_r = 2,029, J_v = 30,
//! h = 2 ms) in the compensation, which then takes the inertia out only below ~1 Hz and
//! is active (negative real impedance) above. The pipe-torque form is algebraic: its only
//! lag is the hold, about h/2, whose residual negative resistance is about
//! J_v·ω²·h/2 (30 N·m·s/rad at 5 Hz for J_v = 30, h = 2 ms, against c_r + Z_d ≥ Z; checked
//! in tests/drive_loop.rs).
//!
//! # Energy
//! The wrapped solver integrates the input work ∫T_m·ω_r dt with the motor torque the drive
//! applies (it sees each sub-step's T_m as its held input), so the energy balance and the
//! `energy` metric are the motor's true work. The trace's `u` column and the
//! measurement's `motor_torque` stay the supervisory command (the torque reference); the
//! trace's `t_m` is the motor torque applied from each row on, and `torque_rms`,
//! `torque_std`, `torque_peak` are the motor's over the sub-steps: the loop integrates
//! ∫T_m dt and ∫T_m² dt over every interval the wrapped solver advanced (T_m is held over
//! it, so the sums are exact up to rounding) and keeps the peak between rows
//! ([`PlantSolver::motor_log`]).

use super::solver::{MotorLog, PlantSolver, SolverStats, Stop};
use crate::error::SimError;
use crate::plant::drillstring::ix;
use crate::plant::{HeldInput, Modes, NY};

/// Default inner sample time h, s.
pub const DEFAULT_SAMPLE_TIME: f64 = 0.002;
/// Default apparent inertia J_v as a fraction of the top drive's J_r.
pub const DEFAULT_INERTIA_FRACTION: f64 = 0.015;

/// The resolved settings of the drive's inner loop (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveSettings {
    /// Inner sample time h, s (> 0; the supervisory Ts is an integer multiple).
    pub sample_time: f64,
    /// The top drive's true inertia J_r (node 0's own inertia, without pipe), kg·m².
    pub inertia: f64,
    /// Apparent inertia J_v the loop leaves, kg·m² (0 < J_v <= J_r).
    pub apparent_inertia: f64,
    /// Damper Z_d the loop adds, N·m·s/rad (>= 0).
    pub damping: f64,
    /// The top drive's viscous loss c_r the loop compensates in the inertia part, N·m·s/rad.
    pub loss: f64,
    /// Motor torque range (T_min, T_max), N·m.
    pub torque_range: (f64, f64),
}

impl DriveSettings {
    /// The motor torque for the reference `t_ref`, top speed `w` and pipe torque `tau_p`.
    #[inline]
    pub fn motor_torque(&self, t_ref: f64, w: f64, tau_p: f64) -> f64 {
        let (j_r, j_v) = (self.inertia, self.apparent_inertia);
        let t = (j_r / j_v) * (t_ref - self.damping * w) - ((j_r - j_v) / j_v) * (tau_p + self.loss * w);
        t.clamp(self.torque_range.0, self.torque_range.1)
    }
}

/// The wrapped solver with the drive's inner loop (module docs).
#[derive(Debug, Clone)]
pub struct DriveLoop<S> {
    inner: S,
    d: DriveSettings,
    /// The supervisory held input (its t_m is the torque reference); None before reset.
    reference: Option<HeldInput>,
    /// Motor torque applied since the last sub-step, N·m.
    t_m: f64,
    /// Index of the next sub-step: t_j = j·h.
    next: u64,
    /// ∫ T_m dt since the reset, N·m·s.
    integral: f64,
    /// ∫ T_m² dt since the reset, N²·m²·s.
    square_integral: f64,
    /// max |T_m| applied for a positive time since the last [`PlantSolver::motor_log`], N·m.
    peak: f64,
}

impl<S: PlantSolver> DriveLoop<S> {
    /// `inner` with the inner loop `d`.
    pub fn new(inner: S, d: DriveSettings) -> Self {
        DriveLoop { inner, d, reference: None, t_m: 0.0, next: 0, integral: 0.0, square_integral: 0.0, peak: 0.0 }
    }

    /// The motor torque applied now, N·m.
    pub fn motor_torque(&self) -> f64 {
        self.t_m
    }

    /// The motor torque applied from now on, N·m: the torque of the sub-step at the current
    /// time when it is still to be taken (it is taken at the next advance, with the
    /// reference in force then: this is its value for the reference in force now), else
    /// the torque held since the last sub-step.
    pub fn torque_from_now(&self) -> f64 {
        let t = self.inner.time();
        match self.reference {
            Some(r) if self.grid(self.next) <= t + 1e-9 * self.d.sample_time => {
                self.d.motor_torque(r.t_m, self.inner.state()[ix::W_R], self.inner.surface_torque())
            }
            _ => self.t_m,
        }
    }

    fn grid(&self, j: u64) -> f64 {
        j as f64 * self.d.sample_time
    }

    /// Sets the motor torque from the current state; true when the modes changed.
    fn update(&mut self) -> bool {
        let Some(reference) = self.reference else { return false };
        let w = self.inner.state()[ix::W_R];
        self.t_m = self.d.motor_torque(reference.t_m, w, self.inner.surface_torque());
        self.inner.set_input(HeldInput { t_m: self.t_m, ..reference })
    }
}

impl<S: PlantSolver> PlantSolver for DriveLoop<S> {
    fn reset(&mut self, t0: f64, t_end: f64, y0: [f64; NY], input: HeldInput) -> Modes {
        self.reference = Some(input);
        (self.integral, self.square_integral, self.peak) = (0.0, 0.0, 0.0);
        self.inner.reset(t0, t_end, y0, input);
        self.update();
        // The sub-step at t0 (when on the grid) is taken again at the first advance, with
        // the reference in force then (the first command).
        self.next = (t0 / self.d.sample_time - 1e-9).ceil().max(0.0) as u64;
        self.inner.modes()
    }

    fn set_input(&mut self, input: HeldInput) -> bool {
        // The new reference acts from the next sub-step (the drive's own grid); friction
        // and WOB changes act now.
        self.reference = Some(input);
        self.inner.set_input(HeldInput { t_m: self.t_m, ..input })
    }

    fn advance(&mut self, t_stop: f64) -> Result<Stop, SimError> {
        let tol = 1e-9 * self.d.sample_time;
        loop {
            let t = self.inner.time();
            if t >= t_stop - tol {
                // A sub-step instant at t_stop is taken at the next call, after the caller
                // has set the reference of that instant.
                return Ok(Stop::Reached);
            }
            if self.grid(self.next) <= t + tol {
                let before = self.inner.modes();
                let changed = self.update();
                while self.grid(self.next) <= t + tol {
                    self.next += 1;
                }
                if changed {
                    return Ok(Stop::Event { t, before, after: self.inner.modes() });
                }
            }
            let target = self.grid(self.next);
            let target = if target >= t_stop - tol { t_stop } else { target };
            let stop = self.inner.advance(target);
            let dt = self.inner.time() - t;
            if dt > 0.0 {
                self.integral += self.t_m * dt;
                self.square_integral += self.t_m * self.t_m * dt;
                self.peak = self.peak.max(self.t_m.abs());
            }
            match stop? {
                Stop::Reached => continue,
                s => return Ok(s),
            }
        }
    }

    fn time(&self) -> f64 {
        self.inner.time()
    }
    fn state(&self) -> [f64; NY] {
        self.inner.state()
    }
    fn modes(&self) -> Modes {
        self.inner.modes()
    }
    fn stats(&self) -> SolverStats {
        self.inner.stats()
    }
    fn input(&self) -> HeldInput {
        HeldInput { t_m: self.t_m, ..self.inner.input() }
    }
    fn surface_torque(&self) -> f64 {
        self.inner.surface_torque()
    }
    fn stored_energy(&self) -> f64 {
        self.inner.stored_energy()
    }
    fn string_node_speeds(&self) -> Option<&[f64]> {
        self.inner.string_node_speeds()
    }
    fn motor_log(&mut self) -> Option<MotorLog> {
        // The integrals and the peak of the torques applied, with the torque from now on.
        let log = MotorLog {
            t_m: self.torque_from_now(),
            integral: self.integral,
            square_integral: self.square_integral,
            peak: self.peak,
        };
        self.peak = 0.0;
        Some(log)
    }
}
