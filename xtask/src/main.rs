//! `cargo xtask <command>`: the project's automation, so that a fresh machine needs nothing but
//! the two README commands.
//!
//! - `setup`: Debian packages (libclang-dev for the `fmi` crate's bindgen) and the Python
//!   virtual environment `.venv` from `scripts/requirements.txt`; both idempotent.
//! - `fmus`: release build of both FMU crates and deterministic packaging into `target/fmu/`.
//! - `test`: everything CI checks: fmt, clippy, Rust tests, Python tests.
//! - `scenarios [ARGS]`: the four paper scenarios; ARGS go to `python -m heli2dof.scenarios`.
//! - `cosim [ARGS]`: the native runner `heli-cosim` (run / bench / accuracy / profile).
//! - `bench [--reps N]`: every benchmark of BENCHMARKS.md in one invocation; the tables go to
//!   stdout and `target/bench/summary.md`.
#![forbid(unsafe_code)]

use sha2::{Digest, Sha256};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

type Res<T = ()> = Result<T, String>;

const FMUS: [(&str, &str); 2] = [
    ("plant-fmu", "Heli2DofPlant"),
    ("controller-fmu", "Heli2DofController"),
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

fn run(cmd: &mut Command) -> Res {
    eprintln!("xtask: running {cmd:?}");
    let st = cmd
        .status()
        .map_err(|e| format!("cannot start {cmd:?}: {e}"))?;
    if st.success() {
        Ok(())
    } else {
        Err(format!("{cmd:?} failed with {st}"))
    }
}

fn cargo() -> Command {
    let mut c = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    c.current_dir(root());
    c
}

fn ensure_debian_packages(pkgs: &[&str]) -> Res {
    let missing: Vec<&str> = pkgs
        .iter()
        .copied()
        .filter(|p| {
            !Command::new("dpkg-query")
                .args(["-W", "-f=${Status}", p])
                .output()
                .map(|o| String::from_utf8_lossy(&o.stdout).contains("install ok installed"))
                .unwrap_or(false)
        })
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    let sudo = Command::new("id")
        .arg("-u")
        .output()
        .map(|o| o.stdout != b"0\n")
        .unwrap_or(true);
    let apt = |args: &[&str]| {
        let mut c = if sudo {
            Command::new("sudo")
        } else {
            Command::new("apt-get")
        };
        if sudo {
            c.arg("apt-get");
        }
        c.args(args).env("DEBIAN_FRONTEND", "noninteractive");
        run(&mut c)
    };
    apt(&["update", "-qq"])?;
    let mut args = vec!["install", "-y", "-qq", "--no-install-recommends"];
    args.extend(&missing);
    apt(&args)
}

fn venv_python() -> PathBuf {
    root().join(".venv/bin/python")
}

/// Create `.venv` and install the pinned requirements, unless the stamp says this exact
/// requirements file is already installed.
fn ensure_venv() -> Res {
    let req = root().join("scripts/requirements.txt");
    let text = std::fs::read(&req).map_err(|e| format!("{}: {e}", req.display()))?;
    let want = format!("{:x}", Sha256::digest(&text));
    let stamp = root().join(".venv/.requirements.sha256");
    if venv_python().exists()
        && std::fs::read_to_string(&stamp).ok().as_deref() == Some(want.as_str())
    {
        return Ok(());
    }
    if !venv_python().exists() {
        let py = ["python3.11", "python3"]
            .into_iter()
            .find(|p| {
                Command::new(p)
                    .arg("--version")
                    .output()
                    .is_ok_and(|o| o.status.success())
            })
            .ok_or("no python3 on PATH")?;
        if run(Command::new(py)
            .args(["-m", "venv"])
            .arg(root().join(".venv")))
        .is_err()
        {
            // Debian's python3 needs python3-venv for ensurepip.
            ensure_debian_packages(&["python3-venv"])?;
            run(Command::new(py)
                .args(["-m", "venv", "--clear"])
                .arg(root().join(".venv")))?;
        }
    }
    run(Command::new(venv_python())
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "-r",
        ])
        .arg(&req))?;
    std::fs::write(&stamp, want).map_err(|e| format!("{}: {e}", stamp.display()))
}

fn setup(with_rust_importer: bool) -> Res {
    if with_rust_importer {
        ensure_debian_packages(&["libclang-dev", "valgrind", "gcc"])?;
    }
    ensure_venv()
}

