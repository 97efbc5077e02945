//! `mpc`: constrained model predictive control of the top-drive torque, solved by
//! Clarabel every sample, with offset-free Kalman estimation from the surface signals
//! (and, optionally, the delayed downhole bit speed).
//!
//! - [`model`]: the reduced slip model (11) with the corrected linearisation (16), the
//!   affine Coulomb terms and a bit-torque disturbance; exact ZOH discretisation.
//! - [`estimator`]: steady-state Kalman filter (DARE), delay by state augmentation.
//! - [`qp`]: condensed QP (move blocking, hard u and du bounds, soft w_b >= w_min),
//!   Clarabel solver built once, q and b updated each sample.
//!
//! Everything plant-specific is derived from the [`ControlContext`] (nominal plant,
//! friction levels, sample time, speed reference, actuator limits), so a controller file
//! works on any scenario. The context carries friction *levels* only, so the model uses
//! Coulomb slip laws (slopes d_r = d_b = 0); the disturbance state absorbs the rest.
//!
//! Failure handling: a solve whose status is not `Solved` (or whose solution is not
//! finite) applies the next move of the previous plan; once that plan is used up, a
//! safe fallback (the model's holding input for the reference, rate-limited and
//! clipped to the bounds). Each such sample counts in [`Controller::fallbacks`].

pub mod estimator;
pub mod model;
pub mod qp;

use serde::Deserialize;

use self::estimator::{Estimator, NoiseModel};
use self::model::{torsional_period, PredictionModel, DIST};
use self::qp::{geometric_blocks, Qp, QpDesign, SolveInfo, SolverOptions, WobDesign};
use super::{Command, ControlContext, ControlError, Controller, ControllerDiagnostics, Measurement, Requirements, Tick};
use crate::error::ParamError;
use clarabel::solver::SolverStatus;

fn d_horizon_periods() -> f64 {
    1.2
}
fn d_moves() -> usize {
    10
}
fn d_q_bit() -> f64 {
    1.0
}
fn d_q_surface() -> f64 {
    0.1
}
fn d_r_move() -> f64 {
    1e-3
}
fn d_slack_linear() -> f64 {
    10.0
}
fn d_slack_quadratic() -> f64 {
    100.0
}
fn d_bit_speed_min() -> f64 {
    0.3
}
fn d_soft_points() -> usize {
    5
}
fn d_u_max_factor() -> f64 {
    2.5
}
fn d_du_max_factor() -> f64 {
    1.0
}
fn d_q_wob() -> f64 {
    0.1
}
fn d_r_wob() -> f64 {
    1e-3
}

/// Kalman-filter noise levels, relative to the plant's scales (speed scale w_s = the
/// speed reference, torque scale T_s = T_s,r + T_s,b), all optional.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorSpec {
    /// Surface-speed noise std / w_s. Default 0.01.
    pub speed_noise: f64,
    /// Surface-torque noise std / T_s. Default 0.01.
    pub torque_noise: f64,
    /// Bit-speed noise std / w_s. Default 0.02.
    pub bit_speed_noise: f64,
    /// Process torque noise on each inertia / T_s, per sqrt(Hz). Default 0.01.
    pub process_torque: f64,
    /// Disturbance random-walk rate / T_s, per sqrt(s). Default 1.0.
    pub disturbance_rate: f64,
}

impl Default for EstimatorSpec {
    fn default() -> Self {
        Self {
            speed_noise: 0.01,
            torque_noise: 0.01,
            bit_speed_noise: 0.02,
            process_torque: 0.01,
            disturbance_rate: 1.0,
        }
    }
}

/// Clarabel settings of the controller file (`[solver]`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSpec {
    /// Absolute gap tolerance. Default 1e-6.
    pub tol_gap_abs: f64,
    /// Relative gap tolerance. Default 1e-6.
    pub tol_gap_rel: f64,
    /// Feasibility tolerance. Default 1e-6.
    pub tol_feas: f64,
    /// Iteration limit. Default 50.
    pub max_iter: u32,
    /// Time limit per solve, s. Default 1.0: a safety net only; the budget that shapes
    /// results is `max_iter`, because a wall-clock limit that binds makes a run depend
    /// on machine load (same input, same output).
    pub time_limit: f64,
}

impl Default for SolverSpec {
    fn default() -> Self {
        let d = SolverOptions::default();
        Self {
            tol_gap_abs: d.tol_gap_abs,
            tol_gap_rel: d.tol_gap_rel,
            tol_feas: d.tol_feas,
            max_iter: d.max_iter,
            time_limit: d.time_limit,
        }
    }
}

