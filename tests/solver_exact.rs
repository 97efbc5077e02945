//! The exact chain solver on the two-inertia model (`sim.solver = "exact"`): cached matrix
//! exponentials for the affine (Coulomb) modes with a Taylor fallback, against the
//! DOPRI5 event solver (rtol 1e-12), against its own Taylor-only path, the energy
//! balance, and a stick event inside one long step that end-point signs would miss.

mod common;

use common::*;
use stickslip::metrics::energy_balance;
use stickslip::plant::{Friction, HeldInput, Mode, PlantParams, NY};
use stickslip::sim::string_solver::ChainSolver;
use stickslip::sim::{LoopOptions, PlantSolver, Stop};

const SETS: [&str; 2] = ["sim.duration=100", "sim.window=[50,100]"];

/// Relative difference with a floor (for quantities that may be 0); equal infinities agree.
fn rel(a: f64, b: f64, floor: f64) -> f64 {
    if a == b {
        return 0.0;
    }
    (a - b).abs() / a.abs().max(b.abs()).max(floor)
}

#[test]
fn exact_solver_agrees_with_dopri5_on_the_paper_coulomb_cases() {
    for name in ["paper-fig3-u7.3", "paper-fig3-u7.4", "paper-fig3-u8.1", "paper-fig3-u8.3"] {
        let mut sets = SETS.to_vec();
        sets.extend(["sim.rtol=1e-12", "sim.atol=1e-14"]);
        let dopri = run(&scenario(name, &sets));
        sets.push("sim.solver=exact");
        let exact = run(&scenario(name, &sets));
        let (a, b) = (&dopri.summary.metrics, &exact.summary.metrics);
        assert_eq!(a.mode_switches, b.mode_switches, "{name}");
        assert_metrics_close(a, b, 1e-6, &format!("{name}: DOPRI5 vs exact"));
        // States at every sample instant (rows that are not events or extrema).
        let (ta, tb) = (&dopri.output.trace, &exact.output.trace);
        let ia: Vec<usize> = (0..ta.len()).filter(|&i| !ta.is_event[i]).collect();
        let ib: Vec<usize> = (0..tb.len()).filter(|&i| !tb.is_event[i]).collect();
        assert_eq!(ia.len(), ib.len(), "{name}: sample rows");
        let scale_w = ta.w_b.iter().chain(&ta.w_r).fold(0.0_f64, |m, v| m.max(v.abs()));
        for (&i, &j) in ia.iter().zip(&ib) {
            assert_eq!(ta.t[i], tb.t[j]);
            for (col_a, col_b, what) in [(&ta.w_r, &tb.w_r, "w_r"), (&ta.w_b, &tb.w_b, "w_b")] {
                let d = (col_a[i] - col_b[j]).abs() / scale_w;
                assert!(d < 1e-6, "{name} t = {}: {what} {} vs {}", ta.t[i], col_a[i], col_b[j]);
            }
            let twist_a = ta.phi_r[i] - ta.phi_b[i];
            let twist_b = tb.phi_r[j] - tb.phi_b[j];
            assert!(rel(twist_a, twist_b, 1.0) < 1e-6, "{name} t = {}: twist {twist_a} vs {twist_b}", ta.t[i]);
            assert!(rel(ta.phi_b[i], tb.phi_b[j], 1.0) < 1e-6, "{name} t = {}: phi_b", ta.t[i]);
        }
        // The viscous dissipation by Van Loan's integral against DOPRI5's quadrature.
        let (ea, eb) = (ta.e_visc[ta.len() - 1], tb.e_visc[tb.len() - 1]);
        assert!(rel(ea, eb, 1e-12) < 1e-6, "{name}: E_visc {ea} vs {eb}");
        // The energy balance closes (all four terms computed independently).
        let bal = energy_balance(tb, (0.0, 100.0));
        assert!(bal.relative < 1e-8, "{name}: energy balance {bal:?}");
    }
}

