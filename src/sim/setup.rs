//! The plain description of one closed-loop simulation: plant, friction, operating
//! schedule, sensors, actuators, initial state, timing, solver settings and the
//! divergence envelope. Built by the spec layer from a scenario file; the simulator
//! knows no file format.

use serde::Deserialize;

use super::actuators::{TorqueLimits, WobHoist};
use super::sensors::SensorConfig;
use crate::plant::string::StringParams;
use crate::plant::{BitFriction, Friction, PlantParams};

/// Which plant solver integrates the run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SolverSetup {
    /// Exact stick/slip with located events on an adaptive DOPRI5 (default).
    Event {
        /// Relative tolerance (default 1e-10).
        rtol: f64,
        /// Absolute tolerance (default 1e-12).
        atol: f64,
    },
    /// The paper's literal fixed-step RK4 on the Karnopp model (5)/(7).
    FixedStep {
        /// Step, s.
        h: f64,
    },
    /// The exact chain solver ([`super::string_solver::ChainSolver`]) of the two-inertia model.
    Exact,
}

/// Run length and controller sampling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Simulated time, s.
    pub duration: f64,
    /// Controller sample time Ts, s (zero-order hold between samples).
    pub sample_time: f64,
}

impl Timing {
    /// Number of whole sample intervals, floor(duration / Ts) (tolerant to 1e-9).
    pub fn samples(&self) -> u64 {
        (self.duration / self.sample_time + 1e-9).floor() as u64
    }
}

/// One change of the operating values from time `at` on (a `[[operation.steps]]` entry
/// of a scenario file); values left `None` keep their previous value. With `ramp` the
/// new `wob` and `speed_ref` are reached linearly over [at, at + ramp] (the friction
/// coefficients jump at `at`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleStep {
    /// `at`: time, s, in [0, duration), required.
    pub at: f64,
    /// `wob`: new weight on bit, N (> 0); default unchanged.
    pub wob: Option<f64>,
    /// `mu_s`: new static bit friction coefficient (jumps at `at`, never ramped); default
    /// unchanged.
    pub mu_s: Option<f64>,
    /// `mu_c`: new Coulomb bit friction coefficient (jumps at `at`); default unchanged.
    pub mu_c: Option<f64>,
    /// `speed_ref`: new speed reference, rad/s (> 0); default unchanged.
    pub speed_ref: Option<f64>,
    /// `ramp` duration, s (> 0); default none (a jump). `wob` and `speed_ref` go linearly
    /// from the value in force before `at` to the new value over [at, at + ramp]; the
    /// ramp must end by the next step's `at`. A speed_ref ramp needs a speed_ref in force
    /// before it. The loop applies the scheduled values per controller sample, so a WOB
    /// ramp reaches the plant as a staircase at the sample time Ts.
    pub ramp: Option<f64>,
}

/// The operating values in force at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatingValues {
    /// Weight on bit (the set-point when a WOB actuator is installed), N.
    pub wob: f64,
    /// Static bit friction coefficient.
    pub mu_s: f64,
    /// Coulomb bit friction coefficient.
    pub mu_c: f64,
    /// Speed reference, rad/s (None when the run has none).
    pub speed_ref: Option<f64>,
}

/// The operating schedule: initial values and steps in increasing `at`.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// Values at t = 0 before any step.
    pub initial: OperatingValues,
    /// Steps, strictly increasing in `at`.
    pub steps: Vec<ScheduleStep>,
}

impl Schedule {
    /// The values in force at `t`: every step with `at <= t` applied in order, ramps
    /// interpolated linearly between the previous value and the step's (a speed
    /// reference set by a ramp with none before it jumps; the spec layer rejects that).
    pub fn at(&self, t: f64) -> OperatingValues {
        let mut p = self.initial;
        for st in self.steps.iter().take_while(|s| s.at <= t) {
            let frac = match st.ramp {
                Some(r) if r > 0.0 => ((t - st.at) / r).clamp(0.0, 1.0),
                _ => 1.0,
            };
            let blend = |from: f64, to: f64| if frac >= 1.0 { to } else { from + frac * (to - from) };
            if let Some(v) = st.wob {
                p.wob = blend(p.wob, v);
            }
            if let Some(v) = st.mu_s {
                p.mu_s = v;
            }
            if let Some(v) = st.mu_c {
                p.mu_c = v;
            }
            if let Some(v) = st.speed_ref {
                p.speed_ref = Some(p.speed_ref.map_or(v, |from| blend(from, v)));
            }
        }
        p
    }

    /// Largest speed reference the schedule ever asks for, rad/s (None without one).
    pub fn max_speed_ref(&self) -> Option<f64> {
        let all = self.initial.speed_ref.into_iter().chain(self.steps.iter().filter_map(|s| s.speed_ref));
        all.fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))))
    }

    /// Largest weight on bit the schedule sets, N.
    pub fn max_wob(&self) -> f64 {
        self.steps.iter().filter_map(|s| s.wob).fold(self.initial.wob, f64::max)
    }

    /// Times at which the held plant input changes between samples (jumps; ramps are
    /// applied per sample).
    pub(crate) fn step_times(&self) -> impl Iterator<Item = f64> + '_ {
        self.steps.iter().map(|s| s.at)
    }
}

