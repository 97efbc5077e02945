//! Parameter sweeps (`stickslip::analysis::sweep`): grid order, determinism across
//! thread counts, shards merged byte-identically, controller-file keys, bad grid specs.

use std::path::{Path, PathBuf};

mod common;

use stickslip::analysis::sweep::{grid_len, heat_map_from_csv, SweepOptions};
use stickslip::analysis::{merge, parse_grid, parse_shard, shard_from_lookup, sweep, AnalysisError, GridAxis, Shard};
use stickslip::engine::Silent;

/// Laboratory plant (10), Coulomb friction (5), open loop, 20 s (short runs).
const LAB: &str = common::lab!(
    "name = \"lab-short\"\ndescription = \"laboratory plant, Coulomb friction, open loop, 20 s\"\n\
     [sim]\nduration = 20.0\nsample_time = 0.01\nwindow = [10.0, 20.0]\nsolver = \"event\"\n"
);

struct Tmp(PathBuf);
impl Tmp {
    fn new(tag: &str) -> Tmp {
        let d = std::env::temp_dir().join(format!("stickslip-sweep-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        Tmp(d)
    }
    fn file(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
}
impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn grids(specs: &[&str]) -> Vec<GridAxis> {
    specs.iter().map(|s| parse_grid(s).unwrap()).collect()
}

fn col(csv: &str, name: &str) -> Vec<String> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let c = header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name} in {header:?}"));
    lines.map(|l| l.split(',').nth(c).unwrap().to_string()).collect()
}

#[test]
fn grid_order_columns_and_metrics() {
    let t = Tmp::new("order");
    let base = t.file("lab.toml", LAB);
    let axes = grids(&["controller.u=7.0:9.0:3", "operation.wob=90:110:2"]);
    let table = sweep(&base, &axes, None, &SweepOptions { shard: None, jobs: Some(2) }, &Silent).unwrap();
    assert_eq!(table.rows.len(), 6);
    assert_eq!(table.failed(), 0);
    let csv = table.to_csv();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("point,controller.u,operation.wob,status,scenario,controller,"), "{header}");
    assert!(header.ends_with(",error"));
    for m in [
        "ssi",
        "speed_ratio",
        "bit_sticks",
        "stick_fraction",
        "energy",
        "energy_per_rad",
        "bit_speed_max",
        "torque_rms",
        "mode_switches",
        "steps",
        "events",
        "fallbacks",
    ] {
        assert!(header.split(',').any(|h| h == m), "metric {m} missing from {header}");
    }
    for m in stickslip::engine::columns::timing_names() {
        assert!(!header.split(',').any(|h| h == m), "timing column {m} must be omitted");
    }
    // First key slowest.
    assert_eq!(col(&csv, "point"), ["0", "1", "2", "3", "4", "5"]);
    assert_eq!(col(&csv, "controller.u"), ["7.0", "7.0", "8.0", "8.0", "9.0", "9.0"]);
    assert_eq!(col(&csv, "operation.wob"), ["90.0", "110.0", "90.0", "110.0", "90.0", "110.0"]);
    assert!(col(&csv, "status").iter().all(|s| s == "ok"));
    // The runs really used the grid values: torque_rms = u in open loop.
    for (u, rms) in col(&csv, "controller.u").iter().zip(col(&csv, "torque_rms")) {
        let (u, rms): (f64, f64) = (u.parse().unwrap(), rms.parse().unwrap());
        assert!((u - rms).abs() < 1e-9, "{u} vs {rms}");
    }
    // Heat map of ssi (and of a boolean metric); an unknown metric is an input error.
    let svg = table.heat_map_svg("ssi").unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("<rect"));
    assert!(table.heat_map_svg("bit_sticks").is_ok());
    let e = table.heat_map_svg("nope").unwrap_err();
    assert!(e.to_string().contains("nope") && e.to_string().contains("ssi"), "{e}");
    // write(): CSV + SVG next to it.
    let out = t.0.join("out").join("sweep.csv");
    let paths = table.write(&out, Some("ssi")).unwrap();
    assert_eq!(std::fs::read_to_string(&paths[0]).unwrap(), csv);
    assert_eq!(paths[1], out.with_extension("svg"));
}

