//! The panel kernel for processors with AVX2 and FMA but not AVX-512: the same products in
//! vectors of 8, with the same bits. Every output element of a panel is still one chain of
//! fused multiply-adds over `k` in order, whatever the width of the vectors that hold it; a
//! dot product still runs in 16 lane chains (two vectors of 8 here, one of 16 there) summed
//! in the order of `_mm512_reduce_add_ps`; the epilogues are the same element-wise
//! operations. So a processor of either kind computes a network's products bit for bit
//! alike (the tests check both against scalar loops in that order).
//!
//! 16 registers instead of 32: a panel is 16 columns (two vectors) of 6 rows, or 8 columns
//! of 12 rows, 12 accumulators either way.

use super::x86::{epilogue, ADD, BIAS, BIAS_RELU, MASK, RESUME, STORE, STRIDED_ADD, STRIDED_STORE};
use super::{dot_path, Operands, Then, DOT_COLS, DOT_INNER, GRADIENT_BLOCK};
use std::arch::x86_64::*;

/// Output columns of one panel (two vectors of 8).
const PANEL: usize = 16;

/// Output columns of a one-row block ([`WIDE_VECTORS`] vectors of 8).
const WIDE: usize = 64;
const WIDE_VECTORS: usize = WIDE / 8;

/// The lanes `0 .. width` of a vector (`width ≤ 8`; none for 0), as a mask for `maskload` and
/// `maskstore`.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn lanes(width: usize) -> __m256i {
    _mm256_cmpgt_epi32(
        _mm256_set1_epi32(width as i32),
        _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
    )
}

/// All column panels and row blocks of one product (see `x86::run`).
///
/// # Safety
/// The processor has AVX2 and FMA, and the pointers address every output element this call
/// writes and every element it reads, the epilogue's included ([`Operands`],
/// as `matmul_then` builds them).
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn run(op: &Operands, m: usize, n: usize, then: Then<'_, f32>) {
    let (e, aux) = epilogue(then, op.c_cs != 1);
    // SAFETY: for the whole body, forwarded from the caller.
    unsafe {
        if dot_path(op, n) {
            macro_rules! by_width {
                ($e:ident) => {
                    match n {
                        1 => dots::<$e, 1, 6>(op, m, aux),
                        2 => dots::<$e, 2, 3>(op, m, aux),
                        3 => dots::<$e, 3, 2>(op, m, aux),
                        4 => dots::<$e, 4, 1>(op, m, aux),
                        5 => dots::<$e, 5, 1>(op, m, aux),
                        6 => dots::<$e, 6, 1>(op, m, aux),
                        7 => dots::<$e, 7, 1>(op, m, aux),
                        _ => dots::<$e, 8, 1>(op, m, aux),
                    }
                };
            }
            return match e {
                STORE => by_width!(STORE),
                ADD => by_width!(ADD),
                BIAS => by_width!(BIAS),
                BIAS_RELU => by_width!(BIAS_RELU),
                _ => by_width!(MASK),
            };
        }
        panels(op, m, n, e, aux);
    }
}

