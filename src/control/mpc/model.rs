//! Prediction model of the MPC: the reduced slip model (11) of the seed paper, with the
//! friction slopes linearised at the operating point as in the corrected Jacobian (16)
//! ([`crate::plant::linear::slip_jacobian`]: d_r on entry (1,1), J_b in row 3), plus the
//! affine Coulomb terms and an unknown bit-torque disturbance state, discretised exactly
//! for the controller's sample time by zero-order hold.
//!
//! State x = (w_r, phi, w_b, d) (rad/s, rad, rad/s, N·m), phi = phi_r - phi_b, input u:
//! ```text
//! J_r w_r' = k_m u - c (w_r - w_b) - k phi - c_r w_r - [a_r + d_r w_r]
//!     phi' = w_r - w_b
//! J_b w_b' =         c (w_r - w_b) + k phi - c_b w_b - [a_b + d_b w_b] - d
//!       d' = 0
//! ```
//! where the friction f_i(w) is replaced by its tangent at the operating speed Omega_0,
//! f_i(w) ~ f_i(Omega_0) + d_i (w - Omega_0), so a_i = f_i(Omega_0) - d_i Omega_0 (for the
//! Coulomb law d_i = 0 and a_i = T_c,i, the levels of (11)). The disturbance d collects
//! everything the model gets wrong at the bit (WOB changes, the static friction while
//! stuck, mismatch) and makes the estimator offset-free.
//!
//! Discretisation (ZOH, exact): with M = [[A, B, e], [0, 0, 0]] (6 x 6, the affine term
//! treated as a second, constant input), exp(M Ts) = [[Ad, Bd, ed], [0, I]].

use nalgebra::{Matrix4, Matrix6, RowVector4, Vector4};

use crate::control::ControlContext;
use crate::plant::linear::slip_jacobian;
use crate::plant::PlantParams;

/// Linearised friction at one end: f(w) ~ level + slope (w - omega0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionTangent {
    /// f(Omega_0), N·m (the Coulomb level T_c for the Coulomb law).
    pub level: f64,
    /// df/dw at Omega_0, N·m·s/rad (0 for Coulomb, < 0 for decaying laws).
    pub slope: f64,
}

impl FrictionTangent {
    /// Affine part a = f(Omega_0) - d Omega_0 of the tangent.
    pub fn offset(&self, omega0: f64) -> f64 {
        self.level - self.slope * omega0
    }
}

/// Continuous and discrete prediction model (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct PredictionModel {
    /// Nominal plant.
    pub params: PlantParams,
    /// Operating speed Omega_0 of the linearisation, rad/s.
    pub omega0: f64,
    /// Rotary-table friction tangent.
    pub rotary: FrictionTangent,
    /// Bit friction tangent.
    pub bit: FrictionTangent,
    /// Sample time Ts, s.
    pub ts: f64,
    /// Continuous A (4 x 4).
    pub ac: Matrix4<f64>,
    /// Continuous B (input u).
    pub bc: Vector4<f64>,
    /// Continuous affine term e.
    pub ec: Vector4<f64>,
    /// Discrete Ad = exp(A Ts).
    pub a: Matrix4<f64>,
    /// Discrete Bd = int_0^Ts exp(A s) ds B.
    pub b: Vector4<f64>,
    /// Discrete affine term ed = int_0^Ts exp(A s) ds e.
    pub e: Vector4<f64>,
    /// Bit friction per newton of WOB, beta = T_c,b / Wob_0 (N·m/N): the Coulomb level
    /// mu_c·R_b·Wob is linear in the WOB, so a WOB deviation v = Wob - Wob_0 adds
    /// -beta·v / J_b to w_b' (exact for the Coulomb model, no linearisation error).
    pub wob_gain: f64,
    /// Continuous WOB-deviation input column (0, 0, -beta/J_b, 0).
    pub bwc: Vector4<f64>,
    /// Discrete (ZOH) WOB-deviation input column.
    pub bw: Vector4<f64>,
}

/// Index of w_r in the state.
pub const WR: usize = 0;
/// Index of phi in the state.
pub const PHI: usize = 1;
/// Index of w_b in the state.
pub const WB: usize = 2;
/// Index of the disturbance d in the state.
pub const DIST: usize = 3;

impl PredictionModel {
    /// Builds the model for `params`, friction tangents at `omega0` and sample time `ts`.
    pub fn new(params: &PlantParams, rotary: FrictionTangent, bit: FrictionTangent, omega0: f64, ts: f64) -> Self {
        let p = params;
        let j = slip_jacobian(p, rotary.slope, bit.slope);
        let mut ac = Matrix4::zeros();
        ac.fixed_view_mut::<3, 3>(0, 0).copy_from(&j);
        ac[(WB, DIST)] = -1.0 / p.j_b;
        let bc = Vector4::new(p.k_m / p.j_r, 0.0, 0.0, 0.0);
        let ec = Vector4::new(-rotary.offset(omega0) / p.j_r, 0.0, -bit.offset(omega0) / p.j_b, 0.0);
        let (a, b, e) = zoh(&ac, &bc, &ec, ts);
        Self {
            params: *p,
            omega0,
            rotary,
            bit,
            ts,
            ac,
            bc,
            ec,
            a,
            b,
            e,
            wob_gain: 0.0,
            bwc: Vector4::zeros(),
            bw: Vector4::zeros(),
        }
    }

