//! The Rust 1.63 build of the FMU crates: the Windows DLLs, the ARM64 Linux binaries (and the
//! check that the FMU crates build with the oldest toolchain we ship for).
//!
//! rustup cannot add targets here, but Debian's packages carry rustc 1.63 with the
//! `x86_64-pc-windows-gnu` standard library (and, through multiarch, the `aarch64-unknown-linux-gnu`
//! one), cargo 1.65 and the mingw-w64 and aarch64 linkers. cargo 1.65
//! cannot read this workspace (resolver 3, edition 2024 tools, lockfile v4) and has no sparse
//! index, so the FMU crates are staged into a workspace of their own under `target/msrv/` with
//! the lockfile `Cargo.msrv.lock`, their dependencies are vendored by the current cargo, and
//! Debian's cargo builds them offline from there. The staged manifests are the crates' own,
//! less what only their tests need (dev-dependencies, lints), so what ships is built from the
//! same sources and the same dependency requirements, except where
//! `[workspace.metadata.msrv.dependencies]` in the root Cargo.toml says otherwise and why.

use crate::proc::{cargo, run};
use crate::{Res, root};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The crates that go into an FMU, with everything they depend on in this workspace.
const CRATES: [&str; 5] = [
    "heli",
    "fmi-md",
    "fmi-export",
    "plant-fmu",
    "controller-fmu",
];
pub const WINDOWS: &str = "x86_64-pc-windows-gnu";
/// ARM64 Linux: Debian's `libstd-rust-dev:arm64` (the arm64 architecture added to dpkg), linked
/// by zig against glibc 2.17's symbols as the x86-64 binaries are; run here under qemu-user.
pub const ARM64: &str = "aarch64-unknown-linux-gnu";
/// The same crates for Linux with Rust 1.63: the benchmarks tell the compiler's share of the
/// Windows DLL's time from the platform's with it.
pub const LINUX: &str = "x86_64-unknown-linux-gnu";
/// Debian's cargo 1.65 and rustc 1.63; `HELI2DOF_MSRV_CARGO` / `HELI2DOF_MSRV_RUSTC` point
/// elsewhere (another install of that toolchain).
fn debian_cargo() -> String {
    std::env::var("HELI2DOF_MSRV_CARGO").unwrap_or_else(|_| "/usr/bin/cargo".into())
}

fn debian_rustc() -> String {
    std::env::var("HELI2DOF_MSRV_RUSTC").unwrap_or_else(|_| "/usr/bin/rustc".into())
}
const MINGW_GCC: &str = "x86_64-w64-mingw32-gcc";
/// What the Windows build needs from Debian, said once (setup installs it, the README lists it).
pub const DEBIAN_PACKAGES: [&str; 5] = [
    "rustc",
    "cargo",
    "libstd-rust-dev-windows",
    "gcc-mingw-w64-x86-64",
    "wine64",
];
/// What the ARM64 build and its tests need from Debian beyond `DEBIAN_PACKAGES`: the arm64
/// standard library of the same rustc (a package of the arm64 architecture, which set-up adds to
/// dpkg first); for the tests, the cross C compiler of our C host with the arm64 C library that
/// qemu-user loads the binaries against.
pub const DEBIAN_ARM64_PACKAGES: [&str; 4] = [
    "libstd-rust-dev:arm64",
    "gcc-aarch64-linux-gnu",
    "libc6-dev-arm64-cross",
    "qemu-user",
];

fn io<T>(r: std::io::Result<T>, what: &Path) -> Res<T> {
    r.map_err(|e| format!("{}: {e}", what.display()).into())
}

