//! Time-stepping solver of the n-element string with wellbore (side) friction at every
//! node: each node sticks and slips on its own with set-valued (exact) Coulomb friction.
//!
//! # Why time stepping
//! The exact event solver ([`super::string_solver`]) locates every stick/slip event; with
//! side friction at N + 1 nodes the events come in cascades (a slip front running down
//! the string switches every node it passes), so an event-exact run of a 1,000-node well
//! would locate ~10⁵ events per simulated second. Instead this solver takes fixed steps
//! and resolves the friction inclusion in each step at each node exactly in the
//! set-valued sense (Moreau's sweeping process, Moreau 1988 / Jean 1999, with the lumped
//! chain as the smooth part), which is O(N) per step.
//!
//! # Scheme (symplectic Euler with a friction projection)
//! For node i with inertia m_i, and at step n (step h):
//! v_free = w^n + h/m_i·(k_{i-1}(phi^n_{i-1} - phi^n_i) + k_i(phi^n_{i+1} - phi^n_i) - d_i w^n_i + [i = 0] T_m),
//! w^{n+1} = v_free + h/m_i·r_i, phi^{n+1} = phi^n + h·w^{n+1},
//! with the friction reaction r_i (N·m) of node i from its static limit S_i (the side
//! friction of its half elements, [`StringParams::side_friction_limits`], plus T_s,r at
//! node 0 and T_s,b at node N) and its slip level D_i(|w|) = f_rat·S_i,side (+ the end's slip
//! law). Let r* = -m_i v_free/h, the reaction that stops the node within the step.
//! * Exact friction (`velocity_threshold` = 0): a node at rest (w^n = 0) stays stuck when
//!   |r*| <= S_i (r = r*, w^{n+1} = 0 exactly), else slips with r = -D_i·sign(v_free). A
//!   slipping node feels r = -D_i·sign(w^n); if that would carry its speed through zero
//!   within the step, the speed reaches 0 inside the step and the node sticks if
//!   |r*| <= S_i, else it reverses (r = -D_i·sign(v_free)). This is the exact solution of
//!   the step's inclusion m(w^{n+1} - v_free)/h ∈ -Friction(w^{n+1}) with the static limit
//!   at w = 0 and the dynamic level elsewhere.
//! * The paper's band (`velocity_threshold` = omega_th > 0, Aarsnes & Shor 2018, sec. 3, and
//!   their open code): a node with |w^n| < omega_th takes r = clamp(r*, -S_i, S_i) (it stops
//!   if the static band can hold it, else is pushed towards rest with the static level);
//!   a faster node feels r = -D_i·sign(w^n).
//!
//! # Step, stability, order
//! The undamped smooth part is the symplectic Euler (Störmer-Verlet in kick-drift form)
//! map of the chain, stable exactly for h·omega_max < 2, omega_max² the largest
//! eigenvalue of M⁻¹K (computed by Sturm bisection, [`WellSolver::max_step_of`]; the
//! damping rows of [`Chain::norm_bound`] are added to it when the chain is damped). The
//! step is h = Ts/ceil(Ts/h_max), h_max = [`CFL`]·2/omega_bound. This is the best step
//! for the method: 2/omega_max is its stability limit, not a bound on it, and on a uniform
//! pipe 2/omega_max = Δx/c, the CFL condition of the paper's upwind scheme; at CFL 1 the
//! scheme is exact for the uniform lumped wave equation (u^{n+1}_i = u^n_{i+1} +
//! u^n_{i-1} − u^{n-1}_i, d'Alembert on the grid: the dispersion of lumping and of the
//! time step cancel), so the step should sit as near the limit as stability allows. On a
//! sectioned string omega_max is set by the element of shortest travel time (a BHA element
//! of Well A: 1.0 ms at N = 1000), and the drill pipe runs at CFL ~0.9. Measured on Well
//! A: a smaller CFL is less accurate, not more (at N = 1000 the old step 0.91 ms put the
//! first long release at 4.32 s and the first cycle's peak motor torque at 14,251 N·m,
//! 1 ms gives 4.19 s and 13,968 N·m, N = 4000 gives 4.21 s and 13,970 N·m). (Gershgorin's bound,
//! used before, is 10% above omega_max on Well A: 66,000 instead of 60,000 steps for 60 s.)
//! The scheme is first order in h at a friction switch (the switch is resolved to within
//! one step) and second order in smooth slip (symplectic Euler is first order per se, but
//! on the chain it is the leapfrog scheme shifted by half a step in w); tests/well.rs
//! (`well_a_converges_in_n`) measures Well A's cycles at N, 2N and 4N.
//!
//! # Inner loop
//! O(N) per step in one pass over the interior nodes: element torques from phi^n, the
//! projection, w^{n+1} and phi^{n+1} (into the buffer of phi^{n-1}), fused. Structure of
//! arrays with every per-node constant of the step precomputed (h/m_i, m_i/h, S_i,
//! f_rat·S_i); the projection's cases are all computed and one selected by bit masks, so
//! the loop has no branch per node and the compiler vectorises it (SSE2, and AVX2 where the
//! CPU has it: the step is compiled twice and chosen at run time, with the same IEEE
//! operations in the same order, so both give the same bits). The work terms go to
//! per-node scratch arrays, summed in four fixed partial sums (a serial sum would bound
//! the loop by the add latency). No allocation per step. Interior nodes that cannot
//! change (at rest, with resting neighbours, for two steps: the lower string while it is
//! stuck) are skipped ([`WellSolver::update_frozen`]; the same bits as computing them).
//! Measured on Well A (N = 1000, 60 s, 60,000 steps, `cargo bench --bench well` on a
//! loaded 2-core machine): 0.14 s thread CPU for the whole run, 2.4 ns per node and step
//! (0.64-0.83 s and ~10 ns before: scalar, branchy, 66,000 steps).
//!
//! # Energy
//! With E^n = ½ Σ m_i (w^n_i)² + ½ Σ k_j (Δphi^n_j)(Δphi^{n-1}_j) (the scheme's conserved
//! quadratic form: the kinetic energy plus the elastic energy of the mean of two
//! consecutive twists, which tends to ½ Σ k Δphi² as h -> 0), one step obeys exactly
//! E^{n+1} - E^n = h·Σ_i (T_ext,i - d_i w^n_i + r_i)·(w^{n+1}_i + w^n_i)/2,
//! (multiply the speed update by (w^{n+1} + w^n)/2 and use h w^{n+1} = phi^{n+1} - phi^n,
//! h w^n = phi^n - phi^{n-1}). The solver accumulates these three work terms (input,
//! viscous, friction with its side part apart), so the balance closes to rounding with
//! E^n as the stored energy ([`PlantSolver::stored_energy`]); E^n differs from the
//! continuous energy by O(h).

