//! What an FMU crate implements: the model behind the generic layer.

use crate::vars::{Values, VarInfo};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Messages a model wants logged; the layer forwards them through the host's logger after the
/// call returns (so model code never touches FFI).
#[derive(Debug, Default)]
pub struct Log {
    pub(crate) warnings: Vec<String>,
    pub(crate) events: Vec<String>,
}

impl Log {
    pub fn is_empty(&self) -> bool {
        self.warnings.is_empty() && self.events.is_empty()
    }

    pub fn warning(&mut self, msg: impl Into<String>) {
        self.warnings.push(msg.into());
    }

    pub fn event(&mut self, msg: impl Into<String>) {
        self.events.push(msg.into());
    }
}

/// A model exported as an FMI 2.0 Co-Simulation FMU.
///
/// `Self` holds whatever internal state is not in the variables; it is cloned and serialized
/// with them for `fmi2GetFMUstate`/`fmi2SerializeFMUstate`, so it must not hold pointers.
/// Every method is transactional: on `Err` it must leave `values` and `self` as they were.
pub trait FmuModel: Clone + Serialize + DeserializeOwned + 'static {
    const MODEL_IDENTIFIER: &'static str;
    const GUID: &'static str;
    const VARIABLES: &'static [VarInfo];
    /// Must contain the layer's categories: logEvents, logStatusWarning, logStatusError,
    /// logStatusFatal, logFmiCalls.
    const LOG_CATEGORIES: &'static [&'static str];

    /// The model at its start values (also what `fmi2Reset` returns to).
    fn new() -> Self;

    /// A parameter was set since the last call (tunable parameters may change at communication
    /// points): refresh whatever the model derives from parameters. Called before `calculate`
    /// and `do_step`, only when needed, so per-step code can use cached values.
    fn update_parameters(&mut self, _values: &Values) -> Result<(), String> {
        Ok(())
    }

    /// `fmi2ExitInitializationMode`: validate parameters and set the initial state.
    fn initialize(
        &mut self,
        values: &mut Values,
        start_time: f64,
        log: &mut Log,
    ) -> Result<(), String>;

    /// Recompute calculated variables (outputs, locals) from the current values at `time`.
    /// `initializing` is true in initialization mode, before `initialize` ran.
    fn calculate(
        &mut self,
        values: &mut Values,
        time: f64,
        initializing: bool,
        log: &mut Log,
    ) -> Result<(), String>;

    /// `fmi2DoStep`: advance from `t` to `t + h` with the inputs held. `calculate` has run for
    /// the current inputs just before.
    fn do_step(&mut self, values: &mut Values, t: f64, h: f64, log: &mut Log)
    -> Result<(), String>;
}
