//! The analytic stability map of Fig. 5: on a grid of equilibrium speeds Omega (rad/s)
//! and weights on bit Wob (N), the Routh-Hurwitz conditions (17) of the reduced slip
//! model (11) with the decaying friction (15), with the corrected coefficients a1, a2,
//! a3 and Jacobian (16) of [`crate::plant::linear`], each point cross-checked against
//! the eigenvalues of (16) computed numerically (nalgebra's Schur decomposition).
//!
//! At a point (Omega, Wob) the equilibrium is the slip equilibrium of speed Omega; the
//! input holding it is u = k_m^{-1} [(c_r + c_b) Omega + f_r(Omega) + f_b(Omega)]
//! ([`crate::plant::linear::SlipModel::holding_input`]), so every point with Omega > 0
//! is an equilibrium of (11). The friction slopes are d_r = f_r'(Omega) and
//! d_b = Wob R_b mu_b'(Omega) with the scenario's laws: (15) when both laws are
//! `exponential`; any other law is used through its slope (Coulomb: 0), and the map's
//! [`StabilityMap::notes`] say so.
//!
//! Verdicts: `stable` is true when both tests say asymptotically stable. A point within
//! the marginal band of either test ([`crate::plant::linear::MARGINAL_REL_TOL`]) is
//! reported `stable = false` (not shown to be asymptotically stable). A point where one
//! test says stable and the other unstable is a [`AnalysisError::VerdictMismatch`]: the
//! map fails loudly, naming the point.
//!
//! Grid order: Omega is the first (slowest) axis, Wob the second.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::{push_num, AnalysisError, GridAxis};
use crate::error::{Error, InputError};
use crate::input::ScenarioSpec;
use crate::io::write_atomic;
use crate::plant::linear::{
    common_verdict, critical_wob, eigen_verdict, slip_jacobian, CharPoly, LinearError, Stability, StabilityCheck,
    MARGINAL_REL_TOL,
};
use crate::plant::{BitFriction, Friction, PlantParams, SlipLaw};
use crate::plot::{heat_map_svg, HeatGrid, HeatMap, Series};

/// CSV header of a stability map (a user contract).
pub const STABILITY_CSV_HEADER: &str = "omega,wob,stable,a1,a2,a3,max_real_eigenvalue";

/// One grid point of a stability map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StabilityRow {
    /// Equilibrium speed Omega, rad/s.
    pub omega: f64,
    /// Weight on bit, N.
    pub wob: f64,
    /// Common verdict of the two tests (`Marginal` when either is marginal).
    pub verdict: Stability,
    /// a1 of (17), corrected, 1/s.
    pub a1: f64,
    /// a2 of (17), corrected, 1/s².
    pub a2: f64,
    /// a3 of (17), 1/s³.
    pub a3: f64,
    /// Largest real part of the eigenvalues of (16), corrected, 1/s.
    pub max_real: f64,
}

impl StabilityRow {
    /// True when the equilibrium is asymptotically stable by both tests.
    pub fn stable(&self) -> bool {
        self.verdict == Stability::Stable
    }
}

/// A stability map over (Omega, Wob).
#[derive(Debug, Clone)]
pub struct StabilityMap {
    /// Scenario name.
    pub scenario: String,
    /// Mechanical parameters used.
    pub params: PlantParams,
    /// Rotary-table friction used (slip law and levels).
    pub rotary: Friction,
    /// Bit friction coefficients used.
    pub bit: BitFriction,
    /// Omega axis (rad/s), the first (slowest) grid axis.
    pub omega: GridAxis,
    /// Wob axis (N), the second grid axis.
    pub wob: GridAxis,
    /// Rows in grid order: index = i_omega * wob.n + i_wob.
    pub rows: Vec<StabilityRow>,
    /// Remarks for the user (e.g. non-exponential friction laws used through their slopes).
    pub notes: Vec<String>,
}

