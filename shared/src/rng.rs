//! The project's deterministic randomness, one place for all of it: the same numbers
//! on every machine from a seed, with no extra crate (a run must be a pure function of
//! its inputs, so no generator may depend on a platform or a crate's version).
//!
//! - Counter-based draws ([`counter_hash`], [`splitmix_at`]): no generator state,
//!   every draw a hash of what it is about. The channel's decisions and the GPS error
//!   use them, so a decision never depends on the order in which messages were read.
//! - [`SplitMix64`]: a stream from a seed, for generated fleets and demand.
//! - [`XorShift64`]: a tiny stream for tests (fuzzing, property tests); not for
//!   anything that needs statistical quality.

const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

/// SplitMix64's finaliser (Steele, Lea and Flood 2014): a bijective 64-bit mix.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A 64-bit hash of a sequence of words: each word is added to the running state
/// with SplitMix64's increment and mixed.
pub fn counter_hash(words: &[u64]) -> u64 {
    words.iter().fold(GOLDEN, |h, &w| {
        mix64(h.wrapping_add(GOLDEN).wrapping_add(mix64(w)))
    })
}

/// The `stream`-th output of SplitMix64 started at `base`: independent draws of one
/// reception.
pub fn splitmix_at(base: u64, stream: u64) -> u64 {
    mix64(base.wrapping_add(stream.wrapping_mul(GOLDEN)))
}

/// A uniform draw in [0, 1) from the top 53 bits.
pub fn unit_f64(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A standard normal draw from two uniforms in [0, 1) (Box-Muller).
pub fn standard_normal(u1: f64, u2: f64) -> f64 {
    (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// SplitMix64 as a stream (Steele, Lea and Flood 2014): small, good enough to spread
/// cars, and the same on every machine.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GOLDEN);
        mix64(self.0)
    }

    /// In [0, 1), from the top 53 bits.
    pub fn next_f64(&mut self) -> f64 {
        unit_f64(self.next_u64())
    }

    /// In [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

/// Marsaglia's xorshift64 (13, 7, 17). The seed must not be 0.
#[derive(Debug, Clone)]
pub struct XorShift64(pub u64);

impl XorShift64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    /// In `0..n` (0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    /// In [0, 1), from the top 53 bits.
    pub fn unit_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stream_is_fixed_by_the_seed_and_stays_in_range() {
        // Marsaglia (2003), xorshift64 (13, 7, 17) from 1.
        assert_eq!(XorShift64(1).next_u64(), 1_082_269_761);
        let mut a = XorShift64(7);
        let mut b = XorShift64(7);
        for _ in 0..1000 {
            assert_eq!(a.next_u64(), b.next_u64());
            let u = a.unit_f64();
            assert!((0.0..1.0).contains(&u));
            assert!(a.below(5) < 5);
            b.unit_f64();
            b.below(5);
        }
    }
}
