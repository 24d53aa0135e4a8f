//! One packaged FMU, addressed by variable name: unpacked by the `fmi` crate, called through
//! function pointers resolved once per FMU.
//!
//! The `fmi` crate resolves every symbol again for each instance and wraps each call (a length
//! assertion, a symbol behind a `Result`, a status conversion); in a coupling loop of seven
//! calls per point that was about 190 instructions, a sixth of what the FMUs' own layer costs.
//! Here a call is the function pointer and one comparison of the status.
#![allow(unsafe_code)]

use fmi::fmi2::import::Fmi2Import;
use fmi::traits::FmiImport;
use fmi_md::{Kind, ModelDescription};
use fmi_sys::fmi2 as c;
use std::collections::BTreeMap;
use std::ffi::CString;
use std::io::Read;
use std::path::{Path, PathBuf};
use toml::Value;

thread_local! {
    /// The last warning or error an FMU logged on this thread, for the message of a failed call.
    static LAST_LOG: std::cell::RefCell<Option<String>> = const { std::cell::RefCell::new(None) };
}

/// `fmi-sys`'s C logger (the FMU's variadic callback) hands its messages to the `log` facade; this keeps the last warning
/// or error so that a failed call can say what the FMU said about it.
struct KeepLast;

impl log::Log for KeepLast {
    fn enabled(&self, m: &log::Metadata<'_>) -> bool {
        m.level() <= log::Level::Warn
    }

    fn log(&self, r: &log::Record<'_>) {
        if self.enabled(r.metadata()) {
            let text = format!("{}", r.args());
            LAST_LOG.with(|l| *l.borrow_mut() = Some(text));
        }
    }

    fn flush(&self) {}
}

static KEEP_LAST: KeepLast = KeepLast;

/// Keep FMU log messages for error messages (once per process; a no-op if another logger is set).
pub fn keep_fmu_log() {
    if log::set_logger(&KEEP_LAST).is_ok() {
        log::set_max_level(log::LevelFilter::Warn);
    }
}

/// The FMU's last logged warning or error since the previous call, if any.
fn take_log() -> String {
    LAST_LOG
        .with(|l| l.borrow_mut().take())
        .map(|m| format!("; FMU log: {m}"))
        .unwrap_or_default()
}

/// `fmi2Get{Real,Integer,Boolean}` and their setters: component, references, count, values.
type Getter<T> = unsafe extern "C" fn(c::fmi2Component, *const u32, usize, *mut T) -> c::fmi2Status;
type Setter<T> =
    unsafe extern "C" fn(c::fmi2Component, *const u32, usize, *const T) -> c::fmi2Status;

/// The FMI 2.0 functions the runner calls, as the standard's C signatures.
#[derive(Clone, Copy)]
struct Api {
    instantiate: unsafe extern "C" fn(
        c::fmi2String,
        c::fmi2Type,
        c::fmi2String,
        c::fmi2String,
        *const c::fmi2CallbackFunctions,
        c::fmi2Boolean,
        c::fmi2Boolean,
    ) -> c::fmi2Component,
    free_instance: unsafe extern "C" fn(c::fmi2Component),
    setup_experiment: unsafe extern "C" fn(
        c::fmi2Component,
        c::fmi2Boolean,
        c::fmi2Real,
        c::fmi2Real,
        c::fmi2Boolean,
        c::fmi2Real,
    ) -> c::fmi2Status,
    enter_initialization_mode: unsafe extern "C" fn(c::fmi2Component) -> c::fmi2Status,
    exit_initialization_mode: unsafe extern "C" fn(c::fmi2Component) -> c::fmi2Status,
    get_real: Getter<f64>,
    set_real: Setter<f64>,
    get_integer: Getter<i32>,
    set_integer: Setter<i32>,
    get_boolean: Getter<i32>,
    set_boolean: Setter<i32>,
    do_step: unsafe extern "C" fn(c::fmi2Component, f64, f64, c::fmi2Boolean) -> c::fmi2Status,
}

/// A symbol of `lib` as a plain function pointer of type `F`.
///
/// # Safety
/// `F` must be the symbol's C signature, and the pointer must not be called after `lib` is
/// dropped (`Fmu` keeps both, and every instance borrows its `Fmu`).
unsafe fn symbol<F: Copy>(lib: &libloading::Library, name: &str) -> Result<F, String> {
    let c_name = format!("{name}\0");
    // SAFETY: as the function's contract says.
    unsafe { lib.get::<F>(c_name.as_bytes()) }
        .map(|s| *s)
        .map_err(|e| format!("the binary does not export {name}: {e}"))
}