#[test]
fn identical_for_one_and_two_threads_and_merged_shards_are_byte_identical() {
    let t = Tmp::new("det");
    let base = t.file("lab.toml", LAB);
    let axes = grids(&["controller.u=7.2:8.4:4", "friction.bit.mu_s=0.7:0.9:3"]);
    assert_eq!(grid_len(&axes), 12);
    let one = sweep(&base, &axes, None, &SweepOptions { shard: None, jobs: Some(1) }, &Silent).unwrap().to_csv();
    let two = sweep(&base, &axes, None, &SweepOptions { shard: None, jobs: Some(2) }, &Silent).unwrap().to_csv();
    assert_eq!(one, two, "thread count changed the output");
    let dflt = sweep(&base, &axes, None, &SweepOptions { shard: None, jobs: None }, &Silent).unwrap().to_csv();
    assert_eq!(one, dflt);

    // Three shards, written to files, merged in a scrambled order.
    let mut parts = Vec::new();
    for k in [2, 0, 1] {
        let table =
            sweep(&base, &axes, None, &SweepOptions { shard: Some(Shard::new(k, 3).unwrap()), jobs: Some(2) }, &Silent)
                .unwrap();
        assert_eq!(table.rows.len(), 4);
        assert!(table.rows.iter().all(|r| r.point % 3 == k));
        let p = t.0.join(format!("part{k}.csv"));
        table.write(&p, None).unwrap();
        parts.push(p);
    }
    let merged = merge(&parts).unwrap();
    assert_eq!(merged, one, "merged shards differ from the single run");

    // Missing shard, duplicated shard, foreign header: errors naming the problem.
    let e = merge(&parts[..2]).unwrap_err();
    assert!(matches!(e, AnalysisError::Input(_)) && e.to_string().contains("missing"), "{e}");
    let dup = vec![parts[0].clone(), parts[1].clone(), parts[2].clone(), parts[0].clone()];
    let e = merge(&dup).unwrap_err();
    assert!(e.to_string().contains("twice"), "{e}");
    let other =
        sweep(&base, &grids(&["controller.u=7.2:8.4:4"]), None, &SweepOptions { shard: None, jobs: Some(2) }, &Silent)
            .unwrap();
    let p = t.0.join("other.csv");
    other.write(&p, None).unwrap();
    let e = merge(&[parts[0].clone(), p]).unwrap_err();
    assert!(e.to_string().contains("header differs"), "{e}");
    // Trailing points missing (last shard truncated): caught by the grid size.
    let full = t.file("trunc.csv", &one.lines().take(12).map(|l| format!("{l}\n")).collect::<String>());
    let e = merge(&[full]).unwrap_err();
    assert!(e.to_string().contains("grid has 12"), "{e}");
}

#[test]
fn controller_file_keys() {
    let t = Tmp::new("ctrl");
    let base = t.file("lab.toml", LAB);
    let ctrl = t.file("my-open-loop.toml", "kind = \"open-loop\"\nu = 1.0\n");
    let axes = grids(&["controller.u=7.5:8.5:2"]);
    let table = sweep(&base, &axes, Some(&ctrl), &SweepOptions { shard: None, jobs: Some(2) }, &Silent).unwrap();
    let csv = table.to_csv();
    assert_eq!(col(&csv, "controller"), ["my-open-loop", "my-open-loop"]);
    for (u, rms) in col(&csv, "controller.u").iter().zip(col(&csv, "torque_rms")) {
        assert!((u.parse::<f64>().unwrap() - rms.parse::<f64>().unwrap()).abs() < 1e-9);
    }
    // Unknown controller field: input error naming the key.
    let e = sweep(
        &base,
        &grids(&["controller.gain=1:2:2"]),
        Some(&ctrl),
        &SweepOptions { shard: None, jobs: Some(1) },
        &Silent,
    )
    .unwrap_err();
    assert_eq!(e.exit_code(), 2, "{e}");
    assert!(e.to_string().contains("gain"), "{e}");
}