use super::solver::{PlantSolver, SolverStats, Stop};
use crate::error::SimError;
use crate::plant::drillstring::ix;
use crate::plant::string::{Chain, StringParams};
use crate::plant::{Friction, HeldInput, Mode, Modes, NY};

/// Fraction of the stability limit h·omega_max < 2 the step uses.
pub const CFL: f64 = 0.99;

/// Mode switches of the ends reported as events per advance (the rest are only counted:
/// a chattering end would otherwise flood the trace).
const MAX_EVENTS_PER_ADVANCE: usize = 8;

/// Interior nodes are processed in chunks of this many lanes, each lane with its own
/// energy accumulators (independent sums: the loop has no serial dependency through the
/// sums and compiles to SIMD; the summation order is fixed, so results are bit-for-bit
/// reproducible).
const LANES: usize = 4;

/// The wellbore-friction solver (module docs).
///
/// Layout: structure of arrays over the N + 1 nodes, all per-node constants of the step
/// (h/m_i, m_i/h, the static and dynamic side-friction levels) precomputed, so that the
/// interior pass is one branch-free loop (selects instead of branches, module docs
/// "Inner loop") over the element torques of the previous pass.
#[derive(Debug, Clone)]
pub struct WellSolver {
    chain: Chain,
    /// h/m_i, s/(kg·m²).
    hm: Vec<f64>,
    /// m_i/h, kg·m²/s.
    moh: Vec<f64>,
    /// Static side-friction limit per node, N·m.
    side: Vec<f64>,
    /// Dynamic side-friction level per node f_rat·side, N·m.
    side_dyn: Vec<f64>,
    /// Whether the CPU has AVX2 ([`WellSolver::step_once`]).
    avx2: bool,
    /// Whether any node or element has damping (else the viscous pass is skipped).
    damped: bool,
    f_rat: f64,
    threshold: f64,
    h: f64,
    t: f64,
    phi: Vec<f64>,
    phi_prev: Vec<f64>,
    w: Vec<f64>,
    /// Per interior node r_i·mean_i and d_i w_i·mean_i of the current step (scratch).
    work: Vec<f64>,
    visc: Vec<f64>,
    /// Nodes from here to the bit are at rest now (w = 0) ([`WellSolver::update_frozen`]).
    zero_from: usize,
    /// Interior nodes above this one (frozen + 1 ..= N - 1) cannot change in the next step
    /// and are skipped ([`WellSolver::update_frozen`]); N + 1 = none.
    frozen: usize,
    input: HeldInput,
    /// (E_in, E_visc, E_fric total, E_fric side), J.
    e: [f64; 4],
    steps: u64,
    events: u64,
    modes: Modes,
}

