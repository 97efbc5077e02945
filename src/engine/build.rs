//! From a validated scenario spec to what the simulator and the controller are given:
//! the plain [`SimSetup`] (the simulator knows no file) and the [`ControlContext`]
//! (what the controller is told: the `[nominal]` plant where the scenario gives one).

use crate::control::{ControlContext, StringInfo, WobLimits};
use crate::sim::actuators::{TorqueLimits, WobHoist};
use crate::sim::sensors::{BitSpeedSensorConfig, SensorConfig};
use crate::sim::setup::{Envelope, SimSetup, SolverSetup, Timing};
use crate::spec::{ScenarioSpec, SolverKind};

/// The simulator setup of a scenario.
pub fn sim_setup(spec: &ScenarioSpec) -> SimSetup {
    let schedule = spec.schedule();
    let sn = &spec.sensors;
    let sensors = SensorConfig {
        bit_speed: sn.bit_speed.map(|b| BitSpeedSensorConfig { delay: b.delay, noise_std: b.noise_std }),
        surface_speed_noise_std: sn.surface_speed_noise_std,
        surface_torque_noise_std: sn.surface_torque_noise_std,
        surface_speed_bias: sn.surface_speed_bias,
        surface_torque_bias: sn.surface_torque_bias,
        seed: sn.seed,
    };
    let solver = match spec.sim.solver {
        SolverKind::Event => SolverSetup::Event { rtol: spec.sim.rtol, atol: spec.sim.atol },
        SolverKind::FixedStep => SolverSetup::FixedStep { h: spec.sim.step.unwrap_or(spec.sim.sample_time) },
        SolverKind::Exact => SolverSetup::Exact,
    };
    let a = &spec.actuator;
    let mut setup = SimSetup {
        plant: spec.plant,
        string: spec.string_plant(),
        rotary: spec.rotary,
        bit: spec.bit,
        schedule,
        sensors,
        torque: TorqueLimits { u_min: a.u_min, u_max: a.u_max, du_max: a.du_max },
        wob_hoist: spec.wob_actuator.map(|w| WobHoist {
            time_constant: w.time_constant,
            rate_limit: w.rate_limit,
            min: w.min,
            max: w.max,
        }),
        initial: spec.initial,
        timing: Timing { duration: spec.sim.duration, sample_time: spec.sim.sample_time },
        solver,
        envelope: Envelope { speed: f64::INFINITY, torque: f64::INFINITY },
        origin: spec.file.clone(),
    };
    setup.envelope = Envelope::for_setup(&setup, None);
    setup
}

/// The nominal context handed to controllers: the `[nominal]` values where the
/// scenario gives them (plant-model mismatch), else the true plant's.
pub fn control_context(spec: &ScenarioSpec) -> ControlContext {
    let bit0 = spec.nominal_bit().at_wob(spec.operation.wob);
    let rotary = spec.nominal_rotary();
    // On the string, model-based designs get the equivalent two-inertia model (lowest
    // mode matched) of the nominal string; the pipe data go in `string`.
    let nominal = spec.nominal_plant();
    let string = spec.string.as_ref().map(|s| {
        let sp = s.clone().with_ends(&nominal);
        StringInfo {
            impedance: sp.impedance(),
            travel_time: sp.travel_time(),
            lowest_mode_hz: sp.lowest_mode_hz(),
            equivalent: sp.equivalent_two_inertia(),
            top_damping: sp.c_r,
        }
    });
    ControlContext {
        plant: string.map_or(nominal, |s| s.equivalent),
        string,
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
        wob_actuator: spec.wob_actuator.map(|w| WobLimits {
            time_constant: w.time_constant,
            rate_limit: w.rate_limit,
            min: w.min,
            max: w.max,
        }),
    }
}
