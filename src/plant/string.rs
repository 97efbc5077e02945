//! The n-element drillstring: a uniform pipe (length L, outer/inner diameter, shear
//! modulus G, density rho) lumped into N equal torsional elements between the top
//! drive (node 0, inertia J_r, rotary friction) and the bit (node N, inertia J_b, bit
//! friction). Interior nodes are smooth (no dry friction).
//!
//! Per node i = 0..N, with phi_i (rad) and w_i (rad/s):
//! m_i w_i' = k_e (phi_{i-1} - phi_i) + k_e (phi_{i+1} - phi_i) + c_e (w_{i-1} - w_i) + c_e (w_{i+1} - w_i)
//!            - d_i w_i + [i = 0] T_m - [i = 0] T_f,r - [i = N] T_f,b,
//! (terms with a missing neighbour left out), where for the string
//! * k_e = G·J_p·N/L (N·m/rad), J_p = pi/32·(OD^4 - ID^4) (m^4);
//! * the element inertia J_e = rho·J_p·L/N is split half to each of its nodes
//!   (standard lumped mass): m_0 = J_r + J_e/2, m_N = J_b + J_e/2, m_i = J_e inside;
//! * distributed damping to the wellbore (N·m·s/rad per m) is lumped like the inertia:
//!   d_i = damping·L/N inside, damping·L/(2N) + c_r at node 0, damping·L/(2N) + c_b at node N;
//! * no internal (element) damping: c_e = 0.
//!
//! The paper's two-inertia model (4) is the same chain with N = 1, m = (J_r, J_b),
//! k_e = k, c_e = c, d = (c_r, c_b) ([`Chain::two_inertia`]). A string with N = 1 and
//! zero distributed damping is therefore the two-inertia model with k = G·J_p/L and half
//! the pipe inertia added to each end.

use nalgebra::DMatrix;

use super::params::PlantParams;
use crate::error::ParamError;

/// Pipe data of the n-element string (`[string]` of a scenario). All SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StringParams {
    /// Pipe length L, m. Default 3000.
    pub length: f64,
    /// Outer diameter OD, m. Default 0.127 (5" drill pipe).
    pub outer_diameter: f64,
    /// Inner diameter ID, m (0 <= ID < OD). Default 0.1086.
    pub inner_diameter: f64,
    /// Shear modulus G, Pa. Default 79.3e9 (steel).
    pub shear_modulus: f64,
    /// Density rho, kg/m³. Default 7850 (steel).
    pub density: f64,
    /// Distributed viscous damping to the wellbore, N·m·s/rad per metre of pipe. Default 0.
    pub damping: f64,
    /// Number of elements N (>= 1). Default 60.
    pub elements: usize,
    /// Top-drive (+ table) inertia J_r at node 0, kg·m². Default 2900.
    pub j_r: f64,
    /// BHA + bit inertia J_b at node N, kg·m². Default 400.
    pub j_b: f64,
    /// Viscous damping at the top drive c_r, N·m·s/rad. Default 50.
    pub c_r: f64,
    /// Viscous damping at the bit c_b, N·m·s/rad. Default 20.
    pub c_b: f64,
    /// Motor constant k_m (T_m = k_m·u). Default 1.
    pub k_m: f64,
}

impl Default for StringParams {
    fn default() -> Self {
        Self::field_5in_3000m()
    }
}

impl StringParams {
    /// 3,000 m of 5" drill pipe (OD 0.127, ID 0.1086 m, steel), J_r = 2900 (the top-drive
    /// inertia of the Aarsnes-Shor open code), J_b = 400 kg·m², c_r = 50, c_b = 20, N = 60.
    pub fn field_5in_3000m() -> Self {
        StringParams {
            length: 3000.0,
            outer_diameter: 0.127,
            inner_diameter: 0.1086,
            shear_modulus: 79.3e9,
            density: 7850.0,
            damping: 0.0,
            elements: 60,
            j_r: 2900.0,
            j_b: 400.0,
            c_r: 50.0,
            c_b: 20.0,
            k_m: 1.0,
        }
    }

    /// Takes the end data J_r, J_b, c_r, c_b, k_m from a two-inertia parameter set
    /// (its k and c are not used: they follow from the pipe).
    pub fn with_ends(mut self, p: &PlantParams) -> Self {
        self.j_r = p.j_r;
        self.j_b = p.j_b;
        self.c_r = p.c_r;
        self.c_b = p.c_b;
        self.k_m = p.k_m;
        self
    }

