#!/usr/bin/env bash
# Trains the results matrix of issue 7: CSP (symbolic) and PEARL (mlp) per family and seed, CPU
# setting, into runs/matrix/<family>/<policy>/seed<S>, one run after the other. A finished run
# is skipped and an unfinished one resumed, so the script can be stopped and started again.
#
#   tools/run_matrix.sh                                   # every family, both policies, seeds 0 1 2
#   FAMILIES="cartpole-fl-ood" SEEDS="0" POLICIES="mlp" tools/run_matrix.sh
#
# Then: cargo run --release --features mujoco --bin csp-results -- runs/matrix --out results/
# (The MuJoCo families need the library: the script runs `cargo xtask mujoco` first.)
set -euo pipefail
cd "$(dirname "$0")/.."
FAMILIES=${FAMILIES:-"cartpole-fl-ood lunarlander-params hopper-params walker2d-params invdoublependulum-params cheetah-vel-ood"}
POLICIES=${POLICIES:-"symbolic mlp"}
SEEDS=${SEEDS:-"0 1 2"}
ROOT=${ROOT:-runs/matrix}

cargo xtask mujoco
cargo build --release -p csp-train --features mujoco
bin=target/release/csp-train
for family in $FAMILIES; do
    for policy in $POLICIES; do
        for seed in $SEEDS; do
            dir="$ROOT/$family/$policy/seed$seed"
            if [ -f "$dir/config.toml" ]; then
                echo "== $dir: resuming (a finished run returns at once)"
                "$bin" resume --run "$dir" --quiet
            else
                echo "== $dir"
                mkdir -p "$(dirname "$dir")"
                "$bin" train --env "$family" --policy "$policy" --seed "$seed" --out "$dir" --quiet
            fi
        done
    done
done