impl WellSolver {
    /// A solver of `p` (with or without a `[well]`) whose step divides the controller
    /// sample time `sample_time` (s); `step` overrides the automatic step (it must be
    /// within the stability limit [`WellSolver::max_step_of`]: the spec layer rejects a
    /// larger `sim.step`; here a larger one is cut to the limit).
    pub fn new(p: &StringParams, sample_time: f64, step: Option<f64>) -> Self {
        let chain = p.chain();
        let h_max = Self::max_step_of(&chain);
        let target = step.map_or(h_max, |h| h.min(h_max));
        let per = (sample_time / target).ceil().max(1.0);
        let h = sample_time / per;
        let n = chain.nodes();
        let last = n - 1;
        let well = p.well.as_ref();
        let f_rat = well.map_or(1.0, |w| w.friction_ratio);
        let side = p.side_friction_limits();
        // h/m_i as the first version computed it (ends h·(1/m), interior h/m): same bits.
        let hm = (0..n).map(|i| if i == 0 || i == last { h * (1.0 / chain.m[i]) } else { h / chain.m[i] }).collect();
        WellSolver {
            hm,
            moh: chain.m.iter().map(|m| m / h).collect(),
            side_dyn: side.iter().map(|s| f_rat * s).collect(),
            side,
            avx2: cpu_has_avx2(),
            damped: chain.d.iter().any(|&d| d != 0.0) || chain.c_e != 0.0,
            f_rat,
            threshold: well.map_or(0.0, |w| w.velocity_threshold),
            h,
            t: 0.0,
            phi: vec![0.0; n],
            phi_prev: vec![0.0; n],
            w: vec![0.0; n],
            work: vec![0.0; n.saturating_sub(2)],
            visc: vec![0.0; n.saturating_sub(2)],
            zero_from: n,
            frozen: n,
            input: HeldInput { t_m: 0.0, rotary: Friction::none(), bit: Friction::none() },
            e: [0.0; 4],
            steps: 0,
            events: 0,
            modes: Modes { r: Mode::Stuck, b: Mode::Stuck },
            chain,
        }
    }

    /// Stability limit CFL·2/omega_bound of the chain, s, with omega_bound = omega_max plus
    /// the damping rows of [`Chain::norm_bound`] (zero for an undamped chain) and
    /// omega_max² the largest eigenvalue of M⁻¹K, found by Sturm bisection on the symmetric
    /// tridiagonal M^-1/2 K M^-1/2 to 1e-13 relative (O(N) per bisection step). On Well A
    /// (N = 1000) Gershgorin's bound, used before, is 10% above omega_max: its rows at the
    /// section interfaces add the neighbours' larger k/sqrt(m m') terms.
    pub fn max_step_of(chain: &Chain) -> f64 {
        CFL * 2.0 / (omega_max(chain) + damping_rows(chain))
    }

    /// The step in use, s.
    pub fn step(&self) -> f64 {
        self.h
    }

    /// Node angles phi_0..phi_N, rad.
    pub fn node_angles(&self) -> &[f64] {
        &self.phi
    }

    /// Work done by the side (wellbore) friction so far, J (dissipated: >= 0 up to the
    /// O(h) sign changes of the discrete form).
    pub fn side_friction_work(&self) -> f64 {
        self.e[3]
    }

    /// Torque in element j (between nodes j and j + 1), N·m.
    pub fn element_torque(&self, j: usize) -> f64 {
        self.chain.k[j] * (self.phi[j] - self.phi[j + 1])
    }

    /// Nodes stuck (speed exactly 0) now.
    pub fn stuck_nodes(&self) -> usize {
        self.w.iter().filter(|&&w| w == 0.0).count()
    }

    fn end_modes(&self) -> Modes {
        let m = |w: f64| {
            if w > 0.0 {
                Mode::Forward
            } else if w < 0.0 {
                Mode::Backward
            } else {
                Mode::Stuck
            }
        };
        Modes { r: m(self.w[0]), b: m(self.w[self.w.len() - 1]) }
    }

