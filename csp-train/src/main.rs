//! `csp-train`: train, resume and evaluate contextual symbolic policies; collect context files.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use csp_train::config::{ConfigOverrides, resolve};
use csp_train::inference::context::{ContextFile, collect_longer_context};
use csp_train::inference::model::{CspModel, TrainedPolicy};
use csp_train::rollout::evaluate::evaluate_tasks;
use csp_train::run::sweep::{Matrix, MatrixArgs, SlurmOptions, Start};
use csp_train::run::trainer::{Trainer, device};
use rand::SeedableRng;
use std::path::{Path, PathBuf};

/// mimalloc, keeping freed memory: see [`csp_train::support::allocator`] for why and what it saves.
#[global_allocator]
static ALLOCATOR: csp_train::support::allocator::Allocator =
    csp_train::support::allocator::Allocator;

/// Trains contextual symbolic policies (CSP) with candle.
///
/// With no sub-command, trains a new run: `csp-train --env cartpole-fl-ood --out runs/cp`
/// uses the family's CPU setting and seed 0; `--setting paper` selects the paper's numbers.
/// Every field of the configuration can be set by a flag below or in a TOML/JSON file given
/// with `--config` (flags win). The resolved configuration, checkpoints, metrics.csv and PNG
/// plots go to the run directory.
#[derive(Parser, Debug)]
#[command(name = "csp-train", version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    train: TrainArgs,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Trains a new run (the same as giving no sub-command).
    Train(TrainArgs),
    /// Continues a run from its newest checkpoint, exactly where it stopped.
    Resume(ResumeArgs),
    /// Evaluates a checkpoint with the evaluation protocol (the deployed policy).
    Evaluate(EvaluateArgs),
    /// Writes a context file (ctx.json) for a task: the transitions of the evaluation
    /// protocol's prior trajectories, for `csp-export --task`.
    CollectContext(CollectArgs),
    /// Prints the resolved configuration (TOML) without training.
    ShowConfig(ShowArgs),
    /// The results matrix (families x actors x seeds) as numbered runs: list them, train one
    /// (resuming it where its directory holds it), or write a Slurm job array of them.
    Sweep(SweepArgs),
}

const SWEEP_ABOUT: &str = "\
The results matrix (families x actors x seeds, one setting) as numbered runs, one definition
for every way of running it. Run I trains into ROOT/<family>/<policy>/seed<S>, the layout
csp-results reads; running it again resumes it from its newest checkpoint, and a finished run
returns at once, so a stopped sweep is started again with the same command.

  csp-train sweep list                                   # the 36 runs of the results table
  csp-train sweep run --index 4                          # train run 4 (or resume it)
  csp-train sweep slurm --out sweep/ && bash sweep/submit.sh    # the matrix on a Slurm cluster
  csp-train sweep slurm --setting paper --out sweep-paper/ --time 3-00:00:00 --sbatch=--account=lab

The matrix flags (--families, --policies, --seeds, --setting, --device, --root, --config) are
the same for every sub-command; `--config FILE` applies configuration fields to every run
(`iterations = 5`), as `csp-train --config` does for one.";

#[derive(Args, Debug)]
#[command(long_about = SWEEP_ABOUT)]
struct SweepArgs {
    #[command(subcommand)]
    command: SweepCommand,
}

#[derive(Subcommand, Debug)]
enum SweepCommand {
    /// Prints the runs, one a line, tab-separated: index, family, policy, seed, run directory.
    List(SweepListArgs),
    /// Trains run INDEX of the matrix, or resumes it from its newest checkpoint when its
    /// directory holds it (a finished run returns at once).
    Run(SweepRunArgs),
    /// Writes a Slurm job array of the matrix (sweep.sbatch, one array task per run, requeued
    /// on preemption and then resumed), a results job (results.sbatch: csp-results over ROOT
    /// once the array has ended) and submit.sh, which submits both.
    #[command(long_about = SLURM_ABOUT)]
    Slurm(SweepSlurmArgs),
}

