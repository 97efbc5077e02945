//! Plant parameters of the 2-DOF torsional drillstring, eq. (1)-(4) of the seed paper.

use crate::error::ParamError;

/// Mechanical parameters of model (1)/(4).
///
/// Field names follow the paper's symbols; all values SI.
/// The defaults are the laboratory set of eq. (10) with `c_b = 0.03 N·m·s/rad`
/// (the value of Figs. 3-4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantParams {
    /// Rotary-table (top-drive) inertia J_r, kg·m². Default 0.518.
    pub j_r: f64,
    /// Bit + BHA (+ 1/3 pipe) inertia J_b, kg·m². Default 0.0318.
    pub j_b: f64,
    /// Torsional stiffness of the drill pipe k, N·m/rad. Default 0.073.
    pub k: f64,
    /// Torsional damping of the drill pipe c, N·m·s/rad. Default 0.0001.
    pub c: f64,
    /// Viscous damping at the rotary table c_r, N·m·s/rad. Default 0.18.
    pub c_r: f64,
    /// Viscous damping at the bit c_b, N·m·s/rad. Default 0.03.
    pub c_b: f64,
    /// Motor constant k_m: T_m = k_m·u, N·m per input unit. Default 1.
    pub k_m: f64,
}

impl Default for PlantParams {
    fn default() -> Self {
        Self::laboratory()
    }
}

impl PlantParams {
    /// The laboratory parameter set of eq. (10), with c_b = 0.03 N·m·s/rad (Figs. 3-4).
    pub fn laboratory() -> Self {
        Self { j_r: 0.518, j_b: 0.0318, k: 0.073, c: 0.0001, c_r: 0.18, c_b: 0.03, k_m: 1.0 }
    }

    /// The field-scale set of Remark 2 (after Serrarens et al. 1998).
    pub fn field_remark2() -> Self {
        Self { j_r: 2122.0, j_b: 374.0, k: 473.0, c: 100.0, c_r: 425.0, c_b: 20.0, k_m: 1.0 }
    }

    /// Checks every field: inertias, stiffness and motor constant finite and > 0,
    /// damping coefficients finite and >= 0. The key in the error is the paper's
    /// symbol as used in scenario files (`J_r`, `c_b`, ...).
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive = [("J_r", self.j_r), ("J_b", self.j_b), ("k", self.k), ("k_m", self.k_m)];
        for (key, v) in positive {
            ParamError::check(key, v, v > 0.0, "must be finite and > 0")?;
        }
        let nonneg = [("c", self.c), ("c_r", self.c_r), ("c_b", self.c_b)];
        for (key, v) in nonneg {
            ParamError::check(key, v, v >= 0.0, "must be finite and >= 0")?;
        }
        Ok(())
    }

    /// Natural frequency of the free-free torsional mode, rad/s:
    /// omega_n = sqrt(k (J_r + J_b) / (J_r J_b)) (undamped, both ends slipping).
    pub fn torsional_frequency(&self) -> f64 {
        (self.k * (self.j_r + self.j_b) / (self.j_r * self.j_b)).sqrt()
    }

    /// Frequency of the bit swinging on the string with the table held, rad/s:
    /// sqrt(k / J_b). This is the stick-slip time scale when J_r >> J_b.
    pub fn pendulum_frequency(&self) -> f64 {
        (self.k / self.j_b).sqrt()
    }
}
