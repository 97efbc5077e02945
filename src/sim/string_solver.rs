//! Exact event-driven solver of a lumped chain with dry friction at both ends: the
//! n-element string ([`crate::plant::string`]) and, as the chain with one element, the
//! paper's two-inertia model (4).
//!
//! # Method
//! Between events every mode is an ODE x' = A x + b(t) of dimension 2(N+1) with A
//! constant (stuck ends have their speed row removed: w = 0 exactly) and b(t) the motor
//! torque at node 0 and the slip friction at the slipping ends. The solver propagates it
//! with a **truncated Taylor series of high degree** (the action of the matrix
//! exponential by Taylor series, as in Al-Mohy & Higham, "Computing the action of the
//! matrix exponential", SIAM J. Sci. Comput. 33 (2011)): the coefficients follow from the
//! recurrence x_{k+1} = (A x_k + b_k)/(k+1), evaluated with the banded structure of A
//! (no matrix is formed). The friction coefficients b_k of the decaying laws come from
//! the exact recurrences of exp(-gamma|w(t)|) and 1/(1 + gamma|w(t)|) (automatic
//! differentiation of the law along the speed's series); the Coulomb law gives a constant.
//!
//! # Error bound
//! Linear part (every mode with Coulomb laws, hence all of the paper's Coulomb cases):
//! in the energy norm ||A|| <= a = [`Chain::norm_bound`], so the remainder of the degree-K
//! series over a step h obeys ||R_K|| <= rho^{K+1}/(K+1)! / (1 - rho/(K+2)) (||x_0|| + h||b||)
//! with rho = a·h. The solver takes h <= rho_max/a (rho_max = 6.56, the largest rho for which
//! the bound at K = 40 is <= 1.1e-16; 2.0 for chains of at most 8 nodes, whose many samples
//! per step are cheaper to evaluate on a lower degree) and the smallest K <= 40 meeting the
//! bound: the propagation is exact to rounding. The largest Taylor term is at most
//! max_k rho^k/k! <= 80 times ||x||, so rounding in the sum costs at most ~1e-14 relative per
//! step (far less for the slow modes that carry the energy). Decaying laws: the friction
//! series is checked with the standard Jorba-Zou estimate |F_K| h^K <= 1e-16·max(T_s, 1 N·m) on
//! its last two coefficients (the step is shortened until it holds), an asymptotic, not a
//! rigorous, bound of the truncation error of the friction input.
//!
//! # Events and dense output
//! The step's Taylor polynomial is the exact dense output. Guards (a slipping end's
//! speed reaching 0; a stuck end's external torque reaching ±T_s) are polynomials in
//! θ = (t - t0)/h; their first crossing on [0, 1] is found by Bernstein-coefficient
//! exclusion and subdivision (convex hull: no crossing inside a step can be missed, a
//! dip of the speed below zero and back included) and polished to ~1e-16 in θ
//! (bisection; on chains of at most 8 nodes safeguarded Newton steps first). A crossing
//! whose excursion never exceeds 1e-12 rad/s (speed guards) or
//! 1e-12·max(T_s, 1) N·m (torque guards) is round-off, as in [`super::events`].
//! Exact bit-speed extrema: in each interval between two stops (samples, events) the
//! solver reports the largest interior local maximum and the smallest interior local
//! minimum of w_N (when they exceed the interval's end values) as [`Stop::Extremum`]
//! rows, so the window's max/min of the bit speed are exact while the high-frequency
//! ripple of a long string does not flood the trace with rows.
//!
//! # Fast path (short chains, affine modes)
//! On chains of at most 8 nodes (the two-inertia model), a mode whose ends are stuck or
//! slip under the Coulomb law is affine: a step is then first tried with the cached
//! exact exponential of the mode and its Van Loan dissipation matrix ([`super::affine`]),
//! which is accepted only when a rigorous Hermite bound excludes every guard crossing and
//! bit-speed extremum inside the step; otherwise (and for step lengths not seen twice,
//! such as the rest of a sample interval after an event) the Taylor step below is taken.
//! In affine modes steps end at every stop. `sim.solver = "exact"` selects this solver
//! for the two-inertia model.
//!
//! Energies: E_in = ∫T_m w_0 dt = T_m·Δphi_0 and (Coulomb) ∫T_f w dt = T_f·Δphi are exact;
//! the viscous dissipation ∫Σ d_i w_i² + c_e Σ(w_i - w_{i+1})² dt and the decaying-law
//! friction work are integrated exactly on the step polynomials (products of the series).

// Index loops over parallel coefficient arrays read better than zipped iterators in most
// places here (the two hot polynomial loops are zipped slices, so that they vectorise).
#![allow(clippy::needless_range_loop)]

use std::collections::VecDeque;

use super::affine::AffineCache;
use super::events::{Body, GuardKind, EPS_SPEED, EPS_TORQUE_REL};
use super::solver::{PlantSolver, SolverStats, Stop};
use crate::error::SimError;
use crate::plant::drillstring::ix;
use crate::plant::string::{Chain, StringParams};
use crate::plant::{Friction, HeldInput, Mode, Modes, PlantParams, SlipLaw, NY};

/// Largest Taylor degree.
const K_MAX: usize = 40;
/// Smallest degree used while a decaying law slips (its series needs the order).
const K_MIN_NONLINEAR: usize = 24;
/// Target of the truncation bound (unit round-off).
const TOL: f64 = 1.1e-16;

/// Truncation bound rho^{K+1}/(K+1)! / (1 - rho/(K+2)) (infinite when the tail does not converge geometrically).
fn tail_bound(rho: f64, k: usize) -> f64 {
    let mut t = 1.0;
    for j in 1..=k + 1 {
        t *= rho / j as f64;
    }
    let q = rho / (k + 2) as f64;
    if q >= 1.0 {
        f64::INFINITY
    } else {
        t / (1.0 - q)
    }
}

/// Largest rho meeting the truncation bound at K_MAX (bisection, computed once per process).
fn rho_max() -> f64 {
    static R: std::sync::OnceLock<f64> = std::sync::OnceLock::new();
    *R.get_or_init(|| {
        let (mut lo, mut hi) = (0.0_f64, 40.0_f64);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if tail_bound(mid, K_MAX) <= TOL {
                lo = mid
            } else {
                hi = mid
            }
        }
        lo
    })
}

/// A point of the trajectory: time, node angles and speeds, energy quadratures, modes.
#[derive(Debug, Clone, PartialEq)]
struct Point {
    t: f64,
    phi: Vec<f64>,
    w: Vec<f64>,
    /// (E_in, E_visc, E_fric), J.
    e: [f64; 3],
    modes: Modes,
}

