//! The MPC's reduced modal model of the n-element string (issue 19 item 3,
//! `src/control/mpc/modal.rs`): mode shapes, and the truncation error against the full
//! chain with the bounds derived in the module docs (computed, not hard-coded).

use nalgebra::{Complex, DMatrix, DVector};
use stickslip::control::mpc::linear::LinearModel;
use stickslip::control::mpc::modal::StringModes;
use stickslip::control::mpc::model::FrictionTangent;
use stickslip::input::ScenarioSpec;
use stickslip::plant::string::{Chain, StringParams};

fn string(name: &str) -> StringParams {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
    let spec = ScenarioSpec::load(&path, &[]).expect("scenario parses");
    let ctx = stickslip::engine::control_context(&spec);
    (*ctx.string_model.expect("a string scenario")).clone()
}

/// The same string without any dissipation (the conservative chain of the bounds).
fn undamped(sp: &StringParams) -> StringParams {
    StringParams { damping: 0.0, c_r: 0.0, c_b: 0.0, ..sp.clone() }
}

fn flat() -> FrictionTangent {
    FrictionTangent { level: 0.0, slope: 0.0 }
}

fn reduced(modes: &StringModes, tangents: (FrictionTangent, FrictionTangent), omega0: f64) -> LinearModel {
    modes.linear_model(tangents, omega0, (0.0, 0.0), 1.0, 0.01)
}

/// Full chain, node angles: (-w² M + j w D + K) phi = e_0 (unit motor torque), solved as a
/// tridiagonal system (Thomas), O(N) per frequency. Returns (top speed, bit speed, top
/// torque) per N·m.
fn full_response(ch: &Chain, d: &[f64], w: f64) -> [Complex<f64>; 3] {
    let n = ch.nodes();
    let jw = Complex::new(0.0, w);
    let diag: Vec<Complex<f64>> = (0..n)
        .map(|i| {
            let kl = if i > 0 { ch.k[i - 1] } else { 0.0 };
            let kr = if i + 1 < n { ch.k[i] } else { 0.0 };
            Complex::new(kl + kr - w * w * ch.m[i], 0.0) + jw * d[i]
        })
        .collect();
    let off: Vec<f64> = ch.k.iter().map(|k| -k).collect();
    let mut rhs = vec![Complex::new(0.0, 0.0); n];
    rhs[0] = Complex::new(1.0, 0.0);
    // forward elimination
    let mut cp = vec![Complex::new(0.0, 0.0); n];
    let mut dp = vec![Complex::new(0.0, 0.0); n];
    cp[0] = off[0] / diag[0];
    dp[0] = rhs[0] / diag[0];
    for i in 1..n {
        let den = diag[i] - cp[i - 1] * off[i - 1];
        if i < n - 1 {
            cp[i] = off[i] / den;
        }
        dp[i] = (rhs[i] - dp[i - 1] * off[i - 1]) / den;
    }
    let mut x = vec![Complex::new(0.0, 0.0); n];
    x[n - 1] = dp[n - 1];
    for i in (0..n - 1).rev() {
        x[i] = dp[i] - cp[i] * x[i + 1];
    }
    [jw * x[0], jw * x[n - 1], (x[0] - x[1]) * ch.k[0]]
}

/// Reduced model: c (j w I - Ac)^-1 bc for the three outputs.
fn reduced_response(m: &LinearModel, w: f64) -> [Complex<f64>; 3] {
    let n = m.n();
    let a = DMatrix::from_fn(n, n, |i, j| {
        Complex::new(0.0, if i == j { w } else { 0.0 }) - Complex::new(m.ac[(i, j)], 0.0)
    });
    let b = DVector::from_fn(n, |i, _| Complex::new(m.bc[i], 0.0));
    let x = a.lu().solve(&b).expect("regular away from the poles");
    let out = |c: &DVector<f64>| (0..n).map(|i| x[i] * c[i]).sum::<Complex<f64>>();
    [out(&m.c_wr), out(&m.c_wb), out(&m.c_tq)]
}

/// The tail of the cross flexibility sum_{i > r} (phi_i' f)(phi_i' g)/omega_i², exactly:
/// the full f' G g by polarisation of the static solve, minus the kept modes' part.
fn residual_cross(modes: &StringModes, f: &[f64], g: &[f64]) -> f64 {
    let plus: Vec<f64> = f.iter().zip(g).map(|(a, b)| a + b).collect();
    let minus: Vec<f64> = f.iter().zip(g).map(|(a, b)| a - b).collect();
    let full = 0.25 * (modes.flexibility(&plus) - modes.flexibility(&minus));
    let kept: f64 = (1..modes.omega.len())
        .map(|i| {
            let p = modes.shapes.column(i);
            let cf: f64 = p.iter().zip(f).map(|(p, v)| p * v).sum();
            let cg: f64 = p.iter().zip(g).map(|(p, v)| p * v).sum();
            cf * cg / modes.omega[i].powi(2)
        })
        .sum();
    full - kept
}

