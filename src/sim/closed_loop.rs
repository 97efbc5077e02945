//! THE loop, written once: at each sample instant measure, call the controller once,
//! apply the actuator limits, hold the command (zero-order hold) and let the plant
//! solver integrate to the next stop. Schedule steps (WOB, formation) and delayed
//! sensor captures are stops too, so a transport delay is exact for any value.
//!
//! Sample instants are t_k = k·Ts (no accumulated drift). The controller is called
//! for k = 0 .. n-1 (n = floor(duration / Ts)); the last row is written at `duration`.

use std::time::Instant;

use super::actuators::TorqueActuator;
use super::chain_fixed::ChainFixedStepSolver;
use super::integrator::Settings;
use super::sensors::{Sensors, TrueSignals};
use super::setup::{Envelope, SimSetup, SolverSetup};
use super::solver::{EventSolver, FixedStepSolver, PlantSolver, SolverStats, Stop};
use super::string_solver::ChainSolver;
use super::trace::{Row, Trace};
use crate::control::{Command, ControlContext, Controller, Measurement, Tick};
use crate::error::SimError;
use crate::plant::drillstring::ix;
use crate::plant::{BitFriction, HeldInput, NY};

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
    /// Wall time of the simulation itself (no file I/O), s.
    pub wall_seconds: f64,
    /// Warnings for the user (e.g. a fixed step that cannot resolve the Karnopp band).
    pub warnings: Vec<String>,
}

/// Runs a setup with a controller, using the setup's solver. The controller is reset
/// with `ctx` (what the controller is told: the nominal plant) before the first sample.
pub fn run(
    setup: &SimSetup,
    controller: &mut dyn Controller,
    ctx: &ControlContext,
    opts: &LoopOptions,
) -> Result<RunOutput, SimError> {
    if let Some(sp) = setup.string.as_ref().filter(|sp| sp.well.is_some()) {
        return super::well_solver::run_well(sp, setup, controller, ctx, opts);
    }
    if let Some(sp) = &setup.string {
        return match setup.solver {
            SolverSetup::FixedStep { h } => {
                let mut s = ChainFixedStepSolver::for_string(sp, h);
                let out = run_with(&mut s, setup, controller, ctx, opts)?;
                Ok(with_band_warning(out, setup, h))
            }
            // "event" and "exact" both run the string on its exact Taylor solver.
            SolverSetup::Event { .. } | SolverSetup::Exact => {
                let mut s = ChainSolver::for_string(sp);
                run_with(&mut s, setup, controller, ctx, opts)
            }
        };
    }
    match setup.solver {
        SolverSetup::Exact => {
            let mut s = ChainSolver::two_inertia(&setup.plant);
            run_with(&mut s, setup, controller, ctx, opts)
        }
        SolverSetup::Event { rtol, atol } => {
            let settings = Settings { rtol, atol, ..Settings::default() };
            let mut s = EventSolver::new(setup.plant, settings);
            run_with(&mut s, setup, controller, ctx, opts)
        }
        SolverSetup::FixedStep { h } => {
            let mut s = FixedStepSolver::new(setup.plant, h);
            let out = run_with(&mut s, setup, controller, ctx, opts)?;
            Ok(with_band_warning(out, setup, h))
        }
    }
}

/// Puts the Karnopp band warning first when the fixed step `h` (s) cannot resolve the band.
fn with_band_warning(mut out: RunOutput, setup: &SimSetup, h: f64) -> RunOutput {
    let worst = band_resolving_step(setup);
    if h > worst {
        out.warnings.insert(
            0,
            format!(
                "{}: sim.step = {h:e} s cannot resolve the Karnopp band (needs step <= D_v·J/T_s = {worst:e} s): \
                 an explicit step jumps over |w| < D_v and the bit may never stick; \
                 reduce sim.step or raise D_v, or use solver = \"event\"",
                setup.origin
            ),
        );
    }
    out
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
    let chain = setup.string.as_ref().map(|sp| sp.chain());
    for (i, &w) in wobs.iter().enumerate() {
        let t = if i == 0 { 0.0 } else { setup.timing.duration };
        let input = HeldInput { t_m: 0.0, rotary: setup.rotary, bit: setup.bit_coefficients_at(t).at_wob(w) };
        let step = match &chain {
            Some(c) => ChainFixedStepSolver::max_resolving_step(c, &input),
            None => FixedStepSolver::max_resolving_step(&setup.plant, &input),
        };
        worst = worst.min(step);
    }
    worst
}

