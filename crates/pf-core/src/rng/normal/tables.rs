//! The ziggurat's tables for the standard normal, computed at compile time
//! from their definition (Marsaglia & Tsang 2000; 256 boxes of area
//! `ZIG_NORM_V` above the tail beyond `ZIG_NORM_R`, as `rand_distr` defines
//! them): `x[0] = V / f(R)`, `x[1] = R`, `x[i] = f⁻¹(V / x[i-1] + f(x[i-1]))`
//! for `i` in `2..256`, `x[256] = 0`, and `F[i] = f(x[i])`, where
//! `f(x) = exp(-x·x/2)` and `f⁻¹(y) = sqrt(-2 ln y)`, each step in `f64`
//! with `exp`, `ln` and `sqrt` rounded to the nearest double, and every value
//! then rounded to 18 decimals (as `rand_distr` 0.5.1's tables are written).
//! That gives `rand_distr`'s tables bit for bit; the normal sampler's test
//! (its draws equal `rand_distr`'s) and this module's test (a fingerprint of
//! the tables' bits) check it.
//!
//! Why our own `exp` and `ln`: the platform's (`f64::exp`, glibc's) are not
//! correctly rounded: one of the 514 values (`F[94]`) came out one ulp off.
//! Here they are evaluated in double-double arithmetic (about 100 bits) and
//! rounded to the nearest double, with a compile-time error if a value were
//! too close to halfway between two doubles to tell. Being `const fn`, the
//! tables are plain statics: no run-time work, no lock on the draw's path.

/// A double-double: `hi + lo` with `|lo| <= ulp(hi) / 2`.
#[derive(Clone, Copy)]
struct Dd {
    hi: f64,
    lo: f64,
}

/// `x` as a double-double.
const fn dd(x: f64) -> Dd {
    Dd { hi: x, lo: 0.0 }
}

/// `a + b` exactly as a double-double (Knuth).
const fn two_sum(a: f64, b: f64) -> Dd {
    let s = a + b;
    let bb = s - a;
    Dd {
        hi: s,
        lo: (a - (s - bb)) + (b - bb),
    }
}

/// `a + b` exactly, for `|a| >= |b|` (Dekker).
const fn quick_two_sum(a: f64, b: f64) -> Dd {
    let s = a + b;
    Dd {
        hi: s,
        lo: b - (s - a),
    }
}

/// `a` as two halves of 26 bits each (Dekker's split).
const fn split(a: f64) -> (f64, f64) {
    let t = 134_217_729.0 * a;
    let hi = t - (t - a);
    (hi, a - hi)
}

/// `a * b` exactly as a double-double (Dekker).
const fn two_prod(a: f64, b: f64) -> Dd {
    let p = a * b;
    let (ah, al) = split(a);
    let (bh, bl) = split(b);
    Dd {
        hi: p,
        lo: ((ah * bh - p) + ah * bl + al * bh) + al * bl,
    }
}

/// `a + b`.
const fn add(a: Dd, b: Dd) -> Dd {
    let s = two_sum(a.hi, b.hi);
    let t = two_sum(a.lo, b.lo);
    let u = quick_two_sum(s.hi, s.lo + t.hi);
    quick_two_sum(u.hi, u.lo + t.lo)
}

/// `-a`.
const fn neg(a: Dd) -> Dd {
    Dd {
        hi: -a.hi,
        lo: -a.lo,
    }
}

/// `a * b`.
const fn mul(a: Dd, b: Dd) -> Dd {
    let p = two_prod(a.hi, b.hi);
    quick_two_sum(p.hi, p.lo + (a.hi * b.lo + a.lo * b.hi))
}

/// `a / b`.
const fn div(a: Dd, b: Dd) -> Dd {
    let q1 = a.hi / b.hi;
    let r = add(a, neg(mul(b, dd(q1))));
    let q2 = r.hi / b.hi;
    let r = add(r, neg(mul(b, dd(q2))));
    let q3 = r.hi / b.hi;
    add(quick_two_sum(q1, q2), dd(q3))
}

/// `a * 2^k`, exactly (no overflow or subnormals here).
const fn scale(a: Dd, k: i32) -> Dd {
    let p = pow2(k);
    Dd {
        hi: a.hi * p,
        lo: a.lo * p,
    }
}

