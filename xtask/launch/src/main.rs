//! `cargo xtask`'s first step. The alias runs this crate with `--quiet`, so that a fresh xtask
//! says nothing of cargo's and a bad argument stays one line; but building xtask on a fresh
//! clone takes a minute or more, which `--quiet` would hide. So this tiny crate (no
//! dependencies: it compiles in about a second) builds xtask itself, says so when there is
//! something to build and how far it has come, then hands over to it with the same arguments.
#![forbid(unsafe_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

/// How often a long build says how far it has come.
const EVERY: Duration = Duration::from_secs(10);

fn root() -> PathBuf {
    // CARGO_MANIFEST_DIR is <root>/xtask/launch.
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// What to print for one line of cargo's build output: `None` for the lines of a build with
/// nothing to do (a fresh xtask is silent), the announcement before the first crate compiled,
/// and a progress line at most every `EVERY`.
#[derive(Default)]
struct Relay {
    compiled: usize,
    announced: bool,
    last: Option<Instant>,
}

impl Relay {
    fn line(&mut self, line: &str, now: Instant, t0: Instant) -> Vec<String> {
        let l = line.trim_start();
        let mut out = Vec::new();
        if let Some(what) = l.strip_prefix("Compiling ") {
            self.compiled += 1;
            if !self.announced {
                self.announced = true;
                self.last = Some(now);
                out.push(
                    "xtask: building xtask first (cargo's build of it is quiet; about a minute on a \
                     fresh clone, seconds after a change)"
                        .to_owned(),
                );
            } else if self.last.is_none_or(|t| now.duration_since(t) >= EVERY) {
                self.last = Some(now);
                let name = what.split_whitespace().next().unwrap_or(what);
                out.push(format!(
                    "xtask: building xtask: {} crates compiled in {:.0} s, now {name}",
                    self.compiled,
                    now.duration_since(t0).as_secs_f64()
                ));
            }
        } else if l.starts_with("Finished") || l.starts_with("Fresh") || l.is_empty() {
            // A build that did nothing says nothing; one that did says so below.
        } else {
            // Warnings, errors and "Blocking waiting for file lock": worth seeing as they are.
            out.push(line.to_owned());
        }
        out
    }
}

fn build(cargo: &str, target: &Path) -> Result<(), String> {
    let t0 = Instant::now();
    let mut child = Command::new(cargo)
        .args([
            "build",
            "--package",
            "xtask",
            "--color",
            "never",
            "--target-dir",
        ])
        .arg(target)
        .arg("--manifest-path")
        .arg(root().join("Cargo.toml"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("xtask: cannot run {cargo}: {e}"))?;
    let mut relay = Relay::default();
    if let Some(err) = child.stderr.take() {
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            for l in relay.line(&line, Instant::now(), t0) {
                eprintln!("{l}");
            }
        }
    }
    let status = child
        .wait()
        .map_err(|e| format!("xtask: waiting for cargo: {e}"))?;
    if !status.success() {
        return Err("xtask: building xtask failed (cargo's messages above)".to_owned());
    }
    if relay.announced {
        let n = relay.compiled;
        eprintln!(
            "xtask: built xtask ({n} crate{}) in {:.0} s",
            if n == 1 { "" } else { "s" },
            t0.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let target = root().join("target").join("xtask");
    if let Err(e) = build(&cargo, &target) {
        eprintln!("{e}");
        return ExitCode::FAILURE;
    }
    let exe = target
        .join("debug")
        .join(format!("xtask{}", std::env::consts::EXE_SUFFIX));
    let mut cmd = Command::new(&exe);
    cmd.args(std::env::args_os().skip(1));
    run(cmd, &exe)
}

/// Become xtask where the system allows it: signals, the exit status and the terminal are then
/// xtask's own, as if cargo had run it directly.
#[cfg(unix)]
fn run(mut cmd: Command, exe: &Path) -> ExitCode {
    use std::os::unix::process::CommandExt;
    let e = cmd.exec();
    eprintln!("xtask: cannot run {}: {e}", exe.display());
    ExitCode::FAILURE
}

#[cfg(not(unix))]
fn run(mut cmd: Command, exe: &Path) -> ExitCode {
    match cmd.status() {
        Ok(s) => ExitCode::from(u8::try_from(s.code().unwrap_or(1)).unwrap_or(1)),
        Err(e) => {
            eprintln!("xtask: cannot run {}: {e}", exe.display());
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feed(lines: &[(&str, u64)]) -> Vec<String> {
        let t0 = Instant::now();
        let mut r = Relay::default();
        lines
            .iter()
            .flat_map(|(l, s)| r.line(l, t0 + Duration::from_secs(*s), t0))
            .collect()
    }

    #[test]
    fn a_build_with_nothing_to_do_says_nothing() {
        let out = feed(&[(
            "    Finished `dev` profile [optimized + debuginfo] target(s) in 0.09s",
            0,
        )]);
        assert!(out.is_empty(), "{out:?}");
    }

    #[test]
    fn a_build_is_announced_once_then_reported_every_ten_seconds() {
        let out = feed(&[
            ("   Compiling proc-macro2 v1.0.101", 0),
            ("   Compiling serde v1.0.228", 3),
            ("   Compiling clap_builder v4.6.10", 11),
            ("   Compiling toml v1.0.1", 12),
            ("   Compiling xtask v0.1.0 (/w/xtask)", 25),
            ("    Finished `dev` profile target(s) in 26s", 26),
        ]);
        assert_eq!(out.len(), 3, "{out:?}");
        assert!(out[0].starts_with("xtask: building xtask first"), "{out:?}");
        assert_eq!(
            out[1],
            "xtask: building xtask: 3 crates compiled in 11 s, now clap_builder"
        );
        assert_eq!(
            out[2],
            "xtask: building xtask: 5 crates compiled in 25 s, now xtask"
        );
    }

    #[test]
    fn errors_warnings_and_lock_waits_pass_through() {
        let out = feed(&[
            ("    Blocking waiting for file lock on build directory", 0),
            ("error[E0425]: cannot find value `x` in this scope", 1),
        ]);
        assert_eq!(out.len(), 2, "{out:?}");
    }

    #[test]
    fn the_root_is_the_workspace_holding_this_crate() {
        assert!(
            root()
                .join("xtask")
                .join("launch")
                .join("Cargo.toml")
                .is_file()
        );
    }
}
