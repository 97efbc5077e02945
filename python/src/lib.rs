//! Python bindings of stickslip (module `stickslip._stickslip`, wrapped by the Python
//! package `stickslip`): scenarios, runs through the ONE engine with built-in, file or
//! Python controllers, the benchmark matrix, and the engine's steppable simulation
//! (`stickslip.Simulation`, which the Gymnasium environment `stickslip.gym` steps).
//!
//! A Python controller is a Rust [`Controller`] around a Python object: the loop calls
//! `reset(ctx)` once and `update(tick, meas)` once per sample, with the same zero-order
//! hold, sensors, delays, noise and actuator limits as any Rust law. A Python exception
//! never unwinds through Rust: the controller stores it, returns a non-finite command
//! (the loop stops the run with `SimError::BadCommand`) and the stored exception, with
//! its traceback, is raised again from `run`.

use std::cell::RefCell;
use std::path::PathBuf;
use std::sync::Arc;

use numpy::{PyArray1, PyArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString, PyTuple};

use stickslip::control::{
    Command, ControlContext, ControlError, Controller, ControllerFactory, Measurement, NamedSpec, Requirements,
    ScenarioController, Tick,
};
use stickslip::engine::columns::Layout;
use stickslip::engine::{self, Cell, Job, RowView, Simulation, StatusView};
use stickslip::plant::linear::SlipModel;
use stickslip::report::bench::{self, BenchReport, Outcome};
use stickslip::sim::trace::Trace;
use stickslip::sim::LoopOptions;
// The one line to change if the scenario module is renamed.
use stickslip::error::InputError;
use stickslip::input::{self as spec_mod, ScenarioSpec};

create_exception!(
    stickslip,
    SimulationError,
    PyRuntimeError,
    "A run failed: diverged, chattering, a bad command, or a controller design that cannot be built."
);

// ---------------------------------------------------------------------------------
// Python exceptions raised inside a controller, per thread.
//
// The engine runs a job and then `post` on the same thread, so a controller's
// exception is stored here by the controller and taken by whoever ran the job.

struct Stashed {
    err: PyErr,
    /// Where it was raised, e.g. "update() at k = 12, t = 0.12 s".
    context: String,
}

thread_local! {
    static STASH: RefCell<Option<Stashed>> = const { RefCell::new(None) };
}

fn stash(err: PyErr, context: String) {
    STASH.with(|s| {
        let mut s = s.borrow_mut();
        if s.is_none() {
            *s = Some(Stashed { err, context });
        }
    });
}

fn take_stash() -> Option<Stashed> {
    STASH.with(|s| s.borrow_mut().take())
}

fn clear_stash() {
    let _ = take_stash();
}

// ---------------------------------------------------------------------------------
// What a Python controller sees.

/// What the controller is told when it is (re)started (the scenario's nominal plant,
/// the loop's sample time and limits). Units SI: kg·m², N·m/rad, N·m·s/rad, s, rad/s, N.
#[pyclass(frozen, get_all, module = "stickslip", name = "ControlContext")]
#[derive(Clone)]
struct PyContext {
    /// Rotary-table inertia J_r, kg·m².
    j_r: f64,
    /// Bit inertia J_b, kg·m².
    j_b: f64,
    /// String stiffness k, N·m/rad.
    k: f64,
    /// String damping c, N·m·s/rad.
    c: f64,
    /// Rotary viscous damping c_r, N·m·s/rad.
    c_r: f64,
    /// Bit viscous damping c_b, N·m·s/rad.
    c_b: f64,
    /// Motor constant k_m (T_m = k_m u).
    k_m: f64,
    /// Nominal rotary friction (T_s,r, T_c,r), N·m.
    rotary_friction: (f64, f64),
    /// Nominal bit friction (T_s,b, T_c,b) at the initial WOB, N·m.
    bit_friction: (f64, f64),
    /// Nominal bit friction coefficients (mu_s, mu_c) and bit radius R_b, m.
    mu_s: f64,
    mu_c: f64,
    r_b: f64,
    /// Sample time Ts, s.
    sample_time: f64,
    /// Speed reference at start, rad/s (None without one).
    speed_ref: Option<f64>,
    /// WOB at start, N.
    wob: f64,
    /// Actuator range of u.
    u_min: f64,
    u_max: f64,
    /// Rate limit |du/dt|, per second (inf when none).
    du_max: f64,
    /// Delay of the downhole bit-speed sensor, s (None without one).
    bit_speed_delay: Option<f64>,
    /// WOB actuator (time_constant s, rate_limit N/s, min N, max N), None without one.
    wob_actuator: Option<(f64, f64, f64, f64)>,
}

impl From<&ControlContext> for PyContext {
    fn from(c: &ControlContext) -> Self {
        let p = &c.plant;
        PyContext {
            j_r: p.j_r,
            j_b: p.j_b,
            k: p.k,
            c: p.c,
            c_r: p.c_r,
            c_b: p.c_b,
            k_m: p.k_m,
            rotary_friction: c.rotary_friction,
            bit_friction: c.bit_friction,
            mu_s: c.bit_law.mu_s,
            mu_c: c.bit_law.mu_c,
            r_b: c.bit_law.r_b,
            sample_time: c.sample_time,
            speed_ref: c.speed_ref,
            wob: c.wob,
            u_min: c.u_range.0,
            u_max: c.u_range.1,
            du_max: c.du_max,
            bit_speed_delay: c.bit_speed_delay,
            wob_actuator: c.wob_actuator.map(|w| (w.time_constant, w.rate_limit, w.min, w.max)),
        }
    }
}