#[test]
fn bad_grid_specifications_are_input_errors() {
    for (arg, needle) in [
        ("operation.wob=50:150:0", "N = 0"),
        ("operation.wob=150:50:3", "START"),
        ("operation.wob=a:150:3", "not a number"),
        ("operation.wob=50:150:x", "N `x`"),
        ("operation.wob=50:150", "START:STOP:N"),
        ("operation.wob", "KEY=START:STOP:N"),
        ("=1:2:3", "dotted key"),
        ("operation.wob=50:50:3", "N = 1"),
    ] {
        let e = parse_grid(arg).unwrap_err();
        println!("{arg}: {e}");
        assert!(e.to_string().contains(needle), "{arg}: {e}");
        assert_eq!(e.file, "--grid");
    }
    assert_eq!(parse_grid("operation.wob=80:200:1").unwrap().values(), vec![80.0]);

    let t = Tmp::new("bad");
    let base = t.file("lab.toml", LAB);
    let run = |g: &str| {
        let e = sweep(&base, &grids(&[g]), None, &SweepOptions { shard: None, jobs: Some(1) }, &Silent).unwrap_err();
        println!("{g}: {e}");
        e
    };
    // Unknown key.
    let e = run("plant.J_x=1:2:2");
    assert_eq!(e.exit_code(), 2);
    assert!(e.to_string().contains("J_x"), "{e}");
    // A key whose value is not numeric.
    let e = run("sim.solver=1:2:2");
    assert_eq!(e.exit_code(), 2);
    assert!(e.to_string().contains("sim.solver"), "{e}");
    // A value outside the allowed range at a grid corner: nothing runs.
    let e = run("friction.bit.mu_s=0.6:1.2:4");
    assert_eq!(e.exit_code(), 2);
    assert!(e.to_string().contains("friction.bit.mu_s") && e.to_string().contains("--grid"), "{e}");
    // The same key twice.
    let e = sweep(
        &base,
        &grids(&["operation.wob=1:2:2", "operation.wob=3:4:2"]),
        None,
        &SweepOptions { shard: None, jobs: Some(1) },
        &Silent,
    )
    .unwrap_err();
    assert!(e.to_string().contains("twice"), "{e}");
    // No axis.
    assert!(sweep(&base, &[], None, &SweepOptions { shard: None, jobs: Some(1) }, &Silent).is_err());
    // Missing scenario file.
    let e = sweep(
        Path::new("/nonexistent/x.toml"),
        &grids(&["operation.wob=1:2:2"]),
        None,
        &SweepOptions { shard: None, jobs: Some(1) },
        &Silent,
    )
    .unwrap_err();
    assert_eq!(e.exit_code(), 2);
}

#[test]
fn heat_map_draws_the_analytic_boundary_for_wob_and_speed() {
    // A Remark-2-like scenario with exponential laws; the overlay needs only the spec.
    let text = concat!(
        "name = \"r2\"\n[sim]\nduration = 10\nsample_time = 0.01\n",
        common::field_tables!(),
        "[operation]\nwob = 10000\n[controller]\nkind = \"open-loop\"\nu = 1000\n"
    );
    let spec = stickslip::input::ScenarioSpec::from_toml_str(text, "r2.toml", &[]).unwrap();
    let mut csv = String::from("point,operation.speed_ref,operation.wob,status,scenario,ssi,error\n");
    let mut p = 0;
    for s in [0.5, 1.0, 2.0, 4.0] {
        for w in [0.0, 20000.0, 40000.0] {
            csv.push_str(&format!("{p},{s},{w},ok,r2,{},\n", s * w / 1e4));
            p += 1;
        }
    }
    let svg = heat_map_from_csv(&csv, "ssi", Some(&spec), Some("open-loop")).unwrap();
    // The overlay: a dashed curve with its legend entry.
    assert!(svg.contains("stroke-dasharray") && svg.contains("analytic boundary"), "boundary overlay expected");
    // Other keys: no overlay.
    let csv2 = csv.replace("operation.speed_ref", "plant.c_b");
    let svg2 = heat_map_from_csv(&csv2, "ssi", Some(&spec), Some("open-loop")).unwrap();
    assert!(!svg2.contains("stroke-dasharray") && !svg2.contains("analytic boundary"));
}

/// Benchmark, not a test: 100 x 100 open-loop runs of 100 s of the laboratory plant.
/// `cargo test --release --test sweep -- --ignored --nocapture`
#[test]
#[ignore]
fn speed_of_a_100_by_100_sweep() {
    let t = Tmp::new("speed");
    let text =
        LAB.replace("duration = 20.0", "duration = 100.0").replace("window = [10.0, 20.0]", "window = [50.0, 100.0]");
    let base = t.file("lab100.toml", &text);
    let axes = grids(&["controller.u=6.0:10.0:100", "operation.wob=50:150:100"]);
    let t0 = std::time::Instant::now();
    let table = sweep(&base, &axes, None, &SweepOptions { shard: None, jobs: None }, &Silent).unwrap();
    let dt = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    let csv = table.to_csv();
    let svg = table.heat_map_svg("ssi").unwrap();
    println!(
        "100 x 100 sweep of 100-s runs: {dt:.2} s wall ({} failed), CSV + SVG {:.3} s ({} kB, {} kB), {} threads",
        table.failed(),
        t1.elapsed().as_secs_f64(),
        csv.len() / 1000,
        svg.len() / 1000,
        rayon::current_num_threads()
    );
}