const SLURM_ABOUT: &str = "\
Writes a Slurm job array of the matrix into --out:

  sweep.sbatch    one array task per run (--array=0-N): `csp-train sweep run --index
                  $SLURM_ARRAY_TASK_ID` with this matrix; --requeue, so a preempted or
                  `scontrol requeue`d task runs again and resumes its run from the newest
                  checkpoint; log OUT/logs/run-<index>.log (appended across restarts);
                  --cpus-per-task and the thread variables (RAYON_NUM_THREADS etc.) from --cpus;
                  with the paper setting --gres=gpu:1 and --device cuda
  results.sbatch  csp-results ROOT --out RESULTS, the table of every finished run
  submit.sh       sbatch sweep.sbatch, then results.sbatch with --dependency=afterany:<array>;
                  prints both job ids and writes them to OUT/jobs

The scripts call the binaries by absolute path (this csp-train's directory, or --bin-dir: build
both with `cargo build --release -p csp-train -p csp-results --features mujoco`), and ROOT,
RESULTS and the --config file (copied into OUT) by absolute path: the cluster's nodes must
share the filesystem they are on.";

#[derive(Args, Debug)]
struct SweepListArgs {
    #[command(flatten)]
    matrix: MatrixArgs,
}

#[derive(Args, Debug)]
struct SweepRunArgs {
    /// Which run (`sweep list` numbers them, from 0).
    #[arg(long)]
    index: usize,
    #[command(flatten)]
    matrix: MatrixArgs,
    /// No progress bar or per-iteration lines.
    #[arg(long)]
    quiet: bool,
}

#[derive(Args, Debug)]
struct SweepSlurmArgs {
    #[command(flatten)]
    matrix: MatrixArgs,
    /// Directory of the scripts and logs/ (created).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// CPUs per run: --cpus-per-task, RAYON_NUM_THREADS, OMP_NUM_THREADS etc.
    #[arg(long, default_value_t = 2, value_name = "N")]
    cpus: usize,
    /// Most runs at once (--array=0-N%K).
    #[arg(long, value_name = "K")]
    max_parallel: Option<usize>,
    /// Slurm partition of both jobs.
    #[arg(long)]
    partition: Option<String>,
    /// Time limit of each job (Slurm's format, e.g. 2-00:00:00).
    #[arg(long)]
    time: Option<String>,
    /// Memory of each job (e.g. 8G).
    #[arg(long)]
    mem: Option<String>,
    /// One more #SBATCH option for both jobs, repeatable: --sbatch=--account=lab.
    #[arg(long = "sbatch", value_name = "OPTION", allow_hyphen_values = true)]
    sbatch: Vec<String>,
    /// Directory holding the csp-train and csp-results binaries the jobs run
    /// [default: this csp-train's directory].
    #[arg(long, value_name = "DIR")]
    bin_dir: Option<PathBuf>,
    /// Output directory of csp-results [default: OUT/results].
    #[arg(long, value_name = "DIR")]
    results_out: Option<PathBuf>,
    /// More csp-results arguments, split at spaces: --results-args='--runs-per-task 1'.
    #[arg(long, value_name = "ARGS", allow_hyphen_values = true)]
    results_args: Option<String>,
}

#[derive(Args, Debug)]
struct TrainArgs {
    /// Run directory to create.
    #[arg(long)]
    out: Option<PathBuf>,
    /// TOML (.toml) or JSON file with any configuration fields.
    #[arg(long)]
    config: Option<PathBuf>,
    /// No progress bar or per-iteration lines.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    fields: ConfigOverrides,
}

#[derive(Args, Debug)]
struct ResumeArgs {
    /// Run directory to continue.
    #[arg(long)]
    run: PathBuf,
    /// Train until this many iterations in total (extends a finished run).
    #[arg(long)]
    iterations: Option<usize>,
    /// Compute device for this session.
    #[arg(long)]
    device: Option<String>,
    #[arg(long)]
    quiet: bool,
}

