//! The runner's own FMI 2.0 host (`heli_cosim::fmu`): what it passes to the FMU, what it refuses
//! before the FMU, and what a failed call says. Against the packaged FMUs (`cargo xtask fmus`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use heli_cosim::fmu::Fmu;
use heli_cosim::scenario::{RunSpec, runs};
use heli_cosim::{Pair, couple};
use std::path::PathBuf;

fn fmu_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/fmu");
    assert!(
        dir.join("Heli2DofPlant.fmu").is_file(),
        "{} has no FMUs: run `cargo xtask fmus` first",
        dir.display()
    );
    dir
}

/// The shipped S1 SRASMC run, cut to `stop` s.
fn s1(stop: f64) -> RunSpec {
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../python/heli2dof/scenarios.toml"),
    )
    .unwrap();
    let mut spec = runs(&text, Some(&["S1".into()]), Some(&["srasmc".into()]))
        .unwrap()
        .remove(0);
    spec.stop_time = stop;
    spec
}

fn plant() -> Fmu {
    Fmu::load(&fmu_dir().join("Heli2DofPlant.fmu")).unwrap()
}

#[test]
fn a_call_with_more_references_than_values_is_refused_before_the_fmu() {
    let fmu = plant();
    let mut p = fmu.instantiate("lengths").unwrap();
    p.setup(10.0).unwrap();
    p.enter_init().unwrap();
    let vrs = fmu.vrs(&["Vp", "Vy"]).unwrap();
    let e = p.set_real(&vrs, &[1.0]).unwrap_err();
    assert_eq!(
        e,
        "Heli2DofPlant (lengths): fmi2SetReal: 2 value references but 1 values"
    );
    let mut out = [0.0; 1];
    let e = p.get_real(&vrs, &mut out).unwrap_err();
    assert!(
        e.contains("fmi2GetReal: 2 value references but 1 values"),
        "{e}"
    );
    // Nothing reached the FMU: the instance goes on as if the calls had not been made.
    p.set_real(&vrs, &[1.0, 2.0]).unwrap();
    p.exit_init().unwrap();
    let mut u = [0.0; 2];
    p.get_real(&vrs, &mut u).unwrap();
    assert_eq!(u, [1.0, 2.0]);
}

#[test]
fn a_refused_call_names_the_fmu_the_call_the_time_the_status_and_the_fmus_message() {
    let fmu = plant();
    let mut p = fmu.instantiate("refused").unwrap();
    p.setup(10.0).unwrap();
    p.enter_init().unwrap();
    let m = fmu.vrs(&["m"]).unwrap();
    let e = p.set_real(&m, &[-1.0]).unwrap_err();
    assert!(
        e.starts_with("Heli2DofPlant (refused): fmi2SetReal failed at t = 0: fmi2Error; FMU log: "),
        "{e}"
    );
    assert!(e.contains("outside its declared range"), "{e}");
    // The FMU refused the value and kept its own: the instance is still usable.
    p.exit_init().unwrap();
    let mut v = [0.0; 1];
    p.get_real(&m, &mut v).unwrap();
    assert_eq!(v[0], fmu.start("m").unwrap());
    // A step that the FMU refuses, from a point other than its time.
    p.time = 0.5;
    let e = p.do_step(0.5, 0.001).unwrap_err();
    assert!(e.contains("fmi2DoStep failed at t = 0.5: fmi2Error"), "{e}");
}

#[test]
fn one_loaded_fmu_runs_instances_on_several_threads_at_once_with_the_results_of_one() {
    let pair = Pair::load(&fmu_dir()).unwrap();
    let spec = s1(2.0);
    let alone = couple(&pair, &spec).unwrap();
    let together: Vec<_> = std::thread::scope(|s| {
        let runs: Vec<_> = (0..4).map(|_| s.spawn(|| couple(&pair, &spec))).collect();
        runs.into_iter()
            .map(|r| r.join().unwrap().unwrap())
            .collect()
    });
    for run in together {
        assert_eq!(run.len(), alone.len());
        assert!(
            run.iter()
                .zip(&alone)
                .all(|(a, b)| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()))
        );
    }
}

#[test]
fn a_thousand_instances_come_and_go_through_one_load() {
    let fmu = plant();
    let vr = fmu.vrs(&["theta"]).unwrap();
    for i in 0..1000 {
        let mut p = fmu.instantiate(&format!("p{i}")).unwrap();
        p.setup(1.0).unwrap();
        p.enter_init().unwrap();
        p.exit_init().unwrap();
        let mut x = [f64::NAN; 1];
        p.get_real(&vr, &mut x).unwrap();
        assert!(x[0].is_finite());
    }
}
