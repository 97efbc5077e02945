//! The paper's literal fixed-step Karnopp scheme on the n-element string
//! ([`ChainFixedStepSolver`]): on the one-element chain the paper's scheme on the 2-DOF
//! model (4) bit for bit, convergent to the exact solver as the band D_v and the step shrink,
//! energy balance at the RK4 truncation level, RK4's stability limit real and enforced
//! before the run (`engine::build::check_solver`), and the CLI's exit codes and band warning.

mod common;

use common::*;
use stickslip::error::SimError;
use stickslip::input::ScenarioSpec;
use stickslip::metrics::{energy_balance, Metrics};
use stickslip::plant::drillstring::ix;
use stickslip::plant::string::Chain;
use stickslip::plant::{Drillstring, Friction, HeldInput, Mode, Modes, PlantParams, NY};
use stickslip::sim::chain_fixed::max_stable_step;
use stickslip::sim::{ChainFixedStepSolver, PlantSolver, SolverStats, Stop};

/// The paper's literal scheme written out on the 2-DOF model (4): classical RK4 at a fixed
/// step on `Drillstring::rhs_karnopp` (Karnopp friction (5)/(7) with its band D_v), modes
/// by `Drillstring::karnopp_modes`, stops at mode switches and at turns of the bit speed
/// (the loop's event and extremum rows). The reference the one-element chain must equal.
struct LiteralRk4 {
    plant: Drillstring,
    h: f64,
    t: f64,
    y: [f64; NY],
    modes: Modes,
    steps: u64,
    events: u64,
    last_dw: f64,
}

impl LiteralRk4 {
    fn new(p: PlantParams, h: f64) -> Self {
        let input = HeldInput { t_m: 0.0, rotary: Friction::none(), bit: Friction::none() };
        let modes = Modes { r: Mode::Stuck, b: Mode::Stuck };
        LiteralRk4 {
            plant: Drillstring { p, input },
            h,
            t: 0.0,
            y: [0.0; NY],
            modes,
            steps: 0,
            events: 0,
            last_dw: 0.0,
        }
    }

