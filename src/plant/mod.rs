//! The physics: parameters, friction laws, the 2-DOF model and its linear analysis. No I/O.

pub mod drillstring;
pub mod friction;
pub mod linear;
pub mod params;
pub mod string;

pub use drillstring::{Drillstring, HeldInput, Mode, Modes, NY};
pub use friction::{BitFriction, Friction, SlipLaw};
pub use params::PlantParams;
