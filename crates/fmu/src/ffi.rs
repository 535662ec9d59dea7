//! The FMI 2.0 C functions (co-simulation): each checks its pointers, calls [`Unit`] inside
//! `catch_unwind` (no panic crosses the C boundary: one is fmi2Fatal), and reports what went
//! wrong through the master's logger. The one module of the crate with unsafe code.
#![allow(unsafe_code, non_snake_case)]

use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use crate::unit::{FmuError, Level, Snapshot, Unit};

/// fmi2Status.
type Status = c_int;
const OK: Status = 0;
const WARNING: Status = 1;
const DISCARD: Status = 2;
const ERROR: Status = 3;
const FATAL: Status = 4;

/// fmi2Boolean.
type Boolean = c_int;

/// fmi2CallbackLogger (variadic: the message is a printf format).
type Logger = unsafe extern "C" fn(
    env: *mut c_void,
    instance: *const c_char,
    status: Status,
    category: *const c_char,
    message: *const c_char,
    ...
);

/// fmi2CallbackFunctions.
#[repr(C)]
pub struct CallbackFunctions {
    logger: Option<Logger>,
    allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: Option<unsafe extern "C" fn(*mut c_void, Status)>,
    environment: *mut c_void,
}

/// An instance as the master holds it.
struct Component {
    name: CString,
    logger: Option<Logger>,
    environment: *mut c_void,
    logging_on: bool,
    unit: Unit,
    /// What the last fmi2GetString handed out (valid until the next call).
    strings: Vec<CString>,
}

impl Component {
    fn log(&self, status: Status, category: &str, message: &str) {
        if status == OK && !self.logging_on {
            return;
        }
        log_to(
            self.logger,
            self.environment,
            &self.name,
            status,
            category,
            message,
        );
    }

    fn flush_log(&mut self) {
        for (level, m) in self.unit.take_log() {
            let status = match level {
                Level::Info => OK,
                Level::Warning => WARNING,
            };
            self.log(status, "logEvents", &m);
        }
    }
}

fn c_string(s: &str) -> CString {
    CString::new(s.replace('\0', " ")).unwrap_or_default()
}

fn log_to(
    logger: Option<Logger>,
    env: *mut c_void,
    name: &CStr,
    status: Status,
    category: &str,
    message: &str,
) {
    let Some(logger) = logger else {
        return;
    };
    let category = c_string(category);
    let message = c_string(message);
    // SAFETY: the master gave this logger for this environment; the format is "%s" with one
    // NUL-terminated string, so no text of ours is read as a format.
    unsafe {
        logger(
            env,
            name.as_ptr(),
            status,
            category.as_ptr(),
            c"%s".as_ptr(),
            message.as_ptr(),
        );
    }
}

/// Run `f` on the component `c` points to: fmi2Error with the error logged, fmi2Fatal on a
/// null pointer or a panic.
fn with(
    c: *mut c_void,
    call: &str,
    f: impl FnOnce(&mut Component) -> Result<(), FmuError>,
) -> Status {
    if c.is_null() {
        return FATAL;
    }
    // SAFETY: a non-null fmi2Component is one fmi2Instantiate returned and fmi2FreeInstance
    // has not freed (the FMI contract); the master calls one instance from one thread at a time.
    let comp = unsafe { &mut *c.cast::<Component>() };
    match catch_unwind(AssertUnwindSafe(|| {
        let r = f(comp);
        comp.flush_log();
        r
    })) {
        Ok(Ok(())) => OK,
        Ok(Err(e)) => {
            comp.log(ERROR, "logStatusError", &format!("{call}: {e}"));
            ERROR
        }
        Err(_) => {
            comp.log(
                FATAL,
                "logStatusError",
                &format!("{call}: internal error (a panic)"),
            );
            FATAL
        }
    }
}

