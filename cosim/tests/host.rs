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
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../python/heli2dof/spec/scenarios.toml"),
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

/// The names in `dir`, sorted.
fn names(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// A copy of the packaged plant FMU in `dir`: its entries that `keep` accepts, and the `extra`
/// entries (name, text).
fn plant_with(dir: &std::path::Path, keep: fn(&str) -> bool, extra: &[(&str, &str)]) -> PathBuf {
    use std::io::Write;
    let src = std::fs::File::open(fmu_dir().join("Heli2DofPlant.fmu")).unwrap();
    let mut src = zip::ZipArchive::new(src).unwrap();
    let out = dir.join("Heli2DofPlant.fmu");
    let mut w = zip::ZipWriter::new(std::fs::File::create(&out).unwrap());
    for i in 0..src.len() {
        let entry = src.by_index(i).unwrap();
        if keep(entry.name()) {
            w.raw_copy_file(entry).unwrap();
        }
    }
    for (name, text) in extra {
        w.start_file(*name, zip::write::SimpleFileOptions::default())
            .unwrap();
        w.write_all(text.as_bytes()).unwrap();
    }
    w.finish().unwrap();
    out
}

#[test]
fn a_loaded_fmu_without_resources_leaves_nothing_in_the_temporary_folder() {
    let root = tempfile::tempdir().unwrap();
    let fmu = Fmu::load_unpacking_in(&fmu_dir().join("Heli2DofPlant.fmu"), root.path()).unwrap();
    // Loaded and usable, and its unpacked binary already gone.
    assert!(names(root.path()).is_empty(), "{:?}", names(root.path()));
    let mut p = fmu.instantiate("p").unwrap();
    p.setup(1.0).unwrap();
    p.enter_init().unwrap();
    p.exit_init().unwrap();
    p.do_step(0.0, 1e-3).unwrap();
}

#[cfg(all(target_os = "linux", target_arch = "x86_64"))]
#[test]
fn an_fmu_with_resources_keeps_them_unpacked_while_it_is_loaded_and_no_longer() {
    let src = tempfile::tempdir().unwrap();
    let path = plant_with(src.path(), |_| true, &[("resources/table.txt", "1 2 3\n")]);
    let root = tempfile::tempdir().unwrap();
    let fmu = Fmu::load_unpacking_in(&path, root.path()).unwrap();
    let dirs = names(root.path());
    assert_eq!(dirs.len(), 1, "{dirs:?}");
    let unpacked = root.path().join(&dirs[0]);
    assert_eq!(
        std::fs::read_to_string(unpacked.join("resources/table.txt")).unwrap(),
        "1 2 3\n"
    );
    // Only the binary for this platform and the resources: not the other platforms' binaries.
    assert_eq!(names(&unpacked.join("binaries")), ["linux64"]);
    drop(fmu);
    assert!(names(root.path()).is_empty(), "{:?}", names(root.path()));
}

#[test]
fn an_archive_entry_that_climbs_out_of_the_folder_is_refused_and_nothing_is_left() {
    let src = tempfile::tempdir().unwrap();
    let path = plant_with(
        src.path(),
        |_| true,
        &[("resources/../../escaped.txt", "x")],
    );
    let root = tempfile::tempdir().unwrap();
    let e = Fmu::load_unpacking_in(&path, root.path())
        .err()
        .expect("an escaping entry must be refused");
    assert!(
        e.contains("resources/../../escaped.txt: not a path inside the archive"),
        "{e}"
    );
    assert!(names(root.path()).is_empty(), "{:?}", names(root.path()));
    assert!(!src.path().join("escaped.txt").exists());
}

#[cfg(all(target_os = "linux", target_arch = "x86_64"))]
#[test]
fn an_archive_without_this_platforms_binary_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = plant_with(dir.path(), |name| name == "modelDescription.xml", &[]);
    let root = tempfile::tempdir().unwrap();
    let e = Fmu::load_unpacking_in(&path, root.path()).err().unwrap();
    assert!(
        e.ends_with("the archive has no binaries/linux64/Heli2DofPlant.so"),
        "{e}"
    );
    assert!(names(root.path()).is_empty());
}

/// A process killed without unwinding (a Dask worker at a cluster's close, `kill -9`) while its
/// FMUs are loaded leaves nothing in its temporary directory.
#[cfg(target_os = "linux")]
#[test]
fn a_runner_killed_while_its_fmus_are_loaded_leaves_nothing_behind() {
    use std::time::{Duration, Instant};
    let tmp = tempfile::tempdir().unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_heli-cosim"))
        .args(["--fmu-dir"])
        .arg(fmu_dir())
        .args(["profile", "--only", "loop", "--steps", "1000000000"])
        // The scenario file's default path is the workspace root's.
        .current_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".."))
        .env("TMPDIR", tmp.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let maps = format!("/proc/{}/maps", child.id());
    let deadline = Instant::now() + Duration::from_secs(30);
    let loaded = loop {
        let m = std::fs::read_to_string(&maps).unwrap_or_default();
        if m.contains("Heli2DofPlant.so") && m.contains("Heli2DofController.so") {
            break m;
        }
        assert!(
            Instant::now() < deadline,
            "the runner did not load both FMUs in 30 s: {:?}, {m}",
            child.try_wait()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let left = names(tmp.path());
    child.kill().unwrap();
    child.wait().unwrap();
    // Both binaries are mapped from files that no longer exist.
    assert!(
        loaded
            .lines()
            .filter(|l| l.contains("Heli2DofPlant.so"))
            .all(|l| l.ends_with("(deleted)")),
        "{loaded}"
    );
    assert!(left.is_empty(), "while running: {left:?}");
    assert!(names(tmp.path()).is_empty(), "{:?}", names(tmp.path()));
}
