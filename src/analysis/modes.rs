//! Natural frequencies and damping ratios of the linearised plant (`stickslip modes`).
//!
//! Both ends are free to rotate: the top drive is a torque source (no speed loop), the
//! bit slips, and each end's dry friction enters through the slope df/d|w| of its slip
//! law at the operating point (0 for Coulomb laws), which adds to the end's viscous
//! damping (the d_r, d_b of (16)). The first-order system of the chain
//! ([`Chain::linear_matrix`], state: element twists and node speeds) is solved for its
//! eigenvalues lambda; each complex pair gives one mode with natural frequency
//! |lambda|/(2 pi) Hz and damping ratio -Re(lambda)/|lambda| (negative: the mode grows,
//! as with velocity-weakening friction). The real eigenvalue of smallest magnitude is the
//! rigid-body mode (zero, or damped to the wellbore) and is left out (unless it grows); any other real
//! eigenvalue (an overdamped mode, or one that friction makes grow without oscillating) is
//! reported with frequency |lambda|/(2 pi) and damping ratio +1 (decaying) or -1 (growing),
//! as MATLAB's `damp` does, so that an unstable linearisation is never hidden.

use serde::Serialize;

use crate::error::InputError;
use crate::plant::string::{Chain, StringParams};
use crate::plant::{PlantParams, SlipLaw};
use crate::spec::ScenarioSpec;

/// One torsional mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModeInfo {
    /// Undamped natural frequency |lambda|/(2 pi), Hz.
    pub frequency_hz: f64,
    /// Damping ratio -Re(lambda)/|lambda| (dimensionless; < 0 for a growing mode).
    pub damping_ratio: f64,
}

/// Slopes of the slip laws at the operating point, df/d|w| in N·m·s/rad
/// ([`crate::plant::Friction::slip_slope`]); 0 for Coulomb laws.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrictionSlopes {
    /// Slope at the top drive (node 0), N·m·s/rad.
    pub top: f64,
    /// Slope at the bit (node N), N·m·s/rad.
    pub bit: f64,
}

/// Modes of a chain, ascending in frequency, rigid mode left out.
pub fn chain_modes(chain: &Chain, slopes: FrictionSlopes) -> Vec<ModeInfo> {
    chain
        .linear_modes(slopes.top, slopes.bit)
        .into_iter()
        .map(|(w, z)| ModeInfo { frequency_hz: w / (2.0 * std::f64::consts::PI), damping_ratio: z })
        .collect()
}

/// Modes of the two-inertia model (4): one torsional mode.
pub fn two_inertia_modes(p: &PlantParams, slopes: FrictionSlopes) -> Vec<ModeInfo> {
    chain_modes(&Chain::two_inertia(p), slopes)
}

/// Modes of the n-element string (N of them when all are underdamped).
pub fn string_modes(s: &StringParams, slopes: FrictionSlopes) -> Vec<ModeInfo> {
    chain_modes(&s.chain(), slopes)
}

/// The modes of a scenario's plant at its operating point, and how that point was chosen.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioModes {
    /// Ascending modes, rigid mode left out.
    pub modes: Vec<ModeInfo>,
    /// The operating point the slopes were taken at, in words.
    pub operating_point: String,
}

