//! The n-element drillstring: a pipe of one or more sections (top to bit; each with its
//! own length, outer/inner diameter, shear modulus G and density rho) lumped into N
//! torsional elements between the top drive (node 0, inertia J_r, rotary friction) and
//! the bit (node N, inertia J_b, bit friction). Without a `[well]` the interior nodes are
//! smooth (no dry friction); with one, every node carries the wellbore (side) friction of
//! [`Well`] and the string runs on [`crate::sim::well_solver`].
//!
//! Per node i = 0..N, with phi_i (rad) and w_i (rad/s):
//! m_i w_i' = k_{i-1} (phi_{i-1} - phi_i) + k_i (phi_{i+1} - phi_i) + c_e (w_{i-1} - w_i) + c_e (w_{i+1} - w_i)
//!            - d_i w_i + [i = 0] T_m - [i = 0] T_f,r - [i = N] T_f,b,
//! (terms with a missing neighbour left out), where for the string
//! * element j lies in one section s and has length l_j = L_s/n_s (n_s elements in the
//!   section); k_j = G_s·J_p,s·n_s/L_s (N·m/rad), J_p,s = pi/32·(OD_s^4 - ID_s^4) (m^4);
//! * the element inertia J_e,j = rho_s·J_p,s·L_s/n_s is split half to each of its nodes
//!   (standard lumped mass): m_0 = J_r + J_e,0/2, m_N = J_b + J_e,N-1/2,
//!   m_i = (J_e,i-1 + J_e,i)/2 inside (J_e inside a uniform section);
//! * distributed damping to the wellbore (N·m·s/rad per m) is lumped like the inertia:
//!   d_i = damping·(l_{i-1} + l_i)/2 inside, plus c_r at node 0 and c_b at node N;
//! * no internal (element) damping: c_e = 0.
//!
//! A section interface is a node: the impedance change J_p·sqrt(G·rho) is carried exactly
//! by the stiffness and inertia of the elements on either side (each from its own
//! section's data), as the wave equation's interface conditions (continuity of angle and
//! of torque) require.
//!
//! Element distribution ([`StringParams::section_elements`]): `elements` N is for the
//! whole string and is shared among the sections in proportion to their length (the
//! largest-remainder rounding of N·L_s/L), with at least one element per section.
//! Why by length: the elements are then (nearly) equally long, so the lumped chain's
//! dispersion error, which grows with (l_j·omega/c)², is the same along the string, and
//! the explicit time step of the wellbore-friction solver (its limit ~ l_j/c_s) is not set
//! by one over-refined short section. A uniform `[string]` is one section with all N
//! elements: the chain is the same, operation for operation, as before sections existed.
//!
//! The paper's two-inertia model (4) is the same chain with N = 1, m = (J_r, J_b),
//! k = k, c_e = c, d = (c_r, c_b) ([`Chain::two_inertia`]). A string with N = 1 and
//! zero distributed damping is therefore the two-inertia model with k = G·J_p/L and half
//! the pipe inertia added to each end.

use nalgebra::DMatrix;

use super::params::PlantParams;
use crate::error::ParamError;

/// Standard gravity g, m/s².
pub const GRAVITY: f64 = 9.80665;

/// One pipe section (`[[string.sections]]`, or the uniform `[string]` keys). All SI.
/// Also the serde shape of one `[[string.sections]]` entry (every key required but `name`).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Section {
    /// Optional name (e.g. "drill pipe", "collar"), for messages and reports.
    #[serde(default)]
    pub name: Option<String>,
    /// Length L_s, m (> 0).
    pub length: f64,
    /// Outer diameter OD, m (> 0).
    pub outer_diameter: f64,
    /// Inner diameter ID, m (0 <= ID < OD).
    pub inner_diameter: f64,
    /// Shear modulus G, Pa (> 0).
    pub shear_modulus: f64,
    /// Density rho, kg/m³ (> 0).
    pub density: f64,
}

impl Section {
    /// Polar moment of area J_p = pi/32·(OD^4 - ID^4), m^4.
    pub fn polar_moment(&self) -> f64 {
        std::f64::consts::PI / 32.0 * (self.outer_diameter.powi(4) - self.inner_diameter.powi(4))
    }

