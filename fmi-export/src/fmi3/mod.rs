//! The FMI 3.0 ABI: C types and entry points over the core.

pub mod ffi;
pub mod types;

/// A getter or setter of a type this FMU has no variables of.
#[doc(hidden)]
#[macro_export]
macro_rules! __fmi3_no_variables {
    ($m:ty; get $name:ident, $t:ty, $ty:literal) => {
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            c: fmi3Instance,
            vr: *const fmi3ValueReference,
            nvr: usize,
            _v: *mut $t,
            _nv: usize,
        ) -> Status {
            unsafe { ffi::no_variables::<$m>(c, stringify!($name), $ty, false, vr, nvr) }
        }
    };
    ($m:ty; set $name:ident, $t:ty, $ty:literal) => {
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            c: fmi3Instance,
            vr: *const fmi3ValueReference,
            nvr: usize,
            _v: *const $t,
            _nv: usize,
        ) -> Status {
            unsafe { ffi::no_variables::<$m>(c, stringify!($name), $ty, true, vr, nvr) }
        }
    };
}

/// Export the FMI 3.0 C ABI for `$model`: every function of `fmi3Functions.h`, each a one-line
/// forward to [`ffi`].
#[macro_export]
macro_rules! export_fmi3 {
    ($model:ty) => {
        #[allow(unsafe_code, non_snake_case, clippy::missing_safety_doc, clippy::too_many_arguments)]
        pub mod fmi3_exports {
            use super::*;
            use std::os::raw::c_char;
            use $crate::fmi3::ffi;
            use $crate::fmi3::types::*;
            type M = $model;

            #[no_mangle]
            pub extern "C" fn fmi3GetVersion() -> *const c_char {
                ffi::fmi3GetVersion()
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetDebugLogging(c: fmi3Instance, on: fmi3Boolean, n: usize, cats: *const fmi3String) -> Status {
                unsafe { ffi::fmi3SetDebugLogging::<M>(c, on, n, cats) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3InstantiateModelExchange(
                name: fmi3String, token: fmi3String, res: fmi3String, visible: fmi3Boolean, logging: fmi3Boolean,
                env: fmi3InstanceEnvironment, log: Option<LogMessage>,
            ) -> fmi3Instance {
                unsafe { ffi::fmi3InstantiateModelExchange::<M>(name, token, res, visible, logging, env, log) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
                name: fmi3String, token: fmi3String, res: fmi3String, visible: fmi3Boolean, logging: fmi3Boolean,
                event_mode: fmi3Boolean, early: fmi3Boolean, req: *const fmi3ValueReference, nreq: usize,
                env: fmi3InstanceEnvironment, log: Option<LogMessage>, upd: Option<IntermediateUpdate>,
            ) -> fmi3Instance {
                unsafe { ffi::fmi3InstantiateCoSimulation::<M>(name, token, res, visible, logging, event_mode, early, req, nreq, env, log, upd) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
                name: fmi3String, token: fmi3String, res: fmi3String, visible: fmi3Boolean, logging: fmi3Boolean,
                env: fmi3InstanceEnvironment, log: Option<LogMessage>, clock: Option<ClockUpdate>,
                lock: Option<LockPreemption>, unlock: Option<UnlockPreemption>,
            ) -> fmi3Instance {
                unsafe { ffi::fmi3InstantiateScheduledExecution::<M>(name, token, res, visible, logging, env, log, clock, lock, unlock) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3FreeInstance(c: fmi3Instance) {
                unsafe { ffi::fmi3FreeInstance::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3EnterInitializationMode(c: fmi3Instance, td: fmi3Boolean, tol: fmi3Float64, start: fmi3Float64, sd: fmi3Boolean, stop: fmi3Float64) -> Status {
                unsafe { ffi::fmi3EnterInitializationMode::<M>(c, td, tol, start, sd, stop) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3ExitInitializationMode(c: fmi3Instance) -> Status {
                unsafe { ffi::fmi3ExitInitializationMode::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3EnterEventMode(c: fmi3Instance) -> Status {
                unsafe { ffi::fmi3EnterEventMode::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3Terminate(c: fmi3Instance) -> Status {
                unsafe { ffi::fmi3Terminate::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3Reset(c: fmi3Instance) -> Status {
                unsafe { ffi::fmi3Reset::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetFloat64(c: fmi3Instance, vr: *const fmi3ValueReference, nvr: usize, v: *mut fmi3Float64, nv: usize) -> Status {
                unsafe { ffi::fmi3GetFloat64::<M>(c, vr, nvr, v, nv) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetFloat64(c: fmi3Instance, vr: *const fmi3ValueReference, nvr: usize, v: *const fmi3Float64, nv: usize) -> Status {
                unsafe { ffi::fmi3SetFloat64::<M>(c, vr, nvr, v, nv) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetInt32(c: fmi3Instance, vr: *const fmi3ValueReference, nvr: usize, v: *mut fmi3Int32, nv: usize) -> Status {
                unsafe { ffi::fmi3GetInt32::<M>(c, vr, nvr, v, nv) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetInt32(c: fmi3Instance, vr: *const fmi3ValueReference, nvr: usize, v: *const fmi3Int32, nv: usize) -> Status {
                unsafe { ffi::fmi3SetInt32::<M>(c, vr, nvr, v, nv) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetInt64(c: fmi3Instance, vr: *const fmi3ValueReference, nvr: usize, v: *mut fmi3Int64, nv: usize) -> Status {
                unsafe { ffi::fmi3GetInt64::<M>(c, vr, nvr, v, nv) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetInt64(c: fmi3Instance, vr: *const fmi3ValueReference, nvr: usize, v: *const fmi3Int64, nv: usize) -> Status {
                unsafe { ffi::fmi3SetInt64::<M>(c, vr, nvr, v, nv) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetBoolean(c: fmi3Instance, vr: *const fmi3ValueReference, nvr: usize, v: *mut fmi3Boolean, nv: usize) -> Status {
                unsafe { ffi::fmi3GetBoolean::<M>(c, vr, nvr, v, nv) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetBoolean(c: fmi3Instance, vr: *const fmi3ValueReference, nvr: usize, v: *const fmi3Boolean, nv: usize) -> Status {
                unsafe { ffi::fmi3SetBoolean::<M>(c, vr, nvr, v, nv) }
            }
            $crate::__fmi3_no_variables!(M; get fmi3GetFloat32, fmi3Float32, "Float32");
            $crate::__fmi3_no_variables!(M; set fmi3SetFloat32, fmi3Float32, "Float32");
            $crate::__fmi3_no_variables!(M; get fmi3GetInt8, fmi3Int8, "Int8");
            $crate::__fmi3_no_variables!(M; set fmi3SetInt8, fmi3Int8, "Int8");
            $crate::__fmi3_no_variables!(M; get fmi3GetUInt8, fmi3UInt8, "UInt8");
            $crate::__fmi3_no_variables!(M; set fmi3SetUInt8, fmi3UInt8, "UInt8");
            $crate::__fmi3_no_variables!(M; get fmi3GetInt16, fmi3Int16, "Int16");
            $crate::__fmi3_no_variables!(M; set fmi3SetInt16, fmi3Int16, "Int16");
            $crate::__fmi3_no_variables!(M; get fmi3GetUInt16, fmi3UInt16, "UInt16");
            $crate::__fmi3_no_variables!(M; set fmi3SetUInt16, fmi3UInt16, "UInt16");
            $crate::__fmi3_no_variables!(M; get fmi3GetUInt32, fmi3UInt32, "UInt32");
            $crate::__fmi3_no_variables!(M; set fmi3SetUInt32, fmi3UInt32, "UInt32");
            $crate::__fmi3_no_variables!(M; get fmi3GetUInt64, fmi3UInt64, "UInt64");
            $crate::__fmi3_no_variables!(M; set fmi3SetUInt64, fmi3UInt64, "UInt64");
            $crate::__fmi3_no_variables!(M; get fmi3GetString, fmi3String, "String");
            $crate::__fmi3_no_variables!(M; set fmi3SetString, fmi3String, "String");
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetBinary(c: fmi3Instance, vr: *const fmi3ValueReference, nvr: usize, _sizes: *mut usize, _v: *mut fmi3Binary, _nv: usize) -> Status {
                unsafe { ffi::no_variables::<M>(c, "fmi3GetBinary", "Binary", false, vr, nvr) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetBinary(c: fmi3Instance, vr: *const fmi3ValueReference, nvr: usize, _sizes: *const usize, _v: *const fmi3Binary, _nv: usize) -> Status {
                unsafe { ffi::no_variables::<M>(c, "fmi3SetBinary", "Binary", true, vr, nvr) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetClock(c: fmi3Instance, _vr: *const fmi3ValueReference, _nvr: usize, _v: *mut fmi3Clock) -> Status {
                unsafe { ffi::clocks::<M>(c, "fmi3GetClock") }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetClock(c: fmi3Instance, _vr: *const fmi3ValueReference, _nvr: usize, _v: *const fmi3Clock) -> Status {
                unsafe { ffi::clocks::<M>(c, "fmi3SetClock") }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetIntervalDecimal(c: fmi3Instance, _vr: *const fmi3ValueReference, _nvr: usize, _i: *mut fmi3Float64, _q: *mut i32) -> Status {
                unsafe { ffi::clocks::<M>(c, "fmi3GetIntervalDecimal") }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetIntervalFraction(c: fmi3Instance, _vr: *const fmi3ValueReference, _nvr: usize, _n: *mut fmi3UInt64, _r: *mut fmi3UInt64, _q: *mut i32) -> Status {
                unsafe { ffi::clocks::<M>(c, "fmi3GetIntervalFraction") }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetShiftDecimal(c: fmi3Instance, _vr: *const fmi3ValueReference, _nvr: usize, _s: *mut fmi3Float64) -> Status {
                unsafe { ffi::clocks::<M>(c, "fmi3GetShiftDecimal") }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetShiftFraction(c: fmi3Instance, _vr: *const fmi3ValueReference, _nvr: usize, _n: *mut fmi3UInt64, _r: *mut fmi3UInt64) -> Status {
                unsafe { ffi::clocks::<M>(c, "fmi3GetShiftFraction") }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetIntervalDecimal(c: fmi3Instance, _vr: *const fmi3ValueReference, _nvr: usize, _i: *const fmi3Float64) -> Status {
                unsafe { ffi::clocks::<M>(c, "fmi3SetIntervalDecimal") }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetIntervalFraction(c: fmi3Instance, _vr: *const fmi3ValueReference, _nvr: usize, _n: *const fmi3UInt64, _r: *const fmi3UInt64) -> Status {
                unsafe { ffi::clocks::<M>(c, "fmi3SetIntervalFraction") }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetShiftDecimal(c: fmi3Instance, _vr: *const fmi3ValueReference, _nvr: usize, _s: *const fmi3Float64) -> Status {
                unsafe { ffi::clocks::<M>(c, "fmi3SetShiftDecimal") }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetShiftFraction(c: fmi3Instance, _vr: *const fmi3ValueReference, _nvr: usize, _n: *const fmi3UInt64, _r: *const fmi3UInt64) -> Status {
                unsafe { ffi::clocks::<M>(c, "fmi3SetShiftFraction") }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetNumberOfVariableDependencies(c: fmi3Instance, vr: fmi3ValueReference, n: *mut usize) -> Status {
                unsafe { ffi::fmi3GetNumberOfVariableDependencies::<M>(c, vr, n) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetVariableDependencies(c: fmi3Instance, d: fmi3ValueReference, e0: *mut usize, ind: *mut fmi3ValueReference, e1: *mut usize, k: *mut i32, n: usize) -> Status {
                unsafe { ffi::fmi3GetVariableDependencies::<M>(c, d, e0, ind, e1, k, n) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetFMUState(c: fmi3Instance, s: *mut fmi3FMUState) -> Status {
                unsafe { ffi::fmi3GetFMUState::<M>(c, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetFMUState(c: fmi3Instance, s: fmi3FMUState) -> Status {
                unsafe { ffi::fmi3SetFMUState::<M>(c, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3FreeFMUState(c: fmi3Instance, s: *mut fmi3FMUState) -> Status {
                unsafe { ffi::fmi3FreeFMUState::<M>(c, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SerializedFMUStateSize(c: fmi3Instance, s: fmi3FMUState, size: *mut usize) -> Status {
                unsafe { ffi::fmi3SerializedFMUStateSize::<M>(c, s, size) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SerializeFMUState(c: fmi3Instance, s: fmi3FMUState, buf: *mut fmi3Byte, size: usize) -> Status {
                unsafe { ffi::fmi3SerializeFMUState::<M>(c, s, buf, size) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3DeserializeFMUState(c: fmi3Instance, buf: *const fmi3Byte, size: usize, s: *mut fmi3FMUState) -> Status {
                unsafe { ffi::fmi3DeserializeFMUState::<M>(c, buf, size, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetDirectionalDerivative(c: fmi3Instance, u: *const fmi3ValueReference, nu: usize, k: *const fmi3ValueReference, nk: usize, seed: *const fmi3Float64, ns: usize, sens: *mut fmi3Float64, nsens: usize) -> Status {
                unsafe { ffi::fmi3GetDirectionalDerivative::<M>(c, u, nu, k, nk, seed, ns, sens, nsens) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetAdjointDerivative(c: fmi3Instance, u: *const fmi3ValueReference, nu: usize, k: *const fmi3ValueReference, nk: usize, seed: *const fmi3Float64, ns: usize, sens: *mut fmi3Float64, nsens: usize) -> Status {
                unsafe { ffi::fmi3GetAdjointDerivative::<M>(c, u, nu, k, nk, seed, ns, sens, nsens) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3EnterConfigurationMode(c: fmi3Instance) -> Status {
                unsafe { ffi::fmi3EnterConfigurationMode::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3ExitConfigurationMode(c: fmi3Instance) -> Status {
                unsafe { ffi::fmi3ExitConfigurationMode::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3EvaluateDiscreteStates(c: fmi3Instance) -> Status {
                unsafe { ffi::fmi3EvaluateDiscreteStates::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3UpdateDiscreteStates(c: fmi3Instance, a: *mut fmi3Boolean, b: *mut fmi3Boolean, d: *mut fmi3Boolean, e: *mut fmi3Boolean, f: *mut fmi3Boolean, t: *mut fmi3Float64) -> Status {
                unsafe { ffi::fmi3UpdateDiscreteStates::<M>(c, a, b, d, e, f, t) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3EnterContinuousTimeMode(c: fmi3Instance) -> Status {
                unsafe { ffi::fmi3EnterContinuousTimeMode::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3CompletedIntegratorStep(c: fmi3Instance, n: fmi3Boolean, e: *mut fmi3Boolean, t: *mut fmi3Boolean) -> Status {
                unsafe { ffi::fmi3CompletedIntegratorStep::<M>(c, n, e, t) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetTime(c: fmi3Instance, t: fmi3Float64) -> Status {
                unsafe { ffi::fmi3SetTime::<M>(c, t) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetContinuousStates(c: fmi3Instance, x: *const fmi3Float64, n: usize) -> Status {
                unsafe { ffi::fmi3SetContinuousStates::<M>(c, x, n) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetContinuousStateDerivatives(c: fmi3Instance, x: *mut fmi3Float64, n: usize) -> Status {
                unsafe { ffi::fmi3GetContinuousStateDerivatives::<M>(c, x, n) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetEventIndicators(c: fmi3Instance, x: *mut fmi3Float64, n: usize) -> Status {
                unsafe { ffi::fmi3GetEventIndicators::<M>(c, x, n) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetContinuousStates(c: fmi3Instance, x: *mut fmi3Float64, n: usize) -> Status {
                unsafe { ffi::fmi3GetContinuousStates::<M>(c, x, n) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetNominalsOfContinuousStates(c: fmi3Instance, x: *mut fmi3Float64, n: usize) -> Status {
                unsafe { ffi::fmi3GetNominalsOfContinuousStates::<M>(c, x, n) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetNumberOfEventIndicators(c: fmi3Instance, n: *mut usize) -> Status {
                unsafe { ffi::fmi3GetNumberOfEventIndicators::<M>(c, n) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetNumberOfContinuousStates(c: fmi3Instance, n: *mut usize) -> Status {
                unsafe { ffi::fmi3GetNumberOfContinuousStates::<M>(c, n) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3EnterStepMode(c: fmi3Instance) -> Status {
                unsafe { ffi::fmi3EnterStepMode::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetOutputDerivatives(c: fmi3Instance, vr: *const fmi3ValueReference, nvr: usize, o: *const fmi3Int32, v: *mut fmi3Float64, nv: usize) -> Status {
                unsafe { ffi::fmi3GetOutputDerivatives::<M>(c, vr, nvr, o, v, nv) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3DoStep(c: fmi3Instance, t: fmi3Float64, h: fmi3Float64, n: fmi3Boolean, e: *mut fmi3Boolean, term: *mut fmi3Boolean, early: *mut fmi3Boolean, last: *mut fmi3Float64) -> Status {
                unsafe { ffi::fmi3DoStep::<M>(c, t, h, n, e, term, early, last) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3ActivateModelPartition(c: fmi3Instance, clock: fmi3ValueReference, t: fmi3Float64) -> Status {
                unsafe { ffi::fmi3ActivateModelPartition::<M>(c, clock, t) }
            }
        }
    };
}