/// `n` values at `ptr`, or an error naming the argument when it is null.
///
/// # Safety
/// `ptr` must point to `n` values (or be null).
unsafe fn slice<'a, T>(ptr: *const T, n: usize, what: &str) -> Result<&'a [T], FmuError> {
    if n == 0 {
        return Ok(&[]);
    }
    if ptr.is_null() {
        return Err(FmuError::Variable(format!(
            "{what} is NULL with {n} values"
        )));
    }
    // SAFETY: the caller's contract.
    Ok(unsafe { std::slice::from_raw_parts(ptr, n) })
}

/// `n` values to write at `ptr`.
///
/// # Safety
/// `ptr` must point to room for `n` values (or be null).
unsafe fn slice_mut<'a, T>(ptr: *mut T, n: usize, what: &str) -> Result<&'a mut [T], FmuError> {
    if n == 0 {
        return Ok(&mut []);
    }
    if ptr.is_null() {
        return Err(FmuError::Variable(format!(
            "{what} is NULL with {n} values"
        )));
    }
    // SAFETY: the caller's contract.
    Ok(unsafe { std::slice::from_raw_parts_mut(ptr, n) })
}

/// A C string argument.
///
/// # Safety
/// `p` must be null or NUL-terminated.
unsafe fn text<'a>(p: *const c_char, what: &str) -> Result<&'a str, FmuError> {
    if p.is_null() {
        return Err(FmuError::Value(format!("{what} is NULL")));
    }
    // SAFETY: the caller's contract.
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .map_err(|e| FmuError::Value(format!("{what} is not UTF-8: {e}")))
}

/// The directory of an `fmuResourceLocation` URI (`file:///dir`, `file:/dir`,
/// `file://localhost/dir`, percent-encoded).
pub fn resource_dir(uri: &str) -> Result<PathBuf, FmuError> {
    url::Url::parse(uri)
        .ok()
        .filter(|u| u.scheme() == "file")
        .and_then(|u| u.to_file_path().ok())
        .ok_or_else(|| {
            FmuError::Instantiate(format!(
                "fmuResourceLocation {uri:?}: not a file URI of this machine"
            ))
        })
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// # Safety
/// FMI 2.0: `c` from fmi2Instantiate; `categories` holds `n` strings.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: *mut c_void,
    logging_on: Boolean,
    _n: usize,
    _categories: *const *const c_char,
) -> Status {
    with(c, "fmi2SetDebugLogging", |comp| {
        comp.logging_on = logging_on != 0;
        Ok(())
    })
}

/// # Safety
/// FMI 2.0: NUL-terminated strings; `functions` points to the callbacks (or is null).
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: Boolean,
    logging_on: Boolean,
) -> *mut c_void {
    let made = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: the FMI contract for the callbacks.
        let (logger, env) = match unsafe { functions.as_ref() } {
            Some(f) => (f.logger, f.environment),
            None => (None, std::ptr::null_mut()),
        };
        // SAFETY: NUL-terminated or null.
        let name = unsafe { text(instance_name, "instanceName") }.unwrap_or("wmra");
        let name = c_string(name);
        let fail = |e: FmuError| {
            log_to(
                logger,
                env,
                &name,
                ERROR,
                "logStatusError",
                &format!("fmi2Instantiate: {e}"),
            );
            std::ptr::null_mut()
        };
        if fmu_type != 1 {
            return fail(FmuError::Instantiate(format!(
                "fmuType = {fmu_type}: these FMUs are for co-simulation (fmi2CoSimulation = 1) only"
            )));
        }
        let unit = (|| {
            // SAFETY: NUL-terminated or null.
            let guid = unsafe { text(guid, "fmuGUID") }?;
            // SAFETY: NUL-terminated or null.
            let uri = unsafe { text(resource_location, "fmuResourceLocation") }?;
            Unit::instantiate(guid, &resource_dir(uri)?)
        })();
        match unit {
            Ok(unit) => Box::into_raw(Box::new(Component {
                name,
                logger,
                environment: env,
                logging_on: logging_on != 0,
                unit,
                strings: Vec::new(),
            }))
            .cast::<c_void>(),
            Err(e) => fail(e),
        }
    }));
    made.unwrap_or(std::ptr::null_mut())
}