    fn rk4(&self, y: &[f64; NY], h: f64) -> [f64; NY] {
        let f = |y: &[f64; NY]| {
            let mut d = [0.0; NY];
            self.plant.rhs_karnopp(y, &mut d);
            d
        };
        let stage = |k: &[f64; NY], c: f64| std::array::from_fn::<f64, NY, _>(|i| y[i] + c * k[i]);
        let k1 = f(y);
        let k2 = f(&stage(&k1, 0.5 * h));
        let k3 = f(&stage(&k2, 0.5 * h));
        let k4 = f(&stage(&k3, h));
        std::array::from_fn(|i| y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }
}

impl PlantSolver for LiteralRk4 {
    fn reset(&mut self, t0: f64, _t_end: f64, y0: [f64; NY], input: HeldInput) -> Modes {
        (self.plant.input, self.t, self.y) = (input, t0, y0);
        self.modes = self.plant.karnopp_modes(&y0);
        self.modes
    }
    fn set_input(&mut self, input: HeldInput) -> bool {
        self.plant.input = input;
        let m = self.plant.karnopp_modes(&self.y);
        let changed = m != self.modes;
        self.events += changed as u64;
        self.modes = m;
        changed
    }
    fn advance(&mut self, t_stop: f64) -> Result<Stop, SimError> {
        while self.t < t_stop {
            let remaining = t_stop - self.t;
            let h = if remaining < self.h * (1.0 + 1e-9) { remaining } else { self.h };
            let y = self.rk4(&self.y, h);
            self.steps += 1;
            self.t = if h == remaining { t_stop } else { self.t + h };
            let dw = y[ix::W_B] - self.y[ix::W_B];
            let turned = dw != 0.0 && self.last_dw != 0.0 && (dw < 0.0) != (self.last_dw < 0.0);
            if dw != 0.0 {
                self.last_dw = dw;
            }
            self.y = y;
            let m = self.plant.karnopp_modes(&self.y);
            if m != self.modes {
                let before = std::mem::replace(&mut self.modes, m);
                self.events += 1;
                return Ok(Stop::Event { t: self.t, before, after: m });
            }
            if turned && m.b != Mode::Stuck {
                return Ok(Stop::Extremum);
            }
        }
        Ok(Stop::Reached)
    }
    fn time(&self) -> f64 {
        self.t
    }
    fn state(&self) -> [f64; NY] {
        self.y
    }
    fn modes(&self) -> Modes {
        self.modes
    }
    fn stats(&self) -> SolverStats {
        SolverStats { steps: self.steps, rejected: 0, rhs: 4 * self.steps, events: self.events, restarts: 0 }
    }
    fn input(&self) -> HeldInput {
        self.plant.input
    }
    fn surface_torque(&self) -> f64 {
        Drillstring::string_torque(&self.plant.p, &self.y)
    }
    fn stored_energy(&self) -> f64 {
        Drillstring::stored_energy(&self.plant.p, &self.y)
    }
}

/// (a) The 2-DOF model's `solver = "fixed-step"` is the chain solver on the one-element
/// chain. It performs the floating-point operations of the paper's scheme written out on
/// (4) ([`LiteralRk4`]: external torques as eq. (6), the same Karnopp law, the same RK4
/// stage arithmetic component by component, the viscous power summed element first then
/// nodes 0, 1 as c(w_r - w_b)² + c_r w_r² + c_b w_b², the stored energy in the 2-DOF
/// order), and the one-element chain has no interior node whose interpolation or
/// ordering could differ. So the traces must be equal bit for bit (tolerance 0), and the
/// scenario's own fixed-step run (the engine's solver choice) is that run.
#[test]
fn one_element_chain_is_the_literal_karnopp_scheme_on_the_two_inertia_model_bit_for_bit() {
    // The default band D_v = 1e-6 at a 1e-3 s step (the band is jumped: no stick, as the
    // loop warns), and a band the step resolves (D_v = 1e-2: D_v·J_b/T_s,b = 4e-5 s at
    // Wob = 100 N, step 2e-5 s), so that stick events and Karnopp modes are compared too.
    let cases: [&[&str]; 2] = [
        &["sim.solver=fixed-step", "sim.step=1e-3"],
        &[
            "sim.solver=fixed-step",
            "sim.step=2e-5",
            "friction.bit.D_v=1e-2",
            "friction.rotary.D_v=1e-2",
            "sim.duration=40",
            "sim.window=[10,40]",
        ],
    ];
    for sets in cases {
        let spec = scenario("paper-fig3-u7.4", sets);
        let h = spec.sim.step.unwrap();
        let a = run_solver(&mut LiteralRk4::new(spec.plant, h), &spec);
        let b = run_solver(&mut ChainFixedStepSolver::new(Chain::two_inertia(&spec.plant), h), &spec);
        assert_eq!(a.stats, b.stats, "{sets:?}");
        assert!(a.trace == b.trace, "{sets:?}: traces differ");
        let mut ctrl = spec.controller.build("open-loop");
        let engine = stickslip::engine::simulate(&spec, ctrl.as_mut(), &opts()).unwrap();
        assert!(engine.trace == b.trace && engine.stats == b.stats, "{sets:?}: the engine's fixed-step run differs");
        let m = metrics_of(&b, &spec);
        eprintln!(
            "{sets:?}: {} rows, {:?}, sticks {} stick fraction {}",
            b.trace.t.len(),
            b.stats,
            m.bit_sticks,
            m.stick_fraction
        );
        // The second case does stick (the comparison covers the band logic).
        assert_eq!(m.bit_sticks, sets.len() > 2, "{sets:?}");
    }
}

/// The 3,000 m field string in 10 elements, 60 s (window [20, 60] s: the stick-slip
/// cycle of period 7.5 s is established), with the Karnopp band `d_v` at both ends.
fn field10(extra: &[&str]) -> ScenarioSpec {
    let mut sets = vec!["string.elements=10", "sim.duration=60", "sim.window=[20,60]"];
    sets.extend_from_slice(extra);
    scenario("string-field-3000m", &sets)
}

/// Largest relative difference of the severity metrics (scale max(|x|, |y|, 1e-3)).
fn metric_error(a: &Metrics, b: &Metrics) -> f64 {
    let pairs = [
        (a.ssi, b.ssi),
        (a.stick_fraction, b.stick_fraction),
        (a.energy, b.energy),
        (a.bit_speed_max, b.bit_speed_max),
        (a.bit_speed_mean, b.bit_speed_mean),
        (a.surface_speed_mean, b.surface_speed_mean),
        (a.surface_speed_max, b.surface_speed_max),
        (a.stick_slip_period.unwrap_or(f64::NAN), b.stick_slip_period.unwrap_or(f64::NAN)),
    ];
    pairs.iter().map(|&(x, y)| (x - y).abs() / x.abs().max(y.abs()).max(1e-3)).fold(0.0, f64::max)
}

/// (b) Karnopp on the string converges to exact stick/slip. Expected order: first in
/// D_v with h tied to the band (h = D_v·m_N/T_s,b / 1.9, inside the band-resolving bound):
/// inside the band a stuck end keeps the speed it entered with (|w| < D_v, a creep of
/// O(D_v)) and enters/leaves the band O(D_v/a) early, the switching inside a step costs
/// O(h) per event, while the smooth parts are O(h^4). So a tenfold smaller D_v and h
/// should cut the metric error about tenfold (measured: 4.2e-3 -> 5e-4); the test asserts
/// a factor of at least 4 and the finer error below 2e-3.
#[test]
fn karnopp_string_converges_to_the_exact_solver_as_the_band_and_step_shrink() {
    let exact_spec = field10(&["sim.solver=exact"]);
    let exact = run(&exact_spec);
    assert!(exact.summary.metrics.bit_sticks, "the field string sticks open loop");
    let mut errs = Vec::new();
    // m_N = J_b + J_e/2 = 414 kg·m², T_s,b = 0.8·50 kN·0.108 m = 4320 N·m: D_v·m_N/T_s,b = 0.096·D_v.
    for (d_v, h) in [("1e-2", "5e-4"), ("1e-3", "5e-5")] {
        let dv = format!("friction.bit.D_v={d_v}");
        let dr = format!("friction.rotary.D_v={d_v}");
        let st = format!("sim.step={h}");
        let spec = field10(&["sim.solver=fixed-step", &st, &dv, &dr]);
        let f = run(&spec);
        assert!(f.output.warnings.is_empty(), "the step resolves the band: {:?}", f.output.warnings);
        let e = metric_error(&exact.summary.metrics, &f.summary.metrics);
        eprintln!(
            "D_v {d_v}, h {h}: metric error {e:.3e}\n exact {:?}\n fixed {:?}",
            exact.summary.metrics, f.summary.metrics
        );
        assert!(f.summary.metrics.bit_sticks && f.summary.metrics.speed_ratio == exact.summary.metrics.speed_ratio);
        errs.push(e);
    }
    assert!(errs[0] < 2e-2, "{errs:?}");
    assert!(errs[1] < errs[0] / 4.0 && errs[1] < 2e-3, "first order in D_v expected: {errs:?}");
}

/// (c) The energy quadratures are RK4 states, so the balance E_in = ΔE_stored + E_visc +
/// E_fric closes to the RK4 truncation error. Smooth run (the string started at 10 rad/s,
/// both ends slipping throughout: no band crossing): the RHS is smooth, the global error is
/// O(h^4) (measured ratio 2^5 per halving on this run: better than the bound), so halving h
/// must cut the residual at least 12-fold (2^4 less a margin) down to < 1e-9 relative at
/// h = 6.25 ms. Stick-slip run: at a band crossing the Karnopp RHS jumps by Δ (N·m), RK4
/// misplaces the jump by up to h, and the power error is Δ·|w| with |w| = D_v there: the
/// residual is O(h·D_v) per crossing, 100-fold smaller for D_v, h both tenfold smaller;
/// asserted >= 30-fold and < 1e-9 relative at the finer level.
#[test]
fn energy_balance_closes_at_the_rk4_truncation_level() {
    let smooth = |h: &str| {
        let st = format!("sim.step={h}");
        let spec = field10(&[
            "sim.solver=fixed-step",
            &st,
            "sim.duration=20",
            "sim.window=[0,20]",
            "initial.w_r=10",
            "initial.w_b=10",
        ]);
        let f = run(&spec);
        assert_eq!(f.summary.metrics.mode_switches, 0, "no band crossing in the smooth run");
        energy_balance(&f.output.trace, (0.0, 20.0)).relative
    };
    let (r1, r2) = (smooth("0.0125"), smooth("0.00625"));
    eprintln!("smooth: relative residual {r1:.3e} (h 12.5 ms), {r2:.3e} (6.25 ms), ratio {:.1}", r1 / r2);
    assert!(r2 < r1 / 12.0 && r2 < 1e-9, "{r1:e} {r2:e}");

    let sticky = |d_v: &str, h: &str| {
        let sets = [format!("friction.bit.D_v={d_v}"), format!("friction.rotary.D_v={d_v}"), format!("sim.step={h}")];
        let spec = field10(&["sim.solver=fixed-step", &sets[0], &sets[1], &sets[2]]);
        let f = run(&spec);
        assert!(f.summary.metrics.bit_sticks);
        energy_balance(&f.output.trace, (0.0, 60.0)).relative
    };
    let (s1, s2) = (sticky("1e-2", "5e-4"), sticky("1e-3", "5e-5"));
    eprintln!("stick-slip: relative residual {s1:.3e}, {s2:.3e}, ratio {:.1}", s1 / s2);
    assert!(s2 < s1 / 30.0 && s2 < 1e-9, "{s1:e} {s2:e}");
}

/// RK4's stability limit from [`max_stable_step`] is real: on the frictionless 60- and
/// 10-element strings started with a twist, 3% below it the stored energy never grows
/// (the chain is damped at its ends), 3% above it the highest mode grows by
/// |R(h·lambda)| ~ 1.2 per step and the run blows up within 2000 steps.
#[test]
fn the_rk4_stability_limit_is_sharp() {
    for elements in ["60", "10"] {
        let spec = scenario("string-field-3000m", &[&format!("string.elements={elements}")]);
        let sp = spec.string_plant().unwrap();
        let lim = max_stable_step(&sp.chain());
        assert!(lim.exact);
        // The highest mode of the uniform lumped chain is near 2 sqrt(k_e/J_e) = 2Nc/L rad/s.
        let guess = 2.0 * sp.elements as f64 * sp.wave_speed() / sp.length();
        assert!((lim.lambda_max / guess - 1.0).abs() < 0.05, "{elements}: {} vs {guess}", lim.lambda_max);
        let go = |h: f64| {
            let mut s = ChainFixedStepSolver::for_string(&sp, h);
            let mut y0 = [0.0; NY];
            y0[0] = 1.0; // phi_r = 1 rad, bit at 0: a linear twist along the string
            let none = HeldInput { t_m: 0.0, rotary: Friction::none(), bit: Friction::none() };
            s.reset(0.0, f64::INFINITY, y0, none);
            let e0 = s.stored_energy();
            let mut e_max = e0;
            for k in 1..=2000 {
                match s.advance(k as f64 * h) {
                    Ok(_) => e_max = e_max.max(s.stored_energy()),
                    Err(_) => return f64::INFINITY,
                }
                if !e_max.is_finite() || e_max > 1e12 * e0 {
                    return f64::INFINITY;
                }
            }
            e_max / e0
        };
        let below = go(0.97 * lim.step);
        let above = go(1.03 * lim.step);
        eprintln!("{elements} elements: limit {:.6e} s, growth below {below:e}, above {above:e}", lim.step);
        assert!(below <= 1.0 + 1e-9, "{elements}: {below}");
        assert!(above > 1e12, "{elements}: {above}");
    }
}

/// (d) The CLI: a step above the stability limit is an input error (exit 2) naming the
/// file, `sim.step` and the limit; a stable step that does not resolve the band runs
/// (exit 0) with the band warning on stderr.
#[test]
fn cli_refuses_an_unstable_step_and_warns_about_the_band() {
    let dir = std::env::temp_dir().join(format!("stickslip-string-fixed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let base =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/string-field-3000m.toml")).unwrap();
    let with = |step: &str| {
        base.replace("solver = \"event\"", &format!("solver = \"fixed-step\"\nstep = {step}"))
            .replace("duration = 300.0", "duration = 10.0")
            .replace("window = [100.0, 300.0]", "window = [0.0, 10.0]")
    };
    // 60 elements: the limit is 2.226e-2 s (|lambda| = 127 rad/s); 0.025 divides Ts = 0.05.
    let bad = dir.join("unstable.toml");
    std::fs::write(&bad, with("0.025")).unwrap();
    let out = bin().arg("run").arg(&bad).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("unstable.toml") && err.contains("sim.step"), "{err}");
    assert!(err.contains("stability limit 2.22") && err.contains("RK4"), "{err}");

    let ok = dir.join("stable.toml");
    std::fs::write(&ok, with("0.01")).unwrap();
    let out = bin().arg("run").arg(&ok).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(err.contains("cannot resolve the Karnopp band") && err.contains("sim.step = 1e-2"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