/// The column panels of one product with epilogue `e`.
///
/// # Safety
/// The processor has AVX2 and FMA, and the pointers address every output element this call
/// writes and every element it reads, the epilogue's included ([`Operands`],
/// as `matmul_then` builds them).
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn panels(op: &Operands, m: usize, n: usize, e: u8, aux: *const f32) {
    // SAFETY: for the whole body, forwarded from the caller.
    unsafe {
        let mut n0 = 0;
        if m == 1 {
            // One row (an action for one observation): 64 columns in one block, 8 chains at
            // once instead of 2, so that each chain's fused multiply-adds wait less on the
            // one before (the same chains, so the same bits).
            let full = lanes(8);
            while n0 + WIDE <= n {
                match e {
                    STORE => block::<1, WIDE_VECTORS, STORE, true>(op, 0, n0, full, aux),
                    ADD => block::<1, WIDE_VECTORS, ADD, true>(op, 0, n0, full, aux),
                    BIAS => block::<1, WIDE_VECTORS, BIAS, true>(op, 0, n0, full, aux),
                    BIAS_RELU => block::<1, WIDE_VECTORS, BIAS_RELU, true>(op, 0, n0, full, aux),
                    _ => break,
                }
                n0 += WIDE;
            }
        }
        while n0 < n {
            let width = (n - n0).min(PANEL);
            let tail = lanes(width - 8 * (width.div_ceil(8) - 1));
            macro_rules! by_epilogue {
                ($v:literal, $full:literal) => {
                    match e {
                        STORE => rows::<$v, STORE, $full>(op, m, n0, tail, aux),
                        ADD => rows::<$v, ADD, $full>(op, m, n0, tail, aux),
                        BIAS => rows::<$v, BIAS, $full>(op, m, n0, tail, aux),
                        BIAS_RELU => rows::<$v, BIAS_RELU, $full>(op, m, n0, tail, aux),
                        MASK => rows::<$v, MASK, $full>(op, m, n0, tail, aux),
                        STRIDED_STORE => rows::<$v, STRIDED_STORE, $full>(op, m, n0, tail, aux),
                        RESUME => rows::<$v, RESUME, $full>(op, m, n0, tail, aux),
                        _ => rows::<$v, STRIDED_ADD, $full>(op, m, n0, tail, aux),
                    }
                };
            }
            match (width.div_ceil(8), width.is_multiple_of(8)) {
                (1, true) => by_epilogue!(1, true),
                (1, false) => by_epilogue!(1, false),
                (_, true) => by_epilogue!(2, true),
                (_, false) => by_epilogue!(2, false),
            }
            n0 += PANEL;
        }
    }
}

/// A weight gradient and its bias gradient in blocks of [`GRADIENT_BLOCK`] values of `k`
/// (see `x86::gradient`: the same blocks, sums and chains).
///
/// # Safety
/// The processor has AVX2 and FMA, and the pointers address every output element this call
/// writes and every element it reads, the epilogue's included ([`Operands`],
/// as `matmul_then` builds them).
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn gradient(op: &Operands, m: usize, n: usize, sums: *mut f32) {
    let blocks = op.k.div_ceil(GRADIENT_BLOCK).max(1);
    // SAFETY: for the whole body, forwarded from the caller; each block's operands are the
    // caller's shifted by whole rows of `k` that it covers.
    unsafe {
        for kb in 0..blocks {
            let k0 = kb * GRADIENT_BLOCK;
            let sub = Operands {
                a: op.a.add(k0 * op.a_cs),
                b: op.b.add(k0 * op.b_rs),
                k: (op.k - k0).min(GRADIENT_BLOCK),
                ..*op
            };
            let mut c0 = 0;
            while c0 < n {
                let mk = lanes((n - c0).min(8));
                let at = sums.add(c0);
                let mut s = if kb == 0 {
                    _mm256_setzero_ps()
                } else {
                    _mm256_maskload_ps(at, mk)
                };
                for kk in 0..sub.k {
                    s = _mm256_add_ps(s, _mm256_maskload_ps(sub.b.add(kk * sub.b_rs + c0), mk));
                }
                _mm256_maskstore_ps(at, mk, s);
                c0 += 8;
            }
            let e = if kb == 0 { STORE } else { RESUME };
            panels(&sub, m, n, e, std::ptr::null());
        }
    }
}

