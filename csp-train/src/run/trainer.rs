//! The training loop: Algorithm 1 with PEARL's data schedule (docs/method.md, "Data schedule").
//!
//! ```text
//! iteration 0 only: collect `initial_steps` per train task, z from the prior
//! every iteration t:
//!     tau, l_target <- schedule(t)
//!     repeat tasks_per_iteration: pick a train task, clear its encoder buffer,
//!         collect prior_steps (z ~ prior; RL + encoder buffers),
//!         collect posterior_steps (z ~ posterior of its encoder buffer; RL buffer only)
//!     repeat train_steps_per_iteration: sample a meta-batch of tasks, one gradient step
//!     evaluate (train and test tasks, the deployed policy), write metrics, plots, checkpoint
//! ```
//!
//! Reproducibility: four RNG streams derived from the run seed (initial weights, collection,
//! sampling of tasks/replay/context, training noise), plus one per evaluation. Their positions
//! are checkpointed with everything else, so a resumed run continues exactly as if it had not
//! stopped. Single-task mode is the same loop with one task and no encoder.

use crate::checkpoint::{self, BestModel, CheckpointData, RngState, RunState};
use crate::config::{TrainConfig, family_defaults};
use crate::nets::noise::Noise;
use crate::nets::params::HostTensors;
use crate::rollout::collect::{Collected, TaskBuffers, ZSource, collect, context_rows};
use crate::rollout::evaluate::{EvalSummary, Protocol, evaluate_tasks};
use crate::run::metrics::{Metrics, Row};
use crate::sac::learner::Learner;
use crate::sac::schedule;
use crate::sac::step::{StepBatch, StepParams, StepStats};
use anyhow::{Context, Result, bail};
use candle_core::Device;
use csp_envs::{Env, EnvSpec, Task, TaskFamily, TaskSet};
use indicatif::{ProgressBar, ProgressStyle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// RNG stream ids (`ChaCha8Rng::set_stream`) under the run seed.
const STREAM_INIT: u64 = 0;
const STREAM_COLLECT: u64 = 1;
const STREAM_SAMPLE: u64 = 2;
const STREAM_NOISE: u64 = 3;
/// Evaluation of iteration `t` uses stream `STREAM_EVAL + 2t` (train tasks) and `+ 1` (test).
const STREAM_EVAL: u64 = 1000;
/// The context columns of iteration `t` (z of the train tasks) use stream `STREAM_CONTEXT + t`.
const STREAM_CONTEXT: u64 = 100_000;
/// Contexts drawn per train task for the context columns of `metrics.csv`.
const CONTEXT_DRAWS: usize = 4;

fn stream(seed: u64, id: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(id);
    r
}

/// The compute device named by `--device`.
pub fn device(name: &str) -> Result<Device> {
    match name {
        "cpu" => Ok(Device::Cpu),
        "cuda" => {
            Device::new_cuda(0).context("opening CUDA device 0 (built with the `cuda` feature?)")
        }
        s if s.starts_with("cuda:") => {
            let n: usize = s[5..]
                .parse()
                .with_context(|| format!("device `{s}`: expected cuda:N"))?;
            Device::new_cuda(n).with_context(|| {
                format!("opening CUDA device {n} (built with the `cuda` feature?)")
            })
        }
        s => bail!("unknown device `{s}`: expected cpu, cuda or cuda:N"),
    }
}

/// The task set of a run: the family's sampled sets, or the one task of single-task mode.
pub fn task_set(cfg: &TrainConfig, family: &dyn TaskFamily) -> Result<TaskSet> {
    if !cfg.single_task {
        return Ok(family.sample_tasks(cfg.seed));
    }
    let task = match cfg.task_override()? {
        Some(t) => t,
        None => default_single_task(family, cfg.seed)?,
    };
    Ok(TaskSet {
        train: vec![task.clone()],
        test: vec![task],
    })
}

/// Single-task mode's default: the family's standard task (Gym's cart-pole, Gym's lunar
/// gravity -10) or, for the MuJoCo families, the first train task of the seed.
pub fn default_single_task(family: &dyn TaskFamily, seed: u64) -> Result<Task> {
    let json = match family.name() {
        "cartpole-fl-ood" => r#"{"force_mag": 10.0, "length": 0.5}"#,
        "lunarlander-params" => r#"{"gravity": -10.0}"#,
        _ => return Ok(family.sample_tasks(seed).train[0].clone()),
    };
    Ok(serde_json::from_str(json)?)
}

/// What a finished (or stopped) run reports.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSummary {
    pub iterations: usize,
    pub env_steps: u64,
    pub grad_steps: u64,
    pub wall_s: f64,
    pub last_test_return: Option<f64>,
    pub last_train_return: Option<f64>,
    /// The selected model (`checkpoints/BEST`): best deployed return on the train tasks.
    pub best: Option<BestModel>,
}

