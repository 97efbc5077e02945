//! Reduced modal model of the n-element string for the MPC (issue 19, item 3).
//!
//! # The full linearisation
//! The nominal string ([`ControlContext::string_model`]) is the lumped chain of
//! [`StringParams::chain`]: node inertias M = diag(m_0..m_N) (kg·m²; node 0 carries the
//! top drive J_r, node N the bit J_b, the pipe inertia split half to each element end),
//! element stiffnesses k_j (N·m/rad, element j between nodes j and j + 1), viscous damping
//! to the ground D = diag(d_i) (c_r, c_b and the distributed mud damping). Linearised
//! with both ends slipping at the set-point Omega_0, the end friction is its tangent
//! f(w) ~ f(Omega_0) + s (w - Omega_0) (s < 0 on velocity-weakening laws), so the slopes
//! add to D at nodes 0 and N; the wellbore side friction of a slipping node is its
//! dynamic level f_rat·S_i (Aarsnes & Shor 2018: constant while slipping, slope 0):
//! ```text
//! M phi'' + D_s phi' + K phi = e_0 (k_m u - d_r) - e_N d_b - f,     D_s = D + s_r e_0 e_0' + s_b e_N e_N'
//! ```
//! with K the chain's stiffness matrix (tridiagonal) and f the constant torques (tangent
//! offsets a_r, a_b at the ends, f_rat·S_i at every node).
//!
//! # Modes kept, and why
//! The undamped modes K phi_i = omega_i² M phi_i, mass-normalised (phi_i' M phi_j =
//! delta_ij), are computed from M and K only: the eigenvalues by Sturm bisection on the
//! symmetric tridiagonal M^-1/2 K M^-1/2 ([`Chain::undamped_frequencies`], O(N) per step,
//! so a 1,000-element well costs milliseconds), each shape by the exact three-term
//! recurrence of the free chain (tau_{-1} = 0, tau_i = tau_{i-1} + omega² m_i phi_i,
//! phi_{i+1} = phi_i - tau_i/k_i). Kept: the rigid rotation (omega_0 = 0, phi = 1/sqrt(sum
//! m)) and every flexible mode with omega_i < 2 pi f_c, at most `max_modes` of them, where
//! f_c = min(`cutoff_hz`, f_Nyq/2) (default 2 Hz; f_Nyq = 1/(2 Ts)). Why 2 Hz: the modes
//! the bit's velocity weakening drives unstable are the lowest ones (the negative
//! damping s_b enters mode i as s_b·phi_i(N)², and phi_i(N)² falls with the mode number
//! once the BHA inertia makes the bit end nearly a node: on string-field-exp-speed3 the
//! first three modes, 0.14-1.1 Hz, are the ones `stickslip modes` shows negatively damped);
//! the issue's band for the top impedance is 0.01-5 Hz, and a supervisory loop at Ts =
//! 0.05 s cannot act usefully above ~2 Hz (5 samples per period). Independent of the
//! friction slopes, the shapes are computed once per run; a re-linearisation only
//! changes the projected damping.
//!
//! # The reduced model (Galerkin on the kept modes)
//! phi = Phi q (Phi: N+1 x (r+1), column 0 rigid). Projecting:
//! ```text
//! q'' + Xi q' + Omega² q = Phi' [e_0 (k_m u - d_r) - e_N d_b - f],   Xi = Phi' D_s Phi  (full r+1 x r+1)
//! ```
//! State x = (q_1..q_r, v_0..v_r, d_r, d_b), v = q' (the rigid angle q_0 enters nothing and
//! is left out), 2 r + 3 states. Outputs: surface speed phi_0' = Phi[0,:] v, bit speed
//! Phi[N,:] v, surface torque k_0 (Phi[0,:] - Phi[1,:]) q. The damping coupling Xi is
//! kept in full between the kept modes (non-proportional: the slopes sit at the ends).
//!
//! # Truncation error
//! For the undamped chain (D_s = 0) the transfer function from the motor torque to an
//! output is the modal sum G(jw) = sum_i c_i b_i / (omega_i² - w²) (times jw for a speed
//! output), b_i = k_m phi_i(0), c_i = phi_i(node) (speeds) or k_0 (phi_i(0) - phi_i(1))
//! (torque), and the reduced model is its first r + 1 terms exactly. The error is the
//! tail E(jw) = sum_{i > r} c_i b_i / (omega_i² - w²). Writing 1/(omega_i² - w²) =
//! 1/omega_i² + w²/(omega_i² (omega_i² - w²)) and bounding only the second part by
//! Cauchy-Schwarz, for w < omega_{r+1}:
//! ```text
//! |E(jw)| <= |R_cb| + (kappa(w) - 1) sqrt(R_c R_b),   kappa = omega_{r+1}² / (omega_{r+1}² - w²),
//! R_fg = sum_{i > r} (phi_i' f)(phi_i' g) / omega_i² = f' G g - sum_{0 < i <= r} (phi_i' f)(phi_i' g) / omega_i²
//! ```
//! (R_c = R_cc, R_b = R_bb, R_cb by polarisation; f, g the load vectors of output and
//! input): the static tail R_cb is exact, the bound is attained as w -> 0,
//! with G = sum_{i >= 1} phi_i phi_i' / omega_i² the chain's flexibility with inertia relief,
//! computed exactly by one O(N) static solve ([`StringModes::residual_flexibility`]): no
//! truncated mode is needed. For a speed output multiply by w; for the step response the
//! tail of a speed is sum c_i b_i sin(omega_i t)/omega_i, bounded by sqrt(T_c R_b) with T_c
//! = sum_{i > r} c_i² = 1/m_node - sum_{i <= r} phi_i(node)² (completeness: sum over all
//! modes of phi_i phi_i' = M^-1). `tests/mpc_modal.rs` checks both bounds against the full
//! chain (tridiagonal frequency response, matrix-exponential step response): on
//! string-field-exp-speed3 (3 modes kept, the next at 2.4 Hz) the measured error reaches
//! 99.99 % of the bound, and the bound is below 2 % of the speed responses and 10 % of
//! the torque response under half the lowest mode.
//!
//! [`ControlContext::string_model`]: crate::control::ControlContext::string_model

