//! The analytic stability map of Fig. 5 (`stickslip::analysis::stability`): agreement of
//! Routh-Hurwitz and eigenvalue verdicts, a boundary point checked by hand, the CSV and
//! SVG writers, bad ranges.

mod common;

use proptest::prelude::*;
use stickslip::analysis::stability::STABILITY_CSV_HEADER;
use stickslip::analysis::{stability_map, AnalysisError, GridAxis};
use stickslip::input::ScenarioSpec;
use stickslip::plant::linear::{critical_wob, Stability, StabilityCheck};
use stickslip::plant::PlantParams;

/// The Remark 2 field set (tests/common) with the rotary static level `t_s_r` (400 in
/// Remark 2), 10 000 N WOB and the open loop u = 1000.
fn remark2_toml(t_s_r: f64) -> String {
    let text = concat!(
        "name = \"remark2\"\n[sim]\nduration = 10\nsample_time = 0.01\n",
        common::field_tables!(),
        "[operation]\nwob = 10000\n[controller]\nkind = \"open-loop\"\nu = 1000\n"
    );
    text.replacen("T_s = 400\n", &format!("T_s = {t_s_r}\n"), 1)
}

fn remark2(t_s_r: f64) -> ScenarioSpec {
    ScenarioSpec::from_toml_str(&remark2_toml(t_s_r), "remark2.toml", &[]).unwrap()
}

