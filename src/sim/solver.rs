//! Plant solvers behind one interface ([`PlantSolver`]), and the exact event-driven
//! solver of the two-inertia model (the default). The paper's literal fixed-step Karnopp
//! scheme is [`super::chain_fixed::ChainFixedStepSolver`], on the 2-DOF model too (the
//! one-element chain).
//!
//! Solvers advance the plant under a held input and say why they stopped
//! ([`Stop::Reached`] the requested time, or [`Stop::Event`] at a mode switch), in the
//! manner of diffsol's `TstopReached` / `RootFound`. The closed loop is written once
//! against [`PlantSolver`].

use super::events::{first_crossing, real_roots, GuardKind, GuardSet};
use super::integrator::{Counters, Dopri5, Rhs, Settings, Step, StepFailure};
use crate::error::SimError;
use crate::plant::drillstring::ix;
use crate::plant::{Drillstring, HeldInput, Mode, Modes, PlantParams, NY};

/// Why an advance returned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stop {
    /// The requested time was reached.
    Reached,
    /// The bit speed has a local extremum at the solver's time (no mode change, no
    /// restart): reported so that the trace records exact speed extrema.
    Extremum,
    /// A mode switch happened at time `t` (the solver's time is now `t`).
    Event {
        /// Time of the switch, s.
        t: f64,
        /// Modes before.
        before: Modes,
        /// Modes after.
        after: Modes,
    },
}

/// Work done by a solver.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SolverStats {
    /// Integration steps taken (accepted steps; fixed steps for RK4).
    pub steps: u64,
    /// Rejected adaptive steps.
    pub rejected: u64,
    /// Right-hand-side evaluations.
    pub rhs: u64,
    /// Mode switches.
    pub events: u64,
    /// Integrator restarts (held input changed, or an event).
    pub restarts: u64,
}

/// A solver of the hybrid plant under a piecewise-constant held input.
pub trait PlantSolver {
    /// Starts at (t0, y0) under `input`; the run will not go beyond `t_end`.
    /// Returns the initial modes (stuck where |T_e| <= T_s at rest).
    fn reset(&mut self, t0: f64, t_end: f64, y0: [f64; NY], input: HeldInput) -> Modes;
    /// Changes the held input at the current time. Returns true when the modes
    /// changed as a result (e.g. a stuck table released by a torque step).
    fn set_input(&mut self, input: HeldInput) -> bool;
    /// Advances towards `t_stop`, stopping early at a mode switch.
    fn advance(&mut self, t_stop: f64) -> Result<Stop, SimError>;
    /// Current time, s.
    fn time(&self) -> f64;
    /// Current integrated vector.
    fn state(&self) -> [f64; NY];
    /// Current modes.
    fn modes(&self) -> Modes;
    /// Work counters.
    fn stats(&self) -> SolverStats;
    /// The held input in force.
    fn input(&self) -> HeldInput;
    /// Torque in the top of the string (what a surface torque sensor reads), N·m: for
    /// the two-inertia model k(phi_r - phi_b) + c(w_r - w_b), eq. (6).
    fn surface_torque(&self) -> f64;
    /// Energy stored in the plant (kinetic + elastic), J, at the current state.
    fn stored_energy(&self) -> f64;
    /// Speeds of the n-element string's nodes w_0..w_N at the current time, rad/s (node 0
    /// the top drive, equal to w_r; node N the bit, equal to w_b), recorded in the trace
    /// and written as extra CSV columns. `None` (the default) for the two-inertia model,
    /// whose two speeds are in [`PlantSolver::state`].
    fn string_node_speeds(&self) -> Option<&[f64]> {
        None
    }
    /// Time, state, modes, string torque and stored energy in one call (what the loop
    /// records and measures at a stop: one dynamic call through a boxed solver, not five).
    #[inline]
    fn snapshot(&self) -> Snapshot {
        Snapshot {
            t: self.time(),
            y: self.state(),
            modes: self.modes(),
            string_torque: self.surface_torque(),
            e_stored: self.stored_energy(),
        }
    }
    /// The motor torque of a plant whose motor torque is not the held input's (the top
    /// drive's inner loop, [`super::drive_loop`]), with its integrals since the reset and
    /// its peak since the previous call (which starts the next peak); `None` (the
    /// default) when the motor torque is the held input's T_m.
    fn motor_log(&mut self) -> Option<MotorLog> {
        None
    }
}

