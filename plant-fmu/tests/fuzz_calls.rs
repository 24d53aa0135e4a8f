//! Random FMI call sequences against this FMU's exported functions (see the shared driver).
#![allow(clippy::unwrap_used)]

#[path = "../../tests/fuzz/call_sequences.rs"]
mod driver;

use heli2dofplant::fmi2_exports as x;
use proptest::prelude::*;

fn api() -> driver::Api {
    driver::Api {
        guid: heli2dofplant::md::GUID,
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
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]
    #[test]
    fn random_call_sequences_keep_the_invariants(ops in proptest::collection::vec(driver::op(heli2dofplant::md::VARIABLES.len() as u32), 1..120)) {
        let r = driver::run(&api(), &ops);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }
}

#[test]
fn the_fuzzer_reaches_stepping_restoring_and_refusals() {
    let r = driver::coverage(&api(), heli2dofplant::md::VARIABLES.len() as u32);
    assert!(
        r.steps > 500 && r.restores > 20 && r.refused > 1000,
        "{r:?}"
    );
}
