//! THE loop, written once, as a steppable simulation ([`Stepper`]): at each sample
//! instant the sensors are read, the caller computes a command, the actuator limits are
//! applied, the command is held (zero-order hold) and the plant solver integrates to
//! the next sample. Schedule steps (WOB, formation) and delayed sensor captures are
//! stops too, so a transport delay is exact for any value. A controller closes the loop
//! with [`drive`]: `while !sim.done() { let c = ctrl.update(sim.tick(), &m); m = sim.step(c)? }`.
//!
//! Sample instants are t_k = k·Ts (no accumulated drift). The controller is called
//! for k = 0 .. n-1 (n = floor(duration / Ts)); the last row is written at `duration`.

use std::time::Instant;

use super::actuators::TorqueActuator;
use super::chain_fixed::ChainFixedStepSolver;
use super::integrator::Settings;
use super::sensors::{Readings, SensorConfig, Sensors, TrueSignals};
use super::setup::{Envelope, SimSetup, SolverSetup};
use super::solver::{EventSolver, MotorLog, PlantSolver, Snapshot, SolverStats, Stop};
use super::string_solver::ChainSolver;
use super::trace::{Held, Trace, TraceWriter};
use crate::control::{Command, ControlContext, Controller, Measurement, Tick};
use crate::error::SimError;
use crate::plant::drillstring::ix;
use crate::plant::string::Chain;
use crate::plant::{BitFriction, HeldInput, Mode, Modes, NY};

/// Options of a run that are not part of the scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopOptions {
    /// Time every controller update (two clock reads per sample). Default true.
    pub time_updates: bool,
    /// Record the node speeds of an n-element string in the trace (`Trace::w_nodes`,
    /// 8·(N+1) bytes per row: 3 MB for 300 s of a 60-element string, ~0.5 GB at the
    /// 10,000-element limit). Default true (a single run's trace is complete); the bench,
    /// sweeps and the paper reproduction turn it off, as they keep only decimated speed
    /// traces. No effect on the two-inertia model.
    pub record_nodes: bool,
}

impl Default for LoopOptions {
    fn default() -> Self {
        Self { time_updates: true, record_nodes: true }
    }
}

/// Per-run diagnostics from the loop and the controller.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Diagnostics {
    /// Number of controller updates.
    pub updates: u64,
    /// CPU time of each update on the loop's thread, µs (empty when not timed).
    pub update_times_us: Vec<f64>,
    /// Fallbacks reported by the controller (e.g. failed QP solves).
    pub fallbacks: u64,
    /// Time during which the torque actuator was at a limit (range bound, full rate, or
    /// the command clamped by the loop), s.
    pub time_at_limit: f64,
    /// Time during which the WOB actuator was at its band or rate limit, s.
    pub wob_time_at_limit: f64,
    /// The controller's own diagnostics (key, value), e.g. QP iterations.
    pub controller: Vec<(&'static str, f64)>,
}

impl Diagnostics {
    /// Median update time, µs (0 when not timed).
    pub fn update_time_median_us(&self) -> f64 {
        percentile(&self.update_times_us, 0.5)
    }
    /// Largest update time, µs.
    pub fn update_time_max_us(&self) -> f64 {
        self.update_times_us.iter().copied().fold(0.0, f64::max)
    }
    /// 99th-percentile update time, µs.
    pub fn update_time_p99_us(&self) -> f64 {
        percentile(&self.update_times_us, 0.99)
    }
}

fn percentile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * q).round() as usize]
}

/// Everything a run produces.
#[derive(Debug, Clone)]
pub struct RunOutput {
    /// Recorded trajectory.
    pub trace: Trace,
    /// Solver work.
    pub stats: SolverStats,
    /// Loop and controller diagnostics.
    pub diagnostics: Diagnostics,
    /// Wall time of the stepping, from the first step to the end (or the failure), s.
    pub wall_seconds: f64,
    /// Wall time of the set-up before the first step (the plant, the solver with its
    /// cached matrices, the initial modes and measurement), s.
    pub setup_seconds: f64,
    /// Warnings for the user (e.g. a fixed step that cannot resolve the Karnopp band).
    pub warnings: Vec<String>,
}

/// A boxed plant solver (the solver a scenario selects, chosen at run time).
pub type AnySolver = Box<dyn PlantSolver + Send>;

