//! The pipeline for one task: z -> parameters -> pruned trees -> simplified, verified policy.
//!
//! [`export_task`] runs every stage and returns an [`Exported`] policy with the facts a printer
//! shows (paths, operations, domain, verification); it refuses ([`ExportError`]) rather than
//! return a formula that does not match the network.
//!
//! Order of the stages, and why:
//! 1. prune each action's network ([`crate::prune`]);
//! 2. roll out the task with the pruned formula (and at random) to learn the observation
//!    range where the family gives no bound ([`crate::domain`]);
//! 3. simplify on that box ([`crate::simplify`]);
//! 4. optionally round the constants for reading ([`Digits`]);
//! 5. verify the final formula, as printed, against the network's own forward pass on states
//!    drawn from the box and on the rollout states ([`crate::verify`]).

use crate::domain::{self, Domain, RolloutOptions};
use crate::model::SymbolicModel;
use crate::print::Document;
use crate::prune::{self, NetworkParams, PruneError, PruneOptions};
use crate::simplify;
use crate::stats::{self, OpCount};
use crate::verify::{self, Comparison, VerifyError};
use csp_envs::{EnvError, Task};
use csp_runtime::Expr;
use csp_runtime::arch::SELECT_THRESHOLD;
use csp_runtime::policy::{Metadata, Policy, output_transform};

/// How constants are printed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Digits {
    /// Every constant exactly (shortest decimal that reads back to the same f64).
    Exact,
    /// Rounded to this many significant digits (the rounded formula is what is verified).
    Fixed(usize),
    /// The fewest significant digits (3 to 17) whose formula stays within
    /// [`AUTO_DIGITS_BUDGET`] of the exact one on every verification state.
    Auto,
}

/// Auto digits may change the formula's values by at most this (verify's error measure), a
/// hundredth of the default tolerance, so rounding never eats the verification margin.
pub const AUTO_DIGITS_BUDGET: f64 = 1e-7;

/// Everything that can be tuned about one export.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExportOptions {
    pub prune: PruneOptions,
    pub digits: Digits,
    /// Largest accepted verification error.
    pub tolerance: f64,
    /// States drawn uniformly from the domain box for verification.
    pub box_states: usize,
    /// At most this many rollout states are verified (evenly subsampled).
    pub max_rollout_states: usize,
    pub rollouts: RolloutOptions,
}

impl Default for ExportOptions {
    fn default() -> Self {
        Self {
            prune: PruneOptions::default(),
            digits: Digits::Exact,
            tolerance: verify::DEFAULT_TOLERANCE,
            box_states: 4096,
            max_rollout_states: 4096,
            rollouts: RolloutOptions::default(),
        }
    }
}

/// The task to export for.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskInput {
    /// The task context (empty in single-task mode).
    pub z: Vec<f32>,
    /// The task's parameters, if known (metadata, and the task the rollouts run).
    pub task: Option<Task>,
    /// Tasks to roll out when `task` is unknown (e.g. the run's test tasks).
    pub fallback_tasks: Vec<Task>,
    pub label: Option<String>,
    /// Observations of the context transitions (row-major), verified too.
    pub context_states: Vec<f64>,
}

/// What pruning and simplification made of one action dimension.
#[derive(Clone, Debug, PartialEq)]
pub struct ActionSummary {
    /// Selected paths (p > 0.5), flat weight indices.
    pub selected: Vec<usize>,
    /// Paths kept in the formula.
    pub kept: usize,
    /// Operations of the final formula, tanh included.
    pub ops: OpCount,
    /// Operations of the pruned formula before simplification.
    pub ops_pruned: OpCount,
}

/// A verified closed-form policy with the facts of its export.
#[derive(Clone, Debug)]
pub struct Exported {
    pub policy: Policy,
    pub title: String,
    pub actions: Vec<ActionSummary>,
    pub n_paths: usize,
    pub domain: Domain,
    pub box_check: Comparison,
    pub rollout_check: Comparison,
    pub context_check: Comparison,
    /// Largest difference of the f32 evaluation from the f64 one (verify's measure).
    pub f32_deviation: f64,
    /// Significant digits the constants were rounded to, if any.
    pub digits: Option<usize>,
    /// What the rollouts ran on.
    pub rollout_note: String,
    pub tolerance: f64,
    /// The family's LaTeX spellings of the observations.
    pub obs_latex: Vec<String>,
}

