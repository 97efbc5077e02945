//! The sensors of the loop: surface speed, angle and string torque (with seeded
//! Gaussian noise and a constant bias each, where the scenario sets them), the applied
//! motor torque and the WOB, and the downhole bit-speed sensor with an exact transport
//! delay (a queue of captures taken at t_k - d by stops of the plant solver).

use std::collections::VecDeque;

use serde::Deserialize;

use super::noise::Gaussian;
use crate::error::rules::{check, nonneg};
use crate::error::InputError;

/// The downhole bit-speed sensor (`[sensors] bit_speed = { delay, noise_std }`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BitSpeedSensor {
    /// `delay`: transport (mud-pulse) delay d, s (>= 0), default 0.
    pub delay: f64,
    /// `noise_std`: noise standard deviation, rad/s (>= 0), default 0.
    pub noise_std: f64,
}

/// The sensors of a run: the `[sensors]` table of a scenario file (every key optional).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// `bit_speed`: downhole bit-speed sensor, when installed (default none).
    pub bit_speed: Option<BitSpeedSensor>,
    /// `surface_speed_noise_std`: surface speed noise standard deviation, rad/s (>= 0),
    /// default 0.
    pub surface_speed_noise_std: f64,
    /// `surface_torque_noise_std`: surface torque noise standard deviation, N·m (>= 0),
    /// default 0.
    pub surface_torque_noise_std: f64,
    /// `surface_speed_bias`: constant offset of the surface speed reading, rad/s (any
    /// sign), default 0.
    pub surface_speed_bias: f64,
    /// `surface_torque_bias`: constant offset of the surface torque reading, N·m (any
    /// sign), default 0.
    pub surface_torque_bias: f64,
    /// `seed` of the noise generator (integer >= 0), default 0.
    pub seed: u64,
}

impl SensorConfig {
    /// Checks `[sensors]` (keys relative to it): noise levels and delay >= 0, biases finite.
    pub fn validate(&self) -> Result<(), InputError> {
        if let Some(b) = self.bit_speed {
            nonneg("delay", b.delay, "s").map_err(|e| e.within("bit_speed"))?;
            nonneg("noise_std", b.noise_std, "rad/s").map_err(|e| e.within("bit_speed"))?;
        }
        nonneg("surface_speed_noise_std", self.surface_speed_noise_std, "rad/s")?;
        nonneg("surface_torque_noise_std", self.surface_torque_noise_std, "N·m")?;
        check("surface_speed_bias", self.surface_speed_bias, true, "must be a finite number (rad/s)")?;
        check("surface_torque_bias", self.surface_torque_bias, true, "must be a finite number (N·m)")
    }
}

/// The true signals at a sample instant, before the sensors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueSignals {
    /// Surface speed, rad/s.
    pub surface_speed: f64,
    /// Surface string torque, N·m.
    pub surface_torque: f64,
    /// Bit speed now, rad/s (used when the delay is zero and no capture is queued).
    pub bit_speed: f64,
}

/// What the sensors read at a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Readings {
    /// Surface speed reading, rad/s.
    pub surface_speed: f64,
    /// Surface torque reading, N·m.
    pub surface_torque: f64,
    /// Delayed, noisy bit speed; None without a downhole sensor.
    pub bit_speed: Option<f64>,
}

/// The sensor state of a run: noise generator and the delay queue.
#[derive(Debug, Clone)]
pub struct Sensors {
    cfg: SensorConfig,
    noise: Gaussian,
    captures: VecDeque<f64>,
    next_capture: u64,
    /// The last delayed bit speed read (held between grid samples).
    held_bit: Option<f64>,
}

impl Sensors {
    /// Fresh sensors (noise seeded, empty delay queue).
    pub fn new(cfg: SensorConfig) -> Self {
        Sensors { cfg, noise: Gaussian::new(cfg.seed), captures: VecDeque::new(), next_capture: 0, held_bit: None }
    }

    /// The time of the next delayed capture, t_k - d for the next sample k not yet
    /// captured, if it falls at or before `t` and k < `samples` (clamped at 0).
    pub fn next_capture_before(&self, t: f64, ts: f64, samples: u64) -> Option<f64> {
        let d = self.cfg.bit_speed?.delay;
        let c = self.next_capture as f64 * ts - d;
        (self.next_capture < samples && c <= t).then_some(c.max(0.0))
    }

