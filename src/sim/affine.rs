//! Exact propagation of the piecewise-affine modes of a short chain by cached matrix
//! exponentials: the fast path of [`super::string_solver::ChainSolver`] for Coulomb
//! laws (5) (and stuck ends) on chains of at most [`MAX_NODES`] nodes, i.e. the paper's
//! two-inertia model (4).
//!
//! # Method
//! In a mode whose ends are stuck or slip under the Coulomb law, the chain is
//! z' = Ã z with the augmented state z = (phi_0..phi_N, w_0..w_N, tau_0, tau_N) of
//! dimension D = 2(N+1)+2: tau_0 = T_m - F_0 and tau_N = -F_N are the held end torques
//! besides the chain's own (F the signed Coulomb friction of a slipping end, 0 when stuck),
//! constant over the step (tau' = 0). Stuck ends have their phi and w rows zeroed (w = 0
//! exactly). Over a step h:
//! * state: z(h) = Φ(h) z_0 with Φ = exp(Ã h), cached per (modes, h); everything a step
//!   needs (state, z' at both ends, dissipation, guard values and slopes) is linear in z_0,
//!   so a step is one mat-vec with a stacked matrix (see [`Entry`]);
//! * viscous dissipation ∫_0^h Σ d_i w_i² + c_e Σ (w_i - w_{i+1})² dt = z_0ᵀ M(h) z_0 with
//!   M = ∫_0^h exp(Ãᵀs) Q exp(Ãs) ds from Van Loan's block exponential ("Computing integrals
//!   involving the matrix exponential", IEEE TAC 23 (1978)): exp([[-Ãᵀ, Q], [0, Ã]] h) =
//!   [[·, F12], [0, Φ]], M = Φᵀ F12;
//! * input and Coulomb friction work T_m·Δphi_0, F·Δphi are exact in the solver.
//!
//! Φ and F12 are blocks of one exponential, of Van Loan's 2D×2D matrix with Q scaled by a
//! power of two alpha to the size of Ã (F12 is linear in Q, so M = Φᵀ F12 / alpha; exact,
//! and the damping no longer sets the number of squarings), computed once per (modes, h)
//! by scaling and squaring of a degree-12 Taylor series (scaled to ||C||_1 <= 1/4:
//! truncation below 3e-18 relative), so Φ is exact to a few units of round-off. Reusing
//! one Φ over many steps accumulates its rounding like any one-step method: against the
//! independent RK4 reference of tests/string_events_reference.rs (40 s, 26 events) on a
//! 7-node Coulomb chain: event times within 3.8e-13 s, end angles and energies 8e-15
//! relative, speeds 1e-12; on an 8-node chain (a review's check, not a shipped test)
//! 2.3e-12 s and 2e-13, against 3e-13 s and 8e-15 with the Taylor steps alone.
//!
//! Propagators are cached for h_c = h rounded to single precision (sample instants k·Ts
//! carry round-off, so their steps
//! differ in the last bits); the step h = h_c + δ, |δ| <= 2^-24 h, is completed with the
//! first-order correction z(h_c + δ) = z(h_c) + δ z'(h_c), error <= δ²||Ã²z||/2, i.e.
//! below 2^-49 (||Ã|| h)² relative: exact to rounding. A (modes, h_c) is propagated by
//! its exponential from its second occurrence in a run on (the first takes the Taylor
//! step); each run starts with an empty cache, so results do not depend on history.
//!
//! # Guards and extrema
//! Every guard (a slipping end's speed reaching 0, a stuck end's T_e reaching ±T_s) and
//! the bit acceleration (whose sign changes are the bit-speed extrema) is an affine
//! functional g(t) = ℓ·z(t). The step is accepted on the fast path only when no crossing
//! is possible: with g and g' = ℓ·Ã z at both ends, the cubic Hermite interpolant H of g
//! obeys |g - H| <= max|g''''| h⁴/384, and g'''' = ℓÃ³ v(t) with v = z' = (w, w', 0, 0),
//! which solves the homogeneous mode dynamics and so never grows in the energy norm
//! ||v||²_E = Σ m_i w_i'² + k_e Σ (w_i - w_{i+1})² (the chain dissipates; a stuck node is a
//! wall). Hence |g - H| <= ||ℓÃ³||_E* ||v_0||_E h⁴/384 =: B (dual norm, ℓÃ³ being
//! invariant under a rigid rotation; B is taken twice for the round-off of the products,
//! which stays at the size of the twists because the step works on angles relative to
//! node 0; plus |δ g'(h)| for the correction above). A guard is excluded when the
//! Bernstein coefficients of H on [0, h]
//! stay below its threshold by more than B (the convex hull bounds H); the extremum test
//! needs the bit acceleration free of sign changes likewise. A step that fails a test is
//! not committed: the solver redoes it with its exact Taylor step, which locates the
//! event or extremum (see [`super::string_solver`]).

