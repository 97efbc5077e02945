//! The string's stick/slip EVENTS against an independent hybrid reference integrator
//! (issue 11, "event and reference integration agree"): an n-element string (N = 6..12)
//! started from rest under a constant motor torque (open loop), run through several
//! stick-slip cycles by [`ChainSolver`] (exact Taylor propagation, events located on the
//! step polynomials) and by the reference below, which shares no code with the solver
//! (only the slip-law formula `Friction::slip` and the parameter types).
//!
//! # The reference
//! The lumped chain of `plant::string` (node inertias m_i, element stiffness k_e, element
//! damping c_e, node damping d_i; node 0 carries T_m and the top friction, node N the bit
//! friction), y = (phi_0..phi_N, w_0..w_N, E_in, E_visc, E_fric), integrated by classical
//! RK4 at the fixed step h = 1e-4 s with compensated (Kahan) summation of the increments
//! and time kept as t_event + k·h (no drift of a running sum). The paper's stick/slip
//! logic at both ends, written out here:
//! * a slipping end (direction s = ±1) obeys m w' = T_e - s·f(s·w) (the law's smooth
//!   continuation, so that the step that locates the crossing is smooth); when s·w
//!   becomes negative inside a step, the crossing time tau is found by bisection (to the
//!   last bit) on the RK4 map tau -> RK4(y, tau), the state is re-stepped to it and w set
//!   to exactly 0; then the end sticks if |T_e| <= T_s, else slips towards T_e (reversal);
//! * a stuck end has w = 0, w' = 0 exactly; its external torque T_e (spring/damper
//!   torque of its element - d_i·0, + T_m at node 0) is watched, and when |T_e| exceeds
//!   T_s inside a step the release time is located the same way; it then slips towards T_e;
//! * at rest at t = 0 an end is stuck iff |T_e| <= T_s.
//!
//! # Error order and tolerances
//! Between events RK4 has global error O(h^4); each event time is the root of the RK4
//! map, so its error is (state error)/|guard slope| = O(h^4) (a transversal crossing:
//! w' != 0 at a stick, T_e' != 0 at a release), and the state after it stays O(h^4): the
//! whole hybrid run is O(h^4). A priori, for the highest mode omega_max = 2 sqrt(k_e/J_e)
//! (17-25 rad/s for N = 8-12), RK4's per-step phase error (omega h)^5/120 over T = 40 s
//! gives at most T·omega_max^5·h^4/120 <= 4e-10 relative at h = 1e-4 s, i.e. event times
//! to ~1e-9 s at guard slopes of order (speed scale)/s; the slow modes that carry the
//! energy do far better. The test measures the error instead: with R_h, R_2h, R_4h the
//! reference at h, 2h, 4h, the O(h^4) regime is checked (|R_4h - R_2h| / |R_2h - R_h| > 8;
//! 16 expected, 15.2-16.7 measured) and Richardson then gives the error of R_h as
//! ~|R_2h - R_h|/15. The solver must agree with R_h within tol = |R_2h - R_h| + floor
//! (15 times the estimated reference error), per quantity: event times (s), node angles
//! and speeds at the end (relative to the largest |phi|, |w|), and E_in, E_visc, E_fric
//! (relative to E_in). The floor, 1e-12 (s, or relative), is the rounding level of the
//! two methods (what R_{h/2} and the solver agree to: <= 1e-12).
//! Measured: event times within 6e-14..1.2e-12 s, end speeds 1e-13..5e-12 relative,
//! energies <= 2e-14 relative (|R_2h - R_h|: 1.3e-12..1.7e-11 s, 1.4e-12..6.5e-11).
//! The mode sequence (before/after of every event) must be identical.

mod common;

use common::scenario;
use stickslip::plant::drillstring::ix;
use stickslip::plant::string::{Chain, StringParams};
use stickslip::plant::{Friction, HeldInput, Mode, Modes, SlipLaw, NY};
use stickslip::sim::string_solver::ChainSolver;
use stickslip::sim::{PlantSolver, Stop};

