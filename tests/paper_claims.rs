//! The seed paper's claims for Figs. 3 and 4, from rest, window [100, 200] s.

mod common;

use common::*;

#[test]
fn fig3_claims() {
    // (1) u = 7.3: no sustained stick-slip: the string comes to rest for good.
    let m = run(&scenario("paper-fig3-u7.3", &[])).summary.metrics;
    assert!(m.stick_fraction == 1.0 && m.bit_speed_mean == 0.0, "{m:?}");
    // (2), (3) u = 7.4, 8.1: stick-slip at the bit, the bit peaking at several times its mean.
    for name in ["paper-fig3-u7.4", "paper-fig3-u8.1"] {
        let m = run(&scenario(name, &[])).summary.metrics;
        assert!(m.bit_sticks && m.stick_fraction > 0.3 && m.stick_fraction < 0.9, "{name}: {m:?}");
        assert!(m.stick_slip_period.is_some() && m.bit_speed_max > 3.0 * m.surface_speed_mean, "{name}: {m:?}");
    }
    // (4) u = 8.3: suppressed, on the slip equilibrium.
    let m = run(&scenario("paper-fig3-u8.3", &[])).summary.metrics;
    assert!(m.suppressed && m.ssi < 1e-6, "{m:?}");
}

/// A classified run of the independent Python reference: the bisection end points it
/// printed (tools/reference/out/*.txt) with its verdict and, where printed, the stick
/// fraction and mean bit speed over [100, 200] s.
#[derive(Debug)]
struct RefPoint {
    x: f64,
    class: String,
    stick_fraction: f64,
    bit_speed_mean: Option<f64>,
}

fn reference_text(file: &str) -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/reference/out").join(file);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The lines of `text` after the header line starting with `header`, up to the next
/// header (a line without leading blanks).
fn section<'a>(text: &'a str, header: &str) -> Vec<&'a str> {
    let mut lines = text.lines().skip_while(|l| !l.starts_with(header));
    let head = lines.next().unwrap_or_else(|| panic!("no `{header}` in the reference output"));
    assert!(head.starts_with(header));
    lines.take_while(|l| l.starts_with(' ')).collect()
}

/// `ucrit_0.3_0.05.txt` (`study.py ucrit 0.3 0.05`, rtol 1e-12): lines
/// `(T_s,r, T_c,r, u, 'class', np.float64(stick_frac), mean_wb)`, the ends of both brackets.
fn fig3_reference_brackets() -> Vec<RefPoint> {
    let text = reference_text("ucrit_0.3_0.05.txt");
    section(&text, "rtol=1e-12: lower critical u in")
        .into_iter()
        .map(|l| {
            let f: Vec<String> = l
                .trim()
                .trim_start_matches('(')
                .trim_end_matches(')')
                .replace("np.float64(", "")
                .replace(')', "")
                .split(',')
                .map(|x| x.trim().trim_matches('\'').to_string())
                .collect();
            assert_eq!((f.len(), f[0].as_str(), f[1].as_str()), (6, "0.3", "0.05"), "{l}");
            RefPoint {
                x: f[2].parse().unwrap(),
                class: f[3].clone(),
                stick_fraction: f[4].parse().unwrap(),
                bit_speed_mean: Some(f[5].parse().unwrap()),
            }
        })
        .collect()
}

/// `fig4.txt` (`study.py fig4`, rtol 1e-12): lines `cb=X class stick_frac=F last_switch=T`,
/// the ends of the stick-slip -> slip bracket on c_b of Fig. 4 (4).
fn fig4_case4_reference_bracket() -> Vec<RefPoint> {
    let text = reference_text("fig4.txt");
    section(&text, "rtol=1e-12: stick-slip -> slip c_b threshold in")
        .into_iter()
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            RefPoint {
                x: f[0].strip_prefix("cb=").unwrap().parse().unwrap(),
                class: f[1].to_string(),
                stick_fraction: f[2].strip_prefix("stick_frac=").unwrap().parse().unwrap(),
                bit_speed_mean: None,
            }
        })
        .collect()
}

/// The reference's classification (tools/reference/RESULTS.md, "Metrics over a window"):
/// `stick-slip` if the bit is stuck at some time in the window and moves on average
/// (mean > 1e-6 rad/s), `stop` if it is stuck throughout with mean 0, `slip` if never stuck.
fn classify(m: &stickslip::metrics::Metrics) -> &'static str {
    match (m.bit_sticks, m.stick_fraction == 1.0 && m.bit_speed_mean == 0.0) {
        (false, _) => "slip",
        (true, true) => "stop",
        (true, false) if m.bit_speed_mean > 1e-6 => "stick-slip",
        (true, false) => "unclassified",
    }
}