/// `kind = "mpc"`. All fields optional; defaults in brackets.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcSpec {
    /// Horizon N in samples [ceil(horizon_periods · torsional period / Ts)].
    #[serde(default)]
    pub horizon: Option<usize>,
    /// Horizon in torsional periods of the nominal model when `horizon` is unset [1.2].
    #[serde(default = "d_horizon_periods")]
    pub horizon_periods: f64,
    /// Number of input moves M (geometric move blocking, first block one sample) [10].
    #[serde(default = "d_moves")]
    pub moves: usize,
    /// Explicit block lengths in samples (overrides `moves`; the sum sets the horizon).
    #[serde(default)]
    pub blocks: Option<Vec<usize>>,
    /// Weight on bit-speed tracking [1].
    #[serde(default = "d_q_bit")]
    pub q_bit: f64,
    /// Weight on surface-speed tracking [0.1].
    #[serde(default = "d_q_surface")]
    pub q_surface: f64,
    /// Weight on input moves (scaled by the torque scale) [1e-3].
    #[serde(default = "d_r_move")]
    pub r_move: f64,
    /// Soft lower bound on the predicted bit speed, fraction of the reference [0.3].
    #[serde(default = "d_bit_speed_min")]
    pub bit_speed_min: f64,
    /// Linear slack penalty [10].
    #[serde(default = "d_slack_linear")]
    pub slack_linear: f64,
    /// Quadratic slack penalty [100].
    #[serde(default = "d_slack_quadratic")]
    pub slack_quadratic: f64,
    /// Prediction steps carrying the soft bound (evenly spaced) [5].
    #[serde(default = "d_soft_points")]
    pub soft_points: usize,
    /// Lower input bound (intersected with the actuator's) [max(actuator u_min, 0)].
    #[serde(default)]
    pub u_min: Option<f64>,
    /// Upper input bound [min(actuator u_max, u_max_factor·(T_s,r + T_s,b)/k_m)].
    #[serde(default)]
    pub u_max: Option<f64>,
    /// Default upper bound in units of the breakaway input (T_s,r + T_s,b)/k_m [2.5].
    #[serde(default = "d_u_max_factor")]
    pub u_max_factor: f64,
    /// Rate bound |du/dt|, input units per second [min(actuator du_max, du_max_factor·(u_max - u_min) per s)].
    #[serde(default)]
    pub du_max: Option<f64>,
    /// Default rate bound in input ranges per second [1].
    #[serde(default = "d_du_max_factor")]
    pub du_max_factor: f64,
    /// Use the downhole bit-speed sensor [false].
    #[serde(default)]
    pub use_bit_speed: bool,
    /// Override of the bit-speed channel's delay, s (rounded to whole samples) [the
    /// scenario's sensor delay, `ControlContext::bit_speed_delay`, 0 when it has none].
    #[serde(default)]
    pub bit_speed_delay: Option<f64>,
    /// Move the WOB too, within the scenario's `[actuators.wob]` band and rate (needs a
    /// WOB actuator) [false]. The model gains the bit friction beta·(Wob - Wob_0) with
    /// beta = T_c,b/Wob_0 from the context.
    #[serde(default)]
    pub use_wob: bool,
    /// Weight on the WOB deviation from the nominal (scale: the nominal WOB) [0.1].
    #[serde(default = "d_q_wob")]
    pub q_wob: f64,
    /// Weight on WOB moves (scale: the nominal WOB) [1e-3].
    #[serde(default = "d_r_wob")]
    pub r_wob: f64,
    /// Kalman filter noise levels.
    #[serde(default)]
    pub estimator: EstimatorSpec,
    /// Clarabel settings.
    #[serde(default)]
    pub solver: SolverSpec,
}

