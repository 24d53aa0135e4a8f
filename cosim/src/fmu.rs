//! One packaged FMU, addressed by variable name: its binary unpacked alone and loaded once,
//! called through function pointers resolved once per FMU.
//!
//! A general importer (the `fmi` crate, which the runner used before) unpacks the whole archive
//! into a temporary folder that lives as long as the import, resolves every symbol again for
//! each instance and wraps each call (a length assertion, a symbol behind a `Result`, a status
//! conversion). Here a call is the function pointer and one comparison of the status, and only
//! the binary (and any resources) is unpacked, into a folder that is gone as soon as the binary is
//! loaded: a process that is killed (a Dask worker at a cluster's close, Ctrl-C twice) leaves
//! nothing in the temporary directory.
#![allow(unsafe_code)]

use fmi_md::{Kind, ModelDescription};
use std::collections::BTreeMap;
use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::io::Read;
use std::path::{Path, PathBuf};
use toml::Value;

/// FMI 2.0's C types (fmi2TypesPlatform.h, fmi2FunctionTypes.h), as far as the runner uses them.
mod c {
    use std::ffi::{c_char, c_int, c_void};

    pub type Component = *mut c_void;
    pub type Status = c_int;
    pub type Boolean = c_int;
    pub const WARNING: Status = 1;
    pub const DISCARD: Status = 2;
    pub const ERROR: Status = 3;
    pub const FATAL: Status = 4;
    pub const PENDING: Status = 5;
    pub const CO_SIMULATION: c_int = 1;

    pub type Logger =
        unsafe extern "C" fn(*mut c_void, *const c_char, Status, *const c_char, *const c_char, ...);

    /// `fmi2CallbackFunctions`.
    #[repr(C)]
    pub struct CallbackFunctions {
        pub logger: Logger,
        pub allocate_memory: unsafe extern "C" fn(usize, usize) -> *mut c_void,
        pub free_memory: unsafe extern "C" fn(*mut c_void),
        pub step_finished: Option<unsafe extern "C" fn(*mut c_void, Status)>,
        pub component_environment: *mut c_void,
    }

    /// What `heli_cosim_logger` (csrc/logger.c) finds behind `componentEnvironment`.
    #[repr(C)]
    pub struct LogSink {
        pub sink: unsafe extern "C" fn(Status, *const c_char, *const c_char),
    }

    unsafe extern "C" {
        /// csrc/logger.c: formats the FMU's message and calls the `LogSink` it is given.
        pub fn heli_cosim_logger(
            env: *mut c_void,
            instance: *const c_char,
            status: Status,
            category: *const c_char,
            message: *const c_char,
            ...
        );
    }
}

thread_local! {
    /// The last warning or error an FMU logged on this thread, for the message of a failed call.
    static LAST_LOG: std::cell::RefCell<Option<String>> = const { std::cell::RefCell::new(None) };
}

/// Where the C logger delivers a formatted message. Keeps the last warning, discard, error or
/// fatal message (an FMU logs on the thread that called it), so that a failed call can say what
/// the FMU said about it; plain information is dropped. Never unwinds into the FMU.
unsafe extern "C" fn keep_last(status: c::Status, _category: *const c_char, text: *const c_char) {
    if !(c::WARNING..=c::FATAL).contains(&status) || text.is_null() {
        return;
    }
    // SAFETY: the C logger passes a NUL-terminated string that lives for this call.
    let text = unsafe { CStr::from_ptr(text) }
        .to_string_lossy()
        .into_owned();
    let _ = LAST_LOG.try_with(|l| {
        if let Ok(mut l) = l.try_borrow_mut() {
            *l = Some(text);
        }
    });
}

static LOG_SINK: c::LogSink = c::LogSink { sink: keep_last };

/// The FMU's last logged warning or error since the previous call, if any.
fn take_log() -> String {
    LAST_LOG
        .with(|l| l.borrow_mut().take())
        .map(|m| format!("; FMU log: {m}"))
        .unwrap_or_default()
}

/// `fmi2Get{Real,Integer,Boolean}` and their setters: component, references, count, values.
type Getter<T> = unsafe extern "C" fn(c::Component, *const u32, usize, *mut T) -> c::Status;
type Setter<T> = unsafe extern "C" fn(c::Component, *const u32, usize, *const T) -> c::Status;

