//! A small, fast, seedable random number generator with readable and restorable state.

/// xoshiro256++ seeded through SplitMix64. Its whole state is four `u64` words
/// ([`Rng::state`], [`Rng::set_state`]), so a checkpoint can resume it bit-exactly.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rng {
    s: [u64; 4],
}

fn splitmix64(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator whose state is filled from `seed` by SplitMix64.
    pub fn new(seed: u64) -> Self {
        let mut x = seed;
        let s = [
            splitmix64(&mut x),
            splitmix64(&mut x),
            splitmix64(&mut x),
            splitmix64(&mut x),
        ];
        Rng { s }
    }

    /// The full state.
    pub fn state(&self) -> [u64; 4] {
        self.s
    }

    /// Restores a state returned by [`Rng::state`]. An all-zero state (a fixed point of
    /// xoshiro) is replaced by the state of `Rng::new(0)`.
    pub fn set_state(&mut self, s: [u64; 4]) {
        self.s = if s == [0; 4] { Rng::new(0).s } else { s };
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[0]
            .wrapping_add(self.s[3])
            .rotate_left(23)
            .wrapping_add(self.s[0]);
        step(&mut self.s);
        result
    }

    /// The generator `jump`'s steps ahead of this one: the state it will have after that
    /// many calls of [`Rng::next_u64`].
    pub(crate) fn jumped(&self, jump: &Jump) -> Rng {
        Rng {
            s: jump.apply(&self.s),
        }
    }

    /// Uniform in the open interval (0, 1): `(k + ½)·2⁻⁵²` for 52 random bits `k` (exact, so
    /// never 0 or 1).
    #[inline]
    pub fn uniform_open(&mut self) -> f64 {
        ((self.next_u64() >> 12) as f64 + 0.5) * (1.0 / (1u64 << 52) as f64)
    }

    /// Uniform in [lo, hi).
    #[inline]
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let u = (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
        lo + (hi - lo) * u
    }

    /// Uniform integer in `0..n` (`n > 0`), by the multiply-shift method.
    #[inline]
    pub fn below(&mut self, n: usize) -> usize {
        ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }

    /// Two independent standard normal samples (Box–Muller; nothing is cached between calls).
    #[inline]
    pub fn normal_pair(&mut self) -> (f64, f64) {
        let u1 = self.uniform_open();
        let u2 = self.uniform_open();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        (r * c, r * s)
    }

    /// One standard normal sample (the first of [`Rng::normal_pair`]).
    #[inline]
    pub fn normal(&mut self) -> f64 {
        self.normal_pair().0
    }
}

/// xoshiro256's state transition, which [`Rng::next_u64`] makes once per call (the output
/// comes from the state before it). It is linear over GF(2): each bit of the new state is the
/// XOR of some bits of the old one.
#[inline]
fn step(s: &mut [u64; 4]) {
    let t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = s[3].rotate_left(45);
}

/// `n` steps of the state transition as a 256 × 256 matrix over GF(2) ([`Jump::new`]), so
/// that a generator can be moved `n` calls ahead in a few hundred word operations
/// ([`Rng::jumped`]) instead of `n` calls: the draws of an update round are cut into chunks
/// that threads make side by side, each from the state at its start, and give the numbers of
/// one stream drawn in order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Jump {
    /// Column `i`: the state `n` steps after the state whose only set bit is bit `i % 64` of
    /// word `i / 64`.
    columns: Box<[[u64; 4]]>,
}

impl Jump {
    /// The transition of `n` steps, by squaring: `T^n` as the product of `T^(2^k)` for the set
    /// bits `k` of `n` (about `2·log₂ n` products of 256 × 256 matrices).
    pub(crate) fn new(n: u64) -> Jump {
        let identity = Jump {
            columns: (0..256)
                .map(|i| {
                    let mut c = [0u64; 4];
                    c[i / 64] = 1 << (i % 64);
                    c
                })
                .collect(),
        };
        let mut power = Jump {
            columns: identity
                .columns
                .iter()
                .map(|c| {
                    let mut c = *c;
                    step(&mut c);
                    c
                })
                .collect(),
        };
        let mut result = identity;
        let mut n = n;
        while n > 0 {
            if n & 1 == 1 {
                result = power.after(&result);
            }
            n >>= 1;
            if n > 0 {
                power = power.after(&power);
            }
        }
        result
    }

    /// The image of state `s`: the XOR of the columns of its set bits.
    fn apply(&self, s: &[u64; 4]) -> [u64; 4] {
        let mut out = [0u64; 4];
        for (i, column) in self.columns.iter().enumerate() {
            // All ones where bit i of s is set, else zero (no branch on the state).
            let take = ((s[i / 64] >> (i % 64)) & 1).wrapping_neg();
            for (o, &c) in out.iter_mut().zip(column) {
                *o ^= c & take;
            }
        }
        out
    }

    /// `self ∘ first`: the transition of `first` followed by that of `self`.
    fn after(&self, first: &Jump) -> Jump {
        Jump {
            columns: first.columns.iter().map(|c| self.apply(c)).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_round_trip_resumes_the_stream() {
        let mut a = Rng::new(7);
        for _ in 0..10 {
            a.next_u64();
        }
        let saved = a.state();
        let expected: Vec<u64> = (0..5).map(|_| a.next_u64()).collect();
        let mut b = Rng::new(99);
        b.set_state(saved);
        let got: Vec<u64> = (0..5).map(|_| b.next_u64()).collect();
        assert_eq!(expected, got);
    }

    #[test]
    fn a_jump_of_n_is_n_calls() {
        let start = Rng::new(21);
        for n in [0u64, 1, 2, 3, 63, 64, 65, 1000, 31_745, 100_003] {
            let mut walked = start.clone();
            for _ in 0..n {
                walked.next_u64();
            }
            let jumped = start.jumped(&Jump::new(n));
            assert_eq!(jumped, walked, "{n} steps");
            // and the streams go on alike
            let (mut a, mut b) = (jumped, walked);
            assert_eq!(a.next_u64(), b.next_u64());
        }
    }

    #[test]
    fn samples_have_the_right_ranges_and_moments() {
        assert!(((u64::MAX >> 12) as f64 + 0.5) * (1.0 / (1u64 << 52) as f64) < 1.0);
        let mut r = Rng::new(1);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let u = r.uniform_open();
            assert!(u > 0.0 && u < 1.0);
            let k = r.below(7);
            assert!(k < 7);
            let (z, w) = r.normal_pair();
            s += z + w;
            s2 += z * z + w * w;
        }
        let mean = s / (2 * n) as f64;
        let var = s2 / (2 * n) as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "var {var}");
    }
}