/// # Safety
/// FMI 2.0: `c` from fmi2Instantiate, not used after.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    if c.is_null() {
        return;
    }
    // SAFETY: the Box fmi2Instantiate made, freed once (the FMI contract).
    let comp = unsafe { Box::from_raw(c.cast::<Component>()) };
    let _ = catch_unwind(AssertUnwindSafe(move || drop(comp)));
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: *mut c_void,
    _tolerance_defined: Boolean,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: Boolean,
    _stop_time: f64,
) -> Status {
    with(c, "fmi2SetupExperiment", |comp| {
        comp.unit.setup_experiment(start_time)
    })
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: *mut c_void) -> Status {
    with(c, "fmi2EnterInitializationMode", |comp| {
        comp.unit.enter_initialization()
    })
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: *mut c_void) -> Status {
    with(c, "fmi2ExitInitializationMode", |comp| {
        comp.unit.exit_initialization()
    })
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: *mut c_void) -> Status {
    with(c, "fmi2Terminate", |comp| comp.unit.terminate())
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: *mut c_void) -> Status {
    with(c, "fmi2Reset", |comp| {
        comp.unit.reset();
        Ok(())
    })
}

macro_rules! getter {
    ($name:ident, $t:ty, $call:literal, |$u:ident, $vr:ident| $get:expr) => {
        /// # Safety
        /// FMI 2.0: `vr` and `value` hold `n` entries.
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            c: *mut c_void,
            vr: *const c_uint,
            n: usize,
            value: *mut $t,
        ) -> Status {
            with(c, $call, |comp| {
                // SAFETY: the FMI contract.
                let vrs = unsafe { slice(vr, n, "vr") }?;
                // SAFETY: the FMI contract.
                let out = unsafe { slice_mut(value, n, "value") }?;
                for (o, &$vr) in out.iter_mut().zip(vrs) {
                    let $u = &mut comp.unit;
                    *o = $get;
                }
                Ok(())
            })
        }
    };
}

getter!(fmi2GetReal, f64, "fmi2GetReal", |u, vr| u.get_real(vr)?);
getter!(fmi2GetInteger, c_int, "fmi2GetInteger", |u, vr| u
    .get_integer(vr)?);
getter!(fmi2GetBoolean, Boolean, "fmi2GetBoolean", |u, vr| {
    Boolean::from(u.get_boolean(vr)?)
});

/// # Safety
/// FMI 2.0: `vr` and `value` hold `n` entries; the strings stay valid until the next call.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    value: *mut *const c_char,
) -> Status {
    with(c, "fmi2GetString", |comp| {
        // SAFETY: the FMI contract.
        let vrs = unsafe { slice(vr, n, "vr") }?;
        // SAFETY: the FMI contract.
        let out = unsafe { slice_mut(value, n, "value") }?;
        comp.strings.clear();
        for &r in vrs {
            let s = c_string(comp.unit.get_string(r)?);
            comp.strings.push(s);
        }
        for (o, s) in out.iter_mut().zip(&comp.strings) {
            *o = s.as_ptr();
        }
        Ok(())
    })
}

macro_rules! setter {
    ($name:ident, $t:ty, $call:literal, |$u:ident, $vr:ident, $x:ident| $set:expr) => {
        /// # Safety
        /// FMI 2.0: `vr` and `value` hold `n` entries.
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            c: *mut c_void,
            vr: *const c_uint,
            n: usize,
            value: *const $t,
        ) -> Status {
            with(c, $call, |comp| {
                // SAFETY: the FMI contract.
                let vrs = unsafe { slice(vr, n, "vr") }?;
                // SAFETY: the FMI contract.
                let values = unsafe { slice(value, n, "value") }?;
                for (&$vr, &$x) in vrs.iter().zip(values) {
                    let $u = &mut comp.unit;
                    $set?;
                }
                Ok(())
            })
        }
    };
}

setter!(fmi2SetReal, f64, "fmi2SetReal", |u, vr, x| u
    .set_real(vr, x));
setter!(fmi2SetInteger, c_int, "fmi2SetInteger", |u, vr, x| u
    .set_integer(vr, x));
