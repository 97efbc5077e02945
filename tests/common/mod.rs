//! Shared helpers for the integration tests.
#![allow(dead_code, unused_macros, unused_imports)]

use std::path::{Path, PathBuf};
use std::process::Command;

use stickslip::engine::{self as runner, Finished};
use stickslip::input::ScenarioSpec;
use stickslip::metrics::{self, Metrics};
use stickslip::plant::string::StringParams;
use stickslip::sim::{LoopOptions, PlantSolver, RunOutput};

/// A path inside the repository.
pub fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// A fresh, empty temporary directory for one test (`tag` unique within the test binary).
pub fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stickslip-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The release-or-test build of the CLI.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stickslip"))
}

/// Untimed loop options (node speeds recorded).
pub fn opts() -> LoopOptions {
    LoopOptions { time_updates: false, record_nodes: true }
}

/// Runs a scenario with its own open-loop controller on a given plant solver.
pub fn run_solver<S: PlantSolver>(s: &mut S, spec: &ScenarioSpec) -> RunOutput {
    let mut ctrl = spec.controller.build("open-loop");
    runner::simulate_with(s, spec, ctrl.as_mut(), &opts()).unwrap_or_else(|e| panic!("{e}"))
}

/// The metrics of a run over the scenario's window.
pub fn metrics_of(out: &RunOutput, spec: &ScenarioSpec) -> Metrics {
    metrics::compute(&out.trace, spec.sim.window, &runner::metrics_context(spec)).unwrap()
}

/// The string of a string scenario, with the scenario's end parameters.
pub fn string_params_of(spec: &ScenarioSpec) -> StringParams {
    spec.string_plant().expect("a string scenario")
}

/// Loads a scenario file of the repository with overrides.
pub fn scenario(name: &str, sets: &[&str]) -> ScenarioSpec {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    ScenarioSpec::load(&path, &sets).unwrap_or_else(|e| panic!("{e}"))
}

/// Runs a scenario with its own controller.
pub fn run(spec: &ScenarioSpec) -> Finished {
    runner::run(spec, None, &opts()).unwrap_or_else(|e| panic!("{e}"))
}

/// `[plant]` of the laboratory set (10) with c_b = 0.03 N·m·s/rad and k_m = 1, and
/// Coulomb friction (5) at both ends (T_s,r = 0.3, T_c,r = 0.05 N·m; mu_s = 0.8,
/// mu_c = 0.5, R_b = 0.1 m): the tests' lab, as a string literal (usable in `concat!`).
macro_rules! lab_tables {
    () => {
        concat!(
            $crate::common::lab_plant!(),
            "[friction.rotary]\nlaw = \"coulomb\"\nT_s = 0.3\nT_c = 0.05\n\
             [friction.bit]\nlaw = \"coulomb\"\nmu_s = 0.8\nmu_c = 0.5\nR_b = 0.1\n"
        )
    };
}
pub(crate) use lab_tables;

/// `[plant]` of [`lab_tables`] alone (a literal; keys may follow it).
macro_rules! lab_plant {
    () => {
        "[plant]\nJ_r = 0.518\nJ_b = 0.0318\nk = 0.073\nc = 0.0001\nc_r = 0.18\nc_b = 0.03\nk_m = 1.0\n"
    };
}
pub(crate) use lab_plant;

/// `[plant]` and `[friction.*]` of the paper's Remark 2 field set (J_r = 2122, J_b = 374
/// kg·m², k = 473 N·m/rad, c = 100, c_r = 425, c_b = 20 N·m·s/rad, k_m = 1), the
/// exponential law (15) at both ends (T_s,r = 400, T_c,r = 150 N·m, gamma = 0.9 s/rad)
/// and the bit's mu_s = 0.8, mu_c = 0.5, R_b = 0.1 m of (10) (Remark 2 does not restate
/// them): the tests' one field set, a string literal (integer literals where the values
/// are whole, so that tests can `replace` them).
macro_rules! field_tables {
    () => {
        "[plant]\nJ_r = 2122\nJ_b = 374\nk = 473\nc = 100\nc_r = 425\nc_b = 20\nk_m = 1\n\
         [friction.rotary]\nlaw = \"exponential\"\nT_s = 400\nT_c = 150\ngamma = 0.9\n\
         [friction.bit]\nlaw = \"exponential\"\nmu_s = 0.8\nmu_c = 0.5\nR_b = 0.1\ngamma = 0.9\n"
    };
}
pub(crate) use field_tables;