/// The row blocks of one panel of `V` vectors (`FULL`: the last one too has 8 columns).
///
/// # Safety
/// The processor has AVX2 and FMA, and the pointers address every output element this call
/// writes and every element it reads, the epilogue's included ([`Operands`],
/// as `matmul_then` builds them).
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn rows<const V: usize, const E: u8, const FULL: bool>(
    op: &Operands,
    m: usize,
    n0: usize,
    tail: __m256i,
    aux: *const f32,
) {
    let mut r0 = 0;
    // SAFETY: forwarded from the caller.
    unsafe {
        macro_rules! blocks {
            ($full:literal; $($n:literal)*) => {{
                while r0 + $full <= m {
                    block::<$full, V, E, FULL>(op, r0, n0, tail, aux);
                    r0 += $full;
                }
                match m - r0 {
                    0 => {}
                    $($n => block::<$n, V, E, FULL>(op, r0, n0, tail, aux),)*
                    _ => unreachable!("fewer than {} rows left", $full),
                }
            }};
        }
        if V == 1 {
            blocks!(12; 1 2 3 4 5 6 7 8 9 10 11)
        } else {
            blocks!(6; 1 2 3 4 5)
        }
    }
}

/// Loads vector `v` of a row of a panel at `p`: the last one under `tail` unless `FULL`.
macro_rules! load {
    ($p:expr, $v:expr, $tail:expr) => {
        if FULL || $v + 1 < V {
            _mm256_loadu_ps($p)
        } else {
            _mm256_maskload_ps($p, $tail)
        }
    };
}

/// Output rows `r0 .. r0 + R`, columns `n0 .. n0 + 8·V` (the last vector under `tail` unless
/// `FULL`): `R·V` accumulators, one fused multiply-add chain per element over `k`, then
/// epilogue `E` straight from the registers.
///
/// # Safety
/// The processor has AVX2 and FMA, and the pointers address every output element this call
/// writes and every element it reads, the epilogue's included ([`Operands`],
/// as `matmul_then` builds them).
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn block<const R: usize, const V: usize, const E: u8, const FULL: bool>(
    op: &Operands,
    r0: usize,
    n0: usize,
    tail: __m256i,
    aux: *const f32,
) {
    let mut acc = [[_mm256_setzero_ps(); V]; R];
    // SAFETY: for the whole body, the caller's bounds checks cover rows r0..r0+R, columns
    // n0..n0+8·V under the masks, and k = 0..op.k.
    unsafe {
        if E == RESUME {
            for (r, acc) in acc.iter_mut().enumerate() {
                let at = op.c.add((r0 + r) * op.c_rs + n0);
                for (v, acc) in acc.iter_mut().enumerate() {
                    *acc = load!(at.add(8 * v), v, tail);
                }
            }
        }
        let a0 = op.a.add(r0 * op.a_rs);
        let b0 = op.b.add(n0);
        for kk in 0..op.k {
            let bp = b0.add(kk * op.b_rs);
            let mut bv = [_mm256_setzero_ps(); V];
            for (v, b) in bv.iter_mut().enumerate() {
                *b = load!(bp.add(8 * v), v, tail);
            }
            let ap = a0.add(kk * op.a_cs);
            for (r, acc) in acc.iter_mut().enumerate() {
                let s = _mm256_set1_ps(*ap.add(r * op.a_rs));
                for (acc, &b) in acc.iter_mut().zip(&bv) {
                    *acc = _mm256_fmadd_ps(s, b, *acc);
                }
            }
        }
        let zero = _mm256_setzero_ps();
        if E == STRIDED_STORE || E == STRIDED_ADD {
            // A transposed output: element by element.
            let width = if FULL {
                8 * V
            } else {
                let mut t = [0i32; 8];
                _mm256_storeu_si256(t.as_mut_ptr() as *mut __m256i, tail);
                8 * (V - 1) + t.iter().filter(|&&l| l != 0).count()
            };
            for (r, acc) in acc.iter().enumerate() {
                let mut row = [0.0f32; WIDE];
                for (v, &y) in acc.iter().enumerate() {
                    _mm256_storeu_ps(row.as_mut_ptr().add(8 * v), y);
                }
                for (c, &y) in row[..width].iter().enumerate() {
                    let p = op.c.add((r0 + r) * op.c_rs + (n0 + c) * op.c_cs);
                    *p = if E == STRIDED_ADD { *p + y } else { y };
                }
            }
            return;
        }
        for (r, acc) in acc.iter().enumerate() {
            let at = (r0 + r) * op.c_rs + n0;
            for (v, &y) in acc.iter().enumerate() {
                let off = at + 8 * v;
                let y = match E {
                    ADD => _mm256_add_ps(load!(op.c.add(off), v, tail), y),
                    BIAS | BIAS_RELU => {
                        let y = _mm256_add_ps(y, load!(aux.add(off - at + n0), v, tail));
                        if E == BIAS_RELU {
                            _mm256_max_ps(y, zero)
                        } else {
                            y
                        }
                    }
                    MASK => {
                        let a = load!(aux.add(off), v, tail);
                        _mm256_and_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(a, zero), y)
                    }
                    _ => y,
                };
                if FULL || v + 1 < V {
                    _mm256_storeu_ps(op.c.add(off), y);
                } else {
                    _mm256_maskstore_ps(op.c.add(off), tail, y);
                }
            }
        }
    }
}