// Index loops over row-major matrices read better than iterator chains here.
#![allow(clippy::needless_range_loop)]

use crate::plant::string::Chain;
use crate::plant::{HeldInput, Mode, Modes};

/// Largest chain (nodes) with cached exponentials: the cost of the D×D mat-vec and of
/// building exp grows as D², D³.
pub const MAX_NODES: usize = 8;
/// Largest number of cached (modes, h) propagators.
const MAX_ENTRIES: usize = 32;

/// A guard functional ℓ·z (+ constant) tested on the Hermite cubic.
#[derive(Debug, Clone)]
struct Test {
    /// ||ℓÃ³||_E*, the factor of the Hermite error bound.
    c4: f64,
    /// What the test excludes.
    what: What,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum What {
    /// A slipping end's speed guard: g = -s·w_i below EPS_SPEED.
    Speed,
    /// A stuck end's T_e within ±T_s of the end's friction (index 0 top, 1 bit), less the
    /// threshold.
    Release(usize),
    /// The bit acceleration keeps one sign (no interior bit-speed extremum).
    NoExtremum,
}

/// The cached exact propagator of one mode over one step length.
///
/// Everything a step needs is linear in the start state z_0, so it is one stacked matrix
/// G ([`Entry::rows`] rows × D, by blocks of [`LANES`] rows) applied by D − 1 column
/// updates (column 0 is skipped: z_0[0] = 0, angles being relative to node 0): rows
/// [0, 2n) Φ = exp(Ã h) (the new angles and speeds), [2n, 4n) Ã (v_0 = z_0'), [4n, 6n)
/// ÃΦ (v_1 = z'(h)), [6n, 6n + D) Van Loan's dissipation matrix M, then per guard test
/// ℓ, ℓΦ, ℓÃ, ℓÃΦ, read as (g_0, g_1, g'_0, g'_1): g and g' at both ends of the step; the
/// padding rows at the end are zero and never read.
#[derive(Debug, Clone)]
struct Entry {
    modes: Modes,
    h: f64,
    /// G by blocks of [`LANES`] rows, each block column-major.
    g: Vec<f64>,
    rows: usize,
    tests: Vec<Test>,
}

/// Rows of G for the largest chain: 6n + D + 4·3 with n = MAX_NODES, D = 2n + 2, padded
/// to whole blocks.
const MAX_ROWS: usize = (6 * MAX_NODES + 2 * MAX_NODES + 2 + 12).div_ceil(LANES) * LANES;
/// Rows of G evaluated together (kept in registers).
const LANES: usize = 4;

/// The cache of propagators and the fast-path step.
#[derive(Debug, Clone)]
pub(crate) struct AffineCache {
    chain: Chain,
    n: usize,
    entries: Vec<Entry>,
    /// (modes, h) seen once: a length that recurs (the sample period) gets an entry.
    seen: Vec<(Modes, f64)>,
    /// The entry used last (looked at first: consecutive samples share one).
    last: usize,
}

/// The cached step length standing for h: h rounded to single precision, so that the
/// step lengths of a sample grid (k·Ts carries round-off) share one propagator and the
/// choice does not depend on which length came first (|h - h_c| <= 2^-24 h).
fn canonical(h: f64) -> f64 {
    h as f32 as f64
}

fn matmul(a: &[f64], b: &[f64], d: usize) -> Vec<f64> {
    let mut c = vec![0.0; d * d];
    for i in 0..d {
        for k in 0..d {
            let x = a[i * d + k];
            if x != 0.0 {
                for j in 0..d {
                    c[i * d + j] += x * b[k * d + j];
                }
            }
        }
    }
    c
}

/// exp(c) of a d×d row-major matrix: scaling to ||c||_1 <= 1/4, Taylor degree 12 (evaluated by
/// Paterson-Stockmeyer), squaring.
fn expm(c: &[f64], d: usize) -> Vec<f64> {
    let norm = (0..d).map(|j| (0..d).map(|i| c[i * d + j].abs()).sum::<f64>()).fold(0.0, f64::max);
    let s = if norm > 0.25 { (norm / 0.25).log2().ceil() as i32 } else { 0 };
    let scale = 0.5_f64.powi(s);
    let cs: Vec<f64> = c.iter().map(|x| x * scale).collect();
    // Paterson-Stockmeyer: Σ_{k<=12} C^k/k! = B0 + C⁴(B1 + C⁴B2) with B_j = Σ_i C^i/(4j+i)!
    // (i = 0..3, and C⁴/12! in B2): 5 products instead of 12.
    let c2 = matmul(&cs, &cs, d);
    let c3 = matmul(&c2, &cs, d);
    let c4 = matmul(&c2, &c2, d);
    let mut fact = [1.0_f64; 13];
    for k in 1..=12 {
        fact[k] = fact[k - 1] * k as f64;
    }
    let block = |j: usize| -> Vec<f64> {
        let mut b = vec![0.0; d * d];
        for (i, p) in [&cs, &c2, &c3].into_iter().enumerate() {
            let f = 1.0 / fact[4 * j + i + 1];
            b.iter_mut().zip(p.iter()).for_each(|(x, y)| *x += f * y);
        }
        for i in 0..d {
            b[i * d + i] += 1.0 / fact[4 * j];
        }
        b
    };
    let mut b2 = block(2);
    b2.iter_mut().zip(&c4).for_each(|(x, y)| *x += y / fact[12]);
    let mut inner = matmul(&c4, &b2, d);
    inner.iter_mut().zip(block(1)).for_each(|(x, y)| *x += y);
    let mut e = matmul(&c4, &inner, d);
    e.iter_mut().zip(block(0)).for_each(|(x, y)| *x += y);
    for _ in 0..s {
        e = matmul(&e, &e, d);
    }
    e
}

impl AffineCache {
    /// A cache for `chain` (None when the chain has more than [`MAX_NODES`] nodes).
    pub fn new(chain: &Chain) -> Option<Self> {
        let n = chain.nodes();
        if n > MAX_NODES {
            return None;
        }
        Some(AffineCache { chain: chain.clone(), n, entries: Vec::new(), seen: Vec::new(), last: 0 })
    }

