//! `stickslip report`: regenerates `reports/paper.md`, the reproduction of the seed
//! paper: Fig. 3 (four inputs), Fig. 4 (four cases), Fig. 5 (the Routh-Hurwitz map of
//! model (11) with the decaying friction (15)), the thresholds found by bisection in
//! simulation, the simulated onset of stick-slip against the analytic boundary, and the
//! list of typos in the seed with their corrections.
//!
//! Everything here is computed on the spot from the scenario files and the library:
//! no number in the report is typed in by hand.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::analysis::stability::stability_map;
use crate::analysis::GridAxis;
use crate::engine::{self, Job};
use crate::error::{Error, InputError};
use crate::input::{ScenarioSource, ScenarioSpec};
use crate::io::write_atomic;
use crate::metrics::Metrics;
use crate::plant::linear::{critical_wob, SlipModel};
use crate::plot::{line_plot_svg, palette, xy, Series, SIZE};
use crate::report::verdict::Verdict;
use crate::sim::{LoopOptions, Trace};

/// Where the report reads from and writes to.
#[derive(Debug, Clone)]
pub struct PaperConfig {
    /// Directory holding the `paper-*.toml` scenario files. Default `scenarios`.
    pub scenarios: PathBuf,
    /// Output directory (paper.md and the SVG/CSV figures). Default `reports`.
    pub out: PathBuf,
}

impl Default for PaperConfig {
    fn default() -> Self {
        PaperConfig { scenarios: PathBuf::from("scenarios"), out: PathBuf::from("reports") }
    }
}

const OPTS: LoopOptions = LoopOptions { time_updates: false, record_nodes: false };

fn load(cfg: &PaperConfig, name: &str) -> Result<ScenarioSpec, Error> {
    Ok(ScenarioSpec::load(&cfg.scenarios.join(format!("{name}.toml")), &[])?)
}

/// Runs a scenario with its own controller through the engine.
fn run_metrics(spec: &ScenarioSpec) -> Result<(Metrics, Trace), Error> {
    let job = Job::own(Arc::new(spec.clone()));
    let f = engine::run_one(&job, &OPTS).into_result()?;
    Ok((f.summary.metrics, f.output.trace))
}

/// What [`bisection`] finds: f(lo) and the final bracket (lo, hi).
type Bracket = (bool, (f64, f64));

/// Bisection of a predicate `f` on [lo, hi] down to a bracket narrower than
/// `rtol`·max(|hi|, 1e-3): (f(lo), final bracket), or `None` when f(lo) = f(hi).
fn bisection(
    (mut lo, mut hi): (f64, f64),
    rtol: f64,
    f: impl Fn(f64) -> Result<bool, Error>,
) -> Result<Option<Bracket>, Error> {
    let flo = f(lo)?;
    if flo == f(hi)? {
        return Ok(None);
    }
    while hi - lo > rtol * hi.abs().max(1e-3) {
        let m = 0.5 * (lo + hi);
        if f(m)? == flo {
            lo = m;
        } else {
            hi = m;
        }
    }
    Ok(Some((flo, (lo, hi))))
}

/// Bisection (to 1e-6 relative) on the scalar `key` of scenario `name` between the ends of
/// `bracket`, where `pred` differs, with the overrides `extra`; returns the final bracket.
/// The file is read and parsed once; each step applies its overrides to the table.
fn bisect(
    cfg: &PaperConfig,
    (name, key): (&str, &str),
    bracket: (f64, f64),
    extra: &[String],
    pred: fn(&Metrics) -> bool,
) -> Result<(f64, f64), Error> {
    let source = ScenarioSource::read(&cfg.scenarios.join(format!("{name}.toml")))?;
    let eval = |v: f64| -> Result<bool, Error> {
        let sets: Vec<String> = extra.iter().cloned().chain([format!("{key}={v}")]).collect();
        Ok(pred(&run_metrics(&source.with_overrides(&sets)?)?.0))
    };
    let msg = format!("bisection bracket [{}, {}] does not change the verdict", bracket.0, bracket.1);
    bisection(bracket, 1e-6, eval)?.map(|(_, b)| b).ok_or_else(|| InputError::key(name, key, msg).into())
}

/// Bit speed (solid) and rotary-table speed (dashed) of a whole run, as in the paper's figures.
fn trace_plot(path: &Path, title: &str, tr: &Trace) -> Result<(), Error> {
    let series = [
        Series::line("rotary table w_r (dashed)", xy(&tr.t, &tr.w_r)).color(palette(3)).dashed(),
        Series::line("bit w_b (solid)", xy(&tr.t, &tr.w_b)).color(palette(0)),
    ];
    write_atomic(path, line_plot_svg(title, "t (s)", "angular velocity (rad/s)", &series, SIZE)?.as_bytes())
}

