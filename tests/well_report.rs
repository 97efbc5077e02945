//! The Aarsnes & Shor reproduction report's building blocks (src/report/aarsnes_shor.rs):
//! the analytic quantities of section 4 on a string where they are known in closed form,
//! the cycle statistics on a trace with a known cycle, and the committed reference CSV.

mod common;

use common::repo;
use stickslip::plant::string::{Section, StringParams, Well};
use stickslip::report::aarsnes_shor::{read_reference, CycleStats, WellAnalytic, REFERENCE_CSV};
use stickslip::sim::Trace;

/// A uniform pipe lying at 90° (F_c = μ·g·ρ·A·r_o per metre everywhere), top held, bit
/// free: τ_m = F_c·L (38); the static twist ∫_0^L F_c(L − x)/(G J_p) dx = F_c·L²/(2 G J_p)
/// (29), which the lumped sum Σ_j τ_j/k_j meets exactly (each element carries the limits
/// of the nodes below it, F_c·l·(N − j − 1/2): the midpoint rule of a linear integrand);
/// t_fp: the clamped-free quarter wave c/(4L); (33), (34), (39), (40) from these.
#[test]
fn analytic_quantities_of_a_uniform_pipe_by_hand() {
    let (l, od, id, g, rho, mu) = (3000.0, 0.127, 0.1086, 79.3e9, 7850.0, 0.3);
    let sec = Section { name: None, length: l, outer_diameter: od, inner_diameter: id, shear_modulus: g, density: rho };
    let s = StringParams {
        sections: vec![sec.clone()],
        sectioned: true,
        elements: 400,
        j_r: 2900.0,
        j_b: 1e-6,
        c_r: 0.0,
        c_b: 0.0,
        well: Some(Well {
            survey: vec![[0.0, 90.0]],
            mud_density: 0.0,
            friction_static: mu,
            friction_ratio: 0.65,
            velocity_threshold: 1.0,
        }),
        ..StringParams::default()
    };
    let area = std::f64::consts::PI / 4.0 * (od * od - id * id);
    let jp = std::f64::consts::PI / 32.0 * (od.powi(4) - id.powi(4));
    let fc = mu * 9.80665 * rho * area * od / 2.0;
    let a = WellAnalytic::of(&s);
    assert!((a.tau_m / (fc * l) - 1.0).abs() < 1e-12, "{} vs {}", a.tau_m, fc * l);
    let twist = fc * l * l / (2.0 * g * jp);
    assert!((a.static_twist / twist - 1.0).abs() < 1e-9, "{} vs {twist}", a.static_twist);
    let c = (g / rho).sqrt();
    let quarter = c / (4.0 * l);
    assert!((a.f_uniform_hz / quarter - 1.0).abs() < 1e-12);
    assert!((a.f_fixed_hz / quarter - 1.0).abs() < 1e-4, "held top: {} vs c/4L {quarter}", a.f_fixed_hz);
    assert!((a.f_fixed_lumped_hz / quarter - 1.0).abs() < 1e-3, "lumped: {}", a.f_fixed_lumped_hz);
    // A free 2,900 kg·m² top drive raises the lowest flexible mode above the held one.
    assert!(a.f_free_hz > a.f_fixed_hz, "{} vs {}", a.f_free_hz, a.f_fixed_hz);
    assert!((a.build_up_twist() - 0.7 * twist).abs() < 1e-9 * twist);
    assert!((a.swing() - 0.7 * fc * l).abs() < 1e-9 * fc * l);
    assert!((a.min_torque() - 0.3 * fc * l).abs() < 1e-9 * fc * l);
    let w = 2.0;
    assert!((a.period(w) - (0.7 * twist / w + 1.0 / a.f_fixed_hz)).abs() < 1e-12);
}

/// A trace sampled every 0.01 s with a 5 s cycle: the bit stuck for 2 s (torque rising
/// 100 -> 896 N·m), then slipping for 3 s (torque falling 900 -> 302 N·m), plus an event row
/// with a bit speed inside a stuck phase (event rows are not samples and must be ignored).
/// By hand: first release at 2 s with 900 N·m; cycle starts every 5 s; in the window
/// [30, 60] s the starts 32..57 s give 5 cycles, swing 900 − 100 = 800, slip-phase swing
/// 900 − 302 = 598, peak 900, stuck share 1201/3001.
#[test]
fn cycle_statistics_of_a_known_cycle() {
    let mut tr = Trace::default();
    for k in 0..=6000u32 {
        let p = k % 500;
        let (w, tq) = if p < 200 { (0.0, 100.0 + 4.0 * f64::from(p)) } else { (1.0, 900.0 - 2.0 * f64::from(p - 200)) };
        tr.t.push(f64::from(k) / 100.0);
        tr.w_b.push(w);
        tr.string_torque.push(tq);
        tr.is_event.push(false);
        if k == 1000 {
            tr.t.push(10.005);
            tr.w_b.push(5.0);
            tr.string_torque.push(-1e6);
            tr.is_event.push(true);
        }
    }
    let s = CycleStats::of(&tr, (30.0, 60.0));
    assert_eq!(s.first_release, Some(2.0));
    assert_eq!(s.release_torque, Some(900.0));
    assert_eq!(s.first_cycle, Some(2.0));
    assert_eq!(s.cycles, 5);
    assert!((s.period.unwrap() - 5.0).abs() < 1e-12, "{:?}", s.period);
    assert_eq!((s.swing, s.slip_swing, s.peak), (800.0, 598.0, 900.0));
    assert_eq!((s.torque_max, s.torque_min), (900.0, 100.0));
    assert!((s.stuck_share - 1201.0 / 3001.0).abs() < 1e-12, "{}", s.stuck_share);
    // A slip shorter than 1 s is no cycle start.
    let mut short = tr.clone();
    for i in 0..short.len() {
        let t = short.t[i];
        if !short.is_event[i] && (32.5..36.9).contains(&t) {
            short.w_b[i] = 0.0;
        }
    }
    assert_eq!(CycleStats::of(&short, (30.0, 60.0)).cycles, 4);
}

/// The committed reference CSV (tools/well/reference_results.py) parses: the three Well A
/// start-ups with the band, 1,000 cells, periods of a few seconds.
#[test]
fn reference_csv_reads() {
    let rows = read_reference(&repo(REFERENCE_CSV)).unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r.scenario.as_str()).collect();
    assert_eq!(names, ["well-a-startup-40rpm", "well-a-startup-60rpm", "well-a-startup-80rpm"]);
    for r in &rows {
        assert_eq!((r.cells, r.velocity_threshold), (1000, 1.0));
        let p = r.stats.period.expect("the reference sticks and slips");
        assert!(p > 3.0 && p < 10.0, "{p}");
        assert!(r.stats.first_cycle.is_some() && r.stats.release_torque.is_some());
    }
    let bad = std::env::temp_dir().join(format!("stickslip-badref-{}.csv", std::process::id()));
    std::fs::write(&bad, "scenario,cells\nx,1\n").unwrap();
    let e = read_reference(&bad).unwrap_err().to_string();
    assert!(e.contains("velocity_threshold") && e.contains("missing column"), "{e}");
    let _ = std::fs::remove_file(&bad);
}