impl Default for Point {
    fn default() -> Self {
        Point { t: 0.0, phi: Vec::new(), w: Vec::new(), e: [0.0; 3], modes: Modes { r: Mode::Stuck, b: Mode::Stuck } }
    }
}

/// One Taylor step: coefficients scaled to θ ∈ [0, 1].
#[derive(Debug, Clone)]
struct Step {
    t0: f64,
    h: f64,
    /// Degree K.
    k: usize,
    /// Coefficients c[k·2n + j], j < n angles, n <= j < 2n speeds.
    c: Vec<f64>,
    /// ∫_0^θ (viscous power)·h dθ' as a polynomial in θ (coefficient m of θ^m), J.
    visc: Vec<f64>,
    /// ∫_0^θ (friction power)·h dθ' for the decaying laws (empty for Coulomb), J.
    fric: Vec<f64>,
    /// Coulomb friction torques (signed) at (top, bit) while slipping, N·m (0 when stuck
    /// or when the law is decaying).
    f_const: (f64, f64),
    e0: [f64; 3],
    phi0_top: f64,
    phi0_bit: f64,
    /// Earliest event in the step: θ and guard.
    event: Option<(f64, GuardKind)>,
    /// θ of interior critical points of the bit speed, ascending.
    crit: Vec<f64>,
}

/// Interval tracking of bit-speed extrema.
#[derive(Debug, Clone, Default)]
struct Extrema {
    w_start: f64,
    max: Option<Point>,
    min: Option<Point>,
}

/// The exact event-driven solver of a [`Chain`] (see the module docs).
#[derive(Debug, Clone)]
pub struct ChainSolver {
    chain: Chain,
    inv_m: Vec<f64>,
    n: usize,
    norm: f64,
    h_max: f64,
    input: HeldInput,
    cur: Point,
    t_end: f64,
    step: Option<Step>,
    pending: VecDeque<(Point, Stop)>,
    ext: Extrema,
    land_on_stops: bool,
    steps: u64,
    orders: u64,
    events: u64,
    restarts: u64,
    switches_since_reached: usize,
    /// Work buffers for the friction recurrences.
    aux_top: Vec<f64>,
    aux_bit: Vec<f64>,
    f_top: Vec<f64>,
    f_bit: Vec<f64>,
    /// Bernstein conversion tables, shared by all solvers.
    bern: &'static [Vec<Vec<f64>>],
    /// The coefficient buffer of the last finished step, reused by the next.
    spare: Vec<f64>,
    /// Cached exponentials of the affine modes (chains of at most 8 nodes).
    affine: Option<AffineCache>,
    /// Use the cached exponentials of [`super::affine`] for affine modes (Coulomb laws)
    /// when the chain is short. Default true; false leaves every step to the Taylor series.
    pub affine_fast_path: bool,
    /// Largest number of mode switches allowed between two reached stops.
    pub max_switches: usize,
    /// Report the node speeds through [`PlantSolver::string_node_speeds`] (the trace
    /// records them, the CSV carries them). True from [`ChainSolver::for_string`]; false
    /// from [`ChainSolver::new`] and [`ChainSolver::two_inertia`], whose trace and CSV are
    /// the two-inertia ones.
    pub reports_nodes: bool,
}

impl ChainSolver {
    /// A solver for a chain.
    pub fn new(chain: Chain) -> Self {
        let n = chain.nodes();
        let norm = chain.norm_bound().max(1e-300);
        let mut lo = rho_max();
        let input = HeldInput { t_m: 0.0, rotary: Friction::none(), bit: Friction::none() };
        let modes = Modes { r: Mode::Stuck, b: Mode::Stuck };
        let cur = Point { t: 0.0, phi: vec![0.0; n], w: vec![0.0; n], e: [0.0; 3], modes };
        let bern = bernstein_tables();
        // Small chains (the two-inertia model): shorter steps of lower degree are cheaper
        // to evaluate at the many samples inside one step.
        if n <= 8 {
            lo = lo.min(2.0);
        }
        let affine = AffineCache::new(&chain);
        ChainSolver {
            inv_m: chain.m.iter().map(|m| 1.0 / m).collect(),
            chain,
            n,
            norm,
            h_max: lo / norm,
            input,
            cur,
            t_end: f64::INFINITY,
            step: None,
            pending: VecDeque::new(),
            ext: Extrema::default(),
            land_on_stops: false,
            steps: 0,
            orders: 0,
            events: 0,
            restarts: 0,
            switches_since_reached: 0,
            aux_top: vec![0.0; K_MAX + 1],
            aux_bit: vec![0.0; K_MAX + 1],
            f_top: vec![0.0; K_MAX + 1],
            f_bit: vec![0.0; K_MAX + 1],
            bern,
            spare: Vec::new(),
            affine,
            affine_fast_path: true,
            max_switches: 1000,
            reports_nodes: false,
        }
    }

    /// The solver of the n-element string.
    pub fn for_string(p: &StringParams) -> Self {
        Self { reports_nodes: true, ..Self::new(p.chain()) }
    }

    /// The solver of the two-inertia model (4) (the chain with one element).
    pub fn two_inertia(p: &PlantParams) -> Self {
        Self::new(Chain::two_inertia(p))
    }

    /// The chain being solved.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// Node speeds w_0..w_N at the current time, rad/s.
    pub fn node_speeds(&self) -> Vec<f64> {
        self.cur.w.clone()
    }

    /// Node angles phi_0..phi_N at the current time, rad.
    pub fn node_angles(&self) -> Vec<f64> {
        self.cur.phi.clone()
    }

    /// Longest step the linear truncation bound allows, s.
    pub fn max_step(&self) -> f64 {
        self.h_max
    }

    fn last(&self) -> usize {
        self.n - 1
    }

    /// External torque T_e at end node `i` (0 or N) of a state, N·m (eq. (6) for N = 1).
    fn ext_torque(&self, phi: &[f64], w: &[f64], i: usize) -> f64 {
        let c = &self.chain;
        let j = if i == 0 { 1 } else { i - 1 };
        let mut t = c.k[i.min(j)] * (phi[j] - phi[i]) + c.c_e * (w[j] - w[i]) - c.d[i] * w[i];
        if i == 0 {
            t += self.input.t_m;
        }
        t
    }

