//! `cargo xtask bench`: every benchmark in stages (criterion, callgrind's instruction counts, the
//! Python benchmarks), written to target/bench/.

use crate::fmus::fmus;
use crate::proc::{Stages, cargo, run, run_tee, shown};
use crate::setup::{python, setup};
use crate::{Failure, Res, msrv, root};
use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

pub(crate) fn figure(text: &str, key: &str) -> Res<f64> {
    text.lines()
        .find_map(|l| l.strip_prefix(key).and_then(|v| v.trim().parse().ok()))
        .ok_or_else(|| Failure::Msg(format!("no `{key}` in the benchmark output")))
}

pub(crate) fn cosim_bin() -> PathBuf {
    root().join("target/release/heli-cosim")
}

/// Output of a benchmark command, shown as it comes, failing on a non-zero exit.
pub(crate) fn bench_output(cmd: &mut Command) -> Res<String> {
    let (status, text) = run_tee(cmd)?;
    if status.success() {
        Ok(text)
    } else {
        Err(format!("`{}` failed with {status}", shown(cmd)).into())
    }
}

/// Instructions per closed-loop communication step (callgrind: repeatable on a noisy machine),
/// through both FMUs and over the `heli` crate without FMI, from two run lengths each so that
/// start-up cancels out.
pub(crate) fn instructions_per_step() -> Res<Option<Instructions>> {
    if Command::new("valgrind").arg("--version").output().is_err() {
        return Ok(None);
    }
    let count = |only: &str, steps: u32| -> Res<f64> {
        let out = root().join(format!("target/bench/callgrind.{only}.{steps}.out"));
        eprintln!("xtask: callgrind, {steps} closed-loop steps ({only})");
        let o = Command::new("valgrind")
            .args([
                "--tool=callgrind",
                &format!("--callgrind-out-file={}", out.display()),
            ])
            .arg(cosim_bin())
            .args(["profile", "--only", only, "--steps", &steps.to_string()])
            .current_dir(root())
            .output()
            .map_err(|e| e.to_string())?;
        let err = String::from_utf8_lossy(&o.stderr);
        err.lines()
            .find_map(|l| {
                l.split("I   refs:")
                    .nth(1)
                    .map(|v| v.trim().replace(',', ""))
            })
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| Failure::Msg("no instruction count from callgrind".to_owned()))
    };
    let per =
        |only: &str| -> Res<f64> { Ok((count(only, 30_000)? - count(only, 10_000)?) / 20_000.0) };
    Ok(Some(Instructions {
        coupling: per("loop")?,
        study: per("study")?,
        floor: per("floor")?,
    }))
}

/// Instructions per communication point of S1 with SRASMC, each the difference of two run
/// lengths: the 6 coupling calls, a study run (the coupling, the guards and the folded
/// metrics, what `heli2dof_native` runs per sample) and the no-FMI floor.
pub(crate) struct Instructions {
    pub(crate) coupling: f64,
    pub(crate) study: f64,
    pub(crate) floor: f64,
}

/// `heli-cosim`, built together with the Python extension's crate: alone, cargo would resolve
/// the shared dependencies' features without PyO3's and compile some 36 crates a second time
/// (about 54 s cold on 2 cores); together they resolve as the set-up's maturin build did, and
/// only the runner and the extension's last crates build (about 26 s).
pub(crate) fn build_native_runner() -> Res {
    run(cargo().args([
        "build",
        "--release",
        "-p",
        "heli-cosim",
        "-p",
        "heli2dof-native",
    ]))
}