    /// Checks every field. Keys are the scenario keys (`string.length`, `plant.J_r`, ...).
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive = [
            ("string.length", self.length),
            ("string.outer_diameter", self.outer_diameter),
            ("string.shear_modulus", self.shear_modulus),
            ("string.density", self.density),
            ("plant.J_r", self.j_r),
            ("plant.J_b", self.j_b),
            ("plant.k_m", self.k_m),
        ];
        for (key, v) in positive {
            ParamError::check(key, v, v > 0.0, "must be finite and > 0")?;
        }
        let nonneg = [("string.damping", self.damping), ("plant.c_r", self.c_r), ("plant.c_b", self.c_b)];
        for (key, v) in nonneg {
            ParamError::check(key, v, v >= 0.0, "must be finite and >= 0")?;
        }
        ParamError::check(
            "string.inner_diameter",
            self.inner_diameter,
            self.inner_diameter >= 0.0 && self.inner_diameter < self.outer_diameter,
            "must be finite, >= 0 and < string.outer_diameter",
        )?;
        ParamError::check(
            "string.elements",
            self.elements as f64,
            self.elements >= 1 && self.elements <= 10_000,
            "must be an integer in 1..=10000",
        )
    }

    /// Polar moment of area J_p = pi/32·(OD^4 - ID^4), m^4.
    pub fn polar_moment(&self) -> f64 {
        std::f64::consts::PI / 32.0 * (self.outer_diameter.powi(4) - self.inner_diameter.powi(4))
    }

    /// Element stiffness k_e = G·J_p·N/L, N·m/rad.
    pub fn element_stiffness(&self) -> f64 {
        self.shear_modulus * self.polar_moment() * self.elements as f64 / self.length
    }

    /// Inertia of the whole pipe rho·J_p·L, kg·m².
    pub fn pipe_inertia(&self) -> f64 {
        self.density * self.polar_moment() * self.length
    }

    /// Element inertia J_e = rho·J_p·L/N, kg·m².
    pub fn element_inertia(&self) -> f64 {
        self.pipe_inertia() / self.elements as f64
    }

    /// Torsional wave speed c = sqrt(G/rho), m/s.
    pub fn wave_speed(&self) -> f64 {
        (self.shear_modulus / self.density).sqrt()
    }

    /// Wave travel time L/c, s.
    pub fn travel_time(&self) -> f64 {
        self.length / self.wave_speed()
    }

    /// Characteristic pipe impedance Z = J_p·sqrt(G·rho), N·m·s/rad.
    pub fn impedance(&self) -> f64 {
        self.polar_moment() * (self.shear_modulus * self.density).sqrt()
    }

    /// The lumped chain of this string (node inertias, damping, element stiffness).
    pub fn chain(&self) -> Chain {
        let n = self.elements;
        let je = self.element_inertia();
        let de = self.damping * self.length / n as f64;
        let mut m = vec![je; n + 1];
        let mut d = vec![de; n + 1];
        m[0] = self.j_r + 0.5 * je;
        m[n] = self.j_b + 0.5 * je;
        d[0] = self.c_r + 0.5 * de;
        d[n] = self.c_b + 0.5 * de;
        Chain { m, d, k_e: self.element_stiffness(), c_e: 0.0 }
    }

    /// Lowest torsional mode (both ends free, Coulomb slopes 0) of the lumped string, Hz.
    pub fn lowest_mode_hz(&self) -> f64 {
        self.chain().linear_modes(0.0, 0.0).first().map_or(f64::NAN, |m| m.0 / (2.0 * std::f64::consts::PI))
    }

    /// Equivalent two-inertia model (4) matching the string's lowest mode.
    ///
    /// Rule: J_r,eq = J_r + J_pipe/2 and J_b,eq = J_b + J_pipe/2 (the total inertia, hence
    /// the rigid-body mode, is kept), c_r,eq = c_r + damping·L/2, c_b,eq = c_b + damping·L/2
    /// (all dissipation to the wellbore kept), c_eq = 0, and k_eq chosen so that the
    /// free-free frequency sqrt(k (J_r + J_b)/(J_r J_b)) of the two-inertia model equals the
    /// undamped natural frequency of the lowest mode of this lumped string (at its N).
    /// For N = 1 this is exactly the string (k_eq = G·J_p/L).
    pub fn equivalent_two_inertia(&self) -> PlantParams {
        let half = 0.5 * self.pipe_inertia();
        let (jr, jb) = (self.j_r + half, self.j_b + half);
        let undamped = StringParams { damping: 0.0, c_r: 0.0, c_b: 0.0, ..*self };
        let w1 = undamped.chain().linear_modes(0.0, 0.0).first().map_or(f64::NAN, |m| m.0);
        let k = w1 * w1 * jr * jb / (jr + jb);
        let dl = 0.5 * self.damping * self.length;
        PlantParams { j_r: jr, j_b: jb, k, c: 0.0, c_r: self.c_r + dl, c_b: self.c_b + dl, k_m: self.k_m }
    }
}

