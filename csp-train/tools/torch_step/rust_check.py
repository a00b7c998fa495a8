#!/usr/bin/env python3
"""Runs the PyTorch reference on csp-train's own weights and data, next to csp-train's step.

    /tmp/torchvenv/bin/python csp-train/tools/torch_step/rust_check.py [--steps 3]

Builds and runs `rust_dump/` (csp-train's public API, the bench's seeds and random replay
data: it writes the initial parameters, the batches and the `StepStats` of each step), then runs
both PyTorch variants from those parameters on those batches and prints the statistics side by
side. The step's noise (z, masks, action noise) is drawn by each side from its own generator,
so only noise-free quantities can agree exactly: the KL term of the first step depends on the
encoder and the context alone. The others agree up to the noise's effect.
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from torch_step import ITERATION, VARIANTS, config_for  # noqa: E402
from csp_torch import draw_noise, init_params  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.path.join(HERE, "..", "..", ".."))
BATCH_FIELDS = ("obs", "actions", "rewards", "next_obs", "terminated", "context")


def read_safetensors(path):
    """`{name: float32 tensor}` of a safetensors file (the format is a JSON header + raw data)."""
    with open(path, "rb") as f:
        data = f.read()
    n = int.from_bytes(data[:8], "little")
    header = json.loads(data[8:8 + n])
    base = 8 + n
    out = {}
    for name, v in header.items():
        if name == "__metadata__":
            continue
        if v["dtype"] != "F32":
            sys.exit(f"{path}: tensor `{name}` is {v['dtype']}, expected F32")
        s, e = v["data_offsets"]
        out[name] = torch.frombuffer(bytearray(data[base + s:base + e]), dtype=torch.float32).reshape(v["shape"])
    return out


def dump(steps, out):
    crate = os.path.join(HERE, "rust_dump")
    shutil.copy2(os.path.join(REPO, "Cargo.lock"), os.path.join(crate, "Cargo.lock"))
    env = dict(os.environ, CARGO_TARGET_DIR=os.path.join(REPO, "target"), RAYON_NUM_THREADS="1",
               CANDLE_NUM_THREADS="1")
    cmd = ["cargo", "run", "--release", "-q", "--manifest-path", os.path.join(crate, "Cargo.toml"), "--",
           out, str(steps)]
    r = subprocess.run(cmd, cwd=REPO, env=env)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({r.returncode})")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=3, help="steps per case (default 3)")
    ap.add_argument("--dump-dir", help="reuse (or keep) the dump here instead of a temporary directory")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    out = args.dump_dir or tempfile.mkdtemp(prefix="torch_step_dump-")
    if not (args.dump_dir and os.path.exists(os.path.join(out, "hopper.json"))):
        dump(args.steps, out)
    for case in ("cartpole", "hopper"):
        cfg = config_for(case, None)
        tensors = read_safetensors(os.path.join(out, f"{case}.safetensors"))
        with open(os.path.join(out, f"{case}.json")) as f:
            rust = json.load(f)
        ours = init_params(cfg)
        names = {k for k in tensors if not k.startswith("batch")}
        if names != set(ours):
            sys.exit(f"{case}: parameter names differ; only in csp-train: {sorted(names - set(ours))}, "
                     f"only here: {sorted(set(ours) - names)}")
        for k, v in ours.items():
            if tuple(tensors[k].shape) != tuple(v.shape):
                sys.exit(f"{case}: `{k}` is {list(tensors[k].shape)} in csp-train, {list(v.shape)} here")
        steps = len(rust["stats"])
        tau, l0 = cfg.schedule(ITERATION)
        if abs(tau - rust["temperature"]) > 1e-12 or abs(l0 - rust["l0_target"]) > 1e-12:
            sys.exit(f"{case}: schedule differs: ({tau}, {l0}) here, "
                     f"({rust['temperature']}, {rust['l0_target']}) in csp-train")
        results = {}
        for variant, cls in VARIANTS.items():
            params = {k: tensors[k].clone().requires_grad_(ours[k].requires_grad) for k in ours}
            stepper = cls(cfg, params)
            gen = torch.Generator().manual_seed(2)
            results[variant] = [
                stepper.step({f: tensors[f"batch{k}.{f}"] for f in BATCH_FIELDS}, draw_noise(cfg, gen, torch.float32),
                             tau, l0)
                for k in range(steps)
            ]
        print(f"\n{case}: csp-train's initial weights and batches, {steps} steps (noise: each side its own)")
        print(f"  {'step':<5}{'statistic':<17}{'csp-train':>14}{'authors':>14}{'efficient':>14}")
        for k in range(steps):
            for name, value in rust["stats"][k].items():
                a, e = results["authors"][k][name], results["efficient"][k][name]
                print(f"  {k:<5}{name:<17}{value:14.6g}{a:14.6g}{e:14.6g}")
        kl_r, kl_e = rust["stats"][0]["kl"], results["efficient"][0]["kl"]
        rel = abs(kl_r - kl_e) / abs(kl_r)
        print(f"  first step's KL (noise-free): relative difference {rel:.1e}")
        if rel > 1e-4:
            sys.exit(f"{case}: the KL of identical weights and context differs ({kl_r} vs {kl_e})")
    if not args.dump_dir:
        shutil.rmtree(out, ignore_errors=True)


if __name__ == "__main__":
    main()