/// One mode change: time (s), modes before and after.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Switch {
    t: f64,
    before: Modes,
    after: Modes,
}

/// The end of a run: node angles (rad) and speeds (rad/s), (E_in, E_visc, E_fric) (J).
#[derive(Debug, Clone, PartialEq)]
struct Final {
    phi: Vec<f64>,
    w: Vec<f64>,
    e: [f64; 3],
}

/// A run: its mode changes and final state.
#[derive(Debug, Clone, PartialEq)]
struct Run {
    initial: Modes,
    switches: Vec<Switch>,
    end: Final,
}

/// The hybrid reference: classical RK4 with fixed step `h` on the chain equations of
/// `plant::string`, stick/slip at node 0 and node N (see the module docs).
struct Reference {
    ch: Chain,
    input: HeldInput,
    h: f64,
}

/// The lumped chain written out from the pipe data (module docs of `plant::string`):
/// J_p = pi/32 (OD^4 - ID^4), k_e = G J_p N/L, J_e = rho J_p L/N split half to each node of
/// an element, m_0 = J_r + J_e/2, m_N = J_b + J_e/2; d_i = damping·L/N inside, half of it
/// plus c_r, c_b at the ends; no element damping.
fn lumped_chain(s: &StringParams) -> Chain {
    let n = s.elements;
    let sec = &s.sections[0];
    let jp = std::f64::consts::PI / 32.0 * (sec.outer_diameter.powi(4) - sec.inner_diameter.powi(4));
    let je = sec.density * jp * sec.length / n as f64;
    let de = s.damping * sec.length / n as f64;
    let mut m = vec![je; n + 1];
    let mut d = vec![de; n + 1];
    m[0] = s.j_r + 0.5 * je;
    m[n] = s.j_b + 0.5 * je;
    d[0] = s.c_r + 0.5 * de;
    d[n] = s.c_b + 0.5 * de;
    Chain { m, d, k: vec![sec.shear_modulus * jp * n as f64 / sec.length; n], c_e: 0.0 }
}

/// Index of end `e` (0 top, 1 bit) among the nodes.
fn end_node(n: usize, e: usize) -> usize {
    if e == 0 {
        0
    } else {
        n - 1
    }
}

impl Reference {
    fn n(&self) -> usize {
        self.ch.m.len()
    }

    fn friction(&self, e: usize) -> &Friction {
        if e == 0 {
            &self.input.rotary
        } else {
            &self.input.bit
        }
    }

    /// External torque at end `e`: the element's spring/damper torque, the node damping
    /// and (top) the motor torque, N·m.
    fn ext_torque(&self, y: &[f64], e: usize) -> f64 {
        let n = self.n();
        let (phi, w) = (&y[..n], &y[n..2 * n]);
        let (i, j) = if e == 0 { (0, 1) } else { (n - 1, n - 2) };
        let mut t = self.ch.k[0] * (phi[j] - phi[i]) + self.ch.c_e * (w[j] - w[i]) - self.ch.d[i] * w[i];
        if e == 0 {
            t += self.input.t_m;
        }
        t
    }

