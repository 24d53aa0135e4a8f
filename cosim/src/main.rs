//! `heli-cosim` (also `cargo xtask cosim`): run scenarios natively, time the suites, and tabulate
//! the plant integrator's accuracy per cost.

use heli_cosim::{Pair, floor, scenario, simulate};
use std::process::ExitCode;
use std::time::Instant;

mod cli;
use cli::{Cli, Cmd, Workload};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Why the command stopped: the user's input (exit 2: a scenario file, a name, an FMU that cannot
/// be loaded, an --out that cannot be made), or a run that failed (exit 1).
enum Stop {
    Usage(String),
    Failed(String),
}

impl From<String> for Stop {
    fn from(e: String) -> Self {
        Stop::Failed(e)
    }
}

impl From<&str> for Stop {
    fn from(e: &str) -> Self {
        Stop::Failed(e.to_owned())
    }
}

fn usage<T>(r: Result<T, String>) -> Result<T, Stop> {
    r.map_err(Stop::Usage)
}

fn main() -> ExitCode {
    let cli = cli::parse_or_exit("heli-cosim", std::env::args_os());
    match real_main(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Stop::Usage(e)) => {
            eprintln!("heli-cosim: {e}");
            ExitCode::from(2)
        }
        Err(Stop::Failed(e)) => {
            eprintln!("heli-cosim: {e}; nothing was written");
            ExitCode::FAILURE
        }
    }
}