/// The one lab scenario of the tests (the contract's `contract-lab`): `head` (name,
/// description, `[sim]`, as a literal), then [`lab_tables`], WOB 100 N and the open loop
/// u = 7.4 N·m; a string literal.
macro_rules! lab {
    ($head:expr) => {
        concat!(
            $head,
            $crate::common::lab_tables!(),
            "[operation]\nwob = 100.0\n[controller]\nkind = \"open-loop\"\nu = 7.4\n"
        )
    };
}
pub(crate) use lab;

/// The lab scenario of [`lab`] (20 s at Ts = 0.01 s, window [0, 20] s) with the friction
/// levels `rotary` = (T_s,r, T_c,r) N·m and `bit_mu` = (mu_s, mu_c), the open-loop input
/// `u`, and `extra` appended (tables the base does not set).
pub fn lab_toml(rotary: (f64, f64), bit_mu: (f64, f64), u: f64, extra: &str) -> String {
    let lab = lab!("name = \"lab\"\n[sim]\nduration = 20.0\nsample_time = 0.01\nwindow = [0.0, 20.0]\n");
    let text = lab
        .replacen("T_s = 0.3\nT_c = 0.05", &format!("T_s = {}\nT_c = {}", rotary.0, rotary.1), 1)
        .replacen("mu_s = 0.8\nmu_c = 0.5", &format!("mu_s = {}\nmu_c = {}", bit_mu.0, bit_mu.1), 1)
        .replacen("u = 7.4\n", &format!("u = {u}\n"), 1);
    format!("{text}{extra}\n")
}

/// Parses an inline scenario.
pub fn inline(text: &str, sets: &[&str]) -> ScenarioSpec {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    ScenarioSpec::from_toml_str(text, "inline.toml", &sets).unwrap_or_else(|e| panic!("{e}"))
}

/// Times at which the bit enters the stuck mode (stick onsets), from a trace.
pub fn stick_onsets(tr: &stickslip::sim::Trace) -> Vec<f64> {
    (1..tr.len()).filter(|&i| tr.mode_b[i] == 0 && tr.mode_b[i - 1] != 0).map(|i| tr.t[i]).collect()
}

/// The laboratory context of the controller tests: `plant`, Coulomb friction at both ends
/// (rotary T_s = 0.3, T_c = 0.05 N·m; bit mu_s = 0.8, mu_c = 0.5, R_b = 0.1 m at WOB 100 N:
/// T_s = 8, T_c = 5 N·m), sample time `ts` (s), speed reference `speed_ref` (rad/s), no limits.
pub fn lab_context(
    plant: stickslip::plant::PlantParams,
    ts: f64,
    speed_ref: f64,
) -> stickslip::control::ControlContext {
    stickslip::control::ControlContext {
        plant,
        rotary_friction: (0.3, 0.05),
        bit_friction: (8.0, 5.0),
        rotary_law: stickslip::plant::Friction::coulomb(0.3, 0.05),
        bit_law: stickslip::plant::BitFriction {
            mu_s: 0.8,
            mu_c: 0.5,
            r_b: 0.1,
            law: stickslip::plant::SlipLaw::Coulomb,
            d_v: stickslip::plant::friction::DEFAULT_D_V,
        },
        sample_time: ts,
        speed_ref: Some(speed_ref),
        wob: 100.0,
        u_range: (f64::NEG_INFINITY, f64::INFINITY),
        du_max: f64::INFINITY,
        bit_speed_delay: None,
        wob_actuator: None,
        string: None,
        string_model: None,
        drive: None,
    }
}

