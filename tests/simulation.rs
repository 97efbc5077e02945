//! engine::Simulation, the steppable loop: stepped by hand it is the engine's run bit
//! for bit; `advance_to` on the sample grid is `step`; under a constant command the
//! communication step does not change the plant; the update timer counts every update;
//! a failed `run --out` keeps its partial trace and a JSON with the failure.

mod common;

use common::{bin, opts, scenario, tmpdir};
use stickslip::control::{Command, Controller};
use stickslip::engine::{self, Simulation};
use stickslip::sim::{LoopOptions, UpdateTimer};

#[test]
fn stepping_by_hand_is_the_engine_run_bit_for_bit() {
    // A closed loop with noise, a downhole delay and actuator limits, stepped here with
    // the scenario's own controller, against `engine::run`.
    let spec = scenario("field-downhole-delay", &["sim.duration=40", "sim.window=[10,40]"]);
    let fin = engine::run(&spec, None, &opts()).unwrap();
    let mut sim = Simulation::new(&spec, &opts()).unwrap();
    let mut ctrl = spec.controller.build("x");
    ctrl.reset(sim.context()).unwrap();
    let mut m = sim.measurement();
    let mut updates = 0;
    while !sim.done() {
        let c = ctrl.update(sim.tick(), &m);
        m = sim.step(c).unwrap();
        updates += 1;
    }
    assert_eq!(updates, 800);
    assert_eq!(sim.trace(), &fin.output.trace);
    assert_eq!(sim.metrics().unwrap(), fin.summary.metrics);
    let tr = sim.truth();
    let last = sim.trace().len() - 1;
    assert_eq!((tr.t, tr.w_b, tr.phi_r), (40.0, sim.trace().w_b[last], sim.trace().phi_r[last]));
    assert!(matches!(sim.step(Command::torque(1.0)), Err(stickslip::error::SimError::Finished { .. })));
}

#[test]
fn advance_to_on_the_grid_is_step_and_a_constant_command_ignores_the_communication_step() {
    let spec = scenario("paper-fig3-u7.4", &["sim.duration=100", "sim.window=[50,100]"]);
    let run = |comm: Option<f64>| {
        let mut sim = Simulation::new(&spec, &opts()).unwrap();
        let mut k = 0u64;
        while !sim.done() {
            k += 1;
            match comm {
                None => sim.step(Command::torque(7.4)).unwrap(),
                // h = Ts gives the grid instants as the loop computes them, k·Ts.
                Some(h) => sim.advance_to((k as f64 * h).min(100.0), Command::torque(7.4)).unwrap(),
            };
        }
        sim
    };
    let stepped = run(None);
    let grid = run(Some(0.1));
    assert_eq!(stepped.trace(), grid.trace());
    // A 0.37 s communication step: the same hybrid trajectory (the stick-slip of Fig. 3
    // (2)); only the solver's restart points differ.
    let coarse = run(Some(0.37));
    let (a, b) = (stepped.metrics().unwrap(), coarse.metrics().unwrap());
    assert!(a.bit_sticks && b.bit_sticks);
    assert!((a.stick_fraction - b.stick_fraction).abs() < 1e-7, "{} vs {}", a.stick_fraction, b.stick_fraction);
    assert_eq!(coarse.truth().mode_b, stepped.truth().mode_b);
    let mut early = Simulation::new(&spec, &opts()).unwrap();
    assert!(early.advance_to(0.0, Command::torque(7.4)).is_err());
    assert!(early.advance_to(100.5, Command::torque(7.4)).is_err());
    assert_eq!(early.t(), 0.0);
}

#[test]
fn the_delayed_channel_stays_on_the_sample_grid_under_advance_to() {
    // field-downhole-delay: bit speed delayed by d = 4 s, Ts = 0.05 s, noise 0.05 rad/s.
    // Without noise, the reading at any t is the true w_b at k·Ts - d, k·Ts the latest
    // grid sample <= t: compare with a stepped run's trace at the sample rows.
    let spec =
        scenario("field-downhole-delay", &["sim.duration=20", "sim.window=[0,20]", "sensors.bit_speed.noise_std=0"]);
    let u = 4310.7;
    let mut fine = Simulation::new(&spec, &opts()).unwrap();
    while !fine.done() {
        fine.step(Command::torque(u)).unwrap();
    }
    let tr = fine.trace();
    let w_b_at = |t: f64| {
        let i = tr.t.iter().position(|&x| (x - t).abs() < 1e-9).expect("a row at t");
        tr.w_b[i]
    };
    let mut sim = Simulation::new(&spec, &opts()).unwrap();
    for t in [4.13, 7.5, 9.999, 16.02] {
        let m = sim.advance_to(t, Command::torque(u)).unwrap();
        let k = (t / 0.05 + 1e-9).floor();
        let expect = w_b_at(k * 0.05 - 4.0);
        assert!((m.bit_speed.unwrap() - expect).abs() < 1e-6 * expect.abs().max(1.0), "t = {t}");
    }
}

