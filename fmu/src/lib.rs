//! The FMI 2.0 co-simulation C ABI of the stickslip plant, written by hand (the types
//! of `fmi2FunctionTypes.h` / `fmi2TypesPlatform.h`, standard 32-bit `int` booleans
//! and statuses, 64-bit doubles). Each function checks its pointers, runs the call on
//! [`stickslip::fmu::Instance`] inside `catch_unwind` (a panic never crosses the FFI
//! boundary: it becomes `fmi2Fatal` with a logged message), and logs every error
//! through the importer's logger with the instance name and a message naming the
//! variable or argument.
//!
//! Memory: the instance is a Rust `Box` (the importer's allocateMemory/freeMemory are
//! not used: `canNotUseMemoryManagementFunctions = true`). Threads: one instance must
//! not be called from two threads at once (FMI 2.0 rule); instances are independent.

#![allow(non_snake_case, clippy::missing_safety_doc)]

use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use stickslip::fmu::{resource_dir, stepper, FmuError, FmuStatus, Instance};

type Fmi2Status = c_int;
const OK: Fmi2Status = 0;
const WARNING: Fmi2Status = 1;
const DISCARD: Fmi2Status = 2;
const ERROR: Fmi2Status = 3;
const FATAL: Fmi2Status = 4;
const _: Fmi2Status = WARNING;

/// `fmi2CoSimulation` of `fmi2Type`.
const CO_SIMULATION: c_int = 1;

/// `fmi2CallbackLogger`: printf-style, variadic.
type Logger = unsafe extern "C" fn(*mut c_void, *const c_char, Fmi2Status, *const c_char, *const c_char, ...);

/// `fmi2CallbackFunctions`.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct CallbackFunctions {
    logger: Option<Logger>,
    allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: Option<unsafe extern "C" fn(*mut c_void, Fmi2Status)>,
    component_environment: *mut c_void,
}

/// What `fmi2Component` points to.
struct Component {
    instance: Instance,
    name: CString,
    callbacks: CallbackFunctions,
    debug_logging: bool,
}

/// Logs `msg` through the importer's logger (if any). '%' is doubled: the message is a
/// printf format string to C loggers.
fn log_to(cb: &CallbackFunctions, name: &CStr, status: Fmi2Status, category: &CStr, msg: &str) {
    let Some(logger) = cb.logger else { return };
    let text = CString::new(msg.replace('%', "%%").replace('\0', " ")).unwrap_or_default();
    // SAFETY: the importer's logger, called with valid NUL-terminated strings that live
    // for the call, as fmi2CallbackLogger requires.
    unsafe { logger(cb.component_environment, name.as_ptr(), status, category.as_ptr(), text.as_ptr()) };
}

impl Component {
    fn log_error(&self, e: &FmuError) -> Fmi2Status {
        let status = match e.status {
            FmuStatus::Error => ERROR,
            FmuStatus::Fatal => FATAL,
        };
        log_to(&self.callbacks, &self.name, status, c"logStatusError", &e.message);
        status
    }

    fn log_info(&self, msg: &str) {
        if self.debug_logging {
            log_to(&self.callbacks, &self.name, OK, c"logAll", msg);
        }
    }

    /// Runs `f`, logging and mapping its error, and turning a panic into fmi2Fatal.
    fn call(&mut self, what: &str, f: impl FnOnce(&mut Instance) -> Result<(), FmuError>) -> Fmi2Status {
        match catch_unwind(AssertUnwindSafe(|| f(&mut self.instance))) {
            Ok(Ok(())) => OK,
            Ok(Err(e)) => self.log_error(&e),
            Err(p) => self.log_error(&FmuError { status: FmuStatus::Fatal, message: panic_message(what, &p) }),
        }
    }
}

fn panic_message(what: &str, p: &Box<dyn std::any::Any + Send>) -> String {
    let m = p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned());
    format!("{what}: internal error (a bug in stickslip, please report it): {}", m.unwrap_or_default())
}

/// The component behind `c`, or None for a null pointer.
unsafe fn component<'a>(c: *mut c_void) -> Option<&'a mut Component> {
    // SAFETY: a non-null fmi2Component is a pointer returned by fmi2Instantiate and not
    // yet freed (the importer's obligation).
    unsafe { (c as *mut Component).as_mut() }
}

/// Runs a call on the component `c` (fmi2Error for a null component).
unsafe fn with(c: *mut c_void, what: &str, f: impl FnOnce(&mut Instance) -> Result<(), FmuError>) -> Fmi2Status {
    match unsafe { component(c) } {
        Some(comp) => comp.call(what, f),
        None => ERROR,
    }
}

