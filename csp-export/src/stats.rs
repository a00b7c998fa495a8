//! Statistics like the paper's: paths per task and action, paths most tasks share, and the
//! cost of a formula against the PEARL actor it replaces.
//!
//! Operation counts ([`OpCount`]) count what evaluating the printed formula costs: arithmetic
//! (`+ - * /`, including the weight multiplications and the bias addition of every sum, but not
//! a multiplication by ±1) and function evaluations (`sin cos exp log tanh`, `cond`'s sigmoid);
//! the comparisons of clamps and guards are counted apart. The PEARL actor
//! `(n + latent) -> 300 -> 300 -> 300 -> 2A` is counted as 2 FLOPs per multiply-add
//! ([`pearl_actor_flops`]), ignoring biases and activations, which favours PEARL.

use crate::prune::describe_path;
use csp_runtime::{Expr, SymbolicArch};
use std::fmt::Write;

/// What evaluating a formula costs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OpCount {
    /// `+ - * /`.
    pub arithmetic: usize,
    /// `sin cos exp log tanh`.
    pub functions: usize,
    /// Comparisons of clamps and guards (`mul`: 4, `div`: 1, `exp`: 2, `log`: 1).
    pub comparisons: usize,
}

impl OpCount {
    /// Arithmetic plus function evaluations: the FLOPs of the formula.
    pub fn flops(self) -> usize {
        self.arithmetic + self.functions
    }

    fn add(&mut self, o: OpCount) {
        self.arithmetic += o.arithmetic;
        self.functions += o.functions;
        self.comparisons += o.comparisons;
    }
}

/// The operations of `e`, plus the `tanh` of the output transform when `with_tanh`.
pub fn count_ops(e: &Expr, with_tanh: bool) -> OpCount {
    let mut c = OpCount::default();
    count(e, &mut c);
    if with_tanh {
        c.functions += 1;
    }
    c
}

fn count(e: &Expr, c: &mut OpCount) {
    match e {
        Expr::Const(_) | Expr::Var(_) => {}
        Expr::Linear { terms, bias } => {
            c.arithmetic += terms.iter().filter(|(w, _)| w.abs() != 1.0).count();
            c.arithmetic += terms.len().saturating_sub(1) + usize::from(*bias != 0.0);
        }
        Expr::Call(op, _) => {
            let cost = op.info().cost;
            c.add(OpCount {
                arithmetic: cost.arithmetic,
                functions: cost.functions,
                comparisons: cost.comparisons,
            })
        }
        Expr::Product(..) | Expr::Quotient(..) => c.arithmetic += 1,
    }
    for child in e.children() {
        count(child, c);
    }
}

/// FLOPs of one forward pass of the PEARL actor `(obs + latent) -> 300 -> 300 -> 300 -> 2A`
/// (mean and log-std heads), at 2 per multiply-add.
pub fn pearl_actor_flops(obs_dim: usize, latent_dim: usize, action_dim: usize) -> usize {
    let macs = (obs_dim + latent_dim) * 300 + 300 * 300 * 2 + 300 * 2 * action_dim;
    2 * macs
}

/// One exported task's numbers, as the statistics need them.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskStats {
    /// Task label (e.g. `test task 3`).
    pub label: String,
    /// Task parameters, for the table.
    pub params: String,
    /// Per action: selected path indices (p > 0.5).
    pub selected: Vec<Vec<usize>>,
    /// Per action: paths kept in the formula.
    pub kept: Vec<usize>,
    /// Per action: operations of the printed formula (tanh included).
    pub ops: Vec<OpCount>,
}

/// Paths selected in at least this fraction of the tasks are listed as shared.
pub const SHARED_FRACTION: f64 = 0.9;

