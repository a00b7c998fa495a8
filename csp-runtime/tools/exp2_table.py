#!/usr/bin/env python3
"""Prints EXP2_TABLE of csp-runtime/src/kernels/double.rs: 2^(j/64) for j = 0..64, each the f64 nearest
the exact value. Python's decimal module computes the powers with 60 significant digits, and
float() of a Decimal rounds correctly, so every entry is within half an ulp.

    python3 csp-runtime/tools/exp2_table.py
"""
from decimal import Decimal, getcontext

getcontext().prec = 60
ln2 = Decimal(2).ln()
entries = [repr(float((Decimal(j) / 64 * ln2).exp())) for j in range(64)]
print("const EXP2_TABLE: [f64; 64] = [")
for row in range(0, 64, 4):
    print("    " + ", ".join(entries[row : row + 4]) + ",")
print("];")