#[pymethods]
impl PyContext {
    /// Capitalised aliases, as the scenario files spell them.
    #[getter(J_r)]
    fn cap_j_r(&self) -> f64 {
        self.j_r
    }
    #[getter(J_b)]
    fn cap_j_b(&self) -> f64 {
        self.j_b
    }
    /// The actuator range (u_min, u_max).
    #[getter]
    fn u_range(&self) -> (f64, f64) {
        (self.u_min, self.u_max)
    }
    fn __repr__(&self) -> String {
        format!(
            "ControlContext(J_r={}, J_b={}, k={}, c={}, c_r={}, c_b={}, k_m={}, sample_time={}, speed_ref={}, \
             wob={}, u_range=({}, {}), du_max={})",
            self.j_r,
            self.j_b,
            self.k,
            self.c,
            self.c_r,
            self.c_b,
            self.k_m,
            self.sample_time,
            opt(self.speed_ref),
            self.wob,
            self.u_min,
            self.u_max,
            self.du_max
        )
    }
}

/// An optional number as Python writes it.
fn opt(v: Option<f64>) -> String {
    v.map_or_else(|| "None".to_string(), |x| format!("{x:?}"))
}

/// The sample being processed: index k, time t = k·Ts (s), speed reference (rad/s or None).
#[pyclass(frozen, get_all, module = "stickslip", name = "Tick")]
#[derive(Clone, Copy)]
struct PyTick {
    k: u64,
    t: f64,
    speed_ref: Option<f64>,
}

#[pymethods]
impl PyTick {
    fn __repr__(&self) -> String {
        format!("Tick(k={}, t={}, speed_ref={})", self.k, self.t, opt(self.speed_ref))
    }
}

/// What the sensors deliver at a sample (the same fields as the Rust `Measurement`):
/// surface_speed rad/s, surface_angle rad, surface_torque N·m, motor_torque N·m (applied
/// during the last interval), wob N, bit_speed rad/s (None without a downhole sensor).
#[pyclass(frozen, get_all, module = "stickslip", name = "Measurement")]
#[derive(Clone, Copy)]
struct PyMeasurement {
    surface_speed: f64,
    surface_angle: f64,
    surface_torque: f64,
    motor_torque: f64,
    wob: f64,
    bit_speed: Option<f64>,
}

impl From<&Measurement> for PyMeasurement {
    fn from(m: &Measurement) -> Self {
        PyMeasurement {
            surface_speed: m.surface_speed,
            surface_angle: m.surface_angle,
            surface_torque: m.surface_torque,
            motor_torque: m.motor_torque,
            wob: m.wob,
            bit_speed: m.bit_speed,
        }
    }
}

#[pymethods]
impl PyMeasurement {
    fn __repr__(&self) -> String {
        format!(
            "Measurement(surface_speed={}, surface_angle={}, surface_torque={}, motor_torque={}, wob={}, bit_speed={})",
            self.surface_speed,
            self.surface_angle,
            self.surface_torque,
            self.motor_torque,
            self.wob,
            opt(self.bit_speed)
        )
    }
}

// ---------------------------------------------------------------------------------
// A Python controller in the Rust loop.

/// The command a Python `update` returned: a number u, or a pair (u, wob) with wob a
/// number or None.
fn parse_command(r: &Bound<'_, PyAny>) -> PyResult<Command> {
    if let Ok(u) = r.extract::<f64>() {
        return Ok(Command::torque(u));
    }
    if let Ok((u, wob)) = r.extract::<(f64, Option<f64>)>() {
        return Ok(Command { u, wob });
    }
    Err(PyTypeError::new_err(format!(
        "update() must return a number u or a pair (u, wob), got {}",
        r.repr().map(|s| s.to_string()).unwrap_or_else(|_| "?".into())
    )))
}

struct PyController {
    obj: Py<PyAny>,
    update: Option<Py<PyAny>>,
    name: String,
    /// An error raised while building it (deepcopy), reported by `reset`.
    pending: Option<PyErr>,
    failed: bool,
    /// Whether the scenario has a WOB actuator (a (u, wob) command needs one).
    wob_actuator: bool,
}

impl Controller for PyController {
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(&mut self, ctx: &ControlContext) -> Result<(), ControlError> {
        self.failed = false;
        self.wob_actuator = ctx.wob_actuator.is_some();
        let res = Python::with_gil(|py| -> PyResult<()> {
            if let Some(e) = self.pending.take() {
                return Err(e);
            }
            let obj = self.obj.bind(py);
            if obj.hasattr("reset")? {
                obj.call_method1("reset", (PyContext::from(ctx),))?;
            }
            self.update = Some(obj.getattr("update")?.unbind());
            Ok(())
        });
        res.map_err(|e| {
            let msg = format!("Python exception in reset(): {e}");
            stash(e, "reset()".into());
            self.failed = true;
            ControlError::new(self.name.clone(), msg)
        })
    }

    fn update(&mut self, tick: Tick, y: &Measurement) -> Command {
        if self.failed {
            return Command::torque(f64::NAN);
        }
        let Some(update) = &self.update else {
            return Command::torque(f64::NAN);
        };
        let res = Python::with_gil(|py| -> PyResult<Command> {
            let t = PyTick { k: tick.k, t: tick.t, speed_ref: tick.speed_ref };
            let r = update.call1(py, (t, PyMeasurement::from(y)))?;
            let c = parse_command(r.bind(py))?;
            match c.wob {
                Some(w) if !self.wob_actuator => Err(PyValueError::new_err(format!(
                    "update() returned (u, wob) with wob = {w} N, but the scenario has no WOB actuator: \
                     return u alone, or add an [actuators.wob] table to the scenario"
                ))),
                _ => Ok(c),
            }
        });
        match res {
            Ok(c) => c,
            Err(e) => {
                stash(e, format!("update() at k = {}, t = {} s", tick.k, tick.t));
                self.failed = true;
                Command::torque(f64::NAN)
            }
        }
    }
}

