//! Node speeds of the n-element string in the trace and the time-series CSV (issue 11:
//! "the CSV keeps its columns and `--out` may add the node speeds as extra columns").
//!
//! - node 0 is w_r and node N is w_b, bit for bit, on every row (samples and events);
//! - the node speeds obey the angular-momentum balance of the whole string exactly;
//! - the start-up wave runs down the pipe as d'Alembert's solution, node by node;
//! - two methods of the exact solver (cached exponentials, Taylor series) agree on every
//!   node;
//! - the two-inertia CSV (both solvers) has exactly the columns it had.

mod common;

use common::*;
use stickslip::sim::string_solver::ChainSolver;
use stickslip::sim::Trace;

/// The two-inertia CSV header, unchanged by this feature (DESIGN.md "Outputs" plus the
/// columns the CSV always had after them).
const TWO_INERTIA_HEADER: &str = "t,phi_r,w_r,phi_b,w_b,u,string_torque,mode_r,mode_b,wob,e_in,e_visc,e_fric,event";

/// `stickslip run SCENARIO --out DIR [--set ...]`; returns the CSV text.
fn cli_csv(scenario: &str, sets: &[&str], tag: &str) -> String {
    let dir = tmpdir(tag);
    let mut cmd = bin();
    cmd.arg("run").arg(repo(scenario)).arg("--out").arg(&dir);
    for s in sets {
        cmd.arg("--set").arg(s);
    }
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "{scenario}: {}", String::from_utf8_lossy(&out.stderr));
    let csv: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    assert_eq!(csv.len(), 1, "{csv:?}");
    let text = std::fs::read_to_string(&csv[0]).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    text
}

fn assert_ends_are_w_r_and_w_b(tr: &Trace, nodes: usize, what: &str) {
    assert_eq!(tr.nodes, nodes, "{what}");
    assert_eq!(tr.w_nodes.len(), tr.len() * nodes, "{what}");
    for i in 0..tr.len() {
        let w = tr.node_speeds(i).unwrap();
        assert_eq!(w[0].to_bits(), tr.w_r[i].to_bits(), "{what}: row {i} t = {}", tr.t[i]);
        assert_eq!(w[nodes - 1].to_bits(), tr.w_b[i].to_bits(), "{what}: row {i} t = {}", tr.t[i]);
    }
}

#[test]
fn string_trace_and_csv_carry_the_node_speeds_with_the_ends_equal_to_w_r_and_w_b() {
    // The library's trace: 61 nodes on every row, event and extremum rows included.
    let fin = run(&scenario("string-field-3000m", &[]));
    let tr = &fin.output.trace;
    assert!(tr.is_event.iter().any(|&e| e), "the open-loop string sticks: event rows expected");
    assert_ends_are_w_r_and_w_b(tr, 61, "string-field-3000m trace");
    // The interior moves on its own: a torsional wave, not a linear interpolation of the
    // ends (the string twists and the mid node differs from the mean of the ends).
    let i_mid = tr.len() / 2;
    let w = tr.node_speeds(i_mid).unwrap();
    let spread = w.iter().fold(0.0_f64, |a, &x| a.max((x - 0.5 * (w[0] + w[60])).abs()));
    assert!(spread > 1e-3, "node speeds at t = {}: {w:?}", tr.t[i_mid]);

    // The CLI's CSV: the contract columns first and unchanged, then w_node_0..w_node_60;
    // node 0 prints as w_r and node N as w_b on every row (same shortest round-trip text,
    // hence the same f64).
    let text = cli_csv("scenarios/string-field-3000m.toml", &["sim.duration=40", "sim.window=[0, 40]"], "string");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let base: Vec<&str> = TWO_INERTIA_HEADER.split(',').collect();
    assert_eq!(header[..base.len()], base[..]);
    let names: Vec<String> = (0..=60).map(|j| format!("w_node_{j}")).collect();
    assert_eq!(header[base.len()..], names.iter().map(String::as_str).collect::<Vec<_>>()[..]);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (c_wr, c_wb, c_n0, c_nn, c_ev) = (col("w_r"), col("w_b"), col("w_node_0"), col("w_node_60"), col("event"));
    let mut rows = 0;
    let mut events = 0;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), header.len(), "{line}");
        assert_eq!(f[c_n0], f[c_wr], "{line}");
        assert_eq!(f[c_nn], f[c_wb], "{line}");
        rows += 1;
        events += usize::from(f[c_ev] == "1");
    }
    assert!(rows > 800 && events > 0, "{rows} rows, {events} events");
}

