//! `cargo xtask <command>`: the project's automation, so that a fresh machine needs nothing but
//! the two README commands. `cargo xtask --help` describes every command.
#![forbid(unsafe_code)]

use clap::{Parser, Subcommand};
use sha2::{Digest, Sha256};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::Instant;

#[path = "../../cosim/src/cli.rs"]
mod cosim_cli;
mod msrv;

/// What xtask installs, said once here and printed by `cargo xtask setup --help` and the README.
const DEBIAN_FOR_TESTS: [&str; 4] = ["libclang-dev", "valgrind", "gcc", "libtbb12"];

#[derive(Parser)]
#[command(
    name = "cargo xtask",
    bin_name = "cargo xtask",
    about = "Build, test, run and benchmark the Heli2DOF FMUs. `scenarios`, `study`, `tune`, `cosim`, `test`, \
             `bench` and `setup` first install what they need (idempotently): a Python virtual \
             environment .venv with the pinned python/requirements.txt, the heli2dof package and the \
             heli2dof_native extension (built from native-py/ with maturin), the Linux build tools \
             zig and cargo-zigbuild (python/requirements-build.txt, into target/build-tools), and the Debian \
             packages of the Windows build (rustc, cargo, libstd-rust-dev-windows, \
             gcc-mingw-w64-x86-64, wine64) and of the ARM64 build (the arm64 architecture added \
             to dpkg, libstd-rust-dev:arm64, gcc-aarch64-linux-gnu, libc6-dev-arm64-cross, \
             qemu-user); `test`, `bench` and `setup` also the Debian packages \
             libclang-dev, valgrind, gcc and libtbb12.",
    disable_help_subcommand = true,
    arg_required_else_help = true
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Install everything: Debian packages libclang-dev, valgrind, gcc, libtbb12 (Ecos), and for the Windows
    /// binaries rustc, cargo, libstd-rust-dev-windows, gcc-mingw-w64-x86-64, wine64, for the ARM64
    /// ones (the arm64 architecture added to dpkg) libstd-rust-dev:arm64, gcc-aarch64-linux-gnu,
    /// libc6-dev-arm64-cross, qemu-user (apt-get, only if missing), .venv with the pinned Python requirements and the heli2dof package
    /// (editable), and the heli2dof_native extension built from our crates with maturin
    Setup,
    /// Build both FMUs (release) for Linux (linked by zig against glibc 2.17), Windows and ARM64
    /// Linux (FMI 3.0 only) and package them deterministically into target/fmu/ (FMI 2.0) and
    /// target/fmu/fmi3/ (FMI 3.0)
    Fmus {
        /// The platforms to build (default: Linux, and Windows and ARM64 where Debian's Rust 1.63
        /// and their standard libraries and linkers are installed)
        #[arg(long, value_delimiter = ',', value_name = "linux,windows,arm64")]
        platforms: Option<Vec<Platform>>,
    },
    /// The whole test suite, in stages: set-up, fmt, clippy, FMUs, native runner, Rust tests,
    /// pyflakes, pytest; ends with one summary line. Extra arguments go to pytest
    Test {
        #[arg(
            trailing_var_arg = true,
            allow_hyphen_values = true,
            value_name = "PYTEST ARGS"
        )]
        pytest: Vec<String>,
    },
    /// Build the FMUs and run the paper's four scenarios into results/ (the arguments are those of
    /// `heli2dof scenarios`; `cargo xtask scenarios --help` lists them)
    #[command(disable_help_flag = true)]
    Scenarios {
        #[arg(
            trailing_var_arg = true,
            allow_hyphen_values = true,
            value_name = "ARGS"
        )]
        args: Vec<String>,
    },
    /// Build the FMUs and run a robustness study on Dask (the arguments are those of
    /// `heli2dof study`: SPEC.toml or a shipped study, --out DIR, --scheduler, --engine, --resume;
    /// `cargo xtask study --help` lists them)
    #[command(disable_help_flag = true)]
    Study {
        #[arg(
            trailing_var_arg = true,
            allow_hyphen_values = true,
            value_name = "ARGS"
        )]
        args: Vec<String>,
    },
    /// Build the FMUs and tune the controller's gains and options on Dask (the arguments are
    /// those of `heli2dof tune`: SPEC.toml or a shipped tuning, --out DIR, --scheduler, --resume;
    /// `cargo xtask tune --help` lists them)
    #[command(disable_help_flag = true)]
    Tune {
        #[arg(
            trailing_var_arg = true,
            allow_hyphen_values = true,
            value_name = "ARGS"
        )]
        args: Vec<String>,
    },
    /// Build the FMUs and write the release archive target/dist/heli2dof-fmus-VERSION.zip: both
    /// FMUs in both standards, the two SSPs, the cross-check set, the docs, SHA256SUMS and
    /// MANIFEST.json (the arguments are those of `python -m heli2dof.dist`: --out DIR)
    #[command(disable_help_flag = true)]
    Dist {
        #[arg(
            trailing_var_arg = true,
            allow_hyphen_values = true,
            value_name = "ARGS"
        )]
        args: Vec<String>,
    },
    /// The native co-simulation runner heli-cosim (run / bench / profile / accuracy;
    /// `cargo xtask cosim --help` lists them)
    #[command(disable_help_flag = true)]
    Cosim {
        #[arg(
            trailing_var_arg = true,
            allow_hyphen_values = true,
            value_name = "ARGS"
        )]
        args: Vec<String>,
    },
    /// Every benchmark of BENCHMARKS.md in one invocation (fmpy master, native runner, no-FMI
    /// floor, criterion, callgrind, accuracy); tables to stdout and target/bench/summary.md
    Bench {
        /// Repetitions of each timed suite (medians are reported)
        #[arg(long, default_value_t = 7, value_parser = clap::value_parser!(u32).range(1..=1000))]
        reps: u32,
    },
}

