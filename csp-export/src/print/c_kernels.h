/* The functions csp-runtime evaluates policies with, in C, operation for operation:
 * its own kernels (csp-runtime/src/kernels/double.rs and single.rs: exp, tanh, expf, tanhf,
 * sinf, cosf) and the functions it takes from the Rust `libm` crate 0.2 (sin, cos, log in
 * double; logf, and sinf, cosf beyond 4096, in float), which are ports of musl's, which come
 * from FreeBSD's msun:
 *
 * ====================================================
 * Copyright (C) 1993 by Sun Microsystems, Inc. All rights reserved.
 *
 * Developed at SunPro, a Sun Microsystems, Inc. business.
 * Permission to use, copy, modify, and distribute this
 * software is freely granted, provided that this notice
 * is preserved.
 * ====================================================
 *
 * Constants are hexadecimal float literals of the exact values the Rust code uses; `f`
 * suffixes mark float ones. Bit access goes through memcpy (valid C and C++). */

static inline uint64_t csp_rt_bits_f64(double x) {
    uint64_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}

static inline double csp_rt_from_bits_f64(uint64_t u) {
    double x;
    memcpy(&x, &u, sizeof x);
    return x;
}

static inline uint32_t csp_rt_bits_f32(float x) {
    uint32_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}

static inline float csp_rt_from_bits_f32(uint32_t u) {
    float x;
    memcpy(&x, &u, sizeof x);
    return x;
}

/* ---- csp-runtime's double kernels (kernels/double.rs) ---- */

/* 2^(j/64) for j = 0..63, each the double nearest the exact value. */
static const double csp_rt_exp2_table[64] = {
    0x1p+0, 0x1.02c9a3e778061p+0, 0x1.059b0d3158574p+0, 0x1.0874518759bc8p+0,
    0x1.0b5586cf9890fp+0, 0x1.0e3ec32d3d1a2p+0, 0x1.11301d0125b51p+0, 0x1.1429aaea92dep+0,
    0x1.172b83c7d517bp+0, 0x1.1a35beb6fcb75p+0, 0x1.1d4873168b9aap+0, 0x1.2063b88628cd6p+0,
    0x1.2387a6e756238p+0, 0x1.26b4565e27cddp+0, 0x1.29e9df51fdee1p+0, 0x1.2d285a6e4030bp+0,
    0x1.306fe0a31b715p+0, 0x1.33c08b26416ffp+0, 0x1.371a7373aa9cbp+0, 0x1.3a7db34e59ff7p+0,
    0x1.3dea64c123422p+0, 0x1.4160a21f72e2ap+0, 0x1.44e086061892dp+0, 0x1.486a2b5c13cdp+0,
    0x1.4bfdad5362a27p+0, 0x1.4f9b2769d2ca7p+0, 0x1.5342b569d4f82p+0, 0x1.56f4736b527dap+0,
    0x1.5ab07dd485429p+0, 0x1.5e76f15ad2148p+0, 0x1.6247eb03a5585p+0, 0x1.6623882552225p+0,
    0x1.6a09e667f3bcdp+0, 0x1.6dfb23c651a2fp+0, 0x1.71f75e8ec5f74p+0, 0x1.75feb564267c9p+0,
    0x1.7a11473eb0187p+0, 0x1.7e2f336cf4e62p+0, 0x1.82589994cce13p+0, 0x1.868d99b4492edp+0,
    0x1.8ace5422aa0dbp+0, 0x1.8f1ae99157736p+0, 0x1.93737b0cdc5e5p+0, 0x1.97d829fde4e5p+0,
    0x1.9c49182a3f09p+0, 0x1.a0c667b5de565p+0, 0x1.a5503b23e255dp+0, 0x1.a9e6b5579fdbfp+0,
    0x1.ae89f995ad3adp+0, 0x1.b33a2b84f15fbp+0, 0x1.b7f76f2fb5e47p+0, 0x1.bcc1e904bc1d2p+0,
    0x1.c199bdd85529cp+0, 0x1.c67f12e57d14bp+0, 0x1.cb720dcef9069p+0, 0x1.d072d4a07897cp+0,
    0x1.d5818dcfba487p+0, 0x1.da9e603db3285p+0, 0x1.dfc97337b9b5fp+0, 0x1.e502ee78b3ff6p+0,
    0x1.ea4afa2a490dap+0, 0x1.efa1bee615a27p+0, 0x1.f50765b6e454p+0, 0x1.fa7c1819e90d8p+0,
};

/* 2^k for -1022 <= k <= 1023. */
static inline double csp_rt_pow2(int64_t k) {
    return csp_rt_from_bits_f64((uint64_t)(k + 1023) << 52);
}

/* x = (64 k + j) ln2/64 + r: returns r, |r| <= ln2/128 (plus rounding). */
static inline double csp_rt_exp_reduce(double x, int *j, int64_t *k) {
    /* x * (64 / ln 2) + 1.5 * 2^52 */
    double shifted = x * 0x1.71547652b82fep+6 + 0x1.8p+52;
    double n = shifted - 0x1.8p+52;
    /* ln2_hi / 64, ln2_lo / 64 */
    double r = (x - n * 0x1.62e42feep-7) - n * 0x1.a39ef35793c76p-39;
    int64_t ni = (int64_t)n;
    *j = (int)(ni & 63);
    *k = (ni - (ni & 63)) / 64;
    return r;
}

