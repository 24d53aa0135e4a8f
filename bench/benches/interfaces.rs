//! Criterion benchmarks of the interfaces, through the raw C ABI of the packaged binary (one
//! binary exports both standards): the plant's FMI 2.0 and FMI 3.0 Co-Simulation step, and its
//! Model Exchange right-hand side (set the states, get the derivatives) in both standards, next
//! to eq. (1) evaluated directly. The `fmi` crate cannot read the FMI 3.0 model descriptions
//! (README, Interfaces), so the symbols are called directly, the same way for both standards.
#![allow(
    unsafe_code,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::missing_safety_doc,
    clippy::indexing_slicing
)]

use criterion::{Criterion, criterion_group, criterion_main};
use heli::Vec2;
use heli::plant::{Coefficients, PlantParams};
use libloading::{Library, Symbol};
use std::ffi::{c_char, c_int, c_void};
use std::hint::black_box;
use std::io::Read;
use std::path::{Path, PathBuf};

const H: f64 = 1e-3;
const VP: u32 = 4;

fn fmu(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../target/fmu")
        .join(rel)
}

/// The binary and the FMI 2.0 GUID / FMI 3.0 token of the plant.
fn extract() -> (PathBuf, String, String) {
    let dir = std::env::temp_dir().join(format!("heli2dof-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let read = |path: PathBuf, name: &str| {
        let mut z =
            zip::ZipArchive::new(std::fs::File::open(&path).expect("run `cargo xtask fmus` first"))
                .unwrap();
        let mut out = Vec::new();
        z.by_name(name).unwrap().read_to_end(&mut out).unwrap();
        out
    };
    let so = dir.join("plant.so");
    std::fs::write(
        &so,
        read(
            fmu("fmi3/Heli2DofPlant.fmu"),
            "binaries/x86_64-linux/Heli2DofPlant.so",
        ),
    )
    .unwrap();
    let attr = |xml: Vec<u8>, key: &str| {
        let text = String::from_utf8(xml).unwrap();
        let start = text.find(&format!("{key}=\"")).unwrap() + key.len() + 2;
        text[start..start + 38].to_owned()
    };
    let guid = attr(
        read(fmu("Heli2DofPlant.fmu"), "modelDescription.xml"),
        "guid",
    );
    let token = attr(
        read(fmu("fmi3/Heli2DofPlant.fmu"), "modelDescription.xml"),
        "instantiationToken",
    );
    (so, guid, token)
}

#[repr(C)]
struct Callbacks2 {
    logger: Option<unsafe extern "C" fn()>,
    allocate: *const c_void,
    free: *const c_void,
    step_finished: *const c_void,
    env: *mut c_void,
}

unsafe extern "C" fn quiet() {}

type Inst2 = unsafe extern "C" fn(
    *const c_char,
    c_int,
    *const c_char,
    *const c_char,
    *const Callbacks2,
    c_int,
    c_int,
) -> *mut c_void;
type Setup2 = unsafe extern "C" fn(*mut c_void, c_int, f64, f64, c_int, f64) -> c_int;
type Unary = unsafe extern "C" fn(*mut c_void) -> c_int;
type SetReal2 = unsafe extern "C" fn(*mut c_void, *const u32, usize, *const f64) -> c_int;
type DoStep2 = unsafe extern "C" fn(*mut c_void, f64, f64, c_int) -> c_int;
type States = unsafe extern "C" fn(*mut c_void, *const f64, usize) -> c_int;
type Derivs = unsafe extern "C" fn(*mut c_void, *mut f64, usize) -> c_int;
type Disc2 = unsafe extern "C" fn(*mut c_void, *mut [u8; 40]) -> c_int;
type Log3 = unsafe extern "C" fn(*mut c_void, c_int, *const c_char, *const c_char);
type InstCs3 = unsafe extern "C" fn(
    *const c_char,
    *const c_char,
    *const c_char,
    u8,
    u8,
    u8,
    u8,
    *const u32,
    usize,
    *mut c_void,
    Option<Log3>,
    *const c_void,
) -> *mut c_void;
type InstMe3 = unsafe extern "C" fn(
    *const c_char,
    *const c_char,
    *const c_char,
    u8,
    u8,
    *mut c_void,
    Option<Log3>,
) -> *mut c_void;
type Init3 = unsafe extern "C" fn(*mut c_void, u8, f64, f64, u8, f64) -> c_int;
type SetF64 = unsafe extern "C" fn(*mut c_void, *const u32, usize, *const f64, usize) -> c_int;
type DoStep3 =
    unsafe extern "C" fn(*mut c_void, f64, f64, u8, *mut u8, *mut u8, *mut u8, *mut f64) -> c_int;
type Disc3 = unsafe extern "C" fn(
    *mut c_void,
    *mut u8,
    *mut u8,
    *mut u8,
    *mut u8,
    *mut u8,
    *mut f64,
) -> c_int;

fn sym<'a, T>(lib: &'a Library, name: &str) -> Symbol<'a, T> {
    unsafe { lib.get(name.as_bytes()).unwrap() }
}