    /// Cross-section area A = pi/4·(OD² - ID²), m².
    pub fn area(&self) -> f64 {
        std::f64::consts::PI / 4.0 * (self.outer_diameter.powi(2) - self.inner_diameter.powi(2))
    }

    /// Torsional wave speed c = sqrt(G/rho), m/s.
    pub fn wave_speed(&self) -> f64 {
        (self.shear_modulus / self.density).sqrt()
    }

    /// Characteristic impedance Z = J_p·sqrt(G·rho), N·m·s/rad.
    pub fn impedance(&self) -> f64 {
        self.polar_moment() * (self.shear_modulus * self.density).sqrt()
    }

    /// Torsional stiffness per unit length G·J_p, N·m²/rad.
    pub fn torsional_rigidity(&self) -> f64 {
        self.shear_modulus * self.polar_moment()
    }

    /// Checks the section; `key` is the prefix of its keys (`string` for the uniform
    /// keys, `string.sections[i]` for a section).
    pub fn validate(&self, key: &str) -> Result<(), ParamError> {
        for (k, v) in [
            ("length", self.length),
            ("outer_diameter", self.outer_diameter),
            ("shear_modulus", self.shear_modulus),
            ("density", self.density),
        ] {
            ParamError::check(&format!("{key}.{k}"), v, v > 0.0, "must be finite and > 0")?;
        }
        ParamError::check(
            &format!("{key}.inner_diameter"),
            self.inner_diameter,
            self.inner_diameter >= 0.0 && self.inner_diameter < self.outer_diameter,
            &format!("must be finite, >= 0 and < {key}.outer_diameter"),
        )
    }
}

/// The well path and the wellbore (side) friction along the string (`[well]`).
///
/// Side friction per metre (soft-string model): the normal force per metre of pipe lying
/// on the low side of the hole is its buoyed weight's component normal to the axis,
/// w_n = g·(rho - rho_mud)·A·sin(inc) (N/m), and the friction torque per metre is
/// F_c = mu·w_n·r_o (N·m/m), r_o = OD/2. Neglected: the tension × curvature (dogleg)
/// contribution to the normal force (the string's axial load pressing it against the
/// inside of a bend), tool joints and stabilisers (contact at larger radius and only at
/// points), the azimuth (only inclination enters; a change of azimuth adds dogleg and so
/// only the neglected tension × curvature term), and axial motion (the drag is all
/// torsional: no sliding along the hole while rotating). A slipping node feels f_rat·F_c
/// (the paper's dynamic level); a stuck node takes whatever torque keeps it stuck, up to
/// its static limit.
#[derive(Debug, Clone, PartialEq)]
pub struct Well {
    /// Survey stations (measured depth from the top drive, m; inclination from vertical,
    /// degrees), MD strictly increasing from 0; inclination linear in MD between
    /// stations and constant beyond the last one.
    pub survey: Vec<[f64; 2]>,
    /// Mud density rho_mud, kg/m³ (buoyancy); 0 = pipe in air (the paper's case).
    pub mud_density: f64,
    /// Static friction coefficient mu along the wellbore (>= 0).
    pub friction_static: f64,
    /// Dynamic/static ratio f_rat in (0, 1].
    pub friction_ratio: f64,
    /// Speed band omega_threshold, rad/s: a node slower than this may stick (the paper's
    /// open code); 0 = exact stick/slip (a node sticks only when its speed reaches 0).
    pub velocity_threshold: f64,
}

impl Well {
    /// Inclination at measured depth `md`, rad (linear between stations).
    pub fn inclination(&self, md: f64) -> f64 {
        let s = &self.survey;
        let deg = match s.iter().position(|p| p[0] > md) {
            None => s.last().map_or(0.0, |p| p[1]),
            Some(0) => s[0][1],
            Some(j) => {
                let (a, b) = (s[j - 1], s[j]);
                a[1] + (b[1] - a[1]) * (md - a[0]) / (b[0] - a[0])
            }
        };
        deg.to_radians()
    }

