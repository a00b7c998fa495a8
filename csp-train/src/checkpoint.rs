//! Checkpoints: everything a run needs to continue exactly, written so that a kill at any
//! moment loses nothing but the iteration in progress.
//!
//! ```text
//! <run>/checkpoints/LATEST              name of the newest complete checkpoint
//! <run>/checkpoints/BEST                name of the selected model (see below)
//! <run>/checkpoints/best-000030/
//!     model.safetensors   the model after the iteration whose deployed policy scored the
//!                         highest mean return on the train tasks (ties: the later one)
//!     best.json           that iteration's train and test returns
//! <run>/checkpoints/ckpt-000012/
//!     model.safetensors   every network (encoder., actor., critic., target.), with metadata:
//!                         format, the resolved config (JSON), sizes, the task set, iteration
//!     optim.safetensors   the Adam moments
//!     replay.safetensors  the RL and encoder buffers of every train task
//!     state.json          iteration, counters, RNG stream positions, Adam step counts
//! ```
//!
//! A checkpoint directory is written under a temporary name and renamed when complete; only
//! then is `LATEST` replaced (atomically). Older checkpoints beyond `keep_checkpoints` are
//! removed afterwards. `model.safetensors` is self-contained: it is what `CspModel::load` and
//! `csp-export` read.
//!
//! Faults: every safetensors file carries the digest of its tensors, checked on load (see
//! [`crate::nets::params::TENSOR_DIGEST_KEY`]), so a damaged file is an error naming it rather than a
//! silently different model. `resume` tries the checkpoints newest first ([`resume_order`]) and
//! continues from the newest that reads back whole, with a warning for each it skips. A write
//! killed half-way leaves its temporary directory (`.ckpt-NNNNNN.tmpPID`), which
//! [`remove_stale_temporaries`] deletes when a run starts or resumes.
//!
//! Model selection: soft actor-critic on cart-pole reaches the maximum return and then drifts
//! away from it and back (the Q values keep growing after the returns saturate), so the model
//! after the last iteration is often not the best one the run produced. Every evaluation scores
//! the deployed policy on the train tasks; the model with the best such score is kept as
//! `best-N` and is what a run directory resolves to for evaluation and export. For the symbolic
//! actor only models trained at the schedules' final temperature and sparsity (iteration
//! `>= schedule_iterations`) are eligible: before that the masks keep far more paths, and the
//! formula would not be the short one the run is for. A run shorter than that has no `BEST`,
//! and its directory stands for its newest checkpoint. The selection
//! uses only train tasks, so the test-task return it reports stays an out-of-distribution
//! measurement. A specific checkpoint can always be named by its directory.

use crate::config::TrainConfig;
use crate::nets::params::HostTensors;
use crate::support::fsutil::write_atomic;
use anyhow::{Context, Result, bail};
use csp_envs::TaskSet;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `format` of model files.
pub const MODEL_FORMAT: &str = "csp-model";
/// Version of the checkpoint layout.
pub const CHECKPOINT_VERSION: u32 = 1;

/// The position of one RNG stream.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngState {
    /// The 32-byte seed, hex.
    pub seed: String,
    pub stream: u64,
    /// Word position, decimal (a u128).
    pub word_pos: String,
}

impl RngState {
    pub fn of(rng: &ChaCha8Rng) -> Self {
        Self {
            seed: rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos().to_string(),
        }
    }

    pub fn restore(&self) -> Result<ChaCha8Rng> {
        use rand::SeedableRng;
        if self.seed.len() != 64 {
            bail!(
                "RNG state: seed must be 64 hex digits, got {}",
                self.seed.len()
            );
        }
        let mut seed = [0u8; 32];
        for (i, b) in seed.iter_mut().enumerate() {
            *b = u8::from_str_radix(&self.seed[2 * i..2 * i + 2], 16)
                .context("RNG state: bad seed hex")?;
        }
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(
            self.word_pos
                .parse()
                .context("RNG state: bad word position")?,
        );
        Ok(rng)
    }
}

/// The loop's own state (`state.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    /// Completed iterations.
    pub iteration: usize,
    /// Environment transitions collected so far.
    pub env_steps: u64,
    /// Gradient steps taken so far.
    pub grad_steps: u64,
    /// Training wall-clock seconds so far (over every session of the run).
    pub wall_s: f64,
    /// Named RNG streams.
    pub rngs: BTreeMap<String, RngState>,
    /// Adam step counts by optimizer name.
    pub adam_steps: BTreeMap<String, u64>,
    /// The selected model so far (`checkpoints/BEST`).
    #[serde(default)]
    pub best: Option<BestModel>,
}