    /// The friction reaction of one node (module docs): returns (w^{n+1}, r, stuck).
    /// `hm` = h/m_i, `s_lim` the static limit, `d_lev` the slip level, N·m.
    #[inline(always)]
    fn project(w: f64, v_free: f64, hm: f64, s_lim: f64, d_lev: f64, thr: f64) -> (f64, f64, bool) {
        let r_stop = -v_free / hm;
        if thr > 0.0 {
            if w.abs() < thr {
                if r_stop.abs() <= s_lim {
                    return (0.0, r_stop, true);
                }
                let r = s_lim.copysign(r_stop);
                return (v_free + hm * r, r, false);
            }
            let r = -d_lev.copysign(w);
            return (v_free + hm * r, r, false);
        }
        if w != 0.0 {
            let r_dyn = -d_lev.copysign(w);
            let v_try = v_free + hm * r_dyn;
            if v_try * w > 0.0 {
                return (v_try, r_dyn, false);
            }
        }
        if r_stop.abs() <= s_lim {
            return (0.0, r_stop, true);
        }
        let r = -d_lev.copysign(v_free);
        (v_free + hm * r, r, false)
    }

    /// One end node (0: the top drive with the motor torque and the rotary friction; N:
    /// the bit with its friction), scalar: returns the node's new speed and adds its
    /// work terms to `e`. `f` is the net elastic torque on the node, N·m.
    #[inline]
    fn end_node(&self, i: usize, f: f64, e: &mut [f64; 4]) -> f64 {
        let (ext, end) = if i == 0 { (self.input.t_m, &self.input.rotary) } else { (0.0, &self.input.bit) };
        let (h, thr) = (self.h, self.threshold);
        let w = self.w[i];
        let di = self.chain.d[i];
        let side = self.side[i];
        let s_lim = side + end.t_s;
        let d_lev = self.f_rat * side + end.slip(w.abs());
        let hm = self.hm[i];
        let (v, r, stuck) = Self::project(w, w + hm * (f - di * w + ext), hm, s_lim, d_lev, thr);
        let mean = 0.5 * (v + w);
        e[0] += h * ext * mean;
        e[1] += h * di * w * mean;
        let work = -h * r * mean;
        e[2] += work;
        if side > 0.0 {
            // The side part: exact when slipping (the levels add); in proportion to
            // the static limits when stuck or held by the band.
            let share = if stuck || (thr > 0.0 && w.abs() < thr) {
                side / s_lim
            } else if d_lev > 0.0 {
                self.f_rat * side / d_lev
            } else {
                0.0
            };
            e[3] += work * share;
        }
        v
    }