    /// Exact ∫_{x0}^{x1} sin(inc(x)) dx over the piecewise-linear inclination, m.
    pub fn sin_integral(&self, x0: f64, x1: f64) -> f64 {
        let mut cuts: Vec<f64> = vec![x0];
        cuts.extend(self.survey.iter().map(|p| p[0]).filter(|&m| m > x0 && m < x1));
        cuts.push(x1);
        let mut s = 0.0;
        for w in cuts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let (ia, ib) = (self.inclination(a), self.inclination(b));
            // inc linear on [a, b]: ∫ sin = (b - a)·(cos ia - cos ib)/(ib - ia).
            s += if (ib - ia).abs() > 1e-9 {
                (b - a) * (ia.cos() - ib.cos()) / (ib - ia)
            } else {
                (b - a) * (0.5 * (ia + ib)).sin()
            };
        }
        s
    }

    /// Static side-friction torque per metre F_c = mu·g·(rho - rho_mud)·A·sin(inc)·r_o at
    /// measured depth `md` on `sec`, N·m/m.
    pub fn side_torque_per_metre(&self, sec: &Section, md: f64) -> f64 {
        self.per_metre_factor(sec) * self.inclination(md).sin()
    }

    /// mu·g·(rho - rho_mud)·A·r_o of a section (F_c / sin(inc)), N·m/m.
    fn per_metre_factor(&self, sec: &Section) -> f64 {
        self.friction_static * GRAVITY * (sec.density - self.mud_density) * sec.area() * 0.5 * sec.outer_diameter
    }

    /// Checks `[well]` (keys dotted from the root).
    pub fn validate(&self, sections: &[Section]) -> Result<(), ParamError> {
        let s = &self.survey;
        ParamError::check(
            "well.survey",
            s.len() as f64,
            !s.is_empty(),
            "needs at least one station [md_m, inclination_deg]",
        )?;
        ParamError::check(
            "well.survey",
            s[0][0],
            s[0][0] == 0.0,
            "the first station's measured depth must be 0 (the top drive)",
        )?;
        for (i, p) in s.iter().enumerate() {
            ParamError::check(
                &format!("well.survey[{i}]"),
                p[1],
                (0.0..=180.0).contains(&p[1]),
                "inclination must be in [0, 180] degrees",
            )?;
            if i > 0 {
                ParamError::check(
                    &format!("well.survey[{i}]"),
                    p[0],
                    p[0] > s[i - 1][0],
                    "measured depth must increase strictly from station to station (m)",
                )?;
            }
        }
        let mu = self.friction_static;
        ParamError::check("well.friction_static", mu, mu >= 0.0, "must be finite and >= 0")?;
        let r = self.friction_ratio;
        ParamError::check("well.friction_ratio", r, r > 0.0 && r <= 1.0, "must be in (0, 1] (dynamic / static)")?;
        let v = self.velocity_threshold;
        ParamError::check(
            "well.velocity_threshold",
            v,
            v >= 0.0,
            "must be finite and >= 0 (rad/s; 0 = exact stick/slip)",
        )?;
        let md = self.mud_density;
        let lightest = sections.iter().map(|s| s.density).fold(f64::INFINITY, f64::min);
        ParamError::check(
            "well.mud_density",
            md,
            md >= 0.0 && md < lightest,
            "must be finite, >= 0 and below the pipe density (kg/m³)",
        )
    }
}

