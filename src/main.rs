//! The `stickslip` command line. Parses, calls the library, prints. Exit codes:
//! 0 success, 2 bad input or usage, 1 a run that failed.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use stickslip::analysis::sweep::SweepOptions;
use stickslip::analysis::{self, AnalysisError, GridAxis};
use stickslip::control::NamedSpec;
use stickslip::engine::columns::Layout;
use stickslip::engine::{self, Job, Observer, RowView, RunStatus, StatusView};
use stickslip::error::{Error, InputError};
use stickslip::input::{load_controller_with, split_controller_overrides, ScenarioSpec};
use stickslip::plant::linear;
use stickslip::report::bench::{self, BenchConfig};
use stickslip::report::paper::{self, PaperConfig};
use stickslip::report::{self, write_atomic};
use stickslip::sim::LoopOptions;

#[derive(Parser)]
#[command(name = "stickslip", version, about = "Stick-slip controller workbench for a 2-DOF torsional drillstring")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Simulate one scenario and print its metrics.
    Run {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Use this controller file instead of the scenario's [controller].
        #[arg(long)]
        controller: Option<PathBuf>,
        /// Override a scenario key: --set friction.bit.mu_s=0.7 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Write the time-series CSV and the JSON summary into DIR.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Run every controller on every scenario; write benchmark.md/.csv/.json and SVG plots.
    Bench {
        /// Scenario files or directories (default: scenarios/).
        #[arg(long, num_args = 1..)]
        scenarios: Vec<PathBuf>,
        /// Controller files or directories (default: controllers/).
        #[arg(long, num_args = 1..)]
        controllers: Vec<PathBuf>,
        /// Output directory (default: reports/).
        #[arg(long, default_value = "reports")]
        out: PathBuf,
        /// Worker threads (default: one per core). Results do not depend on it.
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Routh-Hurwitz stability map (17) of model (11) over (Omega, Wob), cross-checked by eigenvalues.
    Stability {
        /// Scenario file (plant and friction laws).
        scenario: PathBuf,
        /// Equilibrium speed axis START:STOP:N, rad/s.
        #[arg(long)]
        omega: String,
        /// Weight-on-bit axis START:STOP:N, N.
        #[arg(long)]
        wob: String,
        /// Output directory for stability.csv and stability.svg.
        #[arg(long)]
        out: PathBuf,
    },
    /// Run a scenario over a grid of any keys; one CSV row per point.
    Sweep {
        /// Scenario file.
        scenario: PathBuf,
        /// KEY=START:STOP:N (repeatable; the first varies slowest).
        #[arg(long = "grid", required = true)]
        grid: Vec<String>,
        /// Controller file to use instead of the scenario's [controller].
        #[arg(long)]
        controller: Option<PathBuf>,
        /// Output CSV file (an SVG heat map is written beside it for two or more keys).
        #[arg(long)]
        out: PathBuf,
        /// Metric of the heat map (default: ssi).
        #[arg(long, default_value = "ssi")]
        metric: String,
        /// Run only shard K of N (0-based K): K/N. Also read from SLURM_ARRAY_TASK_ID / JOB_COMPLETION_INDEX.
        #[arg(long)]
        shard: Option<String>,
        /// Worker threads (default: one per core).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Join sweep shard CSVs into the unsharded CSV (byte-identical to a single run).
    Merge {
        /// Shard CSV files.
        #[arg(required = true)]
        parts: Vec<PathBuf>,
        /// Output CSV file.
        #[arg(long)]
        out: PathBuf,
    },
    /// Regenerate reports/: the benchmark, the paper reproduction (paper.md) and the Aarsnes & Shor
    /// (2018) reproduction on Well A (aarsnes-shor-2018.md).
    Report {
        /// Output directory (default: reports/).
        #[arg(long, default_value = "reports")]
        out: PathBuf,
        /// Only the paper reproduction (skip the benchmark).
        #[arg(long)]
        paper_only: bool,
    },
    /// Natural frequencies (Hz) and damping ratios of the linearised plant, rigid mode left out.
    Modes {
        /// Scenario file (two-inertia or string plant).
        scenario: PathBuf,
        /// Override a scenario key (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Print {"modes": [{"frequency_hz": .., "damping_ratio": ..}, ...]}.
        #[arg(long)]
        json: bool,
    },
    /// Top-drive impedance Z_top(jω) and reflection r = (Z_top − Z)/(Z_top + Z) under the
    /// sampled controller, 0.01-5 Hz, with the round trip |r_top·r_bit| at each mode.
    Impedance {
        /// Scenario file (string or two-inertia plant, with operation.speed_ref).
        scenario: PathBuf,
        /// Controller file (default: the scenario's [controller]).
        #[arg(long)]
        controller: Option<PathBuf>,
        /// Override a scenario key (repeatable; `controller.*` keys apply to --controller FILE).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Print {"frequency_hz": [...], "re_z_top": [...], "reflection": [...], "modes": [...]}.
        #[arg(long)]
        json: bool,
        /// Write SCENARIO__CONTROLLER.impedance.json and .svg into DIR.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
    },
    /// Export the scenario's plant (controller excluded) as an FMI 2.0 co-simulation FMU.
    Fmu {
        /// Scenario file (TOML); embedded in the FMU with its overrides.
        scenario: PathBuf,
        /// Override a scenario key (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Output file (.fmu), written atomically.
        #[arg(long)]
        out: PathBuf,
        /// Print {"fmu", "fmi_version", "model_identifier", "guid", "variables"} as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Print the slip equilibria (12)-(14) and the eigenvalues of (16) with the verdict.
    Equilibrium {
        /// Scenario file (TOML); the controller must be open-loop (its u is used).
        scenario: PathBuf,
        /// Override a scenario key (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Input u to analyse (default: the scenario's open-loop u).
        #[arg(long)]
        u: Option<f64>,
    },
}

/// Exit code of an error: 2 for bad input, 1 otherwise.
fn exit_code(e: &anyhow::Error) -> u8 {
    let input = e.is::<InputError>()
        || matches!(e.downcast_ref::<Error>(), Some(Error::Input(_)))
        || e.downcast_ref::<AnalysisError>().is_some_and(|a| a.exit_code() == 2);
    if input {
        2
    } else {
        1
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(exit_code(&e))
        }
    }
}

fn dispatch(cli: Cli) -> anyhow::Result<()> {
    match cli.cmd {
        Cmd::Run { scenario, controller, set, out, json } => {
            cmd_run(&scenario, controller.as_deref(), &set, out.as_deref(), json)
        }
        Cmd::Equilibrium { scenario, set, u } => cmd_equilibrium(&scenario, &set, u),
        Cmd::Modes { scenario, set, json } => cmd_modes(&scenario, &set, json),
        Cmd::Impedance { scenario, controller, set, json, out } => {
            cmd_impedance(&scenario, controller.as_deref(), &set, json, out.as_deref())
        }
        Cmd::Fmu { scenario, set, out, json } => cmd_fmu(&scenario, &set, &out, json),
        Cmd::Bench { scenarios, controllers, out, jobs } => cmd_bench(scenarios, controllers, out, jobs),
        Cmd::Stability { scenario, omega, wob, out } => cmd_stability(&scenario, &omega, &wob, &out),
        Cmd::Sweep { scenario, grid, controller, out, metric, shard, jobs } => {
            cmd_sweep(&scenario, &grid, controller.as_deref(), (&out, &metric), shard.as_deref(), jobs)
        }
        Cmd::Merge { parts, out } => cmd_merge(&parts, &out),
        Cmd::Report { out, paper_only } => cmd_report(&out, paper_only),
    }
}

fn cmd_run(
    scenario: &Path,
    controller: Option<&Path>,
    set: &[String],
    out: Option<&Path>,
    json: bool,
) -> anyhow::Result<()> {
    // With --controller FILE, `controller.*` overrides apply to FILE, not to the scenario's own.
    let (scenario_sets, controller_sets) = match controller {
        Some(_) => split_controller_overrides(set),
        None => (set.to_vec(), Vec::new()),
    };
    let spec = ScenarioSpec::load(scenario, &scenario_sets)?;
    let choice = match controller {
        Some(p) => load_controller_with(p, &controller_sets).map(|(name, c)| Some(NamedSpec::new(name, c)))?,
        None => None,
    };
    // The node speeds of a string go only to the time-series CSV of --out.
    let opts = LoopOptions { record_nodes: out.is_some(), ..LoopOptions::default() };
    let label = choice.as_ref().map_or_else(|| spec.controller.kind().to_string(), |c| c.name.clone());
    let fin = match engine::run_keeping(&spec, choice.as_ref(), &opts) {
        Ok(f) => f,
        Err(failure) => {
            let (e, partial) = *failure;
            // A failed run with --out keeps what it has: the trace up to the failure and a
            // JSON with the status and the reason.
            if let (Some(dir), Some(p)) = (out, partial) {
                let reason = e.to_string();
                let view = RowView { scenario: &spec.name, controller: &label, status: StatusView::Failed(&reason) };
                let json = Layout::full([view]).json_object(&view, 0) + "\n";
                write_outputs(dir, (&spec.name, &label), &p.trace, &json)?;
            }
            return Err(e.into());
        }
    };
    for w in &fin.summary.warnings {
        eprintln!("warning: {w}");
    }
    let view =
        RowView { scenario: &spec.name, controller: &fin.summary.controller, status: StatusView::Ok(&fin.summary) };
    let summary_json = Layout::full([view]).json_object(&view, 0) + "\n";
    if let Some(dir) = out {
        write_outputs(dir, (&spec.name, &label), &fin.output.trace, &summary_json)?;
    }
    if json {
        print!("{summary_json}");
    } else {
        print!("{}", fin.summary.to_text());
    }
    Ok(())
}

/// Writes a run's trace CSV, summary JSON and plot (speeds, torques, modes) into `dir` as
/// `STEM.csv` / `STEM.json` / `STEM.svg` and says so on stderr (stdout holds the
/// summary, JSON with --json).
fn write_outputs(
    dir: &Path,
    (scenario, controller): (&str, &str),
    trace: &stickslip::sim::Trace,
    json: &str,
) -> anyhow::Result<()> {
    let stem = format!("{scenario}__{controller}");
    for (ext, bytes) in [("csv", report::trace_csv(trace).into_bytes()), ("json", json.as_bytes().to_vec())] {
        let path = dir.join(format!("{stem}.{ext}"));
        write_atomic(&path, &bytes)?;
        eprintln!("wrote {}", path.display());
    }
    let title = format!("{scenario} x {controller}: speeds, torques and modes");
    let svg = dir.join(format!("{stem}.svg"));
    report::run_plot::write_run_plot(&svg, trace, &title)?;
    eprintln!("wrote {}", svg.display());
    Ok(())
}

fn cmd_modes(scenario: &Path, set: &[String], json: bool) -> anyhow::Result<()> {
    let spec = ScenarioSpec::load(scenario, set)?;
    let r = analysis::modes::scenario_modes(&spec)?;
    if json {
        println!("{}", serde_json::json!({ "modes": r.modes, "real_roots": r.real_roots }));
        return Ok(());
    }
    println!("scenario {} ({}): {}", spec.name, spec.file, r.operating_point);
    println!("{:>4} {:>14} {:>14}", "mode", "frequency_hz", "damping_ratio");
    for (i, m) in r.modes.iter().enumerate() {
        println!("{:>4} {:>14.6} {:>14.6}", i + 1, m.frequency_hz, m.damping_ratio);
    }
    if !r.real_roots.is_empty() {
        println!("real roots (not modes: no oscillation):");
        println!("{:>4} {:>14} {:>16} {:>9}", "root", "rate_per_s", "time_constant_s", "");
        for (i, q) in r.real_roots.iter().enumerate() {
            let what = if q.growing { "growing" } else { "decaying" };
            println!("{:>4} {:>14.6} {:>16.6} {:>9}", i + 1, q.rate_per_s, q.time_constant_s, what);
        }
    }
    if let Some(m) = analysis::modes::matched_top(&spec) {
        println!(
            "matched top at {} rad/s: Z + c_b + f_b' = {:.1} + {:.1} + ({:.1}) = {:+.1} N·m·s/rad ({})",
            m.speed,
            m.impedance,
            m.bit_damping,
            m.bit_slope,
            m.margin(),
            if m.margin() > 0.0 {
                "a top drive that absorbs the up-going wave holds the bit slipping"
            } else {
                "no top drive that makes the top a matched damper can hold the bit at this speed"
            }
        );
    }
    Ok(())
}

fn cmd_impedance(
    scenario: &Path,
    controller: Option<&Path>,
    set: &[String],
    json: bool,
    out: Option<&Path>,
) -> anyhow::Result<()> {
    let (scenario_sets, controller_sets) = match controller {
        Some(_) => split_controller_overrides(set),
        None => (set.to_vec(), Vec::new()),
    };
    let spec = ScenarioSpec::load(scenario, &scenario_sets)?;
    let (name, ctrl) = match controller {
        Some(p) => load_controller_with(p, &controller_sets)?,
        None => (spec.controller.kind().to_string(), spec.controller.clone()),
    };
    let t = analysis::impedance::top_impedance(&spec, &ctrl, &name)?;
    let reach = analysis::impedance::reach(&spec)?;
    if let Some(dir) = out {
        let stem = format!("{}__{}", spec.name, name);
        write_atomic(&dir.join(format!("{stem}.impedance.json")), analysis::impedance::to_json(&t).as_bytes())?;
        write_atomic(&dir.join(format!("{stem}.impedance.svg")), analysis::impedance::to_svg(&t)?.as_bytes())?;
    }
    if json {
        println!("{}", analysis::impedance::to_json(&t));
        return Ok(());
    }
    println!(
        "scenario {} / controller {}: top drive under the sampled law at {} rad/s, pipe impedance Z = {:.1} N·m·s/rad",
        t.scenario, t.controller, t.speed, t.pipe_impedance
    );
    println!("r = (Z_top - Z)/(Z_top + Z) of the torque wave: +1 fixed-speed top, -1 free top, 0 matched");
    let (i_min, re_min) =
        t.re_z_top.iter().copied().enumerate().fold((0, f64::INFINITY), |a, (i, v)| if v < a.1 { (i, v) } else { a });
    println!(
        "min Re Z_top on {}-{} Hz: {:.1} N·m·s/rad at {:.3} Hz ({})",
        analysis::impedance::F_MIN_HZ,
        analysis::impedance::F_MAX_HZ,
        re_min,
        t.frequency_hz[i_min],
        if re_min >= 0.0 { "passive" } else { "active: the top feeds energy into the pipe" }
    );
    println!("{:>4} {:>12} {:>10} {:>10} {:>12}", "mode", "frequency_hz", "|r_top|", "|r_bit|", "round_trip");
    for (i, m) in t.modes.iter().enumerate() {
        println!(
            "{:>4} {:>12.4} {:>10.4} {:>10.4} {:>12.4}",
            i + 1,
            m.frequency_hz,
            m.reflection_top,
            m.reflection_bit,
            m.round_trip_gain
        );
    }
    println!("reach: {}", reach.verdict());
    Ok(())
}

fn cmd_fmu(scenario: &Path, set: &[String], out: &Path, json: bool) -> anyhow::Result<()> {
    use stickslip::fmu;
    let text = std::fs::read_to_string(scenario)
        .map_err(|e| InputError::file(scenario.display().to_string(), format!("cannot read the scenario: {e}")))?;
    let embedded =
        fmu::Embedded { scenario_text: text, scenario_file: scenario.display().to_string(), overrides: set.to_vec() };
    // Validate before looking for the library: a bad scenario is reported as such.
    let spec = embedded.source()?.with_overrides(set)?;
    let lib = fmu_library()?;
    let bytes = std::fs::read(&lib).map_err(|e| Error::Io { path: lib.display().to_string(), source: e })?;
    // An x86-64 ELF shared object (e_ident: 0x7f 'E' 'L' 'F', class 64, little endian; e_type 3 = ET_DYN; e_machine 62).
    if !(bytes.len() > 20 && bytes[..6] == [0x7f, b'E', b'L', b'F', 2, 1] && bytes[16] == 3 && bytes[18] == 62) {
        let msg = "is not a Linux x86-64 shared library (build it with `cargo build --release -p stickslip-fmu`)";
        return Err(InputError::file(lib.display().to_string(), msg).into());
    }
    let zip = fmu::package(&embedded, &bytes)?;
    write_atomic(out, &zip)?;
    let id = fmu::model_identifier(&spec.name);
    let names: Vec<&str> = fmu::variables(&spec).iter().map(|v| v.name).collect();
    if json {
        let j = serde_json::json!({
            "fmu": out.display().to_string(), "fmi_version": "2.0", "kind": "co-simulation",
            "model_identifier": id, "guid": embedded.guid(), "variables": names,
        });
        println!("{j}");
    } else {
        println!(
            "wrote {} (FMI 2.0 co-simulation, binaries/linux64/{id}.so, {} variables: {})",
            out.display(),
            names.len(),
            names.join(", ")
        );
    }
    Ok(())
}

/// The FMU's shared library (the `stickslip-fmu` cdylib): `$STICKSLIP_FMU_LIBRARY`, else
/// `libstickslip_fmu.so` beside this executable. Under `cargo run` (CARGO set, the
/// executable in a cargo profile directory) it is first built (or found up to date) with
/// `cargo build -p stickslip-fmu` for the same profile, so that the FMU always carries
/// the library of the current sources.
fn fmu_library() -> anyhow::Result<PathBuf> {
    const NAME: &str = "libstickslip_fmu.so";
    if let Some(p) = std::env::var_os("STICKSLIP_FMU_LIBRARY") {
        return Ok(PathBuf::from(p));
    }
    let exe = std::env::current_exe()
        .map_err(|e| InputError::file("stickslip", format!("cannot locate the executable: {e}")))?;
    let dir = exe.parent().map(Path::to_path_buf).unwrap_or_default();
    let lib = dir.join(NAME);
    // A cargo profile directory (target/release, target/debug), or an installed binary.
    let profile = dir.file_name().and_then(|n| n.to_str()).filter(|n| ["release", "debug"].contains(n));
    let build_cmd = match profile {
        Some("debug") => "cargo build -p stickslip-fmu",
        _ => "cargo build --release -p stickslip-fmu",
    };
    let under_cargo = (std::env::var_os("CARGO"), std::env::var_os("CARGO_MANIFEST_DIR"), profile);
    if let (Some(cargo), Some(manifest), Some(profile)) = under_cargo {
        eprintln!("fmu: {build_cmd} (the FMU's shared library)");
        let mut cmd = std::process::Command::new(cargo);
        cmd.arg("build").arg("--quiet").arg("-p").arg("stickslip-fmu");
        cmd.arg("--manifest-path").arg(Path::new(&manifest).join("Cargo.toml"));
        if profile == "release" {
            cmd.arg("--release");
        }
        let status = cmd.status().map_err(|e| anyhow::anyhow!("fmu: cannot run `{build_cmd}`: {e}"))?;
        if !status.success() {
            anyhow::bail!("fmu: `{build_cmd}` failed ({status})");
        }
    }
    if !lib.is_file() {
        let msg = format!(
            "the FMU's shared library is not built: run `{build_cmd}` in the stickslip repository (it writes \
             {NAME} into target/{}/, beside the stickslip executable built there), or point STICKSLIP_FMU_LIBRARY \
             at it",
            profile.unwrap_or("release")
        );
        return Err(InputError::file(lib.display().to_string(), msg).into());
    }
    Ok(lib)
}

fn cmd_equilibrium(scenario: &Path, set: &[String], u: Option<f64>) -> anyhow::Result<()> {
    let spec = ScenarioSpec::load(scenario, set)?;
    let u = match (u, &spec.controller) {
        (Some(u), _) => u,
        (None, stickslip::control::ControllerSpec::OpenLoop(o)) => o.u,
        #[allow(unreachable_patterns)]
        (None, _) => {
            return Err(InputError::key(
                spec.file.clone(),
                "controller",
                "equilibrium needs an input u: the scenario's controller is not open-loop, pass --u",
            )
            .into())
        }
    };
    let bit = spec.bit.at_wob(spec.operation.wob);
    let a = linear::analyse(&spec.plant, &spec.rotary, &bit, u);
    println!("scenario {} ({}), Wob = {} N", spec.name, spec.file, spec.operation.wob);
    println!("{a}");
    Ok(())
}

fn cmd_bench(
    scenarios: Vec<PathBuf>,
    controllers: Vec<PathBuf>,
    out: PathBuf,
    jobs: Option<usize>,
) -> anyhow::Result<()> {
    let mut cfg = BenchConfig { out, jobs, ..BenchConfig::default() };
    if !scenarios.is_empty() {
        cfg.scenarios = scenarios;
    }
    if !controllers.is_empty() {
        cfg.controllers = controllers;
    }
    let r = bench::bench_observed(&cfg, &Progress::new("bench"))?;
    let suppressed =
        r.rows.iter().filter(|row| matches!(&row.outcome, bench::Outcome::Ok(s) if s.metrics.suppressed)).count();
    println!(
        "{} runs ({} suppress stick-slip) in {:.2} s wall; wrote {}",
        r.rows.len(),
        suppressed,
        r.wall_seconds,
        cfg.out.display()
    );
    if let Some((s, c, w)) = r.slowest() {
        println!("slowest pair: {s} x {c}, {w:.3} s");
    }
    Ok(())
}

fn cmd_stability(scenario: &Path, omega: &str, wob: &str, out: &Path) -> anyhow::Result<()> {
    let spec = ScenarioSpec::load(scenario, &[])?;
    let om = GridAxis::parse_range("omega", omega)?;
    let wb = GridAxis::parse_range("wob", wob)?;
    let t0 = std::time::Instant::now();
    let map = analysis::stability_map(&spec, om, wb)?;
    let secs = t0.elapsed().as_secs_f64();
    let (csv, svg) = map.write(out)?;
    for n in &map.notes {
        eprintln!("note: {n}");
    }
    println!(
        "{} points ({} stable), checked by Routh-Hurwitz and eigenvalues in {secs:.3} s; wrote {} and {}",
        map.rows.len(),
        map.stable_count(),
        csv.display(),
        svg.display()
    );
    Ok(())
}

fn cmd_sweep(
    scenario: &Path,
    grid: &[String],
    controller: Option<&Path>,
    (out, metric): (&Path, &str),
    shard: Option<&str>,
    jobs: Option<usize>,
) -> anyhow::Result<()> {
    let axes = grid.iter().map(|g| analysis::parse_grid(g)).collect::<Result<Vec<_>, _>>()?;
    let allowed: Vec<&str> = analysis::sweep::sweep_columns()
        .map(|c| c.name)
        .filter(|n| !["scenario", "controller", "warnings"].contains(n))
        .collect();
    if !allowed.contains(&metric) {
        let e = InputError::key("--metric", metric, format!("unknown metric; allowed: {}", allowed.join(", ")));
        return Err(e.into());
    }
    let shard = match shard {
        Some(s) => Some(analysis::parse_shard(s)?),
        None => analysis::shard_from_env()?,
    };
    let table = analysis::sweep(scenario, &axes, controller, &SweepOptions { shard, jobs }, &Progress::new("sweep"))?;
    // The heat map needs two keys and the whole grid.
    table.write(out, (axes.len() >= 2 && shard.is_none()).then_some(metric))?;
    eprintln!(
        "{} points ({} failed) in {:.3} s; wrote {}",
        table.rows.len(),
        table.failed(),
        table.wall_seconds,
        out.display()
    );
    Ok(())
}

fn cmd_merge(parts: &[PathBuf], out: &Path) -> anyhow::Result<()> {
    let csv = analysis::merge(parts)?;
    write_atomic(out, csv.as_bytes())?;
    Ok(())
}

fn cmd_report(out: &Path, paper_only: bool) -> anyhow::Result<()> {
    if !paper_only {
        cmd_bench(Vec::new(), Vec::new(), out.to_path_buf(), None)?;
    }
    let cfg = PaperConfig { out: out.to_path_buf(), ..PaperConfig::default() };
    paper::paper_report(&cfg)?;
    println!("wrote {}", out.join("paper.md").display());
    let well = report::aarsnes_shor::WellReportConfig { out: out.to_path_buf(), ..Default::default() };
    report::aarsnes_shor::aarsnes_shor_report(&well)?;
    println!("wrote {}", out.join(report::aarsnes_shor::AARSNES_SHOR_NAME).display());
    Ok(())
}

/// Progress of a batch on stderr, the engine's observer: a bar with ETA when stderr is
/// a terminal; otherwise (a pipe, a CI log) plain lines, one every [`PLAIN_EVERY`] or
/// every 10% of the jobs, whichever comes first, and one at the end.
struct Progress {
    what: String,
    bar: Option<ProgressBar>,
    plain: std::sync::Mutex<Plain>,
}

/// Plain progress lines: at most one per this interval (and one per 10% of the jobs).
const PLAIN_EVERY: std::time::Duration = std::time::Duration::from_secs(5);

struct Plain {
    start: std::time::Instant,
    last: std::time::Instant,
    total: usize,
    done: usize,
    /// Last tenth (0..=10) printed.
    tenth: usize,
}

impl Progress {
    fn new(what: &str) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
            if let Ok(style) = ProgressStyle::with_template(&format!(
                "{what} [{{bar:30}}] {{pos}}/{{len}} {{elapsed}} elapsed, ETA {{eta}} {{wide_msg}}"
            )) {
                bar.set_style(style.progress_chars("=> "));
            }
            bar
        });
        let now = std::time::Instant::now();
        let plain = Plain { start: now, last: now, total: 0, done: 0, tenth: 0 };
        Progress { what: what.to_string(), bar, plain: std::sync::Mutex::new(plain) }
    }
}