/// Builds a [`PyController`] per run. `copy_per_run`: each run gets `copy.deepcopy` of
/// the prototype (the bench runs jobs in parallel: no state is shared between runs).
struct PyFactory {
    proto: Py<PyAny>,
    name: String,
    requires: Requirements,
    copy_per_run: bool,
}

impl PyFactory {
    fn new(obj: &Bound<'_, PyAny>, copy_per_run: bool) -> PyResult<Self> {
        if !obj.hasattr("update")? {
            return Err(PyTypeError::new_err(format!(
                "a controller is a path to a controller file or an object with update(tick, meas) \
                 (and optionally reset(ctx)); got {}",
                obj.repr()?
            )));
        }
        let name = match obj.getattr("name") {
            Ok(n) if n.is_instance_of::<PyString>() => n.extract::<String>()?,
            _ => obj.get_type().name()?.to_string(),
        };
        let mut requires = Requirements::default();
        if let Ok(r) = obj.getattr("requires") {
            if !r.is_none() {
                for item in r.try_iter()? {
                    let s: String = item?.extract()?;
                    match s.as_str() {
                        "bit_speed" => requires.bit_speed = true,
                        "speed_ref" => requires.speed_ref = true,
                        "wob_actuator" => requires.wob_actuator = true,
                        other => {
                            return Err(PyValueError::new_err(format!(
                                "controller `{name}`: requires item `{other}` unknown; allowed: bit_speed, \
                                 speed_ref, wob_actuator"
                            )))
                        }
                    }
                }
            }
        }
        Ok(PyFactory { proto: obj.clone().unbind(), name, requires, copy_per_run })
    }
}

impl ControllerFactory for PyFactory {
    fn name(&self) -> &str {
        &self.name
    }
    fn requires(&self) -> Requirements {
        self.requires
    }
    fn build(&self) -> Box<dyn Controller> {
        Python::with_gil(|py| {
            let (obj, pending) = if self.copy_per_run {
                match py.import("copy").and_then(|m| m.call_method1("deepcopy", (self.proto.bind(py),))) {
                    Ok(o) => (o.unbind(), None),
                    Err(e) => (self.proto.clone_ref(py), Some(e)),
                }
            } else {
                (self.proto.clone_ref(py), None)
            };
            Box::new(PyController {
                obj,
                update: None,
                name: self.name.clone(),
                pending,
                failed: false,
                wob_actuator: false,
            }) as Box<dyn Controller>
        })
    }
}

// ---------------------------------------------------------------------------------
// Scenarios.

/// A validated scenario (a loaded TOML file with its overrides applied).
#[pyclass(frozen, module = "stickslip", name = "Scenario")]
struct PyScenario {
    spec: Arc<ScenarioSpec>,
}

#[pymethods]
impl PyScenario {
    /// Scenario name (`name` key).
    #[getter]
    fn name(&self) -> &str {
        &self.spec.name
    }
    /// The file it was loaded from.
    #[getter]
    fn file(&self) -> &str {
        &self.spec.file
    }
    #[getter]
    fn description(&self) -> &str {
        &self.spec.description
    }
    /// sim.duration, s.
    #[getter]
    fn duration(&self) -> f64 {
        self.spec.sim.duration
    }
    /// sim.sample_time, s.
    #[getter]
    fn sample_time(&self) -> f64 {
        self.spec.sim.sample_time
    }
    /// sim.window (start, end), s.
    #[getter]
    fn window(&self) -> (f64, f64) {
        self.spec.sim.window
    }
    /// operation.speed_ref, rad/s (None without one).
    #[getter]
    fn speed_ref(&self) -> Option<f64> {
        self.spec.operation.speed_ref
    }
    /// operation.wob, N.
    #[getter]
    fn wob(&self) -> f64 {
        self.spec.operation.wob
    }
    /// Actuator range (u_min, u_max).
    #[getter]
    fn u_range(&self) -> (f64, f64) {
        (self.spec.actuator.u_min, self.spec.actuator.u_max)
    }
    /// True when the scenario installs a downhole bit-speed sensor.
    #[getter]
    fn has_bit_speed_sensor(&self) -> bool {
        self.spec.sensors.bit_speed.is_some()
    }
    /// True when the scenario has a WOB actuator.
    #[getter]
    fn has_wob_actuator(&self) -> bool {
        self.spec.wob_actuator.is_some()
    }
    /// The scenario's own controller kind.
    #[getter]
    fn controller_kind(&self) -> &str {
        self.spec.controller.kind()
    }
    /// The context a controller is given on this scenario.
    fn control_context(&self) -> PyContext {
        PyContext::from(&engine::control_context(&self.spec))
    }
    /// The motor input u that holds the slip equilibrium w_r = w_b = `speed` (rad/s;
    /// default the speed reference) on the nominal plant: k_m^-1 [(c_r + c_b) Ω + f_r(Ω)
    /// + f_b(Ω)], the friction laws' slip torques at the initial WOB.
    #[pyo3(signature = (speed=None))]
    fn holding_input(&self, speed: Option<f64>) -> PyResult<f64> {
        let ctx = engine::control_context(&self.spec);
        let omega = speed.or(ctx.speed_ref).ok_or_else(|| {
            PyValueError::new_err(format!(
                "holding_input(speed): {} has no operation.speed_ref: pass speed (rad/s)",
                self.spec.file
            ))
        })?;
        let model = SlipModel::new(&ctx.plant, &ctx.rotary_law, &ctx.bit_law.at_wob(ctx.wob));
        Ok(model.holding_input(omega.abs()))
    }
    fn __repr__(&self) -> String {
        format!("Scenario(name={:?}, file={:?})", self.spec.name, self.spec.file)
    }
}

