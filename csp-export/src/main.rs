//! `csp-export`: a trained CSP run and a task context in, a verified closed-form policy out.
//! See `csp-export --help` and the crate's README for formats, thresholds and exit codes.

use anyhow::{Context, Result, anyhow};
use clap::{Parser, ValueEnum};
use csp_export::export::{Digits, ExportError, ExportOptions, Exported, export_task};
use csp_export::print::c::{self, COptions};
use csp_export::print::rust::RustOptions;
use csp_export::print::{self, Format, PrintOptions};
use csp_export::prune::{DEFAULT_MAX_NODES, DEFAULT_MIN_WEIGHT, PruneError, PruneOptions};
use csp_export::stats::{self, TaskStats};
use csp_export::verify::DEFAULT_TOLERANCE;
use csp_export::{context, reprint};
use csp_train::CspModel;
use csp_train::support::fsutil::write_atomic_in_existing_dir as write_atomic;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

const ABOUT: &str = "Turns a trained CSP run and a task context into a verified closed-form policy";

const LONG_ABOUT: &str = "\
Turns a trained CSP run and a task context into a verified closed-form policy.

  csp-export --task ctx.json > policy.rs

reads the context file written by `csp-train collect-context`, loads the run it names (or
--model), infers z (the encoder's posterior mean of the context's transitions, or the z the file
gives), keeps the paths with selection probability p > 0.5 whose weight is above --min-weight,
simplifies the formulas (exactly, on the observation box), verifies them against the trained
network's own forward pass on thousands of states, and prints them. Nothing is written unless
verification passes.

With --policy FILE an existing policy (csp-runtime's text or JSON format, e.g. one edited by
hand) is printed in another format instead, with no model: `csp-export --policy p.txt -o p.rs`.

The Rust module (the default format) is the formulas as functions calling the `csp-kernels`
crate (no_std, no allocation: csp-runtime's operators and float kernels, so the actions are the
runtime's to the bit); --standalone writes those into the file instead, which then needs only
`core` and `libm`.

`--format c` (or `-o policy.h`) prints a header-only C99 policy, also valid C++:
`csp_policy_act(const double *obs, double *action)` and `csp_policy_act_f32` (float), equal to
csp-runtime's evaluation bit for bit; --c-prefix renames them for a second policy in the same
translation unit.

With --all-test-tasks (and --model) every test task of the run is exported: --stats prints the
paper's statistics (selected paths per task and action, paths selected in at least 90% of
tasks, operation counts against the PEARL actor), -o DIR writes one file per task.

