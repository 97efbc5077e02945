//! The top drive as the pipe sees it (`stickslip impedance`): the impedance Z_top(jω) of
//! the top drive under its sampled controller, the reflection coefficient of the pipe's
//! torsional waves at the top, the round-trip gain top-bit at each mode, and the reach of
//! a matched top (the margin and its basin).
//!
//! # Conventions
//! The pipe's top element carries the torque τ_s (the surface torque, positive when it
//! loads the top drive: m_0·ω̇_0 = T_m − c_r ω_0 − f_r − τ_s). A top that yields to the pipe
//! like a damper R has −τ_s = R·ω_0; in general, for deviations at the frequency ω,
//! ```text
//! Z_top(jω) = −δτ_s(jω)/δω_r(jω)           (N·m·s/rad, torque per speed)
//! r(jω)     = (Z_top − Z)/(Z_top + Z)        (Z = J_p·sqrt(G·ρ), the pipe's impedance)
//! ```
//! r is the reflection coefficient of the **torque** wave at the top (that of the speed
//! wave is −r): r = +1 for a fixed-speed top (Z_top → ∞), −1 for a free top (Z_top = 0), 0
//! for a matched top (Z_top = Z). (REFERENCES.md and the issue state the signs the other
//! way round with the same formula; the formula is the contract, the signs follow from it.)
//! A passive top has Re Z_top ≥ 0, i.e. |r| ≤ 1. At the bit, by the same rule,
//! Z_bit(jω) = jωJ_b + c_b + f_b'(Ω) (f_b' the slope of the bit's slip law at the set-point,
//! negative for velocity weakening) and r_bit = (Z_bit − Z)/(Z_bit + Z). A wave travelling
//! up and down comes back multiplied by r_top·r_bit (the lossless pipe adds only phase):
//! |r_top·r_bit| < 1 at a mode's frequency means the top drains more than the bit feeds.
//!
//! # The sampled-data frequency response
//! The top drive alone, linearised at the set-point (rotary friction through its slope
//! f_r'(Ω), drive limits off): J ω̇ = T_m − c ω + d(t) with J the top drive's own inertia
//! (node 0's `[plant] J_r`; the pipe's own inertia belongs to the pipe), c = c_r + f_r'(Ω),
//! d = −τ_s the pipe's torque on the top, and T_m the zero-order hold of the controller's
//! command k_m·u_k. The controller reads ω_k = ω(kTs) and τ_k = τ_s(kTs) and (through
//! [`LinearResponse`]) commands k_m·δu = −A(z)δω − B(z)δτ − C(z)δT_m,meas with T_m,meas =
//! z⁻¹·k_m·u (the torque of the previous interval). For d(t) = D·e^{jωt} in steady state:
//! - the samples of the response to d alone are G(jω)·D·e^{jωkTs}, G(s) = 1/(Js + c);
//! - the samples of the response to the held command are exactly the ZOH-equivalent
//!   P(z) = (1 − α)/(c (z − α)), α = exp(−cTs/J) (P = Ts/(J(z − 1)) for c = 0);
//! - so with z = e^{jωTs}, K_ω = A/(1 + C z⁻¹), K_τ = B/(1 + C z⁻¹) (τ_k = −d_k):
//!   Ω_s = (G + P·K_τ)·D/(1 + P·K_ω) (sampled speed), U = −K_ω Ω_s + K_τ D (command);
//! - the held command's fundamental is U·H₀(jω), H₀ = (1 − e^{−jωTs})/(jωTs), and the
//!   continuous speed's fundamental W = G·(D + H₀·U);
//! - Z_top = D/W.
//!
//! Without a controller this is jωJ + c. The command's harmonics at ω + 2πn/Ts (the
//! aliases the hold makes) are not part of Z_top; they are small where the plant is an
//! inertia. Checked against the real controllers driving a simulated top drive
//! (tests/impedance.rs: amplitude and phase of the surface speed under a sinusoidal pipe
//! torque).

use nalgebra::Complex;
use serde::Serialize;

use crate::control::{ControlContext, ControllerSpec, Design, LinearResponse};
use crate::error::{Error, InputError};
use crate::input::ScenarioSpec;
use crate::plant::{Friction, PlantParams};

type C64 = Complex<f64>;

pub use crate::control::string_top::TopDrive;

/// The reflection coefficient r = (Z_end − Z)/(Z_end + Z) of an end of impedance `z_end` on a
/// pipe of impedance `z` (torque wave; module docs).
pub fn reflection(z_end: C64, z: f64) -> C64 {
    (z_end - z) / (z_end + z)
}

