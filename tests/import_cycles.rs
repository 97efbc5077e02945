//! No import circle between the modules of src/ (`tools/check-import-cycles.py`), and
//! the checker itself finds a circle where there is one and none in the facade pattern
//! (a `mod.rs` that re-exports a child that uses the parent's items).

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn check(src: &Path) -> Output {
    Command::new("python3")
        .arg(common::repo("tools/check-import-cycles.py"))
        .arg(src)
        .output()
        .expect("python3 runs tools/check-import-cycles.py")
}

fn write(root: &Path, files: &[(&str, &str)]) {
    for (path, text) in files {
        let p = root.join(path);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }
}

#[test]
fn src_has_no_import_circle() {
    let out = check(&common::repo("src"));
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.starts_with("no import circle among"), "{text}");
}

#[test]
fn checker_finds_circles_and_allows_the_facade() {
    let dir = common::tmpdir("import-cycles");
    // Layers: error -> control (inline path) and control/pid -> error (a use tree).
    let bad = dir.join("bad");
    write(
        &bad,
        &[
            ("lib.rs", "pub mod control;\npub mod error;\n"),
            ("error.rs", "pub enum E { C(crate::control::ControlError) }\n"),
            ("control/mod.rs", "mod pid;\npub use pid::Pid;\npub struct ControlError;\n"),
            ("control/pid.rs", "use crate::{error::{self, E}, control::ControlError};\npub struct Pid;\n"),
            // siblings through super:: and a re-export of the parent
            ("sim/mod.rs", "mod a;\nmod b;\npub use b::B;\n"),
            ("sim/a.rs", "use super::B; // comment: crate::error::E\npub struct A;\n"),
            ("sim/b.rs", "pub struct B(super::a::A);\nconst S: &str = \"crate::control::X\";\n"),
        ],
    );
    let out = check(&bad);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("circle in src/: control -> error -> control"), "{text}");
    assert!(text.contains("circle in src/sim/: a -> b -> a"), "{text}");
    assert!(text.contains("2 import circle(s)"), "{text}");

    // The facade: the parent re-exports its child, the child uses the parent's trait;
    // an inline `mod tests { use super::*; }` stays in its file; comments and strings
    // name nothing.
    let good = dir.join("good");
    write(
        &good,
        &[
            ("lib.rs", "pub mod control;\npub mod error;\n"),
            ("error.rs", "pub struct ParamError; // crate::control::X\n"),
            ("control/mod.rs", "mod pid;\npub use pid::Pid;\npub trait Controller {}\n"),
            (
                "control/pid.rs",
                "use super::Controller;\nuse crate::error::ParamError;\npub struct Pid;\n\
                 #[cfg(test)]\nmod tests { use super::*; }\n",
            ),
        ],
    );
    let out = check(&good);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{text}{}", String::from_utf8_lossy(&out.stderr));
    let _ = std::fs::remove_dir_all(&dir);
}
