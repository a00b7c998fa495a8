#!/usr/bin/env python3
"""Prints the context study's table (markdown) from the ablation.json files that
tools/context_study.sh writes under runs/context/<family>/<variant>/seed<S>/.

    python3 tools/context_table.py [ROOT]        # ROOT defaults to runs/context
"""
import json
import pathlib
import sys


def fmt(v, digits=1, pct=False):
    if v is None:
        return "-"
    return f"{100 * v:.{digits}f} %" if pct else f"{v:.{digits}f}"


def gap(g):
    return f"{g['mean']:+.1f} ± {g['se']:.1f}"


def main():
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "runs/context")
    files = sorted(root.glob("*/*/seed*/ablation.json"))
    if not files:
        sys.exit(f"no ablation.json under {root} (run tools/context_study.sh first)")
    for f in files:
        family, variant, seed = f.parts[-4], f.parts[-3], f.parts[-2]
        a = json.loads(f.read_text())
        own, far, shuffled, prior = a["mean"]
        print(
            f"| {family}, {seed} | {variant} | {own:.1f} | {far:.1f} | {shuffled:.1f} | {prior:.1f} "
            f"| {gap(a['own_minus_far'])} | {gap(a['own_minus_prior'])} "
            f"| {a['path_sets'] if a['path_sets'] is not None else '-'} "
            f"| {fmt(a['coefficient_spread'], pct=True)} | {fmt(a.get('saturated_scores'), pct=True)} "
            f"| {fmt(a['probe_r2'], 2)} |"
        )


if __name__ == "__main__":
    main()
