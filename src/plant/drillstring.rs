//! The 2-DOF drillstring model (4) with the external torques (6), in the exact
//! (D_v -> 0) stick/slip formulation.
//!
//! State x = (phi_r, w_r, phi_b, w_b) in rad, rad/s. The integrated vector adds three
//! energy quadratures so that the energy balance can be closed to solver accuracy:
//! `y = (phi_r, w_r, phi_b, w_b, E_in, E_visc, E_fric)`, with
//! E_in' = T_m w_r, E_visc' = c (w_r - w_b)² + c_r w_r² + c_b w_b²,
//! E_fric' = T_f,r w_r + T_f,b w_b (J). Then
//! E_in = Δ(½J_r w_r² + ½J_b w_b² + ½k(phi_r - phi_b)²) + E_visc + E_fric.

use super::friction::Friction;
use super::params::PlantParams;

/// Number of integrated components (4 states + 3 energy quadratures).
pub const NY: usize = 7;

/// Indices into the integrated vector.
pub mod ix {
    /// Rotary-table angle phi_r, rad.
    pub const PHI_R: usize = 0;
    /// Rotary-table speed w_r, rad/s.
    pub const W_R: usize = 1;
    /// Bit angle phi_b, rad.
    pub const PHI_B: usize = 2;
    /// Bit speed w_b, rad/s.
    pub const W_B: usize = 3;
    /// Input work ∫ T_m w_r dt, J.
    pub const E_IN: usize = 4;
    /// Viscous dissipation, J.
    pub const E_VISC: usize = 5;
    /// Dry-friction dissipation, J.
    pub const E_FRIC: usize = 6;
}

/// Motion mode of one inertia.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Slipping with w > 0.
    Forward,
    /// Slipping with w < 0.
    Backward,
    /// Stuck: w = 0 exactly, friction balances the external torque.
    Stuck,
}

impl Mode {
    /// Direction of slip: +1, -1, or 0 when stuck.
    #[inline(always)]
    pub fn sign(self) -> f64 {
        match self {
            Mode::Forward => 1.0,
            Mode::Backward => -1.0,
            Mode::Stuck => 0.0,
        }
    }
    /// The mode consistent with speed `w`, external torque `t_e` and static limit `t_s`,
    /// given the previous mode: a slipping inertia keeps its direction while w != 0; at
    /// w = 0 a stuck (or new) inertia stays stuck until |T_e| exceeds T_s and then slips
    /// towards T_e; a slipping inertia at exactly w = 0 (start of a slip) keeps slipping.
    pub fn consistent(w: f64, t_e: f64, t_s: f64, prev: Option<Mode>) -> Mode {
        if w != 0.0 {
            return Mode::slip_towards(w);
        }
        match prev {
            Some(Mode::Stuck) | None => Mode::at_rest(t_e, t_s),
            Some(m) => m,
        }
    }

    /// The mode of an inertia at w = 0 under external torque `t_e` with static limit
    /// `t_s`: stuck while |T_e| <= T_s, else slipping towards T_e (also the rule at a
    /// zero-speed event of a slipping inertia: stick, or reverse).
    pub fn at_rest(t_e: f64, t_s: f64) -> Mode {
        if t_e.abs() <= t_s {
            Mode::Stuck
        } else {
            Mode::slip_towards(t_e)
        }
    }
    /// The mode under the literal Karnopp band (5)/(7) of the fixed-step solvers, from speed
    /// `w` and external torque `t_e`: stuck when |w| < D_v and |T_e| <= T_s, else slipping
    /// in the direction of w (or of T_e inside the band).
    pub fn karnopp(w: f64, t_e: f64, f: &Friction) -> Mode {
        if w.abs() < f.d_v {
            Mode::at_rest(t_e, f.t_s)
        } else {
            Mode::slip_towards(w)
        }
    }
    /// Integer code used in CSV output: 1 forward, -1 backward, 0 stuck.
    pub fn code(self) -> i8 {
        match self {
            Mode::Forward => 1,
            Mode::Backward => -1,
            Mode::Stuck => 0,
        }
    }
    /// Slip mode in the direction of `x` (Forward when x >= 0).
    pub fn slip_towards(x: f64) -> Mode {
        if x >= 0.0 {
            Mode::Forward
        } else {
            Mode::Backward
        }
    }
}

/// Modes of (rotary table, bit).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Modes {
    /// Rotary table.
    pub r: Mode,
    /// Bit.
    pub b: Mode,
}

/// Everything held constant between two discontinuities (samples, schedule steps):
/// motor torque and friction levels at both ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldInput {
    /// Motor torque T_m = k_m·u, N·m.
    pub t_m: f64,
    /// Rotary-table friction.
    pub rotary: Friction,
    /// Bit friction at the current weight on bit.
    pub bit: Friction,
}