impl Api {
    fn resolve(lib: &libloading::Library) -> Result<Self, String> {
        // SAFETY: each type below is the FMI 2.0 signature of the symbol it is resolved from.
        unsafe {
            Ok(Self {
                instantiate: symbol(lib, "fmi2Instantiate")?,
                free_instance: symbol(lib, "fmi2FreeInstance")?,
                setup_experiment: symbol(lib, "fmi2SetupExperiment")?,
                enter_initialization_mode: symbol(lib, "fmi2EnterInitializationMode")?,
                exit_initialization_mode: symbol(lib, "fmi2ExitInitializationMode")?,
                get_real: symbol(lib, "fmi2GetReal")?,
                set_real: symbol(lib, "fmi2SetReal")?,
                get_integer: symbol(lib, "fmi2GetInteger")?,
                set_integer: symbol(lib, "fmi2SetInteger")?,
                get_boolean: symbol(lib, "fmi2GetBoolean")?,
                set_boolean: symbol(lib, "fmi2SetBoolean")?,
                do_step: symbol(lib, "fmi2DoStep")?,
            })
        }
    }
}

/// An imported FMU: extracted once, its binary loaded once, instantiated per run.
pub struct Fmu {
    pub path: PathBuf,
    pub id: String,
    pub md: ModelDescription,
    api: Api,
    guid: CString,
    resources: CString,
    /// Handed to every instance, which may keep the pointer for its whole life (FMI 2.0,
    /// section 2.1.5): boxed so that it never moves.
    callbacks: Box<c::fmi2CallbackFunctions>,
    // Declared after `api`, whose pointers it keeps valid, and before `_import`, whose
    // temporary folder holds the binary.
    _lib: libloading::Library,
    _import: Fmi2Import,
}

// SAFETY: the callbacks are plain function pointers and a null environment, the library handle
// and the function pointers may be used from any thread, and an FMI 2.0 binary may have
// instances on several threads at once (each instance on one thread at a time, which `Slave`'s
// `&mut self` calls ensure).
unsafe impl Send for Fmu {}
// SAFETY: as for `Send`; `Fmu`'s own methods only read.
unsafe impl Sync for Fmu {}

fn read_description(path: &Path) -> Result<ModelDescription, String> {
    let f = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut z = zip::ZipArchive::new(f).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut xml = String::new();
    z.by_name("modelDescription.xml")
        .map_err(|e| format!("{}: {e}", path.display()))?
        .read_to_string(&mut xml)
        .map_err(|e| e.to_string())?;
    fmi_md::parse_rendered(&xml)
}

/// FMI 2.0's `allocateMemory` (which the standard requires to be given, even to an FMU that
/// allocates nothing through it).
unsafe extern "C" fn allocate(n: usize, size: usize) -> *mut std::ffi::c_void {
    // SAFETY: calloc accepts any counts and returns null when it cannot allocate.
    unsafe { libc::calloc(n, size) }
}

unsafe extern "C" fn free(p: *mut std::ffi::c_void) {
    // SAFETY: `p` came from `allocate` (or is null), as the standard requires of the FMU.
    unsafe { libc::free(p) }
}

impl Fmu {
    pub fn load(path: &Path) -> Result<Self, String> {
        keep_fmu_log();
        let at = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
        let md = read_description(path)?;
        let import: Fmi2Import = fmi::import::from_path(path).map_err(|e| at(&e))?;
        let binary = import.archive_path().join(
            import
                .shared_lib_path(&md.model_identifier)
                .map_err(|e| at(&e))?,
        );
        // SAFETY: loading an FMU's binary runs its initializers; an FMU is code the user chose
        // to run, as in every FMI host.
        let lib = unsafe { libloading::Library::new(&binary) }
            .map_err(|e| at(&format!("{}: {e}", binary.display())))?;
        let api = Api::resolve(&lib).map_err(|e| at(&e))?;
        let guid = CString::new(md.guid.as_bytes()).map_err(|e| at(&e))?;
        let resources =
            CString::new(import.canonical_resource_path_string()).map_err(|e| at(&e))?;
        let callbacks = Box::new(c::fmi2CallbackFunctions {
            logger: Some(c::logger::callback_logger_handler),
            allocateMemory: Some(allocate),
            freeMemory: Some(free),
            stepFinished: None,
            componentEnvironment: std::ptr::null_mut(),
        });
        Ok(Self {
            path: path.to_owned(),
            id: md.model_identifier.clone(),
            md,
            api,
            guid,
            resources,
            callbacks,
            _lib: lib,
            _import: import,
        })
    }