Exit codes: 0 success; 1 the output could not be written; 2 bad command line; 3 bad input (the
context file, the model or checkpoint, a mismatch between them); 4 export refused (verification
failed, or the formula is too large).";

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum FormatArg {
    /// csp-runtime's JSON policy format
    Json,
    /// a no_std Rust module (f64 and f32 functions calling the csp-kernels crate; --standalone:
    /// needs only libm)
    Rust,
    /// LaTeX, one equation per action dimension
    Latex,
    /// a readable report that is also csp-runtime's text format
    Text,
    /// a header-only C99 policy, also valid C++ (double and float functions, no libm)
    C,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum FloatArg {
    Both,
    F64,
    F32,
}

#[derive(Parser, Debug)]
#[command(name = "csp-export", version, about = ABOUT, long_about = LONG_ABOUT)]
struct Args {
    /// Task context file (ctx.json, from `csp-train collect-context`)
    #[arg(
        long,
        value_name = "CTX.json",
        required_unless_present_any = ["all_test_tasks", "policy"]
    )]
    task: Option<PathBuf>,

    /// Run directory, checkpoint directory or model.safetensors [default: the model the context
    /// file names: its absolute path, else from the context file's directory (checked against
    /// the model digest the context records)]
    #[arg(long, value_name = "PATH", required_if_eq("all_test_tasks", "true"))]
    model: Option<PathBuf>,

    /// Output format [default: from -o's extension (.json .rs .h .tex .txt), else rust]
    #[arg(long, value_enum)]
    format: Option<FormatArg>,

    /// Write to FILE (atomically) instead of stdout; with --all-test-tasks, a directory that
    /// gets one file per task
    #[arg(short, long, value_name = "FILE")]
    output: Option<PathBuf>,

    /// Export every test task of the run (contexts collected by the evaluation protocol)
    #[arg(long, conflicts_with = "task")]
    all_test_tasks: bool,

    /// With --all-test-tasks: print path and operation statistics
    #[arg(long, requires = "all_test_tasks")]
    stats: bool,

    /// Seed of context collection (--all-test-tasks), rollouts and sampled states
    #[arg(long, default_value_t = 0)]
    seed: u64,

    /// Selected paths with |weight| at or below this are dropped as negligible
    #[arg(long, default_value_t = DEFAULT_MIN_WEIGHT, value_name = "W")]
    min_weight: f64,

    /// Significant digits of printed constants: a number (1-17), `auto` (fewest that change
    /// the formula by at most 1e-7), or `exact` [default: exact for json and rust, auto for
    /// latex and text]
    #[arg(long, value_parser = parse_digits, value_name = "N|auto|exact")]
    digits: Option<Digits>,

    /// Largest accepted difference from the network (pre-tanh; absolute up to 1, relative
    /// above)
    #[arg(long, default_value_t = DEFAULT_TOLERANCE)]
    tolerance: f64,

    /// States drawn uniformly from the observation box for verification
    #[arg(long, default_value_t = 4096, value_name = "N")]
    box_states: usize,

    /// Rollouts of the task (half with the formula, half random) for the domain and
    /// verification
    #[arg(long, default_value_t = 8, value_name = "N")]
    rollouts: usize,

    /// Refuse formulas with more tree nodes than this per action
    #[arg(long, default_value_t = DEFAULT_MAX_NODES, value_name = "N")]
    max_nodes: usize,

    /// Float types of the Rust functions
    #[arg(long, value_enum, default_value = "both")]
    rust_float: FloatArg,

    /// Rust: write the operators and float kernels into the module (it then needs only `core`
    /// and `libm`) instead of calling the `csp-kernels` crate (the default: the file is its
    /// formulas)
    #[arg(long)]
    standalone: bool,

    /// Prefix of the C header's names: functions NAME_act, NAME_act_f32, NAME_pre_tanh,
    /// NAME_pre_tanh_f32, macros NAME_OBS_DIM, ... upper-cased, include guard NAME_H (with
    /// --all-test-tasks, NAME_task_NN per file). A lowercase C identifier
    #[arg(long, value_name = "NAME", default_value = c::DEFAULT_PREFIX)]
    c_prefix: String,

    /// Device for the model: cpu or cuda (needs the `cuda` feature)
    #[arg(long, default_value = "cpu")]
    device: String,

    /// Print an existing policy file (csp-runtime's text or JSON format) in another format,
    /// without a model: the formulas as written, not pruned, simplified or verified
    #[arg(
        long,
        value_name = "FILE",
        conflicts_with_all = [
            "task", "model", "all_test_tasks", "digits", "min_weight", "tolerance",
            "box_states", "rollouts", "max_nodes", "seed", "device",
        ]
    )]
    policy: Option<PathBuf>,
}

fn parse_digits(s: &str) -> Result<Digits, String> {
    match s {
        "auto" => Ok(Digits::Auto),
        "exact" => Ok(Digits::Exact),
        _ => match s.parse::<usize>() {
            Ok(d) if (1..=17).contains(&d) => Ok(Digits::Fixed(d)),
            _ => Err(format!(
                "expected a number from 1 to 17, `auto` or `exact`, got `{s}`"
            )),
        },
    }
}

/// A failure and its exit code.
struct Failure {
    code: u8,
    error: anyhow::Error,
}

impl Failure {
    fn usage(error: anyhow::Error) -> Self {
        Self { code: 2, error }
    }
    fn input(error: anyhow::Error) -> Self {
        Self { code: 3, error }
    }
    fn output(error: anyhow::Error) -> Self {
        Self { code: 1, error }
    }
}

/// Maps an export failure to its exit code: refused (4) or bad input (3).
fn export_failure(e: ExportError, what: &str) -> Failure {
    let code = match &e {
        ExportError::Verify(_)
        | ExportError::Runtime(_)
        | ExportError::Prune {
            source: PruneError::TooLarge { .. },
            ..
        } => 4,
        _ => 3,
    };
    Failure {
        code,
        error: anyhow!("{what}: {e}"),
    }
}