    fn consistent(&self, p: &Point, prev: Option<Modes>) -> Modes {
        let pick = Mode::consistent;
        let last = self.last();
        let ter = self.ext_torque(&p.phi, &p.w, 0);
        let teb = self.ext_torque(&p.phi, &p.w, last);
        Modes {
            r: pick(p.w[0], ter, self.input.rotary.t_s, prev.map(|m| m.r)),
            b: pick(p.w[last], teb, self.input.bit.t_s, prev.map(|m| m.b)),
        }
    }

    /// Friction coefficient of order k at a slipping end, from the speed coefficients
    /// w_0..w_k of that end (raw, unscaled) and the law's auxiliary series.
    fn friction_coeff(f: &Friction, s: f64, w: &[f64], aux: &mut [f64], k: usize) -> f64 {
        let dt = f.t_s - f.t_c;
        match f.law {
            SlipLaw::Coulomb => {
                if k == 0 {
                    s * f.t_c
                } else {
                    0.0
                }
            }
            SlipLaw::Exponential { gamma } => {
                // E = exp(-gamma s w(t)): k E_k = -gamma s Σ_{j=1}^k j w_j E_{k-j}.
                if k == 0 {
                    aux[0] = (-gamma * s * w[0]).exp();
                } else {
                    let acc = conv(&w[1..=k], &aux[..k], true);
                    aux[k] = -gamma * s * acc / k as f64;
                }
                s * (if k == 0 { f.t_c } else { 0.0 } + dt * aux[k])
            }
            SlipLaw::Quotient { gamma } => {
                // Q = 1/D, D = 1 + gamma s w(t): Q_k = -(Σ_{j=1}^k D_j Q_{k-j}) / D_0.
                let d0 = 1.0 + gamma * s * w[0];
                if k == 0 {
                    aux[0] = 1.0 / d0;
                } else {
                    let acc = conv(&w[1..=k], &aux[..k], false);
                    aux[k] = -gamma * s * acc / d0;
                }
                s * (if k == 0 { f.t_c } else { 0.0 } + dt * aux[k])
            }
        }
    }

    fn is_decaying(f: &Friction) -> bool {
        !matches!(f.law, SlipLaw::Coulomb)
    }