/// `2^k` for a normal result.
const fn pow2(k: i32) -> f64 {
    f64::from_bits(((1023 + k) as u64) << 52)
}

/// The double nearest to `a` (`hi` once normalised); panics (at compile
/// time) if `a` is within a billionth of an ulp of halfway between two
/// doubles, closer than our double-doubles' error (below 2^-90 relative)
/// lets us tell.
const fn nearest(a: Dd) -> f64 {
    let a = quick_two_sum(a.hi, a.lo);
    let half_ulp = ulp(a.hi) / 2.0;
    let off = a.lo.abs() - half_ulp;
    assert!(off.abs() > half_ulp * 1e-9, "too close to halfway to round");
    a.hi
}

/// The spacing of doubles above a positive normal `x`.
const fn ulp(x: f64) -> f64 {
    let e = ((x.to_bits() >> 52) & 0x7ff) as i32;
    pow2(e - 1023 - 52)
}

/// `atanh(t) = t (1 + t^2/3 + t^4/5 + ...)`, `terms` terms.
const fn atanh(t: Dd, terms: u32) -> Dd {
    let t2 = mul(t, t);
    let mut p = dd(0.0);
    let mut n = terms;
    while n > 0 {
        n -= 1;
        p = add(div(dd(1.0), dd((2 * n + 1) as f64)), mul(t2, p));
    }
    mul(t, p)
}

/// ln 2 = 2 atanh(1/3).
const LN2: Dd = {
    let a = atanh(div(dd(1.0), dd(3.0)), 40);
    Dd {
        hi: 2.0 * a.hi,
        lo: 2.0 * a.lo,
    }
};

/// `e^a` as a double-double, for `-30 < a <= 0`.
const fn exp_dd(a: f64) -> Dd {
    // a = k ln 2 + r, |r| <= ln 2 / 2 (about), e^r = (e^(r / 1024))^1024.
    let k = (a / LN2.hi - 0.5) as i32;
    let r = add(dd(a), neg(mul(dd(k as f64), LN2)));
    let s = scale(r, -10);
    let mut p = dd(1.0);
    let mut n = 16;
    while n > 0 {
        p = add(dd(1.0), div(mul(s, p), dd(n as f64)));
        n -= 1;
    }
    let mut i = 0;
    while i < 10 {
        p = mul(p, p);
        i += 1;
    }
    scale(p, k)
}

/// `ln y` as a double-double, for a positive normal `y`.
const fn ln_dd(y: f64) -> Dd {
    // y = m 2^e, sqrt(1/2) <= m < sqrt(2); ln m = 2 atanh((m - 1) / (m + 1)).
    let bits = y.to_bits();
    let mut e = ((bits >> 52) & 0x7ff) as i32 - 1023;
    let mut m = f64::from_bits((bits & ((1 << 52) - 1)) | (1023 << 52));
    if m > std::f64::consts::SQRT_2 {
        m /= 2.0;
        e += 1;
    }
    let t = div(dd(m - 1.0), two_sum(m, 1.0));
    let a = atanh(t, 30);
    add(
        mul(dd(e as f64), LN2),
        Dd {
            hi: 2.0 * a.hi,
            lo: 2.0 * a.lo,
        },
    )
}

/// The double nearest to `sqrt(z)`, for a positive normal `z`.
const fn sqrt_nearest(z: f64) -> f64 {
    let bits = z.to_bits();
    let e = ((bits >> 52) & 0x7ff) as i32 - 1023 - 52;
    let m = ((bits & ((1 << 52) - 1)) | (1 << 52)) as u128;
    // z = m 2^e; with an even e - s, sqrt(m 2^s) has 53 bits.
    let s = if (e - 52) % 2 == 0 { 52 } else { 53 };
    let big = m << s;
    let mut q = big.isqrt();
    if big - q * q > q {
        q += 1;
    }
    q as f64 * pow2((e - s) / 2)
}

