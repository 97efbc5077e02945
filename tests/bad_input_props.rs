//! Property tests of the scenario loader on hostile input: random text, random edits of
//! valid text, and random key/value mutations of a valid scenario (deleted keys, changed
//! types, random floats including huge, tiny, negative, nan and inf, unknown keys,
//! random `--set` arguments). The loader never panics, every error names a file, and it
//! returns Ok only for a scenario that passes every validation rule.

mod common;

use proptest::prelude::*;
use stickslip::input::ScenarioSpec;
use toml::{Table, Value};

const FILE: &str = "prop.toml";

/// A valid scenario exercising every table.
const VALID: &str = concat!(
    r#"name = "prop"
description = "every table"
[sim]
duration = 20.0
sample_time = 0.01
window = [5.0, 20.0]
solver = "fixed-step"
step = 0.001
rtol = 1e-9
atol = 1e-11
"#,
    common::lab_plant!(),
    r#"u_min = -20.0
u_max = 20.0
du_max = 100.0
[friction.rotary]
law = "quotient"
T_s = 0.3
T_c = 0.05
gamma = 1.5
D_v = 1e-6
[friction.bit]
law = "exponential"
mu_s = 0.8
mu_c = 0.5
R_b = 0.1
gamma = 0.9
[operation]
wob = 100
speed_ref = 5.0
[[operation.steps]]
at = 5.0
wob = 80.0
[[operation.steps]]
at = 10.0
mu_s = 0.7
mu_c = 0.45
speed_ref = 4.0
[sensors]
bit_speed = { delay = 0.1, noise_std = 0.01 }
surface_speed_noise_std = 0.001
surface_torque_noise_std = 0.01
seed = 7
[actuators.wob]
time_constant = 1.0
rate_limit = 50.0
min = 10.0
max = 200.0
[controller]
kind = "open-loop"
u = 7.4
[initial]
phi_r = 0.0
w_r = 1.0
phi_b = 0.0
w_b = 1.0
"#
);

/// Independent check of what an accepted scenario must satisfy.
fn assert_valid(s: &ScenarioSpec) {
    s.validate().expect("Ok result must pass validate()");
    s.plant.validate().expect("plant");
    s.rotary.validate().expect("rotary friction");
    s.bit.validate().expect("bit friction");
    s.controller.validate().expect("controller");
    let sim = &s.sim;
    assert!(sim.duration.is_finite() && sim.duration > 0.0);
    assert!(sim.sample_time > 0.0 && sim.sample_time <= sim.duration);
    assert!(0.0 <= sim.window.0 && sim.window.0 < sim.window.1 && sim.window.1 <= sim.duration);
    assert!(sim.rtol > 0.0 && sim.rtol <= 1e-2 && sim.atol > 0.0 && sim.atol <= 1e-2);
    if let Some(h) = sim.step {
        assert!(h > 0.0 && h <= sim.sample_time);
    }
    assert!(!s.name.trim().is_empty());
    assert!(s.actuator.u_min < s.actuator.u_max && s.actuator.du_max > 0.0);
    assert!(s.operation.wob.is_finite() && s.operation.wob >= 0.0); // 0 = bit off bottom (issue 18)
    let mut prev = f64::NEG_INFINITY;
    for st in &s.operation.steps {
        assert!(st.at > prev && st.at >= 0.0 && st.at < sim.duration);
        prev = st.at;
        // friction in force after the step is valid
        let b = s.bit_coefficients_at(st.at);
        b.validate().expect("bit friction after a step");
        let p = s.operating_point_at(st.at);
        assert!(p.wob.is_finite() && p.wob >= 0.0);
    }
    assert!(s.initial.iter().all(|x| x.is_finite()));
    if let Some(b) = s.sensors.bit_speed {
        assert!(b.delay >= 0.0 && b.noise_std >= 0.0);
    }
    if let Some(w) = s.wob_actuator {
        assert!(w.time_constant > 0.0 && w.rate_limit > 0.0 && 0.0 < w.min && w.min < w.max);
    }
}

/// Runs the loader and checks the outcome.
fn check(text: &str, sets: &[String]) {
    match ScenarioSpec::from_toml_str(text, FILE, sets) {
        Ok(s) => assert_valid(&s),
        Err(e) => {
            assert!(e.file == FILE || e.file == "--set", "error blames {:?}", e.file);
            let shown = e.to_string();
            assert!(shown.starts_with(&e.file), "{shown}");
            assert!(!e.message.is_empty());
            if let Some(k) = &e.key {
                assert!(shown.contains(k.as_str()), "{shown}");
            }
        }
    }
}

fn base() -> Table {
    VALID.parse::<Table>().unwrap()
}