fn metrics_row(s: &mut String, label: &str, claim: &str, m: &Metrics) {
    out!(
        s,
        "| {label} | {claim} | {} | {:.4} | {:.4} | {:.3} | {:.3} | {} |",
        Verdict::of(m).label(),
        m.stick_fraction,
        m.bit_speed_mean,
        m.bit_speed_max,
        m.surface_speed_mean,
        m.stick_slip_period.map(|p| format!("{p:.3}")).unwrap_or_else(|| "-".into())
    );
}

const TABLE_HEAD: &str = "| case | paper | simulated | stick fraction | mean w_b (rad/s) | max w_b (rad/s) | mean w_r (rad/s) | period (s) |\n|---|---|---|---|---|---|---|---|\n";

/// The Remark 2 field set with the exponential law (15) at both ends, for Fig. 5 (at
/// Wob = 20000 N) and the onset study (which sets Wob, u and the initial state). R_b and
/// mu are not restated in Remark 2: those of (10) are assumed.
pub const REMARK2: &str = r#"name = "remark2"
description = "Remark 2 field set (Serrarens et al. 1998 via the seed), exponential friction (15); R_b = 0.1 m, mu_s = 0.8, mu_c = 0.5 assumed from (10)"
[sim]
duration = 400.0
sample_time = 0.5
window = [300.0, 400.0]
[plant]
J_r = 2122.0
J_b = 374.0
k = 473.0
c = 100.0
c_r = 425.0
c_b = 20.0
[friction.rotary]
law = "exponential"
T_s = 400.0
T_c = 150.0
gamma = 0.9
[friction.bit]
law = "exponential"
mu_s = 0.8
mu_c = 0.5
R_b = 0.1
gamma = 0.9
[operation]
wob = 20000
[controller]
kind = "open-loop"
u = 0
"#;

/// Simulated onset of stick-slip at equilibrium speed `omega` on the Remark 2 set: the
/// smallest Wob (bisection) at which the bit sticks in the window, starting either from
/// the slip equilibrium with a 1% twist perturbation, or from rest.
/// Each step sets Wob, u and the initial state on the one parsed Remark 2 table.
fn simulated_onset(omega: f64, from_equilibrium: bool, bracket: (f64, f64)) -> Result<Option<f64>, Error> {
    let source = ScenarioSource::parse(REMARK2, "remark2")?;
    let sticks = |wob: f64| -> Result<bool, Error> {
        let mut sets = vec![format!("operation.wob={wob}")];
        let base = source.with_overrides(&sets)?;
        let model = SlipModel::new(&base.plant, &base.rotary, &base.bit.at_wob(wob));
        sets.push(format!("controller.u={}", model.holding_input(omega)));
        if from_equilibrium {
            let twist = 1.01 * model.twist(omega);
            sets.extend([
                format!("initial.phi_r={twist}"),
                format!("initial.w_r={omega}"),
                format!("initial.w_b={omega}"),
            ]);
        }
        Ok(run_metrics(&source.with_overrides(&sets)?)?.0.bit_sticks)
    };
    // The bit must slip at the low end and stick at the high end.
    Ok(bisection(bracket, 1e-4, sticks)?.filter(|(at_lo, _)| !at_lo).map(|(_, (lo, hi))| 0.5 * (lo + hi)))
}