use nalgebra::{DMatrix, DVector};
use serde::Deserialize;

use super::linear::{zoh_dyn, LinearModel, Origin};
use super::model::FrictionTangent;
use crate::error::ParamError;
use crate::plant::string::{Chain, StringParams};

fn d_cutoff() -> f64 {
    2.0
}
fn d_max_modes() -> usize {
    12
}

/// The `[modal]` table of an MPC controller file (every key optional).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModalSpec {
    /// Predict with the modal model on the string (false: the equivalent two-inertia
    /// model, the behaviour before issue 19) [true].
    #[serde(default = "d_true")]
    pub enabled: bool,
    /// Modes kept: natural frequency below this, Hz (and below half the Nyquist
    /// frequency 1/(4 Ts)) [2].
    #[serde(default = "d_cutoff")]
    pub cutoff_hz: f64,
    /// At most this many flexible modes [12].
    #[serde(default = "d_max_modes")]
    pub max_modes: usize,
}

fn d_true() -> bool {
    true
}

impl Default for ModalSpec {
    fn default() -> Self {
        Self { enabled: true, cutoff_hz: d_cutoff(), max_modes: d_max_modes() }
    }
}

impl ModalSpec {
    /// Checks the fields (keys relative to `[modal]`).
    pub fn validate(&self) -> Result<(), ParamError> {
        ParamError::check("cutoff_hz", self.cutoff_hz, self.cutoff_hz > 0.0, "must be finite and > 0")?;
        ParamError::check(
            "max_modes",
            self.max_modes as f64,
            (1..=64).contains(&self.max_modes),
            "must be an integer in 1..=64",
        )
    }
}

/// The kept undamped modes of the nominal string (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct StringModes {
    /// The chain.
    pub chain: Chain,
    /// Mode shapes, nodes x (r + 1), mass-normalised; column 0 the rigid rotation.
    pub shapes: DMatrix<f64>,
    /// Natural frequencies, rad/s (omega_0 = 0 for the rigid rotation).
    pub omega: Vec<f64>,
    /// Natural frequency of the first mode left out, rad/s (None when every mode is kept).
    pub first_truncated: Option<f64>,
    /// Slipping side friction per node f_rat·S_i, N·m.
    pub side_slip: Vec<f64>,
    /// The cut-off used, Hz.
    pub cutoff_hz: f64,
}

