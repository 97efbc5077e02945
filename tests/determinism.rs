//! Same input, same output, bit for bit.

mod common;

use common::*;

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn two_runs_give_bit_identical_traces() {
    for (name, sets) in [
        ("paper-fig3-u7.4", vec![]),
        ("paper-fig4-1", vec![]),
        // noisy downhole sensor: seeded
        (
            "paper-fig3-u7.4",
            vec![
                "sensors.bit_speed={ delay = 0.35, noise_std = 0.1 }",
                "sensors.surface_speed_noise_std=0.01",
                "sensors.seed=42",
            ],
        ),
    ] {
        let spec = scenario(name, &sets);
        let (a, b) = (run(&spec), run(&spec));
        let (ta, tb) = (&a.output.trace, &b.output.trace);
        assert_eq!(ta.len(), tb.len());
        for (x, y) in [(&ta.t, &tb.t), (&ta.w_b, &tb.w_b), (&ta.phi_r, &tb.phi_r), (&ta.e_in, &tb.e_in), (&ta.u, &tb.u)]
        {
            assert_eq!(bits(x), bits(y), "{name}");
        }
        assert_eq!(ta.mode_b, tb.mode_b);
    }
}
