#!/usr/bin/env bash
# Builds the `csp` wheel (maturin, release, abi3) into a fresh virtualenv and runs its tests
# (pytest on csp-py/tests), from outside the source tree so that `import csp` is the installed
# wheel. Everything lands under target/py/ (the virtualenv, the wheel, the cargo build); pip
# and maturin come from PyPI. A step of `cargo xtask test`.
set -euo pipefail
cd "$(dirname "$0")/../.."
out=$PWD/target/py
venv=$out/venv
# maturin patches the library it copies into $out/cargo/maturin in place when it bundles
# MuJoCo; a second build would find that patched copy, so it starts without one.
rm -rf "$venv" "$out/wheels" "$out/cargo/maturin"
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    "maturin[patchelf]==1.16.0" "numpy>=1.21" "sympy>=1.9" "pytest>=7" "gymnasium>=1.0"
# maturin copies the MuJoCo library into the wheel with patchelf (from the virtualenv).
PATH="$venv/bin:$PATH" CARGO_TARGET_DIR=$out/cargo "$venv/bin/maturin" build --release --quiet \
    --manifest-path csp-py/Cargo.toml --features mujoco --out "$out/wheels"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps "$out"/wheels/csp-*.whl
cd "$out"
"$venv/bin/python" -m pytest -q -p no:cacheprovider "$OLDPWD/csp-py/tests"
