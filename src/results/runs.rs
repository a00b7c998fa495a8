//! Finding run directories and reading what they are.
//!
//! The matrix lays runs out as `<root>/<family>/<policy>/seed<S>` (tools/run_matrix.sh), but
//! nothing here depends on the names: a run is any directory holding a `config.toml` (found
//! at most [`MAX_DEPTH`] levels below the root), and its family, actor and seed are read from
//! that file. A run directory given directly is a tree of one run.

use anyhow::{Context, Result, bail};
use csp_train::config::{PolicyKind, Setting, TrainConfig};
use std::path::{Path, PathBuf};

/// How deep below the root run directories are looked for (`family/policy/seed` is 3).
pub const MAX_DEPTH: usize = 4;

/// One run directory and the facts the results need about it.
#[derive(Clone, Debug)]
pub struct Run {
    pub dir: PathBuf,
    pub config: TrainConfig,
    /// Name of the newest complete checkpoint (`ckpt-000060`), if any.
    pub checkpoint: Option<String>,
    /// Iterations the newest checkpoint completed.
    pub iteration: usize,
}

impl Run {
    /// Reads `dir/config.toml` and `dir/checkpoints/LATEST`.
    pub fn open(dir: &Path) -> Result<Run> {
        let config = TrainConfig::load(&dir.join("config.toml"))
            .with_context(|| format!("run {}", dir.display()))?;
        let latest = csp_train::checkpoint::latest(dir)
            .with_context(|| format!("run {}: reading checkpoints/LATEST", dir.display()))?;
        let (checkpoint, iteration) = match latest {
            None => (None, 0),
            Some(path) => {
                let name = path
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                let iteration = name
                    .strip_prefix("ckpt-")
                    .and_then(|n| n.parse::<usize>().ok())
                    .with_context(|| {
                        format!(
                            "run {}: checkpoint `{name}`: expected a name like ckpt-000060",
                            dir.display()
                        )
                    })?;
                (Some(name), iteration)
            }
        };
        Ok(Run {
            dir: dir.to_path_buf(),
            config,
            checkpoint,
            iteration,
        })
    }

    /// Whether the newest checkpoint completed every configured iteration.
    pub fn finished(&self) -> bool {
        self.checkpoint.is_some() && self.iteration >= self.config.iterations
    }

    pub fn family(&self) -> &str {
        &self.config.env
    }

    pub fn policy(&self) -> PolicyKind {
        self.config.policy
    }

    pub fn seed(&self) -> u64 {
        self.config.seed
    }
}

/// The run directories under `root` (or `root` itself), sorted by path.
pub fn discover(root: &Path) -> Result<Vec<PathBuf>> {
    if !root.is_dir() {
        bail!("{}: no such directory", root.display());
    }
    let mut found = Vec::new();
    walk(root, 0, &mut found)?;
    found.sort();
    Ok(found)
}

fn walk(dir: &Path, depth: usize, found: &mut Vec<PathBuf>) -> Result<()> {
    if dir.join("config.toml").is_file() {
        found.push(dir.to_path_buf());
        return Ok(());
    }
    if depth >= MAX_DEPTH {
        return Ok(());
    }
    let entries = std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))?;
    for entry in entries {
        let entry = entry.with_context(|| format!("listing {}", dir.display()))?;
        let path = entry.path();
        let hidden = entry.file_name().to_string_lossy().starts_with('.');
        if !hidden && path.is_dir() {
            walk(&path, depth + 1, found)?;
        }
    }
    Ok(())
}

/// The spelling of an actor in paths, files and tables' keys.
pub fn policy_name(p: PolicyKind) -> &'static str {
    match p {
        PolicyKind::Symbolic => "symbolic",
        PolicyKind::Mlp => "mlp",
    }
}

pub fn setting_name(s: Setting) -> &'static str {
    match s {
        Setting::Cpu => "cpu",
        Setting::Paper => "paper",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_run_directories_by_their_config_and_skips_the_rest() {
        let root = tempfile::tempdir().unwrap();
        for d in ["a/symbolic/seed0", "a/mlp/seed1", "b/x/y/seed2", "logs"] {
            std::fs::create_dir_all(root.path().join(d)).unwrap();
        }
        for d in ["a/symbolic/seed0", "a/mlp/seed1", "b/x/y/seed2"] {
            std::fs::write(root.path().join(d).join("config.toml"), "").unwrap();
        }
        // Nested inside a run: not a separate run.
        std::fs::create_dir_all(root.path().join("a/mlp/seed1/export")).unwrap();
        let found = discover(root.path()).unwrap();
        let rel: Vec<String> = found
            .iter()
            .map(|p| p.strip_prefix(root.path()).unwrap().display().to_string())
            .collect();
        assert_eq!(rel, ["a/mlp/seed1", "a/symbolic/seed0", "b/x/y/seed2"]);
        // A run directory is a tree of one run.
        let one = discover(&root.path().join("a/mlp/seed1")).unwrap();
        assert_eq!(one, [root.path().join("a/mlp/seed1")]);
        assert!(discover(&root.path().join("missing")).is_err());
    }
}