/// A chain of N + 1 lumped inertias coupled by N equal spring-dampers: the common form
/// of the string and of the two-inertia model (4).
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// Node inertias m_0..m_N, kg·m².
    pub m: Vec<f64>,
    /// Node damping to the ground (wellbore, c_r, c_b), N·m·s/rad.
    pub d: Vec<f64>,
    /// Element stiffness, N·m/rad.
    pub k_e: f64,
    /// Element (internal) damping, N·m·s/rad.
    pub c_e: f64,
}

/// The chain's start state from a two-body state y0 (layout of `drillstring::ix`): node
/// angles and speeds interpolated linearly between the ends (node 0 at phi_r, w_r; node N
/// at phi_b, w_b), the static twist of a string without distributed load. Writes the
/// angles into `phi` and the speeds into `w` (both of length N + 1 >= 2).
pub fn start_from_ends(y0: &[f64], phi: &mut [f64], w: &mut [f64]) {
    use super::drillstring::ix;
    let last = phi.len() - 1;
    for (i, (p, v)) in phi.iter_mut().zip(w.iter_mut()).enumerate() {
        let x = i as f64 / last as f64;
        *p = y0[ix::PHI_R] + x * (y0[ix::PHI_B] - y0[ix::PHI_R]);
        *v = y0[ix::W_R] + x * (y0[ix::W_B] - y0[ix::W_R]);
    }
}

impl Chain {
    /// The two-inertia model (4) as a chain with one element.
    pub fn two_inertia(p: &PlantParams) -> Chain {
        Chain { m: vec![p.j_r, p.j_b], d: vec![p.c_r, p.c_b], k_e: p.k, c_e: p.c }
    }

    /// Number of nodes N + 1.
    pub fn nodes(&self) -> usize {
        self.m.len()
    }

    /// First-order system matrix of the linearised chain in twist coordinates, state
    /// (e_0..e_{N-1}, w_0..w_N) with the element twists e_j = phi_j - phi_{j+1} (the absolute
    /// angle, a rigid-body coordinate, is left out so that no double zero eigenvalue is
    /// formed), with both ends slipping and the slip-law slopes `slope_top`, `slope_bit`
    /// (df/d|w|, N·m·s/rad) acting as extra damping at node 0 and node N.
    pub fn linear_matrix(&self, slope_top: f64, slope_bit: f64) -> DMatrix<f64> {
        let n = self.nodes();
        let ne = n - 1;
        let last = n - 1;
        let mut a = DMatrix::zeros(ne + n, ne + n);
        for j in 0..ne {
            a[(j, ne + j)] = 1.0;
            a[(j, ne + j + 1)] = -1.0;
        }
        for i in 0..n {
            let mi = self.m[i];
            let mut d = self.d[i];
            if i == 0 {
                d += slope_top;
            }
            if i == last {
                d += slope_bit;
            }
            let r = ne + i;
            a[(r, ne + i)] -= d / mi;
            if i > 0 {
                // element i-1 pulls with k_e e_{i-1} + c_e (w_{i-1} - w_i)
                a[(r, i - 1)] += self.k_e / mi;
                a[(r, ne + i - 1)] += self.c_e / mi;
                a[(r, ne + i)] -= self.c_e / mi;
            }
            if i < last {
                // element i pulls with -k_e e_i + c_e (w_{i+1} - w_i)
                a[(r, i)] -= self.k_e / mi;
                a[(r, ne + i + 1)] += self.c_e / mi;
                a[(r, ne + i)] -= self.c_e / mi;
            }
        }
        a
    }