    /// True when the modes are affine under `input`: each end stuck or under the Coulomb law.
    pub fn is_affine(modes: Modes, input: &HeldInput) -> bool {
        let ok =
            |m: Mode, f: &crate::plant::Friction| m == Mode::Stuck || matches!(f.law, crate::plant::SlipLaw::Coulomb);
        ok(modes.r, &input.rotary) && ok(modes.b, &input.bit)
    }

    /// Ã of a mode (D×D row-major).
    fn system(&self, modes: Modes) -> Vec<f64> {
        let (n, ch) = (self.n, &self.chain);
        let d = 2 * n + 2;
        let last = n - 1;
        let mut a = vec![0.0; d * d];
        let stuck = |i: usize| (i == 0 && modes.r == Mode::Stuck) || (i == last && modes.b == Mode::Stuck);
        for i in 0..n {
            if stuck(i) {
                continue;
            }
            a[i * d + n + i] = 1.0;
            let r = (n + i) * d;
            let mi = ch.m[i];
            a[r + n + i] -= ch.d[i] / mi;
            for j in [i.wrapping_sub(1), i + 1] {
                if j < n {
                    a[r + j] += ch.k[i.min(j)] / mi;
                    a[r + i] -= ch.k[i.min(j)] / mi;
                    a[r + n + j] += ch.c_e / mi;
                    a[r + n + i] -= ch.c_e / mi;
                }
            }
            if i == 0 {
                a[r + 2 * n] += 1.0 / mi;
            }
            if i == last {
                a[r + 2 * n + 1] += 1.0 / mi;
            }
        }
        a
    }