/// A boxed or borrowed solver is a solver (the loop holds a `Box<dyn ..>` or lends one).
macro_rules! forward_solver {
    ($($ty:ty),*) => {$(
        impl<S: PlantSolver + ?Sized> PlantSolver for $ty {
            fn reset(&mut self, t0: f64, t_end: f64, y0: [f64; NY], input: HeldInput) -> Modes {
                (**self).reset(t0, t_end, y0, input)
            }
            fn set_input(&mut self, input: HeldInput) -> bool {
                (**self).set_input(input)
            }
            fn advance(&mut self, t_stop: f64) -> Result<Stop, SimError> {
                (**self).advance(t_stop)
            }
            fn time(&self) -> f64 {
                (**self).time()
            }
            fn state(&self) -> [f64; NY] {
                (**self).state()
            }
            fn modes(&self) -> Modes {
                (**self).modes()
            }
            fn stats(&self) -> SolverStats {
                (**self).stats()
            }
            fn input(&self) -> HeldInput {
                (**self).input()
            }
            fn surface_torque(&self) -> f64 {
                (**self).surface_torque()
            }
            fn stored_energy(&self) -> f64 {
                (**self).stored_energy()
            }
            fn string_node_speeds(&self) -> Option<&[f64]> {
                (**self).string_node_speeds()
            }
            fn snapshot(&self) -> Snapshot {
                (**self).snapshot()
            }
            fn motor_log(&mut self) -> Option<MotorLog> {
                (**self).motor_log()
            }
        }
    )*};
}
forward_solver!(Box<S>, &mut S);

/// The plant solver a setup selects, with the warnings it implies (a fixed step that
/// cannot resolve the Karnopp band).
pub fn solver_for(setup: &SimSetup) -> (AnySolver, Vec<String>) {
    let (solver, warnings) = plant_solver_for(setup);
    match setup.drive {
        // The top drive's inner loop wraps the plant (issue 19: super::drive_loop); it logs
        // the motor torque it applies (the trace's T_m columns and the torque metrics).
        Some(d) => (Box::new(super::drive_loop::DriveLoop::new(solver, d)), warnings),
        None => (solver, warnings),
    }
}

/// The plant's own solver of a setup (without the drive's inner loop).
fn plant_solver_for(setup: &SimSetup) -> (AnySolver, Vec<String>) {
    let band = |h: f64| band_warning(setup, h).into_iter().collect();
    if let Some(sp) = setup.string.as_ref().filter(|sp| sp.well.is_some()) {
        // A string in a well: time stepping with set-valued friction at every node.
        return (Box::new(super::well_solver::solver_for_well(sp, setup)), Vec::new());
    }
    if let Some(sp) = &setup.string {
        return match setup.solver {
            SolverSetup::FixedStep { h } => (Box::new(ChainFixedStepSolver::for_string(sp, h)), band(h)),
            // "event" and "exact" both run the string on its exact Taylor solver.
            SolverSetup::Event { .. } | SolverSetup::Exact => (Box::new(ChainSolver::for_string(sp)), Vec::new()),
        };
    }
    match setup.solver {
        SolverSetup::Exact => (Box::new(ChainSolver::two_inertia(&setup.plant)), Vec::new()),
        SolverSetup::Event { rtol, atol } => {
            let settings = Settings { rtol, atol, ..Settings::default() };
            (Box::new(EventSolver::new(setup.plant, settings)), Vec::new())
        }
        // The paper's literal Karnopp scheme: the fixed-step chain solver on the one-element
        // chain, which is the 2-DOF model (4) operation for operation.
        SolverSetup::FixedStep { h } => {
            (Box::new(ChainFixedStepSolver::new(Chain::two_inertia(&setup.plant), h)), band(h))
        }
    }
}

/// Runs a setup with a controller, using the setup's solver. The controller is reset
/// with `ctx` (what the controller is told: the nominal plant) before the first sample.
pub fn run(
    setup: &SimSetup,
    controller: &mut dyn Controller,
    ctx: &ControlContext,
    opts: &LoopOptions,
) -> Result<RunOutput, SimError> {
    let t0 = Instant::now();
    let (solver, warnings) = solver_for(setup);
    let mut sim = Stepper::with_solver(setup.clone(), solver, opts)?;
    sim.count_setup_from(t0);
    let mut out = close_loop(sim, controller, ctx, opts)?;
    out.warnings.splice(0..0, warnings);
    Ok(out)
}

/// Runs the loop with a given plant solver (`&mut S` lends one).
pub fn run_with<S: PlantSolver>(
    solver: S,
    setup: &SimSetup,
    controller: &mut dyn Controller,
    ctx: &ControlContext,
    opts: &LoopOptions,
) -> Result<RunOutput, SimError> {
    close_loop(Stepper::with_solver(setup.clone(), solver, opts)?, controller, ctx, opts)
}

