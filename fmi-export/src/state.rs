//! The FMI 2.0 state machines as bit masks: Co-Simulation (FMI 2.0.4, section 4.2.4) and Model
//! Exchange (section 3.2.3). One instance lives in one of them, chosen at instantiation; the
//! states that only one interface reaches keep a call of the other interface's functions refused.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum State {
    Instantiated,
    InitializationMode,
    StepComplete,
    StepInProgress,
    StepFailed,
    StepCanceled,
    Terminated,
    Error,
    Fatal,
    /// Model Exchange only.
    EventMode,
    /// Model Exchange only.
    ContinuousTimeMode,
}

impl State {
    pub const ALL: [State; 11] = [
        State::Instantiated,
        State::InitializationMode,
        State::StepComplete,
        State::StepInProgress,
        State::StepFailed,
        State::StepCanceled,
        State::Terminated,
        State::Error,
        State::Fatal,
        State::EventMode,
        State::ContinuousTimeMode,
    ];

    pub const fn bit(self) -> u32 {
        1 << self as u32
    }

    /// The state's name in a standard: FMI 3.0 calls Co-Simulation's StepComplete Step Mode.
    pub fn name(self, standard: crate::host::Standard) -> &'static str {
        match (self, standard) {
            (State::StepComplete, crate::host::Standard::Fmi3) => "StepMode",
            (State::Instantiated, _) => "Instantiated",
            (State::InitializationMode, _) => "InitializationMode",
            (State::StepComplete, _) => "StepComplete",
            (State::StepInProgress, _) => "StepInProgress",
            (State::StepFailed, _) => "StepFailed",
            (State::StepCanceled, _) => "StepCanceled",
            (State::Terminated, _) => "Terminated",
            (State::Error, _) => "Error",
            (State::Fatal, _) => "Fatal",
            (State::EventMode, _) => "EventMode",
            (State::ContinuousTimeMode, _) => "ContinuousTimeMode",
        }
    }

    pub fn names(mask: u32, standard: crate::host::Standard) -> String {
        let v: Vec<&str> = Self::ALL
            .iter()
            .filter(|s| mask & s.bit() != 0)
            .map(|s| s.name(standard))
            .collect();
        if v.is_empty() {
            "no state of this instance".into()
        } else {
            v.join(", ")
        }
    }
}

const fn m(states: &[State]) -> u32 {
    match states {
        [] => 0,
        [first, rest @ ..] => first.bit() | m(rest),
    }
}

use State::*;

/// Everything but start/end and fatal: where an instance can be freed, reset, or have its
/// FMU state read and written.
pub const ANY_LIVE: u32 = m(&[
    Instantiated,
    InitializationMode,
    StepComplete,
    StepFailed,
    StepCanceled,
    Terminated,
    Error,
    EventMode,
    ContinuousTimeMode,
]);
pub const SET_DEBUG_LOGGING: u32 = ANY_LIVE | StepInProgress.bit();
pub const SETUP_EXPERIMENT: u32 = Instantiated.bit();
pub const ENTER_INIT: u32 = Instantiated.bit();
pub const EXIT_INIT: u32 = InitializationMode.bit();
pub const TERMINATE: u32 = m(&[StepComplete, StepFailed, EventMode, ContinuousTimeMode]);
pub const RESET: u32 = ANY_LIVE;
pub const GET: u32 = m(&[
    InitializationMode,
    StepComplete,
    StepFailed,
    StepCanceled,
    Terminated,
    Error,
    EventMode,
    ContinuousTimeMode,
]);
pub const SET: u32 = m(&[
    Instantiated,
    InitializationMode,
    StepComplete,
    EventMode,
    ContinuousTimeMode,
]);
pub const FMU_STATE: u32 = ANY_LIVE;
pub const DIRECTIONAL_DERIVATIVE: u32 = GET;
pub const SET_INPUT_DERIVATIVES: u32 = m(&[Instantiated, InitializationMode, StepComplete]);
pub const GET_OUTPUT_DERIVATIVES: u32 =
    m(&[StepComplete, StepFailed, StepCanceled, Terminated, Error]);
pub const DO_STEP: u32 = StepComplete.bit();
pub const CANCEL_STEP: u32 = StepInProgress.bit();
pub const GET_STATUS: u32 = m(&[StepComplete, StepInProgress, StepFailed, Terminated]);

// Model Exchange (FMI 2.0.4, section 3.2.3).
pub const SET_TIME: u32 = m(&[EventMode, ContinuousTimeMode]);
pub const SET_CONTINUOUS_STATES: u32 = ContinuousTimeMode.bit();
pub const ENTER_EVENT_MODE: u32 = m(&[EventMode, ContinuousTimeMode]);
pub const NEW_DISCRETE_STATES: u32 = EventMode.bit();
pub const ENTER_CONTINUOUS_TIME_MODE: u32 = EventMode.bit();
pub const COMPLETED_INTEGRATOR_STEP: u32 = ContinuousTimeMode.bit();
pub const GET_DERIVATIVES: u32 = m(&[EventMode, ContinuousTimeMode, Terminated, Error]);
pub const GET_EVENT_INDICATORS: u32 = GET_DERIVATIVES;
pub const GET_CONTINUOUS_STATES: u32 = GET_DERIVATIVES;
pub const GET_NOMINALS: u32 = m(&[
    Instantiated,
    EventMode,
    ContinuousTimeMode,
    Terminated,
    Error,
]);