    /// Dual energy norm of a functional on z whose τ part is ignored (v has none).
    fn dual_norm(&self, row: &[f64]) -> f64 {
        let (n, ch) = (self.n, &self.chain);
        let mut cum = 0.0;
        let mut s = 0.0;
        for i in 0..n - 1 {
            cum += row[i];
            s += cum * cum / ch.k[i];
        }
        // The phi coefficients of ℓÃ³ sum to 0 up to round-off (a rigid rotation is not
        // seen); the residual is counted as if it were one more twist.
        cum += row[n - 1];
        s += cum * cum / ch.k.iter().copied().fold(f64::INFINITY, f64::min);
        for i in 0..n {
            s += row[n + i] * row[n + i] / ch.m[i];
        }
        s.sqrt()
    }

    fn build(&self, modes: Modes, h: f64) -> Entry {
        let (n, ch) = (self.n, &self.chain);
        let d = 2 * n + 2;
        let last = n - 1;
        let a = self.system(modes);
        // Van Loan: C = [[-Ãᵀ, Q], [0, Ã]] h.
        let d2 = 2 * d;
        let mut c = vec![0.0; d2 * d2];
        for i in 0..d {
            for j in 0..d {
                c[i * d2 + j] = -a[j * d + i] * h;
                c[(d + i) * d2 + d + j] = a[i * d + j] * h;
            }
        }
        let mut q = vec![0.0; d * d];
        for i in 0..n {
            q[(n + i) * d + n + i] += ch.d[i];
            if i < last {
                let (p, r) = (n + i, n + i + 1);
                q[p * d + p] += ch.c_e;
                q[r * d + r] += ch.c_e;
                q[p * d + r] -= ch.c_e;
                q[r * d + p] -= ch.c_e;
            }
        }
        // F12 is linear in Q: scaling Q by a power of two alpha (exact) to the size of Ã keeps
        // ||C|| from being set by the damping (c_r h = 42 on the paper's plant), which would
        // cost ~8 more squarings of the 2D×2D exponential; M is divided by alpha below.
        let norm1 = |v: &[f64]| (0..d).map(|j| (0..d).map(|i| v[i * d + j].abs()).sum::<f64>()).fold(0.0, f64::max);
        let (na, nq) = (norm1(&a), norm1(&q));
        let alpha = if nq > 0.0 && na > 0.0 { 2f64.powi((na / nq).log2().round() as i32) } else { 1.0 };
        for i in 0..d {
            for j in 0..d {
                c[i * d2 + d + j] = q[i * d + j] * alpha * h;
            }
        }
        let f = expm(&c, d2);
        let mut phi = vec![0.0; d * d];
        let mut f12 = vec![0.0; d * d];
        for i in 0..d {
            for j in 0..d {
                phi[i * d + j] = f[(d + i) * d2 + d + j];
                f12[i * d + j] = f[i * d2 + d + j] / alpha;
            }
        }
        let mut m = vec![0.0; d * d];
        for i in 0..d {
            for j in 0..d {
                m[i * d + j] = (0..d).map(|k| phi[k * d + i] * f12[k * d + j]).sum();
            }
        }
        // Symmetrise (round-off).
        for i in 0..d {
            for j in 0..i {
                let s = 0.5 * (m[i * d + j] + m[j * d + i]);
                m[i * d + j] = s;
                m[j * d + i] = s;
            }
        }
        // Guard functionals.
        let mut ells: Vec<(Vec<f64>, What)> = Vec::new();
        let unit = |k: usize| {
            let mut r = vec![0.0; d];
            r[k] = 1.0;
            r
        };
        // Row vector times a D×D row-major matrix.
        let times = |r: &[f64], mat: &[f64]| -> Vec<f64> {
            (0..d).map(|j| (0..d).map(|k| r[k] * mat[k * d + j]).sum()).collect()
        };
        for (end, mode, node) in [(0, modes.r, 0), (1, modes.b, last)] {
            match mode {
                Mode::Forward | Mode::Backward => {
                    let mut r = unit(n + node);
                    r[n + node] = -mode.sign();
                    ells.push((r, What::Speed));
                }
                Mode::Stuck => {
                    // T_e = k_e (phi_j - phi_i) + c_e (w_j - w_i) - d_i w_i + tau_i.
                    let j = if node == 0 { 1 } else { node - 1 };
                    let mut r = vec![0.0; d];
                    r[j] += ch.k[j.min(node)];
                    r[node] -= ch.k[j.min(node)];
                    r[n + j] += ch.c_e;
                    r[n + node] -= ch.c_e + ch.d[node];
                    r[2 * n + end] = 1.0;
                    ells.push((r, What::Release(end)));
                }
            }
        }
        if modes.b != Mode::Stuck {
            ells.push((times(&unit(n + last), &a), What::NoExtremum));
        }
        let tests = ells
            .iter()
            .map(|(row, what)| {
                let r3 = times(&times(&times(row, &a), &a), &a);
                // Safety factor 2 over the bound (round-off in the products).
                Test { c4: 2.0 * self.dual_norm(&r3), what: *what }
            })
            .collect();
        // The stacked matrix G (see [`Entry`]), built row-major, stored column-major.
        let a_phi = matmul(&a, &phi, d);
        let mut rows: Vec<Vec<f64>> = Vec::new();
        rows.extend((0..2 * n).map(|i| phi[i * d..(i + 1) * d].to_vec()));
        rows.extend((0..2 * n).map(|i| a[i * d..(i + 1) * d].to_vec()));
        rows.extend((0..2 * n).map(|i| a_phi[i * d..(i + 1) * d].to_vec()));
        rows.extend((0..d).map(|i| m[i * d..(i + 1) * d].to_vec()));
        for (row, _) in &ells {
            let la = times(row, &a);
            rows.push(row.clone());
            rows.push(times(row, &phi));
            rows.push(la.clone());
            rows.push(times(&la, &phi));
        }
        // Padded to whole blocks of LANES rows; block b holds its rows column by column.
        let nr = rows.len().div_ceil(LANES) * LANES;
        debug_assert!(nr <= MAX_ROWS);
        let mut g = vec![0.0; nr * d];
        for (i, r) in rows.iter().enumerate() {
            for j in 0..d {
                g[(i / LANES) * LANES * d + j * LANES + i % LANES] = r[j];
            }
        }
        Entry { modes, h, g, rows: nr, tests }
    }

