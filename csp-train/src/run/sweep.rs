//! The results matrix as one sweep: families x actors x seeds in one setting, each run in its
//! own directory, defined once for every way of running it.
//!
//! [`Matrix::runs`] is the ordered list of runs; its index is what `csp-train sweep run --index
//! I` trains (or resumes), what `tools/run_matrix.sh` iterates over on one machine, and what a
//! Slurm job array's `SLURM_ARRAY_TASK_ID` names on a cluster ([`slurm_scripts`]). A run lives
//! in `ROOT/<family>/<policy>/seed<S>`, the layout `csp-results` reads.
//!
//! Running an index twice is safe: a directory that holds a run is resumed from its newest
//! checkpoint (a finished run returns at once), so a requeued or restarted job continues
//! where the killed one stopped, with the same result as an uninterrupted run.

use crate::config::{ConfigOverrides, PolicyKind, Setting, TrainConfig, read_overrides, resolve};
use anyhow::{Context, Result, bail};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The matrix on the command line (`csp-train sweep list|run|slurm`).
#[derive(Clone, Debug, clap::Args)]
pub struct MatrixArgs {
    /// Task families, comma-separated [default: all six]
    #[arg(long, value_delimiter = ',', value_name = "NAMES")]
    pub families: Vec<String>,
    /// Actors, comma-separated: `symbolic` (CSP) and/or `mlp` (PEARL)
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "symbolic,mlp"
    )]
    pub policies: Vec<PolicyKind>,
    /// Seeds, comma-separated
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0,1,2",
        value_name = "SEEDS"
    )]
    pub seeds: Vec<u64>,
    /// Defaults table of every run: `cpu`, `cpu-long` or `paper`
    #[arg(long, value_enum, default_value = "cpu")]
    pub setting: Setting,
    /// Compute device of every run [default: `cuda` for the paper setting, else `cpu`]
    #[arg(long)]
    pub device: Option<String>,
    /// Directory of the run directories, `ROOT/<family>/<policy>/seed<S>`
    /// [default: runs/matrix, or runs/matrix-paper for the paper setting]
    #[arg(long, value_name = "ROOT")]
    pub root: Option<PathBuf>,
    /// TOML or JSON file of configuration fields applied to every run (e.g. fewer
    /// iterations); it may not set env, policy, seed, setting or device, which the matrix sets
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// A results matrix: every family x actor x seed in one setting.
#[derive(Clone, Debug, PartialEq)]
pub struct Matrix {
    pub families: Vec<String>,
    pub policies: Vec<PolicyKind>,
    pub seeds: Vec<u64>,
    pub setting: Setting,
    pub device: String,
    pub root: PathBuf,
    /// The file the overrides came from, if any (a generated batch script names it).
    pub config_file: Option<PathBuf>,
    /// Fields applied to every run (from `config_file`).
    pub overrides: ConfigOverrides,
}

/// One run of a [`Matrix`].
#[derive(Clone, Debug, PartialEq)]
pub struct SweepRun {
    /// Position in [`Matrix::runs`] (a job array's task index).
    pub index: usize,
    pub family: String,
    pub policy: PolicyKind,
    pub seed: u64,
    /// The run directory, `ROOT/<family>/<policy>/seed<S>`.
    pub dir: PathBuf,
}

impl Matrix {
    /// The matrix the flags describe (reads `--config`), checked with [`Matrix::validate`].
    pub fn from_args(a: &MatrixArgs) -> Result<Matrix> {
        let families = if a.families.is_empty() {
            csp_envs::FAMILY_NAMES.map(String::from).to_vec()
        } else {
            a.families.clone()
        };
        let overrides = match &a.config {
            Some(p) => read_overrides(p)?,
            None => ConfigOverrides::default(),
        };
        let m = Matrix {
            families,
            policies: a.policies.clone(),
            seeds: a.seeds.clone(),
            setting: a.setting,
            device: a.device.clone().unwrap_or_else(|| match a.setting {
                Setting::Paper => "cuda".into(),
                Setting::Cpu | Setting::CpuLong => "cpu".into(),
            }),
            root: a.root.clone().unwrap_or_else(|| match a.setting {
                Setting::Paper => "runs/matrix-paper".into(),
                Setting::CpuLong => "runs/matrix-long".into(),
                Setting::Cpu => "runs/matrix".into(),
            }),
            config_file: a.config.clone(),
            overrides,
        };
        m.validate()?;
        Ok(m)
    }

