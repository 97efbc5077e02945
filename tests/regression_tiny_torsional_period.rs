//! Regression: a valid plant with an extreme torsional period (J_r = 10^12 kg·m²,
//! J_b = 10^-9 kg·m², k = 10^12 N·m/rad: ω = sqrt(k(1/J_r + 1/J_b)) = 3.2·10^10 rad/s,
//! T = 2·10^-10 s) simulates quickly (u = 7.4 N·m < T_s,b = 8 N·m: the bit never breaks
//! away and the table's own mode sqrt(k/J_r) = 1 rad/s is slow), but the sliding windows
//! of `time_to_suppress`/`ssi_p95` started every T/10: 2.5·10^11 windows over 5 s. The
//! run aborted allocating 3-24 GB (found by the extreme-values proptest of
//! tests/stiff_runs_end.rs, which was OOM-killed). Now the windows are capped at
//! `metrics::MAX_SLIDING_WINDOWS`.

mod common;

#[test]
fn a_run_with_a_tiny_torsional_period_finishes_with_its_metrics() {
    let sets = ["plant.J_r=1e12", "plant.J_b=1e-9", "plant.k=1e12", "sim.duration=5", "sim.window=[0, 5]"];
    let spec = common::scenario("paper-fig3-u7.4", &sets);
    let fin = common::run(&spec);
    let m = &fin.summary.metrics;
    // the bit never breaks away: stuck for the whole window, nothing suppressed
    assert!(m.stick_fraction > 1.0 - 1e-9, "stick fraction {}", m.stick_fraction);
    assert!(!m.suppressed);
    assert_eq!(m.time_to_suppress, None);
}