/// Angular-momentum balance of the lumped string, derived from its equations of motion.
///
/// Node i (inertia m_i, damping to the ground d_i) is driven by the element torques
/// tau_{i-1,i} - tau_{i,i+1} with tau_{i,i+1} = k_e (phi_i - phi_{i+1}) + c_e (w_i - w_{i+1});
/// node 0 also by T_m - T_f,r and node N by -T_f,b. Summed over the nodes the element
/// torques cancel (Newton's third law), so
///
///   d/dt sum_i m_i w_i = T_m - T_f,r - T_f,b - sum_i d_i w_i.
///
/// With no distributed damping d_0 = c_r, d_N = c_b and the interior d_i = 0, and
/// integrating over [t0, t1] gives, with int w_r dt = phi_r(t1) - phi_r(t0) (same at the bit),
///
///   sum_i m_i (w_i(t1) - w_i(t0)) = int T_m dt - int (T_f,r + T_f,b) dt
///                                   - c_r (phi_r(t1) - phi_r(t0)) - c_b (phi_b(t1) - phi_b(t0)).
///
/// With Coulomb laws and both ends slipping forward over [t0, t1], T_f,r = T_c,r and
/// T_f,b = mu_c R_b Wob are constants; T_m is piecewise constant between rows (the
/// zero-order hold, `t_m` held from each row on). Everything on the right comes from the
/// contract columns, the left from the node speeds: the balance holds to round-off.
/// The node inertias are computed here from `[string]` (rho J_p L / N per element, half
/// to each node, plus J_r at node 0 and J_b at node N), not taken from the solver.
#[test]
fn node_speeds_close_the_angular_momentum_balance_on_the_field_string() {
    let text = std::fs::read_to_string(repo("scenarios/string-field-3000m.toml")).unwrap();
    let coulomb = text.replace("law = \"exponential\"\ngamma = 0.9", "law = \"coulomb\"");
    assert_eq!(coulomb.matches("law = \"coulomb\"").count(), 2);
    let spec = inline(&coulomb, &[]);
    let s = spec.string.as_ref().unwrap();
    assert_eq!(s.damping, 0.0);
    let n = s.elements;
    let je = s.pipe_inertia() / n as f64;
    let mut m = vec![je; n + 1];
    m[0] = spec.plant.j_r + 0.5 * je;
    m[n] = spec.plant.j_b + 0.5 * je;
    let (t_cr, t_cb) = (150.0, 0.5 * 0.108 * 50_000.0); // T_c of [friction.rotary], mu_c R_b Wob
    let (c_r, c_b) = (spec.plant.c_r, spec.plant.c_b);

    let fin = run(&spec);
    let tr = &fin.output.trace;
    assert_ends_are_w_r_and_w_b(tr, n + 1, "coulomb string");
    let momentum = |i: usize| -> f64 { m.iter().zip(tr.node_speeds(i).unwrap()).map(|(m, w)| m * w).sum() };

    // The balance over [t_a, t_b] from the recorded columns: (dH, impulse - viscous, the
    // sum of the absolute impulses as the scale of the comparison).
    let balance = |a: usize, b: usize| -> (f64, f64, f64) {
        let (mut impulse, mut scale) = (0.0, 0.0);
        for k in a..b {
            let dt = tr.t[k + 1] - tr.t[k];
            impulse += (tr.t_m[k] - t_cr - t_cb) * dt;
            scale += (tr.t_m[k].abs() + t_cr + t_cb) * dt;
        }
        let viscous = c_r * (tr.phi_r[b] - tr.phi_r[a]) + c_b * (tr.phi_b[b] - tr.phi_b[a]);
        (momentum(b) - momentum(a), impulse - viscous, scale)
    };

    // Stretches of rows with both ends slipping forward (the modes of a row hold until
    // the next row, so row j closes the stretch whatever its own modes): the balance over
    // each whole stretch and between every two consecutive rows in it.
    let (mut stretches, mut pairs) = (0, 0);
    let mut worst: f64 = 0.0;
    let mut i = 0;
    while i + 1 < tr.len() {
        if !(tr.mode_r[i] == 1 && tr.mode_b[i] == 1) {
            i += 1;
            continue;
        }
        let mut j = i;
        while j + 1 < tr.len() && tr.mode_r[j] == 1 && tr.mode_b[j] == 1 {
            j += 1;
        }
        if tr.t[j] - tr.t[i] > 1.0 {
            let (lhs, rhs, scale) = balance(i, j);
            let rel = (lhs - rhs).abs() / scale;
            eprintln!(
                "t = [{:.3}, {:.3}]: dH = {lhs:.9e}, impulse - viscous = {rhs:.9e}, rel {rel:.2e}",
                tr.t[i], tr.t[j]
            );
            // The change is not trivially small compared with what is checked.
            assert!(lhs.abs() > 1e-3 * scale, "t = [{}, {}]: dH = {lhs}", tr.t[i], tr.t[j]);
            worst = worst.max(rel);
            stretches += 1;
        }
        for k in i..j {
            let (lhs, rhs, scale) = balance(k, k + 1);
            worst = worst.max((lhs - rhs).abs() / scale);
            pairs += 1;
        }
        i = j;
    }
    eprintln!("{stretches} stretches, {pairs} row pairs, worst relative error {worst:.2e}");
    assert!(stretches >= 2 && pairs > 1000, "{stretches} forward-slip stretches longer than 1 s, {pairs} row pairs");
    assert!(worst < 1e-9, "momentum balance off by {worst:e} (relative to the impulses)");
}