/// A training run bound to its directory.
pub struct Trainer {
    pub cfg: TrainConfig,
    run_dir: PathBuf,
    family: Box<dyn TaskFamily>,
    spec: EnvSpec,
    tasks: TaskSet,
    env: Box<dyn Env>,
    pub learner: Learner,
    buffers: TaskBuffers,
    rng_collect: ChaCha8Rng,
    rng_sample: ChaCha8Rng,
    rng_noise: ChaCha8Rng,
    state: RunState,
    metrics: Metrics,
    device: Device,
    /// The train tasks' parameter space (`None` with a single task).
    task_space: Option<crate::task_space::TaskSpace>,
    /// Show a progress bar (when stderr is a terminal).
    pub progress: bool,
    /// Print one line per iteration.
    pub verbose: bool,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("run_dir", &self.run_dir)
            .field("iteration", &self.state.iteration)
            .finish_non_exhaustive()
    }
}

/// Deletes what a killed checkpoint write left behind (see
/// [`checkpoint::remove_stale_temporaries`]), saying so on stderr.
fn remove_stale_temporaries(run_dir: &Path) -> Result<()> {
    for p in checkpoint::remove_stale_temporaries(run_dir)? {
        eprintln!(
            "csp-train: removed {}, left by an interrupted checkpoint write",
            p.display()
        );
    }
    Ok(())
}

impl Trainer {
    /// A new run in `run_dir` (created). Refuses a directory that already holds a run.
    pub fn create(cfg: TrainConfig, run_dir: &Path) -> Result<Self> {
        cfg.validate()?;
        if run_dir.join("config.toml").exists() {
            bail!(
                "{} already holds a run; continue it with `csp-train resume --run {}` or choose another --out",
                run_dir.display(),
                run_dir.display()
            );
        }
        let family = csp_envs::family(&cfg.env)?;
        Self::create_with_family(cfg, run_dir, family)
    }

    /// A new run on a family that is not in the registry (tests, experiments). `cfg.env`
    /// should name it; `resume` of such a run needs the registry, so it is not supported.
    pub fn create_with_family(
        cfg: TrainConfig,
        run_dir: &Path,
        family: Box<dyn TaskFamily>,
    ) -> Result<Self> {
        cfg.validate()?;
        std::fs::create_dir_all(run_dir)
            .with_context(|| format!("creating {}", run_dir.display()))?;
        remove_stale_temporaries(run_dir)?;
        crate::support::fsutil::write_atomic(
            &run_dir.join("config.toml"),
            cfg.to_toml()?.as_bytes(),
        )?;
        Self::build(cfg, run_dir, family)
    }

    fn build(cfg: TrainConfig, run_dir: &Path, family: Box<dyn TaskFamily>) -> Result<Self> {
        let device = device(&cfg.device)?;
        let spec = family.spec();
        let tasks = task_set(&cfg, family.as_ref())?;
        let task_space = crate::task_space::TaskSpace::fit(&tasks.train).ok();
        let env = family.make_env()?;
        let mut rng_init = stream(cfg.seed, STREAM_INIT);
        let learner = Learner::new(&cfg, &spec, &tasks, &device, &mut rng_init)?;
        let buffers = TaskBuffers::new(
            tasks.train.len(),
            spec.obs_dim,
            spec.action_dim,
            cfg.replay_capacity,
        );
        Ok(Self {
            rng_collect: stream(cfg.seed, STREAM_COLLECT),
            rng_sample: stream(cfg.seed, STREAM_SAMPLE),
            rng_noise: stream(cfg.seed, STREAM_NOISE),
            state: RunState {
                iteration: 0,
                env_steps: 0,
                grad_steps: 0,
                wall_s: 0.0,
                rngs: BTreeMap::new(),
                adam_steps: BTreeMap::new(),
                best: None,
            },
            metrics: Metrics::default(),
            run_dir: run_dir.to_path_buf(),
            cfg,
            family,
            spec,
            tasks,
            env,
            learner,
            buffers,
            device,
            task_space,
            progress: true,
            verbose: true,
        })
    }