/// Narrow outputs (`n ≤ DOT_COLS`) of a row-major left operand, as `x86::dots` computes them:
/// each element a dot product along `k` in 16 lane chains (here the low and the high 8 of
/// each chunk of 16, two vectors), summed across the lanes in the order of
/// `_mm512_reduce_add_ps` ([`sum_lanes`]); then the epilogue, element by element. `R` rows go
/// through together, the rows left over one by one. A right operand that is not column-major
/// is first copied into columns.
///
/// # Safety
/// The processor has AVX2 and FMA, and the pointers address every output element this call
/// writes and every element it reads, the epilogue's included ([`Operands`],
/// as `matmul_then` builds them).
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn dots<const E: u8, const N: usize, const R: usize>(
    op: &Operands,
    m: usize,
    aux: *const f32,
) {
    let k = op.k;
    let chunks = k.div_ceil(16);
    let mut copy = std::mem::MaybeUninit::<[f32; DOT_COLS * DOT_INNER]>::uninit();
    // SAFETY: for the whole body, the caller's bounds checks cover rows 0..m, columns 0..n and
    // k = 0..op.k; the loads of the last chunk keep to its k elements ([`dot_sums`]).
    unsafe {
        let (cols, col_stride) = if op.b_rs == 1 {
            (op.b, op.b_cs)
        } else {
            let dst = copy.as_mut_ptr() as *mut f32;
            for c in 0..N {
                for i in 0..k {
                    *dst.add(c * DOT_INNER + i) = *op.b.add(i * op.b_rs + c * op.b_cs);
                }
            }
            (dst as *const f32, DOT_INNER)
        };
        let mut r0 = 0;
        while r0 < m {
            let rows = if m - r0 >= R { R } else { 1 };
            let a = op.a.add(r0 * op.a_rs);
            let mut y = [0.0f32; 8];
            if rows == R {
                dot_sums::<N, R>(a, op.a_rs, cols, col_stride, k, chunks, &mut y);
            } else {
                dot_sums::<N, 1>(a, op.a_rs, cols, col_stride, k, chunks, &mut y);
            }
            for i in 0..rows {
                let r = r0 + i;
                for c in 0..N {
                    let p = op.c.add(r * op.c_rs + c);
                    let y = y[i * N + c];
                    *p = match E {
                        ADD => *p + y,
                        BIAS => y + *aux.add(c),
                        BIAS_RELU => {
                            let v = y + *aux.add(c);
                            if v > 0.0 {
                                v
                            } else {
                                0.0
                            }
                        }
                        MASK => {
                            if *aux.add(r * op.c_rs + c) > 0.0 {
                                y
                            } else {
                                0.0
                            }
                        }
                        _ => y,
                    };
                }
            }
            r0 += rows;
        }
    }
}