/// The motor torque of a drive that sets it between the loop's stops
/// ([`PlantSolver::motor_log`]): piecewise constant over the drive's sub-steps.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotorLog {
    /// Motor torque applied from now on, N·m.
    pub t_m: f64,
    /// ∫ T_m dt since the reset, N·m·s.
    pub integral: f64,
    /// ∫ T_m² dt since the reset, N²·m²·s.
    pub square_integral: f64,
    /// max |T_m| over the torques applied for a positive time since the previous call,
    /// N·m (0 when no time passed).
    pub peak: f64,
}

/// The plant at a solver's current time ([`PlantSolver::snapshot`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    /// Time, s.
    pub t: f64,
    /// Integrated vector (phi_r, w_r, phi_b, w_b, E_in, E_visc, E_fric).
    pub y: [f64; NY],
    /// Modes in force.
    pub modes: Modes,
    /// Torque in the top of the string, N·m ([`PlantSolver::surface_torque`]).
    pub string_torque: f64,
    /// Stored (kinetic + elastic) energy, J ([`PlantSolver::stored_energy`]).
    pub e_stored: f64,
}

/// The plant in fixed modes, as an [`Rhs`] for the integrator.
struct ModeRhs<'a> {
    plant: &'a Drillstring,
    modes: Modes,
}

impl Rhs<NY> for ModeRhs<'_> {
    #[inline(always)]
    fn eval(&self, y: &[f64; NY], dy: &mut [f64; NY]) {
        self.plant.rhs(self.modes, y, dy)
    }
}

fn state4(y: &[f64; NY]) -> [f64; 4] {
    [y[0], y[1], y[2], y[3]]
}

/// Consistent modes at a state: a slipping inertia keeps its direction while w != 0;
/// at w = 0 an inertia is stuck if |T_e| <= T_s and otherwise slips towards T_e.
pub fn consistent_modes(plant: &Drillstring, y: &[f64], prev: Option<Modes>) -> Modes {
    let te = plant.external_torques(y);
    let pick = Mode::consistent;
    Modes {
        r: pick(y[ix::W_R], te.0, plant.input.rotary.t_s, prev.map(|m| m.r)),
        b: pick(y[ix::W_B], te.1, plant.input.bit.t_s, prev.map(|m| m.b)),
    }
}

/// The exact event-driven solver: DOPRI5 within a mode, guards located on the dense
/// output and polished with exact partial steps, modes switched at the events.
///
/// Sample instants where the held input does not change do not restart the
/// integrator: the state there comes from the dense output and integration goes on
/// with the same step. When the input does change, the state at that instant is
/// recomputed with an exact (5th-order) partial step from the start of the current
/// step, and integration restarts there.
#[derive(Debug, Clone)]
pub struct EventSolver {
    params: PlantParams,
    plant: Drillstring,
    modes: Modes,
    t: f64,
    t_end: f64,
    y: [f64; NY],
    /// Current accepted step covering t, and the earliest guard crossing in it.
    step: Option<(Step<NY>, Option<(f64, usize)>)>,
    /// Times of bit-speed extrema inside the current step, ascending; `ext_next` is
    /// the first not yet reported.
    ext: [f64; 3],
    ext_n: usize,
    ext_next: usize,
    guards: GuardSet,
    integ: Dopri5,
    k1: Option<[f64; NY]>,
    events: u64,
    restarts: u64,
    switches_since_reached: usize,
    /// True after the held input changed: the next steps are cut to land exactly on
    /// the next stop, where the input is likely to change again (closed loop), so that
    /// no partial step is needed to restart there.
    land_on_stops: bool,
    /// Largest number of mode switches allowed between two reached stops.
    pub max_switches: usize,
    /// Consecutive accepted steps whose proposal projects more than [`STEP_BUDGET`]
    /// steps to the end of the run.
    over_budget: usize,
}

/// Step budget of the event solver: a run whose step proposals, for
/// [`OVER_BUDGET_STEPS`] accepted steps in a row, would need more than this many steps
/// to reach its end fails as [`SimError::Stiff`] instead of running for hours. The
/// shipped scenarios take 10^3-10^5 steps; 10^7 DOPRI5 steps of the 2-DOF model cost
/// about 2 s.
pub const STEP_BUDGET: f64 = 1e7;

