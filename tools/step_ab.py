#!/usr/bin/env python3
"""Two builds of the step bench, taking turns: how much a cargo feature set changes a step.

The VM's speed drifts by 1.5-2x between minutes, so two builds are compared only side by
side: this script builds `cargo bench -p csp-train --bench step` with the flags of A and of B,
then runs the two binaries' `--child` in alternating order, round after round, on 1 and 2
threads, and prints per family the medians and the median of the rounds' ratios A / B:

    python3 tools/step_ab.py                                  # AVX2 gemm (A) against AVX-512 (B)
    python3 tools/step_ab.py --a "--no-default-features" --b "" --rounds 8 --steps 40
    python3 tools/step_ab.py --a-bin /tmp/step-before --b "" # a saved build of an earlier commit (A)

Each child times `--steps` gradient steps of every family's CSP case at the CPU setting
(`CSP_BENCH_CASES`, default "CPU setting, CSP") and measures candle's matmul rate, the floor's;
the last column is B's step over B's floor.
"""

import argparse
import collections
import json
import os
import re
import shlex
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def build(flags):
    """Builds the step bench with `flags`; returns the path of its executable."""
    cmd = ["cargo", "bench", "-p", "csp-train", "--bench", "step", "--no-run", "--message-format=json"]
    cmd += shlex.split(flags)
    out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True,
                         env=dict(os.environ, CARGO_INCREMENTAL="0")).stdout
    for line in out.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg.get("executable") and msg["target"]["name"] == "step":
            return msg["executable"]
    sys.exit(f"no step bench executable from: {' '.join(cmd)}")


def child(binary, threads, steps, cases):
    """One bench child: (matmul GFLOP/s, {family: (ms per step, floor ms)})."""
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads), CANDLE_NUM_THREADS=str(threads),
               CSP_BENCH_STEPS=str(steps), CSP_BENCH_CASES=cases)
    text = subprocess.run([binary, "--child"], env=env, check=True, capture_output=True, text=True).stdout
    rate = float(re.search(r"matmul rate ([\d.]+)", text)[1])
    per = {m[1]: (float(m[2]), float(m[3])) for m in
           re.finditer(r"^\s+(\S+), CPU setting, \w+: ([\d.]+) ms per gradient step.*?floor ([\d.]+) ms", text, re.M)}
    return rate, per


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--a", default="--no-default-features", help="cargo flags of build A")
    ap.add_argument("--b", default="", help="cargo flags of build B")
    ap.add_argument("--a-bin", help="a step bench executable to take as A instead of building one "
                    "(e.g. a copy of an earlier commit's target/release/deps/step-*)")
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--steps", type=int, default=40, help="timed steps per case and child")
    ap.add_argument("--cases", default="CPU setting, CSP")
    args = ap.parse_args()
    bins = {"A": args.a_bin or build(args.a), "B": build(args.b)}
    times = collections.defaultdict(dict)  # (family, threads) -> {(round, build): (ms, floor)}
    rates = collections.defaultdict(list)
    for r in range(args.rounds):
        for threads in (1, 2):
            for name in ("A", "B") if r % 2 == 0 else ("B", "A"):
                rate, per = child(bins[name], threads, args.steps, args.cases)
                rates[(threads, name)].append(rate)
                for family, v in per.items():
                    times[(family, threads)][(r, name)] = v
        print(f"round {r + 1} of {args.rounds} done", file=sys.stderr)

    a_name = args.a_bin or args.a
    print(f"A: `{a_name}`, B: `{args.b}`; {args.rounds} rounds of {args.steps} steps")
    for (threads, name), v in sorted(rates.items()):
        print(f"matmul rate, {threads} thread(s), {name}: {min(v):.0f}-{max(v):.0f} GFLOP/s")
    print()
    print("| family | threads | A | B | A / B (median of rounds) | range | B / its floor |")
    print("|---|---|---|---|---|---|---|")
    for (family, threads), cells in sorted(times.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        a = {r: v[0] for (r, n), v in cells.items() if n == "A"}
        b = {r: v for (r, n), v in cells.items() if n == "B"}
        ratios = [a[r] / b[r][0] for r in a if r in b]
        print(f"| {family} | {threads} | {statistics.median(a.values()):.1f} ms "
              f"| {statistics.median(v[0] for v in b.values()):.1f} ms | {statistics.median(ratios):.2f} "
              f"| {min(ratios):.2f}-{max(ratios):.2f} | {statistics.median(v[0] / v[1] for v in b.values()):.2f} |")


if __name__ == "__main__":
    main()
