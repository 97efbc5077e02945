//! The paper's literal fixed-step Karnopp scheme on the lumped chain: classical RK4 at
//! a fixed step h on the n-element string ([`crate::plant::string`]) with the Karnopp
//! friction (5)/(7) and its zero-velocity band D_v at node 0 (rotary) and node N (bit);
//! the interior nodes are smooth. It cross-checks the exact solvers
//! ([`super::string_solver::ChainSolver`], [`super::solver::EventSolver`]); on the
//! one-element chain ([`Chain::two_inertia`]) it is the paper's scheme on the 2-DOF model
//! (4), operation for operation (`solver = "fixed-step"` on the two-inertia model runs it;
//! `tests/string_fixed_step.rs` checks it bit for bit against RK4 written out on (4)).
//!
//! # Model
//! Integrated vector y = (phi_0..phi_N, w_0..w_N, E_in, E_visc, E_fric) (rad, rad/s, J),
//! 2(N+1) + 3 entries. With the element torques s_j = c_e (w_j - w_{j+1}) + k_e (phi_j - phi_{j+1})
//! (N·m), the external torques of the end nodes (eq. (6) for N = 1) are
//! T_e,0 = T_m - s_0 - d_0 w_0 and T_e,N = s_{N-1} - d_N w_N; the friction torques are
//! T_f = [`Friction::karnopp`](crate::plant::Friction::karnopp)(w, T_e) at both ends, and
//! m_0 w_0' = T_e,0 - T_f,0,  m_i w_i' = s_{i-1} - s_i - d_i w_i (0 < i < N),  m_N w_N' = T_e,N - T_f,N,
//! E_in' = T_m w_0, E_visc' = Σ c_e (w_i - w_{i+1})² + Σ d_i w_i², E_fric' = T_f,0 w_0 + T_f,N w_N.
//! The energy quadratures are RK4 states, so E_in = ΔE_stored + E_visc + E_fric closes to
//! the RK4 truncation error (O(h^4) globally) plus round-off, as on the 2-DOF model.
//!
//! # Step limits
//! * Band: an explicit step resolves |w| < D_v at an end only when h <= D_v·m_end/T_s
//!   (m_0 = J_r + J_e/2, m_N = J_b + J_e/2): see [`ChainFixedStepSolver::max_resolving_step`];
//!   the loop warns when the step is larger.
//! * Stability: RK4 is stable when h·λ lies in its stability region for every eigenvalue
//!   λ of the linearised chain (|R(z)| <= 1, R(z) = 1 + z + z²/2 + z³/6 + z⁴/24; the
//!   region reaches 2√2 = 2.83 on the imaginary axis, 2.785 on the negative real axis and
//!   2.6156 at its narrowest in the left half-plane, near 122.5°). The highest torsional
//!   mode of an N-element chain is near 2N·c/L rad/s, so h must stay below about
//!   1.4·L/(N·c) ([`max_stable_step`]); the engine refuses a larger `sim.step` before the run (`engine::build::check_solver`).
//!
//! An explicit step changes a speed by about (torque/J)·h, so the band |w| < D_v is only
//! resolved when h·a_max < 2·D_v, with a_max <= (|T_e| + f_max)/J <= 2·T_s/J near a
//! stick: h <= D_v·J/T_s. With D_v = 1e-6 and the laboratory bit (J_b = 0.0318,
//! T_s,b = 8 N·m) that is h <= 4e-9 s; a larger step jumps the band and the bit never
//! sticks (a silently wrong answer), which is why the loop warns.

use super::solver::{PlantSolver, SolverStats, Stop};
use crate::error::SimError;
use crate::plant::drillstring::ix;
use crate::plant::string::{Chain, StringParams};
use crate::plant::{Friction, HeldInput, Mode, Modes, NY};

/// Chains of at most this many nodes get the exact eigenvalues in [`max_stable_step`];
/// longer ones the rigorous bound of [`Chain::norm_bound`].
const EXACT_EIGEN_NODES: usize = 160;

