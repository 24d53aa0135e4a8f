//! Random sequences of FMI calls with random arguments, through the exported C functions of
//! one FMU (shared by the plant and controller crates' tests via `#[path]`).
//!
//! Invariants: no call panics (that would surface as fmi2Fatal), every status is one of OK,
//! Warning, Discard, Error, and every value read with status OK is finite (variables, state
//! derivatives, event indicators). A third of the sequences run a Model Exchange instance, with
//! the Model Exchange calls among the random ones (the other sequences get them refused). The default run is
//! short (`cargo xtask test`); a long run: `PROPTEST_CASES=20000 cargo test --release -p
//! plant-fmu --test fuzz_calls` (same for controller-fmu). Failures are shrunk and saved to
//! `proptest-regressions/`, which is the corpus replayed first on every run.

use proptest::prelude::*;
use std::os::raw::{c_char, c_int, c_void};

pub type Comp = *mut c_void;

pub struct Api {
    pub guid: &'static str,
    pub instantiate: unsafe extern "C" fn(
        *const c_char,
        c_int,
        *const c_char,
        *const c_char,
        *const Callbacks,
        c_int,
        c_int,
    ) -> Comp,
    pub free: unsafe extern "C" fn(Comp),
    pub setup: unsafe extern "C" fn(Comp, c_int, f64, f64, c_int, f64) -> Status,
    pub enter: unsafe extern "C" fn(Comp) -> Status,
    pub exit: unsafe extern "C" fn(Comp) -> Status,
    pub terminate: unsafe extern "C" fn(Comp) -> Status,
    pub reset: unsafe extern "C" fn(Comp) -> Status,
    pub get_real: unsafe extern "C" fn(Comp, *const u32, usize, *mut f64) -> Status,
    pub set_real: unsafe extern "C" fn(Comp, *const u32, usize, *const f64) -> Status,
    pub get_integer: unsafe extern "C" fn(Comp, *const u32, usize, *mut c_int) -> Status,
    pub set_integer: unsafe extern "C" fn(Comp, *const u32, usize, *const c_int) -> Status,
    pub set_boolean: unsafe extern "C" fn(Comp, *const u32, usize, *const c_int) -> Status,
    pub do_step: unsafe extern "C" fn(Comp, f64, f64, c_int) -> Status,
    pub get_state: unsafe extern "C" fn(Comp, *mut *mut c_void) -> Status,
    pub set_state: unsafe extern "C" fn(Comp, *mut c_void) -> Status,
    pub free_state: unsafe extern "C" fn(Comp, *mut *mut c_void) -> Status,
    pub state_size: unsafe extern "C" fn(Comp, *mut c_void, *mut usize) -> Status,
    pub serialize: unsafe extern "C" fn(Comp, *mut c_void, *mut c_char, usize) -> Status,
    pub deserialize: unsafe extern "C" fn(Comp, *const c_char, usize, *mut *mut c_void) -> Status,
    pub debug_logging: unsafe extern "C" fn(Comp, c_int, usize, *const *const c_char) -> Status,
    pub real_status: unsafe extern "C" fn(Comp, c_int, *mut f64) -> Status,
    pub n_states: usize,
    pub n_indicators: usize,
    pub set_time: unsafe extern "C" fn(Comp, f64) -> Status,
    pub set_states: unsafe extern "C" fn(Comp, *const f64, usize) -> Status,
    pub get_states: unsafe extern "C" fn(Comp, *mut f64, usize) -> Status,
    pub get_derivatives: unsafe extern "C" fn(Comp, *mut f64, usize) -> Status,
    pub get_indicators: unsafe extern "C" fn(Comp, *mut f64, usize) -> Status,
    pub new_discrete_states:
        unsafe extern "C" fn(Comp, *mut fmi_export::fmi2::types::EventInfo) -> Status,
    pub enter_event_mode: unsafe extern "C" fn(Comp) -> Status,
    pub enter_continuous_time_mode: unsafe extern "C" fn(Comp) -> Status,
}

pub use fmi_export::fmi2::types::{CallbackFunctions as Callbacks, Status};

