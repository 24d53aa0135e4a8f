//! A generic FMI export layer: FMI 2.0 and FMI 3.0, Co-Simulation and Model Exchange, from one
//! model.
//!
//! An FMU crate implements [`FmuModel`] (start values come from the generated variable tables,
//! physics from the model) and calls [`export_fmu!`] once. The version-independent core
//! (`instance`, `model`, `state`, `vars`, `blob`, `host`, `abi`) holds the instance, its values
//! and checks, the FMU state and its byte format, logging and panic containment; `fmi2` and
//! `fmi3` are thin ABI layers over it (C types and entry points). This crate owns everything an
//! importer touches: all FMI 2.0 functions and all FMI 3.0 functions,
//! the state machines, argument checks,
//! logging through the host's callback, FMU state get/set/serialize, and panic containment.
//! All `unsafe` code of the workspace is in this crate.

#![allow(unsafe_code)]
// Every unsafe operation in its own `unsafe` block with its SAFETY note, also inside `unsafe fn`
// (the 2024 edition's rule, kept under edition 2021).
#![deny(unsafe_op_in_unsafe_fn)]

pub mod abi;
pub mod blob;
pub mod fmi2;
pub mod fmi3;
pub mod host;
pub mod instance;
pub mod model;
pub mod state;
pub mod vars;

pub use host::{Standard, Status};
pub use model::{Ctx, EventUpdate, FmuModel, Interface, Jacobian, Log};
pub use vars::{
    fast_flags, settable_mask, Causality, Dependency3, Values, Var3, VarInfo, VarType, VarType3,
    Variability,
};

/// Export both C ABIs, FMI 2.0 and FMI 3.0, for `$model` from the calling `cdylib`: one binary
/// serves the FMI 2.0 and the FMI 3.0 FMU (the symbol names do not overlap).
#[macro_export]
macro_rules! export_fmu {
    ($model:ty) => {
        $crate::export_fmi2!($model);
        $crate::export_fmi3!($model);
    };
}

