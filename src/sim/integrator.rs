//! Dormand-Prince 5(4) with dense output (Hairer, Nørsett & Wanner, *Solving ODEs I*,
//! II.5 and II.6; the continuous extension of `dopri5`'s `contd5`, order 4).
//!
//! Written for small fixed-size systems: state `[f64; N]`, the right-hand side a
//! generic [`Rhs`] (monomorphised, no `dyn` per evaluation), no allocation.

// Index loops over several parallel arrays read better than zipped iterators here.
#![allow(clippy::needless_range_loop)]

/// An autonomous right-hand side y' = f(y) on `[f64; N]` (a "mode" of the hybrid plant).
pub trait Rhs<const N: usize> {
    /// Writes f(y) into `dy`. Must be pure: adaptive steps evaluate and reject trials.
    fn eval(&self, y: &[f64; N], dy: &mut [f64; N]);
}

/// Integrator settings. Every field has a documented default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Relative tolerance. Default 1e-10.
    pub rtol: f64,
    /// Absolute tolerance (same units as each component). Default 1e-12.
    pub atol: f64,
    /// Largest step, s. Default `f64::INFINITY`.
    pub h_max: f64,
    /// Smallest step before giving up, s. Default 1e-14.
    pub h_min: f64,
    /// Safety factor of the step-size controller. Default 0.9.
    pub safety: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Self { rtol: 1e-10, atol: 1e-12, h_max: f64::INFINITY, h_min: 1e-14, safety: 0.9 }
    }
}

// Butcher tableau of DOPRI5.
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// One accepted step [t0, t0 + h] with its dense output.
#[derive(Debug, Clone, Copy)]
pub struct Step<const N: usize> {
    /// Start time, s.
    pub t0: f64,
    /// Step size, s.
    pub h: f64,
    /// State at t0.
    pub y0: [f64; N],
    /// f(y0), reused for exact partial steps from t0.
    pub k1: [f64; N],
    /// State at t0 + h (5th order).
    pub y1: [f64; N],
    /// f(y1) (FSAL: the next step's k1).
    pub f1: [f64; N],
    /// Dense-output coefficients r2..r5 (r1 = y0):
    /// y(t0 + θh) = y0 + θ(r2 + (1-θ)(r3 + θ(r4 + (1-θ) r5))).
    pub r: [[f64; N]; 4],
}

impl<const N: usize> Step<N> {
    /// End time t0 + h, s.
    #[inline]
    pub fn t1(&self) -> f64 {
        self.t0 + self.h
    }

    /// Dense output at time t (4th order), for t in [t0, t0 + h].
    #[inline]
    pub fn interpolate(&self, t: f64) -> [f64; N] {
        let th = ((t - self.t0) / self.h).clamp(0.0, 1.0);
        let th1 = 1.0 - th;
        let mut out = [0.0; N];
        for i in 0..N {
            out[i] = self.y0[i] + th * (self.r[0][i] + th1 * (self.r[1][i] + th * (self.r[2][i] + th1 * self.r[3][i])));
        }
        out
    }

    /// Monomial coefficients p0..p4 in θ of the dense output of the linear functional
    /// a·y + b on the first four components: g(θ) = Σ p_j θ^j. Needs N >= 4.
    #[inline]
    pub fn functional_poly(&self, a: &[f64; 4], b: f64) -> [f64; 5] {
        let dot = |v: &[f64; N]| a[0] * v[0] + a[1] * v[1] + a[2] * v[2] + a[3] * v[3];
        let g1 = dot(&self.y0) + b;
        let g2 = dot(&self.r[0]);
        let g3 = dot(&self.r[1]);
        let g4 = dot(&self.r[2]);
        let g5 = dot(&self.r[3]);
        // Expanding y0 + θ(r2 + (1-θ)(r3 + θ(r4 + (1-θ)r5))).
        [g1, g2 + g3, g4 + g5 - g3, -(g4 + 2.0 * g5), g5]
    }
}

/// Why [`Dopri5::step`] could not produce a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepFailure {
    /// The controller asked for a step below `h_min`.
    Underflow {
        /// The step size requested, s.
        h: f64,
    },
    /// A stage produced a non-finite value.
    NonFinite,
}

/// Counters of integrator work.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Right-hand-side evaluations.
    pub rhs: u64,
    /// Accepted steps.
    pub accepted: u64,
    /// Rejected steps.
    pub rejected: u64,
}

/// The adaptive integrator: settings, the proposed next step size, counters.
#[derive(Debug, Clone)]
pub struct Dopri5 {
    /// Settings.
    pub settings: Settings,
    /// Step size proposed for the next step, s (None: choose one).
    pub h_next: Option<f64>,
    /// Work counters.
    pub counters: Counters,
}

impl Dopri5 {
    /// A new integrator.
    pub fn new(settings: Settings) -> Self {
        Self { settings, h_next: None, counters: Counters::default() }
    }

