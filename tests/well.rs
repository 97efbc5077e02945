//! The real well (issue 18): sections, the transfer-matrix frequency equation, wellbore
//! friction statics (Aarsnes & Shor 2018, (26)), the break-off torque at the first
//! release ((38) with the paper's band; f_rat·(38) with exact friction), the energy
//! balance with side friction, convergence in N, and bad input.

mod common;

use common::{bin, repo, scenario};
use stickslip::analysis::modes::{chain_modes, transfer_matrix_frequencies, FrictionSlopes};
use stickslip::plant::drillstring::ix;
use stickslip::plant::string::{Section, StringParams, Well};
use stickslip::plant::{Friction, HeldInput, NY};
use stickslip::sim::well_solver::WellSolver;
use stickslip::sim::PlantSolver;

fn solid(length: f64, d: f64) -> Section {
    Section { name: None, length, outer_diameter: d, inner_diameter: 0.0, shear_modulus: 79.3e9, density: 7850.0 }
}

/// Two sections of equal wave speed c and length L/2, the lower with 3x the polar moment
/// (Z_2 = 3 Z_1), top clamped (J_r huge), bit free (J_b tiny). By hand: with the top
/// fixed, phi(0) = 0, section 1 carries (phi, tau) = (sin(kL_1)/(omega Z_1), cos(kL_1))·tau_0 to
/// the interface; section 2 gives tau(L) = tau_0 (cos kL_1 cos kL_2 - (Z_2/Z_1) sin kL_1 sin kL_2),
/// so the free bit (tau(L) = 0) needs tan(kL/2)² = Z_1/Z_2 = 1/3: kL/2 = pi/6, omega = pi c/(3L),
/// f = c/(6L) (a uniform pipe would give c/(4L)).
#[test]
fn two_section_string_by_hand() {
    let l = 3000.0;
    let d1 = 0.1;
    let d2 = d1 * 3f64.powf(0.25);
    let s = StringParams {
        sections: vec![solid(l / 2.0, d1), solid(l / 2.0, d2)],
        sectioned: true,
        elements: 400,
        j_r: 1e12,
        j_b: 1e-9,
        c_r: 0.0,
        c_b: 0.0,
        ..StringParams::default()
    };
    assert!((s.sections[1].impedance() / s.sections[0].impedance() - 3.0).abs() < 1e-12);
    let c = s.sections[0].wave_speed();
    let f_hand = c / (6.0 * l);
    let tm = transfer_matrix_frequencies(&s, 1, 0.01);
    let f_tm = tm[0] / std::f64::consts::TAU;
    assert!((f_tm / f_hand - 1.0).abs() < 1e-6, "transfer matrix {f_tm} vs by hand {f_hand}");
    let lumped = chain_modes(&s.chain(), FrictionSlopes::default());
    // The clamped top leaves the rigid mode out; the first mode is the quarter-wave-like one.
    assert!((lumped[0].frequency_hz / f_hand - 1.0).abs() < 0.005, "{} vs {f_hand}", lumped[0].frequency_hz);
    // Each section got half the elements (equal lengths).
    assert_eq!(s.section_elements(), vec![200, 200]);
}

/// Well A's string (sections of the open code) without the well: the lumped chain's lowest
/// modes against the transfer-matrix roots, within 0.5%, both by dense eigenvalues (401
/// nodes) and by Sturm bisection (1,001 nodes).
#[test]
fn sectioned_modes_match_the_transfer_matrix_equation() {
    let spec = scenario("well-a-startup-60rpm", &[]);
    let mut s = spec.string_plant().unwrap();
    s.well = None;
    let exact = transfer_matrix_frequencies(&s, 3, 0.01);
    assert_eq!(exact.len(), 3);
    for n in [400, 1000] {
        s.elements = n;
        let m = chain_modes(&s.chain(), FrictionSlopes::default());
        for (j, w) in exact.iter().enumerate() {
            let f = w / std::f64::consts::TAU;
            assert!((m[j].frequency_hz / f - 1.0).abs() < 0.005, "N {n} mode {j}: {} vs {f}", m[j].frequency_hz);
        }
    }
    // Elements are shared by length, at least one per section, summing to N.
    let counts = s.section_elements();
    assert_eq!(counts.iter().sum::<usize>(), 1000);
    assert!(counts.iter().all(|&c| c >= 1));
    assert_eq!(counts[2], 3); // 10.24 m of 3,100 m: 3.30 elements
}

fn well_a_pipe(n: usize, f_rat: f64, threshold: f64) -> StringParams {
    let spec = scenario("well-a-startup-60rpm", &[]);
    let mut s = spec.string_plant().unwrap();
    s.elements = n;
    s.well = Some(Well { friction_ratio: f_rat, velocity_threshold: threshold, ..s.well.clone().unwrap() });
    s
}

/// Advances to `t` through any end events.
fn to(sol: &mut WellSolver, t: f64) {
    while sol.advance(t).unwrap() != stickslip::sim::Stop::Reached {}
}