    pub fn vr(&self, name: &str) -> Result<u32, String> {
        self.md
            .variables
            .iter()
            .find(|v| v.name == name)
            .map(|v| v.vr)
            .ok_or_else(|| format!("{} has no variable {name:?}", self.id))
    }

    pub fn vrs(&self, names: &[&str]) -> Result<Vec<u32>, String> {
        names.iter().map(|n| self.vr(n)).collect()
    }

    pub fn start(&self, name: &str) -> Result<f64, String> {
        let v = self
            .md
            .variables
            .iter()
            .find(|v| v.name == name)
            .ok_or_else(|| format!("{} has no variable {name:?}", self.id))?;
        fmi_md::start_f64(v)?.ok_or_else(|| format!("{}.{name} has no start value", self.id))
    }

    pub fn instantiate(&self, name: &str) -> Result<Slave<'_>, String> {
        // A message from an earlier instance must not explain this one's failure.
        let _ = take_log();
        let c_name = CString::new(name).map_err(|e| format!("{}: instance name: {e}", self.id))?;
        // SAFETY: every pointer is a NUL-terminated string or the boxed callbacks, all owned by
        // `self`, which outlives the instance (`Slave` borrows it); the name is copied by the FMU.
        let component = unsafe {
            (self.api.instantiate)(
                c_name.as_ptr(),
                c::fmi2Type_fmi2CoSimulation,
                self.guid.as_ptr(),
                self.resources.as_ptr(),
                &*self.callbacks,
                0,
                0,
            )
        };
        if component.is_null() {
            return Err(format!(
                "{}: fmi2Instantiate returned NULL{}",
                self.id,
                take_log()
            ));
        }
        Ok(Slave {
            fmu: self,
            api: self.api,
            component,
            name: name.to_owned(),
            time: 0.0,
        })
    }
}

/// A running instance. Every failing call becomes an error naming the FMU, the call and the time.
pub struct Slave<'a> {
    pub fmu: &'a Fmu,
    /// A copy of `fmu.api`: in the coupling loop each call then loads its function pointer from
    /// the instance the loop already holds, not through a second pointer that the compiler must
    /// reload after every call into the FMU.
    api: Api,
    component: c::fmi2Component,
    name: String,
    pub time: f64,
}

impl Drop for Slave<'_> {
    fn drop(&mut self) {
        // SAFETY: the component came from this FMU's fmi2Instantiate and is freed once, here.
        unsafe { (self.api.free_instance)(self.component) }
    }
}

/// A status's name, for messages.
fn status_name(s: c::fmi2Status) -> String {
    match s {
        c::fmi2Status_fmi2Discard => "fmi2Discard".into(),
        c::fmi2Status_fmi2Error => "fmi2Error".into(),
        c::fmi2Status_fmi2Fatal => "fmi2Fatal".into(),
        c::fmi2Status_fmi2Pending => "fmi2Pending".into(),
        other => format!("status {other}"),
    }
}

/// A failed call's message, out of line: the coupling loop's calls then carry no formatting.
#[cold]
#[inline(never)]
fn failed(slave: &Slave<'_>, call: &str, status: c::fmi2Status) -> String {
    format!(
        "{} ({}): {call} failed at t = {}: {}{}",
        slave.fmu.id,
        slave.name,
        slave.time,
        status_name(status),
        take_log()
    )
}

#[cold]
#[inline(never)]
fn lengths(slave: &Slave<'_>, call: &str, n: usize, m: usize) -> String {
    format!(
        "{} ({}): {call}: {n} value references but {m} values",
        slave.fmu.id, slave.name
    )
}

/// fmi2OK and fmi2Warning are success (the warning is in the log); anything else fails.
macro_rules! check {
    ($self:ident, $call:literal, $status:expr) => {{
        let status = $status;
        if status <= c::fmi2Status_fmi2Warning {
            Ok(())
        } else {
            Err(failed($self, $call, status))
        }
    }};
}

/// A call on arrays of references and values: refused here, before the FMU, if they differ in
/// length (the C function reads as many values as references).
macro_rules! array_call {
    ($self:ident, $call:literal, $f:ident, $vrs:ident, $vals:ident, $ptr:ident) => {{
        if $vrs.len() != $vals.len() {
            return Err(lengths($self, $call, $vrs.len(), $vals.len()));
        }
        // SAFETY: the component is live, both arrays hold `vrs.len()` elements.
        check!($self, $call, unsafe {
            (($self.api.$f)($self.component, $vrs.as_ptr(), $vrs.len(), $vals.$ptr()))
        })
    }};
}