/// [`drive`]s `sim` to its end with update timing as `opts` asks; the run's output.
fn close_loop<S: PlantSolver>(
    mut sim: Stepper<S>,
    controller: &mut dyn Controller,
    ctx: &ControlContext,
    opts: &LoopOptions,
) -> Result<RunOutput, SimError> {
    let mut timer = UpdateTimer::new(opts.time_updates, sim.samples());
    drive(&mut sim, controller, ctx, &mut timer)?;
    Ok(sim.into_output(Some(&*controller), timer))
}

/// Closes the loop: resets the controller with `ctx`, then
/// `while !sim.done() { c = controller.update(tick, meas); meas = sim.step(c)? }`.
/// On an error the simulation keeps its trace up to the failure.
pub fn drive<S: PlantSolver>(
    sim: &mut Stepper<S>,
    controller: &mut dyn Controller,
    ctx: &ControlContext,
    timer: &mut UpdateTimer,
) -> Result<(), SimError> {
    controller.reset(ctx)?;
    let mut meas = sim.measurement();
    while !sim.done() {
        let tick = sim.tick();
        let cmd = timer.time(|| controller.update(tick, &meas));
        meas = sim.step(cmd).map_err(|e| match e {
            SimError::BadCommand { t, .. } => SimError::BadCommand { controller: controller.name().to_string(), t },
            e => e,
        })?;
    }
    Ok(())
}

/// The sensor readings, as a controller sees them, at the simulation's time. `exact`:
/// the sensors are exact (no downhole sensor, no noise, no bias; [`exact_sensors`]).
#[inline]
fn measure(p: &Snapshot, sensors: &mut Sensors, exact: bool, k: u64, t_m: f64, wob: f64) -> Measurement {
    let y = &p.y;
    let r = if exact {
        // What Sensors::read_at returns then, without its work: each reading is the true
        // signal plus a zero noise sample plus a zero bias, (x + 0) + 0 = x + 0 (which
        // turns -0 into +0, as the sensors do); no noise is drawn.
        Readings { surface_speed: y[ix::W_R] + 0.0, surface_torque: p.string_torque + 0.0, bit_speed: None }
    } else {
        sensors.read_at(
            k,
            TrueSignals { surface_speed: y[ix::W_R], surface_torque: p.string_torque, bit_speed: y[ix::W_B] },
        )
    };
    Measurement {
        surface_speed: r.surface_speed,
        surface_angle: y[ix::PHI_R],
        surface_torque: r.surface_torque,
        motor_torque: t_m,
        wob,
        bit_speed: r.bit_speed,
    }
}

/// Whether the sensors of `cfg` read the true signals (plus zero): no downhole sensor,
/// no noise and no bias on the surface channels.
fn exact_sensors(cfg: &SensorConfig) -> bool {
    cfg.bit_speed.is_none()
        && cfg.surface_speed_noise_std == 0.0
        && cfg.surface_torque_noise_std == 0.0
        && cfg.surface_speed_bias == 0.0
        && cfg.surface_torque_bias == 0.0
}

/// The true plant of a [`Stepper`] at its current time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Time, s.
    pub t: f64,
    /// Surface (rotary-table) angle phi_r, rad.
    pub phi_r: f64,
    /// Surface speed w_r, rad/s.
    pub w_r: f64,
    /// Bit angle phi_b, rad.
    pub phi_b: f64,
    /// Bit speed w_b, rad/s.
    pub w_b: f64,
    /// Surface mode (stuck, slipping forward or backward).
    pub mode_r: Mode,
    /// Bit mode.
    pub mode_b: Mode,
    /// Torque in the top of the string, N·m (eq. (6) on the two-inertia model).
    pub string_torque: f64,
    /// Applied motor input u held over the current interval (after the actuator limits).
    pub u: f64,
    /// Weight on bit in force, N.
    pub wob: f64,
}