    /// Starts a new run with an empty cache, so that a run's result does not depend on what
    /// the solver ran before (bit for bit). Keeping propagators across runs was tried: with
    /// a bounded cache, which (modes, h) get a slot then depends on the earlier runs (the
    /// closed loop builds one solver per run anyway, so nothing is lost).
    pub fn new_run(&mut self) {
        self.seen.clear();
        self.entries.clear();
    }

    fn entry(&mut self, modes: Modes, h: f64) -> Option<usize> {
        let h = canonical(h);
        if self.entries.get(self.last).is_some_and(|e| e.modes == modes && e.h == h) {
            return Some(self.last);
        }
        if let Some(i) = self.entries.iter().position(|e| e.modes == modes && e.h == h) {
            self.last = i;
            return Some(i);
        }
        if self.entries.len() >= MAX_ENTRIES {
            return None;
        }
        if let Some(k) = self.seen.iter().position(|&(m, s)| m == modes && s == h) {
            self.seen.swap_remove(k);
            let e = self.build(modes, h);
            self.entries.push(e);
            return Some(self.entries.len() - 1);
        }
        if self.seen.len() >= 4 * MAX_ENTRIES {
            self.seen.remove(0);
        }
        self.seen.push((modes, h));
        None
    }

    /// One exact step of length `h` from (phi, w) in `modes` under `input`, written into
    /// (phi, w); returns the viscous dissipation over the step (J). None, with nothing
    /// changed, when no propagator is cached for (modes, h) yet or a guard or extremum
    /// test fails (the caller then takes its exact Taylor step). `f` are the signed
    /// Coulomb torques of the slipping ends (0 when stuck), N·m.
    pub fn step(
        &mut self,
        modes: Modes,
        h: f64,
        x: (&mut [f64], &mut [f64]),
        input: &HeldInput,
        f: (f64, f64),
    ) -> Option<f64> {
        let k = self.entry(modes, h)?;
        // One monomorphised kernel per chain length (fixed-size, unrolled loops).
        match self.n {
            2 => self.kernel::<6>(k, h, x, input, f),
            3 => self.kernel::<8>(k, h, x, input, f),
            4 => self.kernel::<10>(k, h, x, input, f),
            5 => self.kernel::<12>(k, h, x, input, f),
            6 => self.kernel::<14>(k, h, x, input, f),
            7 => self.kernel::<16>(k, h, x, input, f),
            _ => self.kernel::<18>(k, h, x, input, f),
        }
    }