    /// The six stages after k1 for step size h; returns (y1 (5th order), error estimate
    /// vector, stages k2..k7 where k7 = f(y1)).
    #[inline(always)]
    fn stages<const N: usize, F: Rhs<N>>(
        &mut self,
        f: &F,
        y: &[f64; N],
        k1: &[f64; N],
        h: f64,
    ) -> ([f64; N], [f64; N], [[f64; N]; 6]) {
        let mut k = [[0.0; N]; 6];
        let mut yt = [0.0; N];
        for i in 0..N {
            yt[i] = y[i] + h * A21 * k1[i];
        }
        f.eval(&yt, &mut k[0]);
        for i in 0..N {
            yt[i] = y[i] + h * (A31 * k1[i] + A32 * k[0][i]);
        }
        f.eval(&yt, &mut k[1]);
        for i in 0..N {
            yt[i] = y[i] + h * (A41 * k1[i] + A42 * k[0][i] + A43 * k[1][i]);
        }
        f.eval(&yt, &mut k[2]);
        for i in 0..N {
            yt[i] = y[i] + h * (A51 * k1[i] + A52 * k[0][i] + A53 * k[1][i] + A54 * k[2][i]);
        }
        f.eval(&yt, &mut k[3]);
        for i in 0..N {
            yt[i] = y[i] + h * (A61 * k1[i] + A62 * k[0][i] + A63 * k[1][i] + A64 * k[2][i] + A65 * k[3][i]);
        }
        f.eval(&yt, &mut k[4]);
        let mut y1 = [0.0; N];
        for i in 0..N {
            y1[i] = y[i] + h * (A71 * k1[i] + A73 * k[1][i] + A74 * k[2][i] + A75 * k[3][i] + A76 * k[4][i]);
        }
        f.eval(&y1, &mut k[5]);
        let mut err = [0.0; N];
        for i in 0..N {
            err[i] = h * (E1 * k1[i] + E3 * k[1][i] + E4 * k[2][i] + E5 * k[3][i] + E6 * k[4][i] + E7 * k[5][i]);
        }
        self.counters.rhs += 6;
        (y1, err, k)
    }

    /// The 5th-order solution of one DOPRI5 step of size `h` from (y, k1 = f(y)),
    /// without error control: used to land exactly on an event or a sample instant
    /// inside an accepted step (h smaller than the accepted one).
    pub fn partial_step<const N: usize, F: Rhs<N>>(&mut self, f: &F, y: &[f64; N], k1: &[f64; N], h: f64) -> [f64; N] {
        if h == 0.0 {
            return *y;
        }
        self.stages(f, y, k1, h).0
    }

    fn initial_step<const N: usize, F: Rhs<N>>(&mut self, f: &F, y: &[f64; N], k1: &[f64; N]) -> f64 {
        // Hairer's hinit: h0 from ||y|| / ||f||, refined with a second derivative estimate.
        let s = &self.settings;
        let sc = |i: usize| s.atol + s.rtol * y[i].abs();
        let (mut d0, mut d1) = (0.0, 0.0);
        for i in 0..N {
            d0 += (y[i] / sc(i)).powi(2);
            d1 += (k1[i] / sc(i)).powi(2);
        }
        let (d0, d1) = ((d0 / N as f64).sqrt(), (d1 / N as f64).sqrt());
        let mut h0 = if d0 < 1e-5 || d1 < 1e-5 { 1e-6 } else { 0.01 * d0 / d1 };
        h0 = h0.min(s.h_max);
        let mut y1 = [0.0; N];
        for i in 0..N {
            y1[i] = y[i] + h0 * k1[i];
        }
        let mut f1 = [0.0; N];
        f.eval(&y1, &mut f1);
        self.counters.rhs += 1;
        let mut d2 = 0.0;
        for i in 0..N {
            d2 += ((f1[i] - k1[i]) / sc(i)).powi(2);
        }
        let d2 = (d2 / N as f64).sqrt() / h0;
        let h1 = if d1.max(d2) <= 1e-15 { (h0 * 1e-3).max(1e-6) } else { (0.01 / d1.max(d2)).powf(0.2) };
        (100.0 * h0).min(h1).min(s.h_max)
    }

