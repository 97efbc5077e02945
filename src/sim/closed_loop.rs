//! THE loop, written once: at each sample instant measure, call the controller once,
//! apply the actuator limits, hold the command (zero-order hold) and let the plant
//! solver integrate to the next stop. Schedule steps (WOB, formation) and delayed
//! sensor captures are stops too, so a transport delay is exact for any value.
//!
//! Sample instants are t_k = k·Ts (no accumulated drift). The controller is called
//! for k = 0 .. n-1 (n = floor(duration / Ts)); the last row is written at `duration`.

use std::collections::VecDeque;
use std::time::Instant;

use super::integrator::Settings;
use super::noise::Gaussian;
use super::solver::{EventSolver, FixedStepSolver, PlantSolver, SolverStats, Stop};
use super::trace::{Row, Trace};
use crate::control::{Command, ControlContext, Controller, Measurement, Tick};
use crate::error::SimError;
use crate::plant::drillstring::ix;
use crate::plant::{HeldInput, NY};
use crate::scenario::{ScenarioSpec, SolverKind};

/// Options of a run that are not part of the scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopOptions {
    /// Time every controller update (two clock reads per sample). Default true.
    pub time_updates: bool,
}

impl Default for LoopOptions {
    fn default() -> Self {
        Self { time_updates: true }
    }
}

/// Per-run diagnostics from the loop and the controller.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Diagnostics {
    /// Number of controller updates.
    pub updates: u64,
    /// Wall time of each update, µs (empty when not timed).
    pub update_times_us: Vec<f64>,
    /// Fallbacks reported by the controller (e.g. failed QP solves).
    pub fallbacks: u64,
    /// Time during which the torque actuator was at a limit (range bound, full rate, or
    /// the command clamped by the loop), s.
    pub time_at_limit: f64,
    /// Time during which the WOB actuator was at its band or rate limit, s.
    pub wob_time_at_limit: f64,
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

/// The nominal context handed to controllers, from the scenario: the `[nominal]` values
/// where the scenario gives them (plant-model mismatch), else the true plant's.
pub fn control_context(spec: &ScenarioSpec) -> ControlContext {
    let bit0 = spec.nominal_bit().at_wob(spec.operation.wob);
    let rotary = spec.nominal_rotary();
    ControlContext {
        plant: spec.nominal_plant(),
        rotary_friction: (rotary.t_s, rotary.t_c),
        bit_friction: (bit0.t_s, bit0.t_c),
        rotary_law: rotary,
        bit_law: spec.nominal_bit(),
        sample_time: spec.sim.sample_time,
        speed_ref: spec.operation.speed_ref,
        wob: spec.operation.wob,
        u_range: (spec.actuator.u_min, spec.actuator.u_max),
        du_max: spec.actuator.du_max,
        bit_speed_delay: spec.sensors.bit_speed.map(|b| b.delay),
        wob_actuator: spec.wob_actuator.map(|w| crate::control::WobLimits {
            time_constant: w.time_constant,
            rate_limit: w.rate_limit,
            min: w.min,
            max: w.max,
        }),
    }
}

/// Runs a scenario with a controller, using the scenario's solver.
pub fn run(spec: &ScenarioSpec, controller: &mut dyn Controller, opts: &LoopOptions) -> Result<RunOutput, SimError> {
    match spec.sim.solver {
        SolverKind::Event => {
            let settings = Settings { rtol: spec.sim.rtol, atol: spec.sim.atol, ..Settings::default() };
            let mut s = EventSolver::new(spec.plant, settings);
            run_with(&mut s, spec, controller, opts)
        }
        SolverKind::FixedStep => {
            let h = spec.sim.step.unwrap_or(spec.sim.sample_time);
            let mut s = FixedStepSolver::new(spec.plant, h);
            let mut out = run_with(&mut s, spec, controller, opts)?;
            let worst = band_resolving_step(spec);
            if h > worst {
                out.warnings.insert(
                    0,
                    format!(
                        "{}: sim.step = {h:e} s cannot resolve the Karnopp band (needs step <= D_v·J/T_s = {worst:e} s): \
                         an explicit step jumps over |w| < D_v and the bit may never stick; \
                         reduce sim.step or raise D_v, or use solver = \"event\"",
                        spec.file
                    ),
                );
            }
            Ok(out)
        }
    }
}

