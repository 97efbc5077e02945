//! Regression (issue 10): a diverging loop reported success. field-exp-speed3 with the
//! true J_r = 1900 and the controller told J_r = 2122 (a 10.5% inertia error), run with
//! the former soft-speed defaults (inertia compensation 0.9·J_r, unfiltered), exited 0
//! with a torque peak of 6.6e35 N·m. It must exit 1 naming the time and the quantity.
//! The scenario had no top-drive rating then (the shipped file now has one, which bounds
//! the torque), so the test removes it; `filter_time = 0` restores the unfiltered
//! inertia compensation of the old defaults.

use std::path::Path;
use std::process::Command;

/// Runs field-exp-speed3 with the true J_r = 1900, the controller told `nominal_j_r`,
/// and the former soft-speed defaults.
fn run_mismatch(nominal_j_r: &str, tag: &str) -> std::process::Output {
    let dir = std::env::temp_dir().join(format!("stickslip-issue10-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("soft-speed-old.toml");
    let old =
        "kind = \"soft-speed\"\nimpedance = 3.0\nfrequency = 1.0\ninertia_compensation = 0.9\nfilter_time = 0.0\n";
    std::fs::write(&f, old).unwrap();
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/field-exp-speed3.toml");
    let unrated: String = std::fs::read_to_string(shipped)
        .unwrap()
        .lines()
        .filter(|l| !["u_min", "u_max", "du_max"].iter().any(|k| l.trim_start().starts_with(k)))
        .map(|l| format!("{l}\n"))
        .collect();
    let s = dir.join("field-exp-speed3-unrated.toml");
    std::fs::write(&s, unrated).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_stickslip"))
        .args(["run", s.to_str().unwrap(), "--controller", f.to_str().unwrap(), "--json"])
        .args(["--set", "plant.J_r=1900", "--set", &format!("nominal.J_r={nominal_j_r}")])
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    o
}

#[test]
fn diverging_loop_fails_with_exit_1_naming_the_quantity() {
    let o = run_mismatch("2122", "a");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stdout {}\nstderr {err}", String::from_utf8_lossy(&o.stdout));
    assert!(o.stdout.is_empty(), "a failed run prints no result");
    assert!(err.contains("diverged at t = "), "{err}");
    assert!(err.contains("torque") || err.contains("speed"), "{err}");
}

#[test]
fn the_same_mismatch_with_the_true_inertia_known_does_not_diverge() {
    // Control: with nominal = true J_r the same controller runs to the end.
    let o = run_mismatch("1900", "b");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