/// Which model a run selected, and why (`best.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BestModel {
    /// Completed iterations when it was saved (as in `ckpt-N` names).
    pub iteration: usize,
    /// Mean return of the deployed policy on the evaluated train tasks (the selection score).
    pub train_return: f64,
    /// Mean return on the test tasks at the same evaluation (reported, never used to select).
    pub test_return: f64,
}

impl BestModel {
    /// Whether an evaluation scoring `train_return` replaces this one (ties: the later model).
    pub fn beaten_by(best: Option<&BestModel>, train_return: f64) -> bool {
        best.is_none_or(|b| train_return >= b.train_return)
    }
}

/// What goes into one checkpoint.
#[derive(Debug)]
pub struct CheckpointData<'a> {
    pub config: &'a TrainConfig,
    pub obs_dim: usize,
    pub action_dim: usize,
    pub tasks: &'a TaskSet,
    pub model: HostTensors,
    pub optim: HostTensors,
    pub replay: HostTensors,
    pub state: RunState,
}

impl CheckpointData<'_> {
    /// Writes `dir/model.safetensors`, self-contained (config, sizes, task set and `iteration`
    /// in its metadata).
    fn save_model(&self, dir: &Path, iteration: usize) -> Result<()> {
        let meta = model_metadata(
            self.config,
            self.obs_dim,
            self.action_dim,
            self.tasks,
            iteration,
        )?;
        self.model.save(&dir.join("model.safetensors"), &meta)
    }
}

/// Where a run keeps its checkpoints and the `LATEST`/`BEST` pointers.
pub fn checkpoints_dir(run: &Path) -> PathBuf {
    run.join("checkpoints")
}

/// The metadata stored in `model.safetensors`.
pub fn model_metadata(
    config: &TrainConfig,
    obs_dim: usize,
    action_dim: usize,
    tasks: &TaskSet,
    iteration: usize,
) -> Result<BTreeMap<String, String>> {
    let mut m = BTreeMap::new();
    m.insert("format".into(), MODEL_FORMAT.into());
    m.insert("version".into(), CHECKPOINT_VERSION.to_string());
    m.insert("config".into(), serde_json::to_string(config)?);
    m.insert("obs_dim".into(), obs_dim.to_string());
    m.insert("action_dim".into(), action_dim.to_string());
    m.insert("tasks".into(), serde_json::to_string(tasks)?);
    m.insert("iteration".into(), iteration.to_string());
    Ok(m)
}

/// A fresh temporary directory for checkpoint directory `name` of `run` (removed first if an
/// earlier write left it): `(checkpoints dir, temporary dir)`.
fn staging_dir(run: &Path, name: &str) -> Result<(PathBuf, PathBuf)> {
    let dir = checkpoints_dir(run);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp)?;
    }
    std::fs::create_dir_all(&tmp)?;
    Ok((dir, tmp))
}

/// Renames the complete `tmp` to `dir/name`, then names it in the pointer file (`LATEST`,
/// `BEST`) atomically: a reader sees the old checkpoint or the new one, never a partial one.
fn publish(dir: &Path, tmp: &Path, name: &str, pointer: &str) -> Result<PathBuf> {
    let final_dir = dir.join(name);
    if final_dir.exists() {
        std::fs::remove_dir_all(&final_dir)?;
    }
    std::fs::rename(tmp, &final_dir)
        .with_context(|| format!("renaming {} to {}", tmp.display(), final_dir.display()))?;
    write_atomic(&dir.join(pointer), name.as_bytes())?;
    Ok(final_dir)
}

