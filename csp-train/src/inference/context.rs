//! Context files (`ctx.json`): the transitions of one task from which `csp-export` infers z.
//!
//! `csp-train collect-context` writes one by running the evaluation protocol's prior
//! trajectories in a task (the deployed policy with z from the prior, resampled per
//! trajectory) and keeping every transition. A file may instead (or also) carry `z` itself,
//! which then wins. Loading validates sizes against the family and names the offending field,
//! e.g. `transitions[12].obs: expected 4 values, got 5`; JSON that is not JSON the way Python's
//! `json.dump` writes non-finite floats (`NaN`, `Infinity`) gets the field and the cause too
//! (see [`crate::inference::context::parse_error`]).
//!
//! Which model a context belongs to: `run` is the run's absolute path, `run_relative` the same
//! run seen from the context file's directory (for a tree moved as a whole), and `model_sha256`
//! the digest of the model file the run resolved to when the context was collected, so that a
//! reader can tell whether what it finds there is still that model ([`ContextFile::name_model`]).
//! Files written before these fields existed hold `run` as given on the command line and load as
//! they are.

use crate::inference::model::CspModel;
use crate::rollout::evaluate::prior_context;
use crate::support::digest::file_sha256;
use crate::support::fsutil::write_atomic;
use crate::transition::{Transition, check_transitions};
use anyhow::{Context, Result, bail};
use csp_envs::Task;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::{Component, Path, PathBuf};

/// `format` of context files.
pub const CONTEXT_FORMAT: &str = "csp-context";
/// The version this build writes and reads.
pub const CONTEXT_VERSION: u32 = 1;

/// A context file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContextFile {
    pub format: String,
    pub version: u32,
    /// The run (directory, checkpoint or model file) it came from: absolute when written by
    /// [`ContextFile::name_model`]; older files hold it as given on the command line.
    pub run: String,
    /// The same run relative to the context file's directory, when there is such a path.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run_relative: Option<String>,
    /// SHA-256 (hex) of the model file `run` resolved to when the context was collected.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_sha256: Option<String>,
    /// Registry name of the family.
    pub family: String,
    /// The task's parameters (metadata).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<Task>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
    #[serde(default)]
    pub transitions: Vec<Transition>,
    /// z itself; wins over the transitions when present.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z: Option<Vec<f32>>,
}

impl ContextFile {
    /// Checks the header, and that the transitions (or z) fit `obs_dim`/`action_dim`
    /// (`latent_dim`: the length z must have, when known).
    pub fn validate(
        &self,
        obs_dim: usize,
        action_dim: usize,
        latent_dim: Option<usize>,
    ) -> Result<()> {
        if self.format != CONTEXT_FORMAT {
            bail!(
                "format: expected \"{CONTEXT_FORMAT}\", got \"{}\"",
                self.format
            );
        }
        if self.version != CONTEXT_VERSION {
            bail!(
                "version: this build reads version {CONTEXT_VERSION}, got {}",
                self.version
            );
        }
        if self.transitions.is_empty() && self.z.is_none() {
            bail!("transitions: empty, and no z given: nothing to infer the task from");
        }
        check_transitions(&self.transitions, obs_dim, action_dim, "transitions")?;
        if let Some(z) = &self.z {
            if z.is_empty() {
                bail!("z: empty");
            }
            if let Some(l) = latent_dim
                && z.len() != l
            {
                bail!("z: expected {l} values, got {}", z.len());
            }
            if let Some(k) = z.iter().position(|x| !x.is_finite()) {
                bail!("z[{k}]: not a finite number ({})", z[k]);
            }
        }
        Ok(())
    }

    /// Names the model of this context so that it is found again from any working directory:
    /// `run` (a run directory, checkpoint directory or model file) made absolute, the path from
    /// `ctx_path`'s directory to it, and the digest of the model file it resolves to now.
    pub fn name_model(&mut self, run: &Path, ctx_path: &Path) -> Result<()> {
        let file = crate::checkpoint::model_file(run)?;
        let run =
            std::fs::canonicalize(run).with_context(|| format!("resolving {}", run.display()))?;
        let ctx_dir = match ctx_path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let ctx_dir = std::fs::canonicalize(&ctx_dir)
            .or_else(|_| std::path::absolute(&ctx_dir))
            .with_context(|| format!("resolving {}", ctx_dir.display()))?;
        self.run = run.display().to_string();
        self.run_relative = relative_path(&run, &ctx_dir).map(|p| p.display().to_string());
        self.model_sha256 = Some(file_sha256(&file)?);
        Ok(())
    }