/// The dot products of `R` rows of a left operand (from `a`, `a_rs` apart) with `N` columns
/// (from `cols`, `col_stride` apart) over `k` values in `chunks` chunks of 16, into `out[i·N
/// + c]` for row `i` and column `c` (`R·N ≤ 8`, and `2·R·N + N + 1 ≤ 16` registers).
///
/// # Safety
/// The caller's bounds cover the rows, the columns and the `k` values.
#[target_feature(enable = "avx2,fma")]
#[inline]
#[allow(clippy::needless_range_loop)] // `h` picks the half of every accumulator
unsafe fn dot_sums<const N: usize, const R: usize>(
    a: *const f32,
    a_rs: usize,
    cols: *const f32,
    col_stride: usize,
    k: usize,
    chunks: usize,
    out: &mut [f32; 8],
) {
    // Accumulator h of dot product j: lanes 8h .. 8h + 8 of the 16 chains.
    let mut acc = [[_mm256_setzero_ps(); 2]; 8];
    // SAFETY: forwarded from the caller; the half-vectors past `k` are loaded under masks.
    unsafe {
        for ch in 0..chunks {
            for h in 0..2 {
                // (A half past `k` is loaded as zeros and still goes through the
                // multiply-adds, as the masked lanes of a 16-wide chunk do: −0 becomes +0.)
                let at = 16 * ch + 8 * h;
                if at + 8 <= k {
                    let w: [__m256; N] =
                        std::array::from_fn(|c| _mm256_loadu_ps(cols.add(c * col_stride + at)));
                    for i in 0..R {
                        let x = _mm256_loadu_ps(a.add(i * a_rs + at));
                        for c in 0..N {
                            acc[i * N + c][h] = _mm256_fmadd_ps(x, w[c], acc[i * N + c][h]);
                        }
                    }
                } else {
                    let mk = lanes(k.saturating_sub(at));
                    let w: [__m256; N] = std::array::from_fn(|c| {
                        _mm256_maskload_ps(cols.add(c * col_stride + at), mk)
                    });
                    for i in 0..R {
                        let x = _mm256_maskload_ps(a.add(i * a_rs + at), mk);
                        for c in 0..N {
                            acc[i * N + c][h] = _mm256_fmadd_ps(x, w[c], acc[i * N + c][h]);
                        }
                    }
                }
            }
        }
    }
    let dots = R * N;
    let mut j = 0;
    while j < dots {
        let s: [__m256; 4] = std::array::from_fn(|q| {
            if j + q < dots {
                _mm256_add_ps(acc[j + q][0], acc[j + q][1])
            } else {
                _mm256_setzero_ps()
            }
        });
        let sums = sum_lanes(&s);
        for (q, lane) in [0, 4, 2, 6].into_iter().enumerate() {
            if j + q < dots {
                out[j + q] = sums[lane];
            }
        }
        j += 4;
    }
}

/// The sums of the 8 lanes of each of four vectors `s_j` (lane `i` of `s_j` the sum of lanes
/// `i` and `i + 8` of a 16-lane chain), added as `_mm512_reduce_add_ps` goes on: lane `i` with
/// `i + 4`, then `i + 2`, then `i + 1`. The sum of vector `j` is in lane `[0, 4, 2, 6][j]`.
#[target_feature(enable = "avx2,fma")]
#[inline]
pub(super) fn sum_lanes(s: &[__m256; 4]) -> [f32; 8] {
    // Lanes i and i + 4 of two vectors: (a lo, b lo) + (a hi, b hi).
    let halves = |a, b| {
        _mm256_add_ps(
            _mm256_permute2f128_ps::<0x20>(a, b),
            _mm256_permute2f128_ps::<0x31>(a, b),
        )
    };
    let q0 = halves(s[0], s[1]);
    let q1 = halves(s[2], s[3]);
    // Lanes i and i + 2, then i and i + 1, inside each 128-bit half: vector j in half j % 2.
    let pairs = _mm256_add_ps(
        _mm256_shuffle_ps::<0x44>(q0, q1),
        _mm256_shuffle_ps::<0xEE>(q0, q1),
    );
    let v = _mm256_add_ps(pairs, _mm256_shuffle_ps::<0xB1>(pairs, pairs));
    let mut out = [0.0f32; 8];
    // SAFETY: eight floats into eight.
    unsafe { _mm256_storeu_ps(out.as_mut_ptr(), v) };
    out
}