/// A closed-loop simulation that the caller steps: the plant solver, sensors (noise,
/// delay queue), actuator limits, operating schedule and divergence envelope of one
/// [`SimSetup`], without a controller. After construction it stands at t = 0 with the
/// first measurement read; [`Stepper::step`] holds a command for one controller sample,
/// [`Stepper::advance_to`] for any interval (co-simulation). An error (divergence,
/// chattering, a non-finite command) ends the run; the trace up to it is kept.
pub struct Stepper<S> {
    setup: SimSetup,
    solver: S,
    sensors: Sensors,
    /// The sensors read the true signals ([`exact_sensors`]).
    exact_sensors: bool,
    torque: TorqueActuator,
    step_times: Vec<f64>,
    /// Index of the next schedule step not yet passed.
    next_op: usize,
    /// The latest grid sample k with k·Ts <= t (n at the end).
    k: u64,
    /// Number of controller samples n.
    n: u64,
    /// Applied motor input u held since the last sample.
    u: f64,
    /// Weight on bit in force, N.
    wob: f64,
    /// Speed reference in force at t, rad/s.
    speed_ref: Option<f64>,
    /// WOB set-point of the schedule at t (what a WOB command defaults to), N.
    wob_set_point: f64,
    /// Bit friction coefficients of the schedule in force (mu_s, mu_c at the last stop).
    bit: BitFriction,
    meas: Measurement,
    trace: TraceWriter,
    /// Node speeds go into the trace (a string solver, and `LoopOptions::record_nodes`).
    record_nodes: bool,
    /// The solver logs a motor torque of its own (the drive's inner loop): the trace's
    /// T_m and its integrals come from [`PlantSolver::motor_log`].
    motor_log: bool,
    done: bool,
    failed: bool,
    /// Commands held so far (controller updates).
    commands: u64,
    time_at_limit: f64,
    wob_time_at_limit: f64,
    /// When the set-up began (see [`Stepper::count_setup_from`]).
    setup_started: Instant,
    /// When the set-up was done (the stepping's wall time starts there).
    started: Instant,
    /// When the run reached its end or failed (the wall time stops there).
    ended: Option<Instant>,
}

impl<S: PlantSolver> Stepper<S> {
    /// A simulation of `setup` on `solver`, at t = 0 with the first measurement read.
    pub fn with_solver(setup: SimSetup, solver: S, opts: &LoopOptions) -> Result<Self, SimError> {
        let started = Instant::now();
        let n = setup.timing.samples();
        let mut y0 = [0.0; NY];
        y0[..4].copy_from_slice(&setup.initial);
        let step_times: Vec<f64> = setup.schedule.step_times().collect();
        let next_op = step_times.iter().position(|&a| a > 0.0).unwrap_or(step_times.len());
        // The operating point at t = 0 (steps with at == 0 included).
        let op0 = setup.schedule.at(0.0);
        let wob = if setup.wob_hoist.is_none() { op0.wob } else { setup.schedule.initial.wob };
        let mut sim = Stepper {
            sensors: Sensors::new(setup.sensors),
            exact_sensors: exact_sensors(&setup.sensors),
            torque: TorqueActuator::new(setup.torque),
            trace: TraceWriter::with_capacity(n as usize + 66),
            record_nodes: opts.record_nodes,
            motor_log: false,
            step_times,
            next_op,
            k: 0,
            n,
            u: 0.0,
            wob,
            speed_ref: op0.speed_ref,
            wob_set_point: op0.wob,
            bit: BitFriction { mu_s: op0.mu_s, mu_c: op0.mu_c, ..setup.bit },
            meas: Measurement {
                surface_speed: 0.0,
                surface_angle: 0.0,
                surface_torque: 0.0,
                motor_torque: 0.0,
                wob,
                bit_speed: None,
            },
            done: false,
            failed: false,
            commands: 0,
            time_at_limit: 0.0,
            wob_time_at_limit: 0.0,
            setup_started: started,
            started,
            ended: None,
            solver,
            setup,
        };
        let input = sim.held_input();
        sim.solver.reset(0.0, sim.setup.timing.duration, y0, input);
        sim.record_nodes &= sim.solver.string_node_speeds().is_some();
        sim.motor_log = sim.solver.motor_log().is_some();
        let t0 = sim.grid_time(0);
        sim.guard(|s| s.arrive(t0, 0))?;
        sim.started = Instant::now();
        Ok(sim)
    }

    /// Counts the set-up time from `t0` (when the caller began building the setup and the
    /// solver this stepper was made of) instead of from the stepper's own construction.
    pub fn count_setup_from(&mut self, t0: Instant) {
        self.setup_started = self.setup_started.min(t0);
    }

    /// What the sensors deliver at [`Stepper::t`] (noise and delay included).
    pub fn measurement(&self) -> Measurement {
        self.meas
    }

    /// The sample the next command is for (k, t_k and the speed reference in force).
    pub fn tick(&self) -> Tick {
        Tick { k: self.k, t: self.t(), speed_ref: self.speed_ref }
    }

    /// Current time, s.
    pub fn t(&self) -> f64 {
        self.solver.time()
    }

    /// Whether the run reached its duration (or failed): no further step.
    pub fn done(&self) -> bool {
        self.done || self.failed
    }

    /// Whether the run ended with an error.
    pub fn failed(&self) -> bool {
        self.failed
    }

    /// Number of controller samples of the run, n = floor(duration / Ts).
    pub fn samples(&self) -> u64 {
        self.n
    }

    /// The setup being simulated.
    pub fn setup(&self) -> &SimSetup {
        &self.setup
    }

    /// The trajectory recorded so far (a row per sample and per event).
    pub fn trace(&self) -> &Trace {
        self.trace.trace()
    }