/* e^r - 1 for |r| <= ln2/128: Taylor to degree 5. */
static inline double csp_rt_expm1_near_zero(double r) {
    double r2 = r * r;
    /* 1/6, 1/24, 1/120 */
    double q = (0x1p-1 + r * 0x1.5555555555555p-3) + r2 * (0x1.5555555555555p-5 + r * 0x1.1111111111111p-7);
    return r + r2 * q;
}

/* csp_rt_kernel_exp where the result overflows, is subnormal or zero, or x is NaN. */
static inline double csp_rt_exp_outside_normal_range(double x) {
    int j;
    int64_t k;
    double r, last, s;
    if (x != x) {
        return x;
    }
    if (x > 0x1.62e42fefa39efp+9) { /* 709.782712893384 */
        return csp_rt_from_bits_f64(0x7ff0000000000000u);
    }
    if (x < -0x1.74910d52d3052p+9) { /* -745.1332191019412 */
        return 0x0p+0;
    }
    r = csp_rt_exp_reduce(x, &j, &k);
    if (k > 0) {
        k -= 1;
        last = 0x1p+1;
    } else {
        k += 1000;
        last = csp_rt_pow2(-1000);
    }
    s = csp_rt_from_bits_f64(csp_rt_bits_f64(csp_rt_exp2_table[j]) + ((uint64_t)k << 52));
    return (s + s * csp_rt_expm1_near_zero(r)) * last;
}

/* e^x: csp-runtime's kernels::exp. */
static inline double csp_rt_kernel_exp(double x) {
    int j;
    int64_t k;
    double r, s;
    if (!(x > -0x1.62p+9 && x < 0x1.628p+9)) {
        return csp_rt_exp_outside_normal_range(x);
    }
    r = csp_rt_exp_reduce(x, &j, &k);
    s = csp_rt_from_bits_f64(csp_rt_bits_f64(csp_rt_exp2_table[j]) + ((uint64_t)k << 52));
    return s + s * csp_rt_expm1_near_zero(r);
}

/* e^y - 1 for 0 < y <= 1.1: y = k ln2 + r, Taylor to degree 13 in r. */
static inline double csp_rt_expm1_up_to_1_1(double y) {
    double n = (y * 0x1.71547652b82fep+0 + 0x1.8p+52) - 0x1.8p+52;
    double r = (y - n * 0x1.62e42feep-1) - n * 0x1.a39ef35793c76p-33;
    double r2 = r * r;
    double r4 = r2 * r2;
    double r8 = r4 * r4;
    /* 1/2, 1/6, 1/24, 1/120 */
    double low = (0x1p-1 + r * 0x1.5555555555555p-3) + r2 * (0x1.5555555555555p-5 + r * 0x1.1111111111111p-7);
    /* 1/720, 1/5040, 1/40320, 1/362880 */
    double mid = (0x1.6c16c16c16c17p-10 + r * 0x1.a01a01a01a01ap-13)
        + r2 * (0x1.a01a01a01a01ap-16 + r * 0x1.71de3a556c734p-19);
    /* 1/3628800, 1/39916800, 1/479001600, 1/6227020800 */
    double high = (0x1.27e4fb7789f5cp-22 + r * 0x1.ae64567f544e4p-26)
        + r2 * (0x1.1eed8eff8d898p-29 + r * 0x1.6124613a86d09p-33);
    double p = r + r2 * (low + r4 * mid + r8 * high);
    double s = csp_rt_pow2((int64_t)n);
    return (s - 0x1p+0) + s * p;
}

/* tanh(x): csp-runtime's kernels::tanh. */
static inline double csp_rt_kernel_tanh(double x) {
    uint64_t xb = csp_rt_bits_f64(x);
    uint64_t sign = xb & 0x8000000000000000u;
    double a = csp_rt_from_bits_f64(xb & 0x7fffffffffffffffu);
    double t;
    if (a <= 0x1.199999999999ap-1) { /* 0.55 */
        double m;
        if (a < 0x1p-28) {
            return x;
        }
        m = csp_rt_expm1_up_to_1_1(0x1p+1 * a);
        t = m / (m + 0x1p+1);
    } else if (a < 0x1.6p+4) {
        t = 0x1p+0 - 0x1p+1 / (csp_rt_kernel_exp(0x1p+1 * a) + 0x1p+0);
    } else if (a != a) {
        return x;
    } else {
        t = 0x1p+0;
    }
    return csp_rt_from_bits_f64(csp_rt_bits_f64(t) | sign);
}

/* ---- the Rust libm crate's double sin, cos and log ---- */

/* scalbn(x, n) = x * 2^n. */
static inline double csp_rt_libm_scalbn(double x, int n) {
    double y = x;
    if (n > 1023) {
        y *= 0x1p1023;
        n -= 1023;
        if (n > 1023) {
            y *= 0x1p1023;
            n -= 1023;
            if (n > 1023) {
                n = 1023;
            }
        }
    } else if (n < -1022) {
        y *= 0x1p-1022 * 0x1p53;
        n += 1022 - 53;
        if (n < -1022) {
            y *= 0x1p-1022 * 0x1p53;
            n += 1022 - 53;
            if (n < -1022) {
                n = -1022;
            }
        }
    }
    return y * csp_rt_from_bits_f64((uint64_t)(0x3ff + n) << 52);
}

