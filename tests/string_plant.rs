//! The n-element string and the exact Taylor solver ([`ChainSolver`]): agreement with the
//! paper's two-inertia model and its DOPRI5 event solver, the N = 1 string equal to the
//! two-inertia model, energy balance, and agreement with a fine RK4 reference.

mod common;

use common::*;
use stickslip::input::ScenarioSpec;
use stickslip::metrics::energy_balance;
use stickslip::plant::drillstring::ix;
use stickslip::plant::string::StringParams;
use stickslip::plant::{HeldInput, PlantParams, NY};
use stickslip::sim::string_solver::ChainSolver;
use stickslip::sim::Settings;
use stickslip::sim::{EventSolver, PlantSolver, Stop};

#[test]
fn two_inertia_chain_agrees_with_the_dopri5_event_solver_on_fig3() {
    for name in ["paper-fig3-u7.4", "paper-fig3-u8.1", "paper-fig4-1", "paper-fig4-3"] {
        let spec = scenario(name, &["sim.rtol=1e-12", "sim.atol=1e-14"]);
        let mut ev = EventSolver::new(spec.plant, Settings { rtol: 1e-12, atol: 1e-14, ..Settings::default() });
        let a = run_solver(&mut ev, &spec);
        let mut ex = ChainSolver::two_inertia(&spec.plant);
        let b = run_solver(&mut ex, &spec);
        let (ma, mb) = (metrics_of(&a, &spec), metrics_of(&b, &spec));
        eprintln!("{name}: dopri5 {:?}\n taylor {:?}\n stats {:?} vs {:?}", ma, mb, a.stats, b.stats);
        assert_metrics_close(&ma, &mb, 1e-6, name);
        let eb = energy_balance(&b.trace, (0.0, spec.sim.duration));
        assert!(eb.relative < 1e-10, "{name}: {eb:?}");
    }
}

/// The field case of the timing target, as a scenario: 3,000 m of 5" pipe (in the test's
/// StringParams), J_r = 2900, J_b = 400, c_r = 50, c_b = 20, the friction of
/// field-low-speed1 (T_s,r = 400, T_c,r = 150 N·m; bit mu_s = 0.8, mu_c = 0.5,
/// R_b = 0.108 m, Wob = 50 kN) with the given law, open loop at `u` N·m.
fn field_toml(law: &str, u: f64) -> String {
    let gamma = if law == "coulomb" { String::new() } else { "gamma = 0.9".to_string() };
    format!(
        r#"name = "string-field-3000m"
[sim]
duration = 300.0
sample_time = 0.05
window = [100.0, 300.0]
[plant]
J_r = 2900
J_b = 400
k = 1.0
c = 0.0
c_r = 50
c_b = 20
[friction.rotary]
law = "{law}"
{gamma}
T_s = 400.0
T_c = 150.0
[friction.bit]
law = "{law}"
{gamma}
mu_s = 0.8
mu_c = 0.5
R_b = 0.108
[operation]
wob = 50000.0
[controller]
kind = "open-loop"
u = {u}
"#
    )
}

/// Open-loop torque holding the exponential-law slip equilibrium at 1 rad/s:
/// f_r(1) + c_r + f_b(1) + c_b = 150 + 250 e^-0.9 + 50 + 2700 + 1620 e^-0.9 + 20 N·m.
fn u_hold() -> f64 {
    150.0 + 250.0 * (-0.9f64).exp() + 50.0 + 2700.0 + 1620.0 * (-0.9f64).exp() + 20.0
}

fn field_string_spec(law: &str, u: f64, extra: &[&str]) -> ScenarioSpec {
    inline(&field_toml(law, u), extra)
}

fn string_of(spec: &ScenarioSpec, n: usize, damping: f64) -> StringParams {
    StringParams { elements: n, damping, ..StringParams::field_5in_3000m() }.with_ends(&spec.plant)
}

