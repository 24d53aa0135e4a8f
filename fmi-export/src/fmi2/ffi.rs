//! The C ABI, generic over the model. Each function checks its raw arguments, turns them into
//! safe Rust values, runs the safe core under `catch_unwind`, and logs whatever went wrong.
//! `export_fmu!` instantiates these for one model as `#[no_mangle]` symbols.
#![allow(non_snake_case, clippy::missing_safety_doc)]

use super::types::*;
use crate::abi::{self, slice, slice_mut, slice_pair, slice_pair_mut, string};
use crate::host::{LogSink, Standard};
use crate::instance::{Fail, Instance, Res};
use crate::model::{FmuModel, Interface};
use crate::state;
use std::ffi::CStr;
use std::os::raw::{c_char, c_int};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// The host's fmi2CallbackLogger: the message travels as the argument of "%s", never as the
/// format string.
struct Fmi2Sink {
    name: std::ffi::CString,
    callbacks: CallbackFunctions,
}

impl LogSink for Fmi2Sink {
    fn emit(&self, status: Status, category: &CStr, message: &CStr) {
        let logger = match self.callbacks.logger {
            Some(logger) => logger,
            None => return,
        };
        // SAFETY: the logger was supplied by the host at instantiation for this purpose; every
        // pointer passed is a valid NUL-terminated string that outlives the call.
        unsafe {
            logger(
                self.callbacks.component_environment,
                self.name.as_ptr(),
                status,
                category.as_ptr(),
                b"%s\0".as_ptr().cast(),
                message.as_ptr(),
            );
        }
    }
}

unsafe fn call<M: FmuModel>(
    c: fmi2Component,
    fname: &str,
    mask: u32,
    f: impl FnOnce(&mut Instance<M>) -> Res,
) -> Status {
    unsafe { abi::call::<M>(c, fname, None, mask, f) }
}

unsafe fn call_for<M: FmuModel>(
    c: fmi2Component,
    fname: &str,
    only: Option<Interface>,
    mask: u32,
    f: impl FnOnce(&mut Instance<M>) -> Res,
) -> Status {
    unsafe { abi::call::<M>(c, fname, only, mask, f) }
}

pub fn fmi2GetTypesPlatform() -> *const c_char {
    b"default\0".as_ptr().cast()
}

pub fn fmi2GetVersion() -> *const c_char {
    b"2.0\0".as_ptr().cast()
}

/// Log through a callback structure before any instance exists (instantiation errors).
unsafe fn log_early(cb: *const CallbackFunctions, name: &str, msg: &str) {
    if cb.is_null() {
        return;
    }
    // SAFETY: non-null pointer to the host's callback structure.
    let cb = unsafe { *cb };
    if let Some(logger) = cb.logger {
        let n = std::ffi::CString::new(name.replace('\0', "")).unwrap_or_default();
        let t = std::ffi::CString::new(msg.replace('\0', "")).unwrap_or_default();
        // SAFETY: host logger, valid NUL-terminated strings.
        unsafe {
            logger(
                cb.component_environment,
                n.as_ptr(),
                Status::Error,
                b"logStatusError\0".as_ptr().cast(),
                b"%s\0".as_ptr().cast(),
                t.as_ptr(),
            );
        }
    }
}

pub unsafe fn fmi2Instantiate<M: FmuModel>(
    instance_name: fmi2String,
    fmu_type: c_int,
    guid: fmi2String,
    _resource_location: fmi2String,
    functions: *const CallbackFunctions,
    _visible: fmi2Boolean,
    logging_on: fmi2Boolean,
) -> fmi2Component {
    let r = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: host strings.
        let name = unsafe { string(instance_name) }.unwrap_or_default();
        let fail = |msg: String| {
            // SAFETY: `functions` is checked for NULL inside.
            unsafe { log_early(functions, &name, &format!("fmi2Instantiate: {msg}")) };
            std::ptr::null_mut()
        };
        if functions.is_null() {
            return std::ptr::null_mut();
        }
        // SAFETY: non-null pointer to the host's callback structure, copied.
        let cb = unsafe { *functions };
        if cb.logger.is_none() {
            return std::ptr::null_mut();
        }
        if name.is_empty() {
            return fail("instanceName is NULL or empty".into());
        }
        let interface = match fmu_type {
            FMI2_COSIMULATION => Interface::CoSimulation,
            FMI2_MODEL_EXCHANGE if !M::STATES.is_empty() => Interface::ModelExchange,
            _ => {
                return fail(format!(
                    "fmuType {fmu_type} requested; {} supports {}",
                    M::MODEL_IDENTIFIER,
                    if M::STATES.is_empty() {
                        "fmi2CoSimulation (1) only"
                    } else {
                        "fmi2ModelExchange (0) and fmi2CoSimulation (1)"
                    }
                ));
            }
        };
        // SAFETY: host string.
        let g = unsafe { string(guid) }.unwrap_or_default();
        if g != M::GUID {
            return fail(format!(
                "GUID {g:?} does not match this binary's {} (modelDescription.xml and binary differ)",
                M::GUID
            ));
        }
        let sink = Fmi2Sink {
            name: crate::instance::cstring(&name),
            callbacks: cb,
        };
        let inst = Box::new(Instance::<M>::new(
            Standard::Fmi2,
            interface,
            Box::new(sink),
            logging_on != 0,
        ));
        Box::into_raw(inst) as fmi2Component
    }));
    r.unwrap_or(std::ptr::null_mut())
}

