//! Offset-free state estimation for the MPC: a steady-state Kalman filter on the
//! prediction model augmented with the bit-torque disturbance d (a random walk), from
//! the surface speed and the surface string torque, and optionally the delayed downhole
//! bit speed.
//!
//! # Delay
//! A bit speed delivered at t_k but captured at t_k - D Ts is handled by state
//! augmentation: a shift register s_1..s_D with s_1[k+1] = w_b[k], s_j[k+1] = s_{j-1}[k],
//! and the measurement is s_D (w_b itself when D = 0). The filter is then an ordinary
//! Kalman filter on the augmented state; the current w_b is estimated consistently
//! with the old measurement and the surface signals.
//!
//! # Noise model and gain
//! Process noise: white torque noise on each inertia (N·m/sqrt(Hz)) and a random-walk
//! rate on d, discretised exactly by Van Loan's method; measurement noise: independent,
//! per channel. The steady-state a-priori covariance P solves the filter DARE
//! P = A P A' - A P C' (C P C' + R)^-1 C P A' + Q, computed by Riccati doubling
//! iterations (structure-preserving doubling, quadratic convergence) with a fall back
//! to the plain Riccati recursion; the gain is L = P C' (C P C' + R)^-1 and the filter
//! is x[k|k] = x[k|k-1] + L (y_k - C x[k|k-1]), x[k+1|k] = A x[k|k] + B u_k + e.

use nalgebra::{DMatrix, DVector, Matrix4, SMatrix, Vector4};

type Matrix8 = SMatrix<f64, 8, 8>;

use super::model::{PredictionModel, DIST, PHI, WB, WR};

/// Noise levels of the filter (standard deviations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    /// Surface-speed measurement noise, rad/s.
    pub speed: f64,
    /// Surface-torque measurement noise, N·m.
    pub torque: f64,
    /// Downhole bit-speed measurement noise, rad/s.
    pub bit_speed: f64,
    /// Process torque noise on each inertia, N·m/sqrt(Hz) (continuous white noise intensity^(1/2)).
    pub process_torque: f64,
    /// Random-walk rate of the bit-torque disturbance, N·m/sqrt(s).
    pub disturbance_rate: f64,
}

/// Steady-state Kalman filter on the (possibly delay-augmented) model.
#[derive(Debug, Clone)]
pub struct Estimator {
    /// Augmented transition matrix (n x n), n = 4 + delay.
    pub a: DMatrix<f64>,
    /// Augmented input column.
    pub b: DVector<f64>,
    /// Augmented affine term.
    pub e: DVector<f64>,
    /// Augmented WOB-deviation input column (zero unless the model has a WOB input).
    pub b_wob: DVector<f64>,
    /// Output matrix (ny x n): rows surface speed, surface torque[, bit speed].
    pub c: DMatrix<f64>,
    /// Discrete process-noise covariance Q (n x n).
    pub q: DMatrix<f64>,
    /// Measurement-noise covariance R (ny x ny).
    pub r: DMatrix<f64>,
    /// Steady-state a-priori covariance P (DARE solution).
    pub p_pred: DMatrix<f64>,
    /// Steady-state a-posteriori covariance (I - L C) P.
    pub p_filt: DMatrix<f64>,
    /// Kalman gain L (n x ny).
    pub gain: DMatrix<f64>,
    /// Bit-speed delay D in samples (None: no bit-speed channel).
    pub delay: Option<usize>,
    x: DVector<f64>,
    tmp: DVector<f64>,
    innov: DVector<f64>,
    initialised: bool,
}

/// Van Loan: exact discrete covariance of continuous white noise with intensity W
/// through x' = A x + w over `ts`: Q = int_0^ts exp(A s) W exp(A' s) ds.
fn van_loan(ac: &Matrix4<f64>, w: &Matrix4<f64>, ts: f64) -> Matrix4<f64> {
    let mut m = Matrix8::zeros();
    m.fixed_view_mut::<4, 4>(0, 0).copy_from(&(-ac));
    m.fixed_view_mut::<4, 4>(0, 4).copy_from(w);
    m.fixed_view_mut::<4, 4>(4, 4).copy_from(&ac.transpose());
    let f = (m * ts).exp();
    let f12 = f.fixed_view::<4, 4>(0, 4).into_owned();
    let f22 = f.fixed_view::<4, 4>(4, 4).into_owned();
    let q = f22.transpose() * f12;
    (q + q.transpose()) * 0.5
}

/// Relative residual of the filter DARE at `p`.
pub fn dare_residual(a: &DMatrix<f64>, c: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>, p: &DMatrix<f64>) -> f64 {
    let s = c * p * c.transpose() + r;
    let s_inv = s.clone().try_inverse().unwrap_or_else(|| DMatrix::from_element(s.nrows(), s.ncols(), f64::NAN));
    let apc = a * p * c.transpose();
    let rhs = a * p * a.transpose() - &apc * s_inv * apc.transpose() + q;
    (rhs - p).norm() / p.norm().max(1e-300)
}