#[test]
fn cached_exponentials_and_taylor_series_agree() {
    let spec = scenario("paper-fig3-u7.4", &SETS);
    let opts = LoopOptions { time_updates: false, record_nodes: true };
    let go = |fast: bool| {
        let mut s = ChainSolver::two_inertia(&spec.plant);
        s.affine_fast_path = fast;
        let mut ctrl = spec.controller.build("open-loop");
        let out = stickslip::engine::simulate_with(&mut s, &spec, ctrl.as_mut(), &opts).unwrap();
        (out.trace, out.stats)
    };
    let ((fast, sf), (taylor, st)) = (go(true), go(false));
    // The fast path takes one step per sample interval, the Taylor path steps of up to
    // rho = 2 that also carry the dense output: the work differs, the results must not.
    assert!(sf.rhs < st.rhs / 5, "Taylor coefficients computed: fast path {} vs Taylor {}", sf.rhs, st.rhs);
    let i_f: Vec<usize> = (0..fast.len()).filter(|&i| !fast.is_event[i]).collect();
    let i_t: Vec<usize> = (0..taylor.len()).filter(|&i| !taylor.is_event[i]).collect();
    assert_eq!(i_f.len(), i_t.len());
    for (&i, &j) in i_f.iter().zip(&i_t) {
        assert!((fast.w_b[i] - taylor.w_b[j]).abs() < 1e-9 * 42.0, "t = {}: w_b", fast.t[i]);
        assert!((fast.phi_b[i] - taylor.phi_b[j]).abs() < 1e-9 * (1.0 + taylor.phi_b[j].abs()), "phi_b");
        assert!((fast.e_visc[i] - taylor.e_visc[j]).abs() < 1e-9 * (1.0 + taylor.e_visc[j]), "E_visc");
    }
}

/// The rotary table turns at W = 1 rad/s (inertia 1e9: the bit cannot slow it) without
/// friction; the bit (J_b, k, no damping, Coulomb T_c) slips forward with
/// w_b(t) = W - B cos(ω(t - t_c)), ω = sqrt(k (J_r + J_b)/(J_r J_b)) ≈ 2π rad/s, from
/// w_b(0) = W - B cos(ω t_c) and phi_b(0) = -(T_c + J_b w_b'(0))/k (J_b w_b' = k·twist - T_c).
/// With B = 1.01 W its speed first reaches 0 at t* = t_c - acos(W/B)/ω and is below 0 only
/// for 2·acos(1/1.01)/ω ≈ 0.045 s around t_c = 1.5 h, inside the second step [h, 2h]
/// (h = the solver's longest step ≈ 0.32 s; stops at multiples of h), at whose ends
/// w_b > 0 (checked). The second step of a mode and length is the first one propagated
/// by the cached exponential, so the fast path meets the dip and must reject it by its
/// bounds; the solver must then stop at t* (the first root of a guard that changes sign
/// twice inside the step) and stick the bit (|T_e| <= T_s). With B = 0.9 W nothing happens.
#[test]
fn a_speed_dip_inside_one_step_is_found() {
    let w = 1.0_f64;
    let (j_b, k) = (0.0318, 0.0318 * (2.0 * std::f64::consts::PI).powi(2));
    let p = PlantParams { j_r: 1e9, j_b, k, c: 0.0, c_r: 0.0, c_b: 0.0, k_m: 1.0 };
    let omega = (k * (p.j_r + j_b) / (p.j_r * j_b)).sqrt();
    let t_c = 0.05;
    let input = HeldInput { t_m: 0.0, rotary: Friction::coulomb(0.0, 0.0), bit: Friction::coulomb(0.5, t_c) };
    let mut s = ChainSolver::two_inertia(&p);
    let h = s.max_step();
    let centre = 1.5 * h;
    let start = |b: f64| {
        let mut y0 = [0.0; NY];
        y0[1] = w;
        y0[3] = w - b * (omega * centre).cos();
        let dw0 = -b * omega * (omega * centre).sin();
        y0[2] = -(t_c + j_b * dw0) / k;
        y0
    };
    let speed = |b: f64, t: f64| w - b * (omega * (t - centre)).cos();
    let half = (w / 1.01).acos() / omega;
    assert!(half < 0.5 * h && speed(1.01, h) > 0.0 && speed(1.01, 2.0 * h) > 0.0, "dip inside (h, 2h), h = {h}");
    let first_event = |s: &mut ChainSolver, b: f64| {
        s.reset(0.0, 6.0 * h, start(b), input);
        for i in 1..=6 {
            loop {
                match s.advance(i as f64 * h).unwrap() {
                    Stop::Reached => break,
                    Stop::Event { t, after, .. } => return Some((t, after)),
                    Stop::Extremum => {}
                }
            }
        }
        None
    };
    assert_eq!(first_event(&mut s, 0.9), None, "no dip with B = 0.9 W");
    // The fast path did serve steps here (it is the one that must reject the dip below):
    // with it the Taylor orders spent are fewer than with Taylor steps only.
    let orders_fast = s.stats().rhs;
    s.affine_fast_path = false;
    assert_eq!(first_event(&mut s, 0.9), None, "no dip with B = 0.9 W (Taylor only)");
    let orders_taylor = s.stats().rhs;
    assert!(orders_fast < orders_taylor, "fast path unused: {orders_fast} vs {orders_taylor} Taylor orders");
    s.affine_fast_path = true;
    let (t, after) = first_event(&mut s, 1.01).expect("the dip was missed");
    let t_star = centre - half;
    assert!((t - t_star).abs() < 1e-9, "event at {t}, analytic {t_star}");
    assert_eq!(after.b, Mode::Stuck, "the bit sticks");
}