/// The linearised update of a registered law designed on `ctx`, or an error for kinds that
/// have no fixed linear law (the MPC's constrained QP, D-OSKIL's WOB modulation).
pub fn law_response(
    spec: &ControllerSpec,
    ctx: &ControlContext,
    name: &str,
) -> Result<Box<dyn Fn(C64) -> LinearResponse>, Error> {
    let zero = C64::new(0.0, 0.0);
    let err = |m: String| Error::Input(InputError::key(name, "kind", m));
    let design_err = |e: crate::control::ControlError| err(e.to_string());
    Ok(match spec {
        ControllerSpec::OpenLoop(_) => Box::new(move |_| LinearResponse { speed: zero, torque: zero, motor: zero }),
        ControllerSpec::Pid(p) => {
            // The PID core of `control::pid` (limits off): Kp + Ki·Ts/(z − 1) + Kd·D(z) on
            // the measured speed, D(z) the filtered derivative with T_f = max(T_d/10, Ts).
            let core = p.core(ctx);
            let ts = ctx.sample_time;
            let td = if core.kp > 0.0 { core.kd / core.kp } else { 0.0 };
            let tf = p.filter_time.unwrap_or((td / 10.0).max(ts));
            Box::new(move |z: C64| {
                let mut s = (z - 1.0).inv() * (core.ki * ts) + core.kp;
                if core.kd != 0.0 {
                    s += crate::control::soft_speed::derivative_response(ts, tf, z) * core.kd;
                }
                LinearResponse { speed: s, torque: zero, motor: zero }
            })
        }
        ControllerSpec::SoftSpeed(s) => {
            let d = crate::control::soft_speed::SoftSpeedLoop::design(s, ctx, name).map_err(design_err)?;
            Box::new(move |z| d.response(z))
        }
        ControllerSpec::SoftTorque(s) => {
            let d = crate::control::soft_torque::SoftTorqueLoop::design(s, ctx, name).map_err(design_err)?;
            Box::new(move |z| d.response(z))
        }
        ControllerSpec::ZTorque(s) => {
            let d = crate::control::z_torque::ZTorqueLoop::design(s, ctx, name).map_err(design_err)?;
            Box::new(move |z| d.response(z))
        }
        other => {
            return Err(err(format!(
                "kind `{}` has no fixed linear law (a constrained optimisation or a WOB modulation): \
                 `impedance` analyses pid, soft-speed, soft-torque, z-torque and open-loop",
                other.kind()
            )))
        }
    })
}

/// One mode of the plant with the round trip of a wave at its frequency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModeGain {
    /// Natural frequency of the mode (`stickslip modes`), Hz.
    pub frequency_hz: f64,
    /// |r_top·r_bit| at the mode's frequency (< 1: the wave decays per round trip).
    pub round_trip_gain: f64,
    /// |r_top| at the mode's frequency.
    pub reflection_top: f64,
    /// |r_bit| at the mode's frequency.
    pub reflection_bit: f64,
}

/// The top impedance of a scenario's top drive under a controller (`stickslip impedance`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopImpedance {
    /// Scenario name.
    pub scenario: String,
    /// Controller name.
    pub controller: String,
    /// The pipe impedance Z, N·m·s/rad (on the two-inertia model the lumped ζ = sqrt(k·J_b)).
    pub pipe_impedance: f64,
    /// Set-point the law and the friction slopes are linearised at, rad/s.
    pub speed: f64,
    /// Frequencies, Hz (log-spaced over 0.01-5 Hz).
    pub frequency_hz: Vec<f64>,
    /// Re Z_top, N·m·s/rad.
    pub re_z_top: Vec<f64>,
    /// Im Z_top, N·m·s/rad.
    pub im_z_top: Vec<f64>,
    /// |r| at the top.
    pub reflection: Vec<f64>,
    /// The plant's oscillatory modes below 5 Hz (`stickslip modes`, real eigenvalues left
    /// out) with the round-trip gain.
    pub modes: Vec<ModeGain>,
}

impl TopImpedance {
    /// The smallest Re Z_top on the grid, N·m·s/rad (negative: the top feeds the pipe).
    pub fn min_re_z_top(&self) -> f64 {
        self.re_z_top.iter().copied().fold(f64::INFINITY, f64::min)
    }
}

