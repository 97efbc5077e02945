//! The physics: parameters, friction laws, the rig's actuators, the 2-DOF model and its
//! linear analysis. No I/O.

pub mod actuators;
pub mod drillstring;
pub mod friction;
pub mod linear;
pub mod params;
pub mod string;

pub use actuators::{TorqueLimits, WobHoist};
pub use drillstring::{Drillstring, HeldInput, Mode, Modes, NY};
pub use friction::{BitFriction, Friction, SlipLaw};
pub use params::PlantParams;
