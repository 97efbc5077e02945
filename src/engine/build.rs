//! From a validated scenario spec to what the simulator and the controller are given:
//! the plain [`SimSetup`] (the simulator knows no file) and the [`ControlContext`]
//! (what the controller is told: the `[nominal]` plant where the scenario gives one).

use crate::control::{ControlContext, DriveInfo, StringInfo};
use crate::error::{InputError, InputErrorKind};
use crate::input::{ScenarioSpec, SolverKind};
use crate::sim::chain_fixed::max_stable_step;
use crate::sim::setup::{Envelope, SimSetup, SolverSetup, Timing};

/// The simulator setup of a scenario.
pub fn sim_setup(spec: &ScenarioSpec) -> SimSetup {
    let schedule = spec.schedule();
    let solver = match spec.sim.solver {
        SolverKind::Event => SolverSetup::Event { rtol: spec.sim.rtol, atol: spec.sim.atol },
        SolverKind::FixedStep => SolverSetup::FixedStep { h: spec.sim.step.unwrap_or(spec.sim.sample_time) },
        SolverKind::Exact => SolverSetup::Exact,
    };
    let mut setup = SimSetup {
        plant: spec.plant,
        string: spec.string_plant(),
        rotary: spec.rotary,
        bit: spec.bit,
        schedule,
        sensors: spec.sensors,
        torque: spec.actuator,
        wob_hoist: spec.wob_actuator,
        initial: spec.initial,
        timing: Timing { duration: spec.sim.duration, sample_time: spec.sim.sample_time },
        solver,
        envelope: Envelope { speed: f64::INFINITY, torque: f64::INFINITY },
        origin: spec.file.clone(),
        drive: spec.drive_settings(),
    };
    setup.envelope = Envelope::for_setup(&setup, None);
    setup
}

/// The rules of a scenario that only its built solver knows, checked before the run
/// ([`super::run_one`]); a breach is bad input (exit 2) naming `sim.step`.
///
/// The fixed step on the string: RK4 at a step beyond its stability limit for the
/// string's highest torsional mode blows up (a run "diverged" for a reason that is the
/// input's), so `sim.step` must be at most that limit
/// ([`crate::sim::chain_fixed::max_stable_step`]).
pub fn check_solver(spec: &ScenarioSpec) -> Result<(), InputError> {
    let (Some(st), SolverKind::FixedStep, Some(h)) = (spec.string_plant(), spec.sim.solver, spec.sim.step) else {
        return Ok(());
    };
    if st.well.is_some() {
        let lim = crate::sim::well_solver::WellSolver::max_step_of(&st.chain());
        if h <= lim {
            return Ok(());
        }
        let msg = format!(
            "= {h:e} s is above the stability limit {lim:e} s of the wellbore-friction solver on this {}-element \
             string (symplectic Euler needs h·omega_max < 2, with the CFL margin {}); leave sim.step out (the \
             solver then picks the largest stable step that divides sim.sample_time) or use fewer string.elements",
            st.elements,
            crate::sim::well_solver::CFL
        );
        return Err(InputError::key(spec.file.clone(), "sim.step", msg).with_kind(InputErrorKind::OutOfRange));
    }
    let lim = max_stable_step(&st.chain());
    if h <= lim.step {
        return Ok(());
    }
    // The limit shown rounded down to 4 significant digits (a safe value to copy).
    let ex = lim.step.log10().floor();
    let shown = format!("{:.3}e{ex}", (lim.step / 10f64.powf(ex) * 1e3).floor() / 1e3);
    let how = if lim.exact { "" } else { " (a bound: exact eigenvalues are computed up to 160 nodes)" };
    let msg = format!(
        "= {h:e} s is above the stability limit {shown} s of classical RK4 on this {}-element string{how}: its highest \
         torsional mode has |lambda| = {:.4e} rad/s ({:.4} Hz) and RK4 is stable only for h·lambda inside its \
         stability region (|h·lambda| <= 2.83 on the imaginary axis); a larger step grows that mode without bound \
         and the run diverges. Use sim.step <= {shown} s (and small enough to resolve the Karnopp band, \
         D_v·J/T_s at each end), fewer string.elements, or solver = \"exact\"",
        st.elements,
        lim.lambda_max,
        lim.lambda_max / (2.0 * std::f64::consts::PI),
    );
    Err(InputError::key(spec.file.clone(), "sim.step", msg).with_kind(InputErrorKind::OutOfRange))
}

/// The nominal context handed to controllers: the `[nominal]` values where the
/// scenario gives them (plant-model mismatch), else the true plant's.
pub fn control_context(spec: &ScenarioSpec) -> ControlContext {
    let bit0 = spec.nominal_bit().at_wob(spec.operation.wob);
    let rotary = spec.nominal_rotary();
    // On the string, model-based designs get the equivalent two-inertia model (lowest
    // mode matched) of the nominal string; the pipe data go in `string`.
    let mut nominal = spec.nominal_plant();
    let mut rotary = rotary;
    // With the drive's inner loop the controller drives the apparent top drive (its
    // reference sees inertia J_v, loss c_r + Z_d and the rotary friction scaled by J_v/J_r:
    // crate::sim::drive_loop).
    if let Some(d) = spec.drive_settings() {
        let scale = d.apparent_inertia / d.inertia;
        nominal.j_r = d.apparent_inertia;
        nominal.c_r += d.damping;
        rotary.t_s *= scale;
        rotary.t_c *= scale;
    }
    let string_model = spec.string.as_ref().map(|s| std::sync::Arc::new(s.clone().with_ends(&nominal)));
    let string = string_model.as_deref().map(|sp| StringInfo {
        impedance: sp.impedance(),
        travel_time: sp.travel_time(),
        lowest_mode_hz: sp.lowest_mode_hz(),
        equivalent: sp.equivalent_two_inertia(),
        top_damping: sp.c_r,
    });
    ControlContext {
        plant: string.map_or(nominal, |s| s.equivalent),
        string,
        string_model,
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
        wob_actuator: spec.wob_actuator,
        drive: spec.drive_settings().map(|d| DriveInfo {
            inertia: d.inertia,
            apparent_inertia: d.apparent_inertia,
            damping: d.damping,
            loss: d.loss,
            sample_time: d.sample_time,
        }),
    }
}
