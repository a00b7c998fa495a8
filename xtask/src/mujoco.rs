//! `cargo xtask mujoco`: obtain the MuJoCo C library that csp-envs' `mujoco` feature links.
//!
//! The `mujoco-rs` crate links `libmujoco.so` from the directory named by
//! `MUJOCO_DYNAMIC_LINK_DIR`, and its build script checks that the file exists, so the library
//! must be in place *before* cargo builds anything with the `mujoco` feature. The library ships
//! inside PyPI's `mujoco` wheel; this module
//!
//! 1. honours a `MUJOCO_DYNAMIC_LINK_DIR` that the user set to their own install (anything other
//!    than `<repo>/target/mujoco/lib`, the default `.cargo/config.toml` gives): it only checks
//!    that `libmujoco.so` is there;
//! 2. otherwise returns at once when `target/mujoco/lib` already holds the pinned version (a
//!    stamp file written last records version and wheel checksum);
//! 3. otherwise takes the pinned wheel from the cache (`$CSP_CACHE_DIR`, else
//!    `$XDG_CACHE_HOME/csp`, else `~/.cache/csp`), or downloads it with
//!    `python3 -m pip download` pinned to one exact file by version, Python tag, ABI and platform,
//!    verifies its SHA-256, and caches it;
//! 4. extracts `mujoco/libmujoco.so.<version>` (Python's `zipfile`: pip needs Python anyway),
//!    adds the `libmujoco.so` link name, and writes the stamp. Every file is written under a
//!    temporary name and renamed, so an interrupted run never leaves a half library behind.
//!
//! Only Linux on x86_64 and aarch64 is pinned. Elsewhere the error says how to point
//! `MUJOCO_DYNAMIC_LINK_DIR` at an install of MuJoCo 3.17.0.

use anyhow::{Context, Result, bail};
use sha2::{Digest, Sha256};
use std::fs;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The MuJoCo version `mujoco-rs = "=7.0.0"` (7.0.0+mj-3.17.0) is built against.
pub const MUJOCO_VERSION: &str = "3.17.0";

/// The environment variable `mujoco-rs` reads (and `.cargo/config.toml` defaults).
pub const LINK_DIR_VAR: &str = "MUJOCO_DYNAMIC_LINK_DIR";

/// One pinned wheel: the exact file pip must return for these tags, and its checksum.
#[derive(Debug, Clone, Copy)]
struct PinnedWheel {
    arch: &'static str,
    platform_tag: &'static str,
    file_name: &'static str,
    sha256: &'static str,
}

const PYTHON_VERSION: &str = "3.11";
const IMPLEMENTATION: &str = "cp";
const ABI: &str = "cp311";

const WHEELS: [PinnedWheel; 2] = [
    PinnedWheel {
        arch: "x86_64",
        platform_tag: "manylinux_2_28_x86_64",
        file_name: "mujoco-3.17.0-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl",
        sha256: "d66928d86a2d1b601bbaa4dc11db50214d17d5301bb8afd84721313b67ff0874",
    },
    PinnedWheel {
        arch: "aarch64",
        platform_tag: "manylinux_2_28_aarch64",
        file_name: "mujoco-3.17.0-cp311-cp311-manylinux_2_27_aarch64.manylinux_2_28_aarch64.whl",
        sha256: "91a70ed9979c383ff1f5c03f25cc2e1280a8254c1a8e558d5dd7f4184f01efc9",
    },
];

const STAMP_FILE: &str = ".csp-mujoco-stamp";

/// The library directory this repository uses by default: `<repo>/target/mujoco/lib`.
pub fn default_lib_dir(repo_root: &Path) -> PathBuf {
    repo_root.join("target").join("mujoco").join("lib")
}