/// RK4's stability function R(z) = 1 + z + z²/2 + z³/6 + z⁴/24, as |R(z)|².
fn rk4_gain_sq(re: f64, im: f64) -> f64 {
    // Horner on complex numbers.
    let (mut a, mut b) = (1.0 / 24.0, 0.0);
    for c in [1.0 / 6.0, 0.5, 1.0, 1.0] {
        let (na, nb) = (a * re - b * im + c, a * im + b * re);
        a = na;
        b = nb;
    }
    a * a + b * b
}

/// Radius of RK4's stability region along the ray of angle `theta` (rad, measured from
/// the positive real axis; angles below pi/2 are taken as pi/2, the imaginary axis):
/// the first r > 0 with |R(r e^{i theta})| > 1, to ~1e-12.
fn rk4_radius(theta: f64) -> f64 {
    let th = theta.clamp(std::f64::consts::FRAC_PI_2, std::f64::consts::PI);
    let (c, s) = (th.cos(), th.sin());
    let inside = |r: f64| rk4_gain_sq(r * c, r * s) <= 1.0;
    // The region's boundary lies between 2.6 and 3.0 on every ray of the left half-plane;
    // scan outwards from inside (a ray may touch the boundary before: take the first exit).
    let mut lo = 0.0;
    while lo < 4.0 && inside(lo + 0.01) {
        lo += 0.01;
    }
    let mut hi = lo + 0.01;
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if inside(mid) {
            lo = mid
        } else {
            hi = mid
        }
    }
    lo
}

/// The narrowest radius of RK4's stability region over the closed left half-plane
/// (2.6156 near 122.5°), computed once on a grid of 0.05° and polished.
fn rk4_radius_min() -> f64 {
    static R: std::sync::OnceLock<f64> = std::sync::OnceLock::new();
    *R.get_or_init(|| {
        let n = 1800;
        let th = |k: usize| std::f64::consts::FRAC_PI_2 * (1.0 + k as f64 / n as f64);
        let kmin = (0..=n).min_by(|&a, &b| rk4_radius(th(a)).total_cmp(&rk4_radius(th(b)))).unwrap_or(0);
        // Golden-section polish on the neighbouring cells, then a margin for the grid.
        let (mut a, mut b) = (th(kmin.saturating_sub(1)), th((kmin + 1).min(n)));
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..60 {
            let (x1, x2) = (b - g * (b - a), a + g * (b - a));
            if rk4_radius(x1) < rk4_radius(x2) {
                b = x2
            } else {
                a = x1
            }
        }
        rk4_radius(0.5 * (a + b)) * (1.0 - 1e-9)
    })
}

/// RK4's stability limit on a chain: the largest fixed step (s) for which h·λ lies in
/// RK4's stability region for every eigenvalue λ of the linearised chain (both ends
/// free, friction slopes 0, as [`Chain::linear_matrix`]), and the largest |λ| (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StabilityLimit {
    /// Largest stable step, s.
    pub step: f64,
    /// Largest eigenvalue modulus |λ|, rad/s (a bound on it for long chains).
    pub lambda_max: f64,
    /// True when computed from the exact eigenvalues (chains of at most 160 nodes);
    /// false: from the bound ||A|| <= [`Chain::norm_bound`] and the region's narrowest
    /// radius 2.6156 (conservative by at most ~8%).
    pub exact: bool,
}

