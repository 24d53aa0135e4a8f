//! What the two README commands install, idempotently: the Debian packages (with multiarch for
//! arm64), the virtual environment with the pinned requirements, the native extension, the build
//! tools (zig, cargo-zigbuild), and the build lock that keeps two xtasks from building at once.

use crate::proc::{Out, run, run_to};
use crate::{Failure, Res, msrv, root};
use sha2::{Digest, Sha256};
use std::path::PathBuf;
use std::process::Command;

/// What xtask installs, said once here and printed by `cargo xtask setup --help` and the README.
pub(crate) const DEBIAN_FOR_TESTS: [&str; 4] = ["libclang-dev", "valgrind", "gcc", "libtbb12"];

pub(crate) fn ensure_debian_packages(pkgs: &[&str], out: &Out) -> Res {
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
        eprintln!("xtask: Debian packages present: {}", pkgs.join(", "));
        return Ok(());
    }
    eprintln!(
        "xtask: installing Debian packages {} (apt-get, about a minute)",
        missing.join(", ")
    );
    let sudo = Command::new("id")
        .arg("-u")
        .output()
        .map(|o| o.stdout != b"0\n")
        .unwrap_or(true);
    let as_root = |program: &str, args: &[&str]| {
        let mut c = if sudo {
            Command::new("sudo")
        } else {
            Command::new(program)
        };
        if sudo {
            c.arg(program);
        }
        c.args(args).env("DEBIAN_FRONTEND", "noninteractive");
        run_to(&mut c, out)
    };
    let apt = |args: &[&str]| as_root("apt-get", args);
    // A package of another architecture (`libstd-rust-dev:arm64`) needs that architecture in
    // dpkg before apt's index is read.
    for arch in foreign_architectures(&missing) {
        eprintln!("xtask: adding the {arch} architecture to dpkg (multiarch, for {arch} packages)");
        as_root("dpkg", &["--add-architecture", arch])?;
    }
    apt(&["update", "-qq"])?;
    let mut args = vec!["install", "-y", "-qq", "--no-install-recommends"];
    args.extend(&missing);
    apt(&args)
}

/// The architectures of `pkgs` (`name:arch`) that dpkg does not have yet.
pub(crate) fn foreign_architectures<'a>(pkgs: &[&'a str]) -> Vec<&'a str> {
    let have = Command::new("dpkg")
        .arg("--print-foreign-architectures")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
        .unwrap_or_default();
    let mut archs: Vec<&str> = pkgs
        .iter()
        .filter_map(|p| p.split_once(':').map(|(_, a)| a))
        .filter(|a| !have.split_whitespace().any(|h| h == *a))
        .collect();
    archs.dedup();
    archs
}

pub(crate) fn venv_python() -> PathBuf {
    root().join(".venv/bin/python")
}

/// Create `.venv`'s interpreter if there is none (the pinned packages are `ensure_venv`'s).
pub(crate) fn create_venv() -> Res {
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
        eprintln!("xtask: creating the Python virtual environment .venv");
        if run(Command::new(py)
            .args(["-m", "venv"])
            .arg(root().join(".venv")))
        .is_err()
        {
            // Debian's python3 needs python3-venv for ensurepip.
            ensure_debian_packages(&["python3-venv"], &Out::Terminal)?;
            run(Command::new(py)
                .args(["-m", "venv", "--clear"])
                .arg(root().join(".venv")))?;
        }
    }
    Ok(())
}

/// Create `.venv`, install the pinned requirements and the heli2dof package (editable), unless
/// the stamp says this exact requirements file and package metadata are installed.
pub(crate) fn ensure_venv(out: &Out) -> Res {
    let req = root().join("python/requirements.txt");
    let project = root().join("python/pyproject.toml");
    let mut h = Sha256::new();
    for f in [&req, &project] {
        h.update(std::fs::read(f).map_err(|e| format!("{}: {e}", f.display()))?);
    }
    let want = format!("{:x}", h.finalize());
    let stamp = root().join(".venv/.requirements.sha256");
    if venv_python().exists()
        && std::fs::read_to_string(&stamp).ok().as_deref() == Some(want.as_str())
    {
        eprintln!("xtask: .venv up to date (python/requirements.txt, heli2dof package)");
        return Ok(());
    }
    create_venv()?;
    let n = std::fs::read_to_string(&req)
        .unwrap_or_default()
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .count();
    eprintln!(
        "xtask: installing {n} pinned Python packages into .venv (a minute or two the first time)"
    );
    let pip = |args: &[&str]| {
        run_to(
            Command::new(venv_python())
                .args([
                    "-m",
                    "pip",
                    "install",
                    "--disable-pip-version-check",
                    "--progress-bar",
                    "off",
                ])
                .args(args),
            out,
        )
    };
    pip(&["-r", &req.to_string_lossy()])?;
    eprintln!("xtask: installing the heli2dof package (editable) into .venv");
    pip(&[
        "--no-deps",
        "--no-build-isolation",
        "--editable",
        &root().join("python").to_string_lossy(),
    ])?;
    std::fs::write(&stamp, want).map_err(|e| format!("{}: {e}", stamp.display()).into())
}