setter!(fmi2SetBoolean, Boolean, "fmi2SetBoolean", |u, vr, x| u
    .set_boolean(vr, x != 0));

/// # Safety
/// FMI 2.0: `vr` and `value` hold `n` entries, each a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    value: *const *const c_char,
) -> Status {
    with(c, "fmi2SetString", |comp| {
        // SAFETY: the FMI contract.
        let vrs = unsafe { slice(vr, n, "vr") }?;
        // SAFETY: the FMI contract.
        let values = unsafe { slice(value, n, "value") }?;
        for (&r, &p) in vrs.iter().zip(values) {
            // SAFETY: the FMI contract.
            let s = unsafe { text(p, "value") }?;
            comp.unit.set_string(r, s)?;
        }
        Ok(())
    })
}

/// # Safety
/// FMI 2.0: `state` points to null or to a state this instance's fmi2GetFMUstate made.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: *mut c_void, state: *mut *mut c_void) -> Status {
    with(c, "fmi2GetFMUstate", |comp| {
        if state.is_null() {
            return Err(FmuError::State("FMUstate is NULL".into()));
        }
        let snap = comp.unit.snapshot();
        // SAFETY: the FMI contract: *state is null or one of ours.
        let slot = unsafe { &mut *state };
        if slot.is_null() {
            *slot = Box::into_raw(Box::new(snap)).cast::<c_void>();
        } else {
            // SAFETY: one of ours, still alive.
            unsafe { *slot.cast::<Snapshot>() = snap };
        }
        Ok(())
    })
}

/// # Safety
/// FMI 2.0: `state` is one fmi2GetFMUstate made.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: *mut c_void, state: *mut c_void) -> Status {
    with(c, "fmi2SetFMUstate", |comp| {
        if state.is_null() {
            return Err(FmuError::State("FMUstate is NULL".into()));
        }
        // SAFETY: one of ours, still alive.
        let snap = unsafe { &*state.cast::<Snapshot>() };
        comp.unit.restore(snap)
    })
}

/// # Safety
/// FMI 2.0: `state` points to null or to a state fmi2GetFMUstate made.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: *mut c_void, state: *mut *mut c_void) -> Status {
    with(c, "fmi2FreeFMUstate", |_| {
        if state.is_null() {
            return Ok(());
        }
        // SAFETY: the FMI contract.
        let slot = unsafe { &mut *state };
        if !slot.is_null() {
            // SAFETY: the Box fmi2GetFMUstate made, freed once.
            drop(unsafe { Box::from_raw(slot.cast::<Snapshot>()) });
            *slot = std::ptr::null_mut();
        }
        Ok(())
    })
}