/* floor(x), exact. */
static inline double csp_rt_libm_floor(double x) {
    uint64_t u = csp_rt_bits_f64(x);
    int e = (int)(u >> 52 & 0x7ff);
    double y;
    if (e >= 0x3ff + 52 || x == 0x0p+0) {
        return x;
    }
    if (u >> 63) {
        y = x - 0x1p52 + 0x1p52 - x;
    } else {
        y = x + 0x1p52 - 0x1p52 - x;
    }
    if (e <= 0x3ff - 1) {
        return (u >> 63) ? -0x1p+0 : 0x0p+0;
    }
    if (y > 0x0p+0) {
        return x + y - 0x1p+0;
    }
    return x + y;
}

/* sin(x) on [-pi/4, pi/4], x + y the argument (|y| below an ulp of x); iy = 0: y is zero. */
static inline double csp_rt_libm_k_sin(double x, double y, int iy) {
    double z = x * x;
    double w = z * z;
    double r = 0x1.111111110f8a6p-7 + z * (-0x1.a01a019c161d5p-13 + z * 0x1.71de357b1fe7dp-19)
        + z * w * (-0x1.ae5e68a2b9cebp-26 + z * 0x1.5d93a5acfd57cp-33);
    double v = z * x;
    if (iy == 0) {
        return x + v * (-0x1.5555555555549p-3 + z * r);
    }
    return x - ((z * (0x1p-1 * y - v * r) - y) - v * -0x1.5555555555549p-3);
}

/* cos(x + y) on [-pi/4, pi/4]. */
static inline double csp_rt_libm_k_cos(double x, double y) {
    double z = x * x;
    double w = z * z;
    double r = z * (0x1.555555555554cp-5 + z * (-0x1.6c16c16c15177p-10 + z * 0x1.a01a019cb159p-16))
        + w * w * (-0x1.27e4f809c52adp-22 + z * (0x1.1ee9ebdb4b1c4p-29 + z * -0x1.8fae9be8838d4p-37));
    double hz = 0x1p-1 * z;
    w = 0x1p+0 - hz;
    return w + (((0x1p+0 - w) - hz) + (z * r - x * y));
}

static const int32_t csp_rt_ipio2[66] = {
    0xA2F983, 0x6E4E44, 0x1529FC, 0x2757D1, 0xF534DD, 0xC0DB62, 0x95993C, 0x439041, 0xFE5163,
    0xABDEBB, 0xC561B7, 0x246E3A, 0x424DD2, 0xE00649, 0x2EEA09, 0xD1921C, 0xFE1DEB, 0x1CB129,
    0xA73EE8, 0x8235F5, 0x2EBB44, 0x84E99C, 0x7026B4, 0x5F7E41, 0x3991D6, 0x398353, 0x39F49C,
    0x845F8B, 0xBDF928, 0x3B1FF8, 0x97FFDE, 0x05980F, 0xEF2F11, 0x8B5A0A, 0x6D1F6D, 0x367ECF,
    0x27CB09, 0xB74F46, 0x3F669E, 0x5FEA2D, 0x7527BA, 0xC7EBE5, 0xF17B3D, 0x0739F7, 0x8A5292,
    0xEA6BFB, 0x5FB11F, 0x8D5D08, 0x560330, 0x46FC7B, 0x6BABF0, 0xCFBC20, 0x9AF436, 0x1DA9E3,
    0x91615E, 0xE61B08, 0x659985, 0x5F14A0, 0x68408D, 0xFFD880, 0x4D7327, 0x310606, 0x1556CA,
    0x73A8C9, 0x60E27B, 0xC08C6B,
};

static const double csp_rt_pio2_parts[8] = {
    0x1.921fb4p+0, 0x1.4442dp-24, 0x1.846988p-48, 0x1.8cc516p-72,
    0x1.01b838p-96, 0x1.a25204p-120, 0x1.382228p-145, 0x1.9f31dp-169,
};

/* The remainder of x (nx 24-bit chunks scaled by 2^e0) modulo pi/2 for large arguments, into
 * y[0] (prec 0) or y[0] + y[1] (prec 1); returns the quadrant (the low 3 bits). */