#[derive(Args, Debug)]
struct EvaluateArgs {
    /// Run directory (its newest checkpoint), checkpoint directory or model.safetensors.
    #[arg(long)]
    run: PathBuf,
    /// Which tasks: `test`, `train` or `all`.
    #[arg(long, default_value = "test")]
    tasks: String,
    /// Instead of the run's tasks, this one (its parameters as JSON, e.g. '{"gravity": -5.0}'):
    /// how a policy does away from the tasks it was trained or tested on, such as a
    /// single-task policy on another task.
    #[arg(long, conflicts_with_all = ["tasks", "context_ablation", "cross_matrix"])]
    task: Option<String>,
    /// Evaluation runs per task (default: the run's eval_runs).
    #[arg(long)]
    runs: Option<usize>,
    /// Trajectories with z from the prior that the protocol runs in a task, as its context,
    /// before it infers z (default: the run's eval_prior_trajectories, 2 as in PEARL's
    /// protocol). More of them shows how much the context's choice of formula gains from more
    /// transitions; any study below takes it too.
    #[arg(long)]
    prior_trajectories: Option<usize>,
    /// Seed of the evaluation's RNG (prior z samples, resets).
    #[arg(long, default_value_t = 12345)]
    seed: u64,
    /// Also write the results as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Also report a uniformly random policy on the same tasks (the baseline to beat).
    #[arg(long)]
    random: bool,
    /// Instead of the plain evaluation: score every test task with z from its own posterior,
    /// from the farthest train task's, from the next test task's and from the prior mean, and
    /// report path sets, coefficient spread and the linear probe of z (does the context choose
    /// the formula?). `--json` writes every figure.
    #[arg(long)]
    context_ablation: bool,
    /// With --context-ablation: also draw its returns per test task into this PNG file.
    #[arg(long, requires = "context_ablation")]
    plot: Option<PathBuf>,
    /// Instead of the plain evaluation: score every task of --tasks (test or train) with every
    /// one's z (the runs per cell, tasks x tasks cells), and report how much better each task's own
    /// formula does on it than the task's difficulty and the formula's quality predict (the
    /// diagonal of the additive two-way fit), and how much better the best other formula
    /// does. `--json` writes the matrix.
    #[arg(long, conflicts_with = "context_ablation")]
    cross_matrix: bool,
    #[arg(long, default_value = "cpu")]
    device: String,
}

#[derive(Args, Debug)]
struct CollectArgs {
    /// Run directory, checkpoint directory or model.safetensors.
    #[arg(long)]
    run: PathBuf,
    /// Index of one of the run's test tasks.
    #[arg(long, conflicts_with = "task")]
    test_task: Option<usize>,
    /// Index of one of the run's train tasks.
    #[arg(long, conflicts_with_all = ["task", "test_task"])]
    train_task: Option<usize>,
    /// A task's parameters as JSON, e.g. '{"force_mag": 6.0, "length": 0.75}'.
    #[arg(long)]
    task: Option<String>,
    /// Output file.
    #[arg(long, default_value = "ctx.json")]
    out: PathBuf,
    /// Seed of the prior z samples and resets.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Trajectories to collect (default: the run's eval_prior_trajectories, the evaluation
    /// protocol's 2). A longer context gives a z closer to the task's own; `evaluate
    /// --prior-trajectories N` measures what that is worth to the formula.
    #[arg(long)]
    prior_trajectories: Option<usize>,
    /// Free-text label stored in the file.
    #[arg(long)]
    label: Option<String>,
    #[arg(long, default_value = "cpu")]
    device: String,
}

#[derive(Args, Debug)]
struct ShowArgs {
    #[arg(long)]
    config: Option<PathBuf>,
    #[command(flatten)]
    fields: ConfigOverrides,
}

fn main() {
    csp_train::support::allocator::keep_freed_memory();
    // SAFETY: first thing in `main`, before any other thread exists.
    unsafe { csp_train::support::threads::set_thread_defaults() };
    let cli = Cli::parse();
    let result = match cli.command {
        None => train(cli.train),
        Some(Command::Train(a)) => train(a),
        Some(Command::Resume(a)) => resume(a),
        Some(Command::Evaluate(a)) => evaluate(a),
        Some(Command::CollectContext(a)) => collect(a),
        Some(Command::ShowConfig(a)) => show(a),
        Some(Command::Sweep(a)) => sweep(a),
    };
    if let Err(e) = result {
        eprintln!("csp-train: error: {e:#}");
        std::process::exit(1);
    }
}