    /// Modes of the linearised chain (see [`Chain::linear_matrix`]): (undamped natural
    /// frequency |lambda| in rad/s, damping ratio -Re(lambda)/|lambda|), one per
    /// complex-conjugate eigenvalue pair, ascending in frequency. Of the real eigenvalues,
    /// the one of smallest magnitude is the rigid-body speed mode (zero, or damped to the
    /// wellbore) and is left out unless it grows; any other real eigenvalue (an overdamped mode, or a mode
    /// that velocity-weakening friction makes grow without oscillating) is reported as
    /// (|lambda|, -sign(lambda)), i.e. damping ratio +1 (decaying) or -1 (growing), as
    /// MATLAB's `damp` does.
    pub fn linear_modes(&self, slope_top: f64, slope_bit: f64) -> Vec<(f64, f64)> {
        let a = self.linear_matrix(slope_top, slope_bit);
        let ev = a.complex_eigenvalues();
        let scale = ev.iter().map(|z| z.norm()).fold(0.0, f64::max).max(1e-300);
        let tol = 1e-9 * scale;
        let mut out: Vec<(f64, f64)> = ev
            .iter()
            .filter(|z| z.im > tol)
            .map(|z| {
                let r = z.norm();
                (r, -z.re / r)
            })
            .collect();
        let mut reals: Vec<f64> = ev.iter().filter(|z| z.im.abs() <= tol).map(|z| z.re).collect();
        reals.sort_by(|x, y| x.abs().total_cmp(&y.abs()));
        // The rigid-body mode never grows: a positive real eigenvalue is always reported.
        let skip = usize::from(reals.first().is_some_and(|&re| re <= tol));
        for &re in reals.iter().skip(skip) {
            if re != 0.0 {
                out.push((re.abs(), -re.signum()));
            }
        }
        out.sort_by(|x, y| x.0.total_cmp(&y.0));
        out
    }

    /// Stored energy Σ ½ m_i w_i² + Σ ½ k_e (phi_i - phi_{i+1})², J.
    pub fn stored_energy(&self, phi: &[f64], w: &[f64]) -> f64 {
        let kin: f64 = self.m.iter().zip(w).map(|(m, w)| 0.5 * m * w * w).sum();
        let el: f64 = phi.windows(2).map(|p| 0.5 * self.k_e * (p[0] - p[1]).powi(2)).sum();
        kin + el
    }

    /// Upper bound on the norm of the mode's system matrix in the energy norm, 1/s:
    /// sqrt(Gershgorin bound of M^-1/2 K M^-1/2) + Gershgorin bound of M^-1/2 C M^-1/2
    /// (K, C the stiffness and damping matrices). The undamped chain is skew-adjoint in
    /// the energy inner product, so this bounds the spectral radius and the growth of
    /// Taylor terms ||A^k x|| <= ||A||^k ||x|| used by the solver's truncation bound.
    pub fn norm_bound(&self) -> f64 {
        let n = self.nodes();
        let mut kb = 0.0_f64;
        let mut cb = 0.0_f64;
        for i in 0..n {
            let mut sk = 0.0;
            let mut sc = self.d[i] / self.m[i];
            let mut deg = 0.0;
            for j in [i.wrapping_sub(1), i + 1] {
                if j < n {
                    let s = (self.m[i] * self.m[j]).sqrt();
                    sk += self.k_e / s;
                    sc += self.c_e / s;
                    deg += 1.0;
                }
            }
            sk += deg * self.k_e / self.m[i];
            sc += deg * self.c_e / self.m[i];
            kb = kb.max(sk);
            cb = cb.max(sc);
        }
        kb.sqrt() + cb
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn five_inch_pipe_numbers_match_references() {
        let s = StringParams::field_5in_3000m();
        assert!((s.polar_moment() - 1.188e-5).abs() < 0.001e-5, "{}", s.polar_moment());
        assert!((s.impedance() - 296.5).abs() < 0.5, "{}", s.impedance());
        assert!((s.wave_speed() - 3178.0).abs() < 1.0);
        s.validate().unwrap();
    }

    #[test]
    fn validation_names_the_key() {
        let bad = StringParams { inner_diameter: 0.2, ..StringParams::default() };
        assert_eq!(bad.validate().unwrap_err().key, "string.inner_diameter");
        let bad = StringParams { elements: 0, ..StringParams::default() };
        assert_eq!(bad.validate().unwrap_err().key, "string.elements");
        let bad = StringParams { density: -1.0, ..StringParams::default() };
        assert_eq!(bad.validate().unwrap_err().key, "string.density");
    }

    #[test]
    fn equivalent_two_inertia_matches_the_lowest_mode() {
        let s = StringParams::field_5in_3000m();
        let eq = s.equivalent_two_inertia();
        let f_eq = eq.torsional_frequency() / (2.0 * std::f64::consts::PI);
        let undamped = StringParams { c_r: 0.0, c_b: 0.0, ..s };
        assert!((f_eq - undamped.lowest_mode_hz()).abs() < 1e-9 * f_eq);
        assert!((eq.j_r + eq.j_b - s.j_r - s.j_b - s.pipe_inertia()).abs() < 1e-9);
        // The references put the lowest mode of a 3,000 m string near 0.14 Hz.
        assert!(f_eq > 0.1 && f_eq < 0.2, "{f_eq}");
    }
}