/// Solves the filter DARE P = A P A' - A P C'(C P C' + R)^-1 C P A' + Q.
///
/// Doubling: with A_0 = A', G_0 = C' R^-1 C, H_0 = Q and W = I + G_k H_k,
/// A_{k+1} = A_k W^-1 A_k, G_{k+1} = G_k + A_k W^-1 G_k A_k', H_{k+1} = H_k + A_k' H_k W^-1 A_k;
/// H_k -> P. If the doubling does not converge (residual > 1e-9), the plain recursion
/// is iterated from the doubling's last iterate (at most 200 000 steps).
pub fn solve_dare(a: &DMatrix<f64>, c: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let r_inv = r.clone().try_inverse().expect("measurement covariance must be invertible");
    let mut ak = a.transpose();
    let mut gk = c.transpose() * r_inv * c;
    let mut hk = q.clone();
    let id = DMatrix::<f64>::identity(n, n);
    for _ in 0..64 {
        let w = &id + &gk * &hk;
        let Some(w_inv) = w.try_inverse() else { break };
        let a_next = &ak * &w_inv * &ak;
        let g_next = &gk + &ak * &w_inv * &gk * ak.transpose();
        let h_next = &hk + ak.transpose() * &hk * &w_inv * &ak;
        let dh = (&h_next - &hk).norm();
        ak = a_next;
        gk = (&g_next + g_next.transpose()) * 0.5;
        hk = (&h_next + h_next.transpose()) * 0.5;
        if dh <= 1e-15 * hk.norm() {
            break;
        }
    }
    if hk.iter().all(|v| v.is_finite()) && dare_residual(a, c, q, r, &hk) <= 1e-9 {
        return hk;
    }
    // Plain Riccati recursion.
    let mut p = if hk.iter().all(|v| v.is_finite()) { hk } else { q.clone() };
    for _ in 0..200_000 {
        let s = c * &p * c.transpose() + r;
        let s_inv = s.try_inverse().expect("innovation covariance must be invertible");
        let apc = a * &p * c.transpose();
        let next = a * &p * a.transpose() - &apc * s_inv * apc.transpose() + q;
        let next = (&next + next.transpose()) * 0.5;
        let d = (&next - &p).norm();
        p = next;
        if d <= 1e-13 * p.norm() {
            break;
        }
    }
    p
}

impl Estimator {
    /// Builds the filter for `model`; `bit_delay` is the downhole channel's delay in
    /// samples (None when the bit speed is not used).
    pub fn new(model: &PredictionModel, noise: &NoiseModel, bit_delay: Option<usize>) -> Self {
        let dly = bit_delay.unwrap_or(0);
        let n = 4 + dly;
        let ny = if bit_delay.is_some() { 3 } else { 2 };
        let mut a = DMatrix::zeros(n, n);
        a.view_mut((0, 0), (4, 4)).copy_from(&model.a);
        if dly > 0 {
            a[(4, WB)] = 1.0;
            for j in 1..dly {
                a[(4 + j, 4 + j - 1)] = 1.0;
            }
        }
        let mut b = DVector::zeros(n);
        b.rows_mut(0, 4).copy_from(&model.b);
        let mut e = DVector::zeros(n);
        e.rows_mut(0, 4).copy_from(&model.e);
        let mut b_wob = DVector::zeros(n);
        b_wob.rows_mut(0, 4).copy_from(&model.bw);
        let mut c = DMatrix::zeros(ny, n);
        c.view_mut((0, 0), (1, 4)).copy_from(&model.c_surface_speed());
        c.view_mut((1, 0), (1, 4)).copy_from(&model.c_surface_torque());
        if bit_delay.is_some() {
            if dly == 0 {
                c[(2, WB)] = 1.0;
            } else {
                c[(2, n - 1)] = 1.0;
            }
        }
        // Continuous noise intensity: torque noise on both inertias, random walk on d.
        let p = &model.params;
        let mut g = Matrix4::zeros();
        g[(WR, WR)] = 1.0 / p.j_r;
        g[(WB, WB)] = 1.0 / p.j_b;
        g[(DIST, DIST)] = 1.0;
        let wdiag = Matrix4::from_diagonal(&Vector4::new(
            noise.process_torque.powi(2),
            0.0,
            noise.process_torque.powi(2),
            noise.disturbance_rate.powi(2),
        ));
        let q4 = van_loan(&model.ac, &(g * wdiag * g.transpose()), model.ts);
        let mut q = DMatrix::zeros(n, n);
        q.view_mut((0, 0), (4, 4)).copy_from(&q4);
        let mut r = DMatrix::zeros(ny, ny);
        r[(0, 0)] = noise.speed.powi(2);
        r[(1, 1)] = noise.torque.powi(2);
        if ny == 3 {
            r[(2, 2)] = noise.bit_speed.powi(2);
        }
        let p_pred = solve_dare(&a, &c, &q, &r);
        let s = &c * &p_pred * c.transpose() + &r;
        let s_inv = s.try_inverse().expect("innovation covariance must be invertible");
        let gain = &p_pred * c.transpose() * s_inv;
        let p_filt = (DMatrix::identity(n, n) - &gain * &c) * &p_pred;
        let p_filt = (&p_filt + p_filt.transpose()) * 0.5;
        Self {
            a,
            b,
            e,
            b_wob,
            c,
            q,
            r,
            p_pred,
            p_filt,
            gain,
            delay: bit_delay,
            x: DVector::zeros(n),
            tmp: DVector::zeros(n),
            innov: DVector::zeros(ny),
            initialised: false,
        }
    }

