//! The command line of `heli-cosim`, kept apart (clap only) so that `cargo xtask cosim` can check
//! arguments and print help without building the runner or the FMUs.

use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "heli-cosim",
    version,
    about = "Run the scenarios natively through the packaged FMUs, time the suites, tabulate the plant integrator's accuracy per cost"
)]
pub struct Cli {
    /// Folder with Heli2DofPlant.fmu and Heli2DofController.fmu
    #[arg(long, default_value = "target/fmu", global = true)]
    pub fmu_dir: PathBuf,
    /// Scenario file
    #[arg(
        long,
        default_value = "python/heli2dof/spec/scenarios.toml",
        global = true
    )]
    pub scenario_file: PathBuf,
    #[command(subcommand)]
    pub cmd: Cmd,
}

#[derive(Subcommand)]
pub enum Cmd {
    /// Run scenarios and write <scenario>_<law>.csv into --out
    Run {
        #[arg(long, default_value = "results-native")]
        out: PathBuf,
        /// Comma-separated scenario names (default: all)
        #[arg(long, value_delimiter = ',')]
        scenarios: Option<Vec<String>>,
        /// Comma-separated laws (default: srasmc,smc)
        #[arg(long, value_delimiter = ',')]
        laws: Option<Vec<String>>,
    },
    /// Time the 8-run suite through the FMUs and over the heli crate (no FMI); medians
    Bench {
        #[arg(long, default_value_t = 7)]
        reps: usize,
    },
    /// Step one plant and one controller instance N times (a fixed workload for callgrind / perf)
    Profile {
        #[arg(long, default_value_t = 100_000)]
        steps: usize,
        /// Which part to run
        #[arg(long, value_enum, default_value_t = Workload::Loop)]
        only: Workload,
    },
    /// Plant accuracy per cost: max state error of a 10-s open-loop run with recorded inputs
    Accuracy {
        #[arg(long, default_value_t = 5)]
        reps: usize,
    },
}

/// One line for a bad argument: clap's first line with its tip, if any, folded in.
pub fn one_line(err: &clap::Error) -> String {
    let text = err.render().to_string();
    let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
    let mut line = lines.next().unwrap_or("error: bad arguments").to_owned();
    // What is allowed, where clap knows it, then its suggestion.
    for l in lines {
        if l.starts_with("[possible values:") || l.starts_with("tip:") {
            line = format!("{line} {l}");
        }
    }
    line
}

/// Parse the arguments; help and version print and exit 0, a bad argument prints one line and
/// exits 2.
pub fn parse_or_exit<I, T>(prog: &str, args: I) -> Cli
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            let _ = e.print();
            std::process::exit(0)
        }
        Err(e) => {
            eprintln!("{prog}: {}", one_line(&e));
            std::process::exit(2)
        }
    }
}

/// What `heli-cosim profile` runs, `steps` communication points of S1 with SRASMC.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Workload {
    /// The closed loop through both FMUs: the 6 coupling calls
    Loop,
    /// The plant alone: SetReal 2 + DoStep
    Plant,
    /// The controller alone: SetReal 4 + GetReal 2 + DoStep
    Controller,
    /// The closed loop over the heli crate, no FMI
    Floor,
    /// One study run through both FMUs, its metrics folded as it goes (what heli2dof_native runs per sample)
    Study,
}
