//! The results table: per family (and setting), CSP against PEARL, mean and standard
//! deviation over seeds, as Markdown (`table.md`) and CSV (`table.csv`).
//!
//! Per seed, a run contributes one number per column (its summary): test and train return of
//! the deployed policy; for CSP the selected paths and the FLOPs per action, averaged over the
//! test tasks whose export was verified and over the action dimensions. Those per-seed numbers
//! are then averaged over seeds; the spread is the sample standard deviation (n - 1), shown as
//! `mean ± std`, and a single seed is marked `(1 seed)` instead. Inference times come from the
//! benchmark's CSV, measured on one exported policy per family.

use crate::inference::{self, Timing};
use crate::summary::RunSummary;
use csp_train::config::{PolicyKind, Setting};
use std::fmt::Write;

/// Mean and sample standard deviation of per-seed values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stat {
    pub mean: f64,
    /// Sample standard deviation (n - 1); 0 for one value.
    pub std: f64,
    pub n: usize,
}

impl Stat {
    pub fn of(values: &[f64]) -> Option<Stat> {
        let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let std = if n > 1 {
            (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        Some(Stat { mean, std, n })
    }

    /// `mean ± std` with `digits` decimals, `(1 seed)` for a single value.
    pub fn show(&self, digits: usize) -> String {
        if self.n == 1 {
            format!("{:.digits$} (1 seed)", self.mean)
        } else {
            format!("{:.digits$} ± {:.digits$}", self.mean, self.std)
        }
    }
}

fn show(s: Option<Stat>, digits: usize) -> String {
    s.map_or_else(|| "-".to_string(), |s| s.show(digits))
}

/// One method's numbers on one family.
#[derive(Clone, Debug, PartialEq)]
pub struct MethodRow {
    pub seeds: Vec<u64>,
    pub test: Option<Stat>,
    pub train: Option<Stat>,
    pub random_test: Option<Stat>,
    /// CSP: selected paths per action (mean over exported test tasks and actions).
    pub paths_per_action: Option<Stat>,
    /// CSP: formula FLOPs per action.
    pub flops_per_action: Option<Stat>,
    /// CSP: formula FLOPs of one decision (all actions).
    pub flops_per_decision: Option<Stat>,
    /// CSP: test tasks exported and verified, and refused, over all seeds.
    pub exported: usize,
    pub refused: usize,
    /// Training wall-clock per run, seconds.
    pub wall_s: Option<Stat>,
    pub env_steps: Option<Stat>,
    /// Seeds with a context ablation, and its figures over them: own - far, own - shuffled
    /// and own - prior test return, distinct path sets over the test tasks, whether the
    /// coefficients follow the task (their R^2 from the task's parameters), probe R^2.
    pub context_seeds: usize,
    pub own_minus_far: Option<Stat>,
    pub own_minus_shuffled: Option<Stat>,
    pub own_minus_prior: Option<Stat>,
    /// The cross matrix's mean own gain, over the seeds that have one.
    pub own_gain: Option<Stat>,
    pub path_sets: Option<Stat>,
    pub coefficient_task_r2: Option<Stat>,
    pub probe_r2: Option<Stat>,
}

impl MethodRow {
    fn of(runs: &[&RunSummary]) -> MethodRow {
        let col = |f: &dyn Fn(&RunSummary) -> Option<f64>| -> Option<Stat> {
            Stat::of(&runs.iter().filter_map(|r| f(r)).collect::<Vec<_>>())
        };
        let per_action = |r: &RunSummary, f: &dyn Fn(&crate::summary::TaskExport) -> f64| {
            let v: Vec<f64> = r.exported().map(f).collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        let mean_of = |v: &[usize]| v.iter().sum::<usize>() as f64 / v.len().max(1) as f64;
        MethodRow {
            seeds: runs.iter().map(|r| r.seed).collect(),
            test: col(&|r| Some(r.test.mean_return)),
            train: col(&|r| Some(r.train.mean_return)),
            random_test: col(&|r| Some(r.random_test_return)),
            paths_per_action: col(&|r| per_action(r, &|e| mean_of(&e.selected))),
            flops_per_action: col(&|r| per_action(r, &|e| mean_of(&e.flops))),
            flops_per_decision: col(&|r| per_action(r, &|e| e.total_flops() as f64)),
            exported: runs.iter().map(|r| r.exported().count()).sum(),
            refused: runs
                .iter()
                .map(|r| r.exports.iter().filter(|e| !e.ok()).count())
                .sum(),
            wall_s: col(&|r| Some(r.wall_s)),
            env_steps: col(&|r| Some(r.env_steps)),
            context_seeds: runs.iter().filter(|r| r.context.is_some()).count(),
            own_minus_far: col(&|r| r.context.as_ref().map(|c| c.own_minus_far.mean)),
            own_minus_shuffled: col(&|r| r.context.as_ref().map(|c| c.own_minus_shuffled.mean)),
            own_minus_prior: col(&|r| r.context.as_ref().map(|c| c.own_minus_prior.mean)),
            own_gain: col(&|r| r.cross.as_ref().map(|c| c.own_gain_mean.mean)),
            path_sets: col(&|r| {
                r.context
                    .as_ref()
                    .and_then(|c| c.path_sets.map(|p| p as f64))
            }),
            coefficient_task_r2: col(&|r| r.context.as_ref().and_then(|c| c.coefficient_task_r2)),
            probe_r2: col(&|r| r.context.as_ref().and_then(|c| c.probe_r2)),
        }
    }
}

/// One family under one setting.
#[derive(Clone, Debug, PartialEq)]
pub struct FamilyRow {
    pub family: String,
    pub setting: Setting,
    pub csp: Option<MethodRow>,
    pub pearl: Option<MethodRow>,
    /// FLOPs of PEARL's actor per decision at this family's sizes.
    pub pearl_flops: usize,
    /// Inference timings of this family, in [`inference::VARIANTS`] order.
    pub timings: Vec<Option<Timing>>,
}

impl FamilyRow {
    fn timing(&self, variant: &str) -> Option<&Timing> {
        let i = inference::VARIANTS
            .iter()
            .position(|(v, _)| *v == variant)?;
        self.timings[i].as_ref()
    }
}

/// Groups summaries by family and setting, in the registry's family order (unknown names
/// after, alphabetically), the CPU setting first.
pub fn rows(summaries: &[RunSummary], timings: &[Timing]) -> Vec<FamilyRow> {
    let mut keys: Vec<(String, Setting)> = Vec::new();
    for s in summaries {
        let k = (s.family.clone(), s.setting);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    let order = |f: &str| {
        csp_envs::FAMILY_NAMES
            .iter()
            .position(|n| *n == f)
            .unwrap_or(usize::MAX)
    };
    keys.sort_by(|a, b| {
        (order(&a.0), &a.0, a.1 == Setting::Paper).cmp(&(order(&b.0), &b.0, b.1 == Setting::Paper))
    });
    keys.into_iter()
        .map(|(family, setting)| {
            let of = |p: PolicyKind| {
                let mut runs: Vec<&RunSummary> = summaries
                    .iter()
                    .filter(|s| s.family == family && s.setting == setting && s.policy == p)
                    .collect();
                runs.sort_by_key(|r| r.seed);
                (!runs.is_empty()).then(|| MethodRow::of(&runs))
            };
            let pearl_flops = summaries
                .iter()
                .find(|s| s.family == family)
                .map_or(0, |s| s.pearl_actor_flops);
            // The benchmark measures the CPU setting's policies.
            let timings = inference::VARIANTS
                .iter()
                .map(|(v, _)| {
                    (setting == Setting::Cpu)
                        .then(|| inference::find(timings, &family, v).cloned())
                        .flatten()
                })
                .collect();
            FamilyRow {
                csp: of(PolicyKind::Symbolic),
                pearl: of(PolicyKind::Mlp),
                family,
                setting,
                pearl_flops,
                timings,
            }
        })
        .collect()
}

fn seeds(m: &Option<MethodRow>) -> String {
    m.as_ref().map_or("0".into(), |m| m.seeds.len().to_string())
}

fn ns(t: Option<&Timing>) -> String {
    t.map_or("-".into(), |t| format_ns(t.median_ns))
}

/// A time in ns with a sensible unit.
pub fn format_ns(v: f64) -> String {
    if v >= 1e6 {
        format!("{:.2} ms", v / 1e6)
    } else if v >= 1e3 {
        format!("{:.1} µs", v / 1e3)
    } else {
        format!("{v:.1} ns")
    }
}

fn ratio(num: Option<&Timing>, den: Option<&Timing>) -> String {
    match (num, den) {
        (Some(n), Some(d)) if d.median_ns > 0.0 => format!("{:.0}x", n.median_ns / d.median_ns),
        _ => "-".into(),
    }
}

/// The Markdown tables.
pub fn markdown(rows: &[FamilyRow]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "### Returns of the deployed policy (mean ± std over seeds)\n\n\
         | family | setting | seeds CSP / PEARL | CSP test | PEARL test | CSP train | PEARL train | random test |\n\
         |---|---|---|---|---|---|---|---|"
    );
    for r in rows {
        let m = |m: &Option<MethodRow>, f: fn(&MethodRow) -> Option<Stat>| {
            show(m.as_ref().and_then(f), 1)
        };
        let random = r
            .csp
            .as_ref()
            .or(r.pearl.as_ref())
            .and_then(|m| m.random_test);
        let _ = writeln!(
            s,
            "| {} | {} | {} / {} | {} | {} | {} | {} | {} |",
            r.family,
            r.setting.name(),
            seeds(&r.csp),
            seeds(&r.pearl),
            m(&r.csp, |m| m.test),
            m(&r.pearl, |m| m.test),
            m(&r.csp, |m| m.train),
            m(&r.pearl, |m| m.train),
            random.map_or("-".into(), |r| format!("{:.1}", r.mean)),
        );
    }
    let _ = writeln!(
        s,
        "\n### Policy size and inference time per decision (one state in, all actions out)\n\n\
         | family | CSP paths / action | CSP FLOPs / action | CSP FLOPs / decision | PEARL FLOPs / decision \
         | CSP runtime f32 | CSP runtime f64 | CSP generated Rust f32 | CSP generated Rust f64 \
         | PEARL candle, 1 thread | PEARL candle, 2 threads | PEARL 1 thread / CSP runtime f32 |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in rows {
        let c = |f: fn(&MethodRow) -> Option<Stat>| show(r.csp.as_ref().and_then(f), 1);
        let refused = r.csp.as_ref().map_or(0, |m| m.refused);
        let family = if refused > 0 {
            format!(
                "{} ({}; {refused} of {} exports refused)",
                r.family,
                r.setting.name(),
                refused + r.csp.as_ref().map_or(0, |m| m.exported)
            )
        } else {
            format!("{} ({})", r.family, r.setting.name())
        };
        let _ = writeln!(
            s,
            "| {family} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            c(|m| m.paths_per_action),
            c(|m| m.flops_per_action),
            c(|m| m.flops_per_decision),
            r.pearl_flops,
            ns(r.timing("csp-runtime-f32")),
            ns(r.timing("csp-runtime-f64")),
            ns(r.timing("csp-rust-f32")),
            ns(r.timing("csp-rust-f64")),
            ns(r.timing("pearl-candle-1thread")),
            ns(r.timing("pearl-candle-2threads")),
            ratio(
                r.timing("pearl-candle-1thread"),
                r.timing("csp-runtime-f32")
            ),
        );
    }
    let _ = writeln!(
        s,
        "\n### Training cost per run (mean over seeds)\n\n\
         | family | setting | CSP env steps | CSP wall-clock | PEARL env steps | PEARL wall-clock |\n\
         |---|---|---|---|---|---|"
    );
    for r in rows {
        let steps = |m: &Option<MethodRow>| {
            m.as_ref()
                .and_then(|m| m.env_steps)
                .map_or("-".into(), |s| format!("{:.0}", s.mean))
        };
        let wall = |m: &Option<MethodRow>| {
            m.as_ref()
                .and_then(|m| m.wall_s)
                .map_or("-".into(), |s| format!("{:.0} s", s.mean))
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            r.family,
            r.setting.name(),
            steps(&r.csp),
            wall(&r.csp),
            steps(&r.pearl),
            wall(&r.pearl)
        );
    }
    let _ = writeln!(
        s,
        "\n### Does the context choose the policy? (test tasks, mean ± std over seeds)\n\n\
         own: the protocol's z; far: the z of the train task farthest in task-parameter space; \
         shuffled: another test task's z; prior: z = 0 (`csp-train evaluate --context-ablation`). \
         Own gain: what a test task's own z is worth to it beyond its difficulty and its formula's \
         quality, from the matrix of every test task scored with every test task's z \
         (`csp-train evaluate --cross-matrix`; 0 when the context picks nothing task-specific). \
         Coeff. R^2: how well the test task's parameters predict the coefficients every task keeps \
         (cross-validated, median over coefficients; near 1: they follow the task). Probe R^2: how \
         well the train tasks' z predicts their parameters.\n\n\
         | family | method | seeds | own - far | own - shuffled | own - prior | own gain | path sets | coeff. R^2 | probe R^2 |\n\
         |---|---|---|---|---|---|---|---|---|---|"
    );
    for r in rows {
        for (name, m) in [("CSP", &r.csp), ("PEARL", &r.pearl)] {
            let Some(m) = m else { continue };
            let _ = writeln!(
                s,
                "| {} ({}) | {name} | {} of {} | {} | {} | {} | {} | {} | {} | {} |",
                r.family,
                r.setting.name(),
                m.context_seeds,
                m.seeds.len(),
                show(m.own_minus_far, 1),
                show(m.own_minus_shuffled, 1),
                show(m.own_minus_prior, 1),
                show(m.own_gain, 1),
                show(m.path_sets, 1),
                show(m.coefficient_task_r2, 2),
                show(m.probe_r2, 2),
            );
        }
    }
    s
}

/// Column names of `table.csv`.
pub const CSV_COLUMNS: &[&str] = &[
    "family",
    "setting",
    "csp_seeds",
    "pearl_seeds",
    "csp_test_mean",
    "csp_test_std",
    "pearl_test_mean",
    "pearl_test_std",
    "csp_train_mean",
    "csp_train_std",
    "pearl_train_mean",
    "pearl_train_std",
    "random_test",
    "csp_paths_per_action_mean",
    "csp_paths_per_action_std",
    "csp_flops_per_action_mean",
    "csp_flops_per_action_std",
    "csp_flops_per_decision_mean",
    "csp_flops_per_decision_std",
    "csp_exports_refused",
    "pearl_flops_per_decision",
    "csp_runtime_f32_ns",
    "csp_runtime_f64_ns",
    "csp_rust_f32_ns",
    "csp_rust_f64_ns",
    "pearl_candle_1thread_ns",
    "pearl_candle_2threads_ns",
    "csp_wall_s",
    "pearl_wall_s",
    "csp_context_seeds",
    "csp_own_minus_far",
    "csp_own_minus_shuffled",
    "csp_own_minus_prior",
    "csp_own_gain",
    "csp_path_sets",
    "csp_coefficient_task_r2",
    "csp_probe_r2",
    "pearl_context_seeds",
    "pearl_own_minus_far",
    "pearl_own_minus_shuffled",
    "pearl_own_minus_prior",
    "pearl_own_gain",
    "pearl_probe_r2",
];

/// The CSV: one row per family and setting, empty cells where nothing was measured.
pub fn csv(rows: &[FamilyRow]) -> String {
    let mut s = CSV_COLUMNS.join(",");
    s.push('\n');
    let num = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
    for r in rows {
        let mean_std = |m: &Option<MethodRow>, f: fn(&MethodRow) -> Option<Stat>| {
            let st = m.as_ref().and_then(f);
            [num(st.map(|s| s.mean)), num(st.map(|s| s.std))]
        };
        let mut cells = vec![
            r.family.clone(),
            r.setting.name().to_string(),
            seeds(&r.csp),
            seeds(&r.pearl),
        ];
        cells.extend(mean_std(&r.csp, |m| m.test));
        cells.extend(mean_std(&r.pearl, |m| m.test));
        cells.extend(mean_std(&r.csp, |m| m.train));
        cells.extend(mean_std(&r.pearl, |m| m.train));
        cells.push(num(r
            .csp
            .as_ref()
            .or(r.pearl.as_ref())
            .and_then(|m| m.random_test)
            .map(|s| s.mean)));
        cells.extend(mean_std(&r.csp, |m| m.paths_per_action));
        cells.extend(mean_std(&r.csp, |m| m.flops_per_action));
        cells.extend(mean_std(&r.csp, |m| m.flops_per_decision));
        cells.push(
            r.csp
                .as_ref()
                .map_or(String::new(), |m| m.refused.to_string()),
        );
        cells.push(r.pearl_flops.to_string());
        for t in &r.timings {
            cells.push(num(t.as_ref().map(|t| t.median_ns)));
        }
        cells.push(num(r.csp.as_ref().and_then(|m| m.wall_s).map(|s| s.mean)));
        cells.push(num(r.pearl.as_ref().and_then(|m| m.wall_s).map(|s| s.mean)));
        let mean = |m: &Option<MethodRow>, f: fn(&MethodRow) -> Option<Stat>| {
            num(m.as_ref().and_then(f).map(|s| s.mean))
        };
        for (m, symbolic) in [(&r.csp, true), (&r.pearl, false)] {
            cells.push(
                m.as_ref()
                    .map_or(String::new(), |m| m.context_seeds.to_string()),
            );
            cells.push(mean(m, |m| m.own_minus_far));
            cells.push(mean(m, |m| m.own_minus_shuffled));
            cells.push(mean(m, |m| m.own_minus_prior));
            cells.push(mean(m, |m| m.own_gain));
            if symbolic {
                cells.push(mean(m, |m| m.path_sets));
                cells.push(mean(m, |m| m.coefficient_task_r2));
            }
            cells.push(mean(m, |m| m.probe_r2));
        }
        debug_assert_eq!(cells.len(), CSV_COLUMNS.len());
        s.push_str(&cells.join(","));
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::summary::{SUMMARY_FORMAT, SUMMARY_VERSION, SetResult, SummaryOptions, TaskExport};

    fn set(r: f64) -> SetResult {
        SetResult {
            mean_return: r,
            per_task: vec![r],
            mean_kept_paths: 0.0,
        }
    }

    fn export(selected: Vec<usize>, flops: Vec<usize>, ok: bool) -> TaskExport {
        TaskExport {
            task: 0,
            params: serde_json::json!({}),
            kept: selected.clone(),
            selected: if ok { selected } else { Vec::new() },
            flops: if ok { flops } else { Vec::new() },
            error: (!ok).then(|| "refused".to_string()),
        }
    }

    fn run(policy: PolicyKind, seed: u64, test: f64, exports: Vec<TaskExport>) -> RunSummary {
        RunSummary {
            format: SUMMARY_FORMAT.into(),
            version: SUMMARY_VERSION,
            options: SummaryOptions::default(),
            family: "cartpole-fl-ood".into(),
            policy,
            setting: Setting::Cpu,
            seed,
            checkpoint: "ckpt-000002".into(),
            trained_iterations: 2,
            iteration: 2,
            iterations: 2,
            env_steps: 1000.0,
            wall_s: 10.0,
            obs_dim: 4,
            action_dim: 2,
            latent_dim: 5,
            test: set(test),
            train: set(test + 1.0),
            random_test_return: 20.0,
            exports,
            pearl_actor_flops: 365_000,
            context: None,
            cross: None,
        }
    }

    #[test]
    fn seeds_are_averaged_with_the_sample_std_and_refused_exports_left_out() {
        let s = vec![
            run(
                PolicyKind::Symbolic,
                0,
                100.0,
                vec![
                    export(vec![2, 4], vec![10, 20], true),
                    export(vec![], vec![], false),
                ],
            ),
            run(
                PolicyKind::Symbolic,
                1,
                140.0,
                vec![export(vec![4, 4], vec![30, 30], true)],
            ),
            run(PolicyKind::Mlp, 0, 150.0, vec![]),
        ];
        let timings = vec![Timing {
            family: "cartpole-fl-ood".into(),
            variant: "csp-runtime-f32".into(),
            median_ns: 20.0,
            low_ns: 19.0,
            high_ns: 21.0,
        }];
        let rows = rows(&s, &timings);
        assert_eq!(rows.len(), 1);
        let csp = rows[0].csp.as_ref().unwrap();
        assert_eq!(csp.seeds, [0, 1]);
        let t = csp.test.unwrap();
        assert_eq!((t.mean, t.n), (120.0, 2));
        assert!((t.std - 800f64.sqrt()).abs() < 1e-12);
        // seed 0: (2+4)/2 = 3 paths, 15 flops/action, 30/decision; seed 1: 4, 30, 60.
        assert_eq!(csp.paths_per_action.unwrap().mean, 3.5);
        assert_eq!(csp.flops_per_action.unwrap().mean, 22.5);
        assert_eq!(csp.flops_per_decision.unwrap().mean, 45.0);
        assert_eq!((csp.exported, csp.refused), (2, 1));
        let pearl = rows[0].pearl.as_ref().unwrap();
        assert_eq!(pearl.test.unwrap().show(1), "150.0 (1 seed)");
        let md = markdown(&rows);
        assert!(
            md.contains("| cartpole-fl-ood | cpu | 2 / 1 | 120.0 ± 28.3 | 150.0 (1 seed) |"),
            "{md}"
        );
        assert!(md.contains("1 of 3 exports refused"), "{md}");
        assert!(md.contains("20.0 ns"), "{md}");
        let csv = csv(&rows);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 2);
        assert_eq!(lines[1].split(',').count(), CSV_COLUMNS.len());
        assert!(
            lines[1].starts_with("cartpole-fl-ood,cpu,2,1,120,"),
            "{csv}"
        );
    }

    #[test]
    fn families_follow_the_registry_order() {
        let mut a = run(PolicyKind::Mlp, 0, 1.0, vec![]);
        a.family = "hopper-params".into();
        let b = run(PolicyKind::Mlp, 0, 1.0, vec![]);
        let mut c = b.clone();
        c.setting = Setting::Paper;
        let r = rows(&[c, a, b], &[]);
        let keys: Vec<(&str, Setting)> = r.iter().map(|r| (r.family.as_str(), r.setting)).collect();
        assert_eq!(
            keys,
            [
                ("cartpole-fl-ood", Setting::Cpu),
                ("cartpole-fl-ood", Setting::Paper),
                ("hopper-params", Setting::Cpu)
            ]
        );
    }

    #[test]
    fn stat_ignores_non_finite_values() {
        assert_eq!(Stat::of(&[]), None);
        assert_eq!(Stat::of(&[f64::NAN]), None);
        let s = Stat::of(&[1.0, f64::NAN, 3.0]).unwrap();
        assert_eq!((s.mean, s.n), (2.0, 2));
        assert_eq!(format_ns(1500.0), "1.5 µs");
        assert_eq!(format_ns(2.5e6), "2.50 ms");
    }
}