    /// Reopens a run at its newest intact checkpoint. `overrides` may change fields that do not
    /// affect shapes (e.g. `iterations` to extend a run); anything else is refused.
    ///
    /// A checkpoint that does not read back whole (a truncated or damaged file, a tensor
    /// digest that does not match) is skipped with a warning on stderr, and the next older one
    /// is tried: a run killed or corrupted at its newest checkpoint loses the iterations since
    /// the one before, not the run. When none is intact the error names each one's fault.
    pub fn resume(run_dir: &Path, overrides: &crate::config::ConfigOverrides) -> Result<Self> {
        let cfg_path = run_dir.join("config.toml");
        let saved = TrainConfig::load(&cfg_path)?;
        let mut cfg = saved.clone();
        overrides.apply(&mut cfg);
        cfg.validate()?;
        check_resumable(&saved, &cfg)?;
        if cfg != saved {
            crate::support::fsutil::write_atomic(&cfg_path, cfg.to_toml()?.as_bytes())?;
        }
        remove_stale_temporaries(run_dir)?;
        let candidates = checkpoint::resume_order(run_dir)?;
        if candidates.is_empty() {
            // Killed before the first checkpoint: start over, nothing was kept.
            return Self::build(cfg.clone(), run_dir, csp_envs::family(&cfg.env)?);
        }
        let mut faults = Vec::new();
        for dir in &candidates {
            // A fresh trainer per attempt: a failed restore may have loaded part of its state.
            let mut t = Self::build(cfg.clone(), run_dir, csp_envs::family(&cfg.env)?)?;
            match t.restore(dir) {
                Ok(()) => {
                    if !faults.is_empty() {
                        eprintln!(
                            "csp-train: warning: resuming from {} (iteration {}) instead",
                            dir.display(),
                            t.state.iteration
                        );
                    }
                    return Ok(t);
                }
                Err(e) => {
                    eprintln!(
                        "csp-train: warning: checkpoint {} cannot be resumed from: {e:#}",
                        dir.display()
                    );
                    faults.push(format!("{}: {e:#}", dir.display()));
                }
            }
        }
        bail!(
            "{}: no checkpoint can be resumed from: {}",
            run_dir.display(),
            faults.join("; ")
        )
    }

    /// Loads checkpoint `dir` (model, optimizer state, replay, loop state, the metrics up to
    /// its iteration) into this freshly built trainer.
    fn restore(&mut self, dir: &Path) -> Result<()> {
        let t = self;
        let run_dir = t.run_dir.clone();
        let model_path = dir.join("model.safetensors");
        if !model_path.is_file() {
            bail!("{} is missing", model_path.display());
        }
        let model = checkpoint::read_model(&model_path)?;
        let origin = model.path.display().to_string();
        t.learner.ps.load_prefix(&model.tensors, "", &origin)?;
        let (optim, replay, state) = checkpoint::read_training_state(dir)?;
        for opt in t.learner.optimizers_mut() {
            let name = opt_name(opt);
            let step = *state.adam_steps.get(&name).with_context(|| {
                format!("{}: no step count for optimizer `{name}`", dir.display())
            })?;
            opt.load_state(&optim, step, &origin)?;
        }
        let n = t.buffers.rl.len();
        for i in 0..n {
            t.buffers.rl[i].load_from(&format!("rl.{i}"), &replay, &origin)?;
            t.buffers.enc[i].load_from(&format!("enc.{i}"), &replay, &origin)?;
        }
        let rng = |k: &str| -> Result<ChaCha8Rng> {
            state
                .rngs
                .get(k)
                .with_context(|| format!("{}: no state for RNG stream `{k}`", dir.display()))?
                .restore()
        };
        t.rng_collect = rng("collect")?;
        t.rng_sample = rng("sample")?;
        t.rng_noise = rng("noise")?;
        let metrics_path = run_dir.join("metrics.csv");
        if metrics_path.exists() {
            let mut m = Metrics::load(&metrics_path)?;
            m.rows.retain(|r| {
                r.get("iteration")
                    .is_some_and(|i| (i as usize) < state.iteration)
            });
            t.metrics = m;
        }
        t.state = state;
        Ok(())
    }

