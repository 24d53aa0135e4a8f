//! One FMU instance: the safe core behind the C ABI.

use crate::host::{LogSink, Standard, Status};
use crate::model::{Ctx, EventUpdate, FmuModel, Interface, Log};
use crate::state::State;
use crate::vars::{fast, Causality, Values, Var3, VarInfo, VarType, VarType3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::ffi::CString;

pub const CAT_EVENTS: &str = "logEvents";
pub const CAT_WARNING: &str = "logStatusWarning";
pub const CAT_ERROR: &str = "logStatusError";
pub const CAT_FATAL: &str = "logStatusFatal";
pub const CAT_CALLS: &str = "logFmiCalls";

/// Why a call failed. `enter_error` distinguishes a refused call (bad argument, wrong state:
/// nothing changed, the instance stays where it was) from a failed computation (the instance
/// enters the Error state and needs fmi2Reset, fmi2SetFMUstate or fmi2FreeInstance).
#[derive(Debug)]
pub struct Fail {
    pub status: Status,
    pub msg: String,
    pub enter_error: bool,
}

impl Fail {
    pub fn refuse(msg: impl Into<String>) -> Self {
        Self {
            status: Status::Error,
            msg: msg.into(),
            enter_error: false,
        }
    }

    pub fn failed(msg: impl Into<String>) -> Self {
        Self {
            status: Status::Error,
            msg: msg.into(),
            enter_error: true,
        }
    }

    pub fn discard(msg: impl Into<String>) -> Self {
        Self {
            status: Status::Discard,
            msg: msg.into(),
            enter_error: false,
        }
    }
}

pub type Res<T = ()> = Result<T, Fail>;

/// The restorable part of an instance: what an FMU state holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(bound = "M: FmuModel")]
pub struct Core<M: FmuModel> {
    pub interface: Interface,
    pub state: State,
    pub time: f64,
    pub start_time: f64,
    pub stop_time: Option<f64>,
    pub values: Values,
    pub model: M,
    /// Calculated values are stale (an input or parameter was set, or a step was taken).
    pub dirty: bool,
    /// A parameter was set since the model last refreshed what it derives from parameters.
    pub params_dirty: bool,
    /// The lazy variables are stale (recomputed on the next read of one of them).
    pub derived_dirty: bool,
}

impl<M: FmuModel> Core<M> {
    pub fn fresh(interface: Interface) -> Self {
        Self {
            interface,
            state: State::Instantiated,
            time: 0.0,
            start_time: 0.0,
            stop_time: None,
            values: Values::from_start(M::VARIABLES),
            model: M::new(),
            dirty: true,
            params_dirty: true,
            derived_dirty: true,
        }
    }
}

pub struct Instance<M: FmuModel> {
    /// Checked on every call, cleared on free: a stale or foreign pointer is caught instead of
    /// being used (best effort; a truly random pointer cannot be made safe).
    pub(crate) magic: u64,
    sink: Box<dyn LogSink>,
    pub standard: Standard,
    logging_on: bool,
    enabled: Vec<bool>,
    pub core: Core<M>,
    saved: BTreeMap<usize, Core<M>>,
    next_handle: usize,
    /// Messages of the current call, reused so that a call with nothing to say allocates nothing.
    pending: Log,
}

/// FNV-1a of the GUID: differs per FMU, so a plant instance handed to the controller's
/// functions is refused.
pub const fn magic_of(guid: &str) -> u64 {
    let mut rest = guid.as_bytes();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    while let [b, tail @ ..] = rest {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
        rest = tail;
    }
    h
}

pub fn cstring(s: &str) -> CString {
    CString::new(s.replace('\0', "\\0")).unwrap_or_default()
}

fn ty_name(t: VarType) -> &'static str {
    match t {
        VarType::Real => "Real",
        VarType::Integer => "Integer/Enumeration",
        VarType::Boolean => "Boolean",
    }
}

/// May `var` be set in `st`?
#[inline]
pub fn settable(var: &VarInfo, st: State) -> bool {
    var.settable_in & st.bit() != 0
}

impl<M: FmuModel> Instance<M> {
    pub const MAGIC: u64 = magic_of(M::GUID);

    pub fn new(
        standard: Standard,
        interface: Interface,
        sink: Box<dyn LogSink>,
        logging_on: bool,
    ) -> Self {
        Self {
            magic: Self::MAGIC,
            sink,
            standard,
            logging_on,
            enabled: vec![true; M::LOG_CATEGORIES.len()],
            core: Core::fresh(interface),
            saved: BTreeMap::new(),
            next_handle: 1,
            pending: Log::default(),
        }
    }

    fn category_enabled(&self, category: &str) -> bool {
        M::LOG_CATEGORIES
            .iter()
            .position(|c| *c == category)
            .and_then(|i| self.enabled.get(i).copied())
            .unwrap_or(true)
    }

    /// Whether a call trace would be printed (checked before formatting one).
    #[inline]
    pub fn tracing(&self) -> bool {
        self.logging_on && self.category_enabled(CAT_CALLS)
    }

    /// Send one message to the host. Errors and fatals are always reported; warnings unless
    /// their category was switched off; the rest only with logging on and the category
    /// enabled.
    pub fn log(&self, status: Status, category: &str, msg: &str) {
        let report = match status {
            Status::Error | Status::Fatal => true,
            Status::Warning | Status::Discard => self.category_enabled(category),
            _ => self.logging_on && self.category_enabled(category),
        };
        if report {
            self.sink.emit(status, &cstring(category), &cstring(msg));
        }
    }