fn train(a: TrainArgs) -> Result<()> {
    let Some(out) = a.out else {
        bail!("no run directory: pass --out DIR (see --help)");
    };
    let cfg = resolve(&a.fields, a.config.as_deref())?;
    let mut t = Trainer::create(cfg, &out)?;
    run(&mut t, a.quiet)
}

fn resume(a: ResumeArgs) -> Result<()> {
    let o = ConfigOverrides {
        iterations: a.iterations,
        device: a.device,
        ..Default::default()
    };
    let mut t = Trainer::resume(&a.run, &o)?;
    if !a.quiet {
        eprintln!(
            "resuming {} at iteration {}",
            a.run.display(),
            t.iteration()
        );
    }
    run(&mut t, a.quiet)
}

fn run(t: &mut Trainer, quiet: bool) -> Result<()> {
    t.progress = !quiet;
    t.verbose = !quiet;
    let s = t.run()?;
    println!(
        "{}: {} iterations, {} env steps, {} gradient steps, {:.0} s; last test return {}, train return {}",
        t.run_dir().display(),
        s.iterations,
        s.env_steps,
        s.grad_steps,
        s.wall_s,
        s.last_test_return.map_or("-".into(), |v| format!("{v:.2}")),
        s.last_train_return
            .map_or("-".into(), |v| format!("{v:.2}")),
    );
    if let Some(b) = &s.best {
        println!(
            "selected model (best train-task return, what `evaluate` and csp-export use for this run): \
             the model after {} iterations, train return {:.2}, test return {:.2}",
            b.iteration, b.train_return, b.test_return
        );
    }
    Ok(())
}

/// Prints a study's report (the context ablation, the cross matrix) under the checkpoint it
/// read, and writes the study as JSON to `json` if given.
fn print_study(
    p: &TrainedPolicy,
    tasks: &str,
    report: &str,
    json: Option<&Path>,
    study: &impl serde::Serialize,
) -> Result<()> {
    println!(
        "{} (iteration {}), {tasks}",
        p.source.display(),
        p.iteration
    );
    print!("{report}");
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(study)?;
        csp_train::support::fsutil::write_atomic(path, text.as_bytes())?;
    }
    Ok(())
}