fn axis(key: &str, a: f64, b: f64, n: usize) -> GridAxis {
    GridAxis::new(key, a, b, n, "test").unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

#[test]
fn remark2_map_agrees_with_the_analytic_boundary() {
    let spec = remark2(400.0);
    let map = stability_map(&spec, axis("omega", 0.1, 6.0, 60), axis("wob", 0.0, 60_000.0, 121)).unwrap();
    assert_eq!(map.rows.len(), 60 * 121);
    assert!(map.notes.is_empty(), "{:?}", map.notes);
    let mut stable = 0;
    for i in 0..map.omega.n {
        let crit = critical_wob(&spec.plant, &spec.rotary, &spec.bit, map.omega.value(i)).critical.unwrap();
        for j in 0..map.wob.n {
            let r = map.at(i, j);
            assert_eq!(r.omega, map.omega.value(i));
            assert_eq!(r.wob, map.wob.value(j));
            // Stable below Wob_crit(Omega), unstable above (Fig. 5: low Wob, high speed stable).
            if r.wob < crit * (1.0 - 1e-6) {
                assert!(r.stable(), "{r:?} crit {crit}");
                assert!(r.max_real < 0.0 && r.a1 > 0.0 && r.a3 > 0.0 && r.a1 * r.a2 > r.a3);
                stable += 1;
            } else if r.wob > crit * (1.0 + 1e-6) {
                assert!(!r.stable() && r.verdict == Stability::Unstable && r.max_real > 0.0, "{r:?} crit {crit}");
            }
        }
    }
    assert!(stable > 100 && stable < map.rows.len() - 100, "{stable}");
    assert_eq!(stable, map.stable_count());
}

#[test]
fn a3_boundary_point_by_hand() {
    // Rotary law steep enough that a3 = 0 is the first of the conditions (17) to fail:
    // T_s,r = 1050, T_c,r = 150, gamma = 0.9, at Omega = ln 2 / 0.9 (exp(-0.9 Omega) = 1/2):
    //   d_r  = -(1050 - 150) * 0.9 * 0.5          = -405 N·m·s/rad
    //   beta = R_b (mu_s - mu_c) gamma_b / 2      = 0.1 * 0.3 * 0.9 * 0.5 = 0.0135 N·m·s/rad/N
    //   a3 = k (c_b + c_r + d_r - beta Wob)/(J_r J_b) = 0
    //     at Wob_3 = (20 + 425 - 405) / 0.0135    = 40 / 0.0135 = 2962.962962... N
    //   (a1 = 0 only at [J_b (c + c_r + d_r) + J_r (c + c_b)]/(J_r beta)
    //       = (374 * 120 + 2122 * 120)/(2122 * 0.0135) = 10455.3 N.)
    let spec = remark2(1050.0);
    let omega = 2f64.ln() / 0.9;
    let w3 = 40.0 / 0.0135;
    let b = critical_wob(&spec.plant, &spec.rotary, &spec.bit, omega);
    assert!(rel(b.d_r, -405.0) < 1e-12 && rel(b.beta, 0.0135) < 1e-12);
    assert!(rel(b.wob_a3.unwrap(), w3) < 1e-12);
    assert!(rel(b.wob_a1.unwrap(), 299_520.0 / (2122.0 * 0.0135)) < 1e-12);
    assert!(rel(b.critical.unwrap(), w3) < 1e-12, "critical {:?} vs Wob_3 {w3}", b.critical);

    // A Wob grid straddling Wob_3, plus Wob_3 itself (N = 3: below, at, above).
    let jj = 2122.0 * 374.0;
    let a3_hand = |wob: f64| 473.0 * (20.0 + 425.0 - 405.0 - 0.0135 * wob) / jj;
    let map = stability_map(&spec, axis("omega", omega, omega, 1), axis("wob", w3 - 1.0, w3 + 1.0, 3)).unwrap();
    let (below, at, above) = (map.at(0, 0), map.at(0, 1), map.at(0, 2));
    for r in [below, at, above] {
        assert!((r.a3 - a3_hand(r.wob)).abs() < 1e-12 * (473.0 * 445.0 / jj), "{r:?}");
    }
    assert!(below.stable() && below.a3 > 0.0 && below.max_real < 0.0, "{below:?}");
    assert!(!above.stable() && above.a3 < 0.0 && above.max_real > 0.0, "{above:?}");
    // At Wob_3 a real eigenvalue is at 0: marginal, not stable.
    assert_eq!(at.verdict, Stability::Marginal, "{at:?}");
    assert!(!at.stable());
    assert!(at.a3.abs() < 1e-9 * (473.0 * 445.0 / jj) && at.max_real.abs() < 1e-9);
    // A grid point above Wob_3 on the same line is unstable by both tests; the crossing
    // eigenvalue is real (a3 = -product of the eigenvalues changes sign).
    let chk = StabilityCheck::at_slopes(&spec.plant, -405.0, -0.0135 * (w3 + 1.0));
    assert!(chk.eigenvalues[0].im == 0.0 && chk.eigenvalues[0].re > 0.0);
}

#[test]
fn csv_and_svg_writers() {
    let spec = remark2(400.0);
    let map = stability_map(&spec, axis("omega", 0.2, 4.0, 20), axis("wob", 0.0, 40_000.0, 30)).unwrap();
    let csv = map.to_csv();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(STABILITY_CSV_HEADER));
    assert_eq!(STABILITY_CSV_HEADER, "omega,wob,stable,a1,a2,a3,max_real_eigenvalue");
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 600);
    // Grid order: omega slowest.
    let first: Vec<&str> = rows[0].split(',').collect();
    let second: Vec<&str> = rows[1].split(',').collect();
    assert_eq!(first.len(), 7);
    assert_eq!(first[0], "0.2");
    assert_eq!(second[0], "0.2");
    assert_eq!(first[1], "0.0");
    assert!(first[2] == "true" || first[2] == "false");
    for (r, line) in map.rows.iter().zip(&rows) {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f[0].parse::<f64>().unwrap(), r.omega);
        assert_eq!(f[1].parse::<f64>().unwrap(), r.wob);
        assert_eq!(f[2], if r.stable() { "true" } else { "false" });
        assert_eq!(f[6].parse::<f64>().unwrap(), r.max_real);
    }
    let svg = map.to_svg().unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert!(svg.matches("stroke=\"#1F3A93\"").count() >= 2, "boundary curve drawn (and its legend sample)");
    assert!(svg.contains("Wob_crit"));
    let dir = std::env::temp_dir().join(format!("stickslip-stab-{}", std::process::id()));
    let (c, s) = map.write(&dir).unwrap();
    assert_eq!(std::fs::read_to_string(&c).unwrap(), csv);
    assert_eq!(std::fs::read_to_string(&s).unwrap(), svg);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn coulomb_laws_are_used_through_their_slopes_and_said_so() {
    let text = remark2_toml(400.0)
        .replace("law = \"exponential\"\nT_s", "law = \"coulomb\"\nT_s")
        .replace("T_c = 150\ngamma = 0.9", "T_c = 150");
    let spec = ScenarioSpec::from_toml_str(&text, "c.toml", &[]).unwrap();
    let map = stability_map(&spec, axis("omega", 0.5, 2.0, 4), axis("wob", 0.0, 1e5, 5)).unwrap();
    assert_eq!(map.notes.len(), 1, "{:?}", map.notes);
    assert!(map.notes[0].contains("rotary-table") && map.notes[0].contains("coulomb"));
    assert!(map.to_svg().unwrap().contains("note: rotary-table"));
}