/// Stable Rust cannot define a variadic function; the FMU always passes exactly one variadic
/// pointer ("%s", text), which the x86-64 and AArch64 C ABIs deliver like a sixth fixed
/// argument, so a six-argument function stands in for the variadic logger in this test.
extern "C" fn logger6(
    _: *mut c_void,
    _: *const c_char,
    _: Status,
    _: *const c_char,
    _: *const c_char,
    _: *const c_char,
) {
}

#[derive(Debug, Clone)]
pub enum Op {
    SetReal(u32, f64),
    SetInteger(u32, i32),
    SetBoolean(u32, i32),
    GetReal(u32),
    GetInteger(u32),
    GetRealNull,
    DoStep(f64, f64),
    Setup(f64, Option<f64>),
    Enter,
    Exit,
    Terminate,
    Reset,
    GetState,
    SetState(usize),
    FreeState(usize),
    RoundTrip(usize, usize, u8),
    Garbage(Vec<u8>),
    Logging(bool, u8),
    SetTime(f64),
    /// Scale the current states by a factor and add an offset to one of them.
    SetStates(f64, usize, f64),
    GetDerivatives,
    GetIndicators,
    NewDiscreteStates,
    EnterEventMode,
    EnterContinuousTimeMode,
}

fn special_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        16 => -30.0..30.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(-1e308),
        1 => Just(0.0),
        1 => any::<f64>(),
    ]
}

pub fn op(n_vars: u32) -> impl Strategy<Value = Op> {
    let vr = 0..n_vars + 3;
    prop_oneof![
        6 => (vr.clone(), special_f64()).prop_map(|(v, x)| Op::SetReal(v, x)),
        2 => (vr.clone(), -3..8i32).prop_map(|(v, x)| Op::SetInteger(v, x)),
        1 => (vr.clone(), 0..3i32).prop_map(|(v, x)| Op::SetBoolean(v, x)),
        3 => vr.clone().prop_map(Op::GetReal),
        1 => vr.prop_map(Op::GetInteger),
        1 => Just(Op::GetRealNull),
        14 => (prop_oneof![12 => Just(0.0), 1 => Just(1e-13), 1 => Just(0.5)], prop_oneof![12 => Just(1e-3), 1 => Just(0.0), 1 => Just(-1.0), 1 => Just(0.25), 1 => Just(f64::NAN)])
            .prop_map(|(dt, h)| Op::DoStep(dt, h)),
        1 => (prop_oneof![Just(0.0), Just(f64::NAN), Just(1.0)], proptest::option::of(prop_oneof![Just(10.0), Just(-1.0)])).prop_map(|(a, b)| Op::Setup(a, b)),
        2 => Just(Op::Enter),
        2 => Just(Op::Exit),
        1 => Just(Op::Terminate),
        2 => Just(Op::Reset),
        2 => Just(Op::GetState),
        1 => (0..4usize).prop_map(Op::SetState),
        1 => (0..4usize).prop_map(Op::FreeState),
        3 => (0..4usize, 0..64usize, prop_oneof![2 => Just(0u8), 1 => any::<u8>()]).prop_map(|(a, b, c)| Op::RoundTrip(a, b, c)),
        1 => proptest::collection::vec(any::<u8>(), 0..80).prop_map(Op::Garbage),
        1 => (any::<bool>(), 0..7u8).prop_map(|(a, b)| Op::Logging(a, b)),
        2 => prop_oneof![8 => 0.0..2.0f64, 1 => Just(f64::NAN), 1 => Just(-1.0)].prop_map(Op::SetTime),
        3 => (prop_oneof![8 => 0.5..1.5f64, 1 => Just(0.0), 1 => Just(1e200)], 0..20usize, special_f64())
            .prop_map(|(a, b, c)| Op::SetStates(a, b, c)),
        4 => Just(Op::GetDerivatives),
        2 => Just(Op::GetIndicators),
        2 => Just(Op::NewDiscreteStates),
        1 => Just(Op::EnterEventMode),
        2 => Just(Op::EnterContinuousTimeMode),
    ]
}

fn ok_status(s: Status) -> bool {
    matches!(
        s,
        Status::Ok | Status::Warning | Status::Discard | Status::Error
    )
}

/// What a sequence reached: evidence that the fuzzer gets past the first refusals.
#[derive(Debug, Default, Clone, Copy)]
pub struct Reached {
    pub steps: usize,
    pub restores: usize,
    pub refused: usize,
    /// Model Exchange right-hand sides evaluated with status OK.
    pub derivatives: usize,
}

