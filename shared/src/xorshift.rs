//! A tiny deterministic generator for tests (fuzzing, property tests): the same
//! stream on every machine from a seed, with no extra crate. Not for the channel's
//! decisions, which are a hash of what was sent (`channel.rs`), nor for anything
//! that needs statistical quality.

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