/// Accepted steps in a row over [`STEP_BUDGET`] before the run is declared stiff: a few
/// small steps around an event or a breakaway are normal, a hundred in a row are not.
pub const OVER_BUDGET_STEPS: usize = 100;

/// The fastest rate of the linear part of model (4), 1/s, as text naming its
/// parameters: the largest of c·(1/J_r + 1/J_b) (the coupling damper), c_r/J_r, c_b/J_b
/// (the end dampers) and ω = sqrt(k·(1/J_r + 1/J_b)) (the spring's relative mode). An
/// explicit method's step is bounded by its stability region (DOPRI5: h·λ <= 3.3 on the
/// negative real axis), so the rate sets the smallest step a stiff run needs.
pub fn fastest_rate(p: &PlantParams) -> (f64, String) {
    let inv = 1.0 / p.j_r + 1.0 / p.j_b;
    let rates = [
        (p.c * inv, format!("c·(1/J_r + 1/J_b) with c = {:e}, J_r = {:e}, J_b = {:e}", p.c, p.j_r, p.j_b)),
        (p.c_r / p.j_r, format!("c_r/J_r with c_r = {:e}, J_r = {:e}", p.c_r, p.j_r)),
        (p.c_b / p.j_b, format!("c_b/J_b with c_b = {:e}, J_b = {:e}", p.c_b, p.j_b)),
        (
            (p.k * inv).sqrt(),
            format!("sqrt(k·(1/J_r + 1/J_b)) with k = {:e}, J_r = {:e}, J_b = {:e}", p.k, p.j_r, p.j_b),
        ),
    ];
    let (rate, what) = rates.into_iter().max_by(|a, b| a.0.total_cmp(&b.0)).expect("four rates");
    (rate, format!("{what}: {rate:.3e} 1/s"))
}

impl EventSolver {
    /// A solver for `params` with integrator settings.
    pub fn new(params: PlantParams, settings: Settings) -> Self {
        let input = HeldInput { t_m: 0.0, rotary: crate::plant::Friction::none(), bit: crate::plant::Friction::none() };
        let plant = Drillstring { p: params, input };
        let modes = Modes { r: Mode::Stuck, b: Mode::Stuck };
        EventSolver {
            params,
            plant,
            modes,
            t: 0.0,
            t_end: f64::INFINITY,
            y: [0.0; NY],
            step: None,
            ext: [0.0; 3],
            ext_n: 0,
            ext_next: 0,
            guards: GuardSet::for_modes(&plant, modes),
            integ: Dopri5::new(settings),
            k1: None,
            events: 0,
            restarts: 0,
            switches_since_reached: 0,
            land_on_stops: false,
            max_switches: 1000,
            over_budget: 0,
        }
    }