fn not_supported(c: *mut c_void, call: &str, why: &str) -> Status {
    with(c, call, |_| Err(FmuError::State(why.to_string())))
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: *mut c_void,
    _state: *mut c_void,
    _size: *mut usize,
) -> Status {
    not_supported(
        c,
        "fmi2SerializedFMUstateSize",
        "canSerializeFMUstate is false: get and set the state in memory",
    )
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: *mut c_void,
    _state: *mut c_void,
    _bytes: *mut c_char,
    _size: usize,
) -> Status {
    not_supported(
        c,
        "fmi2SerializeFMUstate",
        "canSerializeFMUstate is false: get and set the state in memory",
    )
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: *mut c_void,
    _bytes: *const c_char,
    _size: usize,
    _state: *mut *mut c_void,
) -> Status {
    not_supported(
        c,
        "fmi2DeSerializeFMUstate",
        "canSerializeFMUstate is false: get and set the state in memory",
    )
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: *mut c_void,
    _unknown: *const c_uint,
    _n_unknown: usize,
    _known: *const c_uint,
    _n_known: usize,
    _dv_known: *const f64,
    _dv_unknown: *mut f64,
) -> Status {
    not_supported(
        c,
        "fmi2GetDirectionalDerivative",
        "providesDirectionalDerivative is false",
    )
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: *mut c_void,
    _vr: *const c_uint,
    _n: usize,
    _order: *const c_int,
    _value: *const f64,
) -> Status {
    not_supported(
        c,
        "fmi2SetRealInputDerivatives",
        "canInterpolateInputs is false: inputs are held over the step",
    )
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: *mut c_void,
    _vr: *const c_uint,
    _n: usize,
    _order: *const c_int,
    _value: *mut f64,
) -> Status {
    not_supported(
        c,
        "fmi2GetRealOutputDerivatives",
        "maxOutputDerivativeOrder is 0",
    )
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(
    c: *mut c_void,
    t: f64,
    h: f64,
    _no_set_prior: Boolean,
) -> Status {
    with(c, "fmi2DoStep", |comp| comp.unit.do_step(t, h))
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: *mut c_void) -> Status {
    not_supported(
        c,
        "fmi2CancelStep",
        "fmi2DoStep never returns fmi2Pending: there is no step to cancel",
    )
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(c: *mut c_void, _kind: c_int, value: *mut Status) -> Status {
    with(c, "fmi2GetStatus", |_| {
        if !value.is_null() {
            // SAFETY: the FMI contract.
            unsafe { *value = OK };
        }
        Err(FmuError::State(
            "fmi2GetStatus: fmi2DoStep never returns fmi2Pending".into(),
        ))
    })
    .min(DISCARD)
}

/// # Safety
/// FMI 2.0: the time of the last successful step (fmi2LastSuccessfulTime = 2).
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(c: *mut c_void, kind: c_int, value: *mut f64) -> Status {
    with(c, "fmi2GetRealStatus", |comp| {
        if kind != 2 {
            return Err(FmuError::State(format!(
                "fmi2GetRealStatus: status kind {kind}: only fmi2LastSuccessfulTime (2)"
            )));
        }
        if value.is_null() {
            return Err(FmuError::State("value is NULL".into()));
        }
        // SAFETY: the FMI contract.
        unsafe { *value = comp.unit.time() };
        Ok(())
    })
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: *mut c_void,
    _kind: c_int,
    _value: *mut c_int,
) -> Status {
    not_supported(
        c,
        "fmi2GetIntegerStatus",
        "no integer status kind is defined",
    )
    .min(DISCARD)
}

/// # Safety
/// FMI 2.0: fmi2Terminated (3): whether the closed loop's run has ended.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: *mut c_void,
    kind: c_int,
    value: *mut Boolean,
) -> Status {
    with(c, "fmi2GetBooleanStatus", |comp| {
        if kind != 3 {
            return Err(FmuError::State(format!(
                "fmi2GetBooleanStatus: status kind {kind}: only fmi2Terminated (3)"
            )));
        }
        if value.is_null() {
            return Err(FmuError::State("value is NULL".into()));
        }
        let done = comp
            .unit
            .variables()
            .iter()
            .position(|v| v.slot == crate::description::Slot::Done)
            .map(|vr| comp.unit.get_boolean(vr as u32))
            .transpose()?
            .unwrap_or(false);
        // SAFETY: the FMI contract.
        unsafe { *value = Boolean::from(done) };
        Ok(())
    })
}

/// # Safety
/// FMI 2.0.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: *mut c_void,
    _kind: c_int,
    _value: *mut *const c_char,
) -> Status {
    not_supported(c, "fmi2GetStringStatus", "no string status kind is defined").min(DISCARD)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_uris_of_the_masters_are_read() {
        for (uri, dir) in [
            ("file:///tmp/a%20b/resources", "/tmp/a b/resources"),
            ("file:/tmp/x/resources/", "/tmp/x/resources/"),
            ("file://localhost/tmp/x", "/tmp/x"),
        ] {
            assert_eq!(resource_dir(uri).expect(uri), PathBuf::from(dir));
        }
        assert!(resource_dir("http://x/y").is_err());
        assert!(resource_dir("file://host/y").is_err());
    }

    #[test]
    fn a_null_component_is_fatal_not_a_crash() {
        // SAFETY: null is what is tested.
        let s = unsafe { fmi2DoStep(std::ptr::null_mut(), 0.0, 0.001, 0) };
        assert_eq!(s, FATAL);
    }
}
