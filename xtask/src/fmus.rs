//! `cargo xtask fmus`: the FMUs' binaries for every platform (x86-64 Linux against glibc 2.17,
//! Windows and ARM64 through `msrv`), packaged deterministically into FMI 2.0 and FMI 3.0 archives.

use crate::proc::{cargo, run};
use crate::setup::{build_lock, build_tools, ensure_build_tools, venv_python};
use crate::{FMUS, Res, msrv, root};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Write `bytes` to `path` through a temporary file of this process and a rename: no
/// half-written FMU. Packaging is deterministic, so an unchanged FMU is left as it is: a host
/// (or a test) reading it while another `cargo xtask` packages never sees it replaced.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Res {
    if std::fs::read(path).is_ok_and(|old| old == bytes) {
        return Ok(());
    }
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()).into())
}

/// Package `entries` into the FMU at `path`, unless it already holds exactly them: a stamp beside
/// it records the SHA-256 of the entries and of the archive made from them, and both must match
/// (an FMU changed by hand is made again). Compressing the binaries of every platform is most
/// of a no-change `cargo xtask fmus` (0.5 s per FMU), which every `cargo xtask scenarios` runs.
pub(crate) fn write_fmu(path: &Path, entries: Vec<(String, Vec<u8>)>) -> Res {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    let mut sorted: Vec<&(String, Vec<u8>)> = entries.iter().collect();
    sorted.sort_by(|a, b| a.0.cmp(&b.0));
    for (name, data) in sorted {
        // Lengths first, so that no two lists of entries hash alike.
        h.update((name.len() as u64).to_le_bytes());
        h.update(name.as_bytes());
        h.update((data.len() as u64).to_le_bytes());
        h.update(data);
    }
    let inputs = format!("{:x}", h.finalize());
    // Beside the build, not beside the FMU: a folder of FMUs holds FMUs alone.
    let stamps = root().join("target/xtask-fmu-stamps");
    std::fs::create_dir_all(&stamps).map_err(|e| format!("{}: {e}", stamps.display()))?;
    let key = Sha256::digest(path.as_os_str().as_encoded_bytes());
    let stamp = stamps.join(format!("{:x}", key));
    let current = std::fs::read(path)
        .ok()
        .map(|b| format!("{:x}", Sha256::digest(&b)));
    if let (Some(cur), Ok(old)) = (&current, std::fs::read_to_string(&stamp))
        && old == format!("{inputs} {cur} {}\n", path.display())
    {
        return Ok(());
    }
    let bytes = zip_bytes(entries)?;
    write_atomic(path, &bytes)?;
    let text = format!("{inputs} {:x} {}\n", Sha256::digest(&bytes), path.display());
    write_atomic(&stamp, text.as_bytes())
}

/// A deterministic archive: sorted entries, fixed timestamps and permissions.
pub(crate) fn zip_bytes(mut entries: Vec<(String, Vec<u8>)>) -> Res<Vec<u8>> {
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
pub(crate) enum Platform {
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
    pub(crate) fn dirs(self) -> (Option<&'static str>, &'static str, &'static str) {
        match self {
            Platform::Linux => (Some("linux64"), "x86_64-linux", "so"),
            Platform::Windows => (Some("win64"), "x86_64-windows", "dll"),
            Platform::Arm64 => (None, "aarch64-linux", "so"),
        }
    }

    /// The folder under `binaries/` in an FMI 2.0 (`fmi3` false) or FMI 3.0 FMU.
    pub(crate) fn dir(self, fmi3: bool) -> Option<&'static str> {
        let (d2, d3, _) = self.dirs();
        if fmi3 { Some(d3) } else { d2 }
    }

    /// The Rust 1.63 target of the platforms built by `msrv`.
    pub(crate) fn msrv_target(self) -> Option<&'static str> {
        match self {
            Platform::Linux => None,
            Platform::Windows => Some(msrv::WINDOWS),
            Platform::Arm64 => Some(msrv::ARM64),
        }
    }
}

/// The built binaries, per platform: the directory holding `lib<id>.so` or `<id>.dll`.
pub(crate) struct Built(Vec<(Platform, PathBuf)>);