/// Lowest frequency of the analysis, Hz.
pub const F_MIN_HZ: f64 = 0.01;
/// Highest frequency of the analysis, Hz.
pub const F_MAX_HZ: f64 = 5.0;
/// Points of the log-spaced grid.
pub const POINTS: usize = 400;

/// The top drive, the pipe impedance, the bit impedance's real part c_b + f_b'(Ω), J_b and
/// the set-point Ω of a scenario (true plant; set-point, WOB and friction coefficients in
/// force at the end of the metrics window).
pub fn scenario_ends(spec: &ScenarioSpec) -> Result<(TopDrive, f64, f64, f64, f64), Error> {
    let op = spec.schedule().at(spec.sim.window.1);
    let speed = op.speed_ref.ok_or_else(|| {
        Error::Input(InputError::key(
            spec.file.clone(),
            "operation.speed_ref",
            "the top impedance is linearised at the speed set-point: set operation.speed_ref (rad/s)",
        ))
    })?;
    let bit: Friction = crate::plant::BitFriction { mu_s: op.mu_s, mu_c: op.mu_c, ..spec.bit }.at_wob(op.wob);
    let p: &PlantParams = &spec.plant;
    let (z, j_b) = match spec.string_plant() {
        Some(s) => (s.impedance(), p.j_b),
        None => ((p.k * p.j_b).sqrt(), p.j_b),
    };
    let slope = spec.rotary.slip_slope(speed.abs());
    let top = match spec.drive_settings() {
        // The supervisory law drives the apparent top of the drive's inner loop.
        Some(d) => TopDrive {
            inertia: d.apparent_inertia,
            damping: p.c_r + d.damping + d.apparent_inertia / d.inertia * slope,
            sample_time: spec.sim.sample_time,
        },
        None => TopDrive { inertia: p.j_r, damping: p.c_r + slope, sample_time: spec.sim.sample_time },
    };
    Ok((top, z, p.c_b + bit.slip_slope(speed.abs()), j_b, speed))
}

/// The drive's inner loop of a scenario's `[drive]` as the pipe sees it (linearised at Ω):
/// the exact sampled-data top of [`TopDrive::impedance`] at the inner sample time h under
/// the drive law of [`crate::sim::drive_loop`] (k_m·δT_m = −(J_r Z_d + J_c c_r)/J_v·δω −
/// (J_c/J_v)·δτ_s, the reference held), and the ideal apparent top jωJ_v + c_app it
/// approximates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InnerLoop {
    /// The real top drive at the inner rate (J_r, c_r + f_r'(Ω), h).
    pub top: TopDrive,
    /// The drive law's linear response.
    pub law: LinearResponse,
    /// The apparent top it stands for (J_v, c_r + Z_d + (J_v/J_r) f_r'(Ω), Ts).
    pub apparent: TopDrive,
}

impl InnerLoop {
    /// The inner loop of `spec` (None without `[drive]`).
    pub fn of(spec: &ScenarioSpec) -> Result<Option<InnerLoop>, Error> {
        let Some(d) = spec.drive_settings() else { return Ok(None) };
        let (apparent, ..) = scenario_ends(spec)?;
        let speed = spec.schedule().at(spec.sim.window.1).speed_ref.unwrap_or(0.0);
        let slope = spec.rotary.slip_slope(speed.abs());
        let (j_r, j_v) = (d.inertia, d.apparent_inertia);
        let j_c = j_r - j_v;
        let zero = Complex::new(0.0, 0.0);
        let law = LinearResponse {
            speed: Complex::new((j_r * d.damping + j_c * d.loss) / j_v, 0.0),
            torque: Complex::new(j_c / j_v, 0.0),
            motor: zero,
        };
        let top = TopDrive { inertia: j_r, damping: spec.plant.c_r + slope, sample_time: d.sample_time };
        Ok(Some(InnerLoop { top, law, apparent }))
    }

    /// The inner loop's Z_top(jω) alone (reference held), N·m·s/rad.
    pub fn impedance(&self, omega: f64) -> Complex<f64> {
        let law = self.law;
        self.top.impedance(&move |_| law, omega)
    }

    /// What the sampled inner loop adds to the ideal apparent top at ω: its Z_top less
    /// jωJ_v + c_app (the hold's lag; small below the inner Nyquist band), N·m·s/rad.
    pub fn residual(&self, omega: f64) -> Complex<f64> {
        self.impedance(omega) - Complex::new(self.apparent.damping, omega * self.apparent.inertia)
    }
}

