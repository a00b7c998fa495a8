#!/usr/bin/env python3
"""The CPU-setting gradient step of this checkout against an older commit's, on this machine.

A step time measured on another machine, or in another of this VM's spells, says little about
the code: the VM's speed drifts by 1.5-2x. This script builds csp-train at REV (a git worktree
and a target directory of its own under --out), then trains each family with both binaries at
once, one thread each, side by side on the two cores, and compares their `ms_per_grad_step`
(metrics.csv) in the same minutes:

    python3 tools/step_against.py 1374c9e                       # every family, 2 rounds
    python3 tools/step_against.py 1374c9e --families lunarlander-params --full-run

Each round trains `--iterations` iterations of seed 0 at the CPU setting with both binaries;
a family's figure is the median over its rounds of the median over iterations (iteration 0,
which warms the allocator and caches, is left out). Rounds alternate what this checkout runs:
`--actor-z-grad false` (the same work as a build from before that flag, whose step detached z
for the actor) and the default configuration. `--full-run` trains the family's whole CPU-setting
run with both (the records' evaluation included) and compares wall-clock seconds.

The results go to OUT/step-against-REV.json (`--table-only` prints them again) and a Markdown
table on stdout.
"""

import argparse
import csv
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# What this checkout runs in each round, in turn. The first does the older step's work.
VARIANTS = [("same work", ["--actor-z-grad", "false"]), ("default", [])]


def sh(cmd, **kw):
    print("+", " ".join(str(c) for c in cmd), file=sys.stderr)
    return subprocess.run(cmd, check=True, **kw)


def build(rev):
    """csp-train (with MuJoCo) at this checkout and at REV (its worktree and target directory
    under runs/step-against/, kept for the next call); returns both binaries."""
    out = ROOT / "runs" / "step-against"
    mujoco = ROOT / "target" / "mujoco" / "lib"
    if not (mujoco / "libmujoco.so").exists():
        sh(["cargo", "xtask", "mujoco"], cwd=ROOT)
    env = dict(os.environ, CARGO_INCREMENTAL="0", MUJOCO_DYNAMIC_LINK_DIR=str(mujoco))
    sh(["cargo", "build", "--release", "-p", "csp-train", "--features", "mujoco"], cwd=ROOT, env=env)
    src = out / f"src-{rev}"
    if not src.exists():
        sh(["git", "worktree", "add", "--detach", "-f", str(src), rev], cwd=ROOT)
    target = out / f"target-{rev}"
    if not target.exists() and (ROOT / "target" / "release").exists():
        # Same dependency versions build to the same artifacts: start from this checkout's.
        target.mkdir(parents=True)
        sh(["cp", "-r", str(ROOT / "target" / "release"), str(target / "release")])
    env["CARGO_TARGET_DIR"] = str(target)
    sh(["cargo", "build", "--release", "-p", "csp-train", "--features", "mujoco"], cwd=src, env=env)
    return target / "release" / "csp-train", ROOT / "target" / "release" / "csp-train"


def train_pair(old, new, family, flags_old, flags_new, out):
    """Trains with both binaries at once, one thread each; returns their metrics rows."""
    env = dict(os.environ, RAYON_NUM_THREADS="1", CANDLE_NUM_THREADS="1")
    out.mkdir(parents=True, exist_ok=True)
    procs = []
    for name, binary, flags in (("old", old, flags_old), ("new", new, flags_new)):
        run = out / name
        shutil.rmtree(run, ignore_errors=True)
        cmd = [str(binary), "train", "--env", family, "--seed", "0", "--quiet", "--out", str(run)]
        log = open(out / f"{name}.log", "w")
        procs.append((run, subprocess.Popen(cmd + flags, env=env, stdout=log, stderr=log)))
    rows = []
    for run, p in procs:
        if p.wait() != 0:
            sys.exit(f"training failed: see {run}.log")
        rows.append(list(csv.DictReader(open(run / "metrics.csv"))))
    return rows


def step_ms(rows):
    """Median ms per gradient step over the iterations after the first."""
    return statistics.median(float(r["ms_per_grad_step"]) for r in rows[1:])


def git_names(rev, folder):
    """The names in `folder` at commit `rev` (none when it has no such folder)."""
    listing = subprocess.run(["git", "ls-tree", "--name-only", f"{rev}:{folder}"], cwd=ROOT,
                             capture_output=True, text=True)
    return listing.stdout.split()


