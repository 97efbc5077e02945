//! Natural frequencies and damping ratios of the linearised plant (`stickslip modes`).
//!
//! # Which linearisation
//! Both ends are free to rotate: the top drive is a torque source (no speed loop: the
//! scenario's controller is not in the loop), the bit slips, and each end's dry friction
//! enters through the slope df/d|w| of its slip law at the operating point
//! (`operation.speed_ref`, bit friction at `operation.wob`; 0 for Coulomb laws), which
//! adds to the end's viscous damping (the d_r, d_b of (16)). Wellbore (side) friction of a
//! `[well]` is Coulomb (constant while slipping): slope 0, it does not enter. The
//! first-order system of the chain ([`Chain::linear_matrix`], state: element twists and
//! node speeds) is solved for its eigenvalues lambda.
//!
//! # Modes and real roots
//! Each complex pair is one oscillatory mode with natural frequency |lambda|/(2 pi) Hz
//! and damping ratio -Re(lambda)/|lambda| (negative: the mode grows, as with
//! velocity-weakening friction): the `modes` list holds these only. A real eigenvalue is
//! not a mode (it does not oscillate): it is listed apart in `real_roots` with its rate
//! lambda (1/s; > 0 grows as exp(lambda t), e.g. a velocity-weakening bit drifting away
//! from the slip equilibrium without oscillating) and time constant 1/|lambda|. The
//! real eigenvalue of smallest magnitude is the rigid-body mode (zero, or damped to the
//! wellbore) and is left out unless it grows.
//!
//! # Sections (transfer matrices)
//! For a string of sections s = 1..S (length L_s, G_s J_p,s, rho_s J_p,s) the
//! continuous free-free frequency equation follows from the transfer matrix of each
//! section acting on (angle, torque) at its top: with k_s = omega/c_s and Z_s = J_p,s·
//! sqrt(G_s rho_s) (so G_s J_p,s k_s = omega Z_s),
//! T_s = [[cos(k_s L_s), sin(k_s L_s)/(omega Z_s)], [-omega Z_s sin(k_s L_s), cos(k_s L_s)]],
//! (angle and torque continuous at the interfaces), from phi(x) = phi_0 cos(k x) +
//! tau_0/(G J_p k) sin(k x) and tau = G J_p phi_x. The ends: with torque tau = G J_p phi_x,
//! the top drive's balance J_r phi_tt = tau(0) gives tau(0) = -omega² J_r phi(0), and the
//! bit's J_b phi_tt = -tau(L) gives tau(L) = omega² J_b phi(L). With
//! (phi, tau)(L) = T_S···T_1 (1, -omega² J_r), the
//! frequency equation is f(omega) = tau(L) - omega² J_b phi(L) = 0. Its roots are checked
//! against the lumped chain in tests/well_sections.rs (a two-section case by hand there).
//!
//! At large N (more than [`crate::plant::string::DENSE_MODES_MAX_NODES`] nodes) the dense
//! eigenvalue problem is O(N³) (28 s at 1,000 elements): the modes are then the undamped
//! chain's frequencies by Sturm bisection ([`Chain::undamped_frequencies`], O(N) each),
//! with the damping ratio of each from first-order perturbation,
//! zeta_j = u_jᵀ C u_j / (2 omega_j u_jᵀ M u_j), u_j the undamped mode shape (by inverse
//! iteration on the tridiagonal), and no real roots; the output says so.

use serde::Serialize;

use crate::error::InputError;
use crate::input::ScenarioSpec;
use crate::plant::string::{Chain, StringParams, DENSE_MODES_MAX_NODES};
use crate::plant::{PlantParams, SlipLaw};

/// One torsional mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModeInfo {
    /// Undamped natural frequency |lambda|/(2 pi), Hz.
    pub frequency_hz: f64,
    /// Damping ratio -Re(lambda)/|lambda| (dimensionless; < 0 for a growing mode).
    pub damping_ratio: f64,
}

/// A real (non-oscillatory) root of the linearisation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RealRoot {
    /// lambda, 1/s: > 0 grows as exp(lambda t), < 0 decays.
    pub rate_per_s: f64,
    /// 1/|lambda|, s.
    pub time_constant_s: f64,
    /// lambda > 0.
    pub growing: bool,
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

/// Oscillatory modes (ascending in frequency) and real roots of a chain, rigid mode
/// left out.
pub fn chain_spectrum(chain: &Chain, slopes: FrictionSlopes) -> (Vec<ModeInfo>, Vec<RealRoot>) {
    if chain.nodes() > DENSE_MODES_MAX_NODES {
        return (large_chain_modes(chain, slopes, 30), Vec::new());
    }
    let sp = chain.spectrum(slopes.top, slopes.bit);
    let modes = sp
        .oscillatory
        .into_iter()
        .map(|(w, z)| ModeInfo { frequency_hz: w / (2.0 * std::f64::consts::PI), damping_ratio: z })
        .collect();
    let roots = sp
        .real
        .into_iter()
        .map(|l| RealRoot { rate_per_s: l, time_constant_s: 1.0 / l.abs(), growing: l > 0.0 })
        .collect();
    (modes, roots)
}

/// The lowest `count` modes of a long chain: undamped frequencies by Sturm bisection,
/// damping ratios by first-order perturbation (module docs), O(N) per mode.
pub fn large_chain_modes(chain: &Chain, slopes: FrictionSlopes, count: usize) -> Vec<ModeInfo> {
    let n = chain.nodes();
    let mut c = chain.d.clone();
    c[0] += slopes.top;
    c[n - 1] += slopes.bit;
    chain
        .undamped_frequencies(count)
        .into_iter()
        .map(|w| {
            let u = mode_shape(chain, w * w);
            let num: f64 = u.iter().zip(&c).map(|(u, c)| c * u * u).sum();
            let den: f64 = u.iter().zip(&chain.m).map(|(u, m)| m * u * u).sum();
            ModeInfo { frequency_hz: w / (2.0 * std::f64::consts::PI), damping_ratio: num / (2.0 * w * den) }
        })
        .collect()
}