    /// Right-hand side in fixed modes: y = (phi_0..phi_N, w_0..w_N, E_in, E_visc, E_fric).
    fn rhs(&self, modes: [Mode; 2], y: &[f64], dy: &mut [f64]) {
        let n = self.n();
        let last = n - 1;
        let (k, c) = (self.ch.k[0], self.ch.c_e);
        let (phi, w) = (&y[..n], &y[n..2 * n]);
        let mut visc = 0.0;
        let mut fric = 0.0;
        for i in 0..n {
            dy[i] = w[i];
            let mut t = -self.ch.d[i] * w[i];
            visc += self.ch.d[i] * w[i] * w[i];
            if i > 0 {
                t += k * (phi[i - 1] - phi[i]) + c * (w[i - 1] - w[i]);
            }
            if i < last {
                t += k * (phi[i + 1] - phi[i]) + c * (w[i + 1] - w[i]);
                visc += c * (w[i] - w[i + 1]).powi(2);
            }
            if i == 0 {
                t += self.input.t_m;
            }
            dy[n + i] = t / self.ch.m[i];
        }
        for (e, &mode) in modes.iter().enumerate() {
            let i = end_node(n, e);
            match mode {
                Mode::Stuck => {
                    dy[i] = 0.0;
                    dy[n + i] = 0.0;
                }
                m => {
                    // Smooth continuation of the slip law through w = 0 (s·w may dip
                    // below zero inside the step that locates the zero crossing).
                    let s = m.sign();
                    let f = s * self.friction(e).slip(s * w[i]);
                    dy[n + i] -= f / self.ch.m[i];
                    fric += f * w[i];
                }
            }
        }
        dy[2 * n] = self.input.t_m * w[0];
        dy[2 * n + 1] = visc;
        dy[2 * n + 2] = fric;
    }

    /// The increment of one classical RK4 step of length `h` in fixed modes:
    /// h/6 (k1 + 2 k2 + 2 k3 + k4).
    fn rk4(&self, modes: [Mode; 2], y: &[f64], h: f64, buf: &mut [Vec<f64>; 5]) -> Vec<f64> {
        let [k1, k2, k3, k4, tmp] = buf;
        self.rhs(modes, y, k1);
        for i in 0..y.len() {
            tmp[i] = y[i] + 0.5 * h * k1[i];
        }
        self.rhs(modes, tmp, k2);
        for i in 0..y.len() {
            tmp[i] = y[i] + 0.5 * h * k2[i];
        }
        self.rhs(modes, tmp, k3);
        for i in 0..y.len() {
            tmp[i] = y[i] + h * k3[i];
        }
        self.rhs(modes, tmp, k4);
        (0..y.len()).map(|i| h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])).collect()
    }

    /// Guard of end `e` in mode `m` (crossed when > 0): a slipping end's speed against its
    /// direction, a stuck end's |T_e| over T_s.
    fn guard(&self, m: Mode, y: &[f64], e: usize) -> f64 {
        let n = self.n();
        match m {
            Mode::Stuck => self.ext_torque(y, e).abs() - self.friction(e).t_s,
            s => -s.sign() * y[n + end_node(n, e)],
        }
    }

    /// Modes at rest (the initial state): stuck while |T_e| <= T_s, else slipping towards T_e.
    fn at_rest(&self, y: &[f64], e: usize) -> Mode {
        let te = self.ext_torque(y, e);
        if te.abs() <= self.friction(e).t_s {
            Mode::Stuck
        } else if te > 0.0 {
            Mode::Forward
        } else {
            Mode::Backward
        }
    }

    fn run(&self, y0: &[f64], t_end: f64) -> Run {
        let n = self.n();
        let dim = 2 * n + 3;
        let mut buf: [Vec<f64>; 5] = std::array::from_fn(|_| vec![0.0; dim]);
        // State and its compensation (Kahan summation of the increments).
        let mut y = y0.to_vec();
        let mut comp = vec![0.0; dim];
        let kahan = |y: &mut Vec<f64>, comp: &mut Vec<f64>, inc: &[f64]| {
            for i in 0..y.len() {
                let d = inc[i] - comp[i];
                let s = y[i] + d;
                comp[i] = (s - y[i]) - d;
                y[i] = s;
            }
        };
        let mut modes = [self.at_rest(&y, 0), self.at_rest(&y, 1)];
        let initial = Modes { r: modes[0], b: modes[1] };
        // Time = t_seg + k h inside a segment between events (no drift of a running sum).
        let (mut t_seg, mut k) = (0.0, 0u64);
        let mut switches = Vec::new();
        loop {
            let t = t_seg + k as f64 * self.h;
            if t >= t_end - 1e-12 {
                break;
            }
            let h = self.h.min(t_end - t);
            let inc = self.rk4(modes, &y, h, &mut buf);
            let y1: Vec<f64> = y.iter().zip(&inc).map(|(a, b)| a + b).collect();
            let crossed: Vec<usize> = (0..2).filter(|&e| self.guard(modes[e], &y1, e) > 0.0).collect();
            if crossed.is_empty() {
                kahan(&mut y, &mut comp, &inc);
                k += 1;
                continue;
            }
            // Locate the earliest crossing on the RK4 map tau -> RK4(y, tau) by bisection,
            // keeping the end of the bracket where the guard has crossed.
            let mut best: Option<(f64, usize, Vec<f64>)> = None;
            for &e in &crossed {
                let (mut lo, mut hi) = (0.0, h);
                let mut inc_hi = inc.clone();
                loop {
                    let mid = 0.5 * (lo + hi);
                    if mid <= lo || mid >= hi {
                        break;
                    }
                    let inc_m = self.rk4(modes, &y, mid, &mut buf);
                    let ym: Vec<f64> = y.iter().zip(&inc_m).map(|(a, b)| a + b).collect();
                    if self.guard(modes[e], &ym, e) > 0.0 {
                        hi = mid;
                        inc_hi = inc_m;
                    } else {
                        lo = mid;
                    }
                }
                if best.as_ref().is_none_or(|b| hi < b.0) {
                    best = Some((hi, e, inc_hi));
                }
            }
            let (tau, e, inc_e) = best.unwrap();
            kahan(&mut y, &mut comp, &inc_e);
            let before = Modes { r: modes[0], b: modes[1] };
            let i = end_node(n, e);
            modes[e] = match modes[e] {
                Mode::Stuck => {
                    if self.ext_torque(&y, e) > 0.0 {
                        Mode::Forward
                    } else {
                        Mode::Backward
                    }
                }
                _ => {
                    y[n + i] = 0.0;
                    comp[n + i] = 0.0;
                    self.at_rest(&y, e)
                }
            };
            t_seg = t + tau;
            k = 0;
            switches.push(Switch { t: t_seg, before, after: Modes { r: modes[0], b: modes[1] } });
        }
        let end = Final { phi: y[..n].to_vec(), w: y[n..2 * n].to_vec(), e: [y[2 * n], y[2 * n + 1], y[2 * n + 2]] };
        Run { initial, switches, end }
    }
}

