//! Offset-free state estimation for the MPC: a steady-state Kalman filter on the
//! prediction model augmented with as many integrating disturbances as measured
//! outputs: the rotary-side and bit-side torque disturbances d_r, d_b (random walks) for
//! the surface speed and the surface string torque, and, with the downhole sensor, a
//! bias d_s of the bit-speed channel (random walk) for the third output.
//!
//! # Offset-free condition (detectability)
//! With n_d = n_y integrating disturbances the augmented pair (A_aug, C_aug) is
//! detectable iff (A, C) is detectable and rank [[I - A, -B_d], [C, C_d]] = n + n_d
//! (Pannocchia & Rawlings 2003). [`Estimator::new`] checks detectability directly by the
//! Hautus test on every eigenvalue of A_aug with |lambda| >= 1 (rank [lambda I - A; C] =
//! n by singular values) and refuses a design that fails it. At a steady state of the
//! filter the innovation is then zero, so the estimated outputs equal the measured ones
//! and the estimated w_b equals the true one (the string is rigid at steady state: w_b =
//! w_r, measured), whatever friction the true plant has.
//!
//! # Delay
//! A bit speed delivered at t_k but captured at t_k - D Ts is handled by state
//! augmentation: a shift register s_1..s_D with s_1[k+1] = w_b[k], s_j[k+1] = s_{j-1}[k],
//! and the measurement is s_D + d_s (w_b + d_s when D = 0).
//!
//! # Noise model and gain
//! Process noise: white torque noise on each inertia (N·m/sqrt(Hz)) and random-walk
//! rates on d_r, d_b (N·m/sqrt(s)) and d_s (rad/s/sqrt(s)), discretised exactly by Van
//! Loan's method; measurement noise: independent, per channel. The steady-state a-priori
//! covariance P solves the filter DARE
//! P = A P A' - A P C' (C P C' + R)^-1 C P A' + Q, computed by Riccati doubling
//! iterations (structure-preserving doubling, quadratic convergence) with a fall back
//! to the plain Riccati recursion; a P that is not finite or leaves a relative residual
//! above 1e-7 is an error. The gain is L = P C' (C P C' + R)^-1 and the filter is
//! x[k|k] = x[k|k-1] + L (y_k - C x[k|k-1]), x[k+1|k] = A x[k|k] + B u_k + e.

use nalgebra::{Complex, DMatrix, DVector};

use super::linear::LinearModel;
use super::model::PredictionModel;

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
    /// Random-walk rate of the bit-side torque disturbance d_b, N·m/sqrt(s).
    pub disturbance_rate: f64,
    /// Random-walk rate of the rotary-side torque disturbance d_r, N·m/sqrt(s).
    pub rotary_disturbance_rate: f64,
    /// Random-walk rate of the bit-speed sensor bias d_s, rad/s/sqrt(s).
    pub bias_rate: f64,
}

/// Steady-state Kalman filter on the (possibly delay- and bias-augmented) model.
#[derive(Debug, Clone)]
pub struct Estimator {
    /// Augmented transition matrix (n x n), n = 5 + delay (+ 1 bias with the bit channel).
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
    /// Number of model states (physical + 2 disturbances) at the head of the augmented state.
    pub model_states: usize,
    x: DVector<f64>,
    tmp: DVector<f64>,
    innov: DVector<f64>,
    initialised: bool,
}

/// Van Loan: exact discrete covariance of continuous white noise with intensity W
/// through x' = A x + w over `ts`: Q = int_0^ts exp(A s) W exp(A' s) ds.
pub fn van_loan(ac: &DMatrix<f64>, w: &DMatrix<f64>, ts: f64) -> DMatrix<f64> {
    let n = ac.nrows();
    let mut m = DMatrix::zeros(2 * n, 2 * n);
    m.view_mut((0, 0), (n, n)).copy_from(&(-ac));
    m.view_mut((0, n), (n, n)).copy_from(w);
    m.view_mut((n, n), (n, n)).copy_from(&ac.transpose());
    let f = (m * ts).exp();
    let f12 = f.view((0, n), (n, n)).into_owned();
    let f22 = f.view((n, n), (n, n)).into_owned();
    let q = f22.transpose() * f12;
    (&q + q.transpose()) * 0.5
}

/// Relative residual of the filter DARE at `p` (infinite when C P C' + R is singular).
pub fn dare_residual(a: &DMatrix<f64>, c: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>, p: &DMatrix<f64>) -> f64 {
    let s = c * p * c.transpose() + r;
    let Some(s_inv) = s.try_inverse() else { return f64::INFINITY };
    let apc = a * p * c.transpose();
    let rhs = a * p * a.transpose() - &apc * s_inv * apc.transpose() + q;
    (rhs - p).norm() / p.norm().max(1e-300)
}