/// Dotted paths of every value (tables, arrays and leaves) of a table.
fn paths(v: &Value, prefix: &mut Vec<PathSeg>, out: &mut Vec<Vec<PathSeg>>) {
    match v {
        Value::Table(t) => {
            for (k, x) in t {
                prefix.push(PathSeg::Key(k.clone()));
                out.push(prefix.clone());
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                prefix.push(PathSeg::Index(i));
                out.push(prefix.clone());
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

#[derive(Debug, Clone)]
enum PathSeg {
    Key(String),
    Index(usize),
}

fn get_mut<'a>(v: &'a mut Value, path: &[PathSeg]) -> Option<&'a mut Value> {
    let mut cur = v;
    for seg in path {
        cur = match (seg, cur) {
            (PathSeg::Key(k), Value::Table(t)) => t.get_mut(k)?,
            (PathSeg::Index(i), Value::Array(a)) => a.get_mut(*i)?,
            _ => return None,
        };
    }
    Some(cur)
}

fn dotted(path: &[PathSeg]) -> String {
    let mut s = String::new();
    for seg in path {
        match seg {
            PathSeg::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            PathSeg::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

fn float() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<f64>(),
        -1e3..1e3f64,
        0.0..1.0f64,
        -1.0..0.0f64,
        Just(0.0),
        Just(-0.0),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(f64::MIN_POSITIVE),
        Just(1e-300),
        Just(1e300),
    ]
}

fn leaf() -> impl Strategy<Value = Value> {
    prop_oneof![
        4 => float().prop_map(Value::Float),
        2 => any::<i64>().prop_map(Value::Integer),
        1 => (-5i64..200).prop_map(Value::Integer),
        1 => any::<bool>().prop_map(Value::Boolean),
        2 => prop_oneof![
            Just("coulomb".to_string()), Just("quotient".to_string()), Just("exponential".to_string()),
            Just("event".to_string()), Just("fixed-step".to_string()), Just("open-loop".to_string()),
            "\\PC{0,12}",
        ].prop_map(Value::String),
    ]
}

fn value() -> impl Strategy<Value = Value> {
    leaf().prop_recursive(2, 8, 3, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..4).prop_map(Value::Array),
            prop::collection::vec(("[a-z_A-Z]{1,6}", inner), 0..3)
                .prop_map(|kv| Value::Table(kv.into_iter().collect())),
        ]
    })
}

#[derive(Debug, Clone)]
enum Mutation {
    Delete(usize),
    Replace(usize, Value),
    Insert(usize, String, Value),
    ScaleFloat(usize, f64),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        2 => any::<usize>().prop_map(Mutation::Delete),
        4 => (any::<usize>(), value()).prop_map(|(i, v)| Mutation::Replace(i, v)),
        1 => (any::<usize>(), prop_oneof![Just("T_s".to_string()), Just("u".to_string()), Just("wob".to_string()), "[a-zA-Z_]{1,8}"], value())
            .prop_map(|(i, k, v)| Mutation::Insert(i, k, v)),
        3 => (any::<usize>(), prop_oneof![-2.0..2.0f64, Just(0.0), Just(1e12), Just(-1.0), Just(1e-12)]).prop_map(|(i, f)| Mutation::ScaleFloat(i, f)),
    ]
}

fn apply(root: &mut Value, m: &Mutation) {
    let mut all = Vec::new();
    paths(root, &mut Vec::new(), &mut all);
    if all.is_empty() {
        return;
    }
    let pick = |i: usize| all[i % all.len()].clone();
    match m {
        Mutation::Delete(i) => {
            let p = pick(*i);
            let (last, parent) = p.split_last().unwrap();
            if let Some(par) = get_mut(root, parent) {
                match (last, par) {
                    (PathSeg::Key(k), Value::Table(t)) => {
                        t.remove(k);
                    }
                    (PathSeg::Index(i), Value::Array(a)) if *i < a.len() => {
                        a.remove(*i);
                    }
                    _ => {}
                }
            }
        }
        Mutation::Replace(i, v) => {
            if let Some(x) = get_mut(root, &pick(*i)) {
                *x = v.clone();
            }
        }
        Mutation::Insert(i, k, v) => {
            let p = pick(*i);
            let target = match get_mut(root, &p) {
                Some(Value::Table(_)) => p,
                _ => p[..p.len() - 1].to_vec(),
            };
            if let Some(Value::Table(t)) = get_mut(root, &target) {
                t.insert(k.clone(), v.clone());
            }
        }
        Mutation::ScaleFloat(i, f) => {
            if let Some(x) = get_mut(root, &pick(*i)) {
                match x {
                    Value::Float(y) => *y *= f,
                    Value::Integer(n) => *x = Value::Float(*n as f64 * f),
                    _ => {}
                }
            }
        }
    }
}

/// Serialises a (mutated) table back to TOML text; None when toml cannot write it
/// (e.g. a table after a plain value at the top level is fine, but a few shapes are not).
fn to_text(v: &Value) -> Option<String> {
    match v {
        Value::Table(t) => toml::to_string(t).ok(),
        _ => None,
    }
}