    /// Number of measurement channels (2 or 3).
    pub fn outputs(&self) -> usize {
        self.c.nrows()
    }

    /// Forgets the state: the next [`Self::update`] initialises from its measurement.
    pub fn reset(&mut self) {
        self.x.fill(0.0);
        self.initialised = false;
    }

    /// Sets the full augmented state estimate.
    pub fn set_state(&mut self, x: &DVector<f64>) {
        self.x.copy_from(x);
        self.initialised = true;
    }

    /// The augmented state estimate x[k|k].
    pub fn augmented_state(&self) -> &DVector<f64> {
        &self.x
    }

    /// The model state estimate (w_r, phi, w_b, d) at the current sample.
    pub fn state(&self) -> Vector4<f64> {
        Vector4::new(self.x[0], self.x[1], self.x[2], self.x[3])
    }

    /// Initial estimate from one measurement `y` (surface speed, surface torque[, bit
    /// speed]) with the model parameters: w_r = y_0, w_b = bit speed (or w_r), twist from
    /// the torque, and d chosen so that the bit is momentarily in torque balance.
    pub fn initialise(&mut self, model: &PredictionModel, y: &[f64]) {
        let p = &model.params;
        let wr = y[0];
        let wb = if y.len() > 2 { y[2] } else { wr };
        let phi = (y[1] - p.c * (wr - wb)) / p.k;
        let d = p.k * phi + p.c * (wr - wb) - (p.c_b + model.bit.slope) * wb - model.bit.offset(model.omega0);
        self.x.fill(0.0);
        self.x[WR] = wr;
        self.x[PHI] = phi;
        self.x[WB] = wb;
        self.x[DIST] = d;
        for j in 4..self.x.len() {
            self.x[j] = wb;
        }
        self.initialised = true;
    }

    /// Whether an estimate exists.
    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// One filter step: predict with the input `u_prev` applied over the last interval,
    /// then correct with the measurement `y` (length [`Self::outputs`]).
    pub fn update(&mut self, u_prev: f64, y: &[f64]) {
        self.update_wob(u_prev, 0.0, y);
    }

    /// [`Self::update`] with the WOB deviation `v_prev` (Wob - Wob_0, N) held over the
    /// last interval (no effect unless the model has a WOB input).
    pub fn update_wob(&mut self, u_prev: f64, v_prev: f64, y: &[f64]) {
        // x[k|k-1] = A x[k-1|k-1] + B u + B_w v + e
        self.tmp.gemv(1.0, &self.a, &self.x, 0.0);
        self.tmp.axpy(u_prev, &self.b, 1.0);
        if v_prev != 0.0 {
            self.tmp.axpy(v_prev, &self.b_wob, 1.0);
        }
        self.tmp += &self.e;
        // innovation y - C x[k|k-1]
        for (i, v) in y.iter().enumerate() {
            self.innov[i] = *v;
        }
        self.innov.gemv(-1.0, &self.c, &self.tmp, 1.0);
        self.x.copy_from(&self.tmp);
        self.x.gemv(1.0, &self.gain, &self.innov, 1.0);
    }

    /// Advances the estimate one sample with the model only (no measurement).
    pub fn predict(&mut self, u: f64) {
        self.predict_wob(u, 0.0);
    }

    /// [`Self::predict`] with a WOB deviation `v` held over the interval.
    pub fn predict_wob(&mut self, u: f64, v: f64) {
        self.tmp.gemv(1.0, &self.a, &self.x, 0.0);
        self.tmp.axpy(u, &self.b, 1.0);
        if v != 0.0 {
            self.tmp.axpy(v, &self.b_wob, 1.0);
        }
        self.tmp += &self.e;
        self.x.copy_from(&self.tmp);
    }
}
