//! The FMI 3.0 FMUs through an independent importer (the `fmi` crate's FMI 3.0 side): the
//! co-simulation closed loop (FMI 3.0 plant, FMI 2.0 controller) equals the direct loop bit for
//! bit, and Model Exchange gives eq. (1).

#![allow(clippy::unwrap_used, clippy::indexing_slicing)]

use fmi::EventFlags;
use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation as _, Common as _};
use fmi::fmi3::import::Fmi3Import;
use fmi::fmi3::{CoSimulation, Common, Fmi3Model, GetSet, ModelExchange};
use fmi::traits::FmiImport;
use heli::Vec2;
use heli::closed_loop::{self, Setup};
use heli::control::ControllerConfig;
use heli::integrator::{Method, SineDisturbance};
use heli::plant::{PlantParams, acceleration};
use heli::reference::Reference;
use std::collections::HashMap;
use std::path::PathBuf;

/// The packaged FMU, with changes for this importer only. fmi-schema 0.8 parses FMI 3.0 strictly
/// against an incomplete schema, so it refuses valid model descriptions: its `BaseUnit` reads the
/// ampere and kelvin exponents from `a` and `k` (the XSD has `A` and `K`), and its `Float64`
/// variable knows neither `quantity`, `unit`, `displayUnit` nor `nominal`, nor array
/// `<Dimension>`s. The copy lower-cases the exponents and drops those attributes; the binary and
/// everything else are as shipped. The controller, whose estimates are arrays, cannot be read by
/// this importer at all, so the closed loop below couples the FMI 3.0 plant with the FMI 2.0
/// controller.
fn fmu(id: &str) -> PathBuf {
    use std::io::{Read, Write};
    let src =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../../target/fmu/fmi3/{id}.fmu"));
    let dir = std::env::temp_dir().join(format!("heli2dof-fmi3-import-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join(format!("{id}.fmu"));
    let mut zin = zip::ZipArchive::new(std::fs::File::open(&src).unwrap()).unwrap();
    let mut zout = zip::ZipWriter::new(std::fs::File::create(&out).unwrap());
    for i in 0..zin.len() {
        let mut f = zin.by_index(i).unwrap();
        let mut data = Vec::new();
        f.read_to_end(&mut data).unwrap();
        if f.name() == "modelDescription.xml" {
            let text = String::from_utf8(data).unwrap();
            let text = text.replace(" A=\"", " a=\"").replace(" K=\"", " k=\"");
            let lines: Vec<String> = text
                .lines()
                // Nor does it read an <Annotation>'s content (ours lists the platforms inside).
                .filter(|l| {
                    let t = l.trim_start();
                    !(t.starts_with("<Annotations>")
                        || t.starts_with("<Annotation ")
                        || t.starts_with("</Annotations>"))
                })
                .map(|l| {
                    if l.trim_start().starts_with("<Float64 ") {
                        strip_attributes(l, &["quantity", "unit", "displayUnit", "nominal"])
                    } else {
                        l.to_owned()
                    }
                })
                .collect();
            data = lines.join("\n").into_bytes();
        }
        zout.start_file(f.name(), zip::write::SimpleFileOptions::default())
            .unwrap();
        zout.write_all(&data).unwrap();
    }
    zout.finish().unwrap();
    out
}

fn vrs(import: &Fmi3Import) -> HashMap<String, u32> {
    import
        .model_description()
        .model_variables
        .iter_abstract()
        .map(|v| (v.name().to_owned(), v.value_reference()))
        .collect()
}

fn strip_attributes(line: &str, names: &[&str]) -> String {
    let mut out = line.to_owned();
    for n in names {
        let key = format!(" {n}=\"");
        while let Some(a) = out.find(&key) {
            let b = out[a + key.len()..].find('"').unwrap() + a + key.len() + 1;
            out.replace_range(a..b, "");
        }
    }
    out
}

const H: f64 = 1e-3;
const N: usize = 10_000;

#[test]
fn fmi3_plant_with_fmi2_controller_equals_the_direct_loop() {
    let pi: Fmi3Import = fmi::import::from_path(fmu("Heli2DofPlant")).unwrap();
    let ci: Fmi2Import = fmi::import::from_path(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target/fmu/Heli2DofController.fmu"),
    )
    .unwrap();
    let pv = vrs(&pi);
    let cv: HashMap<String, u32> = ci
        .model_description()
        .model_variables
        .variables
        .iter()
        .map(|v| (v.name.clone(), v.value_reference))
        .collect();
    let mut plant = pi
        .instantiate_cs("plant", false, false, false, false, &[])
        .unwrap();
    let mut ctrl = ci.instantiate_cs("controller", false, false).unwrap();
    let stop = Some(N as f64 * H);
    plant.enter_initialization_mode(None, 0.0, stop).unwrap();
    ctrl.setup_experiment(None, 0.0, stop).unwrap();
    ctrl.enter_initialization_mode().unwrap();
    plant.exit_initialization_mode().unwrap();
    ctrl.exit_initialization_mode().unwrap();
    let y_vr: Vec<u32> = ["theta", "psi", "dtheta", "dpsi"]
        .iter()
        .map(|n| pv[*n])
        .collect();
    let c_in: Vec<u32> = ["theta", "psi", "dtheta", "dpsi"]
        .iter()
        .map(|n| cv[*n])
        .collect();
    let (u_vr, p_in) = ([cv["Vp"], cv["Vy"]], [pv["Vp"], pv["Vy"]]);
    let (mut y, mut u) = ([0.0; 4], [0.0; 2]);
    let mut theta = Vec::with_capacity(N);
    let (mut ev, mut term, mut early, mut last) = (false, false, false, 0.0);
    for k in 0..N {
        let t = k as f64 * H;
        plant.get_float64(&y_vr, &mut y).unwrap();
        ctrl.set_real(&c_in, &y).unwrap();
        ctrl.get_real(&u_vr, &mut u).unwrap();
        plant.set_float64(&p_in, &u).unwrap();
        theta.push(y[0]);
        let h = (k + 1) as f64 * H - t;
        ctrl.do_step(t, h, true).unwrap();
        plant
            .do_step(t, h, true, &mut ev, &mut term, &mut early, &mut last)
            .unwrap();
        assert!(!ev && !term && !early);
    }
    assert_eq!(last, N as f64 * H);
    let setup = Setup {
        plant: PlantParams::NOMINAL,
        disturbance: SineDisturbance {
            amp: Vec2::zeros(),
            omega: 2.5,
        },
        v_max_plant: heli::Vec2::new(24.0, 24.0),
        method: Method::Rk4,
        h_max: 1e-3,
        controller: ControllerConfig::paper(),
        reference: Reference::paper_default(),
    };
    let grid: Vec<f64> = (0..N).map(|k| k as f64 * H).collect();
    let mut direct = Vec::with_capacity(N);
    closed_loop::run(&setup, &grid, |s| direct.push(s.state.x[0])).unwrap();
    let first = theta
        .iter()
        .zip(&direct)
        .position(|(a, b)| a.to_bits() != b.to_bits());
    assert!(first.is_none(), "theta differs first at step {first:?}");
}

#[test]
fn fmi3_model_exchange_gives_eq1() {
    let pi: Fmi3Import = fmi::import::from_path(fmu("Heli2DofPlant")).unwrap();
    let pv = vrs(&pi);
    let mut p = pi.instantiate_me("plant", false, false).unwrap();
    p.enter_initialization_mode(None, 0.0, None).unwrap();
    p.exit_initialization_mode().unwrap();
    let mut flags = EventFlags::default();
    p.update_discrete_states(&mut flags).unwrap();
    assert!(!flags.discrete_states_need_update && flags.next_event_time.is_none());
    p.enter_continuous_time_mode().unwrap();
    // The four of eq. (1) and the two motor lag states (unused without a lag).
    assert_eq!(p.get_number_of_continuous_states().unwrap(), 6);
    let x = [0.4, 0.3, -0.7, 1.3, 0.0, 0.0];
    p.set_time(0.5).unwrap();
    p.set_continuous_states(&x).unwrap();
    p.set_float64(&[pv["Vp"], pv["Vy"]], &[2.0, 3.5]).unwrap();
    let mut dx = [0.0; 6];
    p.get_continuous_state_derivatives(&mut dx).unwrap();
    let a = acceleration(
        &PlantParams::NOMINAL,
        &Vec2::new(x[0], x[1]),
        &Vec2::new(x[2], x[3]),
        &Vec2::new(2.0, 3.5),
        &Vec2::zeros(),
    );
    assert_eq!(dx, [x[2], x[3], a[0], a[1], 0.0, 0.0]);
}