    /// One step (module docs): on x86-64 CPUs with AVX2 the same code compiled for AVX2
    /// (4 nodes per instruction instead of 2; the same IEEE operations in the same order,
    /// no FMA contraction, so the same bits as the baseline SSE2 code).
    fn step_once(&mut self) {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is true only when the running CPU reports AVX2
            // (`is_x86_feature_detected!` in `new`), the one requirement of `step_avx2`.
            unsafe { self.step_avx2() };
            return;
        }
        self.step_body();
    }

    /// [`WellSolver::step_once`] compiled with AVX2 enabled.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn step_avx2(&mut self) {
        self.step_body();
    }

    #[inline(always)]
    fn step_body(&mut self) {
        let n = self.chain.nodes();
        let last = n - 1;
        let h = self.h;
        let mut e = [0.0; 4];
        // The two end nodes (their speeds and angles are written after the interior
        // pass, which reads phi^n and the interior speeds only).
        let k = &self.chain.k;
        let (t_top, t_bit) = (k[0] * (self.phi[0] - self.phi[1]), k[last - 1] * (self.phi[last - 1] - self.phi[last]));
        let v0 = self.end_node(0, -t_top, &mut e);
        let v_last = self.end_node(last, t_bit, &mut e);
        // Interior nodes (side friction only): one branch-free pass.
        if last > 1 {
            let (ev, ef) = self.interior();
            e[1] += h * ev;
            e[2] += h * ef;
            e[3] += h * ef;
        }
        self.w[0] = v0;
        self.w[last] = v_last;
        self.update_frozen();
        self.phi_prev[0] = self.phi[0] + h * v0;
        self.phi_prev[last] = self.phi[last] + h * v_last;
        // phi^{n+1} was written into the older buffer (phi^{n-1}).
        std::mem::swap(&mut self.phi_prev, &mut self.phi);
        for (acc, x) in self.e.iter_mut().zip(e) {
            *acc += x;
        }
        self.t += h;
        self.steps += 1;
    }

    /// After a step: the nodes at rest from `zero_from` to the bit now, and `frozen`, the
    /// first node from which on every node was at rest before and after the step. An
    /// interior node i > frozen is then at rest with its neighbours, which did not move in
    /// the step: its next step has the same inputs (phi_{i-1}, phi_i, phi_{i+1}, w_i = 0) as
    /// the step it just took, hence the same result (at rest, the same work terms, already
    /// in the scratch arrays; phi^{n+1} = phi^n already in the other angle buffer), and is
    /// skipped. Node `frozen` itself is computed (its upper neighbour may move).
    #[inline(always)]
    fn update_frozen(&mut self) {
        let last = self.w.len() - 1;
        let mut z = last + 1;
        if self.w[last] == 0.0 {
            // Nodes frozen + 1 ..= last - 1 were skipped: still at rest.
            let mut i = if self.frozen < last - 1 { self.frozen } else { last - 1 };
            z = i + 1;
            while i >= 1 && self.w[i] == 0.0 {
                z = i;
                i -= 1;
            }
        }
        self.frozen = z.max(self.zero_from);
        self.zero_from = z;
    }

    /// The interior nodes 1..N-1 (module docs "Inner loop"): new speeds in place and
    /// phi^{n+1} into `phi_prev`, returns (Σ d_i w_i·mean_i, -Σ r_i·mean_i) with
    /// mean_i = (w^{n+1}_i + w^n_i)/2 (times h: the viscous and friction work of the step).
    #[inline(always)]
    fn interior(&mut self) -> (f64, f64) {
        match (self.threshold > 0.0, self.damped) {
            (true, false) => self.interior_pass::<true, false>(),
            (true, true) => self.interior_pass::<true, true>(),
            (false, false) => self.interior_pass::<false, false>(),
            (false, true) => self.interior_pass::<false, true>(),
        }
    }

    /// [`WellSolver::interior`] for one case: one fused loop (element torques from phi^n,
    /// the projection, phi^{n+1}) without branches or index checks (zipped slices,
    /// selects), which the compiler vectorises; the per-node work terms go to scratch
    /// arrays and are summed after it in [`LANES`] fixed partial sums.
    #[inline(always)]
    fn interior_pass<const BAND: bool, const DAMPED: bool>(&mut self) -> (f64, f64) {
        let n = self.w.len();
        let last = n - 1;
        // Nodes 1..=act (the frozen ones after are skipped, `update_frozen`).
        let act = self.frozen.min(last - 1);
        let (h, thr) = (self.h, self.threshold);
        let w = &mut self.w[1..=act];
        let p_new = &mut self.phi_prev[1..=act];
        let work = &mut self.work[..act];
        let visc = &mut self.visc[..act];
        let (pl, pc, pr) = (&self.phi[..act], &self.phi[1..=act], &self.phi[2..act + 2]);
        let (kl, kr) = (&self.chain.k[..act], &self.chain.k[1..=act]);
        let hm = &self.hm[1..=act];
        let moh = &self.moh[1..=act];
        let s = &self.side[1..=act];
        let dl = &self.side_dyn[1..=act];
        let dv = &self.chain.d[1..=act];
        let outs = w.iter_mut().zip(p_new.iter_mut()).zip(work.iter_mut().zip(visc.iter_mut()));
        let angles = pl.iter().zip(pc).zip(pr).zip(kl.iter().zip(kr));
        let consts = hm.iter().zip(moh).zip(s.iter().zip(dl)).zip(dv);
        for (((wi, pn), (wk, vk)), ((((&a, &b), &c), (&ka, &kb)), (((&hmi, &mohi), (&si, &dli)), &dvi))) in
            outs.zip(angles.zip(consts))
        {
            let w0 = *wi;
            // Element torques left and right (the operations of Chain's k_j (phi_j - phi_{j+1})).
            let (t_left, t_right) = (ka * (a - b), kb * (b - c));
            let f = if DAMPED { t_left - t_right - dvi * w0 } else { t_left - t_right };
            let (v, r) = node_reaction::<BAND>(w0, f, hmi, mohi, si, dli, thr);
            let mean = 0.5 * (v + w0);
            *wk = r * mean;
            if DAMPED {
                *vk = dvi * w0 * mean;
            }
            *wi = v;
            *pn = b + h * v;
        }
        let len = last - 1;
        let ev = if DAMPED { lane_sum(&self.visc[..len]) } else { 0.0 };
        (ev, -lane_sum(&self.work[..len]))
    }

    /// [`PlantSolver::stored_energy`]'s sums, in [`LANES`] partial sums.
    #[inline(always)]
    fn stored_energy_body(&self) -> f64 {
        let ch = &self.chain;
        let n = self.w.len();
        let (m, w) = (&ch.m[..n], &self.w[..n]);
        let mut kin = [0.0; LANES];
        for (mc, wc) in m.chunks(LANES).zip(w.chunks(LANES)) {
            for (l, (&mi, &wi)) in mc.iter().zip(wc).enumerate() {
                kin[l] += 0.5 * mi * wi * wi;
            }
        }
        let ne = n - 1;
        let (k, p0, p1, q0, q1) =
            (&ch.k[..ne], &self.phi[..ne], &self.phi[1..n], &self.phi_prev[..ne], &self.phi_prev[1..n]);
        let mut el = [0.0; LANES];
        let it =
            k.chunks(LANES).zip(p0.chunks(LANES)).zip(p1.chunks(LANES)).zip(q0.chunks(LANES).zip(q1.chunks(LANES)));
        for (((kc, ac), bc), (cc, dc)) in it {
            for l in 0..kc.len() {
                el[l] += 0.5 * kc[l] * (ac[l] - bc[l]) * (cc[l] - dc[l]);
            }
        }
        let sum = |a: [f64; LANES]| (a[0] + a[1]) + (a[2] + a[3]);
        sum(kin) + sum(el)
    }

    /// [`WellSolver::stored_energy_body`] compiled with AVX2 enabled.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn stored_energy_avx2(&self) -> f64 {
        self.stored_energy_body()
    }
}