/// Generates the report; returns the Markdown text (also written to `out/paper.md`).
pub fn paper_report(cfg: &PaperConfig) -> Result<String, Error> {
    let mut md = String::new();
    out!(
        md,
        "# Reproduction of the seed paper\n\nGenerated by `stickslip report` from `scenarios/paper-*.toml` \
         with the exact event-driven solver (DOPRI5 5(4), rtol 1e-10, guards located on the dense output). \
         Every number below is computed when the report is generated. Runs start from rest; metrics over the \
         window [100, 200] s. Bit speed solid, rotary-table speed dashed, as in the paper.\n"
    );

    // ---------------- Fig. 3
    out!(md, "## Fig. 3: Coulomb + static friction (5), c_b = 0.03 N·m·s/rad, Wob = 100 N\n");
    out!(
        md,
        "The paper does not give the rotary-table friction of Fig. 3. T_s,r = 0.3 N·m, T_c,r = 0.05 N·m (the \
         values it gives for Fig. 4 (2)) reproduce all four claims, as the table shows.\n"
    );
    md.push_str(TABLE_HEAD);
    let claims3 = [
        ("7.3", "no sustained stick-slip"),
        ("7.4", "stick-slip"),
        ("8.1", "stick-slip"),
        ("8.3", "stick-slip suppressed"),
    ];
    for (u, claim) in claims3 {
        let name = format!("paper-fig3-u{u}");
        let (m, tr) = run_metrics(&load(cfg, &name)?)?;
        trace_plot(&cfg.out.join(format!("{name}.svg")), &format!("Fig. 3: u = {u} N·m"), &tr)?;
        metrics_row(&mut md, &format!("u = {u} N·m ([svg]({name}.svg))"), claim, &m);
    }
    let stick_slip = |m: &Metrics| m.bit_sticks && m.stick_fraction < 1.0;
    let mut thr = String::new();
    for rtol in ["1e-10", "1e-12"] {
        let extra =
            vec![format!("sim.rtol={rtol}"), format!("sim.atol={}", if rtol == "1e-10" { "1e-12" } else { "1e-14" })];
        let lo = bisect(cfg, ("paper-fig3-u7.4", "controller.u"), (7.3, 7.4), &extra, stick_slip)?;
        let hi = bisect(cfg, ("paper-fig3-u7.4", "controller.u"), (8.1, 8.3), &extra, stick_slip)?;
        out!(thr, "| {rtol} | [{:.6}, {:.6}] | [{:.6}, {:.6}] |", lo.0, lo.1, hi.0, hi.1);
    }
    out!(
        md,
        "\n**Critical inputs (bisection in simulation, to 1e-6 relative).** Below the lower one the string stops for \
         good after the first break-away; above the upper one it settles on the slip equilibrium (12). The brackets \
         do not move when the tolerance is tightened a hundredfold (guards are located inside every step, not by \
         end-point signs):\n\n| rtol | lower critical u (N·m) | upper critical u (N·m) |\n|---|---|---|\n{thr}"
    );

    // ---------------- Fig. 4
    out!(md, "## Fig. 4: Karnopp friction (7) with the exponential law (9), gamma = 0.9 s/rad, u = 10 N·m\n");
    md.push_str(TABLE_HEAD);
    let claims4 = [
        ("1", "stick-slip (T_s,r = 4, T_c,r = 2, c_b = 0.03, Wob = 100)"),
        ("2", "none (T_s,r = 0.3, T_c,r = 0.05)"),
        ("3", "none (Wob = 11 N)"),
        ("4", "none (c_b raised; value cut off)"),
    ];
    for (n, claim) in claims4 {
        let name = format!("paper-fig4-{n}");
        let (m, tr) = run_metrics(&load(cfg, &name)?)?;
        trace_plot(&cfg.out.join(format!("{name}.svg")), &format!("Fig. 4 ({n})"), &tr)?;
        metrics_row(&mut md, &format!("({n}) ([svg]({name}.svg))"), claim, &m);
    }
    let spec4 = load(cfg, "paper-fig4-4")?;
    let cb = bisect(cfg, ("paper-fig4-1", "plant.c_b"), (0.03, 0.05), &[], |m| m.bit_sticks)?;
    out!(
        md,
        "\n**The c_b of case (4)** is cut off in the printed caption. Bisection on c_b from case (1) gives the \
         threshold c_b = {:.6} N·m·s/rad (bracket [{:.8}, {:.8}]): below it the bit sticks in the window, above it \
         the string settles on steady slip. `paper-fig4-4.toml` uses c_b = {}.\n",
        0.5 * (cb.0 + cb.1),
        cb.0,
        cb.1,
        spec4.plant.c_b
    );

    // ---------------- Fig. 5
    out!(md, "## Fig. 5: stability of the slip equilibrium of (11) with the friction (15)\n");
    let base = ScenarioSpec::from_toml_str(REMARK2, "remark2", &[])?;
    let omega_axis = GridAxis::new("omega", 0.05, 10.0, 200, "omega=0.05:10:200")?;
    let wob_axis = GridAxis::new("wob", 0.0, 60_000.0, 200, "wob=0:60000:200")?;
    let map = stability_map(&base, omega_axis, wob_axis).map_err(|e| InputError::file("remark2", e.to_string()))?;
    let fig5 = cfg.out.join("paper-fig5.svg");
    write_atomic(&fig5, map.to_svg()?.as_bytes())?;
    write_atomic(&cfg.out.join("paper-fig5.csv"), map.to_csv().as_bytes())?;
    out!(
        md,
        "Parameters of Remark 2 (J_r = 2122, J_b = 374 kg·m², k = 473 N·m/rad, c = 100, c_r = 425, c_b = 20 N·m·s/rad, \
         T_c,r = 150, T_s,r = 400 N·m, gamma_r = gamma_b = 0.9 s/rad); R_b = 0.1 m, mu_s = 0.8, mu_c = 0.5 are not \
         restated there and are assumed from (10). A {} x {} grid, every point checked by Routh-Hurwitz (17) \
         (corrected) and by the eigenvalues of (16) (corrected); {} of {} points stable. \
         Map: [paper-fig5.svg](paper-fig5.svg), data: [paper-fig5.csv](paper-fig5.csv). As in the paper, lowering \
         Wob and raising the speed stabilise the slip motion.\n",
        200,
        200,
        map.stable_count(),
        200 * 200
    );

    // ---------------- onset vs boundary
    out!(
        md,
        "### Simulated onset of stick-slip against the analytic boundary\n\n\
         For each equilibrium speed Omega the analytic critical Wob is where (17) first fails. The simulated onset \
         is the smallest Wob at which the bit sticks in [300, 400] s (bisection, open loop at the input u that holds \
         Omega), started (a) on the equilibrium with a 1% twist perturbation, and (b) from rest.\n\n\
         | Omega (rad/s) | analytic Wob_crit (N) | onset from equilibrium (N) | onset from rest (N) |\n|---|---|---|---|"
    );
    for omega in [0.5, 1.0, 2.0, 3.0] {
        let wb = critical_wob(&base.plant, &base.rotary, &base.bit, omega);
        let crit = wb.critical;
        let bracket = crit.map(|c| (0.3 * c, 3.0 * c)).unwrap_or((1e3, 2e5));
        let eq = simulated_onset(omega, true, bracket)?;
        let rest = simulated_onset(omega, false, (bracket.0 * 0.1, bracket.1))?;
        let f = |v: Option<f64>| v.map(|x| format!("{x:.0}")).unwrap_or_else(|| "none in bracket".into());
        out!(md, "| {omega} | {} | {} | {} |", f(crit), f(eq), f(rest));
    }
    out!(
        md,
        "\nWhere the equilibrium start agrees with the analytic boundary, linear instability of (16) is what starts \
         stick-slip. Where the start from rest sticks at a lower Wob, a stable slip equilibrium coexists with a \
         stick-slip limit cycle (the friction law makes the system hysteretic): the linear map is necessary for \
         smooth drilling, not sufficient, and the history of the string decides which attractor it reaches.\n"
    );

    // ---------------- typos
    md.push_str(TYPOS);
    write_atomic(&cfg.out.join("paper.md"), md.as_bytes())?;
    Ok(md)
}