/// Parses the command line; a usage error is reported on one line (exit code 2), like every
/// other error, instead of clap's multi-line message.
fn parse_args() -> Result<Args, ExitCode> {
    match Args::try_parse() {
        Ok(args) => Ok(args),
        Err(e) if !e.use_stderr() => {
            // --help and --version.
            let _ = e.print();
            Err(ExitCode::SUCCESS)
        }
        Err(e) => {
            let text = e.render().to_string();
            let parts: Vec<&str> = text
                .lines()
                .map(str::trim)
                .filter(|l| {
                    !l.is_empty()
                        && !l.starts_with("For more information")
                        && !l.starts_with("Usage:")
                })
                .map(|l| l.strip_prefix("error: ").unwrap_or(l))
                .collect();
            eprintln!("csp-export: error: {} (see --help)", parts.join("; "));
            Err(ExitCode::from(2))
        }
    }
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(args) => args,
        Err(code) => return code,
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            let msg = format!("{:#}", f.error).replace(['\n', '\r'], " ");
            eprintln!("csp-export: error: {msg}");
            ExitCode::from(f.code)
        }
    }
}

fn device(name: &str) -> Result<candle_core::Device, Failure> {
    match name {
        "cpu" => Ok(candle_core::Device::Cpu),
        "cuda" => candle_core::Device::new_cuda(0)
            .map_err(|e| Failure::usage(anyhow!("--device cuda: {e}"))),
        other => Err(Failure::usage(anyhow!(
            "--device: expected cpu or cuda, got `{other}`"
        ))),
    }
}

fn run(args: &Args) -> Result<(), Failure> {
    let format = match (args.format, &args.output) {
        (Some(f), _) => to_format(f),
        (None, Some(out)) if !args.all_test_tasks => {
            Format::from_extension(out).ok_or_else(|| {
                Failure::usage(anyhow!(
                    "-o {}: cannot tell the format from the extension (use .json, .rs, .h, .tex \
                 or .txt, or --format)",
                    out.display()
                ))
            })?
        }
        (None, _) => Format::Rust,
    };
    if !(args.tolerance > 0.0 && args.tolerance.is_finite()) {
        return Err(Failure::usage(anyhow!(
            "--tolerance: expected a positive number, got {}",
            args.tolerance
        )));
    }
    if !(args.min_weight >= 0.0 && args.min_weight.is_finite()) {
        return Err(Failure::usage(anyhow!(
            "--min-weight: expected a number >= 0, got {}",
            args.min_weight
        )));
    }
    c::check_prefix(&args.c_prefix).map_err(|e| Failure::usage(anyhow!("--c-prefix: {e}")))?;
    let print_opts = PrintOptions {
        rust: RustOptions {
            f64: args.rust_float != FloatArg::F32,
            f32: args.rust_float != FloatArg::F64,
            standalone: args.standalone,
        },
        c: COptions {
            prefix: args.c_prefix.clone(),
        },
    };
    if let Some(path) = &args.policy {
        return reprint(path, format, &print_opts, args.output.as_deref());
    }
    let digits = args.digits.unwrap_or(match format {
        Format::Json | Format::Rust | Format::C => Digits::Exact,
        Format::Latex | Format::Text => Digits::Auto,
    });
    let mut opts = ExportOptions {
        prune: PruneOptions {
            min_weight: args.min_weight,
            max_nodes: args.max_nodes,
        },
        digits,
        tolerance: args.tolerance,
        box_states: args.box_states,
        ..ExportOptions::default()
    };
    opts.rollouts.with_policy = args.rollouts.div_ceil(2);
    opts.rollouts.random = args.rollouts / 2;
    opts.rollouts.seed = args.seed;
    let dev = device(&args.device)?;

    if args.all_test_tasks {
        return all_test_tasks(args, &dev, format, &opts, &print_opts);
    }
    let ctx_path = args.task.as_deref().expect("clap requires --task");
    let opened =
        context::open_context(ctx_path, args.model.as_deref(), &dev).map_err(Failure::input)?;
    if let Some(w) = &opened.mismatch {
        eprintln!("csp-export: warning: {w}");
    }
    let (model, input) = (opened.model, opened.input);
    let how = opened.how.unwrap_or("given by --model");
    let exported = export_task(&model, &input, &opts)
        .map_err(|e| export_failure(e, &ctx_path.display().to_string()))?;
    let text = render(&exported, format, &print_opts);
    write_out(args.output.as_deref(), &text)?;
    // After the output, so that a failure stays one line; the model may not be where the
    // context was written, so say which one this is.
    eprintln!("csp-export: model {} ({how})", model.source().display());
    Ok(())
}