    fn kernel<const D: usize>(
        &self,
        k: usize,
        h: f64,
        x: (&mut [f64], &mut [f64]),
        input: &HeldInput,
        f: (f64, f64),
    ) -> Option<f64> {
        let n = self.n;
        debug_assert_eq!(D, 2 * n + 2);
        let e = &self.entries[k];
        let (phi, w) = x;
        // Angles relative to node 0: a rigid rotation is in the kernel of Ã and of every
        // guard row (springs act on twists only), so this changes nothing in exact
        // arithmetic, and keeps the round-off of Φz and of the guards at the size of the
        // twists instead of the absolute angles (which grow with time: 3e4 rad after
        // 300 s at 100 rad/s would put ~1e-12 rad/s of round-off into a speed guard).
        let phi_ref = phi[0];
        let mut z0 = [0.0; D];
        for (z, p) in z0.iter_mut().zip(phi.iter()) {
            *z = p - phi_ref;
        }
        z0[n..2 * n].copy_from_slice(w);
        z0[2 * n] = input.t_m - f.0;
        z0[2 * n + 1] = -f.1;
        // out = G z0, a block of LANES rows at a time held in registers (z0[0] = 0 exactly:
        // column 0 is skipped).
        let nr = e.rows;
        let mut buf = [0.0; MAX_ROWS];
        let out = &mut buf[..nr];
        for (o, blk) in out.chunks_exact_mut(LANES).zip(e.g.chunks_exact(LANES * D)) {
            let mut acc = [0.0; LANES];
            for j in 1..D {
                let zj = z0[j];
                for l in 0..LANES {
                    acc[l] += blk[j * LANES + l] * zj;
                }
            }
            o.copy_from_slice(&acc);
        }
        let mut z1 = z0;
        z1[..2 * n].copy_from_slice(&out[..2 * n]);
        let v0 = &out[2 * n..4 * n];
        let v1 = &out[4 * n..6 * n];
        let mz = &out[6 * n..6 * n + D];
        // ||v_0||_E.
        let ch = &self.chain;
        let mut vn = 0.0;
        for i in 0..n {
            vn += ch.m[i] * v0[n + i] * v0[n + i];
            if i + 1 < n {
                vn += ch.k[i] * (v0[i] - v0[i + 1]).powi(2);
            }
        }
        let h_c = e.h;
        let delta = h - h_c;
        let h4 = h_c.powi(4) / 384.0 * vn.sqrt();
        for (t, gd) in e.tests.iter().zip(out[6 * n + D..].chunks_exact(4)) {
            let (g0, g1, d0, d1) = (gd[0], gd[1], gd[2], gd[3]);
            let (b1, b2) = (g0 + h_c * d0 / 3.0, g1 - h_c * d1 / 3.0);
            let bound = t.c4 * h4 + (delta * d1).abs();
            let hi = g0.max(g1).max(b1.max(b2)) + bound;
            let lo = g0.min(g1).min(b1.min(b2)) - bound;
            let ok = match t.what {
                What::Speed => hi < super::events::EPS_SPEED,
                What::Release(end) => {
                    let fr = if end == 0 { &input.rotary } else { &input.bit };
                    let eps = super::events::EPS_TORQUE_REL * fr.t_s.max(1.0);
                    hi < fr.t_s + eps && lo > -fr.t_s - eps
                }
                What::NoExtremum => lo > 0.0 || hi < 0.0,
            };
            if !ok {
                return None;
            }
        }
        // Dissipation z0ᵀ M z0.
        let mut e_visc = 0.0;
        for (p, z) in mz.iter().zip(&z0) {
            e_visc += p * z;
        }
        if delta != 0.0 {
            for i in 0..2 * n {
                z1[i] += delta * v1[i];
            }
            let mut p = 0.0;
            for i in 0..n {
                p += ch.d[i] * z1[n + i] * z1[n + i];
                if i + 1 < n {
                    p += ch.c_e * (z1[n + i] - z1[n + i + 1]).powi(2);
                }
            }
            e_visc += delta * p;
        }
        for (p, z) in phi.iter_mut().zip(&z1[..n]) {
            *p = z + phi_ref;
        }
        w.copy_from_slice(&z1[n..2 * n]);
        Some(e_visc)
    }
}