/// RK4's stability limit of a chain (see [`StabilityLimit`]).
///
/// Exact path: the eigenvalues of [`Chain::linear_matrix`]`(0, 0)` (nalgebra, as
/// `stickslip modes`); each nonzero λ limits h to r(arg λ)/|λ| with r the region's radius
/// along that ray (eigenvalues with Re λ >= 0, i.e. undamped modes up to round-off, are
/// taken on the imaginary axis, radius 2√2). The zero (rigid-body) eigenvalue is
/// harmless (R(0) = 1). Bound path: h = 2.6156/[`Chain::norm_bound`].
///
/// What it leaves out: a stuck end (inside the Karnopp band the end's acceleration is 0)
/// constrains one node, which by eigenvalue interlacing lowers the top frequency; the
/// negative slope of a decaying slip law is a (physical) instability at low slip speed,
/// not a limit of the step.
pub fn max_stable_step(chain: &Chain) -> StabilityLimit {
    if chain.nodes() <= EXACT_EIGEN_NODES {
        let ev = chain.linear_matrix(0.0, 0.0).complex_eigenvalues();
        let scale = ev.iter().map(|z| z.norm()).fold(0.0, f64::max);
        let mut step = f64::INFINITY;
        for z in ev.iter().filter(|z| z.norm() > 1e-12 * scale) {
            step = step.min(rk4_radius(z.im.abs().atan2(z.re)) / z.norm());
        }
        StabilityLimit { step, lambda_max: scale, exact: true }
    } else {
        let a = chain.norm_bound();
        StabilityLimit { step: rk4_radius_min() / a, lambda_max: a, exact: false }
    }
}

/// Classical RK4 at a fixed step on the lumped chain with Karnopp friction at both ends
/// (see the module docs). Steps land on every stop: `advance(t_stop)` takes full steps h
/// and a last shorter step to t_stop.
#[derive(Debug, Clone)]
pub struct ChainFixedStepSolver {
    chain: Chain,
    inv_m: Vec<f64>,
    /// Nodes N + 1.
    n: usize,
    h: f64,
    t: f64,
    input: HeldInput,
    /// y (see the module docs), and the work buffers of a step (allocated once).
    y: Vec<f64>,
    y_new: Vec<f64>,
    k: Vec<f64>,
    acc: Vec<f64>,
    stage: Vec<f64>,
    /// Element torques of a right-hand side (N entries).
    elem: Vec<f64>,
    modes: Modes,
    steps: u64,
    events: u64,
    last_dw: f64,
}

impl ChainFixedStepSolver {
    /// RK4 at step `h` (s) on `chain`.
    pub fn new(chain: Chain, h: f64) -> Self {
        let n = chain.nodes();
        let len = 2 * n + 3;
        ChainFixedStepSolver {
            inv_m: chain.m.iter().map(|m| 1.0 / m).collect(),
            chain,
            n,
            h,
            t: 0.0,
            input: HeldInput { t_m: 0.0, rotary: Friction::none(), bit: Friction::none() },
            y: vec![0.0; len],
            y_new: vec![0.0; len],
            k: vec![0.0; len],
            acc: vec![0.0; len],
            stage: vec![0.0; len],
            elem: vec![0.0; n - 1],
            modes: Modes { r: Mode::Stuck, b: Mode::Stuck },
            steps: 0,
            events: 0,
            last_dw: 0.0,
        }
    }

    /// The solver of the n-element string at step `h` (s).
    pub fn for_string(p: &StringParams, h: f64) -> Self {
        Self::new(p.chain(), h)
    }

    /// The chain being solved.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// Node speeds w_0..w_N at the current time, rad/s.
    pub fn node_speeds(&self) -> Vec<f64> {
        self.y[self.n..2 * self.n].to_vec()
    }

    /// Node angles phi_0..phi_N at the current time, rad.
    pub fn node_angles(&self) -> Vec<f64> {
        self.y[..self.n].to_vec()
    }

    /// Largest step resolving the Karnopp band at both ends of `chain` under `input`:
    /// min over the ends of D_v·m_end/T_s, s (infinite for a frictionless end).
    pub fn max_resolving_step(chain: &Chain, input: &HeldInput) -> f64 {
        let end = |f: &Friction, m: f64| if f.t_s > 0.0 { f.d_v * m / f.t_s } else { f64::INFINITY };
        end(&input.rotary, chain.m[0]).min(end(&input.bit, chain.m[chain.nodes() - 1]))
    }

    /// External torques (T_e,0, T_e,N) of the end nodes at state `y`, N·m, written as
    /// [`crate::plant::Drillstring::external_torques`] (same operations for N = 1).
    #[inline(always)]
    fn external_torques(&self, y: &[f64]) -> (f64, f64) {
        let (n, c) = (self.n, &self.chain);
        let (phi, w) = (&y[..n], &y[n..2 * n]);
        let top = c.c_e * (w[0] - w[1]) + c.k[0] * (phi[0] - phi[1]);
        let l = n - 1;
        let bot = c.c_e * (w[l - 1] - w[l]) + c.k[l - 1] * (phi[l - 1] - phi[l]);
        (self.input.t_m - top - c.d[0] * w[0], bot - c.d[l] * w[l])
    }