static inline int csp_rt_libm_rem_pio2_large(const double *x, double *y, int e0, int nx, int prec) {
    int32_t iq[20];
    double f[20], fq[20], q[20];
    double z, fw;
    int jz, jx, jv, jp, jk, carry, n, i, j, k, m, q0, ih;

    jk = prec == 0 ? 3 : 4;
    jp = jk;
    jx = nx - 1;
    jv = (e0 - 3) / 24;
    if (jv < 0) {
        jv = 0;
    }
    q0 = e0 - 24 * (jv + 1);
    j = jv - jx;
    m = jx + jk;
    for (i = 0; i <= m; i++, j++) {
        f[i] = j < 0 ? 0x0p+0 : (double)csp_rt_ipio2[j];
    }
    for (i = 0; i <= jk; i++) {
        for (j = 0, fw = 0x0p+0; j <= jx; j++) {
            fw += x[j] * f[jx + i - j];
        }
        q[i] = fw;
    }
    jz = jk;
    for (;;) {
        for (i = 0, j = jz, z = q[jz]; j > 0; i++, j--) {
            fw = (double)(int32_t)(0x1p-24 * z);
            iq[i] = (int32_t)(z - 0x1p24 * fw);
            z = q[j - 1] + fw;
        }
        z = csp_rt_libm_scalbn(z, q0);
        z -= 0x1p+3 * csp_rt_libm_floor(z * 0x1p-3);
        n = (int32_t)z;
        z -= (double)n;
        ih = 0;
        if (q0 > 0) {
            i = iq[jz - 1] >> (24 - q0);
            n += i;
            iq[jz - 1] -= i << (24 - q0);
            ih = iq[jz - 1] >> (23 - q0);
        } else if (q0 == 0) {
            ih = iq[jz - 1] >> 23;
        } else if (z >= 0x1p-1) {
            ih = 2;
        }
        if (ih > 0) {
            n += 1;
            carry = 0;
            for (i = 0; i < jz; i++) {
                j = iq[i];
                if (carry == 0) {
                    if (j != 0) {
                        carry = 1;
                        iq[i] = 0x1000000 - j;
                    }
                } else {
                    iq[i] = 0xffffff - j;
                }
            }
            if (q0 == 1) {
                iq[jz - 1] &= 0x7fffff;
            } else if (q0 == 2) {
                iq[jz - 1] &= 0x3fffff;
            }
            if (ih == 2) {
                z = 0x1p+0 - z;
                if (carry != 0) {
                    z -= csp_rt_libm_scalbn(0x1p+0, q0);
                }
            }
        }
        if (z == 0x0p+0) {
            j = 0;
            for (i = jz - 1; i >= jk; i--) {
                j |= iq[i];
            }
            if (j == 0) {
                for (k = 1; iq[jk - k] == 0; k++) {
                }
                for (i = jz + 1; i <= jz + k; i++) {
                    f[jx + i] = (double)csp_rt_ipio2[jv + i];
                    for (j = 0, fw = 0x0p+0; j <= jx; j++) {
                        fw += x[j] * f[jx + i - j];
                    }
                    q[i] = fw;
                }
                jz += k;
                continue;
            }
        }
        break;
    }
    if (z == 0x0p+0) {
        jz -= 1;
        q0 -= 24;
        while (iq[jz] == 0) {
            jz--;
            q0 -= 24;
        }
    } else {
        z = csp_rt_libm_scalbn(z, -q0);
        if (z >= 0x1p24) {
            fw = (double)(int32_t)(0x1p-24 * z);
            iq[jz] = (int32_t)(z - 0x1p24 * fw);
            jz += 1;
            q0 += 24;
            iq[jz] = (int32_t)fw;
        } else {
            iq[jz] = (int32_t)z;
        }
    }
    fw = csp_rt_libm_scalbn(0x1p+0, q0);
    for (i = jz; i >= 0; i--) {
        q[i] = fw * (double)iq[i];
        fw *= 0x1p-24;
    }
    for (i = jz; i >= 0; i--) {
        for (fw = 0x0p+0, k = 0; k <= jp && k <= jz - i; k++) {
            fw += csp_rt_pio2_parts[k] * q[i + k];
        }
        fq[jz - i] = fw;
    }
    fw = 0x0p+0;
    for (i = jz; i >= 0; i--) {
        fw += fq[i];
    }
    y[0] = ih == 0 ? fw : -fw;
    if (prec != 0) {
        fw = fq[0] - fw;
        for (i = 1; i <= jz; i++) {
            fw += fq[i];
        }
        y[1] = ih == 0 ? fw : -fw;
    }
    return n & 7;
}

/* x = n pi/2 + (y0 + y1), |y0 + y1| <= pi/4 (medium-size arguments). */
static inline int csp_rt_libm_rem_pio2_medium(double x, uint32_t ix, double *y0, double *y1) {
    double tmp = x * 0x1.45f306dc9c883p-1 + 0x1.8p+52;
    double f_n = tmp - 0x1.8p+52;
    int32_t n = (int32_t)f_n;
    double r = x - f_n * 0x1.921fb544p+0;
    double w = f_n * 0x1.0b4611a626331p-34;
    int ey, ex;
    *y0 = r - w;
    ey = (int)(csp_rt_bits_f64(*y0) >> 52) & 0x7ff;
    ex = (int)(ix >> 20);
    if (ex - ey > 16) {
        double t = r;
        w = f_n * 0x1.0b4611a6p-34;
        r = t - w;
        w = f_n * 0x1.3198a2e037073p-69 - ((t - r) - w);
        *y0 = r - w;
        ey = (int)(csp_rt_bits_f64(*y0) >> 52) & 0x7ff;
        if (ex - ey > 49) {
            t = r;
            w = f_n * 0x1.3198a2ep-69;
            r = t - w;
            w = f_n * 0x1.b839a252049c1p-104 - ((t - r) - w);
            *y0 = r - w;
        }
    }
    *y1 = (r - *y0) - w;
    return n;
}