/// Build the `heli2dof_native` extension (PyO3, from `native-py/` and the `cosim` crate) with the
/// venv's maturin and install it into .venv, unless its inputs are those of the installed wheel
/// (below) or the wheel maturin writes is the installed one.
pub(crate) fn ensure_native_extension() -> Res {
    // maturin itself takes about 1.8 s when nothing changed (finding the interpreter, cargo's
    // check, writing the wheel again), and every `cargo xtask` command sets up first: when the
    // extension's sources, the lockfile, the toolchain and the pins are what the installed wheel
    // was built from, maturin is not run.
    let inputs = native_inputs()?;
    let inputs_stamp = root().join(".venv/.heli2dof_native.inputs.sha256");
    let wheel_stamp = root().join(".venv/.heli2dof_native.sha256");
    if wheel_stamp.exists()
        && std::fs::read_to_string(&inputs_stamp).ok().as_deref() == Some(inputs.as_str())
    {
        eprintln!("xtask: heli2dof_native up to date in .venv (its sources unchanged)");
        return Ok(());
    }
    build_native_extension()?;
    std::fs::write(&inputs_stamp, inputs)
        .map_err(|e| format!("{}: {e}", inputs_stamp.display()).into())
}

/// What the extension is built from: every file of the crates it reaches through path
/// dependencies (from `native-py/`), the workspace's manifest and lockfile, the pinned Python
/// requirements (maturin's version among them), the toolchain and `RUSTFLAGS`.
pub(crate) fn native_inputs() -> Res<String> {
    let mut h = Sha256::new();
    let mut add = |label: &str, bytes: &[u8]| {
        h.update((label.len() as u64).to_le_bytes());
        h.update(label.as_bytes());
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    };
    for f in ["Cargo.toml", "Cargo.lock", "python/requirements.txt"] {
        let bytes = std::fs::read(root().join(f)).map_err(|e| format!("{f}: {e}"))?;
        add(f, &bytes);
    }
    let version = crate::proc::cargo()
        .args(["--version", "--verbose"])
        .output()
        .map_err(|e| format!("cargo --version: {e}"))?;
    add("cargo --version", &version.stdout);
    add(
        "RUSTFLAGS",
        std::env::var("RUSTFLAGS").unwrap_or_default().as_bytes(),
    );
    for dir in path_crates("native-py")? {
        let mut files = Vec::new();
        walk(&root().join(&dir), &mut files)?;
        files.sort();
        for f in files {
            let bytes = std::fs::read(&f).map_err(|e| format!("{}: {e}", f.display()))?;
            add(
                &f.strip_prefix(root()).unwrap_or(&f).to_string_lossy(),
                &bytes,
            );
        }
    }
    Ok(format!("{:x}", h.finalize()))
}

/// `start` and the crates it reaches by `path` dependencies (directly or through
/// `workspace = true`), as folders relative to the root, sorted.
fn path_crates(start: &str) -> Res<Vec<String>> {
    let read = |rel: &str| -> Res<toml::Table> {
        let p = root().join(rel).join("Cargo.toml");
        let text = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        text.parse::<toml::Table>()
            .map_err(|e| format!("{}: {e}", p.display()).into())
    };
    let ws = read(".")?;
    let ws_deps = ws
        .get("workspace")
        .and_then(|w| w.get("dependencies"))
        .and_then(|d| d.as_table())
        .cloned()
        .unwrap_or_default();
    let mut seen = std::collections::BTreeSet::new();
    let mut todo = vec![start.to_owned()];
    while let Some(dir) = todo.pop() {
        if !seen.insert(dir.clone()) {
            continue;
        }
        let manifest = read(&dir)?;
        for table in ["dependencies", "build-dependencies"] {
            let Some(deps) = manifest.get(table).and_then(|d| d.as_table()) else {
                continue;
            };
            for (name, spec) in deps {
                let path = match spec.get("path").and_then(|p| p.as_str()) {
                    Some(p) => Some(normalise(&format!("{dir}/{p}"))),
                    None if spec.get("workspace").and_then(|w| w.as_bool()) == Some(true) => {
                        ws_deps
                            .get(name)
                            .and_then(|d| d.get("path"))
                            .and_then(|p| p.as_str())
                            .map(normalise)
                    }
                    None => None,
                };
                if let Some(p) = path {
                    todo.push(p);
                }
            }
        }
    }
    Ok(seen.into_iter().collect())
}

