//! Atomic file writes: a run killed at any moment leaves either the old file or the new one.
//!
//! This is the workspace's one `write_atomic`: csp-train, csp-export and the root package all
//! write their outputs through it. It stays hand-written rather than on
//! `tempfile::NamedTempFile::persist` because [`crate::checkpoint`] recognises and removes
//! the temporaries a killed run left behind by their name, `.NAME.tmpPID`.

use anyhow::{Context, Result, anyhow};
use std::io::Write;
use std::path::Path;

/// Writes `data` to `path` through a temporary file in the same directory, synced and then
/// renamed over the target (rename is atomic on POSIX file systems). Creates the directory if
/// it is missing: run directories and their subdirectories come into being as they are written.
pub fn write_atomic(path: &Path, data: &[u8]) -> Result<()> {
    let dir = parent_dir(path);
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    write_atomic_in_existing_dir(path, data)
}

/// [`write_atomic`] into a directory that must exist already: for a path a user typed
/// (`csp-export -o`), where a mistyped directory should be an error, not a new directory.
/// On failure removes the temporary, so only a killed process leaves one behind.
pub fn write_atomic_in_existing_dir(path: &Path, data: &[u8]) -> Result<()> {
    let name = path
        .file_name()
        .ok_or_else(|| anyhow!("{}: not a file name", path.display()))?;
    let tmp = parent_dir(path).join(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = write_then_rename(&tmp, path, data);
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn parent_dir(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

fn write_then_rename(tmp: &Path, path: &Path, data: &[u8]) -> Result<()> {
    let what = || format!("writing {} (through {})", path.display(), tmp.display());
    let mut f = std::fs::File::create(tmp).with_context(what)?;
    f.write_all(data).with_context(what)?;
    f.sync_all().with_context(what)?;
    drop(f);
    std::fs::rename(tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_the_file_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1);
    }

    #[test]
    fn a_failed_rename_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        // A non-empty directory cannot be replaced by a file: the rename fails.
        let target = dir.path().join("taken");
        std::fs::create_dir_all(target.join("inner")).unwrap();
        assert!(write_atomic(&target, b"x").is_err());
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("taken")]);
    }

    #[test]
    fn only_write_atomic_creates_the_directory() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("missing").join("a.txt");
        let e = write_atomic_in_existing_dir(&p, b"x").unwrap_err();
        assert!(format!("{e:#}").contains(&p.display().to_string()), "{e:#}");
        assert!(!p.parent().unwrap().exists());
        write_atomic(&p, b"x").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"x");
    }

    #[test]
    fn a_path_without_a_file_name_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        assert!(write_atomic(&dir.path().join(".."), b"x").is_err());
    }
}
