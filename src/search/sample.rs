//! Deterministic samples for the tests, the benchmarks and `footfall bench-search`: a small
//! random-number generator, and queries made from a database's own frames.

use crate::db::Database;

/// xorshift64: fast, deterministic on every machine, not for anything that needs real
/// randomness.
#[derive(Debug, Clone)]
pub struct XorShift(u64);

impl XorShift {
    /// A generator from `seed` (0 is replaced: xorshift never leaves zero).
    pub fn new(seed: u64) -> XorShift {
        XorShift(if seed == 0 {
            0x9E37_79B9_7F4A_7C15
        } else {
            seed
        })
    }

    /// A generator from a small seed (0, 1, 2, …), spread over the state first so that
    /// neighbouring seeds start far apart.
    pub fn from_index(seed: u64) -> XorShift {
        XorShift(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    /// The next 64 bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    /// Uniform in [0, 1), 24 bits.
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        ((self.unit() * n as f32) as usize).min(n - 1)
    }
}

/// `n` real queries from the frames `from` accepts (all: `|_| true`): a frame's features
/// with uniform noise of ±`noise` on every dimension. Fewer when `from` accepts too few of
/// the frames drawn (at most `1000 n` draws).
pub fn real_queries(
    db: &Database,
    n: usize,
    noise: f32,
    seed: u64,
    from: impl Fn(usize) -> bool,
) -> Vec<Vec<f32>> {
    let mut rng = XorShift::new(seed | 1);
    let mut out = Vec::with_capacity(n);
    let mut tries = 0usize;
    while out.len() < n && tries < 1000 * n {
        tries += 1;
        let f = rng.below(db.frames());
        if !from(f) {
            continue;
        }
        out.push(
            (0..db.dims())
                .map(|d| db.feature(f, d) + (rng.unit() - 0.5) * 2.0 * noise)
                .collect(),
        );
    }
    out
}
