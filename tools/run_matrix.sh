#!/usr/bin/env bash
# Trains the results matrix on this machine, one run after the other: CSP (symbolic) and PEARL
# (mlp) per family and seed, CPU setting, into runs/matrix/<family>/<policy>/seed<S>. The runs
# are those of `csp-train sweep list`, the matrix that `csp-train sweep slurm` submits to a
# cluster as a job array. A finished run returns at once and an unfinished one is resumed, so
# the script can be stopped and started again.
#
#   tools/run_matrix.sh                                   # every family, both policies, seeds 0 1 2
#   FAMILIES="cartpole-fl-ood" SEEDS="0" POLICIES="mlp" tools/run_matrix.sh
#
# Then: cargo run --release -p csp-results --features mujoco -- runs/matrix --out results/
# (The MuJoCo families need the library: the script runs `cargo xtask mujoco` first.)
set -euo pipefail
cd "$(dirname "$0")/.."
# "a b c" -> "a,b,c", the matrix flags' lists.
commas() {
    local words
    read -ra words <<<"$1"
    (IFS=,; echo "${words[*]}")
}
matrix=(--root "${ROOT:-runs/matrix}")
[ -z "${FAMILIES:-}" ] || matrix+=(--families "$(commas "$FAMILIES")")
[ -z "${POLICIES:-}" ] || matrix+=(--policies "$(commas "$POLICIES")")
[ -z "${SEEDS:-}" ] || matrix+=(--seeds "$(commas "$SEEDS")")

cargo xtask mujoco
cargo build --release -p csp-train --features mujoco
bin=target/release/csp-train
runs=$("$bin" sweep list "${matrix[@]}")
while IFS=$'\t' read -r index _family _policy _seed dir; do
    echo "== run $index: $dir"
    "$bin" sweep run --index "$index" "${matrix[@]}" --quiet </dev/null
done <<<"$runs"
