//! The one verdict of a run, used by `run` (text summary), `bench` (tables, heat map)
//! and `report` (paper tables). Definitions (DESIGN.md "Metrics"), all over the
//! scenario's metrics window `[t0, t1]`:
//!
//! - **suppressed**: the bit never sticks (at no instant of the window) and
//!   ssi = (max w_b − min w_b)/(2·mean w_b) <= [`SUPPRESSION_SSI`] (0.1);
//! - **oscillation**: the bit never sticks, never turns backwards, and ssi > 0.1 (a
//!   torsional oscillation without sticking);
//! - **backspin**: the bit never sticks but turns backwards (min w_b < −[`BACKSPIN_SPEED`]):
//!   it passes through zero speed with more than the static torque on it. Backward
//!   rotation is what damages PDC cutters, so it is its own verdict (it was counted as
//!   an "oscillation", the mildest failure). The ranking does not use the verdict
//!   beyond suppressed or not (report::markdown): it orders the rest by tracking and ssi;
//! - **stick-slip**: the bit sticks at some instant of the window but not for all of it;
//! - **stuck**: the bit is stuck for the whole window (stick fraction 1 to within
//!   [`STUCK_FRACTION`]): the string is at rest, mean bit speed 0, nothing is drilled;
//! - **n/a**: the scenario lacks what the controller needs (no run);
//! - **failed**: the run stopped with an error (e.g. divergence, chattering).

use crate::engine::{RunSummary, Status};
use crate::metrics::Metrics;
#[cfg(doc)]
use crate::metrics::SUPPRESSION_SSI;

/// Stick fraction at or above which the bit counts as stuck for the whole window
/// (1 − 1e-9: absorbs round-off in summing the stuck intervals).
pub const STUCK_FRACTION: f64 = 1.0 - 1e-9;

/// Bit speed below −BACKSPIN_SPEED counts as turning backwards, rad/s (1e-6: far above the
/// round-off of an exact stick, ~1e-26, far below any physical backspin).
pub const BACKSPIN_SPEED: f64 = 1e-6;

/// The verdict of one scenario x controller run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Verdict {
    /// No sticking in the window and ssi <= 0.1.
    Suppressed,
    /// No sticking, no backward rotation, ssi > 0.1.
    Oscillation,
    /// No sticking, but the bit turns backwards.
    Backspin,
    /// The bit sticks during part of the window.
    StickSlip,
    /// The bit is stuck for the whole window.
    Stuck,
    /// Not run: the scenario lacks a signal or actuator the controller needs.
    NotApplicable,
    /// The run failed.
    Failed,
}

impl Verdict {
    /// Every verdict, in legend order = declaration order (`v as usize` is its index).
    pub const ALL: [Verdict; 7] = [
        Verdict::Suppressed,
        Verdict::Oscillation,
        Verdict::Backspin,
        Verdict::StickSlip,
        Verdict::Stuck,
        Verdict::NotApplicable,
        Verdict::Failed,
    ];

    /// The verdict of a finished run from its metrics.
    pub fn of(m: &Metrics) -> Verdict {
        if m.stick_fraction >= STUCK_FRACTION {
            Verdict::Stuck
        } else if m.suppressed {
            Verdict::Suppressed
        } else if m.bit_sticks {
            Verdict::StickSlip
        } else if m.bit_speed_min < -BACKSPIN_SPEED {
            Verdict::Backspin
        } else {
            Verdict::Oscillation
        }
    }

    /// The verdict of a result row: from the metrics of a finished run, else n/a or failed.
    pub fn of_status<S: std::ops::Deref<Target = RunSummary>, T>(s: &Status<S, T>) -> Verdict {
        match s {
            Status::Ok(x) => Verdict::of(&x.metrics),
            Status::NotApplicable(_) => Verdict::NotApplicable,
            Status::Failed(_) => Verdict::Failed,
        }
    }

    /// Short name used in every table: `suppressed`, `oscillation`, `backspin`, `stick-slip`,
    /// `stuck`, `n/a`, `failed`.
    pub fn label(self) -> &'static str {
        match self {
            Verdict::Suppressed => "suppressed",
            Verdict::Oscillation => "oscillation",
            Verdict::Backspin => "backspin",
            Verdict::StickSlip => "stick-slip",
            Verdict::Stuck => "stuck",
            Verdict::NotApplicable => "n/a",
            Verdict::Failed => "failed",
        }
    }

    /// What the verdict means, one phrase (for the text summary and the legends).
    pub fn meaning(self) -> &'static str {
        match self {
            Verdict::Suppressed => "no stick-slip: the bit never sticks in the window and ssi <= 0.1",
            Verdict::Oscillation => "torsional oscillation: the bit never sticks or turns back, but ssi > 0.1",
            Verdict::Backspin => "the bit never sticks but turns backwards (min bit speed < 0)",
            Verdict::StickSlip => "the bit sticks during part of the window",
            Verdict::Stuck => "the bit is stuck for the whole window (string at rest)",
            Verdict::NotApplicable => "the scenario lacks a signal or actuator the controller needs",
            Verdict::Failed => "the run stopped with an error",
        }
    }

    /// Colour of the verdict in plots (RGB): the colour-blind-safe palette of Okabe and
    /// Ito ("Color Universal Design", 2008) for the five run verdicts, greys for n/a and
    /// failed. Backspin (reddish purple) and stick-slip (vermillion) were two close reds;
    /// tests/report_reading.rs checks every pair apart under simulated protanopia,
    /// deuteranopia and tritanopia.
    pub fn color(self) -> (u8, u8, u8) {
        match self {
            Verdict::Suppressed => (0, 158, 115),
            Verdict::Oscillation => (240, 228, 66),
            Verdict::Backspin => (204, 121, 167),
            Verdict::StickSlip => (213, 94, 0),
            Verdict::Stuck => (0, 114, 178),
            Verdict::NotApplicable => (236, 236, 236),
            Verdict::Failed => (40, 40, 40),
        }
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}