/// A Python value as a TOML literal (for `--set KEY=VALUE`).
fn toml_value(v: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    use pyo3::types::{PyBool, PyFloat, PyInt};
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract()?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.downcast::<PyDict>() {
        let mut t = toml::map::Map::new();
        for (k, x) in d.iter() {
            let k: String = k.extract()?;
            let val = toml_value(&x, key)?;
            t.insert(k, val);
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: PyResult<Vec<toml::Value>> = v.try_iter()?.map(|x| toml_value(&x?, key)).collect();
        return Ok(toml::Value::Array(items?));
    }
    if let Ok(x) = v.extract::<f64>() {
        return Ok(toml::Value::Float(x)); // numpy scalars and other numbers
    }
    Err(PyTypeError::new_err(format!(
        "override `{key}`: value {} is not a bool, number, string, list or dict",
        v.repr()?
    )))
}

/// Overrides as `KEY=VALUE` strings: a dict {key: value} or a list of "KEY=VALUE".
fn override_strings(overrides: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<String>> {
    let Some(o) = overrides else { return Ok(Vec::new()) };
    if o.is_none() {
        return Ok(Vec::new());
    }
    if let Ok(d) = o.downcast::<PyDict>() {
        let mut out = Vec::with_capacity(d.len());
        for (k, v) in d.iter() {
            let k: String = k.extract()?;
            let lit = toml_value(&v, &k)?;
            out.push(format!("{k}={lit}"));
        }
        return Ok(out);
    }
    o.try_iter()?.map(|x| x?.extract::<String>()).collect()
}

fn input_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// An input error where an override is blamed on the Python argument `arg` (e.g.
/// `load_scenario(overrides)`) instead of the CLI's `--set`.
fn override_error(e: InputError, arg: &str) -> PyErr {
    if e.file == spec_mod::SET_ORIGIN {
        input_error(InputError { file: arg.to_string(), ..e })
    } else {
        input_error(e)
    }
}

/// Loads and validates a scenario file, with `overrides` ({"operation.wob": 90.0} or
/// ["operation.wob=90"]) applied as the CLI's `--set`. Bad input raises ValueError with
/// the CLI's message (file, key, line, rule).
#[pyfunction]
#[pyo3(signature = (path, overrides=None))]
fn load_scenario(path: PathBuf, overrides: Option<&Bound<'_, PyAny>>) -> PyResult<PyScenario> {
    let sets = override_strings(overrides)?;
    let spec = ScenarioSpec::load(&path, &sets).map_err(|e| override_error(e, "load_scenario(overrides)"))?;
    Ok(PyScenario { spec: Arc::new(spec) })
}

/// The scenarios built into the package (the registered Gymnasium environments run
/// them without the repository's scenarios/ folder): (name, TOML text).
const BUILTIN_SCENARIOS: [(&str, &str); 2] = [
    ("lab-exp-speed12", include_str!("../../scenarios/lab-exp-speed12.toml")),
    ("field-downhole-delay", include_str!("../../scenarios/field-downhole-delay.toml")),
];

/// A scenario built into the package by name (`builtin_scenarios()` lists them), with
/// `overrides` as for `load_scenario`.
#[pyfunction]
#[pyo3(signature = (name, overrides=None))]
fn builtin_scenario(name: &str, overrides: Option<&Bound<'_, PyAny>>) -> PyResult<PyScenario> {
    let sets = override_strings(overrides)?;
    let (_, text) = BUILTIN_SCENARIOS.iter().find(|(n, _)| *n == name).ok_or_else(|| {
        let known: Vec<&str> = BUILTIN_SCENARIOS.iter().map(|(n, _)| *n).collect();
        PyValueError::new_err(format!("builtin_scenario(name): `{name}` unknown; built in: {}", known.join(", ")))
    })?;
    let file = format!("<builtin>/scenarios/{name}.toml");
    let spec = ScenarioSpec::from_toml_str(text, &file, &sets)
        .map_err(|e| override_error(e, "builtin_scenario(overrides)"))?;
    Ok(PyScenario { spec: Arc::new(spec) })
}

/// The names of the scenarios built into the package.
#[pyfunction]
fn builtin_scenarios() -> Vec<&'static str> {
    BUILTIN_SCENARIOS.iter().map(|(n, _)| *n).collect()
}

// ---------------------------------------------------------------------------------
// Results.

fn cell_into(d: &Bound<'_, PyDict>, key: &str, c: Cell) -> PyResult<()> {
    match c {
        Cell::Null => d.set_item(key, d.py().None()),
        Cell::Bool(b) => d.set_item(key, b),
        Cell::Int(i) => d.set_item(key, i),
        Cell::Num(x) => d.set_item(key, x),
        Cell::Text(s) => d.set_item(key, s),
        Cell::List(l) => d.set_item(key, l),
    }
}

fn row_dict<'py>(py: Python<'py>, layout: &Layout, view: &RowView) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, cell) in layout.header().into_iter().zip(layout.cells(view)) {
        cell_into(&d, name, cell)?;
    }
    Ok(d)
}