/// `--set` arguments: real and unknown keys with random values, and malformed ones.
fn set_arg() -> impl Strategy<Value = String> {
    let keys = prop_oneof![
        Just("plant.J_r"),
        Just("plant.k"),
        Just("plant.c_b"),
        Just("friction.bit.mu_s"),
        Just("friction.bit.mu_c"),
        Just("friction.rotary.T_c"),
        Just("friction.rotary.gamma"),
        Just("operation.wob"),
        Just("operation.steps[1].at"),
        Just("operation.steps.0.wob"),
        Just("operation.steps[5].wob"),
        Just("controller.u"),
        Just("controller.kind"),
        Just("sim.window"),
        Just("sim.solver"),
        Just("sim.step"),
        Just("sim.sample_time"),
        Just("sensors.seed"),
        Just("plant.J_r.x"),
        Just("nope.x"),
        Just("sensors.bit_speed.delay"),
        Just("actuators.wob.min"),
        Just(""),
        Just("a..b"),
        Just("[0]"),
    ];
    let values = prop_oneof![
        float().prop_map(|f| format!("{f}")),
        float().prop_map(|f| format!("{f:e}")),
        any::<i64>().prop_map(|i| i.to_string()),
        Just("[10,20]".to_string()),
        Just("[20,10]".to_string()),
        Just("[1]".to_string()),
        Just("fixed-step".to_string()),
        Just("event".to_string()),
        Just("\"open-loop\"".to_string()),
        Just("nan".to_string()),
        Just("-inf".to_string()),
        Just("{ delay = 1 }".to_string()),
        Just("[1,".to_string()),
        Just("".to_string()),
        "\\PC{0,10}",
    ];
    prop_oneof![
        9 => (keys, values).prop_map(|(k, v)| format!("{k}={v}")),
        1 => "\\PC{0,20}",
    ]
}

#[test]
fn valid_scenario_is_accepted() {
    let s = ScenarioSpec::from_toml_str(VALID, FILE, &[]).unwrap();
    assert_valid(&s);
    assert_eq!(s.operation.steps.len(), 2);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

    #[test]
    fn random_text_never_panics(text in "\\PC{0,300}") {
        check(&text, &[]);
    }

    #[test]
    fn random_toml_like_text_never_panics(
        lines in prop::collection::vec(prop_oneof![
            "\\[[a-z.]{1,12}\\]",
            "\\[\\[operation.steps\\]\\]",
            "[a-zA-Z_]{1,6} = [-0-9.e]{1,8}",
            "(J_r|J_b|k|c|mu_s|mu_c|T_s|T_c|wob|u|kind|law|duration|sample_time|at) = (nan|inf|-inf|0|-1|1e308|\"x\"|true|\\[1, 2\\])",
        ], 0..30)
    ) {
        check(&lines.join("\n"), &[]);
    }

    #[test]
    fn edited_valid_text_never_panics(
        edits in prop::collection::vec((any::<prop::sample::Index>(), 0usize..8, "[ -~\n]{0,6}"), 1..6)
    ) {
        let mut text = VALID.to_string();
        for (at, del, ins) in &edits {
            let i = at.index(text.len() + 1);
            let j = (i + del).min(text.len());
            text.replace_range(i..j, ins);
        }
        check(&text, &[]);
    }

    #[test]
    fn mutated_scenario_is_rejected_or_valid(muts in prop::collection::vec(mutation(), 1..5)) {
        let mut root = Value::Table(base());
        for m in &muts {
            apply(&mut root, m);
        }
        if let Some(text) = to_text(&root) {
            check(&text, &[]);
        }
    }

    #[test]
    fn random_set_arguments_are_rejected_or_valid(sets in prop::collection::vec(set_arg(), 1..4)) {
        check(VALID, &sets);
    }

    #[test]
    fn set_of_a_value_equals_editing_the_file(idx in any::<prop::sample::Index>(), v in leaf()) {
        // Setting a leaf through --set gives the same outcome as writing it in the file.
        let mut all = Vec::new();
        let root = Value::Table(base());
        paths(&root, &mut Vec::new(), &mut all);
        let leaves: Vec<_> = all.into_iter().filter(|p| {
            let mut r = root.clone();
            matches!(get_mut(&mut r, p), Some(Value::Float(_) | Value::Integer(_) | Value::String(_) | Value::Boolean(_)))
        }).collect();
        let p = &leaves[idx.index(leaves.len())];
        let mut edited = root.clone();
        *get_mut(&mut edited, p).unwrap() = v.clone();
        let text = to_text(&edited).unwrap();
        let set = format!("{}={}", dotted(p), v);
        let via_file = ScenarioSpec::from_toml_str(&text, FILE, &[]);
        let via_set = ScenarioSpec::from_toml_str(VALID, FILE, std::slice::from_ref(&set));
        match (via_file, via_set) {
            (Ok(a), Ok(b)) => prop_assert_eq!(a, b, "{}", set),
            (Err(a), Err(b)) => prop_assert_eq!(a.key, b.key, "{}", set),
            (a, b) => {
                // A string that is not a bare word cannot be written unquoted after `=`
                // in the same way; the Display form of a TOML string is quoted, so the
                // outcomes must agree.
                prop_assert!(false, "{}: file {:?} vs --set {:?}", set, a.map(|_| ()), b.map(|_| ()));
            }
        }
    }
}