/// Why the build for `target` (WINDOWS, ARM64 or LINUX) cannot run here, or None when it can.
pub fn missing(target: &str) -> Option<String> {
    let std_dir = Path::new("/usr/lib/rustlib").join(target);
    let have = |p: &str| Path::new(p).exists();
    let on_path = |p: &str| {
        Command::new(p)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    let mut lacking = Vec::new();
    let (rustc, cargo) = (debian_rustc(), debian_cargo());
    if !have(&rustc) {
        lacking.push(format!("rustc 1.63 at {rustc} (Debian package rustc)"));
    }
    if !have(&cargo) {
        lacking.push(format!("cargo at {cargo} (Debian package cargo)"));
    }
    let (std_package, linker) = match target {
        WINDOWS => (
            "libstd-rust-dev-windows",
            Some((MINGW_GCC, "gcc-mingw-w64-x86-64")),
        ),
        ARM64 => ("libstd-rust-dev:arm64", None),
        _ => ("libstd-rust-dev", None),
    };
    if !std_dir.exists() {
        lacking.push(format!(
            "its {target} standard library (Debian package {std_package})"
        ));
    }
    if let Some((gcc, package)) = linker
        && !on_path(gcc)
    {
        lacking.push(format!("the linker {gcc} (Debian package {package})"));
    }
    if lacking.is_empty() {
        None
    } else {
        Some(lacking.join(", "))
    }
}

fn msrv_dir() -> PathBuf {
    root().join("target/msrv")
}

/// Drop the tables of a crate manifest that only its tests use: they would bring dev-only
/// dependencies (proptest and its tree) that need a newer Rust, and `[lints]` (cargo 1.74).
fn staged_manifest(src: &str) -> Res<String> {
    let mut doc: toml::Table = src.parse().map_err(|e| format!("a crate manifest: {e}"))?;
    doc.remove("dev-dependencies");
    doc.remove("lints");
    doc.remove("bench");
    doc.remove("test");
    toml::to_string(&doc).map_err(|e| e.to_string().into())
}

/// The staged workspace's manifest: the root's package defaults, the dependencies the five
/// crates use (with the overrides of `[workspace.metadata.msrv.dependencies]`) and the release
/// profile, with resolver 2 (cargo 1.65 knows no other).
fn workspace_manifest(root_src: &str) -> Res<String> {
    let rootdoc: toml::Table = root_src.parse().map_err(|e| format!("Cargo.toml: {e}"))?;
    let ws = rootdoc
        .get("workspace")
        .and_then(|w| w.as_table())
        .ok_or("Cargo.toml has no [workspace]")?;
    let table = |t: Option<&toml::Value>| t.and_then(|v| v.as_table()).cloned();
    let mut deps = table(ws.get("dependencies")).ok_or("no [workspace.dependencies]")?;
    let overrides = ws
        .get("metadata")
        .and_then(|m| m.get("msrv"))
        .and_then(|m| m.get("dependencies"))
        .and_then(|d| d.as_table())
        .cloned()
        .unwrap_or_default();
    for (k, v) in overrides {
        deps.insert(k, v);
    }
    let mut package = table(ws.get("package")).unwrap_or_default();
    package.remove("edition");
    package.remove("rust-version");
    let mut w = toml::Table::new();
    w.insert("resolver".into(), "2".into());
    w.insert(
        "members".into(),
        toml::Value::Array(CRATES.iter().map(|c| (*c).into()).collect()),
    );
    w.insert("package".into(), package.into());
    w.insert("dependencies".into(), deps.into());
    let mut doc = toml::Table::new();
    doc.insert("workspace".into(), w.into());
    let mut release = rootdoc
        .get("profile")
        .and_then(|p| p.get("release"))
        .and_then(|r| r.as_table())
        .cloned()
        .unwrap_or_default();
    // The DLL's exports are its export table, not its symbols: strip the rest (the std's
    // debug information makes a 14 MB DLL otherwise).
    release.insert("strip".into(), "symbols".into());
    let mut profile = toml::Table::new();
    profile.insert("release".into(), release.into());
    doc.insert("profile".into(), profile.into());
    let text = toml::to_string(&doc).map_err(|e| e.to_string())?;
    Ok(format!(
        "# Generated by cargo xtask (xtask/src/msrv.rs) from the root Cargo.toml. Do not edit.\n{text}"
    ))
}

/// Write `text` to `path` only if it differs, so that cargo's fingerprints stay warm.
fn write_if_changed(path: &Path, text: &[u8]) -> Res {
    if std::fs::read(path).ok().as_deref() == Some(text) {
        return Ok(());
    }
    if let Some(dir) = path.parent() {
        io(std::fs::create_dir_all(dir), dir)?;
    }
    io(std::fs::write(path, text), path)
}

fn copy_tree(from: &Path, to: &Path, keep: &mut Vec<PathBuf>) -> Res {
    for e in io(std::fs::read_dir(from), from)? {
        let e = io(e, from)?;
        let p = e.path();
        let dest = to.join(e.file_name());
        if p.is_dir() {
            copy_tree(&p, &dest, keep)?;
        } else {
            write_if_changed(&dest, &io(std::fs::read(&p), &p)?)?;
            keep.push(dest);
        }
    }
    Ok(())
}

/// Remove files in `dir` that the staging did not write (a source file deleted in the tree).
fn prune(dir: &Path, keep: &[PathBuf]) -> Res {
    for e in io(std::fs::read_dir(dir), dir)? {
        let p = io(e, dir)?.path();
        if p.is_dir() {
            prune(&p, keep)?;
        } else if !keep.contains(&p) {
            io(std::fs::remove_file(&p), &p)?;
        }
    }
    Ok(())
}

/// Stage the five crates and the model descriptions into `target/msrv/ws`.
fn stage() -> Res<PathBuf> {
    let ws = msrv_dir().join("ws");
    let mut keep = Vec::new();
    for c in CRATES {
        let from = root().join(c);
        let manifest = from.join("Cargo.toml");
        let staged = staged_manifest(&io(std::fs::read_to_string(&manifest), &manifest)?)?;
        let dest = ws.join(c);
        write_if_changed(&dest.join("Cargo.toml"), staged.as_bytes())?;
        keep.push(dest.join("Cargo.toml"));
        copy_tree(&from.join("src"), &dest.join("src"), &mut keep)?;
        let build = from.join("build.rs");
        if build.exists() {
            write_if_changed(&dest.join("build.rs"), &io(std::fs::read(&build), &build)?)?;
            keep.push(dest.join("build.rs"));
        }
        prune(&dest, &keep)?;
    }
    let md = ws.join("modelDescription");
    copy_tree(&root().join("modelDescription"), &md, &mut keep)?;
    prune(&md, &keep)?;
    let root_manifest = root().join("Cargo.toml");
    let manifest = workspace_manifest(&io(
        std::fs::read_to_string(&root_manifest),
        &root_manifest,
    )?)?;
    write_if_changed(&ws.join("Cargo.toml"), manifest.as_bytes())?;
    Ok(ws)
}

/// Resolve the staged workspace against `Cargo.msrv.lock` (updating it, as cargo updates
/// Cargo.lock, when a manifest changed) and vendor its dependencies for the offline build.
fn resolve_and_vendor(ws: &Path) -> Res<PathBuf> {
    let committed = root().join("Cargo.msrv.lock");
    let staged = ws.join("Cargo.lock");
    if let Ok(lock) = std::fs::read(&committed) {
        write_if_changed(&staged, &lock)?;
    }
    // The current cargo resolves: it picks versions whose declared rust-version fits 1.63
    // (and writes a version-3 lockfile, which cargo 1.65 reads).
    run(cargo()
        .current_dir(ws)
        .env("CARGO_RESOLVER_INCOMPATIBLE_RUST_VERSIONS", "fallback")
        .args(["metadata", "--quiet", "--format-version", "1"])
        .stdout(std::process::Stdio::null()))?;
    let lock = io(std::fs::read(&staged), &staged)?;
    if std::fs::read(&committed).ok().as_deref() != Some(lock.as_slice()) {
        io(std::fs::write(&committed, &lock), &committed)?;
        eprintln!("xtask: Cargo.msrv.lock updated (the FMU crates' dependencies changed)");
    }
    let vendor = msrv_dir().join("vendor");
    let stamp = msrv_dir().join("vendor.sha256");
    let want = format!("{:x}", Sha256::digest(&lock));
    if std::fs::read_to_string(&stamp).ok().as_deref() != Some(want.as_str()) {
        eprintln!("xtask: vendoring the FMU crates' dependencies into target/msrv/vendor");
        run(cargo()
            .current_dir(ws)
            .args(["vendor", "--quiet", "--locked", "--versioned-dirs"])
            .arg(&vendor)
            .stdout(std::process::Stdio::null()))?;
        io(std::fs::write(&stamp, &want), &stamp)?;
    }
    Ok(vendor)
}

/// A cargo home of its own for Debian's cargo, whose config reads only the vendored sources
/// (in the staged workspace's `.cargo/` it would redirect the current cargo's resolution too;
/// in the user's cargo home it would redirect everything).
fn cargo_home(vendor: &Path) -> Res<PathBuf> {
    let home = msrv_dir().join("cargo-home");
    let config = format!(
        "# Generated by cargo xtask: the Rust 1.63 build reads only the vendored sources.\n\
         [source.crates-io]\nreplace-with = \"vendored-sources\"\n\n\
         [source.vendored-sources]\ndirectory = \"{}\"\n",
        vendor.display()
    );
    write_if_changed(&home.join("config.toml"), config.as_bytes())?;
    Ok(home)
}

/// Build the two FMU cdylibs with Debian's Rust 1.63 for `target`, linked by `linker` (None:
/// the target's default, mingw-w64 for Windows); returns the directory holding them.
pub fn build(target: &str, linker: Option<&Path>) -> Res<PathBuf> {
    let ws = stage()?;
    let home = cargo_home(&resolve_and_vendor(&ws)?)?;
    let target_dir = msrv_dir().join("target");
    let mut c = Command::new(debian_cargo());
    c.current_dir(&ws)
        // Debian's cargo must drive Debian's rustc (cargo 1.95 cannot drive rustc 1.63, and
        // rustup's rustc has no Windows standard library here).
        .env("RUSTC", debian_rustc())
        .env_remove("RUSTC_WRAPPER")
        .env_remove("CARGO")
        .env("CARGO_TARGET_DIR", &target_dir)
        .env("CARGO_HOME", &home)
        .args([
            "build",
            "--offline",
            "--locked",
            "--release",
            "--target",
            target,
        ]);
    if let Some(linker) = linker {
        let var = format!(
            "CARGO_TARGET_{}_LINKER",
            target.to_uppercase().replace('-', "_")
        );
        c.env(var, linker);
    }
    for k in ["plant-fmu", "controller-fmu"] {
        c.args(["-p", k]);
    }
    run(&mut c)?;
    Ok(target_dir.join(target).join("release"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The FMUs of both platforms are built from one set of dependency versions, except the
    /// serde family: serde itself (the tools need >= 1.0.228, Rust 1.63 builds <= 1.0.197; the
    /// FMU state's byte format is postcard's, the same with either) and the proc-macro crates
    /// serde_derive compiles with, which run in the compiler and put no code into the FMU.
    #[test]
    fn both_lockfiles_hold_one_set_of_versions_but_the_serde_family() {
        let read = |name: &str| -> toml::Table {
            let p = root().join(name);
            std::fs::read_to_string(&p)
                .unwrap_or_default()
                .parse()
                .unwrap_or_default()
        };
        let packages = |t: &toml::Table| -> Vec<(String, String)> {
            t.get("package")
                .and_then(|p| p.as_array())
                .map(|a| {
                    a.iter()
                        .filter(|p| p.get("source").is_some())
                        .map(|p| {
                            let s = |k: &str| {
                                p.get(k).and_then(|v| v.as_str()).unwrap_or("").to_owned()
                            };
                            (s("name"), s("version"))
                        })
                        .collect()
                })
                .unwrap_or_default()
        };
        let main = packages(&read("Cargo.lock"));
        let msrv = packages(&read("Cargo.msrv.lock"));
        assert!(
            msrv.len() > 20,
            "Cargo.msrv.lock has the FMU crates' dependencies"
        );
        let allowed = [
            "serde",
            "serde_derive",
            "proc-macro2",
            "quote",
            "syn",
            "unicode-ident",
        ];
        let differ: Vec<&(String, String)> = msrv
            .iter()
            .filter(|p| !main.contains(p) && !allowed.contains(&p.0.as_str()))
            .collect();
        assert!(
            differ.is_empty(),
            "versions only in Cargo.msrv.lock: {differ:?}"
        );
    }
}