/// The n-element string (`[string]`, `[[string.sections]]`, `[well]` and the end data of
/// `[plant]`): the one string type of the crate, built once from the scenario file.
#[derive(Debug, Clone, PartialEq)]
pub struct StringParams {
    /// Sections top to bit (a uniform `[string]` is one section).
    pub sections: Vec<Section>,
    /// True when the file gave `[[string.sections]]` (error keys name `string.sections[i]`).
    pub sectioned: bool,
    /// Distributed viscous damping to the wellbore, N·m·s/rad per metre of pipe. Default 0.
    pub damping: f64,
    /// Number of elements N for the whole string (>= number of sections). Default 60.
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
    /// Well path and wellbore friction (None: vertical, no side friction).
    pub well: Option<Well>,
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
            sections: vec![Section {
                name: None,
                length: 3000.0,
                outer_diameter: 0.127,
                inner_diameter: 0.1086,
                shear_modulus: 79.3e9,
                density: 7850.0,
            }],
            sectioned: false,
            damping: 0.0,
            elements: 60,
            j_r: 2900.0,
            j_b: 400.0,
            c_r: 50.0,
            c_b: 20.0,
            k_m: 1.0,
            well: None,
        }
    }

    /// A uniform string (one section) of this pipe with the other fields of `self`.
    pub fn uniform(
        self,
        length: f64,
        outer_diameter: f64,
        inner_diameter: f64,
        shear_modulus: f64,
        density: f64,
    ) -> Self {
        let sec = Section { name: None, length, outer_diameter, inner_diameter, shear_modulus, density };
        StringParams { sections: vec![sec], sectioned: false, ..self }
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

    /// The top section.
    pub fn top(&self) -> &Section {
        &self.sections[0]
    }

    /// Checks every field. Keys are the scenario keys (`string.length`,
    /// `string.sections[1].length`, `plant.J_r`, `well.survey`, ...).
    pub fn validate(&self) -> Result<(), ParamError> {
        ParamError::check(
            "string.sections",
            self.sections.len() as f64,
            !self.sections.is_empty(),
            "needs at least one section",
        )?;
        for (i, s) in self.sections.iter().enumerate() {
            let key = if self.sectioned { format!("string.sections[{i}]") } else { "string".to_string() };
            s.validate(&key)?;
        }
        let positive = [("plant.J_r", self.j_r), ("plant.J_b", self.j_b), ("plant.k_m", self.k_m)];
        for (key, v) in positive {
            ParamError::check(key, v, v > 0.0, "must be finite and > 0")?;
        }
        let nonneg = [("string.damping", self.damping), ("plant.c_r", self.c_r), ("plant.c_b", self.c_b)];
        for (key, v) in nonneg {
            ParamError::check(key, v, v >= 0.0, "must be finite and >= 0")?;
        }
        ParamError::check(
            "string.elements",
            self.elements as f64,
            self.elements >= 1 && self.elements <= 10_000,
            "must be an integer in 1..=10000",
        )?;
        ParamError::check(
            "string.elements",
            self.elements as f64,
            self.elements >= self.sections.len(),
            &format!(
                "must be at least the number of sections ({}): every section needs an element",
                self.sections.len()
            ),
        )?;
        self.well.as_ref().map_or(Ok(()), |w| w.validate(&self.sections))
    }

    /// Total length L = Σ L_s, m.
    pub fn length(&self) -> f64 {
        self.sections.iter().map(|s| s.length).sum()
    }

    /// Polar moment of area of the top section, m^4 (the pipe the top drive sees).
    pub fn polar_moment(&self) -> f64 {
        self.top().polar_moment()
    }

    /// Elements per section: the largest-remainder rounding of N·L_s/L with at least one
    /// per section (module docs: why by length). Sums to N (N >= number of sections).
    pub fn section_elements(&self) -> Vec<usize> {
        let n = self.elements;
        let ns = self.sections.len();
        if ns == 1 {
            return vec![n];
        }
        let total = self.length();
        let quota: Vec<f64> = self.sections.iter().map(|s| n as f64 * s.length / total).collect();
        let mut count: Vec<usize> = quota.iter().map(|q| (q.floor() as usize).max(1)).collect();
        // Hand out (or take back) the difference by the largest (smallest) remainders.
        loop {
            let sum: usize = count.iter().sum();
            if sum == n {
                break;
            }
            let rem = |i: usize| quota[i] - count[i] as f64;
            if sum < n {
                let i = (0..ns).max_by(|&a, &b| rem(a).total_cmp(&rem(b)).then(b.cmp(&a))).unwrap_or(0);
                count[i] += 1;
            } else {
                let i = (0..ns).filter(|&i| count[i] > 1).min_by(|&a, &b| rem(a).total_cmp(&rem(b))).unwrap_or(0);
                count[i] -= 1;
            }
        }
        count
    }

    /// Per element: (section index, element length l_j m, stiffness k_j N·m/rad, inertia
    /// J_e,j kg·m²), top to bit.
    pub fn element_data(&self) -> Vec<(usize, f64, f64, f64)> {
        let counts = self.section_elements();
        let mut out = Vec::with_capacity(self.elements);
        for (si, (s, &n)) in self.sections.iter().zip(&counts).enumerate() {
            // Same operations as the uniform string had: G·J_p·N/L and rho·J_p·L/N.
            let k = s.shear_modulus * s.polar_moment() * n as f64 / s.length;
            let je = s.density * s.polar_moment() * s.length / n as f64;
            let l = s.length / n as f64;
            out.extend(std::iter::repeat_n((si, l, k, je), n));
        }
        out
    }

    /// Node positions (measured depth of nodes 0..N), m.
    pub fn node_depths(&self) -> Vec<f64> {
        let mut x = vec![0.0];
        let mut start = 0.0;
        for (s, &n) in self.sections.iter().zip(&self.section_elements()) {
            for j in 1..=n {
                x.push(start + s.length * j as f64 / n as f64);
            }
            start += s.length;
        }
        x
    }

    /// Inertia of the whole pipe Σ rho_s·J_p,s·L_s, kg·m².
    pub fn pipe_inertia(&self) -> f64 {
        self.sections.iter().map(|s| s.density * s.polar_moment() * s.length).sum()
    }

    /// Mean element inertia J_pipe/N, kg·m² (the element inertia of a uniform string).
    pub fn element_inertia(&self) -> f64 {
        self.pipe_inertia() / self.elements as f64
    }

    /// Static torsional stiffness of the whole pipe (sections in series) 1/Σ L_s/(G_s J_p,s), N·m/rad.
    pub fn stiffness(&self) -> f64 {
        if let [s] = self.sections.as_slice() {
            return s.shear_modulus * s.polar_moment() / s.length;
        }
        1.0 / self.sections.iter().map(|s| s.length / s.torsional_rigidity()).sum::<f64>()
    }

    /// Wave speed of the top section sqrt(G/rho), m/s.
    pub fn wave_speed(&self) -> f64 {
        self.top().wave_speed()
    }

    /// Wave travel time top to bit Σ L_s/c_s, s.
    pub fn travel_time(&self) -> f64 {
        self.sections.iter().map(|s| s.length / s.wave_speed()).sum()
    }

    /// Characteristic impedance of the top section Z = J_p·sqrt(G·rho), N·m·s/rad (what
    /// a top drive matches).
    pub fn impedance(&self) -> f64 {
        self.top().impedance()
    }

    /// Static side-friction limit of each node (N·m): the integral of F_c over the
    /// node's half elements (exact over the piecewise-linear inclination). All zero
    /// without a `[well]`.
    pub fn side_friction_limits(&self) -> Vec<f64> {
        let n = self.elements;
        let mut f = vec![0.0; n + 1];
        let Some(well) = &self.well else { return f };
        let x = self.node_depths();
        for (j, &(si, _, _, _)) in self.element_data().iter().enumerate() {
            let fac = well.per_metre_factor(&self.sections[si]);
            let mid = 0.5 * (x[j] + x[j + 1]);
            f[j] += fac * well.sin_integral(x[j], mid);
            f[j + 1] += fac * well.sin_integral(mid, x[j + 1]);
        }
        f
    }

    /// The paper's break-off torque (27)/(38): τ_m = ∫_0^L F_c dx, N·m (exact integral).
    pub fn break_off_torque(&self) -> f64 {
        let Some(well) = &self.well else { return 0.0 };
        let mut start = 0.0;
        let mut t = 0.0;
        for s in &self.sections {
            t += well.per_metre_factor(s) * well.sin_integral(start, start + s.length);
            start += s.length;
        }
        t
    }

    /// The lumped chain of this string (node inertias, damping, element stiffnesses).
    pub fn chain(&self) -> Chain {
        let n = self.elements;
        let el = self.element_data();
        let mut m = vec![0.0; n + 1];
        let mut d = vec![0.0; n + 1];
        let mut k = Vec::with_capacity(n);
        if self.sections.len() == 1 {
            // The uniform string, operation for operation as before sections existed.
            let je = el[0].3;
            let de = self.damping * self.sections[0].length / n as f64;
            m.iter_mut().for_each(|v| *v = je);
            d.iter_mut().for_each(|v| *v = de);
            m[0] = self.j_r + 0.5 * je;
            m[n] = self.j_b + 0.5 * je;
            d[0] = self.c_r + 0.5 * de;
            d[n] = self.c_b + 0.5 * de;
            k.resize(n, el[0].2);
        } else {
            for (j, &(_, l, kj, je)) in el.iter().enumerate() {
                m[j] += 0.5 * je;
                m[j + 1] += 0.5 * je;
                d[j] += 0.5 * self.damping * l;
                d[j + 1] += 0.5 * self.damping * l;
                k.push(kj);
            }
            m[0] += self.j_r;
            m[n] += self.j_b;
            d[0] += self.c_r;
            d[n] += self.c_b;
        }
        Chain { m, d, k, c_e: 0.0 }
    }

    /// Lowest torsional mode (both ends free, Coulomb slopes 0) of the lumped string, Hz.
    ///
    /// Up to [`DENSE_MODES_MAX_NODES`] nodes: the natural frequency |lambda| of the damped
    /// chain's lowest complex eigenvalue pair (dense eigenvalues, as always). Above: the
    /// undamped chain's lowest frequency by Sturm bisection on the symmetric tridiagonal
    /// M^-1/2 K M^-1/2 (O(N) per bisection step; the damping changes |lambda| only at
    /// second order in the damping ratio).
    pub fn lowest_mode_hz(&self) -> f64 {
        let ch = self.chain();
        if ch.nodes() > DENSE_MODES_MAX_NODES {
            return ch.undamped_frequencies(1).first().map_or(f64::NAN, |w| w / (2.0 * std::f64::consts::PI));
        }
        ch.linear_modes(0.0, 0.0).first().map_or(f64::NAN, |m| m.0 / (2.0 * std::f64::consts::PI))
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
        let undamped = StringParams { damping: 0.0, c_r: 0.0, c_b: 0.0, well: None, ..self.clone() };
        let ch = undamped.chain();
        let w1 = if ch.nodes() > DENSE_MODES_MAX_NODES {
            ch.undamped_frequencies(1).first().copied().unwrap_or(f64::NAN)
        } else {
            ch.linear_modes(0.0, 0.0).first().map_or(f64::NAN, |m| m.0)
        };
        let k = w1 * w1 * jr * jb / (jr + jb);
        let dl = 0.5 * self.damping * self.length();
        PlantParams { j_r: jr, j_b: jb, k, c: 0.0, c_r: self.c_r + dl, c_b: self.c_b + dl, k_m: self.k_m }
    }
}