/* x = n pi/2 + (y0 + y1), |y0 + y1| <= pi/4; returns n. */
static inline int csp_rt_libm_rem_pio2(double x, double *y0, double *y1) {
    /* pi/2 in a 33-bit head and its tail */
    const double pio2_1 = 0x1.921fb544p+0;
    const double pio2_1t = 0x1.0b4611a626331p-34;
    uint64_t bits = csp_rt_bits_f64(x);
    int sign = (int)(bits >> 63);
    uint32_t ix = (uint32_t)(bits >> 32) & 0x7fffffff;
    double tx[3], ty[2], z;
    uint64_t ui;
    int i, n;
    if (ix <= 0x400f6a7a) {
        if ((ix & 0xfffff) == 0x921fb) {
            return csp_rt_libm_rem_pio2_medium(x, ix, y0, y1);
        }
        if (ix <= 0x4002d97c) {
            if (sign == 0) {
                z = x - pio2_1;
                *y0 = z - pio2_1t;
                *y1 = (z - *y0) - pio2_1t;
                return 1;
            }
            z = x + pio2_1;
            *y0 = z + pio2_1t;
            *y1 = (z - *y0) + pio2_1t;
            return -1;
        }
        if (sign == 0) {
            z = x - 0x1p+1 * pio2_1;
            *y0 = z - 0x1p+1 * pio2_1t;
            *y1 = (z - *y0) - 0x1p+1 * pio2_1t;
            return 2;
        }
        z = x + 0x1p+1 * pio2_1;
        *y0 = z + 0x1p+1 * pio2_1t;
        *y1 = (z - *y0) + 0x1p+1 * pio2_1t;
        return -2;
    }
    if (ix <= 0x401c463b) {
        if (ix <= 0x4015fdbc) {
            if (ix == 0x4012d97c) {
                return csp_rt_libm_rem_pio2_medium(x, ix, y0, y1);
            }
            if (sign == 0) {
                z = x - 0x1.8p+1 * pio2_1;
                *y0 = z - 0x1.8p+1 * pio2_1t;
                *y1 = (z - *y0) - 0x1.8p+1 * pio2_1t;
                return 3;
            }
            z = x + 0x1.8p+1 * pio2_1;
            *y0 = z + 0x1.8p+1 * pio2_1t;
            *y1 = (z - *y0) + 0x1.8p+1 * pio2_1t;
            return -3;
        }
        if (ix == 0x401921fb) {
            return csp_rt_libm_rem_pio2_medium(x, ix, y0, y1);
        }
        if (sign == 0) {
            z = x - 0x1p+2 * pio2_1;
            *y0 = z - 0x1p+2 * pio2_1t;
            *y1 = (z - *y0) - 0x1p+2 * pio2_1t;
            return 4;
        }
        z = x + 0x1p+2 * pio2_1;
        *y0 = z + 0x1p+2 * pio2_1t;
        *y1 = (z - *y0) + 0x1p+2 * pio2_1t;
        return -4;
    }
    if (ix < 0x413921fb) {
        return csp_rt_libm_rem_pio2_medium(x, ix, y0, y1);
    }
    if (ix >= 0x7ff00000) {
        *y0 = x - x;
        *y1 = *y0;
        return 0;
    }
    ui = bits & 0x000fffffffffffffu;
    ui |= (uint64_t)(0x3ff + 23) << 52;
    z = csp_rt_from_bits_f64(ui);
    for (i = 0; i < 2; i++) {
        tx[i] = (double)(int32_t)z;
        z = (z - tx[i]) * 0x1p24;
    }
    tx[2] = z;
    i = 2;
    while (i != 0 && tx[i] == 0x0p+0) {
        i--;
    }
    n = csp_rt_libm_rem_pio2_large(tx, ty, (int)(ix >> 20) - (0x3ff + 23), i + 1, 1);
    if (sign != 0) {
        *y0 = -ty[0];
        *y1 = -ty[1];
        return -n;
    }
    *y0 = ty[0];
    *y1 = ty[1];
    return n;
}

/* sin(x): libm's sin. */
static inline double csp_rt_libm_sin(double x) {
    uint32_t ix = (uint32_t)(csp_rt_bits_f64(x) >> 32) & 0x7fffffff;
    double y0, y1;
    if (ix <= 0x3fe921fb) {
        if (ix < 0x3e500000) {
            return x;
        }
        return csp_rt_libm_k_sin(x, 0x0p+0, 0);
    }
    if (ix >= 0x7ff00000) {
        return x - x;
    }
    switch (csp_rt_libm_rem_pio2(x, &y0, &y1) & 3) {
    case 0:
        return csp_rt_libm_k_sin(y0, y1, 1);
    case 1:
        return csp_rt_libm_k_cos(y0, y1);
    case 2:
        return -csp_rt_libm_k_sin(y0, y1, 1);
    default:
        return -csp_rt_libm_k_cos(y0, y1);
    }
}

/* cos(x): libm's cos. */
static inline double csp_rt_libm_cos(double x) {
    uint32_t ix = (uint32_t)(csp_rt_bits_f64(x) >> 32) & 0x7fffffff;
    double y0, y1;
    if (ix <= 0x3fe921fb) {
        if (ix < 0x3e46a09e) {
            if ((int32_t)x == 0) {
                return 0x1p+0;
            }
        }
        return csp_rt_libm_k_cos(x, 0x0p+0);
    }
    if (ix >= 0x7ff00000) {
        return x - x;
    }
    switch (csp_rt_libm_rem_pio2(x, &y0, &y1) & 3) {
    case 0:
        return csp_rt_libm_k_cos(y0, y1);
    case 1:
        return -csp_rt_libm_k_sin(y0, y1, 1);
    case 2:
        return -csp_rt_libm_k_cos(y0, y1);
    default:
        return csp_rt_libm_k_sin(y0, y1, 1);
    }
}