/// Writes checkpoint `data` into `run` and prunes old ones. Returns its directory.
pub fn save(run: &Path, data: &CheckpointData, keep: usize) -> Result<PathBuf> {
    let name = format!("ckpt-{:06}", data.state.iteration);
    let (dir, tmp) = staging_dir(run, &name)?;
    data.save_model(&tmp, data.state.iteration)?;
    let kind = |k: &str| {
        let mut m = BTreeMap::new();
        m.insert("format".to_string(), format!("csp-{k}"));
        m
    };
    data.optim
        .save(&tmp.join("optim.safetensors"), &kind("optim"))?;
    data.replay
        .save(&tmp.join("replay.safetensors"), &kind("replay"))?;
    write_atomic(
        &tmp.join("state.json"),
        serde_json::to_string_pretty(&data.state)?.as_bytes(),
    )?;
    let final_dir = publish(&dir, &tmp, &name, "LATEST")?;
    // Prune: keep the newest `keep` complete checkpoints.
    let mut all: Vec<String> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("ckpt-"))
        .collect();
    all.sort();
    let excess = all.len().saturating_sub(keep.max(1));
    for old in &all[..excess] {
        if *old != name {
            let _ = std::fs::remove_dir_all(dir.join(old));
        }
    }
    Ok(final_dir)
}