/// Writes every run's CSV into a staging folder inside `out`, and moves them into place only
/// when all have run: a failed run leaves `out` as it was.
fn run_into(out: &std::path::Path, pair: &Pair, specs: &[scenario::RunSpec]) -> Result<(), Stop> {
    let made = !out.exists();
    usage(
        std::fs::create_dir_all(out)
            .map_err(|e| format!("--out {}: cannot be made ({e})", out.display())),
    )?;
    let staging = out.join(format!(".staging-{}", std::process::id()));
    let written = (|| -> Result<(), Stop> {
        usage(
            std::fs::create_dir_all(&staging)
                .map_err(|e| format!("--out {}: cannot be written ({e})", out.display())),
        )?;
        for s in specs {
            simulate(pair, s)?.write_csv(&staging.join(format!("{}.csv", s.name())))?;
        }
        for s in specs {
            let name = format!("{}.csv", s.name());
            std::fs::rename(staging.join(&name), out.join(&name))
                .map_err(|e| format!("{}: {e}", out.join(&name).display()))?;
        }
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&staging);
    if written.is_err() && made {
        let _ = std::fs::remove_dir(out);
    }
    written
}

fn real_main(cli: Cli) -> Result<(), Stop> {
    let text = usage(
        std::fs::read_to_string(&cli.scenario_file)
            .map_err(|e| format!("--scenario-file {}: {e}", cli.scenario_file.display())),
    )?;
    let load = || usage(Pair::load(&cli.fmu_dir));
    match cli.cmd {
        Cmd::Run {
            ref out,
            ref scenarios,
            ref laws,
        } => {
            let specs = usage(scenario::runs(&text, scenarios.as_deref(), laws.as_deref()))?;
            let pair = load()?;
            run_into(out, &pair, &specs)?;
            println!("wrote {} runs to {}", specs.len(), out.display());
        }
        Cmd::Bench { reps } => {
            let specs = usage(scenario::runs(&text, None, None))?;
            let pair = load()?;
            let mut native = Vec::new();
            let mut coupling = Vec::new();
            let mut direct = Vec::new();
            for _ in 0..reps {
                let t0 = Instant::now();
                for s in &specs {
                    std::hint::black_box(simulate(&pair, s)?);
                }
                native.push(t0.elapsed().as_secs_f64() * 1e3);
                let t0 = Instant::now();
                for s in &specs {
                    std::hint::black_box(heli_cosim::couple(&pair, s)?);
                }
                coupling.push(t0.elapsed().as_secs_f64() * 1e3);
                let t0 = Instant::now();
                for s in &specs {
                    std::hint::black_box(floor::simulate(s)?);
                }
                direct.push(t0.elapsed().as_secs_f64() * 1e3);
            }
            println!("suite_runs {}", specs.len());
            println!("native_suite_ms {:.3}", median(native));
            println!("coupling_suite_ms {:.3}", median(coupling));
            println!("floor_suite_ms {:.3}", median(direct));
        }
        Cmd::Accuracy { reps } => {
            let pair = load()?;
            accuracy(&pair, &text, reps)?;
        }
        Cmd::Profile {
            steps,
            only: Workload::Floor,
        } => {
            // The same closed loop over the heli crate, no FMI: S1 with SRASMC at the FMUs'
            // defaults (what the FMU loop below runs), `steps` communication points.
            let spec = profiled_s1(&text, steps)?;
            let samples = floor::simulate(&spec)?;
            println!("final state {:?}", samples.last().map(|s| s.state.x));
        }
        Cmd::Profile {
            steps,
            only: Workload::Study,
        } => {
            // One study run (the metrics folded as it goes, no recording) of the same S1 with
            // SRASMC, `steps` communication points: what `heli2dof_native` runs per sample.
            let spec = profiled_s1(&text, steps)?;
            let pair = load()?;
            let o = heli_cosim::study::run(&pair, &spec, false);
            println!("{} {:?}", o.status.label(), o.metrics.first());
        }
        Cmd::Profile { steps, only } => {
            let pair = load()?;
            let mut p = pair.plant.instantiate("profile")?;
            p.inst_setup_unbounded();
            let mut c = pair.controller.instantiate("profile")?;
            c.inst_setup_unbounded();
            let (u_vr, y_vr) = (
                pair.plant.vrs(&["Vp", "Vy"])?,
                pair.plant.vrs(&heli_cosim::MEASURED)?,
            );
            let (m_vr, o_vr) = (
                pair.controller.vrs(&heli_cosim::MEASURED)?,
                pair.controller.vrs(&["Vp", "Vy"])?,
            );
            let (mut y, mut u) = ([0.0; 4], [0.0; 2]);
            for k in 0..steps {
                let t = k as f64 * 1e-3;
                if only == Workload::Plant {
                    p.set_real(&u_vr, &[0.2992, 3.087])?;
                    p.do_step(t, 1e-3)?;
                    continue;
                }
                if only == Workload::Controller {
                    c.set_real(&m_vr, &[0.3, 0.5, 0.0, 0.0])?;
                    c.get_real(&o_vr, &mut u)?;
                    c.do_step(t, 1e-3)?;
                    continue;
                }
                p.get_real(&y_vr, &mut y)?;
                c.set_real(&m_vr, &y)?;
                c.get_real(&o_vr, &mut u)?;
                p.set_real(&u_vr, &u)?;
                c.do_step(t, 1e-3)?;
                p.do_step(t, 1e-3)?;
            }
            println!("final state {y:?}");
        }
    }
    Ok(())
}

/// The run `heli-cosim profile` measures: S1 with SRASMC, `steps` communication points of 1 ms.
fn profiled_s1(text: &str, steps: usize) -> Result<scenario::RunSpec, String> {
    let mut spec = scenario::runs(text, Some(&["S1".to_owned()]), Some(&["srasmc".to_owned()]))?
        .into_iter()
        .next()
        .ok_or("no S1 scenario")?;
    spec.stop_time = steps as f64 * 1e-3;
    Ok(spec)
}

/// Replays the voltages of the S4 SRASMC run into the plant FMU alone, for every integrator
/// setting, against RK4 at 1/64 of the default step.
fn accuracy(pair: &Pair, text: &str, reps: usize) -> Result<(), String> {
    let specs = scenario::runs(text, Some(&["S4".to_owned()]), Some(&["srasmc".to_owned()]))?;
    let spec = specs.first().ok_or("no S4 scenario")?;
    let cols = simulate(pair, spec)?;
    let vp = cols.get("Vp").ok_or("no Vp")?.to_vec();
    let vy = cols.get("Vy").ok_or("no Vy")?.to_vec();
    let t = cols.get("time").ok_or("no time")?.to_vec();
    let run = |method: i32, h_max: f64| -> Result<(Vec<[f64; 4]>, f64), String> {
        let mut times = Vec::new();
        let mut states = Vec::new();
        for _ in 0..reps {
            let mut p = pair.plant.instantiate("accuracy")?;
            p.setup(spec.stop_time)?;
            p.enter_init()?;
            let mut vals = std::collections::BTreeMap::new();
            for (k, f) in &spec.plant_scale {
                vals.insert(k.clone(), toml::Value::Float(pair.plant.start(k)? * f));
            }
            vals.extend(spec.plant.clone());
            vals.insert("integrator".into(), toml::Value::Integer(i64::from(method)));
            vals.insert("h_max".into(), toml::Value::Float(h_max));
            p.set_named(&vals)?;
            p.exit_init()?;
            let (u_vr, y_vr) = (
                pair.plant.vrs(&["Vp", "Vy"])?,
                pair.plant.vrs(&heli_cosim::MEASURED)?,
            );
            let mut rec = Vec::with_capacity(t.len());
            let mut y = [0.0; 4];
            let t0 = Instant::now();
            for k in 0..t.len() {
                p.set_real(
                    &u_vr,
                    &[
                        vp.get(k).copied().unwrap_or(0.0),
                        vy.get(k).copied().unwrap_or(0.0),
                    ],
                )?;
                p.get_real(&y_vr, &mut y)?;
                rec.push(y);
                if let (Some(a), Some(b)) = (t.get(k), t.get(k + 1)) {
                    p.do_step(*a, b - a)?;
                }
            }
            times
                .push(t0.elapsed().as_secs_f64() * 1e9 / (t.len().saturating_sub(1).max(1)) as f64);
            states = rec;
        }
        Ok((states, median(times)))
    };
    // Reference: RK4 at 1/16 of the default step (truncation error ~1e-15); finer steps only
    // add rounding (10 s x 16 x 1000 substeps), shown by the two checks printed first.
    let (reference, _) = run(3, 1e-3 / 16.0)?;
    let split = |a: &[[f64; 4]], b: &[[f64; 4]]| {
        let mut e = (0.0f64, 0.0f64);
        for (x, y) in a.iter().zip(b) {
            e.0 = e.0.max((x[0] - y[0]).abs()).max((x[1] - y[1]).abs());
            e.1 = e.1.max((x[2] - y[2]).abs()).max((x[3] - y[3]).abs());
        }
        e
    };
    for div in [8.0, 64.0] {
        let (other, _) = run(3, 1e-3 / div)?;
        let (ea, er) = split(&other, &reference);
        println!(
            "reference check: RK4 at h/{div} differs from RK4 at h/16 by {ea:.1e} rad, {er:.1e} rad/s"
        );
    }
    println!();
    println!(
        "| integrator | h_max [s] | substeps per 1 ms | max angle error [rad] | max rate error [rad/s] | ns per SetReal+GetReal+DoStep |"
    );
    println!("|---|---|---|---|---|---|");
    for (name, m) in [("euler", 1), ("heun", 2), ("rk4", 3)] {
        for div in [1.0, 2.0, 4.0] {
            let h = 1e-3 / div;
            let (s, ns) = run(m, h)?;
            let (ea, er) = split(&s, &reference);
            println!("| {name} | {h:.2e} | {div} | {ea:.1e} | {er:.1e} | {ns:.0} |");
        }
    }
    Ok(())
}