/// Largest chain (nodes) whose modes are computed from the dense eigenvalues of the
/// first-order system (O(N³): 0.15 s at 400 nodes); above, the undamped tridiagonal
/// problem by Sturm bisection ([`Chain::undamped_frequencies`]).
pub const DENSE_MODES_MAX_NODES: usize = 401;

/// The linearised chain's spectrum ([`Chain::spectrum`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Spectrum {
    /// Oscillatory modes, one per complex-conjugate pair: (undamped natural frequency
    /// |lambda| rad/s, damping ratio -Re(lambda)/|lambda|), ascending in frequency.
    pub oscillatory: Vec<(f64, f64)>,
    /// Real (non-oscillatory) eigenvalues lambda, 1/s, largest first (> 0: grows as
    /// exp(lambda t); < 0: an overdamped decay with time constant -1/lambda). The rigid
    /// body's root is left out unless it grows.
    pub real: Vec<f64>,
}

/// A chain of N + 1 lumped inertias coupled by N spring-dampers: the common form
/// of the string and of the two-inertia model (4).
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// Node inertias m_0..m_N, kg·m².
    pub m: Vec<f64>,
    /// Node damping to the ground (wellbore, c_r, c_b), N·m·s/rad.
    pub d: Vec<f64>,
    /// Element stiffnesses k_0..k_{N-1}, N·m/rad (element j joins nodes j and j + 1).
    pub k: Vec<f64>,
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

