//! Run records: what the table needs of each run, kept with the results under
//! `<out>/runs/<family>/<setting>/<policy>/seed<S>/` so the table, curves and benchmark
//! policies can be rebuilt (and checked) after the run directories are gone. Runs take hours
//! and their checkpoints tens of megabytes; a record is a few kilobytes.
//!
//! A record is a run directory without `checkpoints/`: `config.toml`, `metrics.csv`,
//! `summary.json` and the verified exports (`export/task-NN.json`; other formats are printed
//! from them on demand). runs.rs reads it as a
//! run whose checkpoint its summary names, and summary.rs uses its summary as it is (a record
//! cannot be evaluated again). So `csp-results OUT/runs NEW_RUNS --out OUT` tabulates the
//! recorded runs together with new ones, a live run superseding the record of the same
//! family, setting, actor and seed.

use crate::runs;
use crate::summary::{EXPORT_DIR, RunSummary, SUMMARY_FILE, export_path};
use anyhow::{Context, Result};
use csp_train::support::fsutil::write_atomic;
use std::path::{Path, PathBuf};

/// Directory of the records under the output directory.
pub const RECORDS_DIR: &str = "runs";

/// The files of a run a record keeps, besides its exports.
const RECORD_FILES: [&str; 3] = ["config.toml", "metrics.csv", SUMMARY_FILE];

/// Extensions of the exported policies a record keeps (what policies.rs reads): JSON only,
/// since generated code is regenerated from it rather than stored.
const EXPORT_EXTENSIONS: [&str; 1] = ["json"];

/// Where the record of the run `s` summarises goes under `out`.
pub fn record_dir(out: &Path, s: &RunSummary) -> PathBuf {
    out.join(RECORDS_DIR)
        .join(&s.family)
        .join(s.setting.name())
        .join(s.policy.name())
        .join(format!("seed{}", s.seed))
}

/// Writes the record of every tabulated run under `out/runs/` and removes the records of runs
/// no longer tabulated, so the records and the table agree. A run that is itself the record
/// (the table rebuilt from `out/runs`) is left as it is.
pub fn write(out: &Path, tabulated: &[(PathBuf, RunSummary)]) -> Result<Vec<PathBuf>> {
    let mut kept = Vec::new();
    for (dir, s) in tabulated {
        let dest = record_dir(out, s);
        if !same_dir(dir, &dest) {
            copy_record(dir, s, &dest)?;
        }
        kept.push(dest);
    }
    let root = out.join(RECORDS_DIR);
    if root.is_dir() {
        for old in runs::discover(&root)? {
            if runs::is_record(&old) && !kept.iter().any(|k| same_dir(k, &old)) {
                std::fs::remove_dir_all(&old)
                    .with_context(|| format!("removing the stale record {}", old.display()))?;
                eprintln!(
                    "{}: removed (a record of a run not in this table)",
                    old.display()
                );
            }
        }
    }
    Ok(kept)
}

fn copy_record(dir: &Path, s: &RunSummary, dest: &Path) -> Result<()> {
    let exports = dest.join(EXPORT_DIR);
    if exports.is_dir() {
        // Exports of an earlier summary of this run: only the current ones stay.
        std::fs::remove_dir_all(&exports)
            .with_context(|| format!("removing {}", exports.display()))?;
    }
    let mut files: Vec<(PathBuf, PathBuf)> = RECORD_FILES
        .iter()
        .map(|f| (dir.join(f), dest.join(f)))
        .collect();
    for e in s.exported() {
        for ext in EXPORT_EXTENSIONS {
            files.push((
                export_path(dir, e.task, ext),
                export_path(dest, e.task, ext),
            ));
        }
    }
    for (from, to) in files {
        let bytes = std::fs::read(&from)
            .with_context(|| format!("reading {} for its record", from.display()))?;
        write_atomic(&to, &bytes)?;
    }
    Ok(())
}

fn same_dir(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}