/* ln(x): libm's log. */
static inline double csp_rt_libm_log(double x) {
    uint64_t ui = csp_rt_bits_f64(x);
    uint32_t hx = (uint32_t)(ui >> 32);
    int32_t k = 0;
    double f, hfsq, s, z, w, t1, t2, r, dk;
    if (hx < 0x00100000 || (hx >> 31) != 0) {
        if ((ui << 1) == 0) {
            return -0x1p+0 / (x * x);
        }
        if ((hx >> 31) != 0) {
            return (x - x) / 0x0p+0;
        }
        k -= 54;
        x *= 0x1p54;
        ui = csp_rt_bits_f64(x);
        hx = (uint32_t)(ui >> 32);
    } else if (hx >= 0x7ff00000) {
        return x;
    } else if (hx == 0x3ff00000 && (ui << 32) == 0) {
        return 0x0p+0;
    }
    hx += 0x3ff00000 - 0x3fe6a09e;
    k += (int32_t)(hx >> 20) - 0x3ff;
    hx = (hx & 0x000fffff) + 0x3fe6a09e;
    ui = ((uint64_t)hx << 32) | (ui & 0xffffffffu);
    x = csp_rt_from_bits_f64(ui);
    f = x - 0x1p+0;
    hfsq = 0x1p-1 * f * f;
    s = f / (0x1p+1 + f);
    z = s * s;
    w = z * z;
    t1 = w * (0x1.999999997fa04p-2 + w * (0x1.c71c51d8e78afp-3 + w * 0x1.39a09d078c69fp-3));
    t2 = z * (0x1.5555555555593p-1 + w * (0x1.2492494229359p-2 + w * (0x1.7466496cb03dep-3 + w * 0x1.2f112df3e5244p-3)));
    r = t2 + t1;
    dk = (double)k;
    return s * (hfsq + r) + dk * 0x1.a39ef35793c76p-33 - hfsq + f + dk * 0x1.62e42feep-1;
}

/* ---- the Rust libm crate's float sinf, cosf and logf ---- */

static inline float csp_rt_libm_k_sinf(double x) {
    double z = x * x;
    double w = z * z;
    double r = -0x1.a00f9e2cae774p-13 + z * 0x1.6cd878c3b46a7p-19;
    double s = z * x;
    return (float)((x + s * (-0x1.5555554cbac77p-3 + z * 0x1.11110896efbb2p-7)) + s * w * r);
}

static inline float csp_rt_libm_k_cosf(double x) {
    double z = x * x;
    double w = z * z;
    double r = -0x1.6c087e80f1e27p-10 + z * 0x1.99342e0ee5069p-16;
    return (float)(((0x1p+0 + z * -0x1.ffffffd0c5e81p-2) + w * 0x1.55553e1053a42p-5) + (w * z) * r);
}

/* x = n pi/2 + y, |y| <= pi/4 (in double); returns n. */
static inline int csp_rt_libm_rem_pio2f(float x, double *y) {
    double x64 = (double)x;
    uint32_t bits = csp_rt_bits_f32(x);
    uint32_t ix = bits & 0x7fffffff;
    double tx[1], ty[1];
    int32_t e0;
    int n;
    if (ix < 0x4dc90fdb) {
        double tmp = x64 * 0x1.45f306dc9c883p-1 + 0x1.8p+52;
        double f_n = tmp - 0x1.8p+52;
        *y = x64 - f_n * 0x1.921fb5p+0 - f_n * 0x1.110b4611a6263p-26;
        return (int32_t)f_n;
    }
    if (ix >= 0x7f800000) {
        *y = x64 - x64;
        return 0;
    }
    e0 = (int32_t)((ix >> 23) - (0x7f + 23));
    tx[0] = (double)csp_rt_from_bits_f32(ix - ((uint32_t)e0 << 23));
    n = csp_rt_libm_rem_pio2_large(tx, ty, e0, 1, 0);
    if ((bits >> 31) != 0) {
        *y = -ty[0];
        return -n;
    }
    *y = ty[0];
    return n;
}

/* sinf(x): libm's sinf. */
static inline float csp_rt_libm_sinf(float x) {
    /* 1, 2, 3 and 4 times pi/2, in double */
    const double s1pio2 = 0x1.921fb54442d18p+0, s2pio2 = 0x1.921fb54442d18p+1;
    const double s3pio2 = 0x1.2d97c7f3321d2p+2, s4pio2 = 0x1.921fb54442d18p+2;
    double x64 = (double)x;
    uint32_t ix = csp_rt_bits_f32(x);
    int sign = (int)(ix >> 31);
    double y;
    ix &= 0x7fffffff;
    if (ix <= 0x3f490fda) {
        if (ix < 0x39800000) {
            return x;
        }
        return csp_rt_libm_k_sinf(x64);
    }
    if (ix <= 0x407b53d1) {
        if (ix <= 0x4016cbe3) {
            if (sign) {
                return -csp_rt_libm_k_cosf(x64 + s1pio2);
            }
            return csp_rt_libm_k_cosf(x64 - s1pio2);
        }
        return csp_rt_libm_k_sinf(sign ? -(x64 + s2pio2) : -(x64 - s2pio2));
    }
    if (ix <= 0x40e231d5) {
        if (ix <= 0x40afeddf) {
            if (sign) {
                return csp_rt_libm_k_cosf(x64 + s3pio2);
            }
            return -csp_rt_libm_k_cosf(x64 - s3pio2);
        }
        return csp_rt_libm_k_sinf(sign ? x64 + s4pio2 : x64 - s4pio2);
    }
    if (ix >= 0x7f800000) {
        return x - x;
    }
    switch (csp_rt_libm_rem_pio2f(x, &y) & 3) {
    case 0:
        return csp_rt_libm_k_sinf(y);
    case 1:
        return csp_rt_libm_k_cosf(y);
    case 2:
        return csp_rt_libm_k_sinf(-y);
    default:
        return -csp_rt_libm_k_cosf(y);
    }
}