/// Export the FMI 2.0 C ABI for `$model`.
///
/// Each generated symbol is a one-line forward to the generic function in [`fmi2::ffi`]; the
/// calling crate can keep `#![deny(unsafe_code)]` because the expansion allows it locally.
#[macro_export]
macro_rules! export_fmi2 {
    ($model:ty) => {
        #[allow(unsafe_code, non_snake_case, clippy::missing_safety_doc)]
        pub mod fmi2_exports {
            use super::*;
            use std::os::raw::{c_char, c_int};
            use $crate::fmi2::ffi;
            use $crate::fmi2::types::*;
            type M = $model;

            #[no_mangle]
            pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
                ffi::fmi2GetTypesPlatform()
            }
            #[no_mangle]
            pub extern "C" fn fmi2GetVersion() -> *const c_char {
                ffi::fmi2GetVersion()
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetDebugLogging(
                c: fmi2Component,
                on: fmi2Boolean,
                n: usize,
                cats: *const fmi2String,
            ) -> Status {
                unsafe { ffi::fmi2SetDebugLogging::<M>(c, on, n, cats) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2Instantiate(
                name: fmi2String,
                ty: c_int,
                guid: fmi2String,
                res: fmi2String,
                cb: *const CallbackFunctions,
                visible: fmi2Boolean,
                logging: fmi2Boolean,
            ) -> fmi2Component {
                unsafe { ffi::fmi2Instantiate::<M>(name, ty, guid, res, cb, visible, logging) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2FreeInstance(c: fmi2Component) {
                unsafe { ffi::fmi2FreeInstance::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetupExperiment(
                c: fmi2Component,
                td: fmi2Boolean,
                tol: fmi2Real,
                start: fmi2Real,
                sd: fmi2Boolean,
                stop: fmi2Real,
            ) -> Status {
                unsafe { ffi::fmi2SetupExperiment::<M>(c, td, tol, start, sd, stop) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> Status {
                unsafe { ffi::fmi2EnterInitializationMode::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> Status {
                unsafe { ffi::fmi2ExitInitializationMode::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2Terminate(c: fmi2Component) -> Status {
                unsafe { ffi::fmi2Terminate::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2Reset(c: fmi2Component) -> Status {
                unsafe { ffi::fmi2Reset::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetReal(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *mut fmi2Real,
            ) -> Status {
                unsafe { ffi::fmi2GetReal::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetInteger(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *mut fmi2Integer,
            ) -> Status {
                unsafe { ffi::fmi2GetInteger::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetBoolean(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *mut fmi2Boolean,
            ) -> Status {
                unsafe { ffi::fmi2GetBoolean::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetString(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *mut fmi2String,
            ) -> Status {
                unsafe { ffi::fmi2GetString::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetReal(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *const fmi2Real,
            ) -> Status {
                unsafe { ffi::fmi2SetReal::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetInteger(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *const fmi2Integer,
            ) -> Status {
                unsafe { ffi::fmi2SetInteger::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetBoolean(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *const fmi2Boolean,
            ) -> Status {
                unsafe { ffi::fmi2SetBoolean::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetString(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *const fmi2String,
            ) -> Status {
                unsafe { ffi::fmi2SetString::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetFMUstate(
                c: fmi2Component,
                s: *mut fmi2FMUstate,
            ) -> Status {
                unsafe { ffi::fmi2GetFMUstate::<M>(c, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetFMUstate(c: fmi2Component, s: fmi2FMUstate) -> Status {
                unsafe { ffi::fmi2SetFMUstate::<M>(c, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2FreeFMUstate(
                c: fmi2Component,
                s: *mut fmi2FMUstate,
            ) -> Status {
                unsafe { ffi::fmi2FreeFMUstate::<M>(c, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
                c: fmi2Component,
                s: fmi2FMUstate,
                size: *mut usize,
            ) -> Status {
                unsafe { ffi::fmi2SerializedFMUstateSize::<M>(c, s, size) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SerializeFMUstate(
                c: fmi2Component,
                s: fmi2FMUstate,
                buf: *mut fmi2Byte,
                size: usize,
            ) -> Status {
                unsafe { ffi::fmi2SerializeFMUstate::<M>(c, s, buf, size) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
                c: fmi2Component,
                buf: *const fmi2Byte,
                size: usize,
                s: *mut fmi2FMUstate,
            ) -> Status {
                unsafe { ffi::fmi2DeSerializeFMUstate::<M>(c, buf, size, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
                c: fmi2Component,
                u: *const fmi2ValueReference,
                nu: usize,
                k: *const fmi2ValueReference,
                nk: usize,
                dk: *const fmi2Real,
                du: *mut fmi2Real,
            ) -> Status {
                unsafe { ffi::fmi2GetDirectionalDerivative::<M>(c, u, nu, k, nk, dk, du) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                o: *const fmi2Integer,
                v: *const fmi2Real,
            ) -> Status {
                unsafe { ffi::fmi2SetRealInputDerivatives::<M>(c, vr, n, o, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                o: *const fmi2Integer,
                v: *mut fmi2Real,
            ) -> Status {
                unsafe { ffi::fmi2GetRealOutputDerivatives::<M>(c, vr, n, o, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2DoStep(
                c: fmi2Component,
                t: fmi2Real,
                h: fmi2Real,
                nsp: fmi2Boolean,
            ) -> Status {
                unsafe { ffi::fmi2DoStep::<M>(c, t, h, nsp) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2CancelStep(c: fmi2Component) -> Status {
                unsafe { ffi::fmi2CancelStep::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetStatus(
                c: fmi2Component,
                k: c_int,
                v: *mut c_int,
            ) -> Status {
                unsafe { ffi::fmi2GetStatus::<M>(c, k, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetRealStatus(
                c: fmi2Component,
                k: c_int,
                v: *mut fmi2Real,
            ) -> Status {
                unsafe { ffi::fmi2GetRealStatus::<M>(c, k, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetIntegerStatus(
                c: fmi2Component,
                k: c_int,
                v: *mut fmi2Integer,
            ) -> Status {
                unsafe { ffi::fmi2GetIntegerStatus::<M>(c, k, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetBooleanStatus(
                c: fmi2Component,
                k: c_int,
                v: *mut fmi2Boolean,
            ) -> Status {
                unsafe { ffi::fmi2GetBooleanStatus::<M>(c, k, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetStringStatus(
                c: fmi2Component,
                k: c_int,
                v: *mut fmi2String,
            ) -> Status {
                unsafe { ffi::fmi2GetStringStatus::<M>(c, k, v) }
            }

            // Model Exchange.
            #[no_mangle]
            pub unsafe extern "C" fn fmi2EnterEventMode(c: fmi2Component) -> Status {
                unsafe { ffi::fmi2EnterEventMode::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2NewDiscreteStates(
                c: fmi2Component,
                e: *mut EventInfo,
            ) -> Status {
                unsafe { ffi::fmi2NewDiscreteStates::<M>(c, e) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2EnterContinuousTimeMode(c: fmi2Component) -> Status {
                unsafe { ffi::fmi2EnterContinuousTimeMode::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2CompletedIntegratorStep(
                c: fmi2Component,
                n: fmi2Boolean,
                e: *mut fmi2Boolean,
                t: *mut fmi2Boolean,
            ) -> Status {
                unsafe { ffi::fmi2CompletedIntegratorStep::<M>(c, n, e, t) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetTime(c: fmi2Component, t: fmi2Real) -> Status {
                unsafe { ffi::fmi2SetTime::<M>(c, t) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetContinuousStates(
                c: fmi2Component,
                x: *const fmi2Real,
                n: usize,
            ) -> Status {
                unsafe { ffi::fmi2SetContinuousStates::<M>(c, x, n) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetDerivatives(
                c: fmi2Component,
                x: *mut fmi2Real,
                n: usize,
            ) -> Status {
                unsafe { ffi::fmi2GetDerivatives::<M>(c, x, n) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetEventIndicators(
                c: fmi2Component,
                x: *mut fmi2Real,
                n: usize,
            ) -> Status {
                unsafe { ffi::fmi2GetEventIndicators::<M>(c, x, n) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetContinuousStates(
                c: fmi2Component,
                x: *mut fmi2Real,
                n: usize,
            ) -> Status {
                unsafe { ffi::fmi2GetContinuousStates::<M>(c, x, n) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetNominalsOfContinuousStates(
                c: fmi2Component,
                x: *mut fmi2Real,
                n: usize,
            ) -> Status {
                unsafe { ffi::fmi2GetNominalsOfContinuousStates::<M>(c, x, n) }
            }
        }
    };
}