    /// Right-hand side of the chain with Karnopp friction at both ends (module docs);
    /// `s` (N entries) receives the element torques s_j, N·m.
    ///
    /// The two viscous sums run on four interleaved partial sums (element j, node i into
    /// lane j mod 4, i mod 4; the lanes added in order, elements first), which breaks the
    /// serial dependency of one accumulator; for N = 1 this is the 2-DOF's
    /// c(w_r - w_b)² + c_r w_r² + c_b w_b² operation for operation (the empty lanes add +0).
    #[inline(always)]
    fn rhs(&self, y: &[f64], dy: &mut [f64], s: &mut [f64]) {
        let (n, c) = (self.n, &self.chain);
        let l = n - 1;
        let (phi, w) = (&y[..n], &y[n..2 * n]);
        let (ce, kv) = (c.c_e, &c.k);
        let mut ev = [0.0; 4];
        let m = n - 1;
        let (wa, wb, pa, pb) = (&w[..m], &w[1..], &phi[..m], &phi[1..]);
        let full = m / 4 * 4;
        for (((((sc, wa), wb), pa), pb), kc) in s[..full]
            .chunks_exact_mut(4)
            .zip(wa.chunks_exact(4))
            .zip(wb.chunks_exact(4))
            .zip(pa.chunks_exact(4))
            .zip(pb.chunks_exact(4))
            .zip(kv[..full].chunks_exact(4))
        {
            for q in 0..4 {
                let dwj = wa[q] - wb[q];
                sc[q] = ce * dwj + kc[q] * (pa[q] - pb[q]);
                ev[q] += ce * dwj * dwj;
            }
        }
        for j in full..m {
            let dwj = wa[j] - wb[j];
            s[j] = ce * dwj + kv[j] * (pa[j] - pb[j]);
            ev[j - full] += ce * dwj * dwj;
        }
        // External torques as Drillstring::external_torques (eq. (6) for N = 1).
        let te = (self.input.t_m - s[0] - c.d[0] * w[0], s[l - 1] - c.d[l] * w[l]);
        let tf0 = self.input.rotary.karnopp(w[0], te.0);
        let tfn = self.input.bit.karnopp(w[l], te.1);
        dy[..n].copy_from_slice(w);
        let (dw, de) = dy[n..].split_at_mut(n);
        dw[0] = (te.0 - tf0) / c.m[0];
        let inner = dw[1..l].iter_mut().zip(s.windows(2)).zip(&c.d[1..l]).zip(&w[1..l]).zip(&self.inv_m[1..l]);
        for ((((a, sw), d), wi), im) in inner {
            *a = (sw[0] - sw[1] - d * wi) * im;
        }
        dw[l] = (te.1 - tfn) / c.m[l];
        let mut nv = [0.0; 4];
        let full = n / 4 * 4;
        for (dc, wc) in c.d[..full].chunks_exact(4).zip(w[..full].chunks_exact(4)) {
            for q in 0..4 {
                nv[q] += dc[q] * wc[q] * wc[q];
            }
        }
        for i in full..n {
            nv[i - full] += c.d[i] * w[i] * w[i];
        }
        de[0] = self.input.t_m * w[0];
        de[1] = ev[0] + ev[1] + ev[2] + ev[3] + nv[0] + nv[1] + nv[2] + nv[3];
        de[2] = tf0 * w[0] + tfn * w[l];
    }