/// The double nearest to `x` written with 18 decimals (`%.18f`, as
/// `rand_distr`'s tables are written), for `0 <= x < 8`.
const fn round18(x: f64) -> f64 {
    if x == 0.0 {
        return 0.0;
    }
    let bits = x.to_bits();
    let shift = 1075 - ((bits >> 52) & 0x7ff) as u32; // x = m 2^-shift
    let m = ((bits & ((1 << 52) - 1)) | (1 << 52)) as u128;
    let ten18: u128 = 1_000_000_000_000_000_000;
    let p = m * ten18;
    let mut n = p >> shift;
    let rem = p & ((1 << shift) - 1);
    let half = 1 << (shift - 1);
    if rem > half || (rem == half && n % 2 == 1) {
        n += 1;
    }
    // n / 10^18 to the nearest double: 53 bits and a guard bit, and a sticky
    // remainder.
    let mut s = 0;
    while (n << s) < (ten18 << 53) {
        s += 1;
    }
    let q = (n << s) / ten18;
    let sticky = !(n << s).is_multiple_of(ten18);
    let mut mant = q >> 1;
    if q & 1 == 1 && (sticky || mant & 1 == 1) {
        mant += 1;
    }
    mant as f64 * pow2(1 - s)
}

/// The normal density's shape, `exp(-x·x/2)`.
const fn f(x: f64) -> f64 {
    nearest(exp_dd(-x * x / 2.0))
}

/// Its inverse, `sqrt(-2 ln y)`.
const fn f_inv(y: f64) -> f64 {
    sqrt_nearest(-2.0 * nearest(ln_dd(y)))
}

/// Where the tail begins (the right edge of the widest box).
pub(super) const ZIG_NORM_R: f64 = 3.654_152_885_361_009;
/// The area of each box (and of the base strip with the tail).
const ZIG_NORM_V: f64 = 0.004_928_673_233_99;

/// `(x, F)` as the module docs define them.
const fn tables() -> ([f64; 257], [f64; 257]) {
    let mut x = [0.0; 257];
    x[0] = ZIG_NORM_V / f(ZIG_NORM_R);
    x[1] = ZIG_NORM_R;
    let mut i = 2;
    while i < 256 {
        x[i] = f_inv(ZIG_NORM_V / x[i - 1] + f(x[i - 1]));
        i += 1;
    }
    let mut fs = [0.0; 257];
    let mut i = 0;
    while i < 257 {
        fs[i] = round18(f(x[i]));
        x[i] = round18(x[i]);
        i += 1;
    }
    (x, fs)
}

const TABLES: ([f64; 257], [f64; 257]) = tables();
/// The boxes' right edges, `x[i]`, from `x[0] = V / f(R)` down to `x[256] = 0`.
pub(super) static ZIG_NORM_X: [f64; 257] = TABLES.0;
/// The density at each edge, `F[i] = f(x[i])`.
pub(super) static ZIG_NORM_F: [f64; 257] = TABLES.1;

#[cfg(test)]
mod tests {
    use super::*;

    /// The tables' bits (FNV-1a over `x` then `F`, little-endian) are those
    /// of `rand_distr` 0.5.1's `ZIG_NORM_X` and `ZIG_NORM_F`: a change in
    /// any bit (the draws' test could miss one in `F`, which only decides
    /// rare wedge draws) fails here.
    #[test]
    fn tables_are_rand_distrs() {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for v in ZIG_NORM_X.iter().chain(&ZIG_NORM_F) {
            for b in v.to_bits().to_le_bytes() {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
        assert_eq!(h, 0x1f8f_ee91_0bd0_9ebf);
    }

    /// The roundings' pieces on known values: `ln 2`, exact squares and
    /// `%.18f`.
    #[test]
    fn pieces() {
        assert_eq!(LN2.hi, std::f64::consts::LN_2);
        assert_eq!(nearest(ln_dd(2.0)), std::f64::consts::LN_2);
        assert_eq!(nearest(exp_dd(0.0)), 1.0);
        assert_eq!(nearest(exp_dd(-1.0)), (-1.0f64).exp());
        assert_eq!(sqrt_nearest(2.25), 1.5);
        assert_eq!(sqrt_nearest(2.0), std::f64::consts::SQRT_2);
        assert_eq!(round18(0.1), 0.1);
        assert_eq!(round18(1.0 / 3.0), 0.333_333_333_333_333_3);
        assert_eq!(
            round18(0.000_477_467_764_586_655_3),
            0.000_477_467_764_586_655
        );
    }
}