    /// Builds the Taylor step from the current point, at most `limit` long.
    fn build_step(&mut self, limit: f64) -> Result<Step, SimError> {
        let n = self.n;
        let last = n - 1;
        let n2 = 2 * n;
        let modes = self.cur.modes;
        let (st, sb) = (modes.r.sign(), modes.b.sign());
        let nl_top = modes.r != Mode::Stuck && Self::is_decaying(&self.input.rotary);
        let nl_bit = modes.b != Mode::Stuck && Self::is_decaying(&self.input.bit);
        let mut h = self.h_max.min(limit);
        // Smallest degree meeting the truncation bound at rho = norm·h (incremental form of
        // tail_bound: t = rho^{k+1}/(k+1)!).
        let rho = self.norm * h;
        let mut k = 1;
        let mut t = rho * rho / 2.0;
        while k < K_MAX && t / (1.0 - (rho / (k + 2) as f64).min(0.999_999)) > TOL {
            k += 1;
            t *= rho / (k + 1) as f64;
        }
        if nl_top || nl_bit {
            k = k.max(K_MIN_NONLINEAR);
        }
        // Every entry is written below: a recycled buffer needs no zeroing.
        let mut c = std::mem::take(&mut self.spare);
        c.resize((k + 1) * n2, 0.0);
        c[..n].copy_from_slice(&self.cur.phi);
        c[n..n2].copy_from_slice(&self.cur.w);
        if modes.r == Mode::Stuck {
            c[n] = 0.0;
        }
        if modes.b == Mode::Stuck {
            c[n + last] = 0.0;
        }
        let ch = &self.chain;
        let (ce, kv) = (ch.c_e, &ch.k);
        let uniform = ch.uniform_k();
        // Stack buffers (no allocation per step).
        let mut wt = [0.0; K_MAX + 1];
        let mut wb = [0.0; K_MAX + 1];
        for o in 0..=k {
            let base = o * n2;
            wt[o] = c[base + n];
            wb[o] = c[base + n + last];
            let ft = if modes.r == Mode::Stuck {
                0.0
            } else {
                Self::friction_coeff(&self.input.rotary, st, &wt, &mut self.aux_top, o)
            };
            let fb = if modes.b == Mode::Stuck {
                0.0
            } else {
                Self::friction_coeff(&self.input.bit, sb, &wb, &mut self.aux_bit, o)
            };
            self.f_top[o] = ft;
            self.f_bit[o] = fb;
            if o == k {
                break;
            }
            let inv = 1.0 / (o + 1) as f64;
            let (cur, next) = c.split_at_mut(base + n2);
            let cur = &cur[base..];
            let (phi, w) = cur.split_at(n);
            let (nphi, nw) = next[..n2].split_at_mut(n);
            for (a, b) in nphi.iter_mut().zip(w) {
                *a = b * inv;
            }
            let im = &self.inv_m;
            let d = &ch.d;
            // End nodes.
            nw[0] = (kv[0] * (phi[1] - phi[0]) + ce * (w[1] - w[0]) - d[0] * w[0]) * inv * im[0];
            nw[last] = (kv[last - 1] * (phi[last - 1] - phi[last]) + ce * (w[last - 1] - w[last]) - d[last] * w[last])
                * inv
                * im[last];
            // Interior nodes (banded: three neighbours), no branches.
            if last > 1 {
                let len = last - 1;
                let (pm, pc, pp) = (&phi[..len], &phi[1..=len], &phi[2..len + 2]);
                let (wm, wc, wp) = (&w[..len], &w[1..=len], &w[2..len + 2]);
                let (imv, dv) = (&im[1..=len], &d[1..=len]);
                let out = &mut nw[1..=len];
                if let (None, true) = (uniform, ce == 0.0) {
                    // Sections: k_{i-1} above node i, k_i below it.
                    let (kl, kr) = (&kv[..len], &kv[1..=len]);
                    for i in 0..len {
                        out[i] = (kl[i] * (pm[i] - pc[i]) + kr[i] * (pp[i] - pc[i]) - dv[i] * wc[i]) * (inv * imv[i]);
                    }
                } else if let (None, false) = (uniform, ce == 0.0) {
                    let (kl, kr) = (&kv[..len], &kv[1..=len]);
                    for i in 0..len {
                        out[i] = (kl[i] * (pm[i] - pc[i])
                            + kr[i] * (pp[i] - pc[i])
                            + ce * ((wm[i] - wc[i]) + (wp[i] - wc[i]))
                            - dv[i] * wc[i])
                            * (inv * imv[i]);
                    }
                } else if ce == 0.0 {
                    let ke = kv[0];
                    for i in 0..len {
                        out[i] = (ke * ((pm[i] - pc[i]) + (pp[i] - pc[i])) - dv[i] * wc[i]) * (inv * imv[i]);
                    }
                } else {
                    let ke = kv[0];
                    for i in 0..len {
                        out[i] = (ke * ((pm[i] - pc[i]) + (pp[i] - pc[i])) + ce * ((wm[i] - wc[i]) + (wp[i] - wc[i]))
                            - dv[i] * wc[i])
                            * (inv * imv[i]);
                    }
                }
            }
            nw[0] += ((if o == 0 { self.input.t_m } else { 0.0 }) - ft) * inv * im[0];
            nw[last] -= fb * inv * im[last];
            if modes.r == Mode::Stuck {
                nw[0] = 0.0;
            }
            if modes.b == Mode::Stuck {
                nw[last] = 0.0;
            }
        }
        // Jorba-Zou check of the friction series.
        let jz = |f: &[f64], t_s: f64| {
            let tol = 1e-16 * t_s.max(1.0);
            let mut hh = f64::INFINITY;
            for o in [k - 1, k] {
                let a = f[o].abs();
                if a > 0.0 && o > 0 {
                    hh = hh.min((tol / a).powf(1.0 / o as f64));
                }
            }
            hh
        };
        if nl_top {
            h = h.min(jz(&self.f_top[..=k], self.input.rotary.t_s));
        }
        if nl_bit {
            h = h.min(jz(&self.f_bit[..=k], self.input.bit.t_s));
        }
        // Scale to θ.
        let mut p = 1.0;
        for o in 0..=k {
            for v in &mut c[o * n2..(o + 1) * n2] {
                *v *= p;
            }
            self.f_top[o] *= p;
            self.f_bit[o] *= p;
            p *= h;
        }
        // A non-finite value anywhere propagates into the highest order.
        if !c[k * n2..].iter().chain(&c[..n2]).all(|v| v.is_finite()) {
            return Err(SimError::NonFinite { t: self.cur.t, state: self.state4() });
        }
        self.steps += 1;
        self.orders += k as u64;
        // Energy polynomials.
        let coef = |node: usize, o: usize| c[o * n2 + n + node];
        let mut visc = vec![0.0; 2 * k + 2];
        let mut vbuf = [0.0; K_MAX + 1];
        let v = &mut vbuf[..=k];
        // ∫_0^θ weight·p(θ')² h dθ' for a speed (or speed-difference) polynomial p.
        let add_square = |v: &[f64], weight: f64, visc: &mut [f64]| {
            let top = match v.iter().rposition(|&x| x != 0.0) {
                Some(t) => t,
                None => return,
            };
            let wh = weight * h;
            let r = recip();
            for a in 0..=top {
                let va = v[a];
                if va == 0.0 {
                    continue;
                }
                visc[2 * a + 1] += wh * va * va * r[2 * a + 1];
                let two = 2.0 * wh * va;
                // b = a+1..=top as zipped slices (no bounds checks: the loop vectorises;
                // each visc entry still receives its terms in the same order).
                let (out, rr) = (&mut visc[2 * a + 2..a + top + 2], &r[2 * a + 2..a + top + 2]);
                for ((o, vb), q) in out.iter_mut().zip(&v[a + 1..=top]).zip(rr) {
                    *o += two * vb * q;
                }
            }
        };
        for i in 0..n {
            if ch.d[i] != 0.0 {
                for (o, x) in v.iter_mut().enumerate() {
                    *x = coef(i, o);
                }
                add_square(v, ch.d[i], &mut visc);
            }
        }
        if ce != 0.0 {
            for i in 0..last {
                for (o, x) in v.iter_mut().enumerate() {
                    *x = coef(i, o) - coef(i + 1, o);
                }
                add_square(v, ce, &mut visc);
            }
        }
        trim(&mut visc);
        let mut fric = Vec::new();
        if nl_top || nl_bit {
            fric = vec![0.0; 2 * k + 2];
            for (on, f, node) in [(modes.r != Mode::Stuck, &self.f_top, 0), (modes.b != Mode::Stuck, &self.f_bit, last)]
            {
                if !on {
                    continue;
                }
                let r = recip();
                // The end's speed column, contiguous, so the inner loop vectorises.
                let mut wcol = [0.0; K_MAX + 1];
                for (b, x) in wcol[..=k].iter_mut().enumerate() {
                    *x = coef(node, b);
                }
                for a in 0..=k {
                    let hf = h * f[a];
                    let (out, rr) = (&mut fric[a + 1..a + k + 2], &r[a + 1..a + k + 2]);
                    for ((o, w), q) in out.iter_mut().zip(&wcol[..=k]).zip(rr) {
                        *o += hf * w * q;
                    }
                }
            }
        }
        trim(&mut fric);
        let f_const = (
            if nl_top || modes.r == Mode::Stuck { 0.0 } else { self.f_top[0] },
            if nl_bit || modes.b == Mode::Stuck { 0.0 } else { self.f_bit[0] },
        );
        let mut step = Step {
            t0: self.cur.t,
            h,
            k,
            c,
            visc,
            fric,
            f_const,
            e0: self.cur.e,
            phi0_top: self.cur.phi[0],
            phi0_bit: self.cur.phi[last],
            event: None,
            crit: Vec::new(),
        };
        step.event = self.earliest_event(&step);
        if modes.b != Mode::Stuck {
            let mut d = [0.0; K_MAX];
            for o in 1..=k {
                d[o - 1] = o as f64 * step.c[o * n2 + n + last];
            }
            let upto = step.event.map_or(1.0, |e| e.0);
            step.crit = self.critical_points(&d[..k], upto);
        }
        Ok(step)
    }