/// The physical envelope of a run: a state or input outside it is divergence (a typed
/// failure, never a row of absurd numbers). See [`Envelope::for_setup`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// Largest |w_r|, |w_b| allowed, rad/s.
    pub speed: f64,
    /// Largest |T_m| allowed, N·m.
    pub torque: f64,
}

/// Envelope factor: a quantity 100 times its physical scale has diverged.
pub const ENVELOPE_FACTOR: f64 = 100.0;

/// Everything one closed-loop run needs.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSetup {
    /// The simulated (true) plant: the two-inertia model (4), or, with `string`, the
    /// end data (J_r, J_b, c_r, c_b, k_m) of the n-element string.
    pub plant: PlantParams,
    /// The n-element string (None: the two-inertia model of the paper).
    pub string: Option<StringParams>,
    /// The simulated rotary friction.
    pub rotary: Friction,
    /// The simulated bit friction coefficients (mu's of the schedule override these).
    pub bit: BitFriction,
    /// Operating schedule (WOB, bit friction coefficients, speed reference).
    pub schedule: Schedule,
    /// Sensors.
    pub sensors: SensorConfig,
    /// Torque actuator limits.
    pub torque: TorqueLimits,
    /// WOB hoist, when the WOB is a controlled input.
    pub wob_hoist: Option<WobHoist>,
    /// Initial state (phi_r, w_r, phi_b, w_b).
    pub initial: [f64; 4],
    /// Duration and sample time.
    pub timing: Timing,
    /// Plant solver.
    pub solver: SolverSetup,
    /// Divergence envelope.
    pub envelope: Envelope,
    /// Name used in warnings (the scenario file).
    pub origin: String,
    /// The top drive's fast inner loop (None: the motor torque is the held command).
    pub drive: Option<super::drive_loop::DriveSettings>,
}

impl Envelope {
    /// The envelope of a run, [`ENVELOPE_FACTOR`] times its physical scales:
    /// - speed scale: the largest of the schedule's largest speed reference, the
    ///   initial speeds, the viscous terminal speed T/(c_r + c_b) of the torque
    ///   scale T below (open-loop runs have no reference), and the speed amplitude of the
    ///   twist oscillation that T excites, (T/k)·ω = T·sqrt((1/J_r + 1/J_b)/k), rad/s
    ///   (twist T/k at the relative mode's ω = sqrt(k·(1/J_r + 1/J_b))). The last keeps the
    ///   scale at the string's own when a huge damping makes T/(c_r + c_b) collapse
    ///   (c_b = 1e12 gave 8e-12 rad/s and a "divergence" at 1.4 rad/s);
    /// - torque scale: the torque that holds the largest reference against friction
    ///   and damping, T_s,r + T_s,b(max WOB) + (c_r + c_b)·w_ref + the wellbore friction's
    ///   break-off torque ∫F_c dx of a string in a `[well]` (Aarsnes & Shor (38)), or the largest finite
    ///   actuator bound where the scenario rates the actuator (then the actuator itself
    ///   bounds the torque and the factor does not apply).
    pub fn for_setup(s: &SimSetup, largest_command: Option<f64>) -> Envelope {
        let p = &s.plant;
        let bit = BitFriction { mu_s: s.schedule.initial.mu_s, ..s.bit }.at_wob(s.schedule.max_wob());
        let damping = (p.c_r + p.c_b).max(1e-300);
        let w_ref = s.schedule.max_speed_ref().unwrap_or(0.0);
        let side = s.string.as_ref().map_or(0.0, |sp| sp.break_off_torque());
        let hold = s.rotary.t_s + bit.t_s + damping * w_ref + side;
        let t_scale = hold.max(largest_command.unwrap_or(0.0).abs() * p.k_m);
        let w_init = s.initial[1].abs().max(s.initial[3].abs());
        let twist = t_scale * ((1.0 / p.j_r + 1.0 / p.j_b) / p.k).sqrt();
        let w_scale = w_ref.max(w_init).max(t_scale / damping).max(if twist.is_finite() { twist } else { 0.0 });
        let rated = s.torque.u_min.abs().max(s.torque.u_max.abs()) * p.k_m;
        let torque = if rated.is_finite() { rated * (1.0 + 1e-9) } else { ENVELOPE_FACTOR * t_scale };
        Envelope { speed: ENVELOPE_FACTOR * w_scale, torque }
    }
}

impl SimSetup {
    /// Bit friction coefficients in force at `t` (the schedule's mu_s, mu_c).
    pub fn bit_coefficients_at(&self, t: f64) -> BitFriction {
        let p = self.schedule.at(t);
        BitFriction { mu_s: p.mu_s, mu_c: p.mu_c, ..self.bit }
    }
}
