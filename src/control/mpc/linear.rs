//! The linear prediction model the estimator and the QP work on, whatever its origin:
//! the two-inertia slip model ([`super::model::PredictionModel`], 5 states) or the
//! reduced modal model of the n-element string ([`super::modal`], 2 r + 3 states).
//!
//! State layout (both): the `np` physical states first, then the two integrating torque
//! disturbances d_r (index `np`, rotary side, N·m) and d_b (index `np + 1`, bit side).
//! ```text
//! x' = Ac x + Bc u + Bw v + ec        (continuous; v the WOB deviation, N)
//! x[k+1] = A x[k] + B u[k] + Bw v[k] + e   (ZOH over Ts, exact)
//! w_r = c_wr·x,  w_b = c_wb·x,  T_top = c_tq·x
//! ```
//! The friction at both ends is the tangent of the nominal slip law at Omega_0 (level +
//! slope (w - Omega_0)); the wellbore side friction of a string (slipping: f_rat·S_i at
//! every node) is part of the affine term. Slip equilibrium at speed Omega under
//! disturbances (d_r, d_b): x_s = xs_r·Omega + xs_one + xs_db·d_b (physical part; the
//! disturbance entries are d_r, d_b), held by
//! u_s = [damping_sum·Omega + offset_sum + d_r + d_b] / k_m.

use nalgebra::{DMatrix, DVector};

use super::model::{FrictionTangent, PredictionModel, DB, DR, NX, PHI, WB, WR};

/// Where a [`LinearModel`] comes from (for its initial estimate).
#[derive(Debug, Clone, PartialEq)]
pub enum Origin {
    /// The two-inertia slip model (state (w_r, phi, w_b, d_r, d_b)) with these stiffness
    /// and damping values (k, c, c_r, c_b, k_m).
    TwoInertia(crate::plant::PlantParams),
    /// The reduced modal model of the string.
    Modal,
}

/// A linear prediction model (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearModel {
    /// Where it comes from.
    pub origin: Origin,
    /// Number of physical states (the disturbances follow at `np`, `np + 1`).
    pub np: usize,
    /// Continuous A.
    pub ac: DMatrix<f64>,
    /// Continuous input column (motor input u).
    pub bc: DVector<f64>,
    /// Continuous affine term.
    pub ec: DVector<f64>,
    /// Continuous WOB-deviation column.
    pub bwc: DVector<f64>,
    /// Discrete A (ZOH).
    pub a: DMatrix<f64>,
    /// Discrete input column.
    pub b: DVector<f64>,
    /// Discrete affine term.
    pub e: DVector<f64>,
    /// Discrete WOB-deviation column.
    pub bw: DVector<f64>,
    /// Output row of the surface speed w_r (as a column).
    pub c_wr: DVector<f64>,
    /// Output row of the bit speed w_b.
    pub c_wb: DVector<f64>,
    /// Output row of the surface string torque.
    pub c_tq: DVector<f64>,
    /// Process-noise input columns (n x 4): white torque at the top node, white torque
    /// at the bit node (N·m/sqrt(Hz) each), random walks of d_r and d_b (N·m/sqrt(s)).
    pub noise_in: DMatrix<f64>,
    /// Equilibrium: physical state per rad/s of the equilibrium speed.
    pub xs_r: DVector<f64>,
    /// Equilibrium: the constant part of the physical state.
    pub xs_one: DVector<f64>,
    /// Equilibrium: physical state per N·m of d_b.
    pub xs_db: DVector<f64>,
    /// Sample time, s.
    pub ts: f64,
    /// Speed of the linearisation Omega_0, rad/s.
    pub omega0: f64,
    /// WOB of the linearisation, N.
    pub wob0: f64,
    /// Rotary friction tangent.
    pub rotary: FrictionTangent,
    /// Bit friction tangent.
    pub bit: FrictionTangent,
    /// Bit friction per N of WOB at Omega_0 (0 without the WOB input).
    pub wob_gain: f64,
    /// Total damping of the rigid rotation: every viscous term to the ground plus the
    /// two friction slopes, N·m·s/rad (static gain 1/this).
    pub damping_sum: f64,
    /// Total constant torque of the rigid rotation: the tangent offsets a_r + a_b plus
    /// the slipping side friction, N·m.
    pub offset_sum: f64,
    /// Motor constant.
    pub k_m: f64,
    /// Viscous damping at the top node (c_r and, on the string, the node's share of the
    /// distributed damping), N·m·s/rad (for the initial estimate).
    pub top_damping: f64,
}