#[test]
fn field_string_sticks_and_closes_the_energy_balance() {
    for (damping, law) in [(0.0, "exponential"), (0.05, "coulomb"), (0.02, "quotient")] {
        let spec = field_string_spec(law, u_hold(), &[]);
        let s = string_of(&spec, 60, damping);
        let mut solver = ChainSolver::for_string(&s);
        let t0 = std::time::Instant::now();
        let out = run_solver(&mut solver, &spec);
        let wall = t0.elapsed().as_secs_f64();
        let m = metrics_of(&out, &spec);
        eprintln!("{law} damping {damping}: {wall:.3} s wall, {:?}\n{m:?}", out.stats);
        if law == "exponential" {
            assert!(m.bit_sticks, "stick-slip expected: {m:?}");
        }
        for window in [(0.0, spec.sim.duration), spec.sim.window] {
            let eb = energy_balance(&out.trace, window);
            eprintln!("{eb:?}");
            assert!(eb.residual.abs() < 1e-8 * eb.input.max(1.0), "{law} damping {damping} {window:?}: {eb:?}");
            assert!(eb.friction >= 0.0 && eb.viscous > 0.0);
        }
        assert_eq!(solver.node_speeds().len(), 61);
    }
}

/// CPU time of this thread (user + system), s, from /proc (Linux; 0 elsewhere). Used to
/// print timings that machine load does not inflate; nothing is asserted on them.
fn thread_cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/thread-self/stat") else { return 0.0 };
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

/// The timing case (exponential law, no distributed damping, N = 60, 300 s) and the
/// Fig. 3 u = 7.4 run with both solvers: prints CPU times per run (the criterion bench
/// `benches/string.rs` measures wall time). No timed assertion.
#[test]
fn timing_case_runs() {
    let spec = field_string_spec("exponential", u_hold(), &[]);
    let sp = string_of(&spec, 60, 0.0);
    let reps = 5;
    let c0 = thread_cpu_seconds();
    let mut out = None;
    for _ in 0..reps {
        let mut solver = ChainSolver::for_string(&sp);
        out = Some(run_solver(&mut solver, &spec));
    }
    let out = out.unwrap();
    eprintln!("string N=60 300 s: {:.4} s CPU per run, {:?}", (thread_cpu_seconds() - c0) / reps as f64, out.stats);
    assert!(metrics_of(&out, &spec).bit_sticks);

    let fig3 = scenario("paper-fig3-u7.4", &["sim.duration=100", "sim.window=[50,100]"]);
    let reps = 300;
    let c0 = thread_cpu_seconds();
    for _ in 0..reps {
        let settings = Settings { rtol: fig3.sim.rtol, atol: fig3.sim.atol, ..Settings::default() };
        run_solver(&mut EventSolver::new(fig3.plant, settings), &fig3);
    }
    let c1 = thread_cpu_seconds();
    for _ in 0..reps {
        run_solver(&mut ChainSolver::two_inertia(&fig3.plant), &fig3);
    }
    let c2 = thread_cpu_seconds();
    let (a, b) = ((c1 - c0) / reps as f64, (c2 - c1) / reps as f64);
    eprintln!(
        "fig3 u7.4 100 s: EventSolver {:.3} ms, ChainSolver {:.3} ms CPU per run (ratio {:.2})",
        a * 1e3,
        b * 1e3,
        a / b
    );
}

#[test]
fn one_element_string_is_the_two_inertia_model() {
    for law in ["exponential", "coulomb", "quotient"] {
        let spec = field_string_spec(law, u_hold(), &["sim.duration=200", "sim.window=[50,200]"]);
        let s = string_of(&spec, 1, 0.0);
        let half = 0.5 * s.pipe_inertia();
        let p2 = PlantParams {
            j_r: s.j_r + half,
            j_b: s.j_b + half,
            k: s.stiffness(),
            c: 0.0,
            c_r: s.c_r,
            c_b: s.c_b,
            k_m: 1.0,
        };
        let a = run_solver(&mut ChainSolver::for_string(&s), &spec);
        let b = run_solver(&mut ChainSolver::two_inertia(&p2), &spec);
        let (ma, mb) = (metrics_of(&a, &spec), metrics_of(&b, &spec));
        assert_metrics_close(&ma, &mb, 1e-9, law);
        assert_eq!(ma.mode_switches, mb.mode_switches, "{law}");
        // And the two-inertia model through the independent DOPRI5 event solver.
        let mut ev = EventSolver::new(p2, Settings { rtol: 1e-12, atol: 1e-14, ..Settings::default() });
        let c = run_solver(&mut ev, &spec);
        let mc = metrics_of(&c, &spec);
        eprintln!("{law}: string N=1 {ma:?}\n dopri5 {mc:?}");
        assert_metrics_close(&ma, &mc, 1e-6, law);
        assert_eq!(ma.mode_switches, mc.mode_switches, "{law}");
    }
}

