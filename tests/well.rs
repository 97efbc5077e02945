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

/// The cycle quantities of Well A at 60 rpm with `n` elements over the first 22 s:
/// (release instants t_1, t_2, t_3 of the bit after its first three stick phases of at
/// least 0.5 s, s; the peak motor (top-drive) torque between t_1 and t_2, N·m; the peak
/// pipe torque at the surface between t_1 and t_2, N·m).
///
/// Why these: the bit of Well A leaves each long stick phase in bursts (it slips ~0.1 s,
/// re-sticks for < 0.5 s, slips again) and in some cycles it re-sticks for under 0.5 s in
/// mid-slip; how many bursts a release has is decided by single steps (a node's speed
/// against the 1 rad/s band), so "first motion" and "mean period over 60 s" are not
/// quantities that converge; the end of a long stick phase (>= 0.5 s: a stick of the
/// whole lower string) is. Cycles drift apart from the fourth release on (the mean of
/// irregular cycles; measured at N = 1000/2000/4000: t_4 = 25.9/27.4/26.4 s).
fn well_a_cycles(n: usize) -> ([f64; 3], f64, f64) {
    let spec =
        scenario("well-a-startup-60rpm", &[&format!("string.elements={n}"), "sim.duration=22", "sim.window=[0, 22]"]);
    let fin = common::run(&spec);
    let tr = &fin.output.trace;
    let rows: Vec<usize> = (0..tr.len()).filter(|&i| !tr.is_event[i]).collect();
    let mut releases = Vec::new();
    let mut a = 0;
    while a < rows.len() {
        if tr.w_b[rows[a]] != 0.0 {
            a += 1;
            continue;
        }
        let b = (a..rows.len()).find(|&b| tr.w_b[rows[b]] != 0.0).unwrap_or(rows.len());
        if b < rows.len() && tr.t[rows[b]] - tr.t[rows[a]] >= 0.5 {
            releases.push(rows[b]);
        }
        a = b;
    }
    assert!(releases.len() >= 3, "N {n}: releases at {:?}", releases.iter().map(|&i| tr.t[i]).collect::<Vec<_>>());
    let cycle = releases[0]..releases[1];
    let peak = |x: &[f64]| cycle.clone().filter(|i| !tr.is_event[*i]).map(|i| x[i]).fold(f64::MIN, f64::max);
    ([tr.t[releases[0]], tr.t[releases[1]], tr.t[releases[2]]], peak(&tr.u), peak(&tr.string_torque))
}

/// Convergence in N: Well A at 60 rpm at the default N = 1000, 2N and 4N (the step follows
/// N: h = 1.0, 0.48, 0.26 ms). The tolerance from the method's order: the scheme is first
/// order at a friction switch (each node's stick/slip switch is resolved to one step h),
/// so an instant set by the switches of the lower string (a release) moves by O(h) per
/// switch that decides it, a few h, far inside 1% of a release instant (~50-200 ms, 50-200
/// steps at N = 1000); the peak motor torque moves by dT/dt·O(h) (~10 N·m of 14,000).
/// Asserted within 1% against 4N: the releases t_2, t_3, the cycle t_2 - t_1 and the peak
/// motor torque of the first cycle. Two quantities hold only 2.5%: the first release t_1
/// (the bit's first break-off comes in bursts of ~0.1 s: how many is decided by single
/// steps), and the peak pipe torque at the surface (a sharp maximum of the top element's
/// torque carrying the wave fronts, which the motor torque averages through J_TD).
/// Measured (N/2N/4N): t_1 4.19/4.27/4.21 s, t_2 15.04/15.12/15.07 s, t_3 20.74/20.63/20.78 s,
/// t_2 - t_1 10.85/10.85/10.86 s, peak motor torque 13,968/14,024/13,970 N·m, peak surface
/// torque 14,379/14,665/14,447 N·m.
#[test]
fn well_a_converges_in_n() {
    let runs: Vec<_> = [1000, 2000, 4000].iter().map(|&n| (n, well_a_cycles(n))).collect();
    eprintln!("{runs:?}");
    let (_, (t_ref, u_ref, tq_ref)) = runs[2];
    let close = |x: f64, y: f64, tol: f64| (x / y - 1.0).abs() < tol;
    for &(n, (t, u, tq)) in &runs[..2] {
        assert!(close(t[0], t_ref[0], 0.025), "N {n}: first release {} vs {} s at 4N", t[0], t_ref[0]);
        for k in 1..3 {
            assert!(close(t[k], t_ref[k], 0.01), "N {n}: release {} at {} s vs {} s at 4N", k + 1, t[k], t_ref[k]);
        }
        let (cyc, cyc_ref) = (t[1] - t[0], t_ref[1] - t_ref[0]);
        assert!(close(cyc, cyc_ref, 0.01), "N {n}: t_2 - t_1 {cyc} vs {cyc_ref} s at 4N");
        assert!(close(u, u_ref, 0.01), "N {n}: peak motor torque {u} vs {u_ref} N·m at 4N");
        assert!(close(tq, tq_ref, 0.025), "N {n}: peak surface torque {tq} vs {tq_ref} N·m at 4N");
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