    pub fn run_dir(&self) -> &Path {
        &self.run_dir
    }

    pub fn iteration(&self) -> usize {
        self.state.iteration
    }

    pub fn metrics(&self) -> &Metrics {
        &self.metrics
    }

    pub fn tasks(&self) -> &TaskSet {
        &self.tasks
    }

    /// Trains until `cfg.iterations` are complete.
    pub fn run(&mut self) -> Result<RunSummary> {
        let total = self.cfg.iterations as u64 * self.cfg.train_steps_per_iteration as u64;
        let pb = if self.progress {
            ProgressBar::new(total)
        } else {
            ProgressBar::hidden()
        };
        pb.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:36} {pos}/{len} steps (ETA {eta}) {msg}",
            )
            .expect("valid template"),
        );
        pb.set_position(self.state.iteration as u64 * self.cfg.train_steps_per_iteration as u64);
        pb.reset_eta();
        while self.state.iteration < self.cfg.iterations {
            let row = self.iterate(&pb)?;
            let it = self.state.iteration - 1;
            let msg = format!(
                "it {it}: test {} train {} L0 {:.4} q_loss {:.3}",
                fmt_opt(row.get("test_return")),
                fmt_opt(row.get("train_return")),
                row.get("expected_l0").unwrap_or(f64::NAN),
                row.get("q_loss").unwrap_or(f64::NAN),
            );
            pb.set_message(msg.clone());
            if self.verbose && pb.is_hidden() {
                eprintln!("{msg} [{:.0} s]", self.state.wall_s);
            }
        }
        pb.finish_and_clear();
        let last = self
            .metrics
            .rows
            .iter()
            .rev()
            .find(|r| r.get("test_return").is_some());
        Ok(RunSummary {
            iterations: self.state.iteration,
            env_steps: self.state.env_steps,
            grad_steps: self.state.grad_steps,
            wall_s: self.state.wall_s,
            last_test_return: last.and_then(|r| r.get("test_return")),
            last_train_return: last.and_then(|r| r.get("train_return")),
            best: self.state.best.clone(),
        })
    }

    fn collect_task(
        &mut self,
        task: usize,
        steps: usize,
        source: ZSource,
        to_encoder: bool,
    ) -> Result<Collected> {
        if steps == 0 {
            return Ok(Collected::default());
        }
        self.env.set_task(&self.tasks.train[task])?;
        let oracle_z = self.learner.policy.oracle_z(&self.tasks.train[task])?;
        collect(
            &self.learner.policy,
            self.env.as_mut(),
            &mut self.buffers,
            task,
            steps,
            source,
            to_encoder,
            self.cfg.context_draw(),
            oracle_z.as_deref(),
            &mut self.rng_collect,
        )
    }

    /// Fixes the encoder's change-of-state standardisation from every transition of the
    /// initial collection (before any posterior is inferred; a no-op without
    /// `context_delta`).
    fn fit_delta_norm(&self) -> Result<()> {
        let Some(enc) = &self.learner.policy.encoder else {
            return Ok(());
        };
        let mut rows = Vec::new();
        for buf in &self.buffers.enc {
            rows.extend(context_rows(&buf.all(), enc.layout()));
        }
        enc.fit_delta_norm(&rows)
    }

    /// One full iteration; returns its metrics row.
    fn iterate(&mut self, pb: &ProgressBar) -> Result<Row> {
        let it = self.state.iteration;
        let start = Instant::now();
        let sched = schedule::at(
            it,
            self.cfg.schedule_iterations,
            self.cfg.temperature_target,
            self.cfg.l0_target_ratio,
        );
        let n_train = self.tasks.train.len();

        // Data.
        let collect_start = Instant::now();
        let mut collected = Collected::default();
        let add = |c: Collected, total: &mut Collected| {
            total.steps += c.steps;
            total.episodes += c.episodes;
            total.return_sum += c.return_sum;
        };
        if it == 0 {
            for task in 0..n_train {
                let c = self.collect_task(task, self.cfg.initial_steps, ZSource::Prior, true)?;
                add(c, &mut collected);
            }
            self.fit_delta_norm()?;
        }
        let refresh = if self.cfg.single_task {
            1
        } else {
            self.cfg.tasks_per_iteration
        };
        for _ in 0..refresh {
            let task = self.rng_sample.random_range(0..n_train);
            if self.cfg.prior_steps > 0 {
                self.buffers.enc[task].clear();
            }
            let c = self.collect_task(task, self.cfg.prior_steps, ZSource::Prior, true)?;
            add(c, &mut collected);
            let c = self.collect_task(task, self.cfg.posterior_steps, ZSource::Posterior, false)?;
            add(c, &mut collected);
        }
        let collect_s = collect_start.elapsed().as_secs_f64();
        self.state.env_steps += collected.steps as u64;

        // Gradient steps.
        let train_start = Instant::now();
        let params = StepParams::from_config(&self.cfg);
        let mut sums = [0.0f64; StepStats::NAMES.len()];
        let steps = self.cfg.train_steps_per_iteration;
        for k in 0..steps {
            let batch = self.sample_batch()?;
            let mut noise = Noise {
                rng: &mut self.rng_noise,
                device: &self.device,
            };
            let stats = self
                .learner
                .train_step(&batch, &params, sched, &mut noise)?;
            if let Some(name) = stats.non_finite() {
                let kept = match checkpoint::latest(&self.run_dir)? {
                    Some(d) => format!("the last good checkpoint is kept: {}", d.display()),
                    None => "no checkpoint was written yet".to_string(),
                };
                bail!(
                    "training stopped: `{name}` is not finite at iteration {it}, gradient step {k} of {steps}; {kept}. \
                     Resuming repeats the same steps; change a setting (e.g. a lower --learning-rate) in a new run."
                );
            }
            for (s, v) in sums.iter_mut().zip(stats.values()) {
                *s += v;
            }
            self.state.grad_steps += 1;
            pb.inc(1);
        }
        let train_s = train_start.elapsed().as_secs_f64();

        // Evaluation of the deployed policy.
        let last = it + 1 == self.cfg.iterations;
        let (train_eval, test_eval) = if it.is_multiple_of(self.cfg.eval_every) || last {
            (
                Some(self.evaluate_set(it, false)?),
                Some(self.evaluate_set(it, true)?),
            )
        } else {
            (None, None)
        };

        self.state.wall_s += start.elapsed().as_secs_f64();
        self.state.iteration += 1;
        let mut row = Row::new();
        row.set("iteration", it as f64);
        row.set("env_steps", self.state.env_steps as f64);
        row.set("grad_steps", self.state.grad_steps as f64);
        row.set("wall_s", self.state.wall_s);
        if collected.steps > 0 {
            row.set(
                "collect_steps_per_s",
                collected.steps as f64 / collect_s.max(1e-9),
            );
        }
        if collected.episodes > 0 {
            row.set(
                "explore_return",
                collected.return_sum / collected.episodes as f64,
            );
        }
        if steps > 0 {
            row.set("ms_per_grad_step", 1000.0 * train_s / steps as f64);
            for (name, s) in StepStats::NAMES.iter().zip(sums) {
                row.set(name, s / steps as f64);
            }
        }
        row.set("temperature", sched.temperature);
        row.set("l0_target", sched.l0_target);
        if train_eval.is_some() {
            let (ratio, r2) = self.context_columns(it)?;
            if let Some(v) = ratio {
                row.set("z_between_within", v);
            }
            if let Some(v) = r2 {
                row.set("z_probe_r2", v);
            }
        }
        if let (Some(tr), Some(te)) = (&train_eval, &test_eval) {
            row.set("train_return", tr.mean_return);
            row.set("test_return", te.mean_return);
            if self.learner.policy.arch().is_some() {
                row.set("train_kept_paths", tr.mean_kept_paths);
                row.set("test_kept_paths", te.mean_kept_paths);
            }
        }
        // A symbolic model is eligible once its masks trained at the schedules' final
        // temperature and sparsity (a model from before is not yet the short formula the run
        // is for). A run that ends before that selects nothing: its directory then stands for
        // its newest checkpoint. Eligibility depends on the iteration and the configuration
        // only, so a stopped and resumed run selects exactly what an uninterrupted one does.
        let eligible = self.learner.policy.arch().is_none() || it >= self.cfg.schedule_iterations;
        if let Some(tr) = &train_eval
            && eligible
            && BestModel::beaten_by(self.state.best.as_ref(), tr.mean_return)
        {
            self.state.best = Some(BestModel {
                iteration: self.state.iteration,
                train_return: tr.mean_return,
                test_return: test_eval.as_ref().map_or(f64::NAN, |t| t.mean_return),
            });
            self.save_best()?;
        }
        if let Some(b) = &self.state.best {
            row.set("best_iteration", b.iteration as f64 - 1.0);
        }
        self.metrics.rows.push(row.clone());
        self.metrics.save(&self.run_dir.join("metrics.csv"))?;
        let title = format!("{} (seed {})", self.cfg.env, self.cfg.seed);
        crate::run::plots::write_all(&self.run_dir, &self.metrics, &title)?;
        if it.is_multiple_of(self.cfg.checkpoint_every) || last {
            self.save_checkpoint()?;
        }
        Ok(row)
    }

    /// How much z tells the train tasks apart, from four contexts (`CONTEXT_DRAWS`) of each train
    /// task's encoder buffer (drawn as the gradient steps draw them, from a stream of their
    /// own): between-task over within-task variance of the posterior mean, and the linear
    /// probe's R^2 from the mean z of each task to its parameters. `None` without an encoder.
    pub fn context_columns(&self, iteration: usize) -> Result<(Option<f64>, Option<f64>)> {
        let (Some(enc), Some(space)) = (&self.learner.policy.encoder, &self.task_space) else {
            return Ok((None, None));
        };
        let mut rng = stream(self.cfg.seed, STREAM_CONTEXT + iteration as u64);
        let mut groups = Vec::new();
        let mut points = Vec::new();
        for (buf, task) in self.buffers.enc.iter().zip(&self.tasks.train) {
            if buf.is_empty() {
                continue;
            }
            let mut draws = Vec::with_capacity(CONTEXT_DRAWS);
            for _ in 0..CONTEXT_DRAWS {
                let rows = crate::rollout::collect::sample_context(
                    buf,
                    self.cfg.context_draw(),
                    enc.layout(),
                    &mut rng,
                )?;
                draws.push(self.learner.policy.posterior(&rows)?.0);
            }
            groups.push(draws);
            points.push(space.point(task)?);
        }
        let means: Vec<Vec<f32>> = groups
            .iter()
            .map(|g| {
                (0..g[0].len())
                    .map(|d| g.iter().map(|z| z[d]).sum::<f32>() / g.len() as f32)
                    .collect()
            })
            .collect();
        Ok((
            crate::inference::probe::variance_ratio(&groups),
            crate::inference::probe::probe_r2(
                &means,
                &points,
                crate::inference::probe::PROBE_FOLDS,
            ),
        ))
    }

    /// The deployed policy on the test tasks (`test`) or the first train tasks.
    pub fn evaluate_set(&self, iteration: usize, test: bool) -> Result<EvalSummary> {
        let tasks: Vec<Task> = if test {
            self.tasks.test.clone()
        } else {
            self.tasks
                .train
                .iter()
                .take(self.cfg.eval_train_tasks.max(1))
                .cloned()
                .collect()
        };
        let mut rng = stream(
            self.cfg.seed,
            STREAM_EVAL + 2 * iteration as u64 + test as u64,
        );
        let protocol = Protocol {
            model: &self.learner.policy,
            family: self.family.as_ref(),
            runs: self.cfg.eval_runs,
            n_prior: self.cfg.eval_prior_trajectories,
        };
        evaluate_tasks(&protocol, &tasks, &mut rng)
    }

    /// A meta-batch: task indices, RL batches and contexts from the sampling stream (with the
    /// oracle context, each task's z instead of a context).
    fn sample_batch(&mut self) -> Result<StepBatch> {
        let layout = self.learner.policy.encoder.as_ref().map(|e| e.layout());
        let mut batch = StepBatch::sample(
            &self.buffers,
            self.cfg.meta_batch,
            self.cfg.batch_size,
            self.cfg.context_draw(),
            layout,
            &mut self.rng_sample,
            &self.device,
        )?;
        if let Some(space) = &self.learner.policy.oracle {
            let z: Vec<f32> = batch
                .tasks
                .iter()
                .map(|&i| space.z(&self.tasks.train[i]))
                .collect::<Result<Vec<_>>>()?
                .concat();
            let shape = (batch.tasks.len(), space.dim());
            batch.given_z = Some(candle_core::Tensor::from_vec(z, shape, &self.device)?);
        }
        Ok(batch)
    }

    /// Writes the current model as the selected one (`state.best`).
    fn save_best(&mut self) -> Result<PathBuf> {
        let best = self.state.best.clone().expect("set by the caller");
        let model = self.learner.ps.to_host("")?;
        let data = self.checkpoint_data(model, HostTensors::default(), HostTensors::default());
        checkpoint::save_best(&self.run_dir, &data, &best)
    }

    /// What a checkpoint holds: the run's configuration, sizes, tasks and state with these
    /// tensors.
    fn checkpoint_data(
        &self,
        model: HostTensors,
        optim: HostTensors,
        replay: HostTensors,
    ) -> CheckpointData<'_> {
        CheckpointData {
            config: &self.cfg,
            obs_dim: self.spec.obs_dim,
            action_dim: self.spec.action_dim,
            tasks: &self.tasks,
            model,
            optim,
            replay,
            state: self.state.clone(),
        }
    }

    /// Writes a checkpoint of the current state (after verifying every parameter is finite).
    pub fn save_checkpoint(&mut self) -> Result<PathBuf> {
        let model = self.learner.ps.to_host("")?;
        for name in model.names() {
            let (_, data) = model.get(name).expect("listed");
            if data.iter().any(|v| !v.is_finite()) {
                bail!(
                    "training stopped: parameter `{name}` is not finite after iteration {}; the checkpoint was not written",
                    self.state.iteration - 1
                );
            }
        }
        let mut optim = HostTensors::default();
        self.state.adam_steps.clear();
        for opt in self.learner.optimizers() {
            optim.extend(opt.state()?);
            self.state
                .adam_steps
                .insert(opt_name(opt), opt.steps_taken());
        }
        let mut replay = HostTensors::default();
        for i in 0..self.buffers.rl.len() {
            self.buffers.rl[i].save_into(&format!("rl.{i}"), &mut replay);
            self.buffers.enc[i].save_into(&format!("enc.{i}"), &mut replay);
        }
        self.state.rngs = [
            ("collect", &self.rng_collect),
            ("sample", &self.rng_sample),
            ("noise", &self.rng_noise),
        ]
        .into_iter()
        .map(|(k, r)| (k.to_string(), RngState::of(r)))
        .collect();
        let data = self.checkpoint_data(model, optim, replay);
        checkpoint::save(&self.run_dir, &data, self.cfg.keep_checkpoints)
    }
}