/// Independent reference: classical RK4 at a fine fixed step of the chain equations
/// (module docs of `plant::string`) with both ends slipping forward under the exponential
/// law, plus the viscous and friction energy quadratures.
fn rk4_reference(s: &StringParams, input: &HeldInput, y0: (&[f64], &[f64]), t_end: f64, h: f64) -> Vec<f64> {
    let ch = s.chain();
    let n = ch.nodes();
    let last = n - 1;
    let rhs = |y: &[f64]| -> Vec<f64> {
        let (phi, w) = (&y[..n], &y[n..2 * n]);
        let mut d = vec![0.0; 2 * n + 2];
        for i in 0..n {
            d[i] = w[i];
            let mut t = -ch.d[i] * w[i];
            if i > 0 {
                t += ch.k[i - 1] * (phi[i - 1] - phi[i]);
            }
            if i < last {
                t += ch.k[i] * (phi[i + 1] - phi[i]);
            }
            if i == 0 {
                t += input.t_m - input.rotary.slip(w[0].abs()) * w[0].signum();
            }
            if i == last {
                t -= input.bit.slip(w[last].abs()) * w[last].signum();
            }
            d[n + i] = t / ch.m[i];
            d[2 * n] += ch.d[i] * w[i] * w[i];
        }
        d[2 * n + 1] = input.rotary.slip(w[0].abs()) * w[0].abs() + input.bit.slip(w[last].abs()) * w[last].abs();
        d
    };
    let mut y: Vec<f64> = y0.0.iter().chain(y0.1).copied().chain([0.0, 0.0]).collect();
    let steps = (t_end / h).round() as usize;
    for _ in 0..steps {
        let k1 = rhs(&y);
        let y2: Vec<f64> = y.iter().zip(&k1).map(|(a, b)| a + 0.5 * h * b).collect();
        let k2 = rhs(&y2);
        let y3: Vec<f64> = y.iter().zip(&k2).map(|(a, b)| a + 0.5 * h * b).collect();
        let k3 = rhs(&y3);
        let y4: Vec<f64> = y.iter().zip(&k3).map(|(a, b)| a + h * b).collect();
        let k4 = rhs(&y4);
        for i in 0..y.len() {
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    y
}

#[test]
fn slipping_string_agrees_with_a_fine_rk4_reference() {
    for law in ["exponential", "quotient", "coulomb"] {
        let spec = field_string_spec(law, 4000.0, &[]);
        let s = StringParams { damping: 0.02, ..string_of(&spec, 4, 0.0) };
        let input = HeldInput {
            t_m: 4000.0,
            rotary: spec.rotary,
            bit: spec.bit_coefficients_at(0.0).at_wob(spec.operation.wob),
        };
        // Pre-twisted string turning at 3 rad/s: both ends keep slipping forward.
        let twist = 3000.0 / (s.stiffness());
        let mut y0 = [0.0; NY];
        y0[ix::PHI_R] = twist;
        y0[ix::W_R] = 3.0;
        y0[ix::W_B] = 3.0;
        let t_end = 10.0;
        let mut solver = ChainSolver::for_string(&s);
        solver.reset(0.0, t_end, y0, input);
        while solver.advance(t_end).unwrap() != Stop::Reached {}
        assert_eq!(solver.stats().events, 0, "{law}: the reference assumes no events");
        let n = 5;
        let phi0: Vec<f64> = (0..n).map(|i| twist * (1.0 - i as f64 / 4.0)).collect();
        let w0 = vec![3.0; n];
        let r = rk4_reference(&s, &input, (&phi0, &w0), t_end, 2e-4);
        let (phi, w) = (solver.node_angles(), solver.node_speeds());
        for i in 0..n {
            assert!((phi[i] - r[i]).abs() < 1e-9 * r[i].abs().max(1.0), "{law} phi_{i}: {} vs {}", phi[i], r[i]);
            assert!((w[i] - r[n + i]).abs() < 1e-9 * r[n + i].abs().max(1.0), "{law} w_{i}: {} vs {}", w[i], r[n + i]);
        }
        let y = solver.state();
        assert!((y[ix::E_VISC] - r[2 * n]).abs() < 1e-9 * r[2 * n], "{law} E_visc {} vs {}", y[ix::E_VISC], r[2 * n]);
        assert!((y[ix::E_FRIC] - r[2 * n + 1]).abs() < 1e-9 * r[2 * n + 1], "{law} E_fric");
        assert!((y[ix::E_IN] - 4000.0 * (phi[0] - twist)).abs() < 1e-9 * y[ix::E_IN]);
    }
}
