//! A second, independent Rust importer: `fmi-rs` (FMPy's author). Its model-description
//! validators must find nothing in any of the four interfaces, and its own simulators (FMI 2.0
//! and 3.0, Co-Simulation and Model Exchange with its forward Euler) must run the plant to the
//! same fall under gravity as our co-simulation.

#![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]
// fmi-rs's simulators take an `Arc<Recorder>` whose recorder is not `Sync`; it never leaves this thread.
#![allow(clippy::arc_with_non_send_sync)]

use fmi_rs::sim::solver::ForwardEulerFactory;
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn fmu(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../target/fmu")
        .join(rel)
}

fn unzip(fmu: &Path, tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("heli2dof-fmi-rs-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    fmi_rs::zip::extract_zip_archive(fmu, &dir).unwrap();
    dir
}

const STOP: f64 = 0.5;
const DT: f64 = 1e-3;

/// theta at the end of a 0.5-s run of the plant left alone (zero voltages: it falls).
fn fmi2_theta(id: &str, me: bool) -> f64 {
    use fmi_rs::model_description::fmi2::ModelDescription;
    use fmi_rs::sim::fmi2::{SimulationSettings, Trajectories, VariableValue, recorder::Recorder};
    let dir = unzip(&fmu(&format!("{id}.fmu")), if me { "me2" } else { "cs2" });
    let md = ModelDescription::from_path(&dir.join("modelDescription.xml")).unwrap();
    let problems = md.validate();
    assert!(
        problems.is_empty(),
        "fmi-rs validation of {id} (FMI 2.0): {problems:?}"
    );
    let md = Arc::new(md);
    let idx = md
        .modelVariables
        .iter()
        .position(|v| v.name == "theta")
        .unwrap();
    let settings = SimulationSettings {
        unzipdir: dir.clone(),
        model_description: md.clone(),
        start_time: 0.0,
        stop_time: STOP,
        logging_on: false,
        set_stop_time: true,
        output_interval: DT,
        log_time_scale: false,
        tolerance: 1e-6,
        set_tolerance: false,
        start_values: vec![],
        log_fmi_calls: false,
        input_file: None,
        early_return_allowed: false,
        event_mode_used: false,
        log_file: None,
        initial_fmu_state_file: None,
        final_fmu_state_file: None,
    };
    let rec = Arc::new(Recorder::new(Trajectories::new(md, vec![idx])));
    if me {
        let solver = ForwardEulerFactory {
            fixed_step_size: 1e-5,
        };
        fmi_rs::sim::fmi2::me::simulate(&settings, &solver, None, rec.clone()).unwrap();
    } else {
        fmi_rs::sim::fmi2::cs::simulate(&settings, None, rec.clone()).unwrap();
    }
    let t = rec.trajectories.borrow();
    assert!((t.time.last().copied().unwrap() - STOP).abs() < 1e-9);
    match t.rows.last().unwrap().first().unwrap() {
        VariableValue::Real(v) => *v,
        other => panic!("theta is {other:?}"),
    }
}

fn fmi3_theta(id: &str, me: bool) -> f64 {
    use fmi_rs::fmi3::LibraryKind;
    use fmi_rs::model_description::fmi3::ModelDescription;
    use fmi_rs::sim::fmi3::{SimulationSettings, Trajectories, VariableValue, recorder::Recorder};
    let dir = unzip(
        &fmu(&format!("fmi3/{id}.fmu")),
        if me { "me3" } else { "cs3" },
    );
    let md = ModelDescription::from_path(&dir.join("modelDescription.xml")).unwrap();
    let problems = md.validate();
    assert!(
        problems.is_empty(),
        "fmi-rs validation of {id} (FMI 3.0): {problems:?}"
    );
    let md = Arc::new(md);
    let idx = md
        .modelVariables
        .iter()
        .position(|v| v.name == "theta")
        .unwrap();
    let settings = SimulationSettings {
        unzipdir: dir.clone(),
        model_description: md.clone(),
        library_kind: LibraryKind::Native,
        enable_dae: false,
        start_time: 0.0,
        stop_time: STOP,
        visible: false,
        logging_on: false,
        set_stop_time: true,
        output_interval: DT,
        log_time_scale: false,
        tolerance: 1e-6,
        set_tolerance: false,
        start_values: vec![],
        log_fmi_calls: false,
        intermediate_update: false,
        input_file: None,
        early_return_allowed: false,
        event_mode_used: false,
        log_file: None,
        initial_fmu_state_file: None,
        final_fmu_state_file: None,
    };
    let rec = Arc::new(Recorder::new(Trajectories::new(md, vec![idx])));
    if me {
        let solver = ForwardEulerFactory {
            fixed_step_size: 1e-5,
        };
        fmi_rs::sim::fmi3::me::simulate(&settings, &solver, None, rec.clone()).unwrap();
    } else {
        fmi_rs::sim::fmi3::cs::simulate(&settings, None, rec.clone()).unwrap();
    }
    let t = rec.trajectories.borrow();
    match t.rows.last().unwrap().first().unwrap() {
        VariableValue::Float64(v) => v[0],
        other => panic!("theta is {other:?}"),
    }
}

#[test]
fn fmi_rs_validates_and_simulates_all_four_interfaces() {
    // Our own co-simulation at 1 ms (RK4 inside): the reference for the plant's fall.
    let cs2 = fmi2_theta("Heli2DofPlant", false);
    assert!(cs2 < -0.1, "the plant left alone falls: theta = {cs2}");
    let cs3 = fmi3_theta("Heli2DofPlant", false);
    assert_eq!(
        cs3.to_bits(),
        cs2.to_bits(),
        "FMI 3 CS {cs3} vs FMI 2 CS {cs2}"
    );
    for (name, me) in [
        ("FMI 2 ME", fmi2_theta("Heli2DofPlant", true)),
        ("FMI 3 ME", fmi3_theta("Heli2DofPlant", true)),
    ] {
        // Forward Euler at 10 us against RK4: first order, well inside 1e-4 rad here.
        assert!((me - cs2).abs() < 1e-4, "{name}: {me} vs {cs2}");
    }
    // The controller's descriptions pass the validators too, and its co-simulation runs.
    for me in [false, true] {
        let a = fmi2_theta("Heli2DofController", me);
        let b = fmi3_theta("Heli2DofController", me);
        // theta is an input of the controller: it stays at its start value.
        assert_eq!((a, b), (0.0, 0.0));
    }
}
