//! `cargo xtask <command>`: the project's automation, so that a fresh machine needs nothing but
//! the two README commands.
//!
//! - `setup`: Debian packages (libclang-dev for the `fmi` crate's bindgen) and the Python
//!   virtual environment `.venv` from `scripts/requirements.txt`; both idempotent.
//! - `fmus`: release build of both FMU crates and deterministic packaging into `target/fmu/`.
//! - `test`: everything CI checks: fmt, clippy, Rust tests, Python tests.
//! - `scenarios [ARGS]`: the four paper scenarios; ARGS go to `python -m heli2dof.scenarios`.
//! - `cosim`, `bench`: see BENCHMARKS.md (when present).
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
    run(cargo().args(["test", "--workspace", "--quiet"]))?;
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
        _ => {
            eprintln!("usage: cargo xtask <setup | fmus | test [PYTEST ARGS] | scenarios [ARGS]>");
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