fn opt_name(opt: &crate::nets::optim::Adam) -> String {
    opt.params()
        .first()
        .map(|(n, _)| n.split('.').next().unwrap_or("").to_string())
        .unwrap_or_default()
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{x:.1}"))
}

/// Refuses overrides on resume that would change what was trained or how.
fn check_resumable(saved: &TrainConfig, new: &TrainConfig) -> Result<()> {
    let mut a = saved.clone();
    let mut b = new.clone();
    // Fields that may change between sessions.
    for c in [&mut a, &mut b] {
        c.iterations = 0;
        c.eval_every = 1;
        c.checkpoint_every = 1;
        c.keep_checkpoints = 1;
        c.device = String::new();
    }
    if a != b {
        let sa = toml::to_string(&a).unwrap_or_default();
        let sb = toml::to_string(&b).unwrap_or_default();
        let diff: Vec<&str> = sb
            .lines()
            .filter(|l| !sa.lines().any(|x| x == *l))
            .collect();
        bail!(
            "resume can only change iterations, eval_every, checkpoint_every, keep_checkpoints and device; \
             these differ from the run's config.toml: {}",
            diff.join("; ")
        );
    }
    Ok(())
}

/// Defaults of the CPU setting for `family`, for callers that need a config without a file.
pub fn cpu_config(family: &str) -> Result<TrainConfig> {
    family_defaults(family, crate::config::Setting::Cpu)
}
