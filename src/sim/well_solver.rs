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
//! map of the chain, stable exactly for h·omega_max < 2; omega_max <= sqrt(max Gershgorin
//! row of M^-1/2 K M^-1/2) ([`Chain::norm_bound`], which adds the damping rows). The step
//! is h = Ts/ceil(Ts/h_max), h_max = [`CFL`]·2/[`Chain::norm_bound`] (on a uniform pipe
//! 2/omega_bound = Δx/c: the CFL condition of the paper's upwind scheme; at CFL 1 the
//! scheme is exact for the uniform lumped wave equation, the dispersion of lumping and of
//! the time step cancelling). The scheme is first order in h at a friction switch (the
//! switch is resolved to within one step) and second order in smooth slip (symplectic
//! Euler is first order per se, but on the chain it is the leapfrog scheme shifted by
//! half a step in w); tests/well_solver.rs measures the order on Well A.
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

/// The wellbore-friction solver (module docs).
#[derive(Debug, Clone)]
pub struct WellSolver {
    chain: Chain,
    inv_m: Vec<f64>,
    /// Static side-friction limit per node, N·m.
    side: Vec<f64>,
    f_rat: f64,
    threshold: f64,
    h: f64,
    sample_time: f64,
    t: f64,
    phi: Vec<f64>,
    phi_prev: Vec<f64>,
    w: Vec<f64>,
    w_new: Vec<f64>,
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
        let well = p.well.as_ref();
        WellSolver {
            inv_m: chain.m.iter().map(|m| 1.0 / m).collect(),
            side: p.side_friction_limits(),
            f_rat: well.map_or(1.0, |w| w.friction_ratio),
            threshold: well.map_or(0.0, |w| w.velocity_threshold),
            chain,
            h,
            sample_time,
            t: 0.0,
            phi: vec![0.0; n],
            phi_prev: vec![0.0; n],
            w: vec![0.0; n],
            w_new: vec![0.0; n],
            input: HeldInput { t_m: 0.0, rotary: Friction::none(), bit: Friction::none() },
            e: [0.0; 4],
            steps: 0,
            events: 0,
            modes: Modes { r: Mode::Stuck, b: Mode::Stuck },
        }
    }

    /// Stability limit CFL·2/||A|| of the chain, s.
    pub fn max_step_of(chain: &Chain) -> f64 {
        CFL * 2.0 / chain.norm_bound()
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

    /// One step (module docs).
    fn step_once(&mut self) {
        let n = self.chain.nodes();
        let last = n - 1;
        let h = self.h;
        let thr = self.threshold;
        let f_rat = self.f_rat;
        let (k, d, m) = (&self.chain.k, &self.chain.d, &self.chain.m);
        let (phi, w) = (&self.phi, &self.w);
        let (mut e_in, mut e_visc, mut e_fric, mut e_side) = (0.0, 0.0, 0.0, 0.0);
        // The two end nodes: motor torque and the end friction laws besides the side friction.
        for i in [0, last] {
            let mut f = -d[i] * w[i];
            if i > 0 {
                f += k[i - 1] * (phi[i - 1] - phi[i]);
            }
            if i < last {
                f += k[i] * (phi[i + 1] - phi[i]);
            }
            let ext = if i == 0 { self.input.t_m } else { 0.0 };
            let end = if i == 0 { &self.input.rotary } else { &self.input.bit };
            let side = self.side[i];
            let s_lim = side + end.t_s;
            let d_lev = f_rat * side + end.slip(w[i].abs());
            let hm = h * self.inv_m[i];
            let (v, r, stuck) = Self::project(w[i], w[i] + hm * (f + ext), hm, s_lim, d_lev, thr);
            self.w_new[i] = v;
            let mean = 0.5 * (v + w[i]);
            e_in += h * ext * mean;
            e_visc += h * d[i] * w[i] * mean;
            let work = -h * r * mean;
            e_fric += work;
            if side > 0.0 {
                // The side part: exact when slipping (the levels add); in proportion to
                // the static limits when stuck or held by the band.
                let share = if stuck || (thr > 0.0 && w[i].abs() < thr) {
                    side / s_lim
                } else if d_lev > 0.0 {
                    f_rat * side / d_lev
                } else {
                    0.0
                };
                e_side += work * share;
            }
            if n == 1 {
                break;
            }
        }
        // Interior nodes: side friction only.
        if last > 1 {
            let (mut ev, mut ef) = (0.0, 0.0);
            for i in 1..last {
                let f = k[i - 1] * (phi[i - 1] - phi[i]) + k[i] * (phi[i + 1] - phi[i]) - d[i] * w[i];
                let hm = h / m[i];
                let side = self.side[i];
                let (v, r, _) = Self::project(w[i], w[i] + hm * f, hm, side, f_rat * side, thr);
                self.w_new[i] = v;
                let mean = 0.5 * (v + w[i]);
                ev += d[i] * w[i] * mean;
                ef -= r * mean;
            }
            e_visc += h * ev;
            e_fric += h * ef;
            e_side += h * ef;
        }
        std::mem::swap(&mut self.phi_prev, &mut self.phi);
        // phi^{n+1} = phi^n + h w^{n+1} (phi^n is now in phi_prev).
        for ((p, pp), v) in self.phi.iter_mut().zip(&self.phi_prev).zip(&self.w_new) {
            *p = pp + h * v;
        }
        std::mem::swap(&mut self.w, &mut self.w_new);
        self.e[0] += e_in;
        self.e[1] += e_visc;
        self.e[2] += e_fric;
        self.e[3] += e_side;
        self.t += h;
        self.steps += 1;
    }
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
        let _ = self.sample_time;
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
        let kin: f64 = self.chain.m.iter().zip(&self.w).map(|(m, w)| 0.5 * m * w * w).sum();
        let el: f64 = (0..self.chain.k.len())
            .map(|j| {
                0.5 * self.chain.k[j] * (self.phi[j] - self.phi[j + 1]) * (self.phi_prev[j] - self.phi_prev[j + 1])
            })
            .sum();
        kin + el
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