fn evaluate(a: EvaluateArgs) -> Result<()> {
    let dev = device(&a.device)?;
    let p = TrainedPolicy::load(&a.run, &dev)?;
    let family = csp_envs::family(&p.config.env)?;
    let runs = a.runs.unwrap_or(p.config.eval_runs);
    let given: Vec<csp_envs::Task> = match &a.task {
        Some(json) => {
            let task = serde_json::from_str(json)
                .with_context(|| format!("--task: expected a JSON object, got `{json}`"))?;
            // Refused before anything is printed: the family names the bad field.
            family.make_env()?.set_task(&task)?;
            vec![task]
        }
        None => Vec::new(),
    };
    let sets: Vec<(&str, &Vec<csp_envs::Task>)> = match a.tasks.as_str() {
        _ if a.task.is_some() => vec![("given", &given)],
        "test" => vec![("test", &p.tasks.test)],
        "train" => vec![("train", &p.tasks.train)],
        "all" => vec![("train", &p.tasks.train), ("test", &p.tasks.test)],
        other => bail!("--tasks: expected test, train or all, got `{other}`"),
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(a.seed);
    let mut protocol = p.protocol(family.as_ref(), runs);
    if let Some(n) = a.prior_trajectories {
        if n == 0 && p.model.is_contextual() {
            bail!("--prior-trajectories: expected at least 1 (z is inferred from them), got 0");
        }
        protocol.n_prior = n;
    }
    // Said where it is not the run's own protocol.
    let prior = match a.prior_trajectories {
        Some(n) => format!(", {n} prior trajectories"),
        None => String::new(),
    };
    if a.cross_matrix {
        let [(name, tasks)] = sets[..] else {
            bail!("--cross-matrix: one task set at a time (--tasks test or train)");
        };
        let m = csp_train::inference::cross::cross_matrix(&protocol, tasks, &mut rng)?;
        let tasks = format!("{} {name} tasks{prior}", tasks.len());
        return print_study(&p, &tasks, &m.report(), a.json.as_deref(), &m);
    }
    if a.context_ablation {
        let r = csp_train::inference::ablation::context_ablation(&protocol, &p.tasks, &mut rng)?;
        if let Some(path) = &a.plot {
            let title = format!("{}: context ablation", p.config.env);
            csp_train::run::plots::ablation_chart(path, &title, &r)?;
        }
        let tasks = format!("{} test tasks{prior}", p.tasks.test.len());
        return print_study(&p, &tasks, &r.report(), a.json.as_deref(), &r);
    }
    let mut json = serde_json::Map::new();
    json.insert("checkpoint".into(), p.source.display().to_string().into());
    json.insert("iteration".into(), p.iteration.into());
    json.insert("runs_per_task".into(), runs.into());
    json.insert("prior_trajectories".into(), protocol.n_prior.into());
    println!(
        "{} (iteration {}), {runs} run(s) per task{prior}, deployed policy",
        p.source.display(),
        p.iteration
    );
    for (name, tasks) in sets {
        let s = evaluate_tasks(&protocol, tasks, &mut rng)?;
        for (i, (t, r)) in tasks.iter().zip(&s.per_task).enumerate() {
            println!("  {name} task {i:2} {}: {r:.2}", serde_json::to_string(t)?);
        }
        println!(
            "  {name} mean return: {:.2} (kept paths {:.1})",
            s.mean_return, s.mean_kept_paths
        );
        if a.random {
            let r = csp_train::rollout::evaluate::random_policy_return(
                family.as_ref(),
                tasks,
                runs,
                &mut rng,
            )?;
            println!("  {name} random policy mean return: {r:.2}");
            json.insert(format!("{name}_random"), r.into());
        }
        json.insert(
            name.into(),
            serde_json::json!({"mean_return": s.mean_return, "per_task": s.per_task, "mean_kept_paths": s.mean_kept_paths}),
        );
    }
    if let Some(path) = a.json {
        csp_train::support::fsutil::write_atomic(
            &path,
            serde_json::to_string_pretty(&json)?.as_bytes(),
        )?;
    }
    Ok(())
}

fn collect(a: CollectArgs) -> Result<()> {
    let dev = device(&a.device)?;
    let model = CspModel::load(&a.run, &dev)?;
    let (task, label) = match (a.test_task, a.train_task, &a.task) {
        (Some(i), None, None) => {
            let t = model.test_tasks();
            let task = t
                .get(i)
                .cloned()
                .with_context(|| format!("--test-task {i}: the run has {} test tasks", t.len()))?;
            (task, format!("test task {i}"))
        }
        (None, Some(i), None) => {
            let t = model.train_tasks();
            let task = t.get(i).cloned().with_context(|| {
                format!("--train-task {i}: the run has {} train tasks", t.len())
            })?;
            (task, format!("train task {i}"))
        }
        (None, None, Some(json)) => (
            serde_json::from_str(json)
                .with_context(|| format!("--task: expected a JSON object, got `{json}`"))?,
            "given task".to_string(),
        ),
        _ => bail!("choose the task with one of --test-task N, --train-task N or --task JSON"),
    };
    if a.prior_trajectories == Some(0) {
        bail!("--prior-trajectories: expected at least 1, got 0");
    }
    let n_prior = a
        .prior_trajectories
        .unwrap_or(model.config().eval_prior_trajectories);
    let mut ctx: ContextFile = collect_longer_context(&model, &task, a.seed, n_prior)?;
    // An absolute path and the model's digest: the context is read from other directories.
    ctx.name_model(&a.run, &a.out)?;
    ctx.label = Some(a.label.unwrap_or(label));
    ctx.save(Path::new(&a.out))?;
    println!(
        "{}: {} transitions of {}",
        a.out.display(),
        ctx.transitions.len(),
        serde_json::to_string(&task)?
    );
    Ok(())
}

fn show(a: ShowArgs) -> Result<()> {
    let cfg = resolve(&a.fields, a.config.as_deref())?;
    print!("{}", cfg.to_toml()?);
    Ok(())
}

fn sweep(a: SweepArgs) -> Result<()> {
    match a.command {
        SweepCommand::List(a) => {
            let m = Matrix::from_args(&a.matrix)?;
            for r in m.runs() {
                println!(
                    "{}\t{}\t{}\t{}\t{}",
                    r.index,
                    r.family,
                    r.policy.name(),
                    r.seed,
                    r.dir.display()
                );
            }
            Ok(())
        }
        SweepCommand::Run(a) => {
            let m = Matrix::from_args(&a.matrix)?;
            let r = m.run(a.index)?;
            let (mut t, start) = csp_train::run::sweep::train_or_resume(&m, &r)?;
            let what = format!(
                "run {} ({} {} seed {})",
                r.index,
                r.family,
                r.policy.name(),
                r.seed
            );
            match start {
                Start::New => eprintln!("{what}: training into {}", r.dir.display()),
                Start::Resumed(at) => eprintln!(
                    "{what}: resuming {} at iteration {at} of {}",
                    r.dir.display(),
                    t.cfg.iterations
                ),
            }
            run(&mut t, a.quiet)
        }
        SweepCommand::Slurm(a) => sweep_slurm(a),
    }
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("making {} absolute", p.display()))
}