/// Eigenvalues below `x` of the symmetric tridiagonal matrix with diagonal `a` and squared
/// off-diagonal `b2` (Sturm count of the LDLᵀ pivots; a zero pivot is nudged to
/// EPSILON·scale).
pub fn sturm_count(a: &[f64], b2: &[f64], x: f64) -> usize {
    let mut q = a[0] - x;
    let mut neg = usize::from(q < 0.0);
    for i in 1..a.len() {
        let qq = if q == 0.0 { f64::EPSILON * (a[i].abs() + x.abs()).max(1e-300) } else { q };
        q = a[i] - x - b2[i - 1] / qq;
        neg += usize::from(q < 0.0);
    }
    neg
}

impl Chain {
    /// The two-inertia model (4) as a chain with one element.
    pub fn two_inertia(p: &PlantParams) -> Chain {
        Chain { m: vec![p.j_r, p.j_b], d: vec![p.c_r, p.c_b], k: vec![p.k], c_e: p.c }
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
                // element i-1 pulls with k_{i-1} e_{i-1} + c_e (w_{i-1} - w_i)
                a[(r, i - 1)] += self.k[i - 1] / mi;
                a[(r, ne + i - 1)] += self.c_e / mi;
                a[(r, ne + i)] -= self.c_e / mi;
            }
            if i < last {
                // element i pulls with -k_i e_i + c_e (w_{i+1} - w_i)
                a[(r, i)] -= self.k[i] / mi;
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
        let sp = self.spectrum(slope_top, slope_bit);
        let mut out = sp.oscillatory;
        out.extend(sp.real.iter().map(|&re| (re.abs(), -re.signum())));
        out.sort_by(|x, y| x.0.total_cmp(&y.0));
        out
    }