/// Phi' M Phi = I and Phi' K Phi = Omega² (the recurrence's shapes are the chain's modes).
#[test]
fn mode_shapes_are_mass_orthonormal_eigenvectors() {
    for name in ["string-field-exp-speed3", "well-a-startup-60rpm", "string-deep-6000m"] {
        let sp = string(name);
        let modes = StringModes::new(&sp, 2.0, 12).expect("modes");
        let ch = &modes.chain;
        let phi = &modes.shapes;
        let m = phi.ncols();
        let scale = modes.omega.last().unwrap().powi(2);
        for a in 0..m {
            for b in 0..m {
                let mass: f64 = (0..ch.nodes()).map(|i| phi[(i, a)] * ch.m[i] * phi[(i, b)]).sum();
                let stiff: f64 = (0..ch.nodes() - 1)
                    .map(|j| ch.k[j] * (phi[(j, a)] - phi[(j + 1, a)]) * (phi[(j, b)] - phi[(j + 1, b)]))
                    .sum();
                let want_m = if a == b { 1.0 } else { 0.0 };
                let want_k = if a == b { modes.omega[a].powi(2) } else { 0.0 };
                assert!((mass - want_m).abs() < 1e-8, "{name}: phi_{a}' M phi_{b} = {mass}");
                assert!((stiff - want_k).abs() < 1e-8 * scale, "{name}: phi_{a}' K phi_{b} = {stiff} vs {want_k}");
            }
        }
        // every kept mode below the cut-off, the first left out above it
        let wc = 2.0 * std::f64::consts::PI * 2.0;
        assert!(modes.omega.iter().all(|&w| w < wc));
        if modes.flexible() < 12 {
            assert!(modes.first_truncated.unwrap() >= wc, "{name}");
        }
        println!(
            "{name}: {} modes, {:?} Hz",
            modes.flexible(),
            modes.omega.iter().map(|w| w / std::f64::consts::TAU).collect::<Vec<_>>()
        );
    }
}

/// Frequency response of the undamped chain (motor torque to surface speed, bit speed and
/// surface torque): |G_full - G_reduced| <= |R_cb| + (kappa(w) - 1) sqrt(R_c R_b) (times w
/// for the speeds), R_cb the exact static tail (module docs of `modal`) on 0.1 omega_1 .. 0.9 omega_{r+1} (above the numerical floor of the full
/// solve near the rigid mode), away from the kept poles; and the bound is
/// informative where the controller works: below half the lowest mode it is under 2 % of
/// the response for the speeds and 10 % for the surface torque.
#[test]
fn reduced_frequency_response_is_within_the_truncation_bound() {
    for name in ["string-field-exp-speed3", "well-a-startup-60rpm", "string-deep-6000m"] {
        let sp = undamped(&string(name));
        let modes = StringModes::new(&sp, 2.0, 12).expect("modes");
        let lin = reduced(&modes, (flat(), flat()), 1.0);
        let ch = &modes.chain;
        let zero = vec![0.0; ch.nodes()];
        let w_next = modes.first_truncated.expect("modes left out");
        let mut b_load = vec![0.0; ch.nodes()];
        b_load[0] = 1.0;
        let r_b = modes.residual_flexibility(&b_load);
        let last = ch.nodes() - 1;
        let mut e_top = vec![0.0; ch.nodes()];
        e_top[0] = 1.0;
        let mut e_bit = vec![0.0; ch.nodes()];
        e_bit[last] = 1.0;
        let loads = [e_top.clone(), e_bit.clone(), modes.torque_load()];
        let r_c: Vec<f64> = loads.iter().map(|f| modes.residual_flexibility(f)).collect();
        let r_cb: Vec<f64> = loads.iter().map(|f| residual_cross(&modes, f, &b_load)).collect();
        let mut worst = [0.0_f64; 3];
        let w1 = modes.omega[1];
        let w_max = ch.norm_bound();
        for k in 1..=400 {
            let w = 0.9 * w_next * k as f64 / 400.0;
            if w < 0.1 * w1 {
                continue;
            }
            if modes.omega.iter().any(|&p| (w - p).abs() < 0.01 * p.max(w1)) {
                continue;
            }
            let kappa = w_next * w_next / (w_next * w_next - w * w);
            let full = full_response(ch, &zero, w);
            let red = reduced_response(&lin, w);
            for o in 0..3 {
                let err = (full[o] - red[o]).norm();
                let bound = (r_cb[o].abs() + (kappa - 1.0) * (r_c[o] * r_b).sqrt()) * if o < 2 { w } else { 1.0 };
                // numerical floor of the full solve: (K - w² M) is near singular at low
                // frequency (the rigid mode), condition ~ (omega_max / w)²
                let floor = 1e-14 * (w_max / w).powi(2) * full[o].norm();
                assert!(
                    err <= bound * (1.0 + 1e-6) + floor,
                    "{name}: output {o} at {:.4} Hz: error {err:e} above the bound {bound:e}",
                    w / std::f64::consts::TAU
                );
                worst[o] = worst[o].max(err / bound.max(1e-300));
                // informative below half the lowest mode: 2 % of the response for the speeds,
                // 10 % for the torque (its Cauchy-Schwarz bound is the loose one)
                let frac = if o < 2 { 0.02 } else { 0.10 };
                if w <= 0.5 * w1 {
                    assert!(
                        bound <= frac * full[o].norm(),
                        "{name}: output {o}: bound {bound:e} vs |G| {}",
                        full[o].norm()
                    );
                }
            }
        }
        println!("{name}: {} modes, error/bound max {worst:?}", modes.flexible());
    }
}