/// Why a task could not be exported.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The task input or the model does not fit (dimensions, values, family).
    #[error("{0}")]
    Input(String),
    #[error("model: {0:#}")]
    Model(anyhow::Error),
    #[error("action {action}: {source}")]
    Prune { action: usize, source: PruneError },
    #[error("environment: {0}")]
    Env(#[from] EnvError),
    #[error("{0}")]
    Verify(#[from] VerifyError),
    /// csp-runtime rejected or misread the formula (a bug on one side or the other).
    #[error("csp-runtime: {0}")]
    Runtime(String),
}

/// Evenly spaced rows of `states` (row-major, `dim` values), at most `max`.
fn subsample(states: &[f64], dim: usize, max: usize) -> Vec<f64> {
    let n = states.len() / dim.max(1);
    if n <= max {
        return states.to_vec();
    }
    (0..max)
        .flat_map(|k| {
            let row = k * n / max;
            states[row * dim..(row + 1) * dim].iter().copied()
        })
        .collect()
}

fn check(
    model: &dyn SymbolicModel,
    z: &[f32],
    exprs: &[Expr],
    states: &[f64],
) -> Result<Comparison, ExportError> {
    let dim = model.obs_dim();
    let n = states.len() / dim.max(1);
    let network = model
        .deterministic_forward_f64(z, states, n)
        .map_err(ExportError::Model)?;
    if network.len() != n * exprs.len() {
        return Err(ExportError::Input(format!(
            "model: the forward pass returned {} values for {n} states and {} actions",
            network.len(),
            exprs.len()
        )));
    }
    Ok(verify::compare(exprs, states, dim, &network))
}

/// Exports the policy of one task.
pub fn export_task(
    model: &dyn SymbolicModel,
    input: &TaskInput,
    opts: &ExportOptions,
) -> Result<Exported, ExportError> {
    let family_name = model.family().to_string();
    let family = csp_envs::family(&family_name)?;
    let spec = family.spec();
    let (n, a) = (model.obs_dim(), model.action_dim());
    if spec.obs_dim != n || spec.action_dim != a {
        return Err(ExportError::Input(format!(
            "model: {n} observations and {a} actions, but family {family_name} has {} and {}",
            spec.obs_dim, spec.action_dim
        )));
    }
    if model.latent_dim() > 0 && input.z.len() != model.latent_dim() {
        return Err(ExportError::Input(format!(
            "z: expected {} values, got {}",
            model.latent_dim(),
            input.z.len()
        )));
    }
    if let Some(i) = input.z.iter().position(|v| !v.is_finite()) {
        return Err(ExportError::Input(format!(
            "z[{i}] is {}, expected a finite number",
            input.z[i]
        )));
    }
    if !input.context_states.len().is_multiple_of(n.max(1)) {
        return Err(ExportError::Input(format!(
            "context states: {} values is not a whole number of {n}-value observations",
            input.context_states.len()
        )));
    }

    // 1. Prune.
    let params = model
        .symbolic_params(&input.z)
        .map_err(ExportError::Model)?;
    if params.len() != a {
        return Err(ExportError::Input(format!(
            "model: {} parameter sets for {a} actions",
            params.len()
        )));
    }
    let arch = model.arch();
    let mut pruned = Vec::with_capacity(a);
    for (action, p) in params.iter().enumerate() {
        let net = NetworkParams {
            weights: &p.weights,
            biases: &p.biases,
            probs: &p.probs,
        };
        pruned.push(
            prune::prune(arch, net, opts.prune)
                .map_err(|source| ExportError::Prune { action, source })?,
        );
    }
    let raw: Vec<Expr> = pruned.iter().map(|p| p.expr.clone()).collect();

    // 2. Rollouts and the domain.
    let (low, high) = (spec.action_low.clone(), spec.action_high.clone());
    let act = |obs: &[f64], out: &mut [f64]| {
        for (i, e) in raw.iter().enumerate() {
            out[i] = output_transform(e.eval(obs), low[i], high[i]);
        }
    };
    let (tasks, rollout_note): (Vec<&Task>, String) = match &input.task {
        Some(t) => (vec![t], "the context's task".into()),
        None => (
            input.fallback_tasks.iter().collect(),
            format!(
                "{} test tasks of the run (the context names no task)",
                input.fallback_tasks.len()
            ),
        ),
    };
    let mut rollout = Vec::new();
    for (k, task) in tasks.iter().enumerate() {
        let mut r = opts.rollouts;
        r.seed = r.seed.wrapping_add(1000 * k as u64);
        rollout.extend(domain::rollout_states(family.as_ref(), task, &act, r)?);
    }
    let mut observed = input.context_states.clone();
    observed.extend_from_slice(&rollout);
    let domain = Domain::new(&spec.obs_low, &spec.obs_high, &observed)
        .map_err(|e| ExportError::Input(format!("domain: {e}")))?;

    // 3. Simplify.
    let simplified: Vec<Expr> = raw
        .iter()
        .map(|e| simplify::simplify(e, &domain.ranges))
        .collect();

    // 4. Digits.
    let box_states = domain.sample(opts.box_states, opts.rollouts.seed ^ 0xb0c5);
    let rollout_states = subsample(&rollout, n, opts.max_rollout_states);
    let context_states = subsample(&input.context_states, n, opts.max_rollout_states);
    let all_states: Vec<f64> = [&box_states[..], &rollout_states, &context_states].concat();
    let (actions, digits) = match opts.digits {
        Digits::Exact => (simplified, None),
        Digits::Fixed(d) => (
            simplified
                .iter()
                .map(|e| simplify::round_to_digits(e, d))
                .collect(),
            Some(d),
        ),
        Digits::Auto => auto_digits(&simplified, &all_states, n),
    };

    // 5. Verify.
    let box_check = check(model, &input.z, &actions, &box_states)?;
    let rollout_check = check(model, &input.z, &actions, &rollout_states)?;
    let context_check = check(model, &input.z, &actions, &context_states)?;
    for (name, c) in [
        ("states drawn from the observation box", &box_check),
        ("rollout states", &rollout_check),
        ("context states", &context_check),
    ] {
        if let Some(w) = &c.worst
            && !c.passes(opts.tolerance)
        {
            return Err(VerifyError::new(name, w, opts.tolerance).into());
        }
    }
    let f32_deviation = verify::f32_deviation(&actions, &all_states, n);

    let summaries = pruned
        .iter()
        .zip(&actions)
        .map(|(p, e)| ActionSummary {
            selected: p.selected_paths.clone(),
            kept: p.kept.len(),
            ops: stats::count_ops(e, true),
            ops_pruned: stats::count_ops(&p.expr, true),
        })
        .collect();
    let task_meta = input
        .task
        .as_ref()
        .map(|t| {
            t.0.iter()
                .filter_map(|(k, v)| v.as_f64().map(|x| (k.clone(), x)))
                .collect()
        })
        .unwrap_or_default();
    let policy = Policy {
        meta: Metadata {
            family: Some(family_name.clone()),
            obs_names: spec.obs_names.clone(),
            obs_low: spec.obs_low.clone(),
            obs_high: spec.obs_high.clone(),
            action_low: spec.action_low.clone(),
            action_high: spec.action_high.clone(),
            z: (!input.z.is_empty()).then(|| input.z.iter().map(|&v| f64::from(v)).collect()),
            task: task_meta,
        },
        actions,
    };
    runtime_checks(model, &input.z, &policy, &all_states, opts.tolerance)?;
    let title = match &input.label {
        Some(l) => format!("{family_name}, {l}"),
        None => family_name,
    };
    Ok(Exported {
        policy,
        title,
        actions: summaries,
        n_paths: arch.n_weights(),
        domain,
        box_check,
        rollout_check,
        context_check,
        f32_deviation,
        digits,
        rollout_note,
        tolerance: opts.tolerance,
        obs_latex: spec.obs_latex.clone(),
    })
}

/// The policy as csp-runtime sees it: valid, the same after a JSON and a text round trip,
/// and its compiled program's actions within tolerance of the network's actions.
fn runtime_checks(
    model: &dyn SymbolicModel,
    z: &[f32],
    policy: &Policy,
    states: &[f64],
    tolerance: f64,
) -> Result<(), ExportError> {
    let fail = |what: &str, e: &dyn std::fmt::Display| ExportError::Runtime(format!("{what}: {e}"));
    policy
        .validate()
        .map_err(|e| fail("the policy is invalid", &e))?;
    let json = Policy::from_json(&policy.to_json()).map_err(|e| fail("reading its JSON", &e))?;
    if json != *policy {
        return Err(ExportError::Runtime(
            "the JSON round trip changed the policy".into(),
        ));
    }
    let text = Policy::parse(&policy.to_text()).map_err(|e| fail("reading its text", &e))?;
    if text != policy.canonical() {
        return Err(ExportError::Runtime(
            "the text round trip changed the policy".into(),
        ));
    }
    let mut program = policy
        .compile::<f64>()
        .map_err(|e| fail("compiling it", &e))?;
    let (n, a) = (policy.obs_dim(), policy.action_dim());
    let rows = states.len() / n.max(1);
    let mut actions = vec![0.0; rows * a];
    program.act_batch(states, &mut actions);
    let network = model
        .deterministic_forward_f64(z, states, rows)
        .map_err(ExportError::Model)?;
    let meta = &policy.meta;
    for (k, (ours, f)) in actions
        .chunks_exact(a)
        .zip(network.chunks_exact(a))
        .enumerate()
    {
        for i in 0..a {
            let theirs = output_transform(f[i], meta.action_low[i], meta.action_high[i]);
            if verify::error(ours[i], theirs) > tolerance {
                let w = verify::Worst {
                    action: i,
                    state: states[k * n..(k + 1) * n].to_vec(),
                    exported: ours[i],
                    network: theirs,
                    error: verify::error(ours[i], theirs),
                };
                let name = "actions of the compiled program";
                return Err(VerifyError::new(name, &w, tolerance).into());
            }
        }
    }
    Ok(())
}

/// The fewest digits whose rounded formulas stay within [`AUTO_DIGITS_BUDGET`] of `exact`.
fn auto_digits(exact: &[Expr], states: &[f64], n: usize) -> (Vec<Expr>, Option<usize>) {
    let reference: Vec<f64> = states
        .chunks_exact(n.max(1))
        .flat_map(|s| exact.iter().map(move |e| e.eval::<f64>(s)))
        .collect();
    for d in 3..=17 {
        let rounded: Vec<Expr> = exact
            .iter()
            .map(|e| simplify::round_to_digits(e, d))
            .collect();
        if verify::compare(&rounded, states, n, &reference).max_error <= AUTO_DIGITS_BUDGET {
            return (rounded, Some(d));
        }
    }
    (exact.to_vec(), None)
}

impl Exported {
    /// The facts printers show, one line each.
    pub fn facts(&self) -> Vec<String> {
        let mut f = Vec::new();
        let meta = &self.policy.meta;
        if !meta.task.is_empty() {
            let t: Vec<String> = meta
                .task
                .iter()
                .map(|(k, v)| format!("{k} = {}", short(*v, 6)))
                .collect();
            f.push(format!("task: {}", t.join(", ")));
        }
        if let Some(z) = &meta.z {
            let z: Vec<String> = z.iter().map(|v| format!("{}", *v as f32)).collect();
            f.push(format!("z = [{}]", z.join(", ")));
        }
        for (i, s) in self.actions.iter().enumerate() {
            f.push(format!(
                "action {i}: {} of {} paths selected (p > {SELECT_THRESHOLD}), {} kept; {} operations \
                 ({} before simplification)",
                s.selected.len(),
                self.n_paths,
                s.kept,
                s.ops.flops(),
                s.ops_pruned.flops()
            ));
        }
        let ranges: Vec<String> = meta
            .obs_names
            .iter()
            .zip(self.domain.ranges.iter().zip(&self.domain.sources))
            .map(|(name, (r, src))| {
                let from = match src {
                    domain::BoundSource::Family => "",
                    domain::BoundSource::Observed => " (rollouts)",
                };
                format!("{name} in [{}, {}]{from}", short(r.lo, 4), short(r.hi, 4))
            })
            .collect();
        f.push(format!("simplified exactly on: {}", ranges.join(", ")));
        let c = |c: &Comparison| format!("{} states (max error {:.1e})", c.states, c.max_error);
        f.push(format!(
            "verified against the trained network (pre-tanh, tolerance {:e}) on {} from the \
             observation box, {} from rollouts of {}, {} from the context",
            self.tolerance,
            c(&self.box_check),
            c(&self.rollout_check),
            self.rollout_note,
            c(&self.context_check)
        ));
        f.push(format!(
            "f32 evaluation differs from f64 by at most {:.1e}",
            self.f32_deviation
        ));
        if let Some(d) = self.digits {
            f.push(format!("constants rounded to {d} significant digits"));
        }
        f
    }

    /// The document the printers take.
    pub fn document(&self) -> Document<'_> {
        Document {
            policy: &self.policy,
            title: self.title.clone(),
            facts: self.facts(),
            domain: self.domain.ranges.clone(),
        }
    }
}