pub unsafe fn fmi2FreeInstance<M: FmuModel>(c: fmi2Component) {
    unsafe { abi::free::<M>(c) }
}

pub unsafe fn fmi2SetDebugLogging<M: FmuModel>(
    c: fmi2Component,
    on: fmi2Boolean,
    n: usize,
    cats: *const fmi2String,
) -> Status {
    unsafe {
        call::<M>(c, "fmi2SetDebugLogging", state::SET_DEBUG_LOGGING, |i| {
            let cats = slice(cats, n, "categories")?;
            let mut names = Vec::with_capacity(cats.len());
            for p in cats {
                names.push(string(*p).ok_or_else(|| Fail::refuse("a category name is NULL"))?);
            }
            i.set_debug_logging(on != 0, &names)
        })
    }
}

pub unsafe fn fmi2SetupExperiment<M: FmuModel>(
    c: fmi2Component,
    _tol_defined: fmi2Boolean,
    _tol: fmi2Real,
    start: fmi2Real,
    stop_defined: fmi2Boolean,
    stop: fmi2Real,
) -> Status {
    unsafe {
        call::<M>(c, "fmi2SetupExperiment", state::SETUP_EXPERIMENT, |i| {
            i.setup_experiment(start, (stop_defined != 0).then_some(stop))
        })
    }
}

pub unsafe fn fmi2EnterInitializationMode<M: FmuModel>(c: fmi2Component) -> Status {
    unsafe {
        call::<M>(c, "fmi2EnterInitializationMode", state::ENTER_INIT, |i| {
            i.enter_initialization()
        })
    }
}

pub unsafe fn fmi2ExitInitializationMode<M: FmuModel>(c: fmi2Component) -> Status {
    unsafe {
        call::<M>(c, "fmi2ExitInitializationMode", state::EXIT_INIT, |i| {
            i.exit_initialization()
        })
    }
}

pub unsafe fn fmi2Terminate<M: FmuModel>(c: fmi2Component) -> Status {
    unsafe { call::<M>(c, "fmi2Terminate", state::TERMINATE, |i| i.terminate()) }
}

pub unsafe fn fmi2Reset<M: FmuModel>(c: fmi2Component) -> Status {
    unsafe { call::<M>(c, "fmi2Reset", state::RESET, |i| i.reset()) }
}

macro_rules! getter {
    ($fname:ident, $t:ty, $method:ident) => {
        pub unsafe fn $fname<M: FmuModel>(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            n: usize,
            value: *mut $t,
        ) -> Status {
            unsafe {
                call::<M>(c, stringify!($fname), state::GET, |i| {
                    let (vr, value) = slice_pair_mut(vr, value, n)?;
                    i.$method(vr, value)
                })
            }
        }
    };
}

macro_rules! setter {
    ($fname:ident, $t:ty, $method:ident) => {
        pub unsafe fn $fname<M: FmuModel>(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            n: usize,
            value: *const $t,
        ) -> Status {
            unsafe {
                call::<M>(c, stringify!($fname), state::SET, |i| {
                    let (vr, value) = slice_pair(vr, value, n)?;
                    i.$method(vr, value)
                })
            }
        }
    };
}