    /// Takes one accepted step from (t, y) with k1 = f(y), no longer than `h_limit`.
    /// Adapts the step size until the error estimate is within tolerance.
    pub fn step<const N: usize, F: Rhs<N>>(
        &mut self,
        f: &F,
        t: f64,
        y: &[f64; N],
        k1: &[f64; N],
        h_limit: f64,
    ) -> Result<Step<N>, StepFailure> {
        let mut h = match self.h_next {
            Some(h) => h,
            None => self.initial_step(f, y, k1),
        }
        .min(h_limit)
        .min(self.settings.h_max);
        loop {
            if h < self.settings.h_min && h < h_limit {
                return Err(StepFailure::Underflow { h });
            }
            let (y1, err, k) = self.stages(f, y, k1, h);
            let s = &self.settings;
            let mut e2 = 0.0;
            for i in 0..N {
                let sc = s.atol + s.rtol * y[i].abs().max(y1[i].abs());
                e2 += (err[i] / sc).powi(2);
            }
            let e = (e2 / N as f64).sqrt();
            if !e.is_finite() {
                if !y1.iter().all(|v| v.is_finite()) && h <= s.h_min {
                    return Err(StepFailure::NonFinite);
                }
                self.counters.rejected += 1;
                h *= 0.2;
                continue;
            }
            // e^(-1/5) in single precision: the controller needs no more.
            let fac = if e == 0.0 { 5.0 } else { (s.safety * f64::from((e as f32).powf(-0.2))).clamp(0.2, 5.0) };
            if e <= 1.0 {
                self.counters.accepted += 1;
                // A step cut short by h_limit (landing on a stop) says nothing about the
                // step the solution allows: keep the earlier proposal if it is larger.
                let proposal = (h * fac).max(self.h_next.unwrap_or(0.0));
                self.h_next = Some(if h < h_limit { h * fac } else { proposal }.min(s.h_max));
                let mut r = [[0.0; N]; 4];
                for i in 0..N {
                    let dy = y1[i] - y[i];
                    let bspl = h * k1[i] - dy;
                    r[0][i] = dy;
                    r[1][i] = bspl;
                    r[2][i] = dy - h * k[5][i] - bspl;
                    r[3][i] =
                        h * (D1 * k1[i] + D3 * k[1][i] + D4 * k[2][i] + D5 * k[3][i] + D6 * k[4][i] + D7 * k[5][i]);
                }
                return Ok(Step { t0: t, h, y0: *y, k1: *k1, y1, f1: k[5], r });
            }
            self.counters.rejected += 1;
            h *= fac.min(1.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Osc(f64);
    impl Rhs<4> for Osc {
        fn eval(&self, y: &[f64; 4], dy: &mut [f64; 4]) {
            dy[0] = y[1];
            dy[1] = -self.0 * self.0 * y[0];
            dy[2] = 0.0;
            dy[3] = 0.0;
        }
    }

    #[test]
    fn harmonic_oscillator_and_dense_output() {
        let w = 1.7;
        let f = Osc(w);
        let mut integ = Dopri5::new(Settings { rtol: 1e-11, atol: 1e-13, ..Default::default() });
        let (mut t, mut y) = (0.0, [1.0, 0.0, 0.0, 0.0]);
        let mut k1 = [0.0; 4];
        f.eval(&y, &mut k1);
        let mut worst_dense: f64 = 0.0;
        while t < 10.0 {
            let s = integ.step(&f, t, &y, &k1, 10.0 - t).unwrap();
            for j in 1..4 {
                let tm = s.t0 + s.h * j as f64 / 4.0;
                worst_dense = worst_dense.max((s.interpolate(tm)[0] - (w * tm).cos()).abs());
                // the polynomial form of a functional agrees with the interpolant
                let p = s.functional_poly(&[2.0, -1.0, 0.0, 0.0], 0.5);
                let th = j as f64 / 4.0;
                let g = p[0] + th * (p[1] + th * (p[2] + th * (p[3] + th * p[4])));
                let yi = s.interpolate(tm);
                assert!((g - (2.0 * yi[0] - yi[1] + 0.5)).abs() < 1e-12);
            }
            t = s.t1();
            y = s.y1;
            k1 = s.f1;
        }
        assert!((y[0] - (w * 10.0).cos()).abs() < 1e-9, "{}", y[0]);
        assert!(worst_dense < 1e-8, "{worst_dense}");
    }
}

#[cfg(test)]
mod regression_tiny_landing_step {
    //! Regression: a step cut to ~1e-15 s to land on a stop a few ulps away must not
    //! become the proposal for the next step (it then fell below h_min:
    //! "step size underflow at t = 0.05 s").
    use super::*;

    struct Decay;
    impl Rhs<1> for Decay {
        fn eval(&self, y: &[f64; 1], dy: &mut [f64; 1]) {
            dy[0] = -y[0];
        }
    }

    #[test]
    fn a_step_cut_to_a_tiny_limit_does_not_shrink_the_next_proposal() {
        let mut integ = Dopri5::new(Settings::default());
        let (y, k1) = ([1.0], [-1.0]);
        let s = integ.step(&Decay, 0.0, &y, &k1, 1.0).unwrap();
        let before = integ.h_next.unwrap();
        let s2 = integ.step(&Decay, s.t1(), &s.y1, &s.f1, 1e-15).unwrap();
        assert_eq!(s2.h, 1e-15);
        assert!(integ.h_next.unwrap() >= before, "{} < {before}", integ.h_next.unwrap());
    }
}