/// `stickslip impedance`: Z_top and r of `controller` (designed on the scenario's nominal
/// context) on the scenario's top drive, 0.01-5 Hz, and the round trip at each mode below
/// 5 Hz.
pub fn top_impedance(spec: &ScenarioSpec, controller: &ControllerSpec, name: &str) -> Result<TopImpedance, Error> {
    let (top, z, bit_re, j_b, speed) = scenario_ends(spec)?;
    let ctx = crate::engine::build::control_context(spec);
    let law = law_response(controller, &ctx, name)?;
    // With the drive's inner loop: the supervisory law on the apparent top plus what the
    // sampled inner loop adds to it (a series approximation: the inner loop's residual
    // dynamics are fast against Ts; checked in tests/drive_loop.rs against the time domain).
    let inner = InnerLoop::of(spec)?;
    let z_top = |w: f64| top.impedance(&*law, w) + inner.map_or(C64::new(0.0, 0.0), |i| i.residual(w));
    let modes = crate::analysis::modes::scenario_modes(spec)?.modes;
    let tau = std::f64::consts::TAU;
    let mut out = TopImpedance {
        scenario: spec.name.clone(),
        controller: name.to_string(),
        pipe_impedance: z,
        speed,
        frequency_hz: Vec::with_capacity(POINTS),
        re_z_top: Vec::with_capacity(POINTS),
        im_z_top: Vec::with_capacity(POINTS),
        reflection: Vec::with_capacity(POINTS),
        modes: Vec::new(),
    };
    for i in 0..POINTS {
        let f = F_MIN_HZ * (F_MAX_HZ / F_MIN_HZ).powf(i as f64 / (POINTS - 1) as f64);
        let zt = z_top(tau * f);
        out.frequency_hz.push(f);
        out.re_z_top.push(zt.re);
        out.im_z_top.push(zt.im);
        out.reflection.push(reflection(zt, z).norm());
    }
    for m in modes.iter().filter(|m| m.frequency_hz <= F_MAX_HZ && m.damping_ratio.abs() < 1.0) {
        let w = tau * m.frequency_hz;
        let rt = reflection(z_top(w), z).norm();
        let rb = reflection(C64::new(bit_re, w * j_b), z).norm();
        out.modes.push(ModeGain {
            frequency_hz: m.frequency_hz,
            round_trip_gain: rt * rb,
            reflection_top: rt,
            reflection_bit: rb,
        });
    }
    Ok(out)
}

/// The JSON of `stickslip impedance --json`: `{"frequency_hz": [...], "re_z_top": [...],
/// "reflection": [...], "modes": [{"frequency_hz", "round_trip_gain", ...}], ...}`.
pub fn to_json(t: &TopImpedance) -> String {
    serde_json::to_string(t).expect("plain numbers and strings serialise")
}

/// The SVG beside the JSON: |r| and Re Z_top/Z (clipped to [−1, 4]) against log10 of the
/// frequency, each mode a vertical dashed line.
pub fn to_svg(t: &TopImpedance) -> Result<String, Error> {
    use crate::plot::{line_plot_svg, palette, Series, SIZE};
    let lx: Vec<f64> = t.frequency_hz.iter().map(|f| f.log10()).collect();
    let mut series = vec![
        Series::line("|r| at the top", lx.iter().copied().zip(t.reflection.iter().copied()).collect())
            .color(palette(0))
            .width(2),
        Series::line(
            "Re Z_top / Z (clipped to [-1, 4])",
            lx.iter().copied().zip(t.re_z_top.iter().map(|r| (r / t.pipe_impedance).clamp(-1.0, 4.0))).collect(),
        )
        .color(palette(1))
        .width(2),
        Series::line("", vec![(lx[0], 0.0), (lx[lx.len() - 1], 0.0)]).color((150, 150, 150)),
    ];
    for (i, m) in t.modes.iter().enumerate() {
        let x = m.frequency_hz.log10();
        let label = if i == 0 { "modes (round trip |r_top r_bit| in the title)".to_string() } else { String::new() };
        series.push(Series::line(&label, vec![(x, -1.0), (x, 2.0)]).color(palette(3)).dashed());
    }
    let gains: Vec<String> =
        t.modes.iter().take(4).map(|m| format!("{:.2} Hz: {:.3}", m.frequency_hz, m.round_trip_gain)).collect();
    let title = format!("{} / {}: top impedance; round trip {}", t.scenario, t.controller, gains.join(", "));
    line_plot_svg(&title, "log10 frequency (Hz)", "|r|, Re Z_top / Z", &series, SIZE)
}