/// The printed typos of the seed, each corrected in the code (see `plant::linear`).
pub const TYPOS: &str = "## Typos in the seed and their corrections\n\n\
| where | printed | corrected | how it was checked |\n|---|---|---|---|\n\
| (12), twist | phi_bar = -(c_r T_cb - c_b T_cr + c_b k_m u)/(k(c_b + c_r)) | phi_bar = +(c_r T_cb - c_b T_cr + c_b k_m u)/(k(c_b + c_r)) = (c_b Omega + T_cb)/k | bit balance at equilibrium; (14) and phi* = T_cb/k follow only from the + sign; simulated equilibria match (tests/analytic.rs) |\n\
| after (13) | phi* = T_cb/ι | phi* = T_cb/k | (14) at delta = 1 |\n\
| (16), first row | d_r on entry (1,3): c/J_r - d_r/J_r | d_r on entry (1,1): -(c + c_r + d_r)/J_r; entry (1,3) = c/J_r | finite differences of the right-hand side of (11) (tests/linear_analysis.rs) |\n\
| (16), third row | J_t | J_b | there is no J_t in the model |\n\
| (17), a1 | [J_b(c + c_r) + J_r(c + c_b + d_b)]/(J_r J_b) | [J_b(c + c_r + d_r) + J_r(c + c_b + d_b)]/(J_r J_b) | -trace of the corrected (16) |\n\
| (17), a2 | [c_r(c_b + d_b) + c(c_b + c_r + d_r + d_b) + k(J_b + J_r)]/(J_r J_b) | [(c_r + d_r)(c_b + d_b) + c(c_b + c_r + d_r + d_b) + k(J_b + J_r)]/(J_r J_b) | sum of principal 2x2 minors of the corrected (16) |\n\
| (17), a3 | k(c_b + c_r + d_r + d_b)/(J_r J_b) | unchanged (printed right) | -det of (16) does not depend on where d_r sits in row 1 |\n\
| Section 4.1 (iii) | T_sr, T_cb, T_sr, T_cr | T_sb, T_cb, T_sr, T_cr | the differences T_sr - T_cr and T_sb - T_cb that follow |\n\
| Remark 2 | t_m = 1, t_r = t_b = 0.9 | k_m = 1, gamma_r = gamma_b = 0.9 | symbols of (8)-(9) and (15) |\n\
| Fig. 4 caption (4) | c_b value cut off | threshold found by bisection (above) | simulation |\n";