/// `--policy FILE`: the policy printed in `format`, to `output` or stdout.
fn reprint(
    path: &Path,
    format: Format,
    opts: &PrintOptions,
    output: Option<&Path>,
) -> Result<(), Failure> {
    let policy = reprint::load(path).map_err(|e| Failure::input(anyhow!(e)))?;
    let text = reprint::print(&policy, &path.display().to_string(), format, opts.clone());
    write_out(output, &text)
}

fn write_out(output: Option<&Path>, text: &str) -> Result<(), Failure> {
    match output {
        Some(path) => write_atomic(path, text.as_bytes()).map_err(Failure::output),
        None => write_stdout(text.as_bytes()).map_err(Failure::output),
    }
}

fn to_format(f: FormatArg) -> Format {
    match f {
        FormatArg::Json => Format::Json,
        FormatArg::Rust => Format::Rust,
        FormatArg::C => Format::C,
        FormatArg::Latex => Format::Latex,
        FormatArg::Text => Format::Text,
    }
}

fn load_model(path: &Path, dev: &candle_core::Device) -> Result<CspModel, Failure> {
    context::load_model(path, dev).map_err(Failure::input)
}

fn render(e: &Exported, format: Format, opts: &PrintOptions) -> String {
    print::render(&e.document(), format, opts.clone(), &e.obs_latex)
}

fn all_test_tasks(
    args: &Args,
    dev: &candle_core::Device,
    format: Format,
    opts: &ExportOptions,
    print_opts: &PrintOptions,
) -> Result<(), Failure> {
    if !args.stats && args.output.is_none() {
        return Err(Failure::usage(anyhow!(
            "--all-test-tasks: nothing to write; add --stats and/or -o DIR"
        )));
    }
    let model_path = args.model.as_deref().expect("clap requires --model");
    let model = load_model(model_path, dev)?;
    let inputs = context::test_task_inputs(&model, args.seed).map_err(Failure::input)?;
    let mut exported = Vec::with_capacity(inputs.len());
    for (k, input) in inputs.iter().enumerate() {
        let e = export_task(&model, input, opts)
            .map_err(|e| export_failure(e, &format!("test task {k}")))?;
        exported.push(e);
    }
    // Everything is computed before anything is written.
    let files: Vec<(PathBuf, String)> = match &args.output {
        Some(dir) => exported
            .iter()
            .enumerate()
            .map(|(k, e)| {
                let name = format!("task-{k:02}.{}", format.extension());
                // One prefix per task, so that the C headers can share a translation unit.
                let mut task_opts = print_opts.clone();
                task_opts.c.prefix = format!("{}_task_{k:02}", print_opts.c.prefix);
                (dir.join(name), render(e, format, &task_opts))
            })
            .collect(),
        None => Vec::new(),
    };
    let report = args.stats.then(|| {
        let tasks: Vec<TaskStats> = exported
            .iter()
            .zip(&inputs)
            .map(|(e, input)| TaskStats {
                label: input.label.clone().unwrap_or_default(),
                params: e
                    .policy
                    .meta
                    .task
                    .iter()
                    .map(|(k, v)| format!("{k}={}", print::shortest(round4(*v))))
                    .collect::<Vec<_>>()
                    .join(" "),
                selected: e.actions.iter().map(|a| a.selected.clone()).collect(),
                kept: e.actions.iter().map(|a| a.kept).collect(),
                ops: e.actions.iter().map(|a| a.ops).collect(),
            })
            .collect();
        let names = model_obs_names(&model);
        let latent = if model.is_single_task() {
            0
        } else {
            model.latent_dim()
        };
        stats::report(&tasks, model.arch(), &names, latent)
    });
    if let Some(dir) = &args.output {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating {}", dir.display()))
            .map_err(Failure::output)?;
        for (path, text) in &files {
            write_atomic(path, text.as_bytes()).map_err(Failure::output)?;
        }
    }
    if let Some(r) = report {
        write_stdout(r.as_bytes()).map_err(Failure::output)?;
    }
    Ok(())
}

fn round4(v: f64) -> f64 {
    csp_export::simplify::round_value(v, 4)
}

fn model_obs_names(model: &CspModel) -> Vec<String> {
    csp_envs::family(model.family())
        .map(|f| f.spec().obs_names)
        .unwrap_or_default()
}

/// Writes the whole output to stdout at once (after everything has succeeded).
fn write_stdout(bytes: &[u8]) -> Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(bytes)
        .and_then(|()| out.flush())
        .context("writing to stdout")
}
