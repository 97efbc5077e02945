//! Property test: on random plants, friction laws, inputs and initial states, the
//! event solver completes (or returns a typed error, never panics), keeps stuck
//! inertias exactly at rest, and closes the energy balance.

mod common;

use proptest::prelude::*;
use stickslip::engine as runner;
use stickslip::metrics::energy_balance;
use stickslip::sim::LoopOptions;

fn law(i: u8) -> &'static str {
    ["coulomb", "quotient", "exponential"][i as usize % 3]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, .. ProptestConfig::default() })]
    #[test]
    fn random_plants_close_the_energy_balance(
        j_r in 0.05f64..2.0, j_b in 0.01f64..0.2, k in 0.02f64..0.5, c in 0.0f64..0.01,
        c_r in 0.0f64..0.5, c_b in 0.0f64..0.1,
        t_sr in 0.05f64..3.0, ratio_r in 0.1f64..1.0, mu_c in 0.2f64..0.6, dmu in 0.0f64..0.3,
        wob in 20.0f64..150.0, u in 0.0f64..15.0, w0 in -3.0f64..10.0,
        lr in 0u8..3, lb in 0u8..3, gamma in 0.1f64..3.0,
    ) {
        let gamma_line = |l: u8| if l.is_multiple_of(3) { String::new() } else { format!("gamma = {gamma}\n") };
        let text = format!(
            "name = \"random\"\n[sim]\nduration = 40.0\nsample_time = 0.1\n[plant]\nJ_r = {j_r}\nJ_b = {j_b}\nk = {k}\nc = {c}\nc_r = {c_r}\nc_b = {c_b}\n\
             [friction.rotary]\nlaw = \"{}\"\nT_s = {t_sr}\nT_c = {}\n{}[friction.bit]\nlaw = \"{}\"\nmu_s = {}\nmu_c = {mu_c}\nR_b = 0.1\n{}\
             [operation]\nwob = {wob}\n[initial]\nw_b = {w0}\n[controller]\nkind = \"open-loop\"\nu = {u}\n",
            law(lr), t_sr * ratio_r, gamma_line(lr), law(lb), (mu_c + dmu).min(0.99), gamma_line(lb)
        );
        let spec = common::inline(&text, &[]);
        match runner::run(&spec, None, &LoopOptions { time_updates: false, record_nodes: true }) {
            Ok(fin) => {
                let tr = &fin.output.trace;
                let eb = energy_balance(tr, (0.0, spec.sim.duration));
                prop_assert!(eb.residual.abs() <= 1e-8 * (eb.input.abs() + eb.stored_change.abs() + eb.viscous + eb.friction).max(1e-3), "{eb:?}\n{text}");
                prop_assert!(eb.viscous >= -1e-12 && eb.friction >= -1e-9, "dissipation must be non-negative: {eb:?}");
                for i in 0..tr.len() {
                    if tr.mode_b[i] == 0 { prop_assert_eq!(tr.w_b[i], 0.0); }
                    if tr.mode_r[i] == 0 { prop_assert_eq!(tr.w_r[i], 0.0); }
                    if tr.mode_b[i] == 1 { prop_assert!(tr.w_b[i] >= -1e-9, "forward slip with w_b = {}", tr.w_b[i]); }
                    if tr.mode_b[i] == -1 { prop_assert!(tr.w_b[i] <= 1e-9, "backward slip with w_b = {}", tr.w_b[i]); }
                }
            }
            // A typed simulation error is allowed (and reported); a panic is not.
            Err(e) => prop_assert!(matches!(e, stickslip::error::Error::Sim(_)), "unexpected error: {e}\n{text}"),
        }
    }
}