impl MpcSpec {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ParamError> {
        let pos = |k: &str, v: f64| ParamError::check(k, v, v > 0.0, "must be finite and > 0");
        let nonneg = |k: &str, v: f64| ParamError::check(k, v, v >= 0.0, "must be finite and >= 0");
        if let Some(n) = self.horizon {
            ParamError::check("horizon", n as f64, n >= 1, "must be >= 1 sample")?;
        }
        pos("horizon_periods", self.horizon_periods)?;
        ParamError::check("moves", self.moves as f64, self.moves >= 1, "must be >= 1")?;
        if let Some(b) = &self.blocks {
            ParamError::check(
                "blocks",
                b.len() as f64,
                !b.is_empty() && b.iter().all(|&x| x >= 1),
                "must be a non-empty list of lengths >= 1",
            )?;
        }
        nonneg("q_bit", self.q_bit)?;
        nonneg("q_surface", self.q_surface)?;
        pos("r_move", self.r_move)?;
        ParamError::check(
            "bit_speed_min",
            self.bit_speed_min,
            (0.0..1.0).contains(&self.bit_speed_min),
            "must be in [0, 1) (fraction of the reference)",
        )?;
        nonneg("slack_linear", self.slack_linear)?;
        pos("slack_quadratic", self.slack_quadratic)?;
        ParamError::check("soft_points", self.soft_points as f64, self.soft_points >= 1, "must be >= 1")?;
        if let Some(v) = self.u_min {
            ParamError::check("u_min", v, true, "must be finite")?;
        }
        if let Some(v) = self.u_max {
            ParamError::check("u_max", v, self.u_min.is_none_or(|l| v > l), "must be finite and > u_min")?;
        }
        pos("u_max_factor", self.u_max_factor)?;
        if let Some(v) = self.du_max {
            pos("du_max", v)?;
        }
        pos("du_max_factor", self.du_max_factor)?;
        nonneg("q_wob", self.q_wob)?;
        pos("r_wob", self.r_wob)?;
        if let Some(v) = self.bit_speed_delay {
            nonneg("bit_speed_delay", v)?;
        }
        let e = &self.estimator;
        pos("estimator.speed_noise", e.speed_noise)?;
        pos("estimator.torque_noise", e.torque_noise)?;
        pos("estimator.bit_speed_noise", e.bit_speed_noise)?;
        nonneg("estimator.process_torque", e.process_torque)?;
        pos("estimator.disturbance_rate", e.disturbance_rate)?;
        let s = &self.solver;
        pos("solver.tol_gap_abs", s.tol_gap_abs)?;
        pos("solver.tol_gap_rel", s.tol_gap_rel)?;
        pos("solver.tol_feas", s.tol_feas)?;
        ParamError::check("solver.max_iter", s.max_iter as f64, s.max_iter >= 1, "must be >= 1")?;
        pos("solver.time_limit", s.time_limit)?;
        Ok(())
    }

    /// Needs a speed reference; the bit-speed sensor when `use_bit_speed`.
    pub fn requires(&self) -> Requirements {
        Requirements { bit_speed: self.use_bit_speed, speed_ref: true, wob_actuator: self.use_wob }
    }
}

/// Run statistics of the MPC (beyond the loop's diagnostics).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MpcStats {
    /// Solves attempted.
    pub solves: u64,
    /// Fallbacks (status other than Solved, or a non-finite solution).
    pub fallbacks: u64,
    /// Fallbacks that used the previous plan.
    pub plan_fallbacks: u64,
    /// Fallbacks that used the safe holding input.
    pub safe_fallbacks: u64,
    /// Interior-point iterations summed over the solves.
    pub iterations: u64,
    /// Largest soft-constraint slack of a solved plan, rad/s.
    pub max_slack: f64,
    /// Solved samples with a slack above 1e-6 rad/s.
    pub slack_active: u64,
    /// Slack of the last solved plan, rad/s.
    pub last_slack: f64,
    /// Failed solves by Clarabel status code (`SolverStatus as usize`: 4 AlmostSolved, 7 MaxIterations,
    /// 8 MaxTime, 9 NumericalError, 10 InsufficientProgress).
    pub failures_by_status: [u64; 13],
    /// Failed solves that stopped before their first iteration (time or data problems
    /// before the solve started; see `qp::reset_accumulating_timers`).
    pub zero_iteration_failures: u64,
    /// Clarabel solve time summed over the solves, s.
    pub solve_time_total: f64,
    /// Largest Clarabel solve time of one solve, s.
    pub solve_time_max: f64,
}

/// The MPC controller.
pub struct Mpc {
    name: String,
    spec: MpcSpec,
    model: Option<PredictionModel>,
    estimator: Option<Estimator>,
    qp: Option<Qp>,
    /// Per-sample input plan of the last solved QP, from its first sample.
    plan: Vec<f64>,
    /// Index in `plan` of the input for the current sample.
    plan_pos: usize,
    moves: Vec<f64>,
    y: [f64; 3],
    stats: MpcStats,
    last_info: Option<SolveInfo>,
    speed_ref: f64,
    bounds: (f64, f64, f64),
    last_u: f64,
    /// WOB input: (nominal Wob_0, lag factor alpha = 1 - exp(-Ts/tau)) when in use.
    wob: Option<(f64, f64)>,
    /// Per-sample plan of the applied WOB deviation (with `plan`).
    wob_plan: Vec<f64>,
}

