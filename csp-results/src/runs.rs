//! Finding run directories and reading what they are.
//!
//! The matrix lays runs out as `<root>/<family>/<policy>/seed<S>` (tools/run_matrix.sh), but
//! nothing here depends on the names: a run is any directory holding a `config.toml` (found
//! at most [`MAX_DEPTH`] levels below the root), and its family, actor and seed are read from
//! that file. A run directory given directly is a tree of one run.
//!
//! A run *record* (records.rs) is a run directory without its checkpoints: the table's inputs
//! kept next to the results, so the table can be rebuilt once the run itself is gone. It is
//! read like a run, its checkpoint and iterations coming from its summary.

use crate::summary::{RunSummary, SUMMARY_FILE};
use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use csp_train::config::{PolicyKind, Setting, TrainConfig, family_defaults};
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
    /// A run record: no checkpoints, only the summary made from them (it cannot be evaluated
    /// again).
    pub record: bool,
}

impl Run {
    /// Reads `dir/config.toml` and `dir/checkpoints/LATEST`, or for a record (no
    /// `checkpoints/`, a `summary.json`) the summary's checkpoint.
    pub fn open(dir: &Path) -> Result<Run> {
        let mut config = TrainConfig::load(&dir.join("config.toml"))
            .with_context(|| format!("run {}", dir.display()))?;
        config.setting = setting_of(&config);
        if is_record(dir) {
            let s = RunSummary::load(&dir.join(SUMMARY_FILE))
                .with_context(|| format!("run record {}", dir.display()))?;
            return Ok(Run {
                dir: dir.to_path_buf(),
                config,
                checkpoint: Some(s.checkpoint),
                iteration: s.trained_iterations,
                record: true,
            });
        }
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
            record: false,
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

/// Whether the run directory `dir` is a run record: no `checkpoints/`, a `summary.json`.
pub fn is_record(dir: &Path) -> bool {
    !csp_train::checkpoint::checkpoints_dir(dir).exists() && dir.join(SUMMARY_FILE).is_file()
}

/// `runs` without the records that a run directory among them supersedes (same family,
/// setting, actor and seed: the record would be rewritten from that run), each dropped one
/// named on stderr.
pub fn drop_superseded_records(runs: Vec<Run>) -> Vec<Run> {
    let key = |r: &Run| {
        (
            r.config.env.clone(),
            r.config.setting,
            r.config.policy,
            r.config.seed,
        )
    };
    let live: Vec<(_, PathBuf)> = runs
        .iter()
        .filter(|r| !r.record)
        .map(|r| (key(r), r.dir.clone()))
        .collect();
    runs.into_iter()
        .filter(|r| {
            let by = live.iter().find(|(k, _)| r.record && *k == key(r));
            if let Some((_, dir)) = by {
                eprintln!(
                    "{}: record superseded by the run {}",
                    r.dir.display(),
                    dir.display()
                );
            }
            by.is_none()
        })
        .collect()
}

/// Configuration fields allowed to differ between runs tabulated side by side: the seed, the
/// actor (CSP against PEARL is the comparison) and the device the run happened to use.
pub const VARYING_FIELDS: [&str; 3] = ["seed", "policy", "device"];

/// The fields other than [`VARYING_FIELDS`] in which `a` and `b` differ, as
/// `(field, a's value, b's value)`.
pub fn config_differences(a: &TrainConfig, b: &TrainConfig) -> Vec<(String, String, String)> {
    let fields = |c: &TrainConfig| match serde_json::to_value(c) {
        Ok(serde_json::Value::Object(mut m)) => {
            // `actor_z_grad`'s default follows the actor (on for CSP, off for PEARL's), so
            // runs at their actor's default agree on it.
            if c.actor_z_grad == c.default_actor_z_grad() {
                m.insert("actor_z_grad".into(), "its actor's default".into());
            }
            m
        }
        _ => unreachable!("a TrainConfig serialises to a JSON object"),
    };
    let (a, b) = (fields(a), fields(b));
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    let show =
        |v: Option<&serde_json::Value>| v.map_or_else(|| "(absent)".into(), |v| v.to_string());
    keys.into_iter()
        .filter(|k| !VARYING_FIELDS.contains(&k.as_str()) && a.get(*k) != b.get(*k))
        .map(|k| (k.clone(), show(a.get(k)), show(b.get(k))))
        .collect()
}

/// The setting a configuration is: its label (`setting` in config.toml) when it is that
/// setting's defaults for its family, or else the one setting whose defaults it is, field for
/// field but [`VARYING_FIELDS`]; its label when none is. A run trained as the CPU setting with
/// the flags that add up to `cpu-long` (`--train-steps-per-iteration`, `--kl-weight`) is then
/// tabulated with the `cpu-long` runs, not refused as a CPU-setting run of another
/// configuration.
pub fn setting_of(config: &TrainConfig) -> Setting {
    let is = |s: Setting| {
        family_defaults(&config.env, s).is_ok_and(|mut d| {
            d.setting = config.setting;
            d.policy = config.policy;
            d.actor_z_grad = d.default_actor_z_grad();
            config_differences(config, &d).is_empty()
        })
    };
    if is(config.setting) {
        return config.setting;
    }
    let matching: Vec<Setting> = Setting::value_variants()
        .iter()
        .copied()
        .filter(|&s| is(s))
        .collect();
    match matching[..] {
        [s] => s,
        _ => config.setting,
    }
}

/// Runs of one family and setting are averaged over seeds and CSP is compared with PEARL
/// among them, so their configurations must agree but for [`VARYING_FIELDS`]; the error names
/// the first pair of runs that does not and the fields they differ in.
pub fn check_comparable(runs: &[(PathBuf, TrainConfig)]) -> Result<()> {
    for (i, (a_dir, a)) in runs.iter().enumerate() {
        let same_group =
            |(_, b): &&(PathBuf, TrainConfig)| (&b.env, b.setting) == (&a.env, a.setting);
        let Some((b_dir, b)) = runs[i + 1..].iter().find(same_group) else {
            continue;
        };
        let diff = config_differences(a, b);
        if !diff.is_empty() {
            let list: Vec<String> = diff
                .iter()
                .map(|(k, x, y)| format!("`{k}` ({x} against {y})"))
                .collect();
            bail!(
                "{} and {} (both {}, {} setting) differ in {}: the table would average or compare \
                 them as one setting; keep runs of another configuration in another RUNS directory",
                a_dir.display(),
                b_dir.display(),
                a.env,
                a.setting.name(),
                list.join(", ")
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use csp_train::config::Setting;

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

    #[test]
    fn a_run_supersedes_its_record_and_nothing_else() {
        let config = |seed| {
            let mut c =
                csp_train::config::family_defaults("cartpole-fl-ood", Setting::Cpu).unwrap();
            c.seed = seed;
            c
        };
        let run = |dir: &str, seed, record| Run {
            dir: PathBuf::from(dir),
            config: config(seed),
            checkpoint: Some("ckpt-000060".into()),
            iteration: 60,
            record,
        };
        let kept = drop_superseded_records(vec![
            run("results/runs/s0", 0, true),
            run("results/runs/s1", 1, true),
            run("runs/new/s0", 0, false),
            run("runs/new/s2", 2, false),
        ]);
        let dirs: Vec<&Path> = kept.iter().map(|r| r.dir.as_path()).collect();
        assert_eq!(
            dirs,
            ["results/runs/s1", "runs/new/s0", "runs/new/s2"].map(Path::new)
        );
    }

    #[test]
    fn a_configuration_is_the_setting_whose_defaults_it_is() {
        use csp_train::config::{CPU_LONG_KL_WEIGHT, CPU_LONG_STEPS_FACTOR};
        for policy in [PolicyKind::Symbolic, PolicyKind::Mlp] {
            let mut cpu = family_defaults("lunarlander-params", Setting::Cpu).unwrap();
            (cpu.seed, cpu.policy) = (4, policy);
            cpu.actor_z_grad = cpu.default_actor_z_grad();
            assert_eq!(setting_of(&cpu), Setting::Cpu);
            // The CPU setting with the flags that add up to cpu-long, still labelled cpu.
            let mut long = cpu.clone();
            long.train_steps_per_iteration *= CPU_LONG_STEPS_FACTOR;
            long.kl_weight = CPU_LONG_KL_WEIGHT;
            assert_eq!(setting_of(&long), Setting::CpuLong, "{policy:?}");
            // Half the way there is neither: the label stays, for check_comparable to refuse.
            let mut half = cpu.clone();
            half.kl_weight = CPU_LONG_KL_WEIGHT;
            assert_eq!(setting_of(&half), Setting::Cpu);
            // A run of cpu-long as labelled stays cpu-long, and so does the paper setting.
            let mut labelled = long.clone();
            labelled.setting = Setting::CpuLong;
            assert_eq!(setting_of(&labelled), Setting::CpuLong);
        }
        let paper = family_defaults("hopper-params", Setting::Paper).unwrap();
        assert_eq!(setting_of(&paper), Setting::Paper);
    }

    #[test]
    fn runs_tabulated_together_must_share_their_configuration() {
        let base = csp_train::config::family_defaults("cartpole-fl-ood", Setting::Cpu).unwrap();
        let mut pearl = base.clone();
        (pearl.seed, pearl.policy) = (3, PolicyKind::Mlp);
        // Each actor at its own default of `actor_z_grad` (CSP's on, PEARL's off) agrees...
        pearl.actor_z_grad = pearl.default_actor_z_grad();
        assert!(base.actor_z_grad && !pearl.actor_z_grad);
        assert!(config_differences(&base, &pearl).is_empty());
        // ... a CSP run off its default does not.
        let mut detached = base.clone();
        detached.actor_z_grad = false;
        let diff = config_differences(&base, &detached);
        assert_eq!(
            diff,
            [(
                "actor_z_grad".to_string(),
                "\"its actor's default\"".to_string(),
                "false".to_string()
            )]
        );
        let mut capped = base.clone();
        capped.log_prob_jacobian_eps = 1e-6;
        capped.batch_size = 64;
        let diff = config_differences(&base, &capped);
        let fields: Vec<&str> = diff.iter().map(|d| d.0.as_str()).collect();
        assert_eq!(fields, ["batch_size", "log_prob_jacobian_eps"]);
        assert_eq!((diff[0].1.as_str(), diff[0].2.as_str()), ("128", "64"));

        // Another family or setting is another group: no conflict.
        let lunar = csp_train::config::family_defaults("lunarlander-params", Setting::Cpu).unwrap();
        let paper = csp_train::config::family_defaults("cartpole-fl-ood", Setting::Paper).unwrap();
        let dir = |s: &str| PathBuf::from(s);
        let ok = [
            (dir("cp/s0"), base.clone()),
            (dir("lunar/s0"), lunar),
            (dir("cp/paper"), paper),
            (dir("cp/mlp3"), pearl),
        ];
        check_comparable(&ok).unwrap();
        let mut bad = ok.to_vec();
        bad.push((dir("cp/capped"), capped));
        let err = check_comparable(&bad).unwrap_err().to_string();
        assert!(
            err.contains("cp/mlp3") && err.contains("cp/capped"),
            "{err}"
        );
        assert!(err.contains("`batch_size` (128 against 64)"), "{err}");
        assert!(err.contains("log_prob_jacobian_eps"), "{err}");
    }
}
