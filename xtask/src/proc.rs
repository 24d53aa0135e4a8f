//! How xtask runs other programs: stages with their clock, a command's output shown or kept in a
//! log or teed for counting, and the cargo every build goes through (with the PyO3 configuration
//! maturin uses, so that neither rebuilds the other's pyo3).

use crate::setup::venv_python;
use crate::{Failure, Res, root};
use std::io::Write as _;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Instant;

pub(crate) fn clock(secs: f64) -> String {
    if secs < 60.0 {
        format!("{secs:.1} s")
    } else {
        format!("{}m{:02.0}s", (secs / 60.0).floor(), secs % 60.0)
    }
}

/// Stages of a long command: each announced with its number and the time since the start, each
/// closed with its own duration, so that nothing runs for minutes without a word.
pub(crate) struct Stages {
    t0: Instant,
    pub(crate) n: usize,
    pub(crate) passed: Vec<String>,
}

impl Stages {
    pub(crate) fn new() -> Self {
        Stages {
            t0: Instant::now(),
            n: 0,
            passed: Vec::new(),
        }
    }

    pub(crate) fn run<T>(&mut self, name: &str, f: impl FnOnce() -> Res<T>) -> Res<T> {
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

    pub(crate) fn elapsed(&self) -> String {
        clock(self.t0.elapsed().as_secs_f64())
    }
}

pub(crate) fn status_of(cmd: &mut Command) -> Res<std::process::ExitStatus> {
    eprintln!("xtask: running {}", shown(cmd));
    cmd.status()
        .map_err(|e| Failure::Msg(format!("cannot start {}: {e}", shown(cmd))))
}

pub(crate) fn shown(cmd: &Command) -> String {
    let mut s = cmd.get_program().to_string_lossy().into_owned();
    for a in cmd.get_args() {
        s.push(' ');
        s.push_str(&a.to_string_lossy());
    }
    s
}

pub(crate) fn run(cmd: &mut Command) -> Res {
    let st = status_of(cmd)?;
    if st.success() {
        Ok(())
    } else {
        Err(format!("`{}` failed with {st}", shown(cmd)).into())
    }
}

/// Where a set-up step's commands write: the terminal, or a log file when the step runs beside
/// another stage, so that two commands' lines do not interleave.
pub(crate) enum Out {
    Terminal,
    Log(PathBuf),
}

pub(crate) fn run_to(cmd: &mut Command, out: &Out) -> Res {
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
pub(crate) fn run_tee(cmd: &mut Command) -> Res<(std::process::ExitStatus, String)> {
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
pub(crate) fn is_noise(line: &str) -> bool {
    let l = line.trim();
    l == "running 0 tests"
        || (l.starts_with("test result: ok. 0 passed; 0 failed; 0 ignored"))
        || l.is_empty()
}

pub(crate) fn cargo() -> Command {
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
pub(crate) fn maturin_pyo3_config() -> Option<PathBuf> {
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

/// Forward to `heli2dof scenarios` with the child's own exit code: a user error there is one
/// line and exit 2, and xtask adds nothing to it.
pub(crate) fn child_exit(cmd: &mut Command) -> Res {
    let status = status_of(cmd)?;
    match status.code() {
        Some(0) => Ok(()),
        Some(c) => Err(Failure::Exit(u8::try_from(c).unwrap_or(1))),
        None => Err(format!("`{}` was killed: {status}", shown(cmd)).into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::process::Command;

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