/// "12.3 s" / "4 min 05 s" / "1 h 02 min".
fn human_secs(s: f64) -> String {
    let s = s.max(0.0);
    if s < 60.0 {
        format!("{s:.1} s")
    } else if s < 3600.0 {
        format!("{} min {:02} s", (s / 60.0) as u64, (s % 60.0) as u64)
    } else {
        format!("{} h {:02} min", (s / 3600.0) as u64, ((s % 3600.0) / 60.0) as u64)
    }
}

impl Observer for Progress {
    fn started(&self, jobs: usize) {
        if let Some(bar) = &self.bar {
            bar.set_length(jobs as u64);
        } else if let Ok(mut p) = self.plain.lock() {
            p.total = jobs;
            eprintln!("{}: {jobs} runs", self.what);
        }
    }
    fn job_done(&self, job: &Job, _status: &RunStatus) {
        if let Some(bar) = &self.bar {
            bar.set_message(format!("{} x {}", job.scenario.name, job.label));
            bar.inc(1);
            return;
        }
        let Ok(mut p) = self.plain.lock() else { return };
        p.done += 1;
        let now = std::time::Instant::now();
        let tenth = (10 * p.done).checked_div(p.total).unwrap_or(0);
        if p.done < p.total && tenth <= p.tenth && now.duration_since(p.last) < PLAIN_EVERY {
            return;
        }
        p.last = now;
        p.tenth = tenth;
        let elapsed = now.duration_since(p.start).as_secs_f64();
        let eta = if p.done > 0 && p.done < p.total {
            format!(", ETA {}", human_secs(elapsed * (p.total - p.done) as f64 / p.done as f64))
        } else {
            String::new()
        };
        let pct = (100 * p.done).checked_div(p.total).unwrap_or(100);
        eprintln!(
            "{}: {}/{} ({pct}%) {} elapsed{eta}; last {} x {}",
            self.what,
            p.done,
            p.total,
            human_secs(elapsed),
            job.scenario.name,
            job.label
        );
    }
    fn finished(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}
