#!/usr/bin/env python3
"""PyTorch reference of csp-train's gradient step at paper sizes, run by hand.

    /tmp/torchvenv/bin/python csp-train/tools/torch_step/torch_step.py time --threads 1
    /tmp/torchvenv/bin/python csp-train/tools/torch_step/torch_step.py check
    /tmp/torchvenv/bin/python csp-train/tools/torch_step/torch_step.py flops
    /tmp/torchvenv/bin/python csp-train/tools/torch_step/torch_step.py matmul --threads 1

Sub-commands:

* `time`: median milliseconds per gradient step of each variant (`authors.py`, `efficient.py`)
  for the cart-pole (obs 4, action 1) and hopper (obs 11, action 3) sizes of
  csp-train/benches/step.rs: paper networks (critics 300-300-300, encoder 200-200-200,
  generator 64-64), meta-batch 10 x 256, context 100, architecture A, random replay data,
  schedule of iteration 5. The batch is sampled outside the timed region (as in the bench);
  everything else, noise included, is inside.
* `check`: both variants from the same weights on the same data and noise in float64: their
  losses and updated weights must agree (they are the same computation written two ways).
* `flops`: matrix-multiply FLOPs of one step of each variant (torch's FlopCounterMode) next to
  the count of the products csp-train's Rust step performs (computed from its code's shapes).
* `profile`: torch.profiler's operator table of one step.
* `matmul`: PyTorch's f32 `[2560 x 300] x [300 x 300]` rate, the product the README quotes for
  candle.

`compare.py` runs `time` interleaved with `cargo bench -p csp-train --bench step` and prints the
side-by-side table.
"""
import argparse
import json
import os
import statistics
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from authors import AuthorsStep  # noqa: E402
from csp_torch import (  # noqa: E402
    CPU_CASES, StepConfig, architecture_a, draw_noise, init_params, paper_config, random_buffers,
    sample_batch,
)
from efficient import EfficientStep  # noqa: E402

VARIANTS = {"authors": AuthorsStep, "efficient": EfficientStep}
ITERATION = 5  # the bench's schedule point (benches/step.rs: schedule::at(5, ...))


def config_for(case, config_dir):
    cfg = paper_config(case)
    if case in CPU_CASES and not config_dir:
        raise SystemExit(f"case {case}: the CPU setting needs --config-dir with {case}.toml "
                         "(`csp-train show-config --env FAMILY`)")
    if config_dir:
        path = os.path.join(config_dir, f"{case}.toml")
        cfg = StepConfig.from_toml(path, cfg.obs_dim, cfg.action_dim)
    return cfg


def time_case(cfg, variant, steps, warmup, seed=0):
    """Per-step milliseconds (after `warmup` untimed steps) and the last step's statistics."""
    params = init_params(cfg, seed)
    stepper = VARIANTS[variant](cfg, params)
    data_gen = torch.Generator().manual_seed(seed + 1)
    noise_gen = torch.Generator().manual_seed(seed + 2)
    buffers = random_buffers(cfg, data_gen)
    tau, l0 = cfg.schedule(ITERATION)
    times, stats = [], None
    for k in range(warmup + steps):
        batch = sample_batch(buffers, cfg, data_gen)
        t0 = time.perf_counter()
        noise = draw_noise(cfg, noise_gen, torch.float32)
        stats = stepper.step(batch, noise, tau, l0)
        if k >= warmup:
            times.append((time.perf_counter() - t0) * 1000.0)
    return times, stats


def cmd_time(args):
    torch.set_num_threads(args.threads)
    out = {"threads": args.threads, "torch": torch.__version__, "cases": {}}
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s), "
          f"{args.steps} timed steps after {args.warmup} warm-up steps")
    for case in args.case.split(","):
        cfg = config_for(case, args.config_dir)
        for variant in args.variant.split(","):
            times, stats = time_case(cfg, variant, args.steps, args.warmup)
            med = statistics.median(times)
            out["cases"].setdefault(case, {})[variant] = {"median_ms": med, "ms": times, "stats": stats}
            print(f"  {case:<9} {variant:<10} {med:8.1f} ms per step (min {min(times):.1f}, "
                  f"max {max(times):.1f}); q_loss {stats['q_loss']:.3f}, kl {stats['kl']:.3f}, "
                  f"log_pi {stats['log_pi']:.3f}", flush=True)
    if args.json:
        tmp = args.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump(out, f, indent=1)
        os.replace(tmp, args.json)