/// Benchmark, not a test: cost of building one point's scenario from text + overrides.
#[test]
#[ignore]
fn speed_of_building_points() {
    let t0 = std::time::Instant::now();
    for i in 0..10_000 {
        let o = vec![format!("controller.u={}", 6.0 + i as f64 * 1e-4), "operation.wob=100".to_string()];
        stickslip::input::ScenarioSpec::from_toml_str(LAB, "lab.toml", &o).unwrap();
    }
    println!("10^4 scenario builds: {:.3} s (one thread)", t0.elapsed().as_secs_f64());
}

#[test]
fn a_failed_run_is_a_row_not_an_abort() {
    // atol = 1e-300 makes the step size underflow (SimError) at the first point only.
    let t = Tmp::new("fail");
    let base = t.file("lab.toml", LAB);
    let axes = grids(&["sim.atol=1e-300:1e-8:2", "operation.wob=90:110:2"]);
    let table = sweep(&base, &axes, None, &SweepOptions { shard: None, jobs: Some(2) }, &Silent).unwrap();
    assert_eq!(table.failed(), 2, "{:?}", table.rows);
    let csv = table.to_csv();
    assert_eq!(col(&csv, "status"), ["failed", "failed", "ok", "ok"]);
    let err = col(&csv, "error");
    assert!(err[0].contains("underflow") && err[2].is_empty(), "{err:?}");
    assert_eq!(col(&csv, "ssi")[0], "");
    // A shard whose every point failed still has the full header (template run).
    let s0 = sweep(
        &base,
        &grids(&["sim.atol=1e-300:1e-8:2"]),
        None,
        &SweepOptions { shard: Some(Shard::new(0, 2).unwrap()), jobs: Some(1) },
        &Silent,
    )
    .unwrap();
    let s1 = sweep(
        &base,
        &grids(&["sim.atol=1e-300:1e-8:2"]),
        None,
        &SweepOptions { shard: Some(Shard::new(1, 2).unwrap()), jobs: Some(1) },
        &Silent,
    )
    .unwrap();
    assert_eq!(s0.failed(), 1);
    assert_eq!(s0.header(), s1.header());
    let (p0, p1) = (t.0.join("p0.csv"), t.0.join("p1.csv"));
    s0.write(&p0, None).unwrap();
    s1.write(&p1, None).unwrap();
    let whole =
        sweep(&base, &grids(&["sim.atol=1e-300:1e-8:2"]), None, &SweepOptions { shard: None, jobs: Some(2) }, &Silent)
            .unwrap();
    assert_eq!(merge(&[p1, p0]).unwrap(), whole.to_csv());
}

// Grid axes and shards (moved from src/analysis/mod.rs).

#[test]
fn axis_values() {
    let a = GridAxis::new("x", 0.0, 1.0, 11, "t").unwrap();
    let v = a.values();
    assert_eq!(v.len(), 11);
    assert_eq!(v[0], 0.0);
    assert_eq!(v[10], 1.0);
    assert!((v[3] - 0.3).abs() < 1e-15);
    assert_eq!(GridAxis::new("x", 2.0, 5.0, 1, "t").unwrap().values(), vec![2.0]);
}

#[test]
fn shards() {
    assert_eq!(parse_shard("0/4").unwrap(), Shard { k: 0, n: 4 });
    assert!(parse_shard("4/4").is_err());
    assert!(parse_shard("1/0").is_err());
    assert!(parse_shard("a/2").is_err());
    let env = |pairs: &'static [(&'static str, &'static str)]| {
        move |k: &str| pairs.iter().find(|(a, _)| *a == k).map(|(_, v)| v.to_string())
    };
    assert_eq!(shard_from_lookup(env(&[])).unwrap(), None);
    assert_eq!(
        shard_from_lookup(env(&[("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_COUNT", "3")])).unwrap(),
        Some(Shard { k: 2, n: 3 })
    );
    assert_eq!(
        shard_from_lookup(env(&[("JOB_COMPLETION_INDEX", "1"), ("STICKSLIP_SHARD_COUNT", "5")])).unwrap(),
        Some(Shard { k: 1, n: 5 })
    );
    assert!(shard_from_lookup(env(&[("JOB_COMPLETION_INDEX", "5"), ("STICKSLIP_SHARD_COUNT", "5")])).is_err());
    assert_eq!(shard_from_lookup(env(&[("JOB_COMPLETION_INDEX", "1")])).unwrap(), None);
}
