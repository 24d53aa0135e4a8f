//! Random sequences of FMI 3.0 calls with random arguments through one FMU's exported `fmi3*`
//! functions (shared by the plant and controller crates' tests via `#[path]`), half of them on a
//! Co-Simulation instance, half on a Model Exchange one.
//!
//! Invariants: no call panics (fmi3Fatal), every status is OK, Warning, Discard or Error, and
//! every value returned with OK is finite (variables, derivatives, event indicators, partial
//! derivatives, the next event time). Long run: `PROPTEST_CASES=20000 cargo test --release -p
//! plant-fmu --test fuzz_fmi3`.

use proptest::prelude::*;

#[derive(Debug, Clone)]
pub enum Op3 {
    /// Set `n` Float64 values (arrays included) of the variable with this reference.
    SetFloat64(u32, usize, f64),
    GetFloat64(u32, usize),
    SetInt64(u32, i64),
    Enter(f64, Option<f64>),
    Exit,
    DoStep(f64, f64),
    Terminate,
    Reset,
    SetTime(f64),
    SetStates(f64, usize, f64),
    GetDerivatives,
    GetIndicators,
    Update,
    EnterCT,
    EnterEvent,
    Directional(u32, u32, f64),
    Adjoint(u32, u32, f64),
    SaveRestore(u8, usize),
}

fn special() -> impl Strategy<Value = f64> {
    prop_oneof![16 => -30.0..30.0f64, 1 => Just(f64::NAN), 1 => Just(f64::INFINITY), 1 => Just(1e200), 1 => Just(0.0)]
}

pub fn op3(max_vr: u32) -> impl Strategy<Value = Op3> {
    let vr = 0..max_vr + 2;
    prop_oneof![
        6 => (vr.clone(), 0..12usize, special()).prop_map(|(v, n, x)| Op3::SetFloat64(v, n, x)),
        3 => (vr.clone(), 0..12usize).prop_map(|(v, n)| Op3::GetFloat64(v, n)),
        1 => (vr.clone(), -2..6i64).prop_map(|(v, x)| Op3::SetInt64(v, x)),
        2 => (prop_oneof![Just(0.0), Just(f64::NAN)], proptest::option::of(Just(10.0))).prop_map(|(a, b)| Op3::Enter(a, b)),
        2 => Just(Op3::Exit),
        10 => (prop_oneof![10 => Just(0.0), 1 => Just(0.5)], prop_oneof![10 => Just(1e-3), 1 => Just(0.0), 1 => Just(f64::NAN)]).prop_map(|(a, b)| Op3::DoStep(a, b)),
        1 => Just(Op3::Terminate),
        1 => Just(Op3::Reset),
        3 => prop_oneof![8 => 0.0..2.0f64, 1 => Just(f64::NAN)].prop_map(Op3::SetTime),
        4 => (prop_oneof![8 => 0.5..1.5f64, 1 => Just(1e200)], 0..20usize, special()).prop_map(|(a, b, c)| Op3::SetStates(a, b, c)),
        5 => Just(Op3::GetDerivatives),
        2 => Just(Op3::GetIndicators),
        2 => Just(Op3::Update),
        2 => Just(Op3::EnterCT),
        1 => Just(Op3::EnterEvent),
        2 => (vr.clone(), vr.clone(), special()).prop_map(|(a, b, c)| Op3::Directional(a, b, c)),
        1 => (vr.clone(), vr, special()).prop_map(|(a, b, c)| Op3::Adjoint(a, b, c)),
        2 => (any::<u8>(), 0..64usize).prop_map(|(a, b)| Op3::SaveRestore(a, b)),
    ]
}

/// The FMI 3.0 fuzz tests of one FMU crate (`$krate` its library name).
/// Sequences per run: 1000 in `cargo xtask test`, `PROPTEST_CASES` for a longer run (an explicit
/// `cases` in the config would otherwise override the variable).
pub fn fuzz_cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000)
}