fn trace_dict<'py>(py: Python<'py>, tr: &Trace) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let f = |name: &str, v: &Vec<f64>| d.set_item(name, PyArray1::from_slice(py, v));
    f("t", &tr.t)?;
    f("phi_r", &tr.phi_r)?;
    f("w_r", &tr.w_r)?;
    f("phi_b", &tr.phi_b)?;
    f("w_b", &tr.w_b)?;
    f("u", &tr.u)?;
    f("string_torque", &tr.string_torque)?;
    d.set_item("mode_r", PyArray1::from_slice(py, &tr.mode_r))?;
    d.set_item("mode_b", PyArray1::from_slice(py, &tr.mode_b))?;
    f("wob", &tr.wob)?;
    f("e_in", &tr.e_in)?;
    f("e_visc", &tr.e_visc)?;
    f("e_fric", &tr.e_fric)?;
    d.set_item("event", PyArray1::from_slice(py, &tr.is_event))?;
    f("t_m", &tr.t_m)?;
    f("e_stored", &tr.e_stored)?;
    if tr.nodes > 0 {
        // String runs: node speeds w_0..w_N, one row per trace row (the CSV's w_node_j).
        let w = PyArray1::from_slice(py, &tr.w_nodes).reshape([tr.len(), tr.nodes])?;
        d.set_item("w_nodes", w)?;
    }
    Ok(d)
}

/// A finished run: `metrics` (dict, the keys and values of `stickslip run --json`;
/// non-finite numbers stay floats where the JSON has null), `trace` (dict of numpy
/// arrays named as the trace CSV columns: every row, sample and event rows, with
/// `event` True for rows between samples; string runs add `w_nodes`, the node speeds as
/// a (rows, N + 1) array), `summary` (the CLI's text), `warnings`.
#[pyclass(frozen, get_all, module = "stickslip", name = "RunResult")]
struct PyRunResult {
    scenario: String,
    controller: String,
    metrics: Py<PyDict>,
    trace: Py<PyDict>,
    summary: String,
    warnings: Vec<String>,
}

#[pymethods]
impl PyRunResult {
    fn __repr__(&self) -> String {
        format!("RunResult(scenario={:?}, controller={:?})", self.scenario, self.controller)
    }
}

/// Raises a stored controller exception (with a note saying where it was raised).
fn reraise(py: Python<'_>, s: Stashed, scenario: &str) -> PyErr {
    let note = format!("raised by the Python controller in {} of scenario `{scenario}`", s.context);
    let _ = s.err.value(py).call_method1("add_note", (note,)); // Python >= 3.11
    s.err
}

enum Choice {
    Scenario,
    File(PathBuf),
    Object(Arc<PyFactory>),
}

fn controller_choice(c: Option<&Bound<'_, PyAny>>, copy_per_run: bool) -> PyResult<Choice> {
    let Some(c) = c else { return Ok(Choice::Scenario) };
    if c.is_none() {
        return Ok(Choice::Scenario);
    }
    if c.is_instance_of::<PyString>() || c.hasattr("__fspath__")? {
        return Ok(Choice::File(c.extract::<PathBuf>()?));
    }
    Ok(Choice::Object(Arc::new(PyFactory::new(c, copy_per_run)?)))
}

/// Runs a scenario with its own controller (`controller=None`), a controller file (path),
/// or a Python object with `update(tick, meas)` (and optionally `reset(ctx)`, `name`,
/// `requires`). `controller_overrides` (dict or "controller.KEY=VALUE" list) apply to a
/// controller file as the CLI's `--set controller.*`. Raises ValueError on bad input
/// (same messages as the CLI), SimulationError on a failed run, and re-raises an
/// exception of a Python controller with its traceback.
#[pyfunction]
#[pyo3(signature = (scenario, controller=None, controller_overrides=None, time_updates=true))]
fn run(
    py: Python<'_>,
    scenario: &PyScenario,
    controller: Option<&Bound<'_, PyAny>>,
    controller_overrides: Option<&Bound<'_, PyAny>>,
    time_updates: bool,
) -> PyResult<PyRunResult> {
    let spec = scenario.spec.clone();
    let opts = LoopOptions { time_updates, record_nodes: true };
    let choice = controller_choice(controller, false)?;
    let csets = override_strings(controller_overrides)?;
    let (job, python) = match choice {
        Choice::Scenario => (Job::own(spec.clone()), false),
        Choice::File(p) => {
            let (name, cspec) = spec_mod::load_controller_with(&p, &csets)
                .map_err(|e| override_error(e, "run(controller_overrides)"))?;
            (Job::spec(spec.clone(), name, cspec), false)
        }
        Choice::Object(f) => (Job::new(spec.clone(), f), true),
    };
    clear_stash();
    // A Python controller runs with the GIL held on this thread (each call re-enters it
    // cheaply); a Rust one releases it.
    let status = if python { engine::run_one(&job, &opts) } else { py.allow_threads(|| engine::run_one(&job, &opts)) };
    if let Some(s) = take_stash() {
        return Err(reraise(py, s, &spec.name));
    }
    let fin = match status.into_result() {
        Ok(f) => f,
        Err(stickslip::error::Error::Input(e)) => return Err(input_error(e)),
        Err(e) => return Err(SimulationError::new_err(e.to_string())),
    };
    let view = RowView { scenario: &spec.name, controller: &job.label, status: StatusView::Ok(&fin.summary) };
    let layout = Layout::full([view]);
    Ok(PyRunResult {
        scenario: spec.name.clone(),
        controller: job.label.clone(),
        metrics: row_dict(py, &layout, &view)?.unbind(),
        trace: trace_dict(py, &fin.output.trace)?.unbind(),
        summary: fin.summary.to_text(),
        warnings: fin.summary.warnings.clone(),
    })
}