    /// The plant solver (true state, modes, work counters).
    pub fn solver(&self) -> &S {
        &self.solver
    }

    /// The true plant at t (what no sensor corrupts): state, modes, string torque and
    /// the inputs in force.
    pub fn truth(&self) -> Truth {
        let y = self.solver.state();
        let modes = self.solver.modes();
        Truth {
            t: self.solver.time(),
            phi_r: y[ix::PHI_R],
            w_r: y[ix::W_R],
            phi_b: y[ix::PHI_B],
            w_b: y[ix::W_B],
            mode_r: modes.r,
            mode_b: modes.b,
            string_torque: self.solver.surface_torque(),
            u: self.u,
            wob: self.wob,
        }
    }

    /// Holds `cmd` over one controller sample [t_k, t_(k+1)) (the last interval ends at
    /// `duration`): the torque actuator's rate limit acts over Ts, the WOB hoist (when
    /// installed) takes `cmd.wob` as its set-point (the schedule's when `None`), events,
    /// schedule steps and delayed captures inside are exact. Returns the measurement at
    /// t_(k+1). A `cmd.wob` without a WOB actuator is ignored.
    pub fn step(&mut self, cmd: Command) -> Result<Measurement, SimError> {
        if self.done() {
            return Err(SimError::Finished { t: self.t() });
        }
        let ts = self.setup.timing.sample_time;
        let t_k = self.t();
        let interval = ts.min(self.setup.timing.duration - t_k);
        let k_next = self.k + 1;
        let t_next = self.grid_time(k_next);
        self.guard(|s| {
            s.hold(cmd, ts, interval)?;
            s.arrive(t_next, k_next)
        })?;
        Ok(self.meas)
    }

    /// Holds `cmd` from t to any `t_end` (t < t_end <= duration): co-simulation with a
    /// communication step that is not the scenario's sample time. Definitions then:
    /// the torque actuator's rate limit acts over the interval h = t_end - t
    /// (|u - u_prev| <= du_max·h) before the range; the WOB hoist takes one lag step of
    /// length h; ramps of the schedule move the WOB at the communication points; events
    /// and schedule steps inside are exact. The delayed bit-speed channel stays sampled
    /// on the scenario's grid: the reading at t_end is w_b(k·Ts - d) for the latest
    /// k·Ts <= t_end (held between grid samples); noise is drawn once per reading.
    pub fn advance_to(&mut self, t_end: f64, cmd: Command) -> Result<Measurement, SimError> {
        let t = self.t();
        let duration = self.setup.timing.duration;
        if self.done() {
            return Err(SimError::Finished { t });
        }
        if !(t_end > t && t_end <= duration * (1.0 + 1e-12)) {
            return Err(SimError::BadStep { t, t_end, duration });
        }
        let t_end = t_end.min(duration);
        let ts = self.setup.timing.sample_time;
        // The latest grid sample at or before t_end (within the grid's 1e-9 tolerance).
        let k_end = ((t_end / ts + 1e-9).floor() as u64).min(self.n);
        self.guard(|s| {
            s.hold(cmd, t_end - t, t_end - t)?;
            s.arrive(t_end, k_end)
        })?;
        Ok(self.meas)
    }

    /// Everything the run produced (the trace so far after a failure), with the
    /// diagnostics of the controller that closed the loop (none when the caller stepped
    /// it) and the update times of `timer`.
    pub fn into_output(mut self, controller: Option<&dyn Controller>, timer: UpdateTimer) -> RunOutput {
        let trace = self.trace.take();
        self.output(controller, timer, trace)
    }

    /// The output so far (with a copy of the trace) of a run stepped without a controller.
    pub fn snapshot(&self) -> RunOutput {
        self.output(None, UpdateTimer::new(false, 0), self.trace.trace().clone())
    }

    fn output(&self, controller: Option<&dyn Controller>, timer: UpdateTimer, trace: Trace) -> RunOutput {
        let cd = controller.map(|c| c.diagnostics()).unwrap_or_default();
        RunOutput {
            stats: self.solver.stats(),
            diagnostics: Diagnostics {
                updates: self.commands,
                update_times_us: timer.finish(),
                fallbacks: cd.fallbacks,
                time_at_limit: self.time_at_limit,
                wob_time_at_limit: self.wob_time_at_limit,
                controller: cd.values,
            },
            wall_seconds: self.ended.unwrap_or_else(Instant::now).saturating_duration_since(self.started).as_secs_f64(),
            setup_seconds: (self.started - self.setup_started).as_secs_f64(),
            warnings: Vec::new(),
            trace,
        }
    }

