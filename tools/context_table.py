#!/usr/bin/env python3
"""Prints the context study's table (markdown) from the ablation.json files that
tools/context_study.sh writes under runs/context/<family>/<variant>/seed<S>/, then, for every
family and variant with two seeds or more, the test across seeds: the mean own - far (and the
own return) over seeds, its standard error, Student's t with seeds - 1 degrees of freedom, and
how many seeds have own > far; and the same test of own - shuffled, whose foreign formulas are
the test tasks' own in another order, so how good each formula is cancels and what is left is
whether a formula suits its own task better than the others. A seed is one sample: the test tasks within a run share its
training, so the seed-to-seed spread is the noise the gain must beat. Then, for every two
variants of one family at the same budget (the same `-<N>x` suffix, or none) with two seeds or
more in common, the paired test: the differences of own return and of own - far, seed by seed.
Last, where a cross.json (test tasks) or cross-train.json (train tasks) sits beside an
ablation.json (`csp-train evaluate --cross-matrix [--tasks train]`), the cross matrix's own
gain: what a task's own formula does on it beyond its task's difficulty and its formula's
quality, per seed and across seeds.

A study of the same model with more context (`csp-train evaluate --prior-trajectories N`,
tools/context_length.sh) sits beside them as ablation-prior<N>.json, cross-prior<N>.json and
cross-train-prior<N>.json; it is reported as the variant `<variant> prior<N>`, paired with the
variant's own protocol seed by seed.

    python3 tools/context_table.py [ROOT...]

ROOT defaults to runs/context and results/models. Under results/models a directory is named
<family>-<variant>-seed<S> (<family>-seed<S> for the default `encoder`); a run found under
both roots is counted once, from the first.
"""
import json
import math
import pathlib
import re
import sys
from collections import defaultdict

# Two-sided 5 % critical values of Student's t for 1-9 degrees of freedom.
T_CRIT_05 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262]


def fmt(v, digits=1, pct=False):
    if v is None:
        return "-"
    return f"{100 * v:.{digits}f} %" if pct else f"{v:.{digits}f}"


def gap(g):
    return f"{g['mean']:+.1f} ± {g['se']:.1f}"


def family_names():
    """The registry's family names, read from csp-envs (`FAMILY_NAMES`), their one home."""
    src = (pathlib.Path(__file__).resolve().parents[1] / "csp-envs/src/lib.rs").read_text()
    block = re.search(r"pub const FAMILY_NAMES: \[&str; \d+\] = \[(.*?)\];", src, re.S)
    if block is None:
        sys.exit("csp-envs/src/lib.rs: FAMILY_NAMES not found")
    return re.findall(r'"([^"]+)"', block.group(1))


def ablations(root):
    """(family, variant, seed, path) of every ablation.json under root, in either layout, and
    of every ablation-prior<N>.json (variant `<variant> prior<N>`)."""
    for f in sorted(root.glob("*/*/seed*/ablation*.json")):
        if (v := with_context_length(f.parts[-3], f)) is not None:
            yield f.parts[-4], v, f.parts[-2], f
    for f in sorted(root.glob("*-seed*/ablation*.json")):
        name, seed = f.parent.name.rsplit("-", 1)
        family = next((fam for fam in family_names() if name.startswith(fam)), None)
        if family is not None and (v := with_context_length(name[len(family) + 1 :] or "encoder", f)):
            yield family, v, seed, f


def with_context_length(variant, f):
    """The variant an ablation file reports: `variant` for ablation.json, `variant prior<N>`
    for ablation-prior<N>.json, None for any other name."""
    m = re.fullmatch(r"ablation(?:-prior(\d+))?\.json", f.name)
    if m is None:
        return None
    return variant if m.group(1) is None else f"{variant} prior{m.group(1)}"


def beside(f, name):
    """The file `name` (cross.json, cross-train.json) of the same study as the ablation file f:
    cross-prior8.json beside ablation-prior8.json."""
    return f.parent / (name.removesuffix(".json") + f.name.removeprefix("ablation"))