/// What a matched top (Z_top = Z) can do for the bit at the set-point: the margin
/// Z + c_b + f_b'(Ω) and the basin of the slip equilibrium.
///
/// # The basin
/// Behind a matched top the pipe acts on the bit as a damper Z about the torque that holds
/// the equilibrium, T = (Z + c_b)·Ω + f_b(Ω):
/// ```text
/// J_b·ẇ = g(w) = T − (Z + c_b)·w − f_b(w)
/// ```
/// g(Ω) = 0 and g'(Ω) = −margin. With a positive margin Ω is stable; a velocity-weakening
/// f_b can give a second root w_u in (0, Ω) where g changes sign from − to + (the unstable
/// slip branch): a bit that slows below w_u decelerates to a stop and sticks; one that
/// stays above returns to Ω. If g > 0 on all of (0, Ω) (T above the static limit T_s,b and
/// no root), every slipping bit returns and a stuck bit breaks free: the basin is all of
/// (0, Ω]. With a negative margin Ω itself is unstable: out of reach for any top drive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Reach {
    /// Set-point Ω, rad/s.
    pub speed: f64,
    /// Z + c_b + f_b'(Ω), N·m·s/rad.
    pub margin: f64,
    /// The unstable slip speed w_u below which the matched top loses the bit, rad/s (None:
    /// no such speed in (0, Ω), the whole slip range returns; also None when the margin is
    /// negative).
    pub loses_below: Option<f64>,
    /// The held torque T exceeds the bit's static limit: a stuck bit breaks away.
    pub breaks_away: bool,
}

impl Reach {
    /// A verdict reason for the benchmark: "out of reach for any top drive" where the margin
    /// is negative, else the basin in words.
    pub fn verdict(&self) -> String {
        if self.margin <= 0.0 {
            format!(
                "out of reach for any top drive (matched-top margin {:+.1} N·m·s/rad at {} rad/s)",
                self.margin, self.speed
            )
        } else {
            match self.loses_below {
                Some(w) => format!(
                    "within reach: a matched top holds the bit at {} rad/s (margin {:+.1}) once it slips above {:.2} rad/s",
                    self.speed, self.margin, w
                ),
                None => format!(
                    "within reach: a matched top holds the bit at {} rad/s (margin {:+.1}) from any slip speed",
                    self.speed, self.margin
                ),
            }
        }
    }
}

/// [`Reach`] at the set-point of a scenario (window end), from its pipe impedance (string)
/// or ζ = sqrt(k·J_b) (two-inertia model), c_b and the bit law. w_u is located by a scan of
/// g on 2,000 points of (0, Ω) and bisection to 1e-12·Ω.
pub fn reach(spec: &ScenarioSpec) -> Result<Reach, Error> {
    let (_, z, _, _, speed) = scenario_ends(spec)?;
    let op = spec.schedule().at(spec.sim.window.1);
    let bit: Friction = crate::plant::BitFriction { mu_s: op.mu_s, mu_c: op.mu_c, ..spec.bit }.at_wob(op.wob);
    Ok(reach_of(z + spec.plant.c_b, &bit, speed.abs()))
}

/// [`Reach`] for a bit damper `z_cb` = Z + c_b (N·m·s/rad), bit friction `bit` and set-point
/// `speed` (rad/s, > 0).
pub fn reach_of(z_cb: f64, bit: &Friction, speed: f64) -> Reach {
    let t = z_cb * speed + bit.slip(speed);
    let g = |w: f64| t - z_cb * w - bit.slip(w);
    let margin = z_cb + bit.slip_slope(speed);
    let breaks_away = t > bit.t_s;
    let mut loses_below = None;
    if margin > 0.0 {
        // Scan downwards from just below Ω: g > 0 there; the first sign change to g <= 0
        // brackets w_u.
        let n = 2000;
        let mut hi = speed * (1.0 - 0.5 / n as f64);
        if g(hi) > 0.0 {
            for i in 1..=n {
                let lo = speed * (1.0 - (i as f64 + 0.5) / n as f64).max(0.0);
                if g(lo) <= 0.0 {
                    let (mut a, mut b) = (lo, hi);
                    while b - a > 1e-12 * speed {
                        let m = 0.5 * (a + b);
                        if g(m) <= 0.0 {
                            a = m;
                        } else {
                            b = m;
                        }
                    }
                    loses_below = Some(0.5 * (a + b));
                    break;
                }
                hi = lo;
            }
        }
    }
    Reach { speed, margin, loses_below, breaks_away }
}
