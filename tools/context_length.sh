#!/usr/bin/env bash
# How much context the choice of formula needs: the context ablation and the test tasks' cross
# matrix of trained models, with the protocol's context grown from its two prior trajectories
# to N (`csp-train evaluate --prior-trajectories N`), on every seed of one variant of the
# context study (runs/context/<family>/<variant>/seed<S>, from tools/context_study.sh).
# Writes ablation-prior<N>.json, cross-prior<N>.json and their printed reports (.txt) beside
# each run's ablation.json; tools/context_table.py reports them as the variant
# `<variant> prior<N>`, paired with the variant's own protocol seed by seed. RUNS runs per task
# and condition (and per cell of the matrix), default 20; seed 12345, as the study's.
#
#   tools/context_length.sh lunarlander-params lowkl-5x 8         # every seed of lowkl-5x
#   RUNS=5 tools/context_length.sh cheetah-vel-ood zgrad-5x 4 8   # two context lengths
#   ROOT=results/models tools/context_length.sh lunarlander-params lowkl-5x 8   # a shipped model
#
# Under ROOT=results/models a model directory is named <family>-<variant>-seed<S>.
set -euo pipefail
cd "$(dirname "$0")/.."
usage="usage: tools/context_length.sh FAMILY VARIANT N [N...]"
family=${1:?$usage}
variant=${2:?$usage}
shift 2
[ $# -ge 1 ] || { echo "$usage" >&2; exit 2; }
ROOT=${ROOT:-runs/context}
RUNS=${RUNS:-20}

if [ "$ROOT" = results/models ]; then
    dirs=("$ROOT/$family-$variant"-seed*)
else
    dirs=("$ROOT/$family/$variant"/seed*)
fi
[ -e "${dirs[0]}" ] || { echo "no runs of $family $variant under $ROOT" >&2; exit 1; }

cargo xtask mujoco
cargo build --release -p csp-train --features mujoco
# A private copy, as tools/context_study.sh: a later build may replace the binary mid-way.
mkdir -p target/tmp
bin=target/tmp/csp-train-context-length-$$
cp target/release/csp-train "$bin"
trap 'rm -f "$bin"' EXIT

for n in "$@"; do
    for dir in "${dirs[@]}"; do
        echo "== $dir, $n prior trajectories"
        RAYON_NUM_THREADS=1 "$bin" evaluate --run "$dir" --context-ablation --runs "$RUNS" \
            --prior-trajectories "$n" --seed 12345 --json "$dir/ablation-prior$n.json" \
            | tee "$dir/ablation-prior$n.txt"
        RAYON_NUM_THREADS=1 "$bin" evaluate --run "$dir" --cross-matrix --runs "$RUNS" \
            --prior-trajectories "$n" --seed 12345 --json "$dir/cross-prior$n.json" \
            | tee "$dir/cross-prior$n.txt"
    done
done
python3 tools/context_table.py