    /// The linearised chain's eigenvalues sorted into oscillatory modes and real roots
    /// ([`Spectrum`]); the rigid-body root (the real eigenvalue of smallest magnitude,
    /// zero or damped to the wellbore) is left out unless it grows.
    pub fn spectrum(&self, slope_top: f64, slope_bit: f64) -> Spectrum {
        let a = self.linear_matrix(slope_top, slope_bit);
        let ev = a.complex_eigenvalues();
        let scale = ev.iter().map(|z| z.norm()).fold(0.0, f64::max).max(1e-300);
        let tol = 1e-9 * scale;
        let mut oscillatory: Vec<(f64, f64)> = ev
            .iter()
            .filter(|z| z.im > tol)
            .map(|z| {
                let r = z.norm();
                (r, -z.re / r)
            })
            .collect();
        oscillatory.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut real: Vec<f64> = ev.iter().filter(|z| z.im.abs() <= tol).map(|z| z.re).collect();
        real.sort_by(|x, y| x.abs().total_cmp(&y.abs()));
        if real.first().is_some_and(|&re| re <= tol) {
            real.remove(0);
        }
        real.retain(|&re| re != 0.0);
        real.sort_by(|x, y| y.total_cmp(x));
        Spectrum { oscillatory, real }
    }

    /// Undamped natural frequencies (rad/s) of the chain with free ends, the lowest
    /// `count` non-zero ones ascending: the eigenvalues omega² of the symmetric tridiagonal
    /// T = M^-1/2 K M^-1/2 (K the stiffness matrix of the chain, diagonal k_{i-1} + k_i,
    /// off-diagonal -k_i), found by Sturm-sequence bisection. The number of eigenvalues of
    /// T below x is the number of negative pivots q_i of the LDLᵀ factorisation of T - x I,
    /// q_0 = a_0 - x, q_i = a_i - x - b_{i-1}²/q_{i-1}; each bisection is O(N), so the
    /// lowest modes of a 10,000-element string take milliseconds (no N×N matrix is formed).
    /// The zero eigenvalue (rigid rotation) is skipped.
    pub fn undamped_frequencies(&self, count: usize) -> Vec<f64> {
        let n = self.nodes();
        let a: Vec<f64> = (0..n)
            .map(|i| {
                let kl = if i > 0 { self.k[i - 1] } else { 0.0 };
                let kr = if i + 1 < n { self.k[i] } else { 0.0 };
                (kl + kr) / self.m[i]
            })
            .collect();
        let b2: Vec<f64> = (0..n - 1).map(|i| self.k[i] * self.k[i] / (self.m[i] * self.m[i + 1])).collect();
        let below = |x: f64| sturm_count(&a, &b2, x);
        // Gershgorin: every eigenvalue of T is below max_i a_i + |b_{i-1}| + |b_i|.
        let off = |i: usize| b2.get(i).map_or(0.0, |v| v.sqrt());
        let upper = (0..n).map(|i| a[i] + off(i) + if i > 0 { off(i - 1) } else { 0.0 }).fold(0.0, f64::max);
        let mut out = Vec::new();
        // Eigenvalue index j (0 = rigid, ~0) ascending: bisection on the count.
        for j in 1..n.min(count + 1) {
            let (mut lo, mut hi) = (0.0_f64, upper * (1.0 + 1e-12) + 1e-300);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if below(mid) > j {
                    hi = mid;
                } else {
                    lo = mid;
                }
                if hi - lo <= 1e-15 * hi {
                    break;
                }
            }
            out.push((0.5 * (lo + hi)).sqrt());
        }
        out
    }

    /// Stored energy Σ ½ m_i w_i² + Σ ½ k_j (phi_j - phi_{j+1})², J.
    pub fn stored_energy(&self, phi: &[f64], w: &[f64]) -> f64 {
        let kin: f64 = self.m.iter().zip(w).map(|(m, w)| 0.5 * m * w * w).sum();
        let el: f64 = phi.windows(2).zip(&self.k).map(|(p, k)| 0.5 * k * (p[0] - p[1]).powi(2)).sum();
        kin + el
    }

    /// The element stiffness when every element has the same one (a uniform string, the
    /// two-inertia model), N·m/rad.
    pub fn uniform_k(&self) -> Option<f64> {
        let k0 = *self.k.first()?;
        self.k.iter().all(|&k| k == k0).then_some(k0)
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
            let mut ksum = 0.0;
            for j in [i.wrapping_sub(1), i + 1] {
                if j < n {
                    let s = (self.m[i] * self.m[j]).sqrt();
                    let kij = self.k[i.min(j)];
                    sk += kij / s;
                    sc += self.c_e / s;
                    deg += 1.0;
                    ksum += kij;
                }
            }
            sk += ksum / self.m[i];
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
        let mut bad = StringParams::default();
        bad.sections[0].inner_diameter = 0.2;
        assert_eq!(bad.validate().unwrap_err().key, "string.inner_diameter");
        let bad = StringParams { elements: 0, ..StringParams::default() };
        assert_eq!(bad.validate().unwrap_err().key, "string.elements");
        let mut bad = StringParams::default();
        bad.sections[0].density = -1.0;
        assert_eq!(bad.validate().unwrap_err().key, "string.density");
    }

    #[test]
    fn equivalent_two_inertia_matches_the_lowest_mode() {
        let s = StringParams::field_5in_3000m();
        let eq = s.equivalent_two_inertia();
        let f_eq = eq.torsional_frequency() / (2.0 * std::f64::consts::PI);
        let undamped = StringParams { c_r: 0.0, c_b: 0.0, ..s.clone() };
        assert!((f_eq - undamped.lowest_mode_hz()).abs() < 1e-9 * f_eq);
        assert!((eq.j_r + eq.j_b - s.j_r - s.j_b - s.pipe_inertia()).abs() < 1e-9);
        // The references put the lowest mode of a 3,000 m string near 0.14 Hz.
        assert!(f_eq > 0.1 && f_eq < 0.2, "{f_eq}");
    }
}
