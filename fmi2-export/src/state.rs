//! The FMI 2.0 Co-Simulation state machine (FMI 2.0.4, section 4.2.4) as bit masks.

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
}

impl State {
    pub const ALL: [State; 9] = [
        State::Instantiated,
        State::InitializationMode,
        State::StepComplete,
        State::StepInProgress,
        State::StepFailed,
        State::StepCanceled,
        State::Terminated,
        State::Error,
        State::Fatal,
    ];

    pub const fn bit(self) -> u32 {
        1 << self as u32
    }

    pub fn names(mask: u32) -> String {
        let v: Vec<String> = Self::ALL
            .iter()
            .filter(|s| mask & s.bit() != 0)
            .map(|s| format!("{s:?}"))
            .collect();
        v.join(", ")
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
]);
pub const SET_DEBUG_LOGGING: u32 = ANY_LIVE | StepInProgress.bit();
pub const SETUP_EXPERIMENT: u32 = Instantiated.bit();
pub const ENTER_INIT: u32 = Instantiated.bit();
pub const EXIT_INIT: u32 = InitializationMode.bit();
pub const TERMINATE: u32 = m(&[StepComplete, StepFailed]);
pub const RESET: u32 = ANY_LIVE;
pub const GET: u32 = m(&[
    InitializationMode,
    StepComplete,
    StepFailed,
    StepCanceled,
    Terminated,
    Error,
]);
pub const SET: u32 = m(&[Instantiated, InitializationMode, StepComplete]);
pub const FMU_STATE: u32 = ANY_LIVE;
pub const DIRECTIONAL_DERIVATIVE: u32 = GET;
pub const SET_INPUT_DERIVATIVES: u32 = m(&[Instantiated, InitializationMode, StepComplete]);
pub const GET_OUTPUT_DERIVATIVES: u32 =
    m(&[StepComplete, StepFailed, StepCanceled, Terminated, Error]);
pub const DO_STEP: u32 = StepComplete.bit();
pub const CANCEL_STEP: u32 = StepInProgress.bit();
pub const GET_STATUS: u32 = m(&[StepComplete, StepInProgress, StepFailed, Terminated]);
