#!/usr/bin/env bash
# The context study: trains variants of one family and seed (CPU setting) into
# runs/context/<family>/<variant>/seed<S>, then runs the context ablation on each
# (`csp-train evaluate --context-ablation`, ABLATION_RUNS runs per task and condition, default 5,
# seed 12345), writing
# ablation.json beside each run and printing its report. A finished run is not trained again
# and an unfinished one is resumed, so the script can be stopped and started again.
#
#   tools/context_study.sh lunarlander-params 0                  # every variant below
#   VARIANTS="encoder oracle" tools/context_study.sh cheetah-vel-ood 1
#   JOBS=2 tools/context_study.sh lunarlander-params 0           # two runs side by side
#
# Variants (flags added to the family's CPU setting):
#   encoder   --actor-z-grad false: z from PEARL's encoder, detached for the actor (the
#             appendix's method)
#   oracle    --context oracle: z is the task's standardised true parameters, no encoder
#   zgrad     --actor-z-grad: the actor loss also trains the encoder through z (the default)
#   mlp       --policy mlp: PEARL's neural actor (reads z as an input)
#   lowkl     --kl-weight 0.1: the KL term at PEARL's and the authors' code's weight (the
#             appendix's table and the default say 1.0), z not detached
#   mlp-lowkl PEARL's neural actor with the KL weight 0.1, z detached for it (its published
#             form; `mlp-lowkl-5x` is `--setting cpu-long --policy mlp`)
#   lowkl-ep2 lowkl with every training context drawn from two episodes of the encoder buffer
#             (--context-episodes 2), as narrow as the evaluation protocol's two trajectories
#   delta     zgrad with the context's next state replaced by its standardised change
#             (--context-delta)
#   lowkl-delta lowkl with the context's next state replaced by its standardised change
#             (--context-delta): how gravity or a mass shows in one step, at the scale of one
#             input rather than a few hundredths of it
#   lowkl-mean lowkl with the encoder's factors mean-pooled instead of multiplied
#             (--context-aggregate mean): every transition weighted alike
#   <v>-<N>x  any variant above with N times the gradient steps per iteration (the longer
#             budgets, for families the CPU setting leaves short of learning: `zgrad-5x`,
#             `lowkl-5x`, the same as `--setting cpu-long`; `encoder-10x`)
set -euo pipefail
cd "$(dirname "$0")/.."
family=${1:?usage: tools/context_study.sh FAMILY SEED}
seed=${2:?usage: tools/context_study.sh FAMILY SEED}
VARIANTS=${VARIANTS:-"encoder oracle zgrad"}
ROOT=${ROOT:-runs/context}
JOBS=${JOBS:-1}
ABLATION_RUNS=${ABLATION_RUNS:-5}

flags() {
    case $1 in
        *-[0-9]x | *-[0-9][0-9]x)
            local times=${1##*-}
            echo "$(flags "${1%-*}") --train-steps-per-iteration $((${times%x} * $(steps_per_iteration)))" ;;
        encoder) echo "--actor-z-grad false" ;;
        oracle) echo "--context oracle" ;;
        zgrad) echo "--actor-z-grad true" ;;
        mlp) echo "--policy mlp" ;;
        lowkl) echo "--actor-z-grad true --kl-weight 0.1" ;;
        mlp-lowkl) echo "--policy mlp --kl-weight 0.1" ;;
        lowkl-ep2) echo "--actor-z-grad true --kl-weight 0.1 --context-episodes 2" ;;
        delta) echo "--actor-z-grad true --context-delta" ;;
        lowkl-mean) echo "--actor-z-grad true --kl-weight 0.1 --context-aggregate mean" ;;
        lowkl-delta) echo "--actor-z-grad true --kl-weight 0.1 --context-delta" ;;
        *) echo "unknown variant $1 (encoder, oracle, zgrad, mlp, lowkl, mlp-lowkl, lowkl-ep2, delta, lowkl-delta, lowkl-mean)" >&2; exit 2 ;;
    esac
}

cargo xtask mujoco
cargo build --release -p csp-train --features mujoco
# A private copy: a later build without the `mujoco` feature (any `cargo bench -p csp-train`)
# replaces target/release/csp-train, and the ablation at the end must run the same binary.
mkdir -p "$ROOT/.bin"
bin=$ROOT/.bin/csp-train-$$
cp target/release/csp-train "$bin"
trap 'rm -f "$bin"' EXIT

# The family's CPU-setting gradient steps per iteration, from the trainer's own defaults.
steps_per_iteration() {
    "$bin" show-config --env "$family" | sed -n 's/^train_steps_per_iteration = //p'
}

train() {
    local dir=$ROOT/$family/$1/seed$seed
    if [ -f "$dir/config.toml" ]; then
        RAYON_NUM_THREADS=1 "$bin" resume --run "$dir" --quiet
    else
        mkdir -p "$(dirname "$dir")"
        # shellcheck disable=SC2046
        RAYON_NUM_THREADS=1 "$bin" train --env "$family" --seed "$seed" $(flags "$1") \
            --out "$dir" --quiet
    fi
}

running=0
for v in $VARIANTS; do
    flags "$v" >/dev/null
    mkdir -p "$ROOT/logs"
    train "$v" > "$ROOT/logs/$family-$v-seed$seed.log" 2>&1 &
    running=$((running + 1))
    if [ "$running" -ge "$JOBS" ]; then
        wait -n
        running=$((running - 1))
    fi
done
wait

for v in $VARIANTS; do
    dir=$ROOT/$family/$v/seed$seed
    echo "== $dir"
    "$bin" evaluate --run "$dir" --context-ablation --runs "$ABLATION_RUNS" --seed 12345 \
        --json "$dir/ablation.json" --plot "$dir/ablation.png"
done
