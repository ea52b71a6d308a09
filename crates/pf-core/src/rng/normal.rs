//! Our standard normal sampler: the ziggurat of Marsaglia & Tsang 2000
//! (256 boxes, `rand_distr`'s variant), drawing exactly as `rand_distr`
//! 0.5.1's `StandardNormal` does (the same draws bit for bit from the same
//! generator, the same bits consumed: a test compares millions of draws),
//! with the common case (about 99 % of draws: one `u64`, a multiply and a
//! compare) inlined into the caller and the rest out of line. Its tables are
//! computed at compile time from the ziggurat's definition ([`tables`]).
//!
//! Why our own: `rand_distr`'s `sample` is not inlined (its wedge and tail
//! cases make it large), and its call (saving and restoring registers around
//! a few instructions of work) was about 40 % of each draw's instructions;
//! the motion model and roughening draw six normals per particle per update
//! (the normals were 7 % of a default robotdata1 replay after its first
//! scan, `perf`, EPYC, one thread). Drawing as `rand_distr` does keeps every
//! output as it was.

mod tables;

use rand::Rng;
use rand::distr::{Distribution, Open01};
use tables::{ZIG_NORM_F, ZIG_NORM_R, ZIG_NORM_X};

/// A standard normal draw, bit for bit `rand_distr::StandardNormal`'s.
#[derive(Clone, Copy, Debug)]
pub struct StandardNormal;

impl Distribution<f64> for StandardNormal {
    #[inline(always)]
    fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        let (i, u, x) = box_of(rng.next_u64());
        if x.abs() < ZIG_NORM_X[i + 1] {
            return x;
        }
        outside_box(rng, i, u, x)
    }
}

/// One iteration's box index, uniform in `[-1, 1)` and candidate, from 64
/// random bits (`rand_distr`'s `ziggurat`, symmetric case).
#[inline(always)]
fn box_of(bits: u64) -> (usize, f64, f64) {
    let i = (bits & 0xff) as usize;
    // `(bits >> 12).into_float_with_exponent(1) - 3.0`: [2, 4) minus 3.
    let u = f64::from_bits((bits >> 12) | ((1023 + 1) << 52)) - 3.0;
    (i, u, u * ZIG_NORM_X[i])
}

/// The rest of `rand_distr`'s loop once a candidate `x` (box `i`, uniform
/// `u`) is outside its box: the base strip's tail, the wedge test, and
/// further iterations.
#[cold]
#[inline(never)]
fn outside_box<R: Rng + ?Sized>(rng: &mut R, mut i: usize, mut u: f64, mut x: f64) -> f64 {
    loop {
        if i == 0 {
            return tail(rng, u);
        }
        let f = ZIG_NORM_F[i + 1] + (ZIG_NORM_F[i] - ZIG_NORM_F[i + 1]) * rng.random::<f64>();
        if f < (-x * x / 2.0).exp() {
            return x;
        }
        (i, u, x) = box_of(rng.next_u64());
        if x.abs() < ZIG_NORM_X[i + 1] {
            return x;
        }
    }
}

/// `rand_distr`'s `zero_case`: a draw from the tail beyond `ZIG_NORM_R`.
fn tail<R: Rng + ?Sized>(rng: &mut R, u: f64) -> f64 {
    let mut x = 1.0f64;
    let mut y = 0.0f64;
    while -2.0 * y < x * x {
        let x_: f64 = rng.sample(Open01);
        let y_: f64 = rng.sample(Open01);
        x = x_.ln() / ZIG_NORM_R;
        y = y_.ln();
    }
    if u < 0.0 {
        x - ZIG_NORM_R
    } else {
        ZIG_NORM_R - x
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Purpose, StreamRng};
    use rand::RngCore;

    /// Millions of draws, three per stream as the motion model draws them,
    /// equal to `rand_distr`'s bit for bit; the wedge and the tail (about 1
    /// in 100 and 1 in 4,000 draws) are among them.
    #[test]
    fn draws_are_rand_distrs() {
        let (mut wedge, mut tail) = (0, 0);
        for i in 0..1_000_000u64 {
            let mut a = StreamRng::new(5, Purpose::Motion, 3, i);
            let mut b = a.clone();
            for _ in 0..3 {
                let probe = box_of(a.clone().next_u64());
                let ours: f64 = a.sample(StandardNormal);
                let theirs: f64 = b.sample(rand_distr::StandardNormal);
                assert_eq!(ours.to_bits(), theirs.to_bits(), "stream {i}");
                if probe.2.abs() >= ZIG_NORM_X[probe.0 + 1] {
                    if probe.0 == 0 {
                        tail += 1;
                    } else {
                        wedge += 1;
                    }
                }
            }
            assert_eq!(a.next_u64(), b.next_u64(), "stream {i}: same bits consumed");
        }
        assert!(wedge > 10_000 && tail > 100, "wedge {wedge}, tail {tail}");
    }
}