/// Σ x in [`LANES`] partial sums (lane l takes x[l], x[l + LANES], ...), then
/// (s_0 + s_1) + (s_2 + s_3): a fixed order, vectorisable.
fn lane_sum(x: &[f64]) -> f64 {
    let mut acc = [0.0; LANES];
    let mut it = x.chunks_exact(LANES);
    for c in &mut it {
        for l in 0..LANES {
            acc[l] += c[l];
        }
    }
    for (l, v) in it.remainder().iter().enumerate() {
        acc[l] += v;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// The friction projection of one interior node (module docs, the same cases as
/// [`WellSolver::project`] but branch-free: every case is computed and one selected, so
/// the interior loop compiles to SIMD): `wi` the speed w^n (rad/s), `f` the net torque
/// (N·m), `hm` = h/m_i, `moh` = m_i/h, `s` and `dl` the static and dynamic side-friction
/// levels (N·m), `thr` the band (rad/s, used when `BAND`). Returns (w^{n+1}, r).
#[inline(always)]
fn node_reaction<const BAND: bool>(wi: f64, f: f64, hm: f64, moh: f64, s: f64, dl: f64, thr: f64) -> (f64, f64) {
    // The free (friction-less) speed, the reaction that stops the node within the step
    // and whether the static level can supply it.
    let v_free = wi + hm * f;
    let r_stop = -v_free * moh;
    let holds = r_stop.abs() <= s;
    if BAND {
        let slow = wi.abs() < thr;
        let r_held = sel(r_stop > s, s, sel(r_stop < -s, -s, r_stop));
        let r = sel(slow, r_held, -dl.copysign(wi));
        let v = sel(slow & holds, 0.0, v_free + hm * r);
        (v, r)
    } else {
        let r_dyn = -dl.copysign(wi);
        let v_try = v_free + hm * r_dyn;
        // Keeps slipping the same way (false at rest: wi·v_try = 0).
        let keep = v_try * wi > 0.0;
        let r_rev = -dl.copysign(v_free);
        let v_rev = v_free + hm * r_rev;
        let r = sel(keep, r_dyn, sel(holds, r_stop, r_rev));
        let v = sel(keep, v_try, sel(holds, 0.0, v_rev));
        (v, r)
    }
}

/// `if c { a } else { b }` by bit masks (the compiler keeps it a select and vectorises the
/// loop around it; written as an `if`, it turns it into a branch).
#[inline(always)]
fn sel(c: bool, a: f64, b: f64) -> f64 {
    let m = u64::from(c).wrapping_neg();
    f64::from_bits((a.to_bits() & m) | (b.to_bits() & !m))
}

/// Whether the running CPU has AVX2 (false off x86-64).
fn cpu_has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// omega_max of the undamped chain, rad/s: sqrt of the largest eigenvalue of M⁻¹K (Sturm
/// bisection, [`WellSolver::max_step_of`]).
fn omega_max(chain: &Chain) -> f64 {
    let n = chain.nodes();
    if n < 2 {
        return 0.0;
    }
    let kl = |i: usize| if i > 0 { chain.k[i - 1] } else { 0.0 };
    let kr = |i: usize| if i + 1 < n { chain.k[i] } else { 0.0 };
    let a: Vec<f64> = (0..n).map(|i| (kl(i) + kr(i)) / chain.m[i]).collect();
    let b2: Vec<f64> = (0..n - 1).map(|i| chain.k[i] * chain.k[i] / (chain.m[i] * chain.m[i + 1])).collect();
    // Eigenvalues of the symmetric tridiagonal (a, sqrt(b2)) below x.
    let below = |x: f64| crate::plant::string::sturm_count(&a, &b2, x);
    let off = |i: usize| b2.get(i).map_or(0.0, |v| v.sqrt());
    let upper = (0..n).map(|i| a[i] + off(i) + if i > 0 { off(i - 1) } else { 0.0 }).fold(0.0, f64::max);
    let (mut lo, mut hi) = (0.0_f64, upper * (1.0 + 1e-12) + 1e-300);
    while hi - lo > 1e-13 * hi {
        let mid = 0.5 * (lo + hi);
        if below(mid) >= n {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    // hi is above every eigenvalue (to rounding in the count).
    hi.sqrt()
}

/// The damping rows of [`Chain::norm_bound`]: max_i (d_i + Σ_j c_e)/m_i + Σ_j c_e/sqrt(m_i m_j),
/// 1/s (a bound on ||M^-1/2 C M^-1/2||).
fn damping_rows(chain: &Chain) -> f64 {
    let n = chain.nodes();
    (0..n)
        .map(|i| {
            let mut sc = chain.d[i] / chain.m[i];
            for j in [i.wrapping_sub(1), i + 1] {
                if j < n {
                    sc += chain.c_e / (chain.m[i] * chain.m[j]).sqrt() + chain.c_e / chain.m[i];
                }
            }
            sc
        })
        .fold(0.0, f64::max)
}

impl PlantSolver for WellSolver {
    fn reset(&mut self, t0: f64, _t_end: f64, y0: [f64; NY], input: HeldInput) -> Modes {
        crate::plant::string::start_from_ends(&y0, &mut self.phi, &mut self.w);
        for ((pp, p), v) in self.phi_prev.iter_mut().zip(&self.phi).zip(&self.w) {
            *pp = p - self.h * v;
        }
        self.t = t0;
        self.input = input;
        self.e = [0.0; 4];
        (self.zero_from, self.frozen) = (self.w.len(), self.w.len());
        self.modes = self.end_modes();
        self.modes
    }

    fn set_input(&mut self, input: HeldInput) -> bool {
        self.input = input;
        false
    }

    fn advance(&mut self, t_stop: f64) -> Result<Stop, SimError> {
        let mut reported = 0;
        while t_stop - self.t > 0.5 * self.h {
            self.step_once();
            let m = self.end_modes();
            if m != self.modes {
                let before = self.modes;
                self.modes = m;
                self.events += 1;
                if reported < MAX_EVENTS_PER_ADVANCE && t_stop - self.t > 0.5 * self.h {
                    return Ok(Stop::Event { t: self.t, before, after: m });
                }
                reported += 1;
            }
            if !self.w[0].is_finite() || !self.phi[0].is_finite() {
                let y = self.state();
                return Err(SimError::NonFinite { t: self.t, state: [y[0], y[1], y[2], y[3]] });
            }
        }
        // Off-grid stops (schedule steps, sensor captures) land on the nearest step: the
        // time of an input change is resolved to h/2, the method's own order.
        self.t = t_stop;
        Ok(Stop::Reached)
    }

    fn time(&self) -> f64 {
        self.t
    }

    fn state(&self) -> [f64; NY] {
        let last = self.w.len() - 1;
        let mut y = [0.0; NY];
        y[ix::PHI_R] = self.phi[0];
        y[ix::W_R] = self.w[0];
        y[ix::PHI_B] = self.phi[last];
        y[ix::W_B] = self.w[last];
        y[ix::E_IN] = self.e[0];
        y[ix::E_VISC] = self.e[1];
        y[ix::E_FRIC] = self.e[2];
        y
    }

    fn modes(&self) -> Modes {
        self.modes
    }

    fn stats(&self) -> SolverStats {
        SolverStats { steps: self.steps, rejected: 0, rhs: self.steps, events: self.events, restarts: 0 }
    }

    fn input(&self) -> HeldInput {
        self.input
    }

    fn surface_torque(&self) -> f64 {
        self.element_torque(0)
    }

    fn stored_energy(&self) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is true only when the running CPU reports AVX2.
            return unsafe { self.stored_energy_avx2() };
        }
        self.stored_energy_body()
    }

    fn string_node_speeds(&self) -> Option<&[f64]> {
        Some(&self.w)
    }
}

/// The solver of a string setup with a `[well]` (chosen by [`super::closed_loop::solver_for`]);
/// its step is `sim.step` when the scenario gives one (solver = "fixed-step").
pub fn solver_for_well(sp: &StringParams, setup: &super::setup::SimSetup) -> WellSolver {
    let step = match setup.solver {
        super::setup::SolverSetup::FixedStep { h } => Some(h),
        _ => None,
    };
    WellSolver::new(sp, setup.timing.sample_time, step)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::string::Well;

    /// A 300-element deviated string (vertical, then 60°) started by a constant top torque
    /// above break-off, so that nodes stick, slip and re-stick.
    fn solver(threshold: f64) -> WellSolver {
        let mut p = StringParams { elements: 300, ..StringParams::default() };
        p.well = Some(Well {
            survey: vec![[0.0, 0.0], [1000.0, 0.0], [1600.0, 60.0]],
            mud_density: 1200.0,
            friction_static: 0.3,
            friction_ratio: 0.6,
            velocity_threshold: threshold,
        });
        let t_m = 1.3 * p.break_off_torque();
        let mut s = WellSolver::new(&p, 0.01, None);
        s.reset(0.0, 10.0, [0.0; NY], HeldInput { t_m, rotary: Friction::none(), bit: Friction::none() });
        s
    }

    /// The AVX2 build of the step and the baseline one give the same bits (same operations
    /// in the same order; the interior loop's selects and lane sums are order-fixed), with
    /// the band and with exact friction; and the run is not trivial (nodes stick and slip).
    #[test]
    fn avx2_and_baseline_steps_agree_bit_for_bit() {
        for thr in [0.0, 1.0] {
            let mut a = solver(thr);
            let mut b = solver(thr);
            a.avx2 = cpu_has_avx2();
            b.avx2 = false;
            let mut stuck_seen = false;
            let mut restuck = 0;
            for _ in 0..3000 {
                let moving: Vec<bool> = a.w.iter().map(|&w| w != 0.0).collect();
                a.step_once();
                b.step_once();
                let stuck = a.stuck_nodes();
                stuck_seen |= stuck > 0 && stuck < a.w.len();
                restuck += a.w.iter().zip(&moving).filter(|(&w, &was)| was && w == 0.0).count();
            }
            assert!(stuck_seen, "threshold {thr}: some nodes stuck while others slip");
            assert!(restuck > 0, "threshold {thr}: moving nodes stick again");
            let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a.w), bits(&b.w), "threshold {thr}");
            assert_eq!(bits(&a.phi), bits(&b.phi), "threshold {thr}");
            assert_eq!(a.e.map(f64::to_bits), b.e.map(f64::to_bits), "threshold {thr}");
            assert_eq!(a.stored_energy().to_bits(), b.stored_energy().to_bits());
        }
    }

    /// omega_max is the chain's: on a uniform free-free chain of N elements with end masses
    /// m/2 the eigenvalues of M⁻¹K are 4(k/m)·sin²(j·pi/(2N)), j = 0..N (the DCT-I
    /// spectrum; checked with numpy's eigvalsh), so omega_max = 2 sqrt(k/m) = 2c/Δx and
    /// the step limit is CFL·Δx/c, the paper's CFL condition.
    #[test]
    fn step_is_cfl_times_the_exact_stability_limit() {
        let n = 200;
        let (m, k) = (3.0, 5.0e6);
        let mut mm = vec![m; n + 1];
        mm[0] = 0.5 * m;
        mm[n] = 0.5 * m;
        let ch = Chain { m: mm, d: vec![0.0; n + 1], k: vec![k; n], c_e: 0.0 };
        let want = 2.0 * (k / m).sqrt();
        let got = omega_max(&ch);
        assert!((got / want - 1.0).abs() < 1e-10, "{got} vs {want}");
        assert!(got <= ch.norm_bound());
        assert!((WellSolver::max_step_of(&ch) * got - 2.0 * CFL).abs() < 1e-9);
    }
}
