//! One packaged FMU imported with the `fmi` crate, addressed by variable name.

use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common, InstanceCS};
use fmi::traits::FmiInstance;
use fmi_md::{Kind, ModelDescription};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use toml::Value;

thread_local! {
    /// The last warning or error an FMU logged on this thread, for the message of a failed call.
    static LAST_LOG: std::cell::RefCell<Option<String>> = const { std::cell::RefCell::new(None) };
}

/// The `fmi` crate hands an FMU's log messages to the `log` facade; this keeps the last warning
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

/// An imported FMU: extracted once, instantiated per run.
pub struct Fmu {
    pub path: PathBuf,
    pub id: String,
    pub md: ModelDescription,
    import: Fmi2Import,
}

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

impl Fmu {
    pub fn load(path: &Path) -> Result<Self, String> {
        keep_fmu_log();
        let md = read_description(path)?;
        let import: Fmi2Import =
            fmi::import::from_path(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(Self {
            path: path.to_owned(),
            id: md.model_identifier.clone(),
            md,
            import,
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
        let inst = self
            .import
            .instantiate_cs(name, false, false)
            .map_err(|e| format!("{}: fmi2Instantiate: {e}{}", self.id, take_log()))?;
        Ok(Slave {
            fmu: self,
            inst,
            time: 0.0,
        })
    }
}

/// A running instance. Every failing call becomes an error naming the FMU, the call and the time.
pub struct Slave<'a> {
    pub fmu: &'a Fmu,
    pub inst: InstanceCS,
    pub time: f64,
}

/// A failed call's message, out of line: the coupling loop's calls then carry no formatting.
#[cold]
#[inline(never)]
fn failed(slave: &Slave<'_>, call: &str, e: &dyn std::fmt::Debug) -> String {
    format!(
        "{} ({}): {call} failed at t = {}: {e:?}{}",
        slave.fmu.id,
        slave.inst.name(),
        slave.time,
        take_log()
    )
}

macro_rules! check {
    ($self:ident, $call:literal, $e:expr) => {
        match $e {
            Ok(_) => Ok(()),
            Err(e) => Err(failed($self, $call, &e)),
        }
    };
}

impl Slave<'_> {
    pub fn setup(&mut self, stop: f64) -> Result<(), String> {
        check!(
            self,
            "fmi2SetupExperiment",
            self.inst.setup_experiment(None, 0.0, Some(stop))
        )
    }

    /// Set up without a stop time and initialize with start values (benchmarks step forever).
    pub fn inst_setup_unbounded(&mut self) {
        let _ = self.inst.setup_experiment(None, 0.0, None);
        let _ = Common::enter_initialization_mode(&mut self.inst);
        let _ = Common::exit_initialization_mode(&mut self.inst);
    }

    pub fn enter_init(&mut self) -> Result<(), String> {
        check!(
            self,
            "fmi2EnterInitializationMode",
            Common::enter_initialization_mode(&mut self.inst)
        )
    }

    pub fn exit_init(&mut self) -> Result<(), String> {
        check!(
            self,
            "fmi2ExitInitializationMode",
            Common::exit_initialization_mode(&mut self.inst)
        )
    }

    // Inlined into the coupling loops: the call is then the FMU's own and the status check.
    #[inline]
    pub fn get_real(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), String> {
        check!(self, "fmi2GetReal", self.inst.get_real(vrs, out))
    }

    #[inline]
    pub fn set_real(&mut self, vrs: &[u32], vals: &[f64]) -> Result<(), String> {
        check!(self, "fmi2SetReal", self.inst.set_real(vrs, vals))
    }

    #[inline]
    pub fn get_integer(&mut self, vrs: &[u32], out: &mut [i32]) -> Result<(), String> {
        check!(self, "fmi2GetInteger", self.inst.get_integer(vrs, out))
    }

    #[inline]
    pub fn get_boolean(&mut self, vrs: &[u32], out: &mut [i32]) -> Result<(), String> {
        check!(self, "fmi2GetBoolean", self.inst.get_boolean(vrs, out))
    }

    #[inline]
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        self.time = t;
        check!(self, "fmi2DoStep", self.inst.do_step(t, h, true))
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
                    check!(self, "fmi2SetInteger", self.inst.set_integer(&[v.vr], &[x]))?;
                }
                Kind::Boolean => {
                    let b = value.as_bool().ok_or_else(bad)?;
                    check!(
                        self,
                        "fmi2SetBoolean",
                        self.inst.set_boolean(&[v.vr], &[i32::from(b)])
                    )?;
                }
            }
        }
        Ok(())
    }
}