/// Writes the selected model: `best-N/` (model and `best.json`) under a temporary name, then
/// `BEST` (atomically), then removes the previous `best-*` directories.
pub fn save_best(run: &Path, data: &CheckpointData, best: &BestModel) -> Result<PathBuf> {
    let name = format!("best-{:06}", best.iteration);
    let (dir, tmp) = staging_dir(run, &name)?;
    data.save_model(&tmp, best.iteration)?;
    write_atomic(
        &tmp.join("best.json"),
        serde_json::to_string_pretty(best)?.as_bytes(),
    )?;
    let final_dir = publish(&dir, &tmp, &name, "BEST")?;
    for e in std::fs::read_dir(&dir)?.filter_map(|e| e.ok()) {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.starts_with("best-") && n != name {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
    Ok(final_dir)
}

/// The newest complete checkpoint of a run directory, if any.
pub fn latest(run: &Path) -> Result<Option<PathBuf>> {
    pointed(run, "LATEST")
}

/// The selected model's directory of a run (`checkpoints/BEST`), if any.
pub fn best(run: &Path) -> Result<Option<PathBuf>> {
    pointed(run, "BEST")
}

/// The checkpoint directory a pointer file (`LATEST`, `BEST`) names.
fn pointed(run: &Path, pointer: &str) -> Result<Option<PathBuf>> {
    let file = checkpoints_dir(run).join(pointer);
    if !file.exists() {
        return Ok(None);
    }
    let name =
        std::fs::read_to_string(&file).with_context(|| format!("reading {}", file.display()))?;
    let dir = checkpoints_dir(run).join(name.trim());
    if !dir.join("model.safetensors").exists() {
        bail!(
            "{} names {}, which has no model.safetensors",
            file.display(),
            dir.display()
        );
    }
    Ok(Some(dir))
}

/// The complete checkpoints of a run in the order `resume` tries them: the one `LATEST` names
/// first, then every other `ckpt-N` directory, newest first. A `LATEST` that is missing,
/// unreadable or names a directory that is gone only loses its place at the front.
pub fn resume_order(run: &Path) -> Result<Vec<PathBuf>> {
    let dir = checkpoints_dir(run);
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .with_context(|| format!("listing {}", dir.display()))?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("ckpt-"))
        .collect();
    names.sort_unstable_by(|a, b| b.cmp(a));
    let latest = std::fs::read_to_string(dir.join("LATEST"))
        .ok()
        .map(|s| s.trim().to_string());
    if let Some(pos) = latest.and_then(|l| names.iter().position(|n| *n == l)) {
        let l = names.remove(pos);
        names.insert(0, l);
    }
    Ok(names.into_iter().map(|n| dir.join(n)).collect())
}

/// Whether `name` is a temporary this module or [`write_atomic`] writes in the checkpoints
/// directory: `.NAME.tmpPID`.
fn is_temporary(name: &str) -> bool {
    name.starts_with('.')
        && name
            .rsplit_once(".tmp")
            .is_some_and(|(_, pid)| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
}

/// Removes the temporaries a killed checkpoint write left in `run`'s checkpoints directory
/// (directories `.ckpt-NNNNNN.tmpPID`, `.best-NNNNNN.tmpPID`, files `.LATEST.tmpPID`). Called
/// before a run writes anything: no other writer of the run may be running, so every one of
/// them is stale. Returns what it removed.
pub fn remove_stale_temporaries(run: &Path) -> Result<Vec<PathBuf>> {
    let dir = checkpoints_dir(run);
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let mut removed = Vec::new();
    for e in std::fs::read_dir(&dir).with_context(|| format!("listing {}", dir.display()))? {
        let path = e?.path();
        let name = path.file_name().unwrap_or_default().to_string_lossy();
        if !is_temporary(&name) {
            continue;
        }
        if path.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        }
        .with_context(|| format!("removing the stale temporary {}", path.display()))?;
        removed.push(path);
    }
    removed.sort();
    Ok(removed)
}

/// Resolves a path given to `CspModel::load` or `evaluate`: a run directory (its selected model,
/// `checkpoints/BEST`, or its latest checkpoint before any evaluation), a checkpoint directory,
/// or a `model.safetensors` file.
pub fn model_file(path: &Path) -> Result<PathBuf> {
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    if !path.is_dir() {
        bail!(
            "{}: no such run directory or checkpoint file",
            path.display()
        );
    }
    if path.join("model.safetensors").is_file() {
        return Ok(path.join("model.safetensors"));
    }
    match best(path)?.map_or_else(|| latest(path), |b| Ok(Some(b)))? {
        Some(dir) => Ok(dir.join("model.safetensors")),
        None => bail!(
            "{}: no checkpoint yet (expected checkpoints/BEST or LATEST; has the run finished its first iteration?)",
            path.display()
        ),
    }
}

/// A model file's tensors and parsed metadata.
#[derive(Debug)]
pub struct ModelFile {
    pub path: PathBuf,
    pub tensors: HostTensors,
    pub config: TrainConfig,
    pub obs_dim: usize,
    pub action_dim: usize,
    pub tasks: TaskSet,
    pub iteration: usize,
}

/// Reads and checks a `model.safetensors`.
pub fn read_model(path: &Path) -> Result<ModelFile> {
    let file = model_file(path)?;
    let (tensors, meta) = HostTensors::load(&file)?;
    let field = |k: &str| -> Result<&String> {
        meta.get(k).with_context(|| {
            format!(
                "{}: metadata field `{k}` is missing (not a csp-train model file?)",
                file.display()
            )
        })
    };
    if field("format")? != MODEL_FORMAT {
        bail!(
            "{}: format is `{}`, expected `{MODEL_FORMAT}`",
            file.display(),
            field("format")?
        );
    }
    let version: u32 = field("version")?.parse().context("bad `version`")?;
    if version != CHECKPOINT_VERSION {
        bail!(
            "{}: checkpoint version {version}, this build reads version {CHECKPOINT_VERSION}",
            file.display()
        );
    }
    let config: TrainConfig = serde_json::from_str(field("config")?)
        .with_context(|| format!("{}: metadata `config`", file.display()))?;
    let tasks: TaskSet = serde_json::from_str(field("tasks")?)
        .with_context(|| format!("{}: metadata `tasks`", file.display()))?;
    Ok(ModelFile {
        obs_dim: field("obs_dim")?.parse().context("bad `obs_dim`")?,
        action_dim: field("action_dim")?.parse().context("bad `action_dim`")?,
        iteration: field("iteration")?.parse().context("bad `iteration`")?,
        path: file,
        tensors,
        config,
        tasks,
    })
}

/// Reads the rest of a checkpoint directory: optimizer state, replay, loop state.
pub fn read_training_state(dir: &Path) -> Result<(HostTensors, HostTensors, RunState)> {
    let (optim, _) = HostTensors::load(&dir.join("optim.safetensors"))?;
    let (replay, _) = HostTensors::load(&dir.join("replay.safetensors"))?;
    let p = dir.join("state.json");
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
    let state: RunState =
        serde_json::from_str(&text).with_context(|| format!("{}", p.display()))?;
    Ok((optim, replay, state))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngCore, SeedableRng};

    #[test]
    fn temporaries_are_told_from_checkpoints() {
        for t in [".ckpt-000012.tmp4242", ".best-000030.tmp7", ".LATEST.tmp12"] {
            assert!(is_temporary(t), "{t}");
        }
        for n in [
            "ckpt-000012",
            "LATEST",
            ".ckpt-000012.tmp",
            ".x.tmpabc",
            "a.tmp12",
        ] {
            assert!(!is_temporary(n), "{n}");
        }
    }

    #[test]
    fn rng_state_round_trips_mid_stream() {
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        for _ in 0..37 {
            rng.next_u32();
        }
        let mut back = RngState::of(&rng).restore().unwrap();
        for _ in 0..10 {
            assert_eq!(rng.next_u64(), back.next_u64());
        }
    }
}