/// Makes sure a MuJoCo 3.17.0 `libmujoco.so` is available and returns the directory holding
/// it (the value for `MUJOCO_DYNAMIC_LINK_DIR`). Idempotent; fast when already done.
pub fn ensure_mujoco(repo_root: &Path) -> Result<PathBuf> {
    let ours = default_lib_dir(repo_root);
    if let Some(dir) = user_lib_dir(std::env::var_os(LINK_DIR_VAR), &ours)? {
        return Ok(dir);
    }
    let wheel = pinned_wheel()?;
    let stamp = stamp_text(wheel);
    if fs::read_to_string(ours.join(STAMP_FILE)).ok().as_deref() == Some(stamp.as_str())
        && ours.join("libmujoco.so").is_file()
    {
        return Ok(ours);
    }
    let wheel_path = cached_wheel(wheel)?;
    install_from_wheel(&wheel_path, &ours)?;
    // Written last and atomically: a stamp on disk means the whole install is there. xtask
    // depends on no workspace crate (it runs before MuJoCo is in place), so tempfile does the
    // temporary-and-rename here rather than csp-train's `fsutil::write_atomic`.
    let mut tmp = tempfile::NamedTempFile::new_in(&ours)
        .with_context(|| format!("creating a temporary file in {}", ours.display()))?;
    tmp.write_all(stamp.as_bytes())
        .with_context(|| format!("writing {}", tmp.path().display()))?;
    let stamp_path = ours.join(STAMP_FILE);
    tmp.persist(&stamp_path)
        .with_context(|| format!("writing {}", stamp_path.display()))?;
    eprintln!("MuJoCo {MUJOCO_VERSION} installed in {}", ours.display());
    Ok(ours)
}

/// A `MUJOCO_DYNAMIC_LINK_DIR` (`value`) that is not this repository's default (`ours`): the
/// user's own install, checked to hold `libmujoco.so`.
fn user_lib_dir(value: Option<std::ffi::OsString>, ours: &Path) -> Result<Option<PathBuf>> {
    let Some(value) = value else {
        return Ok(None);
    };
    let dir = PathBuf::from(value);
    let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    };
    if dir.as_os_str().is_empty() || same(&dir, ours) {
        return Ok(None);
    }
    if !dir.is_absolute() {
        bail!(
            "{LINK_DIR_VAR}={} is relative; mujoco-rs needs an absolute path to the directory \
             holding libmujoco.so",
            dir.display()
        );
    }
    if !dir.join("libmujoco.so").is_file() {
        bail!(
            "{LINK_DIR_VAR}={} has no libmujoco.so; point it at the lib/ directory of a MuJoCo \
             {MUJOCO_VERSION} install, or unset it to let `cargo xtask mujoco` fetch the library",
            dir.display()
        );
    }
    eprintln!(
        "using your MuJoCo from {LINK_DIR_VAR}={} (it must be version {MUJOCO_VERSION})",
        dir.display()
    );
    if !dir.join(format!("libmujoco.so.{MUJOCO_VERSION}")).exists() {
        eprintln!(
            "warning: {} has no libmujoco.so.{MUJOCO_VERSION}; mujoco-rs 7.0.0 is built for \
             MuJoCo {MUJOCO_VERSION} and another version may crash or give other numbers",
            dir.display()
        );
    }
    Ok(Some(dir))
}

fn pinned_wheel() -> Result<PinnedWheel> {
    let (os, arch) = (std::env::consts::OS, std::env::consts::ARCH);
    if os == "linux"
        && let Some(w) = WHEELS.iter().find(|w| w.arch == arch)
    {
        return Ok(*w);
    }
    bail!(
        "no pinned MuJoCo wheel for {os}/{arch} (pinned: Linux x86_64 and aarch64). Install \
         MuJoCo {MUJOCO_VERSION} yourself and set {LINK_DIR_VAR} to the absolute path of its \
         lib/ directory (the one holding libmujoco.so)"
    )
}

fn stamp_text(wheel: PinnedWheel) -> String {
    format!(
        "mujoco {MUJOCO_VERSION}\nwheel {}\nsha256 {}\n",
        wheel.file_name, wheel.sha256
    )
}