/// Computes the map for the scenario's plant and friction (its `operation.wob` is
/// replaced by the grid's Wob). Omega must be > 0 (both inertias slipping forward) and
/// Wob >= 0. Parallel (rayon, over Omega rows).
pub fn stability_map(spec: &ScenarioSpec, omega: GridAxis, wob: GridAxis) -> Result<StabilityMap, AnalysisError> {
    if omega.start <= 0.0 {
        return Err(InputError::key(
            "--omega",
            "omega",
            format!("START = {} must be > 0: the slip equilibrium of (11) has Omega > 0", omega.start),
        )
        .into());
    }
    if wob.start < 0.0 {
        return Err(
            InputError::key("--wob", "wob", format!("START = {} must be >= 0 (weight on bit, N)", wob.start)).into()
        );
    }
    let (params, rotary, bit) = (spec.plant, spec.rotary, spec.bit);
    let law_note = |end: &str, law: SlipLaw| {
        let how = match law {
            SlipLaw::Exponential { .. } => return None,
            SlipLaw::Coulomb => {
                "`coulomb`, not the exponential (15): used through its slope d = 0 (no negative damping)"
            }
            SlipLaw::Quotient { .. } => "`quotient` (8), not the exponential (15): used through its slope df/dw",
        };
        Some(format!("{end} friction law is {how}"))
    };
    let mut notes: Vec<String> =
        law_note("rotary-table", rotary.law).into_iter().chain(law_note("bit", bit.law)).collect();
    if !spec.operation.steps.is_empty() {
        notes
            .push("the scenario's [[operation.steps]] are ignored: the map uses its base friction coefficients".into());
    }

    // One task per Omega row; the first failing point in grid order is reported.
    let rows: Vec<Result<Vec<StabilityRow>, AnalysisError>> = (0..omega.n)
        .into_par_iter()
        .map(|i| {
            let om = omega.value(i);
            let d_r = rotary.slip_slope(om);
            (0..wob.n)
                .map(|j| {
                    let w = wob.value(j);
                    let pt = check_point(&params, d_r, bit.at_wob(w).slip_slope(om))
                        .map_err(|source| AnalysisError::VerdictMismatch { omega: om, wob: w, source })?;
                    let CharPoly { a1, a2, a3 } = pt.poly;
                    Ok(StabilityRow { omega: om, wob: w, verdict: pt.verdict, a1, a2, a3, max_real: pt.max_real })
                })
                .collect()
        })
        .collect();
    let flat = rows.into_iter().collect::<Result<Vec<_>, _>>()?.concat();
    Ok(StabilityMap { scenario: spec.name.clone(), params, rotary, bit, omega, wob, rows: flat, notes })
}

impl StabilityMap {
    /// The row at grid indices (i_omega, i_wob).
    pub fn at(&self, i_omega: usize, i_wob: usize) -> &StabilityRow {
        &self.rows[i_omega * self.wob.n + i_wob]
    }

    /// Number of stable points.
    pub fn stable_count(&self) -> usize {
        self.rows.iter().filter(|r| r.stable()).count()
    }

    /// The analytic boundary Wob_crit(Omega) of [`critical_wob`] at `samples` speeds
    /// across the Omega range: (Omega, Wob_crit) with `None` where the equilibrium is
    /// stable for every Wob >= 0.
    pub fn boundary(&self, samples: usize) -> Vec<(f64, Option<f64>)> {
        let ax = GridAxis { key: "omega".into(), start: self.omega.start, stop: self.omega.stop, n: samples.max(2) };
        let ax = if self.omega.n == 1 { GridAxis { n: 1, ..ax } } else { ax };
        ax.values()
            .into_iter()
            .map(|om| (om, critical_wob(&self.params, &self.rotary, &self.bit, om).critical))
            .collect()
    }

    /// CSV: header [`STABILITY_CSV_HEADER`], one row per grid point in grid order
    /// (numbers in shortest round-trip form). Formatted in parallel.
    pub fn to_csv(&self) -> String {
        let chunks: Vec<Vec<u8>> = self
            .rows
            .par_chunks(self.wob.n.max(1))
            .map(|rows| {
                let mut b = Vec::with_capacity(rows.len() * 96);
                for r in rows {
                    push_num(&mut b, r.omega);
                    b.push(b',');
                    push_num(&mut b, r.wob);
                    b.extend_from_slice(if r.stable() { b",true" } else { b",false" });
                    for x in [r.a1, r.a2, r.a3, r.max_real] {
                        b.push(b',');
                        push_num(&mut b, x);
                    }
                    b.push(b'\n');
                }
                b
            })
            .collect();
        let mut out = format!("{STABILITY_CSV_HEADER}\n").into_bytes();
        chunks.into_iter().for_each(|c| out.extend(c));
        String::from_utf8(out).unwrap_or_default()
    }

