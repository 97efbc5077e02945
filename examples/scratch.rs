use stickslip::plant::*;
use stickslip::sim::*;
use stickslip::sim::integrator::Settings;
fn main() {
    let args: Vec<f64> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    let u = args.first().copied().unwrap_or(7.4);
    let tsr = args.get(1).copied().unwrap_or(0.3);
    let tcr = args.get(2).copied().unwrap_or(0.05);
    let p = PlantParams::laboratory();
    let input = HeldInput { t_m: u, rotary: Friction::coulomb(tsr, tcr), bit: Friction::coulomb(8.0, 5.0) };
    let mut s = EventSolver::new(p, Settings::default());
    let t0 = std::time::Instant::now();
    s.reset(0.0, 200.0, [0.0; NY], input);
    let mut n = 0; let mut sticks = vec![]; let mut wmax: f64 = 0.0;
    let mut tk = 0.0;
    for k in 1..=2000 { tk = k as f64 * 0.1;
        loop { match s.advance(tk).unwrap() { Stop::Reached => break, Stop::Event{t, before, after} => { n+=1; if after.b == Mode::Stuck && before.b != Mode::Stuck { sticks.push(t); } } } }
        if tk > 100.0 { wmax = wmax.max(s.state()[3]); }
    }
    let el = t0.elapsed();
    let y = s.state();
    let e = y[4] - Drillstring::stored_energy(&p, &y) - y[5] - y[6];
    println!("u={u} events={n} stats={:?} time={:?} y={:?} wmax(100-200)={wmax} balance_resid={e:e} rel={:e}", s.stats(), el, &y[..4], e / y[4]);
    println!("stick times: {:?}", sticks.iter().map(|t| (t*1000.0).round()/1000.0).collect::<Vec<_>>());
    let _ = tk;
}