/// The cache directory for downloaded wheels.
pub fn cache_dir() -> Result<PathBuf> {
    if let Some(d) = std::env::var_os("CSP_CACHE_DIR") {
        return Ok(PathBuf::from(d));
    }
    if let Some(d) = std::env::var_os("XDG_CACHE_HOME") {
        return Ok(PathBuf::from(d).join("csp"));
    }
    match std::env::var_os("HOME") {
        Some(h) => Ok(PathBuf::from(h).join(".cache").join("csp")),
        None => bail!("neither CSP_CACHE_DIR, XDG_CACHE_HOME nor HOME is set: no cache directory"),
    }
}

/// The verified wheel in the cache, downloading it first when it is missing or corrupt.
fn cached_wheel(wheel: PinnedWheel) -> Result<PathBuf> {
    let dir = cache_dir()?;
    let path = dir.join(wheel.file_name);
    if path.is_file() {
        if sha256_file(&path)? == wheel.sha256 {
            return Ok(path);
        }
        eprintln!(
            "cached {} has the wrong checksum; downloading again",
            path.display()
        );
        fs::remove_file(&path).with_context(|| format!("removing {}", path.display()))?;
    }
    fs::create_dir_all(&dir).with_context(|| format!("creating cache dir {}", dir.display()))?;
    let download = dir.join(format!(".download-{}", std::process::id()));
    let _ = fs::remove_dir_all(&download);
    let result = pip_download(wheel, &download).and_then(|got| {
        let sum = sha256_file(&got)?;
        if sum != wheel.sha256 {
            bail!(
                "checksum mismatch for {}: expected sha256 {}, got {sum}; refusing to use it",
                got.display(),
                wheel.sha256
            );
        }
        fs::rename(&got, &path).with_context(|| format!("moving wheel into {}", path.display()))
    });
    let _ = fs::remove_dir_all(&download);
    result?;
    Ok(path)
}

fn python() -> String {
    std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string())
}