impl LinearModel {
    /// State dimension (physical + 2 disturbances).
    pub fn n(&self) -> usize {
        self.np + 2
    }

    /// Index of d_r.
    pub fn dr(&self) -> usize {
        self.np
    }

    /// Index of d_b.
    pub fn db(&self) -> usize {
        self.np + 1
    }

    /// Surface speed of state `x`.
    pub fn surface_speed(&self, x: &[f64]) -> f64 {
        self.c_wr.iter().zip(x).map(|(c, v)| c * v).sum()
    }

    /// Bit speed of state `x`.
    pub fn bit_speed(&self, x: &[f64]) -> f64 {
        self.c_wb.iter().zip(x).map(|(c, v)| c * v).sum()
    }

    /// Input holding the slip equilibrium at `omega` under disturbances `d` = (d_r, d_b).
    pub fn holding_input(&self, omega: f64, d: (f64, f64)) -> f64 {
        (self.damping_sum * omega + self.offset_sum + d.0 + d.1) / self.k_m
    }

    /// Speed of the slip equilibrium held by input `u` (None when the damping sum is ~0).
    pub fn equilibrium_speed(&self, u: f64, d: (f64, f64)) -> Option<f64> {
        let s = self.damping_sum;
        if s.abs() < 1e-9 * (self.top_damping.abs() + 1.0) {
            return None;
        }
        Some((self.k_m * u - self.offset_sum - d.0 - d.1) / s)
    }

    /// The slip equilibrium at `omega` with disturbances `d` (full state).
    pub fn equilibrium(&self, omega: f64, d: (f64, f64)) -> DVector<f64> {
        let mut x = DVector::zeros(self.n());
        for i in 0..self.np {
            x[i] = self.xs_r[i] * omega + self.xs_one[i] + self.xs_db[i] * d.1;
        }
        x[self.dr()] = d.0;
        x[self.db()] = d.1;
        x
    }

    /// Re-expresses the disturbances of `x` (a state of `old`) for this model so that the
    /// friction + disturbance torque at each end at the estimated speeds is unchanged.
    pub fn transfer_state(&self, old: &LinearModel, x: &[f64]) -> DVector<f64> {
        let mut y = DVector::from_column_slice(x);
        let (wr, wb) = (old.surface_speed(x), old.bit_speed(x));
        y[self.dr()] = x[old.dr()] + old.rotary.at(wr, old.omega0) - self.rotary.at(wr, self.omega0);
        y[self.db()] = x[old.db()] + old.bit.at(wb, old.omega0) - self.bit.at(wb, self.omega0);
        y
    }

    /// Initial estimate from one measurement `y` (surface speed, surface torque[, bit
    /// speed]) and the input `u` applied before: both ends momentarily in torque balance.
    /// Two-inertia: w_r = y_0, w_b = bit speed (or w_r), twist from the torque (the
    /// original rule). Modal: the slip equilibrium at w_r whose top torque is the measured
    /// one (d_b solves c_tq·x_s = y_1), and d_r closes the top node's balance.
    pub fn initial_state(&self, y: &[f64], u: f64) -> DVector<f64> {
        let u = if u.is_finite() { u } else { 0.0 };
        match &self.origin {
            Origin::TwoInertia(p) => {
                let wr = y[0];
                let wb = if y.len() > 2 { y[2] } else { wr };
                let phi = (y[1] - p.c * (wr - wb)) / p.k;
                let t_string = p.k * phi + p.c * (wr - wb);
                let d_b = t_string - p.c_b * wb - self.bit.at(wb, self.omega0);
                let d_r = p.k_m * u - t_string - p.c_r * wr - self.rotary.at(wr, self.omega0);
                let mut x = DVector::zeros(NX);
                x[WR] = wr;
                x[PHI] = phi;
                x[WB] = wb;
                x[DR] = d_r;
                x[DB] = d_b;
                x
            }
            Origin::Modal => {
                let wr = y[0];
                let base = self.equilibrium(wr, (0.0, 0.0));
                let per_db: f64 = self.c_tq.rows(0, self.np).dot(&self.xs_db);
                let t0: f64 = self.c_tq.dot(&base);
                let d_b = if per_db.abs() > 0.0 { (y[1] - t0) / per_db } else { 0.0 };
                let mut x = self.equilibrium(wr, (0.0, d_b));
                let t_top = self.c_tq.dot(&x);
                x[self.dr()] = self.k_m * u - t_top - self.top_damping * wr - self.rotary.at(wr, self.omega0);
                x
            }
        }
    }
}