fn free_ends(t_m: f64) -> HeldInput {
    HeldInput { t_m, rotary: Friction::none(), bit: Friction::none() }
}

/// Statics, (26): a top torque T below break-off, raised slowly, twists the string down to
/// the depth x* where ∫_0^{x*} F_c = T; everything stands still and the torque profile is
/// τ(x) = ∫_x^{x*} F_c, the stuck profile (26) of a string loaded to T (x* = L at T = τ_m).
#[test]
fn string_twisted_below_break_off_stays_stuck_with_profile_26() {
    // The whole string at 60 degrees (every node has side friction: a vertical, frictionless
    // and undamped top section would ring forever), the paper's band of 0.5 rad/s.
    let mut s = well_a_pipe(200, 0.65, 0.5);
    s.well.as_mut().unwrap().survey = vec![[0.0, 60.0]];
    let tau_m = s.break_off_torque();
    let target = 0.8 * tau_m;
    let mut sol = WellSolver::new(&s, 0.01, None);
    sol.reset(0.0, 400.0, [0.0; NY], free_ends(0.0));
    let mut t = 0.0;
    while t < 300.0 {
        t += 0.01;
        to(&mut sol, t);
        sol.set_input(free_ends(target * (t / 200.0).min(1.0)));
    }
    assert_eq!(sol.stuck_nodes(), s.elements + 1, "every node stuck");
    let phi0 = sol.node_angles().to_vec();
    for _ in 0..1000 {
        t += 0.01;
        to(&mut sol, t);
    }
    assert_eq!(sol.node_angles(), &phi0[..], "stays stuck");
    // (26) on the lumped string: element j carries T minus the static limits of nodes 0..=j.
    let lim = s.side_friction_limits();
    let x = s.node_depths();
    let mut carried = target;
    let fmax = lim.iter().cloned().fold(0.0, f64::max);
    for j in 0..s.elements {
        carried -= lim[j];
        let want = carried.max(0.0);
        let got = sol.element_torque(j);
        assert!((got - want).abs() <= fmax + 1e-6 * tau_m, "element {j} at {:.0} m: {got} vs {want}", x[j]);
    }
    assert!(sol.element_torque(s.elements - 1).abs() < fmax, "the lower string is untwisted");
}

/// Surface torque at the bit's first release of a slow start-up (0.5 rad/s under the field
/// PI), from the scenario file.
fn release_torque(threshold: f64, f_rat: f64) -> (f64, f64) {
    let spec = scenario(
        "well-a-startup-60rpm",
        &[
            "operation.speed_ref=0.5",
            &format!("well.velocity_threshold={threshold}"),
            &format!("well.friction_ratio={f_rat}"),
            "string.elements=250",
            "sim.duration=100",
            "sim.window=[50, 100]",
        ],
    );
    let sp = spec.string_plant().unwrap();
    let fin = common::run(&spec);
    let tr = &fin.output.trace;
    let i = (0..tr.len()).find(|&i| tr.w_b[i] != 0.0).expect("the bit releases");
    (tr.string_torque[i], sp.break_off_torque())
}

/// (38): with the paper's band (omega_threshold 1.0 rad/s, a start-up slower than it) every
/// node holds its full static level until the bit moves: the top torque at the first
/// release is τ_m = ∫_0^L F_c within 2%.
#[test]
fn band_release_torque_is_38() {
    let (t, tau_m) = release_torque(1.0, 0.65);
    assert!((t / tau_m - 1.0).abs() < 0.02, "{t} vs (38) {tau_m}");
}

/// Exact friction (threshold 0): a node that slips drops to f_rat·F_c, so while the slip
/// front runs down, the slipping upper string carries only its dynamic friction; at the
/// first release of the bit (front at the bit, inertia negligible in a slow start-up) the
/// top torque is f_rat·τ_m (plus the static limit of the front node, O(L/N)).
#[test]
fn exact_release_torque_is_f_rat_times_38() {
    let (t, tau_m) = release_torque(0.0, 0.65);
    // f_rat·τ_m is the fully slipping upper string; with exact friction a slowly driven
    // node can re-stick (velocity weakening from F_c to f_rat·F_c), and the share of
    // re-stuck nodes at the instant of release depends on the mesh and step: measured
    // 0.975-1.06 of f_rat·τ_m over steps 0.25-2 ms at N = 250 (never near τ_m).
    let ratio = t / (0.65 * tau_m);
    assert!(ratio > 0.95 && ratio < 1.07, "{t} vs f_rat·(38) {} (ratio {ratio})", 0.65 * tau_m);
}

