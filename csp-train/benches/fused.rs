//! The fused CPU operations against candle's operators and autograd, side by side.
//!
//! ```text
//! cargo bench -p csp-train --bench fused
//! ```
//!
//! * One hidden layer of a paper-size critic on a meta-batch (10 x 256 = 2560 rows, 300
//!   wide): forward `relu(x W + b)` and backward `(g W^T) * sign(x)`, each written with
//!   candle's operators and with [`csp_train::nets::fused`] (results equal to the bit).
//! * The symbolic network's forward and backward pass (`csp_train::nets::symbolic::kernel`) at the
//!   CPU setting's actor-loss sizes of lunar lander (architecture A, 8 inputs, 2 mask samples
//!   x 10 tasks x 2 actions) and Half-Cheetah-vel (architecture B, 20 inputs, 2 x 16 x 6), 128
//!   states per task: the weight gradient of `sum(f * r) + penalty`, through autograd and
//!   through the fused operation.
//! * The actor loss's relaxed masks on the generated weights
//!   (`csp_train::nets::symbolic::mask`) at the same sizes: the gradients of `sum(w_masked * r)`
//!   with respect to the selector's logits and the weights, through candle's operators and
//!   through the fused operation (equal to the bit).
//! * The actor loss's weight regularizers (`csp_train::nets::symbolic::regularizers`) on the
//!   generated weights and scores at the same sizes: the gradients of `mean |w| + mean_T
//!   sum relu(|s| - 6)`, through candle's operators and through the fused operations (equal
//!   to the bit).
//! * The relaxed masks' logistic noise (`csp_train::nets::noise`), one sample per weight, task
//!   and mask sample: the C library's logarithm per draw against the vectorized one (equal to
//!   the bit on these draws).
//! * A bias through autograd (`csp_train::nets::fused::bias_add` against `broadcast_add`):
//!   the gradients of `sum((h + b) * r)` for the encoder's first layer at the CPU setting
//!   (10 tasks x 100 context rows, 128 wide) and a layer of PEARL's actor (10 x 128 states, 300
//!   wide); and a hidden layer's bias and ReLU (`bias_add_relu` against `broadcast_add` then
//!   `relu`), `sum(relu(h + b) * r)`, at the same sizes.
//!
//! The two forms alternate in rounds and the medians of the rounds are compared, so a slow
//! spell of the shared machine hits both. Threads and allocator are the `csp-train` binary's:
//! products on `RAYON_NUM_THREADS`, element-wise ops on one thread (`CANDLE_NUM_THREADS=1`
//! unless set).

use anyhow::Result;
use candle_core::{DType, Device, Tensor, Var};
use csp_runtime::SymbolicArch;
use csp_train::nets::fused::{bias_add, bias_add_relu, bias_relu, relu_grad};
use csp_train::nets::noise::Noise;
use csp_train::nets::symbolic::mask::relaxed_masked_weights;
use csp_train::nets::symbolic::network::SymbolicNet;
use csp_train::nets::symbolic::regularizers::{hinge_sum, mean_abs};
use std::time::Instant;

/// The allocator of the `csp-train` binary (`csp_train::support::allocator`).
#[global_allocator]
static ALLOCATOR: csp_train::support::allocator::Allocator =
    csp_train::support::allocator::Allocator;

const ROWS: usize = 2560;
const WIDTH: usize = 300;
const ROUNDS: usize = 31;
const CALLS: usize = 20;

