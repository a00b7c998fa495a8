#!/usr/bin/env python3
"""Writes csp-runtime/tests/fixtures/kernels_reference.txt: arguments and correctly rounded
results of exp and tanh, which tests/kernels.rs holds csp_runtime::kernels to.

Each line is `FUNCTION ARG RESULT`, both as the hex bits of an f64. Python's decimal module
evaluates with 60 significant digits from the exact value of the f64 argument, and float() of a
Decimal rounds correctly (subnormals included), so every RESULT is the f64 nearest the true value.
The ranges are the ones the kernels treat differently. Run from the repository root:

    python3 csp-runtime/tools/kernels_reference.py
"""
import random
import struct
from decimal import Decimal, getcontext
from pathlib import Path

getcontext().prec = 60
PER_RANGE = 250
RANGES = [
    ("exp", -10.0, 4.0),  # the `exp` operator's clamped range
    ("exp", -708.0, 709.0),  # normal results
    ("exp", -745.13, -708.0),  # subnormal results
    ("exp", 709.0, 709.78),  # just below overflow
    ("exp", -1e-8, 1e-8),
    ("tanh", -0.55, 0.55),  # m / (m + 2)
    ("tanh", 0.0, 0.3),
    ("tanh", 0.5, 0.6),  # the switch between the two formulas
    ("tanh", -3.0, 3.0),
    ("tanh", -25.0, 25.0),  # 1 - 2 / (e + 1), saturation at 22
    ("tanh", 1e-9, 1e-6),  # around the x-itself shortcut
]


def bits(v: float) -> str:
    return f"{struct.unpack('<Q', struct.pack('<d', v))[0]:016x}"


def exact(function: str, x: float) -> Decimal:
    d = Decimal(x)
    if function == "exp":
        return d.exp()
    e = (2 * d).exp()
    return (e - 1) / (e + 1)


def main() -> None:
    rng = random.Random(20261219)
    lines = []
    for function, lo, hi in RANGES:
        for _ in range(PER_RANGE):
            x = rng.uniform(lo, hi)
            lines.append(f"{function} {bits(x)} {bits(float(exact(function, x)))}")
    out = Path("csp-runtime/tests/fixtures/kernels_reference.txt")
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {len(lines)} lines to {out}")


if __name__ == "__main__":
    main()