fn benches(c: &mut Criterion) {
    let (so, guid, token) = extract();
    let lib = unsafe { Library::new(&so).unwrap() };
    let guid = std::ffi::CString::new(guid).unwrap();
    let token = std::ffi::CString::new(token).unwrap();
    let hover = heli::plant::hover_voltages(&PlantParams::NOMINAL, 0.0).unwrap();
    let cb = Callbacks2 {
        logger: Some(quiet),
        allocate: std::ptr::null(),
        free: std::ptr::null(),
        step_finished: std::ptr::null(),
        env: std::ptr::null_mut(),
    };
    let u_vr = [VP, VP + 1];
    unsafe {
        // FMI 2.0 and FMI 3.0 Co-Simulation: SetReal/SetFloat64(Vp, Vy) + DoStep at 1 ms.
        let inst2: Symbol<Inst2> = sym(&lib, "fmi2Instantiate");
        let setup2: Symbol<Setup2> = sym(&lib, "fmi2SetupExperiment");
        let enter2: Symbol<Unary> = sym(&lib, "fmi2EnterInitializationMode");
        let exit2: Symbol<Unary> = sym(&lib, "fmi2ExitInitializationMode");
        let set2: Symbol<SetReal2> = sym(&lib, "fmi2SetReal");
        let step2: Symbol<DoStep2> = sym(&lib, "fmi2DoStep");
        let p2 = inst2(
            c"b2".as_ptr(),
            1,
            guid.as_ptr(),
            std::ptr::null(),
            &cb,
            0,
            0,
        );
        assert!(!p2.is_null());
        assert_eq!(setup2(p2, 0, 0.0, 0.0, 0, 0.0), 0);
        assert_eq!(enter2(p2), 0);
        assert_eq!(exit2(p2), 0);
        let mut t = 0.0;
        c.bench_function(
            "interfaces: FMI 2 CS plant SetReal(Vp,Vy) + DoStep(1 ms)",
            |b| {
                b.iter(|| {
                    assert_eq!(set2(p2, u_vr.as_ptr(), 2, hover.as_ptr()), 0);
                    assert_eq!(step2(p2, t, H, 1), 0);
                    t += H;
                })
            },
        );
        let inst3: Symbol<InstCs3> = sym(&lib, "fmi3InstantiateCoSimulation");
        let init3: Symbol<Init3> = sym(&lib, "fmi3EnterInitializationMode");
        let exit3: Symbol<Unary> = sym(&lib, "fmi3ExitInitializationMode");
        let set3: Symbol<SetF64> = sym(&lib, "fmi3SetFloat64");
        let step3: Symbol<DoStep3> = sym(&lib, "fmi3DoStep");
        let p3 = inst3(
            c"b3".as_ptr(),
            token.as_ptr(),
            std::ptr::null(),
            0,
            0,
            0,
            0,
            std::ptr::null(),
            0,
            std::ptr::null_mut(),
            None,
            std::ptr::null(),
        );
        assert!(!p3.is_null());
        assert_eq!(init3(p3, 0, 0.0, 0.0, 0, 0.0), 0);
        assert_eq!(exit3(p3), 0);
        let (mut a, mut bb, mut e, mut last) = (0u8, 0u8, 0u8, 0.0);
        let mut t3 = 0.0;
        c.bench_function(
            "interfaces: FMI 3 CS plant SetFloat64(Vp,Vy) + DoStep(1 ms)",
            |b| {
                b.iter(|| {
                    assert_eq!(set3(p3, u_vr.as_ptr(), 2, hover.as_ptr(), 2), 0);
                    assert_eq!(step3(p3, t3, H, 1, &mut a, &mut bb, &mut e, &mut last), 0);
                    t3 += H;
                })
            },
        );

        // Model Exchange right-hand side: SetContinuousStates + GetDerivatives.
        // The four mechanical states and the two motor-lag states (inert with the lag off; the
        // plant has six states since the lag exists).
        let x = [0.1, 0.2, 0.3, -0.4, 0.0, 0.0];
        let mut dx = [0.0; 6];
        let m2 = inst2(
            c"m2".as_ptr(),
            0,
            guid.as_ptr(),
            std::ptr::null(),
            &cb,
            0,
            0,
        );
        assert!(!m2.is_null());
        assert_eq!(setup2(m2, 0, 0.0, 0.0, 0, 0.0), 0);
        assert_eq!(enter2(m2), 0);
        assert_eq!(exit2(m2), 0);
        let disc2: Symbol<Disc2> = sym(&lib, "fmi2NewDiscreteStates");
        let mut info = [0u8; 40];
        assert_eq!(disc2(m2, &mut info), 0);
        let ct2: Symbol<Unary> = sym(&lib, "fmi2EnterContinuousTimeMode");
        assert_eq!(ct2(m2), 0);
        assert_eq!(set2(m2, u_vr.as_ptr(), 2, hover.as_ptr()), 0);
        let sx2: Symbol<States> = sym(&lib, "fmi2SetContinuousStates");
        let gd2: Symbol<Derivs> = sym(&lib, "fmi2GetDerivatives");
        c.bench_function(
            "interfaces: FMI 2 ME plant SetContinuousStates + GetDerivatives",
            |b| {
                b.iter(|| {
                    assert_eq!(sx2(m2, black_box(x.as_ptr()), 6), 0);
                    assert_eq!(gd2(m2, dx.as_mut_ptr(), 6), 0);
                    black_box(dx);
                })
            },
        );
        c.bench_function(
            "interfaces: FMI 2 ME plant GetDerivatives alone (no recalculation)",
            |b| {
                b.iter(|| {
                    assert_eq!(gd2(m2, dx.as_mut_ptr(), 6), 0);
                    black_box(dx);
                })
            },
        );
        c.bench_function(
            "interfaces: FMI 2 ME plant SetContinuousStates alone",
            |b| {
                b.iter(|| {
                    assert_eq!(sx2(m2, black_box(x.as_ptr()), 6), 0);
                })
            },
        );
        let instm3: Symbol<InstMe3> = sym(&lib, "fmi3InstantiateModelExchange");
        let m3 = instm3(
            c"m3".as_ptr(),
            token.as_ptr(),
            std::ptr::null(),
            0,
            0,
            std::ptr::null_mut(),
            None,
        );
        assert!(!m3.is_null());
        assert_eq!(init3(m3, 0, 0.0, 0.0, 0, 0.0), 0);
        assert_eq!(exit3(m3), 0);
        let disc3: Symbol<Disc3> = sym(&lib, "fmi3UpdateDiscreteStates");
        let (mut f1, mut f2, mut f3, mut f4, mut f5, mut tn) = (0u8, 0u8, 0u8, 0u8, 0u8, 0.0);
        assert_eq!(
            disc3(m3, &mut f1, &mut f2, &mut f3, &mut f4, &mut f5, &mut tn),
            0
        );
        let ct3: Symbol<Unary> = sym(&lib, "fmi3EnterContinuousTimeMode");
        assert_eq!(ct3(m3), 0);
        assert_eq!(set3(m3, u_vr.as_ptr(), 2, hover.as_ptr(), 2), 0);
        let sx3: Symbol<States> = sym(&lib, "fmi3SetContinuousStates");
        let gd3: Symbol<Derivs> = sym(&lib, "fmi3GetContinuousStateDerivatives");
        c.bench_function(
            "interfaces: FMI 3 ME plant SetContinuousStates + GetContinuousStateDerivatives",
            |b| {
                b.iter(|| {
                    assert_eq!(sx3(m3, black_box(x.as_ptr()), 6), 0);
                    assert_eq!(gd3(m3, dx.as_mut_ptr(), 6), 0);
                    black_box(dx);
                })
            },
        );
    }
    // Eq. (1) written directly: the floor of the plant's right-hand side.
    let k = Coefficients::of(&PlantParams::NOMINAL);
    c.bench_function("interfaces: eq. (1) evaluated directly (no FMI)", |b| {
        b.iter(|| {
            let a = black_box(&k).acceleration(
                &Vec2::new(0.1, 0.2),
                black_box(&Vec2::new(0.3, -0.4)),
                &Vec2::new(hover[0], hover[1]),
                &Vec2::zeros(),
            );
            black_box(a);
        })
    });
}

criterion_group!(name = interfaces; config = Criterion::default().sample_size(50).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2)); targets = benches);
criterion_main!(interfaces);
