//! The engine: the ONE way every command runs a simulation. A [`Job`] is a scenario
//! plus a [`ControllerFactory`] (the scenario's own `[controller]` as
//! [`ScenarioController`], a registered kind from a file with its overrides as
//! [`NamedSpec`], a law defined outside the crate, a Python object);
//! [`run_many`] runs jobs on a thread pool and returns one [`RunStatus`] per job, in
//! job order whatever the thread count. Progress is reported to an [`Observer`]
//! supplied by the caller (argmin's observers): the library prints nothing.
//!
//! ```
//! use std::sync::Arc;
//! use stickslip::engine::{self, EngineOptions, Job, RunStatus, Silent};
//! use stickslip::input::ScenarioSpec;
//!
//! let sets = ["sim.duration=30".to_string(), "sim.window=[10,30]".to_string()];
//! let spec = ScenarioSpec::load("scenarios/paper-fig3-u7.4.toml".as_ref(), &sets).unwrap();
//! let job = Job::own(Arc::new(spec));
//! let out = engine::run_many(&[job], &EngineOptions::default(), &Silent, |_, s| s).unwrap();
//! let RunStatus::Ok(fin) = &out[0] else { panic!("{:?}", out[0].reason()) };
//! assert!(fin.summary.metrics.bit_sticks);
//! ```

pub mod build;
pub mod columns;
pub mod simulation;
pub mod summary;

use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;

pub use build::{control_context, sim_setup};
pub use columns::{Cell, Column, RowView, Status, StatusView, COLUMNS};
pub use simulation::Simulation;
pub use summary::RunSummary;

use crate::control::{Controller, ControllerFactory, ControllerSpec, NamedSpec, ScenarioController};
use crate::error::{Error, InputError};
use crate::input::ScenarioSpec;
use crate::metrics;
use crate::sim::{self, LoopOptions, RunOutput, UpdateTimer};

/// One simulation to run.
#[derive(Debug, Clone)]
pub struct Job {
    /// The validated scenario.
    pub scenario: Arc<ScenarioSpec>,
    /// The controller's factory ([`ScenarioController`] for the scenario's own).
    pub controller: Arc<dyn ControllerFactory>,
    /// Reported controller name (default: the factory's name, or the kind of the
    /// scenario's own controller).
    pub label: String,
}

impl Job {
    /// A job reported under the controller's default name (the factory's name, or the
    /// kind of the scenario's own controller).
    pub fn new(scenario: Arc<ScenarioSpec>, controller: Arc<dyn ControllerFactory>) -> Self {
        let label = match controller.for_scenario(&scenario.controller) {
            Some(own) => own.kind(),
            None => controller.name(),
        }
        .to_string();
        Job { scenario, controller, label }
    }

    /// The job of a scenario with its own `[controller]`.
    pub fn own(scenario: Arc<ScenarioSpec>) -> Self {
        Self::new(scenario, Arc::new(ScenarioController))
    }

    /// A registered kind's spec (a controller file with its overrides) reported as `name`.
    pub fn spec(scenario: Arc<ScenarioSpec>, name: impl Into<String>, spec: ControllerSpec) -> Self {
        let name = name.into();
        Self::new(scenario, Arc::new(NamedSpec::new(name.clone(), spec))).labelled(name)
    }

    /// The same job reported under `label` (e.g. the controller file's stem).
    pub fn labelled(mut self, label: impl Into<String>) -> Self {
        self.label = label.into();
        self
    }

    /// `f` of the factory that serves this job's scenario: the scenario's own spec
    /// (built under the job's label) where the factory stands for it, else the factory.
    fn with_factory<T>(&self, f: impl FnOnce(&dyn ControllerFactory) -> T) -> T {
        match self.controller.for_scenario(&self.scenario.controller) {
            Some(own) => f(&NamedSpec::new(self.label.clone(), own.clone())),
            None => f(self.controller.as_ref()),
        }
    }
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct Finished {
    /// Raw output (trace, solver stats, loop and controller diagnostics).
    pub output: RunOutput,
    /// Summary with the metrics over the window.
    pub summary: RunSummary,
}

/// How a job ended. Solve outcomes are a status, not an error (Clarabel's pattern):
/// a batch never stops because one run failed.
#[derive(Debug)]
pub enum RunStatus {
    /// The run finished.
    Ok(Box<Finished>),
    /// The scenario does not provide what the controller needs.
    NotApplicable(NotApplicable),
    /// The run failed (diverged, chattering, a controller design error, ...).
    Failed(Error),
}

impl RunStatus {
    /// The one conversion into a `Result`: a finished run, or the error (a missing signal
    /// is an input error, exit 2; a failed run its own error).
    pub fn into_result(self) -> Result<Finished, Error> {
        match self {
            RunStatus::Ok(f) => Ok(*f),
            RunStatus::NotApplicable(na) => Err(na.to_input_error().into()),
            RunStatus::Failed(e) => Err(e),
        }
    }