    /// Reads and validates a context file against its family's sizes.
    pub fn load(path: &Path) -> Result<ContextFile> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let f: ContextFile =
            parse(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let spec = csp_envs::family(&f.family)
            .map_err(|e| anyhow::anyhow!("{}: family: {e}", path.display()))?
            .spec();
        f.validate(spec.obs_dim, spec.action_dim, None)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        Ok(f)
    }

    /// Writes the file atomically (pretty JSON).
    pub fn save(&self, path: &Path) -> Result<()> {
        write_atomic(path, serde_json::to_string_pretty(self)?.as_bytes())
    }
}

/// `target` as a path from `base` (both absolute and free of `..`), or `None` when there is no
/// such path (different roots).
fn relative_path(target: &Path, base: &Path) -> Option<PathBuf> {
    let t: Vec<Component> = target.components().collect();
    let b: Vec<Component> = base.components().collect();
    if t.first() != b.first() || t.iter().chain(&b).any(|c| *c == Component::ParentDir) {
        return None;
    }
    let common = t.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &t[common..] {
        out.push(c);
    }
    Some(if out.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        out
    })
}

/// Parses a context file's JSON, with the errors a person can act on: a top level that is not
/// an object says so (serde would read an array as the struct's fields in order, and complain
/// about its first element's type), and `NaN`/`Infinity` name their field.
fn parse(text: &str) -> Result<ContextFile> {
    let top = text.trim_start_matches(['\u{feff}', ' ', '\t', '\n', '\r']);
    let found = match top.as_bytes().first() {
        None => Some("nothing (the file is empty)"),
        Some(b'{') => None,
        Some(b'[') => Some("an array"),
        Some(b'"') => Some("a string"),
        Some(b't' | b'f') => Some("a boolean"),
        Some(b'n') => Some("null"),
        Some(b'-' | b'0'..=b'9') => Some("a number"),
        Some(_) => None,
    };
    if let Some(found) = found {
        bail!(
            "expected a JSON object ({{\"format\": \"{CONTEXT_FORMAT}\", ...}}) at the top level, got {found}"
        );
    }
    serde_json::from_str(text).map_err(|e| parse_error(text, &e))
}

/// The error for JSON that does not parse: serde_json's, or, when it stopped at `NaN`,
/// `Infinity` or `-Infinity` (what Python's `json.dump` writes for non-finite floats, which JSON
/// does not have), the field and the cause.
pub fn parse_error(text: &str, e: &serde_json::Error) -> anyhow::Error {
    let (line, column) = (e.line(), e.column());
    let line_start = text
        .split_inclusive('\n')
        .take(line.saturating_sub(1))
        .map(str::len)
        .sum::<usize>();
    let line_text = &text[line_start.min(text.len())..];
    // serde_json's column counts bytes up to and including the offending one (or the byte
    // before it, for a number that stops short): look at both.
    let at = line_start
        + line_text
            .char_indices()
            .nth(column.saturating_sub(1))
            .map_or(line_text.len(), |(i, _)| i);
    let token = [at.saturating_sub(1), at].into_iter().find_map(|i| {
        let rest = text.get(i..)?;
        ["-Infinity", "Infinity", "NaN"]
            .into_iter()
            .find(|t| rest.starts_with(t))
            .map(|t| (i, t))
    });
    let Some((i, token)) = token else {
        return anyhow::anyhow!("{e}");
    };
    // `-Infinity` is reported at its `I`.
    let (i, token) = if token == "Infinity" && i > 0 && text.as_bytes()[i - 1] == b'-' {
        (i - 1, "-Infinity")
    } else {
        (i, token)
    };
    let field = json_path_at(&text[..i]);
    anyhow::anyhow!(
        "{field}: {token} is not valid JSON (line {line}, column {column}); Python's json.dump \
         writes it for a non-finite float, and a context's values must be finite numbers"
    )
}

/// The JSON path (`transitions[12].obs[3]`) of the value that starts right after `prefix`, a
/// prefix of a JSON document that parsed up to there.
fn json_path_at(prefix: &str) -> String {
    enum Level {
        Object(Option<String>),
        Array(usize),
    }
    let mut stack: Vec<Level> = Vec::new();
    let mut chars = prefix.char_indices();
    while let Some((start, c)) = chars.next() {
        match c {
            '{' => stack.push(Level::Object(None)),
            '[' => stack.push(Level::Array(0)),
            '}' | ']' => {
                stack.pop();
            }
            ',' => match stack.last_mut() {
                Some(Level::Array(i)) => *i += 1,
                Some(Level::Object(k)) => *k = None,
                None => {}
            },
            '"' => {
                let mut end = prefix.len();
                let mut escaped = false;
                for (j, d) in chars.by_ref() {
                    if escaped {
                        escaped = false;
                    } else if d == '\\' {
                        escaped = true;
                    } else if d == '"' {
                        end = j;
                        break;
                    }
                }
                if let Some(Level::Object(k @ None)) = stack.last_mut() {
                    let raw = &prefix[start..=end.min(prefix.len() - 1)];
                    *k = Some(serde_json::from_str(raw).unwrap_or_else(|_| raw.to_string()));
                }
            }
            _ => {}
        }
    }
    let mut path = String::new();
    for level in &stack {
        match level {
            Level::Object(Some(k)) => {
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(k);
            }
            Level::Object(None) => {}
            Level::Array(i) => path.push_str(&format!("[{i}]")),
        }
    }
    if path.is_empty() {
        path.push_str("the top level");
    }
    path
}