/// The plant (4) for one held input: parameters plus resolved friction.
#[derive(Debug, Clone, Copy)]
pub struct Drillstring {
    /// Mechanical parameters.
    pub p: PlantParams,
    /// Held input.
    pub input: HeldInput,
}

impl Drillstring {
    /// External torques (T_e,r, T_e,b) of eq. (6), N·m:
    /// T_e,r = T_m - c(w_r - w_b) - k(phi_r - phi_b) - c_r w_r,
    /// T_e,b = c(w_r - w_b) + k(phi_r - phi_b) - c_b w_b.
    #[inline(always)]
    pub fn external_torques(&self, y: &[f64]) -> (f64, f64) {
        let p = &self.p;
        let s = p.c * (y[ix::W_R] - y[ix::W_B]) + p.k * (y[ix::PHI_R] - y[ix::PHI_B]);
        (self.input.t_m - s - p.c_r * y[ix::W_R], s - p.c_b * y[ix::W_B])
    }

    /// Torque transmitted by the string, k(phi_r - phi_b) + c(w_r - w_b), N·m
    /// (what a surface torque sub measures).
    #[inline]
    pub fn string_torque(p: &PlantParams, y: &[f64]) -> f64 {
        p.k * (y[ix::PHI_R] - y[ix::PHI_B]) + p.c * (y[ix::W_R] - y[ix::W_B])
    }

    /// Friction torques (T_f,r, T_f,b), N·m, in the given modes: slip law times the
    /// slip direction when slipping, the external torque when stuck.
    #[inline(always)]
    pub fn friction_torques(&self, modes: Modes, y: &[f64], te: (f64, f64)) -> (f64, f64) {
        let tf = |m: Mode, f: &Friction, w: f64, t_e: f64| match m {
            Mode::Stuck => t_e,
            _ => m.sign() * f.slip(w.abs()),
        };
        (tf(modes.r, &self.input.rotary, y[ix::W_R], te.0), tf(modes.b, &self.input.bit, y[ix::W_B], te.1))
    }

    /// Right-hand side of (4) in fixed modes, with the energy quadratures. A stuck
    /// inertia has w' = 0 (and w = 0 is held exactly by the solver).
    #[inline(always)]
    pub fn rhs(&self, modes: Modes, y: &[f64; NY], dy: &mut [f64; NY]) {
        let te = self.external_torques(y);
        let (fr, fb) = self.friction_torques(modes, y, te);
        self.derivatives(y, te, (fr, fb), dy);
        if modes.r == Mode::Stuck {
            dy[ix::W_R] = 0.0;
        }
        if modes.b == Mode::Stuck {
            dy[ix::W_B] = 0.0;
        }
    }

    /// Right-hand side with the literal Karnopp friction (5)/(7) (fixed-step solver).
    #[inline(always)]
    pub fn rhs_karnopp(&self, y: &[f64; NY], dy: &mut [f64; NY]) {
        let te = self.external_torques(y);
        let tf = (self.input.rotary.karnopp(y[ix::W_R], te.0), self.input.bit.karnopp(y[ix::W_B], te.1));
        self.derivatives(y, te, tf, dy);
    }

    /// dy of (4) given the external torques `te` (6) and the friction torques `tf` (N·m).
    #[inline(always)]
    fn derivatives(&self, y: &[f64; NY], te: (f64, f64), tf: (f64, f64), dy: &mut [f64; NY]) {
        let p = &self.p;
        let (wr, wb) = (y[ix::W_R], y[ix::W_B]);
        dy[ix::PHI_R] = wr;
        dy[ix::W_R] = (te.0 - tf.0) / p.j_r;
        dy[ix::PHI_B] = wb;
        dy[ix::W_B] = (te.1 - tf.1) / p.j_b;
        dy[ix::E_IN] = self.input.t_m * wr;
        let dw = wr - wb;
        dy[ix::E_VISC] = p.c * dw * dw + p.c_r * wr * wr + p.c_b * wb * wb;
        dy[ix::E_FRIC] = tf.0 * wr + tf.1 * wb;
    }

    /// Modes a state is in under the literal Karnopp band: stuck when |w| < D_v and
    /// |T_e| <= T_s, else slipping in the direction of w (or of T_e inside the band).
    pub fn karnopp_modes(&self, y: &[f64]) -> Modes {
        let te = self.external_torques(y);
        Modes {
            r: Mode::karnopp(y[ix::W_R], te.0, &self.input.rotary),
            b: Mode::karnopp(y[ix::W_B], te.1, &self.input.bit),
        }
    }

    /// Stored mechanical energy ½J_r w_r² + ½J_b w_b² + ½k(phi_r - phi_b)², J.
    pub fn stored_energy(p: &PlantParams, y: &[f64]) -> f64 {
        let d = y[ix::PHI_R] - y[ix::PHI_B];
        0.5 * p.j_r * y[ix::W_R].powi(2) + 0.5 * p.j_b * y[ix::W_B].powi(2) + 0.5 * p.k * d * d
    }
}