#[macro_export]
macro_rules! fuzz_fmi3_tests {
    ($krate:ident) => {
        use $krate::fmi3_exports as x;
        use std::os::raw::c_void;

        fn ok(s: fmi_export::Status) -> bool {
            use fmi_export::Status::*;
            matches!(s, Ok | Warning | Discard | Error)
        }

        fn finite(v: &[f64]) -> bool {
            v.iter().all(|x| x.is_finite())
        }

        #[allow(unsafe_code)]
        fn run3(ops: &[Op3]) -> Result<usize, String> {
            use fmi_export::Status;
            let token = std::ffi::CString::new($krate::md::INSTANTIATION_TOKEN).map_err(|e| e.to_string())?;
            let me = ops.len() % 2 == 0;
            let n = $krate::md::STATES.len();
            let nz = $krate::md::EVENT_INDICATORS;
            let mut evaluated = 0;
            // SAFETY: the FMU's own exported functions, with valid (or deliberately bad) arguments.
            unsafe {
                let c = if me {
                    x::fmi3InstantiateModelExchange(c"fuzz".as_ptr(), token.as_ptr(), std::ptr::null(), 0, 0, std::ptr::null_mut(), None)
                } else {
                    x::fmi3InstantiateCoSimulation(c"fuzz".as_ptr(), token.as_ptr(), std::ptr::null(), 0, 0, 0, 0, std::ptr::null(), 0, std::ptr::null_mut(), None, None)
                };
                if c.is_null() {
                    return Err("instantiation failed".into());
                }
                let mut t = 0.0;
                let (mut b1, mut b2, mut b3, mut b4, mut b5) = (0u8, 0u8, 0u8, 0u8, 0u8);
                let mut f = 0.0;
                for (k, o) in ops.iter().enumerate() {
                    let st = match o {
                        Op3::SetFloat64(v, m, val) => {
                            let vals = vec![*val; *m];
                            x::fmi3SetFloat64(c, v, 1, vals.as_ptr(), vals.len())
                        }
                        Op3::GetFloat64(v, m) => {
                            let mut out = vec![0.0; *m];
                            let st = x::fmi3GetFloat64(c, v, 1, out.as_mut_ptr(), out.len());
                            if st == Status::Ok && !finite(&out) {
                                return Err(format!("op {k} {o:?}: {out:?} with OK"));
                            }
                            st
                        }
                        Op3::SetInt64(v, val) => x::fmi3SetInt64(c, v, 1, val, 1),
                        Op3::Enter(a, b) => x::fmi3EnterInitializationMode(c, 0, 0.0, *a, u8::from(b.is_some()), b.unwrap_or(0.0)),
                        Op3::Exit => x::fmi3ExitInitializationMode(c),
                        Op3::DoStep(dt, h) => {
                            let st = x::fmi3DoStep(c, t + dt, *h, 1, &mut b1, &mut b2, &mut b3, &mut f);
                            if st == Status::Ok {
                                t = f;
                                evaluated += 1;
                            }
                            st
                        }
                        Op3::Terminate => x::fmi3Terminate(c),
                        Op3::Reset => {
                            t = 0.0;
                            x::fmi3Reset(c)
                        }
                        Op3::SetTime(v) => x::fmi3SetTime(c, *v),
                        Op3::SetStates(scale, i, add) => {
                            let mut s = vec![0.0; n];
                            x::fmi3GetContinuousStates(c, s.as_mut_ptr(), n);
                            for v in s.iter_mut() {
                                *v *= scale;
                            }
                            if let Some(v) = s.get_mut(*i % n.max(1)) {
                                *v += add;
                            }
                            x::fmi3SetContinuousStates(c, s.as_ptr(), n)
                        }
                        Op3::GetDerivatives => {
                            let mut d = vec![0.0; n];
                            let st = x::fmi3GetContinuousStateDerivatives(c, d.as_mut_ptr(), n);
                            if st == Status::Ok {
                                if !finite(&d) {
                                    return Err(format!("op {k}: derivatives {d:?} with OK"));
                                }
                                evaluated += 1;
                            }
                            st
                        }
                        Op3::GetIndicators => {
                            let mut z = vec![0.0; nz];
                            let st = x::fmi3GetEventIndicators(c, z.as_mut_ptr(), nz);
                            if st == Status::Ok && !finite(&z) {
                                return Err(format!("op {k}: indicators {z:?} with OK"));
                            }
                            st
                        }
                        Op3::Update => {
                            let st = x::fmi3UpdateDiscreteStates(c, &mut b1, &mut b2, &mut b3, &mut b4, &mut b5, &mut f);
                            if st == Status::Ok && b5 != 0 && !f.is_finite() {
                                return Err(format!("op {k}: next event time {f}"));
                            }
                            st
                        }
                        Op3::EnterCT => x::fmi3EnterContinuousTimeMode(c),
                        Op3::EnterEvent => x::fmi3EnterEventMode(c),
                        Op3::Directional(u, kn, seed) | Op3::Adjoint(u, kn, seed) => {
                            let mut out = [0.0; 16];
                            let adj = matches!(o, Op3::Adjoint(..));
                            let (ns, nout) = (1, 1);
                            let st = if adj {
                                x::fmi3GetAdjointDerivative(c, u, 1, kn, 1, seed, ns, out.as_mut_ptr(), nout)
                            } else {
                                x::fmi3GetDirectionalDerivative(c, u, 1, kn, 1, seed, ns, out.as_mut_ptr(), nout)
                            };
                            if st == Status::Ok && !out[0].is_finite() {
                                return Err(format!("op {k} {o:?}: {} with OK", out[0]));
                            }
                            st
                        }
                        Op3::SaveRestore(flip, pos) => {
                            let mut s: *mut c_void = std::ptr::null_mut();
                            let st = x::fmi3GetFMUState(c, &mut s);
                            if st == Status::Ok {
                                let mut size = 0usize;
                                x::fmi3SerializedFMUStateSize(c, s, &mut size);
                                let mut buf = vec![0u8; size];
                                x::fmi3SerializeFMUState(c, s, buf.as_mut_ptr(), size);
                                if let Some(b) = buf.get_mut(*pos) {
                                    *b ^= *flip;
                                }
                                let mut r: *mut c_void = std::ptr::null_mut();
                                let st2 = x::fmi3DeserializeFMUState(c, buf.as_ptr(), size, &mut r);
                                if st2 == Status::Ok {
                                    x::fmi3SetFMUState(c, r);
                                    x::fmi3FreeFMUState(c, &mut r);
                                } else if *flip == 0 || *pos >= size {
                                    return Err(format!("op {k}: an intact blob was refused"));
                                }
                                x::fmi3FreeFMUState(c, &mut s);
                            }
                            st
                        }
                    };
                    if !ok(st) {
                        x::fmi3FreeInstance(c);
                        return Err(format!("op {k} {o:?} returned {st:?}"));
                    }
                }
                x::fmi3FreeInstance(c);
            }
            Ok(evaluated)
        }

        proptest! {
            #![proptest_config(ProptestConfig { cases: fuzz_cases(), ..ProptestConfig::default() })]
            #[test]
            fn random_fmi3_sequences_keep_the_invariants(ops in proptest::collection::vec(op3($krate::md::VARIABLES.len() as u32), 1..120)) {
                let r = run3(&ops);
                prop_assert!(r.is_ok(), "{}", r.unwrap_err());
            }
        }

        #[test]
        fn the_fmi3_fuzzer_steps_and_evaluates() {
            use proptest::strategy::ValueTree;
            let mut runner = proptest::test_runner::TestRunner::deterministic();
            let strat = proptest::collection::vec(op3($krate::md::VARIABLES.len() as u32), 1..120);
            let mut total = 0;
            for _ in 0..200 {
                if let Ok(tree) = strat.new_tree(&mut runner) {
                    total += run3(&tree.current()).unwrap_or(0);
                }
            }
            assert!(total > 200, "{total} steps and right-hand sides");
        }
    };
}