    fn rhs(&self) -> ModeRhs<'_> {
        ModeRhs { plant: &self.plant, modes: self.modes }
    }

    /// Drops the current step, committing the exact state at self.t.
    fn commit_exact(&mut self) {
        if let Some((s, _)) = self.step.take() {
            if self.t > s.t0 && self.t < s.t1() {
                let f = ModeRhs { plant: &self.plant, modes: self.modes };
                self.y = self.integ.partial_step(&f, &s.y0, &s.k1, self.t - s.t0);
            } else if self.t >= s.t1() {
                self.y = s.y1;
            } else {
                self.y = s.y0;
            }
        }
        self.k1 = None;
    }

    fn set_modes(&mut self, modes: Modes) {
        self.modes = modes;
        self.guards = GuardSet::for_modes(&self.plant, modes);
        self.k1 = None;
    }

    fn earliest_crossing(&self, s: &Step<NY>, theta_lo: f64) -> Option<(f64, usize)> {
        let mut best: Option<(f64, usize)> = None;
        for (i, g) in self.guards.active().iter().enumerate() {
            let p = s.functional_poly(&g.a, g.b);
            if let Some(th) = first_crossing(&p, theta_lo, g.eps) {
                if best.is_none_or(|(b, _)| th < b) {
                    best = Some((th, i));
                }
            }
        }
        best.map(|(th, i)| (s.t0 + th * s.h, i))
    }

    /// Interior local extrema of the bit speed on the dense output of `s`
    /// (sign changes of dw_b/dθ, a cubic), for exact speed extrema in the trace.
    fn find_extrema(&mut self, s: &Step<NY>) {
        self.ext_n = 0;
        self.ext_next = 0;
        if self.modes.b == Mode::Stuck {
            return;
        }
        let p = s.functional_poly(&[0.0, 0.0, 0.0, 1.0], 0.0);
        let dp = [p[1], 2.0 * p[2], 3.0 * p[3], 4.0 * p[4], 0.0];
        // Cheap rejection: the derivative keeps one sign on [0, 1].
        let lo = super::events::bernstein_max(&[-dp[0], -dp[1], -dp[2], -dp[3], 0.0]);
        let hi = super::events::bernstein_max(&dp);
        if lo < 0.0 || hi < 0.0 {
            return;
        }
        let mut r = [0.0; 4];
        let n = real_roots(&dp, 3, 0.0, 1.0, &mut r);
        let d = |x: f64| dp[0] + x * (dp[1] + x * (dp[2] + x * dp[3]));
        for &th in &r[..n] {
            if th <= 0.0 || th >= 1.0 || self.ext_n >= 3 {
                continue;
            }
            let e = 1e-7;
            if (d((th - e).max(0.0)) < 0.0) != (d((th + e).min(1.0)) < 0.0) {
                self.ext[self.ext_n] = s.t0 + th * s.h;
                self.ext_n += 1;
            }
        }
    }

    /// State at an event time inside step `s`, polished by Newton on exact partial steps.
    fn locate(&mut self, s: &Step<NY>, mut tau: f64, gi: usize) -> (f64, [f64; NY]) {
        let g = self.guards.g[gi];
        let plant = self.plant;
        let f = ModeRhs { plant: &plant, modes: self.modes };
        let mut y = self.integ.partial_step(&f, &s.y0, &s.k1, tau - s.t0);
        for _ in 0..3 {
            let mut dy = [0.0; NY];
            f.eval(&y, &mut dy);
            self.integ.counters.rhs += 1;
            let rate = g.rate(&dy);
            if rate == 0.0 {
                break;
            }
            let dt = -g.value(&y) / rate;
            let new_tau = (tau + dt).clamp(self.t.max(s.t0), s.t1());
            if (new_tau - tau).abs() < 1e-15 * tau.abs().max(1.0) {
                break;
            }
            tau = new_tau;
            y = self.integ.partial_step(&f, &s.y0, &s.k1, tau - s.t0);
        }
        (tau, y)
    }

    /// Applies the transition of guard `kind` at state y; returns the new modes.
    fn transition(&self, kind: GuardKind, y: &mut [f64; NY]) -> Modes {
        use super::events::Body;
        let (t_e, t_s) = match kind {
            GuardKind::ZeroSpeed(body) => {
                let wi = if body == Body::Rotary { ix::W_R } else { ix::W_B };
                y[wi] = 0.0;
                let te = self.plant.external_torques(y);
                match body {
                    Body::Rotary => (te.0, self.plant.input.rotary.t_s),
                    Body::Bit => (te.1, self.plant.input.bit.t_s),
                }
            }
            GuardKind::Release(..) => (0.0, 0.0),
        };
        kind.next_modes(self.modes, t_e, t_s)
    }

    fn failure(&self, e: StepFailure) -> SimError {
        match e {
            StepFailure::Underflow { h } => SimError::StepUnderflow { t: self.t, h, state: state4(&self.y) },
            StepFailure::NonFinite => SimError::NonFinite { t: self.t, state: state4(&self.y) },
        }
    }
}

impl PlantSolver for EventSolver {
    fn reset(&mut self, t0: f64, t_end: f64, y0: [f64; NY], input: HeldInput) -> Modes {
        self.plant = Drillstring { p: self.params, input };
        self.t = t0;
        self.t_end = t_end;
        self.y = y0;
        self.step = None;
        self.integ.h_next = None;
        self.integ.counters = Counters::default();
        self.events = 0;
        self.restarts = 0;
        self.switches_since_reached = 0;
        self.land_on_stops = false;
        self.over_budget = 0;
        let modes = consistent_modes(&self.plant, &y0, None);
        self.set_modes(modes);
        modes
    }

    fn set_input(&mut self, input: HeldInput) -> bool {
        if input == self.plant.input {
            // The input held: let steps run past the stops again (dense output there).
            self.land_on_stops = false;
            return false;
        }
        self.commit_exact();
        self.restarts += 1;
        self.land_on_stops = true;
        self.plant.input = input;
        let modes = consistent_modes(&self.plant, &self.y, Some(self.modes));
        let changed = modes != self.modes;
        if changed {
            self.events += 1;
        }
        self.set_modes(modes);
        changed
    }

