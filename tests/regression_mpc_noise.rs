//! probe (to be replaced)
use stickslip::control::mpc::{Mpc, MpcSpec};
use stickslip::control::ControllerSpec;
use stickslip::scenario::{controller_from_toml_str, ScenarioSpec};
use stickslip::sim::{self, LoopOptions};

const LAB: &str = r#"
name = "lab-noise"
[sim]
duration = 200.0
sample_time = 0.1
window = [100.0, 200.0]
solver = "event"
[plant]
J_r = 0.518
J_b = 0.0318
k = 0.073
c = 0.0001
c_r = 0.18
c_b = 0.03
k_m = 1.0
[friction.rotary]
law = "coulomb"
T_s = 0.3
T_c = 0.05
[friction.bit]
law = "coulomb"
mu_s = 0.8
mu_c = 0.5
R_b = 0.1
[operation]
wob = 100.0
speed_ref = 5.0
[sensors]
surface_speed_noise_std = 0.02
surface_torque_noise_std = 0.02
seed = 3
[controller]
kind = "open-loop"
u = 7.4
"#;

fn mpc_spec(text: &str) -> MpcSpec {
    match controller_from_toml_str(text, "mpc.toml").expect("controller parses") {
        ControllerSpec::Mpc(s) => s,
        other => panic!("expected mpc, got {}", other.kind()),
    }
}

#[test]
fn probe() {
    let spec = ScenarioSpec::from_toml_str(LAB, "lab.toml", &[]).unwrap();
    let mut mpc = Mpc::new("mpc", mpc_spec(include_str!("../controllers/mpc.toml")));
    let out = sim::run(&spec, &mut mpc, &LoopOptions::default()).unwrap();
    let m = stickslip::metrics::compute(&out.trace, spec.sim.window).unwrap();
    println!("{:?}\n{:?}\nmedian {} p99 {}", mpc.stats(), m, out.diagnostics.update_time_median_us(), out.diagnostics.update_time_p99_us());
}

#[test]
fn probe_constrained() {
    let text = LAB.replace("sample_time = 0.1", "sample_time = 0.01").replace("surface_speed_noise_std = 0.02", "surface_speed_noise_std = 0.0").replace("surface_torque_noise_std = 0.02", "surface_torque_noise_std = 0.0");
    let spec = ScenarioSpec::from_toml_str(&text, "lab.toml", &[]).unwrap();
    let ctl = include_str!("../controllers/mpc.toml").replace("use_bit_speed = false", "use_bit_speed = false\nu_max = 11.0\ndu_max = 4.0");
    let mut mpc = Mpc::new("mpc", mpc_spec(&ctl));
    let out = sim::run(&spec, &mut mpc, &LoopOptions::default()).unwrap();
    let m = stickslip::metrics::compute(&out.trace, spec.sim.window).unwrap();
    println!("{:?}\n{:?}\nmedian {} p99 {}", mpc.stats(), m, out.diagnostics.update_time_median_us(), out.diagnostics.update_time_p99_us());
}

#[test]
fn probe_underflow() {
    for (bn, sn) in [(0.0, 0.0), (0.05, 0.0), (0.05, 0.02)] {
        let text = LAB.replace("surface_speed_noise_std = 0.02\nsurface_torque_noise_std = 0.02", &format!("bit_speed = {{ delay = 0.5, noise_std = {bn:?} }}\nsurface_speed_noise_std = {sn:?}\nsurface_torque_noise_std = {sn:?}"));
        let spec = ScenarioSpec::from_toml_str(&text, "lab.toml", &[]).unwrap();
        for f in [include_str!("../controllers/mpc.toml"), include_str!("../controllers/mpc-downhole.toml")] {
            let ctl = f.replace("time_limit = 0.01", "time_limit = 1e-12");
            let mut mpc = Mpc::new("mpc", mpc_spec(&ctl));
            let r = sim::run(&spec, &mut mpc, &LoopOptions::default());
            println!("{bn} {sn}: {:?}", r.err());
        }
    }
}