    /// Earliest guard crossing of the step.
    fn earliest_event(&self, s: &Step) -> Option<(f64, GuardKind)> {
        let n = self.n;
        let n2 = 2 * n;
        let last = n - 1;
        let k = s.k;
        let ch = &self.chain;
        let mut best: Option<(f64, GuardKind)> = None;
        let mut gbuf = [0.0; K_MAX + 1];
        let g = &mut gbuf[..=k];
        for (body, mode, node, fr) in [
            (Body::Rotary, self.cur.modes.r, 0, &self.input.rotary),
            (Body::Bit, self.cur.modes.b, last, &self.input.bit),
        ] {
            match mode {
                Mode::Forward | Mode::Backward => {
                    let sgn = mode.sign();
                    for o in 0..=k {
                        g[o] = -sgn * s.c[o * n2 + n + node];
                    }
                    if let Some(th) = crossing(Poly { c: g, newton: self.affine.is_some() }, EPS_SPEED, &self.bern[k]) {
                        if best.is_none_or(|(b, _)| th < b) {
                            best = Some((th, GuardKind::ZeroSpeed(body)));
                        }
                    }
                }
                Mode::Stuck => {
                    let j = if node == 0 { 1 } else { node - 1 };
                    let mut tebuf = [0.0; K_MAX + 1];
                    let te = &mut tebuf[..=k];
                    for o in 0..=k {
                        let b = o * n2;
                        te[o] = ch.k[j.min(node)] * (s.c[b + j] - s.c[b + node])
                            + ch.c_e * (s.c[b + n + j] - s.c[b + n + node])
                            - ch.d[node] * s.c[b + n + node];
                    }
                    if node == 0 {
                        te[0] += self.input.t_m;
                    }
                    let eps = EPS_TORQUE_REL * fr.t_s.max(1.0);
                    for dir in [Mode::Forward, Mode::Backward] {
                        let sgn = dir.sign();
                        for o in 0..=k {
                            g[o] = sgn * te[o];
                        }
                        g[0] -= fr.t_s;
                        if let Some(th) = crossing(Poly { c: g, newton: self.affine.is_some() }, eps, &self.bern[k]) {
                            if best.is_none_or(|(b, _)| th < b) {
                                best = Some((th, GuardKind::Release(body, dir)));
                            }
                        }
                    }
                }
            }
        }
        best
    }

    /// Sign changes of the derivative polynomial `d` (degree k-1 in θ) on (0, upto).
    fn critical_points(&self, d: &[f64], upto: f64) -> Vec<f64> {
        let mut out = Vec::new();
        let scale: f64 = d.iter().map(|x| x.abs()).sum();
        if scale == 0.0 || d[0].abs() > scale - d[0].abs() {
            return out; // |d(0)| > Σ_{k>=1}|d_k|: one sign on [0, 1]
        }
        let b = to_bernstein(d, &self.bern[d.len() - 1]);
        isolate_roots(&b[..d.len()], 0.0, 1.0, Poly { c: d, newton: self.affine.is_some() }, &mut out, 0);
        out.retain(|&th| th > 0.0 && th < upto);
        out.sort_by(f64::total_cmp);
        out.dedup();
        out
    }

    fn state4(&self) -> [f64; 4] {
        let l = self.last();
        [self.cur.phi[0], self.cur.w[0], self.cur.phi[l], self.cur.w[l]]
    }

    /// True when the current modes are affine and the chain has cached exponentials.
    fn fast_path_applies(&self) -> bool {
        self.affine_fast_path && self.affine.is_some() && AffineCache::is_affine(self.cur.modes, &self.input)
    }

    /// One step by the cached exponentials towards `t_stop` (at most `h_max` long):
    /// Some(Some(stop)) to return (the stop reached, or an extremum row queued before it),
    /// Some(None) when a piece short of the stop was taken, None when the fast path declined (no propagator yet, or a guard or extremum
    /// may lie inside the step) and nothing was changed.
    fn fast_step(&mut self, t_stop: f64) -> Option<Option<Stop>> {
        let room = t_stop - self.cur.t;
        let h = room.min(self.h_max);
        let modes = self.cur.modes;
        let last = self.last();
        let coulomb = |m: Mode, f: &Friction| m.sign() * f.t_c;
        let f = (coulomb(modes.r, &self.input.rotary), coulomb(modes.b, &self.input.bit));
        let cache = self.affine.as_mut()?;
        let p = &mut self.cur;
        let (phi0, phin) = (p.phi[0], p.phi[last]);
        let e_visc = cache.step(modes, h, (&mut p.phi, &mut p.w), &self.input, f)?;
        let (dphi0, dphin) = (p.phi[0] - phi0, p.phi[last] - phin);
        p.e[0] += self.input.t_m * dphi0;
        p.e[1] += e_visc;
        p.e[2] += f.0 * dphi0 + f.1 * dphin;
        self.steps += 1;
        if h == room {
            p.t = t_stop;
            self.switches_since_reached = 0;
            if self.ext.max.is_none() && self.ext.min.is_none() {
                self.ext.w_start = p.w[last];
                return Some(Some(Stop::Reached));
            }
            let fin = p.clone();
            return Some(Some(self.finish(fin, Stop::Reached)));
        }
        p.t += h;
        Some(None)
    }

    /// Evaluates the step at θ into `p` (modes are the step's).
    fn eval_into(&self, s: &Step, th: f64, p: &mut Point) {
        let n = self.n;
        let n2 = 2 * n;
        let last = n - 1;
        p.t = s.t0 + th * s.h;
        if th == 0.0 {
            p.phi.copy_from_slice(&s.c[..n]);
            p.w.copy_from_slice(&s.c[n..n2]);
        } else {
            let top = &s.c[s.k * n2..(s.k + 1) * n2];
            p.phi.copy_from_slice(&top[..n]);
            p.w.copy_from_slice(&top[n..]);
            for o in (0..s.k).rev() {
                let row = &s.c[o * n2..(o + 1) * n2];
                if th == 1.0 {
                    p.phi.iter_mut().zip(&row[..n]).for_each(|(y, c)| *y += c);
                    p.w.iter_mut().zip(&row[n..]).for_each(|(y, c)| *y += c);
                } else {
                    p.phi.iter_mut().zip(&row[..n]).for_each(|(y, c)| *y = *y * th + c);
                    p.w.iter_mut().zip(&row[n..]).for_each(|(y, c)| *y = *y * th + c);
                }
            }
        }
        let horner = |v: &[f64]| v.iter().rev().fold(0.0, |acc, c| acc * th + c);
        let dphi0 = p.phi[0] - s.phi0_top;
        let dphin = p.phi[last] - s.phi0_bit;
        p.e[0] = s.e0[0] + self.input.t_m * dphi0;
        p.e[1] = s.e0[1] + horner(&s.visc);
        p.e[2] = s.e0[2] + s.f_const.0 * dphi0 + s.f_const.1 * dphin + horner(&s.fric);
    }

    fn eval(&self, s: &Step, th: f64) -> Point {
        let mut p = self.cur.clone();
        self.eval_into(s, th, &mut p);
        p
    }

