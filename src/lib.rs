//! stickslip: a workbench for stick-slip controllers on the 2-DOF torsional
//! drillstring of Navarro-López & Suárez (seed paper, eqs. (1)-(17)).

pub mod control;
pub mod error;
pub mod metrics;
pub mod plant;
pub mod report;
pub mod runner;
pub mod scenario;
pub mod sim;
pub mod analysis;