fn sweep_slurm(a: SweepSlurmArgs) -> Result<()> {
    let m = Matrix::from_args(&a.matrix)?;
    if a.cpus == 0 || a.max_parallel == Some(0) {
        bail!("--cpus and --max-parallel must be at least 1");
    }
    // A family this build cannot train (MuJoCo without the feature) fails here, not on the
    // cluster.
    for f in &m.families {
        csp_envs::family(f).with_context(|| format!("--families: {f}"))?;
    }
    let bin_dir = match &a.bin_dir {
        Some(d) => absolute(d)?,
        None => std::env::current_exe()
            .context("finding this csp-train binary")?
            .parent()
            .context("this csp-train binary has no directory")?
            .to_path_buf(),
    };
    let bins: Vec<PathBuf> = ["csp-train", "csp-results"]
        .iter()
        .map(|b| bin_dir.join(b))
        .collect();
    for b in &bins {
        if !b.is_file() {
            bail!(
                "{} is missing: build both binaries (cargo build --release -p csp-train \
                 -p csp-results --features mujoco) or name their directory with --bin-dir",
                b.display()
            );
        }
    }
    let out = absolute(&a.out)?;
    std::fs::create_dir_all(out.join("logs"))
        .with_context(|| format!("creating {}", out.join("logs").display()))?;
    // The jobs read a copy: editing the file later does not change a submitted sweep.
    let config = match &m.config_file {
        Some(src) => {
            let ext = src.extension().and_then(|e| e.to_str()).unwrap_or("json");
            let dst = out.join(format!("overrides.{ext}"));
            if absolute(src)? != dst {
                std::fs::copy(src, &dst)
                    .with_context(|| format!("copying {} to {}", src.display(), dst.display()))?;
            }
            Some(dst)
        }
        None => None,
    };
    let o = SlurmOptions {
        root: absolute(&m.root)?,
        results_out: match &a.results_out {
            Some(d) => absolute(d)?,
            None => out.join("results"),
        },
        results_args: a
            .results_args
            .as_deref()
            .unwrap_or("")
            .split_whitespace()
            .map(String::from)
            .collect(),
        csp_train: bins[0].clone(),
        csp_results: bins[1].clone(),
        config,
        cpus: a.cpus,
        max_parallel: a.max_parallel,
        partition: a.partition,
        time: a.time,
        mem: a.mem,
        extra: a.sbatch,
        out: out.clone(),
    };
    let s = csp_train::run::sweep::slurm_scripts(&m, &o);
    for (name, text) in [
        ("sweep.sbatch", &s.sweep),
        ("results.sbatch", &s.results),
        ("submit.sh", &s.submit),
    ] {
        let path = out.join(name);
        csp_train::support::fsutil::write_atomic(&path, text.as_bytes())?;
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755))
            .with_context(|| format!("making {} executable", path.display()))?;
    }
    println!(
        "{}: sweep.sbatch ({} runs into {}), results.sbatch (table in {}), submit.sh\n\
         submit with: bash {}",
        out.display(),
        m.runs().len(),
        o.root.display(),
        o.results_out.display(),
        out.join("submit.sh").display()
    );
    Ok(())
}