/// Relative agreement (scale max(|x|, |y|, 1e-3); equal values, infinities included, agree)
/// of the severity and energy metrics, and the same stick verdict.
pub fn assert_metrics_close(a: &stickslip::metrics::Metrics, b: &stickslip::metrics::Metrics, tol: f64, what: &str) {
    let pairs = [
        ("ssi", a.ssi, b.ssi),
        ("stick_fraction", a.stick_fraction, b.stick_fraction),
        ("energy", a.energy, b.energy),
        ("bit_speed_max", a.bit_speed_max, b.bit_speed_max),
        ("bit_speed_min", a.bit_speed_min, b.bit_speed_min),
        ("bit_speed_mean", a.bit_speed_mean, b.bit_speed_mean),
        ("surface_speed_mean", a.surface_speed_mean, b.surface_speed_mean),
        ("surface_speed_max", a.surface_speed_max, b.surface_speed_max),
    ];
    for (k, x, y) in pairs {
        let scale = x.abs().max(y.abs()).max(1e-3);
        assert!(x == y || (x - y).abs() <= tol * scale, "{what}: {k} {x} vs {y} (tol {tol})");
    }
    assert_eq!(a.bit_sticks, b.bit_sticks, "{what}: bit_sticks");
}

/// A top drive alone (inertia `j`, loss `c`, motor constant `k_m`; no friction) under a
/// sampled controller, loaded by the pipe torque `tau(t)` that its surface torque sensor
/// reads: J ẇ = k_m u − c w − τ(t), the command held over each sample and integrated by
/// RK4 with `sub` sub-steps. Used to measure the top impedance a controller makes.
pub struct TopUnderTest<'a> {
    pub ctx: &'a stickslip::control::ControlContext,
    /// Top inertia J, kg·m².
    pub j: f64,
    /// Top viscous loss c, N·m·s/rad.
    pub c: f64,
    /// Motor constant k_m, N·m per command unit.
    pub k_m: f64,
    /// Initial (and reference) speed, rad/s.
    pub speed: f64,
    /// Initial command (the one the first motor-torque reading reports).
    pub u0: f64,
    /// RK4 sub-steps per sample.
    pub sub: usize,
}

impl TopUnderTest<'_> {
    /// Runs `samples` controller samples; returns the sampled top speeds and pipe torques.
    pub fn drive(
        &self,
        ctl: &mut dyn stickslip::control::Controller,
        tau: impl Fn(f64) -> f64,
        samples: usize,
    ) -> (Vec<f64>, Vec<f64>) {
        use stickslip::control::{Measurement, Tick};
        let ts = self.ctx.sample_time;
        let (mut w, mut u_prev) = (self.speed, self.u0);
        let (mut wt, mut tt) = (Vec::with_capacity(samples), Vec::with_capacity(samples));
        for k in 0..samples {
            let t = k as f64 * ts;
            let y = Measurement {
                surface_speed: w,
                surface_angle: 0.0,
                surface_torque: tau(t),
                motor_torque: self.k_m * u_prev,
                wob: self.ctx.wob,
                bit_speed: None,
            };
            let u = ctl.update(Tick { k: k as u64, t, speed_ref: Some(self.speed) }, &y).u;
            wt.push(w);
            tt.push(tau(t));
            let h = ts / self.sub as f64;
            let f = |t: f64, w: f64| (self.k_m * u - self.c * w - tau(t)) / self.j;
            for i in 0..self.sub {
                let t0 = t + i as f64 * h;
                let k1 = f(t0, w);
                let k2 = f(t0 + h / 2.0, w + h / 2.0 * k1);
                let k3 = f(t0 + h / 2.0, w + h / 2.0 * k2);
                let k4 = f(t0 + h, w + h * k3);
                w += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            }
            u_prev = u;
        }
        (wt, tt)
    }
}