    /// A state as the instance's standard names it.
    pub fn state_name(&self, s: State) -> &'static str {
        s.name(self.standard)
    }

    /// Forward what the model said during this call.
    #[inline(always)]
    fn flush(&mut self) {
        if !self.pending.is_empty() {
            self.flush_pending();
        }
    }

    #[cold]
    fn flush_pending(&mut self) {
        let log = std::mem::take(&mut self.pending);
        for w in &log.warnings {
            self.log(Status::Warning, CAT_WARNING, w);
        }
        for e in &log.events {
            self.log(Status::Ok, CAT_EVENTS, e);
        }
    }

    /// Let the model refresh its parameter-derived values if a parameter changed.
    fn refresh_parameters(&mut self) -> Res {
        if self.core.params_dirty {
            let c = &mut self.core;
            c.model.update_parameters(&c.values).map_err(Fail::failed)?;
            c.params_dirty = false;
        }
        Ok(())
    }

    #[inline(always)]
    pub fn check_state(&self, fname: &str, mask: u32) -> Res {
        if mask & self.core.state.bit() != 0 {
            Ok(())
        } else {
            Err(self.wrong_state(fname, mask))
        }
    }

    #[cold]
    fn wrong_state(&self, fname: &str, mask: u32) -> Fail {
        Fail::refuse(format!(
            "{fname} is not allowed in state {} (allowed in: {})",
            self.state_name(self.core.state),
            State::names(mask, self.standard)
        ))
    }

    pub fn set_debug_logging(&mut self, on: bool, categories: &[String]) -> Res {
        let mut idx = Vec::with_capacity(categories.len());
        for c in categories {
            match M::LOG_CATEGORIES.iter().position(|k| k == c) {
                Some(i) => idx.push(i),
                None => {
                    return Err(Fail::refuse(format!(
                        "unknown log category {c:?} (known: {})",
                        M::LOG_CATEGORIES.join(", ")
                    )));
                }
            }
        }
        self.logging_on = on;
        if idx.is_empty() {
            self.enabled.iter_mut().for_each(|e| *e = on);
        } else {
            for i in idx {
                if let Some(e) = self.enabled.get_mut(i) {
                    *e = on;
                }
            }
            // Turning one category on turns logging on; the others keep their setting.
            self.logging_on = on || self.enabled.iter().any(|e| *e);
        }
        Ok(())
    }

    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Res {
        if !start.is_finite() {
            return Err(Fail::refuse(format!("startTime = {start} is not finite")));
        }
        if let Some(s) = stop.filter(|s| !(s.is_finite() && *s >= start)) {
            return Err(Fail::refuse(format!(
                "stopTime = {s} must be finite and >= startTime = {start}"
            )));
        }
        self.core.start_time = start;
        self.core.time = start;
        self.core.stop_time = stop;
        Ok(())
    }

    pub fn enter_initialization(&mut self) -> Res {
        self.core.state = State::InitializationMode;
        Ok(())
    }

    fn ctx(&self) -> Ctx {
        Ctx {
            time: self.core.time,
            initializing: self.core.state == State::InitializationMode,
            interface: self.core.interface,
        }
    }

    #[inline(always)]
    fn calculate_if_dirty(&mut self) -> Res {
        if !self.core.dirty {
            return Ok(());
        }
        self.calculate_now()
    }

    #[inline(never)]
    fn calculate_now(&mut self) -> Res {
        let ctx = self.ctx();
        if !ctx.initializing {
            self.refresh_parameters()?;
        }
        let c = &mut self.core;
        let r = c.model.calculate(&mut c.values, ctx, &mut self.pending);
        self.flush();
        r.map_err(Fail::failed)?;
        self.core.dirty = false;
        self.core.derived_dirty = true;
        Ok(())
    }

    /// The lazy variables for the current values (after `prepare_get`).
    fn calculate_derived(&mut self) -> Res {
        if !self.core.derived_dirty || self.core.dirty {
            return Ok(());
        }
        let ctx = self.ctx();
        let c = &mut self.core;
        c.model
            .calculate_derived(&mut c.values, ctx)
            .map_err(Fail::failed)?;
        self.core.derived_dirty = false;
        Ok(())
    }

    /// `prepare_get`, and the lazy variables too.
    fn prepare_derived(&mut self) -> Res {
        self.prepare_get()?;
        if self.core.derived_dirty && self.calculates_in(self.core.state) {
            self.calculate_derived()?;
        }
        Ok(())
    }

    fn calculates_in(&self, s: State) -> bool {
        matches!(
            s,
            State::InitializationMode
                | State::StepComplete
                | State::EventMode
                | State::ContinuousTimeMode
        )
    }

    pub fn exit_initialization(&mut self) -> Res {
        let c = &mut self.core;
        let r = c
            .model
            .initialize(&mut c.values, c.start_time, &mut self.pending);
        self.flush();
        r.map_err(Fail::failed)?;
        if self.core.interface == Interface::ModelExchange {
            self.core
                .model
                .model_exchange_supported(&self.core.values)
                .map_err(Fail::failed)?;
        }
        self.core.params_dirty = true;
        self.core.state = match self.core.interface {
            Interface::CoSimulation => State::StepComplete,
            Interface::ModelExchange => State::EventMode,
        };
        self.core.dirty = true;
        self.calculate_if_dirty()
    }

    pub fn terminate(&mut self) -> Res {
        self.core.state = State::Terminated;
        Ok(())
    }

    /// Back to the start values and the Instantiated state. Saved FMU states survive (the
    /// standard ties them to the instance, not to a run).
    pub fn reset(&mut self) -> Res {
        self.core = Core::fresh(self.core.interface);
        Ok(())
    }

    #[inline(always)]
    fn var(vr: u32, want: VarType) -> Res<&'static VarInfo> {
        match M::VARIABLES.get(vr as usize) {
            Some(v) if v.ty == want => Ok(v),
            v => Err(Self::bad_reference(vr, v, want)),
        }
    }

    #[cold]
    fn bad_reference(vr: u32, v: Option<&VarInfo>, want: VarType) -> Fail {
        match v {
            None => Fail::refuse(format!("unknown value reference {vr}")),
            Some(v) => Fail::refuse(format!(
                "value reference {vr} ({}) is a {}, not a {}",
                v.name,
                ty_name(v.ty),
                ty_name(want)
            )),
        }
    }

    #[inline(always)]
    fn check_settable(&self, v: &VarInfo) -> Res {
        if settable(v, self.core.state) {
            Ok(())
        } else {
            Err(self.not_settable(v))
        }
    }

    #[cold]
    fn not_settable(&self, v: &VarInfo) -> Fail {
        Fail::refuse(format!(
            "{} ({:?}, {:?}) cannot be set in state {}",
            v.name,
            v.causality,
            v.variability,
            self.state_name(self.core.state)
        ))
    }

    fn check_range(v: &VarInfo, x: f64) -> Res {
        if x < v.min || x > v.max {
            return Err(out_of_range(v, x));
        }
        Ok(())
    }

    #[inline]
    fn prepare_get(&mut self) -> Res {
        if matches!(
            self.core.state,
            State::InitializationMode
                | State::StepComplete
                | State::EventMode
                | State::ContinuousTimeMode
        ) {
            self.calculate_if_dirty()?;
        }
        Ok(())
    }

    #[inline(always)]
    pub fn get_real(&mut self, vrs: &[u32], out: &mut [f64]) -> Res {
        self.prepare_get()?;
        // As in `set_reals`: no call in the loop; a reference that is not a Real, or a lazy one
        // not computed yet, sends the call to the path that computes or refuses it.
        let ready = self.ready_real();
        // The table and the values cut once to the same length: a reference within the one is
        // then within the other, and the compiler checks it once per value, not twice.
        let n = M::VARIABLES.len();
        let (vars, real) = match (M::VARIABLES.get(..n), self.core.values.real.get(..n)) {
            (Some(vars), Some(real)) => (vars, real),
            _ => return self.get_real_checked(vrs, out),
        };
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            let i = *vr as usize;
            match (vars.get(i), real.get(i)) {
                (Some(v), Some(x)) if v.fast & ready != 0 => *o = *x,
                _ => return self.get_real_checked(vrs, out),
            }
        }
        Ok(())
    }

    /// The bit of [`VarInfo::fast`] that a Real needs to be read as it is now: any Real when
    /// the lazy variables are up to date, else one that is not lazy.
    #[inline(always)]
    fn ready_real(&self) -> u32 {
        if self.core.derived_dirty {
            fast::PLAIN_REAL
        } else {
            fast::REAL
        }
    }

    #[cold]
    #[inline(never)]
    fn get_real_checked(&mut self, vrs: &[u32], out: &mut [f64]) -> Res {
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            let v = Self::var(*vr, VarType::Real)?;
            if v.lazy && self.core.derived_dirty {
                self.prepare_derived()?;
            }
            *o = self.core.values.r(*vr);
        }
        Ok(())
    }

    pub fn get_integer(&mut self, vrs: &[u32], out: &mut [i32]) -> Res {
        self.prepare_get()?;
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            match M::VARIABLES.get(*vr as usize) {
                Some(v) if v.ty == VarType::Integer => *o = self.core.values.i(*vr),
                v => return Err(Self::bad_reference(*vr, v, VarType::Integer)),
            }
        }
        Ok(())
    }

    pub fn get_boolean(&mut self, vrs: &[u32], out: &mut [i32]) -> Res {
        self.prepare_get()?;
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            match M::VARIABLES.get(*vr as usize) {
                Some(v) if v.ty == VarType::Boolean => *o = i32::from(self.core.values.b(*vr)),
                v => return Err(Self::bad_reference(*vr, v, VarType::Boolean)),
            }
        }
        Ok(())
    }

    /// The variable behind `vr` if it has type `want` and may be set now.
    #[inline(always)]
    fn settable_var(&self, vr: u32, want: VarType) -> Res<&'static VarInfo> {
        let v = Self::var(vr, want)?;
        self.check_settable(v)?;
        Ok(v)
    }

    /// All values are checked before any is written: a rejected call changes nothing.
    #[inline(always)]
    pub fn set_real(&mut self, vrs: &[u32], vals: &[f64]) -> Res {
        self.set_reals::<false>(vrs, vals).map(|_| ())
    }

    /// `set_real`; with `SCALAR3`, only if every reference is an FMI 3.0 scalar Float64 (whose
    /// slot is its value reference): `Ok(false)` and nothing set otherwise, checked in the same
    /// pass as the values.
    #[inline(always)]
    fn set_reals<const SCALAR3: bool>(&mut self, vrs: &[u32], vals: &[f64]) -> Res<bool> {
        // Every check of a value is a few comparisons against its table entry, with no call in
        // the loop (so nothing to save around one); the first value that fails any of them
        // sends the whole call to `set_reals_checked`, which finds out what is wrong and says so.
        // A Real settable in this state (and with SCALAR3 a scalar Float64) has all these bits.
        let need = self.core.state.bit() | if SCALAR3 { fast::SCALAR_FLOAT64 } else { 0 };
        let mut seen = 0;
        for (vr, x) in vrs.iter().zip(vals) {
            match M::VARIABLES.get(*vr as usize) {
                // The declared min/max is the whole check (`lo`/`hi` are those bounds clipped
                // to the finite numbers): the range a host reads in the model description is
                // exactly the range the FMU accepts.
                Some(v) if v.fast & need == need && *x >= v.lo && *x <= v.hi => seen |= v.fast,
                _ => return self.set_reals_checked::<SCALAR3>(vrs, vals),
            }
        }
        for (vr, x) in vrs.iter().zip(vals) {
            self.core.values.set_r(*vr, *x);
        }
        self.mark_set(!vrs.is_empty(), seen & fast::PARAMETER != 0);
        Ok(true)
    }

    /// `set_reals` when some value fails its checks: the same checks one at a time, so that
    /// the refusal names the first reference and the reason. (With a table that passes
    /// `vars::table_errors` both paths accept the same calls, so the writes below only serve
    /// as the safe answer should they ever disagree.)
    #[cold]
    #[inline(never)]
    fn set_reals_checked<const SCALAR3: bool>(&mut self, vrs: &[u32], vals: &[f64]) -> Res<bool> {
        let mut params = false;
        for (vr, x) in vrs.iter().zip(vals) {
            let v = self.settable_var(*vr, VarType::Real)?;
            if SCALAR3 && !(v.len3 == 1 && v.ty3 == VarType3::Float64) {
                return Ok(false);
            }
            if !(x.is_finite() && *x >= v.min && *x <= v.max) {
                return Err(Self::bad_real(v, *x));
            }
            params |= v.causality == Causality::Parameter;
        }
        for (vr, x) in vrs.iter().zip(vals) {
            self.core.values.set_r(*vr, *x);
        }
        self.mark_set(!vrs.is_empty(), params);
        Ok(true)
    }

    #[cold]
    fn bad_real(v: &VarInfo, x: f64) -> Fail {
        if x.is_finite() {
            out_of_range(v, x)
        } else {
            Fail::refuse(format!("{} = {x} rejected: not a finite number", v.name))
        }
    }

    pub fn set_integer(&mut self, vrs: &[u32], vals: &[i32]) -> Res {
        let mut params = false;
        for (vr, x) in vrs.iter().zip(vals) {
            let v = self.settable_var(*vr, VarType::Integer)?;
            Self::check_range(v, f64::from(*x))?;
            params |= v.causality == Causality::Parameter;
        }
        for (vr, x) in vrs.iter().zip(vals) {
            self.core.values.set_i(*vr, *x);
        }
        self.mark_set(!vrs.is_empty(), params);
        Ok(())
    }

    pub fn set_boolean(&mut self, vrs: &[u32], vals: &[i32]) -> Res {
        let mut params = false;
        for vr in vrs {
            let v = self.settable_var(*vr, VarType::Boolean)?;
            params |= v.causality == Causality::Parameter;
        }
        for (vr, x) in vrs.iter().zip(vals) {
            self.core.values.set_b(*vr, *x != 0);
        }
        self.mark_set(!vrs.is_empty(), params);
        Ok(())
    }

    #[inline]
    fn mark_set(&mut self, any: bool, params: bool) {
        self.core.dirty |= any;
        self.core.params_dirty |= params;
    }

    pub fn do_step(&mut self, t: f64, h: f64) -> Res {
        // Written so that NaN fails each comparison: finite and > 0 in two of them.
        if !(h > 0.0 && h <= f64::MAX) {
            return Err(bad_step_size(h));
        }
        let now = self.core.time;
        // Importers accumulate rounding (2.950000000003 for 2.95): accept a relative 1e-9.
        // A NaN or infinite point fails the comparison (the FMU's time is always finite).
        let tol = 1e-9 * now.abs().max(h).max(1.0);
        let close = (t - now).abs() <= tol;
        if !close {
            return Err(bad_point(t, now));
        }
        if let Some(stop) = self
            .core
            .stop_time
            .filter(|stop| t + h > stop + 1e-9 * stop.abs().max(1.0))
        {
            return Err(Fail::refuse(format!(
                "a step from {t} by {h} goes past stopTime = {stop}"
            )));
        }
        if M::STEP_USES_CALCULATE {
            self.calculate_if_dirty()?;
        }
        self.refresh_parameters()?;
        let c = &mut self.core;
        let r = c.model.do_step(&mut c.values, t, h, &mut self.pending);
        self.flush();
        r.map_err(|e| Fail::failed(format!("step from t = {t} by {h} failed: {e}")))?;
        self.core.time = t + h;
        self.core.dirty = true;
        Ok(())
    }

    // ---- Model Exchange ---------------------------------------------------------------------

    pub fn set_time(&mut self, t: f64) -> Res {
        if !t.is_finite() {
            return Err(Fail::refuse(format!("time = {t} is not finite")));
        }
        self.core.time = t;
        self.core.dirty = true;
        Ok(())
    }

    #[inline(always)]
    fn check_count(what: &str, n: usize, want: usize) -> Res {
        if n == want {
            Ok(())
        } else {
            Err(Self::bad_count(what, n, want))
        }
    }

    #[cold]
    fn bad_count(what: &str, n: usize, want: usize) -> Fail {
        Fail::refuse(format!("{what}: n = {n}, but this FMU has {want}"))
    }

    #[inline(always)]
    pub fn set_continuous_states(&mut self, x: &[f64]) -> Res {
        Self::check_count("states", x.len(), M::STATES.len())?;
        // Without a branch per state: the states are all checked, then all written.
        if !x.iter().fold(true, |ok, v| ok & v.is_finite()) {
            return Err(Self::bad_states(x));
        }
        // The table up to the last state, taken once, so that the writes at the constant
        // references need no bounds check of their own.
        if let Some(real) = self.core.values.real.get_mut(..states_end(M::STATES)) {
            for (vr, v) in M::STATES.iter().zip(x) {
                if let Some(slot) = real.get_mut(*vr as usize) {
                    *slot = *v;
                }
            }
        }
        self.core.dirty = true;
        Ok(())
    }

    #[cold]
    fn bad_states(x: &[f64]) -> Fail {
        let (i, v) = x
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite())
            .map_or((0, 0.0), |(i, v)| (i, *v));
        let name = M::STATES
            .get(i)
            .and_then(|vr| M::VARIABLES.get(*vr as usize))
            .map_or("?", |v| v.name);
        Fail::refuse(format!(
            "x[{i}] ({name}) = {v} rejected: not a finite number"
        ))
    }

    pub fn get_continuous_states(&mut self, x: &mut [f64]) -> Res {
        Self::check_count("states", x.len(), M::STATES.len())?;
        self.prepare_get()?;
        for (vr, o) in M::STATES.iter().zip(x.iter_mut()) {
            *o = self.core.values.r(*vr);
        }
        Ok(())
    }

    #[inline(always)]
    pub fn get_derivatives(&mut self, dx: &mut [f64]) -> Res {
        Self::check_count("derivatives", dx.len(), M::DERIVATIVES.len())?;
        // Where the host integrates: the direct right-hand side, unless the stored derivatives
        // are current anyway.
        if M::DIRECT_DERIVATIVES
            && matches!(
                self.core.state,
                State::EventMode | State::ContinuousTimeMode
            )
            && (self.core.dirty || self.core.derived_dirty)
        {
            let ctx = self.ctx();
            let c = &mut self.core;
            return c
                .model
                .derivatives(&c.values, ctx, dx)
                .map_err(Fail::failed);
        }
        self.prepare_derived()?;
        // `calculate` never stores a non-finite value (it fails instead), so the copy is all.
        for (vr, o) in M::DERIVATIVES.iter().zip(dx.iter_mut()) {
            *o = self.core.values.r(*vr);
        }
        Ok(())
    }

    pub fn get_event_indicators(&mut self, z: &mut [f64]) -> Res {
        Self::check_count("event indicators", z.len(), M::EVENT_INDICATORS)?;
        self.prepare_derived()?;
        self.core.model.event_indicators(z);
        Ok(())
    }

    pub fn get_nominals(&self, out: &mut [f64]) -> Res {
        Self::check_count("states", out.len(), M::STATES.len())?;
        for (vr, o) in M::STATES.iter().zip(out.iter_mut()) {
            *o = M::VARIABLES.get(*vr as usize).map_or(1.0, |v| v.nominal);
        }
        Ok(())
    }

    pub fn enter_event_mode(&mut self) -> Res {
        self.core.state = State::EventMode;
        Ok(())
    }

    pub fn enter_continuous_time_mode(&mut self) -> Res {
        self.core.state = State::ContinuousTimeMode;
        Ok(())
    }

    pub fn new_discrete_states(&mut self) -> Res<EventUpdate> {
        self.calculate_if_dirty()?;
        let c = &mut self.core;
        let r = c
            .model
            .event_update(&mut c.values, c.time, &mut self.pending);
        self.flush();
        let up = r.map_err(Fail::failed)?;
        self.core.dirty = true;
        self.calculate_if_dirty()?;
        Ok(up)
    }

    /// `fmi2GetDirectionalDerivative`: `dv_unknown = J[unknown, known] dv_known`. The knowns
    /// are the inputs, and in Model Exchange also the continuous states.
    pub fn directional_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        dk: &[f64],
        out: &mut [f64],
    ) -> Res {
        if let Some(x) = dk.iter().find(|x| !x.is_finite()) {
            return Err(Fail::refuse(format!(
                "dvKnown contains {x}: not a finite number"
            )));
        }
        self.prepare_get()?;
        let ctx = self.ctx();
        let j = self
            .core
            .model
            .jacobian(&self.core.values, ctx)
            .map_err(Fail::refuse)?;
        let name = |vr: u32| M::VARIABLES.get(vr as usize).map_or("?", |v| v.name);
        let me = ctx.interface == Interface::ModelExchange;
        let mut cols = Vec::with_capacity(knowns.len());
        for k in knowns {
            let is_state = M::STATES.contains(k);
            match j.knowns.iter().position(|x| x == k) {
                Some(c) if me || !is_state => cols.push(c),
                _ => {
                    return Err(Fail::refuse(format!(
                        "vKnown_ref {k} ({}) is not a known: the knowns are the inputs{}",
                        name(*k),
                        if me { " and the continuous states" } else { "" }
                    )));
                }
            }
        }
        let n = j.knowns.len();
        for (u, o) in unknowns.iter().zip(out.iter_mut()) {
            let r = match j.unknowns.iter().position(|x| x == u) {
                Some(r) => r,
                None => {
                    return Err(Fail::refuse(format!(
                        "vUnknown_ref {u} ({}) is not an unknown: the unknowns are the outputs{}",
                        name(*u),
                        if me { " and the state derivatives" } else { "" }
                    )))
                }
            };
            let mut acc = 0.0;
            for (c, d) in cols.iter().zip(dk) {
                acc += j.data.get(r * n + c).copied().unwrap_or(0.0) * d;
            }
            if !acc.is_finite() {
                return Err(Fail::refuse(format!(
                    "the partial derivatives of {} are not finite at the current values (t = {})",
                    name(*u),
                    ctx.time
                )));
            }
            *o = acc;
        }
        Ok(())
    }

    // ---- FMI 3.0 values ----------------------------------------------------------------------

    /// The FMI 3.0 variable behind `vr` if it has type `want`: its first slot and length.
    #[inline]
    fn var3(vr: u32, want: VarType3) -> Res<Var3> {
        match M::VARIABLES.get(vr as usize) {
            Some(v) if v.len3 > 0 && v.ty3 == want => Ok(Var3 {
                name: v.name,
                vr,
                len: v.len3,
                ty: want,
            }),
            _ => Err(Self::bad_reference3(vr, want)),
        }
    }

    #[cold]
    fn bad_reference3(vr: u32, want: VarType3) -> Fail {
        match M::VARIABLES3.binary_search_by_key(&vr, |v| v.vr) {
            Ok(i) => match M::VARIABLES3.get(i) {
                Some(v) => Fail::refuse(format!(
                    "value reference {vr} ({}) is a {:?}, not a {want:?}",
                    v.name, v.ty
                )),
                None => Fail::refuse(format!("unknown value reference {vr}")),
            },
            Err(_) if vr == M::TIME_VR3 => Fail::refuse(format!(
                "value reference {vr} is the independent variable time: it is read with the state of the instance (fmi3GetFloat64 of it) and set only through fmi3SetTime or a step"
            )),
            Err(_) => Fail::refuse(format!("unknown value reference {vr}")),
        }
    }

    /// The value-table slots of `vrs` (arrays expanded row-major), checked against `n_values`.
    pub fn slots3(vrs: &[u32], want: VarType3, n_values: usize) -> Res<Vec<u32>> {
        let mut out = Vec::with_capacity(n_values);
        for vr in vrs {
            let v = Self::var3(*vr, want)?;
            out.extend(v.vr..v.vr + v.len);
        }
        if out.len() != n_values {
            return Err(Fail::refuse(format!(
                "nValues = {n_values}, but the {} value references hold {} values",
                vrs.len(),
                out.len()
            )));
        }
        Ok(out)
    }

    #[inline(always)]
    pub fn get_float64(&mut self, vrs: &[u32], out: &mut [f64]) -> Res {
        if vrs.len() == out.len() {
            self.prepare_get()?;
            // As in `get_real`: anything but a scalar Float64 that is ready goes the general way.
            let need = self.ready_real() | fast::SCALAR_FLOAT64;
            // The independent variable goes the general way (a constant test where, as usual,
            // its reference lies outside the table).
            let time_in_table = (M::TIME_VR3 as usize) < M::VARIABLES.len();
            // As in `get_real`: the table and the values cut once to the same length.
            let n = M::VARIABLES.len();
            let mut scalars = true;
            if let (Some(vars), Some(real)) =
                (M::VARIABLES.get(..n), self.core.values.real.get(..n))
            {
                for (vr, o) in vrs.iter().zip(out.iter_mut()) {
                    let i = *vr as usize;
                    match (vars.get(i), real.get(i)) {
                        (Some(v), Some(x))
                            if v.fast & need == need && !(time_in_table && *vr == M::TIME_VR3) =>
                        {
                            *o = *x;
                        }
                        _ => {
                            scalars = false;
                            break;
                        }
                    }
                }
            } else {
                scalars = false;
            }
            if scalars {
                return Ok(());
            }
        }
        self.get_float64_general(vrs, out)
    }

    #[inline(never)]
    fn get_float64_general(&mut self, vrs: &[u32], out: &mut [f64]) -> Res {
        // The independent variable may be read.
        if vrs.contains(&M::TIME_VR3) {
            let mut k = 0;
            for vr in vrs {
                if *vr == M::TIME_VR3 {
                    if let Some(o) = out.get_mut(k) {
                        *o = self.core.time;
                    }
                    k += 1;
                } else {
                    let v = Self::var3(*vr, VarType3::Float64)?;
                    let n = v.len as usize;
                    let slots: Vec<u32> = (v.vr..v.vr + v.len).collect();
                    let part = out
                        .get_mut(k..k + n)
                        .ok_or_else(|| Fail::refuse("nValues is too small"))?;
                    self.get_real(&slots, part)?;
                    k += n;
                }
            }
            if k != out.len() {
                return Err(Fail::refuse(format!(
                    "nValues = {}, but the value references hold {k} values",
                    out.len()
                )));
            }
            return Ok(());
        }
        if vrs.len() == out.len() && Self::all_scalar(vrs, VarType3::Float64)? {
            return self.get_real(vrs, out);
        }
        let slots = Self::slots3(vrs, VarType3::Float64, out.len())?;
        self.get_real(&slots, out)
    }

    #[inline(always)]
    pub fn set_float64(&mut self, vrs: &[u32], vals: &[f64]) -> Res {
        // Anything but scalars that may be set to these values goes the general way, which
        // names what is wrong in FMI 3.0's terms (the scalar pass writes nothing when it fails).
        if vrs.len() == vals.len() && matches!(self.set_reals::<true>(vrs, vals), Ok(true)) {
            return Ok(());
        }
        self.set_float64_general(vrs, vals)
    }

    #[inline(never)]
    fn set_float64_general(&mut self, vrs: &[u32], vals: &[f64]) -> Res {
        // Scalars only (the common case): their slots are their value references.
        if vrs.len() == vals.len() && Self::all_scalar(vrs, VarType3::Float64)? {
            return self.set_real(vrs, vals);
        }
        let slots = Self::slots3(vrs, VarType3::Float64, vals.len())?;
        self.set_real(&slots, vals)
    }

    /// Whether every reference is a scalar of type `want` (errors for unknown or mistyped ones).
    fn all_scalar(vrs: &[u32], want: VarType3) -> Res<bool> {
        let mut all = true;
        for vr in vrs {
            all &= Self::var3(*vr, want)?.len == 1;
        }
        Ok(all)
    }

    pub fn get_int32(&mut self, vrs: &[u32], out: &mut [i32]) -> Res {
        let slots = Self::slots3(vrs, VarType3::Int32, out.len())?;
        self.get_integer(&slots, out)
    }

    pub fn set_int32(&mut self, vrs: &[u32], vals: &[i32]) -> Res {
        let slots = Self::slots3(vrs, VarType3::Int32, vals.len())?;
        self.set_integer(&slots, vals)
    }

    pub fn get_enumeration(&mut self, vrs: &[u32], out: &mut [i64]) -> Res {
        let slots = Self::slots3(vrs, VarType3::Enumeration, out.len())?;
        let mut tmp = vec![0i32; out.len()];
        self.get_integer(&slots, &mut tmp)?;
        for (o, t) in out.iter_mut().zip(tmp) {
            *o = i64::from(t);
        }
        Ok(())
    }

    pub fn set_enumeration(&mut self, vrs: &[u32], vals: &[i64]) -> Res {
        let slots = Self::slots3(vrs, VarType3::Enumeration, vals.len())?;
        let mut tmp = Vec::with_capacity(vals.len());
        for (slot, x) in slots.iter().zip(vals) {
            // Out of i32 is out of every declared item range: refused with the variable's range.
            let v = M::VARIABLES
                .get(*slot as usize)
                .ok_or_else(|| Fail::refuse("unknown slot"))?;
            tmp.push(i32::try_from(*x).map_err(|_| out_of_range(v, *x as f64))?);
        }
        self.set_integer(&slots, &tmp)
    }

    pub fn get_boolean3(&mut self, vrs: &[u32], out: &mut [bool]) -> Res {
        let slots = Self::slots3(vrs, VarType3::Boolean, out.len())?;
        let mut tmp = vec![0i32; out.len()];
        self.get_boolean(&slots, &mut tmp)?;
        for (o, t) in out.iter_mut().zip(tmp) {
            *o = t != 0;
        }
        Ok(())
    }

    pub fn set_boolean3(&mut self, vrs: &[u32], vals: &[bool]) -> Res {
        let slots = Self::slots3(vrs, VarType3::Boolean, vals.len())?;
        let tmp: Vec<i32> = vals.iter().map(|b| i32::from(*b)).collect();
        self.set_boolean(&slots, &tmp)
    }

    /// Slots of FMI 3.0 value references of any Float64 variable (unknowns and knowns of the
    /// partial derivatives).
    pub fn float_slots3(vrs: &[u32]) -> Res<Vec<u32>> {
        let mut out = Vec::new();
        for vr in vrs {
            let v = Self::var3(*vr, VarType3::Float64)?;
            out.extend(v.vr..v.vr + v.len);
        }
        Ok(out)
    }

    /// `fmi3GetAdjointDerivative`: `sensitivity[known] = sum over unknowns of J[u, k] seed[u]`.
    pub fn adjoint_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        out: &mut [f64],
    ) -> Res {
        if let Some(x) = seed.iter().find(|x| !x.is_finite()) {
            return Err(Fail::refuse(format!(
                "seed contains {x}: not a finite number"
            )));
        }
        // Column k of the Jacobian block is the directional derivative along known k; the
        // adjoint product is its dot product with the seed.
        let mut col = vec![0.0; unknowns.len()];
        for (k, o) in knowns.iter().zip(out.iter_mut()) {
            self.directional_derivative(unknowns, std::slice::from_ref(k), &[1.0], &mut col)?;
            *o = col.iter().zip(seed).map(|(j, s)| j * s).sum();
            if !o.is_finite() {
                return Err(Fail::refuse(format!(
                    "the adjoint product for value reference {k} is not finite (seed too large)"
                )));
            }
        }
        Ok(())
    }

    /// The declared dependencies of `unknown` in the current mode (the initial unknowns' in
    /// Initialization Mode). An entry without a dependency list depends on every known: those
    /// are listed (as `dependent`), so that a host always gets a complete answer.
    pub fn dependencies3(&self, unknown: u32) -> Res<Vec<(u32, u8)>> {
        let init = self.core.state == State::InitializationMode;
        let mut found = M::DEPENDENCIES3.iter().filter(|d| d.unknown == unknown);
        let entry = if init {
            found.next_back()
        } else {
            found.next()
        };
        match entry {
            Some(d) => Ok(match d.knowns {
                Some(k) => k.to_vec(),
                None => Self::all_knowns3(init),
            }),
            None => Err(Fail::refuse(format!(
                "value reference {unknown} is not an unknown of the ModelStructure"
            ))),
        }
    }

    /// The knowns of FMI 3.0: in Initialization Mode the inputs, the parameters and time;
    /// otherwise the inputs and the continuous states.
    fn all_knowns3(init: bool) -> Vec<(u32, u8)> {
        const DEPENDENT: u8 = 5;
        let mut out: Vec<(u32, u8)> = M::VARIABLES3
            .iter()
            .filter(|v| {
                let info = match M::VARIABLES.get(v.vr as usize) {
                    Some(info) => info,
                    None => return false,
                };
                match info.causality {
                    Causality::Input => true,
                    Causality::Parameter => {
                        init && info.variability != crate::vars::Variability::Constant
                    }
                    _ => !init && M::STATES.contains(&v.vr),
                }
            })
            .map(|v| (v.vr, DEPENDENT))
            .collect();
        if init {
            out.push((M::TIME_VR3, DEPENDENT));
        }
        out
    }

    // ---- FMU state -------------------------------------------------------------------------

    fn handle_of(ptr: usize) -> Option<usize> {
        (ptr != 0).then_some(ptr)
    }

    /// Save the current state into `existing` (if it is one of ours) or a new handle.
    pub fn get_fmu_state(&mut self, existing: usize) -> Res<usize> {
        let snapshot = self.core.clone();
        self.store(existing, snapshot)
    }

    fn store(&mut self, existing: usize, snapshot: Core<M>) -> Res<usize> {
        match Self::handle_of(existing) {
            Some(h) => match self.saved.get_mut(&h) {
                Some(slot) => {
                    *slot = snapshot;
                    Ok(h)
                }
                None => Err(Fail::refuse(format!(
                    "FMU state {existing:#x} is not one this instance handed out (pass NULL to get a new one)"
                ))),
            },
            None => {
                let h = self.next_handle;
                self.next_handle += 1;
                self.saved.insert(h, snapshot);
                Ok(h)
            }
        }
    }

    fn saved(&self, handle: usize) -> Res<&Core<M>> {
        self.saved.get(&handle).ok_or_else(|| {
            Fail::refuse(format!(
                "FMU state {handle:#x} is not a live state of this instance"
            ))
        })
    }

    pub fn set_fmu_state(&mut self, handle: usize) -> Res {
        self.core = self.saved(handle)?.clone();
        Ok(())
    }

    pub fn free_fmu_state(&mut self, handle: usize) -> Res {
        if handle == 0 {
            return Ok(());
        }
        self.saved.remove(&handle).map(|_| ()).ok_or_else(|| {
            Fail::refuse(format!(
                "FMU state {handle:#x} is not a live state of this instance"
            ))
        })
    }

    pub fn serialize_fmu_state(&self, handle: usize) -> Res<Vec<u8>> {
        crate::blob::encode(M::GUID, self.saved(handle)?)
    }

    pub fn deserialize_fmu_state(&mut self, bytes: &[u8], existing: usize) -> Res<usize> {
        let core: Core<M> = crate::blob::decode(M::GUID, bytes)?;
        if !core.values.is_consistent_with(M::VARIABLES)
            || !core.time.is_finite()
            || !core.start_time.is_finite()
            || core.state == State::StepInProgress
        {
            return Err(Fail::refuse(
                "serialized FMU state is inconsistent with this FMU's variables",
            ));
        }
        if core.interface != self.core.interface {
            return Err(Fail::refuse(format!(
                "serialized FMU state is from a {:?} instance; this one is {:?}",
                core.interface, self.core.interface
            )));
        }
        self.store(existing, core)
    }

    pub fn time(&self) -> f64 {
        self.core.time
    }
}

#[cold]
fn out_of_range(v: &VarInfo, x: f64) -> Fail {
    Fail::refuse(format!(
        "{} = {x} is outside its declared range [{}, {}]",
        v.name,
        bound(v.min),
        bound(v.max)
    ))
}

/// A range bound as the model description writes it (1e-9, not 0.000000001).
fn bound(x: f64) -> String {
    if x == 0.0 || (1e-4..1e6).contains(&x.abs()) || x.is_infinite() {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// One past the largest of `states` (for the model's constant state references the compiler
/// folds it to a constant).
#[inline(always)]
fn states_end(states: &[u32]) -> usize {
    states.iter().max().map_or(0, |vr| *vr as usize + 1)
}

#[cold]
fn bad_step_size(h: f64) -> Fail {
    Fail::refuse(format!(
        "communicationStepSize = {h} must be finite and > 0"
    ))
}

#[cold]
fn bad_point(t: f64, now: f64) -> Fail {
    Fail::refuse(format!(
        "currentCommunicationPoint = {t} does not match the FMU's time {now}"
    ))
}