/// `pip download` of exactly the pinned file into `dir`; returns its path.
fn pip_download(wheel: PinnedWheel, dir: &Path) -> Result<PathBuf> {
    let py = python();
    eprintln!(
        "downloading MuJoCo {MUJOCO_VERSION} ({}) with {py} -m pip ...",
        wheel.file_name
    );
    let spec = format!("mujoco=={MUJOCO_VERSION}");
    let out = Command::new(&py)
        .args(["-m", "pip", "download", "--no-deps", "--only-binary=:all:"])
        .args([
            "--python-version",
            PYTHON_VERSION,
            "--implementation",
            IMPLEMENTATION,
        ])
        .args([
            "--abi",
            ABI,
            "--platform",
            wheel.platform_tag,
            "--disable-pip-version-check",
        ])
        .arg("-d")
        .arg(dir)
        .arg(&spec)
        .output();
    let manual = format!(
        "Alternatives: put {} (sha256 {}) into {} by hand, or set {LINK_DIR_VAR} to the lib/ \
         directory of your own MuJoCo {MUJOCO_VERSION} install.",
        wheel.file_name,
        wheel.sha256,
        cache_dir()
            .map(|d| d.display().to_string())
            .unwrap_or_default()
    );
    let out = match out {
        Ok(o) => o,
        Err(e) => bail!(
            "cannot run `{py}` ({e}): fetching MuJoCo needs python3 with pip (set PYTHON to use \
             another interpreter). {manual}"
        ),
    };
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let hint = if stderr.contains("No module named pip") {
            "pip is not installed for this python (try `apt-get install python3-pip` or \
             `python3 -m ensurepip`)"
        } else {
            "is the network (PyPI) reachable?"
        };
        bail!(
            "`{py} -m pip download {spec}` failed ({}): {hint}\n{}\n{manual}",
            out.status,
            stderr.trim_end()
        );
    }
    let got = dir.join(wheel.file_name);
    if !got.is_file() {
        let found: Vec<String> = fs::read_dir(dir)
            .map(|rd| {
                rd.filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default();
        bail!(
            "pip did not produce {} (got: {}); the pin no longer matches what PyPI serves. \
             {manual}",
            wheel.file_name,
            found.join(", ")
        );
    }
    Ok(got)
}

/// Extracts `mujoco/libmujoco.so.<version>` into `lib_dir` and adds the `libmujoco.so` link.
fn install_from_wheel(wheel: &Path, lib_dir: &Path) -> Result<()> {
    fs::create_dir_all(lib_dir).with_context(|| format!("creating {}", lib_dir.display()))?;
    let versioned = format!("libmujoco.so.{MUJOCO_VERSION}");
    let member = format!("mujoco/{versioned}");
    let tmp = lib_dir.join(format!(".{versioned}.tmp-{}", std::process::id()));
    let script = "import sys, zipfile\n\
                  with zipfile.ZipFile(sys.argv[1]) as z, open(sys.argv[3], 'wb') as f:\n    \
                  f.write(z.read(sys.argv[2]))\n";
    let out = Command::new(python())
        .args(["-c", script])
        .arg(wheel)
        .arg(&member)
        .arg(&tmp)
        .output()
        .with_context(|| format!("running {} to unzip the wheel", python()))?;
    if !out.status.success() {
        let _ = fs::remove_file(&tmp);
        bail!(
            "extracting {member} from {} failed: {}",
            wheel.display(),
            String::from_utf8_lossy(&out.stderr).trim_end()
        );
    }
    let dest = lib_dir.join(&versioned);
    fs::rename(&tmp, &dest).with_context(|| format!("moving library to {}", dest.display()))?;
    // The link name the linker looks for; the binaries then record the SONAME
    // (`libmujoco.so.3.17.0`), which lives beside it.
    let link = lib_dir.join("libmujoco.so");
    let tmp_link = lib_dir.join(format!(".libmujoco.so.tmp-{}", std::process::id()));
    let _ = fs::remove_file(&tmp_link);
    std::os::unix::fs::symlink(&versioned, &tmp_link)
        .with_context(|| format!("creating symlink {}", tmp_link.display()))?;
    fs::rename(&tmp_link, &link).with_context(|| format!("creating {}", link.display()))?;
    Ok(())
}

fn sha256_file(path: &Path) -> Result<String> {
    let mut f = fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f
            .read(&mut buf)
            .with_context(|| format!("reading {}", path.display()))?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha256_of_a_known_string() {
        let dir = std::env::temp_dir().join(format!("xtask-sha-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let f = dir.join("abc");
        fs::write(&f, b"abc").unwrap();
        assert_eq!(
            sha256_file(&f).unwrap(),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_link_dir_of_the_users_own_is_honoured_and_checked() {
        let root = std::env::temp_dir().join(format!("xtask-user-{}", std::process::id()));
        let ours = default_lib_dir(&root);
        let theirs = root.join("theirs");
        fs::create_dir_all(&theirs).unwrap();
        // Unset, empty, or this repository's default: not a user install.
        assert_eq!(user_lib_dir(None, &ours).unwrap(), None);
        assert_eq!(user_lib_dir(Some("".into()), &ours).unwrap(), None);
        assert_eq!(
            user_lib_dir(Some(ours.clone().into()), &ours).unwrap(),
            None
        );
        // A directory without the library, or a relative path: an error naming the variable.
        let err = user_lib_dir(Some(theirs.clone().into()), &ours)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(LINK_DIR_VAR) && err.contains("libmujoco.so"),
            "{err}"
        );
        let err = user_lib_dir(Some("rel/lib".into()), &ours)
            .unwrap_err()
            .to_string();
        assert!(err.contains("relative"), "{err}");
        // With the library: used as it is.
        fs::write(theirs.join("libmujoco.so"), b"").unwrap();
        assert_eq!(
            user_lib_dir(Some(theirs.clone().into()), &ours).unwrap(),
            Some(theirs.clone())
        );
        fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn every_pin_names_the_pinned_version_and_its_platform() {
        for w in WHEELS {
            assert!(
                w.file_name
                    .starts_with(&format!("mujoco-{MUJOCO_VERSION}-{ABI}-{ABI}-"))
            );
            assert!(w.file_name.contains(w.platform_tag), "{}", w.file_name);
            assert_eq!(w.sha256.len(), 64);
        }
    }
}