    /// The same model with the WOB as a second input: bit friction beta·(Wob - Wob_0).
    pub fn with_wob_gain(mut self, beta: f64) -> Self {
        self.wob_gain = beta;
        self.bwc = Vector4::new(0.0, 0.0, -beta / self.params.j_b, 0.0);
        let (_, bw, _) = zoh(&self.ac, &self.bwc, &Vector4::zeros(), self.ts);
        self.bw = bw;
        self
    }

    /// The model from a controller context: the context carries friction levels only
    /// (T_s, T_c per end), so the slip laws are taken as Coulomb (slopes 0, levels T_c),
    /// linearised at `omega0`.
    pub fn from_context(ctx: &ControlContext, omega0: f64) -> Self {
        let rotary = FrictionTangent { level: ctx.rotary_friction.1, slope: 0.0 };
        let bit = FrictionTangent { level: ctx.bit_friction.1, slope: 0.0 };
        Self::new(&ctx.plant, rotary, bit, omega0, ctx.sample_time)
    }

    /// Continuous right-hand side x' = A x + B u + e.
    pub fn rhs(&self, x: &Vector4<f64>, u: f64) -> Vector4<f64> {
        self.ac * x + self.bc * u + self.ec
    }

    /// One discrete step x+ = Ad x + Bd u + ed.
    pub fn step(&self, x: &Vector4<f64>, u: f64) -> Vector4<f64> {
        self.a * x + self.b * u + self.e
    }

    /// One discrete step with a WOB deviation v held over the interval.
    pub fn step_wob(&self, x: &Vector4<f64>, u: f64, v: f64) -> Vector4<f64> {
        self.a * x + self.b * u + self.bw * v + self.e
    }

    /// Output row of the surface speed w_r.
    pub fn c_surface_speed(&self) -> RowVector4<f64> {
        RowVector4::new(1.0, 0.0, 0.0, 0.0)
    }

    /// Output row of the surface string torque k phi + c (w_r - w_b).
    pub fn c_surface_torque(&self) -> RowVector4<f64> {
        let p = &self.params;
        RowVector4::new(p.c, p.k, -p.c, 0.0)
    }

    /// Output row of the bit speed w_b.
    pub fn c_bit_speed(&self) -> RowVector4<f64> {
        RowVector4::new(0.0, 0.0, 1.0, 0.0)
    }

    /// Input holding the slip equilibrium w_r = w_b = `omega` under disturbance `d`:
    /// the sum of the two torque balances, u = [(c_r + d_r + c_b + d_b) omega + a_r + a_b + d] / k_m.
    pub fn holding_input(&self, omega: f64, d: f64) -> f64 {
        let p = &self.params;
        ((p.c_r + self.rotary.slope + p.c_b + self.bit.slope) * omega
            + self.rotary.offset(self.omega0)
            + self.bit.offset(self.omega0)
            + d)
            / p.k_m
    }

    /// Equilibrium state at speed `omega` with disturbance `d` (twist from the bit balance).
    pub fn equilibrium(&self, omega: f64, d: f64) -> Vector4<f64> {
        let p = &self.params;
        let phi = ((p.c_b + self.bit.slope) * omega + self.bit.offset(self.omega0) + d) / p.k;
        Vector4::new(omega, phi, omega, d)
    }
}

/// Exact ZOH discretisation of x' = A x + B u + e over `ts` by the augmented matrix
/// exponential: exp([[A, B, e], [0, 0, 0]] ts) = [[Ad, Bd, ed], [0, I]].
pub fn zoh(
    ac: &Matrix4<f64>,
    bc: &Vector4<f64>,
    ec: &Vector4<f64>,
    ts: f64,
) -> (Matrix4<f64>, Vector4<f64>, Vector4<f64>) {
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<4, 4>(0, 0).copy_from(ac);
    m.fixed_view_mut::<4, 1>(0, 4).copy_from(bc);
    m.fixed_view_mut::<4, 1>(0, 5).copy_from(ec);
    let em = (m * ts).exp();
    (
        em.fixed_view::<4, 4>(0, 0).into_owned(),
        em.fixed_view::<4, 1>(0, 4).into_owned(),
        em.fixed_view::<4, 1>(0, 5).into_owned(),
    )
}

/// Period of the slowest lightly damped mode of the continuous model, s: 2 pi / |Im lambda|
/// over the oscillatory eigenvalues of the 3 x 3 slip block, or the free torsional period
/// 2 pi / omega_n when none is oscillatory.
pub fn torsional_period(model: &PredictionModel) -> f64 {
    let j = model.ac.fixed_view::<3, 3>(0, 0).into_owned();
    let eig = j.complex_eigenvalues();
    let im = eig.iter().map(|l| l.im.abs()).fold(0.0, f64::max);
    if im > 1e-12 && im.is_finite() {
        2.0 * std::f64::consts::PI / im
    } else {
        2.0 * std::f64::consts::PI / model.params.torsional_frequency()
    }
}