/// Mode shape u (node angles) of the undamped chain at omega² = `w2` (an eigenvalue):
/// the recurrence of K u = w2 M u from u_0 = 1 (free top: k_0 (u_0 - u_1) = w2 m_0 u_0),
/// which is exact for an eigenvalue of the tridiagonal pencil and O(N).
fn mode_shape(chain: &Chain, w2: f64) -> Vec<f64> {
    let n = chain.nodes();
    let mut u = vec![0.0; n];
    u[0] = 1.0;
    // Torque in element j: s_j = k_j (u_j - u_{j+1}); node j: s_{j-1} - s_j = -w2 m_j u_j.
    let mut s_prev = 0.0;
    for j in 0..n - 1 {
        let s = s_prev + w2 * chain.m[j] * u[j];
        u[j + 1] = u[j] - s / chain.k[j];
        s_prev = s;
    }
    let scale = u.iter().fold(0.0_f64, |a, v| a.max(v.abs())).max(1e-300);
    u.iter_mut().for_each(|v| *v /= scale);
    u
}

/// Modes of a chain, ascending in frequency, rigid mode left out (oscillatory only;
/// see [`chain_spectrum`] for the real roots).
pub fn chain_modes(chain: &Chain, slopes: FrictionSlopes) -> Vec<ModeInfo> {
    chain_spectrum(chain, slopes).0
}

/// Modes of the two-inertia model (4): one torsional mode.
pub fn two_inertia_modes(p: &PlantParams, slopes: FrictionSlopes) -> Vec<ModeInfo> {
    chain_modes(&Chain::two_inertia(p), slopes)
}

/// Modes of the n-element string (N of them when all are underdamped; at most 30 above
/// [`DENSE_MODES_MAX_NODES`] nodes).
pub fn string_modes(s: &StringParams, slopes: FrictionSlopes) -> Vec<ModeInfo> {
    chain_modes(&s.chain(), slopes)
}

/// The continuous sectioned string's frequency function f(omega) of the transfer-matrix
/// equation (module docs), in N·m per rad of top angle: its zeros omega > 0 (rad/s) are
/// the free-free natural frequencies of the undamped, unlumped string.
pub fn transfer_matrix_residual(s: &StringParams, omega: f64) -> f64 {
    let w2 = omega * omega;
    let (mut phi, mut tau) = (1.0, -w2 * s.j_r);
    for sec in &s.sections {
        let z = sec.impedance();
        let kl = omega / sec.wave_speed() * sec.length;
        let (sn, cs) = kl.sin_cos();
        let p = cs * phi + sn / (omega * z) * tau;
        let t = -omega * z * sn * phi + cs * tau;
        phi = p;
        tau = t;
    }
    tau - w2 * s.j_b * phi
}

/// The lowest `count` roots (rad/s) of [`transfer_matrix_residual`] by a scan at `step`
/// rad/s and bisection.
pub fn transfer_matrix_frequencies(s: &StringParams, count: usize, step: f64) -> Vec<f64> {
    let mut out = Vec::new();
    let mut lo = step;
    let mut flo = transfer_matrix_residual(s, lo);
    while out.len() < count && lo < 1e5 {
        let hi = lo + step;
        let fhi = transfer_matrix_residual(s, hi);
        if flo.signum() != fhi.signum() {
            let (mut a, mut b, mut fa) = (lo, hi, flo);
            for _ in 0..200 {
                let m = 0.5 * (a + b);
                let fm = transfer_matrix_residual(s, m);
                if fm.signum() == fa.signum() {
                    a = m;
                    fa = fm;
                } else {
                    b = m;
                }
            }
            // A sign change through a pole of tan (phi -> inf) is not a root.
            if transfer_matrix_residual(s, 0.5 * (a + b)).abs() < 1e-6 * (flo.abs() + fhi.abs()) {
                out.push(0.5 * (a + b));
            }
        }
        lo = hi;
        flo = fhi;
    }
    out
}

/// The modes of a scenario's plant at its operating point, and how that point was chosen.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioModes {
    /// Ascending oscillatory modes, rigid mode left out.
    pub modes: Vec<ModeInfo>,
    /// Real roots (not modes), largest rate first.
    pub real_roots: Vec<RealRoot>,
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
    let chain = match spec.string_plant() {
        Some(s) => s.chain(),
        None => Chain::two_inertia(&spec.plant),
    };
    let (modes, real_roots) = chain_spectrum(&chain, slopes);
    let mut operating_point = format!(
        "{operating_point}; top drive a torque source (open loop, no speed controller), bit slipping{}",
        if spec.string.as_ref().is_some_and(|s| s.well.is_some()) {
            ", wellbore friction Coulomb (slope 0)"
        } else {
            ""
        }
    );
    if chain.nodes() > DENSE_MODES_MAX_NODES {
        operating_point.push_str(&format!(
            "; {} nodes > {DENSE_MODES_MAX_NODES}: undamped frequencies by Sturm bisection, damping ratios to first \
             order, real roots not computed",
            chain.nodes()
        ));
    }
    Ok(ScenarioModes { modes, real_roots, operating_point })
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
    Some(MatchedTop { speed, impedance: s.impedance(), bit_damping: spec.plant.c_b, bit_slope: bit.slip_slope(speed) })
}
