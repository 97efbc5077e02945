//! Time stepping: the adaptive integrator, event location, the closed loop and the trace.

pub mod trace;

pub use trace::{Row, Trace};