// ---------------------------------------------------------------------------------
// Bench.

fn expand(item: &Bound<'_, PyAny>, what: &str, default: &str) -> PyResult<Vec<PathBuf>> {
    let p: PathBuf = item.extract()?;
    bench::expand_paths(&[p], default, what).map_err(input_error)
}

/// The `jobs` argument: None (one thread per core) or an integer >= 1.
fn jobs_arg(jobs: Option<&Bound<'_, PyAny>>) -> PyResult<Option<usize>> {
    let Some(j) = jobs.filter(|j| !j.is_none()) else { return Ok(None) };
    let bad = || {
        PyValueError::new_err(format!(
            "bench(jobs={}): jobs must be an integer >= 1 (worker threads) or None (one per core)",
            j.repr().map(|r| r.to_string()).unwrap_or_else(|_| "?".into())
        ))
    };
    if j.is_instance_of::<pyo3::types::PyBool>() {
        return Err(bad());
    }
    match j.extract::<i64>() {
        Ok(n) if n >= 1 => Ok(Some(n as usize)),
        _ => Err(bad()),
    }
}

/// Runs every scenario x controller (the baseline = each scenario's own controller
/// first, then the controllers in order) on `jobs` threads and returns the rows as
/// dicts with benchmark.csv's columns, in matrix order. `scenarios`: paths of files or
/// directories, or Scenario objects; `controllers`: paths of files or directories, or
/// Python controller objects (each run gets a deep copy). A failed run is a row with
/// status "failed" and the reason (for a Python exception: where and what).
#[pyfunction]
#[pyo3(signature = (scenarios, controllers, jobs=None))]
fn bench_rows<'py>(
    py: Python<'py>,
    scenarios: &Bound<'py, PyAny>,
    controllers: &Bound<'py, PyAny>,
    jobs: Option<&Bound<'py, PyAny>>,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let jobs = jobs_arg(jobs)?;
    let mut specs: Vec<Arc<ScenarioSpec>> = Vec::new();
    for item in scenarios.try_iter()? {
        let item = item?;
        if let Ok(s) = item.downcast::<PyScenario>() {
            specs.push(s.get().spec.clone());
            continue;
        }
        for f in expand(&item, "scenario", bench::DEFAULT_SCENARIOS)? {
            specs.push(Arc::new(ScenarioSpec::load(&f, &[]).map_err(input_error)?));
        }
    }
    bench::distinct_names(&specs).map_err(input_error)?;
    let mut ctrls: Vec<(String, Arc<dyn ControllerFactory>)> =
        vec![(bench::BASELINE.to_string(), Arc::new(ScenarioController))];
    for item in controllers.try_iter()? {
        let item = item?;
        match controller_choice(Some(&item), true)? {
            Choice::Scenario => {}
            Choice::File(_) => {
                for f in expand(&item, "controller", bench::DEFAULT_CONTROLLERS)? {
                    let (stem, spec) = spec_mod::load_controller(&f).map_err(input_error)?;
                    ctrls.push((stem.clone(), Arc::new(NamedSpec::new(stem, spec))));
                }
            }
            Choice::Object(f) => ctrls.push((f.name.clone(), f)),
        }
    }
    let mut seen = std::collections::HashSet::new();
    for (n, _) in &ctrls {
        if !seen.insert(n.clone()) {
            return Err(PyValueError::new_err(format!(
                "controller name `{n}` is used twice: benchmark rows need distinct controller names \
                 (give a Python controller a `name` attribute)"
            )));
        }
    }
    let inputs = bench::BenchInputs { scenarios: specs, controllers: ctrls };
    // A Python exception of the row just run (stashed on this worker) names the failure.
    let amend = |o: Outcome| match (o, take_stash()) {
        (Outcome::Failed(_), Some(s)) => Outcome::Failed(format!("Python exception in {}: {}", s.context, s.err)),
        (o, _) => o,
    };
    let rows = py.allow_threads(|| bench::matrix_rows(&inputs, jobs, &engine::Silent, false, &amend));
    let rows = rows.map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    let report = BenchReport {
        scenarios: inputs.scenarios.iter().map(|s| s.name.clone()).collect(),
        controllers: inputs.controllers.iter().map(|(n, _)| n.clone()).collect(),
        rows,
        wall_seconds: 0.0,
        jobs: 0,
        files: Vec::new(),
        matched_top: Default::default(),
        reach: Default::default(),
    };
    let layout = bench::layout(&report);
    report.rows.iter().map(|r| row_dict(py, &layout, &r.view())).collect()
}

// ---------------------------------------------------------------------------------
// Step-by-step: the engine's steppable simulation, driven from Python.

/// What `gym_step` returns: (observation, speed reference rad/s, t s, true bit speed rad/s,
/// stuck fraction of the step).
type GymStep<'py> = (Bound<'py, PyArray1<f32>>, f64, f64, f64, f64);

/// The scenario's closed loop without a controller, stepped from Python (and by
/// `stickslip.gym.StickSlipEnv`): `step(u)` or `step((u, wob))` holds the command over
/// one controller sample and returns the measurement at the next sample as a dict;
/// `advance_to(t_end, u)` holds it to any later time. `t`, `done`, `failed`, `metrics()`,
/// `trace`, `truth()` (the true state and modes) and `measurement()`.
#[pyclass(module = "stickslip", name = "Simulation", unsendable)]
struct PySimulation {
    sim: Simulation,
    spec: Arc<ScenarioSpec>,
    /// The error that ended the run, if any.
    error: Option<String>,
    /// Trace rows before the last step's first row (for the stuck time of the step).
    step_rows: usize,
}

