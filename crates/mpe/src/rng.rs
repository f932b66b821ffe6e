//! numpy-compatible random numbers: `SeedSequence` + `PCG64` + the two `Generator` methods MPE uses.
//!
//! `Rng::from_seed(s)` reproduces `numpy.random.Generator(PCG64(SeedSequence(s)))` bit for bit, so an
//! environment reset with seed `s` draws exactly what mpe2's `reset(seed=s)` draws (docs/environment.md, section 5).

const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_L: u32 = 0xca01_f9dd;
const MIX_R: u32 = 0x4973_f715;
const PCG_MULT: u128 = 0x2360_ED05_1FC6_5DA4_4385_DF64_9FCC_F645;

/// numpy's `SeedSequence` entropy pool (4 words) for an integer seed (a u64 has at most two
/// entropy words, so the mixing of words beyond the fourth never applies).
pub fn seed_sequence_pool(seed: u64) -> [u32; 4] {
    let all = [seed as u32, (seed >> 32) as u32];
    let words = if seed >> 32 != 0 { &all[..] } else { &all[..1] };
    let mut h = INIT_A;
    let mut hashmix = |mut x: u32| {
        x ^= h;
        h = h.wrapping_mul(MULT_A);
        x = x.wrapping_mul(h);
        x ^ (x >> 16)
    };
    let mix = |x: u32, y: u32| {
        let r = MIX_L.wrapping_mul(x).wrapping_sub(MIX_R.wrapping_mul(y));
        r ^ (r >> 16)
    };
    let mut pool = [0u32; 4];
    for (i, p) in pool.iter_mut().enumerate() {
        *p = hashmix(words.get(i).copied().unwrap_or(0));
    }
    for src in 0..4 {
        for dst in 0..4 {
            if src != dst {
                let hashed = hashmix(pool[src]);
                pool[dst] = mix(pool[dst], hashed);
            }
        }
    }
    pool
}

/// numpy's `SeedSequence.generate_state(4, uint64)` from a pool.
pub fn generate_state(pool: &[u32; 4]) -> [u64; 4] {
    let mut h = INIT_B;
    let mut out = [0u32; 8];
    for (t, o) in out.iter_mut().enumerate() {
        let mut x = pool[t % 4];
        x ^= h;
        h = h.wrapping_mul(MULT_B);
        x = x.wrapping_mul(h);
        *o = x ^ (x >> 16);
    }
    let mut words = [0u64; 4];
    for (j, w) in words.iter_mut().enumerate() {
        *w = out[2 * j] as u64 | (out[2 * j + 1] as u64) << 32;
    }
    words
}

/// The PCG64 generator with numpy's `Generator.uniform` and `Generator.integers` on top.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rng {
    state: u128,
    inc: u128,
    buffered_u32: Option<u32>,
}

impl Rng {
    /// `Generator(PCG64(SeedSequence(seed)))`.
    pub fn from_seed(seed: u64) -> Self {
        let w = generate_state(&seed_sequence_pool(seed));
        let initstate = (w[0] as u128) << 64 | w[1] as u128;
        let initseq = (w[2] as u128) << 64 | w[3] as u128;
        let mut rng = Rng {
            state: 0,
            inc: (initseq << 1) | 1,
            buffered_u32: None,
        };
        rng.advance();
        rng.state = rng.state.wrapping_add(initstate);
        rng.advance();
        rng
    }

    /// The raw generator state `(state, inc, buffered half-word)`, for checkpoints.
    pub fn to_raw(&self) -> (u128, u128, Option<u32>) {
        (self.state, self.inc, self.buffered_u32)
    }

    /// Rebuilds a generator from [`Rng::to_raw`].
    pub fn from_raw(state: u128, inc: u128, buffered_u32: Option<u32>) -> Self {
        Rng {
            state,
            inc,
            buffered_u32,
        }
    }

    #[inline]
    fn advance(&mut self) {
        self.state = self.state.wrapping_mul(PCG_MULT).wrapping_add(self.inc);
    }

    /// Next 64-bit output (XSL-RR).
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.advance();
        let hi = (self.state >> 64) as u64;
        let lo = self.state as u64;
        (hi ^ lo).rotate_right((self.state >> 122) as u32)
    }

    /// Next 32-bit output: the low half of a fresh 64-bit output, then its buffered high half.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        if let Some(x) = self.buffered_u32.take() {
            return x;
        }
        let x = self.next_u64();
        self.buffered_u32 = Some((x >> 32) as u32);
        x as u32
    }

    /// A double in [0, 1) with 53 random bits.
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9007199254740992.0)
    }

    /// `Generator.uniform(low, high)`: `low + (high − low)·u`.
    #[inline]
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        let range = high - low;
        low + range * self.next_f64()
    }

    /// `Generator.uniform(low, high, size=2)`: x then y.
    #[inline]
    pub fn uniform2(&mut self, low: f64, high: f64) -> [f64; 2] {
        let x = self.uniform(low, high);
        let y = self.uniform(low, high);
        [x, y]
    }

    /// `Generator.integers(n)`: an integer in `[0, n)` by Lemire's 32-bit method (n ≥ 1).
    pub fn integers(&mut self, n: u32) -> u32 {
        assert!(n >= 1, "integers(n) needs n >= 1");
        if n == 1 {
            return 0;
        }
        let mut m = self.next_u32() as u64 * n as u64;
        let mut low = m as u32;
        if low < n {
            let t = n.wrapping_neg() % n;
            while low < t {
                m = self.next_u32() as u64 * n as u64;
                low = m as u32;
            }
        }
        (m >> 32) as u32
    }
}