/// Largest fixed step resolving the Karnopp band over the run (largest WOB of the schedule).
pub fn band_resolving_step(spec: &ScenarioSpec) -> f64 {
    let mut worst = f64::INFINITY;
    let mut wobs = vec![spec.operation.wob];
    wobs.extend(spec.operation.steps.iter().filter_map(|s| s.wob));
    if let Some(a) = &spec.wob_actuator {
        wobs.push(a.max);
    }
    for (i, &w) in wobs.iter().enumerate() {
        let t = if i == 0 { 0.0 } else { spec.sim.duration };
        let input = HeldInput { t_m: 0.0, rotary: spec.rotary, bit: spec.bit_coefficients_at(t).at_wob(w) };
        worst = worst.min(FixedStepSolver::max_resolving_step(&spec.plant, &input));
    }
    worst
}

struct LoopState<'a> {
    spec: &'a ScenarioSpec,
    trace: Trace,
    u: f64,
    wob: f64,
}

impl LoopState<'_> {
    fn record<S: PlantSolver>(&mut self, s: &S, is_event: bool) {
        let y = s.state();
        let row = Row {
            t: s.time(),
            y,
            u: self.u,
            wob: self.wob,
            string_torque: s.surface_torque(),
            modes: s.modes(),
            e_stored: s.stored_energy(),
        };
        self.trace.push(&row, self.spec.plant.k_m, is_event);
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
            t_m: self.spec.plant.k_m * self.u,
            rotary: self.spec.rotary,
            bit: self.spec.bit_coefficients_at(t).at_wob(self.wob),
        }
    }
}

