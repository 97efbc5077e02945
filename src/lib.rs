//! stickslip: a workbench for stick-slip controllers on the 2-DOF torsional
//! drillstring of Navarro-López & Suárez (seed paper, eqs. (1)-(17)).

pub mod error;
pub mod plant;
pub mod sim;