type Res<T = ()> = Result<T, Failure>;

/// Why a command stopped: a message, or a child's exit code already explained by the child.
enum Failure {
    Msg(String),
    Exit(u8),
}

impl From<String> for Failure {
    fn from(s: String) -> Self {
        Failure::Msg(s)
    }
}

impl From<&str> for Failure {
    fn from(s: &str) -> Self {
        Failure::Msg(s.to_owned())
    }
}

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

fn clock(secs: f64) -> String {
    if secs < 60.0 {
        format!("{secs:.1} s")
    } else {
        format!("{}m{:02.0}s", (secs / 60.0).floor(), secs % 60.0)
    }
}

/// Stages of a long command: each announced with its number and the time since the start, each
/// closed with its own duration, so that nothing runs for minutes without a word.
struct Stages {
    t0: Instant,
    n: usize,
    passed: Vec<String>,
}

impl Stages {
    fn new() -> Self {
        Stages {
            t0: Instant::now(),
            n: 0,
            passed: Vec::new(),
        }
    }

    fn run<T>(&mut self, name: &str, f: impl FnOnce() -> Res<T>) -> Res<T> {
        self.n += 1;
        let start = Instant::now();
        eprintln!(
            "xtask: == stage {} {name} (at {}) ==",
            self.n,
            clock(self.t0.elapsed().as_secs_f64())
        );
        let r = f();
        let took = clock(start.elapsed().as_secs_f64());
        match &r {
            Ok(_) => {
                eprintln!("xtask: == {name}: passed in {took} ==");
                self.passed.push(name.to_owned());
            }
            // A user error (exit 2) was already said in one line by the child: say nothing more.
            Err(Failure::Exit(2)) => {}
            Err(_) => eprintln!("xtask: == {name}: FAILED after {took} =="),
        }
        r
    }

    fn elapsed(&self) -> String {
        clock(self.t0.elapsed().as_secs_f64())
    }
}

fn status_of(cmd: &mut Command) -> Res<std::process::ExitStatus> {
    eprintln!("xtask: running {}", shown(cmd));
    cmd.status()
        .map_err(|e| Failure::Msg(format!("cannot start {}: {e}", shown(cmd))))
}

fn shown(cmd: &Command) -> String {
    let mut s = cmd.get_program().to_string_lossy().into_owned();
    for a in cmd.get_args() {
        s.push(' ');
        s.push_str(&a.to_string_lossy());
    }
    s
}

fn run(cmd: &mut Command) -> Res {
    let st = status_of(cmd)?;
    if st.success() {
        Ok(())
    } else {
        Err(format!("`{}` failed with {st}", shown(cmd)).into())
    }
}

/// Where a set-up step's commands write: the terminal, or a log file when the step runs beside
/// another stage, so that two commands' lines do not interleave.
enum Out {
    Terminal,
    Log(PathBuf),
}

fn run_to(cmd: &mut Command, out: &Out) -> Res {
    let Out::Log(path) = out else {
        return run(cmd);
    };
    let open = || {
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| format!("{}: {e}", path.display()))
    };
    eprintln!(
        "xtask: running {} (in the background, output in {})",
        shown(cmd),
        path.display()
    );
    let st = cmd
        .stdout(open()?)
        .stderr(open()?)
        .status()
        .map_err(|e| Failure::Msg(format!("cannot start {}: {e}", shown(cmd))))?;
    if st.success() {
        return Ok(());
    }
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    let tail = lines
        .get(lines.len().saturating_sub(20)..)
        .unwrap_or_default();
    Err(format!(
        "`{}` failed with {st}; the last lines of {}:\n{}",
        shown(cmd),
        path.display(),
        tail.join("\n")
    )
    .into())
}