    /// One RK4 step of length `h` from `self.y` into `self.y_new`: classical RK4, stage by
    /// stage y + (h/2)·k1, y + (h/2)·k2, y + h·k3, then y + h/6·(k1 + 2k2 + 2k3 + k4)
    /// component by component (the accumulator adds 2k2 and 2k3 to k1 in that order).
    fn rk4(&mut self, h: f64) {
        let mut k = std::mem::take(&mut self.k);
        let mut acc = std::mem::take(&mut self.acc);
        let mut stage = std::mem::take(&mut self.stage);
        let mut s = std::mem::take(&mut self.elem);
        self.rhs(&self.y, &mut k, &mut s);
        for ((a, st), (y, k)) in acc.iter_mut().zip(stage.iter_mut()).zip(self.y.iter().zip(&k)) {
            *a = *k;
            *st = y + 0.5 * h * k;
        }
        for c in [0.5 * h, h] {
            self.rhs(&stage, &mut k, &mut s);
            for ((a, st), (y, k)) in acc.iter_mut().zip(stage.iter_mut()).zip(self.y.iter().zip(&k)) {
                *a += 2.0 * k;
                *st = y + c * k;
            }
        }
        self.rhs(&stage, &mut k, &mut s);
        for (out, (y, (a, k))) in self.y_new.iter_mut().zip(self.y.iter().zip(acc.iter().zip(&k))) {
            *out = y + h / 6.0 * (a + k);
        }
        self.k = k;
        self.acc = acc;
        self.stage = stage;
        self.elem = s;
    }

    /// Modes under the literal Karnopp band, as [`crate::plant::Drillstring::karnopp_modes`]:
    /// stuck when |w| < D_v and |T_e| <= T_s, else slipping in the direction of w (or of
    /// T_e inside the band).
    fn karnopp_modes(&self, y: &[f64]) -> Modes {
        let te = self.external_torques(y);
        let l = 2 * self.n - 1;
        Modes { r: Mode::karnopp(y[self.n], te.0, &self.input.rotary), b: Mode::karnopp(y[l], te.1, &self.input.bit) }
    }

    fn state_of(&self, y: &[f64]) -> [f64; NY] {
        let n = self.n;
        let e = 2 * n;
        [y[0], y[n], y[n - 1], y[e - 1], y[e], y[e + 1], y[e + 2]]
    }

    fn state4_of(&self, y: &[f64]) -> [f64; 4] {
        let s = self.state_of(y);
        [s[0], s[1], s[2], s[3]]
    }
}

impl PlantSolver for ChainFixedStepSolver {
    /// Starts at (t0, y0). Interior nodes get angles and speeds interpolated linearly
    /// between the ends (the static twist of a string without distributed load), as the
    /// exact chain solver does.
    fn reset(&mut self, t0: f64, _t_end: f64, y0: [f64; NY], input: HeldInput) -> Modes {
        let n = self.n;
        self.input = input;
        self.t = t0;
        let (phi, rest) = self.y.split_at_mut(n);
        crate::plant::string::start_from_ends(&y0, phi, &mut rest[..n]);
        self.y[2 * n..].copy_from_slice(&y0[ix::E_IN..]);
        self.steps = 0;
        self.events = 0;
        self.last_dw = 0.0;
        self.modes = self.karnopp_modes(&self.y);
        self.modes
    }

    fn set_input(&mut self, input: HeldInput) -> bool {
        self.input = input;
        let m = self.karnopp_modes(&self.y);
        let changed = m != self.modes;
        if changed {
            self.events += 1;
        }
        self.modes = m;
        changed
    }

    fn advance(&mut self, t_stop: f64) -> Result<Stop, SimError> {
        let wb = 2 * self.n - 1;
        while self.t < t_stop {
            // Land exactly on t_stop (sample instants are multiples of h by validation;
            // the guard absorbs round-off).
            let remaining = t_stop - self.t;
            let h = if remaining < self.h * (1.0 + 1e-9) { remaining } else { self.h };
            self.rk4(h);
            self.steps += 1;
            if !self.y_new.iter().all(|v| v.is_finite()) {
                return Err(SimError::NonFinite { t: self.t + h, state: self.state4_of(&self.y_new) });
            }
            self.t = if h == remaining { t_stop } else { self.t + h };
            let dw = self.y_new[wb] - self.y[wb];
            let turned = dw != 0.0 && self.last_dw != 0.0 && (dw < 0.0) != (self.last_dw < 0.0);
            if dw != 0.0 {
                self.last_dw = dw;
            }
            std::mem::swap(&mut self.y, &mut self.y_new);
            let m = self.karnopp_modes(&self.y);
            if m != self.modes {
                let before = self.modes;
                self.modes = m;
                self.events += 1;
                return Ok(Stop::Event { t: self.t, before, after: m });
            }
            if turned && m.b != Mode::Stuck {
                // Report the extremum at the first step end after the turn (late by < h).
                return Ok(Stop::Extremum);
            }
        }
        Ok(Stop::Reached)
    }