    /// Refuses empty or repeated lists, unknown families, an overrides file that sets what the
    /// matrix sets, and any run whose configuration does not resolve.
    pub fn validate(&self) -> Result<()> {
        for (name, len) in [
            ("--families", self.families.len()),
            ("--policies", self.policies.len()),
            ("--seeds", self.seeds.len()),
        ] {
            if len == 0 {
                bail!("{name}: the matrix needs at least one");
            }
        }
        fn no_repeats<T: PartialEq + std::fmt::Debug>(name: &str, v: &[T]) -> Result<()> {
            for (i, x) in v.iter().enumerate() {
                if v[..i].contains(x) {
                    bail!("{name}: {x:?} is given twice");
                }
            }
            Ok(())
        }
        no_repeats("--families", &self.families)?;
        no_repeats("--policies", &self.policies)?;
        no_repeats("--seeds", &self.seeds)?;
        let o = &self.overrides;
        let set_by_matrix = [
            ("env", o.env.is_some()),
            ("policy", o.policy.is_some()),
            ("seed", o.seed.is_some()),
            ("setting", o.setting.is_some()),
            ("device", o.device.is_some()),
        ];
        for (field, set) in set_by_matrix {
            if set {
                let file = self
                    .config_file
                    .as_ref()
                    .map_or("the overrides".into(), |p| p.display().to_string());
                bail!(
                    "{file} sets `{field}`, which the matrix sets per run; use --families, \
                     --policies, --seeds, --setting or --device instead"
                );
            }
        }
        for run in self.runs() {
            self.config(&run)
                .with_context(|| format!("run {} ({})", run.index, run.dir.display()))?;
        }
        Ok(())
    }

    /// Every run, in order: family, then actor, then seed.
    pub fn runs(&self) -> Vec<SweepRun> {
        let mut runs = Vec::new();
        for family in &self.families {
            for &policy in &self.policies {
                for &seed in &self.seeds {
                    runs.push(SweepRun {
                        index: runs.len(),
                        family: family.clone(),
                        policy,
                        seed,
                        dir: self
                            .root
                            .join(family)
                            .join(policy.name())
                            .join(format!("seed{seed}")),
                    });
                }
            }
        }
        runs
    }

    /// Run `index`, or an error naming how many there are.
    pub fn run(&self, index: usize) -> Result<SweepRun> {
        let runs = self.runs();
        let n = runs.len();
        runs.into_iter().nth(index).with_context(|| {
            format!(
                "--index {index}: the matrix has {n} runs (indices 0 to {})",
                n - 1
            )
        })
    }

    /// The resolved configuration of `run`: the family's setting, the overrides, then the
    /// matrix's family, actor, seed and device.
    pub fn config(&self, run: &SweepRun) -> Result<TrainConfig> {
        let per_run = ConfigOverrides {
            env: Some(run.family.clone()),
            policy: Some(run.policy),
            seed: Some(run.seed),
            setting: Some(self.setting),
            device: Some(self.device.clone()),
            ..Default::default()
        };
        resolve(&self.overrides.clone().merged(&per_run), None)
    }