impl std::fmt::Debug for Mpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpc").field("name", &self.name).field("stats", &self.stats).finish()
    }
}

impl Mpc {
    /// A controller from its spec (built for a plant on [`Controller::reset`]).
    pub fn new(name: &str, spec: MpcSpec) -> Self {
        Self {
            name: name.to_string(),
            spec,
            model: None,
            estimator: None,
            qp: None,
            plan: Vec::new(),
            plan_pos: 0,
            moves: Vec::new(),
            y: [0.0; 3],
            stats: MpcStats::default(),
            last_info: None,
            speed_ref: 1.0,
            bounds: (0.0, 1.0, 1.0),
            last_u: 0.0,
            wob: None,
            wob_plan: Vec::new(),
        }
    }

    /// Statistics of the run so far.
    pub fn stats(&self) -> MpcStats {
        self.stats
    }

    /// The prediction model (after reset).
    pub fn model(&self) -> Option<&PredictionModel> {
        self.model.as_ref()
    }

    /// The estimator (after reset).
    pub fn estimator(&self) -> Option<&Estimator> {
        self.estimator.as_ref()
    }

    /// The QP (after reset).
    pub fn qp(&self) -> Option<&Qp> {
        self.qp.as_ref()
    }

    /// The QP, mutable (tests solve it directly).
    pub fn qp_mut(&mut self) -> Option<&mut Qp> {
        self.qp.as_mut()
    }

    /// The per-sample input plan of the last solved QP.
    pub fn plan(&self) -> &[f64] {
        &self.plan
    }

    /// Info of the last solve.
    pub fn last_solve(&self) -> Option<SolveInfo> {
        self.last_info
    }

    /// Effective hard bounds (u_min, u_max, du_max·Ts).
    pub fn bounds(&self) -> (f64, f64, f64) {
        self.bounds
    }

    /// The QP design the spec gives on `ctx` (bounds, blocks, weights, scales).
    pub fn design(spec: &MpcSpec, ctx: &ControlContext, model: &PredictionModel) -> QpDesign {
        let ts = ctx.sample_time;
        let t_scale =
            (ctx.rotary_friction.0 + ctx.bit_friction.0).max(ctx.rotary_friction.1 + ctx.bit_friction.1).max(1e-12);
        let w_scale = ctx.speed_ref.filter(|r| *r > 0.0).unwrap_or(1.0);
        let k_m = ctx.plant.k_m;
        let u_min = spec.u_min.unwrap_or(0.0).max(ctx.u_range.0);
        let u_max_default = u_min.max(0.0) + spec.u_max_factor * t_scale / k_m;
        let u_max = spec.u_max.unwrap_or(u_max_default).min(ctx.u_range.1);
        let u_max = if u_max > u_min { u_max } else { u_min + 1e-9 * t_scale.max(1.0) };
        let du = spec.du_max.unwrap_or(spec.du_max_factor * (u_max - u_min)).min(ctx.du_max);
        let blocks = match &spec.blocks {
            Some(b) => b.clone(),
            None => {
                let n = spec
                    .horizon
                    .unwrap_or_else(|| (spec.horizon_periods * torsional_period(model) / ts).ceil().max(1.0) as usize);
                geometric_blocks(n, spec.moves)
            }
        };
        QpDesign {
            blocks,
            q_bit: spec.q_bit,
            q_surface: spec.q_surface,
            r_move: spec.r_move,
            slack_linear: spec.slack_linear,
            slack_quadratic: spec.slack_quadratic,
            bit_speed_min_frac: spec.bit_speed_min,
            soft_points: spec.soft_points,
            u_min,
            u_max,
            du_step: du * ts,
            speed_scale: w_scale,
            input_scale: t_scale / k_m,
            solver: SolverOptions {
                tol_gap_abs: spec.solver.tol_gap_abs,
                tol_gap_rel: spec.solver.tol_gap_rel,
                tol_feas: spec.solver.tol_feas,
                max_iter: spec.solver.max_iter,
                time_limit: spec.solver.time_limit,
            },
            wob: match (spec.use_wob, &ctx.wob_actuator) {
                (true, Some(w)) => Some(WobDesign {
                    nominal: ctx.wob,
                    min: w.min,
                    max: w.max,
                    step: w.rate_limit * ts,
                    q_wob: spec.q_wob,
                    r_wob: spec.r_wob,
                }),
                _ => None,
            },
        }
    }