/// The FMI 2.0 functions the runner calls, as the standard's C signatures.
#[derive(Clone, Copy)]
struct Api {
    instantiate: unsafe extern "C" fn(
        *const c_char,
        c_int,
        *const c_char,
        *const c_char,
        *const c::CallbackFunctions,
        c::Boolean,
        c::Boolean,
    ) -> c::Component,
    free_instance: unsafe extern "C" fn(c::Component),
    setup_experiment:
        unsafe extern "C" fn(c::Component, c::Boolean, f64, f64, c::Boolean, f64) -> c::Status,
    enter_initialization_mode: unsafe extern "C" fn(c::Component) -> c::Status,
    exit_initialization_mode: unsafe extern "C" fn(c::Component) -> c::Status,
    get_real: Getter<f64>,
    set_real: Setter<f64>,
    get_integer: Getter<i32>,
    set_integer: Setter<i32>,
    get_boolean: Getter<i32>,
    set_boolean: Setter<i32>,
    do_step: unsafe extern "C" fn(c::Component, f64, f64, c::Boolean) -> c::Status,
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

/// An imported FMU: its binary loaded once, instantiated per run.
pub struct Fmu {
    pub path: PathBuf,
    pub id: String,
    pub md: ModelDescription,
    api: Api,
    guid: CString,
    resources: CString,
    /// Handed to every instance, which may keep the pointer for its whole life (FMI 2.0,
    /// section 2.1.5): boxed so that it never moves.
    callbacks: Box<c::CallbackFunctions>,
    // Declared after `api`, whose pointers it keeps valid, and before `_unpacked`: a loaded
    // Windows DLL cannot be deleted.
    _lib: libloading::Library,
    /// The unpacked binary and resources, when they must outlive the load (see `unpack`).
    _unpacked: Option<tempfile::TempDir>,
}

// SAFETY: the callbacks are plain function pointers and a pointer to a static sink, the library
// handle and the function pointers may be used from any thread, and an FMI 2.0 binary may have
// instances on several threads at once (each instance on one thread at a time, which `Slave`'s
// `&mut self` calls ensure).
unsafe impl Send for Fmu {}
// SAFETY: as for `Send`; `Fmu`'s own methods only read.
unsafe impl Sync for Fmu {}

/// FMI 2.0's folder of binaries for the platform this runner was built for.
fn platform_folder() -> Result<&'static str, String> {
    use std::env::consts::{ARCH, OS};
    match (OS, ARCH) {
        ("linux", "x86_64") => Ok("linux64"),
        ("linux", "x86") => Ok("linux32"),
        ("windows", "x86_64") => Ok("win64"),
        ("windows", "x86") => Ok("win32"),
        ("macos", "x86_64") => Ok("darwin64"),
        (os, arch) => Err(format!(
            "FMI 2.0 defines no binaries folder for {os} on {arch}"
        )),
    }
}