    /// The flags that give this matrix back (`csp-train sweep run` in a batch script), with
    /// `config` standing for the overrides file.
    pub fn cli_args(&self, config: Option<&Path>) -> Vec<String> {
        let join = |v: Vec<String>| v.join(",");
        let mut a = vec![
            "--families".to_string(),
            join(self.families.clone()),
            "--policies".into(),
            join(self.policies.iter().map(|&p| p.name().into()).collect()),
            "--seeds".into(),
            join(self.seeds.iter().map(u64::to_string).collect()),
            "--setting".into(),
            self.setting.name().into(),
            "--device".into(),
            self.device.clone(),
            "--root".into(),
            self.root.display().to_string(),
        ];
        if let Some(c) = config {
            a.extend(["--config".into(), c.display().to_string()]);
        }
        a
    }
}

/// What [`train_or_resume`] did.
#[derive(Debug, PartialEq, Eq)]
pub enum Start {
    /// The directory held no run: a new one was created.
    New,
    /// The directory held a run, reopened at this many completed iterations.
    Resumed(usize),
}

/// The trainer of `run`: a new run, or the run its directory holds, reopened at its newest
/// checkpoint and set to the matrix's iterations and device. A directory holding a run of
/// another family, actor, seed or setting is an error (a mixed-up ROOT).
pub fn train_or_resume(
    m: &Matrix,
    run: &SweepRun,
) -> Result<(crate::run::trainer::Trainer, Start)> {
    let cfg = m.config(run)?;
    let saved_path = run.dir.join("config.toml");
    if !saved_path.exists() {
        let t = crate::run::trainer::Trainer::create(cfg, &run.dir)?;
        return Ok((t, Start::New));
    }
    let saved = TrainConfig::load(&saved_path)?;
    let ours = (&cfg.env, cfg.policy, cfg.seed, cfg.setting);
    let theirs = (&saved.env, saved.policy, saved.seed, saved.setting);
    if ours != theirs {
        bail!(
            "{} holds a run of {} {} seed {} ({} setting), not run {index} of the matrix ({} {} \
             seed {}, {} setting): choose another --root",
            run.dir.display(),
            saved.env,
            saved.policy.name(),
            saved.seed,
            saved.setting.name(),
            cfg.env,
            cfg.policy.name(),
            cfg.seed,
            cfg.setting.name(),
            index = run.index,
        );
    }
    let o = ConfigOverrides {
        iterations: Some(cfg.iterations),
        device: Some(cfg.device.clone()),
        ..Default::default()
    };
    let t = crate::run::trainer::Trainer::resume(&run.dir, &o)?;
    let at = t.iteration();
    Ok((t, Start::Resumed(at)))
}

/// Options of the generated Slurm scripts (`csp-train sweep slurm`).
#[derive(Clone, Debug, PartialEq)]
pub struct SlurmOptions {
    /// Directory of the scripts, the copied overrides file and `logs/` (absolute).
    pub out: PathBuf,
    /// The `csp-train` and `csp-results` binaries the jobs run (absolute).
    pub csp_train: PathBuf,
    pub csp_results: PathBuf,
    /// The matrix's ROOT, absolute (cluster nodes share the filesystem, not the directory).
    pub root: PathBuf,
    /// The overrides file as the jobs read it (absolute), if any.
    pub config: Option<PathBuf>,
    /// CPUs per run: `--cpus-per-task` and every thread variable.
    pub cpus: usize,
    /// Most array tasks running at once (`--array=0-N%K`).
    pub max_parallel: Option<usize>,
    pub partition: Option<String>,
    pub time: Option<String>,
    pub mem: Option<String>,
    /// More `#SBATCH` options for both jobs (`--account=lab`, `--qos=long`).
    pub extra: Vec<String>,
    /// Where csp-results writes the table (absolute).
    pub results_out: PathBuf,
    /// More csp-results arguments (e.g. `--runs-per-task 1`).
    pub results_args: Vec<String>,
}

/// The generated files: the job array, the results job and the script that submits both.
#[derive(Clone, Debug, PartialEq)]
pub struct SlurmScripts {
    /// `sweep.sbatch`: one array task per run.
    pub sweep: String,
    /// `results.sbatch`: csp-results over ROOT, after the array.
    pub results: String,
    /// `submit.sh`: `sbatch` both, the second with `--dependency=afterany:<array>`.
    pub submit: String,
}