/// The solver's run, and the Taylor orders it summed (`SolverStats::rhs`): on chains of at
/// most 8 nodes with Coulomb laws most steps are the cached exponentials of `sim::affine`
/// (`fast`), which add none.
fn solver_run(s: &StringParams, input: HeldInput, t_end: f64, fast: bool) -> (Run, u64) {
    let mut solver = ChainSolver::for_string(s);
    solver.affine_fast_path = fast;
    let initial = solver.reset(0.0, t_end, [0.0; NY], input);
    let mut switches = Vec::new();
    loop {
        match solver.advance(t_end).unwrap() {
            Stop::Reached => break,
            Stop::Event { t, before, after } => switches.push(Switch { t, before, after }),
            Stop::Extremum => {}
        }
    }
    let y = solver.state();
    let end =
        Final { phi: solver.node_angles(), w: solver.node_speeds(), e: [y[ix::E_IN], y[ix::E_VISC], y[ix::E_FRIC]] };
    (Run { initial, switches, end }, solver.stats().rhs)
}

/// Largest differences between two runs with the same mode sequence: event times (s),
/// end angles and speeds relative to the largest |phi|, |w| of `b`, energies relative to
/// E_in of `b`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Diff {
    t: f64,
    phi: f64,
    w: f64,
    e: f64,
}

impl Diff {
    fn of(a: &Run, b: &Run) -> Diff {
        let max_abs = |v: &[f64]| v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        let max_diff = |x: &[f64], y: &[f64]| x.iter().zip(y).fold(0.0_f64, |m, (p, q)| m.max((p - q).abs()));
        Diff {
            t: a.switches.iter().zip(&b.switches).fold(0.0, |m, (x, y)| m.max((x.t - y.t).abs())),
            phi: max_diff(&a.end.phi, &b.end.phi) / max_abs(&b.end.phi),
            w: max_diff(&a.end.w, &b.end.w) / max_abs(&b.end.w),
            e: max_diff(&a.end.e, &b.end.e) / b.end.e[0],
        }
    }