    /// The one conversion into a row's outcome: ok with what `ok` makes of the finished
    /// run, n/a or failed with the reason (bench rows, sweep rows, Python rows).
    pub fn into_status<S>(self, ok: impl FnOnce(Finished) -> S) -> Status<S, String> {
        match self {
            RunStatus::Ok(f) => Status::Ok(ok(*f)),
            RunStatus::NotApplicable(na) => Status::NotApplicable(na.reason),
            RunStatus::Failed(e) => Status::Failed(e.to_string()),
        }
    }

    /// The reason of an `n/a` or `failed` status.
    pub fn reason(&self) -> Option<String> {
        match self {
            RunStatus::Ok(_) => None,
            RunStatus::NotApplicable(r) => Some(r.reason.clone()),
            RunStatus::Failed(e) => Some(e.to_string()),
        }
    }
}

/// Why a controller cannot run on a scenario: a signal it needs is missing.
#[derive(Debug, Clone, PartialEq)]
pub struct NotApplicable {
    /// The scenario file.
    pub file: String,
    /// The scenario key that is missing (`sensors.bit_speed`, `operation.speed_ref`, ...).
    pub key: String,
    /// What is missing and how to add it.
    pub reason: String,
}

impl NotApplicable {
    /// As an input error (for `run`, where a missing signal is bad input: exit 2).
    pub fn to_input_error(&self) -> InputError {
        InputError::key(self.file.clone(), self.key.clone(), self.reason.clone())
    }
}

/// Hooks into a batch of runs, called from the worker threads (argmin's observers).
pub trait Observer: Sync {
    /// Before the first job, with the number of jobs.
    fn started(&self, _jobs: usize) {}
    /// After each job, in completion order (not job order).
    fn job_done(&self, _job: &Job, _status: &RunStatus) {}
    /// After the last job.
    fn finished(&self) {}
}

/// An observer that does nothing.
pub struct Silent;
impl Observer for Silent {}

/// Options of a batch.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EngineOptions {
    /// Worker threads; `None`: one per core. Results do not depend on it.
    pub threads: Option<usize>,
    /// Loop options of every run.
    pub sim: LoopOptions,
}

/// Runs one job on the calling thread.
pub fn run_one(job: &Job, opts: &LoopOptions) -> RunStatus {
    run_one_keeping(job, opts).0
}

/// [`run_one`], also returning a failed run's output up to the failure (its trace ends
/// where the run blew up; `None` when it failed before the first sample or did not run).
pub fn run_one_keeping(job: &Job, opts: &LoopOptions) -> (RunStatus, Option<RunOutput>) {
    let spec = &job.scenario;
    if let Err(e) = build::check_solver(spec) {
        return (RunStatus::Failed(e.into()), None);
    }
    let checked =
        job.with_factory(|f| spec.check_requirements_of(f.requires(), f.kind(), &spec.file).map(|()| f.build()));
    let mut ctrl = match checked {
        Ok(c) => c,
        Err(e) => {
            let na = NotApplicable { file: e.file, key: e.key.unwrap_or_default(), reason: e.message };
            return (RunStatus::NotApplicable(na), None);
        }
    };
    let mut sim = match Simulation::new(spec, opts) {
        Ok(s) => s,
        Err(e) => return (RunStatus::Failed(e.into()), None),
    };
    let mut timer = UpdateTimer::new(opts.time_updates, sim.samples());
    let result = sim.run_controller(ctrl.as_mut(), &mut timer).map_err(Error::from).and_then(|()| sim.metrics());
    let output = sim.finish(Some(ctrl.as_ref()), timer);
    match result {
        Ok(m) => {
            let summary = RunSummary::new(&spec.name, &job.label, m, &output);
            (RunStatus::Ok(Box::new(Finished { output, summary })), None)
        }
        Err(e) => (RunStatus::Failed(e), Some(output)),
    }
}