/// A `file:` URI of an absolute path (RFC 8089), for `fmuResourceLocation`: every byte but the
/// unreserved ones and `/` percent-encoded.
fn file_uri(path: &Path) -> String {
    let s = path.to_string_lossy().replace('\\', "/");
    let mut out = String::from(if s.starts_with('/') {
        "file://"
    } else {
        "file:///"
    });
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/:".contains(&b) {
            out.push(char::from(b));
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

/// What `load` takes from an archive: the model description, and the binary (and the
/// resources, if any) unpacked into a new temporary folder.
struct Unpacked {
    md: ModelDescription,
    dir: tempfile::TempDir,
    binary: PathBuf,
    has_resources: bool,
}

fn unpack(path: &Path, root: &Path) -> Result<Unpacked, String> {
    let at = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let f = std::fs::File::open(path).map_err(|e| at(&e))?;
    let mut z = zip::ZipArchive::new(f).map_err(|e| at(&e))?;
    let mut xml = String::new();
    z.by_name("modelDescription.xml")
        .map_err(|e| at(&format!("modelDescription.xml: {e}")))?
        .read_to_string(&mut xml)
        .map_err(|e| at(&e))?;
    let md = fmi_md::parse_rendered(&xml).map_err(|e| at(&e))?;
    let binary = format!(
        "binaries/{}/{}{}",
        platform_folder().map_err(|e| at(&e))?,
        md.model_identifier,
        std::env::consts::DLL_SUFFIX
    );
    let dir = tempfile::Builder::new()
        .prefix("heli2dof-fmu-")
        .tempdir_in(root)
        .map_err(|e| at(&format!("a temporary folder in {}: {e}", root.display())))?;
    let mut has_resources = false;
    let mut found = false;
    for i in 0..z.len() {
        let mut entry = z.by_index(i).map_err(|e| at(&e))?;
        let name = entry.name().to_owned();
        let wanted = name == binary || (name.starts_with("resources/") && !entry.is_dir());
        if !wanted {
            continue;
        }
        // An entry whose name climbs out of the folder (`..`, an absolute path) is refused.
        let rel = entry
            .enclosed_name()
            .ok_or_else(|| at(&format!("{name}: not a path inside the archive")))?;
        let out = dir.path().join(rel);
        if let Some(parent) = out.parent() {
            std::fs::create_dir_all(parent)
                .map_err(|e| at(&format!("{}: {e}", parent.display())))?;
        }
        let mut file =
            std::fs::File::create(&out).map_err(|e| at(&format!("{}: {e}", out.display())))?;
        std::io::copy(&mut entry, &mut file).map_err(|e| at(&format!("{name}: {e}")))?;
        found |= name == binary;
        has_resources |= name != binary;
    }
    if !found {
        return Err(at(&format!("the archive has no {binary}")));
    }
    Ok(Unpacked {
        md,
        binary: dir.path().join(&binary),
        dir,
        has_resources,
    })
}

/// FMI 2.0's `allocateMemory` (which the standard requires to be given, even to an FMU that
/// allocates nothing through it).
unsafe extern "C" fn allocate(n: usize, size: usize) -> *mut c_void {
    // SAFETY: calloc accepts any counts and returns null when it cannot allocate.
    unsafe { libc::calloc(n, size) }
}

unsafe extern "C" fn free(p: *mut c_void) {
    // SAFETY: `p` came from `allocate` (or is null), as the standard requires of the FMU.
    unsafe { libc::free(p) }
}

impl Fmu {
    /// Load the FMU at `path`, unpacking its binary into the system's temporary directory.
    pub fn load(path: &Path) -> Result<Self, String> {
        Self::load_unpacking_in(path, &std::env::temp_dir())
    }

    /// Load the FMU at `path`, unpacking its binary into a new folder in `root`.
    pub fn load_unpacking_in(path: &Path, root: &Path) -> Result<Self, String> {
        let at = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
        let u = unpack(path, root)?;
        // SAFETY: loading an FMU's binary runs its initializers; an FMU is code the user chose
        // to run, as in every FMI host.
        let lib = unsafe { libloading::Library::new(&u.binary) }
            .map_err(|e| at(&format!("{}: {e}", u.binary.display())))?;
        let api = Api::resolve(&lib).map_err(|e| at(&e))?;
        let guid = CString::new(u.md.guid.as_bytes()).map_err(|e| at(&e))?;
        let resources =
            CString::new(file_uri(&u.dir.path().join("resources"))).map_err(|e| at(&e))?;
        // A loaded binary stays mapped after its file is gone (not so on Windows): without
        // resources to read, nothing needs the folder any more, and a process that dies without
        // unwinding then leaves nothing behind.
        let keep = u.has_resources || cfg!(windows);
        let unpacked = if keep {
            Some(u.dir)
        } else {
            u.dir
                .close()
                .map_err(|e| at(&format!("removing the unpacked binary: {e}")))?;
            None
        };
        let callbacks = Box::new(c::CallbackFunctions {
            logger: c::heli_cosim_logger,
            allocate_memory: allocate,
            free_memory: free,
            step_finished: None,
            component_environment: std::ptr::from_ref(&LOG_SINK).cast_mut().cast(),
        });
        Ok(Self {
            path: path.to_owned(),
            id: u.md.model_identifier.clone(),
            md: u.md,
            api,
            guid,
            resources,
            callbacks,
            _lib: lib,
            _unpacked: unpacked,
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
                c::CO_SIMULATION,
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
    component: c::Component,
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
fn status_name(s: c::Status) -> String {
    match s {
        c::DISCARD => "fmi2Discard".into(),
        c::ERROR => "fmi2Error".into(),
        c::FATAL => "fmi2Fatal".into(),
        c::PENDING => "fmi2Pending".into(),
        other => format!("status {other}"),
    }
}

/// A failed call's message, out of line: the coupling loop's calls then carry no formatting.
#[cold]
#[inline(never)]
fn failed(slave: &Slave<'_>, call: &str, status: c::Status) -> String {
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
        if status <= c::WARNING {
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
