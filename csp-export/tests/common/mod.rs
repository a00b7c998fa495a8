//! Shared fixtures: hand-made sparse checkpoints written through csp-train's own API, and
//! context files.
//!
//! A sparse checkpoint is an untrained model (`PolicyNets::new`, the same constructor training
//! uses) whose path selector's output layer is overwritten: weights 0 and bias +10 on chosen
//! paths, -10 elsewhere, so p = sigmoid(+-10) selects exactly those paths for every z, while
//! the parameter generator Phi(z) still makes the weights depend on z. Saved with csp-train's
//! metadata, it loads with `CspModel::load` like a trained run.

#![allow(dead_code)]

use candle_core::Device;
use csp_runtime::policy::Metadata;
use csp_runtime::{Expr, Op, Policy, SymbolicArch};
use csp_train::CspModel;
use csp_train::checkpoint::model_metadata;
use csp_train::config::{Setting, family_defaults};
use csp_train::inference::context::{ContextFile, collect_context};
use csp_train::nets::params::ParamStore;
use csp_train::nets::policy::PolicyNets;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

/// Flat weight index of layer `layer`'s slot `row` reading column `col`.
pub fn slot_path(arch: &SymbolicArch, layer: usize, row: usize, col: usize) -> usize {
    let l = arch.layer_layouts()[layer];
    l.weight_offset + row * l.in_width + col
}

/// Flat weight index of the output reading column `col`.
pub fn out_path(arch: &SymbolicArch, col: usize) -> usize {
    arch.output_weight_offset() + col
}

/// The cart-pole paths of the sparse fixture: the output reads theta, theta_dot,
/// mul(x, x_dot) of layer 1, sin(theta) and exp(theta_dot) of layer 4, and div(theta_dot, b)
/// of layer 3 (denominator: its bias alone).
pub fn cartpole_paths() -> Vec<usize> {
    let arch = SymbolicArch::architecture_a(4);
    let l3 = arch.layer_layouts()[3].out_offset; // log, exp, sin, sin, sin, cos, cos, cos
    let l2 = arch.layer_layouts()[2].out_offset; // div, div, div
    vec![
        out_path(&arch, 2),
        out_path(&arch, 3),
        // layer 0, mul0: slots 0 and 1 read x and x_dot.
        slot_path(&arch, 0, 0, 0),
        slot_path(&arch, 0, 1, 1),
        out_path(&arch, 4),
        // layer 3: exp (op 1) reads theta_dot, sin (op 2) reads theta.
        slot_path(&arch, 3, 1, 3),
        slot_path(&arch, 3, 2, 2),
        out_path(&arch, l3 + 1),
        out_path(&arch, l3 + 2),
        // layer 2: div0's numerator reads theta_dot.
        slot_path(&arch, 2, 0, 3),
        out_path(&arch, l2),
    ]
}

/// Writes a checkpoint of `family` selecting `paths` (every action) into `dir`.
pub fn sparse_checkpoint(dir: &Path, family: &str, seed: u64, paths: Option<&[usize]>) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let mut cfg = family_defaults(family, Setting::Cpu).unwrap();
    cfg.seed = seed;
    let fam = csp_envs::family(family).unwrap();
    let spec = fam.spec();
    let (n, a) = (spec.obs_dim, spec.action_dim);
    let mut ps = ParamStore::new(&Device::Cpu);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let model = PolicyNets::new(&mut ps, &cfg, n, a, &fam.sample_tasks(seed), &mut rng).unwrap();
    let n_weights = model.arch().unwrap().n_weights();
    let mut host = ps.to_host("").unwrap();
    if let Some(paths) = paths {
        let names: Vec<String> = host
            .names()
            .filter(|s| s.starts_with("actor.") && s.contains(".scores.l"))
            .cloned()
            .collect();
        let last = names
            .iter()
            .filter_map(|s| {
                s.rsplit(".scores.l")
                    .next()?
                    .split('.')
                    .next()?
                    .parse::<usize>()
                    .ok()
            })
            .max()
            .expect("the selector has layers");
        for name in names {
            if name.ends_with(&format!(".scores.l{last}.w")) {
                let (shape, data) = host.get(&name).unwrap().clone();
                host.insert_raw(&name, shape, vec![0.0; data.len()]);
            } else if name.ends_with(&format!(".scores.l{last}.b")) {
                let (shape, data) = host.get(&name).unwrap().clone();
                assert_eq!(data.len(), a * n_weights, "{name}: {shape:?}");
                let mut b = vec![-10.0f32; data.len()];
                for m in 0..a {
                    for &k in paths {
                        b[m * n_weights + k] = 10.0;
                    }
                }
                host.insert_raw(&name, shape, b);
            }
        }
    }
    let tasks = csp_envs::family(family).unwrap().sample_tasks(seed);
    let meta = model_metadata(&cfg, n, a, &tasks, 1).unwrap();
    let file = dir.join("model.safetensors");
    host.save(&file, &meta).unwrap();
    file
}