impl Slave<'_> {
    pub fn setup(&mut self, stop: f64) -> Result<(), String> {
        // SAFETY: the component is live.
        check!(self, "fmi2SetupExperiment", unsafe {
            (self.api.setup_experiment)(self.component, 0, 0.0, 0.0, 1, stop)
        })
    }

    /// Set up without a stop time and initialize with start values (benchmarks step forever).
    pub fn inst_setup_unbounded(&mut self) {
        // SAFETY: the component is live.
        unsafe {
            (self.api.setup_experiment)(self.component, 0, 0.0, 0.0, 0, 0.0);
            (self.api.enter_initialization_mode)(self.component);
            (self.api.exit_initialization_mode)(self.component);
        }
    }

    pub fn enter_init(&mut self) -> Result<(), String> {
        // SAFETY: the component is live.
        check!(self, "fmi2EnterInitializationMode", unsafe {
            (self.api.enter_initialization_mode)(self.component)
        })
    }

    pub fn exit_init(&mut self) -> Result<(), String> {
        // SAFETY: the component is live.
        check!(self, "fmi2ExitInitializationMode", unsafe {
            (self.api.exit_initialization_mode)(self.component)
        })
    }

    // Inlined into the coupling loops: the call is then the FMU's own and the status check.
    #[inline(always)]
    pub fn get_real(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), String> {
        array_call!(self, "fmi2GetReal", get_real, vrs, out, as_mut_ptr)
    }

    #[inline(always)]
    pub fn set_real(&mut self, vrs: &[u32], vals: &[f64]) -> Result<(), String> {
        array_call!(self, "fmi2SetReal", set_real, vrs, vals, as_ptr)
    }

    #[inline(always)]
    pub fn get_integer(&mut self, vrs: &[u32], out: &mut [i32]) -> Result<(), String> {
        array_call!(self, "fmi2GetInteger", get_integer, vrs, out, as_mut_ptr)
    }

    #[inline]
    pub fn set_integer(&mut self, vrs: &[u32], vals: &[i32]) -> Result<(), String> {
        array_call!(self, "fmi2SetInteger", set_integer, vrs, vals, as_ptr)
    }

    #[inline(always)]
    pub fn get_boolean(&mut self, vrs: &[u32], out: &mut [i32]) -> Result<(), String> {
        array_call!(self, "fmi2GetBoolean", get_boolean, vrs, out, as_mut_ptr)
    }

    #[inline]
    pub fn set_boolean(&mut self, vrs: &[u32], vals: &[i32]) -> Result<(), String> {
        array_call!(self, "fmi2SetBoolean", set_boolean, vrs, vals, as_ptr)
    }

    #[inline(always)]
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        self.time = t;
        // SAFETY: the component is live.
        check!(self, "fmi2DoStep", unsafe {
            (self.api.do_step)(self.component, t, h, 1)
        })
    }

    /// Set variables by name: numbers for Reals and Integers, item names (or numbers) for
    /// Enumerations, booleans for Booleans.
    pub fn set_named(&mut self, values: &BTreeMap<String, Value>) -> Result<(), String> {
        for (name, value) in values {
            let v = self
                .fmu
                .md
                .variables
                .iter()
                .find(|v| &v.name == name)
                .ok_or_else(|| format!("{} has no variable {name:?}", self.fmu.id))?;
            let bad = || {
                format!(
                    "{}.{name}: value {value} does not fit a {:?}",
                    self.fmu.id, v.kind
                )
            };
            match v.kind {
                Kind::Real => {
                    let x = value
                        .as_float()
                        .or_else(|| value.as_integer().map(|i| i as f64))
                        .ok_or_else(bad)?;
                    self.set_real(&[v.vr], &[x])?;
                }
                Kind::Integer | Kind::Enumeration => {
                    let x = match value {
                        Value::Integer(i) => i32::try_from(*i).map_err(|_| bad())?,
                        Value::String(s) => {
                            let ty = self
                                .fmu
                                .md
                                .types
                                .iter()
                                .find(|t| Some(&t.name) == v.declared_type.as_ref())
                                .ok_or_else(bad)?;
                            let item = ty.items.iter().find(|i| &i.name == s).ok_or_else(bad)?;
                            i32::try_from(item.value).map_err(|_| bad())?
                        }
                        _ => return Err(bad()),
                    };
                    self.set_integer(&[v.vr], &[x])?;
                }
                Kind::Boolean => {
                    let b = value.as_bool().ok_or_else(bad)?;
                    self.set_boolean(&[v.vr], &[i32::from(b)])?;
                }
            }
        }
        Ok(())
    }
}