getter!(fmi2GetReal, fmi2Real, get_real);
getter!(fmi2GetInteger, fmi2Integer, get_integer);
getter!(fmi2GetBoolean, fmi2Boolean, get_boolean);
setter!(fmi2SetReal, fmi2Real, set_real);
setter!(fmi2SetInteger, fmi2Integer, set_integer);
setter!(fmi2SetBoolean, fmi2Boolean, set_boolean);

fn no_strings(vr: &[u32]) -> Res {
    match vr.first() {
        None => Ok(()),
        Some(v) => Err(Fail::refuse(format!(
            "value reference {v} is not a String (this FMU has no String variables)"
        ))),
    }
}

pub unsafe fn fmi2GetString<M: FmuModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *mut fmi2String,
) -> Status {
    unsafe {
        call::<M>(c, "fmi2GetString", state::GET, |_| {
            slice_mut(value, n, "value[]")?;
            no_strings(slice(vr, n, "vr[]")?)
        })
    }
}

pub unsafe fn fmi2SetString<M: FmuModel>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *const fmi2String,
) -> Status {
    unsafe {
        call::<M>(c, "fmi2SetString", state::SET, |_| {
            slice(value, n, "value[]")?;
            no_strings(slice(vr, n, "vr[]")?)
        })
    }
}

pub unsafe fn fmi2GetFMUstate<M: FmuModel>(c: fmi2Component, s: *mut fmi2FMUstate) -> Status {
    unsafe { abi::get_fmu_state::<M>(c, "fmi2GetFMUstate", s) }
}

pub unsafe fn fmi2SetFMUstate<M: FmuModel>(c: fmi2Component, s: fmi2FMUstate) -> Status {
    unsafe { abi::set_fmu_state::<M>(c, "fmi2SetFMUstate", s) }
}

pub unsafe fn fmi2FreeFMUstate<M: FmuModel>(c: fmi2Component, s: *mut fmi2FMUstate) -> Status {
    unsafe { abi::free_fmu_state::<M>(c, "fmi2FreeFMUstate", s) }
}

pub unsafe fn fmi2SerializedFMUstateSize<M: FmuModel>(
    c: fmi2Component,
    s: fmi2FMUstate,
    size: *mut usize,
) -> Status {
    unsafe { abi::serialized_size::<M>(c, "fmi2SerializedFMUstateSize", s, size) }
}

pub unsafe fn fmi2SerializeFMUstate<M: FmuModel>(
    c: fmi2Component,
    s: fmi2FMUstate,
    buf: *mut fmi2Byte,
    size: usize,
) -> Status {
    unsafe { abi::serialize::<M>(c, "fmi2SerializeFMUstate", s, buf as *mut u8, size) }
}

pub unsafe fn fmi2DeSerializeFMUstate<M: FmuModel>(
    c: fmi2Component,
    buf: *const fmi2Byte,
    size: usize,
    s: *mut fmi2FMUstate,
) -> Status {
    unsafe { abi::deserialize::<M>(c, "fmi2DeSerializeFMUstate", buf as *const u8, size, s) }
}

pub unsafe fn fmi2GetDirectionalDerivative<M: FmuModel>(
    c: fmi2Component,
    u: *const fmi2ValueReference,
    nu: usize,
    k: *const fmi2ValueReference,
    nk: usize,
    dk: *const fmi2Real,
    du: *mut fmi2Real,
) -> Status {
    unsafe {
        call::<M>(
            c,
            "fmi2GetDirectionalDerivative",
            state::DIRECTIONAL_DERIVATIVE,
            |i| {
                let u = slice(u, nu, "vUnknown_ref[]")?;
                let k = slice(k, nk, "vKnown_ref[]")?;
                let dk = slice(dk, nk, "dvKnown[]")?;
                let du = slice_mut(du, nu, "dvUnknown[]")?;
                i.directional_derivative(u, k, dk, du)
            },
        )
    }
}

pub unsafe fn fmi2SetRealInputDerivatives<M: FmuModel>(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _n: usize,
    _order: *const fmi2Integer,
    _value: *const fmi2Real,
) -> Status {
    unsafe {
        call_for::<M>(
            c,
            "fmi2SetRealInputDerivatives",
            CS,
            state::SET_INPUT_DERIVATIVES,
            |_| {
                Err(Fail::refuse(
                    "not supported (canInterpolateInputs=\"false\"): inputs are held over a step",
                ))
            },
        )
    }
}