/// `v` with `digits` significant digits, for reading.
fn short(v: f64, digits: usize) -> String {
    crate::print::shortest(simplify::round_value(v, digits))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ActionParams, FixedNetwork};
    use csp_runtime::SymbolicArch;

    /// A cart-pole network selecting a few paths: the output reads theta, theta_dot and
    /// layer 1's mul0 and mul1, which compute the same x * x_dot (identical sub-trees).
    fn cartpole_network() -> FixedNetwork {
        let arch = SymbolicArch::architecture_a(4);
        let (nw, nb) = (arch.n_weights(), arch.n_biases());
        let mut w = vec![0.3f32; nw];
        let mut p = vec![0.1f32; nw];
        let b = vec![0.05f32; nb];
        let l0 = arch.layer_layouts()[0];
        let out = arch.output_weight_offset();
        let mut select = |k: usize, v: f32| {
            w[k] = v;
            p[k] = 0.9;
        };
        select(out + 2, 1.5);
        select(out + 3, -0.25);
        // mul0 (slots 0, 1) and mul1 (slots 2, 3): slot 2r reads x, slot 2r+1 reads x_dot.
        for r in 0..2 {
            select(l0.weight_offset + (2 * r) * l0.in_width, 0.5);
            select(l0.weight_offset + (2 * r + 1) * l0.in_width + 1, 2.0);
        }
        select(out + l0.out_offset, 0.75);
        select(out + l0.out_offset + 1, 0.25);
        FixedNetwork {
            family: "cartpole-fl-ood".into(),
            arch,
            action_dim: 1,
            latent_dim: 5,
            params: vec![ActionParams {
                weights: w,
                biases: b,
                probs: p,
            }],
        }
    }

    fn input() -> TaskInput {
        let fam = csp_envs::family("cartpole-fl-ood").unwrap();
        TaskInput {
            z: vec![0.1, 0.2, 0.3, 0.4, 0.5],
            task: Some(fam.sample_tasks(0).test[0].clone()),
            fallback_tasks: Vec::new(),
            label: Some("test task 0".into()),
            context_states: vec![0.01, -0.02, 0.03, 0.04],
        }
    }

    /// The same network, with its forward pass off by `offset`.
    struct Shifted(FixedNetwork, f64);
    impl SymbolicModel for Shifted {
        fn family(&self) -> &str {
            self.0.family()
        }
        fn arch(&self) -> &SymbolicArch {
            self.0.arch()
        }
        fn obs_dim(&self) -> usize {
            self.0.obs_dim()
        }
        fn action_dim(&self) -> usize {
            self.0.action_dim()
        }
        fn latent_dim(&self) -> usize {
            self.0.latent_dim()
        }
        fn symbolic_params(&self, z: &[f32]) -> anyhow::Result<Vec<ActionParams>> {
            self.0.symbolic_params(z)
        }
        fn deterministic_forward_f64(
            &self,
            z: &[f32],
            obs: &[f64],
            n: usize,
        ) -> anyhow::Result<Vec<f64>> {
            let f = self.0.deterministic_forward_f64(z, obs, n)?;
            Ok(f.into_iter().map(|v| v + self.1).collect())
        }
    }

    #[test]
    fn identical_subtrees_merge_and_mul_becomes_an_exact_product() {
        let e = export_task(&cartpole_network(), &input(), &ExportOptions::default()).unwrap();
        let f = &e.policy.actions[0];
        // 1.5 theta - 0.25 theta_dot + (0.75 + 0.25) * ((0.5 x + 0.05) * (2 x_dot + 0.05)) + bias
        let Expr::Linear { terms, .. } = f else {
            panic!("{f:?}")
        };
        assert_eq!(terms.len(), 3, "{f:?}");
        assert_eq!(terms[0], (1.5, Expr::Var(2)));
        assert_eq!(terms[1], (-0.25, Expr::Var(3)));
        assert_eq!(terms[2].0, 1.0);
        assert!(matches!(terms[2].1, Expr::Product(..)), "{f:?}");
        assert_eq!(e.actions[0].selected.len(), 8);
        assert_eq!(e.actions[0].kept, 8);
        assert!(e.box_check.max_error < 1e-12 && e.box_check.states == 4096);
        assert!(e.rollout_check.states > 8);
        let facts = e.facts().join("\n");
        assert!(
            facts.contains("action 0: 8 of 535 paths selected (p > 0.5), 8 kept"),
            "{facts}"
        );
        assert!(facts.contains("x in [-4.8, 4.8], x_dot in ["), "{facts}");
        assert!(facts.contains("(rollouts)"), "{facts}");
    }

    #[test]
    fn a_formula_that_differs_from_the_network_is_refused_with_the_worst_state() {
        let model = Shifted(cartpole_network(), 2e-5);
        let err = export_task(&model, &input(), &ExportOptions::default()).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, ExportError::Verify(_)), "{msg}");
        assert!(
            msg.starts_with(
                "verification failed on states drawn from the observation box: action 0 at state ["
            ),
            "{msg}"
        );
        // Within tolerance it passes.
        let close = Shifted(cartpole_network(), 5e-6);
        export_task(&close, &input(), &ExportOptions::default()).unwrap();
    }

    #[test]
    fn auto_digits_round_within_budget_and_too_few_digits_are_refused() {
        let mut opts = ExportOptions {
            digits: Digits::Auto,
            ..ExportOptions::default()
        };
        let e = export_task(&cartpole_network(), &input(), &opts).unwrap();
        let d = e.digits.expect("auto picks a digit count");
        assert!((3..=17).contains(&d));
        assert!(e.box_check.max_error <= AUTO_DIGITS_BUDGET + 1e-12);
        // The weights here are short decimals: few digits suffice.
        assert!(d <= 8, "{d}");
        opts.digits = Digits::Fixed(1);
        let err = export_task(&cartpole_network(), &input(), &opts).unwrap_err();
        assert!(matches!(err, ExportError::Verify(_)), "{err}");
    }

    #[test]
    fn bad_z_and_mismatched_models_are_input_errors() {
        let net = cartpole_network();
        let mut bad = input();
        bad.z.pop();
        let err = export_task(&net, &bad, &ExportOptions::default()).unwrap_err();
        assert_eq!(err.to_string(), "z: expected 5 values, got 4");
        let mut nan = input();
        nan.z[2] = f32::NAN;
        let err = export_task(&net, &nan, &ExportOptions::default()).unwrap_err();
        assert_eq!(err.to_string(), "z[2] is NaN, expected a finite number");
        let mut other = cartpole_network();
        other.family = "lunarlander-params".into();
        let err = export_task(&other, &input(), &ExportOptions::default()).unwrap_err();
        assert!(matches!(err, ExportError::Input(_)), "{err}");
        assert!(
            err.to_string()
                .contains("family lunarlander-params has 8 and 2"),
            "{err}"
        );
    }

    #[test]
    fn without_task_parameters_the_run_test_tasks_are_rolled_out() {
        let fam = csp_envs::family("cartpole-fl-ood").unwrap();
        let mut i = input();
        i.task = None;
        i.fallback_tasks = fam.sample_tasks(1).test[..2].to_vec();
        let e = export_task(&cartpole_network(), &i, &ExportOptions::default()).unwrap();
        assert!(
            e.rollout_note.starts_with("2 test tasks of the run"),
            "{}",
            e.rollout_note
        );
        assert!(e.policy.meta.task.is_empty());
    }
}
