//! The condensed MPC quadratic programme, built once per run and solved by Clarabel
//! with only q and b updated per sample, except where no constraint binds.
//!
//! # Skipping Clarabel when no constraint binds (exact)
//! Each sample first evaluates the unconstrained optimum (moves from a gain precomputed
//! at build, slack 0) and its margin on every row; when every margin is >= 0 that point
//! satisfies the KKT conditions with zero multipliers and, the Hessian being positive
//! definite, it is the QP's unique solution, so Clarabel is not called
//! ([`UnconstrainedShortcut`], `[solver] skip_unconstrained`, default on). Otherwise
//! Clarabel solves the QP as before. The answer differs from Clarabel's only by Clarabel's
//! own tolerance (an interior point stays slightly inside the rows, the slack's bound
//! among them). Measured (`MPC_BENCH=string cargo bench --bench mpc`): on
//! string-field-exp-speed3 93.5 % of the updates take the skip, at 2 us per update
//! against 70-125 us with Clarabel (the p99 is that of the Clarabel samples); in the
//! benchmark the tracking error of the suppressed two-inertia runs drops from
//! 1e-8..7e-6 to ~1e-13 (the interior point's offset was that tracking error).
//!
//! # Decision variables
//! v = (Delta_1 .. Delta_M, s): the input moves at the M block starts (move blocking:
//! the input is held within a block) and one slack s >= 0 of the soft bit-speed bound.
//! The input at prediction step i is u_i = u_prev + sum_{j : start_j <= i} Delta_j.
//! Clarabel solves in cumulative-move coordinates c_j = sum_{i <= j} Delta_i (the block
//! level relative to u_prev; Delta = D c with D the first differences), where the range
//! rows are box rows and the rate rows bidiagonal; the matrices below are stated in the
//! moves and transformed once at build (`hessian` and `g` stay in the moves).
//!
//! # Cost (dimensionless; w_s = speed scale, u_s = torque scale)
//! ```text
//! J = (1/N) sum_{i=1..N} [ q_b ((w_b,i - r)/w_s)^2 + q_r ((w_r,i - r)/w_s)^2 ]
//!     + r_du sum_j (Delta_j/u_s)^2 + rho_1 s/w_s + rho_2 (s/w_s)^2
//! ```
//! # Constraints (A v + slack = b, slack in the nonnegative cone)
//! - hard: u_min <= u_j <= u_max for every block, |Delta_j| <= du_max Ts;
//! - soft: w_b,i + s >= w_min over the whole horizon, at every h-th prediction step
//!   (h = `soft_spacing`, by default the torsional period / 16, so that the bound is
//!   checked at least 16 times per oscillation and a minimum between two rows is at
//!   most 1 - cos(pi/16) = 2 % of the oscillation's amplitude below the rows) and at
//!   step N (or at `soft_points` evenly spaced steps); s >= 0.
//!
//! # Terminal cost
//! J += (x_N - x_s)' P_f (x_N - x_s) on the physical states of the [`LinearModel`] ((w_r,
//! phi, w_b) of the two-inertia model, the modal coordinates of the string's), with x_s the
//! slip equilibrium at the target speed r under the current disturbance estimate (and,
//! with the WOB input, the final WOB deviation) and
//! P_f the solution of the control DARE of the linearised model
//! P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q, Q = the stage weights on (w_r, w_b), R =
//! r_du/(N u_s^2) on (u - u_s): the cost of the LQR tail that would follow the horizon,
//! so that a short horizon still sees the (possibly unstable) slip dynamics settle.
//!
//! Predictions are affine in theta = (x_0 (n states), u_prev, 1, r, v_prev), so q = G theta and
//! b = b_0 + K theta with G, K, b_0 precomputed (x_s is affine in r and d_b).
//!
//! # WOB as a second input (optional, [`WobDesign`])
//! The decision vector becomes (Delta_1..Delta_M, Omega_1..Omega_M, s) with Omega_j the
//! moves of the *applied* WOB deviation v = Wob - Wob_0 (same blocks), v_i = v_prev +
//! sum_{j : start_j <= i} Omega_j. The loop's hoist (first-order lag, factor alpha per
//! sample, rate limit, band) reaches any change |Omega| <= rate·Ts in one sample (set-point
//! v_prev + Omega/alpha), so the hard constraints are Wob_min <= Wob_0 + v_j <= Wob_max
//! and |Omega_j| <= rate·Ts, and the cost adds
//! q_w (1/N) sum_i (v_i/W_s)^2 + r_w sum_j (Omega_j/W_s)^2 (W_s = Wob_0): drill at the
//! nominal WOB unless lowering it pays.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};
use serde::Deserialize;

use crate::error::ParamError;

use super::estimator::solve_dare;
use super::linear::LinearModel;