impl SimSetup {
    /// Bit friction coefficients in force at `t` (the schedule's mu_s, mu_c).
    pub fn bit_coefficients_at(&self, t: f64) -> BitFriction {
        let p = self.schedule.at(t);
        BitFriction { mu_s: p.mu_s, mu_c: p.mu_c, ..self.bit }
    }
}

struct LoopState<'a> {
    setup: &'a SimSetup,
    trace: Trace,
    u: f64,
    wob: f64,
    /// [`LoopOptions::record_nodes`].
    record_nodes: bool,
}

impl LoopState<'_> {
    fn record<S: PlantSolver>(&mut self, s: &S, is_event: bool) {
        let row = Row {
            t: s.time(),
            y: s.state(),
            u: self.u,
            wob: self.wob,
            string_torque: s.surface_torque(),
            modes: s.modes(),
            e_stored: s.stored_energy(),
        };
        let k_m = self.setup.plant.k_m;
        match s.string_node_speeds().filter(|_| self.record_nodes) {
            Some(w) => self.trace.push_with_nodes(&row, k_m, is_event, w),
            None => self.trace.push(&row, k_m, is_event),
        }
    }

    fn advance<S: PlantSolver>(&mut self, s: &mut S, t: f64) -> Result<(), SimError> {
        loop {
            match s.advance(t)? {
                Stop::Reached => return Ok(()),
                Stop::Event { .. } | Stop::Extremum => self.record(s, true),
            }
        }
    }

    fn held_input(&self, t: f64) -> HeldInput {
        HeldInput {
            t_m: self.setup.plant.k_m * self.u,
            rotary: self.setup.rotary,
            bit: self.setup.bit_coefficients_at(t).at_wob(self.wob),
        }
    }
}