/// The command of a `step` argument: a number u or a pair (u, wob) (wob a number or
/// None); a WOB set-point needs a WOB actuator, and every number must be finite.
fn py_command(cmd: &Bound<'_, PyAny>, has_hoist: bool, file: &str) -> PyResult<Command> {
    let c = parse_command(cmd).map_err(|_| {
        PyTypeError::new_err(format!(
            "step(cmd): cmd must be a number u or a pair (u, wob), got {}",
            cmd.repr().map(|s| s.to_string()).unwrap_or_else(|_| "?".into())
        ))
    })?;
    if !c.u.is_finite() {
        return Err(PyValueError::new_err(format!("step(cmd): u = {} is not finite", c.u)));
    }
    match c.wob {
        Some(w) if !has_hoist => Err(PyValueError::new_err(format!(
            "step(cmd): a WOB set-point ({w} N) needs a WOB actuator, and {file} has no [actuators.wob]: \
             pass u alone, or add an [actuators.wob] table to the scenario"
        ))),
        Some(w) if !w.is_finite() => Err(PyValueError::new_err(format!("step(cmd): wob = {w} is not finite"))),
        _ => Ok(c),
    }
}

impl PySimulation {
    fn measurement_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let m = self.sim.measurement();
        let tick = self.sim.tick();
        let d = PyDict::new(py);
        d.set_item("t", tick.t)?;
        d.set_item("k", tick.k)?;
        d.set_item("speed_ref", tick.speed_ref)?;
        d.set_item("surface_speed", m.surface_speed)?;
        d.set_item("surface_angle", m.surface_angle)?;
        d.set_item("surface_torque", m.surface_torque)?;
        d.set_item("motor_torque", m.motor_torque)?;
        d.set_item("wob", m.wob)?;
        d.set_item("bit_speed", m.bit_speed)?;
        Ok(d)
    }

    fn gym_observation(&self, w_scale: f64, t_scale: f64, wob_scale: f64, bound: f64) -> Vec<f32> {
        let m = self.sim.measurement();
        let clip = |x: f64| x.clamp(-bound, bound) as f32;
        let mut v = vec![
            clip(m.surface_speed / w_scale),
            clip(m.surface_torque / t_scale),
            clip(m.motor_torque / t_scale),
            clip(m.wob / wob_scale),
        ];
        if let Some(w) = m.bit_speed {
            v.push(clip(w / w_scale));
        }
        if let Some(r) = self.sim.tick().speed_ref {
            v.push(clip(r / w_scale));
        }
        v
    }

    /// Holds `cmd` (to `t_end`, or for one sample), recording the error that ends a run.
    fn advance(&mut self, cmd: &Bound<'_, PyAny>, t_end: Option<f64>) -> PyResult<()> {
        if let Some(e) = &self.error {
            return Err(SimulationError::new_err(format!("the run has failed: {e}")));
        }
        if self.sim.done() {
            return Err(SimulationError::new_err(format!("the run has ended at t = {} s", self.sim.t())));
        }
        let c = py_command(cmd, self.spec.wob_actuator.is_some(), &self.spec.file)?;
        self.step_rows = self.sim.trace().len();
        let r = match t_end {
            None => self.sim.step(c),
            Some(t) => self.sim.advance_to(t, c),
        };
        r.map(|_| ()).map_err(|e| {
            if let stickslip::error::SimError::BadStep { .. } = e {
                return PyValueError::new_err(format!("advance_to(t_end): {e}"));
            }
            self.error = Some(e.to_string());
            SimulationError::new_err(e.to_string())
        })
    }
}

#[pymethods]
impl PySimulation {
    /// A simulation of `scenario` (a Scenario or a path) at t = 0. `seed` replaces the
    /// scenario's sensor-noise seed.
    #[new]
    #[pyo3(signature = (scenario, seed=None))]
    fn new(scenario: &Bound<'_, PyAny>, seed: Option<u64>) -> PyResult<Self> {
        let spec = match scenario.downcast::<PyScenario>() {
            Ok(s) => s.get().spec.clone(),
            Err(_) => {
                let path: PathBuf = scenario
                    .extract()
                    .map_err(|_| PyTypeError::new_err("Simulation(scenario): scenario must be a Scenario or a path"))?;
                Arc::new(ScenarioSpec::load(&path, &[]).map_err(input_error)?)
            }
        };
        let spec = match seed {
            Some(s) => {
                let mut sp = (*spec).clone();
                sp.sensors.seed = s;
                Arc::new(sp)
            }
            None => spec,
        };
        let opts = LoopOptions { time_updates: false, record_nodes: true };
        let sim = Simulation::new(&spec, &opts).map_err(|e| SimulationError::new_err(e.to_string()))?;
        Ok(PySimulation { sim, spec, error: None, step_rows: 0 })
    }