/// Energy balance with side friction: input work = stored (the scheme's quadratic form) +
/// viscous + friction, to rounding; on Well A off bottom all friction is side friction.
#[test]
fn energy_balance_closes_with_side_friction() {
    let spec = scenario("well-a-startup-60rpm", &["string.elements=200", "sim.duration=20", "sim.window=[0, 20]"]);
    let fin = common::run(&spec);
    let eb = fin.summary.energy_balance_relative;
    assert!(eb < 1e-10, "{eb}");
    let mut sol = WellSolver::new(&spec.string_plant().unwrap(), 0.01, None);
    sol.reset(0.0, 20.0, [0.0; NY], free_ends(12_000.0));
    to(&mut sol, 10.0);
    let y = sol.state();
    assert!(y[ix::E_FRIC] > 0.0, "{y:?}");
    assert!((sol.side_friction_work() / y[ix::E_FRIC] - 1.0).abs() < 1e-12, "no end friction here");
    let bal = y[ix::E_IN] - sol.stored_energy() - y[ix::E_VISC] - y[ix::E_FRIC];
    assert!(bal.abs() < 1e-10 * y[ix::E_IN], "{bal} of {}", y[ix::E_IN]);
}

/// Well A at 60 rpm, N = 1000 (the default) against 2N: the first cycle (time and top
/// torque of the bit's first release, the peak torque of the first cycle) agrees within 1%
/// (release time within 2%; measured: 4.32 vs 4.27 s, 12,467 vs 12,348 N·m (0.96%), 14,599 vs 14,665 N·m). Later cycles drift apart (the cycle is irregular:
/// the bit re-sticks briefly in some cycles and not in others), so the mean period over
/// 60 s is not a converging quantity at 1% (measured 5.96 s at N, 5.73-5.95 s at 2N).
#[test]
fn well_a_converges_in_n() {
    let cycles = |n: usize| {
        let spec = scenario(
            "well-a-startup-60rpm",
            &[&format!("string.elements={n}"), "sim.duration=16", "sim.window=[0, 16]"],
        );
        let fin = common::run(&spec);
        let tr = &fin.output.trace;
        let rows: Vec<usize> = (0..tr.len()).filter(|&i| !tr.is_event[i]).collect();
        let stuck = |i: usize| tr.w_b[i] == 0.0;
        let mut on = Vec::new();
        for (a, &i) in rows.iter().enumerate().skip(1) {
            if stuck(rows[a - 1]) && !stuck(i) {
                let end = rows[a..].iter().find(|&&j| stuck(j)).map_or(f64::INFINITY, |&j| tr.t[j]);
                if end - tr.t[i] > 1.0 {
                    on.push((tr.t[i], tr.string_torque[i]));
                }
            }
        }
        assert!(on.len() >= 2, "N {n}: {on:?}");
        // The very first release (the bit's first motion) and the top torque then.
        let first = rows.iter().copied().find(|&i| !stuck(i)).unwrap();
        let period = tr.t[first];
        on[0].1 = tr.string_torque[first];
        let peak = rows
            .iter()
            .filter(|&&i| tr.t[i] >= on[0].0 && tr.t[i] < on[1].0)
            .map(|&i| tr.string_torque[i])
            .fold(0.0, f64::max);
        (period, on[0].1, peak)
    };
    let a = cycles(1000);
    let b = cycles(2000);
    eprintln!("N: {a:?}, 2N: {b:?}");
    // The release instant is a threshold crossing: 2% (measured 1.2%).
    assert!((a.0 / b.0 - 1.0).abs() < 0.02, "first release time: N {} vs 2N {}", a.0, b.0);
    for (x, y, what) in [(a.1, b.1, "release torque"), (a.2, b.2, "first-cycle peak")] {
        assert!((x / y - 1.0).abs() < 0.01, "{what}: N {x} vs 2N {y}");
    }
}

#[test]
fn bad_well_input_is_refused_naming_the_key() {
    let text = std::fs::read_to_string(repo("scenarios/well-a-startup-60rpm.toml")).unwrap();
    let cases = [
        (
            "survey = [[0.0, 0.0], [1500.0, 0.0], [2100.0, 60.0], [4000.0, 60.0]]",
            "survey = [[0.0, 0.0], [1500.0, 0.0], [1400.0, 60.0]]",
            "well.survey[2]",
        ),
        (
            "survey = [[0.0, 0.0], [1500.0, 0.0], [2100.0, 60.0], [4000.0, 60.0]]",
            "survey = [[0.0, 0.0], [1500.0, 190.0]]",
            "well.survey[1]",
        ),
        ("friction_static = 0.3", "friction_static = -0.1", "well.friction_static"),
        ("friction_ratio = 0.65", "friction_ratio = 0.0", "well.friction_ratio"),
        ("friction_ratio = 0.65", "friction_ratio = 1.5", "well.friction_ratio"),
        ("length = 19.08", "length = 0.0", "string.sections[1].length"),
    ];
    let dir = common::tmpdir("well-bad");
    for (from, to, key) in cases {
        assert!(text.contains(from), "{from}");
        let p = dir.join("bad.toml");
        std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
        let out = bin().args(["run"]).arg(&p).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{key}: {err}");
        assert!(err.contains(key), "{key}: {err}");
    }
}