/// Run one sequence; returns a description of the first broken invariant.
pub fn run(api: &Api, ops: &[Op]) -> Result<Reached, String> {
    let mut reached = Reached::default();
    #[allow(unsafe_code)]
    // SAFETY: see `logger6`.
    let logger = unsafe {
        std::mem::transmute::<
            extern "C" fn(
                *mut c_void,
                *const c_char,
                Status,
                *const c_char,
                *const c_char,
                *const c_char,
            ),
            fmi_export::fmi2::types::Logger,
        >(logger6)
    };
    let cb = Callbacks {
        logger: Some(logger),
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: std::ptr::null_mut(),
    };
    let guid = std::ffi::CString::new(api.guid).map_err(|e| e.to_string())?;
    // Every third sequence (by length) runs a Model Exchange instance.
    let me = ops.len() % 3 == 0 && api.n_states > 0;
    // SAFETY of everything below: the FMU's own exported functions, called with valid pointers
    // (or deliberately NULL ones the API must refuse).
    #[allow(unsafe_code)]
    unsafe {
        let c = (api.instantiate)(
            c"fuzz".as_ptr(),
            if me { 0 } else { 1 },
            guid.as_ptr(),
            std::ptr::null(),
            &cb,
            0,
            0,
        );
        if c.is_null() {
            return Err("instantiate failed".into());
        }
        let mut t = 0.0;
        let mut states: Vec<*mut c_void> = Vec::new();
        if me || ops.len() % 2 == 0 {
            // Half the co-simulation sequences start from StepComplete, so stepping paths get
            // exercised; the Model Exchange ones start in Continuous-Time Mode.
            (api.setup)(c, 0, 0.0, 0.0, 0, 0.0);
            (api.enter)(c);
            (api.exit)(c);
            if me {
                let mut info = fmi_export::fmi2::types::EventInfo {
                    new_discrete_states_needed: 0,
                    terminate_simulation: 0,
                    nominals_of_continuous_states_changed: 0,
                    values_of_continuous_states_changed: 0,
                    next_event_time_defined: 0,
                    next_event_time: 0.0,
                };
                (api.new_discrete_states)(c, &mut info);
                (api.enter_continuous_time_mode)(c);
            }
        }
        let cats = [
            c"logEvents",
            c"logFmiCalls",
            c"logStatusWarning",
            c"nope",
            c"%s%n",
            c"logStatusError",
            c"logAll",
        ];
        for (k, o) in ops.iter().enumerate() {
            let st = match o {
                Op::SetReal(v, x) => (api.set_real)(c, v, 1, x),
                Op::SetInteger(v, x) => (api.set_integer)(c, v, 1, x),
                Op::SetBoolean(v, x) => (api.set_boolean)(c, v, 1, x),
                Op::GetReal(v) => {
                    let mut x = 0.0;
                    let st = (api.get_real)(c, v, 1, &mut x);
                    if st == Status::Ok && !x.is_finite() {
                        return Err(format!("op {k} {o:?}: GetReal returned {x} with OK"));
                    }
                    st
                }
                Op::GetInteger(v) => {
                    let mut x = 0;
                    (api.get_integer)(c, v, 1, &mut x)
                }
                Op::GetRealNull => {
                    let st = (api.get_real)(c, std::ptr::null(), 1, std::ptr::null_mut());
                    if st != Status::Error {
                        return Err(format!("op {k}: NULL arrays accepted"));
                    }
                    st
                }
                Op::DoStep(dt, h) => {
                    // Restored states carry their own time: ask the FMU (fmi2LastSuccessfulTime).
                    let mut now = 0.0;
                    if (api.real_status)(c, 2, &mut now) == Status::Ok {
                        t = now;
                    }
                    let st = (api.do_step)(c, t + dt, *h, 1);
                    if st == Status::Ok {
                        t += dt + h;
                        reached.steps += 1;
                    }
                    st
                }
                Op::Setup(a, b) => {
                    (api.setup)(c, 0, 0.0, *a, b.is_some() as c_int, b.unwrap_or(0.0))
                }
                Op::Enter => (api.enter)(c),
                Op::Exit => (api.exit)(c),
                Op::Terminate => (api.terminate)(c),
                Op::Reset => {
                    let st = (api.reset)(c);
                    if st == Status::Ok {
                        t = 0.0;
                    }
                    st
                }
                Op::GetState => {
                    let mut s = std::ptr::null_mut();
                    let st = (api.get_state)(c, &mut s);
                    if st == Status::Ok {
                        states.push(s);
                    }
                    st
                }
                Op::SetState(i) => match states.get(*i) {
                    Some(s) => (api.set_state)(c, *s),
                    None => (api.set_state)(c, (0x1000 + i) as *mut c_void),
                },
                Op::FreeState(i) => {
                    if *i < states.len() {
                        let mut s = states.remove(*i);
                        (api.free_state)(c, &mut s)
                    } else {
                        let mut s = (0x2000 + i) as *mut c_void;
                        (api.free_state)(c, &mut s)
                    }
                }
                Op::RoundTrip(i, pos, flip) => match states.get(*i) {
                    Some(s) => {
                        let mut n = 0usize;
                        let st = (api.state_size)(c, *s, &mut n);
                        if st != Status::Ok {
                            return Err(format!("op {k}: size of a live state failed"));
                        }
                        let mut buf = vec![0u8; n];
                        (api.serialize)(c, *s, buf.as_mut_ptr() as *mut c_char, n);
                        if let Some(b) = buf.get_mut(*pos) {
                            *b ^= *flip;
                        }
                        let mut out = std::ptr::null_mut();
                        let st = (api.deserialize)(c, buf.as_ptr() as *const c_char, n, &mut out);
                        if st == Status::Ok {
                            states.push(out);
                            reached.restores += 1;
                        } else if *flip == 0 || *pos >= n {
                            return Err(format!("op {k}: an intact blob was refused"));
                        }
                        st
                    }
                    None => Status::Ok,
                },
                Op::Garbage(bytes) => {
                    let mut out = std::ptr::null_mut();
                    let st = (api.deserialize)(
                        c,
                        bytes.as_ptr() as *const c_char,
                        bytes.len(),
                        &mut out,
                    );
                    if st == Status::Ok {
                        return Err(format!("op {k}: random bytes accepted as a state"));
                    }
                    st
                }
                Op::Logging(on, i) => {
                    let p = cats.get(*i as usize).map_or(c"x".as_ptr(), |s| s.as_ptr());
                    (api.debug_logging)(c, *on as c_int, 1, &p)
                }
                Op::SetTime(x) => (api.set_time)(c, *x),
                Op::SetStates(scale, i, add) => {
                    let mut x = vec![0.0; api.n_states];
                    (api.get_states)(c, x.as_mut_ptr(), x.len());
                    for v in x.iter_mut() {
                        *v *= scale;
                    }
                    let n = x.len();
                    if let Some(v) = x.get_mut(*i % n.max(1)) {
                        *v += add;
                    }
                    (api.set_states)(c, x.as_ptr(), x.len())
                }
                Op::GetDerivatives => {
                    let mut dx = vec![0.0; api.n_states];
                    let st = (api.get_derivatives)(c, dx.as_mut_ptr(), dx.len());
                    if st == Status::Ok && !dx.iter().all(|v| v.is_finite()) {
                        return Err(format!("op {k}: GetDerivatives returned {dx:?} with OK"));
                    }
                    reached.derivatives += usize::from(st == Status::Ok);
                    st
                }
                Op::GetIndicators => {
                    let mut z = vec![0.0; api.n_indicators];
                    let st = (api.get_indicators)(c, z.as_mut_ptr(), z.len());
                    if st == Status::Ok && !z.iter().all(|v| v.is_finite()) {
                        return Err(format!("op {k}: GetEventIndicators returned {z:?} with OK"));
                    }
                    st
                }
                Op::NewDiscreteStates => {
                    let mut info = fmi_export::fmi2::types::EventInfo {
                        new_discrete_states_needed: 0,
                        terminate_simulation: 0,
                        nominals_of_continuous_states_changed: 0,
                        values_of_continuous_states_changed: 0,
                        next_event_time_defined: 0,
                        next_event_time: 0.0,
                    };
                    let st = (api.new_discrete_states)(c, &mut info);
                    if st == Status::Ok
                        && info.next_event_time_defined != 0
                        && !info.next_event_time.is_finite()
                    {
                        return Err(format!("op {k}: a non-finite next event time"));
                    }
                    st
                }
                Op::EnterEventMode => (api.enter_event_mode)(c),
                Op::EnterContinuousTimeMode => (api.enter_continuous_time_mode)(c),
            };
            reached.refused += usize::from(st == Status::Error);
            if std::env::var_os("FUZZ_DEBUG").is_some() && st == Status::Error {
                eprintln!("{k}: {o:?} -> {st:?}");
            }
            if !ok_status(st) {
                (api.free)(c);
                return Err(format!("op {k} {o:?} returned {st:?}"));
            }
        }
        (api.free)(c);
    }
    Ok(reached)
}