pub unsafe fn fmi2GetRealOutputDerivatives<M: FmuModel>(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _n: usize,
    _order: *const fmi2Integer,
    _value: *mut fmi2Real,
) -> Status {
    unsafe {
        call_for::<M>(
            c,
            "fmi2GetRealOutputDerivatives",
            CS,
            state::GET_OUTPUT_DERIVATIVES,
            |_| {
                Err(Fail::refuse(
                    "not supported (maxOutputDerivativeOrder=\"0\")",
                ))
            },
        )
    }
}

pub unsafe fn fmi2DoStep<M: FmuModel>(
    c: fmi2Component,
    t: fmi2Real,
    h: fmi2Real,
    _no_set_prior: fmi2Boolean,
) -> Status {
    unsafe { call_for::<M>(c, "fmi2DoStep", CS, state::DO_STEP, |i| i.do_step(t, h)) }
}

pub unsafe fn fmi2CancelStep<M: FmuModel>(c: fmi2Component) -> Status {
    // Steps are synchronous, so the instance is never in StepInProgress: the state check fails.
    unsafe { call_for::<M>(c, "fmi2CancelStep", CS, state::CANCEL_STEP, |_| Ok(())) }
}

/// The fmi2Get*Status functions: `pick` answers a status kind for the instance, or `None`
/// (fmi2Discard: that kind is not available from this function).
unsafe fn status<M: FmuModel, T>(
    c: fmi2Component,
    fname: &str,
    kind: c_int,
    value: *mut T,
    pick: impl FnOnce(&Instance<M>, c_int) -> Option<T>,
) -> Status {
    unsafe {
        call_for::<M>(c, fname, CS, state::GET_STATUS, |i| {
            if value.is_null() {
                return Err(Fail::refuse("value is NULL"));
            }
            match pick(i, kind) {
                Some(v) => {
                    *value = v;
                    Ok(())
                }
                None => Err(Fail::discard(format!(
                    "status kind {kind} is not available from {fname}"
                ))),
            }
        })
    }
}

pub unsafe fn fmi2GetStatus<M: FmuModel>(
    c: fmi2Component,
    kind: c_int,
    value: *mut c_int,
) -> Status {
    // Steps are synchronous: the last step's status is always the one it returned (OK here).
    unsafe {
        status::<M, _>(c, "fmi2GetStatus", kind, value, |_, k| {
            (k == DO_STEP_STATUS).then_some(Status::Ok as c_int)
        })
    }
}

pub unsafe fn fmi2GetRealStatus<M: FmuModel>(
    c: fmi2Component,
    kind: c_int,
    value: *mut fmi2Real,
) -> Status {
    unsafe {
        status::<M, _>(c, "fmi2GetRealStatus", kind, value, |i, k| {
            (k == LAST_SUCCESSFUL_TIME).then(|| i.time())
        })
    }
}

pub unsafe fn fmi2GetIntegerStatus<M: FmuModel>(
    c: fmi2Component,
    kind: c_int,
    value: *mut fmi2Integer,
) -> Status {
    unsafe { status::<M, _>(c, "fmi2GetIntegerStatus", kind, value, |_, _| None) }
}

pub unsafe fn fmi2GetBooleanStatus<M: FmuModel>(
    c: fmi2Component,
    kind: c_int,
    value: *mut fmi2Boolean,
) -> Status {
    // The slave never asks the master to end the simulation.
    unsafe {
        status::<M, _>(c, "fmi2GetBooleanStatus", kind, value, |_, k| {
            (k == TERMINATED).then_some(0)
        })
    }
}

pub unsafe fn fmi2GetStringStatus<M: FmuModel>(
    c: fmi2Component,
    kind: c_int,
    value: *mut fmi2String,
) -> Status {
    // No asynchronous steps, so no pending-status text.
    unsafe { status::<M, _>(c, "fmi2GetStringStatus", kind, value, |_, _| None) }
}

const CS: Option<Interface> = Some(Interface::CoSimulation);
const ME: Option<Interface> = Some(Interface::ModelExchange);

pub unsafe fn fmi2EnterEventMode<M: FmuModel>(c: fmi2Component) -> Status {
    unsafe {
        call_for::<M>(c, "fmi2EnterEventMode", ME, state::ENTER_EVENT_MODE, |i| {
            i.enter_event_mode()
        })
    }
}