/// Milliseconds per call of `f`, timed over `CALLS` calls.
fn time(f: &dyn Fn() -> Result<Tensor>) -> Result<f64> {
    let t0 = Instant::now();
    for _ in 0..CALLS {
        std::hint::black_box(f()?);
    }
    Ok(t0.elapsed().as_secs_f64() * 1000.0 / CALLS as f64)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<()> {
    csp_train::support::allocator::keep_freed_memory();
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        // SAFETY: first thing in `main`, before any thread exists.
        unsafe { std::env::set_var("CANDLE_NUM_THREADS", "1") };
    }
    let dev = Device::Cpu;
    let x = Tensor::randn(0f32, 1.0, (ROWS, WIDTH), &dev)?;
    let w = Tensor::randn(0f32, 0.06, (WIDTH, WIDTH), &dev)?;
    let b = Tensor::randn(0f32, 0.1, WIDTH, &dev)?;
    let h = x.matmul(&w)?.relu()?;
    let g = Tensor::randn(0f32, 1.0, (ROWS, WIDTH), &dev)?;
    let wt = w.t()?;

    type Case<'a> = (&'a str, Box<dyn Fn() -> Result<Tensor> + 'a>);
    let cases: [(Case, Case); 2] = [
        (
            (
                "forward, candle ops",
                Box::new(|| Ok(x.matmul(&w)?.broadcast_add(&b)?.relu()?)),
            ),
            ("forward, fused", Box::new(|| bias_relu(x.matmul(&w)?, &b))),
        ),
        (
            (
                "backward, candle ops",
                Box::new(|| Ok((g.matmul(&wt)? * h.sign()?)?)),
            ),
            (
                "backward, fused",
                Box::new(|| relu_grad(g.matmul(&wt)?, &h)),
            ),
        ),
    ];
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "?".into());
    println!("one critic layer, {ROWS} x {WIDTH}, f32, RAYON_NUM_THREADS={threads}");
    for ((name_a, a), (name_b, b)) in &cases {
        // The fused results must be candle's, or the comparison means nothing.
        let diff = (a()? - b()?)?.abs()?.max_all()?.to_dtype(DType::F64)?;
        assert_eq!(
            diff.to_scalar::<f64>()?,
            0.0,
            "{name_b} differs from {name_a}"
        );
        compare(name_a, a, name_b, b)?;
    }
    symbolic_network(
        "lunar lander",
        SymbolicArch::architecture_a(8),
        (2 * 10, 10, 2),
    )?;
    symbolic_network(
        "Half-Cheetah-vel",
        SymbolicArch::architecture_b(20),
        (2 * 16, 16, 6),
    )?;
    relaxed_masks("lunar lander", (2, 10, 2), SymbolicArch::architecture_a(8))?;
    relaxed_masks(
        "Half-Cheetah-vel",
        (2, 16, 6),
        SymbolicArch::architecture_b(20),
    )?;
    for (name, sizes, arch) in [
        ("lunar lander", (2, 10, 2), SymbolicArch::architecture_a(8)),
        (
            "Half-Cheetah-vel",
            (2, 16, 6),
            SymbolicArch::architecture_b(20),
        ),
    ] {
        regularizers(name, sizes, &arch)?;
        logistic_noise(name, sizes, &arch)?;
    }
    for relu in [false, true] {
        bias_gradient("encoder layer", 1000, 128, relu)?;
        bias_gradient("PEARL actor layer", 1280, 300, relu)?;
    }
    Ok(())
}

/// The gradients of `sum((h + b) * r)` (`sum(relu(h + b) * r)` with `relu`) with respect to
/// `h: [rows, width]` and `b`, through candle's operators and through `bias_add`
/// (`bias_add_relu`), equal to the bit.
fn bias_gradient(name: &str, rows: usize, width: usize, relu: bool) -> Result<()> {
    let dev = Device::Cpu;
    let h = Var::from_tensor(&Tensor::randn(0f32, 1.0, (rows, width), &dev)?)?;
    let b = Var::from_tensor(&Tensor::randn(0f32, 0.1, width, &dev)?)?;
    let r = Tensor::randn(0f32, 1.0, (rows, width), &dev)?;
    let (h_t, b_t) = (h.as_tensor(), b.as_tensor());
    let grads = |fused: bool| -> Result<(Tensor, Tensor)> {
        let y = match (fused, relu) {
            (true, false) => bias_add(h_t, b_t)?,
            (true, true) => bias_add_relu(h_t, b_t)?,
            (false, false) => h_t.broadcast_add(b_t)?,
            (false, true) => h_t.broadcast_add(b_t)?.relu()?,
        };
        let g = (y * &r)?.sum_all()?.backward()?;
        let get = |t: &Tensor| g.get(t).expect("a gradient").clone();
        Ok((get(h_t), get(b_t)))
    };
    let ((dh0, db0), (dh1, db1)) = (grads(false)?, grads(true)?);
    for (a, b) in [(dh0, dh1), (db0, db1)] {
        let diff = (a - b)?.abs()?.max_all()?.to_scalar::<f32>()?;
        assert_eq!(diff, 0.0, "the fused bias differs from candle's operators");
    }
    let (what, candle, fused) = if relu {
        ("bias + ReLU", "broadcast_add + relu", "bias_add_relu")
    } else {
        ("bias", "broadcast_add", "bias_add")
    };
    println!("{what}, {name}: {rows} x {width}, forward + backward, f32 (equal to the bit)");
    compare(candle, &|| Ok(grads(false)?.1), fused, &|| {
        Ok(grads(true)?.1)
    })
}

