#!/usr/bin/env bash
# Re-renders the generated Rust of every run record's exports (results/runs/**/export/task-KK.rs)
# with the current printer, after a change to the emitted code (the kernels csp-runtime's
# evaluation uses, the operators' spelling). The records hold no model, so the policy itself
# comes from the JSON export beside each file (task-KK.json, unchanged); the provenance header
# (z, selected paths, the verification figures) is kept as the export wrote it, and everything
# after it is what `csp-export --policy task-KK.json` prints now.
#
#   tools/refresh-run-exports.sh            # every record under results/runs
#   tools/refresh-run-exports.sh DIR...     # the records under DIR...
#
# Then rebuild results/policies/ from the records (it copies one export per family):
#   cargo run --release -p csp-results -- results/runs --out results/ --cached-only
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p csp-export --quiet
bin=target/release/csp-export
roots=("$@")
if [ ${#roots[@]} -eq 0 ]; then
    roots=(results/runs)
fi
count=0
while IFS= read -r -d '' rs; do
    json="${rs%.rs}.json"
    if [ ! -f "$json" ]; then
        echo "$rs: no $json beside it to re-render from" >&2
        exit 1
    fi
    fresh="$(mktemp)"
    "$bin" --policy "$json" --format rust -o "$fresh"
    # The header is the comment block up to the first empty line, in both files.
    {
        awk 'NF == 0 { exit } { print }' "$rs"
        awk 'body { print; next } NF == 0 { body = 1; print }' "$fresh"
    } >"$rs.tmp"
    rm "$fresh"
    mv "$rs.tmp" "$rs"
    count=$((count + 1))
done < <(find "${roots[@]}" -path '*/export/*' -name 'task-*.rs' -print0 | sort -z)
echo "re-rendered $count exports"