    /// Applies the transition of guard `kind` at point p (in place); returns the new modes.
    fn transition(&self, kind: GuardKind, p: &mut Point) -> Modes {
        let (t_e, t_s) = match kind {
            GuardKind::ZeroSpeed(body) => {
                let (node, t_s) = match body {
                    Body::Rotary => (0, self.input.rotary.t_s),
                    Body::Bit => (self.last(), self.input.bit.t_s),
                };
                p.w[node] = 0.0;
                (self.ext_torque(&p.phi, &p.w, node), t_s)
            }
            GuardKind::Release(..) => (0.0, 0.0),
        };
        p.modes = kind.next_modes(p.modes, t_e, t_s);
        p.modes
    }

    /// Updates the interval's extremum candidates with critical points in (t_lo, t_hi).
    fn scan_extrema(&mut self, s: &Step, t_lo: f64, t_hi: f64) {
        if s.crit.is_empty() {
            return;
        }
        let n = self.n;
        let n2 = 2 * n;
        let last = n - 1;
        for &th in &s.crit {
            let t = s.t0 + th * s.h;
            if t <= t_lo || t >= t_hi {
                continue;
            }
            let mut w = 0.0;
            for o in (0..=s.k).rev() {
                w = w * th + s.c[o * n2 + n + last];
            }
            let better_max = self.ext.max.as_ref().is_none_or(|p| w > p.w[last]);
            let better_min = self.ext.min.as_ref().is_none_or(|p| w < p.w[last]);
            if better_max || better_min {
                let p = self.eval(s, th);
                if better_max {
                    self.ext.max = Some(p.clone());
                }
                if better_min {
                    self.ext.min = Some(p);
                }
            }
        }
    }

    /// Queues the interval's extrema (filtered against its end values) and the final stop.
    fn finish(&mut self, fin: Point, stop: Stop) -> Stop {
        let last = self.last();
        let w_end = fin.w[last];
        let w0 = self.ext.w_start;
        let mut ex: Vec<Point> = Vec::new();
        if let Some(p) = self.ext.max.take() {
            if p.w[last] > w0.max(w_end) {
                ex.push(p);
            }
        }
        if let Some(p) = self.ext.min.take() {
            if p.w[last] < w0.min(w_end) && ex.first().is_none_or(|q| q.t != p.t) {
                ex.push(p);
            }
        }
        self.ext.w_start = w_end;
        if ex.is_empty() {
            self.cur = fin;
            return stop;
        }
        ex.sort_by(|a, b| a.t.total_cmp(&b.t));
        let mut it = ex.into_iter();
        let first = it.next().expect("non-empty");
        for p in it {
            self.pending.push_back((p, Stop::Extremum));
        }
        self.pending.push_back((fin, stop));
        self.cur = first;
        Stop::Extremum
    }
}

/// Reciprocals 1/m for m = 0..=2·K_MAX+2 (entry 0 unused).
fn recip() -> &'static [f64] {
    static R: std::sync::OnceLock<Vec<f64>> = std::sync::OnceLock::new();
    R.get_or_init(|| (0..2 * K_MAX + 3).map(|m| if m == 0 { 0.0 } else { 1.0 / m as f64 }).collect())
}

/// The Bernstein conversion tables for degrees 0..=K_MAX, built once: t_k[j][i] =
/// C(j,i)/C(k,i). The binomials come from Pascal's triangle (exact integers below 2^53
/// for degrees <= 40), so the entries are the correctly rounded quotients.
fn bernstein_tables() -> &'static [Vec<Vec<f64>>] {
    static TABLES: std::sync::OnceLock<Vec<Vec<Vec<f64>>>> = std::sync::OnceLock::new();
    TABLES.get_or_init(|| {
        let mut binom = vec![vec![1.0_f64; K_MAX + 1]; K_MAX + 1];
        for a in 1..=K_MAX {
            for b in 1..a {
                binom[a][b] = binom[a - 1][b - 1] + binom[a - 1][b];
            }
        }
        (0..=K_MAX).map(|k| (0..=k).map(|j| (0..=j).map(|i| binom[j][i] / binom[k][i]).collect()).collect()).collect()
    })
}

/// Bernstein coefficients on [0, 1] of a power-basis polynomial (first `p.len()` entries).
fn to_bernstein(p: &[f64], table: &[Vec<f64>]) -> Buf {
    let mut out = [0.0; K_MAX + 1];
    for (j, o) in out.iter_mut().enumerate().take(p.len()) {
        let row = &table[j];
        *o = row.iter().zip(p).map(|(t, c)| t * c).sum();
    }
    out
}

/// Fixed-capacity coefficient buffer (degree <= K_MAX).
type Buf = [f64; K_MAX + 1];

/// De Casteljau split at 1/2: (left, right) Bernstein coefficients (first `b.len()` entries).
fn split_half(b: &[f64]) -> (Buf, Buf) {
    let n = b.len();
    let mut work = [0.0; K_MAX + 1];
    work[..n].copy_from_slice(b);
    let mut left = [0.0; K_MAX + 1];
    let mut right = [0.0; K_MAX + 1];
    for r in 0..n {
        left[r] = work[0];
        right[n - 1 - r] = work[n - 1 - r];
        for i in 0..n - 1 - r {
            work[i] = 0.5 * (work[i] + work[i + 1]);
        }
    }
    (left, right)
}

/// Drops trailing coefficients below 1e-18 of the largest (no effect on the value at |θ| <= 1
/// beyond round-off), so that evaluations at samples cost less.
fn trim(v: &mut Vec<f64>) {
    let big = v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    while v.len() > 1 && v.last().is_some_and(|x| x.abs() <= 1e-18 * big) {
        v.pop();
    }
}