    /// SVG map in the style of Fig. 5 (drawn by [`crate::plot::heat_map_svg`]): Omega
    /// (x) against Wob (y), stable points light green, unstable red, marginal grey,
    /// and the analytic boundary Wob_crit(Omega) as a blue curve; the notes in the
    /// footer. Runs of equal verdict along Wob are merged, so the file stays small
    /// for fine grids.
    pub fn to_svg(&self) -> Result<String, Error> {
        let class = |v: Stability| match v {
            Stability::Stable => 0.0,
            Stability::Unstable => 1.0,
            Stability::Marginal => 2.0,
        };
        let (nx, ny) = (self.omega.n, self.wob.n);
        let mut values = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            values.extend((0..nx).map(|i| class(self.at(i, j).verdict)));
        }
        let boundary: Vec<(f64, f64)> =
            self.boundary(400).into_iter().map(|(o, c)| (o, c.unwrap_or(f64::NAN))).collect();
        let map = HeatMap {
            title: format!("Stability of the slip equilibrium: {} (Fig. 5)", self.scenario),
            subtitle: format!(
                "model (11), friction laws {} (table) / {} (bit); corrected (16)-(17); {} x {} points, {} stable",
                self.rotary.law.name(),
                self.bit.law.name(),
                nx,
                ny,
                self.stable_count()
            ),
            x_label: "equilibrium speed Omega (rad/s)".into(),
            y_label: "weight on bit Wob (N)".into(),
            grid: HeatGrid {
                x: self.omega.values(),
                y: self.wob.values(),
                values,
                value_label: "verdict (17)".into(),
                range: None,
                classes: vec![
                    ("stable".into(), (207, 232, 207)),
                    ("unstable".into(), (217, 83, 79)),
                    ("marginal".into(), (154, 154, 154)),
                ],
            },
            overlay: vec![Series::line("Wob_crit(Omega), analytic boundary", boundary).color((31, 58, 147)).width(2)],
            notes: self.notes.iter().map(|n| format!("note: {n}")).collect(),
            size: (900, 640),
        };
        heat_map_svg(&map)
    }

    /// Writes `stability.csv` and `stability.svg` into `dir` (atomically); returns their paths.
    pub fn write(&self, dir: &Path) -> Result<(PathBuf, PathBuf), AnalysisError> {
        let csv = dir.join("stability.csv");
        let svg = dir.join("stability.svg");
        write_atomic(&csv, self.to_csv().as_bytes())?;
        write_atomic(&svg, self.to_svg()?.as_bytes())?;
        Ok((csv, svg))
    }
}

// ---------------------------------------------------------------------------------
// The per-point check
// ---------------------------------------------------------------------------------

/// Both stability tests at one point, as used by [`stability_map`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointCheck {
    /// Corrected (17) from the parameters and slopes.
    pub poly: CharPoly,
    /// Largest real part of the eigenvalues of (16), 1/s.
    pub max_real: f64,
    /// Verdict of (17).
    pub routh: Stability,
    /// Common verdict (`Marginal` if either test is marginal).
    pub verdict: Stability,
}

/// Band (relative to the Frobenius norm of (16)) inside which [`check_point`] recomputes
/// the eigenvalues with nalgebra's Schur decomposition instead of the fast cubic path.
pub const SCHUR_BAND: f64 = 1e-5;