/// Run a command, echoing its standard output as it comes (to stderr, so that progress shows:
/// pytest's dots as each test ends, not a line at a time), and return that output. While the
/// command says nothing for a minute (pytest's long files), a line says how long it has run.
fn run_tee(cmd: &mut Command) -> Res<(std::process::ExitStatus, String)> {
    use std::io::Read as _;
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    eprintln!("xtask: running {}", shown(cmd));
    let mut child = cmd
        .stdout(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", shown(cmd)))?;
    let what = cmd
        .get_args()
        .map(|a| a.to_string_lossy())
        .find(|a| a == "pytest" || a == "test")
        .map_or_else(
            || cmd.get_program().to_string_lossy().into_owned(),
            |a| a.into_owned(),
        );
    let t0 = Instant::now();
    let last = AtomicU64::new(0);
    let done = AtomicBool::new(false);
    // Whether the last byte echoed ended a line: the heartbeat then needs no line break first.
    let at_line_start = AtomicBool::new(true);
    let mut bytes = Vec::new();
    let read = std::thread::scope(|s| {
        s.spawn(|| {
            let mut quiet_since = 0;
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(std::time::Duration::from_millis(250));
                let now = t0.elapsed().as_secs();
                let said = last.load(Ordering::Relaxed).max(quiet_since);
                if now >= said + 60 {
                    let nl = if at_line_start.swap(true, Ordering::Relaxed) {
                        ""
                    } else {
                        "\n"
                    };
                    eprintln!(
                        "{nl}xtask: {what} still running after {}",
                        clock(now as f64)
                    );
                    quiet_since = now;
                }
            }
        });
        let r = (|| -> Res {
            let Some(mut out) = child.stdout.take() else {
                return Ok(());
            };
            let mut buf = [0u8; 4096];
            let mut line = Vec::new();
            loop {
                let n = out.read(&mut buf).map_err(|e| e.to_string())?;
                let Some(chunk) = buf.get(..n).filter(|c| !c.is_empty()) else {
                    break;
                };
                last.store(t0.elapsed().as_secs(), Ordering::Relaxed);
                bytes.extend_from_slice(chunk);
                // Whole lines are held back until they end, so that noise lines can be dropped;
                // what is left of a line (progress dots) goes out at once.
                line.extend_from_slice(chunk);
                let mut err = std::io::stderr().lock();
                while let Some(end) = line.iter().position(|&b| b == b'\n') {
                    let text: Vec<u8> = line.drain(..=end).collect();
                    if !is_noise(&String::from_utf8_lossy(&text)) {
                        let _ = err.write_all(&text);
                        at_line_start.store(true, Ordering::Relaxed);
                    }
                }
                if line
                    .iter()
                    .all(|&b| b == b'.' || b == b's' || b == b'F' || b == b'E')
                    && !line.is_empty()
                {
                    let _ = err.write_all(&line);
                    at_line_start.store(false, Ordering::Relaxed);
                    line.clear();
                }
                let _ = err.flush();
            }
            let _ = std::io::stderr().write_all(&line);
            Ok(())
        })();
        done.store(true, Ordering::Relaxed);
        r
    });
    read?;
    let st = child.wait().map_err(|e| e.to_string())?;
    Ok((st, String::from_utf8_lossy(&bytes).into_owned()))
}

/// cargo test's lines for test binaries with no tests (doc-test harnesses of crates without doc
/// tests, the cdylibs): they say nothing.
fn is_noise(line: &str) -> bool {
    let l = line.trim();
    l == "running 0 tests"
        || (l.starts_with("test result: ok. 0 passed; 0 failed; 0 ignored"))
        || l.is_empty()
}

fn cargo() -> Command {
    let mut c = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    // The extension's PyO3 build looks for a Python; the same one as maturin's keeps cargo from
    // rebuilding PyO3 each time a workspace command follows the set-up.
    if venv_python().exists() {
        c.env("PYO3_PYTHON", venv_python());
    }
    // maturin hands PyO3 an interpreter config file of its own: a build without it reruns
    // pyo3-ffi's build script and recompiles pyo3 and the extension, and the next maturin
    // build recompiles them back. The same file here keeps the two builds one.
    if let Some(config) = maturin_pyo3_config() {
        c.env("PYO3_CONFIG_FILE", config);
    }
    c.current_dir(root());
    c
}

/// The PyO3 config file that the set-up's maturin build wrote, when there is exactly one.
fn maturin_pyo3_config() -> Option<PathBuf> {
    let found: Vec<PathBuf> = std::fs::read_dir(root().join("target/maturin"))
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("pyo3-config-") && n.ends_with(".txt"))
        })
        .collect();
    match found.as_slice() {
        [one] => Some(one.clone()),
        _ => None,
    }
}

fn ensure_debian_packages(pkgs: &[&str], out: &Out) -> Res {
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
fn foreign_architectures<'a>(pkgs: &[&'a str]) -> Vec<&'a str> {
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

fn venv_python() -> PathBuf {
    root().join(".venv/bin/python")
}

