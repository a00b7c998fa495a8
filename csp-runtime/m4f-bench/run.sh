#!/usr/bin/env bash
# Builds the M4F benchmark image and runs it under QEMU (mps2-an386, a Cortex-M4 with FPU),
# with -icount shift=0 so virtual time counts executed instructions; prints the report.
# Exits nonzero if the build fails, QEMU is missing, or the image does not end through
# semihosting SYS_EXIT with "application exit" (a fault, a panic, a hang past the timeout).
#
#   csp-runtime/m4f-bench/run.sh            (from anywhere; extra arguments go to cargo build)
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
target=thumbv7em-none-eabihf
target_dir="$root/target/m4f-bench"
image="$target_dir/$target/release/csp-runtime-m4f-bench"

if ! command -v qemu-system-arm >/dev/null; then
    echo "run.sh: qemu-system-arm not found (Debian/Ubuntu: apt-get install -y qemu-system-arm)" >&2
    exit 2
fi

cargo build --release --quiet --manifest-path "$here/Cargo.toml" --target-dir "$target_dir" \
    --target "$target" "$@"

# Semihosting output goes to QEMU's stderr: merge it into stdout. No serial port, monitor or
# display: the image's only channel is semihosting.
status=0
output="$(timeout 300 qemu-system-arm -M mps2-an386 -cpu cortex-m4 -icount shift=0 \
    -semihosting-config enable=on,target=native -nographic -monitor none -serial none \
    -kernel "$image" 2>&1)" || status=$?
printf '%s\n' "$output"

if [[ $status -eq 124 ]]; then
    echo "run.sh: QEMU timed out (the image hung)" >&2
    exit 1
elif [[ $status -ne 0 ]]; then
    echo "run.sh: QEMU exited with status $status (the image failed)" >&2
    exit 1
elif [[ "$output" != *"m4f-bench: done"* ]]; then
    echo "run.sh: QEMU exited without the image's final line" >&2
    exit 1
fi