pub(crate) fn bench(reps: u32) -> Res {
    let mut st = Stages::new();
    st.run("set-up", || setup(true))?;
    st.run("build and package the FMUs", fmus)?;
    st.run("build the native runner", build_native_runner)?;
    std::fs::create_dir_all(root().join("target/bench")).map_err(|e| e.to_string())?;
    let reps = reps.to_string();
    let native = st.run("native runner suites", || {
        bench_output(
            Command::new(cosim_bin())
                .args(["bench", "--reps", &reps])
                .current_dir(root()),
        )
    })?;
    let py = st.run("fmpy master suite", || {
        bench_output(python(&["-m", "heli2dof.bench", "--reps", &reps]).current_dir(root()))
    })?;
    let accuracy = st.run("plant accuracy per cost", || {
        bench_output(
            Command::new(cosim_bin())
                .args(["accuracy", "--reps", "3"])
                .current_dir(root()),
        )
    })?;
    let criterion = st.run("criterion (cargo bench -p heli-bench)", || {
        bench_output(cargo().args(["bench", "-p", "heli-bench"]))
    })?;
    let instr = st.run("callgrind instruction counts", instructions_per_step)?;
    let callpath = st.run(
        "the plant's FMI call path against a C floor (callgrind per function)",
        || {
            bench_output(
                python(&["-m", "heli2dof.bench.callpath", "--reps", &reps]).current_dir(root()),
            )
        },
    )?;
    let studies = st.run(
        "study throughput on Dask (native, fmpy) and the 10 000-sample Monte Carlo",
        || bench_output(python(&["-m", "heli2dof.study.bench"]).current_dir(root())),
    )?;
    let windows = st.run(
        "the Windows DLL under wine beside the Linux binaries (our C host)",
        || {
            let msrv_linux = msrv::build(msrv::LINUX, None)?;
            bench_output(
                python(&[
                    "-m",
                    "heli2dof.bench.hostbench",
                    "--reps",
                    &reps,
                    "--msrv-linux",
                ])
                .arg(msrv_linux)
                .current_dir(root()),
            )
        },
    )?;
    let tune_out = root().join("target/bench/tune");
    let tuning = st.run(
        "the shipped tuning, full budget (laboratory_rig: 960 + 480 trials, then its verification)",
        || {
            // A tuning writes only into a new or empty folder.
            let _ = std::fs::remove_dir_all(&tune_out);
            let t0 = Instant::now();
            run(python(&[
                "-m",
                "heli2dof",
                "tune",
                "laboratory_rig",
                "--no-progress",
                "--out",
            ])
            .arg(&tune_out)
            .current_dir(root()))?;
            Ok(t0.elapsed().as_secs_f64())
        },
    )?;
    let (fmpy, nat, floor) = (
        figure(&py, "fmpy_suite_ms")?,
        figure(&native, "native_suite_ms")?,
        figure(&native, "floor_suite_ms")?,
    );
    let coupling = figure(&native, "coupling_suite_ms")?;
    let mut md = String::new();
    md.push_str("## Suite: 8 runs (S1-S4 x SRASMC/SMC), 10 s each, h = 1 ms (medians)\n\n");
    md.push_str("| master | suite [ms] | per communication step [ns] | vs. no-FMI floor |\n|---|---|---|---|\n");
    for (name, ms) in [
        ("fmpy master (Python), records 33 signals per point", fmpy),
        (
            "native runner (Rust, its own FMI 2.0 host), the same calls and records",
            nat,
        ),
        ("native runner, the 6 coupling calls only", coupling),
        (
            "heli crate without FMI (floor), records every sample",
            floor,
        ),
    ] {
        md.push_str(&format!(
            "| {name} | {ms:.1} | {:.0} | {:.1}x |\n",
            ms * 1e6 / 80_000.0,
            ms / floor
        ));
    }
    md.push_str(&format!(
        "\nfmpy / native = {:.1}x: about {:.0} % of the fmpy master's time is spent in Python, not in the FMUs.\n",
        fmpy / nat,
        100.0 * (1.0 - nat / fmpy)
    ));
    if let Some(n) = &instr {
        md.push_str(&format!(
            "\nInstructions per closed-loop step (callgrind, S1 SRASMC): {:.0} through both FMUs (the 6 coupling calls, native host), {:.0} per point of a study run (the 7 calls, the guards, the folded metrics), {:.0} over the heli crate without FMI: {:.2}x and {:.2}x the floor\n",
            n.coupling, n.study, n.floor, n.coupling / n.floor, n.study / n.floor
        ));
    }
    md.push_str("\n## Criterion (cargo bench -p heli-bench)\n\n| benchmark | time [low median high] |\n|---|---|\n");
    let mut name = String::new();
    for line in criterion.lines() {
        if let Some(t) = line.trim().strip_prefix("time:") {
            md.push_str(&format!("| {name} | {} |\n", t.trim()));
        } else if !line.trim().is_empty() && !line.starts_with(' ') && !line.starts_with("test ") {
            name = line.trim().to_owned();
        }
    }
    let floor_per_core = 8_000.0 / floor;
    let (inproc, one, two, fmpy2, mc) = (
        figure(&studies, "study_native_inprocess_runs_per_s")?,
        figure(&studies, "study_native_1w_runs_per_s")?,
        figure(&studies, "study_native_2w_runs_per_s")?,
        figure(&studies, "study_fmpy_2w_runs_per_s")?,
        figure(&studies, "study_mc10k_seconds")?,
    );
    md.push_str(
        "\n## Studies: the paper's S1 run (10 s, h = 1 ms), both laws in turn, runs per second\n\n",
    );
    md.push_str(
        "| engine | where | runs/s | per core | vs. no-FMI floor |\n|---|---|---|---|---|\n",
    );
    for (name, place, rate, cores) in [
        (
            "native (heli2dof_native)",
            "this process, no Dask",
            inproc,
            1.0,
        ),
        (
            "native (heli2dof_native)",
            "local Dask cluster, 1 worker",
            one,
            1.0,
        ),
        (
            "native (heli2dof_native)",
            "local Dask cluster, 2 workers",
            two,
            2.0,
        ),
        (
            "fmpy (reset per run)",
            "local Dask cluster, 2 workers",
            fmpy2,
            2.0,
        ),
        (
            "no-FMI floor (heli crate)",
            "this process",
            floor_per_core,
            1.0,
        ),
    ] {
        md.push_str(&format!(
            "| {name} | {place} | {rate:.1} | {:.1} | {:.2}x |\n",
            rate / cores,
            floor_per_core / (rate / cores)
        ));
    }
    let bare = figure(&studies, "study_bare_scaling")?;
    let scaling = figure(&studies, "study_native_scaling")?;
    md.push_str(&format!(
        "\nScaling 1 -> 2 workers: {scaling:.2}x (two bare processes running the engine, no Dask, on \
         this machine: {bare:.2}x). Native / fmpy (2 workers each): {:.0}x. \
         The shipped 10 000-sample Monte Carlo (20 000 runs, S2 base, both laws), end to end on the \
         local cluster: {mc:.1} s.\n",
        two / fmpy2
    ));
    md.push_str(
        "\n## The plant's FMI call path against a C floor (python -m heli2dof.bench.callpath)\n\n",
    );
    md.extend(
        callpath
            .lines()
            .filter(|l| l.starts_with('|') || l.starts_with("The floor"))
            .map(|l| format!("{l}\n")),
    );
    md.push_str("\n## Windows DLL under wine, beside the Linux binaries\n\n");
    md.extend(
        windows
            .lines()
            .filter(|l| l.starts_with('|'))
            .map(|l| format!("{l}\n")),
    );
    md.push_str(&format!(
        "\n## The shipped tuning, full budget (`heli2dof tune laboratory_rig`): {tuning:.0} s end to end\n\n"
    ));
    let tune_md = std::fs::read_to_string(tune_out.join("tune.md")).map_err(|e| e.to_string())?;
    md.extend(
        tune_md
            .split("## Headline")
            .nth(1)
            .unwrap_or_default()
            .lines()
            .take_while(|l| !l.starts_with("## "))
            .filter(|l| l.starts_with('|'))
            .map(|l| format!("{l}\n")),
    );
    md.push_str("\n## Plant accuracy per cost (S4 SRASMC voltages replayed open loop, 10 s)\n\n");
    md.push_str(&accuracy);
    let path = root().join("target/bench/summary.md");
    std::fs::write(&path, &md).map_err(|e| e.to_string())?;
    println!("{md}");
    eprintln!("xtask: wrote {} in {}", path.display(), st.elapsed());
    Ok(())
}
