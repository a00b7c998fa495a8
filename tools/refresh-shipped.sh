#!/usr/bin/env bash
# Refreshes the trained model and exported policies shipped under examples/ (csp::shipped).
#
#   tools/refresh-shipped.sh RUN_DIR   # ship RUN_DIR's newest model, re-export every test task
#   tools/refresh-shipped.sh           # re-export the shipped model (after a format change)
#
# It runs the staleness test (tests/shipped.rs) in its update mode, which rewrites
# examples/models/cartpole/model.safetensors (inference tensors only) and
# examples/policies/cartpole/test-task-KK.{ctx.json,json,rs,txt,tex}, then checks them.
# Commit the changed files afterwards.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -gt 1 ]; then
    echo "usage: tools/refresh-shipped.sh [RUN_DIR]" >&2
    exit 2
fi
update=1
if [ $# -eq 1 ]; then
    update="$(realpath "$1")"
fi
CSP_UPDATE_SHIPPED="$update" cargo test --release -p csp --test shipped -- --nocapture --test-threads 1
