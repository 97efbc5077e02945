use stickslip::runner::{self, ControllerChoice};
use stickslip::scenario::{controller_from_toml_str, ScenarioSpec};
use stickslip::sim::LoopOptions;

fn lab(speed: f64) -> String {
    let base = std::fs::read_to_string("scenarios/paper-fig3-u7.4.toml").unwrap();
    base.replace("[operation]\nwob = 100.0", &format!("[operation]\nwob = 100.0\nspeed_ref = {speed}"))
}

fn field(speed: f64, wob: f64) -> String {
    format!(r#"name = "field"
[sim]
duration = 300.0
sample_time = 0.01
window = [200.0, 300.0]
[plant]
J_r = 2122.0
J_b = 374.0
k = 473.0
c = 100.0
c_r = 425.0
c_b = 20.0
k_m = 1.0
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
wob = {wob}
speed_ref = {speed}
[controller]
kind = "open-loop"
u = 0.0
"#)
}

#[test]
#[ignore]
fn sweep() {
    let cases: Vec<(String, String)> = std::env::var("CASES").unwrap_or("lab5".into()).split(',').map(|c| {
        let t = if let Some(r) = c.strip_prefix("lab") { lab(r.parse().unwrap()) } else {
            let v: Vec<f64> = c.strip_prefix("field").unwrap().split(':').map(|x| x.parse().unwrap()).collect();
            field(v[0], v[1])
        };
        (c.to_string(), t)
    }).collect();
    let ctrls = std::env::var("CTRLS").unwrap();
    for (cn, text) in &cases {
        let spec = ScenarioSpec::from_toml_str(text, "x.toml", &[]).unwrap();
        for c in ctrls.split(';') {
            let cs = controller_from_toml_str(&c.replace('|', "\n"), "c.toml").unwrap();
            let ch = ControllerChoice { name: c.to_string(), spec: cs };
            match runner::run(&spec, Some(&ch), &LoopOptions { time_updates: false }) {
                Ok(f) => { let m = &f.summary.metrics;
                    println!("{cn:12} {c:70} supp={} sticks={} ssi={:.4} sf={:.3} wb=[{:.2},{:.2}] wr=[{:.2},{:.2}] mean={:.2}", m.suppressed, m.bit_sticks, m.ssi, m.stick_fraction, m.bit_speed_min, m.bit_speed_max, m.surface_speed_min, m.surface_speed_max, m.bit_speed_mean); }
                Err(e) => println!("{cn:12} {c:70} ERR {e}"),
            }
        }
    }
}
