//! Reading the reports (issue 21, item 7): verdict colours apart for colour-blind
//! readers, no legend entry without a cell, n/a rows as one list per scenario, "ranked
//! first" only where controllers compete, no `-0.0000`.

use std::path::Path;

use stickslip::plot::{heat_map_svg, HeatGrid, HeatMap};
use stickslip::report::bench::{benchmark_md, load_inputs, run_matrix, BenchConfig};
use stickslip::report::format::{fixed, num};
use stickslip::report::verdict::Verdict;

/// sRGB (0..255) -> linear.
fn lin(c: u8) -> f64 {
    let c = f64::from(c) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear RGB -> CIELAB (D65).
fn lab(rgb: [f64; 3]) -> [f64; 3] {
    let [r, g, b] = rgb.map(|v| v.clamp(0.0, 1.0));
    let x = (0.4124 * r + 0.3576 * g + 0.1805 * b) / 0.95047;
    let y = 0.2126 * r + 0.7152 * g + 0.0722 * b;
    let z = (0.0193 * r + 0.1192 * g + 0.9505 * b) / 1.08883;
    let f = |t: f64| if t > 216.0 / 24389.0 { t.cbrt() } else { (24389.0 / 27.0 * t + 16.0) / 116.0 };
    [116.0 * f(y) - 16.0, 500.0 * (f(x) - f(y)), 200.0 * (f(y) - f(z))]
}

/// Machado, Oliveira & Fernandes (IEEE TVCG 15, 2009), severity 1.0, on linear RGB.
const CVD: [(&str, [[f64; 3]; 3]); 4] = [
    ("normal", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
    ("protanopia", [[0.152286, 1.052583, -0.204868], [0.114503, 0.786281, 0.099216], [-0.003882, -0.048116, 1.051998]]),
    (
        "deuteranopia",
        [[0.367322, 0.860646, -0.227968], [0.280085, 0.672501, 0.047413], [-0.011820, 0.042940, 0.968881]],
    ),
    ("tritanopia", [[1.255528, -0.076749, -0.178779], [-0.078411, 0.930809, 0.147602], [0.004733, 0.691367, 0.303900]]),
];

#[test]
fn verdict_colours_stay_apart_under_colour_blindness() {
    // The five run verdicts and failed; n/a (light grey) is apart from them by lightness.
    let mut worst = f64::INFINITY;
    for (name, m) in CVD {
        let seen: Vec<(Verdict, [f64; 3])> = Verdict::ALL
            .iter()
            .map(|v| {
                let (r, g, b) = v.color();
                let c = [lin(r), lin(g), lin(b)];
                let s = [0, 1, 2].map(|i| m[i][0] * c[0] + m[i][1] * c[1] + m[i][2] * c[2]);
                (*v, lab(s))
            })
            .collect();
        for (i, a) in seen.iter().enumerate() {
            for b in &seen[i + 1..] {
                let d = ((a.1[0] - b.1[0]).powi(2) + (a.1[1] - b.1[1]).powi(2) + (a.1[2] - b.1[2]).powi(2)).sqrt();
                worst = worst.min(d);
                assert!(d >= 12.0, "{name}: {} vs {} only ΔE76 = {d:.1} apart", a.0, b.0);
            }
        }
    }
    // The old pair (244,109,67) vs (215,48,39) was ΔE76 ≈ 23 in normal vision but the
    // point is every vision: the bound above holds for all four.
    assert!(worst >= 12.0);
}

#[test]
fn no_negative_zero_and_three_decimals_at_any_size() {
    assert_eq!(fixed(-1e-27, 4), "0.0000");
    assert_eq!(fixed(-0.0, 4), "0.0000");
    assert_eq!(fixed(-0.00006, 4), "-0.0001");
    assert_eq!(num(11.6604, 3), "11.660");
    assert_eq!(num(95.0, 3), "95.000");
}

#[test]
fn a_class_legend_lists_only_classes_that_occur() {
    let map = HeatMap {
        title: "t".into(),
        subtitle: String::new(),
        x_label: "x".into(),
        y_label: "y".into(),
        grid: HeatGrid {
            x: vec![0.0, 1.0],
            y: vec![0.0],
            values: vec![0.0, 1.0],
            value_label: "verdict".into(),
            range: None,
            classes: vec![
                ("stable".into(), (207, 232, 207)),
                ("unstable".into(), (217, 83, 79)),
                ("marginal".into(), (154, 154, 154)),
            ],
        },
        overlay: vec![],
        notes: vec![],
        size: (500, 400),
    };
    let svg = heat_map_svg(&map).unwrap();
    assert!(svg.contains("stable") && svg.contains("unstable"));
    assert!(!svg.contains("marginal"), "a legend entry without a marginal point");
}

#[test]
fn na_rows_are_one_list_and_ranked_first_counts_only_contested_scenarios() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cfg = BenchConfig {
        scenarios: vec![repo.join("scenarios/paper-fig3-u7.4.toml"), repo.join("scenarios/lab-exp-speed12.toml")],
        controllers: vec![repo.join("controllers/mpc-downhole.toml"), repo.join("controllers/pid-soft.toml")],
        out: repo.join("unused"),
        jobs: Some(1),
    };
    let report = run_matrix(&load_inputs(&cfg).unwrap(), Some(1), &stickslip::engine::Silent).unwrap();
    let md = benchmark_md(&report);
    // paper-fig3-u7.4: mpc-downhole lacks a bit-speed sensor and a reference -> listed, no 14-column row.
    assert!(!md.contains("| – | mpc-downhole | n/a"), "{md}");
    let section = &md[md.find("## paper-fig3-u7.4").unwrap()..];
    assert!(section.contains("Not run here (n/a): mpc-downhole ("), "{section}");
    // On paper-fig3-u7.4 only the baseline and pid-soft could run (pid-soft needs a
    // reference: n/a too), so it is not contested; lab-exp-speed12 is.
    let finished = |sc: &str| report.rows.iter().filter(|r| r.scenario == sc && r.summary().is_some()).count();
    let contested = report.scenarios.iter().filter(|s| finished(s) >= 2).count();
    assert!(md.contains(&format!("counts the {contested} of 2 scenarios")), "{md}");
    let ranked_first: usize = md
        .lines()
        .skip_while(|l| !l.starts_with("| controller | suppressed | ranked first"))
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|l| l.split('|').nth(3).unwrap().trim().parse::<usize>().unwrap())
        .sum();
    assert_eq!(ranked_first, contested);
}
