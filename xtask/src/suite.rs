//! `cargo xtask test`: the whole suite in stages, with the set-up in the background, ending
//! with one summary line of what ran and what passed.

use crate::bench::build_native_runner;
use crate::fmus::{build_linux_fmus, chosen_platforms, package_fmus};
use crate::proc::{Stages, cargo, run, run_tee};
use crate::setup::{Background, build_lock, ensure_native_extension, python};
use crate::{Failure, Res, root};

/// Test counts read from the runners' own closing lines.
#[derive(Default)]
pub(crate) struct Counts {
    pub(crate) passed: u64,
    pub(crate) failed: u64,
    pub(crate) skipped: u64,
}

impl Counts {
    /// `test result: ok. 40 passed; 0 failed; 2 ignored; ...` lines of cargo test.
    pub(crate) fn add_cargo(&mut self, text: &str) {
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
    pub(crate) fn add_pytest(&mut self, text: &str) {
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

pub(crate) fn test(pytest_args: &[String]) -> Res {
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
