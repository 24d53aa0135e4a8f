//! The commands that run the Python package after the set-up and the FMUs: `scenarios`,
//! `dist`, `study`, `tune`, `limit`, and the native runner's `cosim`.

use crate::fmus::fmus;
use crate::proc::{Stages, cargo, child_exit};
use crate::setup::{python, setup, venv_python};
use crate::{Res, cosim_cli, root};
use std::path::PathBuf;
use std::process::Command;

pub(crate) fn asks_help(args: &[String]) -> bool {
    args.iter().any(|a| a == "--help" || a == "-h")
}

/// A `heli2dof` command (`module`, the `python -m` arguments) after the set-up and a build of the
/// FMUs, announced as stage `stage`; with `help_now`, the command alone, at once: its help (and a
/// missing argument's error) need neither the build nor the environment, as its CLI imports its
/// work lazily.
pub(crate) fn python_job(stage: &str, module: &[&str], args: &[String], help_now: bool) -> Res {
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

/// `heli2dof limit`: the physical limit (CasADi and IPOPT, from the pinned requirements).
pub(crate) fn limit(args: &[String]) -> Res {
    python_job("limit", &["heli2dof", "limit"], args, asks_help(args))
}

pub(crate) fn scenarios(args: &[String]) -> Res {
    python_job("scenarios", &["heli2dof.scenarios"], args, asks_help(args))
}

/// The release archive, after the set-up and a build of the FMUs for every platform (a Linux-only
/// build is refused by the archive's check of the platforms: a lab hands it to Windows users).
pub(crate) fn dist(args: &[String]) -> Res {
    python_job(
        "the release archive",
        &["heli2dof.dist"],
        args,
        asks_help(args),
    )
}

/// `heli2dof study` or `heli2dof tune` (`command`): both run the native engine on Dask.
pub(crate) fn dask_job(command: &str, args: &[String]) -> Res {
    python_job(
        command,
        &["heli2dof", command],
        args,
        args.is_empty() || asks_help(args),
    )
}

pub(crate) fn cosim(args: &[String]) -> Res {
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