/// The gradients of `sum(sigmoid((logits + noise) / tau) * w * r)` with respect to the logits
/// and the weights of `tasks x actions` networks with `samples` masks each, through candle's
/// operators and through the fused operation.
fn relaxed_masks(
    name: &str,
    (samples, tasks, actions): (usize, usize, usize),
    arch: SymbolicArch,
) -> Result<()> {
    let dev = Device::Cpu;
    let per_task = (tasks, actions, arch.n_weights());
    let all = (samples, tasks, actions, arch.n_weights());
    let logits = Var::from_tensor(&Tensor::randn(0f32, 2.0, per_task, &dev)?)?;
    let w = Var::from_tensor(&Tensor::randn(0f32, 0.5, per_task, &dev)?)?;
    let noise = Tensor::randn(0f32, 1.0, all, &dev)?;
    let r = Tensor::randn(0f32, 1.0, all, &dev)?;
    let grads = |fused: bool| -> Result<Tensor> {
        let masked = relaxed_masked_weights(logits.as_tensor(), w.as_tensor(), &noise, 0.5, fused)?;
        let g = (masked * &r)?.sum_all()?.backward()?;
        let get = |v: &Var| g.get(v.as_tensor()).expect("a gradient").clone();
        Ok(Tensor::stack(&[get(&logits), get(&w)], 0)?)
    };
    let what = format!(
        "relaxed masks, {name}: {samples} x {tasks} x {actions} x {} weights",
        arch.n_weights()
    );
    compare_bit_equal(&what, &grads)
}

/// Checks that `grads(true)` (fused) equals `grads(false)` (candle's operators) to the bit,
/// then times the two.
fn compare_bit_equal(what: &str, grads: &dyn Fn(bool) -> Result<Tensor>) -> Result<()> {
    let diff = (grads(false)? - grads(true)?)?.abs()?.max_all()?;
    assert_eq!(
        diff.to_scalar::<f32>()?,
        0.0,
        "{what}: fused differs from candle's"
    );
    println!("{what}, forward + backward, f32 (equal to the bit)");
    compare("candle ops", &|| grads(false), "fused", &|| grads(true))
}

/// The gradients of `mean |w| + mean_T sum relu(|s| - 6)` with respect to `[tasks, actions,
/// n_weights]` weights `w` and scores `s`, through candle's operators and the fused ones.
fn regularizers(
    name: &str,
    (_, tasks, actions): (usize, usize, usize),
    arch: &SymbolicArch,
) -> Result<()> {
    let dev = Device::Cpu;
    let per_task = (tasks, actions, arch.n_weights());
    let w = Var::from_tensor(&Tensor::randn(0f32, 0.5, per_task, &dev)?)?;
    let s = Var::from_tensor(&Tensor::randn(0f32, 4.0, per_task, &dev)?)?;
    let grads = |fused: bool| -> Result<Tensor> {
        let loss = (mean_abs(w.as_tensor(), fused)? + hinge_sum(s.as_tensor(), 6.0, fused)?)?;
        let g = loss.backward()?;
        let get = |v: &Var| g.get(v.as_tensor()).expect("a gradient").clone();
        Ok(Tensor::stack(&[get(&w), get(&s)], 0)?)
    };
    let what = format!(
        "weight regularizers, {name}: 2 x {tasks} x {actions} x {} values",
        arch.n_weights()
    );
    compare_bit_equal(&what, &grads)
}

