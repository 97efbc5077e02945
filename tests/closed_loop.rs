//! The loop itself: one controller call per sample, zero-order hold, exact sensor
//! delay, seeded noise, actuator limits, and build-time signal checks.

mod common;

use std::sync::{Arc, Mutex};

use common::*;
use stickslip::control::{Command, ControlContext, Controller, Measurement, Tick};
use stickslip::sim::LoopOptions;

type Log = Arc<Mutex<Vec<(Tick, Measurement)>>>;

/// Records every call; commands a value that changes every sample.
struct Probe {
    log: Log,
    u: fn(u64) -> f64,
}

impl Controller for Probe {
    fn name(&self) -> &str {
        "probe"
    }
    fn reset(&mut self, _ctx: &ControlContext) -> Result<(), stickslip::control::ControlError> {
        Ok(())
    }
    fn update(&mut self, tick: Tick, y: &Measurement) -> Command {
        self.log.lock().unwrap().push((tick, *y));
        Command::torque((self.u)(tick.k))
    }
}

fn probe(u: fn(u64) -> f64) -> (Probe, Log) {
    let log = Arc::new(Mutex::new(Vec::new()));
    (Probe { log: log.clone(), u }, log)
}

const OPTS: LoopOptions = LoopOptions { time_updates: false, record_nodes: true };

#[test]
fn controller_is_called_once_per_sample_and_its_command_is_held() {
    let spec = inline(&lab_toml((0.3, 0.05), (0.8, 0.5), 0.0, ""), &["sim.duration=20", "sim.sample_time=0.1"]);
    let (mut p, log) = probe(|k| 7.0 + 0.01 * (k % 7) as f64);
    let out = stickslip::engine::simulate(&spec, &mut p, &OPTS).unwrap();
    let log = log.lock().unwrap();
    assert_eq!(log.len(), 200, "one call per sample in [0, 20)");
    for (i, (tick, _)) in log.iter().enumerate() {
        assert_eq!(tick.k, i as u64);
        assert_eq!(tick.t.to_bits(), (i as f64 * 0.1).to_bits(), "t_k = k·Ts without drift");
    }
    // Zero-order hold: every row in [t_k, t_k+1) carries the command of sample k.
    let tr = &out.trace;
    for i in 0..tr.len() {
        let k = ((tr.t[i] / 0.1) + 1e-9).floor() as u64;
        if k < 200 {
            assert_eq!(tr.u[i], 7.0 + 0.01 * (k % 7) as f64, "row at t = {}", tr.t[i]);
        }
    }
    assert_eq!(out.diagnostics.updates, 200);
}

/// With a constant command the trajectory does not depend on the sample grid (no
/// restarts), so the state at t_k - d can be read off a second run whose grid hits it.
#[test]
fn a_sensor_delay_shifts_the_measured_bit_speed_by_exactly_the_delay() {
    let base = lab_toml((0.3, 0.05), (0.8, 0.5), 7.4, "");
    let delayed = inline(
        &base,
        &["sim.duration=30", "sim.sample_time=0.1", "sensors.bit_speed={ delay = 0.35, noise_std = 0.0 }"],
    );
    let (mut p, log) = probe(|_| 7.4);
    stickslip::engine::simulate(&delayed, &mut p, &OPTS).unwrap();
    let fine = inline(&base, &["sim.duration=30", "sim.sample_time=0.05"]);
    let (mut q, _) = probe(|_| 7.4);
    let out = stickslip::engine::simulate(&fine, &mut q, &OPTS).unwrap();
    let tr = &out.trace;
    let at = |t: f64| {
        let i = (0..tr.len()).find(|&i| !tr.is_event[i] && (tr.t[i] - t).abs() < 1e-9).unwrap();
        tr.w_b[i]
    };
    let log = log.lock().unwrap();
    let mut moving = 0;
    for (tick, m) in log.iter() {
        let want = if tick.t < 0.35 { 0.0 } else { at(tick.t - 0.35) };
        let got = m.bit_speed.unwrap();
        assert!((got - want).abs() < 1e-9 * want.abs().max(1.0), "t = {}: {got} vs w_b(t - d) = {want}", tick.t);
        if want > 1.0 {
            moving += 1;
        }
    }
    assert!(moving > 20, "the check saw the bit moving");
}