/// Modes of the scenario's plant (two-inertia or string) linearised with both ends free
/// to rotate: the top drive a torque source, the rotary table and the bit slipping with
/// the slopes of their laws at the operating speed `operation.speed_ref` (bit friction
/// at `operation.wob`). With Coulomb laws at both ends the slopes are 0 and no
/// operating speed is needed; a decaying law without a speed reference is an error
/// naming `operation.speed_ref`.
pub fn scenario_modes(spec: &ScenarioSpec) -> Result<ScenarioModes, InputError> {
    let bit = spec.bit.at_wob(spec.operation.wob);
    let coulomb = matches!(spec.rotary.law, SlipLaw::Coulomb) && matches!(bit.law, SlipLaw::Coulomb);
    let (slopes, operating_point) = match (spec.operation.speed_ref, coulomb) {
        (_, true) => {
            (FrictionSlopes { top: 0.0, bit: 0.0 }, "Coulomb laws at both ends: friction slopes 0".to_string())
        }
        (Some(w), false) => {
            let s = FrictionSlopes { top: spec.rotary.slip_slope(w), bit: bit.slip_slope(w) };
            (s, format!("slipping at {w} rad/s: friction slopes {:.6} (top), {:.6} (bit) N·m·s/rad", s.top, s.bit))
        }
        (None, false) => {
            return Err(InputError::key(
                spec.file.clone(),
                "operation.speed_ref",
                "modes of a decaying friction law need the operating speed: set operation.speed_ref (rad/s)",
            ))
        }
    };
    let modes = match &spec.string {
        Some(s) => string_modes(&crate::engine::build::string_params(s, &spec.plant), slopes),
        None => two_inertia_modes(&spec.plant, slopes),
    };
    Ok(ScenarioModes { modes, operating_point })
}

/// The bit's slip equilibrium behind a matched (non-reflecting) top drive, on a string
/// plant: the pipe impedance Z, the bit's viscous c_b and the slope of its slip law at the
/// operating speed, and their sum, the margin.
///
/// Derivation (lossless pipe, the worst case: mud damping only adds to the margin). A
/// top drive whose impedance equals the pipe's, Z = J_p·sqrt(G·rho), reflects no part of
/// an up-going torsional wave, so, seen from the bit, the pipe is a semi-infinite line: a
/// bit speed perturbation δw_b launches a wave whose torque on the bit is −Z·δw_b and
/// nothing comes back. The bit's equation (4) linearised about slipping at Ω is then
/// J_b·δẇ_b = −(Z + c_b + f_b'(Ω))·δw_b with f_b' = d(slip torque)/d|w| at Ω (< 0 for the
/// velocity-weakening laws (8), (9); 0 for Coulomb (5)), so the equilibrium holds exactly
/// when the margin Z + c_b + f_b'(Ω) > 0. A negative margin means that no surface
/// controller which makes the top a matched damper can hold the bit at that speed (it
/// can only be helped by more bit damping or a higher speed). Checked numerically in
/// tests/string_controllers.rs against the lumped chain's eigenvalues.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchedTop {
    /// Operating speed Ω: the speed reference in force at the end of the metrics window, rad/s.
    pub speed: f64,
    /// Pipe impedance Z, N·m·s/rad.
    pub impedance: f64,
    /// Bit viscous damping c_b, N·m·s/rad.
    pub bit_damping: f64,
    /// Slope f_b'(Ω) of the bit's slip law, N·m·s/rad (friction coefficients and WOB of the
    /// schedule at the window end).
    pub bit_slope: f64,
}

impl MatchedTop {
    /// Z + c_b + f_b'(Ω), N·m·s/rad: positive when a matched top holds the bit slipping at Ω.
    pub fn margin(&self) -> f64 {
        self.impedance + self.bit_damping + self.bit_slope
    }
}

/// [`MatchedTop`] of a string scenario (None for the two-inertia model or without a speed
/// reference). The speed, WOB and bit friction coefficients are those in force at the end
/// of the metrics window (what the metrics score).
pub fn matched_top(spec: &ScenarioSpec) -> Option<MatchedTop> {
    let s = spec.string.as_ref()?;
    let op = spec.schedule().at(spec.sim.window.1);
    let speed = op.speed_ref?;
    let bit = crate::plant::BitFriction { mu_s: op.mu_s, mu_c: op.mu_c, ..spec.bit }.at_wob(op.wob);
    Some(MatchedTop {
        speed,
        impedance: crate::engine::build::string_params(s, &spec.plant).impedance(),
        bit_damping: spec.plant.c_b,
        bit_slope: bit.slip_slope(speed),
    })
}
