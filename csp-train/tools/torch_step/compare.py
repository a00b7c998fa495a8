#!/usr/bin/env python3
"""Side-by-side speed of csp-train's gradient step and its PyTorch reference, run by
hand from the repository root:

    /tmp/torchvenv/bin/python csp-train/tools/torch_step/compare.py [--rounds 3] [--steps 10]

1. Builds `cargo bench -p csp-train --bench step` once (release, `--no-run`) and copies the
   bench binary, so a rebuild by someone else mid-run cannot mix versions; writes the paper
   settings of the cases with `csp-train show-config` for the PyTorch side
   (`--setting cpu` for the CPU-setting cases).
2. Runs rounds; each round runs, for 1 and then 2 threads, the bench's child exactly as
   `cargo bench` does (`RAYON_NUM_THREADS=n CANDLE_NUM_THREADS=1 step --child`) and
   `torch_step.py time --threads n` (both variants), on the chosen cases only (`--cases`,
   default all: the two paper-size cases and CSP at the CPU setting on cart-pole, lunar
   lander and hopper), alternating which goes first, so every
   number of a round was taken under the same load.
3. Prints per-round medians and the table: the median over rounds of each side's per-round
   median, and the median over rounds of the per-round ratio PyTorch / ours (> 1: ours faster).

Load average is recorded with every run, because the machine is shared.
"""
import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.path.join(HERE, "..", "..", ".."))
# case: (the bench's case name, family, setting); the CPU-setting cases are CSP's.
ALL_CASES = {
    "cartpole": ("cart-pole, paper sizes", "cartpole-fl-ood", "paper"),
    "hopper": ("hopper, paper sizes", "hopper-params", "paper"),
    "cartpole-cpu": ("cartpole-fl-ood, CPU setting, CSP", "cartpole-fl-ood", "cpu"),
    "lunarlander-cpu": ("lunarlander-params, CPU setting, CSP", "lunarlander-params", "cpu"),
    "hopper-cpu": ("hopper-params, CPU setting, CSP", "hopper-params", "cpu"),
}
CASES = dict(ALL_CASES)
RUST_LINE = re.compile(r"^\s+(.+?): ([\d.]+) ms per gradient step")


def run(cmd, env=None, what=""):
    r = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{what or cmd[0]} failed ({r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}")
    return r.stdout


def build(workdir):
    """The bench binary (copied into `workdir`) and the csp-train binary for show-config."""
    out = run(["cargo", "bench", "-p", "csp-train", "--bench", "step", "--no-run", "--message-format=json"],
              what="cargo bench --no-run")
    bench = cli = None
    for line in out.splitlines():
        try:
            msg = json.loads(line)
        except json.JSONDecodeError:
            continue
        if msg.get("reason") != "compiler-artifact" or not msg.get("executable"):
            continue
        if msg["target"]["name"] == "step":
            bench = msg["executable"]
        elif msg["target"]["name"] == "csp-train":
            cli = msg["executable"]
    if not bench:
        sys.exit("cargo bench --no-run produced no `step` bench executable")
    local = os.path.join(workdir, "step-bench")
    shutil.copy2(bench, local)
    if not cli:
        # Any release build will do for show-config (with or without MuJoCo); building one
        # here would replace a binary other runs may be using.
        cli = os.path.join(REPO, "target", "release", "csp-train")
        if not os.path.exists(cli):
            run(["cargo", "build", "--release", "-p", "csp-train"], what="cargo build --release -p csp-train")
    return local, cli


def write_configs(cli, workdir):
    for case, (_, family, setting) in CASES.items():
        text = run([cli, "show-config", "--env", family, "--setting", setting], what="csp-train show-config")
        with open(os.path.join(workdir, f"{case}.toml"), "w") as f:
            f.write(text)


def load():
    return os.getloadavg()[0]


def rust_round(bench, threads, steps):
    # Both PyTorch steps detach z for the actor, so the Rust step does too.
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads), CANDLE_NUM_THREADS="1", CSP_BENCH_STEPS=str(steps),
               CSP_BENCH_CASES="|".join(label for label, _, _ in CASES.values()), CSP_BENCH_ACTOR_Z_GRAD="false")
    before = load()
    out = run([bench, "--child"], env=env, what=f"bench child ({threads} threads)")
    found = {}
    for line in out.splitlines():
        m = RUST_LINE.match(line)
        if m:
            found[m.group(1)] = float(m.group(2))
    res = {}
    for case, (label, _, _) in CASES.items():
        if label not in found:
            sys.exit(f"bench output has no line `{label}: ... ms per gradient step`:\n{out}")
        res[case] = found[label]
    return res, before, out


