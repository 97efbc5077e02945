//! Progress and the run figure (issue 21, item 10): with stderr a pipe, `sweep` prints
//! plain progress lines ending at 100%; `run --out` writes an SVG with the speed, torque
//! and mode panels beside the CSV and JSON.

use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stickslip"))
}

fn scenario(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(name).display().to_string()
}

#[test]
fn progress_lines_in_a_pipe_and_a_run_figure() {
    let dir = std::env::temp_dir().join(format!("stickslip-progress-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let o = bin()
        .args(["sweep", &scenario("paper-fig3-u7.4.toml"), "--grid", "controller.u=7.2:8.4:4", "--grid"])
        .args(["operation.wob=60:140:5", "--jobs", "1", "--out"])
        .arg(dir.join("map.csv"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.lines().any(|l| l == "sweep: 20 runs"), "{err}");
    // One line per 10% at least (20 jobs: every second one), the last at 100% without ETA.
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("sweep: ") && l.contains('%')).collect();
    assert!(lines.len() >= 10, "{err}");
    assert!(lines.iter().any(|l| l.contains(", ETA ")), "{err}");
    assert!(lines.last().unwrap().starts_with("sweep: 20/20 (100%)"), "{err}");
    assert!(!lines.last().unwrap().contains("ETA"), "{err}");

    let out = dir.join("run");
    let o = bin().args(["run", &scenario("paper-fig4-1.toml"), "--out"]).arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let svg = std::fs::read_to_string(out.join("paper-fig4-1__open-loop.svg")).unwrap();
    assert!(svg.starts_with("<svg"), "{}", &svg[..100.min(svg.len())]);
    for label in ["speed (rad/s)", "torque (N·m)", "mode (1 fwd, 0 stuck, −1 back)", "bit w_b", "string torque"] {
        assert!(svg.contains(label), "no `{label}` in the run figure");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