/// A reused solver (its cache is emptied at every run) gives a run's result bit for bit
/// equal to a fresh solver's, whatever it ran before.
#[test]
fn a_reused_solver_gives_the_same_bits_as_a_fresh_one() {
    let opts = LoopOptions { time_updates: false, record_nodes: true };
    let a = scenario("paper-fig3-u7.4", &SETS);
    let b = scenario("paper-fig3-u8.1", &SETS);
    let go = |s: &mut ChainSolver, spec: &stickslip::input::ScenarioSpec| {
        let mut ctrl = spec.controller.build("open-loop");
        stickslip::engine::simulate_with(s, spec, ctrl.as_mut(), &opts).unwrap().trace
    };
    let fresh = go(&mut ChainSolver::two_inertia(&a.plant), &a);
    let mut reused = ChainSolver::two_inertia(&a.plant);
    go(&mut reused, &b);
    go(&mut reused, &a);
    let again = go(&mut reused, &a);
    assert_eq!(fresh, again);
}

/// The checks of tests/paper_claims.rs that decide whether the two-inertia default could
/// move to the exact solver, run on it: the independent scipy DOP853 reference (rtol 1e-12,
/// tools/reference/RESULTS.md) to 1e-8, and the verdicts at both ends of the reference's
/// Fig. 3 threshold brackets (lower u_c in [7.385754, 7.385760], upper in [8.153876,
/// 8.153882]) and the Fig. 4 (4) damping bracket [0.0403015, 0.0403021].
#[test]
fn exact_solver_meets_the_paper_reference() {
    let exact = |name: &str, set: &str| {
        let mut sets = vec!["sim.solver=exact"];
        if !set.is_empty() {
            sets.push(set);
        }
        run(&scenario(name, &sets)).summary.metrics
    };
    let close = |a: f64, b: f64| (a - b).abs() < 1e-8 * b.abs();
    let m = exact("paper-fig3-u7.4", "");
    assert!(close(m.bit_speed_max, 41.58648280209612), "{}", m.bit_speed_max);
    assert!(close(m.stick_slip_period.unwrap(), 9.91411610458476));
    assert!(close(m.stick_fraction, 0.7719292756478175), "{}", m.stick_fraction);
    assert!(close(m.bit_speed_mean, 5.749600183178041), "{}", m.bit_speed_mean);
    assert_eq!(m.mode_switches, 20);
    let m = exact("paper-fig4-1", "");
    assert!(close(m.bit_speed_max, 46.10277822288848), "{}", m.bit_speed_max);
    assert!(close(m.stick_fraction, 0.6156170438835922), "{}", m.stick_fraction);
    assert!(close(m.stick_slip_period.unwrap(), 6.8011902441545065));
    assert!(close(m.bit_speed_mean, 10.40608365831435));
    assert_eq!(m.mode_switches, 30);
    use stickslip::report::verdict::Verdict;
    let verdict = |m: &stickslip::metrics::Metrics| match Verdict::of(m) {
        Verdict::Suppressed | Verdict::Oscillation | Verdict::Backspin => "slip",
        Verdict::Stuck => "stop",
        _ => "stick-slip",
    };
    for (u, want) in [(7.385754, "stop"), (7.385760, "stick-slip"), (8.153876, "stick-slip"), (8.153882, "slip")] {
        let m = exact("paper-fig3-u7.4", &format!("controller.u={u}"));
        assert_eq!(verdict(&m), want, "u = {u}");
    }
    for (c_b, want) in [(0.0403015, "stick-slip"), (0.0403021, "slip")] {
        let m = exact("paper-fig4-4", &format!("plant.c_b={c_b}"));
        assert_eq!(verdict(&m), want, "c_b = {c_b}");
    }
}