/// `s` quoted for bash (single quotes unless it is plainly safe).
pub fn sh_quote(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./,=:+%@".contains(c));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

fn sh_words(words: &[String]) -> String {
    words
        .iter()
        .map(|w| sh_quote(w))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The thread variables of a job with `cpus` CPUs: matrix products on all of them (rayon),
/// candle's elementwise ops on one (see [`crate::support::threads`]), and any OpenMP/BLAS library
/// limited likewise. Fixed numbers, not `$SLURM_CPUS_PER_TASK`: a requeued run resumes with
/// the threads it started with.
fn thread_exports(cpus: usize) -> String {
    format!(
        "export RAYON_NUM_THREADS={cpus} CANDLE_NUM_THREADS=1 OMP_NUM_THREADS={cpus} \
         MKL_NUM_THREADS={cpus} OPENBLAS_NUM_THREADS={cpus}\n"
    )
}

fn common_directives(s: &mut String, o: &SlurmOptions) {
    for (flag, v) in [
        ("partition", &o.partition),
        ("time", &o.time),
        ("mem", &o.mem),
    ] {
        if let Some(v) = v {
            let _ = writeln!(s, "#SBATCH --{flag}={v}");
        }
    }
    for e in &o.extra {
        let _ = writeln!(s, "#SBATCH {e}");
    }
}

/// The batch scripts of matrix `m` (see [`SlurmScripts`]).
pub fn slurm_scripts(m: &Matrix, o: &SlurmOptions) -> SlurmScripts {
    let runs = m.runs();
    let n = runs.len();
    let logs = o.out.join("logs");
    let abs = Matrix {
        root: o.root.clone(),
        ..m.clone()
    };
    let array = match o.max_parallel {
        Some(k) => format!("0-{}%{k}", n - 1),
        None => format!("0-{}", n - 1),
    };

    let mut s = String::new();
    s.push_str("#!/bin/bash\n");
    let _ = writeln!(
        s,
        "# The results matrix as a Slurm job array, one task per run ({n} runs, {} setting).",
        m.setting.name()
    );
    s.push_str(
        "# Written by `csp-train sweep slurm`; submit it with submit.sh next to it. A task killed\n\
         # by preemption or `scontrol requeue` is queued again and resumes its run from the\n\
         # newest checkpoint (checkpoints are written whole or not at all, so no signal is\n\
         # needed); a finished run returns at once.\n#\n# index  run directory\n",
    );
    for r in &runs {
        let _ = writeln!(
            s,
            "# {:>5}  {}",
            r.index,
            o.root
                .join(r.dir.strip_prefix(&m.root).unwrap_or(&r.dir))
                .display()
        );
    }
    s.push_str("#SBATCH --job-name=csp-sweep\n");
    let _ = writeln!(s, "#SBATCH --array={array}");
    s.push_str("#SBATCH --ntasks=1\n");
    let _ = writeln!(s, "#SBATCH --cpus-per-task={}", o.cpus);
    if m.device.starts_with("cuda") {
        s.push_str("#SBATCH --gres=gpu:1\n");
    }
    let _ = writeln!(s, "#SBATCH --output={}", logs.join("run-%a.log").display());
    s.push_str("#SBATCH --open-mode=append\n#SBATCH --requeue\n");
    common_directives(&mut s, o);
    s.push_str("set -euo pipefail\n");
    s.push_str(&thread_exports(o.cpus));
    s.push_str(
        "echo \"== run $SLURM_ARRAY_TASK_ID: job $SLURM_JOB_ID on $(hostname), \
         start ${SLURM_RESTART_COUNT:-0}, $(date -u +%FT%TZ)\"\n",
    );
    let mut cmd = vec![
        o.csp_train.display().to_string(),
        "sweep".into(),
        "run".into(),
    ];
    cmd.extend(abs.cli_args(o.config.as_deref()));
    cmd.push("--quiet".into());
    let _ = writeln!(
        s,
        "exec {} --index \"$SLURM_ARRAY_TASK_ID\"",
        sh_words(&cmd)
    );

    let mut r = String::new();
    r.push_str("#!/bin/bash\n");
    r.push_str(
        "# The results table of the sweep: csp-results over the run directories, submitted by\n\
         # submit.sh to start once every task of the array has ended (afterany: a failed run is\n\
         # listed and left out, not a reason to skip the table).\n",
    );
    r.push_str("#SBATCH --job-name=csp-results\n#SBATCH --ntasks=1\n");
    let _ = writeln!(r, "#SBATCH --cpus-per-task={}", o.cpus);
    let _ = writeln!(r, "#SBATCH --output={}", logs.join("results.log").display());
    r.push_str("#SBATCH --open-mode=append\n");
    common_directives(&mut r, o);
    r.push_str("set -euo pipefail\n");
    r.push_str(&thread_exports(o.cpus));
    let mut cmd = vec![
        o.csp_results.display().to_string(),
        o.root.display().to_string(),
        "--out".into(),
        o.results_out.display().to_string(),
    ];
    cmd.extend(o.results_args.iter().cloned());
    let _ = writeln!(r, "exec {}", sh_words(&cmd));

    let here = sh_quote(&o.out.display().to_string());
    let submit = format!(
        "#!/bin/bash\n\
         # Submits the sweep's job array, then the results job that runs when the array has ended.\n\
         # Prints both job ids and writes them to {jobs}.\n\
         set -euo pipefail\n\
         dir={here}\n\
         mkdir -p \"$dir/logs\"\n\
         array=$(sbatch --parsable \"$dir/sweep.sbatch\")\n\
         array=${{array%%;*}}\n\
         results=$(sbatch --parsable --dependency=afterany:\"$array\" \"$dir/results.sbatch\")\n\
         results=${{results%%;*}}\n\
         printf 'array %s\\nresults %s\\n' \"$array\" \"$results\" >\"$dir/jobs\"\n\
         echo \"job array $array: {n} runs (logs: $dir/logs/run-<index>.log)\"\n\
         echo \"job $results: the results table in {table} once the array has ended\"\n",
        jobs = o.out.join("jobs").display(),
        table = o.results_out.display(),
    );
    SlurmScripts {
        sweep: s,
        results: r,
        submit,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        m: MatrixArgs,
    }

    fn matrix(args: &[&str]) -> Result<Matrix> {
        let cli = Cli::try_parse_from(std::iter::once("t").chain(args.iter().copied()))?;
        Matrix::from_args(&cli.m)
    }

    #[test]
    fn the_default_matrix_is_the_results_table() {
        let m = matrix(&[]).unwrap();
        let runs = m.runs();
        assert_eq!(runs.len(), 36);
        assert_eq!(m.root, Path::new("runs/matrix"));
        assert_eq!(m.device, "cpu");
        // Family, then actor, then seed; the index is the position.
        assert_eq!(
            runs[0].dir,
            Path::new("runs/matrix/cartpole-fl-ood/symbolic/seed0")
        );
        assert_eq!(
            runs[4].dir,
            Path::new("runs/matrix/cartpole-fl-ood/mlp/seed1")
        );
        assert_eq!(
            runs[35].dir,
            Path::new("runs/matrix/cheetah-vel-ood/mlp/seed2")
        );
        assert!(runs.iter().enumerate().all(|(i, r)| r.index == i));
        let c = m.config(&runs[4]).unwrap();
        assert_eq!(
            (c.env.as_str(), c.policy, c.seed, c.setting),
            ("cartpole-fl-ood", PolicyKind::Mlp, 1, Setting::Cpu)
        );
        let err = m.run(36).unwrap_err().to_string();
        assert!(err.contains("36 runs"), "{err}");
    }

    #[test]
    fn overrides_reach_every_run_and_may_not_set_what_the_matrix_sets() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("tiny.toml");
        std::fs::write(&file, "iterations = 3\ntrain_steps_per_iteration = 7\n").unwrap();
        let f = file.to_str().unwrap();
        let m = matrix(&[
            "--families",
            "cartpole-fl-ood",
            "--seeds",
            "4,5",
            "--config",
            f,
        ])
        .unwrap();
        assert_eq!(m.runs().len(), 4);
        for r in m.runs() {
            let c = m.config(&r).unwrap();
            assert_eq!((c.iterations, c.train_steps_per_iteration), (3, 7));
        }
        std::fs::write(&file, "seed = 3\n").unwrap();
        let err = matrix(&["--config", f]).unwrap_err().to_string();
        assert!(err.contains("`seed`"), "{err}");
        let err = matrix(&["--families", "pong"]).unwrap_err();
        assert!(
            format!("{err:#}").contains("unknown task family `pong`"),
            "{err:#}"
        );
        let err = matrix(&["--seeds", "1,1"]).unwrap_err().to_string();
        assert!(err.contains("twice"), "{err}");
    }

    #[test]
    fn the_command_line_of_a_matrix_gives_it_back() {
        let m = matrix(&[
            "--families",
            "hopper-params,cartpole-fl-ood",
            "--policies",
            "mlp",
            "--seeds",
            "2,0",
            "--setting",
            "paper",
            "--root",
            "/data/my runs",
        ])
        .unwrap();
        let args = m.cli_args(None);
        let back = matrix(&args.iter().map(String::as_str).collect::<Vec<_>>()).unwrap();
        assert_eq!(back, m);
        assert_eq!(m.device, "cuda");
        assert_eq!(
            m.runs()[1].dir,
            Path::new("/data/my runs/hopper-params/mlp/seed0")
        );
    }

    fn options(m: &Matrix, cpus: usize) -> SlurmOptions {
        SlurmOptions {
            out: "/shared/sweep".into(),
            csp_train: "/opt/csp/bin/csp-train".into(),
            csp_results: "/opt/csp/bin/csp-results".into(),
            root: Path::new("/shared").join(&m.root),
            config: Some("/shared/sweep/overrides.toml".into()),
            cpus,
            max_parallel: None,
            partition: None,
            time: Some("2-00:00:00".into()),
            mem: None,
            extra: vec!["--account=lab".into()],
            results_out: "/shared/results".into(),
            results_args: vec!["--runs-per-task".into(), "1".into()],
        }
    }

    #[test]
    fn the_paper_setting_asks_for_one_gpu_per_run_and_runs_on_cuda() {
        let m = matrix(&["--setting", "paper"]).unwrap();
        let s = slurm_scripts(&m, &options(&m, 4));
        let sweep = &s.sweep;
        for line in [
            "#SBATCH --array=0-35\n",
            "#SBATCH --gres=gpu:1\n",
            "#SBATCH --cpus-per-task=4\n",
            "#SBATCH --requeue\n",
            "#SBATCH --open-mode=append\n",
            "#SBATCH --output=/shared/sweep/logs/run-%a.log\n",
            "#SBATCH --time=2-00:00:00\n",
            "#SBATCH --account=lab\n",
            "export RAYON_NUM_THREADS=4 CANDLE_NUM_THREADS=1 OMP_NUM_THREADS=4",
            "#    35  /shared/runs/matrix-paper/cheetah-vel-ood/mlp/seed2\n",
        ] {
            assert!(sweep.contains(line), "{line:?} missing from\n{sweep}");
        }
        let exec = sweep.lines().find(|l| l.starts_with("exec ")).unwrap();
        assert!(
            exec.starts_with("exec /opt/csp/bin/csp-train sweep run --families "),
            "{exec}"
        );
        for part in [
            "--setting paper",
            "--device cuda",
            "--root /shared/runs/matrix-paper",
            "--config /shared/sweep/overrides.toml",
            "--index \"$SLURM_ARRAY_TASK_ID\"",
        ] {
            assert!(exec.contains(part), "{part:?} missing from {exec}");
        }
        assert!(s.results.contains(
            "exec /opt/csp/bin/csp-results /shared/runs/matrix-paper --out /shared/results --runs-per-task 1\n"
        ));
        assert!(!s.results.contains("--gres"), "{}", s.results);
        assert!(
            s.submit
                .contains("--dependency=afterany:\"$array\" \"$dir/results.sbatch\"")
        );
        assert!(s.submit.contains("sbatch --parsable \"$dir/sweep.sbatch\""));
    }

    #[test]
    fn the_cpu_setting_pins_threads_and_asks_for_no_gpu() {
        let m = matrix(&["--families", "cartpole-fl-ood", "--seeds", "0"]).unwrap();
        let mut o = options(&m, 2);
        o.max_parallel = Some(1);
        let s = slurm_scripts(&m, &o);
        assert!(s.sweep.contains("#SBATCH --array=0-1%1\n"), "{}", s.sweep);
        assert!(!s.sweep.contains("--gres"));
        assert!(s.sweep.contains("--device cpu"));
        assert!(
            s.sweep
                .contains("export RAYON_NUM_THREADS=2 CANDLE_NUM_THREADS=1")
        );
    }

    #[test]
    fn a_run_is_trained_then_resumed_and_a_foreign_run_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        // The test configuration as an overrides file, less what the matrix sets.
        let tiny = crate::config::family_defaults("cartpole-fl-ood", Setting::Cpu)
            .unwrap()
            .shrunk_for_tests();
        let mut table: toml::Table = toml::from_str(&tiny.to_toml().unwrap()).unwrap();
        for key in ["env", "policy", "seed", "setting", "device"] {
            table.remove(key);
        }
        table.insert("iterations".into(), 1.into());
        let file = dir.path().join("tiny.toml");
        std::fs::write(&file, toml::to_string(&table).unwrap()).unwrap();
        let root = dir.path().join("runs");
        let (root, file) = (root.to_str().unwrap(), file.to_str().unwrap());
        let args = ["--families", "cartpole-fl-ood", "--seeds", "0"];
        let mlp = [
            &args[..],
            &["--policies", "mlp", "--root", root, "--config", file],
        ]
        .concat();
        let m = matrix(&mlp).unwrap();
        let run = m.run(0).unwrap();
        let (mut t, start) = train_or_resume(&m, &run).unwrap();
        assert_eq!(start, Start::New);
        (t.progress, t.verbose) = (false, false);
        t.run().unwrap();
        // Again: the run is reopened where it ended, and has nothing left to train.
        let (t, start) = train_or_resume(&m, &run).unwrap();
        assert_eq!(start, Start::Resumed(1));
        assert_eq!(t.iteration(), t.cfg.iterations);
        // A directory holding another run (here: the mlp run where the symbolic one goes).
        let symbolic = [
            &args[..],
            &["--policies", "symbolic", "--root", root, "--config", file],
        ]
        .concat();
        let s = matrix(&symbolic).unwrap();
        let other = s.run(0).unwrap();
        std::fs::create_dir_all(&other.dir).unwrap();
        std::fs::copy(run.dir.join("config.toml"), other.dir.join("config.toml")).unwrap();
        let err = train_or_resume(&s, &other).err().unwrap().to_string();
        assert!(
            err.contains("holds a run of cartpole-fl-ood mlp seed 0"),
            "{err}"
        );
    }

    #[test]
    fn shell_words_are_quoted_where_needed() {
        assert_eq!(sh_quote("/a/b-c_d.toml"), "/a/b-c_d.toml");
        assert_eq!(sh_quote("my runs"), "'my runs'");
        assert_eq!(sh_quote("it's"), r"'it'\''s'");
        assert_eq!(sh_quote(""), "''");
    }
}