/// Solves the filter DARE P = A P A' - A P C'(C P C' + R)^-1 C P A' + Q.
///
/// Doubling: with A_0 = A', G_0 = C' R^-1 C, H_0 = Q and W = I + G_k H_k,
/// A_{k+1} = A_k W^-1 A_k, G_{k+1} = G_k + A_k W^-1 G_k A_k', H_{k+1} = H_k + A_k' H_k W^-1 A_k;
/// H_k -> P. If the doubling does not converge (residual > 1e-9), the plain recursion
/// is iterated from the doubling's last iterate (at most 200 000 steps). An error when R
/// is singular or no finite P with a relative residual <= 1e-7 is found.
pub fn solve_dare(
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, String> {
    let n = a.nrows();
    let r_inv = r.clone().try_inverse().ok_or("measurement covariance R is singular (a noise level is 0)")?;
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
    let finite = |m: &DMatrix<f64>| m.iter().all(|v| v.is_finite());
    if finite(&hk) && dare_residual(a, c, q, r, &hk) <= 1e-9 {
        return Ok(hk);
    }
    // Plain Riccati recursion.
    let mut p = if finite(&hk) { hk } else { q.clone() };
    for _ in 0..200_000 {
        let s = c * &p * c.transpose() + r;
        let Some(s_inv) = s.try_inverse() else { break };
        let apc = a * &p * c.transpose();
        let next = a * &p * a.transpose() - &apc * s_inv * apc.transpose() + q;
        let next = (&next + next.transpose()) * 0.5;
        let d = (&next - &p).norm();
        p = next;
        if !finite(&p) || d <= 1e-13 * p.norm() {
            break;
        }
    }
    let res = dare_residual(a, c, q, r, &p);
    if finite(&p) && res <= 1e-7 {
        Ok(p)
    } else {
        Err(format!("the filter Riccati equation has no stabilising solution (relative residual {res:.3e})"))
    }
}

/// Hautus test: (A, C) is detectable iff rank [lambda I - A; C] = n for every eigenvalue
/// lambda of A with |lambda| >= 1. Returns the first undetectable eigenvalue, if any.
pub fn undetectable_mode(a: &DMatrix<f64>, c: &DMatrix<f64>) -> Option<Complex<f64>> {
    let n = a.nrows();
    let ny = c.nrows();
    let scale = a.norm().max(c.norm()).max(1.0);
    for lam in a.complex_eigenvalues().iter() {
        if lam.norm() < 1.0 - 1e-9 {
            continue;
        }
        let mut m = DMatrix::<Complex<f64>>::zeros(n + ny, n);
        for i in 0..n {
            for j in 0..n {
                m[(i, j)] = Complex::new(-a[(i, j)], 0.0);
            }
            m[(i, i)] += *lam;
        }
        for i in 0..ny {
            for j in 0..n {
                m[(n + i, j)] = Complex::new(c[(i, j)], 0.0);
            }
        }
        let sv = m.singular_values();
        let smin = sv.iter().copied().fold(f64::INFINITY, f64::min);
        if smin <= 1e-9 * scale {
            return Some(*lam);
        }
    }
    None
}

impl Estimator {
    /// Builds the filter for `model`; `bit_delay` is the downhole channel's delay in
    /// samples (None when the bit speed is not used). An error when the augmented model
    /// is not detectable or the filter DARE has no stabilising solution.
    pub fn new(model: &PredictionModel, noise: &NoiseModel, bit_delay: Option<usize>) -> Result<Self, String> {
        Self::from_linear(&model.linear(), noise, bit_delay)
    }

    /// [`Self::new`] for any [`LinearModel`] (the two-inertia model's or the string's
    /// modal model).
    pub fn from_linear(model: &LinearModel, noise: &NoiseModel, bit_delay: Option<usize>) -> Result<Self, String> {
        let nx = model.n();
        let dly = bit_delay.unwrap_or(0);
        let bias = usize::from(bit_delay.is_some());
        let n = nx + dly + bias;
        let ny = if bit_delay.is_some() { 3 } else { 2 };
        let mut a = DMatrix::zeros(n, n);
        a.view_mut((0, 0), (nx, nx)).copy_from(&model.a);
        if dly > 0 {
            // s_1[k+1] = w_b[k] = c_wb x[k]
            for j in 0..nx {
                a[(nx, j)] = model.c_wb[j];
            }
            for j in 1..dly {
                a[(nx + j, nx + j - 1)] = 1.0;
            }
        }
        if bias == 1 {
            a[(n - 1, n - 1)] = 1.0;
        }
        let mut b = DVector::zeros(n);
        b.rows_mut(0, nx).copy_from(&model.b);
        let mut e = DVector::zeros(n);
        e.rows_mut(0, nx).copy_from(&model.e);
        let mut b_wob = DVector::zeros(n);
        b_wob.rows_mut(0, nx).copy_from(&model.bw);
        let mut c = DMatrix::zeros(ny, n);
        for j in 0..nx {
            c[(0, j)] = model.c_wr[j];
            c[(1, j)] = model.c_tq[j];
        }
        if bit_delay.is_some() {
            if dly == 0 {
                for j in 0..nx {
                    c[(2, j)] = model.c_wb[j];
                }
            } else {
                c[(2, nx + dly - 1)] = 1.0;
            }
            c[(2, n - 1)] = 1.0; // bias d_s
        }
        // Continuous noise intensity: torque noise at the top and the bit, random walks on d_r, d_b.
        let wd = DMatrix::from_diagonal(&DVector::from_column_slice(&[
            noise.process_torque.powi(2),
            noise.process_torque.powi(2),
            noise.rotary_disturbance_rate.powi(2),
            noise.disturbance_rate.powi(2),
        ]));
        let g = &model.noise_in;
        let qm = van_loan(&model.ac, &(g * wd * g.transpose()), model.ts);
        let mut q = DMatrix::zeros(n, n);
        q.view_mut((0, 0), (nx, nx)).copy_from(&qm);
        if bias == 1 {
            q[(n - 1, n - 1)] = noise.bias_rate.powi(2) * model.ts;
        }
        let mut r = DMatrix::zeros(ny, ny);
        r[(0, 0)] = noise.speed.powi(2);
        r[(1, 1)] = noise.torque.powi(2);
        if ny == 3 {
            r[(2, 2)] = noise.bit_speed.powi(2);
        }
        if let Some(l) = undetectable_mode(&a, &c) {
            return Err(format!(
                "the disturbance-augmented model is not detectable from the {ny} measured outputs (mode lambda = {:.6}{:+.6}i)",
                l.re, l.im
            ));
        }
        let p_pred = solve_dare(&a, &c, &q, &r)?;
        let s = &c * &p_pred * c.transpose() + &r;
        let s_inv = s.try_inverse().ok_or("innovation covariance C P C' + R is singular")?;
        let gain = &p_pred * c.transpose() * s_inv;
        let p_filt = (DMatrix::identity(n, n) - &gain * &c) * &p_pred;
        let p_filt = (&p_filt + p_filt.transpose()) * 0.5;
        Ok(Self {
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
            model_states: nx,
            x: DVector::zeros(n),
            tmp: DVector::zeros(n),
            innov: DVector::zeros(ny),
            initialised: false,
        })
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

    /// Sets the model part (physical states, d_r, d_b) of the estimate, keeping the rest.
    pub fn set_model_state(&mut self, x: &[f64]) {
        self.x.rows_mut(0, x.len()).copy_from_slice(x);
    }

    /// The augmented state estimate x[k|k].
    pub fn augmented_state(&self) -> &DVector<f64> {
        &self.x
    }

    /// The model state estimate (physical states, d_r, d_b) at the current sample.
    pub fn state(&self) -> DVector<f64> {
        self.x.rows(0, self.model_states).into_owned()
    }

    /// The estimated bias of the bit-speed channel, rad/s (0 without it).
    pub fn bit_speed_bias(&self) -> f64 {
        if self.delay.is_some() {
            self.x[self.x.len() - 1]
        } else {
            0.0
        }
    }

    /// Initial estimate from one measurement `y` (surface speed, surface torque[, bit
    /// speed]) and the input `u` applied before (input units): w_r = y_0, w_b = bit speed
    /// (or w_r), twist from the torque, and (d_r, d_b) chosen so that both inertias are
    /// momentarily in torque balance.
    pub fn initialise(&mut self, model: &PredictionModel, y: &[f64], u: f64) {
        self.initialise_linear(&model.linear(), y, u);
    }

    /// [`Self::initialise`] for any [`LinearModel`] ([`LinearModel::initial_state`]).
    pub fn initialise_linear(&mut self, model: &LinearModel, y: &[f64], u: f64) {
        let x0 = model.initial_state(y, u);
        let nx = x0.len();
        let wb = model.bit_speed(x0.as_slice());
        self.x.fill(0.0);
        self.x.rows_mut(0, nx).copy_from(&x0);
        let regs = self.delay.unwrap_or(0);
        for j in 0..regs {
            self.x[nx + j] = wb;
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