/// Runs the loop with a given plant solver.
pub fn run_with<S: PlantSolver>(
    solver: &mut S,
    spec: &ScenarioSpec,
    controller: &mut dyn Controller,
    opts: &LoopOptions,
) -> Result<RunOutput, SimError> {
    let start = Instant::now();
    let ts = spec.sim.sample_time;
    let duration = spec.sim.duration;
    let n = spec.sim.samples();
    let ctx = control_context(spec);
    controller.reset(&ctx)?;

    let mut y0 = [0.0; NY];
    y0[..4].copy_from_slice(&spec.initial);
    let rows_hint = (n as usize + 2).saturating_mul(1) + 64;
    let mut st = LoopState { spec, trace: Trace::with_capacity(rows_hint), u: 0.0, wob: spec.operation.wob };
    let mut diag = Diagnostics::default();
    if opts.time_updates {
        diag.update_times_us.reserve(n as usize);
    }
    let mut noise = Gaussian::new(spec.sensors.seed);
    let delay = spec.sensors.bit_speed.map(|b| b.delay);
    let mut captures: VecDeque<f64> = VecDeque::new();
    let mut next_capture: u64 = 0;
    let mut next_op = spec.operation.steps.iter().position(|s| s.at > 0.0).unwrap_or(spec.operation.steps.len());
    let mut u_prev = 0.0_f64;
    let mut started = false;

    // The operating point at t = 0 (steps with at == 0 included).
    let op0 = spec.operating_point_at(0.0);
    if spec.wob_actuator.is_none() {
        st.wob = op0.wob;
    }
    solver.reset(0.0, duration, y0, st.held_input(0.0));

    for k in 0..=n {
        let t_k = if k < n { k as f64 * ts } else { duration };
        if k == n && n > 0 && t_k <= (n - 1) as f64 * ts {
            break;
        }
        // Intermediate stops up to t_k: schedule steps and delayed sensor captures.
        loop {
            let t_op = spec.operation.steps.get(next_op).map(|s| s.at).filter(|&a| a < t_k);
            let t_cap = delay.and_then(|d| {
                let c = next_capture as f64 * ts - d;
                (next_capture < n && c <= t_k).then_some(c.max(0.0))
            });
            let t_next = match (t_op, t_cap) {
                (Some(a), Some(c)) => a.min(c),
                (Some(a), None) => a,
                (None, Some(c)) => c,
                (None, None) => break,
            };
            st.advance(solver, t_next)?;
            if t_cap == Some(t_next) {
                captures.push_back(solver.state()[ix::W_B]);
                next_capture += 1;
            }
            if t_op == Some(t_next) {
                next_op += 1;
                if spec.wob_actuator.is_none() {
                    st.wob = spec.operating_point_at(t_next).wob;
                }
                if solver.set_input(st.held_input(t_next)) {
                    st.record(solver, true);
                }
            }
        }
        st.advance(solver, t_k)?;
        // Steps scheduled exactly at t_k act before the measurement.
        while spec.operation.steps.get(next_op).is_some_and(|s| s.at <= t_k) {
            next_op += 1;
            if spec.wob_actuator.is_none() {
                st.wob = spec.operating_point_at(t_k).wob;
            }
        }
        if k < n {
            let y = solver.state();
            let op = spec.operating_point_at(t_k);
            let bit_speed = spec.sensors.bit_speed.map(|b| {
                let w = captures.pop_front().unwrap_or(y[ix::W_B]);
                w + noise.sample(b.noise_std)
            });
            let m = Measurement {
                surface_speed: y[ix::W_R] + noise.sample(spec.sensors.surface_speed_noise_std),
                surface_angle: y[ix::PHI_R],
                surface_torque: solver.surface_torque()
                    + noise.sample(spec.sensors.surface_torque_noise_std),
                motor_torque: spec.plant.k_m * st.u,
                wob: st.wob,
                bit_speed,
            };
            let tick = Tick { k, t: t_k, speed_ref: op.speed_ref };
            let cmd: Command = if opts.time_updates {
                let t0 = Instant::now();
                let c = controller.update(tick, &m);
                diag.update_times_us.push(t0.elapsed().as_secs_f64() * 1e6);
                c
            } else {
                controller.update(tick, &m)
            };
            diag.updates += 1;
            if !cmd.u.is_finite() || cmd.wob.is_some_and(|w| !w.is_finite()) {
                return Err(SimError::BadCommand { controller: controller.name().to_string(), t: t_k });
            }
            // Torque actuator: rate limit against the previous applied input, then range.
            let a = &spec.actuator;
            let mut u = cmd.u;
            if started || a.du_max.is_finite() {
                let du = a.du_max * ts;
                u = u.clamp(u_prev - du, u_prev + du);
            }
            u = u.clamp(a.u_min, a.u_max);
            // At a limit: the loop had to clamp the command, or the applied input sits on
            // a range bound or moved by the full rate limit (controllers that saturate
            // their own output, as they should, never ask for more than the actuator gives).
            let tol = 1e-9 * u.abs().max(1.0);
            let on_range = (u - a.u_min).abs() <= tol || (a.u_max - u).abs() <= tol;
            let on_rate = a.du_max.is_finite() && (u - u_prev).abs() >= a.du_max * ts - tol;
            if (u - cmd.u).abs() > 1e-12 * cmd.u.abs().max(1.0) || on_range || on_rate {
                diag.time_at_limit += ts.min(duration - t_k);
            }
            started = true;
            u_prev = u;
            st.u = u;
            // WOB actuator: first-order lag towards the set-point, rate-limited, banded,
            // advanced once per sample (the hoist is slow against Ts).
            if let Some(w) = &spec.wob_actuator {
                let sp = cmd.wob.unwrap_or(op.wob);
                let alpha = 1.0 - (-ts / w.time_constant).exp();
                let step = alpha * (sp - st.wob);
                let lim = w.rate_limit * ts;
                let clamped = step.clamp(-lim, lim);
                let next = (st.wob + clamped).clamp(w.min, w.max);
                if (next - (st.wob + step)).abs() > 1e-12 * st.wob.abs().max(1.0) {
                    diag.wob_time_at_limit += ts;
                }
                st.wob = next;
            }
            let changed = solver.set_input(st.held_input(t_k));
            let _ = changed; // the sample row below carries the new modes
        }
        st.record(solver, false);
    }
    diag.fallbacks = controller.diagnostics().fallbacks;
    Ok(RunOutput {
        trace: st.trace,
        stats: solver.stats(),
        diagnostics: diag,
        wall_seconds: start.elapsed().as_secs_f64(),
        warnings: Vec::new(),
    })
}