/// Write `bytes` to `path` through a temporary file and a rename: no half-written FMU.
fn write_atomic(path: &Path, bytes: &[u8]) -> Res {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}

/// A deterministic archive: sorted entries, fixed timestamps and permissions.
fn zip_bytes(mut entries: Vec<(String, Vec<u8>)>) -> Res<Vec<u8>> {
    use zip::write::SimpleFileOptions;
    entries.sort_by(|a, b| a.0.cmp(&b.0));
    let mut zw = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .last_modified_time(zip::DateTime::default())
        .unix_permissions(0o644);
    for (name, data) in &entries {
        zw.start_file(name.as_str(), opts)
            .map_err(|e| e.to_string())?;
        zw.write_all(data).map_err(|e| e.to_string())?;
    }
    Ok(zw.finish().map_err(|e| e.to_string())?.into_inner())
}

fn package(id: &str, out_dir: &Path) -> Res<PathBuf> {
    let md_dir = root().join("modelDescription");
    let src =
        std::fs::read_to_string(md_dir.join(format!("{id}.xml"))).map_err(|e| e.to_string())?;
    let xml = fmi2_md::rendered(&src)?;
    let md = fmi2_md::parse(&src)?;
    let equations = std::fs::read_to_string(md_dir.join(format!("{id}.equations.html")))
        .map_err(|e| e.to_string())?;
    let so = root().join(format!("target/release/lib{}.so", id.to_lowercase()));
    let binary = std::fs::read(&so).map_err(|e| format!("{}: {e}", so.display()))?;
    let mut entries = vec![
        ("modelDescription.xml".to_owned(), xml.into_bytes()),
        (format!("binaries/linux64/{id}.so"), binary),
        (
            "documentation/index.html".to_owned(),
            fmi2_md::documentation_html(&md, &equations).into_bytes(),
        ),
    ];
    let win = root().join(format!(
        "target/x86_64-pc-windows-gnu/release/{}.dll",
        id.to_lowercase()
    ));
    if let Ok(dll) = std::fs::read(&win) {
        entries.push((format!("binaries/win64/{id}.dll"), dll));
    }
    let path = out_dir.join(format!("{id}.fmu"));
    write_atomic(&path, &zip_bytes(entries)?)?;
    Ok(path)
}

fn fmus() -> Res {
    let mut c = cargo();
    c.args(["build", "--release", "--quiet"]);
    for (krate, _) in FMUS {
        c.args(["-p", krate]);
    }
    run(&mut c)?;
    let out = root().join("target/fmu");
    std::fs::create_dir_all(&out).map_err(|e| e.to_string())?;
    for (_, id) in FMUS {
        let p = package(id, &out)?;
        eprintln!("xtask: wrote {}", p.display());
    }
    Ok(())
}

fn python(module: &str, args: &[String]) -> Command {
    let mut c = Command::new(venv_python());
    c.current_dir(root())
        .env("PYTHONPATH", root().join("scripts"))
        .env("HELI2DOF_FMU_DIR", root().join("target/fmu"))
        .args(["-m", module])
        .args(args);
    c
}

fn test(args: &[String]) -> Res {
    setup(true)?;
    run(cargo().args(["fmt", "--all", "--", "--check"]))?;
    run(cargo().args([
        "clippy",
        "--workspace",
        "--all-targets",
        "--quiet",
        "--",
        "-D",
        "warnings",
    ]))?;
    fmus()?;
    run(cargo().args(["build", "--release", "--quiet", "-p", "heli-cosim"]))?;
    run(cargo().args(["test", "--workspace", "--quiet"]))?;
    run(&mut python(
        "pyflakes",
        &["scripts".into(), "tests/python".into()],
    ))?;
    // pytest exits 5 when it collected nothing: that is a failure here, never a pass.
    let mut py = python("pytest", args);
    py.args(["-q", "-p", "no:cacheprovider", "tests/python"]);
    eprintln!("xtask: running {py:?}");
    let st = py.status().map_err(|e| e.to_string())?;
    match st.code() {
        Some(0) => Ok(()),
        Some(5) => Err("pytest collected no tests".into()),
        _ => Err(format!("pytest failed with {st}")),
    }
}

fn scenarios(args: &[String]) -> Res {
    setup(false)?;
    fmus()?;
    run(&mut python("heli2dof.scenarios", args))
}