/// The WOB input of the QP (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WobDesign {
    /// Nominal WOB Wob_0, N (the deviation v is measured from it; also the scale W_s).
    pub nominal: f64,
    /// Lowest WOB, N.
    pub min: f64,
    /// Highest WOB, N.
    pub max: f64,
    /// Largest change of the applied WOB per sample, rate·Ts, N.
    pub step: f64,
    /// Weight q_w on the WOB deviation from the nominal.
    pub q_wob: f64,
    /// Weight r_w on WOB moves.
    pub r_wob: f64,
}

/// Clarabel settings: the `[solver]` table of an MPC controller file (every key optional).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverOptions {
    /// Absolute duality-gap tolerance (> 0). Default 1e-6.
    pub tol_gap_abs: f64,
    /// Relative duality-gap tolerance (> 0). Default 1e-6.
    pub tol_gap_rel: f64,
    /// Feasibility tolerance (> 0). Default 1e-6.
    pub tol_feas: f64,
    /// Iteration limit (>= 1). Default 50.
    pub max_iter: u32,
    /// Time limit per solve, s (> 0). Default 1.0: a safety net only; the budget that
    /// shapes results is `max_iter`, because a wall-clock limit that binds makes a run
    /// depend on machine load (same input, same output).
    pub time_limit: f64,
    /// Clarabel's iterative refinement of each KKT solve (off: the QP is scaled to O(1)
    /// entries, the refinement does not change the iterates measurably and costs a
    /// third of the solve time).
    pub iterative_refinement: bool,
    /// Skip Clarabel when no constraint binds (default true): the unconstrained optimum
    /// (a gain precomputed at build) is checked against every row first, and when it is
    /// feasible it *is* the QP's solution (see [`UnconstrainedShortcut`]); false: Clarabel
    /// solves every sample.
    pub skip_unconstrained: bool,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            tol_gap_abs: 1e-6,
            tol_gap_rel: 1e-6,
            tol_feas: 1e-6,
            max_iter: 50,
            time_limit: 1.0,
            iterative_refinement: false,
            skip_unconstrained: true,
        }
    }
}

impl SolverOptions {
    /// Checks the tolerances and the time limit > 0 and `max_iter` >= 1 (keys relative to
    /// `[solver]`).
    pub fn validate(&self) -> Result<(), ParamError> {
        let pos = |k: &str, v: f64| ParamError::check(k, v, v > 0.0, "must be finite and > 0");
        pos("tol_gap_abs", self.tol_gap_abs)?;
        pos("tol_gap_rel", self.tol_gap_rel)?;
        pos("tol_feas", self.tol_feas)?;
        ParamError::check("max_iter", self.max_iter as f64, self.max_iter >= 1, "must be >= 1")?;
        pos("time_limit", self.time_limit)
    }
}

/// Everything that defines the QP except the per-sample data.
#[derive(Debug, Clone, PartialEq)]
pub struct QpDesign {
    /// Block lengths in samples (sum = horizon N, one move per block).
    pub blocks: Vec<usize>,
    /// Weight on bit-speed tracking q_b.
    pub q_bit: f64,
    /// Weight on surface-speed tracking q_r.
    pub q_surface: f64,
    /// Weight on input moves r_du.
    pub r_move: f64,
    /// Linear slack penalty rho_1.
    pub slack_linear: f64,
    /// Quadratic slack penalty rho_2.
    pub slack_quadratic: f64,
    /// Soft lower bound on the bit speed as a fraction of the reference (w_min = f r).
    pub bit_speed_min_frac: f64,
    /// Number of prediction steps carrying the soft bound (evenly spaced, last = N);
    /// 0: every `soft_spacing`-th step of the whole horizon, and the last.
    pub soft_points: usize,
    /// Spacing of the soft-bound rows in samples when `soft_points` = 0 (1: every step).
    pub soft_spacing: usize,
    /// Weight of the DARE terminal cost (1: the LQR tail's cost; 0: none).
    pub terminal_weight: f64,
    /// Input range.
    pub u_min: f64,
    /// Input range.
    pub u_max: f64,
    /// Move bound per sample, du_max Ts (input units).
    pub du_step: f64,
    /// Speed scale w_s, rad/s.
    pub speed_scale: f64,
    /// Torque scale u_s, input units.
    pub input_scale: f64,
    /// Solver options.
    pub solver: SolverOptions,
    /// WOB as a second input (None: torque only).
    pub wob: Option<WobDesign>,
}

impl QpDesign {
    /// Horizon N in samples.
    pub fn horizon(&self) -> usize {
        self.blocks.iter().sum()
    }
}

