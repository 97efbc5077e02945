//! The `stickslip` command line. Parses, calls the library, prints. Exit codes:
//! 0 success, 2 bad input or usage, 1 a run that failed.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};
use stickslip::error::{Error, InputError};
use stickslip::plant::linear;
use stickslip::report::{self, write_atomic};
use stickslip::runner::{self, ControllerChoice};
use stickslip::scenario::{load_controller, ScenarioSpec};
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

/// An error with its exit code.
struct Failure {
    code: u8,
    err: anyhow::Error,
}

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        let code = match e {
            Error::Input(_) => 2,
            _ => 1,
        };
        Failure { code, err: e.into() }
    }
}

impl From<InputError> for Failure {
    fn from(e: InputError) -> Self {
        Failure { code: 2, err: e.into() }
    }
}

impl From<anyhow::Error> for Failure {
    fn from(err: anyhow::Error) -> Self {
        Failure { code: 1, err }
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
        Err(f) => {
            eprintln!("error: {:#}", f.err);
            ExitCode::from(f.code)
        }
    }
}

fn dispatch(cli: Cli) -> Result<(), Failure> {
    match cli.cmd {
        Cmd::Run { scenario, controller, set, out, json } => cmd_run(&scenario, controller.as_deref(), &set, out.as_deref(), json),
        Cmd::Equilibrium { scenario, set, u } => cmd_equilibrium(&scenario, &set, u),
    }
}

fn cmd_run(scenario: &Path, controller: Option<&Path>, set: &[String], out: Option<&Path>, json: bool) -> Result<(), Failure> {
    let spec = ScenarioSpec::load(scenario, set)?;
    let choice = match controller {
        Some(p) => {
            let (name, spec) = load_controller(p)?;
            Some(ControllerChoice { name, spec })
        }
        None => None,
    };
    let fin = runner::run(&spec, choice.as_ref(), &LoopOptions::default())?;
    for w in &fin.summary.warnings {
        eprintln!("warning: {w}");
    }
    let summary_json = serde_json::to_string_pretty(&fin.summary).context("serialising the summary")?;
    if let Some(dir) = out {
        let stem = format!("{}__{}", spec.name, fin.summary.controller);
        write_atomic(&dir.join(format!("{stem}.csv")), report::trace_csv(&fin.output.trace).as_bytes())?;
        write_atomic(&dir.join(format!("{stem}.json")), summary_json.as_bytes())?;
    }
    if json {
        println!("{summary_json}");
    } else {
        print!("{}", fin.summary.to_text());
    }
    Ok(())
}

fn cmd_equilibrium(scenario: &Path, set: &[String], u: Option<f64>) -> Result<(), Failure> {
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
    print!("{a}");
    Ok(())
}