/// A fixed-seed batch: the fuzzer is not vacuous if it steps, restores and gets refused.
pub fn coverage(api: &Api, n_vars: u32) -> Reached {
    use proptest::strategy::ValueTree;
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strat = proptest::collection::vec(op(n_vars), 1..120);
    let mut total = Reached::default();
    for _ in 0..200 {
        if let Some(r) = strat
            .new_tree(&mut runner)
            .ok()
            .and_then(|tree| run(api, &tree.current()).ok())
        {
            total.steps += r.steps;
            total.restores += r.restores;
            total.refused += r.refused;
            total.derivatives += r.derivatives;
        }
    }
    total
}

/// The two tests of one FMU crate: random sequences keep the invariants, and the fuzzer is not
/// vacuous. `$krate` is the FMU crate's library name.
/// Sequences per run: 1000 in `cargo xtask test`, `PROPTEST_CASES` for a longer run (an explicit
/// `cases` in the config would otherwise override the variable).
pub fn fuzz_cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000)
}

#[macro_export]
macro_rules! fuzz_tests {
    ($krate:ident) => {
        use $krate::fmi2_exports as x;

        fn api() -> Api {
            Api {
                guid: $krate::md::GUID,
                instantiate: x::fmi2Instantiate,
                free: x::fmi2FreeInstance,
                setup: x::fmi2SetupExperiment,
                enter: x::fmi2EnterInitializationMode,
                exit: x::fmi2ExitInitializationMode,
                terminate: x::fmi2Terminate,
                reset: x::fmi2Reset,
                get_real: x::fmi2GetReal,
                set_real: x::fmi2SetReal,
                get_integer: x::fmi2GetInteger,
                set_integer: x::fmi2SetInteger,
                set_boolean: x::fmi2SetBoolean,
                do_step: x::fmi2DoStep,
                get_state: x::fmi2GetFMUstate,
                set_state: x::fmi2SetFMUstate,
                free_state: x::fmi2FreeFMUstate,
                state_size: x::fmi2SerializedFMUstateSize,
                serialize: x::fmi2SerializeFMUstate,
                deserialize: x::fmi2DeSerializeFMUstate,
                debug_logging: x::fmi2SetDebugLogging,
                real_status: x::fmi2GetRealStatus,
                n_states: $krate::md::STATES.len(),
                n_indicators: $krate::md::EVENT_INDICATORS,
                set_time: x::fmi2SetTime,
                set_states: x::fmi2SetContinuousStates,
                get_states: x::fmi2GetContinuousStates,
                get_derivatives: x::fmi2GetDerivatives,
                get_indicators: x::fmi2GetEventIndicators,
                new_discrete_states: x::fmi2NewDiscreteStates,
                enter_event_mode: x::fmi2EnterEventMode,
                enter_continuous_time_mode: x::fmi2EnterContinuousTimeMode,
            }
        }

        proptest! {
            #![proptest_config(ProptestConfig { cases: fuzz_cases(), ..ProptestConfig::default() })]
            #[test]
            fn random_call_sequences_keep_the_invariants(ops in proptest::collection::vec(op($krate::md::VARIABLES.len() as u32), 1..120)) {
                let r = run(&api(), &ops);
                prop_assert!(r.is_ok(), "{}", r.unwrap_err());
            }
        }

        #[test]
        fn the_fuzzer_reaches_stepping_restoring_and_refusals() {
            let r = coverage(&api(), $krate::md::VARIABLES.len() as u32);
            // A third of the sequences are Model Exchange ones, which evaluate derivatives instead.
            assert!(r.steps > 300 && r.restores > 20 && r.refused > 1000 && r.derivatives > 100, "{r:?}");
        }
    };
}