/// What the metrics of a scenario's run are judged against: the speed reference in
/// force at the window's end and the period 2π/ω of the plant's torsional mode (it
/// sets the sliding window of `time_to_suppress` and `ssi_p95`).
pub fn metrics_context(spec: &ScenarioSpec) -> metrics::MetricsContext {
    let speed_ref = spec.schedule().at(spec.sim.window.1).speed_ref;
    let period = match spec.string_plant() {
        Some(s) => 1.0 / s.lowest_mode_hz(),
        None => std::f64::consts::TAU / spec.plant.torsional_frequency(),
    };
    metrics::MetricsContext::new(speed_ref, period)
}

/// Runs `jobs` on a pool of `opts.threads` threads; `post(index, status)` runs on the
/// worker right after each job (e.g. to decimate the trace), and its results are
/// returned in job order. Fails only when the pool cannot start.
pub fn run_many<T: Send>(
    jobs: &[Job],
    opts: &EngineOptions,
    observer: &dyn Observer,
    post: impl Fn(usize, RunStatus) -> T + Sync,
) -> Result<Vec<T>, Error> {
    let pool = pool(opts.threads)?;
    observer.started(jobs.len());
    let out = pool.install(|| {
        jobs.par_iter()
            .enumerate()
            .map(|(i, job)| {
                let status = run_one(job, &opts.sim);
                observer.job_done(job, &status);
                post(i, status)
            })
            .collect()
    });
    observer.finished();
    Ok(out)
}

/// A rayon pool of `threads` workers (`None`: one per core).
pub fn pool(threads: Option<usize>) -> Result<rayon::ThreadPool, Error> {
    if threads == Some(0) {
        return Err(InputError::key("--jobs", "jobs", "must be >= 1").into());
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| InputError::file("--jobs", format!("cannot start {threads:?} worker threads: {e}")).into())
}

/// Wall-clock time of a closure, s (for the batch's wall-time line; never in results).
pub fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t0 = Instant::now();
    let v = f();
    (v, t0.elapsed().as_secs_f64())
}

/// Runs one scenario with its own controller (`None`) or `choice`, on the calling
/// thread: [`run_one`] with the status turned into a `Result` (a missing signal is an
/// input error, exit 2; a failed run is the run's error). For scripts and tests.
pub fn run(spec: &ScenarioSpec, choice: Option<&NamedSpec>, opts: &LoopOptions) -> Result<Finished, Error> {
    run_keeping(spec, choice, opts).map_err(|e| e.0)
}

/// [`run`], keeping a failed run's output up to the failure (for `run --out`).
pub fn run_keeping(
    spec: &ScenarioSpec,
    choice: Option<&NamedSpec>,
    opts: &LoopOptions,
) -> Result<Finished, Box<(Error, Option<RunOutput>)>> {
    let spec = Arc::new(spec.clone());
    let job = match choice {
        None => Job::own(spec),
        Some(c) => Job::spec(spec, c.name.clone(), c.spec.clone()),
    };
    let (status, partial) = run_one_keeping(&job, opts);
    status.into_result().map_err(|e| Box::new((e, partial)))
}

/// Simulates a scenario with a controller instance (the scenario's setup, the
/// controller told the scenario's nominal context): the closed loop without metrics.
pub fn simulate(
    spec: &ScenarioSpec,
    controller: &mut dyn Controller,
    opts: &LoopOptions,
) -> Result<RunOutput, crate::error::SimError> {
    sim::run(&sim_setup(spec), controller, &control_context(spec), opts)
}

/// [`simulate`] with a given plant solver (e.g. to compare two solvers on one scenario).
pub fn simulate_with<S: crate::sim::PlantSolver>(
    solver: &mut S,
    spec: &ScenarioSpec,
    controller: &mut dyn Controller,
    opts: &LoopOptions,
) -> Result<RunOutput, crate::error::SimError> {
    sim::run_with(solver, &sim_setup(spec), controller, &control_context(spec), opts)
}