/// Step response of the undamped chain to a unit motor torque (surface and bit speed):
/// |y_full(t) - y_reduced(t)| <= sqrt(T_c R_b), T_c the participation of the modes left out
/// at the output node (completeness of the modes), over 0..3 lowest periods. The full
/// chain by the matrix exponential of `Chain::linear_matrix` (60 elements).
#[test]
fn reduced_step_response_is_within_the_truncation_bound() {
    let sp = undamped(&string("string-field-exp-speed3"));
    let modes = StringModes::new(&sp, 2.0, 12).expect("modes");
    let lin = reduced(&modes, (flat(), flat()), 1.0);
    let ch = &modes.chain;
    let nn = ch.nodes();
    let ne = nn - 1;
    let a_full = ch.linear_matrix(0.0, 0.0);
    let nf = a_full.nrows();
    let mut b_full = DVector::zeros(nf);
    b_full[ne] = 1.0 / ch.m[0];
    let mut b_load = vec![0.0; nn];
    b_load[0] = 1.0;
    let r_b = modes.residual_flexibility(&b_load);
    let bounds = [(modes.residual_participation(0) * r_b).sqrt(), (modes.residual_participation(nn - 1) * r_b).sqrt()];
    // x(t) = int_0^t exp(A s) b ds by the augmented exponential
    let integral = |a: &DMatrix<f64>, b: &DVector<f64>, t: f64| -> DVector<f64> {
        let n = a.nrows();
        let mut big = DMatrix::zeros(n + 1, n + 1);
        big.view_mut((0, 0), (n, n)).copy_from(a);
        big.view_mut((0, n), (n, 1)).copy_from(b);
        (big * t).exp().view((0, n), (n, 1)).column(0).into_owned()
    };
    let period = 2.0 * std::f64::consts::PI / modes.omega[1];
    let mut worst = [0.0_f64; 2];
    for k in 1..=60 {
        let t = 3.0 * period * k as f64 / 60.0;
        let xf = integral(&a_full, &b_full, t);
        let xr = integral(&lin.ac, &lin.bc, t);
        let full = [xf[ne], xf[ne + nn - 1]];
        let red = [lin.surface_speed(xr.as_slice()), lin.bit_speed(xr.as_slice())];
        for o in 0..2 {
            let err = (full[o] - red[o]).abs();
            assert!(err <= bounds[o] * (1.0 + 1e-6), "output {o} at t = {t:.3} s: {err:e} > {:e}", bounds[o]);
            worst[o] = worst[o].max(err / bounds[o]);
        }
        // the rigid rotation carries the mean: both speeds reach t / J_total on average
    }
    println!("step: bounds {bounds:?} (rad/s per N·m), error/bound max {worst:?}");
}

/// With the set-point's friction slopes (string-field-exp-speed3 at 3 rad/s, the bit's
/// velocity weakening) the reduced model keeps the full chain's lowest modes: natural
/// frequencies within 1 % and the same sign of the damping ratio (the modes the bit
/// destabilises are unstable in the prediction model too).
#[test]
fn reduced_model_keeps_the_destabilised_modes() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/string-field-exp-speed3.toml");
    let spec = ScenarioSpec::load(&path, &[]).expect("scenario parses");
    let ctx = stickslip::engine::control_context(&spec);
    let r = ctx.speed_ref.unwrap();
    let rot = FrictionTangent::of(&ctx.rotary_law, r);
    let bit = FrictionTangent::of(&ctx.bit_law.at_wob(ctx.wob), r);
    let sp = (*ctx.string_model.clone().unwrap()).clone();
    let modes = StringModes::new(&sp, 2.0, 12).expect("modes");
    let lin = reduced(&modes, (rot, bit), r);
    let full = modes.chain.spectrum(rot.slope, bit.slope).oscillatory;
    let np = lin.np;
    let ev = lin.ac.view((0, 0), (np, np)).into_owned().complex_eigenvalues();
    let mut red: Vec<(f64, f64)> = ev.iter().filter(|z| z.im > 1e-9).map(|z| (z.norm(), -z.re / z.norm())).collect();
    red.sort_by(|a, b| a.0.total_cmp(&b.0));
    println!("full {:?}\nreduced {:?}", &full[..red.len().min(full.len())], red);
    assert!(full.iter().take(3).any(|m| m.1 < 0.0), "premise: the bit destabilises a low mode");
    for (f, rm) in full.iter().zip(&red).take(modes.flexible() - 1) {
        assert!((f.0 - rm.0).abs() <= 0.01 * f.0, "frequency {} vs {}", f.0, rm.0);
        assert_eq!(f.1 < 0.0, rm.1 < 0.0, "damping sign: full {} reduced {}", f.1, rm.1);
    }
}