def cmd_check(args):
    """Both variants, same weights, data and noise, float64: report the largest differences."""
    torch.set_num_threads(args.threads)
    worst = 0.0
    for case in args.case.split(","):
        cfg = config_for(case, args.config_dir)
        if args.batch:
            cfg.batch_size = args.batch
        base = init_params(cfg, 7, torch.float64)
        data_gen = torch.Generator().manual_seed(8)
        buffers = random_buffers(cfg, data_gen, dtype=torch.float64)
        batches = [sample_batch(buffers, cfg, data_gen) for _ in range(args.steps)]
        noise_gen = torch.Generator().manual_seed(9)
        noises = [draw_noise(cfg, noise_gen, torch.float64) for _ in range(args.steps)]
        tau, l0 = cfg.schedule(ITERATION)
        runs = {}
        for variant, cls in VARIANTS.items():
            params = {k: v.detach().clone().requires_grad_(v.requires_grad) for k, v in base.items()}
            stepper = cls(cfg, params)
            stats = [stepper.step(bt, nz, tau, l0) for bt, nz in zip(batches, noises)]
            runs[variant] = (params, stats)
        (pa, sa), (pe, se) = runs["authors"], runs["efficient"]
        print(f"{case}: {args.steps} steps, float64, batch {cfg.batch_size}")
        for i, (x, y) in enumerate(zip(sa, se)):
            for k in x:
                rel = abs(x[k] - y[k]) / max(abs(x[k]), 1e-12)
                worst = max(worst, rel)
                if i == len(sa) - 1 or rel > args.tol:
                    print(f"  step {i} {k:<16} authors {x[k]: .10e}  efficient {y[k]: .10e}  rel {rel:.1e}")
        moved = 0.0
        for k in pa:
            d = (pa[k] - pe[k]).abs().max().item()
            scale = max((pa[k] - base[k]).abs().max().item(), 1e-300)
            moved = max(moved, d / scale)
        print(f"  largest parameter difference / largest parameter change: {moved:.1e}")
        worst = max(worst, moved)
    ok = worst <= args.tol
    print("same computation: " + ("yes" if ok else "NO") + f" (worst relative difference {worst:.1e}, "
          f"tolerance {args.tol:.0e})")
    sys.exit(0 if ok else 1)


def rust_matmul_flops(cfg):
    """The matrix products of one csp-train step (sac/step.rs, and nets/: critic.rs, encoder.rs, nn.rs,
    symbolic/network.rs), 2 m n k each, grouped by phase. Autograd's products (encoder, std
    net, generator, symbolic network) are counted as candle computes them: both operand
    gradients of every product whose operands are tracked."""
    t, b, s, a, n = cfg.meta_batch, cfg.batch_size, cfg.mask_samples, cfg.action_dim, cfg.obs_dim
    rows = t * b
    qs = [cfg.critic_input, *cfg.critic_hidden, 1]
    q_fwd = sum(2 * i * o for i, o in zip(qs, qs[1:]))  # per row
    q_wgrad = q_fwd + sum(2 * o for o in qs[1:])  # dW = x^T g, db = ones g
    q_dx = q_fwd  # every layer's input gradient (the first for z / the actions)
    es = [cfg.context_width, *cfg.encoder_hidden, 2 * cfg.latent_dim]
    e_fwd = sum(2 * i * o for i, o in zip(es, es[1:]))
    e_bwd = e_fwd + sum(2 * i * o for i, o in list(zip(es, es[1:]))[1:])  # no grad of the data
    ss = [n + cfg.latent_dim, *cfg.std_hidden, a]
    s_fwd = sum(2 * i * o for i, o in zip(ss, ss[1:]))
    arch = architecture_a(n)
    sym_fwd = 2 * (arch.n_weights) * 1  # per network per state: every weight once
    gen = 0
    for out in (arch.n_weights, arch.n_biases, arch.n_weights):
        gs = [cfg.latent_dim, *cfg.generator_hidden, out]
        gen += sum(2 * i * o for i, o in zip(gs, gs[1:])) * a * t
    ctx = t * cfg.context_size
    phases = {
        "encoder forward+backward": ctx * (e_fwd + e_bwd),
        "target (2 target critics, actor)": 2 * rows * q_fwd + rows * (s_fwd + a * sym_fwd) + gen,
        "critic loss (2 critics fwd+bwd)": 2 * rows * (q_fwd + q_wgrad + q_dx),
        "actor: 2 critics forward": 2 * s * rows * q_fwd,
        "actor: dQ/da, one critic per row": s * rows * q_dx,
        "actor forward+backward (sym, std, gen)": 3 * (rows * s_fwd + s * rows * a * sym_fwd + gen),
    }
    return phases