impl Built {
    /// The platforms' folder names under `binaries/`.
    pub(crate) fn names(&self, fmi3: bool) -> Vec<&'static str> {
        self.0.iter().filter_map(|(p, _)| p.dir(fmi3)).collect()
    }

    pub(crate) fn binaries(&self, id: &str, fmi3: bool) -> Res<Vec<(String, Vec<u8>)>> {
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

pub(crate) fn package(id: &str, out_dir: &Path, built: &Built) -> Res<PathBuf> {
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
    write_fmu(&path, entries)?;
    Ok(path)
}

/// The FMI 3.0 FMU: the model description generated from the same source, the same binaries
/// (each exports both ABIs) under the FMI 3.0 platform tuples, the documentation and the
/// terminals.
pub(crate) fn package_fmi3(id: &str, out_dir: &Path, built: &Built) -> Res<PathBuf> {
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
    write_fmu(&path, entries)?;
    Ok(path)
}

/// Which platforms to build: those asked for, or by default every platform this machine can
/// build for (saying in one line what it cannot, and why). `required` (the results, the test
/// suite) refuses to go on without every platform.
pub(crate) fn chosen_platforms(asked: Option<&[Platform]>, required: bool) -> Res<Vec<Platform>> {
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

pub(crate) fn fmus_for(platforms: &[Platform]) -> Res {
    let _lock = build_lock("build and package the FMUs")?;
    package_fmus(platforms)
}

/// The oldest glibc the shipped Linux binaries load on: their symbol versions are at most this
/// one's (tested on every packaged binary, `tests/python/test_fmu_package.py`).
pub(crate) const GLIBC_BASELINE: &str = "2.17";

/// The Linux target the FMUs are built for, glibc version included (cargo-zigbuild's syntax),
/// and the folder cargo writes it to.
pub(crate) const LINUX_TARGET: &str = "x86_64-unknown-linux-gnu";

/// A linker for Debian's cargo that links for `zig_target` (zig's name) against glibc
/// GLIBC_BASELINE's symbols: the script cargo-zigbuild itself writes for its own builds, which
/// goes through its argument filter (it drops what zig's linker does not take, `-lgcc_s`: zig
/// links its own unwinder).
pub(crate) fn zig_linker(zig_target: &str) -> Res<PathBuf> {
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
pub(crate) fn build_linux_fmus() -> Res {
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
pub(crate) fn package_fmus(platforms: &[Platform]) -> Res {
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
pub(crate) fn fmus() -> Res {
    fmus_for(&chosen_platforms(None, true)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Failure;

    fn msg(e: Failure) -> String {
        match e {
            Failure::Msg(m) => m,
            Failure::Exit(c) => format!("exit {c}"),
        }
    }

    #[test]
    fn an_fmu_is_packaged_again_when_its_entries_or_the_archive_change() -> Result<(), String> {
        let dir = root().join(format!(
            "target/xtask-test-write-fmu-{}",
            std::process::id()
        ));
        std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
        let fmu = dir.join("X.fmu");
        let entries = |v: u8| vec![("modelDescription.xml".to_owned(), vec![v; 100])];
        write_fmu(&fmu, entries(1)).map_err(msg)?;
        let first = std::fs::read(&fmu).map_err(|e| e.to_string())?;
        // Unchanged entries: the file is left as it is (its time stays).
        let t0 = std::fs::metadata(&fmu)
            .and_then(|m| m.modified())
            .map_err(|e| e.to_string())?;
        std::thread::sleep(std::time::Duration::from_millis(20));
        write_fmu(&fmu, entries(1)).map_err(msg)?;
        let t1 = std::fs::metadata(&fmu)
            .and_then(|m| m.modified())
            .map_err(|e| e.to_string())?;
        assert_eq!(t0, t1);
        // Changed entries: a new archive.
        write_fmu(&fmu, entries(2)).map_err(msg)?;
        assert_ne!(std::fs::read(&fmu).map_err(|e| e.to_string())?, first);
        // The archive changed by hand: made again from the entries.
        write_fmu(&fmu, entries(1)).map_err(msg)?;
        std::fs::write(&fmu, b"not an FMU").map_err(|e| e.to_string())?;
        write_fmu(&fmu, entries(1)).map_err(msg)?;
        assert_eq!(std::fs::read(&fmu).map_err(|e| e.to_string())?, first);
        std::fs::remove_dir_all(&dir).map_err(|e| e.to_string())?;
        Ok(())
    }
}