    /// Holds `cmd` (u, or (u, wob) with a WOB actuator) for one controller sample and
    /// returns the measurement at the next sample: a dict with `t`, `k`, `speed_ref`
    /// and the sensors' `surface_speed, surface_angle, surface_torque, motor_torque,
    /// wob, bit_speed` (None without a downhole sensor). Raises SimulationError when the
    /// run fails (the trace up to the failure stays), ValueError on a bad command.
    fn step<'py>(&mut self, py: Python<'py>, cmd: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        self.advance(cmd, None)?;
        self.measurement_dict(py)
    }

    /// Holds `cmd` from `t` to any `t_end` in (t, duration] (co-simulation): the rate
    /// limit acts over t_end - t, events and schedule steps inside are exact, the delayed
    /// bit-speed channel stays sampled on the scenario's grid. Returns the measurement at
    /// `t_end`.
    fn advance_to<'py>(
        &mut self,
        py: Python<'py>,
        t_end: f64,
        cmd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        self.advance(cmd, Some(t_end))?;
        self.measurement_dict(py)
    }

    /// The measurement at `t` (the dict `step` returns).
    fn measurement<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.measurement_dict(py)
    }

    /// The true plant at `t`: `t, phi_r, w_r, phi_b, w_b` (rad, rad/s), `mode_r, mode_b`
    /// (1 slipping forward, -1 backward, 0 stuck), `string_torque` (N·m), `u` (applied,
    /// after the actuator limits), `wob` (N), and `stuck_time`: how long the bit was stuck
    /// during the last step, s.
    fn truth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let tr = self.sim.truth();
        let d = PyDict::new(py);
        d.set_item("t", tr.t)?;
        d.set_item("phi_r", tr.phi_r)?;
        d.set_item("w_r", tr.w_r)?;
        d.set_item("phi_b", tr.phi_b)?;
        d.set_item("w_b", tr.w_b)?;
        d.set_item("mode_r", tr.mode_r.code())?;
        d.set_item("mode_b", tr.mode_b.code())?;
        d.set_item("string_torque", tr.string_torque)?;
        d.set_item("u", tr.u)?;
        d.set_item("wob", tr.wob)?;
        d.set_item("stuck_time", self.stuck_time())?;
        Ok(d)
    }

    /// How long the bit was stuck during the last step, s (exact: the modes of the trace
    /// rows hold until the next row).
    fn stuck_time(&self) -> f64 {
        let tr = self.sim.trace();
        let end = self.sim.t();
        let rows = self.step_rows.min(tr.len())..tr.len();
        rows.filter(|&i| tr.mode_b[i] == 0).map(|i| tr.t.get(i + 1).copied().unwrap_or(end).min(end) - tr.t[i]).sum()
    }

    /// One step for `stickslip.gym` in one call: holds u for one sample and returns
    /// (observation, speed_ref or NaN, t, true w_b, fraction of the step the bit was
    /// stuck). The observation (float32) is surface speed / `w_scale`, surface torque
    /// and motor torque / `t_scale`, WOB / `wob_scale`, then the bit speed / `w_scale`
    /// where the scenario has a downhole sensor and the speed reference / `w_scale` where
    /// it sets one, each clipped to [-bound, bound].
    #[pyo3(signature = (u, w_scale, t_scale, wob_scale, bound))]
    fn gym_step<'py>(
        &mut self,
        py: Python<'py>,
        u: f64,
        w_scale: f64,
        t_scale: f64,
        wob_scale: f64,
        bound: f64,
    ) -> PyResult<GymStep<'py>> {
        let t0 = self.sim.t();
        self.advance(&u.into_pyobject(py)?.into_any(), None)?;
        let t = self.sim.t();
        let frac = if t > t0 { self.stuck_time() / (t - t0) } else { 0.0 };
        let obs = self.gym_observation(w_scale, t_scale, wob_scale, bound);
        let speed_ref = self.sim.tick().speed_ref.unwrap_or(f64::NAN);
        Ok((PyArray1::from_vec(py, obs), speed_ref, t, self.sim.truth().w_b, frac))
    }

    /// The observation of [`PySimulation::gym_step`] at `t` (for `reset`).
    #[pyo3(signature = (w_scale, t_scale, wob_scale, bound))]
    fn gym_observation_at<'py>(
        &self,
        py: Python<'py>,
        w_scale: f64,
        t_scale: f64,
        wob_scale: f64,
        bound: f64,
    ) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_vec(py, self.gym_observation(w_scale, t_scale, wob_scale, bound))
    }

    /// Time, s.
    #[getter]
    fn t(&self) -> f64 {
        self.sim.t()
    }

    /// Whether the run reached its duration or failed.
    #[getter]
    fn done(&self) -> bool {
        self.sim.done()
    }

    /// The error that ended the run (None while it runs or after a normal end).
    #[getter]
    fn error(&self) -> Option<String> {
        self.error.clone()
    }

    /// The trace so far: the dict of numpy arrays of `RunResult.trace`.
    #[getter]
    fn trace<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        trace_dict(py, self.sim.trace())
    }

    /// The run's metrics over the scenario's window (the keys of `stickslip run --json`,
    /// controller "python"), from the trace so far. Raises ValueError while the window is
    /// not yet simulated.
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let summary = self.sim.summary("python").map_err(input_error)?;
        let view = RowView { scenario: &self.spec.name, controller: "python", status: StatusView::Ok(&summary) };
        row_dict(py, &Layout::full([view]), &view)
    }

    fn __repr__(&self) -> String {
        format!("Simulation(scenario={:?}, t={}, done={})", self.spec.name, self.sim.t(), self.sim.done())
    }
}

// ---------------------------------------------------------------------------------

/// The column names of every result row (run metrics and bench rows) that are timing
/// measurements (they vary run to run).
fn timing_keys() -> Vec<&'static str> {
    engine::columns::timing_names().collect()
}

#[pymodule]
fn _stickslip(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(load_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(bench_rows, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_scenarios, m)?)?;
    m.add_class::<PyScenario>()?;
    m.add_class::<PyRunResult>()?;
    m.add_class::<PyContext>()?;
    m.add_class::<PyTick>()?;
    m.add_class::<PyMeasurement>()?;
    m.add_class::<PySimulation>()?;
    m.add("SimulationError", m.py().get_type::<SimulationError>())?;
    m.add("TIMING_KEYS", timing_keys())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
