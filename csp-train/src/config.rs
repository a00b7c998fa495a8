//! The training configuration: one documented struct, which is also the command line.
//!
//! A run's configuration is resolved in three layers, later ones winning:
//! 1. the family's *setting* (`--setting cpu`, the default, or `--setting paper`): the table in
//!    [`family_defaults`], whose paper numbers are the paper's table and whose CPU numbers
//!    are this project's choice for a 2-core machine (see the crate README);
//! 2. a TOML or JSON file (`--config`), any subset of the fields;
//! 3. command-line flags, one per field (`--train-steps-per-iteration 500`).
//!
//! The resolved [`TrainConfig`] is saved as `config.toml` in the run directory; `resume` and
//! `evaluate` read it back, so a run can always be reproduced from its directory.
//!
//! Each field is declared once in the `config!` invocation below; the macro generates the full
//! struct, the all-optional overrides struct (clap flags and file contents) and the merge.

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use csp_runtime::SymbolicArch;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Which table of defaults a run starts from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Setting {
    /// Sized to train in minutes on a 2-core CPU.
    Cpu,
    /// The CPU setting with five times the gradient steps per iteration and the KL weight of
    /// PEARL's code (0.1): the budget at which the context chooses the formula on
    /// Half-Cheetah-vel and lunar lander lands, its context worth a small gain there (half an
    /// hour to an hour a run on one core).
    CpuLong,
    /// The paper's numbers; needs a GPU-days budget.
    Paper,
}

impl Setting {
    /// The spelling on the command line, in saved configurations and in run paths.
    pub fn name(self) -> &'static str {
        match self {
            Setting::Cpu => "cpu",
            Setting::CpuLong => "cpu-long",
            Setting::Paper => "paper",
        }
    }
}

/// Gradient steps per iteration of `cpu-long` over those of `cpu`.
pub const CPU_LONG_STEPS_FACTOR: usize = 5;

/// `cpu-long`'s KL weight beta: PEARL's and the authors' code's value (the appendix's table
/// says 1.0, the other settings' default). At `cpu-long` it raised the test return on lunar
/// lander (4 seeds) and Half-Cheetah-vel (2 seeds) with the same context gain (csp-train's
/// README, "The study").
pub const CPU_LONG_KL_WEIGHT: f64 = 0.1;

/// How a task's training context is drawn from its encoder buffer (the replay buffer's
/// `sample_context_into`); [`TrainConfig::context_draw`] is the run's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ContextDraw {
    /// Transitions per context.
    pub size: usize,
    /// Episodes the transitions come from; 0: the whole buffer.
    pub episodes: usize,
}

/// Which actor is trained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum PolicyKind {
    /// CSP's symbolic network (the default).
    Symbolic,
    /// PEARL's neural actor (the baseline).
    Mlp,
}

impl PolicyKind {
    /// The spelling on the command line, in run paths and in tables' keys.
    pub fn name(self) -> &'static str {
        match self {
            PolicyKind::Symbolic => "symbolic",
            PolicyKind::Mlp => "mlp",
        }
    }
}

/// Where the task variable z comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ContextSource {
    /// PEARL's encoder infers z from a few transitions of the task (the method).
    #[default]
    Encoder,
    /// A diagnostic: z is the task's true parameters, standardised over the train tasks
    /// (`task_space::TaskSpace`), and there is no encoder. What an actor does with perfect
    /// task information bounds what any encoder can give it.
    Oracle,
}

/// How the encoder turns the factors of a context's transitions into one posterior.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ContextAggregate {
    /// PEARL's product of the per-transition Gaussian factors: the posterior sharpens with
    /// every transition, and the most confident transitions set its mean.
    #[default]
    Product,
    /// Mean pooling: the factors' means and pre-softplus variances averaged over the
    /// context, every transition weighted alike, the variance learned rather than shrinking
    /// with the context's length.
    Mean,
}

/// The symbolic network's operator layers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ArchKind {
    /// Architecture A (every family but Cheetah-vel-ood).
    A,
    /// Architecture B (A without its last layer, one `cond` per layer).
    B,
}