/// A short string (6 elements, 7 nodes: inside the cached-exponential fast path) with
/// Coulomb laws is piecewise affine: the exact propagation by cached matrix exponentials
/// (with Van Loan's dissipation integral) and the Taylor series of the solver are two
/// methods for the same trajectory: every node's speed and the energy quadratures must
/// agree at every sample to round-off (measured 1.2e-12 of the largest speed and 8e-13 of
/// E_in, the rounding of ~1,000 reuses of one exponential), without and with distributed
/// damping (which enters the dissipation matrix).
#[test]
fn interior_node_speeds_agree_between_the_exponential_and_the_taylor_propagation() {
    for damping in ["string.damping=0", "string.damping=0.05"] {
        fast_and_taylor_agree(damping);
    }
}

fn fast_and_taylor_agree(damping: &str) {
    let text = std::fs::read_to_string(repo("scenarios/string-field-3000m.toml")).unwrap();
    let coulomb = text.replace("law = \"exponential\"\ngamma = 0.9", "law = \"coulomb\"");
    let spec = inline(&coulomb, &["string.elements=6", "sim.duration=60", "sim.window=[0, 60]", damping]);
    let p = string_params_of(&spec);
    let mut fast = ChainSolver::for_string(&p);
    let mut taylor = ChainSolver::for_string(&p);
    taylor.affine_fast_path = false;
    let (a, b) = (run_solver(&mut fast, &spec), run_solver(&mut taylor, &spec));
    let (ta, tb) = (&a.trace, &b.trace);
    assert_ends_are_w_r_and_w_b(ta, 7, "fast path");
    assert_ends_are_w_r_and_w_b(tb, 7, "taylor");
    let samples = |t: &Trace| -> Vec<usize> { (0..t.len()).filter(|&i| !t.is_event[i]).collect() };
    let (ia, ib) = (samples(ta), samples(tb));
    assert_eq!(ia.len(), ib.len());
    let scale = ta.w_nodes.iter().fold(0.0_f64, |x, w| x.max(w.abs()));
    assert!(scale > 1.0, "the string turns: max node speed {scale}");
    let e_scale = ta.e_in.iter().fold(0.0_f64, |x, e| x.max(e.abs()));
    let (mut worst, mut worst_e): (f64, f64) = (0.0, 0.0);
    for (&i, &j) in ia.iter().zip(&ib) {
        assert_eq!(ta.t[i], tb.t[j]);
        for (x, y) in ta.node_speeds(i).unwrap().iter().zip(tb.node_speeds(j).unwrap()) {
            worst = worst.max((x - y).abs() / scale);
        }
        for (x, y) in [(ta.e_in[i], tb.e_in[j]), (ta.e_visc[i], tb.e_visc[j]), (ta.e_fric[i], tb.e_fric[j])] {
            worst_e = worst_e.max((x - y).abs() / e_scale);
        }
    }
    eprintln!(
        "{damping}: max node speed {scale:.4} rad/s, worst difference {worst:.2e} of it; energies {worst_e:.2e} of E_in"
    );
    assert!(worst < 1e-10, "{damping}: exponential and Taylor node speeds differ by {worst:e} of the max speed");
    assert!(worst_e < 1e-10, "{damping}: exponential and Taylor energies differ by {worst_e:e} of E_in");
    if damping.ends_with("0.05") {
        assert!(ta.e_visc.last().unwrap() > &(1e-3 * e_scale), "the distributed damping dissipates");
    }
    assert!(a.stats.rhs < b.stats.rhs, "the fast path served steps: {:?} vs {:?}", a.stats, b.stats);
}