/// Routh-Hurwitz (17) and eigenvalues of (16) at friction slopes (d_r, d_b) (N·m·s/rad),
/// with the same tolerances and verdict rules as
/// [`StabilityCheck`], but fast enough for 10^6
/// points:
///
/// - (17): a1, a2, a3 by the corrected closed forms ([`CharPoly::from_slopes`]), verdict
///   with the margins relative to the term magnitudes of the numeric matrix;
/// - eigenvalues: the numeric matrix (16) ([`slip_jacobian`]) is reduced to its own
///   characteristic polynomial through its invariants (trace, principal minors and
///   determinant computed from the matrix entries, [`CharPoly::from_matrix`], not from the
///   closed forms), whose roots are found by the trigonometric/Cardano formula for the
///   real root, two Newton polishing steps and deflation to a quadratic. Where the
///   largest real part is within [`SCHUR_BAND`]·|J|_F of zero (the only place where
///   the two tests could plausibly disagree through rounding), the eigenvalues are
///   recomputed by nalgebra's Schur decomposition ([`StabilityCheck::new`]).
///
/// Errors: the two verdicts disagree outside the marginal band.
pub fn check_point(params: &PlantParams, d_r: f64, d_b: f64) -> Result<PointCheck, LinearError> {
    let jac = slip_jacobian(params, d_r, d_b);
    let poly = CharPoly::from_slopes(params, d_r, d_b);
    let norm = jac.norm();
    let inv = CharPoly::from_matrix(&jac);
    let fast = max_real_root(inv.a1, inv.a2, inv.a3);
    let (max_real, routh, eigen) = if fast.is_finite() && fast.abs() > SCHUR_BAND * norm {
        (fast, poly.verdict(CharPoly::term_magnitudes(&jac), MARGINAL_REL_TOL), eigen_verdict(fast, norm))
    } else {
        let chk = StabilityCheck::new(&jac, poly);
        (chk.max_real, chk.routh, chk.eigen)
    };
    let verdict = common_verdict(routh, eigen, &poly, max_real)?;
    Ok(PointCheck { poly, max_real, routh, verdict })
}

/// Largest real part of the roots of x^3 + a x^2 + b x + c (NaN for non-finite input).
pub fn max_real_root(a: f64, b: f64, c: f64) -> f64 {
    if !(a.is_finite() && b.is_finite() && c.is_finite()) {
        return f64::NAN;
    }
    let p = |x: f64| ((x + a) * x + b) * x + c;
    let dp = |x: f64| (3.0 * x + 2.0 * a) * x + b;
    // A real root from the depressed cubic t^3 + P t + Q = 0, x = t - a/3.
    let s = a / 3.0;
    let pp = b - a * s;
    let qq = (2.0 * s * s - b) * s + c;
    let disc = (qq * 0.5) * (qq * 0.5) + (pp / 3.0) * (pp / 3.0) * (pp / 3.0);
    let t = if disc >= 0.0 {
        // One real root (or a repeated one): Cardano, cancellation-free form.
        let u = (-(qq * 0.5) - qq.signum() * disc.sqrt()).cbrt();
        if u != 0.0 {
            u - pp / (3.0 * u)
        } else {
            0.0
        }
    } else {
        // Three real roots: the largest by the trigonometric form.
        let m = 2.0 * (-pp / 3.0).sqrt();
        let arg = (3.0 * qq / (pp * m)).clamp(-1.0, 1.0);
        m * (arg.acos() / 3.0).cos()
    };
    let mut r = t - s;
    for _ in 0..2 {
        let d = dp(r);
        if d != 0.0 {
            let step = p(r) / d;
            if step.is_finite() {
                r -= step;
            }
        }
    }
    // Deflate: (x - r)(x^2 + B x + C), B = a + r, and C = -c / r (product of the roots)
    // when r is not the smallest root (|r|^3 >= |c|), else C = b + r B (no cancellation
    // for small r).
    let bq = a + r;
    let cq = if r != 0.0 && (r * r * r).abs() >= c.abs() { -c / r } else { b + r * bq };
    let dq = bq * bq - 4.0 * cq;
    let quad_max = if dq < 0.0 {
        -0.5 * bq
    } else {
        // Largest real root of x^2 + B x + C, stable formula.
        let sq = dq.sqrt();
        let q = -0.5 * (bq + bq.signum() * sq);
        let (x1, x2) = if q != 0.0 { (q, cq / q) } else { (0.0, 0.0) };
        x1.max(x2)
    };
    r.max(quad_max)
}