/// The `n` elements at `p` (an empty slice for n = 0; None for a null p with n > 0).
unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: the importer passes arrays of nvr elements (FMI 2.0 calling convention).
        Some(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: as in `slice`, for the output array.
        Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

fn null(what: &str) -> FmuError {
    FmuError { status: FmuStatus::Error, message: format!("{what}: a null array pointer with nvr > 0") }
}

unsafe fn cstr<'a>(p: *const c_char) -> Option<&'a str> {
    if p.is_null() {
        None
    } else {
        // SAFETY: the importer passes NUL-terminated strings.
        unsafe { CStr::from_ptr(p) }.to_str().ok()
    }
}

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    fmu_guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: c_int,
    logging_on: c_int,
) -> *mut c_void {
    // SAFETY: the importer passes a valid callback struct (or null); it is copied.
    let callbacks = match unsafe { functions.as_ref() } {
        Some(f) => *f,
        None => return std::ptr::null_mut(),
    };
    let name_str = unsafe { cstr(instance_name) }.unwrap_or("stickslip").to_string();
    let name = CString::new(name_str).unwrap_or_default();
    let fail = |msg: String| {
        log_to(&callbacks, &name, ERROR, c"logStatusError", &format!("fmi2Instantiate: {msg}"));
        std::ptr::null_mut()
    };
    let result = catch_unwind(AssertUnwindSafe(|| {
        if fmu_type != CO_SIMULATION {
            return Err(format!(
                "fmuType = {fmu_type}: this FMU is co-simulation only (fmi2CoSimulation = 1), not model exchange"
            ));
        }
        let guid = unsafe { cstr(fmu_guid) }.ok_or("fmuGUID: a null or non-UTF-8 string")?;
        let uri = unsafe { cstr(resource_location) }.ok_or("fmuResourceLocation: a null or non-UTF-8 string")?;
        let dir = resource_dir(uri)
            .ok_or_else(|| format!("fmuResourceLocation = {uri}: not a file: URI of the unzipped resources/"))?;
        Instance::from_resources(&dir, guid, stepper::stepper).map_err(|e| e.message)
    }));
    match result {
        Ok(Ok(instance)) => {
            let comp = Box::new(Component { instance, name, callbacks, debug_logging: logging_on != 0 });
            comp.log_info("instantiated");
            Box::into_raw(comp) as *mut c_void
        }
        Ok(Err(msg)) => fail(msg),
        Err(p) => fail(panic_message("fmi2Instantiate", &p)),
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    if !c.is_null() {
        // SAFETY: c came from Box::into_raw in fmi2Instantiate and is freed once.
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(c as *mut Component) })));
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: *mut c_void,
    logging_on: c_int,
    _n: usize,
    _categories: *const *const c_char,
) -> Fmi2Status {
    match unsafe { component(c) } {
        Some(comp) => {
            comp.debug_logging = logging_on != 0;
            OK
        }
        None => ERROR,
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: *mut c_void,
    _tolerance_defined: c_int,
    _tolerance: f64,
    start_time: f64,
    stop_time_defined: c_int,
    stop_time: f64,
) -> Fmi2Status {
    // The tolerance is the scenario's (sim.rtol, sim.atol): one FMU is one well, and the
    // importer's tolerance does not change the plant's exact event solver.
    unsafe {
        with(c, "fmi2SetupExperiment", |i| {
            i.setup_experiment(start_time, (stop_time_defined != 0).then_some(stop_time))
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: *mut c_void) -> Fmi2Status {
    unsafe { with(c, "fmi2EnterInitializationMode", |i| i.enter_initialization()) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: *mut c_void) -> Fmi2Status {
    unsafe { with(c, "fmi2ExitInitializationMode", |i| i.exit_initialization()) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: *mut c_void) -> Fmi2Status {
    unsafe { with(c, "fmi2Terminate", |i| i.terminate()) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: *mut c_void) -> Fmi2Status {
    unsafe {
        with(c, "fmi2Reset", |i| {
            i.reset();
            Ok(())
        })
    }
}

/// An array getter: `out[j] = get(vr[j])` for the `n` value references (a null array
/// with n > 0 is an error naming the call).
unsafe fn get_each<T>(
    c: *mut c_void,
    call: &str,
    (vr, n, out): (*const c_uint, usize, *mut T),
    get: impl Fn(&mut Instance, c_uint) -> Result<T, FmuError>,
) -> Fmi2Status {
    unsafe {
        with(c, call, |i| {
            let (vr, out) = (slice(vr, n).ok_or_else(|| null(call))?, slice_mut(out, n).ok_or_else(|| null(call))?);
            for (r, o) in vr.iter().zip(out) {
                *o = get(i, *r)?;
            }
            Ok(())
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(c: *mut c_void, vr: *const c_uint, n: usize, value: *mut f64) -> Fmi2Status {
    unsafe { get_each(c, "fmi2GetReal", (vr, n, value), |i, r| i.get_real(r)) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(c: *mut c_void, vr: *const c_uint, n: usize, value: *mut c_int) -> Fmi2Status {
    unsafe { get_each(c, "fmi2GetInteger", (vr, n, value), |i, r| i.get_integer(r)) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(c: *mut c_void, vr: *const c_uint, n: usize, value: *const f64) -> Fmi2Status {
    unsafe {
        with(c, "fmi2SetReal", |i| {
            let (vr, v) =
                (slice(vr, n).ok_or_else(|| null("fmi2SetReal"))?, slice(value, n).ok_or_else(|| null("fmi2SetReal"))?);
            for (r, x) in vr.iter().zip(v) {
                i.set_real(*r, *x)?;
            }
            Ok(())
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    _value: *const c_int,
) -> Fmi2Status {
    unsafe {
        with(c, "fmi2SetInteger", |i| {
            for r in slice(vr, n).ok_or_else(|| null("fmi2SetInteger"))? {
                i.set_integer(*r)?;
            }
            Ok(())
        })
    }
}

/// The FMU has no Boolean or String variables: any value reference is an error.
fn no_such(call: &str, ty: &str, vr: &[c_uint]) -> Result<(), FmuError> {
    match vr.first() {
        None => Ok(()),
        Some(r) => Err(FmuError {
            status: FmuStatus::Error,
            message: format!("{call}: valueReference {r}: this FMU has no {ty} variables"),
        }),
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(c: *mut c_void, vr: *const c_uint, n: usize, _v: *mut c_int) -> Fmi2Status {
    unsafe { with(c, "fmi2GetBoolean", |_| no_such("fmi2GetBoolean", "Boolean", slice(vr, n).unwrap_or(&[0]))) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(c: *mut c_void, vr: *const c_uint, n: usize, _v: *const c_int) -> Fmi2Status {
    unsafe { with(c, "fmi2SetBoolean", |_| no_such("fmi2SetBoolean", "Boolean", slice(vr, n).unwrap_or(&[0]))) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    _v: *mut *const c_char,
) -> Fmi2Status {
    unsafe { with(c, "fmi2GetString", |_| no_such("fmi2GetString", "String", slice(vr, n).unwrap_or(&[0]))) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    _v: *const *const c_char,
) -> Fmi2Status {
    unsafe { with(c, "fmi2SetString", |_| no_such("fmi2SetString", "String", slice(vr, n).unwrap_or(&[0]))) }
}

/// The capabilities this FMU declares false: an error naming the flag.
unsafe fn unsupported(c: *mut c_void, call: &str, flag: &str) -> Fmi2Status {
    unsafe {
        with(c, call, |_| {
            Err(FmuError { status: FmuStatus::Error, message: format!("{call}: not supported ({flag} = false)") })
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: *mut c_void, _s: *mut *mut c_void) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2GetFMUstate", "canGetAndSetFMUstate") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: *mut c_void, _s: *mut c_void) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2SetFMUstate", "canGetAndSetFMUstate") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: *mut c_void, _s: *mut *mut c_void) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2FreeFMUstate", "canGetAndSetFMUstate") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(c: *mut c_void, _s: *mut c_void, _n: *mut usize) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2SerializedFMUstateSize", "canSerializeFMUstate") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(c: *mut c_void, _s: *mut c_void, _b: *mut u8, _n: usize) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2SerializeFMUstate", "canSerializeFMUstate") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: *mut c_void,
    _b: *const u8,
    _n: usize,
    _s: *mut *mut c_void,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2DeSerializeFMUstate", "canSerializeFMUstate") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: *mut c_void,
    _u: *const c_uint,
    _nu: usize,
    _z: *const c_uint,
    _nz: usize,
    _dv: *const f64,
    _dz: *mut f64,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: *mut c_void,
    _vr: *const c_uint,
    _n: usize,
    _order: *const c_int,
    _v: *const f64,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2SetRealInputDerivatives", "canInterpolateInputs") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: *mut c_void,
    _vr: *const c_uint,
    _n: usize,
    _order: *const c_int,
    _v: *mut f64,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder > 0") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(c: *mut c_void, t: f64, h: f64, _no_set_prior: c_int) -> Fmi2Status {
    unsafe { with(c, "fmi2DoStep", |i| i.do_step(t, h)) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: *mut c_void) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2CancelStep", "canRunAsynchronuously") }
}

/// `fmi2StatusKind`: fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated.
const LAST_SUCCESSFUL_TIME: c_int = 2;
const TERMINATED: c_int = 3;

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(_c: *mut c_void, _kind: c_int, _v: *mut c_int) -> Fmi2Status {
    DISCARD // steps are synchronous: no pending status to report
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(c: *mut c_void, kind: c_int, v: *mut f64) -> Fmi2Status {
    match (unsafe { component(c) }, kind, unsafe { v.as_mut() }) {
        (Some(comp), LAST_SUCCESSFUL_TIME, Some(out)) => {
            *out = comp.instance.time();
            OK
        }
        (Some(_), _, _) => DISCARD,
        (None, _, _) => ERROR,
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(_c: *mut c_void, _kind: c_int, _v: *mut c_int) -> Fmi2Status {
    DISCARD
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(c: *mut c_void, kind: c_int, v: *mut c_int) -> Fmi2Status {
    match (unsafe { component(c) }, kind, unsafe { v.as_mut() }) {
        (Some(_), TERMINATED, Some(out)) => {
            *out = 0; // the plant never asks to stop the simulation
            OK
        }
        (Some(_), _, _) => DISCARD,
        (None, _, _) => ERROR,
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(_c: *mut c_void, _kind: c_int, _v: *mut *const c_char) -> Fmi2Status {
    DISCARD
}