#[test]
fn two_inertia_runs_record_no_node_speeds_and_keep_the_csv_columns() {
    for solver in ["event", "exact", "fixed-step"] {
        let mut sets = vec![format!("sim.solver={solver}")];
        if solver == "fixed-step" {
            sets.push("sim.step=1e-4".into());
        }
        let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
        let fin = run(&scenario("paper-fig3-u7.4", &sets));
        assert_eq!(fin.output.trace.nodes, 0, "{solver}");
        assert!(fin.output.trace.w_nodes.is_empty(), "{solver}");
        assert_eq!(fin.output.trace.node_speeds(0), None, "{solver}");
        let text = cli_csv("scenarios/paper-fig3-u7.4.toml", &sets, solver);
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(TWO_INERTIA_HEADER), "{solver}");
        assert!(lines.all(|l| l.split(',').count() == 14), "{solver}");
    }
}

/// The torsional wave of the start-up, against d'Alembert's solution of the wave equation.
///
/// A uniform pipe at rest, driven at the top (x = 0) with speed w_r(t) from t = 0, carries
/// w(x, t) = w_r(t - x/c) for t >= x/c and 0 ahead of the front, with c = sqrt(G/rho),
/// until the front reflects at the BHA (t = L/c = 0.944 s for 3,000 m of steel). At
/// t = 0.8 s the front is at x = 2,542 m (node 50.8 of 60): every node i (x_i = i L/N)
/// behind it must run at the top speed recorded x_i/c earlier (interpolated linearly
/// between the samples of w_r, 5 ms apart), and the nodes ahead of it must be at rest.
/// The lumped chain disperses the wave near the front (element length 50 m), so only nodes
/// at least 10 elements behind the front are compared with the delayed top speed; this
/// is what orders the interior nodes along the pipe (top to bit) and checks their speeds
/// one by one.
#[test]
fn start_up_wave_travels_down_the_pipe_at_the_shear_wave_speed() {
    let spec = scenario("string-field-3000m", &["sim.duration=1", "sim.sample_time=0.005", "sim.window=[0, 1]"]);
    let s = spec.string.as_ref().unwrap();
    let c = s.wave_speed();
    let dx = s.length() / s.elements as f64;
    let fin = run(&spec);
    let tr = &fin.output.trace;
    let rows: Vec<usize> = (0..tr.len()).filter(|&i| !tr.is_event[i]).collect();
    let w_r_at = |t: f64| -> f64 {
        let k = rows.partition_point(|&i| tr.t[i] <= t).max(1) - 1;
        let (a, b) = (rows[k], rows[(k + 1).min(rows.len() - 1)]);
        if b == a {
            return tr.w_r[a];
        }
        tr.w_r[a] + (tr.w_r[b] - tr.w_r[a]) * (t - tr.t[a]) / (tr.t[b] - tr.t[a])
    };
    let i_t = *rows.iter().find(|&&i| (tr.t[i] - 0.8).abs() < 1e-9).unwrap();
    let t = tr.t[i_t];
    let w = tr.node_speeds(i_t).unwrap();
    let front = c * t / dx; // in elements
    let w_top = tr.w_r[i_t];
    assert!(w_top > 0.5, "the top drive accelerates: w_r(0.8 s) = {w_top}");
    let (mut worst_behind, mut worst_ahead) = (0.0_f64, 0.0_f64);
    for (i, &wi) in w.iter().enumerate() {
        let x = i as f64 * dx;
        if (i as f64) < front - 10.0 {
            let expect = w_r_at(t - x / c);
            if i % 5 == 0 {
                eprintln!("node {i:2}: w = {wi:.6}, w_r(t - x/c) = {expect:.6}");
            }
            worst_behind = worst_behind.max((wi - expect).abs() / w_top);
        } else if (i as f64) > front + 3.0 {
            worst_ahead = worst_ahead.max(wi.abs() / w_top);
        }
    }
    eprintln!("front at node {front:.2}: worst behind {worst_behind:.2e}, worst ahead {worst_ahead:.2e} of w_r");
    assert!(worst_behind < 5e-3, "behind the front: {worst_behind:e} of w_r");
    assert!(worst_ahead < 1e-3, "ahead of the front: {worst_ahead:e} of w_r");
}