impl ArchKind {
    pub fn build(self, n_inputs: usize) -> SymbolicArch {
        match self {
            ArchKind::A => SymbolicArch::architecture_a(n_inputs),
            ArchKind::B => SymbolicArch::architecture_b(n_inputs),
        }
    }
}

macro_rules! config {
    ($(
        $(#[doc = $doc:literal])*
        $(#[arg($($arg:tt)*)])?
        $(#[serde($($serde:tt)*)])?
        $field:ident : $ty:ty,
    )*) => {
        /// Every setting of a training run (see the crate README for the reasoning behind the
        /// defaults).
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct TrainConfig {
            $( $(#[doc = $doc])* $(#[serde($($serde)*)])? pub $field: $ty, )*
        }

        /// Any subset of [`TrainConfig`]: command-line flags and config files.
        #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, clap::Args)]
        #[serde(deny_unknown_fields)]
        pub struct ConfigOverrides {
            $( $(#[doc = $doc])* #[arg(long $(, $($arg)*)?)] pub $field: Option<$ty>, )*
        }

        impl ConfigOverrides {
            /// Replaces the fields of `cfg` that are set here.
            pub fn apply(&self, cfg: &mut TrainConfig) {
                $( if let Some(v) = &self.$field { cfg.$field = v.clone(); } )*
            }

            /// `self` with the fields set in `other` replaced by `other`'s.
            pub fn merged(mut self, other: &ConfigOverrides) -> ConfigOverrides {
                $( if other.$field.is_some() { self.$field = other.$field.clone(); } )*
                self
            }
        }
    };
}

config! {
    /// Task family (registry name), e.g. `cartpole-fl-ood`.
    env: String,
    /// Defaults table the run started from (`cpu`, `cpu-long` or `paper`).
    #[arg(value_enum)]
    setting: Setting,
    /// Actor: `symbolic` (CSP) or `mlp` (PEARL's neural actor).
    #[arg(value_enum)]
    policy: PolicyKind,
    /// Single-task mode: no encoder, generator or selector; one task.
    #[arg(num_args = 0..=1, default_missing_value = "true")]
    single_task: bool,
    /// Single-task mode: the task's parameters as JSON (e.g. `{"gravity": -10.0}`); empty for
    /// the family's default task.
    task: String,
    /// Seed of everything random (task sets, resets, replay sampling, noise, initial weights).
    seed: u64,
    /// Training iterations (collection + gradient steps + evaluation each).
    iterations: usize,
    /// Transitions collected per train task before the first iteration (z from the prior).
    initial_steps: usize,
    /// Train tasks whose data is refreshed each iteration.
    tasks_per_iteration: usize,
    /// Transitions per refreshed task collected with z from the prior (RL and encoder buffers).
    prior_steps: usize,
    /// Transitions per refreshed task collected with z from the posterior (RL buffer only).
    posterior_steps: usize,
    /// Gradient steps per iteration.
    train_steps_per_iteration: usize,
    /// Tasks per gradient step (meta-batch).
    meta_batch: usize,
    /// Transitions per task per gradient step.
    batch_size: usize,
    /// Context transitions per task for the encoder.
    context_size: usize,
    /// Episodes of a task's encoder buffer each training context is drawn from (its
    /// `context_size` transitions uniform over their union); 0, the default: the whole buffer
    /// (PEARL's). The evaluation protocol's context is every transition of
    /// `eval_prior_trajectories` episodes, so 2 trains the encoder on contexts as narrow as
    /// those it is tested on. Saved configurations without the field read 0.
    #[serde(default)]
    context_episodes: usize,
    /// Capacity of each task's replay buffer (oldest transitions are overwritten).
    replay_capacity: usize,
    /// Discount factor.
    discount: f64,
    /// Reward scale in the Bellman target.
    reward_scale: f64,
    /// Entropy weight alpha of soft actor-critic (fixed).
    sac_alpha: f64,
    /// Soft target update rate.
    target_tau: f64,
    /// Adam learning rate of every network.
    learning_rate: f64,
    /// Gradient-norm limit of the actor's update.
    actor_grad_clip: f64,
    /// Hidden layers of each Q network.
    #[arg(value_delimiter = ',')]
    critic_hidden: Vec<usize>,
    /// Hidden layers of the context encoder.
    #[arg(value_delimiter = ',')]
    encoder_hidden: Vec<usize>,
    /// Dimension of the task context z.
    latent_dim: usize,
    /// Weight beta of the KL term in the encoder loss.
    kl_weight: f64,
    /// Where z comes from: `encoder` (the method) or `oracle` (the task's standardised true
    /// parameters, no encoder: a diagnostic). Saved configurations without the field read
    /// `encoder`.
    #[arg(value_enum)]
    #[serde(default)]
    context: ContextSource,
    /// How the encoder combines a context's transitions: `product` (PEARL's product of
    /// Gaussian factors) or `mean` (mean pooling; on lunar lander it lowered the return and
    /// what z carries of the gravity). Saved configurations without the field read `product`.
    #[arg(value_enum)]
    #[serde(default)]
    context_aggregate: ContextAggregate,
    /// Whether the actor loss also trains the encoder through z (z not detached for the
    /// generator, selector and std network). Default: on for CSP with an encoder at the CPU
    /// settings, where the context study measured it to make the context choose the formula;
    /// off for PEARL's actor and at the paper setting (PEARL and the appendix detach z), and
    /// meaningless without an encoder. `--actor-z-grad false` detaches z. Saved
    /// configurations without the field read `false`.
    #[arg(num_args = 0..=1, default_missing_value = "true")]
    #[serde(default)]
    actor_z_grad: bool,
    /// Whether the context includes the next observation.
    #[arg(num_args = 0..=1, default_missing_value = "true")]
    context_next_obs: bool,
    /// Whether the context row carries the change of state `s' - s` in place of `s'`, each
    /// dimension standardised by its median and median absolute deviation over the initial
    /// collection (fixed from then on and saved with the model) and clipped to ±5. Gravity or a mass shows in how the state changes
    /// from one step to the next, a few hundredths of the state's own scale: raw, the encoder
    /// would have to learn to subtract two inputs to that precision. Needs
    /// `context_next_obs` and `initial_steps > 0`. Off: on lunar lander it lowered the return
    /// and gained no context (csp-train's README, "The study"). Saved configurations without
    /// the field read `false`.
    #[arg(num_args = 0..=1, default_missing_value = "true")]
    #[serde(default)]
    context_delta: bool,
    /// Symbolic architecture: `a` or `b`.
    #[arg(value_enum)]
    architecture: ArchKind,
    /// Hidden layers of the parameter generator and the path selector.
    #[arg(value_delimiter = ',')]
    generator_hidden: Vec<usize>,
    /// Hidden layers of the standard-deviation network F(s, z).
    #[arg(value_delimiter = ',')]
    std_hidden: Vec<usize>,
    /// Hidden layers of PEARL's neural actor (`--policy mlp`).
    #[arg(value_delimiter = ',')]
    mlp_hidden: Vec<usize>,
    /// Binary-concrete mask samples per task in the actor loss.
    mask_samples: usize,
    /// Final temperature tau_t of the mask relaxation.
    temperature_target: f64,
    /// Iterations t_e over which the temperature and the L0 target are annealed.
    schedule_iterations: usize,
    /// Final target L0 norm l_e, as a ratio of all weights.
    l0_target_ratio: f64,
    /// Weight alpha_2 of L_select.
    select_weight: f64,
    /// Weight alpha_1 of the operator penalty.
    penalty_weight: f64,
    /// Weight of the hinge keeping the selector's scores in [-score_bound, score_bound].
    score_hinge_weight: f64,
    /// Bound of the selector's scores for the hinge.
    score_bound: f64,
    /// Weight of the mean absolute generated weight.
    weight_l1: f64,
    /// Weight of PEARL's penalty on the neural actor's mean (squared).
    mlp_mean_reg: f64,
    /// Weight of PEARL's penalty on the neural actor's log sigma (squared).
    mlp_log_std_reg: f64,
    /// How log pi corrects for the tanh squashing: 0 (the default, except for lunar lander)
    /// uses the exact `-ln(1 - tanh(u)^2)`, which grows like 2|u| when the pre-tanh
    /// mean u is huge; a value e > 0 uses `-ln(1 - tanh(u)^2 + e)` as rlkit (the authors' code
    /// base) does with 1e-6, which caps the correction at `-ln(e)` per action dimension. See
    /// docs/benchmarks.md, "Lunar lander's log pi". Saved configurations without the field read 0.
    #[serde(default)]
    log_prob_jacobian_eps: f64,
    /// Evaluate every this many iterations (and at the last).
    eval_every: usize,
    /// Evaluation runs per task (the score averages them).
    eval_runs: usize,
    /// Trajectories with z from the prior before the posterior one, in evaluation.
    eval_prior_trajectories: usize,
    /// Train tasks evaluated (the first ones of the task set).
    eval_train_tasks: usize,
    /// Write a checkpoint every this many iterations (and at the last).
    checkpoint_every: usize,
    /// Checkpoints kept on disk (the newest ones).
    keep_checkpoints: usize,
    /// Compute device: `cpu`, or `cuda` / `cuda:N` (needs the `cuda` feature).
    device: String,
}

/// The paper's table for one family: meta batch, alpha_2, l_e, t_e, initial,
/// prior and posterior steps, iterations.
struct PaperRow {
    meta_batch: usize,
    select_weight: f64,
    l0_target_ratio: f64,
    schedule_iterations: usize,
    initial_steps: usize,
    prior_steps: usize,
    posterior_steps: usize,
    iterations: usize,
}

fn paper_row(family: &str) -> Result<PaperRow> {
    let row = |meta_batch,
               select_weight,
               l0_target_ratio,
               schedule_iterations,
               initial_steps,
               prior_steps,
               posterior_steps,
               iterations| PaperRow {
        meta_batch,
        select_weight,
        l0_target_ratio,
        schedule_iterations,
        initial_steps,
        prior_steps,
        posterior_steps,
        iterations,
    };
    Ok(match family {
        "walker2d-params" => row(10, 0.25, 0.01, 450, 2000, 400, 600, 700),
        "hopper-params" => row(10, 0.25, 0.01, 300, 2000, 400, 600, 500),
        "invdoublependulum-params" => row(10, 2.0, 0.01, 150, 2000, 400, 600, 500),
        "cartpole-fl-ood" => row(10, 0.25, 0.002, 25, 2000, 400, 600, 500),
        "lunarlander-params" => row(10, 0.25, 0.01, 60, 4000, 2000, 3000, 500),
        "cheetah-vel-ood" => row(16, 2.0, 0.01, 300, 2000, 400, 600, 500),
        _ => bail!(
            "unknown task family `{family}`; valid names: {}",
            csp_envs::FAMILY_NAMES.join(", ")
        ),
    })
}

/// The defaults of `family` under `setting`.
pub fn family_defaults(family: &str, setting: Setting) -> Result<TrainConfig> {
    let p = paper_row(family)?;
    let mut c = TrainConfig {
        env: family.to_string(),
        setting,
        policy: PolicyKind::Symbolic,
        single_task: false,
        task: String::new(),
        seed: 0,
        iterations: p.iterations,
        initial_steps: p.initial_steps,
        tasks_per_iteration: 5,
        prior_steps: p.prior_steps,
        posterior_steps: p.posterior_steps,
        train_steps_per_iteration: 2000,
        meta_batch: p.meta_batch,
        batch_size: 256,
        context_size: 100,
        context_episodes: 0,
        replay_capacity: 1_000_000,
        discount: 0.99,
        reward_scale: 5.0,
        sac_alpha: 0.2,
        target_tau: 0.005,
        learning_rate: 3e-4,
        actor_grad_clip: 0.5,
        critic_hidden: vec![300, 300, 300],
        encoder_hidden: vec![200, 200, 200],
        latent_dim: 5,
        kl_weight: 1.0,
        context: ContextSource::Encoder,
        context_aggregate: ContextAggregate::Product,
        actor_z_grad: false,
        context_next_obs: family != "cheetah-vel-ood",
        context_delta: false,
        architecture: if family == "cheetah-vel-ood" {
            ArchKind::B
        } else {
            ArchKind::A
        },
        generator_hidden: vec![64, 64],
        std_hidden: vec![64, 64],
        mlp_hidden: vec![300, 300, 300],
        mask_samples: 2,
        temperature_target: 0.2,
        schedule_iterations: p.schedule_iterations,
        l0_target_ratio: p.l0_target_ratio,
        select_weight: p.select_weight,
        penalty_weight: 1.0,
        score_hinge_weight: 0.001,
        score_bound: 6.0,
        weight_l1: 0.01,
        mlp_mean_reg: 1e-3,
        mlp_log_std_reg: 1e-3,
        // Lunar lander: rlkit's capped tanh correction of log pi (PEARL's own code uses it). With
        // the exact one, seed 1's initial pre-tanh means of ~1e5 drove the Q values to -1e6 and
        // training never recovered (docs/benchmarks.md, "Lunar lander's log pi").
        log_prob_jacobian_eps: if family == "lunarlander-params" {
            1e-6
        } else {
            0.0
        },
        eval_every: 1,
        eval_runs: 2,
        eval_prior_trajectories: 2,
        eval_train_tasks: 10,
        checkpoint_every: 1,
        keep_checkpoints: 2,
        device: "cpu".into(),
    };
    if setting != Setting::Paper {
        apply_cpu_setting(&mut c);
    }
    if setting == Setting::CpuLong {
        c.train_steps_per_iteration *= CPU_LONG_STEPS_FACTOR;
        c.kl_weight = CPU_LONG_KL_WEIGHT;
    }
    c.actor_z_grad = c.default_actor_z_grad();
    Ok(c)
}

/// This project's CPU settings (reasoning in the crate README): fewer gradient steps per
/// iteration, fewer iterations, smaller critics and encoder, schedules shortened to match.
fn apply_cpu_setting(c: &mut TrainConfig) {
    // Every family: two hidden layers of 128 for the critics and the encoder, batches of 128.
    c.critic_hidden = vec![128, 128];
    c.encoder_hidden = vec![128, 128];
    c.batch_size = 128;
    match c.env.as_str() {
        "cartpole-fl-ood" => {
            c.iterations = 40;
            c.train_steps_per_iteration = 250;
            c.meta_batch = 10;
            c.schedule_iterations = 25;
        }
        "lunarlander-params" => {
            c.iterations = 40;
            c.train_steps_per_iteration = 300;
            c.initial_steps = 2000;
            c.prior_steps = 1000;
            c.posterior_steps = 1000;
            c.schedule_iterations = 30;
        }
        _ => {
            // MuJoCo families: 200-step horizons, 11-20 observations, 1-6 actions; a gradient
            // step costs 100-400 ms here (Half-Cheetah's six symbolic networks the most), so
            // 30 x 200 steps keeps every family within an hour on two cores.
            c.iterations = 30;
            c.train_steps_per_iteration = 200;
            c.schedule_iterations = 20;
        }
    }
}

impl TrainConfig {
    /// Whether z comes from an encoder that training updates (not single-task, not oracle).
    pub fn has_encoder(&self) -> bool {
        !self.single_task && self.context == ContextSource::Encoder
    }

    /// `actor_z_grad` when neither a file nor a flag sets it: on for CSP with an encoder at
    /// the CPU settings (the crate README's context study), off for PEARL's actor and the
    /// paper setting, which keep the published method (z detached for the actor).
    pub fn default_actor_z_grad(&self) -> bool {
        self.setting != Setting::Paper && self.policy == PolicyKind::Symbolic && self.has_encoder()
    }

    /// This configuration shrunk to run in seconds (two iterations of 20 gradient steps, tiny
    /// networks and buffers): what the test suites and smoke runs train, one definition for
    /// every crate's tests. Method and loss weights are unchanged.
    pub fn shrunk_for_tests(mut self) -> TrainConfig {
        self.iterations = 2;
        self.initial_steps = 100;
        self.prior_steps = 50;
        self.posterior_steps = 50;
        self.tasks_per_iteration = 2;
        self.train_steps_per_iteration = 20;
        self.meta_batch = 4;
        self.batch_size = 32;
        self.context_size = 16;
        self.critic_hidden = vec![32, 32];
        self.encoder_hidden = vec![32, 32];
        self.generator_hidden = vec![16, 16];
        self.std_hidden = vec![16, 16];
        self.mlp_hidden = vec![32, 32];
        self.schedule_iterations = 2;
        self.eval_runs = 1;
        self.eval_train_tasks = 2;
        self
    }

    /// [`shrunk_for_tests`](Self::shrunk_for_tests) trained long enough, with a sparsity
    /// schedule done after one iteration and a high learning rate, for the selector to keep a
    /// handful of paths: the tests that export formulas train this (an untrained selector
    /// keeps ~95% of the paths, a formula csp-export refuses as too large).
    pub fn sparse_for_tests(self) -> TrainConfig {
        let mut c = self.shrunk_for_tests();
        c.iterations = 4;
        c.train_steps_per_iteration = 100;
        c.learning_rate = 0.003;
        c.schedule_iterations = 1;
        c.l0_target_ratio = 0.3;
        c
    }

    /// Checks ranges and combinations; the message names the field.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("iterations", self.iterations),
            ("tasks_per_iteration", self.tasks_per_iteration),
            ("meta_batch", self.meta_batch),
            ("batch_size", self.batch_size),
            ("context_size", self.context_size),
            ("replay_capacity", self.replay_capacity),
            ("mask_samples", self.mask_samples),
            ("schedule_iterations", self.schedule_iterations),
            ("eval_every", self.eval_every),
            ("eval_runs", self.eval_runs),
            ("checkpoint_every", self.checkpoint_every),
            ("keep_checkpoints", self.keep_checkpoints),
        ];
        for (name, v) in positive {
            if v == 0 {
                bail!("config field `{name}` must be at least 1");
            }
        }
        if self.initial_steps == 0 && self.prior_steps == 0 {
            bail!(
                "config: `initial_steps` and `prior_steps` are both 0: no data would be collected"
            );
        }
        if self.single_task && self.context == ContextSource::Oracle {
            bail!(
                "config: `context = \"oracle\"` needs tasks to tell apart; single-task mode has one"
            );
        }
        if self.context_delta && !self.context_next_obs {
            bail!(
                "config field `context_delta` replaces the next observation by its change: it needs `context_next_obs = true`"
            );
        }
        if self.context_delta && self.initial_steps == 0 {
            bail!(
                "config field `context_delta` standardises the change of state over the initial collection: it needs `initial_steps` of at least 1"
            );
        }
        if !self.single_task && self.latent_dim == 0 {
            bail!(
                "config field `latent_dim` must be at least 1 (it is 0 only in single-task mode)"
            );
        }
        let unit = [
            ("discount", self.discount),
            ("target_tau", self.target_tau),
            ("l0_target_ratio", self.l0_target_ratio),
        ];
        for (name, v) in unit {
            if !(0.0..=1.0).contains(&v) {
                bail!("config field `{name}` must be in [0, 1], got {v}");
            }
        }
        let nonneg = [
            ("reward_scale", self.reward_scale),
            ("sac_alpha", self.sac_alpha),
            ("kl_weight", self.kl_weight),
            ("select_weight", self.select_weight),
            ("penalty_weight", self.penalty_weight),
            ("score_hinge_weight", self.score_hinge_weight),
            ("weight_l1", self.weight_l1),
            ("mlp_mean_reg", self.mlp_mean_reg),
            ("mlp_log_std_reg", self.mlp_log_std_reg),
            ("log_prob_jacobian_eps", self.log_prob_jacobian_eps),
        ];
        for (name, v) in nonneg {
            if !(v >= 0.0 && v.is_finite()) {
                bail!("config field `{name}` must be finite and non-negative, got {v}");
            }
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            bail!(
                "config field `learning_rate` must be positive, got {}",
                self.learning_rate
            );
        }
        if !(self.temperature_target > 0.0 && self.temperature_target <= 1.0) {
            bail!(
                "config field `temperature_target` must be in (0, 1], got {}",
                self.temperature_target
            );
        }
        if self.actor_grad_clip.is_nan() || self.actor_grad_clip <= 0.0 {
            bail!(
                "config field `actor_grad_clip` must be positive, got {}",
                self.actor_grad_clip
            );
        }
        for (name, v) in [
            ("critic_hidden", &self.critic_hidden),
            ("encoder_hidden", &self.encoder_hidden),
            ("generator_hidden", &self.generator_hidden),
            ("std_hidden", &self.std_hidden),
            ("mlp_hidden", &self.mlp_hidden),
        ] {
            if v.contains(&0) {
                bail!("config field `{name}`: layer sizes must be at least 1, got {v:?}");
            }
        }
        if !self.task.trim().is_empty() {
            self.task_override()?;
        }
        Ok(())
    }

    /// The single task given by `task`, if any.
    pub fn task_override(&self) -> Result<Option<csp_envs::Task>> {
        if self.task.trim().is_empty() {
            return Ok(None);
        }
        let t: csp_envs::Task = serde_json::from_str(&self.task).with_context(|| {
            format!(
                "config field `task`: expected a JSON object of task parameters, got `{}`",
                self.task
            )
        })?;
        Ok(Some(t))
    }

    /// How a training context is drawn from a task's encoder buffer.
    pub fn context_draw(&self) -> ContextDraw {
        ContextDraw {
            size: self.context_size,
            episodes: self.context_episodes,
        }
    }

    /// The latent dimension actually used (0 in single-task mode).
    pub fn effective_latent(&self) -> usize {
        if self.single_task { 0 } else { self.latent_dim }
    }

    /// TOML text of the configuration.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(self).context("serialising the configuration")
    }

    /// Reads a saved configuration (`config.toml` of a run directory).
    pub fn load(path: &Path) -> Result<TrainConfig> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        toml::from_str(&text).map_err(|e| toml_error(path, &text, &e))
    }
}

/// A TOML error as one line, `file:line:column: message` (toml's own display draws the line
/// with a caret over several lines, which does not fit a one-line CLI error).
fn toml_error(path: &Path, text: &str, e: &toml::de::Error) -> anyhow::Error {
    let at = e.span().map_or(String::new(), |span| {
        let before = &text[..span.start.min(text.len())];
        let line = before.matches('\n').count() + 1;
        let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
        format!(":{line}:{column}")
    });
    let message = e.message().trim().replace('\n', "; ");
    anyhow::anyhow!("{}{at}: {message}", path.display())
}

/// Reads a TOML (`.toml`) or JSON (any other extension) file of overrides.
pub fn read_overrides(path: &Path) -> Result<ConfigOverrides> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading config file {}", path.display()))?;
    let is_toml = path.extension().is_some_and(|e| e == "toml");
    if is_toml {
        toml::from_str(&text)
            .map_err(|e| anyhow::anyhow!("config file {}", toml_error(path, &text, &e)))
    } else {
        serde_json::from_str(&text)
            .map_err(|e| anyhow::anyhow!("config file {}: {e}", path.display()))
    }
}

/// Resolves a configuration: setting defaults, then `file`, then `flags`.
pub fn resolve(flags: &ConfigOverrides, file: Option<&Path>) -> Result<TrainConfig> {
    let from_file = match file {
        Some(p) => read_overrides(p)?,
        None => ConfigOverrides::default(),
    };
    let layered = from_file.merged(flags);
    let env = layered
        .env
        .clone()
        .context("no task family given: pass --env NAME (e.g. --env cartpole-fl-ood) or set `env` in the config file")?;
    let setting = layered.setting.unwrap_or(Setting::Cpu);
    let mut cfg = family_defaults(&env, setting)?;
    layered.apply(&mut cfg);
    match layered.actor_z_grad {
        // The default follows the actor, the setting and the context the layers chose.
        None => cfg.actor_z_grad = cfg.default_actor_z_grad(),
        Some(true) if !cfg.has_encoder() => bail!(
            "config field `actor_z_grad` needs an encoder (`context = \"encoder\"`, not single-task)"
        ),
        Some(_) => {}
    }
    cfg.validate()?;
    Ok(cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_setting_has_the_spec_numbers() {
        let c = family_defaults("lunarlander-params", Setting::Paper).unwrap();
        assert_eq!(
            (c.initial_steps, c.prior_steps, c.posterior_steps),
            (4000, 2000, 3000)
        );
        assert_eq!((c.schedule_iterations, c.l0_target_ratio), (60, 0.01));
        assert_eq!(c.train_steps_per_iteration, 2000);
        let h = family_defaults("cheetah-vel-ood", Setting::Paper).unwrap();
        assert_eq!(
            (h.meta_batch, h.select_weight, h.architecture),
            (16, 2.0, ArchKind::B)
        );
        assert!(!h.context_next_obs);
        assert!(family_defaults("pong", Setting::Cpu).is_err());
    }

    #[test]
    fn cpu_long_is_the_cpu_setting_with_five_times_the_steps_and_the_lower_kl_weight() {
        for family in csp_envs::FAMILY_NAMES {
            let cpu = family_defaults(family, Setting::Cpu).unwrap();
            let mut long = family_defaults(family, Setting::CpuLong).unwrap();
            assert_eq!(
                long.train_steps_per_iteration,
                CPU_LONG_STEPS_FACTOR * cpu.train_steps_per_iteration
            );
            assert!(long.actor_z_grad && cpu.actor_z_grad, "{family}");
            assert_eq!((long.kl_weight, cpu.kl_weight), (CPU_LONG_KL_WEIGHT, 1.0));
            (long.train_steps_per_iteration, long.kl_weight, long.setting) =
                (cpu.train_steps_per_iteration, cpu.kl_weight, cpu.setting);
            assert_eq!(
                long, cpu,
                "{family}: only the steps and the KL weight differ"
            );
            assert!(
                !family_defaults(family, Setting::Paper)
                    .unwrap()
                    .actor_z_grad
            );
        }
        let toml = toml::to_string(&family_defaults("hopper-params", Setting::CpuLong).unwrap());
        assert!(toml.unwrap().contains("setting = \"cpu-long\""));
    }

    #[test]
    fn file_then_flags_override_the_defaults() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        std::fs::write(&p, "env = \"cartpole-fl-ood\"\nbatch_size = 64\nseed = 3\n").unwrap();
        let flags = ConfigOverrides {
            seed: Some(9),
            ..Default::default()
        };
        let c = resolve(&flags, Some(&p)).unwrap();
        assert_eq!((c.batch_size, c.seed, c.setting), (64, 9, Setting::Cpu));
        // JSON works too, and unknown fields are named.
        let j = dir.path().join("c.json");
        std::fs::write(&j, r#"{"env": "cartpole-fl-ood", "batch_sise": 3}"#).unwrap();
        let err = resolve(&ConfigOverrides::default(), Some(&j))
            .unwrap_err()
            .to_string();
        assert!(err.contains("batch_sise"), "{err}");
    }

    #[test]
    fn saved_config_round_trips_and_bad_values_are_named() {
        let c = family_defaults("cartpole-fl-ood", Setting::Cpu).unwrap();
        let text = c.to_toml().unwrap();
        let back: TrainConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c);
        let mut bad = c.clone();
        bad.discount = 1.5;
        assert!(bad.validate().unwrap_err().to_string().contains("discount"));
        bad = c.clone();
        bad.task = "{oops".into();
        assert!(bad.validate().unwrap_err().to_string().contains("`task`"));
        // Run directories saved before `log_prob_jacobian_eps` existed still load (as 0).
        let older: String = text
            .lines()
            .filter(|l| !l.starts_with("log_prob_jacobian_eps"))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_ne!(older, text);
        let back: TrainConfig = toml::from_str(&older).unwrap();
        assert_eq!(back.log_prob_jacobian_eps, 0.0);
        assert_eq!(back, c);
    }

    #[test]
    fn only_lunar_lander_caps_the_tanh_correction_by_default() {
        for family in csp_envs::FAMILY_NAMES {
            for setting in [Setting::Cpu, Setting::Paper] {
                let c = family_defaults(family, setting).unwrap();
                let expected = if family == "lunarlander-params" {
                    1e-6
                } else {
                    0.0
                };
                assert_eq!(c.log_prob_jacobian_eps, expected, "{family} {setting:?}");
            }
        }
        // A flag still overrides it (0 restores the exact form for lunar lander).
        let flags = ConfigOverrides {
            env: Some("lunarlander-params".into()),
            log_prob_jacobian_eps: Some(0.0),
            ..Default::default()
        };
        assert_eq!(resolve(&flags, None).unwrap().log_prob_jacobian_eps, 0.0);
    }
}