/// The Fig. 3 thresholds on u (from rest, window [100, 200] s): at both ends of each
/// bisection bracket of the independent Python reference (tools/reference/RESULTS.md,
/// "Critical u values": lower u_c in [7.385754, 7.385760], upper u_c in [8.153876,
/// 8.153882], identical at rtol 1e-10 and 1e-12), the same verdict as the reference. The
/// reference resolves the thresholds to its 6e-6 bracket, so that is the tolerance here.
/// Within 6e-6 of a threshold the metrics are sensitive: the lower stick-slip end (a few
/// slow slips before a stop) agrees to 1e-5 relative, the others to 1e-8.
#[test]
fn fig3_critical_inputs_match_the_reference_brackets() {
    let pts = fig3_reference_brackets();
    let classes: Vec<&str> = pts.iter().map(|p| p.class.as_str()).collect();
    assert_eq!(classes, ["stop", "stick-slip", "stick-slip", "slip"], "{pts:?}");
    assert!(pts[1].x - pts[0].x < 1e-5 && pts[3].x - pts[2].x < 1e-5, "{pts:?}");
    for (i, p) in pts.iter().enumerate() {
        let m = run(&scenario("paper-fig3-u7.4", &[&format!("controller.u={}", p.x)])).summary.metrics;
        assert_eq!(classify(&m), p.class, "u = {}: {m:?}", p.x);
        let tol = if i == 1 { 1e-5 } else { 1e-8 };
        let close = |a: f64, b: f64| (a - b).abs() <= tol * b.abs().max(1e-300) || a == b;
        assert!(close(m.stick_fraction, p.stick_fraction), "u = {}: {} vs {p:?}", p.x, m.stick_fraction);
        let mean = p.bit_speed_mean.unwrap();
        assert!(close(m.bit_speed_mean, mean), "u = {}: {} vs {p:?}", p.x, m.bit_speed_mean);
    }
}

#[test]
fn fig4_claims() {
    let m = run(&scenario("paper-fig4-1", &[])).summary.metrics;
    assert!(m.bit_sticks && m.stick_slip_period.is_some(), "case (1) sticks: {m:?}");
    for name in ["paper-fig4-2", "paper-fig4-3", "paper-fig4-4"] {
        let m = run(&scenario(name, &[])).summary.metrics;
        assert!(m.suppressed && m.bit_speed_mean > 1.0, "{name}: {m:?}");
    }
}

/// Case (4)'s threshold on c_b: at both ends of the reference's bracket (RESULTS.md,
/// "c_b* = 0.040302 (bracket [0.0403015, 0.0403021])", identical at rtol 1e-10 and 1e-12)
/// the same verdict as the reference: stick-slip just below, steady slip just above.
#[test]
fn fig4_case4_damping_threshold_matches_the_reference_bracket() {
    let pts = fig4_case4_reference_bracket();
    let classes: Vec<&str> = pts.iter().map(|p| p.class.as_str()).collect();
    assert_eq!(classes, ["stick-slip", "slip"], "{pts:?}");
    assert!(pts[1].x - pts[0].x < 1e-6, "{pts:?}");
    for p in &pts {
        let m = run(&scenario("paper-fig4-4", &[&format!("plant.c_b={}", p.x)])).summary.metrics;
        assert_eq!(classify(&m), p.class, "c_b = {}: {m:?}", p.x);
        // The reference prints the stick fraction to 6 decimals; within 6e-7 of the threshold
        // it agrees to 1e-5 (a grazing threshold of the first slip: sensitive).
        assert!((m.stick_fraction - p.stick_fraction).abs() < 1e-5, "c_b = {}: {} vs {p:?}", p.x, m.stick_fraction);
    }
}

/// Agreement with the independent Python event-driven reference
/// (tools/reference/ref_sim.py, scipy DOP853 at rtol 1e-12), Fig. 4 (1).
#[test]
fn fig4_case1_matches_the_independent_reference() {
    let m = run(&scenario("paper-fig4-1", &[])).summary.metrics;
    let close = |a: f64, b: f64| (a - b).abs() < 1e-8 * b.abs();
    assert!(close(m.bit_speed_max, 46.10277822288848), "{}", m.bit_speed_max);
    assert!(close(m.stick_fraction, 0.6156170438835922), "{}", m.stick_fraction);
    assert!(close(m.stick_slip_period.unwrap(), 6.8011902441545065));
    assert!(close(m.bit_speed_mean, 10.40608365831435));
    assert_eq!(m.mode_switches, 30);
}

/// Fig. 3 (2) against the same independent reference (rtol 1e-12 there), window [100, 200] s.
#[test]
fn fig3_u74_matches_the_independent_reference() {
    let m = run(&scenario("paper-fig3-u7.4", &[])).summary.metrics;
    let close = |a: f64, b: f64| (a - b).abs() < 1e-8 * b.abs();
    assert!(close(m.bit_speed_max, 41.58648280209612), "{}", m.bit_speed_max);
    assert!(close(m.stick_slip_period.unwrap(), 9.91411610458476));
    assert!(close(m.stick_fraction, 0.7719292756478175), "{}", m.stick_fraction);
    assert!(close(m.bit_speed_mean, 5.749600183178041), "{}", m.bit_speed_mean);
    assert_eq!(m.mode_switches, 20);
}