/// The evaluation protocol's prior trajectories in `task` (deployed policy, z from the prior
/// resampled per trajectory, as many trajectories as the run's `eval_prior_trajectories`),
/// accumulated as a context. RNG streams come from `seed`. In single-task mode the context is
/// one trajectory of the deployed policy (the model ignores it).
pub fn collect_context(model: &CspModel, task: &Task, seed: u64) -> Result<ContextFile> {
    collect_longer_context(model, task, seed, model.config().eval_prior_trajectories)
}

/// [`collect_context`] with `n_prior` prior trajectories instead of the protocol's number: a
/// longer context, from which a contextual model infers a z closer to the task's own
/// (`csp-train evaluate --prior-trajectories` measures what that is worth). At least one.
pub fn collect_longer_context(
    model: &CspModel,
    task: &Task,
    seed: u64,
    n_prior: usize,
) -> Result<ContextFile> {
    let fam = csp_envs::family(model.family())?;
    let mut env = fam.make_env()?;
    env.set_task(task)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n_prior = n_prior.max(1);
    let transitions = if model.is_single_task() {
        let policy = model
            .policy()
            .host_actor(None)?
            .policy(crate::nets::host::ActMode::Deterministic, &mut rng);
        let mut out = Vec::new();
        crate::rollout::collect::rollout(
            env.as_mut(),
            &policy,
            rand::RngCore::next_u64(&mut rng),
            &mut rng,
            |s| {
                out.push(Transition {
                    obs: s.obs.to_vec(),
                    action: s.action.to_vec(),
                    reward: s.reward,
                    next_obs: s.next_obs.to_vec(),
                    terminated: s.terminated,
                })
            },
        );
        out
    } else {
        prior_context(model.policy(), env.as_mut(), n_prior, &mut rng)?.0
    };
    Ok(ContextFile {
        format: CONTEXT_FORMAT.into(),
        version: CONTEXT_VERSION,
        run: model.source().display().to_string(),
        run_relative: None,
        model_sha256: None,
        family: model.family().to_string(),
        task: Some(task.clone()),
        label: None,
        transitions,
        // With the oracle context z is the task's own point, not inferred from transitions.
        z: model.policy().oracle_z(task)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn collected_context_validates_and_round_trips() {
        let m = CspModel::new_untrained("cartpole-fl-ood", 0, &Device::Cpu).unwrap();
        let task = m.test_tasks()[3].clone();
        let ctx = collect_context(&m, &task, 7).unwrap();
        assert!(!ctx.transitions.is_empty());
        assert_eq!(
            ctx,
            collect_context(&m, &task, 7).unwrap(),
            "same seed, same context"
        );
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("ctx.json");
        ctx.save(&p).unwrap();
        assert_eq!(ContextFile::load(&p).unwrap(), ctx);
        let z = m.posterior_mean(&ctx.transitions).unwrap();
        assert_eq!(z.len(), 5);
    }

    #[test]
    fn a_longer_context_extends_the_protocols_with_more_trajectories() {
        let m = CspModel::new_untrained("cartpole-fl-ood", 0, &Device::Cpu).unwrap();
        let task = m.test_tasks()[3].clone();
        let short = collect_context(&m, &task, 7).unwrap();
        let same = collect_longer_context(&m, &task, 7, m.config().eval_prior_trajectories);
        assert_eq!(same.unwrap(), short, "the protocol's number is the default");
        let long = collect_longer_context(&m, &task, 7, 6).unwrap();
        assert!(long.transitions.len() > short.transitions.len());
        assert_eq!(
            long.transitions[..short.transitions.len()],
            short.transitions[..],
            "the same first trajectories, then more"
        );
    }

    #[test]
    fn non_json_numbers_and_a_top_level_that_is_not_an_object_are_named() {
        let m = CspModel::new_untrained("cartpole-fl-ood", 0, &Device::Cpu).unwrap();
        let ctx = collect_context(&m, &m.test_tasks()[0], 7).unwrap();
        // As Python's json.dump writes the file (one line), with a non-finite value in it.
        let text = serde_json::to_string(&ctx).unwrap();
        let reward = text.find("\"reward\":").unwrap() + "\"reward\":".len();
        let end = reward + text[reward..].find(',').unwrap();
        for token in ["NaN", "Infinity", "-Infinity"] {
            let bad = format!("{}{token}{}", &text[..reward], &text[end..]);
            let err = parse(&bad).unwrap_err().to_string();
            assert!(
                err.starts_with(&format!(
                    "transitions[0].reward: {token} is not valid JSON (line 1, column "
                )),
                "{err}"
            );
            assert!(err.contains("json.dump"), "{err}");
        }
        let pretty = serde_json::to_string_pretty(&ctx).unwrap();
        let bad = pretty.replacen("\"z\": [", "\"z\": [\n    0.5,\n    NaN,", 1);
        let bad = if bad == pretty {
            pretty.replacen(
                "\"transitions\": [",
                "\"z\": [1, NaN],\n  \"transitions\": [",
                1,
            )
        } else {
            bad
        };
        let err = parse(&bad).unwrap_err().to_string();
        assert!(
            err.starts_with("z[1]: NaN is not valid JSON (line "),
            "{err}"
        );
        let obs = pretty.replacen("\"obs\": [\n        ", "\"obs\": [\n        NaN, ", 3);
        let err = parse(&obs).unwrap_err().to_string();
        assert!(err.starts_with("transitions[0].obs[0]: NaN"), "{err}");
        // Other syntax errors keep serde_json's message.
        let err = parse("{\"format\": }").unwrap_err().to_string();
        assert!(err.contains("expected value at line 1 column 12"), "{err}");
        for (text, found) in [
            ("[1, 2]", "an array"),
            ("  \"ctx\"", "a string"),
            ("3", "a number"),
            ("", "nothing"),
        ] {
            let err = parse(text).unwrap_err().to_string();
            assert!(
                err.starts_with("expected a JSON object") && err.contains(found),
                "{text}: {err}"
            );
        }
    }

    #[test]
    fn files_without_the_model_fields_still_load_and_name_model_fills_them() {
        let old = r#"{"format": "csp-context", "version": 1, "run": "runs/cp",
            "family": "cartpole-fl-ood", "z": [0, 0, 0, 0, 0]}"#;
        let f = parse(old).unwrap();
        assert_eq!(
            (f.run.as_str(), &f.run_relative, &f.model_sha256),
            ("runs/cp", &None, &None)
        );

        let dir = tempfile::tempdir().unwrap();
        let root = std::fs::canonicalize(dir.path()).unwrap();
        let run = root.join("runs/cp");
        std::fs::create_dir_all(&run).unwrap();
        std::fs::write(run.join("model.safetensors"), b"model bytes").unwrap();
        let mut f = f;
        f.name_model(&run, &root.join("out/ctx.json")).unwrap();
        assert_eq!(f.run, run.display().to_string());
        assert_eq!(f.run_relative.as_deref(), Some("../runs/cp"));
        assert_eq!(
            f.model_sha256.as_deref(),
            Some(crate::support::digest::sha256_hex(b"model bytes").as_str())
        );
        assert_eq!(
            relative_path(&root.join("a/b"), &root.join("a/b")),
            Some(PathBuf::from("."))
        );
        assert_eq!(
            relative_path(&root.join("a"), &root.join("c/d")),
            Some(PathBuf::from("../../a"))
        );
    }

    #[test]
    fn errors_name_the_field_and_index() {
        let t = Transition {
            obs: vec![0.0; 4],
            action: vec![0.0],
            reward: 1.0,
            next_obs: vec![0.0; 4],
            terminated: false,
        };
        let mut bad = t.clone();
        bad.obs.push(1.0);
        let mut f = ContextFile {
            format: CONTEXT_FORMAT.into(),
            version: 1,
            run: "runs/cp".into(),
            run_relative: None,
            model_sha256: None,
            family: "cartpole-fl-ood".into(),
            task: None,
            label: None,
            transitions: vec![t.clone(); 12],
            z: None,
        };
        f.transitions.push(bad);
        let err = f.validate(4, 1, None).unwrap_err().to_string();
        assert_eq!(err, "transitions[12].obs: expected 4 values, got 5");
        f.transitions.clear();
        assert!(
            f.validate(4, 1, None)
                .unwrap_err()
                .to_string()
                .contains("nothing to infer")
        );
        f.z = Some(vec![0.0, f32::NAN]);
        assert!(
            f.validate(4, 1, None)
                .unwrap_err()
                .to_string()
                .contains("z[1]")
        );
        f.z = Some(vec![0.0; 3]);
        assert!(
            f.validate(4, 1, Some(5))
                .unwrap_err()
                .to_string()
                .contains("expected 5")
        );
    }
}