/// Create `.venv`'s interpreter if there is none (the pinned packages are `ensure_venv`'s).
fn create_venv() -> Res {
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
fn ensure_venv(out: &Out) -> Res {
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
/// venv's maturin and install it into .venv, unless the stamp says this exact wheel is installed.
/// Cargo's own incremental build makes the no-change case a second or two.
fn ensure_native_extension() -> Res {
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
fn build_lock(what: &str) -> Res<std::fs::File> {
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

fn setup(with_test_tools: bool) -> Res {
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
struct Background {
    /// The Debian packages' outcome, sent as soon as apt is done (clippy needs libclang).
    debian: std::sync::mpsc::Receiver<Res>,
    handle: Option<std::thread::JoinHandle<Res>>,
}

impl Background {
    /// Every Debian package of `setup(true)` in one apt call, then `.venv`'s packages; the
    /// commands' output goes to target/xtask-setup.log. `.venv`'s interpreter is made first, in
    /// the foreground: every cargo command passes it to PyO3 (see `cargo()`).
    fn start() -> Res<Self> {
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

    fn debian(&self) -> Res {
        self.debian
            .recv()
            .unwrap_or_else(|_| Err("the set-up's thread stopped before apt was done".into()))
    }

    /// Wait for all of it; a second call returns at once.
    fn join(&mut self) -> Res {
        match self.handle.take() {
            Some(h) => h
                .join()
                .unwrap_or_else(|_| Err("the set-up's thread panicked".into())),
            None => Ok(()),
        }
    }
}

/// Write `bytes` to `path` through a temporary file of this process and a rename: no
/// half-written FMU. Packaging is deterministic, so an unchanged FMU is left as it is: a host
/// (or a test) reading it while another `cargo xtask` packages never sees it replaced.
fn write_atomic(path: &Path, bytes: &[u8]) -> Res {
    if std::fs::read(path).is_ok_and(|old| old == bytes) {
        return Ok(());
    }
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()).into())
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

/// The platforms an FMU carries a binary for.
#[derive(Clone, Copy, PartialEq, Eq, Debug, clap::ValueEnum)]
enum Platform {
    /// x86-64 Linux, built with the current toolchain
    Linux,
    /// x86-64 Windows, built with Debian's Rust 1.63 and mingw-w64 (see xtask/src/msrv.rs)
    Windows,
    /// ARM64 Linux (FMI 3.0 only: FMI 2.0 names no such platform), built with Debian's Rust 1.63
    /// and its arm64 standard library
    Arm64,
}

impl Platform {
    /// Where its binary lives in an FMU: the FMI 2.0 folder (None: FMI 2.0 has no name for
    /// it), the FMI 3.0 one, and the file suffix.
    fn dirs(self) -> (Option<&'static str>, &'static str, &'static str) {
        match self {
            Platform::Linux => (Some("linux64"), "x86_64-linux", "so"),
            Platform::Windows => (Some("win64"), "x86_64-windows", "dll"),
            Platform::Arm64 => (None, "aarch64-linux", "so"),
        }
    }

    /// The folder under `binaries/` in an FMI 2.0 (`fmi3` false) or FMI 3.0 FMU.
    fn dir(self, fmi3: bool) -> Option<&'static str> {
        let (d2, d3, _) = self.dirs();
        if fmi3 { Some(d3) } else { d2 }
    }

    /// The Rust 1.63 target of the platforms built by `msrv`.
    fn msrv_target(self) -> Option<&'static str> {
        match self {
            Platform::Linux => None,
            Platform::Windows => Some(msrv::WINDOWS),
            Platform::Arm64 => Some(msrv::ARM64),
        }
    }
}

/// The built binaries, per platform: the directory holding `lib<id>.so` or `<id>.dll`.
struct Built(Vec<(Platform, PathBuf)>);

impl Built {
    /// The platforms' folder names under `binaries/`.
    fn names(&self, fmi3: bool) -> Vec<&'static str> {
        self.0.iter().filter_map(|(p, _)| p.dir(fmi3)).collect()
    }

    fn binaries(&self, id: &str, fmi3: bool) -> Res<Vec<(String, Vec<u8>)>> {
        let mut out = Vec::new();
        for (p, dir) in &self.0 {
            let Some(folder) = p.dir(fmi3) else {
                continue;
            };
            let ext = p.dirs().2;
            let file = match ext {
                "dll" => dir.join(format!("{}.dll", id.to_lowercase())),
                _ => dir.join(format!("lib{}.so", id.to_lowercase())),
            };
            let bytes = std::fs::read(&file).map_err(|e| format!("{}: {e}", file.display()))?;
            out.push((format!("binaries/{folder}/{id}.{ext}"), bytes));
        }
        Ok(out)
    }
}

fn package(id: &str, out_dir: &Path, built: &Built) -> Res<PathBuf> {
    let md_dir = root().join("modelDescription");
    let src =
        std::fs::read_to_string(md_dir.join(format!("{id}.xml"))).map_err(|e| e.to_string())?;
    let xml = fmi_md::rendered(&src)?;
    let md = fmi_md::parse(&src)?;
    let equations = std::fs::read_to_string(md_dir.join(format!("{id}.equations.html")))
        .map_err(|e| e.to_string())?;
    let platforms = built.names(false);
    let xml = fmi_md::with_platforms(&xml, false, &platforms)?;
    let mut entries = vec![
        ("modelDescription.xml".to_owned(), xml.into_bytes()),
        (
            "documentation/index.html".to_owned(),
            fmi_md::documentation_html(&md, &equations, None, &platforms).into_bytes(),
        ),
    ];
    entries.extend(built.binaries(id, false)?);
    let path = out_dir.join(format!("{id}.fmu"));
    write_atomic(&path, &zip_bytes(entries)?)?;
    Ok(path)
}

/// The FMI 3.0 FMU: the model description generated from the same source, the same binaries
/// (each exports both ABIs) under the FMI 3.0 platform tuples, the documentation and the
/// terminals.
fn package_fmi3(id: &str, out_dir: &Path, built: &Built) -> Res<PathBuf> {
    let md_dir = root().join("modelDescription");
    let src =
        std::fs::read_to_string(md_dir.join(format!("{id}.xml"))).map_err(|e| e.to_string())?;
    let md = fmi_md::parse(&src)?;
    let f3 = fmi_md::fmi3::generate(&src, &md)?;
    let equations = std::fs::read_to_string(md_dir.join(format!("{id}.equations.html")))
        .map_err(|e| e.to_string())?;
    let terminals = md_dir.join(format!("{id}.terminalsAndIcons.xml"));
    let terminals =
        std::fs::read(&terminals).map_err(|e| format!("{}: {e}", terminals.display()))?;
    let platforms = built.names(true);
    let doc = fmi_md::documentation_html(&md, &equations, Some(&f3), &platforms);
    let xml = fmi_md::with_platforms(&f3.xml, true, &platforms)?;
    let mut entries = vec![
        ("modelDescription.xml".to_owned(), xml.into_bytes()),
        ("documentation/index.html".to_owned(), doc.into_bytes()),
        (
            "terminalsAndIcons/terminalsAndIcons.xml".to_owned(),
            terminals,
        ),
    ];
    entries.extend(built.binaries(id, true)?);
    let path = out_dir.join(format!("{id}.fmu"));
    write_atomic(&path, &zip_bytes(entries)?)?;
    Ok(path)
}

/// Which platforms to build: those asked for, or by default every platform this machine can
/// build for (saying in one line what it cannot, and why). `required` (the results, the test
/// suite) refuses to go on without every platform.
fn chosen_platforms(asked: Option<&[Platform]>, required: bool) -> Res<Vec<Platform>> {
    let why_not = |p: Platform| p.msrv_target().and_then(msrv::missing);
    if let Some(asked) = asked {
        for p in asked {
            if let Some(why) = why_not(*p) {
                return Err(format!(
                    "--platforms {}: its build needs {why}; `cargo xtask setup` installs them on Debian",
                    format!("{p:?}").to_lowercase()
                )
                .into());
            }
        }
        return Ok(asked.to_vec());
    }
    let mut chosen = Vec::new();
    for p in [Platform::Linux, Platform::Windows, Platform::Arm64] {
        match why_not(p) {
            None => chosen.push(p),
            Some(why) if required => {
                return Err(format!(
                    "the FMUs must carry {p:?} binaries here, which needs {why}; `cargo xtask setup` installs them on Debian"
                )
                .into());
            }
            Some(why) => {
                eprintln!("xtask: building FMUs without {p:?} binaries: that build needs {why}")
            }
        }
    }
    Ok(chosen)
}

fn fmus_for(platforms: &[Platform]) -> Res {
    let _lock = build_lock("build and package the FMUs")?;
    package_fmus(platforms)
}

/// The oldest glibc the shipped Linux binaries load on: their symbol versions are at most this
/// one's (tested on every packaged binary, `tests/python/test_fmu_package.py`).
const GLIBC_BASELINE: &str = "2.17";
/// The Linux target the FMUs are built for, glibc version included (cargo-zigbuild's syntax),
/// and the folder cargo writes it to.
const LINUX_TARGET: &str = "x86_64-unknown-linux-gnu";

fn build_tools() -> PathBuf {
    root().join("target/build-tools")
}

/// zig and cargo-zigbuild from `python/requirements-build.txt`, installed with the venv's pip
/// into target/build-tools (a folder of their own, so that this never races the set-up's pip
/// in .venv, which runs beside the FMU build in `cargo xtask test`), unless the stamp says these
/// exact pins are there.
fn ensure_build_tools() -> Res {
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

/// A linker for Debian's cargo that links for `zig_target` (zig's name) against glibc
/// GLIBC_BASELINE's symbols: the script cargo-zigbuild itself writes for its own builds, which
/// goes through its argument filter (it drops what zig's linker does not take, `-lgcc_s`: zig
/// links its own unwinder).
fn zig_linker(zig_target: &str) -> Res<PathBuf> {
    ensure_build_tools()?;
    let tools = build_tools();
    let q = |p: &Path| format!("'{}'", p.display().to_string().replace('\'', "'\\''"));
    let script = format!(
        "#!/bin/sh\n# Generated by cargo xtask (zig_linker in xtask/src/main.rs).\n\
         export PYTHONPATH={}\nexport CARGO_ZIGBUILD_ZIG_COMMAND={}\n\
         export CARGO_ZIGBUILD_ZIG_COMMAND_ARGS='-m ziglang'\n\
         exec {} zig cc -- -g -fno-sanitize=all -target {zig_target}.{GLIBC_BASELINE} \"$@\"\n",
        q(&tools),
        q(&venv_python()),
        q(&tools.join("bin/cargo-zigbuild")),
    );
    let path = tools.join(format!("zigcc-{zig_target}.{GLIBC_BASELINE}.sh"));
    if std::fs::read_to_string(&path).ok().as_deref() != Some(script.as_str()) {
        std::fs::write(&path, &script).map_err(|e| format!("{}: {e}", path.display()))?;
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755))
            .map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(path)
}

/// The Linux binaries, linked by zig against glibc GLIBC_BASELINE's symbols; into
/// target/x86_64-unknown-linux-gnu/release.
fn build_linux_fmus() -> Res {
    ensure_build_tools()?;
    let tools = build_tools();
    let path = std::env::join_paths(
        [tools.join("bin"), tools.join("ziglang")]
            .into_iter()
            .chain(std::env::split_paths(
                &std::env::var_os("PATH").unwrap_or_default(),
            )),
    )
    .map_err(|e| e.to_string())?;
    let mut c = cargo();
    c.env("PATH", path).env("PYTHONPATH", &tools).args([
        "zigbuild",
        "--release",
        "--target",
        &format!("{LINUX_TARGET}.{GLIBC_BASELINE}"),
    ]);
    for (krate, _) in FMUS {
        c.args(["-p", krate]);
    }
    run(&mut c)
}

/// Build the FMUs for `platforms` and package them; the caller holds the build lock.
fn package_fmus(platforms: &[Platform]) -> Res {
    let mut built = Vec::new();
    for p in platforms {
        match p {
            Platform::Linux => {
                build_linux_fmus()?;
                built.push((*p, root().join("target").join(LINUX_TARGET).join("release")));
            }
            Platform::Windows => built.push((*p, msrv::build(msrv::WINDOWS, None)?)),
            Platform::Arm64 => {
                let linker = zig_linker("aarch64-linux-gnu")?;
                built.push((*p, msrv::build(msrv::ARM64, Some(&linker))?));
            }
        }
    }
    let built = Built(built);
    let out = root().join("target/fmu");
    std::fs::create_dir_all(&out).map_err(|e| e.to_string())?;
    let out3 = out.join("fmi3");
    std::fs::create_dir_all(&out3).map_err(|e| e.to_string())?;
    for (_, id) in FMUS {
        let p = package(id, &out, &built)?;
        eprintln!(
            "xtask: wrote {} ({})",
            p.display(),
            built.names(false).join(", ")
        );
        let p = package_fmi3(id, &out3, &built)?;
        eprintln!(
            "xtask: wrote {} ({})",
            p.display(),
            built.names(true).join(", ")
        );
    }
    Ok(())
}

/// Every FMU with every platform: what the results and the tests are made of.
fn fmus() -> Res {
    fmus_for(&chosen_platforms(None, true)?)
}

/// The venv's Python on the heli2dof package; run in the caller's directory, so that relative
/// paths (`--out`) mean what the user expects.
fn python(args: &[&str]) -> Command {
    let mut c = Command::new(venv_python());
    c.env("HELI2DOF_FMU_DIR", root().join("target/fmu"))
        .args(args);
    c
}

/// Test counts read from the runners' own closing lines.
#[derive(Default)]
struct Counts {
    passed: u64,
    failed: u64,
    skipped: u64,
}

impl Counts {
    /// `test result: ok. 40 passed; 0 failed; 2 ignored; ...` lines of cargo test.
    fn add_cargo(&mut self, text: &str) {
        for l in text.lines() {
            if let Some(rest) = l.trim().strip_prefix("test result: ") {
                for part in rest.split(';') {
                    let mut w = part.split_whitespace().rev();
                    let (what, n) = (w.next(), w.next().and_then(|n| n.parse::<u64>().ok()));
                    match (what, n) {
                        (Some("passed"), Some(n)) => self.passed += n,
                        (Some("failed"), Some(n)) => self.failed += n,
                        (Some("ignored"), Some(n)) => self.skipped += n,
                        _ => {}
                    }
                }
            }
        }
    }

    /// pytest's last line: `=== 612 passed, 2 skipped in 130.2s ===`.
    fn add_pytest(&mut self, text: &str) {
        let Some(last) = text
            .lines()
            .rev()
            .find(|l| l.contains(" in ") && (l.contains("passed") || l.contains("failed")))
        else {
            return;
        };
        for part in last.trim_matches(|c| c == '=' || c == ' ').split(',') {
            let mut w = part.split_whitespace();
            let (n, what) = (w.next().and_then(|n| n.parse::<u64>().ok()), w.next());
            match (n, what) {
                (Some(n), Some("passed")) => self.passed += n,
                (Some(n), Some("failed" | "error" | "errors")) => self.failed += n,
                (Some(n), Some("skipped" | "xfailed" | "deselected")) => self.skipped += n,
                _ => {}
            }
        }
    }
}

fn test(pytest_args: &[String]) -> Res {
    let mut st = Stages::new();
    let mut counts = Counts::default();
    let total_stages = 12;
    let mut bg: Option<Background> = None;
    let r = (|| -> Res {
        let lock = build_lock("set-up")?;
        let b = bg.insert(st.run(
            "start the set-up in the background: Debian packages, .venv (it runs beside stages 2-5)",
            Background::start,
        )?);
        st.run("cargo fmt --check", || {
            run(cargo().args(["fmt", "--all", "--", "--check"]))
        })?;
        st.run("build the FMUs' Linux binaries", build_linux_fmus)?;
        st.run("wait for the Debian packages", || b.debian())?;
        st.run("cargo clippy -D warnings", || {
            run(cargo().args([
                "clippy",
                "--workspace",
                "--all-targets",
                "--",
                "-D",
                "warnings",
            ]))
        })?;
        st.run("wait for .venv", || b.join())?;
        st.run("build and package the FMUs", || {
            package_fmus(&chosen_platforms(None, true)?)
        })?;
        st.run(
            "build the heli2dof_native extension (maturin)",
            ensure_native_extension,
        )?;
        drop(lock);
        st.run("build the native runner", build_native_runner)?;
        st.run("Rust tests (cargo test --workspace)", || {
            let (status, text) = run_tee(cargo().args(["test", "--workspace", "--quiet"]))?;
            counts.add_cargo(&text);
            if status.success() {
                Ok(())
            } else {
                Err(format!("cargo test failed with {status}").into())
            }
        })?;
        st.run("pyflakes", || {
            run(python(&["-m", "pyflakes", "python", "tests/python"]).current_dir(root()))
        })?;
        st.run("pytest (tests/python)", || {
            // One pytest worker per core (pytest-xdist), a test file per worker at a time: the
            // files share nothing but the `results` job, which the first worker runs for both.
            // Files go out in collection order, which conftest.py makes longest first.
            let mut py = python(&[
                "-m",
                "pytest",
                "-p",
                "no:cacheprovider",
                "-rfEs",
                "-n",
                "auto",
                "--dist",
                "loadfile",
                "--no-loadscope-reorder",
                "--durations",
                "15",
            ]);
            py.current_dir(root())
                .env("HELI2DOF_XTASK_TEST", "1")
                .arg("tests/python")
                .args(pytest_args);
            let (status, text) = run_tee(&mut py)?;
            counts.add_pytest(&text);
            // pytest exits 5 when it collected nothing: that is a failure here, never a pass.
            match status.code() {
                Some(0) => Ok(()),
                Some(5) => Err("pytest collected no tests".into()),
                _ => Err(format!("pytest failed with {status}").into()),
            }
        })?;
        Ok(())
    })();
    // After a failure the set-up's apt or pip must not outlive this command.
    if let Some(b) = bg.as_mut() {
        let _ = b.join();
    }
    let failed_stages = usize::from(r.is_err());
    // The failure's detail first, so that the summary is the last line.
    if let Err(Failure::Msg(e)) = &r {
        eprintln!("xtask: error: {e}");
    }
    eprintln!(
        "xtask test: {} of {total_stages} stages passed{}; tests: {} passed, {} failed, {} skipped; {} total",
        st.passed.len(),
        if failed_stages > 0 {
            format!(", stage {} failed", st.n)
        } else {
            String::new()
        },
        counts.passed,
        counts.failed,
        counts.skipped,
        st.elapsed()
    );
    r.map_err(|e| match e {
        Failure::Msg(_) => Failure::Exit(1),
        other => other,
    })
}

/// Forward to `heli2dof scenarios` with the child's own exit code: a user error there is one
/// line and exit 2, and xtask adds nothing to it.
fn child_exit(cmd: &mut Command) -> Res {
    let status = status_of(cmd)?;
    match status.code() {
        Some(0) => Ok(()),
        Some(c) => Err(Failure::Exit(u8::try_from(c).unwrap_or(1))),
        None => Err(format!("`{}` was killed: {status}", shown(cmd)).into()),
    }
}

fn asks_help(args: &[String]) -> bool {
    args.iter().any(|a| a == "--help" || a == "-h")
}

/// A `heli2dof` command (`module`, the `python -m` arguments) after the set-up and a build of the
/// FMUs, announced as stage `stage`; with `help_now`, the command alone, at once: its help (and a
/// missing argument's error) need neither the build nor the environment, as its CLI imports its
/// work lazily.
fn python_job(stage: &str, module: &[&str], args: &[String], help_now: bool) -> Res {
    if help_now {
        let py = if venv_python().exists() {
            venv_python()
        } else {
            PathBuf::from("python3")
        };
        let mut c = Command::new(py);
        c.env("PYTHONPATH", root().join("python"))
            .arg("-m")
            .args(module)
            .args(args);
        return child_exit(&mut c);
    }
    let mut st = Stages::new();
    st.run("set-up (.venv, heli2dof_native)", || setup(false))?;
    st.run("build and package the FMUs", fmus)?;
    st.run(stage, || {
        let mut c = python(&["-m"]);
        c.args(module).args(args);
        child_exit(&mut c)
    })?;
    Ok(())
}

fn scenarios(args: &[String]) -> Res {
    python_job("scenarios", &["heli2dof.scenarios"], args, asks_help(args))
}

/// The release archive, after the set-up and a build of the FMUs for every platform (a Linux-only
/// build is refused by the archive's check of the platforms: a lab hands it to Windows users).
fn dist(args: &[String]) -> Res {
    python_job(
        "the release archive",
        &["heli2dof.dist"],
        args,
        asks_help(args),
    )
}

/// `heli2dof study` or `heli2dof tune` (`command`): both run the native engine on Dask.
fn dask_job(command: &str, args: &[String]) -> Res {
    python_job(
        command,
        &["heli2dof", command],
        args,
        args.is_empty() || asks_help(args),
    )
}

fn cosim(args: &[String]) -> Res {
    // Check the arguments (and print help) before building anything.
    let prog = "cargo xtask cosim";
    let _ = cosim_cli::parse_or_exit(
        prog,
        std::iter::once(prog.to_owned()).chain(args.iter().cloned()),
    );
    let mut st = Stages::new();
    st.run("set-up (.venv)", || setup(false))?;
    st.run("build and package the FMUs", fmus)?;
    st.run("heli-cosim", || {
        child_exit(
            cargo()
                .args(["run", "--release", "--quiet", "-p", "heli-cosim", "--"])
                .args(args),
        )
    })
}

fn figure(text: &str, key: &str) -> Res<f64> {
    text.lines()
        .find_map(|l| l.strip_prefix(key).and_then(|v| v.trim().parse().ok()))
        .ok_or_else(|| Failure::Msg(format!("no `{key}` in the benchmark output")))
}

fn cosim_bin() -> PathBuf {
    root().join("target/release/heli-cosim")
}

/// Output of a benchmark command, shown as it comes, failing on a non-zero exit.
fn bench_output(cmd: &mut Command) -> Res<String> {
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
fn instructions_per_step() -> Res<Option<Instructions>> {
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
struct Instructions {
    coupling: f64,
    study: f64,
    floor: f64,
}

/// `heli-cosim`, built together with the Python extension's crate: alone, cargo would resolve
/// the shared dependencies' features without PyO3's and compile some 36 crates a second time
/// (about 54 s cold on 2 cores); together they resolve as the set-up's maturin build did, and
/// only the runner and the extension's last crates build (about 26 s).
fn build_native_runner() -> Res {
    run(cargo().args([
        "build",
        "--release",
        "-p",
        "heli-cosim",
        "-p",
        "heli2dof-native",
    ]))
}

fn bench(reps: u32) -> Res {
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
    let criterion = st.run("criterion (cargo bench -p heli-cosim)", || {
        bench_output(cargo().args(["bench", "-p", "heli-cosim"]))
    })?;
    let instr = st.run("callgrind instruction counts", instructions_per_step)?;
    let callpath = st.run(
        "the plant's FMI call path against a C floor (callgrind per function)",
        || bench_output(python(&["-m", "heli2dof.bench.callpath", "--reps", &reps]).current_dir(root())),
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
                python(&["-m", "heli2dof.bench.hostbench", "--reps", &reps, "--msrv-linux"])
                    .arg(msrv_linux)
                    .current_dir(root()),
            )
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
    md.push_str("\n## Criterion (cargo bench -p heli-cosim)\n\n| benchmark | time [low median high] |\n|---|---|\n");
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
    md.push_str("\n## Plant accuracy per cost (S4 SRASMC voltages replayed open loop, 10 s)\n\n");
    md.push_str(&accuracy);
    let path = root().join("target/bench/summary.md");
    std::fs::write(&path, &md).map_err(|e| e.to_string())?;
    println!("{md}");
    eprintln!("xtask: wrote {} in {}", path.display(), st.elapsed());
    Ok(())
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) if !e.use_stderr() => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) if e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = e.print();
            return ExitCode::from(2);
        }
        Err(e) => {
            let commands = if e.kind() == clap::error::ErrorKind::InvalidSubcommand {
                "; commands: setup, fmus, test, scenarios, study, tune, cosim, bench (cargo xtask --help)"
            } else {
                ""
            };
            eprintln!("cargo xtask: {}{commands}", cosim_cli::one_line(&e));
            return ExitCode::from(2);
        }
    };
    let r = match cli.cmd {
        Cmd::Setup => setup(true),
        Cmd::Fmus { platforms } => {
            chosen_platforms(platforms.as_deref(), false).and_then(|p| fmus_for(&p))
        }
        Cmd::Test { pytest } => test(&pytest),
        Cmd::Scenarios { args } => scenarios(&args),
        Cmd::Dist { args } => dist(&args),
        Cmd::Study { args } => dask_job("study", &args),
        Cmd::Tune { args } => dask_job("tune", &args),
        Cmd::Cosim { args } => cosim(&args),
        Cmd::Bench { reps } => bench(reps),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Exit(code)) => ExitCode::from(code),
        Err(Failure::Msg(e)) => {
            eprintln!("xtask: error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_tee_returns_the_whole_output_and_the_exit_status() -> Result<(), String> {
        // Dots without a line end (pytest's progress), a noise line, a last line without a line end.
        let mut c = Command::new("sh");
        c.args([
            "-c",
            "printf '..'; sleep 0.3; printf '.. [ 50%%]\\nrunning 0 tests\\nlast'; exit 3",
        ]);
        let (st, text) = run_tee(&mut c).map_err(|e| match e {
            Failure::Msg(m) => m,
            Failure::Exit(c) => format!("exit {c}"),
        })?;
        assert_eq!(st.code(), Some(3));
        assert_eq!(text, ".... [ 50%]\nrunning 0 tests\nlast");
        Ok(())
    }
}