    fn parts(&self) -> [(&'static str, f64); 4] {
        [("event time", self.t), ("angle", self.phi), ("speed", self.w), ("energy", self.e)]
    }
}

/// The mode sequence of a run: initial modes and (before, after) of every event.
fn sequence(r: &Run) -> (Modes, Vec<(Modes, Modes)>) {
    (r.initial, r.switches.iter().map(|s| (s.before, s.after)).collect())
}

/// Reference step, s.
const H: f64 = 1e-4;
/// Rounding floor of the comparison (s for event times, relative otherwise).
const FLOOR: f64 = 1e-12;

/// One case: the shipped field string (string-field-3000m: 3,000 m of 5" pipe, J_b = 400,
/// c_r = 50, c_b = 20, field friction T_s,r = 400, T_c,r = 150 N·m, bit mu_s = 0.8,
/// mu_c = 0.5, R_b = 0.108 m at Wob 50 kN, gamma 0.9 s/rad) with `elements`, top-drive
/// inertia `j_r` (kg·m²), slip law `law` at both ends, constant motor torque `u` (N·m).
struct Case {
    elements: usize,
    j_r: f64,
    law: fn(f64) -> SlipLaw,
    u: f64,
    t_end: f64,
    /// The top drive must stick and reverse too.
    top_events: bool,
}

fn check(name: &str, c: Case) {
    let elements = format!("string.elements={}", c.elements);
    let j_r = format!("plant.J_r={}", c.j_r);
    let spec = scenario("string-field-3000m", &[&elements, &j_r]);
    let s = spec.string_plant().unwrap();
    assert_eq!((s.elements, s.j_r), (c.elements, c.j_r));
    let gamma = match spec.rotary.law {
        SlipLaw::Exponential { gamma } => gamma,
        l => panic!("{l:?}"),
    };
    let bit = spec.bit_coefficients_at(0.0).at_wob(spec.operation.wob);
    let input = HeldInput {
        t_m: c.u,
        rotary: Friction { law: (c.law)(gamma), ..spec.rotary },
        bit: Friction { law: (c.law)(gamma), ..bit },
    };
    let (solver, orders) = solver_run(&s, input, c.t_end, true);
    if c.elements < 8 && matches!(input.bit.law, SlipLaw::Coulomb) {
        // The cached-exponential fast path served the run (fewer Taylor orders than the
        // Taylor steps alone), so it is what the reference checks here.
        let (_, taylor_orders) = solver_run(&s, input, c.t_end, false);
        eprintln!("{name}: Taylor orders {orders} with the fast path, {taylor_orders} without");
        assert!(2 * orders < taylor_orders, "{name}: the fast path served no steps ({orders} vs {taylor_orders})");
    }
    let y0 = vec![0.0; 2 * (c.elements + 1) + 3];
    let refs: Vec<Run> =
        [H, 2.0 * H, 4.0 * H].iter().map(|&h| Reference { ch: lumped_chain(&s), input, h }.run(&y0, c.t_end)).collect();
    for (x, z) in solver.switches.iter().zip(&refs[0].switches) {
        eprintln!("{name}: {:.13} {:?} -> {:?} | reference {:.13}", x.t, x.before, x.after, z.t);
    }
    for (r, h) in refs.iter().zip([H, 2.0 * H, 4.0 * H]) {
        assert_eq!(
            sequence(&solver),
            sequence(r),
            "{name}: mode sequence of the solver and of the reference at h = {h}"
        );
    }
    // At least two full stick-slip cycles of the bit (three stick onsets), and (when asked)
    // stick and reversal at the top.
    let bit_sticks = solver.switches.iter().filter(|s| s.after.b == Mode::Stuck && s.before.b != Mode::Stuck).count();
    assert!(bit_sticks >= 3, "{name}: {bit_sticks} bit stick onsets");
    if c.top_events {
        let top_sticks = solver.switches.iter().filter(|s| s.after.r == Mode::Stuck).count();
        let reversals =
            solver.switches.iter().filter(|s| s.after.r == Mode::Backward || s.after.b == Mode::Backward).count();
        assert!(top_sticks >= 2 && reversals >= 1, "{name}: top sticks {top_sticks}, reversals {reversals}");
    }
    let d1 = Diff::of(&refs[0], &refs[1]);
    let d2 = Diff::of(&refs[1], &refs[2]);
    let ds = Diff::of(&solver, &refs[0]);
    eprintln!(
        "{name}: {} events\n |S - R_h| {ds:?}\n |R_2h - R_h| {d1:?}\n |R_4h - R_2h| {d2:?}",
        solver.switches.len()
    );
    for (((what, a), (_, b)), (_, s)) in d1.parts().into_iter().zip(d2.parts()).zip(ds.parts()) {
        if a > 10.0 * FLOOR {
            assert!(b > 8.0 * a, "{name} {what}: the reference is not in its O(h^4) regime ({b:e} vs {a:e})");
        }
        let tol = a + FLOOR;
        assert!(s <= tol, "{name} {what}: solver vs reference {s:e} > tol {tol:e} (|R_2h - R_h| {a:e})");
    }
}

#[test]
fn field_string_exponential_law_bit_stick_slip_agrees_with_the_reference() {
    // The scenario's own open-loop torque (3680.3 N·m holds slip at 1 rad/s, unstable):
    // the bit sticks at 11.1, 19.1, 26.8, 34.4 s; the heavy top drive keeps slipping.
    let c = Case {
        elements: 10,
        j_r: 2900.0,
        law: |g| SlipLaw::Exponential { gamma: g },
        u: 3680.3,
        t_end: 40.0,
        top_events: false,
    };
    check("field exponential N=10", c);
}

/// A lighter top drive at a lower torque: the top reverses, sticks with the bit slipping,
/// and (bit stuck) sticks and reverses repeatedly; 29 events.
#[test]
fn light_top_drive_exponential_law_events_at_both_ends_agree_with_the_reference() {
    let c = Case {
        elements: 12,
        j_r: 1000.0,
        law: |g| SlipLaw::Exponential { gamma: g },
        u: 3000.0,
        t_end: 40.0,
        top_events: true,
    };
    check("J_r 1000 exponential N=12", c);
}

/// Coulomb laws (5) with a light top drive: top reversals and sticks, bit stick-slip; 25 events.
#[test]
fn light_top_drive_coulomb_law_events_at_both_ends_agree_with_the_reference() {
    let c = Case { elements: 8, j_r: 500.0, law: |_| SlipLaw::Coulomb, u: 3000.0, t_end: 40.0, top_events: true };
    check("J_r 500 coulomb N=8", c);
}

/// Coulomb laws (5) with a light top drive on a chain of 7 nodes: within the 8 nodes of
/// the cached matrix exponentials of `sim::affine`, so the fast path is what is checked.
#[test]
fn coulomb_law_on_a_short_chain_checks_the_cached_exponentials() {
    let c = Case { elements: 6, j_r: 500.0, law: |_| SlipLaw::Coulomb, u: 3000.0, t_end: 40.0, top_events: true };
    check("J_r 500 coulomb N=6 (fast path)", c);
}

/// The quotient law (8) on the field string: bit stick-slip, 9 events.
#[test]
fn field_string_quotient_law_agrees_with_the_reference() {
    let c = Case {
        elements: 9,
        j_r: 2900.0,
        law: |g| SlipLaw::Quotient { gamma: g },
        u: 3680.3,
        t_end: 40.0,
        top_events: false,
    };
    check("field quotient N=9", c);
}