    /// The estimator noise model the spec gives on `ctx`.
    pub fn noise(spec: &MpcSpec, ctx: &ControlContext) -> NoiseModel {
        noise_model(&spec.estimator, ctx)
    }

    /// The prediction model the spec gives on `ctx` (with the WOB input when `use_wob`
    /// and the scenario has a WOB actuator).
    pub fn prediction_model(spec: &MpcSpec, ctx: &ControlContext, omega0: f64) -> PredictionModel {
        let model = PredictionModel::from_context(ctx, omega0);
        if spec.use_wob && ctx.wob_actuator.is_some() && ctx.wob > 0.0 {
            model.with_wob_gain(ctx.bit_friction.1 / ctx.wob)
        } else {
            model
        }
    }
}

/// The estimator noise model of `e` on `ctx` (levels relative to the plant's scales).
pub fn noise_model(e: &EstimatorSpec, ctx: &ControlContext) -> NoiseModel {
    {
        let t_scale = (ctx.rotary_friction.0 + ctx.bit_friction.0).max(1e-12);
        let w_scale = ctx.speed_ref.filter(|r| *r > 0.0).unwrap_or(1.0);
        NoiseModel {
            speed: e.speed_noise * w_scale,
            torque: e.torque_noise * t_scale,
            bit_speed: e.bit_speed_noise * w_scale,
            process_torque: e.process_torque * t_scale,
            disturbance_rate: e.disturbance_rate * t_scale,
        }
    }
}

impl Mpc {
    /// The command for torque `u` and, with the WOB input, the set-point that makes the
    /// hoist (lag factor alpha per sample) apply the planned WOB deviation `v_next` from
    /// `v_prev` in one sample; without a plan (safe fallback) the nominal WOB.
    fn command(&self, u: f64, v_prev: f64, v_next: Option<f64>) -> Command {
        let Some((w0, alpha)) = self.wob else { return Command::torque(u) };
        let sp = match v_next {
            Some(v) if v.is_finite() && alpha > 0.0 => w0 + v_prev + (v - v_prev) / alpha,
            _ => w0,
        };
        Command { u, wob: Some(if sp.is_finite() { sp } else { w0 }) }
    }

    /// The per-sample plan of the applied WOB deviation of the last solved QP (empty or
    /// zeros without the WOB input).
    pub fn wob_plan(&self) -> &[f64] {
        &self.wob_plan
    }

    fn safe_input(&self, u_prev: f64) -> f64 {
        let (lo, hi, du) = self.bounds;
        let hold = match (&self.model, &self.estimator) {
            (Some(m), Some(e)) => m.holding_input(self.speed_ref, e.state()[DIST]),
            _ => u_prev,
        };
        let hold = if hold.is_finite() { hold } else { u_prev };
        let base = if u_prev.is_finite() { u_prev } else { lo.max(0.0).min(hi) };
        hold.clamp(base - du, base + du).clamp(lo, hi)
    }
}

impl Controller for Mpc {
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(&mut self, ctx: &ControlContext) -> Result<(), ControlError> {
        let r = ctx.speed_ref.filter(|r| *r > 0.0).unwrap_or(1.0);
        self.speed_ref = r;
        let model = Self::prediction_model(&self.spec, ctx, r);
        let design = Self::design(&self.spec, ctx, &model);
        self.wob = match (&design.wob, &ctx.wob_actuator) {
            (Some(w), Some(a)) => Some((w.nominal, 1.0 - (-ctx.sample_time / a.time_constant).exp())),
            _ => None,
        };
        self.wob_plan.clear();
        self.bounds = (design.u_min, design.u_max, design.du_step);
        let delay = self.spec.use_bit_speed.then(|| {
            let d = self.spec.bit_speed_delay.or(ctx.bit_speed_delay).unwrap_or(0.0);
            (d / ctx.sample_time).round() as usize
        });
        let est = Estimator::new(&model, &Self::noise(&self.spec, ctx), delay);
        let qp = Qp::new(&model, design);
        self.moves = vec![0.0; qp.variables()];
        self.plan.clear();
        self.plan_pos = 0;
        self.stats = MpcStats::default();
        self.last_info = None;
        self.last_u = 0.0;
        self.model = Some(model);
        self.estimator = Some(est);
        self.qp = Some(qp);
        Ok(())
    }