    fn time(&self) -> f64 {
        self.t
    }
    fn state(&self) -> [f64; NY] {
        self.state_of(&self.y)
    }
    fn modes(&self) -> Modes {
        self.modes
    }
    fn stats(&self) -> SolverStats {
        SolverStats { steps: self.steps, rejected: 0, rhs: 4 * self.steps, events: self.events, restarts: 0 }
    }
    fn input(&self) -> HeldInput {
        self.input
    }
    /// Torque of the top element k_e (phi_0 - phi_1) + c_e (w_0 - w_1), N·m (eq. (6) for N = 1).
    fn surface_torque(&self) -> f64 {
        let (n, c) = (self.n, &self.chain);
        c.k[0] * (self.y[0] - self.y[1]) + c.c_e * (self.y[n] - self.y[n + 1])
    }
    /// Kinetic + elastic energy, J. On the one-element chain in the 2-DOF order
    /// (½J_r)·w_r² + (½J_b)·w_b² + ((½k)·d)·d (`Drillstring::stored_energy`), so that the
    /// literal scheme on model (4) records the same energies bit for bit.
    fn stored_energy(&self) -> f64 {
        let (n, c) = (self.n, &self.chain);
        if n == 2 {
            let d = self.y[0] - self.y[1];
            return 0.5 * c.m[0] * self.y[2].powi(2) + 0.5 * c.m[1] * self.y[3].powi(2) + 0.5 * c.k[0] * d * d;
        }
        c.stored_energy(&self.y[..n], &self.y[n..2 * n])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rk4_region_radii() {
        // |R(iy)|² = 1 - y^6/72 + y^8/576: the imaginary-axis limit is y² = 8.
        assert!((rk4_radius(std::f64::consts::FRAC_PI_2) - 8f64.sqrt()).abs() < 1e-9);
        // Negative real axis: R(x) decreases from 1 at x = 0 to its minimum and is back at
        // 1 where x + x²/2 + x³/6 + x⁴/24 = 0, i.e. x³ + 4x² + 12x + 24 = 0, x ≈ -2.7853.
        let x = -rk4_radius(std::f64::consts::PI);
        let r = 1.0 + x + x * x / 2.0 + x.powi(3) / 6.0 + x.powi(4) / 24.0;
        assert!((r - 1.0).abs() < 1e-9 && (x + 2.7853).abs() < 1e-4, "{x} {r}");
        let m = rk4_radius_min();
        assert!((m - 2.6156).abs() < 1e-4, "{m}");
    }

    #[test]
    fn the_bound_path_is_conservative_and_close() {
        // Bound: h = 2.6156/norm_bound <= the exact limit (the bound exceeds every |lambda|
        // and 2.6156 is the narrowest radius), and for a lightly damped chain within ~8%
        // (2.6156 against 2√2 on the imaginary axis; Gershgorin is tight at the top mode).
        for n in [10, 60, 150] {
            let chain = StringParams { elements: n, ..StringParams::field_5in_3000m() }.chain();
            let exact = max_stable_step(&chain);
            let bound = rk4_radius_min() / chain.norm_bound();
            assert!(exact.exact && bound <= exact.step && bound > 0.9 * exact.step, "{n}: {bound} {exact:?}");
        }
        let long = StringParams { elements: 400, ..StringParams::field_5in_3000m() }.chain();
        let lim = max_stable_step(&long);
        assert!(!lim.exact && lim.step == rk4_radius_min() / long.norm_bound());
    }
}