#[test]
fn bad_ranges_are_input_errors() {
    let spec = remark2(400.0);
    let e = stability_map(&spec, axis("omega", 0.0, 1.0, 3), axis("wob", 0.0, 1.0, 3)).unwrap_err();
    assert!(matches!(e, AnalysisError::Input(_)) && e.exit_code() == 2, "{e}");
    assert!(e.to_string().contains("omega"), "{e}");
    let e = stability_map(&spec, axis("omega", 0.1, 1.0, 3), axis("wob", -1.0, 1.0, 3)).unwrap_err();
    assert!(e.to_string().contains("wob"), "{e}");
    for bad in ["1:0:3", "0:1:0", "a:1:3", "0:1", "0:1:x", "0:1:-2", "1:1:4", "0:inf:3"] {
        let e = GridAxis::parse_range("omega", bad).unwrap_err();
        assert!(e.to_string().contains("omega"), "{bad}: {e}");
    }
    assert_eq!(GridAxis::parse_range("omega", "0.5:10:1").unwrap().values(), vec![0.5]);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    /// Routh-Hurwitz (17), corrected, and the eigenvalues of (16) agree on random plants
    /// and friction slopes around the damping levels (both verdicts occur).
    #[test]
    fn routh_hurwitz_and_eigenvalues_agree(
        lj_r in -2.0f64..4.0, lj_b in -2.0f64..3.0, lk in -2.0f64..3.0, lc in -5.0f64..2.0,
        lc_r in -3.0f64..3.0, lc_b in -3.0f64..2.0, fr in 0.0f64..2.0, fb in 0.0f64..3.0,
    ) {
        let p = PlantParams {
            j_r: 10f64.powf(lj_r), j_b: 10f64.powf(lj_b), k: 10f64.powf(lk), c: 10f64.powf(lc),
            c_r: 10f64.powf(lc_r), c_b: 10f64.powf(lc_b), k_m: 1.0,
        };
        let chk = StabilityCheck::at_slopes(&p, -fr * p.c_r, -fb * p.c_b);
        prop_assert!(chk.agree(), "{:?}", chk);
        match chk.verdict().unwrap() {
            Stability::Stable => {
                prop_assert!(chk.max_real < 0.0);
                prop_assert!(chk.poly.a1 > 0.0 && chk.poly.a3 > 0.0 && chk.poly.hurwitz() > 0.0);
            }
            Stability::Unstable => prop_assert!(chk.max_real > 0.0),
            Stability::Marginal => {}
        }
    }

    /// The same through the map: random Remark-2-like scenarios never raise a verdict
    /// mismatch, and the `stable` column is exactly "max Re < 0 and (17) holds" away
    /// from the marginal band.
    #[test]
    fn maps_of_random_scenarios_are_consistent(
        t_s_r in 150.0f64..2000.0, gamma in 0.1f64..3.0, c_b in 1.0f64..200.0, mu_s in 0.55f64..0.95,
    ) {
        let text = remark2_toml(t_s_r)
            .replace("c_b = 20", &format!("c_b = {c_b}"))
            .replace("mu_s = 0.8", &format!("mu_s = {mu_s}"))
            .replace("gamma = 0.9", &format!("gamma = {gamma}"));
        let spec = ScenarioSpec::from_toml_str(&text, "r.toml", &[]).unwrap();
        let map = stability_map(&spec, axis("omega", 0.05, 5.0, 12), axis("wob", 0.0, 1e5, 12)).unwrap();
        for r in &map.rows {
            if r.verdict == Stability::Stable {
                prop_assert!(r.max_real < 0.0 && r.a1 > 0.0 && r.a3 > 0.0 && r.a1 * r.a2 - r.a3 > 0.0);
            } else if r.verdict == Stability::Unstable {
                prop_assert!(r.max_real > 0.0);
                prop_assert!(r.a1 < 0.0 || r.a3 < 0.0 || r.a1 * r.a2 - r.a3 < 0.0);
            }
        }
    }
}