def main():
    roots = [pathlib.Path(r) for r in sys.argv[1:]] or [
        pathlib.Path("runs/context"),
        pathlib.Path("results/models"),
    ]
    found = {}
    for root in roots:
        for family, variant, seed, f in ablations(root):
            found.setdefault((family, seed, variant), f)
    if not found:
        sys.exit(f"no ablation.json under {', '.join(map(str, roots))} (run tools/context_study.sh first)")
    by_variant = defaultdict(list)
    by_seed = {}
    print(
        "| family, seed | z from | runs | own | far | shuffled | prior | own - far | own - prior "
        "| path sets | coeff. spread | coeff. R^2 from task | coeff. between / within | saturated "
        "| probe R^2 |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (family, seed, variant), f in sorted(found.items()):
        a = json.loads(f.read_text())
        own, far, shuffled, prior = a["mean"]
        by_variant[(family, variant)].append(
            (own, a["own_minus_far"]["mean"], a["own_minus_shuffled"]["mean"])
        )
        by_seed[(family, variant, seed)] = (own, a["own_minus_far"]["mean"])
        print(
            f"| {family}, {seed} | {variant} | {a['runs']} | {own:.1f} | {far:.1f} | {shuffled:.1f} | {prior:.1f} "
            f"| {gap(a['own_minus_far'])} | {gap(a['own_minus_prior'])} "
            f"| {a['path_sets'] if a['path_sets'] is not None else '-'} "
            f"| {fmt(a['coefficient_spread'], pct=True)} | {fmt(a.get('coefficient_task_r2'), 2)} "
            f"| {fmt(a.get('coefficient_variance_ratio'), 1)} "
            f"| {fmt(a.get('saturated_scores'), pct=True)} "
            f"| {fmt(a['probe_r2'], 2)} |"
        )
    across = [(k, v) for k, v in sorted(by_variant.items()) if len(v) >= 2]
    if across:
        print()
        print(
            "| family | z from | seeds | own return | own - far | t | own > far "
            "| own - shuffled | t |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
    for (family, variant), runs in across:
        n = len(runs)
        own_m, own_se = mean_se([r[0] for r in runs])
        gap_m, gap_se = mean_se([r[1] for r in runs])
        shuf_m, shuf_se = mean_se([r[2] for r in runs])
        crit = T_CRIT_05[min(n - 1, len(T_CRIT_05)) - 1]

        wins = sum(r[1] > 0 for r in runs)
        print(
            f"| {family} | {variant} | {n} | {own_m:.1f} ± {own_se:.1f} "
            f"| {gap_m:+.1f} ± {gap_se:.1f} | {t_text(gap_m, gap_se, crit)} | {wins} of {n} "
            f"| {shuf_m:+.1f} ± {shuf_se:.1f} | {t_text(shuf_m, shuf_se, crit)} |"
        )


    print_paired(by_seed)
    print_cross(found)


def print_cross(found):
    """Per family, variant and task set, the cross matrices' own gain (cross.json for the test
    tasks, cross-train.json for the train tasks, beside ablation.json: `csp-train evaluate
    --cross-matrix [--tasks train]`): per seed (mean ± s.e. over its tasks) and across seeds
    (the seed as the unit, as above), and the best other formula's margin."""
    by_variant = defaultdict(list)
    for (family, seed, variant), f in sorted(found.items()):
        for tasks, name in [("test", "cross.json"), ("train", "cross-train.json")]:
            c = beside(f, name)
            if c.exists():
                by_variant[(family, variant, tasks)].append((seed, json.loads(c.read_text())))
    if not by_variant:
        return
    print()
    print(
        "| family | z from | tasks | seeds | runs per cell | own gain per seed "
        "| own gain across seeds | t | best other - own |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for (family, variant, tasks), runs in sorted(by_variant.items()):
        n = len(runs)
        gains = [c["own_gain_mean"]["mean"] for _, c in runs]
        best = [sum(c["best_other_minus_own"]) / len(c["best_other_minus_own"]) for _, c in runs]
        per_seed = ", ".join(
            f"{c['own_gain_mean']['mean']:+.1f} ± {c['own_gain_mean']['se']:.1f}" for _, c in runs
        )
        cells = sorted({c["runs"] for _, c in runs})
        if n >= 2:
            m, se = mean_se(gains)
            crit = T_CRIT_05[min(n - 1, len(T_CRIT_05)) - 1]
            across, t = f"{m:+.1f} ± {se:.1f}", t_text(m, se, crit)
        else:
            across, t = "-", "-"
        print(
            f"| {family} | {variant} | {tasks} ({len(runs[0][1]['returns'])}) | {n} "
            f"| {', '.join(map(str, cells))} | {per_seed} | {across} | {t} | {sum(best) / n:+.1f} |"
        )


def budget(variant):
    """The `-<N>x` suffix of a variant's name ('' at the CPU setting's budget)."""
    m = re.search(r"-\d+x(?= |$)", variant)
    return m.group(0) if m else ""


def print_paired(by_seed):
    """The paired test of every two variants of a family at one budget with >= 2 common seeds."""
    variants = sorted({(f, v) for f, v, _ in by_seed})
    rows = []
    for i, (family, a) in enumerate(variants):
        for family_b, b in variants[i + 1 :]:
            if family_b != family or budget(a) != budget(b):
                continue
            # A study with more context is paired with its own variant's protocol only.
            if (" prior" in a or " prior" in b) and a.split(" prior")[0] != b.split(" prior")[0]:
                continue
            seeds = sorted(s for f, v, s in by_seed if f == family and v == a and (f, b, s) in by_seed)
            if len(seeds) < 2:
                continue
            own = [by_seed[(family, a, s)][0] - by_seed[(family, b, s)][0] for s in seeds]
            gain = [by_seed[(family, a, s)][1] - by_seed[(family, b, s)][1] for s in seeds]
            rows.append((family, a, b, seeds, mean_se(own), mean_se(gain)))
    if not rows:
        return
    print()
    print("| family | variant - variant | seeds | own return, paired | t | own - far, paired | t |")
    print("|---|---|---|---|---|---|---|")
    for family, a, b, seeds, (om, ose), (gm, gse) in rows:
        crit = T_CRIT_05[min(len(seeds) - 1, len(T_CRIT_05)) - 1]

        print(
            f"| {family} | {a} - {b} | {len(seeds)} | {om:+.1f} ± {ose:.1f} | {t_text(om, ose, crit)} "
            f"| {gm:+.1f} ± {gse:.1f} | {t_text(gm, gse, crit)} |"
        )


def t_text(m, se, crit):
    """Student's t of a mean m with standard error se, marked when beyond the 5 % value crit."""
    v = m / se if se > 0 else math.inf
    return f"{v:.2f}{' (p < 0.05)' if abs(v) > crit else ''}"


def mean_se(xs):
    """Mean and standard error (sample standard deviation / sqrt(n)) of xs."""
    n = len(xs)
    m = sum(xs) / n
    var = sum((x - m) ** 2 for x in xs) / (n - 1)
    return m, math.sqrt(var / n)


if __name__ == "__main__":
    main()
