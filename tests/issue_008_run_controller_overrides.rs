//! Regression (issue 8): `run S --controller F --set controller.KEY=V` ignored the
//! override (exit 0, same result), and with a scenario whose own controller is another
//! kind the override was applied to that one ("unknown key for kind `open-loop`").
//! Now `controller.*` overrides apply to F, and a key F's kind lacks is an exit-2 error
//! naming F's kind.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_stickslip")).args(args).output().unwrap()
}

fn json_of(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn controller_override_changes_the_file_controller() {
    let s = repo("scenarios/lab-exp-speed12.toml");
    let f = repo("controllers/pid-soft.toml");
    let (s, f) = (s.to_str().unwrap(), f.to_str().unwrap());
    let base = json_of(&run(&[
        "run",
        s,
        "--controller",
        f,
        "--json",
        "--set",
        "sim.duration=40",
        "--set",
        "sim.window=[20,40]",
    ]));
    let over = json_of(&run(&[
        "run",
        s,
        "--controller",
        f,
        "--json",
        "--set",
        "sim.duration=40",
        "--set",
        "sim.window=[20,40]",
        "--set",
        "controller.bandwidth=5",
    ]));
    assert_eq!(base["controller"], "pid-soft");
    // The scenario override (duration) applies in both; the controller one changes the run.
    assert_ne!(base["bit_speed_mean"], over["bit_speed_mean"], "controller.bandwidth=5 was ignored");
    assert_ne!(base["ssi"], over["ssi"]);
}

#[test]
fn open_loop_file_override_applies_to_the_file() {
    // The first case of the issue: an open-loop controller FILE with controller.u set.
    let dir = std::env::temp_dir().join(format!("stickslip-issue8-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("my-open-loop.toml");
    std::fs::write(&f, "kind = \"open-loop\"\nu = 7.4\n").unwrap();
    let s = repo("scenarios/paper-fig3-u7.4.toml");
    let (s, f) = (s.to_str().unwrap(), f.to_str().unwrap());
    let ja = json_of(&run(&["run", s, "--controller", f, "--json"]));
    let jb = json_of(&run(&["run", s, "--controller", f, "--json", "--set", "controller.u=8.3"]));
    // u = 7.4 sticks (Fig. 3 (2)); u = 8.3 is above the upper critical input: no stick-slip.
    assert_eq!(ja["bit_sticks"], true);
    assert_eq!(jb["bit_sticks"], false);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_key_the_file_kind_lacks_is_an_input_error_naming_that_kind() {
    let s = repo("scenarios/lab-exp-speed12.toml");
    let f = repo("controllers/pid-soft.toml");
    let o = run(&["run", s.to_str().unwrap(), "--controller", f.to_str().unwrap(), "--set", "controller.u=5"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("controller.u") && err.contains("kind `pid`"), "{err}");
    assert!(!err.contains("open-loop"), "the override went to the scenario's own controller: {err}");
}