def recorded_families(rev):
    """The families with CSP run records at the CPU setting in REV's results/runs."""
    families = [f for f in git_names(rev, "results/runs") if git_names(rev, f"results/runs/{f}/cpu/symbolic")]
    if not families:
        sys.exit(f"{rev} has no CSP run records under results/runs/*/cpu/symbolic; name --families")
    return families


def record_ms(rev, family):
    """REV's committed CSP run records: seed 0's mean ms_per_grad_step (the figure a target
    quoted) and the range of the seeds' medians."""
    base = f"results/runs/{family}/cpu/symbolic"
    seed0, medians = None, []
    for seed in git_names(rev, base):
        text = subprocess.run(
            ["git", "show", f"{rev}:{base}/{seed}/metrics.csv"], cwd=ROOT, capture_output=True, text=True
        ).stdout
        ms = [float(r["ms_per_grad_step"]) for r in csv.DictReader(text.splitlines())]
        if ms:
            medians.append(statistics.median(ms))
            if seed == "seed0":
                seed0 = statistics.mean(ms)
    if not medians:
        return ""
    head = f"{seed0:.1f} ms" if seed0 is not None else "no seed 0"
    return f"{head} ({min(medians):.1f}-{max(medians):.1f})"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rev", help="the older commit (e.g. the one whose run records set a target)")
    ap.add_argument("--families", nargs="+", help="default: every family with CSP run records at REV")
    ap.add_argument("--rounds", type=int, default=2, help="rounds per family (alternating variants)")
    ap.add_argument("--iterations", type=int, default=4, help="iterations per round")
    ap.add_argument("--full-run", action="store_true", help="whole CPU-setting runs, wall-clock")
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "step-against",
                    help="where the runs and step-against-REV.json go")
    ap.add_argument("--table-only", action="store_true", help="print the table of the saved results")
    args = ap.parse_args()
    args.out = args.out.resolve()
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.families:
        args.families = recorded_families(args.rev)
    saved = args.out / f"step-against-{args.rev}.json"
    if args.table_only:
        results = json.loads(saved.read_text())
        args.families = [f for f in args.families if any(r["family"] == f for r in results)]
        return print_table(args, results)
    old, new = build(args.rev)

    results = []
    for family in args.families:
        for r in range(args.rounds):
            variant, flags_new = VARIANTS[r % len(VARIANTS)]
            common = [] if args.full_run else ["--iterations", str(args.iterations), "--eval-runs", "1", "--eval-train-tasks", "2"]
            t0 = time.time()
            old_rows, new_rows = train_pair(old, new, family, common, common + flags_new, args.out / family / f"round{r}")
            row = {
                "family": family,
                "round": r,
                "variant": variant,
                "old_ms": step_ms(old_rows),
                "new_ms": step_ms(new_rows),
                "old_wall_s": float(old_rows[-1]["wall_s"]),
                "new_wall_s": float(new_rows[-1]["wall_s"]),
            }
            results.append(row)
            print(f"{family} round {r} ({variant}): old {row['old_ms']:.1f} ms, new {row['new_ms']:.1f} ms, "
                  f"{time.time() - t0:.0f} s", file=sys.stderr)
            saved.write_text(json.dumps(results, indent=1))
    print_table(args, results)


def print_table(args, results):
    print(f"| family | records at {args.rev}: seed 0's mean (seeds' medians) | {args.rev} here | this checkout, same work | ratio | this checkout, default | ratio |")
    print("|---|---|---|---|---|---|---|")
    for family in args.families:
        rows = [r for r in results if r["family"] == family]
        old_ms = statistics.median(r["old_ms"] for r in rows)
        cells = [family, record_ms(args.rev, family), f"{old_ms:.1f} ms"]
        for variant, _ in VARIANTS:
            v = [r for r in rows if r["variant"] == variant]
            if v:
                ratio = statistics.median(r["old_ms"] / r["new_ms"] for r in v)
                cells += [f"{statistics.median(r['new_ms'] for r in v):.1f} ms", f"{ratio:.2f}"]
            else:
                cells += ["", ""]
        print("| " + " | ".join(cells) + " |")
        if args.full_run:
            for r in rows:
                print(f"  round {r['round']} ({r['variant']}): wall-clock {r['old_wall_s']:.0f} s at {args.rev}, "
                      f"{r['new_wall_s']:.0f} s here ({r['old_wall_s'] / r['new_wall_s']:.2f}x)")


if __name__ == "__main__":
    main()