    /// The grid time of sample k: k·Ts, and `duration` for k = n.
    fn grid_time(&self, k: u64) -> f64 {
        if k < self.n {
            // k < n < 2^63: the signed conversion (one instruction) is exact and equal.
            k as i64 as f64 * self.setup.timing.sample_time
        } else {
            self.setup.timing.duration
        }
    }

    /// Runs `f`; an error ends the run, with a last row at the state where it failed (so
    /// that the trace shows what blew up).
    fn guard(&mut self, f: impl FnOnce(&mut Self) -> Result<(), SimError>) -> Result<(), SimError> {
        let r = f(self);
        if r.is_err() {
            self.failed = true;
            self.ended = Some(Instant::now());
            if self.trace.trace().t.last().is_none_or(|&t| t < self.solver.time()) {
                self.record(true);
            }
        }
        r
    }

    /// Applies `cmd` at t through the actuators and records the sample row. `rate_dt`:
    /// the interval of the rate limit and the WOB lag, s; `interval`: the interval
    /// counted for the time at a limit, s.
    fn hold(&mut self, cmd: Command, rate_dt: f64, interval: f64) -> Result<(), SimError> {
        if !cmd.u.is_finite() || cmd.wob.is_some_and(|w| !w.is_finite()) {
            return Err(SimError::BadCommand { controller: "command".to_string(), t: self.t() });
        }
        self.commands += 1;
        let applied = self.torque.apply(cmd.u, rate_dt);
        if applied.at_limit {
            self.time_at_limit += interval;
        }
        self.u = applied.value;
        if let Some(h) = &self.setup.wob_hoist {
            let w = h.step(self.wob, cmd.wob.unwrap_or(self.wob_set_point), rate_dt);
            if w.at_limit {
                self.wob_time_at_limit += rate_dt;
            }
            self.wob = w.value;
        }
        let _changed = self.solver.set_input(self.held_input()); // the sample row carries the new modes
        self.record(false);
        Ok(())
    }

    /// Integrates to `t_target` (grid sample `k`, n at the end) under the held input,
    /// through schedule steps and delayed captures; then checks the envelope and reads
    /// the sensors (at the end: records the last row).
    fn arrive(&mut self, t_target: f64, k: u64) -> Result<(), SimError> {
        let ts = self.setup.timing.sample_time;
        let at_end = k >= self.n && t_target >= self.setup.timing.duration;
        if at_end && self.n > 0 && t_target <= (self.n - 1) as f64 * ts {
            self.k = k;
            self.done = true;
            self.ended = Some(Instant::now());
            return Ok(());
        }
        // Intermediate stops up to t_target: schedule steps and delayed sensor captures.
        loop {
            let t_op = self.step_times.get(self.next_op).copied().filter(|&a| a < t_target);
            let t_cap = self.sensors.next_capture_before(t_target, ts, self.n);
            let t_next = match (t_op, t_cap) {
                (Some(a), Some(c)) => a.min(c),
                (Some(a), None) => a,
                (None, Some(c)) => c,
                (None, None) => break,
            };
            self.advance_solver(t_next)?;
            if t_cap == Some(t_next) {
                self.sensors.capture(self.solver.state()[ix::W_B]);
            }
            if t_op == Some(t_next) {
                self.next_op += 1;
                let op = self.setup.schedule.at(t_next);
                if self.setup.wob_hoist.is_none() {
                    self.wob = op.wob;
                }
                self.bit.mu_s = op.mu_s;
                self.bit.mu_c = op.mu_c;
                if self.solver.set_input(self.held_input()) {
                    self.record(true);
                }
            }
        }
        self.advance_solver(t_target)?;
        // Steps scheduled exactly at t_target act before the measurement; ramps move the
        // WOB once per sample.
        while self.step_times.get(self.next_op).is_some_and(|&a| a <= t_target) {
            self.next_op += 1;
        }
        if !self.setup.schedule.steps.is_empty() {
            // (Without steps the operating point stays the schedule's initial one, set
            // at construction.)
            let op = self.setup.schedule.at(t_target);
            if self.setup.wob_hoist.is_none() {
                self.wob = op.wob;
            }
            self.speed_ref = op.speed_ref;
            self.wob_set_point = op.wob;
            self.bit.mu_s = op.mu_s;
            self.bit.mu_c = op.mu_c;
        }
        self.k = k;
        let t_m = self.setup.plant.k_m * self.u;
        let now = self.solver.snapshot();
        check_envelope(&self.setup.envelope, t_target, &now.y, t_m)?;
        self.meas = measure(&now, &mut self.sensors, self.exact_sensors, k, t_m, self.wob);
        if at_end {
            self.push_row(&now, false);
            self.done = true;
            self.ended = Some(Instant::now());
        }
        Ok(())
    }