/// `a/b/../c` as `a/c` (manifest paths are relative to their crate).
fn normalise(path: &str) -> String {
    let mut out: Vec<&str> = Vec::new();
    for part in path.split('/') {
        match part {
            "" | "." => {}
            ".." => {
                out.pop();
            }
            p => out.push(p),
        }
    }
    out.join("/")
}

fn walk(dir: &std::path::Path, out: &mut Vec<PathBuf>) -> Res {
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for e in entries {
        let e = e.map_err(|e| format!("{}: {e}", dir.display()))?;
        let p = e.path();
        let name = e.file_name();
        let name = name.to_string_lossy();
        if name.starts_with('.') || name == "target" {
            continue;
        }
        if p.is_dir() {
            walk(&p, out)?;
        } else {
            out.push(p);
        }
    }
    Ok(())
}

/// The maturin build and, when the wheel differs from the installed one, its installation.
fn build_native_extension() -> Res {
    let wheels = root().join("target/wheels");
    let _ = std::fs::remove_dir_all(&wheels);
    eprintln!("xtask: building the heli2dof_native extension (maturin, release)");
    run(Command::new(root().join(".venv/bin/maturin"))
        // Not --quiet: cargo's line per crate is the only sign of life in a build of minutes.
        .args(["build", "--release", "--manifest-path"])
        .arg(root().join("native-py/Cargo.toml"))
        .arg("--out")
        .arg(&wheels)
        .arg("--interpreter")
        .arg(venv_python())
        // A fixed archive date makes the same build the same wheel, so the stamp below holds.
        .env("SOURCE_DATE_EPOCH", "315532800"))?;
    let wheel = std::fs::read_dir(&wheels)
        .map_err(|e| format!("{}: {e}", wheels.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "whl"))
        .ok_or("maturin wrote no wheel into target/wheels")?;
    let bytes = std::fs::read(&wheel).map_err(|e| format!("{}: {e}", wheel.display()))?;
    let want = format!("{:x}", Sha256::digest(&bytes));
    let stamp = root().join(".venv/.heli2dof_native.sha256");
    if std::fs::read_to_string(&stamp).ok().as_deref() == Some(want.as_str()) {
        eprintln!("xtask: heli2dof_native up to date in .venv");
        return Ok(());
    }
    eprintln!("xtask: installing {} into .venv", wheel.display());
    run(Command::new(venv_python())
        .args([
            "-m",
            "pip",
            "install",
            "--disable-pip-version-check",
            "--no-deps",
            "--force-reinstall",
            "--quiet",
        ])
        .arg(&wheel))?;
    std::fs::write(&stamp, want).map_err(|e| format!("{}: {e}", stamp.display()).into())
}

/// Held while one xtask sets up or builds: two xtask commands at once (two terminals, or the
/// suite's README tests side by side) would otherwise build the wheel, install it and package the
/// FMUs into the same files at the same time. Released when the returned file is dropped.
pub(crate) fn build_lock(what: &str) -> Res<std::fs::File> {
    let path = root().join("target/xtask-build.lock");
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    match f.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            eprintln!(
                "xtask: {what}: waiting for another cargo xtask to finish its set-up or build"
            );
            f.lock().map_err(|e| format!("{}: {e}", path.display()))?;
        }
        Err(std::fs::TryLockError::Error(e)) => {
            return Err(format!("{}: {e}", path.display()).into());
        }
    }
    Ok(f)
}

pub(crate) fn setup(with_test_tools: bool) -> Res {
    let _lock = build_lock("set-up")?;
    if with_test_tools {
        ensure_debian_packages(&DEBIAN_FOR_TESTS, &Out::Terminal)?;
    }
    // Another distribution has no such packages: say so and go on; the FMU build then says
    // what the Windows binaries lack.
    let cross: Vec<&str> = msrv::DEBIAN_PACKAGES
        .iter()
        .chain(&msrv::DEBIAN_ARM64_PACKAGES)
        .copied()
        .collect();
    if let Err(Failure::Msg(e)) = ensure_debian_packages(&cross, &Out::Terminal) {
        eprintln!("xtask: the Windows and ARM64 toolchains could not be installed: {e}");
    }
    ensure_venv(&Out::Terminal)?;
    ensure_native_extension()
}