/// Benchmark, not a test: `cargo test --release --test stability_map -- --ignored --nocapture`.
#[test]
#[ignore]
fn speed_of_a_million_point_map() {
    let spec = remark2(400.0);
    let t = std::time::Instant::now();
    let map = stability_map(&spec, axis("omega", 0.01, 10.0, 1000), axis("wob", 0.0, 1e5, 1000)).unwrap();
    let t_map = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let csv = map.to_csv();
    let t_csv = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let svg = map.to_svg().unwrap();
    let t_svg = t.elapsed().as_secs_f64();
    println!(
        "10^6-point map: compute {t_map:.3} s, CSV {t_csv:.3} s ({} MB), SVG {t_svg:.3} s ({} kB), {} threads",
        csv.len() / 1_000_000,
        svg.len() / 1000,
        rayon::current_num_threads()
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// The map's fast per-point check (cubic roots of the numeric matrix's invariants,
    /// Schur near the boundary) gives the same verdicts and max Re lambda as the
    /// reference `StabilityCheck` (nalgebra Schur at every point).
    #[test]
    fn fast_check_matches_schur_eigenvalues(
        lj_r in -2.0f64..4.0, lj_b in -2.0f64..3.0, lk in -2.0f64..3.0, lc in -5.0f64..2.0,
        lc_r in -3.0f64..3.0, lc_b in -3.0f64..2.0, fr in 0.0f64..2.0, fb in 0.0f64..3.0,
    ) {
        let p = PlantParams {
            j_r: 10f64.powf(lj_r), j_b: 10f64.powf(lj_b), k: 10f64.powf(lk), c: 10f64.powf(lc),
            c_r: 10f64.powf(lc_r), c_b: 10f64.powf(lc_b), k_m: 1.0,
        };
        let (d_r, d_b) = (-fr * p.c_r, -fb * p.c_b);
        let slow = StabilityCheck::at_slopes(&p, d_r, d_b);
        let fast = stickslip::analysis::stability::check_point(&p, d_r, d_b).unwrap();
        prop_assert_eq!(fast.poly, slow.poly);
        prop_assert_eq!(fast.routh, slow.routh);
        prop_assert_eq!(fast.verdict, slow.verdict().unwrap());
        let norm = stickslip::plant::linear::slip_jacobian(&p, d_r, d_b).norm();
        prop_assert!((fast.max_real - slow.max_real).abs() <= 1e-7 * norm, "{} vs {} (|J| {})", fast.max_real, slow.max_real, norm);
    }
}

#[test]
fn cubic_roots() {
    use stickslip::analysis::stability::max_real_root;
    // (x + 1)(x + 2)(x + 3) = x^3 + 6x^2 + 11x + 6
    assert!((max_real_root(6.0, 11.0, 6.0) + 1.0).abs() < 1e-14);
    // (x - 0.5)(x^2 + 2x + 5): roots 0.5, -1 ± 2i
    assert!((max_real_root(1.5, 4.0, -2.5) - 0.5).abs() < 1e-14);
    // (x + 3)(x^2 - 0.2x + 1): complex pair with Re = 0.1
    assert!((max_real_root(2.8, 0.4, 3.0) - 0.1).abs() < 1e-14);
    // Root at zero: x (x + 1)(x + 2)
    assert!(max_real_root(3.0, 2.0, 0.0).abs() < 1e-15);
    // Widely separated: (x + 1e-4)(x + 1)(x + 1e4)
    let (r1, r2, r3) = (1e-4, 1.0, 1e4);
    let m = max_real_root(r1 + r2 + r3, r1 * r2 + r1 * r3 + r2 * r3, r1 * r2 * r3);
    assert!((m + 1e-4).abs() < 1e-12, "{m}");
}

// (17) from the closed forms against the invariants of the matrix (16), and the seed's
// printed a1, a2 traced to its printed (16) (moved from src/plant/linear.rs).

#[test]
fn poly_from_slopes_equals_poly_from_matrix() {
    let p = PlantParams::field_remark2();
    for (dr, db) in [(0.0, 0.0), (-100.0, -30.0), (50.0, -500.0)] {
        let a = stickslip::plant::linear::CharPoly::from_slopes(&p, dr, db);
        let b = stickslip::plant::linear::CharPoly::from_matrix(&stickslip::plant::linear::slip_jacobian(&p, dr, db));
        for (x, y) in [(a.a1, b.a1), (a.a2, b.a2), (a.a3, b.a3)] {
            assert!((x - y).abs() <= 1e-12 * x.abs().max(1e-12), "{x} vs {y}");
        }
    }
}

#[test]
fn printed_a1_a2_are_those_of_the_printed_matrix() {
    // The seed's (17) a1, a2 are the invariants of the seed's (16) (d_r on (1,3)):
    // the error is in (16), and it propagates into (17).
    let p = PlantParams::field_remark2();
    let (dr, db) = (-80.0, -15.0);
    let mut printed = stickslip::plant::linear::slip_jacobian(&p, 0.0, db);
    printed[(0, 2)] = (p.c - dr) / p.j_r;
    let pm = stickslip::plant::linear::CharPoly::from_matrix(&printed);
    let jj = p.j_r * p.j_b;
    let a1_printed = (p.j_b * (p.c + p.c_r) + p.j_r * (p.c + p.c_b + db)) / jj;
    let a2_printed = (p.c_r * (p.c_b + db) + p.c * (p.c_b + p.c_r + dr + db) + p.k * (p.j_b + p.j_r)) / jj;
    assert!((pm.a1 - a1_printed).abs() < 1e-12 * a1_printed.abs());
    assert!((pm.a2 - a2_printed).abs() < 1e-12 * a2_printed.abs());
    let good = stickslip::plant::linear::CharPoly::from_slopes(&p, dr, db);
    assert!((good.a3 - pm.a3).abs() < 1e-9 * good.a3.abs(), "a3 unchanged by the correction");
    assert!((good.a1 - a1_printed).abs() > 1e-3 * good.a1.abs());
}