/// Geometric block lengths: `moves` blocks covering `horizon` samples, the first of
/// length 1 and growing by a constant ratio (all ones when moves = horizon).
pub fn geometric_blocks(horizon: usize, moves: usize) -> Vec<usize> {
    let m = moves.clamp(1, horizon.max(1));
    if m >= horizon {
        return vec![1; horizon];
    }
    // find ratio rho with sum_{j<m} rho^j = horizon
    let f = |rho: f64| (0..m).map(|j| rho.powi(j as i32)).sum::<f64>() - horizon as f64;
    let (mut lo, mut hi) = (1.0_f64, 2.0_f64);
    while f(hi) < 0.0 {
        hi *= 2.0;
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if f(mid) < 0.0 {
            lo = mid
        } else {
            hi = mid
        }
    }
    let rho = 0.5 * (lo + hi);
    // cumulative rounding keeps the sum exact and every block >= 1
    let mut blocks = Vec::with_capacity(m);
    let mut acc = 0.0;
    let mut prev = 0usize;
    for j in 0..m {
        acc += rho.powi(j as i32);
        let remaining = m - j - 1;
        let mut end = (acc.round() as usize).max(prev + 1);
        end = end.min(horizon - remaining);
        if j == m - 1 {
            end = horizon;
        }
        blocks.push(end - prev);
        prev = end;
    }
    blocks
}

/// Result of one solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveInfo {
    /// Clarabel status.
    pub status: SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Slack of the soft constraint, rad/s (0 when inactive).
    pub slack: f64,
    /// Clarabel's solve time of this solve, s (0 when the solver was not called).
    pub solve_time: f64,
}

impl SolveInfo {
    /// A solve that could not be attempted (non-finite data, no solver).
    pub fn not_attempted() -> Self {
        Self { status: SolverStatus::NumericalError, iterations: 0, slack: 0.0, solve_time: 0.0 }
    }
}

/// Makes Clarabel's `time_limit` a limit on *this* solve.
///
/// Clarabel 0.11 checks `time_limit` against `timers.total_time()`, the sum of its root
/// timers: "setup" (the one-off `DefaultSolver::new`), "solve" (reset at each solve) and
/// "post-process", which is started but never reset, so it accumulates over every solve
/// of a reused solver (Clarabel.rs issue #233: "solve time included the initial setup
/// time and all previous solve times"). With one solve per sample the sum passes the
/// 10 ms limit after some 10^4 solves (sooner when a descheduled thread inflates one
/// post-process or the setup), and from then on *every* solve stops at iteration 0 with
/// `MaxTime` and the MPC runs on its fallback for the rest of the run. Resetting the two
/// one-off/accumulating timers before each solve leaves exactly this solve's time.
fn reset_accumulating_timers(solver: &mut DefaultSolver<f64>) {
    if let Some(t) = solver.timers.as_mut() {
        t.reset_timer("setup");
        t.reset_timer("post-process");
    }
}

/// The condensed QP with its Clarabel solver.
pub struct Qp {
    design: QpDesign,
    n_moves: usize,
    /// Block start indices.
    starts: Vec<usize>,
    /// Hessian of the moves, 2 (Theta' W Theta + R) (M x M) (for tests).
    pub hessian: DMatrix<f64>,
    /// q = G theta (rows 0..M; the slack entry is constant), unscaled (for tests).
    pub g: DMatrix<f64>,
    /// G of the scaled problem Clarabel solves.
    g_s: DMatrix<f64>,
    /// Variable scales d (v = d v').
    dcol: Vec<f64>,
    k_b: DMatrix<f64>,
    b0: DVector<f64>,
    q_buf: Vec<f64>,
    b_buf: Vec<f64>,
    theta: DVector<f64>,
    solver: Option<DefaultSolver<f64>>,
    /// Prediction of (w_r, w_b) at each step: rows 2i, 2i+1 = F theta + Theta Delta.
    pub pred_f: DMatrix<f64>,
    /// Dependence of the predictions on the moves.
    pub pred_theta: DMatrix<f64>,
    /// Error building the solver, if any.
    pub build_error: Option<String>,
    p_csc: CscMatrix<f64>,
    a_csc: CscMatrix<f64>,
    /// Terminal weight P_f on the physical states (scaled by `terminal_weight`; zeros when off).
    pub terminal: DMatrix<f64>,
    soft_rows: usize,
    /// The exact skip of Clarabel when no constraint binds (None: off or P singular).
    shortcut: Option<UnconstrainedShortcut>,
    /// The shortcut's solution (scaled cumulative moves).
    x_short: Vec<f64>,
    /// Solves answered by the shortcut.
    skipped: u64,
}

impl std::fmt::Debug for Qp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Qp").field("design", &self.design).field("moves", &self.n_moves).finish()
    }
}

fn settings(o: &SolverOptions) -> Result<DefaultSettings<f64>, String> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .tol_gap_abs(o.tol_gap_abs)
        .tol_gap_rel(o.tol_gap_rel)
        .tol_feas(o.tol_feas)
        .max_iter(o.max_iter)
        .time_limit(o.time_limit)
        .iterative_refinement_enable(o.iterative_refinement)
        .max_threads(1)
        .build()
        .map_err(|e| format!("invalid Clarabel settings: {e}"))
}

