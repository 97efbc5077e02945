//! The command-line contract: exit codes, messages naming file and key, outputs.

mod common;

use std::path::Path;

use common::{bin, repo, tmpdir};

const GOOD: &str = common::lab!("name = \"cli\"\n[sim]\nduration = 20.0\nsample_time = 0.1\nwindow = [10.0, 20.0]\n");

#[test]
fn run_json_and_out() {
    let out = bin().args(["run", repo("scenarios/paper-fig3-u7.4.toml").to_str().unwrap(), "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["scenario"], "paper-fig3-u7.4");
    assert!(j["bit_sticks"].as_bool().unwrap() && j["speed_ratio"].is_null());
    let d = tmpdir("out");
    let st = bin()
        .args(["run", repo("scenarios/paper-fig3-u7.4.toml").to_str().unwrap(), "--out", d.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(st.status.success());
    let names: Vec<String> =
        std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().to_string()).collect();
    assert!(names.iter().any(|n| n.ends_with(".csv")) && names.iter().any(|n| n.ends_with(".json")), "{names:?}");
    let csv = std::fs::read_to_string(d.join(names.iter().find(|n| n.ends_with(".csv")).unwrap())).unwrap();
    assert!(csv.starts_with("t,phi_r,w_r,phi_b,w_b,u,string_torque,mode_r,mode_b"));
}

/// Each bad input gives exit code 2, a message naming the file and the key, and no
/// output file.
#[test]
fn bad_input_exit_code_2_names_file_and_key_and_writes_nothing() {
    let cases: &[(&str, &str, &str)] = &[
        ("unknown key", "J_r = 0.518", "J_rx = 0.518"),
        ("missing key", "J_b = 0.0318\n", ""),
        ("wrong type", "k = 0.073", "k = \"stiff\""),
        ("non-finite", "c_b = 0.03", "c_b = nan"),
        ("J <= 0", "J_r = 0.518", "J_r = -1.0"),
        ("k <= 0", "k = 0.073", "k = 0.0"),
        ("T_c > T_s", "T_c = 0.05", "T_c = 0.5"),
        ("mu outside (0,1)", "mu_s = 0.8", "mu_s = 1.3"),
        ("window outside run", "window = [10.0, 20.0]", "window = [10.0, 25.0]"),
        ("sample_time <= 0", "sample_time = 0.1", "sample_time = 0.0"),
    ];
    let keys = ["J_rx", "J_b", "plant.k", "c_b", "J_r", "plant.k", "T_c", "mu_s", "window", "sample_time"];
    for ((label, from, to), key) in cases.iter().zip(keys) {
        let d = tmpdir("bad");
        let file = d.join("bad.toml");
        assert!(GOOD.contains(from), "{label}");
        std::fs::write(&file, GOOD.replacen(from, to, 1)).unwrap();
        let outdir = d.join("out");
        let out =
            bin().args(["run", file.to_str().unwrap(), "--out", outdir.to_str().unwrap(), "--json"]).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{label}: {err}");
        assert!(err.contains("bad.toml"), "{label}: message must name the file: {err}");
        assert!(err.contains(key), "{label}: message must name `{key}`: {err}");
        assert!(out.stdout.is_empty(), "{label}");
        assert!(
            !outdir.exists() || std::fs::read_dir(&outdir).unwrap().next().is_none(),
            "{label}: output left behind"
        );
        assert!(!err.contains("panicked"), "{label}");
    }
}

#[test]
fn bad_set_and_usage_give_exit_code_2() {
    let s = repo("scenarios/paper-fig3-u7.4.toml");
    let out = bin().args(["run", s.to_str().unwrap(), "--set", "friction.bit.mu_s=1.5"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("friction.bit.mu_s"));
    let out = bin().args(["run", s.to_str().unwrap(), "--set", "plant.nonsense=1"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nonsense"));
    let out = bin().args(["run"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = bin().args(["run", "/nonexistent/file.toml"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/file.toml"));
}

#[test]
fn equilibrium_prints_the_corrected_equilibrium_and_verdict() {
    let out = bin().args(["equilibrium", repo("scenarios/paper-fig3-u8.3.toml").to_str().unwrap()]).output().unwrap();
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    // Ω = 3.25/0.21 = 15.476190 rad/s, stable (Coulomb friction).
    assert!(s.contains("15.4761"), "{s}");
    // The whole verdict line (`contains("stable")` would accept "unstable" too): with
    // Coulomb friction d_r = d_b = 0 and (17) holds (a1 a2 - a3 > 0), both tests agree.
    assert_eq!(verdicts(&s), ["stable (Routh-Hurwitz: stable, eigenvalues: stable)"], "{s}");
    // Exponential law (9) at both ends: at the low-speed equilibrium the friction slope
    // -gamma (T_s - T_c) e^(-gamma Omega) (-0.84 and -1.27 N·m·s/rad) outweighs c_r and
    // c_b, so a1 < 0: unstable; at 12 rad/s the slope is ~1e-5: stable.
    let out = bin().args(["equilibrium", repo("scenarios/lab-exp-speed12.toml").to_str().unwrap()]).output().unwrap();
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        verdicts(&s),
        [
            "unstable (Routh-Hurwitz: unstable, eigenvalues: unstable)",
            "stable (Routh-Hurwitz: stable, eigenvalues: stable)"
        ],
        "{s}"
    );
}

/// The `verdict = ...` values of `stickslip equilibrium`'s output, one per equilibrium.
fn verdicts(out: &str) -> Vec<&str> {
    out.lines()
        .filter_map(|l| l.trim().strip_prefix("verdict"))
        .map(|v| v.trim_start_matches([' ', '=']).trim())
        .collect()
}

#[test]
fn bad_grid_specifications_give_exit_code_2_naming_the_problem() {
    let s = repo("scenarios/paper-fig3-u7.4.toml");
    let d = tmpdir("grid");
    let out = d.join("g.csv");
    for (grid, needle) in [
        ("controller.u=7:8:0", "N"),
        ("controller.u=8:7:5", "START"),
        ("plant.nonsense=1:2:3", "nonsense"),
        ("name=1:2:3", "name"),
        ("controller.u=a:b:3", "a"),
    ] {
        let o = bin()
            .args(["sweep", s.to_str().unwrap(), "--grid", grid, "--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{grid}: {err}");
        assert!(err.contains(needle), "{grid}: {err}");
        assert!(!out.exists(), "{grid}: output written");
    }
}

#[test]
fn sweep_shards_merge_to_the_unsharded_file() {
    let s = repo("scenarios/paper-fig3-u7.4.toml");
    let d = tmpdir("shards");
    let sweep = |extra: &[&str], out: &Path| {
        let mut args =
            vec!["sweep", s.to_str().unwrap(), "--grid", "controller.u=7.3:8.3:4", "--grid", "operation.wob=90:110:2"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        let o = bin().args(&args).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    sweep(&["--jobs", "1"], &d.join("all.csv"));
    sweep(&["--shard", "0/3"], &d.join("p0.csv"));
    sweep(&["--shard", "1/3"], &d.join("p1.csv"));
    sweep(&["--shard", "2/3"], &d.join("p2.csv"));
    let o = bin()
        .args([
            "merge",
            d.join("p2.csv").to_str().unwrap(),
            d.join("p0.csv").to_str().unwrap(),
            d.join("p1.csv").to_str().unwrap(),
        ])
        .args(["--out", d.join("merged.csv").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(d.join("all.csv")).unwrap(), std::fs::read(d.join("merged.csv")).unwrap());
    // A missing shard is an error, not a silently short file.
    let o = bin()
        .args([
            "merge",
            d.join("p0.csv").to_str().unwrap(),
            d.join("p1.csv").to_str().unwrap(),
            "--out",
            d.join("bad.csv").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_ne!(o.status.code(), Some(0));
    assert!(!d.join("bad.csv").exists());
}

#[test]
fn stability_command_writes_csv_and_svg() {
    let d = tmpdir("stab");
    let o = bin()
        .args([
            "stability",
            repo("scenarios/field-exp-speed3.toml").to_str().unwrap(),
            "--omega",
            "0.1:6:30",
            "--wob",
            "0:80000:30",
        ])
        .args(["--out", d.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(d.join("stability.csv")).unwrap();
    assert!(csv.starts_with("omega,wob,stable,a1,a2,a3,max_real_eigenvalue\n"));
    assert_eq!(csv.lines().count(), 1 + 900);
    assert!(csv.contains(",true,") && csv.contains(",false,"), "both regions present");
    let o = bin()
        .args([
            "stability",
            repo("scenarios/field-exp-speed3.toml").to_str().unwrap(),
            "--omega",
            "1:0:3",
            "--wob",
            "0:1:2",
            "--out",
            d.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}