    fn record(&mut self, is_event: bool) {
        let now = self.solver.snapshot();
        self.push_row(&now, is_event);
    }

    #[inline]
    fn push_row(&mut self, p: &Snapshot, is_event: bool) {
        let motor = if self.motor_log { self.solver.motor_log() } else { None };
        let t_m = motor.map_or(self.setup.plant.k_m * self.u, |m| m.t_m);
        let held = Held { u: self.u, t_m, wob: self.wob };
        let nodes = if self.record_nodes { self.solver.string_node_speeds() } else { None };
        self.trace.push(p, held, is_event, nodes, motor.as_ref());
    }

    fn advance_solver(&mut self, t: f64) -> Result<(), SimError> {
        loop {
            match self.solver.advance(t)? {
                Stop::Reached => return Ok(()),
                Stop::Event { .. } | Stop::Extremum => self.record(true),
            }
        }
    }

    /// The input held from now on: the applied motor torque, the rotary friction, and
    /// the bit friction of the schedule's coefficients and the WOB in force.
    fn held_input(&self) -> HeldInput {
        HeldInput { t_m: self.setup.plant.k_m * self.u, rotary: self.setup.rotary, bit: self.bit.at_wob(self.wob) }
    }
}

/// Controller update times without a system call per sample. Each update is timed by a
/// tick counter read (the x86-64 time-stamp counter: one instruction, no clock call;
/// elsewhere the monotonic clock), converted to seconds per batch against the monotonic
/// clock (`Instant`); the thread's CPU clock (a system call) is read once per batch of up
/// to 64 updates or 200 µs. A batch in which the thread was off its CPU (wall time
/// exceeds CPU time by more than 5 µs: preempted by another process) is left out of the
/// statistics, so that the update times stay those of an unloaded CPU under load (the
/// same batches are kept whatever else runs); only when every batch was preempted are
/// they all kept. The first batch is the first update alone (it calibrates the 200 µs
/// limit in ticks).
#[derive(Debug)]
pub struct UpdateTimer {
    on: bool,
    kept: Vec<f64>,
    preempted: Vec<f64>,
    /// Tick counts of the updates of the open batch.
    batch: Vec<u64>,
    batch_wall: Instant,
    batch_ticks: u64,
    batch_cpu: f64,
    /// Ticks after which a batch closes (from the last batch's calibration).
    batch_tick_limit: u64,
}

/// Updates per batch of the [`UpdateTimer`].
const BATCH_UPDATES: usize = 64;
/// Wall time after which a batch of the [`UpdateTimer`] closes, s.
const BATCH_SECONDS: f64 = 200e-6;
/// Off-CPU time above which a batch counts as preempted, s.
const PREEMPTED_SECONDS: f64 = 5e-6;

/// A monotonic tick count: the time-stamp counter on x86-64 (invariant on the CPUs this
/// runs on; converted per batch, so its rate need not be known), else nanoseconds of
/// the monotonic clock.
#[inline(always)]
fn ticks() -> u64 {
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: RDTSC has no preconditions; it reads a counter.
        unsafe { core::arch::x86_64::_rdtsc() }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        static ORIGIN: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
        ORIGIN.get_or_init(Instant::now).elapsed().as_nanos() as u64
    }
}

impl UpdateTimer {
    /// A timer for about `samples` updates; `on = false` only counts them.
    pub fn new(on: bool, samples: u64) -> Self {
        let cap = if on { samples as usize } else { 0 };
        UpdateTimer {
            on,
            kept: Vec::with_capacity(cap),
            preempted: Vec::new(),
            batch: Vec::with_capacity(if on { BATCH_UPDATES } else { 0 }),
            batch_wall: Instant::now(),
            batch_ticks: ticks(),
            batch_cpu: if on { cpu_time::thread_cpu_seconds() } else { 0.0 },
            batch_tick_limit: 0,
        }
    }

    /// Runs (and, when on, times) one controller update.
    #[inline]
    pub fn time(&mut self, update: impl FnOnce() -> Command) -> Command {
        if !self.on {
            return update();
        }
        let t0 = ticks();
        let c = update();
        let t1 = ticks();
        self.batch.push(t1.saturating_sub(t0));
        if self.batch.len() >= BATCH_UPDATES || t1.wrapping_sub(self.batch_ticks) > self.batch_tick_limit {
            self.close_batch();
        }
        c
    }