    /// Records the bit speed captured at the stop [`Sensors::next_capture_before`] asked for.
    pub fn capture(&mut self, bit_speed: f64) {
        self.captures.push_back(bit_speed);
        self.next_capture += 1;
    }

    /// The readings at a time t with k·Ts <= t (k the latest grid sample due): the delayed
    /// bit speed is the capture of sample k, w_b(k·Ts - d) (captures of earlier samples
    /// are dropped; when sample k's capture was already read, or none was taken, the last
    /// one read holds: the downhole channel is sampled on the scenario's grid). At a grid
    /// instant, read once per sample, this is [`Sensors::read`].
    pub fn read_at(&mut self, k: u64, s: TrueSignals) -> Readings {
        if self.cfg.bit_speed.is_none() {
            return self.read_with(None, s);
        }
        let mut first = self.next_capture - self.captures.len() as u64;
        while first < k && self.captures.len() > 1 {
            self.captures.pop_front();
            first += 1;
        }
        if first <= k {
            if let Some(w) = self.captures.pop_front() {
                self.held_bit = Some(w);
            }
        }
        let held = self.held_bit;
        self.read_with(held, s)
    }

    /// The readings at a sample. Draw order (fixed for reproducibility): bit-speed
    /// noise, surface-speed noise, surface-torque noise; a channel with zero noise
    /// draws nothing.
    pub fn read(&mut self, s: TrueSignals) -> Readings {
        let captured = self.captures.pop_front();
        self.read_with(captured, s)
    }

    fn read_with(&mut self, captured: Option<f64>, s: TrueSignals) -> Readings {
        let bit_speed = self.cfg.bit_speed.map(|b| {
            let w = captured.unwrap_or(s.bit_speed);
            w + self.noise.sample(b.noise_std)
        });
        let surface_speed = s.surface_speed + self.noise.sample(self.cfg.surface_speed_noise_std);
        let surface_torque = s.surface_torque + self.noise.sample(self.cfg.surface_torque_noise_std);
        Readings {
            surface_speed: surface_speed + self.cfg.surface_speed_bias,
            surface_torque: surface_torque + self.cfg.surface_torque_bias,
            bit_speed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signals(w: f64) -> TrueSignals {
        TrueSignals { surface_speed: 1.0, surface_torque: 2.0, bit_speed: w }
    }

    #[test]
    fn noiseless_readings_are_exact_plus_bias() {
        let cfg = SensorConfig { surface_speed_bias: 0.5, surface_torque_bias: -3.0, ..SensorConfig::default() };
        let r = Sensors::new(cfg).read(signals(7.0));
        assert_eq!((r.surface_speed, r.surface_torque, r.bit_speed), (1.5, -1.0, None));
    }

    #[test]
    fn delayed_bit_speed_comes_from_the_queue_in_order() {
        let bs = BitSpeedSensor { delay: 0.25, noise_std: 0.0 };
        let mut s = Sensors::new(SensorConfig { bit_speed: Some(bs), ..SensorConfig::default() });
        // Ts = 0.1: captures for k = 0, 1, 2 are due at max(0, -0.25), max(0, -0.15), max(0, -0.05), then 0.05.
        assert_eq!(s.next_capture_before(0.0, 0.1, 10), Some(0.0));
        s.capture(1.0);
        s.capture(2.0);
        s.capture(3.0);
        let c = s.next_capture_before(0.1, 0.1, 10).unwrap();
        assert!((c - 0.05).abs() < 1e-15);
        assert_eq!(s.read(signals(9.0)).bit_speed, Some(1.0));
        assert_eq!(s.read(signals(9.0)).bit_speed, Some(2.0));
        // No capture past the last sample.
        assert_eq!(s.next_capture_before(100.0, 0.1, 3), None);
    }

    #[test]
    fn noise_is_seeded_and_zero_channels_draw_nothing() {
        let cfg = SensorConfig { surface_torque_noise_std: 1.0, seed: 3, ..SensorConfig::default() };
        let mut a = Sensors::new(cfg);
        let mut g = Gaussian::new(3);
        let r = a.read(signals(0.0));
        assert_eq!(r.surface_speed, 1.0);
        assert_eq!(r.surface_torque.to_bits(), (2.0 + g.standard()).to_bits());
    }
}
