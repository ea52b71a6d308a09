//! Counter-based random streams: one independent stream per
//! `(seed, purpose, step, particle)`.
//!
//! Each particle draws its noise from its own stream, so results do not depend
//! on which rayon thread handles which particle, nor on the thread count.
//! A stream is a SplitMix64 sequence (Steele, Lea & Flood 2014; the generator
//! `rand`'s `SplitMix64` and Java's `SplittableRandom` use) whose starting state
//! is the SplitMix64 finaliser chained over the four key words. Creating one is
//! a handful of multiplies, so a fresh stream per particle per step is cheap.
//! Not cryptographic; statistically fine for Monte Carlo noise.

use rand::RngCore;

mod normal;

pub use normal::StandardNormal;

/// What a stream is used for, so steps of different kinds never share noise.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum Purpose {
    /// Initialisation of particles.
    Init = 1,
    /// Motion-model noise.
    Motion = 2,
    /// The resampling offset.
    Resample = 3,
    /// Roughening noise after resampling.
    Roughen = 4,
    /// Candidates and proposals of the multi-hypothesis filter's global
    /// initialisation.
    GlobalInit = 5,
    /// Metropolis-Hastings acceptance draws of that initialisation.
    Accept = 6,
    /// Candidates and selection of the recover step (sensor-based resetting).
    Recovery = 7,
}

/// A deterministic random stream keyed by `(seed, purpose, step, index)`.
#[derive(Clone, Debug)]
pub struct StreamRng {
    state: u64,
}

const GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

#[inline]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl StreamRng {
    /// The stream for one `(seed, purpose, step, index)`.
    #[inline]
    pub fn new(seed: u64, purpose: Purpose, step: u64, index: u64) -> Self {
        Streams::new(seed, purpose, step).at(index)
    }
}

/// The streams of one `(seed, purpose, step)`: [`Streams::at`]`(i)` is
/// `StreamRng::new(seed, purpose, step, i)`, with the mixing of the first
/// three keys done once (a per-particle loop the compiler does not hoist it
/// out of repeats three of the four mixes for every particle).
#[derive(Clone, Copy, Debug)]
pub struct Streams {
    key: u64,
}

impl Streams {
    /// The streams of `(seed, purpose, step)`.
    #[inline]
    pub fn new(seed: u64, purpose: Purpose, step: u64) -> Self {
        let mut s = mix(seed.wrapping_add(GAMMA));
        s = mix(s ^ (purpose as u64).wrapping_mul(GAMMA));
        s = mix(s ^ step.wrapping_add(GAMMA.wrapping_mul(3)));
        Self { key: s }
    }

    /// The stream of `index`.
    #[inline]
    pub fn at(&self, index: u64) -> StreamRng {
        StreamRng {
            state: mix(self.key ^ index.wrapping_add(GAMMA.wrapping_mul(5))),
        }
    }
}

impl RngCore for StreamRng {
    #[inline]
    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GAMMA);
        mix(self.state)
    }

    #[inline]
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    fn fill_bytes(&mut self, dst: &mut [u8]) {
        for chunk in dst.chunks_mut(8) {
            let v = self.next_u64().to_le_bytes();
            chunk.copy_from_slice(&v[..chunk.len()]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(StreamRng::new(7, Purpose::Motion, 3, 11), |r, _| {
                Some(r.next_u64())
            })
            .collect();
        let b: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(StreamRng::new(7, Purpose::Motion, 3, 11), |r, _| {
                Some(r.next_u64())
            })
            .collect();
        assert_eq!(a, b);
        for other in [
            StreamRng::new(8, Purpose::Motion, 3, 11),
            StreamRng::new(7, Purpose::Init, 3, 11),
            StreamRng::new(7, Purpose::Motion, 4, 11),
            StreamRng::new(7, Purpose::Motion, 3, 12),
        ] {
            let mut o = other;
            assert_ne!(o.next_u64(), a[0]);
        }
    }

    #[test]
    fn uniform_moments() {
        // Mean and variance of U(0,1) over first draws of many streams (the
        // filter uses few draws per stream, so the cross-stream quality matters).
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for i in 0..n {
            let u: f64 = StreamRng::new(1, Purpose::Motion, 0, i).random();
            s += u;
            s2 += u * u;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!((mean - 0.5).abs() < 0.005, "{mean}");
        assert!((var - 1.0 / 12.0).abs() < 0.002, "{var}");
    }
}