/// One logistic sample per weight, task and mask sample, with the C library's logarithm per
/// draw (`ln(u / (1 - u))`, as the noise was drawn before) and with [`Noise::logistic`].
fn logistic_noise(
    name: &str,
    (samples, tasks, actions): (usize, usize, usize),
    arch: &SymbolicArch,
) -> Result<()> {
    use rand::{RngCore, SeedableRng};
    let dev = Device::Cpu;
    let shape = [samples, tasks, actions, arch.n_weights()];
    let n: usize = shape.iter().product();
    let rng = std::cell::RefCell::new(rand_chacha::ChaCha8Rng::seed_from_u64(0));
    let libc = || -> Result<Tensor> {
        let mut rng = rng.borrow_mut();
        let v: Vec<f32> = (0..n)
            .map(|_| {
                let u = (rng.next_u32() as f64 + 0.5) / 4_294_967_296.0;
                (u / (1.0 - u)).ln() as f32
            })
            .collect();
        Ok(Tensor::from_vec(v, &shape, &dev)?)
    };
    let vectorized = || -> Result<Tensor> {
        let mut rng = rng.borrow_mut();
        Noise {
            rng: &mut rng,
            device: &dev,
        }
        .logistic(&shape)
    };
    *rng.borrow_mut() = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let a = libc()?;
    *rng.borrow_mut() = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let b = vectorized()?;
    let differ = (a.ne(&b)?.to_dtype(DType::F32)?.sum_all()?).to_scalar::<f32>()?;
    println!("logistic noise, {name}: {n} draws ({differ} of them differ from the C library's)");
    compare("C library ln", &libc, "vectorized", &vectorized)
}

/// The weight gradient of `sum(f * r) + penalty` of `samples_tasks x actions` networks on
/// `tasks` sets of 128 states, through autograd and through the fused operation.
fn symbolic_network(
    name: &str,
    arch: SymbolicArch,
    (samples_tasks, tasks, actions): (usize, usize, usize),
) -> Result<()> {
    let dev = Device::Cpu;
    let (g, batch) = (samples_tasks * actions, 128);
    let w = Var::from_tensor(&Tensor::randn(0f32, 0.5, (g, arch.n_weights()), &dev)?)?;
    let b = Tensor::randn(0f32, 0.5, (g, arch.n_biases()), &dev)?;
    let x = Tensor::randn(0f32, 1.0, (tasks, arch.n_inputs(), batch), &dev)?;
    let r = Tensor::randn(0f32, 1.0, (g, batch), &dev)?;
    let grad = |net: &SymbolicNet| -> Result<Tensor> {
        let out = net.forward_grouped(w.as_tensor(), &b, &x, actions, true)?;
        let loss = ((&out.f * &r)?.sum_all()? + out.penalty_sum.expect("asked for"))?;
        Ok(loss
            .backward()?
            .get(w.as_tensor())
            .expect("a gradient")
            .clone())
    };
    let autograd = SymbolicNet::new(&arch).autograd_only();
    let fused = SymbolicNet::new(&arch);
    let (a, f) = (grad(&autograd)?, grad(&fused)?);
    let scale = a.abs()?.max_all()?.to_scalar::<f32>()?;
    let diff = (&a - &f)?.abs()?.max_all()?.to_scalar::<f32>()?;
    println!(
        "symbolic network, {name}: {g} networks x {batch} states, forward + backward, f32 \
         (largest gradient difference {:.1e} of the largest gradient)",
        diff / scale
    );
    compare("autograd", &|| grad(&autograd), "fused", &|| grad(&fused))
}

/// Times `a` and `b` in alternating rounds and prints their medians.
fn compare(
    name_a: &str,
    a: &dyn Fn() -> Result<Tensor>,
    name_b: &str,
    b: &dyn Fn() -> Result<Tensor>,
) -> Result<()> {
    {
        let (mut ta, mut tb) = (Vec::new(), Vec::new());
        for _ in 0..ROUNDS {
            ta.push(time(a)?);
            tb.push(time(b)?);
        }
        let (ma, mb) = (median(&mut ta), median(&mut tb));
        println!("  {name_a:<22} {ma:7.3} ms");
        println!(
            "  {name_b:<22} {mb:7.3} ms   {name_a} / {name_b} = {:.2}",
            ma / mb
        );
    }
    Ok(())
}