impl PredictionModel {
    /// The [`LinearModel`] of this two-inertia model (the same matrices, copied).
    pub fn linear(&self) -> LinearModel {
        let p = &self.params;
        let dm = |m: &super::model::StateMatrix| DMatrix::from_fn(NX, NX, |i, j| m[(i, j)]);
        let dv = |v: &super::model::State| DVector::from_column_slice(v.as_slice());
        let row = |r: super::model::OutputRow| DVector::from_fn(NX, |i, _| r[i]);
        let mut noise_in = DMatrix::zeros(NX, 4);
        noise_in[(WR, 0)] = 1.0 / p.j_r;
        noise_in[(WB, 1)] = 1.0 / p.j_b;
        noise_in[(DR, 2)] = 1.0;
        noise_in[(DB, 3)] = 1.0;
        let mut xs_r = DVector::zeros(3);
        xs_r[WR] = 1.0;
        xs_r[WB] = 1.0;
        xs_r[PHI] = (p.c_b + self.bit.slope) / p.k;
        let mut xs_one = DVector::zeros(3);
        xs_one[PHI] = self.bit.offset(self.omega0) / p.k;
        let mut xs_db = DVector::zeros(3);
        xs_db[PHI] = 1.0 / p.k;
        LinearModel {
            origin: Origin::TwoInertia(*p),
            np: 3,
            ac: dm(&self.ac),
            bc: dv(&self.bc),
            ec: dv(&self.ec),
            bwc: dv(&self.bwc),
            a: dm(&self.a),
            b: dv(&self.b),
            e: dv(&self.e),
            bw: dv(&self.bw),
            c_wr: row(self.c_surface_speed()),
            c_wb: row(self.c_bit_speed()),
            c_tq: row(self.c_surface_torque()),
            noise_in,
            xs_r,
            xs_one,
            xs_db,
            ts: self.ts,
            omega0: self.omega0,
            wob0: self.wob0,
            rotary: self.rotary,
            bit: self.bit,
            wob_gain: self.wob_gain,
            damping_sum: self.damping_sum(),
            offset_sum: self.rotary.offset(self.omega0) + self.bit.offset(self.omega0),
            k_m: p.k_m,
            top_damping: p.c_r,
        }
    }
}

/// Exact ZOH discretisation of x' = A x + sum_j B_j u_j over `ts`, with the columns
/// `cols` (inputs held over the interval, the affine term among them as an input of
/// value 1): exp([[A, B], [0, 0]] ts) = [[Ad, Bd], [0, I]].
pub fn zoh_dyn(ac: &DMatrix<f64>, cols: &[&DVector<f64>], ts: f64) -> (DMatrix<f64>, Vec<DVector<f64>>) {
    let n = ac.nrows();
    let m = cols.len();
    let mut big = DMatrix::zeros(n + m, n + m);
    big.view_mut((0, 0), (n, n)).copy_from(ac);
    for (j, c) in cols.iter().enumerate() {
        big.view_mut((0, n + j), (n, 1)).copy_from(*c);
    }
    let em = (big * ts).exp();
    let ad = em.view((0, 0), (n, n)).into_owned();
    let bd = (0..m).map(|j| em.view((0, n + j), (n, 1)).into_owned().column(0).into_owned()).collect();
    (ad, bd)
}