/// The statistics report over the test tasks of a run, as text.
pub fn report(
    tasks: &[TaskStats],
    arch: &SymbolicArch,
    obs_names: &[String],
    latent_dim: usize,
) -> String {
    let mut out = String::new();
    let Some(first) = tasks.first() else {
        return "no tasks\n".to_string();
    };
    let a = first.kept.len();
    let pearl = pearl_actor_flops(arch.n_inputs(), latent_dim, a);
    let _ = writeln!(
        out,
        "{} tasks, {} actions, {} paths per action network ({} operators)",
        tasks.len(),
        a,
        arch.n_weights(),
        arch.n_operators()
    );
    let _ = writeln!(out);
    let mut header = format!("{:<14} {:<36}", "task", "parameters");
    for i in 0..a {
        let _ = write!(header, " | a{i}: sel kept flops");
    }
    let _ = writeln!(out, "{header}");
    for t in tasks {
        let mut row = format!("{:<14} {:<36}", t.label, t.params);
        for i in 0..a {
            let _ = write!(
                row,
                " | {:>7} {:>4} {:>5}",
                t.selected[i].len(),
                t.kept[i],
                t.ops[i].flops()
            );
        }
        let _ = writeln!(out, "{row}");
    }
    let _ = writeln!(out);
    for i in 0..a {
        let sel: Vec<usize> = tasks.iter().map(|t| t.selected[i].len()).collect();
        let flops: Vec<usize> = tasks.iter().map(|t| t.ops[i].flops()).collect();
        let _ = writeln!(
            out,
            "action {i}: selected paths mean {:.1} (min {}, max {}); formula FLOPs mean {:.1} \
             (min {}, max {})",
            mean(&sel),
            sel.iter().min().unwrap_or(&0),
            sel.iter().max().unwrap_or(&0),
            mean(&flops),
            flops.iter().min().unwrap_or(&0),
            flops.iter().max().unwrap_or(&0),
        );
        let shared = shared_paths(tasks, i);
        let _ = writeln!(
            out,
            "  selected in >= {:.0}% of tasks: {}",
            SHARED_FRACTION * 100.0,
            if shared.is_empty() {
                "none".to_string()
            } else {
                shared
                    .iter()
                    .map(|(k, n)| {
                        format!(
                            "{} ({}/{})",
                            describe_path(arch, *k, obs_names),
                            n,
                            tasks.len()
                        )
                    })
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        );
    }
    let total: Vec<usize> = tasks
        .iter()
        .map(|t| t.ops.iter().map(|o| o.flops()).sum())
        .collect();
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "all actions: formula FLOPs mean {:.1} per task; PEARL actor ({}+{} -> 300 -> 300 -> \
         300 -> {}) {} FLOPs per forward pass: {:.0}x more",
        mean(&total),
        arch.n_inputs(),
        latent_dim,
        2 * a,
        pearl,
        pearl as f64 / mean(&total).max(1.0)
    );
    out
}

/// Paths selected in at least [`SHARED_FRACTION`] of the tasks for action `i`, with counts.
pub fn shared_paths(tasks: &[TaskStats], i: usize) -> Vec<(usize, usize)> {
    let mut counts = std::collections::BTreeMap::<usize, usize>::new();
    for t in tasks {
        for &k in &t.selected[i] {
            *counts.entry(k).or_default() += 1;
        }
    }
    let need = (SHARED_FRACTION * tasks.len() as f64).ceil() as usize;
    counts
        .into_iter()
        .filter(|&(_, n)| n >= need.max(1))
        .collect()
}

fn mean(v: &[usize]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<usize>() as f64 / v.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use csp_runtime::Op;

    #[test]
    fn operations_are_counted_as_the_printed_formula_computes() {
        // 0.83 x0 - sin(0.4 x1 - 0.1) + x0 * x1 + 0.5, then tanh
        let e = Expr::Linear {
            terms: vec![
                (0.83, Expr::Var(0)),
                (
                    -1.0,
                    Expr::Call(
                        Op::Sin,
                        vec![Expr::Linear {
                            terms: vec![(0.4, Expr::Var(1))],
                            bias: -0.1,
                        }],
                    ),
                ),
                (
                    1.0,
                    Expr::Product(Box::new(Expr::Var(0)), Box::new(Expr::Var(1))),
                ),
            ],
            bias: 0.5,
        };
        let c = count_ops(&e, true);
        // outer: 1 mul (0.83), 3 adds; inner: 1 mul, 1 add; product: 1; sin, tanh.
        assert_eq!(
            c,
            OpCount {
                arithmetic: 7,
                functions: 2,
                comparisons: 0
            }
        );
        assert_eq!(c.flops(), 9);
        let m = count_ops(
            &Expr::Call(Op::Mul, vec![Expr::Var(0), Expr::Var(1)]),
            false,
        );
        assert_eq!((m.flops(), m.comparisons), (1, 4));
    }

    #[test]
    fn the_pearl_actor_of_the_spec_costs_about_two_times_186k() {
        // The paper's figure for its actor: n = 11, A = 3 -> about 186,000 multiply-adds.
        assert_eq!(pearl_actor_flops(11, 5, 3), 2 * 186_600);
    }

    #[test]
    fn shared_paths_need_ninety_percent_of_tasks() {
        let t = |sel: Vec<usize>| TaskStats {
            label: String::new(),
            params: String::new(),
            selected: vec![sel],
            kept: vec![0],
            ops: vec![OpCount::default()],
        };
        let mut tasks: Vec<TaskStats> = (0..9).map(|_| t(vec![1, 2])).collect();
        tasks.push(t(vec![1]));
        assert_eq!(shared_paths(&tasks, 0), vec![(1, 10), (2, 9)]);
        tasks.push(t(vec![1]));
        // 9 of 11 is below 90%.
        assert_eq!(shared_paths(&tasks, 0), vec![(1, 11)]);
    }
}
