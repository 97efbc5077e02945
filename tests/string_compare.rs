//! The 2-DOF vs string comparison of the benchmark (`string-vs-two-inertia.md`).
//!
//! The pair is built so that the answer is known independently: a string of ONE element
//! is the two-inertia model (4) with k = G·J_p/L and J_r, J_b each increased by half the
//! pipe inertia rho·J_p·L (damping 0, c = 0), so both runs must give the same verdict
//! and the same metrics (to round-off); then one string row is edited into a
//! stick-slip run, and the table must mark exactly that controller as changed.

use std::path::PathBuf;

use stickslip::report::bench::{self, BenchConfig, BenchReport, Outcome};
use stickslip::report::string_compare::{
    self, compare, compare_deviated, deviated_pairs, pairs, string_compare_md, STRING_COMPARE_NAME,
};
use stickslip::report::verdict::Verdict;

/// 5" pipe of 2,000 m: J_p = pi/32·(OD^4 − ID^4), k = G·J_p/L, J_pipe = rho·J_p·L.
const L: f64 = 2000.0;
const OD: f64 = 0.127;
const ID: f64 = 0.1086;
const G: f64 = 79.3e9;
const RHO: f64 = 7850.0;

fn pipe() -> (f64, f64) {
    let jp = std::f64::consts::PI / 32.0 * (OD.powi(4) - ID.powi(4));
    (G * jp / L, RHO * jp * L)
}

/// Field-scale friction (exponential laws, stick-slip at 1 rad/s), open loop at 3600 N·m.
const COMMON: &str = r#"
[sim]
duration = 60.0
sample_time = 0.05
window = [20.0, 60.0]
solver = "event"

[friction.rotary]
law = "exponential"
gamma = 0.9
T_s = 400.0
T_c = 150.0

[friction.bit]
law = "exponential"
gamma = 0.9
mu_s = 0.8
mu_c = 0.5
R_b = 0.108

[operation]
wob = 50000.0
speed_ref = 1.0

[controller]
kind = "open-loop"
u = 3600.0
"#;

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stickslip-strcmp-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Writes the pair (`x`, `string-x`) plus an unpaired scenario `y` and runs the matrix
/// with the baseline only.
fn matrix(dir: &std::path::Path) -> BenchReport {
    let (k, jpipe) = pipe();
    let (jr, jb) = (2000.0, 300.0);
    let sd = dir.join("scenarios");
    std::fs::create_dir_all(&sd).unwrap();
    let two = format!(
        "name = \"x\"\n[plant]\nJ_r = {}\nJ_b = {}\nk = {k}\nc = 0.0\nc_r = 50.0\nc_b = 20.0\n{COMMON}",
        jr + 0.5 * jpipe,
        jb + 0.5 * jpipe
    );
    let string = format!(
        "name = \"string-x\"\n[plant]\nmodel = \"string\"\nJ_r = {jr}\nJ_b = {jb}\nc_r = 50.0\nc_b = 20.0\n\
         [string]\nlength = {L}\nouter_diameter = {OD}\ninner_diameter = {ID}\nshear_modulus = {G}\n\
         density = {RHO}\ndamping = 0.0\nelements = 1\n{COMMON}"
    );
    let other = two.replace("name = \"x\"", "name = \"y\"");
    std::fs::write(sd.join("a.toml"), two).unwrap();
    std::fs::write(sd.join("b.toml"), string).unwrap();
    std::fs::write(sd.join("c.toml"), other).unwrap();
    // An empty controller directory is an error: give one open-loop controller file.
    let cd = dir.join("controllers");
    std::fs::create_dir_all(&cd).unwrap();
    std::fs::write(cd.join("open.toml"), "kind = \"open-loop\"\nu = 3600.0\n").unwrap();
    let cfg = BenchConfig { scenarios: vec![sd], controllers: vec![cd], out: dir.join("out"), jobs: Some(1) };
    let inputs = bench::load_inputs(&cfg).unwrap();
    bench::run_matrix(&inputs, Some(1), &stickslip::engine::Silent).unwrap()
}

