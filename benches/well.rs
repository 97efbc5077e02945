//! Speed of the wellbore-friction solver (issue 18), in **CPU time of the benchmark
//! thread**: `cargo bench --bench well`.
//!
//! The case: scenarios/well-a-startup-60rpm.toml, a 60 s off-bottom start-up of Well A
//! (Aarsnes & Shor 2018) at the default N = 1000 elements under the field PI, the whole
//! `engine::run` (setup, loop, trace without node speeds). Median of 5 runs. Then, in the
//! same run, the independent numpy reference of the paper's scheme
//! (tools/reference/aarsnes_shor.py, at the same resolution: `--cells N`, its own thread
//! CPU time of the time loop), when a Python with numpy is found (`STICKSLIP_PY`, else
//! target/py-venv/bin/python, else python3), and the ratio reference / ours. Both use
//! the largest stable step that divides the 0.01 s sample time (ours from the exact
//! omega_max of the lumped chain, the reference from CFL 0.99 on its cells).
//! `STICKSLIP_WELL_N=500,1000` benchmarks other element counts (both sides).

use std::path::Path;
use std::process::Command;

use stickslip::engine;
use stickslip::input::ScenarioSpec;
use stickslip::sim::closed_loop::cpu_time::thread_cpu_seconds;
use stickslip::sim::LoopOptions;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let file = root.join("scenarios/well-a-startup-60rpm.toml");
    let counts: Vec<Option<usize>> = match std::env::var("STICKSLIP_WELL_N") {
        Ok(v) => v.split(',').map(|x| Some(x.trim().parse().expect("STICKSLIP_WELL_N: element counts"))).collect(),
        Err(_) => vec![None],
    };
    for count in counts {
        let sets: Vec<String> = count.map(|n| format!("string.elements={n}")).into_iter().collect();
        bench_one(root, &file, &sets);
    }
}

fn bench_one(root: &Path, file: &Path, sets: &[String]) {
    let spec = ScenarioSpec::load(file, sets).expect("scenario");
    let opts = LoopOptions { record_nodes: false, ..LoopOptions::default() };
    let mut times = Vec::new();
    let mut steps = 0;
    for _ in 0..5 {
        let t0 = thread_cpu_seconds();
        let fin = engine::run(&spec, None, &opts).expect("run");
        times.push(thread_cpu_seconds() - t0);
        steps = fin.output.stats.steps;
    }
    times.sort_by(f64::total_cmp);
    let ours = times[2];
    let n = spec.string.as_ref().map_or(0, |s| s.elements);
    let per_node = ours / (steps as f64 * (n + 1) as f64) * 1e9;
    println!(
        "well-a-startup-60rpm, N = {n}, 60 s simulated, {steps} steps: median thread CPU {ours:.3} s \
         (5 runs; {per_node:.2} ns per node and step)"
    );
    let py = std::env::var("STICKSLIP_PY").ok().unwrap_or_else(|| {
        let venv = root.join("target/py-venv/bin/python");
        if venv.exists() {
            venv.display().to_string()
        } else {
            "python3".into()
        }
    });
    let out = Command::new(&py)
        .arg(root.join("tools/reference/aarsnes_shor.py"))
        .arg(file)
        .args(["--cells", &n.to_string()])
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let text = String::from_utf8_lossy(&o.stdout);
            let v: serde_json::Value = serde_json::from_str(text.trim()).expect("reference JSON");
            let reference = v["cpu_seconds"].as_f64().unwrap_or(f64::NAN);
            println!(
                "reference (numpy, paper's upwind scheme, {} cells, {} steps): thread CPU {reference:.3} s; \
                 ratio {:.1}x",
                v["cells"],
                v["steps"],
                reference / ours
            );
        }
        _ => println!("reference skipped: no Python with numpy at `{py}` (set STICKSLIP_PY)"),
    }
}