/// Dense -> CSC without the exact zeros (structural: P and A are never updated, only
/// q and b, so the pattern is fixed for the run); `upper` keeps only the upper triangle.
/// The diagonal of a square upper-triangular matrix is always kept (regularisation).
fn to_csc(m: &DMatrix<f64>, upper: bool) -> CscMatrix<f64> {
    let (nr, nc) = m.shape();
    let mut colptr = Vec::with_capacity(nc + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..nc {
        let rows = if upper { j + 1 } else { nr };
        for i in 0..rows {
            let v = m[(i, j)];
            if v != 0.0 || (upper && i == j) {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(nr, nc, colptr, rowval, nzval)
}

/// The exact shortcut around the interior-point solve when no constraint binds.
///
/// For the strictly convex QP
/// ```text
/// min_x  1/2 x' P x + q' x   s.t.  A x <= b,   q = G theta,  b = b_0 + K theta
/// ```
/// the unconstrained minimiser is x* = -P^-1 q = L theta with the gain L = -P^-1 G
/// precomputed once. If x* satisfies every row, A x* <= b, then (x*, lambda = 0)
/// satisfies the KKT conditions (P x* + q + A' lambda = 0, A x* <= b, lambda >= 0,
/// lambda' (b - A x*) = 0), and because P is positive definite the KKT point is the
/// unique minimiser: x* *is* the QP's solution, not an approximation of it. The row
/// margins b - A x* = b_0 + (K - A L) theta are one precomputed matrix-vector product,
/// so the check costs (rows + variables) x dim(theta) multiply-adds against the
/// interior-point method's factorisations of the KKT matrix at every iteration. When
/// any margin is negative (or not finite) the shortcut declines and the QP goes to
/// Clarabel.
///
/// In the MPC's QP the slack s of the soft bound is fixed at s = 0 for the check: with
/// the soft rows inactive the only row on s is -s <= 0, whose multiplier is then the
/// slack's linear penalty q_s = rho_1/w_s >= 0 (complementary with s = 0), so the
/// stationarity in s holds too and the statement above covers the full problem.
#[derive(Debug, Clone, PartialEq)]
pub struct UnconstrainedShortcut {
    /// L = -P^-1 G (variables x dim(theta)).
    gain: DMatrix<f64>,
    /// K - A L (rows x dim(theta)).
    margin_gain: DMatrix<f64>,
    /// b_0 (rows).
    margin0: DVector<f64>,
    margin: Vec<f64>,
}

impl UnconstrainedShortcut {
    /// Precomputes the gains for P (n x n, symmetric positive definite), G (n x t),
    /// A (rows x n), K (rows x t) and b_0 (rows). None when P is not positive definite
    /// (Cholesky fails) or a dimension does not match.
    pub fn new(
        p: &DMatrix<f64>,
        g: &DMatrix<f64>,
        a: &DMatrix<f64>,
        k: &DMatrix<f64>,
        b0: &DVector<f64>,
    ) -> Option<Self> {
        let (n, t, rows) = (p.nrows(), g.ncols(), a.nrows());
        if p.ncols() != n || g.nrows() != n || a.ncols() != n || k.shape() != (rows, t) || b0.len() != rows {
            return None;
        }
        let gain = -p.clone().cholesky()?.solve(g);
        if !gain.iter().all(|v| v.is_finite()) {
            return None;
        }
        let margin_gain = k - a * &gain;
        Some(Self { gain, margin_gain, margin0: b0.clone(), margin: vec![0.0; rows] })
    }

    /// Number of variables.
    pub fn variables(&self) -> usize {
        self.gain.nrows()
    }

    /// The QP's solution for `theta` into `x` when the unconstrained minimiser satisfies
    /// every row (true), else false (`x` untouched).
    pub fn solve(&mut self, theta: &[f64], x: &mut [f64]) -> bool {
        if theta.len() != self.gain.ncols() || x.len() != self.gain.nrows() {
            return false;
        }
        // column by column over the column-major storage (contiguous slices)
        self.margin.copy_from_slice(self.margin0.as_slice());
        axpy_columns(self.margin_gain.as_slice(), theta, &mut self.margin);
        // NaN compares false: a non-finite margin declines
        if !self.margin.iter().all(|&m| m >= 0.0) {
            return false;
        }
        x.fill(0.0);
        axpy_columns(self.gain.as_slice(), theta, x);
        x.iter().all(|v| v.is_finite())
    }
}

impl Qp {
    /// Builds the QP for `model` and `design` (matrices and the Clarabel solver, once).
    pub fn new(model: &LinearModel, design: QpDesign) -> Result<Self, String> {
        let n = design.horizon();
        let m = design.blocks.len();
        let nx = model.n();
        let np = model.np;
        let nth = nx + 4;
        let (th_u, th_one, th_r, th_w) = (nx, nx + 1, nx + 2, nx + 3);
        let nin = if design.wob.is_some() { 2 } else { 1 };
        let nm = nin * m; // move variables
        let mut starts = Vec::with_capacity(m);
        let mut acc = 0;
        for &b in &design.blocks {
            starts.push(acc);
            acc += b;
        }
        // Predictions: x_i = S_i theta + T_i (Delta, Omega), i = 1..N. T_i from the state
        // step responses X(n) = sum_{k<n} A^k B (X(n+1) = A X(n) + B): a move at block
        // start s_j acts on x_{i+1} through X(i + 1 - s_j) (and X_w for the WOB column), so
        // the build costs N small matrix-vector steps instead of N (nx x nx)(nx x 2M)
        // products.
        let mut x_u = vec![DVector::<f64>::zeros(nx); n + 1];
        let mut x_w = vec![DVector::<f64>::zeros(nx); n + 1];
        for k in 0..n {
            x_u[k + 1] = &model.a * &x_u[k] + &model.b;
            x_w[k + 1] = &model.a * &x_w[k] + &model.bw;
        }
        let mut s_th = DMatrix::<f64>::zeros(nx, nth);
        s_th.view_mut((0, 0), (nx, nx)).fill_with_identity();
        let mut pred_f = DMatrix::zeros(2 * n, nth);
        let mut pred_theta = DMatrix::zeros(2 * n, nm);
        // WOB-level rows: v_i = v_prev + active_i . Omega (for the q_w cost)
        let mut wob_rows = DMatrix::<f64>::zeros(n, m);
        let outs = [(0usize, &model.c_wr), (1usize, &model.c_wb)];
        for i in 0..n {
            // x_{i+1} = A x_i + B u_i + B_w v_i + e, u_i = u_prev + active . Delta
            let mut next_th = &model.a * &s_th;
            for r in 0..nx {
                next_th[(r, th_u)] += model.b[r];
                next_th[(r, th_one)] += model.e[r];
                if nin == 2 {
                    next_th[(r, th_w)] += model.bw[r];
                }
            }
            s_th = next_th;
            for (o, c) in outs {
                for col in 0..nth {
                    pred_f[(2 * i + o, col)] = c.dot(&s_th.column(col));
                }
                pred_f[(2 * i + o, th_r)] = 0.0;
            }
            for (j, &st) in starts.iter().enumerate().take_while(|(_, &st)| st <= i) {
                wob_rows[(i, j)] = 1.0;
                for (o, c) in outs {
                    pred_theta[(2 * i + o, j)] = c.dot(&x_u[i + 1 - st]);
                    if nin == 2 {
                        pred_theta[(2 * i + o, m + j)] = c.dot(&x_w[i + 1 - st]);
                    }
                }
            }
        }
        // the state at step N against the moves (terminal cost)
        let mut s_dl = DMatrix::<f64>::zeros(nx, nm);
        for (j, &st) in starts.iter().enumerate() {
            s_dl.column_mut(j).copy_from(&x_u[n - st]);
            if nin == 2 {
                s_dl.column_mut(m + j).copy_from(&x_w[n - st]);
            }
        }
        // Cost.
        let ws2 = design.speed_scale.powi(2);
        let us2 = design.input_scale.powi(2);
        let mut wdiag = DVector::zeros(2 * n);
        for i in 0..n {
            wdiag[2 * i] = design.q_surface / (n as f64 * ws2);
            wdiag[2 * i + 1] = design.q_bit / (n as f64 * ws2);
        }
        // tracking error = F' theta + Theta Delta with F' = F - e_r (reference column -1)
        let mut f_err = pred_f.clone();
        for i in 0..2 * n {
            f_err[(i, th_r)] = -1.0;
        }
        // W Theta with W diagonal: scale the rows (a dense 2N x 2N diagonal matrix costs a
        // 4 N^2 memset and a 4 N^2 M product: 8 MB and 8 Mflop at N = 500)
        let mut wt = pred_theta.clone();
        for (i, mut row) in wt.row_iter_mut().enumerate() {
            row *= wdiag[i];
        }
        let mut hessian = pred_theta.tr_mul(&wt) * 2.0;
        for j in 0..m {
            hessian[(j, j)] += 2.0 * design.r_move / us2;
        }
        let mut g = wt.tr_mul(&f_err) * 2.0;
        if let Some(w) = &design.wob {
            let wsc2 = w.nominal.powi(2);
            let qw = 2.0 * w.q_wob / (n as f64 * wsc2);
            let hw = wob_rows.transpose() * &wob_rows * qw;
            for a in 0..m {
                for b in 0..m {
                    hessian[(m + a, m + b)] += hw[(a, b)];
                }
                hessian[(m + a, m + a)] += 2.0 * w.r_wob / wsc2;
                // q_w (1/N) sum_i (v_prev + a_i Omega)^2: linear term 2 q_w/N sum_i a_i v_prev
                let col: f64 = (0..n).map(|i| wob_rows[(i, a)]).sum();
                g[(m + a, th_w)] += qw * col;
            }
        }
        // Terminal cost (see the module docs): e_N = E_th theta + E_dl Delta on the
        // physical states, e_N = x_N - x_s with x_s the slip equilibrium at r under the
        // disturbances of x_0 (and the final WOB deviation).
        let terminal = if design.terminal_weight > 0.0 {
            let ap = DMatrix::from_fn(np, np, |i, j| model.a[(j, i)]);
            let bpt = DMatrix::from_fn(1, np, |_, j| model.b[j]);
            let cr = model.c_wr.rows(0, np).into_owned();
            let cb = model.c_wb.rows(0, np).into_owned();
            let qp = (&cr * cr.transpose()) * (design.q_surface / (n as f64 * ws2))
                + (&cb * cb.transpose()) * (design.q_bit / (n as f64 * ws2));
            let r1 = DMatrix::from_element(1, 1, design.r_move / (n as f64 * us2));
            let pf = solve_dare(&ap, &bpt, &qp, &r1).map_err(|e| format!("terminal cost: control {e}"))?;
            pf * design.terminal_weight
        } else {
            DMatrix::zeros(np, np)
        };
        if design.terminal_weight > 0.0 {
            let mut e_th = s_th.rows(0, np).into_owned();
            for i in 0..np {
                e_th[(i, th_r)] -= model.xs_r[i];
                e_th[(i, th_one)] -= model.xs_one[i];
                e_th[(i, model.db())] -= model.xs_db[i];
            }
            let mut e_dl = s_dl.rows(0, np).into_owned();
            if nin == 2 {
                // the equilibrium carries the bit friction beta·v_N of the final WOB
                // deviation v_N = v_prev + sum_j Omega_j, as a d_b
                for i in 0..np {
                    let s = model.xs_db[i] * model.wob_gain;
                    e_th[(i, th_w)] -= s;
                    for j in 0..m {
                        e_dl[(i, m + j)] -= s;
                    }
                }
            }
            let pe = &terminal * &e_dl;
            hessian += e_dl.transpose() * &pe * 2.0;
            g += pe.transpose() * &e_th * 2.0;
        }
        let hessian = (&hessian + hessian.transpose()) * 0.5;

        // Constraints.
        let soft: Vec<usize> = if design.soft_points == 0 || design.soft_points >= n {
            let h = design.soft_spacing.max(1);
            let mut v: Vec<usize> = (1..=n).filter(|i| (i - 1) % h == 0).collect();
            if v.last() != Some(&n) {
                v.push(n);
            }
            v
        } else {
            let sp = design.soft_points;
            let mut v: Vec<usize> =
                (1..=sp).map(|j| ((j as f64 * n as f64 / sp as f64).round() as usize).clamp(1, n)).collect();
            v.dedup();
            v
        };
        let rows = 4 * nm + soft.len() + 1;
        let nv = nm + 1;
        let mut a = DMatrix::<f64>::zeros(rows, nv);
        let mut k_b = DMatrix::<f64>::zeros(rows, nth);
        let mut b0 = DVector::<f64>::zeros(rows);
        for inp in 0..nin {
            let (hi, lo, step, th) = match (inp, &design.wob) {
                (1, Some(w)) => (w.max - w.nominal, w.min - w.nominal, w.step, th_w),
                _ => (design.u_max, design.u_min, design.du_step, th_u),
            };
            let base = 4 * m * inp;
            let col = m * inp;
            for j in 0..m {
                for l in 0..=j {
                    a[(base + j, col + l)] = 1.0; // level_j <= hi
                    a[(base + m + j, col + l)] = -1.0; // -level_j <= -lo
                }
                b0[base + j] = hi;
                k_b[(base + j, th)] = -1.0;
                b0[base + m + j] = -lo;
                k_b[(base + m + j, th)] = 1.0;
                a[(base + 2 * m + j, col + j)] = 1.0;
                b0[base + 2 * m + j] = step;
                a[(base + 3 * m + j, col + j)] = -1.0;
                b0[base + 3 * m + j] = step;
            }
        }
        for (r, &i) in soft.iter().enumerate() {
            let row = 4 * nm + r;
            let pr = 2 * (i - 1) + 1;
            for j in 0..nm {
                a[(row, j)] = -pred_theta[(pr, j)];
            }
            a[(row, nm)] = -1.0;
            for c in 0..nth {
                k_b[(row, c)] = pred_f[(pr, c)];
            }
            k_b[(row, th_r)] = -design.bit_speed_min_frac;
        }
        a[(rows - 1, nm)] = -1.0;

        // Cumulative-move coordinates (see the module docs): Clarabel solves for the
        // block levels relative to the previous input, c_j = sum_{i <= j} Delta_i, so
        // Delta = D c (D: first differences per input) and the range rows are box rows
        // (L D = I: one entry each instead of j + 1), the rate rows bidiagonal: a sparser
        // KKT system (median update 62 -> 47 us on field-low-speed1). Relative to u_prev,
        // not absolute levels: the cost stays ~0 at a steady state, so the relative gap
        // tolerance keeps its meaning (absolute levels: tracking +1.6e-2 there).
        let mut dmat = DMatrix::<f64>::identity(nm, nm);
        for inp in 0..nin {
            for j in 1..m {
                dmat[(m * inp + j, m * inp + j - 1)] = -1.0;
            }
        }
        let h_cum = dmat.transpose() * &hessian * &dmat;
        let h_cum = (&h_cum + h_cum.transpose()) * 0.5;
        let g_cum = dmat.transpose() * &g;
        let a_moves = a.columns(0, nm).into_owned();
        a.columns_mut(0, nm).copy_from(&(&a_moves * &dmat));

        let mut p = DMatrix::<f64>::zeros(nv, nv);
        p.view_mut((0, 0), (nm, nm)).copy_from(&h_cum);
        p[(nm, nm)] = 2.0 * design.slack_quadratic / ws2;

        // Scaling: Clarabel solves for v' = v / d (moves in units of the torque and WOB
        // scales, slack in units of the speed scale) with the constraint rows divided by
        // the same scales, so every entry is O(1) at any plant scale (a field-scale plant
        // otherwise has bounds of 1e4 N·m next to speeds of 1 rad/s and takes twice the
        // iterations). P' = D P D, q' = D q, A' = R A D, b' = R b; the solution is D v'.
        let wob_scale = design.wob.map(|w| w.nominal).unwrap_or(1.0);
        let mut dcol = vec![design.input_scale; nv];
        dcol[m..nm].fill(wob_scale);
        dcol[nm] = design.speed_scale;
        let mut rrow = vec![1.0 / design.speed_scale; rows];
        rrow[..4 * m].fill(1.0 / design.input_scale);
        rrow[4 * m..4 * nm].fill(1.0 / wob_scale);
        let mut p_s = p.clone();
        for i in 0..nv {
            for j in 0..nv {
                p_s[(i, j)] *= dcol[i] * dcol[j];
            }
        }
        let mut a_s = a.clone();
        for i in 0..rows {
            for j in 0..nv {
                a_s[(i, j)] *= rrow[i] * dcol[j];
            }
        }
        let mut g_s = g_cum;
        for j in 0..nm {
            for c in 0..nth {
                g_s[(j, c)] *= dcol[j];
            }
        }
        let mut k_b_s = k_b.clone();
        let mut b0_s = b0.clone();
        for i in 0..rows {
            b0_s[i] *= rrow[i];
            for c in 0..nth {
                k_b_s[(i, c)] *= rrow[i];
            }
        }
        let mut q_buf = vec![0.0; nv];
        q_buf[nm] = design.slack_linear / design.speed_scale * dcol[nm];
        let b_buf: Vec<f64> = b0_s.iter().copied().collect();
        let (p, a, k_b, b0) = (p_s, a_s, k_b_s, b0_s);
        // the shortcut in the same scaled variables, slack fixed at 0 (see its docs; it
        // needs the slack's linear penalty q_s >= 0, which validation guarantees)
        let shortcut = if design.solver.skip_unconstrained && q_buf[nm] >= 0.0 {
            UnconstrainedShortcut::new(
                &p.view((0, 0), (nm, nm)).into_owned(),
                &g_s,
                &a.columns(0, nm).into_owned(),
                &k_b,
                &b0,
            )
        } else {
            None
        };
        let cones = [SupportedConeT::NonnegativeConeT(rows)];
        let p_csc = to_csc(&p, true);
        let a_csc = to_csc(&a, false);
        let solver = DefaultSolver::new(&p_csc, &q_buf, &a_csc, &b_buf, &cones, settings(&design.solver)?)
            .map_err(|e| format!("Clarabel setup failed: {e}"))?;
        let (solver, build_error) = (Some(solver), None);
        Ok(Self {
            design,
            n_moves: m,
            starts,
            hessian,
            g,
            g_s,
            dcol,
            k_b,
            b0,
            q_buf,
            b_buf,
            theta: DVector::zeros(nth),
            solver,
            pred_f,
            pred_theta,
            build_error,
            p_csc,
            a_csc,
            terminal,
            soft_rows: soft.len(),
            shortcut,
            x_short: vec![0.0; nm],
            skipped: 0,
        })
    }

    /// The design.
    pub fn design(&self) -> &QpDesign {
        &self.design
    }

    /// Changes the solver's time limit per solve, s (e.g. to force a failure in tests).
    pub fn set_time_limit(&mut self, seconds: f64) {
        // Clarabel's settings are private after setup: rebuild the solver (same data).
        self.design.solver.time_limit = seconds;
        let cones = [SupportedConeT::NonnegativeConeT(self.b_buf.len())];
        let built = settings(&self.design.solver).and_then(|st| {
            DefaultSolver::new(&self.p_csc, &self.q_buf, &self.a_csc, &self.b_buf, &cones, st)
                .map_err(|e| e.to_string())
        });
        match built {
            Ok(s) => {
                self.solver = Some(s);
                self.build_error = None;
            }
            Err(e) => {
                self.solver = None;
                self.build_error = Some(e.to_string());
            }
        }
    }

    /// Number of prediction steps carrying the soft bit-speed bound.
    pub fn soft_rows(&self) -> usize {
        self.soft_rows
    }

    /// Solves answered by [`UnconstrainedShortcut`] without calling Clarabel (since build).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Whether the shortcut is in use (`solver.skip_unconstrained` and P positive definite).
    pub fn has_shortcut(&self) -> bool {
        self.shortcut.is_some()
    }

    /// Number of constraint rows of the QP.
    pub fn rows(&self) -> usize {
        self.b_buf.len()
    }

    /// Number of moves M per input (= blocks).
    pub fn moves(&self) -> usize {
        self.n_moves
    }

    /// Number of move variables: M (torque only) or 2 M (torque and WOB).
    pub fn variables(&self) -> usize {
        self.q_buf.len() - 1
    }

    /// Block start indices.
    pub fn starts(&self) -> &[usize] {
        &self.starts
    }

    /// Solves for state estimate `x0`, previous input `u_prev`, reference `r`.
    /// On return `moves` holds Delta_1..Delta_M (undefined unless status is Solved).
    pub fn solve(&mut self, x0: &[f64], u_prev: f64, r: f64, moves: &mut [f64]) -> SolveInfo {
        self.solve_wob(x0, u_prev, 0.0, r, moves)
    }

    /// [`Self::solve`] with the applied WOB deviation `v_prev` = Wob - Wob_0 (N, ignored
    /// without a WOB input). On return `moves` holds Delta_1..Delta_M then, with a WOB
    /// input, Omega_1..Omega_M (length [`Self::variables`]).
    pub fn solve_wob(&mut self, x0: &[f64], u_prev: f64, v_prev: f64, r: f64, moves: &mut [f64]) -> SolveInfo {
        let nx = x0.len();
        let nth = nx + 4;
        if self.theta.len() != nth {
            return SolveInfo::not_attempted();
        }
        let th = &mut self.theta;
        th.rows_mut(0, nx).copy_from_slice(x0);
        th[nx] = u_prev;
        th[nx + 1] = 1.0;
        th[nx + 2] = r;
        th[nx + 3] = if self.design.wob.is_some() { v_prev } else { 0.0 };
        let m = self.q_buf.len() - 1;
        if let Some(sc) = self.shortcut.as_mut() {
            if sc.solve(th.as_slice(), &mut self.x_short) {
                self.skipped += 1;
                cumulative_to_moves(&self.x_short, &self.dcol, self.n_moves, moves);
                return SolveInfo { status: SolverStatus::Solved, iterations: 0, slack: 0.0, solve_time: 0.0 };
            }
        }
        self.q_buf[..m].fill(0.0);
        axpy_columns(self.g_s.as_slice(), th.as_slice(), &mut self.q_buf[..m]);
        self.b_buf.copy_from_slice(self.b0.as_slice());
        axpy_columns(self.k_b.as_slice(), th.as_slice(), &mut self.b_buf);
        let fail = SolveInfo::not_attempted();
        let Some(solver) = self.solver.as_mut() else { return fail };
        if !self.q_buf.iter().chain(self.b_buf.iter()).all(|v| v.is_finite()) {
            return fail;
        }
        if solver.update_q(&self.q_buf).is_err() || solver.update_b(&self.b_buf).is_err() {
            return fail;
        }
        reset_accumulating_timers(solver);
        solver.solve();
        let sol = &solver.solution;
        cumulative_to_moves(&sol.x[..m], &self.dcol, self.n_moves, moves);
        SolveInfo {
            status: sol.status,
            iterations: sol.iterations,
            slack: (sol.x[m] * self.dcol[m]).max(0.0),
            solve_time: sol.solve_time,
        }
    }
}

/// Scaled cumulative moves -> moves: Delta_j = c_j - c_{j-1} per input (c_{-1} = 0),
/// c = d x (`dcol` the variable scales), `n_moves` moves per input.
fn cumulative_to_moves(x: &[f64], dcol: &[f64], n_moves: usize, moves: &mut [f64]) {
    for inp in 0..x.len() / n_moves {
        let mut prev = 0.0;
        for j in 0..n_moves {
            let idx = inp * n_moves + j;
            let c = x[idx] * dcol[idx];
            if let Some(mv) = moves.get_mut(idx) {
                *mv = c - prev;
            }
            prev = c;
        }
    }
}

/// y += M theta for M stored column-major in `m` (len(y) rows, len(theta) columns).
fn axpy_columns(m: &[f64], theta: &[f64], y: &mut [f64]) {
    let rows = y.len();
    for (col, &th) in m.chunks_exact(rows).zip(theta) {
        for (yi, &mi) in y.iter_mut().zip(col) {
            *yi += mi * th;
        }
    }
}