/* cosf(x): libm's cosf. */
static inline float csp_rt_libm_cosf(float x) {
    const double c1pio2 = 0x1.921fb54442d18p+0, c2pio2 = 0x1.921fb54442d18p+1;
    const double c3pio2 = 0x1.2d97c7f3321d2p+2, c4pio2 = 0x1.921fb54442d18p+2;
    double x64 = (double)x;
    uint32_t ix = csp_rt_bits_f32(x);
    int sign = (int)(ix >> 31);
    double y;
    ix &= 0x7fffffff;
    if (ix <= 0x3f490fda) {
        if (ix < 0x39800000) {
            return 0x1p+0f;
        }
        return csp_rt_libm_k_cosf(x64);
    }
    if (ix <= 0x407b53d1) {
        if (ix > 0x4016cbe3) {
            return -csp_rt_libm_k_cosf(sign ? x64 + c2pio2 : x64 - c2pio2);
        }
        if (sign) {
            return csp_rt_libm_k_sinf(x64 + c1pio2);
        }
        return csp_rt_libm_k_sinf(c1pio2 - x64);
    }
    if (ix <= 0x40e231d5) {
        if (ix > 0x40afeddf) {
            return csp_rt_libm_k_cosf(sign ? x64 + c4pio2 : x64 - c4pio2);
        }
        if (sign) {
            return csp_rt_libm_k_sinf(-x64 - c3pio2);
        }
        return csp_rt_libm_k_sinf(x64 - c3pio2);
    }
    if (ix >= 0x7f800000) {
        return x - x;
    }
    switch (csp_rt_libm_rem_pio2f(x, &y) & 3) {
    case 0:
        return csp_rt_libm_k_cosf(y);
    case 1:
        return csp_rt_libm_k_sinf(-y);
    case 2:
        return -csp_rt_libm_k_cosf(y);
    default:
        return csp_rt_libm_k_sinf(y);
    }
}

/* ln(x) in float: libm's logf. */
static inline float csp_rt_libm_logf(float x) {
    uint32_t ix = csp_rt_bits_f32(x);
    int32_t k = 0;
    float f, s, z, w, t1, t2, r, hfsq, dk;
    if (ix < 0x00800000 || (ix >> 31) != 0) {
        if ((ix << 1) == 0) {
            return -0x1p+0f / (x * x);
        }
        if ((ix >> 31) != 0) {
            return (x - x) / 0x0p+0f;
        }
        k -= 25;
        x *= 0x1p25f;
        ix = csp_rt_bits_f32(x);
    } else if (ix >= 0x7f800000) {
        return x;
    } else if (ix == 0x3f800000) {
        return 0x0p+0f;
    }
    ix += 0x3f800000 - 0x3f3504f3;
    k += (int32_t)(ix >> 23) - 0x7f;
    ix = (ix & 0x007fffff) + 0x3f3504f3;
    x = csp_rt_from_bits_f32(ix);
    f = x - 0x1p+0f;
    s = f / (0x1p+1f + f);
    z = s * s;
    w = z * z;
    t1 = w * (0x1.999c26p-2f + w * 0x1.f13c4cp-3f);
    t2 = z * (0x1.555554p-1f + w * 0x1.23d3dcp-2f);
    r = t2 + t1;
    hfsq = 0x1p-1f * f * f;
    dk = (float)k;
    return s * (hfsq + r) + dk * 0x1.2fefa2p-17f - hfsq + f + dk * 0x1.62e3p-1f;
}

/* ---- csp-runtime's float kernels (kernels/single.rs) ---- */

/* 2^n for -126 <= n <= 127. */
static inline float csp_rt_pow2f(int32_t n) {
    return csp_rt_from_bits_f32((uint32_t)(n + 127) << 23);
}

/* x = n ln2 + r: returns r, |r| <= ln2/2 (plus rounding). */
static inline float csp_rt_expf_reduce(float x, int32_t *n) {
    /* 1/ln2, 1.5 * 2^23 */
    float fn = (x * 0x1.715476p+0f + 0x1.8p+23f) - 0x1.8p+23f;
    /* ln2 in a 15-bit head and its tail */
    float r = (x - fn * 0x1.62e4p-1f) - fn * 0x1.7f7d1cp-20f;
    *n = (int32_t)fn;
    return r;
}

/* e^r - 1 for |r| <= ln2/2: Taylor to degree 7. */
static inline float csp_rt_expm1f_reduced(float r) {
    float r2 = r * r;
    /* 1/6, 1/24, 1/120 */
    float low = (0x1p-1f + r * 0x1.555556p-3f) + r2 * (0x1.555556p-5f + r * 0x1.111112p-7f);
    /* 1/720, 1/5040 */
    float high = 0x1.6c16c2p-10f + r * 0x1.a01a02p-13f;
    return r + r2 * (low + (r2 * r2) * high);
}

