//! Criterion benchmarks: the FMUs through their C ABI (via the `fmi` crate), and the model
//! functions called directly. Run with `cargo bench -p heli-bench` (FMUs from `cargo xtask fmus`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use criterion::{Criterion, criterion_group, criterion_main};
use heli::Vec2;
use heli::control::{ControllerConfig, Estimates, Measurement};
use heli::integrator::{Method, PlantState, SineDisturbance, StepInputs, advance};
use heli::plant::{Coefficients, PlantParams};
use heli::reference::{RefKind, Reference};
use heli_cosim::Pair;
use std::hint::black_box;
use std::path::Path;

const H: f64 = 1e-3;

fn pair() -> Pair {
    Pair::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/fmu"))
        .expect("run `cargo xtask fmus` first")
}

fn benches(c: &mut Criterion) {
    let pair = pair();
    let hover = heli::plant::hover_voltages(&PlantParams::NOMINAL, 0.0).unwrap();

    // Plant: fmi2SetReal(Vp, Vy) + fmi2DoStep at h = 1 ms.
    let mut p = pair.plant.instantiate("bench").unwrap();
    p.inst_setup_unbounded();
    let u_vr = pair.plant.vrs(&["Vp", "Vy"]).unwrap();
    let mut t = 0.0;
    c.bench_function("plant: SetReal(Vp,Vy) + DoStep(1 ms)", |b| {
        b.iter(|| {
            p.set_real(&u_vr, &[hover[0], hover[1]]).unwrap();
            p.do_step(t, H).unwrap();
            t += H;
        })
    });

    // The same with the plant's rig effects on (lag and dead band, encoders, noise, stops):
    // the cost of the rig path against the paper's.
    let mut pr = pair.plant.instantiate("bench-rig").unwrap();
    pr.setup(1e9).unwrap();
    pr.enter_init().unwrap();
    let rig: std::collections::BTreeMap<String, toml::Value> = [
        ("tau_p", toml::Value::Float(0.02)),
        ("tau_y", toml::Value::Float(0.02)),
        ("dead_band_p", toml::Value::Float(0.1)),
        ("dead_band_y", toml::Value::Float(0.1)),
        ("counts_theta", toml::Value::Integer(4096)),
        ("counts_psi", toml::Value::Integer(8192)),
        ("noise_theta", toml::Value::Float(4.4e-4)),
        ("noise_psi", toml::Value::Float(2.2e-4)),
        ("pitch_stop", toml::Value::Boolean(true)),
        ("theta_min", toml::Value::Float(-1.5)),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect();
    pr.set_named(&rig).unwrap();
    pr.exit_init().unwrap();
    let mut tr = 0.0;
    c.bench_function(
        "plant, rig effects on: SetReal(Vp,Vy) + DoStep(1 ms)",
        |b| {
            b.iter(|| {
                pr.set_real(&u_vr, &[hover[0], hover[1]]).unwrap();
                pr.do_step(tr, H).unwrap();
                tr += H;
            })
        },
    );

    // Controller: set 4 measurements, get Vp and Vy, step.
    let mut k = pair.controller.instantiate("bench").unwrap();
    k.inst_setup_unbounded();
    let m_vr = pair.controller.vrs(&heli_cosim::MEASURED).unwrap();
    let o_vr = pair.controller.vrs(&["Vp", "Vy"]).unwrap();
    let mut u = [0.0; 2];
    let mut tc = 0.0;
    let mut n = 0u64;
    c.bench_function("controller: SetReal(4) + GetReal(Vp,Vy) + DoStep", |b| {
        b.iter(|| {
            n += 1;
            let wiggle = 1e-4 * ((n % 7) as f64);
            k.set_real(&m_vr, &[0.3 + wiggle, 0.5, wiggle, 0.0])
                .unwrap();
            k.get_real(&o_vr, &mut u).unwrap();
            k.do_step(tc, H).unwrap();
            tc += H;
            black_box(u);
        })
    });

    // The same, sampled at 2 ms with filtered rates and one step of delay.
    let mut kr = pair.controller.instantiate("bench-rig").unwrap();
    kr.setup(1e9).unwrap();
    kr.enter_init().unwrap();
    let timing: std::collections::BTreeMap<String, toml::Value> = [
        ("sample_period", toml::Value::Float(2e-3)),
        ("output_delay", toml::Value::Integer(1)),
        ("velocity_source", toml::Value::String("filtered".into())),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect();
    kr.set_named(&timing).unwrap();
    kr.exit_init().unwrap();
    let mut tk = 0.0;
    c.bench_function(
        "controller, sampled (2 ms, filtered rates, 1 step late): SetReal(4) + GetReal(Vp,Vy) + DoStep",
        |b| {
            b.iter(|| {
                n += 1;
                let wiggle = 1e-4 * ((n % 7) as f64);
                kr.set_real(&m_vr, &[0.3 + wiggle, 0.5, wiggle, 0.0])
                    .unwrap();
                kr.get_real(&o_vr, &mut u).unwrap();
                kr.do_step(tk, H).unwrap();
                tk += H;
                black_box(u);
            })
        },
    );

    // One closed-loop communication step through both FMUs.
    let mut p2 = pair.plant.instantiate("bench2").unwrap();
    p2.inst_setup_unbounded();
    let mut k2 = pair.controller.instantiate("bench2").unwrap();
    k2.inst_setup_unbounded();
    let y_vr = pair.plant.vrs(&heli_cosim::MEASURED).unwrap();
    let mut y = [0.0; 4];
    let mut tl = 0.0;
    c.bench_function(
        "closed loop: one communication step through both FMUs",
        |b| {
            b.iter(|| {
                p2.get_real(&y_vr, &mut y).unwrap();
                k2.set_real(&m_vr, &y).unwrap();
                k2.get_real(&o_vr, &mut u).unwrap();
                p2.set_real(&u_vr, &u).unwrap();
                k2.do_step(tl, H).unwrap();
                p2.do_step(tl, H).unwrap();
                tl += H;
            })
        },
    );

    // The same arithmetic without FMI.
    let params = PlantParams::NOMINAL;
    let dist = SineDisturbance {
        amp: Vec2::zeros(),
        omega: 2.5,
    };
    let mut s = PlantState::default();
    let mut td = 0.0;
    let coef = Coefficients::of(&params);
    c.bench_function("model: one RK4 step of eq. (1) (no FMI)", |b| {
        b.iter(|| {
            let inputs = StepInputs {
                coef: &coef,
                u: hover,
                d_ext: Vec2::zeros(),
                d_int: &dist,
            };
            s = advance(Method::Rk4, &inputs, td, black_box(&s), H, H);
            td += H;
        })
    });
    let cfg = ControllerConfig::paper();
    let mut est = Estimates::nominal(&cfg.p_nom);
    let det_min = 1e-3 * est.g.determinant().abs();
    let mut xi = Vec2::zeros();
    let reference = Reference {
        kind: RefKind::MinimumJerk,
        target: Vec2::new(0.3, 0.5),
        start: 0.0,
        duration: 1.0,
        sine_amp: Vec2::zeros(),
        sine_omega: 1.0,
    };
    let mut tk = 0.0;
    c.bench_function("model: SRASMC output + adaptation (no FMI)", |b| {
        b.iter(|| {
            let m = Measurement {
                x: Vec2::new(0.3, 0.5),
                dx: Vec2::new(1e-3, 0.0),
            };
            let out = cfg
                .output(&est, black_box(&m), &reference.at(tk % 2.0))
                .unwrap();
            cfg.adapt(&mut est, &mut xi, &out, H, det_min);
            tk += H;
            black_box(out.u);
        })
    });
}

criterion_group!(name = fmu; config = Criterion::default().sample_size(50).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2)); targets = benches);
criterion_main!(fmu);