#[test]
fn one_element_string_keeps_every_verdict_and_an_edited_row_is_marked_changed() {
    let dir = temp_dir("pair");
    let mut rep = matrix(&dir);
    assert_eq!(pairs(&rep), vec![("x".to_string(), "string-x".to_string())]);

    let cmp = compare(&rep);
    assert_eq!(cmp.len(), 1);
    let p = &cmp[0];
    assert_eq!(p.lines.len(), rep.controllers.len());
    for l in &p.lines {
        // The N = 1 string is the 2-DOF model: same verdict, same ssi and tracking.
        assert_eq!(l.two_inertia, l.string, "{l:?}");
        assert!(!l.changed());
        let (a, b) = (l.ssi.0.unwrap(), l.ssi.1.unwrap());
        assert!((a - b).abs() <= 1e-9 * a.abs().max(1.0), "ssi {a} vs {b}");
        // Open loop at 3600 N·m and 1 rad/s set-point: the field friction sticks.
        assert_eq!(l.two_inertia, Verdict::StickSlip, "{l:?}");
    }
    let md = string_compare_md(&rep);
    assert!(md.contains("## x vs string-x"), "{md}");
    assert!(md.contains("0 of 2 verdicts change"), "{md}");
    assert!(md.lines().filter(|l| l.starts_with("| ")).all(|l| !l.contains("**changed**")), "{md}");
    assert!(!md.contains("## y vs"), "an unpaired scenario gets no table");
    // The matched-top table: one row, the string scenario, by hand: Z = J_p·sqrt(G·rho),
    // f_b'(1) = −γ(T_s − T_c)e^{−γ·1} with T = mu·Wob·R_b (exponential law (9)), c_b = 20.
    let jp = std::f64::consts::PI / 32.0 * (OD.powi(4) - ID.powi(4));
    let z = jp * (G * RHO).sqrt();
    let slope = -0.9 * (0.8 - 0.5) * 50000.0 * 0.108 * (-0.9f64).exp();
    let row = md.lines().find(|l| l.starts_with("| string-x |")).expect("matched-top row");
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    assert_eq!(cells[6], format!("{:+.1}", z + 20.0 + slope), "{row}");
    assert_eq!(cells[7], "none", "open loop sticks: {row}");
    assert!(z + 20.0 + slope < 0.0, "1 rad/s on the field bit is below the matched-top margin");

    // Make the string run of `open` a suppressing one: the only changed line.
    let row = rep.rows.iter_mut().find(|r| r.scenario == "string-x" && r.controller == "open").unwrap();
    if let Outcome::Ok(s) = &mut row.outcome {
        let m = &mut s.metrics;
        m.bit_sticks = false;
        m.stick_fraction = 0.0;
        m.ssi = 0.0123;
        m.suppressed = true;
        m.tracking_error = Some(-0.004);
    } else {
        panic!("the string run did not finish: {:?}", row.outcome);
    }
    let cmp = compare(&rep);
    let changed: Vec<&str> = cmp[0].changed().map(|l| l.controller.as_str()).collect();
    assert_eq!(changed, ["open"]);
    let md = string_compare_md(&rep);
    let line = md.lines().find(|l| l.starts_with("| open |")).unwrap();
    let cells: Vec<&str> = line.split('|').map(str::trim).collect();
    // | controller | v 2-DOF | v string | ssi 2-DOF | ssi string | te 2-DOF | te string | changed |
    assert_eq!(cells[1], "open");
    assert_eq!(cells[2], "stick-slip");
    assert_eq!(cells[3], "suppressed");
    assert_eq!(cells[5], "0.0123");
    assert_eq!(cells[7], "-0.400");
    assert_eq!(cells[8], "**changed**");
    let base = md.lines().find(|l| l.starts_with("| baseline |")).unwrap();
    assert!(!base.contains("changed"), "{base}");
    assert!(md.contains("1 of 2 verdicts change"), "{md}");
    assert!(md.contains("| stick-slip | suppressed | 1 |"), "{md}");
    assert!(md.contains("open (stick-slip → suppressed)"), "{md}");

    // The file the bench writes is this Markdown.
    let out = dir.join("out");
    let path = string_compare::write_string_compare(&rep, &out).unwrap();
    assert_eq!(path, out.join(STRING_COMPARE_NAME));
    assert_eq!(std::fs::read_to_string(&path).unwrap(), md);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn write_outputs_lists_the_comparison() {
    let dir = temp_dir("outputs");
    let rep = matrix(&dir);
    let out = dir.join("written");
    let files = bench::write_outputs(&rep, &out).unwrap();
    let p = out.join(STRING_COMPARE_NAME);
    assert!(files.contains(&p), "{files:?}");
    assert_eq!(std::fs::read_to_string(&p).unwrap(), string_compare_md(&rep));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Vertical vs deviated: the unpaired 2-DOF scenario `y` (the same plant as `x`, hence as the
/// one-element `string-x`) renamed `string-x-deviated` pairs with `string-x`; equal plants
/// keep every verdict ("same"); an edited deviated row is the only "changed" line.
#[test]
fn deviated_pairs_get_a_vertical_vs_deviated_table() {
    let dir = temp_dir("deviated");
    let mut rep = matrix(&dir);
    assert!(deviated_pairs(&rep).is_empty());
    assert!(!string_compare_md(&rep).contains("Vertical vs deviated"));
    let rename = |s: &mut String| {
        if s == "y" {
            *s = "string-x-deviated".into();
        }
    };
    rep.scenarios.iter_mut().for_each(rename);
    rep.rows.iter_mut().for_each(|r| rename(&mut r.scenario));
    assert_eq!(deviated_pairs(&rep), vec![("string-x".to_string(), "string-x-deviated".to_string())]);
    let cmp = compare_deviated(&rep);
    assert_eq!(cmp.len(), 1);
    assert!(cmp[0].lines.iter().all(|l| !l.changed()), "{:?}", cmp[0].lines);
    let md = string_compare_md(&rep);
    assert!(md.contains("## Vertical vs deviated"), "{md}");
    assert!(md.contains("### string-x vs string-x-deviated"), "{md}");
    assert!(md.contains("0 of 2 verdicts change from the vertical to the deviated well (1 pairs)."), "{md}");
    let row = rep.rows.iter_mut().find(|r| r.scenario == "string-x-deviated" && r.controller == "open").unwrap();
    if let Outcome::Ok(s) = &mut row.outcome {
        s.metrics.bit_sticks = false;
        s.metrics.stick_fraction = 0.0;
        s.metrics.ssi = 0.05;
        s.metrics.suppressed = true;
    } else {
        panic!("the run did not finish: {:?}", row.outcome);
    }
    let md = string_compare_md(&rep);
    let sec = &md[md.find("## Vertical vs deviated").unwrap()..];
    let line = sec.lines().find(|l| l.starts_with("| open |")).unwrap();
    let cells: Vec<&str> = line.split('|').map(str::trim).collect();
    assert_eq!((cells[2], cells[3], cells[8]), ("stick-slip", "suppressed", "**changed**"), "{line}");
    assert!(sec.contains("1 of 2 verdicts change from the vertical"), "{sec}");
    let _ = std::fs::remove_dir_all(&dir);
}
