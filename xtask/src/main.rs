//! `cargo xtask <command>`: the project's automation, so that a fresh machine needs nothing but
//! the two README commands. `cargo xtask --help` describes every command.
#![forbid(unsafe_code)]

use crate::bench::bench;
use crate::fmus::{Platform, chosen_platforms, fmus_for};
use crate::jobs::{cosim, dask_job, dist, limit, scenarios};
use crate::setup::setup;
use crate::suite::test;
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[path = "../../cosim/src/cli.rs"]
mod cosim_cli;

mod bench;
mod fmus;
mod jobs;
mod msrv;
mod proc;
mod setup;
mod suite;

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
    /// Build the FMUs and fit the plant's parameters to a lab's recorded experiments on Dask (the
    /// arguments are those of `heli2dof identify`: SPEC.toml or a shipped identification, --out
    /// DIR, --scheduler; `cargo xtask identify --help` lists them)
    #[command(disable_help_flag = true)]
    Identify {
        #[arg(
            trailing_var_arg = true,
            allow_hyphen_values = true,
            value_name = "ARGS"
        )]
        args: Vec<String>,
    },
    /// Build the FMUs and compute the physical limit of the tracking on the rig (the arguments are
    /// those of `heli2dof limit`: --out DIR, --variant, --scenarios, --measures, --stop-time;
    /// `cargo xtask limit --help` lists them)
    #[command(disable_help_flag = true)]
    Limit {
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
                "; commands: setup, fmus, test, scenarios, study, tune, limit, cosim, bench (cargo xtask --help)"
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
        Cmd::Limit { args } => limit(&args),
        Cmd::Identify { args } => dask_job("identify", &args),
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