/* csp_rt_kernel_expf where the result overflows, is subnormal or zero, or x is NaN. */
static inline float csp_rt_expf_outside_normal_range(float x) {
    int32_t n;
    float r, last, s;
    if (x != x) {
        return x;
    }
    if (x > 0x1.62e43p+6f) { /* 88.72284 */
        return csp_rt_from_bits_f32(0x7f800000u);
    }
    if (x < -0x1.9fe368p+6f) { /* -103.97208 */
        return 0x0p+0f;
    }
    r = csp_rt_expf_reduce(x, &n);
    if (n > 0) {
        n -= 1;
        last = 0x1p+1f;
    } else {
        n += 100;
        last = csp_rt_pow2f(-100);
    }
    s = csp_rt_pow2f(n);
    return (s + s * csp_rt_expm1f_reduced(r)) * last;
}

/* e^x in float: csp-runtime's kernels::expf. */
static inline float csp_rt_kernel_expf(float x) {
    int32_t n;
    float r, s;
    if (!(x > -0x1.58p+6f && x < 0x1.6p+6f)) {
        return csp_rt_expf_outside_normal_range(x);
    }
    r = csp_rt_expf_reduce(x, &n);
    s = csp_rt_pow2f(n);
    return s + s * csp_rt_expm1f_reduced(r);
}

/* tanh(x) in float: csp-runtime's kernels::tanhf. */
static inline float csp_rt_kernel_tanhf(float x) {
    uint32_t xb = csp_rt_bits_f32(x);
    float a = csp_rt_from_bits_f32(xb & 0x7fffffffu);
    float t;
    if (a < 0x1.4p+3f) {
        int32_t n;
        float r = csp_rt_expf_reduce(0x1p+1f * a, &n);
        float s = csp_rt_pow2f(n);
        float m = (s - 0x1p+0f) + s * csp_rt_expm1f_reduced(r);
        t = m / (m + 0x1p+1f);
    } else if (a != a) {
        return x;
    } else {
        t = 0x1p+0f;
    }
    return csp_rt_from_bits_f32(csp_rt_bits_f32(t) | (xb & 0x80000000u));
}

/* x = n pi/2 + r + tail for |x| < 4096: returns r, |r| <= pi/4 (plus rounding). */
static inline float csp_rt_trig_reduce(float x, float *tail, uint32_t *n) {
    /* 2/pi, 1.5 * 2^23 */
    float fn = (x * 0x1.45f306p-1f + 0x1.8p+23f) - 0x1.8p+23f;
    /* pi/2 in four parts, the first three of 12 significant bits */
    float r1 = x - fn * 0x1.922p+0f;
    float p2 = fn * -0x1.2aep-18f;
    float r2 = r1 - p2;
    float p3 = fn * -0x1.deap-31f;
    float r3 = r2 - p3;
    *tail = (((r1 - r2) - p2) + ((r2 - r3) - p3)) - fn * 0x1.184698p-44f;
    *n = (uint32_t)(int32_t)fn;
    return r3;
}

/* sin(r + tail) for |r| <= pi/4. */
static inline float csp_rt_sin_reduced(float r, float tail) {
    float z = r * r;
    float p = -0x1.555546p-3f + z * (0x1.11073cp-7f + z * -0x1.9943f2p-13f);
    return r + (r * z * p + tail * (0x1p+0f - 0x1p-1f * z));
}

/* cos(r + tail) for |r| <= pi/4. */
static inline float csp_rt_cos_reduced(float r, float tail) {
    float z = r * r;
    float half = 0x1p-1f * z;
    float w = 0x1p+0f - half;
    float q = 0x1.55554ap-5f + z * (-0x1.6c0c34p-10f + z * 0x1.99eb9cp-16f);
    return w + ((((0x1p+0f - w) - half) + z * z * q) - r * tail);
}

/* sin(x) in float: csp-runtime's kernels::sinf (libm's sinf from 4096 on). */
static inline float csp_rt_kernel_sinf(float x) {
    float a = csp_rt_from_bits_f32(csp_rt_bits_f32(x) & 0x7fffffffu);
    float tail, r, s, c, v;
    uint32_t n;
    if (a < 0x1p-12f) {
        return x;
    }
    if (!(a < 0x1p+12f)) {
        return csp_rt_libm_sinf(x);
    }
    r = csp_rt_trig_reduce(x, &tail, &n);
    s = csp_rt_sin_reduced(r, tail);
    c = csp_rt_cos_reduced(r, tail);
    v = (n & 1) == 0 ? s : c;
    return csp_rt_from_bits_f32(csp_rt_bits_f32(v) ^ ((n & 2) << 30));
}

/* cos(x) in float: csp-runtime's kernels::cosf (libm's cosf from 4096 on). */
static inline float csp_rt_kernel_cosf(float x) {
    float a = csp_rt_from_bits_f32(csp_rt_bits_f32(x) & 0x7fffffffu);
    float tail, r, s, c, v;
    uint32_t n;
    if (!(a < 0x1p+12f)) {
        return csp_rt_libm_cosf(x);
    }
    r = csp_rt_trig_reduce(x, &tail, &n);
    s = csp_rt_sin_reduced(r, tail);
    c = csp_rt_cos_reduced(r, tail);
    v = (n & 1) == 0 ? c : s;
    return csp_rt_from_bits_f32(csp_rt_bits_f32(v) ^ (((n + 1u) & 2) << 30));
}