    fn update(&mut self, tick: Tick, y: &Measurement) -> Command {
        let (Some(model), Some(est), Some(_)) = (&self.model, &mut self.estimator, &self.qp) else {
            return Command::torque(0.0);
        };
        // The input applied over the last interval (after the actuator's limits); a
        // non-finite reading is replaced by the last command.
        let u_meas = y.motor_torque / model.params.k_m;
        let u_prev = if u_meas.is_finite() { u_meas } else { self.last_u };
        // The WOB applied over the last interval, as a deviation from the nominal.
        let v_prev = match self.wob {
            Some((w0, _)) if y.wob.is_finite() => y.wob - w0,
            _ => 0.0,
        };
        self.y[0] = y.surface_speed;
        self.y[1] = y.surface_torque;
        let ny = est.outputs();
        if ny == 3 {
            self.y[2] = y.bit_speed.unwrap_or(y.surface_speed);
        }
        let finite = self.y[..ny].iter().all(|v| v.is_finite());
        if est.is_initialised() {
            if finite {
                est.update_wob(u_prev, v_prev, &self.y[..ny]);
            } else {
                est.predict_wob(u_prev, v_prev); // a bad reading: model prediction only
            }
        } else if finite {
            est.initialise(model, &self.y[..ny]);
        }
        if let Some(r) = tick.speed_ref.filter(|r| *r > 0.0 && r.is_finite()) {
            self.speed_ref = r;
        }
        if !est.is_initialised() {
            self.stats.fallbacks += 1;
            self.stats.safe_fallbacks += 1;
            let u = self.safe_input(u_prev);
            self.last_u = u;
            return self.command(u, v_prev, None);
        }
        let x0 = est.state();
        let qp = self.qp.as_mut().expect("qp built");
        let info = if x0.iter().all(|v| v.is_finite()) && u_prev.is_finite() {
            qp.solve_wob(&x0, u_prev, v_prev, self.speed_ref, &mut self.moves)
        } else {
            SolveInfo::not_attempted()
        };
        self.stats.solves += 1;
        self.stats.iterations += info.iterations as u64;
        self.stats.solve_time_total += info.solve_time;
        self.stats.solve_time_max = self.stats.solve_time_max.max(info.solve_time);
        self.last_info = Some(info);
        let ok = info.status == SolverStatus::Solved && self.moves.iter().all(|v| v.is_finite());
        let (lo, hi, du) = self.bounds;
        if ok {
            self.stats.max_slack = self.stats.max_slack.max(info.slack);
            self.stats.last_slack = info.slack;
            if info.slack > 1e-6 {
                self.stats.slack_active += 1;
            }
            // Per-sample plan.
            let blocks = &qp.design().blocks;
            let m = blocks.len();
            let with_wob = self.moves.len() > m;
            self.plan.clear();
            self.wob_plan.clear();
            let (mut u, mut v) = (u_prev, v_prev);
            for (j, &len) in blocks.iter().enumerate() {
                u += self.moves[j];
                if with_wob {
                    v += self.moves[m + j];
                }
                for _ in 0..len {
                    self.plan.push(u);
                    self.wob_plan.push(v);
                }
            }
            self.plan_pos = 0;
            // Guard the solver's tolerance: never command outside the hard bounds.
            let u0 = self.plan[0].clamp(u_prev - du, u_prev + du).clamp(lo, hi);
            self.last_u = u0;
            let v0 = self.wob_plan[0];
            return self.command(u0, v_prev, Some(v0));
        }
        self.stats.fallbacks += 1;
        self.stats.failures_by_status[(info.status as usize).min(12)] += 1;
        if info.iterations == 0 {
            self.stats.zero_iteration_failures += 1;
        }
        self.plan_pos += 1;
        let (u, v) = if self.plan_pos < self.plan.len() {
            self.stats.plan_fallbacks += 1;
            (
                self.plan[self.plan_pos].clamp(u_prev - du, u_prev + du).clamp(lo, hi),
                self.wob_plan.get(self.plan_pos).copied(),
            )
        } else {
            self.stats.safe_fallbacks += 1;
            (self.safe_input(u_prev), None)
        };
        let u = if u.is_finite() { u } else { lo.max(0.0).min(hi) };
        self.last_u = u;
        self.command(u, v_prev, v)
    }

    fn diagnostics(&self) -> ControllerDiagnostics {
        ControllerDiagnostics { fallbacks: self.stats.fallbacks, values: Vec::new() }
    }
}
