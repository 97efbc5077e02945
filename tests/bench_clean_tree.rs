//! `bench` leaves committed reports alone when only timing changed (issue 21, item 2):
//! a second bench into the same directory keeps `benchmark.{json,csv,md}` byte for byte
//! (their update-time and wall-time fields would differ), writes the fresh timing to
//! `benchmark-timing.csv`, and rewrites the files as soon as a non-timing value changes.

use std::path::{Path, PathBuf};

use stickslip::report::bench::{bench, BenchConfig, TIMING_NAME};
use stickslip::report::timing::strip_timing;

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn second_bench_keeps_the_files_when_only_timing_changed() {
    let out = std::env::temp_dir().join(format!("stickslip-clean-tree-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let cfg = |controllers: &[&str]| BenchConfig {
        scenarios: vec![repo("scenarios/lab-exp-speed12.toml")],
        controllers: controllers.iter().map(|c| repo(c)).collect(),
        out: out.clone(),
        jobs: Some(1),
    };
    let names = ["benchmark.json", "benchmark.csv", "benchmark.md"];
    bench(&cfg(&["controllers/pid-soft.toml"])).unwrap();
    let first: Vec<String> = names.iter().map(|n| read(&out.join(n))).collect();
    let timing_first = read(&out.join(TIMING_NAME));
    assert!(timing_first.starts_with("scenario,controller,update_time_median_us"), "{timing_first}");
    // The timing file has the timing columns only: no metric.
    assert!(!timing_first.lines().next().unwrap().contains("ssi"));

    // Date the files back: a rewrite (a new file renamed over the old) would carry a new time.
    let old_time = std::time::SystemTime::UNIX_EPOCH + std::time::Duration::from_secs(1_000_000_000);
    for n in &names {
        std::fs::File::options().write(true).open(out.join(n)).unwrap().set_modified(old_time).unwrap();
    }
    let report = bench(&cfg(&["controllers/pid-soft.toml"])).unwrap();
    // The new run's rendering differs (at least in the wall times of the Markdown) ...
    let fresh_md = stickslip::report::bench::benchmark_md(&report);
    assert_eq!(strip_timing("md", &fresh_md), strip_timing("md", &first[2]));
    // ... but the files stay as they were.
    for (n, old) in names.iter().zip(&first) {
        let p = out.join(n);
        assert_eq!(&read(&p), old, "{n} rewritten although only timing changed");
        assert_eq!(std::fs::metadata(&p).unwrap().modified().unwrap(), old_time, "{n} rewritten");
    }
    assert!(out.join(TIMING_NAME).exists());

    // A non-timing change (one more controller) rewrites all three.
    bench(&cfg(&["controllers/pid-soft.toml", "controllers/pid-stiff.toml"])).unwrap();
    for (n, old) in names.iter().zip(&first) {
        let new = read(&out.join(n));
        assert_ne!(&new, old, "{n} kept although a row was added");
        assert!(new.contains("pid-stiff"), "{n}");
    }
    let _ = std::fs::remove_dir_all(&out);
}