    fn advance(&mut self, t_stop: f64) -> Result<Stop, SimError> {
        loop {
            // Consume the current step, if any.
            if let Some((s, ev)) = &self.step {
                let ev = *ev;
                let horizon = ev.map_or(t_stop, |(tau, _)| tau.min(t_stop));
                while self.ext_next < self.ext_n {
                    let te = self.ext[self.ext_next];
                    if te > horizon || te > s.t1() {
                        break;
                    }
                    self.ext_next += 1;
                    if te > self.t {
                        self.t = te;
                        self.y = s.interpolate(te);
                        return Ok(Stop::Extremum);
                    }
                }
                if let Some((tau, gi)) = ev.filter(|&(tau, _)| tau <= t_stop) {
                    let s = *s;
                    let (tau, mut y) = self.locate(&s, tau, gi);
                    let before = self.modes;
                    let after = self.transition(self.guards.g[gi].kind, &mut y);
                    self.t = tau;
                    self.y = y;
                    self.step = None;
                    self.restarts += 1;
                    self.events += 1;
                    self.switches_since_reached += 1;
                    if self.switches_since_reached > self.max_switches {
                        return Err(SimError::TooManySwitches { t: tau, limit: self.max_switches, state: state4(&y) });
                    }
                    // The other inertia's mode is unaffected (T_e is continuous).
                    self.set_modes(after);
                    return Ok(Stop::Event { t: tau, before, after });
                }
                if t_stop <= s.t1() {
                    if t_stop > self.t {
                        self.t = t_stop;
                        self.y = if t_stop == s.t1() { s.y1 } else { s.interpolate(t_stop) };
                    }
                    self.switches_since_reached = 0;
                    return Ok(Stop::Reached);
                }
                // Step fully consumed: continue from its end with FSAL.
                self.t = s.t1();
                self.y = s.y1;
                self.k1 = Some(s.f1);
                self.step = None;
            }
            if t_stop <= self.t {
                self.switches_since_reached = 0;
                return Ok(Stop::Reached);
            }
            // Take a new step.
            let k1 = match self.k1 {
                Some(k) => k,
                None => {
                    let mut k = [0.0; NY];
                    self.rhs().eval(&self.y, &mut k);
                    self.integ.counters.rhs += 1;
                    k
                }
            };
            let limit = if self.land_on_stops { t_stop - self.t } else { (self.t_end - self.t).max(t_stop - self.t) };
            let plant = self.plant;
            let f = ModeRhs { plant: &plant, modes: self.modes };
            let s = self.integ.step(&f, self.t, &self.y, &k1, limit).map_err(|e| self.failure(e))?;
            if !s.y1.iter().all(|v| v.is_finite()) {
                return Err(SimError::NonFinite { t: s.t1(), state: state4(&s.y1) });
            }
            // The step budget: the controller's proposal (not a step cut to land on a
            // stop) against the rest of the run.
            let h = self.integ.h_next.unwrap_or(s.h).max(s.h);
            let steps = (self.t_end - s.t1()) / h;
            if steps > STEP_BUDGET {
                self.over_budget += 1;
                if self.over_budget >= OVER_BUDGET_STEPS {
                    let quantity = fastest_rate(&self.params).1;
                    return Err(SimError::Stiff { t: s.t1(), h, steps, budget: STEP_BUDGET, quantity });
                }
            } else {
                self.over_budget = 0;
            }
            let ev = self.earliest_crossing(&s, 0.0);
            self.find_extrema(&s);
            self.step = Some((s, ev));
            self.k1 = None;
        }
    }

    fn time(&self) -> f64 {
        self.t
    }
    fn state(&self) -> [f64; NY] {
        self.y
    }
    fn modes(&self) -> Modes {
        self.modes
    }
    fn stats(&self) -> SolverStats {
        let c = self.integ.counters;
        SolverStats {
            steps: c.accepted,
            rejected: c.rejected,
            rhs: c.rhs,
            events: self.events,
            restarts: self.restarts,
        }
    }
    fn input(&self) -> HeldInput {
        self.plant.input
    }
    fn surface_torque(&self) -> f64 {
        Drillstring::string_torque(&self.plant.p, &self.state())
    }
    fn stored_energy(&self) -> f64 {
        Drillstring::stored_energy(&self.plant.p, &self.state())
    }
}