    fn close_batch(&mut self) {
        let cpu = cpu_time::thread_cpu_seconds();
        let wall = self.batch_wall.elapsed().as_secs_f64();
        let now = ticks();
        let seconds_per_tick = wall / now.saturating_sub(self.batch_ticks).max(1) as f64;
        self.batch_tick_limit = (BATCH_SECONDS / seconds_per_tick) as u64;
        let off_cpu = wall - (cpu - self.batch_cpu);
        let to = if off_cpu > PREEMPTED_SECONDS { &mut self.preempted } else { &mut self.kept };
        to.extend(self.batch.drain(..).map(|n| n as f64 * seconds_per_tick * 1e6));
        self.batch_wall = Instant::now();
        self.batch_ticks = ticks();
        self.batch_cpu = cpu;
    }

    /// The update times, µs (empty when off).
    pub fn finish(mut self) -> Vec<f64> {
        if !self.batch.is_empty() {
            self.close_batch();
        }
        if self.kept.is_empty() {
            self.preempted
        } else {
            self.kept
        }
    }
}

/// The Karnopp band warning when the fixed step `h` (s) cannot resolve the band.
fn band_warning(setup: &SimSetup, h: f64) -> Option<String> {
    let worst = band_resolving_step(setup);
    (h > worst).then(|| {
        format!(
            "{}: sim.step = {h:e} s cannot resolve the Karnopp band (needs step <= D_v·J/T_s = {worst:e} s): \
                 an explicit step jumps over |w| < D_v and the bit may never stick; \
                 reduce sim.step or raise D_v, or use solver = \"event\"",
            setup.origin
        )
    })
}

/// Largest fixed step resolving the Karnopp band over the run (largest WOB of the
/// schedule): min over the ends of D_v·J/T_s, with J the end node's inertia on the string
/// (J_r + J_e/2 at node 0, J_b + J_e/2 at node N).
pub fn band_resolving_step(setup: &SimSetup) -> f64 {
    let mut worst = f64::INFINITY;
    let mut wobs = vec![setup.schedule.initial.wob];
    wobs.extend(setup.schedule.steps.iter().filter_map(|s| s.wob));
    if let Some(a) = &setup.wob_hoist {
        wobs.push(a.max);
    }
    let chain = setup.string.as_ref().map_or_else(|| Chain::two_inertia(&setup.plant), |sp| sp.chain());
    for (i, &w) in wobs.iter().enumerate() {
        let t = if i == 0 { 0.0 } else { setup.timing.duration };
        let input = HeldInput { t_m: 0.0, rotary: setup.rotary, bit: setup.bit_coefficients_at(t).at_wob(w) };
        worst = worst.min(ChainFixedStepSolver::max_resolving_step(&chain, &input));
    }
    worst
}

/// Divergence check at a sample: a non-finite state, or a speed or the applied torque
/// outside the envelope, is a typed failure naming the time, quantity and value.
#[inline]
fn check_envelope(env: &Envelope, t: f64, y: &[f64; NY], t_m: f64) -> Result<(), SimError> {
    // The common case in five comparisons; the named checks only when one fails. With
    // a limit capped at f64::MAX, |v| <= limit is "finite and within" (NaN fails it).
    let cap = |limit: f64| if limit >= f64::MAX { f64::MAX } else { limit };
    let (speed, torque) = (cap(env.speed), cap(env.torque));
    if y[ix::W_R].abs() <= speed
        && y[ix::W_B].abs() <= speed
        && t_m.abs() <= torque
        && y[ix::PHI_R].abs() <= f64::MAX
        && y[ix::PHI_B].abs() <= f64::MAX
    {
        return Ok(());
    }
    outside_envelope(env, t, y, t_m)
}

/// The failure of [`check_envelope`]: the first quantity outside the envelope.
#[cold]
#[inline(never)]
fn outside_envelope(env: &Envelope, t: f64, y: &[f64; NY], t_m: f64) -> Result<(), SimError> {
    let checks = [
        ("surface speed w_r (rad/s)", y[ix::W_R], env.speed),
        ("bit speed w_b (rad/s)", y[ix::W_B], env.speed),
        ("motor torque T_m (N·m)", t_m, env.torque),
        ("surface angle phi_r (rad)", y[ix::PHI_R], f64::INFINITY),
        ("bit angle phi_b (rad)", y[ix::PHI_B], f64::INFINITY),
    ];
    for (quantity, value, limit) in checks {
        if !value.is_finite() || value.abs() > limit {
            return Err(SimError::Diverged { t, quantity, value, limit });
        }
    }
    Ok(())
}

/// The calling thread's CPU time, so that controller update times do not include
/// preemption by other processes (a loaded machine adds scheduler ticks to wall time).
pub mod cpu_time {
    /// CPU seconds consumed by the calling thread (CLOCK_THREAD_CPUTIME_ID; 0 where the
    /// clock is unavailable).
    pub fn thread_cpu_seconds() -> f64 {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: clock_gettime writes one timespec into the valid pointer given.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        if rc == 0 {
            ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
        } else {
            0.0
        }
    }
}