def torch_round(python, threads, steps, warmup, workdir):
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads))
    path = os.path.join(workdir, f"torch-{threads}.json")
    before = load()
    out = run([python, os.path.join(HERE, "torch_step.py"), "time", "--threads", str(threads),
               "--case", ",".join(CASES), "--steps", str(steps), "--warmup", str(warmup), "--config-dir", workdir, "--json", path],
              env=env, what=f"torch_step.py time ({threads} threads)")
    with open(path) as f:
        data = json.load(f)
    mm = run([python, os.path.join(HERE, "torch_step.py"), "matmul", "--threads", str(threads)], env=env)
    gflops = float(re.search(r"([\d.]+) GFLOP/s", mm).group(1))
    res = {case: {v: d["median_ms"] for v, d in variants.items()} for case, variants in data["cases"].items()}
    stats = {case: {v: d["stats"] for v, d in variants.items()} for case, variants in data["cases"].items()}
    return res, stats, gflops, before, out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default 3)")
    ap.add_argument("--steps", type=int, default=10, help="timed steps per case and run (default 10)")
    ap.add_argument("--warmup", type=int, default=3, help="PyTorch warm-up steps (the bench uses 3)")
    ap.add_argument("--threads", default="1,2", help="thread counts (default 1,2)")
    ap.add_argument("--python", default=sys.executable, help="Python with torch (default: this one)")
    ap.add_argument("--cases", default=",".join(ALL_CASES),
                    help="comma-separated cases (default all: " + ", ".join(ALL_CASES) + ")")
    ap.add_argument("--json", help="write every number here")
    args = ap.parse_args()
    unknown = [c for c in args.cases.split(",") if c not in ALL_CASES]
    if unknown:
        ap.error(f"--cases: unknown {unknown} (expected some of {', '.join(ALL_CASES)})")
    CASES.clear()
    CASES.update({c: ALL_CASES[c] for c in args.cases.split(",")})
    if args.rounds < 1 or args.steps < 1:
        ap.error("--rounds and --steps must be at least 1")
    threads = [int(t) for t in args.threads.split(",")]
    workdir = tempfile.mkdtemp(prefix="torch_step-")
    bench, cli = build(workdir)
    write_configs(cli, workdir)
    commit = run(["git", "log", "-1", "--format=%h %s", "--", "csp-train/src", "csp-train/benches",
                  "csp-train/Cargo.toml"]).strip()
    dirty = run(["git", "status", "--short", "--", "csp-train/src", "csp-train/benches"]).strip()
    print(f"csp-train at {commit}" + (" (with uncommitted changes)" if dirty else ""))
    print(f"{args.rounds} rounds x threads {threads}, {args.steps} timed steps per case and run\n", flush=True)

    rounds = []
    t_start = time.time()
    for r in range(args.rounds):
        for th in threads:
            entry = {"round": r, "threads": th}
            order = ["rust", "torch"] if (r + th) % 2 == 0 else ["torch", "rust"]
            for side in order:
                if side == "rust":
                    entry["rust"], entry["load_rust"], _ = rust_round(bench, th, args.steps)
                else:
                    entry["torch"], entry["stats"], entry["torch_gflops"], entry["load_torch"], _ = torch_round(
                        args.python, th, args.steps, args.warmup, workdir)
            rounds.append(entry)
            line = ", ".join(
                f"{c}: ours {entry['rust'][c]:.0f}, authors {entry['torch'][c]['authors']:.0f}, "
                f"efficient {entry['torch'][c]['efficient']:.0f}" for c in CASES)
            print(f"round {r + 1}, {th} thread(s) [load {entry['load_rust']:.1f}/{entry['load_torch']:.1f}, "
                  f"torch matmul {entry['torch_gflops']:.0f} GFLOP/s]: {line} (ms)", flush=True)

    print(f"\nmedians over {args.rounds} rounds (each round: median of {args.steps} steps), ms per step; "
          f"ratio = PyTorch / ours per round, median (> 1: ours is faster)\n")
    print("| case | threads | ours (candle) | PyTorch authors' style | ratio | PyTorch efficient | ratio |")
    print("|---|---|---|---|---|---|---|")
    table = []
    for case in CASES:
        for th in threads:
            rs = [e for e in rounds if e["threads"] == th]
            ours = statistics.median(e["rust"][case] for e in rs)
            row = {"case": case, "threads": th, "ours": ours}
            cells = []
            for v in ("authors", "efficient"):
                row[v] = statistics.median(e["torch"][case][v] for e in rs)
                row[v + "_ratio"] = statistics.median(e["torch"][case][v] / e["rust"][case] for e in rs)
                cells.append(f"{row[v]:.1f} | {row[v + '_ratio']:.2f}")
            table.append(row)
            print(f"| {case} | {th} | {ours:.1f} | " + " | ".join(cells) + " |")
    print(f"wall-clock {time.time() - t_start:.0f} s")
    if args.json:
        tmp = args.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump({"commit": commit, "dirty": bool(dirty), "rounds": rounds, "table": table}, f, indent=1)
        os.replace(tmp, args.json)
    shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    main()