pub unsafe fn fmi2NewDiscreteStates<M: FmuModel>(c: fmi2Component, info: *mut EventInfo) -> Status {
    unsafe {
        call_for::<M>(
            c,
            "fmi2NewDiscreteStates",
            ME,
            state::NEW_DISCRETE_STATES,
            |i| {
                if info.is_null() {
                    return Err(Fail::refuse("fmi2EventInfo is NULL"));
                }
                let up = i.new_discrete_states()?;
                *info = EventInfo {
                    new_discrete_states_needed: 0,
                    terminate_simulation: 0,
                    nominals_of_continuous_states_changed: 0,
                    values_of_continuous_states_changed: fmi2Boolean::from(up.states_changed),
                    next_event_time_defined: fmi2Boolean::from(up.next_event_time.is_some()),
                    next_event_time: up.next_event_time.unwrap_or(0.0),
                };
                Ok(())
            },
        )
    }
}

pub unsafe fn fmi2EnterContinuousTimeMode<M: FmuModel>(c: fmi2Component) -> Status {
    unsafe {
        call_for::<M>(
            c,
            "fmi2EnterContinuousTimeMode",
            ME,
            state::ENTER_CONTINUOUS_TIME_MODE,
            |i| i.enter_continuous_time_mode(),
        )
    }
}

pub unsafe fn fmi2CompletedIntegratorStep<M: FmuModel>(
    c: fmi2Component,
    _no_set_prior: fmi2Boolean,
    enter_event_mode: *mut fmi2Boolean,
    terminate: *mut fmi2Boolean,
) -> Status {
    // Nothing happens at accepted steps (needsCompletedIntegratorStep="false"): events are state
    // and time events only.
    unsafe {
        call_for::<M>(
            c,
            "fmi2CompletedIntegratorStep",
            ME,
            state::COMPLETED_INTEGRATOR_STEP,
            |_| {
                if enter_event_mode.is_null() || terminate.is_null() {
                    return Err(Fail::refuse(
                        "enterEventMode or terminateSimulation is NULL",
                    ));
                }
                *enter_event_mode = 0;
                *terminate = 0;
                Ok(())
            },
        )
    }
}

pub unsafe fn fmi2SetTime<M: FmuModel>(c: fmi2Component, t: fmi2Real) -> Status {
    unsafe { call_for::<M>(c, "fmi2SetTime", ME, state::SET_TIME, |i| i.set_time(t)) }
}

pub unsafe fn fmi2SetContinuousStates<M: FmuModel>(
    c: fmi2Component,
    x: *const fmi2Real,
    n: usize,
) -> Status {
    unsafe {
        call_for::<M>(
            c,
            "fmi2SetContinuousStates",
            ME,
            state::SET_CONTINUOUS_STATES,
            |i| i.set_continuous_states(slice(x, n, "x[]")?),
        )
    }
}

pub unsafe fn fmi2GetDerivatives<M: FmuModel>(
    c: fmi2Component,
    dx: *mut fmi2Real,
    n: usize,
) -> Status {
    unsafe {
        call_for::<M>(c, "fmi2GetDerivatives", ME, state::GET_DERIVATIVES, |i| {
            i.get_derivatives(slice_mut(dx, n, "derivatives[]")?)
        })
    }
}

pub unsafe fn fmi2GetEventIndicators<M: FmuModel>(
    c: fmi2Component,
    z: *mut fmi2Real,
    n: usize,
) -> Status {
    unsafe {
        call_for::<M>(
            c,
            "fmi2GetEventIndicators",
            ME,
            state::GET_EVENT_INDICATORS,
            |i| i.get_event_indicators(slice_mut(z, n, "eventIndicators[]")?),
        )
    }
}

pub unsafe fn fmi2GetContinuousStates<M: FmuModel>(
    c: fmi2Component,
    x: *mut fmi2Real,
    n: usize,
) -> Status {
    unsafe {
        call_for::<M>(
            c,
            "fmi2GetContinuousStates",
            ME,
            state::GET_CONTINUOUS_STATES,
            |i| i.get_continuous_states(slice_mut(x, n, "x[]")?),
        )
    }
}

pub unsafe fn fmi2GetNominalsOfContinuousStates<M: FmuModel>(
    c: fmi2Component,
    x: *mut fmi2Real,
    n: usize,
) -> Status {
    unsafe {
        call_for::<M>(
            c,
            "fmi2GetNominalsOfContinuousStates",
            ME,
            state::GET_NOMINALS,
            |i| i.get_nominals(slice_mut(x, n, "x_nominal[]")?),
        )
    }
}