#[test]
fn the_update_timer_times_every_update_or_none() {
    let spec = scenario("lab-exp-speed12", &["sim.duration=5", "sim.window=[0,5]"]);
    for on in [false, true] {
        let o = LoopOptions { time_updates: on, record_nodes: false };
        let mut sim = Simulation::new(&spec, &o).unwrap();
        let mut ctrl: Box<dyn Controller> = spec.controller.build("x");
        let mut timer = UpdateTimer::new(on, sim.samples());
        sim.run_controller(ctrl.as_mut(), &mut timer).unwrap();
        let out = sim.finish(Some(ctrl.as_ref()), timer);
        assert_eq!(out.diagnostics.updates, 500);
        let n = out.diagnostics.update_times_us.len();
        // On: every update of the batches that were not preempted (all of them when every
        // batch was); off: none.
        assert!(if on { n > 0 && n <= 500 } else { n == 0 }, "on = {on}: {n}");
        assert!(out.diagnostics.update_times_us.iter().all(|&t| t >= 0.0 && t.is_finite()));
    }
}

#[test]
fn a_failed_run_with_out_keeps_its_partial_trace_and_the_failure() {
    let dir = tmpdir("failed-run");
    let out = bin()
        .args(["run", "scenarios/lab-exp-speed12.toml", "--controller", "controllers/pid-stiff.toml"])
        .args(["--set", "controller.bandwidth=500", "--out"])
        .arg(&dir)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("diverged at t = 0.0100 s"), "{stderr}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("lab-exp-speed12__pid-stiff.json")).unwrap()).unwrap();
    assert_eq!(json["status"], "failed");
    assert!(json["reason"].as_str().unwrap().contains("diverged"));
    let csv = std::fs::read_to_string(dir.join("lab-exp-speed12__pid-stiff.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    // The first sample row and the row where the motor torque left the envelope.
    assert_eq!(rows.len(), 2, "{csv}");
    assert!(rows[1].starts_with("0.01,"));
    assert!(stderr.contains("wrote") && stderr.contains("lab-exp-speed12__pid-stiff.csv"));
}

#[test]
fn rows_beyond_the_reserved_room_keep_every_earlier_row() {
    // The loop reserves room for n + 66 rows (n samples) in every column and writes rows
    // by index into it, growing all columns together when the events exceed the room.
    // 1,000 s of Fig. 3 (2) has ~2 events per 10 s, so its rows pass 10,066 and the
    // columns grow near the end. Every sample row must still hold what the solver said
    // at that instant (`truth`, read from the solver, not from the trace), bit for bit.
    let spec = scenario("paper-fig3-u7.4", &["sim.duration=1000", "sim.window=[0,50]"]);
    let mut sim = Simulation::new(&spec, &opts()).unwrap();
    let mut truths = vec![sim.truth()];
    while !sim.done() {
        sim.step(Command::torque(7.4)).unwrap();
        truths.push(sim.truth());
    }
    let tr = sim.finish(None, UpdateTimer::new(false, 0)).trace;
    let n = tr.len();
    assert!(n > 10_066, "{n} rows: the room was not exceeded");
    let lens = [tr.phi_r.len(), tr.w_b.len(), tr.u.len(), tr.t_m.len(), tr.wob.len(), tr.e_stored.len()];
    assert!(lens.iter().all(|&l| l == n) && tr.mode_b.len() == n && tr.is_event.len() == n);
    let samples: Vec<usize> = (0..n).filter(|&i| !tr.is_event[i]).collect();
    assert_eq!(samples.len(), truths.len());
    for (&i, x) in samples.iter().zip(&truths) {
        let row = (tr.t[i], tr.phi_r[i], tr.w_r[i], tr.phi_b[i], tr.w_b[i], tr.string_torque[i]);
        assert_eq!(row, (x.t, x.phi_r, x.w_r, x.phi_b, x.w_b, x.string_torque), "row {i}");
    }
    assert!(samples[..samples.len() - 1].iter().all(|&i| tr.u[i] == 7.4 && tr.t_m[i] == 7.4));
}