/// A context file for test task `k` of the model at `run`, written next to it as `name`, its
/// `run` field relative to the context's directory.
pub fn write_context(run: &Path, k: usize, name: &str) -> PathBuf {
    let model = CspModel::load(run, &Device::Cpu).unwrap();
    let task = model.test_tasks()[k].clone();
    let mut ctx = collect_context(&model, &task, 11).unwrap();
    ctx.run = run.file_name().unwrap().to_string_lossy().into_owned();
    ctx.label = Some(format!("test task {k}"));
    let path = run.parent().unwrap().join(name);
    ctx.save(&path).unwrap();
    path
}

/// Reads a context file back (to derive broken variants from it).
pub fn read_context(path: &Path) -> ContextFile {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn v(i: usize) -> Expr {
    Expr::Var(i)
}
fn lin(terms: Vec<(f64, Expr)>, bias: f64) -> Expr {
    Expr::Linear { terms, bias }
}
fn call(op: Op, args: Vec<Expr>) -> Expr {
    Expr::Call(op, args)
}

/// Policies covering every node kind and operator, with guards that bind on part of the
/// states below (|x| up to 50).
pub fn fixture_policies() -> Vec<Policy> {
    let mut meta = Metadata::unbounded(3, 2);
    meta.obs_names = vec!["x".into(), "x_dot".into(), "theta".into()];
    meta.action_low[1] = -2.0;
    meta.action_high[1] = 0.5;
    let every_op = Policy {
        meta: meta.clone(),
        actions: vec![
            lin(
                vec![
                    (0.83, v(0)),
                    (-1.2, call(Op::Sin, vec![lin(vec![(0.4, v(2))], -0.1)])),
                    (1.0, call(Op::Mul, vec![lin(vec![(7.5, v(1))], 3.0), v(0)])),
                    (
                        -1.0,
                        call(Op::Div, vec![v(2), lin(vec![(0.1, v(1))], 0.005)]),
                    ),
                    (2.5e-7, call(Op::Exp, vec![lin(vec![(0.3, v(0))], 1.0)])),
                    (0.125, call(Op::Log, vec![lin(vec![(0.2, v(2))], -0.5)])),
                    (
                        3.0,
                        call(
                            Op::Cond,
                            vec![
                                v(0),
                                call(Op::Cos, vec![v(1)]),
                                lin(vec![(-2.0, v(2))], 0.0),
                            ],
                        ),
                    ),
                    (1.0, call(Op::Id, vec![v(1)])),
                ],
                -0.0625,
            ),
            lin(
                vec![
                    (
                        1.0,
                        Expr::Product(Box::new(v(0)), Box::new(call(Op::Sin, vec![v(1)]))),
                    ),
                    (
                        -0.5,
                        Expr::Quotient(
                            Box::new(lin(vec![(1.0, v(2))], 1.0)),
                            Box::new(lin(vec![(1.0, v(0)), (1.0, v(1))], 100.0)),
                        ),
                    ),
                    (
                        4.0,
                        lin(
                            vec![
                                (2.0, v(1)),
                                (-1.0, Expr::Product(Box::new(v(1)), Box::new(v(2)))),
                            ],
                            0.5,
                        ),
                    ),
                ],
                1e17,
            ),
        ],
    };
    let constant = Policy {
        meta: Metadata::unbounded(2, 1),
        actions: vec![Expr::Const(-0.75)],
    };
    let single = Policy {
        meta: Metadata::unbounded(1, 1),
        actions: vec![call(Op::Mul, vec![v(0), v(0)])],
    };
    vec![every_op, constant, single]
}