/// Divergence check at a sample: a non-finite state, or a speed or the applied torque
/// outside the envelope, is a typed failure naming the time, quantity and value.
fn check_envelope(env: &Envelope, t: f64, y: &[f64; NY], t_m: f64) -> Result<(), SimError> {
    // The common case in a few comparisons; the named checks below only when one fails.
    let within = |v: f64, limit: f64| v.is_finite() && v.abs() <= limit;
    if within(y[ix::W_R], env.speed)
        && within(y[ix::W_B], env.speed)
        && within(t_m, env.torque)
        && y[ix::PHI_R].is_finite()
        && y[ix::PHI_B].is_finite()
    {
        return Ok(());
    }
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

/// Runs the loop with a given plant solver.
pub fn run_with<S: PlantSolver>(
    solver: &mut S,
    setup: &SimSetup,
    controller: &mut dyn Controller,
    ctx: &ControlContext,
    opts: &LoopOptions,
) -> Result<RunOutput, SimError> {
    let start = Instant::now();
    let ts = setup.timing.sample_time;
    let duration = setup.timing.duration;
    let n = setup.timing.samples();
    controller.reset(ctx)?;

    let mut y0 = [0.0; NY];
    y0[..4].copy_from_slice(&setup.initial);
    let schedule = &setup.schedule;
    let step_times: Vec<f64> = schedule.step_times().collect();
    let mut st = LoopState {
        setup,
        trace: Trace::with_capacity(n as usize + 66),
        u: 0.0,
        wob: schedule.initial.wob,
        record_nodes: opts.record_nodes,
    };
    let mut diag = Diagnostics::default();
    if opts.time_updates {
        diag.update_times_us.reserve(n as usize);
    }
    let mut sensors = Sensors::new(setup.sensors);
    let mut torque = TorqueActuator::new(setup.torque);
    let mut next_op = step_times.iter().position(|&a| a > 0.0).unwrap_or(step_times.len());

    // The operating point at t = 0 (steps with at == 0 included).
    if setup.wob_hoist.is_none() {
        st.wob = schedule.at(0.0).wob;
    }
    solver.reset(0.0, duration, y0, st.held_input(0.0));

    for k in 0..=n {
        let t_k = if k < n { k as f64 * ts } else { duration };
        if k == n && n > 0 && t_k <= (n - 1) as f64 * ts {
            break;
        }
        // Intermediate stops up to t_k: schedule steps and delayed sensor captures.
        loop {
            let t_op = step_times.get(next_op).copied().filter(|&a| a < t_k);
            let t_cap = sensors.next_capture_before(t_k, ts, n);
            let t_next = match (t_op, t_cap) {
                (Some(a), Some(c)) => a.min(c),
                (Some(a), None) => a,
                (None, Some(c)) => c,
                (None, None) => break,
            };
            st.advance(solver, t_next)?;
            if t_cap == Some(t_next) {
                sensors.capture(solver.state()[ix::W_B]);
            }
            if t_op == Some(t_next) {
                next_op += 1;
                if setup.wob_hoist.is_none() {
                    st.wob = schedule.at(t_next).wob;
                }
                if solver.set_input(st.held_input(t_next)) {
                    st.record(solver, true);
                }
            }
        }
        st.advance(solver, t_k)?;
        // Steps scheduled exactly at t_k act before the measurement; ramps move the
        // WOB once per sample.
        while step_times.get(next_op).is_some_and(|&a| a <= t_k) {
            next_op += 1;
        }
        let op = schedule.at(t_k);
        if setup.wob_hoist.is_none() {
            st.wob = op.wob;
        }
        let y = solver.state();
        check_envelope(&setup.envelope, t_k, &y, setup.plant.k_m * st.u)?;
        if k < n {
            let r = sensors.read(TrueSignals {
                surface_speed: y[ix::W_R],
                surface_torque: solver.surface_torque(),
                bit_speed: y[ix::W_B],
            });
            let m = Measurement {
                surface_speed: r.surface_speed,
                surface_angle: y[ix::PHI_R],
                surface_torque: r.surface_torque,
                motor_torque: setup.plant.k_m * st.u,
                wob: st.wob,
                bit_speed: r.bit_speed,
            };
            let tick = Tick { k, t: t_k, speed_ref: op.speed_ref };
            let cmd: Command = if opts.time_updates {
                let t0 = cpu_time::thread_cpu_seconds();
                let c = controller.update(tick, &m);
                diag.update_times_us.push((cpu_time::thread_cpu_seconds() - t0) * 1e6);
                c
            } else {
                controller.update(tick, &m)
            };
            diag.updates += 1;
            if !cmd.u.is_finite() || cmd.wob.is_some_and(|w| !w.is_finite()) {
                return Err(SimError::BadCommand { controller: controller.name().to_string(), t: t_k });
            }
            let applied = torque.apply(cmd.u, ts);
            if applied.at_limit {
                diag.time_at_limit += ts.min(duration - t_k);
            }
            st.u = applied.value;
            if let Some(h) = &setup.wob_hoist {
                let w = h.step(st.wob, cmd.wob.unwrap_or(op.wob), ts);
                if w.at_limit {
                    diag.wob_time_at_limit += ts;
                }
                st.wob = w.value;
            }
            let _changed = solver.set_input(st.held_input(t_k)); // the sample row carries the new modes
        }
        st.record(solver, false);
    }
    let cd = controller.diagnostics();
    diag.fallbacks = cd.fallbacks;
    diag.controller = cd.values;
    Ok(RunOutput {
        trace: st.trace,
        stats: solver.stats(),
        diagnostics: diag,
        wall_seconds: start.elapsed().as_secs_f64(),
        warnings: Vec::new(),
    })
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