#[test]
fn sensor_noise_is_seeded_and_has_the_configured_spread() {
    let text = lab_toml((0.3, 0.05), (0.8, 0.5), 8.3, "");
    let sets = ["sim.duration=60", "sensors.surface_speed_noise_std=0.05", "sensors.seed=9"];
    let run = |sets: &[&str]| {
        let spec = inline(&text, sets);
        let (mut p, log) = probe(|_| 8.3);
        let out = stickslip::engine::simulate(&spec, &mut p, &OPTS).unwrap();
        let log = log.lock().unwrap().clone();
        (out, log)
    };
    let (out, a) = run(&sets);
    let (_, b) = run(&sets);
    assert!(a.iter().zip(&b).all(|(x, y)| x.1.surface_speed.to_bits() == y.1.surface_speed.to_bits()));
    // residual against the true speed at the sample rows
    let tr = &out.trace;
    let truth: Vec<f64> = (0..tr.len()).filter(|&i| !tr.is_event[i]).map(|i| tr.w_r[i]).collect();
    let res: Vec<f64> = a.iter().zip(&truth).map(|(m, w)| m.1.surface_speed - w).collect();
    let n = res.len() as f64;
    let mean = res.iter().sum::<f64>() / n;
    let sd = (res.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    assert!(mean.abs() < 3.0 * 0.05 / n.sqrt() + 1e-12, "{mean}");
    assert!((sd - 0.05).abs() < 0.05 * 0.06, "{sd}");
    let (_, c) = run(&["sim.duration=60", "sensors.surface_speed_noise_std=0.05", "sensors.seed=10"]);
    assert!(a.iter().zip(&c).any(|(x, y)| x.1.surface_speed != y.1.surface_speed), "another seed, another sequence");
}

#[test]
fn actuator_limits_are_enforced_and_reported() {
    let text = lab_toml((0.3, 0.05), (0.8, 0.5), 0.0, "");
    let spec = inline(&text, &["plant.u_max=8.0", "plant.du_max=2.0", "sim.sample_time=0.1"]);
    let (mut p, _) = probe(|_| 10.0);
    let out = stickslip::engine::simulate(&spec, &mut p, &OPTS).unwrap();
    let tr = &out.trace;
    // Ramp from 0 at 2 N·m/s (0.2 per sample), then held at u_max = 8.
    for i in 0..tr.len() {
        assert!(tr.u[i] <= 8.0 + 1e-12);
        let k = ((tr.t[i] / 0.1) + 1e-9).floor();
        if k < 200.0 {
            let want = (0.2 * (k + 1.0)).min(8.0);
            assert!((tr.u[i] - want).abs() < 1e-9, "t = {}: {} vs {want}", tr.t[i], tr.u[i]);
        }
    }
    // The command (10) is above what was applied at every sample.
    assert!((out.diagnostics.time_at_limit - 20.0).abs() < 1e-9, "{}", out.diagnostics.time_at_limit);
}

#[test]
fn a_controller_needing_a_missing_signal_fails_at_build_time() {
    let spec = inline(&lab_toml((0.3, 0.05), (0.8, 0.5), 7.4, ""), &[]);
    let pid = stickslip::input::controller_from_toml_str("kind = \"pid\"\n", "pid.toml").unwrap();
    let choice = stickslip::control::NamedSpec { name: "pid".into(), spec: pid };
    let err = stickslip::engine::run(&spec, Some(&choice), &LoopOptions::default()).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("speed_ref"), "{msg}");
}

/// A controller that saturates its own output at u_max is at the limit too, although
/// the loop never has to clamp it.
#[test]
fn time_at_limit_counts_self_saturated_commands() {
    let text = lab_toml((0.3, 0.05), (0.8, 0.5), 0.0, "");
    let spec = inline(&text, &["plant.u_max=8.0", "sim.sample_time=0.1"]);
    // u_max for the first 50 samples, then 7.0 (inside the range).
    let (mut p, _) = probe(|k| if k < 50 { 8.0 } else { 7.0 });
    let out = stickslip::engine::simulate(&spec, &mut p, &OPTS).unwrap();
    assert!((out.diagnostics.time_at_limit - 5.0).abs() < 1e-9, "{}", out.diagnostics.time_at_limit);
}