impl StringModes {
    /// The modes of `sp` below `cutoff_hz` (at most `max_modes`).
    pub fn new(sp: &StringParams, cutoff_hz: f64, max_modes: usize) -> Result<Self, String> {
        let chain = sp.chain();
        let n = chain.nodes();
        let freqs = chain.undamped_frequencies(max_modes + 1);
        let wc = 2.0 * std::f64::consts::PI * cutoff_hz;
        let kept: Vec<f64> = freqs.iter().copied().filter(|&w| w < wc).take(max_modes).collect();
        if kept.is_empty() {
            return Err(format!(
                "no torsional mode below the cut-off {cutoff_hz} Hz (the lowest is {:.4} Hz)",
                freqs.first().map_or(f64::NAN, |w| w / (2.0 * std::f64::consts::PI))
            ));
        }
        let first_truncated = freqs.get(kept.len()).copied();
        let r = kept.len();
        let mut shapes = DMatrix::zeros(n, r + 1);
        let mtot: f64 = chain.m.iter().sum();
        shapes.column_mut(0).fill(1.0 / mtot.sqrt());
        for (j, &w) in kept.iter().enumerate() {
            let shape = mode_shape(&chain, w);
            shapes.column_mut(j + 1).copy_from(&shape);
        }
        let mut omega = vec![0.0];
        omega.extend(kept);
        let f_rat = sp.well.as_ref().map_or(0.0, |w| w.friction_ratio);
        let side_slip = sp.side_friction_limits().iter().map(|s| f_rat * s).collect();
        Ok(Self { chain, shapes, omega, first_truncated, side_slip, cutoff_hz })
    }

    /// Number of flexible modes kept r.
    pub fn flexible(&self) -> usize {
        self.omega.len() - 1
    }

    /// Sum over the flexible modes of all orders of (phi_i' f)² / omega_i² = f' G f (G the
    /// flexibility with inertia relief), by one static solve: the load f balanced by the
    /// rigid-body inertia force, element torques by summation, twists by division,
    /// angles M-orthogonalised to the rigid rotation.
    pub fn flexibility(&self, f: &[f64]) -> f64 {
        let ch = &self.chain;
        let n = ch.nodes();
        let mtot: f64 = ch.m.iter().sum();
        let ftot: f64 = f.iter().sum();
        let mut u = vec![0.0; n];
        let mut tau = 0.0;
        for i in 0..n - 1 {
            tau += f[i] - ch.m[i] * ftot / mtot;
            u[i + 1] = u[i] - tau / ch.k[i];
        }
        let mean: f64 = u.iter().zip(&ch.m).map(|(u, m)| u * m).sum::<f64>() / mtot;
        u.iter().zip(f).map(|(u, f)| (u - mean) * f).sum()
    }

    /// The residual flexibility R_f = sum over the modes left out of (phi_i' f)²/omega_i²
    /// (module docs), >= 0 up to rounding.
    pub fn residual_flexibility(&self, f: &[f64]) -> f64 {
        let kept: f64 = (1..self.omega.len())
            .map(|i| {
                let c: f64 = self.shapes.column(i).iter().zip(f).map(|(p, f)| p * f).sum();
                c * c / (self.omega[i] * self.omega[i])
            })
            .sum();
        (self.flexibility(f) - kept).max(0.0)
    }

    /// The load vector of the surface-torque output: k_0 (e_0 - e_1) (phi' f = the torque).
    pub fn torque_load(&self) -> Vec<f64> {
        let mut f = vec![0.0; self.chain.nodes()];
        f[0] = self.chain.k[0];
        f[1] = -self.chain.k[0];
        f
    }

    /// Sum over the modes left out of phi_i(node)² = 1/m_node - sum over the kept ones.
    pub fn residual_participation(&self, node: usize) -> f64 {
        let kept: f64 = self.shapes.row(node).iter().map(|p| p * p).sum();
        (1.0 / self.chain.m[node] - kept).max(0.0)
    }