/// Run a command and return its standard output (echoed), failing on a non-zero exit.
fn output(cmd: &mut Command) -> Res<String> {
    eprintln!("xtask: running {cmd:?}");
    let out = cmd
        .output()
        .map_err(|e| format!("cannot start {cmd:?}: {e}"))?;
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    if !out.status.success() {
        return Err(format!(
            "{cmd:?} failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(text)
}

fn figure(text: &str, key: &str) -> Res<f64> {
    text.lines()
        .find_map(|l| l.strip_prefix(key).and_then(|v| v.trim().parse().ok()))
        .ok_or_else(|| format!("no `{key}` in the benchmark output"))
}

fn cosim_bin() -> PathBuf {
    root().join("target/release/heli-cosim")
}

/// Instructions per closed-loop communication step (callgrind: repeatable on a noisy machine),
/// from two run lengths so that start-up cancels out.
fn instructions_per_step() -> Res<Option<f64>> {
    if Command::new("valgrind").arg("--version").output().is_err() {
        return Ok(None);
    }
    let count = |steps: u32| -> Res<f64> {
        let out = root().join(format!("target/bench/callgrind.{steps}.out"));
        let o = Command::new("valgrind")
            .args([
                "--tool=callgrind",
                &format!("--callgrind-out-file={}", out.display()),
            ])
            .arg(cosim_bin())
            .args(["profile", "--steps", &steps.to_string()])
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
            .ok_or_else(|| "no instruction count from callgrind".to_owned())
    };
    Ok(Some((count(30_000)? - count(10_000)?) / 20_000.0))
}

fn bench(args: &[String]) -> Res {
    setup(true)?;
    fmus()?;
    run(cargo().args(["build", "--release", "--quiet", "-p", "heli-cosim"]))?;
    std::fs::create_dir_all(root().join("target/bench")).map_err(|e| e.to_string())?;
    let reps = args
        .iter()
        .position(|a| a == "--reps")
        .and_then(|i| args.get(i + 1))
        .map_or("7", String::as_str);
    let native = output(
        Command::new(cosim_bin())
            .args(["bench", "--reps", reps])
            .current_dir(root()),
    )?;
    let py = output(&mut python(
        "heli2dof.bench",
        &["--reps".into(), reps.into()],
    ))?;
    let accuracy = output(
        Command::new(cosim_bin())
            .args(["accuracy", "--reps", "3"])
            .current_dir(root()),
    )?;
    let criterion = output(cargo().args(["bench", "--quiet", "-p", "heli-cosim"]))?;
    let instr = instructions_per_step()?;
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
            "native runner (Rust, fmi crate), the same calls and records",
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
    if let Some(i) = instr {
        md.push_str(&format!("\nInstructions per closed-loop step (callgrind, 6 coupling calls, native host): {i:.0}\n"));
    }
    md.push_str("\n## Criterion (cargo bench -p heli-cosim)\n\n| benchmark | time [low median high] |\n|---|---|\n");
    let mut name = String::new();
    for line in criterion.lines() {
        if let Some(t) = line.trim().strip_prefix("time:") {
            md.push_str(&format!("| {name} | {} |\n", t.trim()));
        } else if !line.trim().is_empty() && !line.starts_with(' ') && !line.starts_with("test ") {
            name = line.trim().to_owned();
        }
    }
    md.push_str("\n## Plant accuracy per cost (S4 SRASMC voltages replayed open loop, 10 s)\n\n");
    md.push_str(&accuracy);
    let path = root().join("target/bench/summary.md");
    std::fs::write(&path, &md).map_err(|e| e.to_string())?;
    println!("{md}");
    eprintln!("xtask: wrote {}", path.display());
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (cmd, rest) = args
        .split_first()
        .map_or(("help", &[][..]), |(c, r)| (c.as_str(), r));
    let r = match cmd {
        "setup" => setup(true),
        "fmus" => fmus(),
        "test" => test(rest),
        "scenarios" => scenarios(rest),
        "bench" => bench(rest),
        "cosim" => setup(false).and_then(|()| fmus()).and_then(|()| {
            run(cargo()
                .args(["run", "--release", "--quiet", "-p", "heli-cosim", "--"])
                .args(rest))
        }),
        _ => {
            eprintln!(
                "usage: cargo xtask <setup | fmus | test [PYTEST ARGS] | scenarios [ARGS] | cosim [ARGS] | bench [--reps N]>"
            );
            return ExitCode::from(if cmd == "help" { 0 } else { 2 });
        }
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: error: {e}");
            ExitCode::FAILURE
        }
    }
}