/// Σ_{j=1}^{k} (j·)w_j·a_{k-j} with w = (w_1..w_k), a = (a_0..a_{k-1}), four partial sums.
#[inline]
fn conv(w: &[f64], a: &[f64], weighted: bool) -> f64 {
    let k = w.len();
    let mut acc = [0.0; 4];
    for j in 0..k {
        let f = if weighted { (j + 1) as f64 } else { 1.0 };
        acc[j % 4] += f * w[j] * a[k - 1 - j];
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// (p(x), p'(x), round-off bound of p(x)) by Horner's scheme; the bound is
/// 2K·eps·Σ|c_i||x|^i (Higham, "Accuracy and Stability of Numerical Algorithms", §5.1).
fn horner_d(p: &[f64], x: f64) -> (f64, f64, f64) {
    let (mut v, mut d, mut a) = (0.0, 0.0, 0.0);
    let ax = x.abs();
    for &c in p.iter().rev() {
        d = d * x + v;
        v = v * x + c;
        a = a * ax + c.abs();
    }
    (v, d, 2.0 * p.len() as f64 * f64::EPSILON * a)
}

fn horner(p: &[f64], x: f64) -> f64 {
    p.iter().rev().fold(0.0, |acc, c| acc * x + c)
}

/// First θ in [0, 1] where g reaches `eps` (an excursion above 0 beyond round-off), then
/// the upward zero crossing of g just before it, located by bisection. None if g < eps
/// on all of [0, 1]. `g(0) >= eps` is an immediate event (θ = 0).
fn crossing(gp: Poly, eps: f64, table: &[Vec<f64>]) -> Option<f64> {
    let g = gp.c;
    let tail: f64 = g[1..].iter().map(|x| x.abs()).sum();
    if g[0] + tail < eps {
        return None;
    }
    if g[0] >= eps {
        return Some(0.0);
    }
    let n = g.len();
    let mut q = [0.0; K_MAX + 1];
    q[..n].copy_from_slice(g);
    q[0] -= eps;
    let q = &q[..n];
    let b = to_bernstein(q, table);
    let reach = first_reach(&b[..n], 0.0, 1.0, Poly { c: q, newton: gp.newton }, 0)?;
    // Zero crossing of g in [0, reach]: g(lo) <= 0 < g(hi).
    if horner(g, 0.0) > 0.0 {
        return Some(0.0);
    }
    Some(narrow(gp, 0.0, reach, |v| v > 0.0).1)
}

/// A polynomial in θ (power basis) and how its roots are polished.
#[derive(Clone, Copy)]
struct Poly<'a> {
    c: &'a [f64],
    /// Newton phase in [`narrow`] (short chains, the affine fast path's solver); false:
    /// plain bisection to adjacent floating-point numbers, as the long strings have always
    /// used (their stick-slip runs amplify ulp changes of an event time into visible
    /// differences of closed-loop metrics, so their results are kept bit for bit).
    newton: bool,
}

/// Narrows a bracket [lo, hi] of a sign change of the polynomial p (`up(p(lo))` false,
/// `up(p(hi))` true); returns (lo, hi). Safeguarded Newton steps (kept inside the bracket,
/// which each evaluation shrinks) until the step is below 4 ulp or p(x) is inside its
/// round-off band (|p(x)| <= 2K·eps·Σ|c_i||x|^i, where the sign of p is noise), then the
/// bracket is squeezed to x ∓ e (e from 8 ulp or the band up, by factors of 8, until the
/// sign test confirms each side), then bisection until it is 16 ulp wide: the root to
/// ~1e-16 relative in θ where p's evaluation allows it (as the bisection to adjacent
/// floating-point numbers before), in ~12 evaluations of p instead of ~55.
fn narrow(pp: Poly, mut lo: f64, mut hi: f64, up: impl Fn(f64) -> bool) -> (f64, f64) {
    let p = pp.c;
    let tiny = |x: f64| 4.0 * f64::EPSILON * x.abs().max(f64::MIN_POSITIVE);
    let mut x = 0.5 * (lo + hi);
    let mut band = 0.0;
    let mut converged = false;
    for _ in 0..if pp.newton { 12 } else { 0 } {
        let (f, df, noise) = horner_d(p, x);
        if up(f) {
            hi = x
        } else {
            lo = x
        }
        if f.abs() <= noise {
            // x is a root to the accuracy of p's evaluation.
            band = 2.0 * noise / df.abs();
            converged = true;
            break;
        }
        let mut nx = x - f / df;
        if !(nx > lo && nx < hi) {
            nx = 0.5 * (lo + hi);
            if nx <= lo || nx >= hi {
                break;
            }
        }
        let step = (nx - x).abs();
        x = nx;
        if step <= tiny(x) {
            converged = true;
            break;
        }
    }
    if converged {
        // Squeeze each side to x ∓ e, e growing by 8 until the sign test confirms it.
        let e0 = (2.0 * tiny(x)).max(band);
        let mut e = e0;
        while x - e > lo {
            if !up(horner(p, x - e)) {
                lo = x - e;
                break;
            }
            e *= 8.0;
        }
        e = e0;
        while x + e < hi {
            if up(horner(p, x + e)) {
                hi = x + e;
                break;
            }
            e *= 8.0;
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi || (pp.newton && hi - lo <= 2.0 * tiny(hi)) {
            break;
        }
        if up(horner(p, mid)) {
            hi = mid
        } else {
            lo = mid
        }
    }
    (lo, hi)
}

/// Smallest x in [a, b] with q(x) >= 0, given q's Bernstein coefficients on [a, b].
fn first_reach(bc: &[f64], a: f64, b: f64, qp: Poly, depth: usize) -> Option<f64> {
    let q = qp.c;
    if bc.iter().all(|&x| x < 0.0) {
        return None;
    }
    if bc[0] >= 0.0 {
        return Some(a);
    }
    let changes = bc.windows(2).filter(|w| (w[0] < 0.0) != (w[1] < 0.0)).count();
    let m = 0.5 * (a + b);
    if changes == 1 || depth >= 60 || m <= a || m >= b {
        // One sign change of the Bernstein coefficients: exactly one root on [a, b]
        // (q(a) < 0 <= q(b)); bisection on q itself.
        if horner(q, b) < 0.0 {
            return None;
        }
        return Some(narrow(qp, a, b, |v| v >= 0.0).1);
    }
    let (l, r) = split_half(bc);
    let n = bc.len();
    first_reach(&l[..n], a, m, qp, depth + 1).or_else(|| first_reach(&r[..n], m, b, qp, depth + 1))
}

/// Roots (sign changes) of polynomial `p` on [a, b], given its Bernstein coefficients there.
fn isolate_roots(bc: &[f64], a: f64, b: f64, pp: Poly, out: &mut Vec<f64>, depth: usize) {
    let changes = bc.windows(2).filter(|w| (w[0] < 0.0) != (w[1] < 0.0)).count();
    if changes == 0 {
        return;
    }
    let (pa, pb) = (bc[0], bc[bc.len() - 1]);
    if changes == 1 || depth >= 40 {
        if (pa < 0.0) != (pb < 0.0) {
            let neg_lo = pa < 0.0;
            let (lo, hi) = narrow(pp, a, b, |v| (v < 0.0) != neg_lo);
            out.push(0.5 * (lo + hi));
        }
        return;
    }
    let m = 0.5 * (a + b);
    let (l, r) = split_half(bc);
    let n = bc.len();
    isolate_roots(&l[..n], a, m, pp, out, depth + 1);
    isolate_roots(&r[..n], m, b, pp, out, depth + 1);
}

impl PlantSolver for ChainSolver {
    fn reset(&mut self, t0: f64, t_end: f64, y0: [f64; NY], input: HeldInput) -> Modes {
        let last = self.n - 1;
        self.input = input;
        self.t_end = t_end;
        crate::plant::string::start_from_ends(&y0, &mut self.cur.phi, &mut self.cur.w);
        self.cur.t = t0;
        self.cur.e = [y0[ix::E_IN], y0[ix::E_VISC], y0[ix::E_FRIC]];
        self.step = None;
        self.pending.clear();
        self.steps = 0;
        self.orders = 0;
        self.events = 0;
        self.restarts = 0;
        self.switches_since_reached = 0;
        self.land_on_stops = false;
        if let Some(a) = self.affine.as_mut() {
            a.new_run();
        }
        let m = self.consistent(&self.cur, None);
        self.cur.modes = m;
        self.ext = Extrema { w_start: self.cur.w[last], max: None, min: None };
        m
    }

    fn set_input(&mut self, input: HeldInput) -> bool {
        if input == self.input {
            self.land_on_stops = false;
            return false;
        }
        self.step = None;
        self.restarts += 1;
        self.land_on_stops = true;
        self.input = input;
        let m = self.consistent(&self.cur, Some(self.cur.modes));
        let changed = m != self.cur.modes;
        if changed {
            self.events += 1;
        }
        self.cur.modes = m;
        changed
    }

    fn advance(&mut self, t_stop: f64) -> Result<Stop, SimError> {
        if let Some((p, s)) = self.pending.pop_front() {
            self.cur = p;
            return Ok(s);
        }
        loop {
            if self.step.as_ref().is_some_and(|s| self.cur.t >= s.t0 + s.h) {
                self.spare = self.step.take().expect("step").c;
            }
            if self.step.is_none() {
                if t_stop <= self.cur.t {
                    self.switches_since_reached = 0;
                    let fin = self.cur.clone();
                    return Ok(self.finish(fin, Stop::Reached));
                }
                let fast = self.fast_path_applies();
                if fast {
                    match self.fast_step(t_stop) {
                        Some(Some(stop)) => return Ok(stop),
                        Some(None) => continue,
                        None => {}
                    }
                }
                let room = if self.land_on_stops || fast {
                    t_stop - self.cur.t
                } else {
                    (self.t_end - self.cur.t).max(t_stop - self.cur.t)
                };
                let s = self.build_step(room)?;
                self.step = Some(s);
            }
            let s = self.step.take().expect("step");
            let t1 = s.t0 + s.h;
            let t_ev = s.event.map(|(th, _)| s.t0 + th * s.h);
            let horizon = t_stop.min(t_ev.unwrap_or(f64::INFINITY)).min(t1);
            let t_lo = self.cur.t;
            self.scan_extrema(&s, t_lo, horizon);
            if let (Some(te), Some((th, kind))) = (t_ev, s.event) {
                if te <= t_stop {
                    let mut p = self.eval(&s, th);
                    let before = p.modes;
                    let after = self.transition(kind, &mut p);
                    if !p.phi.iter().chain(&p.w).all(|v| v.is_finite()) {
                        return Err(SimError::NonFinite { t: p.t, state: self.state4() });
                    }
                    self.events += 1;
                    self.restarts += 1;
                    self.switches_since_reached += 1;
                    if self.switches_since_reached > self.max_switches {
                        self.cur = p;
                        return Err(SimError::TooManySwitches {
                            t: te,
                            limit: self.max_switches,
                            state: self.state4(),
                        });
                    }
                    return Ok(self.finish(p, Stop::Event { t: te, before, after }));
                }
            }
            if t_stop <= t1 {
                let th = if t_stop == t1 { 1.0 } else { (t_stop - s.t0) / s.h };
                self.switches_since_reached = 0;
                if self.ext.max.is_none() && self.ext.min.is_none() {
                    // No extremum to report: evaluate in place.
                    let mut p = std::mem::take(&mut self.cur);
                    self.eval_into(&s, th, &mut p);
                    p.t = t_stop;
                    self.ext.w_start = p.w[self.n - 1];
                    self.cur = p;
                    self.step = Some(s);
                    return Ok(Stop::Reached);
                }
                let mut p = self.eval(&s, th);
                p.t = t_stop;
                self.step = Some(s);
                return Ok(self.finish(p, Stop::Reached));
            }
            // Continue from the end of the step (modes unchanged).
            let mut p = std::mem::take(&mut self.cur);
            self.eval_into(&s, 1.0, &mut p);
            self.cur = p;
            if !self.cur.phi.iter().chain(&self.cur.w).all(|v| v.is_finite()) {
                return Err(SimError::NonFinite { t: t1, state: self.state4() });
            }
        }
    }

    fn time(&self) -> f64 {
        self.cur.t
    }
    fn state(&self) -> [f64; NY] {
        let l = self.last();
        let c = &self.cur;
        [c.phi[0], c.w[0], c.phi[l], c.w[l], c.e[0], c.e[1], c.e[2]]
    }
    fn modes(&self) -> Modes {
        self.cur.modes
    }
    fn stats(&self) -> SolverStats {
        SolverStats { steps: self.steps, rejected: 0, rhs: self.orders, events: self.events, restarts: self.restarts }
    }
    fn input(&self) -> HeldInput {
        self.input
    }
    fn surface_torque(&self) -> f64 {
        let c = &self.chain;
        c.k[0] * (self.cur.phi[0] - self.cur.phi[1]) + c.c_e * (self.cur.w[0] - self.cur.w[1])
    }
    fn stored_energy(&self) -> f64 {
        self.chain.stored_energy(&self.cur.phi, &self.cur.w)
    }
    fn string_node_speeds(&self) -> Option<&[f64]> {
        self.reports_nodes.then_some(self.cur.w.as_slice())
    }
}

#[cfg(test)]
mod tests {
    /// Pascal's triangle gives the same tables, bit for bit, as the product formula
    /// C(a,b) = prod (a-i)/(i+1) (both exact integers, then one rounded quotient).
    #[test]
    fn bernstein_tables_equal_the_product_formula() {
        let binom = |a: usize, b: usize| (0..b).fold(1.0_f64, |r, i| r * (a - i) as f64 / (i + 1) as f64);
        let t = super::bernstein_tables();
        for (k, tk) in t.iter().enumerate() {
            for (j, row) in tk.iter().enumerate() {
                for (i, &v) in row.iter().enumerate() {
                    assert_eq!(v.to_bits(), (binom(j, i) / binom(k, i)).to_bits(), "k {k} j {j} i {i}");
                }
            }
        }
        assert_eq!(t.len(), super::K_MAX + 1);
    }
}