    /// The reduced linear model with end-friction tangents `rotary`, `bit` at `omega0`,
    /// WOB `wob0`, bit friction per N of WOB `wob_gain` (0 without the WOB input), motor
    /// constant `k_m`, sample time `ts`.
    pub fn linear_model(
        &self,
        tangents: (FrictionTangent, FrictionTangent),
        omega0: f64,
        wob: (f64, f64),
        k_m: f64,
        ts: f64,
    ) -> LinearModel {
        let (rotary, bit) = tangents;
        let (wob0, wob_gain) = wob;
        let ch = &self.chain;
        let nn = ch.nodes();
        let last = nn - 1;
        let r = self.flexible();
        let m = r + 1;
        let np = r + m;
        let n = np + 2;
        let (dr, db) = (np, np + 1);
        let phi = &self.shapes;
        // damping to the ground with the slopes at the ends
        let mut d = ch.d.clone();
        d[0] += rotary.slope;
        d[last] += bit.slope;
        let mut xi = DMatrix::zeros(m, m);
        for a in 0..m {
            for b in a..m {
                let mut s = 0.0;
                for i in 0..nn {
                    s += phi[(i, a)] * d[i] * phi[(i, b)];
                }
                if ch.c_e != 0.0 {
                    for j in 0..nn - 1 {
                        s += ch.c_e * (phi[(j, a)] - phi[(j + 1, a)]) * (phi[(j, b)] - phi[(j + 1, b)]);
                    }
                }
                xi[(a, b)] = s;
                xi[(b, a)] = s;
            }
        }
        // constant torques: tangent offsets at the ends, slipping side friction everywhere
        let mut f = self.side_slip.clone();
        f[0] += rotary.offset(omega0);
        f[last] += bit.offset(omega0);
        let proj = |v: &[f64], j: usize| -> f64 { (0..nn).map(|i| phi[(i, j)] * v[i]).sum() };
        let mut ac = DMatrix::zeros(n, n);
        let mut bc = DVector::zeros(n);
        let mut ec = DVector::zeros(n);
        let mut bwc = DVector::zeros(n);
        let mut c_wr = DVector::zeros(n);
        let mut c_wb = DVector::zeros(n);
        let mut c_tq = DVector::zeros(n);
        let mut noise_in = DMatrix::zeros(n, 4);
        for i in 1..m {
            ac[(i - 1, r + i)] = 1.0;
            c_tq[i - 1] = ch.k[0] * (phi[(0, i)] - phi[(1, i)]);
        }
        for j in 0..m {
            let row = r + j;
            if j >= 1 {
                ac[(row, j - 1)] = -self.omega[j] * self.omega[j];
            }
            for l in 0..m {
                ac[(row, r + l)] = -xi[(j, l)];
            }
            ac[(row, dr)] = -phi[(0, j)];
            ac[(row, db)] = -phi[(last, j)];
            bc[row] = k_m * phi[(0, j)];
            ec[row] = -proj(&f, j);
            bwc[row] = -wob_gain * phi[(last, j)];
            c_wr[row] = phi[(0, j)];
            c_wb[row] = phi[(last, j)];
            c_tq[row] = ch.c_e * (phi[(0, j)] - phi[(1, j)]);
            noise_in[(row, 0)] = phi[(0, j)];
            noise_in[(row, 1)] = phi[(last, j)];
        }
        noise_in[(dr, 2)] = 1.0;
        noise_in[(db, 3)] = 1.0;
        // equilibrium (module docs of `linear`): flexible q_i from the static balance
        let damping_sum: f64 = d.iter().sum();
        let offset_sum: f64 = f.iter().sum();
        let mut load_r = d.iter().map(|v| -v).collect::<Vec<_>>();
        load_r[0] += damping_sum;
        let mut load_one = f.iter().map(|v| -v).collect::<Vec<_>>();
        load_one[0] += offset_sum;
        let mut load_db = vec![0.0; nn];
        load_db[0] += 1.0;
        load_db[last] -= 1.0;
        let mut xs_r = DVector::zeros(np);
        let mut xs_one = DVector::zeros(np);
        let mut xs_db = DVector::zeros(np);
        for i in 1..m {
            let w2 = self.omega[i] * self.omega[i];
            xs_r[i - 1] = proj(&load_r, i) / w2;
            xs_one[i - 1] = proj(&load_one, i) / w2;
            xs_db[i - 1] = proj(&load_db, i) / w2;
        }
        xs_r[r] = 1.0 / phi[(0, 0)];
        let (a, cols) = zoh_dyn(&ac, &[&bc, &ec, &bwc], ts);
        let [b, e, bw]: [DVector<f64>; 3] = cols.try_into().expect("three columns");
        LinearModel {
            origin: Origin::Modal,
            np,
            ac,
            bc,
            ec,
            bwc,
            a,
            b,
            e,
            bw,
            c_wr,
            c_wb,
            c_tq,
            noise_in,
            xs_r,
            xs_one,
            xs_db,
            ts,
            omega0,
            wob0,
            rotary,
            bit,
            wob_gain,
            damping_sum,
            offset_sum,
            k_m,
            top_damping: ch.d[0],
        }
    }
}

/// The mass-normalised shape of the free chain's mode at natural frequency `w` (rad/s)
/// by the exact recurrence (module docs), phi_0 > 0.
pub fn mode_shape(chain: &Chain, w: f64) -> DVector<f64> {
    let n = chain.nodes();
    let mut phi = DVector::zeros(n);
    phi[0] = 1.0;
    let mut tau = 0.0;
    let w2 = w * w;
    for i in 0..n - 1 {
        tau += w2 * chain.m[i] * phi[i];
        phi[i + 1] = phi[i] - tau / chain.k[i];
    }
    let norm: f64 = phi.iter().zip(&chain.m).map(|(p, m)| p * p * m).sum::<f64>().sqrt();
    phi / norm
}