def cmd_flops(args):
    from torch.utils.flop_counter import FlopCounterMode

    torch.set_num_threads(args.threads)
    for case in args.case.split(","):
        cfg = config_for(case, args.config_dir)
        rust = rust_matmul_flops(cfg)
        print(f"{case}: csp-train's step, matrix products by phase (from its shapes)")
        for k, v in rust.items():
            print(f"  {k:<40} {v / 1e9:7.3f} GFLOP")
        print(f"  {'total':<40} {sum(rust.values()) / 1e9:7.3f} GFLOP")
        for variant, cls in VARIANTS.items():
            params = init_params(cfg, 0)
            stepper = cls(cfg, params)
            gen = torch.Generator().manual_seed(1)
            batch = sample_batch(random_buffers(cfg, gen), cfg, gen)
            noise = draw_noise(cfg, gen, torch.float32)
            tau, l0 = cfg.schedule(ITERATION)
            counter = FlopCounterMode(display=False)
            with counter:
                stepper.step(batch, noise, tau, l0)
            by_op = {str(k): v for k, v in counter.get_flop_counts().get("Global", {}).items()}
            detail = ", ".join(f"{k.split('.')[-1]} {v / 1e9:.2f}" for k, v in sorted(by_op.items()))
            print(f"  PyTorch {variant:<10} counted {counter.get_total_flops() / 1e9:7.3f} GFLOP ({detail})")


def cmd_profile(args):
    """torch.profiler's table of one step (after two warm-up steps) per case and variant."""
    from torch.profiler import ProfilerActivity, profile

    torch.set_num_threads(args.threads)
    for case in args.case.split(","):
        cfg = config_for(case, args.config_dir)
        for variant in args.variant.split(","):
            stepper = VARIANTS[variant](cfg, init_params(cfg, 0))
            gen = torch.Generator().manual_seed(1)
            buffers = random_buffers(cfg, gen)
            tau, l0 = cfg.schedule(ITERATION)
            for _ in range(2):
                stepper.step(sample_batch(buffers, cfg, gen), draw_noise(cfg, gen, torch.float32), tau, l0)
            batch, noise = sample_batch(buffers, cfg, gen), draw_noise(cfg, gen, torch.float32)
            with profile(activities=[ProfilerActivity.CPU]) as prof:
                stepper.step(batch, noise, tau, l0)
            print(f"{case}, {variant}, {args.threads} thread(s)")
            print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=args.rows))


def cmd_matmul(args):
    torch.set_num_threads(args.threads)
    x, w = torch.randn(2560, 300), torch.randn(300, 300)
    for _ in range(20):
        x @ w
    times = []
    for _ in range(args.steps):
        t0 = time.perf_counter()
        for _ in range(20):
            x @ w
        times.append((time.perf_counter() - t0) / 20)
    med = statistics.median(times)
    print(f"torch {torch.__version__}, {args.threads} thread(s): [2560 x 300] x [300 x 300] f32 "
          f"{med * 1e3:.3f} ms, {2 * 2560 * 300 * 300 / med / 1e9:.1f} GFLOP/s (median of {args.steps})")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name, help_ in (("time", "milliseconds per step"), ("check", "authors' == efficient"),
                        ("flops", "matrix-multiply FLOPs per step"), ("profile", "torch.profiler table"),
                        ("matmul", "PyTorch's product rate")):
        p = sub.add_parser(name, help=help_)
        p.add_argument("--threads", type=int, default=1, help="torch.set_num_threads (default 1)")
        p.add_argument("--case", default="cartpole,hopper",
                       help="comma-separated: cartpole and hopper (paper sizes, the default), "
                       + ", ".join(CPU_CASES) + " (the CPU setting, needs --config-dir)")
        p.add_argument("--config-dir", help="directory with <case>.toml from `csp-train show-config` "
                       "(`--setting paper` for the paper cases; default: the built-in copy of the "
                       "paper numbers)")
        if name in ("time", "profile"):
            p.add_argument("--variant", default="authors,efficient", help="authors, efficient or both")
        if name == "profile":
            p.add_argument("--rows", type=int, default=15, help="table rows (default 15)")
        if name == "time":
            p.add_argument("--steps", type=int, default=15, help="timed steps per case (default 15)")
            p.add_argument("--warmup", type=int, default=3, help="untimed steps first (default 3)")
            p.add_argument("--json", help="write the per-step times and statistics here")
        if name == "check":
            p.add_argument("--steps", type=int, default=2, help="steps compared (default 2)")
            p.add_argument("--batch", type=int, help="transitions per task (default: the config's)")
            p.add_argument("--tol", type=float, default=1e-8, help="relative tolerance (default 1e-8)")
        if name == "matmul":
            p.add_argument("--steps", type=int, default=15, help="repetitions of 20 products")
    args = ap.parse_args()
    if args.threads < 1:
        ap.error("--threads must be at least 1")
    commands = {"time": cmd_time, "check": cmd_check, "flops": cmd_flops, "profile": cmd_profile,
                "matmul": cmd_matmul}
    commands[args.cmd](args)


if __name__ == "__main__":
    main()