/// The test suite's set-up, running beside its first stages: the Debian packages and the
/// pinned Python packages mostly wait on downloads and on one core, while the FMUs' Linux
/// build and clippy use the cores.
pub(crate) struct Background {
    /// The Debian packages' outcome, sent as soon as apt is done (clippy needs libclang).
    pub(crate) debian: std::sync::mpsc::Receiver<Res>,
    pub(crate) handle: Option<std::thread::JoinHandle<Res>>,
}

impl Background {
    /// Every Debian package of `setup(true)` in one apt call, then `.venv`'s packages; the
    /// commands' output goes to target/xtask-setup.log. `.venv`'s interpreter is made first, in
    /// the foreground: every cargo command passes it to PyO3 (see `cargo()`).
    pub(crate) fn start() -> Res<Self> {
        create_venv()?;
        let log = root().join("target/xtask-setup.log");
        std::fs::write(&log, b"").map_err(|e| format!("{}: {e}", log.display()))?;
        let (tx, rx) = std::sync::mpsc::channel();
        let handle = std::thread::spawn(move || {
            let out = Out::Log(log);
            let mut pkgs = DEBIAN_FOR_TESTS.to_vec();
            pkgs.extend(msrv::DEBIAN_PACKAGES);
            pkgs.extend(msrv::DEBIAN_ARM64_PACKAGES);
            let debian = ensure_debian_packages(&pkgs, &out);
            let ok = debian.is_ok();
            let _ = tx.send(debian);
            if ok {
                ensure_venv(&out)
            } else {
                Err("the Debian packages failed (see above)".into())
            }
        });
        Ok(Self {
            debian: rx,
            handle: Some(handle),
        })
    }

    pub(crate) fn debian(&self) -> Res {
        self.debian
            .recv()
            .unwrap_or_else(|_| Err("the set-up's thread stopped before apt was done".into()))
    }

    /// Wait for all of it; a second call returns at once.
    pub(crate) fn join(&mut self) -> Res {
        match self.handle.take() {
            Some(h) => h
                .join()
                .unwrap_or_else(|_| Err("the set-up's thread panicked".into())),
            None => Ok(()),
        }
    }
}

pub(crate) fn build_tools() -> PathBuf {
    root().join("target/build-tools")
}

/// zig and cargo-zigbuild from `python/requirements-build.txt`, installed with the venv's pip
/// into target/build-tools (a folder of their own, so that this never races the set-up's pip
/// in .venv, which runs beside the FMU build in `cargo xtask test`), unless the stamp says these
/// exact pins are there.
pub(crate) fn ensure_build_tools() -> Res {
    let req = root().join("python/requirements-build.txt");
    let want = format!(
        "{:x}",
        Sha256::digest(std::fs::read(&req).map_err(|e| format!("{}: {e}", req.display()))?)
    );
    let stamp = build_tools().join(".requirements-build.sha256");
    if std::fs::read_to_string(&stamp).ok().as_deref() == Some(want.as_str()) {
        return Ok(());
    }
    create_venv()?;
    eprintln!(
        "xtask: installing the Linux build tools (python/requirements-build.txt: zig and \
         cargo-zigbuild, about 100 MB) into target/build-tools"
    );
    let _ = std::fs::remove_dir_all(build_tools());
    run(Command::new(venv_python())
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "--no-deps",
            "--target",
        ])
        .arg(build_tools())
        .arg("-r")
        .arg(&req))?;
    std::fs::write(&stamp, want).map_err(|e| format!("{}: {e}", stamp.display()))?;
    Ok(())
}

/// The venv's Python on the heli2dof package; run in the caller's directory, so that relative
/// paths (`--out`) mean what the user expects.
pub(crate) fn python(args: &[&str]) -> Command {
    let mut c = Command::new(venv_python());
    c.env("HELI2DOF_FMU_DIR", root().join("target/fmu"))
        .args(args);
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_extensions_inputs_are_the_crates_it_reaches_by_path() -> Result<(), String> {
        let crates = path_crates("native-py").map_err(|e| match e {
            Failure::Msg(m) => m,
            Failure::Exit(c) => format!("exit {c}"),
        })?;
        // native-py -> cosim (path) -> heli (workspace path), spectrum (path); not the FMU crates.
        for c in ["native-py", "cosim", "heli", "spectrum"] {
            assert!(crates.iter().any(|x| x == c), "{c} missing from {crates:?}");
        }
        assert!(!crates.iter().any(|x| x == "plant-fmu" || x.contains("..")));
        assert_eq!(normalise("native-py/../cosim"), "cosim");
        assert_eq!(normalise("./a/b/../../c/"), "c");
        Ok(())
    }
}
